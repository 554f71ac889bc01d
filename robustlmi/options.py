"""Options of the learning loop, as objects.

:func:`robustlmi.learning.learn` takes its options in three frozen dataclasses, one per part
of an iteration of Section 2.4 of the paper:

* :class:`CriticOptions`: how the critic estimates the value kernel ``P_hat ± D`` of the gain
  in force from a window of data (paper Eq. 11 as corrected by errata E1-E3), and the model
  checks that may refuse the window;
* :class:`UpdateOptions`: which actor computes the next gain (the certified update of Theorems
  1 and 2, the optimal-RL baseline, or none) and the options of its LMI;
* :class:`DataOptions`: how the windows are collected (one trajectory or episodes) and which
  intervals reach the critic (errata E15).

The defaults are those of :func:`~robustlmi.learning.learn`. Each object checks its fields
when it is made, so a misspelt or out-of-range option fails at once and names the field,
instead of turning every update into a refusal.

:func:`options_from_keywords` builds the three objects from the flat keywords that
:func:`~robustlmi.learning.learn` used to take (``mode=``, ``confidence=``, ...); applications
that keep such keywords in tables use it.
"""

from __future__ import annotations

import functools
import inspect
import math
import re
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields, replace
from numbers import Integral
from typing import Any

from ._validation import as_flag, as_real
from .critic import COVARIANCES, ESTIMATORS, PAPER_CRITIC, ROUNDING_PRECISION
from .enums import Critic, Method, Mode
from .exceptions import InputTypeError, InvalidInputError
from .lmi import ALPHA_BOUNDS, GainConstraints
from .solvers import SOLVERS

__all__ = [
    "CriticOptions",
    "UpdateOptions",
    "DataOptions",
    "OPTION_CLASSES",
    "FLAT_KEYWORDS",
    "options_from_keywords",
    "field_help",
]

#: The quantiles of the critic's confidence intervals (errata E2).
QUANTILES = ("normal", "t")


def _set(obj, name: str, value) -> None:
    object.__setattr__(obj, name, value)  # the dataclasses are frozen


def _enum(obj, name: str, enum: type) -> None:
    value = getattr(obj, name)
    try:
        _set(obj, name, enum(value))
    except ValueError:
        choices = tuple(member.value for member in enum)
        raise InvalidInputError(
            f"{type(obj).__name__}.{name} must be one of {choices}, got {value!r}"
        ) from None


def _flag(obj, name: str) -> None:
    _set(obj, name, as_flag(f"{type(obj).__name__}.{name}", getattr(obj, name)))


def _number(obj, name: str, *, optional: bool = False, low: float = -math.inf,
            high: float = math.inf, closed: str = "[]", integer: bool = False) -> None:
    """Check a real (or integer) field against an interval; ``closed`` says which ends count."""
    value = getattr(obj, name)
    label = f"{type(obj).__name__}.{name}"
    if value is None and optional:
        return
    if integer:
        if isinstance(value, bool) or not isinstance(value, Integral):
            raise InputTypeError(f"{label} must be an integer{' or None' if optional else ''}, "
                                 f"got {value!r}")
        value = int(value)
        if not low <= value <= high:
            raise InvalidInputError(f"{label} must lie in {closed[0]}{low:g}, {high:g}"
                                    f"{closed[1]}, got {value!r}")
        _set(obj, name, value)
        return
    _set(obj, name, as_real(label, value, low=low, high=high, closed=closed, optional=optional))


@dataclass(frozen=True)
class CriticOptions:
    """Options of the critic: the estimate ``P_hat ± D`` of the value kernel, and its checks.

    Attributes
    ----------
    kind : Critic, default "on-policy"
        IRL critic: the paper's on-policy one, or the off-policy one with the known ``B``,
        valid under saturation and probing. ``"on-policy"`` fits the intervals whose input
        was exactly ``-K x`` (:func:`robustlmi.critic.fit_value_function`); ``"off-policy"``
        fits any applied input and needs the recorded integrals
        (:func:`robustlmi.offpolicy.fit_value_function_offpolicy`). Its flat keyword is
        ``critic``.
    confidence : float, default 0.95
        Confidence level of the box ``P_hat ± D`` (errata E2).
    joint : bool, default True
        Bonferroni (joint) box, which covers the whole kernel at ``confidence``; False gives
        the paper's per-coefficient intervals.
    quantile : {"normal", "t"}, default "normal"
        Quantile of the intervals: the paper's normal one, or Student's t.
    estimator : {"auto", "iv", "ols"}, default "auto"
        Instrumental variables on chained rows, or the paper's least squares (errata E20).
        See :func:`robustlmi.critic.fit_value_function`.
    covariance : {"auto", "ols", "cluster", "hac", "jackknife", "bootstrap"}, default "auto"
        Covariance of the coefficients behind the radii; ``"auto"`` is the delete-one-block
        jackknife.
    rounding : float, default ``ROUNDING_PRECISION``
        Relative precision of the data behind the rounding floor (errata E21); 0 switches
        it off.
    holdout : float, default 0.0
        Share of each window held out for the lack-of-fit test, in ``[0, 0.5)``.
    noise_variance : float or None, default None
        Known noise variance of each interval's cost, for the residual-variance test.
    min_fit_pvalue : float, default 0.0
        Refuse the update (``status="lack_of_fit"``) when the held-out or residual-variance
        p-value is below this; 0 switches the check off.
    max_condition : float or None, default None
        Refuse (``status="critic_refused"``) when the regressor's condition number exceeds
        this.

    Examples
    --------
    >>> CriticOptions(kind="off-policy", holdout=0.3).kind
    <Critic.OFF_POLICY: 'off-policy'>
    >>> CriticOptions.paper().estimator, CriticOptions.paper().joint
    ('ols', False)
    >>> CriticOptions(confidence=1.5)
    Traceback (most recent call last):
    ...
    robustlmi.exceptions.InvalidInputError: CriticOptions.confidence must lie in (0, 1), got 1.5
    """

    kind: Critic = field(default=Critic.ON_POLICY, metadata={"flat": "critic"})
    confidence: float = 0.95
    joint: bool = True
    quantile: str = field(default="normal", metadata={"choices": QUANTILES})
    estimator: str = field(default="auto", metadata={"choices": ESTIMATORS})
    covariance: str = field(default="auto", metadata={"choices": COVARIANCES})
    rounding: float = ROUNDING_PRECISION
    holdout: float = 0.0
    noise_variance: float | None = None
    min_fit_pvalue: float = 0.0
    max_condition: float | None = None

    def __post_init__(self) -> None:
        _enum(self, "kind", Critic)
        _number(self, "confidence", low=0.0, high=1.0, closed="()")
        _flag(self, "joint")
        for name, choices in (("quantile", QUANTILES), ("estimator", ESTIMATORS),
                              ("covariance", COVARIANCES)):
            if getattr(self, name) not in choices:
                raise InvalidInputError(f"CriticOptions.{name} must be one of {choices}, got "
                                        f"{getattr(self, name)!r}")
        _number(self, "rounding", low=0.0, high=1.0, closed="[)")
        _number(self, "holdout", low=0.0, high=0.5, closed="[)")
        _number(self, "noise_variance", optional=True, low=0.0, closed="(]")
        _number(self, "min_fit_pvalue", low=0.0, high=1.0)
        _number(self, "max_condition", optional=True, low=0.0, closed="(]")

    @classmethod
    def paper(cls, **overrides) -> CriticOptions:
        """The paper's critic: least squares, ``tau_j sigma2`` errors, per-coefficient
        intervals, no rounding floor (:data:`robustlmi.critic.PAPER_CRITIC`); ``overrides``
        set other fields."""
        return cls(**{**PAPER_CRITIC, **overrides})

    def fit_keywords(self) -> dict:
        """The keywords of :func:`robustlmi.critic.fit_value_function` these options set."""
        return dict(confidence=self.confidence, joint=self.joint, quantile=self.quantile,
                    estimator=self.estimator, covariance=self.covariance,
                    rounding=self.rounding, max_condition=self.max_condition,
                    holdout=self.holdout, noise_variance=self.noise_variance)


@dataclass(frozen=True)
class UpdateOptions:
    """Options of the actor: the update rule and the options of its LMI.

    Attributes
    ----------
    method : Method, default "robust"
        Update rule: certified robust RL, the optimal-RL baseline, or none. ``"robust"``: the
        certified update :func:`robustlmi.robust_policy_update` (Theorems 1
        and 2); ``"optimal"``: the optimal-RL baseline :func:`robustlmi.optimal_policy_update`;
        ``"fixed"``: keep the initial gain (the critic still runs, for diagnostics);
        ``"direct"``: the direct design :func:`robustlmi.direct_policy_update` on each window
        (``A`` identified at the critic's ``confidence``; ``saturation``, ``gain_bound`` and
        ``solver_options`` of the direct design apply, ``mode``, ``solver`` and
        ``alpha_bound`` do not, and ``gain_constraints`` must be None).
    mode : Mode, default "general"
        Robust update mode: ``"general"`` (Theorem 1), ``"frequent"`` (Theorem 2, local to the
        orthant of the state, errata E10) or ``"vertex"``.
    gain_bound : float or None, default None
        Bound on ``||K_{i+1}||_2`` (errata E6). None fixes it for the whole run at the first
        critic estimate, to :func:`robustlmi.update.default_gain_bound` of ``K0``.
    solver : str or None, default None
        Backend of the LMI (``"structured"``, ``"clarabel"``, ``"picos"``); None picks one.
    alpha_bound : {"paper", "young", "tight"}, default "paper"
        Bound on the ``alpha dP`` term of the LMI.
    saturation : tuple or None, default None
        Input limits ``(lower, upper)`` (or a mask of the saturating inputs): the certificate
        then holds for the saturated loop (errata E15).
    gain_constraints : GainConstraints, dict or None, default None
        Linear constraints on the next gain.
    solver_options : dict or None, default None
        Passed to the backend of every robust update (``max_iter``, ``tol``, ...).

    Examples
    --------
    >>> UpdateOptions(mode="frequent").mode
    <Mode.FREQUENT: 'frequent'>
    >>> UpdateOptions(method="greedy")
    Traceback (most recent call last):
    ...
    robustlmi.exceptions.InvalidInputError: UpdateOptions.method must be one of ('robust', \
'optimal', 'fixed', 'direct'), got 'greedy'
    """

    method: Method = Method.ROBUST
    mode: Mode = Mode.GENERAL
    gain_bound: float | None = None
    solver: str | None = None
    alpha_bound: str = field(default="paper", metadata={"choices": ALPHA_BOUNDS})
    saturation: Any = None
    gain_constraints: GainConstraints | Mapping | None = None
    solver_options: Mapping | None = None

    def __post_init__(self) -> None:
        _enum(self, "method", Method)
        _enum(self, "mode", Mode)
        _number(self, "gain_bound", optional=True, low=0.0, closed="(]")
        if self.solver is not None and not isinstance(self.solver, str):
            raise InputTypeError(f"UpdateOptions.solver must be a str or None, got "
                                 f"{self.solver!r}")
        if self.solver is not None and self.solver not in SOLVERS:
            # a misspelt backend fails here, not as a refusal at every update
            raise InvalidInputError(f"UpdateOptions.solver must be one of {sorted(SOLVERS)} "
                                    f"or None, got {self.solver!r}")
        if self.alpha_bound not in ALPHA_BOUNDS:
            raise InvalidInputError(f"UpdateOptions.alpha_bound must be one of {ALPHA_BOUNDS}, "
                                    f"got {self.alpha_bound!r}")
        if not isinstance(self.gain_constraints, (GainConstraints, Mapping, type(None))):
            raise InputTypeError("UpdateOptions.gain_constraints must be a GainConstraints, a "
                                 f"dict or None, got {type(self.gain_constraints).__name__}")
        if self.solver_options is not None:
            if not isinstance(self.solver_options, Mapping):
                raise InputTypeError("UpdateOptions.solver_options must be a dict or None, got "
                                     f"{type(self.solver_options).__name__}")
            _set(self, "solver_options", dict(self.solver_options))  # a copy: frozen means it

    def actor_keywords(self) -> dict:
        """The keywords of :func:`robustlmi.robust_policy_update` that these options set.

        Returns
        -------
        dict
            ``gain_bound, solver, alpha_bound, saturation, gain_constraints, solver_options``
            (the ``mode`` is left to the caller: a frequent-mode fallback is general).

        Examples
        --------
        >>> sorted(UpdateOptions().actor_keywords())[:2]
        ['alpha_bound', 'gain_bound']
        """
        return dict(gain_bound=self.gain_bound, solver=self.solver,
                    alpha_bound=self.alpha_bound, saturation=self.saturation,
                    gain_constraints=self.gain_constraints, solver_options=self.solver_options)


@dataclass(frozen=True)
class DataOptions:
    """Options of the data: how each window is collected and which intervals reach the critic.

    Attributes
    ----------
    restart : callable or None, default None
        Episodic learning: ``restart(iteration)`` returns one initial state ``(n,)`` or several
        ``(r, n)``; the window then runs ``n_intervals`` intervals from each, after
        ``env.reset(x0)``. None: one continuing trajectory.
    drop_saturated : bool, default True
        Leave out of the on-policy critic the intervals in which the applied input differed
        from ``-K x``: they do not satisfy its Bellman equation (errata E15).
    max_saturated_share : float, default 1.0
        On-policy critic: refuse (``status="saturation_share"``) a window in which a larger
        share of the intervals saturated; 1 only drops them.
    accumulate : bool, default False
        Keep the intervals collected under the same gain across windows, and fit the critic
        on all of them, until the gain changes (a data buffer).
    max_buffer : int or None, default None
        Largest number of buffered intervals, oldest dropped first; None is
        ``10 * n_intervals``.
    progress : bool, default False
        Show a tqdm progress bar over the iterations.

    Examples
    --------
    >>> DataOptions(accumulate=True, max_buffer=40).max_buffer
    40
    >>> DataOptions(max_buffer=0)
    Traceback (most recent call last):
    ...
    robustlmi.exceptions.InvalidInputError: DataOptions.max_buffer must lie in [1, inf], got 0
    """

    restart: Callable | None = None
    drop_saturated: bool = True
    max_saturated_share: float = 1.0
    accumulate: bool = False
    max_buffer: int | None = None
    progress: bool = False

    def __post_init__(self) -> None:
        if self.restart is not None and not callable(self.restart):
            raise InputTypeError(f"DataOptions.restart must be callable or None, got "
                                 f"{type(self.restart).__name__}")
        _flag(self, "drop_saturated")
        _number(self, "max_saturated_share", low=0.0, high=1.0)
        _flag(self, "accumulate")
        _number(self, "max_buffer", optional=True, low=1, integer=True)
        _flag(self, "progress")


#: The option classes, by the keyword of :func:`~robustlmi.learning.learn` that takes each.
OPTION_CLASSES: dict[str, type] = {
    "critic_options": CriticOptions,
    "update_options": UpdateOptions,
    "data_options": DataOptions,
}

#: Where each flat keyword lives: ``name -> (keyword of learn, field)``. A field's flat name
#: is its own, unless its metadata says otherwise (``CriticOptions.kind`` is ``critic``).
FLAT_KEYWORDS: dict[str, tuple[str, str]] = {
    item.metadata.get("flat", item.name): (argument, item.name)
    for argument, cls in OPTION_CLASSES.items()
    for item in fields(cls)
}


def options_from_keywords(keywords: Mapping[str, Any], **objects) -> dict[str, Any]:
    """The three option objects, with flat keywords applied to them.

    Parameters
    ----------
    keywords : mapping
        Flat keywords, each a key of :data:`FLAT_KEYWORDS` (``mode``, ``confidence``,
        ``critic``, ...).
    **objects : CriticOptions, UpdateOptions or DataOptions, optional
        ``critic_options=``, ``update_options=``, ``data_options=``: the objects to start
        from (None or absent: the defaults).

    Returns
    -------
    dict
        ``{"critic_options": ..., "update_options": ..., "data_options": ...}``, ready to be
        passed to :func:`~robustlmi.learning.learn` as keywords.

    Raises
    ------
    TypeError
        For a keyword that is not a flat option, naming it, or an object of the wrong class.
    InvalidInputError
        For an out-of-range value, naming its field.

    Examples
    --------
    >>> options = options_from_keywords({"mode": "frequent", "critic": "off-policy"})
    >>> options["update_options"].mode, options["critic_options"].kind
    (<Mode.FREQUENT: 'frequent'>, <Critic.OFF_POLICY: 'off-policy'>)
    """
    unknown = sorted(set(keywords) - set(FLAT_KEYWORDS))
    if unknown:
        raise InputTypeError(f"unrecognized option keyword(s): {', '.join(unknown)}")
    bad = sorted(set(objects) - set(OPTION_CLASSES))
    if bad:
        raise InputTypeError(f"unrecognized option object(s): {', '.join(bad)}")
    changes: dict[str, dict] = {argument: {} for argument in OPTION_CLASSES}
    for name, value in keywords.items():
        argument, attribute = FLAT_KEYWORDS[name]
        changes[argument][attribute] = value
    result = {}
    for argument, cls in OPTION_CLASSES.items():
        base = objects.get(argument)
        if base is None:
            base = cls()
        elif not isinstance(base, cls):
            raise InputTypeError(f"{argument} must be a {cls.__name__} or None, got "
                                 f"{type(base).__name__}")
        result[argument] = replace(base, **changes[argument]) if changes[argument] else base
    return result


def _deprecated_flat_keywords(func: Callable) -> Callable:
    """Let ``func`` take the flat keywords of :data:`FLAT_KEYWORDS` for one more release.

    Each flat keyword warns (``DeprecationWarning``, naming the new spelling) and goes into
    its option object; a flat keyword given beside that object, or an unknown keyword, is a
    ``TypeError`` naming them. The signature ``inspect`` reports is ``func``'s own.
    """
    accepted = set(inspect.signature(func).parameters)
    name = func.__name__

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        unknown = sorted(set(kwargs) - accepted - set(FLAT_KEYWORDS))
        if unknown:
            raise InputTypeError(f"{name}() got unrecognized keyword(s): {', '.join(unknown)}")
        flat = {key: kwargs.pop(key) for key in list(kwargs) if key not in accepted}
        if not flat:
            return func(*args, **kwargs)
        for key in flat:
            argument, attribute = FLAT_KEYWORDS[key]
            if kwargs.get(argument) is not None:
                raise InputTypeError(f"{name}() got both {key}= and {argument}=; put "
                                     f"{attribute} in {argument}")
            warnings.warn(f"{name}({key}=...) is deprecated; pass {argument}="
                          f"{OPTION_CLASSES[argument].__name__}({attribute}=...)",
                          DeprecationWarning, stacklevel=2)
        objects = {argument: kwargs.get(argument) for argument in OPTION_CLASSES}
        kwargs.update(options_from_keywords(flat, **objects))
        return func(*args, **kwargs)

    return wrapper


def field_help(cls: type) -> dict[str, str]:
    """The first sentence of each field's entry in the Attributes section of ``cls``.

    Command-line tools take their help strings from here, so that a flag and the attribute
    it sets are documented once.

    Parameters
    ----------
    cls : type
        One of :data:`OPTION_CLASSES` (or any class with a numpydoc Attributes section).

    Returns
    -------
    dict
        ``{field name: help text}``: plain text (roles and literals unmarked), ending at the
        first full stop.

    Examples
    --------
    >>> field_help(CriticOptions)["estimator"]
    "Instrumental variables on chained rows, or the paper's least squares (errata E20)"
    """
    text = inspect.getdoc(cls) or ""
    section = re.search(r"^Attributes\n-+\n(.*?)(?:\n\n[A-Z]\w+\n-+\n|\Z)", text, re.S | re.M)
    found: dict[str, str] = {}
    if section is None:
        return found
    for match in re.finditer(r"^(\w+) : [^\n]*\n((?:    [^\n]*\n?)*)", section.group(1), re.M):
        words = " ".join(match.group(2).split())
        words = re.sub(r":\w+:`~?([^`]+)`", r"\1", words).replace("``", "")
        first = re.split(r"(?<=[a-z0-9)\]'\"])\. ", words + " ", maxsplit=1)[0].strip()
        found[match.group(1)] = first.rstrip(".")
    return found
