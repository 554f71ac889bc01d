"""The study runner loses nothing: journaled runs, resume, recorded failures, killed workers,
interrupts and the cluster backends, each checked against the uninterrupted in-process run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from robustlmi.apps.runner import RunJournal, check_writable, json_roundtrip, run_journaled
from robustlmi.exceptions import InvalidInputError, StudyInterruptedError


def work(item):
    """A run whose result depends only on its item, with floats that must survive exactly."""
    rng = np.random.default_rng(item)
    return {"item": item, "x": rng.standard_normal(3), "nan": float("nan"),
            "big": float(rng.standard_normal() * 1e300)}


def fragile(item):
    if item % 3 == 1:
        raise ValueError(f"run {item} is bad")
    return item * item


class PanicException(BaseException):
    """What pyo3 raises for a Rust panic (a solver's): a BaseException, not an Exception."""


def panicking(item):
    if item == 1:
        raise PanicException("Eigval error")
    return item


def suicidal(item):
    if item == 2:
        os.kill(os.getpid(), signal.SIGKILL)
    return item


def same(a, b) -> bool:
    """Bit-identical, NaN included (equal JSON text; numpy arrays as lists)."""
    return (json.dumps(json_roundtrip(a), sort_keys=True)
            == json.dumps(json_roundtrip(b), sort_keys=True))


def test_journal_round_trip_is_exact_and_results_keep_key_order(tmp_path):
    journal = RunJournal(tmp_path / "runs.jsonl", {"seed": 1})
    outcome = run_journaled(work, [5, 3, 9], journal=journal, progress=False)
    reference = [json_roundtrip(work(i)) for i in (5, 3, 9)]
    assert same(outcome.results, reference)
    assert outcome.keys == [0, 1, 2]
    again = RunJournal(tmp_path / "runs.jsonl", {"seed": 1}, resume=True)
    assert same([again.done[k] for k in range(3)], reference)
    assert again.done[0]["x"] == work(5)["x"].tolist()  # exact floats, not rounded


def test_failed_runs_are_recorded_and_the_others_go_on(tmp_path):
    journal = RunJournal(tmp_path / "runs.jsonl", {})
    outcome = run_journaled(fragile, list(range(7)), journal=journal, progress=False)
    assert outcome.results == [i * i for i in range(7) if i % 3 != 1]
    assert sorted(outcome.failures) == [1, 4]
    assert outcome.failures[4]["type"] == "ValueError"
    assert "run 4 is bad" in outcome.failures[4]["message"]
    lines = (tmp_path / "runs.jsonl").read_text().splitlines()
    assert len(lines) == 1 + 7  # header and one line per run, failures included


def test_a_solver_panic_is_a_failed_run_but_an_interrupt_is_not():
    outcome = run_journaled(panicking, [0, 1, 2], progress=False)
    assert outcome.results == [0, 2] and outcome.failures[1]["type"] == "PanicException"

    def interrupted(item):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_journaled(interrupted, [0], progress=False)


def test_resume_runs_only_the_missing_and_equals_an_uninterrupted_run(tmp_path):
    items = list(range(10))
    full = run_journaled(work, items, progress=False)
    path = tmp_path / "runs.jsonl"
    journal = RunJournal(path, {"n": 10})
    run_journaled(work, items[:4], keys=range(4), journal=journal, progress=False)
    with open(path, "a") as handle:  # a crash in the middle of a line
        handle.write('{"key": 4, "ok": true, "res')
    calls = []

    def counting(item):
        calls.append(item)
        return work(item)

    resumed = RunJournal(path, {"n": 10}, resume=True)
    outcome = run_journaled(counting, items, journal=resumed, progress=False)
    assert calls == items[4:]
    assert outcome.resumed == 4
    assert same(outcome.results, full.results)
    # the cut line is gone and every line is JSON again
    assert all(json.loads(line) for line in path.read_text().splitlines())


def test_resume_refuses_other_settings_and_foreign_files(tmp_path):
    path = tmp_path / "runs.jsonl"
    RunJournal(path, {"seed": 0, "runs": 5})
    with pytest.raises(InvalidInputError, match="other settings.*seed"):
        RunJournal(path, {"seed": 1, "runs": 5}, resume=True)
    other = tmp_path / "notes.jsonl"
    other.write_text("hello\n")
    with pytest.raises(InvalidInputError, match="not a run journal"):
        RunJournal(other, {}, resume=True)


def test_unwritable_folder_is_refused_before_any_run(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(InvalidInputError, match="out: cannot write"):
        check_writable(blocker / "sub" / "report.json")
    with pytest.raises(InvalidInputError, match="journal: cannot write"):
        RunJournal(blocker / "runs.jsonl", {})


@pytest.mark.parametrize("kwargs, match", [
    (dict(jobs=0), "jobs must be a non-zero integer"),
    (dict(jobs=True), "jobs must be a non-zero integer"),
    (dict(backend="spark"), "backend must be one of"),
    (dict(scheduler="tcp://x:1"), "scheduler needs backend"),
    (dict(keys=[0, 0, 1]), "keys must be unique"),
])
def test_bad_arguments_are_refused(kwargs, match):
    with pytest.raises(InvalidInputError, match=match):
        run_journaled(abs, [1, 2, 3], progress=False, **kwargs)


def test_parallel_equals_in_process(tmp_path):
    local = run_journaled(work, list(range(8)), progress=False)
    parallel = run_journaled(work, list(range(8)), jobs=2, progress=False)
    assert same(local.results, parallel.results)
    import joblib

    with joblib.parallel_config(n_jobs=2):  # jobs=None: joblib's default, set by the context
        contextual = run_journaled(work, list(range(8)), jobs=None, progress=False)
    assert same(local.results, contextual.results)


def test_a_killed_worker_keeps_the_finished_runs_and_resume_completes(tmp_path):
    path = tmp_path / "runs.jsonl"
    journal = RunJournal(path, {})
    with pytest.raises(StudyInterruptedError, match="rerun with resume"):
        run_journaled(suicidal, list(range(6)), jobs=2, journal=journal, progress=False)
    kept = RunJournal(path, {}, resume=True)
    assert 2 not in kept.done
    outcome = run_journaled(abs, list(range(6)), journal=kept, progress=False)
    assert outcome.results == [0, 1, 2, 3, 4, 5]  # kept runs read back, the rest run now


def test_sigint_leaves_a_valid_journal_and_resume_completes(tmp_path):
    """A study process interrupted with SIGINT: every line of its journal is a run, and the
    resumed study's results equal an uninterrupted one's."""
    path = tmp_path / "runs.jsonl"
    script = textwrap.dedent(f"""
        import os, signal, sys, time
        sys.path.insert(0, {os.getcwd()!r})
        from robustlmi.apps.runner import RunJournal, run_journaled
        from tests.test_runner import work

        def slow(item):
            if item == 3:
                os.kill(os.getpid(), signal.SIGINT)
            return work(item)

        journal = RunJournal({str(path)!r}, {{"n": 8}})
        try:
            run_journaled(slow, list(range(8)), journal=journal, progress=False)
        except KeyboardInterrupt:
            sys.exit(130)
    """)
    finished = subprocess.run([sys.executable, "-c", script], capture_output=True, timeout=120)
    assert finished.returncode == 130, finished.stderr.decode()
    kept = RunJournal(path, {"n": 8}, resume=True)
    assert sorted(kept.done) == [0, 1, 2]
    outcome = run_journaled(work, list(range(8)), journal=kept, progress=False)
    assert same(outcome.results, run_journaled(work, list(range(8)), progress=False).results)


def test_local_dask_cluster_equals_in_process():
    pytest.importorskip("dask.distributed")
    items = list(range(6))
    cluster = run_journaled(work, items, jobs=2, backend="dask", progress=False)
    assert same(cluster.results, run_journaled(work, items, progress=False).results)


def test_ray_equals_in_process():
    pytest.importorskip("ray")
    items = list(range(4))
    cluster = run_journaled(work, items, backend="ray", progress=False)
    assert same(cluster.results, run_journaled(work, items, progress=False).results)


class Opaque:
    """A result JSON cannot hold (the glucose study's runs are such objects)."""

    def __init__(self, item):
        self.item, self.values = item, np.random.default_rng(item).standard_normal(4)


def opaque(item):
    return Opaque(item)


def test_pickle_codec_keeps_objects_and_resumes(tmp_path):
    path = tmp_path / "runs.jsonl"
    journal = RunJournal(path, {"n": 4}, codec="pickle")
    first = run_journaled(opaque, [0, 1], keys=[0, 1], journal=journal, progress=False)
    assert [r.item for r in first.results] == [0, 1]
    assert all(json.loads(line) for line in path.read_text().splitlines())  # JSON lines
    resumed = RunJournal(path, {"n": 4}, codec="pickle", resume=True)
    outcome = run_journaled(opaque, [0, 1, 2, 3], journal=resumed, progress=False)
    assert outcome.resumed == 2 and [r.item for r in outcome.results] == [0, 1, 2, 3]
    assert np.array_equal(outcome.results[1].values, Opaque(1).values)
    with pytest.raises(InvalidInputError, match="other settings"):
        RunJournal(path, {"n": 4}, resume=True)  # a JSON journal is not the pickle one
    with pytest.raises(InvalidInputError, match="codec"):
        RunJournal(tmp_path / "x.jsonl", {}, codec="yaml")
