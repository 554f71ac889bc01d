"""Small dense linear-algebra helpers (private).

Triangular solves with a matrix right-hand side go through BLAS ``trsm``, which OpenBLAS runs
multi-threaded even for 16 x 16 systems; on a machine whose cores are busy with other work,
those threads wait for each other and a 2 x 2 solve was measured at several milliseconds
(both through ``scipy.linalg.solve_triangular`` and LAPACK ``trtrs``). Small systems are
therefore solved by substitution in numpy, row by row, which touches no threaded BLAS;
larger ones call LAPACK.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack

__all__ = ["solve_triangular"]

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
