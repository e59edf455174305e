"""Issue 22: an N = 20 range 3 episode design under 250 broadcasts whose consensus lasts.

``co_design(BandwidthLimits(3), n=20, attack=GainAttack(), budget=DwellTime(12, 88),
certificate="episode", topologies=1, candidates=5, max_consensus_time=100.0, gain=GAINS)``
(``GAINS``: the five gains, to 5 digits, of the search's lattice at ``grid=28`` on the first topology of
the search (the leader pins followers 1, 2 and 3, follower ``i`` talks to ``i + 3``) whose
reference attack at the closed-form ``σ*(K)`` stays in consensus with at most 250
broadcasts, ``benchmarks/bench_codesign_episode.py --stays-pool 28:5``) certifies three of
them and returns the design below (``co_design`` certifies and ranks them in about 30 s).
The three it certifies are not in the default ``grid=14`` lattice; with ``candidates=8`` and
``max_consensus_time=100.0`` its designs in consensus all have ``k_p > 0.2`` and more
broadcasts (the bench prints both).

Everything is recomputed here: the certificate at the design's ``σ`` (one joint solve),
every hand-enumerated automaton edge on the dense 40-state loop in vehicle coordinates, the
event-triggered loop (written here) under the worst periodic schedule against the certified
decay per period, and, with the same hand-written loop, the reference attack's broadcasts
and its lasting consensus (``max_i |v_i − v_0| < 10⁻²`` from some step to step 500). Without
the attack the design does **not** reach consensus within 500 steps (asserted: the claim is
for the attacked run only). The lasting consensus is the scenario's, not the design's in
general: on this topology every gain that keeps the ``λ_max`` mode stable needs more than 500
steps to shrink a worst slow-mode error by ``E(0)/10⁻²`` (``--limits``, ``--stays-pool``), and from the other
seeds' initial states the design stays in consensus in some runs only (``--stays-pool``
prints how many).
"""

from __future__ import annotations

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
from platoon_design.attacks import AttackSequence
from platoon_design.codesign._episode import certify_dwell_episode
from platoon_design.codesign._inputs import _scenarios
from platoon_design.simulation import StaticTrigger, simulate

MODEL = PlatoonModel()
A_, G_ = 12, 88
N = 20
STEPS = 500
TOL = 1e-2
#: the design (inputs: its gain and certified σ; every figure is recomputed)
K = np.array([[0.07788, 1.80663]])
SIGMA = 8.446390868423574e-06
KG = np.array([[0.07788, 3.25]])


@pytest.fixture(scope="module")
def design():
    H = interleaved_chains(N, 3)
    edges = [(0, 1), (0, 2), (0, 3)] + [(i, i + 3) for i in range(1, N - 2)]
    top = Topology.from_edges(N, edges)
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


def stays_from(err) -> int | None:
    """First step after which ``err`` stays below the tolerance to the end (``None``: never)."""
    above = np.flatnonzero(err >= TOL)
    if above.size == 0:
        return 0
    k = int(above[-1]) + 1
    return k if k < err.size else None


def test_reference_attack_under_250_broadcasts_with_lasting_consensus(design):
    """co_design's scenario (random initial state, seed 0) under the reference attack: the
    hand-written loop broadcasts at most 250 times per vehicle and its velocity errors stay
    below 1e-2 from a step before 500 on; ``simulate`` agrees. Without the attack the
    errors are still above the tolerance at step 500."""
    x0 = _scenarios(N, STEPS, None, 0, MODEL)[0]
    seq = AttackSequence.reference(STEPS)
    r = simulate(design["top"], K, trigger=StaticTrigger(SIGMA), attack=(seq, GainAttack()),
                 steps=STEPS, initial_state=x0)  # fmt: skip
    d0 = np.asarray(r.tracking_errors[0], dtype=float).reshape(N, 2)
    mask = np.asarray(seq.mask, dtype=bool)
    traj, count = simulate_trigger(design["H"], MODEL, K, KG, SIGMA, mask, d0)
    err = np.abs(traj[:, :, 1]).max(axis=1)  # max_i |v_i − v_0| per step
    k = stays_from(err)
    assert k is not None and k <= STEPS, err[-5:]
    assert err[:k].max() >= TOL  # not trivially in consensus from the start
    assert float(count.mean()) <= 250.0, count.mean()
    # the library's simulation of the same run: the same trajectory to rounding until a
    # trigger decision at the threshold flips (after step 150 here), then another run of the
    # same design that also stays in consensus under 250 broadcasts
    te = np.asarray(r.tracking_errors, dtype=float).reshape(-1, N, 2)
    np.testing.assert_allclose(te[:150], traj[:150], rtol=0, atol=1e-9)
    k_lib = stays_from(np.asarray(r.consensus_error, dtype=float))
    assert k_lib is not None and k_lib <= STEPS
    assert r.consensus_time(rule="stays") == pytest.approx(k_lib * MODEL.sampling_time, abs=1e-9)
    assert float(r.average_count) <= 250.0
    assert abs(float(r.average_count) - float(count.mean())) <= 1.0
    free, _ = simulate_trigger(design["H"], MODEL, K, KG, SIGMA, np.zeros(STEPS, dtype=bool), d0)
    assert stays_from(np.abs(free[:, :, 1]).max(axis=1)) is None
