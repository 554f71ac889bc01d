"""The registry: every check of the section modules, in paper order.

:data:`CHECKS` is the ordered tuple of registered checks, :func:`get_check` looks one up and
:func:`run_all` runs them. The order is that of :data:`SECTIONS` (one module per lemma,
theorem or group of errata), then the order of the checks within each module.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterable

from .framework import _REGISTRY, Check, CheckResult

__all__ = ["CHECKS", "SECTIONS", "get_check", "run_all"]

#: The modules of the checks, in the order of the paper (then the errata and extensions).
SECTIONS: tuple[str, ...] = (
    "lemma1",
    "lemma2",
    "beta",
    "theorem1",
    "lemma3",
    "theorem2",
    "alpha_bounds",
    "completing_square",
    "critic_errata",
    "glucose_sign",
    "saturation",
    "vertex_mode",
    "entrywise_mode",
    "direct_design",
)


def _collect() -> tuple[Check, ...]:
    """Import every section (which registers its checks) and order the checks by section.

    Within a section the checks keep the order in which they are registered (their order in
    the module), so the registry does not depend on the order in which modules import each
    other.
    """
    modules = [importlib.import_module(f"{__package__}.{name}").__name__ for name in SECTIONS]
    checks = tuple(c for mod in modules for c in _REGISTRY if c.verifier.__module__ == mod)
    if len(checks) != len(_REGISTRY):
        stray = sorted({c.verifier.__module__ for c in _REGISTRY} - set(modules))
        raise RuntimeError(f"checks registered outside the sections {SECTIONS}: {stray}")
    return checks

# --------------------------------------------------------------------------------------
# Registry access and running
# --------------------------------------------------------------------------------------

CHECKS: tuple[Check, ...] = _collect()


def get_check(name: str) -> Check:
    """Look up a registered check by name.

    Parameters
    ----------
    name : str
        Name of the check, e.g. ``"lemma2_identity"``.

    Returns
    -------
    Check

    Raises
    ------
    KeyError
        If no check has that name.

    Examples
    --------
    >>> get_check("lemma2_identity").name
    'lemma2_identity'
    """
    for check in CHECKS:
        if check.name == name:
            return check
    raise KeyError(f"unknown check {name!r}; known: {', '.join(c.name for c in CHECKS)}")


def run_all(names: Iterable[str] | None = None) -> list[CheckResult]:
    r"""Run the registered checks in registry order.

    Parameters
    ----------
    names : iterable of str, optional
        Restrict to these checks (in registry order). All checks by default.

    Returns
    -------
    list of CheckResult

    Notes
    -----
    A check passes only if every part of it is proved; for an equality that means

    .. math:: \mathrm{lhs} - \mathrm{rhs} \equiv 0 .

    References
    ----------
    Ngo & Godtliebsen (all derivations); the errata page, ``docs/errata.md``.

    Raises
    ------
    KeyError
        For a name that is not registered.

    Examples
    --------
    >>> [(r.name, r.passed) for r in run_all(["lemma2_identity"])]
    [('lemma2_identity', True)]
    """
    checks = CHECKS if names is None else tuple(get_check(n) for n in names)
    return [check.verify() for check in checks]
