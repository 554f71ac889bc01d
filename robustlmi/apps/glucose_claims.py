"""The paper's glucose claims as statistics over seeds (Ngo & Godtliebsen, Section 3).

The reproduction (:mod:`robustlmi.apps.glucose_reproduction`) checks each claim of the paper
on one seed. This module runs every claim on the paper's model over many seeds per
uncertainty case (Table 3) and reports, per claim and case, the mean and spread of the
measured quantity and the share of seeds for which the claim holds:

* **fasting, robust RL stays stable** (Figs. 1, 3): ``stable`` of
  :func:`~robustlmi.models.glucose.glucose_metrics` (no divergence, final BG within 10 mg/dL
  of target); the quantity is the number of accepted updates, and the note says in how many
  seeds none was accepted, i.e. the run was the fixed initial policy ``K0`` throughout;
* **fasting, optimal RL goes unstable** (Figs. 1–2): not ``stable``; the quantity is the
  time to divergence, over the seeds that diverged;
* **settling in about 45 min** (Fig. 3): the settling time is the first time from which
  ``|G - target|`` stays within a band at every later sample of the fasting run
  (:func:`~robustlmi.models.glucose.settling_time`), for the bands of
  :data:`SETTLING_BANDS_MG_DL`; it holds when it lies in :data:`SETTLING_WINDOW_MIN`;
* **no hypoglycaemia with meals** (Fig. 7): the lowest true BG of the meal day is at least
  70 mg/dL;
* **case 1 most aggressive, case 4 least** (Figs. 7–8): the aggressiveness of a run is its
  mean insulin above basal over the meal day (``mean_insulin``, µIU/mL); the claim holds for a
  seed when it decreases strictly from case to case. The mean reduction of the postprandial
  peaks against the same day without insulin (the paper's "largest and smallest reduction of
  postprandial blood glucose") is checked the same way.

Usage::

    python -m robustlmi.apps.glucose_claims --seeds 20 --jobs 2
    python -m robustlmi.apps.glucose_claims --seeds 20 --jobs 2 --docs docs/results
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from robustlmi.apps.glucose_study import ControllerSettings, get_scenario, simulate
from robustlmi.apps.reporting import format_cell as _fmt
from robustlmi.apps.reporting import json_safe, parallel_map, results_fragment_header
from robustlmi.exceptions import InvalidInputError
from robustlmi.models.glucose import (
    HYPO_MG_DL,
    K0_STABILISING,
    GlucoseParameters,
    settling_time,
)

__all__ = [
    "CLAIM_CASES",
    "SETTLING_WINDOW_MIN",
    "SETTLING_BANDS_MG_DL",
    "RUN_KINDS",
    "ClaimStatistic",
    "ClaimsResult",
    "claims_statistics",
    "main",
]

#: The uncertainty cases of Table 3.
CLAIM_CASES = (1, 2, 3, 4)
#: The paper's "approximately 45 minutes" (Section 3.1), read as this window, min (the same
#: window as the single-seed table of :func:`robustlmi.apps.glucose_reproduction.claims`).
SETTLING_WINDOW_MIN = (30.0, 60.0)
#: Half-widths of the settling bands around the target, mg/dL: 10 (the band of
#: :func:`~robustlmi.models.glucose.glucose_metrics`' ``settling_time_min``) and 5.
SETTLING_BANDS_MG_DL = (10.0, 5.0)
#: The runs behind the claims: kind -> (scenario, controller, initial gain).
RUN_KINDS = {
    "fasting-robust": ("fasting", "robust", K0_STABILISING),
    "fasting-optimal": ("fasting", "optimal", K0_STABILISING),
    "meals-robust": ("meals", "robust", K0_STABILISING),
    "meals-no-insulin": ("meals", "fixed", np.zeros((1, 2))),
}


@dataclass(frozen=True)
class ClaimStatistic:
    """One claim in one case (or over the cases), over the seeds.

    Attributes
    ----------
    claim : str
        Key of the claim (``"robust-stable"``, ``"optimal-unstable"``, ``"settling-10"``,
        ``"settling-5"``, ``"no-hypoglycaemia"``, ``"ordering-insulin"``,
        ``"ordering-reduction"``, or an information row such as ``"meal-insulin"``).
    statement : str
        The paper's statement.
    source : str
        Where the paper makes it.
    case : int or None
        The uncertainty case; None for a statement about the order of the cases.
    quantity : str
        The measured quantity, with its unit.
    values : tuple of float
        The quantity, one per seed that has it (a run that never settled has no settling
        time, one that did not diverge no time to divergence).
    holds : tuple of bool or None
        Per seed, whether the claim holds (in the order of :attr:`ClaimsResult.seeds`); None
        for an information row.
    note : str
        What the numbers alone do not say (a trivial reason, identical seeds).
    """

    claim: str
    statement: str
    source: str
    case: int | None
    quantity: str
    values: tuple[float, ...]
    holds: tuple[bool, ...] | None
    note: str = ""

    @property
    def mean(self) -> float | None:
        """Mean of :attr:`values` (None without values)."""
        return float(np.mean(self.values)) if self.values else None

    @property
    def spread(self) -> tuple[float, float] | None:
        """``(min, max)`` of :attr:`values`."""
        return (float(min(self.values)), float(max(self.values))) if self.values else None

    @property
    def iqr(self) -> tuple[float, float] | None:
        """The 25th and 75th percentiles of :attr:`values`."""
        if not self.values:
            return None
        q1, q3 = np.percentile(self.values, [25, 75])
        return float(q1), float(q3)

    @property
    def share(self) -> float | None:
        """Share of the seeds for which the claim holds, in [0, 1] (None for information)."""
        return None if self.holds is None else float(np.mean(self.holds))

    def as_dict(self) -> dict:
        """JSON-serialisable dict of the fields and the statistics."""
        return {"claim": self.claim, "statement": self.statement, "source": self.source,
                "case": self.case, "quantity": self.quantity, "values": list(self.values),
                "holds": None if self.holds is None else list(self.holds), "note": self.note,
                "mean": self.mean, "spread": self.spread, "iqr": self.iqr,
                "share": self.share}


@dataclass
class ClaimsResult:
    """The outcome of :func:`claims_statistics`.

    Attributes
    ----------
    seeds : tuple of int
        The seeds, each run in every case.
    cases : tuple of int
        The uncertainty cases.
    rows : list of dict
        One per ``(seed, case)``: the per-seed outcomes behind the statistics (keys
        ``seed, case, robust_stable, robust_accepted, robust_attempted, settling_10_min,
        settling_5_min, optimal_stable, optimal_diverged_at_min, meals_min_bg_mg_dl,
        meals_minutes_below_70, meals_stable, meals_accepted, meals_mean_insulin,
        meals_peak_insulin, meals_peak_reduction_mg_dl``).
    statistics : list of ClaimStatistic
        Per claim and case, then the ordering claims.
    settings : dict
        Run lengths, controller settings and model reading.
    wall_time_s : float
        Wall time of all runs.
    """

    seeds: tuple[int, ...]
    cases: tuple[int, ...]
    rows: list = field(default_factory=list)
    statistics: list = field(default_factory=list)
    settings: dict = field(default_factory=dict)
    wall_time_s: float = 0.0

    def table(self) -> list[str]:
        """The statistics as Markdown table lines."""
        n = len(self.seeds)
        lines = ["| paper's claim | paper | case | quantity | mean | min to max | IQR | seeds "
                 "with a value | holds in | note |",
                 "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
        for s in self.statistics:
            spread = "–" if s.spread is None else f"{_fmt(s.spread[0])} to {_fmt(s.spread[1])}"
            iqr = "–" if s.iqr is None else f"{_fmt(s.iqr[0])} to {_fmt(s.iqr[1])}"
            holds = ("–" if s.holds is None else
                     f"{sum(s.holds)} of {n} ({100 * s.share:.0f} %)")
            case = "–".join(str(c) for c in (self.cases[0], self.cases[-1])) \
                if s.case is None else str(s.case)
            lines.append(f"| {s.statement} | {s.source} | {case} | {s.quantity} | "
                         f"{_fmt(s.mean)} | {spread} | {iqr} | {len(s.values)} of {n} | "
                         f"{holds} | {s.note or '–'} |")
        return lines

    def as_dict(self) -> dict:
        """JSON-serialisable dict of everything."""
        return json_safe({"seeds": list(self.seeds), "cases": list(self.cases),
                          "settings": self.settings, "wall_time_s": self.wall_time_s,
                          "rows": self.rows,
                          "statistics": [s.as_dict() for s in self.statistics]})


def _run(job: tuple) -> dict:
    """One run: ``(kind, case, seed, fasting_hours, meal_hours, settings, params)`` -> the
    numbers the claims need (small, so that the workers return little)."""
    kind, case, seed, fasting_hours, meal_hours, settings, params = job
    name, controller, K0 = RUN_KINDS[kind]
    scenario = get_scenario(name, hours=fasting_hours if name == "fasting" else meal_hours)
    run = simulate(scenario, case, controller, seed=seed, settings=settings, params=params,
                   K0=K0)
    m = run.metrics
    t, bg = run.trajectory["t"], run.trajectory["bg_mg_dl"]
    first_meal = scenario.meals[0][0] if scenario.meals else None
    out = {"kind": kind, "case": case, "seed": seed,
           "stable": bool(m["stable"]), "diverged_at_min": m["diverged_at_min"],
           "accepted": int(m["n_updates_accepted"]),
           "attempted": int(m["n_updates_attempted"]),
           "min_bg_mg_dl": float(m["min_bg_mg_dl"]),
           "minutes_below_70": float(m["minutes_below_70"]),
           "mean_insulin": float(m["mean_insulin"]), "peak_insulin": float(m["peak_insulin"]),
           "postprandial_peaks_mg_dl": list(m["postprandial_peaks_mg_dl"])}
    for band in SETTLING_BANDS_MG_DL:
        out[f"settling_{band:g}_min"] = settling_time(t, bg, run.params.target_mg_dl, band,
                                                      first_meal)
    return out


def _row(seed: int, case: int, runs: dict) -> dict:
    """The per-seed outcomes of one ``(seed, case)`` from its four runs."""
    fr, fo, mr, mn = (runs[k] for k in RUN_KINDS)
    reductions = [a - b for a, b in zip(mn["postprandial_peaks_mg_dl"],
                                        mr["postprandial_peaks_mg_dl"], strict=True)
                  if math.isfinite(a) and math.isfinite(b)]
    row = {"seed": seed, "case": case,
           "robust_stable": fr["stable"], "robust_accepted": fr["accepted"],
           "robust_attempted": fr["attempted"],
           "optimal_stable": fo["stable"], "optimal_diverged_at_min": fo["diverged_at_min"],
           "meals_min_bg_mg_dl": mr["min_bg_mg_dl"],
           "meals_minutes_below_70": mr["minutes_below_70"], "meals_stable": mr["stable"],
           "meals_accepted": mr["accepted"], "meals_attempted": mr["attempted"],
           "meals_mean_insulin": mr["mean_insulin"], "meals_peak_insulin": mr["peak_insulin"],
           "meals_peak_reduction_mg_dl": float(np.mean(reductions)) if reductions else None}
    for band in SETTLING_BANDS_MG_DL:
        row[f"settling_{band:g}_min"] = fr[f"settling_{band:g}_min"]
    return row


def _strictly_decreasing(values: Sequence) -> bool:
    return all(v is not None for v in values) and all(
        a > b for a, b in zip(values, values[1:], strict=False))


def _same(values: Sequence[float]) -> bool:
    return len(values) > 1 and max(values) == min(values)


def _statistics(rows: list[dict], seeds: tuple, cases: tuple, params) -> list[ClaimStatistic]:
    """The claims, computed from the per-seed rows."""
    out: list[ClaimStatistic] = []
    n = len(seeds)

    def per_case(case):
        chosen = {r["seed"]: r for r in rows if r["case"] == case}
        return [chosen[s] for s in seeds]

    def same_note(values, note=""):
        extra = "identical in every seed" if _same(values) else ""
        return "; ".join(x for x in (note, extra) if x)

    lo, hi = SETTLING_WINDOW_MIN
    for case in cases:
        rs = per_case(case)
        accepted = [float(r["robust_accepted"]) for r in rs]
        trivial = sum(r["robust_accepted"] == 0 for r in rs)
        note = (f"no update accepted in {trivial} of {n} seeds: robust RL is K0 there, stable "
                "because K0 is" if trivial else "")
        out.append(ClaimStatistic(
            "robust-stable", "Fasting: robust RL stays stable", "Figs. 1, 3", case,
            "accepted updates per run", tuple(accepted),
            tuple(bool(r["robust_stable"]) for r in rs), same_note(accepted, note)))
    for case in cases:
        rs = per_case(case)
        div = [float(r["optimal_diverged_at_min"]) for r in rs
               if r["optimal_diverged_at_min"] is not None]
        out.append(ClaimStatistic(
            "optimal-unstable", "Fasting: optimal RL goes unstable", "Figs. 1–2", case,
            "time to divergence (min)", tuple(div),
            tuple(not r["optimal_stable"] for r in rs),
            same_note(div, f"diverged in {len(div)} of {n} seeds")))
    for band in SETTLING_BANDS_MG_DL:
        key = f"settling_{band:g}_min"
        for case in cases:
            rs = per_case(case)
            values = [float(r[key]) for r in rs if r[key] is not None]
            out.append(ClaimStatistic(
                f"settling-{band:g}", "Fasting: settling in about 45 min", "Fig. 3", case,
                f"settling time, ±{band:g} mg/dL (min)", tuple(values),
                tuple(r[key] is not None and lo <= r[key] <= hi for r in rs),
                same_note(values, "" if len(values) == n
                          else f"{n - len(values)} seeds never settled")))
    construction = ("holds by construction when the noise is small: in the deviation reading "
                    "insulin cannot push BG below target (errata E12)"
                    if params.insulin_action == "deviation" else "")
    for case in cases:
        rs = per_case(case)
        values = [float(r["meals_min_bg_mg_dl"]) for r in rs]
        stable = sum(bool(r["meals_stable"]) for r in rs)
        out.append(ClaimStatistic(
            "no-hypoglycaemia", "Meals: no BG below 70 mg/dL", "Fig. 7", case,
            "lowest BG of the meal day (mg/dL)", tuple(values),
            tuple(v >= HYPO_MG_DL for v in values),
            same_note(values, "; ".join(x for x in (construction, f"stable in {stable} of {n}")
                                        if x))))
    measures = (
        ("insulin", "meals_mean_insulin", "mean insulin above basal over the meal day (µIU/mL)"),
        ("reduction", "meals_peak_reduction_mg_dl",
         "mean postprandial peak reduction vs no insulin (mg/dL)"),
    )
    by_seed = {s: {r["case"]: r for r in rows if r["seed"] == s} for s in seeds}
    trivial = sum(all(by_seed[s][c]["meals_accepted"] == 0 for c in cases) for s in seeds)
    for name, key, quantity in measures:
        for case in cases:
            values = [float(r[key]) for r in per_case(case) if r[key] is not None]
            out.append(ClaimStatistic(f"meal-{name}", "Meals: aggressiveness per case",
                                      "Figs. 7–8", case, quantity, tuple(values), None,
                                      same_note(values)))
        ordered = tuple(_strictly_decreasing([by_seed[s][c][key] for c in cases]) for s in seeds)
        gaps = [by_seed[s][cases[0]][key] - by_seed[s][cases[-1]][key] for s in seeds
                if by_seed[s][cases[0]][key] is not None
                and by_seed[s][cases[-1]][key] is not None]
        note = (f"robust RL accepted no update on the meal day in any case in {trivial} of "
                f"{n} seeds (K0 throughout)" if trivial else "")
        out.append(ClaimStatistic(
            f"ordering-{name}", f"Meals: case {cases[0]} most aggressive, case {cases[-1]} "
            "least", "Figs. 7–8", None,
            f"case {cases[0]} minus case {cases[-1]}: {quantity}", tuple(float(g) for g in gaps),
            ordered, note))
    return out


def claims_statistics(
    seeds: int | Sequence[int] = 20,
    *,
    cases: Sequence[int] = CLAIM_CASES,
    fasting_hours: float | None = None,
    meal_hours: float | None = None,
    settings: ControllerSettings | None = None,
    params: GlucoseParameters | None = None,
    jobs: int = 1,
    progress: bool = True,
) -> ClaimsResult:
    """Evaluate the paper's glucose claims over seeds, per uncertainty case.

    For every seed and case it runs the fasting scenario under robust and optimal RL and the
    meal day under robust RL and without insulin (:data:`RUN_KINDS`, with
    :func:`~robustlmi.apps.glucose_study.simulate`), and computes the claims listed in the
    module notes.

    Parameters
    ----------
    seeds : int or sequence of int, default 20
        The seeds (an int ``n`` means ``0 .. n-1``); the same seed gives the same noise to
        every run of a case.
    cases : sequence of int, default (1, 2, 3, 4)
        Uncertainty cases of Table 3, in the order the ordering claim expects (most
        aggressive first).
    fasting_hours, meal_hours : float, optional
        Lengths of the two scenarios (default 4 and 24 h).
    settings : ControllerSettings, optional
        Learning settings (default ``ControllerSettings()``, the reproduction's).
    params : GlucoseParameters, optional
        Model parameters (default ``GlucoseParameters()``, the paper's).
    jobs : int, default 1
        Parallel workers (joblib; ``-1`` for all cores).
    progress : bool, default True
        Show a progress bar over the runs.

    Returns
    -------
    ClaimsResult
        The per-seed rows and the statistics.

    Raises
    ------
    robustlmi.exceptions.InvalidInputError
        For no seeds, an unknown case, a repeated seed or case, or fewer than two cases.

    Examples
    --------
    >>> result = claims_statistics([0], cases=(3, 4), fasting_hours=0.5, meal_hours=0.5,
    ...                            progress=False)
    >>> [(s.claim, s.case, s.share) for s in result.statistics][:2]
    [('robust-stable', 3, 1.0), ('robust-stable', 4, 1.0)]
    """
    seeds = tuple(range(seeds)) if isinstance(seeds, (int, np.integer)) else tuple(seeds)
    seeds = tuple(int(s) for s in seeds)
    cases = tuple(int(c) for c in cases)
    if not seeds:
        raise InvalidInputError("seeds must name at least one seed")
    if len(set(seeds)) != len(seeds):
        raise InvalidInputError(f"seeds must not repeat, got {seeds}")
    if len(cases) < 2 or len(set(cases)) != len(cases) or not set(cases) <= set(CLAIM_CASES):
        raise InvalidInputError(f"cases must be two or more distinct cases of {CLAIM_CASES}, "
                                f"got {cases}")
    settings = settings if settings is not None else ControllerSettings()
    params = params if params is not None else GlucoseParameters()
    jobs_list = [(kind, case, seed, fasting_hours, meal_hours, settings, params)
                 for seed in seeds for case in cases for kind in RUN_KINDS]
    started = time.perf_counter()
    results = parallel_map(_run, jobs_list, jobs=jobs, desc="glucose claims", progress=progress)
    wall = time.perf_counter() - started
    runs: dict = {}
    for r in results:
        runs.setdefault((r["seed"], r["case"]), {})[r["kind"]] = r
    rows = [_row(seed, case, runs[seed, case]) for seed in seeds for case in cases]
    fasting = get_scenario("fasting", hours=fasting_hours)
    meals = get_scenario("meals", hours=meal_hours)
    info = {"fasting_hours": fasting.hours, "meal_hours": meals.hours,
            "meals": [list(m) for m in meals.meals],
            "settling_bands_mg_dl": list(SETTLING_BANDS_MG_DL),
            "settling_window_min": list(SETTLING_WINDOW_MIN),
            "insulin_action": params.insulin_action,
            "controller_settings": settings.as_dict("robust")}
    return ClaimsResult(seeds, cases, rows, _statistics(rows, seeds, cases, params), info, wall)


def _fragment(result: ClaimsResult, command: str, jobs: int) -> str:
    s = result.settings
    setting = (f"{len(result.seeds)} seeds per case, cases "
               f"{', '.join(str(c) for c in result.cases)}; fasting {s['fasting_hours']:g} h, "
               f"meal day {s['meal_hours']:g} h; settling bands ±"
               + " and ±".join(f"{b:g}" for b in s["settling_bands_mg_dl"])
               + f" mg/dL, \"about 45 min\" read as {s['settling_window_min'][0]:g}–"
               f"{s['settling_window_min'][1]:g} min; T = {s['controller_settings']['T_min']:g}"
               f" min, N = {s['controller_settings']['n_intervals']}, confidence "
               f"{s['controller_settings']['confidence']:g}, "
               f"{s['insulin_action']} reading of the insulin action")
    header = results_fragment_header(command, seeds=list(result.seeds),
                                     wall_time_s=result.wall_time_s, jobs=jobs,
                                     setting=setting)
    return header + "\n".join(result.table()) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Command line: run the claims over seeds, print the table, optionally write it.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``): ``--seeds N`` (default 20), ``--first-seed``,
        ``--cases``, ``--jobs``, ``--fasting-hours``, ``--meal-hours``, ``--json PATH``,
        ``--docs DIR`` (writes ``DIR/glucose-claims.md``), ``--no-progress``.

    Returns
    -------
    int
        0.

    Raises
    ------
    SystemExit
        From :mod:`argparse` for a malformed argument (status 2).

    Examples
    --------
    >>> main(["--seeds", "1", "--cases", "3", "4", "--fasting-hours", "0.5",
    ...       "--meal-hours", "0.5", "--no-progress"])  # doctest: +ELLIPSIS
    | paper's claim | paper | case | quantity | ...
    0
    """
    p = argparse.ArgumentParser(prog="python -m robustlmi.apps.glucose_claims",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", type=int, default=20, help="seeds per case (default 20)")
    p.add_argument("--first-seed", type=int, default=0, help="first seed (default 0)")
    p.add_argument("--cases", type=int, nargs="+", default=list(CLAIM_CASES),
                   choices=CLAIM_CASES, help="uncertainty cases (default 1 2 3 4)")
    p.add_argument("--jobs", type=int, default=1, help="parallel jobs (joblib), default 1")
    p.add_argument("--fasting-hours", type=float, default=None)
    p.add_argument("--meal-hours", type=float, default=None)
    p.add_argument("--json", metavar="PATH", default=None, help="write the result as JSON")
    p.add_argument("--docs", metavar="DIR", default=None,
                   help="write the Markdown fragment DIR/glucose-claims.md (docs/results for "
                        "the committed one)")
    p.add_argument("--no-progress", dest="progress", action="store_false")
    args = p.parse_args(argv)
    if args.seeds < 1:
        p.error("--seeds must be at least 1")
    command = " ".join(["python -m robustlmi.apps.glucose_claims",
                        *(sys.argv[1:] if argv is None else argv)])
    result = claims_statistics(range(args.first_seed, args.first_seed + args.seeds),
                               cases=args.cases, fasting_hours=args.fasting_hours,
                               meal_hours=args.meal_hours, jobs=args.jobs,
                               progress=args.progress)
    print("\n".join(result.table()))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(result.as_dict(), indent=2), encoding="utf-8")
        print(f"result written to {args.json}")
    if args.docs:
        path = Path(args.docs) / "glucose-claims.md"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(_fragment(result, command, args.jobs), encoding="utf-8")
        print(f"docs fragment written: {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
