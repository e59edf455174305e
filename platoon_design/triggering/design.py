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
from dataclasses import dataclass, field

import numpy as np

from .. import lmi
from .._checks import check_choice, check_real, check_type
from ..attacks import AttackBudget, GainAttack
from ..synthesis import GainDesign
from . import certificates as _cert
from . import paper as _paper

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


def _jsonable(v):
    """Replace non-finite floats by ``None`` and numpy scalars/arrays by Python objects (recursive)."""
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    if isinstance(v, (np.floating, float)):
        v = float(v)
        return v if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    return v


def _arr(a):
    return None if a is None else np.asarray(a, dtype=float).tolist()


@dataclass(frozen=True, eq=False)
class TriggeringDesign:
    """A triggering design with its certificate (or, for ``certificate="paper"``, its flags).

    Attributes
    ----------
    scheme : {"static", "dynamic"}
    certificate : {"lmi", "paper"}
    objective : str
    sigma : float
        Trigger threshold of (21)/(56).
    alpha, gamma : float
        Per-step decay (safe steps) and growth (attacked steps); ``gamma`` is ``None`` without
        an attack. For ``"paper"`` these are ``α̃`` (26) and ``γ̃`` (27) as published.
    budget : float or None
        Certified affected fraction (``"lmi"``), or the printed ratio of (25)/(64).
    P : ndarray (2, 2)
        ``V = δᵀ(I⊗P)δ`` (``+ Σμ_i`` for the dynamic rule).
    sound : bool
        ``False`` for the paper-faithful figures.
    caveat : str or None
        Why a result is not a certificate.
    conditions : dict
        The paper's conditions (43), (58)–(62) as printed and corrected (``"paper"``).
    margins : dict
        Independent re-check numbers (largest eigenvalue of each LMI at the reported rates,
        relative; the spectral limits ``alpha_spectral_bound`` and ``gamma_spectral_bound``).
    """

    scheme: str
    certificate: str
    objective: str
    sigma: float
    alpha: float | None
    gamma: float | None
    budget: float | None
    P: np.ndarray
    gain_design: GainDesign = field(repr=False)
    attack: GainAttack | None = field(default=None, repr=False)
    multipliers: str | None = None
    s1: float | None = field(default=None, repr=False)
    s2: float | None = field(default=None, repr=False)
    s3: float | None = field(default=None, repr=False)
    beta: float | None = field(default=None, repr=False)
    W1: float | None = field(default=None, repr=False)
    W2: float | None = field(default=None, repr=False)
    partial: float | None = field(default=None, repr=False)
    rho: float | None = field(default=None, repr=False)
    vartheta: float | None = field(default=None, repr=False)
    theta: float | None = field(default=None, repr=False)
    mu0: float | None = field(default=None, repr=False)
    sound: bool = True
    caveat: str | None = field(default=None, repr=False)
    conditions: dict = field(default_factory=dict, repr=False)
    paper: _paper.PaperFigures | None = field(default=None, repr=False)
    multipliers_decay: np.ndarray | None = field(default=None, repr=False)
    multipliers_growth: np.ndarray | None = field(default=None, repr=False)
    margins: dict = field(default_factory=dict, repr=False)
    solver_stats: lmi.SolverStats | None = field(default=None, repr=False)

    # ------------------------------------------------------------------ derived
    @property
    def sampling_time(self) -> float:
        return self.gain_design.model.sampling_time

    @property
    def K(self) -> np.ndarray:
        return self.gain_design.K

    @property
    def alpha_per_second(self) -> float | None:
        """``−ln(1 − α)/T``."""
        if self.alpha is None or not math.isfinite(self.alpha):
            return None
        return -math.log1p(-self.alpha) / self.sampling_time if self.alpha < 1 else math.inf

    @property
    def gamma_per_second(self) -> float | None:
        """``ln(1 + γ)/T``."""
        if self.gamma is None or not math.isfinite(self.gamma) or self.gamma <= -1:
            return None
        return math.log1p(self.gamma) / self.sampling_time

    def __repr__(self) -> str:
        def f(v):
            return "None" if v is None else f"{v:.6g}"

        extra = "" if self.sound else ", sound=False (as published)"
        mult = "" if self.multipliers is None else f", multipliers={self.multipliers!r}"
        return (
            f"TriggeringDesign(scheme={self.scheme!r}, certificate={self.certificate!r}{mult}, "
            f"sigma={f(self.sigma)}, alpha={f(self.alpha)}/step ({f(self.alpha_per_second)}/s), "
            f"gamma={f(self.gamma)}/step ({f(self.gamma_per_second)}/s), budget={f(self.budget)}{extra})"
        )

    # ------------------------------------------------------------------ JSON
    def to_dict(self) -> dict:
        """JSON-serialisable dictionary (non-finite numbers become ``None``)."""
        d = {
            "scheme": self.scheme,
            "certificate": self.certificate,
            "objective": self.objective,
            "sigma": self.sigma,
            "alpha": self.alpha,
            "gamma": self.gamma,
            "budget": self.budget,
            "P": _arr(self.P),
            "gain_design": self.gain_design.to_dict(),
            "attack": None if self.attack is None else self.attack.to_dict(),
            "multipliers": self.multipliers,
            "s1": self.s1, "s2": self.s2, "s3": self.s3, "beta": self.beta,
            "W1": self.W1, "W2": self.W2, "partial": self.partial,
            "rho": self.rho, "vartheta": self.vartheta, "theta": self.theta, "mu0": self.mu0,
            "sound": self.sound,
            "caveat": self.caveat,
            "conditions": self.conditions,
            "paper": None if self.paper is None else self.paper.to_dict(),
            "multipliers_decay": _arr(self.multipliers_decay),
            "multipliers_growth": _arr(self.multipliers_growth),
            "margins": self.margins,
            "solver_stats": None if self.solver_stats is None else self.solver_stats.to_dict(),
            "alpha_per_second": self.alpha_per_second,
            "gamma_per_second": self.gamma_per_second,
        }
        return _jsonable(d)

    @classmethod
    def from_dict(cls, data: dict) -> TriggeringDesign:
        d = dict(data)
        d.pop("alpha_per_second", None)
        d.pop("gamma_per_second", None)
        d["P"] = np.asarray(d["P"], dtype=float)
        d["gain_design"] = GainDesign.from_dict(d["gain_design"])
        d["attack"] = None if d.get("attack") is None else GainAttack.from_dict(d["attack"])
        d["paper"] = None if d.get("paper") is None else _paper.PaperFigures.from_dict(d["paper"])
        for k in ("multipliers_decay", "multipliers_growth"):
            if d.get(k) is not None:
                d[k] = np.asarray(d[k], dtype=float)
        if d.get("solver_stats") is not None:
            d["solver_stats"] = lmi.SolverStats.from_dict(d["solver_stats"])
        return cls(**d)

    def __eq__(self, other) -> bool:
        return isinstance(other, TriggeringDesign) and self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]


# ---------------------------------------------------------------------------- design
def design_triggering(
    gain_design: GainDesign,
    *,
    scheme: str = "static",
    attack: GainAttack | None = _DEFAULT_ATTACK,
    objective: str = "max_decay",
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
        ``None`` certifies the decay only (no ``γ``, no budget).
    objective : {"max_decay", "max_budget", "max_sigma"}
        ``"lmi"``: maximise the decay ``α`` (then minimise ``γ`` at it), maximise the certified
        budget over the ``α``–``γ`` trade-off, or maximise ``σ`` (fewest broadcasts) subject
        to the required budget ``budget.affected_fraction(delta_star)``. Rates and budget are
        non-increasing in ``σ``, so without ``sigma`` the first two use ``σ = 0`` (the optimum
        over ``σ``; broadcast every step). ``"paper"``: what ``W_1`` and ``β`` maximise — the
        threshold (21), ``α̃`` (26) or the printed ratio (25)/(64).
    certificate : {"lmi", "paper"}
    sigma : float, optional
        Trigger threshold ``σ ≥ 0`` (``"lmi"``; ``σ = 0`` is the broadcast-every-step limit).
        Not allowed with ``objective="max_sigma"`` or ``certificate="paper"`` (there ``σ``
        comes from (21)).
    multipliers : {"auto", "per_vehicle", "aggregated"}
        ``"lmi"`` only. The aggregated LMI is more conservative but decouples into ``4×4``
        blocks at ``λ_min(H)``, ``λ_max(H)`` (any ``N``).
    budget : AttackBudget, optional
        Required budget for ``objective="max_sigma"``.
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

    Examples
    --------
    >>> from platoon_design import Topology, design_gains
    >>> gd = design_gains(Topology.bidirectional(6), xi=0.98 ** 0.5)
    >>> d = design_triggering(gd, multipliers="aggregated")
    >>> d.sound, round(d.alpha, 4), d.budget < 0.0267
    (True, 0.0199, True)
    >>> p = design_triggering(gd, certificate="paper")
    >>> p.sound, p.sigma < 1e-12
    (False, True)
    """
    check_type("gain_design", gain_design, GainDesign)
    scheme = check_choice("scheme", scheme, ("static", "dynamic"))
    check_type("attack", attack, GainAttack, allow_none=True)
    objective = check_choice("objective", objective, ("max_decay", "max_budget", "max_sigma"))
    certificate = check_choice("certificate", certificate, ("lmi", "paper"))
    check_type("budget", budget, AttackBudget, allow_none=True)
    delta_star = check_real("delta_star", delta_star, low=0.0)
    if attack is not None:
        attack.target_mask(gain_design.topology.n)  # unknown vehicles -> ValueError naming targets
    dyn = {"rho": rho, "vartheta": vartheta, "theta": theta, "mu0": mu0}
    if scheme == "dynamic":
        dyn = {k: (PAPER_DYNAMIC[k] if v is None else v) for k, v in dyn.items()}
        dyn["mu0"] = check_real("mu0", dyn["mu0"], low=0.0, low_open=True)
    else:
        for k, v in dyn.items():
            if v is not None:
                raise ValueError(f"{k} applies to scheme='dynamic' only")

    if certificate == "paper":
        if sigma is not None:
            raise ValueError("sigma: certificate='paper' computes sigma from (21); do not give it")
        if budget is not None:
            raise ValueError("budget applies to certificate='lmi', objective='max_sigma' only")
        if multipliers != "auto":
            raise ValueError("multipliers applies to certificate='lmi' only")
        kw = {} if scheme == "static" else {k: dyn[k] for k in ("rho", "vartheta", "theta", "mu0")}
        fig = _paper.paper_figures(
            gain_design, scheme=scheme, attack=attack, objective=objective,
            partial=0.01 if partial is None else partial, W1=W1, beta=beta, **kw,
        )
        alpha = fig.alpha_tilde if scheme == "static" else fig.Gamma_printed
        return TriggeringDesign(
            scheme=scheme, certificate="paper", objective=objective, sigma=fig.sigma,
            alpha=alpha, gamma=fig.gamma_tilde, budget=fig.ratio, P=gain_design.P,
            gain_design=gain_design, attack=attack, multipliers=None,
            s1=fig.s1, s2=fig.s2, s3=fig.s3, beta=fig.beta, W1=fig.W1, W2=fig.W2, partial=fig.partial,
            sound=False, caveat=fig.caveat, conditions=fig.conditions, paper=fig,
            margins={"lyapunov_margin_29": fig.lyapunov_margin, "alpha_corrected": fig.alpha_corrected},
            **({} if scheme == "static" else {k: dyn[k] for k in dyn}),
        )

    for name, v in (("partial", partial), ("W1", W1), ("beta", beta)):
        if v is not None:
            raise ValueError(f"{name} applies to certificate='paper' only")
    required = None
    if objective == "max_sigma":
        if sigma is not None:
            raise ValueError("sigma must be None with objective='max_sigma' (sigma is the result)")
        if budget is None:
            raise ValueError("objective='max_sigma' needs budget= (an AttackBudget) and delta_star=")
        required = budget.affected_fraction(delta_star)
    elif budget is not None:
        raise ValueError("budget applies to objective='max_sigma' only; use secure_consensus() to check one")
    cert = _cert.certify(
        gain_design, sigma=sigma, attack=attack,
        scheme=scheme, multipliers=multipliers, objective=objective, required_budget=required,
        rho=dyn["rho"], vartheta=dyn["vartheta"], theta=dyn["theta"], solver=solver, tol=tol,
    )
    return TriggeringDesign(
        scheme=scheme, certificate="lmi", objective=objective, sigma=cert.sigma,
        alpha=cert.alpha, gamma=cert.gamma, budget=cert.budget, P=cert.P,
        gain_design=gain_design, attack=attack, multipliers=cert.multipliers,
        sound=True, multipliers_decay=cert.multipliers_decay,
        multipliers_growth=cert.multipliers_growth, margins=cert.margins,
        solver_stats=cert.solver_stats, **({} if scheme == "static" else dyn),
    )


# ---------------------------------------------------------------------------- verdict
@dataclass(frozen=True)
class SecureConsensusVerdict:
    """Both sides of a secure-consensus condition and what it rests on.

    Attributes
    ----------
    holds : bool
        ``affected_fraction < bound``.
    affected_fraction : float
        Left side ``r = τ₀ + Δ*f₀``.
    bound : float
        Right side: the certified budget (``"lmi"``) or the printed ratio of (25)/(64).
    basis : str
        The theorem or certificate used.
    sound : bool
        ``False`` when the basis is the paper's unsound theorem.
    decay_per_step, decay_per_second : float or None
        ``κ = a − r(a + g)`` of the bound ``V(n) ≤ C e^{−κn} V(0)`` (``"lmi"``).
    constant : float or None
        ``C = ((1 + γ)/(1 − α))^{(ζ₀ + Δ*F₀)/T}``.
    failed_conditions : tuple of str
        For a paper design: the theorem's other hypotheses that fail as printed ((43), (58),
        (61), (62), ``α̃ > 0`` / ``Γ̃ > 0``); ``holds`` is ``False`` when any fails.
    """

    holds: bool
    affected_fraction: float
    bound: float | None
    basis: str
    sound: bool
    alpha: float | None
    gamma: float | None
    decay_per_step: float | None
    decay_per_second: float | None
    constant: float | None
    budget: AttackBudget
    delta_star: float
    caveat: str | None = None
    failed_conditions: tuple[str, ...] = ()

    @property
    def lhs(self) -> float:
        return self.affected_fraction

    @property
    def rhs(self) -> float | None:
        return self.bound

    def to_dict(self) -> dict:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        d["budget"] = self.budget.to_dict()
        return _jsonable(d)

    @classmethod
    def from_dict(cls, data: dict) -> SecureConsensusVerdict:
        d = dict(data)
        d["budget"] = AttackBudget.from_dict(d["budget"])
        d["failed_conditions"] = tuple(d.get("failed_conditions", ()))
        return cls(**d)


def secure_consensus(
    triggering_design: TriggeringDesign, budget: AttackBudget, delta_star: float
) -> SecureConsensusVerdict:
    r"""Check the secure-consensus condition ``τ₀ + Δ*f₀ < bound`` for a design and a budget.

    For a rigorous design the bound is the discrete-time budget of the certificate and the
    verdict also gives the guaranteed decay ``V(n) ≤ C e^{−κn} V(0)``; for a paper design it is
    Theorem 1's (25) or Theorem 2's (64) as printed, flagged unsound, and it holds only if the
    theorem's other printed hypotheses hold too (listed in ``failed_conditions`` otherwise;
    the paper's (59)–(60) are a derivation step and (43) under attack is expected to fail
    (Remark 2): neither is counted).

    Parameters
    ----------
    triggering_design : TriggeringDesign
    budget : AttackBudget
    delta_star : float
        ``Δ*`` in seconds.

    Returns
    -------
    SecureConsensusVerdict

    Examples
    --------
    >>> from platoon_design import AttackBudget, Topology, design_gains
    >>> gd = design_gains(Topology.bidirectional(6), xi=0.98 ** 0.5)
    >>> d = design_triggering(gd, multipliers="aggregated")
    >>> v = secure_consensus(d, AttackBudget.paper_example1(), 0.4)
    >>> v.holds, round(v.affected_fraction, 2)
    (False, 0.14)
    """
    check_type("triggering_design", triggering_design, TriggeringDesign)
    check_type("budget", budget, AttackBudget)
    delta_star = check_real("delta_star", delta_star, low=0.0)
    d = triggering_design
    r = budget.affected_fraction(delta_star)
    if d.certificate == "paper":
        basis = (
            "Theorem 1, condition (25), as published" if d.scheme == "static"
            else "Theorem 2, condition (64), as published"
        )
        bound = d.budget
        failed = [
            k for k, c in d.conditions.items()
            if isinstance(c, dict) and "holds" in c and not c["holds"]
            and "corrected" not in k and "attacked" not in k and not k.startswith("(59)")
        ]
        if not (d.alpha is not None and d.alpha > 0):
            failed.append("alpha~ > 0" if d.scheme == "static" else "(63) Gamma~ > 0")
        holds = bool(bound is not None and math.isfinite(bound) and r < bound and not failed)
        return SecureConsensusVerdict(
            holds=holds, affected_fraction=r, bound=bound, basis=basis, sound=False,
            alpha=d.alpha, gamma=d.gamma, decay_per_step=None, decay_per_second=None,
            constant=None, budget=budget, delta_star=delta_star, caveat=d.caveat,
            failed_conditions=tuple(failed),
        )
    if d.gamma is None:
        raise ValueError("triggering_design: certified without an attack; design it with attack=GainAttack(...)")
    a = -math.log1p(-d.alpha)
    g = math.log1p(d.gamma)
    T = d.sampling_time
    if a + g <= 0:
        kappa, C = a, 1.0
    else:
        kappa = a - r * (a + g)
        C = math.exp((g + a) * (budget.zeta0 + delta_star * budget.F0) / T)
    bound = _cert.budget_bound(d.alpha, d.gamma)
    basis = (
        f"one-step S-procedure certificate ({d.scheme} rule, {d.multipliers} multipliers, one P), "
        "discrete-time budget r < ln(1/(1-alpha)) / (ln(1/(1-alpha)) + ln(1+gamma))"
    )
    return SecureConsensusVerdict(
        holds=bool(r < bound), affected_fraction=r, bound=bound, basis=basis, sound=True,
        alpha=d.alpha, gamma=d.gamma, decay_per_step=kappa, decay_per_second=kappa / T,
        constant=C, budget=budget, delta_star=delta_star,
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
        from ..synthesis import design_gains

        gain_design = design_gains(Topology.bidirectional(6), xi=math.sqrt(0.98))
    check_type("gain_design", gain_design, GainDesign)
    check_type("attack", attack, GainAttack)
    multipliers = check_choice("multipliers", multipliers, ("aggregated", "per_vehicle"))
    lim = _cert.spectral_limits(gain_design, attack)
    f_sig = _paper.paper_figures(gain_design, attack=attack, objective="max_sigma", partial=partial)
    f_dec = _paper.paper_figures(gain_design, attack=attack, objective="max_decay", partial=partial)
    f_bud = _paper.paper_figures(gain_design, attack=attack, objective="max_budget", partial=partial)
    f_dyn = _paper.paper_figures(gain_design, scheme="dynamic", attack=attack, objective="max_sigma",
                                 partial=partial, **PAPER_DYNAMIC)
    common = {"attack": attack, "multipliers": multipliers, "solver": solver}
    r_dec = design_triggering(gain_design, sigma=0.0, **common)
    r_bud = design_triggering(gain_design, sigma=0.0, objective="max_budget", **common)
    r_paper_sig = design_triggering(gain_design, sigma=f_sig.sigma, **common)
    dyn = {k: PAPER_DYNAMIC[k] for k in ("rho", "vartheta", "theta", "mu0")}
    r_dyn = design_triggering(gain_design, scheme="dynamic", sigma=0.0, **common, **dyn)
    sig_max = _cert.largest_sigma(gain_design, multipliers=multipliers, solver=solver)
    c = f_dyn.conditions
    return [
        {
            "key": "s_values", "quantity": "s1, s2, s3 of (22)-(24) (W1 maximising sigma)",
            "paper_formula": (f_sig.s1, f_sig.s2, f_sig.s3), "rigorous": None, "limit": None,
            "note": "reading of the module paper.py; B'PA ∝ K makes the nominal matrices symmetric",
        },
        {
            "key": "sigma", "quantity": "static trigger threshold sigma",
            "paper_formula": f_sig.sigma, "rigorous": sig_max, "limit": None,
            "note": "paper: (21) at the best W1 and beta (no larger sigma exists); rigorous: largest "
            "sigma with a certified decay alpha > 0",
        },
        {
            "key": "alpha", "quantity": "decay per step on safe steps",
            "paper_formula": f_dec.alpha_tilde, "rigorous": r_dec.alpha, "limit": lim["alpha_max"],
            "note": "paper: (26) at the W1, beta maximising it; rigorous: sigma = 0 (the paper's sigma "
            f"gives {r_paper_sig.alpha:.6g}); limit 1 - rho(nominal)^2",
        },
        {
            "key": "alpha_corrected", "quantity": "Theorem 1 decay with a valid lower bound of |q^|",
            "paper_formula": f_dec.alpha_corrected, "rigorous": r_dec.alpha, "limit": lim["alpha_max"],
            "note": "flaw 1 repaired: |q^| >= lambda1 |delta| / (1 + lambda1 sqrt(sigma)); "
            f"(29) margin {f_dec.lyapunov_margin:.3g} (<= 0: valid)",
        },
        {
            "key": "gamma", "quantity": "growth per step on attacked steps",
            "paper_formula": f_dec.gamma_tilde, "rigorous": r_dec.gamma, "limit": lim["gamma_min"],
            "note": "paper: (27) is negative whenever defined (it claims decay under a destabilising "
            "gain); rigorous: same P as alpha; limit rho(attacked)^2 - 1",
        },
        {
            "key": "budget", "quantity": "certified affected fraction r = tau0 + delta*·f0",
            "paper_formula": f_sig.ratio, "rigorous": r_bud.budget, "limit": lim["budget_max"],
            "note": "paper: alpha~/(alpha~ + gamma~) of (25) for the sigma-maximising W1, beta (choosing "
            f"W1, beta to maximise it instead drives it to {f_bud.ratio:.3g}: alpha~ + gamma~ -> 0); "
            f"rigorous: best over the alpha-gamma trade-off at sigma = 0 (alpha {r_bud.alpha:.6g}, "
            f"gamma {r_bud.gamma:.6g}); limit: separate Lyapunov functions for the two phases (not a "
            "valid certificate)",
        },
        {
            "key": "Gamma", "quantity": "dynamic rule decay Gamma~ (63)",
            "paper_formula": f_dyn.Gamma_printed, "rigorous": r_dyn.alpha, "limit": min(lim["alpha_max"], dyn["rho"]),
            "note": f"printed min{{alpha~, alpha1}} = alpha~; corrected min{{alpha1, alpha2}} = "
            f"{f_dyn.Gamma_corrected:.6g} (alpha2 = {f_dyn.alpha2:.6g}); rigorous: V = delta'(I⊗P)delta "
            "+ sum mu_i at sigma = 0",
        },
        {
            "key": "condition_62", "quantity": "condition (62) (printed / corrected)",
            "paper_formula": (c["(62) as printed"]["holds"], c["(62) corrected"]["holds"]),
            "rigorous": None, "limit": None,
            "note": f"printed -theta*rho + vartheta = {c['(62) as printed']['lhs']:.6g} > s2/beta + s3 = "
            f"{c['(62) as printed']['rhs']:.6g}; corrected needs theta > {c['theta_needed']:.3g}",
        },
        {
            "key": "budget_dynamic", "quantity": "dynamic-rule budget (64)",
            "paper_formula": f_dyn.ratio, "rigorous": r_dyn.budget, "limit": lim["budget_max"],
            "note": "paper: Gamma~/(Gamma~ + gamma~) with the printed Gamma~; rigorous: dynamic certificate",
        },
    ]
