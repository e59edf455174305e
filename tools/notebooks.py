"""Write the tutorials (MyST text notebooks in ``docs/tutorials``) as Jupyter ``.ipynb`` files.

Run by ``make notebooks`` (docs/install.md) and at documentation build time (the notebooks are
offered for download next to each tutorial). The conversion is jupytext's: the code cells of
a written notebook are exactly the tutorial's ``{code-cell}`` blocks, in order.

Usage: ``python tools/notebooks.py OUTPUT_DIR``
"""

from __future__ import annotations

import pathlib
import sys

HERE = pathlib.Path(__file__).resolve().parent
TUTORIALS = HERE.parent / "docs" / "tutorials"


def tutorials() -> list[pathlib.Path]:
    """The tutorial sources, in order (``index.md`` is a table of contents, not a notebook)."""
    return sorted(p for p in TUTORIALS.glob("[0-9][0-9]_*.md"))


def write_notebooks(out: pathlib.Path) -> list[pathlib.Path]:
    """Convert every tutorial to ``out/<name>.ipynb``; return the files written."""
    import jupytext

    out.mkdir(parents=True, exist_ok=True)
    written = []
    for src in tutorials():
        nb = jupytext.read(src, fmt="md:myst")
        nb.metadata.setdefault("kernelspec", {"name": "python3", "display_name": "Python 3"})
        dst = out / f"{src.stem}.ipynb"
        jupytext.write(nb, dst, fmt="ipynb")
        written.append(dst)
    return written


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print(__doc__.strip().splitlines()[-1], file=sys.stderr)
        return 2
    for f in write_notebooks(pathlib.Path(argv[0])):
        print(f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
