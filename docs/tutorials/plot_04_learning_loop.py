"""
The learning loop: robust RL against optimal RL
===============================================

:func:`~robustlmi.learning.learn` repeats *collect → critic → actor*: apply :math:`K_i` for a
window of intervals, fit :math:`\\hat P \\pm D`, update the gain. Three update rules share the
loop, so they can be compared on the same plant and the same noise:

* ``method="robust"``: :func:`~robustlmi.update.robust_policy_update`, a gain only with its
  certificate; a refused update keeps :math:`K_i`;
* ``method="optimal"``: the optimal-RL baseline of Vrabie et al.,
  :math:`K_{i+1} = R^{-1} B^T \\hat P` (:func:`~robustlmi.update.optimal_policy_update`),
  Kleinman's policy iteration driven by data, with no certificate; as published, it runs on
  the paper's least-squares critic (``CriticOptions.paper()``);
* ``method="fixed"``: keep :math:`K_0` (the critic still runs, for diagnostics).

The plant is the 2-state plant of the other tutorials, unstable in open loop, with noisy state
measurements. The two data budgets are those of ``examples/learning_demo.py``: *scarce* (short
intervals, noisier measurements) and *rich* (longer intervals from larger initial states, four
times the episodes and quieter sensors: the default critic's box is honest about measurement
noise, :ref:`errata E20 <E20>`, and needs that much data to certify updates).
``make demo`` runs them over 50 seeds; this page runs one seed of each, in a few seconds.
Because the environment knows its true :math:`A`, every record also carries the true
closed-loop eigenvalues of the gain it produced.
"""

import control
import matplotlib.pyplot as plt
import numpy as np

from robustlmi.learning import learn
from robustlmi.options import CriticOptions, DataOptions, UpdateOptions
from robustlmi.simulate import PlantEnvironment

A = np.array([[0.0, 1.0], [1.0, -1.0]])  # open-loop eigenvalues 0.618 and -1.618
B = np.array([[0.0], [1.0]])
K0 = np.array([[3.0, 2.0]])
Q, R = np.eye(2), np.eye(1)
REGIMES = {  # as in examples/learning_demo.py
    "scarce": dict(measurement_noise=0.05, episodes=10, n_intervals=10, T=0.1, amplitude=2.0),
    "rich": dict(measurement_noise=0.02, episodes=40, n_intervals=6, T=0.2, amplitude=3.0),
}


def run(method, regime, seed=0, n_iterations=8):
    """One learning run: episodes from random states on a circle, noisy measurements."""
    env = PlantEnvironment(control.ss(A, B, np.eye(2), 0), [regime["amplitude"], 0.0],
                           measurement_noise=regime["measurement_noise"], rng=seed)
    starts = np.random.default_rng(10_000 + seed)

    def restart(iteration):
        angle = starts.uniform(0, 2 * np.pi, regime["episodes"])
        return regime["amplitude"] * np.c_[np.cos(angle), np.sin(angle)]

    return learn(env, K0, Q, R, n_iterations=n_iterations, n_intervals=regime["n_intervals"],
                 T=regime["T"], update_options=UpdateOptions(method=method),
                 # optimal RL as published: Kleinman's step on the least-squares estimate
                 critic_options=CriticOptions.paper() if method == "optimal" else CriticOptions(),
                 data_options=DataOptions(restart=restart))


histories = {(name, method): run(method, regime)
             for name, regime in REGIMES.items() for method in ("robust", "optimal")}

for (name, method), history in histories.items():
    bad = [r.iteration for r in history.records if r.accepted and not r.true_stable]
    print(f"{name:6s} {method:8s} accepted {history.n_accepted} of {len(history.records)}, "
          f"destabilising updates at iterations {bad or 'none'}, "
          f"{history.wall_time:.2f} s")

# %%
# What each iteration did
# -----------------------
# Every record says why an update was refused. ``box_not_positive_definite`` means
# :math:`\lambda_{\min}(\hat P) \le \beta`: the box contains matrices that are not positive
# definite, so no Lyapunov certificate is possible (:ref:`errata E8 <E8>`). ``actor_refused`` means
# :math:`\hat P` itself is indefinite. The optimal-RL step uses :math:`\hat P` whatever it is.

for name in REGIMES:
    print(f"\n{name} data")
    print("it  robust status               margin    optimal K_next        max Re eig")
    robust, optimal = histories[(name, "robust")], histories[(name, "optimal")]
    for r, o in zip(robust.records, optimal.records, strict=True):
        print(f"{r.iteration:2d}  {r.status:26s} {r.margin:8.3f}    "
              f"{np.array2string(o.K_next.ravel(), precision=2):20s}  "
              f"{np.max(o.true_eigenvalues.real):+8.3f}")

# %%
# Gain and eigenvalue histories
# -----------------------------
# Left: the gain in force after each iteration (iteration 0 is :math:`K_0`). Right: the largest
# real part of the true closed-loop eigenvalues of that gain; above zero the loop is unstable.
# With scarce data the optimal-RL step follows a noisy :math:`\hat P` and destabilises the
# plant. The robust rule refuses every update that it cannot certify, and keeps the stabilising
# :math:`K_0` meanwhile. With rich data it accepts certified updates, and every accepted gain
# is stable on the true plant.


def gains_and_eigs(history):
    gains = [K0.ravel()] + [r.K_next.ravel() for r in history.records]
    eigs = [np.max(np.linalg.eigvals(A - B @ K0).real)]
    eigs += [np.max(r.true_eigenvalues.real) for r in history.records]
    return np.array(gains), np.array(eigs)


fig, axes = plt.subplots(2, 2, figsize=(10, 6.4), layout="constrained", sharex=True)
for row, name in enumerate(REGIMES):
    for method, style in [("robust", "-o"), ("optimal", "--s")]:
        gains, eigs = gains_and_eigs(histories[(name, method)])
        steps = np.arange(len(eigs))
        axes[row, 0].plot(steps, gains[:, 0], style, color="C0", label=f"{method}: $K_1$")
        axes[row, 0].plot(steps, gains[:, 1], style, color="C1", label=f"{method}: $K_2$")
        axes[row, 1].plot(steps, eigs, style, label=method)
    axes[row, 0].set(ylabel="gain entry", title=f"{name} data: gains")
    axes[row, 1].axhline(0, color="k", lw=0.8)
    axes[row, 1].set(ylabel=r"max Re $\lambda(A - BK)$",
                     title=f"{name} data: true closed-loop eigenvalues")
for ax in axes[1]:
    ax.set_xlabel("iteration")
axes[0, 0].legend(fontsize="small", ncol=2)
axes[0, 1].legend()
plt.show()

# %%
# Reading the comparison honestly
# -------------------------------
# The robust rule is not a better optimiser: when it accepts an update it maximises the
# certified decay rate within the gain bound, not the LQR cost, and with scarce data it simply
# keeps :math:`K_0`. What it buys is that no accepted gain is left without a certificate for
# the whole box. Whether the box covers the true :math:`P` is a statistical matter (see
# :doc:`plot_02_critic`); the records carry ``box_covered`` and ``certificate_residual`` where
# the true plant is known:

for name in REGIMES:
    accepted = [r for r in histories[(name, "robust")].records if r.accepted]
    for r in accepted:
        print(f"{name}: iteration {r.iteration}, alpha = {r.decay_rate:.3f}, box covers the "
              f"true P: {r.box_covered}, certificate residual {r.certificate_residual:+.3f}")
