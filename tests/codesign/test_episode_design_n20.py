"""Issue 22: the N = 20 range 2 episode design under 250 broadcasts, re-derived.

``co_design(BandwidthLimits(2), n=20, attack=GainAttack(), budget=DwellTime(12, 88),
certificate="episode", topologies=1)`` (only the first topology of the search: the leader
pins followers 1 and 2, follower ``i`` talks to ``i + 2``) returns the design below; it does
**not** reach consensus within 500 steps (no grid gain does on this topology, even
time-triggered; with the default ``topologies=2`` the ranking prefers the path's designs,
whose ``max_i |v_i − v_0|`` dips below 1e-2 once). Everything is recomputed here: the
certificate at the design's ``σ`` (one joint solve), every hand-enumerated automaton edge on
the dense 40-state loop in vehicle coordinates, the event-triggered loop (written here) under
the worst periodic schedule against the certified decay per period, and the broadcasts under
the reference attack.
"""

from __future__ import annotations

import numpy as np
import pytest
from _episode_dense import interleaved_chains, period_ratios, vehicle_lyapunov, worst_edge

from platoon_design import GainAttack, PlatoonModel, Topology
from platoon_design.attacks import AttackSequence
from platoon_design.codesign._episode import certify_dwell_episode
from platoon_design.codesign._inputs import _scenarios
from platoon_design.simulation import StaticTrigger, simulate

MODEL = PlatoonModel()
A_, G_ = 12, 88
N = 20
#: the design (inputs: its gain and certified σ; every figure is recomputed)
K = np.array([[0.029492773867786544, 1.2828217300623472]])
SIGMA = 4.537573687081401e-07
KG = np.array([[0.029492773867786544, 3.25]])


@pytest.fixture(scope="module")
def design():
    H = interleaved_chains(N, 2)
    top = Topology.from_edges(N, [(0, 1), (0, 2)] + [(i, i + 2) for i in range(1, N - 1)])
    np.testing.assert_array_equal(np.asarray(top.H, dtype=float), H)
    c = certify_dwell_episode(top, K, KG, max_attack=A_, min_gap=G_, sigma=SIGMA, model=MODEL)
    assert c is not None
    return {"top": top, "H": H, "c": c, "P": vehicle_lyapunov(H, c, A_ + G_)}


def test_every_edge_holds_on_the_dense_loop(design):
    worst = worst_edge(design["H"], design["c"], design["P"], MODEL, K, KG, SIGMA, A_, G_)
    assert worst <= 1e-8, worst


def test_worst_periodic_schedule_obeys_and_approaches_the_certified_decay(design):
    """From the dominant eigenvector of the σ = 0 worst period map (12 attacked, 88 safe
    steps), the triggered loop's ``V_R`` per period never beats the certified decay and
    comes within 10× of it."""
    c = design["c"]
    ratios = period_ratios(design["H"], design["P"][0], MODEL, K, KG, SIGMA, A_, G_)
    assert np.all(ratios <= c.period_decay * (1 + 1e-9)), (ratios, c.period_decay)
    assert ratios.max() >= c.period_decay / 10, (ratios, c.period_decay)


def test_reference_attack_broadcasts_under_250_without_consensus(design):
    """co_design's scenario (random initial state, seed 0) under the reference attack."""
    x0 = _scenarios(N, 500, None, 0, MODEL)[0]
    r = simulate(design["top"], K, trigger=StaticTrigger(SIGMA),
                 attack=(AttackSequence.reference(500), GainAttack()), steps=500,
                 initial_state=x0)  # fmt: skip
    assert float(r.average_count) <= 250.0
    assert not np.isfinite(r.consensus_time())  # the design does not reach consensus
