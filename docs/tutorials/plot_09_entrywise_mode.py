"""
Entrywise mode: the box's shape at any size
===========================================

Vertex mode is exact on the critic's box but enumerates its :math:`2^k` vertices, so it stops
at :math:`n = 4`. ``mode="entrywise"`` keeps the box's shape at any size. By Lemma 1 the
decrease for the true kernel is :math:`F(\\hat P) + \\Delta P V + V^T \\Delta P` with
:math:`V = B(K_i - K) + \\tfrac{\\alpha}{2} I`, and

.. math::
    \\Delta P V + V^T \\Delta P = \\sum_{i,j} \\delta_{ij} D_{ij} (e_i v_j^T + v_j e_i^T)
    \\preceq \\sum_{i,j} D_{ij} \\big(\\lambda_{ij} e_i e_i^T + v_j v_j^T / \\lambda_{ij}\\big)
    = \\operatorname{diag}(a) + V^T \\operatorname{diag}(b) V ,

one Young multiplier :math:`\\lambda_{ij}` per uncertain entry instead of Theorem 1's single one
for the norm ball (errata E22). The result is one LMI of order :math:`n + |J|` with
second-order cones. It contains Theorem 1's bound, so it never certifies less than general
mode, and it is a relaxation of vertex mode, so never more. This page compares the three on
the quickstart plant, on the glucose model's kernel, and on a plant too large for vertex mode.
"""

import time

import matplotlib.pyplot as plt
import numpy as np
from scipy import linalg

import robustlmi
from robustlmi import analysis

A = np.array([[0.0, 1.0], [1.0, -1.0]])  # for checking only
B = np.array([[0.0], [1.0]])
K0 = np.array([[3.0, 2.0]])
Q, R = np.eye(2), np.eye(1)
P = analysis.value_kernel(A, B, K0, Q, R)

# %%
# Three certificates for the same box
# -----------------------------------
# The box is :math:`P \pm s|P|`, every mode with the same gain bound.

sizes = np.linspace(0.0005, 0.04, 12)
modes = ("general", "entrywise", "vertex")
rates = {mode: [] for mode in modes}
for s in sizes:
    D = s * np.abs(P)
    for mode in modes:
        result = robustlmi.robust_policy_update(B, K0, P, D, Q, R, mode=mode, gain_bound=8.0)
        rates[mode].append(result.decay_rate)
for mode, values in rates.items():
    print(f"{mode:9s} alpha at s = {sizes[0]:.4f}: {values[0]:.4f}, "
          f"at s = {sizes[-1]:.3f}: {values[-1]:.4f}")

fig, ax = plt.subplots(figsize=(7, 3.8), layout="constrained")
for (mode, values), style in zip(rates.items(), ["-", "--", ":"], strict=True):
    ax.plot(sizes, values, style, lw=2, label=mode)
ax.set(xlabel="relative box size $s$  ($D = s\\,|P|$)", ylabel=r"certified decay rate $\alpha$",
       title="entrywise mode lies between Theorem 1 and the exact vertex mode")
ax.legend()
plt.show()

# %%
# The glucose kernel
# ------------------
# The glucose model linearised at the target, under the paper's initial gain: kernel entries of
# about 2.5 and 487, a box of 1 % of each. Theorem 1's :math:`\beta = \|D\|_2` is set by the
# large entry and swamps the small one, so general mode refuses; each entry's own multiplier
# does not have that problem.

A_glucose = np.array([[-0.2, 0.0], [0.0, -0.028]])  # for checking only
B_glucose = np.array([[0.0], [0.273]])
K_glucose = np.array([[-0.27, 266.0]])
P_glucose = analysis.value_kernel(A_glucose, B_glucose, K_glucose, Q, R)
D_glucose = 0.01 * np.abs(P_glucose)
P_hat = P_glucose + 0.5 * D_glucose * np.array([[1.0, -1.0], [-1.0, 1.0]])
for mode in modes:
    result = robustlmi.robust_policy_update(B_glucose, K_glucose, P_hat, D_glucose, Q, R,
                                            mode=mode)
    line = f"{mode:9s} {result.status:22s} alpha = {result.decay_rate:.4g}"
    if result.success:
        residual = analysis.certificate_residual(A_glucose, B_glucose, result.K, P_glucose,
                                                 result.decay_rate)
        line += f"; on the true plant lambda_max = {residual:.3g} (<= 0: it holds)"
    print(line)

# %%
# Beyond vertex mode's reach
# --------------------------
# An 8-state plant in badly scaled coordinates (the kernel's diagonal spans two decades), a box
# of 1 % of each entry of the true kernel, under an LQR-like gain. Vertex mode would need
# :math:`2^{36}` vertices.

rng = np.random.default_rng(1)
n, m = 8, 2
G = rng.standard_normal((n, n)) / np.sqrt(n)
A_base = G - G.T - np.eye(n)
B_base = rng.standard_normal((n, m)) / np.sqrt(n)
K_base = 1.2 * B_base.T @ linalg.solve_continuous_are(A_base, B_base, np.eye(n), np.eye(m))
T = np.diag(10.0 ** (np.arange(n) / (n - 1)))  # x = T x'
A8 = np.linalg.solve(T, A_base @ T)  # for checking only
B8, K8 = np.linalg.solve(T, B_base), K_base @ T
Q8, R8 = T @ T, np.eye(m)
P8 = analysis.value_kernel(A8, B8, K8, Q8, R8)
D8 = 0.01 * np.abs(P8)
print(f"kernel diagonal from {P8.diagonal().min():.3g} to {P8.diagonal().max():.3g}")
for mode in ("general", "entrywise"):
    start = time.process_time()
    result = robustlmi.robust_policy_update(B8, K8, P8, D8, Q8, R8, mode=mode)
    seconds = time.process_time() - start
    line = f"{mode:9s} {result.status:22s} alpha = {result.decay_rate:.4g} ({seconds:.2f} s CPU)"
    if result.success:
        residual = analysis.certificate_residual(A8, B8, result.K, P8, result.decay_rate)
        line += f"; on the true plant lambda_max = {residual:.3g}"
    print(line)

# %%
# The multipliers make one LMI of order :math:`n + |J|` per sector vertex, with two
# second-order cones per uncertain entry; ``benchmarks/entrywise.py`` (``make bench``) measures
# the time and the rate against general and vertex mode on hundreds of random plants, and
# against the matrix-cube relaxation (:class:`robustlmi.lmi.MatrixCubeLMI`), which is at least
# as tight but much larger.
