r"""The policy-update LMIs of Theorems 1 and 2 as affine matrix functions.

A policy update searches the decision vector ``z = (vec K, alpha, gamma1, gamma2)`` (``vec`` row
by row; frequent mode has no ``gamma1``) for the largest decay rate ``alpha`` such that

.. math:: F(z) = F_0 + \sum_k z_k F_k \preceq 0, \qquad G(z) = G_0 + \sum_k z_k G_k \succeq 0 ,

where ``F`` is the stability LMI of the mode and ``G`` the gain bound
``[[zeta I, K^T], [K, I]] ⪰ 0`` (errata E6). :class:`PolicyLMI` builds ``F`` and ``G``
from one assembly routine, so the matrices a backend solves with are the same matrices the
verification re-assembles at the solution.

General mode, Theorem 1 with the corrected third block (errata E5):

.. math::
    \begin{bmatrix} U & K^T B^T & \beta I \\ B K & -\gamma_2 I & 0 \\
    \beta I & 0 & -\gamma_1 I \end{bmatrix} \preceq 0, \quad
    U = M - \hat P B K - K^T B^T \hat P + \alpha H,

    M = -Q - K_i^T R K_i + \hat P B K_i + K_i^T B^T \hat P + \gamma_1 K_i^T B^T B K_i
        + \beta^2 \gamma_2 I, \quad H = \hat P + \tfrac{\beta^2}{2} I + I .

Frequent mode, Theorem 2, on the orthant of ``x``:

.. math::
    \begin{bmatrix} V & K^T B^T \\ B K & -\gamma_2 I \end{bmatrix} \preceq 0, \quad
    V = M + \gamma_2 C C^T - \hat P B K - K^T B^T \hat P
        + \alpha (\hat P + \tfrac12 C C^T + I),

    M = -Q - K_i^T R K_i + \hat P B K_i + K_i^T B^T \hat P + H_i ,

with ``C = maximize(dP, x)`` and ``H_i = maximize(dP B K_i + K_i^T B^T dP, x)``.

The ``alpha_bound`` option picks the bound on ``alpha dP`` (errata E13):

* ``"paper"`` (default): ``alpha (½ dP dP^T + I)``, as printed;
* ``"young"``: ``alpha (½ dP dP^T + ½ I)``, the tight form of Lemma 2;
* ``"tight"``: ``alpha beta I`` in general mode, ``alpha C`` (Lemma 3) in frequent mode.

Each option's weight matrix is ``⪯`` the paper's, so it never gives a smaller optimal ``alpha``.

Input saturation (sector condition). When input ``j`` saturates, ``u_j = sat(v_j)`` with
``v = -K_{i+1} x`` and limits ``lower_j <= 0 <= upper_j``, the applied input is
``u = Θ v`` with ``Θ = diag(θ)``, ``θ_j ∈ [0, 1]``. ``Vdot + alpha V`` is affine in each
``θ_j``, so it is ``<= 0`` for every ``θ`` in the box if it is at its vertices: the LMI of the
mode is imposed at every vertex with ``B K_{i+1}`` replaced by ``B Θ K_{i+1}``, each vertex
with its own multipliers ``(γ1, γ2)``. The all-saturated vertex ``Θ = 0`` is the open-loop
condition, still free of ``A`` by the Lyapunov identity of ``K_i`` (as in Theorem 1).

Vertex mode (this library's extension, exact for the box): by the Lyapunov identity of
``K_i`` the true kernel ``P`` gives ``P (A - B Θ K) + (A - B Θ K)^T P + alpha P =
-Q - K_i^T R K_i + P B (K_i - Θ K) + (.)^T + alpha P``, which is affine in ``P``. It is
``⪯ 0`` for every ``P`` of the box ``|P - P_hat| <= D`` exactly when it is at the ``2^k``
vertices of the box (:func:`robustlmi.intervals.box_vertices`), so
:class:`VertexLMI` imposes

.. math::
    -Q - K_i^T R K_i + P_v B (K_i - Θ K) + (K_i - Θ K)^T B^T P_v + \alpha P_v \preceq 0

at every box vertex ``P_v`` and sector vertex ``Θ``, with no Young bound and no multiplier.
Theorem 1's LMI implies it (its norm ball ``||P - P_hat||_2 <= beta`` contains the box), so its
optimal ``alpha`` is never smaller.

Structural constraints on the gain are linear: elementwise ``lower <= K <= upper`` and
``A_K vec(K) <= b`` (``vec`` row by row), see :class:`GainConstraints`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ._linalg import solve_triangular
from ._vectorize import svec, svec_indices  # noqa: F401 - public here since 0.1 (errata E19)
from .bounds import ALPHA_BOUNDS, theorem1_bounds, theorem2_bounds
from .enums import Mode
from .exceptions import InvalidInputError
from .intervals import box_vertices, sign_pattern, worst_case_norm

__all__ = [
    "PolicyLMI",
    "VertexLMI",
    "GainConstraints",
    "ALPHA_BOUNDS",
    "MODES",
    "saturation_vertices",
    "svec",
    "svec_indices",
]

MODES = tuple(mode.value for mode in Mode)


@dataclass(frozen=True)
class GainConstraints:
    """Linear constraints on the new gain: ``lower <= K <= upper`` and ``A vec(K) <= b``.

    Parameters
    ----------
    lower, upper : ndarray, shape (m, n), optional
        Elementwise bounds (``-inf``/``inf`` where free). In the glucose example physiology
        fixes the signs: ``K[0, 0] <= 0`` (insulin rises with glucose) and ``K[0, 1] >= 0``.
    A, b : ndarray, optional
        General inequalities on ``vec(K)`` (row-major), ``A`` of shape ``(p, m n)``.

    Notes
    -----
    These encode domain knowledge about admissible gains. They shrink the feasible set, so
    they can only lower the optimal decay rate; they do not weaken the certificate.
    """

    lower: np.ndarray | None = None
    upper: np.ndarray | None = None
    A: np.ndarray | None = None
    b: np.ndarray | None = None

    def rows(self, m: int, n: int) -> tuple[np.ndarray, np.ndarray]:
        """All constraints as ``G vec(K) <= h`` (infinite bounds dropped)."""
        size = m * n
        G_rows, h = [np.zeros((0, size))], [np.zeros(0)]
        if self.upper is not None:
            upper = np.broadcast_to(np.asarray(self.upper, float), (m, n)).ravel()
            finite = np.isfinite(upper)
            G_rows.append(np.eye(size)[finite])
            h.append(upper[finite])
        if self.lower is not None:
            lower = np.broadcast_to(np.asarray(self.lower, float), (m, n)).ravel()
            finite = np.isfinite(lower)
            G_rows.append(-np.eye(size)[finite])
            h.append(-lower[finite])
        if self.A is not None:
            G_rows.append(np.asarray(self.A, float).reshape(-1, size))
            h.append(np.asarray(self.b, float).ravel())
        return np.vstack(G_rows), np.concatenate(h)

    def violation(self, K) -> float:
        """Largest violation ``max(G vec(K) - h)`` (``<= 0`` when satisfied)."""
        K = np.asarray(K, float)
        G, h = self.rows(*K.shape)
        return float(np.max(G @ K.ravel() - h)) if h.size else -np.inf


def saturation_vertices(saturating) -> tuple[np.ndarray, ...]:
    """The vertices ``θ`` of the sector box: nominal ``θ = 1`` first, then every subset of the
    saturating channels set to 0.

    Parameters
    ----------
    saturating : array_like of bool, shape (m,)
        Which inputs can saturate.

    Returns
    -------
    tuple of ndarray
        ``2^k`` vectors of 0/1 for ``k`` saturating channels.

    Raises
    ------
    ValueError
        If ``saturating`` cannot be read as booleans.

    Examples
    --------
    >>> [v.tolist() for v in saturation_vertices([True, False])]
    [[1.0, 1.0], [0.0, 1.0]]
    """
    saturating = np.asarray(saturating, dtype=bool)
    channels = np.flatnonzero(saturating)
    vertices = []
    for mask in range(2 ** channels.size):
        theta = np.ones(saturating.size)
        for bit, channel in enumerate(channels):
            if mask >> bit & 1:
                theta[channel] = 0.0
        vertices.append(theta)
    return tuple(vertices)


class _GainBoundLMI:
    """Sizes, the gain-bound LMI and the linear gain constraints, shared by both LMI classes.

    Subclasses provide ``B``, ``gain_bound``, ``constraints`` and ``n_variables``; ``K``
    occupies the first ``m n`` entries of ``z`` (row-major).
    """

    @property
    def n(self) -> int:
        """Number of states."""
        return self.B.shape[0]

    @property
    def m(self) -> int:
        """Number of inputs."""
        return self.B.shape[1]

    @property
    def zeta(self) -> float:
        """``zeta = gain_bound**2`` of the gain-bound LMI."""
        return float(self.gain_bound) ** 2

    def gain_matrix(self, K) -> np.ndarray:
        """Assemble ``G = [[zeta I, K^T], [K, I]]`` (``G ⪰ 0`` iff ``||K||_2^2 <= zeta``)."""
        n, m = self.n, self.m
        K = np.asarray(K, dtype=float).reshape(m, n)
        G = np.zeros((n + m, n + m))
        G[:n, :n] = self.zeta * np.eye(n)
        G[n:, n:] = np.eye(m)
        G[n:, :n] = K
        G[:n, n:] = K.T
        return G

    def linear_constraints(self) -> tuple[np.ndarray, np.ndarray]:
        """The gain constraints as ``G_lin z <= h`` on the whole decision vector."""
        if self.constraints is None:
            return np.zeros((0, self.n_variables)), np.zeros(0)
        G, h = self.constraints.rows(self.m, self.n)
        padded = np.zeros((G.shape[0], self.n_variables))
        padded[:, : self.m * self.n] = G
        return padded, h


@dataclass(frozen=True)
class PolicyLMI(_GainBoundLMI):
    """The LMI data of one policy update, in the notation of the paper.

    Parameters
    ----------
    B : ndarray, shape (n, m)
        Input matrix.
    K_current : ndarray, shape (m, n)
        The gain ``K_i`` whose value kernel was estimated.
    P_hat, D : ndarray, shape (n, n)
        Centre and radius of the interval on ``P``.
    Q, R : ndarray
        Cost weights, ``(n, n)`` and ``(m, m)``.
    mode : {"general", "frequent"}
    gain_bound : float
        Bound on ``||K_{i+1}||_2``; ``zeta = gain_bound**2``.
    x : ndarray, shape (n,), optional
        State fixing the orthant, frequent mode only.
    alpha_bound : {"paper", "young", "tight"}
    saturating : ndarray of bool, shape (m,), optional
        Inputs that can saturate (sector condition); default none.
    constraints : GainConstraints, optional
        Linear constraints on ``K_{i+1}``.

    Notes
    -----
    Inputs are assumed validated (see :func:`robustlmi.robust_policy_update`).
    """

    B: np.ndarray
    K_current: np.ndarray
    P_hat: np.ndarray
    D: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    mode: str = "general"
    gain_bound: float = 1.0
    x: np.ndarray | None = None
    alpha_bound: str = "paper"
    saturating: np.ndarray | None = None
    constraints: GainConstraints | None = None
    vertices: tuple = field(init=False, repr=False)
    beta: float = field(init=False)
    sign_pattern: np.ndarray | None = field(init=False)
    C: np.ndarray | None = field(init=False, repr=False)
    CCt: np.ndarray | None = field(init=False, repr=False)
    G_i: np.ndarray | None = field(init=False, repr=False)
    H_i: np.ndarray | None = field(init=False, repr=False)
    M0: np.ndarray = field(init=False, repr=False)
    H: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.mode not in ("general", "frequent"):
            raise InvalidInputError(
                f"PolicyLMI mode must be 'general' or 'frequent', got {self.mode!r} (vertex mode "
                "is VertexLMI)"
            )
        B, K_i, P_hat = self.B, self.K_current, self.P_hat
        beta = worst_case_norm(self.D)
        object.__setattr__(self, "beta", beta)
        # M without its gamma terms: -Q - K_i^T R K_i + P_hat B K_i + K_i^T B^T P_hat
        PBKi = P_hat @ B @ K_i
        M0 = -self.Q - K_i.T @ self.R @ K_i + PBKi + PBKi.T
        # the matrices of Lemma 2 (Theorem 1) and Lemma 3 (Theorem 2) come from robustlmi.bounds
        if self.mode == "general":
            s = C = CCt = H_i = None
            G_i, H = theorem1_bounds(P_hat, B @ K_i, beta, self.alpha_bound)
        else:
            s = sign_pattern(self.x)
            G_i = None
            C, CCt, H_i, H = theorem2_bounds(P_hat, B @ K_i, self.D, self.x, self.alpha_bound)
            M0 = M0 + H_i
        saturating = (np.zeros(self.m, dtype=bool) if self.saturating is None
                      else np.asarray(self.saturating, dtype=bool))
        object.__setattr__(self, "vertices", saturation_vertices(saturating))
        object.__setattr__(self, "sign_pattern", s)
        object.__setattr__(self, "C", C)
        object.__setattr__(self, "CCt", CCt)
        object.__setattr__(self, "G_i", G_i)
        object.__setattr__(self, "H_i", H_i)
        object.__setattr__(self, "M0", 0.5 * (M0 + M0.T))
        object.__setattr__(self, "H", 0.5 * (H + H.T))

    @property
    def uses_gamma1(self) -> bool:
        """General mode with ``beta > 0`` has the third block and ``gamma1``."""
        return self.mode == "general" and self.beta > 0

    @property
    def n_vertices(self) -> int:
        """Number of sector vertices (1 without saturation)."""
        return len(self.vertices)

    @property
    def multiplier_names(self) -> tuple[str, ...]:
        """``("gamma1", "gamma2")`` or ``("gamma2",)``: the multipliers of one vertex."""
        return ("gamma1", "gamma2") if self.uses_gamma1 else ("gamma2",)

    @property
    def variable_names(self) -> tuple[str, ...]:
        """Names of the scalar decision variables after the ``m n`` entries of ``K``.

        ``alpha``, then the multipliers of the nominal vertex, then ``gamma1@k``, ``gamma2@k``
        for the saturated vertices ``k = 1, 2, ...``.
        """
        names = ["alpha", *self.multiplier_names]
        for k in range(1, self.n_vertices):
            names += [f"{name}@{k}" for name in self.multiplier_names]
        return tuple(names)

    @property
    def n_variables(self) -> int:
        """Length of ``z``."""
        return self.m * self.n + len(self.variable_names)

    def variable_scale(self) -> np.ndarray:
        """Typical magnitudes of the entries of ``z``, for the backends to solve in ``z / scale``.

        The multipliers balance the two terms of each Young bound: ``gamma2`` balances
        ``gamma2 b^2`` against ``||B K||^2 / gamma2`` (``b = beta``, or ``||C||`` in frequent
        mode), so ``gamma2 ~ ||B|| gain_bound / b``; ``gamma1`` balances ``gamma1 ||B K_i||^2``
        against ``beta^2 / gamma1``. Without this the optimum can sit at ``gamma2 ~ 1e4`` and
        the interior-point methods stop early on the flat objective.
        """
        tiny = np.finfo(float).tiny
        b_norm = max(float(np.linalg.norm(self.B, 2)), tiny)
        gain_scale = max(self.gain_bound, tiny)
        spread = self.beta if self.mode == "general" else float(np.linalg.norm(self.C, 2))
        gamma2 = b_norm * gain_scale / spread if spread > 0 else 1.0
        gamma2 = float(np.clip(gamma2, 1e-6, 1e6))
        bki = float(np.linalg.norm(self.B @ self.K_current, 2))
        gamma1 = float(np.clip(self.beta / bki, 1e-6, 1e6)) if bki > 0 and self.beta > 0 else 1.0
        per_vertex = [gamma1, gamma2] if self.uses_gamma1 else [gamma2]
        tail = [1.0] + per_vertex * self.n_vertices
        return np.concatenate([np.full(self.m * self.n, gain_scale / np.sqrt(self.m)), tail])

    def pack(self, K, alpha, gamma1, gamma2, extra=()) -> np.ndarray:
        """The decision vector ``z``; ``extra`` holds ``(gamma1, gamma2)`` of further vertices."""
        def multipliers(g1, g2):
            return [float(g1), float(g2)] if self.uses_gamma1 else [float(g2)]

        tail = [float(alpha), *multipliers(gamma1, gamma2)]
        extra = list(extra)
        for k in range(1, self.n_vertices):
            g1, g2 = extra[k - 1] if k - 1 < len(extra) else (gamma1, gamma2)
            tail += multipliers(g1, g2)
        return np.concatenate([np.asarray(K, dtype=float).ravel(), tail])

    def unpack_all(self, z) -> tuple[np.ndarray, float, list[tuple[float, float]]]:
        """``(K, alpha, [(gamma1, gamma2) per vertex])``; ``gamma1`` is 0 where unused."""
        z = np.asarray(z, dtype=float)
        K = z[: self.m * self.n].reshape(self.m, self.n)
        rest = z[self.m * self.n :]
        alpha = float(rest[0])
        width = len(self.multiplier_names)
        pairs = []
        for k in range(self.n_vertices):
            chunk = rest[1 + k * width : 1 + (k + 1) * width]
            if width == 2:
                pairs.append((float(chunk[0]), float(chunk[1])))
            else:
                pairs.append((0.0, float(chunk[0])))
        return K, alpha, pairs

    def unpack(self, z) -> tuple[np.ndarray, float, float, float]:
        """``(K, alpha, gamma1, gamma2)`` of the nominal vertex; ``gamma1`` is 0 where unused."""
        K, alpha, pairs = self.unpack_all(z)
        return K, alpha, pairs[0][0], pairs[0][1]

    # ------------------------------------------------------------------ assembly
    @property
    def stability_size(self) -> int:
        """Order of the stability LMI: ``3n`` (general, ``beta > 0``) or ``2n``."""
        return 3 * self.n if self.uses_gamma1 else 2 * self.n

    def stability_matrix(self, K, alpha, gamma1, gamma2, vertex: int = 0) -> np.ndarray:
        """Assemble the stability LMI ``F`` of the mode at one sector vertex (``F ⪯ 0``).

        ``vertex = 0`` is the nominal LMI of Theorem 1 or 2; vertex ``k`` replaces ``B K`` by
        ``B Θ_k K`` (see :func:`saturation_vertices`).
        """
        n = self.n
        identity = np.eye(n)
        K = np.asarray(K, dtype=float).reshape(self.m, n)
        BK = self.B @ (self.vertices[vertex][:, None] * K)
        U = self._leading_block(BK, alpha, gamma1, gamma2)
        size = self.stability_size
        F = np.zeros((size, size))
        F[:n, :n] = U
        F[n : 2 * n, :n] = BK
        F[:n, n : 2 * n] = BK.T
        F[n : 2 * n, n : 2 * n] = -gamma2 * identity
        if self.uses_gamma1:  # corrected third block [β I; 0; -γ1 I], errata E5
            F[2 * n :, :n] = self.beta * identity
            F[:n, 2 * n :] = self.beta * identity
            F[2 * n :, 2 * n :] = -gamma1 * identity
        return 0.5 * (F + F.T)

    def _leading_block(self, BK, alpha, gamma1, gamma2) -> np.ndarray:
        """``U`` of Eq. (19) (general) or ``V`` of Theorem 2 (frequent) for ``B K`` given."""
        PBK = self.P_hat @ BK
        U = self.M0 - PBK - PBK.T + alpha * self.H
        if self.mode == "general":
            U = U + gamma1 * self.G_i + self.beta**2 * gamma2 * np.eye(self.n)  # M, Eq. (20)
        else:
            U = U + gamma2 * self.CCt  # V, Theorem 2
        return U

    def stability_matrices(self, z) -> list[np.ndarray]:
        """The stability LMIs of every vertex at ``z``."""
        K, alpha, pairs = self.unpack_all(z)
        return [self.stability_matrix(K, alpha, g1, g2, vertex=k)
                for k, (g1, g2) in enumerate(pairs)]

    def _evaluate(self, z) -> tuple[list[np.ndarray], np.ndarray]:
        return self.stability_matrices(z), self.gain_matrix(self.unpack(z)[0])

    def affine_form(self):
        """Coefficients of ``F_v(z) = F0_v + sum z_k F_{v,k}`` (each vertex ``v``) and of
        ``G(z) = G0 + sum z_k G_k``.

        Returns
        -------
        F0, F_coefficients : list of ndarray
            Per vertex: ``(d, d)`` and ``(n_variables, d, d)``. Without saturation each list
            has one entry.
        G0, G_coefficients : ndarray
            The gain-bound LMI.

        Notes
        -----
        All maps are affine in ``z``, so ``F_k = F(e_k) - F(0)`` exactly; the tests check the
        decomposition at random points.
        """
        nz = self.n_variables
        F0, G0 = self._evaluate(np.zeros(nz))
        F_coefficients = [np.empty((nz,) + F.shape) for F in F0]
        G_coefficients = np.empty((nz,) + G0.shape)
        for k in range(nz):
            unit = np.zeros(nz)
            unit[k] = 1.0
            Fk, Gk = self._evaluate(unit)
            for v, F in enumerate(Fk):
                F_coefficients[v][k] = F - F0[v]
            G_coefficients[k] = Gk - G0
        return F0, F_coefficients, G0, G_coefficients

    # ------------------------------------------------------------------ certification
    def schur_complement(self, K, gamma1, gamma2, vertex: int = 0) -> np.ndarray | None:
        """``S0`` with ``F(K, alpha, ...) ⪯ 0  <=>  S0 + alpha H ⪯ 0`` (``None`` if undefined).

        Notes
        -----
        General mode:
        ``S0 = M - P_hat B K - K^T B^T P_hat + (1/γ2) K^T B^T B K + (β²/γ1) I``, the scalar
        condition at the end of the proof of Theorem 1 (``K`` replaced by ``Θ K`` at a
        saturated vertex). The lower-right blocks ``-γ2 I`` and ``-γ1 I`` must be negative
        definite for the equivalence, so ``γ1, γ2 > 0`` is needed unless the coupling block
        vanishes.
        """
        n = self.n
        K = np.asarray(K, dtype=float).reshape(self.m, n)
        BK = self.B @ (self.vertices[vertex][:, None] * K)
        base = self._leading_block(BK, 0.0, gamma1, gamma2)
        coupling_tol = 1e-14 * max(1.0, float(np.max(np.abs(BK))) if BK.size else 1.0)
        if gamma2 > 0:
            base = base + BK.T @ BK / gamma2
        elif BK.size and np.max(np.abs(BK)) > coupling_tol:
            return None
        if self.uses_gamma1:
            if gamma1 <= 0:
                return None
            base = base + (self.beta**2 / gamma1) * np.eye(n)
        return 0.5 * (base + base.T)

    def exact_decay_rate(self, K, gamma1, gamma2, extra=()) -> float:
        """The largest ``alpha`` with every vertex LMI ``⪯ 0`` for fixed ``K`` and multipliers.

        For each vertex it is the smallest generalised eigenvalue of ``(-S0, H)``, with
        ``H ≻ 0``; the minimum over vertices is returned (``-inf`` when a Schur complement is
        undefined). ``extra`` holds the ``(gamma1, gamma2)`` of the saturated vertices.
        """
        pairs = [(gamma1, gamma2), *list(extra)]
        rates = []
        for vertex in range(self.n_vertices):
            g1, g2 = pairs[vertex] if vertex < len(pairs) else (gamma1, gamma2)
            S0 = self.schur_complement(K, g1, g2, vertex=vertex)
            if S0 is None:
                return -np.inf
            # smallest generalised eigenvalue of (-S0, H) via H = L L^T
            Y = self._H_factor_inverse @ (-S0) @ self._H_factor_inverse.T
            rates.append(float(np.linalg.eigvalsh(0.5 * (Y + Y.T))[0]))
        return min(rates)

    @property
    def _H_factor_inverse(self) -> np.ndarray:
        """``L^{-1}`` for the Cholesky factor ``H = L L^T`` (cached)."""
        factor = self.__dict__.get("_H_cholesky_inverse")
        if factor is None:
            factor = solve_triangular(np.linalg.cholesky(self.H), np.eye(self.n), lower=True)
            object.__setattr__(self, "_H_cholesky_inverse", factor)
        return factor


@dataclass(frozen=True)
class VertexLMI(_GainBoundLMI):
    r"""The exact robust policy-update LMI over the box: one LMI per box and sector vertex.

    Parameters
    ----------
    B : ndarray, shape (n, m)
        Input matrix.
    K_current : ndarray, shape (m, n)
        The gain ``K_i`` whose value kernel was estimated.
    P_hat, D : ndarray, shape (n, n)
        Centre and radius of the interval on ``P``; at most
        :data:`~robustlmi.intervals.MAX_BOX_VERTEX_ENTRIES` entries of ``D`` on and above the
        diagonal may be positive.
    Q, R : ndarray
        Cost weights, ``(n, n)`` and ``(m, m)``.
    gain_bound : float
        Bound on ``||K_{i+1}||_2``; ``zeta = gain_bound**2``.
    saturating : ndarray of bool, shape (m,), optional
        Inputs that can saturate (sector condition); default none.
    constraints : GainConstraints, optional
        Linear constraints on ``K_{i+1}``.

    Raises
    ------
    InvalidInputError
        If ``D`` has more uncertain entries than the vertex enumeration allows.

    Notes
    -----
    The decision vector is ``z = (vec K, alpha)``. For box vertex ``P_v`` and sector vertex
    ``Θ`` the stability LMI is

    .. math::
        F_{v,Θ}(K, \alpha) = -Q - K_i^T R K_i + P_v B (K_i - Θ K) + (K_i - Θ K)^T B^T P_v
        + \alpha P_v \preceq 0 ,

    the Lyapunov derivative ``P (A - B Θ K) + (A - B Θ K)^T P + alpha P`` written with the
    identity ``P (A - B K_i) + (A - B K_i)^T P = -Q - K_i^T R K_i`` (Lemma 1), which removes
    ``A``. It is affine in ``P``, so the vertex LMIs hold if and only if the decrease
    ``Vdot <= -alpha V`` holds for every ``P`` in the box and every ``θ ∈ [0, 1]^k``. The
    symbolic check is ``vertex_mode_is_exact_on_the_box`` in :mod:`robustlmi.derivations`.

    References
    ----------
    Ngo & Godtliebsen, Lemma 1 and Theorem 1 (of which this is the exact robust counterpart);
    S. Boyd, L. El Ghaoui, E. Feron, V. Balakrishnan, *Linear Matrix Inequalities in System and
    Control Theory*, SIAM 1994, Section 5.1 (polytopic uncertainty).
    """

    B: np.ndarray
    K_current: np.ndarray
    P_hat: np.ndarray
    D: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    gain_bound: float = 1.0
    saturating: np.ndarray | None = None
    constraints: GainConstraints | None = None
    mode: str = field(default="vertex", init=False)
    vertices: tuple = field(init=False, repr=False)
    P_vertices: np.ndarray = field(init=False, repr=False)
    beta: float = field(init=False)
    sign_pattern: None = field(default=None, init=False)
    M0: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "beta", worst_case_norm(self.D))
        object.__setattr__(self, "P_vertices", box_vertices(self.P_hat, self.D))
        saturating = (np.zeros(self.m, dtype=bool) if self.saturating is None
                      else np.asarray(self.saturating, dtype=bool))
        object.__setattr__(self, "vertices", saturation_vertices(saturating))
        # F_{v,Θ}(0, 0) = -Q_i + P_v B K_i + K_i^T B^T P_v for every box vertex (Lemma 1)
        PBKi = self.P_vertices @ (self.B @ self.K_current)
        M0 = -self.Q - self.K_current.T @ self.R @ self.K_current + PBKi + np.swapaxes(PBKi, 1, 2)
        object.__setattr__(self, "M0", 0.5 * (M0 + np.swapaxes(M0, 1, 2)))

    uses_gamma1 = False
    variable_names = ("alpha",)

    @property
    def n_vertices(self) -> int:
        """Number of stability LMIs: box vertices times sector vertices."""
        return len(self.P_vertices) * len(self.vertices)

    @property
    def n_variables(self) -> int:
        """Length of ``z = (vec K, alpha)``."""
        return self.m * self.n + 1

    @property
    def stability_size(self) -> int:
        """Order of each stability LMI: ``n``."""
        return self.n

    def variable_scale(self) -> np.ndarray:
        """Typical magnitudes of ``z``: ``gain_bound / sqrt(m)`` for ``K``, 1 for ``alpha``."""
        gain_scale = max(float(self.gain_bound), np.finfo(float).tiny)
        return np.concatenate([np.full(self.m * self.n, gain_scale / np.sqrt(self.m)), [1.0]])

    def pack(self, K, alpha, gamma1=0.0, gamma2=0.0, extra=()) -> np.ndarray:
        """The decision vector ``z``; the multiplier arguments exist for the common interface
        and are ignored (vertex mode has none)."""
        return np.concatenate([np.asarray(K, dtype=float).ravel(), [float(alpha)]])

    def unpack_all(self, z) -> tuple[np.ndarray, float, list[tuple[float, float]]]:
        """``(K, alpha, [(nan, nan)])``: vertex mode has no multipliers."""
        z = np.asarray(z, dtype=float)
        K = z[: self.m * self.n].reshape(self.m, self.n)
        return K, float(z[self.m * self.n]), [(float("nan"), float("nan"))]

    def unpack(self, z) -> tuple[np.ndarray, float, float, float]:
        """``(K, alpha, nan, nan)``."""
        K, alpha, _ = self.unpack_all(z)
        return K, alpha, float("nan"), float("nan")

    def _shifts(self, K) -> np.ndarray:
        """``P_v B Θ K + (.)^T`` for every (sector vertex, box vertex): ``(n_vertices, n, n)``."""
        K = np.asarray(K, dtype=float).reshape(self.m, self.n)
        blocks = []
        for theta in self.vertices:
            PBK = self.P_vertices @ (self.B @ (theta[:, None] * K))
            blocks.append(PBK + np.swapaxes(PBK, 1, 2))
        return np.concatenate(blocks)

    def _P_stack(self) -> np.ndarray:
        return np.concatenate([self.P_vertices] * len(self.vertices))

    def stability_stack(self, K, alpha) -> np.ndarray:
        """Every ``F_{v,Θ}(K, alpha)``, sector vertex by sector vertex, shape
        ``(n_vertices, n, n)``."""
        base = np.concatenate([self.M0] * len(self.vertices))
        return base - self._shifts(K) + float(alpha) * self._P_stack()

    def stability_matrices(self, z) -> list[np.ndarray]:
        """The stability LMIs ``F_{v,Θ}`` at ``z``."""
        K, alpha, _ = self.unpack_all(z)
        return list(self.stability_stack(K, alpha))

    def congruence(self) -> np.ndarray:
        """Diagonal ``s`` with ``s_i = 1 / sqrt(P_hat_ii)``: the backends solve
        ``diag(s) F diag(s) ⪯ 0``, equivalent to ``F ⪯ 0`` and balanced when the kernel's
        entries have very different scales (ones if a diagonal entry is not positive)."""
        diagonal = np.diag(self.P_hat)
        if np.all(diagonal > 0) and np.all(np.isfinite(diagonal)):
            return 1.0 / np.sqrt(diagonal)
        return np.ones(self.n)

    def affine_form(self):
        """Coefficients of ``F_j(z) = F0_j + sum z_k F_{j,k}`` and ``G(z) = G0 + sum z_k G_k``,
        in the layout of :meth:`PolicyLMI.affine_form` (one entry per stability LMI), each
        stability LMI balanced by the congruence :meth:`congruence` (verification uses the
        unbalanced :meth:`stability_matrices`)."""
        nz, mn = self.n_variables, self.m * self.n
        balance = np.outer(self.congruence(), self.congruence())
        F0 = list(np.concatenate([self.M0] * len(self.vertices)) * balance)
        coefficients = np.empty((nz, len(F0), self.n, self.n))
        for k in range(mn):
            unit = np.zeros(mn)
            unit[k] = 1.0
            coefficients[k] = -self._shifts(unit) * balance
        coefficients[mn] = self._P_stack() * balance
        F_coefficients = [coefficients[:, j] for j in range(len(F0))]
        G0 = self.gain_matrix(np.zeros((self.m, self.n)))
        G_coefficients = np.zeros((nz,) + G0.shape)
        for k in range(mn):
            unit = np.zeros(mn)
            unit[k] = 1.0
            G_coefficients[k] = self.gain_matrix(unit) - G0
        return F0, F_coefficients, G0, G_coefficients

    @staticmethod
    def _rates(F, P) -> np.ndarray:
        """Smallest generalised eigenvalue of ``(-F_j, P_j)`` for stacks ``F``, ``P``
        (``-inf`` everywhere if a ``P_j`` is not positive definite)."""
        try:
            L = np.linalg.cholesky(P)
        except np.linalg.LinAlgError:
            return np.full(len(P), -np.inf)
        L_inv = np.linalg.inv(L)
        Y = L_inv @ (-F) @ np.swapaxes(L_inv, 1, 2)
        return np.linalg.eigvalsh(0.5 * (Y + np.swapaxes(Y, 1, 2)))[:, 0]

    def exact_decay_rate(self, K, gamma1=0.0, gamma2=0.0, extra=()) -> float:
        """The largest ``alpha`` with every ``F_{v,Θ}(K, alpha) ⪯ 0``: the smallest generalised
        eigenvalue of ``(-F_{v,Θ}(K, 0), P_v)`` over all vertices (``-inf`` if a box vertex is
        not positive definite). The multiplier arguments are ignored."""
        return float(self._rates(self.stability_stack(K, 0.0), self._P_stack()).min())

    def open_loop_rate(self) -> float:
        """The cap on ``alpha`` set by the sector vertex ``Θ = 0``, where every input is
        saturated and the loop is open: ``F_{v,0}`` does not depend on ``K``, so no gain can be
        certified a larger rate. ``inf`` unless every input saturates."""
        if not self.vertices or np.any(self.vertices[-1]):
            return float("inf")
        return float(self._rates(self.M0, self.P_vertices).min())
