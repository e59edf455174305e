r"""The dwell-time family ``D(a, g)``: certified and falsified gaps at a fixed attack length.

* **Certified**: the smallest gap ``g_c`` whose automaton carries a re-checked certificate
  for every mode (bisection; for ``σ > 0`` galloping up from ``g_c(σ = 0) − 1``, since the
  class of trigger errors grows with ``σ``).
* **Falsified**: the largest ``g_f < g_c`` whose class holds a diverging word of the beam
  search (``σ = 0``: ``ρ(Φ) > 1``; ``σ > 0``: a simulated trajectory under the static
  trigger that grows by the factor ``growth``).
* The budget of ``D(a, g)`` is ``a/(a + g)``.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np

from .._bisect import int_bisect
from ..attacks import DwellTime
from ..errors import SolverError
from ._context import Query, groups
from .certificates import THETA, any_sigma, dwell_automaton
from .sdp import automaton_sdp
from .search import largest_falsified_gap, largest_found, search_dwell

__all__: list[str] = []


class Bracket(NamedTuple):
    """Both ends of one family's bracket (``None``: missing end)."""

    certified: float | None
    falsified: float | None
    certified_class: dict | None
    falsified_class: dict | None
    status: str
    query: dict
    query_budget: float
    certificates: list


# ---------------------------------------------------------------------------- certificate
def _bisect_gap(attempt, group, lo, hi, certs):
    """Bisect between a gap ``lo`` not certified and ``hi`` certified (with ``certs``).

    Returns the smallest certified gap and its certificates.
    """
    _, hi, certs = int_bisect(lambda g: attempt(group, g), lo, hi, keep="hi", value=certs)
    return hi, certs


def _gallop(attempt, group, lo, max_gap):
    """σ > 0: first certified gap above ``lo`` with doubling steps, capped at ``max_gap``.

    Returns ``(lo, hi, certs)`` with ``lo`` not certified, or ``None`` past ``max_gap``.
    """
    step = 1
    hi = lo + step
    c = attempt(group, hi)
    while c is None:
        if hi >= max_gap:
            return None
        lo, step = hi, 2 * step
        hi = min(max_gap, lo + step)
        c = attempt(group, hi)
    return lo, hi, c


def _certify_dwell(loops, a, g_query, *, lift, sigma, solver, max_gap, segment, stats, g_floor=0):
    """Smallest certified gap (bisection; for ``σ > 0`` galloping up from ``g_floor``).

    ``g_floor``: a gap known not to be certifiable (for ``σ > 0``, ``g_c(σ=0) − 1``: the
    class of trigger errors grows with ``σ``, so ``g_c`` is non-decreasing in ``σ``).
    """
    seg = segment if any_sigma(sigma) else None

    def attempt(group, g):
        aut = dwell_automaton(a, g, lift, segment=seg)
        const = (1.0 - THETA) ** np.array([e[3] for e in aut.edges], dtype=float)
        sdp = automaton_sdp(loops, group, aut, const, sigma, solver)
        try:
            return sdp.solve(klass={"max_attack": a, "min_gap": g, "lift": lift})
        except SolverError:
            return None  # counted in stats: warned about, or raised if nothing else ran
        finally:
            stats.add(sdp)

    worst, certs_all = 0, []
    for group in groups(loops, sigma):
        if seg is None:
            c = attempt(group, 1)  # most modes need no gap at all
            if c is not None:
                worst = max(worst, 1)
                certs_all += c
                continue
            # tested above, not certified: gallop from 1 with trials max(2, g_query), 2·hi, …
            found = _gallop_sigma0(attempt, group, max(2, g_query), max_gap)
        else:
            found = _gallop(attempt, group, g_floor, max_gap)
        if found is None:
            return None, []
        lo, hi, c = found
        hi, c = _bisect_gap(attempt, group, lo, hi, c)
        worst = max(worst, hi)
        certs_all += c
    certs_all.sort(key=lambda ce: ce.block)
    return worst, certs_all


def _gallop_sigma0(attempt, group, first, max_gap):
    """σ = 0: trials ``first, 2·first, …`` (capped at ``max_gap``) above the failed gap 1."""
    hi = first
    c = attempt(group, hi)
    while c is None:
        if hi >= max_gap:
            return None
        hi = min(max_gap, 2 * hi)
        c = attempt(group, hi)
    return 1, hi, c


# ---------------------------------------------------------------------------- falsification
def _falsify_dwell_triggered(q: Query, a: int, g_hi: int):
    """Largest ``g < g_hi`` whose worst σ = 0 word still grows under the static trigger."""

    def found(g):
        w = search_dwell(q.loops, a, g, episodes=q.episodes, beam=q.beam, extra_gap=q.extra_gap)
        if w.rho <= 1.0:
            return None
        return q.realise("dwell", w, {"max_attack": a, "min_gap": g})

    return largest_found(found, g_hi)


def _falsify(q: Query, a: int, g_hi: int):
    """Falsified gap and (appended to ``q``) its counterexample."""
    if q.triggered:
        g_f, ce = _falsify_dwell_triggered(q, a, g_hi)
        if ce is not None:
            q.counterexamples.append(ce)
        q.notes.append(
            "sigma > 0: the falsified end is a simulated trajectory under the "
            "static trigger (replayable), not a spectral-radius proof"
        )
        return g_f
    g_f, word, _ = largest_falsified_gap(
        q.loops, a, g_hi, episodes=q.episodes, beam=q.beam, extra_gap=q.extra_gap
    )
    if word is not None:
        q.counterexamples.append(q.exact("dwell", word, {"max_attack": a, "min_gap": g_f}))
    return g_f


# ---------------------------------------------------------------------------- the bracket
def dwell_bracket(q: Query, klass: DwellTime) -> Bracket:
    """Both ends of the bracket for the dwell-time query ``klass``."""
    a, gq = klass.max_attack, klass.min_gap
    common = dict(lift=q.lift, solver=q.solver, max_gap=q.max_gap, segment=q.segment)
    t0 = time.perf_counter()
    g_floor = 0
    if q.triggered:  # g_c(σ) >= g_c(0): start the σ > 0 search where σ = 0 stops
        g0, _ = _certify_dwell(q.loops, a, gq, sigma=0.0, stats=q.stats, **common)
        g_floor = q.max_gap if g0 is None else g0 - 1
    g_c, certs = _certify_dwell(
        q.loops, a, gq, sigma=q.sigma, stats=q.stats, g_floor=g_floor, **common
    )
    q.timings["certificate"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    g_f = _falsify(q, a, (q.max_gap + 1) if g_c is None else g_c)
    q.timings["search"] = time.perf_counter() - t0
    if g_c is not None and gq >= g_c:
        status = "certified"
    elif g_f is not None and gq <= g_f:
        status = "falsified"
    else:
        status = "open"
    if g_c is None:
        q.notes.append(f"no certificate of D({a}, g) for g <= max_gap = {q.max_gap}")
    return Bracket(
        certified=None if g_c is None else a / (a + g_c),
        falsified=None if g_f is None else a / (a + g_f),
        certified_class=None if g_c is None else {"max_attack": a, "min_gap": g_c},
        falsified_class=None if g_f is None else {"max_attack": a, "min_gap": g_f},
        status=status,
        query=klass.to_dict(),
        query_budget=klass.fraction,
        certificates=certs,
    )
