r"""Symbolic verification of every derivation in Ngo & Godtliebsen (a sympy registry).

This module is a self-contained registry of *checks*. Each check restates one step of the
paper (an ``=`` line, an ``⪯`` line, a Schur-complement equivalence, or one of the errata of
the docs' errata page, ``docs/errata.md``) as a sympy statement and verifies it:

* **Equalities** are proved by expanding ``lhs - rhs`` to zero, with generic symbolic
  matrices (every entry a free symbol) at ``n = 2`` and ``n = 3`` and, where plain
  matrix-symbol algebra suffices, with :class:`sympy.MatrixSymbol` for general ``n``.
* **Matrix inequalities** ``L ⪯ U`` are proved by exhibiting a certificate
  ``U - L = Σ_k w_k G_k G_k^T + Σ_l v_l S_l`` whose identity is checked symbolically; the
  Gram terms ``G G^T`` are PSD by construction, the weights are proved non-negative from the
  symbol assumptions, and every ``S_l`` is a hypothesis proved by another check.
* **Orthant (sign-pattern) inequalities** ``x^T L x ≤ x^T U x`` are proved termwise: with
  ``x_i = s_i t_i``, ``t_i ≥ 0`` and every interval written with non-negative slack symbols,
  the expanded difference is a sum of monomials each provably non-negative.
* **Schur complements** are proved by the congruence
  ``T^T M T = diag(U - S^T W^{-1} S, W)`` with ``T`` unit lower-triangular.
* The one step that is not an algebraic identity (Perron–Frobenius for ``β = ||D||_2``) is
  a seeded randomized numerical check and carries ``kind="numeric-randomized"``.

Run ``python -m robustlmi.derivations`` to verify all checks; the last line of the output
is ``N passed, M failed``. ``--latex PATH`` writes the statements as a Markdown page with
LaTeX math, ``--only NAME`` runs a single check.

The module imports only the standard library, NumPy and SymPy (no other ``robustlmi``
module), so the derivations can be audited independently of the implementation.

Notes
-----
Equation numbers are those of the numbered displays of ``paper/robust-rl-lmi.tex`` counted
in order (``equation`` environments; ``equation*`` displays are unnumbered), followed by the
LaTeX label in brackets, e.g. Eq. (32) [Eq:Lyapunov]. "Erratum Ek" means entry Ek of the
errata page of the docs, ``docs/errata.md``. In the proofs the paper writes both
:math:`\bar P_i` and :math:`\hat P_i` for the estimated kernel; both are :math:`\hat P` here.
Matrix names follow the paper: ``A, B, K_i, K_{i+1}, P, P_hat, dP (ΔP), Q, R``.

References
----------
.. [1] P. D. Ngo and F. Godtliebsen, "Data-Driven Robust Control Using Reinforcement
   Learning", ``paper/robust-rl-lmi.tex``.
.. [2] The errata page of the documentation, ``docs/errata.md`` (corrections to [1]).
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, replace
from functools import reduce
from pathlib import Path
from typing import Any

import numpy as np
import sympy as sp
from sympy.core.function import AppliedUndef
from sympy.matrices import ShapeError
from sympy.polys.matrices import DomainMatrix

__all__ = [
    "CHECKS",
    "KINDS",
    "KIND_CERTIFICATE",
    "KIND_ERRATUM",
    "KIND_IDENTITY",
    "KIND_NUMERIC",
    "KIND_SCHUR",
    "KIND_TERMWISE",
    "Check",
    "CheckResult",
    "Statement",
    "SymbolicProblem",
    "Verdict",
    "get_check",
    "main",
    "maximize_symbolic",
    "render_markdown",
    "run_all",
    "symbolic_matrix",
    "symbolic_problem",
    "theorem1_lines",
    "theorem2_lines",
    "verify_equality",
    "verify_nonnegative",
    "verify_psd_certificate",
    "verify_schur_complement",
]

KIND_IDENTITY = "symbolic-identity"
KIND_CERTIFICATE = "symbolic-certificate"
KIND_TERMWISE = "symbolic-termwise"
KIND_SCHUR = "symbolic-schur"
KIND_NUMERIC = "numeric-randomized"
KIND_ERRATUM = "erratum"
KINDS = (
    KIND_IDENTITY,
    KIND_CERTIFICATE,
    KIND_TERMWISE,
    KIND_SCHUR,
    KIND_NUMERIC,
    KIND_ERRATUM,
)

#: Explicit sizes ``(n, m)`` used for the generic symbolic matrices.
SIZES: tuple[tuple[int, int], ...] = ((2, 1), (3, 2))

_SEED = 20261213


# --------------------------------------------------------------------------------------
# Result types
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Verdict:
    """Outcome of one verification helper.

    Parameters
    ----------
    passed : bool
        Whether the statement was proved.
    residual : float
        0.0 when proved. Otherwise a magnitude of the failure: the Frobenius norm of
        ``lhs - rhs`` at a seeded random point for equalities, or the number of monomials
        that are not provably non-negative for termwise inequalities.
    detail : str
        Human-readable explanation.
    """

    passed: bool
    residual: float
    detail: str = ""

    def __bool__(self) -> bool:
        return self.passed


@dataclass(frozen=True)
class CheckResult:
    """Result of running one registered :class:`Check`.

    Parameters
    ----------
    name, reference, kind : str
        Copied from the check.
    passed : bool
        Whether every part of the check was proved.
    residual : float
        See :class:`Verdict`; 0.0 for a passing symbolic check.
    detail : str
        What was verified, at which sizes, and any corrections of the paper used.
    seconds : float
        Wall-clock time of the verification.
    """

    name: str
    reference: str
    passed: bool
    residual: float
    kind: str
    detail: str
    seconds: float = 0.0


@dataclass(frozen=True)
class Statement:
    r"""A displayable statement ``lhs relation rhs`` (for the docs).

    Parameters
    ----------
    lhs, rhs : sympy object or str
        Sympy expressions are rendered with :func:`sympy.latex`; strings are raw LaTeX.
    relation : str
        One of ``"="``, ``"⪯"``, ``"⪰"``, ``"≤"``, ``"≥"``, ``"≠"``, ``"⇔"``.
    note : str
        Short explanation shown next to the formula.
    """

    lhs: Any
    relation: str
    rhs: Any
    note: str = ""

    _LATEX_REL = {
        "=": "=",
        "⪯": r"\preceq",
        "⪰": r"\succeq",
        "≤": r"\le",
        "≥": r"\ge",
        "≠": r"\neq",
        "⇔": r"\iff",
        "⇒": r"\Rightarrow",
        "<": "<",
    }

    def latex(self) -> str:
        """Return the statement as a LaTeX string.

        Returns
        -------
        str
            ``latex(lhs) rel latex(rhs)``.
        """

        def tex(obj: Any) -> str:
            return obj if isinstance(obj, str) else sp.latex(obj)

        return f"{tex(self.lhs)} {self._LATEX_REL[self.relation]} {tex(self.rhs)}"


@dataclass(frozen=True)
class Check:
    """One registered derivation check.

    Parameters
    ----------
    name : str
        Identifier, e.g. ``"theorem1_step3_split"``.
    reference : str
        Paper reference: equation, lemma or theorem number and the line of the proof.
    kind : str
        One of :data:`KINDS`.
    summary : str
        One-sentence description of what is proved.
    statement_builder : callable
        ``() -> tuple[Statement, ...]``: the statement in sympy (general-``n`` matrix
        symbols where possible), used for the docs.
    verifier : callable
        ``() -> Verdict``: builds the statement at the test sizes and proves it.
    """

    name: str
    reference: str
    kind: str
    summary: str
    statement_builder: Callable[[], Sequence[Statement]]
    verifier: Callable[[], Verdict]

    def statements(self) -> tuple[Statement, ...]:
        """Build the displayable statements.

        Returns
        -------
        tuple of Statement
        """
        return tuple(self.statement_builder())

    def verify(self) -> CheckResult:
        """Run the verification.

        Returns
        -------
        CheckResult
            An exception inside the verifier is reported as a failure, not raised.
        """
        start = time.perf_counter()
        try:
            verdict = self.verifier()
        except Exception as exc:  # a crashing check is a failing check
            verdict = Verdict(False, math.inf, f"exception: {type(exc).__name__}: {exc}")
        return CheckResult(
            name=self.name,
            reference=self.reference,
            passed=bool(verdict.passed),
            residual=float(verdict.residual),
            kind=self.kind,
            detail=verdict.detail,
            seconds=time.perf_counter() - start,
        )


def _combine(parts: Iterable[tuple[str, Verdict]], header: str = "") -> Verdict:
    """All parts must pass; residual is the largest part residual."""
    parts = list(parts)
    passed = all(v.passed for _, v in parts)
    residual = max((v.residual for _, v in parts), default=0.0)
    lines = [header] if header else []
    for label, v in parts:
        sub = v.detail.splitlines() or [""]
        lines.append(f"[{'ok' if v.passed else 'FAILED'}] {label}: {sub[0]}")
        lines.extend("    " + line for line in sub[1:])
    return Verdict(passed, 0.0 if passed else residual, "\n".join(lines))


def _expect_failure(label: str, verdict: Verdict) -> tuple[str, Verdict]:
    """Turn 'the printed statement is wrong' into a passing part."""
    if verdict.passed:
        return label, Verdict(False, 1.0, "expected the printed form to FAIL, but it holds")
    return label, Verdict(
        True, 0.0, f"printed form fails as expected (residual {verdict.residual:.4g})"
    )


# --------------------------------------------------------------------------------------
# Symbols
# --------------------------------------------------------------------------------------


def symbolic_matrix(
    name: str,
    rows: int,
    cols: int,
    *,
    symmetric: bool = False,
    nonnegative: bool = False,
    positive: bool = False,
) -> sp.Matrix:
    """A matrix whose entries are independent real symbols ``name_ij``.

    Parameters
    ----------
    name : str
        Prefix of the entry symbols.
    rows, cols : int
        Shape.
    symmetric : bool
        Use ``name_ij`` for both ``(i, j)`` and ``(j, i)``.
    nonnegative, positive : bool
        Extra sympy assumptions on every entry.

    Returns
    -------
    sympy.Matrix

    Raises
    ------
    ValueError
        If ``symmetric`` is asked for a non-square shape.

    Examples
    --------
    >>> M = symbolic_matrix("a", 2, 2, symmetric=True)
    >>> M.is_symmetric(), M.shape
    (True, (2, 2))
    """
    if symmetric and rows != cols:
        raise ValueError("a symmetric matrix must be square")
    assumptions: dict[str, bool] = {"real": True}
    if positive:
        assumptions["positive"] = True
    elif nonnegative:
        assumptions["nonnegative"] = True

    def entry(i: int, j: int) -> sp.Symbol:
        if symmetric and i > j:
            i, j = j, i
        return sp.Symbol(f"{name}_{i + 1}{j + 1}", **assumptions)

    return sp.Matrix(rows, cols, entry)


def _vector(name: str, n: int, **assumptions: bool) -> sp.Matrix:
    """Column vector of real symbols ``name_1 .. name_n``."""
    assumptions = {"real": True, **assumptions}
    return sp.Matrix([sp.Symbol(f"{name}_{i + 1}", **assumptions) for i in range(n)])


def _blocks(rows: Sequence[Sequence[Any]]) -> sp.Matrix:
    """Explicit block matrix (raises ShapeError when the blocks do not fit)."""
    return sp.Matrix.vstack(*[sp.Matrix.hstack(*[sp.Matrix(b) for b in row]) for row in rows])


@dataclass(frozen=True)
class SymbolicProblem:
    """The matrices of the paper as sympy objects.

    Parameters
    ----------
    n, m : int or sympy.Symbol
        State and input dimension (symbols for the general-``n`` form).
    A, B, K_i, K_next, P, P_hat, dP, Q, R : sympy matrices or matrix symbols
        As in the paper; ``K_next`` is :math:`K_{i+1}`, ``dP`` is :math:`\\Delta P_i`.
    I : identity of size n
    x : state vector
    alpha, beta, gamma1, gamma2, zeta : sympy.Symbol
        Positive scalars.
    symmetric : tuple
        Matrix symbols declared symmetric (general form only): their transposes are
        replaced by themselves before comparing.
    """

    n: Any
    m: Any
    A: Any
    B: Any
    K_i: Any
    K_next: Any
    P: Any
    P_hat: Any
    dP: Any
    Q: Any
    R: Any
    I: Any
    x: Any
    alpha: sp.Symbol
    beta: sp.Symbol
    gamma1: sp.Symbol
    gamma2: sp.Symbol
    zeta: sp.Symbol
    symmetric: tuple = ()

    @property
    def general(self) -> bool:
        """True for the matrix-symbol (general ``n``) form."""
        return not isinstance(self.n, int)


_ALPHA = sp.Symbol("alpha", positive=True)
_BETA = sp.Symbol("beta", positive=True)
_GAMMA1 = sp.Symbol("gamma_1", positive=True)
_GAMMA2 = sp.Symbol("gamma_2", positive=True)
_ZETA = sp.Symbol("zeta", positive=True)


def symbolic_problem(n: int | None = None, m: int | None = None) -> SymbolicProblem:
    r"""Build the paper's matrices symbolically.

    Parameters
    ----------
    n, m : int or None
        With ``n=None`` the matrices are :class:`sympy.MatrixSymbol` objects of symbolic
        size ``n x n`` / ``n x m`` (general ``n``). With integers, every entry is an
        independent real symbol and ``P, P_hat, dP, Q, R`` are symmetric.

    Returns
    -------
    SymbolicProblem

    Notes
    -----
    The plant is Eq. (1), :math:`\dot x = Ax + Bu`, with :math:`u = -K_{i+1}x` after the
    update; the estimated kernel is split as

    .. math:: P_i = \hat P_i + \Delta P_i .

    References
    ----------
    Ngo & Godtliebsen, Eq. (1), Eq. (17) and the statements of Theorems 1 and 2.

    Raises
    ------
    ValueError
        From sympy, for a negative size.

    Examples
    --------
    >>> pb = symbolic_problem(2, 1)
    >>> pb.B.shape, pb.K_next.shape
    ((2, 1), (1, 2))
    """
    scalars = {
        "alpha": _ALPHA,
        "beta": _BETA,
        "gamma1": _GAMMA1,
        "gamma2": _GAMMA2,
        "zeta": _ZETA,
    }
    if n is None:
        nn = sp.Symbol("n", integer=True, positive=True)
        mm = sp.Symbol("m", integer=True, positive=True)
        P = sp.MatrixSymbol("P", nn, nn)
        P_hat = sp.MatrixSymbol("Phat", nn, nn)
        dP = sp.MatrixSymbol(r"{\Delta P}", nn, nn)
        Q = sp.MatrixSymbol("Q", nn, nn)
        R = sp.MatrixSymbol("R", mm, mm)
        return SymbolicProblem(
            n=nn,
            m=mm,
            A=sp.MatrixSymbol("A", nn, nn),
            B=sp.MatrixSymbol("B", nn, mm),
            K_i=sp.MatrixSymbol("K_{i}", mm, nn),
            K_next=sp.MatrixSymbol("K_{i+1}", mm, nn),
            P=P,
            P_hat=P_hat,
            dP=dP,
            Q=Q,
            R=R,
            I=sp.Identity(nn),
            x=sp.MatrixSymbol("x", nn, 1),
            symmetric=(P, P_hat, dP, Q, R),
            **scalars,
        )
    if m is None:
        m = 1
    return SymbolicProblem(
        n=int(n),
        m=int(m),
        A=symbolic_matrix("a", n, n),
        B=symbolic_matrix("b", n, m),
        K_i=symbolic_matrix("k", m, n),
        K_next=symbolic_matrix("kn", m, n),
        P=symbolic_matrix("p", n, n, symmetric=True),
        P_hat=symbolic_matrix("ph", n, n, symmetric=True),
        dP=symbolic_matrix("dp", n, n, symmetric=True),
        Q=symbolic_matrix("q", n, n, symmetric=True),
        R=symbolic_matrix("r", m, m, symmetric=True),
        I=sp.eye(n),
        x=_vector("x", n),
        **scalars,
    )


def _frequent_symbols(pb: SymbolicProblem) -> tuple[Any, Any]:
    """``C = ΔP_max`` and ``H_i`` of Theorem 2 as free symmetric matrices."""
    if pb.general:
        return sp.MatrixSymbol("C", pb.n, pb.n), sp.MatrixSymbol("H_{i}", pb.n, pb.n)
    return (
        symbolic_matrix("c", pb.n, pb.n, symmetric=True),
        symbolic_matrix("h", pb.n, pb.n, symmetric=True),
    )


def _problems() -> list[SymbolicProblem]:
    """General-n problem followed by the explicit sizes."""
    return [symbolic_problem()] + [symbolic_problem(n, m) for n, m in SIZES]


def _size_label(pb: SymbolicProblem) -> str:
    return "general n (MatrixSymbol)" if pb.general else f"n={pb.n}, m={pb.m}"


# --------------------------------------------------------------------------------------
# Verification helpers
# --------------------------------------------------------------------------------------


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
        carries the Frobenius norm of ``lhs - rhs`` at a random point as residual.

    Notes
    -----
    A statement that is only numerically zero is reported as a failure: the check must
    be an exact identity.

    .. math:: \mathrm{lhs} - \mathrm{rhs} \equiv 0.

    References
    ----------
    Ngo & Godtliebsen, every ``=`` line of the proofs of Lemma 1, Theorem 1 and Theorem 2.

    Raises
    ------
    None
        A false statement is a failing :class:`Verdict`, not an exception.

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
        weight is provably non-negative and every Gram factor is real.

    Notes
    -----
    .. math:: U - L = \sum_k w_k G_k G_k^{T} + \sum_l v_l S_l,
       \quad w_k, v_l \ge 0,\ S_l \succeq 0 \ \Longrightarrow\ L \preceq U.

    References
    ----------
    Ngo & Godtliebsen, Lemma 2 and the inequalities (40)-(42), (46)-(47).

    Raises
    ------
    None
        A certificate that does not check is a failing :class:`Verdict`.

    Examples
    --------
    Lemma 2 at ``n = 2``, certified by the Gram term ``(E - F)(E - F)^T``:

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
        are not.

    Notes
    -----
    This is the termwise sign argument of Lemma 3:

    .. math:: \sum_k c_k\, t^{\alpha_k} \ge 0 \quad\text{if } c_k \ge 0,\ t \ge 0.

    References
    ----------
    Ngo & Godtliebsen, proof of Lemma 3, Eq. (44).

    Raises
    ------
    None
        An unprovable sign is a failing :class:`Verdict`.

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
        for ``T = [[I, 0], [-W^{-1} S, I]]``.

    Notes
    -----
    ``T`` is unit lower-triangular, hence invertible, so by Sylvester's law of inertia

    .. math:: M \preceq 0 \iff U - S^{T} W^{-1} S \preceq 0 \quad (W \prec 0).

    References
    ----------
    Ngo & Godtliebsen, Eqs. (20), (21), (27), (28) as corrected by errata E5 and E6.

    Raises
    ------
    None
        A wrong complement is a failing :class:`Verdict`.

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


# --------------------------------------------------------------------------------------
# The proof lines, transcribed (each line typed from the paper, not derived from another)
# --------------------------------------------------------------------------------------


def theorem1_lines(pb: SymbolicProblem) -> dict[str, Any]:
    r"""The matrices inside ``x^T [ . ] x`` on each line of the proof of Theorem 1.

    Parameters
    ----------
    pb : SymbolicProblem

    Returns
    -------
    dict
        ``line3 .. line6`` (display eq:the1:Vdot1, typos corrected), ``line4_printed``
        (with the paper's second :math:`\alpha P_i`), ``lyapunov_residual``, the three
        bounds ``prev_K*``, ``next_K*``, ``alpha*`` of Eqs. (40)-(42), ``final`` (the
        bound after Eq. (42)) and the LMI pieces ``M``, ``H``, ``U`` of Eqs. (22)-(24).

    Notes
    -----
    With :math:`K_{i+1}` the new gain, line 3 is

    .. math:: P(A - BK_{i+1}) + (A - BK_{i+1})^T P + \alpha P.

    References
    ----------
    Ngo & Godtliebsen, proof of Theorem 1 and Eqs. (22)-(24).

    Raises
    ------
    ShapeError
        If the matrices of ``pb`` do not fit together (sympy's).

    Examples
    --------
    >>> sorted(theorem1_lines(symbolic_problem(2, 1)))[:3]
    ['H', 'M', 'U']
    """
    A, B, K0, K1 = pb.A, pb.B, pb.K_i, pb.K_next
    P, Ph, dP, Q, R, I = pb.P, pb.P_hat, pb.dP, pb.Q, pb.R, pb.I
    a, b, g1, g2 = pb.alpha, pb.beta, pb.gamma1, pb.gamma2
    Acl0, Acl1 = A - B * K0, A - B * K1
    L: dict[str, Any] = {}
    # eq:the1:Vdot1, line 3
    L["line3"] = P * Acl1 + Acl1.T * P + a * P
    # line 4: the K_i split (one alpha P; the paper's second bracket repeats it)
    L["line4"] = (P * Acl0 + Acl0.T * P + a * P) + (P * B * (K0 - K1) + (K0 - K1).T * B.T * P)
    L["line4_printed"] = (P * Acl0 + Acl0.T * P + a * P) + (
        P * B * (K0 - K1) + (K0 - K1).T * B.T * P + a * P
    )
    # line 5: Lyapunov identity for K_i eliminates A, and P = P_hat + dP
    L["line5"] = -(Q + K0.T * R * K0) + (
        (Ph + dP) * B * (K0 - K1) + (K0 - K1).T * B.T * (Ph + dP) + a * Ph + a * dP
    )
    # line 6: expanded
    L["line6"] = (
        -Q
        - K0.T * R * K0
        + Ph * B * K0
        + K0.T * B.T * Ph
        + a * Ph
        + dP * B * K0
        + K0.T * B.T * dP
        - dP * B * K1
        - K1.T * B.T * dP
        - Ph * B * K1
        - K1.T * B.T * Ph
        + a * dP
    )
    # Eq. (32) with the cost of erratum E3: zero for the true kernel P of K_i
    L["lyapunov_residual"] = P * Acl0 + Acl0.T * P + Q + K0.T * R * K0
    # Eq. (40)
    L["prev_K"] = dP * B * K0 + K0.T * B.T * dP
    L["prev_K_mid"] = dP * dP.T / g1 + g1 * (B * K0).T * (B * K0)
    L["prev_K_upper"] = b**2 / g1 * I + g1 * K0.T * B.T * B * K0
    # Eq. (41)
    L["next_K"] = -dP * B * K1 - K1.T * B.T * dP
    L["next_K_mid"] = g2 * dP * dP.T + (B * K1).T * (B * K1) / g2
    L["next_K_upper"] = b**2 * g2 * I + K1.T * B.T * B * K1 / g2
    # Eq. (42)
    L["alpha"] = a * dP
    L["alpha_mid"] = a * (dP * dP.T / 2 + I)
    L["alpha_upper"] = (a * b**2 / 2 + a) * I
    # bound display after Eq. (42) (= the final condition, P_i read as P_hat)
    L["final"] = (
        -Q
        - K0.T * R * K0
        + Ph * B * K0
        + K0.T * B.T * Ph
        + a * (Ph + b**2 / 2 * I + I)
        + b**2 * g2 * I
        + b**2 / g1 * I
        - Ph * B * K1
        - K1.T * B.T * Ph
        + g1 * K0.T * B.T * B * K0
        + K1.T * B.T * B * K1 / g2
    )
    # Eqs. (23), (24), (22)
    L["M"] = (
        -Q
        - K0.T * R * K0
        + Ph * B * K0
        + K0.T * B.T * Ph
        + g1 * K0.T * B.T * B * K0
        + b**2 * g2 * I
    )
    L["H"] = Ph + b**2 / 2 * I + I
    L["U"] = L["M"] - Ph * B * K1 - K1.T * B.T * Ph + a * L["H"]
    return L


def theorem2_lines(pb: SymbolicProblem, C: Any, H: Any) -> dict[str, Any]:
    r"""The bound matrices of the proof of Theorem 2 (frequent policy update).

    Parameters
    ----------
    pb : SymbolicProblem
    C : matrix
        :math:`\Delta P_{i,\max} = \mathrm{maximize}(\Delta P_i, x)` (symmetric).
    H : matrix
        :math:`H_i = \mathrm{maximize}(\Delta P_i B K_i + K_i^T B^T \Delta P_i, x)`.

    Returns
    -------
    dict
        ``Hi_lower`` (Eq. 45), ``next_K*`` (Eq. 46), ``alpha*`` (Eq. 47), ``final``
        (Eq. 48 with :math:`H_i` and :math:`\alpha I` restored), and the LMI pieces
        ``M``, ``V`` of Eqs. (29)-(30) with :math:`\Delta P_{\max}^T\Delta P_{\max}`
        read as :math:`C C^T` (equal for symmetric ``C``).

    References
    ----------
    Ngo & Godtliebsen, proof of Theorem 2 and Eqs. (29)-(30).

    Raises
    ------
    ShapeError
        If the matrices do not fit together (sympy's).

    Examples
    --------
    >>> C = symbolic_matrix("c", 2, 2, symmetric=True)
    >>> H = symbolic_matrix("h", 2, 2, symmetric=True)
    >>> "V" in theorem2_lines(symbolic_problem(2, 1), C, H)
    True
    """
    B, K0, K1 = pb.B, pb.K_i, pb.K_next
    Ph, dP, Q, R, I = pb.P_hat, pb.dP, pb.Q, pb.R, pb.I
    a, g2 = pb.alpha, pb.gamma2
    L: dict[str, Any] = {}
    L["Hi_lower"] = dP * B * K0 + K0.T * B.T * dP
    L["next_K"] = -dP * B * K1 - K1.T * B.T * dP
    L["next_K_mid"] = g2 * dP * dP.T + (B * K1).T * (B * K1) / g2
    L["next_K_upper"] = g2 * C * C.T + K1.T * B.T * B * K1 / g2
    L["alpha"] = a * dP
    L["alpha_mid"] = a * (dP * dP.T / 2 + I)
    L["alpha_upper"] = a * (C * C.T / 2 + I)
    L["final"] = (
        -Q
        - K0.T * R * K0
        + Ph * B * K0
        + K0.T * B.T * Ph
        + H
        + a * (Ph + C * C.T / 2 + I)
        - Ph * B * K1
        - K1.T * B.T * Ph
        + g2 * C * C.T
        + K1.T * B.T * B * K1 / g2
    )
    L["M"] = -Q - K0.T * R * K0 + Ph * B * K0 + K0.T * B.T * Ph + H
    L["V"] = L["M"] + g2 * C * C.T - Ph * B * K1 - K1.T * B.T * Ph + a * (Ph + C * C.T / 2 + I)
    return L


# --------------------------------------------------------------------------------------
# Registry
# --------------------------------------------------------------------------------------

_REGISTRY: list[Check] = []


def _register(
    name: str, reference: str, kind: str, summary: str, statements: Callable[[], Sequence]
) -> Callable[[Callable[[], Verdict]], Callable[[], Verdict]]:
    def deco(fn: Callable[[], Verdict]) -> Callable[[], Verdict]:
        if any(c.name == name for c in _REGISTRY):
            raise ValueError(f"duplicate check name {name}")
        _REGISTRY.append(Check(name, reference, kind, summary, statements, fn))
        return fn

    return deco


def _G() -> SymbolicProblem:
    return symbolic_problem()


def _trajectory(n: int) -> tuple[sp.Symbol, sp.Matrix]:
    """``x(t)`` as a vector of undefined real functions of ``t``."""
    t = sp.Symbol("t", real=True)
    return t, sp.Matrix([sp.Function(f"x_{i + 1}", real=True)(t) for i in range(n)])


def _scalar(M: Any) -> Any:
    """The single entry of a 1x1 matrix."""
    return sp.Matrix(M)[0, 0]


# ---- Lemma 1 ------------------------------------------------------------------------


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


# ---- Lemma 2 ------------------------------------------------------------------------


def _lemma2_mats() -> list[tuple[str, Any, Any]]:
    nn = sp.Symbol("n", integer=True, positive=True)
    p = sp.Symbol("p", integer=True, positive=True)
    out = [("general n x p", sp.MatrixSymbol("E", nn, p), sp.MatrixSymbol("F", nn, p))]
    for r, c in ((2, 2), (3, 2)):
        out.append((f"{r}x{c}", symbolic_matrix("e", r, c), symbolic_matrix("f", r, c)))
    return out


def _st_lemma2() -> tuple[Statement, ...]:
    _, E, F = _lemma2_mats()[0]
    return (
        Statement((E - F) * (E - F).T, "=", E * E.T + F * F.T - E * F.T - F * E.T, "Eq. (38)"),
        Statement(
            E * F.T + F * E.T,
            "⪯",
            E * E.T + F * F.T,
            r"Eq. (36); certificate $(E-F)(E-F)^T \succeq 0$",
        ),
    )


@_register(
    "lemma2_identity",
    "Lemma 2, Eq. (36) [lemma_matrix_product] and its proof Eqs. (37)-(39)",
    KIND_CERTIFICATE,
    "E F^T + F E^T ⪯ E E^T + F F^T, with certificate (E - F)(E - F)^T (a Gram form).",
    _st_lemma2,
)
def _v_lemma2_identity() -> Verdict:
    parts = []
    for label, E, F in _lemma2_mats():
        parts.append(
            (
                f"{label}: Eq. (38) expansion",
                verify_equality((E - F) * (E - F).T, E * E.T + F * F.T - E * F.T - F * E.T),
            )
        )
        parts.append(
            (
                f"{label}: Eq. (36) certificate",
                verify_psd_certificate(E * F.T + F * E.T, E * E.T + F * F.T, gram=[(1, E - F)]),
            )
        )
    return _combine(parts)


def _st_lemma2_scaled() -> tuple[Statement, ...]:
    _, E, F = _lemma2_mats()[0]
    g = sp.Symbol("gamma", positive=True)
    G = sp.sqrt(g) * E - F / sp.sqrt(g)
    return (
        Statement(
            E * F.T + F * E.T,
            "⪯",
            g * E * E.T + F * F.T / g,
            r"certificate $(\sqrt\gamma E - F/\sqrt\gamma)(\cdot)^T$",
        ),
        Statement(g * E * E.T + F * F.T / g - E * F.T - F * E.T, "=", G * G.T),
    )


@_register(
    "lemma2_scaled_young",
    "Lemma 2 in the scaled form used by Theorem 1, Eqs. (40)-(41), and Theorem 2, Eq. (46) "
    "(the paper cites Lemma 2 but uses this gamma-weighted version)",
    KIND_CERTIFICATE,
    "E F^T + F E^T ⪯ γ E E^T + (1/γ) F F^T for γ > 0, certificate (√γ E - F/√γ)(√γ E - F/√γ)^T.",
    _st_lemma2_scaled,
)
def _v_lemma2_scaled() -> Verdict:
    g = sp.Symbol("gamma", positive=True)
    parts = []
    for label, E, F in _lemma2_mats():
        parts.append(
            (
                label,
                verify_psd_certificate(
                    E * F.T + F * E.T,
                    g * E * E.T + F * F.T / g,
                    gram=[(1, sp.sqrt(g) * E - F / sp.sqrt(g))],
                ),
            )
        )
    return _combine(parts)


# ---- beta = ||D||_2 -------------------------------------------------------------------


def _split_interval(n: int) -> tuple[sp.Matrix, sp.Matrix]:
    """``dP = A+ - A-`` and ``D = A+ + A-`` with symmetric non-negative ``A±``.

    Every symmetric ``dP`` with ``|dP| <= D`` has this form: ``A± = (D ± dP)/2 >= 0``.
    """
    Ap = symbolic_matrix("ap", n, n, symmetric=True, nonnegative=True)
    Am = symbolic_matrix("am", n, n, symmetric=True, nonnegative=True)
    return Ap - Am, Ap + Am


def _st_beta() -> tuple[Statement, ...]:
    return (
        Statement(
            r"\left|x^T \Delta P\, x\right|",
            "≤",
            r"|x|^T D\, |x|",
            r"for symmetric $|\Delta P_{ij}| \le D_{ij}$",
        ),
        Statement(r"|x|^T D |x|", "≤", r"\|D\|_2 \|x\|^2"),
        Statement(r"\|\Delta P\|_2", "≤", r"\|D\|_2 = \beta", r"attained by $\Delta P = D$"),
    )


@_register(
    "beta_quadratic_form_bound",
    "Erratum E7 (beta = ||D||_2, exact); paper: beta 'estimated using mu analysis' (text after "
    "Eq. (21)); used as ΔPΔP^T ⪯ β²I in Eqs. (40)-(42)",
    KIND_TERMWISE,
    "|x^T dP x| <= |x|^T D |x| for every symmetric dP with |dP_ij| <= D_ij, proved termwise "
    "on every closed orthant (n = 2, 3).",
    _st_beta,
)
def _v_beta_quadratic_form_bound() -> Verdict:
    parts = []
    for n in (2, 3):
        dP, D = _split_interval(n)
        t = _vector("t", n, nonnegative=True)
        count, failures = 0, []
        for s in itertools.product((1, -1), repeat=n):
            x = sp.Matrix([s[i] * t[i] for i in range(n)])
            absform = _scalar(t.T * D * t)  # |x| = t on this orthant
            form = _scalar(x.T * dP * x)
            for sign in (1, -1):
                v = verify_nonnegative(absform - sign * form)
                count += 1
                if not v.passed:
                    failures.append((s, sign, v))
        ok = not failures
        parts.append(
            (
                f"n={n}: {2**n} orthants x (±)",
                Verdict(
                    ok,
                    0.0 if ok else float(len(failures)),
                    f"{count} termwise proofs" if ok else f"failed: {failures[0]}",
                ),
            )
        )
    return _combine(parts, "dP = A+ - A-, D = A+ + A- with A± >= 0 symmetric; x = s∘t, t >= 0")


@_register(
    "beta_norm_exact",
    "Erratum E7; ΔP_i ΔP_i^T ⪯ β² I used in Theorem 1, Eqs. (40)-(42)",
    KIND_NUMERIC,
    "Randomized (seeded) check of ||dP||_2 <= || |dP| ||_2 <= ||D||_2 = λ_max(D) "
    "(Perron–Frobenius) and β²I - dP dP^T ⪰ 0, attained by dP = D.",
    _st_beta,
)
def _v_beta_norm_exact() -> Verdict:
    rng = np.random.default_rng(_SEED)
    worst = 0.0
    trials = 0
    for n in range(2, 7):
        for _ in range(200):
            D = np.abs(rng.standard_normal((n, n))) * rng.uniform(0.01, 10.0)
            D = (D + D.T) / 2
            if rng.uniform() < 0.5:
                S = rng.choice([-1.0, 1.0], size=(n, n))  # a vertex of the box
                S = np.triu(S) + np.triu(S, 1).T
            else:
                S = rng.uniform(-1.0, 1.0, size=(n, n))
                S = np.triu(S) + np.triu(S, 1).T
            dP = S * D
            beta = np.linalg.norm(D, 2)
            lam = np.linalg.eigvalsh(D)
            tol = 1e-12 * max(beta, 1.0)
            worst = max(
                worst,
                np.linalg.norm(dP, 2) - np.linalg.norm(np.abs(dP), 2) - tol,
                np.linalg.norm(np.abs(dP), 2) - beta - tol,
                abs(beta - lam[-1]) - tol,  # Perron–Frobenius: ||D||_2 = λ_max(D)
                -np.linalg.eigvalsh(beta**2 * np.eye(n) - dP @ dP.T).min() - 1e3 * tol * beta,
            )
            trials += 1
    ok = worst <= 0.0
    return Verdict(
        ok,
        0.0 if ok else float(worst),
        f"numeric-randomized (seed {_SEED}): {trials} samples, n = 2..6, half of them box "
        f"vertices; worst violation {worst:.3g} (<= 0 means none). The bound is attained: "
        "dP = D is admissible and ||D||_2 = beta, so beta = ||D||_2 is exact.",
    )


def _st_box_vertices() -> tuple[Statement, ...]:
    return (
        Statement(
            r"\min_{|\Delta P_{ij}| \le D_{ij}} x^T (\hat P + \Delta P) x",
            "=",
            r"x^T (\hat P - T_s D T_s) x",
            r"on the orthant $x = s \circ t$, $t \ge 0$, $T_s = \operatorname{diag}(s)$",
        ),
        Statement(
            r"\min_{P \in \hat P \pm D} \lambda_{\min}(P)",
            "=",
            r"\min_{s} \lambda_{\min}(\hat P - T_s D T_s)",
            "Rohn's vertex test (exact erratum-8 check)",
        ),
    )


@_register(
    "box_positive_definite_vertices",
    "Erratum E8 (every P in the box positive definite), exact form used by "
    "robust_policy_update when λ_min(P_hat) > β fails; Rohn (1994)",
    KIND_TERMWISE,
    "On each closed orthant x = s∘t, t >= 0: x^T T_s D T_s x = t^T D t; the form "
    "x^T dP x + t^T D t is termwise non-negative for every admissible dP; and dP = -T_s D T_s "
    "is admissible. So the orthant's worst member of the box is P_hat - T_s D T_s (n = 2, 3).",
    _st_box_vertices,
)
def _v_box_positive_definite_vertices() -> Verdict:
    parts = []
    for n in (2, 3):
        dP, D = _split_interval(n)
        t = _vector("t", n, nonnegative=True)
        failures, count = [], 0
        for s in itertools.product((1, -1), repeat=n):
            T = sp.diag(*s)
            x = T * t
            worst = -T * D * T
            identity = verify_equality(_scalar(x.T * T * D * T * x), _scalar(t.T * D * t))
            gap = verify_nonnegative(_scalar(x.T * dP * x) - _scalar(x.T * worst * x))
            admissible = all(
                sp.simplify(sp.Abs(worst[i, j]) - D[i, j]) == 0
                for i in range(n) for j in range(n)
            )
            count += 3
            for label, ok in (("identity", identity.passed), ("gap >= 0", gap.passed),
                              ("admissible", admissible)):
                if not ok:
                    failures.append((s, label))
        ok = not failures
        parts.append((f"n={n}: {2**n} orthants x 3 statements",
                      Verdict(ok, 0.0 if ok else float(len(failures)),
                              f"{count} proofs" if ok else f"failed: {failures[0]}")))
    return _combine(parts, "dP = A+ - A-, D = A+ + A- with A± >= 0 symmetric; x = s∘t, t >= 0")


# ---- Theorem 1 ------------------------------------------------------------------------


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
        blk = _general_block(pb, -pb.gamma1 * pb.I)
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
        blk = _blocks([[pb.zeta * pb.I, K.T], [K, sp.eye(m)]])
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


# ---- Lemma 3 and the orthant bounds ----------------------------------------------------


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


# ---- Theorem 2 ------------------------------------------------------------------------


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
        BK = pb.B * pb.K_next
        blk = _blocks([[L["V"], BK.T], [BK, -pb.gamma2 * pb.I]])
        parts.append((f"n={n}, m={m}", verify_schur_complement(blk, n, L["final"])))
    return _combine(parts)


# ---- Optional tighter alpha bounds ------------------------------------------------------


def _st_alpha_gen() -> tuple[Statement, ...]:
    g = _G()
    dP, I, a, b = g.dP, g.I, g.alpha, g.beta
    return (
        Statement(
            a * dP,
            "⪯",
            a * (dP * dP.T / 2 + I / 2),
            r"certificate $\frac{\alpha}{2}(\Delta P - I)(\Delta P - I)^T$",
        ),
        Statement(a * (dP * dP.T / 2 + I / 2), "⪯", a * (b**2 + 1) / 2 * I),
        Statement(
            a * (dP * dP.T / 2 + I / 2),
            "⪯",
            a * (dP * dP.T / 2 + I),
            "the option is never looser than the paper's bound",
        ),
    )


@_register(
    "alpha_bound_general_tight",
    "Erratum E13 (faithful by default, better by option: the alpha_bound option); "
    "alternative to Eq. (42) and H of Eq. (24)",
    KIND_CERTIFICATE,
    "αΔP ⪯ α(½ΔPΔP^T + ½I) ⪯ α(β²+1)/2 I, and α(½ΔPΔP^T + ½I) ⪯ α(½ΔPΔP^T + I), so the "
    "tighter H = P̂ + (β²/2 + ½)I never yields a smaller α.",
    _st_alpha_gen,
)
def _v_alpha_gen() -> Verdict:
    def one(pb: SymbolicProblem) -> Verdict:
        dP, I, a, b = pb.dP, pb.I, pb.alpha, pb.beta
        tight = a * (dP * dP.T / 2 + I / 2)
        return _combine(
            [
                (
                    "αΔP ⪯ tight",
                    verify_psd_certificate(
                        a * dP, tight, gram=[(a / 2, dP - I)], symmetric=pb.symmetric
                    ),
                ),
                (
                    "tight ⪯ α(β²+1)/2 I",
                    verify_psd_certificate(
                        tight,
                        a * (b**2 + 1) / 2 * I,
                        assumed=[(a / 2, _beta_gap(pb), _BETA_REASON)],
                        symmetric=pb.symmetric,
                    ),
                ),
                (
                    "tight ⪯ paper's α(½ΔPΔP^T + I)",
                    verify_psd_certificate(
                        tight,
                        theorem1_lines(pb)["alpha_mid"],
                        gram=[(a / 2, I)],
                        symmetric=pb.symmetric,
                    ),
                ),
            ]
        )

    return _general_and_explicit(one)


def _st_alpha_freq() -> tuple[Statement, ...]:
    g = _G()
    C, _ = _frequent_symbols(g)
    I = g.I
    return (
        Statement(g.x.T * g.dP * g.x, "≤", g.x.T * C * g.x, "Lemma 3"),
        Statement((C * C.T + I) / 2 - C, "=", (C - I) * (C - I).T / 2, r"$C = C^T$"),
        Statement((C * C.T + I) / 2, "⪯", C * C.T / 2 + I),
    )


@_register(
    "alpha_bound_frequent_tight",
    "Erratum E13 (faithful by default, better by option); alternative to Eq. (47) via Lemma 3",
    KIND_CERTIFICATE,
    "On the orthant x^TΔPx <= x^TCx (Lemma 3, termwise, n = 2, 3) and ½(CC^T + I) - C = "
    "½(C - I)(C - I)^T ⪰ 0 for symmetric C, so αΔP ≤ α·½(CC^T + I) ⪯ α(½CC^T + I) along x.",
    _st_alpha_freq,
)
def _v_alpha_freq() -> Verdict:
    parts = []
    for pb, C, _H, sym in _t2_problems():
        I = pb.I
        parts.append(
            (
                f"{_size_label(pb)}: ½(CC^T+I) - C",
                verify_psd_certificate(
                    C, (C * C.T + I) / 2, gram=[(sp.Rational(1, 2), C - I)], symmetric=sym
                ),
            )
        )
        parts.append(
            (
                f"{_size_label(pb)}: ½(CC^T+I) ⪯ ½CC^T + I",
                verify_psd_certificate(
                    (C * C.T + I) / 2, C * C.T / 2 + I, gram=[(sp.Rational(1, 2), I)], symmetric=sym
                ),
            )
        )
    for n in (2, 3):
        bad = []
        for s, x, dP, _D, C, _t in _orthant_data(n):
            if not verify_nonnegative(_scalar(x.T * C * x - x.T * dP * x)).passed:
                bad.append(s)
        parts.append(
            (
                f"n={n}: x^TΔPx <= x^TCx on every orthant",
                Verdict(not bad, float(len(bad)), f"{2**n} orthants" if not bad else str(bad)),
            )
        )
    return _combine(parts)


# ---- Completing the square (erratum E14, the structured solver) --------------------------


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


# ---- Errata of the critic ---------------------------------------------------------------


def _ls_example() -> dict[str, Any]:
    P = sp.Matrix([[2, sp.Rational(1, 2)], [sp.Rational(1, 2), 1]])
    xt = [(1, 0), (0, 1), (1, 1), (2, -1), (1, 3)]
    xT = [(0, 1), (1, 1), (-1, 2), (1, 0), (2, 2)]

    def vech(x: Sequence[int], weighted: bool) -> list[Any]:
        c = 2 if weighted else 1
        return [x[0] ** 2, c * x[0] * x[1], x[1] ** 2]

    def design(weighted: bool) -> sp.Matrix:
        return sp.Matrix(
            [
                [a - b for a, b in zip(vech(p, weighted), vech(q, weighted), strict=True)]
                for p, q in zip(xt, xT, strict=True)
            ]
        )

    def quad(x: Sequence[int]) -> Any:
        v = sp.Matrix(x)
        return _scalar(v.T * P * v)

    Y = sp.Matrix([quad(p) - quad(q) for p, q in zip(xt, xT, strict=True)])  # exact Bellman data
    return {"P": P, "X": design(False), "Xw": design(True), "Y": Y, "xt": xt, "xT": xT}


def _st_ls() -> tuple[Statement, ...]:
    X, Y = sp.MatrixSymbol("X", 5, 3), sp.MatrixSymbol("Y", 5, 1)
    return (
        Statement(r"\hat w = (XX^T)XY", "≠", "w", "printed Eq. (10)"),
        Statement(r"\hat w", "=", (X.T * X).I * X.T * Y, "ordinary least squares (erratum E1)"),
    )


@_register(
    "erratum1_least_squares",
    "Erratum E1; Eq. (10) [Eq:LS] with X, Y of Eqs. (11)-(14); τ_j of Eq. (15)",
    KIND_ERRATUM,
    "On exact Bellman data (n = 2, N = 5, vech basis) OLS (X^TX)^{-1}X^TY recovers w, while "
    "the printed (XX^T)XY does not conform (X is N x p) and, read with X transposed, returns a "
    "wrong w; XX^T (N x N) is singular, so τ_j must come from (X^TX)^{-1}.",
    _st_ls,
)
def _v_ls() -> Verdict:
    ex = _ls_example()
    P, X, Xw, Y = ex["P"], ex["X"], ex["Xw"], ex["Y"]
    w_unw = sp.Matrix([P[0, 0], 2 * P[0, 1], P[1, 1]])
    w_w = sp.Matrix([P[0, 0], P[0, 1], P[1, 1]])
    parts = [("X has full column rank 3", Verdict(X.rank() == 3, 0.0, f"rank {X.rank()}"))]
    parts.append(
        (
            "OLS, unweighted vech: w = (P11, 2 P12, P22)",
            verify_equality((X.T * X).inv() * X.T * Y, w_unw),
        )
    )
    parts.append(
        (
            "OLS, off-diagonals weighted by 2: w = (P11, P12, P22)",
            verify_equality((Xw.T * Xw).inv() * Xw.T * Y, w_w),
        )
    )
    try:
        (X * X.T) * X * Y
        v = Verdict(False, 1.0, "printed formula conformed")
    except ShapeError as exc:
        v = Verdict(True, 0.0, f"ShapeError: {exc}")
    parts.append(("printed (XX^T)XY with X = [φ_Δ^1 ... φ_Δ^N]^T (N x p) does not conform", v))
    Xt = X.T  # the only reading under which the printed product conforms
    parts.append(
        _expect_failure(
            "printed (X'X'^T)X'Y with X' = X^T recovers w",
            verify_equality((Xt * Xt.T) * Xt * Y, w_unw),
        )
    )
    singular = (X * X.T).det() == 0 and (X.T * X).det() != 0
    parts.append(
        (
            "XX^T (5x5) singular, X^TX (3x3) invertible",
            Verdict(
                singular,
                0.0 if singular else 1.0,
                f"det(XX^T) = {(X * X.T).det()}, det(X^TX) = {(X.T * X).det()}",
            ),
        )
    )
    return _combine(parts, f"P = {P.tolist()}, x(t) = {ex['xt']}, x(t+T) = {ex['xT']}")


def _kron_basis(x: Any) -> np.ndarray:
    """φ(x) = x ⊗ x (Eq. 5)."""
    x = np.asarray(x, dtype=np.int64)
    return np.kron(x, x)


def _vech_basis(x: Any) -> np.ndarray:
    """Half-vectorised quadratic basis x_i x_j, i <= j (erratum E1, unweighted)."""
    x = np.asarray(x, dtype=np.int64)
    return np.array([x[i] * x[j] for i in range(len(x)) for j in range(i, len(x))])


def _st_kron() -> tuple[Statement, ...]:
    return (
        Statement(
            r"\operatorname{rank} X_{\otimes}^T X_{\otimes}",
            "<",
            "n^2",
            r"$x\otimes x$ repeats $x_ix_j$",
        ),
        Statement(r"\operatorname{rank} X_{\mathrm{vech}}^T X_{\mathrm{vech}}", "=", r"n(n+1)/2"),
    )


@_register(
    "erratum1_kronecker_basis",
    "Erratum E1; Eq. (5) [Eq:V_approx] and Eq. (6) (basis φ(x) = x ⊗ x, w = vec(P))",
    KIND_ERRATUM,
    "With φ = x ⊗ x the columns for x_ix_j and x_jx_i coincide, so X^TX is singular for "
    "every data set (n = 2, 3); the half-vectorised basis gives an invertible X^TX.",
    _st_kron,
)
def _v_kron() -> Verdict:
    rng = np.random.default_rng(_SEED)
    parts = []
    for n, N in ((2, 6), (3, 12)):
        pairs = [(rng.integers(-3, 4, n), rng.integers(-3, 4, n)) for _ in range(N)]

        Xk = sp.Matrix([_kron_basis(p) - _kron_basis(q) for p, q in pairs])
        Xv = sp.Matrix([_vech_basis(p) - _vech_basis(q) for p, q in pairs])
        # symbolic reason: v = e_12 - e_21 is a null vector of X_kron for any data
        za, zb = _vector("z", n), _vector("y", n)
        row = sp.Matrix([[za[i] * za[j] - zb[i] * zb[j] for i in range(n) for j in range(n)]])
        v = sp.zeros(n * n, 1)
        v[1], v[n] = 1, -1  # positions of x_1 x_2 and x_2 x_1 in x ⊗ x
        col_same = verify_equality(row * v, sp.zeros(1, 1))
        kron_singular = (Xk.T * Xk).det() == 0
        vech_ok = (Xv.T * Xv).det() != 0
        parts.append((f"n={n}: X_kron (e_12 - e_21) = 0 for symbolic data", col_same))
        parts.append(
            (
                f"n={n}, N={N}: det(X_kron^T X_kron) = 0",
                Verdict(
                    kron_singular, 0.0 if kron_singular else 1.0, f"rank {Xk.rank()} < {n * n}"
                ),
            )
        )
        parts.append(
            (
                f"n={n}, N={N}: det(X_vech^T X_vech) != 0",
                Verdict(vech_ok, 0.0 if vech_ok else 1.0, f"rank {Xv.rank()} = {n * (n + 1) // 2}"),
            )
        )
    return _combine(parts, f"integer samples, seed {_SEED}")


def _st_ci() -> tuple[Statement, ...]:
    r = sp.Symbol("r", positive=True)
    return (
        Statement(
            r"\Delta w_{\mathrm{printed}} = [-r, -r]",
            "≠",
            r"[-r, r] = w - \hat w",
            r"$r = q_{1-\theta/2}\sqrt{\tau_j\hat\sigma^2}$",
        ),
        Statement(r"\hat\sigma^2", "=", r"\hat\epsilon^T\hat\epsilon / (N - p)"),
        Statement(
            r, "=", r"q_{1-\theta/2}\sqrt{\tau_j\hat\sigma^2}", r"$\tau_j = [(X^TX)^{-1}]_{jj}$"
        ),
    )


@_register(
    "erratum2_interval_sign",
    "Erratum E2; Eqs. (15)-(16)",
    KIND_ERRATUM,
    "From w ∈ [ŵ - r, ŵ + r] (Eq. 15) the deviation is Δw ∈ [-r, r]; the printed Eq. (16) "
    "[-r, -r] has zero width and excludes Δw = 0.",
    _st_ci,
)
def _v_ci() -> Verdict:
    w_hat = sp.Symbol("w_hat", real=True)
    r = sp.Symbol("r", positive=True)
    lo, hi = (w_hat - r) - w_hat, (w_hat + r) - w_hat  # Eq. (15) shifted by the estimate
    printed = (-r, -r)
    excludes_zero = printed[1].is_negative is True
    return _combine(
        [
            ("lower end point -r", verify_equality(lo, printed[0])),
            _expect_failure("printed upper end point", verify_equality(hi, printed[1])),
            (
                "printed interval excludes Δw = 0",
                Verdict(excludes_zero, 0.0 if excludes_zero else 1.0, "upper end point -r < 0"),
            ),
            ("corrected [-r, r]", verify_equality(sp.Matrix([lo, hi]), sp.Matrix([-r, r]))),
        ]
    )


# ---- Glucose policy sign ----------------------------------------------------------------


def _glucose() -> dict[str, Any]:
    p1, p2, p3 = sp.Rational(1, 5), sp.Rational(28, 1000), sp.Rational(1, 10000)
    Vp = sp.Integer(2730)
    g_target = sp.Integer(5)  # 90 mg/dL = 5.0 mmol/L (18 mg/dL per mmol/L)
    g, chi, u = sp.symbols("g chi u", real=True)
    f = sp.Matrix([-p1 * g - chi * (g + g_target), -p2 * chi + p3 * Vp * u])
    at = {g: 0, chi: 0, u: 0}
    A = f.jacobian([g, chi]).xreplace(at)
    B = f.jacobian([u]).xreplace(at)
    return {"p1": p1, "p2": p2, "p3": p3, "V": Vp, "gt": g_target, "A": A, "B": B}


def _st_glucose() -> tuple[Statement, ...]:
    d = _glucose()
    return (
        Statement(sp.Symbol("A"), "=", d["A"], "linearisation at g = 0 (deviation), χ = 0"),
        Statement(sp.Symbol("B"), "=", d["B"]),
        Statement(
            r"K_0 = [0.27,\ -266]", "⇒", r"\text{unstable}", r"printed $u = -0.27g + 266\chi$"
        ),
        Statement(
            r"K_0 = [-0.27,\ 266]", "⇒", r"\text{stable (Routh–Hurwitz)}", r"$u = 0.27g - 266\chi$"
        ),
    )


@_register(
    "erratum11_glucose_policy_sign",
    "Erratum E11; Eq. (55) (initial policy u = -K_0x = -0.27g + 266χ); glucose model Eqs. "
    "(51)-(52) and Table 1",
    KIND_ERRATUM,
    "Routh–Hurwitz on the 2x2 closed loop of the linearised glucose model: the printed reading "
    "K0 = [0.27, -266] is unstable, K0 = [-0.27, 266] (u = 0.27g - 266χ) is stable.",
    _st_glucose,
)
def _v_glucose() -> Verdict:
    d = _glucose()
    A, B = d["A"], d["B"]
    p1, p2, gt = d["p1"], d["p2"], d["gt"]
    b = d["p3"] * d["V"]
    parts = [
        (
            "Jacobian A = [[-p1, -g_target], [0, -p2]]",
            verify_equality(A, sp.Matrix([[-p1, -gt], [0, -p2]])),
        ),
        ("Jacobian B = [0; p3 V]", verify_equality(B, sp.Matrix([[0], [b]]))),
    ]
    s, k1, k2 = sp.symbols("s k_1 k_2", real=True)
    cp = (s * sp.eye(2) - (A - B * sp.Matrix([[k1, k2]]))).det()
    a1 = p1 + p2 + b * k2
    a0 = p1 * (p2 + b * k2) - gt * b * k1
    parts.append(("det(sI - (A - BK)) = s² + a1 s + a0", verify_equality(cp, s**2 + a1 * s + a0)))
    info = []
    for label, K, want_stable in (
        ("printed K0 = [0.27, -266]", (sp.Rational(27, 100), -266), False),
        ("corrected K0 = [-0.27, 266]", (sp.Rational(-27, 100), 266), True),
    ):
        rep = {k1: K[0], k2: K[1]}
        c1, c0 = a1.xreplace(rep), a0.xreplace(rep)
        stable = bool(c1 > 0 and c0 > 0)  # Routh–Hurwitz for a monic quadratic
        Acl = np.array((A - B * sp.Matrix([list(K)])).tolist(), dtype=float)
        eig = np.linalg.eigvals(Acl)
        ok = stable == want_stable
        info.append(
            f"{label}: a1 = {float(c1):.4g}, a0 = {float(c0):.4g}, "
            f"poles {np.round(np.sort(eig.real), 4).tolist()}"
        )
        parts.append(
            (
                f"{label} is {'stable' if want_stable else 'unstable'}",
                Verdict(ok, 0.0 if ok else 1.0, info[-1]),
            )
        )
    return _combine(
        parts,
        (
            "x = [g, χ]: g = plasma glucose minus the 90 mg/dL = 5.0 mmol/L target, in mmol/L; "
            "χ = interstitial insulin activity, 1/min; u = i - i_b, μIU/mL; t in min. Model "
            "dg/dt = -p1 g - χ (g + g_target), dχ/dt = -p2 χ + p3 V u (meal and noise terms "
            "omitted), p1 = 0.2, p2 = 0.028, p3 = 1e-4, V = 2730 (Table 1), linearised at "
            "g = 0, χ = 0, u = 0."
        ),
    )


# ---- Saturation (sector condition), erratum E15 (saturated data break the certificate) ---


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


# ---- Vertex mode (exact robust counterpart over the box), this library's extension ------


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


# --------------------------------------------------------------------------------------
# Public API: registry access, running, docs, CLI
# --------------------------------------------------------------------------------------

CHECKS: tuple[Check, ...] = tuple(_REGISTRY)


def get_check(name: str) -> Check:
    """Look up a registered check by name.

    Parameters
    ----------
    name : str
        Name of the check, e.g. ``"lemma2_identity"``.

    Returns
    -------
    Check

    Raises
    ------
    KeyError
        If no check has that name.

    Examples
    --------
    >>> get_check("lemma2_identity").name
    'lemma2_identity'
    """
    for check in CHECKS:
        if check.name == name:
            return check
    raise KeyError(f"unknown check {name!r}; known: {', '.join(c.name for c in CHECKS)}")


def run_all(names: Iterable[str] | None = None) -> list[CheckResult]:
    r"""Run the registered checks in registry order.

    Parameters
    ----------
    names : iterable of str, optional
        Restrict to these checks (in registry order). All checks by default.

    Returns
    -------
    list of CheckResult

    Notes
    -----
    A check passes only if every part of it is proved; for an equality that means

    .. math:: \mathrm{lhs} - \mathrm{rhs} \equiv 0 .

    References
    ----------
    Ngo & Godtliebsen (all derivations); the errata page, ``docs/errata.md``.

    Raises
    ------
    KeyError
        For a name that is not registered.

    Examples
    --------
    >>> [(r.name, r.passed) for r in run_all(["lemma2_identity"])]
    [('lemma2_identity', True)]
    """
    checks = CHECKS if names is None else tuple(get_check(n) for n in names)
    return [check.verify() for check in checks]


_DOC_HEADER = """\
# Symbolic verification of the derivations

`robustlmi.derivations` is a registry of checks that restate every derivation of
Ngo & Godtliebsen, *Data-Driven Robust Control Using Reinforcement Learning*, in sympy and
prove it, together with the corrections of the {doc}`errata page </errata>`. It imports only
sympy, NumPy and the standard library, so it can be audited without the rest of the library.

```text
python -m robustlmi.derivations            # run all checks; last line "N passed, 0 failed"
python -m robustlmi.derivations -v         # also print what each check proved
python -m robustlmi.derivations --only lemma2_identity
python -m robustlmi.derivations --latex docs/derivations.md   # regenerate this page
```

From Python: `CHECKS` (ordered registry), `get_check(name)`, `run_all()` (a list of
`CheckResult(name, reference, passed, residual, kind, detail)`), and the helpers
`verify_equality`, `verify_psd_certificate`, `verify_nonnegative`,
`verify_schur_complement` for statements of your own.

## What counts as verified

* **symbolic-identity**: `lhs - rhs` expands to exactly 0, with generic symbolic matrices
  (every entry a free symbol) at n = 2 and n = 3 (m = 1, 2), and for general n with
  `sympy.MatrixSymbol` algebra wherever that suffices.
* **symbolic-certificate**: `L ⪯ U` is proved by an exact identity
  `U - L = Σ w G Gᵀ + Σ v S` with Gram terms (PSD by construction), weights provably
  non-negative, and hypotheses `S` (e.g. `β²I - ΔPΔPᵀ ⪰ 0`) that other checks prove.
* **symbolic-termwise**: orthant inequalities `xᵀLx ≤ xᵀUx`, proved for every sign
  pattern by writing `x_i = s_i t_i`, `t_i ≥ 0`, and every interval with non-negative slack
  symbols; each monomial of the expanded difference is then provably non-negative.
* **symbolic-schur**: block LMIs are reduced by the congruence `Tᵀ M T = diag(Schur, W)`
  with a unit lower-triangular `T`.
* **numeric-randomized**: seeded random sampling, used only for the Perron–Frobenius step
  of `β = ‖D‖₂`.
* **erratum**: passes when the printed statement is shown wrong *and* the corrected one
  right.

Equation numbers count the numbered displays of `paper/robust-rl-lmi.tex` in order; the
LaTeX label follows in brackets. "Erratum Ek" is entry Ek of the {doc}`errata page </errata>`.

## Findings of the verification

The errata page records them too: in E10 and under *Corrections found while verifying the
proofs*.

* Lemma 3's printed middle step `Σ|a_ij x_i x_j| = Σ c_ij x_i x_j` is false; the lemma
  holds by the termwise argument (`erratum_lemma3_middle_step`).
* The frequent-mode bound `ΔPΔPᵀ ≤ ΔP_max ΔP_maxᵀ` holds only along `x` in its orthant,
  not in the PSD order (`orthant_bound_is_local`), and at a state with a zero entry
  Definition 1's tie rule (`x_i x_j = 0 → max`) can break it; evaluate `maximize` at the
  sign vector `s` with `sign(0) = +1` (`orthant_bound_tie_rule`).
* Theorem 2's printed final bound omits `H_i` and the `αI` of Eq. (47); both are restored
  (they are present in Eqs. (29)-(30)).
"""


def render_markdown(checks: Sequence[Check] | None = None) -> str:
    """Render the registry as a Markdown page with LaTeX statements.

    Parameters
    ----------
    checks : sequence of Check, optional
        Defaults to :data:`CHECKS`.

    Returns
    -------
    str
        The page: explanation, a table of the checks, then each statement in ``$$``.

    Raises
    ------
    None
        Every registered statement renders; a hand-built check whose statements
        :func:`sympy.latex` cannot print raises what sympy raises.

    Examples
    --------
    >>> render_markdown([get_check("lemma2_identity")]).startswith("# Symbolic verification")
    True
    """
    checks = CHECKS if checks is None else checks
    out = [_DOC_HEADER, "## Checks\n", "| # | name | kind | paper reference |", "|---|---|---|---|"]
    for i, c in enumerate(checks, 1):
        ref = c.reference.replace("|", "\\|")
        out.append(f"| {i} | `{c.name}` | {c.kind} | {ref} |")
    out.append("")
    for i, c in enumerate(checks, 1):
        out.append(f"### {i}. `{c.name}`\n")
        out.append(f"*Reference:* {c.reference}  ")
        out.append(f"*Kind:* {c.kind}\n")
        out.append(c.summary + "\n")
        for st in c.statements():
            out.append(f"$$ {st.latex()} $$\n")
            if st.note:
                out.append(f"({st.note})\n")
    return "\n".join(out)


def main(argv: Sequence[str] | None = None) -> int:
    """Command line entry point: ``python -m robustlmi.derivations``.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments (defaults to ``sys.argv[1:]``). ``--only NAME`` (repeatable or
        comma-separated) restricts the run, ``--latex PATH`` writes the statements page and
        exits, ``--list`` lists the checks, ``-v`` prints the detail of every check.

    Returns
    -------
    int
        0 if every check passed, 1 if any failed, 2 on a usage error.

    Notes
    -----
    Prints one ``PASS``/``FAIL`` line per check with its paper reference, then the total
    time, and last the line ``N passed, M failed``.

    References
    ----------
    Ngo & Godtliebsen (all derivations); the errata page, ``docs/errata.md``.

    Raises
    ------
    SystemExit
        From :mod:`argparse`, for unknown options.

    Examples
    --------
    >>> import contextlib, io
    >>> with contextlib.redirect_stdout(io.StringIO()) as out:
    ...     code = main(["--only", "lemma2_identity"])
    >>> code, out.getvalue().strip().splitlines()[-1]
    (0, '1 passed, 0 failed')
    """
    parser = argparse.ArgumentParser(
        prog="python -m robustlmi.derivations",
        description="Verify every derivation of Ngo & Godtliebsen symbolically (sympy).",
    )
    parser.add_argument("--only", action="append", metavar="NAME", help="run only NAME")
    parser.add_argument("--latex", metavar="PATH", help="write the statements page to PATH")
    parser.add_argument("--list", action="store_true", help="list the checks and exit")
    parser.add_argument("-v", "--verbose", action="store_true", help="print every detail")
    args = parser.parse_args(None if argv is None else list(argv))

    if args.latex:
        path = Path(args.latex)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(render_markdown(), encoding="utf-8")
        print(f"wrote {path} ({len(CHECKS)} checks)")
        return 0
    if args.list:
        for c in CHECKS:
            print(f"{c.name:<36} {c.kind:<21} {c.reference}")
        return 0
    names = None
    if args.only:
        names = [n.strip() for item in args.only for n in item.split(",") if n.strip()]
        unknown = [n for n in names if n not in {c.name for c in CHECKS}]
        if unknown:
            print(f"unknown check(s): {', '.join(unknown)}", file=sys.stderr)
            return 2

    start = time.perf_counter()
    checks = CHECKS if names is None else tuple(get_check(n) for n in names)
    n_pass = n_fail = 0
    for check in checks:
        r = check.verify()
        status = "PASS" if r.passed else "FAIL"
        n_pass += r.passed
        n_fail += not r.passed
        print(f"{status}  {r.name:<36} {r.kind:<21} {r.seconds:6.2f} s  residual {r.residual:.3g}")
        print(f"      {r.reference}")
        if args.verbose or not r.passed:
            for line in r.detail.splitlines():
                print(f"        {line}")
        sys.stdout.flush()
    print(f"Total time: {time.perf_counter() - start:.2f} s")
    print(f"{n_pass} passed, {n_fail} failed")
    return 0 if n_fail == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
