"""``python -m robustlmi.derivations``: run the checks (see :mod:`robustlmi.derivations.cli`)."""

from .cli import main

raise SystemExit(main())
