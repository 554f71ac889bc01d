"""Checks of Lemma 1 (the Lyapunov derivative and the Bellman equation) and erratum E3.

* ``lemma1_lyapunov_derivative``: the proof display Eq. (33), with Eq. (32) corrected by
  erratum E3 (the cost includes ``K^T R K``);
* ``lemma1_bellman_exact``: Eqs. (34)-(35) and the Bellman equation Eq. (8);
* ``erratum3_cost_includes_control``: erratum E3, the printed cost against the proof.
"""

from __future__ import annotations

from typing import Any

import sympy as sp

from .framework import (
    KIND_ERRATUM,
    KIND_IDENTITY,
    Statement,
    Verdict,
    _combine,
    _expect_failure,
    _register,
)
from .problem import _G, SIZES, _scalar, _trajectory, _vector, symbolic_matrix, symbolic_problem
from .verify import verify_equality

__all__: list[str] = []


def _st_lemma1() -> tuple[Statement, ...]:
    g = _G()
    Acl = g.A - g.B * g.K_i
    x = g.x
    return (
        Statement(r"\frac{d}{dt}\left(x^T P x\right)", "=", r"\dot x^T P x + x^T P \dot x"),
        Statement(
            r"\dot x^T P x + x^T P \dot x",
            "=",
            x.T * (Acl.T * g.P + g.P * Acl) * x,
            r"with $\dot x = (A - BK)x$",
        ),
        Statement(
            g.P * Acl + Acl.T * g.P,
            "=",
            -(g.Q + g.K_i.T * g.R * g.K_i),
            "Eq. (32) as corrected (erratum E3)",
        ),
        Statement(
            r"\frac{d}{dt}\left(x^T P x\right)",
            "=",
            -x.T * (g.Q + g.K_i.T * g.R * g.K_i) * x,
            r"that is $-r$ with $r = x^TQx + u^TRu$, $u = -Kx$",
        ),
    )


@_register(
    "lemma1_lyapunov_derivative",
    "Lemma 1, proof display Eq. (33) [Eq:Lemma_prove], lines 1-4, with Eq. (32) "
    "[Eq:Lyapunov] corrected by erratum E3 to P(A-BK) + (A-BK)^T P = -(Q + K^T R K)",
    KIND_IDENTITY,
    "d/dt(x^T P x) = xdot^T P x + x^T P xdot = x^T[(A-BK)^T P + P(A-BK)]x = -x^T(Q+K^TRK)x "
    "whenever the Lyapunov equation holds; and u^T R u = x^T K^T R K x for u = -Kx.",
    _st_lemma1,
)
def _v_lemma1_lyapunov_derivative() -> Verdict:
    parts = []
    for n, m in SIZES:
        pb = symbolic_problem(n, m)
        K, P, Q, R = pb.K_i, pb.P, pb.Q, pb.R
        Acl = pb.A - pb.B * K
        t, x = _trajectory(n)
        V = _scalar(x.T * P * x)
        dV = sp.diff(V, t)  # sympy's product rule
        xd = x.diff(t)
        line1 = _scalar(xd.T * P * x + x.T * P * xd)
        parts.append((f"n={n} line 1 (product rule)", verify_equality(dV, line1)))
        closed_loop = {xd[i]: (Acl * x)[i] for i in range(n)}
        line2 = _scalar(x.T * (Acl.T * P + P * Acl) * x)
        parts.append(
            (f"n={n} line 2-3 (xdot=(A-BK)x)", verify_equality(dV.xreplace(closed_loop), line2))
        )
        u = -K * x
        cost = _scalar(x.T * Q * x + u.T * R * u)
        parts.append(
            (
                f"n={n} cost r = x^T(Q+K^TRK)x",
                verify_equality(cost, _scalar(x.T * (Q + K.T * R * K) * x)),
            )
        )
        lyap = P * Acl + Acl.T * P + Q + K.T * R * K  # zero under Eq. (32), corrected
        parts.append(
            (
                f"n={n} line 4: dV/dt + r = x^T(Lyapunov residual)x",
                verify_equality(line2 + cost, _scalar(x.T * lyap * x)),
            )
        )
    return _combine(parts, "dV/dt = -r exactly when the (corrected) Lyapunov residual vanishes")


def _bellman_example() -> dict[str, Any]:
    """An exactly solvable closed loop: A - BK has eigenvalues -1 and -3."""
    A = sp.Matrix([[0, 1], [-2, -3]])
    B = sp.Matrix([[0], [1]])
    K = sp.Matrix([[1, 1]])
    Q = sp.diag(1, 2)
    R = sp.Matrix([[3]])
    Acl = A - B * K
    Ps = symbolic_matrix("p", 2, 2, symmetric=True)

    def kernel(W: sp.Matrix) -> sp.Matrix:
        eqs = list(Ps * Acl + Acl.T * Ps + W)
        sol = sp.solve(eqs, sorted(Ps.free_symbols, key=str), dict=True)
        return Ps.xreplace(sol[0])

    s = sp.Symbol("s", nonnegative=True)
    T = sp.Symbol("T", positive=True)
    x0 = _vector("x0", 2)
    Phi = (Acl * s).exp()
    xs = Phi * x0
    us = -K * xs
    return {
        "A": A,
        "B": B,
        "K": K,
        "Q": Q,
        "R": R,
        "Acl": Acl,
        "s": s,
        "T": T,
        "x0": x0,
        "xs": xs,
        "us": us,
        "P_full": kernel(Q + K.T * R * K),
        "P_Q": kernel(Q),
        "r_full": sp.expand(_scalar(xs.T * Q * xs + us.T * R * us)),
        "r_Q": sp.expand(_scalar(xs.T * Q * xs)),
    }


def _bellman_residual(ex: dict[str, Any], P: sp.Matrix, r: Any) -> Verdict:
    """x(t)^T P x(t) == int_t^{t+T} r + x(t+T)^T P x(t+T) (time shifted to t = 0)."""
    s, T, x0, xs = ex["s"], ex["T"], ex["x0"], ex["xs"]
    integral = sp.integrate(r, (s, 0, T))
    xT = xs.xreplace({s: T})
    lhs = _scalar(x0.T * P * x0)
    rhs = integral + _scalar(xT.T * P * xT)
    return verify_equality(lhs, rhs, method="simplify")


def _st_bellman() -> tuple[Statement, ...]:
    return (
        Statement(
            r"x^T(t)Px(t)",
            "=",
            r"\int_t^{t+T} \left(x^TQx + u^TRu\right)d\tau + x^T(t+T)Px(t+T)",
            "Eq. (8) with the cost of erratum E3",
        ),
    )


@_register(
    "lemma1_bellman_exact",
    "Lemma 1, Eqs. (34)-(35), and the IRL Bellman equation Eq. (8) [Eq:Bellman] with "
    "r = x^T Q x + u^T R u (erratum E3)",
    KIND_IDENTITY,
    "On an exactly solvable closed loop (A-BK with eigenvalues -1, -3, Q = diag(1,2), R = 3),"
    " the Lyapunov kernel satisfies the IRL Bellman equation for every x(t) and T.",
    _st_bellman,
)
def _v_lemma1_bellman_exact() -> Verdict:
    ex = _bellman_example()
    P = ex["P_full"]
    pd = P[0, 0].is_positive and P.det().is_positive
    v = _bellman_residual(ex, P, ex["r_full"])
    parts = [
        (
            "P solves P(A-BK)+(A-BK)^TP = -(Q+K^TRK), P > 0",
            Verdict(bool(pd), 0.0 if pd else 1.0, f"P = {sp.sstr(P)}"),
        ),
        ("Bellman identity with x(tau) = exp((A-BK)(tau-t)) x(t), symbolic x(t), T", v),
    ]
    return _combine(parts, "A=[[0,1],[-2,-3]], B=[0;1], K=[1,1], Q=diag(1,2), R=3")


def _st_erratum3() -> tuple[Statement, ...]:
    return (
        Statement(
            r"x^T(t)P x(t) - x^T(t+T)Px(t+T)",
            "≠",
            r"\int_t^{t+T} x^TQx\,d\tau",
            "printed Eq. (8) with the kernel P of Q + K^T R K used by Theorem 1",
        ),
        Statement(
            r"x^T(t)P x(t) - x^T(t+T)Px(t+T)",
            "=",
            r"\int_t^{t+T} (x^TQx + u^TRu)\,d\tau",
            "corrected",
        ),
    )


@_register(
    "erratum3_cost_includes_control",
    "Erratum E3; Eq. (3) [Eq:cost_function], Eq. (8) [Eq:Bellman] and Eq. (32) "
    "[Eq:Lyapunov] versus Theorem 1 proof line 5 (which uses Q + K_i^T R K_i)",
    KIND_ERRATUM,
    "The printed critic (cost x^T Q x, Lyapunov right side -Q) is self-consistent but estimates"
    " a different kernel from the one Theorem 1 needs; with r = x^TQx + u^TRu it is right.",
    _st_erratum3,
)
def _v_erratum3() -> Verdict:
    ex = _bellman_example()
    P_full, P_Q = ex["P_full"], ex["P_Q"]
    parts = [
        (
            "printed Lemma 1 is self-consistent: P_Q with r = x^TQx",
            _bellman_residual(ex, P_Q, ex["r_Q"]),
        ),
        _expect_failure("P_Q equals the kernel Theorem 1 needs", verify_equality(P_Q, P_full)),
        _expect_failure(
            "printed cost x^TQx with the Theorem-1 kernel", _bellman_residual(ex, P_full, ex["r_Q"])
        ),
        (
            "corrected cost x^TQx + u^TRu with the Theorem-1 kernel",
            _bellman_residual(ex, P_full, ex["r_full"]),
        ),
    ]
    return _combine(parts, "same closed loop as lemma1_bellman_exact")
