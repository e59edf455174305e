"""The topology search constrained to r-robust topologies (``search_topologies(min_robustness=r)``).

The exact branch and bound accepts only link sets whose exact r-robustness
(:func:`platoon_design.robustness.r_robustness`) is at least ``r``, after the unconstrained
optimum; robust incumbents (greedy link additions) set its first threshold.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .._checks import check_int
from ..errors import NotSupportedError, ResourceLimitError
from ..robustness import MAX_NODES as _ROBUST_MAX_NODES
from ..robustness import r_robustness
from ..topology import Topology
from ._branch_bound import _BranchAndBound
from ._candidates import _candidate, _candidate_from_key, _key_of
from ._heuristics import LinkSpace
from .results import (
    TopologyCandidate,
)


def _check_min_robustness(min_robustness, n: int, method: str) -> int:
    """``min_robustness`` checked: 1 when ``None``; above 1 only where it can be certified."""
    if min_robustness is None:
        return 1
    r = check_int("min_robustness", min_robustness, low=1)
    if r <= 1:
        return r  # every topology is 1-robust (the leader reaches every follower)
    if n + 1 > _ROBUST_MAX_NODES:
        raise ResourceLimitError(
            f"min_robustness={r}: r-robustness is computed exactly only for N + 1 <= "
            f"{_ROBUST_MAX_NODES} nodes (2^(N+1) node sets); N + 1 = {n + 1}"
        )
    if method != "exact":
        raise NotSupportedError(
            f"min_robustness={r} needs method='exact' (the heuristic search does not aim at "
            "robustness; method='auto' is exact for n <= 14 with at most 44 candidate links)"
        )
    return r


def _robust_search(
    space: LinkSpace, cands, min_r: int, *, top, deadline, list_time_limit, prog, lb
):
    """The exact search restricted to ``min_r``-robust topologies (the branch and bound records
    only link sets whose exact r-robustness is at least ``min_r``; a minimum degree below
    ``min_r`` rejects a set at once), after the unconstrained optimum (phase 1 alone).

    Returns ``(candidates, nodes, complete, timed_out, unconstrained optimum λ_max)``.
    """
    bb = _BranchAndBound(space, mode="top", top=1, deadline=deadline, progress=prog, lb=lb)
    for c in cands:
        bb.record(_key_of(space, c), c.lambda_min, c.lambda_max)
    bb.run()
    nodes = bb.nodes
    if bb.timed_out or not bb.best:
        return [], nodes, False, True, math.nan
    unconstrained = bb.best[0][0]
    links = space.links
    n = space.n

    def robust(key) -> bool:
        sel = [links[e] for e in key]
        deg = np.bincount(np.asarray(sel, dtype=np.int64).ravel(), minlength=n + 1)
        if deg.min() < min_r:  # the pair ({i}, rest): r ≤ the degree of i
            return False
        topo = Topology._trusted(n, tuple(sel), (1.0,) * len(sel))
        return r_robustness(topo) >= min_r

    found = _robust_incumbents(space, cands, robust)
    out = {}
    for phase_top, budget in ((1, None), (top, list_time_limit)):
        now = time.perf_counter()
        d = deadline if budget is None else min(deadline, now + budget)
        bb = _BranchAndBound(
            space,
            mode="top",
            top=phase_top,
            deadline=d,
            progress=prog,
            lb=-math.inf,
            accept=robust,
            min_degree=min_r,
        )
        for c in cands + found:
            bb.record(_key_of(space, c), c.lambda_min, c.lambda_max)
        bb.run()
        nodes += bb.nodes
        found = [_candidate_from_key(space, k[3]) for k in bb.best]
        out[phase_top] = (found, not bb.timed_out)
        if bb.timed_out or top == 1:
            break
    found, complete = out[max(out)]
    proven = out[1][1]
    timed_out = not complete
    return found, nodes, proven and complete, timed_out, unconstrained


def _robust_incumbents(space: LinkSpace, cands, robust) -> list[TopologyCandidate]:
    """Robust incumbents for the constrained branch and bound: each seed (the heuristic's
    candidates) with links added greedily (the admissible link of least ``λ_max``, low-degree
    ends first) until it is robust; the threshold they set prunes the search."""
    out = []
    for c in cands[:3]:
        x = np.zeros(space.E, dtype=bool)
        x[list(_key_of(space, c))] = True
        while True:
            key = tuple(np.flatnonzero(x).tolist())
            if robust(key):
                out.append(_candidate(space, x))
                break
            deg = space.degrees(x)
            ok = np.flatnonzero(space.can_add(x, deg))
            if ok.size == 0:
                break
            low = ok[np.minimum(deg[space.a[ok]], deg[space.b[ok]]) == deg.min()]
            best, best_l = None, math.inf
            for e in low if low.size else ok:  # one link per step: at most E evaluations
                x[e] = True
                lmax = space.extremes(x)[1]
                x[e] = False
                if lmax < best_l:
                    best, best_l = e, lmax
            x[best] = True
    return out
