"""The exact robust LMI over the box, one LMI per vertex (private; vertex mode).

:class:`~robustlmi.lmi.VertexLMI` imposes the Lyapunov decrease at every vertex of the box
``P_hat ± D`` (:func:`robustlmi.intervals.box_vertices`) and every sector vertex, with no
Young bound and no multiplier.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..intervals import box_vertices, worst_case_norm
from ._gain import GainConstraints, _GainBoundLMI, saturation_vertices

__all__ = ["VertexLMI"]


def kernel_congruence(P_hat) -> np.ndarray:
    """``s_i = 1 / sqrt(P_hat_ii)``, the diagonal congruence that balances an LMI in the
    kernel's units (ones if a diagonal entry is not positive or finite)."""
    diagonal = np.diag(P_hat)
    if np.all(diagonal > 0) and np.all(np.isfinite(diagonal)):
        return 1.0 / np.sqrt(diagonal)
    return np.ones(diagonal.size)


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
        return kernel_congruence(self.P_hat)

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
