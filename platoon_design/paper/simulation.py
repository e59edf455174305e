"""Simulations (Section V, Table I, Example 2): Example 1 (cases 1 and 2) and Example 2.

:func:`simulation_rows` runs the simulations and returns one row per reported quantity; with
``output_dir`` it also saves the figures (PNG).

Setup (the paper's Section V): N = 6, T = 0.2 s, BD topology, K from (16) with ξ² = 0.98,
W = I; spacing 20 m; the paper's initial states; attacked k_v = 3.25 on every follower;
500 steps. Example 1 uses the deterministic reference attack (12 steps every 100 steps from
t = 0: τ₀ = 0.12, f₀ = 0.05), since the paper's random sequence is not given. Example 2:
attack from t = 40 s to the end, switch to the appendix topology at t = 43 s.

Modelling choices (:mod:`platoon_design.simulation`): predictor hold, ``control="every_step"``
(the closed loop (12)), consistent broadcast decisions; Δ* is measured with
``control="held"`` (literal (3)/(20)), the only mode in which an attack can outlast itself.

The static threshold: (21)'s formula with the paper's own P gives σ ≈ 1e-13 (notes §3), i.e.
a broadcast at every step, so the paper must have used another value, which it does not
state. We take **σ = 1e-3**, the round decade at the (logarithmic) centre of the interval
[1.6e-4, 6.3e-3] where an independent simulation puts the broadcast count in the paper's
range; it is not fitted to any published number. Case 2 uses the paper's ρ = 0.1, ϑ = 0.6,
θ = 90, μ₀ = 20 with the same σ. Broadcast counts are chaotic in σ and even in the rounding
of the arithmetic, so they are reported, never matched: :func:`sensitivity` measures how much
they move when the initial positions move by ``PERTURBATION`` metres (a few runs), and the rows
say so with the measured range.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .. import AttackSequence, Topology, design_gains, spectral_radius
from ..simulation import (
    DynamicTrigger,
    StaticTrigger,
    TopologySwitch,
    paper_initial_state,
    simulate,
)
from .gains import SWITCHED_EDGES
from .values import agrees, printed

__all__ = [
    "DYNAMIC",
    "SIGMA",
    "run_example1",
    "run_example2",
    "save_figures",
    "sensitivity",
    "simulation_rows",
]

#: Static threshold used for the reproduction (see the module docstring for the reason).
SIGMA = 1e-3
#: The paper's dynamic parameters (Example 1, case 2).
DYNAMIC = {"rho": 0.1, "vartheta": 0.6, "theta": 90.0, "mu0": 20.0}

#: Size (m) of the initial-position perturbations of :func:`sensitivity`, and how many runs.
PERTURBATION, ENSEMBLE = 1e-9, 8


def _chaotic(spread: dict) -> str:
    return (
        "broadcast counts are chaotic in σ and in rounding: moving the initial positions by "
        f"{PERTURBATION:g} m ({ENSEMBLE} runs) moves the average over "
        f"[{spread['average'][0]:.1f}, {spread['average'][1]:.1f}] and first consensus over "
        f"[{spread['consensus'][0]:.1f}, {spread['consensus'][1]:.1f}] s; the paper's σ is not "
        f"derivable (its formula gives ~1e-13), σ = {SIGMA:g} is a round value, not fitted"
    )


def sensitivity(case: str, *, runs: int = ENSEMBLE, size: float = PERTURBATION, seed: int = 0):
    """Range of the average broadcasts and first consensus time over perturbed initial states.

    Each run moves every initial position of :func:`~platoon_design.paper_initial_state` by
    ``size`` metres times a standard normal draw (seeded), then runs :func:`run_example1`.

    Returns
    -------
    dict
        ``{"average": (min, max), "consensus": (min, max)}``.
    """
    rng = np.random.default_rng(seed)
    x0 = paper_initial_state()
    avg, tc = [], []
    for _ in range(runs):
        x = x0.copy()
        x[:, 0] += size * rng.standard_normal(x.shape[0])
        res = run_example1(case, initial_state=x)
        avg.append(res.average_count)
        tc.append(res.consensus_time())
    return {"average": (min(avg), max(avg)), "consensus": (min(tc), max(tc))}


def _row(quantity, paper, toolbox, ok: bool, why: str) -> dict:
    return {
        "quantity": quantity,
        "paper": paper,
        "toolbox": toolbox,
        "status": "reproduced" if ok else "differs",
        "why": why,
    }


def run_example1(
    case: str, *, control: str = "every_step", hold: str = "predictor", initial_state=None
):
    """Example 1, ``case`` ``"static"`` or ``"dynamic"``, under the reference attack."""
    topo = Topology.bidirectional(6)
    gains = design_gains(topo, xi=0.98**0.5)
    trig = StaticTrigger(SIGMA) if case == "static" else DynamicTrigger(SIGMA, **DYNAMIC)
    return simulate(
        topo,
        gains,
        trigger=trig,
        attack=AttackSequence.reference(),
        control=control,
        hold=hold,
        initial_state=initial_state,
    )


def run_example2(*, switch: bool):
    """Example 2: k_v = 3.25 from t = 40 s; optional switch to the appendix topology at 43 s."""
    topo = Topology.bidirectional(6)
    gains = design_gains(topo, xi=0.98**0.5)
    attack = AttackSequence(((200, 500),), 500)
    sw = TopologySwitch(215, Topology.from_edges(6, SWITCHED_EDGES)) if switch else None
    return simulate(topo, gains, trigger=StaticTrigger(SIGMA), attack=attack, switch=sw)


def _fmt_counts(c) -> str:
    c = [int(v) for v in c]
    return " ".join(str(v) for v in c) + f" (total {sum(c)})"


#: The rows of each Example 1 case after Table I: (quantity, printed figure, digits of the
#: toolbox value, why); ``why`` is filled from the measurements of :func:`_case_rows`.
_CASE_FIGURES = (
    ("average broadcasts per vehicle in 500 steps", "average", 1, "{chaotic}"),
    (
        "consensus time, first max|vᵢ − v₀| < 10⁻² (s)",
        "consensus",
        1,
        "depends on the unpublished attack sequence and on σ (chaotic, like the counts); "
        "the first crossing is a transient dip: {after}",
    ),
    (
        "J = sum Q_i / (N t_c)",
        "J",
        3,
        "by its definition; the paper's own Table I gives {paper_J:.3f}: its printed J is "
        "the 500-step average over t_c (toolbox, same arithmetic: {horizon_J:.3f})",
    ),
    (
        "Δ* (s)",
        "delta_star",
        2,
        "measured with control='held' (inputs held between own broadcasts); with the default "
        "control='every_step' Δ* = 0 by construction. The held-input loop with the predictor "
        "hold does not reach consensus (final max|vᵢ − v₀| = {held_error:.2g}), so this Δ* "
        "comes from a different loop than the counts; with the literal zoh hold the held loop "
        "converges but broadcasts {zoh_average:.0f} times per vehicle and Δ* = "
        "{zoh_delta_star:.2g} s",
    ),
)


def _case_rows(case: str, res, held) -> list[dict]:
    """Table I and the :data:`_CASE_FIGURES` rows of Example 1's ``case`` (runs ``res``, ``held``)."""
    chaotic = _chaotic(sensitivity(case))
    table_i = printed("simulation", "table_I", case)
    p = printed("simulation", case)
    label = "case 1 (static)" if case == "static" else "case 2 (dynamic)"
    tc = res.consensus_time()
    q = res.counts_until(tc) if math.isfinite(tc) else res.counts
    stays = res.consensus_time(rule="stays")
    zoh = run_example1(case, control="held", hold="zoh")
    measured = {
        "average": res.average_count,
        "consensus": tc,
        "J": res.j_index(),
        "delta_star": held.delta_star,
    }
    notes = {
        "chaotic": chaotic,
        "after": (
            f"it stays below 1e-2 only from {stays:.1f} s"
            if math.isfinite(stays)
            else "it does not stay below 1e-2 within the 500 steps"
        ),
        "paper_J": sum(table_i) / (6 * float(p["consensus"])),
        "horizon_J": res.j_index(counts="horizon"),
        "held_error": held.consensus_error[-1],
        "zoh_average": zoh.average_count,
        "zoh_delta_star": zoh.delta_star,
    }
    rows = [
        _row(
            f"Table I, {label}: broadcasts per vehicle until consensus",
            _fmt_counts(table_i),
            _fmt_counts(q),
            [int(v) for v in q] == table_i,
            chaotic,
        )
    ]
    for quantity, key, digits, why in _CASE_FIGURES:
        x = measured[key]
        ok = agrees(p[key], x)
        rows.append(
            _row(f"{label}: {quantity}", float(p[key]), round(x, digits), ok, why.format(**notes))
        )
    return rows


def _example2_rows(free, rec) -> list[dict]:
    """Example 2 without and with the switch at 43 s (runs ``free``, ``rec``)."""
    e_free = float(free.consensus_error[-1])
    sw6 = Topology.from_edges(6, SWITCHED_EDGES)
    gains = design_gains(Topology.bidirectional(6), xi=0.98**0.5)
    rho = spectral_radius(sw6, None, gains.K, gain_offset=3.25 - gains.kv)
    e43, e100 = float(rec.consensus_error[215]), float(rec.consensus_error[-1])
    diverges = _row(
        "Example 2, no switch: max|vᵢ − v₀| at 100 s",
        f"diverges (kv = 3.25 > {printed('gains', 'lemma1_bd')})",
        f"{e_free:.2e}",
        e_free > 1e10,
        "kv = 3.25 lies outside Lemma 1's window for BD from t = 40 s on",
    )
    recovers = _row(
        "Example 2, switch at 43 s: max|vᵢ − v₀| at 43 s → 100 s",
        "stable",
        f"{e43:.3g} → {e100:.3g} (ρ = {rho:.5f})",
        e100 < e43 and rho < 1,
        "k_v = 3.25 lies inside the switched topology's window; slow decay (ρ close to 1)",
    )
    return [diverges, recovers]


def simulation_rows(output_dir=None) -> list[dict]:
    """Run the paper's simulations and compare with its published numbers.

    Parameters
    ----------
    output_dir : str or Path, optional
        Folder for the PNG figures (created if needed); ``None`` saves nothing.

    Returns
    -------
    list of dict
        Rows with keys ``quantity``, ``paper``, ``toolbox``, ``status`` (``"reproduced"`` when the
        toolbox value agrees within the paper's printed digits, else ``"differs"``) and
        ``why`` (the reason when it differs).
    """
    runs = {case: run_example1(case) for case in ("static", "dynamic")}
    held = {case: run_example1(case, control="held") for case in ("static", "dynamic")}
    rows = [r for case, res in runs.items() for r in _case_rows(case, res, held[case])]
    free, rec = run_example2(switch=False), run_example2(switch=True)
    rows += _example2_rows(free, rec)
    if output_dir is not None:
        save_figures(output_dir, runs, free, rec)
    return rows


def save_figures(output_dir, runs: dict, free, rec) -> list[Path]:
    """The paper's Figs. 5–8 and 10 as PNG files in ``output_dir``; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    figs = {
        "fig5_attack_sequence": runs["static"].plot_attack(),
        "fig6a_static_velocity_errors": runs["static"].plot_velocity_errors(),
        "fig6b_static_spacing_errors": runs["static"].plot_spacing_errors(),
        "fig6c_static_broadcasts": runs["static"].plot_triggers(),
        "fig7a_dynamic_velocity_errors": runs["dynamic"].plot_velocity_errors(),
        "fig7b_dynamic_spacing_errors": runs["dynamic"].plot_spacing_errors(),
        "fig7c_dynamic_broadcasts": runs["dynamic"].plot_triggers(),
        "fig8_dynamic_thresholds": runs["dynamic"].plot_thresholds(),
        "fig10a_switch_velocity_errors": rec.plot_velocity_errors(),
        "fig10b_switch_spacing_errors": rec.plot_spacing_errors(),
    }
    fig, ax = plt.subplots(figsize=(7.0, 3.2), layout="constrained")
    ax.semilogy(free.times, free.consensus_error, label="no switch")
    ax.semilogy(rec.times, rec.consensus_error, label="switch at 43 s")
    ax.axvline(40.0, color="tab:red", ls=":", label="attack from 40 s")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("max_i |v_i − v_0| (m/s)")
    ax.set_title("Example 2: k_v = 3.25 from t = 40 s")
    ax.legend()
    figs["example2_consensus_error"] = fig
    paths = []
    for name, f in figs.items():
        p = out / f"{name}.png"
        f.savefig(p, dpi=120)
        plt.close(f)
        paths.append(p)
    return paths
