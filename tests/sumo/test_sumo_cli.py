"""``platoon-design sumo`` and the ``sumo`` sweep task (thin layers over simulate_sumo)."""

from __future__ import annotations

import json
import math

import numpy as np

from platoon_design.cli import main
from platoon_design.simulation import PeriodicTrigger
from platoon_design.sumo import SumoResult, simulate_sumo
from platoon_design.sweep import evaluate, run


def test_cli_sumo_writes_a_readable_result(tmp_path, capsys):
    out = tmp_path / "r.json"
    code = main(
        [
            "sumo",
            "--n",
            "6",
            "--xi",
            str(math.sqrt(0.98)),
            "--steps",
            "40",
            "--model-lag",
            "0.2",
            "--output",
            str(out),
        ]
    )
    assert code == 0
    text = capsys.readouterr().out
    assert "platoon-design sumo" in text and "min_gap" in text and "minimum gap" in text
    data = json.loads(out.read_text())
    res = SumoResult.from_dict(data["result"])
    assert res.fidelity == "lag" and res.model_lag == 0.2 and res.steps == 40
    assert data["metrics"]["min_gap"] == res.min_gap
    assert data["metrics"]["broadcasts_total"] == int(res.counts.sum())


def test_cli_sumo_bad_option_is_a_usage_error(capsys):
    assert main(["sumo", "--steps", "5", "--max-accel", "-1"]) == 2
    assert "sumo.max_accel" in capsys.readouterr().err


def test_sumo_task_equals_the_api():
    cfg = {
        "topology": {"n": 6},
        "design": {"xi": math.sqrt(0.98)},
        "trigger": {"scheme": "periodic"},
        "simulation": {"steps": 30},
        "sumo": {"model_lag": 0.5, "max_accel": 2.0, "max_decel": 3.0},
    }
    ev = evaluate(cfg, task="sumo")
    api = simulate_sumo(
        _gains(), trigger=PeriodicTrigger(), steps=30, model_lag=0.5, max_accel=2.0, max_decel=3.0
    )
    assert ev.task == "sumo" and ev.metrics["fidelity"] == "lag"
    assert np.array_equal(ev.result.states, api.states)
    assert ev.metrics["collisions"] == 0 and ev.metrics["min_gap"] == api.min_gap


def _gains():
    from platoon_design import Topology, design_gains

    return design_gains(Topology.bidirectional(6), xi=math.sqrt(0.98))


def test_sweep_over_the_engine_lag(tmp_path):
    cfg = {
        "topology": {"n": 6},
        "design": {"xi": math.sqrt(0.98)},
        "trigger": {"scheme": "periodic"},
        "simulation": {"steps": 20},
        "sweep": {"task": "sumo", "parameters": {"sumo.model_lag": [0.0, 0.5, 1.0]}},
    }
    res = run(cfg, output=tmp_path / "rows.jsonl", workers=1, progress=False)
    rows = sorted(res.rows(), key=lambda r: r["index"])
    assert [r["status"] for r in rows] == ["ok"] * 3
    assert [r["sumo.model_lag"] for r in rows] == [r["model_lag"] for r in rows] == [0.0, 0.5, 1.0]
    assert all(
        r["task"] == "sumo" and r["fidelity"] == "lag" and r["collisions"] == 0 for r in rows
    )
    # τ = 0 through the CC engine (α = 1) is the ZOH double integrator: fidelity (a)'s run
    zoh = simulate_sumo(_gains(), trigger=PeriodicTrigger(), steps=20)
    assert abs(rows[0]["final_error"] - np.abs(zoh.tracking_errors[-1]).max()) < 1e-9
    assert rows[2]["final_error"] != rows[0]["final_error"]
