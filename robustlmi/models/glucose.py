"""The paper's glucose–insulin model: parameters, noise cases, meals, simulator, metrics.

The model is Eqs. 25–28 of Ngo & Godtliebsen (Section 2.4):

.. math::
    \\dot D_1 = A_G D(t) - D_1/\\tau_D, \\qquad
    \\dot D_2 = D_1/\\tau_D - D_2/\\tau_D,

    \\dot g = -p_1 g - \\chi g + \\frac{D_2}{\\tau_D}\\,\\frac{c}{V_G} + w(t), \\qquad
    \\dot \\chi = -p_2 \\chi + p_3 V\\,(i(t) - i_b),

with the measured glucose :math:`\\hat g = g + v` and the saturation :math:`u = i - i_b \\ge 0`.
``g`` is the **deviation** of plasma glucose from the 90 mg/dL target, in mg/dL (errata
E12). The factor :math:`c / V_G` (mg per mmol over the glucose distribution volume, in
dL) is the unit conversion the paper omits. Every unit and interpretation choice is argued in
``docs/glucose.md``; every constant lives in :class:`GlucoseParameters`.

The controller state the learner sees is ``x = [g_meas, chi]`` (mg/dL, 1/min). The learner
knows ``B = [[0], [p3 V]]``; it does not know the dynamics (``true_A`` is ``None``: the plant is
nonlinear). The feedback ``u = max(0, -K x_meas + p(t))`` (with an optional, bounded probing
signal ``p``) is integrated *inside* the ODE (continuous time, LSODA), because the χ loop under
the initial gain has a pole near -72.6/min and a 1-minute sample-and-hold of it is unstable
(errata E18). Each interval records, as exact extra ODE states, the cost and the
integrals the off-policy critic needs (``∫ x x^T``, ``∫ x u^T`` with the applied input,
``∫ u u^T``, ``∫ x``), on the measured state the controller feeds back.
"""

from __future__ import annotations

import copy
import math
import warnings
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from robustlmi.exceptions import InvalidInputError, SimulationError
from robustlmi.probing import PRBS, SumOfSinusoids, probing_bound
from robustlmi.simulate import IRLData

__all__ = [
    "GlucoseParameters",
    "UncertaintyCase",
    "UNCERTAINTY_CASES",
    "uncertainty_case",
    "Meal",
    "DEFAULT_MEALS",
    "meal_schedule",
    "K0_STABILISING",
    "K0_AS_PRINTED",
    "GlucoseDivergenceError",
    "GlucoseEnvironment",
    "Trajectory",
    "HYPO_MG_DL",
    "SEVERE_HYPO_MG_DL",
    "HYPER_MG_DL",
    "SEVERE_HYPER_MG_DL",
    "glucose_metrics",
    "kovatchev_risk",
    "sample_hold_weights",
    "settling_time",
    "linearized_A",
    "IRLData",
]

#: Hypoglycaemia threshold, mg/dL: the lower end of the consensus target range 70–180 mg/dL
#: (level 1 hypoglycaemia; Battelino et al., Diabetes Care 42 (2019) 1593–1603).
HYPO_MG_DL = 70.0
#: Clinically significant (level 2) hypoglycaemia, mg/dL (Battelino et al. 2019).
SEVERE_HYPO_MG_DL = 54.0
#: Hyperglycaemia threshold, mg/dL: the upper end of the consensus target range (level 1).
HYPER_MG_DL = 180.0
#: Very high glucose (level 2 hyperglycaemia), mg/dL (Battelino et al. 2019).
SEVERE_HYPER_MG_DL = 250.0

#: The initial policy of Section 3.1, in the ``u = -K x`` convention, read so that the loop is
#: stable: ``u = 0.27 g - 266 chi`` (errata E11).
K0_STABILISING = np.array([[-0.27, 266.0]])

#: The initial policy read literally from the printed ``u = -K0 x = -0.27 g + 266 chi``:
#: ``K0 = [0.27, -266]``. Its χ loop has a pole at about +72.6/min.
K0_AS_PRINTED = np.array([[0.27, -266.0]])


@dataclass(frozen=True)
class GlucoseParameters:
    """Constants of the glucose–insulin model (paper Table 1) and of its unit reading.

    Parameters
    ----------
    p1 : float
        Glucose effectiveness, 1/min (Table 1: 0.2).
    p2 : float
        Decay rate of the interstitial insulin activity, 1/min (Table 1: 0.028; the table
        calls it "insulin sensitivity").
    p3 : float
        Insulin action gain (Table 1: 1e-4, printed "1/min"). Only the product ``p3 * V``
        enters the model; see Notes.
    A_G : float
        Carbohydrate bio-availability, dimensionless fraction (Table 1: 0.8, printed "1/min").
    tau_D : float
        Glucose absorption time constant, min (Table 1: 10).
    V : float
        "Plasma volume" of Table 1, 2730 (printed in g). Used only in ``p3 * V``.
    i_b : float
        Basal plasma insulin, µIU/mL (Table 1: 7.326, printed "µIU/(ml·min)"). The model
        input is ``u = i - i_b >= 0``; ``i_b`` only offsets the plotted insulin.
    glucose_volume_dl : float
        Glucose distribution volume ``V_G`` in dL, not in the paper: 0.16 L/kg × 70 kg =
        11.2 L = 112 dL (Hovorka et al. 2004, whom the paper cites for the model).
    target_mg_dl : float
        Target plasma glucose, mg/dL (Section 3.1: 90). ``g = 0`` is the target.
    mg_per_mmol : float
        Molar mass of glucose, mg/mmol (180.16 g/mol gives 180.16 mg/mmol; the
        concentration conversion mmol/L → mg/dL is ``mg_per_mmol / 10`` = 18.016).
    carb_mmol_per_g : float
        Millimoles of glucose per gram of carbohydrate (1000 / 180.16).
    insulin_action : {"deviation", "absolute"}
        ``"deviation"`` (default, errata E12) integrates the printed ``-chi g`` with
        ``g`` the deviation from target, so insulin cannot push glucose below target.
        ``"absolute"`` uses ``-chi (g + G_target)`` (Bergman's minimal model with the basal
        term ``p1 (G - G_b)``, ``G_b`` = target), an option for sensitivity studies.

    Notes
    -----
    The paper's units do not reconcile (``p3 V (i - i_b)`` in "1/min · g · µIU/(ml·min)"
    cannot give "1/min²"); we keep the printed numbers, so ``p3 * V = 0.273`` in
    (1/min²)/(µIU/mL). See ``docs/glucose.md`` for every unit choice and its reason.

    References
    ----------
    .. [1] P. D. Ngo and F. Godtliebsen, "Data-Driven Robust Control Using Reinforcement
       Learning", Table 1 and Eqs. 25–29.
    .. [2] R. Hovorka et al., "Nonlinear model predictive control of glucose concentration in
       subjects with type 1 diabetes", Physiol. Meas. 25 (2004) 905–920.
    """

    p1: float = 0.2
    p2: float = 0.028
    p3: float = 1e-4
    A_G: float = 0.8
    tau_D: float = 10.0
    V: float = 2730.0
    i_b: float = 7.326
    glucose_volume_dl: float = 112.0
    target_mg_dl: float = 90.0
    mg_per_mmol: float = 180.16
    carb_mmol_per_g: float = 1000.0 / 180.16
    insulin_action: str = "deviation"

    def __post_init__(self) -> None:
        for name in ("p1", "p2", "p3", "tau_D", "V", "glucose_volume_dl", "mg_per_mmol"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise InvalidInputError(f"{name} must be a positive finite number, got {value!r}")
        if not (0.0 <= self.A_G <= 1.0):
            raise InvalidInputError(f"A_G must lie in [0, 1], got {self.A_G!r}")
        if self.insulin_action not in ("deviation", "absolute"):
            raise InvalidInputError(
                f"insulin_action must be 'deviation' or 'absolute', got {self.insulin_action!r}"
            )

    @property
    def insulin_gain(self) -> float:
        """``p3 * V``, the gain from ``u = i - i_b`` to ``d chi / dt``."""
        return self.p3 * self.V

    @property
    def B(self) -> np.ndarray:
        """The input matrix ``[[0], [p3 V]]`` of the controller state ``[g, chi]``."""
        return np.array([[0.0], [self.insulin_gain]])

    @property
    def meal_gain(self) -> float:
        """mg/dL of glucose per mmol appearing in plasma: ``mg_per_mmol / V_G``."""
        return self.mg_per_mmol / self.glucose_volume_dl


def linearized_A(params: GlucoseParameters, g: float = 0.0, chi: float = 0.0) -> np.ndarray:
    """Jacobian of the ``[g, chi]`` dynamics (no meal, no noise) at ``(g, chi)``.

    Parameters
    ----------
    params : GlucoseParameters
        The model constants (``p1``, ``p2``, ``target_mg_dl`` and ``insulin_action`` are
        used).
    g : float, default 0.0
        Glucose deviation from target, mg/dL.
    chi : float, default 0.0
        Insulin activity, 1/min.

    Returns
    -------
    ndarray, shape (2, 2)
        ``[[-p1 - chi, -g_act], [0, -p2]]`` with ``g_act = g`` (deviation reading) or
        ``g + target`` (absolute reading). For analysis and tests only: the learner never
        sees it.

    See Also
    --------
    GlucoseEnvironment : the nonlinear plant this Jacobian linearises (Eqs. 25–28).

    Examples
    --------
    At the target the insulin input has no effect on ``g`` in the deviation reading
    (errata E12):

    >>> linearized_A(GlucoseParameters())
    array([[-0.2  , -0.   ],
           [ 0.   , -0.028]])
    >>> linearized_A(GlucoseParameters(), g=20.0, chi=0.01)
    array([[ -0.21 , -20.   ],
           [  0.   ,  -0.028]])
    """
    g_act = g if params.insulin_action == "deviation" else g + params.target_mg_dl
    return np.array([[-params.p1 - chi, -g_act], [0.0, -params.p2]])


@dataclass(frozen=True)
class UncertaintyCase:
    """One row of the paper's Table 3.

    Parameters
    ----------
    number : int
        Case number 1–4.
    process_noise_std : float
        Standard deviation of ``w(t)``, mg/dL/min, held constant for one noise step.
    measurement_noise_std : float
        Standard deviation of ``v(t)``, mg/dL, held constant for one noise step.
    """

    number: int
    process_noise_std: float
    measurement_noise_std: float


#: Table 3. The standard deviations are read in the controller's units (mg/dL/min, mg/dL).
UNCERTAINTY_CASES: dict[int, UncertaintyCase] = {
    1: UncertaintyCase(1, 0.0, 0.0),
    2: UncertaintyCase(2, 0.0, 0.002),
    3: UncertaintyCase(3, 0.1, 0.1),
    4: UncertaintyCase(4, 0.1, 1.0),
}


def uncertainty_case(case: int | UncertaintyCase) -> UncertaintyCase:
    """Return the :class:`UncertaintyCase` for a case number 1–4 (or pass one through).

    Parameters
    ----------
    case : int or UncertaintyCase
        A row number of Table 3 (anything ``int`` accepts, such as ``"3"``), or a case,
        returned unchanged.

    Returns
    -------
    UncertaintyCase
        The row of :data:`UNCERTAINTY_CASES`, or ``case`` itself.

    Raises
    ------
    robustlmi.exceptions.InvalidInputError
        If the number is not 1, 2, 3 or 4 (a ``ValueError``).

    Examples
    --------
    >>> uncertainty_case(3)
    UncertaintyCase(number=3, process_noise_std=0.1, measurement_noise_std=0.1)
    >>> uncertainty_case(5)
    Traceback (most recent call last):
    ...
    robustlmi.exceptions.InvalidInputError: uncertainty case must be 1, 2, 3 or 4, got 5
    """
    if isinstance(case, UncertaintyCase):
        return case
    try:
        return UNCERTAINTY_CASES[int(case)]
    except (KeyError, ValueError, TypeError):
        raise InvalidInputError(f"uncertainty case must be 1, 2, 3 or 4, got {case!r}") from None


@dataclass(frozen=True)
class Meal:
    """One meal: start time (min from the start of the run) and carbohydrate (g).

    Parameters
    ----------
    time_min : float
        Start of the meal, minutes from the start of the run (time 0 is 06:00 in
        :data:`DEFAULT_MEALS`).
    carbs_g : float
        Carbohydrate eaten, grams; it enters the gut compartment ``D(t)`` of Eq. 25.

    Examples
    --------
    >>> Meal(60.0, 50.0)
    Meal(time_min=60.0, carbs_g=50.0)
    """

    time_min: float
    carbs_g: float


#: A typical adult day (the paper's Fig. 6 is missing). Time 0 is 06:00: breakfast 07:00 with
#: 50 g, lunch 12:00 with 70 g, dinner 18:30 with 80 g (200 g/day, about 40 % of a 2000 kcal
#: diet from carbohydrate).
DEFAULT_MEALS: tuple[tuple[float, float], ...] = ((60.0, 50.0), (360.0, 70.0), (750.0, 80.0))


def meal_schedule(meals: Iterable[tuple[float, float]] | Iterable[Meal]) -> tuple[Meal, ...]:
    """Normalise a list of ``(time_min, grams)`` pairs (or :class:`Meal`) to sorted meals.

    Parameters
    ----------
    meals : iterable of (float, float) or of Meal
        Meal start times in minutes from the start of the run and carbohydrate in grams,
        in any order; :class:`Meal` objects and pairs may be mixed.

    Returns
    -------
    tuple of Meal
        The meals sorted by start time.

    Raises
    ------
    robustlmi.exceptions.InvalidInputError
        If a time is negative or not finite, or a carbohydrate amount is negative or not
        finite (a ``ValueError``).

    Examples
    --------
    >>> meal_schedule([(360, 70), (60, 50)])
    (Meal(time_min=60.0, carbs_g=50.0), Meal(time_min=360.0, carbs_g=70.0))
    >>> meal_schedule([(-5, 50)])  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    robustlmi.exceptions.InvalidInputError: meal time must be a finite non-negative number, ...
    """
    out = []
    for item in meals:
        meal = item if isinstance(item, Meal) else Meal(float(item[0]), float(item[1]))
        if not (math.isfinite(meal.time_min) and meal.time_min >= 0):
            raise InvalidInputError(f"meal time must be a finite non-negative number, got {meal}")
        if not (math.isfinite(meal.carbs_g) and meal.carbs_g >= 0):
            raise InvalidInputError(
                f"meal carbohydrate must be finite and non-negative, got {meal}"
            )
        out.append(meal)
    return tuple(sorted(out, key=lambda m: m.time_min))


class GlucoseDivergenceError(SimulationError):
    """The simulated patient left the model's range (the closed loop diverged).

    Raised by :meth:`GlucoseEnvironment.run` when ``chi`` or ``|g|`` exceeds the
    environment's limits; the state and trajectory up to that time are kept. A
    :class:`robustlmi.exceptions.SimulationError` (so also a ``RuntimeError``), which the core
    loop :func:`robustlmi.learning.learn` records in ``history.error``.

    Parameters
    ----------
    message : str
        Which limit was exceeded, and the state at that time.
    time : float
        Simulation time of the divergence, min; kept as the attribute ``time``.

    Examples
    --------
    >>> error = GlucoseDivergenceError("chi left its range", 12.5)
    >>> error.time, isinstance(error, RuntimeError)
    (12.5, True)
    """

    def __init__(self, message: str, time: float):
        super().__init__(message)
        self.time = time


@dataclass
class Trajectory:
    """Recorded samples of one simulation (true plant, not the learner's view).

    Attributes
    ----------
    t : ndarray
        Sample times, min.
    bg_mg_dl : ndarray
        True plasma glucose, mg/dL (``target + g``).
    g_measured : ndarray
        Measured deviation ``g + v`` the controller saw, mg/dL.
    chi : ndarray
        Insulin activity, 1/min.
    u : ndarray
        Applied insulin above basal ``i - i_b``, µIU/mL (right limit at the sample time).
    K1, K2 : ndarray
        Gain in force at each sample.
    probe : ndarray
        Probing input ``p(t)`` at each sample (0 without probing), µIU/mL.
    """

    t: list = field(default_factory=list)
    bg_mg_dl: list = field(default_factory=list)
    g_measured: list = field(default_factory=list)
    chi: list = field(default_factory=list)
    u: list = field(default_factory=list)
    K1: list = field(default_factory=list)
    K2: list = field(default_factory=list)
    probe: list = field(default_factory=list)

    def arrays(self) -> dict[str, np.ndarray]:
        """The samples as a dict of float arrays."""
        return {k: np.asarray(v, dtype=float) for k, v in self.__dict__.items()}


#: Integrals carried next to the plant state over an interval: the cost, the saturation
#: deficit, ∫u, ∫|u_op - Kx + p|, then the off-policy integrals ∫xg², ∫xg·xc, ∫xc², ∫xg·v,
#: ∫xc·v, ∫v², ∫xg, ∫xc.
_N_INTEGRALS = 12


@dataclass(frozen=True)
class _Loop:
    """The constants of one call of :meth:`GlucoseEnvironment.run`."""

    K: np.ndarray
    k1: float
    k2: float
    q11: float
    q12: float
    q22: float
    r: float
    operating_point: tuple
    chi_scale: float
    atol: np.ndarray
    atol_segment: np.ndarray
    sat_tol: float
    offset: float
    measured_integrals: bool


class GlucoseEnvironment:
    """The glucose–insulin patient as an environment for integral RL.

    Implements the environment protocol of :func:`robustlmi.learning.learn`: ``B``,
    ``state()``, ``time()``, ``run(K, n_intervals, T, Q, R)`` and ``true_A`` (``None``).

    Parameters
    ----------
    params : GlucoseParameters, optional
    case : int or UncertaintyCase, default 1
        Noise case of Table 3.
    meals : sequence of (time_min, grams), default ()
        Meals; each is eaten at a constant rate over ``meal_duration_min``.
    initial_bg_mg_dl : float, default 290
        Initial plasma glucose (Section 3.1). ``D1 = D2 = chi = 0`` initially.
    seed : int or None
        Seed of the noise streams (process and measurement streams are independent and do not
        depend on the controller, so controllers can be compared on the same noise).
    noise_step_min : float, default 1.0
        Both noises are piecewise constant, drawn i.i.d. Gaussian for each step of this length.
    meal_duration_min : float, default 15.0
    chi_limit : float, default 10.0
        Divergence limit for ``chi`` (1/min); 50 times the largest value under the initial gain.
    g_limit_mg_dl : float, default 2000.0
        Divergence limit for ``|g|``.
    rtol, atol : float
        Integrator tolerances (LSODA).
    probing : callable, optional
        A probing signal ``p(t)`` (µIU/mL; e.g. :class:`robustlmi.probing.SumOfSinusoids` or
        :class:`robustlmi.probing.PRBS`, with ``t`` in minutes) added to the policy *before*
        the saturation: ``u = max(0, u_op - K x + p(t))``. Probed intervals are marked in
        ``IRLData.probed`` and need the off-policy critic.
    probing_bound : float, optional
        Hard bound on ``|p(t)|`` (µIU/mL); the signal is clipped to it. Default: the signal's
        own ``amplitude`` (required for a plain callable without one).
    operating_point : (g_op, chi_op, u_op), optional
        The controller regulates the deviation from this operating point: its state is
        ``x = [g_meas - g_op, chi - chi_op]`` and its input ``v = u - u_op``, so that
        ``u = max(0, u_op - K x + p)``. ``g_op`` is in mg/dL from the target, ``u_op >= 0`` in
        µIU/mL. Default ``(0, 0, 0)``: the target, which is the model's equilibrium with
        ``u = 0`` in both insulin-action readings.
    integral_state : {"measured", "true"}, default "measured"
        Which glucose the interval integrals use. ``"measured"`` (default) is the signal the
        controller sees and feeds back, ``g + v - g_op``, the only one a real learner has;
        ``"true"`` uses the noise-free ``g - g_op`` (for diagnostics only).
    chi_scale : float, default 1.0
        Unit of ``chi`` in the controller's state: the state is ``[g_meas - g_op,
        chi_scale (chi - chi_op)]`` and ``B = [[0], [chi_scale p3 V]]``. A change of units
        maps the learning problem onto itself (``K2`` scales by ``1/chi_scale``; use the
        weight ``Q22 / chi_scale²`` for the same cost), but the critic's box test
        ``λ_min(P_hat) > ||D||_2`` and Theorem 1's bounds are not invariant to it (see
        ``docs/glucose.md``). Default 1: ``chi`` in 1/min, as in the paper.
    linearised : bool, default False
        Replace the insulin action ``chi (g + offset)`` by its linearisation at the target,
        ``chi * offset`` (``offset = 0`` in the deviation reading, 90 mg/dL in the absolute
        one). The plant is then linear in ``[g, chi]`` with ``A = linearized_A(params)``: for
        tests of the Bellman identities and for analysis.

    Notes
    -----
    The feedback uses the *measured* state ``[g + v, chi]`` (``chi`` is measured exactly, as in
    the paper). The cost ``x^T Q x + v^T R v`` and the off-policy integrals ``∫ x x^T``,
    ``∫ x v^T``, ``∫ v v^T``, ``∫ x`` and ``∫ v`` are integrated exactly as extra ODE states, on
    the controller's state (measured glucose by default, see ``integral_state``) and the
    applied, saturated and probed input. The measurement noise is held over a noise step, so
    within an interval of one noise step the measured glucose is ``g + v`` with one ``v``;
    ``x_end`` is the next measurement (the same reading as the next ``x_start``).
    ``saturated`` flags an interval in which ``u_op - K x + p`` was negative for any positive
    length of time (or at an end point); ``sign_changed`` flags an interval in which the
    noise-free controller state ``[g - g_op, chi - chi_op]`` crossed zero.
    """

    n_states = 2
    n_inputs = 1
    true_A = None

    def __init__(
        self,
        params: GlucoseParameters | None = None,
        case: int | UncertaintyCase = 1,
        meals: Sequence[tuple[float, float]] | Sequence[Meal] = (),
        *,
        initial_bg_mg_dl: float = 290.0,
        seed: int | None = None,
        noise_step_min: float = 1.0,
        meal_duration_min: float = 15.0,
        chi_limit: float = 10.0,
        g_limit_mg_dl: float = 2000.0,
        rtol: float = 1e-7,
        atol: float = 1e-9,
        probing: Callable[[float], np.ndarray] | None = None,
        probing_bound: float | None = None,
        operating_point: Sequence[float] | None = None,
        integral_state: str = "measured",
        chi_scale: float = 1.0,
        linearised: bool = False,
    ) -> None:
        self.params = params if params is not None else GlucoseParameters()
        self.case = uncertainty_case(case)
        self.meals = meal_schedule(meals)
        if not (noise_step_min > 0 and math.isfinite(noise_step_min)):
            raise InvalidInputError("noise_step_min must be positive")
        if not (meal_duration_min > 0 and math.isfinite(meal_duration_min)):
            raise InvalidInputError("meal_duration_min must be positive")
        if integral_state not in ("measured", "true"):
            raise InvalidInputError(
                f"integral_state must be 'measured' or 'true', got {integral_state!r}"
            )
        self.noise_step = float(noise_step_min)
        self.meal_duration = float(meal_duration_min)
        self.chi_limit = float(chi_limit)
        self.g_limit = float(g_limit_mg_dl)
        self.rtol = float(rtol)
        self.atol = float(atol)
        self.integral_state = integral_state
        self.linearised = bool(linearised)
        if not (math.isfinite(chi_scale) and chi_scale > 0):
            raise InvalidInputError(f"chi_scale must be positive and finite, got {chi_scale!r}")
        self.chi_scale = float(chi_scale)
        self.B = self.params.B * np.array([[1.0], [self.chi_scale]])
        op = (0.0, 0.0, 0.0) if operating_point is None else tuple(map(float, operating_point))
        if len(op) != 3 or not all(math.isfinite(c) for c in op) or op[2] < 0:
            raise InvalidInputError(
                "operating_point must be (g_op, chi_op, u_op), finite, with u_op >= 0 "
                f"(insulin above basal), got {operating_point!r}"
            )
        self.operating_point = op
        self.set_probing(probing, probing_bound)
        seq = np.random.SeedSequence(seed)
        w_seq, v_seq = seq.spawn(2)
        self._w_rng = np.random.default_rng(w_seq)
        self._v_rng = np.random.default_rng(v_seq)
        self._w = np.zeros(0)
        self._v = np.zeros(0)
        # plant state: D1 (mmol), D2 (mmol), g (mg/dL deviation), chi (1/min)
        g0 = float(initial_bg_mg_dl) - self.params.target_mg_dl
        self._y = np.array([0.0, 0.0, g0, 0.0])
        self._t = 0.0
        self.trajectory = Trajectory()
        self.insulin_integral = 0.0  # ∫ u dt, µIU/mL·min
        self.peak_u = 0.0
        self.diverged_at: float | None = None
        self._meal_edges = sorted(
            {m.time_min for m in self.meals} | {m.time_min + self.meal_duration for m in self.meals}
        )
        self._K_last: np.ndarray | None = None

    # ------------------------------------------------------------------ probing
    def set_probing(
        self, probing: Callable[[float], np.ndarray] | None, bound: float | None = None
    ) -> None:
        """Set (or with ``None`` remove) the probing signal and its amplitude bound.

        Parameters
        ----------
        probing : callable or None
            ``p(t)`` in µIU/mL, ``t`` in minutes.
        bound : float, optional
            Hard bound on ``|p|``; default the signal's ``amplitude``.

        Raises
        ------
        InvalidInputError
            If the signal is not callable, or no finite non-negative bound is known.
        """
        if probing is None:
            self.probing, self.probing_bound = None, 0.0
            self._probe_kind, self._probe_data = "none", None
            return
        self.probing, self.probing_bound = probing, probing_bound(probing, bound)
        if isinstance(probing, SumOfSinusoids):
            self._probe_kind = "sines"
            self._probe_data = (
                float(np.atleast_1d(probing.amplitude)[0]),
                np.asarray(probing.frequencies, dtype=float),
                np.asarray(probing.phases, dtype=float)[0],
            )
        elif isinstance(probing, PRBS):
            self._probe_kind, self._probe_data = "prbs", float(probing.hold)
        else:
            self._probe_kind, self._probe_data = "callable", None

    def probe(self, t: float) -> float:
        """The probing input ``p(t)`` (µIU/mL), clipped to the bound; 0 without probing.

        Parameters
        ----------
        t : float
            Time, min.

        Returns
        -------
        float

        Examples
        --------
        >>> from robustlmi.probing import SumOfSinusoids
        >>> env = GlucoseEnvironment(probing=SumOfSinusoids(2.0, [0.1, 0.7], seed=0))
        >>> abs(env.probe(3.0)) <= 2.0
        True
        """
        kind = self._probe_kind
        if kind == "none":
            return 0.0
        if kind == "sines":
            amp, freqs, phases = self._probe_data
            value = amp * float(np.mean(np.sin(freqs * t + phases)))
        else:
            value = float(np.ravel(self.probing(t))[0])
        bound = self.probing_bound
        return min(bound, max(-bound, value))

    # ------------------------------------------------------------------ noise and meals
    def _noise_index(self, t: float) -> int:
        return int(math.floor(t / self.noise_step + 1e-9))

    def _ensure_noise(self, index: int) -> None:
        if index < self._w.size:
            return
        chunk = max(index + 1 - self._w.size, 2048)
        w = self._w_rng.standard_normal(chunk) * self.case.process_noise_std
        v = self._v_rng.standard_normal(chunk) * self.case.measurement_noise_std
        self._w = np.concatenate([self._w, w])
        self._v = np.concatenate([self._v, v])

    def noise_at(self, t: float) -> tuple[float, float]:
        """Process and measurement noise ``(w, v)`` in force at time ``t``."""
        k = self._noise_index(t)
        self._ensure_noise(k)
        return float(self._w[k]), float(self._v[k])

    def meal_rate(self, t: float) -> float:
        """Carbohydrate intake ``D(t)`` in mmol/min at time ``t``."""
        rate = 0.0
        for m in self.meals:
            if m.time_min <= t < m.time_min + self.meal_duration:
                rate += m.carbs_g * self.params.carb_mmol_per_g / self.meal_duration
        return rate

    # ------------------------------------------------------------------ protocol
    def time(self) -> float:
        """Current time, min."""
        return self._t

    def true_state(self) -> np.ndarray:
        """True controller state ``[g, chi]`` (mg/dL deviation, 1/min), before any offset."""
        return self._y[2:4].copy()

    def plant_state(self) -> np.ndarray:
        """Full plant state ``[D1, D2, g, chi]``."""
        return self._y.copy()

    def state(self) -> np.ndarray:
        """Measured controller state ``[g + v - g_op, chi_scale (chi - chi_op)]`` now."""
        _, v = self.noise_at(self._t)
        g_op, chi_op, _ = self.operating_point
        return np.array([self._y[2] + v - g_op, self.chi_scale * (self._y[3] - chi_op)])

    @property
    def input_limits(self) -> tuple[float, float]:
        """Limits ``(lower, upper)`` of the controller input ``v = u - u_op``: ``(-u_op, inf)``.

        This is what :func:`robustlmi.robust_policy_update` takes as ``saturation=``.
        """
        return (-self.operating_point[2], math.inf)

    def clone(
        self, *, keep_probing: bool = False, disturbances: bool = True
    ) -> GlucoseEnvironment:
        """An independent copy at the current time, with the same future noise and meals.

        Parameters
        ----------
        keep_probing : bool, default False
            Keep the probing signal (default: the copy runs without probing).
        disturbances : bool, default True
            Keep the future meals and noise. With False the copy has no further meals and no
            noise (case-1 conditions) from now on; carbohydrate already eaten (``D1``, ``D2``)
            is still absorbed.

        Returns
        -------
        GlucoseEnvironment
            The copy starts with an empty trajectory and zero insulin totals; its noise streams
            continue exactly as this environment's would.

        Examples
        --------
        >>> env = GlucoseEnvironment(case=4, seed=1)
        >>> twin = env.clone()
        >>> twin.noise_at(7.0) == env.noise_at(7.0) and twin.time() == env.time()
        True
        """
        new = copy.copy(self)
        new._y = self._y.copy()
        new._w_rng = copy.deepcopy(self._w_rng)
        new._v_rng = copy.deepcopy(self._v_rng)
        new.trajectory = Trajectory()
        new.insulin_integral = 0.0
        new.peak_u = 0.0
        if not keep_probing:
            new.set_probing(None)
        if not disturbances:
            new.case = UncertaintyCase(self.case.number, 0.0, 0.0)
            new._w = np.zeros(0)
            new._v = np.zeros(0)
            # a meal being eaten now ends now; later meals are cancelled
            new.meals = tuple(m for m in self.meals if m.time_min + self.meal_duration <= self._t)
            new._meal_edges = []
        return new

    def _applied(self, t: float, y: np.ndarray, v: float, K: np.ndarray) -> float:
        g_op, chi_op, u_op = self.operating_point
        x = (y[2] + v - g_op, self.chi_scale * (y[3] - chi_op))
        return max(0.0, u_op - (K[0, 0] * x[0] + K[0, 1] * x[1]) + self.probe(t))

    def _record(self, t: float, y: np.ndarray, v: float, K: np.ndarray) -> None:
        u = self._applied(t, y, v, K)
        tr = self.trajectory
        tr.t.append(t)
        tr.bg_mg_dl.append(self.params.target_mg_dl + y[2])
        tr.g_measured.append(y[2] + v)
        tr.chi.append(y[3])
        tr.u.append(u)
        tr.K1.append(K[0, 0])
        tr.K2.append(K[0, 1] * self.chi_scale)  # in the paper's units (chi in 1/min)
        tr.probe.append(self.probe(t))
        self.peak_u = max(self.peak_u, u)

    def _segment_edges(self, t0: float, t1: float) -> list[float]:
        edges = [t0]
        noisy = self.case.process_noise_std > 0 or self.case.measurement_noise_std > 0
        k = self._noise_index(t0) + 1
        while noisy and k * self.noise_step < t1 - 1e-9:
            edges.append(k * self.noise_step)
            k += 1
        edges.extend(e for e in self._meal_edges if t0 + 1e-9 < e < t1 - 1e-9)
        if self._probe_kind == "prbs":
            hold = self._probe_data
            k = int(math.floor(t0 / hold + 1e-9)) + 1
            while k * hold < t1 - 1e-9:
                edges.append(k * hold)
                k += 1
        edges.append(t1)
        return sorted(set(edges))

    def run(
        self, K: np.ndarray, n_intervals: int, T: float, Q: np.ndarray, R: np.ndarray
    ) -> IRLData:
        """Apply ``u = max(0, u_op - K x_meas + p)`` for ``n_intervals`` intervals of length ``T``.

        Parameters
        ----------
        K : array_like, shape (1, 2)
            Gain in the ``u = -K x`` convention.
        n_intervals : int
            Number of Bellman intervals to record.
        T : float
            Interval length, min.
        Q : array_like, shape (2, 2)
        R : array_like, shape (1, 1)

        Returns
        -------
        IRLData
            Measured states at interval ends, exact cost integrals, flags, and the exact
            integrals ``xx_integral`` (∫ x x^T), ``xu_integral`` (∫ x v^T), ``uu_integral``
            (∫ v v^T), ``x_integral`` (∫ x), the mean applied input ``u_applied`` and
            ``probed``, all in the controller's coordinates (see the class notes).

        Raises
        ------
        GlucoseDivergenceError
            If ``chi`` exceeds ``chi_limit`` or ``|g|`` exceeds ``g_limit_mg_dl``.
        ValueError
            On bad shapes or a non-positive ``T`` / ``n_intervals``.
        """
        K = np.asarray(K, dtype=float).reshape(1, 2)
        Q = np.asarray(Q, dtype=float).reshape(2, 2)
        R = np.asarray(R, dtype=float).reshape(1, 1)
        n_intervals = int(n_intervals)
        if n_intervals < 1 or not (T > 0 and math.isfinite(T)):
            raise InvalidInputError("n_intervals must be >= 1 and T > 0")
        if not np.all(np.isfinite(K)):
            raise InvalidInputError("K must be finite")
        if self.diverged_at is not None:
            raise GlucoseDivergenceError("the environment has already diverged", self.diverged_at)
        self._K_last = K
        loop = self._loop(K, Q, R)
        rows = [self._interval(loop, T) for _ in range(n_intervals)]
        column = [np.array(values) for values in zip(*rows, strict=True)]
        xs, xe, cost, t_start, sat, sgn, u_mean, XX, XU, UU, XI = column
        return IRLData(
            x_start=xs,
            x_end=xe,
            cost=cost,
            t_start=t_start,
            T=float(T),
            saturated=sat,
            sign_changed=sgn,
            u_applied=u_mean.reshape(n_intervals, 1),
            xx_integral=XX,
            xu_integral=XU,
            uu_integral=UU.reshape(n_intervals, 1, 1),
            x_integral=XI,
            probed=np.full(n_intervals, self.probing is not None and self.probing_bound > 0),
        )

    def _loop(self, K, Q, R) -> _Loop:
        """The constants of one call of :meth:`run`: gain, weights, model, tolerances."""
        p = self.params
        k1, k2 = float(K[0, 0]), float(K[0, 1])
        cs = self.chi_scale
        # plant (4), cost, saturation deficit, ∫u, ∫|u_op - Kx + p|, then the off-policy
        # integrals ∫xg², ∫xg·xc, ∫xc², ∫xg·v, ∫xc·v, ∫v², ∫xg, ∫xc
        atol = np.array(
            [1e-6, 1e-6, 1e-7, 1e-11, 1e-9, 1e-12, 1e-12, 1e-12]
            + [1e-9, 1e-12 * cs, 1e-15 * cs * cs, 1e-9, 1e-12 * cs, 1e-9, 1e-9, 1e-12 * cs]
        ) * (self.atol / 1e-9)
        return _Loop(
            K=K, k1=k1, k2=k2,
            q11=float(Q[0, 0]), q12=float(Q[0, 1] + Q[1, 0]) / 2, q22=float(Q[1, 1]),
            r=float(R[0, 0]),
            operating_point=tuple(self.operating_point), chi_scale=cs, atol=atol,
            # the two sign-crossing integrals of _segment, a thousandth of g's and chi's atol
            atol_segment=np.concatenate([atol, atol[2:4] * 1e-3]),
            # an input within integrator noise of zero is not a saturation: g and chi are only
            # resolved to atol, so -K x is only resolved to |k1| atol_g + |k2| atol_chi
            sat_tol=abs(k1) * atol[2] + abs(k2) * cs * atol[3],
            offset=0.0 if p.insulin_action == "deviation" else p.target_mg_dl,
            measured_integrals=self.integral_state == "measured",
        )

    def _interval(self, loop: _Loop, T: float) -> tuple:
        """Integrate one Bellman interval; its row of :class:`IRLData` as a tuple."""
        g_op, chi_op, u_op = loop.operating_point
        t0 = self._t
        t1 = t0 + T
        x_start = self.state()
        s0 = (self._y[2] >= g_op, self._y[3] >= chi_op)  # sign(x - x_op) >= 0
        z = np.zeros(_N_INTEGRALS)
        ends_saturated = sign_changed = False
        edges = self._segment_edges(t0, t1)
        for a, bnd in zip(edges[:-1], edges[1:], strict=False):
            z, crossed, saturated = self._segment(loop, a, bnd, z)
            sign_changed |= crossed
            ends_saturated |= saturated
        self._t = t1
        self.insulin_integral += z[2]
        # saturated: the deficit ∫ max(0, -(u_op - Kx + p)) is not negligible, or an end
        # point saturated
        saturated = ends_saturated or z[1] > 1e-9 * max(z[3], 1e-300) + 1e-12 + loop.sat_tol * T
        sign_changed |= s0 != (self._y[2] >= g_op, self._y[3] >= chi_op)
        return (x_start, self.state(), z[0], t0, saturated, sign_changed, z[2] / T - u_op,
                ((z[4], z[5]), (z[5], z[6])), ((z[7],), (z[8],)), z[9], (z[10], z[11]))

    def _segment(self, loop: _Loop, a: float, bnd: float, z: np.ndarray):
        """Integrate ``[a, bnd]``, on which meals, noise and the PRBS are constant.

        Returns the integrals ``z`` at ``bnd``, whether a state crossed its operating point,
        and whether the input saturated at an end point. Raises
        :class:`GlucoseDivergenceError` if the loop diverges inside the segment.

        Notes
        -----
        The segment is integrated by LSODA through :func:`scipy.integrate.odeint`, whose
        stepping runs in compiled code and calls back only for the right-hand side. A sign
        crossing is detected without events: two more quadrature states integrate
        ``max(0, -s (x - x_op))`` for the glucose and insulin-action states, with ``s`` their
        sign at the start of the segment, and any positive integral is a crossing (a state
        that starts exactly at its operating point is left to the end-point check of
        :meth:`_interval`). If the integration fails or ends beyond the divergence limits,
        the segment is integrated again by :func:`scipy.integrate.solve_ivp` with a terminal
        event, which locates the divergence time.
        """
        g_op, chi_op, u_op = loop.operating_point
        k1, k2, cs = loop.k1, loop.k2, loop.chi_scale
        probe, probe_kind = self.probe, self._probe_kind
        w, v = self.noise_at(a)
        self._record(a, self._y, v, loop.K)
        saturated = False
        x_now = (self._y[2] + v - g_op, cs * (self._y[3] - chi_op))
        if u_op - (k1 * x_now[0] + k2 * x_now[1]) + probe(a) < -loop.sat_tol:
            saturated = True
        # the PRBS is constant on a segment (its switching times are segment edges)
        p_const = probe(0.5 * (a + bnd)) if probe_kind == "prbs" else 0.0
        offsets = (self._y[2] - g_op, self._y[3] - chi_op)
        signs = tuple(1.0 if c > 0 else (-1.0 if c < 0 else 0.0) for c in offsets)
        rhs = self._rhs(loop, w, v, self.meal_rate(a), p_const, crossing_signs=signs)
        start = np.concatenate([self._y, z, (0.0, 0.0)])
        from scipy.integrate import odeint  # here: importing the model needs no integrator
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a failure is caught below and redone
            path, info = odeint(rhs, start, (a, bnd), tfirst=True, rtol=self.rtol,
                                atol=loop.atol_segment, full_output=True)
        yend = path[-1]
        failed = info["message"] != "Integration successful." or not np.all(np.isfinite(yend))
        if failed or abs(yend[3]) >= self.chi_limit or abs(yend[2]) >= self.g_limit:
            return self._segment_with_events(loop, a, bnd, z, rhs, v, p_const, saturated)
        crossed = bool(yend[-2] > 0.0 or yend[-1] > 0.0)
        self._y = yend[:4].copy()
        return self._segment_end(loop, bnd, yend[4:-2].copy(), v, p_const, crossed, saturated)

    def _segment_with_events(self, loop: _Loop, a: float, bnd: float, z: np.ndarray, rhs,
                             v: float, p_const: float, saturated: bool):
        """:meth:`_segment` by ``solve_ivp`` with a terminal divergence event."""
        g_op, chi_op, _ = loop.operating_point

        def ev_g(_t, y):
            return y[2] - g_op

        def ev_chi(_t, y):
            return y[3] - chi_op

        def ev_div(_t, y):
            return min(self.chi_limit - abs(y[3]), self.g_limit - abs(y[2]))

        from scipy.integrate import solve_ivp

        ev_div.terminal = True
        # a component that starts exactly at zero would trigger a spurious event
        events = [
            e
            for e, c in ((ev_g, self._y[2] - g_op), (ev_chi, self._y[3] - chi_op))
            if c != 0.0
        ]
        events.append(ev_div)
        sol = solve_ivp(rhs, (a, bnd), np.concatenate([self._y, z, (0.0, 0.0)]),
                        method="LSODA", rtol=self.rtol, atol=loop.atol_segment, events=events)
        yend = sol.y[:, -1]
        crossed = any(te.size for te in sol.t_events[:-1])
        self._y = yend[:4].copy()
        z = yend[4:-2].copy()
        if sol.status == 1 and sol.t_events[-1].size:
            self._t = float(sol.t[-1])
            self.insulin_integral += z[2]
            self.diverged_at = self._t
            self._record(self._t, self._y, v, loop.K)
            raise GlucoseDivergenceError(
                f"closed loop diverged at t = {self._t:.2f} min "
                f"(chi = {self._y[3]:.3g} 1/min, g = {self._y[2]:.3g} mg/dL)",
                self._t,
            )
        if not sol.success:  # pragma: no cover - integrator failure
            raise RuntimeError(f"integration failed: {sol.message}")
        return self._segment_end(loop, bnd, z, v, p_const, crossed, saturated)

    def _segment_end(self, loop: _Loop, bnd: float, z: np.ndarray, v: float, p_const: float,
                     crossed: bool, saturated: bool):
        """The left-limit input at the segment end: peak insulin and end-point saturation."""
        g_op, chi_op, u_op = loop.operating_point
        k1, k2, cs = loop.k1, loop.k2, loop.chi_scale
        u_end = u_op - (k1 * (self._y[2] + v - g_op) + k2 * cs * (self._y[3] - chi_op))
        u_end += p_const if self._probe_kind == "prbs" else self.probe(bnd)
        self.peak_u = max(self.peak_u, u_end)
        if u_end < -loop.sat_tol:
            saturated = True
        return z, crossed, saturated

    def _rhs(self, loop: _Loop, w: float, v: float, D: float, p_const: float,
             crossing_signs: tuple = (0.0, 0.0)):
        """The right-hand side on one segment: the model of Section 2.4 (Eqs. (38)-(41)) in
        closed loop, the cost, the off-policy integrals and the two sign-crossing integrals
        ``max(0, -s (x - x_op))`` (local names keep it fast)."""
        p = self.params
        k1, k2, cs = loop.k1, loop.k2, loop.chi_scale
        q11, q12, q22, r = loop.q11, loop.q12, loop.q22, loop.r
        g_op, chi_op, u_op = loop.operating_point
        b, inv_tau, meal_gain = p.insulin_gain, 1.0 / p.tau_D, p.meal_gain
        p1, p2, AG = p.p1, p.p2, p.A_G
        offset, linear = loop.offset, self.linearised
        probe = self.probe
        timed = self._probe_kind in ("sines", "callable")
        vi = v if loop.measured_integrals else 0.0
        sign_g, sign_chi = crossing_signs
        meal_in, absorbed, q12_twice = AG * D, inv_tau * meal_gain, 2.0 * q12

        def rhs(t, y):
            # Python floats: their arithmetic is several times faster than numpy scalars'
            D1, D2, g, chi = y[:4].tolist()
            xg = g + v - g_op
            xc = cs * (chi - chi_op)
            ua = u_op - (k1 * xg + k2 * xc) + (probe(t) if timed else p_const)
            u = ua if ua > 0 else 0.0
            uc = u - u_op
            act = chi * offset if linear else chi * (g + offset)
            xi = g + vi - g_op
            off_g = -sign_g * (g - g_op)
            off_chi = -sign_chi * (chi - chi_op)
            return (
                meal_in - D1 * inv_tau,
                (D1 - D2) * inv_tau,
                -p1 * g - act + D2 * absorbed + w,
                -p2 * chi + b * u,
                q11 * xg * xg + q12_twice * xg * xc + q22 * xc * xc + r * uc * uc,
                -ua if ua < 0 else 0.0,
                u,
                abs(ua),
                xi * xi,
                xi * xc,
                xc * xc,
                xi * uc,
                xc * uc,
                uc * uc,
                xi,
                xc,
                off_g if off_g > 0 else 0.0,
                off_chi if off_chi > 0 else 0.0,
            )

        return rhs

    def finish(self) -> Trajectory:
        """Record the current sample (with the last gain) and return the trajectory."""
        K = self._K_last if self._K_last is not None else np.zeros((1, 2))
        if not self.trajectory.t or self.trajectory.t[-1] < self._t:
            _, v = self.noise_at(self._t)
            self._record(self._t, self._y, v, K)
        return self.trajectory


# ---------------------------------------------------------------------------- metrics
def kovatchev_risk(bg_mg_dl: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Kovatchev low and high risk of each glucose value, as simglucose's analysis uses.

    Parameters
    ----------
    bg_mg_dl : array_like
        Plasma glucose in mg/dL (values below 1 are clipped to 1).

    Returns
    -------
    rl, rh : ndarray
        ``f = 1.509 (ln(BG)^1.084 - 5.381)``; ``rl = 10 f^2`` where ``f < 0`` (else 0),
        ``rh = 10 f^2`` where ``f > 0`` (else 0).

    See Also
    --------
    glucose_metrics : averages these risks into the indices ``lbgi`` and ``hbgi``.

    References
    ----------
    .. [1] B. P. Kovatchev et al., "Symmetrization of the blood glucose measurement scale and
       its applications", Diabetes Care 20 (1997) 1655–1658.

    Examples
    --------
    Low readings carry a low risk only, high readings a high risk only; 112.5 mg/dL is the
    centre of the symmetrised scale:

    >>> rl, rh = kovatchev_risk([50.0, 112.5, 250.0])
    >>> np.round(rl, 2), np.round(rh, 2)
    (array([22.5,  0. ,  0. ]), array([ 0.  ,  0.  , 22.44]))
    """
    bg = np.maximum(np.asarray(bg_mg_dl, dtype=float), 1.0)
    f = 1.509 * (np.log(bg) ** 1.084 - 5.381)
    r = 10.0 * f**2
    return np.where(f < 0, r, 0.0), np.where(f > 0, r, 0.0)


def sample_hold_weights(t) -> np.ndarray:
    """Sample-and-hold weights: each sample stands for the time until the next one.

    The weights of the time-based glucose metrics (:func:`glucose_metrics`, the studies'
    outcome checks and the simglucose cohort metrics): minutes below a level are the sum of
    the weights of the samples below it.

    Parameters
    ----------
    t : array_like
        Sample times, increasing.

    Returns
    -------
    ndarray
        ``t[k+1] - t[k]`` for each sample and 0 for the last; ones for fewer than two samples.

    Examples
    --------
    >>> sample_hold_weights([0.0, 1.0, 3.0])
    array([1., 2., 0.])
    """
    t = np.asarray(t, dtype=float)
    if t.size < 2:
        return np.ones_like(t)
    return np.append(np.diff(t), 0.0)


def settling_time(
    t: np.ndarray, bg: np.ndarray, target: float, band: float = 10.0, until: float | None = None
) -> float | None:
    """First time after which ``|bg - target| <= band`` at every later sample up to ``until``.

    Parameters
    ----------
    t : array_like
        Sample times, min, increasing.
    bg : array_like
        Glucose at those times, mg/dL (same length as ``t``).
    target : float
        Target glucose, mg/dL.
    band : float, default 10.0
        Half-width of the settling band around ``target``, mg/dL.
    until : float, optional
        Last time considered, min (samples after it are ignored); the whole record by
        default.

    Returns
    -------
    float or None
        The first sample time from which every sample up to ``until`` lies in the band (the
        first sample's time if all do); ``None`` if the last sample in the window is outside
        the band or the window holds no sample.

    See Also
    --------
    glucose_metrics : reports it as ``settling_time_min``, up to the first meal.

    Examples
    --------
    >>> t = np.arange(6.0)
    >>> bg = np.array([130.0, 115.0, 99.0, 95.0, 92.0, 91.0])
    >>> settling_time(t, bg, target=90.0)
    2.0
    >>> settling_time(t, bg, target=90.0, until=1.0) is None  # still outside at t = 1
    True
    """
    t = np.asarray(t, dtype=float)
    bg = np.asarray(bg, dtype=float)
    if until is not None:
        keep = t <= until + 1e-9
        t, bg = t[keep], bg[keep]
    if t.size == 0:
        return None
    out = np.abs(bg - target) > band
    if out[-1]:
        return None
    if not out.any():
        return float(t[0])
    last = int(np.nonzero(out)[0][-1])
    return float(t[last + 1])


def glucose_metrics(
    traj: Trajectory | dict,
    *,
    target_mg_dl: float = 90.0,
    insulin_integral: float | None = None,
    peak_insulin: float | None = None,
    first_meal_min: float | None = None,
    diverged: bool = False,
    gains: Sequence[np.ndarray] = (),
) -> dict:
    """Clinical and control metrics of one run, as a JSON-serialisable dict.

    Parameters
    ----------
    traj : Trajectory or dict of arrays
        ``t`` (min), ``bg_mg_dl`` (true BG) and ``u`` (insulin above basal).
    target_mg_dl : float, default 90.0
        Target glucose, mg/dL (for ``settling_time_min`` and ``stable``).
    insulin_integral : float, optional
        Exact ``∫ u dt``; if omitted, the sample-and-hold sum of ``u`` is used.
    peak_insulin : float, optional
        Exact peak of ``u``; if omitted, the largest sample.
    first_meal_min : float, optional
        Settling is measured up to the first meal (if any), else to the end.
    diverged : bool
        The run stopped on the divergence limits.
    gains : sequence of (1, 2) arrays
        The accepted gains (the ``gains`` key).

    Returns
    -------
    dict
        ``min_bg_mg_dl, max_bg_mg_dl, minutes_below_70, minutes_below_54, tir_70_180_pct,
        tar_180_pct, lbgi, hbgi, settling_time_min, mean_insulin, peak_insulin, stable,
        gains`` and ``duration_min``, ``final_bg_mg_dl``, ``diverged``.

    Notes
    -----
    Time-based metrics weight each sample by the time to the next one (1-min samples by
    default). ``stable`` means the run did not diverge and the final BG lies within 10 mg/dL of
    target, i.e. the loop has returned to rest.

    See Also
    --------
    kovatchev_risk : the risk of each sample behind ``lbgi`` and ``hbgi``.
    settling_time : the ``settling_time_min`` entry.

    Examples
    --------
    >>> t = np.arange(6.0)
    >>> run = {"t": t, "bg_mg_dl": [130.0, 115.0, 99.0, 95.0, 92.0, 91.0], "u": np.zeros(6)}
    >>> metrics = glucose_metrics(run)
    >>> metrics["settling_time_min"], metrics["tir_70_180_pct"], metrics["stable"]
    (2.0, 100.0, True)
    """
    a = (
        traj.arrays()
        if isinstance(traj, Trajectory)
        else {k: np.asarray(v) for k, v in traj.items()}
    )
    t, bg, u = a["t"], a["bg_mg_dl"], a["u"]
    wts = sample_hold_weights(t)
    duration = float(t[-1] - t[0]) if t.size > 1 else 0.0
    total = wts.sum() if wts.sum() > 0 else 1.0
    rl, rh = kovatchev_risk(bg)
    if insulin_integral is None:
        insulin_integral = float(np.sum(u * wts))
    mean_insulin = insulin_integral / duration if duration > 0 else float(u.mean())
    final_bg = float(bg[-1])
    stable = (not diverged) and bool(np.all(np.isfinite(bg))) and abs(final_bg - target_mg_dl) <= 10
    return {
        "min_bg_mg_dl": float(bg.min()),
        "max_bg_mg_dl": float(bg.max()),
        "minutes_below_70": float(np.sum(wts[bg < HYPO_MG_DL])),
        "minutes_below_54": float(np.sum(wts[bg < SEVERE_HYPO_MG_DL])),
        "tir_70_180_pct": float(
            100.0 * np.sum(wts[(bg >= HYPO_MG_DL) & (bg <= HYPER_MG_DL)]) / total),
        "tar_180_pct": float(100.0 * np.sum(wts[bg > HYPER_MG_DL]) / total),
        "lbgi": float(np.mean(rl)),
        "hbgi": float(np.mean(rh)),
        "settling_time_min": settling_time(t, bg, target_mg_dl, 10.0, first_meal_min),
        "mean_insulin": float(mean_insulin),
        "peak_insulin": float(peak_insulin if peak_insulin is not None else u.max()),
        "stable": bool(stable),
        "gains": [np.asarray(K, dtype=float).tolist() for K in gains],
        "duration_min": duration,
        "final_bg_mg_dl": final_bg,
        "diverged": bool(diverged),
    }
