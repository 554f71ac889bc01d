"""Exceptions raised by robustlmi.

Every error the library raises on purpose derives from :class:`RobustLMIError`, so a caller can
catch them all at once. Each concrete class also derives from the built-in exception whose
meaning it carries (``ValueError`` for a bad value, ``TypeError`` for a bad type), so code that
only knows the built-ins keeps working.

A failed *policy update* is not an exception: :func:`robustlmi.robust_policy_update` returns a
result with ``success=False`` and the reason, and leaves the gain unchanged (errata E9).
"""

from __future__ import annotations

__all__ = [
    "RobustLMIError",
    "InvalidInputError",
    "InputTypeError",
    "ShapeError",
    "NonFiniteError",
    "NotPositiveDefiniteError",
    "InsufficientDataError",
    "InsufficientExcitationError",
    "SimulationError",
    "StudyInterruptedError",
]


class RobustLMIError(Exception):
    """Base class of every exception raised on purpose by robustlmi.

    Parameters
    ----------
    message : str
        What went wrong, naming the argument or the step concerned.

    Examples
    --------
    Catch every error of the library at once:

    >>> import numpy as np
    >>> from robustlmi import fit_value_function
    >>> try:
    ...     fit_value_function(np.ones((2, 2)), np.ones((2, 2)), np.ones(2))
    ... except RobustLMIError as error:
    ...     print(type(error).__name__)
    InsufficientDataError
    >>> issubclass(InsufficientDataError, ValueError)  # and the built-in it refines
    True
    """


class InvalidInputError(RobustLMIError, ValueError):
    """An argument has the right type but a value the method cannot accept.

    The message names the argument.

    Parameters
    ----------
    message : str
        The argument and why its value is rejected.
    """


class InputTypeError(RobustLMIError, TypeError):
    """An argument has a type the method cannot use (for example a string for a matrix).

    Parameters
    ----------
    message : str
        The argument and the type it was given.
    """


class ShapeError(InvalidInputError):
    """Array shapes disagree with each other or with the plant.

    Parameters
    ----------
    message : str
        The array, the shape it must have and the shape it has.
    """


class NonFiniteError(InvalidInputError):
    """An array holds NaN or infinity.

    Parameters
    ----------
    message : str
        The array that holds a non-finite entry.
    """


class NotPositiveDefiniteError(InvalidInputError):
    """A matrix that must be positive definite (a value kernel ``P_hat``, ``R``) is not.

    Parameters
    ----------
    message : str
        The matrix and its smallest eigenvalue.
    """


class InsufficientDataError(InvalidInputError):
    """Fewer samples than the least-squares problem has unknowns (plus one).

    Parameters
    ----------
    message : str
        The number of samples needed and the number given.
    """


class InsufficientExcitationError(InvalidInputError):
    """The regressor of the critic is rank deficient: the data do not excite every direction.

    Parameters
    ----------
    message : str
        The rank found, the rank needed and what to excite.
    rank : int
        Numerical rank found.
    required_rank : int
        Rank needed.
    weak_directions : sequence of tuple, optional
        State-index pairs of the weakest directions.

    Attributes
    ----------
    rank : int
        Numerical rank found.
    required_rank : int
        Rank needed, ``n (n + 1) / 2``.
    weak_directions : list of tuple
        State-index pairs ``(i, j)`` of the quadratic-basis terms that carry the weakest
        singular directions, strongest contribution first.
    """

    def __init__(self, message: str, *, rank: int, required_rank: int, weak_directions=()):
        super().__init__(message)
        self.rank = rank
        self.required_rank = required_rank
        self.weak_directions = list(weak_directions)


class SimulationError(RobustLMIError, RuntimeError):
    """A simulated plant could not be integrated, or its state diverged.

    A diverging closed loop is stopped when the norm of its state exceeds the environment's
    bound (``max_state_norm`` of :class:`robustlmi.simulate.PlantEnvironment`), before the
    numbers overflow; the error then carries the time and the norm, and
    :func:`robustlmi.learning.learn` records them in its history (``diverged_at``,
    ``diverged_norm``).

    Parameters
    ----------
    message : str
        The time and state at which the integration failed.
    time : float, optional
        Simulation time at which the run stopped (``nan`` when unknown).
    state_norm : float, optional
        ``||x||_2`` there (``nan`` when unknown; ``inf`` when it overflowed).

    Attributes
    ----------
    time : float
        As given.
    state_norm : float
        As given.
    diverged : bool
        Whether the run was stopped at a known time (``time`` is not ``nan``): by the
        state-norm bound, or by an environment's own limits (the glucose environments'
        divergence errors set ``time``).
    """

    def __init__(self, message: str, *, time: float = float("nan"),
                 state_norm: float = float("nan")):
        super().__init__(message)
        self.time = float(time)
        self.state_norm = float(state_norm)

    @property
    def diverged(self) -> bool:
        """The run was stopped at a known time (the state left its bound)."""
        time = getattr(self, "time", float("nan"))
        return time is not None and time == time  # not nan


class StudyInterruptedError(RobustLMIError, RuntimeError):
    """A study stopped before its last run (a worker died); the finished runs are kept.

    Parameters
    ----------
    message : str
        What stopped it and how to resume.
    """
