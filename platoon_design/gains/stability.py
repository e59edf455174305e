r"""Lemma 1 generalised: closed-loop stability and Lyapunov certificates for any model and graph.

Conventions
-----------
* The closed loop of the tracking error is ``δ(t+1) = J δ(t)``, ``J = I_N ⊗ A − H ⊗ BK``
  (eq. (9)); ``K`` is ``m×n`` (``[k_p, k_v]`` for the double integrator).
* ``gain_offset`` ``g`` adds ``g`` to the velocity gain, column 1 of ``K`` (a gain
  modification attack on every vehicle): ``K_g = K + g·[0, 1, 0, …]``.
* A *decay rate* ``α`` is per step: ``V(δ(t+1)) ≤ (1 − α) V(δ(t))``.

Exact stability test
--------------------
With the complex Schur form ``H = U T U*`` (``T`` upper triangular), ``(U* ⊗ I) J (U ⊗ I)``
is block upper triangular with diagonal blocks ``A − λ_l BK``: ``J`` is Schur stable iff
``ρ(A − λ_l BK) < 1`` at every eigenvalue ``λ_l`` of ``H``, complex or not, diagonalisable or
not. :func:`spectral_radius` evaluates exactly this, vectorised over the distinct eigenvalues
(one batched ``eigvals`` of ``n×n`` blocks). For the paper's Euler double integrator on an
undirected graph the endpoint lemma of :mod:`platoon_design.gains.synthesis` reduces it to
``λ_1`` and ``λ_N`` and a closed form (the fast path, cross-checked in the tests).

Certificates
------------
*Undirected graph* (``H = Hᵀ``, orthogonally diagonalisable): ``V = δᵀ(I ⊗ P)δ`` decouples,
and by the convexity lemma (``λ ↦ (A − λBK)ᵀP(A − λBK)`` is a convex quadratic for any
``A, B, K``) the two extreme eigenvalues suffice.

*Directed graph*: a graph weighting ``V = δᵀ(Π ⊗ P)δ``, derived and checked in
:mod:`platoon_design.gains.graph_certificates`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import _serial, lmi
from .._checks import as_array, check_real, check_type
from ..errors import InfeasibleDesignError
from ..model import PlatoonModel
from ..topology import Topology
from ._closed_loop import (
    _as_gain,
    _balance,
    _fast,
    _model,
    _offset,
    _rho_at,
    _rho_blocks,
    distinct_eigenvalues,
)
from ._exact import RATIONAL_BELOW, rational_decay
from .graph_certificates import closed_loop_certificate

__all__ = [
    "CandidateRank",
    "StabilityRegion",
    "certified_decay",
    "distinct_eigenvalues",
    "is_stable",
    "rank_topologies",
    "spectral_radius",
    "stability_region",
]


def spectral_radius(
    topology: Topology, model: PlatoonModel | None, K, *, gain_offset: float = 0.0
) -> float:
    """``ρ(I ⊗ A − H ⊗ BK)``, exactly, over every eigenvalue of ``H`` (module docstring).

    The paper's model on an undirected graph uses the endpoint lemma (two eigenvalues, closed
    form); every other case evaluates ``ρ(A − λBK)`` at each distinct eigenvalue.

    Parameters
    ----------
    topology : Topology
        Undirected or directed.
    model : PlatoonModel or None
        ``None`` means ``PlatoonModel(0.2)``.
    K : array_like, shape (m, n)
        Gain (``[k_p, k_v]`` for the double integrator).
    gain_offset : float, default 0
        Added to the velocity gain (a gain-modification attack on every vehicle).

    Examples
    --------
    >>> round(spectral_radius(Topology.bidirectional(6), None, [[0.2, 2.0]]), 6)
    0.988544
    >>> m = PlatoonModel.actuator_lag(0.2, tau=0.5)
    >>> spectral_radius(Topology.predecessor_following(10), m, [[0.3, 1.2, 0.2]]) < 1
    True
    """
    model = _model(model)
    check_type("topology", topology, Topology)
    K = _offset(_as_gain(K, model).copy(), check_real("gain_offset", gain_offset))
    if _fast(topology, model):
        return float(_rho_at(model, K, [topology.lambda_min, topology.lambda_max]).max())
    return float(_rho_blocks(model, K, distinct_eigenvalues(topology)).max())


def is_stable(topology: Topology, model: PlatoonModel | None, K) -> bool:
    """``True`` when the nominal closed loop ``I ⊗ A − H ⊗ BK`` is Schur stable.

    Parameters
    ----------
    topology : Topology
        Undirected or directed.
    model : PlatoonModel or None
        ``None`` means ``PlatoonModel(0.2)``.
    K : array_like, shape (m, n)
        Gain (``[k_p, k_v]`` for the double integrator).

    Examples
    --------
    >>> is_stable(Topology.bidirectional(6), None, [[0.2, 2.0]])
    True
    >>> is_stable(Topology.bidirectional(6), None, [[0.2, 3.0]])
    False
    """
    return spectral_radius(topology, model, K) < 1.0


# ---------------------------------------------------------------------------- Lemma 1
@dataclass(frozen=True)
class StabilityRegion(_serial.Record):
    """Lemma 1: the consensus closed loop is Schur stable iff ``k_p > 0`` and
    ``T k_p < k_v < 2/(T λ_max) + T k_p / 2`` (paper's model, undirected graph).

    For other models or directed graphs: the open interval of velocity gains ``k_v`` (the
    other entries of the gain fixed) around the design's ``k_v`` on which the exact test
    :func:`is_stable` holds, found by bisection.

    Attributes
    ----------
    kp : float
        The proportional gain the region is drawn for.
    kv_low, kv_high : float
        Open interval of stabilising ``k_v``.
    lambda_max : float
        ``λ_max(H)`` of the topology (directed: the largest modulus ``|λ|``).
    sampling_time : float
        ``T`` of the model.
    """

    kp: float
    kv_low: float
    kv_high: float
    lambda_max: float
    sampling_time: float

    def contains(self, kv: float) -> bool:
        """``True`` when ``kv`` lies strictly inside the region (and ``k_p > 0``).

        Parameters
        ----------
        kv : float
            Velocity gain.
        """
        return self.kp > 0 and self.kv_low < kv < self.kv_high


def _lambda_max_of(topology) -> float:
    if isinstance(topology, Topology):
        return topology.lambda_max
    return check_real("lambda_max", topology, low=0.0, low_open=True)


def stability_region(
    topology: Topology | float,
    model: PlatoonModel | None = None,
    kp: float = 0.0,
    *,
    gain=None,
) -> StabilityRegion:
    """Lemma 1's ``k_v`` interval for a given ``k_p``, or its exact generalisation.

    Parameters
    ----------
    topology : Topology or float
        The topology, or directly its ``λ_max(H)`` (paper's model only).
    model : PlatoonModel, optional
        Defaults to ``PlatoonModel(0.2)``.
    kp : float
        Proportional gain (paper's model; ignored when ``gain`` is given).
    gain : array_like, shape (m, n), optional
        Full gain. Required for a model other than the paper's or a directed graph: the
        region is then the interval of ``K[:, 1]`` (velocity gain, other entries fixed)
        around ``gain``'s own value on which the exact test holds (bisection to 1e-12;
        empty, ``kv_low = kv_high = k_v``, when ``gain`` itself is not stabilising).

    Examples
    --------
    >>> r = stability_region(Topology.bidirectional(6), kp=0.1)
    >>> round(r.kv_low, 6), round(r.kv_high, 5)
    (0.02, 2.66188)
    """
    model = _model(model)
    if isinstance(topology, Topology) and not _fast(topology, model):
        if gain is None:
            raise ValueError(
                "gain is required: the closed form of Lemma 1 holds for the paper's Euler "
                "double integrator on an undirected graph only"
            )
        return _region_exact(topology, model, _as_gain(gain, model))
    if not model.is_paper_model:
        raise ValueError("topology must be a Topology for a model other than the paper's")
    if gain is not None:
        kp = float(_as_gain(gain, model)[0, 0])
    kp = check_real("kp", kp)
    lam = _lambda_max_of(topology)
    T = model.sampling_time
    return StabilityRegion(kp, T * kp, 2.0 / (T * lam) + T * kp / 2.0, lam, T)


def _region_exact(topology: Topology, model: PlatoonModel, K: np.ndarray) -> StabilityRegion:
    lams = distinct_eigenvalues(topology)
    kv = float(K[0, 1])

    def stable(v: float) -> bool:
        return bool(_rho_blocks(model, _offset(K, v - kv), lams).max() < 1.0)

    def edge(direction: float) -> float:
        if not stable(kv):
            return kv
        step = max(1.0, abs(kv))
        inside, out = kv, kv + direction * step
        while stable(out):
            inside, out = out, kv + direction * (abs(out - kv) * 2.0)
            if abs(out - kv) > 1e12 * step:
                return direction * math.inf
        for _ in range(200):
            mid = 0.5 * (inside + out)
            if abs(out - inside) <= 1e-12 * max(1.0, abs(mid)) or mid in (inside, out):
                break
            inside, out = (mid, out) if stable(mid) else (inside, mid)
        return 0.5 * (inside + out)

    return StabilityRegion(
        float(K[0, 0]),
        edge(-1.0),
        edge(1.0),
        float(np.abs(lams).max()),
        model.sampling_time,
    )


# ---------------------------------------------------------------------------- certificates
def certified_decay(topology: Topology, model: PlatoonModel | None, K, P) -> float:
    """Largest ``α`` with ``V(δ(t+1)) ≤ (1 − α)V(δ(t))`` certified by ``P`` (numpy).

    Undirected: ``V = δᵀ(I ⊗ P)δ``, i.e. ``(A − λBK)ᵀP(A − λBK) ⪯ (1 − α)P`` at ``λ_1`` and
    ``λ_N`` (convexity lemma). Directed: ``V = δᵀ(Π ⊗ P)δ`` with the graph weighting of
    :func:`~platoon_design.gains.graph_certificates.closed_loop_certificate`. A negative value means ``P`` certifies no decrease.
    Computed in balanced coordinates (``P̃ = DPD`` with unit diagonal, ``M̃ = D⁻¹MD``), so
    an ill-conditioned ``P`` does not spoil the generalized eigenvalue.

    Parameters
    ----------
    topology : Topology
        Undirected or directed.
    model : PlatoonModel or None
        ``None`` means ``PlatoonModel(0.2)``.
    K : array_like, shape (m, n)
        Gain (``[k_p, k_v]`` for the double integrator).
    P : array_like, shape (n, n)
        Candidate Lyapunov matrix (symmetric positive definite).
    """
    model = _model(model)
    check_type("topology", topology, Topology)
    if topology.directed or not model.is_paper_model:
        return closed_loop_certificate(topology, model, K, P).decay_rate
    K = _as_gain(K)
    P = as_array("P", P, shape=(2, 2), symmetric=True)
    A, B = model.A, model.B
    D = _balance(P)
    Di = np.linalg.inv(D)
    Pt = D @ P @ D
    worst = -math.inf
    for lam in (topology.lambda_min, topology.lambda_max):
        M = Di @ (A - lam * B @ K) @ D
        worst = max(worst, lmi.generalized_max_eig(M.T @ Pt @ M, Pt))
    return 1.0 - worst


def verify_certificate(topology, model, K, P, decay_rate, *, gain_offsets=(0.0,)) -> dict:
    """Independent numpy re-check of ``(A − λBK_g)ᵀP(A − λBK_g) ⪯ (1 − α)P`` (undirected).

    Returns the smallest eigenvalue of ``(1 − α)P̃ − M̃ᵀP̃M̃`` (balanced coordinates, relative
    to ``‖P̃‖``) for each extreme eigenvalue and each gain offset, and raises
    :class:`~platoon_design.errors.InfeasibleDesignError` if any is negative beyond rounding.

    The rounding allowance is ``1e-9`` relative, shrunk in proportion to ``α`` below
    ``α = 10⁻⁶`` (long platoons): a fixed allowance would accept a claimed rate several times
    the true one there. For a two-state single-input model and ``α < 10⁻⁶`` the rate is checked
    in exact rational arithmetic on the stored floats
    (:func:`~platoon_design.gains._exact.rational_decay`), since the floating-point margin
    keeps only ``ε/α`` relative accuracy.
    """
    A, B = model.A, model.B
    K = _as_gain(K, model)
    out = {}
    exact = decay_rate < RATIONAL_BELOW and A.shape == (2, 2) and B.shape == (2, 1)
    tol = 1e-9 * min(1.0, max(decay_rate, 0.0) / RATIONAL_BELOW)
    if lmi.min_eig(P) <= 0 or np.any(np.diag(P) <= 0):
        raise InfeasibleDesignError("certificate P is not positive definite", condition="P > 0")
    D = _balance(P)
    Di = np.linalg.inv(D)
    Pt = D @ P @ D  # balanced: unit diagonal, the margin is relative to ‖P̃‖ ≈ 1
    nP = float(np.linalg.norm(Pt, 2))
    for g in gain_offsets:
        Kg = _offset(K, g)
        for name, lam in (("lambda_min", topology.lambda_min), ("lambda_max", topology.lambda_max)):
            M = Di @ (A - lam * B @ Kg) @ D
            m = lmi.min_eig((1 - decay_rate) * Pt - M.T @ Pt @ M) / nP
            out[f"decay_lmi_{name}" + (f"_g{g:g}" if g else "")] = m
            if exact:
                true = rational_decay(model, Kg, P, (lam,))
                out[f"exact_decay_{name}" + (f"_g{g:g}" if g else "")] = true
                failed = decay_rate > true * (1 + 1e-9)
            else:
                failed = m < -tol
            if failed:
                raise InfeasibleDesignError(
                    f"certificate check failed at {name}={lam:.6g} (gain offset {g}): "
                    f"min eig {m:.3e} < 0",
                    condition="decay certificate",
                    details={"min_eig": m, "lambda": lam, "gain_offset": g},
                )
    return out


# ---------------------------------------------------------------------------- ranking
@dataclass(frozen=True)
class CandidateRank:
    """One ranked candidate of :func:`rank_topologies`.

    Attributes
    ----------
    index : int
        Position of the candidate in the given list.
    topology : Topology
        The candidate.
    spectral_radius : float
        ``ρ`` of the nominal closed loop (exact test).
    attacked_spectral_radius : float or None
        ``ρ`` with the velocity gain replaced by ``attacked_kv`` (when given).
    kv_threshold : float
        Upper end of the stabilising ``k_v`` interval around ``K`` (exact, bisection).
    """

    index: int
    topology: Topology
    spectral_radius: float
    attacked_spectral_radius: float | None
    kv_threshold: float


def rank_topologies(
    candidates, model: PlatoonModel | None, K, *, attacked_kv: float | None = None
) -> tuple[CandidateRank, ...]:
    """Rank a given list of topologies (directed or not) for a fixed gain by the exact test.

    :func:`~platoon_design.mitigation.search_topologies` generates undirected candidates from
    bandwidth limits; for directed candidates (PF, PLF, TPF, TPLF, ... or any list) this ranks
    them instead: by the attacked spectral radius when ``attacked_kv`` is given (smallest
    first), else by the ``k_v`` threshold (largest first, the widest margin against a gain
    attack), ties by the nominal spectral radius.

    Parameters
    ----------
    candidates : sequence of Topology
        Candidates with the same number of followers.
    model : PlatoonModel or None
        ``None`` means ``PlatoonModel(0.2)``.
    K : array_like, shape (m, n)
        The gain, fixed for every candidate.
    attacked_kv : float, optional
        Velocity gain under attack.

    Returns
    -------
    tuple of CandidateRank

    Examples
    --------
    >>> ts = [Topology.predecessor_following(6), Topology.predecessor_leader_following(6)]
    >>> [r.index for r in rank_topologies(ts, None, [[0.5, 1.5]], attacked_kv=3.0)]
    [0, 1]
    """
    model = _model(model)
    if isinstance(candidates, Topology):
        cands = [candidates]
    elif isinstance(candidates, (str, bytes)) or not hasattr(candidates, "__iter__"):
        raise TypeError(
            f"candidates must be a sequence of Topology, got {type(candidates).__name__}"
        )
    else:
        cands = list(candidates)
    if not cands:
        raise ValueError("candidates must contain at least one Topology")
    for k, t in enumerate(cands):
        if not isinstance(t, Topology):
            raise TypeError(f"candidates[{k}] must be a Topology, got {type(t).__name__}")
    sizes = {t.n for t in cands}
    if len(sizes) > 1:
        raise ValueError(f"candidates must have the same number of followers, got {sorted(sizes)}")
    K = _as_gain(K, model)
    if attacked_kv is not None:
        attacked_kv = check_real("attacked_kv", attacked_kv)
    rows = []
    for k, t in enumerate(cands):  # one exact test per candidate (vectorised inside)
        lams = distinct_eigenvalues(t)
        rho = float(_rho_blocks(model, K, lams).max())
        rho_a = None
        if attacked_kv is not None:
            rho_a = float(_rho_blocks(model, _offset(K, attacked_kv - float(K[0, 1])), lams).max())
        kv_hi = _region_exact(t, model, K).kv_high
        rows.append(CandidateRank(k, t, rho, rho_a, kv_hi))
    if attacked_kv is not None:
        rows.sort(key=lambda r: (r.attacked_spectral_radius, r.spectral_radius))
    else:
        rows.sort(key=lambda r: (-r.kv_threshold, r.spectral_radius))
    return tuple(rows)
