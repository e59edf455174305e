"""The multi-episode word search of the average family (tolerance.words).

References: ``AttackSequence.satisfies_periodic`` (itself tested against brute force over
many repetitions in tests/test_attacks.py) for every admissibility claim, the kron-built
2N loop of ``_reference`` for every spectral radius, ``simulate`` for the replays.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from platoon_design.attacks import AttackBudget, AttackSequence
from platoon_design.tolerance import ToleranceOptions, WordSearchOptions
from platoon_design.tolerance import words as words_mod
from platoon_design.tolerance._loops import modal_loops
from platoon_design.tolerance.counterexamples import _word_mask
from platoon_design.tolerance.search import exact_min_tau0, search_average
from platoon_design.tolerance.words import greedy_gaps, search_words, word_tau_min

from ._reference import KV_ATTACK, full_loop, rho, word_map

#: The schedules quoted in issue 13 as diverging below the reported falsified budget.
ISSUE_WORD = ((19, 51), (19, 137), (19, 55))
#: A tile quoted there as accepted on its own although its repetition breaks Assumption 3.
ISSUE_BAD_TILE = ((16, 32), (20, 131))


def tile(word, T=0.2) -> AttackSequence:
    return AttackSequence.from_mask(_word_mask(word), T)


def with_tau(b: AttackBudget, tau: float) -> AttackBudget:
    return AttackBudget(b.zeta0, tau, b.F0, b.f0)


@pytest.fixture(scope="module")
def paper_loops(bd6):
    topo, gd = bd6
    Kg = gd.K.copy()
    Kg[0, 1] = KV_ATTACK
    return modal_loops(topo, gd.model, gd.K, Kg)


@pytest.fixture(scope="module")
def paper_words(paper_loops):
    b = AttackBudget.paper_example1()
    grid_tau, _ = search_average(paper_loops, b, 0.2, max_attack=400, max_gap=1000, episodes=3)
    found = search_words(paper_loops, b, 0.2, WordSearchOptions(), max_attack=400, below=grid_tau)
    return grid_tau, found


# ---------------------------------------------------------------------------- admissibility
def test_closed_form_tau_min_agrees_with_the_periodic_check():
    """τ_min of random words: admissible a hair above, not a hair below (or never)."""
    rng = np.random.default_rng(13)
    b = AttackBudget.paper_example1()
    sb = b.per_step(0.2)
    seen = {"finite": 0, "inf": 0}
    for _ in range(120):
        k = int(rng.integers(3, 6))
        L = rng.integers(1, 26, size=(1, k))
        J = rng.integers(1, 160, size=(1, k))
        word = tuple(zip(L[0].tolist(), J[0].tolist(), strict=True))
        t = float(word_tau_min(L, J, sb)[0])
        if math.isfinite(t):
            seen["finite"] += 1
            assert tile(word).satisfies_periodic(with_tau(b, t * (1 + 1e-9) + 1e-12))
            assert not tile(word).satisfies_periodic(with_tau(b, t * (1 - 1e-6)))
            assert exact_min_tau0(word, b, 0.2) == pytest.approx(t, rel=1e-8)
        else:
            seen["inf"] += 1
            assert not tile(word).satisfies_periodic(with_tau(b, 0.999))
            assert exact_min_tau0(word, b, 0.2) == math.inf
    assert seen["finite"] >= 20 and seen["inf"] >= 20, seen


def test_greedy_gaps_are_admissible_and_each_one_is_shortest():
    b = AttackBudget.paper_example1()
    sb = b.per_step(0.2)
    rng = np.random.default_rng(5)
    for tau in (0.2, 0.26, 0.35):
        L = rng.integers(1, math.floor(sb.zeta / (1 - tau)) + 1, size=(25, 4))
        J = greedy_gaps(L, tau, sb)
        for Lw, Jw in zip(L, J, strict=True):
            word = tuple(zip(Lw.tolist(), Jw.tolist(), strict=True))
            assert tile(word).satisfies_periodic(with_tau(b, tau * (1 + 1e-9)))
            shorter_rest = (*word[:-1], (word[-1][0], word[-1][1] - 1))
            if shorter_rest[-1][1] >= 1:
                assert not tile(shorter_rest).satisfies_periodic(with_tau(b, tau))
            for i in range(3):  # attack i+1 one step earlier: gap i shorter, gap i+1 longer
                if word[i][1] > 1:
                    w2 = list(word)
                    w2[i] = (word[i][0], word[i][1] - 1)
                    w2[i + 1] = (word[i + 1][0], word[i + 1][1] + 1)
                    assert not tile(tuple(w2)).satisfies_periodic(with_tau(b, tau))


def test_issue_bad_tile_is_rejected_for_every_tau0():
    """Accepted by satisfies on its own, rejected by the periodic check and by the search."""
    b = AttackBudget.paper_example1()
    t = tile(ISSUE_BAD_TILE)
    assert t.satisfies(with_tau(b, 0.31)) and not t.satisfies_periodic(with_tau(b, 0.31))
    assert exact_min_tau0(ISSUE_BAD_TILE, b, 0.2) == math.inf
    L = np.array([[e[0] for e in ISSUE_BAD_TILE]])
    J = np.array([[e[1] for e in ISSUE_BAD_TILE]])
    assert word_tau_min(L, J, b.per_step(0.2))[0] == math.inf


# ---------------------------------------------------------------------------- the search
def test_issue_schedule_diverges_and_is_admissible_near_0_26(bd6):
    """The quoted schedule, computed here: admissible from τ₀ ≈ 0.258, ρ > 1 (2N reference)."""
    topo, gd = bd6
    b = AttackBudget.paper_example1()
    tau_issue = exact_min_tau0(ISSUE_WORD, b, 0.2)
    assert 0.25 < tau_issue < 0.265
    assert tile(ISSUE_WORD).satisfies_periodic(with_tau(b, tau_issue))
    S, G = full_loop(topo, gd.K, KV_ATTACK)
    assert rho(word_map(S, G, ISSUE_WORD)) > 1.0


def test_word_search_beats_the_issue_schedule_and_the_grid(paper_words, bd6):
    topo, gd = bd6
    grid_tau, found = paper_words
    b = AttackBudget.paper_example1()
    assert found is not None
    tau_f, word = found
    assert tau_f <= exact_min_tau0(ISSUE_WORD, b, 0.2) < grid_tau
    assert 3 <= len(word.episodes) <= 5
    # admissible for the repetition at tau_f, and tight (1e-6 less is not)
    assert tile(word.episodes).satisfies_periodic(with_tau(b, tau_f))
    assert not tile(word.episodes).satisfies_periodic(with_tau(b, tau_f * (1 - 1e-6)))
    # diverges: reference 2N period map
    S, G = full_loop(topo, gd.K, KV_ATTACK)
    assert rho(word_map(S, G, word.episodes)) == pytest.approx(word.rho, rel=1e-9)
    assert word.rho > 1.0


def test_word_search_stops_at_its_time_limit(paper_loops, monkeypatch):
    """With no time left the search returns its first diverging word, unrefined."""

    def no_descent(*args, **kwargs):
        raise AssertionError("local moves must not run after the deadline")

    monkeypatch.setattr(words_mod, "_descend", no_descent)
    with pytest.raises(AssertionError, match="local moves"):
        search_words(
            paper_loops, AttackBudget.paper_example1(), 0.2, WordSearchOptions(), max_attack=400
        )
    opts = WordSearchOptions(time_limit=1e-9)
    monkeypatch.setattr(words_mod, "_clock", _clock_past_deadline())
    tau, word = search_words(paper_loops, AttackBudget.paper_example1(), 0.2, opts, max_attack=400)
    assert tile(word.episodes).satisfies_periodic(with_tau(AttackBudget.paper_example1(), tau))


def _clock_past_deadline():
    """perf_counter that jumps one hour after its first call (every deadline is past)."""
    calls = {"n": 0}

    def clock():
        calls["n"] += 1
        return 0.0 if calls["n"] == 1 else 3600.0

    return clock


def test_paper_average_bracket_is_tight(paper_average):
    """Acceptance of issue 13: falsified / certified ≤ 1.15 for the paper's gain at σ = 0."""
    res = paper_average
    assert res.ratio <= 1.15
    assert res.falsified_budget < exact_min_tau0(ISSUE_WORD, AttackBudget.paper_example1(), 0.2)
    for ce in res.counterexamples:  # every periodic counterexample: admissible repetition
        word_tile = AttackSequence.from_mask(ce.sequence.mask[: ce.period], 0.2)
        assert word_tile.satisfies_periodic(AttackBudget(**ce.within))
        assert ce.replay().diverges()


# ---------------------------------------------------------------------------- options
def test_word_search_options_are_checked_and_round_trip():
    with pytest.raises(ValueError, match="max_episodes"):
        WordSearchOptions(min_episodes=4, max_episodes=3)
    with pytest.raises(TypeError, match="moves"):
        WordSearchOptions(moves="ab")
    with pytest.raises(ValueError, match="time_limit"):
        WordSearchOptions(time_limit=0.0)
    with pytest.raises(TypeError, match="word_search"):
        ToleranceOptions(word_search=3)
    with pytest.raises(ValueError, match="rho_grid"):
        ToleranceOptions(rho_grid=(0.99, 1.5))
    for o in (ToleranceOptions(), ToleranceOptions(word_search=None)):
        assert ToleranceOptions.from_dict(o.to_dict()) == o
