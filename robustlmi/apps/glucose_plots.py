"""Figures of the glucose study (the paper's Figs. 1–8), written as PNG files.

Every ``plot_*`` function takes :class:`~robustlmi.apps.glucose_study.GlucoseRun` objects,
writes one PNG and returns its path; the matching ``figure_*`` function returns the
:class:`matplotlib.figure.Figure` instead (drawn without pyplot, so importing this module
changes no backend and leaves no window open).

Conventions shared by all figures:

* **time** in minutes since the start of the run (``minutes=False`` gives hours), with ticks
  at whole fractions of an hour;
* **glucose** with the consensus target range 70–180 mg/dL shaded, the hypo- and
  hyperglycaemia lines at 70 and 180 mg/dL and the model's target
  (:attr:`GlucoseParameters.target_mg_dl <robustlmi.models.glucose.GlucoseParameters>`), all
  labelled in the legend;
* **insulin** ``i = i_b + u`` on a log axis with a labelled tick at the basal insulin
  ``i_b`` (read from the run's :class:`~robustlmi.models.glucose.GlucoseParameters`) and
  ticks at decades (or at 1-2-5 steps when the range spans less than two decades);
* **coinciding curves** (:func:`coincident_groups`: the largest absolute difference over the
  common time range is below 0.5 % of the plotted range) are drawn with interleaved markers,
  and the legend's title says which coincide and by how much at most.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robustlmi._optional import import_optional
from robustlmi.exceptions import InvalidInputError
from robustlmi.models.glucose import HYPER_MG_DL, HYPO_MG_DL

Figure = import_optional("matplotlib.figure", "the glucose figures").Figure
_ticker = import_optional("matplotlib.ticker", "the glucose figures")

__all__ = [
    "plot_bg",
    "plot_insulin",
    "plot_gains",
    "plot_carbs",
    "plot_run",
    "figure_bg",
    "figure_insulin",
    "figure_gains",
    "figure_carbs",
    "figure_run",
    "glucose_reference_lines",
    "insulin_axis",
    "coincident_groups",
    "Coincidence",
    "FIGURE_NAMES",
    "COINCIDE_FRACTION",
]

#: File names of the paper's eight figures.
FIGURE_NAMES = {
    1: "fig1_bg_nominal_fasting.png",
    2: "fig2_insulin_nominal_fasting.png",
    3: "fig3_bg_fasting_cases.png",
    4: "fig4_insulin_fasting_cases.png",
    5: "fig5_gains.png",
    6: "fig6_carbohydrate.png",
    7: "fig7_bg_meals_cases.png",
    8: "fig8_insulin_meals_cases.png",
}

#: Curves whose largest absolute difference is below this fraction of the plotted range
#: coincide on the figure (0.5 % of the axis height is below a line's width at 4 inches).
COINCIDE_FRACTION = 0.005

_STYLES = ["-", "--", "-.", ":"]
_MARKERS = ["o", "s", "^", "v", "D", "x"]
_LEGEND = dict(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, title_fontsize=8)


@dataclass(frozen=True)
class Coincidence:
    """A group of curves that coincide on a figure.

    Attributes
    ----------
    members : tuple of int
        Indices of the curves, in the order given to :func:`coincident_groups`.
    max_difference : float
        Largest absolute difference between any two members over their common time range.
    until : float
        End of the common time range (the shortest member's last time).
    """

    members: tuple[int, ...]
    max_difference: float
    until: float


def _max_difference(a: tuple, b: tuple) -> tuple[float, float]:
    """Largest ``|y_a - y_b|`` over the common time range (both interpolated onto the union of
    their sample times there), and the end of that range."""
    ta, ya = (np.asarray(v, dtype=float) for v in a)
    tb, yb = (np.asarray(v, dtype=float) for v in b)
    lo, hi = max(ta[0], tb[0]), min(ta[-1], tb[-1])
    if hi < lo:
        return math.inf, hi
    grid = np.union1d(ta[(ta >= lo) & (ta <= hi)], tb[(tb >= lo) & (tb <= hi)])
    diff = np.abs(np.interp(grid, ta, ya) - np.interp(grid, tb, yb))
    if not np.all(np.isfinite(diff)):
        return math.inf, hi
    return float(diff.max()), float(hi)


def coincident_groups(curves: Sequence[tuple], tol: float) -> list[Coincidence]:
    """Groups of curves whose largest absolute difference is at most ``tol``.

    Each curve is compared with the first member of a group over their common time range
    (linear interpolation onto the union of their sample times); a curve joins the first group
    whose first member it matches. Only groups of two or more curves are returned.

    Parameters
    ----------
    curves : sequence of (array_like, array_like)
        ``(t, y)`` of each curve, ``t`` increasing.
    tol : float
        Largest absolute difference (in the units of ``y``) at which two curves coincide;
        non-negative.

    Returns
    -------
    list of Coincidence
        One per group, with the largest difference between any two of its members.

    Raises
    ------
    robustlmi.exceptions.InvalidInputError
        If ``tol`` is negative or not finite, or a curve's ``t`` and ``y`` differ in length
        or are empty.

    Examples
    --------
    >>> t = np.linspace(0.0, 10.0, 11)
    >>> groups = coincident_groups([(t, t), (t, t + 1e-3), (t, 2 * t)], tol=0.01)
    >>> [(g.members, round(g.max_difference, 6), g.until) for g in groups]
    [((0, 1), 0.001, 10.0)]
    """
    if not (math.isfinite(tol) and tol >= 0):
        raise InvalidInputError(f"tol must be finite and >= 0, got {tol!r}")
    for k, (t, y) in enumerate(curves):
        if np.size(t) == 0 or np.size(t) != np.size(y):
            raise InvalidInputError(f"curves[{k}]: t and y must be non-empty and of one length")
    groups: list[list[int]] = []
    for k, curve in enumerate(curves):
        for group in groups:
            if _max_difference(curves[group[0]], curve)[0] <= tol:
                group.append(k)
                break
        else:
            groups.append([k])
    out = []
    for group in groups:
        if len(group) < 2:
            continue
        pairs = [_max_difference(curves[i], curves[j]) for i in group for j in group if i < j]
        out.append(Coincidence(tuple(group), max(d for d, _ in pairs),
                               min(end for _, end in pairs)))
    return out


def _names(labels: Sequence[str]) -> str:
    """``"cases 1–4"``, ``"cases 1, 2 and 4"`` or ``"a, b and c"``."""
    labels = [lab.split(" (")[0] for lab in labels]  # without "(diverged at …)", "(n accepted)"
    cases = [lab[5:] for lab in labels if lab.startswith("case ")]
    if len(cases) == len(labels) and all(c.isdigit() for c in cases):
        numbers = [int(c) for c in cases]
        if numbers == list(range(numbers[0], numbers[0] + len(numbers))) and len(numbers) > 2:
            return f"cases {numbers[0]}–{numbers[-1]}"
        return "cases " + ", ".join(cases[:-1]) + " and " + cases[-1]
    return ", ".join(labels[:-1]) + " and " + labels[-1]


def _note(group: Coincidence, labels: Sequence[str], unit: str, end: float, tunit: str) -> str:
    unit = f" {unit}" if unit else ""
    text = (f"{_names([labels[k] for k in group.members])} coincide\n(max difference "
            f"{group.max_difference:.2g}{unit}")
    if group.until < end - 1e-9:
        text += f", up to {group.until:.3g} {tunit}"
    return text + ")"


def _curves(ax, xs, ys, labels, *, unit: str, tunit: str, step: bool = False,
            tol: float | None = None) -> list[Coincidence]:
    """Draw one curve per run; coinciding ones with interleaved markers. Returns the groups."""
    finite = np.concatenate([np.asarray(y, float)[np.isfinite(y)] for y in ys])
    span = float(finite.max() - finite.min()) if finite.size else 0.0
    tol = COINCIDE_FRACTION * span if tol is None else tol
    groups = coincident_groups(list(zip(xs, ys, strict=True)), tol)
    place = {k: (pos, len(g.members)) for g in groups for pos, k in enumerate(g.members)}
    for k, (x, y) in enumerate(zip(xs, ys, strict=True)):
        style: dict = dict(ls=_STYLES[k % 4], label=labels[k], lw=1.3)
        if k in place:
            pos, size = place[k]
            style.update(marker=_MARKERS[pos % len(_MARKERS)], mfc="none", ms=5,
                         markevery=(0.1 * pos / size, 0.1))
        if step:
            ax.step(x, y, where="post", **style)
        else:
            ax.plot(x, y, **style)
    end = max(float(np.asarray(x)[-1]) for x in xs)
    notes = [_note(g, labels, unit, end, tunit) for g in groups]
    ax.legend(title="\n".join(notes) if notes else None, **_LEGEND)
    return groups


def _common_params(runs: Sequence):
    """The model parameters of ``runs``, which must agree on the target and the basal insulin."""
    if not runs:
        raise InvalidInputError("runs must hold at least one GlucoseRun")
    params = runs[0].params
    for run in runs[1:]:
        if (run.params.target_mg_dl, run.params.i_b) != (params.target_mg_dl, params.i_b):
            raise InvalidInputError("runs must share target_mg_dl and i_b (one figure has one "
                                    "target line and one basal tick)")
    return params


def _time(run, minutes: bool) -> np.ndarray:
    t = np.asarray(run.trajectory["t"], dtype=float)
    return t if minutes else t / 60.0


def _time_axis(ax, end: float, minutes: bool) -> None:
    """Label the time axis; in minutes, ticks every 10, 15, 30, 60, … min (at most 8)."""
    if minutes:
        step = next((s for s in (10, 15, 30, 60, 120, 180, 240, 360) if end / s <= 8), 720)
        ax.xaxis.set_major_locator(_ticker.MultipleLocator(step))
        ax.set_xlabel("time since start (min)")
    else:
        ax.set_xlabel("time since start (h)")
    ax.set_xlim(0.0, end)


def _label(run, by: str) -> str:
    if by == "controller":
        name = {
            "robust": "robust RL",
            "robust-frequent": "robust RL (frequent)",
            "robust-vertex": "robust RL (vertex)",
            "robust-entrywise": "robust RL (entrywise)",
            "direct": "direct design",
            "optimal": "optimal RL",
            "fixed": "fixed K0",
        }.get(run.controller, run.controller)
        if run.diverged_at is not None:
            name += f" (diverged at {run.diverged_at:.1f} min)"
        return name
    return f"case {run.case}"


def _subplots(nrows: int = 1, ncols: int = 1, **kwargs):
    """``(figure, axes)`` like ``pyplot.subplots``, without pyplot's global state."""
    figure = Figure(figsize=kwargs.pop("figsize", None))
    return figure, figure.subplots(nrows, ncols, **kwargs)


def _save(fig, path) -> Path:
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    return path


def glucose_reference_lines(ax, params=None) -> dict:
    """Shade the target range and draw the labelled hypo, hyper and target lines on ``ax``.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Axes whose y axis is plasma glucose in mg/dL.
    params : GlucoseParameters, optional
        Model parameters; the target line is at their ``target_mg_dl`` (default
        ``GlucoseParameters()``).

    Returns
    -------
    dict
        The artists: ``"range"`` (the shaded 70–180 mg/dL band), ``"hypo"`` (70 mg/dL),
        ``"hyper"`` (180 mg/dL) and ``"target"``, each with its legend label.

    Examples
    --------
    >>> from robustlmi.models.glucose import GlucoseParameters
    >>> fig = Figure()
    >>> lines = glucose_reference_lines(fig.subplots(), GlucoseParameters(target_mg_dl=100.0))
    >>> lines["target"].get_ydata()[0], lines["target"].get_label()
    (100.0, 'target 100 mg/dL')
    """
    if params is None:
        from robustlmi.models.glucose import GlucoseParameters

        params = GlucoseParameters()
    target = float(params.target_mg_dl)
    return {
        "range": ax.axhspan(HYPO_MG_DL, HYPER_MG_DL, color="tab:green", alpha=0.08, lw=0,
                            label=f"target range {HYPO_MG_DL:g}–{HYPER_MG_DL:g} mg/dL"),
        "hypo": ax.axhline(HYPO_MG_DL, color="tab:red", ls="--", lw=0.9,
                           label=f"hypoglycaemia < {HYPO_MG_DL:g} mg/dL"),
        "hyper": ax.axhline(HYPER_MG_DL, color="tab:orange", ls="--", lw=0.9,
                            label=f"hyperglycaemia > {HYPER_MG_DL:g} mg/dL"),
        "target": ax.axhline(target, color="k", ls=":", lw=1.0, label=f"target {target:g} mg/dL"),
    }


def insulin_axis(ax, i_b: float, top: float, *, scale: str = "log") -> None:
    """Make ``ax``'s y axis a readable plasma-insulin axis with a labelled tick at basal.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Axes whose y axis is plasma insulin ``i = i_b + u``, µIU/mL.
    i_b : float
        Basal plasma insulin, µIU/mL (positive): the axis' lowest value of interest, since
        ``u >= 0``; its tick is labelled ``basal <i_b>``.
    top : float
        Largest insulin to show, µIU/mL.
    scale : {"log", "linear"}, default "log"
        Log axis from ``i_b / 1.25`` with ticks at basal and at decades (1-2-5 steps when the
        range spans less than two decades), or a linear axis from 0 with matplotlib's ticks
        and one more at basal.

    Returns
    -------
    None

    Raises
    ------
    robustlmi.exceptions.InvalidInputError
        For a non-positive ``i_b``, a non-finite ``top`` or an unknown ``scale``.

    Examples
    --------
    >>> fig = Figure()
    >>> ax = fig.subplots()
    >>> insulin_axis(ax, 7.326, 60.0)
    >>> [round(float(v), 3) for v in ax.get_yticks()]
    [7.326, 10.0, 20.0, 50.0]
    """
    if not (math.isfinite(i_b) and i_b > 0):
        raise InvalidInputError(f"i_b must be positive, got {i_b!r}")
    if not math.isfinite(top):
        raise InvalidInputError(f"top must be finite, got {top!r}")
    if scale not in ("log", "linear"):
        raise InvalidInputError(f"scale must be 'log' or 'linear', got {scale!r}")
    hi = max(1.15 * top, 1.5 * i_b)
    if scale == "log":
        lo = i_b / 1.25
        ax.set_yscale("log")
        steps = (1,) if math.log10(hi / lo) >= 2 else (1, 2, 5)
        ticks = [m * 10.0**e for e in range(math.floor(math.log10(lo)), math.ceil(math.log10(hi)))
                 for m in steps]
        # leave out a tick that would print on top of basal's (closer than 5 % of the axis)
        ticks = [v for v in ticks if lo <= v <= hi
                 and abs(math.log10(v / i_b)) > 0.05 * math.log10(hi / lo)]
        ax.yaxis.set_minor_formatter(_ticker.NullFormatter())
    else:
        lo = 0.0
        ticks = [v for v in _ticker.MaxNLocator(6).tick_values(lo, hi)
                 if lo <= v <= hi and abs(v - i_b) > 0.04 * (hi - lo)]
    ax.set_ylim(lo, hi)
    ax.yaxis.set_major_locator(_ticker.FixedLocator(sorted([i_b, *ticks])))
    ax.yaxis.set_major_formatter(_ticker.FuncFormatter(
        lambda v, _pos: f"basal {i_b:.3g}" if math.isclose(v, i_b) else f"{v:g}"))


def figure_bg(runs: Sequence, *, title: str, by: str = "case", minutes: bool = True):
    """The figure of :func:`plot_bg`, not written.

    Parameters
    ----------
    runs, title, by, minutes
        As for :func:`plot_bg`.

    Returns
    -------
    matplotlib.figure.Figure
        One axes; :attr:`Figure.coincidences` lists the :class:`Coincidence` groups found.

    Raises
    ------
    robustlmi.exceptions.InvalidInputError
        If ``runs`` is empty or its runs differ in target.

    Examples
    --------
    >>> from robustlmi.apps.glucose_study import get_scenario, simulate
    >>> run = simulate(get_scenario("fasting", hours=0.5), 1, "fixed")
    >>> fig = figure_bg([run, run], title="twice the same run")
    >>> [g.members for g in fig.coincidences]
    [(0, 1)]
    """
    params = _common_params(runs)
    fig, ax = _subplots(figsize=(10, 4))
    glucose_reference_lines(ax, params)
    xs = [_time(r, minutes) for r in runs]
    ys = [np.asarray(r.trajectory["bg_mg_dl"], dtype=float) for r in runs]
    fig.coincidences = _curves(ax, xs, ys, [_label(r, by) for r in runs], unit="mg/dL",
                               tunit="min" if minutes else "h")
    for x, y, run in zip(xs, ys, runs, strict=True):
        if run.diverged_at is not None:
            ax.plot(x[-1], y[-1], "rx", ms=9)
    ax.set_ylabel("plasma glucose (mg/dL)")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    _time_axis(ax, max(float(x[-1]) for x in xs), minutes)
    return fig


def plot_bg(runs: Sequence, path, *, title: str, by: str = "case", minutes: bool = True) -> Path:
    """True plasma glucose (mg/dL) of several runs, with the target range and thresholds.

    The paper's Figs. 1, 3 and 7. The consensus range 70–180 mg/dL is shaded, the 70 and
    180 mg/dL lines and the model's target are labelled; a run that diverged ends in a red
    cross; runs that coincide carry markers and the legend says so.

    Parameters
    ----------
    runs : sequence of GlucoseRun
        The runs to draw, one line each (the line styles cycle through four); they must share
        ``params.target_mg_dl``.
    path : str or path-like
        The PNG file to write; its folder is created if needed.
    title : str
        Title of the axes.
    by : {"case", "controller"}, default "case"
        Legend label of each run: ``"case N"``, or the controller's name (with the time of
        divergence, if the run diverged).
    minutes : bool, default True
        Time axis in minutes (the study's unit); hours if False.

    Returns
    -------
    pathlib.Path
        ``path``, written.

    See Also
    --------
    figure_bg : the same figure, returned instead of written.
    plot_insulin : the insulin of the same runs.
    plot_run : one run in three panels.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from robustlmi.apps.glucose_study import get_scenario, simulate
    >>> run = simulate(get_scenario("fasting", hours=1), 1, "fixed")
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = plot_bg([run], Path(folder) / "bg.png", title="Fixed K0, case 1")
    ...     print(path.name, path.stat().st_size > 0)
    bg.png True
    """
    return _save(figure_bg(runs, title=title, by=by, minutes=minutes), path)


def figure_insulin(runs: Sequence, *, title: str, by: str = "case", minutes: bool = True,
                   scale: str = "log"):
    """The figure of :func:`plot_insulin`, not written.

    Parameters
    ----------
    runs, title, by, minutes, scale
        As for :func:`plot_insulin`.

    Returns
    -------
    matplotlib.figure.Figure
        One axes; :attr:`Figure.coincidences` lists the :class:`Coincidence` groups found.

    Raises
    ------
    robustlmi.exceptions.InvalidInputError
        If ``runs`` is empty or its runs differ in basal insulin.

    Examples
    --------
    >>> from robustlmi.apps.glucose_study import get_scenario, simulate
    >>> run = simulate(get_scenario("fasting", hours=0.5), 1, "fixed")
    >>> fig = figure_insulin([run], title="insulin")
    >>> round(float(fig.axes[0].get_yticks()[0]), 3)
    7.326
    """
    params = _common_params(runs)
    fig, ax = _subplots(figsize=(10, 4))
    ax.axhline(params.i_b, color="0.45", ls="-.", lw=0.9,
               label=f"basal i_b = {params.i_b:g} µIU/mL (u = 0)")
    xs = [_time(r, minutes) for r in runs]
    ys = [params.i_b + np.asarray(r.trajectory["u"], dtype=float) for r in runs]
    fig.coincidences = _curves(ax, xs, ys, [_label(r, by) for r in runs], unit="µIU/mL",
                               tunit="min" if minutes else "h")
    finite = np.concatenate([y[np.isfinite(y)] for y in ys])
    insulin_axis(ax, params.i_b, float(finite.max()) if finite.size else params.i_b,
                 scale=scale)
    ax.set_ylabel("plasma insulin i = i_b + u (µIU/mL)")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    _time_axis(ax, max(float(x[-1]) for x in xs), minutes)
    return fig


def plot_insulin(
    runs: Sequence,
    path,
    *,
    title: str,
    by: str = "case",
    minutes: bool = True,
    scale: str = "log",
) -> Path:
    """Plasma insulin ``i = i_b + u`` (µIU/mL) of several runs, with basal marked.

    The paper's Figs. 2, 4 and 8. The basal insulin ``i_b`` is read from the runs'
    :class:`~robustlmi.models.glucose.GlucoseParameters`; it has a labelled tick and a
    dash-dotted line (the level of ``u = 0``). See :func:`insulin_axis` for the ticks.

    Parameters
    ----------
    runs : sequence of GlucoseRun
        The runs to draw, one line each (the line styles cycle through four); they must share
        ``params.i_b``.
    path : str or path-like
        The PNG file to write; its folder is created if needed.
    title : str
        Title of the axes.
    by : {"case", "controller"}, default "case"
        Legend label of each run: ``"case N"``, or the controller's name (with the time of
        divergence, if the run diverged).
    minutes : bool, default True
        Time axis in minutes (the study's unit); hours if False.
    scale : {"log", "linear"}, default "log"
        The insulin axis (:func:`insulin_axis`).

    Returns
    -------
    pathlib.Path
        ``path``, written.

    See Also
    --------
    figure_insulin : the same figure, returned instead of written.
    plot_bg : the glucose of the same runs.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from robustlmi.apps.glucose_study import get_scenario, simulate
    >>> run = simulate(get_scenario("fasting", hours=1), 1, "fixed")
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = plot_insulin([run], Path(folder) / "insulin.png", title="Insulin")
    ...     print(path.name, path.stat().st_size > 0)
    insulin.png True
    """
    return _save(figure_insulin(runs, title=title, by=by, minutes=minutes, scale=scale), path)


def figure_gains(runs: Sequence, *, title: str, by: str = "case",
                 labels: Sequence[str] | None = None, minutes: bool = True):
    """The figure of :func:`plot_gains`, not written.

    Parameters
    ----------
    runs, title, by, labels, minutes
        As for :func:`plot_gains`.

    Returns
    -------
    matplotlib.figure.Figure
        Two axes (``K1``, ``K2``) under a figure title; :attr:`Figure.coincidences` holds
        the :class:`Coincidence` groups of each panel.

    Raises
    ------
    robustlmi.exceptions.InvalidInputError
        If ``labels`` is given with a length other than that of ``runs``.

    Examples
    --------
    >>> from robustlmi.apps.glucose_study import get_scenario, simulate
    >>> run = simulate(get_scenario("fasting", hours=0.5), 1, "fixed")
    >>> fig = figure_gains([run, run], title="gains")
    >>> fig.get_suptitle(), [[g.members for g in p] for p in fig.coincidences]
    ('gains', [[(0, 1)], [(0, 1)]])
    """
    if labels is not None and len(labels) != len(runs):
        raise InvalidInputError(f"labels must hold one label per run ({len(runs)}), "
                                f"got {len(labels)}")
    fig, axes = _subplots(2, 1, figsize=(10, 5.5), sharex=True)
    xs = [_time(r, minutes) for r in runs]
    names = [f"{labels[k] if labels else _label(run, by)} "
             f"({run.metrics['n_updates_accepted']} accepted)" for k, run in enumerate(runs)]
    fig.coincidences = []
    for j, ax in enumerate(axes):
        ys = [np.asarray(r.trajectory[f"K{j + 1}"], dtype=float) for r in runs]
        fig.coincidences.append(
            _curves(ax, xs, ys, names, unit="", tunit="min" if minutes else "h", step=True))
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("K1 (µIU/mL per mg/dL)")
    axes[1].set_ylabel("K2 (µIU/mL per 1/min)")
    fig.suptitle(title)
    _time_axis(axes[1], max(float(x[-1]) for x in xs), minutes)
    return fig


def plot_gains(
    runs: Sequence, path, *, title: str, by: str = "case", labels: Sequence[str] | None = None,
    minutes: bool = True,
) -> Path:
    """Gains ``K1`` and ``K2`` in force over time (step plots), one line per run.

    The paper's Fig. 5, in two panels under one figure title; each legend entry counts the
    run's accepted updates, and gains that coincide carry markers and a note.

    Parameters
    ----------
    runs : sequence of GlucoseRun
        The runs to draw, one line each (the line styles cycle through four).
    path : str or path-like
        The PNG file to write; its folder is created if needed.
    title : str
        Title of the figure, above both panels.
    by : {"case", "controller"}, default "case"
        Legend label of each run: ``"case N"``, or the controller's name (with the time of
        divergence, if the run diverged).
    labels : sequence of str, optional
        Legend labels, one per run, used instead of ``by``.
    minutes : bool, default True
        Time axis in minutes (the study's unit); hours if False.

    Returns
    -------
    pathlib.Path
        ``path``, written.

    See Also
    --------
    figure_gains : the same figure, returned instead of written.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from robustlmi.apps.glucose_study import get_scenario, simulate
    >>> run = simulate(get_scenario("fasting", hours=1), 1, "fixed")
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = plot_gains([run], Path(folder) / "gains.png", title="Gains",
    ...                       labels=["fixed K0"])
    ...     print(path.name, path.stat().st_size > 0)
    gains.png True
    """
    return _save(figure_gains(runs, title=title, by=by, labels=labels, minutes=minutes), path)


def figure_carbs(meals: Sequence[tuple[float, float]] | None = None, *, scenario=None,
                 clock_start_h: float | None = None,
                 title: str = "Carbohydrate intake per meal"):
    """The figure of :func:`plot_carbs`, not written.

    Parameters
    ----------
    meals, scenario, clock_start_h, title
        As for :func:`plot_carbs`.

    Returns
    -------
    matplotlib.figure.Figure
        One axes, its time axis that of the meal-day figures.

    Examples
    --------
    >>> fig = figure_carbs()
    >>> [float(x) for x in fig.axes[0].get_xlim()]
    [0.0, 1440.0]
    """
    from robustlmi.apps.glucose_study import MEAL_DAY

    scenario = MEAL_DAY if scenario is None else scenario
    meals = scenario.meals if meals is None else meals
    start_h = scenario.clock_start_h if clock_start_h is None else float(clock_start_h)
    fig, ax = _subplots(figsize=(10, 3.5))
    starts = [float(t) for t, _ in meals]
    grams = [float(g) for _, g in meals]
    ax.bar(starts, grams, width=scenario.meal_duration_min, align="edge", color="tab:orange",
           label=f"carbohydrate per meal (eaten over {scenario.meal_duration_min:g} min)")
    for t, g in zip(starts, grams, strict=True):
        minute = int(round(60.0 * start_h + t)) % (24 * 60)
        ax.annotate(f"{g:.0f} g at {minute // 60:02d}:{minute % 60:02d}", (t, g),
                    xytext=(3, 2), textcoords="offset points", ha="left", va="bottom")
    ax.set_ylabel("carbohydrate (g)")
    ax.set_ylim(0, 1.2 * max(grams, default=1.0))
    minute = int(round(60.0 * start_h)) % (24 * 60)
    ax.set_title(f"{title} (t = 0 at {minute // 60:02d}:{minute % 60:02d})")
    ax.grid(True, alpha=0.3)
    ax.legend(**_LEGEND)
    _time_axis(ax, scenario.minutes, True)
    return fig


def plot_carbs(
    meals: Sequence[tuple[float, float]] | None,
    path,
    *,
    scenario=None,
    clock_start_h: float | None = None,
    title: str = "Carbohydrate intake per meal",
) -> Path:
    """Bar chart of carbohydrate (g) per meal, on the meal-day figures' time axis.

    The paper's Fig. 6, which the paper lacks: drawn for the meals this study uses. Each bar
    spans the meal's duration from its start (minutes since the start of the run, as Figs. 7
    and 8) and is labelled with its grams and wall-clock time.

    Parameters
    ----------
    meals : sequence of (float, float) or None
        ``(time_min, grams)`` of each meal, time from the start of the run (as
        :data:`robustlmi.models.glucose.DEFAULT_MEALS`); None: the scenario's.
    path : str or path-like
        The PNG file to write; its folder is created if needed.
    scenario : Scenario, optional
        Gives the run's length, the meal duration and the wall-clock hour at ``t = 0``;
        default :data:`~robustlmi.apps.glucose_study.MEAL_DAY`.
    clock_start_h : float, optional
        Wall-clock hour at ``t = 0``, for the labels; default the scenario's.
    title : str, default "Carbohydrate intake per meal"
        Title of the axes (the clock time of ``t = 0`` is appended).

    Returns
    -------
    pathlib.Path
        ``path``, written.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from robustlmi.models.glucose import DEFAULT_MEALS
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = plot_carbs(DEFAULT_MEALS, Path(folder) / "carbs.png")
    ...     print(path.name, path.stat().st_size > 0)
    carbs.png True
    """
    return _save(figure_carbs(meals, scenario=scenario, clock_start_h=clock_start_h,
                              title=title), path)


def figure_run(run, *, minutes: bool = True, scale: str = "log"):
    """The figure of :func:`plot_run`, not written.

    Parameters
    ----------
    run, minutes, scale
        As for :func:`plot_run`.

    Returns
    -------
    matplotlib.figure.Figure
        Three axes (BG, insulin, ``K1``) and the twin axes of ``K2``, which holds the
        legend of both gains.

    Examples
    --------
    >>> from robustlmi.apps.glucose_study import get_scenario, simulate
    >>> run = simulate(get_scenario("fasting", hours=0.5), 1, "fixed")
    >>> fig = figure_run(run)
    >>> [t.get_text() for t in fig.axes[3].get_legend().get_texts()]
    ['K1 (left axis)', 'K2 (right axis)']
    """
    params = run.params
    t = _time(run, minutes)
    fig, axes = _subplots(3, 1, figsize=(10, 8), sharex=True)
    glucose_reference_lines(axes[0], params)
    axes[0].plot(t, run.trajectory["bg_mg_dl"], label="true BG")
    axes[0].plot(t, params.target_mg_dl + np.asarray(run.trajectory["g_measured"]), lw=0.6,
                 alpha=0.6, label="measured BG")
    axes[0].set_ylabel("BG (mg/dL)")
    i = params.i_b + np.asarray(run.trajectory["u"], dtype=float)
    axes[1].axhline(params.i_b, color="0.45", ls="-.", lw=0.9,
                    label=f"basal i_b = {params.i_b:g} µIU/mL (u = 0)")
    axes[1].plot(t, i, label="insulin i")
    finite = i[np.isfinite(i)]
    insulin_axis(axes[1], params.i_b, float(finite.max()) if finite.size else params.i_b,
                 scale=scale)
    axes[1].set_ylabel("i (µIU/mL)")
    (k1,) = axes[2].step(t, run.trajectory["K1"], where="post", label="K1 (left axis)")
    ax2 = axes[2].twinx()
    (k2,) = ax2.step(t, run.trajectory["K2"], "r--", where="post", label="K2 (right axis)")
    axes[2].set_ylabel("K1 (µIU/mL per mg/dL)")
    ax2.set_ylabel("K2 (µIU/mL per 1/min)")
    for ax in axes[:2]:
        ax.legend(**_LEGEND)
    # beside the twin axis' ticks and label, on the twin axes (drawn above the first)
    ax2.legend(handles=[k1, k2], **{**_LEGEND, "bbox_to_anchor": (1.12, 1.0)})
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.suptitle(
        f"{run.scenario.name}, case {run.case}, {run.controller}: "
        f"{run.metrics['n_updates_accepted']} of {run.metrics['n_updates_attempted']} "
        "updates accepted", fontsize=10)
    _time_axis(axes[2], float(t[-1]), minutes)
    return fig


def plot_run(run, path, *, minutes: bool = True, scale: str = "log") -> Path:
    """One run: BG, insulin and gains in three panels (the CLI's ``--plot``).

    The top panel shows the true and the measured glucose with the target range and
    thresholds, the middle one the insulin (:func:`insulin_axis`), the bottom one ``K1`` and,
    on a second axis, ``K2``, both in its legend; the title names the scenario, the case, the
    controller and how many updates were accepted.

    Parameters
    ----------
    run : GlucoseRun
        The run to draw.
    path : str or path-like
        The PNG file to write; its folder is created if needed.
    minutes : bool, default True
        Time axis in minutes (the study's unit); hours if False.
    scale : {"log", "linear"}, default "log"
        The insulin axis.

    Returns
    -------
    pathlib.Path
        ``path``, written.

    See Also
    --------
    plot_bg, plot_insulin, plot_gains : the same curves for several runs.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from robustlmi.apps.glucose_study import get_scenario, simulate
    >>> run = simulate(get_scenario("fasting", hours=1), 1, "fixed")
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = plot_run(run, Path(folder) / "run.png")
    ...     print(path.name, path.stat().st_size > 0)
    run.png True
    """
    return _save(figure_run(run, minutes=minutes, scale=scale), path)
