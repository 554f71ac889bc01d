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

    Attributes
    ----------
    CERTIFIED
        ``"certified"``: A new gain with its certificate.
    OPTIMAL_RL
        ``"optimal_rl"``: The optimal-RL step ``K = R^{-1} B^T P_hat`` (no certificate).
    BOX_NOT_POSITIVE_DEFINITE
        ``"box_not_positive_definite"``: A matrix of the box ``P_hat ± D`` is not shown
        positive definite (errata E8).
    INFEASIBLE
        ``"infeasible"``: The LMI has no feasible point.
    DECAY_RATE_TOO_SMALL
        ``"decay_rate_too_small"``: The best certified decay rate is not above ``alpha_tol``
        (errata E9).
    SOLVER_FAILED
        ``"solver_failed"``: The backend returned no usable point.
    VERIFICATION_FAILED
        ``"verification_failed"``: The backend's point does not pass the eigenvalue check
        after the solve.
    CRITIC_REFUSED
        ``"critic_refused"``: The critic could not fit the data (too few samples, no
        excitation, ...).
    ACTOR_REFUSED
        ``"actor_refused"``: The actor raised (for example ``P_hat`` not positive definite).
    LACK_OF_FIT
        ``"lack_of_fit"``: The held-out or residual-variance test rejected the Bellman model.
    SATURATION_SHARE
        ``"saturation_share"``: Too many intervals saturated for the on-policy critic.
    FIXED
        ``"fixed"``: The fixed policy: no update by design.

    Examples
    --------
    >>> Status.CERTIFIED == "certified", f"{Status.INFEASIBLE}"
    (True, 'infeasible')
    >>> Status.DECAY_RATE_TOO_SMALL in REFUSALS
    True
    """

    CERTIFIED = "certified"
    OPTIMAL_RL = "optimal_rl"
    BOX_NOT_POSITIVE_DEFINITE = "box_not_positive_definite"
    INFEASIBLE = "infeasible"
    DECAY_RATE_TOO_SMALL = "decay_rate_too_small"
    SOLVER_FAILED = "solver_failed"
    VERIFICATION_FAILED = "verification_failed"
    CRITIC_REFUSED = "critic_refused"
    ACTOR_REFUSED = "actor_refused"
    LACK_OF_FIT = "lack_of_fit"
    SATURATION_SHARE = "saturation_share"
    FIXED = "fixed"


#: The statuses of an update refused by the actor (the gain is returned unchanged).
REFUSALS = frozenset({Status.BOX_NOT_POSITIVE_DEFINITE, Status.INFEASIBLE,
                      Status.DECAY_RATE_TOO_SMALL, Status.SOLVER_FAILED,
                      Status.VERIFICATION_FAILED})


class Mode(_StrEnum):
    """Update mode of :func:`robustlmi.robust_policy_update`.

    Attributes
    ----------
    GENERAL
        ``"general"``: Theorem 1: the signs of the state may change between updates.
    FREQUENT
        ``"frequent"``: Theorem 2: the orthant of the state is fixed over the interval (errata E10).
    VERTEX
        ``"vertex"``: The decrease imposed at every vertex of the box (this library's extension).
    ENTRYWISE
        ``"entrywise"``: The decrease made robust over the box with one multiplier per
        uncertain entry (this library's extension, errata E22).

    Examples
    --------
    >>> [str(mode) for mode in Mode]
    ['general', 'frequent', 'vertex', 'entrywise']
    """

    GENERAL = "general"
    FREQUENT = "frequent"
    VERTEX = "vertex"
    ENTRYWISE = "entrywise"


class Method(_StrEnum):
    """Learning method of :func:`robustlmi.learning.learn`.

    Attributes
    ----------
    ROBUST
        ``"robust"``: Certified robust updates (the paper).
    OPTIMAL
        ``"optimal"``: The optimal-RL baseline (Vrabie et al.).
    FIXED
        ``"fixed"``: The initial gain throughout.
    DIRECT
        ``"direct"``: The direct data-driven design (:func:`robustlmi.direct_policy_update`):
        ``A`` identified from each window with a confidence ball, and a gain certified with
        a free Lyapunov matrix over it (errata E23).

    Examples
    --------
    >>> Method("optimal") is Method.OPTIMAL
    True
    """

    ROBUST = "robust"
    OPTIMAL = "optimal"
    FIXED = "fixed"
    DIRECT = "direct"


class Critic(_StrEnum):
    """Critic of the learning loop.

    Attributes
    ----------
    ON_POLICY
        ``"on-policy"``: The paper's integral RL on the closed loop's own data.
    OFF_POLICY
        ``"off-policy"``: Off-policy integral RL with the known ``B`` (any input, saturation
        and probing).

    Examples
    --------
    >>> Critic.OFF_POLICY.value
    'off-policy'
    """

    ON_POLICY = "on-policy"
    OFF_POLICY = "off-policy"
