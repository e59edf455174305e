"""Benchmark (issue 20): the directed ``co_design`` certificate on the barrier solver of
:mod:`platoon_design.codesign._directed_search` against the conic route, in this process.

1. **One margin solve** of the graph-weighted S-procedure LMI (decay, ``σ = 10⁻⁶``,
   ``α = 0``) on the acceptance matrix's random digraph of seed 1000 (11 followers, cycles,
   lag model: one ``132×132`` block): Clarabel on the cvxpy problem of
   :class:`~platoon_design.triggering.sprocedure._Family`, the family's barrier route for
   digraphs with a cycle (``design_triggering``'s: :func:`platoon_design._barrier.maximise_margin`
   on dense blocks), and the co-design's (the same solver on structured blocks), each to full
   accuracy; the margins ``t`` (evaluated with numpy
   from each returned point) and the seconds.
2. **The certificate of one co-design cell** (largest static ``σ``, with a full attack: the
   decay-only ``σ``, then the joint certificate there) by ``certify_max_sigma`` and by the
   former route (``design_triggering``'s ``max_sigma`` search, then its joint certificate at
   that ``σ``; on a digraph with a cycle ``design_triggering`` solves by the family's own
   barrier, so that row compares two barriers): ``σ``, ``α``, ``γ``, solves (both calls)
   and seconds, and their ratio.

The machine load (``os.getloadavg``) is printed: timings on a shared machine are comparable
within one run only.

Run: ``.venv/bin/python benchmarks/bench_directed_codesign.py [--quick]``
"""

from __future__ import annotations

import os
import sys
import time
import warnings

import numpy as np

from platoon_design import GainAttack, PlatoonModel, Topology, design_gains
from platoon_design.codesign import _directed_search as ds
from platoon_design.triggering import design_triggering
from platoon_design.triggering.sprocedure import _Family

LAG = PlatoonModel.actuator_lag(0.2, tau=0.5)
ATTACK = GainAttack(attacked_kv=3.25)


def _seed_digraph(n, seed):
    """The acceptance matrix's random digraph (same construction as its tool)."""
    rng = np.random.default_rng(seed)
    order = [0, *rng.permutation(np.arange(1, n + 1)).tolist()]
    edges = {(order[int(rng.integers(0, k))], order[k]) for k in range(1, n + 1)}
    for _ in range(int(rng.integers(0, n + 1))):
        i, j = (int(x) for x in rng.choice(np.arange(1, n + 1), 2, replace=False))
        edges.add((i, j))
    return Topology.from_edges(n, sorted(edges), directed=True)


def _margin(fam, sol, sp, alpha):
    M, _ = fam.blocks_numeric("nom", sol["P"], sol["tau"]["nom"], sp, 1.0 - alpha)
    lmi_margin = -float(np.linalg.eigvalsh(fam.decisive(M, sp)[0])[-1])
    return min(lmi_margin, float(np.linalg.eigvalsh(sol["P"])[0]), 1.0)


def one_solve() -> None:
    top = _seed_digraph(11, 1000)
    gd = design_gains(top, LAG)
    args = (gd, None, "per_vehicle", "static", None, None, None, "CLARABEL")
    clarabel = _Family(*args)
    clarabel.barrier = False  # the cvxpy problem on Clarabel
    family_barrier = _Family(*args)
    ours = ds._BarrierFamily(*args)
    ours.early = False
    sp = clarabel.sigma_params(1e-6)
    print("1. one decay solve, seed-1000 digraph (N = 11, lag, 132x132 block), sigma = 1e-6")
    base = None
    for name, fam in (
        ("Clarabel (cvxpy)", clarabel),
        ("_Family barrier", family_barrier),
        ("co-design barrier", ours),
    ):
        st = {"num_solves": 0, "failures": 0, "inaccurate": 0, "solve_time": 0.0, "status": ""}
        t0 = time.perf_counter()
        sol = fam.solve(False, sp, 0.0, None, st)
        dt = time.perf_counter() - t0
        base = dt if base is None else base
        print(
            f"   {name:18} margin t = {_margin(fam, sol, sp, 0.0):.9e}  {dt:7.2f} s  "
            f"ratio {dt / base:.3f}"
        )


def _former(gd, attack):
    """The route before the barrier: design_triggering's max_sigma, then the joint
    certificate at that σ (codesign.directed._certify as it was)."""
    td0 = design_triggering(gd, attack=None, objective="max_sigma", multipliers="per_vehicle")
    if attack is None:
        return td0, td0.solver_stats.num_solves
    td = design_triggering(gd, attack=attack, sigma=td0.sigma)
    return td, td0.solver_stats.num_solves + td.solver_stats.num_solves


def _ours(gd, attack):
    td = ds.certify_max_sigma(gd, attack, "CLARABEL")
    return td, td.solver_stats.num_solves


def cells(quick: bool) -> None:
    grid = [("TPLF5", Topology.two_predecessor_leader_following(5), LAG)]
    if not quick:
        grid += [
            ("TPLF10", Topology.two_predecessor_leader_following(10), LAG),
            ("seed1002", _seed_digraph(5, 1002), LAG),
        ]
    print("2. certificate of one co-design cell, full attack (k_v = 3.25)")
    print(
        f"   {'cell':9} {'route':8} {'sigma':>11} {'alpha':>11} {'gamma':>11} "
        f"{'solves':>6} {'seconds':>8} {'ratio':>6}"
    )
    for name, top, model in grid:
        gd = design_gains(top, model)
        rows = []
        for route, fn in (
            ("former", lambda gd=gd: _former(gd, ATTACK)),
            ("barrier", lambda gd=gd: _ours(gd, ATTACK)),
        ):
            t0 = time.perf_counter()
            td = fn()
            rows.append((route, td, time.perf_counter() - t0))
        base = rows[0][2]
        for route, (td, solves), dt in rows:
            print(
                f"   {name:9} {route:8} {td.sigma:11.5e} {td.alpha:11.5e} {td.gamma:11.5e} "
                f"{solves:6d} {dt:8.2f} {dt / base:6.3f}"
            )


def main(argv=None) -> int:
    quick = "--quick" in (sys.argv[1:] if argv is None else argv)
    print(f"load average {os.getloadavg()}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        one_solve()
        cells(quick)
    print(f"load average {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
