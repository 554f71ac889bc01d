"""The critic: integral-RL least squares for the value kernel, with confidence intervals.

Along the closed loop ``u = -K x`` the IRL Bellman equation (paper Eq. 7, Lemma 1) reads

.. math::
    x(t)^T P x(t) - x(t+T)^T P x(t+T) = \\int_t^{t+T} (x^T Q x + u^T R u)\\, d\\tau ,

which is linear in the ``n (n + 1) / 2`` independent entries of the symmetric ``P``. Each
interval gives one row of a regression; ordinary least squares gives ``P_hat`` and the usual
standard errors give an elementwise interval ``P_hat ± D``.

Conventions (errata E1-E3):

* The basis is the half-vectorised quadratic basis with the off-diagonal products weighted by
  two, ``phi(x) = [x_1^2, 2 x_1 x_2, ..., x_n^2]``, so each coefficient *is* ``P_ij``.
* The estimate is computed from a QR factorisation of the column-equilibrated regressor; the
  normal equations are never formed and no inverse is taken explicitly.
* The cost integral includes ``u^T R u``: it is the cost the actor's Lyapunov identity uses.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import linalg, stats

from ._linalg import solve_triangular
from ._validation import as_float_array
from ._vectorize import quadratic_basis as _quadratic_basis
from ._vectorize import unvech, vech
from .exceptions import (
    InsufficientDataError,
    InsufficientExcitationError,
    InvalidInputError,
    ShapeError,
)
from .intervals import IntervalMatrix, worst_case_norm

__all__ = [
    "ValueFunctionEstimate",
    "fit_value_function",
    "regress_value_kernel",
    "chained_episodes",
    "COVARIANCES",
    "quadratic_basis",
    "basis_pairs",
    "vech_to_symmetric",
    "symmetric_to_vech",
]


def basis_pairs(n: int) -> list[tuple[int, int]]:
    """The state-index pairs ``(i, j)``, ``i <= j``, of the quadratic basis, in its order.

    Parameters
    ----------
    n : int
        Number of states.

    Returns
    -------
    list of tuple of int
        The ``n (n + 1) / 2`` pairs, row by row of the upper triangle: the order of the
        coefficients ``w`` and of :func:`quadratic_basis`.

    Raises
    ------
    TypeError
        If ``n`` is not an integer.

    Examples
    --------
    >>> basis_pairs(2)
    [(0, 0), (0, 1), (1, 1)]
    >>> len(basis_pairs(4)) == 4 * 5 // 2
    True
    """
    return [(i, j) for i in range(n) for j in range(i, n)]


def quadratic_basis(x) -> np.ndarray:
    """The weighted vech basis ``phi(x)`` with ``phi(x) @ symmetric_to_vech(P) = x^T P x``.

    Parameters
    ----------
    x : array_like, shape (n,) or (N, n)

    Returns
    -------
    ndarray, shape (n (n + 1) / 2,) or (N, n (n + 1) / 2)
        ``x_i x_j`` for ``i <= j``, off-diagonal products multiplied by 2.

    Raises
    ------
    ValueError
        If ``x`` cannot be converted to a float array (ragged or non-numeric input).

    See Also
    --------
    basis_pairs : the state-index pairs of its entries, in order.
    symmetric_to_vech, vech_to_symmetric : between ``P`` and its coefficient vector.
    fit_value_function : regresses the cost integrals on differences of this basis.

    Examples
    --------
    >>> import numpy as np
    >>> P = np.array([[2.0, 0.5], [0.5, 1.0]]); x = np.array([1.0, 3.0])
    >>> bool(np.isclose(quadratic_basis(x) @ symmetric_to_vech(P), x @ P @ x))
    True
    """
    return _quadratic_basis(x)  # the vech convention of errata E1, robustlmi._vectorize


def symmetric_to_vech(P) -> np.ndarray:
    """The upper-triangle entries of ``P`` in the order of :func:`basis_pairs`.

    Parameters
    ----------
    P : array_like, shape (n, n)
        A symmetric matrix (only its upper triangle is read).

    Returns
    -------
    w : ndarray, shape (n (n + 1) / 2,)
        ``P_ij`` for ``i <= j``; the coefficient vector of the weighted basis.

    Raises
    ------
    IndexError
        If ``P`` is not two-dimensional with at least as many columns as rows.
    ValueError
        If ``P`` cannot be converted to a float array.

    Examples
    --------
    >>> import numpy as np
    >>> P = np.array([[2.0, 0.5], [0.5, 1.0]])
    >>> symmetric_to_vech(P).tolist()
    [2.0, 0.5, 1.0]
    >>> bool(np.array_equal(vech_to_symmetric(symmetric_to_vech(P), 2), P))  # round trip
    True
    """
    return vech(P)


def vech_to_symmetric(w, n: int) -> np.ndarray:
    """Rebuild the symmetric ``(n, n)`` matrix whose upper triangle is ``w``.

    Parameters
    ----------
    w : array_like, shape (n (n + 1) / 2,)
        Upper-triangle entries in the order of :func:`basis_pairs`.
    n : int
        Number of states.

    Returns
    -------
    ndarray, shape (n, n)
        The symmetric matrix; also used to place the interval radii into ``D``.

    Raises
    ------
    ShapeError
        If ``w`` does not have ``n (n + 1) / 2`` entries.

    Examples
    --------
    >>> import numpy as np
    >>> M = vech_to_symmetric([1.0, 2.0, 3.0], 2)
    >>> M.tolist()
    [[1.0, 2.0], [2.0, 3.0]]
    >>> bool(np.array_equal(M, M.T))
    True
    """
    w = np.asarray(w, dtype=float)
    if w.shape != (n * (n + 1) // 2,):
        raise ShapeError(f"w must have shape ({n * (n + 1) // 2},), got {w.shape}")
    return unvech(w, n)


@dataclass(frozen=True)
class ValueFunctionEstimate:
    """Result of :func:`fit_value_function`.

    Attributes
    ----------
    P_hat : ndarray, shape (n, n)
        Least-squares estimate of the value kernel (symmetric).
    D : ndarray, shape (n, n)
        Symmetric, non-negative half-width of the interval ``P_hat ± D``.
    beta : float
        Exact worst-case norm ``||D||_2`` of ``dP`` over the box (errata E7).
    w : ndarray
        Coefficients in the order of :func:`basis_pairs` (equal to the entries of ``P_hat``).
    w_radius : ndarray
        Interval half-width of each coefficient.
    residual_variance : float
        ``e^T e / (N - p)``.
    rank : int
        Numerical rank of the column-equilibrated regressor.
    condition_number : float
        Its 2-norm condition number (``inf`` when rank deficient).
    n_samples : int
        Number of intervals ``N``.
    n_params : int
        ``p = n (n + 1) / 2``.
    confidence : float
        Nominal confidence level ``1 - theta``.
    joint : bool
        Whether the box is a joint (Bonferroni) box rather than per-coefficient intervals.
    quantile : float
        The quantile multiplying each standard error.
    singular_values : ndarray
        Singular values of the column-equilibrated regressor, largest first.
    weak_directions : list of tuple
        Basis pairs ``(i, j)`` that dominate the weakest singular direction.
    residuals : ndarray, shape (N,)
        Least-squares residuals ``Y - X w``.
    lack_of_fit_pvalue : float
        p-value of the held-out lack-of-fit test (``nan`` without held-out intervals): small
        values mean the held-out intervals do not satisfy the fitted Bellman equation, e.g.
        because the data break the model's assumptions (saturation, nonlinearity, offset).
    n_holdout : int
        Number of held-out intervals.
    variance_pvalue : float
        p-value of the residual variance against a known noise level (``nan`` when none was
        given); small values mean the residuals are larger than the noise explains.
    covariance : str
        The coefficient covariance behind ``w_radius`` (``"ols"``, ``"cluster"``, ``"hac"``).
    """

    P_hat: np.ndarray
    D: np.ndarray
    beta: float
    w: np.ndarray
    w_radius: np.ndarray
    residual_variance: float
    rank: int
    condition_number: float
    n_samples: int
    n_params: int
    confidence: float
    joint: bool
    quantile: float
    singular_values: np.ndarray = field(repr=False)
    weak_directions: list = field(default_factory=list)
    residuals: np.ndarray = field(default=None, repr=False)
    lack_of_fit_pvalue: float = float("nan")
    n_holdout: int = 0
    variance_pvalue: float = float("nan")
    covariance: str = "ols"

    @property
    def interval(self) -> IntervalMatrix:
        """The box ``P_hat ± D`` as an :class:`~robustlmi.intervals.IntervalMatrix`."""
        return IntervalMatrix.from_center_radius(self.P_hat, self.D)

    @property
    def margin(self) -> float:
        """``λ_min(P_hat) - beta``; positive iff every ``P`` in the box is positive definite
        by the quick test of errata E8."""
        return float(np.linalg.eigvalsh(self.P_hat)[0] - self.beta)

    def covers(self, P, *, atol: float = 0.0) -> bool:
        """Whether the box ``P_hat ± D`` contains the symmetric matrix ``P``."""
        return self.interval.contains(P, atol=atol)


def _check_inputs(x_start, x_end, cost):
    x_start = as_float_array("x_start", x_start)
    x_end = as_float_array("x_end", x_end)
    cost = as_float_array("cost", cost)
    if x_start.ndim != 2:
        raise ShapeError(f"x_start must have shape (N, n), got {x_start.shape}")
    if x_end.shape != x_start.shape:
        raise ShapeError(f"x_end must have the shape of x_start {x_start.shape}, got {x_end.shape}")
    if cost.shape != (x_start.shape[0],):
        raise ShapeError(f"cost must have shape ({x_start.shape[0]},), got {cost.shape}")
    return x_start, x_end, cost


def fit_value_function(
    x_start,
    x_end,
    cost,
    *,
    confidence: float = 0.95,
    joint: bool = False,
    quantile: str = "normal",
    rank_tol: float | None = None,
    max_condition: float | None = None,
    holdout: float = 0.0,
    noise_variance: float | None = None,
    covariance: str = "ols",
    episodes=None,
    hac_lags: int | None = None,
) -> ValueFunctionEstimate:
    r"""Estimate the value kernel ``P`` of the current gain from IRL data, with intervals.

    Parameters
    ----------
    x_start, x_end : array_like, shape (N, n)
        States at the start and the end of each interval of length ``T``.
    cost : array_like, shape (N,)
        Integral of ``x^T Q x + u^T R u`` over each interval (errata E3).
    confidence : float, optional
        Confidence level ``1 - theta`` in (0, 1); default 0.95.
    joint : bool, optional
        If True, widen the intervals by Bonferroni (``theta / p`` each) so that the whole box
        covers the true coefficients with probability at least ``confidence``. Default False:
        per-coefficient intervals as in the paper.
    quantile : {"normal", "t"}, optional
        Standard-normal quantile as in the paper (default), or Student's t with ``N - p``
        degrees of freedom, exact for Gaussian residuals.
    rank_tol : float, optional
        Relative singular-value threshold for the rank; default ``max(N, p) * eps``.
    max_condition : float, optional
        If given, a condition number above it is treated as insufficient excitation.
    holdout : float, optional
        Fraction of the intervals (the last ones) held out of the fit for a lack-of-fit test:
        their standardised prediction residuals ``e / sqrt(sigma2 (1 + x^T (X^T X)^{-1} x))``
        are compared with the t distribution (``lack_of_fit_pvalue``). Default 0: no test.
    noise_variance : float, optional
        Known variance of the noise on each row's cost. The residual variance must agree
        with it: ``variance_pvalue`` is the upper-tail probability of
        ``(N - p) sigma2 / noise_variance`` under chi-square with ``N - p`` degrees of
        freedom. A misspecified model (saturated on-policy data, a nonlinear plant) inflates
        ``sigma2`` however consistent it looks within the sample.
    covariance : {"ols", "cluster", "hac"}, optional
        Covariance of the coefficients behind the interval radii. ``"ols"`` (default) is the
        paper's ``tau_j sigma2``, which assumes independent, equal-variance rows. Chained
        intervals share an endpoint measurement, so their residuals are correlated, and the
        noise grows with the state: ``"cluster"`` is the cluster-robust (sandwich) covariance
        by episode, ``"hac"`` the Newey-West covariance with a Bartlett kernel (see Notes).
    episodes : array_like of shape (N,), optional
        Episode label of each row, for ``covariance="cluster"``. Default: rows ``k`` and
        ``k + 1`` are one episode when they are chained, ``x_end[k] == x_start[k + 1]``.
    hac_lags : int, optional
        Bandwidth of ``covariance="hac"``. Default ``floor(4 (N / 100)^(2/9))`` (Newey and
        West's rule).

    Returns
    -------
    ValueFunctionEstimate
        ``P_hat``, ``D``, ``beta``, the residual variance, rank, condition number, ``N``.

    Raises
    ------
    ShapeError
        If the shapes of ``x_start``, ``x_end`` and ``cost`` disagree.
    NonFiniteError
        If any input holds NaN or infinity.
    InsufficientDataError
        If ``N <= n (n + 1) / 2``: the residual variance needs ``N - p >= 1``.
    InsufficientExcitationError
        If the regressor is rank deficient, or worse conditioned than ``max_condition``. The
        message gives the rank found, the rank needed and the weakest state pairs.
    InvalidInputError
        If ``confidence`` is not in (0, 1) or ``quantile`` is unknown.

    See Also
    --------
    robustlmi.offpolicy.fit_value_function_offpolicy
        The same estimate from data taken under any input.
    regress_value_kernel : the least-squares engine behind both critics.
    quadratic_basis : the regressor ``phi(x)`` of the IRL Bellman equation (Eq. 7).
    robustlmi.simulate.collect_irl_data : simulates the data it takes.
    robustlmi.update.robust_policy_update : the update that uses the estimate and its box.
    robustlmi.analysis.value_kernel : the true kernel, when the plant is known.

    Notes
    -----
    Row ``k`` of the regression is

    .. math::
        (\phi(x_k(t)) - \phi(x_k(t+T)))^T w = d_k, \qquad
        d_k = \int_t^{t+T} x^T Q x + u^T R u \, d\tau ,

    with the OLS estimate :math:`\hat w = (X^T X)^{-1} X^T Y` (the printed
    :math:`(X X^T) X Y` is a typo, errata E1), computed by QR. The interval of
    coefficient :math:`j` is :math:`\hat w_j \pm q_{1-\theta/2}\sqrt{\tau_j \hat\sigma^2}` with
    :math:`\tau_j = [(X^T X)^{-1}]_{jj}`, :math:`\hat\sigma^2 = e^T e / (N - p)` (errata
    E2; the printed ``[-q s, -q s]`` is a sign typo). With ``covariance="cluster"`` or
    ``"hac"``, :math:`\tau_j \hat\sigma^2` is replaced by the diagonal of the sandwich
    :math:`(X^T X)^{-1} S (X^T X)^{-1}`: :math:`S = c \sum_g X_g^T e_g e_g^T X_g` over the
    :math:`G` episodes with :math:`c = \frac{G}{G-1}\frac{N-1}{N-p}`, or
    :math:`S = \frac{N}{N-p}(\Gamma_0 + \sum_{l=1}^{L} (1 - \frac{l}{L+1})
    (\Gamma_l + \Gamma_l^T))` with :math:`\Gamma_l = \sum_t x_t e_t e_{t-l} x_{t-l}^T`
    (the conventions of statsmodels' ``cov_type="cluster"`` and ``cov_type="HAC"`` with
    ``use_correction=True``, which the tests check to rounding).

    References
    ----------
    Ngo & Godtliebsen, Section 2.1, Eqs. (7)-(14); Vrabie et al., *Optimal Adaptive Control
    and Differential Games by Reinforcement Learning Principles*, 2013.

    Examples
    --------
    >>> import numpy as np
    >>> P = np.array([[2.0, 0.3], [0.3, 1.0]])
    >>> rng = np.random.default_rng(0)
    >>> x0 = rng.standard_normal((10, 2)); x1 = 0.5 * x0
    >>> d = np.einsum("ki,ij,kj->k", x0, P, x0) - np.einsum("ki,ij,kj->k", x1, P, x1)
    >>> est = fit_value_function(x0, x1, d)
    >>> bool(np.allclose(est.P_hat, P))
    True
    """
    x_start, x_end, cost = _check_inputs(x_start, x_end, cost)
    n = x_start.shape[1]
    X = quadratic_basis(x_start) - quadratic_basis(x_end)
    if covariance == "cluster" and episodes is None:
        episodes = chained_episodes(x_start, x_end)
    return regress_value_kernel(X, cost, n, confidence=confidence, joint=joint,
                                quantile=quantile, rank_tol=rank_tol,
                                max_condition=max_condition, holdout=holdout,
                                noise_variance=noise_variance, covariance=covariance,
                                groups=episodes, hac_lags=hac_lags)


def chained_episodes(x_start, x_end) -> np.ndarray:
    """Episode labels of IRL rows: a new episode starts where a row is not chained to the last.

    Parameters
    ----------
    x_start, x_end : array_like, shape (N, n)
        States at the start and the end of each interval, in the order collected.

    Returns
    -------
    ndarray of int, shape (N,)
        ``0, 0, ..., 1, 1, ...``: rows ``k`` and ``k + 1`` share a label when
        ``x_end[k] == x_start[k + 1]`` exactly (one trajectory, with the measurement at their
        common endpoint shared).

    Examples
    --------
    >>> import numpy as np
    >>> x = np.array([[1.0, 0.0], [0.5, 0.1], [0.2, 0.1], [3.0, 1.0], [1.0, 0.5]])
    >>> chained_episodes(x[[0, 1, 3]], x[[1, 2, 4]]).tolist()
    [0, 0, 1]
    """
    x_start = np.asarray(x_start, dtype=float)
    x_end = np.asarray(x_end, dtype=float)
    breaks = ~np.all(x_end[:-1] == x_start[1:], axis=1)
    return np.concatenate([[0], np.cumsum(breaks)]).astype(int)


def regress_value_kernel(
    X,
    Y,
    n: int,
    *,
    confidence: float = 0.95,
    joint: bool = False,
    quantile: str = "normal",
    rank_tol: float | None = None,
    max_condition: float | None = None,
    holdout: float = 0.0,
    noise_variance: float | None = None,
    covariance: str = "ols",
    groups=None,
    hac_lags: int | None = None,
) -> ValueFunctionEstimate:
    """Least squares ``X w ≈ Y`` for the weighted-vech coefficients of a value kernel.

    The engine behind :func:`fit_value_function` and
    :func:`robustlmi.offpolicy.fit_value_function_offpolicy`: column equilibration, rank and
    conditioning checks, QR solve, per-coefficient or joint intervals, and the optional
    held-out lack-of-fit test. Parameters are those of :func:`fit_value_function`; ``X`` has
    ``n (n + 1) / 2`` columns in the order of :func:`basis_pairs`.

    Parameters
    ----------
    X : array_like, shape (N, n (n + 1) / 2)
        Regressor, one row per interval (for on-policy IRL,
        ``quadratic_basis(x_start) - quadratic_basis(x_end)``).
    Y : array_like, shape (N,)
        Right-hand side (for on-policy IRL, the cost integrals).
    n : int
        Number of states.
    confidence, joint, quantile, rank_tol, max_condition, holdout, noise_variance : optional
        As in :func:`fit_value_function`.
    covariance, hac_lags : optional
        As in :func:`fit_value_function`.
    groups : array_like of shape (N,), optional
        Cluster label of each row (before the holdout split), required by
        ``covariance="cluster"``.

    Returns
    -------
    ValueFunctionEstimate

    Raises
    ------
    InsufficientDataError, InsufficientExcitationError, InvalidInputError
        As :func:`fit_value_function`.

    Examples
    --------
    >>> import numpy as np
    >>> P = np.array([[2.0, 0.3], [0.3, 1.0]])
    >>> x0 = np.random.default_rng(0).standard_normal((10, 2)); x1 = 0.5 * x0
    >>> X = quadratic_basis(x0) - quadratic_basis(x1)
    >>> est = regress_value_kernel(X, X @ symmetric_to_vech(P), 2)
    >>> bool(np.allclose(est.P_hat, P))
    True
    """
    X = np.asarray(X, dtype=float)
    Y = np.asarray(Y, dtype=float)
    if not 0.0 < float(confidence) < 1.0:
        raise InvalidInputError(f"confidence must lie in (0, 1), got {confidence}")
    if quantile not in ("normal", "t"):
        raise InvalidInputError(f"quantile must be 'normal' or 't', got {quantile!r}")
    if not 0.0 <= float(holdout) < 0.5:
        raise InvalidInputError(f"holdout must lie in [0, 0.5), got {holdout}")
    groups = _check_covariance(covariance, groups, hac_lags, X.shape[0])
    p = n * (n + 1) // 2
    n_holdout = int(round(float(holdout) * X.shape[0]))
    X_out, Y_out = X[X.shape[0] - n_holdout :], Y[Y.shape[0] - n_holdout :]
    X, Y = X[: X.shape[0] - n_holdout], Y[: Y.shape[0] - n_holdout]
    N = X.shape[0]
    if N <= p:
        raise InsufficientDataError(
            f"need more than n(n+1)/2 = {p} intervals for n = {n} states, got N = {N}"
            + (f" after holding out {n_holdout}" if n_holdout else "")
        )
    safe_norm, singular_values, rank, condition, weak_directions = _excitation(
        X, n, rank_tol=rank_tol, max_condition=max_condition)
    Xs = X / safe_norm
    q_factor, r_factor = linalg.qr(Xs, mode="economic")
    w_scaled = solve_triangular(r_factor, q_factor.T @ Y, lower=False)
    w = w_scaled / safe_norm
    residuals = Y - X @ w
    dof = N - p
    sigma2 = float(residuals @ residuals / dof)
    # R^{-1} of the triangular factor (LAPACK trtri): diag((X^T X)^{-1}) = row norms of R^{-1}
    r_inverse, info = linalg.lapack.dtrtri(r_factor, lower=0)
    if info != 0:  # pragma: no cover - excluded by the rank check above
        raise InsufficientExcitationError(
            "insufficient excitation: the triangular factor of the regressor is singular",
            rank=rank, required_rank=p, weak_directions=weak_directions,
        )
    if covariance == "ols":
        variance = np.sum(r_inverse**2, axis=1) / safe_norm**2 * sigma2  # tau_j sigma2, E2
    else:
        variance = _robust_variance(X / safe_norm, residuals, r_inverse, covariance,
                                    None if groups is None else groups[:N], hac_lags)
        variance = variance / safe_norm**2
    q = _interval_quantile(confidence, joint, quantile, p, dof)
    w_radius = q * np.sqrt(variance)
    P_hat = vech_to_symmetric(w, n)
    D = vech_to_symmetric(w_radius, n)
    pvalue = float("nan")
    if n_holdout:
        pvalue = _holdout_pvalue(X_out / safe_norm @ r_inverse, Y_out, X_out @ w, sigma2, dof)
    variance_pvalue = float("nan")
    if noise_variance is not None:
        if not noise_variance > 0:
            raise InvalidInputError(f"noise_variance must be > 0, got {noise_variance}")
        variance_pvalue = float(stats.chi2.sf(dof * sigma2 / float(noise_variance), dof))
    return ValueFunctionEstimate(
        P_hat=P_hat,
        D=D,
        beta=worst_case_norm(D),
        w=w,
        w_radius=w_radius,
        residual_variance=sigma2,
        rank=rank,
        condition_number=condition,
        n_samples=N,
        n_params=p,
        confidence=float(confidence),
        joint=bool(joint),
        quantile=q,
        singular_values=singular_values,
        weak_directions=weak_directions,
        residuals=residuals,
        lack_of_fit_pvalue=pvalue,
        n_holdout=n_holdout,
        variance_pvalue=variance_pvalue,
        covariance=covariance,
    )


def _excitation(X: np.ndarray, n: int, *, rank_tol: float | None,
                max_condition: float | None) -> tuple:
    """Column scales, singular values, rank, condition number and weakest state pairs of the
    regressor ``X``, equilibrated so that they do not depend on the states' units.

    Raises :class:`InsufficientExcitationError` when the rank is short or the condition number
    exceeds ``max_condition``.
    """
    N, p = X.shape[0], n * (n + 1) // 2
    pairs = basis_pairs(n)
    column_norm = np.linalg.norm(X, axis=0)
    safe_norm = np.where(column_norm > 0, column_norm, 1.0)
    singular_values, right_vectors = linalg.svd(X / safe_norm, full_matrices=False)[1:]
    tol = (rank_tol if rank_tol is not None else max(N, p) * np.finfo(float).eps)
    rank = int(np.sum(singular_values > tol * singular_values[0])) if singular_values[0] > 0 else 0
    condition = (
        float(singular_values[0] / singular_values[-1]) if singular_values[-1] > 0 else np.inf
    )
    weakest = np.abs(right_vectors[-1])
    order = np.argsort(weakest)[::-1]
    weak_directions = [pairs[k] for k in order if weakest[k] > 0.25]
    if rank < p or (max_condition is not None and condition > max_condition):
        reason = (
            f"rank {rank} of {p} needed" if rank < p
            else f"condition number {condition:.3g} exceeds max_condition {max_condition:.3g}"
        )
        raise InsufficientExcitationError(
            f"insufficient excitation: the IRL regressor has {reason}; the weakest direction "
            f"involves the state pairs {weak_directions}. Excite these states, or collect "
            "intervals from more varied initial states.",
            rank=rank,
            required_rank=p,
            weak_directions=weak_directions,
        )
    return safe_norm, singular_values, rank, condition, weak_directions


#: The coefficient covariances of the critic: the paper's, by episode, and Newey-West.
COVARIANCES = ("ols", "cluster", "hac")


def _check_covariance(covariance: str, groups, hac_lags, n_rows: int):
    """Validate the covariance options; ``groups`` as an array (or None)."""
    if covariance not in COVARIANCES:
        raise InvalidInputError(f"covariance must be one of {COVARIANCES}, got {covariance!r}")
    if hac_lags is not None and (isinstance(hac_lags, bool) or not isinstance(
            hac_lags, (int, np.integer)) or hac_lags < 0):
        raise InvalidInputError(f"hac_lags must be a non-negative integer, got {hac_lags!r}")
    if covariance != "cluster":
        return None
    if groups is None:
        raise InvalidInputError("covariance='cluster' needs groups (one label per row)")
    groups = np.asarray(groups)
    if groups.shape != (n_rows,):
        raise InvalidInputError(f"groups must have one label per row ({n_rows}), got shape "
                                f"{groups.shape}")
    return groups


def _robust_variance(Xs: np.ndarray, residuals: np.ndarray, r_inverse: np.ndarray,
                     covariance: str, groups, hac_lags: int | None) -> np.ndarray:
    """Diagonal of the sandwich covariance of the equilibrated coefficients (Notes of
    :func:`fit_value_function`): bread ``(Xs^T Xs)^{-1} = R^{-1} R^{-T}`` from the QR factor,
    meat from the per-row scores ``x_t e_t``, summed by cluster or over Bartlett-weighted
    lags."""
    N, p = Xs.shape
    bread = r_inverse @ r_inverse.T
    scores = Xs * residuals[:, None]
    if covariance == "cluster":
        index = np.unique(groups, return_inverse=True)[1].ravel()
        G = int(index.max()) + 1
        if G < 2:
            raise InvalidInputError(
                "covariance='cluster' needs at least 2 episodes; with one trajectory use "
                "covariance='hac'")
        sums = np.zeros((G, p))
        np.add.at(sums, index, scores)
        meat = sums.T @ sums * (G / (G - 1)) * ((N - 1) / (N - p))
    else:
        lags = int(np.floor(4.0 * (N / 100.0) ** (2.0 / 9.0))) if hac_lags is None else hac_lags
        meat = scores.T @ scores
        for lag in range(1, min(lags, N - 1) + 1):
            gamma = scores[lag:].T @ scores[:-lag]
            meat += (1.0 - lag / (lags + 1.0)) * (gamma + gamma.T)
        meat *= N / (N - p)
    return np.einsum("ij,jk,ik->i", bread, meat, bread)


def _interval_quantile(confidence: float, joint: bool, quantile: str, p: int, dof: int) -> float:
    """The quantile ``q_{1 - theta/2}`` of Eq. (15) (errata E2), Bonferroni-corrected over the
    ``p`` coefficients when ``joint``."""
    theta = 1.0 - float(confidence)
    if joint:
        theta /= p  # Bonferroni: the whole box covers with probability >= confidence
    if quantile == "normal":
        return float(stats.norm.ppf(1.0 - theta / 2.0))
    return float(stats.t.ppf(1.0 - theta / 2.0, dof))


def _holdout_pvalue(scaled_rows: np.ndarray, observed: np.ndarray, predicted: np.ndarray,
                    sigma2: float, dof: int) -> float:
    """p-value of the held-out lack-of-fit test: the standardised prediction residuals of the
    held-out rows are ~ t(dof) under the model, so their mean square is ~ F(n_holdout, dof)
    (approximately: the rows are independent of the fit). ``scaled_rows`` are the held-out
    regressor rows times the inverse triangular factor (their squared norms are the
    leverages)."""
    leverage = np.sum(scaled_rows**2, axis=1)
    scaled = (observed - predicted) / np.sqrt(sigma2 * (1.0 + leverage)) if sigma2 > 0 else (
        np.where(np.isclose(observed, predicted), 0.0, np.inf))
    statistic = float(np.mean(scaled**2))
    if not np.isfinite(statistic):
        return 0.0
    return float(stats.f.sf(statistic, len(observed), dof))
