"""
Quickstart: one certified policy update
=======================================

A plant :math:`\\dot x = A x + B u` is unstable in open loop. The learner knows :math:`B`, not
:math:`A`, and starts from a stabilising gain :math:`K_0` (:math:`u = -K_0 x`, the sign
convention of :func:`control.lqr`). It records integral-RL data under :math:`K_0`, estimates the
value kernel :math:`P` of :math:`K_0` with a confidence box :math:`\\hat P \\pm D`
(:func:`~robustlmi.critic.fit_value_function`), and asks
:func:`~robustlmi.update.robust_policy_update` for a new gain that is certified for every
:math:`P` in that box.

The block below is complete: copied into a fresh Python session it prints the certified gain,
and the LQR gain of the same plant for comparison. LQR needs :math:`A`, which is used here only
for that comparison and for the checks further down.
"""

import control
import numpy as np

import robustlmi
from robustlmi.simulate import collect_irl_data

A = np.array([[0.0, 1.0], [1.0, -1.0]])  # the true plant; the learner never reads A
B = np.array([[0.0], [1.0]])
plant = control.ss(A, B, np.eye(2), 0)
K0 = np.array([[3.0, 2.0]])  # a stabilising initial gain, u = -K0 x
Q, R = np.eye(2), np.eye(1)

# Critic: 12 short trajectories under K0, noisy state measurements, least squares with intervals
rng = np.random.default_rng(0)
data = collect_irl_data(plant, K0, Q, R, T=0.2, n_intervals=5,
                        x0=3 * rng.standard_normal((12, 2)), measurement_noise=0.01, rng=rng)
estimate = robustlmi.fit_value_function(data.x_start, data.x_end, data.cost)

# Actor: a gain certified for the true P of K0, wherever it lies in the box P_hat ± D
# (only B is read from the plant)
result = robustlmi.robust_policy_update(plant, K0, estimate.P_hat, estimate.D, Q, R)
print(result.status, "K_new =", result.K.round(3).tolist(), "alpha =", round(result.decay_rate, 3))

K_lqr, _, _ = control.lqr(A, B, Q, R)  # for comparison only: LQR needs A
print("LQR (knows A): K_lqr =", K_lqr.round(3).tolist())

# %%
# The certificate
# ---------------
# ``result.success`` is True only when the update comes with its certificate. The general mode
# (Theorem 1 of the paper, with the corrections of the :doc:`/errata`) maximises the decay rate
# :math:`\alpha` subject to
#
# .. math::
#     \begin{bmatrix} U & K^T B^T & \beta I \\ B K & -\gamma_2 I & 0 \\
#     \beta I & 0 & -\gamma_1 I \end{bmatrix} \preceq 0, \qquad
#     \begin{bmatrix} \zeta I & K^T \\ K & I \end{bmatrix} \succeq 0,
#
# where :math:`U` is affine in :math:`(K, \alpha, \gamma_1, \gamma_2)` and built from
# :math:`\hat P`, :math:`Q`, :math:`R`, :math:`K_0` and :math:`\beta = \|D\|_2`; :math:`A` never
# appears. If it holds, then for every :math:`P` with :math:`|P - \hat P| \le D` elementwise,
# :math:`V = x^T P x` satisfies :math:`\dot V + \alpha V \le 0` along
# :math:`\dot x = (A - B K_{new}) x`. The result says how the certificate was checked after the
# solve: the decay rate is recomputed exactly for the returned gain, and the assembled LMI's
# largest eigenvalue must not exceed a tolerance tied to the solver's (see
# :doc:`plot_05_solvers`).

assert result.success, result.message
print(result.message)
print(f"decay rate alpha         {result.decay_rate:.4f} (solver: {result.solver_decay_rate:.4f})")
print(f"largest LMI eigenvalue   {result.max_eigenvalue:.2e} <= tolerance {result.verify_tol:.1e}")
print(f"beta = ||D||_2           {result.beta:.4f}")
print(f"lambda_min(P_hat) - beta {result.margin:.4f} (> 0: every P in the box is pos. definite)")
print(f"||K_new||_2              {result.gain_norm:.3f} <= gain bound {result.gain_bound:.3f}")
print(f"solver                   {result.solver}")

# %%
# Check against the truth
# -----------------------
# Here :math:`A` is known, so the claims can be checked. The true value kernel of :math:`K_0`
# solves a Lyapunov equation (:func:`~robustlmi.analysis.value_kernel`). The certificate
# residual is the largest eigenvalue of :math:`P(A - BK) + (A - BK)^T P + \alpha P`; it must be
# :math:`\le 0` when the box covers the true :math:`P`.

from robustlmi import analysis

P_true = analysis.value_kernel(A, B, K0, Q, R)
print("P_hat =\n", estimate.P_hat.round(3), "\nD =\n", estimate.D.round(3))
print("true P =\n", P_true.round(3))
print("box covers the true P:", estimate.covers(P_true))
residual = analysis.certificate_residual(A, B, result.K, P_true, result.decay_rate)
verdict = "holds" if residual <= 0 else "FAILS"
print(f"certificate residual on the true plant: {residual:.3f} (<= 0: the certificate {verdict})")

# %%
# With noisy *measurements*, the regressors themselves are noisy, so the box is not guaranteed
# to cover the true :math:`P` (see :doc:`plot_02_critic`); here the certificate holds on the
# true plant anyway. The robust gain and the LQR gain answer different questions. LQR minimises
# the cost :math:`\int x^T Q x + u^T R u\,dt` and needs :math:`A`. The robust update maximises
# the certified decay rate within the gain bound, from data alone. The table shows the
# trade-off: the robust gain is faster and costs a little more.

print(f"{'gain':>6} {'eigenvalues of A - BK':>36} {'cost trace(P_K)':>16}")
for name, K in [("K0", K0), ("K_new", result.K), ("K_lqr", K_lqr)]:
    eig = np.sort_complex(analysis.closed_loop_eigenvalues(A, B, K))
    cost = np.trace(analysis.value_kernel(A, B, K, Q, R))
    print(f"{name:>6} {np.array2string(eig, precision=3):>36} {cost:16.3f}")

# %%
# The guarantee in one picture
# ----------------------------
# From :math:`x_0 = (1, 0)`, :math:`V(t) = x(t)^T P x(t)` with the true :math:`P` must stay
# below :math:`V(0) e^{-\alpha t}` under the new gain.

import matplotlib.pyplot as plt

t = np.linspace(0, 5, 400)
x0 = np.array([1.0, 0.0])
fig, (ax_x, ax_v) = plt.subplots(1, 2, figsize=(10, 3.6), layout="constrained")
for name, K, style in [("$K_0$", K0, "--"), ("$K_{new}$ (robust)", result.K, "-"),
                       ("$K_{lqr}$", K_lqr, ":")]:
    closed = control.ss(A - B @ K, B, np.eye(2), 0)
    response = control.initial_response(closed, t, x0)
    x = response.states
    ax_x.plot(t, x[0], style, label=name)
    ax_v.semilogy(t, np.einsum("it,ij,jt->t", x, P_true, x), style, label=name)
ax_v.semilogy(t, (x0 @ P_true @ x0) * np.exp(-result.decay_rate * t), "k", lw=0.8,
              label=r"$V(0)\,e^{-\alpha t}$ (certified)")
ax_x.set(xlabel="t", ylabel="$x_1$", title="first state from $x_0 = (1, 0)$")
ax_v.set(xlabel="t", ylabel="$V = x^T P x$", title="value function, true $P$ of $K_0$")
ax_x.legend()
ax_v.legend()
plt.show()
