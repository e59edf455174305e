"""Ranking by simulation in :func:`~platoon_design.codesign.co_design`.

**The certificate decides admissibility; the simulator ranks.** Broadcasts are counted for
``t ≥ 1`` over ``steps`` steps, averaged over the followers; consensus time is, by
``consensus_rule`` (:meth:`~platoon_design.simulation.SimulationResult.consensus_time`), the
first time after which ``max_i |v_i − v_0| < 10⁻²`` holds until the end of the run
(``"stays"``, the default) or the first time it holds at all (``"first"``, the paper's index;
a slow design can dip below the tolerance once and leave it again), in seconds, the worst
over the scenarios.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .._bisect import log_bisect
from ..triggering.modal import dynamic_certificate
from ._inputs import _Setup
from ._limits import _PROXY_SHARE


def _run(topology, K, sigma, setup: _Setup):
    """Mean broadcasts per vehicle and worst consensus time (``setup.consensus_rule``) for each
    scenario.

    ``sigma`` is a static threshold or a trigger object.
    """
    from ..simulation import StaticTrigger, simulate
    from ..simulation.general import _FixedGain, simulate_general

    trig = StaticTrigger(sigma) if isinstance(sigma, float | int) else sigma
    model = setup.model

    def sim(atk, x0):
        if model.is_paper_model:
            return simulate(
                topology, K, trigger=trig, attack=atk, steps=setup.steps, initial_state=x0,
                model=model, hold=setup.hold,
            )  # fmt: skip
        # any other model (ZOH, lag, from_matrices): the general engine, same conventions
        return simulate_general(
            topology, _FixedGain(np.asarray(K, dtype=float), model), trigger=trig, attack=atk,
            steps=setup.steps, initial_state=x0,
        )  # fmt: skip

    out_b, out_t = {}, {}
    cases = [("no_attack", None)]
    if setup.attack is not None and setup.seq is not None:
        cases.append(("attack", (setup.seq, setup.attack)))
    if model.is_paper_model and isinstance(trig, StaticTrigger):
        batched = _run_batched(topology, K, trig, cases, setup)
        if batched is not None:
            return batched
    for name, atk in cases:
        b, t = [], []
        for x0 in setup.x0s:
            r = sim(atk, x0)
            b.append(float(r.average_count))
            t.append(float(r.consensus_time(rule=setup.consensus_rule)))
        out_b[name] = float(np.mean(b))
        out_t[name] = float(np.max(t)) if np.all(np.isfinite(t)) else math.nan
    return out_b, out_t


def _run_batched(topology, K, trig, cases, setup: _Setup):
    """:func:`_run` as one :func:`~platoon_design.simulation.simulate_batch` call (issue 22.3):
    every (case, initial state) a scenario, the cases' attack masks stacked (no attack: an
    empty mask). The counts and consensus times are :func:`simulate`'s, bit for bit (the same
    step; ``tests/codesign/test_modal_fast_paths.py``); ``None`` when the attack sequence's
    horizon is not ``steps`` (then :func:`_run` simulates one by one)."""
    from ..simulation import simulate_batch

    steps, x0s = setup.steps, list(setup.x0s)
    masks, atk = [], None
    for _name, case in cases:
        if case is None:
            m = np.zeros(steps, dtype=bool)
        else:
            seq, atk = case
            m = np.asarray(seq.mask, dtype=bool)
            if m.shape != (steps,):
                return None
        masks += [m] * len(x0s)
    x = np.stack([np.asarray(x0, dtype=float) for _ in cases for x0 in x0s])
    attack = None if atk is None else (np.stack(masks), atk)
    r = simulate_batch(
        topology, K, trigger=trig, attack=attack, steps=steps, initial_state=x,
        model=setup.model, hold=setup.hold,
    )  # fmt: skip
    counts = np.asarray(r.counts, dtype=float)
    first = np.asarray(
        r.consensus_stays if setup.consensus_rule == "stays" else r.consensus_first, dtype=float
    )
    out_b, out_t = {}, {}
    for c, (name, _case) in enumerate(cases):
        sl = slice(c * len(x0s), (c + 1) * len(x0s))
        b = [float(row.mean()) for row in counts[sl]]
        t = [float(v) for v in first[sl]]
        out_b[name] = float(np.mean(b))
        out_t[name] = float(np.max(t)) if np.all(np.isfinite(t)) else math.nan
    return out_b, out_t


def _in_time(ct: dict, max_ct, runs=None) -> bool:
    """Consensus reached in every scenario of the runs ``runs`` (names of ``ct``; ``None``:
    all of them), by ``max_ct`` when given."""
    vals = ct.values() if runs is None else [ct[r] for r in runs if r in ct]
    return all(math.isfinite(v) and (max_ct is None or v <= max_ct) for v in vals)


def _attacked_run(topology, K, sigma: float, setup: _Setup) -> tuple[float, float]:
    """Mean broadcasts per vehicle and worst consensus time (``setup.consensus_rule``) of the
    attacked runs only (every initial state under ``setup.seq``), as :func:`_run` computes
    them: one :func:`~platoon_design.simulation.simulate_batch` call (Euler model, attack
    sequence of ``steps`` steps), else :func:`simulate` per state."""
    from ..simulation import StaticTrigger, simulate

    trig = StaticTrigger(float(sigma))
    cases = [("attack", (setup.seq, setup.attack))]
    out = _run_batched(topology, K, trig, cases, setup)
    if out is not None:
        return out[0]["attack"], out[1]["attack"]
    kw = {"trigger": trig, "attack": cases[0][1], "steps": setup.steps, "hold": setup.hold}
    runs = [simulate(topology, K, initial_state=x0, model=setup.model, **kw) for x0 in setup.x0s]
    b = [float(r.average_count) for r in runs]
    cts = [float(r.consensus_time(rule=setup.consensus_rule)) for r in runs]
    return float(np.mean(b)), float(np.max(cts)) if np.all(np.isfinite(cts)) else math.nan


def _mean(b: dict) -> float:
    return float(np.mean(list(b.values())))


def _proxy_scores(pool, tops, setup: _Setup, *, clock=None, bar=None) -> list:
    """``"min_broadcasts"`` proxy: ``(late, broadcasts, index)`` at ``provisional · σ*``, sorted.

    With a ``clock`` the simulations stop at their share of ``time_limit``; the pairs not
    simulated follow, in the order of the closed-form ``σ*`` (largest first).
    """
    scores = []
    t_stop = math.inf if clock is None else clock.until(_PROXY_SHARE)
    for i, (s_star, _bl, ti, K) in enumerate(pool):
        if scores and clock is not None and clock.past(t_stop):
            rest = sorted(range(i, len(pool)), key=lambda j: -pool[j][0])
            clock.skip("simulate", len(rest))
            scores.sort()
            return scores + [(2, math.inf, j) for j in rest]
        if bar is not None:
            bar.update()
        sig = max(setup.min_sigma, setup.provisional * s_star)
        b, ct = _run(tops[ti], K, sig, setup)
        scores.append((0 if _in_time(ct, setup.max_ct) else 1, _mean(b), i))
    scores.sort()
    return scores


def _rank(
    certified, tops, setup: _Setup, timings: dict, clock=None, runs=None
) -> tuple[list, list]:
    """Certified designs simulated at their ``σ`` (and their dynamic rule), best first.

    ``"min_broadcasts"`` ranks by ``(late, mean broadcasts)``, ``late`` when the consensus
    (``setup.consensus_rule``) of the runs ``runs`` (``None``: every run, no attack and
    attack; the episode route: ``("attack",)``) is missing or after ``max_consensus_time``.
    With a ``clock`` the first design is always ranked, the others (and the dynamic rules)
    only while the winner's re-check still fits.
    """
    t0 = time.perf_counter()
    ranked = []
    t_dyn = 0.0
    for k, (cert, ti, K) in enumerate(certified):
        if ranked and clock is not None and not clock.can_finish():
            clock.skip("rank", len(certified) - k)
            break
        b, ct = _run(tops[ti], K, cert.sigma, setup)
        dyn, dyn_info = None, []
        late = setup.scheme == "dynamic" and clock is not None and not clock.can_finish()
        if late:
            clock.skip("dynamic", 1)
        if setup.scheme == "dynamic" and cert.sigma > 0 and not late:
            t1 = time.perf_counter()
            dyn, b, ct, dyn_info = _dynamic(cert, tops[ti], K, b, ct, setup)
            t_dyn += time.perf_counter() - t1
        if setup.objective == "min_broadcasts":
            key = (0 if _in_time(ct, setup.max_ct, runs) else 1, _mean(b))
        elif setup.objective == "max_sigma":
            key = (0, -cert.sigma)
        else:
            key = (0, -(cert.budget or 0.0))
        ranked.append((key, cert, ti, K, b, ct, dyn, dyn_info))
    timings["simulate"] += time.perf_counter() - t0 - t_dyn
    if setup.scheme == "dynamic":
        timings["dynamic"] = t_dyn
    ranked.sort(key=lambda x: x[0])
    rows = [
        {
            "K": k.ravel().tolist(),
            "sigma": c.sigma,
            "budget": c.budget if dd is None else dd.budget,
            "scheme": "static" if dd is None else "dynamic",
            "broadcasts": bb,
            "consensus_time": cc,
        }
        for _, c, _, k, bb, cc, dd, _ in ranked
    ]
    return ranked, rows


def _dynamic(cert, top, K, b_static, ct_static, setup: _Setup):
    """Best certified dynamic rule at the static design's σ, or the static rule if it wins."""
    tried = []
    best = (_mean(b_static), None, b_static, ct_static)
    for vt in (0.05, 0.1, 0.2, 0.4):
        rho = min(cert.alpha * (1 + 1e-9), 1.0 - vt - 1e-9)
        if not rho > 0:
            continue
        dc = _smallest_theta(cert, vt, rho, setup)
        if dc is None:
            continue
        bb, cc = _run(top, K, dc.trigger(setup.mu0), setup)
        mean = _mean(bb)
        tried.append(
            {
                "rho": dc.rho,
                "vartheta": vt,
                "theta": dc.theta,
                "budget": dc.budget,
                "broadcasts": bb,
                "consensus_time": cc,
            }
        )
        if _in_time(cc, setup.max_ct) and mean < best[0]:
            best = (mean, dc, bb, cc)
    _, dc, bb, cc = best
    return dc, bb, cc, tried


def _smallest_theta(cert, vt, rho, setup: _Setup):
    """The dynamic certificate at the smallest ``θ`` meeting the requirements (or ``None``)."""
    r_req = setup.r_req

    def ok(th):
        dc = dynamic_certificate(cert, rho=rho, vartheta=vt, theta=th, model=setup.model)
        good = dc.alpha >= setup.required_decay and (
            r_req is None or (dc.budget is not None and dc.budget > r_req)
        )
        return dc if good else None

    lo = vt / (1.0 - rho) * (1 + 1e-9)  # μ ≥ 0 needs θ ≥ ϑ/(1 − ρ)
    dc = ok(lo)
    if dc is None:  # smallest θ meeting the budget: bisection on the certificate
        hi = 2 * lo
        while ok(hi) is None and hi < 1e9:
            lo, hi = hi, 4 * hi
        if hi >= 1e9:
            return None
        lo, hi, _ = log_bisect(ok, lo, hi, 0.01, keep="hi")
        dc = ok(hi)
    return dc
