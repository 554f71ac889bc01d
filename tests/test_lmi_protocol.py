"""The LMI problem classes implement :class:`robustlmi.lmi.UpdateLMI`, and the backends and the
verification read nothing of a problem that the protocol (or, for the PICOS and structured
backends, :data:`robustlmi.lmi.POLICY_LMI_DATA`) does not name."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from robustlmi.lmi import (
    POLICY_LMI_DATA,
    EntrywiseLMI,
    GainConstraints,
    MatrixCubeLMI,
    PolicyLMI,
    UpdateLMI,
    VertexLMI,
)

ROOT = Path(__file__).resolve().parents[1] / "robustlmi"
PROTOCOL = set(UpdateLMI.__annotations__) | {
    name for name in vars(UpdateLMI) if not name.startswith("_")}


def _problem_attributes(path: Path) -> set[str]:
    """Attributes read from a variable called ``lmi`` (or an attribute ``.lmi``) in ``path``."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Attribute):
            owner = node.value
            if (isinstance(owner, ast.Name) and owner.id == "lmi") or (
                    isinstance(owner, ast.Attribute) and owner.attr == "lmi"):
                found.add(node.attr)
    return found


@pytest.fixture
def data():
    B = np.array([[0.0], [1.0]])
    K = np.array([[3.0, 2.0]])
    P = np.array([[4.8333, 2.5], [2.5, 1.6667]])
    return B, K, P, 0.001 * np.abs(P), np.eye(2), np.eye(1)


@pytest.mark.parametrize("mode", ["general", "frequent"])
def test_policy_lmi_implements_the_protocol_and_the_theorem_data(data, mode):
    problem = PolicyLMI(*data, mode=mode, gain_bound=8.0, x=np.array([1.0, -1.0]))
    assert isinstance(problem, UpdateLMI)
    for name in POLICY_LMI_DATA:
        getattr(problem, name)


def test_vertex_lmi_implements_the_protocol(data):
    problem = VertexLMI(*data, gain_bound=8.0, constraints=GainConstraints(upper=np.ones((1, 2))))
    assert isinstance(problem, UpdateLMI)


@pytest.mark.parametrize("cls", [EntrywiseLMI, MatrixCubeLMI])
def test_entrywise_lmis_implement_the_protocol(data, cls):
    problem = cls(*data, gain_bound=8.0, constraints=GainConstraints(upper=np.ones((1, 2))))
    assert isinstance(problem, UpdateLMI)
    A, b, cones = problem.conic_form()
    assert A.shape == (b.size, problem.n_variables)
    sizes = {"psd": lambda d: d * (d + 1) // 2, "nonneg": lambda d: d, "soc": lambda d: d}
    assert sum(sizes[kind](size) for kind, size in cones) == b.size


@pytest.mark.parametrize("module, allowed", [
    # EntrywiseLMI and MatrixCubeLMI only: their cones are assembled sparse by the problem
    ("solvers/clarabel_backend.py", {"conic_form"}),
    ("solvers/__init__.py", set()),
    # VertexLMI only, read in vertex mode; EntrywiseLMI only, when its SDP fails
    ("update.py", {"open_loop_rate", "lift"}),
    ("solvers/picos_backend.py", set(POLICY_LMI_DATA)),
    ("solvers/structured.py", set(POLICY_LMI_DATA)),
])
def test_backends_read_only_what_the_protocol_names(module, allowed):
    used = _problem_attributes(ROOT / module)
    assert used, module
    assert used <= PROTOCOL | allowed, sorted(used - PROTOCOL - allowed)


def test_public_names_are_documented_under_robustlmi_lmi():
    import robustlmi.lmi as lmi

    for name in lmi.__all__:
        obj = getattr(lmi, name)
        if callable(obj):
            assert obj.__module__ == "robustlmi.lmi", name
