"""The dwell-time family (tolerance.dwell): certificates, worst cases, replays."""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest

from platoon_design import Topology, design_gains
from platoon_design.attacks import AttackSequence, GainAttack
from platoon_design.gains.synthesis import spectral_radius as synth_rho
from platoon_design.tolerance import (
    Counterexample,
    DwellTime,
    EpisodeCertificate,
    attack_tolerance,
)
from platoon_design.tolerance._loops import modal_loops
from platoon_design.tolerance.certificates import recheck
from platoon_design.tolerance.search import (
    search_dwell,
)

from ._reference import KV_ATTACK, _fields, full_loop, rho, word_map


def test_dwell_class_from_reference_and_contains():
    c = DwellTime.from_sequence(AttackSequence.reference())
    assert (c.max_attack, c.min_gap) == (12, 88)
    assert c.fraction == pytest.approx(0.12, abs=1e-15)
    assert c.contains(AttackSequence.reference())
    assert not DwellTime(11, 88).contains(AttackSequence.reference())
    assert not DwellTime(12, 89).contains(AttackSequence.reference())
    assert DwellTime.from_dict(json.loads(json.dumps(c.to_dict()))) == c
    with pytest.raises(ValueError, match="min_gap"):
        DwellTime(12, 0)
    with pytest.raises(TypeError, match="max_attack"):
        DwellTime(1.5, 3)
    with pytest.raises(ValueError, match="at least two attacks"):
        DwellTime.from_sequence(AttackSequence(((0, 5),), 50))


def test_paper_dwell_certifies_far_more_than_one_step(paper_dwell, bd6):
    topo, gd = bd6
    res = paper_dwell
    assert res.status == "certified"
    assert res.method == "modal"
    # the one-step limit from synthesis' own spectral radius (independent closed form)
    rs = synth_rho(topo, gd.model, gd.K)
    rg = synth_rho(topo, gd.model, gd.K, gain_offset=KV_ATTACK - gd.kv)
    limit = math.log(1 / rs**2) / (math.log(1 / rs**2) + math.log(rg**2))
    assert res.one_step_limit == pytest.approx(limit, rel=1e-9)
    assert limit == pytest.approx(0.0267, abs=5e-5)  # notes, section 3
    assert res.one_step_budget <= limit + 1e-12
    assert res.one_step_budget >= 0.0263 - 1e-4  # the common-P S-procedure value (notes)
    # acceptance: strictly more attacked time than the one-step certificate (0.0263)
    assert res.certified_budget > 0.0263
    assert res.certified_budget > 5 * res.one_step_budget


def test_paper_dwell_bracket_closes_and_matches_brute_force(paper_dwell, bd6):
    topo, gd = bd6
    res = paper_dwell
    gc = res.certified_class["min_gap"]
    gf = res.falsified_class["min_gap"]
    assert res.certified_class["max_attack"] == res.falsified_class["max_attack"] == 12
    assert gf < gc
    assert res.ratio <= 2.0  # acceptance: within a factor of 2 (measured: one step apart)
    assert res.gap == pytest.approx(12 / (12 + gf) - 12 / (12 + gc))
    S, G = full_loop(topo, gd.K, KV_ATTACK)
    # brute force, independent maps: the falsified class holds a diverging schedule ...
    assert rho(word_map(S, G, [(12, gf)])) > 1.0
    # ... and no periodic word of one or two episodes of the certified class diverges
    for L1, L2 in itertools.product(range(1, 13), repeat=2):
        for g1, g2 in itertools.product((gc, gc + 1), repeat=2):
            assert rho(word_map(S, G, [(L1, g1), (L2, g2)])) < 1.0


def test_paper_dwell_search_finds_nothing_below_certified_budget(paper_dwell):
    res = paper_dwell
    lo = modal_loops(res.topology, res.model, res.K, np.array([[res.K[0, 0], KV_ATTACK]]))
    gc = res.certified_class["min_gap"]
    for g in (gc, gc + 1, gc + 7, 88):
        w = search_dwell(lo, 12, g, episodes=3, beam=64, extra_gap=3)
        assert w.rho < 1.0, (g, w)
    w = search_dwell(lo, 12, gc - 1, episodes=3, beam=64, extra_gap=3)
    assert w.rho > 1.0


def test_paper_dwell_certificates_recheck_and_are_tight(paper_dwell):
    res = paper_dwell
    gc = res.certified_class["min_gap"]
    assert len(res.certificates) == 6
    for cert in res.certificates:
        assert isinstance(cert, EpisodeCertificate)
        assert cert.valid and cert.margin > 1e-9
        np.testing.assert_allclose(cert.verify(), cert.contraction, rtol=1e-10)
        assert cert.klass["min_gap"] <= gc
    worst = max(res.certificates, key=lambda c: c.klass["min_gap"])
    assert worst.klass["min_gap"] == gc
    # the same node matrices with the chain S^(gc-1): must fail (a counterexample exists)
    e = list(worst.edges)
    shorter = [(s, d, k, (gc - 1) if n == gc else n, lch) for s, d, k, n, lch in e]
    probe = EpisodeCertificate(**{**_fields(worst), "edges": tuple(shorter)})
    assert np.max(recheck(probe)) >= 1.0


def test_dwell_certificate_contracts_along_random_schedules(paper_dwell):
    """The certificate's claim, checked along random schedules of the certified class."""
    res = paper_dwell
    cert = max(res.certificates, key=lambda c: c.klass["min_gap"])
    a, g = cert.klass["max_attack"], cert.klass["min_gap"]
    idx = {name: i for i, name in enumerate(cert.nodes)}
    P = cert.P
    rng = np.random.default_rng(1)
    Sg = np.linalg.matrix_power(cert.S, g)
    for _ in range(20):
        x = rng.standard_normal(2)
        node = idx["r0"]
        v = x @ P[node] @ x
        for _ep in range(15):
            wait = int(rng.integers(0, 5))
            for _ in range(wait):  # extra safe steps at the ready node
                x = cert.S @ x
                v_new = x @ P[node] @ x
                assert v_new <= v * (1 + 1e-12)
                v = v_new
            L = int(rng.integers(1, a + 1))
            for k in range(1, L + 1):
                x = cert.G @ x
                node = idx[f"a{k}"]
                v_new = x @ P[node] @ x
                assert v_new <= v * (1 + 1e-12)
                v = v_new
            x = Sg @ x
            node = idx["r0"]
            v_new = x @ P[node] @ x
            assert v_new <= v * (1 + 1e-12)
            v = v_new


def test_paper_dwell_counterexample_replays_in_simulate(paper_dwell):
    (ce,) = paper_dwell.counterexamples
    assert isinstance(ce, Counterexample)
    assert ce.kind == "exact" and ce.spectral_radius > 1.0
    gf = paper_dwell.falsified_class["min_gap"]
    assert DwellTime(12, gf).contains(ce.sequence)
    assert not DwellTime(12, gf + 1).contains(ce.sequence)
    assert ce.sequence.steps == ce.period * ce.periods
    rep = ce.replay()
    assert rep.max_rel_deviation < 1e-8
    assert rep.diverges()
    assert rep.growth == pytest.approx(ce.growth, rel=1e-8)
    assert rep.rate == pytest.approx(ce.spectral_radius, rel=1e-6)
    # JSON round trip keeps it replayable
    ce2 = Counterexample.from_dict(json.loads(json.dumps(ce.to_dict())))
    assert ce2.sequence == ce.sequence and ce2.replay(steps=10 * ce.period).diverges()


@pytest.mark.parametrize(
    "topo",
    [Topology.bidirectional(3), Topology.bidirectional_leader(4), Topology.bidirectional(6)],
    ids=["BD3", "BDL4", "BD6"],
)
def test_dwell_bracket_across_topologies(topo):
    gd = design_gains(topo, xi=0.98**0.5)
    res = attack_tolerance(gd, attack=DwellTime(12, 88), one_step=False)
    assert res.certified_budget is not None
    S, G = full_loop(topo, gd.K, KV_ATTACK)
    gc = res.certified_class["min_gap"]
    for L in range(1, 13):
        assert rho(word_map(S, G, [(L, gc)])) < 1.0
    if res.falsified_class is not None:
        gf = res.falsified_class["min_gap"]
        assert gf < gc
        ce = res.counterexamples[0]
        assert rho(word_map(S, G, ce.word)) > 1.0
        assert ce.replay().diverges()
        assert res.ratio <= 2.0


def test_full_method_agrees_with_modal_when_all_attacked(bd3):
    _, gd = bd3
    a = attack_tolerance(gd, attack=DwellTime(12, 88), one_step=False)
    b = attack_tolerance(gd, attack=DwellTime(12, 88), method="full", one_step=False)
    assert b.method == "full" and len(b.certificates) == 1
    assert a.certified_class == b.certified_class
    assert a.falsified_class == b.falsified_class


def test_subset_targets_use_full_loop_and_replay(bd3):
    topo, gd = bd3
    ga = GainAttack(targets=(2, 3))
    res = attack_tolerance(gd, attack=(DwellTime(12, 88), ga), one_step=False)
    assert res.method == "full" and res.targets == (2, 3)
    S, G = full_loop(topo, gd.K, KV_ATTACK, targets=(2, 3))
    gc = res.certified_class["min_gap"]
    for L in range(1, 13):
        assert rho(word_map(S, G, [(L, gc)])) < 1.0
    for ce in res.counterexamples:
        assert ce.targets == (2, 3)
        assert rho(word_map(S, G, ce.word)) > 1.0
        assert ce.replay().diverges()
    with pytest.raises(ValueError, match="does not decouple"):
        attack_tolerance(gd, attack=(DwellTime(12, 88), ga), method="modal")


def test_event_triggered_dwell_certificate(bd3):
    _, gd = bd3
    base = attack_tolerance(gd, attack=DwellTime(12, 88), one_step=False)
    res = attack_tolerance(gd, 1e-6, attack=DwellTime(12, 88), one_step=False)
    assert res.sigma == 1e-6
    # the class of trigger errors grows with sigma: never a smaller certified gap
    assert res.certified_class["min_gap"] >= base.certified_class["min_gap"]
    for cert in res.certificates:
        assert cert.valid and cert.multipliers is not None
        np.testing.assert_allclose(cert.verify(), cert.contraction, rtol=1e-8)
    for ce in res.counterexamples:
        assert ce.kind == "simulated" and ce.sigma == 1e-6
        rep = ce.replay()
        assert rep.max_rel_deviation < 1e-12 and rep.diverges()


def test_event_triggered_full_form_per_vehicle_multipliers(bd3):
    _, gd = bd3
    modal = attack_tolerance(gd, 1e-6, attack=DwellTime(12, 88), one_step=False)
    full = attack_tolerance(gd, 1e-6, attack=DwellTime(12, 88), method="full", one_step=False)
    (cert,) = full.certificates
    assert cert.method == "full" and cert.valid
    # one multiplier per vehicle and step on the lifted edges
    longest = max(e[3] for e in cert.edges)
    assert cert.multipliers.shape == (len(cert.edges), 3 * longest)
    np.testing.assert_allclose(cert.verify(), cert.contraction, rtol=1e-8)
    # per-vehicle rules are at least as strong as their aggregate: never a larger gap
    assert full.certified_class["min_gap"] <= modal.certified_class["min_gap"]
