"""Benchmark of the topology search (issue 5).

Run:  .venv/bin/python benchmarks/bench_topology.py [--quick]

Prints absolute times and ratios against baselines measured in the same process:

1. Exact search, communication range 3, N = 6..12: nodes explored against the size of the
   candidate set (2^links), time to the proven optimum (a) with the structural bound, which
   closes the gap at once, (b) by branch and bound alone (bound disabled), (c) for the exact
   ranked top-10 list, (d) with a λ_min floor a quarter of the way from the tree optimum's
   λ_min to that of the densest admissible topology (the bound no longer closes the gap). Baseline:
   a vectorised brute-force enumeration, measured per link set on N = 6 and N = 7, times 2^links.
2. Long platoons N ∈ {50, 200, 1000}: heuristic search with a certified lower bound and its
   gap, without and with a λ_min floor. Baseline: one dense λ_max evaluation (numpy eigvalsh)
   of an N-vehicle topology.
3. Scaling without a floor (issues 12.4, 16.11), N ∈ {300, 1000, 3000, 10⁴, 3·10⁴}: time and the
   fitted exponent; per-call baselines in the same process: the extreme eigenvalues by
   ``scipy.linalg.eig_banded(select="i")`` (what the search used) against the banded-Cholesky
   bisection, and the structural bound by one tridiagonal solve per pin position against the
   twisted factorisations. Targets: N = 3000 < 1.5 s, exponent ≤ 1.2.

The machine's BLAS threads matter (2 shared cores): the settings are printed, not changed.
"""

from __future__ import annotations

import math
import os
import sys
import time

import numpy as np

from platoon_design import Topology
from platoon_design.mitigation import (
    BandwidthLimits,
    multi_path,
    search_topologies,
)
from platoon_design.mitigation._branch_bound import _BranchAndBound
from platoon_design.mitigation._heuristics import LinkSpace


def brute_force_time(n: int, r: int) -> tuple[float, float, int]:
    """Seconds for a vectorised enumeration of every link set, the optimum and #links."""
    links = [(i, j) for i in range(n + 1) for j in range(i + 1, n + 1) if j - i <= r]
    E = len(links)
    M = np.zeros((E, n, n))
    for e, (i, j) in enumerate(links):
        M[e, j - 1, j - 1] += 1
        if i > 0:
            M[e, i - 1, i - 1] += 1
            M[e, i - 1, j - 1] -= 1
            M[e, j - 1, i - 1] -= 1
    t0 = time.perf_counter()
    best = math.inf
    for start in range(0, 2**E, 1 << 15):
        mm = np.arange(start, min(2**E, start + (1 << 15)), dtype=np.int64)
        B = ((mm[:, None] >> np.arange(E)[None, :]) & 1).astype(float)
        B = B[B.sum(axis=1) >= n]
        ev = np.linalg.eigvalsh(np.einsum("se,eij->sij", B, M))
        ok = ev[:, 0] > 1e-9
        if ok.any():
            best = min(best, float(ev[ok, -1].min()))
    return time.perf_counter() - t0, best, E


def bb_only(n: int, lim: BandwidthLimits, floor=None) -> tuple[float, int, float]:
    """Branch and bound without the structural bound and without incumbents."""
    space = LinkSpace(n, lim.candidate_links(n), lim, floor)
    t0 = time.perf_counter()
    bb = _BranchAndBound(
        space, mode="top", top=1, deadline=math.inf, progress=lambda *a, **k: None, lb=0.0
    )
    bb.run()
    return time.perf_counter() - t0, bb.nodes, bb.best[0][0]


def main() -> int:
    quick = "--quick" in sys.argv
    print("bench_topology: topology search (issue 5)")
    print(
        f"  cpu_count={os.cpu_count()}  "
        + "  ".join(
            f"{k}={os.environ.get(k, 'unset')}"
            for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
        )
    )

    # ------------------------------------------------------------------ baseline
    t6, opt6, e6 = brute_force_time(6, 3)
    t7, opt7, e7 = brute_force_time(7, 3)
    per_set = t7 / 2**e7
    for n, opt in ((6, opt6), (7, opt7)):  # the baseline doubles as a cross-check
        assert abs(search_topologies(n, BandwidthLimits(3), top=1).lambda_max - opt) < 1e-9
    print(
        f"\nbaseline: brute force N=6 ({2**e6:,} sets) {t6:.3f} s, N=7 ({2**e7:,} sets) "
        f"{t7:.3f} s -> {per_set * 1e6:.2f} µs per link set"
    )

    # ------------------------------------------------------------------ exact, range 3
    print("\n1. exact search, range 3 (times in s; 'brute est.' = 2^links × per-set baseline)")
    hdr = (
        "N",
        "links",
        "2^links",
        "proof (bound)",
        "B&B-only nodes",
        "nodes/2^links",
        "B&B-only time",
        "top-10 nodes",
        "top-10 time",
        "floor nodes",
        "floor time",
        "brute est.",
        "speed-up B&B",
    )
    print("  " + " | ".join(hdr))
    ns = range(6, 13) if not quick else (6, 9, 12)
    lim = BandwidthLimits(3)
    for n in ns:
        t0 = time.perf_counter()
        res = search_topologies(n, lim, top=1, method="exact")
        t_bound = time.perf_counter() - t0
        assert res.proven_optimal
        tb, nodes, best = bb_only(n, lim)
        assert abs(best - res.lambda_max) < 1e-9
        t0 = time.perf_counter()
        res10 = search_topologies(n, lim, top=10, method="exact", list_time_limit=None)
        t10 = time.perf_counter() - t0
        assert res10.complete
        # a floor a quarter of the way from the tree optimum's λmin to the densest topology's
        base = multi_path(n, 3).lambda_min
        floor = base + 0.25 * (Topology.from_edges(n, lim.candidate_links(n)).lambda_min - base)
        t0 = time.perf_counter()
        resf = search_topologies(n, lim, lambda_min_floor=floor, top=1, method="exact")
        tf = time.perf_counter() - t0
        assert resf.proven_optimal
        E = res.num_candidate_links
        est = per_set * 2**E
        print(
            f"  {n} | {E} | {2**E:.2e} | {t_bound:.3f} | {nodes:,} | {nodes / 2**E:.1e} | "
            f"{tb:.3f} | {res10.nodes_explored:,} | {t10:.2f} | {resf.nodes_explored:,} | "
            f"{tf:.3f} | {est:.3g} | {est / tb:.2e}"
        )
        if n == 12:
            target = "met" if t_bound < 10 and tb < 10 else "NOT met"
            print(
                f"  target N=12 range 3 proven optimal < 10 s: {target} "
                f"(bound {t_bound:.3f} s, branch and bound alone {tb:.3f} s)"
            )

    # ------------------------------------------------------------------ long platoons
    print(
        "\n2. long platoons, range 3: heuristic + certified bound "
        "(ratio = search time / one dense eigvalsh of the N-vehicle H)"
    )
    print(
        "  N | floor | λmax | certified bound | gap | rel. gap | bounds | time | dense eig | ratio"
    )
    for n in (50, 200, 1000) if not quick else (50, 1000):
        H = multi_path(n, 3).H
        t0 = time.perf_counter()
        np.linalg.eigvalsh(H)
        t_eig = time.perf_counter() - t0
        dense = Topology.from_edges(n, lim.candidate_links(n)).lambda_min
        base = multi_path(n, 3).lambda_min
        for label, floor in (("none", None), ("25%", base + 0.25 * (dense - base))):
            t0 = time.perf_counter()
            r = search_topologies(n, lim, lambda_min_floor=floor, top=1)
            t = time.perf_counter() - t0
            bnames = ",".join(f"{k}={v:.4f}" for k, v in r.bounds.items() if k != "sdp_relaxation")
            print(
                f"  {n} | {label if floor is None else f'{floor:.2e}'} | {r.lambda_max:.6f} | "
                f"{r.lower_bound:.6f} | {r.gap:.2e} | {r.relative_gap:.1%} | {bnames} | "
                f"{t:.2f} | {t_eig:.4f} | {t / t_eig:.0f}"
            )
            if n == 1000:
                ok = "met" if t < 30 and math.isfinite(r.gap) else "NOT met"
                print(f"  target N=1000 certified gap < 30 s ({label} floor): {ok} ({t:.2f} s)")
            if n == 1000 and floor is not None:
                ok = "met" if r.relative_gap <= 0.10 else "NOT met"
                print(f"  target N=1000 floor gap <= 10 % (issue 23): {ok} ({r.relative_gap:.1%})")
                periodic_floor_analysis(n, floor, base, r.lower_bound)
    scaling(quick)
    return 0


def periodic_floor_analysis(n: int, floor: float, base: float, lb: float) -> None:
    """Issue 23: the best *periodic* design for the floor. A pattern of period ``p`` needs a
    homogenised conductance ``c ≥ c* = 9·floor/λ_min(multi-path)`` (the multi-path has
    ``c = 9``); over every pattern of period ``≤ 6`` (range 3, 2^18 at ``p = 6``), the
    smallest infinite-strip ``λ_max`` meeting it bounds what any periodic topology reaches."""
    from platoon_design.mitigation._heuristics import bloch_table

    cstar = 9.0 * floor / base
    best = (math.inf, 0)
    t0 = time.perf_counter()
    tables = [bloch_table(3, p)[1:3] for p in range(1, 7)]
    for p, (lmax, c) in enumerate(tables, 1):
        ok = c >= cstar
        if ok.any() and lmax[ok].min() < best[0]:
            best = (float(lmax[ok].min()), p)
    # a mixture of patterns (denser near the leader, where λ_min's eigenvector varies most)
    # has an effective conductance at most its densest pattern's: below best[0], at most
    below = max(float(c[lmax < best[0] - 1e-6].max(initial=0.0)) for lmax, c in tables)
    print(
        f"  periodic designs (period <= 6, {time.perf_counter() - t0:.1f} s): c* = {cstar:.4f}, "
        f"smallest strip λmax = {best[0]:.6f} (period {best[1]}): a periodic topology's gap "
        f"to the certified bound is >= {(best[0] - lb) / lb:.1%}; 10 % needs λmax <= "
        f"{1.1 * lb:.6f}, or a bound >= {best[0] / 1.1:.6f}"
    )
    print(
        f"  every pattern with strip λmax < {best[0]:.6f} has c <= {below:.4f} "
        f"{'<' if below < cstar else '>='} c*: no periodic mixture below it meets the floor "
        "(periodic designs, first-order homogenisation): the rest of the gap is in the bound"
    )


def _old_beta(m: int) -> float:
    """The structural bound as it was: one tridiagonal eigenvalue solve per pin position."""
    import scipy.linalg as sla

    off, base = -np.ones(m - 1), np.full(m, 2.0)
    base[0] = base[-1] = 1.0
    best = math.inf
    for p in range((m + 1) // 2):
        d = base.copy()
        d[p] += 1.0
        lam = sla.eigvalsh_tridiagonal(d, off, select="i", select_range=(m - 1, m - 1))[0]
        best = min(best, float(lam))
    return best


def scaling(quick: bool) -> None:
    import scipy.linalg as sla

    from platoon_design.mitigation import bounds
    from platoon_design.mitigation._banded import banded_extremes

    print("\n3. scaling without a floor, range 3 (heuristic; the structural bound closes the gap)")
    print("  N | time [s] | proven | λmax − closed form")
    lim = BandwidthLimits(3)
    ns = (300, 1000, 3000, 10_000) if quick else (300, 1000, 3000, 10_000, 30_000)
    times = {}
    for n in ns:
        t0 = time.perf_counter()
        r = search_topologies(n, lim, top=1)
        times[n] = time.perf_counter() - t0
        err = r.lambda_max - multi_path(n, 3).lambda_max
        print(f"  {n} | {times[n]:.3f} | {r.proven_optimal} | {err:.1e}")
    big = [n for n in ns if n >= 1000]
    slope = np.polyfit(np.log(big), np.log([times[n] for n in big]), 1)[0]
    ok = times[3000] < 1.5 and slope <= 1.2
    print(
        f"  target N=3000 < 1.5 s and exponent <= 1.2 (fit over N >= 1000): "
        f"{times[3000]:.3f} s, N^{slope:.2f} -> {'met' if ok else 'NOT met'}"
    )
    # per-call baselines at N = 3000
    n = 3000
    x_links = multi_path(n, 3)
    H = x_links.H_sparse
    ab = np.zeros((4, n))
    for k in range(4):
        ab[k, : n - k] = H.diagonal(-k)
    reps = 3
    t0 = time.perf_counter()
    for _ in range(reps):
        sla.eig_banded(ab, lower=True, eigvals_only=True, select="i", select_range=(0, 0))
        sla.eig_banded(ab, lower=True, eigvals_only=True, select="i", select_range=(n - 1, n - 1))
    t_old = (time.perf_counter() - t0) / reps
    t0 = time.perf_counter()
    for _ in range(reps):
        banded_extremes(ab)
    t_new = (time.perf_counter() - t0) / reps
    print(
        f"  extreme eigenvalues at N={n}: eig_banded(select) {t_old * 1e3:.1f} ms, banded "
        f"Cholesky bisection {t_new * 1e3:.1f} ms -> {t_old / t_new:.0f}x"
    )
    m = n // 3
    t0 = time.perf_counter()
    b_old = _old_beta(m)
    t_old = time.perf_counter() - t0
    t0 = time.perf_counter()
    b_new = bounds._beta(m)
    t_new = time.perf_counter() - t0
    print(
        f"  structural bound at N={n} (m={m}): per-pin tridiagonal solves {t_old * 1e3:.1f} ms, "
        f"twisted factorisations {t_new * 1e3:.1f} ms -> {t_old / t_new:.0f}x "
        f"(values differ by {abs(b_old - b_new):.1e})"
    )


if __name__ == "__main__":
    sys.exit(main())
