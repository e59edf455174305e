"""Reproduce the paper's figures and say where the toolbox differs, and why.

Run ``python examples/reproduce_paper.py [output_dir]``. Every toolbox figure is computed
here; the paper's printed values are the references (see ``examples/reproduction.py``).
"""

from __future__ import annotations

import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

from reproduction import design_rows, format_table


def main(output_dir: str | None = None) -> None:
    out = pathlib.Path(output_dir or pathlib.Path(__file__).resolve().parent / "output")
    out.mkdir(parents=True, exist_ok=True)
    print(format_table(design_rows(), title="Gain design (Section II, appendix)"))
    print()
    from reproduction_triggering import triggering_rows

    print(format_table(triggering_rows(), title="Triggering design and Theorems 1–2 (Section III)"))
    print()
    from reproduction_tolerance import tolerance_rows

    print(format_table(tolerance_rows(), title="The Example 1 budget, bracketed (Theorem 1)"))
    print()
    from reproduction_simulation import simulation_rows

    print(format_table(simulation_rows(output_dir=out), title="Simulations (Section V, Table I)"))
    print(f"\nfigures saved in {out}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else None)
