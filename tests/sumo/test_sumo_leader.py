"""SUMO with a leader manoeuvre, time headway and feed-forward, and the braking test in SUMO.

References independent of SUMO: the numpy plants of :func:`run_reference` (the exact ZOH
recurrence; the toolbox's model (1), which must equal :func:`simulate`), driven by the same
controller; gaps and compressions are recomputed here from their states.
"""

from __future__ import annotations

import types

import libsumo  # noqa: F401  (the sumo extra is part of the test extra: a missing SUMO fails loudly)
import numpy as np
import pytest

from platoon_design import PlatoonModel, Topology, design_gains
from platoon_design.errors import NotSupportedError
from platoon_design.safety import braking_test, string_stability
from platoon_design.simulation import LeaderProfile, PeriodicTrigger, StaticTrigger, simulate
from platoon_design.sumo import run_reference, simulate_sumo

CTH_K = np.array([[0.5, 3.0]])


def _equilibrium(n, h, v=20.0):
    x0 = np.zeros((n + 1, 2))
    x0[:, 1] = v
    x0[:, 0] = -(20.0 + h * v) * np.arange(n + 1)
    return x0


@pytest.mark.parametrize(("h", "ff"), [(0.5, "predecessor"), (0.0, "leader"), (0.5, "none")])
def test_sumo_follows_the_zoh_reference_with_a_manoeuvre(h, ff):
    n = 6
    topo = Topology.predecessor_following(n)
    x0 = _equilibrium(n, h)
    # off the equilibrium: from it the feed-forward copies the leader exactly, the errors are
    # rounding noise and the broadcast decisions would compare noise
    x0[1:, 0] += np.linspace(1.0, -1.0, n)
    kw = dict(
        topology=topo, trigger=StaticTrigger(1e-4), steps=200, initial_state=x0,
        leader=LeaderProfile.braking(decel=2.0, duration=1.5), headway=h, feedforward=ff,
    )  # fmt: skip
    sumo = simulate_sumo(CTH_K, **kw)
    zoh = run_reference(CTH_K, plant="zoh", **kw)
    np.testing.assert_array_equal(sumo.triggers, zoh.triggers)
    np.testing.assert_allclose(sumo.states, zoh.states, rtol=0, atol=1e-8)
    # the leader was commanded its braking: −3 m/s in the end (ballistic, no lag)
    assert sumo.states[-1, 0, 1] == pytest.approx(17.0, abs=1e-9)
    assert sumo.leader == LeaderProfile.braking(decel=2.0, duration=1.5)
    # with the toolbox's model as plant the loop is simulate's
    model = run_reference(CTH_K, plant="model", **kw)
    own = simulate(topo, CTH_K, **{k: v for k, v in kw.items() if k != "topology"})
    # (the plant's absolute states round differently from the engine's error coordinates;
    # a broadcast decision on its threshold can amplify that to ~1e-9 m over 200 steps)
    np.testing.assert_allclose(model.states, own.states, rtol=0, atol=1e-6)


def _compression(states):
    p = states[:, :, 0]
    g = p[:, :-1] - p[:, 1:]
    return (g[0] - g).max()


def test_braking_in_sumo_string_stable_cth_design_at_n40():
    topo = Topology.predecessor_following(40)
    design = types.SimpleNamespace(topology=topo, model=PlatoonModel(0.2), K=CTH_K, headway=0.5)
    assert string_stability(design, certify="none").string_stable
    res = braking_test(design, n=40, engine="sumo")
    ref = run_reference(
        CTH_K, topology=topo, plant="zoh", trigger=PeriodicTrigger(), steps=1500,
        initial_state=_equilibrium(40, 0.5), leader=LeaderProfile.braking(), headway=0.5,
    )  # fmt: skip
    assert res.engine == "sumo"
    assert res.max_compression == pytest.approx(_compression(ref.states), abs=1e-8)
    assert res.max_compression <= 2.0


def test_braking_in_sumo_default_bd_design_at_n40():
    topo = Topology.bidirectional(40)
    gd = design_gains(topo, PlatoonModel(0.2))
    res = braking_test(gd, n=40, engine="sumo", horizon=600.0)
    ref = run_reference(
        gd, plant="zoh", trigger=PeriodicTrigger(), steps=3000,
        initial_state=_equilibrium(40, 0.0), leader=LeaderProfile.braking(),
    )  # fmt: skip
    assert res.max_compression == pytest.approx(_compression(ref.states), abs=1e-8)
    assert res.max_compression > 19.0  # the 19.8 m: the gap nearly closes


@pytest.mark.parametrize(("ff", "d", "filtered"), [("predecessor", 2, False), ("leader", 1, True)])
def test_sumo_with_a_delay_and_the_filter(ff, d, filtered):
    n = 5
    topo = Topology.predecessor_leader_following(n)
    x0 = _equilibrium(n, 0.5)
    x0[1:, 0] += np.linspace(1.0, -1.0, n)
    kw = dict(
        topology=topo, trigger=PeriodicTrigger(), steps=200, initial_state=x0,
        leader=LeaderProfile.braking(), headway=0.5, feedforward=ff, delay_steps=d,
        filtered=filtered,
    )  # fmt: skip
    K = np.array([[0.3, 1.0]])
    sumo = simulate_sumo(K, **kw)
    zoh = run_reference(K, plant="zoh", **kw)
    np.testing.assert_allclose(sumo.states, zoh.states, rtol=0, atol=1e-8)
    assert sumo.delay_steps == d and sumo.filtered == filtered
    # the toolbox's model as plant: the loop is simulate's (periodic rule: no decisions)
    model = run_reference(K, plant="model", **kw)
    own = simulate(topo, K, **{k: v for k, v in kw.items() if k != "topology"})
    np.testing.assert_allclose(model.states, own.states, rtol=0, atol=1e-9)
    # and the delay matters
    nodelay = run_reference(K, plant="zoh", **{**kw, "delay_steps": 0})
    assert np.abs(nodelay.states - zoh.states).max() > 1e-3
    with pytest.raises(NotSupportedError, match="hold"):
        simulate_sumo(K, hold="zoh", **kw)


@pytest.fixture(scope="module")
def cacc_design():
    # issue 21.3's synthesis: PF, time headway 0.5 s, predecessor feed-forward delayed 0.2 s
    from platoon_design.safety import design_string_stable

    return design_string_stable(
        Topology.predecessor_following(10), PlatoonModel(0.2), headway=0.5,
        feedforward="predecessor", delay_steps=1,
    )  # fmt: skip


@pytest.mark.parametrize("engine", ["simulate", "sumo"])
def test_designed_cacc_compresses_less_than_2m_at_n40(cacc_design, engine):
    assert string_stability(
        cacc_design, certify="none"
    ).string_stable  # PF: the same links at any N
    res = braking_test(cacc_design, n=40, engine=engine)
    assert res.delay_steps == 1 and res.feedforward == "predecessor" and res.headway == 0.5
    assert res.max_compression <= 2.0
    assert res.min_gap >= 20.0 + 0.5 * 20.0 - 2.0
