"""SUMO bridge: fidelity (a) against the exact ZOH double integrator, fidelity (b) against
SUMO's stated engine model and against linear stability analysis, errors, files, JSON.

References are independent of SUMO: a numpy plant (the ZOH recurrence, the toolbox's model
(1)) driven by the same controller, :func:`simulate` itself, and eigenvalues of the lagged
closed loop. Every test starts and closes its own headless libsumo simulation.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import xml.etree.ElementTree as ET

import libsumo  # the sumo extra is part of the test extra: a missing SUMO fails loudly
import numpy as np
import pytest

from platoon_design import AttackSequence, GainAttack, PlatoonModel, Topology, design_gains
from platoon_design.errors import NotSupportedError
from platoon_design.simulation import (
    DynamicTrigger,
    PeriodicTrigger,
    StaticTrigger,
    TopologySwitch,
    paper_initial_state,
    simulate,
)
from platoon_design.sumo import (
    SumoBusyError,
    SumoError,
    SumoResult,
    run_reference,
    simulate_sumo,
)

STEPS = 500
BD = Topology.bidirectional(6)
# the appendix's switched topology (leader → 1, 2, 3; 1–4, 2–5, 3–6)
SWITCHED = Topology.from_edges(6, [(0, 1), (0, 2), (0, 3), (1, 4), (2, 5), (3, 6)])


@pytest.fixture(scope="module")
def gains():
    return design_gains(BD, xi=math.sqrt(0.98))


# Thresholds at which the toolbox's own run is reproducible (see test_scenarios_are_well_posed):
# event-triggered runs can amplify a 1e-12 m perturbation to 1e-4 m in 500 steps (e.g. the
# paper's dynamic parameters with σ = 1e-3), and there no two simulators can agree to 1e-6.
TRIGGERS = {
    "periodic": PeriodicTrigger(),
    "static": StaticTrigger(1e-7),
    "dynamic": DynamicTrigger(1e-8, rho=0.1, vartheta=0.6, theta=90.0, mu0=20.0),
}


def scenario():
    """Two attack bursts (k_v = 3.25 on every follower) and a switch at 43 s."""
    attack = (AttackSequence(((100, 112), (300, 306)), STEPS), GainAttack(attacked_kv=3.25))
    return {"attack": attack, "switch": TopologySwitch(215, SWITCHED), "steps": STEPS}


@pytest.mark.parametrize("name", list(TRIGGERS))
def test_scenarios_are_well_posed(gains, name):
    """The comparison below is meaningful: perturbing the toolbox's own run by 1e-12 m moves
    it by < 1e-7 m over the horizon, and the triggered rules do skip broadcasts."""
    kw = {"trigger": TRIGGERS[name], **scenario()}
    x0 = np.array([[100.0, 12], [65, 10], [40, 8], [11, 6], [0, 4], [-20, 2], [-25, 0]])
    a = simulate(BD, gains, initial_state=x0, **kw)
    x0[1, 0] += 1e-12
    b = simulate(BD, gains, initial_state=x0, **kw)
    assert np.abs(a.states - b.states).max() < 1e-7
    if name != "periodic":
        assert a.counts.sum() < 6 * (STEPS - 1) - 30


@pytest.mark.parametrize("name", list(TRIGGERS))
def test_controller_loop_reproduces_simulate(gains, name):
    """The loop around the toolbox's step function, with the toolbox's own model (1) as plant,
    is :func:`simulate` (same broadcasts, states to rounding)."""
    kw = {"trigger": TRIGGERS[name], **scenario()}
    ref = run_reference(gains, plant="model", **kw)
    tb = simulate(BD, gains, **kw)
    assert np.array_equal(ref.triggers, tb.triggers)
    assert np.array_equal(ref.affected, tb.affected)
    assert np.abs(ref.states - tb.states).max() < 1e-9
    if tb.mu is not None:
        assert np.abs(ref.mu - tb.mu).max() < 1e-9


@pytest.mark.parametrize(("hold", "control"), [("zoh", "every_step"), ("predictor", "held")])
def test_holds_and_controls_reproduce_simulate(gains, hold, control):
    """The hold and the control update are the toolbox's too (Δ* included)."""
    kw = {"trigger": TRIGGERS["static"], **scenario(), "hold": hold, "control": control}
    ref = run_reference(gains, plant="model", **kw)
    tb = simulate(BD, gains, **kw)
    assert np.array_equal(ref.triggers, tb.triggers)
    assert np.array_equal(ref.affected, tb.affected) and ref.delta_star == tb.delta_star
    assert np.abs(ref.states - tb.states).max() < 1e-9
    su = simulate_sumo(gains, **kw)
    zoh = run_reference(gains, plant="zoh", **kw)
    assert np.array_equal(su.triggers, zoh.triggers)
    assert np.abs(su.states - zoh.states).max() < 1e-6


@pytest.mark.parametrize("name", list(TRIGGERS))
def test_fidelity_a_is_the_zoh_double_integrator(gains, name):
    """SUMO (ballistic, speed mode 0, setAcceleration) equals the exact ZOH recurrence driven
    by the same controller: 500 steps, attack bursts and a topology switch."""
    kw = {"trigger": TRIGGERS[name], **scenario()}
    su = simulate_sumo(gains, **kw)
    ref = run_reference(gains, plant="zoh", **kw)
    assert isinstance(su, SumoResult) and su.fidelity == "zoh"
    assert np.array_equal(su.triggers, ref.triggers)
    assert np.abs(su.states[:, :, 0] - ref.states[:, :, 0]).max() < 1e-6
    assert np.abs(su.states[:, :, 1] - ref.states[:, :, 1]).max() < 1e-6
    assert su.counts.sum() > 0 and su.attack_mask.sum() == 18 and su.forced_steps == (0, 215)
    # the stated difference to the toolbox's model (1): T²u/2 in the position, each step
    T = gains.model.sampling_time
    one = su.states[1:, 1:, 0] - (su.states[:-1, 1:, 0] + T * su.states[:-1, 1:, 1])
    assert np.abs(one - 0.5 * T * T * su.commanded).max() < 1e-10
    assert np.abs(su.commanded).max() > 1.0  # the difference is not vacuous


@pytest.fixture(scope="module")
def zoh_gains():
    return design_gains(BD, PlatoonModel.zoh_double_integrator(0.2), xi=math.sqrt(0.98))


@pytest.mark.parametrize("name", ["periodic", "static"])
def test_fidelity_a_equals_simulate_on_the_zoh_model(zoh_gains, name):
    """:func:`simulate` on a gain designed for the ZOH model and SUMO agree to 1e-6 m over
    500 steps, broadcast for broadcast."""
    x0 = paper_initial_state()  # simulate's default for the paper's model only
    tb = simulate(BD, zoh_gains, trigger=TRIGGERS[name], steps=STEPS, initial_state=x0)
    su = simulate_sumo(zoh_gains, trigger=TRIGGERS[name], steps=STEPS)
    assert np.array_equal(su.triggers, tb.triggers)
    assert np.abs(su.states - tb.states).max() < 1e-6
    T = 0.2  # and simulate really integrates B = [T²/2, T]: the position carries T²u/2
    one = tb.states[1:, 1:, 0] - tb.states[:-1, 1:, 0] - T * tb.states[:-1, 1:, 1]
    dv = tb.states[1:, 1:, 1] - tb.states[:-1, 1:, 1]
    assert np.abs(one - 0.5 * T * dv).max() < 1e-9 and np.abs(dv).max() > 0.1
    if name == "static":
        assert su.counts.sum() < 6 * (STEPS - 1) - 30


@pytest.mark.parametrize("name", list(TRIGGERS))
def test_fidelity_a_equals_simulate_on_the_zoh_model_attacked_and_switched(zoh_gains, name):
    """The same with the attack bursts and the switch: :func:`simulate` on the ZOH model (its
    general-model path) and SUMO agree broadcast for broadcast and to 1e-6 m over 500 steps;
    the comparison is well posed on this model too (a 1e-12 m perturbation moves simulate's
    run by < 1e-7 m) and the triggered rules do skip broadcasts."""
    kw = {"trigger": TRIGGERS[name], **scenario()}
    x0 = paper_initial_state()
    tb = simulate(BD, zoh_gains, initial_state=x0, **kw)
    x0[1, 0] += 1e-12
    assert np.abs(simulate(BD, zoh_gains, initial_state=x0, **kw).states - tb.states).max() < 1e-7
    su = simulate_sumo(zoh_gains, **kw)
    assert np.array_equal(su.triggers, tb.triggers)
    assert np.array_equal(su.affected, tb.affected) and tb.attacked.sum() == 18 * 6
    assert su.forced_steps == tb.forced_steps == (0, 215)
    assert np.abs(su.states - tb.states).max() < 1e-6
    if name != "periodic":  # skipped broadcasts at these σ: 25 static, 217 dynamic
        assert tb.counts.sum() < 6 * (STEPS - 1) - 20


def test_fidelity_b_is_the_stated_engine_model(gains):
    """SUMO's CC engine: a = clamp(α min(u, a_max) + (1 − α) a₋), α = T/(τ+T), ballistic; the
    limits bind (checked), and the run matches the numpy recurrence (periodic rule: no
    broadcast decision can amplify rounding here, see test_scenarios_are_well_posed)."""
    kw = {
        "trigger": TRIGGERS["periodic"],
        **scenario(),
        "model_lag": 0.5,
        "max_accel": 1.0,
        "max_decel": 0.4,
    }
    su = simulate_sumo(gains, **kw)
    ref = run_reference(gains, plant="zoh", **kw)
    assert su.fidelity == "lag" and su.model_lag == 0.5
    assert not su.standstill[1:].any()
    assert np.isclose(su.accelerations.max(), 1.0) and np.isclose(su.accelerations.min(), -0.4)
    assert np.array_equal(su.triggers, ref.triggers)
    assert np.abs(su.states - ref.states).max() < 1e-6
    # the lag is really there: the applied acceleration is not the commanded one
    assert np.abs(su.accelerations - su.commanded).max() > 0.5


def _lagged_spectral_radius(K, topology, T, tau):
    """ρ of the periodic loop with the first-order engine, per eigenvalue λ of H."""
    alpha = T / (tau + T)
    kp, kv = K
    rho = 0.0
    for lam in np.linalg.eigvalsh(topology.H):
        a_row = np.array([-alpha * lam * kp, -alpha * lam * kv, 1.0 - alpha])
        M = np.array([[1.0, T, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]])
        M += np.outer([T * T / 2, T, 1.0], a_row)
        rho = max(rho, float(np.abs(np.linalg.eigvals(M)).max()))
    return rho


def test_fidelity_b_large_lag_breaks_a_stable_design():
    """K = [1, 0.5] on BD converges in SUMO without lag and diverges with τ = 1 s, at the
    growth rate the lagged closed loop's spectral radius predicts."""
    K = [1.0, 0.5]
    x0 = np.zeros((7, 2))
    x0[:, 0] = -20.0 * np.arange(7)
    x0[:, 1] = 20.0
    x0[1:, 0] += np.random.default_rng(0).uniform(-1e-3, 1e-3, 6)
    rho0, rho1 = (_lagged_spectral_radius(K, BD, 0.2, tau) for tau in (0.0, 1.0))
    assert rho0 < 1.0 < rho1
    runs = {
        tau: simulate_sumo(
            K, topology=BD, trigger=PeriodicTrigger(), steps=250, model_lag=tau, initial_state=x0
        )
        for tau in (None, 1.0)
    }
    size = {tau: np.abs(r.tracking_errors).max(axis=(1, 2)) for tau, r in runs.items()}
    assert size[None][-1] < size[None][0]
    assert size[1.0][-1] > 100 * size[1.0][0]
    rate = (size[1.0][-1] / size[1.0][-101]) ** (1 / 100)
    assert abs(rate - rho1) < 0.01 * rho1


def test_collisions_are_sumo_reports_of_overlaps(gains):
    """The attacked BD platoon (k_v = 3.25 from t = 0, no switch) oscillates into itself: SUMO
    reports the collision at the step where a gap from SUMO's positions first turns negative."""
    attack = AttackSequence(((0, 200),), 200)
    r = simulate_sumo(
        gains, trigger=PeriodicTrigger(), steps=200, attack=attack, stop_at_collision=True
    )
    overlap = (r.gaps < 0).any(axis=1)
    first = int(np.argmax(overlap))
    assert overlap.any() and not overlap[:first].any()
    assert r.collided and r.collisions[0][0] == first and r.steps == first
    pair = set(r.collisions[0][1:])
    i = int(np.argmax(r.gaps[first] < 0))  # follower i+1 overlaps the vehicle ahead, i
    assert pair == {i, i + 1}
    assert r.num_emergency_braking > 0  # the oscillation brakes harder than 9 m/s²


def test_a_run_stopped_at_a_collision_has_every_record_cut_to_its_steps(gains):
    """Without an attack too, a run stopped at a collision cuts the attack records to the steps
    run, like the triggers (they kept the whole horizon before)."""
    x0 = [[100, 10], [92, 30], [40, 8], [11, 6], [0, 4], [-20, 2], [-25, 0]]
    r = simulate_sumo(
        gains,
        trigger=PeriodicTrigger(),
        steps=150,
        initial_state=x0,
        max_decel=1.0,
        model_lag=0.5,
        stop_at_collision=True,
    )
    assert r.collided and r.steps < 150
    assert r.attack_mask.shape == (r.steps,) and r.attacked.shape == (r.steps, 6)
    assert r.triggers.shape == (r.steps, 6) and r.tracking_errors.shape == (r.steps + 1, 6, 2)


def test_errors_are_typed(gains):
    with pytest.raises(ValueError, match="sampling_time"):
        simulate_sumo(
            [0.1, 1.0],
            topology=BD,
            model=PlatoonModel(0.0005 * 3 + 0.0001),
            trigger=PeriodicTrigger(),
            steps=3,
        )
    x0 = np.array([[100.0, 12.0], [65, 10], [40, 8], [11, 6], [0, 4], [-20, 2], [-25, -1.0]])
    with pytest.raises(ValueError, match="speeds must be >= 0"):
        simulate_sumo(gains, trigger=PeriodicTrigger(), steps=3, initial_state=x0)
    with pytest.raises(ValueError, match="max_accel"):
        simulate_sumo(gains, trigger=PeriodicTrigger(), steps=3, max_accel=2.0)
    with pytest.raises(ValueError, match="model_lag"):
        simulate_sumo(gains, trigger=PeriodicTrigger(), steps=3, model_lag=-1.0)
    with pytest.raises(TypeError, match="topology"):
        simulate_sumo([0.1, 1.0], trigger=PeriodicTrigger(), steps=3)
    with pytest.raises(NotSupportedError, match="double integrators"):
        simulate_sumo(
            [0.1, 1.0, 0.5],
            topology=BD,
            model=PlatoonModel.actuator_lag(0.2, tau=0.5),
            trigger=PeriodicTrigger(),
            steps=3,
        )
    with pytest.raises(ValueError, match="output_dir"):
        simulate_sumo(gains, trigger=PeriodicTrigger(), steps=3, fcd=True)
    # a SUMO failure: the unattacked-switch-free attacked BD platoon diverges off the road
    attack = AttackSequence(((50, 400),), 400)
    with pytest.raises(SumoError, match="no longer in the SUMO simulation") as info:
        simulate_sumo(gains, trigger=PeriodicTrigger(), steps=400, attack=attack)
    assert info.value.cause == "left road"
    assert not libsumo.simulation.isLoaded()  # closed after the failure


def test_sumo_failures_name_their_stage(gains, monkeypatch):
    """netconvert missing → cause "netconvert"; SUMO rejecting its input → cause "start" with
    SUMO's own message; libsumo is closed afterwards either way."""
    from platoon_design.sumo import run as run_mod
    from platoon_design.sumo import scenario as scenario_mod

    with monkeypatch.context() as m:
        m.setattr(scenario_mod, "sumo_home", lambda: "/nonexistent/sumo")
        with pytest.raises(SumoError, match="netconvert") as info:
            simulate_sumo(gains, trigger=PeriodicTrigger(), steps=3)
        assert info.value.cause == "netconvert"
    real = run_mod.write_scenario

    def broken(folder, *args, **kwargs):
        sc = real(folder, *args, **kwargs)
        sc.routes.write_text(sc.routes.read_text().replace('departSpeed="', 'departSpeed="x'))
        return sc

    with monkeypatch.context() as m:
        m.setattr(run_mod, "write_scenario", broken)
        with pytest.raises(SumoError, match="departSpeed") as info:
            simulate_sumo(gains, trigger=PeriodicTrigger(), steps=3)
        assert info.value.cause == "start"
    assert not libsumo.simulation.isLoaded()
    assert simulate_sumo(gains, trigger=PeriodicTrigger(), steps=3).steps == 3


def test_one_simulation_per_process(gains, tmp_path):
    net = tmp_path / "n"
    net.mkdir()
    from platoon_design.sumo import write_scenario

    sc = write_scenario(net, np.array([[0.0, 10.0], [-20.0, 10.0]]), steps=5, sampling_time=0.2)
    libsumo.start(["sumo", "-c", str(sc.config), "--no-step-log", "true"])
    try:
        with pytest.raises(SumoBusyError, match="still loaded"):
            simulate_sumo(gains, trigger=PeriodicTrigger(), steps=3)
    finally:
        libsumo.close()
    assert simulate_sumo(gains, trigger=PeriodicTrigger(), steps=3).steps == 3


def test_files_stay_in_temporary_folders(gains, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    before = set(os.listdir(tempfile.gettempdir()))
    simulate_sumo(gains, trigger=PeriodicTrigger(), steps=5)
    assert set(os.listdir(tempfile.gettempdir())) == before
    assert os.listdir(tmp_path) == []
    out = tmp_path / "scenario"
    r = simulate_sumo(gains, trigger=PeriodicTrigger(), steps=5, output_dir=out, fcd=True)
    names = sorted(os.listdir(out))
    assert {"platoon.sumocfg", "platoon.rou.xml", "road.net.xml", "platoon.fcd.xml"} <= set(names)
    steps = ET.parse(out / "platoon.fcd.xml").getroot().findall("timestep")
    # the trace holds SUMO's positions: the last time step is the result's last state
    last = {v.get("id"): float(v.get("pos")) for v in steps[-1].findall("vehicle")}
    offset = last["v0"] - r.states[-1, 0, 0]
    assert abs(last["v6"] - offset - r.states[-1, 6, 0]) < 1e-2


def test_json_round_trip_and_metrics(gains):
    r = simulate_sumo(gains, trigger=TRIGGERS["static"], steps=60, model_lag=0.2)
    back = SumoResult.from_dict(json.loads(json.dumps(r.to_dict())))
    assert back == r and isinstance(back, SumoResult)
    assert back.min_gap == r.min_gap and back.fidelity == "lag"
    assert "minimum gap" in r.summary() and "SumoResult(" in repr(r)
    assert r.consensus_error.shape == (61,)  # SimulationResult metrics work unchanged
