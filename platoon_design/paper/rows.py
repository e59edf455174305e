"""Rows and tables of the reproduction: ``{"quantity", "paper", "toolbox", "status", "why"}``."""

from __future__ import annotations

import string
import textwrap

import numpy as np

__all__ = ["COLUMNS", "STATUS_CLASSES", "fill", "format_table", "markdown_table", "row", "summary"]

#: How a row's status reads in the one-screen summary: the paper's figure is met, differs for
#: a reason the row states, or is not reproduced (matched on the status's first words).
STATUS_CLASSES = {
    "agrees with the paper": (
        "reproduced",
        "rounding",
        "computed",
        "holds",
        "within",
        "agrees",
        "satisfied",
    ),
    "differs for a stated reason": (
        "differs",
        "inconsistent",
        "arithmetic",
        "printed",
        "chaotic",
        "bound",
    ),
    "not reproduced": ("not reproducible", "not supported", "fails", "not"),
}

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


def format_table(rows: list[dict], *, title: str = "", max_width: int = 100) -> str:
    """Plain-text table of ``rows`` (paper | toolbox | status | why); a table wider than
    ``max_width`` is printed one wrapped block per row instead, so no line exceeds it.

    Parameters
    ----------
    rows : list of dict
        Rows with the keys of :data:`COLUMNS`.
    title : str, optional
        A line printed above the table.
    max_width : int, default 100
        Longest line.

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
    if sum(width.values()) + 3 * (len(COLUMNS) - 1) > max_width:
        return _records(rows, title=title, max_width=max_width)
    line = " | ".join(f"{c:<{width[c]}}" for c in COLUMNS)
    out = [title, line, "-+-".join("-" * width[c] for c in COLUMNS)] if title else [line]
    for r in rows:
        out.append(" | ".join(f"{r[c]!s:<{width[c]}}" for c in COLUMNS).rstrip())
    return "\n".join(out)


def _records(rows: list[dict], *, title: str, max_width: int) -> str:
    """A table too wide for ``max_width`` columns, one block per row, wrapped."""
    out = [title, "=" * min(max_width, max(len(title), 1))] if title else []
    for r in rows:
        out.extend(
            textwrap.wrap(f"{r['quantity']} — {r['status']}", max_width, subsequent_indent="  ")
        )
        for label in ("paper", "toolbox", "why"):
            text = str(r[label]).strip()
            if text and text != "–":
                out.extend(
                    textwrap.wrap(
                        text,
                        max_width,
                        initial_indent=f"  {label + ':':<9}",
                        subsequent_indent=" " * 11,
                        break_on_hyphens=False,
                    )
                )
    return "\n".join(out)


def status_class(status: str) -> str:
    """The :data:`STATUS_CLASSES` key of a row's status (``"other"`` when none matches)."""
    s = status.strip().lower()
    best, length = "other", 0
    for cls, prefixes in STATUS_CLASSES.items():
        for pre in prefixes:
            if s.startswith(pre) and len(pre) > length:
                best, length = cls, len(pre)
    return best


def summary(tables: dict, *, max_width: int = 100) -> str:
    """One screen: per part, how many rows agree with the paper, differ for a stated reason,
    or are not reproduced, with the statuses counted.

    Parameters
    ----------
    tables : dict of str to list of dict
        The rows by part (``{"design": rows, ...}``).
    max_width : int, default 100
        Line width.

    Returns
    -------
    str

    Examples
    --------
    >>> rows = [row("a", "1", "1", "reproduced"), row("b", "2", "3", "differs", "why")]
    >>> print(summary({"design": rows}))
    summary: 2 rows
      design: 1 agrees with the paper (reproduced 1); 1 differs for a stated reason (differs 1)
    """
    n = sum(len(rows) for rows in tables.values())
    out = [f"summary: {n} rows"]
    for part, rows in tables.items():
        groups: dict[str, dict[str, int]] = {}
        for r in rows:
            g = groups.setdefault(status_class(str(r["status"])), {})
            g[str(r["status"])] = g.get(str(r["status"]), 0) + 1
        pieces = []
        for cls in (*STATUS_CLASSES, "other"):
            if cls in groups:
                counts = ", ".join(f"{s} {k}" for s, k in sorted(groups[cls].items()))
                total = sum(groups[cls].values())
                verb = (
                    cls
                    if total == 1
                    else cls.replace("agrees", "agree").replace("differs", "differ")
                )
                pieces.append(f"{total} {verb} ({counts})")
        out.extend(
            textwrap.wrap(
                f"{part}: " + "; ".join(pieces),
                max_width,
                initial_indent="  ",
                subsequent_indent="    ",
                break_on_hyphens=False,
            )
        )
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
