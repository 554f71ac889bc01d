"""Robust coefficient covariances of the critic against statsmodels, an independent reference.

Chained IRL intervals share their endpoint measurement, so consecutive residuals are
correlated, and the noise grows with the state. ``fit_value_function(covariance="cluster")``
(by episode) and ``covariance="hac"`` (Newey-West) must give the standard errors statsmodels'
``OLS(...).fit(cov_type="cluster" | "HAC")`` gives on the same regression, to rounding.
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from robustlmi import fit_value_function, quadratic_basis
from robustlmi.critic import PAPER_CRITIC, chained_episodes
from robustlmi.exceptions import InvalidInputError
from robustlmi.simulate import collect_irl_data

sm = pytest.importorskip("statsmodels.api")

A = np.array([[0.0, 1.0], [-2.0, -1.0]])
B = np.array([[0.0], [1.0]])
K = np.array([[1.0, 1.0]])


def _chained_data(seed: int, episodes: int = 6, intervals: int = 10, noise: float = 0.02):
    rng = np.random.default_rng(seed)
    plant = control.ss(A, B, np.eye(2), 0)
    return collect_irl_data(plant, K, np.eye(2), np.eye(1), T=0.2, n_intervals=intervals,
                            x0=2 * rng.standard_normal((episodes, 2)),
                            measurement_noise=noise, rng=rng)


def _standard_errors(estimate):
    return estimate.w_radius / estimate.quantile


#: Least squares without the rounding floor: the regression statsmodels' OLS fits.
OLS = {"estimator": "ols", "rounding": 0.0}


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_cluster_covariance_matches_statsmodels(seed):
    data = _chained_data(seed)
    episodes = chained_episodes(data.x_start, data.x_end)
    assert episodes.tolist() == np.repeat(np.arange(6), 10).tolist()  # found from the chaining
    estimate = fit_value_function(data.x_start, data.x_end, data.cost, covariance="cluster",
                                  **OLS)
    X = quadratic_basis(data.x_start) - quadratic_basis(data.x_end)
    reference = sm.OLS(data.cost, X).fit(cov_type="cluster", cov_kwds={"groups": episodes})
    assert np.allclose(estimate.w, reference.params, rtol=1e-9, atol=0)
    assert np.allclose(_standard_errors(estimate), reference.bse, rtol=1e-9, atol=0)
    assert estimate.covariance == "cluster"


@pytest.mark.parametrize("lags", [None, 0, 3])
def test_hac_covariance_matches_statsmodels(lags):
    data = _chained_data(3)
    estimate = fit_value_function(data.x_start, data.x_end, data.cost, covariance="hac",
                                  hac_lags=lags, **OLS)
    X = quadratic_basis(data.x_start) - quadratic_basis(data.x_end)
    maxlags = int(np.floor(4 * (len(X) / 100) ** (2 / 9))) if lags is None else lags
    reference = sm.OLS(data.cost, X).fit(cov_type="HAC",
                                         cov_kwds={"maxlags": maxlags, "use_correction": True})
    assert np.allclose(_standard_errors(estimate), reference.bse, rtol=1e-9, atol=0)


def test_paper_covariance_matches_statsmodels():
    data = _chained_data(4)
    paper = fit_value_function(data.x_start, data.x_end, data.cost, **PAPER_CRITIC)
    X = quadratic_basis(data.x_start) - quadratic_basis(data.x_end)
    reference = sm.OLS(data.cost, X).fit()
    assert (paper.covariance, paper.estimator) == ("ols", "ols")
    assert np.allclose(_standard_errors(paper), reference.bse, rtol=1e-9, atol=0)
    assert np.all(paper.floor == 0)


def test_episode_labels_can_be_given_and_bad_options_are_named():
    data = _chained_data(5)
    labels = np.repeat(np.arange(3), 20)  # pairs of episodes pooled: a coarser clustering
    coarse = fit_value_function(data.x_start, data.x_end, data.cost, covariance="cluster",
                                episodes=labels, **OLS)
    X = quadratic_basis(data.x_start) - quadratic_basis(data.x_end)
    reference = sm.OLS(data.cost, X).fit(cov_type="cluster", cov_kwds={"groups": labels})
    assert np.allclose(_standard_errors(coarse), reference.bse, rtol=1e-9, atol=0)
    with pytest.raises(InvalidInputError, match="covariance must be one of"):
        fit_value_function(data.x_start, data.x_end, data.cost, covariance="sandwich")
    with pytest.raises(InvalidInputError, match="hac_lags"):
        fit_value_function(data.x_start, data.x_end, data.cost, covariance="hac", hac_lags=-1)
    with pytest.raises(InvalidInputError, match="episodes must have one label per row"):
        fit_value_function(data.x_start, data.x_end, data.cost, covariance="cluster",
                           episodes=labels[:-1])
    with pytest.raises(InvalidInputError, match="at least 2 episodes"):  # one trajectory
        fit_value_function(data.x_start[:10], data.x_end[:10], data.cost[:10],
                           covariance="cluster", **OLS)

