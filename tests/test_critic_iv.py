"""The default critic on measured, chained data: instrumental variables, the jackknife over
blocks and the rounding floor (errata E20, E21).

References: statsmodels' ``IV2SLS`` (an independent implementation of the estimator and its
homoscedastic covariance), an explicit delete-one-block loop written here with numpy, the
true value kernel of the simulated plant, and the sample-size behaviour a consistent
estimator must show.
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from robustlmi import analysis, fit_value_function, quadratic_basis
from robustlmi.apps.safety_study import ExactLinearEnvironment
from robustlmi.critic import PAPER_CRITIC, chained_episodes, symmetric_to_vech
from robustlmi.exceptions import InsufficientDataError, InvalidInputError
from robustlmi.simulate import IRLData, collect_irl_data

A = np.array([[0.0, 1.0], [-2.0, -1.0]])
B = np.array([[0.0], [1.0]])
K = np.array([[1.0, 1.0]])
Q, R = np.eye(2), np.eye(1)
P_TRUE = analysis.value_kernel(A, B, K, Q, R)
W_TRUE = symmetric_to_vech(P_TRUE)


def _data(seed, episodes=8, intervals=6, measurement=0.05, process=0.0):
    """Chained episodes from random starts: collect_irl_data (the library's own simulation)
    without process noise; with it, the study's exact zero-order-hold environment, which
    has the same noise model and is about a hundred times faster than integrating it."""
    rng = np.random.default_rng(seed)
    starts = 2 * rng.standard_normal((episodes, 2))
    if process == 0.0:
        return collect_irl_data(control.ss(A, B, np.eye(2), 0), K, Q, R, T=0.3,
                                n_intervals=intervals, x0=starts,
                                measurement_noise=measurement, rng=rng)
    env = ExactLinearEnvironment(A, B, starts[0], process_noise=process,
                                 measurement_noise=measurement, rng=rng)
    parts = []
    for start in starts:
        env.reset(start)
        parts.append(env.run(K, intervals, 0.3, Q, R))
    return IRLData.concatenate(parts)


def _iv_rows(data):
    """The IV regression written out: rows with a chained predecessor, the regressor with an
    intercept, and the lagged basis with a constant as instruments."""
    episodes = chained_episodes(data.x_start, data.x_end)
    rows = np.nonzero(np.r_[False, episodes[1:] == episodes[:-1]])[0]
    X = quadratic_basis(data.x_start[rows]) - quadratic_basis(data.x_end[rows])
    Z = quadratic_basis(data.x_start[rows - 1])
    ones = np.ones((rows.size, 1))
    return np.hstack([X, ones]), np.hstack([Z, ones]), data.cost[rows], episodes[rows]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_iv_estimate_and_its_covariance_match_statsmodels(seed):
    gmm = pytest.importorskip("statsmodels.sandbox.regression.gmm")
    data = _data(seed)
    estimate = fit_value_function(data.x_start, data.x_end, data.cost, covariance="ols",
                                  rounding=0.0)
    X, Z, Y, _ = _iv_rows(data)
    reference = gmm.IV2SLS(Y, X, instrument=Z).fit()
    assert estimate.estimator == "iv"
    assert np.allclose(np.r_[estimate.w, estimate.offset], reference.params, rtol=1e-8, atol=0)
    assert np.allclose(estimate.w_radius / estimate.quantile, reference.bse[:3], rtol=1e-8,
                       atol=0)
    assert estimate.n_samples == len(Y) == 8 * 5  # the first interval of each episode only
    # instruments


def test_jackknife_is_the_delete_one_block_spread():
    data = _data(3, episodes=10, intervals=6)
    estimate = fit_value_function(data.x_start, data.x_end, data.cost, rounding=0.0)
    assert (estimate.covariance, estimate.n_groups) == ("jackknife", 10)  # 5 rows a block
    X, Z, Y, episodes = _iv_rows(data)
    replicates = np.array([np.linalg.solve(Z[episodes != g].T @ X[episodes != g],
                                           Z[episodes != g].T @ Y[episodes != g])
                           for g in np.unique(episodes)])
    G = len(replicates)
    spread = np.sqrt((G - 1) / G * np.sum((replicates - replicates.mean(0)) ** 2, axis=0))
    assert np.allclose(estimate.w_radius / estimate.quantile, spread[:3], rtol=1e-7, atol=0)


def test_jackknife_of_independent_rows_is_leave_one_out(rng):
    """Unchained intervals: least squares, and the jackknife deletes one row at a time (the
    closed form against explicit refits)."""
    x0 = rng.standard_normal((40, 2))
    data = collect_irl_data(control.ss(A, B, np.eye(2), 0), K, Q, R, T=0.2, n_intervals=1,
                            x0=x0, cost_noise=0.05, rng=rng)
    estimate = fit_value_function(data.x_start, data.x_end, data.cost, rounding=0.0)
    assert (estimate.estimator, estimate.covariance, estimate.n_groups) == ("ols", "jackknife",
                                                                            40)
    X = quadratic_basis(data.x_start) - quadratic_basis(data.x_end)
    keep = ~np.eye(40, dtype=bool)
    replicates = np.array([np.linalg.lstsq(X[row], data.cost[row], rcond=None)[0]
                           for row in keep])
    spread = np.sqrt(39 / 40 * np.sum((replicates - replicates.mean(0)) ** 2, axis=0))
    assert np.allclose(estimate.w_radius / estimate.quantile, spread, rtol=1e-7, atol=0)


def test_iv_is_consistent_where_least_squares_is_not():
    """As the sample grows the IV error shrinks towards 0; the least-squares error settles at
    its bias (errors in variables). Means over 12 seeds per size."""
    sizes, seeds = (10, 160), range(12)
    iv_error, ols_error = {}, {}
    for episodes in sizes:
        iv, ols = [], []
        for seed in seeds:
            data = _data(100 + seed, episodes=episodes, measurement=0.15, process=0.05)
            iv.append(fit_value_function(data.x_start, data.x_end, data.cost).w - W_TRUE)
            ols.append(fit_value_function(data.x_start, data.x_end, data.cost,
                                          **PAPER_CRITIC).w - W_TRUE)
        iv_error[episodes], ols_error[episodes] = np.array(iv), np.array(ols)
    large = sizes[-1]
    ols_bias = ols_error[large].mean(axis=0)
    ols_se = ols_error[large].std(axis=0, ddof=1) / np.sqrt(len(seeds))
    iv_bias = iv_error[large].mean(axis=0)
    iv_se = iv_error[large].std(axis=0, ddof=1) / np.sqrt(len(seeds))
    assert np.max(np.abs(ols_bias) / ols_se) > 6.0  # least squares: a bias many SE away
    assert np.all(np.abs(iv_bias) <= 4.0 * iv_se)  # IV: no bias it can see
    # and its error falls with the sample (16 times the data: about 4 times smaller)
    rms = {size: np.sqrt(np.mean(iv_error[size] ** 2)) for size in sizes}
    assert rms[large] < rms[sizes[0]] / 2.0
    assert np.sqrt(np.mean(ols_error[large] ** 2)) > 2.0 * rms[large]


def test_default_joint_box_covers_at_its_level_on_chained_noisy_data():
    """Joint coverage of the default box over 100 seeds of 96 episodes with measurement and
    process noise: within a 4-sigma binomial band of the nominal 0.95; the paper's least
    squares, even with a joint box, far below. (With a tenth of the episodes the default box
    under-covers: about 0.86 here; the safety study reports it per noise case.)"""
    reps = 100
    default = paper = 0
    for seed in range(reps):
        data = _data(1000 + seed, episodes=96, measurement=0.1, process=0.05)
        default += fit_value_function(data.x_start, data.x_end, data.cost).covers(P_TRUE)
        paper += fit_value_function(data.x_start, data.x_end, data.cost,
                                    **{**PAPER_CRITIC, "joint": True}).covers(P_TRUE)
    band = 4.0 * np.sqrt(0.95 * 0.05 / reps)
    assert abs(default / reps - 0.95) <= band, default / reps
    assert paper / reps < 0.5, paper / reps


def test_rounding_floor_covers_noise_free_data_where_the_paper_box_does_not(rng):
    """Noise-free data: the paper's box has rounding size and misses the true P (computed in
    floating point) in many fits; with the floor it covers it in every one of them."""
    covered = {"floor": 0, "paper": 0}
    fits = 60
    for _ in range(fits):
        M = rng.standard_normal((3, 3))
        A_r = M - (np.max(np.linalg.eigvals(M).real) + rng.uniform(0.2, 1.0)) * np.eye(3)
        B_r = rng.standard_normal((3, 1))
        K_r = np.zeros((1, 3))
        P = analysis.value_kernel(A_r, B_r, K_r, np.eye(3), np.eye(1))
        data = collect_irl_data(control.ss(A_r, B_r, np.eye(3), 0), K_r, np.eye(3), np.eye(1),
                                T=0.2, n_intervals=4, x0=rng.standard_normal((6, 3)))
        floored = fit_value_function(data.x_start, data.x_end, data.cost)
        assert np.all(floored.floor >= 0) and np.all(floored.D >= floored.floor)
        covered["floor"] += floored.covers(P)
        covered["paper"] += fit_value_function(data.x_start, data.x_end, data.cost,
                                               **PAPER_CRITIC).covers(P)
    assert covered["floor"] == fits
    assert covered["paper"] < 0.9 * fits


def test_unchained_data_fall_back_to_least_squares_and_iv_says_why(rng):
    x0 = rng.standard_normal((12, 2))
    data = collect_irl_data(control.ss(A, B, np.eye(2), 0), K, Q, R, T=0.2, n_intervals=1,
                            x0=x0)
    estimate = fit_value_function(data.x_start, data.x_end, data.cost)
    assert estimate.estimator == "ols" and np.allclose(estimate.P_hat, P_TRUE, rtol=1e-8)
    with pytest.raises(InsufficientDataError, match="chained"):
        fit_value_function(data.x_start, data.x_end, data.cost, estimator="iv")
    with pytest.raises(InvalidInputError, match="estimator must be one of"):
        fit_value_function(data.x_start, data.x_end, data.cost, estimator="2sls")
    with pytest.raises(InvalidInputError, match="rounding"):
        fit_value_function(data.x_start, data.x_end, data.cost, rounding=-1.0)
    with pytest.raises(InvalidInputError, match="block_length"):
        fit_value_function(data.x_start, data.x_end, data.cost, block_length=0)


def test_bootstrap_is_seeded_and_agrees_with_the_jackknife_in_size():
    data = _data(7, episodes=30)
    first = fit_value_function(data.x_start, data.x_end, data.cost, covariance="bootstrap",
                               random_state=5, n_bootstrap=400)
    again = fit_value_function(data.x_start, data.x_end, data.cost, covariance="bootstrap",
                               random_state=5, n_bootstrap=400)
    jackknife = fit_value_function(data.x_start, data.x_end, data.cost)
    assert np.array_equal(first.w_radius, again.w_radius)
    ratio = first.w_radius / jackknife.w_radius
    assert np.all((ratio > 0.5) & (ratio < 2.0)), ratio
    # moving blocks need no second episode: one long trajectory is resampled in runs
    single = _data(8, episodes=1, intervals=40)
    one = fit_value_function(single.x_start, single.x_end, single.cost, covariance="bootstrap",
                             random_state=1, n_bootstrap=200)
    assert one.covariance == "bootstrap" and np.all(np.isfinite(one.w_radius))
    with pytest.raises(InvalidInputError, match="at least 2 episodes"):
        fit_value_function(single.x_start, single.x_end, single.cost, covariance="cluster")
