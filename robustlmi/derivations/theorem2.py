"""Checks of Theorem 2 (frequent policy update): the proof, Eqs. (45)-(48), and the LMI Eq. (27).

The equality chain (as in Theorem 1), the orthant bounds Eqs. (45)-(47), the final sum
Eq. (48) with ``H_i`` and ``αI`` restored, and the Schur complement of Eq. (27) with
``V, M`` of Eqs. (29)-(30) (``theorem2_lmi_schur``).
"""

from __future__ import annotations

import itertools
from dataclasses import replace
from typing import Any

import sympy as sp

from .beta import _split_interval
from .framework import (
    KIND_CERTIFICATE,
    KIND_IDENTITY,
    KIND_SCHUR,
    KIND_TERMWISE,
    Statement,
    Verdict,
    _combine,
    _register,
)
from .lemma3 import _orthant_gap_verdict
from .lines import theorem1_lines, theorem2_lines
from .problem import (
    _ALPHA,
    _G,
    _GAMMA2,
    SIZES,
    SymbolicProblem,
    _blocks,
    _frequent_symbols,
    _problems,
    _scalar,
    _size_label,
    _trajectory,
    _vector,
    symbolic_matrix,
    symbolic_problem,
)
from .theorem1 import _t1_cert_next
from .verify import (
    maximize_symbolic,
    verify_equality,
    verify_nonnegative,
    verify_psd_certificate,
    verify_schur_complement,
)

__all__ = ["theorem2_lmi"]


def _st_t2_eq() -> tuple[Statement, ...]:
    g = _G()
    L = theorem1_lines(g)
    return (
        Statement(
            r"\dot V_i + \alpha V_i", "=", g.x.T * L["line6"] * g.x, "lines 1-6, as in Theorem 1"
        ),
    )


@_register(
    "theorem2_equalities",
    "Theorem 2 proof, first display, lines 1-6 (identical to Theorem 1's; line 4 prints "
    "'+ αP_i' in both brackets, see erratum_split_alpha_twice)",
    KIND_IDENTITY,
    "The frequent-mode proof's equality chain: V̇ + αV (x(t) symbolic, u = -K_{i+1}x) equals "
    "x^T[line 6]x whenever the Lyapunov residual of K_i vanishes.",
    _st_t2_eq,
)
def _v_t2_eq() -> Verdict:
    parts = []
    for n, m in SIZES:
        pb = symbolic_problem(n, m)
        pbP = replace(pb, P=pb.P_hat + pb.dP)
        t, x = _trajectory(n)
        P = pbP.P
        V = _scalar(x.T * P * x)
        f = pb.A * x + pb.B * (-pb.K_next * x)
        xd = x.diff(t)
        lhs = sp.diff(V, t).xreplace({xd[i]: f[i] for i in range(n)}) + pb.alpha * V
        L = theorem1_lines(pbP)
        rhs = _scalar(x.T * (L["line6"] + L["lyapunov_residual"]) * x)
        parts.append((f"n={n}: line 1 -> line 6 (+ Lyapunov residual)", verify_equality(lhs, rhs)))
    g = symbolic_problem()
    Lg = theorem1_lines(replace(g, P=g.P_hat + g.dP))
    parts.append(
        (
            "general n: line 3 -> line 6 (+ Lyapunov residual)",
            verify_equality(
                Lg["line3"], Lg["line6"] + Lg["lyapunov_residual"], symmetric=g.symmetric
            ),
        )
    )
    return _combine(parts)


def _st_t2_hi() -> tuple[Statement, ...]:
    g = _G()
    C, H = _frequent_symbols(g)
    L = theorem2_lines(g, C, H)
    return (
        Statement(
            g.x.T * L["Hi_lower"] * g.x,
            "≤",
            g.x.T * H * g.x,
            r"$H_i = \mathrm{maximize}([-E, E], x)$, "
            r"$E = D|G| + |G|^TD$, $G = BK_i$",
        ),
    )


@_register(
    "theorem2_bound_Hi",
    "Theorem 2 proof, Eq. (45) (label ieq:the1:prev_K duplicated): ΔPBK_i + K_i^TB^TΔP ≤ H_i",
    KIND_TERMWISE,
    "With G = BK_i = G+ - G- (G± >= 0, |G| = G+ + G-), S = ΔPG + G^TΔP lies in [-E, E] for "
    "E = D|G| + |G|^TD, and x^TSx <= x^T maximize([-E,E], x) x on every orthant (n = 2, 3).",
    _st_t2_hi,
)
def _v_t2_hi() -> Verdict:
    parts = []
    for n in (2, 3):
        dP, D = _split_interval(n)
        Gp = symbolic_matrix("gp", n, n, nonnegative=True)
        Gm = symbolic_matrix("gm", n, n, nonnegative=True)
        G, absG = Gp - Gm, Gp + Gm  # absG = |G| for the minimal split, and >= |G| always
        S = dP * G + G.T * dP
        E = D * absG + absG.T * D
        t = _vector("t", n, nonnegative=True)
        bad, count = [], 0
        for s in itertools.product((1, -1), repeat=n):
            x = sp.Matrix([s[i] * t[i] for i in range(n)])
            H = maximize_symbolic(-E, E, s)
            v = verify_nonnegative(_scalar(x.T * H * x - x.T * S * x))
            count += 1
            if not v.passed:
                bad.append((s, v.detail))
        ok = not bad
        parts.append(
            (
                f"n={n}",
                Verdict(
                    ok, 0.0 if ok else float(len(bad)), f"{count} orthants" if ok else str(bad[0])
                ),
            )
        )
    return _combine(parts, "G general n x n (covers every B K_i); ΔP = A+ - A-, D = A+ + A-")


def _orthant_reason() -> str:
    return "x^T(CC^T - ΔPΔP^T)x >= 0 on the orthant of x (orthant_dPdPT_bound)"


def _t2_problems() -> list[tuple[SymbolicProblem, Any, Any, tuple]]:
    out = []
    for pb in _problems():
        C, H = _frequent_symbols(pb)
        sym = pb.symmetric + ((C, H) if pb.general else ())
        out.append((pb, C, H, sym))
    return out


def _st_t2_next() -> tuple[Statement, ...]:
    g = _G()
    C, H = _frequent_symbols(g)
    L = theorem2_lines(g, C, H)
    return (
        Statement(L["next_K"], "⪯", L["next_K_mid"], "Lemma 2 (γ2)"),
        Statement(
            g.x.T * L["next_K_mid"] * g.x,
            "≤",
            g.x.T * L["next_K_upper"] * g.x,
            "on the orthant of x",
        ),
    )


@_register(
    "theorem2_bound_next_K",
    "Theorem 2 proof, Eq. (46)",
    KIND_CERTIFICATE,
    "-ΔPBK_{i+1} - K_{i+1}^TB^TΔP ⪯ γ2ΔPΔP^T + (1/γ2)(BK_{i+1})^T(BK_{i+1}) (Gram "
    "certificate), and x^T(γ2ΔPΔP^T)x <= x^T(γ2CC^T)x on the orthant.",
    _st_t2_next,
)
def _v_t2_next() -> Verdict:
    parts = []
    for pb, C, H, sym in _t2_problems():
        L = theorem2_lines(pb, C, H)
        parts.append(
            (
                f"{_size_label(pb)}: Lemma 2 step",
                verify_psd_certificate(
                    L["next_K"], L["next_K_mid"], gram=[(1, _t1_cert_next(pb))], symmetric=sym
                ),
            )
        )
        parts.append(
            (
                f"{_size_label(pb)}: orthant step identity",
                verify_psd_certificate(
                    L["next_K_mid"],
                    L["next_K_upper"],
                    assumed=[(pb.gamma2, C * C.T - pb.dP * pb.dP.T, _orthant_reason())],
                    symmetric=sym,
                ),
            )
        )
    parts.append(("orthant step: γ2 x^T(CC^T - ΔPΔP^T)x >= 0", _orthant_gap_verdict(_GAMMA2)))
    return _combine(parts)


def _st_t2_alpha() -> tuple[Statement, ...]:
    g = _G()
    C, H = _frequent_symbols(g)
    L = theorem2_lines(g, C, H)
    return (
        Statement(L["alpha"], "⪯", L["alpha_mid"]),
        Statement(
            g.x.T * L["alpha_mid"] * g.x, "≤", g.x.T * L["alpha_upper"] * g.x, "on the orthant of x"
        ),
    )


@_register(
    "theorem2_bound_alpha",
    "Theorem 2 proof, Eq. (47)",
    KIND_CERTIFICATE,
    "αΔP ⪯ α(½ΔPΔP^T + I) (certificate α/2 (ΔP-I)(ΔP-I)^T + α/2 I) and x^T α(½ΔPΔP^T + I)x "
    "<= x^T α(½CC^T + I)x on the orthant.",
    _st_t2_alpha,
)
def _v_t2_alpha() -> Verdict:
    parts = []
    for pb, C, H, sym in _t2_problems():
        L = theorem2_lines(pb, C, H)
        a = pb.alpha
        parts.append(
            (
                f"{_size_label(pb)}: first ⪯",
                verify_psd_certificate(
                    L["alpha"],
                    L["alpha_mid"],
                    gram=[(a / 2, pb.dP - pb.I), (a / 2, pb.I)],
                    symmetric=sym,
                ),
            )
        )
        parts.append(
            (
                f"{_size_label(pb)}: orthant step identity",
                verify_psd_certificate(
                    L["alpha_mid"],
                    L["alpha_upper"],
                    assumed=[(a / 2, C * C.T - pb.dP * pb.dP.T, _orthant_reason())],
                    symmetric=sym,
                ),
            )
        )
    parts.append(("orthant step: (α/2) x^T(CC^T - ΔPΔP^T)x >= 0", _orthant_gap_verdict(_ALPHA)))
    return _combine(parts)


def _st_t2_final() -> tuple[Statement, ...]:
    g = _G()
    C, H = _frequent_symbols(g)
    return (
        Statement(
            g.x.T * theorem1_lines(g)["line6"] * g.x,
            "≤",
            g.x.T * theorem2_lines(g, C, H)["final"] * g.x,
            r"Eq. (48) with $H_i$ and $\alpha I$ restored",
        ),
    )


@_register(
    "theorem2_final_sum",
    "Theorem 2 proof, Eq. (48) and the final condition (the printed bound omits H_i and the "
    "αI of Eq. (47); both restored, as in Eqs. (29)-(30))",
    KIND_CERTIFICATE,
    "line 6 ≤ final bound along x: the gap is the sum of the certificates of Eqs. (45)-(47).",
    _st_t2_final,
)
def _v_t2_final() -> Verdict:
    parts = []
    for pb, C, H, sym in _t2_problems():
        L1 = theorem1_lines(pb)
        L2 = theorem2_lines(pb, C, H)
        a = pb.alpha
        parts.append(
            (
                _size_label(pb),
                verify_psd_certificate(
                    L1["line6"],
                    L2["final"],
                    gram=[(1, _t1_cert_next(pb)), (a / 2, pb.dP - pb.I), (a / 2, pb.I)],
                    assumed=[
                        (
                            1,
                            H - L2["Hi_lower"],
                            "x^T(H_i - S)x >= 0 on the orthant (theorem2_bound_Hi)",
                        ),
                        (pb.gamma2 + a / 2, C * C.T - pb.dP * pb.dP.T, _orthant_reason()),
                    ],
                    symmetric=sym,
                ),
            )
        )
    return _combine(parts)


def _st_t2_lmi() -> tuple[Statement, ...]:
    g = _G()
    C, H = _frequent_symbols(g)
    L = theorem2_lines(g, C, H)
    Vs = sp.MatrixSymbol("V", g.n, g.n)
    BK = g.B * g.K_next
    return (
        Statement(Vs, "=", L["V"], "Eqs. (29)-(30)"),
        Statement(
            sp.latex(sp.BlockMatrix([[Vs, BK.T], [BK, -g.gamma2 * g.I]])) + r" \preceq 0",
            "⇔",
            sp.latex(Vs + BK.T * BK / g.gamma2) + r" \preceq 0",
            "Eq. (27); the right side is Theorem 2's final bracket",
        ),
    )


def theorem2_lmi(pb: SymbolicProblem, C: Any, H: Any) -> sp.Matrix:
    r"""The stability LMI of Theorem 2, Eq. (27), as one matrix.

    Parameters
    ----------
    pb : SymbolicProblem
        With explicit sizes, ``symbolic_problem(n, m)``.
    C, H : sympy.Matrix, shape (n, n)
        :math:`\Delta P_{i,\max} = \mathrm{maximize}(\Delta P_i, x)` and :math:`H_i`, as in
        :func:`~robustlmi.derivations.theorem2_lines`.

    Returns
    -------
    sympy.Matrix, shape (2n, 2n)
        The matrix whose Schur complement ``theorem2_lmi_schur`` proves equal to the final
        bracket of the proof (``⪯ 0`` is the condition of Theorem 2).

    Notes
    -----
    With :math:`V` of Eqs. (29)-(30) (``theorem2_lines(pb, C, H)["V"]``),

    .. math::
        \begin{bmatrix} V & K_{i+1}^T B^T \\ B K_{i+1} & -\gamma_2 I \end{bmatrix} .

    References
    ----------
    Ngo & Godtliebsen, Theorem 2, Eqs. (27), (29)-(30).

    Raises
    ------
    ValueError
        For the general-``n`` (matrix-symbol) problem.

    Examples
    --------
    >>> from robustlmi.derivations import symbolic_matrix, symbolic_problem
    >>> C = symbolic_matrix("c", 2, 2, symmetric=True)
    >>> H = symbolic_matrix("h", 2, 2, symmetric=True)
    >>> theorem2_lmi(symbolic_problem(2, 1), C, H).shape
    (4, 4)
    """
    if pb.general:
        raise ValueError("an explicit block matrix needs integer sizes: symbolic_problem(n, m)")
    BK = pb.B * pb.K_next
    return _blocks([[theorem2_lines(pb, C, H)["V"], BK.T], [BK, -pb.gamma2 * pb.I]])


@_register(
    "theorem2_lmi_schur",
    "Eq. (27) [Eq:frequent_stable_cond] with V, M of Eqs. (29)-(30) (ΔP_max^TΔP_max read as "
    "CC^T, equal for symmetric C = maximize(ΔP, x))",
    KIND_SCHUR,
    "[[V, K^TB^T], [BK, -γ2 I]] ⪯ 0 ⇔ V + (1/γ2)K^TB^TBK ⪯ 0, which equals Theorem 2's final "
    "bracket.",
    _st_t2_lmi,
)
def _v_t2_lmi() -> Verdict:
    g = symbolic_problem()
    Cg, Hg = _frequent_symbols(g)
    Lg = theorem2_lines(g, Cg, Hg)
    BKg = g.B * g.K_next
    parts = [
        (
            "general n",
            verify_schur_complement(
                [[Lg["V"], BKg.T], [BKg, -g.gamma2 * g.I]],
                1,
                Lg["final"],
                symmetric=g.symmetric + (Cg, Hg),
            ),
        )
    ]
    for n, m in SIZES:
        pb = symbolic_problem(n, m)
        C, H = _frequent_symbols(pb)
        L = theorem2_lines(pb, C, H)
        blk = theorem2_lmi(pb, C, H)
        parts.append((f"n={n}, m={m}", verify_schur_complement(blk, n, L["final"])))
    return _combine(parts)
