"""SUMO with per-vehicle parameters (issue 21.5): each vehicle its own vType (lag, length,
accel, decel), read back from SUMO; a heterogeneous CACC of the lag model in SUMO equals
:func:`simulate` with the model SUMO's vehicles obey, written here from SUMO's stated engine
recurrence (``a⁺ = α u + (1 − α) a``, ballistic ``v``, ``p``; ``α = T/(τ + T)``)."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import libsumo  # noqa: F401  (the sumo extra is part of the test extra: a missing SUMO fails loudly)
import numpy as np
import pytest

from platoon_design import PlatoonModel, Topology
from platoon_design.errors import NotSupportedError
from platoon_design.simulation import Fleet, LeaderProfile, PeriodicTrigger, simulate
from platoon_design.sumo import SumoError, SumoResult, engine_model, simulate_sumo

T, N, H = 0.1, 6, 0.6
TAUS = np.random.default_rng(3).uniform(0.1, 0.6, N + 1)
LENGTHS = np.linspace(4.0, 16.0, N + 1)  # cars to trucks
K3 = np.array([13.45, 1.788, 0.8489])  # a PF CACC gain of the lag model


def sumo_vehicle(tau):
    """SUMO's CC vehicle as ``(A, B)`` in ``[p, v, a]`` (the recurrence of the docstring)."""
    a = T / (tau + T)
    A = np.array([[1.0, T, T * T * (1 - a) / 2], [0.0, 1.0, T * (1 - a)], [0.0, 0.0, 1 - a]])
    return A, np.array([[T * T * a / 2], [T * a], [a]])


def x0_of(n=N, h=H):
    x0 = np.zeros((n + 1, 2))
    x0[:, 1] = 20.0
    x0[:, 0] = -(20.0 + h * 20.0) * np.arange(n + 1)
    x0[1:, 0] += np.random.default_rng(1).uniform(-0.5, 0.5, n)
    return x0


KW = dict(
    topology=Topology.predecessor_following(N), trigger=PeriodicTrigger(), steps=300,
    leader=LeaderProfile.braking(decel=2.0, duration=2.0), headway=H,
    feedforward="predecessor_acceleration", delay_steps=1,
)  # fmt: skip


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("fleet")
    fleet = Fleet.actuator_lag(T, tau=TAUS, length=LENGTHS, max_accel=20.0)
    res = simulate_sumo(K3, vehicles=fleet, initial_state=x0_of(), output_dir=folder, **KW)
    return fleet, res, folder


def test_each_vehicle_gets_its_own_vtype(run):
    _, res, folder = run
    root = ET.parse(folder / "platoon.rou.xml").getroot()
    types = {t.get("id"): t for t in root.iter("vType")}
    for i, v in enumerate(root.iter("vehicle")):
        t = types[v.get("type")]
        assert float(t.get("tauEngine")) == TAUS[i] and float(t.get("length")) == LENGTHS[i]
        assert float(t.get("accel")) == 20.0
    assert len(types) == N + 1
    # the result's fleet holds what was run (the scalar max_decel: none, the fleet's accel)
    np.testing.assert_array_equal(res.vehicles.length, LENGTHS)
    np.testing.assert_array_equal(res.vehicles.max_accel, np.full(N + 1, 20.0))
    assert res.vehicles.max_decel is None and res.model_lag == TAUS.max()
    # bumper gaps: the rear of the vehicle ahead, with its own length
    p = res.states[:, :, 0]
    np.testing.assert_allclose(res.gaps, p[:, :-1] - p[:, 1:] - LENGTHS[:-1], atol=1e-12)


def test_heterogeneous_cacc_in_sumo_equals_simulate_with_sumo_vehicles(run):
    fleet, res, _ = run
    models = tuple(PlatoonModel.from_matrices(*sumo_vehicle(t), T) for t in TAUS)
    x0 = np.column_stack([x0_of(), np.zeros(N + 1)])  # SUMO inserts the vehicles at a = 0
    tb = simulate(KW["topology"], K3, vehicles=Fleet(models), initial_state=x0,
                  **{k: v for k, v in KW.items() if k != "topology"})  # fmt: skip
    assert res.states.shape == tb.states.shape == (301, N + 1, 3)
    np.testing.assert_allclose(res.states, tb.states, rtol=0, atol=1e-6)
    assert np.abs(res.commanded).max() < 20.0  # the accel limit does not bind here
    # the engine is SUMO's: the same vehicles with the exact ZOH lag (the design's model)
    # differ, and so do the vehicles with one shared lag
    exact = simulate(KW["topology"], K3, vehicles=fleet, initial_state=x0,
                     **{k: v for k, v in KW.items() if k != "topology"})  # fmt: skip
    assert np.abs(exact.states - res.states).max() > 1e-3
    one = Fleet(tuple(PlatoonModel.from_matrices(*sumo_vehicle(TAUS.mean()), T) for _ in TAUS))
    same = simulate(KW["topology"], K3, vehicles=one, initial_state=x0,
                    **{k: v for k, v in KW.items() if k != "topology"})  # fmt: skip
    assert np.abs(same.states - res.states).max() > 1e-3
    np.testing.assert_allclose(engine_model(T, TAUS[2]).A, sumo_vehicle(TAUS[2])[0], atol=1e-15)
    back = SumoResult.from_dict(json.loads(json.dumps(res.to_dict())))
    assert back == res and back.vehicles == res.vehicles


def test_per_vehicle_limits_bind_per_vehicle():
    """A double-integrator CTH design in SUMO, every vehicle its own lag and decel limit: the
    vehicle with the weak brakes is held at its own limit, the others brake harder."""
    n = 4
    decel = np.array([9.0, 9.0, 1.5, 9.0, 9.0])
    fleet = Fleet.actuator_lag(0.2, tau=[0.2, 0.3, 0.1, 0.4, 0.2], max_decel=decel)
    res = simulate_sumo(
        np.array([[0.5, 3.0]]), topology=Topology.predecessor_following(n),
        trigger=PeriodicTrigger(), steps=150, initial_state=x0_of(n, 0.5), vehicles=fleet,
        leader=LeaderProfile.braking(decel=3.0, duration=1.5), headway=0.5,
        feedforward="predecessor",
    )  # fmt: skip
    low = res.accelerations.min(axis=0)  # followers 1..n
    assert low[1] == pytest.approx(-1.5, abs=1e-9)
    assert low[[0, 2, 3]].max() < -1.6
    assert res.num_speed_clamped == 0


def test_refusals_are_typed(monkeypatch):
    fleet = Fleet.actuator_lag(T, tau=TAUS)
    x0 = x0_of()
    with pytest.raises(ValueError, match="model_lag with vehicles"):
        simulate_sumo(K3, vehicles=fleet, initial_state=x0, model_lag=0.3, **KW)
    with pytest.raises(ValueError, match="vehicles has 6 followers"):
        simulate_sumo(K3, vehicles=fleet, **{**KW, "topology": Topology.predecessor_following(5)})
    custom = Fleet((*fleet.models[:-1], PlatoonModel.from_matrices(*sumo_vehicle(0.3), T)))
    with pytest.raises(NotSupportedError, match=r"vehicles.models\[6\]"):
        simulate_sumo(K3, vehicles=custom, initial_state=x0, **KW)

    # SUMO's vehicle types are read back at the start: a type that is not what was asked for
    # stops the run
    from platoon_design.sumo import _vtypes

    real = _vtypes.vtypes_xml

    def wrong(n1, **kw):
        kw["vehicle_length"] = np.asarray(kw["vehicle_length"]) + 1.0
        return real(n1, **kw)

    monkeypatch.setattr("platoon_design.sumo.scenario.vtypes_xml", wrong)
    with pytest.raises(SumoError, match="length"):
        simulate_sumo(K3, vehicles=fleet, initial_state=x0, **{**KW, "steps": 5})
