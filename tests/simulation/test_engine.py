"""simulate(): exactness against closed forms and an independent loop, the trigger rules, metrics.

References used here are independent of the engine: the dense closed-loop recurrence
``δ(t+1) = (I ⊗ A − H ⊗ BK)δ(t)`` (built with ``np.kron``), the plain per-vehicle loop of
``simulation.reference`` (absolute coordinates, Python floats), and estimates / errors
rebuilt from the recorded states and broadcast instants alone.
"""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import SWITCHED_EDGES, full_closed_loop, topology_family

from platoon_design import (
    AttackBudget,
    AttackSequence,
    GainAttack,
    PlatoonModel,
    Topology,
    spectral_radius,
    stability_region,
)
from platoon_design.errors import ResourceLimitError, TopologyError
from platoon_design.simulation import (
    DynamicTrigger,
    PeriodicTrigger,
    SimulationResult,
    StaticTrigger,
    TopologySwitch,
    consensus_times,
    paper_initial_state,
    random_attack_masks,
    random_initial_state,
    simulate,
    simulate_batch,
)
from platoon_design.simulation import _stepper as sim_stepper
from platoon_design.simulation.reference import simulate_reference

MODEL = PlatoonModel(0.2)
DYN = DynamicTrigger(1e-3, rho=0.1, vartheta=0.6, theta=90.0, mu0=20.0)


def stable_gain(topology: Topology, kp: float = 0.1) -> np.ndarray:
    """A gain inside Lemma 1's region (midpoint of the kv interval): no solver needed."""
    r = stability_region(topology, MODEL, kp)
    return np.array([[kp, 0.5 * (r.kv_low + r.kv_high)]])


def random_topology(n: int, rng) -> Topology:
    """Random connected topology: a random tree rooted at the leader plus extra weighted links."""
    edges = {}
    for j in range(1, n + 1):
        edges[(int(rng.integers(0, j)), j)] = float(rng.uniform(0.5, 2.0))
    for _ in range(n // 2):
        i, j = sorted(int(v) for v in rng.choice(n + 1, 2, replace=False))
        edges.setdefault((i, j), float(rng.uniform(0.5, 2.0)))
    return Topology.from_edges(n, [(i, j, w) for (i, j), w in edges.items()])


def offsets(n: int, spacing: float = 20.0) -> np.ndarray:
    d = np.zeros((n, 2))
    d[:, 0] = -spacing * np.arange(1, n + 1)
    return d


def recurrence(Ms, delta0: np.ndarray, steps: int) -> np.ndarray:
    """``δ(t+1) = M_t δ(t)`` with dense matrices; ``Ms`` is a function of t."""
    out = np.empty((steps + 1, delta0.size))
    out[0] = delta0.ravel()
    for t in range(steps):
        out[t + 1] = Ms(t) @ out[t]
    return out.reshape(steps + 1, -1, 2)


def estimates(result: SimulationResult, hold: str) -> np.ndarray:
    """Rebuild x̂_i(t) (post-broadcast, t = 0..steps−1) from states and broadcast instants only."""
    X = result.states[:, 1:]  # (steps+1, N, 2)
    A = MODEL.A
    xh = np.empty((result.steps, result.n, 2))
    last = X[0].copy()
    for t in range(result.steps):
        S = result.triggers[t]
        if hold == "predictor":
            last = last @ A.T if t else last
        last = np.where(S[:, None], X[t], last)
        xh[t] = last
    return xh


def errors_and_measurements(result: SimulationResult, hold: str, H_of_t):
    """Post-broadcast ``‖e_i‖²`` and ``‖q̂_i‖²`` (offset-corrected, leader's true state)."""
    xh = estimates(result, hold)
    X = result.states[:-1, 1:]
    x0 = result.states[:-1, :1]
    e2 = ((xh - X) ** 2).sum(axis=2)
    dh = xh - x0 - offsets(result.n, result.spacing)[None]
    q = -np.stack([H_of_t(t) @ dh[t] for t in range(result.steps)])
    return e2, (q**2).sum(axis=2)


# ----------------------------------------------------------------------------- exactness
@pytest.mark.parametrize("name", list(topology_family()))
def test_periodic_matches_closed_form_recurrence(name):
    topo = topology_family()[name]
    K = stable_gain(topo)
    x0 = random_initial_state(topo.n, 3)
    res = simulate(topo, K, trigger=PeriodicTrigger(), steps=300, initial_state=x0)
    M = full_closed_loop(topo, MODEL, K)
    ref = recurrence(lambda t: M, x0[1:] - x0[0] - offsets(topo.n), 300)
    np.testing.assert_allclose(res.tracking_errors, ref, rtol=0, atol=1e-10)
    assert res.triggers.all() and res.mu is None
    # absolute states: leader x0(t) = A^t x0(0), followers δ + x0 + d
    np.testing.assert_allclose(
        res.states[:, 0, 0], x0[0, 0] + 0.2 * np.arange(301) * x0[0, 1], atol=1e-9
    )
    np.testing.assert_allclose(
        res.states[:, 1:] - res.states[:, :1] - offsets(topo.n), ref, atol=1e-9
    )


def test_periodic_with_partial_attack_and_switch_matches_recurrence(bd6, switched6, paper_design):
    K = paper_design.K
    targets = (2, 5)
    seq = AttackSequence.periodic(60, 9, 400, offset=7)
    kv = np.full(6, K[0, 1])
    kv[[1, 4]] = 3.25

    def M(topo, attacked):
        # δ_i⁺ = Aδ_i + B K_i q̂_i, q̂ = −(H ⊗ I)δ, built row by row from the definition
        H = topo.H
        out = np.kron(np.eye(6), MODEL.A)
        for i in range(6):
            Ki = np.array([[K[0, 0], kv[i] if attacked else K[0, 1]]])
            out[2 * i : 2 * i + 2] -= np.kron(H[i : i + 1], MODEL.B @ Ki)
        return out

    mats = {(k, a): M(tp, a) for k, tp in enumerate((bd6, switched6)) for a in (False, True)}
    res = simulate(
        bd6,
        paper_design,
        trigger=PeriodicTrigger(),
        attack=(seq, GainAttack(targets=targets)),
        steps=400,
        switch=TopologySwitch(150, switched6),
    )
    x0 = paper_initial_state()
    ref = recurrence(
        lambda t: mats[(int(t >= 150), bool(seq.mask[t]))], x0[1:] - x0[0] - offsets(6), 400
    )
    np.testing.assert_allclose(res.tracking_errors, ref, rtol=0, atol=1e-10)
    np.testing.assert_array_equal(
        res.affected, seq.mask[:, None] & np.isin(np.arange(1, 7), targets)[None]
    )


@pytest.mark.parametrize("n", [60, 300], ids=["dense-products", "sparse-products"])
def test_periodic_larger_n_paths(n):
    topo = Topology.from_edges(n, [(i, i + 1) for i in range(n)] + [(0, n // 2)])
    K = stable_gain(topo)
    x0 = random_initial_state(n, 5)
    res = simulate(topo, K, trigger=PeriodicTrigger(), steps=60, initial_state=x0)
    M = full_closed_loop(topo, MODEL, K)
    ref = recurrence(lambda t: M, x0[1:] - x0[0] - offsets(n), 60)
    np.testing.assert_allclose(res.tracking_errors, ref, rtol=0, atol=1e-10)


@pytest.mark.parametrize("hold", ["predictor", "zoh"])
@pytest.mark.parametrize("control", ["every_step", "held"])
def test_static_zero_equals_periodic(bd6, paper_design, hold, control):
    seq = AttackSequence.reference()
    a = simulate(
        bd6, paper_design, trigger=StaticTrigger(0.0), attack=seq, hold=hold, control=control
    )
    b = simulate(bd6, paper_design, trigger=PeriodicTrigger(), attack=seq)
    assert a.triggers.all()
    np.testing.assert_allclose(a.tracking_errors, b.tracking_errors, rtol=0, atol=1e-10)
    np.testing.assert_array_equal(a.affected, b.affected)


@pytest.mark.parametrize("trigger", [StaticTrigger(1e-3), DYN, PeriodicTrigger()], ids=repr)
@pytest.mark.parametrize("control", ["every_step", "held"])
def test_attack_on_no_vehicle_equals_no_attack(bd6, paper_design, trigger, control):
    seq = AttackSequence.reference()
    a = simulate(
        bd6, paper_design, trigger=trigger, attack=(seq, GainAttack(targets=())), control=control
    )
    b = simulate(bd6, paper_design, trigger=trigger, control=control)
    np.testing.assert_array_equal(a.states, b.states)
    np.testing.assert_array_equal(a.triggers, b.triggers)
    assert not a.affected.any() and a.attack_mask.sum() == 60


@pytest.mark.parametrize("seed", range(6))
def test_matches_plain_loop_reference(seed):
    """Engine (error coordinates, vectorised) vs the per-vehicle loop (absolute coordinates)."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 9))
    topo, topo2 = random_topology(n, rng), random_topology(n, rng)
    K = stable_gain(topo)
    x0 = random_initial_state(n, rng)
    seq = AttackSequence.periodic(37, 6, 150, offset=5)
    targets = (1, n)
    for trig in (StaticTrigger(1e-3), DynamicTrigger(1e-3, 0.1, 0.6, 90.0, 5.0)):
        for hold in ("predictor", "zoh"):
            for control in ("every_step", "held"):
                res = simulate(
                    topo,
                    K,
                    trigger=trig,
                    attack=(seq, GainAttack(attacked_kv=K[0, 1] + 0.8, targets=targets)),
                    steps=150,
                    initial_state=x0,
                    hold=hold,
                    control=control,
                    switch=TopologySwitch(70, topo2),
                )
                ref = simulate_reference(
                    topo,
                    K,
                    x0,
                    trigger=trig,
                    steps=150,
                    attack_mask=seq.mask,
                    targets=targets,
                    kv_attacked=K[0, 1] + 0.8,
                    switches=[(70, topo2)],
                    hold=hold,
                    control=control,
                )
                np.testing.assert_array_equal(res.triggers, ref["triggers"])
                np.testing.assert_array_equal(res.affected, ref["affected"])
                scale = 1.0 + np.abs(ref["states"]).max(axis=(1, 2), keepdims=True)
                np.testing.assert_allclose(
                    res.states / scale, ref["states"] / scale, rtol=0, atol=1e-8
                )
                if ref["mu"] is not None:
                    np.testing.assert_allclose(res.mu, ref["mu"], rtol=1e-6, atol=1e-9)


def test_sparse_and_dense_operators_agree(monkeypatch):
    rng = np.random.default_rng(7)
    topo = random_topology(40, rng)
    K = stable_gain(topo)
    x0 = random_initial_state(40, rng)
    kw = dict(
        trigger=StaticTrigger(1e-3),
        steps=120,
        initial_state=x0,
        attack=AttackSequence.periodic(50, 5, 120),
    )
    dense = simulate(topo, K, **kw)
    monkeypatch.setattr(sim_stepper, "_DENSE_MAX", 10)
    sparse = simulate(topo, K, **kw)
    np.testing.assert_array_equal(dense.triggers[:60], sparse.triggers[:60])
    np.testing.assert_allclose(dense.tracking_errors[:60], sparse.tracking_errors[:60], atol=1e-9)


# ----------------------------------------------------------------------------- trigger rules
@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("hold", ["predictor", "zoh"])
def test_rule_holds_at_every_step_without_broadcast(seed, hold):
    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(3, 10))
    topo = random_topology(n, rng)
    K = stable_gain(topo)
    x0 = random_initial_state(n, rng)
    seq = AttackSequence.periodic(80, 10, 300, offset=int(rng.integers(0, 40)))
    H = topo.H
    for trig in (
        StaticTrigger(float(10 ** rng.uniform(-4, -2))),
        DynamicTrigger(float(10 ** rng.uniform(-4, -2)), 0.2, 0.5, 40.0, 3.0),
    ):
        res = simulate(topo, K, trigger=trig, attack=seq, steps=300, initial_state=x0, hold=hold)
        e2, q2 = errors_and_measurements(res, hold, lambda t: H)
        quiet = ~res.triggers
        quiet[0] = False
        scale = 1e-9 * (1.0 + q2)
        assert quiet[1:].any() and res.triggers[1:].any()
        np.testing.assert_array_equal(e2[res.triggers], 0.0)  # a broadcast resets e exactly
        if isinstance(trig, StaticTrigger):
            assert np.all(e2[quiet] < trig.sigma * q2[quiet] + scale[quiet])
        else:
            lhs = trig.theta * (e2 - trig.sigma * q2)
            assert np.all(lhs[quiet] <= res.mu[:-1][quiet] + scale[quiet])
            # (57) with the values in force, and positivity with the corrected bound of (59)-(60)
            mu_next = (1 - trig.rho) * res.mu[:-1] + trig.vartheta * (trig.sigma * q2 - e2)
            np.testing.assert_allclose(res.mu[1:], mu_next, rtol=1e-7, atol=1e-12)
            assert trig.conditions_58() == dict.fromkeys(trig.conditions_58(), True)
            assert np.all(res.mu > 0)
            assert np.all(res.mu[1:] >= trig.mu_decay_bound * res.mu[:-1] * (1 - 1e-9))


def test_every_broadcast_is_explained(bd6, paper_design):
    """A non-forced broadcast happens only if the rule was violated with the predicted estimates,
    or a neighbour broadcast at the same step (the consistent cascade)."""
    res = simulate(
        bd6, paper_design, trigger=StaticTrigger(1e-3), attack=AttackSequence.reference()
    )
    X = res.states[:, 1:]
    xh = estimates(res, "predictor")
    pred = np.concatenate([xh[:1], xh[:-1] @ MODEL.A.T])  # estimates before the broadcasts of t
    e2 = ((pred - X[:-1]) ** 2).sum(axis=2)
    dh = pred - res.states[:-1, :1] - offsets(6)
    q2 = ((dh @ np.eye(2)).transpose(0, 2, 1) @ bd6.H.T).transpose(0, 2, 1)
    q2 = (q2**2).sum(axis=2)
    A = bd6.H != 0
    np.fill_diagonal(A, False)
    neighbour_broadcast = (res.triggers.astype(int) @ A.astype(int)) > 0
    explained = (e2 >= 1e-3 * q2) | neighbour_broadcast
    assert np.all(explained[1:][res.triggers[1:]])


def test_zoh_hold_triggers_almost_every_step(bd6, paper_design):
    # notes §4: the literal hold (5) lets ‖e‖ grow by T·v ≈ 2.4 m per step
    res = simulate(bd6, paper_design, trigger=StaticTrigger(1e-3), hold="zoh")
    assert res.average_count > 0.95 * 499
    pred = simulate(bd6, paper_design, trigger=StaticTrigger(1e-3))
    assert pred.average_count < 0.8 * 499


def test_dynamic_saves_broadcasts_at_large_mu(bd6, paper_design):
    """A huge μ0 suppresses broadcasts at the start (θ‖e‖² ~ 1e4 ≪ μ ~ 1e8 for 10 steps)."""
    big = simulate(bd6, paper_design, trigger=DynamicTrigger(1e-3, 0.1, 0.6, 90.0, 1e9), steps=60)
    assert not big.triggers[1:10].any()
    assert big.triggers[10:].any()
    static = simulate(bd6, paper_design, trigger=StaticTrigger(1e-3), steps=60)
    assert static.triggers[1:10].any()


# ----------------------------------------------------------------------------- attacks, Δ*
def test_held_control_affected_mask_and_delta_star(bd6, paper_design):
    seq = AttackSequence.reference()
    targets = np.array([True, True, False, True, True, True])
    res = simulate(
        bd6,
        paper_design,
        trigger=StaticTrigger(1e-3),
        control="held",
        attack=(seq, GainAttack(targets=(1, 2, 4, 5, 6))),
    )
    # independent: affected_i(t) = attack active at vehicle i's last broadcast ≤ t (and i a target)
    last = np.maximum.accumulate(np.where(res.triggers, np.arange(500)[:, None], 0), axis=0)
    affected = seq.mask[last] & targets[None]
    np.testing.assert_array_equal(res.affected, affected)
    stop = {t: b for a, b in seq.intervals for t in range(a, b)}
    lag = max([t + 1 - stop[last[t, i]] for t, i in zip(*np.nonzero(affected), strict=True)] + [0])
    assert res.delta_star == pytest.approx(lag * 0.2)
    assert res.delta_star > 0  # held inputs outlast the attack here
    every = simulate(bd6, paper_design, trigger=StaticTrigger(1e-3), attack=seq)
    np.testing.assert_array_equal(every.affected, every.attacked)
    assert every.delta_star == 0.0


def test_example2_diverges_without_switch_and_recovers_with_it(bd6, switched6, paper_design):
    seq = AttackSequence(((200, 1500),), 1500)  # kv = 3.25 on every follower from t = 40 s
    trig = StaticTrigger(1e-3)
    free = simulate(bd6, paper_design, trigger=trig, attack=seq, steps=500)
    assert free.consensus_error[500] > 1e30  # notes §4: ~1e45 by 100 s
    assert free.consensus_error[500] > 1e20 * free.consensus_error[200]
    sw = TopologySwitch(215, switched6)
    rec = simulate(bd6, paper_design, trigger=trig, attack=seq, steps=1500, switch=sw)
    assert rec.triggers[215].all() and 215 in rec.forced_steps
    assert rec.consensus_error[1500] < 1e-3 * rec.consensus_error[215]
    assert rec.consensus_time(rule="stays") < 300.0
    # with broadcasts every step the loop after the switch is LTI with spectral radius 0.99222
    # (notes §4); its modes have moduli 0.991991 (λ_1 block) and 0.992214 (λ_N block), and
    # the measured decay rate of max|v_i − v_0| must lie in that band
    rho = spectral_radius(switched6, MODEL, paper_design.K, gain_offset=3.25 - paper_design.kv)
    assert rho == pytest.approx(0.99222, abs=1e-5)  # 0.992214
    per = simulate(bd6, paper_design, trigger=PeriodicTrigger(), attack=seq, steps=1500, switch=sw)
    rate = (per.consensus_error[1500] / per.consensus_error[1000]) ** (1 / 500)
    assert 0.99199 - 1e-5 < rate < rho + 1e-5


# ----------------------------------------------------------------------------- metrics
def test_consensus_times_by_hand():
    e = np.array([[1.0, 1.0, 1.0], [0.001, 0.5, 2.0], [0.5, 0.001, 2.0], [0.001, 0.0, 2.0]])
    first, stays = consensus_times(e, 1e-2, 0.5)
    np.testing.assert_array_equal(first, [0.5, 1.0, np.nan])
    np.testing.assert_array_equal(stays, [1.5, 1.0, np.nan])


def test_consensus_time_and_j_index_definitions(bd6, paper_design):
    res = simulate(
        bd6, paper_design, trigger=StaticTrigger(1e-3), attack=AttackSequence.reference()
    )
    E = np.abs(res.states[:, 1:, 1] - res.states[:, :1, 1]).max(axis=1)
    k = int(np.argmax(E < 1e-2))
    assert res.consensus_time() == pytest.approx(0.2 * k)
    assert np.all(E[:k] >= 1e-2)
    tc = 0.2 * k
    assert res.j_index() == pytest.approx(res.triggers[1:k].sum() / (6 * tc))
    assert res.j_index(counts="horizon") == pytest.approx(res.triggers[1:].sum() / (6 * tc))
    np.testing.assert_array_equal(res.counts, res.triggers[1:].sum(axis=0))
    assert res.consensus_time(rule="stays") >= res.consensus_time() or math.isnan(
        res.consensus_time(rule="stays")
    )


def test_paper_j_mismatch_arithmetic():
    """Notes §4: the definition with Table I gives 2.736 / 2.242; the printed 3.23 / 2.53 is
    the 500-step average over t_c. The figures are the package's reference data
    (``paper.values``), so a mistyped Table I or consensus time fails here."""
    from platoon_design.paper import values

    for scheme, by_definition in (("static", 2.736), ("dynamic", 2.242)):
        counts = [int(c) for c in values.printed("simulation", "table_I", scheme)]
        t_c = values.value("simulation", scheme, "consensus")
        assert len(counts) == 6
        assert sum(counts) / (6 * t_c) == pytest.approx(by_definition, abs=5e-4)
        # the printed J is the average broadcast count over t_c, not Table I's sum
        average = values.value("simulation", scheme, "average")
        assert values.agrees(values.printed("simulation", scheme, "J"), average / t_c) or (
            scheme == "dynamic" and average / t_c == pytest.approx(2.5356, abs=1e-4)
        )  # dynamic: 221.1 / 87.2 = 2.5356, printed truncated as 2.53


def test_lyapunov_forms_agree(bd6, paper_design):
    res = simulate(bd6, paper_design, trigger=StaticTrigger(1e-3), steps=50)
    P = paper_design.P
    v2 = res.lyapunov(P)
    vfull = res.lyapunov(np.kron(np.eye(6), P))
    d = res.tracking_errors
    manual = np.array([sum(d[t, i] @ P @ d[t, i] for i in range(6)) for t in range(51)])
    np.testing.assert_allclose(v2, manual, rtol=1e-12)
    np.testing.assert_allclose(vfull, manual, rtol=1e-12)
    np.testing.assert_allclose(res.lyapunov(paper_design), manual, rtol=1e-12)
    with pytest.raises(ValueError, match="P must have shape"):
        res.lyapunov(np.eye(4))


def test_result_json_round_trip_and_summary(bd6, switched6, paper_design):
    res = simulate(
        bd6,
        paper_design,
        trigger=DYN,
        attack=AttackSequence.reference(),
        steps=300,
        switch=TopologySwitch(120, switched6),
        control="held",
    )
    back = SimulationResult.from_dict(json.loads(json.dumps(res.to_dict())))
    assert back == res
    np.testing.assert_array_equal(back.mu, res.mu)
    text = res.summary()
    assert str(int(res.counts.sum())) in text and "Delta*" in text
    assert "SimulationResult(N=6" in repr(res)


def test_plots_return_figures(bd6, paper_design):
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    res = simulate(bd6, paper_design, trigger=DYN, attack=AttackSequence.reference(), steps=100)
    for f in (
        res.plot_attack,
        res.plot_velocity_errors,
        res.plot_spacing_errors,
        res.plot_triggers,
        res.plot_thresholds,
    ):
        fig = f()
        assert isinstance(fig, Figure) and fig.axes
    static = simulate(bd6, paper_design, trigger=StaticTrigger(1e-3), steps=20)
    with pytest.raises(ValueError, match="dynamic"):
        static.plot_thresholds()


def test_triggering_design_duck_typed(bd6, paper_design):
    design = SimpleNamespace(
        scheme="dynamic",
        sigma=1e-3,
        rho=0.1,
        vartheta=0.6,
        theta=90.0,
        mu0=20.0,
        gain_design=paper_design,
    )
    a = simulate(bd6, paper_design, trigger=design, steps=100)
    b = simulate(bd6, paper_design, trigger=DYN, steps=100)
    np.testing.assert_array_equal(a.states, b.states)
    other = SimpleNamespace(K=np.array([[0.1, 2.0]]), topology=bd6)
    with pytest.raises(ValueError, match="certified for K"):
        simulate(
            bd6,
            paper_design,
            trigger=SimpleNamespace(scheme="static", sigma=1e-3, gain_design=other),
        )


def test_per_vehicle_parameters(bd6, paper_design):
    same = simulate(bd6, paper_design, trigger=StaticTrigger(np.full(6, 1e-3)), steps=200)
    scalar = simulate(bd6, paper_design, trigger=StaticTrigger(1e-3), steps=200)
    np.testing.assert_array_equal(same.states, scalar.states)
    mixed = simulate(
        bd6, paper_design, trigger=StaticTrigger([0, 0, 0, 1e-2, 1e-2, 1e-2]), steps=200
    )
    assert mixed.triggers[:, :3].all() and not mixed.triggers[1:, 3:].all()


# ----------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        ({"initial_state": np.zeros((6, 2))}, ValueError, "initial_state must have shape"),
        (
            {"initial_state": np.full((7, 2), np.nan)},
            ValueError,
            "initial_state must contain only finite",
        ),
        ({"initial_state": "abc"}, TypeError, "initial_state"),
        ({"steps": -5}, ValueError, "steps must be >= 1"),
        ({"steps": 0}, ValueError, "steps must be >= 1"),
        ({"steps": 2.5}, TypeError, "steps must be an integer"),
        ({"spacing": math.inf}, ValueError, "spacing must be finite"),
        ({"hold": "linear"}, ValueError, "hold must be one of"),
        ({"control": "sometimes"}, ValueError, "control must be one of"),
        (
            {"switch": TopologySwitch(500, Topology.bidirectional(6))},
            ValueError,
            "inside the horizon",
        ),
        (
            {"switch": TopologySwitch(10, Topology.bidirectional(5))},
            ValueError,
            "switch.topology has 5",
        ),
        ({"switch": "now"}, TypeError, "switch must be a TopologySwitch"),
        ({"trigger": StaticTrigger(np.ones(5))}, ValueError, "5 per-follower values"),
        (
            {"trigger": DynamicTrigger(1e-3, np.full(4, 0.1), 0.6, 90.0, 20.0)},
            ValueError,
            "4 per-follower",
        ),
        (
            {
                "trigger": SimpleNamespace(
                    scheme="static", sigma=1e-3, topology=Topology.bidirectional(5)
                )
            },
            ValueError,
            "designed for a platoon of 5",
        ),
        ({"trigger": 0.001}, TypeError, "trigger must be"),
        ({"attack": "reference"}, TypeError, "attack must be"),
        ({"attack": AttackSequence.reference(steps=100)}, ValueError, "covers 100 steps"),
        ({"attack": AttackSequence.reference(sampling_time=0.1)}, ValueError, "sampling_time"),
        (
            {"attack": (AttackSequence.reference(), GainAttack(targets=(7,)))},
            ValueError,
            "unknown vehicles",
        ),
        ({"rng": "seed"}, TypeError, "rng must be"),
    ],
)
def test_bad_inputs_raise_typed_errors(bd6, paper_design, kwargs, exc, match):
    kw = {"trigger": StaticTrigger(1e-3)}
    kw.update(kwargs)
    with pytest.raises(exc, match=match):
        simulate(bd6, paper_design, **kw)


def test_bad_inputs_outside_simulate(bd6, paper_design):
    with pytest.raises(TypeError, match="topology must be Topology"):
        simulate("BD", paper_design, trigger=StaticTrigger(1e-3))
    with pytest.raises(ValueError, match="gains must have two entries"):
        simulate(bd6, [1.0, 2.0, 3.0], trigger=StaticTrigger(1e-3))
    # issue 16.4: N ≠ 6 no longer demands initial_state (the default is tested below)
    five = simulate(Topology.bidirectional(5), [0.1, 2.0], trigger=StaticTrigger(1e-3), steps=5)
    np.testing.assert_array_equal(five.states[0], paper_initial_state(5))
    with pytest.raises(TypeError):
        simulate(bd6, paper_design, trigger=StaticTrigger(1e-3), hold_mode="zoh")  # misspelt option
    with pytest.raises(ValueError, match="sigma must be >= 0"):
        StaticTrigger(-1e-3)
    with pytest.raises(ValueError, match="sigma must be finite"):
        StaticTrigger(math.nan)
    with pytest.raises(ValueError, match="rho must be < 1"):
        DynamicTrigger(1e-3, 1.0, 0.6, 90.0, 20.0)
    with pytest.raises(ValueError, match="mu0 must be > 0"):
        DynamicTrigger(1e-3, 0.1, 0.6, 90.0, 0.0)
    with pytest.raises(ValueError, match="at_step must be >= 0"):
        TopologySwitch(-1, bd6)
    with pytest.raises(ValueError, match="two switches at the same step"):
        simulate(
            bd6,
            paper_design,
            trigger=StaticTrigger(1e-3),
            switch=[
                TopologySwitch(5, bd6),
                TopologySwitch(5, Topology.from_edges(6, SWITCHED_EDGES)),
            ],
        )


def test_held_inputs_with_predictor_do_not_converge(bd6, paper_design):
    """A finding, not a wish: with u_i held between vehicle i's own broadcasts (literal (3)) and
    the predictor hold, rule (21) watches only e_i, not how stale u_i is; the loop does not reach
    consensus in 1000 steps even without attack, while control="every_step" does."""
    held = simulate(bd6, paper_design, trigger=StaticTrigger(1e-3), control="held", steps=1000)
    every = simulate(bd6, paper_design, trigger=StaticTrigger(1e-3), steps=1000)
    assert held.consensus_error[-100:].min() > 1.0
    assert every.consensus_error[-1] < 1e-3
    # with the literal zero-order hold the rule fires almost every step and the held loop converges
    zoh = simulate(
        bd6, paper_design, trigger=StaticTrigger(1e-3), control="held", hold="zoh", steps=1000
    )
    assert zoh.consensus_error[-1] < 1e-3


# ----------------------------------------------------------------------------- issues 12, 16
#: The initial states printed in the paper (rows x_0 … x_6), typed from the paper's text.
PAPER_X0 = [[100, 12], [65, 10], [40, 8], [11, 6], [0, 4], [-20, 2], [-25, 0]]


@pytest.mark.parametrize("n", [1, 3, 6, 7, 13])
def test_default_initial_state_for_any_platoon_size(n):
    x0 = paper_initial_state(n)
    assert x0.shape == (n + 1, 2)
    # the paper's rows where they exist, then the six-follower pattern 120 m further back
    for i in range(n + 1):
        k = 0 if i == 0 else (i - 1) % 6 + 1
        back = 0 if i == 0 else 120.0 * ((i - 1) // 6)
        assert x0[i].tolist() == [PAPER_X0[k][0] - back, PAPER_X0[k][1]]
    res = simulate(Topology.bidirectional(n), [0.1, 2.0], trigger=StaticTrigger(1e-3), steps=3)
    np.testing.assert_array_equal(res.states[0], x0)


def test_sigma_zero_broadcasts_every_step_from_an_exact_equilibrium(bd6, paper_design):
    # σ = 0 boundary of the static rule ‖e‖² ≥ σ‖q̂‖²: at an exact equilibrium both sides are
    # 0, and 0 ≥ 0 broadcasts (a strict ">" would never broadcast: 0 against 6·299)
    x0 = np.array([[100.0, 12.0]] + [[100.0 - 20.0 * i, 12.0] for i in range(1, 7)])
    res = simulate(bd6, paper_design, trigger=StaticTrigger(0.0), initial_state=x0, steps=300)
    assert res.triggers.all() and res.counts.sum() == 6 * 299
    assert not res.tracking_errors.any()  # the formation is kept exactly
    ref = simulate_reference(bd6, paper_design.K, x0, trigger=StaticTrigger(0.0), steps=300)
    np.testing.assert_array_equal(res.triggers, ref["triggers"])
    batch = simulate_batch(
        bd6, paper_design, trigger=StaticTrigger(0.0), initial_state=x0, scenarios=3, steps=300
    )
    assert (batch.counts == 299).all()


def test_gains_of_another_platoon_size_are_a_typed_error(paper_design):
    # issue 16.3: a design for 6 followers on a 5-follower topology, like a sampling-time
    # mismatch, is refused; the bare gain array may be used on any size
    five = Topology.bidirectional(5)
    with pytest.raises(TopologyError, match="designed for a platoon of 6 followers"):
        simulate(five, paper_design, trigger=StaticTrigger(1e-3), steps=5)
    with pytest.raises(TopologyError, match="designed for a platoon of 6 followers"):
        simulate_batch(five, paper_design, trigger=StaticTrigger(1e-3), scenarios=2, steps=5)
    assert simulate(five, paper_design.K, trigger=StaticTrigger(1e-3), steps=5).n == 5


def test_memory_is_estimated_before_allocating(bd6, paper_design):
    # issue 12.5: these used to die in numpy ("Unable to allocate …") or run for minutes
    trig = StaticTrigger(1e-3)
    with pytest.raises(ResourceLimitError, match=r"steps=1000000000000 .*GiB"):
        simulate(bd6, paper_design, trigger=trig, steps=10**12)
    with pytest.raises(ResourceLimitError, match=r"scenarios=1000000000 .*GiB"):
        simulate_batch(bd6, paper_design, trigger=trig, scenarios=10**9)
    with pytest.raises(ResourceLimitError, match=r"scenarios=1000000 × steps=1000000"):
        random_attack_masks(AttackBudget.paper_example1(), 10**6, 10**6)
    assert issubclass(ResourceLimitError, ValueError)


def test_envelope_of_the_wrong_kind_names_the_argument(bd6, paper_design):
    with pytest.raises(TypeError, match="envelope must be an Envelope"):
        simulate_batch(
            bd6, paper_design, trigger=StaticTrigger(1e-3), scenarios=2, steps=5, envelope="x"
        )


def test_tidy_tables_of_runs_and_batches(bd6, paper_design):
    pd = pytest.importorskip("pandas")
    seq = AttackSequence.reference(120)
    res = simulate(bd6, paper_design, trigger=DYN, attack=seq, steps=120)
    df = res.to_frame()
    assert len(df) == 121 * 7 and df.attrs["steps"] == 120
    one = df[(df.step == 40) & (df.vehicle == 4)].iloc[0]
    assert one.position == res.states[40, 4, 0] and one.velocity_error == res.velocity_errors[40, 3]
    assert bool(one.broadcast) == bool(res.triggers[40, 3]) and one.mu == res.mu[40, 3]
    assert df[df.vehicle == 0].broadcast.isna().all() and df[df.step == 120].affected.isna().all()
    wide = df[df.vehicle > 0].pivot(index="step", columns="vehicle", values="spacing_error")
    np.testing.assert_array_equal(wide.to_numpy(), res.spacing_errors)
    assert isinstance(df, pd.DataFrame)
    batch = simulate_batch(bd6, paper_design, trigger=StaticTrigger(1e-3), scenarios=4, steps=60)
    bf = batch.to_frame()
    assert len(bf) == 4 and (bf.count_6 == batch.counts[:, 5]).all()
    np.testing.assert_array_equal(bf.consensus_first, batch.consensus_first)
