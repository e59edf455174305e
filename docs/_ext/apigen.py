"""The public API of platoon_design, as the docs and ``tests/test_docs.py`` see it.

One definition of "public" for both: every name in ``platoon_design.__all__``; every name in
the ``__all__`` of each subpackage (``platoon_design.simulation``, ``.triggering``,
``.mitigation``, ...); and the names in the ``__all__`` of a top-level public module
(``platoon_design.tolerance``, ``platoon_design.gains.synthesis``, ...) that the package does not
re-export. :func:`write_api_pages` turns that list into the API reference's source pages.
"""

from __future__ import annotations

import importlib
import pkgutil
from dataclasses import dataclass
from pathlib import Path

PACKAGE = "platoon_design"


@dataclass(frozen=True)
class Section:
    """One page of the API reference: a module and the public names documented on it."""

    module: str
    names: tuple[str, ...]
    title: str

    @property
    def slug(self) -> str:
        return self.module.replace(".", "_")


def _public(names) -> tuple[str, ...]:
    return tuple(n for n in names if not n.startswith("_"))


def sections() -> list[Section]:
    """The API reference's pages, in pipeline order (core first).

    Every object is documented once. A name that ``platoon_design`` re-exports from a
    subpackage (``platoon_design.simulate`` is ``platoon_design.simulation.simulate``) is
    documented on the subpackage's page; the core page lists the rest of ``__all__``.
    """
    pkg = importlib.import_module(PACKAGE)
    top = set(_public(pkg.__all__))
    subpackages, modules = [], []
    in_subpackage: set[int] = set()
    infos = [i for i in pkgutil.iter_modules(pkg.__path__) if not i.name.startswith("_")]
    for info in infos:
        # the gain-design floor's public names are the core's (``platoon_design.design_gains``);
        # only its modules' extra names get pages (below)
        if not info.ispkg or info.name == "gains":
            continue
        mod = importlib.import_module(f"{PACKAGE}.{info.name}")
        # a name another subpackage re-exports (tolerance's DwellTime is attacks') is
        # documented once, on the first (alphabetical) subpackage that exports it
        names = tuple(
            n
            for n in _public(getattr(mod, "__all__", ()))
            if id(getattr(mod, n)) not in in_subpackage
        )
        if names:
            subpackages.append(Section(mod.__name__, tuple(sorted(names)), mod.__name__))
            in_subpackage.update(id(getattr(mod, n)) for n in names)
    core = tuple(sorted(n for n in top if id(getattr(pkg, n)) not in in_subpackage))
    # top-level modules, and the modules of the gain-design floor (``platoon_design.gains``:
    # the old flat modules, whose extra public names keep their own pages)
    flat = [f"{PACKAGE}.{i.name}" for i in infos if not i.ispkg]
    gains = importlib.import_module(f"{PACKAGE}.gains")
    flat += [
        f"{PACKAGE}.gains.{i.name}"
        for i in pkgutil.iter_modules(gains.__path__)
        if not i.ispkg and not i.name.startswith("_")
    ]
    for name in flat:
        mod = importlib.import_module(name)
        names = _public(getattr(mod, "__all__", ()))
        extra = tuple(
            sorted(n for n in names if n not in top and id(getattr(mod, n)) not in in_subpackage)
        )
        if extra:
            modules.append(Section(mod.__name__, extra, mod.__name__))
    order = ["gains", "synthesis", "attacks", "triggering", "simulation", "mitigation", "tolerance"]

    def rank(s: Section) -> tuple[int, str]:
        last = s.module.rsplit(".", 1)[-1]
        return (order.index(last) if last in order else len(order), last)

    head = Section(PACKAGE, core, "Core: model, topology, gains, attacks")
    return [head, *sorted(subpackages + modules, key=rank)]


def public_objects() -> list[tuple[str, object]]:
    """``(qualified name, object)`` of every public name (see the module docstring)."""
    out = []
    for s in sections():
        mod = importlib.import_module(s.module)
        out.extend((f"{s.module}.{n}", getattr(mod, n)) for n in s.names)
    return out


def _page(s: Section) -> str:
    head = s.title
    lines = [head, "=" * len(head), "", f".. automodule:: {s.module}", "   :no-members:", ""]
    lines += [
        f".. currentmodule:: {s.module}",
        "",
        ".. autosummary::",
        "   :toctree: generated",
        "",
    ]
    lines += [f"   {n}" for n in s.names]
    return "\n".join(lines) + "\n"


def write_api_pages(api_dir: Path) -> list[Section]:
    """Write ``api_dir/index.rst`` and one page per section (only when the text changed)."""
    api_dir.mkdir(parents=True, exist_ok=True)
    secs = sections()
    index = [
        "API reference",
        "=============",
        "",
        "Generated from the numpydoc docstrings of every public name "
        f"(``{PACKAGE}.__all__`` and the subpackages' ``__all__``).",
        "",
        ".. toctree::",
        "   :maxdepth: 1",
        "",
    ] + [f"   {s.slug}" for s in secs]
    pages = {"index.rst": "\n".join(index) + "\n"}
    pages.update({f"{s.slug}.rst": _page(s) for s in secs})
    for name, text in pages.items():
        path = api_dir / name
        if not path.exists() or path.read_text() != text:
            path.write_text(text)
    for stale in api_dir.glob("*.rst"):
        if stale.name not in pages:
            stale.unlink()
    return secs
