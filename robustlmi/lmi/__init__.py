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

The package is split by role; the names are public here, the modules behind them private:

* ``_protocol``: :class:`UpdateLMI`, the interface the backends of :mod:`robustlmi.solvers`
  and the verification in :func:`robustlmi.robust_policy_update` rely on;
* ``_gain``: :class:`GainConstraints`, :func:`saturation_vertices` and the gain-bound LMI
  shared by both problem classes;
* ``_policy``: :class:`PolicyLMI`, Theorems 1 and 2, its bounds from :mod:`robustlmi.bounds`;
* ``_vertex``: :class:`VertexLMI`, the exact robust counterpart over the box;
* :func:`svec` and :func:`svec_indices`, Clarabel's vectorisation (errata E19), are kept here
  for backwards compatibility; every vectorisation lives in ``robustlmi._vectorize``.
"""

from __future__ import annotations

from .._vectorize import svec, svec_indices
from ..bounds import ALPHA_BOUNDS
from ..enums import Mode
from ._entrywise import EntrywiseLMI, MatrixCubeLMI
from ._gain import GainConstraints, saturation_vertices
from ._policy import PolicyLMI
from ._protocol import POLICY_LMI_DATA, UpdateLMI
from ._vertex import VertexLMI

__all__ = [
    "PolicyLMI",
    "VertexLMI",
    "EntrywiseLMI",
    "MatrixCubeLMI",
    "GainConstraints",
    "UpdateLMI",
    "ALPHA_BOUNDS",
    "MODES",
    "POLICY_LMI_DATA",
    "saturation_vertices",
    "svec",
    "svec_indices",
]

#: The modes of :func:`robustlmi.robust_policy_update` (:class:`robustlmi.enums.Mode`).
MODES = tuple(mode.value for mode in Mode)

# Document (and pickle) the public names as robustlmi.lmi.X, where users import them from,
# not under the private module that happens to hold their code.
for _obj in (PolicyLMI, VertexLMI, EntrywiseLMI, MatrixCubeLMI, GainConstraints, UpdateLMI,
             saturation_vertices, svec, svec_indices):
    _obj.__module__ = __name__
del _obj
