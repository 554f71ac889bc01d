r"""Direct data-driven design: a certified gain with a free Lyapunov matrix.

Robust RL (:func:`robustlmi.update.robust_policy_update`) certifies a new gain with
``V = x^T P x`` for the value kernel ``P`` of the current gain, known only through data. The
direct design of the data-driven-control literature instead bounds ``A`` itself
(:func:`robustlmi.identification.identify_state_matrix`: ``||A - A_hat||_2 <= rho`` with the
stated confidence) and synthesises the gain ``K`` and a *free* Lyapunov matrix together. With
``X = P^{-1}`` and ``Y = K X``, the decrease ``Vdot <= -alpha V`` along
``xdot = (A - B K) x`` is (sympy check ``direct_change_of_variables``)

.. math:: A X - B Y + (A X - B Y)^T + \alpha X \preceq 0 ,

the same ``alpha`` as robust RL's ``P A_cl + A_cl^T P + alpha P ⪯ 0``. Over the ball it
holds for every ``A`` iff, for some ``mu > 0`` (Petersen's lemma, lossless for a norm ball;
sympy check ``direct_petersen_step``),

.. math::
    \begin{bmatrix} \hat A X - B Y + (\hat A X - B Y)^T + \alpha X + \mu \rho^2 I & X \\
    X & -\mu I \end{bmatrix} \preceq 0 ,

an LMI in ``(X, Y, mu)`` for fixed ``alpha``; ``alpha`` is maximised by bisection (a
generalised-eigenvalue problem, quasi-convex), each step solved by Clarabel. As for robust
RL, nothing the solver returns is trusted (errata E9): the decay rate reported is recomputed
exactly for the returned ``(K, X)`` by :func:`robust_decay_rate`, and the LMI is checked by its
eigenvalues (errata E23).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from scipy import linalg, optimize, sparse

from . import config
from ._validation import (
    as_matrix,
    as_positive_scalar,
    as_real,
    as_symmetric,
    check_actuated,
    input_matrix,
)
from ._vectorize import svec
from .enums import Status
from .exceptions import InputTypeError, InvalidInputError, NotPositiveDefiniteError, ShapeError
from .identification import StateMatrixEstimate, identify_state_matrix
from .lmi import saturation_vertices
from .solvers import feasibility_tol
from .solvers.clarabel_backend import solve_guarded
from .update import PolicyUpdateResult, as_gain_constraints, saturating_inputs

__all__ = ["direct_policy_update", "robust_decay_rate", "DIRECT_SOLVER_OPTIONS"]

#: Options of ``solver_options``: Clarabel's ``max_iter``, ``tol`` (feasibility and gap),
#: ``time_limit`` (seconds per solve) and ``verbose``, and ``bisection_rtol``, the relative
#: width at which the bisection on ``alpha`` stops (default 1e-8).
DIRECT_SOLVER_OPTIONS = frozenset({"max_iter", "tol", "time_limit", "verbose", "bisection_rtol"})


def robust_decay_rate(A_hat, rho: float, B, K, X, *, saturating=None) -> float:
    r"""The exact largest ``alpha`` certified by ``(K, X)`` for every ``A`` in the ball.

    Parameters
    ----------
    A_hat : array_like, shape (n, n)
        Centre of the ball.
    rho : float
        Its radius in the spectral norm, ``||A - A_hat||_2 <= rho``.
    B : array_like, shape (n, m)
        Input matrix.
    K : array_like, shape (m, n)
        The gain, ``u = -K x``.
    X : array_like, shape (n, n)
        Positive definite, the inverse of the Lyapunov kernel ``P = X^{-1}``.
    saturating : array_like of bool, shape (m,), optional
        Inputs that can saturate: the rate is the smallest over the sector vertices
        ``Θ`` of :func:`robustlmi.lmi.saturation_vertices`.

    Returns
    -------
    float
        ``min_Θ max_{mu > 0} alpha_Θ(mu)`` (see Notes): the largest ``alpha`` with
        ``P (A - B Θ K) + (.)^T P + alpha P ⪯ 0`` for every ``A`` of the ball and every
        ``Θ``.

    Raises
    ------
    ShapeError
        If the shapes disagree.
    NotPositiveDefiniteError
        If ``X`` is not positive definite.

    Notes
    -----
    With ``M = (A_hat - B Θ K) X + X (A_hat - B Θ K)^T`` and ``X = L L^T``,

    .. math::
        \alpha_\Theta(\mu) = -\lambda_{\max}\big(L^{-1} M L^{-T} + \mu \rho^2 (L^T L)^{-1}
        + L^T L / \mu\big) ,

    the largest ``alpha`` of the Schur LMI of the module for that ``mu``, congruent to
    ``X^{-1/2}(M + mu rho^2 I + X^2 / mu + alpha X)X^{-1/2} ⪯ 0``. The map
    ``mu -> M + mu rho^2 I + X^2/mu`` is matrix-convex on ``mu > 0``, so
    ``alpha_Θ`` is concave and its maximum over ``log mu`` is found by a bounded Brent
    search. By Petersen's lemma the maximum is the exact worst case over the ball.

    References
    ----------
    I. R. Petersen, "A stabilization algorithm for a class of uncertain linear systems",
    *Systems & Control Letters* 8(4), 1987.

    Examples
    --------
    >>> import numpy as np
    >>> A = np.array([[-1.0]]); B = np.array([[1.0]])
    >>> round(robust_decay_rate(A, 0.5, B, [[1.0]], [[1.0]]), 6)   # 2 (1 + 1 - 0.5)
    3.0
    """
    B = as_matrix("B", B)
    n, m = B.shape
    A_hat = as_matrix("A_hat", A_hat, (n, n))
    K = as_matrix("K", K, (m, n))
    X = as_symmetric("X", X, n)
    rho = as_positive_scalar("rho", rho, allow_zero=True)
    try:
        L = linalg.cholesky(X, lower=True)
    except linalg.LinAlgError:
        raise NotPositiveDefiniteError("X must be positive definite") from None
    thetas = saturation_vertices(np.zeros(m, bool) if saturating is None else saturating)
    return min(_vertex_rate(A_hat - (B * theta) @ K, X, L, rho)[0] for theta in thetas)


def _vertex_rate(closed, X, L, rho, hint=None) -> tuple[float, float]:
    """``max_mu alpha(mu)`` of one vertex and its maximiser (``inf`` for ``rho = 0``)."""
    n = X.shape[0]
    S0 = linalg.solve_triangular(L, linalg.solve_triangular(L, closed @ X + X @ closed.T,
                                                            lower=True).T, lower=True)
    S0 = 0.5 * (S0 + S0.T)
    if rho == 0.0:
        return -float(linalg.eigvalsh(S0)[-1]), float("inf")
    L_inv = linalg.solve_triangular(L, np.eye(n), lower=True)
    inner = L_inv @ L_inv.T  # L^-1 I L^-T (not X^-1 = L^-T L^-1)
    gram = L.T @ L  # L^-1 X X L^-T

    def top(t):
        mu = np.exp(t)
        return float(linalg.eigvalsh(S0 + mu * rho**2 * inner + gram / mu)[-1])

    centre = np.log(np.linalg.norm(X, 2) / rho)  # balances mu rho^2 against ||X||^2 / mu
    found = optimize.minimize_scalar(top, bounds=(centre - 30.0, centre + 30.0),
                                     method="bounded", options={"xatol": 1e-10})
    # Brent's tolerance grows with |t| (sqrt(eps) |t|), and the maximum often sits on a kink
    # (two eigenvalues meet), where that error enters linearly: refine around the point found
    first = float(found.x)
    refined = optimize.minimize_scalar(lambda s: top(first + s), bounds=(-1e-3, 1e-3),
                                       method="bounded", options={"xatol": 1e-13})
    best_t, best = min(((first, float(found.fun)), (first + float(refined.x),
                                                     float(refined.fun))), key=lambda p: p[1])
    if hint is not None and np.isfinite(hint) and hint > 0 and top(np.log(hint)) < best:
        best_t, best = float(np.log(hint)), top(np.log(hint))
    return -best, float(np.exp(best_t))


@dataclass(frozen=True)
class _Direct:
    """The validated problem: the ball, ``B``, the sector vertices and the gain bound."""

    A_hat: np.ndarray
    rho: float
    B: np.ndarray
    thetas: tuple
    gain_bound: float

    @property
    def n(self) -> int:
        return self.B.shape[0]

    @property
    def m(self) -> int:
        return self.B.shape[1]

    @property
    def n_mu(self) -> int:
        return len(self.thetas) if self.rho > 0 else 0

    @property
    def n_variables(self) -> int:
        return self.n * (self.n + 1) // 2 + self.m * self.n + self.n_mu

    def unpack(self, z) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(X, Y, mu)`` from ``z = [upper triangle of X, vec(Y) row-major, mu]``."""
        n, m = self.n, self.m
        rows, cols = np.triu_indices(n)
        X = np.zeros((n, n))
        X[rows, cols] = z[: rows.size]
        X = X + np.triu(X, 1).T
        Y = np.asarray(z[rows.size: rows.size + m * n]).reshape(m, n)
        return X, Y, np.asarray(z[rows.size + m * n:])

    def matrices(self, z, alpha: float) -> list[np.ndarray]:
        """Every constraint as ``F(z) ⪯ 0``: the Schur LMI of each sector vertex (errata E23),
        the normalisation ``X ⪰ I`` and the gain bound ``[[X, Y^T], [Y, g^2 I]] ⪰ 0``."""
        X, Y, mu = self.unpack(z)
        n, m = self.n, self.m
        out = []
        for v, theta in enumerate(self.thetas):
            M = self.A_hat @ X - (self.B * theta) @ Y
            M = M + M.T + alpha * X
            if self.rho > 0:
                out.append(np.block([[M + mu[v] * self.rho**2 * np.eye(n), X],
                                     [X, -mu[v] * np.eye(n)]]))
            else:
                out.append(M)
        out.append(np.eye(n) - X)
        out.append(-np.block([[X, Y.T], [Y, self.gain_bound**2 * np.eye(m)]]))
        return out


def _conic_form(problem: _Direct):
    """``(A0, A1, b, sizes)``: Clarabel's ``A(alpha) = A0 + alpha A1``, ``b`` and the PSD cone
    orders, from ``F(z) = F0 + sum z_k F_k ⪯ 0`` as ``s = svec(-F(z))`` (errata E19)."""
    nz = problem.n_variables
    zero = problem.matrices(np.zeros(nz), 0.0)
    sizes = [F.shape[0] for F in zero]
    b = -np.concatenate([svec(F) for F in zero])
    columns = {}
    for alpha in (0.0, 1.0):
        cols = []
        for k in range(nz):
            unit = np.zeros(nz)
            unit[k] = 1.0
            cols.append(np.concatenate([svec(F - F0) for F, F0 in
                                        zip(problem.matrices(unit, alpha), zero, strict=True)]))
        columns[alpha] = np.column_stack(cols)
    return columns[0.0], columns[1.0] - columns[0.0], b, sizes


def _solve_at(problem: _Direct, form, alpha: float, settings: dict):
    """One Clarabel solve of the LMIs at fixed ``alpha`` (objective ``trace X``)."""
    import clarabel

    A0, A1, b, sizes = form
    n = problem.n
    q = np.zeros(problem.n_variables)
    rows, cols = np.triu_indices(n)
    q[: rows.size] = (rows == cols).astype(float)
    options = clarabel.DefaultSettings()
    options.verbose = bool(settings.get("verbose", False))
    options.max_iter = int(settings.get("max_iter", 200))
    if settings.get("time_limit") is not None:
        options.time_limit = float(settings["time_limit"])
    options.tol_feas = options.tol_gap_abs = options.tol_gap_rel = settings["tol"]
    cones = [clarabel.PSDTriangleConeT(size) for size in sizes]
    solver = clarabel.DefaultSolver(sparse.csc_matrix((q.size, q.size)), q,
                                    sparse.csc_matrix(A0 + alpha * A1), b, cones, options)
    solution = solve_guarded(solver)  # None: Clarabel panicked
    if solution is None:
        return None, "SolverPanic"  # no point: the bisection treats alpha as infeasible
    raw = str(solution.status).split(".")[-1]
    z = np.array(solution.x, dtype=float) if raw == "Solved" else None
    if z is not None and not np.all(np.isfinite(z)):
        z = None
    return z, raw


def _bisect(problem: _Direct, alpha_low: float, settings: dict):
    """Largest ``alpha`` (to ``bisection_rtol``) at which the LMIs are feasible: the point,
    that ``alpha``, the raw status of the first solve, the number of solves and seconds."""
    form = _conic_form(problem)
    start = time.perf_counter()
    z, raw = _solve_at(problem, form, alpha_low, settings)
    solves = 1
    if z is None:
        return None, alpha_low, raw, solves, time.perf_counter() - start
    # every certified alpha is at most -2 max Re λ(A - BΘK) <= 2 (||A_hat|| + rho + ||B|| g)
    high = 2.0 * (np.linalg.norm(problem.A_hat, 2) + problem.rho
                  + np.linalg.norm(problem.B, 2) * problem.gain_bound) + 1.0
    low, best = alpha_low, z
    rtol = float(settings.get("bisection_rtol", 1e-8))
    while high - low > rtol * max(1.0, abs(low)):
        middle = 0.5 * (low + high)
        candidate, _ = _solve_at(problem, form, middle, settings)
        solves += 1
        if candidate is None:
            high = middle
        else:
            low, best = middle, candidate
    return best, low, raw, solves, time.perf_counter() - start


def _certify(problem: _Direct, z, settings: dict):
    """The exact rate of the returned ``(K, X)`` and the eigenvalue check of the LMI at the
    reported point (errata E9, E23): ``(K, X, alpha, max_eigenvalue, verify_tol, ok)``."""
    X, Y, mu = problem.unpack(z)
    try:
        L = linalg.cholesky(X, lower=True)
    except linalg.LinAlgError:
        return None, X, float("nan"), float("inf"), 0.0, False
    K = linalg.cho_solve((L, True), Y.T).T  # K = Y X^{-1}
    gain_norm = float(np.linalg.norm(K, 2))
    if gain_norm > problem.gain_bound:  # a solver's tolerance: onto the bound, then verified
        K = K * (problem.gain_bound / gain_norm)
    rates, mus = [], []
    for v, theta in enumerate(problem.thetas):
        hint = mu[v] if problem.rho > 0 else None
        rate, best_mu = _vertex_rate(problem.A_hat - (problem.B * theta) @ K, X, L,
                                     problem.rho, hint)
        rates.append(rate)
        mus.append(best_mu)
    exact = min(rates)
    alpha = exact - config.defaults["update.alpha_backoff"] * max(1.0, abs(exact))
    point = np.concatenate([X[np.triu_indices(problem.n)], (K @ X).ravel(),
                            np.array(mus[: problem.n_mu])])
    matrices = problem.matrices(point, alpha)[: len(problem.thetas)]  # the stability LMIs
    scale = max(1.0, max(float(np.max(np.abs(F))) for F in matrices))
    max_eig = max(float(linalg.eigvalsh(F)[-1]) for F in matrices)
    tol = config.defaults["update.verify_factor"] * settings["tol"] * scale
    gain_ok = np.linalg.norm(K, 2) <= problem.gain_bound * (1.0 + 4.0 * np.finfo(float).eps)
    ok = bool(np.isfinite(alpha) and max_eig <= tol and gain_ok)
    return K, X, float(alpha), max_eig, tol, ok


def _solver_settings(solver_options) -> dict:
    options = dict(solver_options or {})
    unknown = set(options) - DIRECT_SOLVER_OPTIONS
    if unknown:
        raise InvalidInputError(
            f"solver_options: unknown option(s) {sorted(unknown)}; the direct design takes "
            f"{sorted(DIRECT_SOLVER_OPTIONS)}")
    options["tol"] = feasibility_tol(options.get("tol"))
    return options


def _check_gain_constraints(constraints, m: int, n: int) -> None:
    """Refuse what the design cannot impose exactly (errata E23)."""
    checked = as_gain_constraints(constraints, m, n)
    if checked is None:
        return
    G, _ = checked.rows(m, n)
    if G.shape[0]:
        raise InvalidInputError(
            "gain_constraints: the direct design cannot impose linear constraints on K = Y X^-1 "
            "exactly (they are not linear in the LMI variables X, Y); use "
            "robust_policy_update, or gain_constraints=None")


def _default_gain_bound(A_hat, B, Q, R, K) -> float:
    """Twice the larger of ``||K||_2`` and the LQR gain of ``(A_hat, B, Q, R)`` (errata E6)."""
    sizes = [] if K is None else [float(np.linalg.norm(K, 2))]
    try:
        S = linalg.solve_continuous_are(A_hat, B, Q, R)
        sizes.append(float(np.linalg.norm(np.linalg.solve(R, B.T @ S), 2)))
    except (linalg.LinAlgError, ValueError):
        pass
    size = max(sizes, default=0.0)
    return 2.0 * size if size > 0 and np.isfinite(size) else 1.0


def direct_policy_update(
    plant,
    data,
    Q,
    R,
    *,
    confidence: float = 0.95,
    saturation=None,
    gain_bound: float | None = None,
    gain_constraints=None,
    K=None,
    alpha_tol: float | None = None,
    solver_options: dict | None = None,
) -> PolicyUpdateResult:
    r"""Certified gain from data by the direct design: ``K`` and a free Lyapunov matrix.

    Parameters
    ----------
    plant : control.StateSpace or array_like
        The plant, or its input matrix ``B`` of shape ``(n, m)``. Only ``B`` is read.
    data : IRLData or StateMatrixEstimate
        Intervals with ``x_integral`` and ``u_applied``, identified by
        :func:`robustlmi.identification.identify_state_matrix` at level ``confidence``; or
        an estimate already made (its own level applies, ``confidence`` is ignored).
    Q, R : array_like
        Cost weights (``Q ⪰ 0``, ``R ≻ 0``); they set the default ``gain_bound``.
    confidence : float, optional
        Level of the set ``||A - A_hat||_2 <= rho`` (default 0.95).
    saturation : None, (lower, upper) or array_like of bool, optional
        As in :func:`robustlmi.update.robust_policy_update`: the certificate holds for
        ``u = sat(-K x)`` through the sector vertices ``Θ`` (one common ``X``, a multiplier
        ``mu`` per vertex).
    gain_bound : float, optional
        Bound on ``||K||_2``; default twice the larger of ``||K||_2`` (the current gain) and
        the LQR gain of ``(A_hat, B, Q, R)``.
    gain_constraints : None, optional
        Not supported: linear constraints on ``K = Y X^{-1}`` are not linear in ``(X, Y)``.
        Anything but ``None`` (or constraints without a finite bound) is refused.
    K : array_like, shape (m, n), optional
        The current gain, returned unchanged on a refusal (``nan`` when not given).
    alpha_tol : float, optional
        A rate at or below this is refused (default
        ``robustlmi.config.defaults["update.alpha_tol"]``).
    solver_options : dict, optional
        Keys of :data:`DIRECT_SOLVER_OPTIONS`.

    Returns
    -------
    PolicyUpdateResult
        ``mode="direct"``; on success ``K``, the certified ``decay_rate`` and
        ``lyapunov = P = X^{-1}``; ``beta`` holds ``rho``. On refusal ``success=False``, ``K``
        unchanged and ``message`` saying why.

    Raises
    ------
    InvalidInputError, ShapeError, NonFiniteError, InputTypeError
        For bad ``Q``, ``R``, ``K``, ``gain_bound``, ``alpha_tol``, ``saturation``,
        ``solver_options``, ``gain_constraints``, ``confidence`` or data (not an ``IRLData``
        nor a ``StateMatrixEstimate``), or a zero column of ``B``, as named in the message;
        all before the identification.
    InsufficientDataError, InsufficientExcitationError
        From the identification, when the data cannot determine ``A``.

    See Also
    --------
    robustlmi.identification.identify_state_matrix : the set the design is robust over.
    robust_decay_rate : the exact verification of a returned ``(K, X)``.
    robustlmi.update.robust_policy_update : robust RL, with the value kernel of the data.

    Notes
    -----
    For each ``alpha`` of the bisection the LMIs in ``(X, Y, mu_Θ)`` are, for every sector
    vertex ``Θ``,

    .. math::
        \begin{bmatrix} \hat A X - B\Theta Y + (\hat A X - B\Theta Y)^T + \alpha X
        + \mu_\Theta \rho^2 I & X \\ X & -\mu_\Theta I \end{bmatrix} \preceq 0, \quad
        X \succeq I, \quad
        \begin{bmatrix} X & Y^T \\ Y & g^2 I \end{bmatrix} \succeq 0 .

    The stability LMI is homogeneous in ``(X, Y, mu)``, so ``X ⪰ I`` only fixes the scale; the
    last LMI is ``K X K^T ⪯ g^2 I``, which with ``X ⪰ I`` gives ``K K^T ⪯ g^2 I``: a
    standard *sufficient* condition for ``||K||_2 <= g`` (not necessary). With
    ``P = X^{-1}``, the first is ``P(A - BΘK) + (A - BΘK)^T P + alpha P ⪯ 0`` for every
    ``||A - A_hat||_2 <= rho`` (Petersen's lemma, lossless), so ``alpha`` is directly
    comparable with robust RL's rate. After the bisection the rate reported is recomputed by
    :func:`robust_decay_rate` for the returned ``(K, X)``, and the LMI at that rate and the
    maximising ``mu`` is checked by its eigenvalues against ten times the solver tolerance
    (errata E9, E23). The certificate is conditional on the set covering the true ``A``.

    References
    ----------
    C. De Persis & P. Tesi, "Formulas for data-driven control: stabilization, optimality and
    robustness", *IEEE TAC* 65(3), 2020; H. J. van Waarde, M. K. Camlibel & M. Mesbahi,
    "From noisy data to feedback controllers: nonconservative design via a matrix
    S-lemma", *IEEE TAC* 67(1), 2022; J. Berberich et al., "Combining prior knowledge and data
    for robust controller design", *IEEE TAC* 68(8), 2023; I. R. Petersen, *Systems & Control
    Letters* 8(4), 1987.

    Examples
    --------
    >>> import numpy as np
    >>> from robustlmi.identification import StateMatrixEstimate
    >>> A_hat = np.array([[0.0, 1.0], [1.0, -1.0]]); B = np.array([[0.0], [1.0]])
    >>> est = StateMatrixEstimate(A_hat, np.full((2, 2), 0.05), 0.1, np.zeros((4, 4)))
    >>> res = direct_policy_update(B, est, np.eye(2), np.eye(1), K=[[3.0, 2.0]])
    >>> res.success, res.decay_rate > 0, bool(np.all(np.linalg.eigvalsh(res.lyapunov) > 0))
    (True, True, True)
    """
    B = check_actuated("plant", input_matrix(plant))
    n, m = B.shape
    Q = as_symmetric("Q", Q, n, psd="psd")
    R = as_symmetric("R", R, m, psd="pd")
    if not isinstance(data, StateMatrixEstimate):
        if not (hasattr(data, "x_start") and hasattr(data, "x_integral")):  # IRLData
            raise InputTypeError(f"data must be an IRLData or a StateMatrixEstimate, got "
                                 f"{type(data).__name__}")
        as_real("confidence", confidence, low=0.0, high=1.0, closed="()")
    K_now = np.full((m, n), np.nan) if K is None else as_matrix("K", K, (m, n))
    if gain_bound is not None:
        gain_bound = as_positive_scalar("gain_bound", gain_bound)
    if solver_options is not None and not isinstance(solver_options, Mapping):
        raise InputTypeError(f"solver_options must be a dict or None, got "
                             f"{type(solver_options).__name__}")
    if alpha_tol is None:
        alpha_tol = config.defaults["update.alpha_tol"]
    alpha_tol = as_positive_scalar("alpha_tol", alpha_tol, allow_zero=True)
    saturating = saturating_inputs(saturation, m)
    if saturating is not None and saturating.sum() > 6:
        raise InvalidInputError("saturation: at most 6 saturating inputs (2^6 sector vertices)")
    _check_gain_constraints(gain_constraints, m, n)
    settings = _solver_settings(solver_options)
    estimate = data if isinstance(data, StateMatrixEstimate) else identify_state_matrix(
        data, B, confidence=confidence)
    if np.shape(estimate.A_hat) != (n, n):
        raise ShapeError(f"data: the estimate of A has shape {np.shape(estimate.A_hat)}, the "
                         f"plant has n = {n} states")
    bound = (_default_gain_bound(estimate.A_hat, B, Q, R, K) if gain_bound is None
             else gain_bound)
    problem = _Direct(np.asarray(estimate.A_hat, float), float(estimate.rho), B,
                      saturation_vertices(np.zeros(m, bool) if saturating is None
                                          else saturating), bound)
    z, alpha_bisect, raw, solves, seconds = _bisect(problem, alpha_tol, settings)
    return _result(problem, estimate, K_now, z, alpha_bisect, raw, solves, seconds, settings,
                   alpha_tol, saturating)


def _result(problem, estimate, K_now, z, alpha_bisect, raw, solves, seconds, settings,
            alpha_tol, saturating) -> PolicyUpdateResult:
    """The result of the bisection's point: refused unless it verifies (errata E9, E23)."""
    common = dict(solver="clarabel", mode="direct", K_previous=K_now.copy(),
                  gamma1=float("nan"), gamma2=float("nan"), beta=problem.rho,
                  gain_bound=problem.gain_bound, saturating=saturating, solve_time=seconds,
                  solver_status="optimal" if z is not None else raw.lower(),
                  solver_decay_rate=float(alpha_bisect) if z is not None else float("nan"))
    where = (f"||A - A_hat||_2 <= rho = {problem.rho:.4g} (confidence "
             f"{estimate.confidence:g})")
    if z is None:
        status = Status.INFEASIBLE if "Infeasible" in raw else Status.SOLVER_FAILED
        return PolicyUpdateResult(
            K=K_now.copy(), decay_rate=float("nan"), success=False, status=status,
            message=(f"no gain with ||K|| <= {problem.gain_bound:.4g} certifies a decay rate "
                     f"above alpha_tol = {alpha_tol:.3g} for every A with {where} (Clarabel "
                     f"status {raw} at alpha_tol); K unchanged. Collect more data to shrink "
                     "rho, or raise gain_bound."), **common)
    K_new, X, alpha, max_eig, tol, ok = _certify(problem, z, settings)
    common.update(max_eigenvalue=max_eig, verify_tol=tol,
                  gain_norm=float(np.linalg.norm(K_new, 2)) if K_new is not None else np.nan)
    if not ok:
        return PolicyUpdateResult(
            K=K_now.copy(), decay_rate=float("nan"), success=False,
            status=Status.VERIFICATION_FAILED,
            message=(f"the bisection's point does not verify: exact rate {alpha:.4g}, largest "
                     f"LMI eigenvalue {max_eig:.3g} (tol {tol:.2g}); K unchanged."), **common)
    if alpha <= alpha_tol:
        return PolicyUpdateResult(
            K=K_now.copy(), decay_rate=float("nan"), success=False,
            status=Status.DECAY_RATE_TOO_SMALL,
            message=(f"best certified decay rate {alpha:.4g} is not above alpha_tol = "
                     f"{alpha_tol:.3g} over the set {where}; K unchanged."), **common)
    sat = ("" if saturating is None or not saturating.any()
           else f" and every saturation of inputs {np.flatnonzero(saturating).tolist()}")
    return PolicyUpdateResult(
        K=K_new, decay_rate=alpha, success=True, status=Status.CERTIFIED,
        message=(f"certified decay rate {alpha:.6g} of V = x^T X^-1 x for every A with "
                 f"{where}{sat} ({solves} Clarabel solves)"),
        lyapunov=linalg.inv(X), **common)
