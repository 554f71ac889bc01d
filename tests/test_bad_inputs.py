"""Bad input at every public boundary: a typed error naming the argument, before any work.

Each case of :data:`CASES` calls one public function with one bad argument and must raise
exactly the listed class (a ``ValueError`` or ``TypeError`` subclass of
:mod:`robustlmi.exceptions`) with a message that names the argument; a case that returns
instead fails (``pytest.raises``), so none returns silently. The learning cases drive
:class:`_NoWorkEnvironment`, whose ``run`` fails the test if it is ever called: the check
must come before the first interval is simulated.

The table of the cases, their classes and messages is printed by::

    python -m tests.test_bad_inputs

Then the bounded simulation: a destabilising gain on a known plant (``A - B K`` has the
eigenvalue ``(1 + sqrt(17)) / 2 > 0`` by construction) is stopped at the state-norm bound, at
the time the closed form says; and the data cap refuses, before allocating, exactly one
interval more than the limit allows.
"""

from __future__ import annotations

import contextlib
import io
import re
from collections.abc import Callable
from dataclasses import dataclass

import control
import numpy as np
import pytest
from scipy import linalg

from robustlmi import (
    analysis,
    direct_policy_update,
    fit_value_function,
    identify_state_matrix,
    optimal_policy_update,
    robust_policy_update,
)
from robustlmi.critic import regress_value_kernel
from robustlmi.exceptions import (
    InputTypeError,
    InsufficientDataError,
    InvalidInputError,
    NonFiniteError,
    ShapeError,
    SimulationError,
)
from robustlmi.learning import learn
from robustlmi.measurements import irl_data_from_samples
from robustlmi.offpolicy import fit_value_function_offpolicy
from robustlmi.options import CriticOptions, DataOptions, UpdateOptions
from robustlmi.probing import PRBS, SumOfSinusoids, probing_bound
from robustlmi.simulate import PlantEnvironment, collect_irl_data, irl_data_bytes

# The plant of the paper's first example (open-loop unstable) and a stabilising gain.
A = np.array([[0.0, 1.0], [1.0, -1.0]])
B = np.array([[0.0], [1.0]])
K0 = np.array([[3.0, 2.0]])
Q, R = np.eye(2), np.eye(1)
P = analysis.value_kernel(A, B, K0, Q, R)
D = 0.01 * np.abs(P)
PLANT = control.ss(A, B, np.eye(2), 0)
#: ``A - B K_BAD = [[0, 1], [4, 1]]``: eigenvalues ``(1 ± sqrt(17)) / 2``, one positive.
K_BAD = -K0


class _NoWorkEnvironment:
    """An environment whose ``run`` fails the test: any check must come before it."""

    B = B
    true_A = None

    def state(self):
        return np.array([1.0, 0.0])

    def time(self):
        return 0.0

    def run(self, K, n_intervals, T, Q, R):  # pragma: no cover - reaching it is the failure
        raise AssertionError("learn simulated before checking its arguments")


def _learn(**changes):
    """``learn`` on the no-work environment, with one argument changed."""
    arguments = dict(env=_NoWorkEnvironment(), K0=K0, Q=Q, R=R, n_iterations=2,
                     n_intervals=8, T=0.2)
    arguments.update(changes)
    return learn(**arguments)


def _update(**changes):
    arguments = dict(plant=B, K=K0, P_hat=P, D=D, Q=Q, R=R)
    arguments.update(changes)
    return robust_policy_update(**arguments)


def _data():
    return collect_irl_data(PLANT, K0, Q, R, T=0.2, n_intervals=6, x0=[[1.0, 0.0], [0.0, 1.0]])


def _env(**changes):
    arguments = dict(plant=PLANT, x0=[1.0, 0.0])
    arguments.update(changes)
    return PlantEnvironment(**arguments)


def _samples(**changes):
    t = np.arange(0.0, 1.0001, 0.01)
    x = np.c_[np.exp(-t), 0.5 * np.exp(-t)]
    arguments = dict(t=t, x=x, u=-x[:, :1], Q=Q, R=R, T=0.2)
    arguments.update(changes)
    return irl_data_from_samples(**arguments)


@dataclass(frozen=True)
class Case:
    """One bad input: the call, the exact exception class and a pattern the message holds."""

    name: str
    call: Callable[[], object]
    error: type
    names: str  # regular expression: the argument named in the message
    audit: bool = False  # listed by the audit


_X = np.array([[1.0, 0.0], [0.5, 0.2], [0.1, 0.3], [0.0, 1.0]])

CASES = [
    # ---- the audit's cases
    Case("learn: T = 0", lambda: _learn(T=0), InvalidInputError, r"\bT\b", True),
    Case("learn: T = -1", lambda: _learn(T=-1.0), InvalidInputError, r"\bT\b", True),
    Case("learn: confidence = 1.5",
         lambda: _learn(critic_options=CriticOptions(confidence=1.5)), InvalidInputError,
         "confidence", True),
    Case("learn: gain_bound = -1",
         lambda: _learn(update_options=UpdateOptions(gain_bound=-1)), InvalidInputError,
         "gain_bound", True),
    Case("learn: misspelt solver",
         lambda: _learn(update_options=UpdateOptions(solver="clarabl")), InvalidInputError,
         "solver", True),
    Case('learn: confidence = "0.95" (a string)',
         lambda: _learn(critic_options=CriticOptions(confidence="0.95")), InputTypeError,
         "confidence", True),
    Case("robust_policy_update: B = 0", lambda: _update(plant=np.zeros((2, 1))),
         InvalidInputError, r"plant.*B = 0", True),
    Case("fit_value_function: complex states",
         lambda: fit_value_function(_X * (1 + 1j), 0.5 * _X, np.ones(4)), InputTypeError,
         "x_start", True),
    Case("PlantEnvironment: complex x0", lambda: _env(x0=np.array([1.0 + 1j, 0.0])),
         InputTypeError, "x0", True),
    Case("robust_policy_update: complex K", lambda: _update(K=K0 + 1j), InputTypeError,
         r"\bK\b", True),
    Case("robust_policy_update: P_hat * 1e200", lambda: _update(P_hat=P * 1e200, D=D * 1e200),
         InvalidInputError, "P_hat", True),
    Case('PlantEnvironment: rng = "seed"', lambda: _env(rng="seed"), InputTypeError, "rng",
         True),
    Case("PlantEnvironment: callable plant of the wrong size",
         lambda: _env(plant=lambda t, x, u: np.zeros(3), B=B), ShapeError, "plant", True),
    Case('learn: env = "env"', lambda: _learn(env="env"), InputTypeError, "env", True),
    # ---- learn
    Case('learn: n_iterations = "3"', lambda: _learn(n_iterations="3"), InputTypeError,
         "n_iterations"),
    Case("learn: n_intervals = 2.5", lambda: _learn(n_intervals=2.5), InputTypeError,
         "n_intervals"),
    Case("learn: n_intervals = 0", lambda: _learn(n_intervals=0), InvalidInputError,
         "n_intervals"),
    Case("learn: one trajectory of 3 intervals for 3 unknowns", lambda: _learn(n_intervals=3),
         InsufficientDataError, "n_intervals"),
    Case("learn: callback = 5", lambda: _learn(callback=5), InputTypeError, "callback"),
    Case('learn: resume = "history"', lambda: _learn(resume="history"), InputTypeError,
         "resume"),
    Case("learn: K0 of the wrong shape", lambda: _learn(K0=np.ones((2, 2))), ShapeError, "K0"),
    Case("learn: R not positive definite", lambda: _learn(R=np.zeros((1, 1))),
         InvalidInputError, r"\bR\b"),
    # ---- the updates
    Case("robust_policy_update: gain_bound = 1e200", lambda: _update(gain_bound=1e200),
         InvalidInputError, "gain_bound"),
    Case('robust_policy_update: gain_bound = "1"', lambda: _update(gain_bound="1"),
         InputTypeError, "gain_bound"),
    Case("robust_policy_update: misspelt mode", lambda: _update(mode="frequnt"),
         InvalidInputError, "mode"),
    Case("robust_policy_update: solver_options a list", lambda: _update(solver_options=[1]),
         InputTypeError, "solver_options"),
    Case("robust_policy_update: negative D", lambda: _update(D=-D), InvalidInputError,
         r"\bD\b"),
    Case("robust_policy_update: P_hat of strings", lambda: _update(P_hat=P.astype(str)),
         InputTypeError, "P_hat"),
    Case("robust_policy_update: NaN in P_hat", lambda: _update(P_hat=np.full((2, 2), np.nan)),
         NonFiniteError, "P_hat"),
    Case("optimal_policy_update: a zero column of B",
         lambda: optimal_policy_update(np.c_[B, np.zeros(2)], P, np.eye(2)),
         InvalidInputError, r"plant.*column"),
    Case('direct_policy_update: data = "data"',
         lambda: direct_policy_update(B, "data", Q, R), InputTypeError, "data"),
    Case('direct_policy_update: confidence = "0.9"',
         lambda: direct_policy_update(B, _data(), Q, R, confidence="0.9"), InputTypeError,
         "confidence"),
    Case("direct_policy_update: gain_bound = -1",
         lambda: direct_policy_update(B, _data(), Q, R, gain_bound=-1.0), InvalidInputError,
         "gain_bound"),
    # ---- the critics and the identification
    Case('fit_value_function: confidence = "0.95"',
         lambda: fit_value_function(_X, 0.5 * _X, np.ones(4), confidence="0.95"),
         InputTypeError, "confidence"),
    Case("fit_value_function: joint = 1",
         lambda: fit_value_function(_X, 0.5 * _X, np.ones(4), joint=1), InputTypeError,
         "joint"),
    Case("fit_value_function: random_state = -1",
         lambda: fit_value_function(_X, 0.5 * _X, np.ones(4), random_state=-1),
         InvalidInputError, "random_state"),
    Case("fit_value_function: misspelt estimator",
         lambda: fit_value_function(_X, 0.5 * _X, np.ones(4), estimator="ivv"),
         InvalidInputError, "estimator"),
    Case("fit_value_function_offpolicy: holdout = 0.7",
         lambda: fit_value_function_offpolicy(_X, 0.5 * _X, np.zeros((4, 2, 2)),
                                              np.zeros((4, 2, 1)), K0, Q, R, B, holdout=0.7),
         InvalidInputError, "holdout"),
    Case("regress_value_kernel: X with the wrong number of columns",
         lambda: regress_value_kernel(np.ones((5, 2)), np.ones(5), 2), ShapeError, r"\bX\b"),
    Case("identify_state_matrix: confidence = 1",
         lambda: identify_state_matrix(_data(), B, confidence=1.0), InvalidInputError,
         "confidence"),
    Case("identify_state_matrix: block_length = 0",
         lambda: identify_state_matrix(_data(), B, block_length=0), InvalidInputError,
         "block_length"),
    # ---- simulation
    Case("PlantEnvironment: substeps = 2.5", lambda: _env(substeps=2.5), InputTypeError,
         "substeps"),
    Case("PlantEnvironment: input_bounds of three", lambda: _env(input_bounds=(1, 2, 3)),
         InputTypeError, "input_bounds"),
    Case("PlantEnvironment: rng = -1", lambda: _env(rng=-1), InvalidInputError, "rng"),
    Case("PlantEnvironment: max_state_norm = 0", lambda: _env(max_state_norm=0.0),
         InvalidInputError, "max_state_norm"),
    Case('PlantEnvironment: rtol = "1e-9"', lambda: _env(rtol="1e-9"), InputTypeError,
         "rtol"),
    Case("PlantEnvironment: a TransferFunction plant",
         lambda: _env(plant=control.tf([1.0], [1.0, 1.0])), InputTypeError, "plant"),
    Case("PlantEnvironment.run: 10^12 intervals",
         lambda: _env().run(K0, 10**12, 0.1, Q, R), InvalidInputError, "n_intervals"),
    Case('collect_irl_data: x0 of strings',
         lambda: collect_irl_data(PLANT, K0, Q, R, T=0.1, n_intervals=5, x0=["1", "0"]),
         InputTypeError, "x0"),
    Case("irl_data_from_samples: misspelt rule", lambda: _samples(rule="simpsons"),
         InvalidInputError, "rule"),
    Case('irl_data_from_samples: policy_tol = "x"', lambda: _samples(policy_tol="x"),
         InputTypeError, "policy_tol"),
    # ---- probing signals and option objects
    Case("SumOfSinusoids: seed = -1", lambda: SumOfSinusoids(0.5, [1.0], seed=-1),
         InvalidInputError, "seed"),
    Case('PRBS: seed = "a"', lambda: PRBS(0.5, hold=1.0, seed="a"), InputTypeError, "seed"),
    Case('probing_bound: bound = "1"', lambda: probing_bound(PRBS(0.5), "1"), InputTypeError,
         "probing_bound"),
    Case('CriticOptions: quantile = "student"', lambda: CriticOptions(quantile="student"),
         InvalidInputError, "quantile"),
    Case("DataOptions: max_buffer = 2.5", lambda: DataOptions(max_buffer=2.5), InputTypeError,
         "max_buffer"),
    Case("UpdateOptions: solver = 3", lambda: UpdateOptions(solver=3), InputTypeError,
         "solver"),
]

#: Command-line cases of ``robustlmi-glucose``: arguments, and the flag the error names.
CLI_CASES = [
    (["--gain-bound", "-1"], "gain_bound", True),
    (["--seed", "-1"], "--seed", True),
    (["--json", "/nonexistent-directory/metrics.json"], "--json", True),
    (["--T", "1e9"], "--T", True),
    (["--hours", "1e6"], "--max-samples", False),
    (["--outcome-hours", "1e7"], "--outcome-hours", False),
    (["--plot", "/"], "--plot", False),
    (["--max-samples", "0"], "--max-samples", False),
]


def _raised(case: Case) -> BaseException:
    with pytest.raises(case.error) as info:
        case.call()
    return info.value


@pytest.mark.parametrize("case", CASES, ids=[case.name for case in CASES])
def test_bad_input_raises_a_typed_error_naming_the_argument(case):
    error = _raised(case)  # a return instead of the error fails here
    assert type(error) is case.error, f"{type(error).__name__}: {error}"
    assert isinstance(error, (ValueError, TypeError))
    assert re.search(case.names, str(error)), str(error)


def test_the_table_covers_the_audit_and_twenty_more():
    audit = [case for case in CASES if case.audit]
    assert len(audit) == 14 and len(CASES) - len(audit) >= 20
    assert len({case.name for case in CASES}) == len(CASES)


def _cli(argv):
    from robustlmi.apps.glucose_cli import main

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()) as out:
        status = main(argv)
    return status, out.getvalue(), err.getvalue()


@pytest.mark.parametrize("argv, flag, audit", CLI_CASES, ids=[" ".join(c[0]) for c in CLI_CASES])
def test_glucose_cli_refuses_bad_values_before_the_run(argv, flag, audit):
    status, out, err = _cli(argv)
    assert status == 2
    assert flag in err.splitlines()[-1], err
    assert "scenario" not in out  # nothing was simulated: the run prints its scenario first


# --------------------------------------------------------------------------- bounded runs
def _norm_at(t, x0):
    """``||e^{(A - B K_BAD) t} x0||_2``, the closed form of the unstable loop."""
    return float(np.linalg.norm(linalg.expm((A - B @ K_BAD) * t) @ x0))


def test_a_destabilising_gain_stops_at_the_first_substep_beyond_the_bound():
    """Exact path: the norm is checked at every sub-step ``T / substeps``; the run stops at the
    first one where the closed form exceeds the bound, and returns no data."""
    x0, T, bound, substeps = np.array([1.0, 0.0]), 200.0, 1e6, 10
    env = PlantEnvironment(PLANT, x0, substeps=substeps, max_state_norm=bound)
    with pytest.raises(SimulationError, match="max_state_norm") as info:
        env.run(K_BAD, 5, T, Q, R)
    grid = (np.arange(substeps) + 1) * T / substeps
    first = grid[next(k for k, t in enumerate(grid) if _norm_at(t, x0) > bound)]
    assert info.value.diverged and info.value.time == pytest.approx(first)
    assert info.value.state_norm > bound


def test_the_ode_path_stops_where_the_norm_reaches_the_bound():
    """ODE path (input limits that never bind force it): a terminal event stops the solver
    where ``||x||`` reaches the bound; the closed form agrees on the norm at that time."""
    x0, bound = np.array([1.0, 0.0]), 1e6
    env = PlantEnvironment(PLANT, x0, input_bounds=(-np.inf, np.inf), max_state_norm=bound)
    with pytest.raises(SimulationError) as info:
        env.run(K_BAD, 5, 200.0, Q, R)
    assert info.value.state_norm == pytest.approx(bound, rel=1e-6)
    assert _norm_at(info.value.time, x0) == pytest.approx(bound, rel=1e-5)


def test_without_a_bound_an_overflow_is_still_an_error_not_data():
    env = PlantEnvironment(PLANT, [1.0, 0.0], max_state_norm=np.inf)
    with pytest.raises(SimulationError) as info:
        env.run(K_BAD, 5, 200.0, Q, R)
    assert info.value.state_norm == np.inf


def test_learn_records_the_divergence_in_its_history():
    env = PlantEnvironment(PLANT, [1.0, 0.0], max_state_norm=1e6)
    history = learn(env, K_BAD, Q, R, n_iterations=3, n_intervals=8, T=200.0)
    assert history.diverged and not history.records
    assert history.diverged_norm > 1e6 and 0 < history.diverged_at <= 200.0
    assert "max_state_norm" in history.error
    assert history.to_dict()["diverged_at"] == history.diverged_at


def test_a_stabilising_gain_is_not_stopped():
    """``A - B K0`` has eigenvalues -1 and -2: its trajectory from ``x0`` stays below the bound
    (checked on the closed form), so the run is not stopped."""
    x0, bound = np.array([1.0, 0.0]), 10.0
    w, V = np.linalg.eig(A - B @ K0)  # distinct eigenvalues: x(t) = V e^{w t} V^-1 x0
    grid = np.linspace(0.0, 20.0, 2001)
    path = (np.exp(np.outer(grid, w)) * np.linalg.solve(V, x0)) @ V.T
    peak = float(np.abs(np.linalg.norm(path, axis=1)).max())
    assert peak < bound / 2
    data = collect_irl_data(PLANT, K0, Q, R, T=200.0, n_intervals=3, x0=x0,
                            max_state_norm=bound)
    assert len(data) == 3 and np.all(np.isfinite(data.cost))


def test_the_data_cap_refuses_one_interval_more_than_the_limit_before_simulating():
    limit = 5 * irl_data_bytes(2, 1)
    env = PlantEnvironment(PLANT, [1.0, 0.0], max_data_bytes=limit)
    assert len(env.run(K0, 5, 0.1, Q, R)) == 5
    before = env.time()
    with pytest.raises(InvalidInputError, match=r"n_intervals = 6 .*max_data_bytes"):
        env.run(K0, 6, 0.1, Q, R)
    assert env.time() == before  # refused before the first interval


def test_collect_irl_data_counts_every_initial_state_against_the_cap():
    limit = 5 * irl_data_bytes(2, 1)
    with pytest.raises(InvalidInputError, match="n_intervals"):
        collect_irl_data(PLANT, K0, Q, R, T=0.1, n_intervals=2, x0=np.eye(2)[[0, 1, 0]],
                         max_data_bytes=limit)
    assert len(collect_irl_data(PLANT, K0, Q, R, T=0.1, n_intervals=2, x0=np.eye(2)[[0, 1]],
                                max_data_bytes=limit)) == 4


def test_irl_data_bytes_is_the_size_of_a_row():
    data = collect_irl_data(PLANT, K0, Q, R, T=0.1, n_intervals=7, x0=[1.0, 0.0])
    arrays = [getattr(data, name) for name in ("x_start", "x_end", "cost", "t_start",
                                               "saturated", "sign_changed", "u_applied",
                                               "xx_integral", "xu_integral", "uu_integral",
                                               "x_integral", "probed")]
    assert sum(a.nbytes for a in arrays) == 7 * irl_data_bytes(2, 1)


# --------------------------------------------------------------------------- the table
def table() -> str:
    """The bad-input table: case, exception class, message (from running every case)."""
    rows = ["| case | audit | exception | message |", "|---|---|---|---|"]
    for case in CASES:
        try:
            case.call()
        except Exception as error:  # noqa: BLE001 - the table reports whatever is raised
            kind, message = type(error).__name__, str(error)
        else:
            kind, message = "RETURNED", ""
        rows.append(f"| {case.name} | {'yes' if case.audit else ''} | {kind} | "
                    f"{message.replace('|', '/')} |")
    for argv, _, audit in CLI_CASES:
        status, _, err = _cli(argv)
        rows.append(f"| robustlmi-glucose {' '.join(argv)} | {'yes' if audit else ''} | "
                    f"exit {status} | {err.strip().splitlines()[-1]} |")
    return "\n".join(rows)


if __name__ == "__main__":  # pragma: no cover
    print(table())
