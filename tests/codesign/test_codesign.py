"""co_design: the certificate decides, the simulator ranks; typed errors; JSON round trip."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from platoon_design import AttackBudget, BandwidthLimits, GainAttack, PlatoonModel, Topology
from platoon_design.attacks import AttackSequence, DwellTime
from platoon_design.codesign import CoDesign, co_design
from platoon_design.errors import InfeasibleDesignError, InfeasibleLimitsError
from platoon_design.simulation import (
    StaticTrigger,
    random_initial_state,
    simulate,
    simulate_batch,
)
from platoon_design.simulation.batch import Envelope, random_attack_masks
from platoon_design.triggering.modal import (
    mode_sigma_limit,
    recheck_modal,
    worst_initial_state,
)

SWITCHED = Topology.from_edges(6, [(0, 1), (0, 2), (0, 3), (1, 4), (2, 5), (3, 6)])
K0 = np.array([[0.267, 1.369]])


@pytest.fixture(scope="module")
def fixed():
    return co_design(
        SWITCHED,
        attack=GainAttack(),
        budget=AttackSequence.reference(),
        objective="max_sigma",
        gain=K0,
    )


def test_fixed_gain_max_sigma(fixed):
    d = fixed
    assert d.required_budget == pytest.approx(0.12)
    assert d.covered and d.budget > 0.12 and d.sigma > 0
    # the closed form (KYP) bounds every certified σ from above
    assert d.sigma <= float(mode_sigma_limit(K0, SWITCHED.eigenvalues).min())
    r = recheck_modal(d.certificate, SWITCHED, samples=2000, rng=3)
    assert r["kron_decay_max_eig"] < 0 and r["kron_growth_max_eig"] < 0
    # broadcasts were measured by simulate at the certified σ
    run = simulate(SWITCHED, K0, trigger=StaticTrigger(d.sigma), steps=500)
    assert d.broadcasts["no_attack"] == pytest.approx(run.average_count)


def test_batch_of_admissible_attacks_and_the_check_can_fail(fixed):
    d = fixed
    b = AttackBudget.paper_example1()  # τ₀ = 0.12 < certified budget
    assert b.affected_fraction(0.0) < d.budget
    masks = random_attack_masks(b, 500, 1000, 7)
    x0 = random_initial_state(6, 7, scenarios=1000)
    x0[np.flatnonzero(~masks[:, 0])[:20]] = worst_initial_state(d.certificate, SWITCHED)
    kw = dict(trigger=StaticTrigger(d.sigma), attack=(masks, GainAttack()), initial_state=x0)
    ok = simulate_batch(SWITCHED, d.K, envelope=d.envelope(), **kw)
    assert ok.num_violating == 0
    c = d.certificate
    # contraction attained on the first step from the worst state (e = 0): an envelope 1 %
    # below it must be refuted by the runs that start there
    A, B = PlatoonModel().A, PlatoonModel().B
    lam = np.linalg.eigvalsh(SWITCHED.H)
    rho0 = max(
        np.linalg.eigvals(
            np.linalg.solve(Pj, (A - l * B @ d.K).T @ Pj @ (A - l * B @ d.K))
        ).real.max()
        for l, Pj in zip(lam, c.P_modes, strict=True)
    )
    assert rho0 <= 1 - c.alpha
    optimistic = Envelope(
        c.P, 1 - rho0 / 1.01, c.gamma, gain_attack=GainAttack(), trigger=StaticTrigger(d.sigma)
    )
    bad = simulate_batch(SWITCHED, d.K, envelope=optimistic, **kw)
    assert bad.num_violating > 0


def test_min_broadcasts_ranks_certified_designs():
    gains = [[0.267, 1.369], [0.0636, 1.03], [1.06, 1.369]]
    d = co_design(SWITCHED, attack=GainAttack(), budget=DwellTime(12, 88), gain=gains, candidates=2)
    assert d.covered
    ranking = d.search["ranking"]
    assert len(ranking) == d.search["certified"] >= 1
    means = [np.mean(list(r["broadcasts"].values())) for r in ranking]
    assert means[0] == pytest.approx(np.mean(list(d.broadcasts.values())))
    assert all(means[0] <= m + 1e-12 for m in means)


def test_max_budget_at_a_required_sigma():
    d = co_design(SWITCHED, attack=GainAttack(), objective="max_budget", gain=K0, min_sigma=1e-3)
    assert d.sigma == pytest.approx(1e-3)
    assert d.budget > 0


def test_limits_search_and_errors():
    with pytest.raises(InfeasibleLimitsError):
        co_design(BandwidthLimits(1, max_degree=1), n=4, attack=None)
    bd = Topology.bidirectional(6)
    with pytest.raises(InfeasibleDesignError) as info:
        co_design(bd, attack=GainAttack(), budget=0.12, gain=[[0.125942, 2.525188]])
    assert info.value.condition == "required budget"
    assert "best certified budget" in str(info.value)
    with pytest.raises(ValueError, match="min_sigma"):
        co_design(bd, attack=None, min_sigma=-1.0)
    with pytest.raises(ValueError, match="n "):
        co_design(BandwidthLimits(3), attack=None)
    with pytest.raises(TypeError, match="topology_or_limits"):
        co_design("BD", attack=None)


def test_json_round_trip(fixed):
    d2 = CoDesign.from_dict(json.loads(json.dumps(fixed.to_dict())))
    assert d2 == fixed
    assert repr(d2).startswith("CoDesign(objective='max_sigma'")
    assert all(math.isfinite(v) for v in fixed.consensus_time.values())


def test_dynamic_scheme_keeps_the_budget_and_survives_a_batch():
    d = co_design(
        SWITCHED,
        attack=GainAttack(),
        budget=DwellTime(12, 88),
        gain=[[0.08392, 0.779]],
        scheme="dynamic",
    )
    assert d.covered
    tried = d.search["dynamic"]
    assert tried and all(t["budget"] > 0.12 for t in tried)
    if d.scheme == "dynamic":
        assert np.mean(list(d.broadcasts.values())) <= min(
            np.mean(list(r["broadcasts"].values())) for r in d.search["ranking"]
        )
    masks = random_attack_masks(AttackBudget.paper_example1(), 500, 300, 3)
    res = simulate_batch(
        SWITCHED, d.K, trigger=d.trigger, attack=(masks, GainAttack()), envelope=d.envelope(), rng=3
    )
    assert res.num_violating == 0
    assert CoDesign.from_dict(json.loads(json.dumps(d.to_dict()))) == d


def test_comparison_rows(fixed):
    from platoon_design.codesign import comparison, format_rows

    rows = comparison(6, 3, design=fixed)
    by = {r["design"][:4]: r for r in rows}
    assert not by["(a) "]["certified"]
    assert by["(b') "[:4]]["sigma"] > by["(b) "]["sigma"]  # mode-dependent V certifies more
    assert by["(b) "]["covers_reference"] is False
    assert by["(c) "]["covers_reference"] is True
    assert by["(c) "]["sigma"] == fixed.certificate.sigma
    assert "co-design" in format_rows(rows)
    # both consensus rules, re-simulated here for the co-design row
    c = by["(c) "]
    r = simulate(
        fixed.topology, np.array([c["K"]]), trigger=StaticTrigger(c["sigma"]),
        attack=(AttackSequence.reference(500), GainAttack()), steps=500,
    )  # fmt: skip
    assert c["consensus_attack"] == pytest.approx(r.consensus_time(), nan_ok=True)
    assert c["consensus_attack_stays"] == pytest.approx(r.consensus_time(rule="stays"), nan_ok=True)
    assert not c["consensus_attack_stays"] < c["consensus_attack"]
