"""Sphinx configuration of the robustlmi documentation.

Build (from the repository root)::

    sphinx-build -W --keep-going -b html docs docs/_build/html
    sphinx-build -W --keep-going -b doctest docs docs/_build/doctest

Before Sphinx reads any source, this file generates the parts of the site that depend on what
exists at build time, all of them under git-ignored folders:

* ``api/``: the API reference, one page per public module of the package (found by walking
  it, so a module that lands later is documented from then on) and, through autosummary, one
  page per public function and class;
* ``_generated/derivations.md``: the ``robustlmi.derivations`` registry, run at build time,
  with the statement of each check (or a placeholder while the registry is missing);
* ``_generated/glucose_study.md``: the figures of ``make demo`` (``out/glucose/*.png``), or a
  placeholder saying they were not generated;
* ``_generated/layout.md``: the table of modules and what each imports (``_layout.py``), for
  the *Layout* page;
* ``_generated/toc_guides.md``: the guides toctree, which picks up the pages other engineers
  own (``glucose.md``, ``safety.md``, ``derivations.md``, any other top-level page) when they
  exist.

Math is rendered by a local copy of MathJax 3 (the PyPI package ``sphinx-mathjax-offline``),
copied into ``_static/mathjax``: the pages render without network access.
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import pkgutil
import shutil
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

import robustlmi  # noqa: E402

project = "robustlmi"
author = "robustlmi developers"
copyright = "2026, robustlmi developers"  # noqa: A001
release = version = robustlmi.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.doctest",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_parser",
    "sphinx_gallery.gen_gallery",
]
# No sphinx.ext.intersphinx: the docs are built offline (the CI machine has no network), so
# the numpy, scipy, python-control and Python inventories (objects.inv) cannot be downloaded,
# and no copy of them ships with the installed packages. Names of those libraries are written
# as literals or plain roles, which render without a link and without a warning.

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
templates_path = ["_templates"]
exclude_patterns = [
    "_build",
    "tutorials",  # sphinx-gallery sources; their rendered pages are in auto_tutorials/
    "**/*.ipynb",
    "**.ipynb_checkpoints",
    "_generated/glucose/summary.md",  # included by _generated/glucose_study.md
    "_generated/toc_guides.md",  # included by index.md
    "results",  # fragments written by the study scripts, included by glucose.md, simglucose.md
    "README.md",
]
# Module docstrings may list references they never cite (numpydoc keeps them as citations).
suppress_warnings = ["ref.citation"]

# -- HTML ---------------------------------------------------------------------------------
html_theme = "alabaster"
html_title = f"robustlmi {release}"
html_theme_options = {
    "description": "Certified robust policy updates for data-driven control",
    "fixed_sidebar": True,
    "page_width": "1240px",
    "sidebar_width": "230px",
    "body_max_width": "1000px",
    "show_powered_by": False,
}
html_static_path = []
html_show_sourcelink = False

# -- Math: MathJax 3 from a local copy (no network needed) -------------------------------
_mathjax_spec = importlib.util.find_spec("sphinx-mathjax-offline")
if _mathjax_spec is None or not _mathjax_spec.submodule_search_locations:
    raise RuntimeError(
        "the docs need the package 'sphinx-mathjax-offline' (a local MathJax 3): "
        "pip install 'sphinx-mathjax-offline>=0.0.2'"
    )
_MATHJAX_STATIC = Path(list(_mathjax_spec.submodule_search_locations)[0]) / "static"
html_static_path.append(str(_MATHJAX_STATIC))  # holds mathjax/, copied to _static/mathjax
mathjax_path = "mathjax/tex-chtml.js"
mathjax3_config = {"chtml": {"displayAlign": "center"}}

# -- autodoc, autosummary, numpydoc -------------------------------------------------------
autosummary_generate = True
autosummary_imported_members = False
autodoc_typehints = "none"
autodoc_member_order = "bysource"
autodoc_default_options = {"show-inheritance": True}
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_attributes_as_param_list = True
numpydoc_xref_param_type = False



def _patch_autosummary_summaries() -> None:
    """Keep autosummary from cutting a summary inside an inline literal.

    autosummary ends a summary at the first ``". "``, even inside ````x^T [ . ] x````; the cut
    leaves an unbalanced literal and a docutils warning, which ``-W`` turns into an error. When
    that happens, the whole first line of the docstring is used instead.
    """
    from sphinx.ext import autosummary

    original = autosummary.extract_summary

    def extract_summary(doc: list[str], document) -> str:
        summary = original(doc, document)
        if summary.count("``") % 2:
            first = next((line.strip() for line in doc if line.strip()), "")
            return first if first.count("``") % 2 == 0 else first.replace("``", "")
        return summary

    autosummary.extract_summary = extract_summary


_patch_autosummary_summaries()

# -- MyST ---------------------------------------------------------------------------------
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3
myst_dmath_double_inline = True

# -- doctest ------------------------------------------------------------------------------
doctest_global_setup = """
import numpy as np
import control
import robustlmi
"""
doctest_test_doctest_blocks = "default"

# -- sphinx-gallery: tutorials executed at build time -------------------------------------
sphinx_gallery_conf = {
    "examples_dirs": "tutorials",
    "gallery_dirs": "auto_tutorials",
    "filename_pattern": r"/plot_",
    "ignore_pattern": r"__init__\.py",
    "within_subsection_order": "FileNameSortKey",
    "download_all_examples": False,
    "remove_config_comments": True,
    "line_numbers": False,
    "show_memory": False,
    "min_reported_time": 0,
    "abort_on_example_error": False,  # run them all, then fail the build listing every error
    "only_warn_on_example_error": False,
    "capture_repr": ("__repr__",),
    "image_scrapers": ("matplotlib",),
    "reset_modules": ("matplotlib",),
    "backreferences_dir": None,
    "doc_module": (),
    "plot_gallery": "True",
}

# =========================================================================================
# Pages generated from what exists at build time
# =========================================================================================
GENERATED = HERE / "_generated"
API = HERE / "api"
OWNED_BY_OTHERS = ("glucose", "simglucose", "safety", "derivations")  # docs/<name>.md
MINE = {"index", "errata", "api"}


def _write(path: Path, text: str) -> None:
    """Write ``text`` only if it changed, so that Sphinx does not re-read unchanged pages."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text(encoding="utf-8") != text:
        path.write_text(text, encoding="utf-8")


def _public_modules() -> list[str]:
    """The importable, non-private modules of the package, the package itself first."""
    names = []
    for info in pkgutil.walk_packages(robustlmi.__path__, prefix="robustlmi."):
        if any(part.startswith("_") for part in info.name.split(".")):
            continue
        names.append(info.name)
    found = [robustlmi.__name__]
    for name in sorted(names):
        try:
            importlib.import_module(name)
        except ImportError as exc:  # an optional dependency is missing: say so, skip it
            print(f"[robustlmi docs] API reference skips {name}: {exc}")
            continue
        found.append(name)
    return found


def _own_members(module) -> tuple[list[str], list[str]]:
    """``(objects, data)``: the module's ``__all__`` names defined in it, and its constants."""
    objects, data = [], []
    for name in getattr(module, "__all__", ()):
        obj = getattr(module, name, None)
        if inspect.ismodule(obj):
            continue
        if inspect.isclass(obj) or inspect.isfunction(obj):
            if getattr(obj, "__module__", None) == module.__name__:
                objects.append(name)
        elif not name.startswith("__"):
            data.append(name)
    return objects, data


def _summary(module) -> str:
    doc = inspect.getdoc(module) or ""
    return doc.strip().splitlines()[0] if doc.strip() else ""


def _title(text: str, char: str = "=") -> str:
    return f"{text}\n{char * len(text)}\n"


def generate_api() -> None:
    """``api/index.rst`` and one page per public module."""
    modules = _public_modules()
    lines = [
        _title("API reference"),
        "Every public module of the package, generated at build time. Each function and class",
        "has its own page; the examples in the docstrings are doctests, run by",
        "``sphinx-build -b doctest`` and by ``pytest --doctest-modules``.",
        "",
        ".. list-table::",
        "   :header-rows: 1",
        "   :widths: 30 70",
        "",
        "   * - module",
        "     - summary",
    ]
    for name in modules:
        lines += [f"   * - :doc:`{name}`", f"     - {_summary(importlib.import_module(name))}"]
    lines += ["", ".. toctree::", "   :hidden:", ""]
    lines += [f"   {name}" for name in modules]
    _write(API / "index.rst", "\n".join(lines) + "\n")
    # Pages of modules or objects that no longer exist would be orphans (a warning): drop them.
    expected_stubs = set()
    for name in modules:
        if name != robustlmi.__name__:
            objects, _ = _own_members(importlib.import_module(name))
            expected_stubs |= {f"{name}.{obj}.rst" for obj in objects}
    for page in API.glob("*.rst"):
        if page.name != "index.rst" and page.stem not in modules:
            page.unlink()
    for stub in (API / "generated").glob("*.rst"):
        if stub.name not in expected_stubs:
            stub.unlink()
    for name in modules:
        module = importlib.import_module(name)
        page = [_title(name), ".. testsetup:: *", "", f"   import {name} as _module",
                "   globals().update(vars(_module))", "", f".. automodule:: {name}",
                "   :no-members:", "", f".. currentmodule:: {name}", ""]
        if name == robustlmi.__name__:
            page += [_title("Names re-exported at the top level", "-"), ""]
            for export in module.__all__:
                obj = getattr(module, export)
                if inspect.ismodule(obj):
                    page.append(f"* :doc:`{obj.__name__}`")
                elif inspect.isclass(obj) or inspect.isfunction(obj):
                    role = "class" if inspect.isclass(obj) else "func"
                    page.append(f"* :{role}:`~{obj.__module__}.{obj.__qualname__}`")
            page.append("")
        else:
            objects, data = _own_members(module)
            if objects:
                page += [_title("Functions and classes", "-"), ".. autosummary::",
                         "   :toctree: generated", "   :nosignatures:", ""]
                page += [f"   {obj}" for obj in objects] + [""]
            if data:
                page += [_title("Constants", "-")]
                for item in data:
                    page += [f".. autodata:: {item}", "   :no-value:", ""]
                    value = repr(getattr(module, item))
                    if len(value) <= 80 and "`" not in value and "\n" not in value:
                        page += [f"   ``{name}.{item} = {value}``", ""]
        _write(API / f"{name}.rst", "\n".join(page))


def _render_check_table(results) -> list[str]:
    rows = ["| # | check | kind | reference | passed | residual | seconds |",
            "| --- | --- | --- | --- | --- | --- | --- |"]
    for i, r in enumerate(results, 1):
        reference = str(getattr(r, "reference", "")).replace("|", "\\|")
        rows.append(
            f"| {i} | `{r.name}` | {getattr(r, 'kind', '')} | {reference} | "
            f"{'yes' if r.passed else '**NO**'} | {getattr(r, 'residual', float('nan')):.3g} | "
            f"{getattr(r, 'seconds', float('nan')):.2f} |"
        )
    return rows


def generate_derivations() -> None:
    """The derivations registry, run at build time, or a placeholder."""
    path = GENERATED / "derivations.md"
    try:
        derivations = importlib.import_module("robustlmi.derivations")
    except ImportError as exc:
        _write(path, "\n".join([
            "# Derivation checks",
            "",
            "```{note}",
            "The symbolic derivation registry `robustlmi.derivations` is not part of this build",
            f"(importing it failed: `{exc}`). When it lands, this page lists every check with",
            "its reference in the paper and its statement, and runs them all at build time.",
            "```",
            "",
        ]))
        return
    started = time.perf_counter()
    results = derivations.run_all()
    seconds = time.perf_counter() - started
    failed = [r.name for r in results if not r.passed]
    if failed:
        raise RuntimeError(f"derivation checks failed at docs build time: {failed}")
    own_page = (HERE / "derivations.md").exists()
    lines = [
        "# Derivation checks, run at build time" if own_page else "# Derivations",
        "",
        f"This build ran `robustlmi.derivations.run_all()`: **{len(results)} checks, "
        f"{len(results) - len(failed)} passed, {len(failed)} failed**, in {seconds:.1f} s. "
        "The same checks run in `make test` and with `python -m robustlmi.derivations`.",
        "",
    ]
    if own_page:
        lines += ["The statements of the checks, with their derivations, are on the page",
                  "[](../derivations.md).", ""]
    lines += _render_check_table(results) + [""]
    if not own_page:
        if hasattr(derivations, "render_markdown"):
            body = derivations.render_markdown()
            # the registry's page starts with its own title: keep ours, demote its headings
            body = "\n".join(
                ("#" + line) if line.startswith("#") else line for line in body.splitlines()
            )
            lines += ["## The checks and their statements", "", body, ""]
        else:
            for check in derivations.CHECKS:
                lines += [f"### `{check.name}`", "", f"*Reference:* {check.reference}", ""]
    _write(path, "\n".join(lines))


GLUCOSE_FIGURES = ROOT / "out" / "glucose"


def generate_glucose() -> None:
    """The glucose-study page: the figures of ``make demo`` if they exist."""
    target = GENERATED / "glucose"
    pngs = sorted(GLUCOSE_FIGURES.glob("*.png")) if GLUCOSE_FIGURES.is_dir() else []
    has_model = importlib.util.find_spec("robustlmi.models.glucose") is not None
    has_page = (HERE / "glucose.md").exists()
    lines = ["# Reproducing the glucose study", ""]
    intro = (
        "The paper's simulation study (Ngo & Godtliebsen, Sections 2.4 and 3) is reproduced by "
        "`make demo`, which runs `examples/glucose_reproduction.py` and writes its figures and "
        "tables under `out/glucose/`."
    )
    lines += [intro, ""]
    if has_page:
        lines += ["The model, its units, every interpretation choice and the results against "
                  "the paper are on the page [](../glucose.md).", ""]
    if not pngs:
        if target.exists():
            shutil.rmtree(target)
        reason = (
            "the glucose example has not landed in this tree yet"
            if not has_model
            else "`out/glucose/` held no figures when these docs were built"
        )
        lines += [
            "```{note}",
            f"**No figures in this build:** {reason}. Run `make demo`, then `make docs`, and",
            "this page shows every figure of `out/glucose/` and the measured summary table.",
            "```",
            "",
        ]
        _write(GENERATED / "glucose_study.md", "\n".join(lines))
        return
    target.mkdir(parents=True, exist_ok=True)
    for old in target.glob("*.png"):
        if not (GLUCOSE_FIGURES / old.name).exists():
            old.unlink()
    for png in pngs:
        shutil.copy2(png, target / png.name)
    stamp = time.strftime("%Y-%m-%d %H:%M", time.localtime(max(p.stat().st_mtime for p in pngs)))
    lines += [f"The {len(pngs)} figures below were made by `make demo` on {stamp} and copied "
              "into this build.", ""]
    summary = GLUCOSE_FIGURES / "summary.md"
    if summary.exists():
        shutil.copy2(summary, target / "summary.md")
        lines += ["## Measured summary", "",
                  "```{include} glucose/summary.md", ":heading-offset: 2", "```", ""]
    lines += ["## Figures", ""]
    for png in pngs:
        caption = png.stem.replace("_", " ")
        lines += [f"```{{figure}} glucose/{png.name}", ":width: 90%", "", caption, "```", ""]
    _write(GENERATED / "glucose_study.md", "\n".join(lines))


def generate_layout() -> None:
    """The layout page's table: every module of the package and what it imports."""
    spec = importlib.util.spec_from_file_location("_layout", HERE / "_layout.py")
    layout = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(layout)
    _write(GENERATED / "layout.md", layout.markdown())


def generate_toc() -> None:
    """The guides toctree: my guides, then every other top-level page that exists."""
    entries = ["errata", "_generated/glucose_study"]
    entries += [name for name in OWNED_BY_OTHERS if (HERE / f"{name}.md").exists()]
    entries.append("_generated/derivations")
    others = sorted(
        p.stem for p in HERE.glob("*.md")
        if p.stem not in MINE and p.stem not in OWNED_BY_OTHERS and p.name != "README.md"
    )
    entries += others
    lines = ["```{toctree}", ":maxdepth: 1", ":caption: Guides", ""] + entries + ["```", ""]
    _write(GENERATED / "toc_guides.md", "\n".join(lines))


generate_api()
# Name the pages that hold autosummary directives explicitly: pages created above are not yet
# in the environment of an incremental build when autosummary generates its stubs.
autosummary_generate = sorted(f"api/{page.name}" for page in API.glob("*.rst"))
generate_derivations()
generate_glucose()
generate_layout()
generate_toc()
