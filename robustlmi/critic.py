"""The critic: integral-RL least squares for the value kernel, with confidence intervals.

Along the closed loop ``u = -K x`` the IRL Bellman equation (paper Eq. 7, Lemma 1) reads

.. math::
    x(t)^T P x(t) - x(t+T)^T P x(t+T) = \\int_t^{t+T} (x^T Q x + u^T R u)\\, d\\tau ,

which is linear in the ``n (n + 1) / 2`` independent entries of the symmetric ``P``. Each
interval gives one row of a regression. The paper fits it by ordinary least squares, with the
usual standard errors for an elementwise interval ``P_hat ± D`` (:data:`PAPER_CRITIC`). With
measured states, least squares is biased (errors in variables) and chained rows are
correlated, so the default estimate is instrumental variables with a jackknife covariance and
a joint box (errata E20), widened by a rounding floor (errata E21).

Conventions (errata E1-E3):

* The basis is the half-vectorised quadratic basis with the off-diagonal products weighted by
  two, ``phi(x) = [x_1^2, 2 x_1 x_2, ..., x_n^2]``, so each coefficient *is* ``P_ij``.
* The estimate is computed from a QR factorisation of the column-equilibrated regressor; the
  normal equations are never formed and no inverse is taken explicitly.
* The cost integral includes ``u^T R u``: it is the cost the actor's Lyapunov identity uses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np
from scipy import linalg, special

from ._critic_stats import (
    ROUNDING_PRECISION,
    block_labels,
    coefficient_covariance,
    jackknife_feasible,
    lagged_instruments,
    rounding_floor,
    solve_equilibrated,
)
from ._validation import as_choice, as_count, as_flag, as_float_array, as_generator, as_real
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
    "fit_chained_rows",
    "chained_episodes",
    "COVARIANCES",
    "ESTIMATORS",
    "PAPER_CRITIC",
    "ROUNDING_PRECISION",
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
        The coefficient covariance behind ``w_radius`` (``"ols"``, ``"cluster"``, ``"hac"``,
        ``"jackknife"``, ``"bootstrap"``).
    estimator : str
        ``"iv"`` (instrumental variables with an intercept, errata E20) or ``"ols"``.
    offset : float
        The fitted intercept ``c`` of ``"iv"`` (0 for ``"ols"``, or where the instruments do
        not identify it): the constant that process noise adds to each interval's Bellman
        equation.
    intercept : bool
        Whether ``offset`` was fitted.
    floor : ndarray, shape (n, n)
        The rounding floor included in ``D`` (errata E21).
    n_groups : int
        Clusters or blocks behind the cluster, jackknife or bootstrap covariance (else 0).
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
    estimator: str = "ols"
    offset: float = 0.0
    intercept: bool = False
    floor: np.ndarray = field(default=None, repr=False)
    n_groups: int = 0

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


#: The estimators of the critic: instrumental variables (errata E20) and least squares.
ESTIMATORS = ("auto", "iv", "ols")

#: The coefficient covariances of the critic.
COVARIANCES = ("auto", "ols", "cluster", "hac", "jackknife", "bootstrap")

#: The paper's critic (Eqs. 10-16): least squares, ``tau_j sigma2`` standard errors,
#: per-coefficient intervals, no rounding floor. ``fit_value_function(..., **PAPER_CRITIC)``.
PAPER_CRITIC = MappingProxyType(
    {"estimator": "ols", "covariance": "ols", "joint": False, "rounding": 0.0})


def fit_value_function(
    x_start,
    x_end,
    cost,
    *,
    confidence: float = 0.95,
    joint: bool = True,
    quantile: str = "normal",
    estimator: str = "auto",
    covariance: str = "auto",
    episodes=None,
    block_length: int | None = None,
    hac_lags: int | None = None,
    n_bootstrap: int = 999,
    random_state=None,
    rounding: float = ROUNDING_PRECISION,
    rank_tol: float | None = None,
    max_condition: float | None = None,
    holdout: float = 0.0,
    noise_variance: float | None = None,
) -> ValueFunctionEstimate:
    r"""Estimate the value kernel ``P`` of the current gain from IRL data, with a confidence box.

    Parameters
    ----------
    x_start, x_end : array_like, shape (N, n)
        Measured states at the start and the end of each interval of length ``T``, in the
        order collected.
    cost : array_like, shape (N,)
        Integral of ``x^T Q x + u^T R u`` over each interval (errata E3).
    confidence : float, optional
        Confidence level ``1 - theta`` in (0, 1); default 0.95.
    joint : bool, optional
        If True (default), widen the intervals by Bonferroni (``theta / p`` each) so that the
        whole box covers the true coefficients with probability ``confidence``: the premise of
        every certificate is that the *box* holds ``P``. False gives the paper's
        per-coefficient intervals, each of which covers its own coefficient.
    quantile : {"normal", "t"}, optional
        Standard-normal quantile as in the paper (default), or Student's t with ``N - p``
        degrees of freedom (``G - 1`` for the cluster, jackknife and bootstrap covariances
        over ``G`` groups).
    estimator : {"auto", "iv", "ols"}, optional
        ``"iv"``: instrumental variables with an intercept (errata E20). Each row with a
        chained predecessor is instrumented by the quadratic basis of the state measured one
        interval before it starts; the intercept absorbs the constant that process noise adds
        to the Bellman equation (left out when the instruments cannot identify it, as when
        every lagged state has the same norm). Consistent under measurement and process
        noise, where least squares is not. ``"ols"``: the paper's least squares. ``"auto"``
        (default) uses ``"iv"`` when at least ``p + 2`` rows have a chained predecessor, else
        ``"ols"``.
    covariance : {"auto", "ols", "cluster", "hac", "jackknife", "bootstrap"}, optional
        Covariance of the coefficients behind the radii. ``"ols"`` is the paper's
        ``tau_j sigma2`` (independent, equal-variance rows). Chained rows share an endpoint
        measurement and the noise grows with the state, so the others are robust to both:
        ``"cluster"`` (sandwich by episode), ``"hac"`` (Newey-West, Bartlett kernel),
        ``"jackknife"`` (delete one block, refit) and ``"bootstrap"`` (the moving-block
        bootstrap: resample runs of ``block_length`` consecutive intervals of one episode,
        with replacement, and refit). ``"auto"`` (default): ``"jackknife"`` when there are
        at least two blocks and every fit without one of them keeps more rows than
        coefficients, else ``"hac"``.
    episodes : array_like of shape (N,), optional
        Episode label of each row. Default: rows ``k`` and ``k + 1`` are one episode when they
        are chained, ``x_end[k] == x_start[k + 1]`` (:func:`chained_episodes`). Only rows of
        one episode instrument each other.
    block_length : int, optional
        Rows per block of the jackknife and the bootstrap; blocks never cross episodes.
        Default ``max(3, ceil(N^(1/3)))``.
    hac_lags : int, optional
        Bandwidth of ``covariance="hac"``. Default ``floor(4 (N / 100)^(2/9))`` (Newey and
        West's rule).
    n_bootstrap : int, optional
        Replicates of ``covariance="bootstrap"`` (default 999).
    random_state : int or numpy.random.Generator, optional
        Seed of the bootstrap's resampling.
    rounding : float, optional
        Relative precision of the data behind the rounding floor added to every radius
        (errata E21); default :data:`ROUNDING_PRECISION` (64 units of roundoff); 0 switches
        the floor off.
    rank_tol : float, optional
        Relative singular-value threshold for the rank; default ``max(N, p) * eps``.
    max_condition : float, optional
        If given, a condition number above it is treated as insufficient excitation.
    holdout : float, optional
        Fraction of the rows (the last ones) held out of the fit for a lack-of-fit test:
        their standardised prediction residuals ``e / sqrt(sigma2 (1 + h^T (H^T H)^{-1} h))``
        are compared with the t distribution (``lack_of_fit_pvalue``). Default 0: no test.
    noise_variance : float, optional
        Known variance of the noise on each row's cost. The residual variance must agree
        with it: ``variance_pvalue`` is the upper-tail probability of
        ``(N - p) sigma2 / noise_variance`` under chi-square with ``N - p`` degrees of
        freedom. A misspecified model (saturated on-policy data, a nonlinear plant) inflates
        ``sigma2`` however consistent it looks within the sample.

    Returns
    -------
    ValueFunctionEstimate
        ``P_hat``, ``D``, ``beta``, the estimator and covariance used, the intercept, the
        rounding floor, the residual variance, rank, condition number, ``N``.

    Raises
    ------
    ShapeError
        If the shapes of ``x_start``, ``x_end`` and ``cost`` disagree.
    NonFiniteError
        If any input holds NaN or infinity.
    InsufficientDataError
        If too few rows remain for the estimator (``N <= n (n + 1) / 2`` for least squares,
        fewer than ``p + 2`` chained rows for ``estimator="iv"``), or a jackknife or
        bootstrap refit is rank deficient.
    InsufficientExcitationError
        If the regressor is rank deficient, worse conditioned than ``max_condition``, or
        (for ``"iv"``) not determined by the instruments. The message gives the rank found,
        the rank needed and the weakest state pairs.
    InvalidInputError
        If ``confidence`` is not in (0, 1), or an option is unknown or out of range.

    See Also
    --------
    robustlmi.offpolicy.fit_value_function_offpolicy
        The same estimate from data taken under any input.
    regress_value_kernel : the estimation engine behind both critics.
    chained_episodes : the default episode labels.
    robustlmi.measurements.irl_data_from_samples : interval data from sampled measurements.
    quadratic_basis : the regressor ``phi(x)`` of the IRL Bellman equation (Eq. 7).
    robustlmi.simulate.collect_irl_data : simulates the data it takes.
    robustlmi.update.robust_policy_update : the update that uses the estimate and its box.
    robustlmi.analysis.value_kernel : the true kernel, when the plant is known.

    Notes
    -----
    Row ``k`` of the regression is

    .. math::
        (\phi(x_k(t)) - \phi(x_k(t+T)))^T w + c = d_k, \qquad
        d_k = \int_t^{t+T} x^T Q x + u^T R u \, d\tau ,

    with ``c = 0`` for least squares. The paper's estimate is
    :math:`\hat w = (X^T X)^{-1} X^T Y` (the printed :math:`(X X^T) X Y` is a typo, errata
    E1), computed here by QR. The instrumental-variable estimate is
    :math:`\hat w = (Z^T X)^{-1} Z^T Y` with :math:`z_k = (\phi(y_{k-1}), 1)`, the measured
    state one interval earlier: it is consistent because
    :math:`E[z_k \varepsilon_k] = 0` when the noise after :math:`t_{k-1}`'s measurement is
    independent of it (errata E20 proves it; its sympy check is ``erratum20_iv_moment``).
    The interval of coefficient :math:`j` is :math:`\hat w_j \pm (q\,s_j + f_j)`: :math:`q`
    the quantile (:math:`q_{1-\theta/2}` per coefficient, :math:`q_{1-\theta/(2p)}` for the
    joint box; errata E2 fixes the printed sign), :math:`s_j` the standard error from the
    chosen covariance and :math:`f_j` the rounding floor. The paper's covariance is
    :math:`\tau_j \hat\sigma^2` with :math:`\tau_j = [(X^T X)^{-1}]_{jj}` and
    :math:`\hat\sigma^2 = e^T e / (N - p)`. The sandwiches are
    :math:`(H^T H)^{-1} S (H^T H)^{-1}` with the scores :math:`h_t e_t` (:math:`H = X` for
    least squares, the projection of :math:`X` on the instruments for IV):
    :math:`S = c \sum_g H_g^T e_g e_g^T H_g` over the :math:`G` episodes with
    :math:`c = \frac{G}{G-1}\frac{N-1}{N-p}`, or
    :math:`S = \frac{N}{N-p}(\Gamma_0 + \sum_{l=1}^{L} (1 - \frac{l}{L+1})
    (\Gamma_l + \Gamma_l^T))` with :math:`\Gamma_l = \sum_t h_t e_t e_{t-l} h_{t-l}^T`
    (the conventions of statsmodels' ``cov_type="cluster"`` and ``cov_type="HAC"`` with
    ``use_correction=True``). The jackknife is
    :math:`\frac{G-1}{G}\sum_g (\hat w_{(g)} - \bar w)(\hat w_{(g)} - \bar w)^T` over the
    fits without block :math:`g`; the bootstrap is the covariance of the fits on moving
    blocks (every run of ``block_length`` consecutive rows of an episode) drawn with
    replacement until they hold about :math:`N` rows. The rounding floor is
    :math:`f = \rho\,|M|(|Y| + |X||\hat w|)` with :math:`\hat w = M Y`, the first-order
    bound of the change of :math:`\hat w` when every datum moves by :math:`\rho` of itself
    (errata E21).

    References
    ----------
    Ngo & Godtliebsen, Section 2.1, Eqs. (7)-(16); Vrabie et al., *Optimal Adaptive Control
    and Differential Games by Reinforcement Learning Principles*, 2013; Wooldridge,
    *Econometric Analysis of Cross Section and Panel Data*, 2nd ed., 2010, Ch. 5 (IV) and
    Ch. 4.3 (errors in variables); Künsch, "The jackknife and the bootstrap for general
    stationary observations", *Ann. Statist.* 17(3), 1989.

    Examples
    --------
    >>> import numpy as np
    >>> P = np.array([[2.0, 0.3], [0.3, 1.0]])
    >>> Phi = np.array([[0.6, 0.1], [-0.2, 0.5]])    # two chained trajectories of 8 steps
    >>> x = np.empty((2, 9, 2))                          # (episode, time, state)
    >>> x[:, 0] = [[1.0, -2.0], [1.5, 1.0]]
    >>> for k in range(8):
    ...     x[:, k + 1] = x[:, k] @ Phi.T
    >>> x_start, x_end = x[:, :-1].reshape(-1, 2), x[:, 1:].reshape(-1, 2)
    >>> V = lambda z: np.einsum("ki,ij,kj->k", z, P, z)
    >>> est = fit_value_function(x_start, x_end, V(x_start) - V(x_end))
    >>> bool(np.allclose(est.P_hat, P)), est.estimator, est.covariance, est.n_groups
    (True, 'iv', 'jackknife', 4)
    >>> fit_value_function(x_start, x_end, V(x_start) - V(x_end), **PAPER_CRITIC).estimator
    'ols'
    """
    _check_options(covariance, hac_lags, block_length, n_bootstrap, rounding, confidence,
                   quantile, holdout, joint=joint, random_state=random_state, rank_tol=rank_tol,
                   max_condition=max_condition, noise_variance=noise_variance)
    as_choice("estimator", estimator, ESTIMATORS)
    x_start, x_end, cost = _check_inputs(x_start, x_end, cost)
    X = quadratic_basis(x_start) - quadratic_basis(x_end)
    return fit_chained_rows(X, cost, x_start, x_end, estimator=estimator, episodes=episodes,
                            confidence=confidence, joint=joint, quantile=quantile,
                            covariance=covariance, block_length=block_length,
                            hac_lags=hac_lags, n_bootstrap=n_bootstrap,
                            random_state=random_state, rounding=rounding, rank_tol=rank_tol,
                            max_condition=max_condition, holdout=holdout,
                            noise_variance=noise_variance)


def fit_chained_rows(X, Y, x_start, x_end, *, estimator: str = "auto", episodes=None,
                     **options) -> ValueFunctionEstimate:
    """Fit the rows ``X w + c = Y`` of IRL data by the chosen estimator (both critics).

    Chooses the estimator (``"auto"``: instrumental variables when at least ``p + 2`` rows
    have a chained predecessor), builds the lagged instruments and the episode labels, and
    calls :func:`regress_value_kernel`.

    Parameters
    ----------
    X : ndarray, shape (N, n (n + 1) / 2)
        Regressor rows.
    Y : ndarray, shape (N,)
        Right-hand sides.
    x_start, x_end : ndarray, shape (N, n)
        The measured states of each row, which define the chaining and the instruments.
    estimator, episodes : optional
        As in :func:`fit_value_function`.
    **options
        The other keywords of :func:`regress_value_kernel`.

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
    >>> x = np.array([[1.0, 0.0], [0.5, 0.4], [0.1, 0.3], [2.0, 1.0], [1.0, 1.0], [0.2, 0.6],
    ...               [0.0, 0.2]])
    >>> x_start, x_end = x[[0, 1, 3, 4, 5]], x[[1, 2, 4, 5, 6]]   # two episodes
    >>> X = quadratic_basis(x_start) - quadratic_basis(x_end)
    >>> fit_chained_rows(X, X @ [2.0, 0.1, 1.0], x_start, x_end, covariance="ols").estimator
    'ols'
    """
    n = x_start.shape[1]
    p = n * (n + 1) // 2
    if estimator not in ESTIMATORS:
        raise InvalidInputError(f"estimator must be one of {ESTIMATORS}, got {estimator!r}")
    episodes = (chained_episodes(x_start, x_end) if episodes is None
                else _check_labels("episodes", episodes, x_start.shape[0]))
    rows, lagged = lagged_instruments(x_start, episodes)
    if estimator == "auto":
        estimator = "iv" if rows.size >= p + 2 else "ols"
    if estimator == "ols":
        return regress_value_kernel(X, Y, n, groups=episodes, **options)
    if rows.size < p + 2:
        raise InsufficientDataError(
            f"estimator='iv' needs at least p + 2 = {p + 2} intervals whose predecessor is "
            f"chained to them (x_end[k-1] == x_start[k]), got {rows.size}; record episodes of "
            "two or more consecutive intervals, or pass estimator='ols'")
    instruments = quadratic_basis(lagged)
    return regress_value_kernel(X[rows], Y[rows], n, instruments=instruments,
                                intercept=_intercept_identified(instruments),
                                groups=episodes[rows], **options)


#: Relative singular value below which the instruments do not identify the intercept.
_INTERCEPT_RANK_TOL = 1e-10


def _intercept_identified(instruments: np.ndarray) -> bool:
    """Whether the constant is outside the span of the instruments' columns.

    It is not when every lagged state has the same norm (starts on a sphere: the diagonal
    terms of the basis sum to a constant). The intercept is then left out (errata E20).
    """
    stacked = _with_ones(instruments)
    singular_values = linalg.svd(stacked / _column_scale(stacked), compute_uv=False)
    return bool(singular_values[-1] > _INTERCEPT_RANK_TOL * singular_values[0])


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


def _check_labels(name: str, labels, n_rows: int) -> np.ndarray:
    labels = np.asarray(labels)
    if labels.shape != (n_rows,):
        raise InvalidInputError(f"{name} must have one label per row ({n_rows}), got shape "
                                f"{labels.shape}")
    return labels


def _check_options(covariance, hac_lags, block_length, n_bootstrap, rounding, confidence,
                   quantile, holdout, *, joint=True, random_state=None, rank_tol=None,
                   max_condition=None, noise_variance=None, intercept=False) -> None:
    """Every option of the critic checked by type and range, naming it (nothing is parsed: a
    string ``"0.95"`` is a type error)."""
    as_real("confidence", confidence, low=0.0, high=1.0, closed="()")
    as_flag("joint", joint)
    as_flag("intercept", intercept)
    as_choice("quantile", quantile, ("normal", "t"))
    as_real("holdout", holdout, low=0.0, high=0.5, closed="[)")
    as_choice("covariance", covariance, COVARIANCES)
    for name, value, low in (("hac_lags", hac_lags, 0), ("block_length", block_length, 1),
                             ("n_bootstrap", n_bootstrap, 2)):
        if value is not None and (isinstance(value, bool) or not isinstance(
                value, (int, np.integer)) or value < low):
            raise InvalidInputError(f"{name} must be an integer >= {low}, got {value!r}")
    as_real("rounding", rounding, low=0.0, high=1.0, closed="[)")
    as_real("rank_tol", rank_tol, low=0.0, high=1.0, closed="[)", optional=True)
    as_real("max_condition", max_condition, low=0.0, closed="(]", optional=True)
    as_real("noise_variance", noise_variance, low=0.0, closed="(]", optional=True)
    if not isinstance(random_state, np.random.Generator):
        as_generator("random_state", random_state)  # a bad seed fails here, not in a refit


def regress_value_kernel(
    X,
    Y,
    n: int,
    *,
    instruments=None,
    intercept: bool = False,
    groups=None,
    confidence: float = 0.95,
    joint: bool = True,
    quantile: str = "normal",
    covariance: str = "auto",
    block_length: int | None = None,
    hac_lags: int | None = None,
    n_bootstrap: int = 999,
    random_state=None,
    rounding: float = ROUNDING_PRECISION,
    rank_tol: float | None = None,
    max_condition: float | None = None,
    holdout: float = 0.0,
    noise_variance: float | None = None,
) -> ValueFunctionEstimate:
    """Estimate ``X w + c ≈ Y`` for the weighted-vech coefficients of a value kernel.

    The engine behind :func:`fit_value_function` and
    :func:`robustlmi.offpolicy.fit_value_function_offpolicy`: column equilibration, rank and
    conditioning checks, least squares or instrumental variables by QR, the coefficient
    covariance, the rounding floor, per-coefficient or joint intervals, and the optional
    held-out lack-of-fit test. ``X`` has ``n (n + 1) / 2`` columns in the order of
    :func:`basis_pairs`.

    Parameters
    ----------
    X : array_like, shape (N, n (n + 1) / 2)
        Regressor, one row per interval (for on-policy IRL,
        ``quadratic_basis(x_start) - quadratic_basis(x_end)``).
    Y : array_like, shape (N,)
        Right-hand side (for on-policy IRL, the cost integrals).
    n : int
        Number of states.
    instruments : array_like, shape (N, n (n + 1) / 2), optional
        Instruments of the rows, one per coefficient (just identified); None (default) for
        least squares.
    intercept : bool, optional
        Fit a constant ``c`` too (reported as ``offset``); default False.
    groups : array_like of shape (N,), optional
        Episode label of each row (before the holdout split): the clusters of
        ``covariance="cluster"``, split into blocks for the jackknife and the bootstrap.
        Default: one episode.
    confidence, joint, quantile, covariance, block_length, hac_lags, n_bootstrap : optional
        As in :func:`fit_value_function`.
    random_state, rounding, rank_tol, max_condition, holdout, noise_variance : optional
        As in :func:`fit_value_function`.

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
    >>> est = regress_value_kernel(X, X @ symmetric_to_vech(P), 2, covariance="ols")
    >>> bool(np.allclose(est.P_hat, P))
    True
    """
    X = as_float_array("X", X, ndim=2)
    Y = as_float_array("Y", Y, ndim=1)
    if Y.shape[0] != X.shape[0]:
        raise ShapeError(f"Y must have one entry per row of X ({X.shape[0]}), got {Y.shape}")
    n = as_count("n", n)
    if X.shape[1] != n * (n + 1) // 2:
        raise ShapeError(f"X must have n (n + 1) / 2 = {n * (n + 1) // 2} columns for n = {n}, "
                         f"got {X.shape[1]}")
    _check_options(covariance, hac_lags, block_length, n_bootstrap, rounding, confidence,
                   quantile, holdout, joint=joint, random_state=random_state, rank_tol=rank_tol,
                   max_condition=max_condition, noise_variance=noise_variance,
                   intercept=intercept)
    p = n * (n + 1) // 2
    groups = (np.zeros(X.shape[0], dtype=int) if groups is None
              else _check_labels("groups", groups, X.shape[0]))
    Z = None if instruments is None else as_float_array("instruments", instruments)
    if Z is not None and Z.shape != X.shape:
        raise ShapeError(f"instruments must have the shape of X {X.shape}, got {Z.shape}")
    n_holdout = int(round(float(holdout) * X.shape[0]))
    keep = X.shape[0] - n_holdout
    X_out, Y_out = X[keep:], Y[keep:]
    X, Y, groups = X[:keep], Y[:keep], groups[:keep]
    Z = None if Z is None else Z[:keep]  # held-out rows are judged by the fit's prediction
    N, k = X.shape[0], p + bool(intercept)
    if N <= k:
        raise InsufficientDataError(
            f"need more than n(n+1)/2{' + 1 (the intercept)' if intercept else ''} = {k} "
            f"intervals for n = {n} states, got N = {N}"
            + (f" after holding out {n_holdout}" if n_holdout else ""))
    safe_norm, singular_values, rank, condition, weak_directions = _excitation(
        X, n, rank_tol=rank_tol, max_condition=max_condition)
    if intercept:
        X, X_out = _with_ones(X), _with_ones(X_out)
        Z = _with_ones(Z) if Z is not None else None
        safe_norm = np.r_[safe_norm, math.sqrt(N)]
    Xs = X / safe_norm
    Zs = None if Z is None else Z / _column_scale(Z)
    w_scaled, H, r_factor, solution = solve_equilibrated(Xs, Y, Zs)
    w_all = w_scaled / safe_norm
    residuals = Y - X @ w_all
    dof = N - k
    sigma2 = float(residuals @ residuals / dof)
    blocks = block_labels(groups, block_length)
    if covariance == "auto":
        covariance = "jackknife" if jackknife_feasible(blocks, k) else "hac"
    cov_groups = groups if covariance in ("cluster", "bootstrap") else blocks
    scaled_covariance = coefficient_covariance(
        covariance, Xs=Xs, Y=Y, Zs=Zs, H=H, r_factor=r_factor,
        residuals=residuals, dof=dof, M=solution, w=w_scaled, groups=cov_groups,
        hac_lags=hac_lags,
        n_bootstrap=n_bootstrap, block_length=block_length, rng=random_state)
    variance = np.clip(np.diag(scaled_covariance), 0.0, None)[:p] / safe_norm[:p] ** 2
    n_groups = int(np.unique(blocks if covariance == "bootstrap" else cov_groups).size) if (
        covariance in ("cluster", "jackknife", "bootstrap")) else 0
    q = _interval_quantile(confidence, joint, quantile, p, n_groups - 1 if n_groups else dof)
    floor = (rounding_floor(Xs, Y, solution, w_scaled, rounding)[:p] / safe_norm[:p] if rounding
             else np.zeros(p))
    w = w_all[:p]
    w_radius = q * np.sqrt(variance) + floor
    P_hat = vech_to_symmetric(w, n)
    D = vech_to_symmetric(w_radius, n)
    pvalue = float("nan")
    if n_holdout:
        r_inverse = linalg.solve_triangular(r_factor, np.eye(k))
        pvalue = _holdout_pvalue(X_out / safe_norm @ r_inverse, Y_out, X_out @ w_all, sigma2,
                                 dof)
    variance_pvalue = float("nan")
    if noise_variance is not None:
        if not noise_variance > 0:
            raise InvalidInputError(f"noise_variance must be > 0, got {noise_variance}")
        variance_pvalue = float(special.chdtrc(dof, dof * sigma2 / float(noise_variance)))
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
        estimator="ols" if Z is None else "iv",
        offset=float(w_all[p]) if intercept else 0.0,
        intercept=bool(intercept),
        floor=vech_to_symmetric(floor, n),
        n_groups=n_groups,
    )


def _with_ones(M: np.ndarray) -> np.ndarray:
    return np.c_[M, np.ones(M.shape[0])]


def _column_scale(M: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(M, axis=0)
    return np.where(norm > 0, norm, 1.0)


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


def _interval_quantile(confidence: float, joint: bool, quantile: str, p: int, dof: int) -> float:
    """The quantile ``q_{1 - theta/2}`` of Eq. (15) (errata E2), Bonferroni-corrected over the
    ``p`` coefficients when ``joint``."""
    theta = 1.0 - float(confidence)
    if joint:
        theta /= p  # Bonferroni: the whole box covers with probability >= confidence
    if quantile == "normal":
        return float(special.ndtri(1.0 - theta / 2.0))
    return float(special.stdtrit(dof, 1.0 - theta / 2.0))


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
    return float(special.fdtrc(len(observed), dof, statistic))
