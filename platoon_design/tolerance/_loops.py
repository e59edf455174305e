r"""Closed-loop maps of the safe and attacked steps, modal or full, and small matrix helpers.

Conventions (shared by the whole :mod:`platoon_design.tolerance` package)
-------------------------------------------------------------------------
* Vehicles of ``n`` states and ``m`` inputs (``n = 2, m = 1`` for the double integrators,
  ``n = 3`` for the actuator-lag model, any ``from_matrices``/``from_continuous`` model),
  gain ``K`` of shape ``m×n``; the attacked gain ``K_g`` is ``K`` with its velocity entry
  ``K[0, 1]`` overwritten (or offset) by the :class:`~platoon_design.attacks.GainAttack`,
  every other entry nominal (:func:`attacked_gain`, as
  :func:`~platoon_design.simulation.general.simulate_general` applies it).
* Tracking error ``δ ∈ R^{nN}`` (vehicle-major: ``δ = [δ_1; …; δ_N]``, ``δ_i ∈ R^n``),
  broadcast error ``e = x̂ − x`` and ``q̂ = −(H ⊗ I_n)(δ + e)``; control every step,
  ``u_i = K_i q̂_i`` with ``K_i = K_g`` for an attacked follower, else ``K``.
  So ``δ⁺ = M δ + E e`` with ``M = I ⊗ A − 𝔅 (H ⊗ I_n)``, ``E = −𝔅 (H ⊗ I_n)``,
  ``𝔅 = blkdiag(B K_i)``.
* **Modal form** (every follower attacked together): with ``H = U Λ Uᵀ`` (orthogonal ``U``)
  and ``δ̃ = (Uᵀ ⊗ I_n) δ``, ``ẽ = (Uᵀ ⊗ I_n) e``, both steps are block diagonal:
  ``δ̃_l⁺ = (A − λ_l B K_•) δ̃_l − λ_l B K_• ẽ_l`` with ``K_• ∈ {K, K_g}``, and
  ``‖q̂‖² = Σ_l λ_l² ‖δ̃_l + ẽ_l‖²``, ``‖e‖² = Σ_l ‖ẽ_l‖²``. A schedule acts on every mode
  identically, so the platoon is stable under a class of schedules iff every mode is.
  Attacks on a strict subset of the followers do not decouple: the **full form** keeps the
  ``nN``-dimensional maps.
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
        ``True``: one ``n×n`` block per distinct eigenvalue of ``H``; ``False``: one ``nN``
        block.
    lambdas : ndarray, shape (m,)
        Eigenvalue of each block (modal) or ``[nan]`` (full).
    S, G : ndarray, shape (m, d, d)
        Safe and attacked state maps.
    ES, EG : ndarray, shape (m, d, d)
        Maps of the broadcast error ``e`` (safe, attacked).
    Q : ndarray, shape (m, d, d)
        ``q̂ = Q (δ + e)``: ``−λ_l I_n`` per mode, ``−(H ⊗ I_n)`` full.
    n : int
        Followers ``N``.
    states : int
        States per vehicle ``n`` (the size of ``e_i`` and ``q̂_i`` in the trigger rule).
    """

    modal: bool
    lambdas: np.ndarray
    S: np.ndarray
    G: np.ndarray
    ES: np.ndarray
    EG: np.ndarray
    Q: np.ndarray
    n: int
    states: int = 2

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


def gain_matrix(K, model: PlatoonModel) -> np.ndarray:
    """``K`` as the ``m×n`` array of ``model`` (a flat ``[k_p, k_v]`` is read as ``1×2``)."""
    return np.asarray(K, dtype=float).reshape(model.n_inputs, model.n_states)


def attacked_gain(K, gain_attack) -> np.ndarray:
    """``K_g``: ``K`` (``m×n``) with its velocity entry ``K[0, 1]`` attacked, the rest nominal.

    Examples
    --------
    >>> from platoon_design.attacks import GainAttack
    >>> attacked_gain(np.array([[0.5, 1.0, 0.2]]), GainAttack(attacked_kv=3.25)).tolist()
    [[0.5, 3.25, 0.2]]
    """
    K = np.asarray(K, dtype=float)
    Kg = K.copy()
    Kg[0, 1] = gain_attack.attacked_gain(K[:1, :2])[0, 1]
    return Kg


def modal_loops(topology: Topology, model: PlatoonModel, K, Kg) -> Loops:
    """``n×n`` blocks ``A − λ_l B K`` and ``A − λ_l B K_g`` for every distinct ``λ_l`` of ``H``."""
    A, B = model.A, model.B
    K, Kg = gain_matrix(K, model), gain_matrix(Kg, model)
    nx = A.shape[0]
    lam = distinct_eigenvalues(topology)
    BK, BKg = B @ K, B @ Kg
    S = A[None] - lam[:, None, None] * BK[None]
    G = A[None] - lam[:, None, None] * BKg[None]
    ES = -lam[:, None, None] * BK[None]
    EG = -lam[:, None, None] * BKg[None]
    Q = -lam[:, None, None] * np.eye(nx)[None]
    return Loops(True, lam, S, G, ES, EG, Q, topology.n, nx)


def full_maps(topology: Topology, model: PlatoonModel, K, Kg, attacked) -> tuple:
    """``(M, E)`` of one step in full coordinates with the followers ``attacked`` (bool (N,))."""
    n = topology.n
    A, B = model.A, model.B
    nx = A.shape[0]
    K, Kg = gain_matrix(K, model), gain_matrix(Kg, model)
    attacked = np.asarray(attacked, dtype=bool).reshape(n)
    Ks = np.where(attacked[:, None, None], Kg[None], K[None])  # (N, m, n)
    # blkdiag(B K_i) (H ⊗ I_n): block (i, j) = H_ij B K_i  (B K_i is n×n)
    BKi = B[None, :, :] @ Ks  # (N, n, n)
    H = np.asarray(topology.H, dtype=float)
    blocks = H[:, :, None, None] * BKi[:, None, :, :]  # (N, N, n, n)
    E = -blocks.transpose(0, 2, 1, 3).reshape(nx * n, nx * n)
    M = np.kron(np.eye(n), A) + E
    return M, E


def full_loops(topology: Topology, model: PlatoonModel, K, Kg, targets_mask) -> Loops:
    """The ``nN``-dimensional safe and attacked maps (attack on ``targets_mask``)."""
    n = topology.n
    nx = model.n_states
    S, ES = full_maps(topology, model, K, Kg, np.zeros(n, dtype=bool))
    G, EG = full_maps(topology, model, K, Kg, targets_mask)
    Q = -np.kron(np.asarray(topology.H, dtype=float), np.eye(nx))
    return Loops(False, np.array([np.nan]), S[None], G[None], ES[None], EG[None], Q[None], n, nx)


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
