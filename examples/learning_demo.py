"""Robust RL against optimal RL on a 2-state plant that is unstable in open loop.

The learner knows B but not A; it starts from a stabilising gain and sees noisy state
measurements. Two data budgets are run, each over many seeds:

* *scarce*: short intervals (T = 0.1) and few of them, so the critic is noisy;
* *rich*: longer intervals (T = 0.2) from larger initial states.

For each accepted update the true closed loop is checked (A is known to the simulation only).
Nothing here is asserted: the script reports what it measures. Run:

    python examples/learning_demo.py [--seeds 50] [--json out/learning_demo.json]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import control
import numpy as np

from robustlmi.learning import learn
from robustlmi.simulate import PlantEnvironment

A = np.array([[0.0, 1.0], [1.0, -1.0]])  # open-loop eigenvalues 0.618 and -1.618
B = np.array([[0.0], [1.0]])
K0 = np.array([[3.0, 2.0]])
Q = np.eye(2)
R = np.eye(1)

REGIMES = {
    "scarce": dict(measurement_noise=0.05, episodes=10, n_intervals=10, T=0.1, amplitude=2.0),
    "rich": dict(measurement_noise=0.04, episodes=12, n_intervals=6, T=0.2, amplitude=3.0),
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
                 T=regime["T"], method=method, restart=restart)


def summarise(method: str, regime: dict, seeds: int) -> dict:
    """Counts over seeded runs: accepted updates, destabilising ones, runs destabilised."""
    accepted = destabilising = runs_destabilised = covered_failures = 0
    for seed in range(seeds):
        history = run_one(method, seed, regime)
        bad = [r for r in history.records if r.accepted and not r.true_stable]
        accepted += history.n_accepted
        destabilising += len(bad)
        runs_destabilised += bool(bad)
        covered_failures += sum(
            1 for r in history.records
            if r.accepted and r.box_covered and r.certificate_residual is not None
            and r.certificate_residual > 1e-7
        )
    return dict(method=method, runs=seeds, accepted_updates=accepted,
                destabilising_updates=destabilising, runs_destabilised=runs_destabilised,
                certificate_failures_when_covered=covered_failures)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=50)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    started = time.perf_counter()
    report = {}
    for name, regime in REGIMES.items():
        report[name] = {m: summarise(m, regime, args.seeds) for m in ("robust", "optimal")}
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
