"""Bundled plant models.

* :mod:`robustlmi.models.glucose` — the paper's glucose–insulin model (Section 2.4), its noise
  cases, meals, environment for integral RL and clinical metrics.
"""

from . import glucose

__all__ = ["glucose"]
