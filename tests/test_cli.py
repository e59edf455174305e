"""The ``platoon-design`` command line, end to end through the console script (and
``python -m platoon_design.cli``): every subcommand's table and JSON equal the Python API's
results; ``--help`` is complete; bad configurations name the key and the file."""

from __future__ import annotations

import json
import math
import os
import pathlib
import re
import subprocess
import sys

import numpy as np
import pytest

from platoon_design import (
    AttackBudget,
    AttackSequence,
    GainAttack,
    GainDesign,
    Topology,
    design_gains,
)
from platoon_design.cli import _COMMANDS, _GROUPS, main
from platoon_design.mitigation import MitigationResult, TopologySearchResult
from platoon_design.simulation import SimulationResult, StaticTrigger, simulate
from platoon_design.sweep import read_rows

XI = math.sqrt(0.98)
ROOT = pathlib.Path(__file__).resolve().parents[1]
SCRIPT = pathlib.Path(sys.executable).parent / "platoon-design"


def cli(*args, module: bool = False, cwd=None) -> subprocess.CompletedProcess:
    """Run the console script (or ``python -m platoon_design.cli``) in a subprocess."""
    cmd = [sys.executable, "-m", "platoon_design.cli"] if module else [str(SCRIPT)]
    return subprocess.run(
        [*cmd, *map(str, args)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=cwd,
        env={**os.environ, "MPLBACKEND": "Agg"},
    )


def table(stdout: str) -> dict:
    """The ``key | value`` rows of a printed table."""
    out = {}
    for line in stdout.splitlines():
        if " | " in line and line.count(" | ") == 1:
            k, v = line.split(" | ")
            out[k.strip()] = v.strip()
    return out


@pytest.fixture()
def design_file(tmp_path, paper_design):
    """The paper's gain design as JSON, written by the API (not by the CLI under test)."""
    p = tmp_path / "design.json"
    p.write_text(json.dumps(paper_design.to_dict()))
    return p


def test_console_script_is_installed():
    assert SCRIPT.is_file(), (
        f"{SCRIPT} is missing: reinstall the package (pip install -e .) to register "
        "[project.scripts]"
    )
    assert os.access(SCRIPT, os.X_OK)


@pytest.mark.parametrize("module", [False, True], ids=["console-script", "python-m"])
def test_design(tmp_path, module):
    conf = tmp_path / "d.toml"
    conf.write_text("[topology]\nn = 5\n[design]\nmethod = 'riccati'\n")
    out = tmp_path / "design.json"
    # the flag --n 6 overrides the file's n = 5
    r = cli("design", "--config", conf, "--n", 6, "--xi", repr(XI), "--output", out, module=module)
    assert r.returncode == 0, r.stderr
    ref = design_gains(Topology.bidirectional(6), xi=XI)
    t = table(r.stdout)
    assert t["kp"] == f"{ref.kp:.6g}" and t["kv"] == f"{ref.kv:.6g}"
    assert t["kv_high"] == f"{ref.attack_threshold_kv:.6g}"
    data = json.loads(out.read_text())
    assert data["command"] == "design" and data["config"]["topology"]["n"] == 6
    gd = GainDesign.from_dict(data["result"])
    np.testing.assert_array_equal(gd.K, ref.K)
    np.testing.assert_array_equal(gd.P, ref.P)
    assert data["metrics"]["kp"] == ref.kp and data["metrics"]["decay_rate"] == ref.decay_rate


def test_simulate(tmp_path, design_file, paper_design):
    conf = tmp_path / "sim.toml"
    conf.write_text(
        f"[gains]\nfile = '{design_file.name}'\n"
        "[trigger]\nscheme = 'static'\nsigma = 2e-3\n"
        "[attack]\nattacked_kv = 3.25\nsequence = 'reference'\n"
        "[simulation]\nsteps = 300\n"
    )
    out = tmp_path / "sim.json"
    r = cli("simulate", "--config", conf, "--output", out, "--targets", "5,6", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    ref = simulate(
        Topology.bidirectional(6),
        paper_design,
        trigger=StaticTrigger(2e-3),
        attack=(AttackSequence.reference(300), GainAttack(attacked_kv=3.25, targets=(5, 6))),
        steps=300,
    )
    t = table(r.stdout)
    assert t["broadcasts_total"] == str(int(ref.counts.sum()))
    assert t["attacked_steps"] == str(int(ref.attacked.any(axis=1).sum()))
    assert "broadcasts" in r.stdout and "consensus time" in r.stdout  # the result's summary
    data = json.loads(out.read_text())
    assert SimulationResult.from_dict(data["result"]) == ref
    assert data["metrics"]["average_count"] == ref.average_count


def test_simulate_batch_flags(capsys):
    """Monte Carlo batch from flags only (in process: the same ``main``)."""
    argv = [
        "simulate",
        "--xi",
        repr(XI),
        "--scheme",
        "periodic",
        "--sequence",
        "random",
        "--budget",
        "paper_example1",
        "--scenarios",
        "30",
        "--steps",
        "100",
        "--envelope",
    ]
    assert main(argv) == 0
    t = table(capsys.readouterr().out)
    assert t["scenarios"] == "30" and t["envelope_violating"] == "0"
    assert float(t["envelope_max_ratio"]) <= 1 + 1e-9


def test_trigger(tmp_path, design_file, paper_design):
    from platoon_design.triggering import TriggeringDesign, design_triggering, secure_consensus

    out = tmp_path / "trig.json"
    r = cli(
        "trigger",
        "--gains",
        design_file,
        "--sigma",
        0,
        "--multipliers",
        "aggregated",
        "--budget",
        "paper_example1",
        "--delta-star",
        0.4,
        "--output",
        out,
    )
    assert r.returncode == 0, r.stderr
    ref = design_triggering(paper_design, sigma=0.0, multipliers="aggregated")
    verdict = secure_consensus(ref, AttackBudget.paper_example1(), 0.4)
    data = json.loads(out.read_text())
    td = TriggeringDesign.from_dict(data["result"])
    assert td.alpha == ref.alpha and td.gamma == ref.gamma and td.budget == ref.budget
    assert data["metrics"]["secure_holds"] is verdict.holds
    assert data["extra"]["verdict"]["bound"] == verdict.bound
    t = table(r.stdout)
    assert t["alpha"] == f"{ref.alpha:.6g}" and t["secure_holds"] == str(verdict.holds)


def test_search(tmp_path):
    out = tmp_path / "search.json"
    r = cli("search", "--n", 6, "--comm-range", 3, "--top", 3, "--output", out)
    assert r.returncode == 0, r.stderr
    res = TopologySearchResult.from_dict(json.loads(out.read_text())["result"])
    # closed form: three pinned paths of length m = 2, 2 + 2cos(2π/(2m+1))
    assert abs(res.lambda_max - (2 + 2 * math.cos(2 * math.pi / 5))) < 1e-9
    assert res.proven_optimal and len(res.candidates) == 3
    assert "0-1 0-2 0-3 1-4 2-5 3-6" in r.stdout
    ranks = [line.split()[0] for line in r.stdout.splitlines() if re.match(r"\s+\d+\s+\d", line)]
    assert ranks == ["1", "2", "3"]


def test_mitigate_then_simulate_the_switch(tmp_path, design_file, paper_design, capsys):
    out = tmp_path / "mit.json"
    r = cli(
        "mitigate",
        "--gains",
        design_file,
        "--attacked-kv",
        3.25,
        "--comm-range",
        3,
        "--output",
        out,
    )
    assert r.returncode == 0, r.stderr
    res = MitigationResult.from_dict(json.loads(out.read_text())["result"])
    T, kp = 0.2, paper_design.kp
    assert res.lambda_max < 2 / (T * (3.25 - T * kp / 2))
    links = ",".join(f"{i}-{j}" for i, j in res.topology.links)
    # the persistent attack on the mitigated topology, through the CLI: stable
    sim = cli(
        "simulate",
        "--gains",
        design_file,
        "--edges",
        links,
        "--n",
        6,
        "--scheme",
        "periodic",
        "--attacked-kv",
        3.25,
        "--attack-start",
        0,
        "--steps",
        1500,
    )
    assert sim.returncode == 0, sim.stderr
    t = table(sim.stdout)
    assert t["attacked_steps"] == "1500" and float(t["final_error"]) < 1e-2
    # and on BD it diverges (in process: the same main())
    argv = [
        "simulate",
        "--gains",
        str(design_file),
        "--scheme",
        "periodic",
        "--attacked-kv",
        "3.25",
        "--attack-start",
        "0",
        "--steps",
        "300",
    ]
    assert main(argv) == 0
    assert float(table(capsys.readouterr().out)["final_error"]) > 1e3


def test_sweep(tmp_path, capsys):
    conf = tmp_path / "sweep.toml"
    conf.write_text(
        f"[design]\nxi = {XI!r}\n[trigger]\nsigma = 1e-3\n[simulation]\nsteps = 100\n"
        "[attack]\nsequence = 'reference'\n"
        "[sweep]\noutput = 'rows.jsonl'\n[sweep.parameters]\n'trigger.sigma' = [1e-4, 1e-3]\n"
    )
    r = cli("sweep", "--config", conf, "--grid", "attack.attacked_kv=3.0,3.25", "--workers", 2)
    assert r.returncode == 0, r.stderr
    rows = read_rows(tmp_path / "rows.jsonl")  # sweep.output is relative to the config file
    assert len(rows) == 4 and {r["status"] for r in rows} == {"ok"}
    assert {(r["trigger.sigma"], r["attack.attacked_kv"]) for r in rows} == {
        (s, k) for s in (1e-4, 1e-3) for k in (3.0, 3.25)
    }
    assert "4 tasks, 0 already done, 4 computed now" in r.stdout
    assert "sweep simulate" in r.stderr and "4/4" in r.stderr  # the progress bar
    assert main(["sweep", "--config", str(conf), "--grid", "attack.attacked_kv=3.0,3.25"]) == 0
    assert "4 tasks, 4 already done, 0 computed now" in capsys.readouterr().out


def test_reproduce_design_part(tmp_path):
    from platoon_design.paper import design_rows

    out = tmp_path / "repro.json"
    r = cli("reproduce", "--part", "design", "--output", out)
    assert r.returncode == 0, r.stderr
    rows = json.loads(out.read_text())["tables"]["design"]
    assert rows == design_rows()
    assert "K from (16)" in r.stdout and "reproduced" in r.stdout


# ---------------------------------------------------------------------------- help and errors
@pytest.mark.parametrize("command", [*_COMMANDS, "sweep", "reproduce"])
def test_help_is_complete(command, capsys):
    with pytest.raises(SystemExit) as exc:
        main([command, "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    assert text.startswith(f"usage: platoon-design {command}")
    if command in _COMMANDS:
        for group in _COMMANDS[command]["groups"]:
            for flag, key, _ in _GROUPS[group]:
                assert flag in text and f"({key})" in text, (command, flag)
        assert "config sections read:" in text and "example:" in text
        for flag in ("--config", "--set", "--output"):
            assert flag in text
    elif command == "sweep":
        for flag in (
            "--grid",
            "--workers",
            "--scheduler",
            "--restart",
            "--no-progress",
            "--samples",
            "--repeats",
            "--sweep-seed",
            "--task",
            "--mode",
        ):
            assert flag in text
    else:
        assert "--part" in text and "platoon_design.paper" in text and "tolerance" in text


def test_config_errors_name_key_and_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[design]\nxii = 0.99\n")
    r = cli("design", "--config", bad)
    assert r.returncode == 2
    assert "bad.toml: unknown key 'design.xii' (did you mean 'xi'?)" in r.stderr
    assert "Traceback" not in r.stderr


@pytest.mark.parametrize(
    ("argv", "code", "fragment"),
    [
        (
            ["design", "--set", "design.xi=high"],
            2,
            "command line: design.xi must be a real number, got str 'high'",
        ),
        (["design", "--set", "topology.n"], 2, "--set takes KEY=VALUE"),
        (["design", "--set", "topolgy.n=3"], 2, "unknown section in 'topolgy.n'"),
        (["design", "--xi", "0.5"], 1, "InfeasibleDesignError: xi=0.5 is outside"),
        (
            ["design", "--method", "lmi", "--xi", "0.99"],
            2,
            "command line: [design] xi and W apply to method='riccati' only",
        ),
        (
            ["simulate", "--set", "simulation.initial_state=[[1, 2]]"],
            2,
            "[simulation] initial_state must have shape (7, 2)",
        ),
        (
            ["simulate", "--scheme", "dynamic", "--sigma", "0.1"],
            2,
            "trigger scheme 'dynamic' needs trigger.rho",
        ),
        (["mitigate", "--attacked-kv", "3.25"], 2, "[limits] needs limits.comm_range"),
        (["sweep", "--output", "x.jsonl"], 2, "a sweep needs sweep.parameters"),
    ],
)
def test_errors_in_process(argv, code, fragment, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == code
    assert fragment in capsys.readouterr().err


def test_json_config_and_set(tmp_path, capsys):
    conf = tmp_path / "c.json"
    conf.write_text(json.dumps({"topology": {"n": 4}, "design": {"xi": 0.995}}))
    assert (
        main(["design", "--config", str(conf), "--set", "topology.kind=bidirectional_leader"]) == 0
    )
    ref = design_gains(Topology.bidirectional_leader(4), xi=0.995)
    assert table(capsys.readouterr().out)["kp"] == f"{ref.kp:.6g}"
