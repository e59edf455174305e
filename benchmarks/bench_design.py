"""Benchmark of design_gains: both methods, BD and range-3 topologies, N up to 10⁴.

Prints absolute times and ratios against two baselines measured in the same process:
the extreme-eigenvalue computation of the same topology (the cost floor of any design that
uses λ_min and λ_max), and, for the LMI bisection, the same bisection with the cvxpy problem
rebuilt (and recompiled) at every step instead of the DPP problem compiled once.

Run: ``python benchmarks/bench_design.py``. Thread settings are printed: on a 2-core machine
BLAS threads competing with another busy process can distort dense linear algebra.
"""

from __future__ import annotations

import os
import statistics
import time
import warnings

from platoon_design import SolverError, Topology, design_gains
from platoon_design.synthesis import _design_lmi

SIZES = (6, 100, 1000, 10_000)


def range_k(n: int, k: int = 3) -> Topology:
    links = [(i, j) for i in range(n + 1) for j in range(i + 1, min(i + k, n) + 1)]
    return Topology.from_edges(n, links)


def timed(fn, repeat: int = 3) -> float:
    """Median wall time of ``repeat`` warm calls (one warm-up call first)."""
    fn()
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return statistics.median(out)


def eig_time(make) -> float:
    def run():
        t = make()
        _ = t.lambda_min, t.lambda_max, t.laplacian_extremes()

    return timed(run)


def main() -> None:
    threads = {
        k: os.environ.get(k, "unset")
        for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
    }
    print(f"threads: {threads}; cores: {os.cpu_count()}")
    header = f"{'topology':<9} {'N':>6} {'eig [ms]':>9} {'riccati [ms]':>13} {'lmi [ms]':>9} {'lmi/eig':>8} {'rebuild/DPP':>12}"
    print(header)
    print("-" * len(header))
    warnings.simplefilter("ignore")
    for name, make in (("BD", Topology.bidirectional), ("range-3", range_k)):
        for n in SIZES:
            topo = make(n)
            te = eig_time(lambda n=n, make=make: make(n))
            try:
                tr = f"{1e3 * timed(lambda topo=topo: design_gains(topo)):13.1f}"
            except SolverError as exc:
                tr = f"{'error':>13}"
                note = str(exc).split(";")[-1].strip()
                print(f"  riccati N={n}: {type(exc).__name__}: {note[:90]}")
            tl = timed(lambda topo=topo: design_gains(topo, method="lmi"))
            tb = timed(
                lambda topo=topo: _design_lmi(topo, topo_model, 0.0, "CLARABEL", 1e-4, rebuild=True), repeat=1
            )
            print(
                f"{name:<9} {n:>6} {1e3 * te:9.2f} {tr} {1e3 * tl:9.1f} {tl / te:8.1f} {tb / tl:12.2f}"
            )


if __name__ == "__main__":
    from platoon_design import PlatoonModel

    topo_model = PlatoonModel()
    main()
