"""Checks of the errata of the critic (the least-squares estimate of ``P``).

* ``erratum1_least_squares`` and ``erratum1_kronecker_basis``: erratum E1, Eq. (10) with
  ``X, Y`` of Eqs. (11)-(14), and the basis of Eqs. (5)-(6);
* ``erratum2_interval_sign``: erratum E2, Eqs. (15)-(16).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import sympy as sp
from sympy.matrices import ShapeError

from .framework import KIND_ERRATUM, Statement, Verdict, _combine, _expect_failure, _register
from .problem import _SEED, _scalar, _vector
from .verify import verify_equality

__all__: list[str] = []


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
