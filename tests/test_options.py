"""The option objects of the learning loop, and the deprecated flat keywords of ``learn``."""

from __future__ import annotations

import inspect
import warnings
from dataclasses import FrozenInstanceError, fields

import control
import numpy as np
import pytest

from robustlmi.critic import ROUNDING_PRECISION
from robustlmi.enums import Critic, Method, Mode
from robustlmi.exceptions import InputTypeError, InvalidInputError
from robustlmi.learning import learn
from robustlmi.options import (
    FLAT_KEYWORDS,
    OPTION_CLASSES,
    CriticOptions,
    DataOptions,
    UpdateOptions,
    field_help,
    options_from_keywords,
)
from robustlmi.simulate import PlantEnvironment

A = np.array([[0.0, 1.0], [1.0, -1.0]])
B = np.array([[0.0], [1.0]])
K0 = np.array([[3.0, 2.0]])
STARTS = np.array([[3.0, 0.0], [0.0, 3.0], [-2.0, 2.0], [2.0, 2.0]])

#: The defaults of the flat keywords of ``learn`` before the options became objects.
FLAT_DEFAULTS = dict(
    method="robust", mode="general", confidence=0.95, joint=True, quantile="normal",
    estimator="auto", covariance="auto", rounding=ROUNDING_PRECISION,
    gain_bound=None, solver=None, alpha_bound="paper", drop_saturated=True, restart=None,
    progress=False, critic="on-policy", saturation=None, gain_constraints=None, holdout=0.0,
    noise_variance=None, min_fit_pvalue=0.0, max_condition=None, max_saturated_share=1.0,
    accumulate=False, max_buffer=None, solver_options=None,
)


def _env():
    return PlantEnvironment(control.ss(A, B, np.eye(2), 0), [3.0, 0.0],
                            measurement_noise=0.001, rng=0)


def _run(**options):
    return learn(_env(), K0, np.eye(2), np.eye(1), n_iterations=2, n_intervals=5, T=0.2,
                 **options)


def test_defaults_are_the_flat_defaults_of_learn():
    assert set(FLAT_KEYWORDS) == set(FLAT_DEFAULTS)
    objects = {argument: cls() for argument, cls in OPTION_CLASSES.items()}
    for name, (argument, attribute) in FLAT_KEYWORDS.items():
        assert getattr(objects[argument], attribute) == FLAT_DEFAULTS[name], name
    assert CriticOptions().kind is Critic.ON_POLICY
    assert UpdateOptions().method is Method.ROBUST and UpdateOptions().mode is Mode.GENERAL


def test_learn_has_at_most_twelve_parameters():
    parameters = inspect.signature(learn).parameters
    assert len(parameters) <= 12, list(parameters)
    assert {"critic_options", "update_options", "data_options"} <= set(parameters)
    assert not any(p.kind is p.VAR_KEYWORD for p in parameters.values())


def test_objects_are_frozen_and_strings_become_enums():
    options = UpdateOptions(method="optimal", mode="vertex")
    assert options.method is Method.OPTIMAL and options.mode is Mode.VERTEX
    assert CriticOptions(kind="off-policy").kind is Critic.OFF_POLICY
    with pytest.raises(FrozenInstanceError):
        options.mode = "general"


@pytest.mark.parametrize(("cls", "changes", "error", "named"), [
    (CriticOptions, {"kind": "sideways"}, InvalidInputError, "CriticOptions.kind"),
    (CriticOptions, {"confidence": 1.0}, InvalidInputError, "CriticOptions.confidence"),
    (CriticOptions, {"confidence": "high"}, InputTypeError, "CriticOptions.confidence"),
    (CriticOptions, {"joint": 1}, InputTypeError, "CriticOptions.joint"),
    (CriticOptions, {"quantile": "cauchy"}, InvalidInputError, "CriticOptions.quantile"),
    (CriticOptions, {"holdout": 0.5}, InvalidInputError, "CriticOptions.holdout"),
    (CriticOptions, {"noise_variance": 0.0}, InvalidInputError, "CriticOptions.noise_variance"),
    (CriticOptions, {"min_fit_pvalue": -0.1}, InvalidInputError, "CriticOptions.min_fit_pvalue"),
    (CriticOptions, {"max_condition": float("nan")}, InvalidInputError,
     "CriticOptions.max_condition"),
    (UpdateOptions, {"method": "greedy"}, InvalidInputError, "UpdateOptions.method"),
    (UpdateOptions, {"mode": "sometimes"}, InvalidInputError, "UpdateOptions.mode"),
    (UpdateOptions, {"gain_bound": 0.0}, InvalidInputError, "UpdateOptions.gain_bound"),
    (UpdateOptions, {"solver": 3}, InputTypeError, "UpdateOptions.solver"),
    (UpdateOptions, {"alpha_bound": "loose"}, InvalidInputError, "UpdateOptions.alpha_bound"),
    (UpdateOptions, {"gain_constraints": [1, 2]}, InputTypeError,
     "UpdateOptions.gain_constraints"),
    (UpdateOptions, {"solver_options": ["tol"]}, InputTypeError, "UpdateOptions.solver_options"),
    (DataOptions, {"restart": [1.0, 0.0]}, InputTypeError, "DataOptions.restart"),
    (DataOptions, {"drop_saturated": None}, InputTypeError, "DataOptions.drop_saturated"),
    (DataOptions, {"max_saturated_share": 2.0}, InvalidInputError,
     "DataOptions.max_saturated_share"),
    (DataOptions, {"max_buffer": 2.5}, InputTypeError, "DataOptions.max_buffer"),
    (DataOptions, {"max_buffer": 0}, InvalidInputError, "DataOptions.max_buffer"),
])
def test_a_bad_field_is_refused_by_name(cls, changes, error, named):
    with pytest.raises(error, match=named.replace(".", r"\.")):
        cls(**changes)


def test_every_field_is_documented_and_has_a_help_string():
    for cls in OPTION_CLASSES.values():
        helps = field_help(cls)
        for item in fields(cls):
            assert helps.get(item.name), f"{cls.__name__}.{item.name} has no Attributes entry"
            assert "``" not in helps[item.name] and ":func:" not in helps[item.name]


def test_options_from_keywords_routes_flat_names():
    base = UpdateOptions(solver="clarabel")
    options = options_from_keywords({"mode": "frequent", "critic": "off-policy"},
                                    update_options=base)
    assert options["update_options"] == UpdateOptions(solver="clarabel", mode="frequent")
    assert options["critic_options"].kind is Critic.OFF_POLICY
    assert options["data_options"] == DataOptions()
    with pytest.raises(TypeError, match="modus"):
        options_from_keywords({"modus": "frequent"})
    with pytest.raises(TypeError, match="update_options must be a UpdateOptions"):
        options_from_keywords({}, update_options=CriticOptions())


def test_flat_keywords_still_work_with_a_deprecation_warning():
    new = _run(update_options=UpdateOptions(mode="frequent"),
               critic_options=CriticOptions(confidence=0.9),
               data_options=DataOptions(restart=lambda i: STARTS))
    with pytest.warns(DeprecationWarning) as caught:
        old = _run(mode="frequent", confidence=0.9, restart=lambda i: STARTS)
    messages = sorted(str(w.message) for w in caught)
    assert messages == [
        "learn(confidence=...) is deprecated; pass critic_options=CriticOptions(confidence=...)",
        "learn(mode=...) is deprecated; pass update_options=UpdateOptions(mode=...)",
        "learn(restart=...) is deprecated; pass data_options=DataOptions(restart=...)",
    ]
    assert all(w.filename == __file__ for w in caught)  # the warning points at the caller
    with pytest.warns(DeprecationWarning, match=r"critic_options=CriticOptions\(kind=\.\.\.\)"):
        _run(critic="on-policy", data_options=DataOptions(restart=lambda i: STARTS))
    assert len(old.records) == len(new.records) == 2
    for a, b in zip(old.records, new.records, strict=True):
        assert a.status == b.status and np.array_equal(a.K_next, b.K_next)
        assert np.array_equal(a.P_hat, b.P_hat) and np.array_equal(a.D, b.D)


def test_unknown_and_mixed_keywords_are_type_errors_naming_them():
    with pytest.raises(TypeError, match="modus"):
        _run(modus="frequent")
    with pytest.raises(TypeError, match=r"mode=.*update_options="):
        _run(mode="frequent", update_options=UpdateOptions(solver="clarabel"))
    with pytest.raises(TypeError, match="data_options must be a DataOptions"):
        _run(data_options={"restart": None})


def test_the_new_spelling_emits_no_warning():
    """A representative call with every option object, with warnings as errors: the library's
    own code path must not use a deprecated spelling."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        history = _run(
            critic_options=CriticOptions(confidence=0.9, joint=True, holdout=0.0),
            update_options=UpdateOptions(mode="frequent", alpha_bound="young",
                                         solver="clarabel", solver_options={"max_iter": 200}),
            data_options=DataOptions(restart=lambda i: STARTS, accumulate=True),
        )
    assert len(history.records) == 2 and history.n_accepted >= 1
