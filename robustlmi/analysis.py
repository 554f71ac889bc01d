"""Model-based quantities for checking results where the true ``A`` is known.

The learner never calls these: they are for simulations, tests and studies, in which the true
plant is available to judge what the learner did.
"""

from __future__ import annotations

import numpy as np
from scipy import linalg

from ._validation import as_matrix

__all__ = ["value_kernel", "closed_loop_eigenvalues", "certificate_residual", "is_stabilizing"]


def closed_loop_eigenvalues(A, B, K) -> np.ndarray:
    """Eigenvalues of ``A - B K``.

    Parameters
    ----------
    A : array_like, shape (n, n)
        True state matrix.
    B : array_like, shape (n, m)
        Input matrix.
    K : array_like, shape (m, n)
        Gain, ``u = -K x``.

    Returns
    -------
    ndarray of complex, shape (n,)
        The eigenvalues of the closed loop, in the order :func:`numpy.linalg.eigvals` gives.

    Raises
    ------
    ShapeError
        If the shapes of ``A``, ``B`` and ``K`` disagree.
    NonFiniteError
        If an input holds NaN or infinity.

    Examples
    --------
    >>> import numpy as np
    >>> A = np.array([[0.0, 1.0], [1.0, -1.0]]); B = np.array([[0.0], [1.0]])
    >>> eig = closed_loop_eigenvalues(A, B, [[3.0, 2.0]])
    >>> bool(np.allclose(np.sort(eig.real), [-2.0, -1.0]))
    True
    """
    A = as_matrix("A", A)
    B = as_matrix("B", B, (A.shape[0], None))
    K = as_matrix("K", K, (B.shape[1], A.shape[0]))
    return np.linalg.eigvals(A - B @ K)


def is_stabilizing(A, B, K, *, margin: float = 0.0) -> bool:
    """Whether every eigenvalue of ``A - B K`` has real part ``< -margin``.

    Parameters
    ----------
    A : array_like, shape (n, n)
        True state matrix.
    B : array_like, shape (n, m)
        Input matrix.
    K : array_like, shape (m, n)
        Gain, ``u = -K x``.
    margin : float, optional
        Required stability margin; default 0 (plain asymptotic stability).

    Returns
    -------
    bool

    Raises
    ------
    ShapeError
        If the shapes of ``A``, ``B`` and ``K`` disagree.
    NonFiniteError
        If an input holds NaN or infinity.

    Examples
    --------
    >>> import numpy as np
    >>> A = np.array([[0.0, 1.0], [1.0, -1.0]]); B = np.array([[0.0], [1.0]])
    >>> is_stabilizing(A, B, [[3.0, 2.0]]), is_stabilizing(A, B, [[0.0, 0.0]])
    (True, False)
    >>> is_stabilizing(A, B, [[3.0, 2.0]], margin=1.5)  # the slowest pole is at -1
    False
    """
    return bool(np.max(closed_loop_eigenvalues(A, B, K).real) < -margin)


def value_kernel(A, B, K, Q, R) -> np.ndarray:
    r"""The true value kernel ``P`` of ``u = -K x``: Lemma 1's Lyapunov solution.

    Parameters
    ----------
    A, B : array_like
        Plant matrices, ``(n, n)`` and ``(n, m)``.
    K : array_like, shape (m, n)
        A stabilising gain.
    Q, R : array_like
        Cost weights.

    Returns
    -------
    P : ndarray, shape (n, n)
        Solution of :math:`P (A - BK) + (A - BK)^T P = -(Q + K^T R K)`.

    Raises
    ------
    InvalidInputError
        If ``K`` does not stabilise ``(A, B)``: the value function is then infinite.
        (A subclass of ``ValueError``.)
    ShapeError
        If the shapes of the inputs disagree.

    See Also
    --------
    certificate_residual : checks a Lyapunov decrease certificate on the true plant.
    is_stabilizing : whether ``A - B K`` is Hurwitz.
    robustlmi.critic.fit_value_function : estimates the kernel from data.

    Examples
    --------
    >>> import numpy as np
    >>> A = np.array([[0.0, 1.0], [1.0, -1.0]]); B = np.array([[0.0], [1.0]])
    >>> K = np.array([[3.0, 2.0]]); Q, R = np.eye(2), np.eye(1)
    >>> P = value_kernel(A, B, K, Q, R)
    >>> closed = A - B @ K
    >>> bool(np.allclose(P @ closed + closed.T @ P, -(Q + K.T @ R @ K)))  # Lemma 1
    True
    """
    A = as_matrix("A", A)
    B = as_matrix("B", B, (A.shape[0], None))
    K = as_matrix("K", K, (B.shape[1], A.shape[0]))
    Q = as_matrix("Q", Q, A.shape)
    R = as_matrix("R", R, (B.shape[1], B.shape[1]))
    if not is_stabilizing(A, B, K):
        from .exceptions import InvalidInputError

        raise InvalidInputError("K does not stabilise (A, B); the value kernel is unbounded")
    closed = A - B @ K
    P = linalg.solve_continuous_lyapunov(closed.T, -(Q + K.T @ R @ K))
    return 0.5 * (P + P.T)


def certificate_residual(A, B, K, P, alpha: float) -> float:
    r"""Largest eigenvalue of :math:`P(A-BK) + (A-BK)^T P + \alpha P`.

    A value ``<= 0`` means ``V = x^T P x`` decays at least like ``exp(-alpha t)`` along
    ``xdot = (A - B K) x``: the certificate of Theorem 1 holds on the true plant.

    Parameters
    ----------
    A : array_like, shape (n, n)
        True state matrix.
    B : array_like, shape (n, m)
        Input matrix.
    K : array_like, shape (m, n)
        The gain to check, ``u = -K x``.
    P : array_like, shape (n, n)
        The kernel of the Lyapunov function, e.g. the true value kernel of the previous gain.
    alpha : float
        The claimed decay rate.

    Returns
    -------
    float
        The largest eigenvalue of the symmetric part of
        :math:`P(A-BK) + (A-BK)^T P + \alpha P`.

    Raises
    ------
    ShapeError
        If the shapes of the inputs disagree.
    NonFiniteError
        If a matrix holds NaN or infinity.
    ValueError
        If ``alpha`` is not a number.

    See Also
    --------
    value_kernel : the true value kernel, a natural ``P`` to check.
    is_stabilizing : whether ``A - B K`` is Hurwitz.
    robustlmi.update.robust_policy_update : the update whose certificate it checks.

    Examples
    --------
    >>> import numpy as np
    >>> A = np.array([[0.0, 1.0], [1.0, -1.0]]); B = np.array([[0.0], [1.0]])
    >>> K = np.array([[3.0, 2.0]]); P = value_kernel(A, B, K, np.eye(2), np.eye(1))
    >>> certificate_residual(A, B, K, P, 0.0) < 0  # V decreases along the closed loop
    True
    >>> certificate_residual(A, B, K, P, 10.0) > 0  # but not at rate 10
    True
    """
    A = as_matrix("A", A)
    B = as_matrix("B", B, (A.shape[0], None))
    K = as_matrix("K", K, (B.shape[1], A.shape[0]))
    P = as_matrix("P", P, A.shape)
    closed = A - B @ K
    W = P @ closed + closed.T @ P + float(alpha) * P
    return float(np.linalg.eigvalsh(0.5 * (W + W.T))[-1])
