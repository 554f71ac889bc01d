"""The learning loop on a noisy 2-state plant: robust RL keeps every accepted loop stable,
optimal RL can destabilise it, and the loop survives faults with its history."""

from __future__ import annotations

import json

import control
import numpy as np
import pytest

from robustlmi.apps import learning_demo
from robustlmi.exceptions import InvalidInputError
from robustlmi.learning import learn
from robustlmi.options import DataOptions, UpdateOptions
from robustlmi.simulate import PlantEnvironment


def test_robust_rl_accepts_only_stabilising_certified_gains():
    accepted = 0
    for seed in range(4):
        history = learning_demo.run_one("robust", seed, learning_demo.REGIMES["rich"])
        for record in history.records:
            if not record.accepted:
                assert np.array_equal(record.K_next, record.K) and record.message
                continue
            accepted += 1
            assert record.true_stable
            assert record.decay_rate > 0
            if record.box_covered:
                assert record.certificate_residual <= 1e-7 * np.abs(record.P_hat).max()
    assert accepted >= 4  # learning happens, it is not only refusals


def test_optimal_rl_destabilises_with_scarce_noisy_data():
    """The paper's comparison: with the same scarce data the Kleinman step goes unstable."""
    destabilised = 0
    for seed in range(3):
        robust = learning_demo.run_one("robust", seed, learning_demo.REGIMES["scarce"])
        optimal = learning_demo.run_one("optimal", seed, learning_demo.REGIMES["scarce"])
        assert all(r.true_stable for r in robust.records if r.accepted)
        destabilised += any(r.accepted and not r.true_stable for r in optimal.records)
    assert destabilised >= 1


def _env(seed=0, **kwargs):
    A, B = learning_demo.A, learning_demo.B
    return PlantEnvironment(control.ss(A, B, np.eye(2), 0), [3.0, 0.0], rng=seed, **kwargs)


def _restart(seed, count=12, amplitude=3.0):
    rng = np.random.default_rng(seed)

    def restart(iteration):
        angle = rng.uniform(0, 2 * np.pi, count)
        return amplitude * np.c_[np.cos(angle), np.sin(angle)]

    return restart


def test_frequent_mode_falls_back_when_the_orthant_is_left():
    history = learn(_env(1, measurement_noise=0.01), learning_demo.K0, learning_demo.Q,
                    learning_demo.R, n_iterations=6, n_intervals=6, T=0.2,
                    update_options=UpdateOptions(mode="frequent"),
                    data_options=DataOptions(restart=_restart(3)))
    frequent = [r for r in history.records if r.accepted and r.mode == "frequent"]
    assert frequent, "no frequent-mode update was accepted"
    assert all(r.sign_pattern is not None for r in frequent)
    # episodes restart at random angles, so the orthant is left and the loop reports it
    assert any(r.orthant_exit for r in history.records)
    assert all(r.true_stable for r in history.records if r.accepted)


def test_keyboard_interrupt_returns_history():
    def stop(record):
        if record.iteration == 2:
            raise KeyboardInterrupt

    history = learn(_env(), learning_demo.K0, learning_demo.Q, learning_demo.R, n_iterations=10,
                    n_intervals=6, T=0.2, callback=stop,
                    data_options=DataOptions(restart=_restart(0)))
    assert history.interrupted and len(history.records) == 3


def test_fixed_policy_and_json_history():
    history = learn(_env(measurement_noise=0.02), learning_demo.K0, learning_demo.Q,
                    learning_demo.R, n_iterations=2, n_intervals=6, T=0.2,
                    update_options=UpdateOptions(method="fixed"),
                    data_options=DataOptions(restart=_restart(0)))
    assert history.n_accepted == 0 and np.array_equal(history.K, learning_demo.K0)
    assert all(r.box_covered is not None for r in history.records if r.P_hat is not None)
    text = json.dumps(history.to_dict())
    assert json.loads(text)["records"][0]["status"] == "fixed"


def test_critic_refusal_is_recorded_not_raised():
    # one episode of 3 intervals cannot identify 3 coefficients (N must exceed p); given as a
    # restart (one start), since learn refuses up front a single trajectory that could never
    # be enough (test_bad_inputs)
    one_start = DataOptions(restart=lambda iteration: np.array([[3.0, 0.0]]))
    history = learn(_env(), learning_demo.K0, learning_demo.Q, learning_demo.R, n_iterations=2,
                    n_intervals=3, T=0.1, data_options=one_start)
    assert [r.status for r in history.records] == ["critic_refused"] * 2
    assert "n(n+1)/2" in history.records[0].message


def test_saturated_intervals_are_dropped():
    history = learn(_env(input_bounds=(-2.0, 2.0)), learning_demo.K0, learning_demo.Q,
                    learning_demo.R, n_iterations=1, n_intervals=8, T=0.2,
                    data_options=DataOptions(restart=_restart(0, count=4, amplitude=1.0)))
    assert history.records[0].n_dropped_saturated > 0


def test_bad_method_is_rejected():
    with pytest.raises(InvalidInputError, match="method must be"):
        learn(_env(), learning_demo.K0, learning_demo.Q, learning_demo.R, n_iterations=1,
              n_intervals=6, T=0.1, update_options=UpdateOptions(method="greedy"))


def test_interrupted_run_can_be_resumed():
    def stop(record):
        if record.iteration == 1:
            raise KeyboardInterrupt

    kwargs = dict(n_intervals=6, T=0.2, data_options=DataOptions(restart=_restart(0)))
    history = learn(_env(), learning_demo.K0, learning_demo.Q, learning_demo.R, n_iterations=5,
                    callback=stop, **kwargs)
    assert history.interrupted and len(history.records) == 2
    resumed = learn(_env(), learning_demo.K0, learning_demo.Q, learning_demo.R, n_iterations=2,
                    resume=history, **kwargs)
    assert resumed is history and not resumed.interrupted
    assert [r.iteration for r in resumed.records] == [0, 1, 2, 3]
    assert np.array_equal(resumed.records[2].K, history.records[1].K_next)


def test_environment_failure_keeps_the_history():
    """An open-loop unstable plant under a destabilising gain diverges; the loop stops with
    the error and keeps what it had."""
    A, B = learning_demo.A, learning_demo.B
    env = PlantEnvironment(lambda t, x, u: A @ x + B @ u + x**3, [3.0, 3.0], B=B)  # blows up
    history = learn(env, np.array([[0.0, 0.0]]), learning_demo.Q, learning_demo.R, n_iterations=5,
                    n_intervals=6, T=1.0, update_options=UpdateOptions(method="fixed"))
    assert history.error and "iteration" in history.error
    assert len(history.records) < 5


def test_default_gain_bound_is_fixed_for_the_run():
    from robustlmi.update import default_gain_bound

    history = learning_demo.run_one("robust", 0, learning_demo.REGIMES["rich"])
    first = next(r for r in history.records if r.P_hat is not None)
    expected = default_gain_bound(learning_demo.K0, first.P_hat, learning_demo.B,
                                  learning_demo.R)
    assert np.isclose(history.gain_bound, expected)
    assert all(np.linalg.norm(K, 2) <= expected * (1 + 1e-6) for K in history.gains)


def test_learning_demo_counts_the_same_on_one_or_two_workers(tmp_path):
    """The demo script's report from two joblib workers equals a serial run seed by seed, and
    its counts are those of the runs themselves."""
    serial, parallel = tmp_path / "serial.json", tmp_path / "parallel.json"
    assert learning_demo.main(["--seeds", "2", "--json", str(serial), "--no-progress"]) == 0
    assert learning_demo.main(["--seeds", "2", "--jobs", "2", "--json", str(parallel),
                               "--no-progress"]) == 0
    report = json.loads(serial.read_text())
    assert report == json.loads(parallel.read_text())
    rich = report["rich"]["robust"]
    runs = [learning_demo.run_one("robust", seed, learning_demo.REGIMES["rich"])
            for seed in range(2)]
    assert rich["runs"] == 2
    assert rich["accepted_updates"] == sum(h.n_accepted for h in runs)
    with pytest.raises(SystemExit):
        learning_demo.main(["--seeds", "0"])


def _exit_restart(seed):
    rng = np.random.default_rng(seed)

    def restart(iteration):
        angle = rng.uniform(0, 2 * np.pi, 12)
        return 3.0 * np.c_[np.cos(angle), np.sin(angle)]

    return restart


def test_orthant_fallback_obeys_the_gain_constraints():
    """After an orthant exit the loop applies a general-mode fallback gain. It must obey the
    user's gain constraints like every other gain (the fallback was computed without them and
    broke the bound in every seed: K = [4.08, 2.52] against upper = [3.2, 2.2])."""
    from robustlmi.lmi import GainConstraints

    upper = np.array([[3.2, 2.2]])
    constraints = GainConstraints(lower=np.zeros((1, 2)), upper=upper)
    for seed in range(3):
        history = learn(_env(seed, measurement_noise=0.01), learning_demo.K0, learning_demo.Q,
                        learning_demo.R, n_iterations=6, n_intervals=6, T=0.2,
                        update_options=UpdateOptions(mode="frequent", gain_constraints=constraints),
                        data_options=DataOptions(restart=_exit_restart(seed)))
        assert sum(r.orthant_exit for r in history.records) >= 2
        applied = [r.K for r in history.records[1:] if not np.array_equal(r.K, learning_demo.K0)]
        assert applied
        for K in applied:
            assert np.all(K <= upper + 1e-9) and np.all(K >= -1e-9), K


def test_orthant_fallback_certifies_the_same_saturated_loop(monkeypatch):
    """The fallback update gets the loop's saturation, constraints, bound and solver."""
    import robustlmi.learning as learning_module
    from robustlmi.lmi import GainConstraints

    calls = []
    real = learning_module.robust_policy_update

    def spy(*args, **kwargs):
        calls.append(kwargs)
        return real(*args, **kwargs)

    monkeypatch.setattr(learning_module, "robust_policy_update", spy)
    constraints = GainConstraints(upper=np.array([[10.0, 10.0]]))
    # open-loop stable, so that the saturated loop (whose all-saturated vertex is the open
    # loop) can be certified at all
    A = np.array([[-1.0, 1.0], [0.0, -2.0]])
    env = PlantEnvironment(control.ss(A, learning_demo.B, np.eye(2), 0), [3.0, 0.0], rng=0,
                           measurement_noise=0.01)
    history = learn(env, learning_demo.K0, learning_demo.Q, learning_demo.R, n_iterations=4,
                    n_intervals=6, T=0.2,
                    update_options=UpdateOptions(mode="frequent", saturation=(-50.0, 50.0),
                                                 gain_constraints=constraints, solver="clarabel"),
                    data_options=DataOptions(restart=_exit_restart(0)))
    assert any(r.accepted and r.mode == "frequent" for r in history.records)
    fallbacks = [c for c in calls if c["mode"] == "general"]
    assert fallbacks
    for call in fallbacks:
        assert call["saturation"] == (-50.0, 50.0)
        assert call["gain_constraints"] is constraints and call["solver"] == "clarabel"


def test_misspelt_solver_option_fails_before_the_first_update():
    from robustlmi.exceptions import InputTypeError

    with pytest.raises(InputTypeError, match="max_iters"):
        learn(_env(0), learning_demo.K0, learning_demo.Q, learning_demo.R, n_iterations=2,
              n_intervals=6, T=0.2, update_options=UpdateOptions(solver_options={"max_iters": 5}))


def test_refusals_before_the_actor_record_a_documented_mode():
    """A critic refusal records the update mode (it recorded the method, ``"robust"``, which is
    not a mode), and statuses and modes are the named enums that compare equal to strings."""
    from robustlmi.enums import Method, Mode, Status

    one_start = DataOptions(restart=lambda iteration: np.array([[3.0, 0.0]]))
    history = learn(_env(0), learning_demo.K0, learning_demo.Q, learning_demo.R, n_iterations=1,
                    n_intervals=1, T=0.2,  # 1 interval < 3 unknowns + 1
                    update_options=UpdateOptions(mode="frequent"), data_options=one_start)
    record = history.records[0]
    assert record.status is Status.CRITIC_REFUSED and record.status == "critic_refused"
    assert record.mode is Mode.FREQUENT
    fixed = learn(_env(0), learning_demo.K0, learning_demo.Q, learning_demo.R, n_iterations=1,
                  n_intervals=1, T=0.2, update_options=UpdateOptions(method="fixed"),
                  data_options=one_start).records[0]
    assert fixed.mode is Method.FIXED
    assert json.loads(json.dumps({"status": record.status})) == {"status": "critic_refused"}
