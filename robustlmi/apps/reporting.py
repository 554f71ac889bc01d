"""Helpers of the study scripts: parallel runs with progress, JSON reports, Markdown tables and
the header of a generated docs fragment."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = ["json_safe", "format_cell", "parallel_map", "results_fragment_header",
           "FRAGMENT_PACKAGES"]


def json_safe(value):
    """A copy of ``value`` that :func:`json.dumps` accepts, for the study scripts' reports.

    Parameters
    ----------
    value : object
        Nested dicts, lists, tuples, numpy arrays and scalars, Python scalars.

    Returns
    -------
    object
        The same structure with numpy scalars and arrays turned into Python numbers and
        lists, dict keys into strings, and non-finite floats (``nan``, ``inf``) into ``None``
        (JSON has no representation for them). Objects of other types are returned
        unchanged (``json.dumps`` then decides).

    Examples
    --------
    >>> import numpy as np
    >>> json_safe({"a": np.float64(1.5), 2: [np.nan, np.int64(3)], "b": np.eye(1)})
    {'a': 1.5, '2': [None, 3], 'b': [[1.0]]}
    """
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def format_cell(value, digits: int = 3) -> str:
    """A value as a cell of the study scripts' Markdown tables.

    Parameters
    ----------
    value : object
        ``None`` and non-finite floats print as ``–``; booleans as ``yes`` / ``**no**``;
        floats with ``digits`` significant digits; anything else with :func:`str`.
    digits : int, optional
        Significant digits of a float (default 3).

    Returns
    -------
    str

    Examples
    --------
    >>> [format_cell(v) for v in (None, True, False, 0.123456, float("nan"), 7)]
    ['–', 'yes', '**no**', '0.123', '–', '7']
    """
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "**no**"
    if isinstance(value, float):
        return f"{value:.{digits}g}" if math.isfinite(value) else "–"
    return str(value)


def parallel_map(function, items: Sequence, *, jobs: int = 1, desc: str = "runs",
                 progress: bool = True, backend: str | None = None,
                 scheduler: str | None = None, journal=None) -> list:
    """``[function(item) for item in items]`` on ``jobs`` workers, with a progress bar.

    The study scripts' one way of running independent jobs, through
    :func:`robustlmi.apps.runner.run_journaled`: in this process when ``jobs == 1``, on joblib
    workers, or on a Dask or Ray cluster, and in every case with a tqdm bar that advances as
    each job finishes, so that a long run is never silent. With a ``journal`` each finished
    job is appended to it as it finishes, and the jobs it already holds are not run again.

    Parameters
    ----------
    function : callable
        Called once per item; must be picklable when ``jobs != 1``; with a ``journal`` it
        must return a JSON-serialisable value (numpy scalars and arrays are converted).
    items : sequence
        Arguments, one per job.
    jobs : int, optional
        Workers (joblib's ``n_jobs``: ``-1`` for all cores); default 1.
    desc : str, optional
        Label of the progress bar.
    progress : bool, optional
        Show the bar (default True).
    backend, scheduler : str, optional
        As in :func:`~robustlmi.apps.runner.run_journaled`.
    journal : robustlmi.apps.runner.RunJournal, optional
        Where each finished job is recorded (keys ``0, 1, ...`` in the order of ``items``).

    Returns
    -------
    list
        The results, in the order of ``items`` (with a ``journal``, as they read back from
        JSON).

    Raises
    ------
    ImportError
        If ``jobs != 1`` and joblib is missing, or ``progress`` and tqdm is missing; the message
        names the command that installs the ``study`` extra.
    InvalidInputError
        If ``jobs`` is 0 or not an integer.
    RuntimeError
        If a job raised (after every other job has finished and been journaled); the message
        names the first failed job and its error.

    Examples
    --------
    >>> parallel_map(abs, [-3, 1, -2], jobs=2, progress=False)
    [3, 1, 2]
    """
    from robustlmi.apps.runner import run_journaled

    outcome = run_journaled(function, list(items), jobs=jobs, backend=backend,
                            scheduler=scheduler, journal=journal, progress=progress, desc=desc)
    if outcome.failures:
        key = min(outcome.failures)
        error = outcome.failures[key]
        raise RuntimeError(f"{len(outcome.failures)} of {len(items)} {desc} failed; job {key}: "
                           f"{error['type']}: {error['message']}")
    return outcome.results


#: Packages whose versions a results fragment records.
FRAGMENT_PACKAGES = ("numpy", "scipy", "clarabel", "control")


def results_fragment_header(command: str, *, seeds, wall_time_s: float, jobs: int | None = None,
                            date: str | None = None, packages: Sequence[str] = FRAGMENT_PACKAGES,
                            setting: str | None = None) -> str:
    """The first lines of a Markdown results fragment for ``docs/results/``.

    The study scripts write their measured tables into ``docs/results/*.md``, which the doc pages
    include, so that no measured number is copied by hand. Each fragment starts with an HTML
    comment naming the command that wrote it, then a line recording the date, seeds, package
    versions and wall time of the run.

    Parameters
    ----------
    command : str
        The command line that wrote the fragment (shown in the comment).
    seeds : int or sequence of int
        The seed or seeds of the run.
    wall_time_s : float
        Wall time of the whole run, in seconds.
    jobs : int, optional
        Parallel jobs of the run.
    date : str, optional
        ISO date; default today.
    packages : sequence of str, optional
        Distributions whose installed versions are recorded (default numpy, scipy, clarabel,
        control); a missing one is recorded as ``not installed``.
    setting : str, optional
        A sentence on the run's size, e.g. a smaller setting than the script's defaults.

    Returns
    -------
    str
        Markdown ending with a blank line.

    Examples
    --------
    >>> text = results_fragment_header("python x.py --docs docs/results", seeds=0,
    ...                                wall_time_s=12.3, date="2025-01-01", packages=())
    >>> print(text.splitlines()[0])
    <!-- written by: python x.py --docs docs/results; do not edit -->
    >>> "wall time 12.3 s" in text
    True
    """
    from importlib.metadata import PackageNotFoundError, version

    if date is None:
        import datetime

        date = datetime.date.today().isoformat()
    versions = []
    for name in packages:
        try:
            versions.append(f"{name} {version(name)}")
        except PackageNotFoundError:
            versions.append(f"{name} not installed")
    if isinstance(seeds, (int, np.integer)):
        seed_text = f"seed {int(seeds)}"
    else:
        seeds = [int(s) for s in seeds]
        seed_text = (f"seeds {seeds[0]}–{seeds[-1]}" if len(seeds) > 1 else f"seed {seeds[0]}")
    run = f"wall time {wall_time_s:.1f} s" + (f" on {jobs} job(s)" if jobs is not None else "")
    parts = [f"measured {date}", seed_text, run]
    if versions:
        parts.append(", ".join(versions))
    lines = [f"<!-- written by: {command}; do not edit -->", "",
             f"*Generated by `{command}`: " + "; ".join(parts) + ".*"]
    if setting:
        lines[-1] += f" {setting}"
    return "\n".join(lines) + "\n\n"
