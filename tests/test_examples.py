"""The example scripts run, and print what :mod:`platoon_design.paper` computes."""

from __future__ import annotations

import contextlib
import io
import pathlib
import subprocess
import sys

from platoon_design import paper

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_reproduce_paper_script_prints_the_package_tables(tmp_path):
    out = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "reproduce_paper.py"), str(tmp_path / "a")],
        capture_output=True,
        text=True,
        timeout=600,
        env={"MPLBACKEND": "Agg", "PATH": "/usr/bin:/bin"},
    )
    assert out.returncode == 0, out.stderr
    for title in paper.TITLES.values():
        assert title in out.stdout
    assert "K from (16)" in out.stdout
    assert len(list((tmp_path / "a").glob("*.png"))) == 11
    # the script is paper.main: the same text, table for table (design part checked here,
    # the others are as deterministic and cost the run above again)
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        print(paper.format_table(paper.design_rows(), title=paper.TITLES["design"]))
    assert out.stdout.startswith(buf.getvalue())


def test_optimal_topology_main_job_runs(tmp_path):
    """`make demo`: the paper's switch is found and proven optimal, the figures are saved."""
    out = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "optimal_topology.py"), str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=600,
        env={"MPLBACKEND": "Agg", "PATH": "/usr/bin:/bin"},
    )
    assert out.returncode == 0, out.stderr
    lam = (3 + 5**0.5) / 2  # λmax of the appendix topology, closed form
    assert f"{lam:.6f}" in out.stdout
    pngs = sorted(p.name for p in tmp_path.glob("optimal_topology_*.png"))
    assert len(pngs) == 4, pngs
