r"""Topology search: the admissible topologies with the smallest ``λ_max(H)``, ranked, with a
certified lower bound (the trade-off front of Remark 5 is in :mod:`.pareto`).

Conventions
-----------
* Links have unit weight; vehicles are labelled in platoon order (``0`` = leader); the
  limits are a :class:`~platoon_design.mitigation.limits.BandwidthLimits`.
* Candidates are ranked by ``λ_max`` (smaller first), ties (within ``1e-9``) by larger
  ``λ_min``, then by fewer links.
* ``lambda_min_floor`` ``f`` restricts the search to topologies with ``λ_min(H) ≥ f``.

Exact search (``method="exact"``): the branch and bound of
:mod:`~platoon_design.mitigation._branch_bound` (monotone eigenvalue bounds, component
structure while the threshold is below 4, ties against the list), seeded with the
structured constructions and local-search results. It runs in two phases: phase 1 proves
the optimum (``top = 1``) and stops at once when the best candidate meets the certified lower
bound of :mod:`~platoon_design.mitigation.bounds`; phase 2 completes the exact ranked list of
``top`` candidates within ``list_time_limit``. A finished phase 1 is a proof
(``proven_optimal``); a finished phase 2 makes the list exactly the ``top`` best
(``complete``).

Heuristic search (``method="heuristic"``, the default for large platoons): the structured
constructions (``k`` balanced paths pinned at their ends, which are optimal when the limits
allow them) repaired to the limits and improved by local search
(:mod:`~platoon_design.mitigation._heuristics`), with a certified lower bound — the larger of
the structural eigenvalue bound and the SDP relaxation's dual bound — and the resulting gap.
``proven_optimal`` is ``True`` only when the gap is zero.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable

import numpy as np

from .._checks import check_choice, check_int, check_real, check_type
from .._choices import SEARCH_METHODS as METHODS
from ..errors import InfeasibleLimitsError
from ..topology import Topology
from . import bounds as _bounds
from ._branch_bound import _BranchAndBound
from ._candidates import _candidate, _candidate_from_key, _is_definite, _key_of
from ._heuristics import LinkSpace, LocalSearch, seeds
from ._local_bound import local_lower_bound
from ._robust import _check_min_robustness, _robust_search
from .limits import BandwidthLimits, check_search_size
from .relaxation import sdp_relaxation
from .results import (
    ParetoFront,
    SearchProgress,
    TopologyCandidate,
    TopologySearchResult,
    rank_key,
)

__all__ = [
    "ParetoFront",
    "SearchProgress",
    "TopologyCandidate",
    "TopologySearchResult",
    "multi_path",
    "search_topologies",
]


_TOL = 1e-9
#: Seconds a search runs before ``progress`` is first called.
_PROGRESS_DELAY = 1.0
#: ``method="auto"`` uses the exact search up to this many followers.
_AUTO_EXACT_N = 14
#: ... and up to this many candidate links.
_AUTO_EXACT_LINKS = 44


# ----------------------------------------------------------------------------- helpers
def multi_path(n: int, k: int) -> Topology:
    """``k`` balanced paths pinned at their ends: path ``j`` is ``0 – j – j+k – j+2k – …``.

    Needs a communication range of at least ``k``. ``λ_max = 2 + 2cos(2π/(2m+1))`` with
    ``m = ⌈n/k⌉``, the optimum whenever at most ``k`` followers can be pinned (see
    :func:`~platoon_design.mitigation.bounds.structural_lower_bound`).

    Parameters
    ----------
    n : int
        Number of followers.
    k : int
        Number of paths, ``1 ≤ k ≤ n``.

    Returns
    -------
    Topology

    Examples
    --------
    >>> t = multi_path(6, 3)
    >>> t.links
    ((0, 1), (0, 2), (0, 3), (1, 4), (2, 5), (3, 6))
    >>> round(t.lambda_max, 6)
    2.618034
    """
    n = check_int("n", n, low=1)
    k = check_int("k", k, low=1, high=n)
    links = [(0, j) for j in range(1, k + 1)] + [(v, v + k) for v in range(1, n - k + 1)]
    return Topology.from_edges(n, links)


# ----------------------------------------------------------------------------- progress
class _Progress:
    """Calls the user's callback (or prints to stderr) at most once per second, and only
    once the search has run for a second."""

    def __init__(self, progress, t0: float):
        if progress is None or progress is False:
            self.cb = None
        elif progress is True:
            self.cb = _print_progress
        elif callable(progress):
            self.cb = progress
        else:
            raise TypeError(
                f"progress must be None, a bool or a callable, got {type(progress).__name__}"
            )
        self.t0 = t0
        self.next = t0 + _PROGRESS_DELAY
        self.printed = False

    def __call__(self, phase, nodes, best, lb, *, final: bool = False, points=None):
        if self.cb is None:
            return
        now = time.perf_counter()
        if now >= self.next or (final and self.printed):
            self.next = now + 1.0
            self.printed = True
            self.cb(SearchProgress(phase, nodes, best, lb, now - self.t0, points))


def _print_progress(p: SearchProgress) -> None:
    tail = (
        f"front points {p.points}"
        if p.points is not None
        else (
            "best λmax "
            + (f"{p.best_lambda_max:.6f}" if math.isfinite(p.best_lambda_max) else "—")
            + f"  bound {p.lower_bound:.6f}"
        )
    )
    print(
        f"  [{p.phase}] {p.elapsed:6.1f} s  nodes {p.nodes:>9,d}  {tail}",
        file=sys.stderr,
        flush=True,
    )


def _candidates(
    space: LinkSpace, pool, deadline: float, known: dict | None = None
) -> list[TopologyCandidate]:
    """Candidates of the ranked ``pool``, the first always, the others until the deadline."""
    out = []
    known = known or {}
    for x in pool:
        if out and time.perf_counter() > deadline:
            break
        out.append(_candidate(space, x, known.get(x.tobytes())))
    return out


def _recheck_seconds(space: LinkSpace) -> float:
    """Seconds to keep for the end of a search beyond ``N = 400``: the local search may overrun
    its deadline by one evaluation of a link set (about 84 banded Cholesky factorisations,
    two bisections) and the first candidate's re-check needs about 48 more (one is timed
    here), plus its link tuples."""
    if space.n <= 400:
        return 0.0
    ab = space.band(np.ones(space.E, dtype=bool))
    t0 = time.perf_counter()
    _is_definite(ab, 0.0, upper=False)
    return 130 * (time.perf_counter() - t0) + 1e-6 * space.E


def _sdp_seconds(n: int, limits: BandwidthLimits) -> float:
    """Rough seconds of the SDP relaxation (about 3 s at N = 1000 with range 3, linear in
    ``N`` and quadratic in the range)."""
    return 3.0 * (n / 1000.0) * (min(limits.comm_range, n) / 3.0) ** 2


def _heuristic_budget(n: int) -> float:
    """Seconds the local search may use when no ``time_limit`` is given: ``2 + n/100``, at
    most 15."""
    return min(15.0, 2.0 + n / 100.0)


def _setup(n, limits, lambda_min_floor, method, time_limit):
    n = check_int("n", n, low=1)
    check_type("limits", limits, BandwidthLimits)
    floor = check_real("lambda_min_floor", lambda_min_floor, low=0.0, allow_none=True)
    if floor == 0.0:
        floor = None
    method = check_choice("method", method, METHODS)
    time_limit = check_real("time_limit", time_limit, low=0.0, low_open=True, allow_none=True)
    check_search_size(n, limits)
    links = limits.check_feasible(n)
    space = LinkSpace(n, links, limits, floor)
    if floor is not None:
        full = np.ones(space.E, dtype=bool)
        lmin_full = space.extremes(full)[0]
        if lmin_full < floor - _TOL:
            raise InfeasibleLimitsError(
                f"lambda_min_floor={floor:.6g} is unreachable: even with every admissible link "
                f"λ_min(H) = {lmin_full:.6g}, and λ_min only grows with links",
                condition="lambda_min_floor",
                details={"floor": floor, "lambda_min_all_links": lmin_full},
            )
    if method == "auto":
        method = "exact" if n <= _AUTO_EXACT_N and space.E <= _AUTO_EXACT_LINKS else "heuristic"
    return n, floor, method, time_limit, space


def _heuristic_pool(
    space: LinkSpace,
    deadline: float,
    keep: int,
    prog=None,
    lb=0.0,
    kicks: bool = True,
    known: dict | None = None,
) -> list[np.ndarray]:
    """Structured seeds repaired and improved by local search; when ``keep > 1`` also the
    admissible one-link additions and removals of the best one (incumbents for the list).

    ``known`` (optional) receives ``x.tobytes() → (λ_min, λ_max)`` of the returned sets."""
    pool: dict[bytes, tuple[float, float, np.ndarray]] = {}

    def tick(current: float) -> None:
        # ``current``: λmax of the admissible link set being improved (inf while repairing)
        if prog is not None:
            best = min(min((v[0] for v in pool.values()), default=math.inf), current)
            prog("heuristic", space.evals, best, lb)

    ls = LocalSearch(space, deadline, tick=tick, kicks=kicks, target=lb)
    k_eff = space.limits.effective_fanout(space.n)
    proven = False
    for x0 in seeds(space, k_eff):
        if time.perf_counter() > deadline and pool:
            break
        # once a seed meets the certified bound the others are only alternatives: repair
        # them, do not polish them
        x = ls.run(x0, improve=not proven)
        if x is None:
            continue
        lmin, lmax = space.extremes(x)
        pool[x.tobytes()] = (lmax, -lmin, x)
        if lmax <= lb + 1e-8 * (1.0 + abs(lb)):
            proven = True
            if keep == 1:
                break  # nothing to gain from other seeds
    ranked = sorted(pool.values(), key=lambda t: (round(t[0], 9), round(t[1], 9), int(t[2].sum())))
    if keep > 1 and ranked and space.n <= 400:
        x = ranked[0][2]
        deg = space.degrees(x)
        for e in np.flatnonzero(space.can_add(x, deg))[: 4 * keep]:
            y = x.copy()
            y[e] = True
            lmin, lmax = space.extremes(y)
            if space.floor is None or lmin >= space.floor - 1e-9:
                pool[y.tobytes()] = (lmax, -lmin, y)
        for e in np.flatnonzero(x & ~space.required):
            y = x.copy()
            y[e] = False
            if space.feasible(y):
                lmin, lmax = space.extremes(y)
                pool[y.tobytes()] = (lmax, -lmin, y)
        ranked = sorted(
            pool.values(), key=lambda t: (round(t[0], 9), round(t[1], 9), int(t[2].sum()))
        )
    if known is not None:
        known.update({t[2].tobytes(): (-t[1], t[0]) for t in ranked[:keep]})
    return [t[2] for t in ranked[:keep]]


def search_topologies(
    n: int,
    limits: BandwidthLimits,
    *,
    lambda_min_floor: float | None = None,
    top: int = 10,
    method: str = "auto",
    time_limit: float | None = None,
    progress: bool | Callable[[SearchProgress], None] | None = None,
    list_time_limit: float | None = 10.0,
    sdp: str | bool = "auto",
    solver: str = "CLARABEL",
    min_robustness: int | None = None,
    local_bound: float | None = None,
) -> TopologySearchResult:
    """Admissible topologies with the smallest ``λ_max(H)``, with a certified lower bound.

    Parameters
    ----------
    n : int
        Number of followers.
    limits : BandwidthLimits
        Range, degree caps, fan-out, link count, forbidden and required links.
    lambda_min_floor : float, optional
        Only topologies with ``λ_min(H) ≥ lambda_min_floor`` (e.g. the consensus window (15)).
    top : int, default 10
        Number of candidates to return.
    method : {"auto", "exact", "heuristic"}
        ``"auto"``: exact for ``n ≤ 14`` with at most 44 candidate links, else heuristic.
    time_limit : float, optional
        Seconds for the search: the local search and the branch and bound look at the clock
        inside their loops and stop at it, returning their incumbents, not proven
        (``time_limit_reached``). The limit counts from the call, set-up included: the
        local search stops early enough for the first candidate's eigenvalue re-check
        (its cost is timed on one banded Cholesky factorisation), later candidates are
        re-checked only while time is left, and ``sdp="auto"`` skips the relaxation when its
        estimate (about 3 s at ``N = 1000``, range 3) does not fit. Not interruptible: the
        ``O(N)`` set-up and the repair of the first seed (together about 2 s at
        ``N = 10⁵``), so a limit below them is overrun by them.
    list_time_limit : float or None, default 10
        Exact search only. The optimum is proven first (phase 1, limited only by
        ``time_limit``); completing the exact ranked list of ``top`` candidates (phase 2)
        can be expensive when many topologies tie in ``λ_max`` (they differ only off the
        critical component), so it gets this budget in seconds (``None``: no budget).
        ``complete`` says whether the list is exactly the ``top`` best.
    progress : bool or callable, optional
        ``True`` prints a line to stderr every second once the search has run for a
        second; a callable receives a :class:`SearchProgress` at the same pace.
    sdp : {"auto", True, False}
        Compute the SDP relaxation bound: ``"auto"`` only when the result is not proven
        otherwise and the time limit is not spent. It runs after the search and cannot be
        interrupted (about 3 s for N = 1000 with range 3).
    solver : str, default "CLARABEL"
        Solver of the SDP relaxation.
    min_robustness : int, optional
        Only topologies whose leader-and-followers graph is ``r``-robust for
        ``r ≥ min_robustness`` (:mod:`platoon_design.robustness`; ``2F + 1`` tolerates ``F``
        malicious neighbours with W-MSR). ``1`` holds for every topology. Above 1 it needs
        the exact search and ``N + 1 ≤ 22`` (the exact r-robustness): the exact ranked list
        is grown (``4·top``, ×4 each round) until ``top`` of its candidates are robust
        enough or every admissible topology is listed; with the list complete the first
        robust candidate is the proven constrained optimum. ``robustness_cost`` is its
        ``λ_max`` minus the unconstrained optimum (``bounds["unconstrained"]``).
    local_bound : float, optional
        Seconds for the integer-aware lower bound under a ``lambda_min_floor``
        (:func:`~platoon_design.mitigation._local_bound.local_lower_bound`: a cutting-plane
        MILP over the 0/1 links whose HiGHS dual bound, never its incumbent, is valid for every
        topology meeting the floor); stored as ``bounds["local_milp"]`` and raising
        ``lower_bound`` where it is larger. ``None`` (default): not computed.

    Returns
    -------
    TopologySearchResult

    Raises
    ------
    InfeasibleLimitsError
        No admissible topology reaches every follower (with the reason), or the floor is
        unreachable.

    Examples
    --------
    >>> res = search_topologies(6, BandwidthLimits(3), top=3)
    >>> res.topology.links
    ((0, 1), (0, 2), (0, 3), (1, 4), (2, 5), (3, 6))
    >>> round(res.lambda_max, 6), res.proven_optimal, res.method
    (2.618034, True, 'exact')
    """
    t0 = time.perf_counter()
    top = check_int("top", top, low=1)
    list_time_limit = check_real(
        "list_time_limit", list_time_limit, low=0.0, low_open=True, allow_none=True
    )
    if sdp not in ("auto", True, False):
        raise ValueError(f"sdp must be 'auto', True or False, got {sdp!r}")
    local_bound = check_real("local_bound", local_bound, low=0.0, low_open=True, allow_none=True)
    n, floor, method, time_limit, space = _setup(n, limits, lambda_min_floor, method, time_limit)
    min_r = _check_min_robustness(min_robustness, n, method)
    deadline = math.inf if time_limit is None else t0 + time_limit
    prog = _Progress(progress, t0)
    bounds = {"structural": _bounds.structural_lower_bound(n, limits)}
    lb = bounds["structural"]
    # incumbents from the structured constructions and local search; with a time limit the
    # search stops early enough for the first candidate's re-check (timed, not guessed)
    reserve = 0.0 if time_limit is None else _recheck_seconds(space)
    heur_deadline = min(
        deadline - reserve, t0 + (5.0 if method == "exact" else _heuristic_budget(n))
    )
    # the exact search needs incumbents, not polished ones: no iterated kicks there
    known: dict = {}
    pool = _heuristic_pool(
        space, heur_deadline, keep=top, prog=prog, lb=lb, kicks=method != "exact", known=known
    )
    nodes, complete = space.evals, False
    # the local search stopped at the deadline (the re-check's reserve counts as reached)
    timed_out = time.perf_counter() > deadline - reserve
    cands: list[TopologyCandidate] = _candidates(space, pool, deadline - reserve, known)
    robust_cost = None
    if method == "exact" and min_r > 1:
        cands, nodes, complete, timed_out, unconstrained = _robust_search(
            space,
            cands,
            min_r,
            top=top,
            deadline=deadline,
            list_time_limit=list_time_limit,
            prog=prog,
            lb=lb,
        )
        bounds["unconstrained"] = unconstrained
        if cands:
            robust_cost = cands[0].lambda_max - unconstrained
        if complete and cands:  # the first robust one of an exact ranked list: the optimum
            bounds["exhaustive"] = cands[0].lambda_max - _TOL * (1 + cands[0].lambda_max)
            lb = max(lb, bounds["exhaustive"])
        elif complete:
            raise InfeasibleLimitsError(
                f"no admissible topology is {min_r}-robust (every admissible topology listed) "
                + _why_none(space),
                condition="min_robustness",
                details={"n": n, "limits": limits.to_dict(), "min_robustness": min_r},
            )
    elif method == "exact":
        cands, nodes, complete, timed_out, exhaustive = _exact_search(
            space,
            cands,
            top=top,
            deadline=deadline,
            list_time_limit=list_time_limit,
            prog=prog,
            lb=lb,
        )
        if exhaustive is not None:
            bounds["exhaustive"] = exhaustive
            lb = max(lb, exhaustive)
    if not cands and min_r > 1:
        raise InfeasibleLimitsError(
            f"no {min_r}-robust topology found before the time limit (not a proof of "
            "infeasibility) " + _why_none(space),
            condition="min_robustness",
            details={"n": n, "limits": limits.to_dict(), "min_robustness": min_r},
        )
    if not cands:
        raise InfeasibleLimitsError(
            "no admissible topology found (heuristic search, not a proof of infeasibility) "
            + _why_none(space),
            condition="heuristic search",
            details={"n": n, "limits": limits.to_dict(), "lambda_min_floor": floor},
        )
    uniq = {c.topology.links: c for c in cands}
    cands = sorted(uniq.values(), key=rank_key)
    best = cands[0].lambda_max
    proven = "exhaustive" in bounds or best <= lb + 1e-8 * (1 + best)
    if min_r > 1:  # the unconstrained bounds say nothing of the robust optimum
        proven = "exhaustive" in bounds
    # "auto" skips the relaxation when it would not end by the time limit (it cannot be
    # interrupted)
    late = time.perf_counter() + (0.0 if time_limit is None else _sdp_seconds(n, limits)) > deadline
    if (sdp is True) or (sdp == "auto" and not proven and not late and min_r <= 1):
        lb = _add_sdp_bound(bounds, lb, n, limits, floor, solver)
        proven = proven or best <= lb + 1e-8 * (1 + best)
    if local_bound is not None and floor is not None and not proven and min_r <= 1:
        bounds["local_milp"] = local_lower_bound(
            n, limits, lambda_min_floor=floor, time_limit=local_bound
        ).value
        lb = max(lb, bounds["local_milp"])
        proven = best <= lb + 1e-8 * (1 + best)
    lb = min(lb, best)  # never above a feasible point (floating-point safety)
    prog("done", nodes, best, lb, final=True)
    return TopologySearchResult(
        n=n,
        limits=limits,
        lambda_min_floor=floor,
        candidates=tuple(cands[:top]),
        lower_bound=lb,
        bounds=bounds,
        method=method,
        nodes_explored=nodes,
        proven_optimal=bool(proven),
        complete=complete,
        num_candidate_links=space.E,
        elapsed=time.perf_counter() - t0,
        time_limit_reached=timed_out,
        min_robustness=min_robustness if min_robustness is None else min_r,
        robustness_cost=robust_cost,
    )


def _add_sdp_bound(bounds: dict, lb: float, n, limits, floor, solver) -> float:
    """Add the SDP relaxation's value and certified bound to ``bounds``; the new ``lb``."""
    rel = sdp_relaxation(n, limits, lambda_min_floor=floor, solver=solver)
    bounds["sdp_relaxation"] = rel.value
    if math.isfinite(rel.certified):
        bounds["sdp_certified"] = rel.certified
        lb = max(lb, rel.certified)
    return lb


def _exact_search(space: LinkSpace, cands, *, top, deadline, list_time_limit, prog, lb):
    """Both phases of the exact search (module docstring), seeded with ``cands``.

    Returns ``(candidates, nodes, complete, timed_out, exhaustive bound or None)``.
    """
    # phase 1: prove the optimum (top = 1); the structural bound may close it at once
    bb = _BranchAndBound(space, mode="top", top=1, deadline=deadline, progress=prog, lb=lb)
    for c in cands:
        bb.record(_key_of(space, c), c.lambda_min, c.lambda_max)
    bb.run()
    nodes = bb.nodes
    timed_out = bb.timed_out
    proven_phase1 = not timed_out
    if not bb.best and proven_phase1:
        raise InfeasibleLimitsError(
            "no admissible topology exists: the exhaustive search found none " + _why_none(space),
            condition="exhaustive search",
            details={
                "n": space.n,
                "limits": space.limits.to_dict(),
                "lambda_min_floor": space.floor,
            },
        )
    opt = [_candidate_from_key(space, k[3]) for k in bb.best]
    complete = proven_phase1 and top == 1
    if top > 1 and proven_phase1:
        # phase 2: the exact ranked list, within its own time budget
        now = time.perf_counter()
        d2 = deadline if list_time_limit is None else min(deadline, now + list_time_limit)
        bb2 = _BranchAndBound(space, mode="top", top=top, deadline=d2, progress=prog, lb=lb)
        for c in cands + opt:
            bb2.record(_key_of(space, c), c.lambda_min, c.lambda_max)
        bb2.run()
        nodes += bb2.nodes
        complete = not bb2.timed_out
        cands = [_candidate_from_key(space, k[3]) for k in bb2.best]
    else:
        cands = opt + cands
    exhaustive = None
    if proven_phase1:
        best_exact = opt[0].lambda_max
        exhaustive = best_exact - _TOL * (1 + best_exact)
    return cands, nodes, complete, timed_out, exhaustive


def _why_none(space: LinkSpace) -> str:
    lim = space.limits
    parts = []
    if lim.max_degree is not None:
        parts.append(f"max_degree={lim.max_degree}")
    if lim.max_links is not None:
        parts.append(f"max_links={lim.max_links}")
    if lim.leader_fanout is not None:
        parts.append(f"leader_fanout={lim.leader_fanout}")
    if lim.required_links:
        parts.append(f"required_links={list(lim.required_links)}")
    if lim.forbidden_links:
        parts.append(f"{len(lim.forbidden_links)} forbidden links")
    if space.floor is not None:
        parts.append(f"lambda_min_floor={space.floor:.6g}")
    return (
        "that reaches every follower within comm_range="
        + str(lim.comm_range)
        + (" under " + ", ".join(parts) if parts else "")
    )
