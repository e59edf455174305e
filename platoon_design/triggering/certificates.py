r"""Rigorous one-step certificates for event-triggered platoons: :func:`certify`, :func:`recheck`.

Conventions
-----------
* ``δ`` is the stacked tracking error, ``e = x̂ − x`` the stacked broadcast error, both in
  ``R^{nN}`` (``n`` states per vehicle: 2 for the Euler and ZOH double integrators, 3 with
  actuator lag, any ``n`` for ``PlatoonModel.from_matrices``/``from_continuous``; ``K`` is
  ``m×n``); ``ζ = [δ; e]``. One step of the closed loop (12) is
  ``δ⁺ = Fζ``, ``F = [I⊗A − H⊗BK, −H⊗BK]``, and the combined measurement of (4) is
  ``q̂ = −(H⊗I_n)(δ + e)``. On an attacked step the targeted followers use ``K_g`` of (20),
  ``K`` with its velocity gain ``K[0, 1]`` overwritten (every other entry nominal):
  ``H⊗BK`` becomes ``(I⊗B)·blockdiag(K_i)·(H⊗I_n)``. The certificate is about this compact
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

The LMIs and their numerics are in :mod:`.sprocedure`, the searches (rates, budget, largest
``σ``) in :mod:`.search`, the budget bound and the spectral limits in :mod:`.limits`.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from .. import _serial, lmi
from .._checks import as_array, check_choice, check_real, check_type
from .._support import require_supported
from ..attacks import GainAttack
from ..errors import (
    CertificateSearchError,
    InfeasibleDesignError,
    SolverError,
    SolverInaccurateWarning,
)
from ..gains.synthesis import GainDesign
from . import chain as _chain
from ._graph_weight import weighting_choices
from .largest import largest_sigma
from .limits import budget_bound, spectral_limits
from .search import _DECAY_SLACK, _GAMMA_CAP, _Search, _stats
from .sprocedure import (
    _T_FEAS,
    _auto_multipliers,
    _Family,
    _solve,
)

__all__ = [
    "Certificate",
    "budget_bound",
    "certify",
    "largest_sigma",
    "recheck",
    "spectral_limits",
]

# Names re-exported from their new modules (.limits, .search, .sprocedure) for code that
# imported them from here before the split.
_REEXPORTED = (
    _DECAY_SLACK,
    _GAMMA_CAP,
    _T_FEAS,
    _auto_multipliers,
    _solve,
)


# ---------------------------------------------------------------------------- result
@dataclass(frozen=True, eq=False)
class Certificate(_serial.Record):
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
    P : ndarray (n, n)
        ``V = δᵀ(I⊗P)δ`` (``+ Σμ_i`` for the dynamic rule); on a directed topology
        ``V = δᵀ(Π⊗P)δ`` with the gain design's graph weighting ``Π`` and multipliers per
        unit weight (:mod:`.sprocedure`, :attr:`TriggeringDesign.graph_weights`).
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
    graph_weighting : {"schur", "sdp"} or None
        A digraph with a cycle: which graph weighting ``Π`` the certificate uses (the better
        of both, :func:`certify`); ``None`` elsewhere (one weighting).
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
    graph_weighting: str | None = field(default=None, repr=False)

    _codec_write = _serial.codec(omit_default=("graph_weighting",))


def _finish(
    fam: _Family, search: _Search, sigma: float, sol: dict, solver: str, t0: float
) -> Certificate:
    """Exact rates from a solution, numpy re-check, and the Certificate."""
    sp = fam.sigma_params(sigma)
    alpha, gamma, info = fam.certified_rates(sol, sp)
    taus = info["taus"]
    if not alpha > 0:
        # the solver reported a margin t > 0 whose exact rate is none: a numerical limit
        raise CertificateSearchError(
            f"re-check: the returned certificate gives alpha={alpha:.3e} <= 0 although the "
            f"solver reported a certified decay at sigma={sigma:.6g} (a numerical limit of the "
            "solver, no proof that no certificate exists)",
            condition="decay certificate re-check",
            details={"sigma": sigma, "alpha": alpha, "limit": "solver point fails the re-check"},
        )
    # report slightly inside the exact rates and re-check the LMIs there with eigvalsh
    # (relative for a tiny alpha, which an absolute 1e-8 would turn negative: N = 10^4)
    a_rep = alpha - min(1e-8 * max(1.0, abs(alpha)), 1e-3 * alpha)
    g_rep = None if gamma is None else gamma + 1e-8 * max(1.0, abs(gamma))
    margins = {}
    Md, _ = fam.blocks_numeric("nom", sol["P"], taus["nom"], sp, 1.0 - a_rep)
    margins["decay_lmi_max_eig"] = lmi.rel_max_eig(fam.decisive(Md, sp))
    if gamma is not None:
        Mg, _ = fam.blocks_numeric("att", sol["P"], taus["att"], sp, 1.0 + g_rep)
        margins["growth_lmi_max_eig"] = lmi.rel_max_eig(fam.decisive(Mg, sp))
    margins["P_tilde_min_eig"] = float(np.linalg.eigvalsh(sol["P"])[0])
    margins["solver_margin_t"] = sol["t"]
    margins["alpha_spectral_bound"] = search.limits["alpha_max"]
    if gamma is not None:
        margins["gamma_spectral_bound"] = search.limits["gamma_min"]
    bad = [
        k for k in ("decay_lmi_max_eig", "growth_lmi_max_eig") if k in margins and margins[k] >= 0
    ]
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
    if getattr(fam, "chain", False):  # uniform κ for every follower; banded whole-string check
        kap_d, kap_g, extra = fam.finish(P, kap_d, kap_g, sigma, a_rep, g_rep)
        margins.update(extra)
    if search.stats["inaccurate"] and sol.get("inaccurate"):
        warnings.warn(
            "the accepted triggering certificate came from an inaccurate solve; it was re-checked "
            "with numpy eigenvalues",
            SolverInaccurateWarning,
            stacklevel=lmi.user_stacklevel(),
        )
    return Certificate(
        sigma=float(sigma),
        scheme=fam.scheme,
        multipliers=fam.kind,
        alpha=float(a_rep),
        gamma=None if g_rep is None else float(g_rep),
        budget=None if g_rep is None else budget_bound(a_rep, g_rep),
        P=P,
        multipliers_decay=kap_d,
        multipliers_growth=kap_g,
        mu_weight=None if fam.scheme == "static" else 1.0,
        margins=margins,
        solver_stats=_stats(search, solver, t0),
        graph_weighting=getattr(fam, "graph_choice", None),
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
        ``"auto"``: aggregated whenever every follower uses the same gain, per-vehicle for a
        partial attack. The aggregated variant can only be more conservative (module
        docstring) and scales to any ``N``; measured against the per-vehicle one in
        ``benchmarks/bench_triggering.py`` (same figures to ≤ 2·10⁻⁷ on BDL with LMI gains,
        up to 7·10⁻⁴ less α with ill-conditioned Riccati gains).
    objective : {"max_decay", "max_budget", "max_sigma"}
        ``"max_decay"``: largest ``α``, then the smallest ``γ`` among certificates within a
        relative ``10⁻³`` of it. ``"max_budget"``: maximise ``budget_bound(α, γ)`` over the
        ``α``–``γ`` trade-off at this ``σ`` (grid, then bounded scalar search).
        ``"max_sigma"``: largest ``σ`` (bisection in ``log σ``, relative ``10⁻³``) whose
        certificate meets ``required_budget``; without it, the largest ``σ`` with any
        certificate (``α > 0`` and, with an attack, a finite ``γ``), certified there by
        ``"max_decay"``. Certified rates and budget are monotone in
        ``σ`` (the trigger set grows with ``σ``, and the S-procedure matrix is non-decreasing in
        ``σ`` for fixed multipliers), which makes the bisection valid and ``σ = 0`` the optimum
        of the first two objectives.
    required_budget : float, optional
        Required affected fraction ``r = τ₀ + Δ*f₀`` for ``"max_sigma"`` (``None``: no budget
        constraint).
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
        On a digraph with a cycle the search runs with each graph weighting ``Π`` the design
        has (the gain design's Schur one and the SDP-chosen one,
        :func:`._graph_weight.weighting_choices`; the other one only where one decay solve
        shows it can reach the first one's level) and the better certificate is returned
        (larger ``σ`` for ``"max_sigma"``, larger budget for ``"max_budget"``, else larger
        ``α``); ``graph_weighting`` names its ``Π``.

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
    return _certify(
        gain_design,
        sigma=sigma,
        attack=attack,
        scheme=scheme,
        multipliers=multipliers,
        objective=objective,
        required_budget=required_budget,
        rho=rho,
        vartheta=vartheta,
        theta=theta,
        solver=solver,
        tol=tol,
        warm=True,
    )


def _certify(
    gain_design: GainDesign,
    *,
    sigma: float | None,
    attack: GainAttack | None,
    scheme: str,
    multipliers: str,
    objective: str,
    required_budget: float | None,
    rho: float | None,
    vartheta: float | None,
    theta: float | None,
    solver: str,
    tol: float,
    warm: bool,
    chain: bool | None = None,
) -> Certificate:
    """:func:`certify`; ``warm=False`` is the plain bisection route for per-vehicle
    multipliers (:mod:`.search`, kept for comparison), ``warm=True`` the default one;
    ``chain``: force (``True``) or forbid (``False``) the string's chain certificate of
    :mod:`.chain` (default: where the dense directed block is beyond its limit)."""
    t0 = time.perf_counter()
    check_type("gain_design", gain_design, GainDesign)
    require_supported("design_triggering", gain_design.topology, gain_design.model)
    check_type("attack", attack, GainAttack, allow_none=True)
    scheme = check_choice("scheme", scheme, ("static", "dynamic"))
    multipliers = check_choice("multipliers", multipliers, ("auto", "per_vehicle", "aggregated"))
    objective = check_choice("objective", objective, ("max_decay", "max_budget", "max_sigma"))
    tol = check_real("tol", tol, low=0.0, low_open=True)
    solver = lmi.check_solver(solver)
    n = gain_design.topology.n
    mask = None if attack is None else attack.target_mask(n)  # unknown vehicles -> ValueError
    sigma, required_budget = _check_objective(objective, sigma, required_budget, attack)
    rho, vartheta, theta = _check_dynamic(scheme, rho, vartheta, theta)
    if multipliers == "auto":
        multipliers = _auto_multipliers(gain_design.topology, mask)

    if chain is None:  # a string beyond the dense block's limit: the N-independent chain
        chain = _chain.use_chain(gain_design, attack, multipliers)
    family = _chain._ChainFamily if chain else _Family
    args = (gain_design, attack, multipliers, scheme, rho, vartheta, theta, solver)
    choices = () if chain or multipliers != "per_vehicle" else weighting_choices(gain_design)
    if not choices:
        fam = family(*args)
        return _run(
            fam, _Search(fam, tol, warm=warm), objective, sigma, attack, required_budget, solver, t0
        )
    # a digraph with a cycle (issue 20): certify with each weighting, keep the better; the
    # certificate names the one it uses (graph_weighting)
    best, first_error = None, None
    for choice in choices:
        if best is not None and not _may_beat(
            family(*args, graph_choice=choice), best, objective, required_budget, tol
        ):
            continue  # the other weighting does not reach the level of the kept certificate
        fam = family(*args, graph_choice=choice)  # fresh: no warm start from the check
        try:
            c = _run(
                fam,
                _Search(fam, tol, warm=warm),
                objective,
                sigma,
                attack,
                required_budget,
                solver,
                t0,
            )
        except (InfeasibleDesignError, CertificateSearchError, SolverError) as exc:
            first_error = first_error or exc
            continue
        if best is None or _better(c, best, objective, required_budget):
            best = c
    if best is None:
        raise first_error
    return best


def _may_beat(fam, best: Certificate, objective: str, required_budget, tol: float) -> bool:
    """Whether ``fam`` can give a better certificate than ``best`` (one decay solve): for
    ``"max_decay"`` a decay LMI certified at ``α = best.alpha`` (at its ``σ``), for the
    largest ``σ`` without a budget one at ``α = 0`` and ``σ = (1 + 10⁻³)·best.sigma``
    (the σ search's resolution); otherwise ``True``. A solver failure counts as "may"."""
    search = _Search(fam, tol)
    if objective == "max_decay":
        sp, a = fam.sigma_params(best.sigma), best.alpha
    elif objective == "max_sigma" and required_budget is None:
        sp, a = fam.sigma_params(best.sigma * (1 + 1e-3)), 0.0
    else:
        return True
    s = search._solve(False, sp, a, None)
    return s is None or (search._ok(s) and s["rates"][0] >= a)


def _better(c: Certificate, b: Certificate, objective: str, required_budget) -> bool:
    """Whether ``c`` is a strictly better certificate than ``b`` for ``objective``: a larger
    ``σ`` (``"max_sigma"``), a larger budget (``"max_budget"``), else a larger ``α`` (then a
    smaller ``γ``)."""
    if objective == "max_sigma" and c.sigma != b.sigma:
        return c.sigma > b.sigma
    if objective == "max_budget" and c.budget != b.budget:
        return c.budget > b.budget
    if c.alpha != b.alpha:
        return c.alpha > b.alpha
    return c.gamma is not None and b.gamma is not None and c.gamma < b.gamma


def _run(fam, search, objective, sigma, attack, required_budget, solver, t0) -> Certificate:
    """The search of ``objective`` on one family and its re-checked :class:`Certificate`."""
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
    if required_budget is None:  # the largest σ with any certificate, then max_decay there
        try:
            edge, cause = search.max_sigma_free(), None
        except SolverError as exc:  # the σ search's negative answer is not trusted: σ = 0
            edge, cause = 0.0, exc
        return _certified_at_the_edge(fam, search, edge, attack, solver, t0, cause=cause)
    lo_sig, lo_sol = search.max_sigma(required_budget)
    return _finish(fam, search, lo_sig, lo_sol, solver, t0)


#: ``σ`` factors tried below the edge of the largest-``σ`` search when its certificate is
#: numerically undecided there (then ``σ = 0``, the broadcast-every-step limit).
_EDGE_BACKOFF = (1e-1, 1e-2, 1e-3)


def _certified_at_the_edge(
    fam, search: _Search, sigma: float, attack, solver, t0, *, cause: Exception | None = None
) -> Certificate:
    """The re-checked certificate at the largest ``σ`` the search found, or below it.

    The edge of the ``σ`` bisection is where the LMI's margin ``t`` meets the decision
    threshold, so the decay solve at ``α = 0`` there may come back undecided, the solver's
    point may fail the exact re-check, or no growth level may be decided (measured: BD, N = 30,
    Euler, ZOH and lag under the full attack, σ ≈ 10⁻¹¹; gain ``P`` of cond 9·10⁴). Such a
    numerical limit at the edge is not the answer: ``σ`` is lowered by the factors of
    :data:`_EDGE_BACKOFF` and then set to 0, and the first certificate that passes the re-check
    of :func:`_finish` is returned (a smaller ``σ`` is certified whenever a larger one is; a
    warning and ``solver_stats.status`` say how far ``σ`` was lowered). When none is, the
    error at the edge is raised. ``cause``: the σ search itself failed (solver failures
    behind its answer "no ``σ ≥ 10⁻¹⁴``"), so ``sigma`` is 0 and the warning names it.
    """
    levels = [sigma] + ([sigma * f for f in _EDGE_BACKOFF] + [0.0] if sigma > 0 else [])
    first = cause
    for s in levels:
        try:
            alpha, sol = search.max_alpha(s)
            if attack is not None:
                sol = _growth_at_the_edge(search, s, alpha)
            if s == sigma and cause is None:
                return _finish(fam, search, s, sol, solver, t0)
            if s != sigma:
                search.stats["edge_backoff"] = (sigma, s)
            else:
                search.stats["sigma_search_failed"] = True
            cert = _finish(fam, search, s, sol, solver, t0)
        except (InfeasibleDesignError, SolverError) as exc:  # CertificateSearchError included
            first = first or exc
            continue
        if cause is not None:
            what = f"the largest-sigma search failed ({cause})"
        else:
            what = (
                f"the largest-sigma search reached sigma={sigma:.6g}, but its certificate there "
                f"is a numerical limit of the solver ({first})"
            )
        warnings.warn(
            f"{what}; the certificate returned is at sigma={s:.6g}",
            SolverInaccurateWarning,
            stacklevel=4,
        )
        return cert
    raise first


def _growth_at_the_edge(search: _Search, sigma: float, alpha: float) -> dict:
    """``min_gamma`` at ``α(1 − 10⁻³)``, or at a smaller decay where one ``P`` cannot serve
    both (at the largest ``σ`` the decay-optimal ``P`` may admit no growth bound; the joint
    LMI at ``α = 0`` was feasible there, so the last level always has a solution)."""
    for f in (1 - _DECAY_SLACK, 0.5, 0.1, 0.0):
        try:
            return search.min_gamma(sigma, alpha * f)[1]
        except InfeasibleDesignError:
            if f == 0.0:
                raise
    raise AssertionError("unreachable")  # pragma: no cover


def _check_objective(objective, sigma, required_budget, attack):
    """Validate ``sigma`` and ``required_budget`` against the objective of :func:`certify`."""
    if objective == "max_sigma":
        if sigma is not None:
            raise ValueError("sigma must be None with objective='max_sigma' (sigma is the result)")
        if required_budget is not None:  # None: no budget constraint
            required_budget = check_real(
                "required_budget",
                required_budget,
                low=0.0,
                high=1.0,
                low_open=True,
                high_open=True,
            )
            if attack is None:
                raise ValueError("objective='max_sigma' with a required budget needs an attack")
    else:
        sigma = check_real("sigma", 0.0 if sigma is None else sigma, low=0.0)
        if required_budget is not None:
            raise ValueError("required_budget applies to objective='max_sigma' only")
    if objective == "max_budget" and attack is None:
        raise ValueError(
            "objective='max_budget' needs an attack (the budget trades alpha against gamma)"
        )
    return sigma, required_budget


def _check_dynamic(scheme, rho, vartheta, theta):
    """Validate the dynamic rule's ``ρ, ϑ, θ`` (required for it, refused for the static rule)."""
    if scheme != "dynamic":
        for name, v in (("rho", rho), ("vartheta", vartheta), ("theta", theta)):
            if v is not None:
                raise ValueError(f"{name} applies to scheme='dynamic' only")
        return rho, vartheta, theta
    rho = check_real("rho", rho, low=0.0, high=1.0, low_open=True, high_open=True)
    vartheta = check_real("vartheta", vartheta, low=0.0, high=1.0, low_open=True, high_open=True)
    if rho + vartheta >= 1:
        raise ValueError(
            f"rho + vartheta must be < 1 ((58)), got {rho} + {vartheta} = {rho + vartheta}"
        )
    theta = check_real("theta", theta, low=0.0, low_open=True)
    if 1 - rho - vartheta / theta < 0:
        raise ValueError(
            "theta: the dynamic variable mu stays non-negative only if 1 - rho - vartheta/theta "
            f">= 0 (corrected (59)-(60)); got {1 - rho - vartheta / theta:.6g}"
        )
    return rho, vartheta, theta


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
    """Re-check a certificate with numpy, independently of the solver that produced it.

    Aggregated certificates: rebuilds the ``2n×2n`` blocks ``M(λ)`` (``n`` states per
    vehicle) for ``λ`` in ``Topology.eigenvalues`` (banded solver), or only ``λ_min``,
    ``λ_max``; per-vehicle certificates: the full ``2nN×2nN`` matrix (on a directed topology
    with the gain design's graph weighting ``Π``, in the congruent coordinates of
    :mod:`.sprocedure`). Every claim is checked: both LMIs at the stated
    rates ``1 − α`` and ``1 + γ``, ``P ≻ 0``, multipliers ``κ ≥ 0`` (for the dynamic rule,
    inside the band ``[ϑ, ϑ + θ(ρ − α)]`` / ``[ϑ, ϑ + θ(ρ + γ)]`` when ``ρ, ϑ, θ`` are given),
    ``0 < α < 1``, ``γ > −1`` and ``budget ≤ budget_bound(α, γ)``.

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
        Dynamic rule parameters: when given, the multipliers' band is checked too.

    Returns
    -------
    dict
        ``decay_max_eig`` and (with an attack) ``growth_max_eig``, each relative to the block
        norms (negative = holds), ``P_min_eig``, ``multipliers_ok``, ``rates_ok``,
        ``budget_ok``, ``num_blocks`` and ``holds`` (every check passed).

    Examples
    --------
    >>> import dataclasses
    >>> from platoon_design import GainAttack, Topology, design_gains
    >>> gd = design_gains(Topology.bidirectional(6), xi=0.98 ** 0.5)
    >>> c = certify(gd, sigma=1e-6, attack=GainAttack(), multipliers="aggregated")
    >>> recheck(c, gd, GainAttack())["holds"]
    True
    >>> recheck(dataclasses.replace(c, alpha=0.5), gd, GainAttack())["holds"]  # forged
    False
    """
    check_type("certificate", certificate, Certificate)
    check_type("gain_design", gain_design, GainDesign)
    require_supported("design_triggering", gain_design.topology, gain_design.model)
    eigenvalues = check_choice("eigenvalues", eigenvalues, ("all", "extremes"))
    c = certificate
    nx = int(gain_design.model.A.shape[0])
    P = as_array("certificate.P", c.P, shape=(nx, nx), symmetric=True)
    kap_d = as_array("certificate.multipliers_decay", c.multipliers_decay)
    check_real("certificate.sigma", c.sigma, low=0.0)
    check_real("certificate.alpha", c.alpha)
    if _chain.banded_recheck_applies(gain_design, c.multipliers):
        out = _chain.recheck_string(gain_design, attack, c, c.sigma, rho, vartheta, theta)
        growth = "growth_max_eig" in out
        kaps = [("decay", kap_d, c.alpha)]
        if growth:
            kap_g = as_array("certificate.multipliers_growth", c.multipliers_growth)
            check_real("certificate.gamma", c.gamma)
            kaps.append(("growth", kap_g, -c.gamma))
        return _recheck_tail(out, c, P, kaps, growth, rho, vartheta, theta)
    fam = _Family(
        gain_design,
        attack,
        c.multipliers,
        c.scheme,
        rho,
        vartheta,
        theta,
        "CLARABEL",
        graph_choice=c.graph_weighting,
    )
    sp = fam.sigma_params(c.sigma)
    Li = fam.Li
    Pt = Li.T @ P @ Li
    w = c.sigma if c.sigma > 0 else 1.0  # κ -> multipliers of the scaled LMI
    lams = None
    if c.multipliers == "aggregated" and eigenvalues == "all":
        lams = np.asarray(gain_design.topology.eigenvalues, dtype=float)
    out = {}
    Md, _ = fam.blocks_numeric("nom", Pt, w * kap_d, sp, 1.0 - c.alpha, lams)
    out["decay_max_eig"] = lmi.rel_max_eig(fam.decisive(Md, sp))
    kaps = [("decay", kap_d, c.alpha)]
    growth = attack is not None and c.gamma is not None
    if growth:
        kap_g = as_array("certificate.multipliers_growth", c.multipliers_growth)
        check_real("certificate.gamma", c.gamma)
        Mg, _ = fam.blocks_numeric("att", Pt, w * kap_g, sp, 1.0 + c.gamma, lams)
        out["growth_max_eig"] = lmi.rel_max_eig(fam.decisive(Mg, sp))
        kaps.append(("growth", kap_g, -c.gamma))
    out["num_blocks"] = int(Md.shape[0])
    return _recheck_tail(out, c, P, kaps, growth, rho, vartheta, theta)


def _recheck_tail(out, c, P, kaps, growth, rho, vartheta, theta) -> dict:
    """The checks of :func:`recheck` that do not depend on how the LMI was evaluated."""
    out["P_min_eig"] = float(np.linalg.eigvalsh(0.5 * (P + P.T))[0])
    out["multipliers_ok"] = _multipliers_ok(c, kaps, rho, vartheta, theta)
    out["rates_ok"] = bool(0 < c.alpha < 1 and (c.gamma is None or c.gamma > -1))
    out["budget_ok"] = bool(
        c.budget is None
        or c.gamma is None
        or (out["rates_ok"] and c.budget <= budget_bound(c.alpha, c.gamma) * (1 + 1e-12))
    )
    out["holds"] = bool(
        out["decay_max_eig"] < 0
        and (not growth or out["growth_max_eig"] < 0)
        and out["P_min_eig"] > 0
        and out["multipliers_ok"]
        and out["rates_ok"]
        and out["budget_ok"]
    )
    return out


def _multipliers_ok(c: Certificate, kaps, rho, vartheta, theta) -> bool:
    """``κ ≥ 0`` (static) or inside the dynamic band ``[ϑ, ϑ + θ(ρ − rate)]`` (``μ`` weight 1)."""
    for _, kap, a in kaps:
        if kap.size == 0 or not np.all(kap >= 0):
            return False
        if c.scheme == "dynamic" and None not in (rho, vartheta, theta):
            lo, hi = vartheta, vartheta + theta * (rho - a)
            if not np.all((kap >= lo * (1 - 1e-9)) & (kap <= hi * (1 + 1e-9) + 1e-12)):
                return False
    return True
