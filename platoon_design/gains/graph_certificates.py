r"""Graph-weighted Lyapunov certificates for directed topologies (issue 14).

Conventions as in :mod:`platoon_design.gains.stability`: ``J = I_N ⊗ A − H ⊗ BK``, decay ``α`` per
step, ``gain_offset`` added to the velocity gain.

*Directed graph*: ``H`` is not normal, ``I ⊗ P`` does not decouple and is in general no
certificate even when every block ``A − λ_l BK`` is contracting. Used here: a per-eigenvalue
certificate ``F_lᴴ P F_l ⪯ (1 − α₀) P`` (``F_l = A − λ_l BK``) plus a *graph weighting*
``Π``, ``V = δᵀ(Π ⊗ P)δ``:

* ``H`` lower triangular (every follower listens to vehicles ahead only: PF, PLF, TPF,
  TPLF): ``Π = diag(ε^{2j})``, ``j = 1..N``. With ``S = diag(ε^j)``,
  ``(S ⊗ I) J (S⁻¹ ⊗ I) = I ⊗ A − H̃ ⊗ BK``, ``H̃_ji = ε^{j−i} H_ji``: the coupling below
  the diagonal shrinks with ``ε``. An acyclic follower graph with any labelling is first put
  in a topological order ``o`` (:attr:`Topology.topological_order`, a permutation that makes
  ``H[o][:, o]`` lower triangular); ``j`` is then the position of a vehicle in ``o`` and
  ``Π`` is that diagonal, permuted back to the vehicles' labels. Relabelling the vehicles
  never changes the weighting's kind, ``ε`` or the certified rate.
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

from .. import _serial, lmi
from .._checks import check_real, check_type
from .._lazy import lazy_module
from ..errors import InfeasibleDesignError
from ..model import PlatoonModel
from ..topology import Topology, _max_eig_banded
from ._closed_loop import (
    _as_gain,
    _block_decay,
    _check_P,
    _model,
    _offset,
    distinct_eigenvalues,
)

#: imported on first use (start-up time of the command line, issue 23)
sla = lazy_module("scipy.linalg")
sp = lazy_module("scipy.sparse")

__all__ = ["GraphWeighting", "closed_loop_certificate", "verify_closed_loop"]

#: Largest ``N·n`` for a dense check of the closed loop.
_DENSE_CHECK = 600
#: Largest ``log10 cond(Π)`` for the check in original coordinates (beyond it the scaled,
#: congruent form is the well-conditioned one).
_LOG_COND_DENSE = 6.0


@dataclass(frozen=True)
class GraphWeighting(_serial.Record):
    """The graph part ``Π`` of a certificate ``V = δᵀ(Π ⊗ P)δ`` (module docstring).

    Attributes
    ----------
    kind : {"identity", "diagonal", "schur"}
        ``Π = I`` (undirected), ``diag(ε^{2j})`` (acyclic follower graph; ``j`` the position
        of a vehicle in :attr:`Topology.topological_order`) or ``Re(U S² U*)`` (complex
        Schur form of ``H``, a follower graph with a cycle).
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


def _triangular_form(topology: Topology):
    """``(T, U)``: ``H`` in topological order (lower triangular, ``U = None``; ``H`` itself
    when it is already lower triangular) or its complex Schur form (a cycle)."""
    if topology.is_lower_triangular:
        return topology.H_sparse.tocsr().astype(float), None
    order = topology.topological_order
    if order is not None:
        o = np.asarray(order)
        return topology.H_sparse.tocsr().astype(float)[o][:, o].tocsr(), None
    if topology.n > 2000:
        from ..errors import NotSupportedError

        raise NotSupportedError(
            f"certificates for a directed topology with N = {topology.n} > 2000 that is not "
            "lower triangular need a dense Schur form; not supported yet"
        )
    return topology.schur_form


def _positions(topology: Topology) -> np.ndarray:
    """``pos[k]``: the place of row ``k`` of ``H`` in its topological order (0-based)."""
    order = topology.topological_order
    if order is None:
        raise InfeasibleDesignError(
            "a diagonal graph weighting needs an acyclic follower graph; this one has a cycle",
            condition="graph weighting kind",
        )
    pos = np.empty(topology.n, dtype=np.int64)
    pos[np.asarray(order, dtype=np.int64)] = np.arange(topology.n)
    return pos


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

    ``J = I ⊗ A − H ⊗ BK`` is formed (sparse for an acyclic graph, with the vehicles in
    topological order: a permutation similarity), rotated by the Schur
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
        Hs = topology.H_sparse.tocsr()
        if weighting.kind == "diagonal" and not topology.is_lower_triangular:
            # relabel the vehicles in topological order (an exact permutation similarity of J;
            # it keeps the band of a relabelled PF narrow)
            o = np.argsort(_positions(topology))
            Hs = Hs[o][:, o]
        J = (sp.kron(sp.identity(n), model.A) - sp.kron(Hs, BK)).tocoo()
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
        return np.diag(eps ** (2.0 * (_positions(topology) + 1)))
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
