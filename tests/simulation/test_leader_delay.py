"""simulate with a communication delay and Ploeg's CACC input filter: against the dense
recursion of the string's error system (:mod:`platoon_design.safety._loop`), written out here."""

import json

import numpy as np
import pytest

from platoon_design import PlatoonModel, Topology
from platoon_design.safety._loop import build_error_system
from platoon_design.simulation import LeaderProfile, PeriodicTrigger, SimulationResult, simulate


def _error_system_run(topo, model, K, w, **options):
    es = build_error_system(topo.H, model.A, model.B, K, model.sampling_time, **options)
    X = np.zeros(es.n_states)
    E = np.empty((w.size + 1, topo.n))
    for t in range(w.size + 1):
        E[t] = es.C @ X
        if t < w.size:
            X = es.A @ X + es.B[:, 0] * w[t]
    return E


def _equilibrium(n, nx, h, v=15.0):
    x0 = np.zeros((n + 1, nx))
    x0[:, 1] = v
    x0[:, 0] = -(20.0 + h * v) * np.arange(n + 1)
    return x0


CASES = [
    # model, family, K, h, ff, delay, filtered
    ("euler", "predecessor_following", [0.3, 1.0], 0.5, "predecessor", 2, False),
    ("euler", "predecessor_following", [0.3, 1.0], 0.5, "predecessor", 0, True),
    ("euler", "predecessor_leader_following", [0.3, 1.0], 0.5, "leader", 3, True),
    ("euler", "predecessor_leader_following", [0.3, 1.0], 0.5, "none", 1, False),
    ("lag", "predecessor_leader_following", [0.5, 1.0, 0.1], 0.5, "predecessor", 1, True),
    ("lag", "predecessor_following", [0.5, 1.0, 0.1], 0.5, "leader", 2, False),
]


@pytest.mark.parametrize(("kind", "family", "K", "h", "ff", "d", "filtered"), CASES)
def test_delay_and_filter_match_the_error_system(kind, family, K, h, ff, d, filtered):
    model = PlatoonModel(0.2) if kind == "euler" else PlatoonModel.actuator_lag(0.1, tau=0.5)
    T = model.sampling_time
    topo = getattr(Topology, family)(5)
    steps = round(30.0 / T)
    leader = LeaderProfile.braking()
    res = simulate(
        topo, np.array([K]), model=model, trigger=PeriodicTrigger(), steps=steps,
        initial_state=_equilibrium(5, model.n_states, h), leader=leader, headway=h,
        feedforward=ff, delay_steps=d, filtered=filtered,
    )  # fmt: skip
    w = np.zeros(steps)
    w[round(1.0 / T) : round(3.0 / T)] = -1.0  # 1 m/s² from 1 s to 3 s
    E = _error_system_run(
        topo, model, np.array([K]), w, headway=h, feedforward=ff, delay_steps=d,
        filtered=filtered,
    )  # fmt: skip
    assert np.abs(E).max() > 1e-3  # the manoeuvre does disturb the string
    np.testing.assert_allclose(res.policy_spacing_errors, E, rtol=0, atol=1e-10)
    assert res.delay_steps == d and res.filtered == filtered
    back = SimulationResult.from_dict(json.loads(json.dumps(res.to_dict())))
    assert back == res and back.delay_steps == d and back.filtered == filtered


def test_delay_changes_the_run():
    # the delayed feed-forward is not the instantaneous one (the comparison can fail)
    kw = dict(
        model=PlatoonModel(0.2), trigger=PeriodicTrigger(), steps=100,
        initial_state=_equilibrium(4, 2, 0.5), leader=LeaderProfile.braking(), headway=0.5,
        feedforward="predecessor",
    )  # fmt: skip
    topo = Topology.predecessor_following(4)
    a = simulate(topo, [0.3, 1.0], **kw)
    b = simulate(topo, [0.3, 1.0], delay_steps=2, **kw)
    assert np.abs(a.policy_spacing_errors - b.policy_spacing_errors).max() > 1e-3


@pytest.mark.parametrize(
    ("kwargs", "error", "name"),
    [
        ({"delay_steps": -1}, ValueError, "delay_steps"),
        ({"delay_steps": 1.5}, TypeError, "delay_steps"),
        ({"filtered": "yes", "headway": 0.5}, TypeError, "filtered"),
        ({"filtered": True}, ValueError, "headway"),
    ],
)
def test_bad_input_names_the_argument(kwargs, error, name):
    with pytest.raises(error, match=name):
        simulate(
            Topology.predecessor_following(3), [0.3, 1.0], trigger=PeriodicTrigger(), steps=5,
            **kwargs,
        )  # fmt: skip
