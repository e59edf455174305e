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

from .. import AttackBudget, AttackSequence, Topology, design_gains
from ..tolerance import attack_tolerance
from ..triggering import design_triggering, paper_vs_rigorous, secure_consensus
from .rows import row
from .values import agrees, printed, value

__all__ = ["triggering_rows"]


def _g(x, digits: int = 4) -> str:
    if x is None:
        return "–"
    if isinstance(x, bool):
        return "holds" if x else "fails"
    if isinstance(x, (tuple, list)):
        return ", ".join(_g(v, digits) for v in x)
    return f"{x:.{digits}g}"


def _reproduced(key: str, x) -> str:
    return "reproduced" if agrees(printed("triggering", key), x) else "not reproducible"


def triggering_rows() -> list[dict]:
    """Paper versus toolbox for the triggering design and Theorems 1–2 (Example 1)."""
    gd = design_gains(Topology.bidirectional(6), xi=math.sqrt(0.98))
    rows = {r["key"]: r for r in paper_vs_rigorous(gd)}
    budget = AttackBudget.paper_example1()
    paper = {k: value("triggering", k) for k in ("alpha", "gamma", "ratio", "Gamma")}
    paper["ratio_dynamic"] = value("triggering", "ratio_dynamic")
    ds_static = value("triggering", "delta_star", "static")
    out = [
        row(
            "Example 1 budget (ζ0, τ0, F0, f0)",
            printed("triggering", "budget_printed"),
            f"ζ0 = {budget.zeta0:g}, τ0 = {budget.tau0:g}, F0 = {budget.F0:g}, f0 = {budget.f0:g}",
            "printed swapped",
            "Assumption 2 needs τ0 < 1, and the paper's own τ0 + Δ*f0 = "
            f"{printed('triggering', 'affected_fraction')} (Δ* = {ds_static:g} s) needs "
            f"τ0 = {budget.tau0:g}: with the swap undone it is "
            f"{budget.affected_fraction(ds_static):.2f}",
        )
    ]

    s = rows["s_values"]["paper_formula"]
    out.append(
        row(
            "s1, s2, s3 of (22)–(24)",
            "– (not printed)",
            _g(s),
            "computed",
            "W, W1, W2 read as scalars; s1 = W1/λN²; the W1 that maximises σ",
        )
    )
    sig = rows["sigma"]
    out.append(
        row(
            "static threshold σ of (21), ∂ = 0.01",
            "– (not printed)",
            f"(21): {_g(sig['paper_formula'], 3)}; largest certified σ: {_g(sig['rigorous'], 3)}",
            "computed",
            "with s2 ≫ s1 no W1, β gives more: the scheme as designed broadcasts every step, so "
            "the paper's simulations must have used another σ",
        )
    )
    a = rows["alpha"]
    out.append(
        row(
            "α̃ (26), case 1",
            _g(paper["alpha"]),
            f"(26): {_g(a['paper_formula'], 3)}; certified: {_g(a['rigorous'])}; "
            f"limit: {_g(a['limit'])}",
            _reproduced("alpha", a["paper_formula"]),
            "(26) gives far less at every W1, β; and no one-step quadratic certificate can exceed "
            "1 − ρ(nominal)² (the limit), which is below the printed value",
        )
    )
    g = rows["gamma"]
    out.append(
        row(
            "γ̃ (27), k_v = 3.25",
            _g(paper["gamma"]),
            f"(27): {_g(g['paper_formula'], 3)}; certified: {_g(g['rigorous'])}; "
            f"limit: ≥ {_g(g['limit'])}",
            _reproduced("gamma", g["paper_formula"]),
            "(27) is negative (it claims decay under a destabilising gain); every certificate "
            "needs γ ≥ ρ(attacked)² − 1 (the limit), above the printed value",
        )
    )
    b = rows["budget"]
    arith = paper["alpha"] / (paper["alpha"] + paper["gamma"])
    out.append(
        row(
            "α̃/(α̃ + γ̃), (25)",
            _g(paper["ratio"]),
            f"on the printed α̃, γ̃: {arith:.4f}; (25) from (26)–(27): {_g(b['paper_formula'], 3)}; "
            f"certified budget: {_g(b['rigorous'])}; limit: {_g(b['limit'])}",
            "arithmetic only",
            "correct arithmetic on values that (26)–(27) do not give; the certified discrete-time "
            "budget is ln(1/(1−α))/(ln(1/(1−α)) + ln(1+γ))",
        )
    )
    static = design_triggering(gd, sigma=0.0, objective="max_budget", multipliers="aggregated")
    dynamic = design_triggering(
        gd, scheme="dynamic", sigma=0.0, objective="max_budget", multipliers="aggregated"
    )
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
    ref = AttackSequence.reference()
    bracket = attack_tolerance(gd, attack=ref, family="dwell")
    q = bracket.query
    out.append(
        row(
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
    )
    G = rows["Gamma"]
    out.append(
        row(
            "Γ̃ (63), case 2",
            _g(paper["Gamma"]),
            f"(63) as printed: {_g(G['paper_formula'], 3)}; certified: {_g(G['rigorous'])}",
            _reproduced("Gamma", G["paper_formula"]),
            "printed Γ̃ = min{α̃, α1}; corrected min{α1, α2} is negative: " + G["note"],
        )
    )
    bd = rows["budget_dynamic"]
    arith_d = paper["Gamma"] / (paper["Gamma"] + paper["gamma"])
    out.append(
        row(
            "Γ̃/(Γ̃ + γ̃), (64)",
            _g(paper["ratio_dynamic"]),
            f"on the printed Γ̃, γ̃: {arith_d:.4f}; (64) from (63), (27): "
            f"{_g(bd['paper_formula'], 3)}; certified: {_g(bd['rigorous'])}",
            "arithmetic only",
            "correct arithmetic on values the formulas do not give",
        )
    )
    c62 = rows["condition_62"]
    out.append(
        row(
            "condition (62), θ = 90",
            "satisfied",
            f"as printed: {_g(c62['paper_formula'][0])}; corrected: {_g(c62['paper_formula'][1])}",
            "reproduced" if c62["paper_formula"][0] else "not reproducible",
            c62["note"],
        )
    )
    return out
