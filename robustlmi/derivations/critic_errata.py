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


def _iv_model() -> dict[str, Any]:
    """The scalar IRL interval of errata E20: closed loop ``dx = a x dt + s dW`` (``a < 0``),
    cost ``q x^2``, measurements ``y = x + v`` with ``E v^2 = r^2``."""
    a = sp.Symbol("a", negative=True)
    s, q, r, T, t = sp.symbols("s q r T t", positive=True)
    xk, v_k, v_k1, eta = sp.symbols("x_k v_k v_k1 eta", real=True)
    phi = sp.exp(a * T)
    var_eta = s**2 * (phi**2 - 1) / (2 * a)  # Itô isometry: Var of x(t+T) given x(t)
    second_moment = sp.exp(2 * a * t) * xk**2 + s**2 * (sp.exp(2 * a * t) - 1) / (2 * a)
    cost_mean = q * sp.integrate(second_moment, (t, 0, T))  # E[d_k | F_k]
    P = -q / (2 * a)  # Lyapunov: 2 a P + q = 0
    c = sp.simplify(cost_mean.subs(xk, 0) + P * var_eta)  # the intercept of errata E20
    return dict(a=a, s=s, q=q, r=r, T=T, xk=xk, v_k=v_k, v_k1=v_k1, eta=eta, phi=phi,
                var_eta=var_eta, cost_mean=cost_mean, P=P, c=c)


def _gaussian_mean(expr: Any, variances: dict[Any, Any]) -> Any:
    """``E[expr]`` over independent zero-mean Gaussians (polynomial ``expr``): every monomial
    ``z^k`` becomes its moment ``(k - 1)!! sigma^k`` for even ``k``, 0 for odd ``k``."""
    poly = sp.Poly(sp.expand(expr), *variances)
    total = sp.Integer(0)
    for powers, coeff in poly.terms():
        term = coeff
        for z, k in zip(variances, powers, strict=True):
            term *= 0 if k % 2 else sp.factorial2(k - 1) * variances[z] ** sp.Rational(k, 2)
        total += term
    return sp.simplify(total)


def _st_iv() -> tuple[Statement, ...]:
    return (
        Statement(r"E[z_k \varepsilon_k]", "=", 0,
                  r"$z_k = (\phi(y_{k-1}), 1)$, $\varepsilon_k = d_k - (\phi(y_k) - "
                  r"\phi(y_{k+1}))^T w - c$"),
        Statement(r"E[(\phi(y_k) - \phi(y_{k+1})) \varepsilon_k]", "≠", 0,
                  "least squares: errors in variables"),
        Statement("c", "=", r"E[d_k \mid x_k = 0] + \mathrm{tr}(P \Sigma_\eta)",
                  "the intercept process noise adds"),
    )


@_register(
    "erratum20_iv_moment",
    "Erratum E20; Eqs. (7) and (11) with measurement and process noise",
    KIND_ERRATUM,
    "Given everything measured up to the start of interval k, the IRL residual with the "
    "intercept c has conditional mean 0, so any function of the earlier measurement y_{k-1} "
    "is a valid instrument; the least-squares moment E[X_k eps_k] is not 0.",
    _st_iv,
)
def _v_iv() -> Verdict:
    m = _iv_model()
    P, xk, v_k, v_k1, eta = m["P"], m["xk"], m["v_k"], m["v_k1"], m["eta"]
    x_next = m["phi"] * xk + eta
    y_k, y_next = xk + v_k, x_next + v_k1
    regressor = y_k**2 - y_next**2
    noise = {v_k: m["r"] ** 2, v_k1: m["r"] ** 2, eta: m["var_eta"]}
    # E[eps_k | F_k]: the cost's conditional mean, the measurement noise and the state's
    # step are independent of F_k, which holds x_k and every earlier measurement
    conditional = _gaussian_mean(m["cost_mean"] - P * regressor - m["c"], noise)
    # least squares: the measured regressor against the measurement part of the residual
    ols_moment = _gaussian_mean(regressor * (-P) * ((y_k**2 - xk**2) - (y_next**2 - x_next**2)),
                                noise)
    lyapunov = m["q"] * (m["phi"] ** 2 - 1) / (2 * m["a"]) - P * (1 - m["phi"] ** 2)
    return _combine([
        ("E[eps_k | F_k] = 0 for every x_k, so E[z_k eps_k] = 0",
         verify_equality(conditional, 0)),
        ("discrete Lyapunov step P - phi^2 P = int e^{2at} q dt", verify_equality(lyapunov, 0)),
        _expect_failure("E[X_k eps_k] = 0 (least squares)", verify_equality(ols_moment, 0)),
    ], "scalar loop dx = a x dt + s dW, y = x + v")
