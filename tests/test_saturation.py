"""Saturation-aware certificates (sector vertices) and structural gain constraints."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy import integrate

from robustlmi import analysis, robust_policy_update
from robustlmi.exceptions import InvalidInputError, ShapeError
from robustlmi.lmi import GainConstraints, PolicyLMI, saturation_vertices

from .test_update import covering_box


def stable_plant(rng, n, m):
    """Open-loop stable (so the all-saturated vertex can be certified) with a gain K."""
    while True:
        A = rng.standard_normal((n, n))
        A -= (np.max(np.linalg.eigvals(A).real) + rng.uniform(0.2, 1.0)) * np.eye(n)
        B = rng.standard_normal((n, m))
        K = 0.3 * rng.standard_normal((m, n))
        if analysis.is_stabilizing(A, B, K):
            return A, B, K


def instance(rng, n=2, m=1, fraction=0.05):
    A, B, K = stable_plant(rng, n, m)
    Q, R = np.eye(n), np.eye(m)
    P = analysis.value_kernel(A, B, K, Q, R)
    P_hat, D = covering_box(rng, P, fraction)
    return A, B, K, Q, R, P, P_hat, D


def test_vertices():
    vertices = saturation_vertices([True, False, True])
    assert len(vertices) == 4 and vertices[0].tolist() == [1, 1, 1]
    assert {tuple(v) for v in vertices} == {(1, 1, 1), (0, 1, 1), (1, 1, 0), (0, 1, 0)}


@pytest.mark.parametrize("solver", ["clarabel", "picos", "structured"])
def test_sector_certificate_holds_at_every_vertex_on_true_plant(rng, solver):
    """With u = theta (-K x), theta in [0, 1], Vdot + alpha V is affine in theta: the
    certificate must hold for the true P at theta = 0 and theta = 1."""
    accepted = 0
    for _ in range(6):
        A, B, K, Q, R, P, P_hat, D = instance(rng, n=3)
        res = robust_policy_update(B, K, P_hat, D, Q, R, saturation=(0.0, np.inf),
                                   solver=solver)
        if not res.success:
            assert np.array_equal(res.K, K)
            continue
        accepted += 1
        for theta in (0.0, 0.5, 1.0):
            residual = analysis.certificate_residual(A, B, theta * res.K, P, res.decay_rate)
            assert residual <= 1e-7 * np.abs(P).max() * 10
        assert "saturation" in res.message
    assert accepted >= 3


def test_saturated_loop_decays_at_the_certified_rate(rng):
    """Simulate u = max(0, -K x) on the true plant: V = x^T P x decays like exp(-alpha t)."""
    A, B, K, Q, R, P, P_hat, D = instance(rng, n=2)
    res = robust_policy_update(B, K, P_hat, D, Q, R, saturation=(0.0, np.inf))
    assert res.success

    def rhs(t, x):
        return A @ x + B @ np.maximum(0.0, -res.K @ x)

    for _ in range(5):
        x0 = rng.standard_normal(2)
        sol = integrate.solve_ivp(rhs, (0, 10), x0, rtol=1e-10, atol=1e-12, max_step=0.01)
        V = np.einsum("it,ij,jt->t", sol.y, P, sol.y)
        assert np.all(V * np.exp(res.decay_rate * sol.t) <= V[0] * (1 + 1e-6))


def test_saturation_never_gives_a_larger_rate(rng):
    for _ in range(5):
        A, B, K, Q, R, P, P_hat, D = instance(rng, n=3, m=2)
        plain = robust_policy_update(B, K, P_hat, D, Q, R, solver="clarabel")
        sat = robust_policy_update(B, K, P_hat, D, Q, R, solver="clarabel",
                                   saturation=(np.zeros(2), np.full(2, np.inf)))
        if sat.success:
            assert plain.success
            assert sat.decay_rate <= plain.decay_rate * (1 + 1e-6)
            lmi = PolicyLMI(B, K, P_hat, D, Q, R, gain_bound=sat.gain_bound,
                            saturating=np.array([True, True]))
            assert lmi.n_vertices == 4


def test_backends_agree_with_saturation(rng):
    for _ in range(4):
        A, B, K, Q, R, P, P_hat, D = instance(rng, n=3)
        results = [robust_policy_update(B, K, P_hat, D, Q, R, solver=name,
                                        saturation=(0.0, np.inf))
                   for name in ("clarabel", "picos", "structured")]
        assert len({r.success for r in results}) == 1
        if results[0].success:
            rates = [r.decay_rate for r in results]
            assert np.allclose(rates, rates[0], rtol=1e-5)


def test_unstable_open_loop_cannot_be_certified_under_saturation(plant2):
    """The all-saturated vertex is the open loop: an unstable A admits no certificate."""
    A, B, K = plant2
    Q, R = np.eye(2), np.eye(1)
    P = analysis.value_kernel(A, B, K, Q, R)
    res = robust_policy_update(B, K, P, 0.001 * np.abs(P), Q, R, saturation=(-1.0, 1.0))
    assert not res.success and np.array_equal(res.K, K)
    assert robust_policy_update(B, K, P, 0.001 * np.abs(P), Q, R).success


@pytest.mark.parametrize("solver", ["clarabel", "picos", "structured"])
def test_sign_constraints_are_respected(rng, solver):
    checked = 0
    for _ in range(6):
        A, B, K, Q, R, P, P_hat, D = instance(rng, n=2)
        free = robust_policy_update(B, K, P_hat, D, Q, R, solver="clarabel")
        if not free.success:
            continue
        # forbid the sign the unconstrained optimum takes in its largest entry
        j = int(np.argmax(np.abs(free.K[0])))
        upper = np.full((1, 2), np.inf)
        lower = np.full((1, 2), -np.inf)
        if free.K[0, j] > 0:
            upper[0, j] = 0.0
        else:
            lower[0, j] = 0.0
        res = robust_policy_update(B, K, P_hat, D, Q, R, solver=solver,
                                   gain_constraints=GainConstraints(lower=lower, upper=upper))
        if res.success:
            checked += 1
            assert res.constraint_violation <= 1e-7
            assert np.all(res.K <= upper + 1e-7) and np.all(res.K >= lower - 1e-7)
            assert res.decay_rate <= free.decay_rate * (1 + 1e-6)
            assert analysis.certificate_residual(A, B, res.K, P, res.decay_rate) <= 1e-6
    assert checked >= 2


def test_general_linear_constraint(rng):
    A, B, K, Q, R, P, P_hat, D = instance(rng, n=2)
    constraints = {"A": np.array([[1.0, 1.0]]), "b": np.array([0.1])}
    res = robust_policy_update(B, K, P_hat, D, Q, R, gain_constraints=constraints,
                               solver="clarabel")
    if res.success:
        assert res.K.sum() <= 0.1 + 1e-7


def test_bad_saturation_and_constraints(plant2):
    A, B, K = plant2
    Q, R = np.eye(2), np.eye(1)
    P = analysis.value_kernel(A, B, K, Q, R)
    D = 0.01 * np.abs(P)
    with pytest.raises(InvalidInputError, match="lower <= 0 <= upper"):
        robust_policy_update(B, K, P, D, Q, R, saturation=(0.5, 1.0))
    with pytest.raises(ShapeError, match="saturation must be"):
        robust_policy_update(B, K, P, D, Q, R, saturation=np.array([True, False]))
    with pytest.raises(ShapeError, match="gain_constraints.lower"):
        robust_policy_update(B, K, P, D, Q, R, gain_constraints={"lower": np.zeros((2, 2))})
    with pytest.raises(InvalidInputError, match="go together"):
        robust_policy_update(B, K, P, D, Q, R, gain_constraints={"A": np.ones((1, 2))})


def _saturating_case():
    """An open-loop stable 2-state plant under one-sided saturation u >= 0 (seeded family
    member; seed 25 of the construction below), with six episode starts."""
    import control

    from robustlmi.simulate import PlantEnvironment

    rng = np.random.default_rng(25)
    A = rng.standard_normal((2, 2))
    A -= (np.max(np.linalg.eigvals(A).real) + 0.1) * np.eye(2)
    B = rng.standard_normal((2, 1))
    K = 0.5 * rng.standard_normal((1, 2))
    starts = 2 * rng.standard_normal((6, 2))
    plant = control.ss(A, B, np.eye(2), 0)

    def env():
        return PlantEnvironment(plant, starts[0], input_bounds=(0.0, np.inf), rng=25)

    return A, B, K, starts, env


def test_saturated_onpolicy_data_break_the_old_certificate_and_the_new_path_holds():
    """The synthetic case of errata E15. The paper's path (on-policy critic fed the saturated
    intervals, nominal LMI) certifies decay rates that are false on the true plant; the
    saturation-aware path (off-policy critic, sector LMI) certifies only what holds, at both
    sector vertices."""
    from robustlmi.learning import learn
    from robustlmi.options import CriticOptions, DataOptions, UpdateOptions

    A, B, K, starts, env = _saturating_case()
    Q, R = np.eye(2), np.eye(1)
    kw = dict(n_iterations=3, n_intervals=6, T=0.3)
    episodes = DataOptions(restart=lambda i: starts)
    old = learn(env(), K, Q, R, **kw, critic_options=CriticOptions.paper(),
                data_options=replace(episodes, drop_saturated=False))
    false_certificates = [r for r in old.records
                          if r.accepted and r.certificate_residual > 1e-6]
    assert false_certificates, [(r.status, r.certificate_residual) for r in old.records]
    assert all(r.saturated_share > 0.5 for r in old.records)
    new = learn(env(), K, Q, R, **kw, critic_options=CriticOptions(kind="off-policy"),
                update_options=UpdateOptions(saturation=(0.0, np.inf)), data_options=episodes)
    accepted = [r for r in new.records if r.accepted]
    assert accepted
    for r in accepted:
        P = analysis.value_kernel(A, B, r.K, Q, R)
        for theta in (0.0, 1.0):
            residual = analysis.certificate_residual(A, B, theta * r.K_next, P, r.decay_rate)
            assert residual <= 1e-7 * np.abs(P).max()


def _saturated_final_norm(A, B, K, x0, horizon=30.0):
    """``||x(horizon)|| / ||x0||`` on the true plant under ``u = max(0, -K x)`` (stops at 1e3)."""

    def blow_up(t, x):
        return np.linalg.norm(x) - 1e3 * np.linalg.norm(x0)

    blow_up.terminal = True
    solution = integrate.solve_ivp(
        lambda t, x: A @ x + B @ np.maximum(0.0, -K @ x), (0.0, horizon), x0,
        events=blow_up, rtol=1e-9, atol=1e-12)
    return float(np.linalg.norm(solution.y[:, -1]) / np.linalg.norm(x0))


def test_saturated_onpolicy_data_make_the_old_path_certify_an_unstable_gain():
    """The synthetic case of errata E15, strong form: on a stable plant under one-sided saturation
    ``u >= 0``, the paper's path (on-policy critic fed saturated intervals, nominal LMI)
    certifies a gain that is unstable on the true plant, linear and saturated alike. The
    saturation-aware path (off-policy critic, sector LMI) from the same data certifies only
    gains whose certificate holds at both sector vertices for the true ``P``, and whose
    saturated loop converges from every episode start.

    The plant is member 1653 of the family below. A search ran the old path (its LMI solved
    by Clarabel) on about 900 members (seeds 0-600 and 1500-1800) and simulated every
    accepted gain on the true saturated plant from the six starts: in six members (186, 207,
    347, 514, 1653, 1742) an accepted gain was linearly unstable, and in five of them it also
    diverged under saturation; 1653 diverges from every start.
    """
    import control

    from robustlmi.learning import learn
    from robustlmi.options import CriticOptions, DataOptions, UpdateOptions
    from robustlmi.simulate import PlantEnvironment

    rng = np.random.default_rng(1653)
    A = rng.standard_normal((2, 2))
    A -= (np.max(np.linalg.eigvals(A).real) + rng.uniform(0.05, 1)) * np.eye(2)
    B = rng.standard_normal((2, 1))
    K = rng.standard_normal((1, 2)) * rng.uniform(0.2, 5)
    starts = 2 * rng.standard_normal((6, 2))
    assert np.max(np.linalg.eigvals(A).real) < 0 and analysis.is_stabilizing(A, B, K)
    plant = control.ss(A, B, np.eye(2), 0)
    Q, R = np.eye(2), np.eye(1)
    kw = dict(n_iterations=3, n_intervals=6, T=0.3)
    episodes = DataOptions(restart=lambda i: starts)

    def env():
        return PlantEnvironment(plant, starts[0], input_bounds=(0.0, np.inf), rng=1653)

    # the paper's path solves its LMI by an interior-point SDP; which of the equally optimal
    # gains it returns matters here (the structured path's bounded member, chosen for its
    # small norm, happens to stay stable on this member of the family)
    old = learn(env(), K, Q, R, **kw, critic_options=CriticOptions.paper(),
                update_options=UpdateOptions(solver="clarabel"),
                data_options=replace(episodes, drop_saturated=False))
    unstable = [r for r in old.records if r.accepted and r.true_stable is False]
    assert unstable, [(r.status, r.true_stable) for r in old.records]
    bad = unstable[0]
    assert bad.decay_rate > 0 and bad.saturated_share > 0.5
    assert np.max(np.linalg.eigvals(A - B @ bad.K_next).real) > 0
    assert all(_saturated_final_norm(A, B, bad.K_next, x0) > 100 for x0 in starts)

    new = learn(env(), K, Q, R, **kw, critic_options=CriticOptions(kind="off-policy"),
                update_options=UpdateOptions(saturation=(0.0, np.inf)), data_options=episodes)
    accepted = [r for r in new.records if r.accepted]
    assert accepted  # the new path is not safe by refusing everything
    for r in accepted:
        P = analysis.value_kernel(A, B, r.K, Q, R)
        for theta in (0.0, 1.0):
            residual = analysis.certificate_residual(A, B, theta * r.K_next, P, r.decay_rate)
            assert residual <= 1e-7 * np.abs(P).max()
        assert all(_saturated_final_norm(A, B, r.K_next, x0) < 1e-3 for x0 in starts)
