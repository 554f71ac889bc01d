r"""Identification of the state matrix ``A`` from integral data, with a confidence set.

Integrating ``xdot = A x + B u`` over an interval ``[t, t + T]`` gives the *data equation*

.. math::
    x(t + T) - x(t) - B \int_t^{t+T} u \, d\tau = A \int_t^{t+T} x \, d\tau ,

linear in the ``n^2`` entries of ``A`` once ``B`` is known (sympy check
``direct_data_equation``). Each interval of :class:`~robustlmi.simulate.IRLData` is one row:
``y_k = x_end - x_start - T B u_applied`` against ``x_integral``. The estimate reuses the
critic's machinery for measured, chained data (errata E20, E21): instrumental variables with
the state measured one interval before (:func:`robustlmi._critic_stats.lagged_instruments`),
the delete-one-block jackknife covariance of ``vec(A)`` and the rounding floor. The joint
(Bonferroni) box ``|A - A_hat| <= D_A`` then bounds the spectral norm,
``||A - A_hat||_2 <= ||D_A||_2 = rho`` (:func:`box_spectral_bound`), the set that
:func:`robustlmi.direct.direct_policy_update` designs for (errata E23).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import linalg, special

from ._critic_stats import (
    ROUNDING_PRECISION,
    _leave_one_group_out,
    block_labels,
    jackknife_feasible,
    lagged_instruments,
    rounding_floor,
    solve_equilibrated,
)
from ._validation import (
    as_choice,
    as_count,
    as_float_array,
    as_matrix,
    as_real,
    input_matrix,
)
from .critic import chained_episodes
from .exceptions import (
    InputTypeError,
    InsufficientDataError,
    InsufficientExcitationError,
    InvalidInputError,
    ShapeError,
)

__all__ = [
    "StateMatrixEstimate",
    "identify_state_matrix",
    "data_equation",
    "box_spectral_bound",
    "IDENTIFICATION_ESTIMATORS",
    "IDENTIFICATION_COVARIANCES",
]

#: Estimators of :func:`identify_state_matrix`.
IDENTIFICATION_ESTIMATORS = ("auto", "iv", "ols")

#: Coefficient covariances of :func:`identify_state_matrix`.
IDENTIFICATION_COVARIANCES = ("auto", "jackknife", "ols")


@dataclass(frozen=True)
class StateMatrixEstimate:
    """Result of :func:`identify_state_matrix`: ``A_hat`` and its confidence set.

    Attributes
    ----------
    A_hat : ndarray, shape (n, n)
        Estimate of ``A``.
    D : ndarray, shape (n, n)
        Non-negative half-width of the joint box ``|A - A_hat| <= D`` (entrywise), rounding
        floor included.
    rho : float
        Radius of the spectral-norm ball ``||A - A_hat||_2 <= rho`` that contains the box:
        ``rho = ||D||_2`` (:func:`box_spectral_bound`).
    vec_covariance : ndarray, shape (n^2, n^2)
        Covariance of ``vec(A_hat)`` (row-major: entry ``i n + j`` is ``A_ij``).
    confidence : float
        Nominal level ``1 - theta`` of the box (hence of the ball, which contains it).
    quantile : float
        The Bonferroni quantile multiplying each standard error (``theta / n^2`` each).
    estimator : str
        ``"iv"`` (lagged instruments, errata E20) or ``"ols"``.
    covariance : str
        ``"jackknife"`` (delete one block) or ``"ols"`` (independent rows).
    n_samples : int
        Rows in the fit.
    n_groups : int
        Blocks of the jackknife (0 for ``"ols"``).
    residuals : ndarray, shape (n_samples, n)
        ``y_k - A_hat x_integral_k``.
    floor : ndarray, shape (n, n)
        Rounding floor included in ``D`` (errata E21).
    condition_number : float
        Condition number of the column-equilibrated regressor.
    """

    A_hat: np.ndarray
    D: np.ndarray
    rho: float
    vec_covariance: np.ndarray = field(repr=False)
    confidence: float = 0.95
    quantile: float = float("nan")
    estimator: str = "iv"
    covariance: str = "jackknife"
    n_samples: int = 0
    n_groups: int = 0
    residuals: np.ndarray = field(default=None, repr=False)
    floor: np.ndarray = field(default=None, repr=False)
    condition_number: float = float("nan")

    def covers(self, A, *, atol: float = 0.0) -> bool:
        """Whether ``||A - A_hat||_2 <= rho + atol``."""
        A = np.asarray(A, dtype=float)
        return bool(np.linalg.norm(A - self.A_hat, 2) <= self.rho + atol)

    def in_box(self, A, *, atol: float = 0.0) -> bool:
        """Whether ``|A - A_hat| <= D + atol`` entrywise."""
        A = np.asarray(A, dtype=float)
        return bool(np.all(np.abs(A - self.A_hat) <= self.D + atol))


def box_spectral_bound(D) -> float:
    r"""``max ||Δ||_2`` over (not necessarily symmetric) ``Δ`` with ``|Δ_ij| <= D_ij``.

    Parameters
    ----------
    D : array_like, shape (p, q)
        Entrywise non-negative radius.

    Returns
    -------
    float
        ``||D||_2``: attained at ``Δ = D``, and an upper bound on every member of the box.

    Raises
    ------
    InvalidInputError
        If ``D`` has a negative entry.

    Notes
    -----
    For unit ``x``, ``y`` (sympy check ``direct_box_spectral_bound``),

    .. math::
        y^T \Delta x = \sum_{ij} y_i \Delta_{ij} x_j \le \sum_{ij} |y_i| D_{ij} |x_j|
        = |y|^T D |x| \le \|D\|_2 ,

    and ``||Δ||_2 = max y^T Δ x``. The symmetric case is
    :func:`robustlmi.intervals.worst_case_norm` (errata E7).

    Examples
    --------
    >>> import numpy as np
    >>> round(box_spectral_bound(np.array([[1.0, 1.0], [0.0, 1.0]])), 6)
    1.618034
    """
    D = as_matrix("D", D)
    if np.any(D < 0):
        raise InvalidInputError(f"D must be entrywise non-negative (min {D.min():.3g})")
    return float(np.linalg.norm(D, 2))


def data_equation(data, B) -> tuple[np.ndarray, np.ndarray]:
    """The rows ``y_k = A z_k`` of the data equation of each interval.

    Parameters
    ----------
    data : IRLData
        Needs ``x_integral`` and ``u_applied`` (:class:`~robustlmi.simulate.PlantEnvironment`
        records both).
    B : control.StateSpace or array_like, shape (n, m)
        The known input matrix (only ``B`` of a plant is read).

    Returns
    -------
    Y : ndarray, shape (N, n)
        ``x_end - x_start - T u_applied B^T`` (``∫u dt = T u_applied``).
    Z : ndarray, shape (N, n)
        ``x_integral``.

    Raises
    ------
    InputTypeError
        If ``data`` is not integral-RL data (no ``x_start``).
    InvalidInputError
        If ``data.x_integral`` or ``data.u_applied`` is missing.
    ShapeError
        If the shapes of the data disagree with each other or with ``B``.

    Examples
    --------
    >>> import control, numpy as np
    >>> from robustlmi.simulate import collect_irl_data
    >>> A = np.array([[0.0, 1.0], [-1.0, -1.0]]); B = np.array([[0.0], [1.0]])
    >>> data = collect_irl_data(control.ss(A, B, np.eye(2), 0), [[1.0, 1.0]], np.eye(2),
    ...                         np.eye(1), T=0.1, n_intervals=5, x0=[1.0, 0.0])
    >>> Y, Z = data_equation(data, B)
    >>> bool(np.allclose(Y, Z @ A.T))
    True
    """
    B = input_matrix(B)
    n, m = B.shape
    if not hasattr(data, "x_start") or not hasattr(data, "x_integral"):
        raise InputTypeError(f"data must be an IRLData, got {type(data).__name__}")
    for name in ("x_integral", "u_applied"):
        if getattr(data, name, None) is None:
            raise InvalidInputError(
                f"data.{name} is missing: identification needs ∫x dt (x_integral) and the "
                "mean applied input (u_applied) of every interval; PlantEnvironment records "
                "both")
    x_start = as_float_array("data.x_start", data.x_start, ndim=2)
    x_end = as_float_array("data.x_end", data.x_end, ndim=2)
    x_int = as_float_array("data.x_integral", data.x_integral, ndim=2)
    u_mean = as_float_array("data.u_applied", data.u_applied, ndim=2)
    N = x_start.shape[0]
    if x_start.shape[1] != n:
        raise ShapeError(f"B has {n} rows but data.x_start has {x_start.shape[1]} states")
    for name, value, width in (("x_end", x_end, n), ("x_integral", x_int, n),
                               ("u_applied", u_mean, m)):
        if value.shape != (N, width):
            raise ShapeError(f"data.{name} must have shape ({N}, {width}), got {value.shape}")
    T = float(data.T)
    if not (np.isfinite(T) and T > 0):
        raise InvalidInputError(f"data.T must be a positive interval length, got {data.T!r}")
    return x_end - x_start - T * u_mean @ B.T, x_int


def identify_state_matrix(
    data,
    B,
    *,
    confidence: float = 0.95,
    estimator: str = "auto",
    covariance: str = "auto",
    quantile: str = "t",
    episodes=None,
    block_length: int | None = None,
    rounding: float = ROUNDING_PRECISION,
) -> StateMatrixEstimate:
    r"""Estimate ``A`` from integral data and a joint confidence set for it.

    Parameters
    ----------
    data : IRLData
        Intervals with ``x_start``, ``x_end``, ``x_integral`` (``∫x dt``) and ``u_applied``
        (mean applied input), in the order collected; any input (saturated, probed) will do.
    B : control.StateSpace or array_like, shape (n, m)
        The known input matrix.
    confidence : float, optional
        Level ``1 - theta`` in (0, 1) of the joint set; default 0.95.
    estimator : {"auto", "iv", "ols"}, optional
        ``"iv"``: each row with a chained predecessor is instrumented by the state measured
        one interval before it starts (errata E20), consistent under measurement and process
        noise. ``"ols"``: least squares, consistent when ``x_integral`` carries no noise and
        the process noise is absent. ``"auto"`` (default): ``"iv"`` when at least ``n + 2``
        rows are chained to a predecessor, else ``"ols"``.
    covariance : {"auto", "jackknife", "ols"}, optional
        ``"jackknife"``: delete one block of consecutive rows (blocks never cross episodes),
        robust to the dependence of chained rows and to heteroscedasticity. ``"ols"``:
        ``Σ_e ⊗ (H^T H)^{-1}`` for independent, equal-variance rows. ``"auto"`` (default):
        the jackknife when every fit without a block keeps more rows than ``n``, else
        ``"ols"``.
    quantile : {"t", "normal"}, optional
        Student's t (default; ``G - 1`` degrees of freedom for the jackknife over ``G``
        blocks, ``N - n`` for ``"ols"``) or the standard normal. With the normal quantile the
        box undercovers when there are few blocks (errata E23).
    episodes : array_like of shape (N,), optional
        Episode labels; default :func:`robustlmi.critic.chained_episodes`.
    block_length : int, optional
        Rows per jackknife block; default ``max(3, ceil(N^(1/3)))``.
    rounding : float, optional
        Relative precision behind the rounding floor (errata E21); 0 switches it off.

    Returns
    -------
    StateMatrixEstimate
        ``A_hat``, the box ``D``, the ball radius ``rho`` and the covariance of ``vec(A)``.

    Raises
    ------
    InputTypeError, InvalidInputError, ShapeError
        From :func:`data_equation` (``data``, ``B``), or for an unknown option or a
        ``confidence`` outside (0, 1).
    InsufficientDataError
        If there are no more rows than ``n`` (or, for ``"iv"``, fewer than ``n + 2`` chained
        rows), or a jackknife refit is rank deficient.
    InsufficientExcitationError
        If ``x_integral`` (or its instruments) does not excite every direction of the state.

    See Also
    --------
    robustlmi.direct.direct_policy_update : the robust design over the set.
    robustlmi.critic.fit_value_function : the critic, whose estimation machinery this reuses.

    Notes
    -----
    With ``y_k = x_end - x_start - B ∫u`` and ``z_k = ∫x`` the model is
    ``y_k = A z_k + e_k``; the IV estimate is
    :math:`\hat A^T = (W^T Z)^{-1} W^T Y` with the lagged measured states ``W``. The
    measurement noise at both ends of row ``k`` and the process noise within it are
    independent of the measurement one interval before, so :math:`E[w_k e_k^T] = 0`
    (the argument of errata E20 with a linear basis). Each entry gets the interval
    :math:`\hat A_{ij} \pm (q\,s_{ij} + f_{ij})` with the Bonferroni quantile
    :math:`q = q_{1 - \theta / (2 n^2)}`, the jackknife standard error :math:`s_{ij}` and the
    rounding floor :math:`f_{ij}`; the set is the ball

    .. math:: \|A - \hat A\|_2 \le \rho = \|D_A\|_2 ,

    which contains the box (:func:`box_spectral_bound`), so it covers ``A`` at least as often
    as the box does (errata E23).

    References
    ----------
    De Persis & Tesi, "Formulas for data-driven control", *IEEE TAC* 65(3), 2020; Künsch,
    "The jackknife and the bootstrap for general stationary observations", *Ann. Statist.*
    17(3), 1989; Wooldridge, *Econometric Analysis of Cross Section and Panel Data*, 2010, Ch. 5.

    Examples
    --------
    >>> import control, numpy as np
    >>> from robustlmi.simulate import collect_irl_data
    >>> A = np.array([[0.0, 1.0], [-1.0, -1.0]]); B = np.array([[0.0], [1.0]])
    >>> starts = np.random.default_rng(0).standard_normal((6, 2))
    >>> data = collect_irl_data(control.ss(A, B, np.eye(2), 0), [[1.0, 1.0]], np.eye(2),
    ...                         np.eye(1), T=0.2, n_intervals=6, x0=starts,
    ...                         measurement_noise=0.01, rng=1)
    >>> est = identify_state_matrix(data, B)
    >>> est.estimator, est.covariance, est.covers(A)
    ('iv', 'jackknife', True)
    """
    as_choice("estimator", estimator, IDENTIFICATION_ESTIMATORS)
    as_choice("covariance", covariance, IDENTIFICATION_COVARIANCES)
    as_choice("quantile", quantile, ("normal", "t"))
    confidence = as_real("confidence", confidence, low=0.0, high=1.0, closed="()")
    rounding = as_real("rounding", rounding, low=0.0, high=1.0, closed="[)")
    block_length = as_count("block_length", block_length, optional=True)
    Y, Z = data_equation(data, B)
    n = Z.shape[1]
    x_start = np.asarray(data.x_start, dtype=float)
    labels = chained_episodes(x_start, data.x_end) if episodes is None else np.asarray(episodes)
    if labels.shape != (Y.shape[0],):
        raise InvalidInputError(
            f"episodes must have one label per row ({Y.shape[0]}), got shape {labels.shape}")
    rows, lagged = lagged_instruments(x_start, labels)
    if estimator == "auto":
        estimator = "iv" if rows.size >= n + 2 else "ols"
    W = None
    if estimator == "iv":
        if rows.size < n + 2:
            raise InsufficientDataError(
                f"estimator='iv' needs at least n + 2 = {n + 2} intervals chained to their "
                f"predecessor (x_end[k-1] == x_start[k]) in data, got {rows.size}; record "
                "episodes of two or more consecutive intervals, or pass estimator='ols'")
        Y, Z, labels, W = Y[rows], Z[rows], labels[rows], lagged
    return _fit(Y, Z, W, labels, confidence=float(confidence), covariance=covariance,
                quantile=quantile, block_length=block_length, rounding=float(rounding),
                estimator=estimator)


def _fit(Y, Z, W, labels, *, confidence, covariance, quantile, block_length, rounding,
         estimator) -> StateMatrixEstimate:
    """The regression ``Y = Z A^T`` (instruments ``W`` or least squares) and its box."""
    N, n = Z.shape
    if N <= n:
        raise InsufficientDataError(
            f"data: need more than n = {n} intervals to identify A, got {N}")
    scale = np.linalg.norm(Z, axis=0)
    singular = linalg.svd(Z / np.where(scale > 0, scale, 1.0), compute_uv=False)
    rank = int(np.sum(singular > N * np.finfo(float).eps * singular[0])) if singular[0] > 0 else 0
    if rank < n:
        raise InsufficientExcitationError(
            f"insufficient excitation: data.x_integral has rank {rank} of {n} needed; excite "
            "every state direction (more varied initial states, or probing)",
            rank=rank, required_rank=n, weak_directions=[])
    Zs = Z / scale
    Ws = None if W is None else W / np.where(np.linalg.norm(W, axis=0) > 0,
                                             np.linalg.norm(W, axis=0), 1.0)
    w_scaled, H, r_factor, M = solve_equilibrated(Zs, Y, Ws)  # column i: scaled row i of A
    A_hat = (w_scaled / scale[:, None]).T
    residuals = Y - Z @ A_hat.T
    blocks = block_labels(labels, block_length)
    if covariance == "auto":
        covariance = "jackknife" if jackknife_feasible(blocks, n) else "ols"
    if covariance == "jackknife":
        vec_cov, dof, n_groups = _jackknife(Zs, Y, M, w_scaled, blocks, scale)
    else:
        r_inverse = linalg.solve_triangular(r_factor, np.eye(n))
        bread = (r_inverse @ r_inverse.T) / np.outer(scale, scale)
        sigma = residuals.T @ residuals / (N - n)
        vec_cov, dof, n_groups = np.kron(sigma, bread), N - n, 0
    theta = (1.0 - confidence) / n**2  # Bonferroni over the n^2 entries
    q = float(special.ndtri(1.0 - theta / 2.0) if quantile == "normal"
              else special.stdtrit(dof, 1.0 - theta / 2.0))
    floor = np.zeros((n, n))
    if rounding:
        for i in range(n):
            floor[i] = rounding_floor(Zs, Y[:, i], M, w_scaled[:, i], rounding) / scale
    D = q * np.sqrt(np.clip(np.diag(vec_cov), 0.0, None)).reshape(n, n) + floor
    return StateMatrixEstimate(
        A_hat=A_hat, D=D, rho=box_spectral_bound(D), vec_covariance=vec_cov,
        confidence=confidence, quantile=q, estimator=estimator, covariance=covariance,
        n_samples=N, n_groups=n_groups, residuals=residuals, floor=floor,
        condition_number=float(singular[0] / singular[-1]))


def _jackknife(Zs, Y, M, w_scaled, blocks, scale):
    """Delete-one-block covariance of row-major ``vec(A)``, its degrees of freedom and the
    number of blocks (the leave-group-out identity of the critic, one output at a time)."""
    index = np.unique(blocks, return_inverse=True)[1].ravel()
    G = int(index.max()) + 1
    n = Zs.shape[1]
    if G < 2:
        raise InvalidInputError(
            "covariance='jackknife' needs at least 2 blocks of data; pass covariance='ols'")
    replicates = np.empty((G, n, n))
    try:
        for i in range(n):
            replicates[:, i, :] = _leave_one_group_out(Zs, Y[:, i], M, w_scaled[:, i],
                                                       index, G) / scale
    except linalg.LinAlgError as exc:
        raise InsufficientDataError(
            f"covariance='jackknife': a fit of A without one of the {G} blocks of data is rank "
            "deficient; collect more episodes") from exc
    flat = replicates.reshape(G, n * n)
    centred = flat - flat.mean(axis=0)
    return centred.T @ centred * ((G - 1) / G), G - 1, G
