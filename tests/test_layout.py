"""The layer contract: the core library never imports the applications (``robustlmi.apps``)."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _layout():
    spec = importlib.util.spec_from_file_location("_layout", ROOT / "docs" / "_layout.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_no_core_module_imports_the_applications():
    layout = _layout()
    offenders = {
        name: [m for m in imports if m.startswith("robustlmi.apps")]
        for name, _, imports in layout.layout()
        if not name.startswith("robustlmi.apps")
    }
    assert not {name: bad for name, bad in offenders.items() if bad}
    # the scan sees imports inside functions too: it finds the apps' own imports of each other
    assert "robustlmi.apps.glucose_study" in layout.imported_modules(
        ROOT / "robustlmi" / "apps" / "glucose_cli.py")


def test_importing_the_whole_core_loads_no_application():
    layout = _layout()
    core = [name for name, _, _ in layout.layout()
            if not name.startswith("robustlmi.apps") and not name.endswith("__main__")]
    code = ("import importlib, sys\n"
            f"for name in {core!r}:\n"
            "    importlib.import_module(name)\n"
            "print(sorted(m for m in sys.modules if m.startswith('robustlmi.apps')))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT).stdout
    assert out.strip() == "[]"
    assert len(core) > 15


#: Longest function the core may hold, in lines of code (its docstring not counted).
MAX_FUNCTION_LINES = 120


def test_no_core_function_is_longer_than_the_limit():
    """Keep each function short enough to read at once: every function of the core (outside
    ``robustlmi.apps`` and the derivation registry ``robustlmi.derivations``) has at most
    ``MAX_FUNCTION_LINES`` lines of code."""
    import ast

    too_long = []
    for path in (ROOT / "robustlmi").rglob("*.py"):
        if {"apps", "derivations"} & set(path.relative_to(ROOT).parts):
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            lines = node.end_lineno - node.lineno + 1
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) \
                    and isinstance(first.value.value, str):
                lines -= first.end_lineno - first.lineno + 1
            if lines > MAX_FUNCTION_LINES:
                too_long.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name} ({lines})")
    assert not too_long
