"""Figures of the glucose study (the paper's Figs. 1–8), written as PNG files.

Every function takes :class:`~robustlmi.apps.glucose_study.GlucoseRun` objects, writes one
PNG and returns its path. The figures are :class:`matplotlib.figure.Figure` objects drawn
without pyplot, so importing this module changes no backend and leaves no window open.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from robustlmi._optional import import_optional

Figure = import_optional("matplotlib.figure", "the glucose figures").Figure

__all__ = [
    "plot_bg",
    "plot_insulin",
    "plot_gains",
    "plot_carbs",
    "plot_run",
    "FIGURE_NAMES",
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

_STYLES = ["-", "--", "-.", ":"]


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


def _hours(run) -> np.ndarray:
    return np.asarray(run.trajectory["t"]) / 60.0


def _finish(fig, ax, path, title: str, xlabel: str = "time since start (h)") -> Path:
    ax.set_xlabel(xlabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    return path


def _subplots(nrows: int = 1, ncols: int = 1, **kwargs):
    """``(figure, axes)`` like ``pyplot.subplots``, without pyplot's global state."""
    figure = Figure(figsize=kwargs.pop("figsize", None))
    return figure, figure.subplots(nrows, ncols, **kwargs)


def plot_bg(runs: Sequence, path, *, title: str, by: str = "case", minutes: bool = False) -> Path:
    """True plasma glucose (mg/dL) of several runs, with the 70/90/180 mg/dL lines.

    The paper's Figs. 1, 3 and 7. A run that diverged ends in a red cross.

    Parameters
    ----------
    runs : sequence of GlucoseRun
        The runs to draw, one line each (the line styles cycle through four).
    path : str or path-like
        The PNG file to write; its folder is created if needed.
    title : str
        Title of the axes.
    by : {"case", "controller"}, default "case"
        Legend label of each run: ``"case N"``, or the controller's name (with the time of
        divergence, if the run diverged).
    minutes : bool, default False
        Time axis in minutes instead of hours.

    Returns
    -------
    pathlib.Path
        ``path``, written.

    See Also
    --------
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
    fig, ax = _subplots(figsize=(8, 4))
    for k, run in enumerate(runs):
        x = _hours(run) * (60.0 if minutes else 1.0)
        ax.plot(x, run.trajectory["bg_mg_dl"], _STYLES[k % 4], label=_label(run, by), lw=1.4)
        if run.diverged_at is not None:
            ax.plot(x[-1], run.trajectory["bg_mg_dl"][-1], "rx", ms=9)
    for level, style in ((70, "r:"), (90, "k:"), (180, "y:")):
        ax.axhline(level, color=style[0], ls=":", lw=0.8)
    ax.set_ylabel("plasma glucose (mg/dL)")
    return _finish(
        fig, ax, path, title, "time since start (min)" if minutes else "time since start (h)"
    )


def plot_insulin(
    runs: Sequence,
    path,
    *,
    title: str,
    by: str = "case",
    minutes: bool = False,
    symlog: bool = True,
) -> Path:
    """Plasma insulin ``i = i_b + u`` (µIU/mL) of several runs (symmetric-log axis).

    The paper's Figs. 2, 4 and 8; ``i_b = 7.326`` µIU/mL is the basal insulin.

    Parameters
    ----------
    runs : sequence of GlucoseRun
        The runs to draw, one line each (the line styles cycle through four).
    path : str or path-like
        The PNG file to write; its folder is created if needed.
    title : str
        Title of the axes.
    by : {"case", "controller"}, default "case"
        Legend label of each run: ``"case N"``, or the controller's name (with the time of
        divergence, if the run diverged).
    minutes : bool, default False
        Time axis in minutes instead of hours.
    symlog : bool, default True
        Symmetric-log insulin axis, linear below 10 µIU/mL; a linear axis if False.

    Returns
    -------
    pathlib.Path
        ``path``, written.

    See Also
    --------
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
    fig, ax = _subplots(figsize=(8, 4))
    for k, run in enumerate(runs):
        x = _hours(run) * (60.0 if minutes else 1.0)
        i_b = 7.326
        ax.plot(
            x, i_b + np.asarray(run.trajectory["u"]), _STYLES[k % 4], label=_label(run, by), lw=1.2
        )
    if symlog:
        ax.set_yscale("symlog", linthresh=10.0)
    ax.set_ylabel("plasma insulin i (µIU/mL)")
    return _finish(
        fig, ax, path, title, "time since start (min)" if minutes else "time since start (h)"
    )


def plot_gains(
    runs: Sequence, path, *, title: str, by: str = "case", labels: Sequence[str] | None = None
) -> Path:
    """Gains ``K1`` and ``K2`` in force over time (step plots), one line per run.

    The paper's Fig. 5, in two panels; each legend entry counts the run's accepted updates.

    Parameters
    ----------
    runs : sequence of GlucoseRun
        The runs to draw, one line each (the line styles cycle through four).
    path : str or path-like
        The PNG file to write; its folder is created if needed.
    title : str
        Title of the axes.
    by : {"case", "controller"}, default "case"
        Legend label of each run: ``"case N"``, or the controller's name (with the time of
        divergence, if the run diverged).
    labels : sequence of str, optional
        Legend labels, one per run, used instead of ``by``.

    Returns
    -------
    pathlib.Path
        ``path``, written.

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
    fig, axes = _subplots(2, 1, figsize=(8, 5), sharex=True)
    for k, run in enumerate(runs):
        t = np.asarray(run.trajectory["t"]) / 60.0
        for j, ax in enumerate(axes):
            ax.step(
                t,
                run.trajectory[f"K{j + 1}"],
                _STYLES[k % 4],
                where="post",
                label=f"{labels[k] if labels else _label(run, by)} "
                f"({run.metrics['n_updates_accepted']} accepted)",
            )
    axes[0].set_ylabel("K1 (µIU/mL per mg/dL)")
    axes[1].set_ylabel("K2 (µIU/mL per 1/min)")
    axes[0].grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    return _finish(fig, axes[1], path, title)


def plot_carbs(
    meals: Sequence[tuple[float, float]],
    path,
    *,
    clock_start_h: float = 6.0,
    title: str = "Carbohydrate intake per meal",
) -> Path:
    """Bar chart of carbohydrate (g) per meal at its clock time.

    The paper's Fig. 6, which the paper lacks: drawn for the meals this study uses.

    Parameters
    ----------
    meals : sequence of (float, float)
        ``(time_min, grams)`` of each meal, time from the start of the run (as
        :data:`robustlmi.models.glucose.DEFAULT_MEALS`).
    path : str or path-like
        The PNG file to write; its folder is created if needed.
    clock_start_h : float, default 6.0
        Wall-clock hour at the start of the run; the axis spans the 24 hours from it.
    title : str, default "Carbohydrate intake per meal"
        Title of the axes.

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
    fig, ax = _subplots(figsize=(8, 3.5))
    hours = [clock_start_h + t / 60.0 for t, _ in meals]
    grams = [g for _, g in meals]
    ax.bar(hours, grams, width=0.5, color="tab:orange", label="carbohydrate per meal")
    for h, g in zip(hours, grams, strict=False):
        ax.annotate(f"{g:.0f} g", (h, g), ha="center", va="bottom")
    ax.set_ylabel("carbohydrate (g)")
    ax.set_xlim(clock_start_h, clock_start_h + 24)
    ax.set_xticks(np.arange(clock_start_h, clock_start_h + 25, 3))
    ax.set_xticklabels(
        [f"{int(h) % 24:02d}:00" for h in np.arange(clock_start_h, clock_start_h + 25, 3)]
    )
    return _finish(fig, ax, path, title, "clock time")


def plot_run(run, path) -> Path:
    """One run: BG, insulin and gains in three panels.

    The top panel shows the true and the measured glucose, the middle one the insulin
    (symmetric-log axis), the bottom one ``K1`` and, on a second axis, ``K2``; the title names
    the scenario, the case, the controller and how many updates were accepted.

    Parameters
    ----------
    run : GlucoseRun
        The run to draw.
    path : str or path-like
        The PNG file to write; its folder is created if needed.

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
    t = np.asarray(run.trajectory["t"]) / 60.0
    fig, axes = _subplots(3, 1, figsize=(8, 8), sharex=True)
    axes[0].plot(t, run.trajectory["bg_mg_dl"], label="true BG")
    axes[0].plot(
        t, 90.0 + np.asarray(run.trajectory["g_measured"]), lw=0.6, alpha=0.6, label="measured BG"
    )
    for level in (70, 90, 180):
        axes[0].axhline(level, color="k", ls=":", lw=0.8)
    axes[0].set_ylabel("BG (mg/dL)")
    axes[1].plot(t, 7.326 + np.asarray(run.trajectory["u"]), label="insulin i")
    axes[1].set_yscale("symlog", linthresh=10.0)
    axes[1].set_ylabel("i (µIU/mL)")
    axes[2].step(t, run.trajectory["K1"], where="post", label="K1")
    ax2 = axes[2].twinx()
    ax2.step(t, run.trajectory["K2"], "r--", where="post", label="K2")
    axes[2].set_ylabel("K1")
    ax2.set_ylabel("K2")
    for ax in axes[:2]:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    title = (
        f"{run.scenario.name}, case {run.case}, {run.controller}: "
        f"{run.metrics['n_updates_accepted']} of {run.metrics['n_updates_attempted']} "
        "updates accepted"
    )
    fig.suptitle(title, fontsize=10)
    return _finish(fig, axes[2], path, "")
