"""Benchmarks: the policy update users run (``gain_bound=None``) against the SDP backends and
CARE, how often the structured path proves it without a hand-off, vertex mode, the critic, and
a 24-hour glucose day with learning. Prints tables of medians and paired ratios measured in
this run, writes JSON, and with ``--docs DIR`` writes ``DIR/performance.md`` for the docs.
Run with ``make bench`` (never part of the tests: tests do not time anything).

Every update instance is a random plant with ``m = max(1, n // 4)`` inputs, an LQR-like
stabilising gain ``K``, its true value kernel ``P`` and a box ``P_hat ± D`` around it, of one of
two families:

* ``beta``: ``A`` with i.i.d. Gaussian entries of variance ``1/n``, ``D`` shaped like ``|P|``
  plus a floor, scaled so that ``beta = 0.1 λ_min(P)``;
* ``relative``: ``A = -I + (G - G^T)`` with ``G`` as above (a well-conditioned ``P``), and
  ``D = 0.01 |P|``, 1 % of each entry (on the first family's ``P``, condition numbers near
  1,000, such a box is not positive definite and every update is refused before a solve).

Three gain bounds are timed: the **default** (``gain_bound=None``, what every user and study
gets), an **inactive** one (twice the norm of the reduction's optimal gain, so that every
backend solves the same problem with the same optimum), and an **active** one (``0.8 ||K||``,
where the bound cuts the decay rate).

All times are CPU seconds (``time.process_time``), with one BLAS thread per process unless the
environment sets ``OPENBLAS_NUM_THREADS`` (see :data:`BLAS_THREADS`). Contenders
of one instance are run interleaved, in a rotating order, ``--repeats`` times each, SDPs
included; a ratio is the median over repeats of the per-repeat ratio. The model-based floor is
``scipy.linalg.solve_continuous_are`` on the same plant: what an engineer who knew ``A`` would
pay for the LQR gain.
"""

from __future__ import annotations

import os

#: BLAS threads per process, set before numpy loads (an environment value wins). On the
#: 2-core machine two BLAS threads make every small dense call spin on both cores: CPU time
#: then doubles for every contender alike and measures the spinning, not the work.
BLAS_THREADS = {name: os.environ.setdefault(name, "1")
                for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")}

import argparse  # noqa: E402
import gc  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from scipy import linalg  # noqa: E402

from robustlmi import analysis, fit_value_function, robust_policy_update  # noqa: E402
from robustlmi.intervals import worst_case_norm  # noqa: E402
from robustlmi.lmi import PolicyLMI  # noqa: E402
from robustlmi.solvers.structured import solve as structured_solve  # noqa: E402
from robustlmi.update import default_gain_bound  # noqa: E402

SIZES = (2, 4, 8, 16, 32, 64, 128)
#: Sizes of the hand-off census (random plants per size: ``--plants``).
CENSUS_SIZES = (2, 4, 8, 16, 32, 64, 128)
FAMILIES = ("beta", "relative")
MODES = ("general", "frequent")
#: Largest n at which the SDP backends are timed (their cost grows like n^4.6 and n^2.8).
SDP_LIMIT = 16


def make_plant(n: int, rng, family: str = "beta"):
    """A random ``(A, B, K, Q, R, P)`` with ``m = max(1, n // 4)`` and ``K`` stabilising.

    ``family="relative"`` draws ``A = -I + (G - G^T)`` (damped oscillations, ``P`` within a
    factor 1.5 of a multiple of ``I``), so that a box of 1 % of ``|P|`` is positive definite;
    the ``beta`` family's ``A = G`` gives condition numbers near 1,000, for which it is not.
    """
    m = max(1, n // 4)
    while True:
        G = rng.standard_normal((n, n)) / np.sqrt(n)
        A = G if family == "beta" else G - G.T - np.eye(n)
        B = rng.standard_normal((n, m)) / np.sqrt(n)
        try:
            X = linalg.solve_continuous_are(A, B, np.eye(n), np.eye(m))
        except (np.linalg.LinAlgError, ValueError):
            continue
        K = 1.2 * (B.T @ X)
        if analysis.is_stabilizing(A, B, K):
            break
    Q, R = np.eye(n), np.eye(m)
    return dict(A=A, B=B, K=K, Q=Q, R=R, P=analysis.value_kernel(A, B, K, Q, R))


def make_box(plant, family: str, rng):
    """``P_hat`` and ``D`` of the ``family``, with the true ``P`` inside the box."""
    P = plant["P"]
    n = P.shape[0]
    if family == "beta":
        D = np.abs(P) + 0.1 * np.abs(P).max()
        D *= 0.1 * np.linalg.eigvalsh(P)[0] / worst_case_norm(D)
    else:
        D = 0.01 * np.abs(P)
    signs = rng.uniform(-1, 1, (n, n))
    P_hat = P + (np.triu(signs) + np.triu(signs, 1).T) * D
    return dict(plant, P_hat=P_hat, D=D, x=rng.standard_normal(n))


def make_instance(n: int, seed: int, family: str = "beta"):
    """One update problem (the plant and box of ``seed``)."""
    rng = np.random.default_rng(seed)
    return make_box(make_plant(n, rng, family), family, rng)


def _lmi(inst, mode, gain_bound):
    return PolicyLMI(inst["B"], inst["K"], inst["P_hat"], inst["D"], inst["Q"], inst["R"],
                     mode=mode, x=inst["x"], gain_bound=gain_bound)


def inactive_bound(inst, mode):
    """Twice the norm of the reduction's optimal gain, found with ever larger bounds."""
    K_norm = float(np.linalg.norm(inst["K"], 2))
    for factor in (10.0, 100.0, 1e4, 1e8):
        lmi = _lmi(inst, mode, factor * K_norm)
        outcome = structured_solve(lmi)
        if outcome.z is not None:
            return 2.0 * float(np.linalg.norm(lmi.unpack(outcome.z)[0], 2))
    return None


def cpu_time(func):
    """CPU seconds of one call, as :mod:`timeit` measures: the garbage of earlier calls (the
    SDP backends leave much) is collected first, and the collector is off during the call."""
    gc.collect()
    gc.disable()
    try:
        start = time.process_time()
        result = func()
        return time.process_time() - start, result
    finally:
        gc.enable()


# ---------------------------------------------------------------------------- hand-off census
def census(sizes, plants: int, families=FAMILIES, modes=MODES):
    """How the default call is answered over ``plants`` random plants per size.

    The structured backend is called directly on the problem the default call builds (its
    hand-offs are counted, not run: an SDP at ``n = 128`` takes many minutes). Each proved
    call is timed (the fastest of three) to give its cost relative to the median cost of
    the calls where Newton converged at once (``member`` ``K*`` or ``ridge`` with few
    evaluations).
    """
    rows = []
    for n in sizes:
        for index in range(plants):
            for family in families:
                inst = make_instance(n, 10_000 * n + index, family)
                bound = default_gain_bound(inst["K"], inst["P_hat"], inst["B"], inst["R"])
                for mode in modes:
                    lmi = _lmi(inst, mode, bound)
                    seconds, outcome = min((cpu_time(lambda lmi=lmi: structured_solve(lmi))
                                            for _ in range(3)), key=lambda pair: pair[0])
                    rows.append(dict(n=n, plant=index, family=family, mode=mode,
                                     status=outcome.status, member=outcome.info.get("member"),
                                     reason=outcome.info.get("reason", ""),
                                     evaluations=outcome.info.get("evaluations"),
                                     seconds=seconds))
        for family in families:
            for mode in modes:
                print("census " + _census_line(_census_cell(rows, n, family, mode)), flush=True)
    return rows


def _census_cell(rows, n, family, mode):
    cell = [r for r in rows if (r["n"], r["family"], r["mode"]) == (n, family, mode)]
    proved = [r for r in cell if r["status"] == "optimal"]
    typical = statistics.median(r["evaluations"] for r in proved) if proved else float("nan")
    base = statistics.median(r["seconds"] for r in proved) if proved else float("nan")
    members = {name: sum(r["member"] == name for r in proved) for name in ("K*", "ridge",
                                                                          "capped")}
    return dict(n=n, family=family, mode=mode, calls=len(cell), proved=len(proved),
                share=len(proved) / len(cell) if cell else float("nan"), members=members,
                median_ms=1e3 * base, worst_time_ratio=max(r["seconds"] for r in proved) / base
                if proved else float("nan"),
                median_evaluations=typical,
                worst_evaluation_ratio=max(r["evaluations"] for r in proved) / typical
                if proved else float("nan"),
                reasons=sorted({r["reason"].split(":")[0] for r in cell if r["reason"]}))


def _census_line(cell):
    members = ", ".join(f"{k} {v}" for k, v in cell["members"].items() if v)
    return (f"n={cell['n']:4d} {cell['family']:8s} {cell['mode']:8s}: proved {cell['proved']}"
            f"/{cell['calls']} ({100 * cell['share']:.0f} %; {members}), median "
            f"{cell['median_ms']:.2f} ms, worst {cell['worst_time_ratio']:.1f}x the median "
            f"time and {cell['worst_evaluation_ratio']:.1f}x the median evaluations")


# ------------------------------------------------------------------------- paired timing
def contenders(inst, mode, n, inactive):
    """``name -> callable`` for one instance: the three bounds, the SDPs on the default call,
    and CARE."""
    args = (inst["B"], inst["K"], inst["P_hat"], inst["D"], inst["Q"], inst["R"])

    def update(**kwargs):
        return lambda: robust_policy_update(*args, mode=mode, x=inst["x"], **kwargs)

    calls = {"default": update()}
    if inactive is not None:
        calls["inactive"] = update(gain_bound=inactive)
    if n <= SDP_LIMIT:
        calls["active"] = update(gain_bound=0.8 * float(np.linalg.norm(inst["K"], 2)))
        calls["clarabel"] = update(solver="clarabel")
        calls["picos"] = update(solver="picos")
    calls["CARE"] = lambda: linalg.solve_continuous_are(
        inst["A"], inst["B"], inst["Q"], inst["R"])
    return calls


def _rate(result):
    if not hasattr(result, "success"):
        return None
    return result.decay_rate if result.success else result.solver_decay_rate


def paired(sizes, repeats: int, families=FAMILIES, modes=MODES):
    """Interleaved, paired CPU times of every contender on one instance per size and family."""
    rows = []
    for n in sizes:
        for family in families:
            inst = make_instance(n, seed=n, family=family)
            for mode in modes:
                calls = contenders(inst, mode, n, inactive_bound(inst, mode))
                names = list(calls)
                times = {name: [] for name in names}
                results = {}
                for repeat in range(repeats):
                    shift = repeat % len(names)
                    for name in names[shift:] + names[:shift]:  # rotating order
                        seconds, results[name] = cpu_time(calls[name])
                        times[name].append(seconds)
                row = dict(n=n, m=inst["B"].shape[1], family=family, mode=mode,
                           repeats=repeats)
                for name in names:
                    row[f"{name}_ms"] = 1e3 * statistics.median(times[name])
                    row[f"{name}_over_default"] = statistics.median(
                        t / d for t, d in zip(times[name], times["default"], strict=True))
                    if name != "CARE":
                        row[f"{name}_solver"] = results[name].solver
                        row[f"{name}_status"] = str(results[name].status)
                        row[f"{name}_alpha"] = _rate(results[name])
                default_alpha = row["default_alpha"]
                for name in ("picos", "clarabel"):
                    if f"{name}_alpha" in row:
                        reference = row[f"{name}_alpha"]
                        row[f"{name}_alpha_rel_diff"] = (abs(reference - default_alpha)
                                                         / max(abs(reference), 1e-300))
                rows.append(row)
                print(_paired_line(row), flush=True)
    return rows


def _paired_line(row):
    parts = [f"n={row['n']:4d} {row['family']:8s} {row['mode']:8s} default "
             f"{row['default_ms']:9.2f} ms ({row['default_solver']}, {row['default_status']})"]
    for name in ("inactive", "active", "clarabel", "picos", "CARE"):
        if f"{name}_ms" in row:
            parts.append(f"{name} {row[f'{name}_over_default']:.3g}x")
    return ", ".join(parts)


# ------------------------------------------------------------------------- other benches
def bench_vertex(repeats, sizes=(2, 3, 4)):
    """Vertex mode against general mode on the same instances (``2^(n(n+1)/2)`` vertices)."""
    rows = []
    print("\nvertex mode (exact on the box) against general mode, same instance and bound:")
    for n in sizes:
        inst = make_instance(n, seed=100 + n)
        bound = 2.0 * np.linalg.norm(inst["K"], 2)
        times, results = {"general": [], "vertex": []}, {}
        for _ in range(repeats):
            for mode in ("general", "vertex"):
                seconds, results[mode] = cpu_time(
                    lambda mode=mode, inst=inst, bound=bound: robust_policy_update(
                        inst["B"], inst["K"], inst["P_hat"], inst["D"], inst["Q"], inst["R"],
                        mode=mode, gain_bound=bound))
                times[mode].append(seconds)
        general, vertex = (statistics.median(times[k]) for k in ("general", "vertex"))
        rows.append(dict(n=n, vertices=2 ** (n * (n + 1) // 2), general_ms=1e3 * general,
                         vertex_ms=1e3 * vertex, time_ratio=vertex / general,
                         general_alpha=_rate(results["general"]),
                         vertex_alpha=_rate(results["vertex"]),
                         alpha_ratio=_rate(results["vertex"]) / _rate(results["general"])))
        print(f"  n={n} ({rows[-1]['vertices']:4d} vertices): general {1e3 * general:7.2f} ms, "
              f"vertex {1e3 * vertex:7.2f} ms ({vertex / general:5.1f}x the time); alpha ratio "
              f"{rows[-1]['alpha_ratio']:.2f}", flush=True)
    return rows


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
        seconds = statistics.median(
            cpu_time(lambda x0=x0, x1=x1, cost=cost: fit_value_function(x0, x1, cost))[0]
            for _ in range(repeats))
        rows.append(dict(n=n, N=N, ms=1e3 * seconds))
        print(f"critic n={n} N={N:7d} {seconds * 1e3:9.3f} ms", flush=True)
    return rows


def bench_glucose(repeats):
    """CPU time of a 24-hour meal day with learning, case 3, robust RL (after one warm-up)."""
    from robustlmi.apps.glucose_study import simulate

    simulate("meals", case=3, controller="robust", seed=0)  # imports and caches
    seconds = statistics.median(
        cpu_time(lambda: simulate("meals", case=3, controller="robust", seed=0))[0]
        for _ in range(repeats))
    print(f"glucose 24 h meal day, robust RL with learning: {seconds:.2f} s CPU", flush=True)
    return dict(scenario="meals", hours=24, case=3, controller="robust", seconds=seconds)


# ---------------------------------------------------------------------------- docs fragment
def _fmt(value, digits=3):
    from robustlmi.apps.reporting import format_cell

    return format_cell(value, digits)


def fragment(report, command: str, wall_time: float) -> str:
    """The Markdown of ``docs/results/performance.md``."""
    from robustlmi.apps.reporting import results_fragment_header

    lines = [results_fragment_header(command, seeds=0, wall_time_s=wall_time,
                                     packages=("numpy", "scipy", "clarabel", "picos", "cvxopt"),
                                     setting=f"{report['repeats']} paired repeats per "
                                     f"contender; {report['plants']} random plants per size in "
                                     "the census; CPU time with "
                                     f"OPENBLAS_NUM_THREADS={report['blas_threads']}"),
             "**How the default call is answered** (`gain_bound=None`; proved = answered on the "
             "structured path with its duality-gap proof, no hand-off):", "",
             "| n | box | mode | proved | `K*` / other member / capped | median (ms) | worst "
             "/ median time | worst / median evaluations |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for cell in report["census_summary"]:
        members = cell["members"]
        lines.append(
            f"| {cell['n']} | {cell['family']} | {cell['mode']} | {cell['proved']} of "
            f"{cell['calls']} ({100 * cell['share']:.0f} %) | {members['K*']} / "
            f"{members['ridge']} / {members['capped']} | {_fmt(cell['median_ms'])} | "
            f"{_fmt(cell['worst_time_ratio'], 2)} | {_fmt(cell['worst_evaluation_ratio'], 2)} |")
    lines += ["", "**Paired CPU times on one instance per size** (ratios are medians of "
              "per-repeat ratios to the default call of the same repeat):", "",
              "| n | box | mode | default (ms) | ran as | inactive bound | active bound | "
              "Clarabel | PICOS + CVXOPT | CARE | alpha vs PICOS (rel.) |",
              "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for row in report["paired"]:
        cells = [_fmt(row.get(f"{name}_over_default")) + "×" if f"{name}_ms" in row else "–"
                 for name in ("inactive", "active", "clarabel", "picos", "CARE")]
        lines.append(f"| {row['n']} | {row['family']} | {row['mode']} | "
                     f"{_fmt(row['default_ms'])} | `{row['default_solver']}` | "
                     + " | ".join(cells) + f" | {_fmt(row.get('picos_alpha_rel_diff'), 2)} |")
    summary = report["summary"]
    lines += ["", "**Targets**:", ""]
    for text in summary["sentences"]:
        lines.append(f"* {text}")
    vertex = report.get("vertex") or []
    if vertex:
        lines += ["", "**Vertex mode** against general mode (same instance, gain bound "
                  "`2 ||K||`):", "", "| n | vertices | general (ms) | vertex (ms) | time ratio "
                  "| alpha ratio |", "| --- | --- | --- | --- | --- | --- |"]
        for row in vertex:
            lines.append(f"| {row['n']} | {row['vertices']} | {_fmt(row['general_ms'])} | "
                         f"{_fmt(row['vertex_ms'])} | {_fmt(row['time_ratio'])} | "
                         f"{_fmt(row['alpha_ratio'])} |")
    critic = report.get("critic") or []
    if critic:
        lines += ["", "**Critic** (`n = 4`, default estimator): " + ", ".join(
            f"{_fmt(row['ms'])} ms at N = {row['N']:,}" for row in critic) + "."]
    glucose = report.get("glucose")
    if glucose:
        lines += ["", f"**Glucose**: a 24-hour meal day with learning (case 3, robust RL) "
                  f"takes {glucose['seconds']:.2f} s CPU."]
    return "\n".join(lines) + "\n"


def summarise(census_rows, paired_rows, sizes):
    """The census cells and the target sentences."""
    cells = [_census_cell(census_rows, n, family, mode)
             for n in sorted({r["n"] for r in census_rows}) for family in FAMILIES
             for mode in MODES if any(r["n"] == n and r["family"] == family
                                      and r["mode"] == mode for r in census_rows)]
    sentences = []
    large = [c for c in cells if c["n"] >= 8]
    if large:
        calls = sum(c["calls"] for c in large)
        proved = sum(c["proved"] for c in large)
        sentences.append(f"Default bound, n = 8 … {max(c['n'] for c in large)}, both modes "
                         f"and both boxes: {proved} of {calls} calls "
                         f"({100 * proved / calls:.1f} %) proved on the structured path "
                         "without a hand-off (target ≥ 95 %).")
    small = [c for c in cells if c["n"] <= 8 and c["proved"]]
    if small:
        worst = max(c["worst_time_ratio"] for c in small)
        worst_eval = max(c["worst_evaluation_ratio"] for c in small)
        sentences.append(f"n ≤ 8: the slowest proved call took {worst:.1f}× the median call "
                         f"of its size, mode and box ({worst_eval:.1f}× its evaluations; "
                         "target ≤ 5×).")
    for row in paired_rows:
        if row["n"] == 16 and row["mode"] == "general" and "picos_ms" in row:
            sentences.append(
                f"n = 16, general, {row['family']} box, default call: "
                f"{row['picos_over_default']:.0f}× faster than PICOS + CVXOPT on the same "
                f"call, alpha equal to {row['picos_alpha_rel_diff']:.1e} relative (target "
                "≥ 100×, 1e-6).")
    top = max(sizes)
    for row in paired_rows:
        if row["n"] == top and row["mode"] == "general":
            sentences.append(f"n = {top}, general, {row['family']} box, default call: "
                             f"{1 / row['CARE_over_default']:.2f}× the CPU time of "
                             "`solve_continuous_are` on the same plant (target ≤ 2×).")
    return cells, sentences


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="*", default=list(SIZES))
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--plants", type=int, default=40,
                        help="random plants per size in the hand-off census (default 40)")
    parser.add_argument("--json", type=Path, default=Path("out/bench.json"))
    parser.add_argument("--docs", type=Path, default=None,
                        help="write DIR/performance.md, the fragment docs/performance.md "
                        "includes")
    parser.add_argument("--quick", action="store_true",
                        help="sizes up to 16, 5 plants, 3 repeats (a smoke run)")
    args = parser.parse_args(argv)
    for name in ("repeats", "plants"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be at least 1")
    if args.quick:
        args.sizes = [s for s in args.sizes if s <= 16]
        args.repeats, args.plants = min(args.repeats, 3), min(args.plants, 5)
    start = time.perf_counter()
    print(f"python {sys.version.split()[0]}, numpy {np.__version__}, BLAS threads "
          f"{BLAS_THREADS['OPENBLAS_NUM_THREADS']}", flush=True)
    census_rows = census([n for n in CENSUS_SIZES if n in args.sizes], args.plants)
    print()
    paired_rows = paired(args.sizes, args.repeats)
    cells, sentences = summarise(census_rows, paired_rows, args.sizes)
    print("\n" + "\n".join(sentences))
    vertex = bench_vertex(args.repeats)
    critic = bench_critic([100, 1_000, 10_000, 100_000], args.repeats)
    glucose = bench_glucose(max(3, args.repeats // 2))
    report = dict(repeats=args.repeats, plants=args.plants,
                  blas_threads=BLAS_THREADS["OPENBLAS_NUM_THREADS"], census=census_rows,
                  census_summary=cells, paired=paired_rows,
                  summary=dict(sentences=sentences), vertex=vertex, critic=critic,
                  glucose=glucose)
    args.json.parent.mkdir(parents=True, exist_ok=True)
    from robustlmi.apps.reporting import json_safe

    args.json.write_text(json.dumps(json_safe(report), indent=2))
    print(f"\nwrote {args.json}")
    if args.docs is not None:
        command = "python benchmarks/bench.py " + " ".join(argv if argv is not None
                                                          else sys.argv[1:])
        args.docs.mkdir(parents=True, exist_ok=True)
        path = args.docs / "performance.md"
        path.write_text(fragment(report, command.strip(), time.perf_counter() - start))
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
