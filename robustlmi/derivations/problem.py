"""The paper's matrices as sympy objects: :class:`SymbolicProblem` and generic matrices.

:func:`symbolic_problem` builds ``A, B, K_i, K_{i+1}, P, P_hat, ΔP, Q, R`` either as
:class:`sympy.MatrixSymbol` objects of symbolic size (general ``n``) or as explicit matrices
whose entries are independent real symbols (the sizes of :data:`SIZES`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import sympy as sp

__all__ = ["SIZES", "SymbolicProblem", "symbolic_matrix", "symbolic_problem"]

#: Explicit sizes ``(n, m)`` used for the generic symbolic matrices.
SIZES: tuple[tuple[int, int], ...] = ((2, 1), (3, 2))

_SEED = 20261213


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


def _G() -> SymbolicProblem:
    return symbolic_problem()


def _trajectory(n: int) -> tuple[sp.Symbol, sp.Matrix]:
    """``x(t)`` as a vector of undefined real functions of ``t``."""
    t = sp.Symbol("t", real=True)
    return t, sp.Matrix([sp.Function(f"x_{i + 1}", real=True)(t) for i in range(n)])


def _scalar(M: Any) -> Any:
    """The single entry of a 1x1 matrix."""
    return sp.Matrix(M)[0, 0]
