"""Named values: outcome statuses, update modes, learning methods and critics.

Each is a ``str`` enum whose values are the strings robustlmi has always used, so a status
compares equal to its string (``Status.CERTIFIED == "certified"``), prints as it, and goes into
JSON as it; code and tests can name them instead of spelling the strings again.
"""

from __future__ import annotations

from enum import Enum

__all__ = ["Status", "Mode", "Method", "Critic", "REFUSALS"]


class _StrEnum(str, Enum):
    """A ``str`` enum that prints and formats as its value (``enum.StrEnum`` is 3.11+)."""

    def __str__(self) -> str:
        return str(self.value)

    def __format__(self, spec: str) -> str:
        return format(str(self.value), spec)


class Status(_StrEnum):
    """Outcome of a policy update, or of one iteration of the learning loop.

    The first group is what :func:`robustlmi.robust_policy_update` and
    :func:`robustlmi.optimal_policy_update` return; the second is what an iteration of
    :func:`robustlmi.learning.learn` can record before or instead of an update.

    Examples
    --------
    >>> Status.CERTIFIED == "certified", f"{Status.INFEASIBLE}"
    (True, 'infeasible')
    >>> Status.DECAY_RATE_TOO_SMALL in REFUSALS
    True
    """

    #: A new gain with its certificate.
    CERTIFIED = "certified"
    #: The optimal-RL step ``K = R^{-1} B^T P_hat`` (no certificate).
    OPTIMAL_RL = "optimal_rl"
    #: A matrix of the box ``P_hat ± D`` is not shown positive definite (errata E8).
    BOX_NOT_POSITIVE_DEFINITE = "box_not_positive_definite"
    #: The LMI has no feasible point.
    INFEASIBLE = "infeasible"
    #: The best certified decay rate is not above ``alpha_tol`` (errata E9).
    DECAY_RATE_TOO_SMALL = "decay_rate_too_small"
    #: The backend returned no usable point.
    SOLVER_FAILED = "solver_failed"
    #: The backend's point does not pass the eigenvalue check after the solve.
    VERIFICATION_FAILED = "verification_failed"
    #: The critic could not fit the data (too few samples, no excitation, ...).
    CRITIC_REFUSED = "critic_refused"
    #: The actor raised (for example ``P_hat`` not positive definite).
    ACTOR_REFUSED = "actor_refused"
    #: The held-out or residual-variance test rejected the Bellman model.
    LACK_OF_FIT = "lack_of_fit"
    #: Too many intervals saturated for the on-policy critic.
    SATURATION_SHARE = "saturation_share"
    #: The fixed policy: no update by design.
    FIXED = "fixed"


#: The statuses of an update refused by the actor (the gain is returned unchanged).
REFUSALS = frozenset({Status.BOX_NOT_POSITIVE_DEFINITE, Status.INFEASIBLE,
                      Status.DECAY_RATE_TOO_SMALL, Status.SOLVER_FAILED,
                      Status.VERIFICATION_FAILED})


class Mode(_StrEnum):
    """Update mode of :func:`robustlmi.robust_policy_update`.

    Examples
    --------
    >>> [str(mode) for mode in Mode]
    ['general', 'frequent', 'vertex']
    """

    #: Theorem 1: the signs of the state may change between updates.
    GENERAL = "general"
    #: Theorem 2: the orthant of the state is fixed over the interval (errata E10).
    FREQUENT = "frequent"
    #: The decrease imposed at every vertex of the box (this library's extension).
    VERTEX = "vertex"


class Method(_StrEnum):
    """Learning method of :func:`robustlmi.learning.learn`.

    Examples
    --------
    >>> Method("optimal") is Method.OPTIMAL
    True
    """

    #: Certified robust updates (the paper).
    ROBUST = "robust"
    #: The optimal-RL baseline (Vrabie et al.).
    OPTIMAL = "optimal"
    #: The initial gain throughout.
    FIXED = "fixed"


class Critic(_StrEnum):
    """Critic of the learning loop.

    Examples
    --------
    >>> Critic.OFF_POLICY.value
    'off-policy'
    """

    #: The paper's integral RL on the closed loop's own data.
    ON_POLICY = "on-policy"
    #: Off-policy integral RL with the known ``B`` (any input, saturation and probing).
    OFF_POLICY = "off-policy"
