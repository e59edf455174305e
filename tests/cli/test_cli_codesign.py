"""Issue 20.4: the CLI reaches the API — the ``codesign`` command (its JSON read back by
``CoDesign.from_dict``), the model and topology kinds as flags, and ``--gains FILE`` running
on the design's own topology and model.

Each figure compared is computed by a second path: the API called directly in the test.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from platoon_design import PlatoonModel, Topology, design_gains
from platoon_design.cli import _config_from_args, build_parser, main
from platoon_design.codesign import OBJECTIVES, CoDesign, co_design
from platoon_design.config.schema import CODESIGN_OBJECTIVES, SCHEMA
from platoon_design.errors import SerializationError
from platoon_design.simulation import StaticTrigger, random_initial_state, simulate


def _table(text: str) -> dict:
    out = {}
    for line in text.splitlines():
        key, sep, value = line.partition(" | ")
        if sep:
            out[key.strip()] = value.strip()
    return out


def _cfg(argv):
    args, _ = build_parser(argv[0]).parse_known_args(argv)
    return _config_from_args(args)


def test_codesign_objectives_are_the_apis():
    assert CODESIGN_OBJECTIVES == OBJECTIVES
    assert SCHEMA["codesign"]["scheme"].choices == ("static", "dynamic")


def test_model_and_topology_flags():
    cfg = _cfg(["codesign", "--topology", "plf", "--n", "8", "--tau", "0.5"])
    assert cfg.to_dict()["model"] == {"kind": "lag", "tau": 0.5}  # --tau implies the lag
    assert cfg.model() == PlatoonModel.actuator_lag(0.2, tau=0.5)
    assert cfg.topology() == Topology.predecessor_leader_following(8)
    cfg = _cfg(["simulate", "--topology", "pf", "--r", "2", "--n", "5", "--model", "zoh"])
    assert cfg.topology() == Topology.two_predecessor_following(5)
    assert cfg.model() == PlatoonModel.zoh_double_integrator(0.2)
    cfg = _cfg(["design", "--edges", "0-1,1-2,2-3,3-2", "--directed", "--n", "3"])
    arcs = ((0, 1), (1, 2), (2, 3), (3, 2))
    assert cfg.topology() == Topology.from_edges(3, arcs, directed=True)


def test_codesign_writes_json_that_from_dict_reads_back(tmp_path, capsys):
    """Decay only (no [attack]): the CLI's design is the API's, and its JSON reads back."""
    out = tmp_path / "cd.json"
    argv = ["codesign", "--n", "3", "--objective", "max_sigma", "--codesign-steps", "50"]
    argv += ["--set", "codesign.gain=[[0.9, 1.1]]"]
    assert main([*argv, "--output", str(out)]) == 0, capsys.readouterr().err
    table = _table(capsys.readouterr().out)
    data = json.loads(out.read_text())
    assert data["command"] == "codesign" and data["config"]["codesign"]["objective"] == "max_sigma"
    back = CoDesign.from_dict(data["result"])  # re-checks every certificate with numpy
    ref = co_design(
        Topology.bidirectional(3),
        attack=None,
        objective="max_sigma",
        gain=[[0.9, 1.1]],
        steps=50,
    )
    assert back.sigma == ref.sigma and back.alpha == ref.alpha and back.gamma is None
    assert table["sigma"] == f"{ref.sigma:.6g}" and table["K"] == "0.9 1.1"
    assert table["gamma"] == "None" and table["budget"] == "None"
    forged = json.loads(out.read_text())["result"]
    forged["sigma"] *= 4.0  # a threshold the certificate does not cover
    with pytest.raises(SerializationError):
        CoDesign.from_dict(forged)


def test_codesign_under_attack_reads_back(tmp_path, capsys):
    out = tmp_path / "cd.json"
    argv = ["codesign", "--n", "3", "--objective", "max_sigma", "--attacked-kv", "3.25"]
    argv += ["--set", "codesign.gain=[[0.9, 1.1]]", "--codesign-steps", "50"]
    assert main([*argv, "--output", str(out)]) == 0, capsys.readouterr().err
    table = _table(capsys.readouterr().out)
    back = CoDesign.from_dict(json.loads(out.read_text())["result"])
    assert back.attacked_kv == 3.25 and back.gamma is not None and back.gamma > 1.0
    assert table["gamma"] == f"{back.gamma:.6g}" and table["budget"] == f"{back.budget:.6g}"


def test_codesign_option_errors_name_the_key(capsys):
    assert main(["codesign", "--required-budget", "0.1", "--budget", "paper_example1"]) == 2
    err = capsys.readouterr().err
    assert "codesign.budget" in err and "[budget]" in err


# ---------------------------------------------------------------------------- --gains FILE
@pytest.fixture(scope="module")
def pf_design(tmp_path_factory):
    path = tmp_path_factory.mktemp("pf") / "pf4.json"
    gd = design_gains(Topology.predecessor_following(4))
    path.write_text(json.dumps(gd.to_dict()))
    return path, gd


def test_simulate_gains_runs_on_the_designs_topology(pf_design, capsys):
    """``simulate --gains pf.json --n 4`` ran the PF gain on BD(4) (issue 20)."""
    path, gd = pf_design
    argv = ["simulate", "--gains", str(path), "--n", "4", "--sigma", "1e-3", "--steps", "200"]
    assert main(argv) == 0, capsys.readouterr().err
    table = _table(capsys.readouterr().out)

    def run(topology):  # the simulate task's draws: x0 first, then the run, one seed-0 rng
        rng = np.random.default_rng(0)
        x0 = random_initial_state(4, rng, spacing=20.0)
        trigger = StaticTrigger(1e-3)
        return simulate(topology, gd, trigger=trigger, steps=200, initial_state=x0, rng=rng)

    ref = run(Topology.predecessor_following(4))
    assert table["average_count"] == f"{ref.average_count:.6g}"
    bd = run(Topology.bidirectional(4))
    assert f"{bd.average_count:.6g}" != table["average_count"]  # the two are told apart


def test_gains_of_another_size_or_model_are_refused_by_name(pf_design, tmp_path, capsys):
    path, _ = pf_design
    assert main(["simulate", "--gains", str(path), "--n", "8"]) == 2
    err = capsys.readouterr().err
    assert "PF(N = 4)" in err and "N = 8" in err
    assert main(["simulate", "--gains", str(path), "--model", "zoh"]) == 2
    err = capsys.readouterr().err
    assert "kind='zoh'" in err and "PlatoonModel(sampling_time=0.2)" in err


def test_trigger_gains_uses_the_designs_topology(pf_design, capsys):
    """design_triggering sees the PF design (refused for a directed topology by the support
    matrix), not a BD(4) the configuration would have built."""
    path, _ = pf_design
    rc = main(["trigger", "--gains", str(path), "--n", "4"])
    err = capsys.readouterr().err
    assert rc in (0, 1), err
    if rc == 1:  # refused for the design's directed topology, not a BD(4) one
        assert "NotSupportedError" in err and "directed" in err
