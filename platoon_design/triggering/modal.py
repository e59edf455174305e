r"""Mode-dependent trigger certificates: one quadratic form per eigen-mode of ``H``.

Conventions
-----------
As in :mod:`platoon_design.triggering.certificates`: ``δ, e ∈ R^{2N}`` (vehicle-major),
``ζ = [δ; e]``, one step of the closed loop (12) is ``δ⁺ = (I⊗A − H⊗BK)δ − (H⊗BK)e`` and
the measurement of (4) is ``q̂ = −(H⊗I₂)(δ + e)``. The static rule (21) keeps every step in
``‖e_i‖² ≤ σ‖q̂_i‖²`` (``i = 1..N``); ``σ = 0`` (broadcast every step) is the limit case.
On an attacked step every follower uses ``K_g`` (this module needs **every** follower
attacked, or none). Rates are per step.

The certificate
---------------
Let ``H = UΛUᵀ`` (``U`` orthogonal, ``H`` symmetric: undirected topology) and
``δ̃ = (Uᵀ⊗I₂)δ``, ``ẽ = (Uᵀ⊗I₂)e``. Both steps are block diagonal in the modes:
``δ̃_j⁺ = (A − λ_jBK)δ̃_j − λ_jBK ẽ_j`` and ``‖q̂‖² = Σ_j λ_j²‖δ̃_j + ẽ_j‖²``,
``‖e‖² = Σ_j‖ẽ_j‖²``. Take

``V(δ) = Σ_j δ̃_jᵀ P_j δ̃_j = δᵀ (U⊗I₂) blkdiag(P_j) (U⊗I₂)ᵀ δ``,

one ``2×2`` block ``P_j ≻ 0`` per mode: a valid quadratic Lyapunov function on ``R^{2N}``
(the structured form ``δᵀ(I⊗P)δ`` of :mod:`.certificates` is the special case
``P_j = P``). The per-vehicle rule implies the aggregated one,
``Σ_i(σ‖q̂_i‖² − ‖e_i‖²) = σ‖q̂‖² − ‖e‖² ≥ 0``. The S-procedure for ``V⁺ ≤ (1 − α)V`` with
that single constraint and one multiplier ``τ ≥ 0`` reads
``Σ_j ζ̃_jᵀ M_j ζ̃_j ≤ 0`` for all ``ζ̃`` with

``M_j = F_jᵀP_jF_j − (1 − α)diag(P_j, 0) + τ(σλ_j²[I, I]ᵀ[I, I] − diag(0, I))``,
``F_j = [A − λ_jBK, −λ_jBK]``,

i.e. ``M_j ⪯ 0`` for every ``j``. For ``σ > 0`` the ``e`` block forces ``τ > 0``, and
``(P_1, …, P_N, τ) → c(P_1, …, P_N, τ)`` preserves feasibility, so **τ = 1 without loss**:
the blocks share no variable and the certificate **decouples into N independent 4×4 LMIs**,
one per eigenvalue. Each depends on ``λ_j`` only (and on ``K``, ``σ``, ``α``), so the largest
certified ``σ`` is ``min_j σ*(λ_j)`` of a scalar function of ``λ``.

**Closed form of σ\*(λ)** (used for fast search, never as the certificate). By the KYP
lemma (the S-procedure with one constraint is lossless), block ``j`` is feasible with
``α ≥ 0`` iff ``ρ(A_λ) < c = √(1 − α)`` and ``σ‖G_λ(c·)‖²_∞ < 1`` on the unit circle, with the
transfer matrix ``G_λ(z) = λ(I − λ(zI − A_λ)⁻¹BK)`` from ``e`` to ``q̂``
(``A_λ = A − λBK``). :func:`mode_sigma_limit` evaluates ``σ*(λ) = 1/‖G_λ‖²_∞`` on a dense
frequency grid refined around the peak. Feasibility in ``λ`` is **not monotone** in
general (tests check it on a grid of ``λ``), so every eigenvalue is evaluated: no bound over
an eigenvalue interval is taken from its ends.

**Growth on attacked steps** (every follower attacked with ``K_g``): the same ``P_j`` and a
second multiplier ``τ_g`` with ``F_{g,j} = [A − λ_jBK_g, −λ_jBK_g]`` and ``1 + γ``. Once the
decay multiplier is normalised, ``τ_g`` is **shared by all modes**: the joint decay-growth
certificate is one SDP with ``2N`` blocks of ``4×4`` coupled by that one scalar (for fixed
``τ_g`` it decouples again). The budget is
``r < ln(1/(1−α)) / (ln(1/(1−α)) + ln(1+γ))`` (:func:`~.certificates.budget_bound`).
**Partial attacks** (a strict subset of followers) couple the modes: this module raises and
the per-vehicle certificates of :mod:`.certificates` (or a full ``2N×2N`` ``P``) apply.

**Episode (dwell-time and average-class) certificates** with ``σ > 0`` on the same kind of
``V`` are those of :func:`~platoon_design.tolerance.attack_tolerance` with
``method="modal"``: one ``2×2`` block per mode and per automaton node, the per-vehicle rules
aggregated, one multiplier per edge shared by the modes (homogeneity fixes only one of them,
so there the modes stay coupled). They need every follower attacked, like this module.

**Dynamic rule** (:func:`dynamic_certificate`): with ``V = ϑσ·δᵀPδ + Σ_iμ_i`` and ``P`` of
the static certificate at the same ``σ``, the decay is ``min(α, ρ)`` and the growth
``max(γ_P(t), ϑ(t − 1)/θ − ρ)`` over multiplier ratios ``t ≥ 1`` (class docstring of
:class:`ModalDynamicCertificate`).

**Lifted (m-step) S-procedure** (:func:`lifted_sigma_limit`): ``V(δ(t+m)) ≤ (1−α)^m V(δ(t))``
over ``[δ; ẽ(t); …; ẽ(t+m−1)]`` with one aggregated multiplier per step (shared by the
modes; their sum normalised to 1). It contains the one-step certificate (``m = 1``) and is
measured against it.

Numerics and re-checks
----------------------
``e = √σ ẽ`` (conditioning) and each block is written in the coordinates of the Lyapunov
solution of its own nominal map (congruences: exact). Each LMI is "maximise the margin
``t``" (always feasible); certified iff ``t > 0``. Every reported rate is **recomputed from
the returned** ``(P_j, τ)`` by an exact numpy formula (Schur complement on the ``ẽ`` block,
generalised eigenvalue against ``P_j``), and :func:`recheck_modal` rebuilds the full
``4N×4N`` inequality with ``np.kron`` in vehicle coordinates, samples admissible
``(δ, e)`` (per-vehicle rule) adversarially, and checks ``V`` along simulated trajectories.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np
import scipy.linalg as sla

from .. import lmi
from .._checks import check_choice, check_int, check_real, check_type
from ..attacks import GainAttack
from ..errors import InfeasibleDesignError, SolverError, SolverInaccurateWarning
from ..model import PlatoonModel
from ..synthesis import GainDesign
from ..topology import Topology
from .certificates import budget_bound

__all__ = [
    "ModalCertificate",
    "ModalDynamicCertificate",
    "certify_modal",
    "dynamic_certificate",
    "largest_sigma_modal",
    "lifted_sigma_limit",
    "modal_sigma",
    "mode_decay_limit",
    "mode_sigma_limit",
    "recheck_modal",
    "worst_initial_state",
]

#: Frequencies of the dense grid of the H∞ evaluation (refined around the peak).
_GRID = 1024
#: Decision threshold on the LMI margin.
_T_FEAS = 1e-9
#: Relative back-off of a rate below its frequency-domain limit before it is certified.
_BACKOFF = 1e-4


# ---------------------------------------------------------------------------- inputs
def _gain(K) -> np.ndarray:
    if isinstance(K, GainDesign):
        return np.asarray(K.K, dtype=float).reshape(1, 2)
    K = np.asarray(K, dtype=float)
    if K.size != 2 or not np.all(np.isfinite(K)):
        raise ValueError(f"K must be a finite gain [k_p, k_v] (2 numbers), got shape {K.shape}")
    return K.reshape(1, 2)


def _model(model, K) -> PlatoonModel:
    if isinstance(K, GainDesign) and model is None:
        return K.model
    if model is None:
        return PlatoonModel()
    return check_type("model", model, PlatoonModel)


def _lams(lambdas) -> np.ndarray:
    lam = np.atleast_1d(np.asarray(lambdas, dtype=float))
    if lam.ndim != 1 or lam.size == 0 or not np.all(np.isfinite(lam)) or np.any(lam <= 0):
        raise ValueError("lambdas must be a non-empty 1-D array of positive eigenvalues of H")
    return lam


# ---------------------------------------------------------------------------- closed form
def _smax(model, K, lam, z) -> np.ndarray:
    """Largest singular value of ``G_λ(z)`` for arrays ``lam`` (n, 1) and ``z`` (n, w)."""
    A, B = model.A, model.B
    BK = B @ K  # 2×2, first row zero
    # (zI − A_λ)⁻¹ with A_λ = A − λBK, closed-form 2×2 inverse
    a = z - (A[0, 0] - lam * BK[0, 0])
    b = -(A[0, 1] - lam * BK[0, 1])
    c = -(A[1, 0] - lam * BK[1, 0])
    d = z - (A[1, 1] - lam * BK[1, 1])
    det = a * d - b * c
    # X = (zI − A_λ)⁻¹ λBK; G = λ(I − X)
    i00, i01, i10, i11 = d / det, -b / det, -c / det, a / det
    x00 = lam * (i00 * BK[0, 0] + i01 * BK[1, 0])
    x01 = lam * (i00 * BK[0, 1] + i01 * BK[1, 1])
    x10 = lam * (i10 * BK[0, 0] + i11 * BK[1, 0])
    x11 = lam * (i10 * BK[0, 1] + i11 * BK[1, 1])
    g00, g01, g10, g11 = lam * (1 - x00), -lam * x01, -lam * x10, lam * (1 - x11)
    fro = np.abs(g00) ** 2 + np.abs(g01) ** 2 + np.abs(g10) ** 2 + np.abs(g11) ** 2
    dg = np.abs(g00 * g11 - g01 * g10) ** 2
    return np.sqrt(0.5 * (fro + np.sqrt(np.maximum(fro * fro - 4.0 * dg, 0.0))))


def _rho(model, K, lam) -> np.ndarray:
    """Spectral radius of ``A − λBK`` (vectorised, closed form for 2×2)."""
    A, B = model.A, model.B
    M = A[None] - lam[:, None, None] * (B @ K)[None]
    tr = M[:, 0, 0] + M[:, 1, 1]
    det = M[:, 0, 0] * M[:, 1, 1] - M[:, 0, 1] * M[:, 1, 0]
    disc = tr * tr - 4 * det
    sq = np.sqrt(np.abs(disc))
    return np.where(disc >= 0, (np.abs(tr) + sq) / 2, np.sqrt(np.abs(det)))


def _hinf(model, K, lam, c) -> np.ndarray:
    """``sup_ω s_max(G_λ(c e^{iω}))`` per ``λ`` (grid of :data:`_GRID` points + refinement)."""
    lam = lam[:, None]
    c = np.broadcast_to(np.asarray(c, dtype=float), (lam.shape[0],))[:, None]
    w = np.linspace(0.0, math.pi, _GRID)[None, :]
    s = _smax(model, K, lam, c * np.exp(1j * w))
    k = np.argmax(s, axis=1)
    best = s[np.arange(s.shape[0]), k]
    # golden-section refinement in the bracket around the grid maximum (vectorised)
    h = math.pi / (_GRID - 1)
    lo = np.clip(w[0, k] - h, 0.0, math.pi)
    hi = np.clip(w[0, k] + h, 0.0, math.pi)
    g = (math.sqrt(5) - 1) / 2
    for _ in range(24):
        x1 = hi - g * (hi - lo)
        x2 = lo + g * (hi - lo)
        f1 = _smax(model, K, lam, c * np.exp(1j * x1[:, None]))[:, 0]
        f2 = _smax(model, K, lam, c * np.exp(1j * x2[:, None]))[:, 0]
        left = f1 > f2
        hi = np.where(left, x2, hi)
        lo = np.where(left, lo, x1)
        best = np.maximum(best, np.maximum(f1, f2))
    return best


def mode_sigma_limit(K, lambdas, *, model: PlatoonModel | None = None, alpha: float = 0.0):
    r"""``σ*(λ)``: the largest ``σ`` for which the mode-``λ`` block certifies decay ``α``.

    ``σ*(λ) = 1/‖G_λ(c·)‖²_∞`` with ``c = √(1 − α)`` (KYP lemma; module docstring), ``0``
    where ``ρ(A − λBK) ≥ c``. A search value: the frequency grid gives a lower estimate of
    the H∞ norm, so ``σ*`` may be optimistic by rounding; certificates are always decided by
    the LMI (:func:`certify_modal`).

    Parameters
    ----------
    K : array_like (1, 2) or GainDesign
        The gain ``[k_p, k_v]``.
    lambdas : array_like
        Eigenvalues ``λ > 0`` of ``H``.
    model : PlatoonModel, optional
        Default: the model of a ``GainDesign``, else ``T = 0.2``.
    alpha : float, default 0
        Required decay per step, ``0 ≤ α < 1``.

    Returns
    -------
    ndarray
        ``σ*(λ)`` per eigenvalue.

    Examples
    --------
    >>> from platoon_design import Topology, design_gains
    >>> gd = design_gains(Topology.bidirectional(6), xi=0.98 ** 0.5)
    >>> s = mode_sigma_limit(gd, gd.topology.eigenvalues)
    >>> bool(1.6e-4 < s.min() < 1.8e-4), int(s.argmin())   # the largest eigenvalue binds
    (True, 5)
    """
    model = _model(model, K)
    K = _gain(K)
    lam = _lams(lambdas)
    alpha = check_real("alpha", alpha, low=0.0, high=1.0, high_open=True)
    c = math.sqrt(1.0 - alpha)
    stable = _rho(model, K, lam) < c
    out = np.zeros(lam.shape)
    if stable.any():
        out[stable] = 1.0 / _hinf(model, K, lam[stable], c) ** 2
    return out


def mode_decay_limit(K, lambdas, *, sigma: float, model: PlatoonModel | None = None):
    """Largest decay ``α`` per mode at threshold ``σ`` (frequency-domain bisection).

    ``α*(λ) = 1 − c²`` for the smallest ``c`` with ``ρ(A_λ) < c`` and ``σ‖G_λ(c·)‖²_∞ < 1``;
    ``−inf`` where no ``α ≥ 0`` is possible. A search value (see :func:`mode_sigma_limit`).

    Parameters
    ----------
    K : array_like (1, 2) or GainDesign
    lambdas : array_like
    sigma : float
        ``σ ≥ 0``.
    model : PlatoonModel, optional

    Returns
    -------
    ndarray

    Examples
    --------
    >>> from platoon_design import Topology, design_gains
    >>> gd = design_gains(Topology.bidirectional(6), xi=0.98 ** 0.5)
    >>> round(float(mode_decay_limit(gd, gd.topology.eigenvalues, sigma=1e-5).min()), 4)
    0.0152
    """
    model = _model(model, K)
    K = _gain(K)
    lam = _lams(lambdas)
    sigma = check_real("sigma", sigma, low=0.0)
    rho = _rho(model, K, lam)
    out = np.full(lam.shape, -math.inf)
    ok = rho < 1.0
    if sigma == 0:
        out[ok] = 1.0 - rho[ok] ** 2
        return out
    ok &= sigma * _hinf(model, K, lam, np.ones_like(lam)) ** 2 < 1.0
    if not ok.any():
        return out
    lo = rho[ok] * (1 + 1e-12)  # c just above ρ: infeasible (G blows up at the pole)
    hi = np.ones(ok.sum())  # feasible
    lk = lam[ok]
    for _ in range(34):
        mid = 0.5 * (lo + hi)
        feas = sigma * _hinf(model, K, lk, mid) ** 2 < 1.0
        hi = np.where(feas, mid, hi)
        lo = np.where(feas, lo, mid)
    out[ok] = 1.0 - hi * hi
    return out


def modal_sigma(K, topology: Topology, *, model: PlatoonModel | None = None, alpha: float = 0.0):
    """``min_j σ*(λ_j)`` over every eigenvalue of ``H`` and the binding eigenvalue.

    Parameters
    ----------
    K : array_like (1, 2) or GainDesign
    topology : Topology
    model : PlatoonModel, optional
    alpha : float, default 0

    Returns
    -------
    sigma, lam : float
    """
    check_type("topology", topology, Topology)
    lam = np.asarray(topology.eigenvalues, dtype=float)
    s = mode_sigma_limit(K, lam, model=model, alpha=alpha)
    j = int(np.argmin(s))
    return float(s[j]), float(lam[j])


# ---------------------------------------------------------------------------- blocks
class _Blocks:
    """Per-mode numeric data in block coordinates (one block per eigenvalue)."""

    def __init__(self, model, K, Kg, lam):
        self.model, self.K, self.Kg, self.lam = model, K, Kg, lam
        A, B = model.A, model.B
        n = lam.size
        self.L = np.empty((n, 2, 2))
        self.Li = np.empty((n, 2, 2))
        for j, lj in enumerate(lam):
            Al = A - lj * B @ K
            if _rho(model, K, np.array([lj]))[0] < 1:
                P0 = sla.solve_discrete_lyapunov(Al.T, np.eye(2))
            else:
                P0 = np.eye(2)
            P0 = 0.5 * (P0 + P0.T)
            P0 /= np.linalg.eigvalsh(P0)[-1]
            L = np.linalg.cholesky(P0).T  # P0 = LᵀL
            self.L[j], self.Li[j] = L, np.linalg.inv(L)
        self._problems: dict = {}
        self.maps = {"nom": self._maps(K)}
        if Kg is not None:
            self.maps["att"] = self._maps(Kg)

    def problem(self, sigma: float, joint: bool) -> _Problem:
        """The compiled problem for ``σ > 0`` or ``σ = 0`` (cached: compiled once)."""
        key = (sigma > 0, bool(joint))
        if key not in self._problems:
            self._problems[key] = _Problem(self, *key)
        return self._problems[key]

    def _maps(self, Kx):
        A, B = self.model.A, self.model.B
        lam = self.lam[:, None, None]
        BK = (B @ Kx)[None]
        Fd = self.L @ (A[None] - lam * BK) @ self.Li
        Fe = self.L @ (-lam * BK)
        Q = -lam * self.Li  # q̂ part of δ' (δ = Li δ')
        return Fd, Fe, Q

    def numeric(self, ph, Pt, tau, s, rate):
        """``M_j`` (n, 4, 4) for block-coordinate ``P̃_j`` (n, 2, 2), scaled multiplier ``τ``."""
        Fd, Fe, Q = self.maps[ph]
        lam = self.lam[:, None, None]
        I2 = np.eye(2)[None]
        FdT = np.swapaxes(Fd, 1, 2)
        QT = np.swapaxes(Q, 1, 2)
        a11 = FdT @ Pt @ Fd - rate * Pt + tau * (QT @ Q)
        a12 = s * (FdT @ Pt @ Fe) + tau * s * (QT @ (-lam * I2))
        a22 = s * s * (np.swapaxes(Fe, 1, 2) @ Pt @ Fe) + tau * (s * s * lam**2 * I2 - I2)
        if s == 0:
            a22 = -np.broadcast_to(I2, a11.shape).copy()
            a12 = np.zeros_like(a11)
        top = np.concatenate([a11, a12], 2)
        bot = np.concatenate([np.swapaxes(a12, 1, 2), a22], 2)
        M = np.concatenate([top, bot], 1)
        return 0.5 * (M + np.swapaxes(M, 1, 2))

    def exact_rate(self, ph, Pt, tau, s) -> float:
        """Best ``1 − α`` (``nom``) or ``1 + γ`` (``att``) certified by ``(P̃, τ)`` (max over modes)."""
        C = self.numeric(ph, Pt, tau, s, 0.0)
        worst = -math.inf
        for j in range(C.shape[0]):
            Cb = C[j]
            if s == 0:
                S = Cb[:2, :2]
            else:
                Cee = Cb[2:, 2:]
                if np.linalg.eigvalsh(Cee)[-1] >= 0:
                    return math.inf
                S = Cb[:2, :2] - Cb[:2, 2:] @ np.linalg.solve(Cee, Cb[2:, :2])
            S = 0.5 * (S + S.T)
            worst = max(worst, float(sla.eigh(S, Pt[j], eigvals_only=True)[-1]))
        return worst


class _Problem:
    """Compiled DPP problem: decay (and growth) blocks of every mode, rates as parameters."""

    def __init__(self, blocks: _Blocks, positive: bool, joint: bool):
        self.blocks, self.positive, self.joint = blocks, positive, joint
        n = blocks.lam.size
        self.sp = cp.Parameter(nonneg=True, name="sqrt_sigma")
        self.s2p = cp.Parameter(nonneg=True, name="sigma")
        sp, s2p = self.sp, self.s2p
        self.P = [cp.Variable((2, 2), symmetric=True, name=f"P{j}") for j in range(n)]
        self.t = cp.Variable(name="t")
        self.oma = cp.Parameter(name="one_minus_alpha")
        self.opg = cp.Parameter(name="one_plus_gamma")
        self.tau_g = cp.Variable(nonneg=True, name="tau_g") if (joint and positive) else None
        cons = [self.t <= 1]
        phases = [("nom", 1.0, self.oma)]
        if joint:
            phases.append(("att", self.tau_g, self.opg))
        lam = blocks.lam
        I2 = np.eye(2)
        for j in range(n):
            Pj = self.P[j]
            cons.append(Pj >> (self.t if positive else 1.0) * I2)
            for ph, tau, rate in phases:
                Fd, Fe, Q = (m[j] for m in blocks.maps[ph])
                a11 = Fd.T @ Pj @ Fd - rate * Pj
                if positive:
                    # e = √σ ẽ; multiplier of λ²‖δ + √σẽ‖² − ‖ẽ‖² (τ = 1 on safe steps)
                    a11 = a11 + tau * (Q.T @ Q)
                    a12 = sp * (Fd.T @ Pj @ Fe) + tau * (sp * (Q.T @ (-lam[j] * I2)))
                    a22 = s2p * (Fe.T @ Pj @ Fe) + tau * (s2p * (lam[j] ** 2 * I2)) - tau * I2
                    M = cp.bmat([[a11, a12], [a12.T, a22]])
                    cons.append(0.5 * (M + M.T) << -self.t * np.eye(4))
                else:
                    cons.append(0.5 * (a11 + a11.T) << -self.t * I2)
        self.prob = cp.Problem(cp.Maximize(self.t), cons)
        self.solves = 0
        self.seconds = 0.0
        self.inaccurate = 0
        self.failures = 0
        self.status = ""

    def solve(self, sigma: float, alpha: float, gamma: float | None, solver: str):
        self.sp.value = math.sqrt(sigma)
        self.s2p.value = sigma
        self.oma.value = 1.0 - alpha
        self.opg.value = 1.0 + (0.0 if gamma is None else gamma)
        self.solves += 1
        with warnings.catch_warnings(record=True) as rec:
            warnings.simplefilter("always", SolverInaccurateWarning)
            try:
                ok, status, dt = lmi.solve(self.prob, solver, what="the modal trigger LMI")
            except SolverError:
                self.failures += 1
                return None
        self.seconds += dt
        self.status = status
        if rec:
            self.inaccurate += 1
        if not ok or self.t.value is None or self.t.value <= _T_FEAS:
            return None
        Pt = np.stack([0.5 * (P.value + P.value.T) for P in self.P])
        if np.linalg.eigvalsh(Pt)[:, 0].min() <= 0:
            return None
        tg = 0.0 if self.joint else None
        if self.tau_g is not None:
            tg = 0.0 if self.tau_g.value is None else max(0.0, float(self.tau_g.value))
        return {"Pt": Pt, "tau_g": tg, "t": float(self.t.value), "inaccurate": bool(rec)}


# ---------------------------------------------------------------------------- result
def _arr(a):
    return None if a is None else np.asarray(a, dtype=float).tolist()


@dataclass(frozen=True, eq=False)
class ModalCertificate:
    """A re-checked mode-dependent one-step certificate (module docstring).

    Attributes
    ----------
    sigma : float
        Static trigger threshold.
    alpha : float
        Certified decay per safe step of ``V = δᵀPδ``.
    gamma : float or None
        Certified growth per attacked step (every follower attacked), same ``V``.
    budget : float or None
        ``budget_bound(alpha, gamma)``: certified affected fraction.
    K, Kg : ndarray (1, 2)
        Nominal and attacked gains (``Kg`` is ``None`` without an attack).
    eigenvalues : ndarray (N,)
        ``λ_j`` of ``H``, one block per eigenvalue.
    P_modes : ndarray (N, 2, 2)
        ``P_j`` (original scale of ``δ̃_j``).
    P : ndarray (2N, 2N)
        ``(U⊗I₂) blkdiag(P_j) (U⊗I₂)ᵀ`` in vehicle coordinates.
    tau_decay, tau_growth : float
        Multipliers of ``σ‖q̂‖² − ‖e‖²`` for ``P`` (``tau_growth`` ``None`` without attack).
    binding_eigenvalue : float
        The eigenvalue whose block limits ``σ`` (closed form; ``nan`` at ``σ = 0``).
    margins : dict
        Numpy re-check: largest relative eigenvalue of the block LMIs at the reported rates,
        ``λ_min(P_j)``, the solver's margin.
    """

    sigma: float
    alpha: float
    gamma: float | None
    budget: float | None
    K: np.ndarray = field(repr=False)
    Kg: np.ndarray | None = field(repr=False)
    eigenvalues: np.ndarray = field(repr=False)
    P_modes: np.ndarray = field(repr=False)
    P: np.ndarray = field(repr=False)
    tau_decay: float = field(repr=False)
    tau_growth: float | None = field(repr=False)
    binding_eigenvalue: float = field(repr=False, default=math.nan)
    margins: dict = field(default_factory=dict, repr=False)
    solver_stats: lmi.SolverStats | None = field(default=None, repr=False)

    @property
    def scheme(self) -> str:
        return "static"

    def __repr__(self) -> str:
        def f(v):
            return "None" if v is None else f"{v:.6g}"

        return (
            f"ModalCertificate(sigma={f(self.sigma)}, alpha={f(self.alpha)}, "
            f"gamma={f(self.gamma)}, budget={f(self.budget)}, modes={self.eigenvalues.size})"
        )

    def to_dict(self) -> dict:
        def clean(v):
            if isinstance(v, float) and not math.isfinite(v):
                return None
            return v

        return {
            "sigma": self.sigma,
            "alpha": self.alpha,
            "gamma": self.gamma,
            "budget": self.budget,
            "K": _arr(self.K),
            "Kg": _arr(self.Kg),
            "eigenvalues": _arr(self.eigenvalues),
            "P_modes": _arr(self.P_modes),
            "P": _arr(self.P),
            "tau_decay": self.tau_decay,
            "tau_growth": self.tau_growth,
            "binding_eigenvalue": clean(self.binding_eigenvalue),
            "margins": {k: clean(float(v)) for k, v in self.margins.items()},
            "solver_stats": None if self.solver_stats is None else self.solver_stats.to_dict(),
        }

    @classmethod
    def from_dict(cls, data: dict) -> ModalCertificate:
        d = dict(data)
        for k in ("K", "Kg", "eigenvalues", "P_modes", "P"):
            if d.get(k) is not None:
                d[k] = np.asarray(d[k], dtype=float)
        if d.get("binding_eigenvalue") is None:
            d["binding_eigenvalue"] = math.nan
        d["margins"] = {k: (math.nan if v is None else v) for k, v in d["margins"].items()}
        if d.get("solver_stats") is not None:
            d["solver_stats"] = lmi.SolverStats.from_dict(d["solver_stats"])
        return cls(**d)

    def __eq__(self, other) -> bool:
        return isinstance(other, ModalCertificate) and self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]

    def envelope(self, attack: GainAttack | None = None):
        """The :class:`~platoon_design.simulation.batch.Envelope` ``(P, α, γ)`` of this certificate."""
        from ..simulation import StaticTrigger
        from ..simulation.batch import Envelope

        return Envelope(
            self.P,
            self.alpha,
            self.gamma,
            gain_attack=attack,
            trigger=StaticTrigger(self.sigma),
            source="ModalCertificate (mode-dependent P)",
        )


# ---------------------------------------------------------------------------- certify
def _attack_gain(attack, K, n):
    if attack is None:
        return None
    check_type("attack", attack, GainAttack)
    mask = attack.target_mask(n)
    if not mask.all():
        raise ValueError(
            "attack: the mode-dependent certificate needs every follower attacked "
            "(targets=None); an attack on a subset couples the modes of H — use "
            "triggering.certify(..., multipliers='per_vehicle') or a full 2N×2N P"
        )
    return attack.attacked_gain(K)


def _full_P(topology: Topology, Pm: np.ndarray) -> np.ndarray:
    lam, U = np.linalg.eigh(np.asarray(topology.H, dtype=float))
    UI = np.kron(U, np.eye(2))
    n = lam.size
    D = np.zeros((2 * n, 2 * n))
    for j in range(n):
        D[2 * j : 2 * j + 2, 2 * j : 2 * j + 2] = Pm[j]
    P = UI @ D @ UI.T
    return 0.5 * (P + P.T)


def _rel_max_eig(M: np.ndarray) -> float:
    d = np.abs(np.diagonal(M, axis1=-2, axis2=-1))
    d = np.where(d > 0, 1.0 / np.sqrt(np.where(d > 0, d, 1.0)), 1.0)
    Ms = d[..., :, None] * M * d[..., None, :]
    ev = np.linalg.eigvalsh(Ms)
    return float((ev[..., -1] / np.abs(ev).max(axis=-1)).max())


def certify_modal(
    topology: Topology,
    K,
    *,
    sigma: float,
    attack: GainAttack | None = None,
    model: PlatoonModel | None = None,
    objective: str = "max_decay",
    alpha: float | None = None,
    solver: str = "CLARABEL",
    tol: float = 1e-4,
) -> ModalCertificate:
    r"""Certify decay (and growth under attack) with one ``2×2`` quadratic per mode of ``H``.

    Parameters
    ----------
    topology : Topology
        Undirected topology (``H`` symmetric).
    K : array_like (1, 2) or GainDesign
        Gain used by every follower.
    sigma : float
        Static threshold ``σ ≥ 0``.
    attack : GainAttack, optional
        Attack on **every** follower; ``None``: decay only.
    model : PlatoonModel, optional
    objective : {"max_decay", "max_budget"}
        ``"max_decay"``: the largest ``α`` (to ``tol``), then the smallest ``γ`` at it.
        ``"max_budget"``: maximise ``budget_bound(α, γ_min(α))`` over a grid of ``α``.
    alpha : float, optional
        Certify exactly this decay (then the smallest ``γ``); overrides ``objective``.
    solver : str
    tol : float
        Relative resolution of the bisections.

    Returns
    -------
    ModalCertificate

    Raises
    ------
    InfeasibleDesignError
        No decay certificate at ``σ`` (condition ``"trigger threshold sigma (modal decay
        certificate)"``), or no finite growth.
    ValueError, TypeError
        Bad input; a partial attack; ``σ < 0``.

    Examples
    --------
    >>> from platoon_design import Topology, design_gains
    >>> gd = design_gains(Topology.bidirectional(6), xi=0.98 ** 0.5)
    >>> c = certify_modal(gd.topology, gd, sigma=1e-4)
    >>> round(c.alpha, 4)
    0.0048
    """
    t0 = time.perf_counter()
    check_type("topology", topology, Topology)
    model = _model(model, K)
    Kv = _gain(K)
    sigma = check_real("sigma", sigma, low=0.0)
    objective = check_choice("objective", objective, ("max_decay", "max_budget"))
    alpha_req = check_real(
        "alpha", alpha, low=0.0, high=1.0, low_open=True, high_open=True, allow_none=True
    )
    tol = check_real("tol", tol, low=0.0, low_open=True)
    solver = lmi.check_solver(solver)
    n = topology.n
    Kg = _attack_gain(attack, Kv, n)
    lam = np.sort(np.asarray(topology.eigenvalues, dtype=float))
    blocks = _Blocks(model, Kv, Kg, lam)
    return _certify(topology, blocks, sigma, objective, alpha_req, solver, tol, t0)


def _certify(topology, blocks, sigma, objective, alpha_req, solver, tol, t0):
    """:func:`certify_modal` on prepared (cached) blocks."""
    model, Kv, Kg, lam = blocks.model, blocks.K, blocks.Kg, blocks.lam
    s = math.sqrt(sigma)
    dec = blocks.problem(sigma, joint=False)
    dec_solves0 = dec.solves
    a_modes = mode_decay_limit(Kv, lam, sigma=sigma, model=model)
    a_star = float(a_modes.min())
    binding = float(lam[int(np.argmin(a_modes))]) if sigma > 0 else math.nan
    if not a_star > 0:
        sig_lim, lam_b = float(mode_sigma_limit(Kv, lam, model=model).min()), None
        raise InfeasibleDesignError(
            f"the trigger threshold sigma={sigma:.6g} admits no mode-dependent decay "
            f"certificate for K={Kv.ravel().tolist()} (largest certifiable sigma "
            f"{sig_lim:.6g}; frequency-domain condition sigma*||G_lambda||^2 < 1 fails)",
            condition="trigger threshold sigma (modal decay certificate)",
            details={"sigma": sigma, "sigma_limit": sig_lim, "binding": lam_b},
        )

    # -- decay: back off from the closed-form limit until the LMI certifies
    def decay_at(a):
        return dec.solve(sigma, a, None, solver)

    a_try = a_star * (1 - _BACKOFF) if alpha_req is None else alpha_req
    sol = decay_at(a_try)
    back = _BACKOFF
    while sol is None and alpha_req is None and back < 0.5:
        back *= 4
        a_try = a_star * (1 - back)
        sol = decay_at(a_try)
    if sol is None:
        raise InfeasibleDesignError(
            f"the modal decay LMI is not certified at alpha={a_try:.6g} (sigma={sigma:.6g}; "
            f"frequency-domain limit {a_star:.6g})",
            condition="trigger threshold sigma (modal decay certificate)",
            details={"sigma": sigma, "alpha": a_try, "alpha_limit": a_star},
        )
    tau_d = 1.0 if s > 0 else 0.0
    oma = blocks.exact_rate("nom", sol["Pt"], tau_d, s)
    alpha_c = 1.0 - oma
    gamma_c, tau_g = None, None
    if Kg is not None:
        joint = blocks.problem(sigma, joint=True)
        joint_solves0 = joint.solves

        def min_gamma(a):
            lo, hi = -1.0 + 1e-9, 1.0
            best = joint.solve(sigma, a, hi, solver)
            while best is None:
                lo, hi = hi, 2 * hi + 1
                if hi > 1e6:
                    return None, None
                best = joint.solve(sigma, a, hi, solver)
            g_b = blocks.exact_rate("att", best["Pt"], best["tau_g"], s) - 1.0
            hi = min(hi, g_b)
            while hi - lo > tol * max(1.0, abs(hi)):
                mid = 0.5 * (lo + hi)
                sm = joint.solve(sigma, a, mid, solver)
                if sm is None:
                    lo = mid
                else:
                    g_m = blocks.exact_rate("att", sm["Pt"], sm["tau_g"], s) - 1.0
                    best, hi = sm, max(lo, min(mid, g_m))
            return hi, best

        def rates(sl):
            a = 1.0 - blocks.exact_rate("nom", sl["Pt"], tau_d, s)
            g = blocks.exact_rate("att", sl["Pt"], sl["tau_g"], s) - 1.0
            return a, g

        if alpha_req is not None or objective == "max_decay":
            a_use = alpha_c * (1 - 1e-3) if alpha_req is None else alpha_req
            _, jsol = min_gamma(a_use)
            if jsol is None:
                raise InfeasibleDesignError(
                    f"no finite growth is certified with alpha={a_use:.6g} at sigma={sigma:.6g}",
                    condition="growth certificate (attacked steps)",
                    details={"sigma": sigma, "alpha": a_use},
                )
        else:
            best_r, jsol = -1.0, None
            for f in (0.05, 0.15, 0.3, 0.5, 0.7, 0.85, 0.95, 0.99):
                _, sj = min_gamma(f * alpha_c)
                if sj is None:
                    continue
                a, g = rates(sj)
                r = budget_bound(a, g) if a > 0 else 0.0
                if r > best_r:
                    best_r, jsol = r, sj
            if jsol is None:
                raise InfeasibleDesignError(
                    f"no decay/growth pair is certified at sigma={sigma:.6g}",
                    condition="growth certificate (attacked steps)",
                    details={"sigma": sigma},
                )
        sol = jsol
        alpha_c, gamma_c = rates(sol)
        tau_g = sol["tau_g"] if s > 0 else 0.0
    if not alpha_c > 0:
        raise InfeasibleDesignError(  # pragma: no cover - the LMI demanded alpha > 0
            f"re-check: the certificate gives alpha={alpha_c:.3e} <= 0",
            condition="modal decay certificate re-check",
        )
    probs = [dec] + ([joint] if Kg is not None else [])
    status = probs[-1].status
    fails = sum(p.failures for p in probs)
    if fails:
        status += f" ({fails} solver failures treated as not certified)"
    nsolves = dec.solves - dec_solves0 + (joint.solves - joint_solves0 if Kg is not None else 0)
    return _finish(
        topology,
        blocks,
        sigma,
        sol,
        alpha_c,
        gamma_c,
        tau_d,
        tau_g,
        a_star,
        binding,
        solver,
        status,
        nsolves,
        t0,
    )


def _finish(
    topology,
    blocks,
    sigma,
    sol,
    alpha_c,
    gamma_c,
    tau_d,
    tau_g,
    a_star,
    binding,
    solver,
    status,
    nsolves,
    t0,
) -> ModalCertificate:
    """Re-check a solution with numpy and assemble the :class:`ModalCertificate`."""
    Kv, Kg, lam = blocks.K, blocks.Kg, blocks.lam
    n = topology.n
    s = math.sqrt(sigma)
    a_rep = alpha_c - 1e-9 * max(1.0, abs(alpha_c))
    g_rep = None if gamma_c is None else gamma_c + 1e-9 * max(1.0, abs(gamma_c))
    Pt = sol["Pt"]
    margins = {
        "decay_lmi_max_eig": _rel_max_eig(blocks.numeric("nom", Pt, tau_d, s, 1.0 - a_rep)),
        "P_modes_min_eig": float(np.linalg.eigvalsh(Pt)[:, 0].min()),
        "solver_margin_t": sol["t"],
        "alpha_frequency_limit": a_star,
        "inaccurate_solve": float(bool(sol.get("inaccurate"))),
    }
    if g_rep is not None:
        margins["growth_lmi_max_eig"] = _rel_max_eig(
            blocks.numeric("att", Pt, tau_g, s, 1.0 + g_rep)
        )
    bad = [k for k in ("decay_lmi_max_eig", "growth_lmi_max_eig") if margins.get(k, -1) >= 0]
    if bad or margins["P_modes_min_eig"] <= 0:
        raise InfeasibleDesignError(
            f"numpy re-check of the modal certificate failed: {bad or 'P_j not positive definite'}",
            condition="certificate re-check",
            details=margins,
        )
    # original coordinates: P_j = L_jᵀ P̃_j L_j; multipliers of σ‖q̂‖² − ‖e‖² are τ/σ
    Pm = np.swapaxes(blocks.L, 1, 2) @ Pt @ blocks.L
    Pm = 0.5 * (Pm + np.swapaxes(Pm, 1, 2))
    P = _full_P(topology, Pm) if n <= 400 else np.zeros((0, 0))
    kap = 1.0 / sigma if sigma > 0 else 0.0
    if sol.get("inaccurate"):
        warnings.warn(
            "the accepted modal certificate came from an inaccurate solve; it was re-checked "
            "with numpy eigenvalues",
            SolverInaccurateWarning,
            stacklevel=2,
        )
    stats = lmi.SolverStats(solver, status, nsolves, time.perf_counter() - t0)
    return ModalCertificate(
        sigma=float(sigma),
        alpha=float(a_rep),
        gamma=None if g_rep is None else float(g_rep),
        budget=None if g_rep is None else budget_bound(a_rep, g_rep),
        K=Kv.copy(),
        Kg=None if Kg is None else Kg.copy(),
        eigenvalues=lam,
        P_modes=Pm,
        P=P,
        tau_decay=tau_d * kap,
        tau_growth=None if tau_g is None else tau_g * kap,
        binding_eigenvalue=binding,
        margins=margins,
        solver_stats=stats,
    )


# ---------------------------------------------------------------------------- re-check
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
    A, B = model.A, model.B
    H = np.asarray(topology.H, dtype=float)
    P = certificate.P
    sigma = certificate.sigma
    s = math.sqrt(sigma)
    I2n = np.eye(2 * n)
    H2 = np.kron(H, np.eye(2))
    out = {"one_minus_alpha": 1.0 - certificate.alpha}
    phases = [("decay", certificate.K, 1.0 - certificate.alpha, certificate.tau_decay)]
    if certificate.gamma is not None:
        out["one_plus_gamma"] = 1.0 + certificate.gamma
        phases.append(("growth", certificate.Kg, 1.0 + certificate.gamma, certificate.tau_growth))
    maps = {}
    for name, Kx, rate, kap in phases:
        BK = np.kron(H, B @ Kx)
        Fd = np.kron(np.eye(n), A) - BK
        Fe = -BK
        maps[name] = (Fd, Fe, rate)
        if s > 0:
            # scaled e = √σ ẽ: multiplier of (‖q̃‖² − ‖ẽ‖²) is κσ
            F = np.hstack([Fd, s * Fe])
            Q = -H2 @ np.hstack([I2n, s * I2n])
            E = np.hstack([np.zeros((2 * n, 2 * n)), I2n])
            M = (
                F.T @ P @ F
                - rate * np.block([[P, 0 * P], [0 * P, 0 * P]])
                + kap * sigma * (Q.T @ Q - E.T @ E)
            )
        else:
            M = Fd.T @ P @ Fd - rate * P
        out[f"kron_{name}_max_eig"] = _rel_max_eig(0.5 * (M + M.T))
    # adversarial sampling (per-vehicle admissible pairs)
    d = rng.standard_normal((samples, 2 * n))
    e = rng.standard_normal((samples, 2 * n))
    # worst directions of each mode of the certificate, lifted to vehicle coordinates
    lam, U = np.linalg.eigh(H)
    UI = np.kron(U, np.eye(2))
    extra_d, extra_e = [], []
    for name in maps:
        Kx = certificate.K if name == "decay" else certificate.Kg
        for j in range(n):
            Al = A - lam[j] * B @ Kx
            Pj = certificate.P_modes[j]
            _w, V = sla.eigh(Al.T @ Pj @ Al, Pj)
            for c in (0.0, 0.5, 1.0):
                dm = np.zeros(2 * n)
                dm[2 * j : 2 * j + 2] = V[:, -1]
                em = np.zeros(2 * n)
                em[2 * j : 2 * j + 2] = -c * V[:, -1] * (s / (1 + s) if s > 0 else 0.0)
                extra_d.append(UI @ dm)
                extra_e.append(UI @ em + 1e-3 * rng.standard_normal(2 * n) * s)
    d = np.vstack([d, np.array(extra_d)])
    e = np.vstack([e, np.array(extra_e)])
    if s > 0:
        sc = _admissible_scale(H2, d, e, sigma)
        e = sc[:, None] * e
    else:
        e = np.zeros_like(e)
    V0 = np.einsum("ba,ac,bc->b", d, P, d)
    for name, (Fd, Fe, _rate) in maps.items():
        x1 = d @ Fd.T + e @ Fe.T
        V1 = np.einsum("ba,ac,bc->b", x1, P, x1)
        out[f"sampled_{name}_ratio"] = float((V1 / V0).max())
    return out


# ---------------------------------------------------------------------------- lifted
def lifted_sigma_limit(
    topology: Topology,
    K,
    *,
    steps: int = 2,
    model: PlatoonModel | None = None,
    solver: str = "CLARABEL",
    rtol: float = 1e-3,
    sigma_hi: float | None = None,
) -> float:
    r"""Largest ``σ`` certified by the lifted ``m``-step S-procedure with mode-dependent ``P``.

    ``V(δ(t+m)) < V(δ(t))`` for every ``ẽ(t), …, ẽ(t+m−1)`` satisfying the aggregated rule at
    each of the ``m`` steps, one multiplier per step shared by the modes (their sum fixed
    to 1 by homogeneity), ``V = Σ_j δ̃_jᵀP_jδ̃_j``. ``steps=1`` is the one-step certificate.
    Bisection in ``log σ`` from ``sigma_hi`` (default ``10 ×`` the one-step closed form).

    Parameters
    ----------
    topology : Topology
    K : array_like (1, 2) or GainDesign
    steps : int, default 2
    model : PlatoonModel, optional
    solver : str
    rtol : float
    sigma_hi : float, optional

    Returns
    -------
    float
    """
    check_type("topology", topology, Topology)
    model = _model(model, K)
    Kv = _gain(K)
    m = check_int("steps", steps, low=1)
    solver = lmi.check_solver(solver)
    lam = np.sort(np.asarray(topology.eigenvalues, dtype=float))
    A, B = model.A, model.B
    nb = lam.size
    BK = B @ Kv
    s_par = cp.Parameter(nonneg=True, name="sqrt_sigma")
    Ps = [cp.Variable((2, 2), symmetric=True) for _ in range(nb)]
    taus = cp.Variable(m, nonneg=True)
    t = cp.Variable()
    cons = [t <= 1, cp.sum(taus) == 1]
    dim = 2 + 2 * m
    for j, lj in enumerate(lam):
        Al = A - lj * BK
        Be = -lj * BK
        # state after k steps: X_k [δ; ẽ_0..ẽ_{m-1}] (ẽ scaled: e = √σ ẽ); keep the σ-free
        # and the √σ-linear parts separate so that the constraint is affine in s_par
        X0 = np.zeros((2, dim))
        X0[:, :2] = np.eye(2)
        Xs = [X0]
        Ys = [np.zeros((2, dim))]  # coefficient of √σ
        for k in range(m):
            Ek = np.zeros((2, dim))
            Ek[:, 2 + 2 * k : 4 + 2 * k] = np.eye(2)
            Xs.append(Al @ Xs[-1])
            Ys.append(Al @ Ys[-1] + Be @ Ek)
        P0 = (
            sla.solve_discrete_lyapunov(Al.T, np.eye(2))
            if _rho(model, Kv, np.array([lj]))[0] < 1
            else np.eye(2)
        )
        L = np.linalg.cholesky(P0 / np.linalg.eigvalsh(P0)[-1]).T
        Li = np.linalg.inv(L)
        T_ = np.eye(dim)
        T_[:2, :2] = Li  # δ = Li δ'
        Pj = Ps[j]
        cons.append(Pj >> t * np.eye(2))
        # V(δ_m) − V(δ_0) + Σ_k τ_k(‖q̂_k‖² − ‖ẽ_k‖²) ⪯ −tI as a Schur complement (affine in √σ):
        # [[diag(P,0) + Σ τ_k E_kᵀE_k − tI,  ZᵀP,  (τ_kQ_k)ᵀ],
        #  [PZ,                             P,    0        ],
        #  [τ_kQ_k,                         0,    τ_k I    ]]  ⪰ 0
        Zm = (L @ Xs[m] @ T_, L @ Ys[m] @ T_)
        Zx, Zy = Zm
        Z = Zx + s_par * Zy
        Dm = cp.bmat(
            [[Pj, np.zeros((2, dim - 2))], [np.zeros((dim - 2, 2)), np.zeros((dim - 2, dim - 2))]]
        )
        Eterm = 0
        qrows, qtaus = [], []
        for k in range(m):
            Ek = np.zeros((2, dim))
            Ek[:, 2 + 2 * k : 4 + 2 * k] = np.eye(2)
            Eterm = Eterm + taus[k] * (Ek.T @ Ek)
            Qk = lj * (Xs[k] @ T_) + s_par * (lj * (Ys[k] + Ek) @ T_)
            qrows.append(taus[k] * Qk)
            qtaus.append(taus[k])
        top = Dm + Eterm - t * np.eye(dim)
        blocks_row0 = [top, Z.T @ Pj] + [r.T for r in qrows]
        rows = [blocks_row0, [Pj @ Z, Pj] + [np.zeros((2, 2)) for _ in range(m)]]
        for k in range(m):
            row = [qrows[k], np.zeros((2, 2))]
            for k2 in range(m):
                row.append(qtaus[k] * np.eye(2) if k2 == k else np.zeros((2, 2)))
            rows.append(row)
        Mbig = cp.bmat(rows)
        cons.append(0.5 * (Mbig + Mbig.T) >> 0)
    prob = cp.Problem(cp.Maximize(t), cons)

    def ok(sig):
        s_par.value = math.sqrt(sig)
        try:
            good, _st, _dt = lmi.solve(
                prob, solver, what="the lifted modal trigger LMI", warn=False
            )
        except SolverError:
            return False
        return bool(good and t.value is not None and t.value > _T_FEAS)

    one = float(mode_sigma_limit(Kv, lam, model=model).min())
    hi = 10.0 * one if sigma_hi is None else float(sigma_hi)
    lo = one * 0.5
    while not ok(lo):
        lo *= 0.5
        if lo < 1e-14:
            return 0.0
    while ok(hi):
        lo, hi = hi, hi * 4
    while hi / lo > 1 + rtol:
        mid = math.sqrt(lo * hi)
        if ok(mid):
            lo = mid
        else:
            hi = mid
    return float(lo)


# ---------------------------------------------------------------------------- σ search
def _gamma_allow(alpha: float, r: float) -> float:
    """Largest ``γ`` with ``budget_bound(α, γ) ≥ r``."""
    a = -math.log1p(-alpha)
    return math.expm1(a * (1.0 - r) / r)


def largest_sigma_modal(
    topology: Topology,
    K,
    *,
    attack: GainAttack | None = None,
    required_budget: float | None = None,
    required_decay: float = 0.0,
    model: PlatoonModel | None = None,
    solver: str = "CLARABEL",
    rtol: float = 1e-2,
    sigma_max: float | None = None,
) -> ModalCertificate:
    r"""The largest ``σ`` whose mode-dependent certificate meets the requirements.

    Bisection in ``log σ`` on the certificate (valid: the trigger set grows with ``σ``, so
    certified rates and budget are non-increasing in ``σ``), started from the closed form
    ``min_j σ*(λ_j)`` at the required decay. At each ``σ`` the decay alone is decided by the
    decoupled blocks; with ``required_budget`` the joint decay-growth LMI is tried at a few
    ``α`` with ``γ`` at the largest value the budget allows.

    Parameters
    ----------
    topology : Topology
    K : array_like (1, 2) or GainDesign
    attack : GainAttack, optional
        Every follower attacked; needed with ``required_budget``.
    required_budget : float, optional
        Required certified affected fraction ``r`` (certified: ``budget > r``).
    required_decay : float, default 0
        Required ``α`` (per step).
    model : PlatoonModel, optional
    solver : str
    rtol : float
        Relative resolution of ``σ``.
    sigma_max : float, optional
        Upper end of the search (default: the closed form).

    Returns
    -------
    ModalCertificate
        At the largest certified ``σ`` (``σ = 0`` included as the limit case).

    Raises
    ------
    InfeasibleDesignError
        Not certified even at ``σ = 0`` (condition names the requirement), with the best
        certified budget at ``σ = 0`` in ``details``.

    Examples
    --------
    >>> from platoon_design import Topology, design_gains
    >>> gd = design_gains(Topology.bidirectional(6), xi=0.98 ** 0.5)
    >>> c = largest_sigma_modal(gd.topology, gd)
    >>> bool(1.5e-4 < c.sigma < 1.75e-4)
    True
    """
    check_type("topology", topology, Topology)
    model = _model(model, K)
    Kv = _gain(K)
    required_decay = check_real("required_decay", required_decay, low=0.0, high=1.0, high_open=True)
    required_budget = check_real(
        "required_budget",
        required_budget,
        low=0.0,
        high=1.0,
        low_open=True,
        high_open=True,
        allow_none=True,
    )
    rtol = check_real("rtol", rtol, low=0.0, low_open=True)
    solver = lmi.check_solver(solver)
    if required_budget is not None and attack is None:
        raise ValueError("required_budget needs an attack (the budget trades alpha against gamma)")
    n = topology.n
    Kg = _attack_gain(attack, Kv, n)
    lam = np.sort(np.asarray(topology.eigenvalues, dtype=float))
    blocks = _Blocks(model, Kv, Kg, lam)
    blocks_dec = blocks if Kg is None else _Blocks(model, Kv, None, lam)
    a_min = max(required_decay, 0.0)

    last = [None]  # the α fraction of the last success (tried first next time)

    def attempt(sig):
        """A certificate at σ meeting the requirements, or None."""
        a_modes = mode_decay_limit(Kv, lam, sigma=sig, model=model)
        a_star = float(a_modes.min())
        if not a_star > a_min:
            return None
        if required_budget is None:
            try:  # the decay alone decides σ; the growth is added at the end
                c = _certify(
                    topology,
                    blocks_dec,
                    sig,
                    "max_decay",
                    None,
                    solver,
                    1e-4,
                    time.perf_counter(),
                )
            except InfeasibleDesignError:
                return None
            return c if c.alpha >= required_decay else None
        prob = blocks.problem(sig, joint=True)
        s = math.sqrt(sig)
        fr = [f for f in (last[0], 0.5, 0.8, 0.25, 0.95, 0.1) if f is not None]
        for k, f in enumerate(fr):
            if k and f == last[0]:
                continue
            a = a_min + f * (a_star - a_min)
            if not a > 0:
                continue
            sol = prob.solve(sig, a, _gamma_allow(a, required_budget), solver)
            if sol is None:
                continue
            aa = 1.0 - blocks.exact_rate("nom", sol["Pt"], 1.0 if s > 0 else 0.0, s)
            gg = blocks.exact_rate("att", sol["Pt"], sol["tau_g"] if s > 0 else 0.0, s) - 1.0
            if aa >= required_decay and aa > 0 and budget_bound(aa, gg) > required_budget:
                binding = float(lam[int(np.argmin(a_modes))]) if sig > 0 else math.nan
                try:
                    c = _finish(
                        topology,
                        blocks,
                        sig,
                        sol,
                        aa,
                        gg,
                        1.0 if s > 0 else 0.0,
                        sol["tau_g"] if s > 0 else 0.0,
                        a_star,
                        binding,
                        solver,
                        prob.status,
                        prob.solves,
                        time.perf_counter(),
                    )
                except InfeasibleDesignError:
                    continue
                if c.budget is not None and c.budget > required_budget:
                    last[0] = f
                    return c
        return None

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SolverInaccurateWarning)
        best = _largest_sigma_search(
            attempt,
            Kv,
            lam,
            model,
            a_min,
            sigma_max,
            rtol,
            topology,
            attack,
            required_budget,
            required_decay,
            solver,
        )
    if required_budget is None and Kg is not None:
        # growth at the σ found (decay within 10⁻³ of the certified one, as certify_modal)
        best = _certify(
            topology, blocks, best.sigma, "max_decay", None, solver, 1e-4, time.perf_counter()
        )
    if best.margins.get("inaccurate_solve"):
        warnings.warn(
            "the accepted modal certificate came from an inaccurate solve; it was re-checked "
            "with numpy eigenvalues",
            SolverInaccurateWarning,
            stacklevel=2,
        )
    return best


def _largest_sigma_search(
    attempt,
    Kv,
    lam,
    model,
    a_min,
    sigma_max,
    rtol,
    topology,
    attack,
    required_budget,
    required_decay,
    solver,
):
    c0 = attempt(0.0)
    if c0 is None:
        best = None
        if attack is not None:
            try:
                best = certify_modal(
                    topology,
                    Kv,
                    sigma=0.0,
                    attack=attack,
                    model=model,
                    objective="max_budget",
                    solver=solver,
                ).budget
            except InfeasibleDesignError:
                best = None
        what = (
            f"budget r > {required_budget:.6g}"
            if required_budget is not None
            else f"decay alpha >= {required_decay:.6g}"
        )
        raise InfeasibleDesignError(
            f"the required {what} is not certified by the mode-dependent certificate for "
            f"K={Kv.ravel().tolist()} even at sigma=0 (best certified budget at sigma=0: "
            f"{best if best is None else f'{best:.6g}'})",
            condition="required budget" if required_budget is not None else "required decay",
            details={
                "required_budget": required_budget,
                "required_decay": required_decay,
                "best_budget_sigma0": best,
            },
        )
    hi = sigma_max
    if hi is None:
        hi = float(mode_sigma_limit(Kv, lam, model=model, alpha=a_min).min())
    if not hi > 0:
        return c0
    best = attempt(hi * (1 - 1e-3))
    if best is not None:
        return best
    lo, best = 0.0, c0
    # geometric descent to a certified σ, then bisection
    sig = hi * 0.5
    while best is c0 and sig > hi * 1e-8:
        c = attempt(sig)
        if c is not None:
            lo, best = sig, c
            break
        hi, sig = sig, sig * 0.25
    if lo == 0.0:
        return c0
    while hi / lo > 1 + rtol:
        mid = math.sqrt(lo * hi)
        c = attempt(mid)
        if c is not None:
            lo, best = mid, c
        else:
            hi = mid
    return best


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
    A, B = model.A, model.B
    lam, U = np.linalg.eigh(np.asarray(topology.H, dtype=float))
    best, arg = -math.inf, None
    for j in range(n):
        S = A - lam[j] * B @ certificate.K
        Pj = certificate.P_modes[j]
        w, V = sla.eigh(S.T @ Pj @ S, Pj)
        if w[-1] > best:
            best, arg = w[-1], (j, V[:, -1])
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


# ---------------------------------------------------------------------------- dynamic rule
def _growth_rate_modes(model, Kg, lam, Pm, t, sigma) -> float:
    """Exact growth ``γ`` certified by ``P_j`` (original coordinates) and multiplier ratio ``t``.

    The static growth inequality ``V_P⁺ − (1+γ)V_P + t·κ_d·c ≤ 0`` with ``κ_d = 1/σ`` (the
    decay multiplier of the certificate), written in ``e = √σ ẽ``: multiplier ``t`` on
    ``λ²‖δ + √σẽ‖² − ‖ẽ‖²``.
    """
    A, B = model.A, model.B
    s = math.sqrt(sigma)
    worst = -math.inf
    I2 = np.eye(2)
    for lj, Pj in zip(lam, Pm, strict=True):
        Fd = A - lj * B @ Kg
        Fe = -lj * B @ Kg
        Q = lj * np.hstack([I2, s * I2])
        F = np.hstack([Fd, s * Fe])
        C = F.T @ Pj @ F + t * (Q.T @ Q - np.diag([0.0, 0.0, 1.0, 1.0]))
        Cee = C[2:, 2:]
        if np.linalg.eigvalsh(Cee)[-1] >= 0:
            return math.inf
        S = C[:2, :2] - C[:2, 2:] @ np.linalg.solve(Cee, C[2:, :2])
        worst = max(worst, float(sla.eigh(0.5 * (S + S.T), Pj, eigvals_only=True)[-1]))
    return worst - 1.0


@dataclass(frozen=True, eq=False)
class ModalDynamicCertificate:
    r"""Certificate of the dynamic rule (56)–(57) built on a static :class:`ModalCertificate`.

    ``V = (ϑσ)·δᵀPδ + Σ_i μ_i`` with ``P`` of the static certificate at the same ``σ``
    (multiplier ``κ_d = 1/σ`` on ``c = σ‖q̂‖² − ‖e‖²``). Then on a safe step
    ``V⁺ − (1−α)V ≤ −ϑc + ϑc + (α − ρ)μ ≤ 0`` for ``α ≤ ρ``: the decay is ``min(α_static, ρ)``.
    On an attacked step, with the static growth inequality at multiplier ratio ``t ≥ 1``,
    ``V⁺ − (1+γ)V ≤ ϑ(1 − t)c − (ρ + γ)μ ≤ (ϑ(t − 1)/θ − ρ − γ)μ`` (using ``c ≥ −μ/θ``), so
    ``γ = max(γ_P(t), ϑ(t − 1)/θ − ρ)`` minimised over ``t ≥ 1`` (numpy, exact for the fixed
    ``P``). Needs ``σ > 0``, ``ρ + ϑ < 1`` and ``1 − ρ − ϑ/θ ≥ 0`` (so that ``μ ≥ 0``).

    Attributes
    ----------
    sigma, rho, vartheta, theta : float
    alpha, gamma : float
    budget : float or None
    P : ndarray (2N, 2N)
        ``(ϑσ)·P_static``; ``μ`` weight 1.
    ratio : float
        The multiplier ratio ``t`` used for the growth.
    static : ModalCertificate
    """

    sigma: float
    rho: float
    vartheta: float
    theta: float
    alpha: float
    gamma: float | None
    budget: float | None
    P: np.ndarray = field(repr=False)
    ratio: float | None = field(repr=False)
    static: ModalCertificate = field(repr=False)

    scheme = "dynamic"

    def __repr__(self) -> str:
        def f(v):
            return "None" if v is None else f"{v:.6g}"

        return (
            f"ModalDynamicCertificate(sigma={f(self.sigma)}, rho={f(self.rho)}, "
            f"vartheta={f(self.vartheta)}, theta={f(self.theta)}, alpha={f(self.alpha)}, "
            f"gamma={f(self.gamma)}, budget={f(self.budget)})"
        )

    def to_dict(self) -> dict:
        return {
            "sigma": self.sigma,
            "rho": self.rho,
            "vartheta": self.vartheta,
            "theta": self.theta,
            "alpha": self.alpha,
            "gamma": self.gamma,
            "budget": self.budget,
            "P": _arr(self.P),
            "ratio": self.ratio,
            "static": self.static.to_dict(),
        }

    @classmethod
    def from_dict(cls, data: dict) -> ModalDynamicCertificate:
        d = dict(data)
        d["P"] = np.asarray(d["P"], dtype=float)
        d["static"] = ModalCertificate.from_dict(d["static"])
        return cls(**d)

    def __eq__(self, other) -> bool:
        return isinstance(other, ModalDynamicCertificate) and self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]

    def trigger(self, mu0: float = 1.0):
        """The :class:`~platoon_design.simulation.DynamicTrigger` (``μ_i(0) = mu0``)."""
        from ..simulation import DynamicTrigger

        return DynamicTrigger(
            self.sigma, rho=self.rho, vartheta=self.vartheta, theta=self.theta, mu0=mu0
        )

    def envelope(self, attack: GainAttack | None = None, *, mu0: float = 1.0):
        """The envelope ``(P, α, γ)`` with ``μ`` weight 1 for :func:`simulate_batch`."""
        from ..simulation.batch import Envelope

        return Envelope(
            self.P,
            self.alpha,
            self.gamma,
            mu_weight=1.0,
            gain_attack=attack,
            trigger=self.trigger(mu0),
            source="ModalDynamicCertificate (mode-dependent P + Σμ)",
        )


def dynamic_certificate(
    certificate: ModalCertificate,
    *,
    rho: float,
    vartheta: float,
    theta: float,
    model: PlatoonModel | None = None,
) -> ModalDynamicCertificate:
    """Certify the dynamic rule with the static certificate's ``P`` (see the class docstring).

    Parameters
    ----------
    certificate : ModalCertificate
        Static certificate at ``σ > 0`` (with ``gamma`` for the growth).
    rho, vartheta, theta : float
        Dynamic rule (56)–(57): ``ρ + ϑ < 1``, ``1 − ρ − ϑ/θ ≥ 0``.
    model : PlatoonModel, optional

    Returns
    -------
    ModalDynamicCertificate

    Examples
    --------
    >>> from platoon_design import Topology, design_gains
    >>> gd = design_gains(Topology.bidirectional(6), xi=0.98 ** 0.5)
    >>> c = certify_modal(gd.topology, gd, sigma=1e-4)
    >>> d = dynamic_certificate(c, rho=0.1, vartheta=0.6, theta=90.0)
    >>> d.alpha == c.alpha
    True
    """
    check_type("certificate", certificate, ModalCertificate)
    model = PlatoonModel() if model is None else check_type("model", model, PlatoonModel)
    rho = check_real("rho", rho, low=0.0, high=1.0, low_open=True, high_open=True)
    vartheta = check_real("vartheta", vartheta, low=0.0, high=1.0, low_open=True, high_open=True)
    theta = check_real("theta", theta, low=0.0, low_open=True)
    if rho + vartheta >= 1:
        raise ValueError(f"rho + vartheta must be < 1 ((58)), got {rho + vartheta}")
    if 1 - rho - vartheta / theta < 0:
        raise ValueError(
            "theta: mu stays non-negative only if 1 - rho - vartheta/theta >= 0, got "
            f"{1 - rho - vartheta / theta:.6g}"
        )
    if not certificate.sigma > 0:
        raise ValueError(
            "certificate: the dynamic-rule certificate needs a static one at sigma > 0"
        )
    sigma = certificate.sigma
    alpha = min(certificate.alpha, rho * (1 - 1e-12))
    gamma, t_best = None, None
    if certificate.Kg is not None:
        lam = certificate.eigenvalues
        Pm = certificate.P_modes

        def total(t):
            return max(
                _growth_rate_modes(model, certificate.Kg, lam, Pm, t, sigma),
                vartheta * (t - 1.0) / theta - rho,
            )

        from scipy.optimize import minimize_scalar

        t0 = max(1.0, certificate.tau_growth / certificate.tau_decay)
        cands = [1.0, t0, *np.geomspace(1.0, max(10.0, 10 * t0), 25)]
        vals = [total(t) for t in cands]
        k = int(np.argmin(vals))
        lo = cands[max(0, k - 1)] if k else 1.0
        hi = cands[min(len(cands) - 1, k + 1)]
        t_best, g_best = cands[k], vals[k]
        if hi > lo:
            res = minimize_scalar(
                total, bounds=(lo, hi), method="bounded", options={"xatol": 1e-6 * hi}
            )
            if res.fun < g_best:
                t_best, g_best = float(res.x), float(res.fun)
        gamma = float(g_best) + 1e-9 * max(1.0, abs(g_best))
    P = vartheta * sigma * certificate.P
    return ModalDynamicCertificate(
        sigma=sigma,
        rho=rho,
        vartheta=vartheta,
        theta=theta,
        alpha=float(alpha),
        gamma=gamma,
        budget=None if gamma is None else budget_bound(alpha, gamma),
        P=P,
        ratio=t_best,
        static=certificate,
    )
