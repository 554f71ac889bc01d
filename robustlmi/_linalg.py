"""Small dense linear-algebra helpers (private).

``scipy.linalg.solve_triangular`` with a matrix right-hand side costs milliseconds per call on
this stack (scipy 1.17 with its batched wrappers) even for 2 x 2 systems, which dominated the
structured solver. These call LAPACK's ``trtrs`` directly.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack

__all__ = ["solve_triangular"]


def solve_triangular(T: np.ndarray, B: np.ndarray, *, lower: bool, trans: bool = False):
    """Solve ``T X = B`` (or ``T^T X = B`` with ``trans``) for triangular ``T``.

    Raises
    ------
    numpy.linalg.LinAlgError
        If ``T`` is singular.
    """
    X, info = lapack.dtrtrs(np.asarray(T, dtype=float), np.asarray(B, dtype=float),
                            lower=int(lower), trans=int(trans))
    if info != 0:
        raise np.linalg.LinAlgError(f"triangular solve failed (LAPACK info {info})")
    return X
