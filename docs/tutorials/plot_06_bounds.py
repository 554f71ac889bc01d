"""
The bounds behind the certificate
=================================

The actor never sees :math:`\\Delta P = P - \\hat P`, only its box :math:`|\\Delta P| \\le D`.
The proofs of Theorems 1 and 2 replace every term that contains :math:`\\Delta P` by a bound
that holds over the whole box. :mod:`robustlmi.intervals` and :mod:`robustlmi.bounds`
implement them; this page checks each one numerically on random instances, and shows where
each is tight. The symbolic proofs are in the derivation registry (see the *Derivations* page
in the guides).
"""

import matplotlib.pyplot as plt
import numpy as np

from robustlmi import bounds, intervals

rng = np.random.default_rng(0)


def random_box(n):
    """A symmetric, non-negative radius D."""
    D = rng.uniform(0, 1, (n, n))
    return 0.5 * (D + D.T)


def random_member(D):
    """A symmetric dP with |dP| <= D, drawn from the vertices and the inside of the box."""
    U = rng.uniform(-1, 1, D.shape)
    if rng.random() < 0.5:
        U = np.sign(U)
    U = np.triu(U) + np.triu(U, 1).T
    return U * D


# %%
# The worst-case norm is exact
# ----------------------------
# The paper estimates :math:`\beta = \max \|\Delta P\|_2` "by mu analysis". For a symmetric box
# it is exact and cheap (:ref:`errata E7 <E7>`): :math:`|z^T \Delta P z| \le |z|^T D |z| \le
# \|D\|_2` for unit :math:`z`, and :math:`\Delta P = D` attains it (Perron-Frobenius).
# :func:`~robustlmi.intervals.worst_case_norm` returns :math:`\|D\|_2`.

ratios = []
for _ in range(2000):
    D = random_box(3)
    dP = random_member(D)
    ratios.append(np.linalg.norm(dP, 2) / intervals.worst_case_norm(D))
D = random_box(3)
assert max(ratios) <= 1 + 1e-12
print(f"max ||dP||_2 / beta over 2000 draws: {max(ratios):.12f} (<= 1)")
print(f"attained at dP = D: {np.linalg.norm(D, 2) / intervals.worst_case_norm(D):.4f}")

# %%
# Lemma 2 in its scaled (Young) form
# ----------------------------------
# :math:`E F^T + F E^T \preceq \gamma E E^T + \gamma^{-1} F F^T` for every :math:`\gamma > 0`,
# since the difference is the Gram matrix
# :math:`(\sqrt\gamma E - F/\sqrt\gamma)(\sqrt\gamma E - F/\sqrt\gamma)^T`
# (:func:`~robustlmi.bounds.young_gap`). Theorem 1 uses it twice, with the multipliers
# :math:`\gamma_1` and :math:`\gamma_2` that the LMI chooses.

smallest = min(
    np.linalg.eigvalsh(bounds.young_gap(rng.standard_normal((3, 2)), rng.standard_normal((3, 2)),
                                        gamma))[0]
    for gamma in np.logspace(-3, 3, 200)
)
assert smallest >= -1e-10
print(f"smallest eigenvalue of the Young gap, 200 gammas: {smallest:+.1e} (>= 0 up to rounding)")

# %%
# Lemma 3 and the orthant bound of Theorem 2
# ------------------------------------------
# On the closed orthant of a sign pattern :math:`s`, :math:`z^T M z \le z^T C z` for every
# :math:`M` in the box, with :math:`C = \mathrm{maximize}(M, s)` (Definition 1;
# :func:`~robustlmi.bounds.lemma3_bound`). The frequent mode also needs
# :math:`z^T \Delta P \Delta P^T z \le z^T C C^T z` with :math:`C = \mathrm{maximize}(\Delta P,
# s)` (:func:`~robustlmi.bounds.orthant_product_bound`). Both hold *along the orthant only*:
# :math:`C C^T - \Delta P \Delta P^T` is in general not positive semidefinite, and the bound
# fails for states of other orthants (:ref:`errata E10 <E10>`).

s = np.array([1.0, 1.0])
inside, outside, indefinite = [], [], 0
for _ in range(2000):
    D = random_box(2)
    dP = random_member(D)
    C, CCt = bounds.orthant_product_bound(D, s)
    gap = CCt - dP @ dP.T
    indefinite += np.linalg.eigvalsh(gap)[0] < -1e-12
    z = rng.uniform(0, 1, 2)  # a state in the orthant (+, +)
    inside.append(z @ gap @ z / (z @ z))
    w = z * np.array([1.0, -1.0])  # the same state reflected into (+, -)
    outside.append(w @ gap @ w / (w @ w))
inside, outside = np.array(inside), np.array(outside)
assert inside.min() >= -1e-12
print(f"in the orthant:      min z^T(CC^T - dP dP^T)z/|z|^2 = {inside.min():+.1e}  (>= 0)")
print(f"outside the orthant: min                            = {outside.min():+.3f}  "
      f"({np.mean(outside < 0):.0%} of draws negative)")
print(f"CC^T - dP dP^T indefinite as a matrix in {indefinite / 20:.0f}% of draws")

fig, (ax_beta, ax_orthant) = plt.subplots(1, 2, figsize=(10, 3.4), layout="constrained")
ax_beta.hist(ratios, bins=40, color="C0")
ax_beta.axvline(1, color="k", lw=0.8)
ax_beta.set(xlabel=r"$\|\Delta P\|_2 / \beta$", ylabel="draws",
            title=r"exact worst-case norm: never above 1")
bins = np.linspace(min(inside.min(), outside.min()), max(inside.max(), outside.max()), 50)
ax_orthant.hist(inside, bins=bins, alpha=0.7, label="z in the orthant of s")
ax_orthant.hist(outside, bins=bins, alpha=0.7, label="z reflected out of it")
ax_orthant.axvline(0, color="k", lw=0.8)
ax_orthant.set(xlabel=r"$z^T(CC^T - \Delta P\Delta P^T)z \,/\, |z|^2$", ylabel="draws",
               title="orthant bound: valid only on its orthant")
ax_orthant.legend(fontsize="small")
plt.show()

# %%
# The exact image of the box under :math:`\Delta P \mapsto \Delta P G + G^T \Delta P`
# -------------------------------------------------------------------------------------
# :math:`H_i` of Theorem 2 is the ``maximize`` of the interval matrix of
# :math:`\Delta P B K_i + K_i^T B^T \Delta P`. Its elementwise radius is computed in closed
# form by :func:`~robustlmi.intervals.symmetric_product_radius`, which agrees with the generic
# :func:`~robustlmi.intervals.linear_image_bounds` and is attained entry by entry.

D, G = random_box(3), rng.standard_normal((3, 3))
closed_form = intervals.symmetric_product_radius(D, G)
_, generic = intervals.linear_image_bounds(lambda M: M @ G + G.T @ M, np.zeros((3, 3)), D)
samples = np.max([np.abs(M @ G + G.T @ M) for M in (random_member(D) for _ in range(5000))],
                 axis=0)
print(f"closed form vs generic: max difference {np.max(np.abs(closed_form - generic)):.1e}")
print(f"sampled maximum / radius, entry by entry (<= 1, close to 1):\n"
      f"{(samples / closed_form).round(3)}")
