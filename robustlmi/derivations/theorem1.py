"""Checks of Theorem 1 (general policy update): the proof, the LMI Eq. (20) and the gain bound.

The equality chain of the proof (display eq:the1:Vdot1, ``theorem1_step1`` ... ``step5``),
the bounds Eqs. (40)-(42), the final sum, the Schur complement of Eq. (20) as corrected by
erratum E5 (``theorem1_lmi_schur``), the gain bound Eqs. (21), (28) as corrected by erratum
E6 (``gain_bound_schur``), and the errata of these displays
(``erratum_split_alpha_twice``, ``erratum5_general_lmi_third_block``,
``erratum6_gain_bound_block``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Any

import sympy as sp
from sympy.matrices import ShapeError

from .framework import (
    KIND_CERTIFICATE,
    KIND_ERRATUM,
    KIND_IDENTITY,
    KIND_SCHUR,
    Statement,
    Verdict,
    _combine,
    _expect_failure,
    _register,
)
from .lines import theorem1_lines
from .problem import (
    _G,
    _ZETA,
    SIZES,
    SymbolicProblem,
    _blocks,
    _problems,
    _scalar,
    _size_label,
    _trajectory,
    symbolic_problem,
)
from .verify import verify_equality, verify_psd_certificate, verify_schur_complement

__all__ = ["gain_bound_lmi", "theorem1_lmi"]


def _st_t1_step1() -> tuple[Statement, ...]:
    return (
        Statement(
            r"\dot V_i + \alpha V_i",
            "=",
            r"\dot x^T P x + x^T P \dot x + \alpha x^T P x",
            r"paper prints $x_t P_i \dot x_t^T$: transposes fixed",
        ),
    )


@_register(
    "theorem1_step1_product_rule",
    "Theorem 1 proof, display eq:the1:Vdot1, line 1 (typo fixed: x_t P_i xdot_t^T read as "
    "x_t^T P_i xdot_t)",
    KIND_IDENTITY,
    "d/dt(x^T P x) + α x^T P x = xdot^T P x + x^T P xdot + α x^T P x with x(t) symbolic.",
    _st_t1_step1,
)
def _v_t1_step1() -> Verdict:
    parts = []
    for n, m in SIZES:
        pb = symbolic_problem(n, m)
        t, x = _trajectory(n)
        V = _scalar(x.T * pb.P * x)
        xd = x.diff(t)
        rhs = _scalar(xd.T * pb.P * x + x.T * pb.P * xd) + pb.alpha * V
        parts.append((f"n={n}", verify_equality(sp.diff(V, t) + pb.alpha * V, rhs)))
    return _combine(parts)


def _st_t1_step2() -> tuple[Statement, ...]:
    g = _G()
    return (
        Statement(
            r"(Ax + Bu)^T P x + x^T P (Ax + Bu) + \alpha x^T P x",
            "=",
            g.x.T * theorem1_lines(g)["line3"] * g.x,
            r"$u = -K_{i+1}x$",
        ),
    )


@_register(
    "theorem1_step2_closed_loop",
    "Theorem 1 proof, eq:the1:Vdot1, lines 2-3 (same transposition typo fixed), u = -K_{i+1}x",
    KIND_IDENTITY,
    "Substituting xdot = Ax + Bu, u = -K_{i+1}x gives x^T[P(A-BK_{i+1}) + (A-BK_{i+1})^T P + αP]x.",
    _st_t1_step2,
)
def _v_t1_step2() -> Verdict:
    parts = []
    for n, m in SIZES:
        pb = symbolic_problem(n, m)
        t, x = _trajectory(n)
        P, a = pb.P, pb.alpha
        V = _scalar(x.T * P * x)
        u = -pb.K_next * x
        f = pb.A * x + pb.B * u
        xd = x.diff(t)
        line1 = sp.diff(V, t).xreplace({xd[i]: f[i] for i in range(n)}) + a * V
        line2 = _scalar(f.T * P * x + x.T * P * f) + a * V
        line3 = _scalar(x.T * theorem1_lines(pb)["line3"] * x)
        parts.append((f"n={n} line 1 -> line 2", verify_equality(line1, line2)))
        parts.append((f"n={n} line 2 -> line 3", verify_equality(line2, line3)))
    return _combine(parts)


def _st_line(a: str, b: str, note: str = "") -> Callable[[], tuple]:
    def build() -> tuple[Statement, ...]:
        L = theorem1_lines(_G())
        return (Statement(L[a], "=", L[b], note),)

    return build


def _general_and_explicit(fn: Callable[[SymbolicProblem], Verdict]) -> Verdict:
    return _combine((_size_label(pb), fn(pb)) for pb in _problems())


@_register(
    "theorem1_step3_split",
    "Theorem 1 proof, eq:the1:Vdot1, line 4 (missing '+' restored; αP_i counted once, see "
    "erratum_split_alpha_twice)",
    KIND_IDENTITY,
    "P(A-BK_{i+1}) + (A-BK_{i+1})^TP + αP = [P(A-BK_i) + (A-BK_i)^TP + αP] + "
    "[PB(K_i-K_{i+1}) + (K_i-K_{i+1})^TB^TP].",
    _st_line("line3", "line4"),
)
def _v_t1_step3() -> Verdict:
    def one(pb: SymbolicProblem) -> Verdict:
        L = theorem1_lines(pb)
        return verify_equality(L["line3"], L["line4"], symmetric=pb.symmetric)

    return _general_and_explicit(one)


def _st_t1_step4() -> tuple[Statement, ...]:
    g = _G()
    L = theorem1_lines(replace(g, P=g.P_hat + g.dP))
    return (
        Statement(
            L["line4"] - L["line5"],
            "=",
            L["lyapunov_residual"],
            r"$P = \hat P + \Delta P$; the right side is 0 by Eq. (32)",
        ),
    )


@_register(
    "theorem1_step4_lyapunov",
    "Theorem 1 proof, eq:the1:Vdot1, line 5 (missing '+' restored; P_i = P̄_i + ΔP_i with P̄ ≡ "
    "P̂); Lyapunov identity Eq. (32) for K_i with cost Q + K_i^T R K_i (erratum E3)",
    KIND_IDENTITY,
    "line 4 - line 5 equals the Lyapunov residual P(A-BK_i) + (A-BK_i)^TP + Q + K_i^TRK_i at "
    "P = P̂ + ΔP, so line 4 = line 5 when it vanishes; line 5 is free of A.",
    _st_t1_step4,
)
def _v_t1_step4() -> Verdict:
    def one(pb: SymbolicProblem) -> Verdict:
        L = theorem1_lines(replace(pb, P=pb.P_hat + pb.dP))
        v = verify_equality(L["line4"] - L["line5"], L["lyapunov_residual"], symmetric=pb.symmetric)
        if pb.general:
            free_of_A = pb.A not in L["line5"].atoms(sp.MatrixSymbol)
        else:
            free_of_A = not (L["line5"].free_symbols & pb.A.free_symbols)
        return _combine(
            [
                ("identity", v),
                (
                    "line 5 is free of A",
                    Verdict(
                        free_of_A,
                        0.0 if free_of_A else 1.0,
                        "A eliminated" if free_of_A else "A left",
                    ),
                ),
            ]
        )

    return _general_and_explicit(one)


@_register(
    "theorem1_step5_expand",
    "Theorem 1 proof, eq:the1:Vdot1, line 6",
    KIND_IDENTITY,
    "Expanding (P̂ + ΔP)B(K_i - K_{i+1}) + ... gives the 12-term bracket of line 6.",
    _st_line("line5", "line6"),
)
def _v_t1_step5() -> Verdict:
    def one(pb: SymbolicProblem) -> Verdict:
        L = theorem1_lines(pb)
        return verify_equality(L["line5"], L["line6"], symmetric=pb.symmetric)

    return _general_and_explicit(one)


_BETA_REASON = "β²I - ΔPΔP^T ⪰ 0 since ||ΔP||_2 <= β (beta_norm_exact)"


def _st_bound(keys: tuple[str, str, str], lines: Callable[[], dict]) -> Callable[[], tuple]:
    def build() -> tuple[Statement, ...]:
        L = lines()
        return (Statement(L[keys[0]], "⪯", L[keys[1]]), Statement(L[keys[1]], "⪯", L[keys[2]]))

    return build


def _t1_cert_prev(pb: SymbolicProblem) -> Any:
    g1 = pb.gamma1
    return pb.dP / sp.sqrt(g1) - sp.sqrt(g1) * pb.K_i.T * pb.B.T


def _t1_cert_next(pb: SymbolicProblem) -> Any:
    g2 = pb.gamma2
    return sp.sqrt(g2) * pb.dP + pb.K_next.T * pb.B.T / sp.sqrt(g2)


def _beta_gap(pb: SymbolicProblem) -> Any:
    return pb.beta**2 * pb.I - pb.dP * pb.dP.T


@_register(
    "theorem1_bound_prev_K",
    "Theorem 1 proof, Eq. (40) [ieq:the1:prev_K]: Lemma 2 scaled by γ1, then ΔPΔP^T ⪯ β²I",
    KIND_CERTIFICATE,
    "ΔPBK_i + K_i^TB^TΔP ⪯ (1/γ1)ΔPΔP^T + γ1(BK_i)^T(BK_i) ⪯ (β²/γ1)I + γ1K_i^TB^TBK_i.",
    _st_bound(("prev_K", "prev_K_mid", "prev_K_upper"), lambda: theorem1_lines(_G())),
)
def _v_t1_prev() -> Verdict:
    def one(pb: SymbolicProblem) -> Verdict:
        L = theorem1_lines(pb)
        return _combine(
            [
                (
                    "first ⪯ (Gram ΔP/√γ1 - √γ1 K_i^TB^T)",
                    verify_psd_certificate(
                        L["prev_K"],
                        L["prev_K_mid"],
                        gram=[(1, _t1_cert_prev(pb))],
                        symmetric=pb.symmetric,
                    ),
                ),
                (
                    "second ⪯",
                    verify_psd_certificate(
                        L["prev_K_mid"],
                        L["prev_K_upper"],
                        assumed=[(1 / pb.gamma1, _beta_gap(pb), _BETA_REASON)],
                        symmetric=pb.symmetric,
                    ),
                ),
            ]
        )

    return _general_and_explicit(one)


@_register(
    "theorem1_bound_next_K",
    "Theorem 1 proof, Eq. (41) [ieq:the1:next_K]: Lemma 2 scaled by γ2, then ΔPΔP^T ⪯ β²I",
    KIND_CERTIFICATE,
    "-ΔPBK_{i+1} - K_{i+1}^TB^TΔP ⪯ γ2ΔPΔP^T + (1/γ2)(BK_{i+1})^T(BK_{i+1}) ⪯ β²γ2 I + "
    "(1/γ2)K_{i+1}^TB^TBK_{i+1}.",
    _st_bound(("next_K", "next_K_mid", "next_K_upper"), lambda: theorem1_lines(_G())),
)
def _v_t1_next() -> Verdict:
    def one(pb: SymbolicProblem) -> Verdict:
        L = theorem1_lines(pb)
        return _combine(
            [
                (
                    "first ⪯ (Gram √γ2 ΔP + K_{i+1}^TB^T/√γ2)",
                    verify_psd_certificate(
                        L["next_K"],
                        L["next_K_mid"],
                        gram=[(1, _t1_cert_next(pb))],
                        symmetric=pb.symmetric,
                    ),
                ),
                (
                    "second ⪯",
                    verify_psd_certificate(
                        L["next_K_mid"],
                        L["next_K_upper"],
                        assumed=[(pb.gamma2, _beta_gap(pb), _BETA_REASON)],
                        symmetric=pb.symmetric,
                    ),
                ),
            ]
        )

    return _general_and_explicit(one)


@_register(
    "theorem1_bound_alpha",
    "Theorem 1 proof, Eq. (42) (second label ieq:the1:next_K)",
    KIND_CERTIFICATE,
    "αΔP ⪯ α(½ΔPΔP^T + I) ⪯ (αβ²/2 + α)I, certificate α/2 (ΔP - I)(ΔP - I)^T + α/2 I.",
    _st_bound(("alpha", "alpha_mid", "alpha_upper"), lambda: theorem1_lines(_G())),
)
def _v_t1_alpha() -> Verdict:
    def one(pb: SymbolicProblem) -> Verdict:
        L = theorem1_lines(pb)
        a = pb.alpha
        return _combine(
            [
                (
                    "first ⪯",
                    verify_psd_certificate(
                        L["alpha"],
                        L["alpha_mid"],
                        gram=[(a / 2, pb.dP - pb.I), (a / 2, pb.I)],
                        symmetric=pb.symmetric,
                    ),
                ),
                (
                    "second ⪯",
                    verify_psd_certificate(
                        L["alpha_mid"],
                        L["alpha_upper"],
                        assumed=[(a / 2, _beta_gap(pb), _BETA_REASON)],
                        symmetric=pb.symmetric,
                    ),
                ),
            ]
        )

    return _general_and_explicit(one)


def _st_t1_final() -> tuple[Statement, ...]:
    L = theorem1_lines(_G())
    return (Statement(L["line6"], "⪯", L["final"], "sum of Eqs. (40)-(42)"),)


@_register(
    "theorem1_final_sum",
    "Theorem 1 proof, unnumbered bound display after Eq. (42) and the final condition "
    "(whose P_i is read as P̂_i)",
    KIND_CERTIFICATE,
    "line 6 ⪯ final bound, with certificate = the sum of the three bound certificates "
    "(Gram terms plus (1/γ1 + γ2 + α/2)(β²I - ΔPΔP^T)).",
    _st_t1_final,
)
def _v_t1_final() -> Verdict:
    def one(pb: SymbolicProblem) -> Verdict:
        L = theorem1_lines(pb)
        a = pb.alpha
        return verify_psd_certificate(
            L["line6"],
            L["final"],
            gram=[
                (1, _t1_cert_prev(pb)),
                (1, _t1_cert_next(pb)),
                (a / 2, pb.dP - pb.I),
                (a / 2, pb.I),
            ],
            assumed=[(1 / pb.gamma1 + pb.gamma2 + a / 2, _beta_gap(pb), _BETA_REASON)],
            symmetric=pb.symmetric,
        )

    return _general_and_explicit(one)


def _general_block_rows(pb: SymbolicProblem, third: Any) -> list[list[Any]]:
    """Block rows of Eq. (20) for the general-n (MatrixSymbol) problem."""
    L = theorem1_lines(pb)
    n, BK, I, b = pb.n, pb.B * pb.K_next, pb.I, pb.beta
    Z = sp.ZeroMatrix(n, n)
    return [[L["U"], BK.T, b * I], [BK, -pb.gamma2 * I, Z], [b * I, Z, third]]


def _general_block(pb: SymbolicProblem, third: Any) -> sp.Matrix:
    """The 3x3 block LMI of Eq. (20) with a given (3,3) block."""
    L = theorem1_lines(pb)
    n, B, K1, I, b = pb.n, pb.B, pb.K_next, pb.I, pb.beta
    Z = sp.zeros(n, n)
    return _blocks([[L["U"], (B * K1).T, b * I], [B * K1, -pb.gamma2 * I, Z], [b * I, Z, third]])


def _explicit(pb: SymbolicProblem) -> None:
    if pb.general:
        raise ValueError("an explicit block matrix needs integer sizes: symbolic_problem(n, m)")


def theorem1_lmi(pb: SymbolicProblem) -> sp.Matrix:
    r"""The stability LMI of Theorem 1, Eq. (20) as corrected by erratum E5, as one matrix.

    Parameters
    ----------
    pb : SymbolicProblem
        With explicit sizes, ``symbolic_problem(n, m)``.

    Returns
    -------
    sympy.Matrix, shape (3n, 3n)
        The matrix whose Schur complement ``theorem1_lmi_schur`` proves equal to the final
        bracket of the proof (``⪯ 0`` is the condition of Theorem 1).

    Notes
    -----
    With :math:`U` of Eqs. (22)-(24) (``theorem1_lines(pb)["U"]``),

    .. math::
        \begin{bmatrix} U & K_{i+1}^T B^T & \beta I \\ B K_{i+1} & -\gamma_2 I & 0 \\
        \beta I & 0 & -\gamma_1 I \end{bmatrix} .

    References
    ----------
    Ngo & Godtliebsen, Theorem 1, Eqs. (20), (22)-(24); erratum E5 of ``docs/errata.md``.

    Raises
    ------
    ValueError
        For the general-``n`` (matrix-symbol) problem.

    Examples
    --------
    >>> from robustlmi.derivations import symbolic_problem
    >>> theorem1_lmi(symbolic_problem(2, 1)).shape
    (6, 6)
    """
    _explicit(pb)
    return _general_block(pb, -pb.gamma1 * pb.I)


def gain_bound_lmi(pb: SymbolicProblem) -> sp.Matrix:
    r"""The gain bound of Eqs. (21) and (28) as corrected by erratum E6, as one matrix.

    Parameters
    ----------
    pb : SymbolicProblem
        With explicit sizes, ``symbolic_problem(n, m)``.

    Returns
    -------
    sympy.Matrix, shape (n + m, n + m)
        :math:`\begin{bmatrix} \zeta I & K_{i+1}^T \\ K_{i+1} & I \end{bmatrix}`
        (``⪰ 0`` iff :math:`\|K_{i+1}\|_2^2 \le \zeta`, check ``gain_bound_schur``).

    References
    ----------
    Ngo & Godtliebsen, Eqs. (21) and (28); erratum E6 of ``docs/errata.md``.

    Raises
    ------
    ValueError
        For the general-``n`` (matrix-symbol) problem.

    Examples
    --------
    >>> from robustlmi.derivations import symbolic_problem
    >>> gain_bound_lmi(symbolic_problem(2, 1)).shape
    (3, 3)
    """
    _explicit(pb)
    K = pb.K_next
    return _blocks([[pb.zeta * pb.I, K.T], [K, sp.eye(pb.m)]])


def _st_t1_lmi() -> tuple[Statement, ...]:
    g = _G()
    L = theorem1_lines(g)
    n, I = g.n, g.I
    blk = sp.BlockMatrix(
        [
            [sp.MatrixSymbol("U", n, n), (g.B * g.K_next).T, g.beta * I],
            [g.B * g.K_next, -g.gamma2 * I, sp.ZeroMatrix(n, n)],
            [g.beta * I, sp.ZeroMatrix(n, n), -g.gamma1 * I],
        ]
    )
    return (
        Statement(sp.MatrixSymbol("U", n, n), "=", L["U"], "Eqs. (22)-(24)"),
        Statement(
            sp.latex(blk) + r" \preceq 0",
            "⇔",
            sp.latex(
                sp.MatrixSymbol("U", n, n)
                + (g.B * g.K_next).T * (g.B * g.K_next) / g.gamma2
                + g.beta**2 / g.gamma1 * I
            )
            + r" \preceq 0",
            "Eq. (20) corrected (erratum E5); the right side is the proof's final bracket",
        ),
    )


@_register(
    "theorem1_lmi_schur",
    "Eq. (20) [Eq:general_stable_cond] as corrected by erratum E5, with U, M, H of Eqs. "
    "(22)-(24); Theorem 1 final condition",
    KIND_SCHUR,
    "[[U, K^TB^T, βI], [BK, -γ2 I, 0], [βI, 0, -γ1 I]] ⪯ 0 ⇔ U + (1/γ2)K^TB^TBK + (β²/γ1)I ⪯ 0,"
    " and that Schur complement equals the proof's final bracket.",
    _st_t1_lmi,
)
def _v_t1_lmi() -> Verdict:
    g = symbolic_problem()
    parts = [
        (
            "general n",
            verify_schur_complement(
                _general_block_rows(g, -g.gamma1 * g.I),
                1,
                theorem1_lines(g)["final"],
                symmetric=g.symmetric,
            ),
        )
    ]
    for n, m in SIZES:
        pb = symbolic_problem(n, m)
        blk = theorem1_lmi(pb)
        parts.append(
            (f"n={n}, m={m}", verify_schur_complement(blk, n, theorem1_lines(pb)["final"]))
        )
    return _combine(parts)


def _st_gain() -> tuple[Statement, ...]:
    g = _G()
    K = g.K_next
    blk = sp.BlockMatrix([[g.zeta * g.I, K.T], [K, sp.Identity(g.m)]])
    return (
        Statement(
            sp.latex(blk) + r" \succeq 0",
            "⇔",
            sp.latex(g.zeta * g.I - K.T * K) + r" \succeq 0",
            "Eqs. (21), (28) corrected (erratum E6)",
        ),
    )


@_register(
    "gain_bound_schur",
    "Eqs. (21) and (28) [Eq:general_bound_cond, Eq:frequent_bound_cond] as corrected by erratum E6",
    KIND_SCHUR,
    "[[ζI, K^T], [K, I]] ⪰ 0 ⇔ ζI - K^TK ⪰ 0, i.e. ||K_{i+1}||_2 <= √ζ.",
    _st_gain,
)
def _v_gain() -> Verdict:
    g = symbolic_problem()
    Kg = g.K_next
    parts = [
        (
            "general n",
            verify_schur_complement(
                [[g.zeta * g.I, Kg.T], [Kg, sp.Identity(g.m)]],
                1,
                g.zeta * g.I - Kg.T * Kg,
                definite="positive",
                symmetric=g.symmetric,
            ),
        )
    ]
    for n, m in SIZES:
        pb = symbolic_problem(n, m)
        K = pb.K_next
        blk = gain_bound_lmi(pb)
        parts.append(
            (
                f"n={n}, m={m}",
                verify_schur_complement(blk, n, pb.zeta * pb.I - K.T * K, definite="positive"),
            )
        )
    return _combine(parts)


def _st_alpha_twice() -> tuple[Statement, ...]:
    L = theorem1_lines(_G())
    return (
        Statement(L["line3"], "≠", L["line4_printed"], "printed (αP twice)"),
        Statement(L["line3"], "=", L["line4"], "corrected"),
    )


@_register(
    "erratum_split_alpha_twice",
    "Theorem 1 proof line 4 (eq:the1:Vdot1; '+' missing before the second αP_i) and Theorem 2 "
    "proof line 4 (printed '+ αP_i' in both brackets)",
    KIND_ERRATUM,
    "With αP_i in both brackets, line 4 exceeds line 3 by exactly αP_i; with one αP_i it "
    "is an identity.",
    _st_alpha_twice,
)
def _v_alpha_twice() -> Verdict:
    def one(pb: SymbolicProblem) -> Verdict:
        L = theorem1_lines(pb)
        return _combine(
            [
                _expect_failure(
                    "printed line 4",
                    verify_equality(L["line3"], L["line4_printed"], symmetric=pb.symmetric),
                ),
                (
                    "printed - corrected = αP",
                    verify_equality(
                        L["line4_printed"] - L["line4"], pb.alpha * pb.P, symmetric=pb.symmetric
                    ),
                ),
                (
                    "corrected line 4",
                    verify_equality(L["line3"], L["line4"], symmetric=pb.symmetric),
                ),
            ]
        )

    return _general_and_explicit(one)


def _st_erratum5() -> tuple[Statement, ...]:
    g = _G()
    U = sp.MatrixSymbol("U", g.n, g.n)
    G2 = (g.B * g.K_next).T * (g.B * g.K_next) / g.gamma2
    return (
        Statement(
            r"\text{printed } (3,3) = -\tfrac{\gamma_1}{\beta^2}I",
            "⇔",
            U + G2 + g.beta**4 / g.gamma1 * g.I,
            r"$\preceq 0$ ($\beta^4/\gamma_1$)",
        ),
        Statement(
            r"\text{corrected } (3,3) = -\gamma_1 I",
            "⇔",
            U + G2 + g.beta**2 / g.gamma1 * g.I,
            r"$\preceq 0$ ($\beta^2/\gamma_1$)",
        ),
    )


@_register(
    "erratum5_general_lmi_third_block",
    "Erratum E5; Eq. (20) [Eq:general_stable_cond], third block row/column",
    KIND_ERRATUM,
    "The printed block [β; 0; -(γ1/β²)I] has Schur complement with β⁴/γ1, not the β²/γ1 "
    "that Theorem 1 needs; [βI; 0; -γ1 I] gives exactly the theorem's condition.",
    _st_erratum5,
)
def _v_erratum5() -> Verdict:
    g = symbolic_problem()
    final_g = theorem1_lines(g)["final"]
    parts = [
        _expect_failure(
            "general n: printed block ⇔ Theorem 1 condition",
            verify_schur_complement(
                _general_block_rows(g, -g.gamma1 / g.beta**2 * g.I),
                1,
                final_g,
                symmetric=g.symmetric,
            ),
        ),
        (
            "general n: printed block ⇔ condition with β⁴/γ1",
            verify_schur_complement(
                _general_block_rows(g, -g.gamma1 / g.beta**2 * g.I),
                1,
                final_g + (g.beta**4 - g.beta**2) / g.gamma1 * g.I,
                symmetric=g.symmetric,
            ),
        ),
        (
            "general n: corrected block ⇔ Theorem 1 condition",
            verify_schur_complement(
                _general_block_rows(g, -g.gamma1 * g.I), 1, final_g, symmetric=g.symmetric
            ),
        ),
    ]
    for n, m in SIZES:
        pb = symbolic_problem(n, m)
        final = theorem1_lines(pb)["final"]
        printed = _general_block(pb, -pb.gamma1 / pb.beta**2 * pb.I)
        corrected = _general_block(pb, -pb.gamma1 * pb.I)
        beta4 = final + (pb.beta**4 - pb.beta**2) / pb.gamma1 * pb.I
        parts += [
            _expect_failure(
                f"n={n}: printed block ⇔ Theorem 1 condition",
                verify_schur_complement(printed, n, final),
            ),
            (
                f"n={n}: printed block ⇔ condition with β⁴/γ1",
                verify_schur_complement(printed, n, beta4),
            ),
            (
                f"n={n}: corrected block ⇔ Theorem 1 condition",
                verify_schur_complement(corrected, n, final),
            ),
        ]
    return _combine(parts)


def _st_erratum6() -> tuple[Statement, ...]:
    g = _G()
    return (
        Statement(
            r"\begin{bmatrix}\zeta & K^T\\ K^T & -I\end{bmatrix}",
            "⪯",
            "0",
            "printed: blocks do not fit for n ≥ 2; for n = m = 1 it means ζ + k² ≤ 0",
        ),
        Statement(
            sp.BlockMatrix([[g.zeta * g.I, g.K_next.T], [g.K_next, sp.Identity(g.m)]]),
            "⪰",
            "0",
            r"corrected $\iff K^TK \preceq \zeta I$",
        ),
    )


@_register(
    "erratum6_gain_bound_block",
    "Erratum E6; Eqs. (21) and (28) [Eq:general_bound_cond, Eq:frequent_bound_cond]",
    KIND_ERRATUM,
    "The printed [[ζ, K^T], [K^T, -I]] ⪯ 0 cannot be assembled for n ≥ 2 (any m), and in the "
    "scalar case it means ζ + k² ≤ 0 (infeasible for ζ > 0, so it bounds nothing); the "
    "corrected [[ζI, K^T], [K, I]] ⪰ 0 ⇔ ζI - K^TK ⪰ 0.",
    _st_erratum6,
)
def _v_erratum6() -> Verdict:
    parts = []
    for n, m in SIZES:
        pb = symbolic_problem(n, m)
        K = pb.K_next
        try:
            _blocks([[sp.Matrix([[pb.zeta]]), K.T], [K.T, -sp.eye(m)]])
            v = Verdict(False, 1.0, "the printed block could be assembled")
        except ShapeError as exc:
            v = Verdict(True, 0.0, f"ShapeError: {exc}")
        parts.append((f"n={n}, m={m}: printed block is dimensionally inconsistent", v))
        blk = _blocks([[pb.zeta * pb.I, K.T], [K, sp.eye(m)]])
        parts.append(
            (
                f"n={n}, m={m}: corrected block",
                verify_schur_complement(blk, n, pb.zeta * pb.I - K.T * K, definite="positive"),
            )
        )
    k = sp.Symbol("k", real=True)
    z = _ZETA
    printed1 = sp.Matrix([[z, k], [k, -1]])
    parts.append(
        (
            "n=m=1: printed ⪯ 0 ⇔ ζ + k² ⪯ 0",
            verify_schur_complement(printed1, 1, sp.Matrix([[z + k**2]])),
        )
    )
    infeasible = (z + k**2).is_positive is True
    parts.append(
        (
            "n=m=1: ζ + k² > 0 for ζ > 0, so the printed LMI is infeasible for every k",
            Verdict(infeasible, 0.0 if infeasible else 1.0, "sign from assumptions"),
        )
    )
    return _combine(parts)
