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
undirected graph the endpoint lemma of :mod:`platoon_design.synthesis` reduces it to
``λ_1`` and ``λ_N`` and a closed form (the fast path, cross-checked in the tests).

Certificates
------------
*Undirected graph* (``H = Hᵀ``, orthogonally diagonalisable): ``V = δᵀ(I ⊗ P)δ`` decouples,
and by the convexity lemma (``λ ↦ (A − λBK)ᵀP(A − λBK)`` is a convex quadratic for any
``A, B, K``) the two extreme eigenvalues suffice.

*Directed graph*: ``H`` is not normal, ``I ⊗ P`` does not decouple and is in general no
certificate even when every block ``A − λ_l BK`` is contracting. Used here: a per-eigenvalue
certificate ``F_lᴴ P F_l ⪯ (1 − α₀) P`` (``F_l = A − λ_l BK``) plus a *graph weighting*
``Π``, ``V = δᵀ(Π ⊗ P)δ``:

* ``H`` lower triangular (every follower listens to vehicles ahead only: PF, PLF, TPF,
  TPLF): ``Π = diag(ε^{2j})``, ``j = 1..N``. With ``S = diag(ε^j)``,
  ``(S ⊗ I) J (S⁻¹ ⊗ I) = I ⊗ A − H̃ ⊗ BK``, ``H̃_ji = ε^{j−i} H_ji``: the coupling below
  the diagonal shrinks with ``ε``.
* otherwise: ``Π = Re(U S² U*)`` with ``S = diag(ε^{−i})`` and ``T̃ = S T S⁻¹``,
  ``T̃_ij = ε^{j−i} T_ij``. ``U S² U*`` is Hermitian positive definite; for real ``δ``,
  ``δᴴ(US²U* ⊗ P)δ = δᵀ(Re(US²U*) ⊗ P)δ`` (the imaginary part is skew), so ``Π`` is real.

In both cases, with ``P = RᵀR`` and ``M̂ = (I ⊗ R)(I ⊗ A − H̃ ⊗ BK)(I ⊗ R⁻¹)``, the certified
rate is exactly ``α = 1 − ‖M̂‖₂²``, and the triangle inequality gives
``‖M̂‖₂ ≤ √(1 − α₀) + ε·c_H·‖R BK R⁻¹‖₂`` with ``c_H`` the sum over off-diagonals of ``H̃``
(or ``T̃``) of their largest entry at ``ε = 1``. ``ε`` is chosen so that this bound is
``√(1 − α₀/2)`` (``α ≥ α₀/2`` guaranteed), then doubled while the exact ``α`` stays above
``α₀/2``, up to ``ε = 1`` (``Π = I``).

*What non-normality changes*: the certified *rate* is close to the per-eigenvalue rate, but
``cond(Π) = ε^{−2(N−1)}``, so the *transient* bound
``‖δ(t)‖ ≤ √(cond(Π) cond(P)) (1 − α)^{t/2} ‖δ(0)‖`` grows geometrically with ``N`` (reported
as ``log10_transient_constant``); for PF the closed loop really has transients that grow
with ``N`` (a Jordan block), so no ``N``-independent quadratic certificate exists.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from . import lmi
from ._checks import as_array, check_real, check_type
from .errors import InfeasibleDesignError
from .model import PlatoonModel
from .topology import Topology, _max_eig_banded

__all__ = [
    "CandidateRank",
    "GraphWeighting",
    "StabilityRegion",
    "certified_decay",
    "closed_loop_certificate",
    "distinct_eigenvalues",
    "is_stable",
    "rank_topologies",
    "spectral_radius",
    "stability_region",
    "verify_closed_loop",
]

#: Largest ``N·n`` for a dense check of the closed loop.
_DENSE_CHECK = 600
#: Largest ``log10 cond(Π)`` for the check in original coordinates (beyond it the scaled,
#: congruent form is the well-conditioned one).
_LOG_COND_DENSE = 6.0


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
    tr = 2.0 - lam * T * kv
    det = 1.0 - lam * T * (kv - T * kp)
    disc = tr * tr - 4.0 * det
    sq = np.sqrt(np.abs(disc))
    real = (np.abs(tr) + sq) / 2.0
    cplx = np.sqrt(np.abs(det))
    return np.where(disc >= 0, real, cplx)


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
class StabilityRegion:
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

    def to_dict(self) -> dict:
        return {
            "kp": self.kp,
            "kv_low": self.kv_low,
            "kv_high": self.kv_high,
            "lambda_max": self.lambda_max,
            "sampling_time": self.sampling_time,
        }

    @classmethod
    def from_dict(cls, data: dict) -> StabilityRegion:
        return cls(**data)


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


@dataclass(frozen=True)
class GraphWeighting:
    """The graph part ``Π`` of a certificate ``V = δᵀ(Π ⊗ P)δ`` (module docstring).

    Attributes
    ----------
    kind : {"identity", "diagonal", "schur"}
        ``Π = I`` (undirected), ``diag(ε^{2j})`` (lower-triangular ``H``) or
        ``Re(U S² U*)`` (complex Schur form of ``H``).
    epsilon : float
        The ``ε`` of the weighting (1 for ``"identity"``).
    decay_rate : float
        Certified decay per step of ``V`` for the whole platoon.
    block_decay_rate : float
        ``α₀``: the smallest per-eigenvalue rate ``1 − λ_max(F_lᴴPF_l, P)``.
    log10_transient_constant : float
        ``log10 √(cond(Π) cond(P))``: ``‖δ(t)‖ ≤ 10^c (1 − α)^{t/2} ‖δ(0)‖``.
    """

    kind: str
    epsilon: float
    decay_rate: float
    block_decay_rate: float
    log10_transient_constant: float

    def to_dict(self) -> dict:
        return {
            "kind": self.kind,
            "epsilon": self.epsilon,
            "decay_rate": self.decay_rate,
            "block_decay_rate": self.block_decay_rate,
            "log10_transient_constant": self.log10_transient_constant,
        }

    @classmethod
    def from_dict(cls, data: dict) -> GraphWeighting:
        return cls(**data)


def _triangular_form(topology: Topology):
    """``(T, U)``: ``H`` itself (lower triangular, ``U = None``) or its complex Schur form."""
    if topology.is_lower_triangular:
        return topology.H_sparse.tocsr().astype(float), None
    if topology.n > 2000:
        from .errors import NotSupportedError

        raise NotSupportedError(
            f"certificates for a directed topology with N = {topology.n} > 2000 that is not "
            "lower triangular need a dense Schur form; not supported yet"
        )
    return topology.schur_form


def _scaled(T, eps: float):
    """``T̃``: entry ``(i, j)`` times ``ε^{|i − j|}`` (sparse stays sparse)."""
    if sp.issparse(T):
        C = T.tocoo()
        d = np.abs(C.row - C.col).astype(float)
        return sp.csr_matrix((C.data * eps**d, (C.row, C.col)), shape=C.shape)
    i, j = np.indices(T.shape)
    return T * eps ** np.abs(i - j).astype(float)


def _strict_upper(U: np.ndarray, T: np.ndarray) -> np.ndarray:
    """``U triu(T, 1) U*``: with the diagonal part, ``U T U*`` (split to keep the norm exact)."""
    return U @ np.triu(T, 1) @ U.conj().T


def _offdiag_constant(T) -> float:
    """Σ over off-diagonals ``k`` of the largest ``|entry|`` (the ``c_H`` of the docstring)."""
    if sp.issparse(T):
        C = T.tocoo()
        d = np.abs(C.row - C.col)
        off = d > 0
        if not off.any():
            return 0.0
        best = np.zeros(int(d.max()) + 1)
        np.maximum.at(best, d[off], np.abs(C.data[off]))
        return float(best.sum())
    n = T.shape[0]
    return float(sum(np.abs(np.diagonal(T, k)).max() for k in range(1, n)))


def _norm2_sq(M) -> float:
    """``‖M‖₂²``: dense SVD for small matrices, banded-Cholesky bisection on ``MᴴM`` else."""
    if not sp.issparse(M):
        return float(np.linalg.norm(M, 2) ** 2)
    G = (M.T @ M).tocsr()
    C = G.tocoo()
    b = int(np.abs(C.row - C.col).max()) if C.nnz else 0
    if b > 64 or G.shape[0] <= 4 * (b + 1):
        return float(np.linalg.eigvalsh(G.toarray())[-1])
    return float(_max_eig_banded(G, b))


def _hat_closed_loop(model, K, P, Tt):
    """``M̂ = (I ⊗ R)(I ⊗ A − T̃ ⊗ BK)(I ⊗ R⁻¹)`` with ``P = RᵀR``."""
    R = np.linalg.cholesky(lmi.sym(P)).T
    Ri = np.linalg.inv(R)
    Ah, BKh = R @ model.A @ Ri, R @ model.B @ K @ Ri
    if Tt is None:
        return None, BKh
    N = Tt.shape[0]
    if sp.issparse(Tt):
        return (sp.kron(sp.identity(N), Ah) - sp.kron(Tt, BKh)).tocsr(), BKh
    return np.kron(np.eye(N), Ah) - np.kron(Tt, BKh), BKh


def closed_loop_certificate(
    topology: Topology, model: PlatoonModel | None, K, P, *, gain_offset: float = 0.0
) -> GraphWeighting:
    """The largest decay this ``P`` certifies for the whole platoon, with its graph weighting.

    Undirected: ``Π = I`` and the convexity lemma (extreme eigenvalues). Directed: the graph
    weighting of the module docstring, ``ε`` chosen there. A negative ``decay_rate`` means no
    decrease is certified.

    Parameters
    ----------
    topology : Topology
        Undirected or directed.
    model : PlatoonModel or None
        ``None`` means ``PlatoonModel(0.2)``.
    K : array_like, shape (m, n)
        Gain.
    P : array_like, shape (n, n)
        Symmetric positive definite vehicle part of the certificate.
    gain_offset : float, default 0
        Added to the velocity gain before certifying.

    Examples
    --------
    >>> w = closed_loop_certificate(Topology.predecessor_following(10), None, [[0.5, 2.0]],
    ...                              [[3.0, 1.0], [1.0, 1.0]])
    >>> w.kind
    'diagonal'
    """
    model = _model(model)
    check_type("topology", topology, Topology)
    K = _offset(_as_gain(K, model), check_real("gain_offset", gain_offset))
    return _certificate(topology, model, [K], _check_P(P, model))


def _certificate(topology: Topology, model: PlatoonModel, Ks, P) -> GraphWeighting:
    """One weighting ``Π`` and rate certified for every gain in ``Ks`` (nominal, attacked)."""
    if lmi.min_eig(P) <= 0:
        raise InfeasibleDesignError("certificate P is not positive definite", condition="P > 0")
    condP = float(np.linalg.cond(P))
    if not topology.directed:
        ends = [topology.lambda_min, topology.lambda_max]
        a = min(float(_block_decay(model, K, P, ends).min()) for K in Ks)
        return GraphWeighting("identity", 1.0, a, a, 0.5 * math.log10(condP))
    lams = distinct_eigenvalues(topology)
    a0 = min(float(_block_decay(model, K, P, lams).min()) for K in Ks)
    T, U = _triangular_form(topology)
    kind = "diagonal" if U is None else "schur"
    if not a0 > 0:
        return GraphWeighting(kind, 1.0, a0, a0, math.inf)
    n = topology.n
    cH = _offdiag_constant(T)
    nBK = max(float(np.linalg.norm(_hat_closed_loop(model, K, P, None)[1], 2)) for K in Ks)
    target = math.sqrt(1.0 - a0 / 2.0) - math.sqrt(1.0 - a0)
    eps = 1.0 if cH * nBK == 0 else min(1.0, target / (cH * nBK))
    if U is not None:
        # H = U T U* holds up to the Schur backward error; in the scaled coordinates an error
        # E in H (or rounding in forming U*JU) is amplified by at most cond(S) = ε^{−(N−1)}
        u = np.finfo(float).eps
        Rc = np.linalg.cholesky(lmi.sym(P)).T
        nA = float(np.linalg.norm(Rc @ model.A @ np.linalg.inv(Rc), 2))
        nH = float(np.linalg.norm(topology.H, 2))
        resid = topology.H - (U * np.diag(T)) @ U.conj().T - _strict_upper(U, T)
        err = float(np.linalg.norm(resid, 2)) * nBK + 16.0 * n * u * (nH * nBK + nA)
    else:
        err = 0.0  # a triangular H is used exactly: its zero blocks stay exactly zero

    def rate(e: float) -> float:
        Te = _scaled(T, e)
        worst = max(_norm2_sq(_hat_closed_loop(model, K, P, Te)[0]) for K in Ks)
        s = math.sqrt(max(worst, 0.0)) + (e ** (-(n - 1)) * err if err else 0.0)
        return 1.0 - s * s

    # ε: the largest of ε₀·2^k (k = 0, 1, …, up to 1) keeping α >= α₀/2, else the best α
    grid = [eps]
    while grid[-1] < 1.0:
        grid.append(min(1.0, 2.0 * grid[-1]))
    rates = [rate(e) for e in grid]
    ok = [k for k, r in enumerate(rates) if r >= a0 / 2.0]
    k = max(ok) if ok else int(np.argmax(rates))
    eps, alpha = grid[k], float(rates[k])
    log_cond_pi = 2.0 * (n - 1) * -math.log10(eps) if eps < 1 else 0.0
    return GraphWeighting(kind, eps, alpha, a0, 0.5 * (log_cond_pi + math.log10(condP)))


def certified_decay(topology: Topology, model: PlatoonModel | None, K, P) -> float:
    """Largest ``α`` with ``V(δ(t+1)) ≤ (1 − α)V(δ(t))`` certified by ``P`` (numpy).

    Undirected: ``V = δᵀ(I ⊗ P)δ``, i.e. ``(A − λBK)ᵀP(A − λBK) ⪯ (1 − α)P`` at ``λ_1`` and
    ``λ_N`` (convexity lemma). Directed: ``V = δᵀ(Π ⊗ P)δ`` with the graph weighting of
    :func:`closed_loop_certificate`. A negative value means ``P`` certifies no decrease.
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
    """
    A, B = model.A, model.B
    K = _as_gain(K, model)
    out = {}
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
            if m < -1e-9:
                raise InfeasibleDesignError(
                    f"certificate check failed at {name}={lam:.6g} (gain offset {g}): "
                    f"min eig {m:.3e} < 0",
                    condition="decay certificate",
                    details={"min_eig": m, "lambda": lam, "gain_offset": g},
                )
    return out


def verify_closed_loop(
    topology: Topology,
    model: PlatoonModel | None,
    K,
    P,
    weighting: GraphWeighting,
    *,
    decay_rate: float | None = None,
    gain_offset: float = 0.0,
) -> float:
    """Re-check ``Jᵀ(Π ⊗ P)J ⪯ (1 − α)(Π ⊗ P)`` on the full ``nN``-dimensional closed loop.

    Small, well-conditioned cases (``N·n <= 600`` and ``cond(Π) <= 10⁶``): ``Π`` and ``J``
    are formed densely in the original coordinates and the generalized eigenvalue of
    ``(Jᵀ(Π⊗P)J, Π⊗P)`` is computed (``scipy.linalg.eigh``). Otherwise (``cond(Π)`` grows
    like ``ε^{−2(N−1)}`` and a dense generalized eigenvalue would drown in rounding) the
    congruent form ``M̂ᵀM̂ ⪯ (1 − α)I`` is built from ``J`` itself (:func:`_scaled_closed_loop`)
    and tested by a (banded) Cholesky factorisation of ``(1 − α)I − M̂ᵀM̂``, a definiteness
    test rather than the bisection that certified ``α``.

    Parameters
    ----------
    topology : Topology
        Undirected or directed.
    model : PlatoonModel or None
        ``None`` means ``PlatoonModel(0.2)``.
    K : array_like, shape (m, n)
        Gain.
    P : array_like, shape (n, n)
        Vehicle part of the certificate.
    weighting : GraphWeighting
        Graph part (from :func:`closed_loop_certificate`).
    decay_rate : float, optional
        Rate to check (default ``weighting.decay_rate``).
    gain_offset : float, default 0
        Added to the velocity gain.

    Returns
    -------
    float
        The margin: ``1 − α − λ_max`` (relative), ``>= 0`` when the certificate holds.

    Raises
    ------
    InfeasibleDesignError
        The certificate fails beyond rounding (``1e-9``).
    """
    model = _model(model)
    K = _offset(_as_gain(K, model), check_real("gain_offset", gain_offset))
    P = _check_P(P, model)
    alpha = weighting.decay_rate if decay_rate is None else float(decay_rate)
    n, nx = topology.n, model.n_states
    eps = weighting.epsilon
    log_cond_pi = 2.0 * (n - 1) * -math.log10(eps) if eps < 1 else 0.0
    if n * nx <= _DENSE_CHECK and log_cond_pi <= _LOG_COND_DENSE:
        # literal: Π and J in the original coordinates, dense generalized eigenvalue
        Pi = _graph_weight(topology, weighting)
        J = np.kron(np.eye(n), model.A) - np.kron(topology.H, model.B @ K)
        W = np.kron(Pi, P)
        W = 0.5 * (W + W.T)
        lam = float(sla.eigh(J.T @ W @ J, W, eigvals_only=True)[-1])
        margin = (1.0 - alpha) - lam
    else:
        margin = _definite_margin(_scaled_closed_loop(topology, model, K, P, weighting), alpha)
    if margin < -1e-9:
        raise InfeasibleDesignError(
            f"closed-loop certificate check failed: λ_max(Jᵀ(Π⊗P)J, Π⊗P) exceeds 1 − α = "
            f"{1 - alpha:.6g} by {-margin:.3e}",
            condition="closed-loop decay certificate",
            details={"margin": margin, "decay_rate": alpha, "kind": weighting.kind},
        )
    return margin


def _scaled_closed_loop(topology, model, K, P, weighting):
    """``M̂`` from the full closed loop ``J`` itself: ``(S U* ⊗ R) J (U S⁻¹ ⊗ R⁻¹)``.

    ``J = I ⊗ A − H ⊗ BK`` is formed (sparse for a triangular ``H``), rotated by the Schur
    vectors when ``Π`` is a Schur weighting, and every ``n×n`` block ``(r, c)`` is scaled by
    ``ε^{r−c}`` (diagonal weighting) or ``ε^{c−r}`` (Schur weighting), which is the congruence
    by ``S`` done entrywise; the blocks that vanish in exact arithmetic keep their rounding,
    amplified by at most ``ε^{−(N−1)}``. No ``T̃`` from the certification is reused.
    """
    n, nx = topology.n, model.n_states
    eps = weighting.epsilon
    R = np.linalg.cholesky(lmi.sym(P)).T
    Ri = np.linalg.inv(R)
    BK = model.B @ K
    if weighting.kind != "schur":
        J = (sp.kron(sp.identity(n), model.A) - sp.kron(topology.H_sparse, BK)).tocoo()
        rb, cb = J.row // nx, J.col // nx
        data = J.data * eps ** (rb - cb).astype(float)
        Jt = sp.csr_matrix((data, (J.row, J.col)), shape=J.shape)
        return (sp.kron(sp.identity(n), R) @ Jt @ sp.kron(sp.identity(n), Ri)).tocsr()
    _, U = _triangular_form(topology)
    J = np.kron(np.eye(n), model.A) - np.kron(topology.H, BK)
    Uk = np.kron(U, np.eye(nx))
    Jt = Uk.conj().T @ J @ Uk
    blk = np.arange(n * nx) // nx
    Jt = Jt * eps ** (blk[None, :] - blk[:, None]).astype(float)
    Rk = np.kron(np.eye(n), R)
    return Rk @ Jt @ np.kron(np.eye(n), Ri)


def _graph_weight(topology: Topology, weighting: GraphWeighting) -> np.ndarray:
    """Dense ``Π`` of a weighting (small platoons)."""
    n, eps = topology.n, weighting.epsilon
    if weighting.kind == "identity":
        return np.eye(n)
    if weighting.kind == "diagonal":
        return np.diag(eps ** (2.0 * np.arange(1, n + 1)))
    _, U = _triangular_form(topology)
    s2 = eps ** (-2.0 * np.arange(1, n + 1))
    W = (U * s2) @ U.conj().T
    W = W / s2.max()  # a positive multiple of Π is the same certificate
    return np.real(0.5 * (W + W.conj().T))


def _definite_margin(M, alpha: float) -> float:
    """Margin of ``(1 − α)I − MᵀM ⪰ 0``: decided by a banded Cholesky factorisation (shifted
    by the 1e-9 rounding allowance), the number from :func:`_norm2_sq`."""
    if not sp.issparse(M):
        G = M.conj().T @ M
        G = 0.5 * (G + G.conj().T)
        value = (1.0 - alpha) - float(np.linalg.eigvalsh(G)[-1])
        try:
            np.linalg.cholesky(((1.0 - alpha) + 1e-9) * np.eye(G.shape[0]) - G)
        except np.linalg.LinAlgError:
            return min(value, -2e-9)
        return max(value, 0.0)
    G = (M.T @ M).tocsr()
    C = G.tocoo()
    b = int(np.abs(C.row - C.col).max()) if C.nnz else 0
    ab = np.zeros((b + 1, G.shape[0]))
    low = C.row >= C.col
    ab[C.row[low] - C.col[low], C.col[low]] = -C.data[low]
    ab[0] += (1.0 - alpha) + 1e-9
    try:
        sla.cholesky_banded(ab, lower=True, check_finite=False)
    except np.linalg.LinAlgError:
        return (1.0 - alpha) - _norm2_sq(M)  # fails: report by how much
    return max(0.0, (1.0 - alpha) - _norm2_sq(M))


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
    cands = list(candidates) if not isinstance(candidates, Topology) else [candidates]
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
