"""Check of completing the square in ``K`` (erratum E14, the structured solver).

``completing_square``: the ``K``-dependent part of ``U`` in Eq. (22).
"""

from __future__ import annotations

from typing import Any

import sympy as sp
from sympy.polys.matrices import DomainMatrix

from .framework import KIND_CERTIFICATE, Statement, Verdict, _combine, _register
from .problem import _G, SIZES, symbolic_problem
from .verify import verify_equality, verify_psd_certificate

__all__: list[str] = []


def _cs_general() -> dict[str, Any]:
    g = _G()
    B, K, Ph, g2 = g.B, g.K_next, g.P_hat, g.gamma2
    Pi = B * (B.T * B).I * B.T
    Kstar = g2 * (B.T * B).I * B.T * Ph

    def f(Kx: Any) -> Any:
        return -Ph * B * Kx - Kx.T * B.T * Ph + Kx.T * B.T * B * Kx / g2

    G = B * K - g2 * Pi * Ph
    return {
        "g": g,
        "Pi": Pi,
        "Kstar": Kstar,
        "f": f,
        "G": G,
        "K": K,
        "rhs": G.T * G / g2 - g2 * Ph * Pi * Ph,
    }


def _st_cs() -> tuple[Statement, ...]:
    d = _cs_general()
    g = d["g"]
    return (
        Statement(d["f"](d["K"]), "=", d["rhs"], r"$\Pi = B(B^TB)^{-1}B^T$"),
        Statement(
            d["f"](d["K"]),
            "⪰",
            -g.gamma2 * g.P_hat * d["Pi"] * g.P_hat,
            r"attained at $K^\star = \gamma_2 (B^TB)^{-1}B^T\hat P$",
        ),
    )


def _dm_ring(*mats: sp.Matrix) -> Any:
    gens = sorted(set().union(*[M.free_symbols for M in mats]), key=str)
    return sp.QQ[tuple(gens)]


def _dm(M: sp.Matrix, ring: Any) -> DomainMatrix:
    return DomainMatrix.from_list_sympy(*M.shape, M.tolist()).convert_to(ring)


def _cs_polynomial(n: int, m: int) -> tuple[bool, bool, bool]:
    """Completing the square at explicit sizes, multiplied through by γ2 δ².

    With δ = det(B^T B), δΠ = B adj(B^T B) B^T and δK* = γ2 adj(B^T B) B^T P̂, every side
    becomes a polynomial matrix; the identities are checked exactly in QQ[entries].
    """
    pb = symbolic_problem(n, m)
    g2 = pb.gamma2
    ring = _dm_ring(pb.B, pb.K_next, pb.P_hat, sp.Matrix([[g2]]))
    Bd, Kd, Pd = _dm(pb.B, ring), _dm(pb.K_next, ring), _dm(pb.P_hat, ring)
    gam = ring.convert(g2)
    BtB = Bd.transpose() * Bd
    delta = BtB.det()
    adj = BtB.adjugate()
    Pin = Bd * adj * Bd.transpose()  # δ Π
    BK = Bd * Kd
    # γ2 δ² f(K) = -γ2 δ² (P̂BK + K^TB^TP̂) + δ² K^TB^TBK
    f_K = (-(Pd * BK) - BK.transpose() * Pd) * (gam * delta**2) + BK.transpose() * BK * delta**2
    # γ2 δ² [(1/γ2)(BK - γ2ΠP̂)^T(BK - γ2ΠP̂) - γ2 P̂ΠP̂]
    Gn = BK * delta - Pin * Pd * gam  # δ (BK - γ2 Π P̂)
    rhs = Gn.transpose() * Gn - Pd * Pin * Pd * (gam * gam * delta)
    ok1 = (f_K - rhs).is_zero_matrix
    Kt = adj * Bd.transpose() * Pd * gam  # δ K*
    BKt = Bd * Kt
    # γ2 δ² f(K*) = -γ2 δ (P̂BK̃ + K̃^TB^TP̂) + K̃^TB^TBK̃
    f_Ks = (-(Pd * BKt) - BKt.transpose() * Pd) * (gam * delta) + BKt.transpose() * BKt
    diff = Bd * (Kd * delta - Kt)  # δ B (K - K*)
    ok2 = (f_K - f_Ks - diff.transpose() * diff).is_zero_matrix
    ok3 = (BKt - Pin * Pd * gam).is_zero_matrix  # B K* = γ2 Π P̂
    return bool(ok1), bool(ok2), bool(ok3)


@_register(
    "completing_square",
    "Erratum E14 (the structured solver: completing the square in K); the K-dependent part "
    "of U in Eq. (22)",
    KIND_CERTIFICATE,
    "-P̂BK - K^TB^TP̂ + (1/γ2)K^TB^TBK = (1/γ2)(BK - γ2ΠP̂)^T(BK - γ2ΠP̂) - γ2P̂ΠP̂, "
    "minimised in the PSD order at K* = γ2(B^TB)^{-1}B^TP̂ (general n; n=2,m=1 and n=3,m=2).",
    _st_cs,
)
def _v_cs() -> Verdict:
    d = _cs_general()
    g, f, K, Ks, Pi = d["g"], d["f"], d["K"], d["Kstar"], d["Pi"]
    sym = g.symmetric
    g2, Ph, B = g.gamma2, g.P_hat, g.B
    parts = [
        ("general n: identity", verify_equality(f(K), d["rhs"], symmetric=sym)),
        (
            "general n: remainder is a Gram form",
            verify_psd_certificate(
                -g2 * Ph * Pi * Ph, f(K), gram=[(1 / g2, d["G"].T)], symmetric=sym
            ),
        ),
        (
            "general n: f(K) - f(K*) = (1/γ2)(B(K-K*))^T(B(K-K*))",
            verify_equality(f(K) - f(Ks), (B * (K - Ks)).T * (B * (K - Ks)) / g2, symmetric=sym),
        ),
        ("general n: f(K*) = -γ2 P̂ΠP̂", verify_equality(f(Ks), -g2 * Ph * Pi * Ph, symmetric=sym)),
    ]
    # Explicit sizes, fraction free: (B^TB)^{-1} = adj/δ with δ = det(B^TB) > 0.
    for n, m in SIZES:
        ok1, ok2, ok3 = _cs_polynomial(n, m)
        ok = ok1 and ok2 and ok3
        parts.append(
            (
                f"n={n}, m={m}: identity, minimiser, BK* = γ2ΠP̂ (polynomial, ×γ2δ²)",
                Verdict(
                    ok,
                    0.0 if ok else 1.0,
                    "exact in QQ[entries] (DomainMatrix)"
                    if ok
                    else f"identity {ok1}, minimiser {ok2}, BK* {ok3}",
                ),
            )
        )
    return _combine(parts)
