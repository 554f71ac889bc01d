"""Command line of the glucose study: ``robustlmi-glucose``.

Examples
--------
::

    robustlmi-glucose --scenario fasting --case 1 --controller robust
    robustlmi-glucose --scenario meals --case 4 --controller optimal --json out.json --plot out.png
    robustlmi-glucose --scenario meals --case 1 --critic off-policy --probing sines \
        --outcome-hours 4
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from robustlmi import __version__

__all__ = ["main", "build_parser"]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``robustlmi-glucose``."""
    from robustlmi.apps.glucose_study import (
        CONTROLLERS,
        PROBING_KINDS,
        SCENARIOS,
        ControllerSettings,
    )

    d = ControllerSettings()
    p = argparse.ArgumentParser(
        prog="robustlmi-glucose",
        description="Simulate the paper's glucose-insulin model under robust RL, optimal RL or "
        "the fixed initial policy (Ngo & Godtliebsen, Section 3). Units and interpretation: "
        "the page 'The glucose-insulin example' of the robustlmi documentation.",
    )
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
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
    learn = p.add_argument_group("learning options (robust and optimal RL)")
    learn.add_argument(
        "--critic",
        choices=("on-policy", "off-policy"),
        default=d.critic,
        help="IRL critic: the paper's on-policy one, or the off-policy one with the known B, "
        "valid under saturation and probing (default %(default)s)",
    )
    learn.add_argument(
        "--no-saturation-certificate",
        dest="saturation_certificate",
        action="store_false",
        default=None,
        help="robust RL: do not certify the saturated loop u = max(0, -Kx) (default: certify)",
    )
    learn.add_argument(
        "--no-sign-constraints",
        dest="sign_constraints",
        action="store_false",
        default=None,
        help="robust RL: drop the physiological signs K1 <= 0, K2 >= 0 (default: impose them)",
    )
    learn.add_argument(
        "--probing",
        choices=PROBING_KINDS,
        default=d.probing,
        help="probing signal added before the saturation (needs --critic off-policy)",
    )
    learn.add_argument(
        "--probing-amplitude",
        type=float,
        default=d.probing_amplitude,
        help="hard bound on |p(t)|, µIU/mL (default %(default)s)",
    )
    learn.add_argument(
        "--accumulate",
        action="store_true",
        help="keep the intervals under the same gain across windows (data buffer)",
    )
    learn.add_argument("--max-buffer", type=int, default=None, help="largest buffer, intervals")
    learn.add_argument(
        "--holdout", type=float, default=d.holdout, help="share held out for the lack-of-fit test"
    )
    learn.add_argument(
        "--noise-variance",
        type=float,
        default=None,
        help="known noise variance of each interval's Bellman residual (residual-variance test)",
    )
    learn.add_argument(
        "--min-fit-pvalue",
        type=float,
        default=d.min_fit_pvalue,
        help="refuse an update whose model-check p-value is below this (default 0: off)",
    )
    learn.add_argument(
        "--max-condition",
        type=float,
        default=None,
        help="refuse when the regressor's condition number exceeds this",
    )
    learn.add_argument(
        "--max-saturated-share",
        type=float,
        default=d.max_saturated_share,
        help="on-policy critic: refuse a window with a larger share of saturated intervals",
    )
    learn.add_argument(
        "--operating-point",
        default=None,
        metavar="G,CHI,U",
        help="regulate the deviation from this operating point (mg/dL from target, 1/min, "
        "µIU/mL above basal); default: the target",
    )
    learn.add_argument(
        "--chi-scale",
        type=float,
        default=d.chi_scale,
        help="unit of chi in the controller's state (default %(default)s: 1/min)",
    )
    learn.add_argument(
        "--insulin-action",
        choices=("deviation", "absolute"),
        default="deviation",
        help="model reading of the insulin term: -chi g (default) or -chi (g + 90)",
    )
    learn.add_argument(
        "--outcome-hours",
        type=float,
        default=None,
        help="for every accepted gain, simulate its true closed-loop outcome over these hours",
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


def _parse_floats(text: str, count: int) -> tuple[float, ...]:
    values = tuple(float(item) for item in text.split(","))
    if len(values) != count:
        raise ValueError(f"expected {count} comma-separated numbers, got {text!r}")
    return values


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
    if args.plot:  # before the run: a missing extra must not cost a whole simulation
        try:
            from robustlmi.apps.glucose_plots import plot_run
        except ImportError as exc:
            parser.error(f"--plot: {exc}")
    from robustlmi.apps.glucose_study import ControllerSettings, get_scenario, simulate
    from robustlmi.models.glucose import GlucoseParameters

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
            critic=args.critic,
            saturation_certificate=args.saturation_certificate,
            sign_constraints=args.sign_constraints,
            probing=args.probing,
            probing_amplitude=args.probing_amplitude,
            accumulate=args.accumulate,
            max_buffer=args.max_buffer,
            holdout=args.holdout,
            noise_variance=args.noise_variance,
            min_fit_pvalue=args.min_fit_pvalue,
            max_condition=args.max_condition,
            max_saturated_share=args.max_saturated_share,
            operating_point=(
                _parse_floats(args.operating_point, 3) if args.operating_point else None
            ),
            chi_scale=args.chi_scale,
        )
        params = GlucoseParameters(insulin_action=args.insulin_action)
        if args.outcome_hours is not None and not args.outcome_hours > 0:
            raise ValueError("--outcome-hours must be positive")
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
        scenario,
        args.case,
        args.controller,
        seed=args.seed,
        settings=settings,
        params=params,
        progress=progress,
        outcome_hours=args.outcome_hours,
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
    if args.outcome_hours is not None:
        unstable = [o for o in run.outcomes if not o["stable"]]
        print(
            f"  {'outcomes checked':24s} {len(run.outcomes)} gains (accepted, and fallbacks "
            f"of frequent-mode orthant exits) over {args.outcome_hours:g} h each; "
            f"destabilising: {len(unstable)}"
        )
        for o in unstable:
            print(f"    gain {o['K']} ({o['source']}) at {o['time_min']:g} min does not return "
                  "to rest")
        summary["outcomes"] = run.outcomes
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(summary, fh, indent=2, allow_nan=True)
        print(f"metrics written to {args.json}")
    if args.plot:
        plot_run(run, args.plot)
        print(f"plot written to {args.plot}")
    print(f"wall time {wall:.2f} s")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
