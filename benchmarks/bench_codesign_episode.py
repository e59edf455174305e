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

With ``--limits`` (issue 22, the obstructions) the episode design is also read against what
no design or certificate can beat, all computed here:

* **rate**: ``ρ(A − λ_min BK) ≥ √(1 − 2λ_min/λ_max)`` for every gain that keeps the ``λ_max``
  mode stable (``det(A − λBK) = 1 − λT(k_v − Tk_p/2)``), so a worst initial error of the
  slowest mode keeps ``ρ^500`` of its size after 500 steps; the steps it needs to shrink by
  ``E(0)/10⁻²``; the design's ``max_i |v_i − v_0|`` after 500 steps and its first and
  "stays" consensus times; the steps the certified ``period_decay`` implies for the same
  shrinking (with and without ``cond(P_R)``);
* **family**: the ``λ_max`` mode's episode bound (the mode alone, a relaxation of the joint
  certificate: log-bisection below the closed form ``σ*(λ_max)``), an admissible-error
  falsifier (``e_t = Θ_tδ_t``, ``‖Θ_t‖ ≤ √σλ/(1 + √σλ)``, alternating rank-one updates) on the
  worst periodic schedule at twice that bound, and the reference attack's broadcasts at both.

With ``--pool GRID:COUNT`` (issue 22, the family over the search's pairs) for each case and
each of co_design's two topologies: the grid's gains (Lemma 1's window, ``grid = GRID``)
whose simulated reference attack at the closed-form ``σ*(K)`` (the cap of any certificate
of the family: its ``R → R`` edge) reaches a first consensus, the ``COUNT`` most frugal of
them at ``σ*(K)``, each with its ``λ_max`` mode's episode bound and the broadcasts there
(the fewest any joint episode certificate of that pair can reach, if broadcasts fall with
``σ``); then the same without the consensus filter (``--pool GRID:COUNT:1``: not).

With ``--stays-pool GRID:COUNT`` (issue 22, consensus that lasts) for each case and each of
co_design's two topologies: the grid's gains whose simulated reference attack at ``σ*(K)``
stays in consensus (``consensus_stays``: below 10⁻² from then to step 500) with ≤ 250
broadcasts, the ``COUNT`` most frugal (whether each is in the default ``grid=14`` lattice,
its ``λ_max``-mode episode bound and the broadcasts and consensus there), then
``co_design(topology, certificate="episode", gain=<them>, max_consensus_time=100)``: the
certified design, its broadcasts and lasting consensus times, whether the target is met and
the time (JSON in ``/tmp/codesign_stays_<N>_<R>_<topology>.json``), and the same design from the
random initial states of seeds 0-9 (broadcasts, lasting consensus by 100 s, with and without
the attack).

With ``--attack-gate`` (issue 22, the lasting screen) the episode route is also run, in the
same process, with ``consensus_runs="attack"``: the finer lattice's lasting screen and the
ranking's consensus gate on the attacked runs only (the default gates every run, no attack
and attack); printed are both designs, their broadcasts, their lasting consensus times,
``search["lasting"]`` and both times with the load.

Each design's JSON is written to ``/tmp/codesign_<form>_<N>_<R>.json``.

Run: ``.venv/bin/python benchmarks/bench_codesign_episode.py [--cases 10:2,10:3,20:2,20:3,100:3]
[--candidates 3] [--no-one-step] [--no-obstruction] [--baseline] [--attack-gate] [--limits] [--from-json] [--pool 28:25] [--stays-pool 28:5]``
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
from platoon_design.errors import InfeasibleDesignError
from platoon_design.simulation import StaticTrigger, simulate

KV_ATTACK = GainAttack().attacked_kv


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


def falsify_mode(lam, K, Kg, sigma, a=12, g=88, iters=60):
    """Spectral radius of the worst periodic schedule's period map of mode ``λ`` under the
    admissible errors ``e_t = Θ_tδ_t`` found by alternating rank-one updates (the maximiser
    of ``y_{t+1}ᵀ(M_t + E_tΘ_t)x_t`` over ``‖Θ_t‖ ≤ √σλ/(1 + √σλ)``); ``> 1``: no certificate
    that holds for every error the trigger admits exists at ``σ``."""
    m = PlatoonModel()
    A, B = m.A, m.B
    r = math.sqrt(sigma) * lam / (1.0 + math.sqrt(sigma) * lam)
    Ms = np.array([A - lam * B @ (Kg if t < a else K) for t in range(a + g)])
    Es = np.array([-lam * B @ (Kg if t < a else K) for t in range(a + g)])

    def dominant(P):
        w, V = np.linalg.eig(P)
        v = V[:, int(np.argmax(np.abs(w)))]
        return float(np.max(np.abs(w))), np.real(
            v * np.exp(-1j * np.angle(v[np.argmax(np.abs(v))]))
        )

    Th, best = np.zeros((a + g, 2, 2)), 0.0
    for _ in range(iters):
        steps = Ms + Es @ Th
        P = np.eye(2)
        for st in steps:
            P = st @ P
        rho, x = dominant(P)
        _, y = dominant(P.T)
        best = max(best, rho)
        xs = [x]
        for st in steps:
            z = st @ xs[-1]
            xs.append(z / np.linalg.norm(z))
        for t in range(a + g - 1, -1, -1):
            u = Es[t].T @ y
            Th[t] = r * np.outer(u / np.linalg.norm(u), xs[t])
            y = (Ms[t] + Es[t] @ Th[t]).T @ y
            y = y / np.linalg.norm(y)
    return best


def mode_bound(lam, K, Kg, a=12, g=88):
    """The λ mode's episode bound: largest σ certified for the mode alone and the smallest
    failing one (lower end ``σ*(λ)/64``, divided by 64 until certified; then a 6-step
    log-bisection)."""
    from platoon_design.triggering.modal import mode_sigma_limit

    m = PlatoonModel()
    hi = float(mode_sigma_limit(K, [lam], model=m)[0])
    lo = hi / 64.0

    def ok(s):
        out = _episode._solve(np.array([lam]), m.A, m.B, K, Kg, a, g, s, 1.0 - _episode.THETA)
        return out is not None

    while not ok(lo):
        hi, lo = lo, lo / 64.0
        if lo < 1e-14:
            return 0.0, hi
    for _ in range(6):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo, hi


def falsified_sigma(lam, K, Kg, start):
    """The first ``σ = start·2^k`` (``k = 0 … 12``) at which :func:`falsify_mode` gives
    ``ρ > 1``, with that ``ρ`` (``(nan, ρ)`` when none)."""
    s = start
    for _ in range(13):
        rho = falsify_mode(lam, K, Kg, s)
        if rho > 1.0:
            return s, rho
        s *= 2.0
    return math.nan, rho


def limits(d, N):
    """The ``--limits`` figures of one episode design (module docstring)."""
    m = d.model or PlatoonModel()
    lam = np.sort(np.real(np.asarray(d.topology.eigenvalues)))
    lmin, lmax = float(lam[0]), float(lam[-1])
    rate = math.sqrt(1.0 - 2.0 * lmin / lmax)
    x0 = _scenarios(N, 500, None, 0, m)[0]
    seq = AttackSequence.reference(500)

    def run(s):
        return simulate(d.topology, d.K, trigger=StaticTrigger(float(s)), attack=(seq, GainAttack()),
                        steps=500, initial_state=x0)  # fmt: skip

    r = run(d.sigma)
    E = np.asarray(r.consensus_error)
    shrink = float(E[0]) / 1e-2
    PR = d.episode.P[:, 0]
    wP = np.linalg.eigvalsh(PR)
    kappa = float(wP.max() / wP.min())
    per = -math.log(d.period_decay)
    print(f"  rate: lambda_min={lmin:.4g} lambda_max={lmax:.4g}: every gain stabilising lambda_max has "
          f"rho(lambda_min) >= {rate:.6f}; a worst slow-mode error keeps {rate**500:.3g} of its size "
          f"after 500 steps; shrinking by E(0)/1e-2 = {shrink:.0f} takes >= "
          f"{math.log(shrink) / -math.log(rate):.0f} steps", flush=True)  # fmt: skip
    print(f"  design at its sigma: E(500)={float(E[-1]):.3g} (tol 1e-2), consensus first "
          f"{r.consensus_time():.4g} s, stays {r.consensus_time(rule='stays'):.4g} s; the certified "
          f"period_decay {d.period_decay:.6g} shrinks V by {shrink:.0f}^2 in "
          f"{100 * math.log(shrink**2) / per:.3g} steps ({100 * math.log(shrink**2 * kappa) / per:.3g} "
          f"with cond(P_R)={kappa:.3g})", flush=True)  # fmt: skip
    Kg = d.K.copy()
    Kg[0, 1] = d.attacked_kv
    lo, hi = mode_bound(lmax, d.K, Kg)
    from platoon_design.triggering.modal import mode_sigma_limit

    s_star = float(mode_sigma_limit(d.K, [lmax], model=m)[0])
    sf, rho = falsified_sigma(lmax, d.K, Kg, 2.0 * hi)
    print(f"  family: lambda_max mode alone certified up to sigma={lo:.4g} (fails at {hi:.4g}; "
          f"closed form sigma*(lambda_max)={s_star:.4g}); admissible errors at sigma={sf:.4g} give the "
          f"worst periodic schedule rho={rho:.4g}; broadcasts under the reference attack at "
          f"sigma={lo:.4g}: {float(run(lo).average_count):.1f}, at sigma={sf:.4g}: "
          f"{float(run(sf).average_count):.1f} ({load()})", flush=True)  # fmt: skip


def pool(N, R, grid, count, only_consensus=0):
    """The ``--pool`` figures (module docstring)."""
    from platoon_design.codesign.search import _gain_grid
    from platoon_design.mitigation import search_topologies
    from platoon_design.simulation import simulate_batch
    from platoon_design.triggering.modal.frequency import _sigma_limits

    m = PlatoonModel()
    x0 = _scenarios(N, 500, None, 0, m)[0]
    mask = np.asarray(AttackSequence.reference(500).mask, dtype=bool)
    for c in search_topologies(N, BandwidthLimits(R), top=2).candidates[:2]:
        top = c.topology
        lam = np.sort(np.real(np.asarray(top.eigenvalues)))
        Ks = _gain_grid(m, lam[-1], (0.02, 10.0), grid)
        stars = _sigma_limits(m, Ks, lam, 0.0).min(axis=1)

        def run(K, s, top=top):
            r = simulate_batch(top, K, trigger=StaticTrigger(float(s)),
                               attack=(mask[None], GainAttack()), steps=500,
                               initial_state=x0[None], model=m, hold="predictor")  # fmt: skip
            return float(np.asarray(r.counts, float)[0].mean()), float(r.consensus_first[0])

        rows = []
        for k in np.flatnonzero(stars > 0):
            b, ct = run(Ks[k].reshape(1, 2), stars[k])
            rows.append((b, math.isfinite(ct), k))
        rows.sort()
        for need in (True,) if only_consensus else (True, False):
            sel = [x for x in rows if x[1] or not need][:count]
            best = (math.inf, None)
            for b, _ok, k in sel:
                K = Ks[k].reshape(1, 2)
                Kg = K.copy()
                Kg[0, 1] = KV_ATTACK
                lo, _hi = mode_bound(float(lam[-1]), K, Kg)
                bl = run(K, lo)[0] if lo > 0 else math.nan
                if bl < best[0]:
                    best = (bl, (K.ravel().round(4).tolist(), lo, b))
            tag = "with a first consensus at sigma*" if need else "any"
            print(f"N={N} range={R} lambda_max={lam[-1]:.4f} pool grid={grid}, {tag}: "
                  f"{len(sel)} most frugal at sigma*(K) (of {sum(1 for x in rows if x[1] or not need)}); "
                  f"fewest broadcasts at the lambda_max-mode episode bound {best[0]:.1f} "
                  f"(K, bound, broadcasts at sigma*: {best[1]}) ({load()})", flush=True)  # fmt: skip


def stays_pool(N, R, grid, count):
    """The ``--stays-pool`` figures (module docstring)."""
    from platoon_design.attacks import DwellTime
    from platoon_design.codesign.search import _gain_grid
    from platoon_design.mitigation import search_topologies
    from platoon_design.simulation import simulate_batch
    from platoon_design.triggering.modal.frequency import _sigma_limits

    m = PlatoonModel()
    x0 = _scenarios(N, 500, None, 0, m)[0]
    mask = np.asarray(AttackSequence.reference(500).mask, dtype=bool)
    t0 = time.perf_counter()
    for ti, c in enumerate(search_topologies(N, BandwidthLimits(R), top=2).candidates[:2]):
        top = c.topology
        lam = np.sort(np.real(np.asarray(top.eigenvalues)))
        Ks = _gain_grid(m, lam[-1], (0.02, 10.0), grid)
        coarse = _gain_grid(m, lam[-1], (0.02, 10.0), 14)
        stars = _sigma_limits(m, Ks, lam, 0.0).min(axis=1)

        def run(K, s, top=top):
            r = simulate_batch(top, K.reshape(1, 2), trigger=StaticTrigger(float(s)),
                               attack=(mask[None], GainAttack()), steps=500,
                               initial_state=x0[None], model=m, hold="predictor")  # fmt: skip
            return float(np.asarray(r.counts, float)[0].mean()), float(r.consensus_stays[0])

        rows = sorted((*run(Ks[k], stars[k]), k) for k in np.flatnonzero(stars > 0))
        rate = math.sqrt(1.0 - 2.0 * lam[0] / lam[-1])  # --limits: rho(lambda_min) >= rate
        shrink = float(np.abs(x0[1:, 1] - x0[0, 1]).max()) / 1e-2
        print(f"N={N} range={R} topology {ti}: every gain stabilising lambda_max has "
              f"rho(lambda_min) >= {rate:.6f}: a worst slow-mode error needs >= "
              f"{math.log(shrink) / -math.log(rate):.0f} steps to shrink by E(0)/1e-2 = "
              f"{shrink:.0f}", flush=True)  # fmt: skip
        sel = [x for x in rows if x[0] <= 250.0 and math.isfinite(x[1])][:count]
        print(f"N={N} range={R} topology {ti} (lambda {lam[0]:.4g}..{lam[-1]:.4g}) grid={grid}: "
              f"{len(rows)} gains with sigma*>0, {sum(math.isfinite(x[1]) for x in rows)} stay in "
              f"consensus at sigma*(K), {len(sel)} of them with <= 250 broadcasts ({load()})",
              flush=True)  # fmt: skip
        for b, ct, k in sel:
            K = Ks[k].reshape(1, 2)
            Kg = K.copy()
            Kg[0, 1] = KV_ATTACK
            lo, _hi = mode_bound(float(lam[-1]), K, Kg)
            bl, cl = run(K, lo) if lo > 0 else (math.nan, math.nan)
            inc = bool(np.any(np.all(coarse == Ks[k], axis=1)))
            print(f"  K={K.ravel().round(5).tolist()} (in grid 14: {inc}) sigma*={stars[k]:.3g}: "
                  f"{b:.1f} broadcasts, stays from {ct:.4g} s; lambda_max-mode episode bound "
                  f"{lo:.3g}: {bl:.1f}, stays from {cl:.4g} s", flush=True)  # fmt: skip
        if not sel:
            continue
        gains = [Ks[k].round(5).tolist() for _b, _c, k in sel]
        t1 = time.perf_counter()
        try:
            d = co_design(top, attack=GainAttack(), budget=DwellTime(12, 88),
                          certificate="episode", candidates=len(gains),
                          max_consensus_time=100.0, gain=gains)  # fmt: skip
        except InfeasibleDesignError as exc:  # SolverError included: printed, not hidden
            print(f"  co_design(topology {ti}, gain=<these {len(gains)}>): "
                  f"{type(exc).__name__}: {exc} ({time.perf_counter() - t1:.0f} s)", flush=True)  # fmt: skip
            continue
        dt = time.perf_counter() - t1
        b, ct = d.broadcasts, d.consensus_time
        ok = b["attack"] <= 250.0 and math.isfinite(ct["attack"]) and ct["attack"] <= 100.0
        print(f"  co_design(topology {ti}, certificate='episode', gain=<these {len(gains)}>, "
              f"candidates={len(gains)}, max_consensus_time=100): K=[{d.K[0, 0]:.5g}, "
              f"{d.K[0, 1]:.6g}] sigma={d.sigma:.4g} period_decay={d.period_decay:.6g} "
              f"broadcasts no_attack={b['no_attack']:.1f} attack={b['attack']:.1f}, consensus "
              f"stays from no_attack={ct['no_attack']:.4g} attack={ct['attack']:.4g} s; "
              f"target (<= 250, lasting consensus by 100 s under attack) met: {ok}; "
              f"{dt:.0f} s ({load()})", flush=True)  # fmt: skip
        with open(f"/tmp/codesign_stays_{N}_{R}_{ti}.json", "w") as fh:
            json.dump(d.to_dict(), fh)
        # the design from co_design's other random initial states (seeds 0-9): how much of
        # its lasting consensus is the scenario's
        seq = AttackSequence.reference(500)
        rows = []
        for seed in range(10):
            xs = _scenarios(N, 500, None, seed, m)[0]
            for atk in ((seq, GainAttack()), None):
                r = simulate(top, d.K, trigger=StaticTrigger(float(d.sigma)), attack=atk,
                             steps=500, initial_state=xs)  # fmt: skip
                rows.append((atk is not None, float(r.average_count),
                             math.isfinite(r.consensus_time(rule="stays"))))  # fmt: skip
        for att in (True, False):
            bb = [b for a_, b, _c in rows if a_ == att]
            cc = sum(c for a_, _b, c in rows if a_ == att)
            print(f"  seeds 0-9, {'reference attack' if att else 'no attack'}: broadcasts "
                  f"{min(bb):.1f}-{max(bb):.1f} (<= 250 in {sum(b <= 250 for b in bb)}), "
                  f"consensus stays by 100 s in {cc} of 10", flush=True)  # fmt: skip
    print(f"stays-pool total {time.perf_counter() - t0:.0f} s ({load()})", flush=True)


def describe(d) -> str:
    b, ct = d.broadcasts, d.consensus_time
    return (f"K=[{d.K[0, 0]:.5g}, {d.K[0, 1]:.6g}] sigma={d.sigma:.4g} broadcasts/vehicle "
            f"no_attack={b['no_attack']:.2f} attack={b['attack']:.2f}, consensus stays from "
            f"no_attack={ct['no_attack']:.4g} attack={ct['attack']:.4g} s")  # fmt: skip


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
    ap.add_argument("--attack-gate", action="store_true")
    ap.add_argument("--limits", action="store_true")
    ap.add_argument("--pool", default=None, metavar="GRID:COUNT")
    ap.add_argument("--stays-pool", default=None, metavar="GRID:COUNT")
    ap.add_argument(
        "--from-json",
        action="store_true",
        help="read the episode designs from /tmp/codesign_episode_<N>_<R>.json",
    )
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    for case in args.cases.split(","):
        N, R = (int(x) for x in case.split(":"))
        if args.stays_pool:
            stays_pool(N, R, *(int(x) for x in args.stays_pool.split(":")))
            continue
        if args.pool:
            pool(N, R, *(int(x) for x in args.pool.split(":")))  # GRID:COUNT[:1]
            continue
        forms = ["episode"] + ([] if args.no_one_step else ["one_step"])
        if args.from_json:
            from platoon_design.codesign import CoDesign

            with open(f"/tmp/codesign_episode_{N}_{R}.json") as fh:
                d = CoDesign.from_dict(json.load(fh))  # re-checked on construction
            b = d.broadcasts
            print(f"N={N} range={R} episode (from JSON) K=[{d.K[0, 0]:.4g}, {d.K[0, 1]:.4g}] "
                  f"sigma={d.sigma:.4g} period_decay={d.period_decay} broadcasts/vehicle "
                  f"no_attack={b['no_attack']:.1f} attack={b['attack']:.1f}", flush=True)  # fmt: skip
            if args.limits:
                limits(d, N)
            continue
        if args.attack_gate:
            t0 = time.perf_counter()
            d0 = co_design(BandwidthLimits(R), n=N, attack=GainAttack(),
                           budget=DwellTime(12, 88), certificate="episode",
                           candidates=args.candidates, consensus_runs="attack")  # fmt: skip
            print(f"N={N} range={R} episode, consensus_runs='attack' (lasting screen): "
                  f"{describe(d0)}; lasting {d0.search.get('lasting')}; "
                  f"{time.perf_counter() - t0:.0f} s ({load()})", flush=True)  # fmt: skip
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
            if args.attack_gate and form == "episode":
                print(f"N={N} range={R} episode, default consensus_runs='every': {describe(d)}; "
                      f"{dt:.0f} s ({load()})", flush=True)  # fmt: skip
            b = d.broadcasts
            print(f"N={N} range={R} {form:9s} K=[{d.K[0, 0]:.4g}, {d.K[0, 1]:.4g}] "
                  f"sigma={d.sigma:.4g} period_decay={d.period_decay} covered={d.covered} "
                  f"broadcasts/vehicle no_attack={b['no_attack']:.1f} attack={b['attack']:.1f} "
                  f"time={dt:.0f}s ({load()})", flush=True)  # fmt: skip
            with open(f"/tmp/codesign_{form}_{N}_{R}.json", "w") as fh:
                json.dump(d.to_dict(), fh)
            if form == "episode" and args.limits:
                limits(d, N)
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
