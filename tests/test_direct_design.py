"""Direct data-driven design: identification of ``A`` with a confidence ball, and the robust
synthesis of a gain with a free Lyapunov matrix (errata E23).

References: the true ``A`` of simulated plants (coverage over seeds, certificates on the true
plant), closed forms of scalar plants, an independent cvxpy formulation of the same robust
LMI solved by bisection with Clarabel, and direct eigenvalue checks of
``P (A - B Θ K) + (.)^T P + alpha P`` at matrices drawn from the ball.
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from robustlmi import analysis, direct_policy_update, identify_state_matrix
from robustlmi.direct import robust_decay_rate
from robustlmi.exceptions import (
    InsufficientDataError,
    InvalidInputError,
    NotPositiveDefiniteError,
    ShapeError,
)
from robustlmi.identification import StateMatrixEstimate, box_spectral_bound, data_equation
from robustlmi.simulate import collect_irl_data

A = np.array([[0.0, 1.0], [1.0, -1.0]])
B = np.array([[0.0], [1.0]])
K0 = np.array([[3.0, 2.0]])
Q, R = np.eye(2), np.eye(1)
PLANT = control.ss(A, B, np.eye(2), 0)


def _data(seed, episodes=12, intervals=8, measurement=0.05, plant=PLANT, K=K0, T=0.2):
    rng = np.random.default_rng(seed)
    n = plant.A.shape[0]
    return collect_irl_data(plant, K, np.eye(n), np.eye(plant.B.shape[1]), T=T,
                            n_intervals=intervals, x0=2 * rng.standard_normal((episodes, n)),
                            measurement_noise=measurement, rng=rng)


def _ball(A_hat, rho):
    return StateMatrixEstimate(np.asarray(A_hat, float), np.zeros_like(A_hat), float(rho),
                               np.zeros((np.size(A_hat),) * 2))


def _ball_samples(A_hat, rho, rng, count=200):
    """Matrices of the ball: on its boundary (spectral norm exactly rho) and inside."""
    n = A_hat.shape[0]
    out = [A_hat]
    for k in range(count):
        U = rng.standard_normal((n, n))
        U *= rho / np.linalg.norm(U, 2) * (1.0 if k % 2 == 0 else rng.uniform())
        out.append(A_hat + U)
    return out


# ------------------------------------------------------------------ identification
def test_data_equation_is_exact_on_noise_free_data():
    """x(t+T) - x(t) - B ∫u = A ∫x, row by row (the exact block-exponential simulation)."""
    Y, Z = data_equation(_data(0, measurement=0.0), B)
    assert np.allclose(Y, Z @ A.T, rtol=0, atol=1e-12)
    est = identify_state_matrix(_data(0, measurement=0.0), B)
    assert np.allclose(est.A_hat, A, atol=1e-12) and est.covers(A) and est.rho < 1e-10


def test_box_spectral_bound_is_attained_and_bounds_every_member(rng):
    D = np.abs(rng.standard_normal((3, 3)))
    bound = box_spectral_bound(D)
    assert np.isclose(bound, np.linalg.norm(D, 2))
    for _ in range(500):
        Delta = D * rng.uniform(-1.0, 1.0, D.shape)
        assert np.linalg.norm(Delta, 2) <= bound * (1 + 1e-12)


def test_iv_estimate_is_consistent_and_its_errors_match_the_jackknife():
    """Over seeds: no bias visible against the standard errors, and 8 times the data give an
    error about sqrt(8) times smaller."""
    errors, zscores = {}, []
    for episodes in (8, 64):
        errs = []
        for seed in range(30):
            est = identify_state_matrix(_data(200 + seed, episodes=episodes), B)
            assert est.estimator == "iv" and est.covariance == "jackknife"
            errs.append((est.A_hat - A).ravel())
            if episodes == 64:
                zscores.append((est.A_hat - A).ravel() / np.sqrt(np.diag(est.vec_covariance)))
        errors[episodes] = np.array(errs)
    bias = errors[64].mean(axis=0)
    assert np.all(np.abs(bias) <= 4.0 * errors[64].std(axis=0) / np.sqrt(30) + 1e-12)
    rms_small, rms_large = (np.sqrt(np.mean(errors[k] ** 2)) for k in (8, 64))
    assert rms_large < rms_small / 2.0
    # the jackknife's standard errors have the size of the actual errors (z-scores ~ N(0, 1))
    assert 0.6 < np.std(np.array(zscores)) < 1.6


def test_confidence_set_covers_the_true_A_at_its_level_over_100_seeds():
    """The ball ||A - A_hat||_2 <= rho contains the joint box, so it covers at least as often:
    at least the nominal 0.95 over 100 seeds; the box itself within a 4-sigma band of it (or
    above). With the normal quantile instead of t the box covers less (errata E23), which this
    test also shows on its seeds."""
    reps, ball, box, normal_box = 100, 0, 0, 0
    for seed in range(reps):
        data = _data(1000 + seed)
        est = identify_state_matrix(data, B)
        assert est.estimator == "iv" and est.covariance == "jackknife"
        ball += est.covers(A)
        box += est.in_box(A)
        normal_box += identify_state_matrix(data, B, quantile="normal").in_box(A)
    band = 4.0 * np.sqrt(0.95 * 0.05 / reps)
    assert ball / reps >= 0.95, ball / reps
    assert box / reps >= 0.95 - band, box / reps
    assert normal_box < box


def test_identification_from_saturated_probed_data_uses_the_applied_input():
    """The data equation holds for any input: saturated data identify A too."""
    data = collect_irl_data(PLANT, K0, Q, R, T=0.2, n_intervals=6, x0=[[2.0, 0.0], [0.0, 2.0],
                                                                        [-1.5, 1.0]],
                            input_bounds=(-1.0, 1.0), substeps=4)
    assert data.saturated.any()
    est = identify_state_matrix(data, B, estimator="ols")
    assert np.allclose(est.A_hat, A, atol=1e-6) and est.covers(A)


def test_identification_refuses_bad_input_naming_the_argument():
    data = _data(0)
    with pytest.raises(InvalidInputError, match="x_integral"):
        identify_state_matrix(data.__class__(**{**data.__dict__, "x_integral": None}), B)
    with pytest.raises(InvalidInputError, match="u_applied"):
        identify_state_matrix(data.__class__(**{**data.__dict__, "u_applied": None}), B)
    with pytest.raises(ShapeError, match="B"):
        identify_state_matrix(data, np.ones((3, 1)))
    with pytest.raises(InsufficientDataError, match="data"):
        identify_state_matrix(data.select(np.arange(len(data)) < 2), B, estimator="ols")
    with pytest.raises(InsufficientDataError, match="iv"):
        identify_state_matrix(data.select(np.arange(len(data)) < 3), B, estimator="iv")
    with pytest.raises(InvalidInputError, match="confidence"):
        identify_state_matrix(data, B, confidence=1.5)
    with pytest.raises(InvalidInputError, match="estimator"):
        identify_state_matrix(data, B, estimator="lasso")


# ------------------------------------------------------------------ the robust rate
def test_robust_decay_rate_matches_the_scalar_closed_form():
    """n = 1: x' = (a + d - b k) x, |d| <= rho: alpha = 2 (b k - a - rho) for any X > 0."""
    for a, b, k, rho, x in ((0.5, 2.0, 1.0, 0.3, 1.0), (-1.0, 1.0, 0.2, 0.1, 7.0)):
        got = robust_decay_rate([[a]], rho, [[b]], [[k]], [[x]])
        assert np.isclose(got, 2 * (b * k - a - rho), rtol=1e-9)


def test_robust_decay_rate_is_the_worst_case_over_the_ball(rng):
    """Petersen's lemma is lossless: a boundary member of the ball attains the rate (found by
    the rank-one maximiser of the top eigenvector), and none does better than it."""
    A_hat = rng.standard_normal((3, 3))
    Bm = rng.standard_normal((3, 2))
    K = np.linalg.lstsq(Bm, A_hat + 2 * np.eye(3), rcond=None)[0]
    X = np.eye(3) + 0.3 * np.ones((3, 3))
    rho = 0.4
    alpha = robust_decay_rate(A_hat, rho, Bm, K, X)
    P = np.linalg.inv(X)

    def residual(Am):
        return analysis.certificate_residual(Am, Bm, K, P, alpha)

    assert max(residual(Am) for Am in _ball_samples(A_hat, rho, rng)) <= 1e-9
    # ascend to the worst member: Δ = rho e f^T aligned with the top eigenvector
    Delta, worst = np.zeros((3, 3)), -np.inf
    L = np.linalg.cholesky(X)
    for _ in range(500):
        closed = A_hat + Delta - Bm @ K
        S = np.linalg.solve(L, np.linalg.solve(L, closed @ X + X @ closed.T).T) + alpha * np.eye(3)
        w, V = np.linalg.eigh(S)
        worst = max(worst, w[-1])
        e = np.linalg.solve(L.T, V[:, -1])  # L^-T v: the direction in x-coordinates
        f = X @ e
        Delta = 0.5 * Delta + 0.5 * rho * np.outer(e, f) / (np.linalg.norm(e) * np.linalg.norm(f))
        Delta *= min(1.0, rho / np.linalg.norm(Delta, 2))
    assert -1e-4 <= worst <= 1e-9


def test_robust_decay_rate_refuses_an_indefinite_X():
    with pytest.raises(NotPositiveDefiniteError, match="X"):
        robust_decay_rate([[0.0]], 0.1, [[1.0]], [[1.0]], [[-1.0]])


# ------------------------------------------------------------------ the direct update
def _cvxpy_alpha(A_hat, rho, Bm, g, thetas):
    """The same robust LMI written from scratch in cvxpy, maximised by bisection."""
    cp = pytest.importorskip("cvxpy")
    n, m = Bm.shape

    def feasible(alpha):
        X = cp.Variable((n, n), symmetric=True)
        Y = cp.Variable((m, n))
        mu = cp.Variable(len(thetas))
        cons = [X >> np.eye(n), cp.bmat([[X, Y.T], [Y, g**2 * np.eye(m)]]) >> 0]
        for v, theta in enumerate(thetas):
            M = A_hat @ X - (Bm * theta) @ Y
            block = cp.bmat([[M + M.T + alpha * X + mu[v] * rho**2 * np.eye(n), X],
                             [X, -mu[v] * np.eye(n)]])
            cons.append(0.5 * (block + block.T) << 0)
        problem = cp.Problem(cp.Minimize(cp.trace(X)), cons)
        problem.solve(solver=cp.CLARABEL)
        return problem.status == "optimal"

    low = 1e-6
    high = 2 * (np.linalg.norm(A_hat, 2) + rho + np.linalg.norm(Bm, 2) * g) + 1
    assert feasible(low)
    while high - low > 1e-8 * max(1.0, low):
        middle = 0.5 * (low + high)
        low, high = (middle, high) if feasible(middle) else (low, middle)
    return low


@pytest.mark.filterwarnings("ignore:Solution may be inaccurate")
@pytest.mark.parametrize("rho", [0.05, 0.3])
def test_direct_alpha_matches_an_independent_cvxpy_bisection(rho):
    res = direct_policy_update(B, _ball(A, rho), Q, R, K=K0, gain_bound=8.0)
    assert res.success and res.mode == "direct"
    reference = _cvxpy_alpha(A, rho, B, 8.0, [np.ones(1)])
    assert abs(res.decay_rate - reference) <= 1e-5 * reference


@pytest.mark.filterwarnings("ignore:Solution may be inaccurate")
def test_direct_alpha_with_saturation_matches_cvxpy_and_holds_at_every_vertex(rng):
    A2 = np.array([[0.2, 1.0], [0.0, -0.5]])
    B2 = np.eye(2)
    res = direct_policy_update(B2, _ball(A2, 0.1), Q, np.eye(2), gain_bound=5.0,
                               saturation=np.array([True, False]))
    assert res.success
    thetas = [np.array([1.0, 1.0]), np.array([0.0, 1.0])]
    assert abs(res.decay_rate - _cvxpy_alpha(A2, 0.1, B2, 5.0, thetas)) <= 1e-5 * res.decay_rate
    for theta in thetas:
        for Am in _ball_samples(A2, 0.1, rng, count=100):
            assert analysis.certificate_residual(Am, B2 * theta, res.K, res.lyapunov,
                                                 res.decay_rate) <= 1e-9


def test_direct_update_from_data_certifies_the_true_plant_and_the_ball(rng):
    data = _data(7, episodes=16)
    est = identify_state_matrix(data, B)
    assert est.covers(A)
    res = direct_policy_update(PLANT, data, Q, R, K=K0)
    assert res.certified and res.lyapunov is not None
    assert np.isclose(res.beta, est.rho)
    assert np.linalg.norm(res.K, 2) <= res.gain_bound * (1 + 1e-12)
    assert res.max_eigenvalue <= res.verify_tol
    P = res.lyapunov
    assert np.all(np.linalg.eigvalsh(P) > 0)
    # the true A (covered) and boundary / interior members of the ball
    assert analysis.certificate_residual(A, B, res.K, P, res.decay_rate) <= 0
    for Am in _ball_samples(est.A_hat, est.rho, rng):
        assert analysis.certificate_residual(Am, B, res.K, P, res.decay_rate) <= 1e-9
    # the exact recomputation is what is reported
    X = np.linalg.inv(P)
    assert res.decay_rate <= robust_decay_rate(est.A_hat, est.rho, B, res.K, X) * (1 + 1e-9)


def test_direct_update_refuses_when_the_ball_is_too_large():
    res = direct_policy_update(B, _ball(A, 5.0), Q, R, K=K0, gain_bound=8.0)
    assert not res.success and res.status == "infeasible"
    assert np.array_equal(res.K, K0) and "rho" in res.message
    assert res.lyapunov is None


def test_direct_update_refuses_bad_input_naming_the_argument():
    ball = _ball(A, 0.1)
    with pytest.raises(InvalidInputError, match="gain_constraints"):
        direct_policy_update(B, ball, Q, R, gain_constraints={"upper": np.zeros((1, 2))})
    with pytest.raises(InvalidInputError, match="solver_options"):
        direct_policy_update(B, ball, Q, R, solver_options={"maxiter": 3})
    with pytest.raises(ShapeError, match="K"):
        direct_policy_update(B, ball, Q, R, K=np.ones((2, 2)))
    with pytest.raises(InvalidInputError, match="gain_bound"):
        direct_policy_update(B, ball, Q, R, gain_bound=-1.0)
    with pytest.raises(ShapeError, match="data"):
        direct_policy_update(np.ones((3, 1)), ball, np.eye(3), R)
    with pytest.raises(InvalidInputError, match="x_integral"):
        data = _data(0)
        direct_policy_update(B, data.__class__(**{**data.__dict__, "x_integral": None}), Q, R)


def test_robust_rl_results_keep_their_fields_and_no_lyapunov():
    from robustlmi import robust_policy_update

    P = analysis.value_kernel(A, B, K0, Q, R)
    res = robust_policy_update(B, K0, P, 0.01 * np.abs(P), Q, R)
    assert res.certified and res.lyapunov is None


# ------------------------------------------------------------------ the learning loop
def test_learn_direct_keeps_every_certificate_where_the_ball_covers_A():
    from robustlmi.learning import learn
    from robustlmi.options import DataOptions, UpdateOptions
    from robustlmi.simulate import PlantEnvironment

    covered = 0
    for seed in range(3):
        env = PlantEnvironment(PLANT, [3.0, 0.0], measurement_noise=0.01, rng=seed)
        starts = 2 * np.random.default_rng(seed).standard_normal((8, 2))
        history = learn(env, K0, Q, R, n_iterations=3, n_intervals=6, T=0.2,
                        update_options=UpdateOptions(method="direct"),
                        data_options=DataOptions(restart=lambda iteration, s=starts: s))
        assert history.method == "direct" and np.isfinite(history.gain_bound)
        for record in history.records:
            assert record.mode == "direct" and record.status == "certified" and record.accepted
            assert record.decay_rate > 0 and record.gain_bound == history.gain_bound
            assert np.all(np.linalg.eigvalsh(record.lyapunov) > 0) and record.true_stable
            if record.box_covered:
                covered += 1
                assert record.certificate_residual <= 1e-9
                assert analysis.certificate_residual(A, B, record.K_next, record.lyapunov,
                                                     record.decay_rate) <= 1e-9
    assert covered >= 6


def test_learn_direct_refuses_windows_without_integrals_as_a_record():
    from robustlmi.learning import learn
    from robustlmi.options import UpdateOptions

    class NoIntegrals:
        """An environment whose data lack x_integral."""

        def __init__(self):
            from robustlmi.simulate import PlantEnvironment

            self.inner = PlantEnvironment(PLANT, [1.0, 0.0])
            self.B, self.true_A = B, A

        def state(self):
            return self.inner.state()

        def time(self):
            return self.inner.time()

        def run(self, K, n_intervals, T, Q, R):
            data = self.inner.run(K, n_intervals, T, Q, R)
            return data.__class__(**{**data.__dict__, "x_integral": None})

    history = learn(NoIntegrals(), K0, Q, R, n_iterations=1, n_intervals=8, T=0.2,
                    update_options=UpdateOptions(method="direct"))
    record = history.records[0]
    assert record.status == "critic_refused" and not record.accepted
    assert "x_integral" in record.message and np.array_equal(record.K_next, K0)
