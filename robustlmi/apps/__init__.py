"""Applications built on robustlmi: the studies, the glucose command line and the simglucose
bridge.

The core library (everything in :mod:`robustlmi` outside this package) never imports these
modules; they use its public functions as any user would, and their extra dependencies come
from the extras of ``pyproject.toml`` (``study``, ``plot``, ``simglucose``).

* :mod:`robustlmi.apps.glucose_study` — scenarios and controllers of the paper's glucose study;
  :mod:`~robustlmi.apps.glucose_plots` its figures; :mod:`~robustlmi.apps.glucose_cli` the
  ``robustlmi-glucose`` command;
* :mod:`robustlmi.apps.glucose_reproduction` — the paper's Section 3 (``make demo``);
* :mod:`robustlmi.apps.glucose_learning_study` — learning with certified updates on the model;
* :mod:`robustlmi.apps.learning_demo` — robust against optimal RL on a 2-state plant;
* :mod:`robustlmi.apps.safety_study` — the Monte Carlo safety study
  (``python -m robustlmi.apps.safety_study``);
* :mod:`robustlmi.apps.simglucose_bridge` and :mod:`~robustlmi.apps.simglucose_study` — the
  learning loop on simglucose's UVA/Padova virtual patients.
"""

__all__: list[str] = []
