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
from pathlib import Path

import numpy as np

from robustlmi.apps.glucose_study import (
    ROBUST_MODES,
)
from robustlmi.apps.reporting import format_cell as _f
from robustlmi.apps.reporting import json_safe, parallel_map, results_fragment_header
from robustlmi.apps.simglucose_bridge import (
    ADULT_PATIENTS,
    LEARNING_SETTINGS,
    simulate,
)
from robustlmi.models.glucose import DEFAULT_MEALS, K0_STABILISING

OUTCOME_HOURS = 4.0
#: robust, robust-frequent, robust-vertex, robust-entrywise, and the direct design (errata E23)
LEARNERS = (*ROBUST_MODES, "direct")
MODES = {**ROBUST_MODES, "direct": "direct"}
#: Marker of each learner's accepted gains in the figure.
MARKERS = {"robust": "o", "robust-frequent": "^", "robust-vertex": "s", "robust-entrywise": "D",
           "direct": "x"}
LABELS = {"fixed": "fixed K0", "robust": "robust RL, general", "robust-frequent":
          "robust RL, frequent", "robust-vertex": "robust RL, vertex",
          "robust-entrywise": "robust RL, entrywise", "direct": "direct design",
          "basal-bolus": "simglucose basal-bolus"}

#: label -> (controllers, learner's origin, sensor noise (None: --sensor-noise), overrides)
CONFIGURATIONS: dict[str, tuple[tuple[str, ...], float | str | None, float | None, dict]] = {
    "main": (("fixed", *LEARNERS, "basal-bolus"), None, None, {}),
    "noise-free": (("fixed", *LEARNERS, "basal-bolus"), None, 0.0, {}),
    "basal target": (("fixed", *LEARNERS), "basal", None, {}),
    "basal target, noise-free": (("fixed", *LEARNERS), "basal", 0.0, {}),
    "basal target, noise-free, data buffer": (LEARNERS, "basal", 0.0, {"accumulate": True}),
}


def run_one(spec: dict) -> dict:
    """One run of the study, as a compact JSON-safe row.

    Parameters
    ----------
    spec : dict
        ``config, patient, seed, controller, target, sensor_noise, overrides, hours,
        outcome_hours`` and ``keep_trace`` (keep the BG trace for the figure).

    Returns
    -------
    dict
        Identity, learning counts, gains, per-gain outcomes, metrics and timing.
    """
    warnings.filterwarnings("ignore", category=DeprecationWarning)  # simglucose's pkg_resources
    warnings.filterwarnings("ignore", category=UserWarning)
    settings = LEARNING_SETTINGS.with_options(**spec["overrides"])
    controller = spec["controller"]
    learning = controller in LEARNERS
    run = simulate(spec["patient"], controller, seed=spec["seed"], hours=spec["hours"],
                   sensor_noise=spec["sensor_noise"], settings=settings,
                   target_mg_dl=spec["target"],
                   outcome_hours=spec["outcome_hours"] if learning else None)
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


def build_specs(patients, seeds, hours, sensor_noise, outcome_hours, variants) -> list[dict]:
    """Every run of the study: configurations × patients × seeds × controllers."""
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


METRIC_KEYS = ("min_bg_mg_dl", "max_bg_mg_dl", "tir_70_180_pct", "minutes_below_70", "lbgi",
               "hbgi", "insulin_U")


def aggregate(rows: list[dict]) -> dict:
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
            "metrics_mean": {k: _mean([r["metrics"][k] for r in members]) for k in METRIC_KEYS},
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


def write_summary(rows: list[dict], agg: dict, out: Path, meta: dict) -> list[str]:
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
                f"| {config} | {MODES[controller]} | {e['accepted']}/{e['attempted']} | "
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
                f"| {config} | {MODES[controller]} | {e['outcomes_checked']} | "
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
                f"| {config} | {LABELS[controller]} | {e['bounded_runs']}/{e['runs']} | "
                f"{_f(mm['min_bg_mg_dl'], 4)} | {_f(e['lowest_bg'], 4)} | "
                f"{_f(mm['max_bg_mg_dl'], 4)} | {_f(mm['tir_70_180_pct'], 3)} | "
                f"{_f(mm['minutes_below_70'], 3)} | {_f(mm['lbgi'], 3)} | "
                f"{_f(mm['hbgi'], 3)} | {_f(mm['insulin_U'] / days, 3)} |")
    lines += [
        "",
        "## Per patient (main configuration; TIR %, min–max BG, accepted updates)",
        "",
        "| patient | Gb | "
        + " | ".join(LABELS[c] for c in ("fixed", *LEARNERS, "basal-bolus")) + " |",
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
DOC_FRAGMENTS = {
    "Accepted certified updates": "simglucose_updates.md",
    "Accepted gains on the patient": "simglucose_outcomes.md",
    "Glucose metrics": "simglucose_metrics.md",
    "Per patient": "simglucose_patients.md",
    "Insulin calibration": "simglucose_calibration.md",
}


def write_docs(lines: list[str], folder: Path, meta: dict) -> list[Path]:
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
        name = next((f for key, f in DOC_FRAGMENTS.items() if title.startswith(key)), None)
        if name is None:
            continue
        body = [line for line in body if not line.startswith("Total wall time")]
        while body and not body[0]:
            body = body[1:]
        path = folder / name
        path.write_text(header + "\n".join(body).rstrip() + "\n", encoding="utf-8")
        paths.append(path)
    return paths


def figure(rows: list[dict], path: Path) -> Path:
    """BG of the first patient under each controller, TIR per patient, accepted gains."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(10, 10))
    traced = [r for r in rows if "trace" in r]
    for r in traced:
        t = np.asarray(r["trace"]["t"]) / 60.0 + 6.0
        axes[0].plot(t, r["trace"]["bg"], label=LABELS[r["controller"]], lw=1.2)
    if traced:
        axes[0].set_title(f"{traced[0]['patient']}, main configuration, seed {traced[0]['seed']}")
    axes[0].axhspan(70, 180, color="g", alpha=0.08)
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
        axes[1].bar(np.arange(len(patients)) + j * width, tir, width, label=LABELS[controller])
    axes[1].set_xticks(np.arange(len(patients)) + 0.4 - width / 2)
    axes[1].set_xticklabels([p.replace("adult", "") for p in patients])
    axes[1].set_ylabel("TIR 70–180 mg/dL (%)")
    axes[1].set_title("time in range per adult patient (main configuration, mean over seeds)")
    axes[1].legend(fontsize=8, ncol=4)
    for r in rows:
        if r["controller"] in LEARNERS and r["gains"]:
            t = np.asarray(r["gain_times_min"]) / 60.0 + 6.0
            K2 = np.asarray(r["gains"])[:, 1]
            axes[2].plot(t, K2, MARKERS[r["controller"]], ms=4, alpha=0.6)
    axes[2].axhline(K0_STABILISING[0, 1], color="k", lw=0.8, label="K0")
    axes[2].set_xlabel("clock time of acceptance (h)")
    axes[2].set_ylabel("accepted K2")
    legend = ", ".join(f"{MARKERS[c]} {MODES[c]}" for c in LEARNERS)
    axes[2].set_title(f"every accepted gain, all configurations ({legend})")
    axes[2].legend(fontsize=8)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    """Run the study; write the summary and the figure; return 0."""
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
    done = parallel_map(run_one, [specs[k] for k in order], jobs=args.jobs,
                        desc="simglucose runs")
    rows = [None] * len(specs)
    for k, row in zip(order, done, strict=True):
        rows[k] = row
    fig_path = figure(rows, out / "simglucose_study.png")
    agg = aggregate(rows)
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
    lines = write_summary(rows, agg, out, meta)
    if args.docs:
        for path in write_docs(lines, Path(args.docs), meta):
            print(f"docs fragment written: {path}")
    print((out / "summary.md").read_text(encoding="utf-8"))
    print(f"summary and figure written to {out}; wall time {wall:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
