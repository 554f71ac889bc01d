"""Checks of Lemma 3 (Eq. (43)) and of the orthant bounds of Theorem 2 (erratum E10).

* ``lemma3_termwise`` and ``erratum_lemma3_middle_step``: Lemma 3 by the termwise argument,
  and the printed middle step of Eq. (44), which is false;
* ``orthant_dPdPT_bound``, ``orthant_bound_is_local``, ``orthant_bound_tie_rule``:
  ``ΔPΔP^T ≤ ΔP_max ΔP_max^T`` along ``x`` in its orthant only (erratum E10), and Definition
  1's tie rule at a state with a zero entry.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable
from typing import Any

import sympy as sp

from .beta import _split_interval
from .framework import (
    KIND_ERRATUM,
    KIND_TERMWISE,
    Statement,
    Verdict,
    _combine,
    _expect_failure,
    _register,
)
from .problem import _scalar, _vector, symbolic_matrix
from .verify import maximize_symbolic, verify_equality, verify_nonnegative

__all__: list[str] = []


def _st_lemma3() -> tuple[Statement, ...]:
    return (
        Statement(r"x^TAx", "≤", r"x^TCx", r"$C = \mathrm{maximize}(A, x)$, Eq. (43)"),
        Statement(
            r"(c_{ij} - a_{ij})x_ix_j",
            "≥",
            "0",
            r"each term: $c_{ij} = \max$ if $x_ix_j \ge 0$, else $\min$",
        ),
    )


@_register(
    "lemma3_termwise",
    "Lemma 3, Eq. (43) [lemma_matrix_maximize] and proof Eq. (44); Definition 1, "
    "Eqs. (25)-(26) [def:maximize]",
    KIND_TERMWISE,
    "For every sign pattern of x in {-,0,+}^n (n = 2, 3; ties included) and every A in "
    "[lower, upper]: x^TCx - x^TAx = Σ (c_ij - a_ij)x_ix_j with each term provably >= 0.",
    _st_lemma3,
)
def _v_lemma3() -> Verdict:
    parts = []
    for n in (2, 3):
        Lo = symbolic_matrix("lo", n, n)  # lower end points (any real)
        W = symbolic_matrix("w", n, n, nonnegative=True)  # A - lower >= 0
        Vs = symbolic_matrix("v", n, n, nonnegative=True)  # upper - A >= 0
        A, Up = Lo + W, Lo + W + Vs
        t = _vector("t", n, positive=True)
        patterns, terms_ok, bad = 0, 0, []
        for s in itertools.product((1, 0, -1), repeat=n):
            x = sp.Matrix([s[i] * t[i] for i in range(n)])
            C = maximize_symbolic(Lo, Up, x)
            diff = _scalar(x.T * C * x - x.T * A * x)
            terms = [(C[i, j] - A[i, j]) * x[i] * x[j] for i in range(n) for j in range(n)]
            v_sum = verify_equality(diff, sum(terms))
            vs = [verify_nonnegative(term) for term in terms]
            patterns += 1
            terms_ok += sum(v.passed for v in vs)
            if not v_sum.passed or not all(vs):
                bad.append(s)
        ok = not bad
        parts.append(
            (
                f"n={n}",
                Verdict(
                    ok,
                    0.0 if ok else float(len(bad)),
                    f"{patterns} sign patterns, {terms_ok} terms proved >= 0"
                    if ok
                    else f"failed sign patterns {bad[:3]}",
                ),
            )
        )
    return _combine(parts, "A = lower + W, upper = A + V with W, V >= 0; x_i = s_i t_i, t_i > 0")


def _st_lemma3_middle() -> tuple[Statement, ...]:
    return (
        Statement(
            r"\sum_{ij} |a_{ij}x_ix_j|",
            "≠",
            r"\sum_{ij} c_{ij}x_ix_j",
            "printed middle step of Eq. (44)",
        ),
        Statement(r"x^TAx", "≤", r"x^TCx", "the conclusion still holds (lemma3_termwise)"),
    )


@_register(
    "erratum_lemma3_middle_step",
    "Lemma 3 proof, Eq. (44): the printed middle equality Σ|a_ij x_i x_j| = Σ c_ij x_i x_j",
    KIND_ERRATUM,
    "On an exact example the printed middle equality is false (7/2 vs 3), while the "
    "conclusion x^TAx <= x^TCx holds; the valid argument is termwise (lemma3_termwise).",
    _st_lemma3_middle,
)
def _v_lemma3_middle() -> Verdict:
    lower = sp.Matrix([[-2, 0], [0, -1]])
    upper = sp.Matrix([[-1, 1], [1, 2]])
    A = sp.Matrix([[sp.Rational(-3, 2), sp.Rational(1, 2)], [sp.Rational(1, 2), 1]])
    x = sp.Matrix([1, 1])
    C = maximize_symbolic(lower, upper, x)
    abs_sum = sum(abs(A[i, j] * x[i] * x[j]) for i in range(2) for j in range(2))
    cxx = _scalar(x.T * C * x)
    inside = all(lower[i] <= A[i] <= upper[i] for i in range(4))
    return _combine(
        [
            ("A lies in [lower, upper]", Verdict(inside, 0.0 if inside else 1.0, "entrywise")),
            _expect_failure("printed Σ|a x x| = Σ c x x", verify_equality(abs_sum, cxx)),
            ("x^TAx <= x^TCx", verify_nonnegative(cxx - _scalar(x.T * A * x))),
        ],
        f"lower={lower.tolist()}, upper={upper.tolist()}, A={A.tolist()}, x=(1,1)",
    )


def _orthant_data(n: int) -> Iterable[tuple[tuple[int, ...], sp.Matrix, Any, Any, Any]]:
    """Sign patterns s, x = s∘t (t >= 0), dP, D and C = maximize([-D, D], s)."""
    dP, D = _split_interval(n)
    t = _vector("t", n, nonnegative=True)
    for s in itertools.product((1, -1), repeat=n):
        x = sp.Matrix([s[i] * t[i] for i in range(n)])
        C = maximize_symbolic(-D, D, s)  # Definition 1 at a point of the open orthant
        yield s, x, dP, D, C, t


def _orthant_gap_verdict(scale: Any = 1) -> Verdict:
    """x^T C C^T x - x^T dP dP^T x >= 0 on every closed orthant, n = 2, 3."""
    parts = []
    for n in (2, 3):
        bad, count = [], 0
        for s, x, dP, D, C, t in _orthant_data(n):
            CTx, dPTx = C.T * x, dP.T * x
            gap = _scalar(x.T * C * C.T * x - x.T * dP * dP.T * x)
            # certificate: ||C^T x||^2 - ||dP^T x||^2 = Σ_j (α_j - β_j)(α_j + β_j)
            alpha = [sum(D[i, j] * t[i] for i in range(n)) for j in range(n)]
            beta = [s[j] * dPTx[j] for j in range(n)]
            checks = [verify_nonnegative(scale * gap)]
            checks += [verify_equality(s[j] * CTx[j], alpha[j]) for j in range(n)]
            checks.append(
                verify_equality(
                    gap, sum((alpha[j] - beta[j]) * (alpha[j] + beta[j]) for j in range(n))
                )
            )
            checks += [verify_nonnegative(alpha[j] - beta[j]) for j in range(n)]
            checks += [verify_nonnegative(alpha[j] + beta[j]) for j in range(n)]
            count += 1
            if not all(checks):
                bad.append(s)
        ok = not bad
        parts.append(
            (
                f"n={n}",
                Verdict(
                    ok,
                    0.0 if ok else float(len(bad)),
                    f"{count} orthants: s_j (C^T x)_j = Σ_i D_ij |x_i|, "
                    "gap = Σ_j (α_j-β_j)(α_j+β_j) with both factors termwise >= 0"
                    if ok
                    else f"failed orthants {bad[:3]}",
                ),
            )
        )
    return _combine(parts, "dP = A+ - A-, D = A+ + A-, A± >= 0; C = maximize([-D, D], s)")


def _st_orthant() -> tuple[Statement, ...]:
    return (
        Statement(r"\left|(C^Tx)_j\right|", "=", r"\sum_i D_{ij}|x_i|", r"$x$ in the orthant s"),
        Statement(
            r"x^T\Delta P\Delta P^T x = \|\Delta P^T x\|^2",
            "≤",
            r"\|C^T x\|^2 = x^T C C^T x",
            r"$C = \Delta P_{\max} = \mathrm{maximize}(\Delta P, s)$",
        ),
    )


@_register(
    "orthant_dPdPT_bound",
    "Theorem 2 proof, Eqs. (46)-(47): ΔPΔP^T ≤ ΔP_max ΔP_max^T along x; erratum E10",
    KIND_TERMWISE,
    "On each closed orthant (n = 2, 3), with C = maximize(ΔP, x) for ΔP ∈ [-D, D]: "
    "|(C^T x)_j| = Σ_i D_ij|x_i| >= |(ΔP^T x)_j|, hence x^TΔPΔP^Tx <= x^TCC^Tx.",
    _st_orthant,
)
def _v_orthant() -> Verdict:
    return _orthant_gap_verdict()


def _st_local() -> tuple[Statement, ...]:
    gap = sp.Matrix([[0, 4], [4, 0]])
    return (
        Statement(
            r"CC^T - \Delta P\Delta P^T",
            "=",
            gap,
            r"$D = \mathbf{1}\mathbf{1}^T$, $\Delta P = [[1,-1],[-1,1]]$, $x \ge 0$",
        ),
        Statement(
            r"x^T(CC^T - \Delta P\Delta P^T)x = 8x_1x_2",
            "≥",
            "0",
            "on the orthant only; the matrix is indefinite",
        ),
    )


@_register(
    "orthant_bound_is_local",
    "Erratum E10 (frequent mode is local to an orthant); Theorem 2, Eqs. (46)-(47)",
    KIND_ERRATUM,
    "ΔPΔP^T ⪯ ΔP_max ΔP_max^T is not a matrix inequality: on an exact example CC^T - ΔPΔP^T "
    "is indefinite, although x^T(CC^T - ΔPΔP^T)x >= 0 on the orthant of x.",
    _st_local,
)
def _v_local() -> Verdict:
    D = sp.ones(2, 2)
    dP = sp.Matrix([[1, -1], [-1, 1]])
    C = maximize_symbolic(-D, D, (1, 1))
    gap = C * C.T - dP * dP.T
    t = _vector("t", 2, nonnegative=True)
    indefinite = gap.det().is_negative is True
    return _combine(
        [
            ("CC^T - ΔPΔP^T = [[0,4],[4,0]]", verify_equality(gap, sp.Matrix([[0, 4], [4, 0]]))),
            (
                "det < 0: indefinite, so no global ⪯",
                Verdict(indefinite, 0.0 if indefinite else 1.0, f"det = {gap.det()}"),
            ),
            ("x^T gap x >= 0 for x >= 0", verify_nonnegative(_scalar(t.T * gap * t))),
        ]
    )


def _st_tie() -> tuple[Statement, ...]:
    return (
        Statement(
            r"x^TC_{\mathrm{Def.1}}C_{\mathrm{Def.1}}^Tx = 8",
            "≤",
            r"x^T\Delta P\Delta P^Tx = 12",
            r"violated at $x = (1,-1,0)$ with the tie rule $x_ix_j = 0 \to \max$",
        ),
        Statement(
            r"C_s = \mathrm{maximize}(\Delta P, s),\ s = (1,-1,+1)",
            "⇒",
            r"x^T C_sC_s^T x = 12 \ge 12",
            r"read $\mathrm{sign}(0) = +1$",
        ),
    )


@_register(
    "orthant_bound_tie_rule",
    "Definition 1, Eq. (26) tie rule (x_i x_j >= 0 -> max) used in Theorem 2, Eqs. (46)-(47); "
    "erratum E10 formula |(C^T x)_j| = Σ_i D_ij |x_i|",
    KIND_ERRATUM,
    "At a state with a zero entry, Definition 1 applied literally at x can break the "
    "ΔPΔP^T bound (8 < 12 at x = (1,-1,0)); applying it at the orthant's sign vector "
    "s (sign(0) = +1) restores it. Lemma 3 itself is unaffected by ties.",
    _st_tie,
)
def _v_tie() -> Verdict:
    D = sp.ones(3, 3)
    v = sp.Matrix([1, -1, 1])
    dP = v * v.T  # symmetric, |dP| <= D
    x = sp.Matrix([1, -1, 0])
    C_def1 = maximize_symbolic(-D, D, x)
    C_s = maximize_symbolic(-D, D, (1, -1, 1))
    q = _scalar(x.T * dP * dP.T * x)
    q_def1 = _scalar(x.T * C_def1 * C_def1.T * x)
    q_s = _scalar(x.T * C_s * C_s.T * x)
    admissible = all(abs(dP[i]) <= D[i] for i in range(9))
    return _combine(
        [
            ("ΔP admissible", Verdict(admissible, 0.0, "|ΔP| <= D, ΔP = ΔP^T")),
            _expect_failure(
                "Definition 1 at x: x^TCC^Tx - x^TΔPΔP^Tx >= 0", verify_nonnegative(q_def1 - q)
            ),
            ("sign vector s: x^TCC^Tx - x^TΔPΔP^Tx >= 0", verify_nonnegative(q_s - q)),
            (
                "Lemma 3 with Definition 1 at x still holds",
                verify_nonnegative(_scalar(x.T * C_def1 * x - x.T * dP * x)),
            ),
        ],
        f"x^TΔPΔP^Tx = {q}, Definition 1 at x gives {q_def1}, sign vector gives {q_s}",
    )
