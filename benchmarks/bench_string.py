"""Speed of the string-stability analysis and synthesis, against baselines in the same process.

Prints, for predecessor-following platoons of N = 10, 100, 1000 followers (Euler model,
T = 0.2 s):

* ``string_stability(design, certify="none")`` of the default ``design_gains`` (frequency
  sweep with refinement, ℓ1 norms, spectral radius), the same with the default
  ``certify="worst_link"`` (the KYP certificate of a predecessor string is the bounded-real
  lemma on follower 1: its size does not grow with N), and the same frequency response computed
  by the baseline — one dense batched solve ``C (zI − A)⁻¹ B`` on the whole string (what the
  analysis did before it used the block lower-triangular structure) — with the ratio;
* ``design_string_stable`` (PF, time headway 0.5 s, predecessor feed-forward, one-step delay):
  gain search, headway fixed, every certificate (decay, KYP link, |u| bound) re-checked.

The dense baseline is run where it fits in a few seconds (N ≤ 100); at N = 1000 its cost is
extrapolated from the N = 100 run (``O(N³)`` per frequency) and labelled so.

Synthesis at N = 1000 is run only with ``--synthesis-max-n 1000``: it did not finish within
500 s here. The gain search and the link certificate do not depend on N (a 3-follower search
string; the bounded-real lemma on follower 1); N enters through the whole-string certificates
of :mod:`platoon_design.safety._bounds`: the dense Stein equation of the decay certificate
(``lyapunov_decay``, O(n³) in the n = N·(states + delay) + leader states of the string), its
dense eigenvalue re-checks (``check_decay``), and the input bound's 2000 steps of
``(N × n)·(n × n)`` products (``input_bound``, O(N³) per step).

Run: ``.venv/bin/python benchmarks/bench_string.py`` (``--quick``: N = 10 and 100 only).
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from platoon_design import PlatoonModel, Topology, design_gains
from platoon_design.safety import _freq, design_string_stable, error_system, string_stability


def best_of(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def dense_response(system, theta):
    """The baseline: one batched dense solve of the whole string per frequency."""
    nx = system.A.shape[0]
    M = np.exp(1j * theta)[:, None, None] * np.eye(nx)[None] - system.A[None]
    X = np.linalg.solve(M, np.broadcast_to(system.B.astype(complex), (theta.size, nx, 1)))
    return (system.C @ X)[..., 0]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="N = 10 and 100 only")
    ap.add_argument(
        "--synthesis-max-n",
        type=int,
        default=100,
        help="largest N whose synthesis is run (default 100: at N = 1000 the search did not "
        "finish within 500 s on a loaded 2-core machine)",
    )
    args = ap.parse_args()
    print("platform:", platform.platform(), "| numpy", np.__version__, flush=True)
    model = PlatoonModel(0.2)
    sizes = (10, 100) if args.quick else (10, 100, 1000)
    theta = np.linspace(1e-3, np.pi, 64)
    rows = []
    per_freq_dense = None
    for n in sizes:
        top = Topology.predecessor_following(n)
        gd = design_gains(top, model)
        reps = 3 if n <= 100 else 1
        t_an = best_of(lambda gd=gd: string_stability(gd, certify="none"), reps)
        t_cert = best_of(lambda gd=gd: string_stability(gd), reps)
        s = error_system(top, model, gd.K)
        t_fast = best_of(lambda s=s: _freq.frequency_response(s, theta), reps)
        if n <= 100:
            t_dense = best_of(lambda s=s: dense_response(s, theta), reps)
            per_freq_dense = (t_dense, n)
            dense = f"{t_dense:.4f}"
        else:
            t0, n0 = per_freq_dense
            t_dense = t0 * (n / n0) ** 3
            dense = f"~{t_dense:.1f} (extrapolated)"
        if n <= args.synthesis_max_n:
            t0 = time.perf_counter()
            d = design_string_stable(top, model, headway=0.5, delay_steps=1)
            syn = f"{time.perf_counter() - t0:.2f}"
            K = np.array2string(np.asarray(d.K).ravel(), precision=3)
        else:
            syn, K = "not run (--synthesis-max-n)", "-"
        rows.append(
            (n, f"{t_an:.3f}", f"{t_cert:.3f}", f"{t_fast:.4f}", dense,
             f"{t_dense / t_fast:.0f}x", syn, K)
        )  # fmt: skip
        print(f"N={n} done", flush=True)
    header = ("N", "analysis (s)", "with KYP (s)", "response, 64 freq (s)",
              "dense baseline (s)", "speed-up", "synthesis (s)", "K (synthesis)")  # fmt: skip
    cells = [tuple(str(c) for c in r) for r in [header, *rows]]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    for k, r in enumerate(cells):
        print("  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)))
        if k == 0:
            print("  ".join("-" * w for w in widths))


if __name__ == "__main__":
    main()
