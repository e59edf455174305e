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
   of an N-vehicle topology. With the floor at N = 1000 (issue 23) also the integer-aware
   cutting-plane MILP bound (``_local_bound.local_lower_bound``, ``--milp-seconds``, default
   300) and what stops a window decomposition: the densest column sequence whose every
   window of ``m + 1`` vehicles has ``λ_max < T`` (exact windows, max mean cycle over the
   window graph, certified by a potential), and with ``--segments`` the cutting-plane MILP of
   one segment of 12 columns (tent weights); a decomposition proves ``λ_max ≥ T`` only where
   that density is below the floor's conductance ``c*``.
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
                milp_floor_bound(n, lim, floor, r)
                window_analysis(9.0 * floor / base, segments="--segments" in sys.argv)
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


def _seconds_arg(name: str, default: float) -> float:
    if name in sys.argv:
        return float(sys.argv[sys.argv.index(name) + 1])
    return default


def milp_floor_bound(n: int, lim: BandwidthLimits, floor: float, r) -> None:
    """Issue 23: the cutting-plane MILP bound (HiGHS's dual bound, never the incumbent),
    combined with the search's certified bound."""
    from platoon_design.mitigation._local_bound import local_lower_bound

    secs = _seconds_arg("--milp-seconds", 300.0)
    t0 = time.perf_counter()
    b = local_lower_bound(n, lim, lambda_min_floor=floor, time_limit=secs, max_rounds=10**6)
    t = time.perf_counter() - t0
    lb = min(max(r.lower_bound, b.value), r.lambda_max)
    gap = (r.lambda_max - lb) / r.lambda_max
    print(
        f"  integer-aware MILP bound ({b.status}, {b.rounds} rounds, {t:.1f} s): "
        f"{b.value:.6f} (SDP certified {r.bounds.get('sdp_certified', float('nan')):.6f}); "
        f"combined bound {lb:.6f}, rel. gap {gap:.1%} -> target <= 10 %: "
        f"{'met' if gap <= 0.10 else 'NOT met'} (needs a bound >= {0.9 * r.lambda_max:.6f})"
    )


def _window_sets(nv: int, T: float):
    """Every link set of the complete range-3 window on ``nv`` vehicles with ``λ_max < T``
    (the set of such sets is closed under removal: breadth-first over added links)."""
    links = [(i, j) for i in range(nv) for j in range(i + 1, min(nv, i + 4))]
    E = len(links)
    A = np.zeros((E, nv, nv))
    for e, (i, j) in enumerate(links):
        A[e, i, i] += 1
        A[e, j, j] += 1
        A[e, i, j] -= 1
        A[e, j, i] -= 1
    sets, lam = [np.zeros((1, E), bool)], [np.zeros(1)]
    cur, last = np.zeros((1, E), bool), np.full(1, -1)
    while len(cur):
        Hc = np.einsum("se,eij->sij", cur.astype(float), A)
        nb, nl = [], []
        for e in range(E):
            m = last < e
            if not m.any():
                continue
            ev = np.linalg.eigvalsh(Hc[m] + A[e])[:, -1]
            ok = ev < T + 1e-9  # conservative: a set at T within rounding stays in
            if ok.any():
                b = cur[m][ok].copy()
                b[:, e] = True
                nb.append(b)
                nl.append(np.full(int(ok.sum()), e))
                lam.append(ev[ok])
        if not nb:
            break
        cur, last = np.concatenate(nb), np.concatenate(nl)
        sets.append(cur)
    return links, np.concatenate(sets), np.concatenate(lam)


def _max_mean_cycle(m: int, links, S, lam, T: float, iters: int = 300) -> float:
    """Upper bound on the density (Σ d² per column) of any column sequence whose every
    window of ``m`` columns (``m + 1`` vehicles, links inside) has ``λ_max < T``: value
    iteration over the window graph, certified by ``max_edges(gain + φ(u) − φ(v))``."""
    bit = np.array([3 * i + (j - i) - 1 for i, j in links], dtype=np.int64)
    base = (S[lam < T + 1e-9].astype(np.int64) << bit).sum(1)
    free = [3 * (m - 1) + 1, 3 * (m - 1) + 2, 3 * (m - 2) + 2]  # links leaving the window
    ext = np.array([sum(((k >> t) & 1) << b for t, b in enumerate(free)) for k in range(8)])
    W = (base[:, None] | ext[None, :]).ravel()
    nst = 1 << (3 * (m - 1))
    u, v, col = W & (nst - 1), W >> 3, W & 7
    gain = (col & 1) * 1.0 + ((col >> 1) & 1) * 4.0 + ((col >> 2) & 1) * 9.0
    o = np.argsort(v, kind="stable")
    u, v, gain = u[o], v[o], gain[o]
    starts = np.flatnonzero(np.r_[True, v[1:] != v[:-1]])
    V = np.zeros(nst)
    for _ in range(iters):
        Vn = np.full(nst, -np.inf)
        Vn[v[starts]] = np.maximum.reduceat(V[u] + gain, starts)
        V = Vn - Vn[np.isfinite(Vn)].max()
    phi = np.where(np.isfinite(V), V, V[np.isfinite(V)].min())  # any finite φ is valid
    return float(np.max(gain + phi[u] - phi[v]))


def _segment_density(P: int, T: float, seconds: float) -> tuple[float, float, int]:
    """Cutting-plane MILP: the largest tent-weighted density of a segment of ``P`` columns
    with ``λ_max < T`` (top cuts from the solutions' top eigenvectors at every shift):
    ``(upper, witness, rounds)``, ``upper`` the smallest dual bound of the rounds, ``witness``
    the density of a segment with ``λ_max < T`` (numpy) when the cuts closed, else ``nan``."""
    from scipy.optimize import LinearConstraint, milp

    links = [(q, q + d) for q in range(P) for d in (1, 2, 3)]
    nv = P + 3
    a = np.array([i for i, _ in links])
    b = np.array([j for _, j in links])
    q = np.arange(P)
    psi = np.minimum(q + 1, P - q).astype(float)
    w = psi[a] / psi.sum() * (b - a) ** 2.0
    cuts = []

    def add(vec):
        nz = np.flatnonzero(np.abs(vec) > 1e-12)
        core = vec[nz.min() : nz.max() + 1] / np.linalg.norm(vec)
        for s in range(nv - len(core) + 1):
            x = np.zeros(nv)
            x[s : s + len(core)] = core
            cuts.append((x[a] - x[b]) ** 2)

    for k in range(nv):  # the degree cuts
        add(np.eye(nv)[k])
    t0, bound, rounds, witness = time.perf_counter(), math.inf, 0, math.nan
    while time.perf_counter() - t0 < seconds:
        rounds += 1
        left = seconds - (time.perf_counter() - t0)
        res = milp(
            -w,
            constraints=LinearConstraint(np.array(cuts), -np.inf, T),
            integrality=np.ones(len(links)),
            bounds=(0, 1),
            options={"time_limit": max(left, 1e-3)},
        )
        if res.mip_dual_bound is not None and math.isfinite(res.mip_dual_bound):
            bound = min(bound, -float(res.mip_dual_bound))
        if res.x is None or res.status != 0:
            break
        y = res.x > 0.5
        H = np.zeros((nv, nv))
        np.add.at(H, (a[y], a[y]), 1.0)
        np.add.at(H, (b[y], b[y]), 1.0)
        np.add.at(H, (a[y], b[y]), -1.0)
        np.add.at(H, (b[y], a[y]), -1.0)
        ev, V = np.linalg.eigh(H)
        if ev[-1] < T:  # a segment with λ_max < T reaches the bound: it is the maximum
            witness = float(w[y].sum())
            break
        add(V[:, -1])
    return bound, witness, rounds


def window_analysis(cstar: float, *, segments: bool) -> None:
    """Issue 23: why a window decomposition does not reach the target (printed figures)."""
    t0 = time.perf_counter()
    rows = []
    for m in (5, 6, 7):
        links, S, lam = _window_sets(m + 1, 6.0)
        for T in (5.0, 5.4545, 6.0):
            rows.append(f"m={m}, T={T}: {_max_mean_cycle(m, links, S, lam, T):.4f}")
    print(
        f"  window decomposition ({time.perf_counter() - t0:.1f} s): densest sequence whose "
        f"every (m+1)-vehicle window has λmax < T — " + "; ".join(rows) + f" (c* = {cstar:.4f}:"
        " a bound needs density < c*)"
    )
    if segments:
        for T in (5.0, 5.4545):
            t0 = time.perf_counter()
            d, wit, k = _segment_density(12, T, _seconds_arg("--segment-seconds", 150.0))
            found = (
                f"a segment with λmax < T reaches {wit:.4f}"
                if math.isfinite(wit)
                else "cuts not closed"
            )
            print(
                f"  segment of 12 columns, T = {T}: tent-weighted density <= {d:.4f} ({found}; "
                f"{k} rounds, {time.perf_counter() - t0:.1f} s), against c* = {cstar:.4f}"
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
