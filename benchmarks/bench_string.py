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

Synthesis runs at every N (``--synthesis-max-n`` lowers it). Past 60 error states a
shift-invariant predecessor string is certified by the structured route of
:mod:`platoon_design.safety.synthesis` (sweeps on the head, KYP on follower 1, the O(N) block
decay certificate, the structured input bound of ``safety/_chain_bounds.py``); before it,
N = 1000 did not finish within 500 s (dense ``P`` and ``A^K``). The synthesis time includes the
design's own re-check on construction (every certificate recomputed once more). The second
table times, at every N, the N-dependent certification steps at the N = 10 design's K: the
string's analysis (``certify="none"``), the input-link sweep and KYP link certificate, the
whole-string decay certificate by both routes — the dense Stein equation (``lyapunov_decay``,
O(n³), run for N ≤ 100) and the structured one (``block_decay``, banded re-check, O(N)) —
and the structured input bound (``chain_input_bound``) with the steps it summed and the
certified ``max_i |u_i|`` for ``‖X(0)‖ ≤ 1``, ``|w| ≤ 1``.

Run: ``.venv/bin/python benchmarks/bench_string.py`` (``--quick``: N = 10 and 100 only).
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from platoon_design import PlatoonModel, Topology, design_gains
from platoon_design.safety import _freq, design_string_stable, error_system, string_stability
from platoon_design.safety._bounds import block_decay, check_block_decay, lyapunov_decay
from platoon_design.safety._chain_bounds import chain_input_bound
from platoon_design.safety._kyp import solve_kyp
from platoon_design.safety.analysis import analyse_system
from platoon_design.safety.synthesis import _input_link, input_link_peaks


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
        default=1000,
        help="largest N whose synthesis is run (default 1000, every N)",
    )
    args = ap.parse_args()
    print("platform:", platform.platform(), "| numpy", np.__version__, flush=True)
    print("load average at start:", " ".join(f"{x:.2f}" for x in os.getloadavg()), flush=True)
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
            umax = f"{d.max_input:.4g} ({'dense' if d.lyapunov is not None else 'structured'})"
        else:
            syn, K, umax = "not run (--synthesis-max-n)", "-", "-"
        rows.append(
            (n, f"{t_an:.3f}", f"{t_cert:.3f}", f"{t_fast:.4f}", dense,
             f"{t_dense / t_fast:.0f}x", syn, K, umax)
        )  # fmt: skip
        print(f"N={n} done", flush=True)
    print_table(rows, ("N", "analysis (s)", "with KYP (s)", "response, 64 freq (s)",
              "dense baseline (s)", "speed-up", "synthesis (s)", "K (synthesis)",
              "certified max |u| (route)"))  # fmt: skip
    print("load average after synthesis:", " ".join(f"{x:.2f}" for x in os.getloadavg()))
    synthesis_parts(model, sizes)


def synthesis_parts(model, sizes) -> None:
    """The N-dependent certification steps of design_string_stable at its K, every N."""
    d10 = design_string_stable(Topology.predecessor_following(10), model, headway=0.5,
                               delay_steps=1)  # fmt: skip
    opts = dict(headway=0.5, feedforward="predecessor", delay_steps=1)
    rows = []
    for n in sizes:
        s = error_system(Topology.predecessor_following(n), model, d10.K, **opts)
        t0 = time.perf_counter()
        analyse_system(s, **opts, certify="none", lower_triangular=True)
        t_an = time.perf_counter() - t0
        t0 = time.perf_counter()
        peaks, _ = input_link_peaks(s)
        j = int(np.flatnonzero(peaks >= peaks.max() * (1 - 1e-6))[0] + 1)
        sub, F1, F2 = _input_link(s, j, True)
        gamma = solve_kyp(sub.A, sub.B, F1, F2, what="link").gamma
        t_link = time.perf_counter() - t0
        t0 = time.perf_counter()
        rate_b, weight, vehicle, shared = block_decay(s)
        check_block_decay(s, rate_b, weight, vehicle, shared)
        t_block = time.perf_counter() - t0
        if n <= 100:
            t0 = time.perf_counter()
            rate_d, _ = lyapunov_decay(s.A)
            t_dense = time.perf_counter() - t0
            dense = (f"{t_dense:.3f}", f"{rate_d:.6f}", f"{t_dense / t_block:.2g}x")
        else:
            dense = ("not run (O(n^3))", "-", "-")
        t0 = time.perf_counter()
        bound, _, _, steps = chain_input_bound(
            s, rate_b, weight, vehicle, shared, initial_radius=1.0, leader_accel=1.0
        )
        t_bound = time.perf_counter() - t0
        rows.append(
            (n, s.n_states, f"{t_an:.2f}", f"{t_link:.2f}", f"{gamma:.6f}", *dense,
             f"{t_block:.3f}", f"{rate_b:.6f}", f"{weight:.3g}", f"{t_bound:.2f}", steps,
             f"{bound.max():.4g}")
        )  # fmt: skip
        print(f"synthesis parts N={n} done", flush=True)
    print(f"synthesis parts at K = {np.round(d10.K.ravel(), 4).tolist()} (headway 0.5, delay 1):")
    print_table(rows, ("N", "states", "analysis (s)", "link sweep+KYP (s)", "gamma",
                       "dense decay (s)", "dense rate", "speed-up", "block decay (s)",
                       "block rate", "weight", "input bound (s)", "steps K",
                       "max |u| bound"))  # fmt: skip


def print_table(rows, header) -> None:
    cells = [tuple(str(c) for c in r) for r in [header, *rows]]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    for k, r in enumerate(cells):
        print("  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)))
        if k == 0:
            print("  ".join("-" * w for w in widths))


if __name__ == "__main__":
    main()
