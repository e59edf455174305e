r"""Triggering design: :func:`design_triggering`, :class:`TriggeringDesign`, :func:`secure_consensus`.

Conventions
-----------
* ``certificate="lmi"`` (default) returns a rigorous one-step certificate
  (:mod:`platoon_design.triggering.certificates`): per-step rates ``α`` (decay on safe steps)
  and ``γ`` (growth on attacked steps) of one Lyapunov function, and the certified affected
  fraction ``budget = ln(1/(1−α)) / (ln(1/(1−α)) + ln(1+γ))``.
* ``certificate="paper"`` returns the paper's figures (21)–(27), (58)–(64) under the reading of
  :mod:`platoon_design.triggering.paper`, with ``sound=False`` and a ``caveat`` that starts
  "as published; the derivation is not sound". Its ``budget`` is the printed ratio of (25)
  (static) or (64) (dynamic).
* Per second: ``alpha_per_second = −ln(1 − α)/T`` and ``gamma_per_second = ln(1 + γ)/T``.
* The attack budget of Assumptions 2–3 enters through ``r = τ₀ + Δ*f₀`` (``Δ*`` in seconds,
  the longest triggering interval an attack stays in effect; 0 when the control is recomputed
  every step as in (12)).
"""

from __future__ import annotations

import math

from .._checks import check_choice, check_real, check_type
from .._choices import CERTIFICATES as CERTIFICATES
from .._choices import MULTIPLIERS as MULTIPLIERS
from .._choices import TRIGGER_OBJECTIVES as OBJECTIVES
from .._support import require_supported
from ..attacks import AttackBudget, GainAttack
from ..errors import NotSupportedError
from ..gains.synthesis import GainDesign
from . import certificates as _cert
from . import largest as _largest
from . import limits as _limits
from . import paper as _paper
from .result import TriggeringDesign
from .verdict import SecureConsensusVerdict, secure_consensus

__all__ = [
    "SecureConsensusVerdict",
    "TriggeringDesign",
    "design_triggering",
    "paper_vs_rigorous",
    "secure_consensus",
]


#: The paper's Example 1, Case 2 dynamic-rule parameters (ρ, ϑ, θ, μ₀).
PAPER_DYNAMIC = {"rho": 0.1, "vartheta": 0.6, "theta": 90.0, "mu0": 20.0}

_DEFAULT_ATTACK = GainAttack()


# ---------------------------------------------------------------------------- design
def design_triggering(
    gain_design: GainDesign,
    *,
    scheme: str = "static",
    attack: GainAttack | None = _DEFAULT_ATTACK,
    objective: str | None = None,
    certificate: str = "lmi",
    sigma: float | None = None,
    multipliers: str = "auto",
    budget: AttackBudget | None = None,
    delta_star: float = 0.0,
    partial: float | None = None,
    W1: float | None = None,
    beta: float | None = None,
    rho: float | None = None,
    vartheta: float | None = None,
    theta: float | None = None,
    mu0: float | None = None,
    solver: str = "CLARABEL",
    tol: float = 1e-6,
) -> TriggeringDesign:
    r"""Design an event-triggering rule and certify it against a gain-modification attack.

    Parameters
    ----------
    gain_design : GainDesign
        From :func:`~platoon_design.design_gains`.
    scheme : {"static", "dynamic"}
        Trigger (21) or (56)–(57).
    attack : GainAttack or None, default ``GainAttack()`` (attacked ``k_v = 3.25``, all followers)
        ``None`` certifies the decay only (no ``γ``, no budget). For every vehicle model the
        attack overwrites (or offsets) the **velocity gain** ``K[0, 1]`` only (state 1 is the
        velocity): ``[k_p, k_v]`` of the double integrators, ``[k_p, k_v, k_a]`` of the
        actuator-lag model become ``[k_p, k_v', …]``; the other entries keep their values. A
        model with several inputs takes ``attack=None`` only (which row holds ``k_v`` is not
        defined: ``NotSupportedError``).
    objective : {"max_sigma", "max_decay", "max_budget"}, optional
        ``"lmi"``: maximise ``σ`` (fewest broadcasts), maximise the decay ``α`` (then minimise
        ``γ`` at it), or maximise the certified budget over the ``α``–``γ`` trade-off.
        ``"max_sigma"`` without ``budget``: the largest ``σ`` with any certificate (decay
        ``α > 0`` and, with an attack, a finite growth ``γ``; bisection in ``log σ``, relative
        ``10⁻³``), certified there by ``"max_decay"`` (where that certificate is a numerical
        limit of the solver at the search's edge, ``σ`` is lowered 10×, 100×, 1000×, then to
        0, with a ``SolverInaccurateWarning`` and ``solver_stats.status`` saying so); with
        ``budget``: the largest ``σ`` whose
        certificate meets ``budget.affected_fraction(delta_star)``. Rates and budget are
        non-increasing in ``σ``, so without ``sigma`` the other two use ``σ = 0`` (the optimum
        over ``σ``; broadcast every step). Default: ``"max_sigma"``, or ``"max_decay"`` when
        ``sigma`` is given. ``"paper"``: what ``W_1`` and ``β`` maximise — the threshold (21),
        ``α̃`` (26) or the printed ratio (25)/(64) (default ``"max_decay"``).
    certificate : {"lmi", "paper"}
        ``"lmi"`` works on every vehicle model (``n`` states: the blocks are ``2n×2n``, ``K``
        is ``m×n``) and topology. On a directed topology it is the per-vehicle S-procedure
        on the whole error system with the graph-weighted ``V = δᵀ(Π ⊗ P)δ`` (``Π`` the gain
        design's weighting, :attr:`TriggeringDesign.graph_weights`), one ``2nN×2nN`` block
        (``n·N ≤ 96``). Beyond it a string (PF, PLF: ``H`` lower bidiagonal in topological
        order, every follower with the same gain) takes the ``N``-independent chain
        certificate of :mod:`platoon_design.triggering.chain` (a ``4n×4n`` LMI with a
        storage term, uniform multipliers, re-checked on the whole string by a banded
        factorisation; its ``α`` is never larger than the dense route's); any other directed
        topology, or a partial attack on a string, raises ``ResourceLimitError``. ``"paper"``
        is the paper's Euler double integrator on an undirected topology only (its formulas
        (21)–(27) are written for it).
    sigma : float, optional
        Trigger threshold ``σ ≥ 0`` (``"lmi"``; ``σ = 0`` is the broadcast-every-step limit).
        Not allowed with ``objective="max_sigma"`` or ``certificate="paper"`` (there ``σ``
        comes from (21)).
    multipliers : {"auto", "per_vehicle", "aggregated"}
        ``"lmi"`` only. The aggregated LMI decouples into ``2n×2n`` blocks (``n`` states per
        vehicle) at ``λ_min(H)``,
        ``λ_max(H)`` (any ``N``); it can only be more conservative than the per-vehicle one.
        ``"auto"``: aggregated whenever every follower uses the same gain, per-vehicle for a
        partial attack (see :func:`~platoon_design.triggering.certify`) and for a directed
        topology (the aggregated LMI needs the eigenbasis of a symmetric ``H``; asking for it
        there is a ``NotSupportedError``).
    budget : AttackBudget, optional
        Required budget for ``objective="max_sigma"`` (``None``: no budget constraint).
    delta_star : float, default 0
        ``Δ*`` in seconds for the required affected fraction ``τ₀ + Δ*f₀``.
    partial, W1, beta : float, optional
        ``"paper"`` only: ``∂`` of (21) (default 0.01), the split ``W = W_1 + W_2`` and Young's
        ``β`` (``0 < β < s1/s2``); searched when not given.
    rho, vartheta, theta, mu0 : float, optional
        Dynamic rule: ``μ_i⁺ = (1 − ρ)μ_i + ϑ(σ|q̂_i|² − |e_i|²)``, trigger when
        ``θ(|e_i|² − σ|q̂_i|²) > μ_i``, ``μ_i(0) = μ₀``. Defaults: the paper's Example 1,
        Case 2 (:data:`PAPER_DYNAMIC`). Must satisfy ``ρ + ϑ < 1`` and
        ``1 − ρ − ϑ/θ ≥ 0``.
    solver : str
        cvxpy solver for the LMIs.
    tol : float
        Bisection tolerance of the rates (relative; see :func:`.certificates.certify`).

    Returns
    -------
    TriggeringDesign

    Raises
    ------
    InfeasibleDesignError
        No certificate: e.g. the trigger threshold admits no decrease (condition
        ``"trigger threshold sigma (decay certificate)"``), or the required budget is not
        certified even at ``σ = 0``.
    ValueError, TypeError
        Bad input (negative ``σ``, ``β ≥ s1/s2``, ``ρ + ϑ ≥ 1``, unknown vehicles in the
        attack, misspelt options, options of the other certificate, ...).
    NotSupportedError
        ``certificate="paper"`` for a directed topology or a model other than the Euler
        double integrator, ``multipliers="aggregated"`` on a directed topology, or an attack
        on a model with several inputs.
    ResourceLimitError
        A directed topology with ``n·N > 96`` (the dense graph-weighted block) that is not a
        string with one gain for every follower (see ``certificate``).

    Examples
    --------
    >>> from platoon_design import Topology, design_gains
    >>> gd = design_gains(Topology.bidirectional(6), xi=0.98 ** 0.5)
    >>> d = design_triggering(gd)  # the largest certified sigma for this gain and attack
    >>> d.objective, d.multipliers, d.sound, 1e-6 < d.sigma < 1e-5, d.alpha > 0
    ('max_sigma', 'aggregated', True, True, True)
    >>> d0 = design_triggering(gd, sigma=0.0)  # broadcast every step: the fastest decay
    >>> d0.objective, round(d0.alpha, 4), d0.budget < 0.0267
    ('max_decay', 0.0199, True)
    >>> p = design_triggering(gd, certificate="paper")
    >>> p.sound, p.sigma < 1e-12
    (False, True)
    """
    check_type("gain_design", gain_design, GainDesign)
    require_supported("design_triggering", gain_design.topology, gain_design.model)
    scheme = check_choice("scheme", scheme, ("static", "dynamic"))
    check_type("attack", attack, GainAttack, allow_none=True)
    certificate = check_choice("certificate", certificate, CERTIFICATES)
    if objective is None:
        objective = "max_sigma" if certificate == "lmi" and sigma is None else "max_decay"
    objective = check_choice("objective", objective, OBJECTIVES)
    check_type("budget", budget, AttackBudget, allow_none=True)
    delta_star = check_real("delta_star", delta_star, low=0.0)
    if attack is not None:
        attack.target_mask(gain_design.topology.n)  # unknown vehicles -> ValueError naming targets
    dyn = _dynamic_parameters(scheme, rho=rho, vartheta=vartheta, theta=theta, mu0=mu0)
    if certificate == "paper":
        if sigma is not None:
            raise ValueError("sigma: certificate='paper' computes sigma from (21); do not give it")
        if budget is not None:
            raise ValueError("budget applies to certificate='lmi', objective='max_sigma' only")
        if multipliers != "auto":
            raise ValueError("multipliers applies to certificate='lmi' only")
        if gain_design.topology.directed:
            raise NotSupportedError(
                "certificate='paper' is not supported for a directed topology: the paper's "
                "formulas (21)-(27), (58)-(64) use the extreme eigenvalues of a symmetric H; "
                "use certificate='lmi' (the graph-weighted S-procedure)"
            )
        if not gain_design.model.is_paper_model:
            raise NotSupportedError(
                "certificate='paper' is not supported for the vehicle model "
                f"{gain_design.model!r}: the paper's formulas (21)-(27), (58)-(64) are written "
                "for its Euler double integrator; use certificate='lmi' (any model)"
            )
        return _paper_design(gain_design, scheme, attack, objective, partial, W1, beta, dyn)

    for name, v in (("partial", partial), ("W1", W1), ("beta", beta)):
        if v is not None:
            raise ValueError(f"{name} applies to certificate='paper' only")
    required = None
    if objective == "max_sigma":
        if sigma is not None:
            raise ValueError("sigma must be None with objective='max_sigma' (sigma is the result)")
        if budget is not None:  # None: no budget constraint
            required = budget.affected_fraction(delta_star)
    elif budget is not None:
        raise ValueError(
            "budget applies to objective='max_sigma' only; use secure_consensus() to check one"
        )
    cert = _cert.certify(
        gain_design,
        sigma=sigma,
        attack=attack,
        scheme=scheme,
        multipliers=multipliers,
        objective=objective,
        required_budget=required,
        rho=dyn["rho"],
        vartheta=dyn["vartheta"],
        theta=dyn["theta"],
        solver=solver,
        tol=tol,
    )
    return TriggeringDesign(
        scheme=scheme,
        certificate="lmi",
        objective=objective,
        sigma=cert.sigma,
        alpha=cert.alpha,
        gamma=cert.gamma,
        budget=cert.budget,
        P=cert.P,
        gain_design=gain_design,
        attack=attack,
        multipliers=cert.multipliers,
        sound=True,
        multipliers_decay=cert.multipliers_decay,
        multipliers_growth=cert.multipliers_growth,
        margins=cert.margins,
        solver_stats=cert.solver_stats,
        graph_weighting=cert.graph_weighting,
        **({} if scheme == "static" else dyn),
    )


def _dynamic_parameters(scheme: str, **dyn) -> dict:
    """``ρ, ϑ, θ, μ₀`` of the dynamic rule (paper defaults filled in); refused for the static rule."""
    if scheme == "dynamic":
        dyn = {k: (PAPER_DYNAMIC[k] if v is None else v) for k, v in dyn.items()}
        dyn["mu0"] = check_real("mu0", dyn["mu0"], low=0.0, low_open=True)
        return dyn
    for k, v in dyn.items():
        if v is not None:
            raise ValueError(f"{k} applies to scheme='dynamic' only")
    return dyn


def _paper_design(
    gain_design, scheme, attack, objective, partial, W1, beta, dyn
) -> TriggeringDesign:
    """``certificate="paper"``: the paper's figures as a (flagged unsound) TriggeringDesign."""
    kw = {} if scheme == "static" else {k: dyn[k] for k in ("rho", "vartheta", "theta", "mu0")}
    fig = _paper.paper_figures(
        gain_design,
        scheme=scheme,
        attack=attack,
        objective=objective,
        partial=0.01 if partial is None else partial,
        W1=W1,
        beta=beta,
        **kw,
    )
    alpha = fig.alpha_tilde if scheme == "static" else fig.Gamma_printed
    return TriggeringDesign(
        scheme=scheme,
        certificate="paper",
        objective=objective,
        sigma=fig.sigma,
        alpha=alpha,
        gamma=fig.gamma_tilde,
        budget=fig.ratio,
        P=gain_design.P,
        gain_design=gain_design,
        attack=attack,
        multipliers=None,
        s1=fig.s1,
        s2=fig.s2,
        s3=fig.s3,
        beta=fig.beta,
        W1=fig.W1,
        W2=fig.W2,
        partial=fig.partial,
        sound=False,
        caveat=fig.caveat,
        conditions=fig.conditions,
        paper=fig,
        margins={"lyapunov_margin_29": fig.lyapunov_margin, "alpha_corrected": fig.alpha_corrected},
        **({} if scheme == "static" else {k: dyn[k] for k in dyn}),
    )


# ---------------------------------------------------------------------------- comparison
def paper_vs_rigorous(
    gain_design: GainDesign | None = None,
    *,
    attack: GainAttack | None = _DEFAULT_ATTACK,
    partial: float = 0.01,
    multipliers: str = "aggregated",
    solver: str = "CLARABEL",
) -> list[dict]:
    r"""What the paper's formulas give next to what can be certified, row by row.

    Every number is computed here; the published values are not part of the library (the
    documentation and tests quote them). Default: the paper's example (BD, ``N = 6``,
    ``ξ² = 0.98``, ``W = I``, ``∂ = 0.01``, attacked ``k_v = 3.25``, dynamic parameters of
    :data:`PAPER_DYNAMIC`).

    Parameters
    ----------
    gain_design : GainDesign, optional
    attack : GainAttack
    partial : float
        ``∂`` of (21).
    multipliers : {"aggregated", "per_vehicle"}
        For the rigorous column (aggregated: the more conservative, fast variant).
    solver : str

    Returns
    -------
    list of dict
        Rows with keys ``key``, ``quantity``, ``paper_formula`` (what (21)–(27)/(58)–(64) give),
        ``rigorous`` (certified), ``limit`` (hard limit of any one-step quadratic certificate,
        where one exists) and ``note``.

    Examples
    --------
    >>> rows = paper_vs_rigorous()
    >>> [r["key"] for r in rows][:3]
    ['s_values', 'sigma', 'alpha']
    """
    from ..topology import Topology

    if gain_design is None:
        from ..gains.synthesis import design_gains

        gain_design = design_gains(Topology.bidirectional(6), xi=math.sqrt(0.98))
    check_type("gain_design", gain_design, GainDesign)
    if not gain_design.model.is_paper_model:
        raise NotSupportedError(
            "paper_vs_rigorous is not supported for the vehicle model "
            f"{gain_design.model!r}: the paper's formulas are written for its Euler double "
            "integrator; use design_triggering(..., certificate='lmi') (any model)"
        )
    check_type("attack", attack, GainAttack)
    multipliers = check_choice("multipliers", multipliers, ("aggregated", "per_vehicle"))
    lim = _limits.spectral_limits(gain_design, attack)
    f_sig = _paper.paper_figures(gain_design, attack=attack, objective="max_sigma", partial=partial)
    f_dec = _paper.paper_figures(gain_design, attack=attack, objective="max_decay", partial=partial)
    f_bud = _paper.paper_figures(
        gain_design, attack=attack, objective="max_budget", partial=partial
    )
    f_dyn = _paper.paper_figures(
        gain_design,
        scheme="dynamic",
        attack=attack,
        objective="max_sigma",
        partial=partial,
        **PAPER_DYNAMIC,
    )
    common = {"attack": attack, "multipliers": multipliers, "solver": solver}
    r_dec = design_triggering(gain_design, sigma=0.0, **common)
    r_bud = design_triggering(gain_design, sigma=0.0, objective="max_budget", **common)
    r_paper_sig = design_triggering(gain_design, sigma=f_sig.sigma, **common)
    dyn = {k: PAPER_DYNAMIC[k] for k in ("rho", "vartheta", "theta", "mu0")}
    r_dyn = design_triggering(gain_design, scheme="dynamic", sigma=0.0, **common, **dyn)
    sig_max = _largest.largest_sigma(gain_design, multipliers=multipliers, solver=solver)
    return _comparison_rows(
        lim, f_sig, f_dec, f_bud, f_dyn, r_dec, r_bud, r_paper_sig, r_dyn, sig_max, dyn
    )


#: The rows of :func:`paper_vs_rigorous`, in order: (key, quantity, note); the note is a
#: ``str.format`` template over the figures named in :func:`_comparison_rows`.
_COMPARISON = (
    (
        "s_values",
        "s1, s2, s3 of (22)-(24) (W1 maximising sigma)",
        "reading of the module paper.py; B'PA ∝ K makes the nominal matrices symmetric",
    ),
    (
        "sigma",
        "static trigger threshold sigma",
        "paper: (21) at the best W1 and beta (no larger sigma exists); rigorous: largest "
        "sigma with a certified decay alpha > 0",
    ),
    (
        "alpha",
        "decay per step on safe steps",
        "paper: (26) at the W1, beta maximising it; rigorous: sigma = 0 (the paper's sigma "
        "gives {alpha_at_paper_sigma:.6g}); limit 1 - rho(nominal)^2",
    ),
    (
        "alpha_corrected",
        "Theorem 1 decay with a valid lower bound of |q^|",
        "flaw 1 repaired: |q^| >= lambda1 |delta| / (1 + lambda1 sqrt(sigma)); "
        "(29) margin {lyapunov_margin:.3g} (<= 0: valid)",
    ),
    (
        "gamma",
        "growth per step on attacked steps",
        "paper: (27) is negative whenever defined (it claims decay under a destabilising "
        "gain); rigorous: same P as alpha; limit rho(attacked)^2 - 1",
    ),
    (
        "budget",
        "certified affected fraction r = tau0 + delta*·f0",
        "paper: alpha~/(alpha~ + gamma~) of (25) for the sigma-maximising W1, beta (choosing "
        "W1, beta to maximise it instead drives it to {max_budget_ratio:.3g}: alpha~ + gamma~ -> 0); "
        "rigorous: best over the alpha-gamma trade-off at sigma = 0 (alpha {budget_alpha:.6g}, "
        "gamma {budget_gamma:.6g}); limit: separate Lyapunov functions for the two phases (not a "
        "valid certificate)",
    ),
    (
        "Gamma",
        "dynamic rule decay Gamma~ (63)",
        "printed min{{alpha~, alpha1}} = alpha~; corrected min{{alpha1, alpha2}} = "
        "{Gamma_corrected:.6g} (alpha2 = {alpha2:.6g}); rigorous: V = delta'(I⊗P)delta "
        "+ sum mu_i at sigma = 0",
    ),
    (
        "condition_62",
        "condition (62) (printed / corrected)",
        "printed -theta*rho + vartheta = {lhs_62:.6g} > s2/beta + s3 = "
        "{rhs_62:.6g}; corrected needs theta > {theta_needed:.3g}",
    ),
    (
        "budget_dynamic",
        "dynamic-rule budget (64)",
        "paper: Gamma~/(Gamma~ + gamma~) with the printed Gamma~; rigorous: dynamic certificate",
    ),
)


def _comparison_rows(
    lim, f_sig, f_dec, f_bud, f_dyn, r_dec, r_bud, r_paper_sig, r_dyn, sig_max, dyn
) -> list[dict]:
    """The rows of :func:`paper_vs_rigorous` from the computed figures (no computation here)."""
    c = f_dyn.conditions
    printed_62 = c["(62) as printed"]
    figures = {  # key: (paper_formula, rigorous, limit)
        "s_values": ((f_sig.s1, f_sig.s2, f_sig.s3), None, None),
        "sigma": (f_sig.sigma, sig_max, None),
        "alpha": (f_dec.alpha_tilde, r_dec.alpha, lim["alpha_max"]),
        "alpha_corrected": (f_dec.alpha_corrected, r_dec.alpha, lim["alpha_max"]),
        "gamma": (f_dec.gamma_tilde, r_dec.gamma, lim["gamma_min"]),
        "budget": (f_sig.ratio, r_bud.budget, lim["budget_max"]),
        "Gamma": (f_dyn.Gamma_printed, r_dyn.alpha, min(lim["alpha_max"], dyn["rho"])),
        "condition_62": ((printed_62["holds"], c["(62) corrected"]["holds"]), None, None),
        "budget_dynamic": (f_dyn.ratio, r_dyn.budget, lim["budget_max"]),
    }
    notes = {
        "alpha_at_paper_sigma": r_paper_sig.alpha,
        "lyapunov_margin": f_dec.lyapunov_margin,
        "max_budget_ratio": f_bud.ratio,
        "budget_alpha": r_bud.alpha,
        "budget_gamma": r_bud.gamma,
        "Gamma_corrected": f_dyn.Gamma_corrected,
        "alpha2": f_dyn.alpha2,
        "lhs_62": printed_62["lhs"],
        "rhs_62": printed_62["rhs"],
        "theta_needed": c["theta_needed"],
    }
    rows = []
    for key, quantity, note in _COMPARISON:
        paper_formula, rigorous, limit = figures[key]
        rows.append(
            {
                "key": key,
                "quantity": quantity,
                "paper_formula": paper_formula,
                "rigorous": rigorous,
                "limit": limit,
                "note": note.format(**notes),
            }
        )
    return rows
