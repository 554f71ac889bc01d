"""Interval data from your own sampled measurements.

A plant in the field gives samples ``(t_j, x_j, u_j)``: measured states and applied inputs at
the sample times. :func:`irl_data_from_samples` cuts them into the intervals of the IRL
Bellman equation (paper Eq. 7) and computes what both critics need:

* the start and end state of each interval: the samples at its two ends, so consecutive
  intervals share their endpoint measurement and the default critic can instrument each
  interval by the one before it (errata E20);
* the cost integral ``∫ x^T Q x + u^T R u dt`` over each interval, by the stated quadrature
  rule over the samples inside it;
* the integrals of the off-policy critic (errata E15): ``∫ x x^T``, ``∫ x u^T``, ``∫ u u^T``
  and ``∫ x``;
* whether the applied input differed from ``-K x`` in the interval (saturation, probing or
  manual moves), when the gain ``K`` in force is given.

Episodes (separate recordings, or a recording with gaps) never share an interval.
"""

from __future__ import annotations

import math

import numpy as np

from ._validation import (
    as_choice,
    as_float_array,
    as_matrix,
    as_positive_scalar,
    as_real,
    as_symmetric,
)
from .exceptions import InsufficientDataError, InvalidInputError, ShapeError
from .simulate import IRLData

__all__ = ["irl_data_from_samples", "QUADRATURE_RULES"]

#: The quadrature rules of the interval integrals: composite trapezoid (any number of
#: sample steps per interval) and composite Simpson (an even number).
QUADRATURE_RULES = ("trapezoid", "simpson")


def _weights(steps: int, dt: float, rule: str) -> np.ndarray:
    """Quadrature weights of ``steps + 1`` equally spaced samples."""
    if rule == "trapezoid":
        weights = np.full(steps + 1, dt)
        weights[[0, -1]] = dt / 2.0
        return weights
    if steps % 2:
        raise InvalidInputError(f"rule='simpson' needs an even number of sample steps per "
                                f"interval, got {steps}; use rule='trapezoid'")
    weights = np.full(steps + 1, 2.0)
    weights[1::2] = 4.0
    weights[[0, -1]] = 1.0
    return weights * dt / 3.0


def _segments(t: np.ndarray, episodes: np.ndarray, dt: float) -> list[np.ndarray]:
    """Index runs of equally spaced samples within one episode (a gap starts a new run)."""
    breaks = (np.diff(episodes) != 0) | ~np.isclose(np.diff(t), dt, rtol=1e-6, atol=0.0)
    edges = np.concatenate([[0], np.nonzero(breaks)[0] + 1, [t.size]])
    return [np.arange(a, b) for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]


def irl_data_from_samples(
    t,
    x,
    u,
    Q,
    R,
    *,
    T: float,
    K=None,
    episodes=None,
    rule: str = "trapezoid",
    policy_tol: float = 1e-6,
) -> IRLData:
    r"""Cut sampled measurements into IRL intervals of length ``T``.

    Parameters
    ----------
    t : array_like, shape (M,)
        Sample times, increasing within each episode, equally spaced by ``dt`` (a larger step
        is a gap and starts a new run of intervals).
    x : array_like, shape (M, n)
        Measured states at the sample times.
    u : array_like, shape (M, m)
        Applied inputs at the sample times (held or sampled; the integrals treat them as
        samples of a continuous signal, like the states).
    Q : array_like, shape (n, n)
        State weight of the cost (symmetric positive semidefinite).
    R : array_like, shape (m, m)
        Input weight of the cost (symmetric positive definite).
    T : float
        Interval length; a multiple of ``dt`` (to ``1e-6`` relative).
    K : array_like, shape (m, n), optional
        The gain in force. If given, an interval in which some sample has
        ``|u + K x| > policy_tol * (1 + |K x|)`` (largest entry) is marked ``saturated``, so
        that the on-policy critic leaves it out (errata E15).
    episodes : array_like of shape (M,), optional
        Episode label of each sample (separate recordings); intervals never cross a change
        of label. Default: one episode.
    rule : {"trapezoid", "simpson"}, optional
        Quadrature over the ``T / dt + 1`` samples of an interval: composite trapezoid
        (default; error ``O(dt^2)``) or composite Simpson (``O(dt^4)``; needs an even number
        of steps per interval).
    policy_tol : float, optional
        Relative tolerance of the ``u = -K x`` test (default ``1e-6``).

    Returns
    -------
    IRLData
        One row per complete interval, in time order: ``x_start`` and ``x_end`` are samples
        (chained within a run), ``cost`` the integral of ``x^T Q x + u^T R u``, ``t_start``,
        ``saturated`` (see ``K``), ``sign_changed`` (the measured sign pattern changed at
        some sample), ``u_applied`` (the mean input), and the integrals ``xx_integral``,
        ``xu_integral``, ``uu_integral``, ``x_integral`` of the off-policy critic. Samples
        after the last complete interval of a run are left out.

    Raises
    ------
    ShapeError
        If the shapes of ``t``, ``x``, ``u``, ``Q``, ``R``, ``K`` or ``episodes`` disagree.
    NonFiniteError
        If a sample holds NaN or infinity.
    InvalidInputError
        If ``t`` does not increase, ``T`` is not a multiple of the sample step, or ``rule``
        is unknown.
    InsufficientDataError
        If no run of samples is as long as one interval.

    See Also
    --------
    robustlmi.critic.fit_value_function : the on-policy critic that takes the result.
    robustlmi.offpolicy.fit_value_function_offpolicy : the off-policy critic (the integrals).
    robustlmi.simulate.collect_irl_data : the same data from a simulated plant.

    Notes
    -----
    With samples :math:`s_0, \dots, s_S` of an interval (:math:`S = T / dt`), the integral of
    a sampled signal :math:`f` is :math:`\sum_j c_j f(s_j)` with the weights
    :math:`c = dt\,(\tfrac12, 1, \dots, 1, \tfrac12)` (trapezoid) or
    :math:`c = \tfrac{dt}{3}(1, 4, 2, \dots, 4, 1)` (Simpson). The cost of an interval is

    .. math:: d = \sum_j c_j \left(x_j^T Q x_j + u_j^T R u_j\right).

    Measurement noise in the samples adds the constant :math:`T\,\mathrm{tr}(Q\Sigma_v)` to
    each cost on average; the default critic's intercept absorbs it (errata E20). The
    quadrature error is a model error, which the critic's box does not include: choose a
    sample step at which it is small against the noise (Simpson's rule helps on smooth
    signals), or compare the estimates for two values of ``T``.

    References
    ----------
    Ngo & Godtliebsen, Eq. (7) (the IRL Bellman equation on intervals of length ``T``).

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(0.0, 1.0001, 0.01)
    >>> x = np.c_[np.exp(-t), 0.5 * np.exp(-t)]; u = -(x @ [[1.0], [0.0]])
    >>> data = irl_data_from_samples(t, x, u, np.eye(2), np.eye(1), T=0.2, K=[[1.0, 0.0]])
    >>> len(data), bool(np.all(data.x_end[:-1] == data.x_start[1:])), bool(data.saturated.any())
    (5, True, False)
    >>> exact = 1.25 * (1 - np.exp(-0.4)) / 2 + (1 - np.exp(-0.4)) / 2   # first interval
    >>> bool(abs(data.cost[0] - exact) < 1e-4)
    True
    """
    t = as_float_array("t", t, ndim=1)
    x = as_float_array("x", x)
    u = as_float_array("u", u)
    if x.ndim != 2 or x.shape[0] != t.size:
        raise ShapeError(f"x must have shape ({t.size}, n), got {x.shape}")
    if u.ndim == 1:
        u = u[:, None]
    if u.ndim != 2 or u.shape[0] != t.size:
        raise ShapeError(f"u must have shape ({t.size}, m), got {u.shape}")
    n, m = x.shape[1], u.shape[1]
    Q = as_symmetric("Q", Q, n, psd="psd")
    R = as_symmetric("R", R, m, psd="psd")
    T = as_positive_scalar("T", T)
    K = None if K is None else as_matrix("K", K, (m, n))
    as_choice("rule", rule, QUADRATURE_RULES)
    policy_tol = as_real("policy_tol", policy_tol, low=0.0)
    episodes = np.zeros(t.size, dtype=int) if episodes is None else np.asarray(episodes)
    if episodes.shape != t.shape:
        raise ShapeError(f"episodes must have one label per sample ({t.size}), got shape "
                         f"{episodes.shape}")
    steps_in_time = np.diff(t)[np.diff(episodes) == 0]
    if steps_in_time.size == 0 or np.any(steps_in_time <= 0):
        raise InvalidInputError("t must increase within each episode (two or more samples)")
    dt = float(np.min(steps_in_time))
    steps = round(T / dt)
    if steps < 1 or not math.isclose(steps * dt, T, rel_tol=1e-6):
        raise InvalidInputError(f"T = {T} must be a multiple of the sample step dt = {dt:.6g}")
    weights = _weights(steps, dt, rule)
    rows = [segment[start:start + steps + 1]
            for segment in _segments(t, episodes, dt)
            for start in range(0, segment.size - steps, steps)]
    if not rows:
        raise InsufficientDataError(
            f"no run of equally spaced samples covers one interval of T = {T} "
            f"({steps + 1} samples)")
    index = np.array(rows)  # (N, steps + 1) sample indices
    xs, us = x[index], u[index]  # (N, S+1, n), (N, S+1, m)
    cost = (np.einsum("j,kji,il,kjl->k", weights, xs, Q, xs)
            + np.einsum("j,kji,il,kjl->k", weights, us, R, us))
    if K is None:
        off_policy = np.zeros(len(rows), dtype=bool)
    else:
        feedback = -np.einsum("ij,kaj->kai", K, xs)
        off_policy = np.any(np.abs(us - feedback) > policy_tol * (1.0 + np.abs(feedback)),
                            axis=(1, 2))
    patterns = np.where(xs >= 0, 1.0, -1.0)  # sign(0) = +1, as intervals.sign_pattern
    sign_changed = np.any(patterns != patterns[:, :1], axis=(1, 2))
    return IRLData(
        x_start=xs[:, 0].copy(), x_end=xs[:, -1].copy(), cost=cost, t_start=t[index[:, 0]],
        T=float(T), saturated=off_policy, sign_changed=sign_changed,
        u_applied=np.einsum("j,kji->ki", weights, us) / T,
        xx_integral=np.einsum("j,kja,kjb->kab", weights, xs, xs),
        xu_integral=np.einsum("j,kja,kjb->kab", weights, xs, us),
        uu_integral=np.einsum("j,kja,kjb->kab", weights, us, us),
        x_integral=np.einsum("j,kja->ka", weights, xs),
    )
