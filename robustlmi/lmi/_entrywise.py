r"""Robust counterparts over the box with one multiplier per uncertain entry (private).

Both make the exact decrease condition of vertex mode robust over the box ``|P - P_hat| <= D``
at sizes where its ``2^(n(n+1)/2)`` vertices cannot be enumerated, keeping the box's shape:

* :class:`~robustlmi.lmi.EntrywiseLMI` (entrywise mode, errata E22): one scalar Young
  multiplier per ordered pair ``(i, j)``, collected into one LMI of order ``n + |J|`` with
  second-order cones;
* :class:`~robustlmi.lmi.MatrixCubeLMI`: the matrix-cube relaxation of Ben-Tal & Nemirovski,
  one free matrix multiplier per entry, at least as tight and much larger (for comparison).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from scipy import sparse

from .._vectorize import svec, svec_indices, unsvec
from ..exceptions import InvalidInputError
from ..intervals import worst_case_norm
from ._gain import GainConstraints, _GainBoundLMI, saturation_vertices
from ._vertex import kernel_congruence

__all__ = ["EntrywiseLMI", "MatrixCubeLMI"]


class Multipliers(NamedTuple):
    """The multipliers of one sector vertex as :meth:`EntrywiseLMI.unpack_all` returns them:
    ``value`` (``λ``, or the cube's ``X`` stack) and the backend's ``alpha``, where the
    certified rates of ``value`` are sought first (they can form a narrow interval)."""

    value: np.ndarray
    alpha: float


@dataclass(frozen=True)
class _BoxLMI(_GainBoundLMI):
    """The data both relaxations share: the problem, its sector vertices, ``beta`` and
    ``F_Θ(P_hat)`` at ``K = 0``, ``alpha = 0`` (Lemma 1)."""

    B: np.ndarray
    K_current: np.ndarray
    P_hat: np.ndarray
    D: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    gain_bound: float = 1.0
    saturating: np.ndarray | None = None
    constraints: GainConstraints | None = None
    mode: str = field(default="entrywise", init=False)
    vertices: tuple = field(init=False, repr=False)
    beta: float = field(init=False)
    sign_pattern: None = field(default=None, init=False)
    M0: np.ndarray = field(init=False, repr=False)

    uses_gamma1 = False
    variable_names = ("alpha",)

    def __post_init__(self) -> None:
        object.__setattr__(self, "beta", worst_case_norm(self.D))
        saturating = (np.zeros(self.m, dtype=bool) if self.saturating is None
                      else np.asarray(self.saturating, dtype=bool))
        object.__setattr__(self, "vertices", saturation_vertices(saturating))
        # -Q - K_i^T R K_i + P_hat B K_i + (.)^T (Lemma 1)
        PBKi = self.P_hat @ self.B @ self.K_current
        M0 = -self.Q - self.K_current.T @ self.R @ self.K_current + PBKi + PBKi.T
        object.__setattr__(self, "M0", 0.5 * (M0 + M0.T))

    def congruence(self) -> np.ndarray:
        """Diagonal ``s`` with ``s_i = 1 / sqrt(P_hat_ii)``: the backend solves every LMI
        after the congruence ``diag(s) (.) diag(s)``, equivalent and balanced when the kernel's
        entries have very different scales (ones if a diagonal entry is not positive)."""
        return kernel_congruence(self.P_hat)

    def nominal(self, K, alpha, theta) -> np.ndarray:
        """``F_Θ(P_hat) = M0 - P_hat B Θ K - (.)^T + alpha P_hat``."""
        PBK = self.P_hat @ self.B @ (theta[:, None] * np.asarray(K, float).reshape(self.m,
                                                                                  self.n))
        return self.M0 - PBK - PBK.T + float(alpha) * self.P_hat


@dataclass(frozen=True)
class MatrixCubeLMI(_BoxLMI):
    r"""The matrix-cube relaxation of the robust decrease condition over the box.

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
    gain_bound : float
        Bound on ``||K_{i+1}||_2``; ``zeta = gain_bound**2``.
    saturating : ndarray of bool, shape (m,), optional
        Inputs that can saturate (sector condition); default none.
    constraints : GainConstraints, optional
        Linear constraints on ``K_{i+1}``.

    Notes
    -----
    By the Lyapunov identity of ``K_i`` (Lemma 1) the decrease condition of vertex mode,

    .. math::
        F_Θ(P) = -Q - K_i^T R K_i + P W_Θ + W_Θ^T P + \alpha P \preceq 0, \qquad
        W_Θ = B (K_i - Θ K),

    is affine in ``P``. Write the box as ``P = P_hat + Σ_k δ_k D_k E_k``, ``|δ_k| <= 1``, one
    ``k = (i, j)``, ``i <= j``, per positive entry of ``D``, with ``E_k = e_i e_j^T + e_j e_i^T``
    (``e_i e_i^T`` on the diagonal). Then ``F_Θ(P) = F_Θ(P_hat) + Σ_k δ_k F_{Θ,k}`` with

    .. math::
        F_{Θ,k} = D_k (E_k W_Θ + W_Θ^T E_k + \alpha E_k) ,

    a matrix of rank at most 4 that is non-zero only in rows and columns ``i, j``. The decision
    vector is ``z = (vec K, alpha, svec X_{Θ,k} ...)`` and the LMIs, jointly affine in ``z``,
    are, for every sector vertex ``Θ``,

    .. math::
        X_{Θ,k} \succeq F_{Θ,k}, \quad X_{Θ,k} \succeq -F_{Θ,k}, \quad
        F_Θ(\hat P) + \sum_k X_{Θ,k} \preceq 0 .

    For ``|δ_k| <= 1``, ``δ_k F_{Θ,k} = ½(1 + δ_k) F_{Θ,k} + ½(1 - δ_k)(-F_{Θ,k}) ⪯
    X_{Θ,k}``, so the LMIs imply ``F_Θ(P) ⪯ 0`` on the whole box: the certificate of vertex
    mode, without its vertices. The symbolic check is
    ``matrix_cube_bounds_the_box`` in :mod:`robustlmi.derivations`. With one uncertain entry the
    relaxation is exact (``X = -F_Θ(P_hat)``); in general it is within the factor ``π/2``
    ... ``2`` of the exact robust counterpart in the box's size (rank 2 ... 4, Ben-Tal &
    Nemirovski, Theorem 2.1).

    :meth:`stability_matrices` returns every LMI as ``⪯ 0``: ``F_{Θ,k} - X_{Θ,k}``,
    ``-F_{Θ,k} - X_{Θ,k}`` and the sum. :meth:`pack` makes the multipliers feasible for the
    first two at the given ``(K, alpha)`` by adding the smallest ``ε I`` needed (a backend's
    point sits on the boundary of its cones to within its tolerance), so the verification proves
    the multipliers it is given.

    References
    ----------
    A. Ben-Tal and A. Nemirovski, "On tractable approximations of uncertain linear matrix
    inequalities affected by interval uncertainty", *SIAM J. Optim.* 12(3), 2002, 811-833;
    Ngo & Godtliebsen, Lemma 1 and Theorem 1.
    """

    relaxation: str = field(default="cube", init=False)
    entries: tuple = field(init=False, repr=False)
    radii: np.ndarray = field(init=False, repr=False)
    E: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        n = self.n
        rows, cols = np.triu_indices(n)
        keep = self.D[rows, cols] > 0
        rows, cols = rows[keep], cols[keep]
        object.__setattr__(self, "entries", (rows, cols))
        object.__setattr__(self, "radii", self.D[rows, cols].astype(float))
        E = np.zeros((rows.size, n, n))
        E[np.arange(rows.size), rows, cols] = 1.0
        E[np.arange(rows.size), cols, rows] = 1.0
        object.__setattr__(self, "E", E)

    # --- sizes and layout -------------------------------------------------------------------

    @property
    def n_entries(self) -> int:
        """Number of uncertain entries ``k`` (positive ``D_ij``, ``i <= j``)."""
        return int(self.radii.size)

    @property
    def n_vertices(self) -> int:
        """Number of stability LMIs: ``1 + 2 n_entries`` per sector vertex."""
        return len(self.vertices) * (1 + 2 * self.n_entries)

    @property
    def _svec_size(self) -> int:
        return self.n * (self.n + 1) // 2

    @property
    def n_variables(self) -> int:
        """Length of ``z = (vec K, alpha, svec X_{Θ,k} ...)``."""
        return self.m * self.n + 1 + len(self.vertices) * self.n_entries * self._svec_size

    def variable_scale(self) -> np.ndarray:
        """Typical magnitudes of ``z``: ``gain_bound / sqrt(m)`` for ``K``, 1 for ``alpha``
        and, for ``X_{Θ,k}``, the size of ``F_{Θ,k}`` at ``K_i`` after the congruence."""
        gain_scale = max(float(self.gain_bound), np.finfo(float).tiny)
        s = self.congruence()
        rows, cols, _ = svec_indices(self.n)
        svec_balance = s[rows] * s[cols]
        W_scale = np.linalg.norm(self.B, 2) * max(gain_scale, np.linalg.norm(self.K_current, 2))
        X_scale = np.empty((self.n_entries, self._svec_size))
        for k, (i, j) in enumerate(zip(*self.entries, strict=True)):
            size = self.radii[k] * s[i] * s[j] * (2.0 * W_scale + 1.0)
            X_scale[k] = max(size, np.finfo(float).tiny) / svec_balance
        return np.concatenate([np.full(self.m * self.n, gain_scale / np.sqrt(self.m)), [1.0],
                               np.tile(X_scale.ravel(), len(self.vertices))])

    def pack(self, K, alpha, gamma1=0.0, gamma2=0.0, extra=()) -> np.ndarray:
        """The decision vector ``z`` for ``K``, ``alpha`` and the multipliers ``extra``: one
        stack ``X`` of shape ``(n_entries, n, n)`` per sector vertex, each ``X_{Θ,k}`` raised
        by the smallest ``ε I`` that makes it ``⪰ ±F_{Θ,k}(K, alpha)``. ``gamma1`` and
        ``gamma2`` exist for the common interface and are ignored."""
        K = np.asarray(K, dtype=float).reshape(self.m, self.n)
        stacks = self._feasible_multipliers(K, float(alpha), extra)
        return np.concatenate([K.ravel(), [float(alpha)]]
                              + [svec(X).ravel() for X in stacks])

    def unpack_all(self, z) -> tuple[np.ndarray, float, list]:
        """``(K, alpha, [(nan, nan), X_Θ0, X_Θ1, ...])``: no scalar multipliers, then the
        multiplier stack of each sector vertex (the ``extra`` of :meth:`pack`), as
        :class:`Multipliers` with the backend's ``alpha``."""
        z = np.asarray(z, dtype=float)
        mn, p, s = self.m * self.n, self.n_entries, self._svec_size
        K = z[:mn].reshape(self.m, self.n)
        stacks = []
        for v in range(len(self.vertices)):
            block = z[mn + 1 + v * p * s: mn + 1 + (v + 1) * p * s].reshape(p, s)
            X = np.array([unsvec(row, self.n) for row in block]).reshape(p, self.n, self.n)
            stacks.append(Multipliers(X, float(z[mn])))
        return K, float(z[mn]), [(float("nan"), float("nan"))] + stacks

    def unpack(self, z) -> tuple[np.ndarray, float, float, float]:
        """``(K, alpha, nan, nan)``."""
        K, alpha, _ = self.unpack_all(z)
        return K, alpha, float("nan"), float("nan")

    # --- the matrices -------------------------------------------------------------------

    def _W(self, K, theta) -> np.ndarray:
        """``W_Θ = B (K_i - Θ K)``."""
        return self.B @ (self.K_current - theta[:, None] * K)

    def terms(self, K, alpha, theta) -> np.ndarray:
        """The stack ``F_{Θ,k} = D_k (E_k W_Θ + W_Θ^T E_k + alpha E_k)``, shape
        ``(n_entries, n, n)``."""
        EW = self.E @ self._W(np.asarray(K, float).reshape(self.m, self.n), theta)
        return self.radii[:, None, None] * (EW + np.swapaxes(EW, 1, 2) + float(alpha) * self.E)

    def _feasible_multipliers(self, K, alpha, extra) -> list[np.ndarray]:
        """``extra`` with each ``X_{Θ,k}`` raised by ``ε_k I``, ``ε_k`` the smallest that makes
        ``X ⪰ ±F_{Θ,k}(K, alpha)``, with a relative margin of ``n`` ulps."""
        if len(extra) != len(self.vertices):
            raise InvalidInputError(
                f"entrywise mode needs one multiplier stack per sector vertex "
                f"({len(self.vertices)}), got {len(extra)}"
            )
        stacks = []
        p, n = self.n_entries, self.n
        for theta, X in zip(self.vertices, _values(extra), strict=True):
            X = np.asarray(X, dtype=float).reshape(p, n, n)
            X = 0.5 * (X + np.swapaxes(X, 1, 2))
            if p:
                F = self.terms(K, alpha, theta)
                upper = np.linalg.eigvalsh(np.concatenate([F - X, -F - X]))[:, -1]
                scale = np.abs(np.concatenate([F, X])).reshape(2, p, -1).max(axis=(0, 2))
                shift = np.maximum(0.0, np.maximum(upper[:p], upper[p:]))
                shift = np.where(shift > 0, shift + 4 * n * np.finfo(float).eps * scale, 0.0)
                X = X + shift[:, None, None] * np.eye(n)
            stacks.append(X)
        return stacks

    def stability_stack(self, K, alpha, extra) -> np.ndarray:
        """Every LMI, as ``⪯ 0``, at ``(K, alpha)`` and the multiplier stacks ``extra``
        (taken as given): per sector vertex ``F_Θ(P_hat) + Σ_k X_{Θ,k}``, then
        ``F_{Θ,k} - X_{Θ,k}`` and ``-F_{Θ,k} - X_{Θ,k}`` for every ``k``."""
        K = np.asarray(K, dtype=float).reshape(self.m, self.n)
        blocks = []
        for theta, X in zip(self.vertices, _values(extra), strict=True):
            X = np.asarray(X, dtype=float).reshape(self.n_entries, self.n, self.n)
            blocks.append((self.nominal(K, alpha, theta) + X.sum(axis=0))[None])
            if self.n_entries:
                F = self.terms(K, alpha, theta)
                blocks += [F - X, -F - X]
        return np.concatenate(blocks)

    def stability_matrices(self, z) -> list[np.ndarray]:
        """The LMIs of :meth:`stability_stack` at ``z``."""
        K, alpha, pairs = self.unpack_all(z)
        return list(self.stability_stack(K, alpha, pairs[1:]))

    def exact_decay_rate(self, K, gamma1=0.0, gamma2=0.0, extra=()) -> float:
        """The largest ``alpha`` at which the multipliers ``extra``, each raised by the
        smallest ``ε I`` (see :meth:`pack`), prove the LMIs at the gain ``K``.

        The largest eigenvalue of ``F_Θ(P_hat) + Σ_k (X_{Θ,k} + ε_k(alpha) I)`` is convex in
        ``alpha`` (``ε_k`` is a maximum of eigenvalues of matrices affine in ``alpha``), so the
        certified rates form an interval; its upper end is found by bisection to 1e-12
        relative, below the rate of ``F_Θ(P_hat)`` alone (``X ⪰ 0``). ``-inf`` if no rate is
        certified. The scalar multiplier arguments are ignored.
        """
        K = np.asarray(K, dtype=float).reshape(self.m, self.n)

        def worst(alpha: float) -> float:
            stacks = self._feasible_multipliers(K, alpha, extra)
            return float(max(np.linalg.eigvalsh(self.nominal(K, alpha, theta) + X.sum(axis=0))[-1]
                             for theta, X in zip(self.vertices, stacks, strict=True)))

        return _largest_certified_rate(self, K, worst, _hint(extra))

    # --- the conic form -------------------------------------------------------------------

    def conic_form(self):
        """The problem in Clarabel's form, assembled sparse: ``A z + s = b``, ``s`` in the
        cones, after the congruence :meth:`congruence` of every stability LMI.

        Returns
        -------
        A : scipy.sparse.csc_matrix, shape (rows, n_variables)
        b : ndarray, shape (rows,)
        cones : list of tuple
            ``("psd", order)`` or ``("nonneg", size)``, in row order.
        """
        n, m, p, s = self.n, self.m, self.n_entries, self._svec_size
        mn = m * n
        rows_idx, cols_idx, scale = svec_indices(n)
        balance = self.congruence()
        S = np.outer(balance, balance)
        svec_balance = S[rows_idx, cols_idx]
        blocks_A, blocks_b, cones = [], [], []

        def sv(X):  # svec of balanced matrices (stack), shape (..., s)
            return (np.asarray(X) * S)[..., rows_idx, cols_idx] * scale

        eye_s = sparse.identity(s, format="csr")
        for v, theta in enumerate(self.vertices):
            # derivatives with respect to vec K (row-major) and alpha, at z = 0
            unit = np.zeros(mn)
            nominal0 = self.nominal(np.zeros((m, n)), 0.0, theta)
            d_nominal = np.empty((mn + 1, n, n))
            d_terms = np.empty((mn + 1, p, n, n))
            terms0 = self.terms(np.zeros((m, n)), 0.0, theta)
            for q in range(mn):
                unit[:] = 0.0
                unit[q] = 1.0
                K_unit = unit.reshape(m, n)
                d_nominal[q] = self.nominal(K_unit, 0.0, theta) - nominal0
                d_terms[q] = self.terms(K_unit, 0.0, theta) - terms0
            d_nominal[mn] = self.P_hat
            d_terms[mn] = self.terms(np.zeros((m, n)), 1.0, theta) - terms0
            X_columns = slice(mn + 1 + v * p * s, mn + 1 + (v + 1) * p * s)
            # F_Θ(P_hat) + Σ X ⪯ 0:  s = svec(-F(z)) = b - A z with A = svec(dF), b = -svec(F0)
            head = sparse.csr_matrix(sv(d_nominal).T)
            X_part = sparse.hstack([eye_s.multiply(svec_balance[:, None])] * p) if p else None
            blocks_A.append(self._row_block(head, X_part, X_columns))
            blocks_b.append(-sv(nominal0))
            cones.append(("psd", n))
            if p:
                dF = sv(d_terms)  # (mn + 1, p, s)
                F0 = sv(terms0)  # (p, s)
                for k in range(p):
                    # X_k - F_k ⪰ 0:  s = X_k - F_k(z)  =>  A = [ svec dF_k, -I ],  b = -svec F0_k
                    # X_k + F_k ⪰ 0:  s = X_k + F_k(z)  =>  A = [-svec dF_k, -I ],  b =  svec F0_k
                    X_k = sparse.csr_matrix(
                        (-svec_balance, (np.arange(s), (v * p + k) * s + np.arange(s))),
                        shape=(s, (len(self.vertices)) * p * s))
                    d_k = sparse.csr_matrix(dF[:, k, :].T)
                    for sign in (1.0, -1.0):
                        blocks_A.append(sparse.hstack([sign * d_k, X_k]))
                        blocks_b.append(-sign * F0[k])
                        cones.append(("psd", n))
        # gain bound G(z) ⪰ 0: s = svec(G(z)) = b - A z with A = -svec(dG), b = svec(G0)
        G0 = self.gain_matrix(np.zeros((m, n)))
        dG = np.zeros((mn + 1,) + G0.shape)
        unit = np.zeros(mn)
        for q in range(mn):
            unit[:] = 0.0
            unit[q] = 1.0
            dG[q] = self.gain_matrix(unit) - G0
        head = sparse.csr_matrix(-svec(dG).T)
        blocks_A.append(sparse.hstack([head, sparse.csr_matrix(
            (head.shape[0], len(self.vertices) * p * s))]))
        blocks_b.append(svec(G0))
        cones.append(("psd", n + m))
        G_lin, h_lin = self.linear_constraints()
        if h_lin.size:
            blocks_A.append(sparse.csr_matrix(G_lin))
            blocks_b.append(h_lin)
            cones.append(("nonneg", h_lin.size))
        A = sparse.vstack(blocks_A, format="csc")
        return A, np.concatenate(blocks_b), cones

    def _row_block(self, head, X_part, X_columns):
        """Rows ``[head, 0 ... X_part ... 0]`` with ``X_part`` in the columns ``X_columns``."""
        n_X = len(self.vertices) * self.n_entries * self._svec_size
        if X_part is None:
            return sparse.hstack([head, sparse.csr_matrix((head.shape[0], n_X))])
        offset = X_columns.start - (self.m * self.n + 1)
        left = sparse.csr_matrix((head.shape[0], offset))
        right = sparse.csr_matrix((head.shape[0], n_X - offset - X_part.shape[1]))
        return sparse.hstack([head, left, X_part, right])

    def affine_form(self):
        """Coefficients ``F_j(z) = F0_j + Σ_k z_k F_{j,k}`` and ``G(z) = G0 + Σ_k z_k G_k`` in
        the layout of :meth:`PolicyLMI.affine_form`, unbalanced and dense: meant for small
        problems and tests (the Clarabel backend reads the sparse :meth:`conic_form`)."""
        nz = self.n_variables
        zero = np.zeros(nz)
        F0 = self._matrices_at(zero)
        F_coefficients = np.empty((len(F0), nz, self.n, self.n))
        for k in range(nz):
            unit = np.zeros(nz)
            unit[k] = 1.0
            F_coefficients[:, k] = self._matrices_at(unit) - F0
        G0 = self.gain_matrix(np.zeros((self.m, self.n)))
        G_coefficients = np.zeros((nz,) + G0.shape)
        for k in range(self.m * self.n):
            unit = np.zeros(self.m * self.n)
            unit[k] = 1.0
            G_coefficients[k] = self.gain_matrix(unit) - G0
        return list(F0), list(F_coefficients), G0, G_coefficients

    def _matrices_at(self, z) -> np.ndarray:
        """The LMIs at ``z`` with the multipliers read from ``z`` as they are."""
        K, alpha, pairs = self.unpack_all(z)
        return self.stability_stack(K, alpha, pairs[1:])


@dataclass(frozen=True)
class EntrywiseLMI(_BoxLMI):
    r"""Per-entry multipliers for the robust decrease condition over the box (entrywise mode).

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
    gain_bound : float
        Bound on ``||K_{i+1}||_2``; ``zeta = gain_bound**2``.
    saturating : ndarray of bool, shape (m,), optional
        Inputs that can saturate (sector condition); default none.
    constraints : GainConstraints, optional
        Linear constraints on ``K_{i+1}``.

    Notes
    -----
    The decrease condition of vertex mode, ``F_Θ(P) = -Q - K_i^T R K_i + P W_Θ + W_Θ^T P +
    alpha P ⪯ 0`` with ``W_Θ = B (K_i - Θ K)`` (Lemma 1), reads ``F_Θ(P_hat) + dP V_Θ + V_Θ^T
    dP`` with ``V_Θ = W_Θ + (alpha / 2) I``. With ``v_j^T`` the rows of ``V_Θ``,

    .. math::
        dP V + V^T dP = \sum_{i, j} \delta_{ij} D_{ij} (e_i v_j^T + v_j e_i^T), \qquad
        |\delta_{ij}| \le 1 ,

    one term per ordered pair with ``D_ij > 0`` (``δ_ij = δ_ji``). Each is bounded by its own
    Young inequality, ``δ (e_i v_j^T + v_j e_i^T) ⪯ λ_{ij} e_i e_i^T + v_j v_j^T / λ_{ij}``
    (from ``(√λ e_i ∓ v_j / √λ)(.)^T ⪰ 0``). Summed, the terms of row ``i`` and of column ``j``
    collect:

    .. math::
        dP V + V^T dP \preceq \operatorname{diag}(a) + V^T \operatorname{diag}(b) V, \quad
        a_i = \sum_j D_{ij} \lambda_{ij}, \quad b_j = \sum_i D_{ij} / \lambda_{ij} .

    With ``c_j <= 1 / b_j`` and a Schur complement, the LMI of order ``n + |J|`` (``J`` the
    columns of ``D`` with an uncertain entry) is

    .. math::
        \begin{bmatrix} F_Θ(\hat P) + \operatorname{diag}(a) & V_J^T \\ V_J &
        -\operatorname{diag}(c) \end{bmatrix} \preceq 0 ,

    and ``c_j <= 1 / b_j`` (the hypograph of a weighted harmonic mean, convex) is
    ``Σ_i D_ij τ_ij <= c_j`` with ``τ_ij λ_ij >= c_j^2``, one rotated second-order cone per term
    (``σ_ij = D_ij τ_ij`` in the derivation check). The problem is jointly convex in
    ``(K, alpha, λ, τ, c)``; each sector vertex has its own multipliers. The decision vector is
    ``z = (vec K, alpha, [λ, τ, c] per vertex)``.

    The relaxation contains Theorem 1's: with ``λ_{ij} = λ u_j / u_i``, ``u`` the Perron vector
    of ``D``, ``a = λ β 1`` and ``b = (β / λ) 1``, the isotropic Young bound of the norm ball
    ``||dP||_2 <= β``, here applied once to the whole ``V_Θ`` instead of separately to ``B K_i``,
    ``B K`` and ``alpha I``. It is contained in the matrix cube (:class:`MatrixCubeLMI`): the
    terms of entry ``k`` form a feasible ``X_k``. Its LMI has order ``n + |J|`` instead of the
    cube's ``1 + 2 n(n+1)/2`` LMIs of order ``n``. The symbolic checks are
    ``entrywise_splits_the_box``, ``entrywise_young_bound``,
    ``entrywise_collects_rows_and_columns`` and ``entrywise_harmonic_cone`` in
    :mod:`robustlmi.derivations` (errata E22).

    :meth:`stability_matrices` returns the proved form ``F_Θ(P_hat) + diag(a) + V^T diag(b) V``
    with ``a``, ``b`` computed from ``λ`` (no Schur complement, no ``τ`` or ``c``), one per
    sector vertex.

    References
    ----------
    A. Ben-Tal and A. Nemirovski, "On tractable approximations of uncertain linear matrix
    inequalities affected by interval uncertainty", *SIAM J. Optim.* 12(3), 2002, 811-833;
    S. Boyd, L. El Ghaoui, E. Feron, V. Balakrishnan, *Linear Matrix Inequalities in System and
    Control Theory*, SIAM 1994, Sections 2.6.3 and 5.1; Ngo & Godtliebsen, Lemma 1, Theorem 1.
    """

    relaxation: str = field(default="multipliers", init=False)
    pairs: tuple = field(init=False, repr=False)
    radii: np.ndarray = field(init=False, repr=False)
    columns: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        rows, cols = np.nonzero(self.D > 0)  # ordered pairs (i, j), both orders off-diagonal
        object.__setattr__(self, "pairs", (rows, cols))
        object.__setattr__(self, "radii", self.D[rows, cols].astype(float))
        object.__setattr__(self, "columns", np.unique(cols))

    @property
    def n_pairs(self) -> int:
        """Number of ordered pairs ``(i, j)`` with ``D_ij > 0``."""
        return int(self.radii.size)

    @property
    def n_vertices(self) -> int:
        """Number of stability LMIs: one per sector vertex."""
        return len(self.vertices)

    @property
    def _block(self) -> int:
        """Multipliers per sector vertex: ``λ``, ``τ`` (one per pair) and ``c`` (per column)."""
        return 2 * self.n_pairs + self.columns.size

    @property
    def n_variables(self) -> int:
        """Length of ``z = (vec K, alpha, [λ, τ, c] per sector vertex)``."""
        return self.m * self.n + 1 + len(self.vertices) * self._block

    def variable_scale(self) -> np.ndarray:
        """Typical magnitudes of ``z``: ``gain_bound / sqrt(m)`` for ``K``, 1 for ``alpha``,
        and for the multipliers their size at the balanced optimum of order one (congruence
        ``s``, :meth:`congruence`): ``λ_ij ~ s_j / s_i``, ``c_j ~ s_j^2 / Σ_i s_i s_j D_ij``
        and ``τ_ij ~ c_j^2 / λ_ij``."""
        gain_scale = max(float(self.gain_bound), np.finfo(float).tiny)
        lam, c = self._multiplier_scales()
        block = np.concatenate([lam, c[self.pairs[1]] ** 2 / lam, c[self.columns]])
        return np.concatenate([np.full(self.m * self.n, gain_scale / np.sqrt(self.m)), [1.0],
                               np.tile(block, len(self.vertices))])

    def _multiplier_scales(self) -> tuple[np.ndarray, np.ndarray]:
        """``λ_ij ~ s_j / s_i`` per pair and ``c_j ~ s_j^2 / Σ_i s_i s_j D_ij`` per column."""
        s = self.congruence()
        rows, cols = self.pairs
        column_radius = np.bincount(cols, weights=s[rows] * s[cols] * self.radii,
                                    minlength=self.n)
        return s[cols] / s[rows], s ** 2 / np.maximum(column_radius, np.finfo(float).tiny)

    def _split(self, block) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        p = self.n_pairs
        return block[:p], block[p: 2 * p], block[2 * p:]

    def pack(self, K, alpha, gamma1=0.0, gamma2=0.0, extra=()) -> np.ndarray:
        """The decision vector for ``K``, ``alpha`` and one array ``λ`` (shape
        ``(n_pairs,)``) per sector vertex in ``extra``; ``c_j = 1 / b_j`` and ``τ_ij =
        c_j^2 / λ_ij`` are the tightest values for ``λ``. ``gamma1`` and ``gamma2`` exist
        for the common interface and are ignored."""
        K = np.asarray(K, dtype=float).reshape(self.m, self.n)
        parts = [K.ravel(), [float(alpha)]]
        for lam in self._check_extra(extra):
            b = self._ab(lam)[1]
            c = 1.0 / b[self.columns]
            c_of_pair = np.zeros(self.n)
            c_of_pair[self.columns] = c
            tau = c_of_pair[self.pairs[1]] ** 2 / lam
            parts += [lam, tau, c]
        return np.concatenate(parts)

    def _check_extra(self, extra) -> list[np.ndarray]:
        if len(extra) != len(self.vertices):
            raise InvalidInputError(
                f"entrywise mode needs one multiplier array per sector vertex "
                f"({len(self.vertices)}), got {len(extra)}"
            )
        return [np.asarray(lam, dtype=float).reshape(self.n_pairs) for lam in _values(extra)]

    def unpack_all(self, z) -> tuple[np.ndarray, float, list]:
        """``(K, alpha, [(nan, nan), λ_Θ0, λ_Θ1, ...])``: no scalar multipliers, then the
        per-pair multipliers ``λ`` of each sector vertex (the ``extra`` of :meth:`pack`), as
        :class:`Multipliers` with the backend's ``alpha``."""
        z = np.asarray(z, dtype=float)
        mn, size = self.m * self.n, self._block
        K = z[:mn].reshape(self.m, self.n)
        extra = [Multipliers(self._split(z[mn + 1 + v * size: mn + 1 + (v + 1) * size])[0].copy(),
                             float(z[mn])) for v in range(len(self.vertices))]
        return K, float(z[mn]), [(float("nan"), float("nan"))] + extra

    def unpack(self, z) -> tuple[np.ndarray, float, float, float]:
        """``(K, alpha, nan, nan)``."""
        K, alpha, _ = self.unpack_all(z)
        return K, alpha, float("nan"), float("nan")

    def _ab(self, lam) -> tuple[np.ndarray, np.ndarray]:
        """``a_i = Σ_j D_ij λ_ij`` and ``b_j = Σ_i D_ij / λ_ij`` (``inf`` where a ``λ`` is not
        positive)."""
        rows, cols = self.pairs
        with np.errstate(divide="ignore"):
            inverse = np.where(lam > 0, self.radii / np.where(lam > 0, lam, 1.0), np.inf)
        a = np.bincount(rows, weights=self.radii * lam, minlength=self.n)
        b = np.bincount(cols, weights=inverse, minlength=self.n)
        return a, b

    def _V(self, K, alpha, theta) -> np.ndarray:
        """``V_Θ = B (K_i - Θ K) + (alpha / 2) I``."""
        return (self.B @ (self.K_current - theta[:, None] * K)
                + 0.5 * float(alpha) * np.eye(self.n))

    def stability_stack(self, K, alpha, extra) -> np.ndarray:
        """``F_Θ(P_hat) + diag(a) + V_Θ^T diag(b) V_Θ`` for every sector vertex (``⪯ 0`` is the
        certificate), at ``(K, alpha)`` and the per-pair multipliers ``extra``."""
        K = np.asarray(K, dtype=float).reshape(self.m, self.n)
        blocks = []
        for theta, lam in zip(self.vertices, self._check_extra(extra), strict=True):
            a, b = self._ab(lam)
            if not np.all(np.isfinite(b)):
                blocks.append(np.full((self.n, self.n), np.inf))
                continue
            V = self._V(K, alpha, theta)
            blocks.append(self.nominal(K, alpha, theta) + np.diag(a) + V.T @ (b[:, None] * V))
        return np.array(blocks)

    def stability_matrices(self, z) -> list[np.ndarray]:
        """The matrices of :meth:`stability_stack` at ``z``."""
        K, alpha, pairs = self.unpack_all(z)
        return list(self.stability_stack(K, alpha, pairs[1:]))

    def exact_decay_rate(self, K, gamma1=0.0, gamma2=0.0, extra=()) -> float:
        """The largest ``alpha`` with every ``F_Θ(P_hat) + diag(a) + V_Θ^T diag(b) V_Θ ⪯ 0`` at
        the gain ``K`` and the multipliers ``extra`` (``-inf`` if none).

        The largest eigenvalue is convex in ``alpha`` (``V_Θ`` is affine in it and ``b >= 0``),
        so the certified rates form an interval; its upper end is found by bisection to 1e-12
        relative, below the rate of ``F_Θ(P_hat)`` alone (the bound is ``⪰ 0``). The scalar
        multiplier arguments are ignored.
        """
        K = np.asarray(K, dtype=float).reshape(self.m, self.n)
        hint, extra = _hint(extra), self._check_extra(extra)
        return _largest_certified_rate(
            self, K, lambda alpha: float(max(np.linalg.eigvalsh(F)[-1] for F in
                                             self.stability_stack(K, alpha, extra))), hint)

    def lift(self, K, alpha_hint: float) -> np.ndarray:
        """Per-entry multipliers for the gain ``K`` from the norm-ball bound of Theorem 1.

        With ``u`` the Perron vector of ``D`` and ``λ_ij = λ u_j / u_i``, the bound is ``λ β I
        + (β / λ) V_Θ^T V_Θ`` (see the class notes), the isotropic Young bound of Theorem 1
        applied to the whole ``V_Θ``. ``λ`` of each sector vertex is the one that maximises the
        certified rate (it is concave in ``λ``: the set of ``(alpha, λ)`` with the LMI is
        convex), by a grid of decades from ``1e-8 ||V_Θ||_2`` to ``100 ||V_Θ||_2`` and golden
        section between the best point's neighbours. This
        gives a certificate of this relaxation to any gain Theorem 1 certifies, and is what
        :func:`robustlmi.robust_policy_update` returns when the SDP fails.

        Parameters
        ----------
        K : ndarray, shape (m, n)
            The gain, e.g. general mode's.
        alpha_hint : float
            A rate near which the certified rates are sought (general mode's).

        Returns
        -------
        ndarray
            The decision vector (:meth:`pack`).
        """
        K = np.asarray(K, dtype=float).reshape(self.m, self.n)
        rows, cols = self.pairs
        values, vectors = np.linalg.eigh(self.D)
        u = np.abs(vectors[:, -1])
        u = np.maximum(u, 1e-12 * max(float(u.max()), np.finfo(float).tiny))
        shape = u[cols] / u[rows]
        scales = []
        for theta in self.vertices:
            norm = float(np.linalg.norm(self._V(K, alpha_hint, theta), 2))
            scales.append(norm if norm > 0 else 1.0)

        def rate(logs) -> float:
            extra = [Multipliers(np.exp(x) * shape, alpha_hint) for x in logs]
            return self.exact_decay_rate(K, extra=extra)

        logs = [np.log(scale) for scale in scales]
        for v in range(len(self.vertices)):  # one vertex at a time, the others fixed

            def at(x, v=v):
                trial = list(logs)
                trial[v] = x
                value = rate(trial)
                return value if np.isfinite(value) else -1e300

            # a coarse grid of decades first (the certified rates can be -inf on both sides of
            # a narrow window), then golden section between the best point's neighbours
            grid = logs[v] + np.log(10.0) * np.arange(-8.0, 3.0)
            values = [at(x) for x in grid]
            best = int(np.argmax(values))
            a, b = grid[max(best - 1, 0)], grid[min(best + 1, grid.size - 1)]
            logs[v] = _golden_section(lambda x, at=at: -at(x), a, b, 30)[0]
        extra = [Multipliers(np.exp(x) * shape, alpha_hint) for x in logs]
        return self.pack(K, self.exact_decay_rate(K, extra=extra), extra=extra)

    def conic_form(self):
        """The problem in Clarabel's form, assembled sparse: ``A z + s = b``, ``s`` in the
        cones.

        Per sector vertex: the PSD cone of the LMI of order ``n + |J|``, after the congruence
        ``diag(s, 1)`` (``s_i = 1 / sqrt(P_hat_ii)``, see :meth:`congruence`); the linear rows
        ``c_j - Σ_i D_ij τ_ij >= 0``; and for every pair the rotated cone ``τ λ >= c^2`` as the
        second-order cone ``(τ + λ, 2 c, τ - λ)``. Then the gain bound and the
        linear gain constraints. The multipliers keep their units; :meth:`variable_scale`
        balances them.

        Returns
        -------
        A : scipy.sparse.csc_matrix, shape (rows, n_variables)
        b : ndarray, shape (rows,)
        cones : list of tuple
            ``("psd", order)``, ``("nonneg", size)`` or ``("soc", 3)``, in row order.
        """
        n, m, p = self.n, self.m, self.n_pairs
        mn, J = m * n, self.columns
        order = n + J.size
        rows_idx, cols_idx, scale = svec_indices(order)
        s = self.congruence()
        lam_scale, c_scale = self._multiplier_scales()
        # the bordered block -diag(c) is balanced by 1/sqrt(c_scale), so that a tiny box (c
        # large) does not put entries of very different sizes into one cone
        balance = np.concatenate([s, 1.0 / np.sqrt(c_scale[J])])
        S = np.outer(balance, balance)
        pair_rows, pair_cols = self.pairs
        J_position = np.full(n, -1)
        J_position[J] = np.arange(J.size)
        blocks, offsets, cones = [], [], []
        n_multipliers = len(self.vertices) * self._block

        def lmi_of(K, alpha, theta, a, c):  # the (unbalanced) bordered LMI at a point
            L = np.zeros((order, order))
            L[:n, :n] = self.nominal(K, alpha, theta) + np.diag(a)
            V = self._V(K, alpha, theta)[J]
            L[n:, :n] = V
            L[:n, n:] = V.T
            L[n:, n:] = -np.diag(c)
            return L

        def sv(L):
            return (L * S)[..., rows_idx, cols_idx] * scale

        zero_a, zero_c = np.zeros(n), np.zeros(J.size)
        for v, theta in enumerate(self.vertices):
            base = 1 + v * self._block  # position of this vertex's λ after vec K and alpha
            L0 = lmi_of(np.zeros((m, n)), 0.0, theta, zero_a, zero_c)
            columns = np.zeros((order * (order + 1) // 2, mn + 1 + n_multipliers))
            for q in range(mn):
                unit = np.zeros(mn)
                unit[q] = 1.0
                columns[:, q] = sv(lmi_of(unit.reshape(m, n), 0.0, theta, zero_a, zero_c) - L0)
            columns[:, mn] = sv(lmi_of(np.zeros((m, n)), 1.0, theta, zero_a, zero_c) - L0)
            # λ enters through a_i = Σ_j D_ij λ_ij (balanced: a_i s_i^2 on the diagonal)
            diagonal = np.flatnonzero(rows_idx == cols_idx)
            columns[diagonal[pair_rows], mn + base + np.arange(p)] = self.radii * s[pair_rows] ** 2
            for position in range(J.size):
                columns[diagonal[n + position], mn + base + 2 * p + position] = (
                    -balance[n + position] ** 2)
            # F ⪯ 0:  s = svec(-F(z)) = b - A z  with A = svec(dF), b = -svec(F0)
            blocks.append(sparse.csr_matrix(columns))
            offsets.append(-sv(L0))
            cones.append(("psd", order))
            # c_j - Σ_i D_ij τ_ij >= 0, divided by c_scale_j:  s = b - A z, A = [Σ D τ - c], b = 0
            width = mn + 1 + n_multipliers
            t = np.arange(p)
            rows = np.concatenate([J_position[pair_cols], np.arange(J.size)])
            cols = np.concatenate([mn + base + p + t, mn + base + 2 * p + np.arange(J.size)])
            values = np.concatenate([self.radii / c_scale[pair_cols], -1.0 / c_scale[J]])
            blocks.append(sparse.csr_matrix((values, (rows, cols)), shape=(J.size, width)))
            offsets.append(np.zeros(J.size))
            cones.append(("nonneg", J.size))
            # ω (κ τ + λ / κ, 2 c, κ τ - λ / κ) in the second-order cone (τ λ >= c^2 for any
            # κ, ω > 0), with κ = λ_scale / c_scale and ω = 1 / c_scale so that the three entries
            # are of order one at the scales of variable_scale:  s = -A z (b = 0)
            lam_col, tau_col = mn + base + t, mn + base + p + t
            c_col = mn + base + 2 * p + J_position[pair_cols]
            c_t = c_scale[pair_cols]
            tau_coefficient, lam_coefficient = -lam_scale / c_t ** 2, 1.0 / lam_scale
            rows = np.concatenate([3 * t, 3 * t, 3 * t + 1, 3 * t + 2, 3 * t + 2])
            cols = np.concatenate([tau_col, lam_col, c_col, tau_col, lam_col])
            values = np.concatenate([tau_coefficient, -lam_coefficient, -2.0 / c_t,
                                     tau_coefficient, lam_coefficient])
            blocks.append(sparse.csr_matrix((values, (rows, cols)), shape=(3 * p, width)))
            offsets.append(np.zeros(3 * p))
            cones += [("soc", 3)] * p
        G0 = self.gain_matrix(np.zeros((m, n)))
        dG = np.zeros((mn + 1 + n_multipliers,) + G0.shape)
        for q in range(mn):
            unit = np.zeros(mn)
            unit[q] = 1.0
            dG[q] = self.gain_matrix(unit) - G0
        blocks.append(sparse.csr_matrix(-svec(dG).T))
        offsets.append(svec(G0))
        cones.append(("psd", n + m))
        G_lin, h_lin = self.linear_constraints()
        if h_lin.size:
            blocks.append(sparse.csr_matrix(G_lin))
            offsets.append(h_lin)
            cones.append(("nonneg", h_lin.size))
        return sparse.vstack(blocks, format="csc"), np.concatenate(offsets), cones

    def affine_form(self):
        """Not available: the LMI of order ``n + |J|`` comes with second-order cones; the
        Clarabel backend reads :meth:`conic_form`.

        Raises
        ------
        NotImplementedError
            Always.
        """
        raise NotImplementedError("entrywise mode has second-order cones; use conic_form()")


def _values(extra) -> list:
    """The multiplier arrays of ``extra`` (:class:`Multipliers` or plain arrays)."""
    return [item.value if isinstance(item, Multipliers) else item for item in extra]


def _hint(extra) -> float | None:
    """The backend's ``alpha`` carried by :class:`Multipliers` in ``extra`` (None if none)."""
    hints = [item.alpha for item in extra if isinstance(item, Multipliers)]
    return float(min(hints)) if hints and np.all(np.isfinite(hints)) else None


def _largest_certified_rate(lmi, K, worst, hint=None) -> float:
    """The upper end of the interval ``{alpha : worst(alpha) <= 0}`` of a convex ``worst``,
    by bisection to 1e-12 relative (``-inf`` if the interval is empty).

    The interval lies below the rate of ``F_Θ(P_hat)`` alone (the relaxations' bounds are
    ``⪰ 0``). A certified rate is sought first at ``hint`` (the backend's ``alpha``) and just
    below it, since the interval can be narrow (``V`` grows with ``alpha``), then by a golden
    section search for the minimum of ``worst``.
    """
    try:
        L_inv = np.linalg.inv(np.linalg.cholesky(lmi.P_hat))
    except np.linalg.LinAlgError:
        return -np.inf
    # the smallest generalised eigenvalue of (-F_Θ(P_hat; K, 0), P_hat)
    ceiling = min(float(np.linalg.eigvalsh(L_inv @ -lmi.nominal(K, 0.0, theta) @ L_inv.T)[0])
                  for theta in lmi.vertices)
    if not np.isfinite(ceiling):
        return -np.inf
    high = ceiling + 1e-12 * max(1.0, abs(ceiling))
    if worst(high) <= 0:
        return high
    low = _certified_point(worst, ceiling, hint)
    if low is None:
        return -np.inf
    while high - low > 1e-12 * max(1.0, abs(low)):
        middle = 0.5 * (low + high)
        if worst(middle) <= 0:
            low = middle
        else:
            high = middle
    return float(low)


def _certified_point(worst, ceiling: float, hint: float | None) -> float | None:
    """A rate with ``worst <= 0``: ``hint`` and points below it at relative distances 1e-10,
    4e-10, ..., then the minimiser of the convex ``worst`` on ``[ceiling - 10 (|ceiling| + 1),
    ceiling]`` by :func:`_golden_section` (None if none is found)."""
    if hint is not None and hint <= ceiling:
        scale = max(1.0, abs(hint))
        for k in range(-1, 16):
            alpha = hint - (0.0 if k < 0 else 1e-10 * 4.0 ** k * scale)
            if worst(alpha) <= 0:
                return alpha
    a, b = ceiling - 10.0 * (abs(ceiling) + 1.0), ceiling
    alpha, value = _golden_section(worst, a, b, 120, stop=lambda value: value <= 0,
                                   width=1e-13 * max(1.0, abs(b)))
    return alpha if value <= 0 else None


def _golden_section(f, a: float, b: float, iterations: int, *, stop=None,
                    width: float = 0.0) -> tuple[float, float]:
    """Golden-section search for the minimum of a unimodal ``f`` on ``[a, b]``: ``(x, f(x))``
    of the better of the two inner points after ``iterations`` steps, or as soon as
    ``stop(f(x))`` holds or the bracket is at most ``width`` wide."""
    ratio = 0.5 * (np.sqrt(5.0) - 1.0)
    c, d = b - ratio * (b - a), a + ratio * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(iterations):
        if (stop is not None and stop(min(fc, fd))) or b - a <= width:
            break
        if fc <= fd:
            b, d, fd = d, c, fc
            c = b - ratio * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + ratio * (b - a)
            fd = f(d)
    return (c, fc) if fc <= fd else (d, fd)
