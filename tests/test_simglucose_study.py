"""Tests of the simglucose cohort study (:mod:`robustlmi.apps.simglucose_study`, cohort part)
and the bridge options it uses: the two readings of the unit of ``u``, the basal-only and PID
baselines, the glycaemic metrics against Kovatchev's published formulas on constructed traces,
the consensus-target count, the PID tuning rule, the meal scenarios and the cohort names.

Skipped when simglucose is not installed, except in CI (``CI`` set), which installs it. Short
horizons and single patients only.
"""

from __future__ import annotations

import datetime
import importlib
import math
import os

import numpy as np
import pytest

simglucose = (importlib.import_module("simglucose") if os.environ.get("CI")
              else pytest.importorskip("simglucose"))

from robustlmi.apps import simglucose_bridge as sb  # noqa: E402
from robustlmi.apps import simglucose_study as ss  # noqa: E402
from robustlmi.exceptions import InvalidInputError  # noqa: E402
from robustlmi.models.glucose import DEFAULT_MEALS, K0_STABILISING, GlucoseParameters  # noqa: E402

V = GlucoseParameters().V  # the paper's volume, 2730


# ---------------------------------------------------------------------------- unit readings
def test_dose_per_volume_reading_scales_the_pump_rate_by_V_exactly():
    """Same patient, same u: the pump's rise above basal is V times larger in the
    "dose-per-volume" reading than in the literal "plasma" one, and each inverts."""
    plasma = sb.insulin_calibration("adolescent#003", "plasma")
    volume = sb.insulin_calibration("adolescent#003", "dose-per-volume")
    assert volume.volume == V == 2730.0 and plasma.volume == 1.0
    assert (plasma.basal_rate, plasma.gain) == (volume.basal_rate, volume.gain)
    for u in (0.0, 1e-4, 0.37, 5.0):
        # exact up to the rounding of subtracting the basal rate again
        assert volume.rate(u) - volume.basal_rate == pytest.approx(
            V * (plasma.rate(u) - plasma.basal_rate), rel=1e-9, abs=0.0)
        assert plasma.rate(u) == pytest.approx(plasma.basal_rate + u / plasma.gain, rel=1e-15)
        assert volume.u_of_rate(volume.rate(u)) == pytest.approx(u, rel=1e-12, abs=1e-15)
    # a different V is honoured
    assert sb.insulin_calibration("adolescent#003", "dose-per-volume", 100.0).volume == 100.0


def test_environment_pump_follows_its_reading_under_K0():
    """Closed loop under K0 in each reading: every minute's pump rate is basal + volume u / c
    with the minute's u, and the default reading is "dose-per-volume"."""
    assert sb.DEFAULT_INSULIN_UNITS == "dose-per-volume"
    for units, factor in (("plasma", 1.0), ("dose-per-volume", V)):
        env = sb.SimglucoseEnvironment("child#002", seed=1, sensor_noise=1.0,
                                       insulin_units=units)
        env.run(K0_STABILISING, 30, 1.0, np.eye(2), np.eye(1))
        tr = env.finish()
        cal = env.calibration
        assert np.any(tr["u"][:-1] > 0)
        assert np.allclose(tr["rate_U_per_min"][:-1],
                           cal.basal_rate + factor * tr["u"][:-1] / cal.gain, rtol=1e-13,
                           atol=0.0)


def test_unknown_insulin_units_names_the_argument():
    with pytest.raises(InvalidInputError, match="insulin_units"):
        sb.insulin_calibration("adult#001", "mU/L")
    with pytest.raises(InvalidInputError, match="insulin_units"):
        sb.SimglucoseEnvironment("adult#001", insulin_units="plasm")
    with pytest.raises(InvalidInputError, match="volume"):
        sb.insulin_calibration("adult#001", "dose-per-volume", -1.0)


# ---------------------------------------------------------------------------- baselines
def test_basal_only_delivers_exactly_basal():
    meals = ((20.0, 50.0),)
    run = sb.simulate("adolescent#001", "basal-only", hours=2, meals=meals, sensor_noise=1.0)
    rate = run.trajectory["rate_U_per_min"][:-1]
    assert rate.size == 120 and np.all(rate == run.calibration.basal_rate)
    assert run.metrics["insulin_U"] == pytest.approx(120 * run.calibration.basal_rate,
                                                     rel=1e-12)
    # the meal is eaten: glucose rises with nothing to answer it
    assert run.metrics["max_bg_mg_dl"] > run.trajectory["bg_mg_dl"][0] + 20


def test_pid_baseline_applies_simglucose_pid_law():
    """The PID baseline's rate, recomputed from its CGM trace with the published PID law of
    simglucose's controller (no basal term, clipped at 0, derivative from the first
    reading), for the example gains and a tuned set."""
    for gains in (sb.PID_EXAMPLE_GAINS, sb.PIDGains(P=3e-4, I=1e-6, D=1e-2, target=130.0)):
        run = sb.simulate("child#001", "pid", hours=3, meals=((30.0, 40.0),), sensor_noise=1.0,
                          seed=4, pid_gains=gains)
        cgm, rate = run.trajectory["cgm_mg_dl"], run.trajectory["rate_U_per_min"]
        n = rate.size - 1
        err = cgm[:n] - gains.target
        integral = np.concatenate([[0.0], np.cumsum(err)[:-1]])
        previous = np.concatenate([[cgm[0]], cgm[:n - 1]])
        expected = np.maximum(0.0, gains.P * err + gains.I * integral
                              + gains.D * (cgm[:n] - previous))
        assert np.allclose(rate[:n], expected, rtol=1e-12, atol=1e-15)
        assert run.metrics["bounded"] and n == 180


# ---------------------------------------------------------------------------- metrics
def _kovatchev_mmol(bg_mg_dl: float) -> tuple[float, float]:
    """Kovatchev's original risk in mmol/L (Diabetes Care 1997): f = 1.794 ((ln BG)^1.026
    - 1.861), r = 10 f², an independent form of the mg/dL formula the study uses."""
    f = 1.794 * (math.log(bg_mg_dl / 18.0) ** 1.026 - 1.861)
    r = 10.0 * f * f
    return (r, 0.0) if f < 0 else (0.0, r)


def test_metrics_on_a_constructed_trace():
    """Minutes at fixed levels: the shares of time are known exactly, the risk indices agree
    with Kovatchev's mmol/L form (to the 1 % that separates the two published constants)."""
    levels = [(40, 50.0), (30, 65.0), (200, 120.0), (50, 200.0), (80, 300.0)]  # (minutes, BG)
    bg = np.concatenate([np.full(n, v) for n, v in levels] + [np.array([45.0])])
    t = np.arange(bg.size, dtype=float)  # the last sample carries no time
    total = sum(n for n, _ in levels)
    m = ss.cohort_metrics(t, bg, insulin_U=12.0)
    assert m["below_70_pct"] == pytest.approx(100 * 70 / total)
    assert m["below_54_pct"] == pytest.approx(100 * 40 / total)
    assert m["tir_pct"] == pytest.approx(100 * 200 / total)
    assert m["above_180_pct"] == pytest.approx(100 * 130 / total)
    assert m["above_250_pct"] == pytest.approx(100 * 80 / total)
    assert m["days"] == pytest.approx(total / 1440) and m["min_bg"] == 45.0
    assert m["insulin_U_per_day"] == pytest.approx(12.0 * 1440 / total)
    lbgi = sum(n * _kovatchev_mmol(v)[0] for n, v in levels) / total
    hbgi = sum(n * _kovatchev_mmol(v)[1] for n, v in levels) / total
    assert m["lbgi"] == pytest.approx(lbgi, rel=0.02)
    assert m["hbgi"] == pytest.approx(hbgi, rel=0.02)
    assert m["lbgi"] > 0 and m["hbgi"] > 0


def test_metrics_bad_input_names_the_argument():
    with pytest.raises(InvalidInputError, match="t and bg"):
        ss.cohort_metrics([0.0, 1.0], [100.0], 0.0)


def _row(patient, tir, b70, b54, controller="fixed", cohort="adults", units="plasma"):
    return {"cohort": cohort, "patient": patient, "controller": controller,
            "insulin_units": units, "tir_pct": tir, "below_70_pct": b70, "below_54_pct": b54,
            "above_180_pct": 100 - tir - b70, "above_250_pct": 0.0, "lbgi": 0.0, "hbgi": 0.0,
            "insulin_U_per_day": 40.0, "stopped": False, "n_accepted": 0, "days": 1.0}


def test_consensus_target_count_on_constructed_patients():
    """Per patient (mean over its days) TIR > 70 %, < 4 % below 70, < 1 % below 54, each
    strict: of these five patients only p1 (two days averaging to 75 / 2 / 0.5) and p5
    meet all three."""
    rows = [_row("p1", 80.0, 1.0, 0.0), _row("p1", 70.0, 3.0, 1.0),  # mean 75, 2, 0.5
            _row("p2", 70.0, 0.0, 0.0),  # TIR not above 70
            _row("p3", 90.0, 4.0, 0.0),  # 4 % below 70
            _row("p4", 90.0, 3.0, 1.0),  # 1 % below 54
            _row("p5", 99.0, 0.5, 0.1)]
    assert [ss.meets_consensus(*v) for v in ((75, 2, 0.5), (70, 0, 0), (90, 4, 0),
                                             (90, 3, 1), (99, 0.5, 0.1))] == \
        [True, False, False, False, True]
    lines = ss.cohort_table(rows, ["adults"], ["fixed"], "plasma")
    cells = [c.strip() for c in lines[2].split("|")]
    assert cells[12] == "2/5"
    # TIR: mean over the six days, range over the five patient means (75, 70, 90, 90, 99)
    assert cells[3] == "6 (0)" and cells[4] == "83.2 [70.0, 99.0]"
    # a row of the other reading is not counted in this reading's table
    other = ss.cohort_table(rows + [_row("p6", 99.0, 0.0, 0.0, units="dose-per-volume")],
                            ["adults"], ["fixed"], "plasma")
    assert other == lines


def test_pid_tuning_rule_on_constructed_grid():
    grid = [{"tir_pct": 90.0, "below_70_pct": 5.0, "stopped": False, "pid": {"P": 1}},
            {"tir_pct": 80.0, "below_70_pct": 1.0, "stopped": False, "pid": {"P": 2}},
            {"tir_pct": 80.0, "below_70_pct": 0.5, "stopped": False, "pid": {"P": 3}},
            {"tir_pct": 95.0, "below_70_pct": 0.0, "stopped": True, "pid": {"P": 4}}]
    assert ss.choose_pid(grid)["pid"] == {"P": 3}  # best eligible TIR, tie to less < 70
    assert ss.choose_pid(grid[:1])["pid"] == {"P": 1}  # none eligible: least below 70
    with pytest.raises(InvalidInputError, match="rows"):
        ss.choose_pid([])
    assert len(ss.pid_grid()) == np.prod([len(v) for v in ss.PID_GRID.values()])


# ---------------------------------------------------------------------------- cohorts, meals
def test_cohort_names_are_simglucose_patients():
    """Each cohort holds ten distinct patients of simglucose's parameter table with the
    cohort's prefix, and their body weights order as the cohorts do (children < adolescents <
    adults, on average)."""
    import pandas as pd
    from simglucose.patient.t1dpatient import PATIENT_PARA_FILE

    table = pd.read_csv(PATIENT_PARA_FILE).set_index("Name")
    prefix = {"adults": "adult#", "adolescents": "adolescent#", "children": "child#"}
    weights = {}
    for cohort, names in ss.COHORTS.items():
        assert len(set(names)) == 10 and set(names) <= set(table.index)
        assert all(n.startswith(prefix[cohort]) for n in names)
        assert set(names) == {n for n in table.index if n.startswith(prefix[cohort])}
        weights[cohort] = table.loc[list(names), "BW"].mean()
    assert weights["children"] < weights["adolescents"] < weights["adults"]
    assert sb.SimglucoseEnvironment("child#007").patient.name == "child#007"


def test_scenario_meals_match_simglucose_random_scenario():
    """The meals of seed s are the day simglucose's RandomScenario draws for that seed: what
    it serves minute by minute from 06:00 to midnight when started at 06:00, shifted to
    minutes from 06:00 (meals it draws before 06:00 move to the end of the simulated day).
    None is the fixed day."""
    assert ss.scenario_meals(None) == tuple((float(t), float(g)) for t, g in DEFAULT_MEALS)
    from simglucose.simulation.scenario_gen import RandomScenario

    six = datetime.datetime(2020, 1, 1, 6, 0)
    for seed in (1, 2, 3):
        scenario = RandomScenario(start_time=six, seed=seed)
        served = []
        for minute in range(18 * 60):  # 06:00 to midnight (at midnight it draws a new day)
            grams = scenario.get_action(six + datetime.timedelta(minutes=minute)).meal
            if grams > 0:
                served.append((float(minute), float(grams)))
        meals = ss.scenario_meals(seed)
        assert [m for m in meals if m[0] < 18 * 60] == served
        assert len(served) >= 2 and all(0 <= t < 1440 for t, _ in meals)
    assert ss.scenario_meals(1) != ss.scenario_meals(2)
    with pytest.raises(InvalidInputError, match="seed"):
        ss.scenario_meals("1")


def test_cohort_specs_run_unit_free_controllers_once():
    specs = ss.build_cohort_specs({"children": ("child#001",)}, [None, 1],
                                  ["basal-only", "pid-tuned", "fixed"],
                                  ["dose-per-volume", "plasma"], 1.0, 0.0,
                                  {"children": {"P": 1e-3, "I": 0.0, "D": 0.0, "target": 140.0}})
    keys = sorted((s["scenario"] or 0, s["controller"], s["insulin_units"] or "")
                  for s in specs)
    assert keys == sorted((sc, c, u) for sc in (0, 1) for c, u in (
        ("basal-only", ""), ("pid-tuned", ""), ("fixed", "dose-per-volume"),
        ("fixed", "plasma")))
    assert all(s["pid"]["P"] == 1e-3 for s in specs if s["controller"] == "pid-tuned")


def test_cohort_fragments_count_the_learners_accepted_updates(tmp_path):
    """Under each table, the accepted updates of every learner with runs in that reading,
    summed over its runs; the sentence that the learners equal K0 appears only where none
    accepted."""
    pytest.importorskip("matplotlib")
    learner = dict(_row("p1", 70.0, 0.0, 0.0, controller="robust", units="plasma"),
                   n_accepted=2)
    rows = [_row("p1", 60.0, 0.0, 0.0, controller="fixed", units="plasma"), learner,
            dict(learner, patient="p2", n_accepted=3),
            _row("p1", 90.0, 2.0, 0.1, controller="fixed", units="dose-per-volume"),
            _row("p1", 90.0, 2.0, 0.1, controller="robust", units="dose-per-volume"),
            _row("p1", 90.0, 2.0, 0.1, controller="direct", units="dose-per-volume")]
    meta = {"command": "python examples/simglucose_cohorts.py --docs x", "cohorts": ["adults"],
            "patients_per_cohort": 2, "scenario_seeds": [], "hours": 24.0,
            "controllers": ["fixed", "robust", "direct"],
            "units": ["dose-per-volume", "plasma"], "sensor_noise": 1.0, "jobs": 1, "runs": 6,
            "wall_time_s": 1.0}
    ss.write_cohort_outputs(rows, {}, meta, tmp_path / "out", tmp_path / "docs")
    plasma = (tmp_path / "docs" / "simglucose-cohorts-plasma.md").read_text()
    volume = (tmp_path / "docs" / "simglucose-cohorts-dose-per-volume.md").read_text()
    assert "all runs of this table: robust RL, general 5.\n" in plasma
    assert "No learner accepted" not in plasma
    assert "robust RL, general 0; direct design 0. No learner accepted an update" in volume


def test_cohort_outputs_write_the_fragments_and_figures(tmp_path):
    """On constructed rows: one fragment per reading (the unit-free rows in both), the PID
    fragment with the chosen gains, each starting with the comment that names the command,
    and one figure per cohort."""
    pytest.importorskip("matplotlib")
    rows = [_row("p1", 80.0, 1.0, 0.0, controller="basal-only", units=None),
            _row("p1", 60.0, 0.0, 0.0, controller="fixed", units="plasma"),
            _row("p1", 90.0, 2.0, 0.1, controller="fixed", units="dose-per-volume")]
    chosen = {"pid": {"P": 3e-4, "I": 0.0, "D": 0.0, "target": 140.0}, "tir_pct": 70.0,
              "below_70_pct": 1.0}
    tuning = {"adults": {"patient": "adult#001", "grid": [chosen], "chosen": chosen,
                         "eligible": 1, "example": {"tir_pct": 50.0, "below_70_pct": 9.0}}}
    meta = {"command": "python examples/simglucose_cohorts.py --docs x", "cohorts": ["adults"],
            "patients_per_cohort": 1, "scenario_seeds": [], "hours": 24.0,
            "controllers": ["basal-only", "fixed"], "units": ["dose-per-volume", "plasma"],
            "sensor_noise": 1.0, "jobs": 1, "runs": 3, "wall_time_s": 1.0}
    paths = ss.write_cohort_outputs(rows, tuning, meta, tmp_path / "out", tmp_path / "docs")
    names = sorted(p.name for p in paths if p.parent.name == "docs")
    assert names == ["simglucose-cohort-adults.png", "simglucose-cohorts-dose-per-volume.md",
                     "simglucose-cohorts-plasma.md", "simglucose-pid-tuning.md"]
    for reading, tir in (("dose-per-volume", "90.0"), ("plasma", "60.0")):
        text = (tmp_path / "docs" / f"simglucose-cohorts-{reading}.md").read_text()
        assert text.startswith("<!-- written by: python examples/simglucose_cohorts.py")
        assert "| adults | basal only | 1 (0) | 80.0 [80.0, 80.0]" in text
        assert f"| adults | fixed K0 | 1 (0) | {tir} [{tir}, {tir}]" in text
    pid = (tmp_path / "docs" / "simglucose-pid-tuning.md").read_text()
    assert "| adults | adult#001 | 1/1 | 0.0003 | 0 | 0 | 70.0 | 1.00 | 50.0 | 9.00 |" in pid
    assert (tmp_path / "out" / "simglucose-cohort-adults.png").stat().st_size > 0
