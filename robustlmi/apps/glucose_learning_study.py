"""Learning with certified updates on the paper's glucose model (docs/glucose.md §5).

Robust RL with the off-policy critic, a bounded probing signal, the saturation certificate and
the physiological sign constraints runs over all four uncertainty cases of Table 3, both
scenarios (fasting 4 h, a 24-h day with meals), several seeds and four update modes
(general, frequent, the exact vertex mode and entrywise mode), beside the direct data-driven
design on the same windows (controller ``"direct"``, errata E23: the same probing, confidence
and saturation certificate, no sign constraints). For
*every* accepted gain the true nonlinear closed loop is simulated from the state of acceptance
with that gain held fixed for the next hours (same meals and noise; and at rest), and the
outcome is recorded next to the initial policy's from the same state
(:func:`robustlmi.apps.glucose_study.gain_outcome`). The fixed initial policy is run on the
same noise for comparison, and a few variants (no sign constraints, model checks, no probing,
a larger probe, the on-policy critic, the "absolute" insulin-action reading) show what changes
what.

Writes ``summary.md``, ``summary.json`` and figures (diagnostics of representative runs, gain
trajectories) under ``--out`` (default ``out/glucose_learning``) and prints the wall time. With
``--docs docs/results`` it also writes the Markdown fragments with the tables that
``docs/glucose.md`` §5 includes. Usage::

    python examples/glucose_learning_study.py --out out/glucose_learning --jobs 2
    python examples/glucose_learning_study.py --out out/glucose_learning --jobs 2 \\
        --docs docs/results
    python examples/glucose_learning_study.py --seeds 1 --cases 1 --no-variants   # smoke run
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from robustlmi.apps.glucose_study import (
    ROBUST_MODES,
    ControllerSettings,
    distance_to_instability,
    get_scenario,
    simulate,
)
from robustlmi.apps.reporting import format_cell as _f
from robustlmi.apps.reporting import json_safe, results_fragment_header
from robustlmi.apps.runner import add_resume_argument, journaled_map
from robustlmi.critic import PAPER_CRITIC
from robustlmi.models.glucose import K0_STABILISING, GlucoseParameters, linearized_A
from robustlmi.options import CriticOptions

__all__ = [
    "LEARNING",
    "MODES",
    "CASES",
    "SCENARIOS",
    "OUTCOME_HOURS",
    "A_TARGET",
    "LINEARISED",
    "VARIANTS",
    "DOC_FRAGMENTS",
    "run_one",
    "build_specs",
    "aggregate",
    "write_summary",
    "write_docs",
    "gain_figure",
    "main",
]

#: The learning configuration of the study: off-policy critic (valid under the saturation and
#: the probing), a sum of sinusoids bounded by 2 µIU/mL, and the robust controllers' defaults
#: (saturation certificate and sign constraints on).
LEARNING = ControllerSettings(critic_options=CriticOptions.paper(kind="off-policy"),
                              probing="sines", probing_amplitude=2.0)
#: controller -> update mode (general, frequent, vertex, entrywise) or method (the direct design,
#: errata E23: identification of A, gain and free Lyapunov matrix over the ball)
MODES = {**ROBUST_MODES, "direct": "direct"}
#: The uncertainty cases of the paper's Table 3 that the study runs by default.
CASES = (1, 2, 3, 4)
#: The scenarios: fasting (4 h from 290 mg/dL) and a 24-h day with meals.
SCENARIOS = ("fasting", "meals")
#: Hours for which every accepted gain is held fixed on the true nonlinear loop from the state
#: of acceptance (:func:`robustlmi.apps.glucose_study.gain_outcome`).
OUTCOME_HOURS = 4.0
#: The model linearised at the target (deviation reading): the direct design's certificates
#: are checked on it.
A_TARGET = linearized_A(GlucoseParameters())

#: The variant run on the plant linearised at the target.
LINEARISED = "linearised plant"

#: Variants: label -> (controllers, settings overrides, insulin-action reading).
VARIANTS: dict[str, tuple[tuple[str, ...], dict, str]] = {
    "no sign constraints": (("robust", "robust-frequent", "robust-vertex", "robust-entrywise"),
                            {"sign_constraints": False}, "deviation"),
    "model checks": (("robust",), {"holdout": 0.3, "min_fit_pvalue": 0.01}, "deviation"),
    "no probing": (("robust",), {"probing": "none"}, "deviation"),
    "probing 10": (("robust",), {"probing_amplitude": 10.0}, "deviation"),
    "on-policy critic": (("robust",), {"critic": "on-policy", "probing": "none"}, "deviation"),
    "absolute reading": (("robust",), {}, "absolute"),
    # the library's default critic (errata E20, E21) in place of the paper's box: its values
    # of the fields the paper's box sets
    "default critic": (("robust", "robust-frequent", "robust-vertex", "robust-entrywise"),
                       {name: getattr(CriticOptions(), name) for name in PAPER_CRITIC},
                       "deviation"),
    # the direct design on the plant linearised at the target (the fixed policy too): what
    # the noise does to the identified ball without the model's nonlinearity
    LINEARISED: (("direct",), {}, "deviation"),
}


def run_one(spec: dict) -> dict:
    """One run of the study, as a compact JSON-safe row.

    The run is :func:`~robustlmi.apps.glucose_study.simulate` with :data:`LEARNING` updated by
    the spec's overrides; every accepted gain (and every frequent-mode fallback gain) is held
    on the true loop for ``outcome_hours`` (none for the fixed policy).

    Parameters
    ----------
    spec : dict
        ``variant, scenario, case, seed, controller, overrides, insulin_action, hours`` (as
        :func:`build_specs` writes them; ``hours`` ``None`` for the scenario's own length) and
        optionally ``figure`` (path of a diagnostics PNG to write) and ``outcome_hours``
        (default :data:`OUTCOME_HOURS`). The variant :data:`LINEARISED` runs on the plant
        linearised at the target.

    Returns
    -------
    dict
        The run's identity, counts, gain trajectory, per-gain outcomes, metrics and timing.

    Examples
    --------
    Half an hour of fasting in case 1, general mode, each accepted gain checked for half an
    hour:

    >>> spec = dict(variant="main", scenario="fasting", case=1, seed=0, controller="robust",
    ...             overrides={}, insulin_action="deviation", hours=0.5, outcome_hours=0.5)
    >>> row = run_one(spec)
    >>> row["mode"], row["hours"]
    ('general', 0.5)
    >>> len(row["outcomes"]) == row["n_accepted"], row["all_certified"]
    (True, True)
    """
    settings = LEARNING.with_options(**spec["overrides"])
    params = GlucoseParameters(insulin_action=spec["insulin_action"])
    scenario = get_scenario(spec["scenario"], hours=spec.get("hours"))
    controller = spec["controller"]
    outcome_hours = spec.get("outcome_hours", OUTCOME_HOURS) if controller != "fixed" else None
    run = simulate(scenario, spec["case"], controller, seed=spec["seed"], settings=settings,
                   params=params, outcome_hours=outcome_hours,
                   linearised=spec["variant"] == LINEARISED)
    m = run.metrics
    times, gains = run.gain_history()
    estimates = [r for r in run.records if r.P_hat is not None]
    lam = [float(np.linalg.eigvalsh(r.P_hat)[0]) for r in estimates]
    # robust RL: the critic's beta; the direct design: the identified ball's radius rho
    beta = ([float(r.beta) for r in run.records if np.isfinite(r.beta)]
            if controller == "direct" else [float(r.beta) for r in estimates])
    row = {
        **{k: spec[k] for k in ("variant", "scenario", "case", "seed", "controller",
                                "insulin_action")},
        "mode": MODES.get(controller, controller),
        "hours": scenario.hours,
        "days": scenario.hours / 24.0,
        "n_attempted": m["n_updates_attempted"],
        "n_accepted": m["n_updates_accepted"],
        "n_orthant_exits": m["n_orthant_exits"],
        "status_counts": m["update_status_counts"],
        "gain_times_min": times.tolist(),
        "gains": gains.tolist(),
        "decay_rates": [float(r.decay_rate) for r in run.accepted],
        "all_certified": all(r.status == "certified" and r.decay_rate > 0 for r in run.accepted),
        "outcomes": [
            {k: o[k] for k in ("time_min", "K", "source", "stable", "diverged", "min_bg_mg_dl",
                               "max_bg_mg_dl", "minutes_below_70", "rest_final_g_mg_dl",
                               "rest_final_chi", "chi_at_acceptance", "decay_rate", "mode",
                               "reference_min_bg_mg_dl", "reference_max_bg_mg_dl",
                               "reference_minutes_below_70", "linearised_eigenvalues")}
            for o in run.outcomes
        ],
        "direct_checks": [{k: c[k] for k in ("time_min", "status", "accepted", "identified",
                                             "rho", "rho_tolerated", "premise_holds",
                                             "covers_true", "widest_entry",
                                             "widest_half_width", "true_residuals",
                                             "holds_on_true", "same_estimate") if k in c}
                          for c in run.direct_checks],
        "median_lambda_min": float(np.median(lam)) if lam else None,
        "median_beta": float(np.median(beta)) if beta else None,
        "metrics": {k: m[k] for k in ("min_bg_mg_dl", "max_bg_mg_dl", "minutes_below_70",
                                      "tir_70_180_pct", "tar_180_pct", "lbgi", "hbgi",
                                      "mean_insulin", "peak_insulin", "stable", "diverged",
                                      "settling_time_min", "postprandial_peaks_mg_dl")},
        "wall_time_s": run.wall_time,
        "outcome_check_time_s": m["outcome_check_time_s"],
    }
    if spec.get("figure") and run.history is not None and run.history.records:
        from robustlmi.learning import plot_diagnostics

        figure = plot_diagnostics(
            run.history, spec["figure"],
            title=f"{spec['scenario']}, case {spec['case']}, {controller}, seed {spec['seed']}: "
                  f"{row['n_accepted']} of {row['n_attempted']} accepted")
        import matplotlib.pyplot as plt

        plt.close(figure)
        row["figure"] = Path(spec["figure"]).name
    return json_safe(row)


def build_specs(seeds: Sequence[int], cases: Sequence[int], scenarios: Sequence[str],
                variant_seeds: Sequence[int], variants: bool, out: Path,
                hours: float | None = None) -> list[dict]:
    """The study's runs: the main grid, the fixed policy on the same noise, the variants.

    Parameters
    ----------
    seeds : sequence of int
        Seeds of the main grid; the meal-day runs of the first one also write a diagnostics
        figure into ``out``.
    cases : sequence of int
        Uncertainty cases (Table 3), among :data:`CASES`.
    scenarios : sequence of str
        Scenarios, among :data:`SCENARIOS`.
    variant_seeds : sequence of int
        Seeds of each variant of :data:`VARIANTS`.
    variants : bool
        Whether to add the variants.
    out : pathlib.Path
        Folder of the diagnostics figures.
    hours : float, optional
        Length of every run, in hours; default each scenario's own.

    Returns
    -------
    list of dict
        One spec per run, the input of :func:`run_one`: every controller of :data:`MODES` and
        the fixed policy for each scenario, case and seed, then the variants' controllers
        (with the fixed policy where the plant differs from the main grid's).

    Examples
    --------
    >>> specs = build_specs([0], [1], ["fasting"], [], False, Path("out"))
    >>> [spec["controller"] for spec in specs]
    ['robust', 'robust-frequent', 'robust-vertex', 'robust-entrywise', 'direct', 'fixed']
    >>> specs = build_specs([0], [1], ["fasting"], [0], True, Path("out"))
    >>> specs[-1]["variant"] == LINEARISED, specs[-1]["controller"]
    (True, 'fixed')
    """
    specs = []
    base = dict(overrides={}, insulin_action="deviation", hours=hours)
    for scenario in scenarios:
        for case in cases:
            for seed in seeds:
                for controller in (*MODES, "fixed"):
                    spec = dict(base, variant="main", scenario=scenario, case=case, seed=seed,
                                controller=controller)
                    if seed == seeds[0] and scenario == "meals" and controller != "fixed":
                        spec["figure"] = str(
                            out / f"diagnostics_meals_case{case}_{MODES[controller]}.png")
                    specs.append(spec)
    if not variants:
        return specs
    for label, (controllers, overrides, action) in VARIANTS.items():
        for scenario in scenarios:
            for case in cases:
                for seed in variant_seeds:
                    for controller in controllers:
                        specs.append(dict(base, variant=label, scenario=scenario, case=case,
                                          seed=seed, controller=controller, overrides=overrides,
                                          insulin_action=action))
                    if action != "deviation" or label == LINEARISED:
                        specs.append(dict(base, variant=label, scenario=scenario, case=case,
                                          seed=seed, controller="fixed", overrides=overrides,
                                          insulin_action=action))
    return specs


def _mean(values):
    values = [v for v in values if v is not None]
    return float(np.mean(values)) if values else None


def _mean_peaks(learned, fixed) -> tuple[float | None, float | None]:
    """Mean postprandial peaks of a learned run and its fixed-policy pair, over the meals both
    runs reached (None for each if there are none).

    A meal that starts after a run's end, or after it diverged, has no peak: ``nan`` from
    :func:`~robustlmi.apps.glucose_study.postprandial_peaks`, ``None`` once JSON-safe. Taking
    the same meals for both keeps the comparison like for like.
    """
    def reached(v) -> bool:
        return v is not None and bool(np.isfinite(v))

    both = [(float(a), float(b)) for a, b in zip(learned, fixed, strict=True)
            if reached(a) and reached(b)]
    if not both:
        return None, None
    return float(np.mean([a for a, _ in both])), float(np.mean([b for _, b in both]))


def aggregate(rows: list[dict]) -> dict:
    """Per (variant, controller, case): rates, destabilising counts, gains, metrics vs fixed.

    Parameters
    ----------
    rows : list of dict
        Rows of :func:`run_one`. The fixed-policy rows are the reference of the learned runs
        with the same scenario, case, seed and plant.

    Returns
    -------
    dict
        One entry per ``"variant|controller|case|scope"``, ``scope`` a scenario or ``"both"``
        (the two scenarios pooled): accepted and attempted updates, accepted per simulated
        day, the gains checked on the true loop and those that destabilise it, the gain
        ranges, the status counts, the direct design's premise (controller ``"direct"``) and,
        per scenario, the metrics against the fixed policy.

    Notes
    -----
    The meal-day entries average the postprandial peaks of each learned run and of its
    fixed-policy pair over the meals both reached: a run shorter than the meal day (``hours``
    below 24), or one that diverged, has no peak for a meal after its end; a pair with no
    such meal has no mean peak (``None``).

    Examples
    --------
    >>> specs = build_specs([0], [1], ["fasting"], [], False, Path("out"), hours=0.5)
    >>> rows = [run_one(dict(spec, outcome_hours=0.5)) for spec in specs
    ...         if spec["controller"] in ("robust", "fixed")]
    >>> agg = aggregate(rows)
    >>> sorted(agg)
    ['main|robust|1|both', 'main|robust|1|fasting']
    >>> entry = agg["main|robust|1|fasting"]
    >>> entry["runs"], entry["accepted"] == rows[0]["n_accepted"]
    (1, True)
    >>> entry["metrics_vs_fixed"]["stable_runs"]["fixed"] == int(rows[1]["metrics"]["stable"])
    True
    """
    def plant(r):
        return r["insulin_action"], r["variant"] == LINEARISED

    fixed = {(r["scenario"], r["case"], r["seed"], plant(r)): r
             for r in rows if r["controller"] == "fixed"}
    groups: dict = {}
    for r in rows:
        if r["controller"] == "fixed":
            continue
        for scope in (r["scenario"], "both"):
            key = (r["variant"], r["controller"], r["case"], scope)
            groups.setdefault(key, []).append(r)
    out = {}
    for (variant, controller, case, scope), members in sorted(groups.items()):
        accepted = sum(r["n_accepted"] for r in members)
        days = sum(r["days"] for r in members)
        outcomes = [o for r in members for o in r["outcomes"]]
        bad = [dict(o, scenario=r["scenario"], seed=r["seed"]) for r in members
               for o in r["outcomes"] if not o["stable"]]
        gains = np.vstack([np.asarray(r["gains"]) for r in members])
        finals = np.vstack([np.asarray(r["gains"][-1]) for r in members])
        k0 = K0_STABILISING.ravel()
        moved = [float(np.max(np.abs(np.asarray(r["gains"]) - k0) / np.abs(k0)))
                 for r in members]
        accepted_at = [t for r in members for t in r["gain_times_min"][1:]]
        entry = {
            "variant": variant, "controller": controller, "mode": MODES[controller],
            "case": case, "scenario": scope, "runs": len(members),
            "seeds": sorted({r["seed"] for r in members}),
            "simulated_days": days, "accepted": accepted,
            "attempted": sum(r["n_attempted"] for r in members),
            "accepted_per_day": accepted / days if days else None,
            "runs_with_an_acceptance": sum(r["n_accepted"] > 0 for r in members),
            "all_certified": all(r["all_certified"] for r in members),
            "outcomes_checked": len(outcomes),
            "fallback_gains_checked": sum(o["source"] == "orthant fallback" for o in outcomes),
            "orthant_exits": sum(r["n_orthant_exits"] for r in members),
            "n_destabilising": len(bad),
            "destabilising": bad,
            "K1_range": [float(gains[:, 0].min()), float(gains[:, 0].max())],
            "K2_range": [float(gains[:, 1].min()), float(gains[:, 1].max())],
            "final_gain_median": np.median(finals, axis=0).tolist(),
            "accepted_at_range_min": ([min(accepted_at), max(accepted_at)] if accepted_at
                                      else None),
            "largest_relative_gain_change": max(moved),
            "gain_outcome_max_bg_minus_K0": _mean(
                [o["max_bg_mg_dl"] - o["reference_max_bg_mg_dl"] for o in outcomes]),
            "gain_outcome_min_bg_minus_K0": _mean(
                [o["min_bg_mg_dl"] - o["reference_min_bg_mg_dl"] for o in outcomes]),
            "gain_outcome_lowest_bg": min((o["min_bg_mg_dl"] for o in outcomes), default=None),
            "gain_outcome_minutes_below_70": sum(o["minutes_below_70"] for o in outcomes),
            "status_counts": {},
        }
        if controller == "direct":
            entry["direct"] = _direct_summary(members)
        for r in members:
            for status, count in r["status_counts"].items():
                entry["status_counts"][status] = entry["status_counts"].get(status, 0) + count
        if scope != "both":
            paired = [(r, fixed.get((r["scenario"], r["case"], r["seed"], plant(r))))
                      for r in members]
            paired = [(r, f) for r, f in paired if f is not None]
            metrics = {}
            for key in ("min_bg_mg_dl", "max_bg_mg_dl", "minutes_below_70", "tir_70_180_pct",
                        "lbgi", "hbgi", "mean_insulin", "peak_insulin"):
                metrics[key] = {"learned": _mean([r["metrics"][key] for r, _ in paired]),
                                "fixed": _mean([f["metrics"][key] for _, f in paired])}
            metrics["stable_runs"] = {"learned": sum(r["metrics"]["stable"] for r, _ in paired),
                                      "fixed": sum(f["metrics"]["stable"] for _, f in paired)}
            if scope == "meals":
                pairs = [_mean_peaks(r["metrics"]["postprandial_peaks_mg_dl"],
                                     f["metrics"]["postprandial_peaks_mg_dl"]) for r, f in paired]
                peaks = [a for a, _ in pairs]
                peaks_f = [b for _, b in pairs]
                metrics["mean_meal_peak_mg_dl"] = {"learned": _mean(peaks),
                                                   "fixed": _mean(peaks_f)}
            entry["metrics_vs_fixed"] = metrics
        out["|".join(map(str, (variant, controller, case, scope)))] = entry
    return out


def _direct_summary(members: list[dict]) -> dict:
    """The direct design's premise over the windows of ``members`` (errata E23).

    ``rho`` is the identified ball's radius, ``rho_tolerated`` the distance to instability of
    ``A_hat``, which the open-loop sector vertex ``Θ = 0`` needs ``rho`` below
    (:func:`robustlmi.apps.glucose_study.distance_to_instability`).
    """
    checks = [c for r in members for c in r.get("direct_checks", [])]
    identified = [c for c in checks if c["identified"]]
    accepted = [c for c in checks if c["accepted"] and "holds_on_true" in c]
    rho = [c["rho"] for c in identified]
    tolerated = [c["rho_tolerated"] for c in identified]
    ratio = [c["rho"] / c["rho_tolerated"] if c["rho_tolerated"] > 0 else float("inf")
             for c in identified]
    widest: dict = {}
    for c in identified:
        key = f"A{c['widest_entry'][0] + 1}{c['widest_entry'][1] + 1}"
        widest[key] = widest.get(key, 0) + 1
    return {
        "windows": len(checks),
        "identified": len(identified),
        "median_rho": float(np.median(rho)) if rho else None,
        "min_rho": float(np.min(rho)) if rho else None,
        "median_rho_tolerated": float(np.median(tolerated)) if tolerated else None,
        "median_ratio": float(np.median(ratio)) if ratio else None,
        "premise_holds": sum(c["premise_holds"] for c in identified),
        "covers_true": sum(c["covers_true"] for c in identified),
        "widest_entry_counts": widest,
        "accepted_checked": len(accepted),
        "holds_on_true": sum(c["holds_on_true"] for c in accepted),
        "largest_true_residual": (max(max(c["true_residuals"]) for c in accepted)
                                  if accepted else None),
        "same_estimate": all(c["same_estimate"] for c in identified),
    }


def _reproducer(bad: dict, variant: str, controller: str, case: int) -> str:
    overrides = VARIANTS[variant][1] if variant in VARIANTS else {}
    action = VARIANTS[variant][2] if variant in VARIANTS else "deviation"
    return (f"`simulate('{bad['scenario']}', {case}, '{controller}', seed={bad['seed']}, "
            f"settings=LEARNING.with_options(**{overrides!r}), "
            f"params=GlucoseParameters(insulin_action='{action}'), outcome_hours=4"
            + (", linearised=True" if variant == LINEARISED else "") + ")` → gain "
            f"{np.round(bad['K'], 4).tolist()} accepted at {bad['time_min']:g} min")


def write_summary(rows: list[dict], agg: dict, out: Path, meta: dict) -> list[str]:
    """Write ``summary.json`` and ``summary.md`` (every number computed from the runs).

    Parameters
    ----------
    rows : list of dict
        Rows of :func:`run_one`.
    agg : dict
        Their :func:`aggregate`.
    out : pathlib.Path
        Existing folder to write into.
    meta : dict
        The run's ``seeds``, ``variant_seeds``, ``scenarios``, ``jobs``, ``wall_time_s``,
        ``cpu_time_s`` and ``figures`` (names of the figures besides the diagnostics); stored
        whole in ``summary.json``.

    Returns
    -------
    list of str
        The lines of ``summary.md``; each ``##`` section becomes a fragment of
        :func:`write_docs`.

    Examples
    --------
    >>> import tempfile
    >>> specs = build_specs([0], [1], ["fasting"], [], False, Path("out"), hours=0.5)
    >>> rows = [run_one(dict(spec, outcome_hours=0.5)) for spec in specs
    ...         if spec["controller"] in ("robust", "fixed")]
    >>> meta = {"seeds": [0], "variant_seeds": [], "scenarios": ["fasting"], "jobs": 1,
    ...         "wall_time_s": 1.0, "cpu_time_s": 1.0, "figures": []}
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     lines = write_summary(rows, aggregate(rows), Path(folder), meta)
    ...     written = (Path(folder) / "summary.md").read_text(encoding="utf-8")
    >>> written == "\\n".join(lines)
    True
    >>> lines[0]
    '# Glucose study: learning with certified updates'
    """
    (out / "summary.json").write_text(
        json.dumps(json_safe({"meta": meta, "aggregates": agg, "runs": rows}), indent=1),
        encoding="utf-8")

    def get(variant, controller, case, scope):
        return agg.get(f"{variant}|{controller}|{case}|{scope}")

    cases = sorted({r["case"] for r in rows})
    lines = [
        "# Glucose study: learning with certified updates",
        "",
        f"Generated by `examples/glucose_learning_study.py` in {meta['wall_time_s']:.0f} s "
        f"({meta['jobs']} jobs). Main grid: seeds {meta['seeds']}, scenarios "
        f"{meta['scenarios']}; variants: seeds {meta['variant_seeds']}. Settings: off-policy "
        f"critic, sum-of-sinusoids probing |p| <= {LEARNING.probing_amplitude} µIU/mL, "
        "saturation certificate `saturation=(0, inf)`, sign constraints `K1 <= 0, K2 >= 0`, "
        f"T = {LEARNING.T} min, N = {LEARNING.n_intervals}, "
        f"confidence {LEARNING.critic_options.confidence}, "
        "deviation reading of the insulin action (docs/glucose.md). Every accepted gain is "
        f"checked on the true nonlinear loop for {OUTCOME_HOURS:g} h from the state of "
        "acceptance (same meals and noise, and at rest).",
        "",
        "## Target: at least one certified update per simulated day in every case",
        "",
        "Rates pool the fasting (4 h) and meal-day (24 h) runs of all seeds. The gains checked "
        "are every accepted gain plus every general-mode fallback gain that a frequent-mode "
        "orthant exit put in force.",
        "",
        "| case | " + " | ".join(f"{mode}: accepted / day" for mode in MODES.values())
        + " | runs with an acceptance (" + ", ".join(MODES.values()) + ") | destabilising "
        "gains / gains checked | target met (" + ", ".join(MODES.values()) + ") |",
        "| --- " * (len(MODES) + 4) + "|",
    ]
    for case in cases:
        entries = [get("main", controller, case, "both") for controller in MODES]
        if any(e is None for e in entries):
            continue
        rates = " | ".join(f"{e['accepted']} in {e['simulated_days']:.2f} d = "
                           f"{_f(e['accepted_per_day'])}" for e in entries)
        runs = ", ".join(f"{e['runs_with_an_acceptance']}/{e['runs']}" for e in entries)
        met = ", ".join(_f(e["accepted_per_day"] >= 1) for e in entries)
        lines.append(
            f"| {case} | {rates} | {runs} | {sum(e['n_destabilising'] for e in entries)} of "
            f"{sum(e['outcomes_checked'] for e in entries)} | {met} |")
    lines += [
        "",
        "## Per scenario: accepted updates, how the gain moves",
        "",
        "| scenario | case | mode | accepted / attempted | per day | K1 range | K2 range | "
        "median final K | largest change vs K0 | accepted at (min), first–last | certified | "
        "orthant exits (fallbacks checked) | destabilising / checked | lowest BG in the 4 h "
        "after a checked gain |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for scenario in meta["scenarios"]:
        for case in cases:
            for controller in MODES:
                e = get("main", controller, case, scenario)
                if e is None:
                    continue
                lines.append(
                    f"| {scenario} | {case} | {e['mode']} | {e['accepted']}/{e['attempted']} | "
                    f"{_f(e['accepted_per_day'])} | [{_f(e['K1_range'][0])}, "
                    f"{_f(e['K1_range'][1])}] | [{_f(e['K2_range'][0])}, "
                    f"{_f(e['K2_range'][1])}] | [{_f(e['final_gain_median'][0])}, "
                    f"{_f(e['final_gain_median'][1])}] | "
                    f"{_f(100 * e['largest_relative_gain_change'])} % | "
                    + (f"{e['accepted_at_range_min'][0]:g}–{e['accepted_at_range_min'][1]:g}"
                       if e["accepted_at_range_min"] else "–")
                    + f" | {_f(e['all_certified'])} | {e['orthant_exits']} "
                    f"({e['fallback_gains_checked']}) | {e['n_destabilising']} of "
                    f"{e['outcomes_checked']} | {_f(e['gain_outcome_lowest_bg'], 4)} |")
    lines += [
        "",
        "## Metrics against the fixed initial policy (means over seeds, same noise)",
        "",
        "| scenario | case | mode | min BG | max BG | min < 70 | TIR % | LBGI | HBGI | mean u | "
        "mean meal peak | next-4-h max BG vs K0 (per gain) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for scenario in meta["scenarios"]:
        for case in cases:
            for controller in MODES:
                e = get("main", controller, case, scenario)
                if e is None or "metrics_vs_fixed" not in e:
                    continue
                mv = e["metrics_vs_fixed"]

                def pair(key, digits=4, mv=mv):
                    if key not in mv:
                        return "–"
                    return f"{_f(mv[key]['learned'], digits)} / {_f(mv[key]['fixed'], digits)}"

                lines.append(
                    f"| {scenario} | {case} | {e['mode']} | {pair('min_bg_mg_dl')} | "
                    f"{pair('max_bg_mg_dl')} | {pair('minutes_below_70')} | "
                    f"{pair('tir_70_180_pct')} | {pair('lbgi', 3)} | {pair('hbgi', 3)} | "
                    f"{pair('mean_insulin', 3)} | {pair('mean_meal_peak_mg_dl')} | "
                    f"{_f(e['gain_outcome_max_bg_minus_K0'], 2)} mg/dL |")
    lines += ["", "Cells read *learned / fixed K0*.", ""]
    lines += [
        "## Why updates are refused (status counts, main grid, both scenarios)",
        "",
        "| case | mode | statuses | median λ_min(P̂) | median β (direct: ρ) |",
        "| --- | --- | --- | --- | --- |",
    ]
    for case in cases:
        for controller in MODES:
            e = get("main", controller, case, "both")
            if e is None:
                continue
            members = [r for r in rows if r["variant"] == "main" and r["case"] == case
                       and r["controller"] == controller]
            lam = _mean([r["median_lambda_min"] for r in members])
            beta = _mean([r["median_beta"] for r in members])
            counts = ", ".join(f"{k} {v}" for k, v in sorted(e["status_counts"].items()))
            lines.append(f"| {case} | {e['mode']} | {counts} | {_f(lam)} | {_f(beta)} |")
    lines += [
        "",
        "## Direct design: the identified ball against the open-loop vertex",
        "",
        "With `u >= 0` the sector vertex `Θ = 0` is the open loop `xdot = A x` whatever the "
        "gain, so the direct design certifies a gain only if one Lyapunov matrix proves every "
        "`A` of the ball `||A - A_hat||_2 <= ρ` stable: `ρ` must be below the distance to "
        "instability `ρ* = min_ω σ_min(A_hat - iωI)` of `A_hat` (bounded-real lemma); below "
        "it `K = 0` is certified at every vertex, so `ρ < ρ*` decides feasibility. Every "
        "accepted certificate is checked on the model linearised at the target, "
        f"`A = diag(-p1, -p2)`, whose own `ρ*` is {_f(distance_to_instability(A_TARGET))}/min, "
        "at both sector vertices (`Θ = 0`, `Θ = 1`). Windows of both scenarios and all seeds "
        f"of the main grid on the model; the variant *{LINEARISED}* runs the same design on "
        "the model linearised at the target (its seeds), where the data equation is exact "
        "and only the noise widens the ball.",
        "",
        "| plant | case | windows (identified) | median ρ (smallest) | median ρ* of A_hat | "
        "median ρ / ρ* | windows with ρ < ρ* | ball covers the target's A | widest box entry "
        "| accepted | certificate holds on the target's A at Θ = 0 and 1 | largest residual |",
        "| --- " * 12 + "|",
    ]
    sentences = []
    for variant, plant in (("main", "model"), (LINEARISED, "linearised")):
        for case in cases:
            e = get(variant, "direct", case, "both")
            if e is None or "direct" not in e:
                continue
            d = e["direct"]
            widest = ", ".join(f"{k} {v}" for k, v in sorted(d["widest_entry_counts"].items(),
                                                              key=lambda kv: -kv[1]))
            lines.append(
                f"| {plant} | {case} | {d['windows']} ({d['identified']}) | "
                f"{_f(d['median_rho'])} ({_f(d['min_rho'])}) | "
                f"{_f(d['median_rho_tolerated'])} | {_f(d['median_ratio'])} | "
                f"{d['premise_holds']} | {d['covers_true']} | {widest or '–'} | "
                f"{e['accepted']} | {d['holds_on_true']} of {d['accepted_checked']} | "
                f"{_f(d['largest_true_residual'])} |")
            where = "" if variant == "main" else " on the linearised plant"
            if e["accepted"] == 0 and d["identified"]:
                most = max(d["widest_entry_counts"], key=d["widest_entry_counts"].get)
                sentences.append(
                    f"Case {case}{where}: no direct update is accepted. The ball's radius is "
                    f"below the open-loop vertex's tolerance in {d['premise_holds']} of "
                    f"{d['identified']} identified windows (median ρ = {_f(d['median_rho'])}, "
                    f"smallest {_f(d['min_rho'])}, against a median ρ* = "
                    f"{_f(d['median_rho_tolerated'])}): the premise fails by a median factor "
                    f"of {_f(d['median_ratio'])}, and the widest entry of the box is mostly "
                    f"{most}.")
            elif e["accepted"]:
                sentences.append(
                    f"Case {case}{where}: {e['accepted']} direct updates accepted; the "
                    "certificate holds on the target's linearisation at both sector vertices "
                    f"for {d['holds_on_true']} of {d['accepted_checked']}; the ball covered "
                    f"the target's A in {d['covers_true']} of {d['identified']} windows.")
    if sentences:
        lines += [""] + sentences
    if not all(e["direct"]["same_estimate"] for e in agg.values() if "direct" in e):
        lines += ["", "**Warning:** a re-identified window differs from the loop's estimate."]
    variants = [v for v in VARIANTS if any(r["variant"] == v for r in rows)]
    if variants:
        lines += [
            "",
            "## Variants (what changes what)",
            "",
            "| variant | mode | case | accepted / day (fasting + meals) | destabilising | "
            "K1 range | K2 range | meal day: min BG, learned / fixed | mean meal peak |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
        ]
        for variant in variants:
            for controller in VARIANTS[variant][0]:
                for case in cases:
                    e = get(variant, controller, case, "both")
                    em = get(variant, controller, case, "meals")
                    if e is None:
                        continue
                    peak = low = "–"
                    if em is not None and "metrics_vs_fixed" in em:
                        mx = em["metrics_vs_fixed"]["mean_meal_peak_mg_dl"]
                        peak = f"{_f(mx['learned'], 4)} / {_f(mx['fixed'], 4)}"
                        mn = em["metrics_vs_fixed"]["min_bg_mg_dl"]
                        low = f"{_f(mn['learned'], 4)} / {_f(mn['fixed'], 4)}"
                    lines.append(
                        f"| {variant} | {MODES[controller]} | {case} | {e['accepted']} in "
                        f"{e['simulated_days']:.2f} d = {_f(e['accepted_per_day'])} | "
                        f"{e['n_destabilising']} of {e['outcomes_checked']} | "
                        f"[{_f(e['K1_range'][0])}, {_f(e['K1_range'][1])}] | "
                        f"[{_f(e['K2_range'][0])}, {_f(e['K2_range'][1])}] | {low} | {peak} |")
    bad = [(e, b) for e in agg.values() if e["scenario"] != "both" for b in e["destabilising"]]
    lines += ["", "## Gains that destabilise the true loop", ""]
    if bad:
        lines += [f"* {e['variant']}, case {e['case']}: "
                  + _reproducer(b, e["variant"], e["controller"], e["case"]) for e, b in bad]
    else:
        total = sum(e["outcomes_checked"] for e in agg.values() if e["scenario"] != "both")
        fallbacks = sum(e["fallback_gains_checked"] for e in agg.values()
                        if e["scenario"] != "both")
        scope = "every run, variants included" if variants else "every run of the main grid"
        lines.append(f"None: all {total} gains checked ({total - fallbacks} accepted, "
                     f"{fallbacks} frequent-mode fallbacks; {scope}) "
                     f"return the true loop to rest and never diverge within "
                     f"{OUTCOME_HOURS:g} h.")
    figures = sorted({r["figure"] for r in rows if r.get("figure")})
    if figures:
        lines += ["", "## Figures", ""] + [f"* `{name}`" for name in figures + meta["figures"]]
    lines += ["", f"Total wall time: {meta['wall_time_s']:.1f} s on {meta['jobs']} job(s), "
              f"{meta['cpu_time_s']:.0f} s of simulation in the workers.", ""]
    (out / "summary.md").write_text("\n".join(lines), encoding="utf-8")
    return lines


#: ``docs/results`` fragment of each section of ``summary.md`` (by the start of its heading).
DOC_FRAGMENTS = {
    "Target": "glucose_learning_target.md",
    "Per scenario": "glucose_learning_gains.md",
    "Metrics against": "glucose_learning_metrics.md",
    "Why updates are refused": "glucose_learning_refusals.md",
    "Direct design": "glucose_learning_direct.md",
    "Variants": "glucose_learning_variants.md",
    "Gains that destabilise": "glucose_learning_destabilising.md",
}


def write_docs(lines: list[str], folder: Path, meta: dict) -> list[Path]:
    """Write the sections of ``summary.md`` as the fragments ``docs/glucose.md`` §5 includes.

    Each fragment is one section's body (its heading left to the page), after a header naming
    the command, date, seeds, package versions and wall time; the first also carries the
    settings paragraph.

    Parameters
    ----------
    lines : list of str
        The lines of ``summary.md``, as :func:`write_summary` returns them. A ``##`` section
        is written to the fragment of :data:`DOC_FRAGMENTS` whose key starts its title; a
        fragment with no section in ``lines`` says that the run did not run it.
    folder : pathlib.Path
        Folder to write into (created if missing); ``docs/results`` for the committed
        fragments.
    meta : dict
        The run's ``command``, ``seeds``, ``variant_seeds``, ``scenarios``, ``cases``,
        ``hours``, ``wall_time_s`` and ``jobs``, for the header.

    Returns
    -------
    list of pathlib.Path
        One path per fragment of :data:`DOC_FRAGMENTS`: those written from ``lines`` first,
        then the placeholders.

    Examples
    --------
    >>> import tempfile
    >>> specs = build_specs([0], [1], ["fasting"], [], False, Path("out"), hours=0.5)
    >>> rows = [run_one(dict(spec, outcome_hours=0.5)) for spec in specs
    ...         if spec["controller"] in ("robust", "fixed")]
    >>> meta = {"command": "doctest", "seeds": [0], "variant_seeds": [], "cases": [1],
    ...         "scenarios": ["fasting"], "hours": 0.5, "jobs": 1, "wall_time_s": 1.0,
    ...         "cpu_time_s": 1.0, "figures": []}
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     lines = write_summary(rows, aggregate(rows), Path(folder), meta)
    ...     paths = write_docs(lines, Path(folder) / "docs", meta)
    ...     variants = (Path(folder) / "docs" / DOC_FRAGMENTS["Variants"]).read_text()
    >>> sorted(path.name for path in paths) == sorted(DOC_FRAGMENTS.values())
    True
    >>> "Not part of this run" in variants  # no variants were run
    True
    """
    folder.mkdir(parents=True, exist_ok=True)
    sections: list[tuple[str, list[str]]] = [("", [])]
    for line in lines:
        if line.startswith("## "):
            sections.append((line[3:], []))
        elif not line.startswith("# "):
            sections[-1][1].append(line)
    # the settings paragraph without its first sentences (the header says who ran it, how)
    intro = [line[line.index("Settings:"):] if "Settings:" in line else line
             for line in sections[0][1] if line]
    seeds = meta["seeds"]
    setting = ("Main grid: " + (f"seeds {seeds[0]}–{seeds[-1]}" if len(seeds) > 1
                                else f"seed {seeds[0]}") + ", scenarios "
               f"{', '.join(meta['scenarios'])}, cases {', '.join(map(str, meta['cases']))}"
               + (f", hours overridden to {meta['hours']:g}" if meta.get("hours") else "")
               + "; variants: " + (f"seeds {meta['variant_seeds']}" if meta["variant_seeds"]
                                   else "none") + ".")
    header = results_fragment_header(meta["command"], seeds=meta["seeds"],
                                     wall_time_s=meta["wall_time_s"], jobs=meta["jobs"],
                                     setting=setting)
    paths = []
    for title, body in sections[1:]:
        name = next((f for key, f in DOC_FRAGMENTS.items() if title.startswith(key)), None)
        if name is None:
            continue
        if name == "glucose_learning_target.md":
            body = intro + [""] + body
        while body and not body[0]:
            body = body[1:]
        path = folder / name
        path.write_text(header + "\n".join(body).rstrip() + "\n", encoding="utf-8")
        paths.append(path)
    for name in DOC_FRAGMENTS.values():  # a smaller run (e.g. --no-variants) lacks a section
        path = folder / name
        if path not in paths:
            path.write_text(header + "*Not part of this run: the command above did not run "
                            "this section (the script's defaults do).*\n", encoding="utf-8")
            paths.append(path)
    return paths


def gain_figure(rows: list[dict], path: Path) -> Path:
    """Gain trajectories ``K1(t)``, ``K2(t)`` of the main grid's first seed (meal day).

    One column per controller of :data:`MODES`, one curve per case; the figure is written
    with the Agg backend of matplotlib.

    Parameters
    ----------
    rows : list of dict
        Rows of :func:`run_one`; the ``main`` meal-day rows of the smallest seed are drawn.
    path : pathlib.Path
        The PNG file to write.

    Returns
    -------
    pathlib.Path
        ``path``.

    Examples
    --------
    >>> import tempfile
    >>> specs = build_specs([0], [1], ["meals"], [], False, Path("out"), hours=0.25)
    >>> rows = [run_one(dict(spec, figure=None, outcome_hours=0.25)) for spec in specs]
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = gain_figure(rows, Path(folder) / "gains_meals.png")
    ...     size = path.stat().st_size
    >>> path.name, size > 1000
    ('gains_meals.png', True)
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    first = min(r["seed"] for r in rows)
    fig, axes = plt.subplots(2, len(MODES), figsize=(5 * len(MODES), 6), sharex=True)
    for col, controller in enumerate(MODES):
        for r in rows:
            if (r["variant"], r["scenario"], r["seed"], r["controller"]) != (
                    "main", "meals", first, controller):
                continue
            t = np.append(np.asarray(r["gain_times_min"]) / 60.0, r["hours"])
            K = np.asarray(r["gains"])
            K = np.vstack([K, K[-1]])
            for row_, ax in enumerate(axes[:, col]):
                ax.step(t, K[:, row_], where="post",
                        label=f"case {r['case']} ({r['n_accepted']} accepted)")
        axes[0, col].set_title(f"{MODES[controller]} mode")
        axes[1, col].set_xlabel("time since start (h)")
    axes[0, 0].set_ylabel("K1 (µIU/mL per mg/dL)")
    axes[1, 0].set_ylabel("K2 (µIU/mL per 1/min)")
    for ax in axes.ravel():
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=7)
    fig.suptitle(f"Accepted gains on the meal day (seed {first})")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    """Command line: run the study; write the summary and the figures.

    Builds the runs (:func:`build_specs`), runs them through
    :func:`robustlmi.apps.runner.journaled_map` (each finished run appended to
    ``OUT/runs.jsonl``; ``--resume`` keeps those), aggregates them (:func:`aggregate`) and
    writes ``summary.md``, ``summary.json`` (:func:`write_summary`) and the figures into
    ``--out``; with ``--docs DIR`` also the fragments of ``docs/glucose.md`` §5
    (:func:`write_docs`).

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``): ``--out``, ``--jobs``, ``--seeds``,
        ``--variant-seeds``, ``--cases``, ``--scenarios``, ``--hours``, ``--no-variants``,
        ``--docs`` and ``--resume``.

    Returns
    -------
    int
        Exit status 0.

    Raises
    ------
    SystemExit
        From :mod:`argparse`, for ``--help`` or bad arguments.

    Examples
    --------
    From a shell (``make study`` runs it)::

        python examples/glucose_learning_study.py --out out/glucose_learning --jobs 2

    A smoke run (one seed, case 1, fasting, no variants):

    >>> main(["--out", "out/glucose_learning", "--seeds", "1", "--cases", "1",
    ...       "--scenarios", "fasting", "--no-variants"])  # doctest: +SKIP
    0
    """
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="out/glucose_learning")
    p.add_argument("--jobs", type=int, default=2, help="parallel jobs (joblib), default 2")
    p.add_argument("--seeds", type=int, default=5, help="seeds of the main grid (default 5)")
    p.add_argument("--variant-seeds", type=int, default=1, help="seeds of each variant")
    p.add_argument("--cases", type=int, nargs="+", default=list(CASES))
    p.add_argument("--scenarios", nargs="+", default=list(SCENARIOS), choices=SCENARIOS)
    p.add_argument("--hours", type=float, default=None, help="override the scenario length")
    p.add_argument("--no-variants", dest="variants", action="store_false")
    p.add_argument("--docs", default=None, metavar="DIR",
                   help="also write the Markdown fragments of docs/glucose.md §5 into DIR "
                        "(docs/results for the committed ones)")
    add_resume_argument(p)
    args = p.parse_args(argv)
    command = " ".join(["python examples/glucose_learning_study.py",
                        *(sys.argv[1:] if argv is None else argv)])
    out = Path(args.out)
    seeds = list(range(args.seeds))
    variant_seeds = list(range(args.variant_seeds))
    specs = build_specs(seeds, args.cases, args.scenarios, variant_seeds, args.variants, out,
                        hours=args.hours)
    # longest first, so that the two workers finish together
    order = sorted(range(len(specs)), key=lambda k: (specs[k]["scenario"] != "meals",
                                                      specs[k]["controller"] == "fixed"))
    started = time.perf_counter()
    # each finished run is appended to OUT/runs.jsonl as it finishes (--resume skips them)
    settings = {"seeds": seeds, "variant_seeds": variant_seeds, "cases": args.cases,
                "scenarios": args.scenarios, "hours": args.hours, "variants": args.variants}
    done = journaled_map(p, run_one, [specs[k] for k in order], out=out, settings=settings,
                         resume=args.resume, jobs=args.jobs, desc="glucose learning runs")
    rows = [None] * len(specs)
    for k, row in zip(order, done, strict=True):
        rows[k] = row
    figures = [gain_figure(rows, out / "gains_meals.png").name] if "meals" in args.scenarios \
        else []
    agg = aggregate(rows)
    wall = time.perf_counter() - started
    meta = {
        "command": command, "hours": args.hours,
        "seeds": seeds, "variant_seeds": variant_seeds if args.variants else [],
        "cases": args.cases, "scenarios": args.scenarios, "jobs": args.jobs,
        "outcome_hours": OUTCOME_HOURS, "settings": LEARNING.as_dict("robust"),
        "variants": {k: {"controllers": v[0], "overrides": v[1], "insulin_action": v[2]}
                     for k, v in VARIANTS.items()} if args.variants else {},
        "wall_time_s": wall,
        "cpu_time_s": float(sum(r["wall_time_s"] + r["outcome_check_time_s"] for r in rows)),
        "python": sys.version.split()[0], "platform": platform.platform(), "figures": figures,
    }
    lines = write_summary(rows, agg, out, meta)
    if args.docs:
        for path in write_docs(lines, Path(args.docs), meta):
            print(f"docs fragment written: {path}")
    print((out / "summary.md").read_text(encoding="utf-8"))
    print(f"summary and figures written to {out}; wall time {wall:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
