"""The matrix bounds that the proofs of Theorems 1 and 2 rest on.

* :func:`young_bound`: Lemma 2, ``E F^T + F E^T ⪯ γ E E^T + (1/γ) F F^T`` (``γ = 1`` is the
  printed lemma; ``γ > 0`` is the scaled form the theorems use).
* :func:`lemma3_bound`: Lemma 3, ``x^T M x <= x^T maximize(M, x) x`` on an interval matrix.
* :func:`orthant_product_bound`: ``x^T dP dP^T x <= x^T C C^T x`` with
  ``C = maximize(dP, x)``, valid on the whole closed orthant of ``x`` (errata E10).

Each returns the bounding matrix; the tests check the bounds on random instances and on
adversarial vertices of the box.
"""

from __future__ import annotations

import numpy as np

from ._validation import as_float_array, as_matrix, as_positive_scalar
from .exceptions import ShapeError
from .intervals import maximize, sign_pattern

__all__ = ["young_bound", "young_gap", "lemma3_bound", "orthant_product_bound"]


def young_bound(E, F, gamma: float = 1.0) -> np.ndarray:
    r"""Upper bound of Lemma 2 in its scaled form.

    Parameters
    ----------
    E, F : array_like, shape (n, k)
    gamma : float, optional
        Positive scaling, default 1 (the lemma as printed).

    Returns
    -------
    ndarray, shape (n, n)
        :math:`\gamma E E^T + \gamma^{-1} F F^T`.

    Raises
    ------
    ShapeError
        If ``E`` and ``F`` have different shapes.
    InvalidInputError
        If ``gamma <= 0``.
    NonFiniteError
        If an input holds NaN or infinity.

    Notes
    -----
    .. math::
        E F^T + F E^T \preceq \gamma E E^T + \frac{1}{\gamma} F F^T,

    since the difference is the Gram matrix
    :math:`(\sqrt{\gamma} E - F/\sqrt{\gamma})(\sqrt{\gamma} E - F/\sqrt{\gamma})^T \succeq 0`.

    References
    ----------
    Ngo & Godtliebsen, Lemma 2; used with ``gamma1`` and ``gamma2`` in the proof of
    Theorem 1.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> E, F = rng.standard_normal((3, 2)), rng.standard_normal((3, 2))
    >>> gap = young_bound(E, F, gamma=0.5) - (E @ F.T + F @ E.T)
    >>> bool(np.linalg.eigvalsh(gap)[0] >= -1e-12)  # the bound holds: the gap is PSD
    True
    """
    E = as_matrix("E", E)
    F = as_matrix("F", F, E.shape)
    gamma = as_positive_scalar("gamma", gamma)
    return gamma * E @ E.T + F @ F.T / gamma


def young_gap(E, F, gamma: float = 1.0) -> np.ndarray:
    r"""``young_bound(E, F, gamma) - (E F^T + F E^T)``: the PSD certificate of Lemma 2.

    Parameters
    ----------
    E, F : array_like, shape (n, k)
    gamma : float, optional
        Positive scaling, default 1.

    Returns
    -------
    ndarray, shape (n, n)
        The Gram matrix :math:`(\sqrt{\gamma} E - F/\sqrt{\gamma})
        (\sqrt{\gamma} E - F/\sqrt{\gamma})^T`, positive semidefinite by construction.

    Raises
    ------
    ShapeError
        If ``E`` and ``F`` have different shapes.
    InvalidInputError
        If ``gamma <= 0``.
    NonFiniteError
        If an input holds NaN or infinity.

    Examples
    --------
    >>> import numpy as np
    >>> E, F = np.array([[1.0], [2.0]]), np.array([[0.5], [-1.0]])
    >>> gap = young_gap(E, F, 2.0)
    >>> bool(np.allclose(gap, young_bound(E, F, 2.0) - (E @ F.T + F @ E.T)))
    True
    """
    E = as_matrix("E", E)
    F = as_matrix("F", F, E.shape)
    root = np.sqrt(as_positive_scalar("gamma", gamma))
    factor = root * E - F / root
    return factor @ factor.T


def lemma3_bound(lower, upper, x) -> np.ndarray:
    r"""Lemma 3: the matrix ``C`` with ``z^T M z <= z^T C z`` for all ``M`` in the interval.

    Parameters
    ----------
    lower, upper : array_like, shape (n, n)
        The interval matrix.
    x : array_like, shape (n,)
        Any point of the orthant on which the bound is wanted.

    Returns
    -------
    C : ndarray, shape (n, n)
        ``maximize(lower, upper, sign_pattern(x))``; the bound holds for every ``z`` in the
        closed orthant of ``x``, zero components read as positive.

    Notes
    -----
    .. math::
        z^T M z = \sum_{ij} M_{ij} z_i z_j \le \sum_{ij} C_{ij} z_i z_j,

    term by term, because :math:`C_{ij} = \max M_{ij}` where :math:`z_i z_j \ge 0` and
    :math:`\min M_{ij}` where :math:`z_i z_j \le 0` on the orthant.

    Raises
    ------
    ShapeError
        If ``lower`` and ``upper`` are not square of one shape, or ``x`` does not match them.
    InvalidInputError
        If ``lower > upper`` anywhere.
    NonFiniteError
        If an input holds NaN or infinity.

    References
    ----------
    Ngo & Godtliebsen, Definition 1 and Lemma 3.

    Examples
    --------
    >>> import numpy as np
    >>> lower, upper = -np.ones((2, 2)), 2 * np.ones((2, 2))
    >>> C = lemma3_bound(lower, upper, [1.0, -1.0])
    >>> M = np.array([[1.5, -0.5], [-0.5, 0.0]]); z = np.array([0.3, -2.0])  # z in the orthant
    >>> bool(z @ M @ z <= z @ C @ z)
    True
    """
    return maximize(lower, upper, sign_pattern(x))


def orthant_product_bound(D, x) -> tuple[np.ndarray, np.ndarray]:
    r"""Bound ``dP dP^T`` on the orthant of ``x`` for symmetric ``|dP| <= D``.

    Parameters
    ----------
    D : array_like, shape (n, n)
        Symmetric, non-negative radius.
    x : array_like, shape (n,)
        A point of the orthant.

    Returns
    -------
    C : ndarray, shape (n, n)
        ``maximize(-D, D, sign_pattern(x))``, i.e. ``D_ij s_i s_j``.
    CCt : ndarray, shape (n, n)
        ``C C^T``, with :math:`z^T dP dP^T z \le z^T C C^T z` on the orthant.

    Notes
    -----
    With :math:`s = \mathrm{sign}(x)` and :math:`z` in its orthant,
    :math:`(C^T z)_j = s_j \sum_i D_{ij} |z_i|`, so
    :math:`|(dP z)_j| \le \sum_i D_{ij} |z_i| = |(C^T z)_j|` and
    :math:`\|dP z\|^2 \le \|C^T z\|^2` (errata E10).

    The bound holds only along the orthant: ``C C^T - dP dP^T`` is in general not positive
    semidefinite.

    Raises
    ------
    ShapeError
        If ``D`` is not ``(n, n)`` for ``x`` of shape ``(n,)``.
    InvalidInputError
        If ``D`` has a negative entry.
    NonFiniteError
        If an input holds NaN or infinity.

    Examples
    --------
    >>> import numpy as np
    >>> D = np.array([[0.2, 0.1], [0.1, 0.3]]); dP = np.array([[-0.2, 0.1], [0.1, 0.3]])
    >>> C, CCt = orthant_product_bound(D, [1.0, 2.0])
    >>> z = np.array([0.7, 0.1])  # a state in the orthant (+, +)
    >>> bool(z @ dP @ dP.T @ z <= z @ CCt @ z)
    True
    """
    D = as_matrix("D", D)
    x = as_float_array("x", x, ndim=1)
    if D.shape != (x.size, x.size):
        raise ShapeError(f"D must have shape ({x.size}, {x.size}), got {D.shape}")
    C = maximize(-D, D, sign_pattern(x))
    return C, C @ C.T
