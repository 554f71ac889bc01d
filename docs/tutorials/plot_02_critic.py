"""
The critic: IRL data, excitation and confidence intervals
=========================================================

The critic estimates the value kernel :math:`P` of the gain :math:`K` in force, from data
alone. Along :math:`u = -K x` the integral-RL Bellman equation (paper Eq. 7, Lemma 1) holds for
every interval of length :math:`T`:

.. math::
    x(t)^T P x(t) - x(t+T)^T P x(t+T) = \\int_t^{t+T} x^T Q x + u^T R u \\; d\\tau .

It is linear in the :math:`p = n(n+1)/2` independent entries of the symmetric :math:`P`, so
every interval gives one row of a linear regression. This page shows how the data are
collected, when they are rich enough (excitation and rank), and how to read the confidence
intervals that :func:`~robustlmi.critic.fit_value_function` returns.
"""

import control
import matplotlib.pyplot as plt
import numpy as np

import robustlmi
from robustlmi import analysis
from robustlmi.critic import PAPER_CRITIC
from robustlmi.exceptions import InsufficientExcitationError
from robustlmi.simulate import collect_irl_data

A = np.array([[0.0, 1.0], [1.0, -1.0]])  # hidden from the learner
B = np.array([[0.0], [1.0]])
plant = control.ss(A, B, np.eye(2), 0)
K0 = np.array([[3.0, 2.0]])
Q, R = np.eye(2), np.eye(1)
P_true = analysis.value_kernel(A, B, K0, Q, R)  # for checking only

# %%
# Collecting IRL data
# -------------------
# :func:`~robustlmi.simulate.collect_irl_data` applies :math:`u = -K x` and records, for each
# interval, the state at both ends and the cost integral. The cost includes :math:`u^T R u`,
# because the actor's Lyapunov identity uses :math:`Q + K^T R K` (:ref:`errata E3 <E3>`). For a
# linear plant without process noise or input limits it is computed exactly, with Van Loan's
# block exponential; otherwise as an extra ODE state. Without noise, the Bellman equation holds
# to rounding error with the true :math:`P`:

data = collect_irl_data(plant, K0, Q, R, T=0.2, n_intervals=5, x0=[[2.0, 0.0], [0.0, 2.0]])
lhs = (np.einsum("ki,ij,kj->k", data.x_start, P_true, data.x_start)
       - np.einsum("ki,ij,kj->k", data.x_end, P_true, data.x_end))
print(f"{len(data)} intervals; max |Bellman residual| = {np.max(np.abs(lhs - data.cost)):.1e}")
print("first rows: x_start, x_end, cost")
for k in range(3):
    print(data.x_start[k].round(4), data.x_end[k].round(4), round(data.cost[k], 5))

# %%
# Excitation and rank
# -------------------
# The regressor row of an interval is :math:`\phi(x(t)) - \phi(x(t+T))`, with the
# half-vectorised basis :math:`\phi(x) = (x_1^2, 2x_1x_2, x_2^2)` (off-diagonal products
# weighted by two, so each coefficient *is* :math:`P_{ij}`; :ref:`errata E1 <E1>`). The rows must
# span all :math:`p` directions. A trajectory that starts on an eigenvector of
# :math:`A - BK_0` stays on that line, and every row is then a multiple of one vector. The
# critic refuses such data and names the state pairs it cannot see:

eigenvector = np.array([1.0, -1.0])  # A - B K0 = [[0, 1], [-2, -3]] has eigenvalue -1 here
poor = collect_irl_data(plant, K0, Q, R, T=0.2, n_intervals=10, x0=eigenvector)
try:
    robustlmi.fit_value_function(poor.x_start, poor.x_end, poor.cost)
except InsufficientExcitationError as error:
    print(f"refused: rank {error.rank} of {error.required_rank}; weak pairs "
          f"{error.weak_directions}")
    print(error)

# %%
# One generic trajectory is already full rank. The condition number of the
# (column-equilibrated) regressor measures how far the data are from the degenerate case;
# several short trajectories from spread-out initial states do better. ``max_condition``
# turns a poorly conditioned regressor into a refusal as well.

rng = np.random.default_rng(1)
single = collect_irl_data(plant, K0, Q, R, T=0.2, n_intervals=60, x0=[2.0, 0.0])
spread = collect_irl_data(plant, K0, Q, R, T=0.2, n_intervals=5,
                          x0=2 * rng.standard_normal((12, 2)))
for label, batch in [("one trajectory from (2, 0)", single), ("12 trajectories", spread)]:
    fit = robustlmi.fit_value_function(batch.x_start, batch.x_end, batch.cost)
    print(f"{label:28s} N = {fit.n_samples:3d}  rank {fit.rank}  "
          f"condition number {fit.condition_number:8.1f}")

# %%
# Reading the confidence intervals
# --------------------------------
# The paper's box first (``**PAPER_CRITIC``; the next section compares it with the default).
# With noise, the least-squares estimate :math:`\hat w = (X^T X)^{-1} X^T Y` (computed by QR)
# comes with a standard error per coefficient. The interval radius of coefficient :math:`j` is
# :math:`q_{1-\theta/2} \sqrt{\tau_j \hat\sigma^2}`, with :math:`\tau_j` the :math:`j`-th
# diagonal entry of :math:`(X^T X)^{-1}` and :math:`\hat\sigma^2 = e^T e/(N - p)`
# (:ref:`errata E2 <E2>`). The radii, placed in a symmetric matrix, form :math:`D`;
# :math:`\beta = \|D\|_2` is the exact worst-case norm of :math:`\Delta P` over the box
# (:ref:`errata E7 <E7>`), and the margin :math:`\lambda_{\min}(\hat P) - \beta` must be
# positive before the actor will use the box (:ref:`errata E8 <E8>`).

rng = np.random.default_rng(0)
noisy = collect_irl_data(plant, K0, Q, R, T=0.2, n_intervals=5,
                         x0=3 * rng.standard_normal((12, 2)), cost_noise=0.01, rng=rng)
estimate = robustlmi.fit_value_function(noisy.x_start, noisy.x_end, noisy.cost, **PAPER_CRITIC)
print(f"{'P_ij':>6} {'estimate':>9} {'radius':>8} {'true':>8} {'covered':>8}")
for (i, j), w, r in zip(robustlmi.critic.basis_pairs(2), estimate.w, estimate.w_radius,
                        strict=True):
    print(f"P_{i + 1}{j + 1:<3d} {w:9.4f} {r:8.4f} {P_true[i, j]:8.4f} "
          f"{abs(w - P_true[i, j]) <= r!s:>8}")
print(f"quantile q = {estimate.quantile:.3f} ({estimate.confidence:.0%}, "
      f"{'joint box' if estimate.joint else 'per coefficient'}; {estimate.estimator}, "
      f"{estimate.covariance} covariance)")
print(f"sigma^2 = {estimate.residual_variance:.2e}, beta = {estimate.beta:.4f}, "
      f"margin = {estimate.margin:.4f}")
print("the whole box covers the true P:", estimate.covers(P_true))

# %%
# The paper's box and the default box
# ------------------------------------
# The paper's intervals are least squares with per-coefficient standard errors: each covers
# its own :math:`P_{ij}` with probability :math:`1 - \theta` when the model of least squares
# holds, so the whole box covers :math:`P` less often, while the certificate needs the *whole*
# box. The library's default (:ref:`errata E20 <E20>`) is a joint box (Bonferroni,
# :math:`\theta/p` each) around an instrumental-variable estimate, with a jackknife over
# blocks of intervals for its spread; ``**PAPER_CRITIC`` gives the paper's box.
#
# The coverage below is measured the classical way: one fixed design (12 trajectories of 5
# intervals from fixed initial states, recorded without noise by
# :func:`~robustlmi.simulate.collect_irl_data`) and 200 fresh draws of the noise, added as
# ``collect_irl_data`` adds it. With noise on the cost integral only, the least-squares model
# holds exactly and the paper's intervals are at their nominal level per coefficient (the
# Monte Carlo error at 200 draws is about ±0.03). With noise on the *measured states*, the
# regressor itself is noisy (errors in variables) and neighbouring intervals share a
# measurement: least squares is biased and its intervals too narrow, which is what the
# default estimate corrects. Twelve short trajectories are little data for a jackknife, so
# read the default's coverage here with that in mind; the safety study measures it over a
# thousand plants.

n_runs, n_intervals = 200, 5
design = collect_irl_data(plant, K0, Q, R, T=0.2, n_intervals=n_intervals,
                          x0=3 * np.random.default_rng(0).standard_normal((12, 2)))


def with_noise(data, rng, measurement=0.0, cost=0.0):
    """A noisy copy of noise-free data: one measurement per sampling instant, as recorded."""
    start = data.x_start.reshape(-1, n_intervals, 2)
    samples = np.concatenate([start, data.x_end.reshape(-1, n_intervals, 2)[:, -1:]], axis=1)
    samples = samples + measurement * rng.standard_normal(samples.shape)
    x_start = samples[:, :-1].reshape(-1, 2)
    x_end = samples[:, 1:].reshape(-1, 2)
    return x_start, x_end, data.cost + cost * rng.standard_normal(data.cost.shape)


noise_models = {"cost noise 0.01": dict(cost=0.01),
                "measurement noise 0.01": dict(measurement=0.01)}
boxes = {"paper, per coefficient": PAPER_CRITIC,
         "paper, joint": {**PAPER_CRITIC, "joint": True},
         "default": {}}
coverage = {}
for name, noise in noise_models.items():
    hits = {box: [] for box in boxes}
    rng = np.random.default_rng(1)
    for _ in range(n_runs):
        x_start, x_end, cost = with_noise(design, rng, **noise)
        for box, options in boxes.items():
            fit = robustlmi.fit_value_function(x_start, x_end, cost, **options)
            each = np.abs(fit.w - P_true[np.triu_indices(2)]) <= fit.w_radius
            hits[box].append(np.r_[each, fit.covers(P_true)])
    coverage[name] = {box: np.mean(hits[box], axis=0) for box in hits}
    for box, rate in coverage[name].items():
        print(f"{name:24s} {box:22s} P11 {rate[0]:.2f}  P12 {rate[1]:.2f}  "
              f"P22 {rate[2]:.2f}  whole box {rate[3]:.2f}")

fig, axes = plt.subplots(1, 2, figsize=(10, 3.4), sharey=True, layout="constrained")
labels = ["$P_{11}$", "$P_{12}$", "$P_{22}$", "whole box"]
for ax, (name, rates) in zip(axes, coverage.items(), strict=True):
    position = np.arange(len(labels))
    for offset, (box, rate) in zip((-0.27, 0.0, 0.27), rates.items(), strict=True):
        ax.bar(position + offset, rate, 0.27, label=box)
    ax.axhline(0.95, color="k", lw=0.8, ls="--")
    ax.set(xticks=position, xticklabels=labels, title=name, ylim=(0, 1.05))
axes[0].set_ylabel(f"coverage over {n_runs} noise draws")
axes[0].legend(loc="lower left")
plt.show()
