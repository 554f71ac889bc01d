"""Vectorisations of symmetric matrices (private): every convention the library uses, once.

Two layouts of the ``d (d + 1) / 2`` independent entries of a symmetric ``d x d`` matrix are
used, for two different consumers:

* **vech** (the critic's coefficients, errata E1): the upper triangle *row by row*
  (``numpy.triu_indices`` order: ``(0, 0), (0, 1), ..., (0, d-1), (1, 1), ...``), entries
  unscaled, so each coefficient *is* ``P_ij``. The quadratic basis that goes with it weights
  the off-diagonal products by two, ``phi(x) = [x_1^2, 2 x_1 x_2, ..., x_d^2]``, so that
  ``phi(x) @ vech(P) = x^T P x`` (the IRL Bellman equation, paper Eq. 7, is linear in
  ``vech(P)``). :func:`weighted_vech` gives, in the same layout, the coefficients of
  ``tr(P S)`` for a square ``S`` (the off-policy regressor).
* **svec** (Clarabel's ``PSDTriangleConeT``, errata E19): the upper triangle *column by
  column* (``(0, 0), (0, 1), (1, 1), (0, 2), ...``), off-diagonal entries scaled by
  ``sqrt(2)``, so that ``svec(X) @ svec(Y) = trace(X Y)``. :func:`unsvec` is its inverse.

The index arrays are cached and read-only (vertex mode assembles one cone per vertex,
thousands at ``n = 4``). The same index arrays serve the enumeration of the uncertain entries
of an interval matrix (:func:`robustlmi.intervals.box_vertices`, vech order).
"""

from __future__ import annotations

import functools

import numpy as np

__all__ = [
    "vech_indices",
    "vech_weights",
    "vech",
    "unvech",
    "quadratic_basis",
    "weighted_vech",
    "svec_indices",
    "svec",
    "unsvec",
]


# ---------------------------------------------------------------------------- vech (errata E1)
def vech_indices(d: int) -> tuple[np.ndarray, np.ndarray]:
    """Row and column of the upper-triangle entries of a ``d x d`` matrix, row by row.

    Parameters
    ----------
    d : int
        Matrix order.

    Returns
    -------
    rows, cols : ndarray of int
        ``numpy.triu_indices(d)``: the ``d (d + 1) / 2`` entries ``i <= j`` in the order of
        the critic's coefficients (:func:`robustlmi.critic.basis_pairs`).

    Raises
    ------
    ValueError
        If ``d`` is negative.

    Examples
    --------
    >>> rows, cols = vech_indices(2)
    >>> rows.tolist(), cols.tolist()
    ([0, 0, 1], [0, 1, 1])
    """
    return _vech_indices(int(d))


@functools.lru_cache(maxsize=64)
def _vech_indices(d: int) -> tuple[np.ndarray, np.ndarray]:
    rows, cols = np.triu_indices(d)
    for array in (rows, cols):
        array.setflags(write=False)
    return rows, cols


def vech_weights(d: int) -> np.ndarray:
    """Weights of the quadratic basis in vech order: 1 on the diagonal, 2 off it (errata E1).

    Parameters
    ----------
    d : int
        Matrix order.

    Returns
    -------
    ndarray, shape (d (d + 1) / 2,)

    Raises
    ------
    ValueError
        If ``d`` is negative.

    Examples
    --------
    >>> vech_weights(2).tolist()
    [1.0, 2.0, 1.0]
    """
    rows, cols = vech_indices(d)
    return np.where(rows == cols, 1.0, 2.0)


def vech(P) -> np.ndarray:
    """The upper-triangle entries of ``P``, row by row, unscaled.

    Parameters
    ----------
    P : array_like, shape (d, d)
        A symmetric matrix (only its upper triangle is read).

    Returns
    -------
    ndarray, shape (d (d + 1) / 2,)

    Raises
    ------
    IndexError
        If ``P`` is not two-dimensional with at least as many columns as rows.

    Examples
    --------
    >>> import numpy as np
    >>> vech(np.array([[2.0, 0.5], [0.5, 1.0]])).tolist()
    [2.0, 0.5, 1.0]
    """
    P = np.asarray(P, dtype=float)
    return P[vech_indices(P.shape[0])]


def unvech(w, d: int) -> np.ndarray:
    """The symmetric ``d x d`` matrix whose vech is ``w``.

    Parameters
    ----------
    w : array_like, shape (d (d + 1) / 2,)
        Upper-triangle entries, row by row.
    d : int
        Matrix order.

    Returns
    -------
    ndarray, shape (d, d)

    Raises
    ------
    ValueError
        If ``w`` does not have ``d (d + 1) / 2`` entries.

    Examples
    --------
    >>> unvech([1.0, 2.0, 3.0], 2).tolist()
    [[1.0, 2.0], [2.0, 3.0]]
    """
    P = np.zeros((d, d))
    P[vech_indices(d)] = w
    return P + np.triu(P, 1).T


def quadratic_basis(x) -> np.ndarray:
    """The weighted vech basis ``phi(x)``, with ``phi(x) @ vech(P) = x^T P x`` (errata E1).

    Parameters
    ----------
    x : array_like, shape (d,) or (N, d)

    Returns
    -------
    ndarray, shape (d (d + 1) / 2,) or (N, d (d + 1) / 2)
        ``x_i x_j`` for ``i <= j``, off-diagonal products multiplied by 2.

    Raises
    ------
    ValueError
        If ``x`` cannot be converted to a float array.

    Examples
    --------
    >>> import numpy as np
    >>> P = np.array([[2.0, 0.5], [0.5, 1.0]]); x = np.array([1.0, 3.0])
    >>> bool(np.isclose(quadratic_basis(x) @ vech(P), x @ P @ x))
    True
    """
    x = np.asarray(x, dtype=float)
    single = x.ndim == 1
    x2 = np.atleast_2d(x)
    d = x2.shape[1]
    rows, cols = vech_indices(d)
    phi = x2[:, rows] * x2[:, cols] * vech_weights(d)
    return phi[0] if single else phi


def weighted_vech(S) -> np.ndarray:
    """Coefficients of ``tr(P S)`` on ``vech(P)`` for symmetric ``P``: ``tr(P S) = c @ vech(P)``.

    Parameters
    ----------
    S : array_like, shape (..., d, d)
        Square matrix, or a stack of them (only its symmetric part matters).

    Returns
    -------
    ndarray, shape (..., d (d + 1) / 2)
        ``sym(S)_ij``, off-diagonal entries multiplied by 2.

    Raises
    ------
    IndexError
        If ``S`` has fewer than two axes.

    Examples
    --------
    >>> import numpy as np
    >>> P = np.array([[2.0, 0.5], [0.5, 1.0]]); S = np.array([[1.0, 3.0], [-1.0, 2.0]])
    >>> bool(np.isclose(weighted_vech(S) @ vech(P), np.trace(P @ S)))
    True
    """
    S = np.asarray(S, dtype=float)
    d = S.shape[-1]
    rows, cols = vech_indices(d)
    sym = 0.5 * (S + np.swapaxes(S, -1, -2))
    return sym[..., rows, cols] * vech_weights(d)


# --------------------------------------------------------------------------- svec (errata E19)
def svec_indices(d: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row, column and scale of the upper-triangle, column-major ``svec`` of a ``d x d`` matrix.

    Off-diagonal entries are scaled by ``sqrt(2)``, so ``svec(X) @ svec(Y) = trace(X Y)``; this
    is the layout of Clarabel's ``PSDTriangleConeT`` (errata E19).

    Parameters
    ----------
    d : int
        Matrix order.

    Returns
    -------
    rows, cols : ndarray of int
        Indices of the ``d (d + 1) / 2`` upper-triangle entries, column by column.
    scale : ndarray
        1 on the diagonal, ``sqrt(2)`` off it.

    Raises
    ------
    ValueError
        If ``d`` is negative.

    Examples
    --------
    >>> rows, cols, scale = svec_indices(2)
    >>> rows.tolist(), cols.tolist()
    ([0, 0, 1], [0, 1, 1])
    >>> bool(scale[1] == 2 ** 0.5)
    True
    """
    return _svec_indices(int(d))


@functools.lru_cache(maxsize=64)
def _svec_indices(d: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    # cached (vertex mode assembles one cone per vertex, thousands at n = 4); read-only arrays
    cols, rows = np.tril_indices(d)  # (row, col) of the lower triangle, row-major, transposed
    order = np.lexsort((rows, cols))
    rows, cols = rows[order], cols[order]
    scale = np.where(rows == cols, 1.0, np.sqrt(2.0))
    for array in (rows, cols, scale):
        array.setflags(write=False)
    return rows, cols, scale


def svec(X) -> np.ndarray:
    """The scaled upper-triangle, column-major vectorisation of a symmetric matrix (or stack).

    Parameters
    ----------
    X : array_like, shape (..., d, d)
        Symmetric matrix, or a stack of them.

    Returns
    -------
    ndarray, shape (..., d (d + 1) / 2)

    Raises
    ------
    IndexError
        If ``X`` is not square in its last two axes.

    Examples
    --------
    >>> import numpy as np
    >>> X = np.array([[1.0, 2.0], [2.0, 3.0]]); Y = np.array([[0.5, -1.0], [-1.0, 4.0]])
    >>> bool(np.isclose(svec(X) @ svec(Y), np.trace(X @ Y)))
    True
    """
    X = np.asarray(X, dtype=float)
    rows, cols, scale = svec_indices(X.shape[-1])
    return X[..., rows, cols] * scale


def unsvec(y, d: int) -> np.ndarray:
    """The symmetric ``d x d`` matrix ``X`` with ``svec(X) = y``.

    Parameters
    ----------
    y : array_like, shape (d (d + 1) / 2,)
        A vector in the layout of :func:`svec` (a point of Clarabel's ``PSDTriangleConeT``).
    d : int
        Matrix order.

    Returns
    -------
    ndarray, shape (d, d)

    Raises
    ------
    ValueError
        If ``y`` does not have ``d (d + 1) / 2`` entries.

    Examples
    --------
    >>> import numpy as np
    >>> X = np.array([[1.0, 2.0], [2.0, 3.0]])
    >>> bool(np.allclose(unsvec(svec(X), 2), X))
    True
    """
    rows, cols, _ = svec_indices(d)
    X = np.zeros((d, d))
    X[rows, cols] = np.asarray(y) * np.where(rows == cols, 1.0, 1.0 / np.sqrt(2.0))
    return X + np.triu(X, 1).T
