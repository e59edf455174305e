"""Speed of the SUMO bridge against the toolbox's simulator, measured in the same process.

Prints steps per second (best of a few repeats, 500 steps) for N = 6 and N = 50 followers,
static broadcast rule (the shared step function), under

* ``simulate`` (the toolbox's simulator: the baseline, its compiled kernel warmed up first),
  and the same with the kernel off (``_kernel.ENABLED = False``: the numpy step), both
  reported so that neither comparison is hidden,
* ``run_reference`` (the same per-step controller loop as the SUMO run, with a numpy plant:
  the cost of stepping the controller one step at a time from Python),
* ``simulate_sumo`` fidelity (a) (ZOH: ``setAcceleration``) and (b) (CC engine lag),

and the ratios ``simulate_sumo / simulate`` (default and numpy step) and ``run_reference / simulate_sumo`` (how much
SUMO itself and libsumo's per-vehicle calls cost). SUMO's start-up (``netconvert``, loading)
is included in each ``simulate_sumo`` time; it is measured on a 1-step run and the last column
gives SUMO (a)'s steps per second without it. libsumo sets and reads one vehicle per call, so
the SUMO step costs one Python call per vehicle (there is no vectorised setter).

A second table (issue 23) gives SUMO (a)'s start-up (1-step run) and total (``--steps`` run)
with the network cache (:mod:`platoon_design.sumo._netcache`: the road is built by
``netconvert`` once and copied afterwards) and without it (``PLATOON_DESIGN_SUMO_NET_CACHE=0``,
``netconvert`` in a subprocess every run, as before the cache), timed alternately in the same
process, and the share of the total the start-up is.

Run: ``.venv/bin/python benchmarks/bench_sumo.py`` (``--repeats 1`` for a quick look).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time

import numpy as np

from platoon_design import Topology, design_gains
from platoon_design.simulation import StaticTrigger, _kernel, random_initial_state, simulate
from platoon_design.sumo import _netcache, run_reference, simulate_sumo


def best_of(repeats: int, fn, *args, **kwargs) -> float:
    """Best wall time of ``fn(*args, **kwargs)`` over ``repeats`` runs."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(*args, **kwargs)
        times.append(time.perf_counter() - t0)
    return min(times)


def with_cache(on: bool, fn, *args, **kwargs):
    """``fn(*args, **kwargs)`` with the network cache on or off."""
    old = os.environ.get(_netcache.ENV)
    if on:
        os.environ.pop(_netcache.ENV, None)
    else:
        os.environ[_netcache.ENV] = "0"
    try:
        return fn(*args, **kwargs)
    finally:
        if old is None:
            os.environ.pop(_netcache.ENV, None)
        else:
            os.environ[_netcache.ENV] = old


def cache_rows(gains, x0, trig, steps: int, reps: int) -> list[tuple]:
    """Start-up and total of SUMO (a), network cache off and on, timed alternately."""
    times = {(c, s): [] for c in (False, True) for s in (1, steps)}
    with_cache(True, simulate_sumo, gains, trigger=trig, steps=1, initial_state=x0)  # store
    for _ in range(reps):
        for s in (1, steps):
            for c in (False, True):
                t0 = time.perf_counter()
                with_cache(c, simulate_sumo, gains, trigger=trig, steps=s, initial_state=x0)
                times[(c, s)].append(time.perf_counter() - t0)
    best = {k: min(v) for k, v in times.items()}
    return [
        (
            "netconvert every run" if not c else "cached network",
            f"{best[(c, 1)]:.3f}",
            f"{best[(c, steps)]:.3f}",
            f"{best[(c, 1)] / best[(c, steps)]:.0%}",
        )
        for c in (False, True)
    ] + [
        (
            "cached / netconvert",
            f"{best[(True, 1)] / best[(False, 1)]:.2f}x",
            f"{best[(True, steps)] / best[(False, steps)]:.2f}x",
            "",
        )
    ]


def table(header, rows) -> None:
    cells = [tuple(str(c) for c in r) for r in [header, *rows]]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    for k, r in enumerate(cells):
        print("  " + "  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)))
        if k == 0:
            print("  " + "  ".join("-" * w for w in widths))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--steps", type=int, default=500)
    args = ap.parse_args()
    import libsumo

    print(
        "platform:",
        platform.platform(),
        "| python",
        platform.python_version(),
        "| numpy",
        np.__version__,
        "|",
        libsumo.getVersion()[1],
    )
    steps, reps = args.steps, args.repeats
    header = (
        "N",
        "simulate",
        "simulate (numpy)",
        "controller loop",
        "SUMO (a) zoh",
        "SUMO (b) lag",
        "SUMO(a)/simulate",
        "SUMO(a)/numpy",
        "loop/SUMO(a)",
        "SUMO start (s)",
        "SUMO (a) w/o start",
    )
    rows, caches = [], {}
    for n in (6, 50):
        topo = Topology.bidirectional(n)
        gains = design_gains(topo, xi=math.sqrt(0.98)) if n == 6 else design_gains(topo)
        x0 = None if n == 6 else random_initial_state(n, 0)
        trig = StaticTrigger(1e-7)
        caches[n] = (gains, x0)
        kw = {"trigger": trig, "steps": steps, "initial_state": x0}
        simulate(topo, gains, **{**kw, "steps": 2})  # compile (or load) the kernel first
        t_sim = best_of(reps, simulate, topo, gains, **kw)
        on = _kernel.ENABLED
        _kernel.ENABLED = False
        try:
            t_np = best_of(reps, simulate, topo, gains, **kw)
        finally:
            _kernel.ENABLED = on
        t_loop = best_of(reps, run_reference, gains, plant="zoh", **kw)
        t_a = best_of(reps, simulate_sumo, gains, **kw)
        t_b = best_of(reps, simulate_sumo, gains, model_lag=0.5, **kw)
        t_start = best_of(reps, simulate_sumo, gains, trigger=trig, steps=1, initial_state=x0)
        sps = [steps / t for t in (t_sim, t_np, t_loop, t_a, t_b)]
        rows.append(
            (
                n,
                *(f"{s:,.0f}" for s in sps),
                f"{t_a / t_sim:.1f}x slower",
                f"{t_a / t_np:.1f}x slower",
                f"{t_a / t_loop:.1f}x slower",
                f"{t_start:.3f}",
                f"{(steps - 1) / max(t_a - t_start, 1e-9):,.0f}",
            )
        )
    print(f"steps per second ({steps} steps, static rule, best of {reps}):")
    table(header, rows)
    load = os.getloadavg() if hasattr(os, "getloadavg") else ("n/a",)
    for n, (gains, x0) in caches.items():
        print()
        print(
            f"SUMO (a) start-up and total, N = {n}, {steps} steps, best of {reps} "
            f"(load average {load[0]:.2f}):"
        )
        table(
            ("network", "start-up (1 step, s)", f"total ({steps} steps, s)", "start-up share"),
            cache_rows(gains, x0, trig, steps, reps),
        )


if __name__ == "__main__":
    main()
