"""Full reproduction of the paper's glucose study (Ngo & Godtliebsen, Section 3).

Runs both scenarios (fasting, a day with meals), the four uncertainty cases of Table 3 and every
controller (robust RL in general and frequent mode, optimal RL, the fixed initial policy), plus
three diagnostic variants:

* ``robust (keep saturated)``: robust RL fed with the saturated intervals, as the paper's
  algorithm is printed (no saturation check, no saturation certificate, no sign constraints);
* ``optimal (drop saturated)``: the optimal-RL baseline with the robust controllers' data rule;
* ``no insulin``: ``u = 0``, the reference for the postprandial peak reduction.

Writes the paper's eight figures as PNG, ``summary.md`` and ``summary.json`` under ``--out``
(default ``out/glucose``). With ``--docs docs/results`` it also writes the Markdown fragments
that ``docs/glucose.md`` §4 includes (every measured number of that section) and a copy of
each figure, ``glucose-fig*.png``, which that section shows. Usage::

    python examples/glucose_reproduction.py --out out/glucose --jobs 2
    python examples/glucose_reproduction.py --out out/glucose --jobs 2 --docs docs/results
"""

from __future__ import annotations

import argparse
import json
import platform
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from robustlmi import analysis
from robustlmi.apps import glucose_plots as gp
from robustlmi.apps.glucose_claims import SETTLING_WINDOW_MIN
from robustlmi.apps.glucose_study import (
    ControllerSettings,
    simulate,
)
from robustlmi.apps.reporting import format_cell as _fmt
from robustlmi.apps.reporting import json_safe, results_fragment_header
from robustlmi.apps.runner import add_resume_argument, journaled_map
from robustlmi.exceptions import InvalidInputError
from robustlmi.models.glucose import (
    DEFAULT_MEALS,
    HYPO_MG_DL,
    K0_STABILISING,
    GlucoseParameters,
    linearized_A,
)
from robustlmi.options import CriticOptions

__all__ = [
    "CASES",
    "SCENARIOS",
    "VARIANTS",
    "RUN_COLUMNS",
    "linearised_certificate_check",
    "claims",
    "runs_table",
    "write_summary",
    "make_figures",
    "write_docs",
    "copy_figures",
    "main",
]

#: The uncertainty cases of the paper's Table 3 that the reproduction runs.
CASES = (1, 2, 3, 4)
#: The two scenarios of Section 3: fasting from 290 mg/dL, and a day with meals.
SCENARIOS = ("fasting", "meals")
#: Controllers of the reproduction: label -> (controller of
#: :func:`~robustlmi.apps.glucose_study.simulate`, overrides of its
#: :class:`~robustlmi.apps.glucose_study.ControllerSettings`, initial gain K0). The first four
#: are the paper's; the last three are the diagnostic variants of the module docstring.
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


def _job(job: tuple[str, int, str, int, ControllerSettings]):
    """One run: ``(scenario, case, label, seed, base settings)`` -> ``(label, GlucoseRun)``."""
    scenario, case, label, seed, base = job
    controller, overrides, K0 = VARIANTS[label]
    settings = base.with_options(**overrides)
    run = simulate(scenario, case, controller, seed=seed, settings=settings, K0=K0)
    return label, run


def linearised_certificate_check(run, params: GlucoseParameters | None = None) -> dict:
    """Check each accepted certificate of ``run`` on the plant linearised at the target.

    For an accepted record (gain ``K`` in force, new gain ``K_next``, claimed rate ``alpha``)
    the certificate is *false* when ``V = x^T P x`` with the true value kernel ``P`` of ``K``
    (Q = I, R = 1) does not decay at rate ``alpha`` along ``A - B K_next``, ``A`` the
    linearisation at ``g = chi = 0`` (docs/errata.md, E15; the test
    ``test_saturated_data_break_the_certificate_silently``).

    Parameters
    ----------
    run : GlucoseRun
        A run of :func:`~robustlmi.apps.glucose_study.simulate`; its accepted records are
        checked.
    params : GlucoseParameters, optional
        Model whose linearisation at the target is the reference (``linearized_A(params)``,
        ``params.B``); default ``GlucoseParameters()``.

    Returns
    -------
    dict
        ``accepted`` (accepted records of ``run``), ``false_on_linearisation`` (those whose
        certificate residual on the true kernel exceeds ``1e-7 * max|P|``) and
        ``no_value_kernel`` (those whose gain in force does not stabilise the linearisation,
        so that it has no finite value kernel and is not checked).

    Notes
    -----
    The check uses :func:`robustlmi.analysis.value_kernel` and
    :func:`robustlmi.analysis.certificate_residual` (the largest eigenvalue of
    ``P (A - B K_next) + (A - B K_next)^T P + alpha P``, the decay of Theorem 1 on the true
    ``P``). :func:`main` runs it on the ``robust (keep saturated)`` runs only.

    Examples
    --------
    Robust RL fed the saturated intervals, as the algorithm is printed, for half an hour:

    >>> from robustlmi.apps.glucose_study import get_scenario
    >>> controller, overrides, K0 = VARIANTS["robust (keep saturated)"]
    >>> run = simulate(get_scenario("fasting", hours=0.5), 1, controller, K0=K0,
    ...                settings=ControllerSettings().with_options(**overrides))
    >>> check = linearised_certificate_check(run)
    >>> sorted(check)
    ['accepted', 'false_on_linearisation', 'no_value_kernel']
    >>> check["accepted"] == len(run.accepted)
    True
    """
    params = params or GlucoseParameters()
    A, B = linearized_A(params), params.B
    Q, R = np.eye(2), np.eye(1)
    false = no_kernel = 0
    for rec in run.accepted:
        try:
            P_true = analysis.value_kernel(A, B, rec.K, Q, R)
        except InvalidInputError:  # K does not stabilise the linearisation: no finite kernel
            no_kernel += 1
            continue
        residual = analysis.certificate_residual(A, B, rec.K_next, P_true, rec.decay_rate)
        false += bool(residual > 1e-7 * np.abs(P_true).max())
    return {"accepted": len(run.accepted), "false_on_linearisation": false,
            "no_value_kernel": no_kernel}


def _pick(rows, scenario, label, case=None):
    return [r for r in rows if r["scenario"] == scenario and r["label"] == label
            and (case is None or r["case"] == case)]


def _yes(flag: bool) -> str:
    return "yes" if flag else "**no**"


def claims(rows: list[dict]) -> list[tuple[str, str, str, str]]:
    """The paper's statements next to what the runs show (computed, not typed in).

    Parameters
    ----------
    rows : list of dict
        One row per run, as :func:`main` builds them: ``{"label": label, **run.summary()}``
        (``label`` a key of :data:`VARIANTS`), with the fields :func:`main` adds. The fasting
        ``robust`` and ``optimal`` rows of case 1 must be there; the other statements read
        whatever rows there are.

    Returns
    -------
    list of tuple of str
        ``(statement, where in the paper, measured, reproduced?)`` per statement; the
        measured values and the verdicts are computed from the rows.

    Raises
    ------
    robustlmi.exceptions.InvalidInputError
        If ``rows`` lack the fasting ``robust`` or ``optimal`` row of case 1.

    See Also
    --------
    robustlmi.apps.glucose_claims : the same statements checked over many seeds.

    Examples
    --------
    Two half-hour fasting runs, robust and optimal RL in case 1:

    >>> from robustlmi.apps.glucose_study import get_scenario
    >>> scenario = get_scenario("fasting", hours=0.5)
    >>> runs = {label: simulate(scenario, 1, label) for label in ("robust", "optimal")}
    >>> rows = [{"label": label, **run.summary()} for label, run in runs.items()]
    >>> statement, where, measured, verdict = claims(rows)[1]
    >>> statement
    'Fasting, case 1: optimal RL becomes unstable near the target'
    >>> verdict
    'yes (insulin diverges; BG does not fall below 70)'
    """
    out = []
    case1 = {label: _pick(rows, "fasting", label, 1) for label in ("robust", "optimal")}
    missing = [label for label, picked in case1.items() if not picked]
    if missing:
        raise InvalidInputError(f"rows must hold the fasting run of case 1 under each of "
                                f"'robust' and 'optimal'; missing: {', '.join(missing)}")
    r1, o1 = case1["robust"][0], case1["optimal"][0]
    outcome = bool(r1["stable"]) and r1["min_bg_mg_dl"] >= HYPO_MG_DL
    out.append(
        (
            "Fasting, case 1: robust RL brings BG from 290 to the 90 mg/dL band, stays, never < 70",
            "Fig. 1",
            f"settling {_fmt(r1['settling_time_min'])} min, final BG {_fmt(r1['final_bg_mg_dl'])}, "
            f"min BG {_fmt(r1['min_bg_mg_dl'])} mg/dL, stable {_fmt(r1['stable'])}; "
            f"**{r1['n_updates_accepted']} of {r1['n_updates_attempted']} updates accepted**",
            f"outcome {_yes(outcome)}; learning {_yes(r1['n_updates_accepted'] > 0)}",
        )
    )
    first = o1.get("first_estimate") or {}
    out.append(
        (
            "Fasting, case 1: optimal RL becomes unstable near the target",
            "Fig. 1-2",
            f"stable {_fmt(o1['stable'])}, diverged at {_fmt(o1['diverged_at_min'])} min; first "
            f"estimate at {_fmt(first.get('time_min'))} min with P̂22 = "
            f"{_fmt(first.get('P22'), 4)}, first gain "
            f"{_gain(o1['gains'][0]) if o1['gains'] else '–'}; "
            f"min BG {_fmt(o1['min_bg_mg_dl'], 4)} mg/dL (BG is driven *to* the target, not "
            "below it)",
            _yes(not o1["stable"])
            + (f" (insulin diverges; BG does not fall below {HYPO_MG_DL:g})"
               if not o1["stable"] and o1["min_bg_mg_dl"] >= HYPO_MG_DL else ""),
        )
    )
    fr = _pick(rows, "fasting", "robust")
    settle = [r["settling_time_min"] for r in fr]
    low, high = SETTLING_WINDOW_MIN
    near45 = all(s is not None and low <= s <= high for s in settle)
    out.append(
        (
            "Fasting, cases 1-4: robust RL stable in every case, settling ≈ 45 min",
            "Fig. 3",
            "stable "
            + ", ".join(f"case {r['case']}: {_fmt(r['stable'])}" for r in fr)
            + "; settling "
            + ", ".join(f"{_fmt(x)}" for x in settle)
            + " min",
            f"stability {_yes(all(r['stable'] for r in fr))}; 45 min {_yes(near45)}",
        )
    )
    mr = _pick(rows, "meals", "robust")
    out.append(
        (
            "Meals, cases 1-4: no BG below 70 mg/dL",
            "Fig. 7",
            "min BG " + ", ".join(f"case {r['case']}: {_fmt(r['min_bg_mg_dl'], 4)}" for r in mr)
            + " mg/dL; minutes below 70: " + ", ".join(_fmt(r["minutes_below_70"]) for r in mr)
            + "; stable in all: " + _fmt(all(r["stable"] for r in mr)),
            _yes(all(r["min_bg_mg_dl"] >= HYPO_MG_DL for r in mr)) + " (structurally, see §2.1)",
        )
    )
    peaks = [r["peak_insulin"] for r in mr]
    means = [r["mean_insulin"] for r in mr]
    red = [r.get("postprandial_peak_reduction_mg_dl") for r in mr]
    ordered = all(a > b for a, b in zip(means, means[1:], strict=False))
    out.append(
        (
            "Meals: case 1 most aggressive, case 4 least (insulin, postprandial reduction)",
            "Fig. 7-8",
            "accepted updates "
            + ", ".join(str(r["n_updates_accepted"]) for r in mr)
            + "; mean insulin "
            + ", ".join(f"{m:.4g}" for m in means)
            + " µIU/mL; peak insulin "
            + ", ".join(f"{p:.4g}" for p in peaks)
            + "; mean postprandial peak reduction vs no insulin "
            + ", ".join(_fmt(x) for x in red)
            + " mg/dL"
            + f"; mean insulin decreasing from case 1 to 4: {_fmt(ordered)}",
            _yes(ordered),
        )
    )
    acc = [c for r in rows if r["label"].startswith("robust") for c in r["certificates"]]
    ok = all(c["status"] == "certified" and c["decay_rate"] > 0 for c in acc)
    default = sum(r["n_updates_accepted"] for r in rows if r["label"] in ("robust",
                                                                          "robust-frequent"))
    out.append(
        (
            "Every accepted robust gain carries its certificate",
            "Thm. 1-2",
            f"{len(acc)} accepted robust gains over all runs ({default} in the default robust "
            f"and robust-frequent runs); all certified with α > 0: {_fmt(ok)}",
            _yes(ok) + " (but see the keep-saturated runs: certified is not true)",
        )
    )
    ks = _pick(rows, "fasting", "robust (keep saturated)") + _pick(
        rows, "meals", "robust (keep saturated)")
    bad = [f"{r['scenario']} case {r['case']}" for r in ks if not r["stable"]]
    n_ks = sum(r["n_updates_accepted"] for r in ks)
    n_false = sum(r["linearised_check"]["false_on_linearisation"] for r in ks)
    out.append(
        (
            "(diagnostic) robust RL fed saturated data, as printed",
            "docs/errata.md, E15",
            f"{n_ks} gains accepted over {len(ks)} runs, {n_false} of them with a certificate "
            "that is false on the plant linearised at the target; unstable runs: "
            + (", ".join(bad) if bad else "none"),
            "–",
        )
    )
    return out


#: Columns of the all-runs table: (row key, header).
RUN_COLUMNS = [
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


def runs_table(rows: list[dict]) -> list[str]:
    """The all-runs table, one row per run with the columns of :data:`RUN_COLUMNS`.

    Parameters
    ----------
    rows : list of dict
        One row per run (see :func:`claims`), with ``n_updates_accepted`` and
        ``n_updates_attempted``; another column missing from a row, or ``None``, is shown as
        a dash.

    Returns
    -------
    list of str
        Markdown lines: the header, the separator, then one line per row.

    Examples
    --------
    >>> from robustlmi.apps.glucose_study import get_scenario
    >>> run = simulate(get_scenario("fasting", hours=0.5), 1, "fixed")
    >>> lines = runs_table([{"label": "fixed", **run.summary()}])
    >>> len(lines)
    3
    >>> [cell.strip() for cell in lines[2].split("|")[1:4]]
    ['fasting', '1', 'fixed']
    """
    lines = ["| " + " | ".join(c[1] for c in RUN_COLUMNS) + " |",
             "|" + " --- |" * len(RUN_COLUMNS)]
    for r in rows:
        vals = []
        for key, _ in RUN_COLUMNS:
            if key == "updates":
                vals.append(f"{r['n_updates_accepted']}/{r['n_updates_attempted']}")
            else:
                vals.append(_fmt(r.get(key)))
        lines.append("| " + " | ".join(vals) + " |")
    return lines


def write_summary(rows: list[dict], out: Path, meta: dict) -> None:
    """Write ``summary.json`` and ``summary.md`` into ``out``.

    Parameters
    ----------
    rows : list of dict
        One row per run (see :func:`claims`).
    out : pathlib.Path
        Existing folder to write into.
    meta : dict
        The run's settings: ``seed``, ``jobs``, ``wall_time_s`` and ``settings`` (with ``T``,
        ``n_intervals`` and ``confidence``); stored whole in ``summary.json``.

    Returns
    -------
    None
        The two files are written; ``summary.md`` holds the table of :func:`claims` and the
        table of :func:`runs_table`.

    Examples
    --------
    >>> import json, tempfile
    >>> from robustlmi.apps.glucose_study import get_scenario
    >>> scenario = get_scenario("fasting", hours=0.5)
    >>> runs = {label: simulate(scenario, 1, label) for label in ("robust", "optimal")}
    >>> rows = [{"label": label, **run.summary()} for label, run in runs.items()]
    >>> meta = {"seed": 0, "jobs": 1, "wall_time_s": 0.1,
    ...         "settings": {"T": 1.0, "n_intervals": 10, "confidence": 0.95}}
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     write_summary(rows, Path(folder), meta)
    ...     text = (Path(folder) / "summary.md").read_text(encoding="utf-8")
    ...     stored = json.loads((Path(folder) / "summary.json").read_text(encoding="utf-8"))
    >>> text.splitlines()[0]
    '# Glucose study: measured results'
    >>> [run["controller"] for run in stored["runs"]]
    ['robust', 'optimal']
    """
    (out / "summary.json").write_text(
        json.dumps(json_safe({"meta": meta, "runs": rows}), indent=2), encoding="utf-8"
    )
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
        "| statement | paper | measured | reproduced? |",
        "| --- | --- | --- | --- |",
    ]
    lines += [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in claims(rows)]
    lines += ["", "## All runs", ""] + runs_table(rows)
    lines += ["", f"Total wall time: {meta['wall_time_s']:.1f} s on {meta['jobs']} job(s).", ""]
    (out / "summary.md").write_text("\n".join(lines), encoding="utf-8")


def make_figures(runs: dict, out: Path) -> list[Path]:
    """Draw the paper's Figs. 1-8 as PNG files in ``out``.

    Parameters
    ----------
    runs : dict
        :class:`~robustlmi.apps.glucose_study.GlucoseRun` objects keyed by
        ``(scenario, case, label)``, ``label`` a key of :data:`VARIANTS`: the ``robust`` runs
        of both scenarios and every case, the fasting ``optimal`` and ``robust (keep
        saturated)`` runs of case 1.
    out : pathlib.Path
        Existing folder to write into; the file names are
        :data:`robustlmi.apps.glucose_plots.FIGURE_NAMES`.

    Returns
    -------
    list of pathlib.Path
        The eight figures, Fig. 1 first.

    Raises
    ------
    KeyError
        If a run that a figure needs is not in ``runs``.

    Examples
    --------
    One short run standing in for every run a figure needs:

    >>> import collections, tempfile
    >>> from robustlmi.apps.glucose_study import get_scenario
    >>> run = simulate(get_scenario("fasting", hours=0.5), 1, "fixed")
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     paths = make_figures(collections.defaultdict(lambda: run), Path(folder))
    ...     sizes = [path.stat().st_size for path in paths]
    >>> [path.name for path in paths] == list(gp.FIGURE_NAMES.values())
    True
    >>> min(sizes) > 1000
    True
    """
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
        gp.plot_carbs(DEFAULT_MEALS, out / f[6], title="Fig. 6: carbohydrate intake per meal"),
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


def _gain(K) -> str:
    return "[" + ", ".join(f"{x:.3g}" for x in np.asarray(K, dtype=float).ravel()) + "]"


def _statuses(counts: dict) -> str:
    return ", ".join(f"{k} {v}" for k, v in sorted(counts.items())) or "–"


def write_docs(rows: list[dict], folder: Path, meta: dict) -> list[Path]:
    """Write the Markdown fragments that ``docs/glucose.md`` §4 includes.

    Every measured number of that section is in one of these fragments, written from the runs;
    each starts with the command that wrote it, the date, seed, package versions and wall time
    (:func:`robustlmi.apps.reporting.results_fragment_header`).

    Parameters
    ----------
    rows : list of dict
        One row per run, as :func:`main` builds them (see :func:`claims`), including the
        fields the fragments need beyond ``run.summary()`` (``n_intervals``,
        ``median_lambda_min``, ``beta_range``, ``first_estimate``, ``max_abs_gain``,
        ``mean_saturated_share_accepted``, and ``linearised_check`` on the ``robust (keep
        saturated)`` rows).
    folder : pathlib.Path
        Folder to write into (created if missing); ``docs/results`` for the committed
        fragments.
    meta : dict
        The run's ``command``, ``seed``, ``wall_time_s`` and ``jobs``, for the header.

    Returns
    -------
    list of pathlib.Path
        The six fragments written: the claims table, the refused updates, the keep-saturated
        diagnostic, the optimal-RL runs, the frequent mode and the all-runs table.

    Examples
    --------
    Rows of two half-hour fasting runs, completed as :func:`main` completes them:

    >>> import tempfile
    >>> from robustlmi.apps.glucose_study import get_scenario
    >>> scenario = get_scenario("fasting", hours=0.5)
    >>> runs = {label: simulate(scenario, 1, label) for label in ("robust", "optimal")}
    >>> rows = [_enrich({"label": label, **run.summary()}, run, T=1.0)
    ...         for label, run in runs.items()]
    >>> meta = {"command": "doctest", "seed": 0, "wall_time_s": 0.1, "jobs": 1}
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     paths = write_docs(rows, Path(folder), meta)
    ...     first = paths[0].read_text(encoding="utf-8")
    >>> [path.name for path in paths]  # doctest: +NORMALIZE_WHITESPACE
    ['glucose_reproduction.md', 'glucose_no_update.md', 'glucose_keep_saturated.md',
     'glucose_optimal.md', 'glucose_frequent.md', 'glucose_reproduction_runs.md']
    >>> first.startswith("<!-- written by: doctest")
    True
    """
    folder.mkdir(parents=True, exist_ok=True)
    header = results_fragment_header(meta["command"], seeds=meta["seed"],
                                     wall_time_s=meta["wall_time_s"], jobs=meta["jobs"])
    fragments: dict[str, list[str]] = {}

    lines = ["| paper's statement | paper | measured here | reproduced? |",
             "| --- | --- | --- | --- |"]
    lines += [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in claims(rows)]
    fragments["glucose_reproduction.md"] = lines

    lines = ["| scenario | case | intervals dropped as saturated / all | accepted / attempted | "
             "statuses | median λ_min(P̂) | β = ‖D‖₂, min–max |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        if r["label"] != "robust":
            continue
        beta = r["beta_range"]
        lines.append(
            f"| {r['scenario']} | {r['case']} | {r['n_intervals_dropped_saturated']} of "
            f"{r['n_intervals']} | {r['n_updates_accepted']}/{r['n_updates_attempted']} | "
            f"{_statuses(r['update_status_counts'])} | {_fmt(r['median_lambda_min'])} | "
            + (f"{beta[0]:.2g}–{beta[1]:.2g}" if beta else "–") + " |")
    fragments["glucose_no_update.md"] = lines

    ks = [r for r in rows if r["label"] == "robust (keep saturated)"]
    lines = ["| scenario | case | accepted / attempted | mean saturated share of accepted "
             "windows | certificates false on the linearisation | largest \\|K\\| | first "
             "accepted gains | stable | diverged at (min) |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in ks:
        chk = r["linearised_check"]
        false = f"{chk['false_on_linearisation']} of {chk['accepted']}"
        if chk["no_value_kernel"]:
            false += f" ({chk['no_value_kernel']} with no finite value kernel)"
        lines.append(
            f"| {r['scenario']} | {r['case']} | {r['n_updates_accepted']}/"
            f"{r['n_updates_attempted']} | {_fmt(r['mean_saturated_share_accepted'])} | {false} | "
            f"{_fmt(r['max_abs_gain'])} | "
            + (", ".join(_gain(k) for k in r["gains"][:4]) + (", …" if len(r["gains"]) > 4
                                                               else "") if r["gains"] else "–")
            + f" | {_fmt(r['stable'])} | {_fmt(r['diverged_at_min'])} |")
    n_acc = sum(r["n_updates_accepted"] for r in ks)
    n_false = sum(r["linearised_check"]["false_on_linearisation"] for r in ks)
    certified = all(c["status"] == "certified" and c["decay_rate"] > 0
                    for r in ks for c in r["certificates"])
    unstable = [f"{r['scenario']}, case {r['case']} (at {_fmt(r['diverged_at_min'])} min)"
                for r in ks if not r["stable"]]
    lines += ["",
              f"Over these {len(ks)} runs, {n_acc} gains were accepted; every one certified "
              f"with α > 0: {_fmt(certified)}. For {n_false} of them the certificate is false "
              "on the plant linearised at the target, for the true value kernel of the gain "
              "they replaced (`robustlmi.analysis.value_kernel` and `certificate_residual` on "
              "`linearized_A(params)`, `params.B`, Q = I, R = 1). Runs that diverged or ended "
              "away from the target with seed "
              f"{meta['seed']}: " + ("; ".join(unstable) if unstable else "none") + "."]
    fragments["glucose_keep_saturated.md"] = lines

    lines = ["| scenario | case | controller | accepted / attempted | first estimate at (min) | "
             "P̂22 of the first estimate | first gain | stable | diverged at (min) |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        if not r["label"].startswith("optimal"):
            continue
        first = r.get("first_estimate") or {}
        lines.append(
            f"| {r['scenario']} | {r['case']} | {r['label']} | {r['n_updates_accepted']}/"
            f"{r['n_updates_attempted']} | {_fmt(first.get('time_min'))} | "
            f"{_fmt(first.get('P22'), 4)} | "
            + (_gain(r["gains"][0]) if r["gains"] else "–")
            + f" | {_fmt(r['stable'])} | {_fmt(r['diverged_at_min'])} |")
    fragments["glucose_optimal.md"] = lines

    lines = ["| scenario | case | accepted / attempted | orthant exits | stable |",
             "| --- | --- | --- | --- | --- |"]
    lines += [f"| {r['scenario']} | {r['case']} | {r['n_updates_accepted']}/"
              f"{r['n_updates_attempted']} | {r['n_orthant_exits']} | {_fmt(r['stable'])} |"
              for r in rows if r["label"] == "robust-frequent"]
    fragments["glucose_frequent.md"] = lines

    fragments["glucose_reproduction_runs.md"] = runs_table(rows) + [
        "", "BG in mg/dL, insulin above basal `u = i - i_b` in µIU/mL; `wall (s)` is the "
        "learning run's own wall time."]

    paths = []
    for name, body in fragments.items():
        path = folder / name
        path.write_text(header + "\n".join(body) + "\n", encoding="utf-8")
        paths.append(path)
    return paths


def _enrich(row: dict, run, T: float) -> dict:
    """Add what the docs fragments need and ``run.summary()`` does not hold."""
    estimates = [r for r in run.records if r.P_hat is not None]
    row["n_intervals"] = int(round(run.scenario.hours * 60 / T))
    row["median_lambda_min"] = (float(np.median([np.linalg.eigvalsh(r.P_hat)[0]
                                                 for r in estimates])) if estimates else None)
    beta = [float(r.beta) for r in estimates if np.isfinite(r.beta)]
    row["beta_range"] = [min(beta), max(beta)] if beta else None
    row["first_estimate"] = ({"time_min": float(estimates[0].time),
                              "P22": float(estimates[0].P_hat[1, 1])} if estimates else None)
    gains = [np.asarray(g, dtype=float) for g in row.get("gains", [])]
    row["max_abs_gain"] = float(max(np.abs(g).max() for g in gains)) if gains else None
    accepted = run.accepted
    row["mean_saturated_share_accepted"] = (
        float(np.mean([r.saturated_share for r in accepted])) if accepted else None)
    if row["label"] == "robust (keep saturated)":
        row["linearised_check"] = linearised_certificate_check(run, run.params)
    return row


def copy_figures(figures: list[Path], folder: Path) -> list[Path]:
    """Copy the eight figures into ``folder`` as ``glucose-<name>`` (the ones the docs show).

    The docs page shows the figures of the same run whose fragments it includes, so
    ``--docs`` writes both.

    Parameters
    ----------
    figures : list of pathlib.Path
        The figures to copy, as :func:`make_figures` returns them.
    folder : pathlib.Path
        Folder to copy into (created if missing); ``docs/results`` for the committed figures.

    Returns
    -------
    list of pathlib.Path
        The copies, in the order of ``figures``.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     figure = gp.plot_carbs(DEFAULT_MEALS, Path(folder) / gp.FIGURE_NAMES[6])
    ...     copies = copy_figures([figure], Path(folder) / "docs")
    ...     same = copies[0].read_bytes() == figure.read_bytes()
    >>> [copy.name for copy in copies], same
    (['glucose-fig6_carbohydrate.png'], True)
    """
    folder.mkdir(parents=True, exist_ok=True)
    copies = []
    for figure in figures:
        target = folder / f"glucose-{figure.name}"
        shutil.copyfile(figure, target)
        copies.append(target)
    return copies


def main(argv: list[str] | None = None) -> int:
    """Command line: run the whole reproduction and write its figures and summary.

    Runs every scenario, case and controller of :data:`VARIANTS` (``no insulin`` on the meal
    day only) through :func:`robustlmi.apps.runner.journaled_map`, each finished run appended
    to ``OUT/runs.jsonl`` (``--resume`` keeps those), then writes the eight figures
    (:func:`make_figures`), ``summary.md`` and ``summary.json`` (:func:`write_summary`) into
    ``--out``, and with ``--docs DIR`` the fragments of ``docs/glucose.md`` §4
    (:func:`write_docs`) and copies of the figures (:func:`copy_figures`) into ``DIR``.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``): ``--out``, ``--seed``, ``--jobs``, ``--T``,
        ``--n-intervals``, ``--confidence``, ``--docs`` and ``--resume``.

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
    From a shell (``make demo`` runs the first line, ``make docs-results`` the second)::

        python examples/glucose_reproduction.py --out out/glucose --jobs 2
        python examples/glucose_reproduction.py --out out/glucose --jobs 2 --docs docs/results

    >>> main(["--out", "out/glucose", "--jobs", "2"])  # doctest: +SKIP
    0
    """
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="out/glucose", help="output folder (default out/glucose)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--jobs", type=int, default=2, help="parallel jobs (joblib), default 2")
    p.add_argument("--T", type=float, default=ControllerSettings().T)
    p.add_argument("--n-intervals", type=int, default=ControllerSettings().n_intervals)
    p.add_argument("--confidence", type=float, default=CriticOptions().confidence)
    p.add_argument("--docs", default=None, metavar="DIR",
                   help="also write the Markdown fragments of docs/glucose.md §4 and the eight "
                        "figures (as glucose-fig*.png) into DIR (docs/results for the "
                        "committed ones)")
    add_resume_argument(p)
    args = p.parse_args(argv)
    command = " ".join(["python examples/glucose_reproduction.py",
                        *(sys.argv[1:] if argv is None else argv)])
    out = Path(args.out)
    base = ControllerSettings(T=args.T, n_intervals=args.n_intervals,
                              critic_options=CriticOptions.paper(confidence=args.confidence))
    jobs = [
        (s, c, label)
        for s in SCENARIOS
        for c in CASES
        for label in VARIANTS
        if not (label == "no insulin" and s == "fasting")
    ]
    started = time.perf_counter()
    # each finished run is appended to OUT/runs.jsonl as it finishes (its GlucoseRun pickled
    # inside the JSON line), so an interrupt loses nothing and --resume skips those runs
    settings = {"seed": args.seed, "T": args.T, "n_intervals": args.n_intervals,
                "confidence": args.confidence}
    results = journaled_map(p, _job, [(s, c, label, args.seed, base) for s, c, label in jobs],
                            out=out, settings=settings, resume=args.resume, jobs=args.jobs,
                            desc="glucose runs", codec="pickle")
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
        rows.append(_enrich(row, run, base.T))
    figures = make_figures(runs, out)
    wall = time.perf_counter() - started
    meta = {
        "command": command,
        "seed": args.seed,
        "jobs": args.jobs,
        "settings": {
            "T": base.T,
            "n_intervals": base.n_intervals,
            "confidence": base.critic_options.confidence,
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
    if args.docs:
        for path in write_docs(rows, Path(args.docs), meta):
            print(f"docs fragment written: {path}")
        for path in copy_figures(figures, Path(args.docs)):
            print(f"docs figure written: {path}")
    print((out / "summary.md").read_text(encoding="utf-8"))
    print(f"figures and summary written to {out} in {wall:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
