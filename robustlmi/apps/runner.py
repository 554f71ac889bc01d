"""Studies that lose nothing: independent runs on local workers or a Dask or Ray cluster, each
finished run appended to a JSON Lines journal as it finishes, and resumable.

A study is a list of independent runs, each named by a key (its index). :func:`run_journaled`
runs them and appends one line per finished run to ``journal`` (a :class:`RunJournal`), so that
an interrupt (SIGINT), a killed worker or a crash leaves every finished run on disk, and
``resume=True`` runs only the ones missing. A run that raises is recorded with its error and
the others go on. With a journal, every result goes through the same JSON round trip whether
it was computed now or read back, so a resumed study's report equals an uninterrupted one's,
bit for bit, and neither depends on the backend or the number of workers.

Backends:

* ``"loky"`` (default), ``"threading"``, ``"multiprocessing"``: :class:`joblib.Parallel` on
  this machine (``jobs=1`` runs in the calling process);
* ``"dask"``: a :class:`dask.distributed.Client` on ``scheduler`` (an address such as
  ``tcp://host:8786``), or on a local cluster of ``jobs`` single-threaded worker processes;
* ``"ray"``: remote tasks on the Ray cluster at ``scheduler``, or on a local one.
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import pickle
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from robustlmi._optional import import_optional
from robustlmi.exceptions import InvalidInputError, StudyInterruptedError

__all__ = ["BACKENDS", "JOURNAL_NAME", "RunJournal", "RunOutcome", "run_journaled",
           "journaled_map", "add_resume_argument", "check_writable", "json_roundtrip"]

#: Backends :func:`run_journaled` accepts.
BACKENDS = ("loky", "threading", "multiprocessing", "dask", "ray")

#: File name of a study's journal inside its output folder.
JOURNAL_NAME = "runs.jsonl"


def _default(value):
    """``json.dumps`` hook: numpy scalars and arrays as Python numbers and lists."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def _dumps(value) -> str:
    # NaN and infinity are written as the NaN / Infinity tokens Python's json reads back,
    # so that a float survives the round trip exactly (repr is exact for float64)
    return json.dumps(value, default=_default, allow_nan=True, separators=(",", ":"))


def json_roundtrip(value):
    """``value`` after writing it to JSON and reading it back (numpy types become Python ones).

    Parameters
    ----------
    value : object
        Nested dicts, lists, numbers, strings, numpy scalars and arrays.

    Returns
    -------
    object
        What a :class:`RunJournal` would give back for ``value``.

    Examples
    --------
    >>> json_roundtrip({"a": np.float64(0.1), "b": (1, float("nan"))})
    {'a': 0.1, 'b': [1, nan]}
    """
    return json.loads(_dumps(value))


def check_writable(path, *, argument: str = "out") -> Path:
    """Create ``path``'s folder if needed and check that a file can be written there.

    Parameters
    ----------
    path : str or Path
        A file to be written later (its parent folder is checked) or, when it ends with a
        separator or is an existing folder, the folder itself.
    argument : str, optional
        Name of the argument, for the message.

    Returns
    -------
    Path
        The folder checked.

    Raises
    ------
    InvalidInputError
        If the folder cannot be created or written.

    Examples
    --------
    >>> import tempfile
    >>> folder = check_writable(Path(tempfile.mkdtemp()) / "a" / "report.json")
    >>> folder.name
    'a'
    """
    path = Path(path)
    folder = path if path.is_dir() or str(path).endswith(os.sep) else path.parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".robustlmi-write-test-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise InvalidInputError(f"{argument}: cannot write to {folder}: {exc.strerror or exc}"
                                ) from exc
    return folder


class RunJournal:
    """A JSON Lines file of finished runs, one line per run, appended as each finishes.

    The first line records the study's ``settings``; each further line is
    ``{"key": ..., "ok": true, "result": ...}`` or ``{"key": ..., "ok": false, "error":
    {"type": ..., "message": ..., "traceback": ...}}``. Each line is written with one call,
    flushed and synced before the next run is reported, so an interrupt or crash can at most
    leave the last line cut short, which reading the journal back with ``resume`` drops.

    Parameters
    ----------
    path : str or Path
        The journal file.
    settings : dict
        The study's settings (JSON-serialisable). With ``resume``, the journal's own settings
        must equal them.
    resume : bool, optional
        Keep the runs already in the file (default False: start a new journal, replacing
        the file). Runs recorded as failed are not kept: a resumed study runs them again.
    codec : {"json", "pickle"}, optional
        How results are stored: as JSON (default; numpy scalars and arrays become Python
        numbers and lists), or, for results JSON cannot hold (objects), as a base64 pickle
        inside the JSON line. Read a pickle journal only from a source you trust, as any
        pickle.
    argument : str, optional
        The name the writability error gives the folder (default ``"journal"``; a command
        line passes its option, such as ``"--out"``).

    Raises
    ------
    InvalidInputError
        If the file cannot be written, or ``resume`` finds a journal written with other
        settings or lines that are not a journal's.

    Examples
    --------
    >>> import tempfile
    >>> path = Path(tempfile.mkdtemp()) / "runs.jsonl"
    >>> journal = RunJournal(path, {"seed": 0})
    >>> journal.append(0, {"x": 1.5}); journal.append(1, error=ValueError("bad"))
    >>> sorted(RunJournal(path, {"seed": 0}, resume=True).done)
    [0]
    """

    def __init__(self, path, settings: dict, *, resume: bool = False,
                 codec: str = "json", argument: str = "journal") -> None:
        if codec not in ("json", "pickle"):
            raise InvalidInputError(f"codec must be 'json' or 'pickle', got {codec!r}")
        self.path = Path(path)
        self.codec = codec
        self.settings = json_roundtrip({**settings, "codec": codec})
        check_writable(self.path, argument=argument)
        self.done: dict = {}
        self.failed: dict = {}
        if resume and self.path.exists() and self.path.stat().st_size > 0:
            self._load()
        else:
            self._write_line({"settings": self.settings}, mode="w")

    def _load(self) -> None:
        lines = self.path.read_text(encoding="utf-8").split("\n")
        complete = lines[:-1]  # the text after the last newline is a cut-short line, or ""
        try:
            header = json.loads(complete[0]) if complete else None
        except json.JSONDecodeError:
            header = None
        if not isinstance(header, dict) or "settings" not in header:
            raise InvalidInputError(f"resume: {self.path} is not a run journal")
        if header["settings"] != self.settings:
            changed = sorted(k for k in set(header["settings"]) | set(self.settings)
                             if header["settings"].get(k) != self.settings.get(k))
            raise InvalidInputError(
                f"resume: {self.path} was written with other settings ({', '.join(changed)}); "
                "rerun without resume, or with the journal's settings")
        for number, line in enumerate(complete[1:], start=2):
            try:
                entry = json.loads(line)
            except json.JSONDecodeError as exc:
                raise InvalidInputError(f"resume: line {number} of {self.path} is not JSON"
                                        ) from exc
            key = _key(entry["key"])
            if entry.get("ok"):
                self.done[key] = (_unpickle(entry["pickle"]) if "pickle" in entry
                                  else entry["result"])
                self.failed.pop(key, None)
            else:
                self.failed[key] = entry["error"]
        if lines[-1]:  # drop the cut-short line so that appends start on a line of their own
            self._rewrite(complete)

    def _rewrite(self, lines) -> None:
        temporary = self.path.with_suffix(self.path.suffix + ".tmp")
        temporary.write_text("".join(line + "\n" for line in lines), encoding="utf-8")
        os.replace(temporary, self.path)

    def _write_line(self, entry: dict, mode: str = "a") -> None:
        with open(self.path, mode, encoding="utf-8") as handle:
            handle.write(_dumps(entry) + "\n")
            handle.flush()
            os.fsync(handle.fileno())

    def append(self, key, result=None, *, error: BaseException | dict | None = None) -> None:
        """Record a finished run: its ``result``, or the ``error`` it raised."""
        key = _key(key)
        if error is None:
            if self.codec == "pickle":
                blob = base64.b64encode(pickle.dumps(result, protocol=5)).decode("ascii")
                self._write_line({"key": key, "ok": True, "pickle": blob})
                self.done[key] = _unpickle(blob)  # what a resumed study reads back
            else:
                self._write_line({"key": key, "ok": True, "result": result})
                self.done[key] = json_roundtrip(result)
            self.failed.pop(key, None)
        else:
            if isinstance(error, BaseException):
                error = _error_record(error)
            self._write_line({"key": key, "ok": False, "error": error})
            self.failed[key] = error


def _unpickle(blob: str):
    return pickle.loads(base64.b64decode(blob))  # the study's own journal (see codec)


def _key(key):
    """Keys as JSON gives them back (tuples become lists, hence tuples again)."""
    if isinstance(key, (list, tuple)):
        return tuple(_key(k) for k in key)
    if isinstance(key, (np.integer,)):
        return int(key)
    return key


def _error_record(exc: BaseException) -> dict:
    return {"type": type(exc).__name__, "message": str(exc),
            "traceback": "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))}


def _call(function, key, item, roundtrip=True):
    """Run one task in a worker; an exception is returned as a record, not raised."""
    try:
        result = function(item)
        return key, True, json_roundtrip(result) if roundtrip else result
    except (KeyboardInterrupt, SystemExit, GeneratorExit):
        raise
    except BaseException as exc:  # recorded, and the others go on (a Rust
        return key, False, _error_record(exc)  # panic in a solver is a BaseException)


@dataclass
class RunOutcome:
    """What :func:`run_journaled` returns.

    Attributes
    ----------
    results : list
        The results of the runs that finished, in the order of ``keys``; with a journal, after
        the JSON round trip of :func:`json_roundtrip` (the same whether run now or read back).
    keys : list
        Their keys, in the same order.
    failures : dict
        ``key -> {"type", "message", "traceback"}`` of the runs that raised.
    resumed : int
        Runs read back from the journal instead of being run.
    """

    results: list = field(default_factory=list)
    keys: list = field(default_factory=list)
    failures: dict = field(default_factory=dict)
    resumed: int = 0


def run_journaled(function: Callable, items: Sequence, *, keys: Sequence | None = None,
                  jobs: int = 1, backend: str | None = None, scheduler: str | None = None,
                  journal: RunJournal | None = None, progress: bool = True,
                  desc: str = "runs") -> RunOutcome:
    """``function(item)`` for every item, on local workers or a cluster, each result journaled
    as it finishes.

    Parameters
    ----------
    function : callable
        One run; must be picklable (a module-level function) for every backend but the
        in-process one (``jobs=1`` with the default backend). With a ``journal`` its result
        must be JSON-serialisable (numpy scalars and arrays are converted).
    items : sequence
        One argument per run.
    keys : sequence, optional
        A JSON-serialisable key per run (default ``0, 1, ...``); the journal's runs are
        matched by key.
    jobs : int or None, optional
        Workers (default 1; ``-1`` for all cores; ``None``: joblib's own default, which an
        active ``joblib.parallel_config`` context sets). With ``"dask"`` and no
        ``scheduler``, the size of the local cluster (``None`` or ``-1``: one per core).
    backend : str, optional
        One of :data:`BACKENDS` (default ``"loky"``).
    scheduler : str, optional
        Address of a Dask scheduler or Ray cluster (default: start a local one).
    journal : RunJournal, optional
        Where each finished run is appended; the runs it already holds are not run again.
    progress : bool, optional
        Show a tqdm progress bar (default True).
    desc : str, optional
        The bar's label.

    Returns
    -------
    RunOutcome
        The results in the order of ``keys``, and the failures.

    Raises
    ------
    InvalidInputError
        For ``jobs`` 0 or not an integer, an unknown ``backend``, repeated keys, or a
        ``scheduler`` without ``"dask"`` or ``"ray"``.
    StudyInterruptedError
        If a worker died (for example killed); every run finished before is in the journal.
    KeyboardInterrupt
        On SIGINT, after the runs finished so far are journaled.
    ImportError
        If the backend's package is missing (the message says which extra installs it).

    Examples
    --------
    >>> outcome = run_journaled(abs, [-3, 1, -2], progress=False)
    >>> outcome.results, outcome.failures
    ([3, 1, 2], {})
    """
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, (int, np.integer))
                             or jobs == 0):
        raise InvalidInputError("jobs must be a non-zero integer (-1 for all cores) or None, "
                                f"got {jobs!r}")
    backend = "loky" if backend is None else backend
    if backend not in BACKENDS:
        raise InvalidInputError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if scheduler is not None and backend not in ("dask", "ray"):
        raise InvalidInputError(f"scheduler needs backend 'dask' or 'ray', got {backend!r}")
    items = list(items)
    keys = [_key(k) for k in (range(len(items)) if keys is None else keys)]
    if len(keys) != len(items) or len(set(keys)) != len(keys):
        raise InvalidInputError("keys must be unique, one per item")
    done = dict(journal.done) if journal is not None else {}
    todo = [(key, item) for key, item in zip(keys, items, strict=True) if key not in done]
    failures: dict = {}
    bar = None
    if progress:
        tqdm = import_optional("tqdm.auto", "a progress bar").tqdm
        bar = tqdm(total=len(items), initial=len(items) - len(todo), desc=desc, unit="run")
    try:
        roundtrip = journal is not None and journal.codec == "json"
        for key, ok, payload in _stream(function, todo, jobs, backend, scheduler, roundtrip):
            if ok:
                done[key] = payload
                if journal is not None:
                    journal.append(key, payload)
                    done[key] = journal.done[key]  # the value a resumed study reads back
            else:
                failures[key] = payload
                if journal is not None:
                    journal.append(key, error=payload)
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    ordered = [key for key in keys if key in done]
    return RunOutcome(results=[done[key] for key in ordered], keys=ordered, failures=failures,
                      resumed=len(items) - len(todo))


def _stream(function, todo, jobs, backend, scheduler, roundtrip):
    """``(key, ok, payload)`` as each run finishes."""
    if not todo:
        return
    if backend == "dask":
        yield from _dask_stream(function, todo, jobs, scheduler, roundtrip)
    elif backend == "ray":
        yield from _ray_stream(function, todo, scheduler, roundtrip)
    elif jobs == 1 and backend == "loky":
        for key, item in todo:
            yield _call(function, key, item, roundtrip)
    else:
        joblib = import_optional("joblib", "running jobs in parallel")
        parallel = joblib.Parallel(n_jobs=None if jobs is None else int(jobs), backend=backend,
                                   return_as="generator_unordered")
        try:
            yield from parallel(joblib.delayed(_call)(function, key, item, roundtrip)
                                for key, item in todo)
        except Exception as exc:
            if type(exc).__name__ == "TerminatedWorkerError":
                first = str(exc).split(". ")[0].strip()
                raise StudyInterruptedError(
                    f"a worker died before the study finished ({first}); the finished runs "
                    "are in the journal: rerun with resume to run the others") from exc
            raise


def _dask_stream(function, todo, jobs, scheduler, roundtrip):
    distributed = import_optional("dask.distributed", "the dask backend")
    cluster = None
    if scheduler is None:
        workers = (os.cpu_count() or 1) if jobs in (None, -1) else max(1, int(jobs))
        cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1,
                                           processes=True, dashboard_address=None)
        client = distributed.Client(cluster)
    else:
        client = distributed.Client(scheduler)
    try:
        futures = [client.submit(_call, function, key, item, roundtrip, pure=False)
                   for key, item in todo]
        for future in distributed.as_completed(futures):
            yield future.result()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _ray_stream(function, todo, scheduler, roundtrip):
    ray = import_optional("ray", "the ray backend")
    started = not ray.is_initialized()
    if started:
        ray.init(address=scheduler, include_dashboard=False, log_to_driver=False)
    try:
        remote = ray.remote(_call)
        pending = [remote.remote(function, key, item, roundtrip) for key, item in todo]
        while pending:
            finished, pending = ray.wait(pending, num_returns=1)
            yield ray.get(finished[0])
    finally:
        if started:
            ray.shutdown()


def add_resume_argument(parser: argparse.ArgumentParser, *, folder: str = "OUT") -> None:
    """Add a study command line's ``--resume`` flag (the journal's runs are kept).

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The command line's parser.
    folder : str, default "OUT"
        How the help names the output folder (the metavar of its ``--out``).

    Returns
    -------
    None

    Examples
    --------
    >>> parser = argparse.ArgumentParser()
    >>> add_resume_argument(parser)
    >>> parser.parse_args(["--resume"]).resume, parser.parse_args([]).resume
    (True, False)
    """
    parser.add_argument("--resume", action="store_true",
                        help=f"keep the runs already in {folder}/{JOURNAL_NAME} and run the "
                             "others")


def journaled_map(parser, function: Callable, items: Sequence, *, out, settings: dict,
                  resume: bool = False, jobs: int = 1, desc: str = "runs",
                  codec: str = "json", progress: bool = True) -> list:
    """A study command line's runs: ``[function(item) for item in items]``, journaled to
    ``out/runs.jsonl`` as each finishes, with the command line's exits for interrupts.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The command line's parser (its ``exit`` and ``prog`` are used).
    function, items, jobs, desc, progress
        As in :func:`robustlmi.apps.reporting.parallel_map`.
    out : str or Path
        The study's output folder, checked for writability before the first run.
    settings : dict
        What makes two runs of the study the same study (compared on resume).
    resume : bool, optional
        Keep the runs already in the journal (the command line's ``--resume``).
    codec : {"json", "pickle"}, optional
        As in :class:`RunJournal`.

    Returns
    -------
    list
        The results, in the order of ``items``.

    Raises
    ------
    SystemExit
        Status 2 for an unwritable ``out`` or a journal of other settings, 130 on SIGINT
        (the message says where the finished runs are), 3 if a worker died.
    RuntimeError
        If a run raised (after the others finished and were journaled).

    Examples
    --------
    >>> import argparse, tempfile
    >>> journaled_map(argparse.ArgumentParser(), abs, [-2, 3], out=tempfile.mkdtemp(),
    ...               settings={}, progress=False)
    [2, 3]
    """
    from robustlmi.apps.reporting import parallel_map

    out = Path(out)
    journal_path = out / JOURNAL_NAME
    try:
        journal = RunJournal(journal_path, settings, resume=resume, codec=codec,
                             argument="--out")
        return parallel_map(function, items, jobs=jobs, desc=desc, journal=journal,
                            progress=progress)
    except InvalidInputError as exc:
        parser.exit(2, f"{parser.prog}: error: {exc}\n")
    except StudyInterruptedError as exc:
        parser.exit(3, f"{parser.prog}: error: {exc}\n")
    except KeyboardInterrupt:
        parser.exit(130, f"{parser.prog}: interrupted: the finished runs are in "
                         f"{journal_path}; rerun with --resume to finish\n")
