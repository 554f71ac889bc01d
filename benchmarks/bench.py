"""Benchmarks: policy-update time against n per backend and mode, vertex mode against general
mode, the critic against N, and a 24-hour glucose day with learning. Prints tables of medians
and ratios measured in this run; writes JSON. Run with ``make bench`` (never part of the tests).

Every update instance is a random plant with ``m = max(1, n // 4)`` inputs, an LQR-like
stabilising gain, its true value kernel ``P`` and a box ``P_hat ± D`` around it with
``beta = 0.1 λ_min(P)``. The gain bound is set to twice the norm of the reduction's optimal
gain, so that it is *inactive* and every backend solves the same problem with the same
optimum; the structured answer must then be proved, not handed off.

The model-based floor is ``scipy.linalg.solve_continuous_are`` at the same ``n``: what an
engineer who knew ``A`` would pay for the LQR gain.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from scipy import linalg

from robustlmi import analysis, fit_value_function, robust_policy_update
from robustlmi.intervals import worst_case_norm
from robustlmi.lmi import PolicyLMI
from robustlmi.solvers.structured import solve as structured_solve

SIZES = (2, 4, 8, 16, 32, 64, 128)
#: Largest n each SDP backend is run at (their cost grows like n^6 and n^5).
SDP_LIMITS = {"clarabel": 16, "picos": 16}


def make_instance(n: int, seed: int):
    """A random update problem whose gain bound is inactive (see the module notes)."""
    rng = np.random.default_rng(seed)
    m = max(1, n // 4)
    while True:
        A = rng.standard_normal((n, n)) / np.sqrt(n)
        B = rng.standard_normal((n, m)) / np.sqrt(n)
        try:
            X = linalg.solve_continuous_are(A, B, np.eye(n), np.eye(m))
        except (np.linalg.LinAlgError, ValueError):
            continue
        K = 1.2 * (B.T @ X)
        if analysis.is_stabilizing(A, B, K):
            break
    Q, R = np.eye(n), np.eye(m)
    P = analysis.value_kernel(A, B, K, Q, R)
    D = np.abs(P) + 0.1 * np.abs(P).max()
    D *= 0.1 * np.linalg.eigvalsh(P)[0] / worst_case_norm(D)
    signs = rng.uniform(-1, 1, (n, n))
    P_hat = P + (np.triu(signs) + np.triu(signs, 1).T) * D
    x = rng.standard_normal(n)
    return dict(A=A, B=B, K=K, Q=Q, R=R, P=P, P_hat=P_hat, D=D, x=x)


def inactive_bound(inst, mode):
    """Twice the norm of the reduction's optimal gain, found with ever larger bounds."""
    K_norm = float(np.linalg.norm(inst["K"], 2))
    for factor in (10.0, 100.0, 1e4, 1e8):
        lmi = PolicyLMI(inst["B"], inst["K"], inst["P_hat"], inst["D"], inst["Q"], inst["R"],
                        mode=mode, x=inst["x"], gain_bound=factor * K_norm)
        outcome = structured_solve(lmi)
        if outcome.z is not None:
            return 2.0 * float(np.linalg.norm(lmi.unpack(outcome.z)[0], 2))
    return None


def median_time(func, repeats: int):
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = func()
        times.append(time.perf_counter() - start)
    return statistics.median(times), result


def bench_updates(sizes, repeats, backends, modes):
    rows = []
    for n in sizes:
        inst = make_instance(n, seed=n)
        care, _ = median_time(lambda inst=inst, n=n: linalg.solve_continuous_are(
            inst["A"], inst["B"], np.eye(n), np.eye(inst["B"].shape[1])), repeats)
        for mode in modes:
            bound = inactive_bound(inst, mode)
            if bound is None:
                print(f"n={n} {mode}: no inactive-bound optimum; skipped", flush=True)
                continue
            for backend in backends:
                limit = SDP_LIMITS.get(backend)
                if limit is not None and n > limit:
                    continue
                reps = repeats if (limit is None or n <= 8) else max(1, repeats // 3)

                def call(backend=backend, mode=mode, inst=inst, bound=bound):
                    return robust_policy_update(
                        inst["B"], inst["K"], inst["P_hat"], inst["D"], inst["Q"], inst["R"],
                        mode=mode, x=inst["x"], gain_bound=bound, solver=backend)

                seconds, result = median_time(call, reps)
                # a refused update (best rate not positive) still solves the whole problem;
                # its optimum is then the backend's own rate
                alpha = result.decay_rate if result.success else result.solver_decay_rate
                row = dict(n=n, m=inst["B"].shape[1], mode=mode, backend=str(backend),
                           used=result.solver, seconds=seconds, care_seconds=care,
                           ratio_to_care=seconds / care, alpha=alpha,
                           success=result.success, status=result.status)
                rows.append(row)
                print(f"n={n:4d} {mode:9s} {str(backend):10s} -> {result.solver:22s} "
                      f"{seconds * 1e3:10.2f} ms  {seconds / care:9.1f} x CARE  "
                      f"alpha={alpha:.10g} ({result.status})", flush=True)
    return rows


def growth_exponents(rows):
    """Slope of log(time) against log(n), per backend and mode, over n >= 8."""
    fits = {}
    keys = {(r["backend"], r["mode"]) for r in rows}
    for backend, mode in sorted(keys):
        pts = [(r["n"], r["seconds"]) for r in rows
               if r["backend"] == backend and r["mode"] == mode and r["n"] >= 8]
        if len(pts) >= 2:
            slope = np.polyfit(np.log([p[0] for p in pts]), np.log([p[1] for p in pts]), 1)[0]
            fits[f"{backend}/{mode}"] = float(slope)
    return fits


def bench_critic(counts, repeats):
    rows = []
    rng = np.random.default_rng(0)
    n = 4
    P = np.eye(n) + 0.1
    for N in counts:
        x0 = rng.standard_normal((N, n))
        x1 = 0.9 * x0 + 0.01 * rng.standard_normal((N, n))
        cost = (np.einsum("ki,ij,kj->k", x0, P, x0) - np.einsum("ki,ij,kj->k", x1, P, x1)
                + 0.01 * rng.standard_normal(N))
        seconds, _ = median_time(lambda x0=x0, x1=x1, cost=cost: fit_value_function(
            x0, x1, cost), repeats)
        rows.append(dict(n=n, N=N, seconds=seconds))
        print(f"critic n={n} N={N:7d} {seconds * 1e3:9.3f} ms", flush=True)
    return rows


def bench_glucose(repeats):
    try:
        from robustlmi.apps.glucose_study import simulate
    except ImportError:  # pragma: no cover
        return None
    seconds, _ = median_time(lambda: simulate("meals", case=3, controller="robust", seed=0),
                             repeats)
    print(f"glucose 24 h meal day, robust RL with learning: {seconds:.2f} s", flush=True)
    return dict(scenario="meals", hours=24, case=3, controller="robust", seconds=seconds)


def bench_vertex(repeats, sizes=(2, 3, 4)):
    """Vertex mode against general mode on the same instances (``2^(n(n+1)/2)`` vertices)."""
    rows = []
    print("\nvertex mode (exact on the box) against general mode, same instance and bound:")
    for n in sizes:
        inst = make_instance(n, seed=100 + n)
        bound = 2.0 * np.linalg.norm(inst["K"], 2)
        times, results = {}, {}
        for mode in ("general", "vertex"):
            def call(mode=mode, inst=inst, bound=bound):
                return robust_policy_update(inst["B"], inst["K"], inst["P_hat"], inst["D"],
                                            inst["Q"], inst["R"], mode=mode, gain_bound=bound)

            times[mode], results[mode] = median_time(call, repeats)
        ratio = times["vertex"] / times["general"]
        gain = results["vertex"].decay_rate / results["general"].decay_rate
        rows.append(dict(n=n, vertices=2 ** (n * (n + 1) // 2),
                         general_seconds=times["general"], vertex_seconds=times["vertex"],
                         time_ratio=ratio, general_alpha=results["general"].decay_rate,
                         vertex_alpha=results["vertex"].decay_rate, alpha_ratio=gain))
        print(f"  n={n} ({rows[-1]['vertices']:4d} vertices): general "
              f"{1e3 * times['general']:7.2f} ms, vertex {1e3 * times['vertex']:7.2f} ms "
              f"({ratio:5.1f}x the time); alpha {results['general'].decay_rate:.4g} -> "
              f"{results['vertex'].decay_rate:.4g} ({gain:.2f}x)", flush=True)
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="*", default=list(SIZES))
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json", type=Path, default=Path("out/bench.json"))
    parser.add_argument("--quick", action="store_true", help="sizes up to 16, 3 repeats")
    args = parser.parse_args(argv)
    sizes = [s for s in args.sizes if s <= 16] if args.quick else args.sizes
    repeats = 3 if args.quick else args.repeats
    backends = ("structured", None, "clarabel", "picos")
    modes = ("general", "frequent")
    print(f"python {sys.version.split()[0]}, numpy {np.__version__}", flush=True)
    updates = bench_updates(sizes, repeats, backends, modes)
    fits = growth_exponents(updates)
    print("\ngrowth exponent of update time in n (log-log fit, n >= 8):")
    for key, slope in fits.items():
        print(f"  {key:22s} {slope:5.2f}")
    summary = {}
    at16 = {r["backend"]: r for r in updates if r["n"] == 16 and r["mode"] == "general"}
    if "None" in at16 and "picos" in at16:
        speedup = at16["picos"]["seconds"] / at16["None"]["seconds"]
        rel = abs(at16["None"]["alpha"] - at16["picos"]["alpha"]) / abs(at16["picos"]["alpha"])
        summary["n16_speedup_none_over_picos"] = speedup
        summary["n16_alpha_relative_difference"] = rel
        print(f"\nn=16 general: solver=None is {speedup:.0f}x faster than picos+cvxopt; "
              f"alpha relative difference {rel:.2e}")
    big = [r for r in updates if r["n"] == max(sizes) and r["backend"] == "None"
           and r["mode"] == "general"]
    if big:
        summary["largest_n_general_ratio_to_care"] = big[0]["ratio_to_care"]
        print(f"n={max(sizes)} general, bound inactive: {big[0]['ratio_to_care']:.1f}x the "
              "CARE time")
    vertex = bench_vertex(repeats)
    critic = bench_critic([100, 1_000, 10_000, 100_000], repeats)
    glucose = bench_glucose(max(1, repeats // 2))
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(dict(updates=updates, growth_exponents=fits,
                                         summary=summary, vertex=vertex, critic=critic,
                                         glucose=glucose),
                                    indent=2))
    print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
