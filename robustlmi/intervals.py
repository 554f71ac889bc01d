"""Interval matrices, the ``maximize`` operator (Definition 1) and the exact worst-case norm.

The critic returns the value kernel as an elementwise interval ``P_hat ± D``. This module holds
the arithmetic the actor needs on such intervals:

* :class:`IntervalMatrix`, a matrix interval ``[lower, upper]``;
* :func:`maximize`, Definition 1 of the paper;
* :func:`linear_image_bounds` and :func:`symmetric_product_radius`, the exact elementwise
  bounds of a linear image of a symmetric interval matrix, used for
  ``H_i = maximize(dP B K_i + K_i^T B^T dP, x)`` (Theorem 2);
* :func:`worst_case_norm`, the exact ``beta = max ||dP||_2`` over ``|dP_ij| <= D_ij``
  (errata E7);
* :func:`box_min_eigenvalue`, the exact smallest eigenvalue over the box ``P_hat ± D``
  (Rohn's vertex theorem), the necessary and sufficient form of the check of errata E8.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ._validation import as_float_array, as_matrix
from ._vectorize import vech_indices
from .exceptions import InvalidInputError, ShapeError

__all__ = [
    "IntervalMatrix",
    "maximize",
    "sign_pattern",
    "linear_image_bounds",
    "symmetric_product_radius",
    "worst_case_norm",
    "box_min_eigenvalue",
    "box_vertices",
    "MAX_EXACT_BOX_STATES",
    "MAX_BOX_VERTEX_ENTRIES",
]

#: Largest ``n`` for which :func:`box_min_eigenvalue` enumerates the ``2^(n-1)`` vertices.
MAX_EXACT_BOX_STATES = 12

#: Largest number of uncertain upper-triangle entries of ``D`` whose ``2^k`` box vertices
#: :func:`box_vertices` enumerates (``k = 10`` is every entry of a 4-state kernel).
MAX_BOX_VERTEX_ENTRIES = 10


def _check_radius(D: np.ndarray, name: str = "D") -> None:
    if (D < 0).any():
        raise InvalidInputError(f"{name} must be elementwise non-negative (min {D.min():.3g})")


@dataclass(frozen=True)
class IntervalMatrix:
    """An elementwise interval matrix ``{M : lower <= M <= upper}``.

    Parameters
    ----------
    lower, upper : ndarray, shape (n, k)
        Elementwise bounds with ``lower <= upper``.

    Examples
    --------
    >>> import numpy as np
    >>> box = IntervalMatrix.from_center_radius(np.eye(2), 0.1 * np.ones((2, 2)))
    >>> bool(box.contains(np.eye(2) + 0.05))
    True
    """

    lower: np.ndarray
    upper: np.ndarray

    def __post_init__(self) -> None:
        lower = as_matrix("lower", self.lower)
        upper = as_matrix("upper", self.upper)
        if lower.shape != upper.shape:
            raise ShapeError(f"lower {lower.shape} and upper {upper.shape} must have one shape")
        if np.any(lower > upper):
            raise InvalidInputError("lower must be <= upper elementwise")
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)

    @classmethod
    def from_center_radius(cls, center, radius) -> IntervalMatrix:
        """The interval ``center ± radius`` (``radius`` elementwise non-negative)."""
        center = as_matrix("center", center)
        radius = as_matrix("radius", radius, center.shape)
        _check_radius(radius, "radius")
        return cls(center - radius, center + radius)

    @property
    def center(self) -> np.ndarray:
        """Midpoint ``(lower + upper) / 2``."""
        return 0.5 * (self.lower + self.upper)

    @property
    def radius(self) -> np.ndarray:
        """Half-width ``(upper - lower) / 2``."""
        return 0.5 * (self.upper - self.lower)

    def contains(self, M, *, atol: float = 0.0) -> bool:
        """Whether ``lower - atol <= M <= upper + atol`` holds elementwise."""
        M = as_matrix("M", M, self.lower.shape)
        return bool(np.all(M >= self.lower - atol) and np.all(M <= self.upper + atol))

    def maximize(self, x) -> np.ndarray:
        """Definition 1 applied to this interval, see :func:`maximize`."""
        return maximize(self.lower, self.upper, x)


def sign_pattern(x) -> np.ndarray:
    """The orthant of ``x`` as a vector of ``±1``, with ``sign(0) = +1``.

    Parameters
    ----------
    x : array_like, shape (n,)

    Returns
    -------
    ndarray of float, shape (n,)
        ``s_i = +1`` if ``x_i >= 0`` and ``-1`` otherwise. The closed orthant
        ``{z : s_i z_i >= 0}`` contains ``x``.

    Raises
    ------
    ShapeError
        If ``x`` is not one-dimensional.
    NonFiniteError
        If ``x`` holds NaN or infinity.
    InputTypeError
        If ``x`` is not numeric.

    Examples
    --------
    >>> import numpy as np
    >>> s = sign_pattern([2.0, -0.5, 0.0])
    >>> s.tolist()
    [1.0, -1.0, 1.0]
    >>> bool(np.all(s * np.array([2.0, -0.5, 0.0]) >= 0))  # x lies in the orthant of s
    True
    """
    x = as_float_array("x", x, ndim=1)
    return np.where(x >= 0, 1.0, -1.0)


def maximize(lower, upper, x) -> np.ndarray:
    r"""Definition 1: the matrix of interval end points that bounds ``z^T M z`` on an orthant.

    Parameters
    ----------
    lower, upper : array_like, shape (n, n)
        Elementwise bounds of the interval matrix.
    x : array_like, shape (n,)
        A state that fixes the sign pattern.

    Returns
    -------
    C : ndarray, shape (n, n)
        ``C_ij = upper_ij`` if ``x_i x_j >= 0`` and ``C_ij = lower_ij`` otherwise.

    Raises
    ------
    ShapeError
        If the shapes disagree.
    InvalidInputError
        If ``lower > upper`` anywhere, or an entry is not finite.

    See Also
    --------
    sign_pattern : the orthant of ``x``, with ``sign(0) = +1``.
    IntervalMatrix : the interval matrices it bounds.
    robustlmi.bounds.lemma3_bound : Lemma 3's bound, built on it.
    robustlmi.bounds.theorem2_bounds : the frequent-mode bounds of Theorem 2.

    Notes
    -----
    Lemma 3 of the paper: for every ``M`` with ``lower <= M <= upper``,

    .. math:: x^T M x \le x^T C x, \qquad C = \mathrm{maximize}(M, x),

    because each term ``M_ij x_i x_j`` is at most ``C_ij x_i x_j``. Definition 1 is applied
    literally at ``x``. To obtain a bound valid on the whole closed orthant of ``x`` pass
    ``sign_pattern(x)`` instead of ``x``: a zero component is then read as positive.

    References
    ----------
    Ngo & Godtliebsen, Definition 1 and Lemma 3.

    Examples
    --------
    >>> import numpy as np
    >>> C = maximize(-np.ones((2, 2)), np.ones((2, 2)), np.array([1.0, -2.0]))
    >>> C.tolist()
    [[1.0, -1.0], [-1.0, 1.0]]
    """
    box = IntervalMatrix(lower, upper)
    n = box.lower.shape[0]
    if box.lower.shape != (n, n):
        raise ShapeError(f"lower and upper must be square, got {box.lower.shape}")
    x = as_float_array("x", x, ndim=1)
    if x.shape != (n,):
        raise ShapeError(f"x must have shape ({n},), got {x.shape}")
    return _maximize(box.lower, box.upper, x)


def _maximize(lower: np.ndarray, upper: np.ndarray, x: np.ndarray) -> np.ndarray:
    """:func:`maximize` on validated arrays (the bounds of Theorem 2 call it with checked data)."""
    return np.where(np.outer(x, x) >= 0, upper, lower)


def linear_image_bounds(
    func: Callable[[np.ndarray], np.ndarray], center, radius
) -> tuple[np.ndarray, np.ndarray]:
    """Exact elementwise bounds of ``func(dP)`` over a symmetric interval matrix.

    Parameters
    ----------
    func : callable
        A linear map from symmetric ``(n, n)`` matrices to ``(p, q)`` matrices.
    center : array_like, shape (n, n)
        Symmetric centre of the interval.
    radius : array_like, shape (n, n)
        Symmetric, elementwise non-negative radius ``D``.

    Returns
    -------
    image_center, image_radius : ndarray, shape (p, q)
        Every ``func(M)`` with ``M`` symmetric and ``|M - center| <= radius`` satisfies
        ``|func(M) - image_center| <= image_radius``, and each bound is attained.

    Raises
    ------
    ShapeError
        If ``center`` is not a matrix or ``radius`` does not have its shape.
    InvalidInputError
        If ``radius`` has a negative entry.
    NonFiniteError
        If ``center`` or ``radius`` holds NaN or infinity.

    Notes
    -----
    Each entry of ``func(M)`` is linear in the ``n (n + 1) / 2`` independent entries of the
    symmetric ``M``, so its extreme values are the image of the centre plus or minus
    ``sum |coefficient| * radius``. The coefficients are found by applying ``func`` to the
    symmetric unit matrices, one per independent entry.

    Examples
    --------
    The trace of a symmetric matrix in ``I ± D`` lies in ``2 ± (D_11 + D_22)``:

    >>> import numpy as np
    >>> D = np.array([[0.1, 0.5], [0.5, 0.2]])
    >>> c, r = linear_image_bounds(lambda M: np.trace(M).reshape(1, 1), np.eye(2), D)
    >>> bool(np.isclose(c[0, 0], 2.0)), bool(np.isclose(r[0, 0], 0.3))
    (True, True)
    """
    center = as_matrix("center", center)
    n = center.shape[0]
    radius = as_matrix("radius", radius, (n, n))
    _check_radius(radius, "radius")
    image_center = np.asarray(func(center), dtype=float)
    image_radius = np.zeros_like(image_center)
    for i in range(n):
        for j in range(i, n):
            if radius[i, j] == 0:
                continue
            unit = np.zeros((n, n))
            unit[i, j] = unit[j, i] = 1.0
            image_radius += np.abs(np.asarray(func(unit), dtype=float)) * radius[i, j]
    return image_center, image_radius


def symmetric_product_radius(D, G) -> np.ndarray:
    r"""Exact elementwise radius of ``dP G + G^T dP`` over symmetric ``|dP| <= D``.

    Parameters
    ----------
    D : array_like, shape (n, n)
        Symmetric, non-negative radius of ``dP``.
    G : array_like, shape (n, n)
        Fixed matrix; in Theorem 2, ``G = B K_i``.

    Returns
    -------
    ndarray, shape (n, n)
        ``R`` with ``|(dP G + G^T dP)_ab| <= R_ab``, attained entry by entry.

    Notes
    -----
    Entry ``(a, b)`` is :math:`\sum_k dP_{ak} G_{kb} + \sum_k G_{ka} dP_{kb}`. The two sums
    share one independent variable, :math:`dP_{ab}`, with coefficients :math:`G_{bb}` and
    :math:`G_{aa}`, so

    .. math::
        R = D |G| + |G|^T D - (|G_{aa}| + |G_{bb}| - |G_{aa} + G_{bb}|) D_{ab}
        \quad (a \ne b).

    This is the closed form of :func:`linear_image_bounds` for this map, in ``O(n^3)``.

    Raises
    ------
    ShapeError
        If ``D`` is not square or ``G`` does not have its shape.
    InvalidInputError
        If ``D`` has a negative entry.
    NonFiniteError
        If ``D`` or ``G`` holds NaN or infinity.

    Examples
    --------
    >>> import numpy as np
    >>> D = np.array([[0.1, 0.05], [0.05, 0.2]]); G = np.array([[1.0, 2.0], [-1.0, 0.5]])
    >>> closed = symmetric_product_radius(D, G)
    >>> _, generic = linear_image_bounds(lambda M: M @ G + G.T @ M, np.zeros((2, 2)), D)
    >>> bool(np.allclose(closed, generic))
    True
    """
    D = as_matrix("D", D)
    n = D.shape[0]
    G = as_matrix("G", G, (n, n))
    _check_radius(D)
    return _symmetric_product_radius(D, G)


def _symmetric_product_radius(D: np.ndarray, G: np.ndarray) -> np.ndarray:
    """:func:`symmetric_product_radius` on validated arrays."""
    absG = np.abs(G)
    R = D @ absG + absG.T @ D
    g = np.diag(G)
    overlap = np.abs(g)[:, None] + np.abs(g)[None, :] - np.abs(g[:, None] + g[None, :])
    np.fill_diagonal(overlap, 0.0)
    return R - overlap * D


def worst_case_norm(D) -> float:
    r"""Exact ``beta = max ||dP||_2`` over symmetric ``dP`` with ``|dP_ij| <= D_ij``.

    Parameters
    ----------
    D : array_like, shape (n, n)
        Symmetric, elementwise non-negative radius.

    Returns
    -------
    float
        ``||D||_2``, the largest eigenvalue of ``D``.

    Raises
    ------
    InvalidInputError
        If ``D`` is not symmetric or has a negative entry.

    See Also
    --------
    box_min_eigenvalue : the exact smallest eigenvalue over the same box.
    box_vertices : the vertices of the box.
    robustlmi.bounds.theorem1_bounds : the Theorem 1 bounds that take ``beta``.

    Notes
    -----
    Errata E7. For unit ``z``,

    .. math:: |z^T dP z| \le |z|^T D |z| \le \|D\|_2,

    and ``dP = D`` attains the bound (Perron–Frobenius: the top eigenvalue of a non-negative
    symmetric matrix is its spectral norm). The paper's "mu analysis" estimate is therefore not
    needed.

    Examples
    --------
    >>> import numpy as np
    >>> round(worst_case_norm(np.array([[1.0, 1.0], [1.0, 1.0]])), 12)
    2.0
    """
    D = as_matrix("D", D)
    if D.shape[0] != D.shape[1]:
        raise ShapeError(f"D must be square, got {D.shape}")
    _check_radius(D)
    _check_symmetric_radius(D)
    return float(np.linalg.eigvalsh(0.5 * (D + D.T))[-1])


def _check_symmetric_radius(D: np.ndarray) -> None:
    """``numpy.allclose(D, D.T, rtol=1e-10, atol=0)`` on a finite ``D``, written out (the
    test is elementwise: ``|D - D^T| <= 1e-10 |D^T|``)."""
    if not (np.abs(D - D.T) <= 1e-10 * np.abs(D.T)).all():
        raise InvalidInputError("D must be symmetric")


def _as_box(P_hat, D) -> tuple[np.ndarray, np.ndarray]:
    """Validated, symmetrised centre and radius of a symmetric interval box."""
    P_hat = as_matrix("P_hat", P_hat)
    D = as_matrix("D", D, P_hat.shape)
    if P_hat.shape[0] != P_hat.shape[1]:
        raise ShapeError(f"P_hat must be square, got {P_hat.shape}")
    _check_radius(D)
    _check_symmetric_radius(D)
    return 0.5 * (P_hat + P_hat.T), 0.5 * (D + D.T)


def box_min_eigenvalue(P_hat, D, *, max_states: int = MAX_EXACT_BOX_STATES) -> float:
    r"""Exact ``min λ_min(P)`` over symmetric ``P`` with ``|P_ij - P_hat_ij| <= D_ij``.

    Parameters
    ----------
    P_hat : array_like, shape (n, n)
        Symmetric centre of the box.
    D : array_like, shape (n, n)
        Symmetric, elementwise non-negative radius.
    max_states : int, optional
        Largest ``n`` for which the ``2^(n-1)`` vertex matrices are enumerated (default
        :data:`MAX_EXACT_BOX_STATES`). Above it the lower bound ``λ_min(P_hat) - ||D||_2`` is
        returned instead.

    Returns
    -------
    float
        The smallest eigenvalue over the box (``n <= max_states``), or the lower bound
        ``λ_min(P_hat) - ||D||_2`` (larger ``n``). The box holds only positive definite
        matrices exactly when the exact value is positive.

    Raises
    ------
    ShapeError
        If the shapes differ or are not square.
    InvalidInputError
        If ``D`` is not symmetric or has a negative entry.
    NonFiniteError
        For non-finite entries.

    See Also
    --------
    worst_case_norm : the exact ``beta`` over the same box.
    box_vertices : the vertices of the box.
    robustlmi.lmi.VertexLMI : the vertex-mode LMI over the box.

    Notes
    -----
    ``λ_min`` is concave in ``P``, so its minimum over the box (a polytope) is attained at a
    vertex, and for unit ``z`` with signs ``s = sign(z)``

    .. math::
        \min_{|\Delta_{ij}| \le D_{ij}} z^T (\hat P + \Delta) z
        = z^T \hat P z - |z|^T D |z| = z^T (\hat P - T_s D T_s) z ,
        \qquad T_s = \operatorname{diag}(s),

    so the minimum is ``min_s λ_min(P_hat - T_s D T_s)`` over the ``2^(n-1)`` sign vectors with
    ``s_1 = 1`` (``s`` and ``-s`` give the same matrix). This is Rohn's theorem on the positive
    definiteness of symmetric interval matrices. The quick test of errata E8 is the sufficient
    condition ``λ_min(P_hat) > ||D||_2``, which can fail when the entries of ``P_hat``
    have very different scales (``||D||_2`` is then set by the largest entry of ``D``).

    References
    ----------
    J. Rohn, "Positive definiteness and stability of interval matrices", *SIAM J. Matrix
    Anal. Appl.* 15(1), 1994, Theorem 2.

    Examples
    --------
    >>> import numpy as np
    >>> P_hat = np.array([[0.3, -0.4], [-0.4, 490.0]]); D = np.array([[0.2, 0.03], [0.03, 0.3]])
    >>> bool(np.linalg.eigvalsh(P_hat)[0] > worst_case_norm(D))   # the sufficient test fails
    False
    >>> bool(box_min_eigenvalue(P_hat, D) > 0)                       # every P in the box is PD
    True
    """
    P_hat, D = _as_box(P_hat, D)
    n = P_hat.shape[0]
    if n > max_states:
        return float(np.linalg.eigvalsh(P_hat)[0] - np.linalg.eigvalsh(D)[-1])
    # rows of +-1 with a leading +1: every sign vector up to a global sign
    codes = np.arange(2 ** (n - 1))[:, None] >> np.arange(n - 1)[None, :] & 1
    signs = np.hstack([np.ones((codes.shape[0], 1)), 1.0 - 2.0 * codes])
    vertices = P_hat[None] - signs[:, :, None] * D[None] * signs[:, None, :]
    return float(np.linalg.eigvalsh(vertices)[:, 0].min())


def box_vertices(P_hat, D, *, max_entries: int = MAX_BOX_VERTEX_ENTRIES) -> np.ndarray:
    r"""Every vertex of the box of symmetric ``P`` with ``|P_ij - P_hat_ij| <= D_ij``.

    Parameters
    ----------
    P_hat : array_like, shape (n, n)
        Symmetric centre of the box.
    D : array_like, shape (n, n)
        Symmetric, elementwise non-negative radius. Entries with ``D_ij = 0`` are fixed.
    max_entries : int, optional
        Largest number ``k`` of uncertain upper-triangle entries (``D_ij > 0``, ``i <= j``);
        default :data:`MAX_BOX_VERTEX_ENTRIES`.

    Returns
    -------
    ndarray, shape (2**k, n, n)
        The vertex matrices ``P_hat + sum_e s_e D_e E_e``, ``s_e = ±1``, where ``E_e`` is the
        symmetric unit matrix of entry ``e``. With ``k = 0`` the only vertex is ``P_hat``.

    Raises
    ------
    ShapeError
        If the shapes differ or are not square.
    InvalidInputError
        If ``D`` is not symmetric, has a negative entry, or has more than ``max_entries``
        uncertain entries (the enumeration is exponential in ``k``).
    NonFiniteError
        For non-finite entries.

    See Also
    --------
    box_min_eigenvalue : the exact smallest eigenvalue over the box.
    worst_case_norm : the exact ``beta`` over the box.
    robustlmi.lmi.VertexLMI : one LMI per vertex of the box.

    Notes
    -----
    The box is the polytope ``{P_hat + sum_e t_e D_e E_e : |t_e| <= 1}`` in the space of
    symmetric matrices, the convex hull of these ``2^k`` vertices. A matrix function that is
    affine in ``P``, such as the Lyapunov derivative ``-Q_i + P B (K_i - Θ K) + (.)^T + alpha P``
    of a policy update, is negative semidefinite on the whole box exactly when it is at every
    vertex (a convex combination of negative semidefinite matrices is negative semidefinite).
    This is what ``mode="vertex"`` of :func:`robustlmi.robust_policy_update` imposes.

    Examples
    --------
    >>> import numpy as np
    >>> P_hat = np.array([[2.0, 0.5], [0.5, 1.0]]); D = np.array([[0.1, 0.0], [0.0, 0.2]])
    >>> V = box_vertices(P_hat, D)
    >>> V.shape
    (4, 2, 2)
    >>> sorted({(float(v[0, 0]), float(v[1, 1])) for v in V})
    [(1.9, 0.8), (1.9, 1.2), (2.1, 0.8), (2.1, 1.2)]
    """
    P_hat, D = _as_box(P_hat, D)
    rows, cols = vech_indices(P_hat.shape[0])  # upper triangle, row by row
    uncertain = D[rows, cols] > 0
    rows, cols = rows[uncertain], cols[uncertain]
    k = rows.size
    if k > max_entries:
        raise InvalidInputError(
            f"D has {k} uncertain entries on and above the diagonal; enumerating the 2^{k} "
            f"vertices of the box is limited to {max_entries} (use mode='general' for larger "
            "kernels)"
        )
    signs = 1.0 - 2.0 * (np.arange(2**k)[:, None] >> np.arange(k)[None, :] & 1)
    vertices = np.repeat(P_hat[None], 2**k, axis=0)
    steps = signs * D[rows, cols][None, :]
    vertices[:, rows, cols] += steps
    off = rows != cols
    vertices[:, cols[off], rows[off]] += steps[:, off]
    return vertices
