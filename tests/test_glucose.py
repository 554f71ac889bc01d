"""Tests of the glucose study: model, simulator, metrics, controllers, claims.

Each claim of the paper's Section 3 is a test that asserts what the simulation shows with a
fixed seed. Reference values come from the paper's tables or from closed forms; no simulated
number is typed in. Where the simulation does not reproduce a claim, the test asserts what is
true and ``docs/glucose.md`` says why.
"""

from __future__ import annotations

import json
import math
from functools import cache

import numpy as np
import pytest

from robustlmi.apps.glucose_study import (
    CONTROLLERS,
    ControllerSettings,
    get_scenario,
    simulate,
)
from robustlmi.models.glucose import (
    DEFAULT_MEALS,
    K0_AS_PRINTED,
    K0_STABILISING,
    UNCERTAINTY_CASES,
    GlucoseDivergenceError,
    GlucoseEnvironment,
    GlucoseParameters,
    glucose_metrics,
    kovatchev_risk,
    linearized_A,
    settling_time,
)

SEED = 0
REQUIRED_KEYS = {
    "min_bg_mg_dl",
    "max_bg_mg_dl",
    "minutes_below_70",
    "minutes_below_54",
    "tir_70_180_pct",
    "tar_180_pct",
    "lbgi",
    "hbgi",
    "settling_time_min",
    "mean_insulin",
    "peak_insulin",
    "stable",
    "gains",
}
Q = np.eye(2)
R = np.eye(1)
P = GlucoseParameters()


@cache
def run(scenario: str, case: int, controller: str, drop: bool | None = None, zero_k0=False):
    """One cached run. ``drop=False`` is the paper's algorithm as printed: saturated intervals
    reach the critic, and neither the saturation certificate nor the sign constraints (the
    robust controllers' defaults for saturated data, errata E15) are imposed."""
    K0 = np.zeros((1, 2)) if zero_k0 else K0_STABILISING
    printed = drop is False
    settings = ControllerSettings(
        drop_saturated=drop,
        saturation_certificate=False if printed else None,
        sign_constraints=False if printed else None,
    )
    return simulate(scenario, case, controller, seed=SEED, settings=settings, K0=K0)


# ---------------------------------------------------------------------------- the model
def test_parameters_are_table_1_and_frozen():
    assert (P.p1, P.p2, P.p3, P.A_G, P.tau_D, P.V, P.i_b) == (
        0.2,
        0.028,
        1e-4,
        0.8,
        10.0,
        2730.0,
        7.326,
    )
    assert P.target_mg_dl == 90.0
    np.testing.assert_allclose(P.B, [[0.0], [1e-4 * 2730.0]])
    with pytest.raises(AttributeError):
        P.p1 = 0.1  # frozen
    with pytest.raises(ValueError):
        GlucoseParameters(p1=-1.0)
    with pytest.raises(ValueError):
        GlucoseParameters(insulin_action="bogus")


def test_uncertainty_cases_are_table_3():
    table = {1: (0, 0), 2: (0, 0.002), 3: (0.1, 0.1), 4: (0.1, 1.0)}
    for k, (w, v) in table.items():
        c = UNCERTAINTY_CASES[k]
        assert (c.process_noise_std, c.measurement_noise_std) == (w, v)


def test_k0_sign_reading_stabilising_vs_printed():
    """Errata E11: K0 = [-0.27, 266] is stable, the literal reading is not."""
    b = P.insulin_gain
    for g in (0.0, 200.0):  # at the target and at 290 mg/dL
        A = linearized_A(P, g=g)
        ev_ok = np.linalg.eigvals(A - P.B @ K0_STABILISING)
        ev_bad = np.linalg.eigvals(A - P.B @ K0_AS_PRINTED)
        assert np.all(ev_ok.real < 0)
        assert np.max(ev_bad.real) > 0
    # closed form of the chi pole at the target: -(p2 + p3 V K2)
    ev = np.sort(np.linalg.eigvals(linearized_A(P) - P.B @ K0_STABILISING).real)
    assert ev[0] == pytest.approx(-(P.p2 + b * 266.0))
    assert ev[0] == pytest.approx(-72.6, abs=0.1)
    # simulated: the printed reading never gives insulin from chi = 0, and any chi > 0 diverges
    env = GlucoseEnvironment(P, 1)
    env.run(K0_AS_PRINTED, 30, 1.0, Q, R)
    assert env.peak_u == 0.0
    env = GlucoseEnvironment(P, 1)
    env._y[3] = 1e-4
    with pytest.raises(GlucoseDivergenceError):
        env.run(K0_AS_PRINTED, 120, 1.0, Q, R)


def test_sample_and_hold_of_k0_is_unstable_closed_form():
    """Why the feedback is integrated in continuous time (errata E18)."""
    b, h = P.insulin_gain, 1.0
    pole = math.exp(-P.p2 * h) - (1 - math.exp(-P.p2 * h)) / P.p2 * b * K0_STABILISING[0, 1]
    assert abs(pole) > 1


def test_open_loop_glucose_matches_closed_form_and_cost_is_exact():
    env = GlucoseEnvironment(P, 1, initial_bg_mg_dl=290.0)
    data = env.run(np.zeros((1, 2)), 5, 1.0, Q, R)
    t = np.arange(1, 6)
    np.testing.assert_allclose(data.x_end[:, 0], 200.0 * np.exp(-P.p1 * t), rtol=1e-6)
    # cost of interval k: ∫ (200 e^{-p1 s})^2 ds over [k-1, k]
    c = 200.0**2 * (np.exp(-2 * P.p1 * (t - 1)) - np.exp(-2 * P.p1 * t)) / (2 * P.p1)
    np.testing.assert_allclose(data.cost, c, rtol=1e-5)
    assert not data.saturated.any() and not data.sign_changed.any()


def test_open_loop_settling_time_is_ln20_over_p1():
    """With no insulin, 290 → 90 ± 10 mg/dL takes ln(200/10)/p1 ≈ 15 min: p1 is large."""
    r = run("fasting", 1, "fixed", zero_k0=True)
    expected = math.log(200.0 / 10.0) / P.p1
    assert r.metrics["settling_time_min"] == pytest.approx(math.ceil(expected), abs=1.0)


def test_meal_intake_and_schedule():
    env = GlucoseEnvironment(P, 1, DEFAULT_MEALS, meal_duration_min=15.0)
    t = np.arange(0, 24 * 60, 0.25)
    total = sum(env.meal_rate(s) for s in t) * 0.25
    assert total == pytest.approx(sum(g for _, g in DEFAULT_MEALS) * P.carb_mmol_per_g)
    sc = get_scenario("meals", meals=[(120, 30), (30, 10)])
    assert sc.meals == ((30.0, 10.0), (120.0, 30.0))
    with pytest.raises(ValueError):
        get_scenario("meals", meals=[(-5, 10)])
    with pytest.raises(ValueError):
        get_scenario("brunch")


def test_noise_is_seeded_and_common_to_controllers():
    a = GlucoseEnvironment(P, 4, seed=3)
    b = GlucoseEnvironment(P, 4, seed=3)
    assert [a.noise_at(t) for t in range(50)] == [b.noise_at(t) for t in range(50)]
    w = np.array([a.noise_at(t)[0] for t in range(4000)])
    v = np.array([a.noise_at(t)[1] for t in range(4000)])
    assert w.std() == pytest.approx(0.1, rel=0.05)
    assert v.std() == pytest.approx(1.0, rel=0.05)
    assert all(GlucoseEnvironment(P, 1, seed=3).noise_at(t) == (0.0, 0.0) for t in range(20))


def test_saturation_and_sign_flags():
    """Under K0 from 290 mg/dL almost every 1-min interval saturates (errata E15)."""
    env = GlucoseEnvironment(P, 1)
    d = env.run(K0_STABILISING, 20, 1.0, Q, R)
    assert d.saturated.mean() > 0.9
    assert not d.sign_changed.any()  # g > 0 and chi >= 0 without noise
    env = GlucoseEnvironment(P, 1)  # u = 0.27 g never saturates while g >= 0
    d = env.run(np.array([[-0.27, 0.0]]), 20, 1.0, Q, R)
    assert not d.saturated.any()
    env = GlucoseEnvironment(P, 4, seed=SEED)
    env.run(K0_STABILISING, 60, 1.0, Q, R)
    d = env.run(K0_STABILISING, 60, 1.0, Q, R)
    assert d.sign_changed.any()  # measurement/process noise near the target


def test_environment_protocol_drives_core_learn():
    from robustlmi.learning import Environment, learn
    from robustlmi.options import DataOptions, UpdateOptions

    env = GlucoseEnvironment(P, 2, seed=SEED)
    assert isinstance(env, Environment)
    assert env.true_A is None
    h = learn(env, K0_STABILISING, Q, R, n_iterations=3, n_intervals=10, T=1.0,
              update_options=UpdateOptions(method="fixed"),
              data_options=DataOptions(drop_saturated=False))
    assert len(h.records) == 3 and env.time() == pytest.approx(30.0)


# ---------------------------------------------------------------------------- metrics
def test_kovatchev_reference_values():
    rl, rh = kovatchev_risk([112.5, 70.0, 250.0])
    f = 1.509 * (np.log([70.0, 250.0]) ** 1.084 - 5.381)
    assert rl[0] == pytest.approx(0.0, abs=1e-3) and rh[0] == pytest.approx(0.0, abs=1e-3)
    assert rl[1] == pytest.approx(10 * f[0] ** 2) and rh[1] == 0.0
    assert rh[2] == pytest.approx(10 * f[1] ** 2) and rl[2] == 0.0


def test_kovatchev_risk_published_properties():
    """The scale's published anchors: risk 0 at about 112.5 mg/dL, about 100 at 20 and at
    600 mg/dL, low risk only below and high risk only above the centre."""
    rl, rh = kovatchev_risk([20.0, 112.5, 600.0, 80.0, 160.0])
    assert rl[0] == pytest.approx(100.0, abs=0.5) and rh[0] == 0.0
    assert rh[2] == pytest.approx(100.0, abs=0.5) and rl[2] == 0.0
    assert rl[1] + rh[1] < 1e-5
    assert rl[3] > 0 and rh[3] == 0 and rh[4] > 0 and rl[4] == 0


def test_metrics_keys_and_json():
    t = np.arange(0.0, 61.0)
    bg = np.where(t < 10, 60.0, np.where(t < 20, 200.0, 92.0))
    m = glucose_metrics({"t": t, "bg_mg_dl": bg, "u": np.ones_like(t)}, gains=[K0_STABILISING])
    assert REQUIRED_KEYS <= set(m)
    json.dumps(m)
    assert m["minutes_below_70"] == 10.0 and m["minutes_below_54"] == 0.0
    assert m["tar_180_pct"] == pytest.approx(100 * 10 / 60)  # time-weighted over 60 min
    assert m["settling_time_min"] == 20.0
    assert m["gains"] == [[[-0.27, 266.0]]]
    assert settling_time(t, bg, 90.0, until=15.0) is None


# ---------------------------------------------------------------------------- the claims
def test_fasting_nominal_robust_reaches_band_and_never_below_70():
    r = run("fasting", 1, "robust")
    m = r.metrics
    assert REQUIRED_KEYS <= set(m)
    json.dumps(r.summary())
    assert m["stable"] and m["settling_time_min"] is not None
    bg = r.trajectory["bg_mg_dl"]
    after = r.trajectory["t"] >= m["settling_time_min"]
    assert np.all(np.abs(bg[after] - 90.0) <= 10.0)
    assert m["min_bg_mg_dl"] >= 70.0 and m["minutes_below_70"] == 0.0


def test_fasting_nominal_optimal_rl_diverges_with_negative_k2():
    """The paper's claim: optimal RL becomes unstable (reproduced; see docs/glucose.md)."""
    r = run("fasting", 1, "optimal")
    first = r.records[0]
    assert first.P_hat[1, 1] < 0  # P_hat22 < 0 ...
    assert first.K_next[0, 1] < 0  # ... so K2 < 0: positive feedback through chi
    assert not r.metrics["stable"] and r.metrics["diverged"]
    assert r.diverged_at < 30.0
    assert r.metrics["min_bg_mg_dl"] >= 70.0  # BG cannot fall below target in this model


@pytest.mark.parametrize("case", [1, 2, 3, 4])
def test_fasting_robust_stable_in_every_case(case):
    r = run("fasting", case, "robust")
    fixed = run("fasting", case, "fixed")
    m = r.metrics
    assert m["stable"] and not m["diverged"]
    assert m["min_bg_mg_dl"] >= 70.0
    # settling is far faster than the paper's ≈45 min: p1 = 0.2/min alone settles in ln(20)/p1
    assert m["settling_time_min"] <= math.log(20.0) / P.p1 + 1.0 < 45.0
    # every update was refused (saturated data are dropped), so robust RL is the fixed policy
    assert m["n_updates_accepted"] == 0
    assert m["settling_time_min"] == fixed.metrics["settling_time_min"]


@pytest.mark.parametrize("case", [1, 2, 3, 4])
def test_meals_no_hypoglycaemia_and_stable(case):
    m = run("meals", case, "robust").metrics
    assert m["stable"]
    assert m["min_bg_mg_dl"] >= 70.0 and m["minutes_below_70"] == 0.0
    assert len(m["postprandial_peaks_mg_dl"]) == 3


def test_meals_aggressiveness_ordering_as_measured():
    """The paper: case 1 most aggressive, case 4 least. Measured: no robust update is accepted
    in any case, so every case runs K0; insulin differs only through the noise, and the noisier
    cases get *more* insulin, not less. The postprandial peak reduction (against no insulin,
    same noise) is the same in every case to within 0.5 mg/dL."""
    runs = {c: run("meals", c, "robust") for c in (1, 2, 3, 4)}
    refs = {c: run("meals", c, "fixed", zero_k0=True) for c in (1, 2, 3, 4)}
    assert all(r.metrics["n_updates_accepted"] == 0 for r in runs.values())
    mean_u = [runs[c].metrics["mean_insulin"] for c in (1, 2, 3, 4)]
    assert mean_u[0] <= mean_u[3]  # the paper's ordering does not hold
    red = [
        np.mean(
            np.subtract(
                refs[c].metrics["postprandial_peaks_mg_dl"],
                runs[c].metrics["postprandial_peaks_mg_dl"],
            )
        )
        for c in runs
    ]
    assert min(red) > 0  # K0 does lower the meal peaks
    assert max(red) - min(red) < 0.5


def test_every_accepted_robust_gain_is_certified():
    """Default robust runs accept nothing; the keep-saturated variant (the paper's algorithm as
    printed) accepts gains, each with its certificate."""
    runs = [
        run(s, c, ctl, drop)
        for s in ("fasting", "meals")
        for c in (1, 2, 3, 4)
        for ctl, drop in (("robust", None), ("robust-frequent", None), ("robust", False))
    ]
    accepted = [rec for r in runs for rec in r.accepted]
    assert accepted
    for rec in accepted:
        assert rec.status == "certified" and rec.decay_rate > 0


def test_saturated_data_break_the_certificate_silently():
    """Fed saturated intervals (the paper's algorithm as printed), robust RL accepts gains
    whose certificate is false on the true plant, linearised at the target, for the true value
    kernel of the gain it updated (meal day, case 1, seeds 0-2). Measured: 66 accepted gains,
    50 false certificates, in every seed; the thresholds leave that margin. Whether the loop then
    diverges is one chaotic trajectory (it did with earlier package versions and does not with
    today's), so it is reported by the study script, not pinned here; the linear construction
    in ``test_saturation.py`` shows the strong form (a certified gain that is unstable)."""
    from robustlmi import analysis

    A, B = linearized_A(P), P.B
    settings = ControllerSettings(drop_saturated=False, saturation_certificate=False,
                                  sign_constraints=False)
    for seed in (0, 1, 2):
        r = simulate("meals", 1, "robust", seed=seed, settings=settings)
        accepted = r.accepted
        assert len(accepted) >= 10
        assert np.mean([rec.saturated_share for rec in accepted]) > 0.5
        assert all(rec.decay_rate > 0 and rec.status for rec in accepted)
        false = 0
        for rec in accepted:
            P_true = analysis.value_kernel(A, B, rec.K, Q, R)
            residual = analysis.certificate_residual(A, B, rec.K_next, P_true, rec.decay_rate)
            false += residual > 1e-7 * np.abs(P_true).max()
        assert false >= len(accepted) / 2, (seed, false, len(accepted))


def test_frequent_mode_runs_and_never_leaves_orthant_without_noise():
    r = run("fasting", 1, "robust-frequent")
    assert r.metrics["stable"] and r.metrics["n_orthant_exits"] == 0
    assert run("meals", 4, "robust-frequent").metrics["stable"]


def test_every_controller_runs_and_serialises():
    for controller in CONTROLLERS:
        r = run("fasting", 3, controller)
        json.dumps(r.summary())
    with pytest.raises(ValueError):
        simulate("fasting", 1, "bogus")
    with pytest.raises(ValueError):
        simulate("fasting", 5, "robust")


# ---------------------------------------------------------------------------- speed and CLI
def test_24h_meal_day_runs_every_update():
    """A whole meal day with learning attempts one update per 10-minute window (its wall time
    is measured by ``benchmarks/bench.py``, never asserted here)."""
    r = simulate("meals", 4, "robust", seed=1)
    assert r.metrics["n_updates_attempted"] == 24 * 60 // 10
    assert r.wall_time > 0


def test_cli_writes_json_and_plot(tmp_path, capsys):
    from robustlmi.apps.glucose_cli import main

    js, png = tmp_path / "m.json", tmp_path / "m.png"
    assert (
        main(
            [
                "--scenario",
                "fasting",
                "--case",
                "2",
                "--controller",
                "robust",
                "--hours",
                "1",
                "--json",
                str(js),
                "--plot",
                str(png),
                "--no-progress",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "wall time" in out
    data = json.loads(js.read_text())
    assert REQUIRED_KEYS <= set(data) and data["case"] == 2
    assert png.stat().st_size > 1000
    assert main(["--scenario", "meals", "--meals", "10:-5", "--no-progress"]) == 2
    with pytest.raises(SystemExit):
        main(["--case", "7"])


def test_reproduction_claims_name_the_missing_rows():
    from robustlmi.apps.glucose_reproduction import claims
    from robustlmi.exceptions import InvalidInputError

    with pytest.raises(InvalidInputError, match="rows must hold .* missing: robust, optimal"):
        claims([])


def test_reproduction_script_writes_figures_and_summary(tmp_path):
    from robustlmi.apps import glucose_reproduction as mod

    docs = tmp_path / "docs"
    assert mod.main(["--out", str(tmp_path), "--jobs", "2", "--docs", str(docs)]) == 0
    for name in mod.gp.FIGURE_NAMES.values():
        assert (tmp_path / name).stat().st_size > 1000
        # --docs shows the same run's figures on the docs page
        assert (docs / f"glucose-{name}").read_bytes() == (tmp_path / name).read_bytes()
    assert (docs / "glucose_reproduction.md").read_text().startswith("<!-- written by:")
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert len(summary["runs"]) == 2 * 4 * 6 + 4
    assert "| statement | paper | measured |" in (tmp_path / "summary.md").read_text()
