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
import dataclasses
import enum
import inspect
import json
import math
import os
import sys
import time
import typing

from robustlmi import __version__

__all__ = ["main", "build_parser", "MAX_SAMPLES", "estimated_samples"]

#: Default bound on the samples a run may record (``--max-samples``): the trajectory keeps one
#: sample per integration segment, and a segment ends at every interval, noise step and meal
#: edge, so the count is known before the run (:func:`estimated_samples`).
MAX_SAMPLES = 1_000_000

#: Fields of the core's option objects that get no flag: the controller sets them
#: (``method``, ``mode``, the saturation certificate, the sign constraints, whether saturated
#: intervals are dropped), they have a flag of their own here (``progress``), or they are not
#: one value (``restart``, ``solver_options``).
_NOT_FLAGS = frozenset({"method", "mode", "saturation", "gain_constraints", "solver_options",
                        "restart", "drop_saturated", "progress"})


def option_flags() -> dict[str, tuple[type, dataclasses.Field]]:
    """The command-line flags made from the fields of the core's option objects.

    Returns
    -------
    dict
        ``{flat name: (option class, field)}`` in the order of the classes and their fields;
        the flag is ``--`` and the flat name with ``-`` for ``_`` (``--gain-bound``), and its
        value goes into the field through :meth:`ControllerSettings.with_options`.

    Examples
    --------
    >>> list(option_flags())[:3]
    ['critic', 'confidence', 'joint']
    """
    from robustlmi.options import OPTION_CLASSES

    return {
        item.metadata.get("flat", item.name): (cls, item)
        for cls in OPTION_CLASSES.values()
        for item in dataclasses.fields(cls)
        if item.name not in _NOT_FLAGS
    }


def _add_option_flags(group, settings) -> None:
    """Add one flag per entry of :func:`option_flags`, its help from the field's docstring."""
    from robustlmi.options import OPTION_CLASSES, field_help

    arguments = {cls: argument for argument, cls in OPTION_CLASSES.items()}
    for flat, (cls, item) in option_flags().items():
        default = getattr(getattr(settings, arguments[cls]), item.name)
        kind = typing.get_type_hints(cls)[item.name]
        kind = next((k for k in typing.get_args(kind) if k is not type(None)), kind)
        text = field_help(cls)[item.name].replace("%", "%%")
        flag = "--" + flat.replace("_", "-")
        if kind is bool:
            group.add_argument(flag, dest=flat, action="store_true", default=default, help=text)
            continue
        options: dict = dict(type=kind, default=default)
        if isinstance(kind, type) and issubclass(kind, enum.Enum):
            options = dict(type=str, default=default.value,
                           choices=[member.value for member in kind])
        elif "choices" in item.metadata:
            options["choices"] = item.metadata["choices"]
        group.add_argument(flag, dest=flat, help=f"{text} (default %(default)s)", **options)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``robustlmi-glucose``.

    The flags choose the scenario, the uncertainty case (Table 3), the controller and the run
    length; every option of the core's option objects has a flag (:func:`option_flags`); the
    glucose study's own settings (saturation certificate, sign constraints, probing,
    operating point, ``chi`` scale) and the outputs (``--json``, ``--plot``) follow.

    Returns
    -------
    argparse.ArgumentParser
        A new parser, its defaults those of
        :class:`~robustlmi.apps.glucose_study.ControllerSettings`.

    See Also
    --------
    main : parses the arguments with it and runs the simulation.

    Examples
    --------
    >>> args = build_parser().parse_args(["--scenario", "meals", "--case", "3"])
    >>> args.scenario, args.case, args.controller, args.hours
    ('meals', 3, 'robust', None)
    """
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
    _add_option_flags(learn, d)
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
    p.add_argument(
        "--max-samples",
        type=int,
        default=MAX_SAMPLES,
        help="refuse a run (or --outcome-hours) that would record more samples than this, "
        "before it starts (default %(default)s)",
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


def estimated_samples(minutes: float, T: float, *, n_meals: int = 0,
                      hold_min: float | None = None) -> int:
    """An upper estimate of the samples a glucose run of ``minutes`` records.

    The environment records one sample per integration segment; segments end at every
    interval of length ``T``, every noise step (``noise_step_min`` of
    :class:`~robustlmi.models.glucose.GlucoseEnvironment`), the start and end of every meal
    and, with a PRBS, every switch of length ``hold_min``.

    Parameters
    ----------
    minutes : float
        Length of the run.
    T : float
        Interval length, min.
    n_meals : int, optional
        Number of meals.
    hold_min : float, optional
        Switching period of a PRBS probing signal.

    Returns
    -------
    int
        ``ceil(minutes / min(T, noise step[, hold_min])) + 2 n_meals + 2``.

    Examples
    --------
    >>> estimated_samples(240.0, 5.0)
    242
    """
    from robustlmi.models.glucose import GlucoseEnvironment

    noise_step = inspect.signature(GlucoseEnvironment).parameters["noise_step_min"].default
    step = min(T, noise_step, hold_min if hold_min is not None else math.inf)
    return math.ceil(minutes / step) + 2 * n_meals + 2


def _check_writable(flag: str, path: str) -> None:
    """Refuse, before the run, an output path that cannot be written (ValueError).

    The file is opened for appending (and removed again if this made it), which is the only
    test that holds for every file system and user.
    """
    target = os.path.abspath(path)
    if os.path.isdir(target):
        raise ValueError(f"{flag} {path}: is a directory")
    if not os.path.isdir(os.path.dirname(target)):
        raise ValueError(f"{flag} {path}: the directory {os.path.dirname(target)} does not "
                         "exist")
    existed = os.path.exists(target)
    try:
        with open(target, "a", encoding="utf-8"):
            pass
    except OSError as exc:
        raise ValueError(f"{flag} {path}: cannot be written ({exc.strerror})") from None
    if not existed:
        os.remove(target)


def _check_run_size(args, scenario, settings) -> None:
    """Refuse, before the run, arguments that make it longer than itself or too large."""
    minutes = scenario.minutes
    if settings.T > minutes:
        raise ValueError(f"--T ({settings.T:g} min) must not exceed the run length "
                         f"({minutes:g} min)")
    if args.max_samples < 1:
        raise ValueError(f"--max-samples must be >= 1, got {args.max_samples}")
    hold = settings.probing_hold_min if settings.probing == "prbs" else None
    samples = estimated_samples(minutes, settings.T, n_meals=len(scenario.meals),
                                hold_min=hold)
    if samples > args.max_samples:
        raise ValueError(f"--hours/--T: the run would record about {samples} samples, above "
                         f"--max-samples {args.max_samples}; shorten the run or raise the limit")
    if args.outcome_hours is not None:
        outcome = estimated_samples(60.0 * args.outcome_hours, settings.T, hold_min=hold)
        if outcome > args.max_samples:
            raise ValueError(f"--outcome-hours: each outcome would record about {outcome} "
                             f"samples, above --max-samples {args.max_samples}")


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
        0 on success, 2 on a usage error in a value (printed to ``sys.stderr`` with the usage
        line). Every value is checked before the run: a negative ``--seed``, a ``--json`` or
        ``--plot`` path that cannot be written, a ``--T`` longer than the run, and a run or an
        outcome that would record more than ``--max-samples`` samples
        (:func:`estimated_samples`) are usage errors.

    Raises
    ------
    SystemExit
        From :mod:`argparse`: status 2 for an unknown flag or a malformed value, or when
        ``--plot`` is asked for without matplotlib; status 0 after ``--help`` or
        ``--version``.

    See Also
    --------
    build_parser : the flags.
    robustlmi.apps.glucose_study.simulate : the run itself.

    Examples
    --------
    One hour of fasting under the fixed initial policy:

    >>> main(["--controller", "fixed", "--hours", "1"])  # doctest: +ELLIPSIS
    scenario fasting (1 h), case 1, controller fixed, seed 0
      min_bg_mg_dl             90
      max_bg_mg_dl             290
    ...
      final_gain               [[-0.27, 266.0]]
    wall time ... s
    0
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
        if args.seed < 0:
            raise ValueError(f"--seed must be a non-negative integer, got {args.seed}")
        for flag, path in (("--json", args.json), ("--plot", args.plot)):
            if path:
                _check_writable(flag, path)
        scenario = get_scenario(
            args.scenario,
            hours=args.hours,
            meals=_parse_meals(args.meals) if args.meals is not None else None,
        )
        settings = ControllerSettings().with_options(
            T=args.T,
            n_intervals=args.n_intervals,
            drop_saturated=args.drop_saturated,
            saturation_certificate=args.saturation_certificate,
            sign_constraints=args.sign_constraints,
            probing=args.probing,
            probing_amplitude=args.probing_amplitude,
            operating_point=(
                _parse_floats(args.operating_point, 3) if args.operating_point else None
            ),
            chi_scale=args.chi_scale,
            **{name: getattr(args, name) for name in option_flags()},
        )
        params = GlucoseParameters(insulin_action=args.insulin_action)
        if args.outcome_hours is not None and not (math.isfinite(args.outcome_hours)
                                                   and args.outcome_hours > 0):
            raise ValueError("--outcome-hours must be positive and finite")
        _check_run_size(args, scenario, settings)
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
