"""The Monte Carlo safety study: report contract, reproducibility, the zero-failure invariant,
and the exactness of the pieces it judges with (orthant maximum, certificate check,
environment)."""

from __future__ import annotations

import json

import control
import numpy as np
import pytest
from scipy import linalg

from robustlmi import analysis
from robustlmi.apps.safety_study import (
    GLUCOSE_NOISE_CASES,
    REQUIRED_KEYS,
    ExactLinearEnvironment,
    certificate_violation,
    make_run,
    noise_levels,
    orthant_max_rayleigh,
    run_one,
    safety_study,
)
from robustlmi.exceptions import InvalidInputError
from robustlmi.simulate import PlantEnvironment

TINY = dict(states=(2, 3), n_iterations=2, progress=False)


def _without_timing(report):
    return {k: v for k, v in report.items() if k not in ("timing", "settings")}


@pytest.fixture(scope="module")
def tiny_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    return safety_study(6, seed=11, n_jobs=1, out=out, plot=True, **TINY), out


def test_tiny_study_report_has_the_contract_keys_and_files(tiny_study):
    report, out = tiny_study
    assert set(REQUIRED_KEYS) <= set(report)
    assert report["runs"] == 6
    on_disk = json.loads((out / "report.json").read_text())
    assert _without_timing(on_disk) == json.loads(json.dumps(_without_timing(report)))
    assert (out / "summary.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    runs = json.loads((out / "runs.json").read_text())
    assert [r["design"]["index"] for r in runs] == list(range(6))


def test_tiny_study_counts_are_consistent(tiny_study):
    report, out = tiny_study
    runs = json.loads((out / "runs.json").read_text())
    attempts = sum(len(r["updates"]) for r in runs)
    assert report["updates_attempted"] == attempts
    assert report["robust_accepted_updates"] + report["robust_rejected_updates"] == attempts
    assert sum(report["robust_rejected_by_reason"].values()) == report["robust_rejected_updates"]
    by_mode = report["by_mode"]
    assert (by_mode["general"]["accepted"] + by_mode["frequent"]["accepted"]
            == report["robust_accepted_updates"])
    accepted = [u for r in runs for u in r["updates"] if u["accepted"]]
    assert report["robust_destabilizing_updates"] == sum(not u["true_stable"] for u in accepted)
    judged = [u for r in runs for u in r["updates"] if u["covered"] is not None]
    assert report["box_coverage"] == pytest.approx(np.mean([u["covered"] for u in judged]))
    # the crossed design: runs 0..5 take the first six combinations, mode alternates fastest
    assert [r["design"]["mode"] for r in runs] == ["general", "frequent"] * 3


def test_zero_certificate_failures_when_the_box_covers(tiny_study):
    """Theorems 1-2: with the true P in the box, an accepted certificate holds on the true
    plant. The study must exercise it (some accepted, covered updates), not pass vacuously."""
    report, out = tiny_study
    assert report["robust_certificate_checked_covered"] >= 1
    assert report["robust_certificate_failures_covered"] == 0
    runs = json.loads((out / "runs.json").read_text())
    covered = [u for r in runs for u in r["updates"]
               if u["accepted"] and u["covered"] and u["violation"] is not None]
    assert covered and all(u["violation"] <= report["certificate_tol"] for u in covered)


def test_study_is_reproducible_with_the_same_seed(tiny_study):
    report, _ = tiny_study
    again = safety_study(6, seed=11, n_jobs=1, **TINY)
    assert _without_timing(again) == _without_timing(report)
    other = safety_study(6, seed=12, n_jobs=1, **TINY)
    assert _without_timing(other) != _without_timing(report)


def test_a_run_does_not_depend_on_the_runs_around_it(tiny_study):
    """Run i is seeded by (seed, i) alone: computed on its own it gives what the study gave."""
    _, out = tiny_study
    in_study = json.loads((out / "runs.json").read_text())[4]
    alone = run_one(make_run(4, seed=11, states=(2, 3)), n_iterations=2)
    assert alone["design"] == in_study["design"]
    assert json.loads(json.dumps(alone["updates"])) == in_study["updates"]


def test_parallel_study_matches_serial():
    serial = safety_study(4, seed=5, n_jobs=1, **TINY)
    parallel = safety_study(4, seed=5, n_jobs=2, **TINY)
    assert _without_timing(parallel) == _without_timing(serial)


def test_cli_writes_report(tmp_path):
    from robustlmi.apps.safety_study import main

    status = main(["--runs", "2", "--jobs", "1", "--out", str(tmp_path), "--iterations", "1",
                   "--no-progress", "--seed", "3"])
    assert status == 0
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["runs"] == 2 and set(REQUIRED_KEYS) <= set(report)
    assert not (tmp_path / "summary.png").exists()  # a figure only when asked for (--plot)


def test_vertex_mode_study_keeps_every_covered_certificate(tmp_path):
    """Vertex mode crossed with general mode (n <= 3): accepted vertex-mode certificates hold
    on the true plant whenever the box covers the true P, and the CLI reports the mode."""
    from robustlmi.apps.safety_study import main

    report = safety_study(12, seed=4, n_jobs=1, modes=("general", "vertex"), **TINY)
    vertex = report["by_mode"]["vertex"]
    assert vertex["accepted"] >= 1 and vertex["destabilizing"] == 0
    assert report["robust_certificate_checked_covered"] >= 1
    assert report["robust_certificate_failures_covered"] == 0
    status = main(["--runs", "2", "--jobs", "1", "--out", str(tmp_path), "--iterations", "1",
                   "--no-progress", "--modes", "vertex", "--max-states", "3"])
    assert status == 0
    saved = json.loads((tmp_path / "report.json").read_text())
    assert "vertex" in saved["by_mode"]


def test_the_paper_critic_and_the_docs_fragment(tmp_path):
    """Both critics run the same design on the same runs; the paper's box is narrower (its
    radius has no jackknife, Bonferroni or floor); the CLI writes the docs fragment with a
    row per noise case and box kind, and a failure rate against the allowed one."""
    from robustlmi.apps.safety_study import main

    default = safety_study(8, seed=2, n_jobs=1, **TINY)
    paper = safety_study(8, seed=2, n_jobs=1, critic="paper", **TINY)
    assert default["updates_attempted"] == paper["updates_attempted"]
    radius = {name: report["by_noise_case"]["2"]["robust_by_box"]["joint"][
        "median_relative_radius"] for name, report in (("default", default), ("paper", paper))}
    assert radius["paper"] < radius["default"]
    assert default["allowed_failure_rate"] == pytest.approx(0.05)
    status = main(["--runs", "16", "--jobs", "1", "--out", str(tmp_path / "run"),
                   "--iterations", "1", "--no-progress", "--max-states", "3",
                   "--confidence", "0.9", "--docs", str(tmp_path / "docs")])
    assert status == 0
    text = (tmp_path / "docs" / "safety-default-90.md").read_text()
    assert text.startswith("<!-- written by: python -m robustlmi.apps.safety_study")
    assert text.count("| joint |") == 4 and "(allowed: 0.100)" in text
    with pytest.raises(InvalidInputError, match="critic must be one of"):
        safety_study(1, critic="oracle", progress=False)


def test_bad_study_arguments_raise():
    with pytest.raises(InvalidInputError, match="runs must be"):
        safety_study(0, progress=False)
    with pytest.raises(InvalidInputError, match="modes"):
        safety_study(1, modes=("sometimes",), progress=False)
    with pytest.raises(InvalidInputError, match="states: vertex mode"):
        safety_study(1, modes=("vertex",), states=(2, 6), progress=False)
    with pytest.raises(InvalidInputError, match="noise_cases"):
        safety_study(1, noise_cases=(5,), progress=False)


# ---------------------------------------------------------------------- noise scaling
def test_noise_levels_are_the_paper_cases_relative_to_the_state():
    g0 = 200.0 / 18.016  # 200 mg/dL in mmol/L
    for case, (w, v) in GLUCOSE_NOISE_CASES.items():
        process, measurement = noise_levels(case, scale=3.0, T=0.5)
        assert measurement == pytest.approx(v / g0 * 3.0)
        assert process * 0.5 == pytest.approx(w / g0 * 3.0)  # displacement per interval
    assert noise_levels(1) == (0.0, 0.0)
    with pytest.raises(InvalidInputError):
        noise_levels(7)


# ---------------------------------------------------------------------- orthant maximum
def test_orthant_max_on_the_horn_matrix():
    """The Horn matrix is copositive but not PSD: on the non-negative orthant -H has maximum
    Rayleigh quotient 0, while its largest eigenvalue is positive."""
    H = np.array([[1, -1, 1, 1, -1], [-1, 1, -1, 1, 1], [1, -1, 1, -1, 1],
                  [1, 1, -1, 1, -1], [-1, 1, 1, -1, 1]], dtype=float)
    assert np.linalg.eigvalsh(-H)[-1] > 0.5
    assert abs(orthant_max_rayleigh(-H)) <= 1e-12


def test_orthant_max_matches_a_dense_grid_in_two_dimensions():
    rng = np.random.default_rng(0)
    angles = np.linspace(0.0, np.pi / 2, 20001)
    for _ in range(20):
        W = rng.standard_normal((2, 2))
        W = W + W.T
        s = rng.choice([-1.0, 1.0], 2)
        z = s * np.c_[np.cos(angles), np.sin(angles)]
        grid = np.max(np.einsum("ki,ij,kj->k", z, W, z))
        exact = orthant_max_rayleigh(W, s)
        assert grid <= exact + 1e-12
        assert exact - grid <= 1e-7 * np.abs(W).max()


def test_orthant_max_bounds_samples_and_the_spectrum():
    rng = np.random.default_rng(1)
    for n in (3, 4, 5):
        W = rng.standard_normal((n, n))
        W = W + W.T
        s = rng.choice([-1.0, 1.0], n)
        z = s * np.abs(rng.standard_normal((20000, n)))
        sampled = np.max(np.einsum("ki,ij,kj->k", z, W, z) / np.sum(z**2, axis=1))
        exact = orthant_max_rayleigh(W, s)
        assert sampled <= exact + 1e-12 <= np.linalg.eigvalsh(W)[-1] + 2e-12
        # the whole space is the union of the 2^n orthants
        patterns = [np.array(p) for p in np.ndindex(*(2,) * n)]
        union = max(orthant_max_rayleigh(W, 2.0 * p - 1.0) for p in patterns)
        assert union == pytest.approx(np.linalg.eigvalsh(W)[-1], rel=1e-10, abs=1e-12)


# ---------------------------------------------------------------------- certificate check
def test_certificate_violation_is_sharp(plant2):
    """For K_next = K the true decay rate of V = x^T P x is the smallest generalised eigenvalue
    of (Q + K^T R K, P): the check passes just below it and fails just above it."""
    A, B, K = plant2
    Q, R = np.eye(2), np.eye(1)
    P = analysis.value_kernel(A, B, K, Q, R)
    rate = linalg.eigh(Q + K.T @ R @ K, P, eigvals_only=True)[0]
    assert certificate_violation(A, B, K, K, Q, R, 0.999 * rate) < 0
    assert certificate_violation(A, B, K, K, Q, R, 1.001 * rate) > 1e-6
    # on an orthant the check is weaker than on the whole space, never stronger
    for s in ([1, 1], [1, -1]):
        orthant = certificate_violation(A, B, K, K, Q, R, 1.001 * rate, np.array(s, float))
        assert orthant <= certificate_violation(A, B, K, K, Q, R, 1.001 * rate) + 1e-15


def test_certificate_violation_needs_a_stabilising_gain(plant2):
    A, B, _ = plant2
    with pytest.raises(InvalidInputError, match="does not stabilise"):
        certificate_violation(A, B, np.zeros((1, 2)), np.zeros((1, 2)), np.eye(2), np.eye(1),
                              0.1)


# ---------------------------------------------------------------------- environment
def test_environment_matches_plant_environment_with_the_same_seed():
    """Same noise model and same order of random draws: the exact propagation agrees with
    PlantEnvironment's ODE integration to the ODE tolerance."""
    A = np.array([[0.0, 1.0], [1.0, -1.0]])
    B = np.array([[0.0], [1.0]])
    K = np.array([[3.0, 2.0]])
    Q, R = np.eye(2), np.eye(1)
    kwargs = dict(process_noise=0.05, measurement_noise=0.01)
    ours = ExactLinearEnvironment(A, B, [1.0, -0.5], rng=7, **kwargs)
    theirs = PlantEnvironment(control.ss(A, B, np.eye(2), 0), [1.0, -0.5], rng=7, **kwargs)
    a = ours.run(K, 6, 0.2, Q, R)
    b = theirs.run(K, 6, 0.2, Q, R)
    assert np.allclose(a.x_start, b.x_start, rtol=1e-6, atol=1e-9)
    assert np.allclose(a.x_end, b.x_end, rtol=1e-6, atol=1e-9)
    assert np.allclose(a.cost, b.cost, rtol=1e-6, atol=1e-10)
    ours.reset([0.3, 0.3])
    theirs.reset([0.3, 0.3])
    assert np.allclose(ours.state(), theirs.state())
    assert np.allclose(ours.run(K, 2, 0.2, Q, R).cost, theirs.run(K, 2, 0.2, Q, R).cost,
                       rtol=1e-6)


@pytest.mark.parametrize("speed", [1.0, 30.0, 300.0])
def test_environment_cost_is_exact_for_fast_loops(speed):
    """Noise-free data satisfy the IRL Bellman identity x_s'Px_s - x_e'Px_e = cost to
    rounding, however fast the closed loop is compared with T (here |lambda| T up to 600)."""
    A = speed * np.array([[0.0, 1.0], [-2.0, -3.0]])
    B = np.array([[0.0], [1.0]])
    K = np.array([[0.0, 0.0]])
    Q, R = np.eye(2), np.eye(1)
    P = analysis.value_kernel(A, B, K, Q, R)
    env = ExactLinearEnvironment(A, B, [1.0, 0.0])
    data = env.run(K, 3, 1.0, Q, R)
    identity = (np.einsum("ki,ij,kj->k", data.x_start, P, data.x_start)
                - np.einsum("ki,ij,kj->k", data.x_end, P, data.x_end))
    assert np.all(data.cost >= 0)
    assert np.allclose(data.cost, identity, rtol=1e-9, atol=1e-12 * np.abs(P).max())
    assert env.gains_applied and np.array_equal(env.gains_applied[0], K)
