"""Backends that solve the policy-update LMIs of :mod:`robustlmi.lmi`.

Each backend takes a problem that implements :class:`robustlmi.lmi.UpdateLMI` (the PICOS and
structured backends a :class:`~robustlmi.lmi.PolicyLMI`) and returns a :class:`SolverOutcome`.
The outcome is *not* trusted: :func:`robustlmi.robust_policy_update` re-verifies every solution
by eigenvalues before it certifies a gain.

* ``"clarabel"``: the affine LMIs assembled directly into Clarabel's conic form
  (``PSDTriangleConeT``), since PICOS 2.6 has no Clarabel interface.
* ``"picos"``: the LMIs written in PICOS as printed in the paper, solved by CVXOPT.
* ``"structured"``: the exact reduction to a search over ``(gamma1, gamma2)``
  (:mod:`robustlmi.solvers.structured`), which proves its answer optimal on every call by a
  duality gap, and otherwise hands off to :func:`sdp_solver` and says so.

``solver=None`` uses ``"structured"``: it is exact whenever it answers, and when it cannot
prove its answer (gain bound active, ``B`` rank deficient, ...) the SDP backend for the size
answers instead.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from .. import config
from ..exceptions import InputTypeError, InvalidInputError

if TYPE_CHECKING:
    from ..lmi import UpdateLMI

__all__ = [
    "SolverOutcome",
    "SOLVERS",
    "solve_lmi",
    "default_solver",
    "sdp_solver",
    "backend_options",
    "check_solver_options",
    "RETRY_STATUSES",
    "FEASIBILITY_TOL",
    "feasibility_tol",
]

#: The shipped default of ``robustlmi.config.defaults["solvers.feasibility_tol"]``, the
#: feasibility tolerance asked of every backend (verification tolerances derive from it). Kept
#: for backwards compatibility: the backends read the config at call time, not this alias.
FEASIBILITY_TOL = config.defaults["solvers.feasibility_tol"]


def feasibility_tol(tol: float | None = None) -> float:
    """``tol``, or the configured default ``config.defaults["solvers.feasibility_tol"]``.

    Parameters
    ----------
    tol : float, optional
        A tolerance given by the caller (``solver_options={"tol": ...}``).

    Returns
    -------
    float

    Raises
    ------
    TypeError, ValueError
        If ``tol`` cannot be converted to a float.

    Examples
    --------
    >>> feasibility_tol(), feasibility_tol(1e-6)
    (1e-08, 1e-06)
    """
    return float(config.defaults["solvers.feasibility_tol"] if tol is None else tol)


@dataclass(frozen=True)
class SolverOutcome:
    """What a backend reports, before verification.

    Attributes
    ----------
    z : ndarray or None
        Decision vector (see :meth:`PolicyLMI.pack`), ``None`` when no point was returned.
    status : str
        One of ``"optimal"``, ``"inaccurate"``, ``"infeasible"``, ``"unbounded"``,
        ``"iteration_limit"``, ``"error"`` (and ``"handoff"`` inside the structured backend).
    raw_status : str
        The backend's own status text.
    solver : str
        Backend name.
    solve_time : float
        Seconds spent in the backend.
    iterations : int
        Interior-point iterations, ``-1`` when unknown.
    tolerance : float
        Feasibility tolerance the backend was asked for.
    """

    z: np.ndarray | None
    status: str
    raw_status: str
    solver: str
    solve_time: float
    iterations: int = -1
    tolerance: float = FEASIBILITY_TOL
    info: dict = field(default_factory=dict)


def _clarabel(lmi, options):
    from .clarabel_backend import solve

    return solve(lmi, **options)


def _picos(lmi, options):
    from .picos_backend import solve

    return solve(lmi, **options)


#: Outcomes after which the default path tries the other SDP backend: no usable point, and
#: no claim that the problem has none.
RETRY_STATUSES = ("error", "iteration_limit", "unbounded")


def _exact_rate(lmi, outcome) -> float:
    """The exact decay rate of a backend's point (``-inf`` without one)."""
    if outcome.z is None:
        return -np.inf
    K, _, pairs = lmi.unpack_all(outcome.z)
    return float(lmi.exact_decay_rate(K, *pairs[0], pairs[1:]))


def _structured(lmi, options):
    from .structured import solve

    outcome = solve(lmi, **options)
    if outcome.status != "handoff":
        return outcome
    name = sdp_solver(lmi.n)
    fallback = SOLVERS[name](lmi, _options_for(name, lmi.n, options))
    attempts, route, notes = [outcome, fallback], f"structured->{name}", {}
    failed = fallback.z is None and fallback.status != "infeasible"
    # the structured search's feasible point proves an SDP "optimum" below it suboptimal
    # (beyond the SDP backends' own accuracy, about 1e-7 relative)
    lower = outcome.info.get("lower_bound", -np.inf)
    margin = 1e-6 * max(1.0, abs(lower)) if np.isfinite(lower) else 0.0

    def rate(answer) -> float:  # judged only against a feasible point (one eigh per answer)
        return _exact_rate(lmi, answer) if np.isfinite(lower) else np.inf

    best_rate = rate(fallback)
    short = fallback.z is not None and best_rate < lower - margin
    other = "picos" if name == "clarabel" else "clarabel"
    # a short answer is asked of Clarabel again only where Clarabel is quick (its cost grows
    # like n^6); beyond, the reduction's own point answers if it is the better one
    ask_again = short and (other == "picos" or lmi.n <= 2 * _SDP_SWITCH_STATES)
    if fallback.status in RETRY_STATUSES or failed or ask_again:
        # one SDP backend failing on a solvable problem is common (errata E19): try the other
        second = SOLVERS[other](lmi, _options_for(other, lmi.n, options))
        attempts.append(second)
        notes = {"first_backend": name, "first_status": fallback.status,
                 "first_raw_status": fallback.raw_status}
        if short:
            notes["first_short_of"] = lower
        if second.z is not None and second.status not in RETRY_STATUSES:
            second_rate = rate(second)
            if not short or second_rate > best_rate:
                fallback, route = second, f"structured->{name}->{other}"
                best_rate = second_rate
    if best_rate < lower - margin:
        # both SDP answers fall short of a point the reduction found: return that point
        fallback = replace(outcome, z=outcome.info["feasible_z"], status="inaccurate",
                           raw_status="the SDP backends fell short of the reduction's feasible "
                           f"point (alpha {lower:.6g}); its optimality is not proved")
        route = f"structured->{name}->structured"
    return replace(
        fallback,
        solver=route,
        solve_time=sum(attempt.solve_time for attempt in attempts),  # every backend tried
        info={**fallback.info, **notes, "handoff_reason": outcome.info.get("reason", "")},
    )


def _options_for(name: str, n: int, options) -> dict:
    """The options ``name`` accepts (the structured backend's own ones, such as
    ``gap_rtol``, and another backend's, are left out)."""
    accepted = backend_options(name, n)
    return {key: value for key, value in options.items() if key in accepted}


SOLVERS = {"clarabel": _clarabel, "picos": _picos, "structured": _structured}


#: ``sdp_solver`` picks Clarabel up to this ``n`` and PICOS + CVXOPT above.
_SDP_SWITCH_STATES = 12


def sdp_solver(n: int) -> str:
    """The SDP backend for ``n`` states: Clarabel up to ``n = 12``, PICOS + CVXOPT above.

    Clarabel's direct assembly is the faster of the two up to about ``n = 12`` (errata E19:
    40 ms against 110 ms at ``n = 8``, 0.9 s against 0.67 s at ``n = 16``).

    Parameters
    ----------
    n : int
        Number of states.

    Returns
    -------
    str
        A key of :data:`SOLVERS`.

    Raises
    ------
    TypeError
        If ``n`` cannot be compared with an integer.

    Examples
    --------
    >>> sdp_solver(8), sdp_solver(16)
    ('clarabel', 'picos')
    """
    return "clarabel" if n <= _SDP_SWITCH_STATES else "picos"


def default_solver(n: int) -> str:
    """The backend ``solver=None`` uses: ``"structured"``, which hands off to
    :func:`sdp_solver` whenever it cannot prove its answer.

    Parameters
    ----------
    n : int
        Number of states (the hand-off target depends on it).

    Returns
    -------
    str
        A key of :data:`SOLVERS`.

    Examples
    --------
    >>> default_solver(4) in SOLVERS
    True
    """
    return "structured"


def solve_lmi(lmi: UpdateLMI, solver: str | None = None, **options) -> SolverOutcome:
    """Solve ``lmi`` with the named backend (``None`` picks :func:`default_solver`).

    Parameters
    ----------
    lmi : UpdateLMI
        The problem (:class:`~robustlmi.lmi.PolicyLMI` or :class:`~robustlmi.lmi.VertexLMI`).
    solver : str, optional
        A key of :data:`SOLVERS`.
    **options
        Passed to the backend.

    Returns
    -------
    SolverOutcome
        Not yet verified: :func:`robustlmi.robust_policy_update` verifies it.

    Raises
    ------
    InvalidInputError
        For an unknown solver name.
    InputTypeError
        For an option the backend does not accept (named in the message).

    See Also
    --------
    default_solver : the backend ``solver=None`` picks.
    sdp_solver : the SDP backend for ``n`` states.
    backend_options, check_solver_options : the ``solver_options`` a backend accepts.
    robustlmi.update.robust_policy_update : builds the LMI and verifies the answer.
    robustlmi.lmi.PolicyLMI : the LMI of one policy update.

    Examples
    --------
    >>> import numpy as np
    >>> from robustlmi.lmi import PolicyLMI
    >>> B = np.array([[0.0], [1.0]]); K = np.array([[3.0, 2.0]])
    >>> P = np.array([[4.8333, 2.5], [2.5, 1.6667]])
    >>> problem = PolicyLMI(B, K, P, 0.001 * np.abs(P), np.eye(2), np.eye(1), gain_bound=8.0)
    >>> outcome = solve_lmi(problem, "clarabel")
    >>> outcome.status, outcome.z.shape == (problem.n_variables,)
    ('optimal', True)
    """
    name = default_solver(lmi.n) if solver is None else solver
    if name not in SOLVERS:
        raise InvalidInputError(f"solver must be one of {sorted(SOLVERS)} or None, got {name!r}")
    check_solver_options(name, lmi.n, options)
    return SOLVERS[name](lmi, options)


def check_solver_options(solver: str | None, n: int, options) -> None:
    r"""Raise if ``options`` holds a key that the backend does not accept.

    Parameters
    ----------
    solver : str or None
        A key of :data:`SOLVERS`, or None for :func:`default_solver`\ ``(n)``.
    n : int
        Number of states.
    options : mapping
        The ``solver_options`` of :func:`robustlmi.robust_policy_update`.

    Returns
    -------
    None
        The options are valid.

    Raises
    ------
    InputTypeError
        Naming the unknown keys and the accepted ones.
    InvalidInputError
        For an unknown solver name.

    Examples
    --------
    >>> check_solver_options("clarabel", 2, {"max_iter": 50})
    >>> check_solver_options("clarabel", 2, {"max_iters": 50})  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    robustlmi.exceptions.InputTypeError: solver_options: unknown option(s) ['max_iters'] ...
    """
    name = default_solver(n) if solver is None else solver
    if name not in SOLVERS:
        raise InvalidInputError(f"solver must be one of {sorted(SOLVERS)} or None, got {name!r}")
    accepted = backend_options(name, n)
    unknown = sorted(set(options) - accepted)
    if unknown:
        raise InputTypeError(
            f"solver_options: unknown option(s) {unknown} for solver {name!r}; it accepts "
            f"{sorted(accepted)}")


@functools.cache
def _keyword_options(function) -> frozenset[str]:
    """Names of the keyword-only parameters of a backend's ``solve`` (read once per backend:
    every update checks its options against them)."""
    import inspect

    return frozenset(p.name for p in inspect.signature(function).parameters.values()
                     if p.kind is inspect.Parameter.KEYWORD_ONLY)


def backend_options(solver: str, n: int) -> set[str]:
    r"""The option names a backend accepts (``solver_options`` keys).

    Parameters
    ----------
    solver : str
        A key of :data:`SOLVERS`.
    n : int
        Number of states: the structured backend hands off to :func:`sdp_solver`\ ``(n)``,
        so it accepts that backend's options as well as its own.

    Returns
    -------
    set of str

    Raises
    ------
    KeyError
        For a name that is not a key of :data:`SOLVERS`.

    Examples
    --------
    >>> sorted(backend_options("clarabel", 2))
    ['max_iter', 'time_limit', 'tol', 'verbose']
    """
    from . import clarabel_backend, picos_backend, structured

    modules = {"clarabel": clarabel_backend, "picos": picos_backend, "structured": structured}
    names = _keyword_options(modules[solver].solve)
    if solver == "structured":
        names |= _keyword_options(modules[sdp_solver(n)].solve)
    return names
