"""Entrywise mode against Theorem 1 (general mode) and the exact vertex mode, on random plants.

For every size, ``--cases`` random update problems (the plants of ``benchmarks/bench.py``, box
families cycled) are solved in general, entrywise and, at ``n <= 4``, vertex mode, all with the
default gain bound (``gain_bound=None``, the same bound for every mode). The script checks, on
every case, the two orderings a relaxation between them must obey:

* ``alpha(entrywise) >= alpha(general) - tol``: the per-entry multipliers contain Theorem 1's
  isotropic Young bound (general mode as users run it, with the paper's bound on ``alpha dP``;
  the ratio to general mode with ``alpha_bound="tight"``, Theorem 1's best, is reported too);
* ``alpha(entrywise) <= alpha(vertex) + tol``: a relaxation never beats the exact robust
  counterpart.

It also checks every accepted entrywise gain on the true plant (the decrease for the true
``P``) and, at ``n <= 4``, at every vertex of the box. It reports the ratios
``alpha(entrywise) / alpha(vertex)`` (median, 5 %, minimum) and ``alpha(entrywise) /
alpha(general)``, the median CPU time of each mode, and, on a subset at ``n <= 6``, the
matrix-cube relaxation (:class:`robustlmi.lmi.MatrixCubeLMI`) against the per-entry multipliers:
the measurement that chose the latter. ``--docs DIR`` writes ``DIR/entrywise.md``, which
``docs/performance.md`` includes. Run with ``make bench`` (never part of the tests).

Box families (``benchmarks/bench.py``, plus one): ``beta`` (``beta = 0.1 lambda_min(P)``),
``relative`` (``D = 0.01 |P|``) and ``scaled``: the ``relative`` plant in coordinates scaled by
``diag(10^(k / (n - 1)))``, so that the kernel's diagonal spans two decades and ``D = 0.01 |P|``,
the shape of the glucose kernel that Theorem 1's ``beta = ||D||_2`` handles worst.
"""

from __future__ import annotations

import os

BLAS_THREADS = {name: os.environ.setdefault(name, "1")
                for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")}

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections import Counter  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench import _fmt, cpu_time, make_box, make_plant  # noqa: E402

from robustlmi import analysis, robust_policy_update  # noqa: E402
from robustlmi.intervals import box_vertices  # noqa: E402
from robustlmi.lmi import EntrywiseLMI, MatrixCubeLMI  # noqa: E402
from robustlmi.solvers import solve_lmi  # noqa: E402
from robustlmi.update import default_gain_bound  # noqa: E402

SIZES = (2, 3, 4, 6, 8, 12, 16)
FAMILIES = ("beta", "relative", "scaled")
VERTEX_LIMIT = 4
CUBE_LIMIT = 6
#: Relative and absolute tolerance of the two orderings (the backends' accuracy, 1e-8, with
#: a margin for the verification's back-off).
RTOL, ATOL = 1e-6, 1e-8


def make_case(n: int, seed: int, family: str) -> dict:
    """One update problem of ``family`` (see the module docstring)."""
    rng = np.random.default_rng(seed)
    if family != "scaled":
        return make_box(make_plant(n, rng, family), family, rng)
    plant = make_plant(n, rng, "relative")
    T = np.diag(10.0 ** (np.arange(n) / max(1, n - 1)))
    T_inv = np.linalg.inv(T)
    # x = T x': A' = T^-1 A T, B' = T^-1 B, K' = K T, P' = T P T, Q' = T Q T
    scaled = dict(A=T_inv @ plant["A"] @ T, B=T_inv @ plant["B"], K=plant["K"] @ T,
                  Q=T @ plant["Q"] @ T, R=plant["R"], P=T @ plant["P"] @ T)
    return make_box(scaled, "relative", rng)


def _rate(result) -> float:
    return float(result.decay_rate) if result.success else float("nan")


def _vertex_residual(case, K, alpha) -> float:
    """Largest relative eigenvalue of the A-free decrease over the box vertices (Lemma 1)."""
    B, K_i, Q, R = case["B"], case["K"], case["Q"], case["R"]
    worst = -np.inf
    for P_v in box_vertices(case["P_hat"], case["D"]):
        step = K_i - K
        F = -Q - K_i.T @ R @ K_i + P_v @ B @ step + step.T @ B.T @ P_v + alpha * P_v
        worst = max(worst, np.linalg.eigvalsh(F)[-1] / max(1.0, np.abs(F).max()))
    return float(worst)


def run_size(n: int, cases: int, seed: int) -> dict:
    """Every case of size ``n``: rates, times and the checks."""
    rows = []
    for k in range(cases):
        family = FAMILIES[k % len(FAMILIES)]
        case = make_case(n, seed + 1000 * n + k, family)
        args = (case["B"], case["K"], case["P_hat"], case["D"], case["Q"], case["R"])
        row = dict(family=family)
        modes = ("general", "entrywise") + (("vertex",) if n <= VERTEX_LIMIT else ())
        for mode in modes:
            seconds, result = cpu_time(
                lambda mode=mode, args=args: robust_policy_update(*args, mode=mode))
            row[f"{mode}_alpha"], row[f"{mode}_ms"] = _rate(result), 1e3 * seconds
            row[f"{mode}_status"] = str(result.status)
            row[f"{mode}_solver_status"] = str(result.solver_status)
            if mode == "entrywise":
                row["lifted"] = "->" in result.solver  # the SDP failed: Theorem 1's gain lifted
            if mode == "entrywise" and result.success:
                scale = np.linalg.norm(case["P"], 2) * (
                    1 + np.linalg.norm(case["A"] - case["B"] @ result.K, 2))
                row["true_residual"] = float(analysis.certificate_residual(
                    case["A"], case["B"], result.K, case["P"], result.decay_rate) / scale)
                if n <= VERTEX_LIMIT:
                    row["vertex_residual"] = _vertex_residual(case, result.K,
                                                              result.decay_rate)
        # Theorem 1 with its tightest alpha bound (alpha beta I), the fairest general-mode rival
        tight = robust_policy_update(*args, alpha_bound="tight")
        row["general_tight_alpha"] = _rate(tight)
        if n <= CUBE_LIMIT and k < max(1, cases // 5):
            bound = default_gain_bound(case["K"], case["P_hat"], case["B"], case["R"])
            lmi = MatrixCubeLMI(*args, gain_bound=bound)
            seconds, outcome = cpu_time(lambda lmi=lmi: solve_lmi(lmi, "clarabel"))
            if outcome.z is not None:
                K_new, _, pairs = lmi.unpack_all(outcome.z)
                row["cube_alpha"] = float(lmi.exact_decay_rate(K_new, extra=pairs[1:]))
                row["cube_ms"] = 1e3 * seconds
                # the per-entry multipliers' own solve, without the update's checks
                entry = EntrywiseLMI(*args, gain_bound=bound)
                seconds, outcome = cpu_time(lambda entry=entry: solve_lmi(entry, "clarabel"))
                row["entrywise_solve_ms"] = 1e3 * seconds
        rows.append(row)
    return summarise_size(n, rows)


def _quantiles(values) -> dict:
    values = np.asarray([v for v in values if np.isfinite(v)])
    if not values.size:
        return dict(median=None, q05=None, min=None, count=0)
    return dict(median=float(np.median(values)), q05=float(np.quantile(values, 0.05)),
                min=float(values.min()), count=int(values.size))


def summarise_size(n: int, rows: list) -> dict:
    """Counts, checks, ratios and median times of one size."""
    def accepted(mode):
        return [r for r in rows if np.isfinite(r.get(f"{mode}_alpha", np.nan))]

    general, entrywise = accepted("general"), accepted("entrywise")
    below_general = [r for r in rows if np.isfinite(r["general_alpha"])
                     and not (r["entrywise_alpha"] >= r["general_alpha"] * (1 - RTOL) - ATOL)]
    summary = dict(
        n=n, cases=len(rows), accepted_general=len(general), accepted_entrywise=len(entrywise),
        entrywise_only=sum(np.isfinite(r["entrywise_alpha"]) and not np.isfinite(
            r["general_alpha"]) for r in rows),
        below_general=len(below_general),
        lifted=sum(r["lifted"] for r in rows),
        ratio_general=_quantiles([r["entrywise_alpha"] / r["general_alpha"] for r in general
                                  if r["general_alpha"] > 0]),
        ratio_general_tight=_quantiles([r["entrywise_alpha"] / r["general_tight_alpha"]
                                        for r in rows if r["general_tight_alpha"] > 0]),
        below_general_tight=sum(
            np.isfinite(r["general_tight_alpha"]) and not (
                r["entrywise_alpha"] >= r["general_tight_alpha"] * (1 - RTOL) - ATOL)
            for r in rows),
        median_ms={mode: statistics.median(r[f"{mode}_ms"] for r in rows)
                   for mode in ("general", "entrywise", "vertex") if f"{mode}_ms" in rows[0]},
        true_failures=sum(r.get("true_residual", -1.0) > 1e-7 for r in rows),
        statuses={mode: dict(Counter(r[f"{mode}_status"] for r in rows))
                  for mode in ("general", "entrywise", "vertex") if f"{mode}_status" in rows[0]},
    )
    summary["by_family"] = {
        family: dict(
            general=_quantiles([r["entrywise_alpha"] / r["general_alpha"] for r in general
                                if r["family"] == family and r["general_alpha"] > 0])["median"],
            tight=_quantiles([r["entrywise_alpha"] / r["general_tight_alpha"] for r in rows
                              if r["family"] == family and r["general_tight_alpha"] > 0]
                             )["median"])
        for family in FAMILIES}
    if n <= VERTEX_LIMIT:
        vertex = accepted("vertex")
        summary["accepted_vertex"] = len(vertex)
        above = [r for r in rows if np.isfinite(r["entrywise_alpha"]) and not (
            np.isfinite(r["vertex_alpha"])
            and r["entrywise_alpha"] <= r["vertex_alpha"] * (1 + RTOL) + ATOL)]
        # where vertex mode's own solve failed or was inaccurate, its rate is no reference: the
        # entrywise gain is checked at every box vertex instead (box_vertex_failures)
        summary["above_vertex"] = sum(r["vertex_solver_status"] == "optimal" for r in above)
        summary["above_vertex_unsolved"] = len(above) - summary["above_vertex"]
        summary["ratio_vertex"] = _quantiles([r["entrywise_alpha"] / r["vertex_alpha"]
                                              for r in vertex if r["vertex_alpha"] > 0
                                              and np.isfinite(r["entrywise_alpha"])])
        summary["box_vertex_failures"] = sum(r.get("vertex_residual", -1.0) > 1e-9 for r in rows)
    cube = [r for r in rows if "cube_alpha" in r and np.isfinite(r["entrywise_alpha"])
            and np.isfinite(r["cube_alpha"]) and r["cube_alpha"] > 0]
    if cube:
        summary["cube"] = dict(
            cases=len(cube),
            ratio=_quantiles([r["entrywise_alpha"] / r["cube_alpha"] for r in cube]),
            time_ratio=statistics.median(r["cube_ms"] / r["entrywise_solve_ms"] for r in cube))
    return summary


def fragment(report: dict, command: str, wall_time: float) -> str:
    """The Markdown of ``docs/results/entrywise.md``."""
    from robustlmi.apps.reporting import results_fragment_header

    lines = [results_fragment_header(
        command, seeds=report["seed"], wall_time_s=wall_time,
        setting=f"{report['cases']} random cases per size, box families "
                f"{', '.join(FAMILIES)} in turn; default gain bound; CPU time with "
                f"OPENBLAS_NUM_THREADS={BLAS_THREADS['OPENBLAS_NUM_THREADS']}"),
        "| n | cases | accepted: general / entrywise / vertex | entrywise only | SDP failed, "
        "Theorem 1's gain lifted | entrywise < general | entrywise > vertex | entrywise / "
        "vertex: median, 5 %, min | entrywise / general: median, 5 % | entrywise / general "
        "with `alpha_bound=\"tight\"`: median, 5 %, min | median ms: general / entrywise / "
        "vertex |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for s in report["sizes"]:
        vertex = s.get("ratio_vertex")
        ratio_vertex = ("–" if vertex is None else
                        f"{vertex['median']:.4f}, {vertex['q05']:.4f}, {vertex['min']:.4f}")
        times = s["median_ms"]
        lines.append(
            f"| {s['n']} | {s['cases']} | {s['accepted_general']} / {s['accepted_entrywise']} / "
            f"{s.get('accepted_vertex', '–')} | {s['entrywise_only']} | {s['lifted']} | "
            f"{s['below_general']} | "
            f"{_above(s)} | {ratio_vertex} | "
            f"{_fmt(s['ratio_general']['median'])}, {_fmt(s['ratio_general']['q05'])} | "
            f"{_fmt(s['ratio_general_tight']['median'])}, "
            f"{_fmt(s['ratio_general_tight']['q05'])}, {_fmt(s['ratio_general_tight']['min'])}"
            f"{_below_tight(s)} | "
            f"{_fmt(times['general'])} / {_fmt(times['entrywise'])} / "
            f"{_fmt(times.get('vertex'))} |")
    lines += ["", "*SDP failed, Theorem 1's gain lifted*: Clarabel returned no certified point "
              "and the update certified general mode's gain with multipliers lifted from "
              "Theorem 1's bound (errata E22). Where vertex mode's own solve failed or was "
              "inaccurate its rate is no reference; those cases are counted apart, and the "
              "entrywise gain is checked at every box vertex in any case."]
    lines += ["", "Every accepted entrywise gain was checked on the true plant (the decrease for "
              "the true `P`): " + ", ".join(f"{s['true_failures']} failures at n = {s['n']}"
                                            for s in report["sizes"]) + "; and at every box "
              "vertex where they can be enumerated: " + ", ".join(
                  f"{s['box_vertex_failures']} at n = {s['n']}" for s in report["sizes"]
                  if "box_vertex_failures" in s) + "."]
    lines += ["", "**By box family**, median `alpha(entrywise) / alpha(general)` with the paper's "
              "bound on `alpha dP` / with `alpha_bound=\"tight\"` (the `scaled` family is the "
              "glucose shape, a kernel whose diagonal spans two decades):", "",
              "| n | " + " | ".join(FAMILIES) + " |", "| --- |" + " --- |" * len(FAMILIES)]
    for s in report["sizes"]:
        cells = [f"{_fmt(s['by_family'][f]['general'])} / {_fmt(s['by_family'][f]['tight'])}"
                 for f in FAMILIES]
        lines.append(f"| {s['n']} | " + " | ".join(cells) + " |")
    cube = [s for s in report["sizes"] if "cube" in s]
    if cube:
        lines += ["", "**Per-entry multipliers against the matrix cube** (the choice of "
                  "relaxation; the cube's multiplier `X_k` is a free matrix per entry, with "
                  "`1 + n(n+1)` LMIs of order `n`; the multipliers' LMI has order `n + |J|`):",
                  "", "| n | cases | multipliers / cube: median, 5 %, min | cube / multipliers "
                  "solve time |", "| --- | --- | --- | --- |"]
        for s in cube:
            c = s["cube"]
            lines.append(f"| {s['n']} | {c['cases']} | {c['ratio']['median']:.4f}, "
                         f"{c['ratio']['q05']:.4f}, {c['ratio']['min']:.4f} | "
                         f"{_fmt(c['time_ratio'])} |")
    return "\n".join(lines) + "\n"


def _below_tight(summary: dict) -> str:
    """A note on the cases below Theorem 1 with the tight alpha bound (the multipliers contain
    its bound too, so any is a solver shortfall)."""
    count = summary["below_general_tight"]
    return f" ({count} below it)" if count else ""


def _above(summary: dict) -> str:
    """``entrywise > vertex`` cell: the count where vertex mode solved, and the cases where its
    solve failed or was inaccurate."""
    if "above_vertex" not in summary:
        return "–"
    unsolved = summary["above_vertex_unsolved"]
    return f"{summary['above_vertex']}" + (f" (+{unsolved} where vertex mode's solve failed or "
                                           "was inaccurate)" if unsolved else "")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="*", default=list(SIZES))
    parser.add_argument("--cases", type=int, default=200, help="random cases per size (200)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, default=Path("out/bench_entrywise.json"))
    parser.add_argument("--docs", type=Path, default=None,
                        help="write DIR/entrywise.md, the fragment docs/performance.md includes")
    args = parser.parse_args(argv)
    if args.cases < 1 or not args.sizes or min(args.sizes) < 1:
        parser.error("--cases must be at least 1 and every size at least 1")
    start = time.perf_counter()
    sizes = []
    for n in args.sizes:
        size_start = time.perf_counter()
        summary = run_size(n, args.cases, args.seed)
        sizes.append(summary)
        vertex = summary.get("ratio_vertex")
        print(f"n={n:3d}: accepted general {summary['accepted_general']}, entrywise "
              f"{summary['accepted_entrywise']}, vertex {summary.get('accepted_vertex', '-')}; "
              f"lifted {summary['lifted']}; "
              f"below general {summary['below_general']}, above vertex "
              f"{summary.get('above_vertex', '-')}; entrywise/general median "
              f"{_fmt(summary['ratio_general']['median'])}"
              + (f", entrywise/vertex median {_fmt(vertex['median'], 4)}" if vertex else "")
              + f"; median ms {', '.join(f'{k} {v:.1f}' for k, v in summary['median_ms'].items())}"
              f" ({time.perf_counter() - size_start:.0f} s)", flush=True)
    report = dict(seed=args.seed, cases=args.cases, sizes=sizes,
                  blas_threads=BLAS_THREADS["OPENBLAS_NUM_THREADS"])
    args.json.parent.mkdir(parents=True, exist_ok=True)
    from robustlmi.apps.reporting import json_safe

    args.json.write_text(json.dumps(json_safe(report), indent=2))
    print(f"wrote {args.json}")
    failed = sum(s["below_general"] + s.get("above_vertex", 0) + s["true_failures"]
                 + s.get("box_vertex_failures", 0) for s in sizes)
    if args.docs is not None:
        command = "python benchmarks/entrywise.py " + " ".join(
            argv if argv is not None else sys.argv[1:])
        args.docs.mkdir(parents=True, exist_ok=True)
        path = args.docs / "entrywise.md"
        path.write_text(fragment(report, command.strip(), time.perf_counter() - start))
        print(f"wrote {path}")
    if failed:
        print(f"{failed} case(s) break an ordering or a certificate", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
