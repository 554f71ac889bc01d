"""Clarabel backend: the affine LMIs assembled directly into Clarabel's conic form.

Clarabel solves ``min q^T z`` subject to ``A z + s = b``, ``s`` in a product of cones. An LMI
``F(z) = F0 + sum z_k F_k ⪯ 0`` becomes ``s = svec(-F(z))`` in ``PSDTriangleConeT``, i.e.
``b = svec(-F0)`` and column ``k`` of ``A`` is ``svec(F_k)``; the gain bound ``G(z) ⪰ 0`` gives
``b = svec(G0)`` and columns ``-svec(G_k)``. The objective is ``-alpha``. Each sector vertex
(input saturation) has its own PSD cone, and the linear gain constraints ``G_lin z <= h`` a
``NonnegativeConeT``.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np
from scipy import sparse

from .._vectorize import svec
from . import SolverOutcome, feasibility_tol

if TYPE_CHECKING:
    from ..lmi import UpdateLMI

__all__ = ["solve", "solve_guarded"]


def _status(raw: str) -> str:
    if raw == "Solved":
        return "optimal"
    if raw.startswith("Almost") and "Infeasible" not in raw:
        return "inaccurate"
    if raw in ("PrimalInfeasible", "AlmostPrimalInfeasible"):
        return "infeasible"
    if raw in ("DualInfeasible", "AlmostDualInfeasible"):
        return "unbounded"
    if raw in ("MaxIterations", "MaxTime"):
        return "iteration_limit"
    return "error"


def _dense_form(lmi: UpdateLMI, clarabel):
    """``A``, ``b`` and the cones from the dense affine form: one PSD cone per stability LMI
    (``s = svec(-F_j(z))``), the gain bound, then ``G_lin z <= h``."""
    F0, F_coefficients, G0, G_coefficients = lmi.affine_form()
    G_lin, h_lin = lmi.linear_constraints()
    blocks = [svec(Fk).T for Fk in F_coefficients] + [-svec(G_coefficients).T]
    offsets = [svec(-F) for F in F0] + [svec(G0)]
    cones = [clarabel.PSDTriangleConeT(F.shape[0]) for F in F0]
    cones.append(clarabel.PSDTriangleConeT(G0.shape[0]))
    if h_lin.size:
        blocks.append(G_lin)
        offsets.append(h_lin)
        cones.append(clarabel.NonnegativeConeT(h_lin.size))
    return np.vstack(blocks), np.concatenate(offsets), cones


def solve_guarded(solver):
    """``solver.solve()``, or ``None`` when Clarabel panics.

    A panic in Clarabel's Rust code (seen as "Eigval error" in its PSD cone step on badly
    scaled problems) reaches Python as pyo3's ``PanicException``, which derives from
    ``BaseException``, not ``Exception``: only that class is caught here, so that
    ``KeyboardInterrupt`` and ``SystemExit`` still propagate.

    Parameters
    ----------
    solver : clarabel.DefaultSolver
        A set-up solver.

    Returns
    -------
    clarabel.DefaultSolution or None

    Raises
    ------
    BaseException
        Whatever ``solve`` raises other than a panic (``KeyboardInterrupt`` among them).

    Examples
    --------
    >>> import clarabel
    >>> import numpy as np
    >>> from scipy import sparse
    >>> settings = clarabel.DefaultSettings(); settings.verbose = False
    >>> solver = clarabel.DefaultSolver(   # min x subject to x >= 1
    ...     sparse.csc_matrix((1, 1)), np.array([1.0]), sparse.csc_matrix([[-1.0]]),
    ...     np.array([-1.0]), [clarabel.NonnegativeConeT(1)], settings)
    >>> round(float(solve_guarded(solver).x[0]), 6)
    1.0
    """
    try:
        return solver.solve()
    except BaseException as exc:
        if type(exc).__name__ != "PanicException":
            raise
        return None


def solve(
    lmi: UpdateLMI,
    *,
    max_iter: int = 200,
    time_limit: float | None = None,
    tol: float | None = None,
    verbose: bool = False,
) -> SolverOutcome:
    """Solve a policy-update LMI (:class:`~robustlmi.lmi.PolicyLMI` or
    :class:`~robustlmi.lmi.VertexLMI`) with Clarabel.

    Parameters
    ----------
    lmi : UpdateLMI
        Read only through the protocol :class:`robustlmi.lmi.UpdateLMI` (its affine form).
    max_iter : int, optional
        Interior-point iteration limit (default 200).
    time_limit : float, optional
        Seconds; default none.
    tol : float, optional
        Feasibility and gap tolerance (default
        ``robustlmi.config.defaults["solvers.feasibility_tol"]``, 1e-8).
    verbose : bool, optional
        Print Clarabel's log.

    Returns
    -------
    SolverOutcome

    Raises
    ------
    ImportError
        If clarabel is not installed. An infeasible or inaccurate solve is reported in the
        outcome, not raised.

    Examples
    --------
    >>> import numpy as np
    >>> from robustlmi.lmi import PolicyLMI
    >>> B = np.array([[0.0], [1.0]]); K = np.array([[3.0, 2.0]])
    >>> P = np.array([[4.8333, 2.5], [2.5, 1.6667]])
    >>> problem = PolicyLMI(B, K, P, 0.001 * np.abs(P), np.eye(2), np.eye(1), gain_bound=8.0)
    >>> outcome = solve(problem)
    >>> outcome.status, bool(problem.unpack(outcome.z)[1] > 0)
    ('optimal', True)
    """
    import clarabel

    tol = feasibility_tol(tol)
    nz = lmi.n_variables
    scale = lmi.variable_scale()  # solve in z / scale, see PolicyLMI.variable_scale
    if hasattr(lmi, "conic_form"):  # assembled sparse by the problem (entrywise mode)
        A, b, spec = lmi.conic_form()
        A = sparse.csc_matrix(A @ sparse.diags(scale))
        kinds = {"psd": clarabel.PSDTriangleConeT, "nonneg": clarabel.NonnegativeConeT,
                 "soc": clarabel.SecondOrderConeT}
        cones = [kinds[kind](size) for kind, size in spec]
    else:
        A, b, cones = _dense_form(lmi, clarabel)
        A = sparse.csc_matrix(A * scale)
    q = np.zeros(nz)
    q[lmi.m * lmi.n + lmi.variable_names.index("alpha")] = -1.0  # alpha has scale 1
    settings = clarabel.DefaultSettings()
    settings.verbose = verbose
    settings.max_iter = int(max_iter)
    if time_limit is not None:
        settings.time_limit = float(time_limit)
    settings.tol_feas = settings.tol_gap_abs = settings.tol_gap_rel = float(tol)
    start = time.perf_counter()
    solver = clarabel.DefaultSolver(
        sparse.csc_matrix((nz, nz)), q, A, b, cones, settings
    )
    solution = solve_guarded(solver)
    elapsed = time.perf_counter() - start
    if solution is None:  # a Rust panic inside Clarabel: no point, and the other backend is tried
        return SolverOutcome(z=None, status="error", raw_status="SolverPanic",
                             solver="clarabel", solve_time=elapsed, tolerance=float(tol))
    raw = str(solution.status).split(".")[-1]
    status = _status(raw)
    z = scale * np.array(solution.x, dtype=float) if status in ("optimal", "inaccurate",
                                                         "iteration_limit") else None
    if z is not None and not np.all(np.isfinite(z)):
        z, status = None, "error"
    return SolverOutcome(
        z=z,
        status=status,
        raw_status=raw,
        solver="clarabel",
        solve_time=elapsed,
        iterations=int(solution.iterations),
        tolerance=float(tol),
    )
