"""Argument checking shared by the public functions (private module).

Every check names the argument it rejects, so that an error message tells the user what to fix,
and runs before any work is done. The checks are cheap (a pass over each array, no
decomposition), so that they cost nothing on the hot path of
:func:`robustlmi.robust_policy_update`.

Limits:

* :data:`MAX_MAGNITUDE`: the entries of an array argument, and a positive scalar, must not exceed
  ``1e50`` in magnitude. The methods form squares and products of the entries (the critic's
  quadratic basis and its Gram matrix, ``P B K`` and ``gain_bound**2`` in the LMIs), which
  overflow long before the largest float; beyond this limit the answer would be an overflow, a
  raw ``OverflowError`` or a wrong rank, so the argument is refused with the advice to rescale.
* complex and string arrays are refused (``numpy`` would drop the imaginary part, or parse the
  strings, without a word).
"""

from __future__ import annotations

import math
from numbers import Integral, Real

import numpy as np

from .exceptions import InputTypeError, InvalidInputError, NonFiniteError, ShapeError

__all__ = [
    "MAX_MAGNITUDE",
    "as_float_array",
    "as_matrix",
    "as_symmetric",
    "as_positive_scalar",
    "as_real",
    "as_count",
    "as_choice",
    "as_flag",
    "as_generator",
    "as_seed",
    "as_callable",
    "check_actuated",
    "check_allocation",
    "input_matrix",
]

#: Largest magnitude accepted for an entry of an array argument or a positive scalar.
MAX_MAGNITUDE = 1e50


def _too_large(name: str, peak: float, *, scalar: bool = False) -> InvalidInputError:
    what = f"{name} = {peak:.3g} is" if scalar else f"{name} has entries of magnitude up to " \
        f"{peak:.3g},"
    return InvalidInputError(
        f"{what} above the {MAX_MAGNITUDE:g} the library computes with (squares and products "
        "overflow); rescale the units of the state or the input (the cost weights Q and R "
        "with them)")


def as_float_array(name: str, value, *, ndim: int | None = None) -> np.ndarray:
    """Convert ``value`` to a finite real float array, naming ``name`` in any error.

    Complex arrays (whose imaginary part a float conversion drops), string arrays (which it
    would parse), NaN, infinity and entries above :data:`MAX_MAGNITUDE` are refused.
    """
    if isinstance(value, (str, bytes)) or value is None:
        raise InputTypeError(f"{name} must be a numeric array, got {type(value).__name__}")
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise InputTypeError(f"{name} must be a numeric array: {exc}") from None
    kind = raw.dtype.kind
    if kind == "c":
        raise InputTypeError(f"{name} must be real, got a complex array (dtype {raw.dtype}); "
                             "its imaginary part would be lost")
    if kind not in "biufO":
        raise InputTypeError(f"{name} must be a numeric array, got dtype {raw.dtype}")
    try:
        array = np.array(raw, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputTypeError(f"{name} must be a numeric array: {exc}") from None
    if ndim is not None and array.ndim != ndim:
        raise ShapeError(f"{name} must be {ndim}-dimensional, got shape {array.shape}")
    if array.size:
        # NaN propagates through the maximum, so one comparison screens every entry
        peak = float(np.abs(array).max())
        if not peak <= MAX_MAGNITUDE:
            if not np.isfinite(array).all():
                raise NonFiniteError(f"{name} contains NaN or infinite entries")
            raise _too_large(name, peak)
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
    """A finite real scalar ``> 0`` (or ``>= 0`` with ``allow_zero``), at most
    :data:`MAX_MAGNITUDE`."""
    if isinstance(value, bool) or not isinstance(value, (Real, np.floating, np.integer)):
        raise InputTypeError(f"{name} must be a real number, got {type(value).__name__}")
    number = float(value)
    if not np.isfinite(number):
        raise NonFiniteError(f"{name} must be finite, got {number}")
    if number < 0 or (number == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise InvalidInputError(f"{name} must be {bound}, got {number}")
    if number > MAX_MAGNITUDE:
        raise _too_large(name, number, scalar=True)
    return number


def as_real(name: str, value, *, low: float = -math.inf, high: float = math.inf,
            closed: str = "[]", optional: bool = False) -> float | None:
    """A real number in the interval from ``low`` to ``high``; ``closed`` says which ends count
    (``"[]"``, ``"(]"``, ``"[)"`` or ``"()"``). ``None`` passes when ``optional``.

    A string such as ``"0.95"`` is a type error, not a number: nothing is parsed.
    """
    if value is None and optional:
        return None
    if isinstance(value, bool) or not isinstance(value, (Real, np.floating, np.integer)):
        wanted = "a real number or None" if optional else "a real number"
        raise InputTypeError(f"{name} must be {wanted}, got {value!r}")
    number = float(value)
    above = number >= low if closed[0] == "[" else number > low
    below = number <= high if closed[1] == "]" else number < high
    if not (above and below and not math.isnan(number)):
        raise InvalidInputError(f"{name} must lie in {closed[0]}{low:g}, {high:g}{closed[1]}, "
                                f"got {value!r}")
    return number


def as_count(name: str, value, *, minimum: int = 1, optional: bool = False) -> int | None:
    """An integer ``>= minimum`` (a ``bool``, a float such as ``2.5`` or ``3.0`` and a string
    are type errors: a count is never rounded). ``None`` passes when ``optional``."""
    if value is None and optional:
        return None
    if isinstance(value, bool) or not isinstance(value, (Integral, np.integer)):
        wanted = "an integer or None" if optional else "an integer"
        raise InputTypeError(f"{name} must be {wanted}, got {value!r}")
    number = int(value)
    if number < minimum:
        raise InvalidInputError(f"{name} must be >= {minimum}, got {number}")
    return number


def as_choice(name: str, value, choices) -> str:
    """``value`` if it is one of ``choices`` (strings), else an error listing them."""
    if not isinstance(value, str) or value not in choices:
        raise InvalidInputError(f"{name} must be one of {tuple(choices)}, got {value!r}")
    return value


def as_flag(name: str, value) -> bool:
    """A ``bool`` (or ``numpy.bool_``); ``0``, ``1`` and strings are refused."""
    if type(value).__name__ not in ("bool", "bool_"):
        raise InputTypeError(f"{name} must be a bool, got {value!r}")
    return bool(value)


def as_seed(name: str, value, *, optional: bool = True) -> int | None:
    """A seed for :func:`numpy.random.default_rng`: a non-negative integer (or None)."""
    if value is None and optional:
        return None
    if isinstance(value, bool) or not isinstance(value, (Integral, np.integer)):
        raise InputTypeError(f"{name} must be a non-negative integer seed"
                             f"{' or None' if optional else ''}, got {value!r}")
    if int(value) < 0:
        raise InvalidInputError(f"{name} must be a non-negative integer seed, got {value}")
    return int(value)


def as_generator(name: str, value) -> np.random.Generator:
    """A :class:`numpy.random.Generator` from ``None``, a seed (non-negative integer), a
    :class:`numpy.random.SeedSequence` or a generator (returned as it is)."""
    if isinstance(value, np.random.Generator):
        return value
    if isinstance(value, np.random.SeedSequence):
        return np.random.default_rng(value)
    if value is not None and (isinstance(value, bool)
                              or not isinstance(value, (Integral, np.integer))):
        raise InputTypeError(f"{name} must be None, a non-negative integer seed or a "
                             f"numpy.random.Generator, got {type(value).__name__}")
    return np.random.default_rng(as_seed(name, value))


def as_callable(name: str, value, *, optional: bool = False, signature: str = ""):
    """``value`` if it is callable (or None when ``optional``)."""
    if value is None and optional:
        return None
    if not callable(value):
        wanted = f"a callable {signature}".rstrip() + (" or None" if optional else "")
        raise InputTypeError(f"{name} must be {wanted}, got {type(value).__name__}")
    return value


def check_actuated(name: str, B: np.ndarray) -> np.ndarray:
    """``B`` if none of its columns is zero.

    A zero column is an input that acts on no state: no gain for it can be learned, and an
    update would "certify" any row of ``K`` for it (with ``B = 0``, ``K = 0``), since the
    closed loop does not depend on it. Rank-deficient ``B`` with nonzero columns (redundant
    inputs) is accepted: the update handles it.
    """
    dead = np.flatnonzero(~B.any(axis=0))
    if dead.size:
        which = "B = 0" if dead.size == B.shape[1] else f"column(s) {dead.tolist()} of B are zero"
        raise InvalidInputError(
            f"{name}: {which}: such inputs act on no state, so no gain for them can be learned "
            "or certified (every gain would pass); drop those inputs")
    return B


def check_allocation(name: str, count: int, item_bytes: int, limit: float, *,
                     what: str, limit_name: str) -> None:
    """Refuse, before allocating, ``count`` items of ``item_bytes`` above ``limit`` bytes.

    The message names the argument that sets ``count`` and the limit that can be raised.
    """
    needed = float(count) * float(item_bytes)
    if needed > limit:
        raise InvalidInputError(
            f"{name} = {count} would need {_bytes(needed)} for {what}, above "
            f"{limit_name} = {_bytes(limit)}; collect in smaller pieces or raise {limit_name}")


def _bytes(size: float) -> str:
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if size >= scale:
            return f"{size / scale:.3g} {unit}"
    return f"{size:.0f} B"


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
