"""Docstring drift tests, and the docs quickstart run as a user would run it.

Every public name of the ``robustlmi`` package (the functions and classes in each module's
``__all__``) must keep a complete numpydoc docstring:

* a function needs the sections Returns and Examples; Parameters when it takes parameters;
  Raises when its own body holds a ``raise`` statement (read with :mod:`ast` from its source;
  a ``raise`` in a nested function does not count). A ``Raises`` section whose only entry is
  ``None`` is refused: a function that raises nothing has no Raises section;
* a class needs a summary line and a Parameters or an Attributes section.

The per-parameter test, in the style of python-control's ``control/tests/docstrings_test.py``,
reads :func:`inspect.signature` of each public function, and of each public class whose
docstring has a Parameters section (its ``__init__``, or the fields of a dataclass), and fails
when a parameter is not documented in the Parameters (or Other Parameters) section. A line
``a, b : type`` documents both ``a`` and ``b``; ``*args`` and ``**kwargs`` are documented under
their own name with their stars (``*args``, ``**options``); ``self`` and ``cls`` are skipped.
A failure names the object and the parameters it does not document.

The docstrings are parsed with :mod:`numpydoc.docscrape`, as python-control does. Modules are
found by walking the package, so a module that lands later is checked from then on. A failure
names the object and the sections it lacks.

The last test copies the first code block of the docs quickstart
(``docs/tutorials/plot_01_quickstart.py``) into a fresh Python process and checks that it prints
a certified gain.
"""

from __future__ import annotations

import ast
import importlib
import inspect
import os
import pkgutil
import re
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import pytest

import robustlmi

docscrape = pytest.importorskip(
    "numpydoc.docscrape", reason="numpydoc is needed for the docstring drift test"
)

ROOT = Path(__file__).resolve().parents[1]
QUICKSTART = ROOT / "docs" / "tutorials" / "plot_01_quickstart.py"

FUNCTION_SECTIONS = ("Parameters", "Returns", "Raises", "Examples")


def _public_modules() -> list[str]:
    """Every importable, non-private module of the package (the package itself included)."""
    names = [robustlmi.__name__]
    for info in pkgutil.walk_packages(robustlmi.__path__, prefix="robustlmi."):
        if any(part.startswith("_") for part in info.name.split(".")):
            continue
        names.append(info.name)
    return sorted(names)


def _import_all() -> tuple[list[object], dict[str, str]]:
    """The importable public modules, and ``{name: error}`` for those that fail to import.

    A missing optional dependency (``ImportError``) skips a module; any other exception is
    kept, and ``test_public_modules_import`` reports it.
    """
    modules, broken = [], {}
    for module_name in _public_modules():
        try:
            modules.append(importlib.import_module(module_name))
        except ImportError:
            continue
        except Exception as exc:  # noqa: BLE001 - reported by a test, not at collection
            broken[module_name] = f"{type(exc).__name__}: {exc}"
    return modules, broken


MODULES, BROKEN = _import_all()


def _public_objects() -> list[tuple[str, object]]:
    """``(qualified name, object)`` for each function and class in some module's ``__all__``.

    A name re-exported by several modules is checked once, under the module that defines it.
    """
    found: dict[str, object] = {}
    for module in MODULES:
        for name in getattr(module, "__all__", ()):
            obj = getattr(module, name, None)
            if not (inspect.isfunction(obj) or inspect.isclass(obj)):
                continue
            home = getattr(obj, "__module__", None) or module.__name__
            if not home.startswith("robustlmi"):
                continue
            found.setdefault(f"{home}.{obj.__qualname__}", obj)
    return sorted(found.items())


def missing_sections(obj) -> set[str]:
    """The required numpydoc sections that ``obj``'s docstring lacks."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # docscrape warns on unknown sections; not our check
        if inspect.isclass(obj):
            doc = docscrape.ClassDoc(obj, config={"show_class_members": False})
            missing = set()
            own = inspect.getdoc(obj) or ""
            if not doc["Summary"] or own.startswith(obj.__name__ + "("):  # dataclass default
                missing.add("Summary")
            if not (doc["Parameters"] or doc["Attributes"]):
                missing.add("Parameters or Attributes")
            return missing
        doc = docscrape.FunctionDoc(obj)
        required = set(FUNCTION_SECTIONS)
        if not _parameters(obj):
            required.discard("Parameters")
        if not raises_in_body(obj):
            required.discard("Raises")
        missing = {section for section in required if not doc[section]}
        if any("None" in (entry.name.strip(), entry.type.strip()) for entry in doc["Raises"]):
            missing.add("Raises (not `None`: drop the section)")
        return missing


def _parameters(obj) -> list[inspect.Parameter]:
    """The parameters of ``obj``'s signature, ``self`` and ``cls`` left out.

    A class without a signature of its own (an exception that keeps the built-in
    ``__init__``) has none to check.
    """
    try:
        signature = inspect.signature(obj)
    except (TypeError, ValueError):
        return []
    return [p for p in signature.parameters.values() if p.name not in ("self", "cls")]


class _OwnRaise(ast.NodeVisitor):
    """Finds a ``raise`` that leaves a function body.

    Nested functions, lambdas and classes are not looked into (they raise on their own
    account), and a ``raise X`` inside a ``try`` whose ``except X`` (or ``except Exception``)
    catches it in the same body does not leave it.
    """

    def __init__(self) -> None:
        self.found = False
        self.caught: list[set[str]] = []  # the exception names caught around this point

    def visit_Raise(self, node: ast.Raise) -> None:  # noqa: N802 - ast.NodeVisitor API
        raised = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
        name = raised.id if isinstance(raised, ast.Name) else None
        if not any(name in names or "*" in names for names in self.caught):
            self.found = True

    def visit_Try(self, node: ast.Try) -> None:  # noqa: N802 - ast.NodeVisitor API
        names = set()
        for handler in node.handlers:
            types = handler.type.elts if isinstance(handler.type, ast.Tuple) else [handler.type]
            for kind in types:
                if kind is None or (isinstance(kind, ast.Name)
                                    and kind.id in ("Exception", "BaseException")):
                    names.add("*")
                elif isinstance(kind, ast.Name):
                    names.add(kind.id)
        self.caught.append(names)
        for statement in node.body:
            self.visit(statement)
        self.caught.pop()
        for statement in [*node.handlers, *node.orelse, *node.finalbody]:
            self.visit(statement)

    def _skip(self, node: ast.AST) -> None:
        """A nested function, lambda or class raises on its own account."""

    visit_FunctionDef = visit_AsyncFunctionDef = visit_Lambda = visit_ClassDef = _skip  # noqa: N815


def raises_in_body(func) -> bool:
    """Whether the body of ``func`` itself (not a nested function) holds a ``raise``."""
    try:
        source = textwrap.dedent(inspect.getsource(func))
    except (OSError, TypeError):
        return True  # no source to read: keep the section required
    tree = ast.parse(source)
    definition = tree.body[0]
    visitor = _OwnRaise()
    for statement in definition.body:
        visitor.visit(statement)
    return visitor.found


def _documented_names(doc) -> set[str]:
    """The names of the Parameters and Other Parameters sections (``a, b`` gives both)."""
    names = set()
    for section in ("Parameters", "Other Parameters"):
        for entry in doc[section]:
            names |= {part.strip() for part in entry.name.split(",") if part.strip()}
    return names


_STARS = {inspect.Parameter.VAR_POSITIONAL: "*", inspect.Parameter.VAR_KEYWORD: "**"}


def undocumented_parameters(obj) -> list[str] | None:
    """The parameters of ``obj`` its docstring does not document, in signature order.

    ``*args`` and ``**kwargs`` are looked up with their stars. ``None`` for a class whose
    docstring has no Parameters section (it documents Attributes, and is not checked here).
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if inspect.isclass(obj):
            doc = docscrape.ClassDoc(obj, config={"show_class_members": False})
            if not doc["Parameters"]:
                return None
        else:
            doc = docscrape.FunctionDoc(obj)
    documented = _documented_names(doc)
    names = [_STARS.get(p.kind, "") + p.name for p in _parameters(obj)]
    return [name for name in names if name not in documented]


PUBLIC = _public_objects()


def test_public_modules_import():
    assert not BROKEN, BROKEN


def test_public_names_were_found():
    names = {name for name, _ in PUBLIC}
    assert "robustlmi.update.robust_policy_update" in names
    assert "robustlmi.critic.fit_value_function" in names


@pytest.mark.parametrize(("qualname", "obj"), PUBLIC, ids=[name for name, _ in PUBLIC])
def test_docstring_sections(qualname, obj):
    missing = missing_sections(obj)
    assert not missing, f"{qualname} lacks the docstring section(s) {sorted(missing)}"


def _raises_caught():
    try:
        raise KeyError("caught below")
    except KeyError:
        return None


def _raises_nested():
    def inner():
        raise ValueError("nested")

    return inner


def _raises_reraised():
    try:
        return 1 / 0
    except ZeroDivisionError as error:
        raise ValueError("no") from error


def test_raise_rule():
    """The Raises rule reads the function's own body: caught and nested raises do not count."""
    assert not raises_in_body(_raises_caught)
    assert not raises_in_body(_raises_nested)
    assert raises_in_body(_raises_reraised)
    raise_free = [name for name, obj in PUBLIC if inspect.isfunction(obj)
                  and not raises_in_body(obj)]
    assert raise_free, "every public function raises?"


@pytest.mark.parametrize(("qualname", "obj"), PUBLIC, ids=[name for name, _ in PUBLIC])
def test_every_parameter_documented(qualname, obj):
    missing = undocumented_parameters(obj)
    if missing is None:
        pytest.skip(f"{qualname} documents Attributes, not Parameters")
    assert not missing, f"{qualname} does not document the parameter(s) {missing}"


def quickstart_code() -> str:
    """The first code block of the quickstart tutorial, as the rendered page shows it.

    The tutorial is a sphinx-gallery script: a module docstring, then code blocks separated by
    ``# %%`` text blocks.
    """
    source = QUICKSTART.read_text()
    match = re.match(r'\s*(?:r?"""(?:.*?)""")\n(.*?)(?=^# %%|\Z)', source, re.S | re.M)
    assert match, "the quickstart has no code block after its docstring"
    return match.group(1).strip() + "\n"


def test_quickstart_runs_in_a_fresh_session(tmp_path):
    code = quickstart_code()
    assert 10 <= len(code.splitlines()) <= 30, "the quickstart block should stay ~20 lines"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["MPLBACKEND"] = "Agg"
    completed = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
        cwd=tmp_path, env=env,
    )
    assert completed.returncode == 0, completed.stderr
    out = completed.stdout
    assert "certified" in out, out
    assert re.search(r"K_new\s*=\s*\[\[", out), out
