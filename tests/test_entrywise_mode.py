"""Entrywise mode: the robust decrease over the box with one multiplier per uncertain entry.

References: vertex mode (exact on the box) from above, Theorem 1 from below, the same
relaxation written from scratch in cvxpy (solved by Clarabel through cvxpy's own assembly),
and the true plant (the decrease for the true ``P``, and for every box vertex).
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest

from robustlmi import analysis, robust_policy_update
from robustlmi.exceptions import InvalidInputError
from robustlmi.intervals import box_vertices
from robustlmi.lmi import EntrywiseLMI, MatrixCubeLMI
from robustlmi.solvers import solve_lmi

from .test_update import instances
from .test_vertex_mode import learning_keeps_every_certificate, lyapunov_derivative


def cvxpy_entrywise_alpha(B, K_i, P_hat, D, Q, R, gain_bound):
    """The per-entry Young relaxation written from its definition in cvxpy: for every ordered
    pair with ``D_ij > 0``, ``δ(e_i v_j^T + v_j e_i^T) ⪯ λ_ij e_i e_i^T + v_j v_j^T / λ_ij``,
    summed and Schur-complemented term by term (an LMI of order ``n + #pairs``: no collection
    into rows and columns, no harmonic cone)."""
    n, m = B.shape
    K = cp.Variable((m, n))
    alpha = cp.Variable()
    V = B @ K_i - B @ K + alpha / 2 * np.eye(n)
    M = -Q - K_i.T @ R @ K_i + P_hat @ B @ K_i + K_i.T @ B.T @ P_hat
    F = M - P_hat @ B @ K - (P_hat @ B @ K).T + alpha * P_hat
    pairs = [(i, j) for i in range(n) for j in range(n) if D[i, j] > 0]
    lam = cp.Variable(len(pairs), pos=True)
    diagonal = 0
    columns = []
    for t, (i, j) in enumerate(pairs):
        e = np.zeros((n, 1))
        e[i] = 1.0
        diagonal = diagonal + D[i, j] * lam[t] * (e @ e.T)
        columns.append(np.sqrt(D[i, j]) * V[j:j + 1, :].T)  # √D v_j, shape (n, 1)
    W = cp.hstack(columns)
    block = cp.bmat([[F + diagonal, W], [W.T, -cp.diag(lam)]])
    constraints = [0.5 * (block + block.T) << 0,
                   cp.bmat([[gain_bound ** 2 * np.eye(n), K.T], [K, np.eye(m)]]) >> 0]
    cp.Problem(cp.Maximize(alpha), constraints).solve(solver="CLARABEL")
    return float(alpha.value)


def box_vertex_residual(B, K_i, K, P_hat, D, Q, R, alpha, thetas=(1.0,)):
    """Largest eigenvalue, over every box vertex and sector vertex, of the A-free decrease
    ``-Q - K_i^T R K_i + P_v B (K_i - Θ K) + (.)^T + alpha P_v`` (Lemma 1), relative."""
    worst = -np.inf
    for P_v in box_vertices(P_hat, D):
        for theta in thetas:
            step = K_i - theta * K
            F = -Q - K_i.T @ R @ K_i + P_v @ B @ step + step.T @ B.T @ P_v + alpha * P_v
            worst = max(worst, np.linalg.eigvalsh(F)[-1] / max(1.0, np.abs(F).max()))
    return worst


def test_entrywise_lies_between_theorem_1_and_the_exact_vertex_mode(rng):
    """A relaxation of the exact robust counterpart: never above vertex mode; it contains
    Theorem 1's bound, so never below general mode, at the same gain bound."""
    compared = 0
    for A, B, K, Q, R, P, P_hat, D in instances(rng, 16, sizes=((2, 1), (3, 1), (3, 2))):
        bound = 2.0 * np.linalg.norm(K, 2)
        entrywise = robust_policy_update(B, K, P_hat, D, Q, R, mode="entrywise",
                                         gain_bound=bound)
        vertex = robust_policy_update(B, K, P_hat, D, Q, R, mode="vertex", gain_bound=bound)
        general = robust_policy_update(B, K, P_hat, D, Q, R, gain_bound=bound)
        if general.success:
            assert entrywise.success
            assert entrywise.decay_rate >= general.decay_rate * (1 - 1e-6) - 1e-8
        if entrywise.success:
            assert vertex.success
            assert entrywise.decay_rate <= vertex.decay_rate * (1 + 1e-6) + 1e-8
            compared += 1
    assert compared >= 10


def test_entrywise_matches_the_relaxation_written_from_scratch(rng):
    """The collected LMI of order n + |J| with its harmonic cones has the optimum of the
    term-by-term Schur complement, solved through cvxpy's own assembly."""
    checked = 0
    for A, B, K, Q, R, P, P_hat, D in instances(rng, 8, sizes=((2, 1), (3, 2), (4, 2))):
        bound = 2.0 * np.linalg.norm(K, 2)
        res = robust_policy_update(B, K, P_hat, D, Q, R, mode="entrywise", gain_bound=bound)
        reference = cvxpy_entrywise_alpha(B, K, P_hat, D, Q, R, bound)
        if res.success:
            assert np.isclose(res.decay_rate, reference, rtol=2e-5, atol=1e-7)
            checked += 1
        else:
            assert reference <= 1e-5
    assert checked >= 5


def test_entrywise_certificate_holds_at_every_box_vertex_and_on_the_true_plant(rng):
    """Adversarial: the returned gain's decrease is checked at every vertex of the box (the
    worst members for an affine condition), not only at the true P drawn inside it."""
    accepted = 0
    for A, B, K, Q, R, P, P_hat, D in instances(rng, 16):
        res = robust_policy_update(B, K, P_hat, D, Q, R, mode="entrywise")
        if not res.success:
            assert np.array_equal(res.K, K) and res.message
            continue
        accepted += 1
        assert res.status == "certified" and res.mode == "entrywise"
        assert res.solver == "clarabel" and np.isnan(res.gamma1)
        assert box_vertex_residual(B, K, res.K, P_hat, D, Q, R, res.decay_rate) <= 1e-9
        scale = np.linalg.norm(P, 2) * (1 + np.linalg.norm(A - B @ res.K, 2))
        assert analysis.certificate_residual(A, B, res.K, P, res.decay_rate) <= 1e-7 * scale
        assert analysis.is_stabilizing(A, B, res.K)
        assert res.gain_norm <= res.gain_bound * (1 + 1e-9)
    assert accepted >= 12


def test_entrywise_reported_rate_is_tight_for_its_multipliers():
    """The reported rate is the largest the returned multipliers prove: a little above it, the
    proved form ``F(P_hat) + diag(a) + V^T diag(b) V`` has a positive eigenvalue."""
    A = np.array([[0.0, 1.0], [1.0, -1.0]])
    B = np.array([[0.0], [1.0]])
    K = np.array([[3.0, 2.0]])
    Q, R = np.eye(2), np.eye(1)
    P = analysis.value_kernel(A, B, K, Q, R)
    D = 0.05 * np.abs(P)
    lmi = EntrywiseLMI(B, K, P, D, Q, R, gain_bound=10.0)
    outcome = solve_lmi(lmi, "clarabel")
    K_new, _, pairs = lmi.unpack_all(outcome.z)
    rate = lmi.exact_decay_rate(K_new, extra=pairs[1:])
    below = lmi.stability_stack(K_new, rate, pairs[1:])
    above = lmi.stability_stack(K_new, rate + 1e-6 * abs(rate), pairs[1:])
    assert np.linalg.eigvalsh(below)[:, -1].max() <= 0
    assert np.linalg.eigvalsh(above)[:, -1].max() > 0


def test_the_proved_form_bounds_the_decrease_at_every_point_of_the_box(rng):
    """Numeric bridge to the derivation checks: for random gains, rates and multipliers, the
    matrix EntrywiseLMI certifies is ⪰ the A-free decrease F(P) for random members and every
    vertex of the box (entrywise_splits_the_box, _young_bound, _collects_rows_and_columns)."""
    for n, m in ((2, 1), (3, 2), (4, 1)):
        B = rng.standard_normal((n, m))
        K_i = rng.standard_normal((m, n))
        G = rng.standard_normal((n, n))
        P_hat = G @ G.T + n * np.eye(n)
        D = np.abs(rng.uniform(0.0, 0.3, (n, n)))
        D = 0.5 * (D + D.T)
        D[0, -1] = D[-1, 0] = 0.0  # a known entry: no multiplier
        Q, R = np.eye(n), np.eye(m)
        lmi = EntrywiseLMI(B, K_i, P_hat, D, Q, R, gain_bound=5.0)
        assert lmi.n_pairs == int(np.count_nonzero(D))
        for _ in range(5):
            K = rng.standard_normal((m, n))
            alpha = rng.uniform(-1.0, 2.0)
            lam = rng.uniform(0.1, 3.0, lmi.n_pairs)
            bound = lmi.stability_stack(K, alpha, [lam])[0]
            members = list(box_vertices(P_hat, D))
            for _ in range(10):
                signs = rng.uniform(-1, 1, (n, n))
                members.append(P_hat + (np.triu(signs) + np.triu(signs, 1).T) * D)
            for P in members:
                step = K_i - K
                F = -Q - K_i.T @ R @ K_i + P @ B @ step + step.T @ B.T @ P + alpha * P
                gap = np.linalg.eigvalsh(bound - F)[0]
                assert gap >= -1e-10 * max(1.0, np.abs(bound).max())


def test_conic_form_is_the_bordered_lmi_at_a_packed_point(rng):
    """The sparse assembly Clarabel solves equals, at a packed point, the svec of the bordered
    LMI [[F(P_hat) + diag(a), V_J^T], [V_J, -diag(c)]] (balanced), the tightest c = 1/b and
    τ meet their linear rows with equality, and the Schur complement is the proved form."""
    from robustlmi._vectorize import svec

    n, m = 3, 2
    B = rng.standard_normal((n, m))
    K_i = rng.standard_normal((m, n))
    P_hat = np.diag([4.0, 1.0, 9.0]) + 0.1
    D = np.full((n, n), 0.05)
    D[1, 2] = D[2, 1] = 0.0
    lmi = EntrywiseLMI(B, K_i, P_hat, D, np.eye(n), np.eye(m), gain_bound=4.0)
    K = rng.standard_normal((m, n))
    alpha = 0.7
    lam = rng.uniform(0.5, 2.0, lmi.n_pairs)
    z = lmi.pack(K, alpha, extra=[lam])
    A, b, cones = lmi.conic_form()
    slack = b - A @ z
    order = n + lmi.columns.size
    first = slack[: order * (order + 1) // 2]
    a, b_col = lmi._ab(lam)
    V = lmi._V(K, alpha, np.ones(m))[lmi.columns]
    L = np.block([[lmi.nominal(K, alpha, np.ones(m)) + np.diag(a), V.T],
                  [V, -np.diag(1.0 / b_col[lmi.columns])]])
    c_scale = lmi._multiplier_scales()[1][lmi.columns]  # the bordered block's balance
    s = np.concatenate([lmi.congruence(), 1.0 / np.sqrt(c_scale)])
    assert np.allclose(first, svec(-(s[:, None] * L * s[None, :])), atol=1e-12)
    assert cones[0] == ("psd", order)
    linear = slack[order * (order + 1) // 2: order * (order + 1) // 2 + lmi.columns.size]
    assert np.allclose(linear, 0.0, atol=1e-12)  # Σ σ = c
    schur = L[:n, :n] - L[:n, n:] @ np.linalg.solve(L[n:, n:], L[n:, :n])
    assert np.allclose(schur, lmi.stability_stack(K, alpha, [lam])[0], atol=1e-10)


def test_matrix_cube_is_at_least_the_per_entry_multipliers_and_at_most_vertex_mode(rng):
    """The cube's multiplier X_k is free where the per-entry form fixes its shape: its optimum
    is between entrywise mode's and the exact vertex mode's, and its point is proved by
    eigenvalues after the smallest ε I lift."""
    for A, B, K, Q, R, P, P_hat, D in instances(rng, 6, sizes=((2, 1), (3, 1))):
        bound = 2.0 * np.linalg.norm(K, 2)
        entrywise = robust_policy_update(B, K, P_hat, D, Q, R, mode="entrywise",
                                         gain_bound=bound)
        vertex = robust_policy_update(B, K, P_hat, D, Q, R, mode="vertex", gain_bound=bound)
        cube = MatrixCubeLMI(B, K, P_hat, D, Q, R, gain_bound=bound)
        outcome = solve_lmi(cube, "clarabel")
        K_new, _, pairs = cube.unpack_all(outcome.z)
        rate = cube.exact_decay_rate(K_new, extra=pairs[1:])
        if entrywise.success:
            assert rate >= entrywise.decay_rate * (1 - 1e-5) - 1e-7
        if vertex.success:
            assert rate <= vertex.decay_rate * (1 + 1e-6) + 1e-8
        if np.isfinite(rate):
            matrices = cube.stability_matrices(cube.pack(K_new, rate, extra=pairs[1:]))
            assert max(np.linalg.eigvalsh(F)[-1] for F in matrices) <= 1e-9
            assert box_vertex_residual(B, K, K_new, P_hat, D, Q, R, rate) <= 1e-9


def test_entrywise_certifies_the_glucose_shaped_box_that_theorem_1_cannot():
    """Kernel entries 2.5 and 487 with a box of 1 % of each: beta = ||D||_2 swamps the small
    entry for Theorem 1, while the per-entry multipliers see each entry's own radius."""
    A = np.array([[-0.2, 0.0], [0.0, -0.028]])
    B = np.array([[0.0], [0.273]])
    K = np.array([[-0.27, 266.0]])
    Q, R = np.eye(2), np.eye(1)
    P = analysis.value_kernel(A, B, K, Q, R)
    D = 0.01 * np.abs(P)
    P_hat = P + 0.5 * D * np.array([[1.0, -1.0], [-1.0, 1.0]])
    general = robust_policy_update(B, K, P_hat, D, Q, R)
    entrywise = robust_policy_update(B, K, P_hat, D, Q, R, mode="entrywise")
    vertex = robust_policy_update(B, K, P_hat, D, Q, R, mode="vertex")
    assert not general.success
    assert entrywise.success and entrywise.decay_rate > 0.1
    assert entrywise.decay_rate <= vertex.decay_rate * (1 + 1e-6)
    assert analysis.certificate_residual(A, B, entrywise.K, P, entrywise.decay_rate) <= 1e-6


def test_entrywise_saturation_certificate_holds_at_both_sector_vertices():
    """One input limited to u >= 0: the decrease holds at theta = 1 and theta = 0 for every box
    vertex, and the rate is between general and vertex mode's with the same sector."""
    A = np.array([[-1.0, 0.5], [0.0, -2.0]])
    B = np.array([[0.0], [1.0]])
    K = np.array([[0.5, 1.0]])
    Q, R = np.eye(2), np.eye(1)
    P = analysis.value_kernel(A, B, K, Q, R)
    D = 0.02 * np.abs(P)
    P_hat = P - 0.3 * D
    kwargs = dict(saturation=(0.0, np.inf), gain_bound=5.0)
    res = robust_policy_update(B, K, P_hat, D, Q, R, mode="entrywise", **kwargs)
    vertex = robust_policy_update(B, K, P_hat, D, Q, R, mode="vertex", **kwargs)
    general = robust_policy_update(B, K, P_hat, D, Q, R, **kwargs)
    assert res.success and res.decay_rate > 0
    assert general.decay_rate * (1 - 1e-6) <= res.decay_rate <= vertex.decay_rate * (1 + 1e-6)
    assert box_vertex_residual(B, K, res.K, P_hat, D, Q, R, res.decay_rate,
                               thetas=(1.0, 0.0)) <= 1e-9
    for theta in (1.0, 0.0):
        W = lyapunov_derivative(A, B, res.K, P, res.decay_rate, theta)
        assert np.linalg.eigvalsh(W)[-1] <= 1e-8 * np.abs(W).max()


def test_entrywise_respects_gain_constraints(rng):
    """Elementwise bounds around the current gain (which is always feasible: its own value
    kernel proves it) hold, and the certificate still holds at the box vertices."""
    A, B, K, Q, R, P, P_hat, D = next(instances(rng, 1, sizes=((3, 1),)))
    free = robust_policy_update(B, K, P_hat, D, Q, R, mode="entrywise")
    lower, upper = K - 0.1 * np.abs(K), K + 0.1 * np.abs(K)
    res = robust_policy_update(B, K, P_hat, D, Q, R, mode="entrywise",
                               gain_constraints=dict(lower=lower, upper=upper))
    assert free.success and res.success
    assert np.all(res.K >= lower - 1e-8) and np.all(res.K <= upper + 1e-8)
    assert res.decay_rate <= free.decay_rate * (1 + 1e-6)
    assert box_vertex_residual(B, K, res.K, P_hat, D, Q, R, res.decay_rate) <= 1e-9


@pytest.mark.parametrize("solver", ["picos", "structured"])
def test_entrywise_bad_solver_names_the_argument(solver):
    B = np.array([[0.0], [1.0]])
    P = np.array([[4.8, 2.5], [2.5, 1.7]])
    with pytest.raises(InvalidInputError, match=f"solver='{solver}' does not solve "
                                                "mode='entrywise'"):
        robust_policy_update(B, np.array([[3.0, 2.0]]), P, 0.01 * P, np.eye(2), np.eye(1),
                             mode="entrywise", solver=solver)


def test_entrywise_multipliers_must_match_the_sector_vertices():
    B = np.array([[0.0], [1.0]])
    P = np.array([[4.8, 2.5], [2.5, 1.7]])
    lmi = EntrywiseLMI(B, np.array([[3.0, 2.0]]), P, 0.01 * P, np.eye(2), np.eye(1),
                       gain_bound=5.0, saturating=np.array([True]))
    with pytest.raises(InvalidInputError, match="one multiplier array per sector vertex"):
        lmi.exact_decay_rate(np.zeros((1, 2)), extra=[np.ones(lmi.n_pairs)])


def test_learning_in_entrywise_mode_keeps_every_certificate():
    learning_keeps_every_certificate("entrywise")


def test_lifted_theorem_1_gain_is_certified_at_least_at_its_own_rate(rng):
    """Theorem 1's bound is contained in the per-entry multipliers: general mode's gain, with
    the Perron-shaped multipliers of EntrywiseLMI.lift, is certified at least at general
    mode's rate, and the lifted point holds at every box vertex."""
    lifted = 0
    for A, B, K, Q, R, P, P_hat, D in instances(rng, 10, sizes=((2, 1), (3, 1), (3, 2))):
        general = robust_policy_update(B, K, P_hat, D, Q, R)
        if not general.success:
            continue
        lmi = EntrywiseLMI(B, K, P_hat, D, Q, R, gain_bound=general.gain_bound)
        z = lmi.lift(general.K, general.decay_rate)
        K_new, alpha, pairs = lmi.unpack_all(z)
        assert np.array_equal(K_new, general.K)
        assert alpha >= general.decay_rate * (1 - 1e-9) - 1e-12
        assert max(np.linalg.eigvalsh(F)[-1] for F in lmi.stability_matrices(z)) <= 1e-12 * max(
            1.0, np.abs(P_hat).max())
        assert box_vertex_residual(B, K, K_new, P_hat, D, Q, R, alpha) <= 1e-9
        lifted += 1
    assert lifted >= 6


def test_a_failed_entrywise_solve_falls_back_to_theorem_1s_gain(monkeypatch, rng):
    """Fault injection: when Clarabel returns no point, the update lifts general mode's gain
    and verifies it like any other answer (its certificate holds at every box vertex)."""
    from robustlmi.solvers import SOLVERS, SolverOutcome

    def broken(lmi, options):
        return SolverOutcome(z=None, status="error", raw_status="NumericalError",
                             solver="clarabel", solve_time=0.0)

    A, B, K, Q, R, P, P_hat, D = next(instances(rng, 1, sizes=((3, 1),)))
    expected = robust_policy_update(B, K, P_hat, D, Q, R)
    monkeypatch.setitem(SOLVERS, "clarabel", broken)
    res = robust_policy_update(B, K, P_hat, D, Q, R, mode="entrywise")
    assert expected.success and res.success
    assert res.solver.startswith("clarabel->structured") and "NumericalError" in res.message
    assert res.decay_rate >= expected.decay_rate * (1 - 1e-9)
    assert box_vertex_residual(B, K, res.K, P_hat, D, Q, R, res.decay_rate) <= 1e-9
