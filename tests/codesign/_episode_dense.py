"""Independent dense checks of an episode certificate of the dwell class D(a, g) (issue 22),
shared by the N = 20 design tests: everything written here from numpy, not from the package
(only the certificate itself and its automaton's edge list are read from it).

* :func:`interleaved_chains` — ``H`` of ``r`` interleaved chains (follower ``i`` talks to
  ``i ± r``, the leader pins followers ``1..r``), entry by entry;
* :func:`hand_edges` — the automaton of D(a, g) written out (R = 0, A_k = k, S_k = a + k);
* :func:`vehicle_lyapunov` — the certificate's per-mode, per-state matrices assembled in
  vehicle coordinates (dense ``2N × 2N``);
* :func:`worst_edge` — every hand-listed edge's S-procedure matrix on the dense loop, the
  largest eigenvalue (relative to the source state's matrix);
* :func:`simulate_trigger` — the event-triggered loop in δ coordinates (predictor hold);
* :func:`period_ratios` — the triggered loop's ``V_R`` per period under the worst periodic
  schedule, from the dominant eigenvector of the σ = 0 period map.
"""

from __future__ import annotations

import numpy as np

from platoon_design.codesign._episode import dwell_edges


def interleaved_chains(n: int, r: int) -> np.ndarray:
    """``H`` of ``r`` interleaved chains, entry by entry."""
    H = np.zeros((n, n))
    for i in range(1, n + 1):
        for j in (i - r, i + r):
            if 1 <= j <= n:
                H[i - 1, i - 1] += 1.0
                H[i - 1, j - 1] = -1.0
        if i <= r:
            H[i - 1, i - 1] += 1.0
    return H


def hand_edges(a: int, g: int) -> list:
    """The automaton of D(a, g): R = 0, A_k = k, S_k = a + k (as in the certificate test)."""
    out = [(0, 0, "S"), (0, 1, "G")]
    out += [(k, k + 1, "G") for k in range(1, a)]
    out += [(k, a + 1, "S") for k in range(1, a + 1)]
    out += [(a + k, a + k + 1, "S") for k in range(1, g - 1)]
    out += [(a + g - 1, 0, "S")]
    return out


def vehicle_lyapunov(H: np.ndarray, cert, states: int) -> list:
    """The certificate's matrices ``P[mode, state]`` in vehicle coordinates, one per state."""
    n = H.shape[0]
    w, U = np.linalg.eigh(H)
    UI = np.kron(U, np.eye(2))

    def full(q):
        D = np.zeros((2 * n, 2 * n))
        for j, x in enumerate(w):
            D[2 * j : 2 * j + 2, 2 * j : 2 * j + 2] = cert.P[
                int(np.argmin(np.abs(cert.lambdas - x))), q
            ]
        return UI @ D @ UI.T

    return [full(q) for q in range(states)]


def worst_edge(H, cert, Ps, model, K, KG, sigma, a: int, g: int) -> float:
    """Largest eigenvalue of every hand-listed edge's S-procedure matrix on the dense loop
    (relative to its source matrix); asserts the package's automaton is the hand-listed one."""
    n = H.shape[0]
    A, B = model.A, model.B
    I = np.eye(n)
    maps = {
        kind: np.hstack([np.kron(I, A) - np.kron(H, B @ Kt), -np.kron(H, B @ Kt)])
        for kind, Kt in (("S", K), ("G", KG))
    }
    Q = np.kron(H, np.eye(2))
    QQ = np.hstack([Q, Q])
    Z = np.zeros((2 * n, 2 * n))
    C = sigma * QQ.T @ QQ - np.block([[Z, Z], [Z, np.eye(2 * n)]])
    src, dst, att = dwell_edges(a, g)
    tau = {(int(s), int(d)): float(t) for s, d, t in zip(src, dst, cert.tau, strict=True)}
    kinds = {(int(s), int(d)): ("G" if x else "S") for s, d, x in zip(src, dst, att, strict=True)}
    hand = hand_edges(a, g)
    assert {(s, d): k for s, d, k in hand} == kinds  # the same automaton, edge for edge
    worst = -np.inf
    for s, d, kind in hand:
        M = maps[kind]
        L = M.T @ Ps[d] @ M - cert.step_factor * (1 + 1e-7) * np.block([[Ps[s], Z], [Z, Z]])
        worst = max(worst, np.linalg.eigvalsh(L + tau[s, d] * C).max() / np.abs(Ps[s]).max())
    return float(worst)


def simulate_trigger(H, model, K, KG, sigma, mask, x0):
    """The event-triggered loop in δ coordinates (predictor hold): per step, every vehicle
    whose ``‖e_i‖² > σ‖q̂_i‖²`` broadcasts, repeated until none does. Returns the trajectory
    and the broadcasts of each vehicle (``t ≥ 1``)."""
    A, B = model.A, model.B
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


def period_ratios(H, PR, model, K, KG, sigma, a: int, g: int, periods: int = 4) -> np.ndarray:
    """``V_R`` of the triggered loop at consecutive period starts, under the worst periodic
    schedule (``a`` attacked, ``g`` safe steps) from the dominant eigenvector of the σ = 0
    period map: the ratios ``V_R(p + 1)/V_R(p)``."""
    n = H.shape[0]
    A, B = model.A, model.B
    I = np.eye(n)
    S = np.kron(I, A) - np.kron(H, B @ K)
    G = np.kron(I, A) - np.kron(H, B @ KG)
    Phi = np.linalg.matrix_power(S, g) @ np.linalg.matrix_power(G, a)
    w, V = np.linalg.eig(Phi)
    x0 = np.real(V[:, int(np.argmax(np.abs(w)))]).reshape(n, 2)
    mask = np.tile(np.r_[np.ones(a, bool), np.zeros(g, bool)], periods)
    traj, _ = simulate_trigger(H, model, K, KG, sigma, mask, x0)
    Vs = np.array([traj[p * (a + g)].ravel() @ PR @ traj[p * (a + g)].ravel()
                   for p in range(periods + 1)])  # fmt: skip
    return Vs[1:] / Vs[:-1]
