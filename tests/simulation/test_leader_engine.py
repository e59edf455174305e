"""simulate with a leader manoeuvre, time headway and feed-forward, against the per-vehicle
Python loop of :mod:`platoon_design.simulation.reference` (absolute coordinates)."""

import json

import numpy as np
import pytest

from platoon_design import Topology
from platoon_design.errors import NotSupportedError
from platoon_design.simulation import (
    DynamicTrigger,
    PeriodicTrigger,
    SimulationResult,
    StaticTrigger,
    simulate,
)
from platoon_design.simulation.leader import LeaderProfile
from platoon_design.simulation.reference import simulate_reference

K = np.array([[0.4, 1.1]])
T = 0.2


def _x0(n, v0=15.0, spacing=20.0, headway=0.0, jitter=0.0, seed=0):
    rng = np.random.default_rng(seed)
    x0 = np.zeros((n + 1, 2))
    x0[:, 1] = v0
    x0[:, 0] = -(spacing + headway * v0) * np.arange(n + 1)
    x0[1:] += jitter * rng.standard_normal((n, 2))
    return x0


CASES = [
    # topology, trigger, hold, leader, headway, feedforward
    ("pf", PeriodicTrigger(), "predictor", LeaderProfile.braking(), 0.0, "none"),
    ("pf", StaticTrigger(1e-3), "predictor", LeaderProfile.braking(2.0, 1.3, 0.5), 0.5, "predecessor"),
    ("bd", StaticTrigger(1e-3), "zoh", LeaderProfile.sinusoid(0.5, 6.0), 0.3, "leader"),
    ("bd", DynamicTrigger(1e-3, rho=0.5, vartheta=0.2, theta=1.0, mu0=0.1), "predictor",
     LeaderProfile.trace([0.3, -0.5, 1.0, -1.0, 0.0, 0.2], 0.4), 0.8, "predecessor"),
    ("pf", StaticTrigger(1e-3), "zoh", None, 0.6, "none"),
    ("bd", PeriodicTrigger(), "predictor", None, 0.0, "leader"),
]  # fmt: skip


HELD = [
    ("bd", StaticTrigger(1e-3), "predictor", LeaderProfile.braking(), 0.5, "none", "held"),
    ("pf", StaticTrigger(1e-3), "zoh", LeaderProfile.sinusoid(0.5, 6.0), 0.0, "none", "held"),
]


@pytest.mark.parametrize(
    ("name", "trigger", "hold", "leader", "h", "ff", "control"),
    [(*case, "every_step") for case in CASES] + HELD,
)
def test_matches_the_per_vehicle_loop(name, trigger, hold, leader, h, ff, control):
    n, steps = 5, 120
    topo = Topology.predecessor_following(n) if name == "pf" else Topology.bidirectional(n)
    x0 = _x0(n, headway=h, jitter=0.5)
    res = simulate(
        topo, K, trigger=trigger, steps=steps, initial_state=x0, hold=hold, leader=leader,
        headway=h, feedforward=ff, control=control,
    )  # fmt: skip
    acc = None if leader is None else leader.acceleration(steps, T)
    ref = simulate_reference(
        topo, K, x0, trigger=trigger, steps=steps, T=T, hold=hold, leader_acc=acc,
        headway=h, feedforward=ff, control=control,
    )  # fmt: skip
    np.testing.assert_array_equal(res.triggers, ref["triggers"])
    scale = np.abs(ref["states"]).max()
    np.testing.assert_allclose(res.states, ref["states"], rtol=0, atol=1e-11 * scale)
    # the gaps are read from the absolute positions
    p = ref["states"][:, :, 0]
    np.testing.assert_allclose(res.gaps, p[:, :-1] - p[:, 1:], atol=1e-11 * scale)
    v = ref["states"][:, 1:, 1]
    np.testing.assert_allclose(
        res.policy_spacing_errors, p[:, :-1] - p[:, 1:] - 20.0 - h * v, atol=1e-11 * scale
    )


def test_leader_follows_the_profile():
    leader = LeaderProfile.braking(decel=1.0, duration=2.0, start=1.0)
    res = simulate(
        Topology.predecessor_following(3), K, trigger=PeriodicTrigger(), steps=50,
        initial_state=_x0(3, v0=10.0), leader=leader,
    )  # fmt: skip
    v = res.states[:, 0, 1]
    t = res.times
    # closed form: 10 m/s, minus 1 m/s² on [1, 3) s
    np.testing.assert_allclose(v, 10.0 - np.clip(t - 1.0, 0.0, 2.0), atol=1e-12)
    # Euler positions p⁺ = p + T v
    np.testing.assert_allclose(np.diff(res.states[:, 0, 0]), T * v[:-1], atol=1e-12)


def test_cacc_feedforward_from_equilibrium_keeps_every_gap():
    # from the equilibrium, u_i = K q̂_i + u_{i−1} copies the leader's acceleration exactly:
    # with constant distance every gap stays d, whatever the manoeuvre (closed form)
    n = 8
    res = simulate(
        Topology.predecessor_following(n), K, trigger=PeriodicTrigger(), steps=200,
        initial_state=_x0(n), leader=LeaderProfile.sinusoid(1.0, 5.0), feedforward="predecessor",
    )  # fmt: skip
    np.testing.assert_allclose(res.gaps, 20.0, atol=1e-9)
    # without feed-forward the gaps do move
    res0 = simulate(
        Topology.predecessor_following(n), K, trigger=PeriodicTrigger(), steps=200,
        initial_state=_x0(n), leader=LeaderProfile.sinusoid(1.0, 5.0),
    )  # fmt: skip
    assert np.abs(res0.gaps - 20.0).max() > 0.1


def test_headway_equilibrium_is_kept():
    # at p_i = p_0 − i(d + h v_0), v_i = v_0 the CTH spacing errors are 0 and stay 0
    n, h = 6, 0.7
    res = simulate(
        Topology.bidirectional(n), K, trigger=StaticTrigger(1e-3), steps=100,
        initial_state=_x0(n, v0=12.0, headway=h), headway=h,
    )  # fmt: skip
    np.testing.assert_allclose(res.policy_spacing_errors, 0.0, atol=1e-9)
    np.testing.assert_allclose(res.gaps, 20.0 + h * 12.0, atol=1e-9)


def test_json_round_trip_keeps_the_new_fields_and_the_old_format():
    n = 3
    res = simulate(
        Topology.predecessor_following(n), K, trigger=StaticTrigger(1e-3), steps=30,
        leader=LeaderProfile.braking(), headway=0.5, feedforward="leader",
    )  # fmt: skip
    back = SimulationResult.from_dict(json.loads(json.dumps(res.to_dict())))
    assert back == res
    assert back.leader == LeaderProfile.braking() and back.headway == 0.5
    assert back.feedforward == "leader"
    plain = simulate(Topology.predecessor_following(n), K, trigger=StaticTrigger(1e-3), steps=30)
    d = plain.to_dict()
    assert not {"leader", "headway", "feedforward"} & set(d)
    assert SimulationResult.from_dict(d) == plain


@pytest.mark.parametrize(
    ("kwargs", "error", "name"),
    [
        ({"headway": -0.1}, ValueError, "headway"),
        ({"headway": float("nan")}, ValueError, "headway"),
        ({"feedforward": "ahead"}, ValueError, "feedforward"),
        ({"leader": "braking"}, TypeError, "leader"),
        ({"feedforward": "leader", "control": "held"}, NotSupportedError, "control"),
    ],
)
def test_bad_input_names_the_argument(kwargs, error, name):
    with pytest.raises(error, match=name):
        simulate(
            Topology.predecessor_following(3), K, trigger=StaticTrigger(1e-3), steps=5, **kwargs
        )
