"""Shared fixtures: random plants with known truth, for checking the learner against it; and
the hypothesis profiles.

Two hypothesis profiles are registered. ``ci`` (the default) is derandomised: every run draws
the same examples, so the property tests are deterministic and their runtime is bounded.
``thorough`` (``HYPOTHESIS_PROFILE=thorough``) draws new random examples on every run, ten
times as many: the nightly-style exploration, which prints the blob that replays a failure.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import HealthCheck, settings
from scipy import linalg

_HEALTH = [HealthCheck.too_slow, HealthCheck.data_too_large]
settings.register_profile("ci", derandomize=True, max_examples=30, deadline=None,
                          print_blob=True, database=None, suppress_health_check=_HEALTH)
settings.register_profile("thorough", derandomize=False, max_examples=300, deadline=None,
                          print_blob=True, database=None, suppress_health_check=_HEALTH)
#: The profile in force: ``HYPOTHESIS_PROFILE`` names it (default ``ci``).
HYPOTHESIS_PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "ci")
settings.load_profile(HYPOTHESIS_PROFILE)


def random_plant(rng: np.random.Generator, n: int, m: int, *, unstable: bool = True):
    """A random ``(A, B)`` and a stabilising gain ``K`` (an LQR gain for random weights)."""
    while True:
        A = rng.standard_normal((n, n))
        if unstable and np.max(np.linalg.eigvals(A).real) <= 0.05:
            A = A + (0.2 - np.max(np.linalg.eigvals(A).real)) * np.eye(n)
        B = rng.standard_normal((n, m))
        controllability = np.hstack([np.linalg.matrix_power(A, k) @ B for k in range(n)])
        if np.linalg.matrix_rank(controllability) == n:
            break
    Qw = np.diag(rng.uniform(0.5, 2.0, n))
    Rw = np.diag(rng.uniform(0.5, 2.0, m))
    X = linalg.solve_continuous_are(A, B, Qw, Rw)
    K = np.linalg.solve(Rw, B.T @ X)
    # move away from the optimum so that an update has something to improve
    K = K * rng.uniform(0.9, 1.3)
    assert np.max(np.linalg.eigvals(A - B @ K).real) < 0
    return A, B, K


@pytest.fixture
def rng():
    return np.random.default_rng(20261213)


@pytest.fixture
def plant2():
    """A 2-state plant, unstable in open loop, with a stabilising gain."""
    A = np.array([[0.0, 1.0], [1.0, -1.0]])
    B = np.array([[0.0], [1.0]])
    K = np.array([[3.0, 2.0]])
    return A, B, K
