r"""The secure-consensus condition of a triggering design: :func:`secure_consensus`.

For a rigorous design the bound is the certified discrete-time budget
(:func:`~platoon_design.triggering.limits.budget_bound`); for a paper design it is Theorem 1's
(25) or Theorem 2's (64) as printed, flagged unsound.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .. import _serial
from .._checks import check_real, check_type
from ..attacks import AttackBudget
from .limits import budget_bound
from .result import TriggeringDesign

__all__ = ["SecureConsensusVerdict", "secure_consensus"]


@dataclass(frozen=True)
class SecureConsensusVerdict(_serial.Record):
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

    _codec_write = _serial.codec(finite=True)

    @property
    def lhs(self) -> float:
        return self.affected_fraction

    @property
    def rhs(self) -> float | None:
        return self.bound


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
    >>> from platoon_design import AttackBudget, Topology, design_gains, design_triggering
    >>> gd = design_gains(Topology.bidirectional(6), xi=0.98 ** 0.5)
    >>> d = design_triggering(gd, sigma=0.0)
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
            "Theorem 1, condition (25), as published"
            if d.scheme == "static"
            else "Theorem 2, condition (64), as published"
        )
        bound = d.budget
        failed = [
            k
            for k, c in d.conditions.items()
            if isinstance(c, dict)
            and "holds" in c
            and not c["holds"]
            and "corrected" not in k
            and "attacked" not in k
            and not k.startswith("(59)")
        ]
        if not (d.alpha is not None and d.alpha > 0):
            failed.append("alpha~ > 0" if d.scheme == "static" else "(63) Gamma~ > 0")
        holds = bool(bound is not None and math.isfinite(bound) and r < bound and not failed)
        return SecureConsensusVerdict(
            holds=holds,
            affected_fraction=r,
            bound=bound,
            basis=basis,
            sound=False,
            alpha=d.alpha,
            gamma=d.gamma,
            decay_per_step=None,
            decay_per_second=None,
            constant=None,
            budget=budget,
            delta_star=delta_star,
            caveat=d.caveat,
            failed_conditions=tuple(failed),
        )
    if d.gamma is None:
        raise ValueError(
            "triggering_design: certified without an attack; design it with attack=GainAttack(...)"
        )
    a = -math.log1p(-d.alpha)
    g = math.log1p(d.gamma)
    T = d.sampling_time
    if a + g <= 0:
        kappa, C = a, 1.0
    else:
        kappa = a - r * (a + g)
        steps = budget.per_step(T)  # c = (ζ₀ + Δ*F₀)/T affected steps of slack
        log_c = (g + a) * (steps.zeta + delta_star * steps.F / T)
        C = math.exp(log_c) if log_c < 709.0 else math.inf  # beyond: overflows a float
    bound = budget_bound(d.alpha, d.gamma)
    basis = (
        f"one-step S-procedure certificate ({d.scheme} rule, {d.multipliers} multipliers, one P), "
        "discrete-time budget r < ln(1/(1-alpha)) / (ln(1/(1-alpha)) + ln(1+gamma))"
    )
    return SecureConsensusVerdict(
        holds=bool(r < bound),
        affected_fraction=r,
        bound=bound,
        basis=basis,
        sound=True,
        alpha=d.alpha,
        gamma=d.gamma,
        decay_per_step=kappa,
        decay_per_second=kappa / T,
        constant=C,
        budget=budget,
        delta_star=delta_star,
    )
