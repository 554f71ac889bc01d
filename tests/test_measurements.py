"""Interval data from sampled measurements: quadrature against closed forms, chaining and
episodes, the policy check, and the whole path against the value kernel of a known plant."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import linalg

from robustlmi import analysis, fit_value_function
from robustlmi.exceptions import InsufficientDataError, InvalidInputError, ShapeError
from robustlmi.measurements import irl_data_from_samples
from robustlmi.offpolicy import fit_value_function_offpolicy

A = np.array([[0.0, 1.0], [-2.0, -0.5]])
B = np.array([[0.0], [1.0]])
K = np.array([[1.0, 1.0]])
Q, R = np.eye(2), np.eye(1)


def _samples(x0, dt, seconds):
    """Exact samples of the continuous loop u = -K x (no noise)."""
    t = np.arange(0.0, seconds + dt / 2, dt)
    Ac = A - B @ K
    x = np.array([linalg.expm(Ac * s) @ x0 for s in t])
    return t, x, -x @ K.T


@pytest.mark.parametrize("rule, tol", [("trapezoid", 2e-4), ("simpson", 1e-8)])
def test_cost_and_integrals_match_the_closed_form(rule, tol):
    t, x, u = _samples(np.array([1.0, -0.5]), 0.01, 2.0)
    data = irl_data_from_samples(t, x, u, Q, R, T=0.4, rule=rule)
    assert len(data) == 5 and np.allclose(data.t_start, [0.0, 0.4, 0.8, 1.2, 1.6])
    M = Q + K.T @ R @ K
    P = analysis.value_kernel(A, B, K, Q, R)
    exact = np.einsum("ki,ij,kj->k", data.x_start, P, data.x_start) - np.einsum(
        "ki,ij,kj->k", data.x_end, P, data.x_end)  # the Bellman equation, Eq. (7)
    assert np.allclose(data.cost, exact, rtol=tol, atol=0)
    # the cost is the trace of the weighted integrals: tr(M XX) = ∫ x^T M x
    assert np.allclose(np.einsum("ij,kji->k", M, data.xx_integral), data.cost, rtol=1e-12)
    assert np.allclose(data.xu_integral, -data.xx_integral @ K.T, rtol=1e-12)


def test_intervals_are_chained_within_a_recording_and_never_cross_one():
    t1, x1, u1 = _samples(np.array([1.0, 0.0]), 0.01, 1.0)
    t2, x2, u2 = _samples(np.array([0.0, 1.5]), 0.01, 0.75)
    t = np.r_[t1, t2]
    x, u = np.r_[x1, x2], np.r_[u1, u2]
    labels = np.r_[np.zeros(t1.size), np.ones(t2.size)]
    data = irl_data_from_samples(t, x, u, Q, R, T=0.2, episodes=labels)
    assert len(data) == 5 + 3  # 0.75 s holds three whole intervals; the rest is left out
    assert np.all(data.x_end[:4] == data.x_start[1:5])
    assert np.array_equal(data.x_start[5], x2[0])
    # a gap in the times starts a new run too
    keep = np.r_[0:40, 60:t1.size]
    gapped = irl_data_from_samples(t1[keep], x1[keep], u1[keep], Q, R, T=0.2)
    assert len(gapped) == 1 + 2 and np.isclose(gapped.t_start[1], 0.6)


def test_the_policy_check_marks_intervals_whose_input_was_not_minus_K_x():
    t, x, u = _samples(np.array([1.0, 0.0]), 0.01, 1.0)
    u = u.copy()
    u[45] += 0.3  # an operator's nudge inside the third interval
    data = irl_data_from_samples(t, x, u, Q, R, T=0.2, K=K)
    assert data.saturated.tolist() == [False, False, True, False, False]
    assert not irl_data_from_samples(t, x, u, Q, R, T=0.2).saturated.any()  # no K: no check


def test_sampled_log_gives_the_value_kernel_to_both_critics():
    rng = np.random.default_rng(4)
    parts = [_samples(1.5 * rng.standard_normal(2), 0.005, 3.0) for _ in range(4)]
    t = np.concatenate([p[0] for p in parts])
    x = np.concatenate([p[1] for p in parts])
    u = np.concatenate([p[2] for p in parts])
    labels = np.repeat(np.arange(4), parts[0][0].size)
    data = irl_data_from_samples(t, x, u, Q, R, T=0.3, K=K, episodes=labels, rule="simpson")
    P = analysis.value_kernel(A, B, K, Q, R)
    on = fit_value_function(data.x_start, data.x_end, data.cost)
    off = fit_value_function_offpolicy(data.x_start, data.x_end, data.xx_integral,
                                       data.xu_integral, K, Q, R, B)
    for estimate in (on, off):  # to the quadrature error (the box does not include it)
        assert np.allclose(estimate.P_hat, P, rtol=1e-6, atol=0)


def test_bad_samples_are_named():
    t, x, u = _samples(np.array([1.0, 0.0]), 0.01, 1.0)
    with pytest.raises(InvalidInputError, match="multiple of the sample step"):
        irl_data_from_samples(t, x, u, Q, R, T=0.215)
    with pytest.raises(InvalidInputError, match="even number"):
        irl_data_from_samples(t, x, u, Q, R, T=0.21, rule="simpson")
    with pytest.raises(InvalidInputError, match="rule must be one of"):
        irl_data_from_samples(t, x, u, Q, R, T=0.2, rule="euler")
    with pytest.raises(InvalidInputError, match="t must increase"):
        irl_data_from_samples(t[::-1], x, u, Q, R, T=0.2)
    with pytest.raises(ShapeError, match="x must have shape"):
        irl_data_from_samples(t, x[:-1], u, Q, R, T=0.2)
    with pytest.raises(ShapeError, match="episodes must have one label per sample"):
        irl_data_from_samples(t, x, u, Q, R, T=0.2, episodes=[0, 1])
    with pytest.raises(InsufficientDataError, match="covers one interval"):
        irl_data_from_samples(t, x, u, Q, R, T=0.5 * 4)
