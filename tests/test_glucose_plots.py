"""The glucose figures: coincidence detection, the insulin axis, parameters read from the model.

Every figure is built with the ``figure_*`` functions of :mod:`robustlmi.apps.glucose_plots`
(the ``plot_*`` functions write the same figures), on half-hour runs under the fixed policy.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from robustlmi.apps import glucose_plots as gp  # noqa: E402
from robustlmi.apps.glucose_study import get_scenario, simulate  # noqa: E402
from robustlmi.exceptions import InvalidInputError  # noqa: E402
from robustlmi.models.glucose import GlucoseParameters  # noqa: E402

SHORT = get_scenario("fasting", hours=0.5)


@pytest.fixture(scope="module")
def runs():
    """Case 1 and case 2 under K0 (they differ only by 0.002 mg/dL measurement noise), and
    case 1 without insulin (a different curve)."""
    return {
        "case1": simulate(SHORT, 1, "fixed"),
        "case2": simulate(SHORT, 2, "fixed"),
        "no insulin": simulate(SHORT, 1, "fixed", K0=np.zeros((1, 2))),
    }


def test_identical_curves_coincide_and_different_ones_do_not():
    t = np.linspace(0.0, 60.0, 61)
    y = 90.0 + 200.0 * np.exp(-0.2 * t)
    groups = gp.coincident_groups([(t, y), (t, y.copy()), (t, y + 30.0)], tol=1.0)
    assert [g.members for g in groups] == [(0, 1)]
    assert groups[0].max_difference == 0.0 and groups[0].until == 60.0
    # a constant offset of 2 is above a tolerance of 1: nothing coincides
    assert gp.coincident_groups([(t, y), (t, y + 2.0)], tol=1.0) == []
    # ... and within a tolerance of 2.5, with the offset as the largest difference
    (g,) = gp.coincident_groups([(t, y), (t, y + 2.0)], tol=2.5)
    assert g.max_difference == pytest.approx(2.0)


def test_coincidence_compares_on_the_common_time_range():
    """A curve that stops early (a diverged run) coincides up to its end."""
    t = np.linspace(0.0, 100.0, 101)
    early = t[:11]
    (g,) = gp.coincident_groups([(t, np.sin(t)), (early, np.sin(early))], tol=1e-12)
    assert g.members == (0, 1) and g.until == 10.0
    # different sample times: the union grid and linear interpolation of a line are exact
    coarse = np.linspace(0.0, 100.0, 7)
    (g,) = gp.coincident_groups([(t, 2 * t), (coarse, 2 * coarse)], tol=1e-9)
    assert g.max_difference < 1e-9


def test_coincidence_rejects_bad_input():
    with pytest.raises(InvalidInputError, match="tol"):
        gp.coincident_groups([([0.0], [1.0])], tol=-1.0)
    with pytest.raises(InvalidInputError, match="curves"):
        gp.coincident_groups([([0.0, 1.0], [1.0])], tol=1.0)


def test_coinciding_runs_get_markers_and_a_note_computed_from_the_data(runs):
    a, b, c = runs["case1"], runs["case2"], runs["no insulin"]
    assert np.array_equal(a.trajectory["t"], b.trajectory["t"])
    expected = np.max(np.abs(a.trajectory["bg_mg_dl"] - b.trajectory["bg_mg_dl"]))
    assert 0 < expected < gp.COINCIDE_FRACTION * 200  # noise makes them differ, a little
    fig = gp.figure_bg([a, b], title="t")
    title = fig.axes[0].get_legend().get_title().get_text()
    assert title == f"cases 1 and 2 coincide\n(max difference {expected:.2g} mg/dL)"
    markers = [line.get_marker() for line in fig.axes[0].get_lines()
               if line.get_label().startswith("case")]
    assert len(set(markers)) == 2 and "None" not in markers
    # the run without insulin is far from case 1: no note, no markers
    fig = gp.figure_bg([a, c], title="t")
    assert fig.coincidences == []
    assert fig.axes[0].get_legend().get_title().get_text() == ""
    assert all(line.get_marker() == "None" for line in fig.axes[0].get_lines()
               if line.get_label().startswith("case"))


def test_insulin_axis_has_a_tick_at_basal():
    fig = gp.Figure()
    ax = fig.subplots()
    gp.insulin_axis(ax, 7.326, 15000.0)
    ticks = list(ax.get_yticks())
    assert ticks[0] == 7.326 and ax.get_yscale() == "log"
    # beyond two decades, decades only (and none closer to basal than 5 % of the axis)
    assert ticks[1:] == [100.0, 1000.0, 10000.0]
    labels = [ax.yaxis.get_major_formatter()(v, 0) for v in ticks]
    assert labels[0] == "basal 7.33"
    ax = gp.Figure().subplots()
    gp.insulin_axis(ax, 7.326, 60.0, scale="linear")
    assert 7.326 in list(ax.get_yticks()) and ax.get_ylim()[0] == 0.0
    with pytest.raises(InvalidInputError, match="scale"):
        gp.insulin_axis(ax, 7.326, 60.0, scale="symlog")
    with pytest.raises(InvalidInputError, match="i_b"):
        gp.insulin_axis(ax, 0.0, 60.0)


def test_figures_read_target_and_basal_from_the_model(runs):
    """Change the target and the basal insulin: the target line, the basal tick, the basal
    line and the measured BG move with them."""
    params = GlucoseParameters(target_mg_dl=100.0, i_b=5.0)
    moved = simulate(SHORT, 1, "fixed", params=params)
    for run, target, i_b in ((runs["case1"], 90.0, 7.326), (moved, 100.0, 5.0)):
        ax = gp.figure_bg([run], title="t").axes[0]
        (line,) = [x for x in ax.get_lines() if x.get_label().startswith("target ")]
        assert set(line.get_ydata()) == {target}
        ax = gp.figure_insulin([run], title="t").axes[0]
        assert ax.get_yticks()[0] == i_b
        (basal,) = [x for x in ax.get_lines() if x.get_label().startswith("basal")]
        assert set(basal.get_ydata()) == {i_b}
        (curve,) = [x for x in ax.get_lines() if x.get_label() == "case 1"]
        np.testing.assert_allclose(curve.get_ydata(), i_b + run.trajectory["u"])
        fig = gp.figure_run(run)
        (measured,) = [x for x in fig.axes[0].get_lines() if x.get_label() == "measured BG"]
        np.testing.assert_allclose(measured.get_ydata(), target + run.trajectory["g_measured"])
        assert fig.axes[1].get_yticks()[0] == i_b
    with pytest.raises(InvalidInputError, match="share"):
        gp.figure_bg([runs["case1"], moved], title="t")


def test_cli_plot_legend_has_both_gains_and_one_time_unit(runs):
    run = runs["case1"]
    fig = gp.figure_run(run)
    texts = [t.get_text() for t in fig.axes[3].get_legend().get_texts()]
    assert texts == ["K1 (left axis)", "K2 (right axis)"]
    gains = gp.figure_gains([run, runs["case2"]], title="Fig. 5")
    assert gains.get_suptitle() == "Fig. 5"
    assert all(ax.get_title() == "" for ax in gains.axes)
    figures = [gp.figure_bg([run], title="t"), gp.figure_insulin([run], title="t"), gains,
               gp.figure_carbs(), fig]
    xlabels = {ax.get_xlabel() for f in figures for ax in f.axes if ax.get_xlabel()}
    assert xlabels == {"time since start (min)"}


def test_plot_functions_write_the_figures(runs, tmp_path):
    run = runs["case1"]
    paths = [
        gp.plot_bg([run], tmp_path / "bg.png", title="t"),
        gp.plot_insulin([run], tmp_path / "i.png", title="t", scale="linear"),
        gp.plot_gains([run], tmp_path / "k.png", title="t"),
        gp.plot_carbs(None, tmp_path / "c.png"),
        gp.plot_run(run, tmp_path / "r.png"),
    ]
    assert all(p.stat().st_size > 0 for p in paths)
