"""Off-policy IRL, probing, the lack-of-fit test, the data buffer and refusal diagnostics."""

from __future__ import annotations

import control
import numpy as np
import pytest
from scipy import linalg

from robustlmi import analysis, fit_value_function
from robustlmi.critic import PAPER_CRITIC
from robustlmi.exceptions import (
    InsufficientDataError,
    InsufficientExcitationError,
    InvalidInputError,
)
from robustlmi.learning import learn, plot_diagnostics
from robustlmi.offpolicy import fit_value_function_offpolicy
from robustlmi.options import CriticOptions, DataOptions
from robustlmi.probing import PRBS, SumOfSinusoids
from robustlmi.simulate import IRLData, PlantEnvironment, collect_irl_data

from .conftest import random_plant


def _fit_off(data, K, Q, R, B, **kw):
    return fit_value_function_offpolicy(data.x_start, data.x_end, data.xx_integral,
                                        data.xu_integral, K, Q, R, B, **kw)


@pytest.mark.parametrize("n,m", [(2, 1), (3, 2), (4, 2)])
def test_offpolicy_recovers_P_under_probing_and_saturation(rng, n, m):
    """The off-policy Bellman identity holds for any input: with probing and saturation the
    off-policy critic recovers the Lyapunov solution, the on-policy one does not."""
    A, B, K = random_plant(rng, n, m)
    Q, R = np.eye(n), np.eye(m)
    P = analysis.value_kernel(A, B, K, Q, R)
    plant = control.ss(A, B, np.eye(n), np.zeros((n, m)))
    limit = 0.5 * np.abs(K @ np.ones(n)).max()
    data = collect_irl_data(plant, K, Q, R, T=0.1, n_intervals=4,
                            x0=rng.standard_normal((n * n + 2, n)),
                            probing=SumOfSinusoids(0.3 * np.ones(m), [1.0, 2.7, 6.1], seed=1),
                            input_bounds=(-limit, limit))
    assert data.probed.all() and data.saturated.any()
    off = _fit_off(data, K, Q, R, B)
    assert np.linalg.norm(off.P_hat - P) <= 1e-6 * np.linalg.norm(P)
    on = fit_value_function(data.x_start, data.x_end, data.cost)
    assert np.linalg.norm(on.P_hat - P) > 1e-3 * np.linalg.norm(P)


def test_offpolicy_equals_onpolicy_without_exploration(rng):
    A, B, K = random_plant(rng, 3, 1)
    Q, R = np.eye(3), np.eye(1)
    data = collect_irl_data(control.ss(A, B, np.eye(3), 0), K, Q, R, T=0.1, n_intervals=3,
                            x0=rng.standard_normal((5, 3)))
    on = fit_value_function(data.x_start, data.x_end, data.cost)
    off = _fit_off(data, K, Q, R, B)
    assert np.allclose(on.P_hat, off.P_hat, rtol=1e-8)


def test_offpolicy_evaluates_a_gain_that_was_not_applied(rng):
    """The data were collected under K_b plus probing; the critic evaluates K_a."""
    A, B, K_a = random_plant(rng, 3, 1)
    K_b = 1.1 * K_a
    Q, R = np.eye(3), np.eye(1)
    data = collect_irl_data(control.ss(A, B, np.eye(3), 0), K_b, Q, R, T=0.1, n_intervals=4,
                            x0=rng.standard_normal((4, 3)), probing=PRBS(0.2, hold=0.05, seed=3))
    est = _fit_off(data, K_a, Q, R, B)
    assert np.allclose(est.P_hat, analysis.value_kernel(A, B, K_a, Q, R), rtol=1e-6)


def test_model_checks_flag_saturated_onpolicy_data_and_not_correct_models(rng):
    """Saturated on-policy data fit some quadratic well within the sample (the held-out test
    cannot see it), but their residuals are far larger than the known noise level."""
    A, B, K = random_plant(rng, 2, 1)
    Q, R = np.eye(2), np.eye(1)
    plant = control.ss(A, B, np.eye(2), 0)
    # states over two decades, so that only the larger ones saturate
    x0 = rng.standard_normal((30, 2)) * np.logspace(-1, 1, 30)[rng.permutation(30), None]
    kw = dict(T=0.1, n_intervals=2, x0=x0, cost_noise=1e-3, rng=0)
    clean = collect_irl_data(plant, K, Q, R, **kw)
    good = fit_value_function(clean.x_start, clean.x_end, clean.cost, holdout=0.3,
                              noise_variance=1e-6)
    # instrumental variables: the 30 second intervals are fitted, 9 of them held out
    assert (good.estimator, good.n_holdout) == ("iv", 9) and good.lack_of_fit_pvalue > 1e-3
    assert good.variance_pvalue > 1e-3
    limit = 0.5 * np.abs(K @ np.ones(2)).max()
    clipped = collect_irl_data(plant, K, Q, R, input_bounds=(-limit, limit), **kw)
    assert 0.2 < clipped.saturated.mean() < 0.8
    bad = fit_value_function(clipped.x_start, clipped.x_end, clipped.cost, noise_variance=1e-6)
    assert bad.variance_pvalue < 1e-9
    # the off-policy critic on the same saturated data passes the same check
    off = _fit_off(clipped, K, Q, R, B, noise_variance=1e-6)
    assert off.variance_pvalue > 1e-3


def test_lack_of_fit_pvalues_are_calibrated_under_the_model(rng):
    A, B, K = random_plant(rng, 2, 1)
    Q, R = np.eye(2), np.eye(1)
    data = collect_irl_data(control.ss(A, B, np.eye(2), 0), K, Q, R, T=0.1, n_intervals=1,
                            x0=rng.standard_normal((80, 2)))
    reps, small = 800, 0
    for _ in range(reps):
        cost = data.cost + 0.01 * rng.standard_normal(data.cost.shape)
        small += fit_value_function(data.x_start, data.x_end, cost, holdout=0.25,
                                    quantile="t").lack_of_fit_pvalue < 0.1
    band = 4 * np.sqrt(0.1 * 0.9 / reps)
    assert abs(small / reps - 0.1) <= band


def test_shifted_data_round_trip_and_constant_state():
    data = collect_irl_data(control.ss(np.zeros((2, 2)), np.eye(2)[:, :1], np.eye(2), 0),
                            np.zeros((1, 2)), np.eye(2), np.eye(1), T=0.5, n_intervals=2,
                            x0=[1.0, 2.0])
    c = np.array([0.25, -1.0])
    shifted = data.shifted(c)
    # a constant state: ∫(x - c)(x - c)^T = T (x - c)(x - c)^T
    assert np.allclose(shifted.xx_integral[0], 0.5 * np.outer([0.75, 3.0], [0.75, 3.0]))
    back = shifted.shifted(-c)
    assert np.allclose(back.xx_integral, data.xx_integral)
    assert np.allclose(back.x_start, data.x_start)


def _line_plant():
    """plant2 with K0: A - B K0 has the real eigenvector [1, -1]; a trajectory started on it
    stays on one line, so the on-policy regressor has rank 1 of 3."""
    A = np.array([[0.0, 1.0], [1.0, -1.0]])
    B = np.array([[0.0], [1.0]])
    return A, B, np.array([[3.0, 2.0]])


def test_onpolicy_refuses_for_lack_of_excitation_and_offpolicy_probing_certifies():
    """The synthetic case of errata E16: one trajectory, no restarts, no excitation. The
    paper's critic refuses every update; probing with the off-policy critic fires certified
    updates, each of which holds on the true plant."""
    A, B, K0 = _line_plant()
    Q, R = np.eye(2), np.eye(1)
    plant = control.ss(A, B, np.eye(2), 0)
    base = learn(PlantEnvironment(plant, [1.0, -1.0]), K0, Q, R, n_iterations=4,
                 n_intervals=10, T=0.3)
    assert all(r.status == "critic_refused" for r in base.records)
    assert "rank 1 of 3" in base.records[0].message
    assert base.records[0].weak_directions
    probing = SumOfSinusoids(2.0, [1.3, 3.7, 7.9], seed=0)
    new = learn(PlantEnvironment(plant, [1.0, -1.0], probing=probing,
                                 measurement_noise=1e-4, rng=0),
                K0, Q, R, n_iterations=4, n_intervals=10, T=0.3,
                critic_options=CriticOptions(kind="off-policy"))
    accepted = [r for r in new.records if r.accepted]
    assert len(accepted) >= 2
    covered = 0
    for r in accepted:
        # the true value kernel of the gain replaced, from scipy's Lyapunov solver
        closed = A - B @ r.K
        P = linalg.solve_continuous_lyapunov(closed.T, -(Q + r.K.T @ R @ r.K))
        assert np.max(np.linalg.eigvals(A - B @ r.K_next).real) < 0 and r.true_stable
        inside = bool(np.all(np.abs(P - r.P_hat) <= r.D))
        assert r.box_covered == inside
        if inside:  # the certificate is proved for the true P inside the box
            covered += 1
            new_closed = A - B @ r.K_next
            W = P @ new_closed + new_closed.T @ P + r.decay_rate * P
            assert r.decay_rate > 0
            assert np.linalg.eigvalsh(W)[-1] <= 1e-9 * np.abs(W).max()
    assert covered >= 2


def test_buffer_accumulates_until_the_critic_can_answer():
    """With ``accumulate=True`` the intervals collected under one gain are pooled across
    windows until an update is accepted, then the pool restarts. By design two intervals per
    window are fewer than the critic needs (3 unknowns plus one): alone every window would be
    refused, so learn refuses the run up front; pooled, from the second window on the critic
    answers. Reference: the same environment replayed by hand, its windows concatenated and
    fitted directly."""
    A, B, K0 = _line_plant()
    Q, R = np.eye(2), np.eye(1)
    n_intervals, T = 2, 0.1
    accepted = 0
    for seed in (1, 2, 3):
        def env(seed=seed):
            return PlantEnvironment(control.ss(A, B, np.eye(2), 0), [2.0, 0.5],
                                    measurement_noise=1e-3, rng=seed)

        # alone, every window would be refused: learn says so before simulating anything
        with pytest.raises(InsufficientDataError, match="n_intervals = 2"):
            learn(env(), K0, Q, R, n_iterations=4, n_intervals=n_intervals, T=T)
        # the paper's critic: the buffer's mechanics, not the box, are under test (the
        # default box on one decaying trajectory stays too wide to certify, errata E20)
        history = learn(env(), K0, Q, R, n_iterations=6, n_intervals=n_intervals, T=T,
                        critic_options=CriticOptions.paper(),
                        data_options=DataOptions(accumulate=True))
        replay, pool = env(), []
        for r in history.records:
            pool.append(replay.run(r.K, n_intervals, T, Q, R))
            data = IRLData.concatenate(pool)
            assert len(data) == n_intervals * len(pool)
            if len(pool) == 1:  # a fresh pool: too few samples, whatever the gain
                assert r.status == "critic_refused" and r.error_type == "InsufficientDataError"
            else:  # the pooled window: the critic answers, with the fit of all of it
                assert r.status != "critic_refused"
                direct = fit_value_function(data.x_start, data.x_end, data.cost,
                                            **PAPER_CRITIC)
                assert np.array_equal(r.P_hat, direct.P_hat) and np.array_equal(r.D, direct.D)
                assert r.n_samples == direct.n_samples == len(data)
            if r.accepted:
                accepted += 1
                pool = []
    assert accepted >= 3  # the pool restarted after an accepted update, more than once


def test_diagnostics_plot_and_refusal_reasons(tmp_path):
    """On the line (a trajectory on an eigenvector of A - B K0) the regressor has rank 1 by
    construction: every record is a critic refusal saying so, with no condition number or
    margin to plot. On a history with accepted and refused updates the figure shows the
    records' condition numbers and margins, and marks exactly the accepted updates."""
    A, B, K0 = _line_plant()
    Q, R = np.eye(2), np.eye(1)
    history = learn(PlantEnvironment(control.ss(A, B, np.eye(2), 0), [1.0, -1.0]), K0,
                    Q, R, n_iterations=2, n_intervals=8, T=0.1)
    for r in history.records:
        assert r.status == "critic_refused" and r.rank == 1 and r.weak_directions
        assert "rank 1 of 3" in r.message and r.error_type == "InsufficientExcitationError"
    figure = plot_diagnostics(history, tmp_path / "diag.png")
    assert (tmp_path / "diag.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    top, bottom = figure.axes
    assert np.all(np.isnan(top.get_lines()[0].get_ydata()))  # missing where the critic refused
    env = PlantEnvironment(control.ss(A, B, np.eye(2), 0), [2.0, 0.5], measurement_noise=1e-3,
                           rng=3)
    mixed = learn(env, K0, Q, R, n_iterations=6, n_intervals=2, T=0.1,
                  critic_options=CriticOptions.paper(),
                  data_options=DataOptions(accumulate=True))
    accepted = [r for r in mixed.records if r.accepted]
    assert accepted and len(accepted) < len(mixed.records)
    top, bottom = plot_diagnostics(mixed).axes
    times = [r.time for r in mixed.records]
    condition, margin, marks = top.get_lines()[0], bottom.get_lines()[0], bottom.get_lines()[1]
    assert np.array_equal(condition.get_xdata(), times)
    assert np.array_equal(condition.get_ydata(), [r.condition_number for r in mixed.records],
                          equal_nan=True)
    assert np.array_equal(margin.get_ydata(), [r.margin for r in mixed.records], equal_nan=True)
    assert np.array_equal(marks.get_xdata(), [r.time for r in accepted])
    assert np.array_equal(marks.get_ydata(), [r.margin for r in accepted])


def test_offpolicy_requires_integrals():
    A, B, K0 = _line_plant()

    class Bare:
        B = np.array([[0.0], [1.0]])
        true_A = None

        def state(self):
            return np.zeros(2)

        def time(self):
            return 0.0

        def run(self, K, n_intervals, T, Q, R):
            x = np.random.default_rng(0).standard_normal((n_intervals, 2))
            return IRLData(x, 0.5 * x, np.ones(n_intervals), np.zeros(n_intervals), T,
                           np.zeros(n_intervals, bool), np.zeros(n_intervals, bool))

    with pytest.raises(InvalidInputError, match="critic='off-policy' needs an environment "
                       "that records xx_integral and xu_integral"):
        learn(Bare(), K0, np.eye(2), np.eye(1), n_iterations=1, n_intervals=6, T=0.1,
              critic_options=CriticOptions(kind="off-policy"))
    # the same environment serves the on-policy critic, which needs no integrals
    on = learn(Bare(), K0, np.eye(2), np.eye(1), n_iterations=1, n_intervals=6, T=0.1)
    assert not on.error and on.records[0].P_hat is not None
    with pytest.raises(InsufficientExcitationError, match="rank 1 of 3"):
        x = np.outer(np.arange(1.0, 9.0), [1.0, -1.0])
        fit_value_function(x, 0.5 * x, np.ones(8))


def test_learning_refuses_on_failed_model_check(rng):
    """Saturated on-policy data (kept) fail the residual-variance check: no certificate."""
    A = np.array([[-0.5, 1.0], [-1.0, -0.5]])
    B = np.array([[0.0], [1.0]])
    K0 = np.array([[0.5, 1.0]])
    env = PlantEnvironment(control.ss(A, B, np.eye(2), 0), [3.0, 0.0], cost_noise=1e-3,
                           input_bounds=(-0.5, 0.5), rng=0)
    starts = rng.standard_normal((12, 2)) * np.logspace(-1, 0.7, 12)[:, None]
    history = learn(env, K0, np.eye(2), np.eye(1), n_iterations=2, n_intervals=2, T=0.2,
                    critic_options=CriticOptions(noise_variance=1e-6, min_fit_pvalue=1e-3),
                    data_options=DataOptions(restart=lambda i: starts, drop_saturated=False))
    assert all(r.status == "lack_of_fit" for r in history.records), [
        (r.status, r.message) for r in history.records]
    assert "residual variance" in history.records[0].message


def test_shifted_input_offset_is_exact():
    """Constant state and input: every shifted integral is T times the shifted product."""
    A, B = np.zeros((2, 2)), np.array([[0.0], [0.0]])
    data = collect_irl_data(control.ss(A, B, np.eye(2), 0), np.array([[0.0, -2.0]]), np.eye(2),
                            np.eye(1), T=0.5, n_intervals=1, x0=[1.0, 2.0])
    c, d = np.array([0.5, 1.0]), np.array([1.5])
    shifted = data.shifted(c, d)
    x, u = np.array([0.5, 1.0]), np.array([4.0 - 1.5])  # u = -K x = 4
    assert np.allclose(shifted.xu_integral[0], 0.5 * np.outer(x, u))
    assert np.allclose(shifted.uu_integral[0], 0.5 * np.outer(u, u))
    assert np.allclose(shifted.u_applied[0], u)
