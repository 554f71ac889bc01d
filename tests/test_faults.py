"""Faults and bad input: each ends in a typed error, or in ``success=False`` with a reason, and
never in a crash that loses the learning history.

Faults are injected with small environment wrappers (NaN samples, a sign change inside an
interval, Ctrl-C in the middle of a data window) around :class:`PlantEnvironment`, or by giving
the solvers tiny iteration limits.
"""

from __future__ import annotations

import control
import numpy as np
import pytest
from scipy import linalg

import robustlmi.learning as learning
from robustlmi import analysis, fit_value_function, robust_policy_update
from robustlmi.apps.safety_study import ExactLinearEnvironment, certificate_violation
from robustlmi.enums import REFUSALS as ACTOR_REFUSALS
from robustlmi.enums import Status
from robustlmi.exceptions import (
    InsufficientDataError,
    InsufficientExcitationError,
    NonFiniteError,
)
from robustlmi.learning import learn
from robustlmi.options import DataOptions, UpdateOptions
from robustlmi.simulate import IRLData, PlantEnvironment

A = np.array([[0.0, 1.0], [1.0, -1.0]])  # open-loop eigenvalues 0.618 and -1.618
B = np.array([[0.0], [1.0]])
K0 = np.array([[3.0, 2.0]])  # closed-loop eigenvalues -1 and -2
Q, R = np.eye(2), np.eye(1)
# what the actor refuses with, and the learning loop's own refusals of the actor and critic
REFUSALS = ACTOR_REFUSALS | {Status.ACTOR_REFUSED, Status.CRITIC_REFUSED}


def plant_env(seed=0, x0=(1.0, 0.0), **kwargs):
    return PlantEnvironment(control.ss(A, B, np.eye(2), 0), list(x0), rng=seed, **kwargs)


def episodes(count=6):
    """Deterministic restarts: the initial states of window i depend on i only."""

    def restart(iteration):
        angle = np.random.default_rng(iteration).uniform(0.0, 2.0 * np.pi, count)
        return np.c_[np.cos(angle), np.sin(angle)]

    return restart


class Wrapper:
    """An environment that forwards to another one and counts its ``run`` calls."""

    def __init__(self, env):
        self.env = env
        self.B = env.B
        self.true_A = getattr(env, "true_A", None)
        self.calls = 0
        self.gains = []

    def state(self):
        return self.env.state()

    def time(self):
        return self.env.time()

    def reset(self, x0, t0=0.0):
        self.env.reset(x0, t0)

    def run(self, K, n_intervals, T, Q, R):
        self.gains.append(np.array(K, dtype=float))
        data = self.env.run(K, n_intervals, T, Q, R)
        self.calls += 1
        return self.alter(self.calls - 1, data)

    def alter(self, call, data):
        return data


def replace(data, **fields):
    values = dict(x_start=data.x_start, x_end=data.x_end, cost=data.cost, t_start=data.t_start,
                  T=data.T, saturated=data.saturated, sign_changed=data.sign_changed,
                  u_applied=data.u_applied)
    values.update(fields)
    return IRLData(**values)


def exact_rows(count=12, seed=0):
    env = plant_env()
    rng = np.random.default_rng(seed)
    parts = []
    for _ in range(count // 2):
        env.reset(rng.standard_normal(2))
        parts.append(env.run(K0, 2, 0.2, Q, R))
    return IRLData.concatenate(parts)


# ---------------------------------------------------------------------- non-finite samples
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("where", ["x_start", "x_end", "cost"])
def test_critic_rejects_non_finite_samples(where, bad):
    data = exact_rows()
    arrays = {"x_start": data.x_start.copy(), "x_end": data.x_end.copy(),
              "cost": data.cost.copy()}
    arrays[where].flat[3] = bad
    with pytest.raises(NonFiniteError, match=where):
        fit_value_function(arrays["x_start"], arrays["x_end"], arrays["cost"])


class NaNSamples(Wrapper):
    """Corrupts one measured state of the given ``run`` calls with NaN (and a cost with inf)."""

    def __init__(self, env, bad_calls):
        super().__init__(env)
        self.bad_calls = set(bad_calls)

    def alter(self, call, data):
        if call not in self.bad_calls:
            return data
        x_end, cost = data.x_end.copy(), data.cost.copy()
        x_end[0, 1] = np.nan
        cost[-1] = np.inf
        return replace(data, x_end=x_end, cost=cost)


@pytest.mark.parametrize("method", ["robust", "optimal"])
def test_loop_records_a_nan_batch_and_goes_on(method):
    count = 6  # run calls per window: one per episode
    env = NaNSamples(plant_env(), bad_calls=[count + 2])  # inside the window of iteration 1
    history = learn(env, K0, Q, R, n_iterations=4, n_intervals=2, T=0.2,
                    update_options=UpdateOptions(method=method),
                    data_options=DataOptions(restart=episodes(count)))
    assert len(history.records) == 4 and not history.error and not history.interrupted
    bad = history.records[1]
    assert bad.status == "critic_refused" and not bad.accepted
    assert "NaN or infinite" in bad.message and bad.P_hat is None
    assert np.array_equal(bad.K_next, bad.K)
    assert np.array_equal(history.records[2].K, bad.K)  # the gain in force is kept
    for record in (history.records[0], history.records[2], history.records[3]):
        assert record.P_hat is not None and np.all(np.isfinite(record.P_hat))


class NaNState(Wrapper):
    """Returns a NaN measurement from ``state()`` once, after the given number of runs."""

    def __init__(self, env, after):
        super().__init__(env)
        self.after, self.done = after, False

    def state(self):
        if self.calls >= self.after and not self.done:
            self.done = True
            return np.array([np.nan, 0.0])
        return self.env.state()


def test_nan_state_in_frequent_mode_is_refused_by_the_actor():
    env = NaNState(plant_env(), after=6)
    history = learn(env, K0, Q, R, n_iterations=3, n_intervals=2, T=0.2,
                    update_options=UpdateOptions(mode="frequent"),
                    data_options=DataOptions(restart=episodes(6)))
    assert len(history.records) == 3
    refused = [r for r in history.records if r.status == "actor_refused"]
    assert len(refused) == 1 and "NaN" in refused[0].message
    assert np.array_equal(refused[0].K_next, refused[0].K)


# ---------------------------------------------------------------------- sign change
class SignChangeInside(Wrapper):
    """Reports a sign change inside the first interval run under ``target`` (the end points
    stay where they are, so only the inside-interval flag can reveal it)."""

    def __init__(self, env):
        super().__init__(env)
        self.target, self.fired = None, False

    def alter(self, call, data):
        if (self.target is not None and not self.fired
                and np.array_equal(self.gains[-1], self.target)):
            self.fired = True
            flags = data.sign_changed.copy()
            flags[0] = True
            return replace(data, sign_changed=flags)
        return data


def test_sign_change_inside_a_frequent_interval_falls_back():
    env = SignChangeInside(plant_env(x0=(2.0, 0.5)))

    def arm(record):
        if record.accepted and record.mode == "frequent" and env.target is None:
            env.target = record.K_next

    history = learn(env, K0, Q, R, n_iterations=3, n_intervals=8, T=0.1, callback=arm,
                    update_options=UpdateOptions(mode="frequent"))
    first, second = history.records[0], history.records[1]
    assert first.accepted and first.mode == "frequent" and first.sign_pattern is not None
    assert env.fired and second.orthant_exit
    # the loop fell back to the general-mode update from the same estimate (or to K_i)
    fallback = robust_policy_update(B, first.K, first.P_hat, first.D, Q, R, mode="general",
                                    gain_bound=history.gain_bound)
    expected = fallback.K if fallback.success else first.K
    assert np.allclose(second.K, expected, rtol=1e-10, atol=1e-12)
    assert not np.array_equal(second.K, first.K_next)
    # the data of the abandoned gain were discarded: the estimate is exactly the kernel of the
    # fallback gain (noise-free data)
    true_P = analysis.value_kernel(A, B, second.K, Q, R)
    assert np.allclose(second.P_hat, true_P, rtol=1e-7, atol=1e-9)


def test_a_window_is_collected_under_one_gain_when_an_episode_starts_outside_the_orthant():
    env = Wrapper(plant_env())
    patterns = {}

    def restart(iteration):
        s = patterns.get("s")
        if s is None:
            angle = np.random.default_rng(iteration).uniform(0.0, 2.0 * np.pi, 6)
            return np.c_[np.cos(angle), np.sin(angle)]
        inside = s * np.array([0.8, 0.6])
        # two episodes in the orthant, then one outside it (the switch), then varied starts
        return np.vstack([inside, inside, -inside, [0.3, 0.9], [-0.9, 0.2], [0.5, -0.5]])

    def remember(record):
        if record.accepted and record.mode == "frequent" and "s" not in patterns:
            patterns["s"] = record.sign_pattern
            patterns["calls"] = env.calls

    history = learn(env, K0, Q, R, n_iterations=2, n_intervals=2, T=0.2, callback=remember,
                    update_options=UpdateOptions(mode="frequent"),
                    data_options=DataOptions(restart=restart))
    assert history.records[0].accepted and history.records[1].orthant_exit
    # the episodes run under the abandoned gain before the switch are discarded: the window
    # the critic saw is the episodes from the switch on (four of six, two intervals each),
    # all under the fallback gain, whose kernel the noise-free estimate equals exactly
    window = env.gains[patterns["calls"]:]
    switch = next(i for i, K in enumerate(window)
                  if np.array_equal(K, history.records[1].K))
    assert all(np.array_equal(K, history.records[1].K) for K in window[switch:])
    assert history.records[1].n_samples == 2 * (6 - 2)
    true_P = analysis.value_kernel(A, B, history.records[1].K, Q, R)
    assert np.allclose(history.records[1].P_hat, true_P, rtol=1e-7, atol=1e-9)


# ---------------------------------------------------------------------- solver limits
@pytest.mark.parametrize("mode", ["general", "frequent"])
@pytest.mark.parametrize("solver", ["clarabel", "picos"])
def test_solver_iteration_limit_is_refused(solver, mode):
    P = analysis.value_kernel(A, B, K0, Q, R)
    res = robust_policy_update(B, K0, P, 0.01 * np.abs(P), Q, R, mode=mode,
                               x=np.array([1.0, -1.0]), solver=solver,
                               solver_options={"max_iter": 1})
    assert not res.success and res.status in REFUSALS
    assert np.array_equal(res.K, K0) and np.isnan(res.decay_rate) and res.message
    assert res.solver_status in ("iteration_limit", "error", "inaccurate")


@pytest.mark.parametrize("options", [{"max_iter": 2}, {"max_iter": 3}, {"max_iter": 5},
                                     {"tol": 1e-1}, {"tol": 1e-3}])
def test_inaccurate_solutions_are_used_only_with_a_true_certificate(options):
    """A truncated or loose solve may still return a usable point: it is accepted only if the
    exact decay rate of that point certifies it, and then the certificate holds on the true
    plant (whose P is in the box)."""
    P = analysis.value_kernel(A, B, K0, Q, R)
    accepted = 0
    for mode in ("general", "frequent"):
        res = robust_policy_update(B, K0, P, 0.01 * np.abs(P), Q, R, mode=mode,
                                   x=np.array([1.0, -1.0]), solver="clarabel",
                                   solver_options=options)
        if not res.success:
            assert np.array_equal(res.K, K0) and res.status in REFUSALS and res.message
            continue
        accepted += 1
        pattern = res.sign_pattern if mode == "frequent" else None
        assert certificate_violation(A, B, K0, res.K, Q, R, res.decay_rate, pattern) <= 1e-9
    assert accepted >= 1


def test_loop_survives_a_solver_that_always_hits_its_limit():
    """With the backend limited to one iteration every update is refused with a reason (and
    the reason names the early stop), and the history is complete."""
    history = learn(plant_env(), K0, Q, R, n_iterations=3, n_intervals=2, T=0.2,
                    update_options=UpdateOptions(solver="clarabel", solver_options={"max_iter": 1}),
                    data_options=DataOptions(restart=episodes(6)))
    assert len(history.records) == 3 and not history.error
    assert all(not r.accepted and r.status in REFUSALS and r.message for r in history.records)
    assert np.array_equal(history.K, K0)


# ---------------------------------------------------------------------- bad initial gain
@pytest.mark.parametrize("noise", [0.0, 0.01, 0.1])
@pytest.mark.parametrize("mode", ["general", "frequent"])
def test_a_destabilising_initial_gain_is_never_updated(noise, mode):
    """Under K0 = [0.5, 0.5] the loop is unstable (eigenvalue +0.28). The data are consistent
    with the Lyapunov solution of the unstable loop, which is indefinite: the critic returns
    an indefinite estimate and the actor refuses; no certificate is ever claimed."""
    bad = np.array([[0.5, 0.5]])
    assert not analysis.is_stabilizing(A, B, bad)
    history = learn(plant_env(measurement_noise=noise), bad, Q, R, n_iterations=3, n_intervals=2,
                    T=0.2, update_options=UpdateOptions(mode=mode),
                    data_options=DataOptions(restart=episodes(8)))
    assert len(history.records) == 3 and not history.error
    for record in history.records:
        assert not record.accepted and record.status in REFUSALS
        assert record.status != "certified" and np.isnan(record.decay_rate)
        assert np.array_equal(record.K_next, bad) and record.true_stable is False
        assert record.box_covered is None  # there is no true value kernel to cover
    if noise == 0.0:
        lyapunov = linalg.solve_continuous_lyapunov((A - B @ bad).T, -(Q + bad.T @ R @ bad))
        for record in history.records:
            assert record.status == "actor_refused" and "positive definite" in record.message
            assert np.allclose(record.P_hat, lyapunov, rtol=1e-8)
            assert np.linalg.eigvalsh(record.P_hat)[0] < 0


# ---------------------------------------------------------------------- excitation
def test_data_on_a_line_raise_insufficient_excitation():
    data = exact_rows()
    direction = np.array([0.6, 0.8])
    x_start = np.outer(np.arange(1.0, 13.0), direction)
    with pytest.raises(InsufficientExcitationError, match="insufficient excitation") as info:
        fit_value_function(x_start, 0.5 * x_start, data.cost)
    assert info.value.rank < info.value.required_rank == 3
    assert info.value.weak_directions


def test_too_few_samples_and_bad_conditioning_raise():
    data = exact_rows()
    with pytest.raises(InsufficientDataError, match="n\\(n\\+1\\)/2"):
        fit_value_function(data.x_start[:3], data.x_end[:3], data.cost[:3])
    with pytest.raises(InsufficientExcitationError, match="max_condition"):
        fit_value_function(data.x_start, data.x_end, data.cost, max_condition=1.0)


def test_loop_on_an_eigenvector_trajectory_refuses_every_update():
    """From an eigenvector of A - B K0 the state stays on a line: the regressor has rank 1,
    every window is refused by the critic, and the gain is kept."""
    closed = A - B @ K0
    values, vectors = np.linalg.eig(closed)
    start = np.real(vectors[:, np.argmax(values.real)])
    history = learn(plant_env(x0=start), K0, Q, R, n_iterations=3, n_intervals=8, T=0.2)
    assert len(history.records) == 3
    for record in history.records:
        assert record.status == "critic_refused" and "insufficient excitation" in record.message
        assert record.rank == 1 and np.array_equal(record.K_next, K0)


# ---------------------------------------------------------------------- Ctrl-C
class InterruptLater(Wrapper):
    """Raises KeyboardInterrupt in the ``countdown``-th ``run`` call after being armed."""

    def __init__(self, env):
        super().__init__(env)
        self.countdown = None

    def run(self, K, n_intervals, T, Q, R):
        if self.countdown is not None:
            self.countdown -= 1
            if self.countdown == 0:
                self.countdown = None
                raise KeyboardInterrupt
        return super().run(K, n_intervals, T, Q, R)


def _same_records(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert x.iteration == y.iteration and x.status == y.status
        assert np.allclose(x.K, y.K, rtol=1e-12) and np.allclose(x.K_next, y.K_next, rtol=1e-12)


@pytest.mark.parametrize("mode", ["general", "frequent"])
def test_ctrl_c_mid_window_keeps_the_history_and_resume_continues(mode):
    kwargs = dict(n_intervals=2, T=0.2, update_options=UpdateOptions(mode=mode),
                  data_options=DataOptions(restart=episodes(6)))
    reference = learn(ExactLinearEnvironment(A, B, [1.0, 0.0]), K0, Q, R, n_iterations=5,
                      **kwargs)
    env = InterruptLater(ExactLinearEnvironment(A, B, [1.0, 0.0]))

    def arm(record):  # Ctrl-C in the middle of the data window of iteration 2
        if record.iteration == 1:
            env.countdown = 3

    history = learn(env, K0, Q, R, n_iterations=5, callback=arm, **kwargs)
    assert history.interrupted and not history.error
    _same_records(history.records, reference.records[:2])
    resumed = learn(env, K0, Q, R, n_iterations=3, resume=history, **kwargs)
    assert resumed is history and not resumed.interrupted
    assert [r.iteration for r in resumed.records] == [0, 1, 2, 3, 4]
    if mode == "general":  # frequent mode restarts without the orthant of the gain in force
        _same_records(resumed.records, reference.records)
    assert np.array_equal(resumed.records[2].K, history.records[1].K_next)


def test_ctrl_c_inside_the_actor_keeps_the_history(monkeypatch):
    calls = {"n": 0}

    def slow_update(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return robust_policy_update(*args, **kwargs)

    monkeypatch.setattr(learning, "robust_policy_update", slow_update)
    history = learn(plant_env(), K0, Q, R, n_iterations=6, n_intervals=2, T=0.2,
                    data_options=DataOptions(restart=episodes(6)))
    assert history.interrupted and len(history.records) == 2
    assert all(r.P_hat is not None for r in history.records)


# ---------------------------------------------------------------------- unexpected errors
class Broken(Wrapper):
    def alter(self, call, data):
        if call == 8:
            raise np.linalg.LinAlgError("SVD did not converge")  # not a RobustLMIError
        return data


def test_an_unexpected_environment_error_keeps_the_history():
    env = Broken(plant_env())
    history = learn(env, K0, Q, R, n_iterations=3, n_intervals=2, T=0.2,
                    data_options=DataOptions(restart=episodes(6)))
    assert history.error and len(history.records) == 1


def _fast_plant(blocks: int, extra_pole: bool):
    """Block-diagonal copies of a loop with poles -10 and -20 (|lambda| T = 20 at T = 1)."""
    fast = np.array([[0.0, 1.0], [-200.0, -30.0]])
    parts = [fast] * blocks + ([np.array([[-15.0]])] if extra_pole else [])
    return linalg.block_diag(*parts)


@pytest.mark.parametrize("blocks, extra_pole", [
    (1, False),  # n = 2: the Kronecker-sum path of PlantEnvironment (n <= 12)
    (6, True),  # n = 13: per-interval Van Loan on T / 2^k with exact doubling
])
def test_plant_environment_cost_is_exact_for_a_fast_loop(blocks, extra_pole):
    A_fast = _fast_plant(blocks, extra_pole)
    n = A_fast.shape[0]
    B_fast, K_zero = np.eye(n)[:, :1], np.zeros((1, n))
    Q_fast = np.eye(n)
    env = PlantEnvironment(control.ss(A_fast, B_fast, np.eye(n), 0), np.ones(n))
    P = analysis.value_kernel(A_fast, B_fast, K_zero, Q_fast, R)
    data = env.run(K_zero, 1, 1.0, Q_fast, R)
    identity = data.x_start[0] @ P @ data.x_start[0] - data.x_end[0] @ P @ data.x_end[0]
    assert data.cost[0] == pytest.approx(identity, rel=1e-8)
