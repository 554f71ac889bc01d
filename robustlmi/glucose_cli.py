"""Command line of the glucose study: ``robustlmi-glucose``.

Examples
--------
::

    robustlmi-glucose --scenario fasting --case 1 --controller robust
    robustlmi-glucose --scenario meals --case 4 --controller optimal --json out.json --plot out.png
"""

from __future__ import annotations

import argparse
import json
import sys
import time

__all__ = ["main", "build_parser"]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``robustlmi-glucose``."""
    from robustlmi.models.glucose_study import CONTROLLERS, SCENARIOS, ControllerSettings

    d = ControllerSettings()
    p = argparse.ArgumentParser(
        prog="robustlmi-glucose",
        description="Simulate the paper's glucose-insulin model under robust RL, optimal RL or "
        "the fixed initial policy (Ngo & Godtliebsen, Section 3). Units: see docs/glucose.md.",
    )
    p.add_argument(
        "--scenario",
        choices=sorted(SCENARIOS),
        default="fasting",
        help="fasting: 290 -> 90 mg/dL, 4 h; meals: 24 h with three meals",
    )
    p.add_argument(
        "--case",
        type=int,
        choices=(1, 2, 3, 4),
        default=1,
        help="uncertainty case of Table 3 (default 1, no noise)",
    )
    p.add_argument("--controller", choices=CONTROLLERS, default="robust")
    p.add_argument(
        "--hours",
        type=float,
        default=None,
        help="length of the run (default: 4 for fasting, 24 for meals)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the noise (default 0)")
    p.add_argument(
        "--meals",
        default=None,
        help="meals as 'min:grams,min:grams,...' from the start (t=0 is 06:00)",
    )
    p.add_argument("--T", type=float, default=d.T, help=f"interval length, min (default {d.T})")
    p.add_argument(
        "--n-intervals",
        type=int,
        default=d.n_intervals,
        help=f"intervals per update (default {d.n_intervals})",
    )
    p.add_argument(
        "--confidence",
        type=float,
        default=d.confidence,
        help=f"confidence of the critic's intervals (default {d.confidence})",
    )
    p.add_argument("--joint", action="store_true", help="joint (Bonferroni) confidence box")
    p.add_argument(
        "--gain-bound",
        type=float,
        default=None,
        help="bound on ||K||_2 (default: the core's default)",
    )
    sat = p.add_mutually_exclusive_group()
    sat.add_argument(
        "--drop-saturated",
        dest="drop_saturated",
        action="store_true",
        default=None,
        help="leave saturated intervals out of the critic",
    )
    sat.add_argument(
        "--keep-saturated",
        dest="drop_saturated",
        action="store_false",
        help="feed saturated intervals to the critic (the paper, as printed)",
    )
    p.add_argument("--json", metavar="PATH", default=None, help="write the metrics as JSON")
    p.add_argument("--plot", metavar="PATH", default=None, help="write a PNG of the run")
    prog = p.add_mutually_exclusive_group()
    prog.add_argument(
        "--progress",
        dest="progress",
        action="store_true",
        default=None,
        help="show a progress bar (default: on long runs at a terminal)",
    )
    prog.add_argument("--no-progress", dest="progress", action="store_false")
    return p


def _parse_meals(text: str) -> list[tuple[float, float]]:
    meals = []
    for item in text.split(","):
        item = item.strip()
        if not item:
            continue
        t, g = item.split(":")
        meals.append((float(t), float(g)))
    return meals


def main(argv: list[str] | None = None) -> int:
    """Run one simulation; print its metrics and the wall time.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0 on success, 2 on a usage error.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    from robustlmi.models.glucose_study import ControllerSettings, get_scenario, simulate

    try:
        scenario = get_scenario(
            args.scenario,
            hours=args.hours,
            meals=_parse_meals(args.meals) if args.meals is not None else None,
        )
        settings = ControllerSettings(
            T=args.T,
            n_intervals=args.n_intervals,
            confidence=args.confidence,
            joint=args.joint,
            gain_bound=args.gain_bound,
            drop_saturated=args.drop_saturated,
        )
    except ValueError as exc:
        parser.print_usage(sys.stderr)
        print(f"robustlmi-glucose: error: {exc}", file=sys.stderr)
        return 2
    n_updates = scenario.minutes / (settings.n_intervals * settings.T)
    progress = args.progress
    if progress is None:
        progress = sys.stderr.isatty() and n_updates > 50 and args.controller != "fixed"
    started = time.perf_counter()
    run = simulate(
        scenario, args.case, args.controller, seed=args.seed, settings=settings, progress=progress
    )
    wall = time.perf_counter() - started
    summary = run.summary()
    m = run.metrics
    print(
        f"scenario {scenario.name} ({scenario.hours:g} h), case {args.case}, "
        f"controller {args.controller}, seed {args.seed}"
    )
    for key in (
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
        "n_updates_accepted",
        "n_updates_attempted",
        "diverged_at_min",
    ):
        value = m[key]
        text = f"{value:.4g}" if isinstance(value, float) else str(value)
        print(f"  {key:24s} {text}")
    print(f"  {'final_gain':24s} {m['final_gain']}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(summary, fh, indent=2, allow_nan=True)
        print(f"metrics written to {args.json}")
    if args.plot:
        from robustlmi.models.glucose_plots import plot_run

        plot_run(run, args.plot)
        print(f"plot written to {args.plot}")
    print(f"wall time {wall:.2f} s")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
