"""The LMIs of Theorems 1 and 2 (private; :class:`~robustlmi.lmi.PolicyLMI`).

The matrices of Lemmas 2 and 3 come from :func:`robustlmi.bounds.theorem1_bounds` and
:func:`robustlmi.bounds.theorem2_bounds`; this module assembles them into the stability LMI of
the mode, its affine form, its Schur complement and the exact decay rate.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._linalg import spectral_norm, triangular_inverse
from ..bounds import theorem1_bounds, theorem2_bounds
from ..exceptions import InvalidInputError
from ..intervals import sign_pattern, worst_case_norm
from ._gain import GainConstraints, _GainBoundLMI, saturation_vertices

__all__ = ["PolicyLMI"]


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
        b_norm = max(spectral_norm(self.B), tiny)
        gain_scale = max(self.gain_bound, tiny)
        spread = self.beta if self.mode == "general" else spectral_norm(self.C)
        gamma2 = b_norm * gain_scale / spread if spread > 0 else 1.0
        gamma2 = float(np.clip(gamma2, 1e-6, 1e6))
        bki = spectral_norm(self.B @ self.K_current)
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
        # the verification asks again for the rate of the point a backend computed it for (the
        # structured backend's bounded member): the last answer is kept, keyed on the exact
        # bits of every input it depends on (gamma1 enters general mode only)
        K_array = np.asarray(K, dtype=float)
        key = (K_array.tobytes(), K_array.shape,
               tuple((float(g1) if self.mode == "general" else None, float(g2))
                     for g1, g2 in pairs))
        last = self.__dict__.get("_last_exact_rate")
        if last is not None and last[0] == key:
            return last[1]
        rate = self._exact_decay_rate(K_array, pairs)
        object.__setattr__(self, "_last_exact_rate", (key, rate))
        return rate

    def _exact_decay_rate(self, K, pairs) -> float:
        gamma1, gamma2 = pairs[0]
        rates = []
        for vertex in range(self.n_vertices):
            g1, g2 = pairs[vertex] if vertex < len(pairs) else (gamma1, gamma2)
            S0 = self.schur_complement(K, g1, g2, vertex=vertex)
            if S0 is None:
                return -np.inf
            # smallest generalised eigenvalue of (-S0, H) via H = L L^T
            Y = self.H_factor_inverse @ (-S0) @ self.H_factor_inverse.T
            rates.append(float(np.linalg.eigvalsh(0.5 * (Y + Y.T))[0]))
        return min(rates)

    @property
    def H_factor_inverse(self) -> np.ndarray:
        """``L^{-1}`` for the Cholesky factor ``H = L L^T`` (cached; the structured backend
        works in these coordinates, so its answer and the verification share one factor)."""
        factor = self.__dict__.get("_H_cholesky_inverse")
        if factor is None:
            factor = triangular_inverse(np.linalg.cholesky(self.H), lower=True)
            object.__setattr__(self, "_H_cholesky_inverse", factor)
        return factor
