"""Directed topologies and general models at the analyses' entry points (issue 14, item 5):
each works or raises NotSupportedError saying which combination and why."""

from __future__ import annotations

import numpy as np
import pytest

from platoon_design import (
    BandwidthLimits,
    GainAttack,
    PlatoonModel,
    StaticTrigger,
    Topology,
    design_gains,
    design_triggering,
    mitigate,
    simulate,
    simulate_batch,
)
from platoon_design.errors import NotSupportedError

LAG = PlatoonModel.actuator_lag(0.2, tau=0.5)


def x0(n, nx=2):
    x = np.zeros((n + 1, nx))
    x[:, 0] = -20.0 * np.arange(n + 1)
    x[:, 1] = 20.0
    x[2, 0] += 1.5
    return x


@pytest.fixture(scope="module")
def designs():
    return {
        "PF-paper": design_gains(Topology.predecessor_following(6)),
        "BD-lag": design_gains(Topology.bidirectional(6), LAG),
        "PF-lag": design_gains(Topology.predecessor_following(6), LAG),
    }


def test_simulate_directed_paper_model_works(designs):
    d = designs["PF-paper"]
    r = simulate(d.topology, d, trigger=StaticTrigger(1e-3), steps=200, initial_state=x0(6))
    assert abs(r.tracking_errors[-1]).max() < 1e-3
    b = simulate_batch(
        d.topology, d, trigger=StaticTrigger(1e-3), steps=50, initial_state=x0(6), scenarios=2
    )
    assert b is not None


@pytest.mark.parametrize("name", ["BD-lag", "PF-lag"])
def test_simulate_general_model_dispatches(designs, name):
    d = designs[name]
    r = simulate(d.topology, d, trigger=StaticTrigger(1e-3), steps=300, initial_state=x0(6, 3))
    assert r.tracking_errors.shape == (301, 6, 3)
    assert abs(r.tracking_errors[-1]).max() < 0.05 * abs(r.tracking_errors[0]).max()
    with pytest.raises(NotSupportedError, match="hold"):
        simulate(
            d.topology, d, trigger=StaticTrigger(1e-3), steps=5, initial_state=x0(6, 3), hold="zoh"
        )


@pytest.mark.parametrize("name", ["PF-paper", "BD-lag", "PF-lag"])
def test_unsupported_analyses_say_why(designs, name):
    d = designs[name]
    what = "directed topology" if d.topology.directed else "vehicle model"
    # issue 20.2: design_triggering runs on every model and topology (a directed H: the
    # graph-weighted S-procedure), attack_tolerance on every model and topology (n-state
    # blocks; confirmed in tests/tolerance/test_models.py): no refusal left for either
    assert design_triggering(d, sigma=0.0).sound
    from platoon_design import _support

    topo = "acyclic directed" if d.topology.directed else "undirected"
    assert _support.cell("attack_tolerance", topo, d.model.kind, "full").status == "supported"
    with pytest.raises(
        NotSupportedError, match=f"mitigate is not supported yet for .*{what}.*rank_topologies"
    ):
        mitigate(d, BandwidthLimits(2), attack=GainAttack(attacked_kv=d.kv * 1.5))
    # simulate_batch runs every model since 5541191 (issue 20.2): no refusal left here
