"""Tests of platoon_design.tolerance: episode certificates, worst-case search, the bracket.

References used (independent of the module's code paths):
* the full 2N closed loop built here from ``Topology.H`` with numpy ``kron`` and
  ``matrix_power`` (the module uses modal 2×2 blocks and its own full builder);
* ``synthesis.spectral_radius`` for the one-step limit;
* the simulator (``simulate``) for every counterexample;
* brute force over periodic words, and the certificates' own claims checked along random
  admissible schedules (node functions must contract edge by edge).
"""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest

from platoon_design import Topology, design_gains
from platoon_design.attacks import AttackBudget, AttackSequence, GainAttack
from platoon_design.synthesis import spectral_radius as synth_rho
from platoon_design.tolerance import (
    Counterexample,
    DwellTime,
    EpisodeCertificate,
    ToleranceResult,
    ToleranceSweep,
    attack_tolerance,
    one_step_budget,
    tolerance_sweep,
)
from platoon_design.tolerance._loops import full_maps, modal_loops
from platoon_design.tolerance.certificates import bucket_lattice, budget_automaton, recheck
from platoon_design.tolerance.search import (
    exact_min_tau0,
    make_counterexample,
    search_dwell,
    strongest_average,
)

KV_ATTACK = 3.25


# ---------------------------------------------------------------------------- helpers
def full_loop(topo: Topology, K, kv_att=None, targets=None):
    """Reference 2N maps from kron products (independent of the module's builder)."""
    n = topo.n
    T = 0.2
    A = np.array([[1.0, T], [0.0, 1.0]])
    B = np.array([[0.0], [T]])
    K = np.asarray(K, dtype=float).reshape(1, 2)
    S = np.kron(np.eye(n), A) - np.kron(topo.H, B @ K)
    if kv_att is None:
        return S
    Kg = K.copy()
    Kg[0, 1] = kv_att
    mask = np.ones(n) if targets is None else np.isin(np.arange(1, n + 1), targets) * 1.0
    D = np.diag(mask)
    G = (
        np.kron(np.eye(n), A)
        - np.kron(D @ topo.H, B @ Kg)
        - np.kron((np.eye(n) - D) @ topo.H, B @ K)
    )
    return S, G


def rho(M):
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def word_map(S, G, word):
    mp = np.linalg.matrix_power
    Phi = np.eye(S.shape[0])
    for L, j in word:
        Phi = mp(S, j) @ mp(G, L) @ Phi
    return Phi


@pytest.fixture(scope="module")
def bd6():
    topo = Topology.bidirectional(6)
    return topo, design_gains(topo, xi=0.98**0.5)


@pytest.fixture(scope="module")
def bd3():
    topo = Topology.bidirectional(3)
    return topo, design_gains(topo, xi=0.98**0.5)


@pytest.fixture(scope="module")
def paper_dwell(bd6):
    _, gd = bd6
    return attack_tolerance(gd, attack=AttackSequence.reference())


@pytest.fixture(scope="module")
def paper_average(bd6):
    _, gd = bd6
    return attack_tolerance(gd, attack=AttackBudget.paper_example1(), family="average")


# ---------------------------------------------------------------------------- classes, maps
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


@pytest.mark.parametrize("n", [3, 6])
def test_modal_blocks_are_the_spectrum_of_the_full_loop(n):
    topo = Topology.bidirectional(n)
    gd = design_gains(topo, xi=0.98**0.5)
    Kg = gd.K.copy()
    Kg[0, 1] = KV_ATTACK
    lo = modal_loops(topo, gd.model, gd.K, Kg)
    S_ref, G_ref = full_loop(topo, gd.K, KV_ATTACK)
    M, _ = full_maps(topo, gd.model, gd.K, Kg, np.ones(n, dtype=bool))
    np.testing.assert_allclose(M, G_ref, atol=1e-13)
    for blk, ref in ((lo.S, S_ref), (lo.G, G_ref)):
        ev = np.sort_complex(np.concatenate([np.linalg.eigvals(b) for b in blk]))
        np.testing.assert_allclose(ev, np.sort_complex(np.linalg.eigvals(ref)), atol=1e-9)


# ---------------------------------------------------------------------------- acceptance: dwell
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


def _fields(cert):
    return {f: getattr(cert, f) for f in cert.__dataclass_fields__}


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


def test_result_json_round_trip_and_plot(paper_dwell, tmp_path):
    res = paper_dwell
    back = ToleranceResult.from_dict(json.loads(json.dumps(res.to_dict())))
    assert back.to_dict() == res.to_dict()
    assert "certified" in repr(back) and "ratio" in repr(back)
    assert set(res.timings) == {"certificate", "search", "one_step"}
    import matplotlib

    matplotlib.use("Agg")
    ax = res.plot()
    ax.figure.savefig(tmp_path / "bracket.png")
    assert (tmp_path / "bracket.png").stat().st_size > 0


# ---------------------------------------------------------------------------- average family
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


def test_budget_automaton_lattice_is_exact_for_rational_tau0():
    aut = budget_automaton(3.0, 0.12, 0.2, max_levels=400)
    assert aut.info["tau_eff"] == pytest.approx(0.12, abs=1e-12)
    assert aut.info["a"] == 3 and aut.info["u"] == 22
    lat = bucket_lattice(0.12, 15.0, 150)  # fewer levels allowed: conservative 1/8
    assert lat["tau_eff"] == pytest.approx(0.125) and lat["tau_eff"] >= 0.12
    for tau, Z in ((0.005, 23.0), (0.3, 15.0), (0.9, 15.0)):  # always a valid coarse lattice
        lat = bucket_lattice(tau, Z, 200)
        assert lat["levels"] <= 200 and lat["tau_eff"] >= tau - 1e-15
        assert lat["a"] * lat["h"] >= tau - 1e-12 and lat["u"] * lat["h"] <= 1 - tau + 1e-12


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


# ---------------------------------------------------------------------------- other settings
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


def test_sweep_over_attacked_gain(bd3):
    _, gd = bd3
    sw = tolerance_sweep(gd, attack=DwellTime(12, 88), over="attacked_kv", values=[3.0, 3.25, 3.5])
    c = sw.certified
    assert np.all(np.diff(c) <= 1e-12)  # a stronger attack is never easier to tolerate
    back = ToleranceSweep.from_dict(json.loads(json.dumps(sw.to_dict())))
    np.testing.assert_allclose(back.certified, c)
    import matplotlib

    matplotlib.use("Agg")
    assert sw.plot() is not None


def test_one_step_budget_respects_spectral_limit(bd3):
    topo, gd = bd3
    r1, lim = one_step_budget(gd)
    rs = synth_rho(topo, gd.model, gd.K)
    rg = synth_rho(topo, gd.model, gd.K, gain_offset=KV_ATTACK - gd.kv)
    assert lim == pytest.approx(math.log(rs**-2) / (math.log(rs**-2) + math.log(rg**2)))
    assert 0 < r1 <= lim + 1e-12


# ---------------------------------------------------------------------------- bad input
def test_bad_input_is_named(bd3):
    _, gd = bd3
    ref = AttackSequence.reference()
    with pytest.raises(TypeError, match="gain_design"):
        attack_tolerance(gd.K, attack=ref)
    with pytest.raises(ValueError, match="family"):
        attack_tolerance(gd, attack=ref, family="dwel")
    with pytest.raises(TypeError, match="AttackBudget"):
        attack_tolerance(gd, attack=ref, family="average")
    with pytest.raises(TypeError, match="DwellTime or an AttackSequence"):
        attack_tolerance(gd, attack=AttackBudget.paper_example1())
    with pytest.raises(ValueError, match="triggering"):
        attack_tolerance(gd, -1e-3, attack=ref)
    with pytest.raises(ValueError, match="method"):
        attack_tolerance(gd, attack=ref, method="dense")
    with pytest.raises(ValueError, match="initial_state"):
        attack_tolerance(gd, attack=ref, initial_state=np.zeros((3, 2)))
    with pytest.raises(ValueError, match="targets name unknown"):
        attack_tolerance(gd, attack=(ref, GainAttack(targets=(7,))))
    with pytest.raises(TypeError):
        attack_tolerance(gd, attack=ref, beem=3)  # misspelt option

    class Dynamic:
        scheme = "dynamic"
        sigma = 1e-3

    with pytest.raises(ValueError, match="dynamic triggering"):
        attack_tolerance(gd, Dynamic(), attack=ref)
    with pytest.raises(ValueError, match="over"):
        tolerance_sweep(gd, attack=ref, over="kv", values=[3.0])


def test_trigger_objects_are_read_by_their_scheme(bd3):
    _, gd = bd3

    class Static:  # what StaticTrigger / TriggeringDesign expose
        scheme = "static"
        sigma = 1e-6
        gain_design = gd

    a = attack_tolerance(gd, Static(), attack=DwellTime(12, 88), one_step=False)
    assert a.sigma == 1e-6

    class Periodic:
        scheme = "periodic"

    b = attack_tolerance(gd, Periodic(), attack=DwellTime(12, 88), one_step=False)
    assert b.sigma == 0.0

    other = design_gains(Topology.bidirectional(3), xi=0.99)
    Static.gain_design = other
    with pytest.raises(ValueError, match="designed for the gain"):
        attack_tolerance(gd, Static(), attack=DwellTime(12, 88))


def test_module_does_not_import_the_simulator_at_import_time():
    import ast
    import pathlib

    import platoon_design.tolerance as tol

    for path in pathlib.Path(tol.__file__).parent.glob("*.py"):
        tree = ast.parse(path.read_text())
        for node in tree.body:  # module level only; lazy imports inside functions are fine
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                names = [getattr(node, "module", "") or ""] + [a.name for a in node.names]
                assert not any("simulation" in x for x in names), (path.name, names)


def test_paper_budget_row_classifies_example1():
    """The reproduction-page row: the paper's budget 0.14, with the evidence (about 7 s)."""
    from platoon_design.tolerance import paper_budget_row

    row = paper_budget_row()
    json.dumps(row)
    assert row["status"] == "falsified"
    avg = row["average"]
    assert avg["query"]["tau0"] == pytest.approx(0.14)
    assert avg["query"]["zeta0"] == pytest.approx(3.0 + 0.4 * 4.0)
    assert avg["falsified_budget"] <= 0.14
    assert 0 < avg["certified_budget"] < avg["falsified_budget"]
    strong = [c for c in avg["counterexamples"] if c["within"] == avg["query"]]
    assert strong and strong[0]["spectral_radius"] > 1.0
    # the attack budget itself (no latching) and the dwell reading are certified
    assert row["attack_budget"]["status"] == "certified"
    assert row["attack_budget"]["certified_budget"] >= 0.12
    assert row["dwell"]["status"] == "certified"
    assert row["dwell"]["query"] == {"max_attack": 14, "min_gap": 86}
    assert row["one_step_limit"] < 0.14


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
