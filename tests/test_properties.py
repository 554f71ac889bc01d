"""Property-based tests (hypothesis) of the interval tools, the critic, the LMI assembly and the
policy update.

The profile is chosen in ``tests/conftest.py``: ``ci`` (default) is derandomised, so that every
run draws the same examples, the tests are deterministic and their runtime is bounded;
``HYPOTHESIS_PROFILE=thorough`` draws new random examples, ten times as many. Plants are drawn
from a seed (``numpy`` generators seeded by hypothesis integers) because only well-posed
instances (controllable, stabilising gain) are of interest; matrices for the interval tools are
drawn element by element.

Each property states a fact the code must satisfy (a bound, an identity of a theorem, an
invariance), never the code's own formula again: the bounds are checked on members of the box,
not against a second copy of ``maximize``.
"""

from __future__ import annotations

import itertools

import numpy as np
from hypothesis import assume, event, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from robustlmi import analysis, fit_value_function, maximize, robust_policy_update
from robustlmi.apps.safety_study import certificate_violation
from robustlmi.bounds import lemma3_bound, orthant_product_bound, young_bound, young_gap
from robustlmi.critic import quadratic_basis, symmetric_to_vech
from robustlmi.enums import REFUSALS as ACTOR_REFUSALS
from robustlmi.intervals import (
    IntervalMatrix,
    linear_image_bounds,
    sign_pattern,
    symmetric_product_radius,
    worst_case_norm,
)
from robustlmi.lmi import PolicyLMI

from .conftest import HYPOTHESIS_PROFILE, random_plant
from .test_update import plant_with_kernel

#: Per-test example counts below are for the ``ci`` profile; another profile scales them.
SCALE = settings.default.max_examples / settings.get_profile("ci").max_examples

REFUSALS = ACTOR_REFUSALS

finite = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False, width=64)
unit = st.floats(0.0, 1.0, allow_nan=False, width=64)


def _sym(M):
    return np.triu(M) + np.triu(M, 1).T


@st.composite
def interval_matrices(draw, symmetric=True, n=None):
    """A (possibly symmetric) interval matrix [lower, upper] and a point t in [0, 1]^(n x n)
    that picks a member lower + t (upper - lower)."""
    n = draw(st.integers(1, 5)) if n is None else n
    center = draw(hnp.arrays(float, (n, n), elements=finite))
    radius = draw(hnp.arrays(float, (n, n), elements=st.floats(0.0, 5.0, width=64)))
    t = draw(hnp.arrays(float, (n, n), elements=unit))
    if symmetric:
        center, radius, t = _sym(center), _sym(radius), _sym(t)
    return center - radius, center + radius, t


@st.composite
def sign_vectors(draw, n):
    """A state with an arbitrary sign pattern, zeros included."""
    signs = draw(hnp.arrays(float, (n,), elements=st.sampled_from([-1.0, 0.0, 1.0])))
    size = draw(hnp.arrays(float, (n,), elements=st.floats(0.1, 10.0, width=64)))
    return signs * size


@st.composite
def box_and_orthant(draw, symmetric=True):
    lower, upper, t = draw(interval_matrices(symmetric=symmetric))
    n = lower.shape[0]
    x = draw(sign_vectors(n))
    z = np.abs(draw(hnp.arrays(float, (n,), elements=st.floats(0.0, 10.0, width=64))))
    return lower, upper, t, x, z


# ---------------------------------------------------------------------- maximize, bounds
@given(box_and_orthant(symmetric=False))
def test_maximize_is_definition_1_and_bounds_the_quadratic_form(case):
    lower, upper, t, x, _ = case
    C = maximize(lower, upper, x)
    assert IntervalMatrix(lower, upper).contains(C)  # a vertex of the box: the bound is attained
    M = lower + t * (upper - lower)
    scale = 1.0 + np.abs(C).max() * float(x @ x)
    assert x @ M @ x <= x @ C @ x + 1e-12 * scale


@given(box_and_orthant(symmetric=False))
def test_maximize_on_the_sign_pattern_bounds_the_whole_closed_orthant(case):
    """Lemma 3 on the orthant: with C = maximize(lower, upper, sign_pattern(x)),
    z^T M z <= z^T C z for every z with s_i z_i >= 0 (zero components read as positive)."""
    lower, upper, t, x, z = case
    s = sign_pattern(x)
    C = lemma3_bound(lower, upper, x)
    z = s * z
    M = lower + t * (upper - lower)
    assert z @ M @ z <= z @ C @ z + 1e-12 * (1.0 + np.abs(C).max() * float(z @ z))


@given(interval_matrices(), st.data())
def test_worst_case_norm_is_exact(box, data):
    lower, upper, t = box
    D = 0.5 * (upper - lower)
    n = D.shape[0]
    signs = _sym(data.draw(hnp.arrays(float, (n, n), elements=st.floats(-1.0, 1.0,
                                                                         width=64))))
    beta = worst_case_norm(D)
    assert np.linalg.norm(signs * D, 2) <= beta * (1 + 1e-12) + 1e-12
    assert np.isclose(np.linalg.norm(D, 2), beta, rtol=1e-12, atol=1e-12)  # dP = D attains it


@given(interval_matrices(), st.data())
def test_symmetric_product_radius_is_the_exact_image_bound(box, data):
    lower, upper, t = box
    D = 0.5 * (upper - lower)
    n = D.shape[0]
    G = data.draw(hnp.arrays(float, (n, n), elements=finite))
    closed = symmetric_product_radius(D, G)
    center, generic = linear_image_bounds(lambda M: M @ G + G.T @ M, np.zeros((n, n)), D)
    assert np.allclose(center, 0.0)
    assert np.allclose(closed, generic, rtol=1e-10, atol=1e-10)
    dP = (2.0 * t - 1.0) * D  # a symmetric member of the box
    assert np.all(np.abs(dP @ G + G.T @ dP) <= closed + 1e-10 * (1 + np.abs(closed).max()))


@given(box_and_orthant())
def test_orthant_product_bound(case):
    """Errata E10: z^T dP dP^T z <= z^T C C^T z on the orthant, C = maximize(dP, x)."""
    lower, upper, t, x, z = case
    D = 0.5 * (upper - lower)
    _, CCt = orthant_product_bound(D, x)
    s = sign_pattern(x)
    z = s * z
    dP = (2.0 * t - 1.0) * D
    lhs = float(np.sum((dP.T @ z) ** 2))
    assert lhs <= z @ CCt @ z + 1e-10 * (1.0 + float(z @ CCt @ z))


@given(st.integers(1, 4), st.integers(1, 3), st.floats(1e-3, 1e3), st.data())
def test_young_bound(n, k, gamma, data):
    E = data.draw(hnp.arrays(float, (n, k), elements=finite))
    F = data.draw(hnp.arrays(float, (n, k), elements=finite))
    bound = young_bound(E, F, gamma)
    gap = young_gap(E, F, gamma)
    assert np.allclose(bound - (E @ F.T + F @ E.T), gap, atol=1e-8 * (1 + np.abs(bound).max()))
    assert np.linalg.eigvalsh(gap)[0] >= -1e-9 * (1 + np.abs(bound).max())


# ---------------------------------------------------------------------- critic
@st.composite
def irl_problems(draw):
    """A value kernel P > 0 and IRL rows consistent with it (any x_end is admissible: the
    critic only sees x_start, x_end and the cost)."""
    seed = draw(st.integers(0, 2**32 - 1))
    n = draw(st.integers(1, 4))
    extra = draw(st.integers(2, 30))
    rng = np.random.default_rng(seed)
    L = rng.standard_normal((n, n))
    P = L @ L.T + 0.1 * np.eye(n)
    p = n * (n + 1) // 2
    x_start = rng.standard_normal((p + extra, n))
    contraction = rng.standard_normal((n, n))
    contraction *= 0.7 / max(np.linalg.norm(contraction, 2), 1e-12)
    x_end = x_start @ contraction.T
    cost = (np.einsum("ki,ij,kj->k", x_start, P, x_start)
            - np.einsum("ki,ij,kj->k", x_end, P, x_end))
    return P, x_start, x_end, cost, rng


@given(irl_problems())
def test_critic_recovers_the_kernel_from_exact_data(problem):
    P, x_start, x_end, cost, _ = problem
    est = fit_value_function(x_start, x_end, cost)
    scale = np.abs(P).max()
    assert np.allclose(est.P_hat, P, rtol=1e-7, atol=1e-7 * scale)
    assert np.all(est.D >= 0) and np.array_equal(est.D, est.D.T)
    assert np.all(est.D <= 1e-6 * scale)
    assert est.covers(P, atol=1e-9 * scale)
    assert est.rank == est.n_params and est.n_samples == len(cost)
    assert np.isclose(est.beta, worst_case_norm(est.D))


@given(irl_problems(), st.floats(1e-3, 1.0), st.floats(0.1, 10.0), st.floats(0.1, 10.0))
def test_critic_on_noisy_data_is_least_squares_and_equivariant(problem, noise, c, s):
    P, x_start, x_end, cost, rng = problem
    cost = cost + noise * np.abs(cost).max() * rng.standard_normal(cost.shape)
    est = fit_value_function(x_start, x_end, cost)
    X = quadratic_basis(x_start) - quadratic_basis(x_end)
    # least squares: the residuals of P_hat are orthogonal to the regressor (normal equations)
    residuals = cost - X @ symmetric_to_vech(est.P_hat)
    assert np.abs(X.T @ residuals).max() <= 1e-8 * np.abs(X).max() * np.abs(cost).sum()
    assert np.array_equal(est.P_hat, est.P_hat.T) and np.array_equal(est.D, est.D.T)
    # wider by construction: joint (Bonferroni) box and Student t quantiles
    joint = fit_value_function(x_start, x_end, cost, joint=True)
    student = fit_value_function(x_start, x_end, cost, quantile="t")
    assert np.allclose(joint.P_hat, est.P_hat) and np.all(joint.D >= est.D)
    assert np.all(student.D >= est.D)
    # equivariance: the cost scales P by c, the states scale it by 1 / s^2
    scaled = fit_value_function(s * x_start, s * x_end, c * cost)
    factor = c / s**2
    tol = 1e-7 * factor * (np.abs(est.P_hat).max() + np.abs(est.D).max())
    assert np.allclose(scaled.P_hat, factor * est.P_hat, rtol=1e-7, atol=tol)
    assert np.allclose(scaled.D, factor * est.D, rtol=1e-7, atol=tol)
    # the order of the samples does not matter
    order = rng.permutation(len(cost))
    shuffled = fit_value_function(x_start[order], x_end[order], cost[order])
    assert np.allclose(shuffled.P_hat, est.P_hat, rtol=1e-8, atol=tol)


# ---------------------------------------------------------------------- LMI assembly
@st.composite
def lmi_instances(draw):
    seed = draw(st.integers(0, 2**32 - 1))
    n = draw(st.integers(1, 4))
    m = draw(st.integers(1, 3))
    mode = draw(st.sampled_from(["general", "frequent"]))
    alpha_bound = draw(st.sampled_from(["paper", "young", "tight"]))
    rng = np.random.default_rng(seed)
    B = rng.standard_normal((n, m))
    K_i = rng.standard_normal((m, n))
    L = rng.standard_normal((n, n))
    P_hat = L @ L.T + 0.5 * np.eye(n)
    D = _sym(np.abs(rng.standard_normal((n, n)))) * draw(st.sampled_from([0.0, 0.01, 0.3]))
    Q = np.diag(rng.uniform(0.1, 2.0, n))
    R = np.diag(rng.uniform(0.1, 2.0, m))
    x = rng.standard_normal(n)
    lmi = PolicyLMI(B, K_i, P_hat, D, Q, R, mode=mode, gain_bound=float(rng.uniform(0.5, 5)),
                    x=x, alpha_bound=alpha_bound)
    K = rng.standard_normal((m, n))
    alpha = float(rng.uniform(-2.0, 2.0))
    gamma1 = float(np.exp(rng.uniform(-3, 3)))
    gamma2 = float(np.exp(rng.uniform(-3, 3)))
    return lmi, K, alpha, gamma1, gamma2, rng


@given(lmi_instances())
def test_lmi_is_symmetric_and_affine(instance):
    lmi, K, alpha, gamma1, gamma2, rng = instance
    F = lmi.stability_matrix(K, alpha, gamma1, gamma2)
    assert F.shape == (lmi.stability_size,) * 2
    assert np.array_equal(F, F.T)
    F0, Fk, G0, Gk = lmi.affine_form()
    if isinstance(F0, list):  # one (F0, F_k) per input-saturation vertex; none here
        assert len(F0) == len(Fk) == 1
        F0, Fk = F0[0], Fk[0]
    z = lmi.pack(K, alpha, gamma1, gamma2)
    K_z, alpha_z, gamma1_z, gamma2_z = lmi.unpack(z)
    assert np.array_equal(K_z, K) and alpha_z == alpha and gamma2_z == gamma2
    assert np.allclose(F0 + np.tensordot(z, Fk, 1), lmi.stability_matrix(*lmi.unpack(z)),
                       atol=1e-10 * (1 + np.abs(F).max()))
    assert np.allclose(G0 + np.tensordot(z, Gk, 1), lmi.gain_matrix(K))
    assert np.allclose(Fk, np.swapaxes(Fk, 1, 2))
    assert np.linalg.eigvalsh(lmi.H)[0] > 0  # the weight of alpha is positive definite


@given(lmi_instances())
def test_schur_complement_has_the_inertia_of_the_lmi(instance):
    """With the -gamma blocks negative definite, F ⪯ 0 iff S0 + alpha H ⪯ 0; more precisely
    (Haynsworth) F and S0 + alpha H have the same number of positive eigenvalues."""
    lmi, K, alpha, gamma1, gamma2, _ = instance
    if not lmi.uses_gamma1:
        gamma1 = 0.0
    F = lmi.stability_matrix(K, alpha, gamma1, gamma2)
    S0 = lmi.schur_complement(K, gamma1, gamma2)
    assert S0 is not None and np.array_equal(S0, S0.T)
    S = S0 + alpha * lmi.H
    eig_F, eig_S = np.linalg.eigvalsh(F), np.linalg.eigvalsh(S)
    tol = 1e-9 * (1 + np.abs(F).max() + np.abs(S).max())
    assume(np.min(np.abs(eig_F)) > tol and np.min(np.abs(eig_S)) > tol)
    assert np.sum(eig_F > 0) == np.sum(eig_S > 0)


@given(lmi_instances())
def test_exact_decay_rate_is_the_boundary_of_feasibility(instance):
    lmi, K, _, gamma1, gamma2, _ = instance
    if not lmi.uses_gamma1:
        gamma1 = 0.0
    rate = lmi.exact_decay_rate(K, gamma1, gamma2)
    assert np.isfinite(rate)
    delta = 1e-4 * (1.0 + abs(rate))
    below = lmi.stability_matrix(K, rate - delta, gamma1, gamma2)
    above = lmi.stability_matrix(K, rate + delta, gamma1, gamma2)
    scale = 1e-9 * (1.0 + np.abs(below).max())
    assert np.linalg.eigvalsh(below)[-1] <= scale
    assert np.linalg.eigvalsh(above)[-1] > 0


@given(lmi_instances(), st.floats(0.5, 2.0))
def test_gain_lmi_is_the_norm_bound(instance, ratio):
    lmi, K, *_ = instance
    assume(abs(ratio - 1.0) > 1e-3)
    K = K / np.linalg.norm(K, 2) * lmi.gain_bound * ratio
    feasible = np.linalg.eigvalsh(lmi.gain_matrix(K))[0] >= 0
    assert feasible == (ratio < 1.0)


# ---------------------------------------------------------------------- policy update
@st.composite
def update_problems(draw):
    seed = draw(st.integers(0, 2**32 - 1))
    n = draw(st.integers(2, 3))
    m = draw(st.integers(1, 2))
    mode = draw(st.sampled_from(["general", "frequent"]))
    fraction = draw(st.sampled_from([0.0, 1e-3, 0.05, 0.2, 0.45, 1.5]))
    rng = np.random.default_rng(seed)
    A, B, K = random_plant(rng, n, m, unstable=draw(st.booleans()))
    Q = np.diag(rng.uniform(0.5, 2.0, n))
    R = np.diag(rng.uniform(0.5, 2.0, m))
    P = analysis.value_kernel(A, B, K, Q, R)
    D = np.abs(P) + 0.1 * np.abs(P).max()
    D *= fraction * np.linalg.eigvalsh(P)[0] / worst_case_norm(D)
    P_hat = P + (2 * _sym(rng.uniform(0, 1, (n, n))) - 1) * D  # P lies in the box P_hat ± D
    x = rng.standard_normal(n)
    return A, B, K, Q, R, P, P_hat, D, x, mode, rng


@settings(max_examples=round(40 * SCALE))
@given(update_problems())
def test_robust_update_returns_a_gain_only_with_its_certificate(problem):
    A, B, K, Q, R, P, P_hat, D, x, mode, rng = problem
    if np.linalg.eigvalsh(P_hat)[0] <= 0:
        return  # not a possible estimate of a stabilising gain's kernel (typed error, tested)
    res = robust_policy_update(B, K, P_hat, D, Q, R, mode=mode, x=x)
    event(f"{mode}: {res.status}")
    if not res.success:
        assert np.array_equal(res.K, K)
        assert res.status in REFUSALS and res.message
        assert np.isnan(res.decay_rate)
        return
    assert res.status == "certified" and res.decay_rate > 0
    assert np.linalg.norm(res.K, 2) <= res.gain_bound * (1 + 1e-6)
    pattern = res.sign_pattern if mode == "frequent" else None
    if mode == "frequent":
        assert np.array_equal(res.sign_pattern, sign_pattern(x))
    # the certificate holds on the true plant, whose kernel P is in the box
    assert certificate_violation(A, B, K, res.K, Q, R, res.decay_rate, pattern) <= 1e-9
    # ... and on other plants whose kernel is another member of the box (a vertex here)
    n = P.shape[0]
    vertex = P_hat + _sym(rng.choice([-1.0, 1.0], (n, n))) * D
    A_vertex = plant_with_kernel(rng, vertex, B, K, Q + K.T @ R @ K)
    assert np.allclose(analysis.value_kernel(A_vertex, B, K, Q, R), vertex, rtol=1e-8,
                       atol=1e-10)
    assert certificate_violation(A_vertex, B, K, res.K, Q, R, res.decay_rate, pattern) <= 1e-9
    if mode == "general":
        assert analysis.is_stabilizing(A, B, res.K)
        assert analysis.is_stabilizing(A_vertex, B, res.K)


@settings(max_examples=round(20 * SCALE))
@given(update_problems())
def test_robust_update_refusals_keep_the_gain_and_say_why(problem):
    """A box that is not positive definite leaves nothing to certify; a gain bound near zero
    leaves at most a certificate that is then true on the true plant."""
    A, B, K, Q, R, P, P_hat, D, x, mode, _ = problem
    if np.linalg.eigvalsh(P_hat)[0] <= 0:
        return
    wide = 2.0 * (np.linalg.eigvalsh(P_hat)[0] + 1.0) * np.ones_like(D)  # beta > lambda_min
    res = robust_policy_update(B, K, P_hat, wide, Q, R, mode=mode, x=x)
    assert not res.success and res.status == "box_not_positive_definite"
    # the reason is true: some vertex of the box (all enumerated) is not positive definite
    n = P_hat.shape[0]
    rows, cols = np.triu_indices(n)
    lowest = np.inf
    for signs in itertools.product((-1.0, 1.0), repeat=rows.size):
        member = P_hat.copy()
        member[rows, cols] += np.array(signs) * wide[rows, cols]
        member[cols, rows] = member[rows, cols]
        lowest = min(lowest, np.linalg.eigvalsh(member)[0])
    assert lowest <= 0 and np.isclose(res.box_min_eigenvalue, lowest)
    assert np.array_equal(res.K, K) and "beta" in res.message
    tiny = robust_policy_update(B, K, P_hat, D, Q, R, mode=mode, x=x,
                                gain_bound=1e-3 * np.linalg.norm(K, 2))
    event(f"tiny gain bound: {tiny.status}")
    if tiny.success:
        assert np.linalg.norm(tiny.K, 2) <= 1e-3 * np.linalg.norm(K, 2) * (1 + 1e-6)
        pattern = tiny.sign_pattern if mode == "frequent" else None
        assert certificate_violation(A, B, K, tiny.K, Q, R, tiny.decay_rate, pattern) <= 1e-9
    else:
        assert np.array_equal(tiny.K, K) and tiny.status in REFUSALS and tiny.message


def test_the_profile_named_by_the_environment_is_loaded():
    """``tests/conftest.py`` loads the profile ``HYPOTHESIS_PROFILE`` names (``ci`` by default).
    Under ``ci`` every run draws the same examples (two runs of one property see identical
    draws), at most ``max_examples`` of them, with no deadline and no example database; under
    ``thorough`` the draws are random and more numerous."""
    profile = settings.get_profile(HYPOTHESIS_PROFILE)
    for name in ("derandomize", "max_examples", "deadline", "print_blob", "database",
                 "suppress_health_check"):
        assert getattr(settings.default, name) == getattr(profile, name), name
    assert settings.default.deadline is None and settings.default.database is None
    thorough = settings.get_profile("thorough")
    assert not thorough.derandomize
    assert thorough.max_examples > settings.get_profile("ci").max_examples

    def draws():
        seen = []

        @given(st.integers(0, 2**32 - 1), hnp.arrays(float, (3,), elements=finite))
        def record(seed, array):
            seen.append((seed, array.tobytes()))

        record()
        return seen

    first, second = draws(), draws()
    assert 1 < len(first) <= settings.default.max_examples
    assert len(set(first)) > 1  # the draws vary within a run
    if settings.default.derandomize:
        assert first == second  # ... and identically across runs
