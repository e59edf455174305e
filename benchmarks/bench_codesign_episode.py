"""Benchmark (issue 22.1): ``co_design`` with the episode certificate of the dwell class.

For each case ``co_design(BandwidthLimits(R), n=N, attack=GainAttack(), budget=D(12, 88),
certificate=...)`` (every follower attacked with ``k_v = 3.25``, the reference attack's
class; defaults ``grid=14, candidates=3`` unless ``--candidates``) is run with the
``"episode"`` route and, unless ``--no-one-step``, the ``"one_step"`` route in the same
process. Printed per design: ``K``, certified ``σ``, the certified decay per period
(``period_decay``), broadcasts per vehicle in 500 steps (no attack / the reference attack),
wall time and the load.

Then, for the episode design:

* **tightness**: the event-triggered loop simulated (``simulate``, predictor hold) under the
  worst periodic schedule of the class (12 attacked, 88 safe steps) from the dominant
  eigenvector of the σ = 0 period map; the certificate's ``V_R`` (dense, vehicle
  coordinates) at the period starts gives the simulated decay per period, compared with
  ``period_decay``;
* **obstruction**: the largest ``σ`` (×4 steps, then bisection on a log scale) for which
  that simulated loop still converges (``‖δ‖²`` at the period starts shrinking on average
  over periods 10–30 of 3000 steps), and the broadcasts of the reference attack at it: what
  no certificate of this design's gain can beat (the gain fixed).

With ``--baseline`` the episode route is also run, in the same process, with the issue 22.1
search (plain log-bisection on the joint certificate, ``largest_sigma_episode(...,
screen=False)``): printed are both times, their ratio, the number of joint and single-mode
Clarabel solves of each, and whether the two designs are the same (gain, σ, decay, counts).

Each design's JSON is written to ``/tmp/codesign_<form>_<N>_<R>.json``.

Run: ``.venv/bin/python benchmarks/bench_codesign_episode.py [--cases 10:2,10:3,20:2,20:3,100:3]
[--candidates 3] [--no-one-step] [--no-obstruction] [--baseline]``
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import json
import math
import os
import time
import warnings

import numpy as np

from platoon_design import BandwidthLimits, GainAttack, PlatoonModel
from platoon_design.attacks import AttackSequence, DwellTime
from platoon_design.codesign import _episode, _episode_search, co_design
from platoon_design.codesign._inputs import _scenarios
from platoon_design.simulation import StaticTrigger, simulate


def load() -> str:
    return "load {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())


def full_P(ep, top, node):
    H = np.asarray(top.H, dtype=float)
    w, U = np.linalg.eigh(H)
    D = np.zeros((2 * w.size, 2 * w.size))
    for j, x in enumerate(w):
        D[2 * j : 2 * j + 2, 2 * j : 2 * j + 2] = ep.P[int(np.argmin(np.abs(ep.lambdas - x))), node]
    UI = np.kron(U, np.eye(2))
    return UI @ D @ UI.T


def worst_start(d):
    """Leader at rest, followers along the dominant eigenvector of the σ = 0 period map."""
    top, K, kv = d.topology, d.K, d.attacked_kv
    H = np.asarray(top.H, dtype=float)
    m = d.model or PlatoonModel()
    A, B = m.A, m.B
    Kg = K.copy()
    Kg[0, 1] = kv
    N = H.shape[0]
    S = np.kron(np.eye(N), A) - np.kron(H, B @ K)
    G = np.kron(np.eye(N), A) - np.kron(H, B @ Kg)
    Phi = np.linalg.matrix_power(S, 88) @ np.linalg.matrix_power(G, 12)
    w, V = np.linalg.eig(Phi)
    v = np.real(V[:, np.argmax(np.abs(w))]).reshape(N, 2)
    x0 = np.zeros((N + 1, 2))
    x0[0] = [0.0, 12.0]
    spacing = 20.0
    for i in range(1, N + 1):
        x0[i] = [-spacing * i, 12.0]
    x0[1:] += 5.0 * v / np.abs(v).max()
    return x0


def periodic_run(d, sigma, steps):
    seq = AttackSequence.periodic(100, 12, steps)
    return simulate(d.topology, d.K, trigger=StaticTrigger(float(sigma)),
                    attack=(seq, GainAttack(attacked_kv=d.attacked_kv)), steps=steps,
                    initial_state=worst_start(d))  # fmt: skip


def tightness(d):
    ep = d.episode
    r = periodic_run(d, d.sigma, 600)
    delta = np.asarray(r.tracking_errors).reshape(r.tracking_errors.shape[0], -1)
    PR = full_P(ep, d.topology, 0)
    V = np.array([delta[p * 100] @ PR @ delta[p * 100] for p in range(6)])
    return V[1:] / V[:-1]


def converges(d, sigma) -> bool:
    """The worst periodic schedule's triggered loop converges at ``σ``: ``‖δ‖²`` at the period
    starts shrinks on average over periods 10–30 (geometric mean of the ratios below one)."""
    r = periodic_run(d, sigma, 3000)
    e = np.asarray(r.tracking_errors).reshape(r.tracking_errors.shape[0], -1)
    v = np.array([e[p * 100] @ e[p * 100] for p in range(10, 31)])
    if not np.all(np.isfinite(v)) or np.any(v <= 0):
        return bool(np.all(np.isfinite(v)))  # reached exactly zero: converged
    return bool(np.mean(np.diff(np.log(v))) < 0.0)


def obstruction(d, sigma0):
    """Largest ``σ`` (×4 steps, then 6 log-bisection steps) at which :func:`converges`."""
    if not converges(d, sigma0):
        return 0.0, sigma0
    lo, hi = sigma0, None
    s = sigma0
    while hi is None:
        s *= 4.0
        if s > 1e3:
            return lo, None
        if converges(d, s):
            lo = s
        else:
            hi = s
    for _ in range(6):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if converges(d, mid) else (lo, mid)
    return lo, hi


@contextlib.contextmanager
def counting(plain: bool):
    """Count the Clarabel solves by size (``m = 1``: a mode alone; else joint); with
    ``plain`` the issue 22.1 search (no single-mode screen)."""
    counts = {"joint": 0, "alone": 0}
    solve, search = _episode._solve, _episode_search.largest_sigma_episode

    def counted(lam, *args):
        counts["alone" if lam.size == 1 else "joint"] += 1
        return solve(lam, *args)

    _episode._solve = counted
    if plain:
        _episode_search.largest_sigma_episode = functools.partial(search, screen=False)
    try:
        yield counts
    finally:
        _episode._solve, _episode_search.largest_sigma_episode = solve, search


def same_design(d, e) -> bool:
    return (np.array_equal(d.K, e.K) and d.sigma == e.sigma and d.period_decay == e.period_decay
            and d.broadcasts == e.broadcasts)  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="10:2,10:3,20:2,20:3,100:3")
    ap.add_argument("--candidates", type=int, default=3)
    ap.add_argument("--no-one-step", action="store_true")
    ap.add_argument("--no-obstruction", action="store_true")
    ap.add_argument("--baseline", action="store_true")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    for case in args.cases.split(","):
        N, R = (int(x) for x in case.split(":"))
        forms = ["episode"] + ([] if args.no_one_step else ["one_step"])
        for form in forms:
            t0 = time.perf_counter()
            with counting(False) as counts:
                d = co_design(BandwidthLimits(R), n=N, attack=GainAttack(),
                              budget=DwellTime(12, 88), certificate=form,
                              candidates=args.candidates)  # fmt: skip
            dt = time.perf_counter() - t0
            if form == "episode" and args.baseline:
                t1 = time.perf_counter()
                with counting(True) as counts0:
                    d0 = co_design(BandwidthLimits(R), n=N, attack=GainAttack(),
                                   budget=DwellTime(12, 88), certificate=form,
                                   candidates=args.candidates)  # fmt: skip
                dt0 = time.perf_counter() - t1
                print(f"N={N} range={R} episode search: screened {dt:.1f}s ({counts['joint']} "
                      f"joint + {counts['alone']} single-mode solves), plain bisection "
                      f"{dt0:.1f}s ({counts0['joint']} joint solves): {dt0 / dt:.2f}x faster; "
                      f"same design: {same_design(d, d0)} ({load()})", flush=True)  # fmt: skip
            b = d.broadcasts
            print(f"N={N} range={R} {form:9s} K=[{d.K[0, 0]:.4g}, {d.K[0, 1]:.4g}] "
                  f"sigma={d.sigma:.4g} period_decay={d.period_decay} covered={d.covered} "
                  f"broadcasts/vehicle no_attack={b['no_attack']:.1f} attack={b['attack']:.1f} "
                  f"time={dt:.0f}s ({load()})", flush=True)  # fmt: skip
            with open(f"/tmp/codesign_{form}_{N}_{R}.json", "w") as fh:
                json.dump(d.to_dict(), fh)
            if form != "episode" or args.no_obstruction:
                continue
            ratios = tightness(d)
            print(f"  simulated V_R per period (worst periodic schedule) {np.round(ratios, 6)}; "
                  f"certified {d.period_decay:.6g}; beaten by {d.period_decay / ratios.max():.3g}x",
                  flush=True)  # fmt: skip
            lo, hi = obstruction(d, d.sigma)
            seq = AttackSequence.reference(500)
            x0 = _scenarios(N, 500, None, 0, d.model or PlatoonModel())
            rb = simulate(d.topology, d.K, trigger=StaticTrigger(float(lo)),
                          attack=(seq, GainAttack()), steps=500, initial_state=x0[0])  # fmt: skip
            print(f"  obstruction: the worst periodic schedule's triggered loop converges up to "
                  f"sigma={lo:.4g} (diverges at {hi}); broadcasts at it under the reference "
                  f"attack {float(rb.average_count):.1f} ({load()})", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
