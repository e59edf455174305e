"""Benchmark: one margin solve of the dense cyclic route, barrier method vs Clarabel (issue 20).

For cyclic random digraphs of ``tools/acceptance_matrix.py`` (seed, N) × a model, the
per-vehicle S-procedure margin problem of the triggering certificate (static rule, full
attack ``k_v = 3.25``, the default graph weighting) at ``σ`` and a decay/growth level is
solved by the barrier method :func:`platoon_design._barrier.maximise_margin` through
``_Family._barrier_solve`` (one BLAS thread, :func:`platoon_design._blas.one_thread`, as the
package calls it) and by Clarabel through the same family's cvxpy problem (the baseline,
same process), alternately, ``--repeat`` times each; printed: the block size ``2nN``, the
median wall time of each, their ratio, both margins ``t`` and the barrier method's relative
gap to Clarabel's; then the same barrier solve with OpenBLAS at its default thread count
(outside :func:`~platoon_design._blas.one_thread`) and the ratio to the one-thread time.
Report ``uptime`` with the figures (2 shared cores).

Run: ``.venv/bin/python benchmarks/bench_cyclic_barrier.py [--cells 1014:9:lag 1000:11:lag]``
"""

from __future__ import annotations

import argparse
import os
import pathlib
import statistics
import sys
import time
import warnings

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent / "tools"))


def main(argv=None) -> int:
    import acceptance_matrix as am

    from platoon_design import GainAttack
    from platoon_design._blas import one_thread
    from platoon_design.triggering import sprocedure as sp

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cells", nargs="+", default=["1014:9:lag", "1000:11:lag", "1019:7:zoh"])
    ap.add_argument("--sigma", type=float, default=1e-5)
    ap.add_argument("--alpha", type=float, default=0.001)
    ap.add_argument("--gamma", type=float, default=0.5)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args(argv)
    print(f"load average: {os.getloadavg()}")
    print(
        f"{'cell':>14} {'2nN':>4} {'joint':>5} {'barrier s':>9} {'clarabel s':>10} "
        f"{'ratio':>6} {'t barrier':>11} {'t clarabel':>11} {'rel gap':>8} "
        f"{'threads s':>9} {'ratio':>6}"
    )
    for cell in a.cells:
        seed, n, model = cell.split(":")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            gd = am._gain_design(
                am.make_topology("random", int(n), int(seed)), am.make_model(model)
            )
        fam = sp._Family(
            gd, GainAttack(attacked_kv=3.25), "per_vehicle", "static", None, None, None, "CLARABEL"
        )
        par = fam.sigma_params(a.sigma)
        k = 2 * fam.nx * fam.m
        for joint in (False, True):
            g = a.gamma if joint else None
            tb, tc, tt, sb, sc = [], [], [], None, None
            for _ in range(a.repeat):
                fam._barrier_last = {}  # cold starts: the same problem each time
                t0 = time.perf_counter()
                with one_thread():
                    sb = fam._barrier_solve(joint, par, a.alpha, g)
                tb.append(time.perf_counter() - t0)
                stats = {
                    "num_solves": 0,
                    "failures": 0,
                    "inaccurate": 0,
                    "solve_time": 0.0,
                    "status": "",
                }
                fam.barrier = False
                t0 = time.perf_counter()
                sc = fam.solve(joint, par, a.alpha, g, stats)
                tc.append(time.perf_counter() - t0)
                fam.barrier = True
                fam._barrier_last = {}
                t0 = time.perf_counter()
                fam._barrier_solve(joint, par, a.alpha, g)  # default BLAS threads
                tt.append(time.perf_counter() - t0)
            mb, mc, mt = statistics.median(tb), statistics.median(tc), statistics.median(tt)
            gap = (sc["t"] - sb["t"]) / abs(sc["t"])
            print(
                f"{cell:>14} {k:>4} {joint!s:>5} {mb:9.3f} {mc:10.3f} {mc / mb:6.1f} "
                f"{sb['t']:11.4e} {sc['t']:11.4e} {gap:8.1e} {mt:9.3f} {mt / mb:6.1f}"
            )
    print(f"load average: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
