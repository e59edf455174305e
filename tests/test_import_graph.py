"""Imports point down: no circle among the package's modules (issue 20.7).

Every ``import`` in the package — module level, inside functions, and under
``TYPE_CHECKING`` — is an edge from the importing module to the module it names (``from
pkg import name`` names ``pkg.name`` when that is a module, else ``pkg``). A package's
``__init__`` re-exporting its submodules is an edge down; a submodule reading its own
package's ``__init__`` would be an edge up. The graph must have no cycle.
"""

from __future__ import annotations

import ast
import pathlib

import networkx as nx

ROOT = pathlib.Path(__file__).resolve().parent.parent / "platoon_design"


def _modules() -> dict[str, pathlib.Path]:
    out = {}
    for f in ROOT.rglob("*.py"):
        parts = list(f.relative_to(ROOT.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = f
    return out


def import_graph() -> nx.DiGraph:
    mods = _modules()
    g = nx.DiGraph()
    g.add_nodes_from(mods)
    for name, f in mods.items():
        is_pkg = f.name == "__init__.py"
        here = name.split(".") if is_pkg else name.split(".")[:-1]
        for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = here[: len(here) - (node.level - 1)]
                    pkg = ".".join(base + ([node.module] if node.module else []))
                else:
                    pkg = node.module or ""
                for a in node.names:
                    sub = f"{pkg}.{a.name}"
                    targets.append(sub if sub in mods else pkg)
            for t in targets:
                while t and t not in mods:  # `import a.b.c` of a non-module tail
                    t = t.rpartition(".")[0]
                if t in mods and t != name and t.startswith("platoon_design"):
                    # a module importing an ancestor package's __init__ for a name it
                    # re-exports is an edge up, and counts
                    g.add_edge(name, t)
    return g


def test_the_import_graph_sees_real_edges():
    g = import_graph()
    assert g.has_edge("platoon_design.attacks.sequence", "platoon_design.attacks.budget")
    assert g.has_edge("platoon_design.sweep.tasks", "platoon_design.sumo.task")  # lazy import
    assert g.has_edge("platoon_design.attacks.dwell", "platoon_design.attacks.sequence")


def test_no_import_circle():
    g = import_graph()
    # the package's own __init__ re-exports everything: it sits on top, edges into it are
    # the only ones that would close a circle through it, and are counted too
    cycles = [sorted(c) for c in nx.strongly_connected_components(g) if len(c) > 1]
    assert not cycles, "import circles: " + "; ".join(" <-> ".join(c) for c in cycles)
