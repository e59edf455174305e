"""Attack model: budgets (Assumptions 2-3), the gain attack (20), sequences and generators.

References are brute-force O(steps²) scans over every window (with the right end point just
after a launch for the frequency budget) and closed forms for the periodic patterns.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from platoon_design import AttackBudget, AttackSequence, GainAttack


# ----------------------------------------------------------------------------- brute force
def brute_zeta(seq: AttackSequence, tau0: float) -> float:
    """sup over windows [aT, bT) of |Ξ| − τ0(b − a)T (duration peaks at step boundaries)."""
    c = np.concatenate(([0.0], np.cumsum(seq.mask.astype(float))))
    a = np.arange(seq.steps + 1)
    att = c[None, :] - c[:, None]  # attacked steps in [a, b)
    val = (att - tau0 * (a[None, :] - a[:, None])) * seq.sampling_time
    val[a[None, :] < a[:, None]] = -np.inf
    return max(0.0, float(val.max()))


def brute_F(seq: AttackSequence, f0: float) -> float:
    """sup over windows [aT, t) of F − f0(t − aT), with t = bT or t just after bT."""
    n, T = seq.steps, seq.sampling_time
    launch = np.zeros(n + 1)
    for s in seq.starts:
        launch[s] += 1
    c_lt = np.concatenate(([0.0], np.cumsum(launch)))[:-1]  # launches with s < b
    c_le = np.cumsum(launch)  # launches with s <= b
    a = np.arange(n + 1)
    length = (a[None, :] - a[:, None]) * T
    best = 0.0
    for counts in (c_lt[None, :] - c_lt[:, None], c_le[None, :] - c_lt[:, None]):
        val = counts - f0 * length
        val[a[None, :] < a[:, None]] = -np.inf
        best = max(best, float(val.max()))
    return best


def brute_satisfies(seq: AttackSequence, budget: AttackBudget) -> bool:
    return (
        brute_zeta(seq, budget.tau0) <= budget.zeta0 + 1e-9
        and brute_F(seq, budget.f0) <= budget.F0 + 1e-9
    )


def random_intervals(rng, steps: int, k: int):
    """k random non-touching intervals inside [0, steps] (possibly fewer)."""
    pts = np.sort(rng.choice(np.arange(steps + 1), size=min(2 * k, steps + 1), replace=False))
    ivs = []
    for a, b in zip(pts[::2], pts[1::2], strict=False):
        if ivs and a <= ivs[-1][1]:
            continue
        if a < b:
            ivs.append((int(a), int(b)))
    return tuple(ivs)


# ----------------------------------------------------------------------------- AttackBudget
def test_paper_example1_preset():
    b = AttackBudget.paper_example1()
    assert (b.zeta0, b.tau0, b.F0, b.f0) == (3.0, 0.12, 4.0, 0.05)
    # τ0 + Δ* f0 = 0.14 (static, Δ* = 0.4) and 0.16 (dynamic, Δ* = 0.8), as in the paper
    assert math.isclose(b.affected_fraction(0.4), 0.14, rel_tol=1e-12)
    assert math.isclose(b.affected_fraction(0.8), 0.16, rel_tol=1e-12)


@pytest.mark.parametrize(
    "kwargs, name, exc",
    [
        ({"tau0": 1.0}, "tau0", ValueError),
        ({"tau0": 1.5}, "tau0", ValueError),
        ({"tau0": 0.0}, "tau0", ValueError),
        ({"tau0": float("nan")}, "tau0", ValueError),
        ({"tau0": "0.1"}, "tau0", TypeError),
        ({"zeta0": -1.0}, "zeta0", ValueError),
        ({"zeta0": float("inf")}, "zeta0", ValueError),
        ({"F0": -0.1}, "F0", ValueError),
        ({"f0": 0.0}, "f0", ValueError),
        ({"f0": True}, "f0", TypeError),
    ],
)
def test_budget_bad_input(kwargs, name, exc):
    base = {"zeta0": 3.0, "tau0": 0.12, "F0": 4.0, "f0": 0.05}
    base.update(kwargs)
    with pytest.raises(exc, match=name):
        AttackBudget(**base)


def test_budget_bad_delta_star():
    with pytest.raises(ValueError, match="delta_star"):
        AttackBudget.paper_example1().affected_fraction(-0.1)


def test_budget_json_round_trip():
    b = AttackBudget(zeta0=1.5, tau0=0.3, F0=2.0, f0=0.1)
    assert AttackBudget.from_dict(json.loads(json.dumps(b.to_dict()))) == b


# ----------------------------------------------------------------------------- GainAttack
def test_gain_attack_default_is_paper_kv():
    a = GainAttack()
    assert a.attacked_kv == 3.25 and a.targets is None
    K = np.array([[0.125942, 2.525188]])
    np.testing.assert_array_equal(a.attacked_gain(K), [[0.125942, 3.25]])
    assert math.isclose(a.offset(K), 3.25 - 2.525188, rel_tol=1e-12)
    assert a.target_mask(6).all()


def test_gain_attack_offset_and_targets():
    a = GainAttack(gain_offset=0.58, targets=[5, 2, 2])
    assert a.targets == (2, 5)
    K = np.array([[0.1, 2.5]])
    np.testing.assert_allclose(a.attacked_gain(K), [[0.1, 3.08]])
    np.testing.assert_array_equal(a.target_mask(6), [False, True, False, False, True, False])


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        ({"attacked_kv": 3.0, "gain_offset": 0.5}, ValueError, "not both"),
        ({"targets": (0,)}, ValueError, "targets"),
        ({"targets": (-3,)}, ValueError, "targets"),
        ({"targets": "12"}, TypeError, "targets"),
        ({"targets": (1.5,)}, TypeError, "targets"),
        ({"targets": 3}, TypeError, "targets"),
        ({"attacked_kv": float("nan")}, ValueError, "attacked_kv"),
        ({"gain_offset": "x"}, TypeError, "gain_offset"),
    ],
)
def test_gain_attack_bad_input(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        GainAttack(**kwargs)


def test_gain_attack_unknown_vehicle():
    a = GainAttack(targets=(2, 7, 9))
    with pytest.raises(ValueError, match=r"targets name unknown vehicles \[7, 9\]"):
        a.target_mask(6)
    assert a.target_mask(9).sum() == 3


@pytest.mark.parametrize("attack", [GainAttack(), GainAttack(gain_offset=0.7248, targets=(1, 3))])
def test_gain_attack_json_round_trip(attack):
    assert GainAttack.from_dict(json.loads(json.dumps(attack.to_dict()))) == attack


# ----------------------------------------------------------------------------- sequences
def test_reference_pattern_closed_forms():
    seq = AttackSequence.reference()
    assert seq.intervals == tuple((100 * k, 100 * k + 12) for k in range(5))
    assert seq.num_attacks == 5 and int(seq.mask.sum()) == 60 and seq.steps == 500
    assert seq.attacked_fraction() == 0.12
    # one attack of 12 steps: (1 − τ0)·12·T
    assert math.isclose(seq.tightest(tau0=0.12), (1 - 0.12) * 12 * 0.2, rel_tol=1e-12)
    # launches exactly every 1/f0 = 20 s: the tightest F0 is one launch
    assert math.isclose(seq.tightest(f0=0.05), 1.0, rel_tol=1e-12)
    assert seq.satisfies(AttackBudget.paper_example1())
    assert math.isclose(seq.duration(0.0, 100.0), 12.0, rel_tol=1e-12)
    assert seq.count(0.0, 100.0) == 5 and seq.count(0.2, 100.0) == 4


@pytest.mark.parametrize("T", [0.2, 0.05, 1.0])
@pytest.mark.parametrize("seed", range(6))
def test_tightest_and_satisfies_agree_with_brute_force(T, seed):
    rng = np.random.default_rng(seed)
    steps = int(rng.integers(1, 260))
    seq = AttackSequence(random_intervals(rng, steps, int(rng.integers(0, 12))), steps, T)
    for tau0 in (0.01, 0.12, 0.5, 0.95):
        z = seq.tightest(tau0=tau0)
        assert math.isclose(z, brute_zeta(seq, tau0), rel_tol=1e-12, abs_tol=1e-12)
    for f0 in (0.001, 0.05, 0.7, 3.0):
        F = seq.tightest(f0=f0)
        assert math.isclose(F, brute_F(seq, f0), rel_tol=1e-12, abs_tol=1e-12)
    for _ in range(10):
        b = AttackBudget(
            zeta0=float(rng.uniform(0, 4)),
            tau0=float(rng.uniform(0.01, 0.9)),
            F0=float(rng.uniform(0, 4)),
            f0=float(rng.uniform(0.001, 1.0)),
        )
        assert seq.satisfies(b) == brute_satisfies(seq, b)


@pytest.mark.parametrize("seed", range(5))
def test_tightest_is_tight(seed):
    """The budget built from tightest() is satisfied; shrinking either slack breaks it."""
    rng = np.random.default_rng(100 + seed)
    steps = 300
    ivs = random_intervals(rng, steps, 8)
    seq = AttackSequence(ivs, steps)
    tau0, f0 = 0.1, 0.05
    z, F = seq.tightest(tau0=tau0), seq.tightest(f0=f0)
    assert seq.satisfies(AttackBudget(zeta0=z, tau0=tau0, F0=F, f0=f0))
    if z > 0:
        assert not seq.satisfies(AttackBudget(zeta0=z * (1 - 1e-6) - 1e-9, tau0=tau0, F0=F, f0=f0))
    if F > 0:
        assert not seq.satisfies(AttackBudget(zeta0=z, tau0=tau0, F0=F * (1 - 1e-6) - 1e-9, f0=f0))


def test_duration_and_count_against_mask():
    rng = np.random.default_rng(7)
    seq = AttackSequence(random_intervals(rng, 200, 10), 200, 0.2)
    starts = set(seq.starts.tolist())
    for _ in range(50):
        a, b = sorted(int(x) for x in rng.integers(0, 201, size=2))
        assert math.isclose(
            seq.duration(a * 0.2, b * 0.2), seq.mask[a:b].sum() * 0.2, abs_tol=1e-12
        )
        assert seq.count(a * 0.2, b * 0.2) == sum(1 for s in range(a, b) if s in starts)


def test_from_mask_round_trip_and_json():
    rng = np.random.default_rng(3)
    seq = AttackSequence(random_intervals(rng, 150, 9), 150, 0.1)
    assert AttackSequence.from_mask(seq.mask, sampling_time=0.1) == seq
    assert AttackSequence.from_dict(json.loads(json.dumps(seq.to_dict()))) == seq
    assert not seq.mask.flags.writeable


def test_periodic():
    seq = AttackSequence.periodic(50, 7, 230, offset=10)
    assert seq.intervals == ((10, 17), (60, 67), (110, 117), (160, 167), (210, 217))
    assert AttackSequence.periodic(50, 7, 230, offset=10, count=2).num_attacks == 2
    clipped = AttackSequence.periodic(50, 30, 60, offset=40)
    assert clipped.intervals == ((40, 60),)


@pytest.mark.parametrize(
    "args, exc, match",
    [
        ((((0, 5), (3, 8)), 10), ValueError, "overlap"),
        ((((0, 5), (5, 8)), 10), ValueError, "touch"),
        ((((4, 12),), 10), ValueError, "steps"),
        ((((5, 5),), 10), ValueError, "start < stop"),
        ((((1, 2, 3),), 10), TypeError, "pair"),
        ((((-1, 2),), 10), ValueError, "interval start"),
        (((), -1), ValueError, "steps"),
        (((), 10, 0.0), ValueError, "sampling_time"),
    ],
)
def test_sequence_bad_input(args, exc, match):
    with pytest.raises(exc, match=match):
        AttackSequence(*args)


def test_sequence_bad_queries():
    seq = AttackSequence.reference()
    with pytest.raises(ValueError, match="exactly one"):
        seq.tightest()
    with pytest.raises(ValueError, match="exactly one"):
        seq.tightest(tau0=0.1, f0=0.1)
    with pytest.raises(ValueError, match="multiple of the sampling time"):
        seq.duration(0.0, 0.3)
    with pytest.raises(ValueError, match="t0"):
        seq.count(2.0, 1.0)
    with pytest.raises(TypeError, match="budget"):
        seq.satisfies({"tau0": 0.1})
    with pytest.raises(ValueError, match="length"):
        AttackSequence.periodic(10, 10, 100)
    with pytest.raises(TypeError, match="budget"):
        AttackSequence.random("budget", 10)


# ----------------------------------------------------------------------------- generators
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    tau0=st.floats(0.02, 0.9),
    zeta0=st.floats(0.0, 8.0),
    F0=st.floats(0.0, 6.0),
    f0=st.floats(0.005, 1.0),
    steps=st.integers(0, 320),
    seed=st.integers(0, 2**32 - 1),
    intensity=st.floats(0.2, 5.0),
    T=st.sampled_from([0.2, 0.1, 0.5]),
)
def test_random_generator_never_violates_budget(tau0, zeta0, F0, f0, steps, seed, intensity, T):
    b = AttackBudget(zeta0=zeta0, tau0=tau0, F0=F0, f0=f0)
    seq = AttackSequence.random(b, steps, seed, sampling_time=T, intensity=intensity)
    assert brute_satisfies(seq, b)
    assert seq.steps == steps and seq.sampling_time == T


def test_random_generator_many_seeds_paper_budget():
    """200 seeds on the paper's budget: always admissible, usually non-trivial, reproducible."""
    b = AttackBudget.paper_example1()
    fractions = []
    for seed in range(200):
        seq = AttackSequence.random(b, 500, seed, intensity=2.0)
        assert brute_satisfies(seq, b)
        fractions.append(seq.attacked_fraction())
    fractions = np.asarray(fractions)
    assert (fractions > 0).mean() > 0.9  # the generator does attack
    assert fractions.max() <= b.tau0 + (b.zeta0 / 0.2) / 500 + 1e-12  # implied by Assumption 2
    assert AttackSequence.random(b, 500, 11) == AttackSequence.random(b, 500, 11)
    assert AttackSequence.random(b, 500, np.random.default_rng(5)) == AttackSequence.random(
        b, 500, 5
    )


def test_random_generator_degenerate_budgets():
    # F0 < 1: not even one launch fits a short window; zeta0 = 0 with tau0 < 1: no attack step fits
    assert (
        AttackSequence.random(AttackBudget(zeta0=5.0, tau0=0.5, F0=0.5, f0=0.1), 300, 0).num_attacks
        == 0
    )
    assert (
        AttackSequence.random(AttackBudget(zeta0=0.0, tau0=0.5, F0=3.0, f0=0.1), 300, 0).num_attacks
        == 0
    )
    assert AttackSequence.random(AttackBudget.paper_example1(), 0, 0).num_attacks == 0


# ----------------------------------------------------------------------------- periodic tiles
def _tile_drifts(tile: AttackSequence, b: AttackBudget) -> tuple[float, float]:
    """Per-period growth of the duration and count excess of the infinite repetition."""
    P, T = tile.steps, tile.sampling_time
    two = AttackSequence.from_mask(np.tile(tile.mask, 2), T)
    launches = int(np.count_nonzero(two.starts >= P))
    return float(tile.mask.sum()) - b.tau0 * P, launches - b.f0 * T * P


def test_periodic_admissibility_matches_brute_force_over_many_repetitions():
    """satisfies_periodic == brute force over R repetitions, wherever R periods can tell."""
    rng = np.random.default_rng(2024)
    R = 30
    agree = {"admissible": 0, "rejected": 0, "drift": 0}
    for _ in range(160):
        P = int(rng.integers(4, 24))
        ivs = list(random_intervals(rng, P, int(rng.integers(1, 4))))
        if rng.random() < 0.3 and ivs and ivs[0][0] > 0 and ivs[-1][1] < P:  # wrap-around
            ivs = [(0, ivs[0][1]), *ivs[1:-1], (ivs[-1][0], P)] if len(ivs) > 1 else ivs
        tile = AttackSequence(tuple(ivs), P, 0.2)
        A = tile.mask.sum()
        b = AttackBudget(
            zeta0=float(rng.uniform(0.0, 1.0)),
            tau0=float(np.clip(A / P + rng.uniform(-0.3, 0.3), 0.01, 0.99)),
            F0=float(rng.uniform(0.5, 3.0)),
            f0=float(rng.uniform(0.05, 2.0)),
        )
        d_dur, d_cnt = _tile_drifts(tile, b)
        slack = b.zeta0 / 0.2 + b.F0 + 2 * P
        if 0 < max(d_dur, d_cnt) and max(d_dur, d_cnt) * (R - 2) <= slack:
            agree["drift"] += 1  # too slow a drift to show within R periods: not compared
            continue
        brute = brute_satisfies(AttackSequence.from_mask(np.tile(tile.mask, R), 0.2), b)
        assert tile.satisfies_periodic(b) == brute, (ivs, P, b)
        agree["admissible" if brute else "rejected"] += 1
    assert agree["admissible"] >= 20 and agree["rejected"] >= 20, agree


def test_periodic_check_rejects_a_tile_whose_repetition_breaks_assumption_3():
    """The issue's tile (16, 32)(20, 131): fine on its own, 2/199 > f0 T launches per step."""
    tile = AttackSequence(((0, 16), (48, 68)), 199, 0.2)
    b = AttackBudget(zeta0=3.0, tau0=0.31, F0=4.0, f0=0.05)
    assert tile.satisfies(b)
    assert AttackSequence.from_mask(np.tile(tile.mask, 2), 0.2).satisfies(b)  # 2 periods pass
    assert not AttackSequence.from_mask(np.tile(tile.mask, 500), 0.2).satisfies(b)  # 500 fail
    assert not tile.satisfies_periodic(b)
    assert tile.tightest_periodic(f0=b.f0) == math.inf
    # one more safe step: 2 launches per 200 steps is the rate itself, and it is admissible
    longer = AttackSequence(((0, 16), (48, 68)), 200, 0.2)
    assert longer.satisfies_periodic(b)
    assert AttackSequence.from_mask(np.tile(longer.mask, 500), 0.2).satisfies(b)


def test_periodic_check_counts_a_wrap_around_attack_once_per_period():
    """A tile whose last attack runs into its first launches once per period fewer."""
    tile = AttackSequence(((0, 3), (10, 12), (17, 20)), 20, 0.2)  # (17, 20) joins (0, 3)
    b = AttackBudget(zeta0=2.0, tau0=0.5, F0=1.5, f0=0.5)  # f0 T P = 2 launches per period
    assert tile.num_attacks == 3 > b.f0 * 0.2 * 20  # counting the tile's launches would reject
    assert tile.satisfies_periodic(b)
    assert brute_satisfies(AttackSequence.from_mask(np.tile(tile.mask, 25), 0.2), b)
    tighter = AttackBudget(zeta0=2.0, tau0=0.5, F0=1.5, f0=0.49)  # 2 > 1.96 launches per period
    assert not tile.satisfies_periodic(tighter)


def test_periodic_check_rejects_a_duration_drift():
    tile = AttackSequence(((0, 5),), 20, 0.2)  # 25 % attacked
    b = AttackBudget(zeta0=5.0, tau0=0.24, F0=1.0, f0=0.5)
    assert tile.satisfies(b) and not tile.satisfies_periodic(b)
    assert tile.tightest_periodic(tau0=0.24) == math.inf
    assert tile.tightest_periodic(tau0=0.25) == pytest.approx(5 * 0.75 * 0.2)


# ----------------------------------------------------------------------------- bad input, sizes
@pytest.mark.parametrize(
    ("mask", "error", "words"),
    [
        ("abc", TypeError, "mask"),
        (["a", "b"], TypeError, "mask"),
        ([[1, 0], [0, 1]], ValueError, "one-dimensional"),
        ([1.0, float("nan")], ValueError, "NaN"),
        ([0, 2, 1], ValueError, "0 and 1"),
    ],
)
def test_from_mask_rejects_bad_masks(mask, error, words):
    with pytest.raises(error, match=words):
        AttackSequence.from_mask(mask)


def test_from_mask_accepts_booleans_and_zero_one_numbers():
    ref = AttackSequence(((1, 3),), 4, 0.2)
    for m in ([0, 1, 1, 0], [False, True, True, False], np.array([0.0, 1.0, 1.0, 0.0])):
        assert AttackSequence.from_mask(m) == ref


def test_huge_horizons_are_refused_before_allocating():
    from platoon_design.attacks.sequence import MAX_STEPS

    with pytest.raises(ValueError, match="steps"):
        AttackSequence((), 10**12)
    with pytest.raises(ValueError, match="steps"):
        AttackSequence.periodic(100, 12, 10**12)
    with pytest.raises(ValueError, match="steps"):
        AttackSequence.random(AttackBudget.paper_example1(), 10**12, 0)
    assert AttackSequence((), MAX_STEPS // 1000).steps == MAX_STEPS // 1000


def test_random_generator_uses_a_small_budget():
    """A small budget still launches: the first attempt falls inside the horizon."""
    small = AttackBudget(zeta0=1.0, tau0=0.002, F0=1.0, f0=0.0005)
    counts = [AttackSequence.random(small, 500, rng=k).num_attacks for k in range(20)]
    assert min(counts) >= 1
    for k in range(20):
        assert brute_satisfies(AttackSequence.random(small, 300, rng=k), small)
    # with room for several launches over the horizon, it takes several on average
    roomy = AttackBudget(zeta0=1.0, tau0=0.01, F0=3.0, f0=0.0005)
    mean = np.mean([AttackSequence.random(roomy, 2000, rng=k).num_attacks for k in range(20)])
    assert mean >= 2.0
