"""Independent re-checks of a :class:`ModalCertificate` on the full ``2N`` closed loop."""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg as sla

from ... import lmi
from ..._checks import check_int, check_real, check_type
from ...model import PlatoonModel
from ...topology import Topology
from .result import ModalCertificate

__all__ = ["recheck_modal", "worst_initial_state"]


def _admissible_scale(H2, d, e, sigma):
    """Largest ``s ∈ [0, 1]`` with ``‖s e_i‖² ≤ σ‖q̂_i(d + s e)‖²`` for every vehicle (batched)."""
    lo = np.zeros(d.shape[0])
    hi = np.ones(d.shape[0])

    def ok(sc):
        ee = sc[:, None] * e
        q = (d + ee) @ H2.T
        n = e.shape[1] // 2
        ne = (ee.reshape(-1, n, 2) ** 2).sum(-1)
        nq = (q.reshape(-1, n, 2) ** 2).sum(-1)
        return np.all(ne <= sigma * nq, axis=1)

    good = ok(hi)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        g = ok(mid)
        lo = np.where(g, mid, lo)
        hi = np.where(g, hi, mid)
    return np.where(good, 1.0, lo)


def recheck_modal(
    certificate: ModalCertificate,
    topology: Topology,
    *,
    model: PlatoonModel | None = None,
    samples: int = 20000,
    rng=None,
) -> dict:
    """Independent re-check of a :class:`ModalCertificate` on the full ``2N`` closed loop.

    1. The ``4N×4N`` S-procedure matrix rebuilt with ``np.kron`` in vehicle coordinates
       (``F = [I⊗A − H⊗BK, −H⊗BK]``, ``q̂ = −(H⊗I₂)(δ + e)``, ``P`` the full matrix),
       largest eigenvalue after equilibration (negative = holds), decay and growth.
    2. Adversarial sampling of admissible ``(δ, e)`` (the **per-vehicle** rule): random pairs
       plus the worst modal directions of the certificate, each ``e`` scaled to the largest
       admissible multiple; worst ``V⁺/V`` against ``1 − α`` and ``1 + γ``.

    Parameters
    ----------
    certificate : ModalCertificate
    topology : Topology
    model : PlatoonModel, optional
    samples : int
    rng : int or Generator, optional

    Returns
    -------
    dict
        ``kron_decay_max_eig``, ``kron_growth_max_eig`` (relative), ``sampled_decay_ratio``,
        ``sampled_growth_ratio`` (worst ``V⁺/V``), ``one_minus_alpha``, ``one_plus_gamma``.
    """
    check_type("certificate", certificate, ModalCertificate)
    check_type("topology", topology, Topology)
    samples = check_int("samples", samples, low=1)
    model = PlatoonModel() if model is None else check_type("model", model, PlatoonModel)
    rng = np.random.default_rng(rng)
    n = topology.n
    if certificate.P.shape != (2 * n, 2 * n):
        raise ValueError(f"certificate is for {certificate.P.shape[0] // 2} followers, not {n}")
    H = np.asarray(topology.H, dtype=float)
    P = certificate.P
    sigma = certificate.sigma
    s = math.sqrt(sigma)
    H2 = np.kron(H, np.eye(2))
    out = {"one_minus_alpha": 1.0 - certificate.alpha}
    phases = [("decay", certificate.K, 1.0 - certificate.alpha, certificate.tau_decay)]
    if certificate.gamma is not None:
        out["one_plus_gamma"] = 1.0 + certificate.gamma
        phases.append(("growth", certificate.Kg, 1.0 + certificate.gamma, certificate.tau_growth))
    maps = {}
    for name, Kx, rate, kap in phases:
        maps[name], out[f"kron_{name}_max_eig"] = _kron_check(model, H, P, Kx, rate, kap, sigma)
    # adversarial sampling (per-vehicle admissible pairs)
    d = rng.standard_normal((samples, 2 * n))
    e = rng.standard_normal((samples, 2 * n))
    extra_d, extra_e = _worst_directions(certificate, H, model, list(maps), rng)
    d = np.vstack([d, extra_d])
    e = np.vstack([e, extra_e])
    if s > 0:
        sc = _admissible_scale(H2, d, e, sigma)
        e = sc[:, None] * e
    else:
        e = np.zeros_like(e)
    V0 = np.einsum("ba,ac,bc->b", d, P, d)
    for name, (Fd, Fe) in maps.items():
        x1 = d @ Fd.T + e @ Fe.T
        V1 = np.einsum("ba,ac,bc->b", x1, P, x1)
        out[f"sampled_{name}_ratio"] = float((V1 / V0).max())
    return out


def _kron_check(model, H, P, Kx, rate, kap, sigma):
    """The ``4N×4N`` S-procedure matrix with ``np.kron``: ``((F_δ, F_e), relative max eig)``."""
    A, B = model.A, model.B
    n = H.shape[0]
    s = math.sqrt(sigma)
    I2n = np.eye(2 * n)
    BK = np.kron(H, B @ Kx)
    Fd = np.kron(np.eye(n), A) - BK
    Fe = -BK
    if s > 0:
        # scaled e = √σ ẽ: multiplier of (‖q̃‖² − ‖ẽ‖²) is κσ
        F = np.hstack([Fd, s * Fe])
        Q = -np.kron(H, np.eye(2)) @ np.hstack([I2n, s * I2n])
        E = np.hstack([np.zeros((2 * n, 2 * n)), I2n])
        M = (
            F.T @ P @ F
            - rate * np.block([[P, 0 * P], [0 * P, 0 * P]])
            + kap * sigma * (Q.T @ Q - E.T @ E)
        )
    else:
        M = Fd.T @ P @ Fd - rate * P
    return (Fd, Fe), lmi.rel_max_eig(0.5 * (M + M.T))


def _worst_directions(certificate, H, model, names, rng):
    """Worst directions of each mode of the certificate, lifted to vehicle coordinates."""
    n = H.shape[0]
    s = math.sqrt(certificate.sigma)
    lam, U = np.linalg.eigh(H)
    UI = np.kron(U, np.eye(2))
    extra_d, extra_e = [], []
    for name in names:
        Kx = certificate.K if name == "decay" else certificate.Kg
        for j, (_w, v) in enumerate(_mode_worst(model, lam, Kx, certificate.P_modes)):
            for c in (0.0, 0.5, 1.0):
                dm = np.zeros(2 * n)
                dm[2 * j : 2 * j + 2] = v
                em = np.zeros(2 * n)
                em[2 * j : 2 * j + 2] = -c * v * (s / (1 + s) if s > 0 else 0.0)
                extra_d.append(UI @ dm)
                extra_e.append(UI @ em + 1e-3 * rng.standard_normal(2 * n) * s)
    return np.array(extra_d), np.array(extra_e)


def worst_initial_state(
    certificate: ModalCertificate,
    topology: Topology,
    *,
    model: PlatoonModel | None = None,
    scale: float = 10.0,
    spacing: float = 20.0,
    leader_velocity: float = 12.0,
) -> np.ndarray:
    """Initial state along the direction where a safe step with ``e = 0`` contracts ``V`` least.

    The mode ``j`` and the vector ``v`` maximising ``δ̃ᵀ(A − λ_jBK)ᵀP_j(A − λ_jBK)δ̃ / δ̃ᵀP_jδ̃``
    (generalised eigenvector), lifted to vehicle coordinates (``δ = (U⊗I₂)δ̃``) and scaled to
    ``max|δ| = scale``; the leader at ``[0, leader_velocity]`` and follower ``i`` at
    ``x₀ − [i·spacing, 0] + δ_i``. Every vehicle broadcasts at ``t = 0``, so the first step of a
    run from this state has ``e = 0``: it is where an envelope more optimistic than the true
    one-step contraction is refuted first.

    Parameters
    ----------
    certificate : ModalCertificate
    topology : Topology
    model : PlatoonModel, optional
    scale, spacing, leader_velocity : float

    Returns
    -------
    ndarray, shape (N+1, 2)
    """
    check_type("certificate", certificate, ModalCertificate)
    check_type("topology", topology, Topology)
    model = PlatoonModel() if model is None else check_type("model", model, PlatoonModel)
    scale = check_real("scale", scale, low=0.0, low_open=True)
    n = topology.n
    lam, U = np.linalg.eigh(np.asarray(topology.H, dtype=float))
    best, arg = -math.inf, None
    for j, (w, v) in enumerate(_mode_worst(model, lam, certificate.K, certificate.P_modes)):
        if w > best:
            best, arg = w, (j, v)
    j, v = arg
    dm = np.zeros(2 * n)
    dm[2 * j : 2 * j + 2] = v
    delta = (np.kron(U, np.eye(2)) @ dm).reshape(n, 2)
    delta *= scale / np.abs(delta).max()
    x = np.zeros((n + 1, 2))
    x[0] = [0.0, leader_velocity]
    x[1:, 0] = -spacing * np.arange(1, n + 1)
    x[1:, 1] = leader_velocity
    x[1:] += delta
    return x


def _mode_worst(model, lam, Kx, P_modes) -> list:
    """Per mode: the largest generalised eigenpair ``(w, v)`` of ``(A_jᵀP_jA_j, P_j)``, ``A_j = A − λ_jBK``."""
    A, B = model.A, model.B
    out = []
    for lj, Pj in zip(lam, P_modes, strict=True):
        S = A - lj * B @ Kx
        w, V = sla.eigh(S.T @ Pj @ S, Pj)
        out.append((w[-1], V[:, -1]))
    return out
