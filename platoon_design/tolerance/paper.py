r"""The paper's Example 1 budget, classified: certified, falsified or open, with the evidence.

The paper compares the affected fraction ``τ₀ + Δ* f₀ = 0.12 + 0.4 · 0.05 = 0.14`` with the
ratio of its Theorem 1. Here the same budget is judged by :func:`attack_tolerance` on the
paper's setup (BD, ``N = 6``, ``T = 0.2``, the Riccati gain with ``ξ² = 0.98``, attacked
``k_v = 3.25``), for the closed loop with broadcasts every step (``σ = 0``; the limit case
of every event-triggering certificate) and control recomputed every step. Two readings:

* **average** (the class of the paper's Theorem 1): affected time over every window at
  most ``ζ₀' + τ₀'(t − t₀)`` with ``τ₀' = τ₀ + Δ*f₀`` and the paper's own slack
  ``ζ₀' = ζ₀ + Δ*F₀`` (its proof, ``Ξ̃ ≤ |Ξ| + Δ*F``), launches as in Assumption 3.
  (A rigorous slack adds ``f₀Δ*²`` for an attack launched just before the window; the
  class only grows, so a counterexample of the paper's class is one of the larger class);
* **dwell** (the reference pattern, 12 attacked steps every 100, extended by ``Δ*/T = 2``
  steps): ``D(14, 86)``, attacked fraction 0.14.
"""

from __future__ import annotations

from ..attacks import AttackBudget
from ..gains.synthesis import GainDesign, design_gains
from ..topology import Topology
from .api import attack_tolerance
from .classes import DwellTime

__all__ = ["paper_budget_row"]


def _reading(res) -> dict:
    return {
        "status": res.status,
        "query": res.query,
        "query_budget": res.query_budget,
        "certified_budget": res.certified_budget,
        "falsified_budget": res.falsified_budget,
        "ratio": res.ratio,
        "certified_class": res.certified_class,
        "falsified_class": res.falsified_class,
        "certificate_rates": [c.rate for c in res.certificates],
        "counterexamples": [
            {
                "word": [list(e) for e in ce.word],
                "spectral_radius": ce.spectral_radius,
                "growth": ce.growth,
                "within": ce.within,
            }
            for ce in res.counterexamples
        ],
        "timings": res.timings,
    }


def paper_budget_row(
    *,
    gain_design: GainDesign | None = None,
    delta_star: float = 0.4,
    solver: str = "CLARABEL",
) -> dict:
    """Classify the paper's Example 1 budget ``τ₀ + Δ*f₀ = 0.14`` with the evidence.

    Parameters
    ----------
    gain_design : GainDesign, optional
        Default: ``design_gains(Topology.bidirectional(6), xi=0.98 ** 0.5)``.
    delta_star : float
        ``Δ*`` in seconds (the paper's 0.4 s).
    solver : str

    Returns
    -------
    dict
        ``quantity``, ``paper`` (its claim), ``status`` (of the average reading, the
        paper's class), ``evidence`` (one sentence), ``one_step_budget``,
        ``one_step_limit`` and three readings with their brackets, certificate rates and
        counterexamples: ``average`` (Theorem 1's class of affected schedules), ``dwell``
        (the reference pattern extended by ``Δ*``) and ``attack_budget`` (the attack
        budget itself, ``ζ₀ = 3``, ``τ₀ = 0.12``, with nothing latched). JSON serialisable.

    Examples
    --------
    On the paper's BD platoon (``paper_budget_row()``, a few tens of seconds) the status is
    ``"falsified"``; a smaller platoon runs in a few seconds:

    >>> from platoon_design import Topology, design_gains
    >>> row = paper_budget_row(gain_design=design_gains(Topology.bidirectional(3), xi=0.98 ** 0.5))
    >>> row["status"], row["dwell"]["status"], row["attack_budget"]["status"]
    ('certified', 'certified', 'certified')
    """
    gd = gain_design or design_gains(Topology.bidirectional(6), xi=0.98**0.5)
    T = gd.model.sampling_time
    b = AttackBudget.paper_example1()
    r = b.affected_fraction(delta_star)
    affected = AttackBudget(b.zeta0 + delta_star * b.F0, r, b.F0, b.f0)
    extra = round(delta_star / T)
    dwell = DwellTime(12 + extra, 88 - extra)
    avg = attack_tolerance(gd, attack=affected, family="average", solver=solver)
    dw = attack_tolerance(gd, attack=dwell, family="dwell", solver=solver, one_step=False)
    status = avg.status
    evidence = _average_evidence(avg, b, affected, r, extra, T)
    evidence += (
        f"; the dwell reading D({dwell.max_attack}, {dwell.min_gap}) is {dw.status} "
        f"(tolerable fraction in [{dw.certified_budget:.4f}, {dw.falsified_budget:.4f})); "
        f"one-step quadratic certificates stop at {avg.one_step_budget:.4f} "
        f"(limit {avg.one_step_limit:.4f})"
        + (", so no argument of Theorem 1's kind can certify it" if avg.one_step_limit < r else "")
    )
    base = attack_tolerance(gd, attack=b, family="average", solver=solver, one_step=False)
    evidence += (
        f"; the attack budget itself (zeta0 = {b.zeta0:g} s, tau0 = {b.tau0:g}, no latching: "
        f"sigma = 0, control every step) is {base.status} (tolerable tau0 in "
        f"[{base.certified_budget:.4f}, {base.falsified_budget:.4f}))"
    )
    return {
        "quantity": f"Example 1 budget tau0 + Delta* f0 = {r:.2f}",
        # the paper's printed bound of (25) is quoted in examples/reproduction_tolerance.py
        "paper": f"Theorem 1: {r:.2f} lies below the printed bound of (25), hence stable",
        "status": status,
        "evidence": evidence,
        "setting": {
            "topology": "bidirectional, N = 6",
            "K": gd.K.reshape(-1).tolist(),
            "attacked_kv": avg.attacked_kv,
            "sigma": 0.0,
            "control": "every_step",
            "delta_star": delta_star,
        },
        "one_step_budget": avg.one_step_budget,
        "one_step_limit": avg.one_step_limit,
        "average": _reading(avg),
        "dwell": _reading(dw),
        "attack_budget": _reading(base),
    }


def _average_evidence(avg, b: AttackBudget, affected: AttackBudget, r: float, extra: int, T):
    """The sentence on the average reading of :func:`paper_budget_row` (by its status)."""
    if avg.status == "certified":
        return (
            f"episode certificate (budget-dependent Lyapunov functions, every mode) holds for "
            f"the affected class up to tau0 = {avg.certified_budget:.4f} >= {r:.2f}"
        )
    if avg.status != "falsified":
        return (
            f"no certificate at tau0 = {r:.2f} and no diverging schedule found below "
            f"{avg.falsified_budget}"
        )
    evidence = (
        f"admissible periodic schedules of the paper's class diverge from tau0 = "
        f"{avg.falsified_budget:.4f} <= {r:.2f} on"
    )
    strong = [ce for ce in avg.counterexamples if ce.within == affected.to_dict()]
    if strong:
        ce = strong[0]
        lmax = b.per_step(T).max_length + extra
        evidence += (
            f"; at tau0 = {r:.2f} itself the schedule {[list(e) for e in ce.word]} "
            f"(attacked, safe steps per period) has per-period spectral radius "
            f"{ce.spectral_radius:.4f}. Its {max(L for L, _ in ce.word)}-step attack is "
            f"longer than the attack budget allows even with latching ({lmax} steps): "
            f"what fails is the reduction of Theorem 1 to the affected budget"
        )
    return evidence
