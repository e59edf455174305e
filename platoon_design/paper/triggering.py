"""Triggering design and Theorems 1–2 (Section III–IV): Example 1's α̃, γ̃, Γ̃, (25), (64).

:func:`triggering_rows` returns one row per figure the paper prints for its triggering design,
built on :func:`platoon_design.triggering.paper_vs_rigorous` (what the paper's formulas give,
what can be certified, and the hard limit of any one-step quadratic certificate) and
:func:`platoon_design.triggering.secure_consensus` (the two theorem conditions).

Setup: the paper's example — BD, N = 6, T = 0.2 s, K from (16) with ξ² = 0.98, W = I,
∂ = 0.01, attacked k_v = 3.25 on every follower, dynamic parameters ρ = 0.1, ϑ = 0.6, θ = 90,
μ₀ = 20, budget of Example 1 (τ₀ = 0.12, f₀ = 0.05, with the printed ζ₀/τ₀ swap undone) and
the paper's Δ* (0.4 s static, 0.8 s dynamic). The rigorous column uses the aggregated
S-procedure multipliers (fast, the more conservative variant); the tolerance row brackets the
reference attack's dwell-time class with :func:`platoon_design.tolerance.attack_tolerance`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .. import AttackBudget, AttackSequence, Topology, design_gains
from ..tolerance import attack_tolerance
from ..triggering import design_triggering, paper_vs_rigorous, secure_consensus
from .rows import fill, row
from .values import agrees, printed, value

__all__ = ["triggering_rows"]


def _g(x, digits: int = 4) -> str:
    if x is None:
        return "–"
    if isinstance(x, str):
        return x
    if isinstance(x, bool):
        return "holds" if x else "fails"
    if isinstance(x, (tuple, list)):
        return ", ".join(_g(v, digits) for v in x)
    return f"{x:.{digits}g}"


def _reproduced(key: str, x) -> str:
    return "reproduced" if agrees(printed("triggering", key), x) else "not reproducible"


@dataclass(frozen=True)
class _Figure:
    """A row on one figure of :func:`~platoon_design.triggering.paper_vs_rigorous`.

    ``toolbox`` and ``why`` are templates (:func:`.rows.fill`, numbers as :func:`_g`) over that
    row (``paper_formula``, ``rigorous``, ``limit``, ``note``) and ``arith``, the ratio
    ``printed[arith]/(printed[arith] + printed["gamma"])``. ``printed``: the published figure
    (the paper column); the status compares it with the formula's value unless ``status`` is
    given.
    """

    quantity: str
    key: str
    toolbox: str
    why: str
    printed: str = ""
    status: str = ""
    arith: str = ""


_SIGMA_WHY = (
    "with s2 ≫ s1 no W1, β gives more: the scheme as designed broadcasts every step, so "
    "the paper's simulations must have used another σ"
)
_ALPHA_WHY = (
    "(26) gives far less at every W1, β; and no one-step quadratic certificate can exceed "
    "1 − ρ(nominal)² (the limit), which is below the printed value"
)
_GAMMA_WHY = (
    "(27) is negative (it claims decay under a destabilising gain); every certificate "
    "needs γ ≥ ρ(attacked)² − 1 (the limit), above the printed value"
)
_RATIO_WHY = (
    "correct arithmetic on values that (26)–(27) do not give; the certified discrete-time "
    "budget is ln(1/(1−α))/(ln(1/(1−α)) + ln(1+γ))"
)

#: Section III's figures (static rule, Theorem 1), in the order of the table.
_STATIC = (
    _Figure(
        "s1, s2, s3 of (22)–(24)",
        "s_values",
        "{paper_formula}",
        "W, W1, W2 read as scalars; s1 = W1/λN²; the W1 that maximises σ",
        status="computed",
    ),
    _Figure(
        "static threshold σ of (21), ∂ = 0.01",
        "sigma",
        "(21): {paper_formula:3}; largest certified σ: {rigorous:3}",
        _SIGMA_WHY,
        status="computed",
    ),
    _Figure(
        "α̃ (26), case 1",
        "alpha",
        "(26): {paper_formula:3}; certified: {rigorous}; limit: {limit}",
        _ALPHA_WHY,
        printed="alpha",
    ),
    _Figure(
        "γ̃ (27), k_v = 3.25",
        "gamma",
        "(27): {paper_formula:3}; certified: {rigorous}; limit: ≥ {limit}",
        _GAMMA_WHY,
        printed="gamma",
    ),
    _Figure(
        "α̃/(α̃ + γ̃), (25)",
        "budget",
        "on the printed α̃, γ̃: {arith:.4f}; (25) from (26)–(27): {paper_formula:3}; "
        "certified budget: {rigorous}; limit: {limit}",
        _RATIO_WHY,
        printed="ratio",
        status="arithmetic only",
        arith="alpha",
    ),
)
#: Section IV's figures (dynamic rule, Theorem 2), in the order of the table.
_DYNAMIC = (
    _Figure(
        "Γ̃ (63), case 2",
        "Gamma",
        "(63) as printed: {paper_formula:3}; certified: {rigorous}",
        "printed Γ̃ = min{{α̃, α1}}; corrected min{{α1, α2}} is negative: {note}",
        printed="Gamma",
    ),
    _Figure(
        "Γ̃/(Γ̃ + γ̃), (64)",
        "budget_dynamic",
        "on the printed Γ̃, γ̃: {arith:.4f}; (64) from (63), (27): {paper_formula:3}; "
        "certified: {rigorous}",
        "correct arithmetic on values the formulas do not give",
        printed="ratio_dynamic",
        status="arithmetic only",
        arith="Gamma",
    ),
)


def _figure_row(spec: _Figure, rows: dict) -> dict:
    r = dict(rows[spec.key])
    if spec.arith:
        num, gamma = value("triggering", spec.arith), value("triggering", "gamma")
        r["arith"] = num / (num + gamma)
    paper = _g(value("triggering", spec.printed)) if spec.printed else "– (not printed)"
    status = spec.status or _reproduced(spec.printed, r["paper_formula"])
    toolbox, why = (fill(t, r, number=_g) for t in (spec.toolbox, spec.why))
    return row(spec.quantity, paper, toolbox, status, why)


def _budget_row(budget: AttackBudget, ds_static: float) -> dict:
    return row(
        "Example 1 budget (ζ0, τ0, F0, f0)",
        printed("triggering", "budget_printed"),
        f"ζ0 = {budget.zeta0:g}, τ0 = {budget.tau0:g}, F0 = {budget.F0:g}, f0 = {budget.f0:g}",
        "printed swapped",
        "Assumption 2 needs τ0 < 1, and the paper's own τ0 + Δ*f0 = "
        f"{printed('triggering', 'affected_fraction')} (Δ* = {ds_static:g} s) needs "
        f"τ0 = {budget.tau0:g}: with the swap undone it is "
        f"{budget.affected_fraction(ds_static):.2f}",
    )


def _theorem_rows(gd, budget: AttackBudget) -> list[dict]:
    static = design_triggering(gd, sigma=0.0, objective="max_budget", multipliers="aggregated")
    dynamic = design_triggering(
        gd, scheme="dynamic", sigma=0.0, objective="max_budget", multipliers="aggregated"
    )
    out = []
    for scheme, design, ratio in (
        ("static", static, printed("triggering", "ratio")),
        ("dynamic", dynamic, printed("triggering", "ratio_dynamic")),
    ):
        ds = value("triggering", "delta_star", scheme)
        v = secure_consensus(design, budget, ds)
        theorem = "Theorem 1, (25)" if scheme == "static" else "Theorem 2, (64)"
        out.append(
            row(
                f"{theorem}: τ0 + Δ*f0 < bound",
                f"{budget.affected_fraction(ds):.2f} < {ratio} (holds)",
                f"r = {v.affected_fraction:.2f} against the certified bound {v.bound:.4f}: "
                + ("holds" if v.holds else "fails"),
                "supported" if v.holds else "not supported",
                f"the theorem's proof is not sound (four errors, see the tutorial); the rigorous "
                f"{scheme}-rule certificate covers only {v.bound:.4f} of the time",
            )
        )
    return out


def _tolerance_row(gd) -> dict:
    bracket = attack_tolerance(gd, attack=AttackSequence.reference(), family="dwell")
    q = bracket.query
    return row(
        f"secure consensus under the reference attack D({q['max_attack']}, {q['min_gap']})",
        "holds (Theorem 1, simulated)",
        f"{bracket.status}: episode certificate up to {bracket.certified_budget:.4f}, "
        f"counterexample from {bracket.falsified_budget:.4f} "
        f"(one-step certificate: {bracket.one_step_budget:.4f})",
        "holds, on other grounds" if bracket.status == "certified" else bracket.status,
        "the paper's proof does not establish it, but a path-complete Lyapunov function "
        "over the dwell-time class (attacks of at most a steps, gaps of at least g) does; "
        "the worst-case periodic schedule just above the certified fraction diverges",
    )


def _condition_62_row(c62: dict) -> dict:
    holds_printed, holds_corrected = c62["paper_formula"]
    return row(
        "condition (62), θ = 90",
        "satisfied",
        f"as printed: {_g(holds_printed)}; corrected: {_g(holds_corrected)}",
        "reproduced" if holds_printed else "not reproducible",
        c62["note"],
    )


def triggering_rows() -> list[dict]:
    """Paper versus toolbox for the triggering design and Theorems 1–2 (Example 1)."""
    gd = design_gains(Topology.bidirectional(6), xi=math.sqrt(0.98))
    rows = {r["key"]: r for r in paper_vs_rigorous(gd)}
    budget = AttackBudget.paper_example1()
    out = [_budget_row(budget, value("triggering", "delta_star", "static"))]
    out += [_figure_row(spec, rows) for spec in _STATIC]
    out += _theorem_rows(gd, budget)
    out.append(_tolerance_row(gd))
    out += [_figure_row(spec, rows) for spec in _DYNAMIC]
    out.append(_condition_62_row(rows["condition_62"]))
    return out
