"""The paper's reproduction: every figure it prints, next to what the toolbox computes.

One module per part of the paper, each returning rows
``{"quantity", "paper", "toolbox", "status", "why"}`` (:mod:`~platoon_design.paper.rows`):

==============  =============================================  ==========================
part            what                                           rows
==============  =============================================  ==========================
``design``      gain design (Section II, Lemma 1, appendix)    :func:`design_rows`
``triggering``  triggering design, Theorems 1–2 (III–IV)       :func:`triggering_rows`
``tolerance``   the Example 1 budget, bracketed (Theorem 1)    :func:`tolerance_rows`
``simulation``  simulations (Section V, Table I, Example 2)    :func:`simulation_rows`
==============  =============================================  ==========================

The paper's printed figures are reference data, shipped as ``published.json`` and read
through :mod:`~platoon_design.paper.values`; every toolbox figure is computed when a part runs.
``examples/reproduce_paper.py``, the docs page "Reproducing the paper" and
``platoon-design reproduce`` all call :func:`part_rows`, so they cannot disagree.

Examples
--------
>>> from platoon_design import paper
>>> rows = {r["quantity"]: r for r in paper.design_rows()}
>>> rows["λ1(H), BD"]["status"]
'reproduced'
"""

from __future__ import annotations

import pathlib

from .gains import design_rows
from .rows import format_table, markdown_table, summary
from .simulation import simulation_rows
from .tolerance import tolerance_rows
from .triggering import triggering_rows
from .values import published

__all__ = [
    "PARTS",
    "TITLES",
    "design_rows",
    "format_table",
    "main",
    "markdown_table",
    "part_rows",
    "published",
    "simulation_rows",
    "summary",
    "tolerance_rows",
    "triggering_rows",
]

#: The parts of the reproduction, in the paper's order.
PARTS = ("design", "triggering", "tolerance", "simulation")
#: The title of each part's table.
TITLES = {
    "design": "Gain design (Section II, appendix)",
    "triggering": "Triggering design and Theorems 1–2 (Section III)",
    "tolerance": "The Example 1 budget, bracketed (Theorem 1)",
    "simulation": "Simulations (Section V, Table I)",
}


def part_rows(part: str, *, output_dir=None) -> list[dict]:
    """The rows of one part of the reproduction.

    Parameters
    ----------
    part : {"design", "triggering", "tolerance", "simulation"}
        One of :data:`PARTS`.
    output_dir : str or Path, optional
        Where the simulation part saves its figures (PNG); ``None`` saves nothing.

    Returns
    -------
    list of dict
        Rows ``{"quantity", "paper", "toolbox", "status", "why"}``.

    Raises
    ------
    ValueError
        ``part`` is not one of :data:`PARTS`.
    """
    if part not in PARTS:
        raise ValueError(f"part must be one of {', '.join(map(repr, PARTS))}, got {part!r}")
    if part == "design":
        return design_rows()
    if part == "triggering":
        return triggering_rows()
    if part == "tolerance":
        return tolerance_rows()
    return simulation_rows(output_dir=output_dir)


def main(output_dir) -> dict[str, list[dict]]:
    """Print every part's table, as ``examples/reproduce_paper.py`` does.

    Parameters
    ----------
    output_dir : str or Path
        Folder for the simulation figures (created if needed).

    Returns
    -------
    dict of str to list of dict
        The rows, by part.
    """
    out = pathlib.Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    tables = {}
    for i, part in enumerate(PARTS):
        if i:
            print()
        tables[part] = part_rows(part, output_dir=out)
        print(format_table(tables[part], title=TITLES[part]))
    print()
    print(summary(tables))
    print(f"\nfigures saved in {out}")
    return tables
