"""
Vertex mode: the certificate exact on the box
=============================================

Both theorems of the paper replace the critic's box :math:`|P - \\hat P| \\le D` by bounds:
Theorem 1 by the norm ball :math:`\\|\\Delta P\\|_2 \\le \\beta` and Lemma 2's Young bounds,
Theorem 2 by the ``maximize`` bounds on one orthant. ``mode="vertex"`` does without them. By
Lemma 1 the true kernel :math:`P` of :math:`K_i` gives

.. math::
    P(A - B\\Theta K) + (A - B\\Theta K)^T P + \\alpha P
    = -Q - K_i^T R K_i + P B (K_i - \\Theta K) + (K_i - \\Theta K)^T B^T P + \\alpha P ,

free of :math:`A` and affine in :math:`P`. An affine matrix function is negative semidefinite
on a polytope exactly when it is at the polytope's vertices, so vertex mode imposes it at the
:math:`2^k` vertices of the box (:math:`k` uncertain entries of :math:`D`; at most 10, so
:math:`n \\le 4`). The certificate is then exact for the box: its decay rate is never below
general mode's. This page measures by how much, on the plant of the quickstart and on the
glucose model's kernel, and checks the certificate on plants consistent with the box.
"""

import matplotlib.pyplot as plt
import numpy as np

import robustlmi
from robustlmi import analysis

A = np.array([[0.0, 1.0], [1.0, -1.0]])  # for checking only
B = np.array([[0.0], [1.0]])
K0 = np.array([[3.0, 2.0]])
Q, R = np.eye(2), np.eye(1)
P = analysis.value_kernel(A, B, K0, Q, R)

# %%
# General and vertex mode on one plant
# ------------------------------------
# The box is :math:`P \pm s|P|`; both modes use the same gain bound.

sizes = np.linspace(0.0005, 0.04, 16)
rates = {"general": [], "vertex": []}
for s in sizes:
    D = s * np.abs(P)
    for mode in rates:
        result = robustlmi.robust_policy_update(B, K0, P, D, Q, R, mode=mode, gain_bound=8.0,
                                                solver="clarabel")
        rates[mode].append(result.decay_rate)
for mode, values in rates.items():
    print(f"{mode:8s} alpha at s = {sizes[0]:.4f}: {values[0]:.3f}, "
          f"at s = {sizes[-1]:.3f}: {values[-1]:.3f}")

fig, ax = plt.subplots(figsize=(7, 3.8), layout="constrained")
for (mode, values), style in zip(rates.items(), ["-", "--"], strict=True):
    ax.plot(sizes, values, style, lw=2, label=mode)
ax.set(xlabel="relative box size $s$  ($D = s\\,|P|$)", ylabel=r"certified decay rate $\alpha$",
       title="the same box, two certificates")
ax.legend()
plt.show()

# %%
# A badly scaled kernel
# ---------------------
# The glucose model linearised at the target (``robustlmi.models.glucose``), under the
# paper's initial gain ``K0 = [-0.27, 266]``: its kernel has entries of about 2.5 and 487, and
# :math:`B K_0` (about 72.6) acts on the second state only. With a box of 1 % of each entry,
# Theorem 1's isotropic bound :math:`\gamma_1 K_i^T B^T B K_i + (\beta^2/\gamma_1) I` cannot
# serve both diagonal entries, and general mode refuses; vertex mode certifies.

A_glucose = np.array([[-0.2, 0.0], [0.0, -0.028]])  # for checking only
B_glucose = np.array([[0.0], [0.273]])
K_glucose = np.array([[-0.27, 266.0]])
P_glucose = analysis.value_kernel(A_glucose, B_glucose, K_glucose, Q, R)
D_glucose = 0.01 * np.abs(P_glucose)
P_hat = P_glucose + 0.5 * D_glucose * np.array([[1.0, -1.0], [-1.0, 1.0]])
for mode in ("general", "vertex"):
    result = robustlmi.robust_policy_update(B_glucose, K_glucose, P_hat, D_glucose, Q, R,
                                            mode=mode)
    print(f"{mode:8s} {result.status:22s} alpha = {result.decay_rate:.4g}  "
          f"K = {np.array2string(result.K.ravel(), precision=4)}")
    if result.success:
        residual = analysis.certificate_residual(A_glucose, B_glucose, result.K, P_glucose,
                                                 result.decay_rate)
        print(f"         on the true plant: lambda_max(P Acl + Acl^T P + alpha P) = "
              f"{residual:.3g} (<= 0: the certificate holds)")

# %%
# Every plant consistent with the box
# -----------------------------------
# The certificate is for every :math:`P` in the box, i.e. for every plant whose value kernel
# for :math:`K_i` lies in it. For a box member :math:`P'` the plant
# :math:`A' = B K_i + P'^{-1}(-\tfrac12 (Q + K_i^T R K_i) + S)`, :math:`S` skew, has exactly
# that kernel (Lemma 1). The histogram shows the largest eigenvalue of the certified decrease
# on 2,000 such plants, built from random members of the quickstart box at :math:`s = 0.02`.

rng = np.random.default_rng(0)
D = 0.02 * np.abs(P)
result = robustlmi.robust_policy_update(B, K0, P, D, Q, R, mode="vertex")
W = Q + K0.T @ R @ K0
worst = []
for _ in range(2000):
    U = rng.uniform(-1, 1, (2, 2))
    member = P + (np.triu(U) + np.triu(U, 1).T) * D
    S = rng.standard_normal((2, 2))
    A_member = B @ K0 + np.linalg.solve(member, -0.5 * W + (S - S.T))
    closed = A_member - B @ result.K
    decrease = member @ closed + closed.T @ member + result.decay_rate * member
    worst.append(np.linalg.eigvalsh(decrease)[-1])
print(f"certified alpha = {result.decay_rate:.3f}; largest eigenvalue over the plants: "
      f"{max(worst):.3g}")

fig, ax = plt.subplots(figsize=(7, 3.4), layout="constrained")
ax.hist(worst, bins=40)
ax.axvline(0, color="k", lw=1)
ax.set(xlabel=r"$\lambda_{\max}(P'A'_{cl} + A'^T_{cl}P' + \alpha P')$", ylabel="plants",
       title="vertex-mode certificate on 2,000 plants consistent with the box")
plt.show()

# %%
# The cost is the enumeration: :math:`2^k` LMIs of order :math:`n` (and twice as many per
# saturating input). For :math:`n \le 4` that is at most 1,024; above, entrywise mode (the next
# tutorial) keeps most of the box's shape at any size.
