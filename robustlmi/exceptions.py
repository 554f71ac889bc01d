"""Exceptions raised by robustlmi.

Every error the library raises on purpose derives from :class:`RobustLMIError`, so a caller can
catch them all at once. Each concrete class also derives from the built-in exception whose
meaning it carries (``ValueError`` for a bad value, ``TypeError`` for a bad type), so code that
only knows the built-ins keeps working.

A failed *policy update* is not an exception: :func:`robustlmi.robust_policy_update` returns a
result with ``success=False`` and the reason, and leaves the gain unchanged (DESIGN erratum 9).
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
    "SolverError",
    "SimulationError",
]


class RobustLMIError(Exception):
    """Base class of every exception raised on purpose by robustlmi."""


class InvalidInputError(RobustLMIError, ValueError):
    """An argument has the right type but a value the method cannot accept.

    The message names the argument.
    """


class InputTypeError(RobustLMIError, TypeError):
    """An argument has a type the method cannot use (for example a string for a matrix)."""


class ShapeError(InvalidInputError):
    """Array shapes disagree with each other or with the plant."""


class NonFiniteError(InvalidInputError):
    """An array holds NaN or infinity."""


class NotPositiveDefiniteError(InvalidInputError):
    """A matrix that must be positive definite (a value kernel ``P_hat``, ``R``) is not."""


class InsufficientDataError(InvalidInputError):
    """Fewer samples than the least-squares problem has unknowns (plus one)."""


class InsufficientExcitationError(InvalidInputError):
    """The regressor of the critic is rank deficient: the data do not excite every direction.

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


class SolverError(RobustLMIError, RuntimeError):
    """A backend is missing or failed in a way that is not an infeasible or inaccurate solve."""


class SimulationError(RobustLMIError, RuntimeError):
    """A simulated plant could not be integrated (for example its state diverged)."""
