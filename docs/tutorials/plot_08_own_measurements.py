"""
Using your own measurements
===========================

A plant in the field gives samples, not interval data: a log of times, measured states and
applied inputs. This page runs the whole path on such a log, shipped with the docs as
``docs/data/recorded_trajectory.csv``:

1. read the samples;
2. cut them into IRL intervals with
   :func:`~robustlmi.measurements.irl_data_from_samples` (costs, off-policy integrals, and a
   check that the input was ``-K x``);
3. fit the value kernel with its confidence box (the default critic, :ref:`errata E20 <E20>`);
4. ask for a certified update, which is accepted or refused with a stated reason.

The log comes from a digital controller that samples a lightly damped two-state plant at
100 Hz and applies ``u = -K y`` to the measured state ``y``; six recordings start from states
an operator set by hand. It was written by ``docs/data/recorded_trajectory.py``, which is the
only place the plant matrix ``A`` appears. We know ``B``, the gain in force and our weights.
"""

import json
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from robustlmi import fit_value_function, robust_policy_update
from robustlmi.critic import PAPER_CRITIC
from robustlmi.measurements import irl_data_from_samples


def data_directory() -> Path:
    """``docs/data``, found from the working directory (the docs build runs this page from
    ``docs/tutorials``; a reader may run it from the repository root)."""
    for base in (Path.cwd(), *Path.cwd().parents):
        for candidate in (base / "data", base / "docs" / "data"):
            if (candidate / "recorded_trajectory.csv").is_file():
                return candidate
    raise FileNotFoundError("docs/data/recorded_trajectory.csv: run from the repository")


DATA = data_directory()

log = np.genfromtxt(DATA / "recorded_trajectory.csv", delimiter=",", names=True)
known = json.loads((DATA / "recorded_trajectory.json").read_text())
K, B, Q, R = (np.array(known[key]) for key in ("K", "B", "Q", "R"))
t, y, u, recording = log["t"], np.c_[log["x1"], log["x2"]], log["u"], log["episode"]
print(f"{t.size} samples in {np.unique(recording).size} recordings, "
      f"dt = {np.diff(t[:2])[0]:.3g} s")

# %%
# From samples to intervals
# -------------------------
# Each interval of length ``T`` spans ``T / dt + 1`` samples; consecutive intervals share
# their endpoint sample, and intervals never cross from one recording to the next. The cost
# ``∫ x^T Q x + u^T R u dt`` is integrated by the trapezoid rule over the samples (Simpson's
# rule is the other choice). Passing the gain in force marks intervals in which the logged
# input was not ``-K y`` (saturation, probing, an operator's hand); the on-policy critic
# leaves those out.

data = irl_data_from_samples(t, y, u, Q, R, T=0.2, K=K, episodes=recording)
print(f"{len(data)} intervals, {int(data.saturated.sum())} not on the policy u = -K y")

# %%
# The critic's box
# ----------------
# The default critic instruments each interval by the sample one interval before it, which
# removes the bias that measurement noise puts into least squares, and measures the spread of
# the estimate by leaving out one block of intervals at a time. Its joint box holds the whole
# kernel at the stated level. The paper's least-squares box is shown beside it.

estimate = fit_value_function(data.x_start, data.x_end, data.cost)
paper = fit_value_function(data.x_start, data.x_end, data.cost, **PAPER_CRITIC)
for name, fit in (("default", estimate), ("paper", paper)):
    print(f"{name:8s} {fit.estimator}/{fit.covariance}: P_hat = "
          f"{np.array2string(fit.P_hat.ravel()[[0, 1, 3]], precision=4)}, "
          f"radius {np.array2string(fit.D.ravel()[[0, 1, 3]], precision=4)}, "
          f"joint box: {fit.joint}")

# %%
# The update
# ----------
# :func:`~robustlmi.update.robust_policy_update` returns a gain only with a certificate for
# every ``P`` in the box; otherwise it says why not.

result = robust_policy_update(B, K, estimate.P_hat, estimate.D, Q, R)
if result.success:
    print(f"certified: K_next = {np.array2string(result.K, precision=3)}, decay rate "
          f"alpha = {result.decay_rate:.3f}")
else:
    print(f"refused ({result.status}): {result.message}")

# %%
# Checking the answer
# -------------------
# A real log comes with no true ``P``. This one was simulated, so its generator saved the
# kernel that noise-free samples of this loop determine (the sampled-data loop, cost by the
# trapezoid rule) and the continuous-time kernel ``P(K)``; they differ by the 100 Hz sampling.

P_sampled = np.array(known["P_sampled"])
P_continuous = np.array(known["P_continuous"])
for name, fit in (("default", estimate), ("paper", paper)):
    print(f"{name:8s} box covers the sampled-data kernel: {fit.covers(P_sampled)}, "
          f"the continuous-time kernel: {fit.covers(P_continuous)}")

pairs = [(0, 0), (0, 1), (1, 1)]
fig, axes = plt.subplots(1, 3, figsize=(10, 3), layout="constrained")
for ax, (i, j) in zip(axes, pairs, strict=True):
    for offset, (name, fit) in enumerate((("default", estimate), ("paper", paper))):
        ax.errorbar(offset, fit.P_hat[i, j], yerr=fit.D[i, j], fmt="o", capsize=4, label=name)
    ax.axhline(P_sampled[i, j], color="k", lw=1, label="sampled-data kernel")
    ax.set(title=f"$P_{{{i + 1}{j + 1}}}$", xticks=[0, 1], xticklabels=["default", "paper"])
axes[0].legend(fontsize="small")
plt.show()
