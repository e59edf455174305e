"""The sweep's design and simulate tasks run on every topology kind and model (issue 20.4)."""

from __future__ import annotations

import numpy as np
import pytest

from platoon_design import PlatoonModel, Topology, design_gains
from platoon_design.sweep import evaluate

LAG = {"kind": "lag", "tau": 0.5, "sampling_time": 0.1}


@pytest.mark.parametrize("kind", ["pf", "bidirectional"])
@pytest.mark.parametrize("model", [None, LAG])
def test_design_and_simulate_metrics_are_the_api_figures(kind, model):
    cfg = {"topology": {"kind": kind, "n": 4}}
    if model is not None:
        cfg["model"] = model
    ev = evaluate(cfg, task="design")
    topo = Topology.predecessor_following(4) if kind == "pf" else Topology.bidirectional(4)
    m = PlatoonModel() if model is None else PlatoonModel.actuator_lag(0.1, tau=0.5)
    gd = design_gains(topo, m)
    K = np.asarray(gd.K).ravel()
    assert ev.metrics["kp"] == pytest.approx(K[0], rel=1e-9)
    assert ev.metrics["kv"] == pytest.approx(K[1], rel=1e-9)
    assert ("k2" in ev.metrics) == (K.size == 3)
    assert ev.metrics["decay_rate"] == pytest.approx(gd.decay_rate, rel=1e-9)
    if kind == "pf":  # every eigenvalue of a PF H is 1 (lower triangular, unit diagonal)
        assert ev.metrics["directed"] is True
        assert ev.metrics["re_lambda_min"] == ev.metrics["re_lambda_max"] == 1.0
        assert "lambda_min" not in ev.metrics
    else:
        assert ev.metrics["lambda_max"] == pytest.approx(np.linalg.eigvalsh(topo.H)[-1])
    sim = evaluate({**cfg, "simulation": {"steps": 30}}, task="simulate")
    assert sim.metrics["kp"] == ev.metrics["kp"] and sim.metrics["steps"] == 30
    assert sim.metrics["finite"]
