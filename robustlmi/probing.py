"""Probing signals that excite the plant while a policy is evaluated.

A probing signal ``p(t)`` is added to the policy's input, ``u = sat(-K x + p(t))``. On-policy
integral RL then no longer satisfies its Bellman equation (the data describe ``-K x + p``,
not ``-K x``), so probing goes with the *off-policy* critic
(:func:`robustlmi.offpolicy.fit_value_function_offpolicy`), which holds for any input.

Two classic designs are provided, each with a hard amplitude bound:

* :class:`SumOfSinusoids`: ``sum_k a_k sin(w_k t + phi_k)`` with random phases, scaled so that
  ``|p_j(t)| <= amplitude_j`` for all ``t``;
* :class:`PRBS`: a pseudo-random binary sequence ``±amplitude`` held for ``hold`` time units.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ._validation import as_float_array, as_positive_scalar, as_seed
from .exceptions import InvalidInputError, ShapeError

__all__ = ["ProbingSignal", "SumOfSinusoids", "PRBS", "probing_bound"]


class ProbingSignal:
    """Base class: a callable ``p(t) -> ndarray (m,)`` with ``|p_j(t)| <= amplitude_j``.

    Attributes
    ----------
    amplitude : ndarray, shape (m,)
        The hard bound on each channel.
    """

    amplitude: np.ndarray

    def __call__(self, t: float) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError


@dataclass(frozen=True)
class SumOfSinusoids(ProbingSignal):
    """``p_j(t) = amplitude_j / K * sum_k sin(w_k t + phi_jk)`` over ``K`` frequencies.

    Parameters
    ----------
    amplitude : float or array_like, shape (m,)
        Hard bound on each channel.
    frequencies : array_like
        Angular frequencies ``w_k`` (rad per time unit).
    seed : int, optional
        Seed of the random phases.

    Examples
    --------
    >>> import numpy as np
    >>> p = SumOfSinusoids(0.5, [1.0, 2.3, 7.1], seed=0)
    >>> bool(np.all(np.abs([p(t) for t in np.linspace(0, 50, 1001)]) <= 0.5))
    True
    """

    amplitude: np.ndarray
    frequencies: np.ndarray
    seed: int | None = None
    phases: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        amplitude = _amplitude(self.amplitude)
        frequencies = np.atleast_1d(as_float_array("frequencies", self.frequencies))
        if frequencies.ndim != 1:
            raise ShapeError(f"frequencies must be one-dimensional, got shape {frequencies.shape}")
        if frequencies.size == 0:
            raise InvalidInputError("frequencies must hold at least one frequency")
        rng = np.random.default_rng(as_seed("seed", self.seed))
        object.__setattr__(self, "amplitude", amplitude)
        object.__setattr__(self, "frequencies", frequencies)
        object.__setattr__(self, "phases",
                           rng.uniform(0, 2 * np.pi, (amplitude.size, frequencies.size)))

    def __call__(self, t: float) -> np.ndarray:
        waves = np.sin(self.frequencies[None, :] * t + self.phases)
        return self.amplitude * waves.mean(axis=1)


@dataclass(frozen=True)
class PRBS(ProbingSignal):
    """A pseudo-random binary sequence: ``±amplitude_j`` held for ``hold`` time units.

    Parameters
    ----------
    amplitude : float or array_like, shape (m,)
    hold : float
        Switching period.
    seed : int, optional

    Examples
    --------
    >>> import numpy as np
    >>> p = PRBS(0.2, hold=0.5, seed=1)
    >>> sorted({float(abs(p(t)[0])) for t in np.linspace(0, 10, 50)})
    [0.2]
    """

    amplitude: np.ndarray
    hold: float = 1.0
    seed: int | None = None

    def __post_init__(self) -> None:
        amplitude = _amplitude(self.amplitude)
        as_seed("seed", self.seed)  # here, not at the first call inside a simulation
        object.__setattr__(self, "amplitude", amplitude)
        object.__setattr__(self, "hold", as_positive_scalar("hold", self.hold))

    def __call__(self, t: float) -> np.ndarray:
        index = int(np.floor(t / self.hold))
        rng = np.random.default_rng([0 if self.seed is None else self.seed, max(index, 0)])
        return self.amplitude * rng.choice([-1.0, 1.0], self.amplitude.size)


def _amplitude(value) -> np.ndarray:
    """The per-channel bound: a non-negative scalar or vector."""
    amplitude = np.atleast_1d(as_float_array("amplitude", value))
    if amplitude.ndim != 1:
        raise ShapeError(f"amplitude must be a scalar or one-dimensional, got shape "
                         f"{amplitude.shape}")
    if np.any(amplitude < 0):
        raise InvalidInputError("amplitude must be non-negative")
    return amplitude


def probing_bound(probing, bound: float | None = None) -> float:
    """The hard bound ``max |p(t)|`` of a probing signal, checked.

    Parameters
    ----------
    probing : callable
        The signal ``p(t)``.
    bound : float, optional
        The bound; by default the largest entry of the signal's ``amplitude`` attribute
        (:class:`SumOfSinusoids`, :class:`PRBS`).

    Returns
    -------
    float
        A finite, non-negative bound.

    Raises
    ------
    InvalidInputError
        If ``probing`` is not callable, has no ``amplitude`` when ``bound`` is None, or the
        bound is not finite and non-negative.

    Examples
    --------
    >>> probing_bound(SumOfSinusoids(amplitude=2.0, frequencies=[0.1, 0.3]))
    2.0
    """
    if not callable(probing):
        raise InvalidInputError("probing must be a callable p(t) or None")
    if bound is None:
        amplitude = getattr(probing, "amplitude", None)
        if amplitude is None:
            raise InvalidInputError("probing_bound is required for a signal without amplitude")
        bound = float(np.max(np.abs(as_float_array("probing.amplitude", amplitude))))
    return as_positive_scalar("probing_bound", bound, allow_zero=True)
