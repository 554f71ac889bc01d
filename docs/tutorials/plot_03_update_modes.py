"""
General versus frequent updates
===============================

:func:`~robustlmi.update.robust_policy_update` has two modes, the two theorems of the paper.

``mode="general"`` (Theorem 1)
    The signs of the states may change between two updates. The uncertainty
    :math:`\\Delta P = P - \\hat P` enters only through its exact worst-case norm
    :math:`\\beta = \\|D\\|_2` (:ref:`errata E7 <E7>`), a bound that holds for every state. Use it
    when updates are rare compared with how fast the state moves between orthants, and
    whenever in doubt.

``mode="frequent"`` (Theorem 2)
    The sign pattern of :math:`x` is fixed until the next update: updates are frequent
    compared with the motion of the state. The bounds use the ``maximize`` operator of
    Definition 1 on the interval matrices, :math:`C = \\mathrm{maximize}(\\Delta P, x)` and
    :math:`H_i = \\mathrm{maximize}(\\Delta P B K_i + K_i^T B^T \\Delta P, x)`. Lemma 3 makes
    them valid only for states in the closed orthant of ``x``: **the certificate is local to
    that orthant** (:ref:`errata E10 <E10>`). The result carries the orthant in
    ``result.sign_pattern``, and the learning loop watches it.

This page compares the two on one plant, shows what the orthant caveat means, and how the
learning loop handles it. The true plant is known here, for checking only.
"""

import itertools

import matplotlib.pyplot as plt
import numpy as np

import robustlmi
from robustlmi import analysis

A = np.array([[0.0, 1.0], [1.0, -1.0]])  # for checking only
B = np.array([[0.0], [1.0]])
K0 = np.array([[3.0, 2.0]])
Q, R = np.eye(2), np.eye(1)
P = analysis.value_kernel(A, B, K0, Q, R)  # centre the box on the true kernel

# %%
# Both modes on one plant
# -----------------------
# The box is :math:`P \pm s |P|` for a range of relative sizes :math:`s`. The frequent mode is
# solved at two states, one in the orthant :math:`(+, +)` and one in :math:`(+, -)`. Beyond
# :math:`s \approx 0.045` the box contains matrices that are not positive definite
# (:math:`\lambda_{\min}(\hat P) \le \beta`) and both modes refuse (:ref:`errata E8 <E8>`).

sizes = np.linspace(0.0005, 0.04, 16)
states = {"frequent at x = (1, 1)": np.array([1.0, 1.0]),
          "frequent at x = (1, -0.5)": np.array([1.0, -0.5])}
rates = {"general": []} | {label: [] for label in states}
fast = dict(solver="clarabel")  # the SDP backend directly: ~ms per update at n = 2
for s in sizes:
    D = s * np.abs(P)
    rates["general"].append(robustlmi.robust_policy_update(B, K0, P, D, Q, R, **fast).decay_rate)
    for label, x in states.items():
        result = robustlmi.robust_policy_update(B, K0, P, D, Q, R, mode="frequent", x=x, **fast)
        rates[label].append(result.decay_rate)
for label, values in rates.items():
    print(f"{label:28s} alpha at s = {sizes[0]:.4f}: {values[0]:.3f}, "
          f"at s = {sizes[-1]:.3f}: {values[-1]:.3f}")

fig, ax = plt.subplots(figsize=(7, 3.8), layout="constrained")
for (label, values), style in zip(rates.items(), ["-", "--", ":"], strict=True):
    ax.plot(sizes, values, style, lw=2, label=label)
ax.set(xlabel="relative box size $s$  ($D = s\\,|P|$)", ylabel=r"certified decay rate $\alpha$",
       title="general and frequent updates from the same box")
ax.legend()
plt.show()

# %%
# The frequent mode is not uniformly better. Its bounds are sharper *along* the orthant, but
# the LMI of Theorem 2 still asks the matrices built from them to be negative semidefinite in
# every direction, and the elementwise bound :math:`H_i` can cost more than the Young bound of
# Theorem 1. On this plant it certifies a larger rate in the orthant :math:`(+, +)` as the box
# grows, and a smaller one in :math:`(+, -)`.
#
# The orthant caveat
# ------------------
# A frequent-mode certificate says nothing outside its orthant. The check below takes the worst
# matrix of the box (the condition is linear in :math:`P`, so a vertex of the box is the worst
# case) and evaluates :math:`z^T (P A_{cl} + A_{cl}^T P + \alpha P) z` on the unit circle,
# :math:`z = (\cos\theta, \sin\theta)`, for three certified gains. The certificate holds where
# the curve is at or below zero. A quadratic form takes the same value at :math:`z` and
# :math:`-z`, so the mirror orthant :math:`(-, -)` is shaded too. The tighter
# ``alpha_bound="tight"`` option (Lemma 3 applied to :math:`\alpha \Delta P` itself) makes the
# point plain: its rate is certified on the shaded orthants, and it is violated outside.


def worst_case(K, alpha, D, theta):
    """max over the vertices of the box of z^T (P Acl + Acl^T P + alpha P) z on the circle."""
    closed = A - B @ K
    z = np.array([np.cos(theta), np.sin(theta)])
    values = []
    for signs in itertools.product([-1.0, 1.0], repeat=3):
        dP = np.array([[signs[0] * D[0, 0], signs[1] * D[0, 1]],
                       [signs[1] * D[0, 1], signs[2] * D[1, 1]]])
        W = (P + dP) @ closed + closed.T @ (P + dP) + alpha * (P + dP)
        values.append(np.einsum("it,ij,jt->t", z, W, z))
    return np.max(values, axis=0)


D = 0.03 * np.abs(P)
x = np.array([1.0, 1.0])
theta = np.linspace(0, 2 * np.pi, 721)
# a quadratic form is even, f(z) = f(-z): the orthant (+, +) and its mirror (-, -) count alike
in_orthant = np.cos(theta) * np.sin(theta) >= -1e-12
gains = {
    "general": robustlmi.robust_policy_update(B, K0, P, D, Q, R),
    "frequent": robustlmi.robust_policy_update(B, K0, P, D, Q, R, mode="frequent", x=x),
    "frequent, tight": robustlmi.robust_policy_update(B, K0, P, D, Q, R, mode="frequent", x=x,
                                                      alpha_bound="tight"),
}
fig, (ax, zoom) = plt.subplots(1, 2, figsize=(11, 3.8), layout="constrained")
for axis in (ax, zoom):
    axis.axvspan(0, 90, color="0.9", label="orthant of $x = (1, 1)$ and its mirror")
    axis.axvspan(180, 270, color="0.9")
    axis.axhline(0, color="k", lw=0.8)
for (label, result), style in zip(gains.items(), ["-", "--", ":"], strict=True):
    curve = worst_case(result.K, result.decay_rate, D, theta)
    for axis in (ax, zoom):
        axis.plot(np.degrees(theta), curve, style, lw=2,
                  label=f"{label}: $\\alpha$ = {result.decay_rate:.2f}")
    print(f"{label:16s} alpha = {result.decay_rate:.3f}  orthant {result.sign_pattern}  "
          f"worst: inside {curve[in_orthant].max():+.4f}, outside {curve[~in_orthant].max():+.4f}")
ax.set(xlabel=r"direction $\theta$ of $z$ (degrees)", xlim=(0, 360), ylim=(-4, 0.5),
       ylabel=r"$\max_{P} z^T(PA_{cl} + A_{cl}^TP + \alpha P)z$",
       title="where each certificate holds (worst P of the box)")
zoom.set(xlabel=r"direction $\theta$ of $z$ (degrees)", xlim=(90, 180), ylim=(-0.1, 0.05),
         title="zoom: the tight frequent gain outside its orthant")
ax.legend(loc="lower right", fontsize="small")
plt.show()

# %%
# The learning loop and the orthant
# ---------------------------------
# :func:`~robustlmi.learning.learn` with ``mode="frequent"`` collects data one interval at a
# time while a frequent-mode gain is applied. As soon as the state leaves the gain's orthant,
# it replaces the gain by the general-mode update from the same estimate (or by the evaluated
# gain if that is refused), discards the data gathered under the abandoned gain and records
# ``orthant_exit=True``. Here the episodes start in the orthant :math:`(+, -)`, and the closed
# loop carries the state out of it within each episode.

import control

from robustlmi.learning import learn
from robustlmi.options import DataOptions, UpdateOptions
from robustlmi.simulate import PlantEnvironment

starts = np.random.default_rng(1)


def restart(iteration):
    """12 initial states on a circle of radius 3 in the orthant (+, -)."""
    angle = starts.uniform(-np.pi / 2, 0, 12)
    return 3 * np.c_[np.cos(angle), np.sin(angle)]


env = PlantEnvironment(control.ss(A, B, np.eye(2), 0), [3.0, 0.0], measurement_noise=0.002,
                       rng=0)
history = learn(env, K0, Q, R, n_iterations=6, n_intervals=3, T=0.1,
                update_options=UpdateOptions(mode="frequent"),
                data_options=DataOptions(restart=restart))
print("it  status      orthant   left it  K_next            alpha   truly stable")
for r in history.records:
    orthant = "-" if r.sign_pattern is None else str(r.sign_pattern.astype(int).tolist())
    print(f"{r.iteration:2d}  {r.status:10s}  {orthant:8s}  {r.orthant_exit!s:7s}  "
          f"{np.array2string(r.K_next.ravel(), precision=3):16s}  {r.decay_rate:.3f}  "
          f"{r.true_stable}")
