"""Scenarios and controllers of the paper's glucose study (Section 3), driven by the core loop.

A *run* is one scenario (fasting or a day with meals), one uncertainty case of Table 3 and one
controller:

* ``"robust"`` — robust RL, general mode (Theorem 1), :func:`robustlmi.learning.learn`;
* ``"robust-frequent"`` — robust RL, frequent mode (Theorem 2); the core loop watches the
  orthant interval by interval and falls back to the general-mode gain when the state leaves
  it (errata E10);
* ``"robust-vertex"`` — robust RL, vertex mode: the exact Lyapunov decrease at every vertex of
  the critic's box (:class:`robustlmi.lmi.VertexLMI`, this library's extension);
* ``"robust-entrywise"`` — robust RL, entrywise mode: the decrease made robust over the box with
  one multiplier per uncertain entry (:class:`robustlmi.lmi.EntrywiseLMI`, errata E22);
* ``"direct"`` — the direct data-driven design (errata E23): each window identifies ``A``
  with a confidence ball (:func:`robustlmi.identification.identify_state_matrix`) and
  synthesises the gain with a free Lyapunov matrix over the ball
  (:func:`robustlmi.direct.direct_policy_update`), ``learn(..., method="direct")``. It takes
  the same windows, confidence and saturation certificate as the robust controllers, uses
  every interval (the data equation holds for any input, saturated or probed), and imposes no
  sign constraints (linear constraints on ``K = Y X^-1`` are not linear in the design's
  variables, so the design refuses them);
* ``"optimal"`` — the optimal-RL baseline of Vrabie et al., ``K = R^{-1} B^T P_hat``;
* ``"fixed"`` — the initial policy ``K0`` throughout.

Defaults (the paper gives none of them): interval ``T = 1`` min, ``N = 10`` intervals per
update (one update every 10 min), confidence 0.95 per coefficient, ``Q = I``, ``R = 1``, the
core's default gain bound, the paper's on-policy critic. ``drop_saturated`` defaults to True for
the robust controllers (so a certificate is never computed from intervals in which the input
saturated, errata E15) and to False for the optimal-RL baseline, which as published has no
notion of saturation. The robust controllers also certify the saturated loop
(``saturation=(0, inf)``, since ``u = i - i_b >= 0``) and impose the physiological signs
``K1 <= 0``, ``K2 >= 0`` (:data:`SIGN_CONSTRAINTS`) by default.

The off-policy critic, probing, the data buffer, the model checks and an operating point are
options of :class:`ControllerSettings`. :func:`gain_outcome` simulates the true closed-loop
outcome of an accepted gain over the next hours; ``simulate(..., outcome_hours=4)`` does it for
every accepted gain (``examples/glucose_learning_study.py``, ``docs/glucose.md`` §5).
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Sequence
from dataclasses import dataclass, field, fields, replace

import numpy as np

from robustlmi.enums import Critic, Method, Mode
from robustlmi.exceptions import InputTypeError, InvalidInputError
from robustlmi.lmi import GainConstraints
from robustlmi.models.glucose import (
    DEFAULT_MEALS,
    HYPO_MG_DL,
    K0_STABILISING,
    GlucoseDivergenceError,
    GlucoseEnvironment,
    GlucoseParameters,
    glucose_metrics,
    linearized_A,
    meal_schedule,
    sample_hold_weights,
    uncertainty_case,
)
from robustlmi.options import (
    OPTION_CLASSES,
    CriticOptions,
    DataOptions,
    UpdateOptions,
    options_from_keywords,
)
from robustlmi.probing import PRBS, SumOfSinusoids

__all__ = [
    "Scenario",
    "FASTING",
    "MEAL_DAY",
    "SCENARIOS",
    "get_scenario",
    "ControllerSettings",
    "CONTROLLERS",
    "ROBUST_MODES",
    "PROBING_KINDS",
    "SIGN_CONSTRAINTS",
    "gain_outcome",
    "distance_to_instability",
    "direct_window_check",
    "WindowRecorder",
    "GlucoseRun",
    "simulate",
    "postprandial_peaks",
]

CONTROLLERS = ("robust", "robust-frequent", "robust-vertex", "robust-entrywise", "direct",
               "optimal", "fixed")

#: Robust update mode of each robust controller.
ROBUST_MODES = {"robust": "general", "robust-frequent": "frequent", "robust-vertex": "vertex",
                "robust-entrywise": "entrywise"}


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

    Parameters
    ----------
    name : {"fasting", "meals"} or Scenario
        A key of :data:`SCENARIOS` (:data:`FASTING`, Section 3.1; :data:`MEAL_DAY`,
        Section 3.2), or a scenario to modify.
    hours : float, optional
        New length of the run, hours (positive).
    meals : sequence of (float, float), optional
        New meals, ``(time_min, grams)`` from the start of the run, normalised and sorted by
        :func:`~robustlmi.models.glucose.meal_schedule`.
    initial_bg_mg_dl : float, optional
        New plasma glucose at ``t = 0``, mg/dL.

    Returns
    -------
    Scenario
        The scenario itself when nothing is changed, else a copy with the changes.

    Raises
    ------
    robustlmi.exceptions.InvalidInputError
        For an unknown name, a non-positive or non-finite ``hours``, or an invalid meal (a
        ``ValueError``).

    Examples
    --------
    >>> get_scenario("fasting") is FASTING
    True
    >>> short = get_scenario("meals", hours=2, meals=[(30, 40)])
    >>> short.hours, short.meals, short.initial_bg_mg_dl
    (2.0, ((30.0, 40.0),), 290.0)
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


#: The probing signals :class:`ControllerSettings` knows.
PROBING_KINDS = ("none", "sines", "prbs")

#: Physiological sign constraints of the glucose gain in the ``u = -K x`` convention
#: (``x = [g, chi]``): ``K1 <= 0`` (insulin rises with glucose) and ``K2 >= 0`` (insulin falls as
#: insulin action builds up). Domain knowledge, not a repair of a broken certificate.
SIGN_CONSTRAINTS = GainConstraints(lower=[[-np.inf, 0.0]], upper=[[0.0, np.inf]])


@dataclass(frozen=True)
class ControllerSettings:
    """Learning parameters of the glucose controllers (documented defaults).

    The options of the core's learning loop are held as its option objects
    (:mod:`robustlmi.options`); the fields beside them are the glucose study's own. The update
    rule, the update mode, the saturation certificate, the sign constraints and whether
    saturated intervals are dropped depend on the controller, so the option objects must leave
    them at their defaults: :meth:`learn_options` sets them per controller.

    Parameters
    ----------
    T : float, default 1.0
        Interval length of the integral-RL Bellman equation, min.
    n_intervals : int, default 10
        Intervals per policy update (an update every ``n_intervals * T`` min).
    Q : tuple, default identity
        State weight of ``x = [g (mg/dL), chi (1/min)]`` (the paper's units, whatever
        ``chi_scale``).
    R : float, default 1.0
        Input weight of ``u`` (µIU/mL).
    critic_options : robustlmi.options.CriticOptions, default ``CriticOptions.paper()``
        The critic (on- or off-policy, errata E15), its confidence box and its model checks
        (holdout, noise variance, minimum p-value, maximum condition number; defaults off).
        The default is the paper's least-squares box, which the reproduction reproduces;
        ``CriticOptions()`` is the library's default critic (errata E20).
    update_options : robustlmi.options.UpdateOptions, default ``UpdateOptions()``
        The LMI options: ``gain_bound`` (in the controller's units; None uses the core
        default), ``solver``, ``alpha_bound``, ``solver_options``. Its ``method``, ``mode``,
        ``saturation`` and ``gain_constraints`` are the controller's (see above).
    data_options : robustlmi.options.DataOptions, default ``DataOptions()``
        The data buffer (``accumulate``, ``max_buffer``) and ``max_saturated_share``. Its
        ``drop_saturated`` is set by the field of that name below; ``restart`` must be None
        (one continuing day) and ``progress`` is an argument of :func:`simulate`.
    drop_saturated : bool or None
        On-policy critic only. None: True for the robust controllers, False for optimal RL
        (see module notes).
    saturation_certificate : bool or None
        Robust controllers: certify the gain for the saturated loop ``u = max(0, -K x)``
        (``saturation=(0, inf)`` of :func:`robustlmi.robust_policy_update`; with an operating
        point, ``(-u_op, inf)``). None (default): on.
    sign_constraints : bool or None
        Robust controllers: impose :data:`SIGN_CONSTRAINTS` (``K1 <= 0``, ``K2 >= 0``). None
        (default): on.
    probing : {"none", "sines", "prbs"}, default "none"
        Probing signal added before the saturation, ``u = max(0, -K x + p(t))``: a sum of
        sinusoids (:class:`robustlmi.probing.SumOfSinusoids`) or a PRBS
        (:class:`robustlmi.probing.PRBS`). Needs the off-policy critic.
    probing_amplitude : float, default 2.0
        Hard bound on ``|p(t)|``, µIU/mL.
    probing_frequencies : tuple of float
        Angular frequencies of the sinusoids, rad/min (periods from 4 min to 2 h).
    probing_hold_min : float, default 5.0
        Switching period of the PRBS, min.
    operating_point : (g_op, chi_op, u_op) or None
        Regulate the deviation from this operating point (mg/dL from target, 1/min,
        µIU/mL): the controller's state is ``[g_meas - g_op, chi - chi_op]`` and its input
        ``u - u_op`` (see :class:`~robustlmi.models.glucose.GlucoseEnvironment`). None: the
        target, which is the model's only equilibrium with ``u = 0``.
    chi_scale : float, default 1.0
        Unit of ``chi`` in the controller's state (``chi_scale * chi``); the weights are
        converted so that the cost is the same. Changes only the conservatism of the box
        test and of Theorem 1's bounds (see ``docs/glucose.md``).

    Examples
    --------
    >>> from robustlmi.options import CriticOptions
    >>> settings = ControllerSettings(critic_options=CriticOptions(kind="off-policy"),
    ...                               probing="sines")
    >>> settings.with_options(holdout=0.3, accumulate=True).critic_options.holdout
    0.3
    """

    T: float = 1.0
    n_intervals: int = 10
    Q: tuple[tuple[float, float], tuple[float, float]] = ((1.0, 0.0), (0.0, 1.0))
    R: float = 1.0
    critic_options: CriticOptions = field(default_factory=CriticOptions.paper)
    update_options: UpdateOptions = field(default_factory=UpdateOptions)
    data_options: DataOptions = field(default_factory=DataOptions)
    drop_saturated: bool | None = None
    saturation_certificate: bool | None = None
    sign_constraints: bool | None = None
    probing: str = "none"
    probing_amplitude: float = 2.0
    probing_frequencies: tuple[float, ...] = (0.05, 0.13, 0.31, 0.7, 1.7)
    probing_hold_min: float = 5.0
    operating_point: tuple[float, float, float] | None = None
    chi_scale: float = 1.0

    def __post_init__(self) -> None:
        if not (self.T > 0 and math.isfinite(self.T)):
            raise InvalidInputError(f"T must be positive, got {self.T!r}")
        if int(self.n_intervals) < 4:
            raise InvalidInputError("n_intervals must be at least 4 (three unknowns plus one)")
        if not self.R > 0:
            raise InvalidInputError("R must be positive")
        for name, cls in OPTION_CLASSES.items():
            if not isinstance(getattr(self, name), cls):
                raise InputTypeError(f"ControllerSettings.{name} must be a {cls.__name__}, "
                                     f"got {type(getattr(self, name)).__name__}")
        defaults = UpdateOptions()
        for name in _CONTROLLER_DECIDES:
            value, default = getattr(self.update_options, name), getattr(defaults, name)
            if value is not default and (default is None or value != default):
                raise InvalidInputError(
                    f"ControllerSettings.update_options.{name} is set by the controller; "
                    "leave it at its default")
        data = self.data_options
        if data.restart is not None or data.progress or not data.drop_saturated:
            raise InvalidInputError(
                "ControllerSettings.data_options: restart must be None, progress False (an "
                "argument of simulate) and drop_saturated True (use "
                "ControllerSettings.drop_saturated, which depends on the controller)")
        if self.probing not in PROBING_KINDS:
            raise InvalidInputError(
                f"probing must be one of {PROBING_KINDS}, got {self.probing!r}"
            )
        if self.probing != "none" and self.critic_options.kind != Critic.OFF_POLICY:
            raise InvalidInputError(
                "probing needs critic='off-policy': probed intervals do not satisfy the "
                "on-policy Bellman equation"
            )
        if not (math.isfinite(self.probing_amplitude) and self.probing_amplitude >= 0):
            raise InvalidInputError("probing_amplitude must be finite and >= 0")
        if not (self.probing_hold_min > 0 and math.isfinite(self.probing_hold_min)):
            raise InvalidInputError("probing_hold_min must be positive")
        if not (self.chi_scale > 0 and math.isfinite(self.chi_scale)):
            raise InvalidInputError("chi_scale must be positive")
        if self.operating_point is not None and len(self.operating_point) != 3:
            raise InvalidInputError("operating_point must be (g_op, chi_op, u_op)")

    def with_options(self, **changes) -> ControllerSettings:
        """These settings with some fields, or some fields of their option objects, changed.

        Parameters
        ----------
        **changes
            Fields of :class:`ControllerSettings` (``probing=``, ``drop_saturated=``, ...) or
            flat option names of :data:`robustlmi.options.FLAT_KEYWORDS` (``critic=``,
            ``holdout=``, ``accumulate=``, ...), which go into the option object that holds
            them. A name that is both (``drop_saturated``) is the field of the settings.

        Returns
        -------
        ControllerSettings
            A new object, validated once with all the changes.

        Raises
        ------
        TypeError
            For a name that is neither.
        InvalidInputError
            For a value out of range, or settings the glucose study does not support.

        Examples
        --------
        >>> ControllerSettings().with_options(confidence=0.9, R=2.0).critic_options.confidence
        0.9
        """
        own = {name: value for name, value in changes.items() if name in _OWN_FIELDS}
        flat = {name: value for name, value in changes.items() if name not in _OWN_FIELDS}
        options = {name: own.pop(name, getattr(self, name)) for name in OPTION_CLASSES}
        if flat:
            options = options_from_keywords(flat, **options)
        return replace(self, **own, **options)

    def drop_for(self, controller: str) -> bool:
        """The ``drop_saturated`` value used for ``controller``."""
        if self.drop_saturated is not None:
            return bool(self.drop_saturated)
        return controller != "optimal"

    def saturation_for(self, controller: str) -> bool:
        """Whether the saturation certificate is imposed for ``controller`` (the robust
        controllers and the direct design)."""
        if not (controller.startswith("robust") or controller == "direct"):
            return False
        return True if self.saturation_certificate is None else bool(self.saturation_certificate)

    def signs_for(self, controller: str) -> bool:
        """Whether the sign constraints are imposed for ``controller`` (never for the direct
        design, which cannot impose linear constraints on ``K = Y X^-1``, errata E23)."""
        if not controller.startswith("robust"):
            return False
        return True if self.sign_constraints is None else bool(self.sign_constraints)

    def learn_options(self, controller: str, input_limits, *, progress: bool = False) -> dict:
        """Keyword arguments of :func:`robustlmi.learning.learn` set by these settings.

        Parameters
        ----------
        controller : str
            One of :data:`CONTROLLERS` (or another robust controller name such as the
            simglucose bridge's); decides the update rule (``"optimal"``: optimal RL, else
            robust RL), the update mode (:data:`ROBUST_MODES`, else general),
            ``drop_saturated``, the saturation certificate and the sign constraints.
        input_limits : tuple
            The environment's ``(lower, upper)`` input limits, used as ``saturation=`` when
            the saturation certificate is on.
        progress : bool, optional
            Show the core loop's progress bar.

        Returns
        -------
        dict
            ``n_intervals, T`` and the option objects ``critic_options``, ``update_options``
            and ``data_options`` for ``controller``.

        Examples
        --------
        >>> options = ControllerSettings().learn_options("robust-frequent", (0.0, float("inf")))
        >>> options["update_options"].mode, options["data_options"].drop_saturated
        (<Mode.FREQUENT: 'frequent'>, True)
        """
        update = replace(
            self.update_options,
            method={"optimal": Method.OPTIMAL, "direct": Method.DIRECT}.get(controller,
                                                                            Method.ROBUST),
            mode=ROBUST_MODES.get(controller, Mode.GENERAL),
            saturation=input_limits if self.saturation_for(controller) else None,
            gain_constraints=SIGN_CONSTRAINTS if self.signs_for(controller) else None,
        )
        data = replace(self.data_options, drop_saturated=self.drop_for(controller),
                       progress=bool(progress))
        return dict(n_intervals=self.n_intervals, T=self.T, critic_options=self.critic_options,
                    update_options=update, data_options=data)

    @property
    def scaling(self) -> np.ndarray:
        """``S = diag(1, chi_scale)``: the controller's state is ``S x``, its gain ``K S^-1``."""
        return np.diag([1.0, float(self.chi_scale)])

    def probing_signal(self, seed: int | None):
        """The probing signal of these settings (None for ``probing="none"``).

        Parameters
        ----------
        seed : int or None
            Seed of the random phases (sinusoids) or of the sequence (PRBS).

        Returns
        -------
        robustlmi.probing.ProbingSignal or None
        """
        if self.probing == "none":
            return None
        if self.probing == "sines":
            return SumOfSinusoids(self.probing_amplitude, list(self.probing_frequencies),
                                  seed=seed)
        return PRBS(self.probing_amplitude, hold=self.probing_hold_min, seed=seed)

    def as_dict(self, controller: str) -> dict:
        """The settings in force for ``controller``, as a JSON-serialisable dict."""
        return {
            "T_min": self.T,
            "n_intervals": self.n_intervals,
            "confidence": self.critic_options.confidence,
            "joint": self.critic_options.joint,
            "Q": [list(r) for r in self.Q],
            "R": self.R,
            "gain_bound": self.update_options.gain_bound,
            "drop_saturated": self.drop_for(controller),
            "alpha_bound": self.update_options.alpha_bound,
            "critic": str(self.critic_options.kind),
            "saturation_certificate": self.saturation_for(controller),
            "sign_constraints": self.signs_for(controller),
            "probing": self.probing,
            "probing_amplitude": self.probing_amplitude if self.probing != "none" else 0.0,
            "accumulate": self.data_options.accumulate,
            "max_buffer": self.data_options.max_buffer,
            "holdout": self.critic_options.holdout,
            "noise_variance": self.critic_options.noise_variance,
            "min_fit_pvalue": self.critic_options.min_fit_pvalue,
            "max_condition": self.critic_options.max_condition,
            "max_saturated_share": self.data_options.max_saturated_share,
            "operating_point": list(self.operating_point) if self.operating_point else None,
            "chi_scale": self.chi_scale,
        }


#: The fields of :class:`ControllerSettings` itself (not of its option objects).
_OWN_FIELDS = frozenset(item.name for item in fields(ControllerSettings))

#: The fields of :class:`~robustlmi.options.UpdateOptions` that the controller sets.
_CONTROLLER_DECIDES = ("method", "mode", "saturation", "gain_constraints")


@dataclass
class GlucoseRun:
    """The outcome of :func:`simulate`.

    Attributes
    ----------
    scenario, case, controller, seed : as passed
    trajectory : dict of ndarray
        ``t, bg_mg_dl, g_measured, chi, u, K1, K2, probe`` sampled at every noise step (``K2``
        in the paper's units).
    records : list of robustlmi.learning.IterationRecord
        One per attempted update (empty for ``"fixed"``). Their gains are in the controller's
        units (``K S^-1``, see :attr:`ControllerSettings.scaling`).
    metrics : dict
        :func:`robustlmi.models.glucose.glucose_metrics` plus the learning counts.
    wall_time : float
        Seconds (learning run only; the outcome checks are timed separately).
    diverged_at : float or None
        Time at which the loop left the model's range.
    history : robustlmi.learning.LearningHistory or None
        The core loop's history (for :func:`robustlmi.learning.plot_diagnostics`).
    outcomes : list of dict
        With ``outcome_hours``: one :func:`gain_outcome` per accepted gain (``source``
        ``"accepted"``) and per general-mode fallback gain a frequent-mode orthant exit put in
        force (``"orthant fallback"``, checked from the end of its window).
    params : GlucoseParameters
        The model parameters of the run.
    direct_checks : list of dict
        ``"direct"`` controller: one :func:`direct_window_check` per attempted update (the
        identified ball against the open loop's premise, and every accepted certificate on
        the model's linearisation at the operating point). Empty for the other controllers
        and with ``accumulate=True`` (the window is then the buffer, not the last run).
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
    history: object | None = None
    outcomes: list = field(default_factory=list)
    params: GlucoseParameters = field(default_factory=GlucoseParameters)
    direct_checks: list = field(default_factory=list)

    @property
    def accepted(self) -> list:
        """The accepted update records."""
        return [r for r in self.records if r.accepted]

    def gain_history(self) -> tuple[np.ndarray, np.ndarray]:
        """Times (min) and gains ``(k, 2)`` in force from each time on, starting with ``K0``.

        The gains are in the paper's units (``chi`` in 1/min).
        """
        S = self.settings.scaling
        t = [0.0] + [float(r.time) for r in self.accepted]
        K = [np.asarray(self.K0, dtype=float).ravel()]
        K += [(np.asarray(r.K_next, dtype=float) @ S).ravel() for r in self.accepted]
        return np.asarray(t), np.vstack(K)

    def summary(self) -> dict:
        """JSON-serialisable summary: the run's identity, settings and metrics."""
        return {
            "scenario": self.scenario.name,
            "hours": self.scenario.hours,
            "case": self.case,
            "controller": self.controller,
            "seed": self.seed,
            "insulin_action": self.params.insulin_action,
            "settings": self.settings.as_dict(self.controller),
            "wall_time_s": self.wall_time,
            **self.metrics,
        }


def postprandial_peaks(
    t: np.ndarray, bg: np.ndarray, meals: Sequence[tuple[float, float]], window_min: float = 180.0
) -> list[float]:
    """Peak BG (mg/dL) within ``window_min`` after the start of each meal.

    Parameters
    ----------
    t : array_like
        Sample times, min.
    bg : array_like
        Plasma glucose at those times, mg/dL.
    meals : sequence of (float, float)
        ``(time_min, grams)`` of each meal; only the start times are used.
    window_min : float, default 180.0
        Length of the window after each meal start, min (both ends included).

    Returns
    -------
    list of float
        One peak per meal, in the order of ``meals``; ``nan`` for a meal whose window holds
        no sample.

    Examples
    --------
    >>> t = [0.0, 30.0, 60.0, 90.0, 200.0]
    >>> bg = [100.0, 150.0, 170.0, 120.0, 300.0]
    >>> postprandial_peaks(t, bg, [(0.0, 50.0), (100.0, 10.0), (400.0, 20.0)], window_min=120)
    [170.0, 300.0, nan]
    """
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
        counts[str(r.status)] = counts.get(str(r.status), 0) + 1
    return counts


def _continue(env: GlucoseEnvironment, K: np.ndarray, hours: float, T: float, Q, R) -> dict:
    """Run ``env`` under the fixed gain ``K`` for ``hours`` in steps of about ``T`` minutes;
    BG statistics of that stretch (sampled at the steps and the noise steps)."""
    n = max(1, int(round(60.0 * hours / T)))
    try:
        env.run(K, n, 60.0 * hours / n, Q, R)
    except GlucoseDivergenceError:
        pass
    tr = env.finish().arrays()
    bg = tr["bg_mg_dl"]
    wts = sample_hold_weights(tr["t"])
    return {
        "diverged": env.diverged_at is not None,
        "diverged_at_min": env.diverged_at,
        "min_bg_mg_dl": float(bg.min()),
        "max_bg_mg_dl": float(bg.max()),
        "minutes_below_70": float(np.sum(wts[bg < HYPO_MG_DL])),
        "final_g_mg_dl": float(env.true_state()[0]),
        "final_chi": float(env.true_state()[1]),
        "peak_u": float(env.peak_u),
    }


def gain_outcome(
    env: GlucoseEnvironment,
    K: np.ndarray,
    *,
    hours: float = 4.0,
    T: float = 1.0,
    Q=None,
    R=None,
    K_reference: np.ndarray | None = None,
    rest_g_mg_dl: float = 1.0,
) -> dict:
    """The true (nonlinear) closed-loop outcome of a gain over the next hours.

    From the environment's current state (the state at which the gain was accepted) the
    plant is simulated with the gain held fixed and no probing, twice:

    * with the *same* future meals and noise as the learning run ("same conditions"): did the
      loop diverge, and what were the lowest and highest BG;
    * without further meals or noise ("at rest"): does the loop return to rest? Over the
      second half of that continuation (``h = 30 hours`` minutes) ``|g|`` and ``chi`` must each
      end below a floor or shrink by the factor ``exp(-p2 h / 2)``: at least half the decay
      rate of insulin action ``p2``, the slowest mode the open loop has.

    Parameters
    ----------
    env : GlucoseEnvironment
        The environment at the time of acceptance; it is cloned, never advanced.
    K : array_like, shape (1, 2)
        The gain in the environment's (controller) units.
    hours : float, default 4.0
        Length of each continuation.
    T : float, default 1.0
        Step of the continuation, min (only the bookkeeping; the feedback is continuous).
    Q, R : array_like, optional
        Cost weights (only for the environment's protocol; default identity).
    K_reference : array_like, optional
        A reference gain (e.g. the initial policy) simulated from the same state under the
        same conditions, for comparison (keys prefixed ``reference_``).
    rest_g_mg_dl : float, default 1.0
        "At rest" means ``|g| <= rest_g_mg_dl`` at the end.

    Returns
    -------
    dict
        ``stable`` (no divergence in either continuation and, over the second half of the rest
        continuation, ``|g|`` ends below ``rest_g_mg_dl`` or contracts, and ``chi`` ends below
        1e-8 or contracts: a gain with positive feedback through ``chi`` fails both ways),
        ``diverged``, ``min_bg_mg_dl``, ``max_bg_mg_dl``, ``minutes_below_70``,
        ``rest_half_g_mg_dl``, ``rest_half_chi``, ``rest_final_g_mg_dl``, ``rest_final_chi``,
        ``chi_at_acceptance``, ``time_min``,
        ``linearised_eigenvalues`` (of ``A - B K`` at the target, for reference) and, with
        ``K_reference``, the same-condition statistics of the reference gain.

    Raises
    ------
    InvalidInputError
        For a non-positive ``hours``.

    Examples
    --------
    >>> from robustlmi.models.glucose import GlucoseEnvironment, K0_STABILISING
    >>> env = GlucoseEnvironment(case=1)
    >>> out = gain_outcome(env, K0_STABILISING, hours=1.0)
    >>> out["stable"], out["min_bg_mg_dl"] >= 70
    (True, True)
    """
    if not (hours > 0 and math.isfinite(hours)):
        raise InvalidInputError(f"hours must be positive, got {hours!r}")
    K = np.asarray(K, dtype=float).reshape(1, 2)
    Q = np.eye(2) if Q is None else np.asarray(Q, dtype=float)
    R = np.eye(1) if R is None else np.asarray(R, dtype=float)
    chi0 = float(env.true_state()[1])
    same = _continue(env.clone(), K, hours, T, Q, R)
    # no noise and no meals: long steps are exact (the feedback is continuous in time)
    calm = env.clone(disturbances=False)
    half = _continue(calm, K, hours / 2, 30.0 * hours, Q, R)
    rest = half if half["diverged"] else _continue(calm, K, hours / 2, 30.0 * hours, Q, R)
    A = linearized_A(env.params)
    eig = np.linalg.eigvals(A - env.B @ K)
    g_half, g_end = abs(half["final_g_mg_dl"]), abs(rest["final_g_mg_dl"])
    chi_half, chi_end = abs(half["final_chi"]), abs(rest["final_chi"])
    contraction = math.exp(-0.5 * env.params.p2 * 30.0 * hours)
    stable = (
        not same["diverged"]
        and not rest["diverged"]
        and (g_end <= rest_g_mg_dl or g_end <= contraction * g_half)
        and (chi_end <= 1e-8 or chi_end <= contraction * chi_half)
    )
    out = {
        "time_min": float(env.time()),
        "stable": bool(stable),
        "chi_at_acceptance": chi0,
        "rest_half_g_mg_dl": half["final_g_mg_dl"],
        "rest_half_chi": half["final_chi"],
        "rest_final_g_mg_dl": rest["final_g_mg_dl"],
        "rest_final_chi": rest["final_chi"],
        "rest_diverged": rest["diverged"],
        "linearised_eigenvalues": sorted(float(e.real) for e in eig),
        **same,
    }
    if K_reference is not None:
        ref = _continue(env.clone(), np.asarray(K_reference, float).reshape(1, 2), hours, T, Q, R)
        out.update({f"reference_{k}": v for k, v in ref.items()})
    return out


def distance_to_instability(A, *, n_grid: int = 400) -> float:
    r"""``min_ω σ_min(A - iωI)``, the radius of the largest ball ``||Δ||_2 < r`` of
    perturbations under which one Lyapunov matrix certifies ``A + Δ`` Hurwitz.

    By the bounded-real lemma, ``P(A + Δ) + (A + Δ)^T P ≺ 0`` for one ``P ≻ 0`` and every
    ``||Δ||_2 <= rho`` iff ``rho ||(sI - A)^{-1}||_∞ < 1``, i.e. ``rho`` below this distance.
    It is therefore the radius that the direct design tolerates at the open-loop sector vertex
    ``Θ = 0`` (errata E23): with ``u >= 0`` that vertex is ``xdot = A x`` whatever the gain,
    so no gain is certified when the identified ball's ``rho`` reaches it; below it ``K = 0``
    is certified at every vertex at once.

    Parameters
    ----------
    A : array_like, shape (n, n)
    n_grid : int, default 400
        Frequencies of the grid (``0`` and a logarithmic grid up to ``10 ||A||_2``) before the
        local refinement.

    Returns
    -------
    float
        0 if ``A`` is not Hurwitz. Otherwise the smallest ``σ_min(A - iωI)`` found (grid, then
        a bounded scalar minimisation around the best grid point): every value evaluated is
        an upper bound on the exact distance, so ``rho`` at or above the value returned rules
        the certificate out.

    Raises
    ------
    robustlmi.exceptions.InvalidInputError
        If ``A`` is not a finite square matrix.

    Examples
    --------
    For a normal matrix the distance is the smallest ``|Re λ|``:

    >>> round(distance_to_instability(np.diag([-0.2, -0.028])), 6)
    0.028
    """
    from scipy.optimize import minimize_scalar

    A = np.asarray(A, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or not np.all(np.isfinite(A)):
        raise InvalidInputError("A must be a finite square matrix")
    if np.max(np.linalg.eigvals(A).real) >= 0:
        return 0.0
    eye = np.eye(A.shape[0])

    def smallest(w: float) -> float:
        return float(np.linalg.svd(A - 1j * w * eye, compute_uv=False)[-1])

    top = 10.0 * max(float(np.linalg.norm(A, 2)), 1e-300)
    grid = np.concatenate([[0.0], np.logspace(-9, 0, int(n_grid)) * top])
    values = np.array([smallest(w) for w in grid])
    k = int(np.argmin(values))
    low, high = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    best = float(values[k])
    if high > low:
        refined = minimize_scalar(smallest, bounds=(low, high), method="bounded",
                                  options={"xatol": 1e-12 * top})
        best = min(best, float(refined.fun))
    return best


def direct_window_check(data, record, B, A_true, *, confidence: float) -> dict:
    """The direct design's premise and certificate on one window, against the true model.

    Parameters
    ----------
    data : robustlmi.simulate.IRLData
        The window the update was computed from.
    record : robustlmi.learning.IterationRecord
        The direct update's record.
    B : ndarray, shape (n, m)
        Input matrix (controller coordinates).
    A_true : ndarray, shape (n, n) or None
        The model's linearisation at the operating point (controller coordinates), which the
        learner never sees; None where it is unknown (simglucose's patients): then only the
        premise is checked.
    confidence : float
        Level of the identification (the loop's).

    Returns
    -------
    dict
        ``identified`` (the identification ran), ``rho`` (the ball's radius; equal to the
        record's ``beta``, the same estimate), ``rho_tolerated`` (:func:`distance_to_instability`
        of ``A_hat``: the open-loop vertex ``Θ = 0`` needs ``rho`` below it),
        ``premise_holds``, ``covers_true`` (the ball contains ``A_true``), ``widest_entry``
        (the ``(i, j)`` of the box's largest half-width) and ``widest_half_width``; for an
        accepted update and a known ``A_true`` ``true_residuals``, the largest eigenvalue of
        ``P(A_true - B Θ K) + (.)^T P + alpha P`` at ``Θ = 0`` and ``Θ = 1``, and
        ``holds_on_true`` (both ``<= 0``).

    Examples
    --------
    :func:`simulate` calls it for every update of the ``"direct"`` controller and keeps the
    results in ``GlucoseRun.direct_checks``::

        run = simulate(get_scenario("fasting"), 4, "direct", seed=0)
        [check["premise_holds"] for check in run.direct_checks]
    """
    from robustlmi.analysis import certificate_residual
    from robustlmi.exceptions import RobustLMIError
    from robustlmi.identification import identify_state_matrix

    out: dict = {"time_min": float(record.time), "status": str(record.status),
                 "accepted": bool(record.accepted), "identified": False}
    try:
        estimate = identify_state_matrix(data, B, confidence=confidence)
    except RobustLMIError:
        return out
    rho_star = distance_to_instability(estimate.A_hat)
    i, j = np.unravel_index(int(np.argmax(estimate.D)), estimate.D.shape)
    out.update(identified=True, rho=float(estimate.rho), rho_tolerated=rho_star,
               premise_holds=bool(estimate.rho < rho_star),
               covers_true=None if A_true is None else bool(estimate.covers(A_true)),
               widest_entry=[int(i), int(j)], widest_half_width=float(estimate.D[i, j]),
               same_estimate=bool(np.isclose(estimate.rho, float(record.beta), rtol=1e-9,
                                             atol=0.0)))
    if record.accepted and record.lyapunov is not None and A_true is not None:
        K = np.asarray(record.K_next, dtype=float)
        residuals = [float(certificate_residual(A_true, B, theta * K, record.lyapunov,
                                                float(record.decay_rate)))
                     for theta in (0.0, 1.0)]
        out.update(true_residuals=residuals, holds_on_true=bool(max(residuals) <= 0.0))
    return out


class WindowRecorder:
    """An environment that keeps the data of its last :meth:`run` (the direct design's window,
    for :func:`direct_window_check`); every other attribute is the environment's.

    Parameters
    ----------
    env : environment
        Any environment of :func:`robustlmi.learning.learn`.
    """

    def __init__(self, env) -> None:
        self._env = env
        self.last = None

    def __getattr__(self, name):
        return getattr(self._env, name)

    def run(self, *args, **kwargs):
        self.last = self._env.run(*args, **kwargs)
        return self.last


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
    outcome_hours: float | None = None,
    linearised: bool = False,
) -> GlucoseRun:
    """Run one scenario with one controller in one uncertainty case.

    Parameters
    ----------
    scenario : {"fasting", "meals"} or Scenario
    case : int
        Uncertainty case 1–4 (Table 3).
    controller : str
        One of :data:`CONTROLLERS`.
    seed : int or None
        Seed of the noise (the same seed gives the same noise to every controller) and of the
        probing signal.
    settings : ControllerSettings, optional
    params : GlucoseParameters, optional
    K0 : ndarray, shape (1, 2)
        Initial gain (``u = -K0 x``, paper's units); default
        :data:`~robustlmi.models.glucose.K0_STABILISING`.
    progress : bool
        Show a tqdm progress bar over the updates.
    outcome_hours : float, optional
        For every accepted gain, simulate its true closed-loop outcome over this many hours
        from the state of acceptance (:func:`gain_outcome`, with ``K0`` as the reference); the
        results are in ``GlucoseRun.outcomes``. Frequent-mode fallback gains (orthant exits)
        are checked too.
    linearised : bool, default False
        Run the plant linearised at the target
        (:class:`~robustlmi.models.glucose.GlucoseEnvironment` ``linearised=True``), for
        diagnostics: it separates what the model's nonlinearity does from what the noise does.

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

    Examples
    --------
    >>> run = simulate("fasting", 1, "fixed", settings=ControllerSettings())
    >>> run.metrics["stable"], run.metrics["n_updates_accepted"]
    (True, 0)
    """
    from robustlmi.learning import learn

    if controller not in CONTROLLERS:
        raise InvalidInputError(f"controller must be one of {CONTROLLERS}, got {controller!r}")
    sc = get_scenario(scenario)
    cs = uncertainty_case(case)
    st = settings if settings is not None else ControllerSettings()
    params = params if params is not None else GlucoseParameters()
    probe = st.probing_signal(seed) if controller != "fixed" else None
    env = GlucoseEnvironment(
        params,
        cs,
        sc.meals,
        initial_bg_mg_dl=sc.initial_bg_mg_dl,
        seed=seed,
        meal_duration_min=sc.meal_duration_min,
        probing=probe,
        operating_point=st.operating_point,
        chi_scale=st.chi_scale,
        linearised=bool(linearised),
    )
    S = st.scaling
    S_inv = np.linalg.inv(S)
    Q = S_inv @ np.asarray(st.Q, dtype=float) @ S_inv  # the same cost in the scaled state
    R = np.array([[st.R]])
    K0 = np.asarray(K0, dtype=float).reshape(1, 2)
    K0_ctrl = K0 @ S_inv
    window = st.n_intervals * st.T
    n_iter = int(math.floor(sc.minutes / window + 1e-9))
    records: list = []
    outcomes: list = []
    checking = [0.0]
    history = None
    direct_checks: list = []
    recorder = WindowRecorder(env)
    g_op, chi_op, _ = env.operating_point
    A_true = S @ linearized_A(params, g=g_op, chi=chi_op) @ S_inv  # controller coordinates
    checked_direct = controller == "direct" and not st.data_options.accumulate

    def check(K, record, source: str) -> None:
        begun = _time.perf_counter()
        result = gain_outcome(env, K, hours=outcome_hours, T=st.T, Q=Q, R=R,
                              K_reference=K0_ctrl)
        result.update(iteration=int(record.iteration), mode=str(record.mode), source=source,
                      decay_rate=float(record.decay_rate), status=str(record.status),
                      K=(np.asarray(K) @ S).ravel().tolist())
        outcomes.append(result)
        checking[0] += _time.perf_counter() - begun

    def on_record(record) -> None:
        previous = records[-1].K_next if records else K0_ctrl
        records.append(record)
        if checked_direct and recorder.last is not None:
            direct_checks.append(direct_window_check(
                recorder.last, record, env.B, A_true,
                confidence=st.critic_options.confidence))
        if outcome_hours is None:
            return
        if record.orthant_exit and not np.array_equal(record.K, previous):
            # frequent mode left its orthant: the loop switched to the general-mode fallback
            # gain during this window; check that gain too (from the window's end)
            check(record.K, record, "orthant fallback")
        if record.accepted:
            check(record.K_next, record, "accepted")

    started = _time.perf_counter()
    K_now = K0_ctrl
    try:
        if controller == "fixed" or n_iter == 0:
            env.run(K0_ctrl, max(1, int(round(sc.minutes / st.T))), st.T, Q, R)
        else:
            history = learn(
                recorder,
                K0_ctrl,
                Q,
                R,
                n_iterations=n_iter,
                callback=on_record,
                **st.learn_options(controller, env.input_limits, progress=progress),
            )
            K_now = history.K
            rest = sc.minutes - env.time()
            if rest > 1e-9 and env.diverged_at is None:
                n_rest = max(1, int(round(rest / st.T)))
                env.run(K_now, n_rest, rest / n_rest, Q, R)
    except GlucoseDivergenceError:
        pass
    wall = _time.perf_counter() - started - checking[0]
    traj = env.finish().arrays()
    accepted = [r for r in records if r.accepted]
    gains = [np.asarray(r.K_next) @ S for r in accepted]
    first_meal = sc.meals[0][0] if sc.meals else None
    metrics = glucose_metrics(
        traj,
        target_mg_dl=params.target_mg_dl,
        insulin_integral=env.insulin_integral,
        peak_insulin=env.peak_u,
        first_meal_min=first_meal,
        diverged=env.diverged_at is not None,
        gains=gains,
    )
    certs = [
        {
            "time_min": float(r.time),
            "decay_rate": float(r.decay_rate),
            "status": str(r.status),
            "mode": str(r.mode),
        }
        for r in accepted
    ]
    metrics.update(
        {
            "initial_gain": K0.tolist(),
            "final_gain": (gains[-1] if gains else K0).tolist(),
            "gain_times_min": [float(r.time) for r in accepted],
            "n_updates_attempted": len(records),
            "n_updates_accepted": len(accepted),
            "update_status_counts": _status_counts(records),
            "certificates": certs,
            "n_orthant_exits": int(sum(bool(r.orthant_exit) for r in records)),
            "n_intervals_dropped_saturated": int(sum(r.n_dropped_saturated for r in records)),
            "diverged_at_min": env.diverged_at,
            "postprandial_peaks_mg_dl": postprandial_peaks(traj["t"], traj["bg_mg_dl"], sc.meals),
            "outcome_check_time_s": checking[0],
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
        history=history,
        outcomes=outcomes,
        params=params,
        direct_checks=direct_checks,
    )
