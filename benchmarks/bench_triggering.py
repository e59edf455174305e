"""Benchmark: rigorous triggering certificates, per-vehicle vs aggregated multipliers.

Per-vehicle LMI (one 4N×4N block, Clarabel's chordal decomposition) for N ∈ {6, 20, 50};
aggregated LMI (two 4×4 blocks at λ_min(H), λ_max(H)) for N ∈ {6, 100, 10⁴}. Topology: the
bidirectional chain with every follower pinned (BDL), gain from ``design_gains(method="lmi")``,
static rule at σ = 10⁻⁴, attacked k_v = 3.25 on every follower, objective "max_decay" (decay
bisection, then growth bisection with the same P). Times are wall-clock seconds of
``design_triggering`` alone (gain design excluded); ratios are against the aggregated N = 6
run in this process. Target: aggregated N = 10⁴ under 5 s.

Second part (``multipliers="auto"``, issue 13.4): per-vehicle against aggregated on the same
designs, BDL with N ∈ {8, 12, 20, 30} (LMI and Riccati gains) and BD with N = 6 (Riccati) at
σ = 10⁻⁶ and the attack above: the certified α, γ and budget of both, their relative
differences, and the speed-up ``time(per_vehicle) / time(aggregated)``.

Third part (issue 16.12, ``--per-vehicle`` for it only): the per-vehicle certificate of the
first part (BDL, LMI gain, σ = 10⁻⁴, attacked k_v = 3.25, "max_decay") at N ∈ {6, 20, 50} by
the default (warm) route of ``certify`` against the plain bisection route
(``certificates._certify(..., warm=False)``, the route before issue 16.12) in the same
process: times, ratio old/new, the fitted exponent of time in N for both, the number of
solves, the relative differences of α, γ and budget, and the numpy re-check of the new
certificate (``recheck(...)["holds"]``).

Run: ``.venv/bin/python benchmarks/bench_triggering.py`` (``--auto`` or ``--per-vehicle`` for
one part only)
"""

from __future__ import annotations

import os
import platform
import time

import numpy as np

from platoon_design import GainAttack, Topology, design_gains
from platoon_design.triggering import certify, design_triggering, recheck

SIGMA = 1e-4
ATTACK = GainAttack()


def run(n: int, multipliers: str):
    top = Topology.bidirectional_leader(n)
    t0 = time.perf_counter()
    lam = (top.lambda_min, top.lambda_max)
    t_eig = time.perf_counter() - t0
    gd = design_gains(top, method="lmi")
    t0 = time.perf_counter()
    d = design_triggering(gd, sigma=SIGMA, attack=ATTACK, multipliers=multipliers)
    t = time.perf_counter() - t0
    return {"n": n, "mult": multipliers, "time": t, "eig": t_eig, "design": d, "gd": gd, "lam": lam}


def auto_choice() -> None:
    """Per-vehicle vs aggregated multipliers: same figures? how much faster?"""
    sigma = 1e-6
    print(f"\nauto choice: per-vehicle vs aggregated, sigma = {sigma:g}, attacked k_v = 3.25")
    print(
        f"{'topology':>10} {'gain':>8} {'N':>4} {'alpha pv':>12} {'alpha ag':>12} {'rel':>9} "
        f"{'gamma pv':>11} {'gamma ag':>11} {'rel':>9} {'budget rel':>10} {'t pv':>7} "
        f"{'t ag':>6} {'speed-up':>8}"
    )
    cases = [("BD", "riccati", 6)] + [
        ("BDL", g, n) for g in ("lmi", "riccati") for n in (8, 12, 20, 30)
    ]
    for name, method, n in cases:
        top = Topology.bidirectional(n) if name == "BD" else Topology.bidirectional_leader(n)
        gd = design_gains(top, method=method)
        out = {}
        for mult in ("aggregated", "per_vehicle"):
            t0 = time.perf_counter()
            d = design_triggering(gd, sigma=sigma, attack=ATTACK, multipliers=mult)
            out[mult] = (d, time.perf_counter() - t0)
        (pv, tp), (ag, ta) = out["per_vehicle"], out["aggregated"]

        def rel(a, b):
            return (a - b) / abs(a)

        print(
            f"{name:>10} {method:>8} {n:>4} {pv.alpha:12.8f} {ag.alpha:12.8f} "
            f"{rel(pv.alpha, ag.alpha):+9.1e} {pv.gamma:11.7f} {ag.gamma:11.7f} "
            f"{rel(pv.gamma, ag.gamma):+9.1e} {rel(pv.budget, ag.budget):+10.1e} {tp:7.2f} "
            f"{ta:6.2f} {tp / ta:8.1f}"
        )


def per_vehicle_routes(ns=(6, 20, 50)) -> None:
    """Per-vehicle certificate: warm route (default) against the plain bisection route."""
    from platoon_design.triggering import certificates as C

    print(
        f"\nper-vehicle certificate, warm route vs plain bisection (BDL, LMI gain, sigma = "
        f"{SIGMA:g}, attacked k_v = 3.25, max_decay)"
    )
    print(
        f"{'N':>4} {'t old [s]':>10} {'t new [s]':>10} {'old/new':>8} {'solves old':>10} "
        f"{'solves new':>10} {'rel alpha':>10} {'rel gamma':>10} {'rel budget':>10} {'recheck':>8}"
    )
    kw = dict(
        sigma=SIGMA,
        attack=ATTACK,
        scheme="static",
        multipliers="per_vehicle",
        objective="max_decay",
        required_budget=None,
        rho=None,
        vartheta=None,
        theta=None,
        solver="CLARABEL",
        tol=1e-6,
    )
    t_old, t_new = [], []
    for n in ns:
        gd = design_gains(Topology.bidirectional_leader(n), method="lmi")
        res = {}
        for warm in (False, True):
            t0 = time.perf_counter()
            res[warm] = (C._certify(gd, warm=warm, **kw), time.perf_counter() - t0)
        (old, to), (new, tn) = res[False], res[True]
        t_old.append(to)
        t_new.append(tn)

        def rel(a, b):
            return abs(a - b) / abs(b)

        holds = recheck(new, gd, ATTACK)["holds"]
        print(
            f"{n:>4} {to:10.2f} {tn:10.2f} {to / tn:8.2f} {old.solver_stats.num_solves:>10} "
            f"{new.solver_stats.num_solves:>10} {rel(new.alpha, old.alpha):10.1e} "
            f"{rel(new.gamma, old.gamma):10.1e} {rel(new.budget, old.budget):10.1e} {holds!s:>8}"
        )
    ln = np.log(np.asarray(ns, dtype=float))
    e_old = float(np.polyfit(ln, np.log(t_old), 1)[0])
    e_new = float(np.polyfit(ln, np.log(t_new), 1)[0])
    print(
        f"fitted exponent of time in N ({', '.join(map(str, ns))}): old {e_old:.2f}, new {e_new:.2f}"
        "  (solves count the aggregated hints of the new route too)"
    )
    tail_old = float(np.log(t_old[-1] / t_old[-2]) / (ln[-1] - ln[-2]))
    tail_new = float(np.log(t_new[-1] / t_new[-2]) / (ln[-1] - ln[-2]))
    print(f"exponent between N = {ns[-2]} and {ns[-1]}: old {tail_old:.2f}, new {tail_new:.2f}")


def main() -> None:
    threads = {
        k: os.environ.get(k, "unset")
        for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
    }
    print(
        f"# bench_triggering  python {platform.python_version()}  numpy {np.__version__}  "
        f"cores {os.cpu_count()}  threads {threads}"
    )
    base = run(6, "aggregated")  # warm-up and baseline
    base = run(6, "aggregated")
    rows = [base]
    for n in (100, 10_000):
        rows.append(run(n, "aggregated"))
    for n in (6, 20, 50):
        rows.append(run(n, "per_vehicle"))
    print(
        f"{'multipliers':>12} {'N':>6} {'time [s]':>9} {'ratio':>8} {'solves':>6} {'s/solve':>8} "
        f"{'alpha':>10} {'gamma':>9} {'budget':>9} {'eig [s]':>8}"
    )
    for r in rows:
        d = r["design"]
        ns = d.solver_stats.num_solves
        print(
            f"{r['mult']:>12} {r['n']:>6} {r['time']:9.3f} {r['time'] / base['time']:8.2f} {ns:>6} "
            f"{r['time'] / ns:8.4f} {d.alpha:10.6f} {d.gamma:9.5f} {d.budget:9.6f} {r['eig']:8.4f}"
        )
    big = rows[2]
    ok = big["time"] < 5.0
    print(f"target aggregated N=10^4 < 5 s: {'met' if ok else 'NOT met'} ({big['time']:.2f} s)")
    # conservatism: per-vehicle vs aggregated on the same gains (same N)
    print("\nconservatism (same gain, σ = 1e-4, decay only): alpha_aggregated <= alpha_per_vehicle")
    for r in rows:
        if r["mult"] != "per_vehicle":
            continue
        a_pv = certify(r["gd"], sigma=SIGMA, multipliers="per_vehicle").alpha
        a_ag = certify(r["gd"], sigma=SIGMA, multipliers="aggregated").alpha
        print(
            f"  N={r['n']:>3}: per-vehicle {a_pv:.8f}  aggregated {a_ag:.8f}  "
            f"relative gap {(a_pv - a_ag) / a_pv:+.2e}"
        )
    # independent re-check of the N = 10^4 certificate at all 10^4 eigenvalues (banded solver)
    t0 = time.perf_counter()
    cert = certify(big["gd"], sigma=SIGMA, attack=ATTACK, multipliers="aggregated")
    t_c = time.perf_counter() - t0
    t0 = time.perf_counter()
    chk = recheck(cert, big["gd"], ATTACK, eigenvalues="all")
    t_r = time.perf_counter() - t0
    print(
        f"\nN=10^4 re-check at all {chk['num_blocks']} eigenvalues: decay max eig {chk['decay_max_eig']:.2e}, "
        f"growth max eig {chk['growth_max_eig']:.2e} ({t_r:.2f} s; certify {t_c:.2f} s)"
    )


if __name__ == "__main__":
    import sys

    if "--auto" in sys.argv:
        auto_choice()
    elif "--per-vehicle" in sys.argv:
        per_vehicle_routes()
    else:
        main()
        auto_choice()
        per_vehicle_routes()
