"""Argument checking shared by the public functions (private module).

Every check names the argument it rejects, so that an error message tells the user what to fix.
"""

from __future__ import annotations

from numbers import Real

import numpy as np

from .exceptions import InputTypeError, InvalidInputError, NonFiniteError, ShapeError

__all__ = [
    "as_float_array",
    "as_matrix",
    "as_symmetric",
    "as_positive_scalar",
    "input_matrix",
]


def as_float_array(name: str, value, *, ndim: int | None = None) -> np.ndarray:
    """Convert ``value`` to a finite float array, naming ``name`` in any error."""
    if isinstance(value, (str, bytes)) or value is None:
        raise InputTypeError(f"{name} must be a numeric array, got {type(value).__name__}")
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputTypeError(f"{name} must be a numeric array: {exc}") from None
    if ndim is not None and array.ndim != ndim:
        raise ShapeError(f"{name} must be {ndim}-dimensional, got shape {array.shape}")
    # a finite sum proves every entry finite (NaN and infinity propagate through a sum); only
    # when it is not (an overflow of finite entries, or a bad entry) are the entries tested
    if not np.isfinite(array.sum()) and not np.isfinite(array).all():
        raise NonFiniteError(f"{name} contains NaN or infinite entries")
    return array


def as_matrix(name: str, value, shape: tuple[int | None, int | None] | None = None) -> np.ndarray:
    """A finite 2-D float array; a 1-D input is read as one row. ``None`` in ``shape`` is free."""
    return _shaped_matrix(name, as_float_array(name, value), shape)


def _shaped_matrix(name: str, array: np.ndarray, shape=None) -> np.ndarray:
    """The shape checks of :func:`as_matrix` on an array :func:`as_float_array` returned."""
    if array.ndim == 0:
        array = array.reshape(1, 1)
    elif array.ndim == 1:
        array = array.reshape(1, -1)
    if array.ndim != 2:
        raise ShapeError(f"{name} must be a matrix, got shape {array.shape}")
    if shape is not None:
        for axis, expected in enumerate(shape):
            if expected is not None and array.shape[axis] != expected:
                raise ShapeError(
                    f"{name} must have shape {tuple('any' if s is None else s for s in shape)}, "
                    f"got {array.shape}"
                )
    return array


def as_symmetric(
    name: str, value, n: int | None = None, *, rtol: float = 1e-8, psd: str | None = None
) -> np.ndarray:
    """A square symmetric matrix, symmetrised after the check.

    ``psd`` is ``None`` (no definiteness check), ``"psd"`` or ``"pd"``.
    """
    matrix = as_matrix(name, value, (n, n))
    if matrix.shape[0] != matrix.shape[1]:
        raise ShapeError(f"{name} must be square, got shape {matrix.shape}")
    scale = max(1.0, float(np.abs(matrix).max()))
    asymmetry = float(np.abs(matrix - matrix.T).max())
    if asymmetry > rtol * scale:
        raise InvalidInputError(
            f"{name} must be symmetric (max |{name} - {name}^T| = {asymmetry:.3g})"
        )
    matrix = 0.5 * (matrix + matrix.T)
    if psd is not None:
        eigmin = float(np.linalg.eigvalsh(matrix)[0])
        tol = 1e-12 * scale
        if psd == "pd" and eigmin <= tol:
            raise InvalidInputError(
                f"{name} must be positive definite (smallest eigenvalue {eigmin:.3g})"
            )
        if psd == "psd" and eigmin < -tol * 1e3:
            raise InvalidInputError(
                f"{name} must be positive semidefinite (smallest eigenvalue {eigmin:.3g})"
            )
    return matrix


def as_positive_scalar(name: str, value, *, allow_zero: bool = False) -> float:
    """A finite real scalar ``> 0`` (or ``>= 0`` with ``allow_zero``)."""
    if isinstance(value, bool) or not isinstance(value, (Real, np.floating, np.integer)):
        raise InputTypeError(f"{name} must be a real number, got {type(value).__name__}")
    number = float(value)
    if not np.isfinite(number):
        raise NonFiniteError(f"{name} must be finite, got {number}")
    if number < 0 or (number == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise InvalidInputError(f"{name} must be {bound}, got {number}")
    return number


def input_matrix(plant) -> np.ndarray:
    """The input matrix ``B`` of a ``control.StateSpace`` plant, or ``plant`` itself as a matrix.

    Only ``B`` is read: the learner does not know ``A``. A 1-D array is one input, a column
    ``(n, 1)``, as :func:`control.ss` reads it. Other python-control systems are refused with
    the reason: a ``TransferFunction`` has no unique ``B`` (it depends on the realisation),
    and a nonlinear system has none.
    """
    if isinstance(plant, (np.ndarray, list, tuple)):  # a matrix: python-control is not needed
        return _matrix_argument(plant)
    import control  # imported only for a system object (about a second on first use)

    if isinstance(plant, control.StateSpace):
        if not plant.isctime(strict=False) or (plant.dt not in (0, None)):
            raise InvalidInputError("plant must be a continuous-time StateSpace (dt = 0)")
        B = np.asarray(plant.B, dtype=float)
    elif isinstance(plant, control.TransferFunction):
        raise InputTypeError(
            "plant: a TransferFunction has no unique input matrix B (B depends on the state "
            "coordinates of a realisation); pass the StateSpace whose state you measure, or B")
    elif isinstance(plant, control.InputOutputSystem):
        raise InputTypeError(
            f"plant: a {type(plant).__name__} has no input matrix B; pass a continuous-time "
            "control.StateSpace, or the matrix B of the linear plant xdot = A x + B u")
    elif hasattr(plant, "B"):
        B = as_matrix("plant.B", plant.B)
    else:
        return _matrix_argument(plant)
    return as_matrix("plant.B", B)


def _matrix_argument(plant) -> np.ndarray:
    """``plant`` given as the matrix ``B`` itself; a 1-D array is one input (a column, as
    :func:`control.ss` reads it)."""
    B = as_float_array("plant", plant)
    if B.ndim == 1:
        B = B.reshape(-1, 1)
    return _shaped_matrix("plant", B)
