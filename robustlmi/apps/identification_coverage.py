r"""Coverage study of the identified set for ``A``: the box and the spectral ball against nominal.

:func:`robustlmi.identification.identify_state_matrix` gives a joint (Bonferroni) box
``|A - A_hat| <= D_A`` and the spectral ball ``||A - A_hat||_2 <= rho = ||D_A||_2`` that
contains it (errata E23). This study measures, over seeds, how often each covers the true
``A`` of a known plant, for a few configurations:

* the 2-state plant ``A = [[0, 1], [1, -1]]``, ``B = [0; 1]`` (open-loop unstable) under
  ``K = [3, 2]``, intervals of ``T = 0.2``, episodes of 8 intervals from initial states
  ``2 N(0, I)``, measurement noise 0.05 on every recorded state;
* 4, 12 and 48 episodes, with Student's t quantile (the default) and the normal one, on the
  *same* data (paired);
* one configuration with process noise (0.1, held over each of 10 sub-steps) on top.

The data come from :class:`robustlmi.apps.safety_study.ExactLinearEnvironment` (exact
transition, state integral and input integral per sub-step). Seed ``i`` of configuration
``c`` is ``SeedSequence(seed, spawn_key=(c, i))``, so a row does not depend on the others, on
the number of seeds before it or on ``--jobs``.

Command line::

    python -m robustlmi.apps.identification_coverage --seeds 200 --docs docs/results

References
----------
C. De Persis & P. Tesi, "Formulas for data-driven control", *IEEE TAC* 65(3), 2020 (the data
equation); H. R. Künsch, *Ann. Statist.* 17(3), 1989 (the block jackknife).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from robustlmi.apps.reporting import parallel_map, results_fragment_header
from robustlmi.apps.safety_study import ExactLinearEnvironment
from robustlmi.exceptions import InvalidInputError, RobustLMIError
from robustlmi.identification import identify_state_matrix
from robustlmi.simulate import IRLData

__all__ = ["PLANT_A", "PLANT_B", "GAIN", "CONFIGURATIONS", "QUANTILES", "coverage_of_seed",
           "coverage_study", "coverage_table", "write_fragment", "main"]

#: The study's 2-state plant ``A = [[0, 1], [1, -1]]`` (open-loop unstable).
PLANT_A = np.array([[0.0, 1.0], [1.0, -1.0]])
#: Its input matrix ``B = [0; 1]``.
PLANT_B = np.array([[0.0], [1.0]])
#: The stabilising gain ``K = [3, 2]`` that generates the data.
GAIN = np.array([[3.0, 2.0]])

#: The configurations: (episodes, intervals per episode, T, measurement noise, process noise).
CONFIGURATIONS: tuple[tuple[int, int, float, float, float], ...] = (
    (4, 8, 0.2, 0.05, 0.0),
    (12, 8, 0.2, 0.05, 0.0),
    (48, 8, 0.2, 0.05, 0.0),
    (12, 8, 0.2, 0.05, 0.1),
)

#: The quantiles compared on the same data (errata E23).
QUANTILES = ("t", "normal")

_ROW_KEYS = ("box", "ball", "rho", "blocks")


def _data(configuration, rng) -> IRLData:
    episodes, intervals, T, measurement, process = configuration
    n = PLANT_A.shape[0]
    starts = 2.0 * rng.standard_normal((episodes, n))
    env = ExactLinearEnvironment(PLANT_A, PLANT_B, starts[0], process_noise=process,
                                 measurement_noise=measurement, rng=rng)
    parts = []
    for k, x0 in enumerate(starts):
        if k:
            env.reset(x0)
        parts.append(env.run(GAIN, intervals, T, np.eye(n), np.eye(PLANT_B.shape[1])))
    return IRLData.concatenate(parts)


def coverage_of_seed(index: int, configuration: int, seed: int = 0, *,
                     confidence: float = 0.95) -> dict:
    """Whether the box and the ball of one data set cover the true ``A``, per quantile.

    Parameters
    ----------
    index : int
        Seed index within the configuration.
    configuration : int
        Index into :data:`CONFIGURATIONS`.
    seed : int, optional
        Study seed.
    confidence : float, optional
        Nominal level of the set (default 0.95).

    Returns
    -------
    dict
        ``{quantile: {"box", "ball", "rho", "blocks"}}`` (``None`` entries where the
        identification refused the data, with ``"error"`` naming the exception), and the
        ``estimator`` and ``covariance`` used.

    Raises
    ------
    InvalidInputError
        For an unknown configuration.

    Examples
    --------
    >>> out = coverage_of_seed(0, 1)
    >>> sorted(out["t"]), out["estimator"], out["covariance"]
    (['ball', 'blocks', 'box', 'rho'], 'iv', 'jackknife')
    """
    if not 0 <= int(configuration) < len(CONFIGURATIONS):
        raise InvalidInputError(
            f"configuration must be in [0, {len(CONFIGURATIONS)}), got {configuration}")
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(int(configuration),
                                                                         int(index))))
    data = _data(CONFIGURATIONS[int(configuration)], rng)
    out: dict = {"estimator": None, "covariance": None, "error": None}
    for quantile in QUANTILES:
        try:
            est = identify_state_matrix(data, PLANT_B, confidence=confidence, quantile=quantile)
        except RobustLMIError as exc:
            out[quantile] = dict.fromkeys(_ROW_KEYS)
            out["error"] = type(exc).__name__
            continue
        out.update(estimator=est.estimator, covariance=est.covariance)
        out[quantile] = {"box": est.in_box(PLANT_A), "ball": est.covers(PLANT_A),
                         "rho": float(est.rho / np.linalg.norm(PLANT_A, 2)),
                         "blocks": int(est.n_groups)}
    return out


def _rate(values):
    values = [v for v in values if v is not None]
    return float(np.mean(values)) if values else None


def coverage_study(seeds: int = 200, *, seed: int = 0, confidence: float = 0.95, jobs: int = 1,
                   progress: bool = True) -> dict:
    """Coverage of the box and of the ball over ``seeds`` data sets per configuration.

    Parameters
    ----------
    seeds : int, optional
        Data sets per configuration (default 200).
    seed : int, optional
        Study seed (default 0).
    confidence : float, optional
        Nominal level (default 0.95).
    jobs : int, optional
        Parallel workers (default 1); the result does not depend on it.
    progress : bool, optional
        Show a progress bar (default True).

    Returns
    -------
    dict
        ``rows``: one per configuration and quantile, with the configuration, the share of
        data sets whose box and whose ball covered the true ``A``, the Monte-Carlo band
        ``± 2 sqrt(c (1 - c) / seeds)`` around the nominal level ``c``, the median
        ``rho / ||A||_2`` and jackknife blocks, and refusals; ``settings``; ``wall_seconds``.

    Raises
    ------
    InvalidInputError
        For ``seeds < 1`` or a ``confidence`` outside (0, 1).

    Examples
    --------
    >>> report = coverage_study(2, progress=False)
    >>> len(report["rows"]), report["rows"][0]["quantile"], report["rows"][0]["seeds"]
    (8, 't', 2)
    """
    if int(seeds) < 1:
        raise InvalidInputError(f"seeds must be >= 1, got {seeds}")
    if not 0.0 < float(confidence) < 1.0:
        raise InvalidInputError(f"confidence must lie in (0, 1), got {confidence}")
    started = time.perf_counter()
    items = [(i, c) for c in range(len(CONFIGURATIONS)) for i in range(int(seeds))]
    results = parallel_map(_task, [(i, c, int(seed), float(confidence)) for i, c in items],
                           jobs=jobs, desc="coverage", progress=progress)
    band = 2.0 * float(np.sqrt(confidence * (1.0 - confidence) / int(seeds)))
    rows = []
    for c, (episodes, intervals, T, measurement, process) in enumerate(CONFIGURATIONS):
        mine = [r for (i, cc), r in zip(items, results, strict=True) if cc == c]
        for quantile in QUANTILES:
            cells = [r[quantile] for r in mine]
            rho = [x["rho"] for x in cells if x["rho"] is not None]
            blocks = [x["blocks"] for x in cells if x["blocks"] is not None]
            rows.append({
                "episodes": episodes, "intervals_per_episode": intervals, "T": T,
                "measurement_noise": measurement, "process_noise": process,
                "quantile": quantile, "seeds": len(mine),
                "refused": sum(x["box"] is None for x in cells),
                "estimators": sorted({str(r["estimator"]) for r in mine}),
                "covariances": sorted({str(r["covariance"]) for r in mine}),
                "box_coverage": _rate([x["box"] for x in cells]),
                "ball_coverage": _rate([x["ball"] for x in cells]),
                "nominal": float(confidence), "band": band,
                "median_relative_rho": float(np.median(rho)) if rho else None,
                "median_blocks": float(np.median(blocks)) if blocks else None,
            })
    return {"rows": rows, "settings": {"seeds": int(seeds), "seed": int(seed),
                                       "confidence": float(confidence)},
            "wall_seconds": time.perf_counter() - started, "jobs": jobs}


def _task(arguments):
    index, configuration, seed, confidence = arguments
    return coverage_of_seed(index, configuration, seed, confidence=confidence)


def _fmt(value, digits=3):
    return "n/a" if value is None else f"{value:.{digits}f}"


def coverage_table(report: dict) -> str:
    """The rows of :func:`coverage_study` as a Markdown table.

    Parameters
    ----------
    report : dict
        From :func:`coverage_study`.

    Returns
    -------
    str
        One row per configuration and quantile: episodes, noise, quantile, seeds, the box's
        and the ball's coverage, the nominal level with its Monte-Carlo band, the median
        ``rho / ||A||_2`` and jackknife blocks, the estimator and covariance used, refusals.

    Raises
    ------
    KeyError
        If ``report`` does not come from :func:`coverage_study`.

    Examples
    --------
    >>> print(coverage_table(coverage_study(2, progress=False)).splitlines()[2][:24])
    | 4 | 0.05 | 0 | t | 2 |
    """
    lines = ["| episodes | measurement noise | process noise | quantile | seeds | box covers `A` "
             "| ball covers `A` | nominal ± MC band | median `rho / norm(A)` | median jackknife "
             "blocks | estimator, covariance | refused |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for row in report["rows"]:
        lines.append(
            f"| {row['episodes']} | {row['measurement_noise']:g} | {row['process_noise']:g} | "
            f"{row['quantile']} | {row['seeds']} | {_fmt(row['box_coverage'])} | "
            f"{_fmt(row['ball_coverage'])} | {row['nominal']:g} ± {row['band']:.3f} | "
            f"{_fmt(row['median_relative_rho'])} | {_fmt(row['median_blocks'], 0)} | "
            f"{'/'.join(row['estimators'])}, {'/'.join(row['covariances'])} | "
            f"{row['refused']} |")
    return "\n".join(lines) + "\n"


def write_fragment(report: dict, directory, command: str) -> Path:
    """Write the coverage table as ``identification-coverage.md`` into ``directory``.

    Parameters
    ----------
    report : dict
        From :func:`coverage_study`.
    directory : str or Path
        Where to write (created), e.g. ``docs/results``.
    command : str
        The command line that produced ``report``.

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    KeyError
        If ``report`` does not come from :func:`coverage_study`.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = write_fragment(coverage_study(1, progress=False), folder, "python x.py")
    ...     path.name, path.read_text().startswith("<!-- written by: python x.py")
    ('identification-coverage.md', True)
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    settings = report["settings"]
    intervals = {row["intervals_per_episode"] for row in report["rows"]}
    text = results_fragment_header(
        command, seeds=settings["seed"], wall_time_s=report["wall_seconds"],
        jobs=report["jobs"],
        setting=f"{settings['seeds']} data sets per configuration, 2-state plant, episodes "
                f"of {', '.join(map(str, sorted(intervals)))} intervals, nominal level "
                f"{settings['confidence']}.")
    path = directory / "identification-coverage.md"
    path.write_text(text + coverage_table(report))
    return path


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``python -m robustlmi.apps.identification_coverage --seeds N``.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments (default ``sys.argv[1:]``).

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
    From a shell::

        python -m robustlmi.apps.identification_coverage --seeds 200 --docs docs/results

    >>> main(["--seeds", "2", "--no-progress"])  # doctest: +SKIP
    0
    """
    parser = argparse.ArgumentParser(
        prog="python -m robustlmi.apps.identification_coverage",
        description="Coverage of the identified box and ball for A against nominal.")
    parser.add_argument("--seeds", type=int, default=200,
                        help="data sets per configuration (200)")
    parser.add_argument("--seed", type=int, default=0, help="study seed (0)")
    parser.add_argument("--confidence", type=float, default=0.95, help="nominal level (0.95)")
    parser.add_argument("--jobs", type=int, default=1, help="parallel workers (1; -1 = all)")
    parser.add_argument("--out", type=Path, default=None, help="also write DIR/report.json")
    parser.add_argument("--docs", type=Path, default=None,
                        help="write the table as a Markdown fragment into DIR")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    args = parser.parse_args(argv)
    report = coverage_study(args.seeds, seed=args.seed, confidence=args.confidence,
                            jobs=args.jobs, progress=not args.no_progress)
    print(coverage_table(report))
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "report.json").write_text(json.dumps(report, indent=2))
    if args.docs is not None:
        command = "python -m robustlmi.apps.identification_coverage " + " ".join(
            argv if argv is not None else sys.argv[1:])
        print(f"table in {write_fragment(report, args.docs, command)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
