r"""Off-policy integral RL: the value kernel of ``K_i`` from data under *any* input.

With ``xdot = A x + B u`` and the Lyapunov identity of the evaluated gain ``K_i``
(Lemma 1), ``P (A - B K_i) + (A - B K_i)^T P = -(Q + K_i^T R K_i) =: -Q_i``, the value function
``V = x^T P x`` evolves along *any* trajectory as

.. math::
    \frac{d}{dt} x^T P x = -x^T Q_i x + 2 x^T P B (u + K_i x),

whatever input ``u`` is applied (saturated, probing, another controller). Integrating over an
interval gives one linear equation in ``P``:

.. math::
    x_s^T P x_s - x_e^T P x_e + 2\,\mathrm{tr}\!\left(P B M^T\right) = \mathrm{tr}(Q_i\, XX),
    \qquad XX = \int x x^T d\tau, \quad M = \int x (u + K_i x)^T d\tau .

``A`` never enters, ``B`` is known. With ``u = -K_i x`` the extra term vanishes and this is the
on-policy equation of :func:`robustlmi.fit_value_function`. This is the known-``B`` form of the
off-policy IRL of Jiang & Jiang (2012): there ``B`` is unknown and ``K_{i+1} = R^{-1} B^T P``
is estimated jointly with ``P``; here ``B`` is known, ``K_{i+1}`` is eliminated and only the
``n (n + 1) / 2`` entries of ``P`` are estimated, with the same least-squares statistics and the
same confidence box as the on-policy critic.
"""

from __future__ import annotations

import numpy as np

from ._critic_stats import ROUNDING_PRECISION
from ._validation import as_choice, as_float_array, as_matrix, as_symmetric
from ._vectorize import weighted_vech
from .critic import (
    ESTIMATORS,
    ValueFunctionEstimate,
    _check_options,
    fit_chained_rows,
    quadratic_basis,
)
from .exceptions import ShapeError

__all__ = ["fit_value_function_offpolicy", "offpolicy_regressor"]


def offpolicy_regressor(x_start, x_end, xx_integral, xu_integral, K, Q, R, B):
    """The regression ``X w = Y`` of the off-policy Bellman equation (see the module notes).

    Parameters
    ----------
    x_start, x_end : array_like, shape (N, n)
    xx_integral : array_like, shape (N, n, n)
        ``∫ x x^T dt`` over each interval.
    xu_integral : array_like, shape (N, n, m)
        ``∫ x u^T dt`` over each interval, ``u`` the *applied* input.
    K : array_like, shape (m, n)
        The gain whose value kernel is wanted.
    Q, R, B : array_like

    Returns
    -------
    X : ndarray, shape (N, n (n + 1) / 2)
    Y : ndarray, shape (N,)

    Raises
    ------
    ShapeError, NonFiniteError, InvalidInputError
        For inconsistent shapes, non-finite data, or weights that are not (semi)definite.

    Examples
    --------
    >>> import numpy as np
    >>> x0 = np.array([[1.0, 0.0]]); XX = np.eye(2)[None] * 0.1; XU = np.zeros((1, 2, 1))
    >>> X, Y = offpolicy_regressor(x0, 0.5 * x0, XX, XU, [[1.0, 1.0]], np.eye(2), np.eye(1),
    ...                            [[0.0], [1.0]])
    >>> X.shape, Y.shape
    ((1, 3), (1,))
    """
    x_start = as_float_array("x_start", x_start, ndim=2)
    N, n = x_start.shape
    x_end = as_float_array("x_end", x_end, ndim=2)
    XX = as_float_array("xx_integral", xx_integral, ndim=3)
    XU = as_float_array("xu_integral", xu_integral, ndim=3)
    B = as_matrix("B", B, (n, None))
    m = B.shape[1]
    K = as_matrix("K", K, (m, n))
    Q = as_symmetric("Q", Q, n, psd="psd")
    R = as_symmetric("R", R, m, psd="pd")
    if x_end.shape != (N, n) or XX.shape != (N, n, n) or XU.shape != (N, n, m):
        raise ShapeError(
            f"x_end {x_end.shape}, xx_integral {XX.shape} and xu_integral {XU.shape} must be "
            f"({N}, {n}), ({N}, {n}, {n}) and ({N}, {n}, {m})"
        )
    M = XU + XX @ K.T  # ∫ x (u + K x)^T
    S = B[None] @ np.swapaxes(M, 1, 2)  # B M^T
    X = quadratic_basis(x_start) - quadratic_basis(x_end) + 2.0 * weighted_vech(S)
    Q_i = Q + K.T @ R @ K
    Y = np.einsum("ij,kji->k", Q_i, XX)  # tr(Q_i XX)
    return X, Y


def fit_value_function_offpolicy(
    x_start,
    x_end,
    xx_integral,
    xu_integral,
    K,
    Q,
    R,
    B,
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
    r"""Estimate the value kernel of ``K`` from data collected under any input, with a box.

    Parameters
    ----------
    x_start, x_end : array_like, shape (N, n)
        States at the ends of each interval.
    xx_integral : array_like, shape (N, n, n)
        ``∫ x x^T dt`` per interval.
    xu_integral : array_like, shape (N, n, m)
        ``∫ x u^T dt`` per interval, with the applied input.
    K : array_like, shape (m, n)
        The gain to evaluate (need not be the gain that was applied).
    Q, R : array_like
        Cost weights.
    B : array_like, shape (n, m)
        The known input matrix.
    confidence, joint, quantile, estimator, covariance, episodes, block_length : optional
        As in :func:`robustlmi.fit_value_function`.
    hac_lags, n_bootstrap, random_state, rounding, rank_tol, max_condition : optional
        As in :func:`robustlmi.fit_value_function`.
    holdout, noise_variance : optional
        As in :func:`robustlmi.fit_value_function`.

    Returns
    -------
    ValueFunctionEstimate

    Raises
    ------
    ShapeError, NonFiniteError, InsufficientDataError, InsufficientExcitationError
        As :func:`robustlmi.fit_value_function`.

    See Also
    --------
    offpolicy_regressor : the regression ``X w = Y`` it solves.
    robustlmi.critic.fit_value_function : the on-policy critic.
    robustlmi.critic.fit_chained_rows : the estimation behind both critics.
    robustlmi.update.robust_policy_update : the update that uses the estimate and its box.

    Notes
    -----
    Row ``k`` of the regression (module notes) is

    .. math::
        \left(\phi(x_s) - \phi(x_e) + 2\,\mathrm{wvech}(\mathrm{sym}(B M^T))\right)^T w
        = \mathrm{tr}(Q_i XX),

    with ``wvech`` the weighted half-vectorisation that matches :func:`quadratic_basis`. It
    holds for saturated inputs and for probing signals, which makes the critic valid where the
    on-policy one is not (errata E15: saturated data break the certificate silently).

    References
    ----------
    Y. Jiang and Z.-P. Jiang, "Computational adaptive optimal control for continuous-time
    linear systems with completely unknown dynamics", *Automatica* 48(10), 2012.

    Examples
    --------
    >>> import control, numpy as np
    >>> from robustlmi import analysis
    >>> from robustlmi.probing import SumOfSinusoids
    >>> from robustlmi.simulate import collect_irl_data
    >>> A = np.array([[0.0, 1.0], [1.0, -1.0]]); B = np.array([[0.0], [1.0]])
    >>> K = np.array([[3.0, 2.0]]); Q, R = np.eye(2), np.eye(1)
    >>> data = collect_irl_data(control.ss(A, B, np.eye(2), 0), K, Q, R, T=0.2,
    ...                         n_intervals=8, x0=[1.0, 0.0],
    ...                         probing=SumOfSinusoids(0.5, [1.0, 3.0], seed=0))
    >>> est = fit_value_function_offpolicy(data.x_start, data.x_end, data.xx_integral,
    ...                                    data.xu_integral, K, Q, R, B)
    >>> bool(np.allclose(est.P_hat, analysis.value_kernel(A, B, K, Q, R), rtol=1e-6))
    True
    """
    _check_options(covariance, hac_lags, block_length, n_bootstrap, rounding, confidence,
                   quantile, holdout, joint=joint, random_state=random_state, rank_tol=rank_tol,
                   max_condition=max_condition, noise_variance=noise_variance)
    as_choice("estimator", estimator, ESTIMATORS)
    X, Y = offpolicy_regressor(x_start, x_end, xx_integral, xu_integral, K, Q, R, B)
    return fit_chained_rows(X, Y, np.asarray(x_start, dtype=float),
                            np.asarray(x_end, dtype=float), estimator=estimator,
                            episodes=episodes, confidence=confidence, joint=joint,
                            quantile=quantile, covariance=covariance,
                            block_length=block_length, hac_lags=hac_lags,
                            n_bootstrap=n_bootstrap, random_state=random_state,
                            rounding=rounding, rank_tol=rank_tol, max_condition=max_condition,
                            holdout=holdout, noise_variance=noise_variance)
