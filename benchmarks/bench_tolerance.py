"""Time of each bound of the tolerable attack budget, with a baseline measured in the same process.

On the paper's example (BD, N = 6, T = 0.2, K from ξ² = 0.98, attacked k_v = 3.25) prints the
absolute wall time (best of ``--repeats``) and the figure each bound produces, for

* one-step quadratic budget (mode-wise P, grid + Nelder–Mead)            — the paper's kind of bound;
* dwell-time episode certificate, σ = 0 (bisection on the gap, SOC form) — lower end, D(12, ·);
* dwell-time worst-case search, σ = 0 (beam search + bisection)          — upper end;
* average-class certificate, σ = 0 (budget-dependent Lyapunov functions, bisection on τ₀);
* average-class worst-case search (single episodes + bursts);
* average-class word search, 3–5 episodes (beam + local moves, every word admissible for
  its infinite repetition);
* dwell-time certificate with σ = 10⁻⁶ (lifted S-procedure edges; one run, ``--quick`` skips);
* full 2N form of the dwell certificate (subset-capable, 12×12 node matrices);
* replay of a counterexample in ``simulate``;

and each time as a ratio of the baseline: one ``simulate`` run of the reference schedule
(500 steps, periodic broadcasting), measured alternately with the bounds.

Issue 22.3 (``attack_tolerance`` on the paper's example under 1 s): the first rows time the
whole call (dwell class of the reference attack, σ = 0, one-step bound included) on the
current route — episode SDPs handed to Clarabel directly, the two-state one-step bound in
closed form — and on the former one (every SDP compiled by cvxpy, the one-step bound by
Cholesky + SVD), alternately in this process, with their ratio; the two brackets must be the
same (checked here, and in ``tests/tolerance/test_clarabel_route.py``).

Run: ``.venv/bin/python benchmarks/bench_tolerance.py`` (``--quick``: skip the σ > 0 and full runs).
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from platoon_design import AttackBudget, AttackSequence, Topology, design_gains
from platoon_design.simulation import PeriodicTrigger, simulate
from platoon_design.tolerance import DwellTime, _clarabel, attack_tolerance, one_step_budget
from platoon_design.tolerance import one_step as _one_step
from platoon_design.tolerance._context import Stats as _Stats
from platoon_design.tolerance._loops import full_loops, modal_loops
from platoon_design.tolerance.average import _certify_average
from platoon_design.tolerance.dwell import _certify_dwell
from platoon_design.tolerance.options import WordSearchOptions
from platoon_design.tolerance.search import largest_falsified_gap, search_average
from platoon_design.tolerance.words import search_words


def best_of(fn, repeats: int) -> tuple[float, object]:
    best, out = np.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def dwell_12(loops):
    """The dwell certificate of the class D(12, ·) at σ = 0 (the benchmarks' fixed options)."""
    return _certify_dwell(
        loops,
        12,
        88,
        lift=1,
        sigma=0.0,
        solver="CLARABEL",
        max_gap=4096,
        segment=8,
        stats=_Stats(),
    )


def former_route(fn):
    """``fn`` run on the former route: cvxpy compiles every SDP, one-step bound by SVD."""

    def run():
        _clarabel.ENABLED, _one_step.CLOSED_FORM = False, False
        try:
            return fn()
        finally:
            _clarabel.ENABLED, _one_step.CLOSED_FORM = True, True

    return run


def route_rows(gd, ref, repeats: int) -> None:
    """Issue 22.3: the whole ``attack_tolerance`` call, current route against the former."""
    call = lambda: attack_tolerance(gd, attack=ref)  # noqa: E731
    new = old = np.inf
    res_new = res_old = None
    for _ in range(max(2, repeats)):  # alternately, so that the load hits both alike
        t0 = time.perf_counter()
        res_new = call()
        new = min(new, time.perf_counter() - t0)
        t0 = time.perf_counter()
        res_old = former_route(call)()
        old = min(old, time.perf_counter() - t0)
    same = (res_new.certified_class, res_new.falsified_class) == (
        res_old.certified_class,
        res_old.falsified_class,
    )
    print("attack_tolerance(BD6, reference attack's class D(12, 88), sigma = 0), best of "
          f"{max(2, repeats)}:")  # fmt: skip
    print(f"  current route (Clarabel direct, closed-form one-step): {new:7.3f} s  "
          f"(target < 1 s: {'met' if new < 1.0 else 'NOT met'})")  # fmt: skip
    print(f"  former route (cvxpy compile, SVD one-step):           {old:7.3f} s")
    print(f"  speed-up {old / new:.1f}x; brackets identical: {same} "
          f"({res_new.certified_class['min_gap']}, {res_new.falsified_class['min_gap']}); "
          f"solves {res_new.solver_stats.num_solves}, solver time "
          f"{res_new.solver_stats.solve_time:.3f} s, one-step {res_new.timings['one_step']:.3f} s")  # fmt: skip
    if not same:
        raise SystemExit("the two routes disagree on the bracket")


def _core_rows(bench, gd, loops, budget, ref) -> None:
    """The bounds of the bracket one by one on the paper's platoon (σ = 0)."""
    bench(
        "one-step quadratic budget",
        lambda: one_step_budget(gd),
        lambda o: f"r < {o[0]:.5f} (limit {o[1]:.5f})",
    )
    bench(
        "dwell certificate, sigma = 0",
        lambda: dwell_12(loops),
        lambda o: f"D(12, {o[0]}): budget {12 / (12 + o[0]):.4f}",
    )
    bench(
        "dwell worst-case search, sigma = 0",
        lambda: largest_falsified_gap(loops, 12, 40, episodes=3, beam=64, extra_gap=2),
        lambda o: f"D(12, {o[0]}) diverges: budget {12 / (12 + o[0]):.4f}, rho {o[1].rho:.4f}",
    )
    bench(
        "average certificate, sigma = 0",
        lambda: _certify_average(
            loops,
            budget,
            0.2,
            0.12,
            0.31,
            sigma=0.0,
            solver="CLARABEL",
            max_levels=400,
            tol=0.005,
            stats=_Stats(),
        ),
        lambda o: f"tau0 <= {o[0]:.4f} certified",
    )
    bench(
        "average worst-case search",
        lambda: search_average(loops, budget, 0.2, max_attack=400, max_gap=1000, episodes=3),
        lambda o: f"tau0 >= {o[0]:.4f} falsified, word {list(o[1].episodes)}",
    )
    grid_tau = search_average(loops, budget, 0.2, max_attack=400, max_gap=1000, episodes=3)[0]
    bench(
        "average word search, 3-5 episodes (beam + local moves)",
        lambda: search_words(
            loops, budget, 0.2, WordSearchOptions(), max_attack=400, below=grid_tau
        ),
        lambda o: f"tau0 >= {o[0]:.4f} falsified, word {list(o[1].episodes)}, rho {o[1].rho:.4f}",
    )
    bench(
        "attack_tolerance, dwell (all bounds)",
        lambda: attack_tolerance(gd, attack=ref),
        lambda o: f"[{o.certified_budget:.4f}, {o.falsified_budget:.4f}) ratio {o.ratio:.3f}",
        repeats=1,
    )
    res = attack_tolerance(gd, attack=ref, one_step=False)
    ce = res.counterexamples[0]
    bench(
        "counterexample replay in simulate",
        ce.replay,
        lambda o: (
            f"{ce.periods} periods, growth {o.growth:.3g}, deviation {o.max_rel_deviation:.1e}"
        ),
    )


def _slow_rows(bench, gd, topo, Kg) -> None:
    """σ > 0 and the full 2N form (skipped with --quick)."""
    bench(
        "dwell certificate, sigma = 1e-6 (modal, lifted)",
        lambda: attack_tolerance(gd, 1e-6, attack=DwellTime(12, 88), one_step=False),
        lambda o: f"[{o.certified_budget:.4f}, {o.falsified_budget:.4f})",
        repeats=1,
    )
    bench(
        "dwell certificate, sigma = 0, full 2N form",
        lambda: dwell_12(full_loops(topo, gd.model, gd.K, Kg, np.ones(6, dtype=bool))),
        lambda o: f"D(12, {o[0]})",
        repeats=1,
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()

    print(f"python {platform.python_version()}, numpy {np.__version__}, {os.cpu_count()} cores")
    print(
        "threads: OPENBLAS_NUM_THREADS="
        f"{os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}, OMP_NUM_THREADS="
        f"{os.environ.get('OMP_NUM_THREADS', 'unset')}"
    )
    topo = Topology.bidirectional(6)
    gd = design_gains(topo, xi=0.98**0.5)
    Kg = gd.K.copy()
    Kg[0, 1] = 3.25
    loops = modal_loops(topo, gd.model, gd.K, Kg)
    ref = AttackSequence.reference()
    budget = AttackBudget.paper_example1()

    def baseline():
        return simulate(topo, gd, trigger=PeriodicTrigger(), attack=ref, steps=500)

    with open("/proc/loadavg") as f:
        print(f"load average: {f.read().split()[0]} (1 min)")
    route_rows(gd, ref, args.repeats)
    rows = []

    def bench(name, fn, show, repeats=args.repeats):
        t, out = best_of(fn, repeats)
        tb, _ = best_of(baseline, max(3, repeats))
        rows.append((name, t, t / tb, show(out)))

    _core_rows(bench, gd, loops, budget, ref)
    if not args.quick:
        _slow_rows(bench, gd, topo, Kg)

    tb, _ = best_of(baseline, 5)
    print(f"\nbaseline: simulate(reference, 500 steps, periodic) = {tb * 1e3:.2f} ms\n")
    w = max(len(r[0]) for r in rows)
    print(f"{'bound':<{w}}  {'time (s)':>9}  {'x baseline':>11}  result")
    for name, t, ratio, show in rows:
        print(f"{name:<{w}}  {t:9.3f}  {ratio:11.0f}  {show}")


if __name__ == "__main__":
    main()
