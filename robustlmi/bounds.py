"""The matrix bounds that the proofs of Theorems 1 and 2 rest on.

* :func:`young_bound`: Lemma 2, ``E F^T + F E^T ⪯ γ E E^T + (1/γ) F F^T`` (``γ = 1`` is the
  printed lemma; ``γ > 0`` is the scaled form the theorems use).
* :func:`lemma3_bound`: Lemma 3, ``x^T M x <= x^T maximize(M, x) x`` on an interval matrix.
* :func:`orthant_product_bound`: ``x^T dP dP^T x <= x^T C C^T x`` with
  ``C = maximize(dP, x)``, valid on the whole closed orthant of ``x`` (errata E10).
* :func:`theorem1_bounds` and :func:`theorem2_bounds`: the matrices these bounds put into the
  LMIs of Theorems 1 and 2, which :class:`robustlmi.lmi.PolicyLMI` assembles. They are
  defined here only.

Each returns the bounding matrix; the tests check the bounds on random instances and on
adversarial vertices of the box.
"""

from __future__ import annotations

import numpy as np

from ._validation import as_float_array, as_matrix, as_positive_scalar
from .exceptions import InvalidInputError, ShapeError
from .intervals import (
    _check_radius,
    _maximize,
    _symmetric_product_radius,
    maximize,
    sign_pattern,
)

__all__ = [
    "young_bound",
    "young_gap",
    "lemma3_bound",
    "orthant_product_bound",
    "theorem1_bounds",
    "theorem2_bounds",
    "ALPHA_BOUNDS",
]

#: The bounds on the ``alpha dP`` term (errata E13): ``"paper"`` as printed, ``"young"`` the
#: tight form of Lemma 2, ``"tight"`` the exact uniform bound (general) or Lemma 3 (frequent).
ALPHA_BOUNDS = ("paper", "young", "tight")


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


def _check_alpha_bound(alpha_bound: str) -> None:
    if alpha_bound not in ALPHA_BOUNDS:
        raise InvalidInputError(f"alpha_bound must be one of {ALPHA_BOUNDS}, got {alpha_bound!r}")


def theorem1_bounds(P_hat, BK_i, beta: float, alpha_bound: str = "paper"):
    r"""The matrices Lemma 2 puts into Theorem 1, for every ``dP`` with ``||dP||_2 <= beta``.

    Parameters
    ----------
    P_hat : ndarray, shape (n, n)
        Centre of the box (validated, symmetric).
    BK_i : ndarray, shape (n, n)
        ``B K_i`` for the current gain.
    beta : float
        ``||D||_2``, the worst-case norm of ``dP`` over the box.
    alpha_bound : {"paper", "young", "tight"}, optional
        Bound on the ``alpha dP`` term (errata E13).

    Returns
    -------
    G_i : ndarray, shape (n, n)
        ``K_i^T B^T B K_i``, the coefficient of ``gamma1`` in ``M`` of Eq. (20).
    H : ndarray, shape (n, n)
        The weight of ``alpha`` in ``U`` of Eq. (19), with ``P_hat + dP ⪯ H``:
        ``P_hat + (beta^2/2 + 1) I`` (``"paper"``, Eq. (21)), ``P_hat + (beta^2/2 + 1/2) I``
        (``"young"``) or ``P_hat + beta I`` (``"tight"``).

    Raises
    ------
    InvalidInputError
        For an unknown ``alpha_bound``.

    Notes
    -----
    Lemma 2 with ``E = (B K_i)^T``, ``F = dP`` and ``dP dP^T ⪯ beta^2 I`` gives

    .. math::
        dP B K_i + K_i^T B^T dP \preceq \gamma_1 G_i + \frac{\beta^2}{\gamma_1} I,

    with ``E = dP``, ``F = -(B K)^T`` it gives
    ``-(dP B K + K^T B^T dP) ⪯ gamma2 beta^2 I + (1/gamma2) K^T B^T B K`` (the ``beta^2 I`` of
    Eq. (20)), and with ``E = dP``, ``F = I`` (``gamma = 1``) the ``"young"`` weight
    ``dP ⪯ (dP dP^T + I) / 2``; the paper prints ``dP dP^T / 2 + I``. The ``1/gamma`` terms
    enter the LMI through its Schur blocks (errata E5).

    References
    ----------
    Ngo & Godtliebsen, Lemma 2 and the proof of Theorem 1.

    Examples
    --------
    >>> import numpy as np
    >>> G_i, H = theorem1_bounds(np.eye(2), np.array([[0.0, 0.0], [3.0, 2.0]]), 0.1)
    >>> G_i.tolist(), bool(np.allclose(H, (1 + 0.1**2 / 2 + 1) * np.eye(2)))
    ([[9.0, 6.0], [6.0, 4.0]], True)
    """
    _check_alpha_bound(alpha_bound)
    identity = np.eye(P_hat.shape[0])
    G_i = BK_i.T @ BK_i
    if alpha_bound == "paper":  # alpha dP ⪯ alpha (β²/2 + 1) I, Theorem 1
        H = P_hat + (beta**2 / 2 + 1.0) * identity
    elif alpha_bound == "young":  # alpha dP ⪯ alpha (β²/2 + 1/2) I
        H = P_hat + (beta**2 / 2 + 0.5) * identity
    else:  # alpha dP ⪯ alpha β I, exact uniform bound
        H = P_hat + beta * identity
    return G_i, H


def theorem2_bounds(P_hat, BK_i, D, x, alpha_bound: str = "paper"):
    r"""The matrices Lemma 3 puts into Theorem 2, on the closed orthant of ``x``.

    Parameters
    ----------
    P_hat : ndarray, shape (n, n)
        Centre of the box (validated, symmetric).
    BK_i : ndarray, shape (n, n)
        ``B K_i`` for the current gain.
    D : ndarray, shape (n, n)
        Symmetric, non-negative radius of the box.
    x : array_like, shape (n,)
        The state fixing the orthant (a zero component reads as positive).
    alpha_bound : {"paper", "young", "tight"}, optional
        Bound on the ``alpha dP`` term (errata E13).

    Returns
    -------
    C : ndarray, shape (n, n)
        ``maximize(dP, x) = maximize(-D, D, sign_pattern(x))`` (:func:`orthant_product_bound`).
    CCt : ndarray, shape (n, n)
        ``C C^T``, the bound on ``dP dP^T`` along the orthant (errata E10).
    H_i : ndarray, shape (n, n)
        ``maximize(dP B K_i + K_i^T B^T dP, x)`` by Lemma 3 on the exact interval image
        (:func:`robustlmi.intervals.symmetric_product_radius`; its centre is 0).
    H : ndarray, shape (n, n)
        The weight of ``alpha`` in ``V`` of Theorem 2: ``P_hat + C C^T / 2 + I``
        (``"paper"``), ``P_hat + C C^T / 2 + I / 2`` (``"young"``) or ``P_hat + C``
        (``"tight"``, Lemma 3 applied to ``dP`` directly).

    Raises
    ------
    InvalidInputError
        For an unknown ``alpha_bound``.
    ShapeError
        If ``D`` and ``x`` do not match.

    References
    ----------
    Ngo & Godtliebsen, Definition 1, Lemma 3 and Theorem 2.

    Examples
    --------
    >>> import numpy as np
    >>> D = np.array([[0.1, 0.05], [0.05, 0.2]]); BK_i = np.array([[0.0, 0.0], [3.0, 2.0]])
    >>> C, CCt, H_i, H = theorem2_bounds(np.eye(2), BK_i, D, [1.0, -1.0], "tight")
    >>> C.tolist(), bool(np.allclose(H, np.eye(2) + C))
    ([[0.1, -0.05], [-0.05, 0.2]], True)
    """
    _check_alpha_bound(alpha_bound)
    identity = np.eye(P_hat.shape[0])
    # the checks of orthant_product_bound, once; then its C, Lemma 3 and the radius of
    # symmetric_product_radius on the checked arrays, all on the orthant s = sign_pattern(x)
    D = as_matrix("D", D)
    s = sign_pattern(x)
    if D.shape != (s.size, s.size):
        raise ShapeError(f"D must have shape ({s.size}, {s.size}), got {D.shape}")
    if np.shape(BK_i) != D.shape:
        raise ShapeError(f"G must have shape {D.shape}, got {np.shape(BK_i)}")
    _check_radius(D)
    C = _maximize(-D, D, s)  # ΔP_max, Theorem 2 (orthant_product_bound)
    CCt = C @ C.T
    radius = _symmetric_product_radius(D, BK_i)
    H_i = _maximize(-radius, radius, s)  # lemma3_bound(-radius, radius, x)
    if alpha_bound == "paper":  # alpha (P_hat + ½ C C^T + I), Theorem 2
        H = P_hat + 0.5 * CCt + identity
    elif alpha_bound == "young":
        H = P_hat + 0.5 * CCt + 0.5 * identity
    else:  # Lemma 3 applied to alpha dP directly
        H = P_hat + C
    return C, CCt, H_i, H
