#!/usr/bin/env python
"""Issue 20's first acceptance point, measured cell by cell.

Runs ``design_triggering`` (static, dynamic), ``co_design`` (``max_sigma``, without and with a
full attack) and ``attack_tolerance`` (dwell) on PF, PLF, TPF, TPLF and BD (N = 5, 10, 30,
1000) and on random digraphs with a spanning tree from the leader (N ≤ 12) × the Euler, ZOH
and lag models, and confirms every returned certificate with a dense check written here (it
never calls the package's own re-check):

* the Lyapunov decrease of the full closed loop ``J = I⊗A − (I⊗B)K_blk(H⊗I)`` with the
  returned ``P`` (``W = Π ⊗ P`` for a graph-weighted certificate, the full ``P`` of a modal
  co-design): ``λ_max(JᵀWJ, W) ≤ 1 − α`` (and ``≤ 1 + γ`` with the attacked gain);
* the per-vehicle S-procedure matrix with the returned multipliers, ``λ_max ≤ 0``
  (the aggregated one for a modal co-design);
* a triggered (and attacked) trajectory with ``V`` computed here: ``V(t+1) ≤ rate·V(t)``;
* for ``attack_tolerance``: the safe/attacked maps rebuilt from ``A, B, K, H``, every edge's
  ``λ_max(MᵀP_dst M, P_src) < 1`` and random walks through the automaton; when the queried
  class is falsified, the certificate of the largest class certified is checked so, and the
  counterexample's periodic schedule must lie in the queried class with a period map
  (rebuilt here) of spectral radius ``> 1``.

Each cell ends as ``confirmed``, ``refused`` (a ``NotSupportedError``; whether the support
matrix lists the cell, with its reason), ``resource limit`` (``ResourceLimitError``),
``no certificate`` (a result that certifies nothing), ``FALSE CERTIFICATE`` (the dense check
disagrees), ``timeout`` (the per-cell time limit of the package's call; the dense checker
then has four times that of its own, its stage recorded) or ``crash`` (any other exception).

Usage::

    nice .venv/bin/python tools/acceptance_matrix.py --out matrix.json
    .venv/bin/python tools/acceptance_matrix.py --quick --out quick.json
    .venv/bin/python tools/acceptance_matrix.py --digraphs 50 --digraphs-rest 10 \
        --sizes 5 10 30 1000 --time-limit 120 --out matrix.json
    .venv/bin/python tools/acceptance_matrix.py --table matrix.json   # counts of a run

The JSON is rewritten after every cell, so an interrupted run keeps what it measured.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import signal
import sys
import time
import traceback
import warnings

import numpy as np
import scipy.linalg as sla

TOL = 1e-9  # relative slack of every dense inequality
DYN = {"rho": 0.1, "vartheta": 0.6, "theta": 90.0, "mu0": 1e-3}
FUNCTIONS = ("dt_static", "dt_dynamic", "cd_none", "cd_full", "tol_dwell")
STRUCTURED = ("PF", "PLF", "TPF", "TPLF", "BD")
MODELS = ("euler", "zoh", "lag")


class CellTimeout(Exception):
    """The per-cell time limit was reached."""


class FalseCertificate(Exception):
    """The dense check refutes the returned certificate."""


# ---------------------------------------------------------------------------- inputs
def make_model(name):
    from platoon_design import PlatoonModel

    if name == "euler":
        return PlatoonModel(0.2)
    if name == "zoh":
        return PlatoonModel.zoh_double_integrator(0.2)
    return PlatoonModel.actuator_lag(0.2, tau=0.5)


def make_topology(kind, n, seed=None):
    from platoon_design import Topology

    if kind == "random":
        return random_digraph(n, np.random.default_rng(seed))
    return {
        "PF": Topology.predecessor_following,
        "PLF": Topology.predecessor_leader_following,
        "TPF": Topology.two_predecessor_following,
        "TPLF": Topology.two_predecessor_leader_following,
        "BD": Topology.bidirectional,
    }[kind](n)


def random_digraph(n, rng):
    """A spanning tree from the leader (each follower, in a random order, hears a random
    earlier vertex) plus 0..n random follower links (they may close cycles)."""
    from platoon_design import Topology

    order = [0, *rng.permutation(np.arange(1, n + 1)).tolist()]
    edges = {(order[int(rng.integers(0, k))], order[k]) for k in range(1, n + 1)}
    extra = int(rng.integers(0, n + 1))
    for _ in range(extra):
        i, j = (int(x) for x in rng.choice(np.arange(1, n + 1), 2, replace=False))
        edges.add((i, j))
    return Topology.from_edges(n, sorted(edges), directed=True)


def attacked_gain(K, atk):
    """The attacked gain written here: ``k_v = K[0, 1]`` overwritten or offset."""
    Kg = np.array(K, dtype=float).copy()
    if atk.attacked_kv is not None:
        Kg[0, 1] = atk.attacked_kv
    else:
        Kg[0, 1] += atk.gain_offset
    return Kg


def target_mask(atk, n):
    if atk is None:
        return np.zeros(n, bool)
    if atk.targets is None:
        return np.ones(n, bool)
    m = np.zeros(n, bool)
    m[np.asarray(atk.targets, int) - 1] = True
    return m


# ---------------------------------------------------------------------------- dense checks
def _block_gain(K_rows):
    """``blkdiag(K_1, ..., K_N)`` from a list of (1, n) rows."""
    return sla.block_diag(*[np.asarray(k, float).reshape(1, -1) for k in K_rows])


def _gen_eig_max(M, W):
    """``λ_max(M, W)`` for symmetric ``M`` and positive definite ``W`` (scaled first)."""
    dw = np.diag(W)
    if not np.all(dw > 0) or not np.all(np.isfinite(M)):  # no Lyapunov function as stored
        return float("inf")
    d = 1.0 / np.sqrt(dw)
    Ws = d[:, None] * W * d[None, :]
    Ms = d[:, None] * M * d[None, :]
    try:
        return float(sla.eigh(0.5 * (Ms + Ms.T), 0.5 * (Ws + Ws.T), eigvals_only=True)[-1])
    except np.linalg.LinAlgError:  # W not positive definite: no Lyapunov function
        return float("inf")


def triggering_check(td, attack, scheme, *, H, A, B, K):
    """Dense check of a graph-weighted per-vehicle triggering certificate.

    Returns a dict of margins, each ``<= 0`` when the certificate holds (relative units)."""
    n, nx = H.shape[0], A.shape[0]
    P = np.asarray(td.P, float)
    logw = getattr(td, "log_graph_weights", None)
    if P.shape != (n * nx, n * nx) and logw is not None and np.any(np.asarray(logw) != 0):
        # a diagonal weighting Π = diag(exp(ℓ)) (acyclic digraph), which underflows in
        # floating point for a long string: check in the scaled state y_i = exp(ℓ_i/2)·δ_i,
        # where V = yᵀ(I ⊗ P)y, H becomes D^½HD^-½ (entries H_ij·exp((ℓ_i − ℓ_j)/2), only
        # pos_j < pos_i in topological order, so no overflow) and the multiplier of vehicle i
        # is its stored per-unit-weight one (w_i = Π_ii divided out); every trigger inequality
        # is homogeneous per vehicle, so it reads the same in y
        logw = np.asarray(logw, float)
        if not np.all(np.isfinite(logw)):  # a weight of 0 (or inf) as stored: V singular
            return {"graph_weights_positive": 1.0}
        out = {"graph_weights_positive": 0.0}
        H = np.where(H != 0, H * np.exp(0.5 * (logw[:, None] - logw[None, :])), 0.0)
        W = np.kron(np.eye(n), P)
        w = np.ones(n)
    else:
        Pi = td.graph_weights
        Pi = np.eye(n) if Pi is None else np.asarray(Pi, float)
        W = P if P.shape == (n * nx, n * nx) else np.kron(Pi, P)  # a full P: V = δᵀPδ
        # the stored graph weights themselves: a weight that underflowed to 0 leaves V singular
        pd = np.diag(Pi)
        out = {"graph_weights_positive": 1.0 if not np.all(pd > 0) else -float(pd.min() / pd.max())}
        w = td.multiplier_weights
        w = np.ones(n) if w is None else np.asarray(w, float).reshape(-1)
    out["P_posdef"] = -float(np.linalg.eigvalsh(0.5 * (W + W.T))[0])
    HI = np.kron(H, np.eye(nx))
    sig = float(td.sigma)
    phases = [("decay", np.zeros(n, bool), 1.0 - td.alpha, td.multipliers_decay)]
    if attack is not None:
        phases.append(("growth", target_mask(attack, n), 1.0 + td.gamma, td.multipliers_growth))
    Kg = attacked_gain(K, attack) if attack is not None else K
    for name, mask, rate, kt in phases:
        Kb = _block_gain([Kg if a else K for a in mask])
        BKH = np.kron(np.eye(n), B) @ Kb @ HI
        J = np.kron(np.eye(n), A) - BKH
        out[name + "_closed_loop"] = (_gen_eig_max(J.T @ W @ J, W) - rate) / rate
        kt = np.broadcast_to(np.asarray(kt, float).reshape(-1), (n,)) if kt is not None else None
        if kt is None:
            out[name + "_multipliers"] = 1.0  # a certificate without its multipliers
            continue
        kap = w * kt
        out[name + "_multipliers_nonneg"] = -float(kap.min())
        if scheme == "dynamic":
            lo = DYN["vartheta"]
            grow = DYN["rho"] - td.alpha if name == "decay" else DYN["rho"] + td.gamma
            hi = DYN["vartheta"] + DYN["theta"] * grow
            out[name + "_multiplier_range"] = float(
                max(lo * (1 - 1e-9) - kt.min(), kt.max() - hi * (1 + 1e-9), 0.0)
            )
        Kap = np.kron(np.diag(kap), np.eye(nx))
        F = np.hstack([J, -BKH])
        G = -np.hstack([HI, HI])
        Z = np.zeros_like(W)
        M = F.T @ W @ F - rate * np.block([[W, Z], [Z, Z]])
        M += sig * G.T @ Kap @ G - np.block([[Z, Z], [Z, Kap]])
        if scheme == "static" and sig == 0.0:
            M = M[: n * nx, : n * nx]
        d = np.abs(np.diag(M))
        d = 1.0 / np.sqrt(np.where(d > 0, d, 1.0))
        ev = np.linalg.eigvalsh(
            0.5 * (d[:, None] * M * d[None, :] + (d[:, None] * M * d[None, :]).T)
        )
        out[name + "_sprocedure"] = float(ev[-1] / max(1.0, np.abs(ev).max()))
    return out


def triggering_trajectory(td, attack, scheme, *, H, A, B, K, rng, steps=120):
    """Triggered (and attacked on 30 % of the steps) loop simulated here; the worst ratio
    ``V(t+1) / (rate·V(t))`` with ``V = δᵀWδ (+ Σ w_i μ_i)``."""
    n, nx = H.shape[0], A.shape[0]
    P = np.asarray(td.P, float)
    Pi = td.graph_weights
    Pi = np.eye(n) if Pi is None else np.asarray(Pi, float)
    W = P if P.shape == (n * nx, n * nx) else np.kron(Pi, P)
    w = td.multiplier_weights
    w = np.ones(n) if w is None else np.asarray(w, float).reshape(-1)
    s = (
        1.0 / np.sqrt(np.maximum(np.diag(Pi), 1e-300))
        if np.count_nonzero(Pi - np.diag(np.diag(Pi))) == 0
        else np.ones(n)
    )
    S = np.kron(s, np.ones(nx))
    import scipy.sparse as sps  # the loop below is matrix-vector products: sparse at N = 1000

    HI = sps.csr_matrix(np.kron(H, np.eye(nx))) if n > 60 else np.kron(H, np.eye(nx))
    sig = float(td.sigma)
    delta = S * rng.standard_normal(n * nx)
    xhat = delta + 0.05 * S * rng.standard_normal(n * nx)
    mu = np.full(n, DYN["mu0"]) * s**2 if scheme == "dynamic" else np.zeros(n)
    attacked = rng.random(steps) < (0.3 if attack is not None else 0.0)
    Kg = attacked_gain(K, attack) if attack is not None else K
    mask = target_mask(attack, n)
    AI, BI = np.kron(np.eye(n), A), np.kron(np.eye(n), B)
    Kb_safe = _block_gain([K] * n)
    Kb_att = _block_gain([Kg if a else K for a in mask])
    if n > 60:
        AI, BI = sps.csr_matrix(AI), sps.csr_matrix(BI)
        Kb_safe, Kb_att = sps.csr_matrix(Kb_safe), sps.csr_matrix(Kb_att)
        W = sps.csr_matrix(W) if np.count_nonzero(W) < 0.05 * W.size else W
    worst = 0.0
    for t in range(steps):
        for _ in range(n + 1):
            e = xhat - delta
            q = -(HI @ xhat)
            en = (e.reshape(n, nx) ** 2).sum(1)
            qn = (q.reshape(n, nx) ** 2).sum(1)
            viol = en > sig * qn if scheme == "static" else DYN["theta"] * (en - sig * qn) > mu
            if not viol.any():
                break
            idx = np.repeat(viol, nx)
            xhat[idx] = delta[idx]
        V0 = delta @ W @ delta + w @ mu
        Kb = Kb_att if attacked[t] else Kb_safe
        delta = AI @ delta + BI @ (Kb @ q)
        if scheme == "dynamic":
            mu = (1 - DYN["rho"]) * mu + DYN["vartheta"] * (sig * qn - en)
        V1 = delta @ W @ delta + w @ mu
        rate = (1.0 + td.gamma) if attacked[t] else (1.0 - td.alpha)
        if V0 > 1e-250:
            worst = max(worst, V1 / (rate * V0))
    return worst


def modal_P(c, H):
    """The certificate's ``2N×2N`` ``P``: as stored, or (``N > 400``, where a
    :class:`ModalCertificate` keeps only its blocks) assembled here from ``P_modes`` in the
    eigenbasis of ``H`` computed here (``np.linalg.eigh``; the dense checks below then test
    the full closed loop with it, whatever basis built it)."""
    P = np.asarray(c.P, float)
    if P.size:
        return P
    lam, U = np.linalg.eigh(np.asarray(H, float))
    if not np.allclose(lam, np.asarray(c.eigenvalues, float), rtol=0, atol=1e-9):
        raise AssertionError("the certificate's eigenvalues are not those of H")
    Pm = np.asarray(c.P_modes, float)
    k = Pm.shape[1]
    W = np.kron(U, np.eye(k))
    D = np.zeros((k * lam.size, k * lam.size))
    for j in range(lam.size):  # the checker's own assembly (block diagonal in the eigenbasis)
        D[k * j : k * j + k, k * j : k * j + k] = Pm[j]
    P = W @ D @ W.T
    return 0.5 * (P + P.T)


def modal_codesign_check(d, *, H, A, B, attack=None):
    """Dense check of a modal co-design: the aggregated S-procedure on the full closed loop
    with the returned ``P`` (``e = √σ ẽ``), decay and (attacked) growth."""
    n, k = H.shape[0], A.shape[0]
    c = d.certificate
    P, s2 = modal_P(c, H), float(d.sigma)
    s = np.sqrt(s2)
    out = {"P_posdef": -float(np.linalg.eigvalsh(0.5 * (P + P.T))[0])}
    phases = [("decay", np.asarray(d.K, float), 1.0 - d.alpha, c.tau_decay)]
    if d.gamma is not None:
        phases.append(("growth", np.asarray(c.Kg, float), 1.0 + d.gamma, c.tau_growth))
        if attack is not None:  # the attack asked for (a CoDesign stores its attacked k_v)
            out["attacked_gain_is_the_attack"] = float(
                np.abs(np.asarray(c.Kg) - attacked_gain(d.K, attack)).max() > 1e-12
            )
    for name, Kx, rate, kap in phases:
        BK = np.kron(H, B @ Kx)
        Fd = np.kron(np.eye(n), A) - BK
        out[name + "_closed_loop"] = (_gen_eig_max(Fd.T @ P @ Fd, P) - rate) / rate
        F = np.hstack([Fd, -s * BK])
        Ik = np.eye(k * n)
        Q = -np.kron(H, np.eye(k)) @ np.hstack([Ik, s * Ik])
        E = np.hstack([np.zeros((k * n, k * n)), Ik])
        Z = np.zeros_like(P)
        M = F.T @ P @ F - rate * np.block([[P, Z], [Z, Z]]) + float(kap) * s2 * (Q.T @ Q - E.T @ E)
        M = 0.5 * (M + M.T)
        dg = np.abs(np.diag(M))
        dg = 1.0 / np.sqrt(np.where(dg > 0, dg, 1.0))
        out[name + "_sprocedure"] = float(np.linalg.eigvalsh(dg[:, None] * M * dg[None, :])[-1])
        out[name + "_multiplier_nonneg"] = -float(kap)
    return out


def modal_codesign_trajectory(d, gd, rng, steps=60, *, attack=None):
    """``simulate_general`` under the certified static rule (attacked every 5th step when the
    design has an attack); worst ``V(t+1)/(rate·V(t))`` with ``V = δᵀPδ`` computed here."""
    from platoon_design.attacks import AttackSequence
    from platoon_design.simulation import StaticTrigger
    from platoon_design.simulation.general import simulate_general

    n, k = d.topology.n, gd.model.n_states
    x0 = np.zeros((n + 1, k))
    x0[0, 1] = 12.0
    x0[1:, 0] = -20.0 * np.arange(1, n + 1)
    x0[1:, 1] = 12.0
    x0[1:] += rng.normal(0.0, 2.0, (n, k))
    atk, attack = attack, None
    if d.gamma is not None:
        seq = AttackSequence.from_mask(np.arange(steps) % 5 == 2, sampling_time=0.2)
        attack = (seq, atk)
    r = simulate_general(
        d.topology, gd, trigger=StaticTrigger(d.sigma), attack=attack, steps=steps, initial_state=x0
    )
    delta = np.asarray(r.tracking_errors).reshape(steps + 1, -1)
    P = modal_P(d.certificate, np.asarray(d.topology.H, float))
    V = np.einsum("ta,ab,tb->t", delta, P, delta)
    hit = np.asarray(r.attacked).any(axis=1) if attack is not None else np.zeros(steps, bool)
    bound = np.where(hit, 1.0 + (d.gamma or 0.0), 1.0 - d.alpha)
    ok = V[:-1] > 1e-250
    return float((V[1:][ok] / (bound[ok] * V[:-1][ok])).max()) if ok.any() else 0.0


def tolerance_check(res, *, H, A, B, K, atk, rng):
    """Dense check of a dwell certificate: maps rebuilt here, every edge's contraction by
    ``scipy.linalg.eigh`` and random walks through the automaton."""
    n = H.shape[0]
    Kg = attacked_gain(K, atk)
    mask = target_mask(atk, n)
    out = {}
    if res.method == "modal":
        lam = np.unique(np.round(np.linalg.eigvalsh(0.5 * (H + H.T)), 10))
        blocks = [(A - lj * B @ K, A - lj * B @ Kg) for lj in lam]
        # a falsified query with no class certified at all (certified_class None: BD1000 ZOH,
        # where even D(12, 4096) holds a destabilising schedule) claims no certificate
        claims = res.certified_class is not None or res.status != "falsified"
        out["modes_count"] = float(len(res.certificates) != (lam.size if claims else 0))
    else:
        AI, BI, HI = np.kron(np.eye(n), A), np.kron(np.eye(n), B), np.kron(H, np.eye(A.shape[0]))
        blocks = [
            (
                AI - BI @ _block_gain([K] * n) @ HI,
                AI - BI @ _block_gain([Kg if a else K for a in mask]) @ HI,
            )
        ]
        claims = res.certified_class is not None or res.status != "falsified"
        out["modes_count"] = float(len(res.certificates) != (1 if claims else 0))
    worst_map, worst_edge, worst_walk = 0.0, 0.0, 0.0
    for cert, (S, G) in zip(res.certificates, blocks, strict=False):
        worst_map = max(
            worst_map,
            float(np.abs(np.asarray(cert.S) - S).max()),
            float(np.abs(np.asarray(cert.G) - G).max()),
        )
        P = np.asarray(cert.P, float)
        mus = []
        for src, dst, kind, length, _ in cert.edges:
            M = np.linalg.matrix_power(G if kind == "G" else S, int(length))
            Ps, Pd = 0.5 * (P[src] + P[src].T), 0.5 * (P[dst] + P[dst].T)
            try:
                mus.append(float(sla.eigh(M.T @ Pd @ M, Ps, eigvals_only=True)[-1]))
            except np.linalg.LinAlgError:  # a node matrix that is not positive definite
                mus.append(float("inf"))
        worst_edge = max(worst_edge, max(mus) if mus else 0.0)
        outs = {}
        for e, (src, *_r) in enumerate(cert.edges):
            outs.setdefault(src, []).append(e)
        for _ in range(3):
            if not outs:
                break
            q = int(rng.choice(list(outs)))
            x = rng.standard_normal(S.shape[0])
            for _s in range(40):
                e = int(rng.choice(outs[q]))
                src, dst, kind, length, _ = cert.edges[e]
                V0 = x @ P[src] @ x
                x = np.linalg.matrix_power(G if kind == "G" else S, int(length)) @ x
                if V0 > 1e-250:
                    worst_walk = max(worst_walk, (x @ P[dst] @ x) / V0 - 1.0)
                q = dst
                if q not in outs:
                    break
                nrm = np.linalg.norm(x)
                if nrm > 0:
                    x = x / nrm
    out["maps_are_the_closed_loop"] = 0.0 if worst_map <= 1e-9 else worst_map
    out["edge_contraction"] = worst_edge - 1.0  # must be < 0
    out["walk_contraction"] = worst_walk
    return out


def counterexample_check(res, *, H, A, B, K, atk):
    """Dense check of a dwell falsification: the counterexample's periodic schedule
    (``word``: (attacked, safe) runs) lies in the queried class ``D(a, g)`` (every attacked run
    ``≤ a``, every safe run ``≥ g``) and its period map, rebuilt here (the mode's
    ``A − λBK`` for a modal result, the full loop otherwise), has spectral radius ``> 1``."""
    n = H.shape[0]
    Kg = attacked_gain(K, atk)
    a_max, g_min = int(res.query["max_attack"]), int(res.query["min_gap"])
    out = {"counterexamples_present": 0.0 if res.counterexamples else 1.0}
    worst_class, worst_rho = 0.0, -np.inf
    for c in res.counterexamples:
        word = [(int(x), int(y)) for x, y in c.word]
        if any(x > a_max or y < g_min for x, y in word):
            worst_class = 1.0
        if res.method == "modal":
            lj = float(np.real(c.eigenvalue))
            S, G = A - lj * B @ K, A - lj * B @ Kg
        else:
            mask = target_mask(atk, n)
            AI, BI = np.kron(np.eye(n), A), np.kron(np.eye(n), B)
            HI = np.kron(H, np.eye(A.shape[0]))
            S = AI - BI @ _block_gain([K] * n) @ HI
            G = AI - BI @ _block_gain([Kg if m else K for m in mask]) @ HI
        M = np.eye(S.shape[0])
        for x, y in word:
            M = np.linalg.matrix_power(S, y) @ np.linalg.matrix_power(G, x) @ M
        rho = float(np.abs(np.linalg.eigvals(M)).max()) ** (1.0 / sum(x + y for x, y in word))
        worst_rho = max(worst_rho, rho)
    out["counterexample_in_class"] = worst_class
    out["counterexample_unstable"] = 1.0 - worst_rho if res.counterexamples else 1.0
    return out


# ---------------------------------------------------------------------------- one cell
_GD_CACHE: dict = {}


def _gain_design(top, model, key=None):
    """``design_gains`` (cached by ``key``, a failure too: the five functions of a cell share
    it)."""
    from platoon_design import design_gains

    if key is not None and key in _GD_CACHE:
        got = _GD_CACHE[key]
        if isinstance(got, BaseException):
            raise got
        return got
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            gd = design_gains(top, model)
    except BaseException as exc:
        if key is not None:
            _GD_CACHE.clear()
            _GD_CACHE[key] = exc
        raise
    if key is not None:
        _GD_CACHE.clear()
        _GD_CACHE[key] = gd
    return gd


#: which part of a cell runs: ``"call"`` (the package) or ``"check"`` (the checker here), so
#: that an exception of the checker is never reported as the package's crash
_STAGE = ["call"]
#: the checker's own time budget (s): the cell's limit is the package's; the dense checks of
#: N = 1000 (4000×4000 S-procedure matrices) get ``4×`` the cell's limit of their own
_CHECK_LIMIT = [0.0]


def _enter_check() -> None:
    """The package returned: the checker runs, on a fresh alarm of :data:`_CHECK_LIMIT`."""
    _STAGE[0] = "check"
    if _CHECK_LIMIT[0] > 0:
        signal.alarm(max(1, int(_CHECK_LIMIT[0])))


def run_function(fn, gd, seed=0):
    """Call ``fn`` on the gain design; return ``(result, margins, trajectory ratio)``."""
    _STAGE[0] = "call"
    from platoon_design import GainAttack
    from platoon_design.codesign import co_design
    from platoon_design.errors import InfeasibleDesignError
    from platoon_design.tolerance import attack_tolerance
    from platoon_design.triggering import design_triggering

    top, model = gd.topology, gd.model
    H = np.asarray(top.H, float)
    A, B, K = np.asarray(model.A), np.asarray(model.B), np.asarray(gd.K, float)
    rng = np.random.default_rng(seed)
    full = GainAttack(attacked_kv=3.25)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if fn in ("dt_static", "dt_dynamic"):
            scheme = fn[3:]
            kw = {k: DYN[k] for k in ("rho", "vartheta", "theta")} if scheme == "dynamic" else {}
            try:
                td = design_triggering(gd, scheme=scheme, sigma=1e-4, attack=full, tol=1e-2, **kw)
            except InfeasibleDesignError:  # σ = 1e-4 beyond this graph's limit: the largest σ
                td = design_triggering(gd, scheme=scheme, attack=full, tol=1e-2, **kw)
            _enter_check()
            chk = triggering_check(td, full, scheme, H=H, A=A, B=B, K=K)
            traj = triggering_trajectory(td, full, scheme, H=H, A=A, B=B, K=K, rng=rng)
            return td, chk, traj
        if fn in ("cd_none", "cd_full"):
            atk = None if fn == "cd_none" else full
            d = co_design(
                top, model=model, attack=atk, objective="max_sigma", gain=K, candidates=1, steps=40
            )
            td = getattr(d, "design", None)
            if td is not None:  # the graph-weighted route: a TriggeringDesign inside
                Kd = np.asarray(d.K, float)
                _enter_check()
                chk = triggering_check(td, d.attack, "static", H=H, A=A, B=B, K=Kd)
                traj = triggering_trajectory(td, d.attack, "static", H=H, A=A, B=B, K=Kd, rng=rng)
            else:
                _enter_check()
                chk = modal_codesign_check(d, H=H, A=A, B=B, attack=atk)
                traj = modal_codesign_trajectory(d, gd, rng, attack=atk)
            chk["gain_is_the_given_gain"] = float(np.abs(np.asarray(d.K) - K).max() > 1e-12)
            chk["attack_shape"] = float((d.gamma is None) != (atk is None))
            return d, chk, traj
        if fn == "tol_dwell":
            from platoon_design.attacks import AttackSequence

            seq = AttackSequence.reference(sampling_time=model.sampling_time)
            res = attack_tolerance(gd, attack=(seq, full), one_step=False)
            if res.status not in ("certified", "falsified"):
                return res, None, None
            _enter_check()
            # falsified: the query class holds a destabilising schedule; the certificates are
            # those of the largest class certified, checked the same way
            chk = tolerance_check(res, H=H, A=A, B=B, K=K, atk=full, rng=rng)
            if res.status == "falsified":
                chk.update(counterexample_check(res, H=H, A=A, B=B, K=K, atk=full))
            return res, chk, 0.0
    raise ValueError(f"fn: unknown function {fn!r}")


_SUPPORT_NAME = {
    "dt_static": "design_triggering",
    "dt_dynamic": "design_triggering",
    "cd_none": "co_design",
    "cd_full": "co_design",
    "tol_dwell": "attack_tolerance",
}


def verdict(chk, traj, *, tol=TOL):
    """``True`` when every margin is ``<= tol`` and the trajectory ratio ``<= 1 + tol``
    (the edge contraction of a dwell certificate must be strictly below 1, a falsifying
    schedule's spectral radius at least 1, with no tolerance)."""
    exact = ("edge_contraction", "counterexample_unstable")
    bad = {k: v for k, v in chk.items() if not (v <= (tol if k not in exact else 0.0))}
    if traj is not None and not traj <= 1.0 + tol:
        bad["trajectory"] = traj - 1.0
    return bad


_SOLVER = ("SolverError", "CertificateSearchError")
_INFEASIBLE = ("InfeasibleDesignError", "InfeasibleLimitsError", "UnmetTargetError")


def classify_error(name):
    """The outcome of an exception other than a refusal or a resource limit, by its type:
    a solver failure (``SolverError``: the certificate search gave up), ``infeasible`` (a
    typed ``InfeasibleDesignError``), another typed error of ``platoon_design.errors``, or
    ``crash`` (an untyped exception)."""
    from platoon_design import errors

    if name in _SOLVER:
        return "solver failure"
    if name in _INFEASIBLE:
        return "infeasible"
    obj = getattr(errors, name, None)
    if isinstance(obj, type) and issubclass(obj, errors.PlatoonDesignError):
        return "typed error"
    return "crash"


def run_cell(fn, tclass, tname, n, mname, seed, time_limit):
    from platoon_design import _support
    from platoon_design.errors import NotSupportedError, ResourceLimitError

    rec = {"function": fn, "class": tclass, "topology": tname, "N": n, "model": mname}
    t0 = time.perf_counter()

    def _alarm(*_):
        raise CellTimeout

    _STAGE[0] = "call"
    old = signal.signal(signal.SIGALRM, _alarm)
    # design_gains has its own limit (4x, spent once: the cell's functions share it)
    signal.alarm(max(1, int(4 * time_limit)))
    try:
        top = make_topology(tname, n, seed)
        rec["topology_class"] = _support.topology_class(top)
        try:
            gd = _gain_design(top, make_model(mname), key=(tname, n, mname, seed))
        except CellTimeout:
            rec["detail"] = f"design_gains exceeded {4 * time_limit:.0f} s"
            raise
        rec["gain_design_seconds"] = round(time.perf_counter() - t0, 3)
        signal.alarm(max(1, int(time_limit)))
        _CHECK_LIMIT[0] = 4 * time_limit
        res, chk, traj = run_function(fn, gd, seed=seed or 0)
        if chk is None:
            rec["outcome"] = "no certificate"
            rec["detail"] = f"status={getattr(res, 'status', None)!r}"
        else:
            bad = verdict(chk, traj)
            rec["margins"] = {k: float(v) for k, v in chk.items()}
            rec["trajectory_ratio"] = None if traj is None else float(traj)
            rec["outcome"] = "FALSE CERTIFICATE" if bad else "confirmed"
            if getattr(res, "status", None) == "falsified" and not bad:
                rec["detail"] = (
                    "query falsified: the largest certified class's certificate and the "
                    "counterexample (in the class, spectral radius > 1) confirmed"
                )
            if bad:
                rec["detail"] = json.dumps({k: float(v) for k, v in bad.items()})
        for key in ("sigma", "alpha", "gamma"):
            v = getattr(res, key, None)
            rec[key] = v if v is None or isinstance(v, str) else float(v)
    except CellTimeout:
        rec["outcome"] = "timeout"
        rec["stage"] = _STAGE[0]
    except NotSupportedError as exc:
        rec["outcome"] = "refused"
        rec["detail"] = str(exc)[:400]
        try:
            c = _support.cell(
                _SUPPORT_NAME[fn],
                rec.get("topology_class", "undirected"),
                mname,
                "none" if fn in ("cd_none",) else "full",
            )
            rec["listed"] = c.status != "supported"
            rec["reason"] = c.reason
        except Exception as e2:
            rec["listed"] = False
            rec["reason"] = f"support lookup failed: {e2!r}"
    except ResourceLimitError as exc:
        rec["outcome"] = "resource limit"
        rec["detail"] = str(exc)[:300]
        # the support matrix's size axis: is this limit listed, and is the cell beyond it?
        lim = _support.size_limit(
            _SUPPORT_NAME[fn],
            rec.get("topology_class", "undirected"),
            "none" if fn in ("cd_none", "dt_none") else "full",
        )
        rec["listed"] = False
        if lim is not None:
            size = n * make_model(mname).n_states if lim.quantity == "n·N" else n
            rec["listed"] = bool(size > lim.limit)
            rec["reason"] = f"{lim.quantity} = {size} > {lim.limit}: {lim.reason}"
    except Exception as exc:
        rec["outcome"] = (
            "checker error" if _STAGE[0] == "check" else classify_error(type(exc).__name__)
        )
        rec["detail"] = f"{type(exc).__name__}: {exc}"[:400]
        rec["traceback"] = traceback.format_exc()[-1500:]
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    rec["seconds"] = round(time.perf_counter() - t0, 3)
    rec["load"] = round(os.getloadavg()[0], 2)  # 1-minute load average when the cell ended
    return rec


# ---------------------------------------------------------------------------- the matrix
def cells(
    *,
    sizes,
    digraphs,
    digraphs_rest,
    functions=FUNCTIONS,
    models=MODELS,
    only=None,
    topologies=STRUCTURED,
    cyclic=False,
    digraph_start=0,
):
    """Every cell in run order (``sizes`` in the order given; the random digraphs after the
    first size). ``only``: ``"structured"`` or ``"random"``; ``topologies``: the structured
    families run; ``cyclic``: only the random digraphs whose follower graph has a cycle
    (the same digraphs, seeds and positions as without it); ``digraph_start``: the random
    digraphs from this index on (the same seeds as a run from 0, to split a run)."""
    rng = np.random.default_rng(20)
    rand = [(int(rng.integers(3, 13)), 1000 + k) for k in range(digraphs)]
    if cyclic:
        keep = [make_topology("random", nr, sd).topological_order is None for nr, sd in rand]
    else:
        keep = [True] * len(rand)
    out = []
    for n in sizes:
        if only != "random":
            for tname in topologies:
                for mname in models:
                    for fn in functions:
                        out.append((fn, "structured", tname, n, mname, None))
        if n == sizes[0] and only != "structured":
            for k, (nr, seed) in enumerate(rand):
                if not keep[k] or k < digraph_start:
                    continue
                for mname in models:
                    for fn in functions:
                        if fn == "dt_static" or k < digraphs_rest:
                            out.append((fn, "random", "random", nr, mname, seed))
    return out


def table(records):
    cnt = collections.Counter()
    for r in records:
        if r["outcome"] == "crash":  # records of an older run: classify by the type's name
            r["outcome"] = classify_error(r.get("detail", "").split(":")[0])
        cls = r["topology"] if r["class"] == "structured" else "random"
        cnt[(r["function"], cls, r["model"], r["outcome"])] += 1
    keys = sorted({k[:3] for k in cnt})
    outcomes = [
        "confirmed",
        "refused",
        "resource limit",
        "no certificate",
        "solver failure",
        "infeasible",
        "typed error",
        "timeout",
        "checker error",
        "FALSE CERTIFICATE",
        "crash",
    ]
    head = f"{'function':<11}{'topology':<9}{'model':<7}" + "".join(
        f"{o[:10]:>11}" for o in outcomes
    )
    lines = [head, "-" * len(head)]
    for k in keys:
        lines.append(
            f"{k[0]:<11}{k[1]:<9}{k[2]:<7}" + "".join(f"{cnt[(*k, o)]:>11}" for o in outcomes)
        )
    tot = collections.Counter(r["outcome"] for r in records)
    lines.append("-" * len(head))
    lines.append(f"{'total':<27}" + "".join(f"{tot[o]:>11}" for o in outcomes))
    unlisted = [r for r in records if r["outcome"] == "refused" and not r.get("listed")]
    lines.append(f"refusals not listed in the support matrix: {len(unlisted)}")
    beyond = [r for r in records if r["outcome"] == "resource limit" and not r.get("listed")]
    lines.append(f"resource limits not listed in the support matrix's size axis: {len(beyond)}")
    timed = [r for r in records if "seconds" in r]
    if timed:
        slow = max(timed, key=lambda r: r["seconds"])
        loads = [r["load"] for r in timed if "load" in r]
        lines.append(
            f"slowest cell: {slow['seconds']:.1f} s ({slow['function']} {slow['topology']}"
            f"{slow['N']} {slow['model']}, {slow['outcome']}); cells over 60 s: "
            f"{sum(r['seconds'] > 60 for r in timed)} of {len(timed)}"
            + (f"; load {min(loads):.1f}-{max(loads):.1f}" if loads else "")
        )
    return "\n".join(lines)


def _cause(r) -> str:
    """A cell's cause, for grouping: the outcome, where it stopped and the message with its
    numbers replaced by ``#`` (the first 90 characters)."""
    import re

    if r["outcome"] == "timeout":
        where = r.get("detail") or f"stage {r.get('stage', '?')}"
        return f"timeout: {r['function']} on {r.get('topology_class', '?')}, {where}"
    msg = re.sub(r"[-+]?\d[\d.e+-]*", "#", r.get("detail", ""))
    return f"{r['outcome']}: {msg[:90]}"


def causes(records) -> str:
    """Every cell that is not ``confirmed``, grouped by cause (:func:`_cause`): the count, the
    functions, topology families and models it hits."""
    groups: dict = collections.defaultdict(list)
    for r in records:
        if r["outcome"] != "confirmed":
            groups[_cause(r)].append(r)
    lines = []
    for cause, rs in sorted(groups.items(), key=lambda kv: -len(kv[1])):
        fns = sorted({r["function"] for r in rs})
        tops = sorted(
            {f"{r['topology']}{r['N']}" if r["class"] == "structured" else "random" for r in rs}
        )
        mods = sorted({r["model"] for r in rs})
        lines.append(f"{len(rs):4d}  {cause}")
        lines.append(
            f"      functions {','.join(fns)}; topologies {','.join(tops)}; models {','.join(mods)}"
        )
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=None, help="JSON file (rewritten after every cell)")
    ap.add_argument("--quick", action="store_true", help="N = 5 only, 3 random digraphs")
    ap.add_argument("--sizes", type=int, nargs="+", default=[5, 10, 30, 1000])
    ap.add_argument("--digraphs", type=int, default=50, help="random digraphs for dt_static")
    ap.add_argument("--digraphs-rest", type=int, default=50, help="... for the other functions")
    ap.add_argument("--functions", nargs="+", default=list(FUNCTIONS), choices=FUNCTIONS)
    ap.add_argument("--models", nargs="+", default=list(MODELS), choices=MODELS)
    ap.add_argument("--only", choices=("structured", "random"), default=None)
    ap.add_argument("--topologies", nargs="+", default=list(STRUCTURED), choices=STRUCTURED)
    ap.add_argument(
        "--cyclic",
        action="store_true",
        help="random digraphs with a cycle in the follower graph only",
    )
    ap.add_argument(
        "--digraph-start", type=int, default=0, help="random digraphs from this index on"
    )
    ap.add_argument("--time-limit", type=float, default=120.0, help="seconds per cell")
    ap.add_argument("--table", default=None, help="print the counts of a JSON written before")
    ap.add_argument("--causes", action="store_true", help="with --table: group by cause too")
    a = ap.parse_args(argv)
    if a.table:
        recs = []
        for path in a.table.split(","):
            with open(path) as fh:
                recs += json.load(fh)["cells"]
        print(table(recs))
        if a.causes:
            print(causes(recs))
        return 0
    if a.quick:
        a.sizes, a.digraphs, a.digraphs_rest = [5], 3, 3
    todo = cells(
        sizes=a.sizes,
        digraphs=a.digraphs,
        digraphs_rest=a.digraphs_rest,
        functions=tuple(a.functions),
        models=tuple(a.models),
        only=a.only,
        topologies=tuple(a.topologies),
        cyclic=a.cyclic,
        digraph_start=a.digraph_start,
    )
    records = []
    meta = {
        "argv": sys.argv[1:],
        "cells_planned": len(todo),
        "time_limit": a.time_limit,
        "load_at_start": round(os.getloadavg()[0], 2),
    }
    for i, c in enumerate(todo):
        rec = run_cell(*c, a.time_limit)
        records.append(rec)
        print(
            f"[{i + 1}/{len(todo)}] {rec['function']} {rec['topology']}{rec['N']} {rec['model']}: "
            f"{rec['outcome']} ({rec['seconds']:.1f} s)"
            + (f" {rec.get('detail', '')[:160]}" if rec["outcome"] not in ("confirmed",) else ""),
            flush=True,
        )
        if a.out:
            with open(a.out, "w") as fh:
                json.dump({"meta": meta, "cells": records}, fh, indent=1)
    print(table(records))
    bad = sum(r["outcome"] in ("FALSE CERTIFICATE", "crash") for r in records)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
