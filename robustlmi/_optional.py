"""Optional dependencies: import them, or say which command installs them.

The core library needs only its required dependencies. The studies, the figures and the
simglucose bridge need extras; an entry point that lacks one stops with an :class:`ImportError`
that names the extra and the command that installs it, not a bare ``ModuleNotFoundError``.
"""

from __future__ import annotations

import importlib
from types import ModuleType

__all__ = ["EXTRAS", "install_hint", "import_optional"]

#: The extra of ``pyproject.toml`` that provides each optional top-level module.
EXTRAS = {
    "joblib": "study",
    "tqdm": "study",
    "matplotlib": "plot",
    "simglucose": "simglucose",
    "dask": "cluster",
    "ray": "ray",
}


def install_hint(extra: str) -> str:
    """The command that installs one extra of robustlmi.

    Parameters
    ----------
    extra : str
        Name of the extra (``"study"``, ``"plot"``, ``"simglucose"``, ...).

    Returns
    -------
    str

    Examples
    --------
    >>> install_hint("study")
    'pip install "robustlmi[study]"'
    """
    return f'pip install "robustlmi[{extra}]"'


def import_optional(module: str, purpose: str) -> ModuleType:
    """Import an optional dependency, or raise an ImportError saying how to install it.

    Parameters
    ----------
    module : str
        Module to import (``"joblib"``, ``"matplotlib.pyplot"``, ...). Its top-level package
        must be a key of :data:`EXTRAS`.
    purpose : str
        What needs it, for the message (for example ``"the safety study"``).

    Returns
    -------
    module
        The imported module.

    Raises
    ------
    ImportError
        If the module cannot be imported; the message names the extra and the command that
        installs it.
    KeyError
        If the module's top-level package is not a known optional dependency.
    """
    top = module.split(".")[0]
    extra = EXTRAS[top]
    try:
        importlib.import_module(top)  # the distribution itself, even if a submodule is cached
        return importlib.import_module(module)
    except ImportError as exc:
        raise ImportError(
            f"{purpose} needs {module.split('.')[0]}, which is not installed: "
            f"install it with {install_hint(extra)} (or, from a checkout, "
            f'pip install -e ".[{extra}]")'
        ) from exc
