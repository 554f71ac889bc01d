"""Checks of the saturation-aware certificate (sector condition; erratum E15).

* ``saturation_sector_affine``: with ``u = Θ(-K_{i+1} x)``, ``θ_j ∈ [0, 1]``, the closed loop
  of Theorem 1's first line is affine in each ``θ_j``;
* ``saturation_zero_vertex_lyapunov``: the all-saturated vertex ``Θ = 0`` by Eq. (32).
"""

from __future__ import annotations

import itertools
from typing import Any

import sympy as sp

from .framework import KIND_IDENTITY, Statement, Verdict, _combine, _register
from .problem import _G, SIZES, SymbolicProblem, symbolic_problem
from .verify import verify_equality

__all__: list[str] = []


def _saturation_closed_loop(g: SymbolicProblem, Theta: Any) -> Any:
    """``P (A - B Θ K+) + (A - B Θ K+)^T P + α P``: ``Vdot + α V`` for ``u = Θ (-K+ x)``."""
    closed = g.A - g.B * Theta * g.K_next
    return g.P * closed + closed.T * g.P + g.alpha * g.P


def _st_sat_affine() -> tuple[Statement, ...]:
    g = symbolic_problem(2, 1)
    th = sp.Symbol("theta", real=True)
    W = _saturation_closed_loop(g, sp.Matrix([[th]]))
    W0 = _saturation_closed_loop(g, sp.zeros(1, 1))
    W1 = _saturation_closed_loop(g, sp.eye(1))
    return (Statement(W, "=", (1 - th) * W0 + th * W1, r"$u = \theta v$, $\theta \in [0,1]$"),)


@_register(
    "saturation_sector_affine",
    "Saturation-aware certificate (sector condition u = Θ(-K_{i+1} x), θ_j ∈ [0, 1]); "
    "the closed-loop form of Theorem 1, line 1",
    KIND_IDENTITY,
    "Vdot + αV is affine in each θ_j: W(θ) = Σ_vertices λ_v(θ) W(v) with multilinear weights "
    "λ_v ≥ 0 summing to 1, so W(v) ⪯ 0 at every vertex implies W(θ) ⪯ 0 on the whole box "
    "(n=2, m=1 and n=3, m=2).",
    _st_sat_affine,
)
def _v_sat_affine() -> Verdict:
    parts = []
    for n, m in SIZES:
        g = symbolic_problem(n, m)
        thetas = sp.symbols(f"theta1:{m + 1}", real=True)
        W = _saturation_closed_loop(g, sp.diag(*thetas))
        combination = sp.zeros(n, n)
        for vertex in itertools.product((0, 1), repeat=m):
            weight = sp.Integer(1)
            for theta, bit in zip(thetas, vertex, strict=True):
                weight *= theta if bit else (1 - theta)
            combination += weight * _saturation_closed_loop(g, sp.diag(*vertex))
        parts.append((f"n={n}, m={m}: W(θ) = Σ λ_v W(v)", verify_equality(W, combination)))
        # the weights are non-negative on the box and sum to one
        total = sum(
            (sp.prod([t if b else 1 - t for t, b in zip(thetas, v, strict=True)])
             for v in itertools.product((0, 1), repeat=m)),
            sp.Integer(0),
        )
        parts.append((f"n={n}, m={m}: Σ λ_v = 1", verify_equality(total, sp.Integer(1))))
    return _combine(parts)


def _st_sat_zero() -> tuple[Statement, ...]:
    g = _G()
    lhs = g.P * g.A + g.A.T * g.P + g.alpha * g.P
    rhs = (-g.Q - g.K_i.T * g.R * g.K_i + g.P * g.B * g.K_i + g.K_i.T * g.B.T * g.P
           + g.alpha * g.P)
    return (Statement(lhs, "=", rhs, "by the Lyapunov identity of $K_i$ (Lemma 1)"),)


@_register(
    "saturation_zero_vertex_lyapunov",
    "Saturation-aware certificate, vertex Θ = 0 (all inputs saturated at zero); Lemma 1, "
    "Eq. (32) [Eq:Lyapunov], as used in the proof of Theorem 1",
    KIND_IDENTITY,
    "At Θ = 0, PA + A^TP + αP = -Q - K_i^TRK_i + PBK_i + K_i^TB^TP + αP + L, where L is the "
    "Lyapunov residual P(A-BK_i) + (A-BK_i)^TP + Q + K_i^TRK_i = 0: A is eliminated exactly as "
    "in Theorem 1, and the vertex LMI is the nominal one with K_{i+1} = 0 (general n).",
    _st_sat_zero,
)
def _v_sat_zero() -> Verdict:
    g = _G()
    lhs = g.P * g.A + g.A.T * g.P + g.alpha * g.P
    rhs = (-g.Q - g.K_i.T * g.R * g.K_i + g.P * g.B * g.K_i + g.K_i.T * g.B.T * g.P
           + g.alpha * g.P)
    lyapunov = (g.P * (g.A - g.B * g.K_i) + (g.A - g.B * g.K_i).T * g.P + g.Q
                + g.K_i.T * g.R * g.K_i)
    general = verify_equality(lhs - rhs, lyapunov, symmetric=g.symmetric)
    nominal = _saturation_closed_loop(g, sp.ZeroMatrix(g.m, g.m))
    zero_vertex = verify_equality(nominal, lhs, symmetric=g.symmetric)
    return _combine([("lhs - rhs is the Lyapunov residual", general),
                     ("Θ = 0 in W(Θ) gives the open-loop form", zero_vertex)])
