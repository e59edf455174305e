r"""The ``λ_min``–``λ_max`` trade-off front of admissible topologies (Remark 5 of the paper).

``points`` of a :class:`~platoon_design.mitigation.results.ParetoFront` are non-dominated:
sorted by increasing ``λ_max``, ``λ_min`` then increases strictly. The exact front comes from
the branch and bound of :mod:`~platoon_design.mitigation._branch_bound` in ``"pareto"``
mode; the heuristic one from :func:`~platoon_design.mitigation.search.search_topologies` at
a sweep of ``λ_min`` floors.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from .._checks import check_int
from ..errors import InfeasibleLimitsError
from ._branch_bound import _BranchAndBound
from ._heuristics import LinkSpace
from .limits import BandwidthLimits
from .results import ParetoFront, SearchProgress, TopologyCandidate
from .search import _candidate, _heuristic_pool, _Progress, _setup, search_topologies

__all__ = ["pareto_topologies"]

_TOL = 1e-9


def pareto_topologies(
    n: int,
    limits: BandwidthLimits,
    *,
    lambda_min_floor: float | None = None,
    method: str = "auto",
    points: int = 12,
    time_limit: float | None = None,
    progress: bool | Callable[[SearchProgress], None] | None = None,
) -> ParetoFront:
    """The ``λ_min``–``λ_max`` trade-off front of admissible topologies (Remark 5).

    Parameters
    ----------
    n : int
    limits : BandwidthLimits
    lambda_min_floor : float, optional
        Only the part of the front with ``λ_min ≥ lambda_min_floor``.
    method : {"auto", "exact", "heuristic"}
        ``"exact"``: one branch and bound that keeps the non-dominated set and prunes a node
        when a front point has ``λ_max ≤`` its lower bound and ``λ_min ≥`` its upper bound;
        ``"heuristic"``: :func:`search_topologies` at ``points`` floors spread between the
        ``λ_min`` of the ``λ_max``-optimum and that of the densest admissible topology.
    points : int, default 12
        Number of floors of the heuristic sweep.
    time_limit : float, optional
    progress : bool or callable, optional

    Returns
    -------
    ParetoFront

    Examples
    --------
    >>> front = pareto_topologies(4, BandwidthLimits(2))
    >>> front.proven, round(front.points[0].lambda_max, 6)    # the λmax optimum comes first
    (True, 2.618034)
    >>> all(p.lambda_min < q.lambda_min for p, q in zip(front.points, front.points[1:]))
    True
    """
    t0 = time.perf_counter()
    points = check_int("points", points, low=2)
    n, floor, method, time_limit, space = _setup(n, limits, lambda_min_floor, method, time_limit)
    deadline = math.inf if time_limit is None else t0 + time_limit
    prog = _Progress(progress, t0)
    if method == "exact":
        return _exact_front(space, t0, deadline, prog)
    return _heuristic_front(space, floor, points, t0, time_limit, deadline, prog)


def _exact_front(space: LinkSpace, t0: float, deadline: float, prog) -> ParetoFront:
    """One branch and bound keeping the non-dominated set, seeded by local search."""
    pool = _heuristic_pool(space, min(deadline, t0 + 5.0), keep=4, kicks=False)
    bb = _BranchAndBound(space, mode="pareto", top=1, deadline=deadline, progress=prog, lb=0.0)
    for x in pool:
        lmin, lmax = space.extremes(x)
        bb.record(tuple(int(e) for e in np.flatnonzero(x)), lmin, lmax)
    bb.run()
    pts = [
        _candidate(space, np.isin(np.arange(space.E), np.asarray(p[2], dtype=np.int64)))
        for p in bb.front
    ]
    best = pts[0].lambda_max if pts else math.inf
    prog("done", bb.nodes, best, 0.0, final=True, points=len(pts))
    return ParetoFront(
        space.n,
        space.limits,
        _nondominated(pts),
        "exact",
        not bb.timed_out,
        bb.nodes,
        time.perf_counter() - t0,
        bb.timed_out,
    )


def _heuristic_front(
    space: LinkSpace, floor, points, t0, time_limit, deadline, prog
) -> ParetoFront:
    """:func:`search_topologies` (heuristic) at ``points`` floors between the ``λ_min`` of the
    ``λ_max``-optimum and that of the densest admissible topology."""
    n, limits = space.n, space.limits

    def at_floor(f):
        left = None if time_limit is None else max(1e-3, deadline - time.perf_counter())
        return search_topologies(
            n, limits, lambda_min_floor=f, top=1, method="heuristic", sdp=False, time_limit=left
        )

    first = at_floor(floor)
    lo = first.lambda_min
    hi = space.extremes(np.ones(space.E, dtype=bool))[0]
    pts = list(first.candidates)
    evals = first.nodes_explored
    timed_out = False
    for f in np.linspace(lo, hi, points)[1:]:
        if time.perf_counter() > deadline:
            timed_out = True
            break
        prog("pareto", evals, pts[0].lambda_max, 0.0, points=len(pts))
        try:
            res = at_floor(float(f))
        except InfeasibleLimitsError:
            continue
        evals += res.nodes_explored
        pts.append(res.best)
    prog("done", evals, pts[0].lambda_max, 0.0, final=True, points=len(pts))
    return ParetoFront(
        n,
        limits,
        _nondominated(pts),
        "heuristic",
        False,
        evals,
        time.perf_counter() - t0,
        timed_out,
    )


def _nondominated(pts: list[TopologyCandidate]) -> tuple[TopologyCandidate, ...]:
    pts = sorted(pts, key=lambda c: (c.lambda_max, -c.lambda_min, c.num_links))
    out: list[TopologyCandidate] = []
    for c in pts:
        if out and c.lambda_min <= out[-1].lambda_min + _TOL:
            continue
        if out and c.lambda_max <= out[-1].lambda_max + _TOL:
            out[-1] = c  # same λmax, larger λmin
            continue
        out.append(c)
    return tuple(out)
