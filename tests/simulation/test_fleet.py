"""Per-vehicle models in ``simulate`` (issue 21.5): each follower its own lag (and input gain),
against independent references written here — the whole string as one dense linear system in
absolute coordinates (block-diagonal ``A``, ``B`` of every vehicle, the controller as one
matrix), and a plain loop over the event-triggered rule in absolute coordinates."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.linalg as sla  # block_diag

from platoon_design import PlatoonModel, Topology
from platoon_design.errors import ModelError, NotSupportedError
from platoon_design.simulation import (
    LeaderProfile,
    PeriodicTrigger,
    SimulationResult,
    StaticTrigger,
    simulate,
)
from platoon_design.simulation.fleet import Fleet

T = 0.1


def lag_matrices(tau, gain=1.0):
    """``(A, B)`` of ``ṗ = v, v̇ = a, τȧ = b u − a`` under a ZOH, in closed form (written here;
    the package integrates ``expm`` of the augmented matrix): with ``α = e^{−T/τ}``,
    ``f = τ(1 − α)``: ``a⁺ = αa + b(1 − α)u``, ``v⁺ = v + f a + b(T − f)u``,
    ``p⁺ = p + Tv + (Tτ − τf)a + b(T²/2 − Tτ + τf)u``."""
    al = np.exp(-T / tau)
    f = tau * (1.0 - al)
    A = np.array([[1.0, T, T * tau - tau * f], [0.0, 1.0, f], [0.0, 0.0, al]])
    B = gain * np.array([[T * T / 2 - T * tau + tau * f], [T - f], [1.0 - al]])
    return A, B


def fleet_of(taus, gains=None):
    gains = np.ones(len(taus)) if gains is None else gains
    models = [
        PlatoonModel.from_matrices(*lag_matrices(t, g), T) for t, g in zip(taus, gains, strict=True)
    ]
    return Fleet(models)


def equilibrium(n, h, v=20.0, d=20.0):
    x0 = np.zeros((n + 1, 3))
    x0[:, 1] = v
    x0[:, 0] = -(d + h * v) * np.arange(n + 1)
    # off the equilibrium, not along a line (BD's interior q̂ would vanish: noise decisions)
    x0[1:, 0] += np.random.default_rng(n).uniform(-1.0, 1.0, n)
    return x0


def dense_run(taus, gains, K, x0, w, *, H, h=0.0, ff=False, delay=0, d=20.0):
    """The string as one linear system: ``X = [x_0; …; x_N]``, ``X⁺ = A X + B [w; u]`` with
    block-diagonal ``A``, ``B``; ``u = K q + a_{i−1}(t − delay)``,
    ``q = −(H ⊗ I)(X_f − 1 ⊗ x_0 − offsets) − h (g ⊗ J) x_f`` (absolute ``v_i``, ``a_i``)."""
    n = len(taus) - 1
    blocks = [lag_matrices(t, g) for t, g in zip(taus, gains, strict=True)]
    A = sla.block_diag(*[a for a, _ in blocks])
    B = sla.block_diag(*[b for _, b in blocks])
    S = np.zeros((3 * n, 3 * (n + 1)))  # δ = S X − offsets: x_i − x_0
    S[:, 3:] = np.eye(3 * n)
    S[:, :3] -= np.tile(np.eye(3), (n, 1))
    offsets = np.zeros(3 * n)
    offsets[0::3] = -d * np.arange(1, n + 1)
    J = np.eye(3, k=1)
    g = H @ np.arange(1.0, n + 1.0)
    Fq = -np.kron(H, np.eye(3)) @ S
    Fq[:, 3:] -= h * np.kron(np.diag(g), J)
    F = np.kron(np.eye(n), K.reshape(1, 3)) @ Fq  # u = F X + f
    f = np.kron(np.eye(n), K.reshape(1, 3)) @ (np.kron(H, np.eye(3)) @ offsets)
    P = np.zeros((n, 3 * (n + 1)))  # a_{i−1}: state 2 of vehicle i − 1
    P[np.arange(n), 3 * np.arange(n) + 2] = 1.0
    X = x0.ravel().copy()
    hist = [np.zeros(n)] * delay
    out = [X.copy()]
    for t in range(len(w)):
        u = F @ X + f
        if ff:
            hist.append(P @ X)
            u = u + hist.pop(0)
        X = A @ X + B @ np.r_[w[t], u]
        out.append(X.copy())
    return np.array(out).reshape(len(w) + 1, n + 1, 3)


@pytest.fixture(scope="module")
def taus():
    return np.random.default_rng(21).uniform(0.1, 0.6, 9)  # leader and 8 followers


def test_pf_cacc_with_lags_delay_and_braking_matches_the_dense_string(taus):
    n, h, steps = 8, 0.6, 400
    K = np.array([2.0, 1.5, 0.5])
    fleet = fleet_of(taus)
    x0 = equilibrium(n, h)
    leader = LeaderProfile.braking()
    r = simulate(
        Topology.predecessor_following(n), K, trigger=PeriodicTrigger(), vehicles=fleet,
        steps=steps, initial_state=x0, leader=leader, headway=h,
        feedforward="predecessor_acceleration", delay_steps=1,
    )  # fmt: skip
    w = leader.acceleration(steps, T)
    H = Topology.predecessor_following(n).H
    ref = dense_run(taus, np.ones(n + 1), K, x0, w, H=H, h=h, ff=True, delay=1)
    np.testing.assert_allclose(r.states, ref, rtol=0, atol=1e-9)
    assert r.vehicles is fleet and r.feedforward == "predecessor_acceleration"
    # the heterogeneity matters: the same run with every vehicle the mean lag differs
    same = dense_run(np.full(n + 1, taus.mean()), np.ones(n + 1), K, x0, w, H=H, h=h,
                     ff=True, delay=1)  # fmt: skip
    assert np.abs(same - ref).max() > 1e-2
    # and the delay and the acceleration feed-forward are the ones simulated
    for kw in ({"delay": 0}, {"delay": 2}):
        other = dense_run(taus, np.ones(n + 1), K, x0, w, H=H, h=h, ff=True, **kw)
        assert np.abs(other - ref).max() > 1e-4


def test_bd_with_lags_and_input_gains_matches_the_dense_string(taus):
    """Undirected, pinned; a mass ratio per vehicle (input gain ``b_i``), the leader braking."""
    n, steps = 8, 300
    gains = np.random.default_rng(5).uniform(0.6, 1.4, n + 1)
    topo = Topology.bidirectional(n)
    K = np.array([1.0, 1.5, 0.3])  # a plain gain (no design for a fleet of input gains)
    fleet = fleet_of(taus, gains)
    for a, b in zip(
        Fleet.actuator_lag(T, taus, input_gain=gains).models, fleet.models, strict=True
    ):
        np.testing.assert_allclose(np.hstack([a.A, a.B]), np.hstack([b.A, b.B]), atol=1e-14)
    x0 = equilibrium(n, 0.0)
    leader = LeaderProfile.braking(decel=2.0, duration=1.0)
    r = simulate(topo, K, trigger=PeriodicTrigger(), vehicles=fleet, steps=steps,
                 initial_state=x0, leader=leader)  # fmt: skip
    ref = dense_run(taus, gains, K, x0, leader.acceleration(steps, T), H=topo.H)
    np.testing.assert_allclose(r.states, ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(r.tracking_errors[:, :, 0], ref[:, 1:, 0] - ref[:, :1, 0]
                               + 20.0 * np.arange(1, n + 1), atol=1e-9)  # fmt: skip


def triggered_reference(fleet, K, H, x0, w, sigma, steps, d=20.0):
    """The static rule in absolute coordinates, plainly: estimates ``x̂_i`` predicted with the
    sender's own model, the consistent decision, ``u = K q̂`` (the leader's true state)."""
    n = fleet.n
    A = [m.A for m in fleet.models]
    B = [m.B[:, 0] for m in fleet.models]
    x = np.array(x0, dtype=float)
    xh = x.copy()
    off = np.zeros((n + 1, 3))
    off[:, 0] = -d * np.arange(n + 1)
    trig = np.zeros((steps, n), dtype=bool)
    states = [x.copy()]

    def q_of(xh, x0):  # q̂ = −H(x̂_f − x_0 − offsets), the leader's true state
        return -(H @ (xh[1:] - x0 - off[1:]))

    for t in range(steps):
        if t == 0:
            S = np.ones(n, dtype=bool)
            xh[1:] = x[1:]
        else:
            S = np.zeros(n, dtype=bool)
            while True:
                e2 = np.sum((xh[1:] - x[1:]) ** 2, axis=1)
                q = q_of(xh, x[0])
                new = (e2 >= sigma * np.sum(q * q, axis=1)) & ~S
                if not new.any():
                    break
                S |= new
                xh[1:][new] = x[1:][new]
        trig[t] = S
        u = q_of(xh, x[0]) @ K.ravel()
        x = np.array([A[0] @ x[0] + B[0] * w[t]]
                     + [A[i] @ x[i] + B[i] * u[i - 1] for i in range(1, n + 1)])  # fmt: skip
        xh = np.array([x[0]] + [A[i] @ xh[i] for i in range(1, n + 1)])
        states.append(x.copy())
    return np.array(states), trig


def test_event_triggered_heterogeneous_run_matches_a_plain_loop(taus):
    """Broadcast for broadcast: each receiver predicts with the sender's own model."""
    n, steps, sigma = 5, 300, 0.1
    topo = Topology.bidirectional(n)
    K = np.array([1.0, 1.5, 0.3])
    fleet = fleet_of(taus[: n + 1])
    x0 = equilibrium(n, 0.0)
    leader = LeaderProfile.braking()
    r = simulate(topo, K, trigger=StaticTrigger(sigma), vehicles=fleet, steps=steps,
                 initial_state=x0, leader=leader)  # fmt: skip
    ref, trig = triggered_reference(fleet, K, topo.H, x0, leader.acceleration(steps, T),
                                    sigma, steps)  # fmt: skip
    np.testing.assert_array_equal(r.triggers, trig)
    assert r.counts.sum() < 0.5 * n * (steps - 1)  # the rule does skip broadcasts
    np.testing.assert_allclose(r.states, ref, rtol=0, atol=1e-8)


def test_a_fleet_of_one_model_is_the_homogeneous_run():
    topo = Topology.predecessor_leader_following(4)
    m = PlatoonModel.actuator_lag(T, tau=0.4)
    gd = [1.0, 1.5, 0.3]
    kw = dict(trigger=StaticTrigger(1e-3), steps=200, initial_state=equilibrium(4, 0.0),
              leader=LeaderProfile.braking())  # fmt: skip
    a = simulate(topo, gd, model=m, **kw)
    b = simulate(topo, gd, vehicles=Fleet((m,) * 5), **kw)
    np.testing.assert_array_equal(a.triggers, b.triggers)
    np.testing.assert_allclose(a.states, b.states, rtol=0, atol=1e-9)


def test_json_round_trip_and_typed_errors(taus):
    for tau in (0.1, 0.37, 0.6):  # the closed form is the package's lag model
        m = PlatoonModel.actuator_lag(T, tau=tau)
        np.testing.assert_allclose(np.hstack(lag_matrices(tau)), np.hstack([m.A, m.B]), atol=1e-14)
    fleet = Fleet.actuator_lag(T, tau=taus[:4], length=[4.0, 12.0, 4.5, 16.0], max_decel=6.0)
    assert Fleet.from_dict(json.loads(json.dumps(fleet.to_dict()))) == fleet
    topo = Topology.predecessor_following(3)
    r = simulate(topo, [1.0, 1.5, 0.3], trigger=PeriodicTrigger(), vehicles=fleet, steps=20,
                 initial_state=equilibrium(3, 0.0))  # fmt: skip
    back = SimulationResult.from_dict(json.loads(json.dumps(r.to_dict())))
    assert back == r and back.vehicles == fleet
    forged = r.to_dict()
    forged["vehicles"] = Fleet.actuator_lag(T, tau=taus[:3]).to_dict()
    with pytest.raises(ValueError, match="vehicles must be a Fleet of the run's 3 followers"):
        SimulationResult.from_dict(forged)
    np.testing.assert_array_equal(back.vehicles.length, [4.0, 12.0, 4.5, 16.0])
    assert (
        "vehicles" not in simulate(topo, [1.0, 1.5], trigger=PeriodicTrigger(), steps=5).to_dict()
    )
    with pytest.raises(ValueError, match="length"):
        Fleet.actuator_lag(T, tau=taus[:4], length=[4.0, 5.0])
    with pytest.raises(ValueError, match="tau"):
        Fleet.actuator_lag(T, tau=[0.1, -0.2])
    with pytest.raises(ModelError, match="models\\[1\\]"):
        Fleet((PlatoonModel.actuator_lag(T, tau=0.2), PlatoonModel.actuator_lag(0.2, tau=0.2)))
    with pytest.raises(TypeError, match="models\\[1\\]"):
        Fleet((PlatoonModel.actuator_lag(T, tau=0.2), "truck"))
    with pytest.raises(ValueError, match="vehicles has 3 followers"):
        simulate(Topology.predecessor_following(4), [1.0, 1.5, 0.3], trigger=PeriodicTrigger(),
                 vehicles=fleet, steps=5)  # fmt: skip
    with pytest.raises(ValueError, match="either model or vehicles"):
        simulate(topo, [1.0, 1.5, 0.3], trigger=PeriodicTrigger(), vehicles=fleet,
                 model=fleet.models[1], steps=5)  # fmt: skip
    with pytest.raises(TypeError, match="vehicles"):
        simulate(topo, [1.0, 1.5, 0.3], trigger=PeriodicTrigger(), vehicles=list(fleet.models),
                 steps=5)  # fmt: skip
    with pytest.raises(NotSupportedError, match="acceleration state"):
        simulate(topo, [1.0, 1.5], trigger=PeriodicTrigger(), steps=5,
                 feedforward="predecessor_acceleration", model=PlatoonModel(0.1))  # fmt: skip


def test_batch_runs_each_scenario_with_the_fleet(taus):
    from platoon_design.simulation import simulate_batch

    n, steps = 4, 120
    topo = Topology.bidirectional(n)
    K = np.array([1.0, 1.5, 0.3])
    fleet = fleet_of(taus[: n + 1])
    rng = np.random.default_rng(4)
    x0s = np.stack([equilibrium(n, 0.0) for _ in range(3)])
    x0s[:, 1:, 0] += rng.uniform(-1.0, 1.0, (3, n))
    kw = dict(trigger=StaticTrigger(0.1), steps=steps, leader=LeaderProfile.braking())
    res = simulate_batch(topo, K, initial_state=x0s, vehicles=fleet, **kw)
    for b in range(3):
        r = simulate(topo, K, initial_state=x0s[b], vehicles=fleet, **kw)
        np.testing.assert_array_equal(res.counts[b], r.counts)
        assert res.final_error[b] == np.abs(r.tracking_errors[-1]).max()
    homogeneous = simulate(topo, K, initial_state=x0s[0], model=fleet.leader, **kw)
    assert np.abs(homogeneous.tracking_errors[-1]).max() != res.final_error[0]
    with pytest.raises(ValueError, match="either model or vehicles"):
        simulate_batch(topo, K, initial_state=x0s, vehicles=fleet, model=fleet.leader, **kw)


def test_simulated_links_stay_under_the_heterogeneous_link_peaks():
    """Time domain against frequency domain: from the equilibrium (zero initial conditions of
    the error system) a causal link ``a_{i−1} → a_i`` cannot amplify the ℓ2 norm of the
    truncated signal by more than its peak ``sup|Γ(τ_{i−1}, τ_i)|`` of
    :mod:`platoon_design.safety.heterogeneous` — on a string of 20 drawn lags."""
    from platoon_design.safety.heterogeneous import pair_link_peaks

    n, h, d = 20, 0.6, 1
    K = np.array([13.45, 1.788, 0.8489])  # a PF CACC gain of the lag model (peaks below)
    lags = np.random.default_rng(11).uniform(0.1, 0.6, n + 1)
    x0 = np.zeros((n + 1, 3))
    x0[:, 1] = 20.0
    x0[:, 0] = -(20.0 + h * 20.0) * np.arange(n + 1)
    r = simulate(
        Topology.predecessor_following(n), K, trigger=PeriodicTrigger(), steps=600,
        vehicles=Fleet.actuator_lag(T, tau=lags), initial_state=x0, headway=h,
        leader=LeaderProfile.braking(), feedforward="predecessor_acceleration", delay_steps=d,
    )  # fmt: skip
    norms = np.sqrt(np.sum(r.states[:, :, 2] ** 2, axis=0))  # ‖a_i‖₂, leader first
    ratio = norms[1:] / norms[:-1]
    peaks = pair_link_peaks(K, h, d, lags[:-1], lags[1:], T, n_freq=1024)
    assert np.all(ratio <= peaks * (1 + 1e-9)) and peaks.max() <= 1 + 1e-3
    assert ratio.min() < 0.9  # the bound is not met trivially by a vanishing response
