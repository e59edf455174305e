"""The dense per-vehicle S-procedure check of a directed co-design, written once for
``test_directed_fast.py`` and ``test_directed_grid.py`` (numpy only, no package code)."""

from __future__ import annotations

import numpy as np


def sprocedure_max(H, Pi, P, A, B, K, kap, sigma, rate) -> float:
    """Largest eigenvalue (Jacobi scaled) of ``FᵀWF − rate·diag(W, 0) + Σ_i κ_i(σG_iᵀG_i −
    E_iᵀE_i)`` on ``ζ = [δ; e]``, vehicle i's trigger inequality added row block by row block."""
    N, n = H.shape[0], A.shape[0]
    BKH = np.kron(H, B @ K)
    F = np.hstack([np.kron(np.eye(N), A) - BKH, -BKH])
    W = np.kron(Pi, P)
    M = F.T @ W @ F
    M[: n * N, : n * N] -= rate * W
    G = np.hstack([np.kron(H, np.eye(n))] * 2)
    for i in range(N):
        Gi = G[n * i : n * i + n]
        Ei = np.zeros((n, 2 * n * N))
        Ei[:, n * N + n * i : n * N + n * i + n] = np.eye(n)
        M += kap[i] * (sigma * Gi.T @ Gi - Ei.T @ Ei)
    M = 0.5 * (M + M.T)
    s = 1.0 / np.sqrt(np.maximum(np.abs(np.diag(M)), 1e-300))
    return float(np.linalg.eigvalsh(s[:, None] * M * s[None, :])[-1])
