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
from robustlmi.learning import learn
from robustlmi.options import CriticOptions, DataOptions, UpdateOptions
from robustlmi.simulate import PlantEnvironment

A = np.array([[0.0, 1.0], [1.0, -1.0]])  # open-loop eigenvalues 0.618 and -1.618
B = np.array([[0.0], [1.0]])
K0 = np.array([[3.0, 2.0]])
Q = np.eye(2)
R = np.eye(1)

REGIMES = {
    "scarce": dict(measurement_noise=0.05, episodes=10, n_intervals=10, T=0.1, amplitude=2.0),
    # rich enough for the default critic's honest box (errata E20) to certify updates
    "rich": dict(measurement_noise=0.02, episodes=40, n_intervals=6, T=0.2, amplitude=3.0),
}


def run_one(method: str, seed: int, regime: dict, n_iterations: int = 8):
    """One learning run; returns its history."""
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


def outcome(task) -> dict:
    """Counts of one seeded run ``(method, seed, regime)``."""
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
    """Counts over seeded runs: accepted updates, destabilising ones, runs destabilised."""
    return dict(method=method, runs=seeds,
                accepted_updates=sum(o["accepted"] for o in outcomes),
                destabilising_updates=sum(o["destabilising"] for o in outcomes),
                runs_destabilised=sum(o["destabilising"] > 0 for o in outcomes),
                certificate_failures_when_covered=sum(o["covered_failures"] for o in outcomes))


def main(argv=None) -> int:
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
