"""Scenarios and controllers of the paper's glucose study (Section 3), driven by the core loop.

A *run* is one scenario (fasting or a day with meals), one uncertainty case of Table 3 and one
controller:

* ``"robust"`` — robust RL, general mode (Theorem 1), :func:`robustlmi.learning.learn`;
* ``"robust-frequent"`` — robust RL, frequent mode (Theorem 2); the core loop watches the
  orthant interval by interval and falls back to the general-mode gain when the state leaves
  it (DESIGN erratum 10);
* ``"optimal"`` — the optimal-RL baseline of Vrabie et al., ``K = R^{-1} B^T P_hat``;
* ``"fixed"`` — the initial policy ``K0`` throughout.

Defaults (the paper gives none of them): interval ``T = 1`` min, ``N = 10`` intervals per
update (one update every 10 min), confidence 0.95 per coefficient, ``Q = I``, ``R = 1``, the
core's default gain bound. ``drop_saturated`` defaults to True for the robust controllers (so a
certificate is never computed from intervals in which the input saturated, DESIGN pitfalls) and
to False for the optimal-RL baseline, which as published has no notion of saturation.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from ..exceptions import InvalidInputError
from .glucose import (
    DEFAULT_MEALS,
    K0_STABILISING,
    GlucoseDivergenceError,
    GlucoseEnvironment,
    GlucoseParameters,
    glucose_metrics,
    meal_schedule,
    uncertainty_case,
)

__all__ = [
    "Scenario",
    "FASTING",
    "MEAL_DAY",
    "SCENARIOS",
    "get_scenario",
    "ControllerSettings",
    "CONTROLLERS",
    "GlucoseRun",
    "simulate",
    "postprandial_peaks",
]

CONTROLLERS = ("robust", "robust-frequent", "optimal", "fixed")


@dataclass(frozen=True)
class Scenario:
    """A simulation scenario.

    Parameters
    ----------
    name : str
    hours : float
        Length of the run.
    initial_bg_mg_dl : float
        Plasma glucose at ``t = 0`` (the paper: 290 mg/dL "for both scenario").
    meals : tuple of (time_min, grams)
        Carbohydrate intake; time from the start of the run.
    meal_duration_min : float
        Each meal is eaten at a constant rate over this time.
    clock_start_h : float
        Wall-clock hour at ``t = 0`` (for plot labels only).
    """

    name: str
    hours: float
    initial_bg_mg_dl: float = 290.0
    meals: tuple[tuple[float, float], ...] = ()
    meal_duration_min: float = 15.0
    clock_start_h: float = 6.0

    @property
    def minutes(self) -> float:
        """Length of the run in minutes."""
        return 60.0 * self.hours


#: Section 3.1: 290 → 90 mg/dL, 4 hours, no meal.
FASTING = Scenario("fasting", 4.0)
#: Section 3.2: 24 hours from 06:00 with the three meals of :data:`DEFAULT_MEALS`.
MEAL_DAY = Scenario("meals", 24.0, meals=DEFAULT_MEALS)
SCENARIOS = {"fasting": FASTING, "meals": MEAL_DAY}


def get_scenario(
    name: str | Scenario,
    *,
    hours: float | None = None,
    meals: Sequence[tuple[float, float]] | None = None,
    initial_bg_mg_dl: float | None = None,
) -> Scenario:
    """The named scenario (``"fasting"`` or ``"meals"``), optionally modified.

    Raises
    ------
    ValueError
        For an unknown name or a non-positive ``hours``.
    """
    if isinstance(name, Scenario):
        base = name
    else:
        try:
            base = SCENARIOS[name]
        except KeyError:
            raise InvalidInputError(
                f"scenario must be one of {sorted(SCENARIOS)}, got {name!r}"
            ) from None
    changes: dict = {}
    if hours is not None:
        if not (hours > 0 and math.isfinite(hours)):
            raise InvalidInputError(f"hours must be positive, got {hours!r}")
        changes["hours"] = float(hours)
    if meals is not None:
        changes["meals"] = tuple((m.time_min, m.carbs_g) for m in meal_schedule(meals))
    if initial_bg_mg_dl is not None:
        changes["initial_bg_mg_dl"] = float(initial_bg_mg_dl)
    return replace(base, **changes) if changes else base


@dataclass(frozen=True)
class ControllerSettings:
    """Learning parameters of the glucose controllers (documented defaults).

    Parameters
    ----------
    T : float, default 1.0
        Interval length of the integral-RL Bellman equation, min.
    n_intervals : int, default 10
        Intervals per policy update (an update every ``n_intervals * T`` min).
    confidence : float, default 0.95
        Confidence level of the critic's intervals.
    joint : bool, default False
        Bonferroni (joint) box instead of the paper's per-coefficient intervals.
    Q : tuple, default identity
        State weight of ``x = [g (mg/dL), chi (1/min)]``.
    R : float, default 1.0
        Input weight of ``u`` (µIU/mL).
    gain_bound : float or None
        Bound on ``||K||_2``; None uses the core default.
    drop_saturated : bool or None
        None: True for the robust controllers, False for optimal RL (see module notes).
    alpha_bound : str, default "paper"
        The core's ``alpha dP`` bound option.
    solver : str or None
        Backend of the LMI.
    """

    T: float = 1.0
    n_intervals: int = 10
    confidence: float = 0.95
    joint: bool = False
    Q: tuple[tuple[float, float], tuple[float, float]] = ((1.0, 0.0), (0.0, 1.0))
    R: float = 1.0
    gain_bound: float | None = None
    drop_saturated: bool | None = None
    alpha_bound: str = "paper"
    solver: str | None = None

    def __post_init__(self) -> None:
        if not (self.T > 0 and math.isfinite(self.T)):
            raise InvalidInputError(f"T must be positive, got {self.T!r}")
        if int(self.n_intervals) < 4:
            raise InvalidInputError("n_intervals must be at least 4 (three unknowns plus one)")
        if not 0 < self.confidence < 1:
            raise InvalidInputError(f"confidence must lie in (0, 1), got {self.confidence!r}")
        if not self.R > 0:
            raise InvalidInputError("R must be positive")

    def drop_for(self, controller: str) -> bool:
        """The ``drop_saturated`` value used for ``controller``."""
        if self.drop_saturated is not None:
            return bool(self.drop_saturated)
        return controller != "optimal"


@dataclass
class GlucoseRun:
    """The outcome of :func:`simulate`.

    Attributes
    ----------
    scenario, case, controller, seed : as passed
    trajectory : dict of ndarray
        ``t, bg_mg_dl, g_measured, chi, u, K1, K2`` sampled at every noise step.
    records : list of robustlmi.learning.IterationRecord
        One per attempted update (empty for ``"fixed"``).
    metrics : dict
        :func:`robustlmi.models.glucose.glucose_metrics` plus the learning counts.
    wall_time : float
        Seconds.
    diverged_at : float or None
        Time at which the loop left the model's range.
    """

    scenario: Scenario
    case: int
    controller: str
    seed: int | None
    settings: ControllerSettings
    trajectory: dict
    records: list = field(default_factory=list)
    metrics: dict = field(default_factory=dict)
    wall_time: float = 0.0
    diverged_at: float | None = None
    K0: np.ndarray = field(default_factory=lambda: K0_STABILISING.copy())

    @property
    def accepted(self) -> list:
        """The accepted update records."""
        return [r for r in self.records if r.accepted]

    def gain_history(self) -> tuple[np.ndarray, np.ndarray]:
        """Times (min) and gains ``(k, 2)`` in force from each time on, starting with ``K0``."""
        t = [0.0] + [float(r.time) for r in self.accepted]
        K = [np.asarray(self.K0, dtype=float).ravel()]
        K += [np.asarray(r.K_next, dtype=float).ravel() for r in self.accepted]
        return np.asarray(t), np.vstack(K)

    def summary(self) -> dict:
        """JSON-serialisable summary: the run's identity, settings and metrics."""
        s = self.settings
        return {
            "scenario": self.scenario.name,
            "hours": self.scenario.hours,
            "case": self.case,
            "controller": self.controller,
            "seed": self.seed,
            "settings": {
                "T_min": s.T,
                "n_intervals": s.n_intervals,
                "confidence": s.confidence,
                "joint": s.joint,
                "Q": [list(r) for r in s.Q],
                "R": s.R,
                "gain_bound": s.gain_bound,
                "drop_saturated": s.drop_for(self.controller),
                "alpha_bound": s.alpha_bound,
            },
            "wall_time_s": self.wall_time,
            **self.metrics,
        }


def postprandial_peaks(
    t: np.ndarray, bg: np.ndarray, meals: Sequence[tuple[float, float]], window_min: float = 180.0
) -> list[float]:
    """Peak BG (mg/dL) within ``window_min`` after the start of each meal."""
    t = np.asarray(t, dtype=float)
    bg = np.asarray(bg, dtype=float)
    out = []
    for start, _grams in meals:
        sel = (t >= start) & (t <= start + window_min)
        out.append(float(bg[sel].max()) if sel.any() else float("nan"))
    return out


def _status_counts(records) -> dict:
    counts: dict[str, int] = {}
    for r in records:
        counts[r.status] = counts.get(r.status, 0) + 1
    return counts


def simulate(
    scenario: str | Scenario = "fasting",
    case: int = 1,
    controller: str = "robust",
    *,
    seed: int | None = 0,
    settings: ControllerSettings | None = None,
    params: GlucoseParameters | None = None,
    K0: np.ndarray = K0_STABILISING,
    progress: bool = False,
) -> GlucoseRun:
    """Run one scenario with one controller in one uncertainty case.

    Parameters
    ----------
    scenario : {"fasting", "meals"} or Scenario
    case : int
        Uncertainty case 1–4 (Table 3).
    controller : {"robust", "robust-frequent", "optimal", "fixed"}
    seed : int or None
        Seed of the noise (the same seed gives the same noise to every controller).
    settings : ControllerSettings, optional
    params : GlucoseParameters, optional
    K0 : ndarray, shape (1, 2)
        Initial gain (``u = -K0 x``); default :data:`~robustlmi.models.glucose.K0_STABILISING`.
    progress : bool
        Show a tqdm progress bar over the updates.

    Returns
    -------
    GlucoseRun

    Raises
    ------
    ValueError
        For an unknown controller, case or scenario.

    Notes
    -----
    The run is ``floor(minutes / (N T))`` learning iterations of :func:`robustlmi.learning.learn`
    followed, if the length is not a multiple of ``N T``, by the remaining time under the last
    gain. A divergence of the loop (``chi`` or ``|g|`` beyond the environment's limits) ends the
    run; the metrics then have ``stable = False`` and ``diverged = True``.
    """
    from robustlmi.learning import learn

    if controller not in CONTROLLERS:
        raise InvalidInputError(f"controller must be one of {CONTROLLERS}, got {controller!r}")
    sc = get_scenario(scenario)
    cs = uncertainty_case(case)
    st = settings if settings is not None else ControllerSettings()
    params = params if params is not None else GlucoseParameters()
    env = GlucoseEnvironment(
        params,
        cs,
        sc.meals,
        initial_bg_mg_dl=sc.initial_bg_mg_dl,
        seed=seed,
        meal_duration_min=sc.meal_duration_min,
    )
    Q = np.asarray(st.Q, dtype=float)
    R = np.array([[st.R]])
    K0 = np.asarray(K0, dtype=float).reshape(1, 2)
    window = st.n_intervals * st.T
    n_iter = int(math.floor(sc.minutes / window + 1e-9))
    records: list = []
    started = _time.perf_counter()
    K_now = K0
    try:
        if controller == "fixed" or n_iter == 0:
            env.run(K0, max(1, int(round(sc.minutes / st.T))), st.T, Q, R)
        else:
            method = "optimal" if controller == "optimal" else "robust"
            mode = "frequent" if controller == "robust-frequent" else "general"
            history = learn(
                env,
                K0,
                Q,
                R,
                n_iterations=n_iter,
                n_intervals=st.n_intervals,
                T=st.T,
                method=method,
                mode=mode,
                confidence=st.confidence,
                joint=st.joint,
                gain_bound=st.gain_bound,
                solver=st.solver,
                alpha_bound=st.alpha_bound,
                drop_saturated=st.drop_for(controller),
                progress=progress,
                callback=records.append,
            )
            K_now = history.K
            rest = sc.minutes - env.time()
            if rest > 1e-9 and env.diverged_at is None:
                n_rest = max(1, int(round(rest / st.T)))
                env.run(K_now, n_rest, rest / n_rest, Q, R)
    except GlucoseDivergenceError:
        pass
    wall = _time.perf_counter() - started
    traj = env.finish().arrays()
    accepted = [r for r in records if r.accepted]
    first_meal = sc.meals[0][0] if sc.meals else None
    metrics = glucose_metrics(
        traj,
        target_mg_dl=params.target_mg_dl,
        insulin_integral=env.insulin_integral,
        peak_insulin=env.peak_u,
        first_meal_min=first_meal,
        diverged=env.diverged_at is not None,
        gains=[r.K_next for r in accepted],
    )
    certs = [
        {
            "time_min": float(r.time),
            "decay_rate": float(r.decay_rate),
            "status": r.status,
            "mode": r.mode,
        }
        for r in accepted
    ]
    metrics.update(
        {
            "initial_gain": K0.tolist(),
            "final_gain": (accepted[-1].K_next if accepted else K0).tolist(),
            "gain_times_min": [float(r.time) for r in accepted],
            "n_updates_attempted": len(records),
            "n_updates_accepted": len(accepted),
            "update_status_counts": _status_counts(records),
            "certificates": certs,
            "n_orthant_exits": int(sum(bool(r.orthant_exit) for r in records)),
            "n_intervals_dropped_saturated": int(sum(r.n_dropped_saturated for r in records)),
            "diverged_at_min": env.diverged_at,
            "postprandial_peaks_mg_dl": postprandial_peaks(traj["t"], traj["bg_mg_dl"], sc.meals),
        }
    )
    return GlucoseRun(
        scenario=sc,
        case=cs.number,
        controller=controller,
        seed=seed,
        settings=st,
        trajectory=traj,
        records=records,
        metrics=metrics,
        wall_time=wall,
        diverged_at=env.diverged_at,
        K0=K0,
    )
