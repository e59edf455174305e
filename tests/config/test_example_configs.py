"""Every example configuration in examples/configs/ runs with the command on its first line
(issue 16.7), in a scratch folder, and gives what the API gives directly."""

from __future__ import annotations

import math
import pathlib
import shlex
import shutil

import pytest

from platoon_design import Topology, design_gains
from platoon_design.cli import main
from platoon_design.sweep import read_rows

ROOT = pathlib.Path(__file__).resolve().parents[2]
CONFIGS = sorted((ROOT / "examples" / "configs").glob("*.toml"))


def _table(text: str) -> dict:
    out = {}
    for line in text.splitlines():
        key, sep, value = line.partition(" | ")
        if sep:
            out[key.strip()] = value.strip()
    return out


def test_there_are_example_configs():
    names = {p.stem for p in CONFIGS}
    assert {"design", "trigger", "simulate", "search", "mitigate", "sweep"} <= names


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.stem)
def test_example_config_runs(path, tmp_path, monkeypatch, capsys):
    first = path.read_text().splitlines()[0]
    assert first.startswith("# platoon-design "), "the first line names the command"
    argv = shlex.split(first[len("# platoon-design ") :])
    local = tmp_path / path.name
    shutil.copy(path, local)
    argv[argv.index("--config") + 1] = str(local)
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 0, capsys.readouterr().err
    out = capsys.readouterr().out
    table = _table(out)
    if path.stem == "design":
        ref = design_gains(Topology.bidirectional(6), xi=math.sqrt(0.98))
        assert table["kp"] == f"{ref.kp:.6g}" and table["kv"] == f"{ref.kv:.6g}"
    elif path.stem == "search":
        assert int(table["candidates"]) == 5
    elif path.stem == "sweep":
        rows = read_rows(tmp_path / "rows.jsonl")  # next to the config
        assert len(rows) == 8 and all(r["status"] == "ok" for r in rows)
    elif path.stem == "monte_carlo":
        assert table["scenarios"] == "200" and table["envelope_violating"] == "0"
    else:
        assert table, out
