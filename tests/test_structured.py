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
    # m = n (4 of 14 instances) always hands off in general mode, see the next test
    if bound == "inactive":
        assert proved >= 3
    if bound == "active":
        assert handed_off >= 10


def test_fully_actuated_general_mode_hands_off(rng):
    """m = n: P Π P = P^2 ⪰ λ_min(P)^2 I > beta^2 I, so alpha grows with gamma2 without bound
    and only the gain bound stops it: the reduction cannot be exact."""
    A, B, K, Q, R, P, P_hat, D = instance(rng, 3, 3)
    lmi = PolicyLMI(B, K, P_hat, D, Q, R, gain_bound=10 * np.linalg.norm(K, 2))
    outcome = structured_solve(lmi)
    assert outcome.status == "handoff" and "gain bound is active" in outcome.info["reason"]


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
    a backend that reports infeasibility is believed."""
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
    assert believed.solver == "structured->clarabel" and not believed.success
