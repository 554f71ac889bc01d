"""Small dense linear-algebra helpers (private).

* :func:`solve_triangular`: triangular solves that avoid threaded BLAS for small systems;
* :func:`triangular_inverse`: the inverse of a triangular factor (LAPACK ``trtri``);
* :func:`largest_eigenvalue` and :func:`spectral_norm`: the verification's eigenvalue and the
  2-norms of one policy update, without the call overhead of the general numpy routines;
* :func:`integral_gramian`: ``∫_0^T e^{F^T s} W e^{F s} ds`` by Van Loan's block exponential on a
  short sub-step, doubled back up exactly.

Triangular solves with a matrix right-hand side go through BLAS ``trsm``, which OpenBLAS runs
multi-threaded even for 16 x 16 systems; on a machine whose cores are busy with other work,
those threads wait for each other and a 2 x 2 solve was measured at several milliseconds
(both through ``scipy.linalg.solve_triangular`` and LAPACK ``trtrs``). Small systems are
therefore solved by substitution in numpy, row by row, which touches no threaded BLAS;
larger ones call LAPACK.

At ``n = 16`` the arithmetic of these small problems costs less than the call around it:
:func:`numpy.linalg.norm` with ``ord=2`` spends half its time outside the SVD, and the full
spectrum of the ``3n x 3n`` stability LMI costs twice its largest eigenvalue alone. The search
of :mod:`robustlmi.solvers.structured` keeps numpy's eigensolvers: its path is tuned on them,
and another LAPACK build changes it at the rounding level.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import linalg
from scipy.linalg import lapack

__all__ = ["solve_triangular", "triangular_inverse", "integral_gramian", "largest_eigenvalue",
           "spectral_norm"]

#: Largest order solved by substitution rather than LAPACK.
_SUBSTITUTION_MAX = 64


def solve_triangular(T: np.ndarray, B: np.ndarray, *, lower: bool, trans: bool = False):
    """Solve ``T X = B`` (or ``T^T X = B`` with ``trans``) for triangular ``T``.

    Raises
    ------
    numpy.linalg.LinAlgError
        If ``T`` is singular.
    """
    T = np.asarray(T, dtype=float)
    B = np.asarray(B, dtype=float)
    n = T.shape[0]
    if n > _SUBSTITUTION_MAX:
        X, info = lapack.dtrtrs(T, B, lower=int(lower), trans=int(trans))
        if info != 0:
            raise np.linalg.LinAlgError(f"triangular solve failed (LAPACK info {info})")
        return X
    if trans:
        T, lower = T.T, not lower
    diagonal = np.diag(T)
    if np.any(diagonal == 0):
        raise np.linalg.LinAlgError("triangular solve failed: singular matrix")
    X = np.array(B, dtype=float, copy=True)
    vector = X.ndim == 1
    if vector:
        X = X[:, None]
    order = range(n) if lower else range(n - 1, -1, -1)
    for i in order:
        if lower:
            if i:
                X[i] -= T[i, :i] @ X[:i]
        elif i < n - 1:
            X[i] -= T[i, i + 1 :] @ X[i + 1 :]
        X[i] /= diagonal[i]
    return X[:, 0] if vector else X


def triangular_inverse(T: np.ndarray, *, lower: bool) -> np.ndarray:
    """``T^{-1}`` for a triangular ``T`` (LAPACK ``trtri``), triangular like ``T``.

    Below LAPACK's block size (64) ``trtri`` runs its unblocked form, column by column with
    the level-2 ``trmv``, which OpenBLAS keeps on one thread at these sizes: none of the
    thread waits of ``trsm`` described above, and some 40 times faster than the substitution
    of :func:`solve_triangular` against the identity at ``n = 16``.

    Raises
    ------
    numpy.linalg.LinAlgError
        If ``T`` is singular.
    """
    inverse, info = lapack.dtrtri(np.asarray(T, dtype=float), lower=int(lower))
    if info > 0:
        raise np.linalg.LinAlgError("triangular inverse failed: singular matrix")
    _checked(info, "triangular_inverse")
    return inverse


def _checked(info: int, what: str) -> None:
    if info != 0:
        raise np.linalg.LinAlgError(f"{what} did not converge (LAPACK info {info})")


def largest_eigenvalue(a: np.ndarray) -> float:
    """The largest eigenvalue of a symmetric ``a``, alone (LAPACK ``syevr``, lower triangle).

    ``syevr`` reduces to tridiagonal form as ``syevd`` does and then computes only the one
    eigenvalue asked for, to the same accuracy (``abstol = 0``: LAPACK's default,
    ``eps ||T||_1``); for the ``3n x 3n`` stability LMI this halves the cost of the check.

    A matrix with a non-finite entry is passed to :func:`numpy.linalg.eigvalsh`, so that it
    gives numpy's answer (``nan`` for an infinite entry).

    Raises
    ------
    numpy.linalg.LinAlgError
        If the algorithm fails (for instance on NaN entries).
    """
    if not np.isfinite(a.sum()):  # a non-finite entry: numpy's answer (nan, or its error)
        return float(np.linalg.eigvalsh(a)[-1])
    k = a.shape[0]
    values, _, found, _, info = lapack.dsyevr(a, compute_v=0, range="I", il=k, iu=k, lower=1)
    _checked(info, "largest_eigenvalue")
    if found != 1:
        raise np.linalg.LinAlgError("largest_eigenvalue: syevr found no eigenvalue")
    return float(values[0])


def spectral_norm(a: np.ndarray) -> float:
    """``||a||_2``, the largest singular value: ``numpy.linalg.norm(a, 2)`` without its
    ``moveaxis`` and reduction around :func:`numpy.linalg.svd` (the same value, bit for bit);
    ``0`` for an empty matrix.

    Raises
    ------
    numpy.linalg.LinAlgError
        If the SVD does not converge.
    """
    if a.size == 0:
        return 0.0
    return float(np.linalg.svd(a, compute_uv=False)[0])


def integral_gramian(F: np.ndarray, W: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """``(e^{F T}, ∫_0^T e^{F^T s} W e^{F s} ds)`` for square ``F`` and symmetric ``W``.

    Van Loan's block exponential ``expm([[-F^T, W], [0, F]] h)`` loses accuracy when
    ``||F|| h`` is large: its blocks grow like ``e^{2 |lambda| h}`` and the Gramian is a
    difference of such terms. So it is evaluated on ``h = T / 2^k`` with ``||F||_1 h <= 1/2``
    and doubled back up exactly, ``G_{2h} = G_h + Phi_h^T G_h Phi_h`` (a sum of positive
    semidefinite terms when ``W`` is), ``Phi_{2h} = Phi_h^2``. The controllability form
    ``∫ e^{A s} X e^{A^T s} ds`` is the call with ``F = A^T``.
    """
    n = F.shape[0]
    size = float(np.linalg.norm(F, 1)) * T
    doublings = int(math.ceil(math.log2(size / 0.5))) if size > 0.5 else 0
    block = np.zeros((2 * n, 2 * n))
    block[:n, :n] = -F.T
    block[:n, n:] = W
    block[n:, n:] = F
    expo = linalg.expm(block * (T / 2.0**doublings))
    transition = expo[n:, n:]
    gramian = transition.T @ expo[:n, n:]
    for _ in range(doublings):
        gramian = gramian + transition.T @ gramian @ transition
        transition = transition @ transition
    return transition, 0.5 * (gramian + gramian.T)
