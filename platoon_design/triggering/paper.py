r"""The paper's triggering design (Section III), implemented as published and flagged.

**As published; the derivation is not sound.** Every figure computed here is what the
paper's formulas give under the reading stated below; none of them is a certificate. Use
:mod:`platoon_design.triggering.certificates` (``certificate="lmi"``) for rigorous rates.

Reading of (22)–(24)
--------------------
The paper's ``W``, ``W_1``, ``W_2`` are scalars (``W = w·I`` in (14), ``W = W_1 + W_2``,
``0 < W_1 < w``), ``τ_min``/``τ_max`` are eigenvalue/norm operators, ``I_N`` acting on
2-vectors is ``I_2`` and ``λ_N`` in (26)–(27) is ``λ_max(H)``:

* ``s1 = W_1 λ_min(H⁻²) = W_1 / λ_max(H)²``;
* ``s2 = ‖(I⊗BK)ᵀ(I⊗P)(I⊗A − H⊗BK) − W_1(H⁻¹⊗I_2)‖₂`` (spectral norm);
* ``s3 = λ_max(sym[(H⊗BK)ᵀ(I⊗P)(2I⊗A − H⊗BK)]) − W_1``.

With the nominal gain (16), ``BᵀPA ∝ K`` makes both matrices symmetric, so the
min/max-of-a-nonsymmetric-matrix question is moot; with the attacked gain ``K_g`` of (20) the
matrix of ``s̃2`` is not symmetric and its spectral norm is used. When every follower uses the
same gain, both are evaluated block by block in the eigenbasis of ``H`` (all eigenvalues,
banded solver); a partial attack uses the dense ``2N×2N`` matrices.

Formulas
--------
* threshold (21): ``σ = ∂(s1 − s2β)β / (s2 + s3β)`` with ``0 < ∂ < 1`` and ``0 < β < s1/s2``;
  the ``β`` maximising ``σ`` solves ``s3β² + 2s2β − s1 = 0``, i.e.
  ``β* = s1 / (s2 + √(s2² + s1 s3))`` (:func:`beta_for_max_sigma`);
* (26) ``α̃ = [(1 − ∂)(s1 − βs2)(λ_N⁻¹ − √σ)⁻² + W_2] / λ_max(P)``;
* (27) ``γ̃ = −[(1 − ∂)(s1 − βs̃2)(λ_N⁻¹ − √σ̃)⁻² + W_2] / λ_max(P)`` with ``s̃2, s̃3`` and
  ``σ̃ = ∂(s1 − s̃2β)β/(s̃2 + s̃3β)`` evaluated with ``K_g`` (undefined — ``nan`` — when
  ``σ̃ < 0``);
* Theorem 1, (25): ``τ₀ + Δ*f₀ < α̃/(α̃ + γ̃)``;
* Theorem 2: (58) ``θ > (1 − ϑ)/ρ``, ``ϑ + ρ < 1``, ``ϑ < θρ``; (61) ``s2/β + s3 > ϑ``;
  (62) as printed ``−θρ + ϑ > s2/β + s3`` (never true together with (58)'s ``ϑ < θρ``),
  corrected ``θρ + ϑ > s2/β + s3``; the ``V₂ = Σμ_i`` rate of (70) is
  ``α₂ = ρ − (s2/β + s3 − ϑ)/θ``; (63) as printed ``Γ̃ = min{α̃, α₁}`` (and ``α₁ = α̃`` by
  (70)–(71)), corrected ``Γ̃ = min{α₁, α₂}``; (64) ``τ₀ + Δ*f₀ < Γ̃/(Γ̃ + γ̃)``;
  (59)–(60) as printed use ``θ/ϑ``, corrected ``μ_i(t+1) ≥ (1 − ρ − ϑ/θ) μ_i(t)``.

Why the derivation is not sound (:data:`PAPER_FLAWS`)
-----------------------------------------------------
1. Theorem 1 substitutes an *upper* bound of ``‖q̂‖`` (40) into the negative term
   ``−(1 − ∂)(s1 − βs2)‖q̂‖²`` of (33); a lower bound is needed. A valid one is
   ``‖q̂‖ ≥ λ₁‖δ‖/(1 + λ₁√σ)`` (from ``‖e‖ ≤ √σ‖q̂‖``); :func:`alpha_corrected` uses it
   (or drop the term: ``α = W_2/λ_max(P)``).
2. The attacked phase (48) assumes ``(A − λBK_g)ᵀP(A − λBK_g) − P ⪯ −W̃``, false whenever
   ``K_g`` destabilises a mode (on the paper's example: ``λ₅, λ₆`` at ``k_v = 3.25``); a growth
   bound divides by ``λ_min(P)``, not ``λ_max(P)``, and (49)'s exponent has the wrong sign.
3. Theorem 2: (59)–(60) should read ``ϑ/θ``; (62) should read ``θρ + ϑ > s2/β + s3``;
   ``Γ̃ = min{α₁, α₂}``.
4. Continuous-time exponentials are used for a discrete-time system; the exact discrete-time
   budget is ``r < ln(1/(1−α)) / (ln(1/(1−α)) + ln(1+γ))`` with per-step rates.

Consequences on the paper's example (BD, N = 6, ``ξ² = 0.98``, ``W = I``, ``∂ = 0.01``):
``s1 ≈ 0.07``, ``s2 ≈ 9.8·10³``, ``s3 ≈ 2.0·10⁴``, so ``σ ≤ 1.3·10⁻¹³`` for every admissible
``β`` and ``W_1`` (the scheme as designed broadcasts every step), ``α̃ ≤ 5·10⁻⁵`` per step,
``γ̃ < 0`` and ``α̃/(α̃ + γ̃) > 1``: the published ``α̃``, ``γ̃``, ratios and ``Γ̃`` cannot be
obtained from (21)–(27).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize_scalar

from .. import _serial
from .._checks import check_choice, check_real, check_type
from ..attacks import GainAttack
from ..gains.synthesis import GainDesign
from .paper_formulas import (  # the paper's formulas, re-exported here
    _blocks,
    _cond,
    _scalar_w,
    alpha_corrected,
    alpha_tilde,
    beta_for_max_sigma,
    dynamic_conditions,
    gamma_tilde,
    s_values,
    threshold,
)

__all__ = [
    "PAPER_CAVEAT",
    "PAPER_FLAWS",
    "PaperFigures",
    "alpha_corrected",
    "alpha_tilde",
    "beta_for_max_sigma",
    "dynamic_conditions",
    "gamma_tilde",
    "paper_figures",
    "s_values",
    "threshold",
]

#: The flag every paper-faithful result carries.
PAPER_CAVEAT = "as published; the derivation is not sound"

#: Why (see the module docstring).
PAPER_FLAWS: tuple[str, ...] = (
    "Theorem 1 substitutes an upper bound of ||q̂|| (40) into the negative term "
    "-(1-∂)(s1-βs2)||q̂||² of (33); a lower bound is needed (valid: ||q̂|| >= "
    "λ1||δ||/(1+λ1√σ), or drop the term, α = W2/λmax(P))",
    "the attacked phase (48) assumes (A-λBK_g)ᵀP(A-λBK_g) - P <= -W̃, false when K_g "
    "destabilises a mode; a growth bound divides by λmin(P), not λmax(P), and (49)'s "
    "exponent has the wrong sign",
    "Theorem 2: (59)-(60) should read ϑ/θ; (62) should read θρ + ϑ > s2/β + s3; Γ̃ = min{α1, α2}",
    "continuous-time exponentials are used for a discrete-time system; the exact discrete-time "
    "budget is r < ln(1/(1-α)) / (ln(1/(1-α)) + ln(1+γ))",
)


# ---------------------------------------------------------------------------- the design
def _ratio(a: float, g: float) -> float:
    """(25)/(64) as printed: ``a/(a + g)`` (``nan`` when undefined)."""
    if not (math.isfinite(a) and math.isfinite(g)) or a + g == 0:
        return math.nan
    return a / (a + g)


@dataclass(frozen=True)
class PaperFigures(_serial.Record):
    """Every number of the paper's triggering design, computed from its formulas.

    ``sound`` is always ``False`` and ``caveat`` says why; see the module docstring.

    Attributes
    ----------
    sigma : float
        The threshold (21).
    alpha_tilde, gamma_tilde : float
        (26) and (27) per step as published (``gamma_tilde`` is negative whenever defined).
    ratio : float
        Theorem 1's bound ``α̃/(α̃ + γ̃)`` of (25) (static) or Theorem 2's ``Γ̃/(Γ̃ + γ̃)`` of
        (64) (dynamic, printed ``Γ̃``).
    alpha_corrected : float
        Theorem 1's decay with the valid lower bound of ``‖q̂‖`` (see :func:`alpha_corrected`);
        valid only if ``lyapunov_margin <= 0``.
    conditions : dict
        (43) and, for the dynamic rule, (58)–(62) as printed and corrected.
    """

    scheme: str
    partial: float
    W: float
    W1: float
    W2: float
    beta: float
    beta_bound: float
    s1: float
    s2: float
    s3: float
    s2_attacked: float | None
    s3_attacked: float | None
    sigma: float
    sigma_attacked: float | None
    alpha_tilde: float
    gamma_tilde: float | None
    ratio: float | None
    alpha_corrected: float
    lyapunov_margin: float
    rho: float | None = None
    vartheta: float | None = None
    theta: float | None = None
    mu0: float | None = None
    alpha1: float | None = None
    alpha2: float | None = None
    Gamma_printed: float | None = None
    Gamma_corrected: float | None = None
    ratio_corrected: float | None = None
    conditions: dict = field(default_factory=dict)
    sound: bool = False
    caveat: str = (
        PAPER_CAVEAT + ": " + "; ".join(f"({i + 1}) {f}" for i, f in enumerate(PAPER_FLAWS))
    )

    def to_dict(self) -> dict:
        return _serial.to_dict(self, nan_to_none=True)


def paper_figures(
    gain_design: GainDesign,
    *,
    scheme: str = "static",
    attack=None,
    objective: str = "max_sigma",
    partial: float = 0.01,
    W1: float | None = None,
    beta: float | None = None,
    rho: float = 0.1,
    vartheta: float = 0.6,
    theta: float = 90.0,
    mu0: float = 20.0,
) -> PaperFigures:
    """Evaluate the paper's design (21)–(27), (58)–(64) and choose ``W_1``/``β`` by scalar search.

    Parameters
    ----------
    gain_design : GainDesign
        A Riccati design (``W = w·I``).
    scheme : {"static", "dynamic"}
    attack : GainAttack, optional
        For ``s̃2, s̃3`` and ``γ̃``; ``None`` skips the attacked quantities.
    objective : {"max_sigma", "max_decay", "max_budget"}
        What ``W_1`` and ``β`` maximise when not given: the threshold (21), ``α̃`` (26) or the
        printed ratio (25)/(64). ``β`` for ``"max_sigma"`` is :func:`beta_for_max_sigma`;
        otherwise a bounded scalar search over ``(0, s1/s2)``; ``W_1`` by bounded scalar
        search over ``(0, w)``. The optima of the paper's formulas sit at the ends of these
        open intervals (e.g. ``W_1 → w`` for ``"max_sigma"``, ``β, W_1 → 0`` for
        ``"max_decay"``); the search stops ``10⁻⁶`` inside.
    partial : float
        ``∂`` of (21), ``0 < ∂ < 1``.
    W1, beta : float, optional
        Fix the split / Young parameter. ``beta`` must satisfy ``0 < β < s1/s2``.
    rho, vartheta, theta, mu0 : float
        Dynamic rule (56)–(57); defaults are the paper's Example 1, Case 2.

    Returns
    -------
    PaperFigures

    Raises
    ------
    ValueError
        ``partial``, ``W1`` or ``beta`` out of range, ``ρ + ϑ >= 1``, or a gain design without
        a scalar ``W``.

    Examples
    --------
    >>> from platoon_design import Topology, design_gains
    >>> gd = design_gains(Topology.bidirectional(6), xi=0.98 ** 0.5)
    >>> f = paper_figures(gd, W1=0.5)
    >>> f.sound, f.sigma < 1e-12
    (False, True)
    """
    check_type("gain_design", gain_design, GainDesign)
    scheme = check_choice("scheme", scheme, ("static", "dynamic"))
    objective = check_choice("objective", objective, ("max_sigma", "max_decay", "max_budget"))
    check_type("attack", attack, GainAttack, allow_none=True)
    partial = check_real("partial", partial, low=0.0, high=1.0, low_open=True, high_open=True)
    w = _scalar_w(gain_design)
    if W1 is not None:
        W1 = check_real("W1", W1, low=0.0, high=w, low_open=True, high_open=True)
    if beta is not None:
        beta = check_real("beta", beta, low=0.0, low_open=True)
    if scheme == "dynamic":
        rho = check_real("rho", rho, low=0.0, high=1.0, low_open=True, high_open=True)
        vartheta = check_real(
            "vartheta", vartheta, low=0.0, high=1.0, low_open=True, high_open=True
        )
        if rho + vartheta >= 1:
            raise ValueError(
                f"rho + vartheta must be < 1 ((58)), got {rho} + {vartheta} = {rho + vartheta}"
            )
        theta = check_real("theta", theta, low=0.0, low_open=True)
        mu0 = check_real("mu0", mu0, low=0.0, low_open=True)

    ev = _PaperEval(gain_design, attack, objective, partial, w, beta)
    if W1 is None:
        res = minimize_scalar(
            lambda x: ev.score(x * w, ev.best_beta(x * w)),
            bounds=(1e-6, 1 - 1e-6),
            method="bounded",
            options={"xatol": 1e-9},
        )
        W1 = float(res.x) * w
    beta_v = ev.best_beta(W1)
    s1, s2, s3, bound, beta_v, W2, at, gt, s2a, s3a = ev.figures(W1, beta_v)
    if not 0 < beta_v < bound:
        raise ValueError(f"beta must satisfy 0 < beta < s1/s2 = {bound:.6g}, got {beta_v}")
    sig = threshold(s1, s2, s3, beta_v, partial)
    sig_a = None if s2a is None else threshold(s1, s2a, s3a, beta_v, partial)
    conditions = {"(43) s1 - beta*s2 > 0": _cond(s1 - beta_v * s2, 0.0, ">")}
    if s2a is not None:
        conditions["(43) attacked: s1 - beta*s2~ > 0"] = _cond(s1 - beta_v * s2a, 0.0, ">")
    kw: dict = {}
    ratio = None if gt is None else _ratio(at, gt)
    if scheme == "dynamic":
        kw, ratio = _dynamic_figures(
            s1, s2, s3, beta_v, at, gt, conditions, rho, vartheta, theta, mu0
        )
    top = gain_design.topology
    return PaperFigures(
        scheme=scheme,
        partial=partial,
        W=w,
        W1=W1,
        W2=W2,
        beta=beta_v,
        beta_bound=bound,
        s1=s1,
        s2=s2,
        s3=s3,
        s2_attacked=s2a,
        s3_attacked=s3a,
        sigma=sig,
        sigma_attacked=sig_a,
        alpha_tilde=at,
        gamma_tilde=gt,
        ratio=ratio,
        alpha_corrected=alpha_corrected(s1, s2, s3, beta_v, partial, W2, top.lambda_min, ev.lamP),
        lyapunov_margin=_lyapunov_margin_29(gain_design, w),
        conditions=conditions,
        **kw,
    )


class _PaperEval:
    """The paper's figures as functions of ``W_1`` and ``β`` (the scalar searches' objective)."""

    def __init__(self, gain_design, attack, objective, partial, w, beta):
        self.gd, self.attack, self.objective = gain_design, attack, objective
        self.partial, self.w, self.beta = partial, w, beta
        top = gain_design.topology
        self.lamN = top.lambda_max
        self.lamP = float(np.linalg.eigvalsh(gain_design.P)[-1])
        self.Kg = self.mask = None
        if attack is not None:
            self.mask = attack.target_mask(top.n)
            self.Kg = attack.attacked_gain(gain_design.K)

    def figures(self, W1v: float, betav: float | None):
        partial, lamN, lamP = self.partial, self.lamN, self.lamP
        s1, s2, s3 = s_values(self.gd, W1v)
        bound = s1 / s2
        b = beta_for_max_sigma(s1, s2, s3) if betav is None else betav
        W2v = self.w - W1v
        at = alpha_tilde(s1, s2, s3, b, partial, W2v, lamN, lamP)
        gt = s2a = s3a = None
        if self.attack is not None:
            _, s2a, s3a = s_values(self.gd, W1v, gain=self.Kg, targets=self.mask)
            gt = gamma_tilde(s1, s2a, s3a, b, partial, W2v, lamN, lamP)
        return s1, s2, s3, bound, b, W2v, at, gt, s2a, s3a

    def score(self, W1v, betav):
        s1, s2, s3, bound, b, _W2v, at, gt, *_ = self.figures(W1v, betav)
        if not 0 < b < bound:
            return 1e300
        if self.objective == "max_sigma":
            v = threshold(s1, s2, s3, b, self.partial)
        elif self.objective == "max_decay":
            v = at
        else:  # printed (25) / (64): Γ̃ printed = min{α̃, α1} = α̃
            v = _ratio(at, gt) if gt is not None else at
        return -v if math.isfinite(v) else 1e300

    def best_beta(self, W1v):
        if self.beta is not None or self.objective == "max_sigma":
            return self.beta
        s1, s2, _s3 = s_values(self.gd, W1v)
        ub = s1 / s2
        res = minimize_scalar(
            lambda x: self.score(W1v, x * ub),
            bounds=(1e-6, 1 - 1e-6),
            method="bounded",
            options={"xatol": 1e-9},
        )
        return float(res.x) * ub


def _lyapunov_margin_29(gain_design, w) -> float:
    """First inequality of (29): largest eigenvalue of ``(A − λBK)ᵀP(A − λBK) − P + W`` over ``λ``."""
    P = gain_design.P
    lam = np.asarray(gain_design.topology.eigenvalues, dtype=float)
    M = _blocks(gain_design.model, gain_design.K, lam)
    L = np.swapaxes(M, 1, 2) @ P[None] @ M - P[None] + w * np.eye(2)[None]
    return float(np.linalg.eigvalsh(0.5 * (L + np.swapaxes(L, 1, 2)))[:, -1].max())


def _dynamic_figures(s1, s2, s3, beta_v, at, gt, conditions, rho, vartheta, theta, mu0):
    """Theorem 2's figures; adds (58)–(62) to ``conditions``; returns ``(fields, ratio)``."""
    dc = dynamic_conditions(s1, s2, s3, beta_v, rho, vartheta, theta)
    a2 = dc.pop("alpha2")
    conditions["theta_needed"] = dc.pop("theta_needed")
    conditions.update(dc)
    alpha1 = at  # (70)–(71): the V1 coefficient is the expression of (26)
    G_pr = min(at, alpha1)
    G_co = min(alpha1, a2)
    kw = dict(
        rho=rho,
        vartheta=vartheta,
        theta=theta,
        mu0=mu0,
        alpha1=alpha1,
        alpha2=a2,
        Gamma_printed=G_pr,
        Gamma_corrected=G_co,
        ratio_corrected=None if gt is None else _ratio(G_co, gt),
    )
    return kw, None if gt is None else _ratio(G_pr, gt)
