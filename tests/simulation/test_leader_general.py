"""simulate_general with a leader manoeuvre, time headway and feed-forward: against the
double-integrator engine (same semantics, other code) and, for the actuator-lag model, against
the dense recursion of the string's error system (:mod:`platoon_design.safety._loop`)."""

import numpy as np
import pytest

from platoon_design import PlatoonModel, Topology, design_gains
from platoon_design.safety._loop import build_error_system
from platoon_design.simulation import LeaderProfile, PeriodicTrigger, StaticTrigger, simulate
from platoon_design.simulation.general import simulate_general


@pytest.mark.parametrize("ff", ["none", "predecessor", "leader"])
def test_general_code_equals_the_engine_on_the_paper_model(ff):
    n, h = 6, 0.5
    topo = Topology.bidirectional(n)
    gd = design_gains(topo, PlatoonModel(0.2))
    x0 = np.zeros((n + 1, 2))
    x0[:, 1] = 15.0
    x0[:, 0] = -(20.0 + h * 15.0) * np.arange(n + 1)
    x0[1:] += 0.3 * np.random.default_rng(1).standard_normal((n, 2))
    kw = dict(
        trigger=StaticTrigger(1e-3), steps=200, initial_state=x0,
        leader=LeaderProfile.sinusoid(0.5, 5.0), headway=h, feedforward=ff,
    )  # fmt: skip
    a = simulate(topo, gd.K, **kw)
    b = simulate_general(topo, gd, **kw)
    np.testing.assert_array_equal(a.triggers, b.triggers)
    np.testing.assert_allclose(a.states, b.states, rtol=0, atol=1e-11 * np.abs(a.states).max())


@pytest.mark.parametrize("h", [0.0, 0.2])
@pytest.mark.parametrize("ff", ["none", "predecessor", "leader"])
def test_actuator_lag_matches_the_error_system(h, ff):
    n, steps = 6, 300
    model = PlatoonModel.actuator_lag(0.1, tau=0.5)
    topo = Topology.predecessor_following(n)
    gd = design_gains(topo, model)
    x0 = np.zeros((n + 1, 3))
    x0[:, 1] = 15.0
    x0[:, 0] = -(20.0 + h * 15.0) * np.arange(n + 1)
    res = simulate(
        topo, gd, trigger=PeriodicTrigger(), steps=steps, initial_state=x0,
        leader=LeaderProfile.braking(), headway=h, feedforward=ff,
    )  # fmt: skip
    es = build_error_system(topo.H, model.A, model.B, gd.K, 0.1, headway=h, feedforward=ff)
    w = np.zeros(steps)
    w[10:30] = -1.0  # 1 m/s² from 1 s to 3 s at T = 0.1
    X = np.zeros(es.n_states)
    E = np.empty((steps + 1, n))
    for t in range(steps + 1):
        E[t] = es.C @ X
        if t < steps:
            X = es.A @ X + es.B[:, 0] * w[t]
    np.testing.assert_allclose(res.policy_spacing_errors, E, rtol=0, atol=1e-10)
    # the leader follows its command through the lag: v_0 loses 2 m/s in the end
    assert res.states[-1, 0, 1] == pytest.approx(13.0, abs=1e-6)
    if ff == "none":
        assert np.abs(E).max() > 0.05  # the manoeuvre does disturb the string
