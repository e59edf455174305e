r"""Closed-loop maps of the safe and attacked steps, modal or full, and small matrix helpers.

Conventions (shared by the whole :mod:`platoon_design.tolerance` package)
-------------------------------------------------------------------------
* Tracking error ``δ ∈ R^{2N}`` (vehicle-major: ``δ = [δ_1; …; δ_N]``, ``δ_i = [p, v]``),
  broadcast error ``e = x̂ − x`` and ``q̂ = −(H ⊗ I₂)(δ + e)``; control every step,
  ``u_i = K_i q̂_i`` with ``K_i = K_g`` for an attacked follower, else ``K``.
  So ``δ⁺ = M δ + E e`` with ``M = I ⊗ A − 𝔅 (H ⊗ I₂)``, ``E = −𝔅 (H ⊗ I₂)``,
  ``𝔅 = blkdiag(B K_i)``.
* **Modal form** (every follower attacked together): with ``H = U Λ Uᵀ`` (orthogonal ``U``)
  and ``δ̃ = (Uᵀ ⊗ I₂) δ``, ``ẽ = (Uᵀ ⊗ I₂) e``, both steps are block diagonal:
  ``δ̃_l⁺ = (A − λ_l B K_•) δ̃_l − λ_l B K_• ẽ_l`` with ``K_• ∈ {K, K_g}``, and
  ``‖q̂‖² = Σ_l λ_l² ‖δ̃_l + ẽ_l‖²``, ``‖e‖² = Σ_l ‖ẽ_l‖²``. A schedule acts on every mode
  identically, so the platoon is stable under a class of schedules iff every mode is.
  Attacks on a strict subset of the followers do not decouple: the **full form** keeps the
  ``2N``-dimensional maps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model import PlatoonModel
from ..topology import Topology

__all__: list[str] = []


@dataclass(frozen=True, eq=False)
class Loops:
    """Safe and attacked one-step maps of every analysed block.

    Attributes
    ----------
    modal : bool
        ``True``: one 2×2 block per distinct eigenvalue of ``H``; ``False``: one ``2N`` block.
    lambdas : ndarray, shape (m,)
        Eigenvalue of each block (modal) or ``[nan]`` (full).
    S, G : ndarray, shape (m, d, d)
        Safe and attacked state maps.
    ES, EG : ndarray, shape (m, d, d)
        Maps of the broadcast error ``e`` (safe, attacked).
    Q : ndarray, shape (m, d, d)
        ``q̂ = Q (δ + e)``: ``−λ_l I₂`` per mode, ``−(H ⊗ I₂)`` full.
    """

    modal: bool
    lambdas: np.ndarray
    S: np.ndarray
    G: np.ndarray
    ES: np.ndarray
    EG: np.ndarray
    Q: np.ndarray
    n: int

    @property
    def dim(self) -> int:
        return int(self.S.shape[-1])

    @property
    def blocks(self) -> int:
        return int(self.S.shape[0])


def distinct_eigenvalues(topology: Topology, *, rtol: float = 1e-10) -> np.ndarray:
    """Eigenvalues of ``H`` with repeats (to ``rtol``) removed, ascending."""
    lam = np.sort(np.asarray(topology.eigenvalues, dtype=float))
    keep = np.ones(lam.size, dtype=bool)
    keep[1:] = np.diff(lam) > rtol * max(1.0, float(lam[-1]))
    return lam[keep]


def modal_loops(topology: Topology, model: PlatoonModel, K, Kg) -> Loops:
    """2×2 blocks ``A − λ_l B K`` and ``A − λ_l B K_g`` for every distinct ``λ_l`` of ``H``."""
    A, B = model.A, model.B
    K = np.asarray(K, dtype=float).reshape(1, 2)
    Kg = np.asarray(Kg, dtype=float).reshape(1, 2)
    lam = distinct_eigenvalues(topology)
    BK, BKg = B @ K, B @ Kg
    S = A[None] - lam[:, None, None] * BK[None]
    G = A[None] - lam[:, None, None] * BKg[None]
    ES = -lam[:, None, None] * BK[None]
    EG = -lam[:, None, None] * BKg[None]
    Q = -lam[:, None, None] * np.eye(2)[None]
    return Loops(True, lam, S, G, ES, EG, Q, topology.n)


def full_maps(topology: Topology, model: PlatoonModel, K, Kg, attacked) -> tuple:
    """``(M, E)`` of one step in full coordinates with the followers ``attacked`` (bool (N,))."""
    n = topology.n
    A, B = model.A, model.B
    K = np.asarray(K, dtype=float).reshape(1, 2)
    Kg = np.asarray(Kg, dtype=float).reshape(1, 2)
    attacked = np.asarray(attacked, dtype=bool).reshape(n)
    Ks = np.where(attacked[:, None], Kg, K)  # (N, 2)
    # blkdiag(B K_i) (H ⊗ I2): block (i, j) = H_ij B K_i  (B K_i is 2×2)
    BKi = B[None, :, :] @ Ks[:, None, :]  # (N, 2, 2)
    H = np.asarray(topology.H, dtype=float)
    blocks = H[:, :, None, None] * BKi[:, None, :, :]  # (N, N, 2, 2)
    E = -blocks.transpose(0, 2, 1, 3).reshape(2 * n, 2 * n)
    M = np.kron(np.eye(n), A) + E
    return M, E


def full_loops(topology: Topology, model: PlatoonModel, K, Kg, targets_mask) -> Loops:
    """The ``2N``-dimensional safe and attacked maps (attack on ``targets_mask``)."""
    n = topology.n
    S, ES = full_maps(topology, model, K, Kg, np.zeros(n, dtype=bool))
    G, EG = full_maps(topology, model, K, Kg, targets_mask)
    Q = -np.kron(np.asarray(topology.H, dtype=float), np.eye(2))
    return Loops(False, np.array([np.nan]), S[None], G[None], ES[None], EG[None], Q[None], n)


# ---------------------------------------------------------------------------- matrix helpers
def powers(M: np.ndarray, k: int) -> np.ndarray:
    """``[I, M, M², …, M^k]`` for a stack ``M`` of shape (m, d, d): shape (k+1, m, d, d)."""
    m, d, _ = M.shape
    out = np.empty((k + 1, m, d, d))
    out[0] = np.eye(d)
    for i in range(1, k + 1):
        out[i] = M @ out[i - 1]
    return out


def power(M: np.ndarray, k: int) -> np.ndarray:
    """``M^k`` of a stack (m, d, d) by repeated squaring."""
    d = M.shape[-1]
    out = np.broadcast_to(np.eye(d), M.shape).copy()
    base = M.copy()
    while k:
        if k & 1:
            out = base @ out
        base = base @ base
        k >>= 1
    return out


def spectral_radius(M: np.ndarray) -> np.ndarray:
    """Spectral radius of each matrix of a stack (..., d, d); closed form for d = 2."""
    M = np.asarray(M, dtype=float)
    if M.shape[-1] == 2:
        tr = M[..., 0, 0] + M[..., 1, 1]
        det = M[..., 0, 0] * M[..., 1, 1] - M[..., 0, 1] * M[..., 1, 0]
        disc = tr * tr - 4.0 * det
        sq = np.sqrt(np.abs(disc))
        real = (np.abs(tr) + sq) / 2.0
        cplx = np.sqrt(np.abs(det))
        return np.where(disc >= 0, real, cplx)
    return np.max(np.abs(np.linalg.eigvals(M)), axis=-1)


def pnorm_sq(M: np.ndarray, P_dst: np.ndarray, P_src: np.ndarray) -> np.ndarray:
    """Largest ``μ`` with ``Mᵀ P_dst M ⪯ μ P_src`` (generalized eigenvalue, numpy), stacked.

    Computed as ``‖R_dst M R_src⁻¹‖₂²`` with Cholesky factors ``P = RᵀR`` (``R`` upper), which
    is exact for ``P ≻ 0`` and better conditioned than forming ``P_src⁻¹ Mᵀ P_dst M``.
    """
    Ld = np.linalg.cholesky(P_dst)  # P = L Lᵀ, R = Lᵀ
    Ls = np.linalg.cholesky(P_src)
    X = np.swapaxes(Ld, -1, -2) @ M  # R_dst M
    # X R_src⁻¹ = X (Ls^T)^{-1}: solve Ls Y^T = X^T
    Y = np.swapaxes(np.linalg.solve(Ls, np.swapaxes(X, -1, -2)), -1, -2)
    return np.linalg.norm(Y, ord=2, axis=(-2, -1)) ** 2


def balance(P: np.ndarray) -> np.ndarray:
    """Symmetrise a stack of matrices."""
    return 0.5 * (P + np.swapaxes(P, -1, -2))
