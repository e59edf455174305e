"""Independent re-checks of a :class:`ModalCertificate` on the full ``2N`` closed loop."""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg as sla

from ... import lmi
from ..._checks import check_int, check_real, check_type
from ...model import PlatoonModel
from ...topology import Topology
from ._inputs import _symmetric_modes
from .result import ModalCertificate

__all__ = ["recheck_failures", "recheck_modal", "worst_initial_state"]

#: Largest ``N`` for the dense ``4N×4N`` check (beyond it: block by block, exact).
_DENSE = 60


def _admissible_scale(H2, d, e, sigma, k=2):
    """Largest ``s ∈ [0, 1]`` with ``‖s e_i‖² ≤ σ‖q̂_i(d + s e)‖²`` for every vehicle (batched)."""
    lo = np.zeros(d.shape[0])
    hi = np.ones(d.shape[0])

    def ok(sc):
        ee = sc[:, None] * e
        q = (d + ee) @ H2.T
        n = e.shape[1] // k
        ne = (ee.reshape(-1, n, k) ** 2).sum(-1)
        nq = (q.reshape(-1, n, k) ** 2).sum(-1)
        return np.all(ne <= sigma * nq, axis=1)

    good = ok(hi)
    for _ in range(30):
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
       largest eigenvalue after equilibration (negative = holds), decay and growth. For
       ``N >`` :data:`_DENSE` (or without a full ``P``) the same inequality is checked block by
       block in the orthonormal eigenbasis of ``H``, where it is block diagonal (exact).
    2. The worst one-step ratio ``V⁺/V`` over admissible ``(δ, e)``, **searched in e**: for
       each sampled ``δ`` (random pairs plus the worst directions of each mode and of the
       binding pair of modes) the ``e`` maximising ``V⁺`` under the aggregated rule
       ``‖e‖² ≤ σ‖q̂‖²`` (the constraint of the certificate's S-procedure) is the exact
       maximiser of the Lagrangian at the multiplier minimising its dual (one constraint: the
       S-lemma is lossless), then scaled onto the admissible set. Every ratio reported is
       evaluated at an admissible pair, so it is a lower bound of the true worst ratio:
       above ``1 − α`` (or ``1 + γ``) it refutes the certificate.
       ``sampled_*_ratio_per_vehicle``: the same ``e`` scaled to satisfy the per-vehicle
       rule (21) as well.
    3. ``worst_*_ratio``: the exact supremum of ``V⁺/V`` over the aggregated rule for the
       certificate's ``P`` (``min_τ max_j`` of the per-mode generalised eigenvalue of the
       S-procedure matrix's Schur complement, a convex one-dimensional minimisation), an
       upper bound to compare with the sampled lower bound.

    Parameters
    ----------
    certificate : ModalCertificate
    topology : Topology
        Topology with a symmetric ``H`` (a directed one raises
        :class:`~platoon_design.errors.NotSupportedError`).
    model : PlatoonModel, optional
    samples : int
    rng : int or Generator, optional

    Returns
    -------
    dict
        ``kron_decay_max_eig``, ``kron_growth_max_eig`` (relative), ``sampled_decay_ratio``,
        ``sampled_growth_ratio`` (worst ``V⁺/V`` at admissible pairs),
        ``sampled_*_ratio_per_vehicle``, ``worst_decay_ratio``, ``worst_growth_ratio``,
        ``one_minus_alpha``, ``one_plus_gamma``, ``dense_check`` (1: the ``np.kron`` matrix,
        0: per block). :func:`recheck_failures` lists the checks that fail.

    Raises
    ------
    NotSupportedError
        ``H`` is not symmetric (directed topology).
    ValueError
        The certificate is for another number of followers.
    """
    check_type("certificate", certificate, ModalCertificate)
    lam_top = _symmetric_modes(topology, "recheck_modal")
    samples = check_int("samples", samples, low=1)
    model = PlatoonModel() if model is None else check_type("model", model, PlatoonModel)
    rng = np.random.default_rng(rng)
    n = topology.n
    k = model.n_states
    if np.asarray(certificate.K).size != k:
        raise ValueError(
            f"model: the certificate's gain has {np.asarray(certificate.K).size} entries, the "
            f"model {k} states (re-check it with the model it was certified for)"
        )
    if certificate.P_modes.shape != (n, k, k) or certificate.P.shape not in (
        (k * n, k * n),
        (0, 0),
    ):
        raise ValueError(
            f"certificate is for {certificate.P_modes.shape[0]} followers, not {n} (topology)"
        )
    dense = certificate.P.shape == (k * n, k * n) and n <= _DENSE
    H = np.asarray(topology.H, dtype=float) if dense else None
    P = certificate.P
    sigma = certificate.sigma
    Pm = certificate.P_modes
    out = {"one_minus_alpha": 1.0 - certificate.alpha, "dense_check": float(dense)}
    phases = [("decay", certificate.K, 1.0 - certificate.alpha, certificate.tau_decay)]
    if certificate.gamma is not None:
        out["one_plus_gamma"] = 1.0 + certificate.gamma
        phases.append(("growth", certificate.Kg, 1.0 + certificate.gamma, certificate.tau_growth))
    for name, Kx, rate, kap in phases:
        if dense:
            _, eig = _kron_check(model, H, P, Kx, rate, kap, sigma)
        else:
            eig = _mode_check(model, lam_top, Pm, Kx, rate, kap, sigma)
        out[f"kron_{name}_max_eig"] = eig
    UI = np.kron(np.linalg.eigh(H)[1], np.eye(k)) if dense else None
    for name, Kx, _rate, _kap in phases:
        Fd, Fe = _mode_maps(model, lam_top, Kx)
        worst, tau_w = _worst_ratio(Fd, Fe, Pm, lam_top, sigma)
        out[f"worst_{name}_ratio"] = worst
        d = _sample_directions(Fd, Fe, Pm, lam_top, sigma, tau_w, samples, rng)
        e = _search_e(Fd, Fe, Pm, lam_top, sigma, d)
        out[f"sampled_{name}_ratio"] = _ratio(d, e, Fd, Fe, Pm, lam_top, model, Kx, H, P, UI, sigma)
        e_pv = e
        if sigma > 0:
            if dense:
                H2 = np.kron(H, np.eye(k))
                sc = _admissible_scale(H2, _to_vehicle(d, UI), _to_vehicle(e, UI), sigma, k)
                e_pv = sc[:, None, None] * e
            else:
                e_pv = np.zeros_like(e)  # the per-vehicle rule needs H's eigenvectors
        out[f"sampled_{name}_ratio_per_vehicle"] = _ratio(
            d, e_pv, Fd, Fe, Pm, lam_top, model, Kx, H, P, UI, sigma
        )
    return out


def recheck_failures(recheck: dict, *, rtol: float = 1e-8) -> list[str]:
    """The checks of a :func:`recheck_modal` result that refute the certificate.

    A ``kron_*_max_eig`` that is not negative, or a sampled ratio (evaluated at admissible
    pairs, so a lower bound of the true worst one) above the certified ``1 − α`` or
    ``1 + γ`` by more than ``rtol`` (relative).

    Parameters
    ----------
    recheck : dict
        A :func:`recheck_modal` result.
    rtol : float

    Returns
    -------
    list of str
        The failing keys with their values (empty: every check holds).
    """
    bad = []
    for name, rate_key in (("decay", "one_minus_alpha"), ("growth", "one_plus_gamma")):
        if rate_key not in recheck:
            continue
        rate = recheck[rate_key]
        eig = recheck[f"kron_{name}_max_eig"]
        if not eig < 0:
            bad.append(f"kron_{name}_max_eig={eig:.3g} >= 0")
        for key in (f"sampled_{name}_ratio", f"sampled_{name}_ratio_per_vehicle"):
            v = recheck.get(key)
            if v is not None and not v <= rate * (1 + rtol):
                bad.append(f"{key}={v:.6g} > {rate_key}={rate:.6g}")
    return bad


def _to_vehicle(x, UI):
    """Modal samples ``(S, N, 2)`` to vehicle coordinates ``(S, 2N)``."""
    return x.reshape(x.shape[0], -1) @ UI.T


def _mode_maps(model, lam, Kx):
    """``A − λ_jBK`` and ``−λ_jBK`` per mode, ``(N, 2, 2)`` each."""
    BK = (model.B @ Kx)[None]
    lm = lam[:, None, None]
    return model.A[None] - lm * BK, -lm * BK


def _mode_check(model, lam, Pm, Kx, rate, kap, sigma) -> float:
    """The S-procedure inequality block by block (``H``'s eigenbasis), relative max eig."""
    Fd, Fe = _mode_maps(model, lam, Kx)
    s = math.sqrt(sigma)
    worst = -math.inf
    k = Pm.shape[1]
    I2, Z = np.eye(k), np.zeros((k, k))
    for j, lj in enumerate(lam):
        if s > 0:
            F = np.hstack([Fd[j], s * Fe[j]])
            Q = lj * np.hstack([I2, s * I2])
            E = np.hstack([Z, I2])
            M = (
                F.T @ Pm[j] @ F
                - rate * np.block([[Pm[j], Z], [Z, Z]])
                + kap * sigma * (Q.T @ Q - E.T @ E)
            )
        else:
            M = Fd[j].T @ Pm[j] @ Fd[j] - rate * Pm[j]
        worst = max(worst, lmi.rel_max_eig(0.5 * (M + M.T)))
    return worst


def _schur_rates(Fd, Fe, Pm, lam, sigma, tau) -> np.ndarray:
    """Per mode: ``sup V_j⁺/V_j`` of the Lagrangian with multiplier ``τ`` (``inf``: unbounded)."""
    n = lam.size
    out = np.empty(n)
    I2 = np.eye(Pm.shape[1])
    for j in range(n):
        P = Pm[j]
        a = sigma * lam[j] ** 2
        C11 = Fd[j].T @ P @ Fd[j] + tau * a * I2
        if sigma == 0:
            S = C11
        else:
            C12 = Fd[j].T @ P @ Fe[j] + tau * a * I2
            C22 = Fe[j].T @ P @ Fe[j] + tau * (a - 1.0) * I2
            if np.linalg.eigvalsh(C22)[-1] >= 0:
                out[j] = math.inf
                continue
            S = C11 - C12 @ np.linalg.solve(C22, C12.T)
        out[j] = float(sla.eigh(0.5 * (S + S.T), P, eigvals_only=True)[-1])
    return out


def _tau_floor(Fe, Pm, lam, sigma) -> float:
    """Smallest multiplier for which every ``e`` block of the Lagrangian is negative definite."""
    lo = 0.0
    for j, lj in enumerate(lam):
        g = float(np.linalg.eigvalsh(Fe[j].T @ Pm[j] @ Fe[j])[-1])
        c = 1.0 - sigma * lj**2
        if c <= 0:
            return math.inf
        lo = max(lo, g / c)
    return lo


def _golden(f, lo: float, hi: float, iters: int = 90) -> float:
    """Minimiser of a unimodal ``f`` on ``[lo, hi]`` (golden section)."""
    g = (math.sqrt(5) - 1) / 2
    x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
    f1, f2 = f(x1), f(x2)
    for _ in range(iters):
        if f1 <= f2:
            hi, x2, f2 = x2, x1, f1
            x1 = hi - g * (hi - lo)
            f1 = f(x1)
        else:
            lo, x1, f1 = x1, x2, f2
            x2 = lo + g * (hi - lo)
            f2 = f(x2)
    return 0.5 * (lo + hi)


def _worst_ratio(Fd, Fe, Pm, lam, sigma) -> tuple[float, float]:
    """Exact ``sup V⁺/V`` under the aggregated rule and its multiplier (``min_τ max_j``)."""
    if sigma == 0:
        return float(_schur_rates(Fd, Fe, Pm, lam, 0.0, 0.0).max()), 0.0
    t0 = _tau_floor(Fe, Pm, lam, sigma)
    if not math.isfinite(t0):
        return math.inf, math.nan
    scale = max(t0, 1.0)

    def f(u):  # τ = t0 + e^u: a monotone change of variable keeps max_j r_j(τ) unimodal
        return float(_schur_rates(Fd, Fe, Pm, lam, sigma, t0 + math.exp(u)).max())

    u = _golden(f, math.log(scale) - 30.0, math.log(scale) + 30.0)
    return f(u), t0 + math.exp(u)


def _top_direction(Fd, Fe, Pm, lam, sigma, tau, j) -> np.ndarray:
    """Top generalised eigenvector of mode ``j``'s Schur complement at ``τ`` (``V_j = 1``)."""
    P = Pm[j]
    a = sigma * lam[j] ** 2
    I2 = np.eye(P.shape[0])
    S = Fd[j].T @ P @ Fd[j] + tau * a * I2
    if sigma > 0:
        C12 = Fd[j].T @ P @ Fe[j] + tau * a * I2
        C22 = Fe[j].T @ P @ Fe[j] + tau * (a - 1.0) * I2
        S = S - C12 @ np.linalg.solve(C22, C12.T)
    _w, V = sla.eigh(0.5 * (S + S.T), P)
    v = V[:, -1]
    return v / math.sqrt(float(v @ P @ v))


def _sample_directions(Fd, Fe, Pm, lam, sigma, tau_w, samples, rng) -> np.ndarray:
    """``δ`` in modal coordinates ``(S, N, 2)``: random, each mode's worst, the binding pair's."""
    n, nx = lam.size, Pm.shape[1]
    d = [rng.standard_normal((samples, n, nx))]
    if not math.isfinite(tau_w):
        return d[0]
    rates = _schur_rates(Fd, Fe, Pm, lam, sigma, tau_w)
    top = [_top_direction(Fd, Fe, Pm, lam, sigma, tau_w, j) for j in range(n)]
    single = np.zeros((n, n, nx))
    for j in range(n):
        single[j, j] = top[j]
    d.append(single)
    if n > 1:
        j, k = np.argsort(rates)[-2:][::-1]
        th = np.linspace(0.0, 0.5 * math.pi, 65)
        mix = np.zeros((th.size, n, nx))
        mix[:, j] = np.cos(th)[:, None] * top[j]
        mix[:, k] = np.sin(th)[:, None] * top[k]
        d.append(mix)
    return np.concatenate(d, axis=0)


class _Lagrangian:
    """``sup_e V⁺ + τ(σ‖q̂‖² − ‖e‖²)`` per sample and its maximiser (modal coordinates).

    For fixed ``δ`` every block is a ``2×2`` concave quadratic in ``e_j`` (for ``τ`` above
    :func:`_tau_floor`), maximised in closed form; the sample-dependent parts are computed once.
    """

    def __init__(self, Fd, Fe, Pm, lam, sigma, d):
        self.a = sigma * lam**2  # (N,)
        FeT = np.swapaxes(Fe, 1, 2)
        self.G0 = FeT @ Pm @ Fe  # (N, 2, 2)
        self.hd = np.einsum("nab,snb->sna", FeT @ Pm @ Fd, d)  # (S, N, 2)
        self.c0 = np.einsum("snb,nab,sna->s", d, np.swapaxes(Fd, 1, 2) @ Pm @ Fd, d)
        self.dd = np.einsum("n,sna,sna->s", self.a, d, d)
        self.d = d
        if self.G0.shape[1] != 2:  # n×n blocks: (G0_j + gI)⁻¹ through G0_j = V diag(μ) Vᵀ
            self.mu, self.V = np.linalg.eigh(0.5 * (self.G0 + np.swapaxes(self.G0, 1, 2)))

    def __call__(self, tau):
        t = tau[:, None]
        g = t * (self.a[None] - 1.0)  # (S, N)
        if self.G0.shape[1] != 2:  # n×n blocks, in each G0_j's eigenbasis (exact)
            h = self.hd + (t * self.a[None])[..., None] * self.d
            hv = (h[:, :, None, :] @ self.V)[:, :, 0, :] / (self.mu[None] + g[..., None])
            e = -(self.V @ hv[..., None])[..., 0]
            return self.c0 + tau * self.dd + (h * e).sum((1, 2)), e
        g00 = self.G0[None, :, 0, 0] + g
        g11 = self.G0[None, :, 1, 1] + g
        g01 = np.broadcast_to(self.G0[None, :, 0, 1], g00.shape)
        h = self.hd + (t * self.a[None])[..., None] * self.d
        det = g00 * g11 - g01 * g01
        e0 = -(g11 * h[..., 0] - g01 * h[..., 1]) / det
        e1 = -(-g01 * h[..., 0] + g00 * h[..., 1]) / det
        e = np.stack([e0, e1], axis=-1)
        val = self.c0 + tau * self.dd + (h * e).sum((1, 2))
        return val, e


def _search_e(Fd, Fe, Pm, lam, sigma, d) -> np.ndarray:
    """For each ``δ`` the admissible ``e`` (aggregated rule) maximising ``V⁺`` (S-lemma dual)."""
    if sigma == 0:
        return np.zeros_like(d)
    t0 = _tau_floor(Fe, Pm, lam, sigma)
    S = d.shape[0]
    if not math.isfinite(t0):
        return np.zeros_like(d)
    scale = max(t0, 1.0)
    lo = np.full(S, math.log(scale) - 30.0)
    hi = np.full(S, math.log(scale) + 30.0)
    g = (math.sqrt(5) - 1) / 2

    lag = _Lagrangian(Fd, Fe, Pm, lam, sigma, d)

    def f(u):
        return lag(t0 + np.exp(u))[0]

    x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
    f1, f2 = f(x1), f(x2)
    for _ in range(64):
        left = f1 <= f2
        hi = np.where(left, x2, hi)
        lo = np.where(left, lo, x1)
        nx1 = np.where(left, hi - g * (hi - lo), x2)
        nx2 = np.where(left, x1, lo + g * (hi - lo))
        nf = f(np.where(left, nx1, nx2))
        f1, f2 = np.where(left, nf, f2), np.where(left, f1, nf)
        x1, x2 = nx1, nx2
    _, e = lag(t0 + np.exp(0.5 * (lo + hi)))
    return _onto_admissible(d, e, lam, sigma, Fd, Fe, Pm)


def _onto_admissible(d, e, lam, sigma, Fd, Fe, Pm):
    """``s·e`` with ``s`` the end of the admissible interval of ``e``'s line giving larger ``V⁺``."""
    w = sigma * lam[None, :, None] ** 2
    # g(s) = Σ σλ²‖d + s e‖² − s²‖e‖² = qa s² + qb s + qc, qc ≥ 0
    qa = (w * e * e).sum((1, 2)) - (e * e).sum((1, 2))
    qb = 2.0 * (w * d * e).sum((1, 2))
    qc = (w * d * d).sum((1, 2))
    disc = np.sqrt(np.maximum(qb * qb - 4.0 * qa * qc, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        r1 = np.where(qa < 0, (-qb - disc) / (2.0 * qa), 1.0)
        r2 = np.where(qa < 0, (-qb + disc) / (2.0 * qa), -1.0)
    ends = np.stack([np.maximum(r1, r2), np.minimum(r1, r2)])  # s₊ ≥ 0 ≥ s₋
    ends *= 1.0 - 1e-12
    best_e, best_v = np.zeros_like(e), np.full(d.shape[0], -math.inf)
    x = np.einsum("nab,snb->sna", Fd, d)
    for s in ends:
        es = s[:, None, None] * e
        y = x + np.einsum("nab,snb->sna", Fe, es)
        v = np.einsum("sna,nab,snb->s", y, Pm, y)
        take = v > best_v
        best_v = np.where(take, v, best_v)
        best_e = np.where(take[:, None, None], es, best_e)
    return best_e


def _ratio(d, e, Fd, Fe, Pm, lam, model, Kx, H, P, UI, sigma) -> float:
    """Worst ``V⁺/V`` over the pairs that satisfy the aggregated rule (dense ``P`` if given)."""
    if H is not None:
        dv, ev = _to_vehicle(d, UI), _to_vehicle(e, UI)
        n = H.shape[0]
        BK = np.kron(H, model.B @ Kx)
        x1 = dv @ (np.kron(np.eye(n), model.A) - BK).T - ev @ BK.T
        V0 = np.einsum("ba,ac,bc->b", dv, P, dv)
        V1 = np.einsum("ba,ac,bc->b", x1, P, x1)
        q = (dv + ev) @ np.kron(H, np.eye(P.shape[0] // n)).T
        ok = sigma * (q * q).sum(1) - (ev * ev).sum(1) >= -1e-12 * (q * q).sum(1)
    else:
        x1 = np.einsum("nab,snb->sna", Fd, d) + np.einsum("nab,snb->sna", Fe, e)
        V0 = np.einsum("sna,nab,snb->s", d, Pm, d)
        V1 = np.einsum("sna,nab,snb->s", x1, Pm, x1)
        w = lam[None, :, None] ** 2
        nq = (w * (d + e) ** 2).sum((1, 2))
        ok = sigma * nq - (e * e).sum((1, 2)) >= -1e-12 * nq
    if sigma == 0:
        ok = np.ones(d.shape[0], dtype=bool)
    return float((V1[ok] / V0[ok]).max()) if ok.any() else math.nan


def _kron_check(model, H, P, Kx, rate, kap, sigma):
    """The ``4N×4N`` S-procedure matrix with ``np.kron``: ``((F_δ, F_e), relative max eig)``."""
    A, B = model.A, model.B
    n, k = H.shape[0], A.shape[0]
    s = math.sqrt(sigma)
    I2n = np.eye(k * n)
    BK = np.kron(H, B @ Kx)
    Fd = np.kron(np.eye(n), A) - BK
    Fe = -BK
    if s > 0:
        # scaled e = √σ ẽ: multiplier of (‖q̃‖² − ‖ẽ‖²) is κσ
        F = np.hstack([Fd, s * Fe])
        Q = -np.kron(H, np.eye(k)) @ np.hstack([I2n, s * I2n])
        E = np.hstack([np.zeros((k * n, k * n)), I2n])
        M = (
            F.T @ P @ F
            - rate * np.block([[P, 0 * P], [0 * P, 0 * P]])
            + kap * sigma * (Q.T @ Q - E.T @ E)
        )
    else:
        M = Fd.T @ P @ Fd - rate * P
    return (Fd, Fe), lmi.rel_max_eig(0.5 * (M + M.T))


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
    ndarray, shape (N+1, n)
        ``n`` states per vehicle (the further states of a lag model start at their error).
    """
    check_type("certificate", certificate, ModalCertificate)
    _symmetric_modes(topology, "worst_initial_state")
    model = PlatoonModel() if model is None else check_type("model", model, PlatoonModel)
    scale = check_real("scale", scale, low=0.0, low_open=True)
    n = topology.n
    lam, U = np.linalg.eigh(np.asarray(topology.H, dtype=float))
    best, arg = -math.inf, None
    for j, (w, v) in enumerate(_mode_worst(model, lam, certificate.K, certificate.P_modes)):
        if w > best:
            best, arg = w, (j, v)
    j, v = arg
    k = v.size  # states per vehicle
    dm = np.zeros(k * n)
    dm[k * j : k * j + k] = v
    delta = (np.kron(U, np.eye(k)) @ dm).reshape(n, k)
    delta *= scale / np.abs(delta).max()
    x = np.zeros((n + 1, k))
    x[0, :2] = [0.0, leader_velocity]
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
