"""The average family (tolerance.average, Assumptions 2-3): certificate, search, replays."""

from __future__ import annotations

import numpy as np
import pytest

from platoon_design.attacks import AttackBudget, AttackSequence
from platoon_design.tolerance._loops import modal_loops
from platoon_design.tolerance.automata import bucket_lattice
from platoon_design.tolerance.search import (
    exact_min_tau0,
    make_counterexample,
    strongest_average,
)

from ._reference import KV_ATTACK, full_loop, rho, word_map


def test_paper_average_class_is_certified(paper_average):
    res = paper_average
    assert res.status == "certified"
    assert res.certified_budget >= 0.12
    assert res.falsified_budget > res.certified_budget
    for cert in res.certificates:
        assert cert.family == "average" and cert.valid and cert.rate < 0
        np.testing.assert_allclose(cert.verify(), cert.contraction, rtol=1e-10)


def test_average_counterexample_is_admissible_and_replays(paper_average):
    res = paper_average
    ce = res.counterexamples[0]
    budget = AttackBudget(**res.falsified_class)
    assert ce.sequence.satisfies(budget)
    # and it needs (almost) that much: 1% less tau0 is violated
    tighter = AttackBudget(budget.zeta0, budget.tau0 * 0.99, budget.F0, budget.f0)
    assert not ce.sequence.satisfies(tighter)
    rep = ce.replay()
    assert rep.diverges() and rep.max_rel_deviation < 1e-8


def test_average_search_finds_nothing_at_certified_budget(paper_average):
    res = paper_average
    lo = modal_loops(res.topology, res.model, res.K, np.array([[res.K[0, 0], KV_ATTACK]]))
    cert_budget = AttackBudget(**res.certified_class)
    assert strongest_average(lo, cert_budget, 0.2, max_attack=400, max_gap=1000) is None
    assert (
        strongest_average(lo, AttackBudget.paper_example1(), 0.2, max_attack=400, max_gap=1000)
        is None
    )


def test_average_certificate_bound_along_random_admissible_schedules(paper_average):
    """V(x_n) ≤ ρ₁^{2n}(κ/ρ₁)^{2ℓ}V(x₀) along random admissible schedules (the claim)."""
    res = paper_average
    cert = min(res.certificates, key=lambda c: -c.rate)  # the tightest mode
    budget = AttackBudget(**{k: cert.klass[k] for k in ("zeta0", "tau0", "F0", "f0")})
    lat = bucket_lattice(budget.tau0, budget.zeta0 / 0.2, 400)
    assert lat["a"] == cert.klass["a"] and lat["u"] == cert.klass["u"]
    idx = {name: i for i, name in enumerate(cert.nodes)}
    rho1, kap = cert.step_factor, cert.launch_factor
    rng = np.random.default_rng(7)
    for seed in range(4):
        seq = AttackSequence.random(budget, 1500, rng=seed, intensity=8.0)
        assert seq.satisfies(budget)
        x = rng.standard_normal(2)
        level, mode = 0, "S"
        btrue = 0.0
        v0 = x @ cert.P[idx["b0S"]] @ x
        launches = 0
        for t, m in enumerate(seq.mask):
            if m:
                launches += mode == "S"
                level, mode = level + lat["u"], "A"
                btrue += 1 - budget.tau0
                x = cert.G @ x
            else:
                level, mode = max(0, level - lat["a"]), "S"
                btrue = max(0.0, btrue - budget.tau0)
                x = cert.S @ x
            assert level * lat["h"] <= btrue + 1e-9  # the lattice never exceeds the bucket
            v = x @ cert.P[idx[f"b{level}{mode}"]] @ x
            bound = rho1 ** (2 * (t + 1)) * (kap / rho1) ** (2 * max(0, launches)) * v0
            assert v <= bound * (1 + 1e-9)


def test_paper_affected_budget_class_is_falsified(bd6):
    """Theorem 1's class (affected fraction 0.14, slack ζ₀ + Δ*F₀) holds a diverging schedule."""
    topo, gd = bd6
    b = AttackBudget.paper_example1()
    affected = AttackBudget(b.zeta0 + 0.4 * b.F0, b.affected_fraction(0.4), b.F0, b.f0)
    assert affected.tau0 == pytest.approx(0.14)
    Kg = gd.K.copy()
    Kg[0, 1] = KV_ATTACK
    lo = modal_loops(topo, gd.model, gd.K, Kg)
    w = strongest_average(lo, affected, 0.2, max_attack=400, max_gap=1000)
    assert w is not None and w.rho > 1.0
    S, G = full_loop(topo, gd.K, KV_ATTACK)
    assert rho(word_map(S, G, w.episodes)) == pytest.approx(w.rho, rel=1e-9)
    ce = make_counterexample(
        "average",
        w,
        topology=topo,
        model=gd.model,
        K=gd.K,
        Kg=Kg,
        targets=None,
        eigenvalue=lo.lambdas[w.block],
        within=affected.to_dict(),
    )
    assert ce.sequence.satisfies(affected)
    assert exact_min_tau0(w.episodes, affected, 0.2) <= 0.14 + 1e-12
    assert ce.replay().diverges()
