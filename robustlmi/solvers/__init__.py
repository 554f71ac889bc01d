"""Backends that solve the policy-update LMIs of :mod:`robustlmi.lmi`.

Each backend takes a :class:`~robustlmi.lmi.PolicyLMI` and returns a :class:`SolverOutcome`.
The outcome is *not* trusted: :func:`robustlmi.robust_policy_update` re-verifies every solution
by eigenvalues before it certifies a gain.

* ``"clarabel"``: the affine LMIs assembled directly into Clarabel's conic form
  (``PSDTriangleConeT``), since PICOS 2.6 has no Clarabel interface.
* ``"picos"``: the LMIs written in PICOS as printed in the paper, solved by CVXOPT.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..exceptions import InvalidInputError

__all__ = ["SolverOutcome", "SOLVERS", "solve_lmi", "default_solver", "FEASIBILITY_TOL"]

#: The feasibility tolerance asked of every backend; verification tolerances derive from it.
FEASIBILITY_TOL = 1e-8


@dataclass(frozen=True)
class SolverOutcome:
    """What a backend reports, before verification.

    Attributes
    ----------
    z : ndarray or None
        Decision vector (see :meth:`PolicyLMI.pack`), ``None`` when no point was returned.
    status : str
        One of ``"optimal"``, ``"inaccurate"``, ``"infeasible"``, ``"unbounded"``,
        ``"iteration_limit"``, ``"error"``.
    raw_status : str
        The backend's own status text.
    solver : str
        Backend name.
    solve_time : float
        Seconds spent in the backend.
    iterations : int
        Interior-point iterations, ``-1`` when unknown.
    tolerance : float
        Feasibility tolerance the backend was asked for.
    """

    z: np.ndarray | None
    status: str
    raw_status: str
    solver: str
    solve_time: float
    iterations: int = -1
    tolerance: float = FEASIBILITY_TOL
    info: dict = field(default_factory=dict)


def _clarabel(lmi, options):
    from .clarabel_backend import solve

    return solve(lmi, **options)


def _picos(lmi, options):
    from .picos_backend import solve

    return solve(lmi, **options)


SOLVERS = {"clarabel": _clarabel, "picos": _picos}


def default_solver(n: int) -> str:
    """The backend ``solver=None`` uses for ``n`` states.

    Clarabel's direct assembly is the faster of the two SDP backends up to about ``n = 12``
    (DESIGN.md: 40 ms against 110 ms at ``n = 8``, 0.9 s against 0.67 s at ``n = 16``);
    PICOS + CVXOPT above that.
    """
    return "clarabel" if n <= 12 else "picos"


def solve_lmi(lmi, solver: str | None = None, **options) -> SolverOutcome:
    """Solve ``lmi`` with the named backend (``None`` picks :func:`default_solver`)."""
    name = default_solver(lmi.n) if solver is None else solver
    if name not in SOLVERS:
        raise InvalidInputError(f"solver must be one of {sorted(SOLVERS)} or None, got {name!r}")
    return SOLVERS[name](lmi, options)
