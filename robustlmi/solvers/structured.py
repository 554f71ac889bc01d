r"""Structured backend: the exact reduction of the policy-update SDP to a few scalars.

Without the gain bound, the ``K``-dependent part of the Schur complement is minimised in the
PSD order by completing the square (errata E14):

.. math::
    -\hat P B K - K^T B^T \hat P + \frac{1}{\gamma_2} K^T B^T B K
    \succeq -\gamma_2 \hat P \Pi \hat P, \qquad \Pi = B (B^T B)^{-1} B^T,

with equality at :math:`K^\star = \gamma_2 (B^T B)^{-1} B^T \hat P`. The SDP then collapses to

.. math::
    \alpha^\star = \max_{\gamma} \lambda_{\min}\bigl(-N(\gamma), H\bigr),

with :math:`N = M_0 + \gamma_1 G + \beta^2 (\gamma_1^{-1} + \gamma_2) I - \gamma_2 J` in general
mode (:math:`G = K_i^T B^T B K_i`, :math:`J = \hat P \Pi \hat P`) and
:math:`N = M_0 + \gamma_2 (C C^T - J)` in frequent mode. The objective is concave in
``gamma``, each evaluation is one symmetric eigenproblem, and the search is a nested
bracketing on the sign of the (super)gradient in ``log gamma``.

The answer is *proved* optimal for the full SDP, gain bound included, on every call:

* the optimal set at the maximiser is a matrix ball around ``K*``: when ``K*`` exceeds the
  gain bound, a member inside it is looked for along two ridge families (with and without
  the input metric ``B^T B``) and at the small-``gamma2`` end of a flat ridge of maximisers;
  if none is found, ``gamma2`` is capped at ``gain_bound / ||(B^T B)^{-1} B^T P_hat||`` so
  that ``K*`` meets the bound, which gives a feasible point but no proof: the backend hands
  off to an SDP solver (the bound may cut ``alpha``);
* a dual certificate ``Z = sum_k w_k v_k v_k^T``, built from the eigenvectors of the smallest
  eigenvalue at the maximiser with weights that cancel the supergradient, gives an upper
  bound on the SDP optimum by weak duality; the answer is accepted only when the gap between
  this bound and the achieved ``alpha`` is below ``GAP_RTOL = 1e-7`` relative (the SDP
  backends themselves stop at a 1e-8 gap). Otherwise: hand off.

The upper bound is rigorous for the SDP with the gain bound: every feasible point of that SDP
has ``gamma2 <= Gamma`` (from the ``U`` block with ``||K|| <= gain_bound`` and
``alpha >= 0``), so the dual function is evaluated over ``0 <= gamma2 <= Gamma``.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np
from scipy import linalg

from .. import config
from .._linalg import spectral_norm
from .._vectorize import svec, unsvec
from . import SolverOutcome, feasibility_tol

if TYPE_CHECKING:
    from ..lmi import PolicyLMI

__all__ = ["solve", "GAP_RTOL"]

#: The shipped default of ``robustlmi.config.defaults["structured.gap_rtol"]``, the relative
#: duality gap below which the reduction's answer is accepted as the SDP optimum. Kept for
#: backwards compatibility: :func:`solve` reads the config at call time, not this alias.
GAP_RTOL = config.defaults["structured.gap_rtol"]


class _Handoff(Exception):
    """The reduction cannot prove its answer; the reason is the message."""


class _Reduced:
    """``alpha(gamma) = lambda_min(-N(gamma), H)`` in the Cholesky coordinates of ``H``."""

    def __init__(self, lmi: PolicyLMI, saturated_vertex: bool = False):
        self.lmi = lmi
        n = lmi.n
        B = lmi.B
        if saturated_vertex:  # Θ = 0: no K in the LMI, so no completed square
            self.W = np.zeros((lmi.m, n))
        else:
            # one thin SVD gives the rank test and (B^T B)^{-1} B^T P_hat = V S^{-1} U^T P_hat
            U, singular, Vt = np.linalg.svd(B, full_matrices=False)
            if singular[-1] <= 1e-10 * singular[0]:
                raise _Handoff("B lacks full column rank; the completed square does not apply")
            self.W = Vt.T @ ((U.T @ lmi.P_hat) / singular[:, None])
        # C with C^T C = B^T B (m x m): ||B dK x|| = ||C dK x|| in the optimal-set test
        self.C = None if saturated_vertex else singular[:, None] * Vt
        # C^{-1} = V_B diag(1/s), and the row weights s_i^2 / max s^2 of the ridge family
        self.C_inverse = None if saturated_vertex else Vt.T / singular[None, :]
        self.input_metric = None if saturated_vertex else (singular / singular[0]) ** 2
        # spectral norms used by the starting point and the gain cap, computed once
        self.W_norm = spectral_norm(self.W)
        self.K_norm = spectral_norm(lmi.K_current)
        J = lmi.P_hat @ B @ self.W
        self.J = 0.5 * (J + J.T)
        self.L_inverse = lmi.H_factor_inverse  # H = L L^T, shared with the verification
        self.beta = lmi.beta
        self.general = lmi.mode == "general"
        self.G = lmi.G_i  # K_i^T B^T B K_i of Lemma 2 (general mode; None in frequent mode)
        self.M0 = lmi.M0
        self.CCt = lmi.CCt  # C C^T of Theorem 2 (frequent mode; None in general mode)
        self.A0 = self._transform(-self.M0)
        self.Jt = self._transform(self.J)
        if self.general:
            self.Gt = self._transform(self.G)
            self.Et = self._transform(np.eye(n))
        else:
            self.Dt = self.Jt - self._transform(self.CCt)
        self.evaluations = 0
        self.uses_gamma1 = lmi.uses_gamma1
        # d(-N)/d gamma2 is constant in the H = I coordinates
        self._d_gamma2 = (self.Jt - self.beta**2 * self.Et) if self.general else self.Dt
        self._last = None  # (gamma1, gamma2, values, vectors) of the last full decomposition
        self.exact_ceiling = None  # _gamma2_ceiling(exact=True), computed when first needed
        # the rows of M0, J and G (general) or C C^T (frequent): the certificate's traces
        # tr(Z X) are one matrix-vector product with them
        third = self.G if self.general else self.CCt
        self.trace_rows = np.stack([self.M0.ravel(), self.J.ravel(),
                                    (third if third is not None else np.zeros((n, n))).ravel()])

    @property
    def PB_norm(self) -> float:
        """``||P_hat B||`` (only the certificate's gain ceiling needs it)."""
        return spectral_norm(self.lmi.P_hat @ self.lmi.B)

    def _transform(self, X):
        """``L^{-1} X L^{-T}`` with the cached inverse factor (plain matrix products)."""
        Y = self.L_inverse @ X @ self.L_inverse.T
        return 0.5 * (Y + Y.T)

    def matrix(self, gamma1, gamma2):
        """``-N(gamma)`` in the coordinates where ``H = I``."""
        if not self.general:
            return self.A0 + gamma2 * self.Dt
        S = self.A0 + gamma2 * self._d_gamma2  # d(-N)/d gamma2 = Jt - beta^2 Et
        if self.uses_gamma1:
            S = S - gamma1 * self.Gt - (self.beta**2 / gamma1) * self.Et
        return S

    def original_matrix(self, gamma1, gamma2):
        """``-N(gamma)`` in the original coordinates (``L (-N~) L^T`` without the factor)."""
        if not self.general:
            S = -self.M0 - gamma2 * (self.CCt - self.J)
        else:
            S = -self.M0 + gamma2 * (self.J - self.beta**2 * np.eye(self.lmi.n))
            if self.uses_gamma1:
                S = S - gamma1 * self.G - (self.beta**2 / gamma1) * np.eye(self.lmi.n)
        return 0.5 * (S + S.T)

    def _decompose(self, gamma1, gamma2):
        """Full eigendecomposition of ``-N(gamma)``, reused when asked again at the same point."""
        last = self._last
        if last is not None and last[0] == gamma1 and last[1] == gamma2:
            return last[2], last[3]
        self.evaluations += 1
        values, vectors = np.linalg.eigh(self.matrix(gamma1, gamma2))
        self._last = (gamma1, gamma2, values, vectors)
        return values, vectors

    def evaluate(self, gamma1, gamma2, count: int = 1):
        """Smallest ``count`` eigenpairs of ``-N`` and the supergradient at the smallest."""
        if self.lmi.n <= 64:  # numpy's full eigh has far less call overhead here
            values, vectors = self._decompose(gamma1, gamma2)
            return values[:count], vectors[:, :count]
        self.evaluations += 1
        return linalg.eigh(self.matrix(gamma1, gamma2), subset_by_index=[0, count - 1])

    def local_model(self, t):
        """Value, gradient and Hessian of ``alpha`` in ``t = log gamma`` (Newton's model).

        ``t`` is ``(log gamma1, log gamma2)``, or ``(log gamma2,)`` without ``gamma1``. Uses the
        full eigendecomposition: for a simple smallest eigenvalue ``lambda_0`` with unit
        eigenvector ``u_0``, ``d lambda_0 = u_0^T dA u_0`` and the second derivative adds
        ``2 sum_j (u_0^T A_k u_j)(u_j^T A_l u_0) / (lambda_0 - lambda_j)``. Returns ``None``
        for the Hessian when the smallest eigenvalue is (nearly) multiple: ``alpha`` has a kink.
        """
        gamma1, gamma2 = _gammas(self, t)
        values, vectors = self._decompose(gamma1, gamma2)
        u0 = vectors[:, 0]
        d2 = self._d_gamma2 @ u0
        lam0 = float(values[0])
        if self.uses_gamma1:
            gammas = np.array((gamma1, gamma2))
            Et_u0 = self.Et @ u0
            d1 = (self.beta**2 / gamma1**2) * Et_u0 - self.Gt @ u0
            coupling = np.array((d1, d2)) @ vectors  # (k, j): u_j^T A_k u_0
        else:
            gammas = np.array((gamma2,))
            coupling = (d2 @ vectors)[None, :]
        gradient = gammas * coupling[:, 0]
        if values.size > 1 and (values[1] - lam0
                                <= 1e-9 * max(1.0, abs(lam0), abs(float(values[-1])))):
            return lam0, gradient, None
        tail = coupling[:, 1:]
        second = 2.0 * (tail / (lam0 - values[1:])) @ tail.T
        if self.uses_gamma1:  # d^2 A / d gamma1^2 = -2 beta^2 / gamma1^3 E
            second[0, 0] += (-2.0 * self.beta**2 / gamma1**3) * float(u0 @ Et_u0)
        hessian = (gammas[:, None] * gammas) * second
        hessian.flat[:: gammas.size + 1] += gradient
        return lam0, gradient, hessian

    def smooth_model(self, t, tau):
        """Value, gradient and Hessian in ``t = log gamma`` of the soft minimum
        ``f = -tau log sum_j exp(-lambda_j / tau)`` of the eigenvalues of ``-N``.

        ``lambda_min - tau log n <= f <= lambda_min``, and ``f`` is smooth where ``alpha`` has a
        kink (a multiple smallest eigenvalue). With ``p = softmax(-lambda / tau)`` the gradient
        is ``sum_j p_j u_j^T A_k u_j``; the Hessian adds the second derivative of the spectral
        function, ``sum_ij (U^T A_k U)_ij (U^T A_l U)_ij g^[1](lambda_i, lambda_j)`` with the
        first divided difference of ``g' = -p / tau`` (Daleckii-Krein), minus the outer product
        of the gradient over ``tau``. ``Z = sum_j p_j u_j u_j^T`` is the dual matrix whose
        supergradient vanishes at the smoothed maximiser.
        """
        gamma1, gamma2 = _gammas(self, t)
        values, vectors = self._decompose(gamma1, gamma2)
        shifted = (values - values[0]) / tau
        weights = np.exp(-shifted)
        total = float(weights.sum())
        p = weights / total
        value = float(values[0] - tau * np.log(total))
        if self.uses_gamma1:
            gammas = np.array([gamma1, gamma2])
            derivatives = [self.derivative(0, gamma1), self._d_gamma2]
        else:
            gammas = np.array([gamma2])
            derivatives = [self._d_gamma2]
        rotated = [vectors.T @ Dk @ vectors for Dk in derivatives]
        first = np.array([float(np.diagonal(Ek) @ p) for Ek in rotated])
        # divided differences of p: (p_i - p_j) / (lambda_i - lambda_j) = -q phi(a) / tau with
        # q = max(p_i, p_j), a = -|s_i - s_j| and phi(a) = expm1(a) / a (no overflow)
        a = -np.abs(shifted[:, None] - shifted[None, :])
        with np.errstate(divide="ignore", invalid="ignore"):
            phi = np.where(a < -1e-8, np.expm1(a) / a, 1.0 + 0.5 * a)
        weight = np.maximum(p[:, None], p[None, :]) * phi
        k = len(rotated)
        second = np.empty((k, k))
        for i in range(k):
            for j in range(i, k):
                second[i, j] = second[j, i] = -float(np.sum(rotated[i] * rotated[j] * weight))
        second = (second + np.outer(first, first)) / tau
        if self.uses_gamma1:  # d^2 A / d gamma1^2 = -2 beta^2 / gamma1^3 E
            second[0, 0] += float(np.diagonal(vectors.T @ self.Et @ vectors) @ p) * (
                -2.0 * self.beta**2 / gamma1**3)
        gradient = gammas * first
        hessian = np.outer(gammas, gammas) * second + np.diag(gradient)
        return value, gradient, hessian

    def derivative(self, k, gamma1):
        """``d(-N)/d gamma_k`` in the ``H = I`` coordinates (``k = 0``: gamma1, 1: gamma2)."""
        if k == 1:
            return self._d_gamma2
        if not self.general:
            return np.zeros_like(self.Dt)
        return -self.Gt + (self.beta**2 / gamma1**2) * self.Et

    def gradient(self, u, gamma1):
        """``(d alpha / d gamma1, d alpha / d gamma2)`` along the unit eigenvector ``u``."""
        d2 = float(u @ self._d_gamma2 @ u)
        if not self.uses_gamma1:
            return 0.0, d2
        return float(u @ self.derivative(0, gamma1) @ u), d2


def _bracket_root(func, start, lower_limit, upper_limit):
    """A bracket ``[a, b]`` of ``log gamma`` with ``func(a) >= 0 >= func(b)`` (func decreasing).

    Returns ``(a, b, fa, fb)``; ``a`` or ``b`` may sit at a limit when the sign does not change
    inside the range.
    """
    a = b = start
    fa = fb = func(start)
    step = np.log(10.0)
    while fa < 0 and a > lower_limit:
        b, fb = a, fa
        a = max(a - step, lower_limit)
        fa = func(a)
    while fb > 0 and b < upper_limit:
        a, fa = b, fb
        b = min(b + step, upper_limit)
        fb = func(b)
    return a, b, fa, fb


def _maximise_1d(func, start, lower_limit, upper_limit):
    """Maximiser of a concave function of ``t = log gamma`` from its supergradient sign."""
    a, b, fa, fb = _bracket_root(func, start, lower_limit, upper_limit)
    if fa < 0:  # decreasing everywhere in range: maximiser at the lower limit
        return a, "lower"
    if fb > 0:  # increasing everywhere in range: maximiser at the upper limit
        return b, "upper"
    if fa == 0:
        return a, "interior"
    if fb == 0:
        return b, "interior"
    from scipy import optimize  # the fallbacks only (scipy.optimize takes 0.25 s to import)

    return optimize.brentq(func, a, b, xtol=1e-13, rtol=4 * np.finfo(float).eps), "interior"


def _ascent_direction(hessian, gradient):
    """Newton's step ``-h^{-1} g`` where ``h`` is negative definite, else a scaled gradient step.

    ``h`` is at most 2 x 2, so its eigenvalues and inverse are written out (numpy's general
    routines cost more in call overhead than the arithmetic here).
    """
    if gradient.size == 1:
        curvature = float(hessian[0, 0])
        if curvature < 0:
            return gradient / -curvature
        return gradient / max(1.0, abs(curvature))
    a, b, d = float(hessian[0, 0]), float(hessian[0, 1]), float(hessian[1, 1])
    mean, radius = 0.5 * (a + d), float(np.hypot(0.5 * (a - d), b))
    if mean + radius < 0:  # both eigenvalues negative
        det = a * d - b * b
        g0, g1 = float(gradient[0]), float(gradient[1])
        return np.array([-(d * g0 - b * g1) / det, -(a * g1 - b * g0) / det])
    return gradient / max(1.0, abs(mean) + radius)


def _newton(reduced, t, log_cap, *, max_iter: int = 60, tau: float | None = None):
    """Damped, projected Newton ascent on ``alpha(exp(t))`` with ``t[-1] <= log_cap``.

    Returns ``(t, converged)``: the best point reached, and whether the (projected) gradient
    vanished there. It stops early, unconverged, at a kink: a multiple smallest eigenvalue,
    or a step that must be halved more than twice (the conical point of :func:`_coalesce`
    or the smoothed continuation of :func:`_smoothed_newton` then takes over from the point
    reached). At the cap ``log gamma2`` is held and only ``log gamma1`` moves. With ``tau`` it
    ascends the soft minimum of :meth:`_Reduced.smooth_model` instead, which has no kink.
    """
    t = np.array(t, dtype=float)
    t[-1] = min(t[-1], log_cap)
    if tau is None:
        model = reduced.local_model
    else:
        def model(point):
            return reduced.smooth_model(point, tau)
    value, gradient, hessian = model(t)
    for _ in range(max_iter):
        held = t[-1] >= log_cap - 1e-12 and gradient[-1] > 0  # held at the cap
        g = gradient[:-1] if held else gradient
        if g.size == 0 or float(np.abs(g).max()) <= 1e-10 * max(1.0, abs(value)):
            return t, True
        if hessian is None:
            return t, False
        step = np.zeros_like(t)
        if held:
            step[:-1] = _ascent_direction(hessian[:-1, :-1], g)
        else:
            step[:] = _ascent_direction(hessian, g)
        step_length = float(np.abs(step).max())
        if step_length > 2.0:
            step *= 2.0 / step_length
        for _ in range(2 if tau is None else 40):
            candidate = t + step
            candidate[-1] = min(candidate[-1], log_cap)
            new_value, new_gradient, new_hessian = model(candidate)
            if new_value >= value - 1e-14 * max(1.0, abs(value)):
                break
            step *= 0.5
        else:
            return t, False
        if float(np.abs(candidate - t).max()) <= 1e-15:
            return candidate, False
        t, value, gradient, hessian = candidate, new_value, new_gradient, new_hessian
    return t, False


def _starting_point(reduced, gamma2_cap, scale):
    """``log gamma`` to start Newton from.

    ``gamma2`` makes ``||K*|| = ||gamma2 W||`` ten times ``||K_i||`` (capped at the gain
    bound); ``gamma1`` balances ``gamma1 u^T G u`` against ``beta^2 / gamma1 u^T u`` with the
    traces in the ``H = I`` coordinates standing in for the unknown eigenvector. On random
    update problems (``benchmarks/bench.py``'s family and a wider one of random gains,
    weights and box sizes, n = 2..64) this start needed fewer evaluations in all than the
    best point of a coarse grid around ``||K_i|| / ||W||``, grid included.
    """
    lmi = reduced.lmi
    W_norm = reduced.W_norm
    base2 = reduced.K_norm / W_norm if W_norm > 0 else 1.0
    if not np.isfinite(base2) or base2 <= 0:
        base2 = scale()["gamma2"]
    gamma2 = min(10.0 * base2, gamma2_cap)
    if not reduced.uses_gamma1:
        return np.log([gamma2])
    trace_G = float(np.trace(reduced.Gt))
    gamma1 = (lmi.beta * np.sqrt(float(np.trace(reduced.Et)) / trace_G) if trace_G > 0
              else 1.0)
    return np.log([gamma1, gamma2])


def _smoothed_newton(reduced, t, log_cap):
    """Newton on the soft minimum with ``tau`` shrinking 10-fold per stage (a kink).

    The first ``tau`` is the spread of the two smallest eigenvalues at ``t`` (clipped to
    ``[final, 1e-2 max(1, |alpha|)]``). Each stage starts from the previous maximiser; the last
    one has ``tau log n <= 1e-10 max(1, |alpha|)``, so the exact ``alpha`` at its maximiser is
    within that of the optimum. A stage that stops unconverged (rounding, at a tiny ``tau``)
    ends the continuation at the last converged point. Returns ``None`` when the first stage
    fails (the bracketing search then decides).
    """
    values, _ = reduced.evaluate(*_gammas(reduced, t), min(2, reduced.lmi.n))
    scale = max(1.0, abs(float(values[0])))
    final = 1e-10 * scale / np.log(max(reduced.lmi.n, 2))
    # start at the spread of the two smallest eigenvalues where Newton stopped (near a kink
    # it is small, and the stages above it would only re-find the same point)
    spread = float(values[1] - values[0]) if values.size > 1 else 1e-2 * scale
    tau = float(np.clip(spread, final, 1e-2 * scale))
    best = None
    while True:
        point, converged = _newton(reduced, t, log_cap, tau=tau, max_iter=30)
        if not converged:
            return best
        best = t = point
        if tau <= final:
            return best
        tau = max(tau * 0.1, final)


def _gammas(reduced, t):
    """``(gamma1, gamma2)`` at ``t = log gamma`` (``gamma1 = 1`` when it is not used)."""
    gamma = np.exp(np.asarray(t, dtype=float))
    if reduced.uses_gamma1:
        return float(gamma[0]), float(gamma[1])
    return 1.0, float(gamma[0])


def _search(reduced, gamma2_cap, scale):
    """Nested maximisation: over ``log gamma1`` inside, ``log gamma2`` outside."""
    log_cap = np.log(gamma2_cap)
    limit = 40.0 * np.log(10.0)  # gamma within 1e-40 .. 1e40 of its scale

    def inner(gamma2, start):
        if not reduced.uses_gamma1:
            return 1.0
        def slope(t1):
            gamma1 = np.exp(t1)
            _, vectors = reduced.evaluate(gamma1, gamma2)
            return gamma1 * reduced.gradient(vectors[:, 0], gamma1)[0]

        t1, where = _maximise_1d(slope, start, start - limit, start + limit)
        if where != "interior":
            raise _Handoff(f"the gamma1 search ran to its {where} limit")
        return float(np.exp(t1))

    scale = scale()
    state = {"t1": np.log(scale["gamma1"])}

    def outer_slope(t2):
        gamma2 = np.exp(t2)
        gamma1 = inner(gamma2, state["t1"])
        state["t1"] = np.log(gamma1)
        _, vectors = reduced.evaluate(gamma1, gamma2)
        return gamma2 * reduced.gradient(vectors[:, 0], gamma1)[1]

    start = min(np.log(scale["gamma2"]), log_cap)
    t2, where = _maximise_1d(outer_slope, start, start - limit, log_cap)
    gamma2 = float(np.exp(t2))
    gamma1 = inner(gamma2, state["t1"])
    return gamma1, gamma2, where == "upper"


def _eigenspace_weights(reduced, vectors, gamma1, gamma2):
    """``Y ⪰ 0``, ``tr Y = 1``, with ``tr(Y U^T dA_k U) = 0`` for both multipliers.

    At a maximiser where the smallest eigenvalue is ``r``-fold, the supergradients are
    ``{tr(Y U^T (dA/dgamma_k) U)} : Y ⪰ 0, tr Y = 1}``; a ``Y`` that cancels them gives the dual
    certificate ``Z = L^{-T} U Y U^T L^{-1}``. Found by a tiny feasibility SDP (``r <= 4``);
    ``None`` when it has no solution (the answer then goes to the gap test with a diagonal
    ``Y`` from non-negative least squares).
    """
    r = vectors.shape[1]
    if r == 1:
        return np.ones((1, 1))
    import clarabel
    from scipy import sparse

    derivatives = []
    for k, gamma in ((0, gamma1), (1, gamma2)):
        if k == 0 and not reduced.uses_gamma1:
            continue
        Dk = reduced.derivative(k, gamma1)
        derivatives.append(gamma * (vectors.T @ Dk @ vectors))
    rows = [svec(0.5 * (M + M.T)) for M in derivatives] + [svec(np.eye(r))]
    A = np.vstack(rows + [-np.eye(r * (r + 1) // 2)])
    b = np.r_[np.zeros(len(derivatives)), 1.0, np.zeros(r * (r + 1) // 2)]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    size = r * (r + 1) // 2
    solver = clarabel.DefaultSolver(
        sparse.csc_matrix((size, size)), np.zeros(size), sparse.csc_matrix(A), b,
        [clarabel.ZeroConeT(len(rows)), clarabel.PSDTriangleConeT(r)], settings,
    )
    from .clarabel_backend import solve_guarded

    solution = solve_guarded(solver)
    if solution is None or str(solution.status).split(".")[-1] != "Solved":
        return None
    Y = unsvec(np.array(solution.x), r)  # Clarabel's PSD-triangle layout, errata E19
    eigenvalues, eigenvectors = np.linalg.eigh(Y)
    Y = (eigenvectors * np.clip(eigenvalues, 0.0, None)) @ eigenvectors.T
    return Y / np.trace(Y)


def _dual_matrix(reduced, gamma1, gamma2):
    """``Z = V Y V^T ⪰ 0`` with ``tr(Z H) = 1`` from the eigenspace at ``(gamma1, gamma2)``."""
    n = reduced.lmi.n
    values, vectors = reduced.evaluate(gamma1, gamma2, min(n, 4))
    cluster = values - values[0] <= 1e-6 * max(1.0, abs(values[0]))
    vectors = vectors[:, cluster]
    Y = _eigenspace_weights(reduced, vectors, gamma1, gamma2)
    if Y is None:
        gradients = np.array([reduced.gradient(vectors[:, k], gamma1)
                              for k in range(vectors.shape[1])])
        scaled = gradients * np.array([gamma1, gamma2])
        weight_row = 1e3 * max(1.0, float(np.abs(scaled).max()))
        system = np.vstack([scaled.T, np.full(vectors.shape[1], weight_row)])
        from scipy import optimize

        weights = optimize.nnls(system, np.r_[0.0, 0.0, weight_row])[0]
        Y = np.diag(weights / weights.sum())
    V = reduced.L_inverse.T @ vectors  # L^{-T} U
    return V @ Y @ V.T


def _dual_terms(reduced, Z):
    """``(value, violation)``: the dual function at ``Z`` is ``value + Gamma max(0, violation)``.

    ``value = -tr(Z M0) - 2 beta sqrt(tr(Z G) tr Z)`` (general) or ``-tr(Z M0)`` (frequent);
    ``violation`` is the coefficient of ``gamma2`` in the Lagrangian, ``tr(Z (J - beta^2 I))``
    or ``tr(Z (J - C C^T))``.
    """
    lmi = reduced.lmi
    # tr(Z M0), tr(Z J) and tr(Z G) or tr(Z C C^T) in one matrix-vector product
    traces = reduced.trace_rows @ Z.ravel()
    value, trace_jz = -float(traces[0]), float(traces[1])
    if reduced.general:
        trace_z = float(np.trace(Z))
        if reduced.uses_gamma1:
            value -= 2.0 * lmi.beta * np.sqrt(max(float(traces[2]), 0.0) * trace_z)
        return value, trace_jz - lmi.beta**2 * trace_z
    return value, trace_jz - float(traces[2])


def _gamma2_ceiling(reduced, *, exact: bool = True):
    """``Gamma``: no feasible point of the full SDP with ``alpha >= 0`` has ``gamma2 > Gamma``.

    From the ``U`` block (``x^T U x <= 0`` for every unit ``x``) with ``||K|| <= gain_bound``
    and ``H ≻ 0``: general mode gives ``beta^2 gamma2 <= x^T (-M0) x + 2 ||P_hat B|| gain_bound``,
    frequent mode ``gamma2 x^T C C^T x <= x^T (-M0) x + 2 ||P_hat B|| gain_bound``. Any unit
    ``x`` gives a valid ceiling; ``exact=True`` takes the best one (an eigendecomposition),
    ``exact=False`` a coordinate vector and the Frobenius norm in place of ``||P_hat B||`` (a
    looser ceiling in ``O(n^2)``, enough to bound the search).
    """
    lmi = reduced.lmi
    if exact and reduced.exact_ceiling is not None:  # a property of the problem: once
        return reduced.exact_ceiling
    if exact:
        PB_norm = reduced.PB_norm
    else:
        PB = lmi.P_hat @ lmi.B
        PB_norm = float(np.sqrt(np.vdot(PB, PB)))  # Frobenius
    if reduced.general:
        if lmi.beta == 0:
            return np.inf
        if exact:
            eig_min = float(np.linalg.eigvalsh(-reduced.M0)[0])
        else:
            eig_min = -float(reduced.M0.diagonal().max())
        ceiling = max(0.0, (eig_min + 2.0 * PB_norm * lmi.gain_bound) / lmi.beta**2)
    else:
        if exact:
            top_value, top_vector = np.linalg.eigh(reduced.CCt)
            x = top_vector[:, -1]
            top, quadratic = float(top_value[-1]), float(x @ reduced.M0 @ x)
        else:
            j = int(reduced.CCt.diagonal().argmax())  # x = e_j: x^T M0 x = M0_jj
            top, quadratic = float(reduced.CCt[j, j]), float(reduced.M0[j, j])
        ceiling = (np.inf if top <= 0 else
                   max(0.0, (-quadratic + 2.0 * PB_norm * lmi.gain_bound) / top))
    if exact:
        reduced.exact_ceiling = ceiling
    return ceiling


def _certificate(reduced, gamma1, gamma2, alpha):
    """Weak-duality upper bound on the SDP optimum, from eigenspaces at or near the maximiser.

    Any ``Z ⪰ 0`` with ``tr(Z H) = 1`` gives a valid bound. The ``gamma2`` coefficient
    (``violation``) of the Lagrangian must be ``<= 0`` for the bound to be tight; if it is
    slightly positive at the maximiser (a rounding-level supergradient), the ``Z`` of a point
    just beyond it in ``gamma2`` is mixed in so that the combination has zero coefficient.
    """
    ceilings: list[float] = []  # computed only if a gamma2 coefficient is positive

    def bound(value, violation):
        if violation <= 0:
            return value
        if not ceilings:
            ceilings.append(_gamma2_ceiling(reduced))
        ceiling = ceilings[0]
        return value + violation * ceiling if np.isfinite(ceiling) else np.inf

    Z = _dual_matrix(reduced, gamma1, gamma2)
    value, violation = _dual_terms(reduced, Z)
    best = bound(value, violation)
    if violation > 0 and best - value > 1e-10 * max(1.0, abs(value)):
        # the penalty is not negligible: mix in the dual matrix of a point just beyond, first
        # at twice the distance Newton's model puts the maximiser at, then ever farther
        predicted = _beyond_maximiser(reduced, gamma1, gamma2)
        steps = (1e-10, 1e-8, 1e-6, 1e-4)
        if predicted is not None:
            steps = (predicted, *(step for step in steps if step > predicted))
        for relative in steps:
            Z_far = _dual_matrix(reduced, gamma1, gamma2 * (1 + relative))
            value_far, violation_far = _dual_terms(reduced, Z_far)
            best = min(best, bound(value_far, violation_far))  # any Z is a valid bound
            if violation_far < 0:
                # aim a little below zero so that rounding cannot leave it positive
                target = max(violation_far, -1e-9 * abs(violation_far - violation) - 1e-15)
                theta = (violation_far - target) / (violation_far - violation)  # weight on Z
                Z_mix = theta * Z + (1 - theta) * Z_far
                best = min(best, bound(*_dual_terms(reduced, Z_mix)))
                break
    return float(best)


def _beyond_maximiser(reduced, gamma1, gamma2):
    """The relative step in ``gamma2`` (``gamma1`` held) to twice the distance of the
    maximiser along it by Newton's model at the point, or ``None`` where the model does not
    predict one (``alpha`` not increasing there, or not strictly concave along ``gamma2``).

    Uses the full decomposition at the point, which its dual matrix has just computed
    (``n <= 64``; above, where only a few eigenpairs are computed, it returns ``None``): the
    first and second derivatives of the smallest eigenvalue along ``gamma2`` are those of
    :meth:`_Reduced.local_model` for the ``log gamma2`` coordinate alone.
    """
    if reduced.lmi.n > 64:
        return None
    values, vectors = reduced.evaluate(gamma1, gamma2, reduced.lmi.n)
    if values.size < 2 or values[1] - values[0] <= 1e-9 * max(1.0, abs(values[0]),
                                                             abs(values[-1])):
        return None
    coupling = vectors.T @ (reduced._d_gamma2 @ vectors[:, 0])
    slope = gamma2 * float(coupling[0])
    curvature = (gamma2**2 * 2.0 * float(np.sum(coupling[1:] ** 2 / (values[0] - values[1:])))
                 + slope)
    if not (slope > 0 and curvature < 0):
        return None
    relative = float(np.expm1(2.0 * slope / -curvature))
    return relative if 1e-16 < relative < 1e-4 else None


def _solve_reduced(reduced, gamma2_cap, lmi, *, gain_capped: bool = False,
                   gap_rtol: float | None = None):
    """Maximiser, value and certified upper bound of one reduced problem.

    The search keeps ``gamma2 <= gamma2_cap``. A cap that only bounds the search (the
    ceiling of :func:`_gamma2_ceiling`, which no feasible point exceeds) leaves the certificate
    valid. A cap chosen so that ``K*`` meets the gain bound (``gain_capped=True``) makes a
    maximiser held at it a feasible lower bound only: its upper bound is then ``inf``.

    Newton answers almost always. Where it stops unconverged, the point it reached (a flat
    ridge of maximisers slows Newton without a kink), then in general mode the conical point
    of :func:`_coalesce` and the smoothed continuation of :func:`_smoothed_newton`, in
    frequent mode (one multiplier) Brent's method of :func:`_bracketed_1d`, are tried, each
    accepted only when its certificate closes the gap; the bracketing search of
    :func:`_search` is the last resort.
    """
    gamma2_cap = float(min(gamma2_cap, 1e40))
    if gap_rtol is None:
        gap_rtol = config.defaults["structured.gap_rtol"]

    def scale() -> dict:  # typical multiplier sizes, only needed by the fallbacks
        values = dict(zip(lmi.variable_names, lmi.variable_scale()[lmi.m * lmi.n:],
                          strict=True))
        values.setdefault("gamma1", 1.0)
        return values

    def finish(gamma1, gamma2, at_cap):
        values, _ = reduced.evaluate(gamma1, gamma2)
        alpha = float(values[0])
        if at_cap and gain_capped:  # feasible (a lower bound) but its optimality is not shown
            return gamma1, gamma2, alpha, np.inf, at_cap
        return gamma1, gamma2, alpha, _certificate(reduced, gamma1, gamma2, alpha), at_cap

    log_cap = float(np.log(gamma2_cap))
    start = _starting_point(reduced, gamma2_cap, scale)
    t, converged = _newton(reduced, start, log_cap)
    if converged:
        return finish(*_gammas(reduced, t), t[-1] >= log_cap - 1e-12)
    # a kink (a multiple smallest eigenvalue) or a flat ridge stopped Newton at t; the point
    # reached may already be proved optimal (a flat ridge), else the kink methods take over
    best = None
    methods = ((_reached, _coalesce, _smoothed_newton) if reduced.uses_gamma1
               else (_reached, _bracketed_1d))
    for method in methods:
        point = method(reduced, t, log_cap)
        if point is None:
            continue
        answer = finish(*_gammas(reduced, point), point[-1] >= log_cap - 1e-12)
        if best is None or answer[3] - answer[2] < best[3] - best[2]:
            best = answer
        if answer[3] - answer[2] <= gap_rtol * max(1.0, abs(answer[2])):
            return answer
    searched = finish(*_search(reduced, gamma2_cap, scale))
    if best is not None and best[3] - best[2] < searched[3] - searched[2]:
        return best
    return searched


def _smallest_passing(test, low, high, steps):
    """``(low, high)`` after ``steps`` bisections of a monotone test that fails at ``low`` and
    passes at ``high`` (``high`` always passes)."""
    for _ in range(steps):
        middle = 0.5 * (low + high)
        if test(middle):
            high = middle
        else:
            low = middle
    return low, high


def _smallest_passing_grid(passes, low, high, steps, bits):
    """:func:`_smallest_passing` for a test of an array of points: the grid of ``2^steps``
    cells of ``[low, high]`` is searched ``bits`` levels at a time, one call of ``passes`` on
    the ``2^bits - 1`` inner points of the current cell per stage, in place of ``bits``
    bisections. For a monotone test the answer is the bisection's: the cell of the grid
    whose upper end is the first point that passes (``high`` always passes)."""
    while steps > 0:
        level = min(bits, steps)
        count = 2**level
        points = low + (high - low) * (np.arange(1, count) / count)
        passed = np.flatnonzero(passes(points))
        first = int(passed[0]) if passed.size else count - 1  # index of the cell's upper end
        low, high = (float(points[first - 1]) if first > 0 else low,
                     float(points[first]) if first < count - 1 else high)
        steps -= level
    return low, high


def _best_gamma1(reduced, gamma2, t1, *, max_iter: int = 30):
    """``(alpha, gamma1)`` maximising ``alpha`` over ``gamma1`` at fixed ``gamma2``.

    Newton on ``log gamma1`` with halving steps (the one-dimensional part of
    :meth:`_Reduced.local_model`); without ``gamma1`` it is ``alpha(gamma2)``.
    """
    if not reduced.uses_gamma1:
        values, _ = reduced.evaluate(1.0, gamma2)
        return float(values[0]), 1.0
    log2 = float(np.log(gamma2))
    value, gradient, hessian = reduced.local_model(np.array([t1, log2]))
    for _ in range(max_iter):
        g = float(gradient[0])
        if abs(g) <= 1e-12 * max(1.0, abs(value)):
            break
        curvature = float(hessian[0, 0]) if hessian is not None else 0.0
        step = g / -curvature if curvature < 0 else g / max(1.0, abs(curvature))
        step = float(np.clip(step, -2.0, 2.0))
        for _ in range(20):
            candidate = reduced.local_model(np.array([t1 + step, log2]))
            if candidate[0] >= value - 1e-15 * max(1.0, abs(value)):
                break
            step *= 0.5
        else:
            break
        t1 += step
        value, gradient, hessian = candidate
    return float(value), float(np.exp(t1))


def _plateau_member(reduced, gamma1, gamma2, alpha, level, target, gain_bound):
    """A bounded member at a smaller ``gamma2`` that still reaches ``alpha - level``.

    The maximisers of ``alpha(gamma)`` may form a flat ridge, and ``K* = gamma2 W`` grows with
    ``gamma2``: the member inside the gain bound may exist only at the ridge's small-``gamma2``
    end. Bisection on ``log gamma2`` (``gamma1`` re-maximised at each point by
    :func:`_best_gamma1`) finds the smallest ``gamma2`` whose best ``alpha`` is at least
    ``alpha - level``; the ridge family of :func:`_bounded_member` is tried there at ``target``
    (below ``alpha - level``) and at four points between it and ``gamma2``. Returns
    ``(K, gamma1, gamma2)`` or ``None``.
    """
    t2_top = float(np.log(gamma2))
    t1 = float(np.log(gamma1))
    floor = alpha - level

    def reaches(t2):
        nonlocal t1
        value, best = _best_gamma1(reduced, float(np.exp(t2)), t1)
        if value >= floor:
            t1 = float(np.log(best))
        return value >= floor, best

    low, high = t2_top - 46.0, t2_top
    if reaches(low)[0]:
        high = low
    else:  # log gamma2 to 46 / 2^16: far finer than the members differ
        high = _smallest_passing(lambda t2: reaches(t2)[0], low, high, 16)[1]
    for t2 in np.linspace(high, t2_top, 5, endpoint=False):
        ok, g1 = reaches(float(t2))
        if not ok:
            continue
        g2 = float(np.exp(t2))
        K = _bounded_member(reduced, g1, g2, target, gain_bound)
        if K is not None:
            return K, g1, g2
    return None


def _bracketed_1d(reduced, t, log_cap):
    """One multiplier (frequent mode): the root of the supergradient in ``log gamma2`` by a
    bracket from ``t`` and Brent's method, which no near-crossing of eigenvalues slows."""
    def slope(t2):
        gamma2 = float(np.exp(t2))
        _, vectors = reduced.evaluate(1.0, gamma2)
        return gamma2 * reduced.gradient(vectors[:, 0], 1.0)[1]

    start = float(min(t[-1], log_cap))
    t2, _ = _maximise_1d(slope, start, start - 40.0 * np.log(10.0), log_cap)
    return np.array([t2])


def _reached(reduced, t, log_cap):
    """The point where Newton stopped (its certificate decides whether it is optimal)."""
    return t


def _coalesce(reduced, t, log_cap, *, max_iter: int = 20):
    """The nearby point where the two smallest eigenvalues of ``-N`` meet (general mode).

    A double eigenvalue has codimension 2 among symmetric matrices, so in the two multipliers
    it occurs at isolated (conical) points, and a maximum of ``alpha`` at a kink is one of
    them. Newton's method on ``F = (lambda_0 - lambda_1, 0)`` in the basis of the two
    eigenvectors, with the Jacobian ``((U^T A_k U)_00 - (U^T A_k U)_11, 2 (U^T A_k U)_01)``
    of degenerate perturbation theory, converges to it quadratically. Returns ``None`` in
    frequent mode (one multiplier: no conical points) or when Newton does not converge; the
    certificate decides whether the point is the maximiser.
    """
    if not reduced.uses_gamma1:
        return None
    t = np.array(t, dtype=float)
    for _ in range(max_iter):
        gamma1, gamma2 = _gammas(reduced, t)
        values, vectors = reduced.evaluate(gamma1, gamma2, 2)
        spread = float(values[1] - values[0])
        if spread <= 1e-13 * max(1.0, abs(float(values[0]))):
            return t
        U = vectors[:, :2]
        jacobian = np.empty((2, 2))
        for k, gamma in ((0, gamma1), (1, gamma2)):
            block = U.T @ reduced.derivative(k, gamma1) @ U
            jacobian[:, k] = gamma * np.array([block[0, 0] - block[1, 1], 2.0 * block[0, 1]])
        try:
            step = np.linalg.solve(jacobian, [-(values[0] - values[1]), 0.0])
        except np.linalg.LinAlgError:
            return None
        length = float(np.max(np.abs(step)))
        if not np.isfinite(length):
            return None
        if length > 1.0:
            step /= length
        t = t + step
        if t[-1] > log_cap:
            return None
    return None


def _bounded_member(reduced, gamma1, gamma2, alpha, gain_bound):
    r"""A gain that reaches ``alpha`` at ``(gamma1, gamma2)`` with ``||K||_2 <= gain_bound``.

    At fixed multipliers the gains that reach ``alpha`` form the set (completed square,
    errata E14)

    .. math::
        \tfrac{1}{\gamma_2} (K - K^\star)^T B^T B (K - K^\star) \preceq S,
        \qquad S = -N(\gamma) - \alpha H \succeq 0,

    a matrix ball around :math:`K^\star`, flat along the eigenvectors of ``S`` whose
    eigenvalues vanish at the optimum. With the thin SVD ``B = U_B diag(s) V_B^T``, ``C = diag(s)
    V_B^T`` (so ``C^T C = B^T B``) and ``Delta = C (K - K^\star)``, the members of least
    Frobenius norm for a weighted distance to ``K*`` are the ridge family

    .. math::
        K(\lambda) = \arg\min_K \|K\|_F^2 + \lambda \operatorname{tr}
        \bigl(\Delta S^{-1} \Delta^T\bigr), \qquad
        \Delta(\lambda)_{ij} = -\frac{\sigma_j}{\sigma_j + \lambda s_i^2} A_{ij}

    in the coordinates ``S = V diag(sigma) V^T`` (columns) and ``V_B`` (rows), with
    ``A = C K* V`` (the stationarity condition ``C^{-T} C^{-1} Delta + lambda Delta S^{-1} =
    -C^{-T} K*`` is diagonal there, because ``C C^T = diag(s^2)``). The membership test is the
    ``m x m`` condition :math:`\lambda_{\max}(\Delta S^{-1} \Delta^T) \preceq \gamma_2`, i.e.
    :math:`\sum_j \sigma_j a_{ij} a_{kj} / ((\sigma_j + \lambda s_i^2)(\sigma_j + \lambda
    s_k^2))`, decreasing in ``lambda``. The smallest ``lambda`` that passes it is found by
    bisection on ``log lambda``, after one ``n x n`` eigendecomposition: first between the
    trace tests ``tr <= gamma2`` (sufficient) and ``tr <= m gamma2`` (necessary), then by the
    ``m x m`` eigenvalue test. The family is first tried without the input metric (``s_i``
    replaced by one: cheaper, and its member often has the smaller spectral norm); with
    several inputs of unequal ``s_i``, the exact family above is tried when that member
    exceeds the bound (neither family's member has the least spectral norm in general).
    Returns ``None`` when no member meets the gain bound (the bound may then cut ``alpha``).
    """
    lmi = reduced.lmi
    sigma, V = np.linalg.eigh(reduced.original_matrix(gamma1, gamma2) - alpha * lmi.H)
    sigma = np.clip(sigma, 0.0, None)
    A = reduced.C @ ((gamma2 * reduced.W) @ V)  # C K* V
    metrics = [None]
    if A.shape[0] > 1 and float(np.ptp(reduced.input_metric)) > 0:
        metrics.append(reduced.input_metric)
    for metric in metrics:
        K = _ridge_member(reduced, sigma, V, A, gamma2, metric)
        if K is not None and spectral_norm(K) <= gain_bound:
            return K
    return None


def _ridge_member(reduced, sigma, V, A, gamma2, metric):
    """The member of :func:`_bounded_member`'s ridge family at the smallest passing
    ``lambda``, for the row weights ``metric`` (``s_i^2 / max s^2``; ``None``: all one), or
    ``None`` when even ``K*`` fails the test."""
    limit = gamma2 * (1.0 - 1e-6)
    m = A.shape[0]
    if metric is None:  # one weight per column: the m x m matrix is A diag(w) A^T
        squares = np.einsum("ij,ij->j", A, A)  # ||a_j||^2: tr(A W A^T) = w . these

        def weights(log_lambda):  # sigma_j / (sigma_j + lambda)^2, one row per point
            lam = np.exp(np.asarray(log_lambda, dtype=float))[..., None]
            return sigma / (sigma + lam) ** 2

        def trace(log_lambda):
            return weights(log_lambda) @ squares

        def gram(log_lambda):  # the stack of m x m matrices A diag(w) A^T, one per point
            return (A * weights(log_lambda)[..., None, :]) @ A.T

        def shrink(log_lambda):  # sigma_j / (sigma_j + lambda): Delta = -A diag(shrink)
            lam = float(np.exp(log_lambda))
            return sigma / (sigma + lam)
    else:  # one weight per entry: Delta_ij = -sigma_j / (sigma_j + lambda s_i^2) a_ij
        squares = A * A

        def shrink(log_lambda):
            lam = np.exp(np.asarray(log_lambda, dtype=float))[..., None, None]
            return sigma / (sigma + lam * metric[:, None])

        def scaled(log_lambda):  # Delta S^{-1/2} in the rotated coordinates
            with np.errstate(divide="ignore", invalid="ignore"):
                return A * np.where(sigma > 0, shrink(log_lambda) / np.sqrt(sigma), 0.0)

        def trace(log_lambda):  # tr(Delta S^{-1} Delta^T)
            return np.sum(scaled(log_lambda) ** 2, axis=(-2, -1))

        def gram(log_lambda):
            delta = scaled(log_lambda)
            return delta @ np.swapaxes(delta, -1, -2)

    def exact(log_lambda):
        if m == 1:
            return trace(log_lambda) <= limit
        return np.linalg.eigvalsh(gram(log_lambda))[..., -1] <= limit

    def sufficient(log_lambda):  # lambda_max <= trace
        return trace(log_lambda) <= limit

    def necessary(log_lambda):  # lambda_max >= trace / m
        return trace(log_lambda) <= m * limit

    top = np.log(max(float(sigma[-1]), np.finfo(float).tiny))
    low = top - 80.0
    high = top + 40.0 - (0.0 if metric is None else float(np.log(metric.min())))
    if not exact(high):
        return None
    if exact(low):
        high = low
    else:
        # the trace tests bracket the answer without an eigenvalue problem (lambda_max lies
        # between tr / m and tr; they coincide for one input), the exact test then bisects
        # the bracket; 2^14 cells of about 120 leave under 0.01 in log lambda. Each grid is
        # searched a few levels at a time, all the points of a level in one vectorised test.
        high = _smallest_passing_grid(sufficient, low, high, 14, 7)[1]
        low = max(low, _smallest_passing_grid(necessary, low, high, 14, 7)[0])
        if m > 1:
            low, high = _smallest_passing_grid(exact, low, high, 8, 4)
    delta = -(A * shrink(high))  # C (K - K*), rotated: rows by V_B, columns by V
    return gamma2 * reduced.W + (reduced.C_inverse @ delta) @ V.T


def solve(lmi: PolicyLMI, *, tol: float | None = None, gap_rtol: float | None = None,
          **options) -> SolverOutcome:
    """Solve a :class:`~robustlmi.lmi.PolicyLMI` by the exact reduction, or hand off.

    Parameters
    ----------
    lmi : PolicyLMI
        The protocol :class:`robustlmi.lmi.UpdateLMI` and the Theorem 1 and 2 data of
        :data:`robustlmi.lmi.POLICY_LMI_DATA`.
    tol : float, optional
        Reported feasibility tolerance (the verification in
        :func:`robustlmi.robust_policy_update` scales from it); default
        ``robustlmi.config.defaults["solvers.feasibility_tol"]``.
    gap_rtol : float, optional
        Largest relative duality gap accepted as proof (default
        ``robustlmi.config.defaults["structured.gap_rtol"]``, 1e-7).
    **options
        Options meant for the SDP backends (``max_iter``, ``verbose``, ...): accepted and
        ignored here; they apply to the backend handed off to.

    Returns
    -------
    SolverOutcome
        ``status="optimal"`` with ``info["upper_bound"]`` and ``info["gap"]`` when proved;
        ``status="handoff"`` with ``info["reason"]`` otherwise (no point is returned).

    Examples
    --------
    >>> import numpy as np
    >>> from robustlmi.lmi import PolicyLMI
    >>> B = np.array([[0.0], [1.0]]); K = np.array([[3.0, 2.0]])
    >>> P = np.array([[4.8333, 2.5], [2.5, 1.6667]])
    >>> problem = PolicyLMI(B, K, P, 0.001 * np.abs(P), np.eye(2), np.eye(1), gain_bound=8.0)
    >>> outcome = solve(problem)
    >>> outcome.status in ("optimal", "handoff")   # "handoff" when it cannot prove optimality
    True
    """
    tol = feasibility_tol(tol)
    if gap_rtol is None:
        gap_rtol = config.defaults["structured.gap_rtol"]
    start = time.perf_counter()
    reduced = None
    member, feasible = "", {}
    try:
        if lmi.n_vertices > 2 or (lmi.n_vertices == 2 and lmi.m > 1):
            raise _Handoff("sector vertices with several inputs couple K across vertices")
        reduced = _Reduced(lmi)
        # the search is bounded by a ceiling no feasible point exceeds, so the certificate
        # holds for the SDP with its gain bound, whichever gain is returned below
        ceiling = _gamma2_ceiling(reduced, exact=False)
        gamma1, gamma2, alpha, upper, _ = _solve_reduced(reduced, ceiling, lmi,
                                                          gap_rtol=gap_rtol)
        extra, alpha_sat = [], np.inf
        if lmi.n_vertices == 2:
            # m = 1 with one saturating input: the vertex Θ = 0 has no K and shares only alpha,
            # so the optimum is min(nominal optimum, saturated-vertex optimum), and the
            # smaller of the two certificates bounds it.
            saturated = _Reduced(lmi, saturated_vertex=True)
            g1_sat, g2_sat, alpha_sat, upper_sat, _ = _solve_reduced(saturated, 1e40, lmi,
                                                                      gap_rtol=gap_rtol)
            reduced.evaluations += saturated.evaluations
            extra = [(g1_sat, g2_sat)]
            upper = min(upper, upper_sat)
        K, member = gamma2 * reduced.W, "K*"
        target = min(alpha, alpha_sat)
        if spectral_norm(K) > lmi.gain_bound:
            # K* is one member of the optimal set; look for one inside the gain bound
            slack = 1e-3 * gap_rtol * max(1.0, abs(target))
            bounded = _bounded_member(reduced, gamma1, gamma2, target - slack, lmi.gain_bound)
            if bounded is None and lmi.n_vertices == 1:
                # the maximisers may form a flat ridge: look at its small-gamma2 end
                budget = 0.5 * gap_rtol * max(1.0, abs(target))
                found = _plateau_member(reduced, gamma1, gamma2, target, 0.5 * budget,
                                        target - budget, lmi.gain_bound)
                if found is not None:
                    bounded, gamma1, gamma2 = found
            if bounded is not None:
                K, member = bounded, "ridge"
                target = lmi.exact_decay_rate(K, gamma1, gamma2, extra)
            else:
                # the bound may cut alpha: the best K* inside it is a feasible lower bound
                cap = lmi.gain_bound / reduced.W_norm if reduced.W_norm > 0 else 1e40
                gamma1, gamma2, alpha, _, _ = _solve_reduced(reduced, cap, lmi,
                                                              gain_capped=True,
                                                              gap_rtol=gap_rtol)
                K, member = gamma2 * reduced.W, "capped"
                target = min(alpha, alpha_sat)
        alpha = target
        gap = upper - alpha
        if not np.isfinite(upper) or gap > gap_rtol * max(1.0, abs(alpha)):
            if np.isfinite(alpha) and (lmi.constraints is None
                                       or lmi.constraints.violation(K) <= 0):
                # a feasible point and the bound it leaves open: the SDP that answers
                # instead is checked against both (solvers._structured)
                feasible = {"lower_bound": float(alpha), "upper_bound": float(upper),
                            "feasible_z": lmi.pack(K, alpha,
                                                   gamma1 if lmi.uses_gamma1 else 0.0,
                                                   gamma2, extra)}
            if member == "capped":
                raise _Handoff(
                    "the gain bound may be active: no member of the reduction's optimal set "
                    "that its ridge families reach meets gain_bound, and the best K* inside "
                    f"it falls short by {gap:.3g}")
            raise _Handoff(f"duality gap {gap:.3g} above {gap_rtol:g} relative")
        if lmi.constraints is not None and lmi.constraints.violation(K) > 0:
            raise _Handoff("the reduction's optimal gain violates the gain constraints")
    except _Handoff as reason:
        return SolverOutcome(
            z=None, status="handoff", raw_status=str(reason), solver="structured",
            solve_time=time.perf_counter() - start, tolerance=float(tol),
            info={"reason": str(reason), "member": member, **feasible,
                  "evaluations": reduced.evaluations if reduced is not None else 0},
        )
    z = lmi.pack(K, alpha, gamma1 if lmi.uses_gamma1 else 0.0, gamma2, extra)
    return SolverOutcome(
        z=z, status="optimal", raw_status=f"proved optimal (duality gap {gap:.2e})",
        solver="structured", solve_time=time.perf_counter() - start, tolerance=float(tol),
        iterations=reduced.evaluations,
        info={"upper_bound": upper, "gap": gap, "evaluations": reduced.evaluations,
              "member": member},
    )
