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

from platoon_design import GainAttack, PlatoonModel, Topology
from platoon_design.attacks import AttackSequence
from platoon_design.codesign._episode import certify_dwell_episode, dwell_edges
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


def h_three_chains(n: int) -> np.ndarray:
    """``H`` of the three interleaved chains, entry by entry."""
    H = np.zeros((n, n))
    for i in range(1, n + 1):
        for j in (i - 3, i + 3):
            if 1 <= j <= n:
                H[i - 1, i - 1] += 1.0
                H[i - 1, j - 1] = -1.0
        if i <= 3:
            H[i - 1, i - 1] += 1.0
    return H


def hand_edges(a, g):
    """The automaton of D(a, g): R = 0, A_k = k, S_k = a + k (as in the certificate test)."""
    out = [(0, 0, "S"), (0, 1, "G")]
    out += [(k, k + 1, "G") for k in range(1, a)]
    out += [(k, a + 1, "S") for k in range(1, a + 1)]
    out += [(a + k, a + k + 1, "S") for k in range(1, g - 1)]
    out += [(a + g - 1, 0, "S")]
    return out


@pytest.fixture(scope="module")
def design():
    H = h_three_chains(N)
    edges = [(0, 1), (0, 2), (0, 3)] + [(i, i + 3) for i in range(1, N - 2)]
    top = Topology.from_edges(N, edges)
    np.testing.assert_array_equal(np.asarray(top.H, dtype=float), H)
    c = certify_dwell_episode(top, K, KG, max_attack=A_, min_gap=G_, sigma=SIGMA, model=MODEL)
    assert c is not None
    w, U = np.linalg.eigh(H)
    UI = np.kron(U, np.eye(2))

    def full_P(q):
        D = np.zeros((2 * N, 2 * N))
        for j, x in enumerate(w):
            D[2 * j : 2 * j + 2, 2 * j : 2 * j + 2] = c.P[int(np.argmin(np.abs(c.lambdas - x))), q]
        return UI @ D @ UI.T

    return {"top": top, "H": H, "c": c, "P": [full_P(q) for q in range(A_ + G_)]}


def test_every_edge_holds_on_the_dense_loop(design):
    H, c, Ps = design["H"], design["c"], design["P"]
    A, B = MODEL.A, MODEL.B
    I = np.eye(N)
    maps = {}
    for kind, Kt in (("S", K), ("G", KG)):
        maps[kind] = np.hstack([np.kron(I, A) - np.kron(H, B @ Kt), -np.kron(H, B @ Kt)])
    Q = np.kron(H, np.eye(2))
    QQ = np.hstack([Q, Q])
    Z = np.zeros((2 * N, 2 * N))
    C = SIGMA * QQ.T @ QQ - np.block([[Z, Z], [Z, np.eye(2 * N)]])
    src, dst, att = dwell_edges(A_, G_)
    tau = {(int(s), int(d)): float(t) for s, d, t in zip(src, dst, c.tau, strict=True)}
    kinds = {(int(s), int(d)): ("G" if a else "S") for s, d, a in zip(src, dst, att, strict=True)}
    hand = hand_edges(A_, G_)
    assert {(s, d): k for s, d, k in hand} == kinds  # the same automaton, edge for edge
    worst = -np.inf
    for s, d, kind in hand:
        M = maps[kind]
        L = M.T @ Ps[d] @ M - c.step_factor * (1 + 1e-7) * np.block([[Ps[s], Z], [Z, Z]])
        worst = max(worst, np.linalg.eigvalsh(L + tau[s, d] * C).max() / np.abs(Ps[s]).max())
    assert worst <= 1e-8, worst


def simulate_trigger(H, sigma, mask, x0):
    """The event-triggered loop in δ coordinates (predictor hold), written here: per step,
    every vehicle whose ``‖e_i‖² > σ‖q̂_i‖²`` broadcasts, repeated until none does.
    Returns the trajectory and the broadcasts of each vehicle."""
    A, B = MODEL.A, MODEL.B
    d, xh = x0.copy(), x0.copy()
    out = [d.copy()]
    count = np.zeros(H.shape[0])
    for t in range(mask.size):
        sent = np.zeros(H.shape[0], dtype=bool)
        while True:
            q = -(H @ xh)
            e = xh - d
            bad = (e**2).sum(1) > sigma * (q**2).sum(1) + 1e-300
            if not bad.any():
                break
            xh[bad] = d[bad]
            sent |= bad
        if t >= 1:
            count += sent
        u = (q @ (KG if mask[t] else K).T).ravel()
        d = d @ A.T + np.outer(u, B.ravel())
        xh = xh @ A.T
        out.append(d.copy())
    return np.array(out), count


def test_worst_periodic_schedule_obeys_and_approaches_the_certified_decay(design):
    """From the dominant eigenvector of the σ = 0 worst period map (12 attacked, 88 safe
    steps), the triggered loop's ``V_R`` per period never beats the certified decay and
    comes within 10× of it."""
    H, c, PR = design["H"], design["c"], design["P"][0]
    A, B = MODEL.A, MODEL.B
    I = np.eye(N)
    S = np.kron(I, A) - np.kron(H, B @ K)
    G = np.kron(I, A) - np.kron(H, B @ KG)
    Phi = np.linalg.matrix_power(S, G_) @ np.linalg.matrix_power(G, A_)
    w, V = np.linalg.eig(Phi)
    x0 = np.real(V[:, int(np.argmax(np.abs(w)))]).reshape(N, 2)
    periods = 4
    mask = np.tile(np.r_[np.ones(A_, bool), np.zeros(G_, bool)], periods)
    traj, _ = simulate_trigger(H, SIGMA, mask, x0)
    Vs = np.array([traj[p * (A_ + G_)].ravel() @ PR @ traj[p * (A_ + G_)].ravel()
                   for p in range(periods + 1)])  # fmt: skip
    ratios = Vs[1:] / Vs[:-1]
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
    traj, count = simulate_trigger(design["H"], SIGMA, mask, d0)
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
    free, _ = simulate_trigger(design["H"], SIGMA, np.zeros(STEPS, dtype=bool), d0)
    assert stays_from(np.abs(free[:, :, 1]).max(axis=1)) is None
