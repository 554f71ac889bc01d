"""Write ``recorded_trajectory.csv``: the recording that *Using your own measurements* analyses.

A digital controller samples a lightly damped two-state plant at 100 Hz, applies
``u = -K y`` (zero-order hold) to the measured state ``y = x + v``, and logs ``t, y, u``.
Six recordings start from states an operator set by hand. The plant matrix ``A`` is used only
here, to simulate; the page that reads the file never sees it. ``recorded_trajectory.json``
keeps what the page may use to *check* its answer: the gain and weights, and the value kernel
that noise-free samples of this loop would determine (the sampled-data loop, with the cost by
the trapezoid rule), next to the continuous-time kernel ``P(K)``.

Run from the repository root::

    python docs/data/recorded_trajectory.py
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy import linalg

A = np.array([[0.0, 1.0], [-2.0, -0.5]])  # hidden from the learner
B = np.array([[0.0], [1.0]])
K = np.array([[1.0, 1.0]])
Q, R = np.eye(2), np.eye(1)
DT, SECONDS, RECORDINGS = 0.01, 8.0, 6
MEASUREMENT_NOISE, PROCESS_NOISE = 0.01, 0.02
HERE = Path(__file__).resolve().parent


def main(seed: int = 2026) -> None:
    rng = np.random.default_rng(seed)
    n, m = B.shape
    block = linalg.expm(np.block([[A, B], [np.zeros((m, n + m))]]) * DT)
    Ad, Bd = block[:n, :n], block[:n, n:]
    rows = []
    for episode in range(RECORDINGS):
        x = 1.5 * rng.standard_normal(n)
        for j in range(int(round(SECONDS / DT)) + 1):
            y = x + MEASUREMENT_NOISE * rng.standard_normal(n)
            u = -K @ y
            rows.append((episode, j * DT, *y, *u))
            x = Ad @ x + Bd @ u + PROCESS_NOISE * np.sqrt(DT) * rng.standard_normal(n) * [0, 1]
    header = "episode,t,x1,x2,u"
    np.savetxt(HERE / "recorded_trajectory.csv", np.array(rows), delimiter=",", header=header,
               comments="", fmt=["%d", "%.2f", "%.6f", "%.6f", "%.6f"])
    # the kernel noise-free samples determine: P = Phi^T P Phi + (dt/2)(M + Phi^T M Phi)
    Phi, M = Ad - Bd @ K, Q + K.T @ R @ K
    P_sampled = linalg.solve_discrete_lyapunov(Phi.T, DT / 2 * (M + Phi.T @ M @ Phi))
    P_continuous = linalg.solve_continuous_lyapunov((A - B @ K).T, -M)
    (HERE / "recorded_trajectory.json").write_text(json.dumps({
        "K": K.tolist(), "B": B.tolist(), "Q": Q.tolist(), "R": R.tolist(), "dt": DT,
        "measurement_noise": MEASUREMENT_NOISE, "process_noise": PROCESS_NOISE, "seed": seed,
        "P_sampled": P_sampled.tolist(), "P_continuous": P_continuous.tolist()}, indent=2))


if __name__ == "__main__":
    main()
