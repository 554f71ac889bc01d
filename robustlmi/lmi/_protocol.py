"""The interface between a policy-update problem and the code that solves and verifies it.

:class:`UpdateLMI` is what :func:`robustlmi.solvers.solve_lmi`, the Clarabel backend and the
verification in :func:`robustlmi.robust_policy_update` read; :class:`~robustlmi.lmi.PolicyLMI`
(Theorems 1 and 2) and :class:`~robustlmi.lmi.VertexLMI` (vertex mode) implement it.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["UpdateLMI", "POLICY_LMI_DATA"]

#: What the PICOS and structured backends read beyond :class:`UpdateLMI`. Only
#: :class:`~robustlmi.lmi.PolicyLMI` has these, so those backends are typed against it and
#: vertex mode is solved by Clarabel alone.
POLICY_LMI_DATA = ("M0", "H", "C", "CCt", "G_i", "H_factor_inverse")


@runtime_checkable
class UpdateLMI(Protocol):
    r"""The protocol the LMI backends and the verification rely on.

    A policy update searches ``z = (vec K, alpha, multipliers...)`` (``vec`` row by row) for
    the largest ``alpha`` subject to stability LMIs ``F_j(z) ⪯ 0``, affine in ``z``, and the
    gain bound ``G(z) = [[zeta I, K^T], [K, I]] ⪰ 0`` (errata E6). An implementation is
    immutable once built.

    Attributes
    ----------
    B : ndarray, shape (n, m)
        Input matrix.
    K_current : ndarray, shape (m, n)
        The gain ``K_i`` whose value kernel was estimated.
    P_hat : ndarray, shape (n, n)
        Centre of the box on ``P``.
    mode : str
        ``"general"``, ``"frequent"``, ``"vertex"`` or ``"entrywise"``.
    gain_bound : float
        Bound on ``||K_{i+1}||_2``.
    constraints : GainConstraints or None
        Linear constraints on ``K_{i+1}``.
    beta : float
        ``||D||_2``, the worst-case norm of ``dP`` over the box.
    sign_pattern : ndarray or None
        Frequent mode: the orthant of ``x``; ``None`` otherwise.
    vertices : tuple of ndarray
        The sector vertices ``θ`` (:func:`~robustlmi.lmi.saturation_vertices`), nominal first.
    uses_gamma1 : bool
        Whether each vertex carries the multiplier ``gamma1`` (Theorem 1's third block).
    variable_names : tuple of str
        Names of the entries of ``z`` after the ``m n`` entries of ``K``; ``"alpha"`` is one.
    n, m : int
        Numbers of states and inputs.
    zeta : float
        ``gain_bound**2``.
    n_vertices : int
        Number of stability LMIs ``F_j``.
    n_variables : int
        Length of ``z``.

    Notes
    -----
    Methods:

    * ``variable_scale() -> ndarray``: typical magnitudes of ``z``; the backends solve in
      ``z / scale``.
    * ``pack(K, alpha, gamma1, gamma2, extra=()) -> ndarray`` and
      ``unpack_all(z) -> (K, alpha, [(gamma1, gamma2) per vertex])``, ``unpack(z) ->
      (K, alpha, gamma1, gamma2)``: the layout of ``z`` (``nan`` multipliers where a problem
      has none).
    * ``affine_form() -> (F0, F_coefficients, G0, G_coefficients)``: ``F_j(z) = F0[j] +
      sum_k z_k F_coefficients[j][k]`` and ``G(z) = G0 + sum_k z_k G_coefficients[k]``.
    * ``linear_constraints() -> (G_lin, h)``: the gain constraints as ``G_lin z <= h``.
    * ``gain_matrix(K) -> ndarray``: ``G`` at the gain ``K``.
    * ``stability_matrices(z) -> list of ndarray``: every ``F_j(z)``, assembled for the
      verification by the same routine the affine form comes from.
    * ``exact_decay_rate(K, gamma1, gamma2, extra=()) -> float``: the largest ``alpha`` with
      every ``F_j ⪯ 0`` at fixed ``K`` and multipliers (a generalised eigenvalue, so the
      certificate does not trust the backend's ``alpha``; errata E9).

    The PICOS and structured backends also read the data of Theorems 1 and 2 named in
    :data:`POLICY_LMI_DATA`; they take a :class:`~robustlmi.lmi.PolicyLMI`. A problem may
    also offer ``conic_form() -> (A, b, cones)``, its cones assembled sparse
    (:class:`~robustlmi.lmi.EntrywiseLMI`, with second-order cones, and
    :class:`~robustlmi.lmi.MatrixCubeLMI`); the Clarabel backend then reads that instead of
    the dense ``affine_form``.
    """

    B: np.ndarray
    K_current: np.ndarray
    P_hat: np.ndarray
    mode: str
    gain_bound: float
    constraints: object
    beta: float
    sign_pattern: np.ndarray | None
    vertices: tuple
    uses_gamma1: bool
    variable_names: tuple

    @property
    def n(self) -> int: ...

    @property
    def m(self) -> int: ...

    @property
    def zeta(self) -> float: ...

    @property
    def n_vertices(self) -> int: ...

    @property
    def n_variables(self) -> int: ...

    def variable_scale(self) -> np.ndarray: ...

    def pack(self, K, alpha, gamma1, gamma2, extra=()) -> np.ndarray: ...

    def unpack(self, z) -> tuple[np.ndarray, float, float, float]: ...

    def unpack_all(self, z) -> tuple[np.ndarray, float, list[tuple[float, float]]]: ...

    def affine_form(self) -> tuple: ...

    def linear_constraints(self) -> tuple[np.ndarray, np.ndarray]: ...

    def gain_matrix(self, K) -> np.ndarray: ...

    def stability_matrices(self, z) -> list[np.ndarray]: ...

    def exact_decay_rate(self, K, gamma1, gamma2, extra=()) -> float: ...
