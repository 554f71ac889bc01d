"""Tests of the optional simglucose bridge (:mod:`robustlmi.apps.simglucose_bridge`).

Skipped when simglucose is not installed (``pip install "robustlmi[simglucose]"``), except in
CI (``CI`` set in the environment), which installs every extra and must run them. The
controller's insulin-action filter is checked against a numerical solution of its ODE, the
environment's off-policy integrals against the filter's exact identities, the insulin
calibration against direct open-loop simulations of the patient, the fast parameter access
against simglucose's own patient, the basal-bolus controller against simglucose's rule, and a
short learning run against the saturation certificate it claims.
"""

from __future__ import annotations

import importlib
import os
import sys

import numpy as np
import pytest

# CI installs the extra: there a missing simglucose is an error, not a skip
simglucose = (importlib.import_module("simglucose") if os.environ.get("CI")
              else pytest.importorskip("simglucose"))

from scipy.integrate import solve_ivp  # noqa: E402

from robustlmi.apps import simglucose_bridge as sb  # noqa: E402
from robustlmi.apps.glucose_study import SIGN_CONSTRAINTS  # noqa: E402
from robustlmi.exceptions import InvalidInputError  # noqa: E402
from robustlmi.learning import learn  # noqa: E402
from robustlmi.models.glucose import K0_STABILISING, GlucoseParameters  # noqa: E402
from robustlmi.options import CriticOptions, UpdateOptions  # noqa: E402
from robustlmi.probing import SumOfSinusoids  # noqa: E402
from robustlmi.update import robust_policy_update  # noqa: E402

PARAMS = GlucoseParameters()
Q = np.eye(2)
R = np.eye(1)
FREQUENCIES = [0.05, 0.13, 0.31, 0.7, 1.7]


def _reference_step(chi0, g0, g1, K, probe):
    """The filter's ODE and the integrals, by a high-accuracy explicit integrator."""
    a, b = PARAMS.p2, PARAMS.insulin_gain
    k1, k2 = K

    def rhs(s, z):
        chi = z[0]
        g = g0 + (g1 - g0) * s
        u = max(0.0, probe - k1 * g0 - k2 * chi)
        return [-a * chi + b * u, u, g * g, g * chi, chi * chi, g * u, chi * u, u * u, g, chi]

    sol = solve_ivp(rhs, (0.0, 1.0), [chi0] + [0.0] * 9, method="DOP853", rtol=1e-12,
                    atol=1e-14, max_step=1e-3)
    return sol.y[:, -1]


@pytest.mark.parametrize(
    ("chi0", "g0", "g1", "K", "probe"),
    [
        (0.0, 50.0, 52.0, (-0.27, 266.0), 0.0),  # K0, fast unsaturated filter (pole -72.6)
        (0.2, 50.0, 49.0, (-0.27, 266.0), 0.0),  # saturated for the whole minute
        (6.8, 50.0, 51.0, (-0.27, 2.0), 0.0),  # saturated, then u > 0 after 0.26 min
        (-3.0, -20.0, -21.0, (-0.27, 2.0), 0.0),  # u > 0, then saturated
        (0.01, 30.0, 29.0, (-0.27, -PARAMS.p2 / PARAMS.insulin_gain + 1e-6), 0.0),  # lam ~ 0
        (0.0, 30.0, 31.0, (-0.27, -0.5), 0.0),  # unstable filter (lam < 0)
        (0.05, 10.0, 14.0, (-0.27, 266.0), -1.7),  # probed, crossing the saturation
    ],
)
def test_filter_step_matches_its_ode(chi0, g0, g1, K, probe):
    """The closed-form filter (one switch of the saturation at most) and its integrals equal
    a DOP853 solution of ``chi' = -p2 chi + p3 V max(0, -K1 g0 - K2 chi + p)`` with the
    integrals as extra states, ``g`` the straight line between its samples."""
    step = sb.insulin_filter_step(chi0, g0, g1, [K], probe, params=PARAMS)
    ref = _reference_step(chi0, g0, g1, K, probe)
    ours = np.array([step.chi_end, step.u_integral, step.xx[0, 0], step.xx[0, 1],
                     step.xx[1, 1], step.xu[0, 0], step.xu[1, 0], step.uu,
                     step.x_integral[0], step.x_integral[1]])
    scale = np.maximum(np.abs(ref), 1e-9)
    assert np.all(np.abs(ours - ref) <= 1e-7 * scale + 1e-12), (ours, ref)
    assert step.xx[0, 1] == step.xx[1, 0]


def test_filter_flags_saturation_and_sign_changes():
    assert sb.insulin_filter_step(0.2, 50.0, 49.0, K0_STABILISING).saturated
    assert not sb.insulin_filter_step(0.0, 50.0, 49.0, K0_STABILISING).saturated
    assert sb.insulin_filter_step(0.0, 1.0, -1.0, K0_STABILISING).sign_changed
    with pytest.raises(InvalidInputError, match="duration"):
        sb.insulin_filter_step(0.0, 1.0, 1.0, K0_STABILISING, duration=0.0)
    with pytest.raises(InvalidInputError, match="K must"):
        sb.insulin_filter_step(0.0, 1.0, 1.0, [[np.nan, 1.0]])


def test_environment_integrals_satisfy_the_filter_rows_exactly():
    """On the patient, under K0 with probing: the chi_hat row of the learner's model holds
    exactly (``d chi = -p2 chi + p3 V u``, also squared), ``∫ g`` is the trapezoid rule on
    the CGM samples, the cost is ``tr(Q ∫xx^T) + R ∫u²``, and consecutive intervals join."""
    env = sb.SimglucoseEnvironment("adult#001", seed=3, sensor_noise=1.0,
                                   probing=SumOfSinusoids(2.0, FREQUENCIES, seed=1),
                                   target_mg_dl="basal")
    data = env.run(K0_STABILISING, 40, 1.0, Q, R)
    a, b = PARAMS.p2, PARAMS.insulin_gain
    chi_s, chi_e = data.x_start[:, 1], data.x_end[:, 1]
    scale = np.abs(chi_e).max()
    linear = chi_e - chi_s - (-a * data.x_integral[:, 1] + b * data.u_applied[:, 0] * data.T)
    assert np.max(np.abs(linear)) <= 1e-9 * scale
    square = chi_e**2 - chi_s**2 - (-2 * a * data.xx_integral[:, 1, 1]
                                     + 2 * b * data.xu_integral[:, 1, 0])
    assert np.max(np.abs(square)) <= 1e-9 * scale**2
    trapezoid = 0.5 * (data.x_start[:, 0] + data.x_end[:, 0])
    assert np.allclose(data.x_integral[:, 0], trapezoid, rtol=0, atol=1e-9)
    cost = np.einsum("ij,kji->k", Q, data.xx_integral) + data.uu_integral[:, 0, 0]
    assert np.allclose(cost, data.cost, rtol=1e-12)
    assert np.array_equal(data.x_end[:-1], data.x_start[1:])
    assert data.probed.all() and data.saturated.any() and (~data.saturated).any()
    # the pump delivers each minute's ∫u: basal + V ∫u / c (the default reading of u,
    # "dose-per-volume", V the paper's 2730), never below basal
    tr = env.finish()
    cal = env.calibration
    assert cal.insulin_units == "dose-per-volume" and cal.volume == PARAMS.V
    assert np.allclose(tr["rate_U_per_min"][:-1],
                       cal.basal_rate + PARAMS.V * tr["u"][:-1] / cal.gain, rtol=1e-12)
    assert np.all(tr["u"] >= 0) and np.isclose(tr["u"][:-1].sum(), env.u_integral)


@pytest.mark.parametrize("name", ["adult#001", "adult#004"])
def test_insulin_calibration_matches_direct_simulation(name):
    """Two open-loop runs without meals, at the basal rate and 0.01 U/min above it, for 25 h:
    the basal rate holds plasma insulin at Ib, and the rise over the 0.01 U/min step is
    ``0.01 c`` (the steady state of simglucose's linear insulin kinetics)."""
    cal = sb.insulin_calibration(name)
    plasma = []
    for rate in (cal.basal_rate, cal.basal_rate + 0.01):
        env = sb.SimglucoseEnvironment(name, meals=(), bg_limits=(0.0, 1e4))
        for _ in range(1500):
            env.step_pump(rate)
        vi = env.patient._params.Vi
        plasma.append(env.plant_state()[5] / vi / 6.0)  # pmol/L -> µIU/mL
    assert plasma[0] == pytest.approx(cal.basal_insulin, rel=1e-6)
    assert (plasma[1] - plasma[0]) / 0.01 == pytest.approx(cal.gain, rel=1e-3)
    assert cal.rate(cal.u_of_rate(0.05)) == pytest.approx(0.05)
    assert cal.carb_ratio > 0 and cal.correction_factor > 0


def test_fast_parameters_reproduce_simglucose_exactly():
    """The environment's patient (parameters as plain floats) follows simglucose's own
    ``T1DPatient`` bit for bit, meal included."""
    from simglucose.patient.t1dpatient import Action, T1DPatient

    env = sb.SimglucoseEnvironment("adult#003", meals=((5.0, 40.0),))
    stock = T1DPatient.withName("adult#003")
    rate = 1.5 * env.calibration.basal_rate
    for k in range(90):
        stock.step(Action(CHO=40.0 if k == 5 else 0.0, insulin=rate))
        env.step_pump(rate)
    assert np.array_equal(stock.state, env.plant_state())


def test_basal_bolus_follows_simglucose_rule():
    """simglucose's BBController through the bridge: basal everywhere, and at each meal start
    ``CHO / CR`` plus ``(CGM - 140) / CF`` when CGM > 150."""
    meals = ((30.0, 60.0), (200.0, 40.0))
    run = sb.simulate("adult#002", "basal-bolus", hours=5, meals=meals, sensor_noise=0.0)
    cal = run.calibration
    rate, t, cgm = (run.trajectory[k] for k in ("rate_U_per_min", "t", "cgm_mg_dl"))
    for start, grams in meals:
        k = int(np.flatnonzero(t == start)[0])
        correction = (cgm[k] - 140.0) / cal.correction_factor if cgm[k] > 150 else 0.0
        assert rate[k] == pytest.approx(cal.basal_rate + grams / cal.carb_ratio + correction)
    others = np.ones(len(t) - 1, dtype=bool)
    others[[30, 200]] = False
    assert np.allclose(rate[:-1][others], cal.basal_rate)
    assert run.metrics["bounded"] and run.metrics["insulin_U"] > run.metrics["basal_insulin_U"]


def test_learn_accepts_only_saturation_certified_gains():
    """A short frequent-mode run on a patient (origin at its basal glucose, no sensor noise,
    probing): the loop accepts a gain, and every accepted record re-certifies from its own
    estimate with the sector vertex of ``u >= 0`` and the sign constraints."""
    env = sb.SimglucoseEnvironment("adult#001", seed=0, target_mg_dl="basal",
                                   probing=SumOfSinusoids(2.0, FREQUENCIES, seed=0))
    # the bridge's box: the paper's (one short trajectory per window; errata E20)
    history = learn(env, K0_STABILISING, Q, R, n_iterations=3, n_intervals=10, T=1.0,
                    critic_options=CriticOptions.paper(kind="off-policy"),
                    update_options=UpdateOptions(mode="frequent", saturation=env.input_limits,
                                                 gain_constraints=SIGN_CONSTRAINTS))
    assert history.error == "" and len(history.records) == 3
    accepted = [r for r in history.records if r.accepted]
    assert accepted, [r.status for r in history.records]
    for r in accepted:
        assert r.status == "certified" and r.decay_rate > 0
        again = robust_policy_update(env.B, r.K, r.P_hat, r.D, Q, R, mode=r.mode,
                                     x=r.sign_pattern, gain_bound=history.gain_bound,
                                     saturation=env.input_limits,
                                     gain_constraints=SIGN_CONSTRAINTS)
        assert again.certified and "every saturation of inputs [0]" in again.message
        assert np.allclose(again.K, r.K_next, atol=1e-6 * max(1.0, np.abs(r.K_next).max()))
        assert r.K_next[0, 0] <= 1e-9 and r.K_next[0, 1] >= -1e-9
    for r in history.records:
        if not r.accepted:
            assert np.array_equal(r.K_next, r.K)


def test_direct_controller_runs_on_a_patient():
    """``"direct"`` (errata E23) on a patient for one hour: learn(method="direct") with the
    saturation certificate, every window's premise checked on the loop's own estimate, and a
    refusal keeps the gain."""
    run = sb.simulate("adult#001", "direct", seed=0, hours=1.0, sensor_noise=1.0,
                      outcome_hours=0.5)
    assert len(run.records) == 6 and all(r.mode == "direct" for r in run.records)
    assert len(run.direct_checks) == 6
    for record, check in zip(run.records, run.direct_checks, strict=True):
        assert record.message
        if check["identified"]:
            assert check["same_estimate"] and check["rho_tolerated"] >= 0
            assert check["premise_holds"] == (check["rho"] < check["rho_tolerated"])
        if record.accepted:
            assert record.status == "certified" and check["premise_holds"]
        else:
            assert np.array_equal(record.K_next, record.K)
    assert run.metrics["median_beta"] is not None  # the ball's radius rho
    assert len(run.outcomes) == run.metrics["n_updates_accepted"]


def test_gain_outcome_flags_a_destabilising_gain():
    """K2 < -p2 / (p3 V) makes the filter's own loop unstable: the outcome check must see it
    (``chi_hat`` leaves its limit), while K0 stays bounded from the same state."""
    env = sb.SimglucoseEnvironment("adult#005", seed=1)  # g = Gb - 90 > 0: u > 0
    env.run(K0_STABILISING, 5, 1.0, Q, R)
    bad = sb.gain_outcome(env, [[-0.27, -1.0]], hours=1.0, K_reference=K0_STABILISING)
    good = sb.gain_outcome(env, K0_STABILISING, hours=1.0)
    assert not bad["bounded"] and bad["diverged"] and not bad["reference_diverged"]
    assert good["bounded"] and not good["hypo"]
    assert env.time() == 5.0  # the checks ran on clones


def test_bad_arguments_name_the_argument():
    with pytest.raises(InvalidInputError, match="patient_name"):
        sb.SimglucoseEnvironment("adult#099")
    with pytest.raises(InvalidInputError, match="sensor_noise"):
        sb.SimglucoseEnvironment("adult#001", sensor_noise=-1.0)
    with pytest.raises(InvalidInputError, match="target_mg_dl"):
        sb.SimglucoseEnvironment("adult#001", target_mg_dl="fasting")
    env = sb.SimglucoseEnvironment("adult#001")
    with pytest.raises(InvalidInputError, match="whole number of minutes"):
        env.run(K0_STABILISING, 1, 1.5, Q, R)
    with pytest.raises(InvalidInputError, match="controller"):
        sb.simulate("adult#001", "mpc")
    with pytest.raises(InvalidInputError, match="rate"):
        env.step_pump(-0.1)


def test_missing_simglucose_raises_a_clear_import_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "simglucose.patient", None)
    monkeypatch.setitem(sys.modules, "simglucose.patient.t1dpatient", None)
    with pytest.raises(ImportError, match=r'pip install "robustlmi\[simglucose\]"'):
        sb.SimglucoseEnvironment("adult#001")
