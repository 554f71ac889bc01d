"""The learning loop: collect data under ``K_i`` → critic → actor → ``K_{i+1}``.

:func:`learn` drives any *environment* (see :class:`Environment`) with one of three update
rules, so that robust RL and optimal RL can be compared on the same plant:

* ``"robust"``: :func:`robustlmi.robust_policy_update` (general, frequent or vertex mode);
* ``"optimal"``: the Vrabie/Kleinman step :func:`robustlmi.optimal_policy_update`;
* ``"fixed"``: keep ``K_0`` (the critic still runs, for diagnostics).

The options of the critic, the actor and the data come as three objects of
:mod:`robustlmi.options` (:class:`~robustlmi.options.CriticOptions`,
:class:`~robustlmi.options.UpdateOptions`, :class:`~robustlmi.options.DataOptions`); the flat
keywords of earlier releases (``mode=``, ``confidence=``, ...) still work for one release, with
a ``DeprecationWarning`` naming the new spelling.

Every iteration is recorded in a :class:`LearningHistory`, including refused updates and why.
Where the environment knows its true ``A``, each record also carries the true closed-loop
eigenvalues, whether the box covered the true ``P`` and the certificate residual on the true
plant. A ``KeyboardInterrupt`` ends the loop and returns the history gathered so far, marked
``interrupted``; a failure inside one iteration is recorded and the loop goes on.

Frequent mode (errata E10): a frequent-mode gain is certified only on the orthant of
the state at which it was computed. The loop collects data one interval at a time while such a
gain is applied; if the state leaves that orthant it replaces the gain at once by the
general-mode update from the same estimate (or, if that is refused, by the previous gain,
whose value kernel the critic estimated), records the event, and discards the data collected
under the abandoned gain.
"""

from __future__ import annotations

import time as _time
from dataclasses import asdict, dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from . import analysis
from ._optional import import_optional
from ._validation import (
    as_callable,
    as_count,
    as_matrix,
    as_positive_scalar,
    as_symmetric,
    check_actuated,
)
from .critic import fit_value_function
from .direct import _solver_settings as _direct_solver_settings
from .direct import direct_policy_update
from .enums import Critic, Method, Mode, Status
from .exceptions import (
    InputTypeError,
    InsufficientDataError,
    InvalidInputError,
    RobustLMIError,
    SimulationError,
)
from .identification import identify_state_matrix
from .intervals import sign_pattern
from .offpolicy import fit_value_function_offpolicy
from .options import (
    CriticOptions,
    DataOptions,
    UpdateOptions,
    _deprecated_flat_keywords,
    options_from_keywords,
)
from .simulate import IRLData
from .solvers import check_solver_options
from .update import default_gain_bound, optimal_policy_update, robust_policy_update

__all__ = [
    "Environment",
    "IterationRecord",
    "LearningHistory",
    "learn",
    "fallback_update",
    "METHODS",
    "CRITICS",
    "plot_diagnostics",
]

METHODS = tuple(method.value for method in Method)
CRITICS = tuple(critic.value for critic in Critic)


@runtime_checkable
class Environment(Protocol):
    """What :func:`learn` needs from a plant.

    ``B`` is the known input matrix; ``state()`` the current measured state; ``time()`` the
    current time; ``run(K, n_intervals, T, Q, R)`` applies ``u = -K x`` and returns
    :class:`~robustlmi.simulate.IRLData`. An optional attribute ``true_A`` (``None`` when
    unknown) enables the model-based checks in the history.

    Attributes
    ----------
    B : ndarray, shape (n, m)
        The input matrix known to the learner.
    true_A : ndarray or None, optional
        The true state matrix, for evaluation only; ``None`` or absent when unknown.

    Methods
    -------
    state()
        The current measured state, shape ``(n,)``.
    time()
        The current time.
    run(K, n_intervals, T, Q, R)
        Apply ``u = -K x`` for ``n_intervals`` intervals of length ``T`` and return their
        :class:`~robustlmi.simulate.IRLData`.
    reset(x0), optional
        Restart from ``x0``; needed for episodic learning (``restart`` of
        :class:`~robustlmi.options.DataOptions`).

    Examples
    --------
    >>> import control, numpy as np
    >>> from robustlmi.simulate import PlantEnvironment
    >>> env = PlantEnvironment(control.ss([[0.0, 1.0], [1.0, -1.0]], [[0.0], [1.0]],
    ...                                   np.eye(2), 0), [1.0, 0.0])
    >>> isinstance(env, Environment)
    True
    """

    B: np.ndarray

    def state(self) -> np.ndarray: ...

    def time(self) -> float: ...

    def run(self, K, n_intervals: int, T: float, Q, R) -> IRLData: ...


@dataclass(frozen=True)
class IterationRecord:
    """One iteration of :func:`learn`.

    Attributes
    ----------
    iteration : int
    time : float
        Environment time at the end of the data window (when the update was made).
    K : ndarray
        Gain applied during the window (the gain the critic evaluated).
    K_next : ndarray
        Gain applied next (equal to ``K`` when the update was refused).
    accepted : bool
        Whether ``K_next`` is a new gain.
    status, message : str
        Outcome of the critic and actor, with the reason for a refusal.
    decay_rate : float
        Certified ``alpha`` (``nan`` when none).
    P_hat, D : ndarray or None
        Critic estimate (``None`` when the critic refused the data).
    beta, margin : float
        ``||D||_2`` and ``λ_min(P_hat) - beta``.
    rank, condition_number : int, float
        Excitation diagnostics of the regressor.
    n_samples, n_dropped_saturated : int
        Intervals used, and intervals dropped because the input saturated.
    mode : str
        Update mode actually used (``"general"``, ``"frequent"``, ``"vertex"``, ``"optimal"``,
        ``"fixed"``, ``"direct"``).
    sign_pattern : ndarray or None
        Orthant of a frequent-mode certificate.
    orthant_exit : bool
        The state left the orthant of the frequent-mode gain applied in this window.
    true_eigenvalues : ndarray or None
        Eigenvalues of ``A - B K_next`` where ``A`` is known.
    true_stable : bool or None
    box_covered : bool or None
        Whether ``P_hat ± D`` contained the true value kernel of ``K`` (direct design: whether
        the ball ``||A - A_hat||_2 <= rho`` contained the true ``A``).
    certificate_residual : float or None
        ``λ_max(P(A - B K_next) + (A - B K_next)^T P + alpha P)`` for the true ``P`` of ``K``
        (direct design: for ``P = lyapunov``); ``<= 0`` means the certificate holds on the
        true plant.
    critic : str
        ``"on-policy"`` or ``"off-policy"``.
    saturated_share : float
        Share of the window's intervals in which the input saturated.
    weak_directions : list of tuple
        State pairs ``(i, j)`` of the least excited direction of the critic's regressor.
    lack_of_fit_pvalue : float
        p-value of the critic's held-out test (``nan`` without ``holdout``).
    variance_pvalue : float
        p-value of the residual variance against ``noise_variance`` (``nan`` without it).
    error_type : str
        Class name of the exception behind a critic or actor refusal (for example
        ``"InsufficientExcitationError"``), empty otherwise.
    lyapunov : ndarray or None
        Direct design: the kernel ``P = X^{-1}`` of the certificate's Lyapunov function
        (``None`` for robust RL, whose ``P`` is the true value kernel of ``K``).
    gain_bound : float
        Direct design: the bound on ``||K_next||_2`` the update used (``nan`` otherwise).
    """

    iteration: int
    time: float
    K: np.ndarray
    K_next: np.ndarray
    accepted: bool
    status: str
    message: str
    decay_rate: float = float("nan")
    P_hat: np.ndarray | None = None
    D: np.ndarray | None = None
    beta: float = float("nan")
    margin: float = float("nan")
    rank: int = -1
    condition_number: float = float("nan")
    n_samples: int = 0
    n_dropped_saturated: int = 0
    mode: str = ""
    sign_pattern: np.ndarray | None = None
    orthant_exit: bool = False
    true_eigenvalues: np.ndarray | None = None
    true_stable: bool | None = None
    box_covered: bool | None = None
    certificate_residual: float | None = None
    critic: str = "on-policy"
    saturated_share: float = 0.0
    weak_directions: list = field(default_factory=list)
    lack_of_fit_pvalue: float = float("nan")
    variance_pvalue: float = float("nan")
    error_type: str = ""
    lyapunov: np.ndarray | None = None
    gain_bound: float = float("nan")


@dataclass
class LearningHistory:
    """Everything :func:`learn` did, iteration by iteration.

    Attributes
    ----------
    records : list of IterationRecord
    K0 : ndarray
        Initial gain.
    method, mode : str
    interrupted : bool
        The loop was stopped by ``KeyboardInterrupt``; the records up to then are kept.
    gain_bound : float or None
        The bound on ``||K||_2`` used for the whole run (see :func:`learn`).
    error : str
        If the environment failed (for example its state became non-finite), the error; the
        loop stopped there and the records up to then are kept. Empty otherwise.
    diverged_at, diverged_norm : float or None
        If the environment stopped a diverging run (a :class:`~robustlmi.exceptions.
        SimulationError` with a time, e.g. ``||x||_2`` above ``max_state_norm`` of
        :class:`~robustlmi.simulate.PlantEnvironment`, or the glucose patient beyond its
        limits): the time at which it stopped and ``||x||_2`` there (None when the
        environment does not report it); ``error`` then holds the message. None otherwise.
    wall_time : float
        Seconds spent in :func:`learn`.
    """

    K0: np.ndarray
    method: str
    mode: str
    records: list = field(default_factory=list)
    interrupted: bool = False
    error: str = ""
    gain_bound: float | None = None
    wall_time: float = 0.0
    diverged_at: float | None = None
    diverged_norm: float | None = None

    @property
    def diverged(self) -> bool:
        """Whether the run was stopped because the state diverged."""
        return self.diverged_at is not None

    @property
    def gains(self) -> list[np.ndarray]:
        """The accepted gains, in order (not including ``K0``)."""
        return [r.K_next for r in self.records if r.accepted]

    @property
    def K(self) -> np.ndarray:
        """The gain in force at the end."""
        return self.records[-1].K_next if self.records else self.K0

    @property
    def n_accepted(self) -> int:
        """Number of accepted updates."""
        return sum(r.accepted for r in self.records)

    def to_dict(self) -> dict:
        """A JSON-serialisable summary (arrays become nested lists)."""

        def plain(value):
            if isinstance(value, np.ndarray):
                if np.iscomplexobj(value):
                    return {"real": value.real.tolist(), "imag": value.imag.tolist()}
                return value.tolist()
            if isinstance(value, (np.floating, np.integer, np.bool_)):
                return value.item()
            return value

        return {
            "K0": self.K0.tolist(),
            "method": self.method,
            "mode": self.mode,
            "interrupted": self.interrupted,
            "error": self.error,
            "gain_bound": self.gain_bound,
            "wall_time": self.wall_time,
            "diverged_at": self.diverged_at,
            "diverged_norm": self.diverged_norm,
            "records": [{k: plain(v) for k, v in asdict(r).items()} for r in self.records],
        }


def _progress(iterable, enabled: bool, total: int):
    if not enabled:
        return iterable
    try:
        from tqdm.auto import tqdm
    except ImportError:  # pragma: no cover - tqdm is optional
        return iterable
    return tqdm(iterable, total=total, desc="learning", unit="it")


@_deprecated_flat_keywords
def learn(
    env: Environment,
    K0,
    Q,
    R,
    *,
    n_iterations: int,
    n_intervals: int,
    T: float,
    critic_options: CriticOptions | None = None,
    update_options: UpdateOptions | None = None,
    data_options: DataOptions | None = None,
    callback=None,
    resume: LearningHistory | None = None,
) -> LearningHistory:
    r"""Run robust RL, optimal RL, a fixed policy or the direct design on an environment.

    Parameters
    ----------
    env : Environment
        The plant, e.g. :class:`robustlmi.simulate.PlantEnvironment`.
    K0 : array_like, shape (m, n)
        Initial stabilising gain (``u = -K0 x``).
    Q, R : array_like
        Cost weights, for the critic's cost integral and the actor.
    n_iterations : int
        Number of collect → critic → actor iterations.
    n_intervals : int
        Intervals of length ``T`` per data window; must exceed ``n (n + 1) / 2``.
    T : float
        Interval length.
    critic_options : CriticOptions, optional
        The critic (on- or off-policy), its confidence box and its model checks. Default
        ``CriticOptions()``: the on-policy critic with the library's default joint box at
        95 % confidence (errata E20); ``CriticOptions.paper()`` is the paper's box.
    update_options : UpdateOptions, optional
        The update rule (robust, optimal or fixed), the robust update mode and the options of
        its LMI. Default ``UpdateOptions()``: robust RL in general mode. When its
        ``gain_bound`` is None the bound is fixed for the whole run at the first critic
        estimate, to :func:`robustlmi.update.default_gain_bound` of ``K0`` and that estimate,
        so that the bound does not grow with the gain.
    data_options : DataOptions, optional
        How the windows are collected (one trajectory, or episodes from ``restart``), which
        intervals reach the critic, the data buffer and the progress bar. Default
        ``DataOptions()``.
    callback : callable, optional
        Called as ``callback(record)`` after each iteration.
    resume : LearningHistory, optional
        A history returned earlier (for example after an interruption): learning continues
        from its last gain, ``n_iterations`` more iterations are appended to it, and it is
        returned. ``K0`` must then equal ``resume.K0``.

    Returns
    -------
    LearningHistory

    Raises
    ------
    InvalidInputError
        For bad sizes, ``T <= 0``, counts below 1, a zero column of ``env.B``, or options out
        of range (raised by the option classes). Every argument is checked before the first
        interval is simulated.
    InsufficientDataError
        When every window would be refused for want of data: one trajectory
        (``restart=None``), no ``accumulate``, and ``n_intervals`` not above the number of
        unknowns (``n (n + 1) / 2`` for the critics, ``n`` for the direct design).
    InputTypeError
        A ``TypeError``: for an ``env`` that is not an :class:`Environment`, a count or ``T``
        that is not a number, a ``callback`` that is not callable, a ``resume`` that is not a
        :class:`LearningHistory`, an unknown keyword, an option object of the wrong class, or
        a deprecated flat keyword given beside the option object that holds it.

    Warns
    -----
    DeprecationWarning
        For a flat keyword of earlier releases (``mode=``, ``confidence=``, ``restart=``,
        ...; see :data:`robustlmi.options.FLAT_KEYWORDS`): it still works, for one release,
        and the warning names its new spelling, e.g. ``update_options=UpdateOptions(mode=...)``.

    See Also
    --------
    robustlmi.critic.fit_value_function : the on-policy critic.
    robustlmi.offpolicy.fit_value_function_offpolicy : the off-policy critic.
    robustlmi.update.robust_policy_update : the certified update.
    robustlmi.update.optimal_policy_update : the optimal-RL update.
    robustlmi.simulate.PlantEnvironment : an environment for a simulated linear plant.
    plot_diagnostics : why the updates of a run were accepted or refused.

    Notes
    -----
    Iteration ``i`` applies ``K_i`` for ``n_intervals`` intervals, fits ``P_hat ± D`` by IRL
    least squares (paper Eq. 11, corrected), and updates the gain (Theorem 1 or 2, or the
    baseline). A refused update keeps ``K_i``. With ``UpdateOptions(method="direct")`` the
    window instead identifies ``A`` (:func:`robustlmi.identification.identify_state_matrix`,
    at the critic's ``confidence``, every interval used) and the gain is designed with a free
    Lyapunov matrix over the ball (:func:`robustlmi.direct.direct_policy_update`,
    errata E23); the record keeps its ``lyapunov`` ``P = X^{-1}``, ``beta`` is the ball's
    radius, and an unset ``gain_bound`` is fixed at the first design.

    References
    ----------
    Ngo & Godtliebsen, Section 2.4, "Robust reinforcement learning algorithm".

    Examples
    --------
    Three iterations of robust RL on a plant that is unstable in open loop, with episodes
    from four initial states and slightly noisy measurements:

    >>> import control, numpy as np
    >>> from robustlmi.options import DataOptions
    >>> from robustlmi.simulate import PlantEnvironment
    >>> A = np.array([[0.0, 1.0], [1.0, -1.0]]); B = np.array([[0.0], [1.0]])
    >>> env = PlantEnvironment(control.ss(A, B, np.eye(2), 0), [3.0, 0.0],
    ...                        measurement_noise=0.001, rng=0)
    >>> starts = np.array([[3.0, 0.0], [0.0, 3.0], [-2.0, 2.0], [2.0, 2.0]])
    >>> history = learn(env, [[3.0, 2.0]], np.eye(2), np.eye(1), n_iterations=3,
    ...                 n_intervals=5, T=0.2,
    ...                 data_options=DataOptions(restart=lambda iteration: starts))
    >>> len(history.records), history.n_accepted
    (3, 3)
    >>> all(r.status == "certified" and r.true_stable for r in history.records)
    True
    """
    options = options_from_keywords({}, critic_options=critic_options,
                                    update_options=update_options, data_options=data_options)
    critic, update = options["critic_options"], options["update_options"]
    data = options["data_options"]
    method, mode = update.method, update.mode
    if not isinstance(env, Environment):
        raise InputTypeError(
            "env must be an environment with B, state(), time() and run(K, n_intervals, T, Q, "
            f"R) (see robustlmi.learning.Environment), got {type(env).__name__}")
    B = check_actuated("env.B", as_matrix("env.B", env.B))
    n, m = B.shape
    K = as_matrix("K0", K0, (m, n))
    Q = as_symmetric("Q", Q, n, psd="psd")
    R = as_symmetric("R", R, m, psd="pd")
    n_iterations = as_count("n_iterations", n_iterations)
    n_intervals = as_count("n_intervals", n_intervals)
    T = as_positive_scalar("T", T)
    as_callable("callback", callback, optional=True)
    if resume is not None and not isinstance(resume, LearningHistory):
        raise InputTypeError(f"resume must be a LearningHistory or None, got "
                             f"{type(resume).__name__}")
    unknowns = n if method == Method.DIRECT else n * (n + 1) // 2
    if data.restart is None and not data.accumulate and n_intervals <= unknowns:
        raise InsufficientDataError(
            f"n_intervals = {n_intervals} is not above the {unknowns} unknowns of the "
            f"{'identification' if method == Method.DIRECT else 'critic'} for n = {n} states: "
            "every window would be refused; take more intervals, episodes (restart) or "
            "accumulate")
    if update.solver_options and method == Method.DIRECT:
        _direct_solver_settings(update.solver_options)  # the direct design's own options
    elif update.solver_options:  # a misspelt option fails here, not at every update
        check_solver_options(update.solver, n, update.solver_options)
    true_A = getattr(env, "true_A", None)
    if resume is not None:
        if not np.allclose(resume.K0, K):
            raise InvalidInputError("resume: K0 differs from the K0 of the history resumed")
        history = resume
        history.interrupted, history.error = False, ""
        history.diverged_at = history.diverged_norm = None
        K = history.K.copy()
    else:
        history = LearningHistory(K0=K.copy(), method=method, mode=mode)
    gain_bound = update.gain_bound
    if gain_bound is None:
        gain_bound = history.gain_bound  # a resumed run keeps its bound
    history.gain_bound = gain_bound
    first = len(history.records)
    started = _time.perf_counter()
    # Frequent-mode bookkeeping: the orthant of the gain in force and its fallback gain.
    orthant: np.ndarray | None = None
    fallback: np.ndarray | None = None
    buffer: list[IRLData] = []  # intervals under the current gain, when accumulating
    buffer_gain: np.ndarray | None = None
    try:
        for iteration in _progress(range(first, first + int(n_iterations)), data.progress,
                                   int(n_iterations)):
            try:
                collected = _collect_window(env, K, n_intervals, T, Q, R, data.restart,
                                            iteration, orthant, fallback)
            except Exception as exc:  # noqa: BLE001 - any environment failure ends the run
                # e.g. the simulated state diverged: keep everything gathered so far
                history.error = f"iteration {iteration}: {type(exc).__name__}: {exc}"
                if isinstance(exc, SimulationError) and exc.diverged:
                    norm = float(getattr(exc, "state_norm", float("nan")))
                    history.diverged_at = float(exc.time)
                    history.diverged_norm = None if norm != norm else norm
                break
            K_applied, window_data, orthant_exit = collected
            if orthant_exit:
                K, orthant, fallback = K_applied, None, None
            if data.accumulate and buffer and np.array_equal(buffer_gain, K) and not orthant_exit:
                window = IRLData.concatenate([*buffer, window_data])
                cap = data.max_buffer if data.max_buffer is not None else 10 * int(n_intervals)
                if len(window) > cap:
                    window = window.select(np.arange(len(window)) >= len(window) - cap)
            else:
                window = window_data
            record = _iterate(iteration, env, B, K, Q, R, window, true_A,
                              orthant_exit=orthant_exit, critic_options=critic,
                              update_options=update, data_options=data, gain_bound=gain_bound)
            history.records.append(record)
            buffer, buffer_gain = ([window], K.copy()) if not record.accepted else ([], None)
            if gain_bound is None and method == "direct" and np.isfinite(record.gain_bound):
                gain_bound = record.gain_bound  # fixed at the first design, as for robust RL
                history.gain_bound = gain_bound
            if gain_bound is None and record.P_hat is not None and method == "robust":
                # Fix the default bound once, from K0 and the first estimate, so that it does
                # not compound (a per-call default could double the gain at every update).
                gain_bound = default_gain_bound(record.K, record.P_hat, B, R)
                history.gain_bound = gain_bound
            if record.accepted and record.mode == "frequent":
                orthant = record.sign_pattern
                fallback = _general_fallback(B, K, record, Q, R,
                                             **_actor_keywords(update, gain_bound))
            elif record.accepted:
                orthant, fallback = None, None
            K = record.K_next
            if callback is not None:
                callback(record)
    except KeyboardInterrupt:
        history.interrupted = True
    history.wall_time += _time.perf_counter() - started
    return history


def _collect_window(env, K, n_intervals, T, Q, R, restart, iteration, orthant, fallback):
    if restart is not None:
        return _collect_episodes(env, K, n_intervals, T, Q, R, restart(iteration), orthant,
                                 fallback)
    return _collect(env, K, n_intervals, T, Q, R, orthant, fallback)


def fallback_update(B, record: IterationRecord, Q, R, **update_options):
    """The general-mode update the loop falls back to when the state leaves the orthant.

    A frequent-mode certificate holds only on the orthant of its sign pattern (Theorem 2,
    errata E10). When the state leaves it, :func:`learn` applies instead the general-mode
    update (Theorem 1) from the same estimate as the frequent-mode gain; this function computes
    it, so that a study can judge the very gain the loop applied.

    Parameters
    ----------
    B : array_like, shape (n, m)
        Input matrix.
    record : IterationRecord
        The iteration that accepted the frequent-mode gain (its ``K``, ``P_hat`` and ``D``).
    Q, R : array_like
        Cost weights.
    **update_options
        The loop's keywords of :func:`robustlmi.robust_policy_update` (gain bound, solver,
        alpha bound, saturation, gain constraints, solver options): the fallback obeys the same
        constraints and certifies the same (saturated) loop as the gain it replaces.

    Returns
    -------
    PolicyUpdateResult or None
        The update (``success=False`` when it is refused, and the loop then keeps
        ``record.K``), or None when the actor raised on the estimate.

    Examples
    --------
    >>> import control, numpy as np
    >>> from robustlmi.options import UpdateOptions
    >>> from robustlmi.simulate import PlantEnvironment
    >>> A = np.array([[0.0, 1.0], [1.0, -1.0]]); B = np.array([[0.0], [1.0]])
    >>> env = PlantEnvironment(control.ss(A, B, np.eye(2), 0), [3.0, 1.0], rng=0)
    >>> history = learn(env, [[3.0, 2.0]], np.eye(2), np.eye(1), n_iterations=1,
    ...                 n_intervals=8, T=0.2, update_options=UpdateOptions(mode="frequent"))
    >>> fallback_update(B, history.records[0], np.eye(2), np.eye(1)).mode
    'general'
    """
    try:
        return robust_policy_update(B, record.K, record.P_hat, record.D, Q, R, mode="general",
                                    **update_options)
    except RobustLMIError:
        return None


def _general_fallback(B, K, record, Q, R, **update_options):
    """The fallback gain (:func:`fallback_update`), or the evaluated gain ``K`` if refused."""
    result = fallback_update(B, record, Q, R, **update_options)
    return result.K if result is not None and result.success else K


def _collect(env, K, n_intervals, T, Q, R, orthant, fallback):
    """Collect a window; with a frequent-mode gain, watch the orthant interval by interval."""
    if orthant is None:
        return K, env.run(K, n_intervals, T, Q, R), False
    parts: list[IRLData] = []
    gain, left = K, False
    while sum(len(p) for p in parts) < n_intervals:
        part = env.run(gain, 1, T, Q, R)
        outside = bool(part.sign_changed[0]) or bool(
            np.any(sign_pattern(part.x_end[0]) != orthant)
        )
        if not left and outside:
            # Errata E10: the certificate no longer applies; fall back and restart.
            gain, left, parts = fallback, True, []
            continue
        parts.append(part)
    return gain, IRLData.concatenate(parts), left


def _collect_episodes(env, K, n_intervals, T, Q, R, starts, orthant, fallback):
    """One window made of episodes, one per initial state in ``starts``."""
    if not hasattr(env, "reset"):
        raise InvalidInputError("restart needs an environment with a reset(x0) method")
    starts = np.atleast_2d(np.asarray(starts, dtype=float))
    parts, gain, left = [], K, False
    for start in starts:
        env.reset(start)
        if orthant is not None and np.any(sign_pattern(start) != orthant):
            # A frequent-mode certificate says nothing about a start outside its orthant;
            # the window restarts under the fallback gain (one window, one gain).
            gain, left, orthant, parts = fallback, True, None, []
        gain, part, exited = _collect(env, gain, n_intervals, T, Q, R, orthant, fallback)
        if exited:
            left, orthant, parts = True, None, []
        parts.append(part)
    return gain, IRLData.concatenate(parts), left


def _record_mode(method: str, mode: str) -> str:
    """The ``mode`` an iteration records: the update mode for robust RL, else the method."""
    return Mode(mode) if method == Method.ROBUST else Method(method)


def _actor_keywords(update: UpdateOptions, gain_bound) -> dict:
    """The keywords of :func:`robust_policy_update` in force: the options, with the run's bound.

    ``gain_bound`` is the loop's bound (the option's, or the one fixed at the first estimate);
    it is passed as computed, not checked again.
    """
    return {**update.actor_keywords(), "gain_bound": gain_bound}


def _iterate(iteration, env, B, K, Q, R, data, true_A, *, critic_options: CriticOptions,
             update_options: UpdateOptions, data_options: DataOptions, gain_bound,
             orthant_exit):
    """One critic → actor step on the window ``data`` collected under ``K``."""
    method, mode, critic = update_options.method, update_options.mode, critic_options.kind
    max_saturated_share = data_options.max_saturated_share
    now = float(env.time())
    base = dict(iteration=iteration, time=now, K=K.copy(), orthant_exit=orthant_exit,
                critic=critic)
    if method == Method.DIRECT:
        return _direct_iterate(base, B, K, Q, R, data, true_A, confidence=critic_options.confidence,
                               update_options=update_options, gain_bound=gain_bound)
    true_P = None
    if true_A is not None and analysis.is_stabilizing(true_A, B, K):
        true_P = analysis.value_kernel(true_A, B, K, Q, R)
    refused = dict(K_next=K.copy(), accepted=False,
                   **_true_fields(true_A, B, K, None, None, float("nan"), None))
    usable, dropped = data, 0
    saturated_share = float(np.mean(data.saturated)) if len(data) else 0.0
    base["saturated_share"] = saturated_share
    if critic == "on-policy":
        off = ~data.on_policy
        if data_options.drop_saturated and np.any(off):
            dropped = int(np.sum(off))
            usable = data.select(~off)
        if saturated_share > max_saturated_share:
            return IterationRecord(
                **base, **refused, status=Status.SATURATION_SHARE, mode=_record_mode(method, mode),
                n_samples=len(usable), n_dropped_saturated=dropped,
                message=f"{saturated_share:.0%} of the intervals saturated (limit "
                        f"{max_saturated_share:.0%}): the on-policy Bellman data describe "
                        "another closed loop. Use critic='off-policy'.")
    elif not data.has_integrals:
        raise InvalidInputError("critic='off-policy' needs an environment that records "
                                "xx_integral and xu_integral")
    statistics = critic_options.fit_keywords()
    try:
        if critic == "on-policy":
            estimate = fit_value_function(usable.x_start, usable.x_end, usable.cost,
                                          **statistics)
        else:
            estimate = fit_value_function_offpolicy(
                usable.x_start, usable.x_end, usable.xx_integral, usable.xu_integral, K, Q, R,
                B, **statistics)
    except RobustLMIError as exc:
        return IterationRecord(**base, **refused, status=Status.CRITIC_REFUSED, message=str(exc),
                               error_type=type(exc).__name__,
                               n_samples=len(usable), n_dropped_saturated=dropped,
                               mode=_record_mode(method, mode), rank=getattr(exc, "rank", -1),
                               weak_directions=list(getattr(exc, "weak_directions", [])))
    fit = dict(P_hat=estimate.P_hat, D=estimate.D, beta=estimate.beta, margin=estimate.margin,
               rank=estimate.rank, condition_number=estimate.condition_number,
               n_samples=estimate.n_samples, n_dropped_saturated=dropped,
               weak_directions=estimate.weak_directions,
               lack_of_fit_pvalue=estimate.lack_of_fit_pvalue,
               variance_pvalue=estimate.variance_pvalue)
    covered = None if true_P is None else estimate.covers(true_P)
    kept = _true_fields(true_A, B, K, true_P, covered, float("nan"), K)
    if method == "fixed":
        return IterationRecord(**base, K_next=K.copy(), accepted=False, status=Status.FIXED,
                               message="fixed policy: no update", mode=Method.FIXED, **fit, **kept)
    if method == "optimal":
        result = optimal_policy_update(B, estimate.P_hat, R)
        return IterationRecord(**base, K_next=result.K, accepted=True, status=result.status,
                               message=result.message, mode=Method.OPTIMAL, **fit,
                               **_true_fields(true_A, B, K, true_P, covered, float("nan"),
                                              result.K))
    pvalues = {"held-out": estimate.lack_of_fit_pvalue,
               "residual variance": estimate.variance_pvalue}
    min_fit_pvalue = critic_options.min_fit_pvalue
    failed = {name: p for name, p in pvalues.items() if np.isfinite(p) and p < min_fit_pvalue}
    if failed:
        detail = ", ".join(f"{name} p = {p:.3g}" for name, p in failed.items())
        return IterationRecord(
            **base, K_next=K.copy(), accepted=False, status=Status.LACK_OF_FIT, mode=mode, **fit,
            **kept,
            message=f"the data do not fit the Bellman equation ({detail} < {min_fit_pvalue:g}):"
                    " they break the model's assumptions (saturation, nonlinearity, offset), "
                    "so nothing is certified.")
    try:
        result = robust_policy_update(B, K, estimate.P_hat, estimate.D, Q, R, mode=mode,
                                      x=env.state(),
                                      **_actor_keywords(update_options, gain_bound))
    except RobustLMIError as exc:  # e.g. P_hat not positive definite
        return IterationRecord(**base, K_next=K.copy(), accepted=False,
                               status=Status.ACTOR_REFUSED,
                               message=str(exc), mode=mode, error_type=type(exc).__name__,
                               **fit, **kept)
    return IterationRecord(
        **base, K_next=result.K, accepted=result.success, status=result.status,
        message=result.message, decay_rate=result.decay_rate, mode=mode,
        sign_pattern=result.sign_pattern, **fit,
        **_true_fields(true_A, B, K, true_P, covered,
                       result.decay_rate if result.success else float("nan"), result.K),
    )


def _direct_iterate(base, B, K, Q, R, data, true_A, *, confidence, update_options,
                    gain_bound) -> IterationRecord:
    """One identification → direct design step on the window (errata E23): every interval is
    used, saturated or not, since the data equation holds for any input."""
    refused = dict(K_next=K.copy(), accepted=False, mode=Method.DIRECT,
                   **_true_fields(true_A, B, K, None, None, float("nan"), None))
    try:
        estimate = identify_state_matrix(data, B, confidence=confidence)
    except RobustLMIError as exc:
        return IterationRecord(**base, **refused, status=Status.CRITIC_REFUSED, message=str(exc),
                               error_type=type(exc).__name__, n_samples=len(data),
                               rank=getattr(exc, "rank", -1))
    fit = dict(beta=estimate.rho, n_samples=estimate.n_samples,
               condition_number=estimate.condition_number)
    try:
        result = direct_policy_update(B, estimate, Q, R, K=K, gain_bound=gain_bound,
                                      saturation=update_options.saturation,
                                      gain_constraints=update_options.gain_constraints,
                                      solver_options=update_options.solver_options)
    except RobustLMIError as exc:
        return IterationRecord(**base, **refused, status=Status.ACTOR_REFUSED, message=str(exc),
                               error_type=type(exc).__name__, **fit)
    truth = {}
    if true_A is not None:
        eigenvalues = analysis.closed_loop_eigenvalues(true_A, B, result.K)
        residual = (analysis.certificate_residual(true_A, B, result.K, result.lyapunov,
                                                  result.decay_rate)
                    if result.success else None)
        truth = dict(true_eigenvalues=eigenvalues,
                     true_stable=bool(np.max(eigenvalues.real) < 0),
                     box_covered=estimate.covers(true_A), certificate_residual=residual)
    return IterationRecord(
        **base, K_next=result.K, accepted=result.success, status=result.status,
        message=result.message, decay_rate=result.decay_rate, mode=Method.DIRECT,
        lyapunov=result.lyapunov, gain_bound=result.gain_bound, **fit, **truth)


def _true_fields(true_A, B, K, true_P, covered, alpha, K_next):
    if true_A is None or K_next is None:
        return {}
    eigenvalues = analysis.closed_loop_eigenvalues(true_A, B, K_next)
    residual = None
    if true_P is not None and np.isfinite(alpha):
        residual = analysis.certificate_residual(true_A, B, K_next, true_P, alpha)
    return dict(true_eigenvalues=eigenvalues, true_stable=bool(np.max(eigenvalues.real) < 0),
                box_covered=covered, certificate_residual=residual)


def plot_diagnostics(history: LearningHistory, path=None, *, title: str | None = None):
    """Plot why updates were accepted or refused: excitation and the box margin over time.

    Parameters
    ----------
    history : LearningHistory
    path : str or Path, optional
        Where to save a PNG; the figure is returned either way.
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
        Top: the regressor's condition number (log scale; missing where the critic refused).
        Bottom: the margin ``λ_min(P_hat) - beta`` (symmetric log scale; an update needs it
        positive), with accepted updates marked.

    Raises
    ------
    ImportError
        If matplotlib is not installed (``pip install robustlmi[plot]``).

    Examples
    --------
    >>> import control, numpy as np
    >>> from robustlmi.simulate import PlantEnvironment
    >>> env = PlantEnvironment(control.ss([[0.0, 1.0], [1.0, -1.0]], [[0.0], [1.0]],
    ...                                   np.eye(2), 0), [3.0, 0.0], measurement_noise=0.001,
    ...                        rng=0)
    >>> starts = np.array([[3.0, 0.0], [0.0, 3.0], [-2.0, 2.0], [2.0, 2.0]])
    >>> from robustlmi.options import DataOptions
    >>> history = learn(env, [[3.0, 2.0]], np.eye(2), np.eye(1), n_iterations=2,
    ...                 n_intervals=5, T=0.2,
    ...                 data_options=DataOptions(restart=lambda iteration: starts))
    >>> figure = plot_diagnostics(history)
    >>> len(figure.axes)  # condition number on top, margin below
    2
    """
    matplotlib = import_optional("matplotlib", "plot_diagnostics")
    if path is not None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    times = np.array([r.time for r in history.records], dtype=float)
    condition = np.array([r.condition_number for r in history.records], dtype=float)
    margin = np.array([r.margin for r in history.records], dtype=float)
    accepted = np.array([r.accepted for r in history.records], dtype=bool)
    figure, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(8, 5))
    top.semilogy(times, condition, "o-", ms=3)
    top.set_ylabel("condition number")
    top.grid(True, alpha=0.3)
    bottom.plot(times, margin, "o-", ms=3, label="λ_min(P_hat) − β")
    bottom.plot(times[accepted], margin[accepted], "g^", ms=8, label="accepted update")
    bottom.axhline(0.0, color="k", lw=0.8)
    bottom.set_yscale("symlog", linthresh=1e-3)
    bottom.set_ylabel("margin")
    bottom.set_xlabel("time")
    bottom.legend(loc="best")
    bottom.grid(True, alpha=0.3)
    figure.suptitle(title or f"{history.method} RL: excitation and certificate margin")
    figure.tight_layout()
    if path is not None:
        figure.savefig(path, dpi=110)
    return figure
