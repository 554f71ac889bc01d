"""robustlmi: data-driven robust control with reinforcement learning and certified LMIs.

An implementation of Ngo & Godtliebsen, *Data-Driven Robust Control Using Reinforcement
Learning*, for python-control plants ``xdot = A x + B u`` whose ``B`` is known and whose ``A``
is not. See the errata page of the docs (``docs/errata.md``, entries E1, E2, ...) for where
this library departs from the printed formulas, and why.
"""

from . import analysis, bounds, config, exceptions, intervals, lmi
from .critic import ValueFunctionEstimate, fit_value_function, quadratic_basis
from .direct import direct_policy_update
from .identification import StateMatrixEstimate, identify_state_matrix
from .intervals import IntervalMatrix, maximize, sign_pattern, worst_case_norm
from .update import PolicyUpdateResult, optimal_policy_update, robust_policy_update

__version__ = "0.1.0"

__all__ = [
    "analysis",
    "bounds",
    "config",
    "exceptions",
    "intervals",
    "lmi",
    "IntervalMatrix",
    "maximize",
    "sign_pattern",
    "worst_case_norm",
    "ValueFunctionEstimate",
    "fit_value_function",
    "quadratic_basis",
    "PolicyUpdateResult",
    "robust_policy_update",
    "optimal_policy_update",
    "direct_policy_update",
    "identify_state_matrix",
    "StateMatrixEstimate",
    "__version__",
]
