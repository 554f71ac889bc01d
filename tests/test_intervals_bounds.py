"""Definition 1, Lemmas 2-3, the orthant bound and the exact worst-case norm, checked on random
instances and on the vertices of the box (where the bounds are tight)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from robustlmi import bounds, intervals
from robustlmi.exceptions import InvalidInputError, ShapeError


def random_symmetric_box(rng, n):
    D = rng.uniform(0, 1, (n, n))
    D = D + D.T
    center = rng.standard_normal((n, n))
    center = center + center.T
    return center, D


def random_symmetric_in_box(rng, center, D):
    U = rng.uniform(-1, 1, D.shape)
    U = np.triu(U) + np.triu(U, 1).T
    return center + U * D


def symmetric_vertices(D):
    """All symmetric sign vertices of the box |dP| <= D (2^(n(n+1)/2) of them)."""
    n = D.shape[0]
    rows, cols = np.triu_indices(n)
    for signs in itertools.product((-1.0, 1.0), repeat=rows.size):
        V = np.zeros((n, n))
        V[rows, cols] = signs
        V = V + np.triu(V, 1).T
        yield V * D


def test_maximize_follows_definition_1_entrywise():
    lower = np.array([[1.0, -2.0], [-3.0, 4.0]])
    upper = np.array([[2.0, 5.0], [6.0, 7.0]])
    # x1 x2 < 0: off-diagonals take the lower end, diagonals the upper end
    C = intervals.maximize(lower, upper, np.array([1.0, -1.0]))
    assert C.tolist() == [[2.0, -2.0], [-3.0, 7.0]]
    # x1 x2 >= 0 (zero counts as >= 0): every entry takes the upper end
    C = intervals.maximize(lower, upper, np.array([0.0, -1.0]))
    assert C.tolist() == upper.tolist()


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_lemma3_bound_holds_on_random_and_vertex_matrices(rng, n):
    for _ in range(200):
        center, D = random_symmetric_box(rng, n)
        lower, upper = center - D, center + D
        x = rng.standard_normal(n)
        C = intervals.maximize(lower, upper, x)
        M = random_symmetric_in_box(rng, center, D)
        assert x @ M @ x <= x @ C @ x + 1e-12
        # C itself lies in the box, so the bound is attained: it is the vertex maximiser
        assert intervals.IntervalMatrix(lower, upper).contains(C)


def test_lemma3_bound_on_whole_orthant(rng):
    n = 3
    center, D = random_symmetric_box(rng, n)
    x = np.array([0.0, -1.0, 2.0])
    C = bounds.lemma3_bound(center - D, center + D, x)
    s = intervals.sign_pattern(x)
    for _ in range(500):
        z = s * np.abs(rng.standard_normal(n))
        for M in (random_symmetric_in_box(rng, center, D), center + D, center - D):
            assert z @ M @ z <= z @ C @ z + 1e-12


@pytest.mark.parametrize("n", [2, 3])
def test_orthant_product_bound_on_every_vertex(rng, n):
    D = rng.uniform(0, 1, (n, n))
    D = D + D.T
    for _ in range(20):
        x = rng.standard_normal(n)
        C, CCt = bounds.orthant_product_bound(D, x)
        s = intervals.sign_pattern(x)
        z = s * np.abs(rng.standard_normal(n))
        # |(C^T z)_j| = sum_i D_ij |z_i|  (errata E10)
        assert np.allclose(np.abs(C.T @ z), D @ np.abs(z))
        for dP in symmetric_vertices(D):
            assert z @ dP @ dP.T @ z <= z @ CCt @ z + 1e-12


@pytest.mark.parametrize("n", [2, 3])
def test_orthant_product_bound_is_attained_by_C(rng, n):
    """The bound is tight: C is itself a (symmetric) vertex of the box |dP| <= D, and for
    every z in the orthant of x the maximum of z^T dP dP^T z over all vertices of the box
    (by enumeration; the function is convex in dP, so this is its maximum over the box)
    equals z^T C C^T z."""
    for _ in range(10):
        D = rng.uniform(0, 1, (n, n))
        D = D + D.T
        x = rng.standard_normal(n)
        C, CCt = bounds.orthant_product_bound(D, x)
        vertices = list(symmetric_vertices(D))
        assert any(np.array_equal(C, V) for V in vertices)  # C lies in the box, at a corner
        assert np.allclose(CCt, C @ C.T)
        s = intervals.sign_pattern(x)
        for z in np.vstack([x, s * np.abs(rng.standard_normal((20, n)))]):
            brute = max(float(np.sum((V.T @ z) ** 2)) for V in vertices)
            assert np.isclose(z @ CCt @ z, brute, rtol=1e-12, atol=0)


@pytest.mark.parametrize("gamma", [0.1, 1.0, 7.5])
def test_young_bound_is_psd_gap(rng, gamma):
    for _ in range(50):
        E = rng.standard_normal((4, 2))
        F = rng.standard_normal((4, 2))
        gap = bounds.young_bound(E, F, gamma) - (E @ F.T + F @ E.T)
        assert np.linalg.eigvalsh(gap)[0] >= -1e-10
        assert np.allclose(gap, bounds.young_gap(E, F, gamma))


def test_young_bound_is_tight_when_factors_align(rng):
    E = rng.standard_normal((3, 2))
    gamma = 2.0
    F = gamma * E  # sqrt(g) E - F / sqrt(g) = 0
    assert np.allclose(bounds.young_bound(E, F, gamma), E @ F.T + F @ E.T)


@pytest.mark.parametrize("n", [2, 3])
def test_worst_case_norm_is_exact_against_vertex_enumeration(rng, n):
    for _ in range(10):
        D = rng.uniform(0, 1, (n, n))
        D = D + D.T
        # ||.||_2 is convex, so its maximum over the box is at a vertex
        brute = max(np.linalg.norm(V, 2) for V in symmetric_vertices(D))
        assert np.isclose(intervals.worst_case_norm(D), brute, rtol=1e-12)


def test_worst_case_norm_bounds_random_members(rng):
    D = rng.uniform(0, 1, (6, 6))
    D = D + D.T
    beta = intervals.worst_case_norm(D)
    for _ in range(200):
        dP = random_symmetric_in_box(rng, np.zeros((6, 6)), D)
        assert np.linalg.norm(dP, 2) <= beta + 1e-12


@pytest.mark.parametrize("n", [1, 2, 4, 6])
def test_symmetric_product_radius_matches_generic_image_and_is_attained(rng, n):
    D = rng.uniform(0, 1, (n, n))
    D = D + D.T
    G = rng.standard_normal((n, n))
    closed = intervals.symmetric_product_radius(D, G)
    center, generic = intervals.linear_image_bounds(lambda M: M @ G + G.T @ M, np.zeros((n, n)), D)
    assert np.allclose(center, 0)
    assert np.allclose(closed, generic)
    for _ in range(200):
        dP = random_symmetric_in_box(rng, np.zeros((n, n)), D)
        assert np.all(np.abs(dP @ G + G.T @ dP) <= closed + 1e-12)
    # attained: for entry (a, b) the vertex with signs of the coefficients reaches the bound
    a, b = 0, n - 1
    vertex = np.zeros((n, n))
    for i in range(n):
        for j in range(i, n):
            unit = np.zeros((n, n))
            unit[i, j] = unit[j, i] = 1.0
            coefficient = (unit @ G + G.T @ unit)[a, b]
            vertex[i, j] = vertex[j, i] = np.sign(coefficient) * D[i, j]
    assert np.isclose((vertex @ G + G.T @ vertex)[a, b], closed[a, b])


def test_interval_errors_name_the_argument():
    with pytest.raises(InvalidInputError, match="lower must be <= upper"):
        intervals.IntervalMatrix(np.ones((2, 2)), np.zeros((2, 2)))
    with pytest.raises(ShapeError, match="x must have shape"):
        intervals.maximize(np.zeros((2, 2)), np.ones((2, 2)), np.ones(3))
    with pytest.raises(InvalidInputError, match="D must be elementwise non-negative"):
        intervals.worst_case_norm(-np.eye(2))
    with pytest.raises(InvalidInputError, match="D must be symmetric"):
        intervals.worst_case_norm(np.array([[1.0, 0.5], [0.0, 1.0]]))
    with pytest.raises(InvalidInputError, match="non-finite|NaN"):
        intervals.maximize(np.zeros((2, 2)), np.ones((2, 2)), np.array([np.nan, 1.0]))


@pytest.mark.parametrize("n", [1, 2, 3])
def test_box_min_eigenvalue_matches_enumeration_of_every_vertex(rng, n):
    """Rohn's 2^(n-1) sign vertices give the same minimum as all 2^(n(n+1)/2) vertices (the
    minimum of the concave λ_min over the box polytope is attained at one of them)."""
    rows, cols = np.triu_indices(n)
    for _ in range(60):
        M = rng.standard_normal((n, n))
        P_hat = M @ M.T + 0.05 * np.eye(n)
        D = np.abs(rng.standard_normal((n, n)))
        D = 0.4 * (D + D.T) * rng.uniform(0.1, 2.0)
        brute = np.inf
        for signs in itertools.product((-1.0, 1.0), repeat=rows.size):
            delta = np.zeros((n, n))
            delta[rows, cols] = signs
            delta = delta + np.triu(delta, 1).T
            brute = min(brute, np.linalg.eigvalsh(P_hat + delta * D)[0])
        assert intervals.box_min_eigenvalue(P_hat, D) == pytest.approx(brute, abs=1e-10)


def test_box_min_eigenvalue_is_sharper_than_the_norm_bound_and_falls_back_above_the_limit():
    P_hat = np.array([[0.3, -0.43], [-0.43, 488.0]])
    D = np.array([[0.19, 0.027], [0.027, 1.1]])
    quick = np.linalg.eigvalsh(P_hat)[0] - intervals.worst_case_norm(D)
    exact = intervals.box_min_eigenvalue(P_hat, D)
    assert quick < 0 < exact
    # every sampled member of the box is positive definite, and the exact value is attained
    rng = np.random.default_rng(0)
    for _ in range(200):
        U = rng.uniform(-1, 1, (2, 2))
        assert np.linalg.eigvalsh(P_hat + (np.triu(U) + np.triu(U, 1).T) * D)[0] >= exact - 1e-12
    assert intervals.box_min_eigenvalue(P_hat, D, max_states=1) == pytest.approx(quick)
    with pytest.raises(InvalidInputError, match="non-negative"):
        intervals.box_min_eigenvalue(P_hat, -D)
    with pytest.raises(ShapeError):
        intervals.box_min_eigenvalue(P_hat, np.ones((3, 3)))
