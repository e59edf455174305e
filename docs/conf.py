"""Sphinx configuration of the platoon_design documentation.

Build with ``make docs`` (``sphinx-build -W --keep-going``): warnings are errors, every MyST
notebook under ``tutorials/`` and ``reproduction.md`` is executed at build time, and a cell
that raises fails the build. ``build-finished`` writes ``_build/html/_build_report.json``
(per-notebook execution time, total build time) which ``tests/test_docs.py`` reads.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

_T0 = time.perf_counter()
HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE / "_ext"))
# The notebook kernels inherit this environment: make their figures inline PNG outputs even
# when the caller exported MPLBACKEND=Agg (as `make test` does).
os.environ["MPLBACKEND"] = "module://matplotlib_inline.backend_inline"

from apigen import write_api_pages  # noqa: E402

import platoon_design  # noqa: E402

project = "platoon_design"
author = "platoon_design developers"
copyright = "2024, platoon_design developers"
release = version = platoon_design.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "numpydoc",
    "myst_nb",
    "sphinx-mathjax-offline",  # MathJax 3 served from _static: the site renders offline
]

# ------------------------------------------------------------------ sources
source_suffix = {".rst": "restructuredtext", ".md": "myst-nb"}
exclude_patterns = ["_build", "_notes", "_ext", "**/.ipynb_checkpoints", "Thumbs.db"]
templates_path = ["_templates"]
root_doc = "index"

# ------------------------------------------------------------------ API reference
write_api_pages(HERE / "api")
autosummary_generate = True
autosummary_imported_members = True
autodoc_typehints = "none"
autodoc_member_order = "bysource"
autodoc_default_options = {"inherited-members": False}
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

# ------------------------------------------------------------------ notebooks (myst-nb)
nb_execution_mode = os.environ.get("PLATOON_DOCS_EXECUTION", "force")
nb_execution_raise_on_error = True
nb_execution_show_tb = True
nb_execution_timeout = 90  # seconds per cell; a tutorial must run in under a minute
nb_execution_allow_errors = False
nb_merge_streams = True
nb_render_markdown_format = "myst"  # Markdown outputs (the reproduction tables) as MyST
smartquotes = False  # the tables must read exactly as the example scripts print them
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence"]
myst_heading_anchors = 3

# ------------------------------------------------------------------ HTML
html_theme = "pydata_sphinx_theme"
html_title = f"platoon_design {release}"
html_static_path = ["_static"]
html_css_files = ["custom.css"]
html_show_sourcelink = False
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    "navbar_align": "left",
    "secondary_sidebar_items": ["page-toc"],
    "footer_start": ["copyright"],
    "footer_end": ["sphinx-version"],
}
html_sidebars = {"index": [], "install": [], "reproduction": []}


def _write_report(app, exception) -> None:
    """Record each notebook's execution time and the total build time for the tests."""
    if exception is not None or app.builder.format != "html":
        return
    from myst_nb.sphinx_ import NbMetadataCollector

    notebooks = {}
    for docname, data in NbMetadataCollector.get_doc_data(app.env).items():
        exec_data = data.get("exec_data")
        if exec_data:
            notebooks[docname] = {
                "runtime": exec_data.get("runtime"),
                "method": exec_data.get("method"),
                "succeeded": exec_data.get("succeeded"),
            }
    report = {
        "build_seconds": time.perf_counter() - _T0,
        "execution_mode": nb_execution_mode,
        "notebooks": notebooks,
        "platoon_design": platoon_design.__version__,
    }
    (Path(app.outdir) / "_build_report.json").write_text(json.dumps(report, indent=2))


def _public_bases(app, name, obj, options, bases):
    """Hide private mixins (the JSON codec's ``_serial.Record``) from "Bases:"; the methods they
    give (``to_dict``/``from_dict``) are documented on the class itself."""
    bases[:] = [
        b for b in bases if not any(p.startswith("_") for p in b.__module__.split("."))
    ] or [object]


def _write_notebooks(app, exception) -> None:
    """Offer every tutorial as a Jupyter notebook: ``notebooks/<name>.ipynb`` in the site."""
    if exception is not None or app.builder.format != "html":
        return
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "_notebooks", Path(__file__).resolve().parent.parent / "tools" / "notebooks.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    mod.write_notebooks(Path(app.outdir) / "notebooks")


def _constant_docs(app, what, name, obj, options, lines) -> None:
    """A re-exported constant (``platoon_design.codesign.OBJECTIVES``) gets the ``#:`` comment
    of the module that defines it, not the docstring of its type ("Built-in immutable
    sequence"): autodoc looks for the comment in the re-exporting module only."""
    if what not in ("data", "attribute") or obj is None:
        return
    builtin = (type(obj).__doc__ or "").strip().splitlines()
    if lines and [ln.strip() for ln in lines if ln.strip()][:1] != builtin[:1]:
        return
    import importlib
    import pkgutil

    from sphinx.pycode import ModuleAnalyzer

    attr = name.rsplit(".", 1)[-1]
    for info in pkgutil.walk_packages(platoon_design.__path__, "platoon_design."):
        try:
            mod = importlib.import_module(info.name)
            if getattr(mod, attr, None) is not obj:
                continue
            docs = ModuleAnalyzer.for_module(info.name).find_attr_docs()
        except Exception:  # a module that cannot be analysed has no comment
            continue
        if ("", attr) in docs:
            lines[:] = [ln for ln in docs[("", attr)] if ln is not None]
            return


def _fix_viewcode_backlinks(app, exception) -> None:
    """Point viewcode's "[docs]" links at the anchor the API page really has.

    viewcode builds a backlink's anchor from the name an object is re-exported under
    (``platoon_design.solve``) while the API page documents it under its module
    (``platoon_design.lmi.solve``); such a link lands at the top of the page. Each broken
    anchor is replaced by the page's object id with the same last name component, when
    there is exactly one (``tests/test_docs.py`` checks that no internal anchor is broken).
    """
    if exception is not None or app.builder.format != "html":
        return
    import html as _html
    import re

    out = Path(app.outdir)
    ids: dict[Path, set[str]] = {}

    def page_ids(page: Path) -> set[str]:
        if page not in ids:
            text = page.read_text(encoding="utf-8") if page.exists() else ""
            ids[page] = set(re.findall(r'id="([^"]+)"', text))
        return ids[page]

    link = re.compile(r'href="([^"#:]*\.html)#([^"]+)"')
    for src in (out / "_modules").rglob("*.html"):
        text = src.read_text(encoding="utf-8")

        def fix(m, src=src):
            page, anchor = m.group(1), _html.unescape(m.group(2))
            target = (src.parent / page).resolve()
            known = page_ids(target)
            if not known or anchor in known:
                return m.group(0)
            last = anchor.rsplit(".", 1)[-1]
            same = [i for i in known if "." in i and i.rsplit(".", 1)[-1] == last]
            return f'href="{page}#{same[0]}"' if len(same) == 1 else m.group(0)

        new = link.sub(fix, text)
        if new != text:
            src.write_text(new, encoding="utf-8")


def setup(app):
    app.connect("autodoc-process-docstring", _constant_docs)
    app.connect("build-finished", _write_report)
    app.connect("build-finished", _write_notebooks)
    app.connect("build-finished", _fix_viewcode_backlinks)
    app.connect("autodoc-process-bases", _public_bases)
