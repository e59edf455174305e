"""Issue 20.2: ``attack_tolerance`` on n-state vehicle models (the actuator-lag model and a
3-state ``from_continuous`` model), undirected and directed, ``σ = 0`` and ``σ > 0``.

Every certificate is confirmed by a dense check written here, on the whole ``nN``-state
error system rebuilt from ``A, B, K, H`` with ``numpy.kron`` (``S = I⊗A − H⊗BK``; the
attacked map with ``K[0, 1]`` overwritten):

* the node functions in full coordinates — the full form's ``P_q``, or for the modal form
  ``(U⊗I) blkdiag_l(P_{l,q}) (U⊗I)ᵀ`` with the orthonormal eigenvectors ``U`` of ``H``;
* ``σ = 0``: every automaton edge's ``λ_max(M_eᵀP_{q'}M_e, P_q) < 1`` (scipy's generalized
  eigensolver, ``M_e = S^ℓ`` or ``G``), and every periodic schedule of one or two
  episodes of the certified class ``D(a, g_c)`` (gaps ``g_c … g_c + 2``, the worst ones:
  the shortest gaps) has a one-period map with spectral radius below one;
* ``σ > 0``: the lifted S-procedure matrix of every edge, assembled here step by step in
  full coordinates from the trigger rule per vehicle (``‖e_i‖² ≤ σ‖q̂_i‖²`` over the ``n``
  states of vehicle ``i``; full form) or aggregated (modal form), with the returned
  multipliers, is negative semidefinite at the returned contraction ``< 1``;
* the falsified end: the counterexample's word, rebuilt here, has ``ρ > 1`` and lies in
  the class it claims, and its replay in ``simulate`` follows the prediction.

A forged node matrix, a certificate relabelled for two-state vehicles and a certificate
moved to the lag model of another time constant are refused by ``from_dict``.
"""

from __future__ import annotations

import copy
import functools
import itertools
import json
import warnings

import numpy as np
import pytest
import scipy.linalg as sla

from platoon_design import GainAttack, PlatoonModel, Topology, design_gains
from platoon_design.errors import SerializationError
from platoon_design.tolerance import DwellTime, ToleranceResult, attack_tolerance

KV = -6.0  # the attacked velocity gain: a sign-flipped k_v destabilises every model here
A_MAX = 3  # attacks of at most three steps (the full nN-state SDPs stay small)
SIGMA = 1e-6
LAG = PlatoonModel.actuator_lag(0.2, tau=0.5)
#: ṗ = v, v̇ = −0.1 v + a, ȧ = 2(u − a): a lag model with drag, sampled by from_continuous
DRAG = PlatoonModel.from_continuous(
    [[0.0, 1.0, 0.0], [0.0, -0.1, 1.0], [0.0, 0.0, -2.0]], [[0.0], [0.0], [2.0]], 0.2
)
MODELS = {"lag": LAG, "drag": DRAG}
TOPOLOGIES = {
    "BD5": Topology.bidirectional(5),
    "BD3": Topology.bidirectional(3),
    "PF5": Topology.predecessor_following(5),
    "PLF5": Topology.predecessor_leader_following(5),
    # σ > 0 in the full form: lifted LMIs of size nN(1 + segment) = 27 at N = 3; at N = 5
    # (45) one query takes 70-250 s on this machine (measured at load 14), too slow here
    "PF3": Topology.predecessor_following(3),
    "PLF3": Topology.predecessor_leader_following(3),
}
#: The query gap of each case: near its certified gap, so that the bisection is short.
QUERY_GAP = 6


@functools.cache
def _gd(top: str, model: str):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return design_gains(TOPOLOGIES[top], MODELS[model])


@functools.cache
def _result(top: str, model: str, sigma: float):
    with warnings.catch_warnings():  # a failed solve of a class not certified: noted
        warnings.simplefilter("ignore")
        return attack_tolerance(
            _gd(top, model),
            sigma,
            attack=(DwellTime(A_MAX, QUERY_GAP), GainAttack(attacked_kv=KV)),
            one_step=False,
            segment=2,
            max_gap=32,
        )


# ---------------------------------------------------------------------------- references
def dense_maps(gd):
    """``(S, G, E_S, E_G)`` of the whole platoon, from kron products."""
    top, m = gd.topology, gd.model
    n = top.n
    K = np.asarray(gd.K, dtype=float)
    Kg = K.copy()
    Kg[0, 1] = KV
    out = []
    for Ki in (K, Kg):
        E = -np.kron(top.H, m.B @ Ki)
        out.append((np.kron(np.eye(n), m.A) + E, E))
    (S, ES), (G, EG) = out
    return S, G, ES, EG


def full_node_matrices(res, gd):
    """Node matrices of the certificate(s) in full ``nN`` coordinates."""
    if res.method == "full":
        (cert,) = res.certificates
        return np.asarray(cert.P)
    lam, U = np.linalg.eigh(gd.topology.H)
    assert np.all(np.diff(lam) > 1e-9)  # distinct: one certificate per eigenvalue
    assert [c.eigenvalue for c in res.certificates] == pytest.approx(lam, rel=1e-12)
    nx = gd.model.n_states
    W = np.kron(U, np.eye(nx))
    blocks = np.stack([np.asarray(c.P) for c in res.certificates], axis=1)  # (q, l, nx, nx)
    return np.stack([W @ sla.block_diag(*b) @ W.T for b in blocks])


def lifted_dense(M, E, Q, sigma, length, groups):
    """``(R0, Rend, C)`` of ``length`` steps ``δ⁺ = Mδ + Ee`` on ``z = (δ, ê_1, …)``,
    ``e_k = √σ ê_k``, with one constraint ``‖[Q(δ_k + e_k)]_r‖² − ‖[ê_k]_r‖² ≥ 0`` per step
    and row group ``r`` (step-major, as the multipliers are stored)."""
    d = M.shape[0]
    D = d * (1 + length)
    R0 = np.zeros((d, D))
    R0[:, :d] = np.eye(d)
    R, C = R0.copy(), []
    for k in range(length):
        Jh = np.zeros((d, D))
        Jh[:, d * (k + 1) : d * (k + 2)] = np.eye(d)
        q = Q @ (R + np.sqrt(sigma) * Jh)
        for r in groups:
            C.append(q[r].T @ q[r] - Jh[r].T @ Jh[r])
        R = M @ R + E @ (np.sqrt(sigma) * Jh)
    return R0, R, C


def word_map(S, G, word):
    mp = np.linalg.matrix_power
    Phi = np.eye(S.shape[0])
    for L, j in word:
        Phi = mp(S, j) @ mp(G, L) @ Phi
    return Phi


def rho(M) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(M))))


#: BD (modal) with both models; the full nN = 15-state form (about 1 s per solve here) with
#: the lag model on PF and the drag model on PLF, so that each directed topology and each
#: model meets the full form (the test-time budget does not allow all four pairs)
CASES = [("BD5", "lag"), ("BD5", "drag"), ("PF5", "lag"), ("PLF5", "drag")]
IDS = [f"{t}-{m}" for t, m in CASES]
TRIGGERED = [("BD5", "lag"), ("BD5", "drag"), ("PF3", "lag"), ("PLF3", "drag")]
TIDS = [f"{t}-{m}" for t, m in TRIGGERED]


# ---------------------------------------------------------------------------- σ = 0
@pytest.mark.parametrize(("top", "model"), CASES, ids=IDS)
def test_sigma0_certificate_holds_on_the_dense_closed_loop(top, model):
    gd = _gd(top, model)
    res = _result(top, model, 0.0)
    assert res.method == ("modal" if top == "BD5" else "full")
    assert res.certified_class is not None and res.falsified_class is not None
    a, g_c = res.certified_class["max_attack"], res.certified_class["min_gap"]
    g_f = res.falsified_class["min_gap"]
    assert a == A_MAX and 1 <= g_f < g_c
    for c in res.certificates:
        assert c.states == 3 and np.asarray(c.P).shape[-1] == (3 if top == "BD5" else 15)
    S, G, _, _ = dense_maps(gd)
    P = full_node_matrices(res, gd)
    # σ = 0: each mode is certified at its own smallest gap g_l ≤ g_c (D(a, g_c) ⊆ D(a, g_l));
    # with lift 1 the nodes are the same, and the edges of D(a, g_c) are checked here
    ref = max(res.certificates, key=lambda c: c.klass["min_gap"])
    assert ref.klass["min_gap"] == g_c
    mus = []
    for src, dst, kind, length, _launch in ref.edges:
        M = G if kind == "G" else np.linalg.matrix_power(S, int(length))
        mus.append(float(sla.eigh(M.T @ P[dst] @ M, P[src], eigvals_only=True)[-1]))
    assert max(mus) < 1.0, max(mus)
    worst = max(float(np.max(c.contraction)) for c in res.certificates)
    assert max(mus) == pytest.approx(worst, rel=1e-6, abs=1e-9)
    # every periodic schedule of one or two episodes with the shortest gaps: ρ < 1
    episodes = [(L, j) for L in range(1, a + 1) for j in range(g_c, g_c + 3)]
    words = [(e,) for e in episodes] + list(itertools.product(episodes, repeat=2))
    assert max(rho(word_map(S, G, w)) for w in words) < 1.0


@pytest.mark.parametrize(("top", "model"), CASES, ids=IDS)
def test_sigma0_counterexample_diverges_on_the_dense_loop_and_in_simulate(top, model):
    res = _result(top, model, 0.0)
    S, G, _, _ = dense_maps(_gd(top, model))
    (ce,) = res.counterexamples
    g_f = res.falsified_class["min_gap"]
    assert ce.within == res.falsified_class
    assert all(1 <= L <= A_MAX and j >= g_f for L, j in ce.word)
    r = rho(word_map(S, G, ce.word))
    assert r > 1.0 and r == pytest.approx(ce.spectral_radius, rel=1e-9)
    assert ce.initial_state.shape == (6, 3) and ce.K.shape == (1, 3)
    rep = ce.replay()
    assert rep.diverges(rtol=1e-6), rep
    # brute force over one-episode words (L ≤ a, any gap below g_c), dense maps: the
    # search is exhaustive there, so its falsified gap is at least the largest diverging one
    mp = np.linalg.matrix_power
    Gp = [mp(G, L) for L in range(1, A_MAX + 1)]
    g_c = res.certified_class["min_gap"]
    diverging = [j for j in range(1, g_c) if max(rho(mp(S, j) @ M) for M in Gp) > 1.0 + 1e-9]
    assert diverging and g_f >= max(diverging)


# ---------------------------------------------------------------------------- σ > 0
@pytest.mark.parametrize(("top", "model"), TRIGGERED, ids=TIDS)
def test_triggered_certificate_holds_on_the_dense_lifted_loop(top, model):
    gd = _gd(top, model)
    res = _result(top, model, SIGMA)
    assert res.certificates and res.sigma == SIGMA
    assert res.method == ("modal" if top == "BD5" else "full")
    # the modes are certified jointly (one multiplier per step shared): one automaton
    assert len({c.klass["min_gap"] for c in res.certificates}) == 1
    assert res.certificates[0].klass["min_gap"] == res.certified_class["min_gap"]
    S, G, ES, EG = dense_maps(gd)
    n, nx = gd.topology.n, gd.model.n_states
    Q = -np.kron(gd.topology.H, np.eye(nx))
    if res.method == "full":  # one rule per vehicle, over its n states
        groups = [np.arange(nx * i, nx * i + nx) for i in range(n)]
    else:  # the aggregated rule ‖e‖² ≤ σ‖q̂‖², one multiplier per step shared by the modes
        groups = [np.arange(n * nx)]
    P = full_node_matrices(res, gd)
    cert = res.certificates[0]
    tau = np.asarray(cert.multipliers)
    for k, (src, dst, kind, length, _launch) in enumerate(cert.edges):
        M, E = (G, EG) if kind == "G" else (S, ES)
        R0, Rend, C = lifted_dense(M, E, Q, SIGMA, int(length), groups)
        mu = max(float(c.contraction[k]) for c in res.certificates)
        assert mu < 1.0
        X = Rend.T @ P[dst] @ Rend + sum(t * Ci for t, Ci in zip(tau[k], C, strict=False))
        X -= mu * (1 + 1e-9) * (R0.T @ P[src] @ R0)
        top_eig = float(np.linalg.eigvalsh(0.5 * (X + X.T))[-1])
        assert top_eig <= 1e-9 * max(1.0, float(np.abs(X).max())), (k, top_eig)


def test_triggered_counterexample_is_a_simulated_divergence():
    res = _result("PF3", "lag", SIGMA)
    assert res.counterexamples
    for ce in res.counterexamples:
        assert ce.kind == "simulated" and ce.sigma == SIGMA
        assert ce.growth >= 100.0  # the default growth target
        assert res.falsified_class["min_gap"] <= min(j for _, j in ce.word)


# ---------------------------------------------------------------------------- one step
def test_one_step_budget_on_the_lag_modes():
    """The modal one-step bound of n×n blocks: below its spectral limit, computed here."""
    from platoon_design.tolerance import one_step_budget

    gd = _gd("BD3", "lag")
    r1, limit = one_step_budget(gd, attack=GainAttack(attacked_kv=KV))
    K = np.asarray(gd.K, dtype=float)
    Kg = K.copy()
    Kg[0, 1] = KV
    A, B = gd.model.A, gd.model.B
    want = 1.0
    for lam in np.linalg.eigvalsh(gd.topology.H):
        a = -2.0 * np.log(rho(A - lam * B @ K))
        want = min(want, a / (a + 2.0 * np.log(rho(A - lam * B @ Kg))))
    assert limit == pytest.approx(want, rel=1e-9)
    assert 0.0 < r1 <= limit + 1e-12


# ---------------------------------------------------------------------------- forgery
@pytest.mark.parametrize(("top", "model"), [("BD5", "lag"), ("PLF3", "drag")])
def test_forged_lag_results_are_refused(top, model):
    res = _result(top, model, SIGMA)
    d = json.loads(json.dumps(res.to_dict()))
    back = ToleranceResult.from_dict(d)
    assert back.certified_class == res.certified_class and back.model == res.model
    forged = copy.deepcopy(d)
    P = np.asarray(forged["certificates"][0]["P"])
    P[-1] = 0.05 * P[-1]  # the edges into the last node no longer contract
    forged["certificates"][0]["P"] = P.tolist()
    with pytest.raises(SerializationError, match="re-check fails"):
        ToleranceResult.from_dict(forged)
    two = copy.deepcopy(d)
    two["certificates"][0]["states"] = 2
    with pytest.raises(SerializationError, match=r"written for 2-state vehicles"):
        ToleranceResult.from_dict(two)
    moved = copy.deepcopy(d)
    moved["model"] = PlatoonModel.actuator_lag(0.2, tau=0.4).to_dict()
    with pytest.raises(SerializationError, match="not the stored closed loop"):
        ToleranceResult.from_dict(moved)


# ---------------------------------------------------------------------------- average class
def test_average_class_on_the_lag_modes_is_confirmed():
    """The average family (budget-dependent node functions) on BD5 × lag: every mode's
    node inequalities recomputed with maps written here, the certified rate recomputed
    from them, and the falsifying word diverging on the dense loop inside its class."""
    from platoon_design.attacks import AttackBudget, AttackSequence
    from platoon_design.tolerance import ToleranceOptions
    from platoon_design.tolerance.counterexamples import _word_mask

    gd = _gd("BD5", "lag")
    budget = AttackBudget(0.6, 0.1, 2.0, 0.05)
    opts = ToleranceOptions(word_search=None, max_search_gap=200, max_search_attack=40)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = attack_tolerance(
            gd,
            attack=(budget, GainAttack(attacked_kv=KV)),
            family="average",
            tol=0.05,
            max_levels=40,
            one_step=False,
            options=opts,
        )
    assert res.method == "modal" and res.certified_budget is not None
    K = np.asarray(gd.K, dtype=float)
    Kg = K.copy()
    Kg[0, 1] = KV
    A, B = gd.model.A, gd.model.B
    lam = np.linalg.eigvalsh(gd.topology.H)
    fT = budget.f0 * gd.model.sampling_time
    for cert, lam_l in zip(res.certificates, lam, strict=True):
        assert cert.klass["tau0"] >= res.certified_budget  # a class containing the certified
        assert cert.launch_rate == pytest.approx(fT)
        S, G = A - lam_l * B @ K, A - lam_l * B @ Kg
        P = np.asarray(cert.P)
        mu = np.array(
            [
                sla.eigh((G if kind == "G" else S).T @ P[t] @ (G if kind == "G" else S), P[s],
                         eigvals_only=True)[-1]
                for s, t, kind, _length, _launch in cert.edges
            ]
        )  # fmt: skip
        launch = np.array([e[4] for e in cert.edges], dtype=bool)
        rho1, kappa = np.sqrt(mu[~launch].max()), np.sqrt(mu[launch].max())
        rate = np.log(rho1) + fT * max(0.0, np.log(kappa / rho1))
        assert rate < 0 and rate == pytest.approx(cert.rate, rel=1e-6, abs=1e-9)
    S, G, _, _ = dense_maps(gd)
    (ce,) = res.counterexamples[:1]
    assert rho(word_map(S, G, ce.word)) > 1.0
    tile = AttackSequence.from_mask(_word_mask(ce.word), gd.model.sampling_time)
    assert tile.satisfies_periodic(AttackBudget(0.6, res.falsified_budget, 2.0, 0.05))


# ---------------------------------------------------------------------------- two inputs
def test_two_input_model_is_certified_and_its_replay_refused_by_name():
    """m = 2 inputs (K is 2×3, the attack on K[0, 1]): σ = 0 and σ > 0 certificates hold on
    the dense modal blocks written here; the simulator refuses a gain attack on several
    inputs, so the σ = 0 counterexample's replay raises its typed error and σ > 0 leaves
    the falsified end open (noted)."""
    from platoon_design.errors import NotSupportedError

    two = PlatoonModel.from_continuous(
        [[0.0, 1.0, 0.0], [0.0, -0.1, 1.0], [0.0, 0.0, -2.0]],
        [[0.0, 0.0], [0.0, 0.5], [2.0, 0.0]],
        0.2,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gd = design_gains(Topology.bidirectional(3), two)
        runs = [
            attack_tolerance(
                gd, s, attack=(DwellTime(A_MAX, QUERY_GAP), GainAttack(attacked_kv=KV)),
                one_step=False, segment=2, max_gap=32,
            )
            for s in (0.0, SIGMA)
        ]  # fmt: skip
    K = np.asarray(gd.K, dtype=float)
    assert K.shape == (2, 3)
    Kg = K.copy()
    Kg[0, 1] = KV
    A, B = two.A, two.B
    lam = np.linalg.eigvalsh(gd.topology.H)
    for res in runs:
        assert res.certified_class is not None and res.certificates
        for cert, lam_l in zip(res.certificates, lam, strict=True):
            S, G = A - lam_l * B @ K, A - lam_l * B @ Kg
            np.testing.assert_allclose(cert.S, S, atol=1e-12)
            np.testing.assert_allclose(cert.G, G, atol=1e-12)
    S, G, _, _ = dense_maps(gd)
    P = full_node_matrices(runs[0], gd)
    ref = max(runs[0].certificates, key=lambda c: c.klass["min_gap"])
    for src, dst, kind, length, _launch in ref.edges:
        M = G if kind == "G" else np.linalg.matrix_power(S, int(length))
        assert sla.eigh(M.T @ P[dst] @ M, P[src], eigvals_only=True)[-1] < 1.0
    (ce,) = runs[0].counterexamples
    assert rho(word_map(S, G, ce.word)) > 1.0 and ce.K.shape == (2, 3)
    with pytest.raises(NotSupportedError, match="2 inputs"):
        ce.replay()
    assert not runs[1].counterexamples
    assert any("multi-input" in n for n in runs[1].notes)


def test_worst_case_search_scores_n_state_words_by_their_true_spectral_radius():
    """The search's ρ of n×n period maps is numpy's (not a 2×2 closed form of a corner)."""
    from platoon_design.tolerance._loops import attacked_gain, modal_loops, spectral_radius
    from platoon_design.tolerance.search import search_dwell

    rng = np.random.default_rng(7)
    M = rng.standard_normal((20, 3, 3))
    want = np.max(np.abs(np.linalg.eigvals(M)), axis=-1)
    np.testing.assert_allclose(spectral_radius(M), want, rtol=1e-12)
    gd = _gd("BD5", "lag")
    Kg = attacked_gain(gd.K, GainAttack(attacked_kv=KV))
    loops = modal_loops(gd.topology, gd.model, gd.K, Kg)
    for g in (2, 4):
        w = search_dwell(loops, A_MAX, g, episodes=2, beam=16, extra_gap=2)
        r = rho(word_map(loops.S[w.block], loops.G[w.block], w.episodes))
        assert w.rho == pytest.approx(r, rel=1e-9)
