r"""One comparison table: the paper's design, today's certified design, the co-design.

:func:`comparison` computes every figure at run time (nothing is typed in):

* **(a) paper** — BD, the gain of (16) (``ξ² = 0.98``, ``W = I``), the threshold of (21)
  as published (``certificate="paper"``; not a certificate). Only for ``N = 6`` (the
  paper's platoon).
* **(b) structured** — BD, the same gain, the largest ``σ`` certified by today's
  one-step certificate ``V = δᵀ(I⊗P)δ`` (aggregated multiplier) and its best one-step budget.
  Only for ``N = 6`` (it needs a :class:`~platoon_design.GainDesign`).
* **(b′) modal, fixed gain** — BD, the same gain (designed for ``N = 6``), the largest ``σ``
  certified by the mode-dependent certificate (decay only) and the best one-step budget at
  ``σ = 0``.
* **(c) co-design** — :func:`~platoon_design.codesign.co_design` under the communication
  range, the reference attack's dwell class required; **(c′)** its dynamic rule (56)–(57)
  at the same ``σ`` when ``scheme="dynamic"`` found one that broadcasts less.

Broadcasts are per vehicle over ``steps`` steps (``t ≥ 1``), without attack and under the
reference attack (12 attacked steps every 100, ``k_v = 3.25`` on every follower); consensus
under the reference attack is reported by both rules of
:meth:`~platoon_design.simulation.SimulationResult.consensus_time`: the first time
``max|v_i − v_0| < 10⁻²`` (the paper's index) and the time from which it stays below. Initial state: the
paper's for ``N = 6``, else one random state (``seed``).
"""

from __future__ import annotations

import math
import time

import numpy as np

from .._checks import check_int
from ..attacks import AttackSequence, DwellTime, GainAttack
from ..errors import InfeasibleDesignError
from ..model import PlatoonModel
from ..topology import Topology
from ._inputs import _scenarios
from .design import co_design

__all__ = ["comparison", "format_rows"]


def _sim(topology, K, sigma, x0, steps, model):
    from ..simulation import StaticTrigger, simulate

    trig = StaticTrigger(sigma) if isinstance(sigma, float | int) else sigma
    ref = AttackSequence.reference(steps, sampling_time=model.sampling_time)
    r0 = simulate(topology, K, trigger=trig, steps=steps, initial_state=x0, model=model)
    r1 = simulate(
        topology,
        K,
        trigger=trig,
        attack=(ref, GainAttack()),
        steps=steps,
        initial_state=x0,
        model=model,
    )
    return (
        float(r0.average_count),
        float(r1.average_count),
        float(r1.consensus_time()),
        float(r1.consensus_time(rule="stays")),
    )


def comparison(
    n: int = 6,
    comm_range: int = 3,
    *,
    steps: int = 500,
    seed: int = 0,
    grid: int = 14,
    candidates: int = 3,
    scheme: str = "static",
    max_consensus_time: float | None = None,
    design=None,
    decay_only: bool = False,
) -> list[dict]:
    """Rows (a), (b), (b′), (c) of the comparison (module docstring).

    Parameters
    ----------
    n : int
        Followers.
    comm_range : int
        Communication range of the co-design's :class:`~platoon_design.BandwidthLimits`.
    steps : int
        Simulation horizon (the reference attack is drawn over it).
    seed : int
        Random initial state for ``n ≠ 6``.
    grid, candidates : int
        Passed to :func:`~platoon_design.codesign.co_design`.
    scheme : {"static", "dynamic"}
        Passed to :func:`~platoon_design.codesign.co_design` (``"dynamic"`` adds row (c′)).
    max_consensus_time : float, optional
        Passed to :func:`~platoon_design.codesign.co_design`.
    decay_only : bool, default False
        Add row (d): the co-design without a required attack class (decay certified, the
        attack budget whatever it comes out).
    design : CoDesign, optional
        A co-design already computed for these ``n``, ``comm_range`` and the reference class
        (row (c) is then not searched again).

    Returns
    -------
    list of dict
        Keys ``design``, ``topology``, ``lambda_max``, ``K``, ``sigma``, ``certified``
        (``σ`` carries a decay certificate), ``budget`` (certified one-step budget, ``None``
        if none), ``covers_reference`` (budget above the reference dwell class's 0.12),
        ``broadcasts_no_attack``, ``broadcasts_attack``, ``consensus_attack`` (first time below
        the tolerance), ``consensus_attack_stays`` (from then on below it), ``seconds``,
        ``note``.
    """
    from ..gains.synthesis import design_gains
    from ..mitigation import BandwidthLimits

    n = check_int("n", n, low=1)
    comm_range = check_int("comm_range", comm_range, low=1)
    steps = check_int("steps", steps, low=1)
    model = PlatoonModel()
    ref_class = DwellTime.from_sequence(AttackSequence.reference(steps))
    table = _Table(_scenarios(n, steps, None, seed, model)[0], steps, model, ref_class.fraction)
    gd6 = design_gains(Topology.bidirectional(6), xi=math.sqrt(0.98))
    bd = Topology.bidirectional(n)
    if n == 6:
        _paper_rows(table, gd6, bd)
    _modal_row(table, gd6.K, bd, model)

    def search(**options):
        return co_design(
            BandwidthLimits(comm_range),
            model=model,
            n=n,
            attack=GainAttack(),
            grid=grid,
            candidates=candidates,
            seed=seed,
            **options,
        )

    if design is not None and design.topology.n != n:
        raise ValueError(f"design is for {design.topology.n} followers, not n={n}")
    _codesign_rows(
        table,
        search,
        design,
        f"range {comm_range}",
        ref_class,
        scheme,
        max_consensus_time,
        decay_only,
    )
    return table.rows


def _codesign_rows(table, search, design, where, ref_class, scheme, max_ct, decay_only) -> None:
    """Rows (c), (d), (c′): the co-design (searched unless ``design`` is given)."""
    t0 = time.perf_counter()
    if design is None:
        try:
            design = search(budget=ref_class, scheme=scheme, max_consensus_time=max_ct)
        except InfeasibleDesignError as exc:
            best = exc.details.get("best_budget")
            design = search(budget=None, objective="max_sigma")
            table.add(
                "(c) co-design (decay only)",
                design.topology,
                design.K,
                design.sigma,
                True,
                None,
                time.perf_counter() - t0,
                "reference class not certifiable by one-step certificates: best certified "
                f"budget {best if best is None else f'{best:.4g}'} < {table.r_ref:.3g}",
                where,
            )
            table.rows[-1]["budget_sigma0"] = best
            return
    secs = design.search.get("timings", {}).get("total", math.nan)
    c = design.certificate
    table.add(
        "(c) co-design, static rule",
        design.topology,
        design.K,
        c.sigma,
        True,
        c.budget,
        secs,
        f"budget > {table.r_ref:.3g} required (reference dwell class)",
        where,
    )
    if decay_only:
        t1 = time.perf_counter()
        d0 = search(budget=None, max_consensus_time=max_ct)
        table.add(
            "(d) co-design, decay only",
            d0.topology,
            d0.K,
            d0.sigma,
            True,
            d0.budget,
            time.perf_counter() - t1,
            "no attack class required",
            where,
        )
    if design.dynamic is not None:
        dc = design.dynamic
        table.add(
            "(c') co-design, dynamic rule",
            design.topology,
            design.K,
            dc.sigma,
            True,
            dc.budget,
            secs,
            f"rho={dc.rho:.3g}, vartheta={dc.vartheta:.3g}, theta={dc.theta:.4g}, "
            f"mu0={design.mu0:g}",
            where,
            trigger=dc.trigger(design.mu0),
        )


class _Table:
    """The comparison's rows: each design simulated on the same scenario."""

    def __init__(self, x0, steps, model, r_ref):
        self.x0, self.steps, self.model, self.r_ref = x0, steps, model, r_ref
        self.rows: list[dict] = []

    def add(self, label, top, Kx, sigma, certified, budget, secs, note, name, trigger=None):
        b0, b1, ct, ct_stays = _sim(
            top, Kx, sigma if trigger is None else trigger, self.x0, self.steps, self.model
        )
        self.rows.append(
            {
                "design": label,
                "topology": name,
                "lambda_max": float(top.lambda_max),
                "K": [float(Kx[0, 0]), float(Kx[0, 1])],
                "sigma": float(sigma),
                "certified": bool(certified),
                "budget": budget,
                "covers_reference": None if budget is None else bool(budget > self.r_ref),
                "broadcasts_no_attack": b0,
                "broadcasts_attack": b1,
                "consensus_attack": ct,
                "consensus_attack_stays": ct_stays,
                "seconds": secs,
                "note": note,
            }
        )


def _paper_rows(table: _Table, gd6, bd) -> None:
    """Rows (a) and (b): the paper's threshold and the structured certificate (``N = 6``)."""
    from ..triggering import design_triggering, largest_sigma

    K, name = gd6.K, f"BD{bd.n}"
    t0 = time.perf_counter()
    p = design_triggering(gd6, certificate="paper", objective="max_sigma")
    table.add(
        "(a) paper, as published",
        bd,
        K,
        p.sigma,
        False,
        None,
        time.perf_counter() - t0,
        "sigma from (21); not a certificate",
        name,
    )
    t0 = time.perf_counter()
    s_b = largest_sigma(gd6, multipliers="aggregated")
    try:
        tb = design_triggering(gd6, sigma=s_b, objective="max_budget", multipliers="aggregated")
        b_b = tb.budget
    except InfeasibleDesignError:
        b_b = None
    table.add(
        "(b) structured V = δᵀ(I⊗P)δ",
        bd,
        K,
        s_b,
        True,
        b_b,
        time.perf_counter() - t0,
        "largest certified sigma; one-step budget at it",
        name,
    )


def _modal_row(table: _Table, K, bd, model) -> None:
    """Row (b′): the paper's gain under the mode-dependent certificate."""
    from ..triggering.modal import largest_sigma_modal
    from ..triggering.modal.certify import _best_budget

    t0 = time.perf_counter()
    cm = largest_sigma_modal(bd, K, model=model)
    b_m = _best_budget(bd, K, sigma=0.0, attack=GainAttack(), model=model, solver="CLARABEL")
    table.add(
        "(b') mode-dependent V, fixed gain",
        bd,
        K,
        cm.sigma,
        True,
        None,
        time.perf_counter() - t0,
        f"decay only; best one-step budget at sigma=0: {b_m if b_m is None else f'{b_m:.4g}'}",
        f"BD{bd.n}",
    )
    table.rows[-1]["budget_sigma0"] = b_m


def format_rows(rows: list[dict]) -> str:
    """A plain-text table of :func:`comparison` rows.

    Parameters
    ----------
    rows : list of dict
        From :func:`comparison`.

    Returns
    -------
    str
    """
    head = (
        "design",
        "topology",
        "λmax",
        "K",
        "σ",
        "cert.",
        "budget",
        "covers ref.",
        "bcast/veh (no att.)",
        "bcast/veh (ref. att.)",
        "consensus first/stays (s)",
    )
    cells = [head]
    for r in rows:
        cells.append(
            (
                r["design"],
                r["topology"],
                f"{r['lambda_max']:.4g}",
                f"[{r['K'][0]:.4g}, {r['K'][1]:.4g}]",
                f"{r['sigma']:.3g}",
                "yes" if r["certified"] else "no",
                "-" if r["budget"] is None else f"{r['budget']:.4g}",
                "-"
                if r["covers_reference"] is None
                else ("yes" if r["covers_reference"] else "no"),
                f"{r['broadcasts_no_attack']:.1f}",
                f"{r['broadcasts_attack']:.1f}",
                "/".join(
                    "not reached" if not np.isfinite(v) else f"{v:.1f}"
                    for v in (r["consensus_attack"], r["consensus_attack_stays"])
                ),
            )
        )
    w = [max(len(c[i]) for c in cells) for i in range(len(head))]
    lines = []
    for k, c in enumerate(cells):
        lines.append("  ".join(x.ljust(w[i]) for i, x in enumerate(c)))
        if k == 0:
            lines.append("  ".join("-" * x for x in w))
    return "\n".join(lines)
