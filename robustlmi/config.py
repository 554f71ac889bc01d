"""Default tolerances of the library, in one place (as :mod:`control.config` has them).

:data:`defaults` maps ``"module.parameter"`` to its value. Functions read it when they are
called, so a change applies to every later call:

>>> import robustlmi
>>> robustlmi.config.set_defaults("update", alpha_tol=1e-4)
>>> robustlmi.config.defaults["update.alpha_tol"]
0.0001
>>> robustlmi.config.reset_defaults()

The keys:

``"solvers.feasibility_tol"`` (``1e-8``)
    Feasibility and gap tolerance asked of the SDP backends; every verification tolerance of
    :func:`robustlmi.robust_policy_update` scales from the tolerance a backend reports.
``"structured.gap_rtol"`` (``1e-7``)
    Relative duality gap below which the structured reduction's answer is accepted as the
    SDP optimum (:mod:`robustlmi.solvers.structured`, errata E14).
``"update.alpha_tol"`` (``1e-6``)
    A certified decay rate at or below this is not a strict decrease: no update.
``"update.verify_factor"`` (``10.0``)
    The post-solve checks (largest LMI eigenvalue, gain bound, gain constraints) accept a
    violation of this many times the backend's tolerance, scaled by the size of the entries
    (errata E9).
``"update.alpha_backoff"`` (``1e-9``)
    Relative back-off applied to the exact decay rate before it is reported.
``"update.box_eigenvalue_rtol"`` (``1e-12``)
    Rounding floor of the positive-definiteness test of the box ``P_hat ± D`` (errata E8):
    the smallest eigenvalue over the box must exceed this times ``max(1, max |P_hat|)``.
"""

from __future__ import annotations

from numbers import Real

import numpy as np

from .exceptions import InputTypeError, InvalidInputError, NonFiniteError

__all__ = ["defaults", "set_defaults", "reset_defaults"]

_FACTORY = {
    "solvers.feasibility_tol": 1e-8,
    "structured.gap_rtol": 1e-7,
    "update.alpha_tol": 1e-6,
    "update.verify_factor": 10.0,
    "update.alpha_backoff": 1e-9,
    "update.box_eigenvalue_rtol": 1e-12,
}

#: The current defaults, ``{"module.parameter": value}``; change them with :func:`set_defaults`.
defaults: dict[str, float] = dict(_FACTORY)


def set_defaults(module: str, **keywords) -> None:
    """Change the defaults of one module, checking every name before any is changed.

    Parameters
    ----------
    module : str
        The first part of the keys, e.g. ``"update"``, ``"solvers"`` or ``"structured"``.
    **keywords : float
        ``parameter=value`` for the keys ``"module.parameter"`` of :data:`defaults`. Values
        must be finite and non-negative.

    Returns
    -------
    None

    Raises
    ------
    InvalidInputError
        For an unknown module or key (named in the message, with the known ones), or a
        negative value.
    InputTypeError
        For a value that is not a real number.
    NonFiniteError
        For NaN or infinity.

    Examples
    --------
    >>> set_defaults("structured", gap_rtol=1e-6)
    >>> defaults["structured.gap_rtol"]
    1e-06
    >>> set_defaults("update", alpha_tolerance=1e-3)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    robustlmi.exceptions.InvalidInputError: unknown default 'update.alpha_tolerance'; ...
    >>> reset_defaults()
    """
    known = sorted(key for key in _FACTORY if key.split(".")[0] == module)
    if not known:
        modules = sorted({key.split(".")[0] for key in _FACTORY})
        raise InvalidInputError(f"unknown module {module!r} for set_defaults; known: {modules}")
    values = {}
    for name, value in keywords.items():
        key = f"{module}.{name}"
        if key not in _FACTORY:
            raise InvalidInputError(f"unknown default {key!r}; {module!r} has {known}")
        values[key] = _as_default(key, value)
    defaults.update(values)


def reset_defaults(module: str | None = None) -> None:
    """Restore the defaults the library ships with.

    Parameters
    ----------
    module : str, optional
        Restore only the keys of this module; default all.

    Returns
    -------
    None

    Raises
    ------
    InvalidInputError
        For an unknown module.

    Examples
    --------
    >>> set_defaults("update", alpha_tol=0.5)
    >>> reset_defaults("update")
    >>> defaults["update.alpha_tol"]
    1e-06
    """
    keys = [key for key in _FACTORY if module is None or key.split(".")[0] == module]
    if not keys:
        raise InvalidInputError(f"unknown module {module!r} for reset_defaults")
    defaults.update({key: _FACTORY[key] for key in keys})


def _as_default(key: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (Real, np.floating, np.integer)):
        raise InputTypeError(f"{key} must be a real number, got {type(value).__name__}")
    number = float(value)
    if not np.isfinite(number):
        raise NonFiniteError(f"{key} must be finite, got {number}")
    if number < 0:
        raise InvalidInputError(f"{key} must be >= 0, got {number}")
    return number
