"""Rows and tables of the reproduction: ``{"quantity", "paper", "toolbox", "status", "why"}``."""

from __future__ import annotations

import string

import numpy as np

__all__ = ["COLUMNS", "fill", "format_table", "markdown_table", "row"]

#: The columns of every reproduction table.
COLUMNS = ("quantity", "paper", "toolbox", "status", "why")


def row(quantity, paper, toolbox, status, why="") -> dict:
    """One row of a reproduction table."""
    return {"quantity": quantity, "paper": paper, "toolbox": toolbox, "status": status, "why": why}


def fmt(x, digits: int = 6) -> str:
    """A number (or a sequence of them) with ``digits`` significant digits."""
    if isinstance(x, str):
        return x
    if isinstance(x, (tuple, list, np.ndarray)):
        return "[" + ", ".join(fmt(v, digits) for v in np.ravel(x)) + "]"
    return f"{x:.{digits}g}"


class _Cells(string.Formatter):
    """``str.format`` with bare and digits-only fields written by a number formatter."""

    def __init__(self, number):
        super().__init__()
        self._number = number

    def format_field(self, value, format_spec):
        if not format_spec:
            return self._number(value)
        if format_spec.isdigit():
            return self._number(value, int(format_spec))
        return format(value, format_spec)


def fill(template: str, values: dict, *, number=fmt) -> str:
    """``template`` filled from ``values``: ``{x}`` is ``number(x)``, ``{x:3}`` is ``number(x, 3)``.

    Any other format spec (``{x:.4f}``) is the built-in one; ``{{`` and ``}}`` are literal braces.

    Examples
    --------
    >>> fill("{a}; {a:2}; {a:.1f}; {b}; {{b}}", {"a": 2 / 3, "b": "text"})
    '0.666667; 0.67; 0.7; text; {b}'
    """
    return _Cells(number).vformat(template, (), values)


def format_table(rows: list[dict], *, title: str = "") -> str:
    """Plain-text table of ``rows`` (paper | toolbox | status | why).

    Parameters
    ----------
    rows : list of dict
        Rows with the keys of :data:`COLUMNS`.
    title : str, optional
        A line printed above the table.

    Returns
    -------
    str

    Examples
    --------
    >>> print(format_table([row("a", "1", "1.0", "reproduced", "n/a")], title="T"))
    T
    quantity | paper | toolbox | status     | why
    ---------+-------+---------+------------+----
    a        | 1     | 1.0     | reproduced | n/a
    """
    width = {c: max(len(c), *(len(str(r[c])) for r in rows)) for c in COLUMNS}
    width["why"] = min(width["why"], 90)
    line = " | ".join(f"{c:<{width[c]}}" for c in COLUMNS)
    out = [title, line, "-+-".join("-" * width[c] for c in COLUMNS)] if title else [line]
    for r in rows:
        out.append(" | ".join(f"{r[c]!s:<{width[c]}}" for c in COLUMNS))
    return "\n".join(out)


def markdown_table(rows: list[dict]) -> str:
    """``rows`` as a Markdown table, every cell literal text (Markdown and ``$`` escaped).

    Parameters
    ----------
    rows : list of dict
        Rows with the keys of :data:`COLUMNS`.

    Returns
    -------
    str

    Examples
    --------
    >>> print(markdown_table([row("λ*", "1", "1.0", "ok", "a|b")]))
    | quantity | paper | toolbox | status | why |
    |---|---|---|---|---|
    | λ\\* | 1 | 1.0 | ok | a\\|b |
    """

    def cell(x):
        text = str(x).replace("\n", " ")
        return "".join("\\" + c if c in "\\`*_[]<>|$~" else c for c in text)

    head = "| quantity | paper | toolbox | status | why |\n|---|---|---|---|---|\n"
    return head + "\n".join("| " + " | ".join(cell(r[c]) for c in COLUMNS) + " |" for r in rows)
