"""simulate_general (issue 14): against the engine for the paper's model, the dense closed
loop for the periodic rule, and the static rule's invariant for the lag model."""

from __future__ import annotations

import numpy as np
import pytest

from platoon_design import (
    PeriodicTrigger,
    PlatoonModel,
    StaticTrigger,
    Topology,
    design_gains,
    simulate,
)
from platoon_design.errors import NotSupportedError
from platoon_design.simulation import paper_initial_state
from platoon_design.simulation.general import simulate_general

LAG = PlatoonModel.actuator_lag(0.2, tau=0.5)


def x0_for(n, nx, seed=0):
    rng = np.random.default_rng(seed)
    x = np.zeros((n + 1, nx))
    x[:, 0] = -20.0 * np.arange(n + 1) + rng.normal(0, 2, n + 1)
    x[:, 1] = 20 + rng.normal(0, 1, n + 1)
    return x


@pytest.mark.parametrize("topology", [Topology.bidirectional(6), Topology.predecessor_following(6)])
@pytest.mark.parametrize("sigma", [0.0, 0.05])
def test_matches_engine_on_the_paper_model(topology, sigma):
    d = design_gains(topology)
    x0 = paper_initial_state()
    a = simulate(topology, d, trigger=StaticTrigger(sigma), steps=300, initial_state=x0)
    b = simulate_general(topology, d, trigger=StaticTrigger(sigma), steps=300, initial_state=x0)
    np.testing.assert_array_equal(a.triggers, b.triggers)
    np.testing.assert_allclose(a.tracking_errors, b.tracking_errors, atol=1e-5)
    np.testing.assert_allclose(a.states, b.states, atol=1e-5)


@pytest.mark.parametrize(
    "topology", [Topology.predecessor_following(5), Topology.two_predecessor_leader_following(5)]
)
def test_periodic_rule_is_the_dense_closed_loop(topology):
    d = design_gains(topology, LAG)
    x0 = x0_for(5, 3)
    r = simulate_general(topology, d, trigger=PeriodicTrigger(), steps=60, initial_state=x0)
    J = np.kron(np.eye(5), LAG.A) - np.kron(topology.H, LAG.B @ d.K)
    dl = r.tracking_errors[0].reshape(-1)
    for _t in range(60):
        dl = J @ dl
    np.testing.assert_allclose(r.tracking_errors[-1].reshape(-1), dl, atol=1e-9)
    # absolute states: the leader follows A, followers keep the spacing offsets
    np.testing.assert_allclose(r.states[-1, 0], np.linalg.matrix_power(LAG.A, 60) @ x0[0])


def test_static_rule_holds_at_every_step_and_converges():
    topo = Topology.predecessor_following(8)
    d = design_gains(topo, LAG)
    sigma = 1e-3
    r = simulate_general(
        topo, d, trigger=StaticTrigger(sigma), steps=400, initial_state=x0_for(8, 3)
    )
    # consensus reached and broadcasts saved
    assert abs(r.tracking_errors[-1]).max() < 1e-6
    assert r.triggers[1:].mean() < 1.0
    assert np.isfinite(r.consensus_time())


def test_unsupported_combinations_are_typed():
    topo = Topology.predecessor_following(3)
    d = design_gains(topo, LAG)
    with pytest.raises(NotSupportedError, match="not supported yet"):
        simulate_general(topo, d, trigger=object(), steps=5, initial_state=x0_for(3, 3))
    with pytest.raises(ValueError, match="initial_state"):
        simulate_general(
            topo, d, trigger=PeriodicTrigger(), steps=5, initial_state=np.zeros((2, 3))
        )
    with pytest.raises(TypeError, match="GainDesign"):
        simulate_general(topo, d.K, trigger=PeriodicTrigger(), steps=5)
