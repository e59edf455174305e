r"""Rigorous one-step certificates for event-triggered platoons: S-procedure LMIs.

Conventions
-----------
* ``δ`` is the stacked tracking error, ``e = x̂ − x`` the stacked broadcast error, both in
  ``R^{2N}``; ``ζ = [δ; e]``. One step of the closed loop (12) is
  ``δ⁺ = Fζ``, ``F = [I⊗A − H⊗BK, −H⊗BK]``, and the combined measurement of (4) is
  ``q̂ = −(H⊗I₂)(δ + e)``. On an attacked step the targeted followers use ``K_g`` of (20):
  ``H⊗BK`` becomes ``(I⊗B)·blockdiag(K_i)·(H⊗I₂)``. The certificate is about this compact
  form (control recomputed every step, the paper's (12)).
* **Static rule** (21): between broadcasts ``|e_i|² ≤ σ|q̂_i|²`` for every follower ``i``
  (a broadcast resets ``e_i = 0``, which satisfies it too), so each step starts in the set
  ``S_σ = {ζ : |e_i|² ≤ σ|q̂_i|², i = 1..N}``. ``σ = 0`` (broadcast every step) is the valid
  limit case; a negative or non-finite ``σ`` is bad input.
* **Dynamic rule** (56)–(57): no broadcast while ``θ(|e_i|² − σ|q̂_i|²) ≤ μ_i``, and
  ``μ_i⁺ = (1 − ρ)μ_i + ϑ(σ|q̂_i|² − |e_i|²)``. With ``1 − ρ − ϑ/θ ≥ 0`` the set
  ``{μ ≥ 0}`` is invariant (corrected (59)–(60)).
* Rates are per step: ``V(t+1) ≤ (1 − α)V(t)`` on safe steps, ``V(t+1) ≤ (1 + γ)V(t)`` on
  attacked steps, with **one** Lyapunov function ``V`` for both (required by the switching
  argument). Per second: ``−ln(1 − α)/T`` and ``ln(1 + γ)/T``.
* Discrete-time budget: if the affected steps are at most ``c + r·n`` of any ``n``
  consecutive steps (``r = τ₀ + Δ*f₀``, ``c = (ζ₀ + Δ*F₀)/T``), then
  ``V(n) ≤ ((1+γ)/(1−α))^c · exp(−n[a − r(a + g)]) V(0)`` with ``a = ln(1/(1 − α))``,
  ``g = ln(1 + γ)``: consensus holds when ``r < a/(a + g)`` (:func:`budget_bound`).

The S-procedure LMIs
--------------------
*Static, per-vehicle multipliers.* With ``V = δᵀ(I⊗P)δ``, ``α`` is certified when there are
``P ≻ 0`` and ``τ_i ≥ 0`` with

``Fᵀ(I⊗P)F − (1 − α)·diag(I⊗P, 0) + Σ_i τ_i(σ G_iᵀG_i − E_iᵀE_i) ⪯ 0``,

where ``E_i``, ``G_i`` pick ``e_i`` and ``q̂_i``: then ``V⁺ − (1 − α)V ≤ −Σ τ_i(σ|q̂_i|² −
|e_i|²) ≤ 0`` on ``S_σ``. The growth ``γ`` is the same with ``K_g`` and ``1 + γ``, own
multipliers, same ``P``. For conditioning ``e`` is scaled by ``√σ`` (``e = √σ ẽ``; at
``σ = 0`` the ``ẽ`` part decouples and the LMI is the nominal one) and the state is expressed
in the coordinates of the gain design's ``P`` (both are congruences: exact).

*Static, one aggregated multiplier* (``multipliers="aggregated"``): all ``τ_i = τ``, i.e. the
S-procedure for the single constraint ``Σ_i(σ|q̂_i|² − |e_i|²) ≥ 0``. It is **more
conservative** than the per-vehicle LMI (its feasible set is the slice ``τ_1 = … = τ_N``), so
its certified ``α`` is never larger and its ``γ`` never smaller; in exchange it decouples: with
``H = UΛUᵀ`` and the orthogonal change ``δ = (U⊗I₂)δ̂``, ``e = (U⊗I₂)ê`` every term is a
Kronecker product with a function of ``H``, so the ``4N×4N`` LMI is block diagonal with the
``4×4`` blocks

``M(λ) = F_λᵀPF_λ − (1 − α)·diag(P, 0) + τ(σλ²[I, I]ᵀ[I, I] − diag(0, I))``,
``F_λ = [A − λBK, −λBK]``, one per eigenvalue ``λ`` of ``H``.

**Endpoint lemma.** ``M(λ) ⪯ 0`` at ``λ_min(H)`` and ``λ_max(H)`` implies ``M(λ) ⪯ 0`` for
every ``λ`` in between, hence at every eigenvalue. *Proof.* ``M(λ) = M₀ + λM₁ + λ²M₂`` with
``M₂ = [BK, BK]ᵀP[BK, BK] + τσ[I, I]ᵀ[I, I] ⪰ 0`` (since ``P ⪰ 0``, ``τ ≥ 0``); for every
vector ``v``, ``vᵀM(λ)v`` is a convex quadratic in ``λ``, so its maximum over
``[λ_min, λ_max]`` is attained at an end point. The same holds for ``K_g`` and for the dynamic
rule (the multiplier bounds do not depend on ``λ``). The two end points are themselves
eigenvalues, so imposing the LMI there is exact, not a relaxation: the aggregated certificate
needs only ``λ_min`` and ``λ_max`` (banded/sparse solvers) and two ``4×4`` LMIs per rate,
whatever ``N``; it never builds a ``2N×2N`` matrix. It requires every follower to use the same
gain (``targets=None``, or all followers).

*Dynamic rule.* With ``V = δᵀ(I⊗P)δ + Σ_i μ_i`` and the constraints
``c_i = μ_i/θ + σ|q̂_i|² − |e_i|² ≥ 0``, ``μ_i ≥ 0``, the S-procedure with multipliers
``τ_i ≥ 0`` on ``c_i`` gives: ``α`` is certified when
``FᵀP̄F − (1 − α)diag(P̄, 0) + Σ_i κ_i(σG_iᵀG_i − E_iᵀE_i) ⪯ 0`` with
``κ_i = ϑ + τ_i ∈ [ϑ, ϑ + θ(ρ − α)]`` (the coefficient of ``μ_i``, ``α − ρ + τ_i/θ``, must be
``≤ 0``); for the growth ``κ_i ∈ [ϑ, ϑ + θ(ρ + γ)]``. So ``α ≤ ρ`` and, compared with the static
LMI, the multipliers are confined to a band. The LMI is solved in homogeneous form
(``V ∝ δᵀP̃δ + cΣμ`` with ``tr P̃`` fixed) and reported with the ``μ`` weight 1.

Numerics
--------
For a fixed rate each LMI is solved as "maximise the margin ``t``" (always feasible, so the
interior-point method never has to prove infeasibility): ``M ⪯ −tI``, ``P̃ ⪰ tI``,
``tr P̃ = 2``, ``t ≤ 1``; certified iff ``t > 0``. The rates are found by bisection on DPP
problems compiled once per topology and gain (``σ`` enters as parameters ``√σ``, ``σ``). A
solver failure inside a bisection counts as "not certified at this level" (conservative) and
is recorded; every reported rate is then **recomputed from the returned** ``(P, τ)`` by an
exact numpy formula (Schur complement on the ``e`` block, generalised eigenvalues against
``I⊗P``) and the LMI is re-checked with ``numpy.linalg.eigvalsh`` at the reported rate.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np
import scipy.linalg as sla
from scipy.optimize import minimize_scalar

from .. import lmi
from .._checks import check_choice, check_real, check_type
from ..attacks import GainAttack
from ..errors import InfeasibleDesignError, SolverError, SolverInaccurateWarning
from ..synthesis import GainDesign, _rho_at

__all__ = [
    "Certificate",
    "budget_bound",
    "certify",
    "largest_sigma",
    "recheck",
    "spectral_limits",
]

#: Auto choice of multipliers: per-vehicle up to this many followers (and bandwidth <= 2).
PER_VEHICLE_MAX = 30
#: Largest topology bandwidth for which "auto" picks per-vehicle multipliers.
PER_VEHICLE_BANDWIDTH = 2


def _auto_multipliers(topology, mask) -> str:
    """Per-vehicle multipliers for a partial attack (required) or a small, narrow-band platoon.

    The per-vehicle LMI is one ``4N×4N`` block whose sparsity follows ``H²``; Clarabel's
    chordal decomposition splits it into cliques of ``4(2b + 1)`` rows for bandwidth ``b``, so
    it is fast for chains (about 25 ms per solve at N = 6 and 0.3 s at N = 50 for ``b = 1``)
    and slow for wide bands (about 2 s per solve at N = 10, ``b = 3``).
    """
    if mask is not None and mask.any() and not mask.all():
        return "per_vehicle"
    if topology.n <= PER_VEHICLE_MAX and topology.bandwidth <= PER_VEHICLE_BANDWIDTH:
        return "per_vehicle"
    return "aggregated"
#: Decision threshold on the LMI margin ``t`` (normalisation ``tr P̃ = 2``).
_T_FEAS = 1e-10
#: ``"max_decay"`` minimises γ among certificates within this relative slack of the best α.
_DECAY_SLACK = 1e-3
#: Largest growth rate searched before declaring "no finite growth bound".
_GAMMA_CAP = 1e6


# ---------------------------------------------------------------------------- budget
def budget_bound(alpha: float, gamma: float | None) -> float:
    r"""Largest affected fraction ``r`` certified by per-step rates ``α``, ``γ``.

    ``r < a/(a + g)`` with ``a = ln(1/(1 − α))`` and ``g = ln(1 + γ)`` (module docstring);
    ``1`` when attacked steps do not increase ``V`` more than safe steps decrease it
    (``a + g ≤ 0``, or ``γ is None``), ``0`` when ``α ≤ 0``.

    Parameters
    ----------
    alpha : float
        Per-step decay on safe steps, ``α < 1``.
    gamma : float or None
        Per-step growth on attacked steps, ``γ > −1``.

    Returns
    -------
    float

    Examples
    --------
    >>> round(budget_bound(0.019955, 1.083167), 5)
    0.02673
    """
    alpha = check_real("alpha", alpha, high=1.0, high_open=True)
    if alpha <= 0:
        return 0.0
    a = -math.log1p(-alpha)
    if gamma is None:
        return 1.0
    gamma = check_real("gamma", gamma, low=-1.0, low_open=True)
    g = math.log1p(gamma)
    if a + g <= 0:
        return 1.0
    return min(1.0, a / (a + g))


def spectral_limits(gain_design: GainDesign, attack: GainAttack | None = None) -> dict:
    """Hard limits every one-step quadratic certificate obeys (independent oracle).

    With ``e = 0`` (always admissible) ``V⁺ ≤ (1 − α)V`` forces ``ρ(F_δ)² ≤ 1 − α`` and
    ``V⁺ ≤ (1 + γ)V`` forces ``1 + γ ≥ ρ(F_δ,g)²``. Hence ``α ≤ 1 − ρ(nominal)²`` and
    ``γ ≥ ρ(attacked)² − 1``, and (monotonicity of ``a/(a + g)``) no certificate, even with
    separate Lyapunov functions for the two phases, certifies more than
    ``budget_bound(alpha_max, gamma_min)``.

    Parameters
    ----------
    gain_design : GainDesign
    attack : GainAttack, optional

    Returns
    -------
    dict
        ``rho_nominal``, ``alpha_max``, and with an attack ``rho_attacked``, ``gamma_min``,
        ``budget_max``.

    Examples
    --------
    >>> from platoon_design import Topology, design_gains
    >>> gd = design_gains(Topology.bidirectional(6), xi=0.98 ** 0.5)
    >>> lim = spectral_limits(gd, GainAttack())
    >>> round(lim["alpha_max"], 6), round(lim["gamma_min"], 4)
    (0.019955, 1.0832)
    """
    check_type("gain_design", gain_design, GainDesign)
    check_type("attack", attack, GainAttack, allow_none=True)
    top, model, K = gain_design.topology, gain_design.model, gain_design.K
    ends = [top.lambda_min, top.lambda_max]
    rho = float(_rho_at(model, K, ends).max())
    out = {"rho_nominal": rho, "alpha_max": 1.0 - rho * rho}
    if attack is not None:
        mask = attack.target_mask(top.n)
        Kg = attack.attacked_gain(K)
        if mask.all():
            rho_a = float(_rho_at(model, Kg, ends).max())
        elif not mask.any():
            rho_a = rho
        else:
            Fd = _dense_closed_loop(gain_design, Kg, mask)
            rho_a = float(np.max(np.abs(np.linalg.eigvals(Fd))))
        out.update(
            rho_attacked=rho_a,
            gamma_min=rho_a * rho_a - 1.0,
            budget_max=budget_bound(out["alpha_max"], rho_a * rho_a - 1.0)
            if out["alpha_max"] > 0
            else 0.0,
        )
    return out


def _dense_closed_loop(gain_design, Kg, mask) -> np.ndarray:
    top, model, K = gain_design.topology, gain_design.model, gain_design.K
    n = top.n
    Kblk = np.kron(np.diag(~mask).astype(float), K) + np.kron(np.diag(mask).astype(float), Kg)
    return np.kron(np.eye(n), model.A) - np.kron(np.eye(n), model.B) @ Kblk @ np.kron(top.H, np.eye(2))


# ---------------------------------------------------------------------------- solving
_WHAT = "the triggering S-procedure LMI"


def _solve(prob: cp.Problem, solver: str, stats: dict):
    """:func:`platoon_design.lmi.solve`, retried once with more regularisation on a Clarabel failure.

    Clarabel occasionally stops at its first iteration with ``NumericalError`` on a dense
    ``4N×4N`` block that chordal decomposition cannot split (a KKT factorisation failure,
    not a property of the LMI); the retries raise the static regularisation to ``1e-7``,
    ``1e-6``, ``1e-5``. The
    statuses are bucketed exactly as in :func:`~platoon_design.lmi.solve`, and every accepted
    point is re-checked with numpy anyway.
    """
    try:
        return lmi.solve(prob, solver, what=_WHAT)
    except SolverError:
        if solver != "CLARABEL":
            raise
    t0 = time.perf_counter()
    for reg in (1e-7, 1e-6, 1e-5):
        stats["retries"] = stats.get("retries", 0) + 1
        try:
            prob.solve(solver=solver, static_regularization_constant=reg)
            break
        except cp.error.SolverError as exc:
            err = exc
    else:
        raise SolverError(f"{solver} failed while solving {_WHAT} (also with regularisation): {err}")
    dt = time.perf_counter() - t0
    if prob.status == cp.OPTIMAL:
        return True, prob.status, dt
    if prob.status == cp.OPTIMAL_INACCURATE:
        warnings.warn(f"{solver} returned {prob.status} for {_WHAT}", SolverInaccurateWarning, stacklevel=3)
        return True, prob.status, dt
    if prob.status in lmi._INFEASIBLE:
        return False, prob.status, dt
    raise SolverError(f"{solver} returned status {prob.status!r} for {_WHAT}")


# ---------------------------------------------------------------------------- the family
class _Family:
    """Block data and compiled DPP problems for one (gain design, attack, multipliers, scheme)."""

    def __init__(self, gd: GainDesign, attack, multipliers: str, scheme: str, rho, vartheta, theta, solver):
        self.gd, self.attack, self.kind, self.scheme = gd, attack, multipliers, scheme
        self.rho, self.vartheta, self.theta = rho, vartheta, theta
        self.solver = solver
        top, model = gd.topology, gd.model
        A, B, K = model.A, model.B, gd.K
        Pref = 0.5 * (gd.P + gd.P.T)
        Pref = Pref / float(np.linalg.eigvalsh(Pref)[-1])
        L = np.linalg.cholesky(Pref).T  # Pref = LᵀL
        self.L, self.Li = L, np.linalg.inv(L)
        n = top.n
        mask = None if attack is None else attack.target_mask(n)
        Kg = None if attack is None else attack.attacked_gain(K)
        self.gains = {"nom": K} if attack is None else {"nom": K, "att": Kg}
        if multipliers == "aggregated":
            if mask is not None and not mask.all() and mask.any():
                raise ValueError(
                    "targets: the aggregated certificate decouples in the eigenbasis of H only "
                    "when every follower uses the same gain; use multipliers='per_vehicle' for a "
                    "partial attack"
                )
            self.lams = np.array([top.lambda_min, top.lambda_max])
            self.m, self.nmult = 1, 1
            Hb = self.lams[:, None, None]  # (2, 1, 1)
            masks = {k: np.ones(1, bool) for k in self.gains}
            if mask is not None and not mask.any():
                self.gains["att"] = K
        else:
            self.lams = None
            self.m, self.nmult = n, n
            Hb = top.H[None]
            masks = {"nom": np.zeros(n, bool)}
            if mask is not None:
                masks["att"] = mask
        self.data = self._block_data(A, B, K, Hb, masks)

        self._problems: dict = {}

    # -- numeric block data (batched over blocks) ---------------------------------------
    def _block_data(self, A, B, K, Hb, masks):
        m = self.m
        nb = Hb.shape[0]
        Im = np.eye(m)
        IL, ILi = np.kron(Im, self.L), np.kron(Im, self.Li)
        HI = np.stack([np.kron(Hb[b], np.eye(2)) for b in range(nb)])  # (nb, 2m, 2m)
        out = {"ILi": ILi, "G0": -HI @ ILi[None], "Fd": {}, "Fe": {}}
        for key, Kk in self.gains.items():
            mk = masks[key]
            Kblk = np.kron(np.diag(~mk).astype(float), K) + np.kron(np.diag(mk).astype(float), Kk)
            BKH = (np.kron(Im, B) @ Kblk)[None] @ HI  # (nb, 2m, 2m): (I⊗B)·blockdiag(K_i)·(H⊗I)
            Fd = np.kron(Im, A)[None] - BKH
            out["Fd"][key] = IL[None] @ Fd @ ILi[None]
            out["Fe"][key] = IL[None] @ (-BKH) @ ILi[None]
        out["rows"] = np.kron(Im, np.ones((2, 1))) if self.kind == "per_vehicle" else np.ones((2, 1))
        return out

    # -- σ-dependent constants ---------------------------------------------------------
    def sigma_params(self, sigma: float) -> dict:
        if sigma > 0:
            s, wq = math.sqrt(sigma), 1.0
        elif self.scheme == "dynamic":
            s, wq = 1.0, 0.0
        else:
            s, wq = 0.0, 1.0
        return {"s": s, "s2": s * s, "wq": wq, "wqs": wq * s, "wqs2": wq * s * s, "sigma": sigma}

    def p_scale(self, sigma: float, c: float | None) -> float:
        """Factor turning ``LᵀP̃L`` into the reported ``P`` (μ weight 1 for the dynamic rule)."""
        if self.scheme == "static":
            return 1.0
        return (sigma if sigma > 0 else 1.0) / c

    # -- cvxpy problems ---------------------------------------------------------------
    def problem(self, joint: bool):
        key = bool(joint)
        if key in self._problems:
            return self._problems[key]
        d, m = self.data, self.m
        Pt = cp.Variable((2, 2), symmetric=True, name="P")
        t = cp.Variable(name="t")
        par = {k: cp.Parameter(name=k) for k in ("s", "s2", "wq", "wqs", "wqs2")}
        par["oma"] = cp.Parameter(name="one_minus_alpha")
        par["opg"] = cp.Parameter(name="one_plus_gamma")
        dyn = self.scheme == "dynamic"
        if dyn:
            par["hi_d"] = cp.Parameter(name="band_decay")
            par["hi_g"] = cp.Parameter(name="band_growth")
            c = cp.Variable(nonneg=True, name="c")
        Pb = cp.kron(np.eye(m), Pt)
        nb = d["G0"].shape[0]
        cons = [cp.trace(Pt) == 2, t <= 1, Pt >> t * np.eye(2)]
        taus = {}
        phases = ["nom", "att"] if joint else ["nom"]
        for ph in phases:
            tau = cp.Variable(self.nmult, nonneg=True, name=f"tau_{ph}")
            taus[ph] = tau
            if dyn:
                hi = par["hi_d"] if ph == "nom" else par["hi_g"]
                cons += [tau >= self.vartheta * c, tau <= hi * c]
            rate = par["oma"] if ph == "nom" else par["opg"]
            D = cp.diag(d["rows"] @ tau)
            Ee = d["ILi"].T @ D @ d["ILi"]
            for b in range(nb):
                Fd, Fe, G0 = d["Fd"][ph][b], d["Fe"][ph][b], d["G0"][b]
                GG = G0.T @ D @ G0
                a11 = Fd.T @ Pb @ Fd - rate * Pb + par["wq"] * GG
                a12 = par["s"] * (Fd.T @ Pb @ Fe) + par["wqs"] * GG
                a22 = par["s2"] * (Fe.T @ Pb @ Fe) + par["wqs2"] * GG - Ee
                M = cp.bmat([[a11, a12], [a12.T, a22]])
                cons.append(0.5 * (M + M.T) << -t * np.eye(4 * m))
        prob = cp.Problem(cp.Maximize(t), cons)
        entry = {"prob": prob, "P": Pt, "t": t, "par": par, "tau": taus, "c": c if dyn else None}
        self._problems[key] = entry
        return entry

    def solve(self, joint: bool, sigma_par: dict, alpha: float, gamma: float | None, stats: dict):
        """Maximise the margin at fixed rates; returns a solution dict or ``None`` on failure."""
        e = self.problem(joint)
        par = e["par"]
        for k in ("s", "s2", "wq", "wqs", "wqs2"):
            par[k].value = sigma_par[k]
        par["oma"].value = 1.0 - alpha
        par["opg"].value = 1.0 + (gamma if gamma is not None else 0.0)
        if self.scheme == "dynamic":
            par["hi_d"].value = self.vartheta + self.theta * (self.rho - alpha)
            par["hi_g"].value = self.vartheta + self.theta * (self.rho + (gamma or 0.0))
        stats["num_solves"] += 1
        with warnings.catch_warnings(record=True) as rec:
            warnings.simplefilter("always", SolverInaccurateWarning)
            try:
                ok, status, dt = _solve(e["prob"], self.solver, stats)
            except SolverError:
                stats["failures"] += 1
                return None
        stats["solve_time"] += dt
        stats["status"] = status
        if rec:
            stats["inaccurate"] += 1
        if not ok or e["t"].value is None:
            return None
        sol = {
            "t": float(e["t"].value),
            "P": 0.5 * (e["P"].value + e["P"].value.T),
            "tau": {k: np.atleast_1d(np.asarray(v.value, dtype=float)).copy() for k, v in e["tau"].items()},
            "c": None if e["c"] is None else float(e["c"].value),
            "inaccurate": bool(rec),
        }
        return sol

    # -- exact numpy evaluation -------------------------------------------------------
    def blocks_numeric(self, ph: str, P: np.ndarray, tau: np.ndarray, sp: dict, rate: float, lams=None):
        """Numeric ``M`` blocks (batched) for phase ``ph`` at rate factor ``rate`` (``1 − α`` or ``1 + γ``)."""
        d, m = self.data, self.m
        if lams is None:
            Fd, Fe, G0 = d["Fd"][ph], d["Fe"][ph], d["G0"]
        else:  # aggregated blocks at arbitrary eigenvalues (re-check)
            Fd, Fe, G0 = self._agg_blocks(ph, lams)
        Pb = np.kron(np.eye(m), P)
        rows = d["rows"] @ np.atleast_1d(tau)
        D = np.diag(rows)
        GG = np.swapaxes(G0, 1, 2) @ D[None] @ G0
        Ee = d["ILi"].T @ D @ d["ILi"]
        FdT = np.swapaxes(Fd, 1, 2)
        a11 = FdT @ Pb[None] @ Fd - rate * Pb[None] + sp["wq"] * GG
        a12 = sp["s"] * (FdT @ Pb[None] @ Fe) + sp["wqs"] * GG
        a22 = sp["s2"] * (np.swapaxes(Fe, 1, 2) @ Pb[None] @ Fe) + sp["wqs2"] * GG - Ee[None]
        M = np.concatenate(
            [np.concatenate([a11, a12], 2), np.concatenate([np.swapaxes(a12, 1, 2), a22], 2)], 1
        )
        return 0.5 * (M + np.swapaxes(M, 1, 2)), Pb

    def _agg_blocks(self, ph: str, lams):
        model, K = self.gd.model, self.gains[ph]
        lams = np.asarray(lams, dtype=float)
        BK = model.B @ K
        L, Li = self.L, self.Li
        Fd = L[None] @ (model.A[None] - lams[:, None, None] * BK[None]) @ Li[None]
        Fe = L[None] @ (-lams[:, None, None] * BK[None]) @ Li[None]
        G0 = -lams[:, None, None] * Li[None]
        return Fd, Fe, G0

    def exact_rate(self, ph: str, P: np.ndarray, tau: np.ndarray, sp: dict, lams=None) -> float:
        """Best ``α`` (phase ``nom``) or ``γ`` (phase ``att``) that ``(P, τ)`` certify (before bands)."""
        C, Pb = self.blocks_numeric(ph, P, tau, sp, 1.0, lams)
        h = C.shape[1] // 2
        vals = []
        for Cb in C:
            Cee = Cb[h:, h:]
            if np.linalg.eigvalsh(Cee)[-1] >= 0:
                return -math.inf if ph == "nom" else math.inf
            S = Cb[:h, :h] - Cb[:h, h:] @ np.linalg.solve(Cee, Cb[h:, :h])
            S = 0.5 * (S + S.T)
            ev = sla.eigh(S, Pb, eigvals_only=True)
            vals.append(-ev[-1] if ph == "nom" else ev[-1])
        return float(min(vals)) if ph == "nom" else float(max(vals))

    def certified_rates(self, sol: dict, sp: dict) -> tuple[float, float | None, dict]:
        """Exact ``(α, γ)`` of a solution, including the dynamic multiplier bands."""
        P = sol["P"]
        taus = dict(sol["tau"])
        info = {}
        if self.scheme == "dynamic":
            c = sol["c"]
            if c is None or c <= 0:
                return -math.inf, (math.inf if "att" in taus else None), info
            for k in taus:
                taus[k] = np.maximum(taus[k], self.vartheta * c)  # enforce the band's lower end
        alpha = self.exact_rate("nom", P, taus["nom"], sp)
        if self.scheme == "dynamic":
            alpha = min(alpha, self.rho - (taus["nom"].max() / sol["c"] - self.vartheta) / self.theta)
        gamma = None
        if "att" in taus:
            gamma = self.exact_rate("att", P, taus["att"], sp)
            if self.scheme == "dynamic":
                gamma = max(gamma, (taus["att"].max() / sol["c"] - self.vartheta) / self.theta - self.rho)
        info["taus"] = taus
        return alpha, gamma, info


# ---------------------------------------------------------------------------- result
def _arr(a):
    return None if a is None else np.asarray(a, dtype=float).tolist()


@dataclass(frozen=True, eq=False)
class Certificate:
    """A re-checked one-step certificate (see the module docstring).

    Attributes
    ----------
    sigma : float
        Trigger threshold.
    alpha, gamma : float
        Per-step decay on safe steps and growth on attacked steps (``gamma`` is ``None``
        without an attack).
    budget : float or None
        ``budget_bound(alpha, gamma)``.
    P : ndarray (2, 2)
        ``V = δᵀ(I⊗P)δ`` (``+ Σμ_i`` for the dynamic rule).
    multipliers_decay, multipliers_growth : ndarray
        S-procedure multipliers ``κ_i`` (one per follower, or one for ``"aggregated"``) for
        the reported ``P``, in original coordinates ``ζ = [δ; e]``:
        ``Fᵀ(I⊗P)F − (1 − α)·diag(I⊗P, 0) + Σ_i κ_i(σG_iᵀG_i − E_iᵀE_i) ⪯ 0`` (growth: ``K_g``,
        ``1 + γ``); for the dynamic rule ``ϑ ≤ κ_i ≤ ϑ + θ(ρ − α)`` (growth ``ρ + γ``). At
        ``σ = 0`` with the static rule ``e ≡ 0`` and ``κ_i`` weights ``|q̂_i|²`` only:
        ``F_δᵀ(I⊗P)F_δ − (1 − α)(I⊗P) + Σ_i κ_i G_{i,δ}ᵀG_{i,δ} ⪯ 0``.
    margins : dict
        Independent numpy re-check: largest eigenvalue of each LMI at the reported rates
        (relative to its norm; negative = satisfied), ``λ_min(P)``, the spectral limits.
    """

    sigma: float
    scheme: str
    multipliers: str
    alpha: float
    gamma: float | None
    budget: float | None
    P: np.ndarray
    multipliers_decay: np.ndarray = field(repr=False)
    multipliers_growth: np.ndarray | None = field(default=None, repr=False)
    mu_weight: float | None = field(default=None, repr=False)
    margins: dict = field(default_factory=dict, repr=False)
    solver_stats: lmi.SolverStats | None = field(default=None, repr=False)

    def to_dict(self) -> dict:
        return {
            "sigma": self.sigma,
            "scheme": self.scheme,
            "multipliers": self.multipliers,
            "alpha": self.alpha,
            "gamma": self.gamma,
            "budget": self.budget,
            "P": _arr(self.P),
            "multipliers_decay": _arr(self.multipliers_decay),
            "multipliers_growth": _arr(self.multipliers_growth),
            "mu_weight": self.mu_weight,
            "margins": dict(self.margins),
            "solver_stats": None if self.solver_stats is None else self.solver_stats.to_dict(),
        }

    @classmethod
    def from_dict(cls, data: dict) -> Certificate:
        d = dict(data)
        d["P"] = np.asarray(d["P"], dtype=float)
        d["multipliers_decay"] = np.asarray(d["multipliers_decay"], dtype=float)
        if d.get("multipliers_growth") is not None:
            d["multipliers_growth"] = np.asarray(d["multipliers_growth"], dtype=float)
        if d.get("solver_stats") is not None:
            d["solver_stats"] = lmi.SolverStats.from_dict(d["solver_stats"])
        return cls(**d)


# ---------------------------------------------------------------------------- searches
class _Search:
    """Bisections and scalar searches over one compiled family."""

    def __init__(self, fam: _Family, tol: float):
        self.fam, self.tol = fam, tol
        self.stats = {"num_solves": 0, "failures": 0, "inaccurate": 0, "solve_time": 0.0, "status": ""}
        lim = spectral_limits(fam.gd, fam.attack)
        self.alpha_up = lim["alpha_max"]
        if fam.scheme == "dynamic":
            self.alpha_up = min(self.alpha_up, fam.rho)
        self.gamma_lo = lim.get("gamma_min")
        self.limits = lim

    def _ok(self, sol) -> bool:
        return sol is not None and sol["t"] > _T_FEAS

    def max_alpha(self, sigma: float):
        """Largest certified ``α`` (decay LMI only). Raises when not even ``α = 0`` is certified."""
        fam, sp = self.fam, self.fam.sigma_params(sigma)
        sol = fam.solve(False, sp, 0.0, None, self.stats)
        if not self._ok(sol):
            margin = None if sol is None else sol["t"]
            raise InfeasibleDesignError(
                f"the trigger threshold sigma={sigma:.6g} admits no certified decrease of "
                f"V ({fam.scheme} rule, {fam.kind} multipliers): the S-procedure LMI is infeasible "
                f"at alpha=0 (best margin {margin if margin is None else f'{margin:.3e}'}); "
                "reduce sigma (objective='max_sigma' finds the largest certifiable one)",
                condition="trigger threshold sigma (decay certificate)",
                details={"sigma": sigma, "margin": margin, "scheme": fam.scheme, "multipliers": fam.kind},
            )
        best_a, best = fam.certified_rates(sol, sp)[0], sol
        lo, hi = max(0.0, best_a), self.alpha_up + 1e-9
        while hi - lo > self.tol * max(self.alpha_up, 1e-3):
            mid = 0.5 * (lo + hi)
            s = fam.solve(False, sp, mid, None, self.stats)
            if self._ok(s):
                a = fam.certified_rates(s, sp)[0]
                if a > best_a:
                    best_a, best = a, s
                lo = min(max(mid, a), hi)
            else:
                hi = mid
        if not best_a > 0:
            raise InfeasibleDesignError(
                f"the trigger threshold sigma={sigma:.6g} admits no certified decay rate alpha > 0 "
                f"(best {best_a:.3e})",
                condition="trigger threshold sigma (decay certificate)",
                details={"sigma": sigma, "alpha": best_a},
            )
        return best_a, best

    def min_gamma(self, sigma: float, alpha: float, rel_tol: float | None = None):
        """Smallest certified ``γ`` with decay ``α`` and one ``P``; returns ``(γ, solution)``."""
        fam, sp = self.fam, self.fam.sigma_params(sigma)
        rtol = self.tol if rel_tol is None else rel_tol
        lo = self.gamma_lo - 1e-9
        hi = max(self.gamma_lo, 0.0) + 1.0
        best = None
        while True:
            s = fam.solve(True, sp, alpha, hi, self.stats)
            if self._ok(s):
                best = s
                break
            lo = hi
            hi = 2.0 * hi + 1.0
            if hi > _GAMMA_CAP:
                raise InfeasibleDesignError(
                    f"no finite growth rate on attacked steps is certified together with decay "
                    f"alpha={alpha:.6g} at sigma={sigma:.6g} (searched gamma up to {_GAMMA_CAP:g})",
                    condition="growth certificate (attacked steps)",
                    details={"sigma": sigma, "alpha": alpha, "gamma_searched": _GAMMA_CAP},
                )
        g_best = fam.certified_rates(best, sp)[1]
        hi = max(lo, min(hi, g_best))
        while hi - lo > rtol * max(1.0, abs(hi)):
            mid = 0.5 * (lo + hi)
            s = fam.solve(True, sp, alpha, mid, self.stats)
            if self._ok(s):
                best = s
                g = fam.certified_rates(s, sp)[1]
                hi = max(lo, min(mid, g))
            else:
                lo = mid
        return hi, best

    def budget_at(self, sigma: float, alpha_star: float, rel_tol: float = 1e-4):
        """Maximise ``budget_bound(α, γ_min(α))`` over ``α ∈ (0, α*]``."""
        fam, sp = self.fam, self.fam.sigma_params(sigma)
        cache: dict = {}

        def evaluate(a):
            if a not in cache:
                try:
                    _, s = self.min_gamma(sigma, a, rel_tol)
                except InfeasibleDesignError:
                    cache[a] = (0.0, None)
                    return cache[a]
                aa, gg, _ = fam.certified_rates(s, sp)
                cache[a] = (budget_bound(aa, gg) if aa > 0 else 0.0, s)
            return cache[a]

        grid = alpha_star * np.array([0.1, 0.3, 0.5, 0.65, 0.8, 0.9, 0.96, 0.99, 1.0 - _DECAY_SLACK])
        vals = [evaluate(float(a))[0] for a in grid]
        k = int(np.argmax(vals))
        lo_b = grid[max(k - 1, 0)]
        hi_b = grid[min(k + 1, len(grid) - 1)]
        if hi_b > lo_b:
            minimize_scalar(
                lambda a: -evaluate(float(a))[0], bounds=(lo_b, hi_b), method="bounded",
                options={"xatol": 1e-3 * alpha_star, "maxiter": 12},
            )
        a_best = max(cache, key=lambda a: cache[a][0])
        r, s = cache[a_best]
        if s is not None:  # polish the winner with the full tolerance
            try:
                _, s2 = self.min_gamma(sigma, a_best)
                aa, gg, _ = fam.certified_rates(s2, sp)
                r2 = budget_bound(aa, gg) if aa > 0 else 0.0
                if r2 >= r:
                    r, s = r2, s2
            except InfeasibleDesignError:
                pass
        if s is None:
            raise InfeasibleDesignError(
                f"no decay/growth pair is certified at sigma={sigma:.6g}",
                condition="growth certificate (attacked steps)",
                details={"sigma": sigma},
            )
        return r, s

    def feasible_budget(self, sigma: float, r_req: float):
        """A solution with ``budget ≥ r_req`` at ``σ`` (joint LMI at ``γ_allow(α)``), or ``None``."""
        fam, sp = self.fam, self.fam.sigma_params(sigma)

        def g_allow(a):
            la = -math.log1p(-a)
            return math.expm1(la * (1.0 - r_req) / r_req)

        found: list = []

        def margin(a):
            if found:
                return 0.0
            s = fam.solve(True, sp, a, g_allow(a), self.stats)
            if self._ok(s):
                aa, gg, _ = fam.certified_rates(s, sp)
                if aa > 0 and budget_bound(aa, gg) >= r_req * (1 - 1e-9):
                    found.append(s)
            return -(s["t"] if s is not None else -1.0)

        up = self.alpha_up
        for f in (0.5, 0.8, 0.3, 0.95, 0.65, 0.1, 0.99):
            margin(f * up)
            if found:
                return found[0]
        minimize_scalar(margin, bounds=(1e-3 * up, up * (1 - 1e-6)), method="bounded",
                        options={"xatol": 1e-4 * up, "maxiter": 14})
        return found[0] if found else None


def _rel_max_eig(M: np.ndarray) -> float:
    """Sign-exact, scale-aware largest eigenvalue of each symmetric block (max over blocks).

    Each block is first equilibrated by the congruence ``D M D`` with ``D = diag(|M_ii|^(-1/2))``
    (Sylvester's law of inertia: the sign of every eigenvalue is unchanged), so that blocks of
    very different magnitude (a large multiplier next to a small ``P``) do not hide the sign
    of the largest eigenvalue in rounding; the value is then relative to the spectral norm.
    """
    d = np.abs(np.diagonal(M, axis1=1, axis2=2))
    d = np.where(d > 0, 1.0 / np.sqrt(np.where(d > 0, d, 1.0)), 1.0)
    Ms = d[:, :, None] * M * d[:, None, :]
    ev = np.linalg.eigvalsh(Ms)
    nrm = np.abs(ev).max(axis=1)
    return float((ev[:, -1] / nrm).max())


def _stats(search: _Search, solver: str, t0: float) -> lmi.SolverStats:
    st = search.stats
    status = st["status"] or "n/a"
    if st["failures"]:
        status += f" ({st['failures']} solver failures treated as not certified)"
    return lmi.SolverStats(solver, status, st["num_solves"], time.perf_counter() - t0)


def _finish(fam: _Family, search: _Search, sigma: float, sol: dict, solver: str, t0: float) -> Certificate:
    """Exact rates from a solution, numpy re-check, and the Certificate."""
    sp = fam.sigma_params(sigma)
    alpha, gamma, info = fam.certified_rates(sol, sp)
    taus = info["taus"]
    if not alpha > 0:
        raise InfeasibleDesignError(
            f"re-check: the returned certificate gives alpha={alpha:.3e} <= 0",
            condition="decay certificate re-check",
            details={"sigma": sigma, "alpha": alpha},
        )
    # report slightly inside the exact rates and re-check the LMIs there with eigvalsh
    a_rep = alpha - 1e-8 * max(1.0, abs(alpha))
    g_rep = None if gamma is None else gamma + 1e-8 * max(1.0, abs(gamma))
    margins = {}
    Md, _ = fam.blocks_numeric("nom", sol["P"], taus["nom"], sp, 1.0 - a_rep)
    margins["decay_lmi_max_eig"] = _rel_max_eig(Md)
    if gamma is not None:
        Mg, _ = fam.blocks_numeric("att", sol["P"], taus["att"], sp, 1.0 + g_rep)
        margins["growth_lmi_max_eig"] = _rel_max_eig(Mg)
    margins["P_tilde_min_eig"] = float(np.linalg.eigvalsh(sol["P"])[0])
    margins["solver_margin_t"] = sol["t"]
    margins["alpha_spectral_bound"] = search.limits["alpha_max"]
    if gamma is not None:
        margins["gamma_spectral_bound"] = search.limits["gamma_min"]
    bad = [k for k in ("decay_lmi_max_eig", "growth_lmi_max_eig") if k in margins and margins[k] >= 0]
    if bad or margins["P_tilde_min_eig"] <= 0:
        raise InfeasibleDesignError(
            f"numpy re-check of the certificate failed: {bad or 'P not positive definite'} "
            f"({ {k: margins[k] for k in bad} })",
            condition="certificate re-check",
            details=margins,
        )
    if a_rep > search.limits["alpha_max"] + 1e-9 or (
        gamma is not None and g_rep < search.limits["gamma_min"] - 1e-9
    ):
        raise InfeasibleDesignError(  # pragma: no cover - would be a bug
            "the certificate violates the spectral limits (alpha <= 1 - rho^2, gamma >= rho_g^2 - 1)",
            condition="spectral limits",
            details=margins,
        )
    c = sol["c"]
    ps = fam.p_scale(sigma, c)
    P = ps * (fam.L.T @ sol["P"] @ fam.L)
    P = 0.5 * (P + P.T)
    # multipliers κ_i of (σ|q̂_i|² − |e_i|²) for the reported P (see Certificate)
    kap = ps / (sigma if sigma > 0 else 1.0)
    kap_d = kap * taus["nom"]
    kap_g = None if "att" not in taus else kap * taus["att"]
    if search.stats["inaccurate"] and sol.get("inaccurate"):
        warnings.warn(
            "the accepted triggering certificate came from an inaccurate solve; it was re-checked "
            "with numpy eigenvalues",
            SolverInaccurateWarning,
            stacklevel=3,
        )
    return Certificate(
        sigma=float(sigma), scheme=fam.scheme, multipliers=fam.kind, alpha=float(a_rep),
        gamma=None if g_rep is None else float(g_rep),
        budget=None if g_rep is None else budget_bound(a_rep, g_rep),
        P=P, multipliers_decay=kap_d,
        multipliers_growth=kap_g,
        mu_weight=None if fam.scheme == "static" else 1.0,
        margins=margins, solver_stats=_stats(search, solver, t0),
    )


def certify(
    gain_design: GainDesign,
    *,
    sigma: float | None = 0.0,
    attack: GainAttack | None = None,
    scheme: str = "static",
    multipliers: str = "auto",
    objective: str = "max_decay",
    required_budget: float | None = None,
    rho: float | None = None,
    vartheta: float | None = None,
    theta: float | None = None,
    solver: str = "CLARABEL",
    tol: float = 1e-6,
) -> Certificate:
    r"""Certify decay, growth and the attack budget of an event-triggered platoon.

    Parameters
    ----------
    gain_design : GainDesign
        Gain ``K`` and topology (its ``P`` only fixes the coordinates of the LMI).
    sigma : float or None
        Trigger threshold ``σ ≥ 0``; ``None`` only with ``objective="max_sigma"``.
    attack : GainAttack or None
        Attacked gain; ``None`` certifies the decay only.
    scheme : {"static", "dynamic"}
    multipliers : {"auto", "per_vehicle", "aggregated"}
        ``"auto"``: per-vehicle for a partial attack, or up to :data:`PER_VEHICLE_MAX`
        followers when the topology's bandwidth is at most :data:`PER_VEHICLE_BANDWIDTH`;
        aggregated otherwise. The aggregated variant is more conservative (module docstring),
        scales to any ``N``, and on every example in the tests agrees with the per-vehicle one
        to about ``10⁻⁶`` (relative).
    objective : {"max_decay", "max_budget", "max_sigma"}
        ``"max_decay"``: largest ``α``, then the smallest ``γ`` among certificates within a
        relative ``10⁻³`` of it. ``"max_budget"``: maximise ``budget_bound(α, γ)`` over the
        ``α``–``γ`` trade-off at this ``σ`` (grid, then bounded scalar search).
        ``"max_sigma"``: largest ``σ`` (bisection in ``log σ``, relative ``10⁻³``) whose
        certificate meets ``required_budget``. Certified rates and budget are monotone in
        ``σ`` (the trigger set grows with ``σ``, and the S-procedure matrix is non-decreasing in
        ``σ`` for fixed multipliers), which makes the bisection valid and ``σ = 0`` the optimum
        of the first two objectives.
    required_budget : float, optional
        Required affected fraction ``r = τ₀ + Δ*f₀`` for ``"max_sigma"``.
    rho, vartheta, theta : float
        Dynamic rule parameters (required for ``scheme="dynamic"``).
    solver : str
        cvxpy solver (default Clarabel).
    tol : float
        Tolerance of the bisections: on ``α`` relative to its spectral limit ``1 − ρ²``, on
        ``γ`` relative to ``max(1, γ)``.

    Returns
    -------
    Certificate

    Raises
    ------
    InfeasibleDesignError
        No decay certificate at ``σ`` (condition ``"trigger threshold sigma (decay
        certificate)"``), no finite growth bound, or the required budget is not certified even
        at ``σ = 0``.
    ValueError, TypeError
        Bad input.

    Examples
    --------
    >>> from platoon_design import Topology, design_gains
    >>> gd = design_gains(Topology.bidirectional(6), xi=0.98 ** 0.5)
    >>> c = certify(gd, sigma=0.0, multipliers="aggregated")
    >>> round(c.alpha, 4)
    0.02
    """
    t0 = time.perf_counter()
    check_type("gain_design", gain_design, GainDesign)
    check_type("attack", attack, GainAttack, allow_none=True)
    scheme = check_choice("scheme", scheme, ("static", "dynamic"))
    multipliers = check_choice("multipliers", multipliers, ("auto", "per_vehicle", "aggregated"))
    objective = check_choice("objective", objective, ("max_decay", "max_budget", "max_sigma"))
    tol = check_real("tol", tol, low=0.0, low_open=True)
    solver = lmi.check_solver(solver)
    n = gain_design.topology.n
    mask = None if attack is None else attack.target_mask(n)  # unknown vehicles -> ValueError
    if objective == "max_sigma":
        if sigma is not None:
            raise ValueError("sigma must be None with objective='max_sigma' (sigma is the result)")
        if required_budget is None:
            raise ValueError("objective='max_sigma' needs required_budget (or budget=, delta_star=)")
        required_budget = check_real("required_budget", required_budget, low=0.0, high=1.0,
                                     low_open=True, high_open=True)
        if attack is None:
            raise ValueError("objective='max_sigma' with a required budget needs an attack")
    else:
        sigma = check_real("sigma", 0.0 if sigma is None else sigma, low=0.0)
        if required_budget is not None:
            raise ValueError("required_budget applies to objective='max_sigma' only")
    if objective == "max_budget" and attack is None:
        raise ValueError("objective='max_budget' needs an attack (the budget trades alpha against gamma)")
    if scheme == "dynamic":
        rho = check_real("rho", rho, low=0.0, high=1.0, low_open=True, high_open=True)
        vartheta = check_real("vartheta", vartheta, low=0.0, high=1.0, low_open=True, high_open=True)
        if rho + vartheta >= 1:
            raise ValueError(f"rho + vartheta must be < 1 ((58)), got {rho} + {vartheta} = {rho + vartheta}")
        theta = check_real("theta", theta, low=0.0, low_open=True)
        if 1 - rho - vartheta / theta < 0:
            raise ValueError(
                "theta: the dynamic variable mu stays non-negative only if 1 - rho - vartheta/theta "
                f">= 0 (corrected (59)-(60)); got {1 - rho - vartheta / theta:.6g}"
            )
    else:
        for name, v in (("rho", rho), ("vartheta", vartheta), ("theta", theta)):
            if v is not None:
                raise ValueError(f"{name} applies to scheme='dynamic' only")
    if multipliers == "auto":
        multipliers = _auto_multipliers(gain_design.topology, mask)

    fam = _Family(gain_design, attack, multipliers, scheme, rho, vartheta, theta, solver)
    search = _Search(fam, tol)

    if objective == "max_decay":
        alpha, sol = search.max_alpha(sigma)
        if attack is not None:
            a_t = alpha * (1 - _DECAY_SLACK)
            _, sol = search.min_gamma(sigma, a_t)
        return _finish(fam, search, sigma, sol, solver, t0)
    if objective == "max_budget":
        alpha, _ = search.max_alpha(sigma)
        _, sol = search.budget_at(sigma, alpha)
        return _finish(fam, search, sigma, sol, solver, t0)
    # max_sigma
    sol0 = search.feasible_budget(0.0, required_budget)
    if sol0 is None:
        best = None
        try:
            a0, _ = search.max_alpha(0.0)
            best, _ = search.budget_at(0.0, a0)
        except InfeasibleDesignError:
            pass
        raise InfeasibleDesignError(
            f"the required budget r={required_budget:.6g} is not certified even at sigma=0 "
            f"(best certified budget {best if best is None else f'{best:.6g}'}; the one-step "
            f"quadratic limit is {search.limits.get('budget_max', float('nan')):.6g})",
            condition="required budget (affected fraction r = tau0 + delta_star*f0)",
            details={"required": required_budget, "best_at_sigma0": best,
                     "limit": search.limits.get("budget_max")},
        )

    def feas(sig):
        return search.feasible_budget(sig, required_budget)

    lo_sig, lo_sol = 0.0, sol0
    hi_sig = None
    sig = 1e-6
    s = feas(sig)
    if s is not None:
        lo_sig, lo_sol = sig, s
        while hi_sig is None:
            sig *= 10.0
            if sig > 1e4:
                raise InfeasibleDesignError(  # pragma: no cover - decay fails long before
                    "sigma search did not terminate", condition="max_sigma search")
            s = feas(sig)
            if s is None:
                hi_sig = sig
            else:
                lo_sig, lo_sol = sig, s
    else:
        hi_sig = sig
        while lo_sig == 0.0 and sig > 1e-14:
            sig /= 10.0
            s = feas(sig)
            if s is not None:
                lo_sig, lo_sol = sig, s
            else:
                hi_sig = sig
    if lo_sig > 0:
        while hi_sig / lo_sig > 1 + 1e-3:
            mid = math.sqrt(lo_sig * hi_sig)
            s = feas(mid)
            if s is not None:
                lo_sig, lo_sol = mid, s
            else:
                hi_sig = mid
    return _finish(fam, search, lo_sig, lo_sol, solver, t0)


def recheck(
    certificate: Certificate,
    gain_design: GainDesign,
    attack: GainAttack | None = None,
    *,
    eigenvalues: str = "all",
    rho: float | None = None,
    vartheta: float | None = None,
    theta: float | None = None,
) -> dict:
    """Re-check an aggregated certificate at every eigenvalue of ``H`` (or the extremes).

    Rebuilds the ``4×4`` blocks ``M(λ)`` with numpy for ``λ`` in ``Topology.eigenvalues``
    (banded solver) and returns the largest eigenvalue over all blocks (negative = holds).
    Per-vehicle certificates are re-checked on the full ``4N×4N`` matrix.

    Parameters
    ----------
    certificate : Certificate
        From :func:`certify`.
    gain_design : GainDesign
        The design it was computed for.
    attack : GainAttack, optional
        The attack it was computed for (``None``: decay only).
    eigenvalues : {"all", "extremes"}
        Aggregated certificates: every eigenvalue of ``H`` or only ``λ_min``, ``λ_max``.
    rho, vartheta, theta : float, optional
        Dynamic rule parameters (not needed for the matrices; accepted for symmetry).

    Returns
    -------
    dict
        ``decay_max_eig`` and (with an attack) ``growth_max_eig``, each relative to the block
        norms, and ``num_blocks``.
    """
    check_type("certificate", certificate, Certificate)
    eigenvalues = check_choice("eigenvalues", eigenvalues, ("all", "extremes"))
    fam = _Family(gain_design, attack, certificate.multipliers, certificate.scheme, rho, vartheta, theta,
                  "CLARABEL")
    sp = fam.sigma_params(certificate.sigma)
    Pt = fam.Li.T @ certificate.P @ fam.Li
    w = certificate.sigma if certificate.sigma > 0 else 1.0  # κ -> multipliers of the scaled LMI
    lams = None
    if certificate.multipliers == "aggregated" and eigenvalues == "all":
        lams = np.asarray(gain_design.topology.eigenvalues, dtype=float)
    out = {}
    Md, _ = fam.blocks_numeric("nom", Pt, w * certificate.multipliers_decay, sp, 1.0 - certificate.alpha, lams)
    out["decay_max_eig"] = _rel_max_eig(Md)
    if attack is not None and certificate.gamma is not None:
        Mg, _ = fam.blocks_numeric("att", Pt, w * certificate.multipliers_growth, sp, 1.0 + certificate.gamma, lams)
        out["growth_max_eig"] = _rel_max_eig(Mg)
    out["num_blocks"] = int(Md.shape[0])
    return out


def largest_sigma(
    gain_design: GainDesign,
    *,
    scheme: str = "static",
    multipliers: str = "auto",
    rho: float | None = None,
    vartheta: float | None = None,
    theta: float | None = None,
    solver: str = "CLARABEL",
    rtol: float = 1e-3,
) -> float:
    """Largest ``σ`` at which a decay certificate (``α > 0``) exists, by bisection in ``log σ``.

    Valid because the certified decay is non-increasing in ``σ`` (see :func:`certify`).

    Parameters
    ----------
    gain_design : GainDesign
    scheme : {"static", "dynamic"}
    multipliers : {"auto", "per_vehicle", "aggregated"}
    rho, vartheta, theta : float, optional
        Dynamic rule parameters (``scheme="dynamic"``).
    solver : str
    rtol : float
        Relative precision of the bisection.

    Returns
    -------
    float
        ``0.0`` when no ``σ ≥ 10⁻¹⁴`` is certified.

    Examples
    --------
    >>> from platoon_design import Topology, design_gains
    >>> gd = design_gains(Topology.bidirectional(6), xi=0.98 ** 0.5)
    >>> s = largest_sigma(gd, multipliers="aggregated")
    >>> 1e-6 < s < 1e-5
    True
    """
    check_type("gain_design", gain_design, GainDesign)
    scheme = check_choice("scheme", scheme, ("static", "dynamic"))
    multipliers = check_choice("multipliers", multipliers, ("auto", "per_vehicle", "aggregated"))
    rtol = check_real("rtol", rtol, low=0.0, low_open=True)
    solver = lmi.check_solver(solver)
    if multipliers == "auto":
        multipliers = _auto_multipliers(gain_design.topology, None)
    if scheme == "dynamic":
        rho = check_real("rho", rho, low=0.0, high=1.0, low_open=True, high_open=True)
        vartheta = check_real("vartheta", vartheta, low=0.0, high=1.0, low_open=True, high_open=True)
        theta = check_real("theta", theta, low=0.0, low_open=True)
    fam = _Family(gain_design, None, multipliers, scheme, rho, vartheta, theta, solver)
    search = _Search(fam, 1e-7)

    def ok(sig):
        sol = fam.solve(False, fam.sigma_params(sig), 0.0, None, search.stats)
        return search._ok(sol) and fam.certified_rates(sol, fam.sigma_params(sig))[0] > 0

    sig = 1e-6
    if ok(sig):
        lo = sig
        while ok(sig * 10.0) and sig < 1e3:
            sig *= 10.0
            lo = sig
        hi = lo * 10.0
    else:
        hi = sig
        lo = 0.0
        while sig > 1e-14:
            sig /= 10.0
            if ok(sig):
                lo = sig
                break
            hi = sig
        if lo == 0.0:
            return 0.0
    while hi / lo > 1 + rtol:
        mid = math.sqrt(lo * hi)
        if ok(mid):
            lo = mid
        else:
            hi = mid
    return float(lo)
