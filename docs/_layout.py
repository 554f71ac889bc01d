"""The package's layout as its imports show it: one row per module, with what it imports.

Used by ``conf.py`` to write the *Layout* page at build time (so the table cannot go stale) and
by ``tests/test_layout.py`` to hold the core to its contract: nothing outside
``robustlmi.apps`` imports ``robustlmi.apps``.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "robustlmi"


def module_name(path: Path) -> str:
    """``robustlmi/apps/glucose_cli.py`` -> ``robustlmi.apps.glucose_cli``."""
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = frozenset(module_name(p) for p in PACKAGE.rglob("*.py"))


def imported_modules(path: Path) -> set[str]:
    """The ``robustlmi`` modules that ``path`` imports anywhere (functions included)."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            # "from robustlmi.apps import glucose_study" imports robustlmi.apps.glucose_study;
            # "from robustlmi.update import robust_policy_update" imports robustlmi.update
            for alias in node.names:
                child = f"{target}.{alias.name}"
                found.add(child if child in MODULES else target)
    return {m for m in found if m in MODULES and m != name}


def layout() -> list[tuple[str, str, list[str]]]:
    """``(module, first line of its docstring, sorted robustlmi imports)`` for every module."""
    rows = []
    for path in sorted(PACKAGE.rglob("*.py")):
        doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or ""
        summary = doc.split("\n\n")[0].replace("\n", " ")
        rows.append((module_name(path), summary, sorted(imported_modules(path))))
    return rows


def markdown() -> str:
    """The layout as a Markdown table, core first, then the applications."""
    lines = ["| module | role | imports (within robustlmi) |", "| --- | --- | --- |"]
    rows = layout()
    for apps in (False, True):
        for name, role, imports in rows:
            if name.startswith("robustlmi.apps") == apps:
                shown = ", ".join(f"`{m.removeprefix('robustlmi.')}`" for m in imports) or "–"
                lines.append(f"| `{name}` | {role.replace('|', '/')} | {shown} |")
    return "\n".join(lines) + "\n"
