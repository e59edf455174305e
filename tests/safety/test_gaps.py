"""certified_gaps: a certified minimum gap under attack, checked by brute force and simulation.

References are independent of the code under test: window growths by enumerating every
admissible schedule (own admissibility check, or ``masks_satisfy``), the support function by
an eigendecomposition, the closed-form sums by direct summation, the initial level from the
paper's states by hand, and every gap by :func:`simulate_batch` with the design's own trigger.

The paper's scenario (BD, N = 6, T = 0.2, attacked ``k_v = 3.25`` on every follower, the
reference attack's class D(12, 88)) uses the design that
``co_design(None, Topology.bidirectional(6), attack=GainAttack(), budget=DwellTime(12, 88),
objective="max_sigma")`` returned before the nested gain lattice (commit 878107e; 60 s then),
stored as JSON in ``data/paper_codesign.json`` and re-checked by ``CoDesign.from_dict`` on
load. What it returns now (K = [10, 3.03]) is ``data/paper_codesign_current.json``, tested in
``test_gaps_sumo.py``.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import pathlib

import numpy as np
import pytest

from platoon_design import AttackBudget, GainAttack, Topology
from platoon_design.attacks import AttackSequence, DwellTime
from platoon_design.codesign import CoDesign
from platoon_design.errors import InfeasibleDesignError, NotSupportedError, SerializationError
from platoon_design.safety.gap_search import worst_case_gaps
from platoon_design.safety.gaps import GapCertificate, certified_gaps
from platoon_design.safety.growth import growth_bounds, window_growth
from platoon_design.simulation import LeaderProfile, paper_initial_state, simulate_batch
from platoon_design.simulation.masks import masks_satisfy

DATA = pathlib.Path(__file__).parent / "data" / "paper_codesign.json"
REF = DwellTime.from_sequence(AttackSequence.reference())


@pytest.fixture(scope="module")
def paper():
    return CoDesign.from_dict(json.loads(DATA.read_text()))


@pytest.fixture(scope="module")
def cert(paper):
    return certified_gaps(paper, REF, initial_states=paper_initial_state(6))


@pytest.fixture(scope="module")
def search(paper, cert):
    return worst_case_gaps(cert, paper, scenarios=1000, rng=0)


# ----------------------------------------------------------------------------- brute force
def _runs(mask):
    """(value, length) of the runs of a 0/1 tuple."""
    return [(v, len(list(g))) for v, g in itertools.groupby(mask)]


def _dwell_ok(mask, a, g) -> bool:
    runs = _runs(mask)
    for k, (v, n) in enumerate(runs):
        if v and n > a:
            return False
        inner = 0 < k < len(runs) - 1
        if not v and inner and n < g:
            return False
    return True


def _brute_growth(n, ok, alpha, gamma) -> float:
    """Largest ∏ f_s over every admissible schedule of n steps (enumerated)."""
    best = 0.0
    for mask in itertools.product((0, 1), repeat=n):
        if ok(mask):
            m = sum(mask)
            best = max(best, (1 + gamma) ** m * (1 - alpha) ** (n - m))
    return best


@pytest.mark.parametrize("a, g", [(1, 1), (2, 3), (3, 2)])
def test_dwell_window_growth_is_the_brute_force_worst(a, g):
    alpha, gamma = 0.3, 0.25
    cls = {"kind": "dwell", "max_attack": a, "min_gap": g}
    brute = [_brute_growth(n, lambda m: _dwell_ok(m, a, g), alpha, gamma) for n in range(13)]
    got = np.exp(window_growth(np.arange(13), alpha, gamma, cls, 0.2))
    np.testing.assert_allclose(got, brute, rtol=1e-12)
    per = (1 + gamma) ** a * (1 - alpha) ** g
    if per < 1:  # the sup is the first attack's end: the brute-force worst over 12 steps
        assert growth_bounds(alpha, gamma, cls, 0.2)[0] == pytest.approx(max(brute), rel=1e-12)
    else:
        with pytest.raises(InfeasibleDesignError) as ei:
            growth_bounds(alpha, gamma, cls, 0.2)
        assert ei.value.condition == "attack class not covered"


def test_budget_window_growth_bounds_every_admissible_schedule():
    """Assumption 2 in steps: the count bound dominates every admissible mask (masks_satisfy
    enumerates them), and is attained (attack as early as the budget allows)."""
    b = AttackBudget(zeta0=0.4, tau0=0.25, F0=100.0, f0=2.0)  # ζ = 2 steps, τ = 1/4
    alpha, gamma = 0.2, 0.3
    cls = {"kind": "budget", **b.to_dict()}
    for n in range(1, 13):
        masks = np.array(list(itertools.product((False, True), repeat=n)))
        ok = masks[masks_satisfy(masks, b, 0.2)]
        m = ok.sum(axis=1)
        brute = float(((1 + gamma) ** m * (1 - alpha) ** (n - m)).max())
        assert math.exp(window_growth(n, alpha, gamma, cls, 0.2)) == pytest.approx(brute, rel=1e-12)


def test_growth_sums_against_direct_summation():
    alpha, gamma = 0.05, 0.2
    dwell = {"kind": "dwell", "max_attack": 3, "min_gap": 40}
    sup, s = growth_bounds(alpha, gamma, dwell, 0.2)
    n = np.arange(200_000)
    direct = np.exp(window_growth(n, alpha, gamma, dwell, 0.2) / 2).sum()
    assert s == pytest.approx(direct, rel=1e-12)
    assert sup == pytest.approx((1 + gamma) ** 3, rel=1e-12)
    budget = {"kind": "budget", **AttackBudget(0.6, 0.05, 1.0, 0.01).to_dict()}
    sup_b, s_b = growth_bounds(alpha, gamma, budget, 0.2)
    direct_b = np.exp(window_growth(n, alpha, gamma, budget, 0.2) / 2).sum()
    assert direct_b * (1 - 1e-12) <= s_b <= direct_b * (1 + 1e-12)
    assert sup_b == pytest.approx(np.exp(window_growth(n[:100], alpha, gamma, budget, 0.2)).max())
    # no attack: a geometric series
    assert growth_bounds(alpha, None, None, 0.2) == pytest.approx(
        (1.0, 1 / (1 - math.sqrt(1 - alpha)))
    )


# ----------------------------------------------------------------------------- geometry
def test_error_bounds_are_the_support_function(cert):
    """max c_iᵀδ on {δᵀPδ ≤ V̄} by an eigendecomposition (not Cholesky), and attained."""
    P, level, n = cert.P, cert.level, cert.n
    w, Q = np.linalg.eigh(P)
    C = np.zeros((n, 2 * n))
    for i in range(n):  # e_i = p_{i-1} - p_i - d in error coordinates, δ_0 = 0
        C[i, 2 * i] = -1.0
        if i:
            C[i, 2 * (i - 1)] = 1.0
    ref = np.sqrt(level) * np.linalg.norm((Q.T @ C.T) / np.sqrt(w)[:, None], axis=0)
    np.testing.assert_allclose(cert.level_bounds, ref, rtol=1e-10)
    d = Q @ ((Q.T @ C[5]) / w) * np.sqrt(level) / np.linalg.norm((Q.T @ C[5]) / np.sqrt(w))
    assert d @ P @ d == pytest.approx(level, rel=1e-10)
    assert C[5] @ d == pytest.approx(cert.level_bounds[5], rel=1e-10)
    # the certified bound is the smaller of the level and the window bound (+ rounding)
    both = np.minimum(ref, cert.window_bounds) * (1 + 1e-9)
    np.testing.assert_allclose(cert.error_bounds, both, rtol=1e-10)
    assert cert.min_gap == pytest.approx(20.0 - both.max(), rel=1e-12)
    assert cert.collision_free == (cert.min_gap > 0)


def test_initial_level_from_the_paper_states(paper, cert):
    x = paper_initial_state(6)
    delta = np.array([x[i] - x[0] - [-20.0 * i, 0.0] for i in range(1, 7)]).ravel()
    assert cert.initial_level == pytest.approx(delta @ paper.certificate.P @ delta, rel=1e-12)
    # V̄ = V(0) · (1 + γ)^12: the first full attack of D(12, 88), the product over a period < 1
    a, g = REF.max_attack, REF.min_gap
    assert (1 + cert.gamma) ** a * (1 - cert.alpha) ** g < 1
    assert cert.level == pytest.approx(cert.initial_level * (1 + cert.gamma) ** 12, rel=1e-12)


# ----------------------------------------------------------------------------- the paper's scenario
def test_paper_scenario_never_undercut_and_within_two(cert, search):
    """1000 admissible schedules of D(12, 88) (random, periodic at every phase, attacks from
    step 0, greedy on V), each from the initial state on {V = V(0)} that the linear loop
    compresses most: never below the certified gap, and the certificate within 2× (the window
    bound: 1 + 10⁻⁹, the rounding allowance; the level bound alone: √(sup G) = 1.81)."""
    assert search.scenarios == 1000 and search.undercut == 0
    assert search.min_gaps.min() >= cert.min_gap
    assert 1.0 <= search.ratio <= 1.0 + 1e-6
    # the certified compression is the initial ellipsoid's own support (t = 0), computed
    # here by an eigendecomposition, and the search reaches it
    w, Q = np.linalg.eigh(cert.P)
    c6 = np.zeros(12)
    c6[8], c6[10] = 1.0, -1.0  # e_6 = δ_5p − δ_6p
    h0 = math.sqrt(cert.initial_level) * np.linalg.norm((Q.T @ c6) / np.sqrt(w))
    assert cert.compression == pytest.approx(h0, rel=1e-8)
    assert search.compression == pytest.approx(h0, rel=1e-8)
    # the level bound alone is √(sup G) looser
    assert cert.level_bounds.max() == pytest.approx(math.sqrt(cert.growth) * h0, rel=1e-8)
    assert cert.window == math.isqrt(2_400_000 // (13 * 72)) - 1 == 49  # table size, < g + 1
    # ... and its worst schedule is admissible
    assert REF.contains(AttackSequence.from_mask(search.worst_mask, sampling_time=0.2))


def test_paper_initial_state_itself(paper, cert):
    """From the paper's own state (its smallest gap is 5 m, follower 6), no admissible attack
    of the class goes below the certified gap; every run is measured by the simulator."""
    steps = 300
    masks = np.zeros((200, steps), dtype=bool)
    t = np.arange(steps)
    for k in range(100):  # periodic worst at every phase, then periodic with longer gaps
        masks[k] = ((t - k) >= 0) & ((t - k) % 100 < 12)
        masks[100 + k] = (t % (100 + k)) < 12
    x0 = np.broadcast_to(paper_initial_state(6), (200, 7, 2)).copy()
    run = simulate_batch(
        paper.topology, paper.K, trigger=paper.trigger,
        attack=(masks, GainAttack(attacked_kv=paper.attacked_kv)), initial_state=x0,
        steps=steps, gaps=True,
    )  # fmt: skip
    assert run.min_gap.min() >= cert.min_gap
    assert run.min_gap.min() == pytest.approx(5.0)  # the initial gap: attacks add nothing here


def test_small_spacing_collides_where_the_bound_says_it_may(paper, cert, search):
    """Spacing below the worst found compression: the search collides; above the certified
    compression: certified collision-free and no run collides."""
    low = 0.5 * search.compression
    c_low = certified_gaps(paper, REF, initial_states=_shifted(low), spacing=low)
    assert not c_low.collision_free
    s_low = worst_case_gaps(c_low, paper, scenarios=60, rng=1)
    assert s_low.undercut == 0 and s_low.min_gap < 0
    high = 1.05 * cert.compression
    c_high = certified_gaps(paper, REF, initial_states=_shifted(high), spacing=high)
    assert c_high.collision_free and c_high.min_gap > 0
    assert c_high.compression == pytest.approx(cert.compression, rel=1e-9)
    s_high = worst_case_gaps(c_high, paper, scenarios=60, rng=1)
    assert s_high.min_gap > 0


def _shifted(spacing):
    """The paper's tracking errors at another spacing (same δ, so the same V(0))."""
    x = paper_initial_state(6).copy()
    x[1:, 0] += (spacing - 20.0) * -np.arange(1, 7)
    return x


# ----------------------------------------------------------------------------- leader manoeuvre
def test_leader_braking_never_undercut(paper):
    """From the formation (V(0) = 0), a leader braking at 1 m/s² for 5 s with attacks: the
    certified bound holds (and is very conservative, ratio reported); a certificate that
    ignores the leader is undercut by the same runs."""
    lp = LeaderProfile.braking(decel=1.0, duration=5.0, start=0.0)
    c = certified_gaps(paper, REF, initial_error_bound=0.0, leader=1.0)
    s = worst_case_gaps(c, paper, scenarios=100, rng=2, leader=lp)
    assert s.undercut == 0 and s.compression > 0.5
    assert s.ratio >= 1.0 and s.min_gaps.min() >= c.min_gap
    blind = certified_gaps(paper, REF, initial_error_bound=0.0)
    assert blind.compression == 0.0
    assert s.min_gap < blind.min_gap  # the same runs undercut a leader-blind certificate
    with pytest.raises(ValueError, match="leader"):
        worst_case_gaps(c, paper, scenarios=5, leader=LeaderProfile.braking(decel=2.0))


# ----------------------------------------------------------------------------- errors and JSON
def test_uncovered_class_is_typed(paper):
    with pytest.raises(InfeasibleDesignError, match="not covered") as ei:
        certified_gaps(paper, DwellTime(12, 10), initial_error_bound=1.0)
    assert ei.value.condition == "attack class not covered"
    assert ei.value.details["log_growth_per_period"] > 0
    with pytest.raises(InfeasibleDesignError, match="not covered"):
        certified_gaps(paper, AttackBudget(3.0, 0.3, 4.0, 0.05), initial_error_bound=1.0)


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        ({"initial_error_bound": 1.0, "spacing": -1.0}, ValueError, "spacing"),
        ({"initial_error_bound": 1.0, "vehicle_length": -1.0}, ValueError, "vehicle_length"),
        ({}, ValueError, "initial_states or initial_error_bound"),
        ({"initial_error_bound": 1.0, "initial_states": np.zeros((7, 2))}, ValueError, "exactly"),
        ({"initial_states": np.zeros((6, 2))}, ValueError, "initial_states"),
        ({"initial_error_bound": -1.0}, ValueError, "initial_error_bound"),
        ({"initial_error_bound": (1.0, 2.0, 3.0)}, ValueError, "initial_error_bound"),
        ({"initial_error_bound": 1.0, "leader": -1.0}, ValueError, "leader"),
    ],
)
def test_bad_input_is_typed(paper, kwargs, exc, match):
    with pytest.raises(exc, match=match):
        certified_gaps(paper, REF, **kwargs)


def test_bad_design_and_class(paper):
    with pytest.raises(TypeError, match="design"):
        certified_gaps(object(), REF, initial_error_bound=1.0)
    with pytest.raises(TypeError, match="attack_class"):
        certified_gaps(paper, "D(12, 88)", initial_error_bound=1.0)
    assert issubclass(NotSupportedError, ValueError)


def test_box_initial_set_bounds_every_vertex(paper):
    c = certified_gaps(paper, REF, initial_error_bound=(1.0, 0.5))
    P = paper.certificate.P
    vertices = np.array(list(itertools.product((-1.0, 1.0), repeat=12))) * np.tile([1.0, 0.5], 6)
    assert np.einsum("bi,ij,bj->b", vertices, P, vertices).max() <= c.initial_level * (1 + 1e-12)
    assert c.collision_free  # 1 m / 0.5 m errors at 20 m spacing


def test_json_round_trip_rechecks(cert):
    data = json.loads(json.dumps(cert.to_dict()))
    back = GapCertificate.from_dict(data)
    assert back == cert and repr(back) == repr(cert)
    assert "min_gap=" in repr(cert) and "collision_free=False" in repr(cert)
    for key, value in [
        ("min_gap", cert.min_gap + 1.0),
        ("growth", 1.0),
        ("error_bounds", (np.asarray(cert.error_bounds) * 0.5).tolist()),
        ("collision_free", True),
        ("alpha", 0.5),
        ("initial_level", -1.0),
    ]:
        with pytest.raises(SerializationError):
            GapCertificate.from_dict({**data, key: value})
    # a bound consistent with a forged P (P/2, V(0)/2: same gaps): the source design disagrees
    forged = dataclasses.replace(
        cert, P=cert.P / 2, initial_level=cert.initial_level / 2, level=cert.level / 2
    )
    np.testing.assert_allclose(forged.error_bounds, cert.error_bounds)
    with pytest.raises(SerializationError, match="source design"):
        GapCertificate.from_dict(json.loads(json.dumps(forged.to_dict())))
    with pytest.raises(InfeasibleDesignError, match="re-check"):
        GapCertificate(**{**cert.__dict__, "min_gap": 19.0})
    # the window bound: a stored bound, window or loop the re-check refutes
    for key, value in [
        ("window_bounds", (np.asarray(cert.window_bounds) * 0.5).tolist()),
        ("level_bounds", (np.asarray(cert.level_bounds) * 0.5).tolist()),
        ("window", 89),  # a window of D(12, 88) may hold two attacks beyond 89 steps
        ("window", -1),
        ("trigger_gain", -1.0),
        ("loop_safe", np.zeros((3, 3)).tolist()),
    ]:
        with pytest.raises(SerializationError):
            GapCertificate.from_dict({**data, key: value})
    # a loop consistent with its own bounds (κ = 0: no trigger error) that is not the
    # design's: the source design disagrees
    loose = dataclasses.replace(cert, trigger_gain=0.0)
    with pytest.raises(SerializationError, match="loop"):
        GapCertificate.from_dict(json.loads(json.dumps(loose.to_dict())))


# ----------------------------------------------------------------------------- other classes and sources
def test_average_budget_never_undercut(paper, cert):
    """Example 1's budget (τ₀ = 0.12, ζ₀ = 3 s: a first burst of up to 17 steps): 1000 random
    admissible masks (masks_satisfy) never go below the certified gap."""
    b = AttackBudget.paper_example1()
    c = certified_gaps(paper, b, initial_states=paper_initial_state(6))
    # ζ = 3/0.2 = 15 steps, τ = 3/25: at most min(n, ⌊(375 + 3n)/25⌋) attacked in n steps
    # (exact integers); the worst is past the first 17-step burst (18 attacked in 25 steps)
    worst = max(
        (1 + c.gamma) ** (m := min(n, (375 + 3 * n) // 25)) * (1 - c.alpha) ** (n - m)
        for n in range(5000)
    )
    assert c.growth == pytest.approx(worst, rel=1e-12) and c.growth > (1 + c.gamma) ** 17
    s = worst_case_gaps(c, paper, scenarios=1000, steps=300, rng=3)
    assert s.undercut == 0 and s.min_gap >= c.min_gap
    # the enumerated window bound (K = 10) reaches the worst found (the t = 0 extreme); the
    # level bound alone is √(sup G) above it
    assert c.window == 10 and 1.0 <= s.ratio <= 1.0 + 1e-6
    assert c.level_bounds.max() / s.compression == pytest.approx(math.sqrt(c.growth), rel=1e-6)


def test_triggering_design_source():
    """A TriggeringDesign (I⊗P, aggregated multipliers) on BD(4) over D(1, 60)."""
    from platoon_design import design_gains
    from platoon_design.triggering import design_triggering

    top = Topology.bidirectional(4)
    td = design_triggering(design_gains(top, xi=0.98**0.5), sigma=1e-6)
    cls = DwellTime(1, 60)
    assert (1 + td.gamma) * (1 - td.alpha) ** 60 < 1
    c = certified_gaps(td, cls, initial_error_bound=(1.0, 0.5))
    np.testing.assert_allclose(c.P, np.kron(np.eye(4), td.P))
    # I⊗P: c_iᵀ(I⊗P⁻¹)c_i = (P⁻¹)_pp for the first follower, 2(P⁻¹)_pp behind it
    ppinv = np.linalg.inv(td.P)[0, 0]
    ref = np.sqrt(c.level * ppinv * np.array([1.0, 2.0, 2.0, 2.0]))
    np.testing.assert_allclose(c.level_bounds, ref, rtol=1e-10)
    assert c.window == 61 and np.all(  # g + 1
        c.error_bounds <= ref * (1 + 1e-9)
    )
    b = np.array([1.0, 0.5])  # the box's V(0) bound: 4·bᵀ|P|b
    assert c.initial_level == pytest.approx(4 * b @ np.abs(td.P) @ b, rel=1e-12)
    s = worst_case_gaps(c, td, scenarios=200, steps=120, rng=4)
    assert s.undercut == 0 and 1.0 <= s.ratio and s.min_gaps.min() >= c.min_gap
    assert GapCertificate.from_dict(json.loads(json.dumps(c.to_dict()))) == c
    with pytest.raises(InfeasibleDesignError, match="not covered"):
        certified_gaps(td, DwellTime(1, 30), initial_error_bound=1.0)


def test_modal_certificate_source(paper, cert):
    x0 = paper_initial_state(6)
    c = certified_gaps(paper.certificate, REF, initial_states=x0, topology=paper.topology)
    assert c.source == "ModalCertificate" and c.min_gap == pytest.approx(cert.min_gap, rel=1e-12)
    # without its topology a ModalCertificate has no loop: the level bound only
    bare = certified_gaps(paper.certificate, REF, initial_states=x0)
    assert bare.window == 0 and bare.window_bounds.size == 0
    np.testing.assert_allclose(bare.error_bounds, cert.level_bounds * (1 + 1e-9), rtol=1e-12)
    with pytest.raises(ValueError, match="topology"):
        certified_gaps(
            paper.certificate, REF, initial_states=x0, topology=Topology.bidirectional(5)
        )
    with pytest.raises(ValueError, match="topology"):
        worst_case_gaps(bare, paper.certificate, scenarios=5)
    s = worst_case_gaps(c, paper.certificate, scenarios=40, rng=5, topology=paper.topology)
    assert s.undercut == 0


def test_paper_gains_do_not_cover_the_reference_class():
    """The paper's gains (ξ² = 0.98) with a one-step certificate: V may grow over D(12, 88)
    (12 ln(1+γ) + 88 ln(1−α) > 0), so no gap is certified; the co-design above is needed."""
    from platoon_design import design_gains
    from platoon_design.triggering import design_triggering

    top = Topology.bidirectional(6)
    td = design_triggering(design_gains(top, xi=0.98**0.5), sigma=1e-6, attack=GainAttack())
    per = 12 * math.log(1 + td.gamma) + 88 * math.log(1 - td.alpha)
    assert per > 0
    with pytest.raises(InfeasibleDesignError, match="not covered") as ei:
        certified_gaps(td, REF, initial_states=paper_initial_state(6))
    assert ei.value.details["log_growth_per_period"] == pytest.approx(per, rel=1e-12)


def test_budget_windows_contain_the_single_attacks(paper):
    """Every window of D(1, 9) over K = 10 steps is admissible for Example 1's budget, so the
    budget's enumerated window bound is at least the single-run bound of D(1, 9) at the same
    level (a leader manoeuvre from the formation: only the windows' sums count)."""
    from platoon_design.safety._gap_windows import window_bounds

    c = certified_gaps(paper, AttackBudget.paper_example1(), initial_error_bound=0.0, leader=1.0)
    assert c.window == 10
    R = math.sqrt(c.level / np.linalg.eigvalsh(c.P)[0])
    single = window_bounds(
        c.P, c.loop_safe, c.loop_attacked, c.state_matrix, c.input_vector, c.trigger_gain, R,
        c.initial_level, c.level, 1.0, 1, 10,
    )  # fmt: skip
    free = window_bounds(
        c.P, c.loop_safe, c.loop_attacked, c.state_matrix, c.input_vector, c.trigger_gain, R,
        c.initial_level, c.level, 1.0, 0, 10,
    )  # fmt: skip
    assert np.all(c.window_bounds >= single * (1 - 1e-12))
    assert np.any(single > free * (1 + 1e-6))  # the attacked windows do count here
