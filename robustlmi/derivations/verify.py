"""The verification helpers: equalities, PSD certificates, termwise and Schur-complement proofs.

Each helper returns a :class:`~robustlmi.derivations.framework.Verdict`; none raises for a
false statement. :func:`maximize_symbolic` is Definition 1, Eqs. (25)-(26) [def:maximize],
for a state of known signs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import reduce
from typing import Any

import numpy as np
import sympy as sp
from sympy.core.function import AppliedUndef

from .framework import Verdict
from .problem import _SEED, _blocks

__all__ = [
    "maximize_symbolic",
    "verify_equality",
    "verify_nonnegative",
    "verify_psd_certificate",
    "verify_schur_complement",
]


def _is_matrix_expr(obj: Any) -> bool:
    return isinstance(obj, sp.MatrixExpr) and not isinstance(obj, sp.MatrixBase)


def _random_value(sym: Any, rng: np.random.Generator) -> float:
    if getattr(sym, "is_nonnegative", None) or getattr(sym, "is_positive", None):
        return float(rng.uniform(0.5, 2.0))
    return float(rng.uniform(-2.0, 2.0))


def _numeric_magnitude(exprs: Sequence[Any], seed: int = _SEED) -> float:
    """Frobenius norm of scalar expressions at a random point respecting assumptions."""
    rng = np.random.default_rng(seed)
    total = 0.0
    try:
        subs: dict[Any, float] = {}
        for e in exprs:
            e = sp.sympify(e)
            for d in sorted(e.atoms(sp.Derivative), key=str):
                subs.setdefault(d, float(rng.uniform(-2, 2)))
            for f in sorted(e.atoms(AppliedUndef), key=str):
                subs.setdefault(f, float(rng.uniform(-2, 2)))
            for s in sorted(e.free_symbols, key=str):
                subs.setdefault(s, _random_value(s, rng))
        for e in exprs:
            value = complex(sp.N(sp.sympify(e).xreplace(subs)))
            total += abs(value) ** 2
    except (TypeError, ValueError):
        return math.nan
    return math.sqrt(total)


def _matrix_expr_residual(expr: Any, symmetric: Sequence[Any], seed: int = _SEED) -> float:
    """Norm of a matrix expression at random matrices (n = 3, m = 2)."""
    rng = np.random.default_rng(seed)
    try:
        msyms = sorted(expr.atoms(sp.MatrixSymbol), key=str)
        dims: dict[Any, int] = {}
        shape_syms = [d for M in msyms for d in M.shape] + list(expr.shape)
        shape_syms += [s for s in expr.free_symbols if getattr(s, "is_integer", False)]
        for d in shape_syms:
            if isinstance(d, sp.Symbol):
                dims[d] = 3 if d.name == "n" else 2
        rep: dict[Any, Any] = dict(dims)
        sym_names = {S.name for S in symmetric}
        for M in msyms:
            r, c = (int(sp.sympify(s).xreplace(dims)) for s in M.shape)
            val = rng.standard_normal((r, c))
            if M.name in sym_names and r == c:
                val = (val + val.T) / 2
            rep[M] = sp.ImmutableMatrix(val)
        for s in sorted(expr.free_symbols, key=str):
            if isinstance(s, sp.Symbol) and s not in dims:
                rep.setdefault(s, _random_value(s, rng))
        value = sp.Matrix(expr.xreplace(rep).doit())
        return float(math.sqrt(sum(abs(complex(sp.N(v))) ** 2 for v in value)))
    except Exception:
        return math.nan


def _reduce_matrix_expr(expr: Any, symmetric: Sequence[Any]) -> Any:
    """Expand a matrix expression and apply ``S^T = S`` for the symmetric symbols."""
    red = sp.expand(expr.doit())
    if symmetric:
        rep = {sp.Transpose(S): S for S in symmetric}
        for _ in range(2):
            red = sp.expand(red.xreplace(rep).doit())
    return red


def _is_zero_matrix_expr(red: Any) -> bool:
    return bool(getattr(red, "is_ZeroMatrix", False)) or red == 0


def _reduce_scalar(e: Any, method: str) -> Any:
    r = sp.expand(e)
    if r == 0 or method == "expand":
        return r
    r = sp.cancel(sp.together(r))
    if r == 0 or method == "cancel":
        return r
    return sp.simplify(r)


def verify_equality(
    lhs: Any,
    rhs: Any,
    *,
    symmetric: Sequence[Any] = (),
    method: str = "expand",
    seed: int = _SEED,
) -> Verdict:
    r"""Prove ``lhs == rhs`` symbolically.

    Parameters
    ----------
    lhs, rhs : sympy expression, explicit sympy Matrix, or matrix expression
        Both sides, computed independently by the caller.
    symmetric : sequence of MatrixSymbol
        For matrix expressions: symbols ``S`` with ``S^T = S``.
    method : {"expand", "cancel", "simplify"}
        Strongest simplification allowed on each entry of ``lhs - rhs``. ``"expand"`` is
        enough for polynomial identities, ``"cancel"`` for rational functions.
    seed : int
        Seed of the random point used to report the residual of a failing equality.

    Returns
    -------
    Verdict
        Passed iff every entry of ``lhs - rhs`` reduces to exactly 0. A failing verdict
        carries the Frobenius norm of ``lhs - rhs`` at a random point as residual. A false
        statement is a failing verdict, not an exception.

    Notes
    -----
    A statement that is only numerically zero is reported as a failure: the check must
    be an exact identity.

    .. math:: \mathrm{lhs} - \mathrm{rhs} \equiv 0.

    References
    ----------
    Ngo & Godtliebsen, every ``=`` line of the proofs of Lemma 1, Theorem 1 and Theorem 2.

    Examples
    --------
    >>> import sympy as sp
    >>> x = sp.Symbol("x")
    >>> verify_equality((x + 1) ** 2, x**2 + 2 * x + 1).passed
    True
    >>> verify_equality((x + 1) ** 2, x**2 + 1).passed
    False
    """
    if _is_matrix_expr(lhs) or _is_matrix_expr(rhs):
        if lhs.shape != rhs.shape:
            return Verdict(False, math.inf, f"shape mismatch {lhs.shape} vs {rhs.shape}")
        red = _reduce_matrix_expr(lhs - rhs, symmetric)
        if _is_zero_matrix_expr(red):
            return Verdict(True, 0.0, "lhs - rhs = 0 by matrix-symbol algebra (general n)")
        res = _matrix_expr_residual(red, symmetric, seed)
        text = sp.sstr(red)
        return Verdict(False, res, f"lhs - rhs = {text[:300]}")
    is_mat = isinstance(lhs, sp.MatrixBase) or isinstance(rhs, sp.MatrixBase)
    if is_mat:
        L, R = sp.Matrix(lhs), sp.Matrix(rhs)
        if L.shape != R.shape:
            return Verdict(False, math.inf, f"shape mismatch {L.shape} vs {R.shape}")
        entries = list(L - R)
        where = f"all {len(entries)} entries ({L.shape[0]}x{L.shape[1]})"
    else:
        entries = [sp.sympify(lhs) - sp.sympify(rhs)]
        where = "the scalar difference"
    nonzero = [r for r in (_reduce_scalar(e, method) for e in entries) if r != 0]
    if not nonzero:
        return Verdict(True, 0.0, f"{where} of lhs - rhs reduce to 0 ({method})")
    res = _numeric_magnitude(nonzero, seed)
    text = sp.sstr(nonzero[0])
    return Verdict(False, res, f"{len(nonzero)} nonzero entries of lhs - rhs, e.g. {text[:300]}")


def _is_real_matrix(G: Any) -> bool:
    if _is_matrix_expr(G):
        return True  # matrix symbols are real by the convention of this module
    return all(sp.sympify(e).is_real is True for e in sp.Matrix(G))


def _add_all(terms: Sequence[Any]) -> Any:
    return reduce(lambda a, b: a + b, terms)


def verify_psd_certificate(
    lower: Any,
    upper: Any,
    gram: Sequence[tuple[Any, Any]] = (),
    assumed: Sequence[tuple[Any, Any, str]] = (),
    *,
    symmetric: Sequence[Any] = (),
    method: str = "expand",
) -> Verdict:
    r"""Prove ``lower ⪯ upper`` by a certificate.

    Parameters
    ----------
    lower, upper : matrices or matrix expressions
        The two sides of the inequality.
    gram : sequence of (weight, G)
        Gram terms ``weight * G G^T``: PSD because ``v^T G G^T v = ||G^T v||^2 >= 0``
        for real ``G``, and ``weight >= 0`` must follow from the symbol assumptions.
    assumed : sequence of (weight, S, reason)
        Terms ``weight * S`` where ``S ⪰ 0`` (or ``x^T S x >= 0`` on an orthant) is a
        hypothesis proved elsewhere; ``reason`` names it.
    symmetric : sequence of MatrixSymbol
        Passed to :func:`verify_equality`.
    method : str
        Passed to :func:`verify_equality`.

    Returns
    -------
    Verdict
        Passed iff the identity ``upper - lower = Σ w G G^T + Σ v S`` holds exactly, every
        weight is provably non-negative and every Gram factor is real. A certificate that
        does not check is a failing verdict, not an exception.

    Notes
    -----
    .. math:: U - L = \sum_k w_k G_k G_k^{T} + \sum_l v_l S_l,
       \quad w_k, v_l \ge 0,\ S_l \succeq 0 \ \Longrightarrow\ L \preceq U.

    References
    ----------
    Ngo & Godtliebsen, Lemma 2 and the inequalities (40)-(42), (46)-(47).

    Examples
    --------
    Lemma 2 at ``n = 2``, certified by the Gram term ``(E - F)(E - F)^T``:

    >>> from robustlmi.derivations import symbolic_matrix
    >>> E = symbolic_matrix("e", 2, 1); F = symbolic_matrix("f", 2, 1)
    >>> verify_psd_certificate(E * F.T + F * E.T, E * E.T + F * F.T, gram=[(1, E - F)]).passed
    True
    """
    if not gram and not assumed:
        return Verdict(False, math.inf, "empty certificate")
    problems: list[str] = []
    terms: list[Any] = []
    for w, G in gram:
        w = sp.sympify(w)
        if w.is_nonnegative is not True:
            problems.append(f"Gram weight {w} is not provably >= 0")
        if not _is_real_matrix(G):
            problems.append("a Gram factor is not provably real")
        terms.append(w * G * G.T)
    reasons = []
    for w, S, reason in assumed:
        w = sp.sympify(w)
        if w.is_nonnegative is not True:
            problems.append(f"weight {w} of an assumed-PSD term is not provably >= 0")
        terms.append(w * S)
        reasons.append(reason)
    ident = verify_equality(upper - lower, _add_all(terms), symmetric=symmetric, method=method)
    if problems or not ident.passed:
        return Verdict(False, ident.residual or 1.0, "; ".join(problems + [ident.detail]))
    text = f"upper - lower = {len(gram)} Gram term(s) w*G*G^T (w >= 0, G real)"
    if reasons:
        text += " + assumed PSD: " + "; ".join(reasons)
    return Verdict(True, 0.0, f"{text}; identity: {ident.detail}")


def verify_nonnegative(expr: Any) -> Verdict:
    r"""Prove ``expr >= 0`` termwise from the symbol assumptions.

    Parameters
    ----------
    expr : sympy expression
        Typically a polynomial in non-negative symbols.

    Returns
    -------
    Verdict
        Passed iff every monomial of ``expand(expr)`` is provably non-negative
        (``is_nonnegative``). The residual of a failure is the number of monomials that
        are not. An unprovable sign is a failing verdict, not an exception.

    Notes
    -----
    This is the termwise sign argument of Lemma 3:

    .. math:: \sum_k c_k\, t^{\alpha_k} \ge 0 \quad\text{if } c_k \ge 0,\ t \ge 0.

    References
    ----------
    Ngo & Godtliebsen, proof of Lemma 3, Eq. (44).

    Examples
    --------
    >>> import sympy as sp
    >>> t = sp.Symbol("t", nonnegative=True)
    >>> verify_nonnegative(t**2 + 3 * t).passed, verify_nonnegative(t - 1).passed
    (True, False)
    """
    e = sp.expand(expr)
    terms = sp.Add.make_args(e)
    bad = [t for t in terms if t.is_nonnegative is not True]
    if not bad:
        return Verdict(True, 0.0, f"{len(terms)} monomial(s), each provably >= 0")
    return Verdict(
        False,
        float(len(bad)),
        f"{len(bad)} of {len(terms)} monomials not provably >= 0, e.g. {sp.sstr(bad[0])}",
    )


def verify_schur_complement(
    block: Any,
    k: int,
    expected: Any,
    *,
    definite: str = "negative",
    symmetric: Sequence[Any] = (),
    method: str = "expand",
) -> Verdict:
    r"""Prove that a block LMI is equivalent to a given Schur complement.

    Parameters
    ----------
    block : sympy Matrix, or list of block rows of matrix expressions
        ``M = [[U, S^T], [S, W]]``. Either an explicit symmetric matrix, or (general ``n``)
        a list of block rows ``[[U, S_1^T, ...], [S_1, W_1, 0, ...], ...]`` whose diagonal
        blocks ``W_j`` are scalar multiples of an identity.
    k : int
        Explicit matrix: size of the leading block ``U``. Block rows: must be 1.
    expected : matrix or matrix expression
        The claimed Schur complement ``U - S^T W^{-1} S`` (computed by the caller from
        the paper, independently of ``block``).
    definite : {"negative", "positive"}
        ``W`` must be diagonal with provably negative (for ``M ⪯ 0``) or positive
        (for ``M ⪰ 0``) entries.
    symmetric : sequence of MatrixSymbol
        Symmetric matrix symbols (general form only).
    method : str
        Passed to :func:`verify_equality`.

    Returns
    -------
    Verdict
        Passed iff ``M`` is symmetric, ``W`` is definite and ``T^T M T = diag(expected, W)``
        for ``T = [[I, 0], [-W^{-1} S, I]]``. A wrong complement is a failing verdict, not
        an exception.

    Notes
    -----
    ``T`` is unit lower-triangular, hence invertible, so by Sylvester's law of inertia

    .. math:: M \preceq 0 \iff U - S^{T} W^{-1} S \preceq 0 \quad (W \prec 0).

    References
    ----------
    Ngo & Godtliebsen, Eqs. (20), (21), (27), (28) as corrected by errata E5 and E6.

    Examples
    --------
    >>> import sympy as sp
    >>> c = sp.Symbol("c", positive=True); u, v = sp.symbols("u v", real=True)
    >>> M = sp.Matrix([[u, v], [v, -c]])
    >>> verify_schur_complement(M, 1, sp.Matrix([[u + v**2 / c]])).passed
    True
    """
    if isinstance(block, (list, tuple)):
        return _schur_blocks(block, expected, definite, symmetric, method)
    M = sp.Matrix(block)
    N = M.shape[0]
    if M.shape[0] != M.shape[1] or not 0 < k < N:
        return Verdict(False, math.inf, f"bad block shape {M.shape} for k={k}")
    sym = verify_equality(M, M.T)
    if not sym.passed:
        return Verdict(False, sym.residual, "block matrix is not symmetric: " + sym.detail)
    S, W = M[k:, :k], M[k:, k:]
    off = [W[i, j] for i in range(N - k) for j in range(N - k) if i != j and W[i, j] != 0]
    sign_ok = [_definite(W[i, i], definite) for i in range(N - k)]
    if off or not all(sign_ok):
        return Verdict(False, math.inf, f"W is not diagonal and {definite} definite")
    W_inv = sp.diag(*[1 / W[i, i] for i in range(N - k)])
    T = _blocks([[sp.eye(k), sp.zeros(k, N - k)], [-W_inv * S, sp.eye(N - k)]])
    congr = T.T * M * T
    expected = sp.Matrix(expected)
    if expected.shape != (k, k):
        return Verdict(False, math.inf, f"expected Schur complement must be {k}x{k}")
    target = sp.diag(expected, W)
    v = verify_equality(congr, target, method=method)
    if not v.passed:
        return Verdict(False, v.residual, "T^T M T != diag(expected, W): " + v.detail)
    sign = "⪯" if definite == "negative" else "⪰"
    return Verdict(
        True,
        0.0,
        f"T^T M T = diag(expected, W), W {definite} definite diagonal, so "
        f"M {sign} 0 <=> expected {sign} 0 ({N}x{N} block)",
    )


def _definite(w: Any, definite: str) -> bool:
    w = sp.sympify(w)
    return (w.is_negative if definite == "negative" else w.is_positive) is True


def _schur_blocks(
    rows: Sequence[Sequence[Any]],
    expected: Any,
    definite: str,
    symmetric: Sequence[Any],
    method: str,
) -> Verdict:
    """General-n Schur complement by block congruence (sympy block_collapse)."""
    N = len(rows)
    if N < 2 or any(len(r) != N for r in rows):
        return Verdict(False, math.inf, "block rows must form a square block matrix")
    # symmetry of the block matrix
    for i in range(N):
        for j in range(i + 1, N):
            v = verify_equality(rows[i][j], rows[j][i].T, symmetric=symmetric, method=method)
            if not v.passed:
                return Verdict(False, v.residual, f"block ({i},{j}) != block ({j},{i})^T")
    coeffs = []
    for j in range(1, N):
        for i in range(1, N):
            if i != j and not _is_zero_matrix_expr(sp.sympify(rows[i][j])):
                return Verdict(False, math.inf, "W is not block diagonal")
        c, rest = sp.sympify(rows[j][j]).as_coeff_mmul()
        if not isinstance(sp.sympify(rest).doit(), sp.Identity) or not _definite(c, definite):
            return Verdict(False, math.inf, f"W block {j} is not c*I with c {definite}")
        coeffs.append(c)
    sizes = [rows[j][j].shape[0] for j in range(N)]
    sizes[0] = rows[0][0].shape[0]
    T_rows = []
    for i in range(N):
        row = []
        for j in range(N):
            if i == j:
                row.append(sp.Identity(sizes[i]))
            elif j == 0 and i > 0:
                row.append(-rows[i][0] / coeffs[i - 1])
            else:
                row.append(sp.ZeroMatrix(sizes[i], sizes[j]))
        T_rows.append(row)
    T = sp.BlockMatrix(T_rows)
    congr = sp.block_collapse(T.T * sp.BlockMatrix([list(r) for r in rows]) * T)
    for i in range(N):
        for j in range(N):
            if i == j:
                want = expected if i == 0 else rows[i][i]
            else:
                want = sp.ZeroMatrix(sizes[i], sizes[j])
            v = verify_equality(congr.blocks[i, j], want, symmetric=symmetric, method=method)
            if not v.passed:
                return Verdict(False, v.residual, f"T^T M T block ({i},{j}): {v.detail}")
    sign = "⪯" if definite == "negative" else "⪰"
    return Verdict(
        True,
        0.0,
        f"T^T M T = diag(expected, W) by block algebra (general n), W = diag(c_j I) with "
        f"c_j {definite}, so M {sign} 0 <=> expected {sign} 0",
    )


def maximize_symbolic(lower: Any, upper: Any, x: Any) -> sp.Matrix:
    r"""Definition 1 (the ``maximize`` operator) on symbolic data.

    Parameters
    ----------
    lower, upper : sympy Matrix
        End points of the interval matrix.
    x : sequence
        A point whose products ``x_i x_j`` have a sign decidable by sympy.

    Returns
    -------
    sympy.Matrix
        ``C_ij = upper_ij`` if ``x_i x_j >= 0`` and ``lower_ij`` if ``x_i x_j < 0``.

    Notes
    -----
    .. math:: C_{ij} = \begin{cases} \max A_{ij} & x_i x_j \ge 0 \\
                                      \min A_{ij} & x_i x_j < 0 \end{cases}

    References
    ----------
    Ngo & Godtliebsen, Definition 1, Eqs. (25)-(26).

    Raises
    ------
    ValueError
        If the sign of some ``x_i x_j`` cannot be decided from the symbol assumptions.

    Examples
    --------
    >>> import sympy as sp
    >>> maximize_symbolic(sp.zeros(2), sp.ones(2), [1, -1])
    Matrix([
    [1, 0],
    [0, 1]])
    """
    lower, upper = sp.Matrix(lower), sp.Matrix(upper)
    n = lower.shape[0]
    xs = [sp.sympify(v) for v in x]
    C = sp.zeros(n, n)
    for i in range(n):
        for j in range(n):
            prod = sp.expand(xs[i] * xs[j])
            if prod.is_nonnegative is True:
                C[i, j] = upper[i, j]
            elif prod.is_negative is True:
                C[i, j] = lower[i, j]
            else:
                raise ValueError(f"sign of x_{i + 1} x_{j + 1} = {prod} is undecidable")
    return C
