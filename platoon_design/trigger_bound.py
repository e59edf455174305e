r"""A static trigger threshold certified for any topology and vehicle model (small gain).

The S-procedure certificates of :mod:`platoon_design.triggering` are written for a symmetric
``H`` and the paper's double integrator. This module certifies the static rule (21),
``‖e_i‖² ≤ σ‖q̂_i‖²`` (every vehicle, every step; broadcasters have ``e_i = 0``), for any
design of :func:`~platoon_design.gains.synthesis.design_gains`, directed graphs and general models
included, by a small-gain argument on the design's own certificate ``V = ‖Fδ‖²``.

Derivation
----------
With ``e = x̂ − x`` the tracking error obeys ``δ(t+1) = Jδ − (H ⊗ BK)e`` and the rule gives,
summed over the vehicles, ``‖e‖ ≤ √σ ‖(H ⊗ I)(δ + e)‖``.

* Diagonal weighting (lower-triangular ``H``, :mod:`platoon_design.gains.stability`): scale vehicle
  ``j`` by ``ε^j`` (``δ̃ = (S ⊗ I)δ``, ``ẽ = (S ⊗ I)e``). Each vehicle's rule is homogeneous in
  its own ``e_j`` and ``q̂_j``, so it survives the scaling: ``‖ẽ‖ ≤ √σ‖(H̃ ⊗ I)(δ̃ + ẽ)‖`` with
  ``H̃ = SHS⁻¹``. With ``P = RᵀR`` and ``z = (I ⊗ R)δ̃`` (so ``V = ‖z‖²``):
  ``‖z(t+1)‖ ≤ ‖M̂‖‖z‖ + ‖H̃‖‖RBK‖‖ẽ‖`` and, with ``s = √σ‖H̃‖ < 1``,
  ``‖ẽ‖ ≤ s/(1 − s)·‖δ̃‖ ≤ s/(1 − s)·‖R⁻¹‖‖z‖``. Hence
  ``√V(t+1) ≤ (√(1 − α) + κ s/(1 − s)) √V(t)``, ``κ = ‖H̃‖‖RBK‖‖R⁻¹‖``, independent of
  ``N`` for PF.
* Identity weighting (undirected): the same with ``H̃ = H``.
* Schur weighting: the rotation mixes vehicles, so the bound goes through the original
  coordinates: ``κ = ‖F(H ⊗ BK)‖‖F⁻¹‖`` with ``F = S U* ⊗ R`` and ``s = √σ‖H‖``.

Asking for the decay ``α_σ = f·α`` (``0 < f < 1``) gives
``s = Δ/(κ + Δ)``, ``Δ = √(1 − fα) − √(1 − α)``, and ``σ = (s/h)²``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from . import _serial
from ._checks import check_real
from .gains.graph_certificates import _norm2_sq, _scaled, _triangular_form

__all__ = ["StaticTriggerBound", "static_trigger_bound"]


@dataclass(frozen=True)
class StaticTriggerBound(_serial.Record):
    """A certified static threshold: under ``‖e_i‖² ≤ σ‖q̂_i‖²``, ``V(t+1) ≤ (1 − α_σ)V(t)``.

    Attributes
    ----------
    sigma : float
        Certified threshold ``σ`` of the static rule (21).
    decay_rate : float
        ``α_σ``: certified decay per step of the design's ``V`` under the rule.
    nominal_decay_rate : float
        ``α`` of the design (every vehicle broadcasting every step).
    kappa : float
        Gain ``κ`` of the small-gain bound (module docstring).
    h : float
        ``‖H̃‖₂`` (or ``‖H‖₂``) entering ``s = √σ·h``.
    weighting : str
        Kind of the design's graph weighting.
    """

    sigma: float
    decay_rate: float
    nominal_decay_rate: float
    kappa: float
    h: float
    weighting: str


def _norm2(M) -> float:
    if sp.issparse(M):
        return math.sqrt(max(_norm2_sq(M.tocsr()), 0.0))
    return float(np.linalg.norm(M, 2))


def static_trigger_bound(gain_design, *, decay_fraction: float = 0.5) -> StaticTriggerBound:
    """Largest static ``σ`` this small-gain bound certifies with decay ``f·α`` (docstring).

    Parameters
    ----------
    gain_design : GainDesign
        Any design of :func:`~platoon_design.gains.synthesis.design_gains`.
    decay_fraction : float, default 0.5
        ``f`` in ``(0, 1)``: the share of the design's decay rate kept under the rule.

    Returns
    -------
    StaticTriggerBound

    Examples
    --------
    >>> from platoon_design import Topology, design_gains
    >>> b = static_trigger_bound(design_gains(Topology.predecessor_following(10)))
    >>> b.sigma > 0 and b.decay_rate > 0
    True
    """
    from .gains.graph_certificates import GraphWeighting
    from .gains.synthesis import GainDesign

    if not isinstance(gain_design, GainDesign):
        raise TypeError(f"gain_design must be a GainDesign, got {type(gain_design).__name__}")
    f = check_real(
        "decay_fraction", decay_fraction, low=0.0, high=1.0, low_open=True, high_open=True
    )
    topo, model, K, P = gain_design.topology, gain_design.model, gain_design.K, gain_design.P
    w = gain_design.weighting or GraphWeighting(
        "identity", 1.0, gain_design.decay_rate, gain_design.decay_rate, 0.0
    )
    alpha = float(gain_design.decay_rate)
    R = np.linalg.cholesky(0.5 * (P + P.T)).T
    Ri = np.linalg.inv(R)
    BK = model.B @ K
    if w.kind in ("identity", "diagonal"):
        Ht = topo.H_sparse.tocsr().astype(float)
        if w.kind == "diagonal":  # H in topological order: the weighting's coordinates
            Ht = _scaled(_triangular_form(topo)[0], w.epsilon)
        h = _norm2(Ht)
        kappa = h * float(np.linalg.norm(R @ BK, 2)) * float(np.linalg.norm(Ri, 2))
    else:
        n, nx = topo.n, model.n_states
        _, U = _triangular_form(topo)
        j = np.arange(1, n + 1)
        s = w.epsilon ** (n - j * 1.0)  # S = diag(ε^{-j}) normalised to max 1
        F = np.kron(s[:, None] * U.conj().T, R)
        Finv = np.kron(U / s[None, :], Ri)
        h = float(np.linalg.norm(topo.H, 2))
        kappa = float(np.linalg.norm(F @ np.kron(topo.H, BK), 2)) * float(np.linalg.norm(Finv, 2))
        _ = nx
    delta = math.sqrt(1.0 - f * alpha) - math.sqrt(1.0 - alpha)
    s_max = delta / (kappa + delta)
    sigma = (s_max / h) ** 2
    return StaticTriggerBound(sigma, f * alpha, alpha, kappa, h, w.kind)
