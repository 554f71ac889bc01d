"""The structured solver agrees with the SDP, or hands off, and proves every answer it gives."""

from __future__ import annotations

import numpy as np
import pytest

from robustlmi import analysis, robust_policy_update
from robustlmi.lmi import PolicyLMI
from robustlmi.solvers import solve_lmi
from robustlmi.solvers.structured import solve as structured_solve

from .conftest import random_plant
from .test_update import covering_box


def instance(rng, n, m):
    A, B, K = random_plant(rng, n, m)
    Q = np.diag(rng.uniform(0.5, 2.0, n))
    R = np.diag(rng.uniform(0.5, 2.0, m))
    P = analysis.value_kernel(A, B, K, Q, R)
    P_hat, D = covering_box(rng, P, rng.choice([0.02, 0.1, 0.3]))
    return A, B, K, Q, R, P, P_hat, D


CASES = [(2, 1), (4, 1), (4, 2), (4, 4), (6, 3), (6, 6), (8, 4)]


@pytest.mark.parametrize("mode", ["general", "frequent"])
@pytest.mark.parametrize("bound", ["inactive", "default", "active"])
def test_structured_matches_sdp_or_hands_off(rng, mode, bound):
    """Where the two SDP backends agree with each other (a trustworthy reference), the
    structured answer equals theirs to 1e-6; elsewhere (ill-conditioned instances) it is never
    worse than either SDP answer, whose own alphas are re-verified exactly."""
    proved = handed_off = compared = 0
    for n, m in CASES:
        for _ in range(2):
            A, B, K, Q, R, P, P_hat, D = instance(rng, n, m)
            x = rng.standard_normal(n)
            gain_bound = {"inactive": 20 * np.linalg.norm(K, 2), "default": None,
                          "active": 0.8 * np.linalg.norm(K, 2)}[bound]
            kwargs = dict(mode=mode, x=x, gain_bound=gain_bound)
            fast = robust_policy_update(B, K, P_hat, D, Q, R, solver="structured", **kwargs)
            sdp = [robust_policy_update(B, K, P_hat, D, Q, R, solver=name, **kwargs)
                   for name in ("clarabel", "picos")]
            if fast.solver == "structured":
                proved += 1
            else:
                assert fast.solver.startswith("structured->clarabel")
                assert "handed off" in fast.message or not fast.success
                handed_off += 1
            if fast.success:
                assert fast.gain_norm <= fast.gain_bound * (1 + 1e-9)
                if mode == "general":
                    tol = 1e-7 * np.abs(P).max() * (1 + np.linalg.norm(A - B @ fast.K, 2))
                    assert analysis.certificate_residual(A, B, fast.K, P, fast.decay_rate) <= tol
            alphas = [r.decay_rate if r.success else 0.0 for r in sdp]
            fast_alpha = fast.decay_rate if fast.success else 0.0
            if np.isclose(alphas[0], alphas[1], rtol=1e-7, atol=1e-9):
                assert np.isclose(fast_alpha, alphas[0], rtol=1e-6, atol=1e-9)
                compared += 1
            elif fast.solver == "structured":  # proved: never worse than an inaccurate SDP
                assert fast_alpha >= max(alphas) * (1 - 1e-6) - 1e-9
    assert compared >= 8
    # m = n (4 of 14 instances) always hands off, see test_fully_actuated_general_mode_hands_off;
    # with the bound at 0.8 ||K_i|| most of the rest need a larger gain and hand off too
    if bound in ("inactive", "default"):
        assert proved >= 3
    if bound == "active":
        assert handed_off >= 4


def test_fully_actuated_general_mode_hands_off(rng):
    """m = n: P Π P = P^2 ⪰ λ_min(P)^2 I > beta^2 I, so alpha grows with gamma2 without bound
    and only the gain bound stops it: the reduction cannot be exact."""
    A, B, K, Q, R, P, P_hat, D = instance(rng, 3, 3)
    lmi = PolicyLMI(B, K, P_hat, D, Q, R, gain_bound=10 * np.linalg.norm(K, 2))
    outcome = structured_solve(lmi)
    assert outcome.status == "handoff" and "gain bound may be active" in outcome.info["reason"]


def underactuated_instance(rng, n):
    """The benchmark's family: ``m = n / 4`` inputs, an LQR-like gain, its true kernel ``P``
    inside a box ``P_hat ± D`` with ``beta = 0.1 lambda_min(P)``."""
    from scipy import linalg

    from robustlmi.intervals import worst_case_norm

    m = max(1, n // 4)
    while True:
        A = rng.standard_normal((n, n)) / np.sqrt(n)
        B = rng.standard_normal((n, m)) / np.sqrt(n)
        try:
            X = linalg.solve_continuous_are(A, B, np.eye(n), np.eye(m))
        except (np.linalg.LinAlgError, ValueError):
            continue
        K = 1.2 * (B.T @ X)
        if analysis.is_stabilizing(A, B, K):
            break
    Q, R = np.eye(n), np.eye(m)
    P = analysis.value_kernel(A, B, K, Q, R)
    D = np.abs(P) + 0.1 * np.abs(P).max()
    D *= 0.1 * np.linalg.eigvalsh(P)[0] / worst_case_norm(D)
    signs = rng.uniform(-1, 1, (n, n))
    return A, B, K, Q, R, P, P + (np.triu(signs) + np.triu(signs, 1).T) * D, D


@pytest.mark.parametrize("mode", ["general", "frequent"])
def test_default_bound_is_met_by_another_member_of_the_optimal_set(rng, mode):
    """With the default gain bound, ``K*`` is usually too large, but the optimal set is a
    matrix ball around it: the structured path returns a member inside the bound, proves it
    by the duality gap, and the SDPs (the gain bound included) reach no higher alpha."""
    members = set()
    for n in (4, 8):
        for _ in range(3):
            A, B, K, Q, R, P, P_hat, D = underactuated_instance(rng, n)
            x = rng.standard_normal(n)
            result = robust_policy_update(B, K, P_hat, D, Q, R, mode=mode, x=x)
            sdp = [robust_policy_update(B, K, P_hat, D, Q, R, mode=mode, x=x, solver=name)
                   for name in ("clarabel", "picos")]
            lmi = PolicyLMI(B, K, P_hat, D, Q, R, mode=mode, x=x, gain_bound=result.gain_bound)
            outcome = structured_solve(lmi)
            if outcome.status != "optimal":
                continue
            members.add(outcome.info["member"])
            assert result.solver == "structured"
            # a refused update (best rate not positive) still reports the solver's optimum
            rates = [r.decay_rate if r.success else r.solver_decay_rate for r in [result, *sdp]]
            # never below an SDP answer; equal to them where they agree with each other
            assert rates[0] >= max(rates[1:]) - 1e-6 * max(1.0, abs(max(rates[1:])))
            if np.isclose(rates[1], rates[2], rtol=1e-7):
                assert np.isclose(rates[0], rates[1], rtol=1e-6)
            if result.success:
                assert result.gain_norm <= result.gain_bound * (1 + 1e-12)
            if result.success and mode == "general":  # the certificate holds on the true plant
                tol = 1e-7 * np.abs(P).max() * (1 + np.linalg.norm(A - B @ result.K, 2))
                assert analysis.certificate_residual(A, B, result.K, P,
                                                     result.decay_rate) <= tol
    assert "ridge" in members


def test_bounded_member_meets_the_optimal_set_condition(rng):
    """The ridge member ``K*(I + S / lambda)^{-1}`` satisfies the completed-square condition
    ``(K - K*)^T B^T B (K - K*) / gamma2 ⪯ S`` it was built to satisfy, checked directly."""
    from robustlmi.solvers import structured

    A, B, K, Q, R, P, P_hat, D = underactuated_instance(rng, 8)
    lmi = PolicyLMI(B, K, P_hat, D, Q, R, gain_bound=1e6)
    reduced = structured._Reduced(lmi)
    gamma1, gamma2, alpha, _, _ = structured._solve_reduced(reduced, 1e40, lmi)
    target = alpha - 1e-6 * max(1.0, abs(alpha))
    K_star = gamma2 * reduced.W
    member = structured._bounded_member(reduced, gamma1, gamma2, target, 1e6)
    assert member is not None and np.linalg.norm(member, 2) < np.linalg.norm(K_star, 2)
    S = reduced.original_matrix(gamma1, gamma2) - target * lmi.H
    gap = S - (member - K_star).T @ B.T @ B @ (member - K_star) / gamma2
    assert np.linalg.eigvalsh(gap)[0] >= -1e-9 * np.abs(S).max()
    assert lmi.exact_decay_rate(member, gamma1, gamma2) >= target - 1e-9


def test_ridge_member_in_the_input_metric_is_least_frobenius_norm_for_its_distance(rng):
    """The ridge member in the input metric minimises ``||K||_F^2 + lambda tr(Delta S^{-1}
    Delta^T)`` with ``Delta = C (K - K*)``, ``C^T C = B^T B``, so it is the gain of least
    Frobenius norm among those no farther from ``K*`` in that distance: checked against cvxpy
    (Clarabel) on plants whose ``B`` has unequal singular values. It is the family the default
    call falls back on when the member that ignores the metric exceeds the gain bound."""
    cp = pytest.importorskip("cvxpy")
    from robustlmi.solvers import structured

    for _ in range(3):
        A, B, K, Q, R, P, P_hat, D = underactuated_instance(rng, 8)
        singular = np.linalg.svd(B, compute_uv=False)
        assert singular[0] > 1.01 * singular[-1]  # the metric matters
        lmi = PolicyLMI(B, K, P_hat, D, Q, R, gain_bound=1e6)
        reduced = structured._Reduced(lmi)
        gamma1, gamma2, alpha, _, _ = structured._solve_reduced(reduced, 1e40, lmi)
        target = alpha - 1e-4 * max(1.0, abs(alpha))
        K_star = gamma2 * reduced.W
        S = reduced.original_matrix(gamma1, gamma2) - target * lmi.H
        sigma, V = np.linalg.eigh(S)
        assert sigma[0] > 0
        member = structured._ridge_member(reduced, sigma, V, reduced.C @ K_star @ V, gamma2,
                                          reduced.input_metric)
        assert member is not None
        gap = S - (member - K_star).T @ B.T @ B @ (member - K_star) / gamma2  # in the ball
        assert np.linalg.eigvalsh(gap)[0] >= -1e-9 * np.abs(S).max()
        S_inv_half = (V / np.sqrt(sigma)) @ V.T
        C = reduced.C
        distance = float(np.linalg.norm(C @ (member - K_star) @ S_inv_half, "fro"))
        K_var = cp.Variable(member.shape)
        problem = cp.Problem(cp.Minimize(cp.norm(K_var, "fro")),
                             [cp.norm(C @ (K_var - K_star) @ S_inv_half, "fro") <= distance])
        problem.solve(solver=cp.CLARABEL)
        least = float(problem.value)
        ours = float(np.linalg.norm(member, "fro"))
        assert ours <= least * (1 + 1e-5) + 1e-9
        assert ours >= least * (1 - 1e-5) - 1e-9  # cvxpy's answer is a feasible point


def test_smoothed_model_derivatives_match_finite_differences(rng):
    """The soft-minimum model's gradient and Hessian (Daleckii-Krein) against central
    differences, at a point where the two smallest eigenvalues are within a few tau."""
    from robustlmi.solvers import structured

    A, B, K, Q, R, P, P_hat, D = underactuated_instance(rng, 4)
    reduced = structured._Reduced(PolicyLMI(B, K, P_hat, D, Q, R, gain_bound=100.0))
    t = np.array([0.3, -1.0])
    values, _ = reduced.evaluate(*structured._gammas(reduced, t), 2)
    tau = max(0.5 * float(values[1] - values[0]), 1e-3)
    value, gradient, hessian = reduced.smooth_model(t, tau)
    assert values[0] - tau * np.log(4) <= value <= values[0]
    h = 1e-5
    for k in range(2):
        e = np.zeros(2)
        e[k] = h
        plus, minus = reduced.smooth_model(t + e, tau), reduced.smooth_model(t - e, tau)
        assert np.isclose(gradient[k], (plus[0] - minus[0]) / (2 * h), rtol=1e-6, atol=1e-9)
        assert np.allclose(hessian[k], (plus[1] - minus[1]) / (2 * h), rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize(("mode", "n", "seeds"), [("general", 2, range(40)),
                                                   ("frequent", 2, range(60)),
                                                   ("frequent", 3, range(60))])
def test_kinks_are_proved_without_the_bracketing_search(monkeypatch, mode, n, seeds):
    """Where Newton stalls (general mode, n = 2: the two eigenvalues meet; frequent mode: a
    near-crossing), the conical point, the smoothed continuation or, with one multiplier,
    Brent's method answers; the nested bracketing search (hundreds of eigendecompositions)
    is never reached, and the answer equals Clarabel's."""
    from robustlmi.solvers import structured

    def forbidden(*args, **kwargs):
        raise AssertionError("the bracketing search was used")

    monkeypatch.setattr(structured, "_search", forbidden)
    kinks = 0
    for seed in seeds:
        A, B, K, Q, R, P, P_hat, D = underactuated_instance(np.random.default_rng(seed), n)
        x = np.random.default_rng(seed + 1000).standard_normal(n)
        lmi = PolicyLMI(B, K, P_hat, D, Q, R, mode=mode, x=x,
                        gain_bound=1e3 * np.linalg.norm(K, 2))
        reduced = structured._Reduced(lmi)
        cap = structured._gamma2_ceiling(reduced, exact=False)
        start = structured._starting_point(reduced, cap, None)
        _, converged = structured._newton(reduced, start, np.log(cap))
        if converged:
            continue
        kinks += 1
        outcome = structured_solve(lmi)
        sdp = solve_lmi(lmi, "clarabel")
        K_sdp, _, gamma1, gamma2 = lmi.unpack(sdp.z)
        alpha_sdp = lmi.exact_decay_rate(K_sdp, gamma1, gamma2)
        assert outcome.status == "optimal"
        alpha = lmi.unpack(outcome.z)[1]
        assert alpha >= alpha_sdp - 1e-6 * max(1.0, abs(alpha_sdp))
        upper = outcome.info["upper_bound"]
        assert alpha <= upper + 1e-12 * max(1.0, abs(upper))  # weak duality, to rounding
    assert kinks >= 1


def test_proof_is_an_upper_bound_on_the_sdp(rng):
    for n, m in [(3, 1), (5, 2), (6, 2)]:
        A, B, K, Q, R, P, P_hat, D = instance(rng, n, m)
        for mode in ("general", "frequent"):
            lmi = PolicyLMI(B, K, P_hat, D, Q, R, mode=mode, x=rng.standard_normal(n),
                            gain_bound=20 * np.linalg.norm(K, 2))
            outcome = structured_solve(lmi)
            if outcome.status != "optimal":
                continue
            sdp = solve_lmi(lmi, "clarabel")
            if sdp.z is None:
                continue
            K_sdp, _, gamma1, gamma2 = lmi.unpack(sdp.z)
            # the SDP point's own exact alpha (its reported alpha may be slightly infeasible)
            alpha_sdp = lmi.exact_decay_rate(K_sdp, gamma1, gamma2)
            # weak duality: no feasible point of the SDP beats the certificate
            assert outcome.info["upper_bound"] >= alpha_sdp - 1e-9 * max(1, abs(alpha_sdp))
            assert outcome.info["gap"] <= 1e-7 * max(1, abs(outcome.info["upper_bound"]))


def test_rank_deficient_B_hands_off(rng):
    A, B, K, Q, R, P, P_hat, D = instance(rng, 3, 2)
    B = np.c_[B[:, :1], 2 * B[:, :1]]
    K = np.zeros((2, 3))
    lmi = PolicyLMI(B, K, P_hat, D, Q, R, gain_bound=1.0)
    assert structured_solve(lmi).status == "handoff"


def test_a_clarabel_panic_is_a_failed_solve_and_the_other_backend_answers(plant2, monkeypatch):
    """A Rust panic inside Clarabel reaches Python as pyo3's PanicException, a BaseException:
    the backend reports it as an error without a point, and the hand-off tries PICOS."""
    import clarabel

    from robustlmi.solvers import clarabel_backend

    A, B, K = plant2
    Q, R = np.eye(2), np.eye(1)
    P = analysis.value_kernel(A, B, K, Q, R)
    lmi = PolicyLMI(B, K, P, 0.01 * np.abs(P), Q, R, gain_bound=1e3)
    PanicException = type("PanicException", (BaseException,), {})

    class Panicking:
        def __init__(self, *args):
            pass

        def solve(self):
            raise PanicException("Eigval error: Eigen(1)")

    monkeypatch.setattr(clarabel, "DefaultSolver", Panicking)
    outcome = clarabel_backend.solve(lmi)
    assert outcome.z is None and outcome.status == "error"
    assert outcome.raw_status == "SolverPanic"
    assert solve_lmi(lmi, "clarabel").z is None
    # the default path, made to hand off (no gap is small enough): Clarabel (n <= 12)
    # panics, PICOS answers
    routed = solve_lmi(lmi, "structured", gap_rtol=-1.0)
    assert routed.z is not None and routed.solver == "structured->clarabel->picos"


def test_default_solver_is_structured(plant2):
    A, B, K = plant2
    Q, R = np.eye(2), np.eye(1)
    P = analysis.value_kernel(A, B, K, Q, R)
    res = robust_policy_update(B, K, P, 0.01 * np.abs(P), Q, R, gain_bound=1e3)
    assert res.solver == "structured" and res.success


@pytest.mark.parametrize("n", [1, 2, 16, 70])
def test_private_triangular_solve_matches_scipy(rng, n):
    from scipy import linalg

    from robustlmi._linalg import solve_triangular

    L = np.tril(rng.standard_normal((n, n))) + n * np.eye(n)
    B = rng.standard_normal((n, 3))
    for lower, T in ((True, L), (False, L.T)):
        for trans in (False, True):
            expected = linalg.solve_triangular(T, B, lower=lower, trans="T" if trans else "N")
            assert np.allclose(solve_triangular(T, B, lower=lower, trans=trans), expected)


def test_a_failing_sdp_backend_hands_on_to_the_other(rng, monkeypatch):
    """When the hand-off target returns no point (an error), the default path asks the other
    SDP backend before refusing, says so in the result, and the answer is verified as usual;
    a backend that reports infeasibility is believed unless the reduction found a feasible
    point, which is then returned (and verified)."""
    import robustlmi.solvers as solvers

    A, B, K, Q, R, P, P_hat, D = instance(rng, 2, 1)
    reference = robust_policy_update(B, K, P_hat, D, Q, R, solver="picos")
    real = dict(solvers.SOLVERS)

    def broken(lmi, options):
        outcome = real["clarabel"](lmi, options)
        return solvers.SolverOutcome(None, "error", "ZeroDivisionError: injected", "clarabel",
                                     outcome.solve_time)

    monkeypatch.setitem(solvers.SOLVERS, "clarabel", broken)
    tight = 0.8 * np.linalg.norm(K, 2)  # an active bound: the reduction hands off
    result = robust_policy_update(B, K, P_hat, D, Q, R, gain_bound=tight)
    direct = robust_policy_update(B, K, P_hat, D, Q, R, gain_bound=tight, solver="picos")
    assert result.solver == "structured->clarabel->picos"
    assert result.success == direct.success
    if result.success:
        assert np.isclose(result.decay_rate, direct.decay_rate, rtol=1e-6)
        assert "clarabel failed (ZeroDivisionError: injected)" in result.message
    assert reference.solver == "picos"

    def infeasible(lmi, options):
        return solvers.SolverOutcome(None, "infeasible", "PrimalInfeasible", "clarabel", 0.0)

    monkeypatch.setitem(solvers.SOLVERS, "clarabel", infeasible)
    believed = robust_policy_update(B, K, P_hat, D, Q, R, gain_bound=tight)
    lmi = PolicyLMI(B, K, P_hat, D, Q, R, gain_bound=tight)
    if "feasible_z" in structured_solve(lmi).info:
        # the reduction holds a feasible point: the claim of infeasibility is refuted by it
        assert believed.solver == "structured->clarabel->structured"
        assert believed.solver_status == "inaccurate"
    else:
        assert believed.solver == "structured->clarabel" and not believed.success


def test_an_sdp_answer_below_the_reductions_feasible_point_is_not_believed(rng, monkeypatch):
    """A backend that reports "optimal" for a point worse than one the reduction holds (here:
    Clarabel answering a problem with half the gain bound, a feasible but suboptimal point)
    is refuted by that point; the other backend is asked, and the better answer returned."""
    import dataclasses

    import robustlmi.solvers as solvers

    real = dict(solvers.SOLVERS)
    checked = 0
    for _ in range(6):
        A, B, K, Q, R, P, P_hat, D = instance(rng, 3, 1)
        tight = 0.8 * np.linalg.norm(K, 2)
        lmi = PolicyLMI(B, K, P_hat, D, Q, R, gain_bound=tight)
        handoff = structured_solve(lmi)
        if "feasible_z" not in handoff.info:
            continue
        smaller = PolicyLMI(B, K, P_hat, D, Q, R, gain_bound=0.5 * tight)
        weak = real["clarabel"](smaller, {})
        K_weak, _, pairs = smaller.unpack_all(weak.z)
        if weak.z is None or smaller.exact_decay_rate(K_weak, *pairs[0]) >= (
                handoff.info["lower_bound"] - 1e-6):
            continue

        def suboptimal(problem, options, weak=weak):
            return dataclasses.replace(weak, status="optimal")

        monkeypatch.setitem(solvers.SOLVERS, "clarabel", suboptimal)
        outcome = solvers.solve_lmi(lmi, "structured")
        monkeypatch.setitem(solvers.SOLVERS, "clarabel", real["clarabel"])
        assert outcome.solver in ("structured->clarabel->picos",
                                  "structured->clarabel->structured")
        assert outcome.info["first_short_of"] == handoff.info["lower_bound"]
        K_new, _, pairs = lmi.unpack_all(outcome.z)
        rate = lmi.exact_decay_rate(K_new, *pairs[0])
        assert rate >= handoff.info["lower_bound"] - 1e-6 * max(1.0, abs(rate))
        checked += 1
    assert checked >= 1


def test_best_gamma1_matches_a_dense_grid(rng):
    """The one-dimensional maximisation over gamma1 (used along a flat ridge of maximisers)
    reaches the best value of a dense grid in log gamma1, at several fixed gamma2."""
    from robustlmi.solvers import structured

    A, B, K, Q, R, P, P_hat, D = underactuated_instance(rng, 4)
    reduced = structured._Reduced(PolicyLMI(B, K, P_hat, D, Q, R, gain_bound=100.0))
    for gamma2 in (0.01, 0.1, 1.0):
        value, gamma1 = structured._best_gamma1(reduced, gamma2, 0.0)
        grid = [float(reduced.evaluate(np.exp(t), gamma2)[0][0])
                for t in np.linspace(-25, 15, 4001)]
        assert value >= max(grid) - 1e-9 * max(1.0, abs(max(grid)))
        assert np.isclose(float(reduced.evaluate(gamma1, gamma2)[0][0]), value)
