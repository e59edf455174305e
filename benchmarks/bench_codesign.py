"""Benchmark: ``co_design`` at N = 6 and N = 100, and ``attack_tolerance`` on the paper's example.

* **N = 6**: ``co_design(BandwidthLimits(3), n=6, attack=GainAttack(), budget=D(12, 88))``
  (the reference attack's dwell class, ranked by simulated broadcasts: issue 13's acceptance
  case, defaults ``grid=14, candidates=3``). Target < 10 s (issue 22).
* **N = 100**: range 3, decay only, ``objective="max_sigma", candidates=1``. Target < 30 s.
* **attack_tolerance** on the paper's example (BD, N = 6, ξ² = 0.98, the reference attack's
  dwell class, σ = 0). Target < 1 s.

Each co-design is run under cProfile and its time is split into groups (cumulative seconds of
the entry points, so the groups do not overlap): the frequency-domain H∞ search
(``triggering/modal/frequency.py``: ``_hinf_of``, the compiled ``_hinf2_jit`` and the former
``_hinf_golden``), cvxpy's
compile (``Problem.get_problem_data``), Clarabel's solve, cvxpy's unpacking, the simulations
(``simulate``), and the rest. The former frequency-domain route (24 golden-section steps per
H∞ norm, 34 bisection steps per decay limit, one gain at a time in the screening) is kept in
``frequency.py``, and the modal LMI's cvxpy route behind ``_direct.ENABLED``; both are run
here in the same process on N = 6 (``--no-old`` skips it) and the ratio is printed (the
designs agree up to the solvers' last digits). Also switched back there: the compiled
``s_max(G_λ)`` kernel (``_hinf_jit.ENABLED``) and the batched ranking simulations
(``rank._run_batched``). Timings depend on the load (printed).

``--holds``: the N = 6 design's broadcasts under the predictor hold and the paper's literal
zero-order hold of broadcast states, and the co-design optimised for each hold.

``--episode``: also N = 6 with ``co_design``'s default ``certificate`` (the cases above pass
``certificate="one_step"`` when ``co_design`` has that option).

Run: ``.venv/bin/python benchmarks/bench_codesign.py [--no-old] [--holds] [--skip-100]
[--episode]``
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import inspect
import math
import os
import platform
import pstats
import time
import warnings

import numpy as np

from platoon_design import BandwidthLimits, GainAttack, Topology, design_gains
from platoon_design.attacks import AttackSequence, DwellTime
from platoon_design.codesign import co_design
from platoon_design.codesign import rank as _rank
from platoon_design.codesign import search as _search
from platoon_design.tolerance import attack_tolerance
from platoon_design.triggering.modal import _direct, _hinf_jit
from platoon_design.triggering.modal import certify as _certify
from platoon_design.triggering.modal import frequency as F
from platoon_design.triggering.modal import search as _msearch
from platoon_design.triggering.modal._inputs import _gain, _lams

#: Profile groups: name → predicate on pstats' (file, line, function) keys.
GROUPS = {
    "H-inf search": lambda f, n: (
        f.endswith("modal/frequency.py") and n in ("_hinf_of", "_hinf_golden", "_hinf2_jit")
    ),
    "cvxpy compile": lambda f, n: (
        f.endswith("cvxpy/problems/problem.py") and n == "get_problem_data"
    ),
    "Clarabel solve": lambda f, n: "DefaultSolver" in n and "solve" in n,
    "cvxpy unpack": lambda f, n: f.endswith("cvxpy/problems/problem.py") and n == "unpack_results",
    "simulation": lambda f, n: (
        (f.endswith("simulation/engine.py") and n == "simulate")
        or (f.endswith("simulation/batch.py") and n == "simulate_batch")
    ),
}


def shares(prof: cProfile.Profile, total: float) -> dict:
    """Seconds per group (cumulative time of the matching entry points) and the rest."""
    st = pstats.Stats(prof).stats
    out = {}
    for g, pred in GROUPS.items():
        out[g] = sum(v[3] for (f, _l, n), v in st.items() if pred(f, n))
    out["rest"] = max(0.0, total - sum(out.values()))
    return out


@contextlib.contextmanager
def former_route():
    """The former route: golden-section H∞ in numpy, bisection decay limits, one gain at a
    time in the screening, every modal LMI compiled by cvxpy, the ranking simulated one
    scenario at a time (the nested grid is the same)."""

    def decay(K, lambdas, *, sigma, model=None):
        return F._decay_limit_bisect(model, _gain(K), _lams(lambdas), sigma)

    def stars(model, Ks, lam, alpha=0.0):
        return np.stack(
            [F.mode_sigma_limit(k.reshape(1, 2), lam, model=model, alpha=alpha) for k in Ks]
        )

    saved = (F._hinf, _msearch.mode_decay_limit, _certify.mode_decay_limit, _search._sigma_limits)
    F._hinf, _msearch.mode_decay_limit, _certify.mode_decay_limit = F._hinf_golden, decay, decay
    _search._sigma_limits = stars
    _direct.ENABLED = False  # every modal LMI through cvxpy (compiled per gain)
    _hinf_jit.ENABLED = False  # s_max(G) in numpy
    batched, _rank._run_batched = _rank._run_batched, lambda *a: None  # one simulate per run
    try:
        yield
    finally:
        F._hinf, _msearch.mode_decay_limit, _certify.mode_decay_limit, _search._sigma_limits = saved
        _direct.ENABLED = True
        _hinf_jit.ENABLED = True
        _rank._run_batched = batched


#: ``co_design``'s ``certificate`` option, when it has one: the benchmark's cases are the
#: one-step certificate's (the route this benchmark has timed since issue 13); ``--episode``
#: also times the default (``"auto"``: the episode certificate for a dwell class).
_ONE_STEP = (
    {"certificate": "one_step"} if "certificate" in inspect.signature(co_design).parameters else {}
)


def run(label: str, **kw):
    F._cache.clear()
    prof = cProfile.Profile()
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prof.enable()
        d = co_design(BandwidthLimits(3), attack=GainAttack(), **kw)
        prof.disable()
    t = time.perf_counter() - t0
    sh = shares(prof, t)
    parts = "  ".join(f"{g} {s:.2f} s ({100 * s / t:.0f} %)" for g, s in sh.items())
    print(f"{label}: {t:.2f} s  [{parts}]")
    b = d.broadcasts
    print(
        f"    K = {np.round(d.K.ravel(), 4).tolist()}, sigma = {d.sigma:.4g}, budget = "
        f"{d.budget if d.budget is None else round(d.budget, 4)}, broadcasts/vehicle "
        f"no attack {b.get('no_attack', math.nan):.1f}, attacked {b.get('attack', math.nan):.1f}"
    )
    return t, d


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-old", action="store_true", help="skip the former route at N = 6")
    ap.add_argument("--holds", action="store_true", help="predictor vs zero-order hold at N = 6")
    ap.add_argument("--skip-100", action="store_true", help="skip N = 100")
    ap.add_argument(
        "--episode", action="store_true", help="also N = 6 with co_design's default certificate"
    )
    args = ap.parse_args()
    threads = {k: os.environ.get(k, "unset") for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")}
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    print(
        f"# bench_codesign  python {platform.python_version()}  numpy {np.__version__}  "
        f"cores {os.cpu_count()}  load {load:.1f}  threads {threads}"
    )
    ref = DwellTime.from_sequence(AttackSequence.reference())
    kw6 = {"n": 6, "budget": ref, "objective": "min_broadcasts", **_ONE_STEP}
    co_design(Topology.bidirectional(3), attack=None, objective="max_sigma", grid=2)  # warm-up
    t6, d6 = run("N = 6, D(12, 88), min_broadcasts", **kw6)
    if not args.no_old:
        with former_route():
            t6_old, d6_old = run("N = 6, former frequency route", **kw6)
        same = np.array_equal(d6.K, d6_old.K) and d6.sigma == d6_old.sigma
        print(f"    former / new: {t6_old / t6:.2f}x; same design: {same}")
    print(f"target N = 6 < 10 s: {'met' if t6 < 10 else 'NOT met'} ({t6:.1f} s at load {load:.1f})")
    if args.episode and _ONE_STEP:
        kw6e = {k: v for k, v in kw6.items() if k != "certificate"}
        te, _ = run("N = 6, D(12, 88), min_broadcasts, default certificate", **kw6e)
        print(f"    default certificate / one-step: {te / t6:.2f}x")
    if not args.skip_100:
        kw100 = {"n": 100, "budget": None, "objective": "max_sigma", "candidates": 1, **_ONE_STEP}
        t100, _ = run("N = 100, decay only, max_sigma", **kw100)
        print(f"target N = 100 < 30 s: {'met' if t100 < 30 else 'NOT met'} ({t100:.1f} s)")
    gd = design_gains(Topology.bidirectional(6), xi=math.sqrt(0.98))
    seq = AttackSequence.reference()
    attack_tolerance(gd, attack=seq)  # warm-up (imports)
    prof = cProfile.Profile()
    t0 = time.perf_counter()
    prof.enable()
    r = attack_tolerance(gd, attack=seq)
    prof.disable()
    tt = time.perf_counter() - t0
    sh = shares(prof, tt)
    print(
        f"attack_tolerance (paper's example, D(12, 88), sigma = 0): {tt:.2f} s  ["
        + "  ".join(f"{g} {s:.2f} s" for g, s in sh.items())
        + f"]; certified {r.certified_budget:.4g}, falsified {r.falsified_budget:.4g}"
    )
    print(f"target attack_tolerance < 1 s: {'met' if tt < 1 else 'NOT met'} ({tt:.2f} s)")
    if args.holds:
        from platoon_design.simulation import StaticTrigger, simulate

        for hold in ("predictor", "zoh"):
            run_ = simulate(
                d6.topology, d6.K, trigger=StaticTrigger(d6.sigma), attack=seq, hold=hold
            )
            print(f"N = 6 design under hold={hold!r}: {run_.average_count:.1f} broadcasts/vehicle")
        _, dz = run("N = 6, co-design for hold='zoh'", hold="zoh", **kw6)
        print(f"    zoh-optimised design: attacked broadcasts {dz.broadcasts['attack']:.1f}")


if __name__ == "__main__":
    main()
