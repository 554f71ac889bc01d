"""robustlmi.config: the defaults are read at call time, reset restores them, names are checked."""

from __future__ import annotations

import numpy as np
import pytest

from robustlmi import analysis, config, robust_policy_update
from robustlmi.exceptions import InputTypeError, InvalidInputError, NonFiniteError
from robustlmi.lmi import PolicyLMI
from robustlmi.solvers import FEASIBILITY_TOL, structured
from robustlmi.solvers.structured import GAP_RTOL


@pytest.fixture(autouse=True)
def _restore_defaults():
    yield
    config.reset_defaults()


@pytest.fixture
def update_problem(plant2):
    A, B, K = plant2
    Q, R = np.eye(2), np.eye(1)
    P = analysis.value_kernel(A, B, K, Q, R)
    return B, K, P, 0.01 * np.abs(P), Q, R


def test_aliases_are_the_shipped_defaults():
    assert config.defaults["solvers.feasibility_tol"] == FEASIBILITY_TOL
    assert config.defaults["structured.gap_rtol"] == GAP_RTOL


def test_alpha_tol_default_makes_a_borderline_update_refuse_and_reset_restores(update_problem):
    before = robust_policy_update(*update_problem)
    assert before.certified
    config.set_defaults("update", alpha_tol=before.decay_rate * (1 + 1e-6))
    refused = robust_policy_update(*update_problem)
    assert not refused.success and refused.status == "decay_rate_too_small"
    assert np.array_equal(refused.K, update_problem[1])
    assert "alpha_tol" in refused.message
    # an explicit argument still wins over the default
    assert robust_policy_update(*update_problem, alpha_tol=1e-6).certified
    config.reset_defaults()
    after = robust_policy_update(*update_problem)
    assert after.certified and after.decay_rate == before.decay_rate
    assert np.array_equal(after.K, before.K)


def test_feasibility_tol_reaches_the_backend_and_the_verification(update_problem):
    base = robust_policy_update(*update_problem, solver="clarabel")
    config.set_defaults("solvers", feasibility_tol=1e-7)
    loose = robust_policy_update(*update_problem, solver="clarabel")
    assert base.certified and loose.certified
    base_scale = base.verify_tol / (10.0 * 1e-8)
    assert loose.verify_tol == pytest.approx(10.0 * 1e-7 * base_scale, rel=1e-3)


def test_verify_factor_scales_the_verification_tolerance(update_problem):
    base = robust_policy_update(*update_problem, solver="clarabel")
    config.set_defaults("update", verify_factor=20.0)
    wider = robust_policy_update(*update_problem, solver="clarabel")
    assert wider.verify_tol == pytest.approx(2.0 * base.verify_tol, rel=1e-6)


def test_gap_rtol_decides_the_structured_proof(update_problem):
    B, K, P, D, Q, R = update_problem
    problem = PolicyLMI(B, K, P, D, Q, R, gain_bound=100.0)  # the bound is not active
    proved = structured.solve(problem)
    if proved.status != "optimal" or proved.info["gap"] <= 0:
        pytest.skip("the reduction needs a proved answer with a positive gap here")
    alpha = problem.unpack(proved.z)[1]
    config.set_defaults("structured", gap_rtol=0.5 * proved.info["gap"] / max(1.0, abs(alpha)))
    assert structured.solve(problem).status == "handoff"
    config.reset_defaults("structured")
    assert structured.solve(problem).status == "optimal"


def test_unknown_names_are_errors_that_name_them():
    with pytest.raises(InvalidInputError, match="update.alpha_tolerance"):
        config.set_defaults("update", alpha_tolerance=1e-3)
    with pytest.raises(InvalidInputError, match="'updates'"):
        config.set_defaults("updates", alpha_tol=1e-3)
    with pytest.raises(InvalidInputError, match="'nowhere'"):
        config.reset_defaults("nowhere")


def test_a_bad_name_or_value_changes_nothing():
    with pytest.raises(InvalidInputError):
        config.set_defaults("update", alpha_tol=1e-3, typo=1.0)
    assert config.defaults["update.alpha_tol"] == 1e-6
    with pytest.raises(InvalidInputError):
        config.set_defaults("update", alpha_tol=-1.0)
    with pytest.raises(NonFiniteError):
        config.set_defaults("update", alpha_tol=float("nan"))
    with pytest.raises(InputTypeError):
        config.set_defaults("update", alpha_tol="small")
    assert config.defaults["update.alpha_tol"] == 1e-6


def test_reset_of_one_module_leaves_the_others():
    config.set_defaults("update", alpha_tol=1e-3)
    config.set_defaults("structured", gap_rtol=1e-5)
    config.reset_defaults("update")
    assert config.defaults["update.alpha_tol"] == 1e-6
    assert config.defaults["structured.gap_rtol"] == 1e-5
