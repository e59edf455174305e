"""Issue 22: the episode co-design with ``consensus_runs="attack"`` reaches the finer
lattice's frugal design whose consensus lasts (the mechanism of the N = 20 range 3 design, on
a scenario small enough for the suite).

``co_design(BD(3), attack=GainAttack(), budget=DwellTime(2, 18), certificate="episode",
consensus_runs="attack", grid=4, candidates=1, steps=200, attack_sequence=<2 attacked steps
every 20>)``: every other argument is the default. Its winner comes from the lasting screen's lattice (``grid = 8``),
not from the ``grid = 4`` lattice, and re-derived here independently of the package:

* its certificate: every hand-listed automaton edge on the dense 6-state loop in vehicle
  coordinates (``_episode_dense.worst_edge``), and the worst periodic schedule's triggered
  loop never beating the certified decay per period;
* the attacked run of co_design's scenario, with the loop written here: the velocity errors
  stay below ``10⁻²`` from a step before 200 to the end, with fewer broadcasts than every
  certified design of the ``grid = 4`` lattice whose consensus lasts (each re-run with the
  same loop).

With ``consensus_runs="attack"`` the ranking gates consensus on the attacked run (the
certified class's): ``search["consensus_runs"]``, and ``_rank`` itself on a fixed table of
runs. The default (``"every"``) runs no lasting screen.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from _episode_dense import (
    interleaved_chains,
    period_ratios,
    simulate_trigger,
    vehicle_lyapunov,
    worst_edge,
)

from platoon_design import GainAttack, PlatoonModel, Topology
from platoon_design.attacks import AttackSequence, DwellTime
from platoon_design.codesign import co_design
from platoon_design.codesign import rank as R
from platoon_design.codesign.search import _gain_grid
from platoon_design.simulation import random_initial_state

MODEL = PlatoonModel()
A_, G_, STEPS, N = 2, 18, 200, 3
TOL = 1e-2
SEQ = AttackSequence.periodic(A_ + G_, A_, STEPS)


@pytest.fixture(scope="module")
def design():
    top = Topology.bidirectional(N)
    d = co_design(top, attack=GainAttack(), budget=DwellTime(A_, G_), certificate="episode",
                  consensus_runs="attack", grid=4, candidates=1, steps=STEPS,
                  attack_sequence=SEQ)  # fmt: skip
    H = interleaved_chains(N, 1)
    np.testing.assert_array_equal(np.asarray(top.H, dtype=float), H)
    return d, H


def _in_lattice(K, grid) -> bool:
    lam_max = float(np.max(Topology.bidirectional(N).eigenvalues))
    return bool(np.any(np.all(_gain_grid(MODEL, lam_max, (0.02, 10.0), grid) == K, axis=1)))


def _attacked_run(H, K, sigma):
    """The hand-written loop from co_design's scenario (random initial state of seed 0):
    ``(max_i |v_i − v_0| per step, mean broadcasts per vehicle)``."""
    x0 = random_initial_state(N, 0, spacing=20.0)
    d0 = np.column_stack([x0[1:, 0] - x0[0, 0] + 20.0 * np.arange(1, N + 1), x0[1:, 1] - x0[0, 1]])
    KG = np.array(K, dtype=float).reshape(1, 2).copy()
    KG[0, 1] = GainAttack().attacked_kv
    traj, count = simulate_trigger(H, MODEL, np.reshape(K, (1, 2)), KG, sigma,
                                   np.asarray(SEQ.mask, dtype=bool), d0)  # fmt: skip
    return np.abs(traj[:, :, 1]).max(axis=1), float(count.mean())


def _stays_from(err):
    above = np.flatnonzero(err >= TOL)
    k = 0 if above.size == 0 else int(above[-1]) + 1
    return k if k < err.size else None


def test_the_winner_comes_from_the_finer_lattice(design):
    d, _H = design
    assert d.search["lasting"]["grid"] == 8 and d.search["lasting"]["certified"] >= 1
    assert not _in_lattice(d.K, 4) and _in_lattice(d.K, 8)


def test_its_certificate_holds_on_the_dense_loop(design):
    d, H = design
    ep = d.episode
    assert ep is not None and ep.sigma == d.sigma
    K, KG = d.K, d.K.copy()
    KG[0, 1] = d.attacked_kv
    worst = worst_edge(H, ep, vehicle_lyapunov(H, ep, A_ + G_), MODEL, K, KG, ep.sigma, A_, G_)
    assert worst <= 1e-8, worst
    P = vehicle_lyapunov(H, ep, A_ + G_)[0]
    ratios = period_ratios(H, P, MODEL, K, KG, ep.sigma, A_, G_)
    assert np.all(ratios <= ep.period_decay * (1 + 1e-9)), (ratios, ep.period_decay)


def test_its_consensus_lasts_with_fewer_broadcasts_than_the_coarse_lattice(design):
    d, H = design
    err, b = _attacked_run(H, d.K, d.sigma)
    k = _stays_from(err)
    assert k is not None and err[:k].max() >= TOL  # lasts to step 200, not from the start
    assert abs(b - d.broadcasts["attack"]) <= 1.0, (b, d.broadcasts)
    assert d.consensus_time["attack"] == pytest.approx(k * MODEL.sampling_time, abs=0.21)
    coarse = [r for r in d.search["ranking"] if _in_lattice(np.array([r["K"]]), 4)]
    lasting = 0
    for r in coarse:  # the grid-4 lattice's certified designs, re-run with the same loop
        err_r, b_r = _attacked_run(H, r["K"], r["sigma"])
        if _stays_from(err_r) is not None:
            lasting += 1
            assert b < b_r, (b, r)
    assert lasting >= 1


def test_the_episode_ranking_gates_consensus_on_the_attacked_run(design, monkeypatch):
    d, _H = design
    assert d.search["consensus_runs"] == ["attack"]
    runs = {  # K[0, 0] -> (broadcasts, consensus times) of a fixed table
        1.0: ({"no_attack": 100.0, "attack": 120.0}, {"no_attack": math.nan, "attack": 30.0}),
        2.0: ({"no_attack": 150.0, "attack": 160.0}, {"no_attack": 20.0, "attack": 25.0}),
    }
    monkeypatch.setattr(R, "_run", lambda top, K, sigma, setup: runs[float(K[0, 0])])
    setup = type("S", (), {"scheme": "static", "objective": "min_broadcasts", "max_ct": None})
    cert = type("C", (), {"sigma": 1e-3, "budget": 0.1})
    certified = [(cert, 0, np.array([[2.0, 1.0]])), (cert, 0, np.array([[1.0, 1.0]]))]
    by_attack, _ = R._rank(certified, [None], setup, {"simulate": 0.0}, runs=("attack",))
    by_every, _ = R._rank(certified, [None], setup, {"simulate": 0.0})
    assert [x[3][0, 0] for x in by_attack] == [1.0, 2.0]  # the frugal one, consensus under attack
    assert [x[3][0, 0] for x in by_every] == [2.0, 1.0]


def test_consensus_runs_is_an_option():
    """``consensus_runs``: ``"every"`` (the default) gates every run, ``"attack"`` the attacked
    runs (recorded); a bad value (the former ``"auto"`` too) or ``"attack"`` without an attack
    is refused by name; the default episode search runs no lasting screen."""
    top, K = Topology.bidirectional(2), [[0.4472136, 2.0]]
    kw = {"gain": K, "steps": 40, "objective": "max_sigma"}
    for runs, want in ((None, ["no_attack", "attack"]), ("attack", ["attack"])):
        opt = {} if runs is None else {"consensus_runs": runs}
        d = co_design(top, attack=GainAttack(), **opt, **kw)
        assert d.search["consensus_runs"] == want
    ep = {"budget": DwellTime(A_, G_), "certificate": "episode", "grid": 3, "candidates": 1,
          "steps": 40, "attack_sequence": AttackSequence.periodic(A_ + G_, A_, 40)}  # fmt: skip
    default = co_design(Topology.bidirectional(N), attack=GainAttack(), **ep)
    assert "lasting" not in default.search
    assert default.search["consensus_runs"] == ["no_attack", "attack"]
    for bad in ("nominal", "auto"):
        with pytest.raises(ValueError, match="consensus_runs"):
            co_design(top, attack=GainAttack(), consensus_runs=bad, **kw)
    assert co_design(top, attack=None, **kw).search["consensus_runs"] == ["no_attack"]
    with pytest.raises(ValueError, match="consensus_runs"):
        co_design(top, attack=None, consensus_runs="attack", **kw)


def test_a_coarser_grid_returns_no_better_design(design):
    """Monotone in ``grid`` with the lasting screen: the same call at ``grid=3`` ranks no
    better by the ranking's own key (consensus of the attacked run, then mean broadcasts)."""
    d, _H = design
    c = co_design(Topology.bidirectional(N), attack=GainAttack(), budget=DwellTime(A_, G_),
                  certificate="episode", consensus_runs="attack", grid=3, candidates=1,
                  steps=STEPS, attack_sequence=SEQ)  # fmt: skip

    def key(x):
        late = not math.isfinite(x.consensus_time["attack"])
        return (late, float(np.mean(list(x.broadcasts.values()))))

    assert key(d) <= key(c), (key(d), key(c))
