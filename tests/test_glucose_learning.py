"""Tests of learning with certified updates on the glucose model (glucose part of errata E15, E16).

The environment's off-policy integrals, the probing signal, the operating point and the clone
used for the outcome checks are tested against closed forms and exact identities; the learning
claims assert what the simulation shows with fixed seeds (see ``docs/glucose.md``, "Learning
with certified updates", and ``examples/glucose_learning_study.py`` for the full study).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from robustlmi import analysis, fit_value_function
from robustlmi.apps.glucose_study import (
    SIGN_CONSTRAINTS,
    ControllerSettings,
    gain_outcome,
    get_scenario,
    simulate,
)
from robustlmi.exceptions import InsufficientExcitationError, InvalidInputError
from robustlmi.models.glucose import (
    DEFAULT_MEALS,
    K0_AS_PRINTED,
    K0_STABILISING,
    GlucoseEnvironment,
    GlucoseParameters,
    UncertaintyCase,
    linearized_A,
)
from robustlmi.offpolicy import fit_value_function_offpolicy
from robustlmi.options import CriticOptions
from robustlmi.probing import PRBS, SumOfSinusoids

Q = np.eye(2)
R = np.eye(1)
FREQUENCIES = [0.05, 0.13, 0.31, 0.7, 1.7]
#: The glucose learning study's configuration: the off-policy critic with the paper's box
#: (what the study reproduces), sum-of-sinusoids probing of 2 µIU/mL.
LEARNING = ControllerSettings(critic_options=CriticOptions.paper(kind="off-policy"),
                              probing="sines", probing_amplitude=2.0)


def _probe(kind: str):
    if kind == "sines":
        return SumOfSinusoids(2.0, FREQUENCIES, seed=1)
    return PRBS(2.0, hold=3.0, seed=2)


def _identity_residual(data, A, B, S) -> float:
    """Relative residual of ``x_e'Sx_e - x_s'Sx_s = tr((SA + A'S) XX) + 2 tr(S B XU')``."""
    lhs = np.einsum("ki,ij,kj->k", data.x_end, S, data.x_end) - np.einsum(
        "ki,ij,kj->k", data.x_start, S, data.x_start
    )
    rhs = np.einsum("ij,kji->k", S @ A + A.T @ S, data.xx_integral) + 2 * np.einsum(
        "ij,jl,kil->k", S, B, data.xu_integral
    )
    return float(np.max(np.abs(lhs - rhs)) / np.max(np.abs(lhs)))


# ---------------------------------------------------------------------------- integrals
@pytest.mark.parametrize("action", ["deviation", "absolute"])
@pytest.mark.parametrize("kind", ["sines", "prbs"])
def test_integrals_satisfy_the_offpolicy_identity_on_the_linearised_model(action, kind):
    """Noise-free, linearised at the target: the recorded ∫xx^T and ∫xu^T (applied, saturated,
    probed input) satisfy the linear Bellman identity for *every* symmetric S to 1e-6, and the
    off-policy critic recovers the value kernel of K0; the on-policy critic does not."""
    params = GlucoseParameters(insulin_action=action)
    env = GlucoseEnvironment(params, 1, initial_bg_mg_dl=100.0, probing=_probe(kind),
                             linearised=True)
    data = env.run(K0_STABILISING, 30, 1.0, Q, R)
    assert data.has_integrals and data.probed.all() and data.saturated.any()
    A, B = linearized_A(params), params.B
    rng = np.random.default_rng(0)
    for _ in range(3):
        M = rng.standard_normal((2, 2))
        assert _identity_residual(data, A, B, M + M.T) < 1e-6
    # the cost state and the integrals agree: cost = tr(Q XX) + tr(R UU)
    cost = np.einsum("ij,kji->k", Q, data.xx_integral) + np.einsum(
        "ij,kji->k", R, data.uu_integral
    )
    np.testing.assert_allclose(cost, data.cost, rtol=1e-9)
    np.testing.assert_allclose(data.x_end[:-1], data.x_start[1:])  # one reading per instant
    P = analysis.value_kernel(A, B, K0_STABILISING, Q, R)
    est = fit_value_function_offpolicy(data.x_start, data.x_end, data.xx_integral,
                                       data.xu_integral, K0_STABILISING, Q, R, B)
    np.testing.assert_allclose(est.P_hat, P, rtol=1e-6)
    on = fit_value_function(data.x_start, data.x_end, data.cost)
    assert np.linalg.norm(on.P_hat - P) > 1e-2 * np.linalg.norm(P)


def test_the_nonlinear_insulin_action_breaks_the_identity():
    """The same check on the nonlinear plant fails by the size of the bilinear term -chi g: the
    identity test above is not passed by construction."""
    env = GlucoseEnvironment(GlucoseParameters(), 1, initial_bg_mg_dl=100.0,
                             probing=_probe("sines"))
    data = env.run(K0_STABILISING, 30, 1.0, Q, R)
    assert _identity_residual(data, linearized_A(env.params), env.B, np.eye(2)) > 1e-3


def test_integrals_use_the_measured_glucose_held_over_each_noise_step():
    """Documented choice: the integrals use the measured state the controller feeds back, so
    ∫g_meas = ∫g + v T per one-minute interval; ``integral_state="true"`` drops the v."""
    envs = {s: GlucoseEnvironment(GlucoseParameters(), 4, seed=3, integral_state=s)
            for s in ("measured", "true")}
    data = {s: e.run(K0_STABILISING, 40, 1.0, Q, R) for s, e in envs.items()}
    # the same loop, to the integrator's tolerance (the extra integrals change its steps)
    np.testing.assert_allclose(data["measured"].x_end, data["true"].x_end, rtol=1e-6,
                               atol=1e-7)
    v = np.array([envs["true"].noise_at(t)[1] for t in data["true"].t_start])
    diff = data["measured"].x_integral[:, 0] - data["true"].x_integral[:, 0]
    np.testing.assert_allclose(diff, v * 1.0, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(data["measured"].xx_integral[:, 1, 1],
                               data["true"].xx_integral[:, 1, 1], rtol=1e-6)


def test_operating_point_records_the_shifted_data_exactly():
    """With an operating point the controller's state and integrals are those of
    ``IRLData.shifted``; with ``u_op > 0`` the input limits become ``(-u_op, inf)``."""
    c = np.array([5.0, 0.002])
    zero = np.zeros((1, 2))  # the same applied input in both: u = max(0, p)
    plain = GlucoseEnvironment(GlucoseParameters(), 1, initial_bg_mg_dl=150.0,
                               probing=_probe("sines"))
    moved = GlucoseEnvironment(GlucoseParameters(), 1, initial_bg_mg_dl=150.0,
                               probing=_probe("sines"), operating_point=(*c, 0.0))
    a = plain.run(zero, 12, 1.0, Q, R).shifted(c)
    b = moved.run(zero, 12, 1.0, Q, R)
    # equal to the integrator's tolerance (atol 1e-7 on g; the two runs step differently)
    for name in ("x_start", "x_end", "xx_integral", "xu_integral", "x_integral"):
        np.testing.assert_allclose(getattr(b, name), getattr(a, name), rtol=1e-6, atol=1e-6)
    env = GlucoseEnvironment(GlucoseParameters(), 1, operating_point=(0.0, 0.0, 0.5))
    assert env.input_limits == (-0.5, np.inf)
    data = env.run(np.array([[0.01, 0.0]]), 5, 1.0, Q, R)  # 0.5 - 0.01 g < 0 at 290 mg/dL
    assert data.saturated.any() and np.all(data.u_applied >= -0.5 - 1e-12)
    with pytest.raises(InvalidInputError):
        GlucoseEnvironment(operating_point=(0.0, 0.0, -1.0))


def test_probing_is_bounded_clipped_and_flagged():
    env = GlucoseEnvironment(probing=lambda t: 5.0 * np.sin(t), probing_bound=1.0)
    values = np.array([env.probe(t) for t in np.linspace(0, 20, 400)])
    assert np.max(np.abs(values)) == pytest.approx(1.0)
    np.testing.assert_allclose(values, np.clip(5.0 * np.sin(np.linspace(0, 20, 400)), -1, 1))
    with pytest.raises(InvalidInputError):
        GlucoseEnvironment(probing=lambda t: 0.0)  # no amplitude and no bound
    with pytest.raises(InvalidInputError):
        GlucoseEnvironment(probing=_probe("sines"), probing_bound=-1.0)
    assert not GlucoseEnvironment().run(K0_STABILISING, 2, 1.0, Q, R).probed.any()
    sines = GlucoseEnvironment(probing=_probe("sines"))
    assert all(abs(sines.probe(t)) <= 2.0 for t in np.linspace(0, 300, 900))


def test_clone_continues_the_same_noise_and_meals():
    env = GlucoseEnvironment(GlucoseParameters(), 4, DEFAULT_MEALS, seed=5)
    env.run(K0_STABILISING, 50, 1.0, Q, R)
    twin = env.clone()
    a, b = env.run(K0_STABILISING, 30, 1.0, Q, R), twin.run(K0_STABILISING, 30, 1.0, Q, R)
    np.testing.assert_array_equal(a.x_end, b.x_end)
    calm = env.clone(disturbances=False)
    assert calm.noise_at(env.time() + 3.0) == (0.0, 0.0)
    assert calm.meal_rate(DEFAULT_MEALS[1][0] + 1.0) == 0.0  # later meals are cancelled


# ---------------------------------------------------------------------------- settings
def test_controller_defaults_certify_saturation_and_impose_the_signs():
    d = ControllerSettings()
    assert d.saturation_for("robust") and d.signs_for("robust-frequent")
    assert not d.saturation_for("optimal") and not d.signs_for("fixed")
    off = ControllerSettings(saturation_certificate=False, sign_constraints=False)
    assert not off.saturation_for("robust") and not off.signs_for("robust")
    assert SIGN_CONSTRAINTS.violation(K0_STABILISING) <= 0
    assert SIGN_CONSTRAINTS.violation(K0_AS_PRINTED) > 0  # the printed reading has both wrong
    with pytest.raises(InvalidInputError):
        ControllerSettings(probing="sines")  # probing needs the off-policy critic
    with pytest.raises(InvalidInputError):
        LEARNING.with_options(probing="chirp")
    with pytest.raises(InvalidInputError):
        ControllerSettings().with_options(critic="bogus")
    assert isinstance(LEARNING.probing_signal(0), SumOfSinusoids)
    assert ControllerSettings().probing_signal(0) is None


def test_settings_hold_the_core_option_objects():
    """``ControllerSettings`` holds the core's option objects, routes flat names into them, and
    sets the controller's own choices per controller in ``learn_options``."""
    from robustlmi.enums import Method, Mode
    from robustlmi.options import DataOptions, UpdateOptions

    changed = LEARNING.with_options(holdout=0.3, accumulate=True, solver="clarabel",
                                    drop_saturated=False, probing="prbs")
    assert changed.critic_options == CriticOptions.paper(kind="off-policy", holdout=0.3)
    assert changed.data_options == DataOptions(accumulate=True)
    assert changed.update_options == UpdateOptions(solver="clarabel")
    assert changed.drop_saturated is False and changed.probing == "prbs"
    frequent = changed.learn_options("robust-frequent", (0.0, np.inf))
    assert set(frequent) == {"n_intervals", "T", "critic_options", "update_options",
                             "data_options"}
    update = frequent["update_options"]
    assert update.method is Method.ROBUST and update.mode is Mode.FREQUENT
    assert update.saturation == (0.0, np.inf) and update.gain_constraints is SIGN_CONSTRAINTS
    assert update.solver == "clarabel" and frequent["data_options"].accumulate
    optimal = ControllerSettings().learn_options("optimal", (0.0, np.inf), progress=True)
    assert optimal["update_options"].method is Method.OPTIMAL
    assert optimal["update_options"].saturation is None
    assert optimal["data_options"].drop_saturated is False and optimal["data_options"].progress
    for bad in (dict(update_options=UpdateOptions(mode="vertex")),
                dict(data_options=DataOptions(drop_saturated=False)),
                dict(data_options=DataOptions(restart=lambda i: [0.0, 0.0]))):
        with pytest.raises(InvalidInputError, match="ControllerSettings"):
            ControllerSettings(**bad)
    with pytest.raises(TypeError, match="coffee"):
        ControllerSettings().with_options(coffee=True)


def test_cli_flags_are_the_fields_of_the_option_objects():
    """Every flag of the core's options is made from a field, with that field's help."""
    from robustlmi.apps.glucose_cli import build_parser, option_flags
    from robustlmi.options import field_help

    parser = build_parser()
    actions = {action.dest: action for action in parser._actions}
    for flat, (cls, item) in option_flags().items():
        action = actions[flat]
        assert action.option_strings == ["--" + flat.replace("_", "-")]
        assert action.help.startswith(field_help(cls)[item.name].replace("%", "%%"))
    for flag in ("critic", "confidence", "joint", "gain_bound", "holdout", "accumulate",
                 "max_buffer", "noise_variance", "min_fit_pvalue", "max_condition",
                 "max_saturated_share"):
        assert flag in option_flags()
    args = parser.parse_args(["--joint", "--gain-bound", "40", "--critic", "off-policy",
                              "--alpha-bound", "tight"])
    assert (args.joint, args.gain_bound, args.critic, args.alpha_bound) == (
        True, 40.0, "off-policy", "tight")


# ---------------------------------------------------------------------------- outcome check
def test_gain_outcome_detects_a_destabilising_gain():
    """The next-hours check can fail: K2 < -p2 / (p3 V) is positive feedback through chi."""
    env = GlucoseEnvironment(GlucoseParameters(), 1)
    env.run(K0_STABILISING, 5, 1.0, Q, R)  # chi > 0 now
    good = gain_outcome(env, K0_STABILISING, hours=1.0)
    bad = gain_outcome(env, np.array([[-0.27, -5.0]]), hours=1.0)
    assert good["stable"] and not good["diverged"]
    assert not bad["stable"]
    assert max(bad["linearised_eigenvalues"]) > 0
    assert env.time() == 5.0  # the environment itself is never advanced


# ---------------------------------------------------------------------------- learning claims
@pytest.fixture(scope="module")
def fasting_case1():
    scenario = get_scenario("fasting", hours=1.0)
    return {mode: simulate(scenario, 1, mode, seed=0, settings=LEARNING, outcome_hours=2.0)
            for mode in ("robust", "robust-frequent")}


def test_case1_accepts_certified_updates_and_each_keeps_the_true_loop_stable(fasting_case1):
    for mode, run in fasting_case1.items():
        accepted = run.accepted
        assert accepted, mode
        checked = [o for o in run.outcomes if o["source"] == "accepted"]
        assert len(checked) == len(accepted)
        assert all(o["stable"] for o in run.outcomes)  # fallback gains included
        for record, outcome in zip(accepted, checked, strict=True):
            assert record.status == "certified" and record.decay_rate > 0
            assert SIGN_CONSTRAINTS.violation(record.K_next) <= 1e-8
            assert outcome["stable"] and not outcome["diverged"]
            assert outcome["min_bg_mg_dl"] >= 70.0
        assert run.metrics["stable"]


def test_case1_learns_general_mode_nudges_frequent_mode_moves_far(fasting_case1):
    """Measured: general-mode gains stay within 3 % of K0, frequent-mode gains shrink K2 by
    more than half (towards "no insulin", which the linear certificate finds best in the
    deviation reading)."""
    _, general = fasting_case1["robust"].gain_history()
    _, frequent = fasting_case1["robust-frequent"].gain_history()
    k0 = K0_STABILISING.ravel()
    assert not np.allclose(general[-1], k0, rtol=1e-3)  # it learns ...
    assert np.allclose(general, k0, rtol=3e-2)  # ... a little
    assert frequent[-1, 1] < 0.5 * k0[1]


def test_frequent_mode_fallback_gains_are_checked_too():
    """Case 2: the noisy measurement leaves the frequent-mode orthant; the general-mode fallback
    gain the loop switches to is checked like an accepted one."""
    run = simulate(get_scenario("fasting", hours=1.0), 2, "robust-frequent", seed=0,
                   settings=LEARNING, outcome_hours=1.0)
    fallbacks = [o for o in run.outcomes if o["source"] == "orthant fallback"]
    assert run.metrics["n_orthant_exits"] >= 1 and fallbacks
    assert all(o["stable"] and not o["diverged"] for o in run.outcomes)


def test_case4_updates_are_refused_with_the_reason_recorded():
    """Case 4 (measurement noise 1 mg/dL): no update is certified in the first hour; each refusal
    names the box or the decay rate, never a silent acceptance."""
    run = simulate(get_scenario("fasting", hours=1.0), 4, "robust", seed=0, settings=LEARNING)
    assert run.metrics["n_updates_accepted"] == 0
    assert set(run.metrics["update_status_counts"]) <= {
        "box_not_positive_definite", "decay_rate_too_small", "actor_refused"}
    assert all(r.message for r in run.records)


def test_vertex_mode_certifies_case3_where_general_mode_cannot():
    """Case 3 (process and measurement noise 0.1), first hour of fasting, same data until the
    first acceptance: general mode certifies nothing. Theorem 1 bounds dP B K_i + (.)^T by
    gamma1 K_i^T B^T B K_i + (beta^2 / gamma1) I, which is isotropic while B K_i (~72.6) acts on
    chi only, so no gamma1 serves both the chi-chi and the g-g entry (P_hat11 ~ 0.3). Vertex mode
    is exact on the box and certifies; its gains keep the true loop at rest for the next
    hours."""
    scenario = get_scenario("fasting", hours=1.0)
    general = simulate(scenario, 3, "robust", seed=0, settings=LEARNING)
    vertex = simulate(scenario, 3, "robust-vertex", seed=0, settings=LEARNING, outcome_hours=2.0)
    assert general.metrics["n_updates_accepted"] == 0
    assert vertex.accepted and all(r.mode == "vertex" for r in vertex.records)
    for record in vertex.accepted:
        assert record.status == "certified" and record.decay_rate > 0
        assert SIGN_CONSTRAINTS.violation(record.K_next) <= 1e-8
    assert vertex.outcomes and all(o["stable"] and not o["diverged"] for o in vertex.outcomes)
    assert min(o["min_bg_mg_dl"] for o in vertex.outcomes) >= 70.0


def test_deviation_reading_probe_cannot_excite_glucose_at_the_target():
    """Why probing does not help in the deviation reading: chi's effect on g vanishes at g = 0,
    so at rest the regressor has rank 1 of 3, the weak pair being (g, g)."""
    env = GlucoseEnvironment(GlucoseParameters(), 1, initial_bg_mg_dl=90.0,
                             probing=_probe("sines"), linearised=True)
    data = env.run(K0_STABILISING, 30, 1.0, Q, R)
    with pytest.raises(InsufficientExcitationError) as info:
        fit_value_function_offpolicy(data.x_start, data.x_end, data.xx_integral,
                                     data.xu_integral, K0_STABILISING, Q, R, env.B)
    assert info.value.rank == 1 and (0, 0) in info.value.weak_directions


def test_process_noise_biases_the_bellman_estimate_beyond_its_box():
    """Why cases 3-4 refuse at rest: process noise correlates with the state inside each
    interval, which the Bellman equation omits. On the linearised model (no nonlinearity) with
    process noise only, P_hat11 is far below the value kernel's and its box misses it."""
    params = GlucoseParameters(insulin_action="absolute")  # probing then excites g
    P = analysis.value_kernel(linearized_A(params), params.B, K0_STABILISING, Q, R)
    noisy = GlucoseEnvironment(params, UncertaintyCase(0, 0.1, 0.0), seed=0,
                               initial_bg_mg_dl=90.0, probing=_probe("sines"), linearised=True)
    data = noisy.run(K0_STABILISING, 200, 1.0, Q, R)
    est = fit_value_function_offpolicy(data.x_start, data.x_end, data.xx_integral,
                                       data.xu_integral, K0_STABILISING, Q, R, params.B)
    assert abs(est.P_hat[0, 0] - P[0, 0]) > est.D[0, 0]  # the box misses the truth
    assert est.P_hat[0, 0] < 0.8 * P[0, 0]


# ---------------------------------------------------------------------------- CLI and script
def test_cli_learning_flags(tmp_path, capsys):
    from robustlmi.apps.glucose_cli import main

    path = tmp_path / "m.json"
    argv = ["--hours", "0.5", "--critic", "off-policy", "--probing", "prbs",
            "--probing-amplitude", "1.5", "--outcome-hours", "0.5", "--json", str(path),
            "--no-progress"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "destabilising: 0" in out
    summary = json.loads(path.read_text())
    assert summary["settings"]["probing"] == "prbs"
    assert summary["settings"]["probing_amplitude"] == 1.5
    assert summary["settings"]["saturation_certificate"] is True
    assert summary["settings"]["sign_constraints"] is True
    assert len(summary["outcomes"]) == summary["n_updates_accepted"]
    assert main(["--probing", "sines", "--no-progress"]) == 2  # needs --critic off-policy
    assert main(["--operating-point", "1,2", "--no-progress"]) == 2


def test_learning_study_script_writes_its_summary(tmp_path):
    from robustlmi.apps import glucose_learning_study as module

    argv = ["--out", str(tmp_path), "--seeds", "1", "--cases", "1", "--scenarios", "fasting",
            "--hours", "1", "--no-variants", "--jobs", "1"]
    assert module.main(argv) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    entry = summary["aggregates"]["main|robust|1|fasting"]
    assert entry["accepted"] >= 1 and entry["all_certified"]
    assert entry["outcomes_checked"] == entry["accepted"] + entry["fallback_gains_checked"]
    assert entry["n_destabilising"] == 0
    assert "## Target: at least one certified update" in (tmp_path / "summary.md").read_text()


def test_learning_study_averages_the_meal_peaks_a_short_run_reached(tmp_path):
    """A meal day cut at 2 h reaches only the first meal (at 60 min): the other peaks are
    missing, and the aggregate averages the one both runs of the pair reached instead of
    failing on them."""
    from robustlmi.apps import glucose_learning_study as module

    specs = module.build_specs([0], [1], ["meals"], [], False, tmp_path, hours=2.0)
    rows = [module.run_one(dict(spec, outcome_hours=0.5)) for spec in specs
            if spec["controller"] in ("robust", "fixed")]
    peaks = {r["controller"]: r["metrics"]["postprandial_peaks_mg_dl"] for r in rows}
    for controller, run_peaks in peaks.items():
        first, *later = run_peaks
        assert np.isfinite(first), controller
        assert all(p is None or not np.isfinite(p) for p in later), controller
    entry = module.aggregate(rows)["main|robust|1|meals"]["metrics_vs_fixed"]
    assert entry["mean_meal_peak_mg_dl"] == {"learned": peaks["robust"][0],
                                             "fixed": peaks["fixed"][0]}


def test_meal_peaks_of_a_pair_are_compared_over_the_meals_both_reached():
    """A learned run that diverged after the first meal has peaks for it only: the pair is
    compared on that meal, not the learned run's one meal against the fixed run's three."""
    from robustlmi.apps.glucose_learning_study import _mean_peaks

    assert _mean_peaks([130.0, float("nan"), None], [125.0, 140.0, 150.0]) == (130.0, 125.0)
    assert _mean_peaks([130.0, 160.0], [120.0, 150.0]) == (145.0, 135.0)
    assert _mean_peaks([None, None], [120.0, 150.0]) == (None, None)


# ---------------------------------------------------------------------------- direct design
def test_x_integral_and_u_applied_match_an_independent_quadrature():
    """The environment's ``∫x dt`` and mean applied input (the data equation of the direct
    design, errata E23) against the model integrated independently: the nonlinear ``[g, chi]``
    equations (38)-(41) without meals or noise (case 1), ``u = max(0, -K x)``, by DOP853 at
    rtol 1e-12 and adaptive quadrature of its dense output. The window saturates, so the kink
    of the input is inside the check."""
    from scipy.integrate import quad, solve_ivp

    p = GlucoseParameters()
    K = K0_STABILISING
    env = GlucoseEnvironment(p, 1, initial_bg_mg_dl=290.0, seed=0)
    data = env.run(K, 30, 1.0, Q, R)
    assert data.saturated.any()

    def u_of(y):
        return max(0.0, -(K[0, 0] * y[0] + K[0, 1] * y[1]))

    def rhs(_t, y):
        g, chi = y
        return [-p.p1 * g - chi * g, -p.p2 * chi + p.insulin_gain * u_of(y)]

    sol = solve_ivp(rhs, (0.0, 30.0), [290.0 - p.target_mg_dl, 0.0], method="DOP853",
                    rtol=1e-12, atol=1e-14, dense_output=True)
    starts = data.t_start
    x_int = np.array([[quad(lambda t, i=i: sol.sol(t)[i], a, a + 1.0, limit=200,
                            epsabs=1e-13, epsrel=1e-12)[0] for i in range(2)] for a in starts])
    u_int = np.array([quad(lambda t: u_of(sol.sol(t)), a, a + 1.0, limit=200,
                           epsabs=1e-13)[0] for a in starts])
    # the environment integrates at rtol 1e-7 (its default)
    np.testing.assert_allclose(data.x_integral, x_int, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(data.u_applied[:, 0], u_int, rtol=1e-6, atol=1e-8)


def test_distance_to_instability_closed_forms_and_a_dense_grid():
    """Normal matrices: the smallest ``|Re λ|``; not Hurwitz: 0; a non-normal matrix: the
    minimum of ``σ_min(A - iωI)`` on a dense grid (the function's value may only be smaller,
    never more than the grid's spacing allows)."""
    from robustlmi.apps.glucose_study import distance_to_instability

    assert distance_to_instability(np.diag([-0.2, -0.028])) == pytest.approx(0.028, rel=1e-9)
    rotation = np.array([[-0.3, 2.0], [-2.0, -0.3]])  # normal, eigenvalues -0.3 ± 2i
    assert distance_to_instability(rotation) == pytest.approx(0.3, rel=1e-6)
    assert distance_to_instability(np.diag([-1.0, 0.01])) == 0.0
    A = np.array([[-0.5, 40.0], [0.0, -0.7]])  # strongly non-normal
    grid = np.linspace(0.0, 50.0, 200_001)
    brute = min(np.linalg.svd(A - 1j * w * np.eye(2), compute_uv=False)[-1] for w in grid)
    value = distance_to_instability(A)
    assert value <= brute * (1 + 1e-9)
    assert value == pytest.approx(brute, rel=1e-4)
    with pytest.raises(InvalidInputError):
        distance_to_instability(np.ones((2, 3)))


def test_direct_design_with_u_nonnegative_is_feasible_exactly_below_the_distance():
    """With ``saturation=(0, inf)`` the sector vertex ``Θ = 0`` is the open loop: on the
    glucose model's linearisation at the target the design certifies a gain for a ball of
    radius 0.9 ρ* and refuses one of 1.1 ρ* (ρ* = p2, the distance to instability); the gain
    certified at 0.9 ρ* holds on the true A at both vertices (a construction fixed by design:
    the ball's centre is the true A)."""
    from robustlmi.analysis import certificate_residual
    from robustlmi.apps.glucose_study import distance_to_instability
    from robustlmi.direct import direct_policy_update
    from robustlmi.identification import StateMatrixEstimate

    A = linearized_A(GlucoseParameters())
    B = GlucoseParameters().B
    star = distance_to_instability(A)
    results = {}
    for factor in (0.9, 1.1):
        rho = factor * star
        estimate = StateMatrixEstimate(A, np.full((2, 2), rho / 2), rho, np.zeros((4, 4)))
        results[factor] = direct_policy_update(B, estimate, Q, R, K=K0_STABILISING,
                                               saturation=(0.0, np.inf))
    good, bad = results[0.9], results[1.1]
    assert good.success and good.decay_rate > 0
    assert not bad.success and np.array_equal(bad.K, K0_STABILISING)
    for theta in (0.0, 1.0):
        assert certificate_residual(A, B, theta * good.K, good.lyapunov, good.decay_rate) <= 0


def test_direct_certificates_hold_on_the_linearised_glucose_model_when_the_ball_covers():
    """The linearised plant (``A = linearized_A``, exact), cases 1 and 2, seeds 0-3, six
    windows each: every accepted direct update whose ball covered the true A holds on it at
    both sector vertices ``Θ = 0, 1`` (the theorem the design relies on); case 1's data are
    exact, so every window is covered and certified."""
    from robustlmi.apps.glucose_study import WindowRecorder, direct_window_check
    from robustlmi.learning import learn
    from robustlmi.options import UpdateOptions

    counts = {1: [0, 0], 2: [0, 0]}  # accepted, accepted with a covering ball
    for case in (1, 2):
        for seed in range(4):
            env = GlucoseEnvironment(GlucoseParameters(), case, seed=seed, linearised=True,
                                     probing=SumOfSinusoids(2.0, FREQUENCIES, seed=seed))
            recorder, checks = WindowRecorder(env), []
            A = linearized_A(env.params)
            learn(recorder, K0_STABILISING, Q, R, n_iterations=6, n_intervals=10, T=1.0,
                  critic_options=CriticOptions(),
                  update_options=UpdateOptions(method="direct", saturation=env.input_limits),
                  callback=lambda r, rec=recorder, A=A, env=env, out=checks: out.append(
                      direct_window_check(rec.last, r, env.B, A, confidence=0.95)))
            assert len(checks) == 6 and all(c["same_estimate"] for c in checks)
            for c in checks:
                if c["accepted"]:
                    counts[case][0] += 1
                    assert c["premise_holds"]  # no certificate above the open loop's margin
                    if c["covers_true"]:
                        counts[case][1] += 1
                        assert c["holds_on_true"], c
    assert counts[1] == [24, 24]
    assert counts[2][0] >= 1


def test_direct_controller_runs_in_the_glucose_study():
    """``"direct"``: learn(method="direct") on the study's windows, with the saturation
    certificate and no sign constraints; every window is checked (the same estimate as the
    loop's), and case 4's refusals are the open-loop premise, recorded with numbers."""
    settings = LEARNING
    options = settings.learn_options("direct", (0.0, np.inf))
    assert options["update_options"].method == "direct"
    assert options["update_options"].saturation == (0.0, np.inf)
    assert options["update_options"].gain_constraints is None
    scenario = get_scenario("fasting", hours=1.0)
    run = simulate(scenario, 1, "direct", seed=0, settings=settings, outcome_hours=1.0)
    assert run.records and all(r.mode == "direct" for r in run.records)
    assert len(run.direct_checks) == len(run.records)
    assert all(c["same_estimate"] for c in run.direct_checks if c["identified"])
    for record, check in zip(run.records, run.direct_checks, strict=True):
        if record.accepted:
            assert record.status == "certified" and record.decay_rate > 0
            assert check["premise_holds"] and len(check["true_residuals"]) == 2
    assert len([o for o in run.outcomes if o["source"] == "accepted"]) == len(run.accepted)
    case4 = simulate(scenario, 4, "direct", seed=0, settings=settings)
    assert case4.metrics["n_updates_accepted"] == 0
    assert all(not c["premise_holds"] and c["rho"] > c["rho_tolerated"]
               for c in case4.direct_checks if c["identified"])


def test_learning_study_reports_the_direct_design(tmp_path):
    from robustlmi.apps import glucose_learning_study as module

    argv = ["--out", str(tmp_path), "--seeds", "1", "--cases", "4", "--scenarios", "fasting",
            "--hours", "0.5", "--no-variants", "--jobs", "1"]
    assert module.main(argv) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    entry = summary["aggregates"]["main|direct|4|both"]
    assert entry["direct"]["windows"] == entry["attempted"] == 3
    assert entry["direct"]["premise_holds"] == 0 and entry["accepted"] == 0
    text = (tmp_path / "summary.md").read_text()
    assert "## Direct design: the identified ball against the open-loop vertex" in text
    assert "Case 4: no direct update is accepted" in text
