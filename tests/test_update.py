"""The actor: certificates on the true plant, backend agreement, closed forms, refusals."""

from __future__ import annotations

import itertools

import control
import cvxpy as cp
import numpy as np
import pytest

from robustlmi import analysis, optimal_policy_update, robust_policy_update
from robustlmi.exceptions import (
    InputTypeError,
    InvalidInputError,
    NonFiniteError,
    NotPositiveDefiniteError,
    ShapeError,
)
from robustlmi.intervals import sign_pattern, worst_case_norm
from robustlmi.lmi import PolicyLMI
from robustlmi.solvers import FEASIBILITY_TOL
from robustlmi.solvers.structured import GAP_RTOL

from .conftest import random_plant


def covering_box(rng, P, fraction):
    """A box P_hat ± D containing the true P, with beta = fraction * lambda_min(P).

    D is shaped like |P| plus a floor; P_hat = P + dP for a random dP in the box, so
    lambda_min(P_hat) >= (1 - fraction) lambda_min(P) > beta for fraction < 1/2.
    """
    n = P.shape[0]
    D = np.abs(P) + 0.1 * np.abs(P).max() * np.ones((n, n))
    D *= fraction * np.linalg.eigvalsh(P)[0] / worst_case_norm(D)
    U = rng.uniform(-1, 1, (n, n))
    U = np.triu(U) + np.triu(U, 1).T
    return P + U * D, D


def instances(rng, count, sizes=((2, 1), (3, 1), (3, 2), (4, 2))):
    for k in range(count):
        n, m = sizes[k % len(sizes)]
        A, B, K = random_plant(rng, n, m)
        Q = np.diag(rng.uniform(0.5, 2.0, n))
        R = np.diag(rng.uniform(0.5, 2.0, m))
        P = analysis.value_kernel(A, B, K, Q, R)
        P_hat, D = covering_box(rng, P, rng.choice([0.01, 0.1, 0.3]))
        yield A, B, K, Q, R, P, P_hat, D


def test_general_certificate_holds_on_true_plant(rng):
    """Theorem 1: for every accepted update, P(A-BK+) + (A-BK+)^T P + alpha P ⪯ 0 for the
    true P of K, whenever the box covers P."""
    accepted = 0
    for A, B, K, Q, R, P, P_hat, D in instances(rng, 24):
        res = robust_policy_update(B, K, P_hat, D, Q, R)
        if not res.success:
            assert np.array_equal(res.K, K) and res.message
            continue
        accepted += 1
        scale = np.linalg.norm(P, 2) * (1 + np.linalg.norm(A - B @ res.K, 2))
        assert analysis.certificate_residual(A, B, res.K, P, res.decay_rate) <= 1e-7 * scale
        assert analysis.is_stabilizing(A, B, res.K)
        assert res.gain_norm <= res.gain_bound * (1 + 1e-6)
    assert accepted >= 16  # the test must exercise the certificate, not only refusals


def plant_with_kernel(rng, P, B, K, W):
    """A plant A' whose value kernel for K is exactly P: A' - BK = P^{-1}(-W/2 + S), S skew.

    Then P(A'-BK) + (A'-BK)^T P = -W + S + S^T = -W, the Lyapunov identity of Lemma 1.
    """
    n = P.shape[0]
    S = rng.standard_normal((n, n))
    S = S - S.T
    closed = np.linalg.solve(P, -0.5 * W + S)
    return closed + B @ K


@pytest.mark.parametrize("mode", ["general", "frequent"])
def test_certificate_holds_for_every_plant_consistent_with_the_box(rng, mode):
    """Theorems 1-2 are robust: any P in the box may be the true one. For box members P'
    (random and vertices) build plants A' whose value kernel for K_i is P', and check the
    certificate of the one returned gain on each."""
    checked = 0
    for A, B, K, Q, R, P, P_hat, D in instances(rng, 8, sizes=((2, 1), (3, 1), (3, 2))):
        n = A.shape[0]
        x = rng.standard_normal(n)
        res = robust_policy_update(B, K, P_hat, D, Q, R, mode=mode, x=x)
        if not res.success:
            continue
        W = Q + K.T @ R @ K
        for trial in range(20):
            signs = rng.choice([-1.0, 1.0], (n, n)) if trial % 2 else rng.uniform(-1, 1, (n, n))
            signs = np.triu(signs) + np.triu(signs, 1).T
            P_member = P_hat + signs * D
            assert np.linalg.eigvalsh(P_member)[0] > 0  # lambda_min(P_hat) > beta
            A_member = plant_with_kernel(rng, P_member, B, K, W)
            assert np.allclose(analysis.value_kernel(A_member, B, K, Q, R), P_member)
            closed = A_member - B @ res.K
            Wc = P_member @ closed + closed.T @ P_member + res.decay_rate * P_member
            if mode == "general":
                assert np.linalg.eigvalsh(Wc)[-1] <= 1e-7 * np.abs(Wc).max()
            else:
                z = res.sign_pattern * np.abs(rng.standard_normal((500, n)))
                assert np.all(np.einsum("ki,ij,kj->k", z, Wc, z)
                              <= 1e-7 * np.abs(Wc).max() * np.sum(z**2, axis=1))
            checked += 1
    assert checked >= 60


def test_frequent_certificate_holds_on_the_orthant(rng):
    accepted = 0
    for A, B, K, Q, R, P, P_hat, D in instances(rng, 16):
        n = A.shape[0]
        x = rng.standard_normal(n)
        res = robust_policy_update(B, K, P_hat, D, Q, R, mode="frequent", x=x)
        if not res.success:
            assert np.array_equal(res.K, K)
            continue
        accepted += 1
        assert np.array_equal(res.sign_pattern, sign_pattern(x))
        closed = A - B @ res.K
        W = P @ closed + closed.T @ P + res.decay_rate * P
        z = res.sign_pattern * np.abs(rng.standard_normal((4000, n)))
        z = np.vstack([z, res.sign_pattern * np.eye(n)])  # the orthant's extreme rays
        values = np.einsum("ki,ij,kj->k", z, W, z)
        assert np.all(values <= 1e-7 * np.abs(W).max() * np.sum(z**2, axis=1))
    assert accepted >= 8


def test_frequent_mode_can_refuse_what_only_holds_off_orthant(rng):
    """Theorem 2's certificate is local to the orthant of ``x``: frequent mode can refuse at
    ``x`` an update that it certifies in another orthant, and the ``(K, alpha)`` it certifies
    in an orthant need not satisfy Theorem 1 (its ``alpha`` can exceed the general optimum).
    Both are checked against the LMIs written again in cvxpy (:func:`cvxpy_reference_model`):
    a refusal is right only if the reference's optimum in that orthant is not positive."""
    refused_here_certified_there = beyond_general = 0
    for A, B, K, Q, R, P, P_hat, D in instances(rng, 6, sizes=((2, 1), (3, 1))):
        n = A.shape[0]
        bound = 1.5 * np.linalg.norm(K, 2)
        general_status, general_alpha = cvxpy_reference_alpha(B, K, P_hat, D, Q, R, bound)
        assert general_status == "optimal"
        general = robust_policy_update(B, K, P_hat, D, Q, R, gain_bound=bound)
        if general.success:  # the reference can stop short of the optimum; ours is attained
            general_alpha = max(general_alpha, general.decay_rate)
        certified, refused = [], []
        for signs in itertools.product((1.0, -1.0), repeat=n - 1):
            x = np.array([1.0, *signs])
            res = robust_policy_update(B, K, P_hat, D, Q, R, mode="frequent", x=x,
                                       gain_bound=bound)
            status, reference = cvxpy_reference_alpha(B, K, P_hat, D, Q, R, bound, "frequent", x)
            assert status == "optimal"
            assert res.mode == "frequent" and np.array_equal(res.sign_pattern, sign_pattern(x))
            if res.success:
                # ours is optimal (the reference is not above it) and the reference agrees
                assert reference <= (res.decay_rate + GAP_RTOL * abs(res.decay_rate)
                                     + REFERENCE_TOL * (1 + abs(reference)))
                assert reference >= res.decay_rate - 1e-4 * (1 + abs(res.decay_rate))
                certified.append(res)
                # no K attains this alpha under Theorem 1 when it exceeds the general optimum
                # by more than the solvers' accuracy
                beyond_general += bool(res.decay_rate > general_alpha * (1 + 1e-3) + 1e-5)
            else:
                assert res.status == "decay_rate_too_small" and np.array_equal(res.K, K)
                assert reference <= 1e-6  # Theorem 2 has no positive rate in this orthant
                refused.append(x)
        refused_here_certified_there += bool(refused and certified)
    assert refused_here_certified_there >= 2
    assert beyond_general >= 2


@pytest.mark.parametrize("mode", ["general", "frequent"])
def test_backends_agree_on_alpha(rng, mode):
    for A, B, K, Q, R, P, P_hat, D in instances(rng, 6):
        x = rng.standard_normal(A.shape[0])
        a = robust_policy_update(B, K, P_hat, D, Q, R, mode=mode, x=x, solver="clarabel")
        b = robust_policy_update(B, K, P_hat, D, Q, R, mode=mode, x=x, solver="picos")
        assert a.success == b.success
        if a.success:
            assert np.isclose(a.decay_rate, b.decay_rate, rtol=1e-5, atol=0)


#: Clarabel's default gap and feasibility tolerances (``tol_gap_rel``, ``tol_feas``), which
#: the cvxpy reference below is solved with: its optimum is known to this accuracy at best.
REFERENCE_TOL = 1e-8


def cvxpy_reference_model(B, K_i, P_hat, D, Q, R, gain_bound, mode="general", x=None):
    """Theorems 1-2 written from scratch in cvxpy (independent of robustlmi.lmi).

    Returns the problem, its variables ``(K, alpha, gamma1, gamma2)`` (``gamma1`` is ``None``
    in frequent mode) and the two symmetric matrix expressions ``(F, G)`` of the constraints
    ``F ⪯ 0`` (decrease) and ``G ⪰ 0`` (gain bound).
    """
    n, m = B.shape
    I = np.eye(n)
    beta = np.linalg.norm(D, 2)
    K = cp.Variable((m, n))
    alpha = cp.Variable()
    g1 = None
    g2 = cp.Variable(nonneg=True)
    base = -Q - K_i.T @ R @ K_i + P_hat @ B @ K_i + K_i.T @ B.T @ P_hat
    PBK = P_hat @ B @ K
    if mode == "general":
        g1 = cp.Variable(nonneg=True)
        U = (base + g1 * (K_i.T @ B.T @ B @ K_i) + beta**2 * g2 * I - PBK - PBK.T
             + alpha * (P_hat + (beta**2 / 2 + 1) * I))
        F = cp.bmat([[U, (B @ K).T, beta * I],
                     [B @ K, -g2 * I, np.zeros((n, n))],
                     [beta * I, np.zeros((n, n)), -g1 * I]])
    else:
        s = np.where(x >= 0, 1.0, -1.0)
        S = np.outer(s, s)
        C = D * S
        G = B @ K_i
        # H_i entry (a, b): bound of (dP G + G^T dP)_ab by brute force over coefficients
        H = np.zeros((n, n))
        for i in range(n):
            for j in range(i, n):
                E = np.zeros((n, n))
                E[i, j] = E[j, i] = 1.0
                H += np.abs(E @ G + G.T @ E) * D[i, j]
        H = H * S
        V = (base + H + g2 * (C @ C.T) - PBK - PBK.T
             + alpha * (P_hat + 0.5 * C @ C.T + I))
        F = cp.bmat([[V, (B @ K).T], [B @ K, -g2 * I]])
    Fs = 0.5 * (F + F.T)
    Gb = cp.bmat([[gain_bound**2 * I, K.T], [K, np.eye(m)]])
    Gs = 0.5 * (Gb + Gb.T)
    problem = cp.Problem(cp.Maximize(alpha), [Fs << 0, Gs >> 0])
    return problem, (K, alpha, g1, g2), (Fs, Gs)


def cvxpy_reference_alpha(B, K_i, P_hat, D, Q, R, gain_bound, mode="general", x=None):
    """Status and optimal ``alpha`` of :func:`cvxpy_reference_model` (cvxpy + Clarabel)."""
    problem, (_, alpha, _, _), _ = cvxpy_reference_model(
        B, K_i, P_hat, D, Q, R, gain_bound, mode, x)
    problem.solve(solver=cp.CLARABEL)
    return problem.status, alpha.value


@pytest.mark.parametrize("mode", ["general", "frequent"])
def test_alpha_matches_independent_cvxpy_formulation(rng, mode):
    """Two checks against the LMIs written again in cvxpy. (1) Our point ``(K, alpha,
    gamma1, gamma2)`` is feasible in the independent model, to our solver's feasibility
    tolerance: our ``alpha`` is achievable. (2) The reference's optimum is not above ours by
    more than the reference's own tolerance: ours is optimal. The reference may fall *short*
    of ours: its problems can be badly scaled (``gamma2`` ~ 3e4 at the optimum in one instance
    here), and Clarabel then stops 2e-5 below an optimum that (1) shows is attained."""
    checked = 0
    for A, B, K, Q, R, P, P_hat, D in instances(rng, 6):
        x = rng.standard_normal(A.shape[0])
        bound = 1.5 * np.linalg.norm(K, 2)
        res = robust_policy_update(B, K, P_hat, D, Q, R, mode=mode, x=x, gain_bound=bound)
        problem, (K_var, alpha, g1, g2), (F, G) = cvxpy_reference_model(
            B, K, P_hat, D, Q, R, bound, mode, x)
        problem.solve(solver=cp.CLARABEL)
        if not res.success:
            assert problem.status != "optimal" or alpha.value <= 1e-6
            continue
        assert problem.status == "optimal"
        reference = float(alpha.value)
        # our stated accuracy (the structured path's duality gap) plus the reference's
        assert reference <= (res.decay_rate + GAP_RTOL * abs(res.decay_rate)
                             + REFERENCE_TOL * (1 + abs(reference)))
        K_var.value, alpha.value, g2.value = res.K, res.decay_rate, res.gamma2
        if g1 is not None:
            g1.value = res.gamma1
        scale = 1 + np.abs(F.value).max()
        assert np.linalg.eigvalsh(F.value).max() <= FEASIBILITY_TOL * scale
        assert np.linalg.eigvalsh(G.value).min() >= -FEASIBILITY_TOL * (1 + bound**2)
        checked += 1
    assert checked >= 3


def test_scalar_closed_form():
    """n = m = 1: the optimum over gamma1, gamma2 and |K| <= g is explicit (AM-GM):
    alpha* = [q + r k^2 - 2 p b k - 2 beta |b k| + 2 |b| g (p - beta)] / (p + beta^2/2 + 1)."""
    b, k, p, beta, q, r, g = 1.5, 0.8, 2.0, 0.1, 1.0, 0.5, 3.0
    res = robust_policy_update(np.array([[b]]), np.array([[k]]), np.array([[p]]),
                               np.array([[beta]]), np.array([[q]]), np.array([[r]]),
                               gain_bound=g)
    expected = (q + r * k**2 - 2 * p * b * k - 2 * beta * abs(b * k) + 2 * abs(b) * g
                * (p - beta)) / (p + beta**2 / 2 + 1)
    assert res.success
    assert np.isclose(res.decay_rate, expected, rtol=1e-6)
    assert np.isclose(res.K[0, 0], g, rtol=1e-6)
    assert np.isclose(res.gamma1, beta / abs(b * k), rtol=1e-3)


@pytest.mark.parametrize("mode", ["general", "frequent"])
def test_tighter_alpha_bounds_never_give_smaller_alpha(rng, mode):
    for A, B, K, Q, R, P, P_hat, D in instances(rng, 8):
        x = rng.standard_normal(A.shape[0])
        alphas = []
        for option in ("paper", "young", "tight"):
            res = robust_policy_update(B, K, P_hat, D, Q, R, mode=mode, x=x, alpha_bound=option)
            alphas.append(res.decay_rate if res.success else 0.0)
            if res.success:  # the tighter certificate is still true on the true plant
                closed = A - B @ res.K
                W = P @ closed + closed.T @ P + res.decay_rate * P
                z = rng.standard_normal((2000, A.shape[0]))
                if mode == "frequent":
                    z = res.sign_pattern * np.abs(z)
                values = np.einsum("ki,ij,kj->k", z, W, z)
                assert np.all(values <= 1e-7 * np.abs(W).max() * np.sum(z**2, axis=1))
        assert alphas[0] <= alphas[1] * (1 + 1e-6) + 1e-9
        assert alphas[1] <= alphas[2] * (1 + 1e-6) + 1e-9


def test_reported_alpha_is_the_exact_alpha_of_the_returned_gain(rng):
    A, B, K, Q, R, P, P_hat, D = next(instances(rng, 1))
    res = robust_policy_update(B, K, P_hat, D, Q, R)
    lmi = PolicyLMI(B, K, P_hat, D, Q, R, gain_bound=res.gain_bound)
    F = lmi.stability_matrix(res.K, res.decay_rate, res.gamma1, res.gamma2)
    assert np.linalg.eigvalsh(F)[-1] <= 0
    F_more = lmi.stability_matrix(res.K, res.decay_rate * 1.001 + 1e-6, res.gamma1, res.gamma2)
    assert np.linalg.eigvalsh(F_more)[-1] > 0  # a slightly larger alpha is not certified


def test_affine_form_reproduces_assembly(rng):
    A, B, K, Q, R, P, P_hat, D = next(instances(rng, 1, sizes=((3, 2),)))
    for mode in ("general", "frequent"):
        lmi = PolicyLMI(B, K, P_hat, D, Q, R, mode=mode, gain_bound=2.0, x=np.ones(3))
        F0, Fk, G0, Gk = lmi.affine_form()
        z = rng.standard_normal(lmi.n_variables)
        K_z, a, g1, g2 = lmi.unpack(z)
        assert np.allclose(F0[0] + np.tensordot(z, Fk[0], 1),
                           lmi.stability_matrix(K_z, a, g1, g2))
        assert np.allclose(G0 + np.tensordot(z, Gk, 1), lmi.gain_matrix(K_z))
        assert np.allclose(Fk[0], np.swapaxes(Fk[0], 1, 2))


def test_zero_radius_drops_the_third_block(plant2):
    A, B, K = plant2
    Q, R = np.eye(2), np.eye(1)
    P = analysis.value_kernel(A, B, K, Q, R)
    res = robust_policy_update(B, K, P, np.zeros((2, 2)), Q, R, gain_bound=6.0)
    assert res.success and np.isnan(res.gamma1)
    assert analysis.certificate_residual(A, B, res.K, P, res.decay_rate) <= 1e-8 * np.abs(P).max()


def test_refusals_keep_the_gain(plant2):
    A, B, K = plant2
    Q, R = np.eye(2), np.eye(1)
    P = analysis.value_kernel(A, B, K, Q, R)
    wide = robust_policy_update(B, K, P, np.full((2, 2), 10.0), Q, R)
    assert not wide.success and wide.status == "box_not_positive_definite"
    assert np.array_equal(wide.K, K) and "beta" in wide.message
    # A tiny gain bound cannot stabilise the unstable open loop: no positive decay rate
    tiny = robust_policy_update(B, K, P, 0.001 * np.abs(P), Q, R, gain_bound=1e-3)
    assert not tiny.success and np.array_equal(tiny.K, K)
    assert tiny.status in ("infeasible", "decay_rate_too_small")


def test_inaccurate_solver_is_verified_or_refused(plant2):
    A, B, K = plant2
    Q, R = np.eye(2), np.eye(1)
    P = analysis.value_kernel(A, B, K, Q, R)
    for solver in ("clarabel", "picos"):
        for iterations in (1, 2, 3):
            res = robust_policy_update(B, K, P, 0.01 * np.abs(P), Q, R, solver=solver,
                                       solver_options={"max_iter": iterations})
            if res.success:  # a truncated solve may be used only with its certificate
                assert analysis.certificate_residual(A, B, res.K, P, res.decay_rate) <= 1e-8
            else:
                assert np.array_equal(res.K, K) and res.message


def test_statespace_plant_is_accepted(plant2):
    A, B, K = plant2
    Q, R = np.eye(2), np.eye(1)
    P = analysis.value_kernel(A, B, K, Q, R)
    sys = control.ss(A, B, np.eye(2), 0)
    a = robust_policy_update(sys, K, P, 0.01 * np.abs(P), Q, R)
    b = robust_policy_update(B, K, P, 0.01 * np.abs(P), Q, R)
    assert np.isclose(a.decay_rate, b.decay_rate)
    with pytest.raises(InvalidInputError, match="continuous-time"):
        robust_policy_update(control.ss(A, B, np.eye(2), 0, dt=0.1), K, P, 0 * P, Q, R)


def test_bad_inputs_raise_typed_errors(plant2):
    A, B, K = plant2
    Q, R = np.eye(2), np.eye(1)
    P = analysis.value_kernel(A, B, K, Q, R)
    D = 0.01 * np.abs(P)
    call = robust_policy_update
    with pytest.raises(ShapeError, match="K must have shape"):
        call(B, np.ones((2, 2)), P, D, Q, R)
    with pytest.raises(ShapeError, match="P_hat"):
        call(B, K, np.eye(3), D, Q, R)
    with pytest.raises(NonFiniteError, match="P_hat"):
        call(B, K, np.array([[np.nan, 0], [0, 1.0]]), D, Q, R)
    with pytest.raises(InvalidInputError, match="P_hat must be symmetric"):
        call(B, K, P + np.array([[0, 1.0], [0, 0]]), D, Q, R)
    with pytest.raises(NotPositiveDefiniteError, match="P_hat must be positive definite"):
        call(B, K, np.diag([1.0, -1.0]), D, Q, R)
    with pytest.raises(InvalidInputError, match="D must be elementwise non-negative"):
        call(B, K, P, -D, Q, R)
    with pytest.raises(InvalidInputError, match="x is required"):
        call(B, K, P, D, Q, R, mode="frequent")
    with pytest.raises(InvalidInputError, match="mode must be"):
        call(B, K, P, D, Q, R, mode="sometimes")
    with pytest.raises(InvalidInputError, match="solver must be"):
        call(B, K, P, D, Q, R, solver="mosek")
    with pytest.raises(InvalidInputError, match="gain_bound must be > 0"):
        call(B, K, P, D, Q, R, gain_bound=0.0)
    with pytest.raises(InvalidInputError, match="gain_bound must be > 0"):
        call(B, K, P, D, Q, R, gain_bound=-1.0)
    with pytest.raises(InputTypeError, match="gain_bound must be a real number"):
        call(B, K, P, D, Q, R, gain_bound="big")
    with pytest.raises(InvalidInputError, match="R must be positive definite"):
        call(B, K, P, D, Q, np.zeros((1, 1)))
    with pytest.raises(InvalidInputError, match="alpha_bound"):
        call(B, K, P, D, Q, R, alpha_bound="loose")
    with pytest.raises(ShapeError, match="x must have shape"):
        call(B, K, P, D, Q, R, mode="frequent", x=np.ones(3))
    with pytest.raises(InputTypeError, match="plant"):
        call("plant", K, P, D, Q, R)


def test_optimal_policy_update_is_kleinman_step(rng):
    A, B, K = random_plant(rng, 3, 2)
    Q, R = np.eye(3), np.diag([1.0, 2.0])
    P = analysis.value_kernel(A, B, K, Q, R)
    res = optimal_policy_update(B, P, R)
    assert np.allclose(R @ res.K, B.T @ P)
    assert res.success and res.status == "optimal_rl" and np.isnan(res.decay_rate)
    # policy iteration from exact kernels converges to the LQR gain (Kleinman)
    for _ in range(12):
        K = optimal_policy_update(B, analysis.value_kernel(A, B, K, Q, R), R).K
    K_lqr, _, _ = control.lqr(A, B, Q, R)
    assert np.allclose(K, K_lqr, rtol=1e-8)


def test_beta_is_reported(plant2):
    A, B, K = plant2
    Q, R = np.eye(2), np.eye(1)
    P = analysis.value_kernel(A, B, K, Q, R)
    D = 0.01 * np.abs(P)
    res = robust_policy_update(B, K, P, D, Q, R)
    assert np.isclose(res.beta, worst_case_norm(D))
    assert np.isclose(res.margin, np.linalg.eigvalsh(P)[0] - res.beta)


def test_exact_box_test_admits_badly_scaled_boxes_and_the_certificate_still_holds(rng):
    """A box whose entries have very different scales (like the glucose model's) fails the
    quick test λ_min(P_hat) > ||D||_2 but contains only positive definite matrices; the
    update then goes to the solver (its LMI may still be infeasible: β enters it
    isotropically), and any certificate it returns holds for the true P inside the box."""
    admitted = 0
    for _ in range(40):
        A, B, K = random_plant(rng, 2, 1)
        scale = np.diag([1.0, 1.0 / 30.0])  # state 2 in units 30 times larger
        A, B, K = scale @ A @ np.linalg.inv(scale), scale @ B, K @ np.linalg.inv(scale)
        Q, R = np.eye(2), np.diag([1.0])
        P = analysis.value_kernel(A, B, K, Q, R)
        # relative radii: 40 % on the small diagonal entry, 0.3 % on the large one
        relative = np.array([[0.4, 0.02], [0.02, 0.003]])
        D = relative * np.sqrt(np.outer(np.diag(P), np.diag(P)))
        U = rng.uniform(-1, 1, (2, 2))
        P_hat = P + 0.5 * (np.triu(U) + np.triu(U, 1).T) * D
        quick = np.linalg.eigvalsh(P_hat)[0] - worst_case_norm(D)
        if quick > 0 or np.linalg.eigvalsh(P_hat)[0] <= 0:
            continue
        res = robust_policy_update(B, K, P_hat, D, Q, R, solver="clarabel")
        assert res.margin == pytest.approx(quick)
        if res.box_min_eigenvalue <= 0:
            assert res.status == "box_not_positive_definite"
            continue
        assert res.status != "box_not_positive_definite"
        admitted += 1
        if res.success:
            assert analysis.certificate_residual(A, B, res.K, P, res.decay_rate) <= 1e-7 * (
                np.abs(P).max())
    assert admitted >= 3


def test_box_test_above_the_exact_limit_falls_back_to_the_quick_test():
    """Above MAX_EXACT_BOX_STATES the vertex enumeration is skipped: a box failing the quick
    test is refused as not *shown* positive definite, with both numbers."""
    from robustlmi.intervals import MAX_EXACT_BOX_STATES

    n = MAX_EXACT_BOX_STATES + 1
    B = np.vstack([np.zeros((n - 1, 1)), np.ones((1, 1))])
    P = np.eye(n)
    D = np.full((n, n), 0.1)  # ||D||_2 = 0.1 n > 1 = lambda_min(P)
    res = robust_policy_update(B, np.zeros((1, n)), P, D, np.eye(n), np.eye(1))
    assert res.status == "box_not_positive_definite" and not res.success
    assert res.box_min_eigenvalue == pytest.approx(1.0 - 0.1 * n)
    assert "not shown positive definite" in res.message and f"n <= {n - 1}" in res.message


@pytest.mark.parametrize("solver, mode", [("structured", "general"), ("structured", "frequent"),
                                          ("clarabel", "general"), ("picos", "frequent"),
                                          ("clarabel", "vertex")])
def test_small_gain_bounds_are_enforced_exactly(solver, mode):
    """``||K|| <= gain_bound`` holds to rounding whatever the size of the bound (a tolerance
    absolute in ``zeta = gain_bound²`` let 1e-8 through at 125x the bound), and the certificate
    of the returned gain holds on the true plant. An open-loop stable plant, so that a tiny gain
    can be certified."""
    A = np.array([[-1.0, 0.5], [0.0, -2.0]])
    B = np.array([[0.0], [1.0]])
    K = np.array([[0.3, 0.4]])
    Q, R = np.eye(2), np.eye(1)
    P = analysis.value_kernel(A, B, K, Q, R)
    for bound in (1e-3, 1e-5, 1e-8):
        res = robust_policy_update(B, K, P, 1e-3 * np.abs(P), Q, R, gain_bound=bound,
                                   mode=mode, x=np.ones(2), solver=solver)
        assert res.success, res.message
        assert np.linalg.norm(res.K, 2) <= bound * (1 + 1e-12)
        assert res.gain_norm <= bound * (1 + 1e-12)
        assert analysis.certificate_residual(A, B, res.K, P, res.decay_rate) <= 1e-9


@pytest.mark.parametrize("solver", [None, "structured", "clarabel", "picos"])
def test_unknown_solver_option_is_a_typed_error_naming_it(plant2, solver):
    """A misspelt option is refused up front by every backend, the default one included (it
    used to be ignored, or to surface as a bare TypeError from the backend)."""
    from robustlmi.exceptions import InputTypeError

    A, B, K = plant2
    P = analysis.value_kernel(A, B, K, np.eye(2), np.eye(1))
    with pytest.raises(InputTypeError, match="max_iters"):
        robust_policy_update(B, K, P, 1e-3 * np.abs(P), np.eye(2), np.eye(1), solver=solver,
                             solver_options={"max_iters": 50})
    ok = robust_policy_update(B, K, P, 1e-3 * np.abs(P), np.eye(2), np.eye(1), solver=solver,
                              solver_options={"max_iter": 50, "tol": 1e-8})
    assert ok.success


def test_one_dimensional_B_is_a_column_like_control_ss(plant2):
    """``B = [0, 1]`` is one input, as :func:`control.ss` reads it (it was read as a row, and
    the error then blamed ``K``): the update equals the one with the 2-D column."""
    A, B, K = plant2
    P = analysis.value_kernel(A, B, K, np.eye(2), np.eye(1))
    D = 1e-3 * np.abs(P)
    column = robust_policy_update(B, K, P, D, np.eye(2), np.eye(1))
    flat = robust_policy_update(B.ravel(), K, P, D, np.eye(2), np.eye(1))
    plant = robust_policy_update(control.ss(A, B.ravel(), np.eye(2), 0), K, P, D, np.eye(2),
                                 np.eye(1))
    assert column.success and flat.success and plant.success
    assert np.array_equal(flat.K, column.K) and np.array_equal(plant.K, column.K)
    assert optimal_policy_update(B.ravel(), P, np.eye(1)).K.shape == (1, 2)


def test_systems_without_a_unique_B_are_refused_naming_the_plant(plant2):
    from robustlmi.exceptions import InputTypeError

    A, B, K = plant2
    P = analysis.value_kernel(A, B, K, np.eye(2), np.eye(1))
    args = (K, P, 1e-3 * np.abs(P), np.eye(2), np.eye(1))
    with pytest.raises(InputTypeError, match="plant: a TransferFunction has no unique"):
        robust_policy_update(control.tf([1.0], [1.0, 2.0, 1.0]), *args)
    nonlinear = control.nlsys(lambda t, x, u, params: A @ x + B @ u, None, states=2, inputs=1,
                              outputs=2)
    with pytest.raises(InputTypeError, match="plant: a NonlinearIOSystem has no input matrix"):
        robust_policy_update(nonlinear, *args)
    with pytest.raises(InputTypeError, match="plant"):
        optimal_policy_update(control.tf([1.0], [1.0, 1.0]), P, np.eye(1))


def test_the_message_says_what_is_proved(rng):
    """The decrease is proved for the true value kernel of ``K_i`` wherever it lies in the box,
    not for every member of the box: with the true ``A``, some vertex ``P_v`` of the box fails
    ``P_v (A - B K) + (A - B K)^T P_v + alpha P_v ⪯ 0`` while the true ``P`` satisfies it
    (measured: 9 of 12 vertex-mode and 2 of 11 general-mode updates on these instances)."""
    from robustlmi.intervals import box_vertices

    other_member_fails = 0
    for A, B, K, Q, R, P, P_hat, D in instances(rng, 12, sizes=((2, 1), (3, 1))):
        res = robust_policy_update(B, K, P_hat, D, Q, R, mode="vertex")
        if not res.success:
            continue
        assert "for the true P of K, wherever it lies in the box" in res.message
        assert "every P in the box" not in res.message
        assert analysis.certificate_residual(A, B, res.K, P, res.decay_rate) <= 1e-9
        worst = max(analysis.certificate_residual(A, B, res.K, V, res.decay_rate)
                    for V in box_vertices(P_hat, D))
        other_member_fails += worst > 1e-6
    assert other_member_fails >= 3


def test_an_update_from_the_matrix_B_does_not_import_python_control():
    """python-control costs about a second to import; an update given ``B`` as a matrix must
    not pay it (a StateSpace plant still works, and is checked above)."""
    import subprocess
    import sys

    code = ("import sys, numpy as np, robustlmi\n"
            "B = np.array([[0.0], [1.0]]); K = np.array([[3.0, 2.0]])\n"
            "P = np.array([[4.8333, 2.5], [2.5, 1.6667]])\n"
            "r = robustlmi.robust_policy_update(B, K, P, 0.001 * np.abs(P), np.eye(2), np.eye(1))\n"
            "print(r.success, 'control' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120).stdout.split()
    assert out == ["True", "False"]


def test_a_gain_above_the_bound_is_scaled_onto_it_and_verified_again(rng, monkeypatch):
    """A backend point whose gain exceeds the bound by far more than its tolerance (here 2 %)
    is not certified as it stands: the gain is scaled onto the bound, and the decay rate and
    the LMI eigenvalues are recomputed for the scaled gain. What is certified holds on the
    true plant."""
    import dataclasses

    import robustlmi.solvers as solvers

    real = solvers.SOLVERS["clarabel"]

    def loose(lmi, options):
        outcome = real(lmi, options)
        z = outcome.z.copy()
        z[: lmi.m * lmi.n] *= 1.02
        return dataclasses.replace(outcome, z=z, status="inaccurate")

    monkeypatch.setitem(solvers.SOLVERS, "clarabel", loose)
    certified = scaled = 0
    for A, B, K, Q, R, P, P_hat, D in instances(rng, 8):
        bound = 0.8 * np.linalg.norm(K, 2)  # active: the SDP's gain sits on the bound
        result = robust_policy_update(B, K, P_hat, D, Q, R, gain_bound=bound, solver="clarabel")
        if not result.success:
            continue
        certified += 1
        assert result.gain_norm <= bound * (1 + 4 * np.finfo(float).eps)
        scaled += bool(np.isclose(result.gain_norm, bound, rtol=1e-9))
        tol = 1e-7 * np.abs(P).max() * (1 + np.linalg.norm(A - B @ result.K, 2))
        assert analysis.certificate_residual(A, B, result.K, P, result.decay_rate) <= tol
    assert certified >= 1 and scaled >= 1


def test_a_box_whose_quick_margin_is_rounding_gets_the_exact_test():
    """lambda_min(P_hat) = beta up to rounding (a diagonal box whose largest radius equals the
    smallest entry): the quick bound's margin is ~1e-16, but the exact (Rohn) minimum over the
    box is 0.99 * 0.5, so the box is positive definite and the update is not refused for it."""
    B = np.array([[0.0], [1.0]])
    K = np.array([[1.0, 1.0]])
    P_hat = np.diag([0.5 + 1e-15, 50.0])
    D = np.diag([0.005, 0.5])  # beta = 0.5: the quick margin is 1e-15
    res = robust_policy_update(B, K, P_hat, D, np.eye(2), np.eye(1), mode="entrywise")
    assert res.status != "box_not_positive_definite"
    assert np.isclose(res.box_min_eigenvalue, 0.495, rtol=1e-12)
