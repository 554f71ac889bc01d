"""Data collection: exact and ODE paths agree, noise is seeded, errors are typed."""

from __future__ import annotations

import control
import numpy as np
import pytest

from robustlmi import analysis
from robustlmi.exceptions import InputTypeError, InvalidInputError, ShapeError
from robustlmi.simulate import IRLData, PlantEnvironment, collect_irl_data

from .conftest import random_plant


def test_exact_and_ode_paths_agree(rng):
    A, B, K = random_plant(rng, 3, 2)
    Q, R = np.eye(3), np.eye(2)
    plant = control.ss(A, B, np.eye(3), np.zeros((3, 2)))
    x0 = rng.standard_normal(3)
    exact = collect_irl_data(plant, K, Q, R, T=0.2, n_intervals=5, x0=x0)
    ode = collect_irl_data(lambda t, x, u: A @ x + B @ u, K, Q, R, T=0.2, n_intervals=5, x0=x0,
                           B=B)
    assert np.allclose(exact.x_end, ode.x_end, rtol=1e-7, atol=1e-10)
    assert np.allclose(exact.cost, ode.cost, rtol=1e-7)
    assert np.allclose(exact.x_start[1:], exact.x_end[:-1])


def test_rows_satisfy_the_bellman_equation(rng):
    A, B, K = random_plant(rng, 2, 1)
    Q, R = np.diag([1.0, 3.0]), np.eye(1) * 0.5
    P = analysis.value_kernel(A, B, K, Q, R)
    data = collect_irl_data(control.ss(A, B, np.eye(2), 0), K, Q, R, T=0.3, n_intervals=6,
                            x0=[1.0, -2.0])
    lhs = np.einsum("ki,ij,kj->k", data.x_start, P, data.x_start) - np.einsum(
        "ki,ij,kj->k", data.x_end, P, data.x_end)
    assert np.allclose(lhs, data.cost, rtol=1e-10)


def test_noise_is_reproducible_and_measurement_noise_is_shared_between_rows(rng):
    A, B, K = random_plant(rng, 2, 1)
    plant = control.ss(A, B, np.eye(2), 0)
    kwargs = dict(T=0.1, n_intervals=4, x0=[1.0, 1.0], measurement_noise=0.1,
                  process_noise=0.05)
    a = collect_irl_data(plant, K, np.eye(2), np.eye(1), rng=7, **kwargs)
    b = collect_irl_data(plant, K, np.eye(2), np.eye(1), rng=7, **kwargs)
    c = collect_irl_data(plant, K, np.eye(2), np.eye(1), rng=8, **kwargs)
    assert np.array_equal(a.x_end, b.x_end) and not np.allclose(a.x_end, c.x_end)
    # the end of interval k is the same measurement as the start of interval k + 1
    assert np.array_equal(a.x_start[1:], a.x_end[:-1])


def test_saturation_is_recorded(plant2):
    A, B, K = plant2
    plant = control.ss(A, B, np.eye(2), 0)
    data = collect_irl_data(plant, K, np.eye(2), np.eye(1), T=0.1, n_intervals=30,
                            x0=[0.4, 0.0], input_bounds=(-1.0, 1.0))
    assert data.saturated[0]  # u = -K x = -1.2 at the start
    assert not data.saturated[-1]  # near the origin the limits are inactive
    raw = -data.x_start @ K.T
    assert np.all(data.saturated[np.abs(raw[:, 0]) > 1.0])


def test_sign_change_is_detected(plant2):
    A, B, K = plant2
    env = PlantEnvironment(control.ss(A, B, np.eye(2), 0), [1.0, 0.0])
    data = env.run(K, 40, 0.1, np.eye(2), np.eye(1))
    signs = np.sign(np.vstack([data.x_start, data.x_end[-1:]]))
    assert data.sign_changed.any()
    assert data.sign_changed[np.any(signs[1:] != signs[:-1], axis=1)].all()


def test_irl_data_select_and_concatenate(plant2):
    A, B, K = plant2
    data = collect_irl_data(control.ss(A, B, np.eye(2), 0), K, np.eye(2), np.eye(1), T=0.1,
                            n_intervals=3, x0=[[1.0, 0.0], [0.0, 1.0]])
    assert len(data) == 6
    both = IRLData.concatenate([data.select(data.t_start < 0.15), data.select(data.t_start > 0.15)])
    assert len(both) == 6


def test_errors(plant2):
    A, B, K = plant2
    plant = control.ss(A, B, np.eye(2), 0)
    with pytest.raises(InvalidInputError, match="B is required"):
        collect_irl_data(lambda t, x, u: x, K, np.eye(2), np.eye(1), T=0.1, n_intervals=2,
                         x0=[1.0, 0.0])
    with pytest.raises(InputTypeError, match="plant must be"):
        PlantEnvironment("plant", [1.0, 0.0])
    with pytest.raises(ShapeError, match="x0"):
        PlantEnvironment(plant, [1.0, 0.0, 0.0])
    with pytest.raises(InvalidInputError, match="T must be > 0"):
        collect_irl_data(plant, K, np.eye(2), np.eye(1), T=0.0, n_intervals=2, x0=[1.0, 0.0])
    with pytest.raises(InvalidInputError, match="measurement_noise must be non-negative"):
        PlantEnvironment(plant, [1.0, 0.0], measurement_noise=-1.0)
    with pytest.raises(InvalidInputError, match="continuous-time"):
        PlantEnvironment(control.ss(A, B, np.eye(2), 0, dt=0.1), [1.0, 0.0])


@pytest.mark.parametrize("n", [3, 13])
def test_exact_integrals_match_the_ode_integrals(rng, n):
    """Both exact branches (Kronecker operator for n <= 12, per-interval Van Loan above)
    against the ODE's extra states."""
    A, B, K = random_plant(rng, n, 2)
    Q, R = np.eye(n), np.eye(2)
    x0 = rng.standard_normal(n)
    exact = collect_irl_data(control.ss(A, B, np.eye(n), np.zeros((n, 2))), K, Q, R, T=0.1,
                             n_intervals=2, x0=x0)
    ode = collect_irl_data(lambda t, x, u: A @ x + B @ u, K, Q, R, T=0.1, n_intervals=2,
                           x0=x0, B=B)
    for name in ("xx_integral", "xu_integral", "uu_integral", "x_integral"):
        assert np.allclose(getattr(exact, name), getattr(ode, name), rtol=1e-6, atol=1e-9), name
