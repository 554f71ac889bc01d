"""Packaging and entry points: one version, the license metadata, the typing marker, and the
errors an entry point gives when an optional extra is missing."""

from __future__ import annotations

import sys
from importlib import metadata
from pathlib import Path

import pytest

import robustlmi
from robustlmi._optional import EXTRAS, import_optional, install_hint
from robustlmi.exceptions import InvalidInputError

ROOT = Path(__file__).resolve().parents[1]


def _pyproject() -> dict:
    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11
    return tomllib.loads(ROOT.joinpath("pyproject.toml").read_text())


def test_one_version_in_the_metadata_and_the_package():
    project = _pyproject()["project"]
    assert "version" not in project and "version" in project["dynamic"]
    assert metadata.version("robustlmi") == robustlmi.__version__


def test_license_and_typing_marker_are_shipped():
    meta = metadata.metadata("robustlmi")
    assert meta["License-Expression"] == "BSD-3-Clause"
    assert "BSD 3-Clause License" in ROOT.joinpath("LICENSE").read_text()
    assert Path(robustlmi.__file__).with_name("py.typed").is_file()


def test_every_optional_module_maps_to_a_declared_extra():
    extras = _pyproject()["project"]["optional-dependencies"]
    for module, extra in EXTRAS.items():
        assert any(requirement.startswith(module) for requirement in extras[extra]), module


def test_missing_extra_names_the_command_that_installs_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "joblib", None)
    with pytest.raises(ImportError, match=r"the safety study needs joblib.*robustlmi\[study\]"):
        import_optional("joblib", "the safety study")
    assert install_hint("plot") == 'pip install "robustlmi[plot]"'


def test_safety_study_cli_without_joblib_says_what_to_install(monkeypatch, capsys, tmp_path):
    from robustlmi.apps import safety_study as study

    monkeypatch.setitem(sys.modules, "joblib", None)
    with pytest.raises(SystemExit) as stop:
        study.main(["--runs", "1", "--jobs", "2", "--no-progress", "--out", str(tmp_path)])
    assert stop.value.code == 2
    assert 'pip install "robustlmi[study]"' in capsys.readouterr().err
    assert not any(tmp_path.iterdir())  # stopped before any run


def test_glucose_cli_plot_without_matplotlib_stops_before_the_run(monkeypatch, capsys, tmp_path):
    from robustlmi.apps.glucose_cli import main

    monkeypatch.setitem(sys.modules, "matplotlib", None)
    monkeypatch.delitem(sys.modules, "robustlmi.apps.glucose_plots", raising=False)
    with pytest.raises(SystemExit) as stop:
        main(["--hours", "1", "--plot", str(tmp_path / "day.png"), "--no-progress"])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert "--plot" in err and 'pip install "robustlmi[plot]"' in err


def test_glucose_cli_version(capsys):
    from robustlmi.apps.glucose_cli import main

    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0
    assert capsys.readouterr().out.strip() == f"robustlmi-glucose {robustlmi.__version__}"


def test_help_texts_point_to_no_repository_path():
    from robustlmi.apps.glucose_cli import build_parser

    assert "docs/" not in build_parser().format_help()


def test_parallel_map_keeps_order_and_checks_jobs():
    from robustlmi.apps.reporting import parallel_map

    assert parallel_map(abs, [-3, 1, -2], jobs=2, progress=False) == [3, 1, 2]
    assert parallel_map(abs, [-3, 1, -2], jobs=1, progress=False) == [3, 1, 2]
    for jobs in (0, 1.5, True):
        with pytest.raises(InvalidInputError, match="jobs"):
            parallel_map(abs, [1], jobs=jobs)
