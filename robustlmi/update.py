"""The actor: certified robust policy updates (Theorems 1 and 2) and the optimal-RL baseline.

:func:`robust_policy_update` solves the LMI of the chosen mode for a new gain ``K_{i+1}`` and the
largest decay rate ``alpha`` such that ``V = x^T P x`` satisfies ``Vdot + alpha V <= 0`` along
``xdot = (A - B K_{i+1}) x``, where ``P`` is the true value kernel of the current gain ``K_i``,
wherever it lies in the box ``P_hat ± D``. That is what is proved: the LMI holds for every
member of the box, but only the true ``P`` is tied to the true ``A`` by the Lyapunov identity of
the current gain (Lemma 1), which is how ``A`` is eliminated; for another member of the box,
with the true ``A``, the decrease can fail. The certificate is therefore conditional on the box
covering the true ``P``.

Nothing the backend returns is trusted. After every solve the decay rate is recomputed exactly
for the returned ``(K, gamma1, gamma2)`` from the Schur complement, and the assembled LMI is
checked by its eigenvalues. A gain is returned only with its certificate (errata E9).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from . import config
from ._linalg import largest_eigenvalue, spectral_norm
from ._validation import (
    as_float_array,
    as_matrix,
    as_positive_scalar,
    as_symmetric,
    check_actuated,
    input_matrix,
)
from .enums import Status
from .exceptions import InputTypeError, InvalidInputError, NotPositiveDefiniteError, ShapeError
from .intervals import MAX_EXACT_BOX_STATES, box_min_eigenvalue
from .lmi import (
    ALPHA_BOUNDS,
    MODES,
    EntrywiseLMI,
    GainConstraints,
    PolicyLMI,
    UpdateLMI,
    VertexLMI,
)
from .solvers import SOLVERS, default_solver, solve_lmi

__all__ = [
    "PolicyUpdateResult",
    "robust_policy_update",
    "optimal_policy_update",
    "default_gain_bound",
    "saturating_inputs",
    "as_gain_constraints",
]

@dataclass(frozen=True)
class PolicyUpdateResult:
    """Outcome of a policy update, in the style of :class:`scipy.optimize.OptimizeResult`.

    Attributes
    ----------
    K : ndarray, shape (m, n)
        The new gain when ``success`` is True; otherwise the input gain, unchanged.
    decay_rate : float
        Certified ``alpha`` (``nan`` for the optimal-RL baseline, which has no certificate).
    gamma1, gamma2 : float
        Multipliers of Lemma 2 at the solution (``nan`` where not used, and always in vertex
        mode, which has none).
    success : bool
        Whether a new, certified gain is returned.
    status : str
        A :class:`~robustlmi.enums.Status` (a ``str`` enum): ``"certified"``, ``"optimal_rl"``,
        ``"box_not_positive_definite"``, ``"infeasible"``, ``"decay_rate_too_small"``,
        ``"verification_failed"`` or ``"solver_failed"``.
    message : str
        Human-readable explanation, with the numbers behind a refusal.
    solver : str
        Backend that produced the candidate (``"closed-form"`` for the baseline).
    mode : str
        ``"general"``, ``"frequent"``, ``"vertex"``, ``"entrywise"``, ``"optimal"`` or
        ``"direct"``.
    sign_pattern : ndarray or None
        Frequent mode: the orthant ``s`` (``±1``) on which the certificate holds.
    K_previous : ndarray
        The gain ``K_i`` the update started from.
    solver_status, solver_decay_rate : str, float
        What the backend itself reported.
    max_eigenvalue : float
        Largest eigenvalue of the assembled stability LMI at the reported point (``<= 0`` up to
        ``verify_tol`` when certified).
    verify_tol : float
        Tolerance of that check, tied to the backend's feasibility tolerance.
    gain_norm, gain_bound : float
        ``||K||_2`` of the candidate and the bound imposed.
    beta, margin : float
        Worst-case norm of ``dP`` and ``λ_min(P_hat) - beta``.
    box_min_eigenvalue : float
        Smallest eigenvalue over the box ``P_hat ± D``: exact (Rohn's vertices,
        :func:`robustlmi.intervals.box_min_eigenvalue`) when the quick test
        ``margin > 0`` fails and ``n <= 12``, else the lower bound ``margin``. The update
        needs it positive (errata E8).
    alpha_bound : str
        The ``alpha dP`` bound used (vertex mode has none to bound: ``alpha P_v`` is exact).
    saturating : ndarray of bool or None
        Inputs covered by the sector (saturation) certificate.
    constraint_violation : float
        Largest violation of the gain constraints by the returned gain (``<= 0`` when met;
        ``-inf`` without constraints).
    solve_time : float
        Seconds in the backend.
    lyapunov : ndarray or None
        The kernel ``P`` of the Lyapunov function the certificate uses when it is not the
        value kernel of ``K_previous``: the direct design's ``P = X^{-1}``
        (:func:`robustlmi.direct.direct_policy_update`); ``None`` for robust RL, whose
        ``P`` is the unknown true value kernel in the box.
    """

    K: np.ndarray
    decay_rate: float
    gamma1: float
    gamma2: float
    success: bool
    status: str
    message: str
    solver: str
    mode: str
    K_previous: np.ndarray = field(repr=False)
    sign_pattern: np.ndarray | None = None
    solver_status: str = ""
    solver_decay_rate: float = float("nan")
    max_eigenvalue: float = float("nan")
    verify_tol: float = float("nan")
    gain_norm: float = float("nan")
    gain_bound: float = float("nan")
    beta: float = float("nan")
    margin: float = float("nan")
    box_min_eigenvalue: float = float("nan")
    alpha_bound: str = "paper"
    saturating: np.ndarray | None = None
    constraint_violation: float = float("-inf")
    solve_time: float = 0.0
    lyapunov: np.ndarray | None = field(default=None, repr=False)

    @property
    def certified(self) -> bool:
        """True for a successful robust update (a gain with its LMI certificate)."""
        return self.success and self.status == Status.CERTIFIED


def default_gain_bound(K, P_hat, B, R) -> float:
    """The default bound on ``||K_{i+1}||_2``.

    Twice the larger of ``||K_i||_2`` and the norm of the nominal optimal-RL gain
    ``R^{-1} B^T P_hat``: the update may at most double the size of the gain it starts from or
    of the gain the nominal estimate suggests. The bound is essential (errata E6): without
    it the achievable ``alpha`` grows without bound with the gain as ``D -> 0``.

    Parameters
    ----------
    K : ndarray, shape (m, n)
        Current gain.
    P_hat : ndarray, shape (n, n)
        Value-kernel estimate.
    B : ndarray, shape (n, m)
        Input matrix.
    R : ndarray, shape (m, m)
        Input weight.

    Returns
    -------
    float
        ``2 max(||K||_2, ||R^{-1} B^T P_hat||_2)``, or 1 when both are zero.

    Raises
    ------
    numpy.linalg.LinAlgError
        If ``R`` is singular.

    See Also
    --------
    robust_policy_update : bounds the new gain by it when ``gain_bound`` is None.
    robustlmi.lmi.PolicyLMI : the LMI that carries the gain bound.

    Examples
    --------
    >>> import numpy as np
    >>> B = np.array([[0.0], [1.0]]); K = np.array([[3.0, 2.0]])
    >>> bound = default_gain_bound(K, np.eye(2), B, np.eye(1))
    >>> bool(np.isclose(bound, 2 * max(np.linalg.norm(K, 2), 1.0)))
    True
    """
    nominal = np.linalg.solve(R, B.T @ P_hat)
    size = max(spectral_norm(np.asarray(K, dtype=float)), spectral_norm(nominal))
    return 2.0 * size if size > 0 else 1.0


def saturating_inputs(saturation, m: int) -> np.ndarray | None:
    """Which inputs can saturate, from ``saturation`` (see :func:`robust_policy_update`).

    Parameters
    ----------
    saturation : None, tuple or array_like of bool
        ``None`` (no saturation), ``(lower, upper)`` input limits (scalars or length-``m``
        arrays, ``±inf`` where unlimited), or a boolean mask of the saturating inputs.
    m : int
        Number of inputs.

    Returns
    -------
    ndarray of bool or None

    Raises
    ------
    InvalidInputError
        If a limit excludes ``u = 0`` (``lower > 0`` or ``upper < 0``): the sector condition
        ``u = θ v``, ``θ ∈ [0, 1]``, needs zero to be an admissible input.
    ShapeError
        If the sizes disagree with ``m``.

    Examples
    --------
    >>> import numpy as np
    >>> saturating_inputs((0.0, np.inf), 1).tolist()   # u >= 0: the one input can saturate
    [True]
    >>> saturating_inputs(None, 2) is None
    True
    """
    if saturation is None:
        return None
    if isinstance(saturation, tuple) and len(saturation) == 2:
        lower = np.broadcast_to(np.asarray(saturation[0], dtype=float), (m,))
        upper = np.broadcast_to(np.asarray(saturation[1], dtype=float), (m,))
        if np.any(np.isnan(lower)) or np.any(np.isnan(upper)):
            raise InvalidInputError("saturation limits must not be NaN")
        if np.any(lower > 0) or np.any(upper < 0):
            raise InvalidInputError(
                "saturation limits must satisfy lower <= 0 <= upper for every input: the sector "
                "condition u = theta * (-K x), theta in [0, 1], needs u = 0 to be admissible"
            )
        return np.isfinite(lower) | np.isfinite(upper)
    mask = np.asarray(saturation)
    if mask.dtype != bool or mask.shape != (m,):
        raise ShapeError(
            f"saturation must be None, (lower, upper) or a boolean mask of shape ({m},)"
        )
    return mask.copy()


def as_gain_constraints(constraints, m: int, n: int) -> GainConstraints | None:
    """Validate ``gain_constraints`` against the gain shape ``(m, n)``.

    Parameters
    ----------
    constraints : GainConstraints, dict or None
        A :class:`~robustlmi.lmi.GainConstraints`, or a dict of its fields.
    m, n : int
        Shape of the gain.

    Returns
    -------
    GainConstraints or None

    Raises
    ------
    ShapeError
        If ``lower``/``upper`` are not ``(m, n)`` or ``A``/``b`` do not fit ``m n``.
    InvalidInputError
        For NaN bounds, ``lower > upper``, or ``A`` without ``b``.

    Examples
    --------
    >>> import numpy as np
    >>> c = as_gain_constraints({"upper": np.array([[0.0, np.inf]])}, 1, 2)
    >>> type(c).__name__, c.upper.tolist()
    ('GainConstraints', [[0.0, inf]])
    """
    if constraints is None:
        return None
    if isinstance(constraints, dict):
        constraints = GainConstraints(**constraints)
    if not isinstance(constraints, GainConstraints):
        raise InvalidInputError("gain_constraints must be a GainConstraints, a dict or None")
    for name in ("lower", "upper"):
        value = getattr(constraints, name)
        if value is not None:
            array = np.asarray(value, dtype=float)
            if array.shape not in ((), (m, n)):
                raise ShapeError(f"gain_constraints.{name} must have shape ({m}, {n})")
            if np.any(np.isnan(array)):
                raise InvalidInputError(f"gain_constraints.{name} must not be NaN")
    if (constraints.A is None) != (constraints.b is None):
        raise InvalidInputError("gain_constraints.A and gain_constraints.b go together")
    if constraints.A is not None:
        A = as_matrix("gain_constraints.A", constraints.A, (None, m * n))
        as_float_array("gain_constraints.b", constraints.b)
        if np.asarray(constraints.b).size != A.shape[0]:
            raise ShapeError("gain_constraints.b must have one entry per row of A")
    if constraints.lower is not None and constraints.upper is not None:
        if np.any(np.asarray(constraints.lower, float) > np.asarray(constraints.upper, float)):
            raise InvalidInputError("gain_constraints.lower must be <= gain_constraints.upper")
    return constraints


def _refuse(K, status, message, mode, *, solver="", **extra) -> PolicyUpdateResult:
    return PolicyUpdateResult(
        K=K.copy(), decay_rate=float("nan"), gamma1=float("nan"), gamma2=float("nan"),
        success=False, status=status, message=message, solver=solver, mode=mode,
        K_previous=K.copy(), **extra,
    )


def robust_policy_update(
    plant,
    K,
    P_hat,
    D,
    Q,
    R,
    *,
    mode: str = "general",
    gain_bound: float | None = None,
    x=None,
    solver: str | None = None,
    alpha_bound: str = "paper",
    alpha_tol: float | None = None,
    saturation=None,
    gain_constraints=None,
    solver_options: dict | None = None,
) -> PolicyUpdateResult:
    r"""Certified robust policy update of Ngo & Godtliebsen (Theorems 1 and 2).

    Parameters
    ----------
    plant : control.StateSpace or array_like
        The plant, or its input matrix ``B`` of shape ``(n, m)``. Only ``B`` is read.
    K : array_like, shape (m, n)
        Current gain ``K_i`` (``u = -K x``, as in :func:`control.lqr`), the gain whose value
        kernel ``P_hat ± D`` estimates.
    P_hat : array_like, shape (n, n)
        Symmetric estimate of the value kernel of ``K``.
    D : array_like, shape (n, n)
        Symmetric, elementwise non-negative radius: the true ``P`` satisfies
        ``|P - P_hat| <= D`` elementwise.
    Q, R : array_like
        Cost weights (``Q ⪰ 0`` of shape ``(n, n)``, ``R ≻ 0`` of shape ``(m, m)``), the same
        used by the critic.
    mode : {"general", "frequent", "vertex", "entrywise"}, optional
        ``"general"`` (Theorem 1, any sign pattern), ``"frequent"`` (Theorem 2, valid while
        the state stays in the closed orthant of ``x``), ``"vertex"`` (this library's exact
        robust counterpart: the Lyapunov decrease at every vertex of the box, any sign pattern,
        never a smaller ``alpha`` than ``"general"``; at most
        :data:`~robustlmi.intervals.MAX_BOX_VERTEX_ENTRIES` uncertain entries of ``D`` on and
        above the diagonal, solved by Clarabel) or ``"entrywise"`` (the same decrease made
        robust over the box with one multiplier per uncertain entry, errata E22: any size,
        never a smaller ``alpha`` than ``"general"`` nor a larger one than ``"vertex"``, solved
        by Clarabel).
    gain_bound : float, optional
        Bound on ``||K_{i+1}||_2``; the LMI ``[[gain_bound² I, K^T], [K, I]] ⪰ 0``. Default
        :func:`default_gain_bound`.
    x : array_like, shape (n,), optional
        Current state; required in frequent mode, where its sign pattern fixes the orthant.
    solver : {"structured", "clarabel", "picos"}, optional
        Backend. ``None`` (default) uses ``"structured"``, the exact reduction of
        :mod:`robustlmi.solvers.structured`, which proves its answer on every call and
        otherwise hands off to Clarabel (``n <= 12``) or PICOS + CVXOPT (``n > 12``); the
        result's ``solver`` then reads e.g. ``"structured->clarabel"``, or
        ``"structured->clarabel->picos"`` when the first SDP backend returned no point and the
        other answered. Vertex mode is solved by ``"clarabel"`` (``None`` picks it).
    alpha_bound : {"paper", "young", "tight"}, optional
        Bound on the ``alpha dP`` term; ``"paper"`` (default) is the printed one, the others are
        tighter and never give a smaller ``alpha`` (see :mod:`robustlmi.lmi`).
    alpha_tol : float, optional
        A decay rate at or below this is not a strict decrease: no update (default
        ``robustlmi.config.defaults["update.alpha_tol"]``, 1e-6).
    saturation : None, (lower, upper) or array_like of bool, optional
        Input limits, or a mask of the inputs that saturate. The certificate then holds for
        the saturated loop ``u = sat(-K_{i+1} x)``: the LMI is imposed at every vertex of the
        sector ``u = Θ (-K_{i+1} x)``, ``Θ = diag(θ)``, ``θ_j ∈ [0, 1]`` for the saturating
        inputs (``2^k`` vertices for ``k`` of them). Needs ``lower <= 0 <= upper``.
    gain_constraints : GainConstraints or dict, optional
        Linear constraints on ``K_{i+1}``: ``lower <= K <= upper`` elementwise and
        ``A vec(K) <= b`` (row-major ``vec``).
    solver_options : dict, optional
        Passed to the backend (``max_iter``, ``tol``, ``verbose``, ...).

    Returns
    -------
    PolicyUpdateResult
        With ``success=True``, the new ``K`` and its certified ``decay_rate``; otherwise
        ``success=False``, ``K`` the input gain unchanged, and ``message`` saying why.

    Raises
    ------
    ShapeError, NonFiniteError, InvalidInputError, InputTypeError
        For inconsistent shapes, NaN or infinite entries, complex or string arrays, entries
        above :data:`robustlmi._validation.MAX_MAGNITUDE` (``1e50``), a zero column of ``B``
        (an input that acts on nothing, so that any gain would pass), an asymmetric ``P_hat``
        or ``D``, a negative entry of ``D``, an unknown ``mode``, ``solver`` or ``alpha_bound``,
        ``gain_bound <= 0``, a missing ``x`` in frequent mode, or, in vertex mode, a backend
        other than Clarabel or too many uncertain entries of ``D`` (in entrywise mode, a
        backend other than Clarabel).
    NotPositiveDefiniteError
        If ``P_hat`` is not positive definite: it cannot be the value kernel of a stabilising
        gain.

    See Also
    --------
    optimal_policy_update : the optimal-RL baseline, without a certificate.
    default_gain_bound : the bound on ``||K_{i+1}||_2`` used when ``gain_bound`` is None.
    robustlmi.critic.fit_value_function : the on-policy critic that gives ``P_hat`` and its box.
    robustlmi.offpolicy.fit_value_function_offpolicy : the off-policy critic (errata E15).
    robustlmi.solvers.solve_lmi : solves the update's LMI with a named backend.
    robustlmi.learning.learn : alternates critic and update over a run.
    robustlmi.analysis.certificate_residual : checks a certificate on the true plant.

    Notes
    -----
    General mode maximises ``alpha`` subject to (errata E4-E6)

    .. math::
        \begin{bmatrix} U & K^T B^T & \beta I \\ B K & -\gamma_2 I & 0 \\
        \beta I & 0 & -\gamma_1 I \end{bmatrix} \preceq 0, \qquad
        \begin{bmatrix} \zeta I & K^T \\ K & I \end{bmatrix} \succeq 0,

    with ``U`` of Eq. (19), ``M`` of Eq. (20), ``H`` of Eq. (21), ``beta = ||D||_2`` and
    ``zeta = gain_bound**2``; its Schur complement is the condition of Theorem 1,

    .. math::
        M - \hat P B K - K^T B^T \hat P + \alpha H + \frac{1}{\gamma_2} K^T B^T B K
        + \frac{\beta^2}{\gamma_1} I \preceq 0 .

    Frequent mode replaces the worst-case norm by the ``maximize`` bounds on the orthant of
    ``x`` (Theorem 2). Vertex mode imposes, at every vertex ``P_v`` of the box and every sector
    vertex ``Θ``,

    .. math::
        -Q - K_i^T R K_i + P_v B (K_i - Θ K) + (K_i - Θ K)^T B^T P_v + \alpha P_v \preceq 0 ,

    which by Lemma 1 is ``P (A - B Θ K) + (A - B Θ K)^T P + alpha P ⪯ 0`` for the true ``P``
    wherever it lies in the box, since the left side is affine in ``P``
    (:class:`robustlmi.lmi.VertexLMI`); its reported rate is the smallest
    generalised eigenvalue of ``(-F_v(K, 0), P_v)`` over the vertices. When every input
    saturates, the vertex ``Θ = 0`` (the open loop) does not contain ``K``; its exact rate
    caps ``alpha`` for every gain, and a cap ``<= alpha_tol`` is refused before any solve.
    Entrywise mode bounds the same condition over the box with a Young multiplier ``λ_ij`` per
    uncertain entry (:class:`robustlmi.lmi.EntrywiseLMI`):

    .. math::
        F_Θ(\hat P) + \operatorname{diag}(a) + V_Θ^T \operatorname{diag}(b) V_Θ \preceq 0,
        \quad V_Θ = B(K_i - Θ K) + \tfrac{\alpha}{2} I, \quad
        a_i = \sum_j D_{ij}\lambda_{ij}, \quad b_j = \sum_i D_{ij}/\lambda_{ij} ;

    when its SDP fails, general mode's gain is certified with multipliers lifted from
    Theorem 1's bound.
    Before solving, every ``P`` in the box must be positive definite (errata E8):
    ``λ_min(P_hat) > beta`` is tried first and, when it fails, the exact vertex test of
    :func:`robustlmi.intervals.box_min_eigenvalue` decides. After solving, the decay rate
    reported is the exact largest ``alpha`` for the returned ``(K, gamma1, gamma2)`` — the
    smallest generalised eigenvalue of ``(-S_0, H)`` for the Schur complement
    ``S_0 + alpha H`` — and the assembled LMI is checked by eigenvalues against a tolerance of
    ten times the backend's feasibility tolerance, scaled by the size of the LMI's entries.

    References
    ----------
    Ngo & Godtliebsen, *Data-Driven Robust Control Using Reinforcement Learning*, Section 2.2,
    Theorems 1 and 2.

    Examples
    --------
    >>> import control, numpy as np
    >>> from robustlmi import analysis
    >>> A = np.array([[0.0, 1.0], [1.0, -1.0]]); B = np.array([[0.0], [1.0]])
    >>> plant = control.ss(A, B, np.eye(2), 0)
    >>> K0 = np.array([[3.0, 2.0]]); Q = np.eye(2); R = np.eye(1)
    >>> P = analysis.value_kernel(A, B, K0, Q, R)
    >>> res = robust_policy_update(plant, K0, P, 0.01 * np.abs(P), Q, R)
    >>> res.success, res.decay_rate > 0
    (True, True)
    >>> bool(analysis.certificate_residual(A, B, res.K, P, res.decay_rate) <= 1e-8)
    True
    """
    if solver_options is not None and not isinstance(solver_options, Mapping):
        raise InputTypeError(f"solver_options must be a dict or None, got "
                             f"{type(solver_options).__name__}")
    args = _validate_update(plant, K, P_hat, D, Q, R, mode=mode, gain_bound=gain_bound, x=x,
                            solver=solver, alpha_bound=alpha_bound, alpha_tol=alpha_tol,
                            saturation=saturation, gain_constraints=gain_constraints)
    lmi, backend = _build_lmi(args)
    common = _box_report(args, lmi)
    refusal = _refuse_before_solve(args, lmi, backend, common)
    if refusal is not None:
        return refusal
    outcome = solve_lmi(lmi, backend, **(solver_options or {}))
    result = _certify(args, lmi, outcome, common)
    # no certified point at all (no point, or its exact rate is -inf, so the verification's
    # largest eigenvalue is inf): entrywise mode falls back on Theorem 1's gain
    if args.mode == "entrywise" and (outcome.z is None or (
            result.status == Status.VERIFICATION_FAILED and result.max_eigenvalue == np.inf)):
        fallback = _entrywise_from_theorem1(args, lmi, outcome)
        if fallback is not None:
            result = _certify(args, lmi, fallback, common)
    return result


def _entrywise_from_theorem1(args: _UpdateArgs, lmi: EntrywiseLMI, failed):
    """When the entrywise SDP gives no certified point: general mode's gain (Theorem 1, whose
    bound the per-entry multipliers contain), with multipliers lifted by
    :meth:`~robustlmi.lmi.EntrywiseLMI.lift`, to be verified as any other point (None when
    general mode has no point either)."""
    general = PolicyLMI(args.B, args.K, args.P_hat, args.D, args.Q, args.R, mode="general",
                        gain_bound=args.gain_bound, alpha_bound="tight",
                        saturating=args.saturating, constraints=args.constraints)
    outcome = solve_lmi(general, default_solver(args.B.shape[0]))
    if outcome.z is None:
        return None
    K, alpha, _, _ = general.unpack(outcome.z)
    return replace(outcome, z=lmi.lift(K, alpha), solver=f"{failed.solver}->{outcome.solver}",
                   solve_time=failed.solve_time + outcome.solve_time,
                   info={**outcome.info, "entrywise_failure": failed.raw_status})


def optimal_policy_update(plant, P_hat, R) -> PolicyUpdateResult:
    r"""The optimal-RL baseline (Vrabie et al.): Kleinman's step ``K = R^{-1} B^T P_hat``.

    Parameters
    ----------
    plant : control.StateSpace or array_like
        The plant or its input matrix ``B``.
    P_hat : array_like, shape (n, n)
        Symmetric estimate of the value kernel.
    R : array_like, shape (m, m)
        Positive definite input weight.

    Returns
    -------
    PolicyUpdateResult
        ``success=True``, ``status="optimal_rl"`` and ``decay_rate=nan``: the step carries no
        certificate, which is the point of comparison with :func:`robust_policy_update`.

    Raises
    ------
    ShapeError, NonFiniteError, InvalidInputError
        For bad shapes, non-finite entries, a zero column of ``B``, an asymmetric ``P_hat`` or
        a ``R`` that is not positive definite.

    See Also
    --------
    robust_policy_update : the certified update of Theorems 1 and 2.
    robustlmi.critic.fit_value_function : estimates the ``P_hat`` it takes.
    robustlmi.learning.learn : runs either update over a run.

    Notes
    -----
    .. math:: K_{i+1} = R^{-1} B^T \hat P_i .

    With the exact ``P`` this is policy iteration and converges to the LQR gain; with a noisy
    ``P_hat`` it may destabilise the loop.

    References
    ----------
    D. Vrabie, K. Vamvoudakis, F. Lewis, *Optimal Adaptive Control and Differential Games by
    Reinforcement Learning Principles*, IET, 2013.

    Examples
    --------
    >>> import numpy as np
    >>> res = optimal_policy_update(np.array([[0.0], [1.0]]), np.eye(2), np.eye(1))
    >>> res.K.tolist()
    [[0.0, 1.0]]
    """
    B, _, P_hat, _, _, R = _validate(plant, P_hat, R)
    n, m = B.shape
    K = np.linalg.solve(R, B.T @ P_hat)
    return PolicyUpdateResult(
        K=K, decay_rate=float("nan"), gamma1=float("nan"), gamma2=float("nan"), success=True,
        status=Status.OPTIMAL_RL, message="K = R^-1 B^T P_hat (no certificate)",
        solver="closed-form", mode="optimal", K_previous=np.full((m, n), np.nan),
        gain_norm=float(np.linalg.norm(K, 2)),
    )


# ----------------------------------------------------------------------- private workers
@dataclass(frozen=True)
class _UpdateArgs:
    """The validated arguments of :func:`robust_policy_update`."""

    B: np.ndarray
    K: np.ndarray
    P_hat: np.ndarray
    D: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    mode: str
    solver: str | None
    alpha_bound: str
    alpha_tol: float
    x: np.ndarray | None
    gain_bound: float
    eig_min: float
    saturating: np.ndarray | None
    constraints: GainConstraints | None


@dataclass(frozen=True)
class _Verification:
    """What the post-solve verification found for the backend's point (errata E9)."""

    K: np.ndarray
    alpha: float
    alpha_exact: float
    alpha_solver: float
    gamma1: float
    gamma2: float
    max_eigenvalue: float
    verify_tol: float
    gain_norm: float
    violation: float
    verified: bool


def _validate(plant, P_hat, R, *, K=None, D=None, Q=None):
    """``B`` and the validated matrices, in the order they are checked (shared by both updates).

    Returns ``(B, K, P_hat, D, Q, R)``, ``None`` for the matrices not given.
    """
    B = check_actuated("plant", input_matrix(plant))
    n, m = B.shape
    if K is not None:
        K = as_matrix("K", K, (m, n))
    P_hat = as_symmetric("P_hat", P_hat, n)
    if D is not None:
        D = as_symmetric("D", D, n)
        if (D < 0).any():
            raise InvalidInputError(f"D must be elementwise non-negative (min {D.min():.3g})")
    if Q is not None:
        Q = as_symmetric("Q", Q, n, psd="psd")
    R = as_symmetric("R", R, m, psd="pd")
    return B, K, P_hat, D, Q, R


def _validate_update(plant, K, P_hat, D, Q, R, *, mode, gain_bound, x, solver, alpha_bound,
                     alpha_tol, saturation, gain_constraints) -> _UpdateArgs:
    """Every check of :func:`robust_policy_update` that can raise, in its documented order."""
    B, K, P_hat, D, Q, R = _validate(plant, P_hat, R, K=K, D=D, Q=Q)
    n, m = B.shape
    if mode not in MODES:
        raise InvalidInputError(f"mode must be one of {MODES}, got {mode!r}")
    if solver is not None and solver not in SOLVERS:
        raise InvalidInputError(f"solver must be one of {sorted(SOLVERS)} or None, got {solver!r}")
    if alpha_bound not in ALPHA_BOUNDS:
        raise InvalidInputError(f"alpha_bound must be one of {ALPHA_BOUNDS}, got {alpha_bound!r}")
    if alpha_tol is None:
        alpha_tol = config.defaults["update.alpha_tol"]
    alpha_tol = as_positive_scalar("alpha_tol", alpha_tol, allow_zero=True)
    if mode == "frequent":
        if x is None:
            raise InvalidInputError("x is required when mode='frequent' (it fixes the orthant)")
        x = as_float_array("x", x, ndim=1)
        if x.shape != (n,):
            raise ShapeError(f"x must have shape ({n},), got {x.shape}")
    elif x is not None:
        x = as_float_array("x", x, ndim=1)
    if gain_bound is None:
        gain_bound = default_gain_bound(K, P_hat, B, R)
    gain_bound = as_positive_scalar("gain_bound", gain_bound)
    eig_min = float(np.linalg.eigvalsh(P_hat)[0])
    if eig_min <= 0:
        raise NotPositiveDefiniteError(
            f"P_hat must be positive definite (smallest eigenvalue {eig_min:.4g}); an indefinite "
            "estimate cannot be the value kernel of a stabilising gain"
        )
    saturating = saturating_inputs(saturation, m)
    if saturating is not None and saturating.sum() > 6:
        raise InvalidInputError("saturation: at most 6 saturating inputs (2^6 sector vertices)")
    constraints = as_gain_constraints(gain_constraints, m, n)
    if mode in ("vertex", "entrywise") and solver not in (None, "clarabel"):
        raise InvalidInputError(
            f"solver={solver!r} does not solve mode={mode!r}; use solver=None or 'clarabel'"
        )
    return _UpdateArgs(B, K, P_hat, D, Q, R, mode, solver, alpha_bound, alpha_tol, x,
                       gain_bound, eig_min, saturating, constraints)


def _build_lmi(args: _UpdateArgs) -> tuple[UpdateLMI, str]:
    """The problem of the mode and the backend that solves it."""
    B, K, P_hat, D, Q, R = args.B, args.K, args.P_hat, args.D, args.Q, args.R
    if args.mode == "vertex":
        lmi = VertexLMI(B, K, P_hat, D, Q, R, gain_bound=args.gain_bound,
                        saturating=args.saturating, constraints=args.constraints)
        return lmi, "clarabel"
    if args.mode == "entrywise":
        lmi = EntrywiseLMI(B, K, P_hat, D, Q, R, gain_bound=args.gain_bound,
                           saturating=args.saturating, constraints=args.constraints)
        return lmi, "clarabel"
    backend = default_solver(B.shape[0]) if args.solver is None else args.solver
    lmi = PolicyLMI(B, K, P_hat, D, Q, R, mode=args.mode, gain_bound=args.gain_bound, x=args.x,
                    alpha_bound=args.alpha_bound, saturating=args.saturating,
                    constraints=args.constraints)
    return lmi, backend


def _box_floor(args: _UpdateArgs) -> float:
    """The smallest eigenvalue over the box at or below which an update is refused (E8)."""
    return config.defaults["update.box_eigenvalue_rtol"] * max(1.0, float(np.abs(args.P_hat).max()))


def _box_report(args: _UpdateArgs, lmi: UpdateLMI) -> dict:
    """The positive-definiteness test of the box (errata E8) and the result fields it fills.

    ``V = x^T P x`` must be a Lyapunov function for every ``P`` in the box. The quick test
    ``lambda_min(P_hat) > beta`` is sufficient; when it fails, Rohn's vertex test decides
    exactly (``n <= MAX_EXACT_BOX_STATES``).
    """
    margin = args.eig_min - lmi.beta
    # the quick bound decides only when it clears the refusal floor: a margin of rounding size
    # (lambda_min(P_hat) = beta, e.g. a diagonal box whose largest radius sits on the smallest
    # entry's scale) would refuse a box whose exact minimum is far from zero
    floor = _box_floor(args)
    box_min = margin if margin > floor else max(margin, box_min_eigenvalue(args.P_hat, args.D))
    return dict(beta=lmi.beta, margin=margin, box_min_eigenvalue=box_min,
                gain_bound=args.gain_bound, alpha_bound=args.alpha_bound,
                sign_pattern=lmi.sign_pattern, saturating=args.saturating)


def _refuse_before_solve(args: _UpdateArgs, lmi: UpdateLMI, backend: str,
                         common: dict) -> PolicyUpdateResult | None:
    """The refusals decided without a solve: a box that is not positive definite (errata E8)
    and, in vertex mode, an open-loop vertex that caps ``alpha`` at or below ``alpha_tol``."""
    box_min = common["box_min_eigenvalue"]
    if box_min <= _box_floor(args):
        return _refuse(args.K, Status.BOX_NOT_POSITIVE_DEFINITE,
                       _box_message(args, lmi.beta, box_min), args.mode, solver=backend,
                       **common)
    if args.mode == "vertex":
        # Θ = 0 (every input saturated) is the open loop: its vertex LMIs do not contain K, so
        # their exact rate caps alpha for every gain and decides a hopeless box without a solve
        cap = lmi.open_loop_rate()
        if cap <= args.alpha_tol:
            return _refuse(
                args.K, Status.DECAY_RATE_TOO_SMALL,
                f"with every input saturated the loop is open, and over the box its decrease "
                f"caps the decay rate at {cap:.4g} <= alpha_tol = {args.alpha_tol:.3g} for "
                "every gain (exact, no solve needed), so K is unchanged. Shrink D in the "
                "directions that P_hat B K_i amplifies.",
                args.mode, solver=backend, **common,
            )
    return None


def _verify(lmi: UpdateLMI, outcome, gain_bound: float, constraints) -> _Verification:
    """Recompute the backend's point exactly: gain bound, decay rate, LMI eigenvalues (E9)."""
    tol = outcome.tolerance
    factor = config.defaults["update.verify_factor"]
    K_new, alpha_solver, pairs = lmi.unpack_all(outcome.z)
    gamma1, gamma2 = pairs[0]
    # a gain above the bound (a backend's tolerance, or an inaccurate answer) is scaled onto
    # it: Eq. 22 / errata E6 must hold exactly, whatever the size of the bound, and everything
    # below (the exact decay rate, the LMI eigenvalues) is verified for the scaled gain, so the
    # certificate is that of the gain returned
    gain_norm = spectral_norm(K_new)
    if gain_norm > gain_bound:
        K_new = K_new * (gain_bound / gain_norm)
        gain_norm = spectral_norm(K_new)
    gain_ok = gain_norm <= gain_bound * (1.0 + 4.0 * np.finfo(float).eps)
    alpha_exact = lmi.exact_decay_rate(K_new, gamma1, gamma2, extra=pairs[1:])
    alpha = alpha_exact - config.defaults["update.alpha_backoff"] * max(1.0, abs(alpha_exact))
    if np.isfinite(alpha):
        matrices = lmi.stability_matrices(lmi.pack(K_new, alpha, gamma1, gamma2, pairs[1:]))
        scale = max(1.0, max(float(np.abs(F).max()) for F in matrices))
        max_eig = max(largest_eigenvalue(F) for F in matrices)
    else:
        scale, max_eig = 1.0, float("inf")
    verify_tol = factor * tol * scale
    violation = constraints.violation(K_new) if constraints is not None else float("-inf")
    constraint_ok = violation <= factor * tol * max(1.0, float(np.abs(K_new).max()))
    verified = bool(np.isfinite(alpha) and max_eig <= verify_tol and gain_ok and constraint_ok)
    return _Verification(K_new, alpha, alpha_exact, float(alpha_solver), gamma1, gamma2,
                         max_eig, verify_tol, gain_norm, violation, verified)


def _certify(args: _UpdateArgs, lmi: UpdateLMI, outcome, common: dict) -> PolicyUpdateResult:
    """The result for the backend's outcome: refused unless its point verifies (errata E9)."""
    backend = outcome.solver  # e.g. "structured->clarabel" after a hand-off
    common.update(solver_status=outcome.status, solve_time=outcome.solve_time)
    K, mode = args.K, args.mode
    if outcome.z is None:
        status = (Status.INFEASIBLE if outcome.status == "infeasible" else
                  Status.SOLVER_FAILED)
        return _refuse(
            K, status,
            f"{backend} returned no usable point (status {outcome.raw_status}); K unchanged.",
            mode, solver=backend, **common,
        )
    check = _verify(lmi, outcome, args.gain_bound, args.constraints)
    common.update(solver_decay_rate=check.alpha_solver, max_eigenvalue=check.max_eigenvalue,
                  verify_tol=check.verify_tol, gain_norm=check.gain_norm,
                  constraint_violation=check.violation)
    if not check.verified:
        return _refuse(K, Status.VERIFICATION_FAILED,
                       _verification_message(backend, outcome, check, args.gain_bound),
                       mode, solver=backend, **common)
    if check.alpha <= args.alpha_tol:
        status = (Status.INFEASIBLE if outcome.status == "infeasible" else
                  Status.DECAY_RATE_TOO_SMALL)
        return _refuse(K, status, _too_small_message(backend, outcome, check.alpha,
                                                      args.alpha_tol),
                       mode, solver=backend, **common)
    return PolicyUpdateResult(
        K=check.K, decay_rate=float(check.alpha),
        gamma1=float(check.gamma1) if lmi.uses_gamma1 else float("nan"),
        gamma2=float(check.gamma2), success=True, status=Status.CERTIFIED,
        message=_certified_message(args, lmi, outcome, check.alpha),
        solver=backend, mode=mode, K_previous=K.copy(), **common,
    )


# ---------------------------------------------------------------------------- messages
def _box_message(args: _UpdateArgs, beta: float, box_min: float) -> str:
    n, eig_min = args.B.shape[0], args.eig_min
    if n <= MAX_EXACT_BOX_STATES:
        finding = (f"contains matrices that are not positive definite (lambda_min(P_hat) = "
                   f"{eig_min:.4g}, beta = {beta:.4g}; smallest eigenvalue over the box "
                   f"{box_min:.4g})")
    else:
        finding = (f"is not shown positive definite (lambda_min(P_hat) = {eig_min:.4g} <= "
                   f"beta = {beta:.4g}; the exact vertex test needs n <= "
                   f"{MAX_EXACT_BOX_STATES})")
    return (f"the box P_hat ± D {finding}, so no certificate is possible. Collect more or "
            "better-excited data to shrink D.")


def _verification_message(backend: str, outcome, check: _Verification, gain_bound) -> str:
    return (f"{backend} (status {outcome.raw_status}) returned a point that does not verify: "
            f"exact alpha {check.alpha_exact:.4g}, largest LMI eigenvalue "
            f"{check.max_eigenvalue:.3g} (tol {check.verify_tol:.2g}), ||K|| = "
            f"{check.gain_norm:.4g} vs bound {gain_bound:.4g}, gain constraint violation "
            f"{check.violation:.3g}.")


def _too_small_message(backend: str, outcome, alpha: float, alpha_tol: float) -> str:
    return (f"best certified decay rate {alpha:.4g} is not above alpha_tol = {alpha_tol:.3g}: "
            "no strict decrease can be certified for this box, so K is unchanged"
            + ("." if outcome.status == "optimal" else
               f" ({backend} stopped with status {outcome.raw_status}, so a better point may "
               "exist: raise max_iter)."))


def _certified_message(args: _UpdateArgs, lmi: UpdateLMI, outcome, alpha: float) -> str:
    handoff = outcome.info.get("handoff_reason")
    note = "" if outcome.status == "optimal" else f" (solver status {outcome.raw_status})"
    note += f"; structured reduction handed off: {handoff}" if handoff else ""
    if "first_backend" in outcome.info:
        note += (f"; {outcome.info['first_backend']} failed ({outcome.info['first_raw_status']}),"
                 " so the other SDP backend answered")
    if "entrywise_failure" in outcome.info:
        note += (f"; the entrywise SDP failed ({outcome.info['entrywise_failure']}), so general "
                 "mode's gain is certified with multipliers lifted from Theorem 1's bound")
    where = ("" if args.mode != "frequent"
             else f" on the orthant {lmi.sign_pattern.astype(int).tolist()}")
    if args.saturating is not None and args.saturating.any():
        where += f" and every saturation of inputs {np.flatnonzero(args.saturating).tolist()}"
    return (f"certified decay rate {alpha:.6g} for the true P of K, wherever it lies in "
            f"the box{where}{note}")
