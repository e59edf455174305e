r"""The average family (Assumptions 2–3): certified and falsified ``τ₀`` at fixed ``ζ₀, F₀, f₀``.

* **Falsified**: the smallest ``τ₀`` whose class admits a diverging periodic schedule found
  by the worst-case search (:func:`~platoon_design.tolerance.search.search_average`, and
  with :attr:`ToleranceOptions.word_search` the multi-episode word search of
  :mod:`~platoon_design.tolerance.words`), every schedule's ``τ₀`` computed exactly for its
  infinite repetition.
* **Certified**: the largest ``τ₀`` (bisection, resolution ``tol``, below the falsified end)
  whose bucket automaton carries a re-checked budget-dependent certificate for every mode.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..attacks import AttackBudget
from ..errors import SolverError
from ._context import Query, groups
from .certificates import budget_automaton
from .dwell import Bracket
from .options import ToleranceOptions
from .sdp import automaton_sdp
from .search import search_average, strongest_average

__all__: list[str] = []


# ---------------------------------------------------------------------------- certificate
def _certify_average(
    loops,
    budget,
    T,
    tau_query,
    tau_hi,
    *,
    sigma,
    solver,
    max_levels,
    tol,
    stats,
    options: ToleranceOptions | None = None,
):
    """Largest certified ``τ₀`` in ``(0, tau_hi]`` (bisection) and its certificates."""
    opts = ToleranceOptions() if options is None else options
    fT = budget.per_step(T).f
    grp = groups(loops, sigma)
    best: dict[int, tuple[float, list]] = {}  # group index -> (largest certified tau, certs)
    failed: dict[int, float] = {}

    def solve_group(gi, tau):
        try:
            aut = budget_automaton(budget.zeta0, tau, T, max_levels=max_levels)
        except ValueError:  # the lattice would be too fine: not certified at this tau0
            return None
        bud = AttackBudget(budget.zeta0, tau, budget.F0, budget.f0)
        klass = dict(
            bud.to_dict(), **{k: aut.info[k] for k in ("a", "u", "h", "levels", "tau_eff")}
        )
        sdp = automaton_sdp(loops, grp[gi], aut, np.ones(len(aut.edges)), sigma, solver)
        certs = None
        for rho in opts.rho_grid:  # a failed solve is retried with the next step factor
            kap2 = opts.launch_factor(rho, fT)
            try:
                certs = sdp.solve(c_step=rho * rho, c_launch=kap2, klass=klass, launch_rate=fT)
            except SolverError:
                continue  # counted in stats: warned about, or raised if nothing else ran
            if certs is not None:
                break
        stats.add(sdp)
        return certs

    def attempt_group(gi, tau):
        if gi in best and best[gi][0] >= tau:
            return True
        if gi in failed and failed[gi] <= tau:
            return False
        certs = solve_group(gi, tau)
        if certs is None:
            failed[gi] = min(failed.get(gi, math.inf), tau)
            return False
        if gi not in best or best[gi][0] < tau:
            best[gi] = (tau, certs)
        return True

    def attempt(tau):
        return all(attempt_group(gi, tau) for gi in range(len(grp)))

    lo = _bisect_tau(attempt, tau_query, tau_hi, tol)
    if lo <= 0.0:
        return None, []
    certs = [c for gi in range(len(grp)) for c in best[gi][1]]
    certs.sort(key=lambda ce: ce.block)
    return lo, certs


def _bisect_tau(attempt, tau_query: float, tau_hi: float, tol: float) -> float:
    """Largest ``τ₀`` passing ``attempt`` to within ``tol`` (``0``: nothing certified)."""
    if attempt(tau_query):
        lo, hi = tau_query, max(tau_hi, tau_query)
    else:
        lo, hi = 0.0, tau_query  # lo = 0: nothing certified yet
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if attempt(mid):
            lo = mid
        else:
            hi = mid
    return lo


# ---------------------------------------------------------------------------- falsification
def _with_tau(budget: AttackBudget, tau: float) -> AttackBudget:
    return AttackBudget(budget.zeta0, tau, budget.F0, budget.f0)


def _falsify(q: Query, budget: AttackBudget) -> float | None:
    """Falsified ``τ₀`` (``None``: nothing found); counterexamples appended to ``q``."""
    opts = q.options
    lmax = opts.search_attack(budget.per_step(q.T).zeta)
    tau_f, word = search_average(
        q.loops,
        budget,
        q.T,
        max_attack=lmax,
        max_gap=opts.max_search_gap,
        episodes=min(q.episodes, opts.max_burst_episodes),
    )
    if opts.word_search is not None:
        from .words import search_words

        found = search_words(q.loops, budget, q.T, opts.word_search, max_attack=lmax, below=tau_f)
        if found is not None:
            tau_f, word = found
    ce = None
    if word is not None and math.isfinite(tau_f):
        ce = q.realise("average", word, _with_tau(budget, tau_f).to_dict())
        if q.triggered:
            q.notes.append(
                "sigma > 0: the falsified end is a simulated trajectory under "
                "the static trigger (replayable)"
            )
    if ce is None:
        return None
    q.counterexamples.append(ce)
    if budget.tau0 >= tau_f:  # the query itself is falsified: its strongest schedule
        strong = strongest_average(
            q.loops, budget, q.T, max_attack=lmax, max_gap=opts.max_search_gap
        )
        if strong is not None and strong.episodes != word.episodes:
            ce2 = q.realise("average", strong, budget.to_dict())
            if ce2 is not None:
                q.counterexamples.append(ce2)
    return tau_f


# ---------------------------------------------------------------------------- the bracket
def average_bracket(q: Query, budget: AttackBudget) -> Bracket:
    """Both ends of the bracket for the average-class query ``budget``."""
    t0 = time.perf_counter()
    tau_f = _falsify(q, budget)
    q.timings["search"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    ceiling = q.options.tau_ceiling
    tau_hi = min(ceiling, tau_f if tau_f is not None else ceiling)
    tau_c, certs = _certify_average(
        q.loops,
        budget,
        q.T,
        budget.tau0,
        tau_hi,
        sigma=q.sigma,
        solver=q.solver,
        max_levels=q.max_levels,
        tol=q.tol,
        stats=q.stats,
        options=q.options,
    )
    q.timings["certificate"] = time.perf_counter() - t0
    if tau_c is not None and budget.tau0 <= tau_c:
        status = "certified"
    elif tau_f is not None and budget.tau0 >= tau_f:
        status = "falsified"
    else:
        status = "open"
    ws = q.options.word_search
    q.notes.append(
        "average family: falsification searches single-episode periodic schedules only"
        if ws is None
        else "average family: falsification searches single episodes, bursts on a grid and "
        f"{ws.min_episodes}-{ws.max_episodes}-episode periodic words (beam + local moves), "
        "each admissible for its infinite repetition"
    )
    return Bracket(
        certified=tau_c,
        falsified=tau_f,
        certified_class=None if tau_c is None else _with_tau(budget, tau_c).to_dict(),
        falsified_class=None if tau_f is None else _with_tau(budget, tau_f).to_dict(),
        status=status,
        query=budget.to_dict(),
        query_budget=budget.tau0,
        certificates=certs,
    )
