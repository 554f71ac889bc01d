"""Vertex mode: the exact robust counterpart of Theorem 1 over the box ``|P - P_hat| <= D``."""

from __future__ import annotations

import itertools

import control
import numpy as np
import picos
import pytest

from robustlmi import analysis, robust_policy_update
from robustlmi.exceptions import InvalidInputError
from robustlmi.intervals import MAX_BOX_VERTEX_ENTRIES, box_vertices
from robustlmi.learning import learn
from robustlmi.lmi import GainConstraints, VertexLMI
from robustlmi.options import DataOptions, UpdateOptions
from robustlmi.simulate import PlantEnvironment
from robustlmi.solvers import solve_lmi

from .test_update import instances, plant_with_kernel


def picos_vertex_alpha(B, K_i, P_hat, D, Q, R, gain_bound, thetas=(1.0,), signs=None):
    """The vertex LMI written from scratch in PICOS and solved by CVXOPT (independent of
    robustlmi.lmi and robustlmi.intervals): every sign choice of every entry with D > 0."""
    n, m = B.shape
    entries = [(i, j) for i in range(n) for j in range(i, n) if D[i, j] > 0]
    Qi = Q + K_i.T @ R @ K_i
    problem = picos.Problem()
    K = picos.RealVariable("K", (m, n))
    alpha = picos.RealVariable("alpha")
    for choice in itertools.product((-1.0, 1.0), repeat=len(entries)):
        P = P_hat.copy()
        for sign, (i, j) in zip(choice, entries, strict=True):
            P[i, j] += sign * D[i, j]
            P[j, i] = P[i, j]
        fixed = picos.Constant(-Qi + P @ B @ K_i + K_i.T @ B.T @ P)
        for theta in thetas:
            shift = picos.Constant(P @ B) * (theta * K)
            problem.add_constraint(fixed - shift - shift.T + alpha * picos.Constant(P) << 0)
    problem.add_constraint(
        (((gain_bound**2) * picos.Constant(np.eye(n)) & K.T) // (K & picos.Constant(np.eye(m))))
        >> 0
    )
    if signs is not None:
        lower, upper = signs
        for (i, j), bound in np.ndenumerate(lower):
            if np.isfinite(bound):
                problem.add_constraint(K[i, j] >= bound)
        for (i, j), bound in np.ndenumerate(upper):
            if np.isfinite(bound):
                problem.add_constraint(K[i, j] <= bound)
    problem.set_objective("max", alpha)
    problem.options.solver = "cvxopt"
    problem.options.abs_prim_fsb_tol = problem.options.abs_dual_fsb_tol = 1e-9
    problem.solve()
    return float(alpha.value)


def lyapunov_derivative(A, B, K, P, alpha, theta=1.0):
    closed = A - theta * B @ K
    return P @ closed + closed.T @ P + alpha * P


# ---------------------------------------------------------------------------- box vertices
def test_box_vertices_are_the_corners_of_the_box(rng):
    n = 3
    P_hat = np.diag([3.0, 2.0, 1.0]) + 0.1
    D = np.abs(rng.uniform(0.0, 0.2, (n, n)))
    D = D + D.T
    D[0, 2] = D[2, 0] = 0.0  # a fixed entry
    V = box_vertices(P_hat, D)
    assert V.shape == (2**5, n, n)
    assert np.allclose(V, np.swapaxes(V, 1, 2))
    assert np.allclose(np.abs(V - P_hat), D)  # every uncertain entry at its bound
    assert np.all(V[:, 0, 2] == P_hat[0, 2])
    assert len({v.tobytes() for v in V}) == 2**5  # all distinct
    assert box_vertices(P_hat, np.zeros((n, n))).shape == (1, n, n)


def _box_with_uncertain_entries(k, n=5):
    """A symmetric radius with exactly ``k`` positive entries on and above the diagonal."""
    rows, cols = np.triu_indices(n)
    D = np.zeros((n, n))
    D[rows[:k], cols[:k]] = 0.01 * np.arange(1.0, k + 1)
    return D + np.triu(D, 1).T


def test_box_vertices_refuse_an_exponential_enumeration():
    """Up to MAX_BOX_VERTEX_ENTRIES uncertain entries every one of the 2^k vertices is
    enumerated (checked against itertools over the entries); one more is refused with a
    typed error naming the count and the limit, and only the limit refuses it."""
    limit = MAX_BOX_VERTEX_ENTRIES
    n = next(n for n in range(1, 100) if n * (n + 1) // 2 > limit)
    P_hat = 10 * np.eye(n)
    at_limit = _box_with_uncertain_entries(limit, n)
    assert np.count_nonzero(np.triu(at_limit)) == limit
    V = box_vertices(P_hat, at_limit)
    rows, cols = np.nonzero(np.triu(at_limit))
    expected = set()
    for signs in itertools.product((-1.0, 1.0), repeat=limit):
        M = P_hat.copy()
        M[rows, cols] += np.array(signs) * at_limit[rows, cols]
        M[cols, rows] = M[rows, cols]
        expected.add(M.tobytes())
    assert V.shape == (2**limit, n, n) and {v.tobytes() for v in V} == expected
    above = _box_with_uncertain_entries(limit + 1, n)
    with pytest.raises(InvalidInputError, match=f"D has {limit + 1} uncertain entries.*"
                                                f"limited to {limit}"):
        box_vertices(P_hat, above)
    assert box_vertices(P_hat, above, max_entries=limit + 1).shape == (2 ** (limit + 1), n, n)
    with pytest.raises(InvalidInputError, match="D has 15 uncertain entries"):
        box_vertices(np.eye(5), 0.01 * np.ones((5, 5)))


def test_affine_function_of_p_is_worst_at_a_vertex(rng):
    """What vertex mode relies on: for F affine in P, max over the box of lambda_max(F(P)) is
    attained at a vertex (random members never exceed the vertex maximum)."""
    A, B, K, Q, R, P, P_hat, D = next(instances(rng, 1))
    K_new = 1.1 * K
    vertex_max = max(np.linalg.eigvalsh(lyapunov_derivative(A, B, K_new, V, 0.3))[-1]
                     for V in box_vertices(P_hat, D))
    for _ in range(200):
        U = rng.uniform(-1, 1, D.shape)
        U = np.triu(U) + np.triu(U, 1).T
        member = P_hat + U * D
        assert np.linalg.eigvalsh(lyapunov_derivative(A, B, K_new, member, 0.3))[-1] \
            <= vertex_max + 1e-12 * abs(vertex_max)


# ---------------------------------------------------------------------------- the update
def test_vertex_alpha_matches_independent_picos_formulation(rng):
    checked = 0
    for A, B, K, Q, R, P, P_hat, D in instances(rng, 6, sizes=((2, 1), (3, 1), (3, 2))):
        bound = 1.5 * np.linalg.norm(K, 2)
        res = robust_policy_update(B, K, P_hat, D, Q, R, mode="vertex", gain_bound=bound)
        reference = picos_vertex_alpha(B, K, P_hat, D, Q, R, bound)
        if res.success:
            assert np.isclose(res.decay_rate, reference, rtol=1e-5, atol=1e-7)
            checked += 1
        else:
            assert reference <= 1e-6
    assert checked >= 4


def test_vertex_mode_never_certifies_less_than_theorem_1(rng):
    """Theorem 1's norm ball ||dP||_2 <= beta contains the box, so its feasible set is inside
    vertex mode's: the vertex optimum is at least the general one, for every alpha bound."""
    compared = 0
    for A, B, K, Q, R, P, P_hat, D in instances(rng, 12):
        bound = 2.0 * np.linalg.norm(K, 2)
        vertex = robust_policy_update(B, K, P_hat, D, Q, R, mode="vertex", gain_bound=bound)
        for alpha_bound in ("paper", "young", "tight"):
            general = robust_policy_update(B, K, P_hat, D, Q, R, gain_bound=bound,
                                           alpha_bound=alpha_bound, solver="clarabel")
            if general.success:
                assert vertex.success
                assert vertex.decay_rate >= general.decay_rate * (1 - 1e-6) - 1e-8
                compared += 1
    assert compared >= 20


def test_vertex_certificate_holds_on_the_true_plant_and_every_consistent_plant(rng):
    """Accepted vertex-mode gains: the decrease holds for the true P on the true A, and for
    every box member P' on a plant A' whose value kernel for K_i is P' (vertices and random
    members)."""
    accepted = members = 0
    for A, B, K, Q, R, P, P_hat, D in instances(rng, 16):
        res = robust_policy_update(B, K, P_hat, D, Q, R, mode="vertex")
        if not res.success:
            assert np.array_equal(res.K, K) and res.message
            continue
        accepted += 1
        assert res.status == "certified" and res.mode == "vertex" and res.solver == "clarabel"
        assert np.isnan(res.gamma1) and np.isnan(res.gamma2)
        scale = np.linalg.norm(P, 2) * (1 + np.linalg.norm(A - B @ res.K, 2))
        assert analysis.certificate_residual(A, B, res.K, P, res.decay_rate) <= 1e-7 * scale
        assert analysis.is_stabilizing(A, B, res.K)
        n = A.shape[0]
        W = Q + K.T @ R @ K
        for trial in range(6):
            signs = rng.choice([-1.0, 1.0], (n, n)) if trial % 2 else rng.uniform(-1, 1, (n, n))
            member = P_hat + (np.triu(signs) + np.triu(signs, 1).T) * D
            A_member = plant_with_kernel(rng, member, B, K, W)
            Wc = lyapunov_derivative(A_member, B, res.K, member, res.decay_rate)
            assert np.linalg.eigvalsh(Wc)[-1] <= 1e-7 * np.abs(Wc).max()
            members += 1
    assert accepted >= 12 and members >= 72


def test_vertex_mode_certifies_a_badly_scaled_box_that_theorem_1_cannot():
    """The glucose shape: kernel entries 2.5 and 487 with a box of 1% of each entry. beta =
    ||D||_2 ~ 4.9 swamps the small entry, so Theorem 1 refuses; the vertices see each entry's
    own radius. The plant is the glucose model linearised at the target."""
    A = np.array([[-0.2, 0.0], [0.0, -0.028]])
    B = np.array([[0.0], [0.273]])
    K = np.array([[-0.27, 266.0]])
    Q, R = np.eye(2), np.eye(1)
    P = analysis.value_kernel(A, B, K, Q, R)
    D = 0.01 * np.abs(P)
    P_hat = P + 0.5 * D * np.array([[1.0, -1.0], [-1.0, 1.0]])
    general = robust_policy_update(B, K, P_hat, D, Q, R)
    vertex = robust_policy_update(B, K, P_hat, D, Q, R, mode="vertex")
    assert not general.success
    assert vertex.success and vertex.decay_rate > 0.1
    assert analysis.certificate_residual(A, B, vertex.K, P, vertex.decay_rate) <= 1e-6


def test_vertex_saturation_certificate_holds_at_both_sector_vertices(rng):
    """Open-loop stable plant, one input limited to u >= 0: the accepted gain's decrease holds
    for the true P at theta = 1 and theta = 0, and V decays at the certified rate along the
    saturated loop."""
    A = np.array([[-1.0, 0.5], [0.0, -2.0]])
    B = np.array([[0.0], [1.0]])
    K = np.array([[0.5, 1.0]])
    Q, R = np.eye(2), np.eye(1)
    P = analysis.value_kernel(A, B, K, Q, R)
    D = 0.02 * np.abs(P)
    P_hat = P - 0.3 * D
    res = robust_policy_update(B, K, P_hat, D, Q, R, mode="vertex", saturation=(0.0, np.inf))
    assert res.success and res.decay_rate > 0
    reference = picos_vertex_alpha(B, K, P_hat, D, Q, R, res.gain_bound, thetas=(1.0, 0.0))
    assert np.isclose(res.decay_rate, reference, rtol=1e-5)
    for theta in (1.0, 0.0):
        W = lyapunov_derivative(A, B, res.K, P, res.decay_rate, theta)
        assert np.linalg.eigvalsh(W)[-1] <= 1e-8 * np.abs(W).max()
    dt, steps = 1e-3, 4000
    for x0 in rng.standard_normal((6, 2)):
        x = x0.copy()
        V0 = x @ P @ x
        for _ in range(steps):
            u = max(0.0, float(-(res.K @ x)[0]))
            x = x + dt * (A @ x + B[:, 0] * u)
        assert x @ P @ x <= V0 * np.exp(-res.decay_rate * dt * steps) * 1.01


def test_balancing_lets_clarabel_solve_a_badly_scaled_junk_box():
    """A critic estimate from unexcited data (glucose study, fasting, case 1, seed 4, 150 min:
    P_hat11 ~ 9e11 +- 8.5e11, P_hat22 ~ 747 +- 6e-13). Balanced by the congruence
    diag(P_hat)^(-1/2), Clarabel solves the vertex LMIs to optimality for gain bounds 100-1000;
    unbalanced it stopped with InsufficientProgress or AlmostSolved. The update itself is
    refused by the exact open-loop cap (here ~ -5e-11, i.e. no strict decrease)."""
    B = np.array([[0.0], [0.273]])
    K = np.array([[-2.56319164, 407.8424773]])
    P_hat = np.array([[9.06255656e11, -4.73748169e00], [-4.73748169e00, 7.46780935e02]])
    D = np.array([[8.54123625e11, 6.45239708e-02], [6.45239708e-02, 5.84545078e-13]])
    signs = GainConstraints(lower=np.array([[-np.inf, 0.0]]), upper=np.array([[0.0, np.inf]]))
    for gain_bound in (100.0, 532.0, 1000.0):
        lmi = VertexLMI(B, K, P_hat, D, np.eye(2), np.eye(1), gain_bound=gain_bound,
                        saturating=np.array([True]), constraints=signs)
        assert solve_lmi(lmi, "clarabel").status == "optimal"
        res = robust_policy_update(B, K, P_hat, D, np.eye(2), np.eye(1), mode="vertex",
                                   saturation=(0.0, np.inf), gain_constraints=signs,
                                   gain_bound=gain_bound)
        assert res.status == "decay_rate_too_small" and np.array_equal(res.K, K)


def test_open_loop_vertex_caps_alpha_and_decides_hopeless_boxes(rng):
    """With every input saturated the vertex LMIs do not contain K: their exact rate is an
    upper bound of the optimum (checked against the independent PICOS model), and a box whose
    cap is not positive is refused before any solve."""
    A = np.array([[-1.0, 0.5], [0.0, -2.0]])  # open-loop stable
    B = np.array([[0.0], [1.0]])
    K = np.array([[0.5, 1.0]])
    Q, R = np.eye(2), np.eye(1)
    P = analysis.value_kernel(A, B, K, Q, R)
    W = Q + K.T @ R @ K
    for fraction in (0.01, 0.05, 0.2):
        D = fraction * np.abs(P)
        lmi = VertexLMI(B, K, P, D, Q, R, gain_bound=10.0, saturating=np.array([True]))
        by_hand = min(
            np.linalg.eigvalsh(np.linalg.solve(np.linalg.cholesky(V), np.linalg.solve(
                np.linalg.cholesky(V), -(-W + V @ B @ K + K.T @ B.T @ V)).T))[0]
            for V in box_vertices(P, D))
        assert np.isclose(lmi.open_loop_rate(), by_hand, rtol=1e-10)
        optimum = picos_vertex_alpha(B, K, P, D, Q, R, 10.0, thetas=(1.0, 0.0))
        assert optimum <= lmi.open_loop_rate() * (1 + 1e-6) + 1e-8
    # the glucose model at the target under K0: a box of 1 % of each entry is positive
    # definite, but P B K0 amplifies D22 by 2 b K2 ~ 145 against an open-loop margin of ~ 27
    A = np.array([[-0.2, 0.0], [0.0, -0.028]])
    B = np.array([[0.0], [0.273]])
    K = np.array([[-0.27, 266.0]])
    P = analysis.value_kernel(A, B, K, Q, R)
    hopeless = 0.01 * np.abs(P)
    lmi = VertexLMI(B, K, P, hopeless, Q, R, gain_bound=600.0, saturating=np.array([True]))
    assert lmi.open_loop_rate() <= 0
    res = robust_policy_update(B, K, P, hopeless, Q, R, mode="vertex", gain_bound=600.0,
                               saturation=(0.0, np.inf))
    assert res.status == "decay_rate_too_small" and "caps the decay rate" in res.message
    assert res.solver_status == ""  # decided without a solve
    assert picos_vertex_alpha(B, K, P, hopeless, Q, R, 600.0, thetas=(1.0, 0.0)) <= 1e-6
    unsaturated = robust_policy_update(B, K, P, hopeless, Q, R, mode="vertex", gain_bound=600.0)
    assert unsaturated.success  # the cap is the open-loop vertex's, nothing else
    without = VertexLMI(B, K, P, hopeless, Q, R, gain_bound=600.0)
    assert without.open_loop_rate() == np.inf  # no saturation, no open-loop vertex


def test_vertex_gain_constraints_match_independent_formulation(rng):
    A, B, K, Q, R, P, P_hat, D = next(instances(rng, 1, sizes=((2, 1),)))
    lower = np.array([[-np.inf, K[0, 1]]])
    upper = np.array([[K[0, 0], np.inf]])
    res = robust_policy_update(B, K, P_hat, D, Q, R, mode="vertex", gain_bound=3 * np.abs(K).max(),
                               gain_constraints={"lower": lower, "upper": upper})
    reference = picos_vertex_alpha(B, K, P_hat, D, Q, R, res.gain_bound, signs=(lower, upper))
    assert res.success
    assert np.isclose(res.decay_rate, reference, rtol=1e-5)
    assert res.K[0, 0] <= K[0, 0] + 1e-7 and res.K[0, 1] >= K[0, 1] - 1e-7


def test_vertex_lmi_exact_rate_and_affine_form(rng):
    A, B, K, Q, R, P, P_hat, D = next(instances(rng, 1, sizes=((3, 2),)))
    lmi = VertexLMI(B, K, P_hat, D, Q, R, gain_bound=5.0, saturating=np.array([True, False]))
    assert lmi.n_vertices == 2 * 2 ** int(np.count_nonzero(np.triu(D)))
    F0, coefficients, G0, G_coefficients = lmi.affine_form()
    z = rng.standard_normal(lmi.n_variables)
    assembled = lmi.stability_matrices(z)
    balance = np.diag(lmi.congruence())  # the backends solve diag(s) F diag(s) ⪯ 0
    assert np.allclose(balance, np.diag(1 / np.sqrt(np.diag(P_hat))))
    for j, F in enumerate(assembled):
        assert np.allclose(F0[j] + np.tensordot(z, coefficients[j], axes=1),
                           balance @ F @ balance)
    assert np.allclose(G0 + np.tensordot(z, G_coefficients, axes=1), lmi.gain_matrix(z[:6]))
    K_new = rng.standard_normal(K.shape)
    rate = lmi.exact_decay_rate(K_new)
    worst = max(np.linalg.eigvalsh(F)[-1] for F in lmi.stability_matrices(lmi.pack(K_new, rate)))
    assert abs(worst) <= 1e-8 * max(1.0, max(np.abs(F).max() for F in assembled))


def test_vertex_mode_bad_inputs_name_the_argument(plant2):
    A, B, K = plant2
    Q, R = np.eye(2), np.eye(1)
    P = analysis.value_kernel(A, B, K, Q, R)
    with pytest.raises(InvalidInputError, match="solver='picos' does not solve mode='vertex'"):
        robust_policy_update(B, K, P, 0.01 * np.abs(P), Q, R, mode="vertex", solver="picos")
    n = 5
    B5 = np.vstack([np.zeros((n - 1, 1)), np.ones((1, 1))])
    with pytest.raises(InvalidInputError, match="D has 15 uncertain entries"):
        robust_policy_update(B5, np.ones((1, n)), 10 * np.eye(n), 0.01 * np.ones((n, n)),
                             np.eye(n), np.eye(1), mode="vertex")


def learning_keeps_every_certificate(mode: str) -> None:
    """The loop on a known plant (noisy data, random restarts) in ``mode``: updates fire and
    every accepted gain keeps its certificate for the true P of the gain it replaced."""
    A = np.array([[0.0, 1.0], [1.0, -1.0]])
    B = np.array([[0.0], [1.0]])
    env = PlantEnvironment(control.ss(A, B, np.eye(2), 0), [3.0, 0.0], rng=1,
                           measurement_noise=0.01)
    rng = np.random.default_rng(3)

    def restart(iteration):
        angle = rng.uniform(0, 2 * np.pi, 12)
        return 3.0 * np.c_[np.cos(angle), np.sin(angle)]

    history = learn(env, np.array([[3.0, 2.0]]), np.eye(2), np.eye(1), n_iterations=6,
                    n_intervals=6, T=0.2, update_options=UpdateOptions(mode=mode),
                    data_options=DataOptions(restart=restart))
    accepted = [r for r in history.records if r.accepted]
    assert accepted and all(r.mode == mode for r in history.records)
    covered = 0
    for record in accepted:
        assert record.status == "certified" and record.true_stable
        if record.box_covered:
            assert record.certificate_residual <= 1e-7 * max(1.0, np.abs(record.P_hat).max())
            covered += 1
    assert covered >= 1


def test_learning_in_vertex_mode_keeps_every_certificate():
    learning_keeps_every_certificate("vertex")
