"""The example scripts run, and their reproduction rows say what the tests say."""

from __future__ import annotations

import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "examples"))

from reproduction import design_rows, format_table  # noqa: E402


def test_design_rows_statuses():
    rows = {r["quantity"]: r for r in design_rows()}
    assert rows["K from (16)"]["status"] == "reproduced"
    assert rows["λ1(H), BD"]["status"] == "reproduced"
    assert rows["Lemma 1 bound, switched"]["status"] == "differs"  # 3.83225 vs the paper's 3.85
    assert "1.0313 (H)" in rows["(13) right side"]["toolbox"]
    assert "1.1099" in rows["(13) right side"]["toolbox"]
    text = format_table(list(rows.values()), title="t")
    assert "0.125942" in text


def test_reproduce_paper_script_runs(tmp_path):
    out = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "reproduce_paper.py"), str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=600,
        env={"MPLBACKEND": "Agg", "PATH": "/usr/bin:/bin"},
    )
    assert out.returncode == 0, out.stderr
    assert "K from (16)" in out.stdout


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
