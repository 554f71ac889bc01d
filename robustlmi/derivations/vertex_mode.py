"""Check of vertex mode, this library's exact robust counterpart over the box.

``vertex_mode_is_exact_on_the_box``: Lemma 1 as in the proof of Theorem 1 is affine in ``P``,
so the condition holds on the box ``|P - P_hat| <= D`` exactly when it holds at its vertices
(:class:`robustlmi.lmi.VertexLMI`).
"""

from __future__ import annotations

import itertools
from typing import Any

import sympy as sp

from .framework import KIND_IDENTITY, Statement, Verdict, _combine, _register
from .problem import _G, SIZES, SymbolicProblem, symbolic_matrix, symbolic_problem
from .saturation import _saturation_closed_loop
from .verify import verify_equality

__all__: list[str] = []


def _vertex_lmi(g: SymbolicProblem, P: Any, Theta: Any) -> Any:
    """``F(P) = -Q - K_i^T R K_i + P B (K_i - Θ K+) + (.)^T + α P``: the A-free vertex LMI."""
    step = g.K_i - Theta * g.K_next
    return -g.Q - g.K_i.T * g.R * g.K_i + P * g.B * step + step.T * g.B.T * P + g.alpha * P


def _st_vertex_mode() -> tuple[Statement, ...]:
    g = _G()
    Theta = sp.MatrixSymbol(r"\Theta", g.m, g.m)
    return (
        Statement(_saturation_closed_loop(g, Theta), "=", _vertex_lmi(g, g.P, Theta),
                  "by the Lyapunov identity of $K_i$ (Lemma 1): $A$ is eliminated"),
        Statement(r"F\big(\hat P + \textstyle\sum_e t_e D_e E_e\big)", "=",
                  r"\sum_v \lambda_v(t)\, F(P_v)",
                  r"$\lambda_v = \prod_e (1 + s_{v,e} t_e)/2 \ge 0$, $\sum_v \lambda_v = 1$ "
                  r"for $|t_e| \le 1$: $F \preceq 0$ at the vertices $\Rightarrow$ on the box"),
    )


@_register(
    "vertex_mode_is_exact_on_the_box",
    "Vertex mode of robust_policy_update (robustlmi.lmi.VertexLMI): Lemma 1 as in the proof "
    "of Theorem 1, with the box |P - P_hat| <= D handled by its vertices instead of Lemma 2",
    KIND_IDENTITY,
    "(i) P(A - BΘK+) + (A - BΘK+)^T P + αP equals the A-free form -Q - K_i^TRK_i + "
    "PB(K_i - ΘK+) + (K_i - ΘK+)^T B^T P + αP plus the Lyapunov residual of K_i (general n, any "
    "Θ); (ii) every P = P_hat + Σ_e t_e D_e E_e of the box is Σ_v λ_v(t) P_v with the "
    "multilinear weights λ_v = Π_e (1 + s_{v,e} t_e)/2, non-negative on |t_e| <= 1 and summing "
    "to 1 (every entry uncertain, n = 2 and n = 3); (iii) the form is affine in P, so it is "
    "Σ_v λ_v F(P_v) there.",
    _st_vertex_mode,
)
def _v_vertex_mode() -> Verdict:
    g = _G()
    Theta = sp.MatrixSymbol(r"\Theta", g.m, g.m)
    lyapunov = (g.P * (g.A - g.B * g.K_i) + (g.A - g.B * g.K_i).T * g.P + g.Q
                + g.K_i.T * g.R * g.K_i)
    parts = [("A eliminated by Lemma 1 (general n, any Θ)",
              verify_equality(_saturation_closed_loop(g, Theta) - _vertex_lmi(g, g.P, Theta),
                              lyapunov, symmetric=g.symmetric))]
    for n, m in SIZES:
        pb = symbolic_problem(n, m)
        Theta_n = sp.diag(*sp.symbols(f"theta1:{m + 1}", real=True))
        entries = [(i, j) for j in range(n) for i in range(j + 1)]
        t = sp.symbols(f"t1:{len(entries) + 1}", real=True)
        radius = sp.symbols(f"d1:{len(entries) + 1}", nonnegative=True)
        units = []
        for i, j in entries:
            E = sp.zeros(n, n)
            E[i, j] = E[j, i] = 1
            units.append(E)

        steps = tuple(zip(radius, units, strict=True))

        def box_point(coordinates, centre=pb.P_hat, steps=steps):
            return centre + sum((c * r * E for c, (r, E) in zip(coordinates, steps, strict=True)),
                                sp.zeros(*centre.shape))

        interpolation, total = sp.zeros(n, n), sp.Integer(0)
        for signs in itertools.product((1, -1), repeat=len(entries)):
            weight = sp.prod([(1 + s_e * t_e) / 2 for s_e, t_e in zip(signs, t, strict=True)])
            interpolation += weight * box_point(signs)
            total += weight
        parts.append((f"n={n}: Σ λ_v P_v = P(t) over {2 ** len(entries)} vertices",
                      verify_equality(interpolation, box_point(t))))
        parts.append((f"n={n}: Σ λ_v = 1", verify_equality(total, sp.Integer(1))))
        # F is affine in P, so F(Σ λ_v P_v) = Σ λ_v F(P_v) when Σ λ_v = 1
        X = symbolic_matrix("x", n, n, symmetric=True)
        Y = symbolic_matrix("y", n, n, symmetric=True)
        a = sp.Symbol("a", real=True)
        parts.append((f"n={n}, m={m}: F(aX + (1-a)Y) = a F(X) + (1-a) F(Y)",
                      verify_equality(_vertex_lmi(pb, a * X + (1 - a) * Y, Theta_n),
                                      a * _vertex_lmi(pb, X, Theta_n)
                                      + (1 - a) * _vertex_lmi(pb, Y, Theta_n))))
    return _combine(parts, "λ_v >= 0 on |t_e| <= 1 since each factor (1 ± t_e)/2 is")
