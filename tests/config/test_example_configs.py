"""Every example configuration in examples/configs/ runs with the command on its first line
(issue 16.7), in a scratch folder, and gives what the API gives directly."""

from __future__ import annotations

import json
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
    if argv[0] == "codesign":
        _check_codesign(argv, local, capsys)
        return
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


def _check_codesign(argv, config, capsys):
    """A codesign example runs and writes JSON that CoDesign.from_dict reads back — or, when
    the support matrix refuses its cell, exits 1 with that cell's typed refusal (issue 20's
    acceptance line: an 8-follower PLF platoon with 0.5 s lag)."""
    from platoon_design import _support
    from platoon_design.codesign import CoDesign
    from platoon_design.config import load_config

    cfg = load_config(config)
    model, topology, opts = cfg.codesign_arguments()
    c = _support.cell(
        "co_design",
        _support.topology_class(topology),
        _support.model_class(model),
        _support.attack_shape(opts["attack"], topology.n),
    )
    rc = main(argv)
    captured = capsys.readouterr()
    out = pathlib.Path(argv[argv.index("--output") + 1])
    if c.supported:
        assert rc == 0, captured.err
        back = CoDesign.from_dict(json.loads(out.read_text())["result"])  # re-checked
        assert back.topology == topology and back.model in (None, model)
        assert _table(captured.out)["sigma"] == f"{back.sigma:.6g}"
    else:
        assert rc == 1 and not out.exists()
        assert "NotSupportedError" in captured.err and c.reason in captured.err
        cell_text = f"co_design × {c.topology} × {c.model} × {c.attack} attack"
        assert cell_text in captured.err.replace("no attack", "none attack")
