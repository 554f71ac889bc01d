"""Full reproduction of the paper's glucose study (Ngo & Godtliebsen, Section 3).

Runs both scenarios (fasting, a day with meals), the four uncertainty cases of Table 3 and every
controller (robust RL in general and frequent mode, optimal RL, the fixed initial policy), plus
three diagnostic variants:

* ``robust (keep saturated)``: robust RL fed with the saturated intervals, as the paper's
  algorithm is printed (no saturation check, no saturation certificate, no sign constraints);
* ``optimal (drop saturated)``: the optimal-RL baseline with the robust controllers' data rule;
* ``no insulin``: ``u = 0``, the reference for the postprandial peak reduction.

Writes the paper's eight figures as PNG, ``summary.md`` and ``summary.json`` under ``--out``
(default ``out/glucose``). Usage::

    python examples/glucose_reproduction.py --out out/glucose --jobs 2
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from robustlmi.models import glucose_plots as gp
from robustlmi.models.glucose import DEFAULT_MEALS, K0_STABILISING
from robustlmi.models.glucose_study import ControllerSettings, json_safe, simulate
from robustlmi.models.glucose_study import format_cell as _fmt

CASES = (1, 2, 3, 4)
SCENARIOS = ("fasting", "meals")
# label -> (controller, settings overrides, K0)
VARIANTS = {
    "robust": ("robust", {}, K0_STABILISING),
    "robust-frequent": ("robust-frequent", {}, K0_STABILISING),
    "optimal": ("optimal", {}, K0_STABILISING),
    "fixed": ("fixed", {}, K0_STABILISING),
    "robust (keep saturated)": (
        "robust",
        {"drop_saturated": False, "saturation_certificate": False, "sign_constraints": False},
        K0_STABILISING,
    ),
    "optimal (drop saturated)": ("optimal", {"drop_saturated": True}, K0_STABILISING),
    "no insulin": ("fixed", {}, np.zeros((1, 2))),
}


def _job(scenario: str, case: int, label: str, seed: int, base: ControllerSettings):
    controller, overrides, K0 = VARIANTS[label]
    settings = replace(base, **overrides)
    run = simulate(scenario, case, controller, seed=seed, settings=settings, K0=K0)
    return label, run


def claims(rows: list[dict]) -> list[tuple[str, str, str]]:
    """The paper's statements next to what the runs show (computed, not typed in)."""

    def pick(scenario, label, case=None):
        return [
            r
            for r in rows
            if r["scenario"] == scenario
            and r["label"] == label
            and (case is None or r["case"] == case)
        ]

    out = []
    r1 = pick("fasting", "robust", 1)[0]
    o1 = pick("fasting", "optimal", 1)[0]
    out.append(
        (
            "Fasting, case 1: robust RL brings BG from 290 to the 90 mg/dL band, stays, never < 70",
            "Fig. 1",
            f"settling {_fmt(r1['settling_time_min'])} min, final BG {_fmt(r1['final_bg_mg_dl'])}, "
            f"min BG {_fmt(r1['min_bg_mg_dl'])} mg/dL, stable {_fmt(r1['stable'])}; "
            f"{r1['n_updates_accepted']} of {r1['n_updates_attempted']} updates accepted",
        )
    )
    out.append(
        (
            "Fasting, case 1: optimal RL becomes unstable near the target",
            "Fig. 1-2",
            f"stable {_fmt(o1['stable'])}, diverged at {_fmt(o1['diverged_at_min'])} min, first "
            f"gain {o1['gains'][0] if o1['gains'] else '–'}",
        )
    )
    fr = pick("fasting", "robust")
    out.append(
        (
            "Fasting, cases 1-4: robust RL stable in every case, settling ≈ 45 min",
            "Fig. 3",
            "stable "
            + ", ".join(f"case {r['case']}: {_fmt(r['stable'])}" for r in fr)
            + "; settling "
            + ", ".join(f"{_fmt(r['settling_time_min'])}" for r in fr)
            + " min",
        )
    )
    mr = pick("meals", "robust")
    out.append(
        (
            "Meals, cases 1-4: no BG below 70 mg/dL",
            "Fig. 7",
            "min BG " + ", ".join(f"case {r['case']}: {_fmt(r['min_bg_mg_dl'], 4)}" for r in mr),
        )
    )
    peaks = [r["peak_insulin"] for r in mr]
    means = [r["mean_insulin"] for r in mr]
    red = [r.get("postprandial_peak_reduction_mg_dl") for r in mr]
    ordered = all(a >= b for a, b in zip(means, means[1:], strict=False))
    out.append(
        (
            "Meals: case 1 most aggressive, case 4 least (insulin, postprandial reduction)",
            "Fig. 7-8",
            "mean insulin "
            + ", ".join(f"{m:.4g}" for m in means)
            + "; peak insulin "
            + ", ".join(f"{p:.4g}" for p in peaks)
            + "; mean postprandial peak reduction vs no insulin "
            + ", ".join(_fmt(x) for x in red)
            + " mg/dL"
            + f"; mean insulin non-increasing from case 1 to 4: {_fmt(ordered)}",
        )
    )
    acc = [c for r in rows if r["label"].startswith("robust") for c in r["certificates"]]
    ok = all(c["status"] == "certified" and c["decay_rate"] > 0 for c in acc)
    out.append(
        (
            "Every accepted robust gain carries its certificate",
            "Thm. 1-2",
            f"{len(acc)} accepted robust gains over all runs; all certified with alpha > 0: "
            f"{_fmt(ok)}",
        )
    )
    ks = pick("fasting", "robust (keep saturated)") + pick("meals", "robust (keep saturated)")
    bad = [f"{r['scenario']} case {r['case']}" for r in ks if not r["stable"]]
    out.append(
        (
            "(diagnostic) robust RL fed saturated data, as printed",
            "DESIGN pitfalls",
            f"{sum(r['n_updates_accepted'] for r in ks)} gains accepted over 8 runs; "
            "unstable runs: " + (", ".join(bad) if bad else "none"),
        )
    )
    return out


def write_summary(rows: list[dict], out: Path, meta: dict) -> None:
    """Write ``summary.json`` and ``summary.md``."""
    (out / "summary.json").write_text(
        json.dumps(json_safe({"meta": meta, "runs": rows}), indent=2), encoding="utf-8"
    )
    cols = [
        ("scenario", "scenario"),
        ("case", "case"),
        ("label", "controller"),
        ("stable", "stable"),
        ("settling_time_min", "settling (min)"),
        ("min_bg_mg_dl", "min BG"),
        ("max_postprandial_mg_dl", "max meal peak"),
        ("minutes_below_70", "min < 70"),
        ("tir_70_180_pct", "TIR %"),
        ("tar_180_pct", "TAR %"),
        ("lbgi", "LBGI"),
        ("hbgi", "HBGI"),
        ("mean_insulin", "mean u"),
        ("peak_insulin", "peak u"),
        ("postprandial_peak_reduction_mg_dl", "meal-peak reduction"),
        ("updates", "accepted/attempted"),
        ("diverged_at_min", "diverged at (min)"),
        ("wall_time_s", "wall (s)"),
    ]
    lines = [
        "# Glucose study: measured results",
        "",
        f"Generated by `examples/glucose_reproduction.py` (seed {meta['seed']}, "
        f"T = {meta['settings']['T']} min, N = {meta['settings']['n_intervals']}, "
        f"confidence {meta['settings']['confidence']}). BG in mg/dL, insulin above basal "
        "`u = i - i_b` in µIU/mL. Units and interpretation: `docs/glucose.md`.",
        "",
        "## Paper's statements against the simulation",
        "",
        "| statement | paper | measured |",
        "| --- | --- | --- |",
    ]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in claims(rows)]
    lines += [
        "",
        "## All runs",
        "",
        "| " + " | ".join(c[1] for c in cols) + " |",
        "|" + " --- |" * len(cols),
    ]
    for r in rows:
        vals = []
        for key, _ in cols:
            if key == "updates":
                vals.append(f"{r['n_updates_accepted']}/{r['n_updates_attempted']}")
            else:
                vals.append(_fmt(r.get(key)))
        lines.append("| " + " | ".join(vals) + " |")
    lines += ["", f"Total wall time: {meta['wall_time_s']:.1f} s on {meta['jobs']} job(s).", ""]
    (out / "summary.md").write_text("\n".join(lines), encoding="utf-8")


def make_figures(runs: dict, out: Path) -> list[Path]:
    """The paper's Figs. 1-8 from the runs keyed by ``(scenario, case, label)``."""
    f = gp.FIGURE_NAMES
    paths = [
        gp.plot_bg(
            [runs["fasting", 1, "robust"], runs["fasting", 1, "optimal"]],
            out / f[1],
            title="Fig. 1: BG, nominal case, no meal: robust RL vs optimal RL",
            by="controller",
            minutes=True,
        ),
        gp.plot_insulin(
            [runs["fasting", 1, "robust"], runs["fasting", 1, "optimal"]],
            out / f[2],
            title="Fig. 2: insulin, nominal case, no meal",
            by="controller",
            minutes=True,
        ),
        gp.plot_bg(
            [runs["fasting", c, "robust"] for c in CASES],
            out / f[3],
            title="Fig. 3: BG under robust RL, no meal, cases 1-4",
            minutes=True,
        ),
        gp.plot_insulin(
            [runs["fasting", c, "robust"] for c in CASES],
            out / f[4],
            title="Fig. 4: insulin under robust RL, no meal, cases 1-4",
            minutes=True,
        ),
        gp.plot_gains(
            [runs["fasting", c, "robust"] for c in CASES]
            + [runs["fasting", 1, "robust (keep saturated)"]],
            out / f[5],
            title="Fig. 5: gains K1, K2 under robust RL, no meal",
            labels=[f"case {c}" for c in CASES] + ["case 1, keep saturated"],
        ),
        gp.plot_carbs(DEFAULT_MEALS, out / f[6]),
        gp.plot_bg(
            [runs["meals", c, "robust"] for c in CASES],
            out / f[7],
            title="Fig. 7: BG under robust RL with meals, cases 1-4",
        ),
        gp.plot_insulin(
            [runs["meals", c, "robust"] for c in CASES],
            out / f[8],
            title="Fig. 8: insulin under robust RL with meals, cases 1-4",
        ),
    ]
    return paths


def main(argv: list[str] | None = None) -> int:
    """Run everything; return 0."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="out/glucose", help="output folder (default out/glucose)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--jobs", type=int, default=2, help="parallel jobs (joblib), default 2")
    p.add_argument("--T", type=float, default=ControllerSettings().T)
    p.add_argument("--n-intervals", type=int, default=ControllerSettings().n_intervals)
    p.add_argument("--confidence", type=float, default=ControllerSettings().confidence)
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    base = ControllerSettings(T=args.T, n_intervals=args.n_intervals, confidence=args.confidence)
    jobs = [
        (s, c, label)
        for s in SCENARIOS
        for c in CASES
        for label in VARIANTS
        if not (label == "no insulin" and s == "fasting")
    ]
    started = time.perf_counter()
    if args.jobs > 1:
        from joblib import Parallel, delayed

        results = Parallel(n_jobs=args.jobs)(
            delayed(_job)(s, c, label, args.seed, base) for s, c, label in jobs
        )
    else:
        try:
            from tqdm import tqdm
        except ImportError:  # pragma: no cover

            def tqdm(x, **_):
                return x

        results = [_job(s, c, label, args.seed, base) for s, c, label in tqdm(jobs)]
    runs = {(s, c, label): run for (s, c, _), (label, run) in zip(jobs, results, strict=False)}
    rows = []
    for (s, c, label), run in runs.items():
        row = {"label": label, **run.summary()}
        peaks = run.metrics["postprandial_peaks_mg_dl"]
        row["max_postprandial_mg_dl"] = max(peaks) if peaks else None
        ref = runs.get((s, c, "no insulin"))
        if s == "meals" and ref is not None and label != "no insulin":
            red = [
                a - b for a, b in zip(ref.metrics["postprandial_peaks_mg_dl"], peaks, strict=False)
            ]
            row["postprandial_peak_reduction_per_meal_mg_dl"] = red
            row["postprandial_peak_reduction_mg_dl"] = float(np.mean(red))
        rows.append(row)
    figures = make_figures(runs, out)
    wall = time.perf_counter() - started
    meta = {
        "seed": args.seed,
        "jobs": args.jobs,
        "settings": {
            "T": base.T,
            "n_intervals": base.n_intervals,
            "confidence": base.confidence,
            "Q": base.Q,
            "R": base.R,
        },
        "meals": DEFAULT_MEALS,
        "wall_time_s": wall,
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "figures": [str(f.name) for f in figures],
    }
    write_summary(rows, out, meta)
    print((out / "summary.md").read_text(encoding="utf-8"))
    print(f"figures and summary written to {out} in {wall:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
