"""Issue 22: the episode route's lasting screen (``codesign._episode_search.lasting_screen``).

* the screen's pairs are the finer lattice's (``LASTING_REFINE · grid`` points per axis) and
  each carries the coarse grid whose finer lattice first holds it: the pairs of level
  ``≤ ℓ`` are exactly the screened pairs of the lattice ``LASTING_REFINE · ℓ``;
* its order is re-derived one pair at a time with :func:`simulate` (the attacked run at the
  closed-form cap ``σ*(K)``): the pairs whose consensus *lasts* (below ``10⁻²`` from some step
  to the end), fewest broadcasts first — not the pairs that only dip below once, nor those
  with no consensus (the scenario holds both kinds, ahead of the first lasting pair);
* the certification walk over it makes, level by level, the certifications every coarser
  ``grid`` would make (a fake certification counts them), so the winner of a coarser grid
  is kept.
"""

from __future__ import annotations

import math
import types
from dataclasses import replace

import numpy as np
import pytest

from platoon_design import GainAttack, PlatoonModel, Topology
from platoon_design.attacks import AttackSequence, DwellTime
from platoon_design.codesign import _episode_search as ES
from platoon_design.codesign import search as S
from platoon_design.codesign._inputs import _required, _scenarios, _Setup
from platoon_design.errors import InfeasibleDesignError
from platoon_design.simulation import StaticTrigger, simulate

MODEL = PlatoonModel()
KP = (0.02, 10.0)


def _setup(n: int, steps: int) -> _Setup:
    r_req, _ = _required(DwellTime(12, 88), GainAttack())
    return _Setup(
        model=MODEL, attack=GainAttack(), objective="min_broadcasts", r_req=r_req,
        required_decay=0.0, min_sigma=0.0, max_ct=None, provisional=0.5, candidates=1,
        steps=steps, x0s=_scenarios(n, steps, None, 0, MODEL),
        seq=AttackSequence.reference(steps), scheme="static", mu0=1.0, solver="CLARABEL", seed=0,
    )  # fmt: skip


KLASS = {"max_attack": 12, "min_gap": 88}
TOP = Topology.bidirectional(3)
GRID = 3


@pytest.fixture(scope="module")
def screened():
    setup = _setup(TOP.n, 500)
    info: dict = {}
    fine, order = ES.lasting_screen([TOP], KP, GRID, setup, KLASS, info)
    return setup, fine, order, info


def test_levels_are_the_coarse_grids_whose_finer_lattice_holds_the_pair(screened):
    setup, fine, _order, info = screened
    assert info["lasting"]["grid"] == ES.LASTING_REFINE * GRID == 6
    assert info["lasting"]["screened"] == len(fine)
    for ell in range(2, GRID + 1):
        lattice = S._screen([TOP], None, KP, ES.LASTING_REFINE * ell, replace(setup, r_req=None))
        lattice = ES.period_pool(lattice, [TOP], setup, 12, 88)
        want = sorted(K.tobytes() for _s, _b, _t, K in lattice)
        got = sorted(fine[i][3].tobytes() for i in range(len(fine)) if fine.levels[i] <= ell)
        assert got == want, ell
    assert set(fine.levels) == {2, 3}


def test_order_is_the_lasting_pairs_by_broadcasts_at_the_cap(screened):
    setup, fine, order, info = screened
    x0 = setup.x0s[0]
    rows, first_only, none = [], [], []
    for i, (s_star, _bl, _ti, K) in enumerate(fine):
        r = simulate(TOP, K, trigger=StaticTrigger(float(s_star)), attack=(setup.seq, GainAttack()),
                     steps=setup.steps, initial_state=x0)  # fmt: skip
        b = float(r.average_count)
        stays, first = r.consensus_time(rule="stays"), r.consensus_time(rule="first")
        if math.isfinite(stays):
            # by hand: the error stays below the tolerance from that step to the end
            err = np.asarray(r.consensus_error, dtype=float)
            k = round(stays / MODEL.sampling_time)
            assert np.all(err[k:] < 1e-2) and (k == 0 or err[k - 1] >= 1e-2)
            rows.append((b, *K.ravel().tolist(), i))
        elif math.isfinite(first):
            first_only.append(b)
        else:
            none.append(b)
    rows.sort()
    assert order == [r[-1] for r in rows]
    assert info["lasting"]["in_consensus"] == len(rows) > 0
    # the filter matters here: some pairs only dip below the tolerance once, some never do
    assert first_only and none


def test_walk_keeps_what_every_coarser_grid_certifies(monkeypatch):
    """The lasting walk, one certified pair per level: level-3 pairs lead the order; the
    level-2 pair a grid of 2 would certify is certified and kept too, each pair once (also
    a pair of both pools)."""
    calls = []

    def fake(top, K, s_star, setup, klass, faults, cache=None, budget_limit=None):
        calls.append(float(K[0, 0]))
        return types.SimpleNamespace(sigma=float(K[0, 0])), None

    monkeypatch.setattr(ES, "certify_one", fake)
    pool = S._Pool()
    pool.append((1.0, 1.0, 0, np.array([[9.0, 1.0]])))
    pool.levels.append(2)
    fine = S._Pool()
    for i, lev in enumerate([2, 2, 3, 3, 3]):
        fine.append((1.0, 1.0, 0, np.array([[float(i), 1.0]])))
        fine.levels.append(lev)
    fine.append((1.0, 1.0, 0, np.array([[9.0, 1.0]])))  # the main pool's pair
    fine.levels.append(2)
    setup = _setup(3, 20)
    info: dict = {}
    got, episodes = ES.certify_pool(pool, [0], [None], setup, info, KLASS,
                                    lasting=(fine, [2, 5, 3, 4, 0, 1]))  # fmt: skip
    # level 2: the main pool's pair (already certified) leads; level 3: pair 2
    assert [c.sigma for c, _ti, _K in got] == [9.0, 2.0]
    assert sorted(calls) == [2.0, 9.0]
    assert info["certify_attempts"] == 2 and info["lasting"]["certified"] == 1
    assert set(episodes) == {id(c) for c, _ti, _K in got}
    calls.clear()
    got, _ = ES.certify_pool(pool, [0], [None], setup, {}, KLASS, lasting=(fine, [2, 3, 4, 0, 1]))
    assert [c.sigma for c, _ti, _K in got] == [9.0, 0.0, 2.0]  # level 2's own, then level 3's
    assert sorted(calls) == [0.0, 2.0, 9.0]


def test_one_step_search_skipped_where_the_budget_limit_rules_it_out(screened, monkeypatch):
    """A pair whose spectral limit of any one-step budget is below the class's fraction: with
    no episode certificate, :func:`certify_one` runs the one-step ``σ`` search only without
    that limit, and the search then fails (so skipping it loses nothing)."""
    setup, fine, _order, _info = screened
    s_star, bl, _ti, K = next(p for p in fine if p[1] <= setup.r_req)
    outcomes = []
    real = ES.largest_sigma_modal

    def spy(*args, **kwargs):
        try:
            out = real(*args, **kwargs)
        except InfeasibleDesignError as exc:
            outcomes.append(type(exc).__name__)
            raise
        outcomes.append(out)
        return out

    monkeypatch.setattr(ES, "largest_sigma_modal", spy)
    monkeypatch.setattr(ES, "largest_sigma_episode", lambda *a, **k: None)  # no episode σ
    assert ES.certify_one(TOP, K, s_star, setup, KLASS, [], {}, budget_limit=bl) is None
    assert outcomes == []
    assert ES.certify_one(TOP, K, s_star, setup, KLASS, [], {}, budget_limit=None) is None
    assert outcomes == ["InfeasibleDesignError"]
