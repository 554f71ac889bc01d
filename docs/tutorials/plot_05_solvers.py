"""
Choosing a solver
=================

A policy update is a small semidefinite program: maximise :math:`\\alpha` subject to the
stability LMI of the mode and the gain-bound LMI, jointly linear in
:math:`z = (\\mathrm{vec}\\,K, \\alpha, \\gamma_1, \\gamma_2)`. :class:`~robustlmi.lmi.PolicyLMI`
assembles both as affine matrix functions :math:`F(z) = F_0 + \\sum_k z_k F_k \\preceq 0` and
:math:`G(z) \\succeq 0`; a backend in :mod:`robustlmi.solvers` solves them. Pass its name as
``robust_policy_update(..., solver=NAME)``.

``"clarabel"``
    Direct conic assembly: each LMI enters Clarabel as a ``PSDTriangleConeT`` (upper triangle,
    column-major, off-diagonal entries scaled by :math:`\\sqrt 2`), with the objective
    :math:`-\\alpha`. PICOS 2.6 has no Clarabel interface, so the library builds the conic
    form itself. Fastest for small plants.

``"picos"``
    The LMIs written in PICOS as printed in the paper (with the corrections), solved by
    CVXOPT. It does not use :meth:`~robustlmi.lmi.PolicyLMI.affine_form`, so it is also an
    independent check of the direct assembly. It scales better for large ``n``.

Whatever the backend, its answer is not trusted: the decay rate is recomputed exactly and the
LMI is re-checked by eigenvalues before a gain is returned (see *Tolerances* below).
"""

import time

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import NullFormatter
from scipy import linalg

import robustlmi
from robustlmi import analysis, solvers
from robustlmi.lmi import PolicyLMI

print("backends registered in this build:", ", ".join(solvers.SOLVERS))
print("solver=None uses:", {n: solvers.default_solver(n) for n in (2, 8, 16)})


def random_problem(n, seed=0):
    """A random unstable plant with m = max(1, n // 4) inputs, a stabilising gain and a box."""
    rng = np.random.default_rng(seed)
    m = max(1, n // 4)
    A = rng.standard_normal((n, n))
    A += (0.2 - np.max(np.linalg.eigvals(A).real)) * np.eye(n)  # unstable in open loop
    B = rng.standard_normal((n, m))
    X = linalg.solve_continuous_are(A, B, np.eye(n), np.eye(m))
    K = 1.2 * np.linalg.solve(np.eye(m), B.T @ X)  # stabilising, not optimal
    P = analysis.value_kernel(A, B, K, np.eye(n), np.eye(m))
    D = 1e-3 * np.abs(P)
    return B, K, P, D, np.eye(n), np.eye(m)


# %%
# Scaling
# -------
# :ref:`Errata E19 <E19>` records, for one general-mode update with :math:`m = n/4` on a
# 2-core machine:
#
# =====  =================  ================
#   n    clarabel, direct   picos + cvxopt
# =====  =================  ================
#   2    2 ms               33 ms
#   8    40 ms              110 ms
#   16   0.9 s              0.67 s
#   24   5.5 s
# =====  =================  ================
#
# Plain CVXOPT takes 19 s at :math:`n = 32` and 136 s at :math:`n = 48`. The general LMI has
# order :math:`3n`, and Clarabel puts the dense scaling block of its cone,
# :math:`(3n(3n+1)/2)^2`, into its KKT system, so at a fixed gain its cost grows like
# :math:`n^6`; that is why the SDP default switches to PICOS above :math:`n = 12`. This build
# measures the backends again, briefly: the best of three calls of
# :func:`~robustlmi.update.robust_policy_update` at :math:`n = 2, 4, 8` (assembly, solve and
# verification), on whatever machine built these pages. ``answered by`` is the result's
# ``solver`` field: a backend that delegates says so.

sizes = (2, 4, 8)
timings = {name: [] for name in solvers.SOLVERS}
alphas = {name: [] for name in solvers.SOLVERS}
used = {name: [] for name in solvers.SOLVERS}
for n in sizes:
    problem = random_problem(n)
    for name in solvers.SOLVERS:
        robustlmi.robust_policy_update(*problem, solver=name)  # warm up (imports)
        best = np.inf
        for _ in range(3):
            started = time.perf_counter()
            result = robustlmi.robust_policy_update(*problem, solver=name)
            best = min(best, time.perf_counter() - started)
        timings[name].append(best)
        alphas[name].append(result.decay_rate if result.success else np.nan)
        used[name].append(result.solver)

print(f"{'n':>3}  {'solver':12s} {'answered by':22s} {'time':>9}  {'alpha':>10}")
for i, n in enumerate(sizes):
    for name in solvers.SOLVERS:
        print(f"{n:3d}  {name:12s} {used[name][i]:22s} {1e3 * timings[name][i]:6.1f} ms  "
              f"{alphas[name][i]:10.6f}")
spread = np.nanmax([np.ptp([alphas[name][i] for name in solvers.SOLVERS])
                    / abs(alphas["clarabel"][i]) for i in range(len(sizes))])
print(f"largest relative disagreement in alpha between backends: {spread:.1e}")

fig, ax = plt.subplots(figsize=(6, 3.6), layout="constrained")
for name, values in timings.items():
    ax.loglog(sizes, 1e3 * np.array(values), "-o", label=f"{name} (this build)")
ax.loglog([2, 8, 16], [2, 40, 900], "k:", label="clarabel (errata E19)")
ax.loglog([2, 8, 16], [33, 110, 670], "k--", label="picos + cvxopt (errata E19)")
ax.set(xlabel="states n", ylabel="time per update (ms)", title="one general-mode update",
       xticks=[2, 4, 8, 16], xticklabels=["2", "4", "8", "16"])
ax.xaxis.set_minor_formatter(NullFormatter())
ax.legend(fontsize="small")
plt.show()

# %%
# Tolerances
# ----------
# Every backend is asked for the same feasibility tolerance,
# ``robustlmi.solvers.FEASIBILITY_TOL`` :math:`= 10^{-8}`. After the solve,
#
# 1. the **decay rate is recomputed exactly** for the returned :math:`(K, \gamma_1, \gamma_2)`.
#    By Schur complement, :math:`F \preceq 0` is equivalent to :math:`S_0 + \alpha H \preceq 0`
#    with :math:`H \succ 0`, so the largest feasible :math:`\alpha` is the smallest
#    generalised eigenvalue of the pair :math:`(-S_0, H)`. It is backed off by
#    :math:`10^{-9}` relative and reported as ``decay_rate``; the backend's own value is kept
#    as ``solver_decay_rate``;
# 2. the **assembled LMI is checked by its eigenvalues** at the reported point: its largest
#    eigenvalue must not exceed ``verify_tol`` :math:`= 10 \times` ``FEASIBILITY_TOL``
#    :math:`\times \max(1, \max_{ij} |F_{ij}|)`, ten times the solver's tolerance scaled by
#    the LMI's largest entry; the gain-bound LMI is checked in the same way.
#
# A point that fails either check gives ``status="verification_failed"`` and the gain is not
# returned. The numbers for one update, recomputed by hand:

B, K, P, D, Q, R = random_problem(4)
result = robustlmi.robust_policy_update(B, K, P, D, Q, R, solver="clarabel")
lmi = PolicyLMI(B, K, P, D, Q, R, gain_bound=result.gain_bound)
S0 = lmi.schur_complement(result.K, result.gamma1, result.gamma2)
alpha_exact = linalg.eigh(-S0, lmi.H, eigvals_only=True)[0]
F = lmi.stability_matrix(result.K, result.decay_rate, result.gamma1, result.gamma2)
tolerance = 10 * solvers.FEASIBILITY_TOL * max(1.0, np.max(np.abs(F)))
print(f"FEASIBILITY_TOL              {solvers.FEASIBILITY_TOL:.0e}")
print(f"solver's alpha               {result.solver_decay_rate:.10f}")
print(f"exact alpha (gen. eig.)      {alpha_exact:.10f}")
print(f"reported decay_rate          {result.decay_rate:.10f}")
print(f"largest eigenvalue of F      {np.linalg.eigvalsh(F)[-1]:+.2e}  "
      f"(result: {result.max_eigenvalue:+.2e})")
print(f"verify_tol                   {tolerance:.2e}  (result: {result.verify_tol:.2e})")
print(f"||K||_2 = {result.gain_norm:.4f} <= gain_bound = {result.gain_bound:.4f}")
print(result.message)
