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

Then the weighted PLF lines (issue 21, :func:`plf_lines`): the largest certified leader weight
at N = 10, 20, 40 with its gain, spacing peak, input-link KYP gamma, decay, max |u| bound and
search time, the smallest headway at N = 10, and the braking test of the N = 40 design
(``--plf-max-n`` lowers N, 0 skips them; ``--plf-only`` runs them alone).

Run: ``.venv/bin/python benchmarks/bench_string.py`` (``--quick``: N = 10 and 100 only).
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from platoon_design import PlatoonModel, Topology, design_gains
from platoon_design.safety import (
    _freq,
    braking_test,
    design_string_stable,
    error_system,
    string_stability,
)
from platoon_design.safety._bounds import block_decay, check_block_decay, lyapunov_decay
from platoon_design.safety._chain_bounds import chain_input_bound
from platoon_design.safety._kyp import solve_kyp
from platoon_design.safety._string_design import _input_link
from platoon_design.safety.analysis import analyse_system
from platoon_design.safety.synthesis import input_link_peaks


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
    ap.add_argument(
        "--plf-max-n",
        type=int,
        default=40,
        help="largest N of the weighted-PLF weight search (10, 20 or 40; 0 skips the PLF "
        "lines; N = 40 takes minutes)",
    )
    ap.add_argument("--plf-only", action="store_true", help="only the weighted-PLF lines")
    args = ap.parse_args()
    if args.plf_only:
        print("load average at start:", " ".join(f"{x:.2f}" for x in os.getloadavg()))
        plf_lines(args.plf_max_n)
        return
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
    if args.plf_max_n:
        plf_lines(args.plf_max_n)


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


def plf_lines(max_n: int) -> None:
    """The weighted PLF (issue 21): lag 0.5 s, T = 0.1 s, h = 0.6 s, one-step delay.

    The N = 10 design at leader weight 0.01 from the default seeds (``search_n = 10``); the
    largest certified weight at N = 10, 20, 40 (``leader_weight="search"``, seeded by that
    gain, Nelder–Mead 40 evaluations per probe, bracket factor 1.5), each design's spacing
    peak (swept), input-link KYP gamma, decay and certified max |u|; the smallest headway at
    N = 10, weight 0.01 (``headway=None``); the braking test (1 m/s² for 2 s, ``simulate``)
    of the N = 40 design. The low-frequency (DC) link ratios from the ``(I − A)⁻¹`` moments.
    """
    lag = PlatoonModel.actuator_lag(0.1, tau=0.5)
    opts = dict(headway=0.6, delay_steps=1)
    print("load average before PLF:", " ".join(f"{x:.2f}" for x in os.getloadavg()), flush=True)
    t0 = time.perf_counter()
    d10 = design_string_stable(Topology.predecessor_leader_following(10), lag, **opts,
                               search_n=10, leader_weight=0.01)  # fmt: skip
    print(f"PLF N=10, leader weight 0.01, default seeds: {d10!r}, spacing peak "
          f"{d10.spacing_link_peak:.6f}, {time.perf_counter() - t0:.1f} s", flush=True)  # fmt: skip
    rows, designs = [], {}
    for n in (10, 20, 40):
        if n > max_n:
            continue
        t0 = time.perf_counter()
        d = design_string_stable(Topology.predecessor_leader_following(n), lag, **opts,
                                 search_n=n, K0=d10.K, maxfev=40, leader_weight="search",
                                 weight_factor=1.5)  # fmt: skip
        el = time.perf_counter() - t0
        designs[n] = d
        s = error_system(d.topology, lag, d.K, headway=0.6, feedforward="predecessor",
                         delay_steps=1)  # fmt: skip
        M = np.linalg.inv(np.eye(s.n_states) - s.A)
        m1 = s.C @ M @ M @ s.B[:, 0]
        dc = m1[1:] / m1[:-1]
        rows.append(
            (n, f"{d.leader_weight:.3g}", len(d.weight_probes),
             np.array2string(d.K.ravel(), precision=4), f"{d.spacing_link_peak:.6f}",
             f"{dc.max():.6f}", f"{d.link_certificate.gamma:.6f}", f"{d.decay:.6f}",
             f"{d.max_input:.4g}", f"{el:.1f}")
        )  # fmt: skip
        print(f"PLF weight search N={n} done ({el:.1f} s)", flush=True)
    print_table(rows, ("N", "largest certified weight", "probes", "K", "spacing peak",
                       "max DC ratio", "input KYP gamma", "decay", "max |u| bound",
                       "search (s)"))  # fmt: skip
    t0 = time.perf_counter()
    dh = design_string_stable(Topology.predecessor_leader_following(10), lag, delay_steps=1,
                              search_n=10, leader_weight=0.01, K0=d10.K, maxfev=40,
                              max_headway=0.6, headway_resolution=0.02)  # fmt: skip
    failed = [h for h, ok in dh.headway_probes if not ok and h < dh.headway]
    print(f"PLF N=10, weight 0.01: smallest string-stable headway found {dh.headway:.4f} s "
          f"(largest failed probe below it {max(failed, default=float('nan')):.4f} s), "
          f"{time.perf_counter() - t0:.1f} s", flush=True)  # fmt: skip
    if 40 in designs:
        r = braking_test(designs[40], n=40)
        print(f"PLF N=40 design, braking 1 m/s^2 for 2 s (simulate): max compression "
              f"{r.max_compression:.3f} m (vehicle {r.worst_vehicle}), smallest gap "
              f"{r.min_gap:.2f} m", flush=True)  # fmt: skip
    print("load average after PLF:", " ".join(f"{x:.2f}" for x in os.getloadavg()))


def print_table(rows, header) -> None:
    cells = [tuple(str(c) for c in r) for r in [header, *rows]]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    for k, r in enumerate(cells):
        print("  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)))
        if k == 0:
            print("  ".join("-" * w for w in widths))


if __name__ == "__main__":
    main()
