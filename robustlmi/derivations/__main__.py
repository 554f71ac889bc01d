"""``python -m robustlmi.derivations``: run the checks (see :mod:`robustlmi.derivations.cli`)."""

from .cli import main

__all__: list[str] = []

if __name__ == "__main__":  # importing the module (as the layout test does) runs nothing
    raise SystemExit(main())
