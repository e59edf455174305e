"""Benchmark (issue 20.2): the graph-weighted per-vehicle triggering certificate on directed
topologies against the per-vehicle certificate of an undirected platoon of the same size.

For PF, PLF, TPF, TPLF with N ∈ {5, 10, 20, 30} (Euler; lag at N ∈ {5, 10, 30}):
``design_triggering(gd, sigma=1e-5, attack=GainAttack(attacked_kv=3.25), tol=1e-3)``, the
certified α, γ, budget, the number of solves, the wall-clock seconds of the triggering design
alone and their ratio to the per-vehicle certificate of BDL (the bidirectional chain with
every follower pinned) with the same N and model
(``multipliers="per_vehicle"``, measured in this process), plus the numpy re-check
(the ``from_dict`` re-check, which raises when it fails) of every directed certificate. The machine load (``os.getloadavg``)
is printed: timings on a shared machine are only comparable within one run.

Run: ``.venv/bin/python benchmarks/bench_directed_triggering.py [--quick]``
"""

from __future__ import annotations

import os
import sys
import time
import warnings

from platoon_design import GainAttack, PlatoonModel, Topology, design_gains
from platoon_design.triggering import design_triggering
from platoon_design.triggering._recheck import triggering_design as recheck_design

ATTACK = GainAttack(attacked_kv=3.25)
SIGMA = 1e-5
TOPS = {
    "PF": Topology.predecessor_following,
    "PLF": Topology.predecessor_leader_following,
    "TPF": Topology.two_predecessor_following,
    "TPLF": Topology.two_predecessor_leader_following,
}


def _gd(top, model):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return design_gains(top, model)


def _timed(gd, **kw):
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        td = design_triggering(gd, sigma=SIGMA, attack=ATTACK, tol=1e-3, **kw)
    return td, time.perf_counter() - t0


def main(argv=None) -> int:
    quick = "--quick" in (sys.argv[1:] if argv is None else argv)
    print(f"load average {os.getloadavg()}")
    grid = [("euler", PlatoonModel(0.2), (5, 10) if quick else (5, 10, 20, 30))]
    grid.append(("lag", PlatoonModel.actuator_lag(0.2, tau=0.5), (5,) if quick else (5, 10, 30)))
    print(
        f"{'model':6} {'topology':5} {'N':>3} {'alpha':>10} {'gamma':>10} {'budget':>10} "
        f"{'solves':>6} {'seconds':>8} {'ratio/BD':>8} recheck"
    )
    for mname, model, sizes in grid:
        for n in sizes:
            _, base = _timed(
                _gd(Topology.bidirectional_leader(n), model), multipliers="per_vehicle"
            )
            for tname, make in TOPS.items():
                gd = _gd(make(n), model)
                td, dt = _timed(gd)
                recheck_design(td)  # raises SerializationError when the re-check fails
                ok = True
                print(
                    f"{mname:6} {tname:5} {n:3d} {td.alpha:10.4g} {td.gamma:10.4g} "
                    f"{td.budget:10.4g} {td.solver_stats.num_solves:6d} {dt:8.2f} "
                    f"{dt / base:8.2f} {ok}"
                )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
