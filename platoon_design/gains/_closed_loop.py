"""Closed-loop building blocks of :mod:`platoon_design.gains.stability`: gains, ``H``'s spectrum, ``ρ(A − λBK)``.

The model and gain arguments (``K`` as an ``m×n`` array, the velocity-gain offset of a gain
modification attack), the distinct eigenvalues of ``H`` and the spectral radius of the
diagonal blocks ``A − λBK`` of the Schur-transformed closed loop (batched for any model; the
Euler double integrator's closed form for real ``λ``).
"""

from __future__ import annotations

import numpy as np

from .. import lmi
from .._checks import as_array, check_type
from ..model import PlatoonModel
from ..topology import Topology


def _model(model) -> PlatoonModel:
    if model is None:
        return PlatoonModel()
    return check_type("model", model, PlatoonModel)


def _fast(topology: Topology, model: PlatoonModel) -> bool:
    """The paper's closed forms apply: undirected graph and Euler double integrator."""
    return not topology.directed and model.is_paper_model


def _as_gain(K, model: PlatoonModel | None = None) -> np.ndarray:
    K = as_array("K", K)
    if model is None or model.is_paper_model:
        if K.size != 2:
            raise ValueError(f"K must have two entries [kp, kv], got shape {K.shape}")
        return K.reshape(1, 2)
    m, n = model.n_inputs, model.n_states
    if K.size != m * n or (K.ndim == 2 and K.shape != (m, n)):
        raise ValueError(f"K must have shape ({m}, {n}) for this model, got {K.shape}")
    return K.reshape(m, n)


def _offset(K: np.ndarray, g: float) -> np.ndarray:
    if not g:
        return K
    Kg = K.copy()
    Kg[:, 1] += g
    return Kg


# ---------------------------------------------------------------------------- spectra
def distinct_eigenvalues(topology: Topology, *, tol: float = 1e-12) -> np.ndarray:
    """Distinct eigenvalues of ``H`` (complex), merged within ``tol·max|λ|``.

    Parameters
    ----------
    topology : Topology
        Undirected or directed.
    tol : float, default 1e-12
        Relative merging tolerance (repeated eigenvalues of a lower-triangular ``H`` are
        exact repeats of its diagonal).

    Examples
    --------
    >>> distinct_eigenvalues(Topology.predecessor_following(50))
    array([1.+0.j])
    """
    check_type("topology", topology, Topology)
    ev = np.asarray(topology.eigenvalues).astype(complex)
    if ev.size <= 1:
        return ev
    scale = tol * max(1.0, float(np.abs(ev).max()))
    ev = ev[np.lexsort((ev.imag, ev.real))]
    keep = np.ones(ev.size, dtype=bool)
    keep[1:] = np.abs(np.diff(ev)) > scale
    return ev[keep]


def _rho_blocks(model: PlatoonModel, K: np.ndarray, lams) -> np.ndarray:
    """``ρ(A − λBK)`` for an array of (complex) ``λ``: one batched ``eigvals``."""
    lams = np.atleast_1d(np.asarray(lams, dtype=complex))
    A, BK = model.A, model.B @ K
    F = A[None] - lams[:, None, None] * BK[None]
    return np.abs(np.linalg.eigvals(F)).max(axis=1)


def _rho_at(model: PlatoonModel, K: np.ndarray, lam) -> np.ndarray:
    """Spectral radius of ``A − λBK`` for an array of real ``λ`` (Euler closed form)."""
    T = model.sampling_time
    kp, kv = float(K[0, 0]), float(K[0, 1])
    lam = np.asarray(lam, dtype=float)
    # Eigenvalues μ = 1 − z with z² − bz + aT = 0, b = λT·k_v, a = λT·k_p. The discriminant
    # is formed as b² − 4aT, not as tr² − 4·det: both of those are ≈ 4 for small λ, and their
    # difference would lose every digit of a margin 1 − ρ = O(λ) (long platoons, λ ~ 1/N²).
    b = lam * T * kv
    aT = lam * T * T * kp
    disc = b * b - 4.0 * aT
    sq = np.sqrt(np.abs(disc))
    # real roots: the small z without cancellation (2aT / (b + √disc)), the large one directly
    with np.errstate(divide="ignore", invalid="ignore"):
        z_small = np.where(b + sq != 0, 2.0 * aT / (b + sq), 0.0)
    real = np.maximum(np.abs(1.0 - z_small), np.abs(1.0 - (b + sq) / 2.0))
    # complex pair: |μ|² = det = 1 − λT(k_v − T·k_p)
    cplx = np.sqrt(np.abs(1.0 - (b - aT)))
    return np.where(disc >= 0, real, cplx)


def _balance(P: np.ndarray) -> np.ndarray:
    """``D = diag(1/√P_ii)``: ``DPD`` has unit diagonal (an exact congruence)."""
    return np.diag(1.0 / np.sqrt(np.abs(np.diag(P))))


def _block_decay(model: PlatoonModel, K: np.ndarray, P: np.ndarray, lams) -> np.ndarray:
    """``1 − λ_max(F_lᴴ P F_l, P)`` per (complex) ``λ_l``: batched, balanced coordinates."""
    lams = np.atleast_1d(np.asarray(lams, dtype=complex))
    D = _balance(P)
    Di = np.linalg.inv(D)
    Pt = D @ P @ D
    R = np.linalg.cholesky(lmi.sym(Pt)).T  # Pt = RᵀR
    Ri = np.linalg.inv(R)
    At = R @ Di @ model.A @ D @ Ri
    BKt = R @ Di @ model.B @ K @ D @ Ri
    F = At[None] - lams[:, None, None] * BKt[None]
    s = np.linalg.norm(F, ord=2, axis=(1, 2))
    return 1.0 - s * s


def _check_P(P, model: PlatoonModel) -> np.ndarray:
    n = model.n_states
    return as_array("P", P, shape=(n, n), symmetric=True)
