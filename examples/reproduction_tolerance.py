"""Reproduction-page rows for the tolerable attack budget (paper | toolbox | status | why).

The paper claims Example 1 is stable because its affected budget τ₀ + Δ*f₀ = 0.14 is below
0.1864 (Theorem 1). The rows below come from :func:`platoon_design.tolerance.paper_budget_row`,
computed when this runs (about 7 s): the budget is classified as certified, falsified or open
with the evidence, next to what one-step quadratic certificates can give.

Run: ``.venv/bin/python examples/reproduction_tolerance.py``.
"""

from __future__ import annotations

from platoon_design.tolerance import paper_budget_row

#: The paper's printed figures (references, typed here on purpose).
PAPER_BUDGET = "0.14 < 0.1864"


def _row(quantity, paper, toolbox, status, why=""):
    return {"quantity": quantity, "paper": paper, "toolbox": toolbox, "status": status, "why": why}


def _bracket(reading: dict) -> str:
    c, f = reading["certified_budget"], reading["falsified_budget"]
    cs = "none" if c is None else f"{c:.4f}"
    fs = "none found" if f is None else f"{f:.4f}"
    return f"certified {cs}, falsified {fs}"


def tolerance_rows(row: dict | None = None) -> list[dict]:
    """Rows of the reproduction table; ``row`` defaults to ``paper_budget_row()``."""
    row = paper_budget_row() if row is None else row
    avg, dw, base = row["average"], row["dwell"], row["attack_budget"]
    q = avg["query"]
    strong = [c for c in avg["counterexamples"] if c["within"] == q]
    why = row["evidence"]
    rows = [
        _row(
            f"Example 1 budget τ₀ + Δ*f₀ = {q['tau0']:.2f} (ζ₀' = {q['zeta0']:g} s)",
            f"{PAPER_BUDGET}: stable",
            row["status"]
            + (
                f"; schedule {strong[0]['word']} has ρ = {strong[0]['spectral_radius']:.4f}"
                if strong
                else ""
            ),
            row["status"],
            why,
        ),
        _row(
            "τ₀ tolerable by Theorem 1's class (ζ₀' fixed)",
            "< 0.1864",
            _bracket(avg),
            avg["status"],
            "budget-dependent Lyapunov certificate below, worst-case periodic schedules above",
        ),
        _row(
            "τ₀ tolerable by the attack budget itself (ζ₀ = 3 s, no latching)",
            "–",
            _bracket(base),
            base["status"],
            "σ = 0, control every step: nothing outlasts an attack",
        ),
        _row(
            "dwell reading D(14, 86): attacked fraction",
            "0.14",
            _bracket(dw),
            dw["status"],
            "reference pattern (12 of every 100 steps) extended by Δ*/T = 2 steps",
        ),
        _row(
            "best one-step quadratic budget",
            "0.1864",
            f"{row['one_step_budget']:.4f} (limit {row['one_step_limit']:.4f})",
            "computed",
            "no single quadratic V decaying on safe and growing on attacked steps does better",
        ),
    ]
    return rows


def main() -> None:
    rows = tolerance_rows()
    try:  # the shared formatter of the reproduction page, when run from examples/
        from reproduction import format_table
    except ImportError:  # pragma: no cover - stand-alone use

        def format_table(rows, *, title=""):
            return title + "\n" + "\n".join(" | ".join(str(r[c]) for c in r) for r in rows)

    print(format_table(rows, title="Tolerable attack budget (issue 6)"))


if __name__ == "__main__":
    main()
