"""The critic: Lemma 1 on exact data, calibrated intervals, and its refusals."""

from __future__ import annotations

import control
import numpy as np
import pytest
from scipy import stats

from robustlmi import analysis, fit_value_function
from robustlmi.critic import (
    PAPER_CRITIC,
    quadratic_basis,
    symmetric_to_vech,
    vech_to_symmetric,
)
from robustlmi.exceptions import (
    InsufficientDataError,
    InsufficientExcitationError,
    InvalidInputError,
    NonFiniteError,
    ShapeError,
)
from robustlmi.simulate import collect_irl_data

from .conftest import random_plant


def test_vech_round_trip_and_basis(rng):
    for n in (1, 2, 5):
        M = rng.standard_normal((n, n))
        P = M + M.T
        assert np.allclose(vech_to_symmetric(symmetric_to_vech(P), n), P)
        x = rng.standard_normal((7, n))
        assert np.allclose(quadratic_basis(x) @ symmetric_to_vech(P),
                           np.einsum("ki,ij,kj->k", x, P, x))


@pytest.mark.parametrize("n,m", [(1, 1), (2, 1), (3, 2), (4, 2), (5, 3), (6, 3)])
def test_lemma1_noise_free_data_recover_lyapunov_solution(rng, n, m):
    """Lemma 1: the IRL least-squares solution is P(A-BK) + (A-BK)^T P = -(Q + K^T R K)."""
    for _ in range(3):
        A, B, K = random_plant(rng, n, m)
        Q = np.diag(rng.uniform(0.5, 2.0, n))
        R = np.diag(rng.uniform(0.5, 2.0, m))
        P = analysis.value_kernel(A, B, K, Q, R)
        plant = control.ss(A, B, np.eye(n), np.zeros((n, m)))
        p = n * (n + 1) // 2
        x0 = rng.standard_normal((p + 4, n))
        data = collect_irl_data(plant, K, Q, R, T=0.05, n_intervals=3, x0=x0)
        est = fit_value_function(data.x_start, data.x_end, data.cost)
        assert np.linalg.norm(est.P_hat - P) <= 1e-8 * np.linalg.norm(P)
        assert est.rank == p
        assert est.residual_variance < 1e-18 * np.linalg.norm(P) ** 2


def test_lemma1_through_ode_integration(rng):
    """The same identity on data from the ODE path (input bounds far away)."""
    A, B, K = random_plant(rng, 3, 1)
    Q, R = np.eye(3), np.eye(1)
    P = analysis.value_kernel(A, B, K, Q, R)
    plant = control.ss(A, B, np.eye(3), np.zeros((3, 1)))
    data = collect_irl_data(plant, K, Q, R, T=0.1, n_intervals=4, x0=rng.standard_normal((4, 3)),
                            input_bounds=(-1e6, 1e6))
    est = fit_value_function(data.x_start, data.x_end, data.cost)
    assert np.linalg.norm(est.P_hat - P) <= 1e-6 * np.linalg.norm(P)


def _fixed_design(rng, n=2, N=150):
    A, B, K = random_plant(rng, n, 1)
    Q, R = np.eye(n), np.eye(1)
    plant = control.ss(A, B, np.eye(n), np.zeros((n, 1)))
    data = collect_irl_data(plant, K, Q, R, T=0.05, n_intervals=1,
                            x0=rng.standard_normal((N, n)))
    return analysis.value_kernel(A, B, K, Q, R), data


def _coverage(rng, P, data, noise, reps, **options):
    """Coverage of the paper's box (least squares, tau_j sigma2) unless ``options`` say other."""
    options = {**PAPER_CRITIC, **options}
    w_true = symmetric_to_vech(P)
    per_coefficient = np.zeros(w_true.size)
    joint = 0
    for _ in range(reps):
        cost = data.cost + noise * rng.standard_normal(data.cost.shape)
        est = fit_value_function(data.x_start, data.x_end, cost, **options)
        inside = np.abs(est.w - w_true) <= est.w_radius
        per_coefficient += inside
        joint += bool(np.all(inside))
    return per_coefficient / reps, joint / reps


def _binomial_floor(level, reps, z=4.0):
    return level - z * np.sqrt(level * (1 - level) / reps)


def test_per_coefficient_intervals_are_calibrated(rng):
    """Noise on the cost only: the OLS model holds exactly, so each interval covers its true
    coefficient with the nominal probability (t quantile: exact; 4-sigma binomial band)."""
    P, data = _fixed_design(rng)
    reps = 2000
    coverage, _ = _coverage(rng, P, data, noise=0.05, reps=reps, confidence=0.9, quantile="t")
    band = 4.0 * np.sqrt(0.9 * 0.1 / reps)
    assert np.all(np.abs(coverage - 0.9) <= band), coverage


def test_paper_normal_quantile_is_calibrated_for_large_n(rng):
    P, data = _fixed_design(rng, N=300)
    reps = 2000
    coverage, _ = _coverage(rng, P, data, noise=0.05, reps=reps, confidence=0.95)
    band = 4.0 * np.sqrt(0.95 * 0.05 / reps)
    # N - p = 297: the t and normal quantiles differ by < 0.1 % in coverage
    assert np.all(np.abs(coverage - 0.95) <= band), coverage


def test_joint_box_covers_at_least_nominal(rng):
    P, data = _fixed_design(rng, n=3, N=200)
    reps = 1500
    coverage, joint = _coverage(rng, P, data, noise=0.05, reps=reps, confidence=0.9, joint=True)
    assert joint >= _binomial_floor(0.9, reps)
    # and the per-coefficient box alone does not (six coefficients, each at 90 %)
    _, joint_plain = _coverage(rng, P, data, noise=0.05, reps=reps, confidence=0.9)
    assert joint_plain < joint


def test_radius_formula_matches_textbook_ols(rng):
    """Cross-check against the explicit normal-equation formulas on a well-conditioned case."""
    P, data = _fixed_design(rng, n=2, N=60)
    cost = data.cost + 0.1 * rng.standard_normal(data.cost.shape)
    est = fit_value_function(data.x_start, data.x_end, cost, confidence=0.8, **PAPER_CRITIC)
    X = quadratic_basis(data.x_start) - quadratic_basis(data.x_end)
    w, *_ = np.linalg.lstsq(X, cost, rcond=None)
    e = cost - X @ w
    sigma2 = e @ e / (X.shape[0] - X.shape[1])
    tau = np.diag(np.linalg.inv(X.T @ X))
    assert np.allclose(est.w, w, rtol=1e-9)
    assert np.isclose(est.residual_variance, sigma2, rtol=1e-9)
    assert np.allclose(est.w_radius, stats.norm.ppf(0.9) * np.sqrt(tau * sigma2), rtol=1e-8)
    # off-diagonal coefficients are P_ij themselves: D is symmetric with the same radius
    assert np.isclose(est.D[0, 1], est.w_radius[1]) and np.allclose(est.D, est.D.T)


def test_errors_are_typed_and_name_the_problem(rng):
    x = rng.standard_normal((10, 2))
    cost = rng.uniform(size=10)
    with pytest.raises(InsufficientDataError, match="n\\(n\\+1\\)/2 = 3"):
        fit_value_function(x[:3], 0.5 * x[:3], cost[:3])
    line = np.outer(rng.standard_normal(10), [1.0, 2.0])  # every state on one line
    with pytest.raises(InsufficientExcitationError, match="rank 1 of 3") as info:
        fit_value_function(line, 0.5 * line, cost)
    assert info.value.rank == 1 and info.value.required_rank == 3
    bad = x.copy()
    bad[3, 1] = np.nan
    with pytest.raises(NonFiniteError, match="x_start"):
        fit_value_function(bad, x, cost)
    with pytest.raises(ShapeError, match="cost must have shape"):
        fit_value_function(x, x, cost[:-1])
    with pytest.raises(ShapeError, match="x_end"):
        fit_value_function(x, x[:, :1], cost)
    with pytest.raises(InvalidInputError, match="confidence"):
        fit_value_function(x, 0.5 * x, cost, confidence=1.5)
    with pytest.raises(InsufficientExcitationError, match="max_condition"):
        fit_value_function(x, 0.5 * x, cost, max_condition=1.0)
