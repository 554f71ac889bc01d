"""Adversarial certificate tests: the true ``P`` at the vertices of the box that are worst for
the returned gain, in every mode, with saturation and with gain constraints.

What an update proves (Theorems 1 and 2, errata E9): for the returned ``(K, alpha)`` and every
``P`` in the box ``P_hat ± D``, the decrease

.. math::
    F_Θ(P) = -Q - K_i^T R K_i + P B (K_i - Θ K) + (K_i - Θ K)^T B^T P + \\alpha P \\preceq 0

(on the orthant of ``x`` only, in frequent mode), which by Lemma 1 is
``P (A_P - B Θ K) + (.)^T P + alpha P`` for every plant ``A_P`` whose value kernel for the
current gain ``K_i`` is ``P``. ``F_Θ`` is affine in ``P`` and in ``Θ``, so its largest
eigenvalue (or, on an orthant, its largest value ``z^T F z``) over the box and the sector is
attained at a vertex of each: the vertices are the worst points, and the tests look there,
where the random members of the other tests sit in the slack of the bounds.

Each construction fixes its outcome by design: a true plant ``A`` with value kernel ``P`` for
``K_i``, a box built around it so that ``P`` *is* a chosen vertex (``P_hat = P - S∘D``), the
update, and then the certificate on that ``A`` and on the plant ``A*`` whose kernel is the
box's worst vertex for the returned gain (enumerated for ``n <= 3``, a local search over the
vertices for larger ``n``). The vertices are enumerated here, independently of
:func:`robustlmi.intervals.box_vertices`.

The tolerance is the update's own verification tolerance (errata E9): ten times the
backends' feasibility tolerance, scaled by the size of the matrix checked.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from robustlmi import analysis, robust_policy_update
from robustlmi.solvers import FEASIBILITY_TOL

from .conftest import random_plant
from .test_saturation import stable_plant
from .test_update import plant_with_kernel

#: The verification's factor on the backends' feasibility tolerance (errata E9), written here
#: rather than read from ``robustlmi.config`` so that loosening the library's check cannot
#: loosen the test's.
VERIFY_FACTOR = 10.0


def tolerance(F) -> float:
    """The verification tolerance for the matrix ``F`` (errata E9)."""
    return VERIFY_FACTOR * FEASIBILITY_TOL * max(1.0, float(np.abs(F).max()))


def sign_matrices(n, D):
    """Every symmetric ``S`` of ``±1`` on the uncertain entries (``D_ij > 0``, ``i <= j``)."""
    entries = [(i, j) for i in range(n) for j in range(i, n) if D[i, j] > 0]
    for signs in itertools.product((1.0, -1.0), repeat=len(entries)):
        S = np.zeros((n, n))
        for (i, j), s in zip(entries, signs, strict=True):
            S[i, j] = S[j, i] = s
        yield S


def sector_vertices(saturating, m):
    """Every ``θ`` of the sector box: 0 or 1 on the saturating inputs, 1 elsewhere."""
    saturating = np.zeros(m, bool) if saturating is None else np.asarray(saturating, bool)
    channels = np.flatnonzero(saturating)
    for bits in itertools.product((1.0, 0.0), repeat=channels.size):
        theta = np.ones(m)
        theta[channels] = bits
        yield theta


def orthant_max(F, s) -> float:
    """``max z^T F z`` over unit ``z`` in the closed orthant of the signs ``s`` (exact).

    With ``M = T F T``, ``T = diag(s)``, a maximiser ``y >= 0`` with support ``J`` satisfies
    ``M_JJ y_J = λ y_J`` (the KKT conditions), ``λ`` the maximum: enumerate the principal
    submatrices and their eigenvectors of one sign. (A repeated eigenvalue can hide its
    one-signed eigenvector from ``eigh``; points sampled on the orthant cover that case.)
    """
    M = s[:, None] * F * s[None, :]
    n = M.shape[0]
    y = np.abs(np.random.default_rng(0).standard_normal((256, n)))
    y /= np.linalg.norm(y, axis=1, keepdims=True)
    best = float(np.max(np.einsum("ki,ij,kj->k", y, M, y)))
    for size in range(1, n + 1):
        for J in itertools.combinations(range(n), size):
            values, vectors = np.linalg.eigh(M[np.ix_(J, J)])
            for value, vector in zip(values, vectors.T, strict=True):
                if np.all(vector >= -1e-12) or np.all(vector <= 1e-12):
                    best = max(best, float(value))
    return best


def decrease(B, K_i, K, P, Q, R, alpha, theta):
    """``F_Θ(P)`` above: the decrease of ``x^T P x`` along any plant whose kernel is ``P``."""
    step = K_i - theta[:, None] * K
    F = -Q - K_i.T @ R @ K_i + P @ B @ step + step.T @ B.T @ P + alpha * P
    return 0.5 * (F + F.T)


def worst_value(F, sign_pattern) -> float:
    """The largest eigenvalue, or the orthant maximum in frequent mode, relative to the
    verification tolerance (``<= 1`` is a certificate)."""
    value = (np.linalg.eigvalsh(F)[-1] if sign_pattern is None
             else orthant_max(F, np.asarray(sign_pattern, float)))
    return value / tolerance(F)


def worst_vertex(B, K_i, res, P_hat, D, Q, R, saturating, rng):
    """The vertex ``P*`` of the box and sector vertex ``θ`` worst for the returned gain, and
    its relative value: enumerated for ``n <= 3``, else a local search (single sign flips
    from random starts; the value is convex in ``P``, so the maximum is at a vertex)."""
    n, m = B.shape
    thetas = list(sector_vertices(saturating, m))

    def value(S):
        P = P_hat + S * D
        return max((worst_value(decrease(B, K_i, res.K, P, Q, R, res.decay_rate, theta),
                                res.sign_pattern), k) for k, theta in enumerate(thetas))

    if n <= 3:
        candidates = list(sign_matrices(n, D))
    else:
        candidates = []
        for _ in range(4):
            S = rng.choice([-1.0, 1.0], (n, n))
            S = np.triu(S) + np.triu(S, 1).T
            improved = True
            while improved:
                improved, current = False, value(S)[0]
                for i, j in itertools.combinations_with_replacement(range(n), 2):
                    T = S.copy()
                    T[i, j] = T[j, i] = -S[i, j]
                    if value(T)[0] > current:
                        S, improved = T, True
                        break
            candidates.append(S)
    scored = [(value(S), S) for S in candidates]
    (best, k), S = max(scored, key=lambda item: item[0][0])
    return P_hat + S * D, thetas[k], best


def box_around_vertex(P, S, fraction):
    """``(P_hat, D)`` with ``P = P_hat + S∘D`` a vertex and ``||D||_2 = fraction λ_min(P)``
    (so ``λ_min(P_hat) > ||D||_2`` for ``fraction < 1/2``: every member is positive definite)."""
    n = P.shape[0]
    D = np.abs(P) + 0.1 * np.abs(P).max() * np.ones((n, n))
    D *= fraction * np.linalg.eigvalsh(P)[0] / np.linalg.norm(D, 2)
    return P - S * D, D


def check_adversarially(A, B, K_i, Q, R, S, fraction, rng, **options):
    """The construction of the module notes for one plant and one vertex ``S``.

    Returns the update's result, after checking, when it is certified: the true plant at its
    vertex, the plant at the worst vertex for the returned gain, and every sector vertex.
    """
    n, m = B.shape
    P = analysis.value_kernel(A, B, K_i, Q, R)
    P_hat, D = box_around_vertex(P, S, fraction)
    if options.get("mode") == "frequent":
        options["x"] = rng.choice([-1.0, 1.0], n) * rng.uniform(0.5, 1.5, n)
    res = robust_policy_update(B, K_i, P_hat, D, Q, R, **options)
    if not res.success:
        assert np.array_equal(res.K, K_i)
        return res
    saturating = res.saturating
    constraints = options.get("gain_constraints")
    if constraints is not None:  # the returned gain meets the constraints it was asked for
        K = res.K
        assert np.all(K <= constraints.get("upper", np.inf) + tolerance(K))
        assert np.all(K >= constraints.get("lower", -np.inf) - tolerance(K))
    assert np.linalg.norm(res.K, 2) <= res.gain_bound * (1 + 1e-9)
    # the true plant, with its kernel P at the vertex S of the box
    for theta in sector_vertices(saturating, m):
        closed = A - B @ (theta[:, None] * res.K)
        F = P @ closed + closed.T @ P + res.decay_rate * P
        assert worst_value(0.5 * (F + F.T), res.sign_pattern) <= 1.0, (S, theta)
    # the plant whose kernel is the worst vertex of the same box for the returned gain
    P_star, theta, relative = worst_vertex(B, K_i, res, P_hat, D, Q, R, saturating, rng)
    A_star = plant_with_kernel(rng, P_star, B, K_i, Q + K_i.T @ R @ K_i)
    assert np.allclose(analysis.value_kernel(A_star, B, K_i, Q, R), P_star, rtol=1e-8)
    closed = A_star - B @ (theta[:, None] * res.K)
    F = P_star @ closed + closed.T @ P_star + res.decay_rate * P_star
    assert worst_value(0.5 * (F + F.T), res.sign_pattern) <= 1.0 + 1e-6, (S, P_star, theta)
    assert relative <= 1.0  # the same, from Lemma 1 without A (rounding aside)
    return res


def vertex_choices(n, rng, count):
    """Every sign matrix when there are at most ``count``, else ``count`` of them at random."""
    everything = list(sign_matrices(n, np.ones((n, n))))
    if len(everything) <= count:
        return everything
    picks = rng.choice(len(everything), count, replace=False)
    return [everything[k] for k in picks]


def run_cases(rng, sizes, per_plant, fractions, minimum, *, plant=random_plant, **options):
    """The construction over plants of ``sizes`` (made by ``plant``), ``per_plant`` vertices
    and box sizes ``fractions``; asserts that at least ``minimum`` updates are certified (the
    test must exercise certificates, not refusals)."""
    certified = total = 0
    for n, m in sizes:
        A, B, K_i = plant(rng, n, m)
        Q = np.diag(rng.uniform(0.5, 2.0, n))
        R = np.diag(rng.uniform(0.5, 2.0, m))
        for S in vertex_choices(n, rng, per_plant):
            for fraction in fractions:
                res = check_adversarially(A, B, K_i, Q, R, S, fraction, rng, **options)
                certified += bool(res.success)
                total += 1
    assert certified >= minimum, (certified, total)
    return certified


SIZES = ((1, 1), (2, 1), (2, 2), (3, 1), (3, 2))


@pytest.mark.parametrize("alpha_bound", ["paper", "tight"])
def test_general_mode_holds_at_the_worst_vertices(rng, alpha_bound):
    run_cases(rng, SIZES, 8, (0.05, 0.3), 60, mode="general", alpha_bound=alpha_bound)


@pytest.mark.parametrize("alpha_bound", ["paper", "tight"])
def test_frequent_mode_holds_at_the_worst_vertices_on_its_orthant(rng, alpha_bound):
    run_cases(rng, SIZES, 8, (0.05, 0.3), 50, mode="frequent", alpha_bound=alpha_bound)


def test_vertex_mode_holds_at_the_worst_vertices(rng):
    run_cases(rng, SIZES[:4], 4, (0.05, 0.3), 24, mode="vertex")


def test_entrywise_mode_holds_at_the_worst_vertices(rng):
    run_cases(rng, SIZES[:4], 4, (0.05, 0.3), 24, mode="entrywise")


def test_larger_plants_hold_at_the_vertices_a_local_search_finds(rng):
    for mode in ("general", "frequent", "entrywise"):
        run_cases(rng, ((4, 2),), 2, (0.1,), 1, mode=mode)


@pytest.mark.parametrize("mode", ["general", "frequent", "vertex", "entrywise"])
def test_saturated_updates_hold_at_every_box_and_sector_vertex(rng, mode):
    """Every input saturating (``Θ = 0`` is the open loop, so the plants are open-loop stable),
    then only the first of two."""
    run_cases(rng, ((2, 1), (3, 1)), 4, (0.05,), 5, mode=mode, saturation=(-1.0, 1.0),
              plant=stable_plant)
    run_cases(rng, ((2, 2), (3, 2)), 4, (0.05,), 4, mode=mode,
              saturation=np.array([True, False]))


@pytest.mark.parametrize("mode", ["general", "frequent", "vertex", "entrywise"])
def test_constrained_gains_hold_at_the_worst_vertices(rng, mode):
    """Elementwise bounds that bind: the new gain may move at most 5% of ``|K_i|`` from the
    current gain (which meets them, and which its own kernel certifies)."""
    certified = 0
    for n, m in ((2, 1), (3, 1), (3, 2)):
        A, B, K_i = random_plant(rng, n, m)
        Q, R = np.eye(n), np.eye(m)
        bounds = dict(lower=K_i - 0.05 * np.abs(K_i), upper=K_i + 0.05 * np.abs(K_i))
        free_moves = []
        for S in vertex_choices(n, rng, 3):
            res = check_adversarially(A, B, K_i, Q, R, S, 0.05, rng, mode=mode,
                                      gain_constraints=bounds)
            certified += bool(res.success)
            free = check_adversarially(A, B, K_i, Q, R, S, 0.05, rng, mode=mode)
            if free.success:
                free_moves.append(np.max(np.abs(free.K - K_i) / np.abs(K_i)))
        # the bounds bind: without them the gain moves further than they allow
        assert free_moves and max(free_moves) > 0.05
    assert certified >= 6


def test_a_backend_gain_across_a_constraint_is_refused(rng, monkeypatch):
    """Nothing a backend returns is trusted (errata E9): a gain 1 % across its elementwise
    bound, far more than the backend's tolerance, is not certified (the same problem solved
    honestly is)."""
    import dataclasses

    import robustlmi.solvers as solvers

    real = solvers.SOLVERS["clarabel"]

    def across(lmi, options):  # the backend's point, its first entry 1 % above its bound
        outcome = real(lmi, options)
        z = outcome.z.copy()
        upper = lmi.constraints.upper.ravel()[0]
        z[0] = upper + 0.01 * max(abs(upper), 1.0)
        return dataclasses.replace(outcome, z=z)

    refused = 0
    for n, m in ((2, 1), (3, 1)):
        A, B, K_i = random_plant(rng, n, m)
        Q, R = np.eye(n), np.eye(m)
        P = analysis.value_kernel(A, B, K_i, Q, R)
        P_hat, D = box_around_vertex(P, next(sign_matrices(n, np.ones((n, n)))), 0.05)
        bounds = dict(upper=K_i + 0.05 * np.abs(K_i))
        honest = robust_policy_update(B, K_i, P_hat, D, Q, R, gain_constraints=bounds,
                                      solver="clarabel")
        assert honest.success and honest.constraint_violation <= tolerance(honest.K)
        with monkeypatch.context() as patch:
            patch.setitem(solvers.SOLVERS, "clarabel", across)
            res = robust_policy_update(B, K_i, P_hat, D, Q, R, gain_constraints=bounds,
                                       solver="clarabel")
        assert not res.success and res.status == "verification_failed"
        assert np.array_equal(res.K, K_i)
        refused += 1
    assert refused == 2
