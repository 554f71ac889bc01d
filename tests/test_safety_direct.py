"""The safety study's direct-design dimension: the exact integrals of its environment, the
direct certificate check on the true plant, and the study's per-method report."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import integrate, linalg

from robustlmi.apps.safety_study import (
    ExactLinearEnvironment,
    direct_certificate_violation,
    exponential_integral,
    main,
    make_run,
    safety_study,
)
from robustlmi.exceptions import InvalidInputError
from robustlmi.identification import data_equation

from .test_study import TINY, _without_timing


# ---------------------------------------------------------------------- exact integrals
@pytest.mark.parametrize("h", [0.05, 1.0, 40.0])
def test_exponential_integral_matches_quadrature(h):
    """``∫_0^h e^{F s} ds`` against adaptive quadrature of ``expm``, on a short horizon (one
    block exponential) and long ones (scaled and doubled)."""
    F = np.array([[-0.5, 1.0, 0.0], [-1.0, -0.5, 0.3], [0.2, 0.0, -1.5]])
    transition, S = exponential_integral(F, h)
    reference, _ = integrate.quad_vec(lambda s: linalg.expm(F * s), 0.0, h, epsabs=1e-14,
                                      epsrel=1e-12)
    assert np.allclose(transition, linalg.expm(F * h), rtol=1e-10, atol=1e-13)
    assert np.allclose(S, reference, rtol=1e-9, atol=1e-12)
    # closed form for an invertible F: S = F^{-1} (e^{F h} - I)
    assert np.allclose(S, np.linalg.solve(F, linalg.expm(F * h) - np.eye(3)), rtol=1e-9,
                       atol=1e-12)


def test_exponential_integral_rejects_bad_input():
    with pytest.raises(InvalidInputError, match="h must be"):
        exponential_integral(np.eye(2), -1.0)
    with pytest.raises(Exception, match="F"):
        exponential_integral(np.ones((2, 3)), 1.0)


def _ode_reference(A, B, K, x0, T, n_intervals, substeps, process_noise, measurement_noise,
                   seed):
    """The environment's data recomputed by solve_ivp at tight tolerance, with the same random
    draws in the same order (measurement of x0, then per interval the process noise of each
    sub-step and the measurement of the end state)."""
    rng = np.random.default_rng(seed)
    n = A.shape[0]
    measured = x0 + measurement_noise * rng.standard_normal(n)
    x, rows = np.array(x0, float), []
    h = T / substeps
    for _ in range(n_intervals):
        start, total = measured, np.zeros(n + K.shape[0])
        for _ in range(substeps):
            w = process_noise * rng.standard_normal(n)

            def rhs(t, z, w=w):
                state = z[:n]
                u = -K @ state
                return np.concatenate([A @ state + B @ u + w, state, u])

            sol = integrate.solve_ivp(rhs, (0.0, h), np.concatenate([x, total]),
                                      method="DOP853", rtol=1e-12, atol=1e-14)
            x, total = sol.y[:n, -1], sol.y[n:, -1]
        measured = x + measurement_noise * rng.standard_normal(n)
        rows.append((start, measured, total[:n], total[n:]))
    return [np.array(c) for c in zip(*rows, strict=True)]


@pytest.mark.parametrize("noise", [(0.0, 0.0), (0.3, 0.05)])
def test_environment_records_the_exact_state_and_input_integrals(noise):
    """x_integral and the applied input's integral T u_applied against an independent ODE
    integration of the augmented system (the same noise draws), with and without noise."""
    A = np.array([[0.0, 1.0], [1.0, -1.0]])
    B = np.array([[0.0], [1.0]])
    K = np.array([[3.0, 2.0]])
    process, measurement = noise
    env = ExactLinearEnvironment(A, B, [1.0, -0.5], process_noise=process,
                                 measurement_noise=measurement, rng=3, substeps=4)
    data = env.run(K, 5, 0.3, np.eye(2), np.eye(1))
    starts, ends, x_int, u_int = _ode_reference(A, B, K, np.array([1.0, -0.5]), 0.3, 5, 4,
                                                process, measurement, 3)
    assert np.allclose(data.x_start, starts, rtol=1e-9, atol=1e-12)
    assert np.allclose(data.x_end, ends, rtol=1e-9, atol=1e-12)
    assert np.allclose(data.x_integral, x_int, rtol=1e-9, atol=1e-12)
    assert np.allclose(data.u_applied * data.T, u_int, rtol=1e-9, atol=1e-12)
    assert np.all(np.abs(x_int) > 1e-3)  # the comparison is not between zeros


def test_noise_free_data_satisfy_the_data_equation_to_rounding():
    """x_end - x_start - B ∫u = A ∫x holds exactly for noise-free data (a fast loop too)."""
    A = 30.0 * np.array([[0.0, 1.0], [-2.0, -3.0]])
    B = np.array([[0.0], [1.0]])
    K = np.array([[0.5, 0.1]])
    data = ExactLinearEnvironment(A, B, [1.0, 0.0]).run(K, 4, 0.05, np.eye(2), np.eye(1))
    Y, Z = data_equation(data, B)
    assert np.allclose(Y, Z @ A.T, rtol=1e-10, atol=1e-12 * np.abs(Y).max())


# ---------------------------------------------------------------------- the certificate check
def test_direct_certificate_violation_is_sharp():
    """The violation changes sign exactly at the largest rate the kernel certifies on the true
    plant, ``-lambda_max(P A_c + A_c^T P, P)`` (generalised eigenvalue)."""
    A = np.array([[0.0, 1.0], [1.0, -1.0]])
    B = np.array([[0.0], [1.0]])
    K = np.array([[3.0, 2.0]])
    P = np.array([[2.0, 0.3], [0.3, 1.0]])
    closed = A - B @ K
    best = -float(linalg.eigh(P @ closed + closed.T @ P, P, eigvals_only=True)[-1])
    assert abs(direct_certificate_violation(A, B, K, P, best)) < 1e-12
    assert direct_certificate_violation(A, B, K, P, best + 1e-3) > 1e-6
    assert direct_certificate_violation(A, B, K, P, best - 1e-3) < -1e-6
    # congruence: the same sign as (A - B K) X + X (A - B K)^T + alpha X with X = P^{-1}
    X = np.linalg.inv(P)
    for alpha in (best - 0.1, best + 0.1):
        lhs = closed @ X + X @ closed.T + alpha * X
        assert (np.linalg.eigvalsh(lhs)[-1] > 0) == (
            direct_certificate_violation(A, B, K, P, alpha) > 0)
    with pytest.raises(InvalidInputError, match="P must be"):
        direct_certificate_violation(A, B, K, -P, 0.1)


# ---------------------------------------------------------------------- the study
@pytest.fixture(scope="module")
def direct_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("direct")
    return safety_study(8, seed=1, n_jobs=1, modes=("direct",), out=out, **TINY), out


def test_direct_study_reports_the_method_and_keeps_every_covered_certificate(direct_study):
    """The direct certificate is proved for every A in the identified ball, so no accepted
    update fails on the true plant when the ball covered the true A. The study must exercise
    it (covered, accepted updates), not pass vacuously."""
    report, out = direct_study
    direct = report["direct"]
    assert direct["attempted"] == report["updates_attempted"] == 16
    assert direct["certificate_checked_covered"] >= 1
    assert direct["certificate_failures_covered"] == 0
    assert direct["destabilizing_covered"] == 0
    runs = json.loads((out / "runs.json").read_text())
    covered = [u for r in runs for u in r["updates"] if u["accepted"] and u["covered"]]
    assert covered and all(u["violation"] <= report["certificate_tol"] for u in covered)
    assert all(r["design"]["mode"] == "direct" and r["design"]["box"] == "ball" for r in runs)
    # no robust run: the robust keys count nothing
    assert report["robust_accepted_updates"] + report["robust_rejected_updates"] == 0
    (row,) = report["by_method"]
    assert (row["method"], row["set"], row["runs"]) == ("direct", "ball", 8)
    judged = [u for r in runs for u in r["updates"] if u["covered"] is not None]
    assert row["coverage"]["box_rate"] == pytest.approx(np.mean([u["covered"] for u in judged]))
    assert row["coverage"]["nominal_box"] == report["confidence"]
    assert row["cost"]["final"]["count"] + row["cost"]["runs_final_unstable"] == 8


def test_direct_study_is_reproducible_and_does_not_depend_on_jobs(direct_study):
    report, _ = direct_study
    again = safety_study(8, seed=1, n_jobs=1, modes=("direct",), **TINY)
    assert json.dumps(_without_timing(again)) == json.dumps(_without_timing(report))
    serial = safety_study(4, seed=6, n_jobs=1, modes=("general", "direct"), **TINY)
    parallel = safety_study(4, seed=6, n_jobs=2, modes=("general", "direct"), **TINY)
    assert json.dumps(_without_timing(parallel)) == json.dumps(_without_timing(serial))


def test_the_direct_design_is_a_level_of_the_mode_factor():
    """With modes (general, frequent, direct) a block has (2 * 2 + 1) * 4 * 2 = 40 cells: the
    direct design once per case and budget, every (method, set) cell equally often; without
    it the design is the one before (the robust runs do not change)."""
    modes = ("general", "frequent", "direct")
    cells = [(s.mode, s.box) for s in (make_run(i, modes=modes, states=(2, 2))
                                       for i in range(40))]
    counts = {cell: cells.count(cell) for cell in set(cells)}
    assert counts == {("general", "per_coefficient"): 8, ("frequent", "per_coefficient"): 8,
                      ("general", "joint"): 8, ("frequent", "joint"): 8, ("direct", "ball"): 8}
    assert cells[:5] == [("general", "per_coefficient"), ("frequent", "per_coefficient"),
                         ("direct", "ball"), ("general", "joint"), ("frequent", "joint")]
    plain = [make_run(i, states=(2, 2)) for i in range(32)]
    assert [(s.mode, s.box, s.noise_case, s.budget) for s in plain[:4]] == [
        ("general", "per_coefficient", 1, 3.0), ("frequent", "per_coefficient", 1, 3.0),
        ("general", "joint", 1, 3.0), ("frequent", "joint", 1, 3.0)]


def test_cli_runs_the_direct_design_and_writes_its_fragment(tmp_path):
    status = main(["--runs", "6", "--jobs", "1", "--out", str(tmp_path / "run"),
                   "--iterations", "1", "--no-progress", "--max-states", "3",
                   "--modes", "general", "direct", "--docs", str(tmp_path / "docs")])
    assert status == 0
    text = (tmp_path / "docs" / "safety-default-95-direct.md").read_text()
    assert text.startswith("<!-- written by: python -m robustlmi.apps.safety_study")
    assert "and the direct design" in text
    assert "| direct | ball of `A` | 2 |" in text
    assert "| general | per-coefficient box of `P` | 2 |" in text  # 6 runs, 3 cells per case
    assert "| 2 | direct | ball of `A` | 1 / 1 |" in text  # the row of noise case 2
    report = json.loads((tmp_path / "run" / "report.json").read_text())
    assert [row["method"] for row in report["by_method"]] == ["general", "general", "direct"]
    with pytest.raises(InvalidInputError, match="modes must be among"):
        safety_study(1, modes=("oracle",), progress=False)


# ---------------------------------------------------------------------- coverage of the set
def test_identification_coverage_study_rows_and_fragment(tmp_path):
    """Every configuration and quantile has a row; the ball contains the box, so it covers
    whenever the box does (per data set, hence in every row); the same seeds give the same
    rows whatever the number of seeds before them; the fragment has the generated header."""
    from robustlmi.apps import identification_coverage as study

    report = study.coverage_study(3, progress=False)
    rows = report["rows"]
    assert len(rows) == len(study.CONFIGURATIONS) * len(study.QUANTILES)
    assert all(row["ball_coverage"] >= row["box_coverage"] for row in rows)
    for c in range(len(study.CONFIGURATIONS)):
        for i in range(3):
            cell = study.coverage_of_seed(i, c)
            for q in study.QUANTILES:
                assert not (cell[q]["box"] and not cell[q]["ball"])
            # the t quantile exceeds the normal one, so its set is larger
            assert cell["t"]["rho"] > cell["normal"]["rho"]
    assert study.coverage_of_seed(2, 1) == study.coverage_of_seed(2, 1)
    assert study.main(["--seeds", "2", "--no-progress", "--docs", str(tmp_path)]) == 0
    text = (tmp_path / "identification-coverage.md").read_text()
    assert text.startswith("<!-- written by: python -m robustlmi.apps.identification_coverage")
    assert text.count("| normal |") == len(study.CONFIGURATIONS)
    with pytest.raises(InvalidInputError, match="seeds must be"):
        study.coverage_study(0, progress=False)


def test_a_clarabel_panic_in_the_direct_design_is_a_refusal_not_a_crash(monkeypatch):
    """Clarabel can panic inside a solve (seen in the safety study: "Eigval error" in its PSD
    cone step); pyo3 raises that as PanicException, a BaseException that ``learn`` would not
    catch. The direct design treats the solve as giving no point: refused at its first
    solve, and a panic in the bisection only lowers the rate (the result is still verified)."""
    import clarabel

    from robustlmi import direct_policy_update
    from robustlmi.identification import StateMatrixEstimate

    PanicException = type("PanicException", (BaseException,), {})
    original = clarabel.DefaultSolver
    calls = {"n": 0, "panic_from": 0}

    class Panicking:
        def __init__(self, *args):
            self._inner = original(*args)

        def solve(self):
            calls["n"] += 1
            if calls["n"] > calls["panic_from"]:
                raise PanicException("Eigval error: Eigen(1)")
            return self._inner.solve()

    monkeypatch.setattr(clarabel, "DefaultSolver", Panicking)
    A_hat = np.array([[0.0, 1.0], [1.0, -1.0]])
    est = StateMatrixEstimate(A_hat, np.full((2, 2), 0.05), 0.1, np.zeros((4, 4)))
    args = (np.array([[0.0], [1.0]]), est, np.eye(2), np.eye(1))
    refused = direct_policy_update(*args, K=[[3.0, 2.0]])
    assert not refused.success and str(refused.status) == "solver_failed"
    assert "SolverPanic" in refused.message
    calls.update(n=0, panic_from=3)  # the first three solves succeed, the rest panic
    lowered = direct_policy_update(*args, K=[[3.0, 2.0]])
    monkeypatch.setattr(clarabel, "DefaultSolver", original)
    full = direct_policy_update(*args, K=[[3.0, 2.0]])
    assert lowered.success and full.success
    assert 0 < lowered.decay_rate < full.decay_rate
    with pytest.raises(KeyboardInterrupt):
        monkeypatch.setattr(clarabel, "DefaultSolver", type("Interrupted", (), {
            "__init__": lambda self, *a: None,
            "solve": lambda self: (_ for _ in ()).throw(KeyboardInterrupt())}))
        direct_policy_update(*args, K=[[3.0, 2.0]])
