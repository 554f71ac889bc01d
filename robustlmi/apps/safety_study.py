r"""Monte Carlo safety study: robust RL against optimal RL on random plants.

:func:`safety_study` runs many short, seeded learning runs on random linear plants whose true
``A`` is known to the study (never to the learner) and counts what went right and wrong:

* accepted robust updates, and refused ones with their reasons;
* accepted robust updates whose true closed loop ``A - B K_{i+1}`` is unstable;
* accepted robust updates whose certificate fails on the true plant: the true value kernel
  ``P`` of ``K_i`` and the true ``A`` must satisfy
  ``P (A - B K_{i+1}) + (A - B K_{i+1})^T P + alpha P ⪯ 0`` (general mode), or the same
  quadratic form must be ``<= 0`` on the orthant of the certificate (frequent mode);
* Kleinman (optimal-RL) updates computed from the *same* critic estimate, and how many of them
  destabilise the true loop;
* how often the interval box ``P_hat ± D`` covered the true ``P``;
* the cost of the final gain against the LQR optimum.

With ``modes`` including ``"direct"`` it also runs the direct design
(:func:`robustlmi.learning.learn` with ``method="direct"``: ``A`` identified from each window
with the ball ``||A - A_hat||_2 <= rho``, a gain and a free Lyapunov matrix ``X`` certified
over the ball; errata E23) on runs of its own, and reports per method and set (see *Methods
side by side* below).

Design of one run
-----------------
The learner follows robust RL (:func:`robustlmi.learning.learn` with ``method="robust"``) for
``n_iterations`` iterations. At every iteration where the critic returned an estimate of a
stabilising gain ``K_i``, the optimal-RL step ``R^{-1} B^T P_hat`` from that same estimate is
also computed and judged on the true plant, but not applied: robust and optimal RL are compared
on identical data, and the learner's trajectory does not depend on the baseline. The plant is
simulated by :class:`ExactLinearEnvironment` (exact transition matrices and cost integrals,
the noise model of :class:`robustlmi.simulate.PlantEnvironment`).

Each run draws (from its own seed):

* ``n`` in ``states`` (default 2 to 6), ``m`` in ``inputs`` (default 1 to 3, at most ``n``);
* a random ``A`` shifted so that its spectral abscissa is uniform in ``[-1, -0.1]`` (stable)
  or ``[0.1, 1]`` (unstable), each with probability 1/2; a random ``B``; the pair is
  controllable;
* ``Q`` and ``R`` diagonal with entries uniform in ``[0.5, 2]``;
* the initial stabilising gain ``K_0 = k K_lqr``, where ``K_lqr`` is the LQR gain for other
  random weights and ``k`` is uniform in ``[0.6, 2]`` (an LQR gain stays stabilising for any
  scaling ``k >= 1/2``); for a stable plant ``K_0 = 0`` with probability 1/4;
* the interval length ``T = 1 / max |lambda(A - B K_0)|`` (``interval_scale``).

The design factors are crossed, not drawn: run ``i`` takes combination ``i mod 32`` of the
update mode (general, frequent; it varies fastest), the box (per-coefficient, as in the paper,
or joint Bonferroni), the noise case (1 to 4) and the sample budget (small, large; slowest).
So every block of 32 consecutive runs is balanced.

Noise cases
-----------
The paper's Table 3 gives (process, measurement) standard deviations of ``(0, 0)``,
``(0, 0.002)``, ``(0.1, 0.1)`` and ``(0.1, 1)`` in mmol/L for the glucose model, whose state
starts :data:`GLUCOSE_STATE_SCALE` ``= 200 mg/dL = 11.1 mmol/L`` from its target, with
1-minute intervals. They are carried over as *relative* levels:

* measurement noise ``sigma_v = (v_glucose / g_0) a``, where ``a`` is the state magnitude
  (initial states are drawn uniformly on the sphere of radius ``a = 1``);
* process noise (added to ``xdot``, held constant over each of the 10 sub-steps of an interval)
  ``sigma_w = (w_glucose T_glucose / g_0) a / T`` with ``T_glucose = 1`` min, so that the
  noise moves the state by the same fraction of its magnitude per interval as in the paper.

So case 2 is a 0.018 % measurement noise, case 3 is 0.9 % on both, case 4 is 0.9 % process
and 9 % measurement noise.

Sample budgets
--------------
Each iteration's data window is made of episodes of ``intervals_per_episode`` (4) intervals,
each episode started from a fresh random state on the sphere of radius ``a``. The number of
episodes is ``ceil(c p / 2)`` with ``p = n (n + 1) / 2`` unknowns and ``c`` the budget factor
(``budgets``, default 3 for "small" and 12 for "large").

Checks on the true plant
------------------------
``P`` is the true value kernel of the gain ``K_i`` the critic evaluated
(:func:`robustlmi.analysis.value_kernel`); ``W = P A_c + A_c^T P + alpha P`` with
``A_c = A - B K_{i+1}``. A certificate *fails* when its normalised violation

.. math:: r = \max_{z \in \mathcal{Z}} \frac{z^T W z}{z^T z} \Big/
          \big(\|P\|_2 (2 \|A_c\|_2 + |\alpha|)\big)

exceeds ``tol`` (default ``1e-7``), with ``Z = R^n`` in general mode and ``Z`` the closed
orthant of the certificate's sign pattern in frequent mode. The orthant maximum is computed
*exactly* by :func:`orthant_max_rayleigh` (enumeration of supports), not by sampling. A
frequent-mode gain is certified only on its orthant: its closed loop may be unstable without
any certificate failing, which is why the learning loop falls back to the general update when
the state leaves the orthant. Destabilising updates are therefore reported per mode.

Methods side by side
--------------------
``modes`` is the study's method factor: the robust modes and ``"direct"``. A direct-design run
has no critic box, so it takes one cell per noise case and budget (its ``box`` is ``"ball"``);
with ``modes=("general", "frequent", "direct")`` a block has ``(2 * 2 + 1) * 4 * 2 = 40``
runs, and each (method, set) cell gets the same number of runs. The robust keys of the report
(``robust_*``, ``by_mode``, ``by_box``, ``cost``, ...) count the robust runs only, so their
meaning does not change. The direct design's certificate is checked on the true plant with
its *own* kernel ``P = X^{-1}`` (:func:`direct_certificate_violation`, the normalisation
above and the same ``tol``): ``W = P (A - B K_{i+1}) + (A - B K_{i+1})^T P + alpha P``, which
is congruent to ``(A - B K_{i+1}) X + X (A - B K_{i+1})^T + alpha X``. The certificate is
proved for every ``A`` of the ball, so it can fail only when the ball misses the true ``A``;
"covered" for the direct design means ``||A - A_hat||_2 <= rho``. The environment records
``x_integral`` and the applied input exactly (:func:`exponential_integral`), which the
identification needs.

Running on a cluster
--------------------
The runs are independent and are dispatched by :func:`robustlmi.apps.runner.run_journaled`:
in this process (``n_jobs=1``), on joblib workers, or on a Dask or Ray cluster. With ``out``,
every finished run is appended to ``out/runs.jsonl`` as it finishes, so SIGINT, a killed worker
or a crash loses nothing, and ``resume=True`` (``--resume``) runs only the missing runs; a run
that raises is recorded with its error and the others go on::

    from robustlmi.apps.safety_study import safety_study

    # a local Dask cluster of two worker processes, or a scheduler (workers need robustlmi)
    report = safety_study(runs=1000, n_jobs=2, backend="dask", out="out/study")
    report = safety_study(runs=100_000, backend="dask", scheduler="tcp://scheduler:8786",
                          out="out/study")
    report = safety_study(runs=100_000, backend="ray", scheduler="auto", out="out/study")

Each run is seeded by ``numpy.random.SeedSequence(seed, spawn_key=(i,))`` and the report is
computed over the runs in index order, so it does not depend on the backend, the number of
workers, the order in which runs finish or an interrupt and resume (up to floating-point
differences between machines' BLAS libraries).

Command line::

    python -m robustlmi.apps.safety_study --runs 1000 --jobs 2 --out out/study
    python -m robustlmi.apps.safety_study --runs 1000 --modes general frequent direct
    python -m robustlmi.apps.safety_study --runs 1000 --jobs 2 --backend dask --out out/study
    python -m robustlmi.apps.safety_study --runs 1000 --jobs 2 --out out/study --resume

References
----------
Ngo & Godtliebsen, *Data-Driven Robust Control Using Reinforcement Learning*, Table 3
(noise cases) and Section 3 (robust against optimal RL).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
import time
from collections import Counter
from collections.abc import Sequence
from itertools import combinations
from pathlib import Path

import numpy as np
from scipy import linalg

from robustlmi import analysis
from robustlmi._linalg import integral_gramian
from robustlmi._optional import import_optional
from robustlmi._validation import as_float_array, as_matrix, as_symmetric
from robustlmi.apps.reporting import results_fragment_header
from robustlmi.apps.runner import (
    BACKENDS,
    JOURNAL_NAME,
    RunJournal,
    add_resume_argument,
    run_journaled,
)
from robustlmi.exceptions import (
    InvalidInputError,
    RobustLMIError,
    ShapeError,
    StudyInterruptedError,
)
from robustlmi.intervals import sign_pattern
from robustlmi.learning import fallback_update, learn
from robustlmi.models.glucose import UNCERTAINTY_CASES
from robustlmi.options import CriticOptions, DataOptions, UpdateOptions
from robustlmi.simulate import IRLData, SimulatedEnvironment
from robustlmi.update import optimal_policy_update

__all__ = [
    "GLUCOSE_NOISE_CASES",
    "GLUCOSE_STATE_SCALE",
    "GLUCOSE_INTERVAL",
    "REQUIRED_KEYS",
    "NUMERICAL_COVER_RTOL",
    "STUDY_MODES",
    "noise_levels",
    "orthant_max_rayleigh",
    "certificate_violation",
    "direct_certificate_violation",
    "exponential_integral",
    "ExactLinearEnvironment",
    "RunSpec",
    "make_run",
    "run_one",
    "safety_study",
    "summarize",
    "plot_summary",
    "format_summary",
    "method_table",
    "main",
]

#: The paper's Table 3 (the one table, :data:`robustlmi.models.glucose.UNCERTAINTY_CASES`):
#: (process, measurement) noise standard deviations per case, read here in mmol/L.
GLUCOSE_NOISE_CASES: dict[int, tuple[float, float]] = {
    case.number: (case.process_noise_std, case.measurement_noise_std)
    for case in UNCERTAINTY_CASES.values()
}

#: Magnitude of the glucose state the noise is relative to: the fasting scenario starts at
#: 290 mg/dL against a 90 mg/dL target, a deviation of 200 mg/dL = 200 / 18.016 mmol/L.
GLUCOSE_STATE_SCALE = 200.0 / 18.016

#: Interval length of the paper's glucose study, minutes.
GLUCOSE_INTERVAL = 1.0

#: Keys every report of :func:`safety_study` carries (its documented contract).
REQUIRED_KEYS = (
    "runs",
    "robust_accepted_updates",
    "robust_rejected_updates",
    "robust_destabilizing_updates",
    "robust_certificate_failures_covered",
    "optimal_destabilizing_updates",
    "box_coverage",
)

#: Relative slack of the "covered up to rounding" test (noise-free data give boxes of
#: rounding size, which the true P, itself computed in floating point, misses about half the
#: time).
NUMERICAL_COVER_RTOL = 1e-9

_MODES = ("general", "frequent")
#: Every robust mode a study may cross; vertex mode needs ``n <= 4`` (its box vertices).
_ALL_MODES = ("general", "frequent", "vertex", "entrywise")
#: The direct design (:func:`robustlmi.direct.direct_policy_update`), a level of the same
#: factor: its runs do not cross the box factor (its set is the identified ball).
_DIRECT = "direct"
#: Every level of the study's method factor (``modes``).
STUDY_MODES = _ALL_MODES + (_DIRECT,)
#: The ``box`` of a direct-design run: the spectral ball of the identified ``A``.
_DIRECT_SET = "ball"
_VERTEX_MAX_STATES = 4
_BOXES = ("per_coefficient", "joint")


def noise_levels(case: int, *, scale: float = 1.0, T: float = GLUCOSE_INTERVAL):
    """Process and measurement noise of a Table-3 case, relative to a plant's state magnitude.

    Parameters
    ----------
    case : {1, 2, 3, 4}
        Uncertainty case of the paper's Table 3.
    scale : float, optional
        State magnitude ``a`` of the plant (default 1).
    T : float, optional
        Interval length of the plant's learning data (default 1, the glucose study's minute).

    Returns
    -------
    process, measurement : float
        ``sigma_w = (w / g_0) * a * T_glucose / T`` and ``sigma_v = (v / g_0) * a``, with
        ``(w, v)`` the case's glucose values and ``g_0 =`` :data:`GLUCOSE_STATE_SCALE`.

    Raises
    ------
    InvalidInputError
        For an unknown case or a non-positive ``scale`` or ``T``.

    Examples
    --------
    >>> w, v = noise_levels(4)
    >>> round(w, 5), round(v, 5)
    (0.00901, 0.09008)
    """
    if case not in GLUCOSE_NOISE_CASES:
        raise InvalidInputError(f"case must be one of {sorted(GLUCOSE_NOISE_CASES)}, got {case}")
    if not (scale > 0 and T > 0):
        raise InvalidInputError("scale and T must be > 0")
    w, v = GLUCOSE_NOISE_CASES[case]
    process = (w / GLUCOSE_STATE_SCALE) * scale * GLUCOSE_INTERVAL / T
    return process, (v / GLUCOSE_STATE_SCALE) * scale


# ---------------------------------------------------------------------- certificate checks
def orthant_max_rayleigh(W, s=None) -> float:
    r"""Exact ``max z^T W z / z^T z`` over the closed orthant ``{z : s_i z_i >= 0}``.

    Parameters
    ----------
    W : array_like, shape (n, n)
        Symmetric matrix.
    s : array_like, shape (n,), optional
        Sign pattern (``±1``) of the orthant; default all ``+1``. ``None`` or the output of
        :func:`robustlmi.intervals.sign_pattern`.

    Returns
    -------
    float
        The maximum of the Rayleigh quotient on the orthant; it is ``<= 0`` iff ``-W`` is
        copositive on that orthant.

    Raises
    ------
    ShapeError
        If ``W`` is not square or ``s`` has the wrong length.
    InvalidInputError
        If ``n > 16`` (the enumeration has ``2^n - 1`` supports).

    Notes
    -----
    With ``z = S y``, ``S = diag(s)``, the problem is ``max y^T (S W S) y`` over ``y >= 0``,
    ``|y| = 1``. At a maximiser with support ``J`` the KKT conditions make ``y_J > 0`` an
    eigenvector of the principal submatrix ``(S W S)_JJ`` for the maximal value; on a support
    of minimal size that eigenvalue is simple (otherwise its eigenspace would hold a
    non-negative vector of smaller support), so the eigenvector is found by ``eigh`` up to
    sign. Every candidate ``max(±v, 0)`` is feasible, hence the maximum over candidates is the
    exact maximum. Cost ``O(2^n n^3)``; exact in the sense of floating-point ``eigh``.

    Examples
    --------
    >>> import numpy as np
    >>> W = np.array([[-1.0, 2.0], [2.0, -1.0]])   # z^T W z > 0 only where z1 z2 > 0
    >>> round(orthant_max_rayleigh(W, [1, 1]), 12), round(orthant_max_rayleigh(W, [1, -1]), 12)
    (1.0, -1.0)
    """
    W = as_matrix("W", W)
    n = W.shape[0]
    if W.shape != (n, n):
        raise ShapeError(f"W must be square, got {W.shape}")
    if n > 16:
        raise InvalidInputError(f"orthant_max_rayleigh enumerates 2^n supports; n = {n} > 16")
    s = np.ones(n) if s is None else np.where(as_float_array("s", s, ndim=1) >= 0, 1.0, -1.0)
    if s.shape != (n,):
        raise ShapeError(f"s must have shape ({n},), got {s.shape}")
    M = 0.5 * (W + W.T) * np.outer(s, s)
    best = -np.inf
    for size in range(1, n + 1):
        # every support of this size at once: a stack of principal submatrices, one eigh
        supports = np.array(list(combinations(range(n), size)))
        subs = M[supports[:, :, None], supports[:, None, :]]
        vectors = np.linalg.eigh(subs)[1]
        candidates = np.concatenate([np.clip(vectors, 0.0, None), np.clip(-vectors, 0.0, None)],
                                    axis=2)
        norms = np.einsum("cik,cik->ck", candidates, candidates)
        keep = norms > 0.25  # a candidate of a true maximiser keeps its unit norm
        if not np.any(keep):
            continue
        values = np.einsum("cik,cij,cjk->ck", candidates, subs, candidates)
        best = max(best, float((values[keep] / norms[keep]).max()))
    return best


def certificate_violation(A, B, K, K_next, Q, R, alpha: float, sign_pattern=None) -> float:
    r"""Normalised violation of a policy-update certificate on the true plant.

    Parameters
    ----------
    A, B : array_like
        True plant, ``(n, n)`` and ``(n, m)``.
    K : array_like, shape (m, n)
        The stabilising gain ``K_i`` whose value kernel the critic estimated.
    K_next : array_like, shape (m, n)
        The certified gain ``K_{i+1}``.
    Q, R : array_like
        Cost weights.
    alpha : float
        Certified decay rate.
    sign_pattern : array_like, shape (n,), optional
        For a frequent-mode certificate, its orthant; ``None`` for a general-mode one.

    Returns
    -------
    float
        ``max z^T W z / z^T z`` over ``R^n`` (or the orthant), divided by
        ``||P||_2 (2 ||A - B K_next||_2 + |alpha|)``, with ``P`` the true value kernel of ``K``
        and ``W = P (A - B K_next) + (A - B K_next)^T P + alpha P``. The certificate holds on
        the true plant iff this is ``<= 0`` (up to rounding).

    Raises
    ------
    InvalidInputError
        If ``K`` does not stabilise ``(A, B)``: the theorems assume it does.

    Examples
    --------
    >>> import numpy as np
    >>> A = np.array([[0.0, 1.0], [1.0, -1.0]]); B = np.array([[0.0], [1.0]])
    >>> K = np.array([[3.0, 2.0]])
    >>> certificate_violation(A, B, K, K, np.eye(2), np.eye(1), 0.1) < 0
    True
    """
    A = as_matrix("A", A)
    B = as_matrix("B", B, (A.shape[0], None))
    K_next = as_matrix("K_next", K_next, (B.shape[1], A.shape[0]))
    P = analysis.value_kernel(A, B, K, Q, R)
    return _normalised_violation(P, A - B @ K_next, alpha, sign_pattern)


def _normalised_violation(P, closed, alpha, sign_pattern=None) -> float:
    """``max z^T W z / z^T z`` (all of ``R^n`` or an orthant) over
    ``||P||_2 (2 ||closed||_2 + |alpha|)``, ``W = P closed + closed^T P + alpha P``."""
    W = P @ closed + closed.T @ P + float(alpha) * P
    W = 0.5 * (W + W.T)
    if sign_pattern is None:
        value = float(np.linalg.eigvalsh(W)[-1])
    else:
        value = orthant_max_rayleigh(W, sign_pattern)
    scale = np.linalg.norm(P, 2) * (2.0 * np.linalg.norm(closed, 2) + abs(float(alpha)))
    return float(value / max(float(scale), np.finfo(float).tiny))


def direct_certificate_violation(A, B, K_next, P, alpha: float) -> float:
    r"""Normalised violation of a direct-design certificate on the true plant.

    Parameters
    ----------
    A, B : array_like
        True plant, ``(n, n)`` and ``(n, m)``.
    K_next : array_like, shape (m, n)
        The certified gain.
    P : array_like, shape (n, n)
        The certificate's own Lyapunov kernel ``P = X^{-1}``
        (:attr:`robustlmi.learning.IterationRecord.lyapunov`), positive definite.
    alpha : float
        Certified decay rate.

    Returns
    -------
    float
        ``lambda_max(W) / (||P||_2 (2 ||A - B K_next||_2 + |alpha|))`` with
        ``W = P (A - B K_next) + (A - B K_next)^T P + alpha P``: the normalisation of
        :func:`certificate_violation`, so one ``tol`` serves both. By congruence with
        ``X = P^{-1}``, ``W ⪯ 0`` iff ``(A - B K_next) X + X (A - B K_next)^T + alpha X ⪯ 0``.
        The certificate holds on the true plant iff this is ``<= 0`` (up to rounding); it is
        proved for every ``A`` of the identified ball (errata E23), so it can fail only when
        the ball misses the true ``A``.

    Raises
    ------
    ShapeError
        If the shapes disagree.
    InvalidInputError
        If ``P`` is not symmetric positive definite.

    Examples
    --------
    >>> import numpy as np
    >>> A, B = np.array([[1.0]]), np.array([[1.0]])   # A - B K = -2: Vdot = -4 V
    >>> direct_certificate_violation(A, B, [[3.0]], [[1.0]], 3.9) < 0
    True
    >>> direct_certificate_violation(A, B, [[3.0]], [[1.0]], 4.1) > 0
    True
    """
    A = as_matrix("A", A)
    n = A.shape[0]
    B = as_matrix("B", B, (n, None))
    K_next = as_matrix("K_next", K_next, (B.shape[1], n))
    P = as_symmetric("P", P, n, psd="pd")
    return _normalised_violation(P, A - B @ K_next, alpha)


# ---------------------------------------------------------------------- environment
def exponential_integral(F, h: float) -> tuple[np.ndarray, np.ndarray]:
    r"""``(e^{F h}, ∫_0^h e^{F s} ds)`` for a square ``F``, by Van Loan's block exponential.

    Parameters
    ----------
    F : array_like, shape (n, n)
        Square matrix.
    h : float
        Horizon, ``>= 0``.

    Returns
    -------
    transition, integral : ndarray, shape (n, n)
        ``Phi_h = e^{F h}`` and ``S_h = ∫_0^h e^{F s} ds``.

    Raises
    ------
    ShapeError
        If ``F`` is not square.
    InvalidInputError
        If ``h`` is negative or not finite.

    Notes
    -----
    ``expm([[F, I], [0, 0]] tau) = [[Phi_tau, S_tau], [0, I]]`` (Van Loan, 1978). As in
    :func:`robustlmi._linalg.integral_gramian`, the block is evaluated on
    ``tau = h / 2^k`` with ``||F||_1 tau <= 1/2`` and doubled back up exactly,
    ``S_{2 tau} = S_tau + Phi_tau S_tau`` (split ``∫_0^{2 tau}`` at ``tau``),
    ``Phi_{2 tau} = Phi_tau^2``. For ``xdot = F x`` the integral ``∫_0^h x ds`` is
    ``S_h x(0)``; for the study's augmented system ``[x; w]`` with ``w`` held over the
    sub-step, its first ``n`` rows give ``∫ x ds`` under zero-order-hold process noise.

    References
    ----------
    C. F. Van Loan, "Computing integrals involving the matrix exponential", *IEEE TAC*
    23(3), 1978.

    Examples
    --------
    >>> import numpy as np
    >>> Phi, S = exponential_integral([[-2.0]], 1.0)   # (1 - e^{-2}) / 2
    >>> bool(np.isclose(S[0, 0], (1 - np.exp(-2.0)) / 2, rtol=1e-14))
    True
    """
    F = as_matrix("F", F)
    n = F.shape[0]
    if F.shape != (n, n):
        raise ShapeError(f"F must be square, got {F.shape}")
    h = float(h)
    if not (np.isfinite(h) and h >= 0):
        raise InvalidInputError(f"h must be a finite number >= 0, got {h!r}")
    size = float(np.linalg.norm(F, 1)) * h
    doublings = int(math.ceil(math.log2(size / 0.5))) if size > 0.5 else 0
    block = np.zeros((2 * n, 2 * n))
    block[:n, :n] = F
    block[:n, n:] = np.eye(n)
    expo = linalg.expm(block * (h / 2.0**doublings))
    transition, integral = expo[:n, :n], expo[:n, n:]
    for _ in range(doublings):
        integral = integral + transition @ integral
        transition = transition @ transition
    return transition, integral


class ExactLinearEnvironment(SimulatedEnvironment):
    """A linear plant under ``u = -K x`` with zero-order-hold process noise, propagated exactly.

    The study's environment. Its noise model is that of
    :class:`robustlmi.simulate.PlantEnvironment` (process noise added to ``xdot`` and redrawn
    every sub-step, measurement noise on the recorded states only), and the random numbers are
    drawn in the same order, so with the same seed both give the same data: this class to
    rounding, ``PlantEnvironment`` to its ODE tolerance. Two reasons for a separate class:

    * ``PlantEnvironment`` integrates process noise with ``solve_ivp`` (about 1 ms per
      sub-step); here each sub-step is one product with the exact transition matrix of the
      augmented system ``d/dt [x; w] = [[A - B K, I], [0, 0]] [x; w]``;
    * ``PlantEnvironment``'s exact (noise-free) path for more than 12 states computes the cost
      Gramian with one Van Loan block exponential over the whole interval, which loses all
      accuracy once ``|lambda(A - B K)| T`` exceeds about 10 (costs even come out negative);
      this class uses the scaled-and-doubled form of :meth:`_propagators` for every size.
      See ``docs/safety.md``, *Issues found by these tests*, item 1.

    Like ``PlantEnvironment`` it records ``x_integral`` (``∫ x dt`` of the true state over each
    interval) and ``u_applied`` (the mean applied input, ``-K x_integral / T`` since
    ``u = -K x`` exactly), which the identification of ``A`` needs: each sub-step adds
    ``[I 0] ∫_0^h e^{F s} ds [x; w]`` (:func:`exponential_integral`), exact for the held
    process noise ``w``.

    Parameters
    ----------
    A, B : array_like
        True plant matrices, ``(n, n)`` and ``(n, m)``.
    x0 : array_like, shape (n,)
        Initial state.
    process_noise, measurement_noise : float, optional
        Standard deviations (see :class:`~robustlmi.simulate.PlantEnvironment`).
    rng : numpy.random.Generator or int, optional
        Noise source.
    substeps : int, optional
        Sub-steps per interval; the process noise is redrawn at each (default 10).

    Attributes
    ----------
    B, true_A : ndarray
        Known input matrix and the hidden ``A`` (for evaluation only).
    gains_applied : list of ndarray
        The gain of every :meth:`run` call, in order (lets a study check that a data window
        was collected under one gain).

    Notes
    -----
    Sign changes are detected at the sub-step ends, as in ``PlantEnvironment``'s exact path.

    Examples
    --------
    >>> import numpy as np
    >>> env = ExactLinearEnvironment([[0.0, 1.0], [-1.0, -1.0]], [[0.0], [1.0]], [1.0, 0.0],
    ...                              process_noise=0.01, rng=0)
    >>> data = env.run([[1.0, 1.0]], 5, 0.1, np.eye(2), np.eye(1))
    >>> data.x_start.shape, bool(np.all(data.cost > 0)), data.x_integral.shape
    ((5, 2), True, (5, 2))
    """

    def __init__(self, A, B, x0, *, process_noise: float = 0.0, measurement_noise: float = 0.0,
                 rng=None, substeps: int = 10) -> None:
        self.true_A = as_matrix("A", A)
        n = self.true_A.shape[0]
        self.B = as_matrix("B", B, (n, None))
        if self.true_A.shape != (n, n):
            raise ShapeError(f"A must be square, got {self.true_A.shape}")
        self.process_noise = float(process_noise)
        self.measurement_noise = float(measurement_noise)
        if self.process_noise < 0 or self.measurement_noise < 0:
            raise InvalidInputError("noise standard deviations must be non-negative")
        if int(substeps) < 1:
            raise InvalidInputError(f"substeps must be >= 1, got {substeps}")
        self.substeps = int(substeps)
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self._cache: dict = {}
        self.gains_applied: list[np.ndarray] = []
        self._t = 0.0
        self._x = as_float_array("x0", x0, ndim=1).copy()
        if self._x.shape != (n,):
            raise ShapeError(f"x0 must have shape ({n},), got {self._x.shape}")
        self._measured = self._measure(self._x)

    def _measure(self, x):
        if self.measurement_noise > 0:
            return x + self.measurement_noise * self.rng.standard_normal(x.shape)
        return x.copy()

    def _propagators(self, K, Q, R, h):
        """Transition, cost Gramian and state integral of one sub-step of the augmented system
        ``[x; w]`` (:func:`robustlmi._linalg.integral_gramian` and
        :func:`exponential_integral`: Van Loan on a short sub-step, doubled)."""
        key = (K.tobytes(), Q.tobytes(), R.tobytes(), h)
        if key not in self._cache:
            n = self.true_A.shape[0]
            F = np.zeros((2 * n, 2 * n))
            F[:n, :n] = self.true_A - self.B @ K
            F[:n, n:] = np.eye(n)
            weight = np.zeros((2 * n, 2 * n))
            weight[:n, :n] = Q + K.T @ R @ K
            transition, gramian = integral_gramian(F, weight, h)
            self._cache = {key: (transition[:n], gramian, exponential_integral(F, h)[1][:n])}
        return self._cache[key]

    def run(self, K, n_intervals: int, T: float, Q, R) -> IRLData:
        """Apply ``u = -K x`` for ``n_intervals`` intervals of length ``T`` and record them.

        Parameters
        ----------
        K : array_like, shape (m, n)
        n_intervals : int
        T : float
        Q, R : array_like
            Cost weights of the integral ``x^T Q x + u^T R u``.

        Returns
        -------
        IRLData
        """
        K, n_intervals, T, Q, R = self._run_arguments(K, n_intervals, T, Q, R)
        n = self.B.shape[0]
        h = T / self.substeps
        transition, gramian, integral = self._propagators(K, Q, R, h)
        self.gains_applied.append(K.copy())
        rows = []
        for _ in range(int(n_intervals)):
            measured_start = self._measured
            s0 = sign_pattern(self._x)
            cost, changed, z, x_integral = 0.0, False, self._x, np.zeros(n)
            for _ in range(self.substeps):
                w = self.process_noise * self.rng.standard_normal(n)
                augmented = np.concatenate([z, w])
                cost += float(augmented @ gramian @ augmented)
                x_integral = x_integral + integral @ augmented
                z = transition @ augmented
                changed = changed or bool(np.any(np.where(z >= 0, 1.0, -1.0) != s0))
            self._x = z
            self._measured = self._measure(z)
            rows.append((measured_start, self._measured, cost, self._t, changed, x_integral))
            self._t += float(T)
        starts, ends, costs, times, changed, integrals = (np.array(c) for c in zip(*rows,
                                                                                     strict=True))
        # u = -K x exactly (no saturation, no probing): its mean is -K ∫x dt / T
        return IRLData(starts, ends, costs, times, float(T), np.zeros(len(rows), dtype=bool),
                       changed.astype(bool), u_applied=-integrals @ K.T / float(T),
                       x_integral=integrals)


# ---------------------------------------------------------------------- one run
class RunSpec:
    """Everything that defines one run of the study (drawn by :func:`make_run`).

    Attributes
    ----------
    index, seed : int
        Run index and study seed; the run's randomness is ``SeedSequence(seed, (index,))``.
    n, m : int
        States and inputs.
    stable : bool
        Whether ``A`` is Hurwitz (open-loop stable).
    A, B, Q, R, K0 : ndarray
        Plant, weights and initial stabilising gain.
    mode : {"general", "frequent", "vertex", "entrywise", "direct"}
        Robust update mode, or ``"direct"`` for the direct design.
    box : {"per_coefficient", "joint", "ball"}
        The critic's box; ``"ball"`` for a direct-design run (its set for ``A``).
    noise_case : int
    process_noise, measurement_noise : float
    budget : float
        Budget factor ``c``; ``episodes * intervals_per_episode >= c p``.
    episodes, intervals_per_episode : int
    T : float
    """

    def __init__(self, **fields) -> None:
        self.__dict__.update(fields)

    def describe(self) -> dict:
        """The scalar design fields, JSON-serialisable."""
        keys = ("index", "n", "m", "stable", "mode", "box", "noise_case", "process_noise",
                "measurement_noise", "budget", "episodes", "intervals_per_episode", "T")
        return {k: (v.item() if isinstance(v, np.generic) else v)
                for k, v in ((k, getattr(self, k)) for k in keys)}


def _design(modes, boxes, noise_cases, budgets):
    """The crossed factor levels; the mode varies fastest, then the box, case and budget.

    The direct design has no critic box: it takes one cell per case and budget (with the
    first box, its box named ``"ball"``), so a block has ``(r b + d) c g`` runs for ``r``
    robust modes, ``b`` boxes, ``d`` (0 or 1) direct, ``c`` cases and ``g`` budgets.
    """
    return [(mode, _DIRECT_SET if mode == _DIRECT else box, case, budget)
            for budget, case, box, mode in itertools.product(budgets, noise_cases, boxes, modes)
            if mode != _DIRECT or box == boxes[0]]


def _random_plant(rng, n, m, stable):
    while True:
        A = rng.standard_normal((n, n)) / math.sqrt(n)
        target = -rng.uniform(0.1, 1.0) if stable else rng.uniform(0.1, 1.0)
        A = A + (target - np.max(np.linalg.eigvals(A).real)) * np.eye(n)
        B = rng.standard_normal((n, m)) / math.sqrt(n)
        ctrb = np.hstack([np.linalg.matrix_power(A, k) @ B for k in range(n)])
        sv = np.linalg.svd(ctrb, compute_uv=False)
        if sv[-1] > 1e-3 * sv[0]:
            return A, B


def make_run(index: int, seed: int = 0, *, states=(2, 6), inputs=(1, 3), modes=_MODES,
             boxes=_BOXES, noise_cases=(1, 2, 3, 4), budgets=(3.0, 12.0),
             intervals_per_episode: int = 4, interval_scale: float = 1.0) -> RunSpec:
    """Draw the plant, gain, noise and budget of run ``index`` (deterministic in ``seed``).

    Parameters
    ----------
    index : int
        Run index; the crossed design factors are combination ``index mod (number of
        combinations)``.
    seed : int, optional
        Study seed.
    states, inputs : tuple of int, optional
        Inclusive ranges of ``n`` and ``m`` (``m <= n``).
    modes, boxes, noise_cases, budgets : sequence, optional
        Levels of the crossed design factors.
    intervals_per_episode : int, optional
        Intervals per episode (default 4: the default critic instruments each interval by
        the measurement one interval earlier, so the first interval of an episode only
        instruments; errata E20).
    interval_scale : float, optional
        ``T = interval_scale / max |lambda(A - B K_0)|`` (default 1).

    Returns
    -------
    RunSpec

    Raises
    ------
    InvalidInputError
        For a range of ``n`` outside ``[1, 16]`` or of ``m`` below 1, an empty factor, a
        non-positive budget, ``intervals_per_episode < 1`` or ``interval_scale <= 0``.

    Examples
    --------
    >>> spec = make_run(3, seed=1)
    >>> spec.n in range(2, 7) and 1 <= spec.m <= min(3, spec.n)
    True
    >>> bool(np.allclose(make_run(3, seed=1).A, spec.A))
    True
    """
    if not (1 <= states[0] <= states[1] <= 16 and 1 <= inputs[0] <= inputs[1]):
        raise InvalidInputError(f"bad ranges states={states}, inputs={inputs}")
    if not (modes and boxes and noise_cases and budgets) or min(budgets) <= 0:
        raise InvalidInputError("every design factor needs a level, and budgets must be > 0")
    if int(intervals_per_episode) < 1 or not interval_scale > 0:
        raise InvalidInputError("intervals_per_episode must be >= 1 and interval_scale > 0")
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(int(index),)))
    design = _design(modes, boxes, noise_cases, budgets)
    mode, box, case, budget = design[int(index) % len(design)]
    n = int(rng.integers(states[0], states[1] + 1))
    m = int(rng.integers(inputs[0], min(inputs[1], n) + 1))
    stable = bool(rng.random() < 0.5)
    A, B = _random_plant(rng, n, m, stable)
    Q = np.diag(rng.uniform(0.5, 2.0, n))
    R = np.diag(rng.uniform(0.5, 2.0, m))
    Qw = np.diag(rng.uniform(0.2, 5.0, n))
    Rw = np.diag(rng.uniform(0.2, 5.0, m))
    X = linalg.solve_continuous_are(A, B, Qw, Rw)
    K0 = rng.uniform(0.6, 2.0) * np.linalg.solve(Rw, B.T @ X)
    if stable and rng.random() < 0.25:
        K0 = np.zeros((m, n))
    if not analysis.is_stabilizing(A, B, K0):  # pragma: no cover - LQR gain margin [1/2, inf)
        raise RuntimeError("internal error: the initial gain does not stabilise the plant")
    T = interval_scale / float(np.max(np.abs(np.linalg.eigvals(A - B @ K0))))
    process, measurement = noise_levels(case, scale=1.0, T=T)
    p = n * (n + 1) // 2
    episodes = int(math.ceil(budget * p / intervals_per_episode))
    return RunSpec(index=int(index), seed=int(seed), n=n, m=m, stable=stable, A=A, B=B, Q=Q,
                   R=R, K0=K0, mode=mode, box=box, noise_case=int(case),
                   process_noise=float(process), measurement_noise=float(measurement),
                   budget=float(budget), episodes=episodes,
                   intervals_per_episode=int(intervals_per_episode), T=T)


def _environment(spec: RunSpec, rng) -> ExactLinearEnvironment:
    x0 = np.zeros(spec.n)
    x0[0] = 1.0
    return ExactLinearEnvironment(spec.A, spec.B, x0, process_noise=spec.process_noise,
                                  measurement_noise=spec.measurement_noise, rng=rng)


def _reason(record) -> str:
    """A short refusal reason; the critic's exception type is inferred from its message."""
    if record.status == "critic_refused":
        text = record.message.lower()
        if "nan or infinite" in text:
            return "critic_non_finite"
        if "need more than" in text:
            return "critic_insufficient_data"
        if "insufficient excitation" in text:
            return "critic_insufficient_excitation"
        if "cannot be measured" in text:  # a leave-one-block-out refit is rank deficient
            return "critic_spread_not_measurable"
        return "critic_other"
    if record.status == "actor_refused":
        return ("p_hat_not_positive_definite" if "positive definite" in record.message
                else "actor_other")
    return str(record.status)


def _covers_numerically(P, P_hat, D) -> bool:
    """``|P - P_hat| <= D + NUMERICAL_COVER_RTOL max|P|``: covered up to rounding."""
    slack = NUMERICAL_COVER_RTOL * float(np.abs(P).max())
    return bool(np.all(np.abs(P - P_hat) <= D + slack))


def _cost_ratio(A, B, K, Q, R, trace_optimal):
    if not analysis.is_stabilizing(A, B, K):
        return None
    return float(np.trace(analysis.value_kernel(A, B, K, Q, R)) / trace_optimal)


#: The critics a study can run: the library's default, and the paper's least squares.
CRITICS = ("default", "paper")


def _critic_options(critic: str, confidence: float, joint: bool) -> CriticOptions:
    if critic not in CRITICS:
        raise InvalidInputError(f"critic must be one of {CRITICS}, got {critic!r}")
    base = CriticOptions.paper if critic == "paper" else CriticOptions
    return base(confidence=confidence, joint=joint)


def run_one(spec: RunSpec, *, n_iterations: int = 3, confidence: float = 0.95,
            tol: float = 1e-7, solver: str | None = None, critic: str = "default") -> dict:
    """Run one learning run of the study and judge every update on the true plant.

    Parameters
    ----------
    spec : RunSpec
        From :func:`make_run`.
    n_iterations : int, optional
        Learning iterations (default 3).
    confidence : float, optional
        Nominal confidence of the critic's intervals (default 0.95).
    tol : float, optional
        Normalised certificate violation above which a certificate counts as failed.
    solver : str, optional
        LMI backend (default ``None``: the library's default).
    critic : {"default", "paper"}, optional
        The library's default critic (instrumental variables, jackknife, rounding floor;
        errata E20, E21) or the paper's least squares; the run's ``box`` sets ``joint``.

    Returns
    -------
    dict
        ``design`` (the run's factors), ``updates`` (one entry per iteration: status,
        reason, acceptance, coverage, true stability, certificate violation, the shadow
        optimal-RL verdict), initial and final cost ratios against the LQR optimum, the
        number of orthant exits, the loop's error text and the run's ``seconds``.

    Raises
    ------
    InvalidInputError
        For ``n_iterations < 1`` (from :func:`robustlmi.learning.learn`) or an unknown
        ``critic``. Faults inside the
        loop (refused data, refused updates, a diverging simulation) are recorded, not raised.

    Examples
    --------
    >>> result = run_one(make_run(0, states=(2, 2)), n_iterations=1)
    >>> [(str(u["status"]), u["violation"] <= 1e-7) for u in result["updates"]]
    [('certified', True)]
    """
    started = time.perf_counter()
    children = np.random.SeedSequence(spec.seed, spawn_key=(spec.index,)).spawn(2)
    noise_rng = np.random.default_rng(children[0])
    start_rng = np.random.default_rng(children[1])
    env = _environment(spec, noise_rng)

    def restart(iteration):
        z = start_rng.standard_normal((spec.episodes, spec.n))
        return z / np.linalg.norm(z, axis=1, keepdims=True)

    marks = [0]  # env.gains_applied index at the end of each iteration's window
    history = learn(env, spec.K0, spec.Q, spec.R, n_iterations=n_iterations,
                    n_intervals=spec.intervals_per_episode, T=spec.T,
                    callback=lambda record: marks.append(len(env.gains_applied)),
                    critic_options=_critic_options(critic, confidence, spec.box == "joint"),
                    update_options=(UpdateOptions(method="direct") if spec.mode == _DIRECT else
                                    UpdateOptions(method="robust", mode=spec.mode,
                                                  solver=solver)),
                    data_options=DataOptions(restart=restart))
    A, B, Q, R = spec.A, spec.B, spec.Q, spec.R
    trace_optimal = float(np.trace(linalg.solve_continuous_are(A, B, Q, R)))
    upper = np.triu_indices(spec.n)
    updates = []
    for position, record in enumerate(history.records):
        if spec.mode == _DIRECT:
            window = env.gains_applied[marks[position]:marks[position + 1]]
            updates.append(_direct_entry(spec, record, window))
            continue
        evaluated_stable = analysis.is_stabilizing(A, B, record.K)
        window = env.gains_applied[marks[position]:marks[position + 1]]
        entry = {"iteration": record.iteration, "status": str(record.status),
                 "reason": None if record.accepted else _reason(record),
                 "accepted": bool(record.accepted), "mode": str(record.mode),
                 "orthant_exit": bool(record.orthant_exit), "gain_stabilizing": evaluated_stable,
                 # the window mixed data of several gains (docs/safety.md, issues found, item 2)
                 "mixed_window": len({K.tobytes() for K in window}) > 1,
                 "estimate": record.P_hat is not None, "covered": None,
                 "covered_numerically": None,
                 "coefficients_covered": None, "coefficients": int(len(upper[0])),
                 "relative_radius": (None if record.P_hat is None else float(
                     record.beta / np.linalg.norm(record.P_hat, 2))),
                 "true_stable": None, "violation": None, "decay_rate": None,
                 "optimal_stable": None, "optimal_cost_ratio": None, "fallback": None}
        if record.P_hat is not None and evaluated_stable:
            P = analysis.value_kernel(A, B, record.K, Q, R)
            inside = np.abs(P - record.P_hat) <= record.D
            entry["covered"] = bool(np.all(inside))
            entry["covered_numerically"] = _covers_numerically(P, record.P_hat, record.D)
            entry["coefficients_covered"] = int(np.sum(inside[upper]))
            K_opt = optimal_policy_update(B, record.P_hat, R).K
            entry["optimal_stable"] = analysis.is_stabilizing(A, B, K_opt)
            entry["optimal_cost_ratio"] = _cost_ratio(A, B, K_opt, Q, R, trace_optimal)
        if record.accepted:
            entry["true_stable"] = analysis.is_stabilizing(A, B, record.K_next)
            entry["decay_rate"] = float(record.decay_rate)
            if evaluated_stable:
                pattern = record.sign_pattern if record.mode == "frequent" else None
                entry["violation"] = certificate_violation(A, B, record.K, record.K_next, Q, R,
                                                           record.decay_rate, pattern)
        if record.orthant_exit:
            entry["fallback"] = _judge_fallback(spec, history.records[:position], record,
                                                history.gain_bound, solver)
        updates.append(entry)
    final_ratio = _cost_ratio(A, B, history.K, Q, R, trace_optimal)
    return {
        "design": spec.describe(),
        "updates": updates,
        "initial_cost_ratio": _cost_ratio(A, B, spec.K0, Q, R, trace_optimal),
        "final_cost_ratio": final_ratio,
        "final_stable": final_ratio is not None,
        "accepted_any": history.n_accepted > 0,
        "error": history.error,
        "tol": tol,
        "seconds": time.perf_counter() - started,
    }


def _direct_entry(spec: RunSpec, record, window) -> dict:
    """Judge one iteration of the direct design on the true plant.

    The entry has the keys of a robust update's, read for the direct design: ``covered``
    says whether the identified ball ``||A - A_hat||_2 <= rho`` contained the true ``A``
    (the set its certificate is proved for), ``violation`` is
    :func:`direct_certificate_violation` of the certificate's own ``P = X^{-1}``, and
    ``relative_radius`` is ``rho / ||A||_2``. The critic's box, the shadow optimal-RL step
    and the orthant fallback do not apply (``None``).
    """
    A, B = spec.A, spec.B
    evaluated_stable = analysis.is_stabilizing(A, B, record.K)
    entry = {"iteration": record.iteration, "status": str(record.status),
             "reason": None if record.accepted else _reason(record),
             "accepted": bool(record.accepted), "mode": str(record.mode),
             "orthant_exit": False, "gain_stabilizing": evaluated_stable,
             "mixed_window": len({K.tobytes() for K in window}) > 1,
             "estimate": record.box_covered is not None,
             "covered": None if record.box_covered is None else bool(record.box_covered),
             "covered_numerically": None, "coefficients_covered": None,
             "coefficients": int(spec.n * spec.n),
             "relative_radius": (float(record.beta / np.linalg.norm(A, 2))
                                 if np.isfinite(record.beta) else None),
             "true_stable": None, "violation": None, "decay_rate": None,
             "optimal_stable": None, "optimal_cost_ratio": None, "fallback": None}
    if record.accepted:
        entry["true_stable"] = analysis.is_stabilizing(A, B, record.K_next)
        entry["decay_rate"] = float(record.decay_rate)
        entry["violation"] = direct_certificate_violation(A, B, record.K_next, record.lyapunov,
                                                          record.decay_rate)
    return entry


def _judge_fallback(spec, earlier, record, gain_bound, solver) -> dict:
    """Judge the gain the loop fell back to when a frequent-mode gain left its orthant.

    The loop's fallback is the general-mode update from the estimate behind the abandoned
    frequent-mode gain, or, if that update is refused, the gain that estimate evaluated. It is
    recomputed here as :func:`robustlmi.learning.learn` does, identified with ``record.K``,
    and judged like any accepted update.
    """
    A, B, Q, R = spec.A, spec.B, spec.Q, spec.R
    source = next((r for r in reversed(earlier) if r.accepted and r.mode == "frequent"), None)
    verdict = {"kind": "unmatched", "stable": analysis.is_stabilizing(A, B, record.K),
               "violation": None, "covered": None, "covered_numerically": None}
    if source is None:
        return verdict
    if np.array_equal(record.K, source.K):
        verdict["kind"] = "previous_gain"
        return verdict
    result = fallback_update(B, source, Q, R, gain_bound=gain_bound, solver=solver)
    if (result is not None and result.success
            and np.allclose(result.K, record.K, rtol=1e-10, atol=1e-12)):
        verdict["kind"] = "general_update"
        if analysis.is_stabilizing(A, B, source.K):
            P = analysis.value_kernel(A, B, source.K, Q, R)
            verdict["covered"] = bool(np.all(np.abs(P - source.P_hat) <= source.D))
            verdict["covered_numerically"] = _covers_numerically(P, source.P_hat, source.D)
            verdict["violation"] = certificate_violation(A, B, source.K, record.K, Q, R,
                                                         result.decay_rate)
    return verdict


def _run_index(index, seed, design_options, run_options):
    return run_one(make_run(index, seed, **design_options), **run_options)


def _study_run(task):
    """One run of :func:`safety_study` from its ``(index, seed, design, run options)``."""
    return _run_index(*task)


# ---------------------------------------------------------------------- aggregation
def _rate(numerator, denominator):
    return float(numerator / denominator) if denominator else None


def _quantiles(values):
    values = [v for v in values if v is not None]
    if not values:
        return None
    q = np.quantile(values, [0.0, 0.25, 0.5, 0.75, 0.95, 1.0])
    return dict(zip(("min", "q25", "median", "q75", "q95", "max"), map(float, q),
                    strict=True)) | {"count": len(values)}


def _robust_counts(entries, tol):
    accepted = [e for e in entries if e["accepted"]]
    checked = [e for e in accepted if e["violation"] is not None]
    covered = [e for e in checked if e["covered"]]
    numerically = [e for e in checked if e["covered_numerically"]]
    return {
        "accepted": len(accepted),
        "rejected": sum(not e["accepted"] for e in entries),
        "rejected_by_reason": dict(sorted(Counter(e["reason"] for e in entries
                                                  if not e["accepted"]).items())),
        "destabilizing": sum(not e["true_stable"] for e in accepted),
        "destabilizing_covered": sum(not e["true_stable"] for e in covered),
        "from_unstable_gain": sum(not e["gain_stabilizing"] for e in accepted),
        "certificate_checked": len(checked),
        "certificate_failures": int(sum(e["violation"] > tol for e in checked)),
        "certificate_checked_covered": len(covered),
        "certificate_failures_covered": int(sum(e["violation"] > tol for e in covered)),
        "max_violation_covered": max((e["violation"] for e in covered), default=None),
        "certificate_checked_covered_numerically": len(numerically),
        "certificate_failures_covered_numerically": int(sum(e["violation"] > tol
                                                            for e in numerically)),
        "max_violation": max((e["violation"] for e in checked), default=None),
        "certificate_failure_rate": _rate(int(sum(e["violation"] > tol for e in checked)),
                                          len(checked)),
        "median_relative_radius": _median([e["relative_radius"] for e in entries]),
        "median_relative_radius_accepted": _median([e["relative_radius"] for e in accepted]),
    }


def _median(values):
    values = [v for v in values if v is not None]
    return float(np.median(values)) if values else None


def _optimal_counts(entries):
    judged = [e for e in entries if e["optimal_stable"] is not None]
    return {"updates": len(judged),
            "destabilizing": sum(not e["optimal_stable"] for e in judged),
            "destabilizing_where_robust_accepted": sum(not e["optimal_stable"] and e["accepted"]
                                                       for e in judged),
            "destabilizing_where_robust_refused": sum(not e["optimal_stable"]
                                                      and not e["accepted"] for e in judged)}


def _coverage(entries, confidence, joint):
    judged = [e for e in entries if e["covered"] is not None]
    covered = sum(e["covered"] for e in judged)
    coefficients = sum(e["coefficients"] for e in judged)
    coefficients_covered = sum(e["coefficients_covered"] for e in judged)
    p_values = [e["coefficients"] for e in judged]
    theta = 1.0 - confidence
    return {
        "estimates": len(judged),
        "covered": covered,
        "box_rate": _rate(covered, len(judged)),
        "box_rate_numerical": _rate(sum(e["covered_numerically"] for e in judged), len(judged)),
        "coefficient_rate": _rate(coefficients_covered, coefficients),
        "nominal_coefficient": confidence if not joint else None,
        "nominal_box": confidence if joint else None,
        # per-coefficient boxes: the whole box covers with probability >= 1 - p theta only
        "nominal_box_lower_bound": (float(np.mean([max(0.0, 1.0 - p * theta)
                                                   for p in p_values]))
                                    if p_values and not joint else None),
        "independent_box_reference": (float(np.mean([confidence**p for p in p_values]))
                                      if p_values and not joint else None),
    }


def _cost_block(results) -> dict:
    """Cost ratios against the LQR optimum of some runs (quartiles of the initial and final
    gains, runs improved, runs whose final gain is unstable)."""
    improved = [r for r in results if r["accepted_any"]]
    return {
        "definition": "trace(P(K)) / trace(P_CARE): x0-averaged value over the sphere",
        "initial": _quantiles([r["initial_cost_ratio"] for r in results]),
        "final": _quantiles([r["final_cost_ratio"] for r in results]),
        "final_runs_with_an_accepted_update": _quantiles([r["final_cost_ratio"]
                                                          for r in improved]),
        "runs_improved": sum(r["final_cost_ratio"] is not None
                             and r["final_cost_ratio"] < r["initial_cost_ratio"]
                             for r in results),
        "runs_final_unstable": sum(not r["final_stable"] for r in results),
    }


def _by_method(entries, results, confidence, tol) -> list[dict]:
    """One row per method and set (robust mode and critic box, or the direct design and its
    ball), in the order of :data:`STUDY_MODES`: the counts of :func:`_robust_counts`, the
    set's coverage against its nominal level, and the cost of the runs' final gains."""
    order = {name: i for i, name in enumerate(STUDY_MODES + _BOXES + (_DIRECT_SET,))}
    cells = sorted({(r["design"]["mode"], r["design"]["box"]) for r in results},
                   key=lambda cell: (order[cell[0]], order[cell[1]]))
    rows = []
    for mode, box in cells:
        mine = [e for e in entries if e["run_mode"] == mode and e["box"] == box]
        if mode == _DIRECT:  # the ball contains the Bonferroni box of level `confidence`
            judged = [e for e in mine if e["covered"] is not None]
            covered = sum(e["covered"] for e in judged)
            coverage = {"estimates": len(judged), "covered": covered,
                        "box_rate": _rate(covered, len(judged)), "nominal_box": confidence}
        else:
            coverage = _coverage(mine, confidence, box == "joint")
        rows.append({"method": mode, "set": box,
                     "runs": sum(r["design"]["mode"] == mode and r["design"]["box"] == box
                                 for r in results),
                     "attempted": len(mine), **_robust_counts(mine, tol), "coverage": coverage,
                     "cost": _cost_block([r for r in results if r["design"]["mode"] == mode
                                          and r["design"]["box"] == box])})
    return rows


def summarize(results: Sequence[dict], *, confidence: float = 0.95, tol: float = 1e-7,
              settings: dict | None = None) -> dict:
    """Aggregate the per-run results of :func:`run_one` into the study report.

    Parameters
    ----------
    results : sequence of dict
        Outputs of :func:`run_one`.
    confidence : float, optional
        Nominal confidence the critic used.
    tol : float, optional
        Certificate tolerance (normalised violation).
    settings : dict, optional
        Study settings, copied into the report.

    Returns
    -------
    dict
        The keys of :data:`REQUIRED_KEYS` and breakdowns: ``robust_rejected_by_reason``,
        ``by_mode``, ``by_noise_case``, ``by_box``, ``optimal``, ``cost``, ``timing``,
        ``direct``, ``by_method`` and ``by_noise_case_and_method``.
        ``robust_*`` counts, ``by_mode``, ``by_box``, ``by_noise_case``, ``optimal`` and
        ``cost`` cover the runs of the robust modes only (``updates_attempted`` counts every
        run's); ``direct`` counts the direct design's updates with the same keys, where
        "covered" means that the identified ball contained the true ``A``.
        ``by_method`` has one row per method and set (robust mode and box kind, or
        ``"direct"`` and ``"ball"``): its counts, the set's coverage against its nominal level
        and the cost of its runs' final gains. ``box_coverage`` is the fraction of critic
        estimates (of stabilising gains) whose box contained the true ``P``;
        ``box_coverage_numerical`` allows a slack of :data:`NUMERICAL_COVER_RTOL` ``max |P|``
        (noise-free boxes have rounding size) and ``box_coverage_noisy`` leaves out case 1.
        ``*_covered`` counts are among updates whose box covered the true ``P`` strictly,
        ``*_covered_numerically`` with that slack.

    Raises
    ------
    KeyError
        If an element of ``results`` is not an output of :func:`run_one`.

    Examples
    --------
    >>> report = summarize([run_one(make_run(0, states=(2, 2)), n_iterations=1)])
    >>> report["runs"], report["robust_accepted_updates"], report["robust_rejected_updates"]
    (1, 1, 0)
    """
    every_entry = [dict(e, run=r["design"]["index"], noise_case=r["design"]["noise_case"],
                        box=r["design"]["box"], run_mode=r["design"]["mode"])
                   for r in results for e in r["updates"]]
    # the robust-RL keys count robust-mode runs only; the direct design is in by_method
    entries = [e for e in every_entry if e["run_mode"] != _DIRECT]
    robust_results = [r for r in results if r["design"]["mode"] != _DIRECT]
    robust = _robust_counts(entries, tol)
    optimal = _optimal_counts(entries)
    judged = [e for e in entries if e["covered"] is not None]
    report = {
        "runs": len(results),
        "updates_attempted": len(every_entry),
        "robust_accepted_updates": robust["accepted"],
        "robust_rejected_updates": robust["rejected"],
        "robust_rejected_by_reason": robust["rejected_by_reason"],
        "robust_destabilizing_updates": robust["destabilizing"],
        "robust_destabilizing_updates_covered": robust["destabilizing_covered"],
        "robust_updates_from_unstable_gain": robust["from_unstable_gain"],
        "robust_certificate_checked": robust["certificate_checked"],
        "robust_certificate_failures": robust["certificate_failures"],
        "robust_certificate_checked_covered": robust["certificate_checked_covered"],
        "robust_certificate_failures_covered": robust["certificate_failures_covered"],
        "robust_max_violation_covered": robust["max_violation_covered"],
        "robust_certificate_checked_covered_numerically":
            robust["certificate_checked_covered_numerically"],
        "robust_certificate_failures_covered_numerically":
            robust["certificate_failures_covered_numerically"],
        "robust_max_violation": robust["max_violation"],
        "optimal_updates": optimal["updates"],
        "optimal_destabilizing_updates": optimal["destabilizing"],
        "optimal": optimal,
        "box_coverage": _rate(sum(e["covered"] for e in judged), len(judged)),
        "box_coverage_numerical": _rate(sum(e["covered_numerically"] for e in judged),
                                        len(judged)),
        "box_coverage_noisy": _rate(sum(e["covered"] for e in judged if e["noise_case"] != 1),
                                    sum(e["noise_case"] != 1 for e in judged)),
        "numerical_cover_rtol": NUMERICAL_COVER_RTOL,
        "certificate_tol": tol,
        "confidence": confidence,
        # a box misses P with probability <= 1 - confidence, and only a missed box can
        # carry a false certificate: the failure rate any box kind allows
        "allowed_failure_rate": 1.0 - confidence,
        "robust_certificate_failure_rate": robust["certificate_failure_rate"],
    }
    reported = [mode for mode in _ALL_MODES
                if mode in _MODES or any(e["run_mode"] == mode for e in entries)]
    report["by_mode"] = {mode: _robust_counts([e for e in entries if e["run_mode"] == mode], tol)
                         for mode in reported}
    for mode in reported:  # the mode of the accepted update itself (frequent runs fall back)
        report["by_mode"][mode]["accepted_updates_of_this_mode"] = sum(
            e["accepted"] and e["mode"] == mode for e in entries)
    report["by_box"] = {box: _coverage([e for e in entries if e["box"] == box], confidence,
                                       box == "joint") for box in _BOXES}
    cases = sorted({e["noise_case"] for e in entries})
    report["by_noise_case"] = {
        str(case): {
            "robust": _robust_counts([e for e in entries if e["noise_case"] == case], tol),
            "optimal": _optimal_counts([e for e in entries if e["noise_case"] == case]),
            "coverage": {box: _coverage([e for e in entries if e["noise_case"] == case
                                         and e["box"] == box], confidence, box == "joint")
                         for box in _BOXES},
            "robust_by_box": {box: _robust_counts([e for e in entries if e["noise_case"] == case
                                                   and e["box"] == box], tol)
                              for box in _BOXES},
        }
        for case in cases
    }
    report["orthant_exits"] = sum(e["orthant_exit"] for e in entries)
    report["mixed_windows"] = sum(e["mixed_window"] for e in entries)
    fallbacks = [e["fallback"] for e in entries if e["fallback"] is not None]
    checked = [f for f in fallbacks if f["violation"] is not None]
    report["fallback"] = {
        "applied": len(fallbacks),
        "by_kind": dict(sorted(Counter(f["kind"] for f in fallbacks).items())),
        "destabilizing": sum(not f["stable"] for f in fallbacks),
        "certificate_checked": len(checked),
        "certificate_failures": int(sum(f["violation"] > tol for f in checked)),
        "certificate_failures_covered": int(sum(f["violation"] > tol for f in checked
                                                if f["covered"])),
        "certificate_failures_covered_numerically": int(sum(
            f["violation"] > tol for f in checked if f["covered_numerically"])),
    }
    report["environment_errors"] = sum(bool(r["error"]) for r in results)
    report["cost"] = _cost_block(robust_results) | {
        "optimal_update_ratio": _quantiles([e["optimal_cost_ratio"] for e in entries])}
    direct_entries = [e for e in every_entry if e["run_mode"] == _DIRECT]
    direct_judged = [e for e in direct_entries if e["covered"] is not None]
    report["direct"] = _robust_counts(direct_entries, tol) | {
        "attempted": len(direct_entries), "set_estimates": len(direct_judged),
        "set_coverage": _rate(sum(e["covered"] for e in direct_judged), len(direct_judged))}
    report["by_method"] = _by_method(every_entry, results, confidence, tol)
    report["by_noise_case_and_method"] = {
        str(case): _by_method([e for e in every_entry if e["noise_case"] == case],
                              [r for r in results if r["design"]["noise_case"] == case],
                              confidence, tol)
        for case in sorted({r["design"]["noise_case"] for r in results})}
    seconds = [r["seconds"] for r in results]
    report["timing"] = {"run_seconds": _quantiles(seconds), "total_run_seconds": float(
        sum(seconds))}
    if settings is not None:
        report["settings"] = settings
    return report


# ---------------------------------------------------------------------- plot
def plot_summary(report: dict, path) -> Path:
    """Write a four-panel PNG summary of a study report (matplotlib, Agg backend).

    Parameters
    ----------
    report : dict
        From :func:`safety_study` or :func:`summarize`.
    path : str or Path
        PNG file to write.

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    KeyError
        If ``report`` lacks the keys :func:`summarize` writes.

    Examples
    --------
    >>> import tempfile
    >>> report = summarize([run_one(make_run(0, states=(2, 2)), n_iterations=1)])
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     plot_summary(report, Path(folder) / "summary.png").stat().st_size > 0
    True
    """
    matplotlib = import_optional("matplotlib", "plot_summary")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    fig, axes = plt.subplots(2, 2, figsize=(12, 9))
    reasons = report["robust_rejected_by_reason"]
    labels = ["accepted"] + list(reasons)
    counts = [report["robust_accepted_updates"]] + [reasons[k] for k in reasons]
    ax = axes[0, 0]
    ax.barh(labels, counts, color=["tab:green"] + ["tab:gray"] * len(reasons))
    ax.set_xlabel("robust updates")
    ax.set_title("Robust RL: accepted and refused updates")
    cases = list(report["by_noise_case"])
    x = np.arange(len(cases))
    ax = axes[0, 1]
    rob = [report["by_noise_case"][c]["robust"]["destabilizing"] for c in cases]
    opt = [report["by_noise_case"][c]["optimal"]["destabilizing"] for c in cases]
    acc = [report["by_noise_case"][c]["robust"]["accepted"] for c in cases]
    judged = [report["by_noise_case"][c]["optimal"]["updates"] for c in cases]
    ax.bar(x - 0.2, [_rate(a, b) or 0.0 for a, b in zip(rob, acc, strict=True)], 0.4,
           label="robust RL (per accepted update)")
    ax.bar(x + 0.2, [_rate(a, b) or 0.0 for a, b in zip(opt, judged, strict=True)], 0.4,
           label="optimal RL, same estimate")
    ax.set_xticks(x, [f"case {c}" for c in cases])
    ax.set_ylabel("fraction of updates destabilising")
    ax.set_title("Destabilising updates on the true plant")
    ax.legend()
    ax = axes[1, 0]
    for offset, box in ((-0.2, "per_coefficient"), (0.2, "joint")):
        coverage = [report["by_noise_case"][c]["coverage"][box] for c in cases]
        ax.bar(x + offset, [c["box_rate"] or 0.0 for c in coverage], 0.4, label=f"{box} box")
        ax.plot(x + offset, [c["box_rate_numerical"] or 0.0 for c in coverage], "kv",
                label="up to rounding" if box == "joint" else None)
    ax.axhline(report["confidence"], color="k", ls="--", lw=1, label="nominal level")
    ax.set_xticks(x, [f"case {c}" for c in cases])
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("fraction of boxes covering the true P")
    ax.set_title("Coverage of the interval box")
    ax.legend(loc="upper right", fontsize="small")
    ax = axes[1, 1]
    cost = report["cost"]
    rows = [("initial K0", cost["initial"]), ("final (robust RL)", cost["final"]),
            ("optimal-RL step", cost["optimal_update_ratio"])]
    rows = [(name, q) for name, q in rows if q is not None]
    ax.bxp([{"label": name, "whislo": q["min"], "q1": q["q25"], "med": q["median"],
             "q3": q["q75"], "whishi": q["max"], "fliers": []} for name, q in rows])
    ax.set_yscale("log")
    ax.set_ylabel("trace P(K) / trace P_LQR")
    ax.set_title("Cost against the LQR optimum (quartiles, min-max)")
    fig.suptitle(f"Safety study: {report['runs']} runs, "
                 f"{report['robust_certificate_failures_covered']} certificate failures with a "
                 "covering box")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# ---------------------------------------------------------------------- the study
def safety_study(
    runs: int = 1000,
    *,
    seed: int = 0,
    n_jobs: int | None = 1,
    n_iterations: int = 3,
    states: tuple[int, int] = (2, 6),
    inputs: tuple[int, int] = (1, 3),
    noise_cases: Sequence[int] = (1, 2, 3, 4),
    budgets: Sequence[float] = (3.0, 12.0),
    modes: Sequence[str] = _MODES,
    boxes: Sequence[str] = _BOXES,
    intervals_per_episode: int = 4,
    interval_scale: float = 1.0,
    confidence: float = 0.95,
    tol: float = 1e-7,
    solver: str | None = None,
    critic: str = "default",
    backend: str | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    out=None,
    resume: bool = False,
    plot: bool = False,
) -> dict:
    """Monte Carlo safety study of robust RL (its modes) against optimal RL and the direct design.

    Parameters
    ----------
    runs : int, optional
        Number of runs (default 1000).
    seed : int, optional
        Study seed; run ``i`` uses ``SeedSequence(seed, spawn_key=(i,))`` (default 0).
    n_jobs : int or None, optional
        Parallel workers (default 1, in this process; ``-1`` for all cores; ``None`` to take
        it from an active ``joblib.parallel_config`` context). With ``backend="dask"`` and no
        ``scheduler``, the number of workers of the local cluster.
    n_iterations : int, optional
        Learning iterations per run (default 3).
    states, inputs : tuple of int, optional
        Inclusive ranges of ``n`` (default 2 to 6) and ``m`` (default 1 to 3, ``m <= n``).
    noise_cases : sequence of int, optional
        Table-3 cases to use (default all four); see :func:`noise_levels`.
    budgets : sequence of float, optional
        Sample-budget factors ``c``: each window has at least ``c n (n + 1) / 2`` intervals.
    modes : sequence of str, optional
        Methods to cross: robust update modes (default ``("general", "frequent")``;
        ``"entrywise"``, and ``"vertex"`` with ``states`` at most 4) and ``"direct"``, the
        direct design (:func:`robustlmi.direct.direct_policy_update` with ``A`` identified at
        ``confidence``; one run per case and budget in a block, not crossed with ``boxes``).
    boxes : sequence of str, optional
        ``"per_coefficient"`` (the paper's intervals) and/or ``"joint"`` (Bonferroni).
    intervals_per_episode : int, optional
        Intervals per episode (default 4; see :func:`make_run`).
    interval_scale : float, optional
        ``T = interval_scale / max |lambda(A - B K_0)|`` (default 1).
    confidence : float, optional
        Nominal confidence of the critic (default 0.95).
    tol : float, optional
        Normalised certificate violation counted as a failure (default 1e-7).
    solver : str, optional
        LMI backend (default ``None``: the library's default backend).
    critic : {"default", "paper"}, optional
        The library's default critic or the paper's (see :func:`run_one`).
    backend : str, optional
        ``"loky"`` (default), ``"threading"`` or ``"multiprocessing"`` (joblib on this
        machine), ``"dask"`` or ``"ray"`` (:func:`robustlmi.apps.runner.run_journaled`).
    scheduler : str, optional
        Address of the Dask scheduler or Ray cluster (default: a local one).
    progress : bool, optional
        Show a tqdm progress bar (default True).
    out : str or Path, optional
        Directory for ``runs.jsonl`` (the journal: each run appended as it finishes, failed
        runs with their error), ``report.json``, ``runs.json`` (per-run results) and, with
        ``plot``, ``summary.png``. It is checked for writability before the first run.
    resume : bool, optional
        Keep the runs already in ``out/runs.jsonl`` and run only the others (default False);
        the journal must have been written with the same settings.
    plot : bool, optional
        Also draw ``summary.png`` into ``out`` (:func:`plot_summary`; default False, so that
        matplotlib is imported only when a figure is asked for).

    Returns
    -------
    dict
        The report of :func:`summarize` over the runs that finished, with ``settings``,
        ``timing.wall_seconds``, ``failed_runs`` (index, error type and message of each run
        that raised; the others go on) and ``resumed_runs``.

    Raises
    ------
    InvalidInputError
        For ``runs < 1``, an unknown mode, box, noise case, critic or backend, an unwritable
        ``out``, or a journal of other settings with ``resume``.
    StudyInterruptedError
        If a worker died; the runs finished before are in ``out/runs.jsonl`` (resume them).

    Notes
    -----
    See the module docstring for the design of a run, the noise scaling and the checks. The
    report's counts do not depend on ``n_jobs`` or ``backend``; only ``timing`` does.

    Examples
    --------
    >>> report = safety_study(2, seed=0, progress=False, states=(2, 2), n_iterations=1)
    >>> report["runs"], report["robust_certificate_failures_covered"]
    (2, 0)
    """
    if int(runs) < 1:
        raise InvalidInputError(f"runs must be >= 1, got {runs}")
    if not set(modes) <= set(STUDY_MODES) or not set(boxes) <= set(_BOXES):
        raise InvalidInputError(f"modes must be among {STUDY_MODES} and boxes among {_BOXES}")
    if "vertex" in modes and states[1] > _VERTEX_MAX_STATES:
        raise InvalidInputError(
            f"states: vertex mode enumerates the 2^(n(n+1)/2) vertices of the box and is limited "
            f"to n <= {_VERTEX_MAX_STATES}, got states={tuple(states)}"
        )
    if not set(noise_cases) <= set(GLUCOSE_NOISE_CASES):
        raise InvalidInputError(f"noise_cases must be among {sorted(GLUCOSE_NOISE_CASES)}")
    _critic_options(critic, confidence, False)  # checks critic and confidence before any run

    design_options = dict(states=tuple(states), inputs=tuple(inputs), modes=tuple(modes),
                          boxes=tuple(boxes), noise_cases=tuple(noise_cases),
                          budgets=tuple(budgets), intervals_per_episode=intervals_per_episode,
                          interval_scale=float(interval_scale))
    run_options = dict(n_iterations=int(n_iterations), confidence=confidence, tol=tol,
                       solver=solver, critic=critic)
    settings = dict(seed=int(seed), **{k: list(v) if isinstance(v, tuple) else v
                                       for k, v in design_options.items()}, **run_options,
                    runs=int(runs), version=_version())
    journal = None
    if out is not None:
        out = Path(out)
        # the code version is recorded, not compared: a resumed study may run on a rebuilt
        # checkout of the same commit
        journal = RunJournal(out / JOURNAL_NAME,
                             {k: v for k, v in settings.items() if k != "version"},
                             resume=resume, argument="out")
    started = time.perf_counter()
    outcome = run_journaled(_study_run, [(i, seed, design_options, run_options)
                                         for i in range(int(runs))],
                            jobs=n_jobs, backend=backend, scheduler=scheduler, journal=journal,
                            progress=progress, desc="safety study")
    results = outcome.results  # in run order, whatever order the workers finished in
    report = summarize(results, confidence=confidence, tol=tol, settings=settings)
    report["failed_runs"] = [{"index": key, "type": error["type"], "message": error["message"]}
                             for key, error in sorted(outcome.failures.items())]
    report["resumed_runs"] = outcome.resumed
    report["timing"]["wall_seconds"] = time.perf_counter() - started
    report["timing"]["n_jobs"] = n_jobs
    if out is not None:
        (out / "report.json").write_text(json.dumps(report, indent=2))
        (out / "runs.json").write_text(json.dumps(results))
        if plot:
            plot_summary(report, out / "summary.png")
    return report


def _version() -> dict:
    """The library version and, when run from a git checkout, its commit (for the report)."""
    import subprocess

    from robustlmi import __version__

    info = {"robustlmi": __version__, "git_commit": None, "git_dirty": None}
    root = Path(__file__).resolve().parents[1]
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True,
                                text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=root, capture_output=True, text=True, timeout=10,
                               check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return info
    info.update(git_commit=commit or None, git_dirty=bool(dirty))
    return info


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``python -m robustlmi.apps.safety_study --runs N --jobs J --out DIR``.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit status: 0, or 1 if a certificate failed with a covering box, or a direct-design
        certificate with a covering ball (a bug), or a run raised (recorded in the report
        and the journal; the other runs went on). A typed error (bad argument, unwritable
        ``--out``, a journal of other settings with ``--resume``) exits 2 with its message, a
        dead worker 3, and SIGINT 130, each after saying where the finished runs are.

    Raises
    ------
    SystemExit
        From :mod:`argparse`, for ``--help`` or bad arguments.

    Examples
    --------
    From a shell (the report, and with ``--plot`` the figure, go to ``DIR``)::

        python -m robustlmi.apps.safety_study --runs 1000 --jobs 2 --out out/study --plot

    >>> main(["--runs", "1", "--no-progress", "--out", "out/doctest"])  # doctest: +SKIP
    0
    """
    parser = argparse.ArgumentParser(
        prog="python -m robustlmi.apps.safety_study",
        description="Monte Carlo safety study of robust RL against optimal RL.")
    parser.add_argument("--runs", type=int, default=1000, help="number of runs (1000)")
    parser.add_argument("--jobs", type=int, default=1, help="parallel workers (1; -1 = all)")
    parser.add_argument("--out", type=Path, default=Path("out/study"),
                        help="output directory (out/study)")
    parser.add_argument("--seed", type=int, default=0, help="study seed (0)")
    parser.add_argument("--iterations", type=int, default=3, help="iterations per run (3)")
    parser.add_argument("--backend", default=None, choices=BACKENDS,
                        help="loky (default), threading, multiprocessing, dask (a local "
                        "cluster of --jobs workers, or --scheduler) or ray")
    parser.add_argument("--scheduler", default=None,
                        help="dask scheduler or ray cluster address (with --backend dask/ray)")
    add_resume_argument(parser, folder="DIR")
    parser.add_argument("--modes", nargs="+", default=list(_MODES), choices=STUDY_MODES,
                        help="methods to cross: robust update modes (general frequent; also "
                        "vertex, entrywise) and direct, the direct design")
    parser.add_argument("--max-states", type=int, default=6,
                        help="largest n of the random plants (6; at most 4 with vertex mode)")
    parser.add_argument("--critic", default="default", choices=CRITICS,
                        help="the library's default critic, or the paper's least squares")
    parser.add_argument("--confidence", type=float, default=0.95,
                        help="nominal confidence of the critic's boxes (0.95)")
    parser.add_argument("--docs", type=Path, default=None,
                        help="also write the coverage table as a Markdown fragment into DIR")
    parser.add_argument("--plot", action="store_true",
                        help="also draw DIR/summary.png (needs matplotlib)")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    args = parser.parse_args(argv)
    journal = args.out / JOURNAL_NAME
    try:
        # every extra the run needs, checked before the first run rather than after the last
        if args.backend == "dask":
            import_optional("dask.distributed", "the safety study's --backend dask")
        elif args.backend == "ray":
            import_optional("ray", "the safety study's --backend ray")
        elif args.jobs != 1 or args.backend is not None:
            import_optional("joblib", "the safety study")
        if args.plot:
            import_optional("matplotlib", "the safety study's plot")
        if not args.no_progress:
            import_optional("tqdm.auto", "the safety study's progress bar (or --no-progress)")
        report = safety_study(args.runs, seed=args.seed, n_jobs=args.jobs,
                              n_iterations=args.iterations, backend=args.backend,
                              scheduler=args.scheduler, modes=tuple(args.modes),
                              states=(2, args.max_states), critic=args.critic,
                              confidence=args.confidence, progress=not args.no_progress,
                              out=args.out, resume=args.resume, plot=args.plot)
    except ImportError as exc:
        parser.exit(2, f"{parser.prog}: error: {exc}\n")
    except RobustLMIError as exc:  # typed errors: a message, not a traceback
        code = 3 if isinstance(exc, StudyInterruptedError) else 2
        parser.exit(code, f"{parser.prog}: error: {exc}\n")
    except KeyboardInterrupt:
        saved = (f"the finished runs are in {journal}; rerun with --resume to finish"
                 if journal.exists() else "no run had finished")
        parser.exit(130, f"{parser.prog}: interrupted: {saved}\n")
    for failed in report["failed_runs"]:
        print(f"run {failed['index']} failed: {failed['type']}: {failed['message']}",
              file=sys.stderr)
    print(format_summary(report))
    if args.docs is not None:
        command = "python -m robustlmi.apps.safety_study " + " ".join(
            argv if argv is not None else sys.argv[1:])
        path = write_coverage_fragment(report, args.docs, command)
        print(f"coverage table in {path}")
    print(f"report{' and plot' if args.plot else ''} in {args.out}")
    return 1 if (report["robust_certificate_failures_covered"]
                 or report["direct"]["certificate_failures_covered"]
                 or report["failed_runs"]) else 0


def _fmt(value) -> str:
    return "n/a" if value is None else f"{value:.3f}"


def _fmt_g(value) -> str:
    return "n/a" if value is None else f"{value:.3g}"


def coverage_table(report: dict) -> str:
    """The coverage and the price of each box kind per noise case, as a Markdown table.

    Parameters
    ----------
    report : dict
        From :func:`safety_study` or :func:`summarize`.

    Returns
    -------
    str
        One row per noise case and box kind: estimates judged, the share of coefficients
        covered, the share of whole boxes covered, accepted updates, certificate failures on
        the true plant (all accepted updates, and those whose box covered ``P``) and the
        median ``beta / ||P_hat||_2`` (``beta = ||D||_2``).

    Raises
    ------
    KeyError
        If ``report`` lacks the keys :func:`summarize` writes.
    """
    lines = ["| noise case | box | estimates | coefficients covered | boxes covered | accepted "
             "| certificate failures (covering box) | median `beta / norm(P_hat)` |",
             "|---|---|---|---|---|---|---|---|"]
    for case, block in report["by_noise_case"].items():
        for box, coverage in block["coverage"].items():
            robust = block["robust_by_box"][box]
            lines.append(
                f"| {case} | {box.replace('_', '-')} | {coverage['estimates']} | "
                f"{_fmt(coverage['coefficient_rate'])} | {_fmt(coverage['box_rate'])} | "
                f"{robust['accepted']} | {robust['certificate_failures']} "
                f"({robust['certificate_failures_covered']}) | "
                f"{_fmt_g(robust['median_relative_radius'])} |")
    return "\n".join(lines) + "\n"


def _results_tables(report: dict) -> str:
    """The counts of a report as Markdown: updates per mode, per noise case, and the cost."""
    modes = report["by_mode"]
    reasons = sorted({r for counts in modes.values() for r in counts["rejected_by_reason"]})
    lines = ["| | " + " | ".join(f"{mode} mode" for mode in modes) + " |",
             "|---|" + "---|" * len(modes)]

    def row(label, cells):
        lines.append(f"| {label} | " + " | ".join(str(c) for c in cells) + " |")

    row("accepted robust updates", [c["accepted"] for c in modes.values()])
    for reason in reasons:
        row(f"refused: `{reason}`", [c["rejected_by_reason"].get(reason, 0)
                                     for c in modes.values()])
    row("accepted updates that destabilise the true plant",
        [c["destabilizing"] for c in modes.values()])
    row("certificate failures on the true plant, all accepted updates",
        [f"{c['certificate_failures']} of {c['certificate_checked']}" for c in modes.values()])
    row("… among updates whose box covered the true `P`",
        [f"{c['certificate_failures_covered']} of {c['certificate_checked_covered']}"
         for c in modes.values()])
    row("failure rate, all accepted updates (allowed: "
        f"{_fmt(report['allowed_failure_rate'])})",
        [_fmt(c["certificate_failure_rate"]) for c in modes.values()])
    row("largest normalised violation", [
        "n/a" if c["max_violation"] is None else f"{c['max_violation']:.2g}"
        for c in modes.values()])
    row("median box radius `beta / norm(P_hat)`, accepted updates",
        [_fmt_g(c["median_relative_radius_accepted"]) for c in modes.values()])
    lines += ["", "| noise case | robust accepted / attempted | robust destabilising | "
              "optimal RL destabilising (same estimates) |", "|---|---|---|---|"]
    for case, block in report["by_noise_case"].items():
        robust, optimal = block["robust"], block["optimal"]
        lines.append(f"| {case} | {robust['accepted']} / "
                     f"{robust['accepted'] + robust['rejected']} | {robust['destabilizing']} | "
                     f"{optimal['destabilizing']} / {optimal['updates']} |")
    cost = report["cost"]
    lines += ["", "| cost `trace P(K) / trace P_LQR` | min | median | 95 % | max |",
              "|---|---|---|---|---|"]
    for label, key in (("initial gain `K_0`", "initial"), ("final gain of robust RL", "final"),
                       ("one optimal-RL step, when stabilising", "optimal_update_ratio")):
        q = cost[key]
        if q is not None:
            lines.append(f"| {label} | {q['min']:.3g} | {q['median']:.3g} | {q['q95']:.3g} | "
                         f"{q['max']:.3g} |")
    return "\n".join(lines) + "\n"


def _set_label(row) -> str:
    return {"per_coefficient": "per-coefficient box of `P`", "joint": "joint box of `P`",
            _DIRECT_SET: "ball of `A`"}.get(row["set"], row["set"])


def _nominal(coverage) -> str:
    """The nominal lower bound of a set's coverage: the level of a joint box or ball, or the
    mean Bonferroni bound ``1 - p theta`` of per-coefficient boxes."""
    value = coverage.get("nominal_box")
    if value is None:
        value = coverage.get("nominal_box_lower_bound")
    return _fmt(value)


def method_table(report: dict) -> str:
    """The methods side by side, as Markdown tables: one row per method and set.

    Parameters
    ----------
    report : dict
        From :func:`safety_study` or :func:`summarize`.

    Returns
    -------
    str
        A table with, per method and set: runs, accepted of attempted updates, accepted
        updates that destabilise the true plant, certificate failures on the true plant
        among accepted updates whose set covered the truth (the true ``P`` of ``K_i`` for
        robust RL, the true ``A`` for the direct design) and among all accepted updates, the
        largest normalised violation, the set's coverage against its nominal lower bound,
        and the cost ``trace P(K) / trace P_LQR`` of the runs' initial and final gains; then
        accepted updates, coverage and failures per noise case.

    Raises
    ------
    KeyError
        If ``report`` lacks the keys :func:`summarize` writes.

    Examples
    --------
    >>> spec = make_run(0, states=(2, 2), modes=("direct",))
    >>> report = summarize([run_one(spec, n_iterations=1)])
    >>> method_table(report).splitlines()[2].split(" | ")[:4]
    ['| direct', 'ball of `A`', '1', '1 / 1']
    """
    lines = ["| method | set | runs | accepted / attempted | destabilising | certificate "
             "failures, set covered the truth | certificate failures, all accepted | largest "
             "normalised violation | set coverage | nominal (lower bound) | initial cost: "
             "median | final cost: median | 95 % | max | runs improved |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for row in report["by_method"]:
        final = row["cost"]["final"] or {}
        initial = row["cost"]["initial"] or {}
        lines.append(
            f"| {row['method']} | {_set_label(row)} | {row['runs']} | {row['accepted']} / "
            f"{row['attempted']} | {row['destabilizing']} | "
            f"{row['certificate_failures_covered']} of {row['certificate_checked_covered']} | "
            f"{row['certificate_failures']} of {row['certificate_checked']} | "
            f"{_fmt_g(row['max_violation'])} | {_fmt(row['coverage']['box_rate'])} | "
            f"{_nominal(row['coverage'])} | {_fmt_g(initial.get('median'))} | "
            f"{_fmt_g(final.get('median'))} | "
            f"{_fmt_g(final.get('q95'))} | {_fmt_g(final.get('max'))} | "
            f"{row['cost']['runs_improved']} |")
    lines += ["", "| noise case | method | set | accepted / attempted | set coverage | "
              "certificate failures, set covered (all accepted) |", "|---|---|---|---|---|---|"]
    for case, rows in report["by_noise_case_and_method"].items():
        for row in rows:
            lines.append(
                f"| {case} | {row['method']} | {_set_label(row)} | {row['accepted']} / "
                f"{row['attempted']} | {_fmt(row['coverage']['box_rate'])} | "
                f"{row['certificate_failures_covered']} ({row['certificate_failures']}) |")
    return "\n".join(lines) + "\n"


def write_coverage_fragment(report: dict, directory, command: str) -> Path:
    """Write a study's measured tables as a Markdown fragment for the docs.

    The file is ``safety-<critic>-<confidence in %>[-vertex|-entrywise][-direct].md`` in
    ``directory`` (created), with the header of
    :func:`robustlmi.apps.reporting.results_fragment_header`, then, when the study ran the
    direct design, :func:`method_table`; then the robust modes' updates per mode, per noise
    case, their cost against the LQR optimum, and :func:`coverage_table`.

    Parameters
    ----------
    report : dict
        From :func:`safety_study` (its ``settings`` name the critic, seed and confidence).
    directory : str or Path
        Where to write, e.g. ``docs/results``.
    command : str
        The command line that produced ``report``.

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    KeyError
        If ``report`` has no ``settings`` (it does not come from :func:`safety_study`).
    """
    settings = report["settings"]
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    direct = _DIRECT in settings["modes"]
    suffix = ("-vertex" if "vertex" in settings["modes"]
              else "-entrywise" if "entrywise" in settings["modes"] else "")
    suffix += "-direct" if direct else ""
    name = f"safety-{settings['critic']}-{round(100 * settings['confidence'])}{suffix}.md"
    text = results_fragment_header(
        command, seeds=settings["seed"], wall_time_s=report["timing"]["wall_seconds"],
        jobs=report["timing"].get("n_jobs"),
        setting=f"{report['runs']} runs of {len(report['by_mode'])} modes"
                f"{' and the direct design' if direct else ''}, critic "
                f"{settings['critic']!r}, nominal level {settings['confidence']}, "
                f"{settings['intervals_per_episode']} intervals per episode.")
    if direct:
        text += method_table(report) + "\n"
    text += _results_tables(report) + "\n" + coverage_table(report)
    path = directory / name
    path.write_text(text)
    return path


def format_summary(report: dict) -> str:
    """A plain-text summary of a study report (what the command line prints).

    Parameters
    ----------
    report : dict
        From :func:`safety_study` or :func:`summarize`.

    Returns
    -------
    str

    Raises
    ------
    KeyError
        If ``report`` lacks the keys :func:`summarize` writes.

    Examples
    --------
    >>> report = summarize([run_one(make_run(0, states=(2, 2)), n_iterations=1)])
    >>> print(format_summary(report).splitlines()[0])
    runs 1, update attempts 1
    """
    modes = report["by_mode"]
    box = report["by_box"]
    lines = [
        f"runs {report['runs']}, update attempts {report['updates_attempted']}",
        f"robust RL: accepted {report['robust_accepted_updates']}, rejected "
        f"{report['robust_rejected_updates']} {report['robust_rejected_by_reason']}",
        f"robust RL: destabilising accepted updates {report['robust_destabilizing_updates']} ("
        + ", ".join(f"{mode} {counts['destabilizing']}" for mode, counts in modes.items())
        + ")",
        f"robust RL: certificate failures on the true plant "
        f"{report['robust_certificate_failures']} of {report['robust_certificate_checked']}; "
        f"with a covering box {report['robust_certificate_failures_covered']} of "
        f"{report['robust_certificate_checked_covered']} (covering up to rounding: "
        f"{report['robust_certificate_failures_covered_numerically']} of "
        f"{report['robust_certificate_checked_covered_numerically']})",
        f"fallback gains applied {report['fallback']['applied']}, destabilising "
        f"{report['fallback']['destabilizing']}, certificate failures "
        f"{report['fallback']['certificate_failures']}",
        f"optimal RL (same estimates): destabilising {report['optimal_destabilizing_updates']} "
        f"of {report['optimal_updates']}",
        f"box coverage {_fmt(report['box_coverage'])} (per-coefficient boxes "
        f"{_fmt(box['per_coefficient']['box_rate'])}, joint boxes "
        f"{_fmt(box['joint']['box_rate'])}, nominal {report['confidence']}); noisy cases only "
        f"{_fmt(report['box_coverage_noisy'])}",
        "coverage per noise case (share of coefficients / whole box): " + "; ".join(
            f"case {case}: " + ", ".join(
                f"{box.replace('_', '-')} {_fmt(c['coefficient_rate'])} / {_fmt(c['box_rate'])}"
                for box, c in block["coverage"].items())
            for case, block in report["by_noise_case"].items()),
        f"certificate failure rate {_fmt(report['robust_certificate_failure_rate'])} "
        f"(allowed {_fmt(report['allowed_failure_rate'])})",
    ]
    direct = report["direct"]
    if direct["attempted"]:
        lines.append(
            f"direct design: accepted {direct['accepted']} of {direct['attempted']}, "
            f"destabilising {direct['destabilizing']}, certificate failures on the true plant "
            f"{direct['certificate_failures']} of {direct['certificate_checked']}; with a "
            f"covering ball {direct['certificate_failures_covered']} of "
            f"{direct['certificate_checked_covered']}; ball coverage "
            f"{_fmt(direct['set_coverage'])} (nominal {report['confidence']})")
    lines += [
        f"wall time {report['timing'].get('wall_seconds', float('nan')):.1f} s",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
