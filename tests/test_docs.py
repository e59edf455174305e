"""Documentation: docstrings of the public API, README snippets, the built site.

* Every public name (``platoon_design.__all__``, the subpackages' ``__all__``, the public
  modules' ``__all__``: one definition, ``docs/_ext/apigen.py``, shared with the API reference)
  has its own docstring, and the parameters its numpydoc ``Parameters`` section documents are
  exactly the parameters of its signature (both directions, names only).
* The Python snippets of ``README.md`` and ``docs/install.md`` are executed.
* The built site (``make docs`` writes ``docs/_build/html``; ``.ci/run`` builds it before
  ``make test``): every tutorial and the reproduction page were executed, within their time
  budgets; the reproduction page's table is the example script's output; headless Chromium
  opens the index and a tutorial, takes screenshots and finds the tutorial's figures rendered.
  These tests skip, with that reason, only when the site has not been built.
"""

from __future__ import annotations

import dataclasses
import html
import inspect
import json
import os
import pathlib
import re
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
HTML = DOCS / "_build" / "html"
SHOTS = DOCS / "_build" / "screenshots"
sys.path.insert(0, str(DOCS / "_ext"))

import apigen  # noqa: E402  (docs/_ext/apigen.py)
import browser  # noqa: E402  (docs/_ext/browser.py)

#: The tutorials the issue asks for, in order (file stems under docs/tutorials/).
TUTORIALS = (
    "01_quickstart",
    "02_triggering",
    "03_attacks",
    "04_mitigation",
    "05_monte_carlo",
    "06_codesign",
    "07_sumo",
    "08_directed",
    "09_safe_platoons",
)
TUTORIAL_SECONDS = 60.0
BUILD_SECONDS = 600.0


# ============================================================== numpydoc parsing (own, small)
_SECTION = re.compile(r"^(?P<title>[A-Z][A-Za-z ]+)\n(?P<rule>-{3,})$", re.M)


def numpydoc_sections(doc: str) -> dict[str, str]:
    """Split a cleaned docstring into its numpydoc sections (title -> body)."""
    doc = inspect.cleandoc(doc)
    marks = [m for m in _SECTION.finditer(doc) if len(m.group("rule")) >= len(m.group("title")) - 1]
    out = {"": doc[: marks[0].start()] if marks else doc}
    for m, nxt in zip(marks, [*marks[1:], None][: len(marks)], strict=True):
        out[m.group("title").strip()] = doc[m.end() : nxt.start() if nxt else len(doc)]
    return out


def documented_names(body: str) -> list[str]:
    """Names of a ``Parameters``-style section: unindented ``name : type`` / ``a, b`` lines."""
    names = []
    for line in body.splitlines():
        if not line.strip() or line[0].isspace():
            continue
        head = line.split(" : ", 1)[0].strip().rstrip(":")
        for name in head.split(","):
            name = name.strip().lstrip("*")
            if name:
                names.append(name)
    return names


def signature_names(obj) -> list[str] | None:
    """Parameter names of a callable's signature (``self``/``cls`` dropped), or ``None``."""
    try:
        sig = inspect.signature(obj)
    except (TypeError, ValueError):
        return None
    return [n for n in sig.parameters if n not in ("self", "cls")]


def own_docstring(obj) -> str | None:
    """The object's own docstring (not a base class's, not a dataclass's generated one)."""
    if inspect.isclass(obj):
        doc = obj.__dict__.get("__doc__")
        if doc and dataclasses.is_dataclass(obj) and doc.startswith(f"{obj.__name__}("):
            return None  # dataclass's generated "Name(field, ...)"
        return doc
    return getattr(obj, "__doc__", None)


def parameter_problems(name: str, obj, doc: str, *, require_all: bool) -> list[str]:
    """Mismatches between a docstring's documented parameters and the signature.

    Names under ``Parameters``/``Other Parameters`` must all be in the signature. With
    ``require_all`` (or when a ``Parameters`` section exists) every signature parameter must
    be documented there — for a class, its ``Attributes`` section counts too (dataclass
    fields), and may list more (derived attributes).
    """
    sections = numpydoc_sections(doc)
    sig = signature_names(obj)
    if sig is None:
        return []
    params = []
    for title in ("Parameters", "Other Parameters"):
        params += documented_names(sections.get(title, ""))
    attrs = documented_names(sections.get("Attributes", "")) if inspect.isclass(obj) else []
    problems = [
        f"{name}: documents {p!r}, which is not a parameter of the signature {sig}"
        for p in params
        if p not in sig
    ]
    if require_all or "Parameters" in sections:
        problems += [
            f"{name}: parameter {p!r} is not documented (signature {sig})"
            for p in sig
            if p not in params and p not in attrs
        ]
    return problems


def _public_methods(cls) -> list[tuple[str, object]]:
    out = []
    for attr, value in vars(cls).items():
        if attr.startswith("_"):
            continue
        if isinstance(value, (staticmethod, classmethod)):
            value = value.__func__
        if inspect.isfunction(value):
            out.append((attr, value))
    return out


def attribute_problems(name: str, cls, doc: str) -> list[str]:
    """Every name under ``Attributes`` must exist on the class (field, property, attribute)."""
    fields = {f.name for f in dataclasses.fields(cls)} if dataclasses.is_dataclass(cls) else set()
    sig = signature_names(cls) or []
    return [
        f"{name}: documents attribute {a!r}, which the class does not have"
        for a in documented_names(numpydoc_sections(doc).get("Attributes", ""))
        if a not in fields and a not in sig and not hasattr(cls, a)
    ]


def api_problems(name: str, obj) -> list[str]:
    """Every documentation problem of one public name (empty list when it is fine).

    Functions: own docstring; every parameter documented; no documented parameter that the
    signature lacks. Classes: own docstring; documented attributes exist; when the class has
    a ``Parameters`` section (classes users build) it covers the constructor exactly —
    result classes built by the toolbox may document only their ``Attributes``. Public methods:
    a ``Parameters`` section, when present, matches the signature both ways. Exceptions: own
    docstring (they are raised, not built by users). Data constants are not checked here.
    """
    if not (inspect.isclass(obj) or callable(obj)):
        return []
    doc = own_docstring(obj)
    if not doc or not doc.strip():
        return [f"{name}: no docstring"]
    if inspect.isclass(obj) and issubclass(obj, BaseException):
        return []
    if not inspect.isclass(obj):
        return parameter_problems(name, obj, doc, require_all=True)
    problems = parameter_problems(name, obj, doc, require_all=False)
    problems += attribute_problems(name, obj, doc)
    for attr, meth in _public_methods(obj):
        mdoc = own_docstring(meth)
        if mdoc:
            problems += parameter_problems(f"{name}.{attr}", meth, mdoc, require_all=False)
    return problems


PUBLIC = apigen.public_objects()


def test_public_api_is_listed():
    names = {n for n, _ in PUBLIC}
    for expected in ("platoon_design.design_gains", "platoon_design.Topology"):
        assert expected in names
    assert len(names) == len(PUBLIC), "a public name is listed twice"


@pytest.mark.parametrize(("name", "obj"), PUBLIC, ids=[n for n, _ in PUBLIC])
def test_public_name_documented(name, obj):
    problems = api_problems(name, obj)
    assert not problems, "\n".join(problems)


# ------------------------------------------------------------- the checker itself can fail
def _documented(a, b=1):
    """Summary.

    Parameters
    ----------
    a : int
        A.
    b : int, optional
        B.
    """


def _missing(a, b=1):
    """Summary.

    Parameters
    ----------
    a : int
        A.
    """


def _stale(a):
    """Summary.

    Parameters
    ----------
    a, c : int
        A and a parameter that no longer exists.
    """


def _undocumented(a):
    pass


@dataclasses.dataclass(frozen=True)
class _Fields:
    """Summary.

    Attributes
    ----------
    x : float
        X.
    derived : float
        Neither a field nor an attribute: a stale entry.
    """

    x: float
    y: float = 0.0


@dataclasses.dataclass(frozen=True)
class _FieldsWithParameters:
    """Summary.

    Parameters
    ----------
    x : float
        X.

    Attributes
    ----------
    norm : float
        Derived attribute (a property): fine.
    """

    x: float
    y: float = 0.0

    @property
    def norm(self) -> float:
        """``|x|``."""
        return abs(self.x)


@pytest.mark.parametrize(
    ("obj", "expected"),
    [
        (_documented, []),
        (_missing, ["parameter 'b' is not documented"]),
        (_stale, ["documents 'c'"]),
        (_undocumented, ["no docstring"]),
        (_Fields, ["documents attribute 'derived'"]),
        (_FieldsWithParameters, ["parameter 'y' is not documented"]),
    ],
    ids=["documented", "missing", "stale", "undocumented", "stale-attribute", "dataclass"],
)
def test_docstring_checker_detects(obj, expected):
    problems = api_problems(obj.__name__, obj)
    assert len(problems) == len(expected), problems
    for p, e in zip(problems, expected, strict=True):
        assert e in p


# ================================================================= doctests and snippets
def test_doctests_run_in_make_test():
    ini = (ROOT / "pyproject.toml").read_text().split("[tool.pytest.ini_options]", 1)[1]
    ini = ini.split("\n[", 1)[0]  # (tomllib is 3.11+; the section is flat key = value)
    addopts = re.search(r'^addopts\s*=\s*"([^"]*)"', ini, flags=re.M).group(1).split()
    testpaths = re.search(r"^testpaths\s*=\s*\[([^\]]*)\]", ini, flags=re.M).group(1)
    assert "--doctest-modules" in addopts and "-rs" in addopts
    assert '"platoon_design"' in testpaths and '"tests"' in testpaths
    makefile = (ROOT / "Makefile").read_text()
    test_rule = makefile.split("\ntest:", 1)[1].split("\n\n", 1)[0]
    assert "pytest" in test_rule and "sphinx" not in test_rule  # make test stays docs-free


def python_snippets(path: pathlib.Path) -> list[str]:
    """The ```python fenced blocks of a Markdown file."""
    return re.findall(r"^```python\n(.*?)^```", path.read_text(), flags=re.M | re.S)


SNIPPET_FILES = [ROOT / "README.md", DOCS / "install.md"]


@pytest.mark.parametrize("path", SNIPPET_FILES, ids=lambda p: p.name)
def test_markdown_snippets_run(path, tmp_path):
    snippets = python_snippets(path)
    assert snippets, f"{path.name} has no ```python snippet"
    for i, code in enumerate(snippets):
        out = subprocess.run(
            [sys.executable, "-c", code],
            capture_output=True,
            text=True,
            timeout=120,
            cwd=tmp_path,
            env={**os.environ, "MPLBACKEND": "Agg"},
        )
        assert out.returncode == 0, f"{path.name} snippet {i} failed:\n{code}\n{out.stderr}"
        assert out.stdout.strip(), f"{path.name} snippet {i} printed nothing"


def test_tutorial_prose_quotes_no_computed_number():
    """Toolbox figures that differ from the paper's may appear in outputs only, never typed."""
    import math

    from platoon_design import Topology, design_gains, stability_region, xi_window

    bd = Topology.bidirectional(6)
    d = design_gains(bd, xi=math.sqrt(0.98))
    switched = Topology.from_edges(6, [(0, 1), (0, 2), (0, 3), (1, 4), (2, 5), (3, 6)])
    computed = {
        f"{d.kp:.6f}",
        f"{d.kv:.6f}",
        f"{stability_region(switched, None, d.kp).kv_high:.5f}",
        f"{d.attack_threshold_kv:.5f}",
        f"{xi_window(bd)['rhs_13']:.4f}",
        f"{xi_window(bd)['low']:.6f}",
    }
    pages = [*sorted((DOCS / "tutorials").glob("*.md")), DOCS / "reproduction.md"]
    for page in pages:
        prose = re.sub(r"```\{code-cell\}.*?^```", "", page.read_text(), flags=re.M | re.S)
        typed = sorted(x for x in computed if x in prose)
        assert not typed, f"{page.name} types computed figures {typed} by hand"


# ====================================================================== the built site
def _built() -> None:
    if not (HTML / "index.html").exists():
        pytest.skip("docs not built: run `make docs` first (.ci/run does)")


@pytest.fixture(scope="module")
def report() -> dict:
    _built()
    path = HTML / "_build_report.json"
    assert path.exists(), "the docs build did not write its report (docs/conf.py)"
    return json.loads(path.read_text())


def test_site_has_every_page():
    _built()
    assert (HTML / "reproduction.html").exists()
    assert (HTML / "api" / "index.html").exists()
    for stem in TUTORIALS:
        assert (HTML / "tutorials" / f"{stem}.html").exists(), f"tutorial {stem} missing"
    for name, _ in PUBLIC:
        assert (HTML / "api" / "generated" / f"{name}.html").exists(), f"no API page for {name}"


def test_notebooks_executed_within_budget(report):
    assert report["execution_mode"] == "force", "the site must be built with fresh execution"
    notebooks = report["notebooks"]
    for doc in [f"tutorials/{t}" for t in TUTORIALS] + ["reproduction", "cli"]:
        assert doc in notebooks, f"{doc} was not executed at build time"
        assert notebooks[doc]["succeeded"], f"{doc} failed to execute"
    for doc, data in notebooks.items():
        if doc.startswith("tutorials/"):
            assert data["runtime"] < TUTORIAL_SECONDS, f"{doc}: {data['runtime']:.1f} s"
    assert report["build_seconds"] < BUILD_SECONDS, f"docs build {report['build_seconds']:.0f} s"


def test_every_tutorial_downloads_as_a_notebook():
    """Each tutorial is offered as ``notebooks/<stem>.ipynb`` (linked from the tutorials index)
    whose code cells are the tutorial's ``{code-cell}`` blocks, in order (issue 23)."""
    index = (DOCS / "tutorials" / "index.md").read_text()
    for stem in TUTORIALS:
        assert f"../notebooks/{stem}.ipynb" in index, f"no download link for {stem}"
    _built()
    for stem in TUTORIALS:
        nb = json.loads((HTML / "notebooks" / f"{stem}.ipynb").read_text())
        code = ["".join(c["source"]).strip() for c in nb["cells"] if c["cell_type"] == "code"]
        src = (DOCS / "tutorials" / f"{stem}.md").read_text()
        blocks = [b.strip() for b in re.findall(r"```\{code-cell\}[^\n]*\n(.*?)```", src, re.S)]
        assert code == blocks, f"{stem}.ipynb differs from its tutorial"


def test_no_broken_internal_anchor_and_no_builtin_docstring():
    """Every ``page.html#anchor`` link of the site lands on an element with that id (viewcode
    backlinks included), and no constant is documented by its type's docstring."""
    _built()
    ids: dict[pathlib.Path, set[str]] = {}
    broken = []
    for page in HTML.rglob("*.html"):
        text = page.read_text(encoding="utf-8", errors="replace")
        assert "Built-in immutable sequence" not in text, page.name
        for target, anchor in re.findall(r'href="([^"#:]*\.html)?#([^"]+)"', text):
            dest = (page.parent / target).resolve() if target else page.resolve()
            if not dest.exists():
                continue
            if dest not in ids:
                ids[dest] = set(re.findall(r'id="([^"]+)"', dest.read_text(errors="replace")))
            if html.unescape(anchor) not in ids[dest]:
                broken.append(f"{page.relative_to(HTML)} -> {target}#{anchor}")
    assert not broken, broken[:10]


def _page_text(page: pathlib.Path) -> str:
    return page.read_text(encoding="utf-8")


def _output_images(text: str) -> int:
    """Images that notebook outputs wrote (myst-nb stores them under ``_images/``)."""
    return len(re.findall(r'<img [^>]*src="[^"]*_images/', text))


@pytest.mark.parametrize("stem", TUTORIALS)
def test_tutorial_holds_executed_outputs(stem):
    _built()
    text = _page_text(HTML / "tutorials" / f"{stem}.html")
    assert text.count('class="cell_output') >= 3, "too few executed cell outputs"
    assert _output_images(text) >= 1, "no figure"
    assert "Traceback (most recent call last)" not in text


def _html_table_rows(text: str) -> list[list[str]]:
    rows = []
    for tr in re.findall(r"<tr[^>]*>(.*?)</tr>", text, flags=re.S):
        cells = re.findall(r"<t[dh][^>]*>(.*?)</t[dh]>", tr, flags=re.S)
        rows.append([html.unescape(re.sub(r"<[^>]+>", "", c)).strip() for c in cells])
    return rows


def _example_rows(part: str) -> list[dict]:
    """Rows of one part of the reproduction, from platoon_design.paper (the same code path)."""
    from platoon_design import paper

    return paper.part_rows(part)


@pytest.mark.parametrize("part", ["design", "triggering", "tolerance", "simulation"])
def test_reproduction_page_is_the_example_output(part):
    _built()
    rows = _html_table_rows(_page_text(HTML / "reproduction.html"))
    header = ["quantity", "paper", "toolbox", "status", "why"]
    assert header in rows, "the reproduction table has no paper | toolbox | status | why header"
    page = {r[0]: r for r in rows if len(r) == 5 and r != header}
    expected = _example_rows(part)
    assert expected, f"the {part} part of the reproduction has no rows"
    for r in expected:
        assert r["quantity"] in page, f"row {r['quantity']!r} missing from the page"
        assert page[r["quantity"]] == [str(r[c]) for c in header], r["quantity"]


def test_reproduction_page_shows_the_paper_figures():
    _built()
    text = _page_text(HTML / "reproduction.html")
    assert "not available in this build" not in text
    assert _output_images(text) >= 5


# ---------------------------------------------------------------------- headless Chromium
def _non_white_fraction(png: pathlib.Path, box: tuple[int, int, int, int]) -> float:
    import numpy as np
    from PIL import Image

    with Image.open(png) as im:
        pixels = np.asarray(im.convert("L").crop(box))
    return float((pixels < 235).mean()) if pixels.size else 0.0


def test_browser_renders_index_and_tutorial_figures():
    _built()
    assert browser.find_chromium(), "docs are built but chromium is missing (make docs installs it)"
    SHOTS.mkdir(parents=True, exist_ok=True)
    with browser.Browser() as b:
        index = b.open((HTML / "index.html").as_uri(), screenshot=SHOTS / "index.png")
        page = HTML / "tutorials" / "01_quickstart.html"
        tut = b.open(page.as_uri(), screenshot=SHOTS / "01_quickstart.png")
    assert index["title"].startswith("platoon_design")
    assert "Tutorials" in index["text"] and "Reproducing the paper" in index["text"]
    assert _non_white_fraction(SHOTS / "index.png", (0, 0, 1280, 900)) > 0.01
    assert "Quickstart" in tut["title"]
    figures = [im for im in tut["images"] if im["inCellOutput"]]
    expected = _output_images(_page_text(page))
    assert len(figures) >= 2 and len(figures) >= expected
    for im in figures:
        assert im["complete"] and im["naturalWidth"] > 200 and im["naturalHeight"] > 100, im
        assert im["width"] > 200 and im["height"] > 100, f"figure not laid out: {im}"
        box = (
            int(im["left"]),
            int(im["top"]),
            int(im["left"] + im["width"]),
            int(im["top"] + im["height"]),
        )
        # the figure's pixels in the screenshot are drawn (axes, lines, text), not blank
        assert _non_white_fraction(SHOTS / "01_quickstart.png", box) > 0.02, im["src"]
    # MathJax is served locally: the formulas are typeset, not left as TeX source
    assert "\\(" not in tut["text"], "math was not typeset"
