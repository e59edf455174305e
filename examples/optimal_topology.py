"""Mitigation by topology switching, found and proven optimal (the paper's Example 2, then more).

Run:  MPLBACKEND=Agg .venv/bin/python examples/optimal_topology.py

1. The paper's N = 6 platoon with the gain K of (16) (ξ² = 0.98, W = I). An attacker sets
   k_v = 3.25 on every follower from t = 40 s on, with no bound on duration or frequency.
   Lemma 1 says the BD topology tolerates k_v < 2.66447 only, so the platoon diverges. The
   defence is a topology with λ_max(H) < 2/(T(k_v − T k_p/2)). Searching every topology
   within communication range 3 finds the appendix topology (leader → 1, 2, 3; 1–4, 2–5,
   3–6), λ_max = 2.618034, and proves that no admissible topology has a smaller λ_max. The
   simulator confirms it: the attacked platoon recovers after the switch at t = 43 s.
2. A larger platoon, N = 20, communication range 2, at most 3 links per vehicle, with a
   λ_min floor (a required convergence speed): the optimum, and the whole λ_min–λ_max
   trade-off front of Remark 5, both proven by branch and bound.
3. Long platoons (N = 200, 1000): structured constructions, certified lower bounds, gaps.

Figures go to examples/output/ (gitignored). Every number printed is computed here.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

import matplotlib.pyplot as plt
import numpy as np

from platoon_design import AttackSequence, GainAttack, Topology, design_gains, spectral_radius
from platoon_design.mitigation import (
    BandwidthLimits,
    mitigate,
    pareto_topologies,
    pinned_path_lambda_min,
    search_topologies,
)
from platoon_design.simulation import PeriodicTrigger, TopologySwitch, simulate

# figures: examples/output/, or the folder given as the first argument
OUT = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent / "output"
T0 = time.perf_counter()


def table(rows: list[tuple], header: tuple) -> None:
    """Print an aligned text table."""
    cells = [tuple(str(c) for c in r) for r in [header, *rows]]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    for k, r in enumerate(cells):
        print(
            "  "
            + "  ".join(c.rjust(w) if k else c.ljust(w) for c, w in zip(r, widths, strict=True))
        )
        if k == 0:
            print("  " + "  ".join("-" * w for w in widths))


def draw_topology(topology: Topology, ax, title: str) -> None:
    """Vehicles on a line in platoon order (leader 0 on the left); follower links as arcs
    above the line (height grows with the span), pins as arcs below."""
    n = topology.n
    for i, j in topology.links:
        xs = np.linspace(i, j, 60)
        height = 0.35 * (j - i) ** 0.7
        ys = height * np.sin(np.pi * (xs - i) / (j - i))
        if i == 0:
            ax.plot(xs, -ys, color="tab:red", lw=1.4)
        else:
            ax.plot(xs, ys, color="tab:blue", lw=1.4)
    ax.scatter(
        np.arange(1, n + 1),
        np.zeros(n),
        s=90 if n <= 20 else 20,
        color="white",
        edgecolor="black",
        zorder=3,
    )
    ax.scatter([0], [0], s=140 if n <= 20 else 40, color="black", zorder=3)
    if n <= 20:
        for v in range(n + 1):
            ax.annotate(
                str(v),
                (v, 0),
                ha="center",
                va="center",
                fontsize=7,
                color="white" if v == 0 else "black",
                zorder=4,
            )
    ax.set_title(
        f"{title}\nλmin = {topology.lambda_min:.6f}, λmax = {topology.lambda_max:.6f}, "
        f"{topology.num_links} links",
        fontsize=9,
    )
    ax.set_yticks([])
    ax.set_xticks(range(0, n + 1, 1 if n <= 20 else max(1, n // 10)))
    ax.set_xlabel("position in the platoon (0 = leader); red: pins, blue: follower links")
    for side in ("left", "right", "top"):
        ax.spines[side].set_visible(False)


def part1() -> dict:
    print("=" * 78)
    print("1. The paper's platoon (N = 6): BD under k_v = 3.25, and the optimal switch")
    print("=" * 78)
    bd = Topology.bidirectional(6)
    design = design_gains(bd, xi=0.98**0.5)
    kv_att = 3.25
    print(
        f"  gain (16), ξ² = 0.98, W = I:  K = [{design.kp:.6f}, {design.kv:.6f}]"
        "   (paper: [0.1259, 2.5252])"
    )
    rho_bd = spectral_radius(bd, design.model, [[design.kp, kv_att]])
    lim = BandwidthLimits(3)
    res = mitigate(design, lim, attack=GainAttack(attacked_kv=kv_att), progress=True)
    top = search_topologies(6, lim, top=5, progress=True)
    table(
        [
            (
                "BD (before)",
                f"{bd.lambda_max:.6f}",
                f"{design.attack_threshold_kv:.5f}",
                f"{rho_bd:.5f}",
                "unstable" if rho_bd >= 1 else "stable",
            ),
            (
                "switched (found)",
                f"{res.lambda_max:.6f}",
                f"{res.kv_high:.5f}",
                f"{res.attacked_spectral_radius:.5f}",
                "stable" if res.stable_under_attack else "unstable",
            ),
        ],
        ("topology", "λmax", "Lemma 1 kv_high", "ρ at kv=3.25", "under attack"),
    )
    print(
        f"  Lemma 1 target: λmax < 2/(T(kv − T·kp/2)) = {res.lambda_max_target:.6f}; "
        f"margin {res.margin:.6f}"
    )
    print(
        f"  paper: 2.67 (BD) and 3.85 (switched); the switched value computes to "
        f"{res.kv_high:.5f} — the paper's 3.85 is a slip"
    )
    s = res.search
    print(
        f"  search: {s.method}, candidate links {s.num_candidate_links} "
        f"(2^{s.num_candidate_links} link sets), nodes {s.nodes_explored}, "
        f"lower bound {s.lower_bound:.6f}, gap {s.gap:.2e}, proven optimal: {s.proven_optimal}"
    )
    print(
        f"  window kept: {res.window['rule']}, λmin > {res.window['lambda_min_floor']:.6f} "
        f"(switched λmin = {res.lambda_min:.6f}), satisfied: {res.window['satisfied']}"
    )
    print(f"  found links: {list(res.topology.links)}")
    print(
        "  the five best topologies within range 3 (exact list: "
        f"{top.complete}, {top.nodes_explored} nodes, {top.elapsed:.2f} s):"
    )
    table(
        [
            (k + 1, f"{c.lambda_max:.6f}", f"{c.lambda_min:.6f}", c.num_links, list(c.links))
            for k, c in enumerate(top.candidates)
        ],
        ("rank", "λmax", "λmin", "#links", "link set"),
    )

    # simulation: attack from 40 s (step 200), switch at 43 s (step 215), 100 s
    # simulate's default initial state is the paper's (paper_initial_state())
    trig = PeriodicTrigger()
    switch = TopologySwitch(215, res.topology)

    def run(horizon: int, switch=None):
        attack = (AttackSequence(((200, horizon),), horizon), GainAttack(attacked_kv=kv_att))
        return simulate(bd, design, trigger=trig, attack=attack, steps=horizon, switch=switch)

    steps, long_steps = 500, 1500
    no_switch = run(steps)
    switched = run(steps, switch=switch)
    switched_long = run(long_steps, switch=switch)
    print("  simulation (time-triggered broadcasts, control every step), max_i |v_i − v_0| (m/s):")
    at = [40, 43, 60, 80, 100]
    table(
        [
            ("no switch", *(f"{no_switch.consensus_error[int(t / 0.2)]:.3e}" for t in at), "—"),
            (
                "switch at 43 s",
                *(f"{switched.consensus_error[int(t / 0.2)]:.3e}" for t in at),
                f"{switched_long.consensus_error[-1]:.3e}",
            ),
        ],
        ("", *(f"t = {t} s" for t in at), "t = 300 s"),
    )

    fig, axes = plt.subplots(2, 1, figsize=(7.5, 4.8), layout="constrained")
    draw_topology(bd, axes[0], "BD topology (before the attack)")
    draw_topology(res.topology, axes[1], "switched topology found by the search (proven optimal)")
    fig.savefig(OUT / "optimal_topology_graphs_N6.png", dpi=130)
    plt.close(fig)

    fig, axes = plt.subplots(2, 1, figsize=(7.5, 6.0), layout="constrained")
    t = no_switch.times
    for i in range(6):
        axes[0].semilogy(
            t, np.abs(no_switch.velocity_errors[:, i]) + 1e-12, lw=1, label=f"vehicle {i + 1}"
        )
        axes[1].plot(t, switched.velocity_errors[:, i], lw=1, label=f"vehicle {i + 1}")
    for ax in axes:
        ax.axvline(40, color="tab:red", ls=":", lw=1)
        ax.set_xlabel("time (s)")
        ax.legend(fontsize="x-small", ncol=3)
    axes[1].axvline(43, color="0.3", ls="--", lw=1)
    axes[0].set_ylabel("|v_i − v_0| (m/s)")
    axes[0].set_title("BD, attack k_v = 3.25 from t = 40 s, no switch: diverges")
    axes[1].set_ylabel("v_i − v_0 (m/s)")
    axes[1].set_title("same attack, switch to the optimal topology at t = 43 s: recovers")
    fig.savefig(OUT / "optimal_topology_velocity_errors_N6.png", dpi=130)
    plt.close(fig)
    return {"mitigation": res, "simulation": switched}


def part2() -> None:
    print()
    print("=" * 78)
    print("2. N = 20, communication range 2, at most 3 links per vehicle, a λmin floor")
    print("=" * 78)
    n = 20
    lim = BandwidthLimits(2, max_degree=3)
    free = search_topologies(n, lim, top=1, progress=True)
    floor = 1.01 * free.lambda_min  # ask for a platoon 1 % faster to converge than the optimum
    exact = search_topologies(
        n, lim, lambda_min_floor=floor, top=1, method="exact", time_limit=20, progress=True
    )
    heur = search_topologies(
        n, lim, lambda_min_floor=floor, top=1, method="heuristic", progress=True
    )
    front = pareto_topologies(
        n, lim, lambda_min_floor=floor, method="exact", time_limit=20, progress=True
    )
    rows = []
    for name, r in (
        ("no floor", free),
        (f"λmin ≥ {floor:.6f}", exact),
        (f"λmin ≥ {floor:.6f}", heur),
    ):
        rows.append(
            (
                name,
                r.method,
                f"{r.lambda_max:.6f}",
                f"{r.lambda_min:.6f}",
                r.best.num_links,
                f"{r.lower_bound:.6f}",
                f"{r.gap:.2e}",
                r.proven_optimal,
                f"{r.elapsed:.2f}",
            )
        )
    table(
        rows,
        (
            "constraint",
            "method",
            "λmax",
            "λmin",
            "links",
            "lower bound",
            "gap",
            "proven",
            "time (s)",
        ),
    )
    print(
        f"  Pareto front above the floor: {len(front.points)} points, proven: {front.proven}, "
        f"{front.nodes_explored} nodes, {front.elapsed:.2f} s"
    )
    sel = front.points[:: max(1, len(front.points) // 8)]
    table(
        [(f"{p.lambda_max:.6f}", f"{p.lambda_min:.6f}", p.num_links) for p in sel],
        ("λmax", "λmin", "links"),
    )

    fig, ax = plt.subplots(figsize=(6.5, 4.2), layout="constrained")
    lm = [p.lambda_max for p in front.points]
    ln = [p.lambda_min for p in front.points]
    ax.step(lm, ln, where="post", color="tab:blue", lw=1)
    ax.scatter(lm, ln, s=14, color="tab:blue", label=f"Pareto front (exact, {len(lm)} points)")
    ax.scatter(
        [free.lambda_max],
        [free.lambda_min],
        marker="*",
        s=120,
        color="tab:green",
        label="smallest λmax, no floor (2 balanced paths)",
    )
    ax.axhline(floor, color="tab:red", ls=":", label=f"λmin floor {floor:.5f}")
    ax.set_xlabel("λmax(H)   (smaller: larger Lemma 1 bound on k_v)")
    ax.set_ylabel("λmin(H)   (larger: faster consensus)")
    ax.set_title("N = 20, range 2, degree ≤ 3: the λmin–λmax trade-off (Remark 5)")
    ax.legend(fontsize="small")
    fig.savefig(OUT / "optimal_topology_pareto_N20.png", dpi=130)
    plt.close(fig)

    fig, axes = plt.subplots(2, 1, figsize=(9.0, 4.8), layout="constrained")
    draw_topology(free.topology, axes[0], "smallest λmax, no floor")
    draw_topology(exact.topology, axes[1], f"smallest λmax with λmin ≥ {floor:.6f}")
    fig.savefig(OUT / "optimal_topology_graphs_N20.png", dpi=130)
    plt.close(fig)


def part3() -> None:
    print()
    print("=" * 78)
    print("3. Long platoons, range 3: structured construction + local search, certified gap")
    print("=" * 78)
    rows = []
    for n, floor_factor in ((200, None), (1000, None), (200, 1.1)):
        lim = BandwidthLimits(3)
        floor = None if floor_factor is None else floor_factor * pinned_path_lambda_min(-(-n // 3))
        r = search_topologies(n, lim, lambda_min_floor=floor, top=1, progress=True)
        rows.append(
            (
                n,
                "—" if floor is None else f"{floor:.3e}",
                r.method,
                f"{r.lambda_max:.6f}",
                f"{r.lower_bound:.6f}",
                f"{r.gap:.2e}",
                r.proven_optimal,
                f"{r.elapsed:.2f}",
            )
        )
    table(
        rows, ("N", "λmin floor", "method", "λmax", "certified bound", "gap", "proven", "time (s)")
    )


def main() -> int:
    sys.stdout.reconfigure(line_buffering=True)  # keep the table lines and progress in order
    OUT.mkdir(parents=True, exist_ok=True)
    part1()
    part2()
    part3()
    print()
    print(
        f"figures in {OUT}: "
        + ", ".join(sorted(p.name for p in OUT.glob("optimal_topology_*.png")))
    )
    print(f"total {time.perf_counter() - T0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
