"""The Example 1 budget, bracketed (Theorem 1 and the attack class).

The paper claims Example 1 is stable because its affected budget τ₀ + Δ*f₀ is below the
bound (25) it prints (Theorem 1). The rows come from
:func:`platoon_design.tolerance.paper_budget_row`, computed when this runs (about 7 s): the
budget is classified as certified, falsified or open with the evidence, next to what
one-step quadratic certificates can give.
"""

from __future__ import annotations

from ..tolerance import paper_budget_row
from .rows import row
from .values import printed

__all__ = ["tolerance_rows"]


def _bracket(reading: dict) -> str:
    c, f = reading["certified_budget"], reading["falsified_budget"]
    cs = "none" if c is None else f"{c:.4f}"
    fs = "none found" if f is None else f"{f:.4f}"
    return f"certified {cs}, falsified {fs}"


def tolerance_rows(budget_row: dict | None = None) -> list[dict]:
    """Rows of the reproduction table for the Example 1 budget.

    Parameters
    ----------
    budget_row : dict, optional
        A :func:`~platoon_design.tolerance.paper_budget_row` result (default: computed on the
        paper's platoon, about 7 s).

    Returns
    -------
    list of dict
        Five rows ``{"quantity", "paper", "toolbox", "status", "why"}``.
    """
    budget_row = paper_budget_row() if budget_row is None else budget_row
    avg, dw, base = budget_row["average"], budget_row["dwell"], budget_row["attack_budget"]
    q = avg["query"]
    strong = [c for c in avg["counterexamples"] if c["within"] == q]
    bound = printed("triggering", "ratio")
    affected = printed("triggering", "affected_fraction")
    return [
        row(
            f"Example 1 budget τ₀ + Δ*f₀ = {q['tau0']:.2f} (ζ₀' = {q['zeta0']:g} s)",
            f"{affected} < {bound}: stable",
            budget_row["status"]
            + (
                f"; schedule {strong[0]['word']} has ρ = {strong[0]['spectral_radius']:.4f}"
                if strong
                else ""
            ),
            budget_row["status"],
            budget_row["evidence"],
        ),
        row(
            "τ₀ tolerable by Theorem 1's class (ζ₀' fixed)",
            f"< {bound}",
            _bracket(avg),
            avg["status"],
            "budget-dependent Lyapunov certificate below, worst-case periodic schedules above",
        ),
        row(
            "τ₀ tolerable by the attack budget itself (ζ₀ = 3 s, no latching)",
            "–",
            _bracket(base),
            base["status"],
            "σ = 0, control every step: nothing outlasts an attack",
        ),
        row(
            f"dwell reading D({dw['query']['max_attack']}, {dw['query']['min_gap']}): "
            "attacked fraction",
            affected,
            _bracket(dw),
            dw["status"],
            "reference pattern (12 of every 100 steps) extended by Δ*/T = 2 steps",
        ),
        row(
            "best one-step quadratic budget",
            bound,
            f"{budget_row['one_step_budget']:.4f} (limit {budget_row['one_step_limit']:.4f})",
            "computed",
            "no single quadratic V decaying on safe and growing on attacked steps does better",
        ),
    ]
