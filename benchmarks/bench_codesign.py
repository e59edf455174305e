"""Benchmark: co-design of topology, gain and trigger against one ``design_triggering`` call.

For N ∈ {6, 20, 100}: ``co_design`` under a communication range of 3 (topology search, gain
grid over Lemma 1's window, σ by bisection on the mode-dependent certificate), attacked
k_v = 3.25 on every follower. N = 6 requires the reference attack's dwell class D(12, 88)
(budget > 0.12) and ranks by simulated broadcasts (the acceptance case of issue 13); N = 20
and 100 certify the decay only (one-step certificates cannot reach 0.12 there, see the
tutorial) with ``objective="max_sigma"``. The baseline, run in the same process, is one
``design_triggering(gd, sigma=1e-6, multipliers="aggregated")`` on BD with the paper's gain
(ξ² = 0.98), decay and growth. Wall-clock seconds; ratios against the baseline.
Target: N = 6 co-design < 60 s.

Run: ``.venv/bin/python benchmarks/bench_codesign.py``
"""

from __future__ import annotations

import math
import os
import platform
import time

import numpy as np

from platoon_design import BandwidthLimits, GainAttack, Topology, design_gains
from platoon_design.attacks import AttackSequence, DwellTime
from platoon_design.codesign import co_design
from platoon_design.triggering import design_triggering


def main() -> None:
    threads = {
        k: os.environ.get(k, "unset")
        for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
    }
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    print(
        f"# bench_codesign  python {platform.python_version()}  numpy {np.__version__}  "
        f"cores {os.cpu_count()}  load {load:.1f}  threads {threads}"
    )
    gd = design_gains(Topology.bidirectional(6), xi=math.sqrt(0.98))
    design_triggering(gd, sigma=1e-6, multipliers="aggregated")  # warm-up
    t0 = time.perf_counter()
    design_triggering(gd, sigma=1e-6, multipliers="aggregated")
    base = time.perf_counter() - t0
    print(f"baseline design_triggering (BD, N = 6, sigma = 1e-6): {base:.3f} s")
    ref = DwellTime.from_sequence(AttackSequence.reference())
    rows = []
    for n in (6, 20, 100):
        kw = (
            {"budget": ref, "objective": "min_broadcasts"}
            if n == 6
            else {"budget": None, "objective": "max_sigma", "candidates": 1}
        )
        t0 = time.perf_counter()
        d = co_design(None, BandwidthLimits(3), n=n, attack=GainAttack(), **kw)
        t = time.perf_counter() - t0
        tm = d.search["timings"]
        rows.append((n, kw["objective"], t, t / base, d, tm))
    print(
        f"{'N':>4} {'objective':>15} {'time [s]':>9} {'ratio':>8} {'screen':>7} {'sim':>7} "
        f"{'certify':>8} {'sigma':>10} {'budget':>8} {'bcast(att)':>10}"
    )
    for n, obj, t, r, d, tm in rows:
        budget = "-" if d.budget is None else f"{d.budget:.4f}"
        print(
            f"{n:>4} {obj:>15} {t:>9.2f} {r:>8.1f} {tm['screen']:>7.2f} {tm['simulate']:>7.2f} "
            f"{tm['certify']:>8.2f} {d.sigma:>10.3g} {budget:>8} {d.broadcasts.get('attack', math.nan):>10.1f}"
        )
    t6 = rows[0][2]
    print(f"target N = 6 co-design < 60 s: {'met' if t6 < 60 else 'NOT met'} ({t6:.1f} s)")


if __name__ == "__main__":
    main()
