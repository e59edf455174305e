"""simulate_batch(): random admissible attacks, agreement with single runs, certified envelopes."""

from __future__ import annotations

import json

import cvxpy as cp
import numpy as np
import pytest
import scipy.linalg

from platoon_design import AttackBudget, AttackSequence, GainAttack, PlatoonModel, Topology
from platoon_design.simulation import (
    BatchResult,
    DynamicTrigger,
    Envelope,
    PeriodicTrigger,
    StaticTrigger,
    TopologySwitch,
    masks_satisfy,
    random_attack_masks,
    random_initial_state,
    simulate,
    simulate_batch,
)
from platoon_design.simulation import batch as sim_batch
from platoon_design.simulation.batch import masks_tightest

MODEL = PlatoonModel(0.2)
BUDGET = AttackBudget.paper_example1()


# ----------------------------------------------------------------------------- attack masks
@pytest.mark.parametrize(
    "budget",
    [
        BUDGET,
        AttackBudget(zeta0=1.0, tau0=0.3, F0=2.0, f0=0.2),
        AttackBudget(zeta0=0.2, tau0=0.05, F0=1.0, f0=0.01),
    ],
    ids=["paper", "dense", "tight"],
)
def test_random_masks_are_admissible_and_use_the_budget(budget):
    masks = random_attack_masks(budget, 500, 400, 11, intensity=3.0)
    assert masks.shape == (400, 500) and masks.dtype == bool
    assert masks_satisfy(masks, budget).all()
    zeta, F = masks_tightest(masks, budget)
    # independent scalar implementation (AttackSequence) on a subset
    for b in range(0, 400, 23):
        seq = AttackSequence.from_mask(masks[b])
        assert seq.satisfies(budget)
        assert zeta[b] == pytest.approx(seq.tightest(tau0=budget.tau0), abs=1e-9)
        assert F[b] == pytest.approx(seq.tightest(f0=budget.f0), abs=1e-9)
    # the generator is not trivially timid: some sequence comes close to a limit
    assert masks.any()
    assert max(zeta.max() / max(budget.zeta0, 1e-12), F.max() / budget.F0) > 0.8


def test_mask_checker_rejects_violations():
    long_attack = np.zeros(500, bool)
    long_attack[100:200] = True  # 20 s ≫ ζ0 + τ0·20 s
    bursts = np.zeros(500, bool)
    bursts[0:30:2] = True  # 15 launches in 6 s ≫ F0 + f0·6
    ok = AttackSequence.reference().mask
    res = masks_satisfy(np.stack([long_attack, bursts, ok]), BUDGET)
    np.testing.assert_array_equal(res, [False, False, True])
    zeta, F = masks_tightest(np.stack([long_attack, bursts]), BUDGET)
    assert zeta[0] == pytest.approx(AttackSequence.from_mask(long_attack).tightest(tau0=0.12))
    assert F[1] == pytest.approx(AttackSequence.from_mask(bursts).tightest(f0=0.05))


# ----------------------------------------------------------------------------- agreement
@pytest.mark.parametrize(
    "trigger, hold, control",
    [
        (StaticTrigger(1e-3), "predictor", "every_step"),
        (StaticTrigger(1e-3), "zoh", "held"),
        (DynamicTrigger(1e-3, 0.1, 0.6, 90.0, 20.0), "predictor", "every_step"),
        (DynamicTrigger(1e-3, 0.1, 0.6, 90.0, 20.0), "predictor", "held"),
        (PeriodicTrigger(), "predictor", "every_step"),
    ],
    ids=["static", "static-zoh-held", "dynamic", "dynamic-held", "periodic"],
)
def test_batch_scenarios_equal_single_runs(monkeypatch, bd6, paper_design, trigger, hold, control):
    monkeypatch.setattr(sim_batch, "_BATCH_CHUNK", 7)  # several chunks, a ragged last one
    B, steps = 17, 300
    masks = random_attack_masks(BUDGET, steps, B, 3, intensity=2.0)
    x0 = random_initial_state(6, 4, scenarios=B)
    gain = GainAttack(targets=(2, 3, 6))
    res = simulate_batch(
        bd6,
        paper_design,
        trigger=trigger,
        attack=(masks, gain),
        steps=steps,
        initial_state=x0,
        hold=hold,
        control=control,
    )
    assert res.scenarios == B and res.counts.shape == (B, 6)
    for b in (0, 6, 7, 16):
        one = simulate(
            bd6,
            paper_design,
            trigger=trigger,
            attack=(AttackSequence.from_mask(masks[b]), gain),
            steps=steps,
            initial_state=x0[b],
            hold=hold,
            control=control,
        )
        np.testing.assert_array_equal(res.counts[b], one.counts)
        np.testing.assert_allclose(res.consensus_first[b], one.consensus_time(), equal_nan=True)
        np.testing.assert_allclose(
            res.consensus_stays[b], one.consensus_time(rule="stays"), equal_nan=True
        )
        assert res.delta_star[b] == pytest.approx(one.delta_star)
        assert res.affected_fraction[b] == pytest.approx(one.affected_any.mean())
        # a gemm over 7 columns rounds differently from one over 1 column; the held-input loops
        # do not converge (see tests/simulation/test_engine.py) and amplify that to ~1e-5 over 300 steps
        rel = 1e-3 if control == "held" else 1e-9
        assert res.final_error[b] == pytest.approx(np.abs(one.tracking_errors[-1]).max(), rel=rel)


def test_batch_json_round_trip_and_summary(bd6, paper_design):
    res = simulate_batch(
        bd6,
        paper_design,
        trigger=PeriodicTrigger(),
        attack=BUDGET,
        scenarios=12,
        steps=200,
        envelope=Envelope.from_gains(bd6, paper_design),
        rng=2,
    )
    back = BatchResult.from_dict(json.loads(json.dumps(res.to_dict())))
    assert back == res
    assert "scenarios with violations" in res.summary() and "BatchResult(scenarios=12" in repr(res)


# ----------------------------------------------------------------------------- envelopes
def test_envelope_from_gains_against_hard_limits(bd6, paper_design):
    env = Envelope.from_gains(bd6, paper_design)
    assert env.alpha == pytest.approx(paper_design.decay_rate, rel=1e-9)
    # notes §3: any quadratic certificate has α ≤ 1 − ρ(nominal)² and γ ≥ ρ(attacked)² − 1
    T, (kp, kv) = 0.2, paper_design.K.ravel()
    rho_nominal = max(  # dense eigenvalues of the full 2N×2N nominal loop (0.989972)
        abs(
            np.linalg.eigvals(
                np.kron(np.eye(6), [[1, T], [0, 1]]) - np.kron(bd6.H, [[0, 0], [T * kp, T * kv]])
            )
        )
    )
    assert env.alpha <= 1 - rho_nominal**2 + 1e-12
    assert env.gamma >= 1.4433**2 - 1 - 1e-3
    # a subset attack: growth on the full 2N×2N loop, checked by sampling
    sub = Envelope.from_gains(bd6, paper_design, GainAttack(targets=(5, 6)))
    rng = np.random.default_rng(0)
    Kg = paper_design.K.copy()
    M = np.kron(np.eye(6), MODEL.A) - np.kron(bd6.H, MODEL.B @ paper_design.K)
    for i in (4, 5):  # rows of vehicles 5, 6 use kv = 3.25
        Kg[0, 1] = 3.25
        M[2 * i : 2 * i + 2] = np.kron(np.eye(6)[i : i + 1], MODEL.A) - np.kron(
            bd6.H[i : i + 1], MODEL.B @ Kg
        )
    PP = np.kron(np.eye(6), paper_design.P)
    x = rng.standard_normal((12, 20000))
    ratios = np.einsum("ab,ab->b", M @ x, PP @ (M @ x)) / np.einsum("ab,ab->b", x, PP @ x)
    assert ratios.max() <= 1 + sub.gamma + 1e-9
    top = scipy.linalg.eigh(M.T @ PP @ M, PP, eigvals_only=True)[-1]  # LAPACK sygvd, second method
    assert top == pytest.approx(1 + sub.gamma, rel=1e-9)


@pytest.mark.parametrize("attacked", [False, True])
def test_envelope_is_attained_in_the_worst_direction(bd6, paper_design, attacked):
    """Starting on the worst eigen-direction, one step realises the certified factor exactly, so
    an envelope 1 % more optimistic is violated: the envelope check can fail."""
    env = Envelope.from_gains(bd6, paper_design)
    P, K = paper_design.P, paper_design.K.copy()
    if attacked:
        K[0, 1] = 3.25
    lam, vecs = np.linalg.eigh(bd6.H)
    best = None
    for k in (0, 5):
        Ml = MODEL.A - lam[k] * MODEL.B @ K
        w, W = scipy.linalg.eigh(Ml.T @ P @ Ml, P)
        if best is None or w[-1] > best[0]:
            best = (w[-1], np.kron(vecs[:, k], W[:, -1]).reshape(6, 2))
    factor, delta0 = best
    assert factor == pytest.approx(1 + env.gamma if attacked else 1 - env.alpha, rel=1e-9)
    d = np.zeros((6, 2))
    d[:, 0] = -20.0 * np.arange(1, 7)
    x0 = np.vstack([[0.0, 10.0], delta0 * 10 + [0.0, 10.0] + d])
    mask = np.zeros((1, 3), bool)
    mask[0, 0] = attacked
    kw = dict(trigger=PeriodicTrigger(), attack=mask, steps=3, initial_state=x0)
    ok = simulate_batch(bd6, paper_design, envelope=env, **kw)
    assert ok.num_violating == 0
    tighter = (
        Envelope(P, env.alpha, env.gamma / 1.01, source="optimistic")
        if attacked
        else Envelope(P, 1 - (1 - env.alpha) / 1.01, env.gamma, source="optimistic")
    )
    bad = simulate_batch(bd6, paper_design, envelope=tighter, **kw)
    assert bad.violations[0] >= 1


def test_no_scenario_leaves_the_periodic_envelope(bd6, paper_design):
    env = Envelope.from_gains(bd6, paper_design)
    res = simulate_batch(
        bd6,
        paper_design,
        trigger=PeriodicTrigger(),
        attack=BUDGET,
        scenarios=1000,
        envelope=env,
        rng=5,
    )
    assert masks_satisfy(res.attack_masks, BUDGET).all() and res.attack_masks.any()
    assert res.num_violating == 0
    assert res.max_ratio.max() <= 1 + 1e-9


def s_procedure_certificate(topology: Topology, K, sigma: float, kv_attacked: float, alpha: float):
    """Decay α and growth γ of V = δᵀPδ (P 2N×2N) under ‖e_i‖² ≤ σ‖q̂_i‖² for every i.

    ζ = [δ; e/√σ], δ⁺ = Fζ, q̂ = −(H⊗I)(δ + e). Find P ⪰ I, τ ≥ 0 with
    FᵀPF − (1−α)diag(P, 0) + Σ τ_i (G_iᵀG_i − E_iᵀE_i) ⪯ 0 (notes §3), then, for that P, the
    smallest γ with the attacked F. Both re-checked with numpy eigenvalues.
    """
    n = topology.n
    H = topology.H
    A, B = MODEL.A, MODEL.B
    s = np.sqrt(sigma)

    def F_of(Kx):
        BK = B @ np.asarray(Kx).reshape(1, 2)
        return np.hstack([np.kron(np.eye(n), A) - np.kron(H, BK), -s * np.kron(H, BK)])

    G = -np.hstack([np.kron(H, np.eye(2)), s * np.kron(H, np.eye(2))])
    sector = []
    for i in range(n):
        Gi = G[2 * i : 2 * i + 2]
        Ei = np.zeros((2, 4 * n))
        Ei[:, 2 * n + 2 * i : 2 * n + 2 * i + 2] = np.eye(2)
        sector.append(Gi.T @ Gi - Ei.T @ Ei)
    Z = np.zeros((2 * n, 2 * n))

    def lmi(F, P, factor, tau):
        blk = cp.bmat([[factor * P, Z], [Z, Z]])
        M = F.T @ P @ F - blk + sum(tau[i] * sector[i] for i in range(n))
        return 0.5 * (M + M.T)

    P = cp.Variable((2 * n, 2 * n), symmetric=True)
    tau = cp.Variable(n, nonneg=True)
    F = F_of(K)
    prob = cp.Problem(
        cp.Minimize(cp.trace(P)),
        [P >> np.eye(2 * n), lmi(F, P, 1 - alpha, tau) << -1e-7 * np.eye(4 * n)],
    )
    prob.solve(solver="CLARABEL")
    assert prob.status == "optimal", prob.status
    Pv, tv = 0.5 * (P.value + P.value.T), tau.value

    def check(Fx, factor, t):
        M = (
            Fx.T @ Pv @ Fx
            - np.block([[factor * Pv, Z], [Z, Z]])
            + sum(t[i] * sector[i] for i in range(n))
        )
        return np.linalg.eigvalsh(0.5 * (M + M.T))[-1]

    assert check(F, 1 - alpha, tv) <= 0 and np.all(tv >= 0)
    Kg = np.array([[K[0, 0], kv_attacked]])
    Fg = F_of(Kg)
    g = cp.Variable()
    t2 = cp.Variable(n, nonneg=True)
    Mg = (
        Fg.T @ Pv @ Fg
        - cp.bmat([[(1 + g) * Pv, Z], [Z, Z]])
        + sum(t2[i] * sector[i] for i in range(n))
    )
    prob2 = cp.Problem(cp.Minimize(g), [0.5 * (Mg + Mg.T) << -1e-7 * np.eye(4 * n)])
    prob2.solve(solver="CLARABEL")
    assert prob2.status == "optimal", prob2.status
    gamma = float(g.value)
    assert check(Fg, 1 + gamma, t2.value) <= 0
    return Pv, gamma


def test_no_scenario_leaves_the_static_trigger_envelope(bd6, paper_design):
    """σ > 0: the certificate needs ‖e_i‖² ≤ σ‖q̂_i‖² with the values that drive the loop, which
    is what the simulator's consistent broadcast decision guarantees."""
    sigma, alpha = 1e-4, 0.002
    P, gamma = s_procedure_certificate(bd6, paper_design.K, sigma, 3.25, alpha)
    env = Envelope(P, alpha, gamma, source="S-procedure (test)")
    res = simulate_batch(
        bd6,
        paper_design,
        trigger=StaticTrigger(sigma),
        attack=BUDGET,
        scenarios=1000,
        envelope=env,
        rng=8,
    )
    assert res.attack_masks.any() and res.counts.mean() < 0.9 * 499  # really event-triggered
    assert res.num_violating == 0
    assert res.max_ratio.max() <= 1 + 1e-9
    # with a threshold 100 times larger than certified the bound no longer holds
    loose = simulate_batch(
        bd6,
        paper_design,
        trigger=StaticTrigger(100 * sigma),
        attack=BUDGET,
        scenarios=200,
        envelope=env,
        rng=8,
    )
    assert loose.num_violating > 0


# ----------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        ({"attack": BUDGET}, ValueError, "scenarios is required"),
        ({"attack": np.zeros((4, 499), bool)}, ValueError, "attack masks must have shape"),
        ({"attack": np.zeros((4, 500))}, TypeError, "boolean array"),
        ({"attack": np.zeros((4, 500), bool), "scenarios": 5}, ValueError, "scenarios=5 but 4"),
        ({"attack": [AttackSequence.reference(steps=100)]}, ValueError, "cover fewer than"),
        (
            {"scenarios": 3, "initial_state": np.zeros((4, 7, 2))},
            ValueError,
            "initial_state must have shape",
        ),
        ({}, ValueError, "scenarios is required"),
        ({"scenarios": 0}, ValueError, "scenarios must be >= 1"),
        (
            {"scenarios": 2, "envelope": Envelope(np.eye(4), 0.01, 1.0)},
            ValueError,
            "envelope.P must be",
        ),
        ({"scenarios": 2, "envelope": object()}, TypeError, "no certificate matrix P"),
        ({"scenarios": 2, "consensus_tol": 0.0}, ValueError, "consensus_tol must be > 0"),
        (
            {
                "scenarios": 2,
                "envelope": Envelope(np.eye(2), 0.01, 1.0),
                "switch": TopologySwitch(10, Topology.bidirectional(6)),
            },
            ValueError,
            "envelope or switch",
        ),
    ],
)
def test_batch_bad_inputs(bd6, paper_design, kwargs, exc, match):
    with pytest.raises(exc, match=match):
        simulate_batch(bd6, paper_design, trigger=StaticTrigger(1e-3), **kwargs)


def test_envelope_bad_inputs():
    with pytest.raises(ValueError, match="alpha must be < 1"):
        Envelope(np.eye(2), 1.0, 0.5)
    with pytest.raises(ValueError, match="positive definite"):
        Envelope(-np.eye(2), 0.1, 0.5)
    with pytest.raises(ValueError, match="gamma must be > -1"):
        Envelope(np.eye(2), 0.1, -1.0)


def test_envelope_refuses_runs_it_does_not_certify(bd6, paper_design):
    env = Envelope.from_gains(bd6, paper_design)  # broadcasts every step, kv = 3.25 on all
    kw = dict(attack=BUDGET, scenarios=3, steps=50, rng=0, envelope=env)
    assert simulate_batch(bd6, paper_design, trigger=StaticTrigger(0.0), **kw).num_violating == 0
    with pytest.raises(ValueError, match="certifies trigger"):
        simulate_batch(bd6, paper_design, trigger=StaticTrigger(1e-3), **kw)
    with pytest.raises(ValueError, match="control='every_step'"):
        simulate_batch(bd6, paper_design, trigger=PeriodicTrigger(), control="held", **kw)
    other = dict(kw, attack=(BUDGET, GainAttack(targets=(1, 2))))
    with pytest.raises(ValueError, match="growth is certified for"):
        simulate_batch(bd6, paper_design, trigger=PeriodicTrigger(), **other)
    no_growth = dict(kw, envelope=Envelope(paper_design.P, 0.01, None))
    with pytest.raises(ValueError, match="gamma=None"):
        simulate_batch(bd6, paper_design, trigger=PeriodicTrigger(), **no_growth)
    with_mu = dict(kw, envelope=Envelope(paper_design.P, 0.01, 1.0, mu_weight=1.0))
    with pytest.raises(ValueError, match="not dynamic"):
        simulate_batch(bd6, paper_design, trigger=PeriodicTrigger(), **with_mu)


# ----------------------------------------------------------------------------- triggering designs
@pytest.fixture(scope="module")
def certified(paper_design):
    """Rigorous designs of the triggering module (per-vehicle S-procedure, V = δᵀ(I⊗P)δ [+ Σμ])."""
    from platoon_design.triggering import design_triggering

    return {s: design_triggering(paper_design, scheme=s, sigma=1e-6) for s in ("static", "dynamic")}


@pytest.mark.parametrize("scheme", ["static", "dynamic"])
def test_no_scenario_leaves_a_certified_triggering_design(bd6, paper_design, certified, scheme):
    """Acceptance: 10³ random admissible attack sequences, the design passed as trigger and envelope."""
    design = certified[scheme]
    assert design.sound and design.gamma is not None
    res = simulate_batch(
        bd6, paper_design, trigger=design, attack=BUDGET, scenarios=1000, envelope=design, rng=21
    )
    assert masks_satisfy(res.attack_masks, BUDGET).all() and res.attack_masks.any()
    assert res.counts.mean() < 0.8 * 499  # the rule really saves broadcasts
    assert res.envelope.mu_weight == (1.0 if scheme == "dynamic" else 0.0)
    assert res.num_violating == 0
    assert res.max_ratio.max() <= 1 + 1e-9


def test_the_papers_published_rates_are_violated(bd6, paper_design):
    """The paper's α̃ and γ̃ (as published, sound=False) claim V shrinks even on attacked
    steps; the simulation shows V leaving that envelope."""
    from platoon_design.triggering import design_triggering

    design = design_triggering(paper_design, certificate="paper")
    env = Envelope.from_design(design)
    assert not env.certified and env.gamma < 0
    res = simulate_batch(
        bd6, paper_design, trigger=design, attack=BUDGET, scenarios=200, envelope=env, rng=21
    )
    assert res.num_violating > 0 and res.max_ratio.max() > 10.0
