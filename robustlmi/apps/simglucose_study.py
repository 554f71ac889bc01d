"""Robust RL with certified updates on simglucose's adult virtual patients (docs/simglucose.md).

The glucose study's learning configuration (off-policy critic, sum-of-sinusoids probing
``|p| <= 2`` µIU/mL, saturation certificate ``saturation=(0, inf)``, sign constraints
``K1 <= 0``, ``K2 >= 0``, ``T = 1`` min, ``N = 10``) runs through the optional simglucose bridge
(:mod:`robustlmi.apps.simglucose_bridge`) on the UVA/Padova adult patients, for one day
with three meals, beside the direct data-driven design on the same windows (controller
``"direct"``, errata E23), next to the fixed initial policy ``K0`` and simglucose's own basal-bolus
controller on the same meals and sensor noise. Every accepted gain is checked on the patient:
from the state of acceptance it is held fixed for the next hours (same meals and noise, and at
rest) and compared with ``K0`` from the same state.

Configurations: ``main`` (the learner's origin at the paper's 90 mg/dL, CGM noise
``--sensor-noise``), and variants that change one premise at a time: no sensor noise; the
origin at the patient's own basal glucose (the only origin that is an equilibrium with
``u >= 0``); both; both with the data buffer (``accumulate=True``).

The learning study runs the literal (``"plasma"``) reading of the unit of ``u``. The second
part of this module is the cohort study (:func:`cohort_main`, ``examples/simglucose_cohorts.py``):
all three cohorts, the random meal scenario and the fixed day, both readings of ``u``, and the
baselines (basal only, basal-bolus, simglucose's PID with its example gains and tuned per
cohort), with the consensus glycaemic metrics.

Writes ``summary.md``, ``summary.json`` and ``simglucose_study.png`` under ``--out`` (default
``out/simglucose``) and prints the wall time; with ``--docs docs/results`` also the Markdown
fragments that ``docs/simglucose.md`` includes. Needs simglucose
(``pip install "robustlmi[simglucose]"``). Usage::

    python examples/simglucose_study.py --jobs 2 --out out/simglucose
    python examples/simglucose_study.py --jobs 2 --out out/simglucose --docs docs/results
    python examples/simglucose_study.py --quick          # smoke run, about 20 s
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from robustlmi.apps.glucose_study import (
    ROBUST_MODES,
)
from robustlmi.apps.reporting import format_cell as _f
from robustlmi.apps.reporting import json_safe, parallel_map, results_fragment_header
from robustlmi.apps.runner import add_resume_argument, journaled_map
from robustlmi.apps.simglucose_bridge import (
    ADULT_PATIENTS,
    LEARNING_SETTINGS,
    PID_EXAMPLE_GAINS,
    simulate,
)
from robustlmi.models.glucose import (
    DEFAULT_MEALS,
    HYPER_MG_DL,
    HYPO_MG_DL,
    K0_STABILISING,
    SEVERE_HYPER_MG_DL,
    SEVERE_HYPO_MG_DL,
    kovatchev_risk,
    sample_hold_weights,
)

__all__ = [
    # the learning study (main, examples/simglucose_study.py)
    "OUTCOME_HOURS",
    "LEARNERS",
    "CONFIGURATIONS",
    "build_specs",
    "run_one",
    "main",
    # the cohort study (cohort_main, examples/simglucose_cohorts.py)
    "COHORTS",
    "UNIT_FREE_CONTROLLERS",
    "COHORT_CONTROLLERS",
    "PID_GRID",
    "PID_TRAINING_SEED",
    "PID_MAX_BELOW_70_PCT",
    "CONSENSUS_TARGETS",
    "scenario_meals",
    "cohort_metrics",
    "meets_consensus",
    "build_cohort_specs",
    "run_cohort_one",
    "pid_grid",
    "choose_pid",
    "tune_pid",
    "cohort_table",
    "write_cohort_outputs",
    "cohort_main",
]

#: Hours each accepted gain is held fixed on the patient from the state of acceptance (the
#: default of ``--outcome-hours``).
OUTCOME_HOURS = 4.0
#: The learners: the robust modes ``robust``, ``robust-frequent``, ``robust-vertex``,
#: ``robust-entrywise``, and the direct data-driven design ``direct`` (errata E23).
LEARNERS = (*ROBUST_MODES, "direct")
_MODES = {**ROBUST_MODES, "direct": "direct"}
#: Marker of each learner's accepted gains in the figure.
_MARKERS = {"robust": "o", "robust-frequent": "^", "robust-vertex": "s", "robust-entrywise": "D",
            "direct": "x"}
_LABELS = {"fixed": "fixed K0", "robust": "robust RL, general", "robust-frequent":
           "robust RL, frequent", "robust-vertex": "robust RL, vertex",
           "robust-entrywise": "robust RL, entrywise", "direct": "direct design",
           "basal-bolus": "simglucose basal-bolus"}

#: The configurations of the learning study, ``label -> (controllers, origin, sensor_noise,
#: overrides)``: the learner's origin ``None`` (the paper's 90 mg/dL) or ``"basal"`` (the
#: patient's basal glucose), the CGM noise ``None`` (the value of ``--sensor-noise``) or a
#: value in mg/dL, and options that change ``LEARNING_SETTINGS``.
CONFIGURATIONS: dict[str, tuple[tuple[str, ...], float | str | None, float | None, dict]] = {
    "main": (("fixed", *LEARNERS, "basal-bolus"), None, None, {}),
    "noise-free": (("fixed", *LEARNERS, "basal-bolus"), None, 0.0, {}),
    "basal target": (("fixed", *LEARNERS), "basal", None, {}),
    "basal target, noise-free": (("fixed", *LEARNERS), "basal", 0.0, {}),
    "basal target, noise-free, data buffer": (LEARNERS, "basal", 0.0, {"accumulate": True}),
}


def run_one(spec: dict) -> dict:
    """One run of the learning study, as a compact JSON-safe row.

    Parameters
    ----------
    spec : dict
        ``config, patient, seed, controller, target, sensor_noise, overrides, hours,
        outcome_hours`` and ``keep_trace`` (keep the BG trace for the figure), as
        :func:`build_specs` makes them; optionally ``insulin_units`` (default ``"plasma"``,
        the literal reading of the unit of ``u``).

    Returns
    -------
    dict
        Identity, learning counts, gains, per-gain outcomes, metrics and timing.

    Raises
    ------
    InvalidInputError
        If the spec's controller or hours are not valid
        (:func:`robustlmi.apps.simglucose_bridge.simulate` checks them).
    ImportError
        If simglucose is not installed.

    Notes
    -----
    Sets the process's warning filters to ignore ``DeprecationWarning`` and ``UserWarning``
    (simglucose's), as the study's workers do.

    Examples
    --------
    A run needs simglucose and simulates the patient for ``hours``:

    >>> spec = build_specs(["adult#001"], [0], 1.0, 1.0, 1.0, variants=False)[0]
    >>> row = run_one(spec)  # doctest: +SKIP
    >>> row["controller"], row["metrics"]["bounded"]  # doctest: +SKIP
    ('fixed', True)

    A controller the bridge does not know is refused before any simulation:

    >>> run_one({**spec, "controller": "pid-tuned"})  # doctest: +ELLIPSIS
    Traceback (most recent call last):
        ...
    robustlmi.exceptions.InvalidInputError: controller must be one of (...), got 'pid-tuned'
    """
    warnings.filterwarnings("ignore", category=DeprecationWarning)  # simglucose's pkg_resources
    warnings.filterwarnings("ignore", category=UserWarning)
    settings = LEARNING_SETTINGS.with_options(**spec["overrides"])
    controller = spec["controller"]
    learning = controller in LEARNERS
    run = simulate(spec["patient"], controller, seed=spec["seed"], hours=spec["hours"],
                   sensor_noise=spec["sensor_noise"], settings=settings,
                   target_mg_dl=spec["target"],
                   outcome_hours=spec["outcome_hours"] if learning else None,
                   # the learning study's tables are of the literal reading (§4 of the page)
                   insulin_units=spec.get("insulin_units", "plasma"))
    m = run.metrics
    keys = ("min_bg_mg_dl", "max_bg_mg_dl", "minutes_below_70", "minutes_below_54",
            "tir_70_180_pct", "tar_180_pct", "lbgi", "hbgi", "mean_insulin", "insulin_U",
            "basal_insulin_U", "bounded", "diverged_at_min", "learning_error",
            "postprandial_peaks_mg_dl", "duration_min")
    row = {
        **{k: spec[k] for k in ("config", "patient", "seed", "controller", "sensor_noise",
                                "hours")},
        "target": "basal" if spec["target"] == "basal" else 90.0,
        "target_mg_dl": m["target_mg_dl"],
        "basal_glucose_mg_dl": m["basal_glucose_mg_dl"],
        "days": spec["hours"] / 24.0,
        "n_attempted": m["n_updates_attempted"],
        "n_accepted": m["n_updates_accepted"],
        "status_counts": m["update_status_counts"],
        "n_orthant_exits": m["n_orthant_exits"],
        "gain_times_min": m["gain_times_min"],
        "gains": [np.asarray(K).ravel().tolist() for K in m["gains"]],
        "decay_rates": m["decay_rates"],
        "all_certified": m["all_certified"],
        "K1_range": m["K1_range"],
        "K2_range": m["K2_range"],
        "median_lambda_min": m["median_lambda_min"],
        "median_beta": m["median_beta"],
        "direct_checks": [{k: c[k] for k in ("identified", "rho", "rho_tolerated",
                                             "premise_holds", "widest_entry") if k in c}
                          for c in run.direct_checks],
        "outcomes": [
            {k: o[k] for k in ("time_min", "K", "bounded", "hypo", "diverged", "min_bg_mg_dl",
                               "max_bg_mg_dl", "minutes_below_70", "rest_min_bg_mg_dl",
                               "rest_diverged", "reference_min_bg_mg_dl",
                               "reference_max_bg_mg_dl", "reference_minutes_below_70",
                               "decay_rate", "mode")}
            for o in run.outcomes
        ],
        "metrics": {k: m[k] for k in keys},
        "calibration": {"basal_rate_U_per_min": run.calibration.basal_rate,
                        "gain_uIU_per_mL_per_U_per_min": run.calibration.gain,
                        "basal_insulin_uIU_per_mL": run.calibration.basal_insulin},
        "wall_time_s": run.wall_time,
        "outcome_check_time_s": m["outcome_check_time_s"],
    }
    if spec.get("keep_trace"):
        tr = run.trajectory
        row["trace"] = {"t": tr["t"][::5].tolist(), "bg": tr["bg_mg_dl"][::5].tolist()}
    return json_safe(row)


def build_specs(patients: Sequence[str], seeds: Sequence[int], hours: float,
                sensor_noise: float, outcome_hours: float, variants: bool) -> list[dict]:
    """Every run of the learning study: configurations × patients × seeds × controllers.

    Parameters
    ----------
    patients : sequence of str
        simglucose patient names (``"adult#001"``, ...).
    seeds : sequence of int
        Seeds of the sensor noise and the probing.
    hours : float
        Length of each run, h.
    sensor_noise : float
        CGM noise standard deviation, mg/dL, of the configurations that do not fix their own
        (:data:`CONFIGURATIONS`).
    outcome_hours : float
        How long each accepted gain is held on the patient, h.
    variants : bool
        Every configuration of :data:`CONFIGURATIONS`; ``False``: only ``"main"``.

    Returns
    -------
    list of dict
        One spec of :func:`run_one` per run. The runs of the first patient and seed in the
        main configuration keep their BG trace (``keep_trace``) for the figure.

    Examples
    --------
    >>> specs = build_specs(["adult#001", "adult#002"], [0], 24.0, 1.0, 4.0, variants=False)
    >>> len(specs), specs[0]["controller"], specs[-1]["controller"]
    (14, 'fixed', 'basal-bolus')
    >>> [s["patient"] for s in specs if s["keep_trace"]] == ["adult#001"] * 7
    True
    """
    specs = []
    for config, (controllers, target, noise, overrides) in CONFIGURATIONS.items():
        if not variants and config != "main":
            continue
        for patient in patients:
            for seed in seeds:
                for controller in controllers:
                    specs.append(dict(
                        config=config, patient=patient, seed=seed, controller=controller,
                        target=target, sensor_noise=sensor_noise if noise is None else noise,
                        overrides=overrides, hours=hours, outcome_hours=outcome_hours,
                        keep_trace=(config == "main" and patient == patients[0]
                                    and seed == seeds[0])))
    return specs


def _mean(values):
    values = [v for v in values if v is not None]
    return float(np.mean(values)) if values else None


_METRIC_KEYS = ("min_bg_mg_dl", "max_bg_mg_dl", "tir_70_180_pct", "minutes_below_70", "lbgi",
                "hbgi", "insulin_U")


def _aggregate(rows: list[dict]) -> dict:
    """Per (configuration, controller): learning counts, gain ranges, outcome checks, metrics."""
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["config"], r["controller"]), []).append(r)
    out = {}
    for (config, controller), members in groups.items():
        days = sum(r["days"] for r in members)
        accepted = sum(r["n_accepted"] for r in members)
        outcomes = [o for r in members for o in r["outcomes"]]
        statuses: dict[str, int] = {}
        for r in members:
            for status, count in r["status_counts"].items():
                statuses[status] = statuses.get(status, 0) + count
        gains = np.array([g for r in members for g in r["gains"]]).reshape(-1, 2)
        entry = {
            "config": config, "controller": controller, "runs": len(members),
            "patients": sorted({r["patient"] for r in members}),
            "simulated_days": days, "accepted": accepted,
            "attempted": sum(r["n_attempted"] for r in members),
            "accepted_per_day": accepted / days if days else None,
            "runs_with_an_acceptance": sum(r["n_accepted"] > 0 for r in members),
            "all_certified": all(r["all_certified"] for r in members),
            "status_counts": statuses,
            "K1_range": [min(r["K1_range"][0] for r in members),
                         max(r["K1_range"][1] for r in members)],
            "K2_range": [min(r["K2_range"][0] for r in members),
                         max(r["K2_range"][1] for r in members)],
            "accepted_gains_K1_range": ([float(gains[:, 0].min()), float(gains[:, 0].max())]
                                        if gains.size else None),
            "accepted_gains_K2_range": ([float(gains[:, 1].min()), float(gains[:, 1].max())]
                                        if gains.size else None),
            "median_lambda_min": _mean([r["median_lambda_min"] for r in members]),
            "median_beta": _mean([r["median_beta"] for r in members]),
            "outcomes_checked": len(outcomes),
            "outcomes_unbounded": sum(not o["bounded"] for o in outcomes),
            "outcomes_hypo": sum(bool(o["hypo"]) for o in outcomes),
            "outcome_lowest_bg": min((o["min_bg_mg_dl"] for o in outcomes), default=None),
            "outcome_min_bg_minus_K0": _mean(
                [o["min_bg_mg_dl"] - o["reference_min_bg_mg_dl"] for o in outcomes]),
            "outcome_max_bg_minus_K0": _mean(
                [o["max_bg_mg_dl"] - o["reference_max_bg_mg_dl"] for o in outcomes]),
            "bounded_runs": sum(bool(r["metrics"]["bounded"]) for r in members),
            "lowest_bg": min(r["metrics"]["min_bg_mg_dl"] for r in members),
            "metrics_mean": {k: _mean([r["metrics"][k] for r in members]) for k in _METRIC_KEYS},
        }
        checks = [c for r in members for c in r.get("direct_checks", []) if c["identified"]]
        if controller == "direct":
            entry["direct"] = {
                "windows": sum(len(r.get("direct_checks", [])) for r in members),
                "identified": len(checks),
                "premise_holds": sum(c["premise_holds"] for c in checks),
                "median_rho": float(np.median([c["rho"] for c in checks])) if checks else None,
                "median_rho_tolerated": (float(np.median([c["rho_tolerated"] for c in checks]))
                                         if checks else None),
            }
        out[f"{config}|{controller}"] = entry
    return out


def _range(pair, digits: int = 3) -> str:
    return "–" if pair is None else f"[{_f(pair[0], digits)}, {_f(pair[1], digits)}]"


def _write_summary(rows: list[dict], agg: dict, out: Path, meta: dict) -> list[str]:
    """Write ``summary.json`` and ``summary.md`` (every number computed from the runs).

    Returns the lines of ``summary.md``.
    """
    (out / "summary.json").write_text(
        json.dumps(json_safe({"meta": meta, "aggregates": agg,
                           "runs": [{k: v for k, v in r.items() if k != "trace"}
                                    for r in rows]}), indent=1), encoding="utf-8")
    configs = [c for c in CONFIGURATIONS if any(r["config"] == c for r in rows)]
    lines = [
        "# simglucose study: robust RL with certified updates on the UVA/Padova adults",
        "",
        f"Generated by `{meta['command']}` in {meta['wall_time_s']:.0f} s ({meta['jobs']} "
        f"jobs, {meta['cpu_time_s']:.0f} s of simulation in the workers). Patients: "
        f"{', '.join(meta['patients'])}; seeds {meta['seeds']}; {meta['hours']:g} h from "
        "06:00 with meals "
        + ", ".join(f"{t / 60 + 6:g}:00 {g:g} g" if t % 60 == 0 else
                    f"{int(t // 60 + 6)}:{int(t % 60):02d} {g:g} g" for t, g in DEFAULT_MEALS)
        + f". CGM noise σ = {meta['sensor_noise']:g} mg/dL where not noise-free. Learning: "
        "off-policy critic, sum-of-sinusoids probing |p| <= "
        f"{LEARNING_SETTINGS.probing_amplitude:g} µIU/mL, saturation certificate "
        "`saturation=(0, inf)`, sign constraints `K1 <= 0, K2 >= 0`, "
        f"T = {LEARNING_SETTINGS.T:g} min, N = {LEARNING_SETTINGS.n_intervals}, confidence "
        f"{LEARNING_SETTINGS.critic_options.confidence}, "
        f"K0 = {K0_STABILISING.ravel().tolist()}. The direct design (`method=\"direct\"`, "
        "errata E23) runs on the same windows with the same probing, confidence and "
        "saturation certificate and no sign constraints (it cannot impose them); its β "
        "column is the identified ball's radius ρ. Every "
        f"accepted gain is held for {meta['outcome_hours']:g} h from the state of acceptance "
        "(same meals and noise, and at rest).",
        "",
        "## Accepted certified updates",
        "",
        "| configuration | mode | accepted / attempted | per day | runs with an acceptance | "
        "all certified | accepted K1 range | accepted K2 range | mean median λ_min(P̂) | "
        "mean median β (direct: ρ) | statuses |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for config in configs:
        for controller in LEARNERS:
            e = agg.get(f"{config}|{controller}")
            if e is None:
                continue
            counts = ", ".join(f"{k} {v}" for k, v in sorted(e["status_counts"].items()))
            lines.append(
                f"| {config} | {_MODES[controller]} | {e['accepted']}/{e['attempted']} | "
                f"{_f(e['accepted_per_day'])} | {e['runs_with_an_acceptance']}/{e['runs']} | "
                f"{_f(e['all_certified'])} | {_range(e['accepted_gains_K1_range'])} | "
                f"{_range(e['accepted_gains_K2_range'])} | {_f(e['median_lambda_min'])} | "
                f"{_f(e['median_beta'])} | {counts} |")
    premise = [agg[f"{config}|direct"] for config in configs
               if "direct" in agg.get(f"{config}|direct", {})]
    if premise:
        lines += [
            "",
            "The direct design's premise: with `u >= 0` the sector vertex `Θ = 0` is the open "
            "loop, so a certificate needs the identified ball's radius ρ below the distance to "
            "instability ρ* of `A_hat` (docs/glucose.md). Windows with ρ < ρ*: "
            + "; ".join(
                f"{e['config']} {e['direct']['premise_holds']} of {e['direct']['identified']} "
                f"identified ({e['direct']['windows']} windows; median ρ "
                f"{_f(e['direct']['median_rho'])}, median ρ* "
                f"{_f(e['direct']['median_rho_tolerated'])})" for e in premise) + ".",
        ]
    lines += [
        "",
        "## Accepted gains on the patient (held fixed for the next hours)",
        "",
        "| configuration | mode | gains checked | left the range | BG < 70 | lowest BG | "
        "min BG vs K0 | max BG vs K0 |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for config in configs:
        for controller in LEARNERS:
            e = agg.get(f"{config}|{controller}")
            if e is None or not e["outcomes_checked"]:
                continue
            lines.append(
                f"| {config} | {_MODES[controller]} | {e['outcomes_checked']} | "
                f"{e['outcomes_unbounded']} | {e['outcomes_hypo']} | "
                f"{_f(e['outcome_lowest_bg'], 4)} | "
                f"{_f(e['outcome_min_bg_minus_K0'], 2)} mg/dL | "
                f"{_f(e['outcome_max_bg_minus_K0'], 2)} mg/dL |")
    lines += [
        "",
        "## Glucose metrics (means over patients and seeds)",
        "",
        "| configuration | controller | bounded runs | min BG | lowest BG | max BG | TIR 70–180 % "
        "| min < 70 | LBGI | HBGI | insulin U/day |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for config in configs:
        for controller in ("fixed", *LEARNERS, "basal-bolus"):
            e = agg.get(f"{config}|{controller}")
            if e is None:
                continue
            mm = e["metrics_mean"]
            days = e["simulated_days"] / e["runs"]
            lines.append(
                f"| {config} | {_LABELS[controller]} | {e['bounded_runs']}/{e['runs']} | "
                f"{_f(mm['min_bg_mg_dl'], 4)} | {_f(e['lowest_bg'], 4)} | "
                f"{_f(mm['max_bg_mg_dl'], 4)} | {_f(mm['tir_70_180_pct'], 3)} | "
                f"{_f(mm['minutes_below_70'], 3)} | {_f(mm['lbgi'], 3)} | "
                f"{_f(mm['hbgi'], 3)} | {_f(mm['insulin_U'] / days, 3)} |")
    lines += [
        "",
        "## Per patient (main configuration; TIR %, min–max BG, accepted updates)",
        "",
        "| patient | Gb | "
        + " | ".join(_LABELS[c] for c in ("fixed", *LEARNERS, "basal-bolus")) + " |",
        "| --- " * (len(LEARNERS) + 4) + "|",
    ]
    for patient in meta["patients"]:
        cells = []
        for controller in ("fixed", *LEARNERS, "basal-bolus"):
            members = [r for r in rows if r["config"] == "main" and r["patient"] == patient
                       and r["controller"] == controller]
            if not members:
                cells.append("–")
                continue
            tir = _mean([r["metrics"]["tir_70_180_pct"] for r in members])
            low = min(r["metrics"]["min_bg_mg_dl"] for r in members)
            high = max(r["metrics"]["max_bg_mg_dl"] for r in members)
            cell = f"{tir:.1f} %, {low:.0f}–{high:.0f}"
            if controller in LEARNERS:
                cell += f", {sum(r['n_accepted'] for r in members)} acc."
            cells.append(cell)
        gb = next(f"{r['basal_glucose_mg_dl']:.1f}" for r in rows if r["patient"] == patient)
        lines.append(f"| {patient} | {gb} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "Gb: the patient's basal glucose (its steady state under the basal rate, the origin of "
        "the *basal target* configurations). The main configuration's origin is 90 mg/dL.",
        "",
        "## Insulin calibration and the initial policy's dose",
        "",
        "| patient | basal (U/h) | `c` (µIU/mL per U/min) | `Ib` (µIU/mL) | `Gb` (mg/dL) |",
        "| --- | --- | --- | --- | --- |",
    ]
    for patient in meta["patients"]:
        r = next(r for r in rows if r["patient"] == patient)
        cal = r["calibration"]
        lines.append(
            f"| {patient} | {60 * cal['basal_rate_U_per_min']:.4g} | "
            f"{cal['gain_uIU_per_mL_per_U_per_min']:.1f} | {cal['basal_insulin_uIU_per_mL']:.2f} | "
            f"{r['basal_glucose_mg_dl']:.1f} |")
    fixed = [r for r in rows if r["config"] == "main" and r["controller"] == "fixed"]
    if fixed:
        above = [(r["metrics"]["insulin_U"] - r["metrics"]["basal_insulin_U"]) / r["days"]
                 for r in fixed]
        basal = _mean([r["metrics"]["basal_insulin_U"] / r["days"] for r in fixed])
        lines += [
            "",
            f"In the main configuration `K0` gave on average **{_f(_mean(above), 2)} U/day above "
            f"basal** (at most {_f(max(above), 2)} U/day over the {len(fixed)} runs), against "
            f"{_f(basal, 3)} U/day of basal insulin.",
        ]
    lines += [
        "",
        f"Total wall time: {meta['wall_time_s']:.1f} s on {meta['jobs']} job(s).",
        "",
    ]
    (out / "summary.md").write_text("\n".join(lines), encoding="utf-8")
    return lines


#: ``docs/results`` fragment of each section of ``summary.md`` (by the start of its heading).
_DOC_FRAGMENTS = {
    "Accepted certified updates": "simglucose_updates.md",
    "Accepted gains on the patient": "simglucose_outcomes.md",
    "Glucose metrics": "simglucose_metrics.md",
    "Per patient": "simglucose_patients.md",
    "Insulin calibration": "simglucose_calibration.md",
}


def _write_docs(lines: list[str], folder: Path, meta: dict) -> list[Path]:
    """Write the sections of ``summary.md`` as the fragments ``docs/simglucose.md`` includes.

    Each fragment is one section's body (its heading left to the page) after a header naming
    the command, date, seeds, package versions (simglucose's too) and wall time.
    """
    folder.mkdir(parents=True, exist_ok=True)
    sections: list[tuple[str, list[str]]] = [("", [])]
    for line in lines:
        if line.startswith("## "):
            sections.append((line[3:], []))
        elif not line.startswith("# "):
            sections[-1][1].append(line)
    setting = (f"{len(meta['patients'])} patients, {meta['hours']:g} h per run, CGM noise "
               f"σ = {meta['sensor_noise']:g} mg/dL where not noise-free, configurations: "
               + ", ".join(meta["configurations"]) + ".")
    header = results_fragment_header(
        meta["command"], seeds=meta["seeds"], wall_time_s=meta["wall_time_s"],
        jobs=meta["jobs"], setting=setting,
        packages=("numpy", "scipy", "clarabel", "control", "simglucose"))
    paths = []
    for title, body in sections[1:]:
        name = next((f for key, f in _DOC_FRAGMENTS.items() if title.startswith(key)), None)
        if name is None:
            continue
        body = [line for line in body if not line.startswith("Total wall time")]
        while body and not body[0]:
            body = body[1:]
        path = folder / name
        path.write_text(header + "\n".join(body).rstrip() + "\n", encoding="utf-8")
        paths.append(path)
    return paths


def _figure(rows: list[dict], path: Path) -> Path:
    """BG of the first patient under each controller, TIR per patient, accepted gains."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(10, 10))
    traced = [r for r in rows if "trace" in r]
    for r in traced:
        t = np.asarray(r["trace"]["t"]) / 60.0 + 6.0
        axes[0].plot(t, r["trace"]["bg"], label=_LABELS[r["controller"]], lw=1.2)
    if traced:
        axes[0].set_title(f"{traced[0]['patient']}, main configuration, seed {traced[0]['seed']}")
    axes[0].axhspan(HYPO_MG_DL, HYPER_MG_DL, color="g", alpha=0.08)
    axes[0].set_xlabel("clock time (h)")
    axes[0].set_ylabel("BG (mg/dL)")
    axes[0].legend(fontsize=8)
    patients = sorted({r["patient"] for r in rows if r["config"] == "main"})
    controllers = ("fixed", *LEARNERS, "basal-bolus")
    width = 0.8 / len(controllers)
    for j, controller in enumerate(controllers):
        tir = [_mean([r["metrics"]["tir_70_180_pct"] for r in rows
                      if r["config"] == "main" and r["patient"] == p
                      and r["controller"] == controller]) or 0.0 for p in patients]
        axes[1].bar(np.arange(len(patients)) + j * width, tir, width, label=_LABELS[controller])
    axes[1].set_xticks(np.arange(len(patients)) + 0.4 - width / 2)
    axes[1].set_xticklabels([p.replace("adult", "") for p in patients])
    axes[1].set_ylabel("TIR 70–180 mg/dL (%)")
    axes[1].set_title("time in range per adult patient (main configuration, mean over seeds)")
    axes[1].legend(fontsize=8, ncol=4)
    for r in rows:
        if r["controller"] in LEARNERS and r["gains"]:
            t = np.asarray(r["gain_times_min"]) / 60.0 + 6.0
            K2 = np.asarray(r["gains"])[:, 1]
            axes[2].plot(t, K2, _MARKERS[r["controller"]], ms=4, alpha=0.6)
    axes[2].axhline(K0_STABILISING[0, 1], color="k", lw=0.8, label="K0")
    axes[2].set_xlabel("clock time of acceptance (h)")
    axes[2].set_ylabel("accepted K2")
    legend = ", ".join(f"{_MARKERS[c]} {_MODES[c]}" for c in LEARNERS)
    axes[2].set_title(f"every accepted gain, all configurations ({legend})")
    axes[2].legend(fontsize=8)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    """Run the learning study; write the summary and the figure; return 0.

    The entry point of ``examples/simglucose_study.py``: the runs of :func:`build_specs`
    (learners first) through :func:`run_one`, each appended to ``OUT/runs.jsonl`` as it
    finishes (``--resume`` keeps them), then ``summary.md``, ``summary.json`` and
    ``simglucose_study.png`` under ``--out`` and, with ``--docs DIR``, the fragments that
    ``docs/simglucose.md`` includes.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments (default ``sys.argv[1:]``); ``--help`` lists them.

    Returns
    -------
    int
        0.

    Raises
    ------
    SystemExit
        On a bad command line (argparse's exit status 2).

    Examples
    --------
    From a shell (simglucose needed)::

        python examples/simglucose_study.py --quick
        python examples/simglucose_study.py --jobs 2 --out out/simglucose --docs docs/results

    A bad command line stops before any run:

    >>> main(["--hours", "six"])
    Traceback (most recent call last):
        ...
    SystemExit: 2
    """
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--patients", nargs="+", default=list(ADULT_PATIENTS),
                   help="simglucose patients (default: adult#001 ... adult#010)")
    p.add_argument("--seeds", type=int, default=2, help="seeds 0..N-1 (default 2)")
    p.add_argument("--hours", type=float, default=24.0, help="length of each run (default 24)")
    p.add_argument("--jobs", type=int, default=2, help="parallel jobs (joblib), default 2")
    p.add_argument("--out", default="out/simglucose")
    p.add_argument("--sensor-noise", type=float, default=1.0,
                   help="CGM noise standard deviation, mg/dL (default 1)")
    p.add_argument("--outcome-hours", type=float, default=OUTCOME_HOURS,
                   help="hold each accepted gain this long (default 4)")
    p.add_argument("--no-variants", dest="variants", action="store_false",
                   help="only the main configuration")
    p.add_argument("--quick", action="store_true",
                   help="smoke run: 3 patients, 1 seed, 6 h, main configuration only")
    p.add_argument("--docs", default=None, metavar="DIR",
                   help="also write the Markdown fragments of docs/simglucose.md into DIR "
                        "(docs/results for the committed ones)")
    add_resume_argument(p)
    args = p.parse_args(argv)
    if args.quick:
        args.patients, args.seeds, args.hours, args.variants = (
            list(ADULT_PATIENTS[:3]), 1, 6.0, False)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    seeds = list(range(args.seeds))
    specs = build_specs(args.patients, seeds, args.hours, args.sensor_noise,
                        args.outcome_hours, args.variants)
    # learners first (they take longest), so that the workers finish together
    order = sorted(range(len(specs)), key=lambda k: specs[k]["controller"] not in LEARNERS)
    started = time.perf_counter()
    # each finished run is appended to OUT/runs.jsonl as it finishes (--resume skips them)
    settings = {"patients": args.patients, "seeds": seeds, "hours": args.hours,
                "sensor_noise": args.sensor_noise, "outcome_hours": args.outcome_hours,
                "variants": args.variants}
    done = journaled_map(p, run_one, [specs[k] for k in order], out=out, settings=settings,
                         resume=args.resume, jobs=args.jobs, desc="simglucose runs")
    rows = [None] * len(specs)
    for k, row in zip(order, done, strict=True):
        rows[k] = row
    fig_path = _figure(rows, out / "simglucose_study.png")
    agg = _aggregate(rows)
    wall = time.perf_counter() - started
    command = "python examples/simglucose_study.py " + " ".join(
        sys.argv[1:] if argv is None else argv)
    meta = {
        "command": command.strip(), "patients": args.patients, "seeds": seeds,
        "hours": args.hours, "jobs": args.jobs, "sensor_noise": args.sensor_noise,
        "outcome_hours": args.outcome_hours, "settings": LEARNING_SETTINGS.as_dict("robust"),
        "configurations": {k: {"controllers": v[0], "target": v[1] if v[1] else 90.0,
                               "sensor_noise": args.sensor_noise if v[2] is None else v[2],
                               "overrides": v[3]} for k, v in CONFIGURATIONS.items()
                           if args.variants or k == "main"},
        "wall_time_s": wall,
        "cpu_time_s": float(sum(r["wall_time_s"] + r["outcome_check_time_s"] for r in rows)),
        "python": sys.version.split()[0], "platform": platform.platform(),
        "figure": fig_path.name,
    }
    try:
        from importlib.metadata import version

        meta["simglucose"] = version("simglucose")
    except Exception:  # noqa: BLE001 - metadata is informative only
        meta["simglucose"] = None
    lines = _write_summary(rows, agg, out, meta)
    if args.docs:
        for path in _write_docs(lines, Path(args.docs), meta):
            print(f"docs fragment written: {path}")
    print((out / "summary.md").read_text(encoding="utf-8"))
    print(f"summary and figure written to {out}; wall time {wall:.1f} s")
    return 0


# ============================================================================ cohort study
# The cohort × controller study (docs/simglucose.md §6): every cohort of simglucose, the
# random meal scenario over seeds plus the fixed meal day, both readings of the unit of u,
# and the baselines a diabetes-control engineer compares against. Entry point:
# examples/simglucose_cohorts.py (cohort_main).

#: simglucose's three cohorts of ten virtual patients.
COHORTS: dict[str, tuple[str, ...]] = {
    "adults": tuple(f"adult#{k:03d}" for k in range(1, 11)),
    "adolescents": tuple(f"adolescent#{k:03d}" for k in range(1, 11)),
    "children": tuple(f"child#{k:03d}" for k in range(1, 11)),
}

#: Controllers that do not act through ``u``: the unit reading does not change them, so they
#: run once and appear in the table of each reading.
UNIT_FREE_CONTROLLERS = ("basal-only", "basal-bolus", "pid-example", "pid-tuned")

#: Every controller of the cohort study, in table order (the learners include the direct
#: data-driven design, docs/direct-design.md).
COHORT_CONTROLLERS: list[str] = [*UNIT_FREE_CONTROLLERS, "fixed", *LEARNERS]

_COHORT_LABELS = {**_LABELS, "basal-only": "basal only", "pid-example": "PID, example gains",
                  "pid-tuned": "PID, tuned per cohort", "direct": "direct design"}

#: The PID tuning grid (simglucose's ``PIDController``; P in U/min per mg/dL, I per mg/dL·min,
#: D per mg/dL/min), around simglucose's example gains (0.001, 1e-5, 0.001); see
#: :func:`pid_grid`.
PID_GRID: dict[str, tuple[float, ...]] = {
    "P": (1e-4, 3e-4, 1e-3),
    "I": (0.0, 1e-6, 1e-5),
    "D": (0.0, 1e-3, 1e-2),
}
#: The random meal scenario of the PID tuning runs (not one of the evaluation seeds).
PID_TRAINING_SEED = 1000
#: The tuning rule's hypoglycaemia bound: time below 70 mg/dL under 4 % (consensus target).
PID_MAX_BELOW_70_PCT = 4.0

#: The consensus targets (Battelino et al. 2019) a patient must meet: TIR > 70 %,
#: < 4 % below 70 mg/dL, < 1 % below 54 mg/dL.
CONSENSUS_TARGETS = {"tir_pct": 70.0, "below_70_pct": 4.0, "below_54_pct": 1.0}


def scenario_meals(seed: int | None) -> tuple[tuple[float, float], ...]:
    """The meals of one day, as ``(minutes from 06:00, grams)``.

    Parameters
    ----------
    seed : int or None
        Seed of simglucose's ``RandomScenario`` (breakfast, lunch and dinner with probability
        0.95, three snacks with 0.3, random times and sizes); ``None``: the fixed meal day
        ``DEFAULT_MEALS`` (07:00 50 g, 12:00 70 g, 18:30 80 g).

    Returns
    -------
    tuple of (float, float)
        The day ``RandomScenario(seed)`` draws when it is created (its ``scenario``, which it
        serves from a 06:00 start until midnight), as minutes from 06:00; a meal it draws
        before 06:00 (breakfast may come from 05:00) is eaten at the end of the simulated
        day. Meals of 0 g are left out.

    Raises
    ------
    InvalidInputError
        If ``seed`` is not an int or None.
    ImportError
        If ``seed`` is an int and simglucose is not installed.

    Examples
    --------
    The fixed meal day (no simglucose needed):

    >>> scenario_meals(None)
    ((60.0, 50.0), (360.0, 70.0), (750.0, 80.0))
    >>> scenario_meals("1")
    Traceback (most recent call last):
        ...
    robustlmi.exceptions.InvalidInputError: seed must be an int or None, got '1'
    """
    from robustlmi.exceptions import InvalidInputError

    if seed is None:
        return tuple((float(t), float(g)) for t, g in DEFAULT_MEALS)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise InvalidInputError(f"seed must be an int or None, got {seed!r}")
    import datetime as _dt

    from simglucose.simulation.scenario_gen import RandomScenario

    scenario = RandomScenario(start_time=_dt.datetime(2020, 1, 1), seed=int(seed)).scenario
    meals = [(float((t - 360.0) % 1440.0), float(g))
             for t, g in zip(scenario["meal"]["time"], scenario["meal"]["amount"], strict=True)
             if g > 0]
    return tuple(sorted(meals))


def cohort_metrics(t, bg, insulin_U: float) -> dict:
    """The glycaemic metrics of one run, from its glucose trace.

    Each sample stands for the time until the next one (the last for none): the percentages
    are shares of the simulated time, LBGI and HBGI the time-weighted means of the risks
    (:func:`~robustlmi.models.glucose.kovatchev_risk`; with 1-min samples the plain mean of
    the readings).

    Parameters
    ----------
    t : array_like
        Sample times, min (increasing).
    bg : array_like
        Glucose at those times, mg/dL.
    insulin_U : float
        Insulin delivered over the run, U.

    Returns
    -------
    dict
        ``tir_pct`` (70–180 mg/dL inclusive), ``below_70_pct``, ``below_54_pct``,
        ``above_180_pct``, ``above_250_pct``, ``lbgi``, ``hbgi``, ``mean_bg``, ``min_bg``,
        ``max_bg``, ``days`` (simulated time / 1440 min), ``insulin_U_per_day``.

    Raises
    ------
    InvalidInputError
        If ``t`` and ``bg`` differ in length or hold fewer than two samples, or if ``t`` does
        not increase.

    Examples
    --------
    Three hours, one hour each at 60, 100 and 200 mg/dL (the last sample carries no time):

    >>> m = cohort_metrics([0.0, 60.0, 120.0, 180.0], [60.0, 100.0, 200.0, 100.0], 3.0)
    >>> round(m["tir_pct"], 2), round(m["below_70_pct"], 2), round(m["above_180_pct"], 2)
    (33.33, 33.33, 33.33)
    >>> m["mean_bg"], m["days"], m["insulin_U_per_day"]
    (120.0, 0.125, 24.0)
    """
    from robustlmi.exceptions import InvalidInputError

    t = np.asarray(t, dtype=float)
    bg = np.asarray(bg, dtype=float)
    if t.shape != bg.shape or t.size < 2:
        raise InvalidInputError(f"t and bg must be equally long with >= 2 samples, got "
                                f"{t.shape} and {bg.shape}")
    w = sample_hold_weights(t)
    total = float(w.sum())
    if not total > 0:
        raise InvalidInputError("t must increase")
    rl, rh = kovatchev_risk(bg)

    def pct(mask):
        return float(100.0 * w[mask].sum() / total)

    days = total / 1440.0
    return {
        "tir_pct": pct((bg >= HYPO_MG_DL) & (bg <= HYPER_MG_DL)),
        "below_70_pct": pct(bg < HYPO_MG_DL),
        "below_54_pct": pct(bg < SEVERE_HYPO_MG_DL),
        "above_180_pct": pct(bg > HYPER_MG_DL),
        "above_250_pct": pct(bg > SEVERE_HYPER_MG_DL),
        "lbgi": float(w @ rl / total),
        "hbgi": float(w @ rh / total),
        "mean_bg": float(w @ bg / total),
        "min_bg": float(bg.min()),
        "max_bg": float(bg.max()),
        "days": days,
        "insulin_U_per_day": float(insulin_U) / days,
    }


def meets_consensus(tir_pct: float, below_70_pct: float, below_54_pct: float) -> bool:
    """Whether a patient meets the consensus targets (:data:`CONSENSUS_TARGETS`).

    Each target is strict: TIR above 70 %, under 4 % of the time below 70 mg/dL and under
    1 % below 54 mg/dL.

    Parameters
    ----------
    tir_pct : float
        Time in range 70–180 mg/dL, %.
    below_70_pct : float
        Time below 70 mg/dL, %.
    below_54_pct : float
        Time below 54 mg/dL, %.

    Returns
    -------
    bool
        Whether all three targets are met.

    Examples
    --------
    >>> meets_consensus(75.0, 2.0, 0.5)
    True
    >>> meets_consensus(75.0, 4.0, 0.5)  # 4 % below 70 mg/dL is not under 4 %
    False
    """
    c = CONSENSUS_TARGETS
    return bool(tir_pct > c["tir_pct"] and below_70_pct < c["below_70_pct"]
                and below_54_pct < c["below_54_pct"])


def run_cohort_one(spec: dict) -> dict:
    """One run of the cohort study, as a compact JSON-safe row.

    Parameters
    ----------
    spec : dict
        ``cohort, patient, scenario`` (random scenario seed, or None for the fixed meal day),
        ``controller`` (of :data:`COHORT_CONTROLLERS`), ``insulin_units`` (None for the
        unit-free controllers), ``hours``, ``sensor_noise`` and, for ``pid-tuned``, ``pid``
        (``{"P", "I", "D", "target"}``).

    Returns
    -------
    dict
        The spec's identity, :func:`cohort_metrics`, accepted/attempted updates, whether the
        run was stopped by the divergence rule, and the wall time.

    Raises
    ------
    InvalidInputError
        If the spec's scenario is not an int or None (:func:`scenario_meals`), or its
        controller or hours are not valid (:func:`robustlmi.apps.simglucose_bridge.simulate`
        checks them).
    ImportError
        If simglucose is not installed.

    Notes
    -----
    Sets the process's warning filters to ignore ``DeprecationWarning`` and ``UserWarning``
    (simglucose's), as the study's workers do.

    Examples
    --------
    A run needs simglucose and simulates the patient for ``hours``:

    >>> spec = dict(cohort="adults", patient="adult#001", scenario=None,
    ...             controller="basal-only", insulin_units=None, hours=1.0, sensor_noise=1.0)
    >>> row = run_cohort_one(spec)  # doctest: +SKIP
    >>> row["stopped"], row["days"] == 1 / 24  # doctest: +SKIP
    (False, True)

    A controller the bridge does not know is refused before any simulation:

    >>> run_cohort_one({**spec, "controller": "mpc"})  # doctest: +ELLIPSIS
    Traceback (most recent call last):
        ...
    robustlmi.exceptions.InvalidInputError: controller must be one of (...), got 'mpc'
    """
    from robustlmi.apps.simglucose_bridge import DEFAULT_INSULIN_UNITS, PID_EXAMPLE_GAINS, PIDGains

    warnings.filterwarnings("ignore", category=DeprecationWarning)  # simglucose's pkg_resources
    warnings.filterwarnings("ignore", category=UserWarning)
    controller = spec["controller"]
    scenario = spec["scenario"]
    seed = 0 if scenario is None else int(scenario)  # sensor noise and probing
    kwargs = {}
    name = controller
    if controller == "pid-example":
        name, kwargs = "pid", {"pid_gains": PID_EXAMPLE_GAINS}
    elif controller == "pid-tuned":
        name, kwargs = "pid", {"pid_gains": PIDGains(**spec["pid"])}
    run = simulate(spec["patient"], name, seed=seed, hours=spec["hours"],
                   meals=scenario_meals(scenario), sensor_noise=spec["sensor_noise"],
                   insulin_units=spec["insulin_units"] or DEFAULT_INSULIN_UNITS, **kwargs)
    tr = run.trajectory
    metrics = cohort_metrics(tr["t"], tr["bg_mg_dl"], run.metrics["insulin_U"])
    basal_per_day = run.calibration.basal_rate * 1440.0
    row = {
        **{k: spec[k] for k in ("cohort", "patient", "scenario", "controller", "insulin_units",
                                "hours", "sensor_noise")},
        **metrics,
        "insulin_above_basal_U_per_day": metrics["insulin_U_per_day"] - basal_per_day,
        "stopped": not run.metrics["bounded"],
        "n_accepted": run.metrics["n_updates_accepted"],
        "n_attempted": run.metrics["n_updates_attempted"],
        "accepted_per_day": run.metrics["n_updates_accepted"] / metrics["days"],
        "wall_time_s": run.wall_time,
    }
    if "pid_gains" in kwargs:
        row["pid"] = kwargs["pid_gains"].as_dict()
    return json_safe(row)


def pid_grid() -> list[dict]:
    """Every gain set of :data:`PID_GRID` (target 140 mg/dL, simglucose's default).

    Returns
    -------
    list of dict
        ``{"P", "I", "D", "target"}`` for each combination, ``P`` varying slowest.

    Examples
    --------
    >>> grid = pid_grid()
    >>> len(grid), grid[0]
    (27, {'P': 0.0001, 'I': 0.0, 'D': 0.0, 'target': 140.0})
    """
    return [{"P": P, "I": i, "D": D, "target": 140.0}
            for P in PID_GRID["P"] for i in PID_GRID["I"] for D in PID_GRID["D"]]


def choose_pid(rows: list[dict]) -> dict:
    """The tuning rule: the highest TIR among the grid's runs with < 4 % below 70 mg/dL.

    Runs stopped by the divergence rule are not eligible; ties go to less time below
    70 mg/dL, then to the grid's order. If no run qualifies, the one with the least time below
    70 mg/dL.

    Parameters
    ----------
    rows : list of dict
        :func:`run_cohort_one` rows of the grid (each with ``pid``).

    Returns
    -------
    dict
        The chosen row.

    Raises
    ------
    InvalidInputError
        If ``rows`` is empty.

    Examples
    --------
    >>> grid = [{"tir_pct": 90.0, "below_70_pct": 5.0, "stopped": False, "pid": {"P": 1}},
    ...         {"tir_pct": 80.0, "below_70_pct": 1.0, "stopped": False, "pid": {"P": 2}},
    ...         {"tir_pct": 80.0, "below_70_pct": 0.5, "stopped": False, "pid": {"P": 3}}]
    >>> choose_pid(grid)["pid"]  # 90 % TIR has too much time below 70; a tie at 80 %
    {'P': 3}
    """
    from robustlmi.exceptions import InvalidInputError

    if not rows:
        raise InvalidInputError("rows must hold at least one tuning run")
    ok = [r for r in rows if not r["stopped"] and r["below_70_pct"] < PID_MAX_BELOW_70_PCT]
    if ok:
        return max(ok, key=lambda r: (r["tir_pct"], -r["below_70_pct"]))
    return min(rows, key=lambda r: (r["stopped"], r["below_70_pct"]))


def build_cohort_specs(cohorts: dict[str, tuple[str, ...]], scenarios: Sequence[int | None],
                       controllers: Sequence[str], units: Sequence[str], hours: float,
                       sensor_noise: float, tuned: dict) -> list[dict]:
    """Every run: cohorts × patients × scenarios × controllers (× readings where they act).

    Parameters
    ----------
    cohorts : dict of str to tuple of str
        Cohort name -> its patients (as :data:`COHORTS`, or a part of it).
    scenarios : sequence of int or None
        Random meal scenario seeds; ``None`` is the fixed meal day (:func:`scenario_meals`).
    controllers : sequence of str
        Controllers of :data:`COHORT_CONTROLLERS`.
    units : sequence of str
        Readings of the unit of ``u``
        (:data:`robustlmi.apps.simglucose_bridge.INSULIN_UNITS`); the controllers of
        :data:`UNIT_FREE_CONTROLLERS` run once, with ``insulin_units=None``.
    hours : float
        Length of each run, h.
    sensor_noise : float
        CGM noise standard deviation, mg/dL.
    tuned : dict
        Cohort -> the PID gains chosen for it (``{"P", "I", "D", "target"}``), read for the
        controller ``"pid-tuned"`` only.

    Returns
    -------
    list of dict
        One spec of :func:`run_cohort_one` per run.

    Examples
    --------
    >>> specs = build_cohort_specs({"children": ("child#001",)}, [None, 1],
    ...                            ["basal-only", "fixed"], ["dose-per-volume", "plasma"],
    ...                            24.0, 1.0, tuned={})
    >>> [(s["scenario"], s["controller"], s["insulin_units"]) for s in specs[:3]]
    [(None, 'basal-only', None), (None, 'fixed', 'dose-per-volume'), (None, 'fixed', 'plasma')]
    >>> len(specs)
    6
    """
    specs = []
    for cohort, patients in cohorts.items():
        for patient in patients:
            for scenario in scenarios:
                for controller in controllers:
                    readings = [None] if controller in UNIT_FREE_CONTROLLERS else list(units)
                    for reading in readings:
                        spec = dict(cohort=cohort, patient=patient, scenario=scenario,
                                    controller=controller, insulin_units=reading, hours=hours,
                                    sensor_noise=sensor_noise)
                        if controller == "pid-tuned":
                            spec["pid"] = tuned[cohort]
                        specs.append(spec)
    return specs


def _patient_means(rows: list[dict]) -> dict[str, dict]:
    by: dict[str, list] = {}
    for r in rows:
        by.setdefault(r["patient"], []).append(r)
    keys = ("tir_pct", "below_70_pct", "below_54_pct")
    return {p: {k: _mean([r[k] for r in rs]) for k in keys} for p, rs in by.items()}


def cohort_table(rows: list[dict], cohorts: Sequence[str], controllers: Sequence[str],
                 reading: str) -> list[str]:
    """The cohort × controller table of one unit reading (Markdown lines).

    Per cohort and controller: the runs (stopped by the divergence rule), the mean and the
    per-patient range of TIR, the means of the other metrics over the runs, the patients whose
    means over their days meet the consensus targets (:func:`meets_consensus`), and for the
    learners the accepted updates per simulated day.

    Parameters
    ----------
    rows : list of dict
        :func:`run_cohort_one` rows; those of the other reading are left out, the unit-free
        ones (``insulin_units=None``) are kept.
    cohorts : sequence of str
        Cohorts, in table order.
    controllers : sequence of str
        Controllers, in table order; a pair without rows gets no line.
    reading : str
        The reading of the unit of ``u`` of this table.

    Returns
    -------
    list of str
        The header, the separator, and one line per cohort and controller.

    Examples
    --------
    >>> row = {"cohort": "adults", "patient": "adult#001", "controller": "basal-only",
    ...        "insulin_units": None, "tir_pct": 80.0, "below_70_pct": 1.0,
    ...        "below_54_pct": 0.0, "above_180_pct": 19.0, "above_250_pct": 2.0, "lbgi": 0.5,
    ...        "hbgi": 4.0, "insulin_U_per_day": 40.0, "stopped": False, "n_accepted": 0,
    ...        "days": 1.0}
    >>> lines = cohort_table([row], ["adults"], ["basal-only", "fixed"], "plasma")
    >>> len(lines), lines[2].split(" | ")[1:4]
    (3, ['basal only', '1 (0)', '80.0 [80.0, 80.0]'])
    """
    lines = [
        "| cohort | controller | runs (stopped) | TIR 70–180 % mean [range] | < 70 % | < 54 % | "
        "> 180 % | > 250 % | LBGI | HBGI | insulin U/day | patients meeting targets | "
        "accepted updates / day |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for cohort in cohorts:
        for controller in controllers:
            members = [r for r in rows if r["cohort"] == cohort and r["controller"] == controller
                       and r["insulin_units"] in (None, reading)]
            if not members:
                continue
            means = _patient_means(members)
            tirs = [m["tir_pct"] for m in means.values()]
            meeting = sum(meets_consensus(m["tir_pct"], m["below_70_pct"], m["below_54_pct"])
                          for m in means.values())
            learning = controller in LEARNERS
            per_day = (sum(r["n_accepted"] for r in members)
                       / sum(r["days"] for r in members)) if learning else None

            def mean(key, members=members):
                return _mean([r[key] for r in members])

            lines.append(
                f"| {cohort} | {_COHORT_LABELS.get(controller, controller)} | {len(members)} "
                f"({sum(r['stopped'] for r in members)}) | {mean('tir_pct'):.1f} "
                f"[{min(tirs):.1f}, {max(tirs):.1f}] | {mean('below_70_pct'):.2f} | "
                f"{mean('below_54_pct'):.2f} | {mean('above_180_pct'):.1f} | "
                f"{mean('above_250_pct'):.1f} | {mean('lbgi'):.2f} | {mean('hbgi'):.2f} | "
                f"{mean('insulin_U_per_day'):.1f} | {meeting}/{len(means)} | "
                + ("–" if per_day is None else f"{per_day:.2f}") + " |")
    return lines


def _accepted_by_learner(rows: list[dict], controllers: Sequence[str], reading: str | None,
                         cohort: str | None = None) -> dict[str, int]:
    """Accepted updates of each learner that has runs (of one reading and cohort, if given)."""
    accepted: dict[str, int] = {}
    for c in (c for c in controllers if c in LEARNERS):
        members = [r for r in rows if r["controller"] == c
                   and (reading is None or r["insulin_units"] == reading)
                   and (cohort is None or r["cohort"] == cohort)]
        if members:
            accepted[c] = sum(r["n_accepted"] for r in members)
    return accepted


def _learner_note(rows: list[dict], controllers: Sequence[str], reading: str) -> list[str]:
    """The sentence under a cohort table: what the learners accepted, counted from the rows."""
    accepted = _accepted_by_learner(rows, controllers, reading)
    if not accepted:
        return []
    counts = "; ".join(f"{_COHORT_LABELS.get(c, c)} {n}" for c, n in accepted.items())
    if not any(accepted.values()):
        return ["", f"Accepted updates over all runs of this table: {counts}. No learner "
                "accepted an update, so each learner's rows are those of fixed K0 with the "
                "learner's probing signal added."]
    return ["", f"Accepted updates over all runs of this table: {counts}."]


#: Colour of each controller in the cohort figures.
_COHORT_COLOURS = {"basal-only": "0.55", "basal-bolus": "tab:blue", "pid-example": "tab:orange",
                   "pid-tuned": "tab:red", "fixed": "black", "robust": "tab:green",
                   "robust-frequent": "tab:olive", "robust-vertex": "tab:purple",
                   "robust-entrywise": "tab:cyan", "direct": "tab:brown"}
_COHORT_MARKERS = {"basal-only": "v", "basal-bolus": "s", "pid-example": "P", "pid-tuned": "X",
                   "fixed": "o", **_MARKERS, "direct": "*"}


def _cohort_figure(rows: list[dict], cohort: str, controllers, units, path: Path) -> Path:
    """TIR against time below 70 mg/dL, one point per patient (mean over its days).

    One panel per unit reading; the unit-free baselines appear in each. The shaded corner is
    the consensus target (TIR > 70 %, < 4 % below 70 mg/dL).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(units), figsize=(6.2 * len(units), 5.4), sharey=True,
                             squeeze=False)
    below_max = max([r["below_70_pct"] for r in rows if r["cohort"] == cohort] + [10.0])
    for ax, reading in zip(axes[0], units, strict=True):
        ax.fill_between([0, CONSENSUS_TARGETS["below_70_pct"]], CONSENSUS_TARGETS["tir_pct"],
                        100, color="g", alpha=0.12, lw=0,
                        label="consensus target (TIR > 70 %, < 4 % below 70)")
        ax.axhline(CONSENSUS_TARGETS["tir_pct"], color="g", lw=0.8, ls="--")
        ax.axvline(CONSENSUS_TARGETS["below_70_pct"], color="g", lw=0.8, ls="--")
        for controller in controllers:
            members = [r for r in rows if r["cohort"] == cohort
                       and r["controller"] == controller and r["insulin_units"] in (None, reading)]
            if not members:
                continue
            means = _patient_means(members)
            x = [m["below_70_pct"] for m in means.values()]
            y = [m["tir_pct"] for m in means.values()]
            colour = _COHORT_COLOURS.get(controller, None)
            if controller == "fixed":  # a ring, so that a learner equal to K0 shows inside it
                ax.scatter(x, y, s=130, marker="o", facecolors="none", edgecolors=colour,
                           linewidths=1.3, label=_COHORT_LABELS["fixed"])
                continue
            small = controller in LEARNERS
            ax.scatter(x, y, s=22 if small else 46, marker=_COHORT_MARKERS.get(controller, "o"),
                       color=colour, alpha=0.85, edgecolors="k", linewidths=0.4,
                       label=_COHORT_LABELS.get(controller, controller))
        ax.set_xlim(-0.02 * below_max, 1.05 * below_max)
        ax.set_ylim(-2, 102)
        ax.set_xlabel("time below 70 mg/dL (%)")
        ax.set_title(f"{cohort}: u read as {reading}")
        ax.grid(True, alpha=0.3)
    axes[0][0].set_ylabel("time in range 70–180 mg/dL (%)")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=4, fontsize=8, frameon=False)
    accepted = _accepted_by_learner(rows, controllers, None, cohort)
    learners = ("no learner accepted an update: each kept K0, so its points (small) differ "
                "from K0's rings only through its probing signal"
                if accepted and not any(accepted.values())
                else "learners are drawn small, inside K0's ring where they equal K0")
    fig.suptitle(f"simglucose {cohort}: one point per patient (mean over its days)\n{learners}; "
                 "the baselines that do not act through u are the same in both panels",
                 fontsize=9)
    fig.tight_layout(rect=(0, 0.12, 1, 0.93))
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _cohort_header(meta: dict, what: str) -> str:
    seeds = meta["scenario_seeds"]
    days = ("the fixed day and simglucose's random scenario with seeds "
            + ", ".join(str(s) for s in seeds) if seeds else "the fixed day only")
    setting = (f"{what} Cohorts {', '.join(meta['cohorts'])} ({meta['patients_per_cohort']} "
               f"patients each), meal days: {days}; {meta['hours']:g} h from 06:00; CGM "
               f"noise σ = {meta['sensor_noise']:g} mg/dL; readings of u: "
               f"{', '.join(meta['units'])}; {meta['runs']} runs.")
    # the noise (and probing) seeds: 0 on the fixed day, the scenario's seed otherwise
    return results_fragment_header(
        meta["command"], seeds=[0, *meta["scenario_seeds"]], wall_time_s=meta["wall_time_s"],
        jobs=meta["jobs"], setting=setting,
        packages=("numpy", "scipy", "clarabel", "control", "simglucose"))


def write_cohort_outputs(rows: list[dict], tuning: dict, meta: dict, out: Path,
                         docs: Path | None) -> list[Path]:
    """Write the cohort study's outputs from its rows: summary, figures and docs fragments.

    :func:`cohort_main` calls it after the runs, and with ``--replot`` on the rows of an
    earlier run's ``summary.json``.

    Parameters
    ----------
    rows : list of dict
        :func:`run_cohort_one` rows.
    tuning : dict
        :func:`tune_pid`'s result per cohort (``{}`` when the tuned PID was not run).
    meta : dict
        The run's ``command``, ``cohorts``, ``controllers``, ``units``, ``hours``,
        ``patients_per_cohort``, ``scenario_seeds``, ``sensor_noise``, ``jobs``, ``runs`` and
        ``wall_time_s``; stored in ``summary.json`` and named by every fragment's header.
    out : pathlib.Path
        Folder of ``summary.json``, ``summary.md`` and one figure per cohort (created if
        missing).
    docs : pathlib.Path or None
        Also write there the fragments ``simglucose-cohorts-<reading>.md`` (each table
        followed by the learners' accepted updates), ``simglucose-pid-tuning.md`` (with
        ``tuning``) and the figures ``simglucose-cohort-<cohort>.png``.

    Returns
    -------
    list of pathlib.Path
        The figures under ``out``, then the files written under ``docs``.

    Examples
    --------
    >>> import tempfile
    >>> row = {"cohort": "adults", "patient": "adult#001", "controller": "basal-only",
    ...        "insulin_units": None, "tir_pct": 80.0, "below_70_pct": 1.0,
    ...        "below_54_pct": 0.0, "above_180_pct": 19.0, "above_250_pct": 0.0, "lbgi": 0.5,
    ...        "hbgi": 2.0, "insulin_U_per_day": 30.0, "stopped": False, "n_accepted": 0,
    ...        "days": 1.0}
    >>> meta = {"command": "python examples/simglucose_cohorts.py", "cohorts": ["adults"],
    ...         "patients_per_cohort": 1, "scenario_seeds": [], "hours": 24.0,
    ...         "controllers": ["basal-only"], "units": ["plasma"], "sensor_noise": 1.0,
    ...         "jobs": 1, "runs": 1, "wall_time_s": 1.0}
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     paths = write_cohort_outputs([row], {}, meta, Path(folder) / "out",
    ...                                  Path(folder) / "docs")
    ...     print(sorted(path.name for path in paths))
    ['simglucose-cohort-adults.png', 'simglucose-cohort-adults.png', 'simglucose-cohorts-plasma.md']
    """
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(json_safe(
        {"meta": meta, "pid_tuning": tuning, "runs": rows}), indent=1), encoding="utf-8")
    cohorts, controllers, units = meta["cohorts"], meta["controllers"], meta["units"]
    tables = {reading: cohort_table(rows, cohorts, controllers, reading)
              + _learner_note(rows, controllers, reading) for reading in units}
    pid_lines = [
        "Rule: simglucose's `PIDController` (target 140 mg/dL) with every gain set of the grid "
        f"P ∈ {list(PID_GRID['P'])} U/min per mg/dL, I ∈ {list(PID_GRID['I'])}, "
        f"D ∈ {list(PID_GRID['D'])} ({len(pid_grid())} sets) is run for "
        f"{meta['hours']:g} h on the cohort's first patient with the random meal scenario "
        f"seed {PID_TRAINING_SEED} (not an evaluation seed); the chosen set has the highest "
        f"TIR among the runs with < {PID_MAX_BELOW_70_PCT:g} % below 70 mg/dL that were not "
        "stopped (ties: less time below 70). simglucose's example gains are "
        f"P = {PID_EXAMPLE_GAINS.P:g}, I = {PID_EXAMPLE_GAINS.I:g}, "
        f"D = {PID_EXAMPLE_GAINS.D:g}.",
        "",
        "| cohort | training patient | eligible sets | chosen P | chosen I | chosen D | "
        "TIR % | < 70 % | example gains: TIR % | example gains: < 70 % |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for cohort in (c for c in cohorts if c in tuning):
        t = tuning[cohort]
        c, ex = t["chosen"], t["example"]
        pid_lines.append(
            f"| {cohort} | {t['patient']} | {t['eligible']}/{len(t['grid'])} | {c['pid']['P']:g} "
            f"| {c['pid']['I']:g} | {c['pid']['D']:g} | {c['tir_pct']:.1f} | "
            f"{c['below_70_pct']:.2f} | {ex['tir_pct']:.1f} | {ex['below_70_pct']:.2f} |")
    md = ["# simglucose cohort study", "", f"Generated by `{meta['command']}` in "
          f"{meta['wall_time_s']:.0f} s on {meta['jobs']} job(s).", ""]
    for reading in units:
        md += [f"## u read as {reading}", "", *tables[reading], ""]
    if tuning:
        md += ["## PID tuning", "", *pid_lines, ""]
    (out / "summary.md").write_text("\n".join(md), encoding="utf-8")
    paths = [_cohort_figure(rows, cohort, controllers, units,
                           out / f"simglucose-cohort-{cohort}.png") for cohort in cohorts]
    if docs is not None:
        docs.mkdir(parents=True, exist_ok=True)
        for reading in units:
            path = docs / f"simglucose-cohorts-{reading}.md"
            path.write_text(_cohort_header(meta, f"u read as {reading}.")
                            + "\n".join(tables[reading]) + "\n", encoding="utf-8")
            paths.append(path)
        if tuning:
            path = docs / "simglucose-pid-tuning.md"
            path.write_text(_cohort_header(meta, "PID tuning.") + "\n".join(pid_lines) + "\n",
                            encoding="utf-8")
            paths.append(path)
        for cohort in cohorts:
            paths.append(_cohort_figure(rows, cohort, controllers, units,
                                       docs / f"simglucose-cohort-{cohort}.png"))
    return paths


def tune_pid(cohorts: dict[str, tuple[str, ...]], hours: float, sensor_noise: float,
             jobs: int) -> dict:
    """The PID tuning rule (:func:`choose_pid`) on each cohort's first patient.

    Every gain set of :func:`pid_grid`, and simglucose's example gains, run once on the
    cohort's first patient with the random meal scenario :data:`PID_TRAINING_SEED`.

    Parameters
    ----------
    cohorts : dict of str to tuple of str
        Cohort name -> its patients; the first one is tuned on.
    hours : float
        Length of each tuning run, h.
    sensor_noise : float
        CGM noise standard deviation, mg/dL.
    jobs : int
        Parallel jobs (joblib).

    Returns
    -------
    dict
        ``{cohort: {"patient", "grid" (rows), "chosen" (row), "eligible", "example"}}``:
        the :func:`run_cohort_one` rows of the grid, the chosen one, how many were eligible
        (not stopped, under :data:`PID_MAX_BELOW_70_PCT` % below 70 mg/dL) and the row of
        the example gains.

    Examples
    --------
    Tuning needs simglucose and runs ``len(pid_grid()) + 1`` simulations per cohort:

    >>> tuning = tune_pid({"adults": ("adult#001",)}, 0.5, 1.0, jobs=1)  # doctest: +SKIP
    >>> sorted(tuning["adults"]), len(tuning["adults"]["grid"])  # doctest: +SKIP
    (['chosen', 'eligible', 'example', 'grid', 'patient'], 27)

    No cohorts, no runs:

    >>> tune_pid({}, 24.0, 1.0, jobs=1)
    {}
    """
    specs = []
    for cohort, patients in cohorts.items():
        for gains in pid_grid():
            specs.append(dict(cohort=cohort, patient=patients[0], scenario=PID_TRAINING_SEED,
                              controller="pid-tuned", insulin_units=None, hours=hours,
                              sensor_noise=sensor_noise, pid=gains))
        specs.append(dict(cohort=cohort, patient=patients[0], scenario=PID_TRAINING_SEED,
                          controller="pid-example", insulin_units=None, hours=hours,
                          sensor_noise=sensor_noise))
    rows = parallel_map(run_cohort_one, specs, jobs=jobs, desc="PID tuning runs")
    out = {}
    for cohort, patients in cohorts.items():
        grid = [r for r in rows if r["cohort"] == cohort and r["controller"] == "pid-tuned"]
        chosen = choose_pid(grid)
        out[cohort] = {
            "patient": patients[0], "grid": grid, "chosen": chosen,
            "eligible": sum(not r["stopped"] and r["below_70_pct"] < PID_MAX_BELOW_70_PCT
                            for r in grid),
            "example": next(r for r in rows if r["cohort"] == cohort
                            and r["controller"] == "pid-example"),
        }
    return out


def cohort_main(argv: list[str] | None = None) -> int:
    """Run the cohort study (``examples/simglucose_cohorts.py``); return 0.

    The PID tuning (:func:`tune_pid`) when ``pid-tuned`` is among the controllers, then the
    runs of :func:`build_cohort_specs` through :func:`run_cohort_one` (learners first), each
    appended to ``OUT/runs.jsonl`` as it finishes (``--resume`` keeps them); then
    ``summary.json``, ``summary.md`` and one figure per cohort under ``--out`` and, with
    ``--docs DIR``, the fragments and figures that ``docs/simglucose.md`` includes.
    ``--replot SUMMARY_JSON`` rewrites those outputs from an earlier run without simulating.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments (default ``sys.argv[1:]``); ``--help`` lists them.

    Returns
    -------
    int
        0.

    Raises
    ------
    SystemExit
        On a bad command line (argparse's exit status 2), for example
        ``--patients-per-cohort`` outside 1–10 or a negative ``--seeds``.

    Examples
    --------
    From a shell (simglucose needed)::

        python examples/simglucose_cohorts.py --jobs 2 --out out/simglucose_cohorts
        python examples/simglucose_cohorts.py --replot out/simglucose_cohorts/summary.json

    A bad command line stops before any run:

    >>> cohort_main(["--patients-per-cohort", "11"])
    Traceback (most recent call last):
        ...
    SystemExit: 2
    """
    from robustlmi.apps.simglucose_bridge import INSULIN_UNITS

    p = argparse.ArgumentParser(description="simglucose cohort × controller study: every "
                                "cohort, the random meal scenario and the fixed day, both "
                                "readings of the unit of u, and the engineer's baselines")
    p.add_argument("--cohorts", nargs="+", default=list(COHORTS), choices=list(COHORTS))
    p.add_argument("--patients-per-cohort", type=int, default=10,
                   help="the first N patients of each cohort (default 10, all)")
    p.add_argument("--seeds", type=int, default=5,
                   help="random meal scenario seeds 1..N, plus the fixed meal day (default 5)")
    p.add_argument("--hours", type=float, default=24.0, help="length of each run (default 24)")
    p.add_argument("--controllers", nargs="+", default=list(COHORT_CONTROLLERS),
                   choices=list(COHORT_CONTROLLERS))
    p.add_argument("--insulin-units", nargs="+", default=list(INSULIN_UNITS),
                   choices=list(INSULIN_UNITS), help="readings of u (default both)")
    p.add_argument("--sensor-noise", type=float, default=1.0,
                   help="CGM noise standard deviation, mg/dL (default 1)")
    p.add_argument("--jobs", type=int, default=2, help="parallel jobs (joblib), default 2")
    p.add_argument("--out", default="out/simglucose_cohorts")
    p.add_argument("--docs", default=None, metavar="DIR",
                   help="also write the fragments and figures of docs/simglucose.md into DIR")
    p.add_argument("--replot", default=None, metavar="SUMMARY_JSON",
                   help="no simulation: rewrite the summary, figures and (with --docs) the "
                        "fragments from the summary.json of an earlier run, whose command "
                        "they name")
    add_resume_argument(p)
    args = p.parse_args(argv)
    if args.replot:
        saved = json.loads(Path(args.replot).read_text(encoding="utf-8"))
        paths = write_cohort_outputs(saved["runs"], saved["pid_tuning"], saved["meta"],
                                     Path(args.out), Path(args.docs) if args.docs else None)
        for path in paths:
            print(f"written: {path}")
        return 0
    if not 1 <= args.patients_per_cohort <= 10:
        p.error("--patients-per-cohort must be between 1 and 10")
    if args.seeds < 0:
        p.error("--seeds must be >= 0")
    cohorts = {c: COHORTS[c][:args.patients_per_cohort] for c in args.cohorts}
    controllers = [c for c in COHORT_CONTROLLERS if c in args.controllers]
    units = [u for u in INSULIN_UNITS if u in args.insulin_units]
    scenarios = [None, *range(1, args.seeds + 1)]
    started = time.perf_counter()
    tuning = (tune_pid(cohorts, args.hours, args.sensor_noise, args.jobs)
              if "pid-tuned" in controllers else {})
    tuned = {c: t["chosen"]["pid"] for c, t in tuning.items()}
    specs = build_cohort_specs(cohorts, scenarios, controllers, units, args.hours,
                               args.sensor_noise, tuned)
    order = sorted(range(len(specs)), key=lambda k: specs[k]["controller"] not in LEARNERS)
    settings = {"cohorts": cohorts, "scenarios": scenarios, "controllers": controllers,
                "units": units, "hours": args.hours, "sensor_noise": args.sensor_noise,
                "pid_tuned": tuned}
    done = journaled_map(p, run_cohort_one, [specs[k] for k in order], out=Path(args.out),
                         settings=settings, resume=args.resume, jobs=args.jobs,
                         desc="simglucose cohort runs")
    rows: list = [None] * len(specs)
    for k, row in zip(order, done, strict=True):
        rows[k] = row
    wall = time.perf_counter() - started
    command = "python examples/simglucose_cohorts.py " + " ".join(
        sys.argv[1:] if argv is None else argv)
    meta = {
        "command": command.strip(), "cohorts": list(cohorts),
        "patients_per_cohort": args.patients_per_cohort, "patients": cohorts,
        "scenario_seeds": list(range(1, args.seeds + 1)), "hours": args.hours,
        "controllers": controllers, "units": units, "sensor_noise": args.sensor_noise,
        "jobs": args.jobs, "runs": len(rows) + sum(len(t["grid"]) + 1 for t in tuning.values()),
        "wall_time_s": wall,
        "cpu_time_s": float(sum(r["wall_time_s"] for r in rows)),
        "python": sys.version.split()[0], "platform": platform.platform(),
    }
    if "pid-tuned" not in controllers:
        tuning = {}
    paths = write_cohort_outputs(rows, tuning, meta, Path(args.out),
                                 Path(args.docs) if args.docs else None)
    for path in paths:
        print(f"written: {path}")
    print((Path(args.out) / "summary.md").read_text(encoding="utf-8"))
    print(f"wall time {wall:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
