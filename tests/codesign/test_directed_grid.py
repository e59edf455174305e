"""Issue 20 (item 3): directed ``co_design`` at real N — PF and PLF, N = 5 and 10, the Euler,
ZOH and lag models, without and with a full attack.

Each returned certificate is confirmed by a dense check written here, independent of the
package's re-check (:func:`platoon_design.codesign.directed.dense_recheck`):

* the full closed loop ``J = I⊗A − (I⊗B)blkdiag(K_i)(H⊗I)`` with ``V = δᵀ(Π⊗P)δ``:
  ``λ_max(JᵀWJ, W) ≤ 1 − α`` (nominal gain) and ``≤ 1 + γ`` (attacked ``k_v`` on every
  follower);
* the per-vehicle S-procedure with the returned ``P`` and multipliers, assembled vehicle row
  by vehicle row: ``λ_max ≤ 0``;
* a triggered trajectory of the static rule (21), attacked on every third step, simulated
  here: ``V(t+1) ≤ (1 − α)V(t)`` on safe steps and ``≤ (1 + γ)V(t)`` on attacked ones.

The diagonal graph weighting ``Π = diag(c_i²)`` (``log c_i² = 2·pos_i·log ε``) is applied as
the congruence ``δ̃_i = c_i δ_i`` (``H̃_ij = H_ij c_i/c_j``; the trigger rule is invariant,
both sides of vehicle ``i`` scale by ``c_i²``), so nothing underflows.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import scipy.linalg as sla
from _dense_sprocedure import sprocedure_max

from platoon_design import GainAttack, PlatoonModel, Topology
from platoon_design.codesign import DirectedCoDesign, co_design

MODELS = {
    "euler": lambda: PlatoonModel(0.2),
    "zoh": lambda: PlatoonModel.zoh_double_integrator(0.2),
    "lag": lambda: PlatoonModel.actuator_lag(0.2, tau=0.5),
}
TOPS = {"PF": Topology.predecessor_following, "PLF": Topology.predecessor_leader_following}
GRID = [(t, n, m, a) for n in (5, 10) for t in TOPS for m in MODELS for a in ("none", "full")]
#: Every cell runs in ``make test``: on the barrier solver of
#: :mod:`platoon_design.codesign._directed_search` the 24 cells take about 31 s together
#: (measured at load 4 with ``--durations``; with Clarabel only 6 of them ran by default).
CASES = GRID
_CACHE: dict = {}


def _design(t, n, m, a):
    key = (t, n, m, a)
    if key not in _CACHE:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # solver accuracy notes are not the point here
            _CACHE[key] = co_design(
                TOPS[t](n),
                model=MODELS[m](),
                attack=None if a == "none" else GainAttack(),
                objective="max_sigma",
                candidates=1,
                steps=20,
            )
    return _CACHE[key]


def _scaled(d):
    """``(H̃, A, B, K, K_g, P)`` in the coordinates ``δ̃_i = c_i δ_i`` (written here)."""
    td, top = d.design, d.topology
    H = np.asarray(top.H, dtype=float)
    logc = 0.5 * np.asarray(td.log_graph_weights, dtype=float)  # diagonal Π (acyclic)
    Ht = H * np.exp(logc[:, None] - logc[None, :]) * (H != 0)
    A, B = np.asarray(d.model.A, dtype=float), np.asarray(d.model.B, dtype=float)
    K = np.asarray(d.K, dtype=float).reshape(1, -1)
    Kg = K.copy()
    Kg[0, 1] = 3.25  # GainAttack(): the velocity gain of every follower overwritten
    return Ht, A, B, K, Kg, np.asarray(td.P, dtype=float)


def _loop(Ht, A, B, K):
    """``(J, BKH)``: ``δ⁺ = Jδ − BKH e`` with ``u_i = K q̂_i``, ``q̂_i = −Σ_j H̃_ij(δ_j + e_j)``."""
    N = Ht.shape[0]
    BKH = np.kron(Ht, B @ K)  # row block i: B K Σ_j H̃_ij (·)_j (one gain per follower)
    return np.kron(np.eye(N), A) - BKH, BKH


def _gen_max(M, W):
    s = 1.0 / np.sqrt(np.diag(W))
    return float(sla.eigh(s[:, None] * M * s[None, :], s[:, None] * W * s[None, :])[0][-1])


def _sprocedure_max(Ht, A, B, K, P, kap, sigma, rate):
    """Largest eigenvalue (Jacobi scaled) of
    ``FᵀWF − rate·diag(W, 0) + Σ_i κ_i(σ G_iᵀG_i − E_iᵀE_i)``, ``ζ = [δ̃; ẽ]``, ``W = I ⊗ P``
    (the scaled coordinates make ``Π`` the identity)."""
    return sprocedure_max(Ht, np.eye(Ht.shape[0]), P, A, B, K, kap, sigma, rate)


def _trajectory_worst(d, Ht, A, B, K, Kg, P, steps=150):
    """Worst ``V(t+1)/(rate·V(t))`` of the static rule (21), simulated here."""
    N, n = Ht.shape[0], A.shape[0]
    rng = np.random.default_rng(3)
    W = np.kron(np.eye(N), P)
    attacked = d.gamma is not None
    HI = np.kron(Ht, np.eye(n))
    loops = {False: _loop(Ht, A, B, K), True: _loop(Ht, A, B, Kg)}
    delta = rng.standard_normal(n * N)
    xhat = delta + 0.1 * rng.standard_normal(n * N)
    worst = 0.0
    for t in range(steps):
        e = xhat - delta
        q = -(HI @ xhat)
        viol = (e.reshape(N, n) ** 2).sum(1) > d.sigma * (q.reshape(N, n) ** 2).sum(1)
        for _ in range(N + 1):  # a broadcast changes the neighbours' q̂: until none fires
            if not viol.any():
                break
            xhat[np.repeat(viol, n)] = delta[np.repeat(viol, n)]
            e = xhat - delta
            q = -(HI @ xhat)
            viol = (e.reshape(N, n) ** 2).sum(1) > d.sigma * (q.reshape(N, n) ** 2).sum(1)
        hit = attacked and t % 3 == 1
        J, BKH = loops[hit]
        V0 = delta @ W @ delta
        delta = J @ delta - BKH @ e
        rate = (1.0 + d.gamma) if hit else (1.0 - d.alpha)
        worst = max(worst, float(delta @ W @ delta) / (rate * V0))
        if np.linalg.norm(delta) < 1e-150 or np.linalg.norm(delta) > 1e150:
            delta = delta / np.linalg.norm(delta)
            xhat = delta.copy()
    return worst


@pytest.mark.parametrize(("t", "n", "m", "a"), CASES, ids=["-".join(map(str, c)) for c in CASES])
def test_directed_co_design_confirmed_densely(t, n, m, a):
    d = _design(t, n, m, a)
    assert isinstance(d, DirectedCoDesign) and d.recheck["holds"]
    assert d.topology.n == n and d.sigma > 0 and 0 < d.alpha < 1
    assert (d.gamma is None) == (a == "none")
    td = d.design
    Ht, A, B, K, Kg, P = _scaled(d)
    W = np.kron(np.eye(n), P)
    assert np.linalg.eigvalsh(P)[0] > 0
    # 1. the full closed loop (broadcast every step, e = 0), nominal and attacked
    J, _ = _loop(Ht, A, B, K)
    assert _gen_max(J.T @ W @ J, W) <= (1 - d.alpha) * (1 + 1e-9)
    kap_d = np.asarray(td.multipliers_decay, dtype=float).ravel()
    assert kap_d.shape == (n,) and np.all(kap_d >= 0)
    # 2. the per-vehicle S-procedure with the returned P and multipliers
    assert _sprocedure_max(Ht, A, B, K, P, kap_d, d.sigma, 1 - d.alpha) <= 1e-9
    if d.gamma is not None:
        Jg, _ = _loop(Ht, A, B, Kg)
        assert _gen_max(Jg.T @ W @ Jg, W) <= (1 + d.gamma) * (1 + 1e-9)
        kap_g = np.asarray(td.multipliers_growth, dtype=float).ravel()
        assert np.all(kap_g >= 0)
        assert _sprocedure_max(Ht, A, B, Kg, P, kap_g, d.sigma, 1 + d.gamma) <= 1e-9
    # 3. a triggered (attacked) trajectory
    assert _trajectory_worst(d, Ht, A, B, K, Kg, P) <= 1 + 1e-9


def test_the_whole_grid_runs():
    assert len(CASES) == 24


def test_attack_keeps_the_decay_only_sigma():
    """With a full attack the route certifies the decay-only largest σ (the joint LMI
    contains the decay LMI, so no larger σ exists, and a finite γ exists at it)."""
    none, full = _design("PF", 5, "euler", "none"), _design("PF", 5, "euler", "full")
    assert full.sigma == none.sigma and full.gamma is not None
    assert full.alpha == pytest.approx(none.alpha, rel=1e-2)


def test_the_grid_check_refutes_a_forged_rate():
    """The mutant the dense check must kill: a certificate claiming 10x its decay."""
    d = _design("PF", 5, "euler", "full")
    Ht, A, B, K, Kg, P = _scaled(d)
    kap = np.asarray(d.design.multipliers_decay, dtype=float).ravel()
    assert _sprocedure_max(Ht, A, B, K, P, kap, d.sigma, 1 - 10 * d.alpha) > 0
    assert _sprocedure_max(Ht, A, B, Kg, P, kap, d.sigma, 1 + 0.5 * d.gamma) > 0
