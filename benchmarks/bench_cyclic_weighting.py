"""Benchmark: the graph weighting ``Π`` of digraphs with a cycle (issue 20).

For every random digraph of ``tools/acceptance_matrix.py`` (``--digraphs`` of them, seeds
1000, 1001, ...) whose follower graph has a cycle, × the Euler, ZOH and lag models, with
the default gain design: ``log10 cond(Π)`` and the decay ``1 − λ_max(Jᵀ(Π⊗P)J, Π⊗P)``
that ``V = δᵀ(Π⊗P)δ`` certifies with the gain design's ``P`` (numpy, here), for the gain
design's Schur weighting (the baseline, same process) and for the SDP-chosen weighting of
:mod:`platoon_design.triggering._graph_weight`; ``α₀`` is the per-eigenvalue rate (an upper
bound of every ``Π``'s) and ``s`` the SDP's wall time.

Run: ``.venv/bin/python benchmarks/bench_cyclic_weighting.py [--digraphs 20]``
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time
import warnings

import numpy as np
import scipy.linalg as sla

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent / "tools"))


def _rate(J, Pi, P):
    W = np.kron(Pi, P)
    M = J.T @ W @ J
    return 1.0 - float(sla.eigh(0.5 * (M + M.T), 0.5 * (W + W.T), eigvals_only=True)[-1])


def main(argv=None) -> int:
    import acceptance_matrix as am

    from platoon_design.gains.graph_certificates import _graph_weight as schur_weight
    from platoon_design.triggering import _graph_weight as gw

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--digraphs", type=int, default=20)
    a = ap.parse_args(argv)
    rng = np.random.default_rng(20)
    rand = [(int(rng.integers(3, 13)), 1000 + k) for k in range(a.digraphs)]
    print(f"{'seed':>5} {'N':>3} {'model':<6} {'lg cond Schur':>13} {'lg cond SDP':>11} "
          f"{'rate Schur':>10} {'rate SDP':>9} {'alpha0':>8} {'s':>6}")  # fmt: skip
    for n, seed in rand:
        top = am.make_topology("random", n, seed)
        if top.topological_order is not None:
            continue
        for mname in am.MODELS:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                gd = am._gain_design(top, am.make_model(mname))
            H = np.asarray(top.H, float)
            A, B, K, P = (np.asarray(x, float) for x in (gd.model.A, gd.model.B, gd.K, gd.P))
            J = np.kron(np.eye(n), A) - np.kron(H, B @ K)
            S = schur_weight(top, gd.weighting)
            t0 = time.perf_counter()
            Pi = gw._solve_cycle_weight(gd)
            dt = time.perf_counter() - t0
            cs = np.log10(np.linalg.cond(S))
            rs = _rate(J, S, P)
            if Pi is None:
                print(f"{seed:>5} {n:>3} {mname:<6} {cs:>13.2f} {'none':>11} {rs:>10.4g}")
                continue
            print(
                f"{seed:>5} {n:>3} {mname:<6} {cs:>13.2f} {np.log10(np.linalg.cond(Pi)):>11.2f} "
                f"{rs:>10.4g} {_rate(J, Pi, P):>9.4g} {gd.weighting.block_decay_rate:>8.4g} "
                f"{dt:>6.2f}"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
