"""The safety study loses nothing: its journal, resume after an interrupt, an unwritable output
folder refused before any run, and the Dask backend, each against the uninterrupted run."""

from __future__ import annotations

import json

import pytest

from robustlmi.apps import safety_study as study

SMALL = dict(states=(2, 2), n_iterations=1, progress=False)


def counts(report: dict) -> str:
    """The report without the parts that may differ between runs of the same study."""
    kept = {k: v for k, v in report.items() if k not in ("timing", "resumed_runs", "settings")}
    return json.dumps(kept, sort_keys=True)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("reference")
    return study.safety_study(6, seed=3, out=out, **SMALL), out


def test_journal_has_one_line_per_run_and_the_report_equals_the_unjournaled_one(reference):
    report, out = reference
    lines = (out / "runs.jsonl").read_text().splitlines()
    assert json.loads(lines[0])["settings"]["seed"] == 3
    assert sorted(json.loads(line)["key"] for line in lines[1:]) == list(range(6))
    assert report["failed_runs"] == [] and report["resumed_runs"] == 0
    assert counts(study.safety_study(6, seed=3, **SMALL)) == counts(report)


def test_resume_after_an_interrupt_equals_the_uninterrupted_report(reference, tmp_path):
    report, out = reference
    lines = (out / "runs.jsonl").read_text().splitlines()
    # the study was stopped after three runs, in the middle of writing the fourth
    (tmp_path / "runs.jsonl").write_text("\n".join(lines[:4]) + "\n" + lines[4][:25])
    resumed = study.safety_study(6, seed=3, out=tmp_path, resume=True, **SMALL)
    assert resumed["resumed_runs"] == 3
    assert counts(resumed) == counts(report)


def test_resume_refuses_a_journal_of_another_study(reference, tmp_path):
    _, out = reference
    (tmp_path / "runs.jsonl").write_text((out / "runs.jsonl").read_text())
    with pytest.raises(study.InvalidInputError, match="other settings.*seed"):
        study.safety_study(6, seed=4, out=tmp_path, resume=True, **SMALL)


def test_unwritable_out_is_refused_before_any_run(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(SystemExit) as stop:
        study.main(["--runs", "2", "--no-progress", "--out", str(blocker / "study")])
    assert stop.value.code == 2
    assert "out: cannot write" in capsys.readouterr().err


def test_failed_runs_are_reported_and_the_others_go_on(tmp_path, monkeypatch):
    real = study._run_index

    def flaky(index, *args):
        if index == 1:
            raise RuntimeError("solver crashed")
        return real(index, *args)

    monkeypatch.setattr(study, "_run_index", flaky)
    report = study.safety_study(3, seed=3, out=tmp_path, **SMALL)
    assert report["runs"] == 2
    assert report["failed_runs"] == [{"index": 1, "type": "RuntimeError",
                                      "message": "solver crashed"}]
    entries = [json.loads(line) for line in (tmp_path / "runs.jsonl").read_text().splitlines()]
    assert [e["ok"] for e in entries[1:]].count(False) == 1


def test_local_dask_cluster_equals_one_job(reference, tmp_path):
    pytest.importorskip("dask.distributed")
    report, _ = reference
    cluster = study.safety_study(6, seed=3, n_jobs=2, backend="dask", out=tmp_path, **SMALL)
    assert counts(cluster) == counts(report)


def test_glucose_learning_study_resumes_to_the_uninterrupted_summary(tmp_path):
    """The glucose learning study journals each run; a resumed study (half the journal kept,
    a crash in the middle of the next line) writes the same summary as an uninterrupted one."""
    from robustlmi.apps.glucose_learning_study import main

    small = ["--jobs", "1", "--seeds", "1", "--cases", "1", "--scenarios", "fasting",
             "--hours", "0.25", "--no-variants"]
    full, resumed = tmp_path / "full", tmp_path / "resumed"
    assert main(["--out", str(full), *small]) == 0
    lines = (full / "runs.jsonl").read_text().splitlines()
    resumed.mkdir()
    (resumed / "runs.jsonl").write_text("\n".join(lines[:3]) + "\n" + lines[3][:40])
    assert main(["--out", str(resumed), *small, "--resume"]) == 0
    a, b = (json.loads((d / "summary.json").read_text()) for d in (full, resumed))
    assert json.dumps(untimed([a["aggregates"], a["runs"]]), sort_keys=True) == json.dumps(
        untimed([b["aggregates"], b["runs"]]), sort_keys=True)


def untimed(value):
    """``value`` without its wall-clock entries (keys ending in ``time_s``)."""
    if isinstance(value, dict):
        return {k: untimed(v) for k, v in value.items() if not k.endswith("time_s")}
    if isinstance(value, list):
        return [untimed(v) for v in value]
    return value
