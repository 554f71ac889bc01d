"""PICOS backend: the paper's LMIs as printed, with the corrections of errata E4-E6, on CVXOPT.

This backend is the readable model of Theorems 1 and 2. It builds the LMIs from PICOS
expressions directly, not from :meth:`PolicyLMI.affine_form`, so it is also an independent
check of the direct Clarabel assembly.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from . import SolverOutcome, feasibility_tol

if TYPE_CHECKING:
    from ..lmi import PolicyLMI

__all__ = ["solve"]


def _status(solution) -> str:
    claimed = str(solution.claimedStatus)
    problem = str(solution.problemStatus)
    primal = str(solution.primalStatus)
    if "infeasible" in problem and "dual" not in problem:
        return "infeasible"
    if problem == "unbounded" or "dual infeasible" in problem:
        return "unbounded"
    if claimed == "optimal" and primal in ("optimal", "feasible"):
        return "optimal"
    if "premature" in claimed or "iteration" in claimed:
        return "iteration_limit"
    if primal in ("optimal", "feasible"):
        return "inaccurate"
    return "error"


def solve(
    lmi: PolicyLMI,
    *,
    max_iter: int = 200,
    tol: float | None = None,
    verbose: bool = False,
    cvxopt_solver: str = "cvxopt",
) -> SolverOutcome:
    """Solve a :class:`~robustlmi.lmi.PolicyLMI` with PICOS and CVXOPT.

    Parameters
    ----------
    lmi : PolicyLMI
        The protocol :class:`robustlmi.lmi.UpdateLMI` and the Theorem 1 and 2 data of
        :data:`robustlmi.lmi.POLICY_LMI_DATA` (general and frequent modes).
    max_iter : int, optional
        Iteration limit (default 200).
    tol : float, optional
        Absolute/relative/feasibility tolerances (default
        ``robustlmi.config.defaults["solvers.feasibility_tol"]``, 1e-8).
    verbose : bool, optional
    cvxopt_solver : str, optional
        PICOS solver name, default ``"cvxopt"``.

    Returns
    -------
    SolverOutcome

    Raises
    ------
    ImportError
        If picos is not installed. Any exception of the backend itself becomes
        ``status="error"`` in the outcome.

    Examples
    --------
    >>> import numpy as np
    >>> from robustlmi.lmi import PolicyLMI
    >>> B = np.array([[0.0], [1.0]]); K = np.array([[3.0, 2.0]])
    >>> P = np.array([[4.8333, 2.5], [2.5, 1.6667]])
    >>> problem = PolicyLMI(B, K, P, 0.001 * np.abs(P), np.eye(2), np.eye(1), gain_bound=8.0)
    >>> from robustlmi.solvers.clarabel_backend import solve as clarabel_solve
    >>> alpha = problem.unpack(solve(problem).z)[1]
    >>> bool(np.isclose(alpha, problem.unpack(clarabel_solve(problem).z)[1], rtol=1e-6))
    True
    """
    import picos

    tol = feasibility_tol(tol)
    n, m = lmi.n, lmi.m
    I_n = np.eye(n)
    P_hat = picos.Constant("P_hat", lmi.P_hat)
    # Scaled variables (see PolicyLMI.variable_scale): K = k_s * K_tilde, gamma = g_s * tilde.
    scale_vector = lmi.variable_scale()
    k_scale = scale_vector[0]
    tail_scale = dict(zip(lmi.variable_names, scale_vector[m * n :], strict=True))
    K_tilde = picos.RealVariable("K", (m, n))
    alpha = picos.RealVariable("alpha")
    K = k_scale * K_tilde
    problem = picos.Problem()
    multipliers = {}
    for vertex, theta in enumerate(lmi.vertices):
        suffix = "" if vertex == 0 else f"@{vertex}"
        gamma2_tilde = picos.RealVariable("gamma2" + suffix)
        multipliers["gamma2" + suffix] = gamma2_tilde
        gamma2 = tail_scale["gamma2" + suffix] * gamma2_tilde
        BK = picos.Constant("B_theta", lmi.B * theta[None, :]) * K  # B Θ K, the sector vertex
        PBK = P_hat * BK
        if lmi.mode == "general":
            # M of Eq. (20) and U of Eq. (19)
            M = lmi.M0 + lmi.beta**2 * gamma2 * I_n
            if lmi.uses_gamma1:
                gamma1_tilde = picos.RealVariable("gamma1" + suffix)
                multipliers["gamma1" + suffix] = gamma1_tilde
                gamma1 = tail_scale["gamma1" + suffix] * gamma1_tilde
                M = M + gamma1 * lmi.G_i  # K_i^T B^T B K_i, Lemma 2
            U = M - PBK - PBK.T + alpha * lmi.H
            if lmi.uses_gamma1:
                stability = picos.block(
                    [
                        [U, BK.T, lmi.beta * I_n],
                        [BK, -gamma2 * I_n, 0],
                        [lmi.beta * I_n, 0, -gamma1 * I_n],
                    ]
                )
            else:
                stability = picos.block([[U, BK.T], [BK, -gamma2 * I_n]])
        else:
            # V of Theorem 2 (M already holds H_i)
            V = lmi.M0 + gamma2 * lmi.CCt - PBK - PBK.T + alpha * lmi.H
            stability = picos.block([[V, BK.T], [BK, -gamma2 * I_n]])
        problem.add_constraint(stability << 0)
    G_lin, h_lin = lmi.linear_constraints()
    if h_lin.size:
        vec_K = K.T.vec  # column-major vec of K^T = row-major vec of K
        problem.add_constraint(picos.Constant("G_lin", G_lin[:, : m * n]) * vec_K <= h_lin)
    problem.add_constraint(picos.block([[lmi.zeta * I_n, K.T], [K, np.eye(m)]]) >> 0)
    problem.set_objective("max", alpha)
    problem.options.solver = cvxopt_solver
    problem.options.verbosity = 1 if verbose else 0
    problem.options.max_iterations = int(max_iter)
    problem.options.abs_prim_fsb_tol = float(tol)
    problem.options.abs_dual_fsb_tol = float(tol)
    problem.options.rel_ipm_opt_tol = float(tol)
    problem.options.primals = None  # return whatever the solver has instead of raising
    start = time.perf_counter()
    try:
        solution = problem.solve()
    except Exception as exc:  # noqa: BLE001 - any backend failure becomes an outcome
        return SolverOutcome(
            z=None,
            status="error",
            raw_status=f"{type(exc).__name__}: {exc}",
            solver="picos",
            solve_time=time.perf_counter() - start,
            tolerance=float(tol),
        )
    elapsed = time.perf_counter() - start
    status = _status(solution)
    raw = f"{solution.claimedStatus}/{solution.problemStatus}/{solution.primalStatus}"
    values = [K_tilde.value, alpha.value] + [v.value for v in multipliers.values()]
    if status in ("infeasible", "unbounded", "error") or any(v is None for v in values):
        return SolverOutcome(None, status if status != "optimal" else "error", raw, "picos",
                             elapsed, tolerance=float(tol))
    tail = [float(alpha.value)] + [
        tail_scale[name] * float(multipliers[name].value) for name in lmi.variable_names[1:]
    ]
    z = np.concatenate([k_scale * np.array(K_tilde.value, dtype=float).reshape(m, n).ravel(),
                        tail])
    info = solution.info if isinstance(getattr(solution, "info", None), dict) else {}
    return SolverOutcome(z, status, raw, "picos", elapsed, tolerance=float(tol),
                         info={"iterations": info.get("iterations")})
