"""Reproduce the paper's figures and say where the toolbox differs, and why.

Run ``python examples/reproduce_paper.py [output_dir]`` (figures default to
``examples/output``). The tables come from :mod:`platoon_design.paper`; the paper's printed
values are its reference data, every toolbox figure is computed when this runs.
"""

import pathlib
import sys

from platoon_design import paper

if __name__ == "__main__":
    default = pathlib.Path(__file__).resolve().parent / "output"
    paper.main(sys.argv[1] if len(sys.argv) > 1 else default)
