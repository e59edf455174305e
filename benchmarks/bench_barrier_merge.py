"""Benchmark (issue 20, B2): the one barrier solver against the two it replaced, in one process.

Before commit ``de9ef80`` the dense cyclic margin problems had two numpy barrier methods:
``triggering.sprocedure._barrier_max`` (``design_triggering``'s route) and
``codesign._barrier.maximise_margin`` (the directed ``co_design``'s). Both are read from git
at ``--rev`` (default ``9fb8c65``, the commit before the merge) and swapped in for
:func:`platoon_design._barrier.maximise_margin` (and its :class:`DenseBlock`), alternately
with the current solver, on

1. the margin solves of ``benchmarks/bench_cyclic_barrier.py`` (``_Family._barrier_solve``,
   cold start, decay and joint decay/growth): median seconds of each and ``t``;
2. ``design_triggering(objective="max_sigma", multipliers="per_vehicle")`` on two cyclic
   digraphs (the searches' decide-mode and full solves): ``σ``, ``α``, solves, seconds;
3. the co-design cells of ``benchmarks/bench_directed_codesign.py``
   (``certify_max_sigma``, full attack): ``σ``, ``α``, ``γ``, median seconds.

The ratio new/old is printed per row; the machine load before and after (2 shared cores).

Run: ``.venv/bin/python benchmarks/bench_barrier_merge.py [--repeat 3] [--quick]``
"""

from __future__ import annotations

import argparse
import math
import os
import pathlib
import statistics
import subprocess
import sys
import time
import types
import warnings

import numpy as np
import scipy.linalg as sla

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))
sys.path.insert(0, str(ROOT / "benchmarks"))


def _old_solvers(rev: str):
    """The two former barrier methods, from git at ``rev``."""
    from platoon_design.errors import SolverError

    def show(path):
        return subprocess.run(
            ["git", "-C", str(ROOT), "show", f"{rev}:{path}"],
            check=True,
            capture_output=True,
            text=True,
        ).stdout

    src = show("platoon_design/triggering/sprocedure.py")
    a = src.index("#: Relative accuracy of the margin")
    b = src.index("# " + "-" * 76 + " the family")
    ns = {"np": np, "sla": sla, "math": math, "SolverError": SolverError}
    exec(src[a:b], ns)  # _barrier_max and its constants
    bmax = ns["_barrier_max"]

    def family_old(blocks, g0, G, y0, *, t_ok=None, undecided=0.0, **_):
        c = np.zeros(y0.size)
        c[-1] = 1.0
        y, up = bmax([b.F for b in blocks], G, g0, c, y0, undecided=undecided, stop_above=t_ok)
        return {"x": y, "t": float(y[-1]), "bound": up, "status": "", "steps": 0}

    csrc = show("platoon_design/codesign/_barrier.py").replace(
        "from ..errors import SolverError", "from platoon_design.errors import SolverError"
    )
    cmod = types.ModuleType("old_codesign_barrier")
    exec(csrc, cmod.__dict__)
    return family_old, cmod


def main(argv=None) -> int:
    import acceptance_matrix as am
    from bench_directed_codesign import ATTACK, LAG, _seed_digraph

    from platoon_design import GainAttack, Topology, design_gains
    from platoon_design._blas import one_thread
    from platoon_design.codesign import _directed_search as ds
    from platoon_design.triggering import design_triggering
    from platoon_design.triggering import sprocedure as sp

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rev", default="9fb8c65")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="one cell per part")
    a = ap.parse_args(argv)
    family_old, cmod = _old_solvers(a.rev)
    new = (sp.maximise_margin, ds.maximise_margin, ds.DenseBlock)

    def use(which):
        if which == "old":
            sp.maximise_margin = family_old
            ds.maximise_margin, ds.DenseBlock = cmod.maximise_margin, cmod.DenseBlock
        else:
            sp.maximise_margin, ds.maximise_margin, ds.DenseBlock = new

    def order(r):  # alternate which runs first
        return ("old", "new") if r % 2 == 0 else ("new", "old")

    warnings.simplefilter("ignore")
    print(f"load average {os.getloadavg()}; old = git {a.rev}, new = working tree")
    print("1. one margin solve (_Family._barrier_solve, cold start), median seconds")
    cells = ["1014:9:lag"] if a.quick else ["1014:9:lag", "1000:11:lag", "1019:7:zoh"]
    for cell in cells:
        seed, n, model = cell.split(":")
        gd = am._gain_design(am.make_topology("random", int(n), int(seed)), am.make_model(model))
        fam = sp._Family(
            gd, GainAttack(attacked_kv=3.25), "per_vehicle", "static", None, None, None, "CLARABEL"
        )
        par = fam.sigma_params(1e-5)
        for joint in (False, True):
            T, S = {"old": [], "new": []}, {}
            for r in range(a.repeat):
                for w in order(r):
                    use(w)
                    fam._barrier_last = {}
                    t0 = time.perf_counter()
                    with one_thread():
                        S[w] = fam._barrier_solve(joint, par, 0.001, 0.5 if joint else None)
                    T[w].append(time.perf_counter() - t0)
            mo, mn = statistics.median(T["old"]), statistics.median(T["new"])
            print(
                f"   {cell:12} joint={joint!s:5} old {mo:7.3f} s  new {mn:7.3f} s  "
                f"new/old {mn / mo:5.2f}  t old {S['old']['t']:.6e} new {S['new']['t']:.6e}"
            )
    print("2. design_triggering max_sigma (per-vehicle) on cyclic digraphs")
    for cell in ["1002:5:euler"] if a.quick else ["1002:5:euler", "1014:9:lag"]:
        seed, n, model = cell.split(":")
        gd = am._gain_design(am.make_topology("random", int(n), int(seed)), am.make_model(model))
        R = {}
        for w in ("old", "new"):
            use(w)
            t0 = time.perf_counter()
            td = design_triggering(
                gd, attack=None, objective="max_sigma", multipliers="per_vehicle"
            )
            R[w] = (td.sigma, td.alpha, td.solver_stats.num_solves, time.perf_counter() - t0)
        (so, ao, no, to), (sn, an, nn, tn) = R["old"], R["new"]
        print(
            f"   {cell:12} old sigma {so:.6e} alpha {ao:.6e} {no} solves {to:6.2f} s | "
            f"new sigma {sn:.6e} alpha {an:.6e} {nn} solves {tn:6.2f} s  new/old {tn / to:5.2f}"
        )
    print("3. co-design certificate (certify_max_sigma, full attack), median seconds")
    grid = [("TPLF5", Topology.two_predecessor_leader_following(5))]
    if not a.quick:
        grid += [
            ("seed1002", _seed_digraph(5, 1002)),
            ("TPLF10", Topology.two_predecessor_leader_following(10)),
        ]
    for name, top in grid:
        gd = design_gains(top, LAG)
        R, T = {}, {"old": [], "new": []}
        for r in range(a.repeat):
            for w in order(r):
                use(w)
                t0 = time.perf_counter()
                td = ds.certify_max_sigma(gd, ATTACK, "CLARABEL")
                T[w].append(time.perf_counter() - t0)
                R[w] = (td.sigma, td.alpha, td.gamma)
        mo, mn = statistics.median(T["old"]), statistics.median(T["new"])
        print(
            f"   {name:9} old {R['old'][0]:.6e} {R['old'][1]:.6e} {R['old'][2]:.6e} {mo:6.2f} s"
            f" | new {R['new'][0]:.6e} {R['new'][1]:.6e} {R['new'][2]:.6e} {mn:6.2f} s  "
            f"new/old {mn / mo:5.2f}"
        )
    use("new")
    print(f"load average {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
