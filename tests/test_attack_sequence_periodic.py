"""``AttackSequence.satisfies_periodic`` (issue 23): the disagreeing tile, memory, ``rtol``.

**The tile of the issue** (12 steps, attacks at steps 3, 7, 8, 9; ``ζ₀ = 2.124``,
``τ₀ = 0.3509``, ``F₀ = 3.787``, ``f₀ = 0.8309``, ``T = 0.2``) was rejected by
``satisfies_periodic`` while an explicit repetition over 400 periods passed. The periodic
check is right: the tile launches 2 attacks per period against ``f₀TP = 1.99416`` allowed,
so the count excess of the repetition grows by ``2 − f₀TP = 0.00584`` per period without
bound. The window from the first launch (step 3) to just after the last one (step
``12(R−1) + 7``) of ``R`` periods holds ``2R`` launches, so Assumption 3 breaks as soon as
``2R − f₀T(12R − 8) > F₀``, i.e. from ``R* = ⌊(F₀ − 8f₀T)/(2 − 12f₀T)⌋ + 1 = 421`` periods:
400 repetitions are simply too few to show it. The test computes ``R*`` from that closed
form and checks, by brute force over the launches of the explicit repetition, that ``R* − 1``
periods pass and ``R*`` periods fail (the wrong side was the 400-period reference).
"""

from __future__ import annotations

import math
import tracemalloc

import numpy as np
import pytest

from platoon_design import AttackBudget, AttackSequence

ISSUE_BUDGET = AttackBudget(zeta0=2.124, tau0=0.3509, F0=3.787, f0=0.8309)


def issue_tile() -> AttackSequence:
    mask = np.zeros(12, dtype=bool)
    mask[[3, 7, 8, 9]] = True
    return AttackSequence.from_mask(mask, 0.2)


def brute_count_excess(starts: np.ndarray, fT: float) -> float:
    """max over launch pairs j <= k of (k − j + 1) − fT (s_k − s_j): every pair, O(n²)."""
    s = np.asarray(starts, dtype=float)
    j, k = np.triu_indices(s.size)
    return float(np.max((k - j + 1) - fT * (s[k] - s[j])))


def brute_duration_excess(mask: np.ndarray, tau0: float) -> float:
    """max over step windows of attacked steps − τ₀·length, from the cumulative sum."""
    g = np.concatenate(([0.0], np.cumsum(mask.astype(float) - tau0)))
    return float(np.max(g - np.minimum.accumulate(g)))


def test_the_issue_tile_is_rightly_rejected_its_repetition_breaks_after_421_periods():
    tile, b = issue_tile(), ISSUE_BUDGET
    fT = b.f0 * tile.sampling_time
    assert tile.intervals == ((3, 4), (7, 10))
    drift = 2 - fT * tile.steps  # launches per period minus the allowed rate
    assert drift > 0
    r_star = math.floor((b.F0 - 8 * fT) / (2 - 12 * fT)) + 1
    assert r_star > 400  # why 400 explicit periods could not tell
    for periods, admissible in ((r_star - 1, True), (r_star, False)):
        rep = AttackSequence.from_mask(np.tile(tile.mask, periods), 0.2)
        assert (brute_count_excess(rep.starts, fT) <= b.F0) is admissible
        # durations are no issue: 4 of 12 steps attacked per period, below tau0
        assert brute_duration_excess(rep.mask, b.tau0) * 0.2 <= b.zeta0
        assert rep.satisfies(b) is admissible
    assert not tile.satisfies_periodic(b)
    assert tile.tightest_periodic(f0=b.f0) == math.inf
    # with one launch fewer per period allowed-rate-wise (f0 T P >= 2) the tile is admissible
    relaxed = AttackBudget(zeta0=b.zeta0, tau0=b.tau0, F0=b.F0, f0=2 / (12 * 0.2))
    assert tile.satisfies_periodic(relaxed)


@pytest.mark.parametrize("wrap", [False, True])
def test_periodic_check_of_a_billion_step_tile_needs_no_per_step_memory(wrap):
    P = 10**9  # AttackSequence.MAX_STEPS: a mask of it would take 1 GB, two periods 2 GB
    ivs = ((0, 5), (400_000_000, 400_000_030), (P - 3, P)) if wrap else ((7, 12), (P - 30, P - 9))
    b = AttackBudget(zeta0=10.0, tau0=0.1, F0=3.0, f0=1e-6)
    tracemalloc.start()
    try:
        tile = AttackSequence(ivs, P, 0.2)
        ok = tile.satisfies_periodic(b)
        zeta = tile.tightest_periodic(tau0=b.tau0)
        F = tile.tightest_periodic(f0=b.f0)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 1_000_000, peak  # bytes: O(attacks), not O(steps)
    assert "_mask" not in tile.__dict__  # the per-step mask was never built
    # references: wrap: the 30-step attack alone (gaps of ~10^8 steps around it; the
    # wrap-around one joins 3 + 5 steps); no wrap: the 21-step attack and the 5-step one of
    # the next period, 16 safe steps apart (26 attacked steps in a window of 42)
    if wrap:
        want_zeta = (30 - b.tau0 * 30) * 0.2
    else:
        want_zeta = max(21 - b.tau0 * 21, 26 - b.tau0 * 42) * 0.2
    assert zeta == pytest.approx(want_zeta, rel=1e-12)
    # launches per period: 2 (wrap: the one across the boundary counts once); windows across
    # the boundary hold at most these two, the rate over 10^9 steps is far below f0 T P = 200
    fT = b.f0 * 0.2
    if wrap:
        want_F = max(2 - fT * 400_000_000, 2 - fT * (P - 3 - 400_000_000), 1.0)
    else:
        want_F = max(2 - fT * (P - 30 - 7), 2 - fT * (P + 7 - (P - 30)))
    assert F == pytest.approx(want_F, rel=1e-12)
    assert ok is (zeta <= b.zeta0 and F <= b.F0)


def test_interval_window_metrics_match_the_per_step_reference_on_random_tiles():
    rng = np.random.default_rng(23)
    for _ in range(300):
        P = int(rng.integers(1, 40))
        mask = rng.random(P) < rng.uniform(0.05, 0.7)
        seq = AttackSequence.from_mask(mask, 0.2)
        tau0, f0 = float(rng.uniform(0.0, 1.2)), float(rng.uniform(0.0, 3.0))
        assert seq.tightest(tau0=tau0) == pytest.approx(
            brute_duration_excess(mask, tau0) * 0.2, abs=1e-12
        )
        two = np.tile(mask, 2)
        rep = AttackSequence.from_mask(two, 0.2)
        want_F = max(0.0, brute_count_excess(rep.starts, f0 * 0.2)) if rep.starts.size else 0.0
        got = seq.tightest_periodic(f0=f0)
        if math.isfinite(got):
            assert got == pytest.approx(want_F, abs=1e-12)
        got = seq.tightest_periodic(tau0=tau0)
        if math.isfinite(got):
            assert got == pytest.approx(brute_duration_excess(two, tau0) * 0.2, abs=1e-12)
        assert seq.attacked_steps == int(mask.sum())
        assert seq.attacked_fraction() == pytest.approx(mask.mean(), abs=1e-15)


@pytest.mark.parametrize("rtol", [math.nan, -1.0, math.inf, -math.inf])
@pytest.mark.parametrize("method", ["satisfies", "satisfies_periodic"])
def test_rtol_must_be_finite_and_nonnegative(method, rtol):
    with pytest.raises(ValueError, match="rtol"):
        getattr(issue_tile(), method)(ISSUE_BUDGET, rtol=rtol)
    assert getattr(issue_tile(), method)(ISSUE_BUDGET, rtol=0.0) in (True, False)
