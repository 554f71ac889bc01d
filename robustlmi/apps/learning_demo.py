"""Robust RL against optimal RL on a 2-state plant that is unstable in open loop.

The learner knows B but not A; it starts from a stabilising gain and sees noisy state
measurements. Two data budgets are run, each over many seeds:

* *scarce*: short intervals (T = 0.1) and few of them, so the critic is noisy;
* *rich*: longer intervals (T = 0.2) from larger initial states, more episodes and quieter
  sensors.

Robust RL uses the library's default critic (instrumental variables and a jackknife box,
errata E20); optimal RL is the published baseline, Kleinman's step on the paper's
least-squares estimate (``CriticOptions.paper()``).

For each accepted update the true closed loop is checked (A is known to the simulation only).
Nothing here is asserted: the script reports what it measures. Run:

    python examples/learning_demo.py [--seeds 50] [--jobs 2] [--json out/learning_demo.json]

A progress bar advances per seed (``--no-progress`` turns it off).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import control
import numpy as np

from robustlmi.apps.reporting import parallel_map
from robustlmi.learning import LearningHistory, learn
from robustlmi.options import CriticOptions, DataOptions, UpdateOptions
from robustlmi.simulate import PlantEnvironment

__all__ = [
    "A",
    "B",
    "K0",
    "Q",
    "R",
    "REGIMES",
    "run_one",
    "outcome",
    "summarise",
    "main",
]

#: The plant's true state matrix, unknown to the learner: open-loop eigenvalues 0.618 and
#: -1.618 (unstable).
A = np.array([[0.0, 1.0], [1.0, -1.0]])  # open-loop eigenvalues 0.618 and -1.618
#: The input matrix, known to the learner.
B = np.array([[0.0], [1.0]])
#: The initial gain (``u = -K0 x``), stabilising: the eigenvalues of ``A - B K0`` are -1 and -2.
K0 = np.array([[3.0, 2.0]])
#: State weight of the cost.
Q = np.eye(2)
#: Input weight of the cost.
R = np.eye(1)

#: The two data budgets: name -> sensor noise, episodes per iteration, intervals per episode,
#: interval length ``T`` and the radius of the initial states.
REGIMES = {
    "scarce": dict(measurement_noise=0.05, episodes=10, n_intervals=10, T=0.1, amplitude=2.0),
    # rich enough for the default critic's honest box (errata E20) to certify updates
    "rich": dict(measurement_noise=0.02, episodes=40, n_intervals=6, T=0.2, amplitude=3.0),
}


def run_one(method: str, seed: int, regime: dict, n_iterations: int = 8) -> LearningHistory:
    """One learning run on the plant ``(A, B)`` from ``K0``.

    Each iteration restarts ``regime["episodes"]`` episodes from states on the circle of
    radius ``regime["amplitude"]`` (their angles drawn from the seed), and the sensors add
    noise of standard deviation ``regime["measurement_noise"]``.

    Parameters
    ----------
    method : {"robust", "optimal"}
        Update method (:class:`~robustlmi.options.UpdateOptions`). ``"robust"`` uses the
        library's default critic, ``"optimal"`` the paper's least-squares critic
        (``CriticOptions.paper()``).
    seed : int
        Seed of the measurement noise and of the initial states.
    regime : dict
        A data budget, a value of :data:`REGIMES`.
    n_iterations : int, optional
        Policy iterations (default 8).

    Returns
    -------
    LearningHistory
        The run's history (:func:`robustlmi.learning.learn`): one record per iteration,
        each accepted update checked on the true ``A``.

    Examples
    --------
    >>> history = run_one("robust", 0, REGIMES["rich"], n_iterations=1)
    >>> len(history.records), history.K.shape
    (1, (1, 2))

    Theorem 1: a gain certified on a box that covers the true kernel is stable on the plant
    (``box_covered`` and ``true_stable`` are checked against the true ``A``):

    >>> [r.true_stable for r in history.records if r.accepted and r.box_covered]
    [True]
    """
    env = PlantEnvironment(control.ss(A, B, np.eye(2), 0), [regime["amplitude"], 0.0],
                           measurement_noise=regime["measurement_noise"], rng=seed)
    starts = np.random.default_rng(10_000 + seed)

    def restart(iteration):
        angle = starts.uniform(0, 2 * np.pi, regime["episodes"])
        return regime["amplitude"] * np.c_[np.cos(angle), np.sin(angle)]

    return learn(env, K0, Q, R, n_iterations=n_iterations, n_intervals=regime["n_intervals"],
                 T=regime["T"], update_options=UpdateOptions(method=method),
                 critic_options=CriticOptions.paper() if method == "optimal" else CriticOptions(),
                 data_options=DataOptions(restart=restart))


def outcome(task: tuple[str, int, dict]) -> dict:
    """Counts of one seeded run ``(method, seed, regime)`` of :func:`run_one` (8 iterations).

    Parameters
    ----------
    task : tuple
        ``(method, seed, regime)``, the arguments of :func:`run_one`.

    Returns
    -------
    dict
        ``accepted`` (accepted updates), ``destabilising`` (accepted updates whose gain does
        not stabilise the true ``A``) and ``covered_failures`` (accepted updates whose
        critic's box covered the truth and whose certificate residual on the true ``A``
        exceeds ``1e-7``: a failure of the certificate itself).

    Examples
    --------
    A smaller data budget than :data:`REGIMES` (one episode of six intervals):

    >>> tiny = dict(REGIMES["rich"], episodes=1, n_intervals=6)
    >>> counts = outcome(("optimal", 0, tiny))
    >>> sorted(counts)
    ['accepted', 'covered_failures', 'destabilising']
    >>> counts["destabilising"] <= counts["accepted"] <= 8
    True
    """
    method, seed, regime = task
    history = run_one(method, seed, regime)
    bad = [r for r in history.records if r.accepted and not r.true_stable]
    covered_failures = sum(
        1 for r in history.records
        if r.accepted and r.box_covered and r.certificate_residual is not None
        and r.certificate_residual > 1e-7
    )
    return dict(accepted=history.n_accepted, destabilising=len(bad),
                covered_failures=covered_failures)


def summarise(method: str, seeds: int, outcomes: list[dict]) -> dict:
    """Counts over seeded runs: accepted updates, destabilising ones, runs destabilised.

    Parameters
    ----------
    method : str
        The method of the runs, recorded in the result.
    seeds : int
        The number of runs, recorded in the result.
    outcomes : list of dict
        The :func:`outcome` of each run.

    Returns
    -------
    dict
        ``method``, ``runs``, and the sums ``accepted_updates``, ``destabilising_updates``,
        ``runs_destabilised`` (runs with at least one destabilising update) and
        ``certificate_failures_when_covered``.

    Examples
    --------
    >>> tiny = dict(REGIMES["rich"], episodes=1, n_intervals=6)
    >>> outcomes = [outcome(("optimal", 0, tiny))]
    >>> row = summarise("optimal", 1, outcomes)
    >>> row["method"], row["runs"], row["accepted_updates"] == outcomes[0]["accepted"]
    ('optimal', 1, True)
    >>> row["runs_destabilised"] == int(outcomes[0]["destabilising"] > 0)
    True
    """
    return dict(method=method, runs=seeds,
                accepted_updates=sum(o["accepted"] for o in outcomes),
                destabilising_updates=sum(o["destabilising"] for o in outcomes),
                runs_destabilised=sum(o["destabilising"] > 0 for o in outcomes),
                certificate_failures_when_covered=sum(o["covered_failures"] for o in outcomes))


def main(argv: list[str] | None = None) -> int:
    """Command line: robust against optimal RL over seeds, for each data budget.

    Runs ``--seeds`` seeds of each method in each regime of :data:`REGIMES` (:func:`outcome`,
    through :func:`robustlmi.apps.reporting.parallel_map`), prints the counts of
    :func:`summarise` and, with ``--json PATH``, writes them there.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``): ``--seeds``, ``--jobs``, ``--json`` and
        ``--no-progress``.

    Returns
    -------
    int
        Exit status 0.

    Raises
    ------
    SystemExit
        From :mod:`argparse`, for ``--help``, bad arguments or ``--seeds`` below 1.

    Examples
    --------
    From a shell (``make demo`` runs it)::

        python examples/learning_demo.py --seeds 50 --jobs 2 --json out/learning_demo.json

    >>> main(["--seeds", "50", "--jobs", "2", "--no-progress"])  # doctest: +SKIP
    0
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=50, help="seeds per method and regime")
    parser.add_argument("--jobs", type=int, default=1, help="parallel jobs (joblib), default 1")
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    if args.seeds < 1:
        parser.error(f"--seeds must be at least 1, got {args.seeds}")
    started = time.perf_counter()
    report = {}
    methods = ("robust", "optimal")
    for name, regime in REGIMES.items():
        tasks = [(m, seed, regime) for m in methods for seed in range(args.seeds)]
        outcomes = parallel_map(outcome, tasks, jobs=args.jobs, desc=f"{name} data",
                                progress=not args.no_progress)
        report[name] = {m: summarise(m, args.seeds, outcomes[k * args.seeds:(k + 1) * args.seeds])
                        for k, m in enumerate(methods)}
        print(f"\n{name} data ({regime})")
        for method, row in report[name].items():
            print(f"  {method:8s} accepted {row['accepted_updates']:4d}, destabilising "
                  f"{row['destabilising_updates']:4d}, runs destabilised "
                  f"{row['runs_destabilised']:3d}/{row['runs']}, certificate failures with "
                  f"covering box {row['certificate_failures_when_covered']}")
    print(f"\nwall time {time.perf_counter() - started:.1f} s")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
