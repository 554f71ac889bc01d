"""An optional bridge to simglucose: robust RL on the UVA/Padova T1D virtual patients.

`simglucose <https://github.com/jxx123/simglucose>`_ (0.2.11) implements the UVA/Padova type-1
diabetes simulator: thirty virtual patients whose glucose–insulin dynamics have 13 states. This
module lets :func:`robustlmi.learning.learn` control one of them through the same environment
protocol as :class:`robustlmi.models.glucose.GlucoseEnvironment`, so that the paper's learning
study can be rerun on a patient model that is *not* the paper's. simglucose is optional
(``pip install "robustlmi[simglucose]"``): it is imported only when an environment is built,
and importing this module never needs it.

The learner's view (``x = [g, chi_hat]``, input ``u``, known ``B``):

* ``g = CGM - 90`` mg/dL: the patient's subcutaneous glucose (simglucose's
  ``observation.Gsub``, the value its own environment reports as BG) plus optional Gaussian
  sensor noise, minus the paper's 90 mg/dL target;
* ``chi_hat``: the controller's *own* insulin-action filter
  ``d chi_hat/dt = -p2 chi_hat + p3 V u`` with the paper's ``p2`` and ``p3 V``
  (:class:`~robustlmi.models.glucose.GlucoseParameters`), driven by the controller's input.
  Because it is software, its row of the dynamics and ``B = [[0], [p3 V]]`` are exactly
  known; the ``g`` row is what the learner does not know (the patient's 13 states are
  hidden, ``true_A = None``);
* ``u >= 0``: the paper's insulin input above basal, mapped to the pump rate (U/min) in one
  of two readings of its unit (``insulin_units``, :data:`INSULIN_UNITS`), with the patient's
  basal rate ``u2ss BW / 6000`` (as simglucose's ``BBController``) and ``c``, the
  steady-state rise of plasma insulin per unit rise of the infusion rate
  (:func:`insulin_calibration`):

  - ``"dose-per-volume"`` (the default): ``u`` is insulin per unit of the paper's
    distribution volume ``V`` (2730, Table 1), so that ``V u`` is the plasma insulin above
    basal in µIU/mL and ``rate = basal + V u / c``. This reads the paper's
    ``d chi/dt = -p2 chi + p3 V u`` as Bergman's remote-insulin equation
    ``dX/dt = -p2 X + p3 (I - Ib)`` with ``I - Ib = V u``, i.e. with the physiological
    insulin sensitivity ``p3 = 1e-4`` per µIU/mL. Under ``K0`` it delivers tens of units a
    day above basal (the study's cohort table).
  - ``"plasma"``: the literal reading, ``u`` itself in µIU/mL of plasma insulin,
    ``rate = basal + u / c``. The insulin sensitivity of the learner's model is then
    ``p3 V = 0.273`` per µIU/mL, about 2700 times Bergman's ``p3``, and ``K0`` delivers a
    negligible amount above basal: basal-only therapy in effect.

Notes
-----
Decisions (each also in ``docs/simglucose.md``):

1. **Sampling.** The patient is stepped by simglucose's own model and integrator
   (``T1DPatient.step``, 1-min sample time). The pump rate is held constant over each minute
   (zero-order hold, what a pump does) and the CGM value is held over the minute too.
2. **The filter runs in continuous time inside the minute.** A 1-min zero-order hold of
   ``u = -K x`` with the initial gain ``K0 = [-0.27, 266]`` is unstable: the ``chi_hat`` loop
   has the pole ``-(p2 + p3 V K2) = -72.6``/min, and its 1-min sample-and-hold pole is
   ``e^{-p2} - (1 - e^{-p2}) / p2 · 0.273 · 266 ≈ -70.6`` (``docs/glucose.md`` §2.5). So the
   controller evaluates ``u(t) = max(0, -K1 g_k - K2 chi_hat(t) + p_k)`` continuously with
   the held CGM ``g_k`` and the held probe ``p_k``, integrates ``chi_hat`` *exactly* (a scalar
   piecewise-linear ODE with at most one switch of the saturation per minute,
   :func:`insulin_filter_step`), and the pump delivers the minute's mean of ``u(t)``. The
   insulin delivered in each minute is exactly ``∫ u dt / c`` above basal.
3. **Off-policy integrals.** ``chi_hat``, ``u`` and their products are integrated exactly.
   ``g`` is known only at the 1-min samples; the integrals take it as the straight line
   between consecutive CGM samples (so ``∫ g`` is the trapezoid rule) and integrate its
   products with ``chi_hat`` and ``u`` exactly for that line.
4. **Insulin calibration.** simglucose's insulin kinetics (subcutaneous, plasma, liver
   compartments) are linear, so ``c = ΔI_p / Δrate`` follows from their steady state:
   ``c = 1000 / (BW V_i (m2 + m4 - m1 m2 / (m1 + m30)))`` µIU/mL per U/min (1 U = 6000 pmol,
   1 µIU/mL = 6 pmol/L). The basal rate then gives exactly the patient's ``Ib``. The tests
   check ``c`` against two direct open-loop simulations.
5. **Meals.** Given to the patient as carbohydrate at the meal's start minute; simglucose
   eats it at its own rate (5 g/min). The learner is not told.
6. **Start.** The patient starts at its own basal steady state (simglucose's default initial
   state, BG 135–153 mg/dL for the adults), ``chi_hat = 0``.
7. **Divergence.** A run stops (:class:`SimglucoseDivergenceError`) when BG leaves
   ``[10, 600]`` mg/dL (simglucose's own ``done`` rule) or ``|chi_hat|`` exceeds
   ``chi_limit``.
8. **Speed.** simglucose's model reads its parameters from a pandas Series at every
   right-hand-side evaluation; the environment hands it the same values as plain floats
   (bit-identical trajectories, about 14 times faster). The patient's ``reset`` is never
   called; :meth:`SimglucoseEnvironment.clone` deep-copies the patient (same continuation).
9. **The learner's origin.** Default 90 mg/dL, the paper's target. Under the basal rate each
   patient rests at its own basal glucose ``Gb`` (135–153 mg/dL for the adults), and with
   ``u >= 0`` nothing holds it at 90 mg/dL, so the learner's ``x = 0`` is then not an
   equilibrium of the loop. ``target_mg_dl="basal"`` puts the origin at ``Gb``, where
   ``u = 0`` is an equilibrium (a variant of the study).
10. **Basal-bolus.** simglucose's own ``BBController.policy`` is called every minute with the
    1-min CGM and the carbohydrate announced in that minute (simglucose's environment passes
    the meal of the step just taken, one sample later); its default target 140 mg/dL.
11. **Scale (a consequence of the reading).** The paper's ``K0`` settles at
    ``u = 0.27 g p2 / (p2 + p3 V 266) ≈ 1.04e-4 g`` for ``g`` mg/dL above the origin
    (``chi_hat`` takes almost all of the feedback). In the ``"plasma"`` reading that is
    µIU/mL, which through ``c ≈ 800`` µIU/mL per U/min is ``~1.3e-7`` U/min per mg/dL: on
    these patients ``K0`` is basal insulin in practice. The ``"dose-per-volume"`` reading
    multiplies the pump's response by ``V = 2730`` (``~3.5e-4`` U/min per mg/dL, about
    0.5 U/day per mg/dL held), the default for that reason (decision 12).
12. **The unit of ``u``** (``insulin_units``, errata E29). The paper's units do not
    reconcile (the ``p3 V`` note of :class:`GlucoseParameters`). The default
    ``"dose-per-volume"`` is the reading under which the paper's own parameters are
    physiological (``p3 = 1e-4`` per µIU/mL, the order of Bergman's minimal model) and
    ``K0`` doses insulin on the scale a clinician would prescribe; ``"plasma"`` is kept as
    the literal reading (and is the reading of the learning-study tables that predate the
    option). ``V`` is the paper's (``params.V``), not the patient's insulin distribution
    volume ``Vi BW``: the factor comes from the paper's equation, whose ``V`` the learner's
    ``B = [[0], [p3 V]]`` uses too.

References
----------
.. [1] C. Dalla Man, F. Micheletto, D. Lv, M. Breton, B. Kovatchev, C. Cobelli, "The UVA/PADOVA
   type 1 diabetes simulator: new features", J. Diabetes Sci. Technol. 8 (2014) 26–34.
.. [2] J. Xie, simglucose v0.2.1 (2018), https://github.com/jxx123/simglucose.
.. [3] P. D. Ngo and F. Godtliebsen, "Data-Driven Robust Control Using Reinforcement
   Learning", Sections 2.4 and 3.
"""

from __future__ import annotations

import copy
import math
import time as _time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from robustlmi._optional import import_optional, install_hint
from robustlmi.apps.glucose_study import (
    ControllerSettings,
    WindowRecorder,
    direct_window_check,
    postprandial_peaks,
)
from robustlmi.exceptions import InvalidInputError, SimulationError
from robustlmi.models.glucose import (
    DEFAULT_MEALS,
    HYPO_MG_DL,
    K0_STABILISING,
    GlucoseParameters,
    glucose_metrics,
    meal_schedule,
    sample_hold_weights,
)
from robustlmi.options import CriticOptions
from robustlmi.probing import probing_bound

__all__ = [
    "INSTALL_HINT",
    "ADULT_PATIENTS",
    "CONTROLLERS",
    "LEARNING_SETTINGS",
    "InsulinCalibration",
    "INSULIN_UNITS",
    "DEFAULT_INSULIN_UNITS",
    "BASELINE_CONTROLLERS",
    "PID_EXAMPLE_GAINS",
    "PIDGains",
    "insulin_calibration",
    "FilterStep",
    "insulin_filter_step",
    "SimglucoseDivergenceError",
    "SimglucoseEnvironment",
    "gain_outcome",
    "SimglucoseRun",
    "simulate",
]

#: What to install when simglucose is missing.
INSTALL_HINT = install_hint("simglucose")

#: The ten adult virtual patients of simglucose.
ADULT_PATIENTS: tuple[str, ...] = tuple(f"adult#{k:03d}" for k in range(1, 11))

#: Controllers of :func:`simulate`.
CONTROLLERS = ("fixed", "robust", "robust-frequent", "robust-vertex", "robust-entrywise",
               "direct", "basal-bolus")

#: The learning configuration of the glucose study (``examples/glucose_learning_study.py``):
#: off-policy critic, sum-of-sinusoids probing bounded by 2 µIU/mL, and the robust controllers'
#: defaults (saturation certificate ``(0, inf)`` and sign constraints on), ``T = 1``, ``N = 10``.
LEARNING_SETTINGS = ControllerSettings(critic_options=CriticOptions.paper(kind="off-policy"),
                                       probing="sines", probing_amplitude=2.0)

_UIU_PER_ML_IN_PMOL_PER_L = 6.0  # 1 µIU/mL = 6 pmol/L (simglucose: 1 U = 6000 pmol)

#: The two readings of the unit of the paper's ``u`` (module notes, decision 12).
INSULIN_UNITS = ("dose-per-volume", "plasma")
#: The default reading: ``u`` per unit of the paper's volume ``V``, ``rate = basal + V u / c``.
DEFAULT_INSULIN_UNITS = "dose-per-volume"


def _check_units(insulin_units: str) -> str:
    if insulin_units not in INSULIN_UNITS:
        raise InvalidInputError(f"insulin_units must be one of {INSULIN_UNITS}, got "
                                f"{insulin_units!r}")
    return insulin_units


def _simglucose():
    """Import simglucose's patient module, or raise an ImportError that says what to install."""
    return import_optional("simglucose.patient.t1dpatient", "the simglucose bridge")


def _patient_table():
    import pandas as pd

    module = _simglucose()
    return pd.read_csv(module.PATIENT_PARA_FILE)


def _check_name(patient_name: str, table) -> None:
    if not isinstance(patient_name, str) or patient_name not in set(table.Name):
        raise InvalidInputError(
            f"patient_name must name a simglucose virtual patient (e.g. 'adult#001'), got "
            f"{patient_name!r}"
        )


# ---------------------------------------------------------------------------- calibration
@dataclass(frozen=True)
class InsulinCalibration:
    """The map between the paper's input ``u`` (µIU/mL above basal) and a pump rate (U/min).

    Attributes
    ----------
    patient_name : str
    basal_rate : float
        Basal infusion rate ``u2ss BW / 6000``, U/min (simglucose's ``BBController`` rule).
    basal_insulin : float
        Basal plasma insulin ``Ib``, µIU/mL.
    gain : float
        ``c``: steady-state rise of plasma insulin per unit rise of the infusion rate,
        µIU/mL per U/min. The pump rate of ``u`` is ``basal_rate + u / gain``.
    body_weight_kg : float
    carb_ratio, correction_factor : float
        The patient's CR (g/U) and CF (mg/dL per U) from simglucose's ``Quest.csv``.
    insulin_units : str, default "plasma"
        The reading of ``u`` (:data:`INSULIN_UNITS`).
    volume : float, default 1.0
        The factor ``V`` of the reading: the paper's ``V`` for ``"dose-per-volume"``, 1 for
        ``"plasma"``. The pump rate of ``u`` is ``basal_rate + volume u / gain``.
    """

    patient_name: str
    basal_rate: float
    basal_insulin: float
    gain: float
    body_weight_kg: float
    carb_ratio: float
    correction_factor: float
    insulin_units: str = "plasma"
    volume: float = 1.0

    def rate(self, u: float) -> float:
        """Pump rate (U/min) whose steady-state plasma insulin is ``volume u`` above basal."""
        return self.basal_rate + self.volume * float(u) / self.gain

    def u_of_rate(self, rate: float) -> float:
        """The ``u`` of the pump rate ``rate``: its plasma insulin above basal / ``volume``."""
        return (float(rate) - self.basal_rate) * self.gain / self.volume


def insulin_calibration(patient_name: str, insulin_units: str = "plasma",
                        volume: float | None = None) -> InsulinCalibration:
    """The basal rate and the steady-state insulin gain ``c`` of a simglucose patient.

    Parameters
    ----------
    patient_name : str
        A simglucose patient, e.g. ``"adult#001"``.
    insulin_units : str, default "plasma"
        The reading of ``u`` (:data:`INSULIN_UNITS`); the environment's default is
        :data:`DEFAULT_INSULIN_UNITS`.
    volume : float, optional
        ``V`` of the ``"dose-per-volume"`` reading; default the paper's
        (``GlucoseParameters().V``, 2730). Ignored (1) for ``"plasma"``.

    Returns
    -------
    InsulinCalibration
        With ``gain = 1000 / (BW V_i (m2 + m4 - m1 m2 / (m1 + m30)))`` µIU/mL per U/min.

    Raises
    ------
    ImportError
        If simglucose is not installed.
    InvalidInputError
        If ``patient_name`` is not a simglucose patient, ``insulin_units`` is unknown or
        ``volume`` is not positive.

    Notes
    -----
    At a constant infusion ``r`` (pmol/kg/min) simglucose's insulin kinetics settle at
    ``Isc1 = r / (ka1 + kd)``, ``Isc2 = kd Isc1 / ka2``, ``Il = m2 Ip / (m1 + m30)`` and
    ``(m2 + m4) Ip = m1 Il + ka1 Isc1 + ka2 Isc2 = m1 Il + r``, so that
    ``Ip = r / (m2 + m4 - m1 m2 / (m1 + m30))`` and the plasma insulin ``I = Ip / V_i``
    (pmol/L) is linear in the rate. With ``r = 6000 rate / BW`` and 6 pmol/L per µIU/mL this
    gives ``gain``. The kinetics are linear, so the map is exact at steady state for any
    ``u >= 0``; the transient (time constants of about 1–2 h) is the patient's, hidden from
    the learner.

    Examples
    --------
    >>> cal = insulin_calibration("adult#001")  # doctest: +SKIP
    >>> round(cal.basal_rate * 60, 3), round(cal.gain)  # U/h, µIU/mL per U/min  # doctest: +SKIP
    (1.267, 791)
    """
    import pandas as pd

    _check_units(insulin_units)
    if insulin_units == "plasma":
        volume = 1.0
    elif volume is None:
        volume = GlucoseParameters().V
    if not (math.isfinite(float(volume)) and float(volume) > 0):
        raise InvalidInputError(f"volume must be positive, got {volume!r}")
    table = _patient_table()
    _check_name(patient_name, table)
    p = table.loc[table.Name == patient_name].squeeze()
    from simglucose.controller.basal_bolus_ctrller import CONTROL_QUEST

    quest = pd.read_csv(CONTROL_QUEST)
    q = quest.loc[quest.Name == patient_name].squeeze()
    clearance = float(p.m2 + p.m4 - p.m1 * p.m2 / (p.m1 + p.m30))  # 1/min
    gain = 6000.0 / float(p.BW) / (float(p.Vi) * clearance) / _UIU_PER_ML_IN_PMOL_PER_L
    return InsulinCalibration(
        patient_name=patient_name,
        basal_rate=float(p.u2ss * p.BW / 6000.0),
        basal_insulin=float(p.Ib) / _UIU_PER_ML_IN_PMOL_PER_L,
        gain=gain,
        body_weight_kg=float(p.BW),
        carb_ratio=float(q.CR),
        correction_factor=float(q.CF),
        insulin_units=insulin_units,
        volume=float(volume),
    )


# ---------------------------------------------------------------------------- the filter
@dataclass(frozen=True)
class FilterStep:
    """One step of the controller's insulin-action filter, with its exact integrals.

    Attributes
    ----------
    chi_end : float
        ``chi_hat`` at the end of the step.
    u_integral : float
        ``∫ u dt`` (µIU/mL·min): the insulin the pump delivers above basal, times ``c``.
    xx : ndarray, shape (2, 2)
        ``∫ x x^T dt`` with ``x = [g(t), chi_hat(t)]`` and ``g`` linear between its samples.
    xu : ndarray, shape (2, 1)
        ``∫ x u dt``.
    uu : float
        ``∫ u² dt``.
    x_integral : ndarray, shape (2,)
        ``∫ x dt``.
    saturated : bool
        ``-K1 g0 - K2 chi_hat + p < 0`` for a positive length of time (``u = 0`` there).
    sign_changed : bool
        ``g`` or ``chi_hat`` changed sign within the step.
    """

    chi_end: float
    u_integral: float
    xx: np.ndarray
    xu: np.ndarray
    uu: float
    x_integral: np.ndarray
    saturated: bool
    sign_changed: bool


_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(12)


def _phi(lam: float, s: float) -> float:
    """``∫_0^s e^{-lam r} dr``, stable for every ``lam`` (including 0)."""
    z = -lam * s
    if abs(z) < 1e-12:
        return s
    return s * math.expm1(z) / z


def _chi_at(chi0: float, lam: float, q: float, s: float) -> float:
    """``chi(s)`` for ``chi' = -lam chi + q``: ``chi0 e^{-lam s} + q ∫_0^s e^{-lam r} dr``."""
    return chi0 * math.exp(-lam * s) + q * _phi(lam, s)


def _segment(G, gam, chi0, lam, q, d):
    """Exact integrals over ``[0, d]`` of the products of ``x1 = G + gam s`` and
    ``x2 = chi(s)``, with ``chi' = -lam chi + q`` and ``chi(0) = chi0``.

    Returns ``(∫x1², ∫x1 x2, ∫x2², ∫x1, ∫x2, chi(d))``.
    """
    if abs(lam) * d >= 1e-2:
        A = q / lam
        Bc = chi0 - A
        x = lam * d
        e1 = -math.expm1(-x) / lam  # ∫ e
        es = (-math.expm1(-x) - x * math.exp(-x)) / (lam * lam)  # ∫ s e
        e2 = -math.expm1(-2 * x) / (2 * lam)  # ∫ e²
        i_s, i_ss = d * d / 2, d**3 / 3
        x1 = G * d + gam * i_s
        x1x1 = G * G * d + 2 * G * gam * i_s + gam * gam * i_ss
        x2 = A * d + Bc * e1
        x2x2 = A * A * d + 2 * A * Bc * e1 + Bc * Bc * e2
        x1x2 = G * A * d + G * Bc * e1 + gam * A * i_s + gam * Bc * es
        chi_end = A + Bc * math.exp(-x)
    else:  # slow filter on this segment: Gauss–Legendre is exact to rounding here
        s = 0.5 * d * (_GL_NODES + 1.0)
        w = 0.5 * d * _GL_WEIGHTS
        chi = chi0 * np.exp(-lam * s) + q * np.array([_phi(lam, v) for v in s])
        g = G + gam * s
        x1, x2 = float(w @ g), float(w @ chi)
        x1x1, x1x2, x2x2 = float(w @ (g * g)), float(w @ (g * chi)), float(w @ (chi * chi))
        chi_end = _chi_at(chi0, lam, q, d)
    return x1x1, x1x2, x2x2, x1, x2, chi_end


def insulin_filter_step(
    chi0: float,
    g0: float,
    g1: float,
    K,
    probe: float = 0.0,
    *,
    params: GlucoseParameters | None = None,
    duration: float = 1.0,
) -> FilterStep:
    """Integrate the controller's filter over one sample under ``u = max(0, -K x + p)``, exactly.

    Within the step the CGM value ``g0`` and the probe ``p`` are held (the controller knows
    nothing newer), ``chi_hat`` obeys ``chi' = -p2 chi + p3 V u`` with
    ``u(t) = max(0, -K1 g0 - K2 chi(t) + p)`` in continuous time, and the integrals the
    off-policy critic needs are taken with ``g(t)`` the straight line from ``g0`` to ``g1``.

    Parameters
    ----------
    chi0 : float
        ``chi_hat`` at the start, 1/min.
    g0, g1 : float
        CGM glucose minus target at the start and at the end of the step, mg/dL.
    K : array_like, shape (1, 2)
        Gain in the ``u = -K x`` convention.
    probe : float, optional
        Probing input held over the step, µIU/mL.
    params : GlucoseParameters, optional
        Source of ``p2`` and ``p3 V`` (default: the paper's values).
    duration : float, optional
        Length of the step, min (default 1, the sample time).

    Returns
    -------
    FilterStep

    Raises
    ------
    InvalidInputError
        If ``K`` is not a finite (1, 2) gain, a value is not finite or ``duration <= 0``.

    Notes
    -----
    On each side of the saturation the ODE is linear, ``chi' = -lam chi + q`` with
    ``lam = p2 + p3 V K2``, ``q = p3 V (p - K1 g0)`` (unsaturated) or ``lam = p2``, ``q = 0``
    (``u = 0``). The right-hand side is continuous in ``chi``, so a scalar trajectory crosses
    the switching value ``chi = (p - K1 g0) / K2`` at most once; the crossing time is found by
    bisection on the closed form and each piece is integrated in closed form (Gauss–Legendre
    where ``|lam| d < 0.01``, exact to rounding there).

    Examples
    --------
    At rest with ``K0`` the filter settles within seconds at ``chi = p3 V 0.27 g / 72.6``:

    >>> step = insulin_filter_step(0.0, 50.0, 50.0, [[-0.27, 266.0]])
    >>> round(step.chi_end, 5), step.saturated
    (0.05073, False)
    """
    K = np.asarray(K, dtype=float)
    if K.size != 2 or not np.all(np.isfinite(K)):
        raise InvalidInputError(f"K must be a finite gain of shape (1, 2), got {K!r}")
    values = {"chi0": chi0, "g0": g0, "g1": g1, "probe": probe, "duration": duration}
    for name, value in values.items():
        if not math.isfinite(float(value)):
            raise InvalidInputError(f"{name} must be finite, got {value!r}")
    if not duration > 0:
        raise InvalidInputError(f"duration must be positive, got {duration!r}")
    p = params if params is not None else GlucoseParameters()
    k1, k2 = float(K.ravel()[0]), float(K.ravel()[1])
    a, b = p.p2, p.insulin_gain
    chi0, g0, g1, h = float(chi0), float(g0), float(g1), float(duration)
    c0 = float(probe) - k1 * g0
    gam = (g1 - g0) / h

    def unsaturated(chi: float) -> bool:
        ua = c0 - k2 * chi
        # at the switching value the flow is the open loop's: it enters u > 0 iff K2 chi > 0
        return ua > 0 or (ua == 0 and k2 * chi > 0)

    def regime(free: bool):
        return (a + b * k2, b * c0, c0, -k2) if free else (a, 0.0, 0.0, 0.0)

    pieces = []
    s0, chi = 0.0, chi0
    free = unsaturated(chi)
    lam, q, alpha, beta = regime(free)
    end = h
    if k2 != 0.0:
        def ua(s: float) -> float:
            return c0 - k2 * _chi_at(chi, lam, q, s)

        start_value, end_value = ua(0.0), ua(h)
        if (start_value > 0) != (end_value > 0) and start_value != 0.0:
            lo, hi = 0.0, h
            for _ in range(80):  # bisection to rounding: ua is monotone on this piece
                mid = 0.5 * (lo + hi)
                if (ua(mid) > 0) == (start_value > 0):
                    lo = mid
                else:
                    hi = mid
            end = hi
    pieces.append((s0, end, free, lam, q, alpha, beta, chi))
    if end < h:
        chi_switch = _chi_at(chi, lam, q, end)
        lam2, q2, alpha2, beta2 = regime(not free)
        pieces.append((end, h, not free, lam2, q2, alpha2, beta2, chi_switch))

    xx = np.zeros((2, 2))
    xu = np.zeros((2, 1))
    xi = np.zeros(2)
    u_int = uu = 0.0
    saturated = False
    signs = {np.sign(g0), np.sign(g1)}
    chi_signs = {np.sign(chi0)}
    for start, stop, is_free, lam, q, alpha, beta, chi_start in pieces:
        d = stop - start
        if d <= 0:
            continue
        G = g0 + gam * start
        x1x1, x1x2, x2x2, x1, x2, chi_end = _segment(G, gam, chi_start, lam, q, d)
        xx += np.array([[x1x1, x1x2], [x1x2, x2x2]])
        xi += (x1, x2)
        if is_free:
            # u = alpha + beta chi
            u_int += alpha * d + beta * x2
            xu[0, 0] += alpha * x1 + beta * x1x2
            xu[1, 0] += alpha * x2 + beta * x2x2
            uu += alpha * alpha * d + 2 * alpha * beta * x2 + beta * beta * x2x2
        elif d > 1e-12 * h:
            saturated = True
        chi_signs.add(np.sign(chi_end))
        chi = chi_end
    if not math.isfinite(chi):
        raise SimulationError(f"the insulin-action filter overflowed (K = {K.tolist()})")
    signs.discard(0.0)
    chi_signs.discard(0.0)
    return FilterStep(
        chi_end=float(chi),
        u_integral=float(u_int),
        xx=xx,
        xu=xu,
        uu=float(uu),
        x_integral=xi,
        saturated=bool(saturated),
        sign_changed=len(signs) > 1 or len(chi_signs) > 1,
    )


# ---------------------------------------------------------------------------- environment
class SimglucoseDivergenceError(SimulationError):
    """The loop left its range: BG outside ``bg_limits`` or ``|chi_hat| > chi_limit``.

    Parameters
    ----------
    message : str
        The time and the values at which it happened.
    time : float
        The time, min.
    """

    def __init__(self, message: str, time: float):
        super().__init__(message)
        self.time = time


@dataclass
class _Trajectory:
    t: list = field(default_factory=list)
    bg_mg_dl: list = field(default_factory=list)
    cgm_mg_dl: list = field(default_factory=list)
    plasma_bg_mg_dl: list = field(default_factory=list)
    chi: list = field(default_factory=list)
    u: list = field(default_factory=list)
    rate_U_per_min: list = field(default_factory=list)
    cho_g: list = field(default_factory=list)
    K1: list = field(default_factory=list)
    K2: list = field(default_factory=list)
    probe: list = field(default_factory=list)

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v, dtype=float) for k, v in self.__dict__.items()}


class SimglucoseEnvironment:
    """A simglucose virtual patient as an environment for :func:`robustlmi.learning.learn`.

    Implements the protocol of :class:`~robustlmi.models.glucose.GlucoseEnvironment`: ``B``,
    ``state()``, ``time()``, ``run(K, n_intervals, T, Q, R)`` returning
    :class:`~robustlmi.simulate.IRLData` with the off-policy integrals, ``true_A = None``,
    ``input_limits``, ``set_probing``/``probe``, ``clone`` and ``finish``. See the module notes
    for what the learner sees and why.

    Parameters
    ----------
    patient_name : str, default "adult#001"
        A simglucose virtual patient.
    seed : int or None
        Seed of the sensor noise (the stream does not depend on the controller, so every
        controller sees the same noise for the same seed).
    meals : sequence of (time_min, grams), default DEFAULT_MEALS
        Meals (minutes from the start, rounded to the minute; the first of the paper-study day
        at 07:00 with 06:00 as time 0). The patient eats at simglucose's rate of 5 g/min.
    sensor_noise : float, default 0.0
        Standard deviation of the Gaussian noise added to each 1-min CGM sample, mg/dL.
    params : GlucoseParameters, optional
        Source of ``p2``, ``p3 V`` and the 90 mg/dL target.
    probing : callable, optional
        Probing signal ``p(t)`` (µIU/mL, ``t`` in min), sampled and held at each minute and
        added before the saturation, ``u = max(0, -K x + p)``.
    probing_bound : float, optional
        Hard bound on ``|p|``; default the signal's ``amplitude``.
    bg_limits : (float, float), default (10, 600)
        BG range (mg/dL) outside which the run stops (simglucose's ``done`` rule).
    chi_limit : float, default 10.0
        Divergence limit of ``|chi_hat|`` (1/min).
    target_mg_dl : float or "basal", optional
        The glucose the learner regulates to (its origin ``g = 0``). Default: the paper's
        ``params.target_mg_dl`` (90 mg/dL). ``"basal"``: the patient's own basal glucose
        ``Gb`` (its steady state under the basal rate, i.e. with ``u = 0``), the only target
        at which the learner's origin is an equilibrium of the patient with ``u >= 0``.
    insulin_units : str, default DEFAULT_INSULIN_UNITS
        The reading of the unit of ``u`` (:data:`INSULIN_UNITS`, module notes decision 12):
        ``"dose-per-volume"``, ``rate = basal + V u / c`` with the paper's ``V = params.V``,
        or ``"plasma"``, ``rate = basal + u / c``.

    Attributes
    ----------
    B : ndarray, shape (2, 1)
        ``[[0], [p3 V]]``, exactly known.
    true_A : None
        The patient's dynamics are hidden.
    calibration : InsulinCalibration
        Basal rate and insulin gain ``c`` of the patient.
    target_mg_dl : float
        The learner's origin, mg/dL.
    basal_glucose_mg_dl : float
        The patient's basal glucose ``Gb`` (its steady state under the basal rate).
    patient : simglucose.patient.t1dpatient.T1DPatient
        The simulated patient.

    Raises
    ------
    ImportError
        If simglucose is not installed.
    InvalidInputError
        For an unknown patient, a negative noise, bad limits or a bad probing bound.

    Notes
    -----
    ``IRLData.saturated`` marks an interval in which ``u = 0`` was forced for a positive time;
    ``sign_changed`` one in which ``g`` or ``chi_hat`` changed sign; ``probed`` one with a
    probing signal. ``xx_integral``, ``xu_integral``, ``uu_integral`` and ``x_integral`` are in
    the controller's coordinates on the measured (CGM) glucose.

    Examples
    --------
    >>> env = SimglucoseEnvironment("adult#001", seed=0)  # doctest: +SKIP
    >>> data = env.run(K0_STABILISING, 10, 1.0, np.eye(2), np.eye(1))  # doctest: +SKIP
    >>> data.has_integrals, env.time()  # doctest: +SKIP
    (True, 10.0)
    """

    n_states = 2
    n_inputs = 1
    true_A = None

    def __init__(
        self,
        patient_name: str = "adult#001",
        *,
        seed: int | None = None,
        meals: Sequence[tuple[float, float]] = DEFAULT_MEALS,
        sensor_noise: float = 0.0,
        params: GlucoseParameters | None = None,
        probing: Callable[[float], np.ndarray] | None = None,
        probing_bound: float | None = None,
        bg_limits: tuple[float, float] = (10.0, 600.0),
        chi_limit: float = 10.0,
        target_mg_dl: float | str | None = None,
        insulin_units: str = DEFAULT_INSULIN_UNITS,
    ) -> None:
        module = _simglucose()
        table = _patient_table()
        _check_name(patient_name, table)
        self.patient_name = patient_name
        self.params = params if params is not None else GlucoseParameters()
        self.calibration = insulin_calibration(patient_name, insulin_units, self.params.V)
        self.B = self.params.B
        if not (math.isfinite(sensor_noise) and sensor_noise >= 0):
            raise InvalidInputError(f"sensor_noise must be finite and >= 0, got {sensor_noise!r}")
        self.sensor_noise = float(sensor_noise)
        lo, hi = (float(v) for v in bg_limits)
        if not (0 <= lo < hi):
            raise InvalidInputError(f"bg_limits must be (low, high) with 0 <= low < high, got "
                                    f"{bg_limits!r}")
        self.bg_limits = (lo, hi)
        if not (chi_limit > 0):
            raise InvalidInputError(f"chi_limit must be positive, got {chi_limit!r}")
        self.chi_limit = float(chi_limit)
        self.meals = meal_schedule(meals)
        self._meal_at: dict[int, float] = {}
        for meal in self.meals:
            minute = int(round(meal.time_min))
            self._meal_at[minute] = self._meal_at.get(minute, 0.0) + meal.carbs_g
        self.patient = module.T1DPatient.withName(patient_name)
        self._action = module.Action
        # the same parameter values as plain floats: simglucose reads them at every RHS call
        raw = self.patient._params
        fast = _FastParams(**{k: (v if isinstance(v, str) else float(v)) for k, v in
                              raw.items()})
        self.patient._params = fast
        self._vg = fast.Vg
        if target_mg_dl is None:
            target = self.params.target_mg_dl
        elif isinstance(target_mg_dl, str):
            if target_mg_dl != "basal":
                raise InvalidInputError(f"target_mg_dl must be a number, 'basal' or None, got "
                                        f"{target_mg_dl!r}")
            target = float(fast.Gb)
        else:
            target = float(target_mg_dl)
        if not (math.isfinite(target) and target > 0):
            raise InvalidInputError(f"target_mg_dl must be positive, got {target_mg_dl!r}")
        self.target_mg_dl = target
        self.basal_glucose_mg_dl = float(fast.Gb)
        self._noise_rng = np.random.default_rng(np.random.SeedSequence(seed))
        self._noise = np.zeros(0)
        self._k = 0
        self._chi = 0.0
        self._cgm = self._measure(0)
        self.set_probing(probing, probing_bound)
        self.trajectory = _Trajectory()
        self.u_integral = 0.0  # ∫ u dt, µIU/mL·min (above basal, in the paper's units)
        self.insulin_U = 0.0  # insulin delivered, U (basal included)
        self.peak_u = 0.0
        self.diverged_at: float | None = None
        self._K_last: np.ndarray | None = None

    # ------------------------------------------------------------------ probing
    def set_probing(self, probing: Callable[[float], np.ndarray] | None,
                    bound: float | None = None) -> None:
        """Set (or with ``None`` remove) the probing signal and its bound (µIU/mL).

        Parameters
        ----------
        probing : callable or None
            ``p(t)``, ``t`` in minutes.
        bound : float, optional
            Hard bound on ``|p|``; default the signal's ``amplitude``.

        Raises
        ------
        InvalidInputError
            If the signal is not callable or no finite non-negative bound is known.
        """
        if probing is None:
            self.probing, self.probing_bound = None, 0.0
            return
        self.probing, self.probing_bound = probing, probing_bound(probing, bound)

    def probe(self, t: float) -> float:
        """The probing input at time ``t`` (min), clipped to its bound; 0 without probing."""
        if self.probing is None:
            return 0.0
        value = float(np.ravel(self.probing(t))[0])
        return min(self.probing_bound, max(-self.probing_bound, value))

    # ------------------------------------------------------------------ sensing
    def _measure(self, k: int) -> float:
        gsub = float(self.patient.observation.Gsub)
        if self.sensor_noise == 0:
            return gsub
        if k >= self._noise.size:
            chunk = max(k + 1 - self._noise.size, 2048)
            self._noise = np.concatenate([self._noise, self._noise_rng.standard_normal(chunk)])
        return gsub + self.sensor_noise * float(self._noise[k])

    def meal_at(self, minute: int) -> float:
        """Carbohydrate (g) announced to the patient at the start of ``minute``."""
        return self._meal_at.get(int(minute), 0.0)

    # ------------------------------------------------------------------ protocol
    def time(self) -> float:
        """Current time, min."""
        return float(self._k)

    def state(self) -> np.ndarray:
        """The controller's state ``[CGM - target, chi_hat]`` now."""
        return np.array([self._cgm - self.target_mg_dl, self._chi])

    def bg(self) -> float:
        """The patient's noise-free (subcutaneous) glucose now, mg/dL."""
        return float(self.patient.observation.Gsub)

    def plant_state(self) -> np.ndarray:
        """simglucose's 13 patient states (for evaluation only)."""
        return np.array(self.patient.state, dtype=float)

    @property
    def input_limits(self) -> tuple[float, float]:
        """Limits ``(0, inf)`` of ``u``: insulin cannot go below basal (``saturation=``)."""
        return (0.0, math.inf)

    def clone(self, *, keep_probing: bool = False,
              disturbances: bool = True) -> SimglucoseEnvironment:
        """An independent copy at the current time (same patient state, same future noise).

        Parameters
        ----------
        keep_probing : bool, default False
            Keep the probing signal (default: the copy runs without probing).
        disturbances : bool, default True
            Keep the future meals and sensor noise. With False there are no further meals
            and no noise from now on (the current CGM reading becomes the noise-free one);
            food already announced is still eaten and absorbed.

        Returns
        -------
        SimglucoseEnvironment
            With an empty trajectory and zero insulin totals.
        """
        new = copy.copy(self)
        new.patient = copy.deepcopy(self.patient)
        new._noise_rng = copy.deepcopy(self._noise_rng)
        new._noise = self._noise.copy()
        new.trajectory = _Trajectory()
        new.u_integral = new.insulin_U = new.peak_u = 0.0
        if not keep_probing:
            new.set_probing(None)
        if not disturbances:
            new.sensor_noise = 0.0
            new._meal_at = {}
            new._cgm = new.bg()
        return new

    def _record(self, K, u_mean: float, rate: float, cho: float, p: float) -> None:
        tr = self.trajectory
        tr.t.append(float(self._k))
        tr.bg_mg_dl.append(self.bg())
        tr.cgm_mg_dl.append(self._cgm)
        tr.plasma_bg_mg_dl.append(float(self.patient.state[3]) / self._vg)
        tr.chi.append(self._chi)
        tr.u.append(u_mean)
        tr.rate_U_per_min.append(rate)
        tr.cho_g.append(cho)
        tr.K1.append(float(K[0, 0]))
        tr.K2.append(float(K[0, 1]))
        tr.probe.append(p)

    def _advance(self, rate: float, cho: float, check_chi: bool = True) -> None:
        """Step the patient one minute at ``rate`` U/min, then sample the CGM."""
        self.patient.step(self._action(CHO=cho, insulin=rate))
        self.insulin_U += rate
        self._k += 1
        self._cgm = self._measure(self._k)
        bg = self.bg()
        lo, hi = self.bg_limits
        chi_ok = abs(self._chi) <= self.chi_limit or not check_chi
        if not (math.isfinite(bg) and lo <= bg <= hi and chi_ok):
            self.diverged_at = float(self._k)
            raise SimglucoseDivergenceError(
                f"loop left its range at t = {self._k} min (BG {bg:.4g} mg/dL, chi_hat "
                f"{self._chi:.3g} 1/min)", float(self._k))

    def step_pump(self, rate: float) -> None:
        """Advance one minute with an external pump rate (e.g. a basal-bolus controller).

        ``chi_hat`` is driven by the equivalent ``u = c (rate - basal)``, held over the minute.

        Parameters
        ----------
        rate : float
            Insulin infusion rate, U/min (>= 0).

        Raises
        ------
        InvalidInputError
            If ``rate`` is negative or not finite.
        SimglucoseDivergenceError
            If the loop leaves its range.
        """
        if not (math.isfinite(rate) and rate >= 0):
            raise InvalidInputError(f"rate must be finite and >= 0, got {rate!r}")
        if self.diverged_at is not None:
            raise SimglucoseDivergenceError("the environment has already diverged",
                                            self.diverged_at)
        u = self.calibration.u_of_rate(rate)
        cho = self.meal_at(self._k)
        self._record(np.zeros((1, 2)), u, rate, cho, 0.0)
        a, b = self.params.p2, self.params.insulin_gain
        self._chi = _chi_at(self._chi, a, b * u, 1.0)
        self.u_integral += u
        self.peak_u = max(self.peak_u, u)
        self._advance(rate, cho, check_chi=False)

    def run(self, K, n_intervals: int, T: float, Q, R):
        """Apply ``u = max(0, -K x + p)`` for ``n_intervals`` intervals of ``T`` minutes.

        Parameters
        ----------
        K : array_like, shape (1, 2)
            Gain in the ``u = -K x`` convention.
        n_intervals : int
            Number of Bellman intervals.
        T : float
            Interval length, a whole number of minutes (the sample time is 1 min).
        Q : array_like, shape (2, 2)
        R : array_like, shape (1, 1)
            Cost weights of ``x^T Q x + u^T R u``.

        Returns
        -------
        IRLData
            CGM-based states at the interval ends, costs, flags, the mean applied input and the
            integrals ``xx_integral``, ``xu_integral``, ``uu_integral``, ``x_integral``.

        Raises
        ------
        InvalidInputError
            For a bad gain, a ``T`` that is not a positive whole number of minutes, or
            ``n_intervals < 1``.
        SimglucoseDivergenceError
            If BG leaves ``bg_limits`` or ``|chi_hat|`` exceeds ``chi_limit``.
        """
        from robustlmi.simulate import IRLData

        K = np.asarray(K, dtype=float)
        if K.size != 2 or not np.all(np.isfinite(K)):
            raise InvalidInputError(f"K must be a finite gain of shape (1, 2), got {K!r}")
        K = K.reshape(1, 2)
        Q = np.asarray(Q, dtype=float).reshape(2, 2)
        R = np.asarray(R, dtype=float).reshape(1, 1)
        n_intervals = int(n_intervals)
        if n_intervals < 1:
            raise InvalidInputError(f"n_intervals must be >= 1, got {n_intervals}")
        minutes = int(round(float(T)))
        if minutes < 1 or abs(float(T) - minutes) > 1e-9:
            raise InvalidInputError(f"T must be a positive whole number of minutes, got {T!r}")
        if self.diverged_at is not None:
            raise SimglucoseDivergenceError("the environment has already diverged",
                                            self.diverged_at)
        self._K_last = K
        target = self.target_mg_dl
        cal = self.calibration
        xs = np.empty((n_intervals, 2))
        xe = np.empty((n_intervals, 2))
        t_start = np.empty(n_intervals)
        sat = np.zeros(n_intervals, dtype=bool)
        sgn = np.zeros(n_intervals, dtype=bool)
        XX = np.zeros((n_intervals, 2, 2))
        XU = np.zeros((n_intervals, 2, 1))
        UU = np.zeros((n_intervals, 1, 1))
        XI = np.zeros((n_intervals, 2))
        u_mean = np.zeros((n_intervals, 1))
        for i in range(n_intervals):
            t_start[i] = self.time()
            xs[i] = self.state()
            for _ in range(minutes):
                g0 = self._cgm - target
                chi0 = self._chi
                p = self.probe(float(self._k))
                # the pump needs the minute's insulin before the patient moves: the feedback
                # uses the held CGM only, so the filter and ∫u do not depend on g1
                pre = insulin_filter_step(chi0, g0, g0, K, p, params=self.params)
                rate = max(0.0, cal.rate(pre.u_integral))
                cho = self.meal_at(self._k)
                self._record(K, pre.u_integral, rate, cho, p)
                self.u_integral += pre.u_integral
                # u(t) is monotone within the minute: its peak is at an end
                ends = (p - K[0, 0] * g0 - K[0, 1] * chi0, p - K[0, 0] * g0 - K[0, 1] * pre.chi_end)
                self.peak_u = max(self.peak_u, *ends)
                self._chi = pre.chi_end
                self._advance(rate, cho)
                g1 = self._cgm - target
                step = pre if g1 == g0 else insulin_filter_step(chi0, g0, g1, K, p,
                                                                params=self.params)
                XX[i] += step.xx
                XU[i] += step.xu
                UU[i, 0, 0] += step.uu
                XI[i] += step.x_integral
                u_mean[i, 0] += step.u_integral
                sat[i] |= step.saturated
                sgn[i] |= step.sign_changed
            xe[i] = self.state()
            sgn[i] |= bool(np.any((xs[i] >= 0) != (xe[i] >= 0)))
            u_mean[i, 0] /= minutes
        cost = np.einsum("ij,kji->k", Q, XX) + np.einsum("ij,kji->k", R, UU)
        return IRLData(
            x_start=xs, x_end=xe, cost=cost, t_start=t_start, T=float(minutes),
            saturated=sat, sign_changed=sgn, u_applied=u_mean, xx_integral=XX,
            xu_integral=XU, uu_integral=UU, x_integral=XI,
            probed=np.full(n_intervals, self.probing is not None and self.probing_bound > 0),
        )

    def finish(self) -> dict[str, np.ndarray]:
        """Record the current sample and return the trajectory as arrays.

        Returns
        -------
        dict of ndarray
            ``t`` (min), ``bg_mg_dl`` (simglucose's BG, the noise-free subcutaneous glucose),
            ``cgm_mg_dl``, ``plasma_bg_mg_dl``, ``chi`` (``chi_hat``), ``u`` (µIU/mL above basal,
            the minute's mean), ``rate_U_per_min``, ``cho_g``, ``K1``, ``K2``, ``probe``.
        """
        tr = self.trajectory
        if not tr.t or tr.t[-1] < self._k:
            K = self._K_last if self._K_last is not None else np.zeros((1, 2))
            self._record(K, 0.0, self.calibration.basal_rate, 0.0, 0.0)
        return tr.arrays()


class _FastParams:
    """simglucose's patient parameters as plain attributes (the model reads them by name)."""

    def __init__(self, **values) -> None:
        self.__dict__.update(values)


# ---------------------------------------------------------------------------- outcomes
def _hold(env: SimglucoseEnvironment, K: np.ndarray, minutes: int) -> dict:
    """Run ``env`` under the fixed gain ``K`` for ``minutes``; BG statistics of that stretch."""
    try:
        env.run(K, max(1, minutes), 1.0, np.eye(2), np.eye(1))
    except SimglucoseDivergenceError:
        pass
    tr = env.finish()
    bg = tr["bg_mg_dl"]
    wts = sample_hold_weights(tr["t"])
    return {
        "diverged": env.diverged_at is not None,
        "min_bg_mg_dl": float(bg.min()),
        "max_bg_mg_dl": float(bg.max()),
        "minutes_below_70": float(np.sum(wts[bg < HYPO_MG_DL])),
        "final_bg_mg_dl": float(bg[-1]),
        "final_chi": float(env.state()[1]),
        "peak_u": float(env.peak_u),
    }


def gain_outcome(
    env: SimglucoseEnvironment,
    K,
    *,
    hours: float = 4.0,
    K_reference=None,
) -> dict:
    """What a gain does to the patient over the next hours, from the current state.

    The patient is simulated (on clones; ``env`` is not advanced) with ``K`` held fixed and no
    probing, with the same future meals and noise ("same conditions"), and without further
    meals or noise ("at rest"); optionally the reference gain too, under the same conditions.

    Parameters
    ----------
    env : SimglucoseEnvironment
        The environment at the time of acceptance.
    K : array_like, shape (1, 2)
    hours : float, default 4.0
    K_reference : array_like, optional
        E.g. the initial policy (keys prefixed ``reference_``).

    Returns
    -------
    dict
        ``time_min``, ``bounded`` (neither continuation left the BG range or the ``chi_hat``
        limit), ``hypo`` (BG below 70 mg/dL in either), the same-condition ``diverged``,
        ``min_bg_mg_dl``, ``max_bg_mg_dl``, ``minutes_below_70``, ``final_bg_mg_dl``,
        ``final_chi``, ``peak_u``, the at-rest ``rest_*`` values, and the reference's.

    Raises
    ------
    InvalidInputError
        For a non-positive ``hours``.

    Examples
    --------
    >>> env = SimglucoseEnvironment("adult#001")  # doctest: +SKIP
    >>> gain_outcome(env, K0_STABILISING, hours=1.0)["bounded"]  # doctest: +SKIP
    True
    """
    if not (hours > 0 and math.isfinite(hours)):
        raise InvalidInputError(f"hours must be positive, got {hours!r}")
    K = np.asarray(K, dtype=float).reshape(1, 2)
    minutes = int(round(60.0 * hours))
    same = _hold(env.clone(), K, minutes)
    rest = _hold(env.clone(disturbances=False), K, minutes)
    out = {
        "time_min": env.time(),
        "bounded": not same["diverged"] and not rest["diverged"],
        "hypo": same["min_bg_mg_dl"] < HYPO_MG_DL or rest["min_bg_mg_dl"] < HYPO_MG_DL,
        **same,
        **{f"rest_{k}": v for k, v in rest.items()},
    }
    if K_reference is not None:
        ref = _hold(env.clone(), np.asarray(K_reference, dtype=float).reshape(1, 2), minutes)
        out.update({f"reference_{k}": v for k, v in ref.items()})
    return out


# ---------------------------------------------------------------------------- runs
@dataclass
class SimglucoseRun:
    """The outcome of :func:`simulate`.

    Attributes
    ----------
    patient_name, controller : str
    seed : int or None
    hours : float
    trajectory : dict of ndarray
        :meth:`SimglucoseEnvironment.finish`.
    records : list of robustlmi.learning.IterationRecord
        One per attempted update (empty for ``"fixed"`` and ``"basal-bolus"``).
    metrics : dict
        :func:`robustlmi.models.glucose.glucose_metrics` plus learning counts, ``bounded``,
        insulin totals and postprandial peaks.
    outcomes : list of dict
        With ``outcome_hours``: :func:`gain_outcome` of every accepted gain.
    history : robustlmi.learning.LearningHistory or None
    wall_time : float
        Seconds of the run (outcome checks excluded).
    calibration : InsulinCalibration
    direct_checks : list of dict
        ``"direct"`` controller: one
        :func:`robustlmi.apps.glucose_study.direct_window_check` per attempted update (the
        identified ball against the open-loop vertex's premise; the patient's ``A`` is unknown,
        so no certificate is checked on it). Empty otherwise and with ``accumulate=True``.
    """

    patient_name: str
    controller: str
    seed: int | None
    hours: float
    trajectory: dict
    records: list = field(default_factory=list)
    metrics: dict = field(default_factory=dict)
    outcomes: list = field(default_factory=list)
    history: object | None = None
    wall_time: float = 0.0
    calibration: InsulinCalibration | None = None
    direct_checks: list = field(default_factory=list)

    @property
    def accepted(self) -> list:
        """The accepted update records."""
        return [r for r in self.records if r.accepted]


def _basal_bolus(env: SimglucoseEnvironment, minutes: int) -> None:
    """simglucose's own ``BBController`` (basal, plus a bolus with a correction at meals)."""
    from collections import namedtuple

    controller = import_optional("simglucose.controller.basal_bolus_ctrller",
                                 "the basal-bolus controller").BBController()
    observation = namedtuple("Observation", ["CGM"])
    for _ in range(minutes):
        k = int(env.time())
        action = controller.policy(observation(CGM=env._cgm), 0.0, False, sample_time=1,
                                   patient_name=env.patient_name, meal=env.meal_at(k))
        env.step_pump(float(action.basal + action.bolus))


# ---------------------------------------------------------------------------- baselines
#: Baselines of :func:`simulate` besides simglucose's basal-bolus: the pump at the patient's
#: basal rate, and simglucose's ``PIDController``.
BASELINE_CONTROLLERS = ("basal-only", "pid")
CONTROLLERS = (*CONTROLLERS, *BASELINE_CONTROLLERS)


@dataclass(frozen=True)
class PIDGains:
    """Gains of simglucose's ``PIDController`` (its output is the pump rate, U/min).

    ``rate = P (CGM - target) + I ∫(CGM - target) dt + D dCGM/dt`` (``dt`` in min), with no
    basal term; the bridge clips the rate at 0 (a pump cannot withdraw insulin).

    Attributes
    ----------
    P : float
        U/min per mg/dL.
    I : float
        U/min per (mg/dL·min).
    D : float
        U/min per (mg/dL/min).
    target : float
        mg/dL (simglucose's default 140).
    """

    P: float
    I: float  # noqa: E741 - simglucose's name
    D: float
    target: float = 140.0

    def as_dict(self) -> dict:
        """``{"P", "I", "D", "target"}``."""
        return {"P": self.P, "I": self.I, "D": self.D, "target": self.target}


#: The gains of simglucose's own example (``examples/run_pid_controller.py``).
PID_EXAMPLE_GAINS = PIDGains(P=0.001, I=0.00001, D=0.001, target=140.0)


def _basal_only(env: SimglucoseEnvironment, minutes: int) -> None:
    """The pump at the patient's basal rate, no bolus."""
    for _ in range(minutes):
        env.step_pump(env.calibration.basal_rate)


def _pid(env: SimglucoseEnvironment, minutes: int, gains: PIDGains) -> None:
    """simglucose's own ``PIDController``, called every minute with the 1-min CGM."""
    from collections import namedtuple

    module = import_optional("simglucose.controller.pid_ctrller", "the PID controller")
    controller = module.PIDController(P=gains.P, I=gains.I, D=gains.D, target=gains.target)
    # simglucose's controller starts with prev_state = 0 (a huge first derivative); start it
    # at the first reading, as a running loop would be
    controller.prev_state = env._cgm
    observation = namedtuple("Observation", ["CGM"])
    for _ in range(minutes):
        action = controller.policy(observation(CGM=env._cgm), 0.0, False, sample_time=1,
                                   patient_name=env.patient_name, meal=env.meal_at(int(env.time())))
        rate = float(action.basal + action.bolus)
        env.step_pump(max(0.0, rate) if math.isfinite(rate) else 0.0)


def simulate(
    patient_name: str = "adult#001",
    controller: str = "robust",
    *,
    seed: int | None = 0,
    hours: float = 24.0,
    meals: Sequence[tuple[float, float]] = DEFAULT_MEALS,
    sensor_noise: float = 0.0,
    settings: ControllerSettings | None = None,
    K0=K0_STABILISING,
    outcome_hours: float | None = None,
    progress: bool = False,
    target_mg_dl: float | str | None = None,
    insulin_units: str = DEFAULT_INSULIN_UNITS,
    pid_gains: PIDGains | None = None,
) -> SimglucoseRun:
    """One day (or ``hours``) of one controller on one simglucose patient.

    Parameters
    ----------
    patient_name : str
        A simglucose virtual patient.
    controller : str
        One of :data:`CONTROLLERS`: the fixed initial gain ``K0`` (``"fixed"``); robust RL in
        general, frequent, vertex or entrywise mode (:func:`robustlmi.learning.learn`); the
        direct design on the same windows (``"direct"``, ``method="direct"``, errata E23: the
        same probing, confidence and saturation certificate, no sign constraints); or
        simglucose's ``BBController`` (basal rate, and at each meal a bolus ``CHO / CR`` plus
        ``(CGM - 140) / CF`` when ``CGM > 150``); the pump at the patient's basal rate
        (``"basal-only"``); or simglucose's ``PIDController`` (``"pid"``, gains ``pid_gains``).
    seed : int or None
        Seed of the sensor noise and of the probing phases.
    hours : float
        Length of the run.
    meals : sequence of (time_min, grams)
        Default: the glucose study's day (07:00 50 g, 12:00 70 g, 18:30 80 g; time 0 = 06:00).
    sensor_noise : float
        CGM noise standard deviation, mg/dL.
    settings : ControllerSettings, optional
        Learning settings; default :data:`LEARNING_SETTINGS`. ``operating_point`` and
        ``chi_scale`` are not supported.
    K0 : array_like, shape (1, 2)
        Initial gain.
    outcome_hours : float, optional
        Check every accepted gain with :func:`gain_outcome` over this many hours (``K0`` as the
        reference).
    progress : bool
        A tqdm bar over the updates.
    target_mg_dl : float or "basal", optional
        The learner's origin (see :class:`SimglucoseEnvironment`); default 90 mg/dL.
    insulin_units : str, default DEFAULT_INSULIN_UNITS
        The reading of the unit of ``u`` (:data:`INSULIN_UNITS`); it changes what the
        controllers acting through ``u`` (``K0``, robust RL) deliver, not the baselines.
    pid_gains : PIDGains, optional
        Gains of ``"pid"``; default :data:`PID_EXAMPLE_GAINS`.

    Returns
    -------
    SimglucoseRun

    Raises
    ------
    ImportError
        If simglucose is not installed.
    InvalidInputError
        For an unknown controller or patient, a non-positive ``hours`` or unsupported settings.

    Examples
    --------
    >>> run = simulate("adult#001", "basal-bolus", hours=6)  # doctest: +SKIP
    >>> run.metrics["bounded"]  # doctest: +SKIP
    True
    """
    from robustlmi.learning import learn

    if controller not in CONTROLLERS:
        raise InvalidInputError(f"controller must be one of {CONTROLLERS}, got {controller!r}")
    if not (hours > 0 and math.isfinite(hours)):
        raise InvalidInputError(f"hours must be positive, got {hours!r}")
    st = settings if settings is not None else LEARNING_SETTINGS
    if st.operating_point is not None or st.chi_scale != 1.0:
        raise InvalidInputError("settings: operating_point and chi_scale are not supported by "
                                "the simglucose bridge")
    learning = controller.startswith("robust") or controller == "direct"
    probe = st.probing_signal(seed) if learning else None
    env = SimglucoseEnvironment(patient_name, seed=seed, meals=meals, sensor_noise=sensor_noise,
                                probing=probe, target_mg_dl=target_mg_dl,
                                insulin_units=insulin_units)
    recorder = WindowRecorder(env)  # the direct design's windows, for its premise check
    direct_checks: list = []
    checked_direct = controller == "direct" and not st.data_options.accumulate
    Q = np.asarray(st.Q, dtype=float)
    R = np.array([[st.R]])
    K0 = np.asarray(K0, dtype=float).reshape(1, 2)
    minutes = int(round(60.0 * hours))
    window = int(st.n_intervals * st.T)
    records: list = []
    outcomes: list = []
    checking = [0.0]
    history = None

    def on_record(record) -> None:
        records.append(record)
        if checked_direct and recorder.last is not None:
            direct_checks.append(direct_window_check(
                recorder.last, record, env.B, None, confidence=st.critic_options.confidence))
        if outcome_hours is not None and record.accepted:
            begun = _time.perf_counter()
            result = gain_outcome(env, record.K_next, hours=outcome_hours, K_reference=K0)
            result.update(iteration=int(record.iteration), mode=str(record.mode),
                          decay_rate=float(record.decay_rate), status=str(record.status),
                          K=np.asarray(record.K_next).ravel().tolist())
            outcomes.append(result)
            checking[0] += _time.perf_counter() - begun

    started = _time.perf_counter()
    K_now = K0
    try:
        if controller == "basal-bolus":
            _basal_bolus(env, minutes)
        elif controller == "basal-only":
            _basal_only(env, minutes)
        elif controller == "pid":
            _pid(env, minutes, pid_gains if pid_gains is not None else PID_EXAMPLE_GAINS)
        elif controller == "fixed" or minutes < window:
            env.run(K0, minutes, 1.0, Q, R)
        else:
            history = learn(
                recorder, K0, Q, R,
                n_iterations=minutes // window,
                callback=on_record,
                **st.learn_options(controller, env.input_limits, progress=progress),
            )
            K_now = history.K
            rest = minutes - int(env.time())
            if rest > 0 and env.diverged_at is None:
                env.run(K_now, rest, 1.0, Q, R)
    except SimglucoseDivergenceError:
        pass
    wall = _time.perf_counter() - started - checking[0]
    traj = env.finish()
    accepted = [r for r in records if r.accepted]
    gains = [np.asarray(r.K_next, dtype=float) for r in accepted]
    diverged = env.diverged_at is not None
    metrics = glucose_metrics(
        traj, target_mg_dl=env.target_mg_dl, insulin_integral=env.u_integral,
        peak_insulin=env.peak_u, diverged=diverged, gains=gains)
    metrics.pop("stable", None)  # "final BG within 10 mg/dL of 90": not this patient's rest
    metrics.pop("settling_time_min", None)
    statuses: dict[str, int] = {}
    for r in records:
        statuses[str(r.status)] = statuses.get(str(r.status), 0) + 1
    all_K = np.vstack([K0] + gains) if gains else K0
    estimates = [r for r in records if r.P_hat is not None]
    radii = [float(r.beta) for r in records if np.isfinite(r.beta)]
    metrics.update({
        "bounded": not diverged,
        "diverged_at_min": env.diverged_at,
        "target_mg_dl": env.target_mg_dl,
        "basal_glucose_mg_dl": env.basal_glucose_mg_dl,
        "learning_error": history.error if history is not None else "",
        "insulin_U": float(env.insulin_U),
        "basal_insulin_U": float(env.calibration.basal_rate * (len(traj["t"]) - 1)),
        "initial_gain": K0.tolist(),
        "final_gain": (gains[-1] if gains else K0).tolist(),
        "K1_range": [float(all_K[:, 0].min()), float(all_K[:, 0].max())],
        "K2_range": [float(all_K[:, 1].min()), float(all_K[:, 1].max())],
        "gain_times_min": [float(r.time) for r in accepted],
        "decay_rates": [float(r.decay_rate) for r in accepted],
        "all_certified": all(r.status == "certified" and r.decay_rate > 0 for r in accepted),
        "n_updates_attempted": len(records),
        "n_updates_accepted": len(accepted),
        "update_status_counts": statuses,
        "n_orthant_exits": int(sum(bool(r.orthant_exit) for r in records)),
        "median_lambda_min": (float(np.median([np.linalg.eigvalsh(r.P_hat)[0]
                                               for r in estimates])) if estimates else None),
        # robust RL: the critic's beta; the direct design: the identified ball's radius rho
        "median_beta": (float(np.median(radii)) if radii else None) if controller == "direct"
        else (float(np.median([r.beta for r in estimates])) if estimates else None),
        "postprandial_peaks_mg_dl": postprandial_peaks(
            traj["t"], traj["bg_mg_dl"], [(m.time_min, m.carbs_g) for m in env.meals]),
        "outcome_check_time_s": checking[0],
    })
    return SimglucoseRun(
        patient_name=patient_name, controller=controller, seed=seed, hours=float(hours),
        trajectory=traj, records=records, metrics=metrics, outcomes=outcomes, history=history,
        wall_time=wall, calibration=env.calibration, direct_checks=direct_checks,
    )
