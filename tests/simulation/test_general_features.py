"""simulate_general with attacks, topology switches and the dynamic rule (issue 14.5).

References: the engine itself on the paper's model (the general path forced by calling
:func:`simulate_general` directly), and for the ZOH and actuator-lag models a plain loop in
absolute coordinates written here (one vehicle at a time, estimates ``x̂_j`` held by the
predictor ``A``, the consistent decision round by round) and the dense closed loop
``I ⊗ A − H ⊗ B K_i`` for the periodic rule.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from platoon_design import AttackSequence, GainAttack, PlatoonModel, Topology, design_gains
from platoon_design.errors import NotSupportedError, ResourceLimitError
from platoon_design.simulation import (
    DynamicTrigger,
    PeriodicTrigger,
    StaticTrigger,
    TopologySwitch,
    paper_initial_state,
    simulate,
)
from platoon_design.simulation.general import simulate_general

STEPS = 400
BD = Topology.bidirectional(6)
SWITCHED = Topology.from_edges(6, [(0, 1), (0, 2), (0, 3), (1, 4), (2, 5), (3, 6)])
# Thresholds at which triggered runs are reproducible (test_scenarios_are_well_posed of
# tests/sumo: with larger σ a 1e-12 m perturbation grows to 1e-5..1e-1 m in 400 steps, so no
# two implementations agree to 1e-10); the well-posedness is asserted below.
TRIGGERS = {
    "periodic": PeriodicTrigger(),
    "static": StaticTrigger(1e-7),
    "dynamic": DynamicTrigger(1e-8, rho=0.1, vartheta=0.6, theta=90.0, mu0=20.0),
    "per-follower": StaticTrigger(np.linspace(1e-7, 3e-7, 6)),
}
MODELS = {
    "zoh": PlatoonModel.zoh_double_integrator(0.2),
    "lag": PlatoonModel.actuator_lag(0.2, tau=0.5),
}


def scenario(steps=STEPS, targets=None):
    seq = AttackSequence(((60, 75), (250, 262)), steps)
    return {
        "attack": (seq, GainAttack(attacked_kv=3.25, targets=targets)),
        "switch": TopologySwitch(150, SWITCHED),
        "steps": steps,
    }


@pytest.fixture(scope="module")
def paper_gains():
    return design_gains(BD, xi=math.sqrt(0.98))


@pytest.fixture(scope="module")
def model_gains():
    return {k: design_gains(BD, m, xi=math.sqrt(0.98)) for k, m in MODELS.items()}


@pytest.mark.parametrize("name", list(TRIGGERS))
@pytest.mark.parametrize("targets", [None, (2, 5)])
def test_general_path_is_the_engine_on_the_paper_model(paper_gains, name, targets):
    """Same broadcasts, attacked/affected masks, μ, and states to 1e-10."""
    kw = {"trigger": TRIGGERS[name], **scenario(targets=targets)}
    eng = simulate(BD, paper_gains, **kw)
    gen = simulate_general(BD, paper_gains, **kw)
    assert np.array_equal(eng.triggers, gen.triggers)
    assert np.array_equal(eng.attacked, gen.attacked) and gen.attacked.any()
    assert np.array_equal(eng.affected, gen.affected)
    assert np.array_equal(eng.attack_mask, gen.attack_mask)
    assert eng.forced_steps == gen.forced_steps == (0, 150)
    assert gen.kv_attacked == eng.kv_attacked == 3.25
    assert np.abs(eng.states - gen.states).max() < 1e-10
    assert np.abs(eng.tracking_errors - gen.tracking_errors).max() < 1e-10
    if eng.mu is None:
        assert gen.mu is None
    else:
        assert np.abs(eng.mu - gen.mu).max() < 1e-10 * max(1.0, np.abs(eng.mu).max())
    x0 = paper_initial_state()
    x0[1, 0] += 1e-12  # well posed: the engine's own run moves by < 1e-7 m
    assert (
        np.abs(simulate(BD, paper_gains, initial_state=x0, **kw).states - eng.states).max() < 1e-7
    )
    if name != "periodic":  # the rule does skip broadcasts: the comparison is not vacuous
        assert gen.counts.sum() < 6 * (STEPS - 1) - 30


def plain_loop(model, K, Kg, topologies, trigger, x0, steps, spacing, mask, targets, forced):
    """Absolute coordinates, one vehicle at a time: an independent statement of the rules."""
    A, B = model.A, model.B
    n, nx = x0.shape[0] - 1, x0.shape[1]
    d = np.zeros((n + 1, nx))
    d[:, 0] = -spacing * np.arange(n + 1)
    x = x0.copy()
    xh = x0.copy()  # the estimates receivers hold (predictor hold)
    dyn = isinstance(trigger, DynamicTrigger)
    per = isinstance(trigger, PeriodicTrigger)
    sig = None if per else np.broadcast_to(trigger.sigma, (n,))
    mu = np.broadcast_to(trigger.mu0, (n,)).astype(float) if dyn else None
    out = np.empty((steps + 1, n + 1, nx))
    out[0] = x
    trig = np.zeros((steps, n), dtype=bool)

    def qhat(i, H):
        return -sum(H[i - 1, j - 1] * (xh[j] - x[0] - d[j]) for j in range(1, n + 1))

    def rule(i, H):
        e, q = xh[i] - x[i], qhat(i, H)
        ne, nq = e @ e, q @ q
        if dyn:
            p = trigger
            return p.theta * (ne - sig[i - 1] * nq) > mu[i - 1]
        return ne >= sig[i - 1] * nq

    for t in range(steps):
        H = topologies[t]
        S = set()
        if per or t in forced:
            S = set(range(1, n + 1))
        else:
            while True:
                new = {i for i in range(1, n + 1) if i not in S and rule(i, H)}
                if not new:
                    break
                S |= new
                for i in new:
                    xh[i] = x[i]
        for i in S:
            xh[i] = x[i]
            trig[t, i - 1] = True
        q = {i: qhat(i, H) for i in range(1, n + 1)}
        if dyn:
            p = trigger
            for i in range(1, n + 1):
                e = xh[i] - x[i]
                mu[i - 1] = (1 - p.rho) * mu[i - 1] + p.vartheta * (
                    sig[i - 1] * (q[i] @ q[i]) - e @ e
                )
        new = x.copy()
        new[0] = A @ x[0]
        for i in range(1, n + 1):
            Ki = Kg if (mask[t] and targets[i - 1]) else K
            new[i] = A @ x[i] + B @ (Ki @ q[i])
            xh[i] = A @ xh[i]
        x = new
        out[t + 1] = x
    return out, trig


@pytest.mark.parametrize("model", list(MODELS))
@pytest.mark.parametrize("name", ["periodic", "static", "dynamic"])
def test_general_models_against_a_plain_loop(model_gains, model, name):
    gd = model_gains[model]
    m = gd.model
    steps = 300
    kw = {"trigger": TRIGGERS[name], **scenario(steps, targets=(1, 3, 4))}
    res = simulate(BD, gd, **kw)  # dispatched to simulate_general
    K = np.asarray(gd.K, dtype=float)
    Kg = K.copy()
    Kg[0, 1] = 3.25  # the velocity entry; for the lag model K = [k_p, k_v, k_a]
    assert res.kv_attacked == 3.25 and np.array_equal(res.K, K)
    topos = [BD.H if t < 150 else SWITCHED.H for t in range(steps)]
    x0 = res.states[0]
    mask = kw["attack"][0].mask
    targets = np.array([True, False, True, True, False, False])
    ref, trig = plain_loop(m, K, Kg, topos, kw["trigger"], x0, steps, 20.0, mask, targets, {0, 150})
    assert np.array_equal(trig, res.triggers)
    assert np.abs(ref - res.states).max() < 1e-9
    quiet = simulate(BD, gd, **{**kw, "attack": None, "switch": None})
    assert np.abs(quiet.states - res.states).max() > 0.1  # the attack and switch act
    if name != "periodic":
        assert res.counts.sum() < 6 * (steps - 1) - 30


@pytest.mark.parametrize("model", list(MODELS))
def test_periodic_is_the_dense_closed_loop(model_gains, model):
    """δ(t+1) = (I ⊗ A − H_t ⊗ B K_i(t)) δ(t) with the attacked rows' K_g."""
    gd = model_gains[model]
    m = gd.model
    steps = 300
    kw = {"trigger": PeriodicTrigger(), **scenario(steps, targets=(2, 6))}
    res = simulate(BD, gd, **kw)
    K = np.asarray(gd.K, dtype=float)
    Kg = K.copy()
    Kg[0, 1] = 3.25
    n = 6
    delta = res.tracking_errors[0].reshape(-1)
    mask = kw["attack"][0].mask
    err = 0.0
    for t in range(steps):
        H = BD.H if t < 150 else SWITCHED.H
        Ks = [Kg if (mask[t] and i in (1, 5)) else K for i in range(n)]
        BK = np.zeros((n * m.n_states, n * m.n_states))
        for i in range(n):
            for j in range(n):
                r, c = (
                    slice(i * m.n_states, (i + 1) * m.n_states),
                    slice(j * m.n_states, (j + 1) * m.n_states),
                )
                BK[r, c] = H[i, j] * (m.B @ Ks[i])
        delta = (np.kron(np.eye(n), m.A) - BK) @ delta
        err = max(err, np.abs(delta - res.tracking_errors[t + 1].reshape(-1)).max())
    assert err < 1e-10


def test_default_initial_state_is_the_paper_state_with_zero_acceleration(model_gains):
    gd = model_gains["lag"]
    r = simulate(BD, gd, trigger=StaticTrigger(1e-4), steps=5)
    want = np.hstack([paper_initial_state(6), np.zeros((7, 1))])
    assert np.array_equal(r.states[0], want)
    r2 = simulate(BD, gd, trigger=StaticTrigger(1e-4), steps=5, initial_state=paper_initial_state())
    assert np.array_equal(r.states, r2.states)


def test_memory_is_estimated_before_allocating(model_gains):
    with pytest.raises(ResourceLimitError, match=r"steps=1000000000000 \(N=6, n_states=3\)"):
        simulate(BD, model_gains["lag"], trigger=PeriodicTrigger(), steps=10**12)


def test_bad_inputs_are_typed(model_gains):
    gd = model_gains["zoh"]
    with pytest.raises(ValueError, match=r"switch\.at_step"):
        simulate(BD, gd, trigger=PeriodicTrigger(), steps=10, switch=TopologySwitch(10, BD))
    with pytest.raises(ValueError, match="attack sequence covers 5 steps"):
        simulate(BD, gd, trigger=PeriodicTrigger(), steps=10, attack=AttackSequence((), 5))
    with pytest.raises(ValueError, match=r"DynamicTrigger\.sigma"):
        simulate(BD, gd, trigger=DynamicTrigger([1e-3] * 5, 0.1, 0.6, 90.0, 20.0), steps=10)
    with pytest.raises(NotSupportedError, match="hold"):
        simulate(BD, gd, trigger=PeriodicTrigger(), steps=10, hold="zoh")
    with pytest.raises(NotSupportedError, match="control"):
        simulate(BD, gd, trigger=PeriodicTrigger(), steps=10, control="held")
