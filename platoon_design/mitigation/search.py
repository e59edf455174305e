r"""Topology search: the admissible topology with the smallest ``λ_max(H)``, and the
``λ_min``–``λ_max`` trade-off front (Remark 5 of the paper).

Conventions
-----------
* Links have unit weight; vehicles are labelled in platoon order (``0`` = leader); the
  limits are a :class:`~platoon_design.mitigation.limits.BandwidthLimits`.
* Candidates are ranked by ``λ_max`` (smaller first), ties (within ``1e-9``) by larger
  ``λ_min``, then by fewer links.
* ``lambda_min_floor`` ``f`` restricts the search to topologies with ``λ_min(H) ≥ f``.

Exact search (``method="exact"``): depth-first branch and bound that decides the links of
one vehicle to the vehicles ahead of it (and its pin) at a time, in platoon order. Because
adding a link adds a PSD term to ``H``, every eigenvalue is monotone in the link set, so

* ``λ_max`` of the links decided so far bounds ``λ_max`` of every completion from below
  (children are evaluated as one batched eigenvalue call and visited best first);
* ``λ_min`` of *decided links + every link still possible* bounds ``λ_min`` of every
  completion from above (prunes against the floor, and against the Pareto front);
* a follower component of decided vehicles without a pin, none of whose vehicles can still
  get a link (every partner within range is decided, or it is at its degree cap), can never
  be reached: the node is dropped; caps and the link count are checked as well;
* while the pruning threshold ``τ`` is below 4, every completion that can still enter the
  list has all follower degrees ``≤ 2`` (a follower with three follower neighbours has
  ``λ_max ≥ 4``), so its follower components are paths or cycles, each holding a pin, and a
  component of ``ℓ`` vehicles has ``λ_max ≥ β(ℓ)`` (fact 3 of
  :mod:`~platoon_design.mitigation.bounds`): component sizes are capped, the remaining
  vehicles must fit into the pinned components, and an unpinned fragment must still be able
  to reach a pin through undecided vehicles;
* with ``top > 1``, a node whose completions can at best tie the ``top``-th ``λ_max`` but
  cannot reach its ``λ_min`` is dropped.

Children are visited connected-first (a vehicle linked to the vehicles ahead before one left
alone), then by ``λ_max``; this reaches complete topologies at once, so the search needs no
incumbent. It is seeded anyway with the structured constructions and local-search results.
It runs in two phases: phase 1 proves the optimum (``top = 1``) and stops at once when the
best candidate meets the certified lower bound of :mod:`~platoon_design.mitigation.bounds`;
phase 2 completes the exact ranked list of ``top`` candidates within ``list_time_limit``.
A finished phase 1 is a proof (``proven_optimal``); a finished phase 2 makes the list exactly
the ``top`` best (``complete``).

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
from dataclasses import dataclass

import numpy as np

from .._checks import check_choice, check_int, check_real, check_type
from ..errors import InfeasibleLimitsError
from ..topology import Topology
from . import bounds as _bounds
from ._heuristics import LinkSpace, LocalSearch, seeds
from .limits import BandwidthLimits

__all__ = [
    "ParetoFront",
    "SearchProgress",
    "TopologyCandidate",
    "TopologySearchResult",
    "multi_path",
    "pareto_topologies",
    "search_topologies",
]

_TOL = 1e-9
#: Seconds a search runs before ``progress`` is first called.
_PROGRESS_DELAY = 1.0
#: Largest number of link choices per vehicle (back-links and pin) of the exact search.
_MAX_OPTIONS = 14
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


def _rank_key(c: TopologyCandidate):
    return (round(c.lambda_max, 9), -round(c.lambda_min, 9), c.num_links, c.topology.links)


@dataclass(frozen=True, eq=False)
class TopologyCandidate:
    """One admissible topology with its extreme eigenvalues.

    Attributes
    ----------
    topology : Topology
    lambda_min, lambda_max : float
        Extreme eigenvalues of ``H`` (numpy/LAPACK, re-computed from the topology).
    """

    topology: Topology
    lambda_min: float
    lambda_max: float

    @property
    def links(self) -> tuple[tuple[int, int], ...]:
        return self.topology.links

    @property
    def num_links(self) -> int:
        return self.topology.num_links

    def __repr__(self) -> str:
        return (
            f"TopologyCandidate(lambda_max={self.lambda_max:.6g}, lambda_min={self.lambda_min:.6g}, "
            f"links={self.num_links}, pins={list(self.topology.pins)})"
        )

    def to_dict(self) -> dict:
        return {
            "topology": self.topology.to_dict(),
            "lambda_min": self.lambda_min,
            "lambda_max": self.lambda_max,
        }

    @classmethod
    def from_dict(cls, data: dict) -> TopologyCandidate:
        return cls(
            Topology.from_dict(data["topology"]), float(data["lambda_min"]), float(data["lambda_max"])
        )


@dataclass(frozen=True)
class SearchProgress:
    """Snapshot passed to a ``progress`` callback (about once per second)."""

    phase: str
    nodes: int
    best_lambda_max: float
    lower_bound: float
    elapsed: float
    points: int | None = None


@dataclass(frozen=True, eq=False)
class TopologySearchResult:
    """Result of :func:`search_topologies`.

    Attributes
    ----------
    candidates : tuple of TopologyCandidate
        Best first (see the ranking in the module docstring).
    lower_bound : float
        Certified lower bound on the optimal ``λ_max`` (the optimum itself, within ``1e-9``,
        when the exact search finished).
    bounds : dict
        Every bound computed (``structural``, ``sdp_relaxation`` (solver value, not a
        certificate), ``sdp_certified``, ``exhaustive``).
    method : str
        ``"exact"`` or ``"heuristic"``.
    nodes_explored : int
        Branch-and-bound nodes expanded (exact) or link sets evaluated (heuristic).
    proven_optimal : bool
        The first candidate is optimal (exact search finished, or gap zero).
    complete : bool
        The exact search finished: the list is exactly the ``top`` best topologies.
    num_candidate_links : int
        Size of the admissible link set; the search space has ``2**num_candidate_links``
        link sets.
    """

    n: int
    limits: BandwidthLimits
    lambda_min_floor: float | None
    candidates: tuple[TopologyCandidate, ...]
    lower_bound: float
    bounds: dict
    method: str
    nodes_explored: int
    proven_optimal: bool
    complete: bool
    num_candidate_links: int
    elapsed: float
    time_limit_reached: bool = False

    @property
    def best(self) -> TopologyCandidate:
        return self.candidates[0]

    @property
    def topology(self) -> Topology:
        return self.candidates[0].topology

    @property
    def lambda_max(self) -> float:
        return self.candidates[0].lambda_max

    @property
    def lambda_min(self) -> float:
        return self.candidates[0].lambda_min

    @property
    def gap(self) -> float:
        """``λ_max`` of the best candidate minus the certified lower bound (``≥`` the true gap)."""
        return max(0.0, self.lambda_max - self.lower_bound)

    @property
    def relative_gap(self) -> float:
        return self.gap / self.lambda_max

    def __repr__(self) -> str:
        return (
            f"TopologySearchResult(n={self.n}, method={self.method!r}, lambda_max={self.lambda_max:.6g}, "
            f"lower_bound={self.lower_bound:.6g}, gap={self.gap:.3g}, proven_optimal={self.proven_optimal}, "
            f"candidates={len(self.candidates)}, nodes={self.nodes_explored}, elapsed={self.elapsed:.3g}s)"
        )

    def to_dict(self) -> dict:
        return {
            "n": self.n,
            "limits": self.limits.to_dict(),
            "lambda_min_floor": self.lambda_min_floor,
            "candidates": [c.to_dict() for c in self.candidates],
            "lower_bound": self.lower_bound,
            "bounds": dict(self.bounds),
            "method": self.method,
            "nodes_explored": self.nodes_explored,
            "proven_optimal": self.proven_optimal,
            "complete": self.complete,
            "num_candidate_links": self.num_candidate_links,
            "elapsed": self.elapsed,
            "time_limit_reached": self.time_limit_reached,
        }

    @classmethod
    def from_dict(cls, data: dict) -> TopologySearchResult:
        return cls(
            n=int(data["n"]),
            limits=BandwidthLimits.from_dict(data["limits"]),
            lambda_min_floor=data.get("lambda_min_floor"),
            candidates=tuple(TopologyCandidate.from_dict(c) for c in data["candidates"]),
            lower_bound=float(data["lower_bound"]),
            bounds=dict(data["bounds"]),
            method=data["method"],
            nodes_explored=int(data["nodes_explored"]),
            proven_optimal=bool(data["proven_optimal"]),
            complete=bool(data["complete"]),
            num_candidate_links=int(data["num_candidate_links"]),
            elapsed=float(data["elapsed"]),
            time_limit_reached=bool(data.get("time_limit_reached", False)),
        )


@dataclass(frozen=True, eq=False)
class ParetoFront:
    """Result of :func:`pareto_topologies`: non-dominated ``(λ_max, λ_min)`` topologies.

    ``points`` are sorted by increasing ``λ_max``; ``λ_min`` then increases strictly. With
    ``proven=True`` (exact search finished) no admissible topology has a larger ``λ_min``
    at the same or smaller ``λ_max`` than any point, up to ``1e-9``.
    """

    n: int
    limits: BandwidthLimits
    points: tuple[TopologyCandidate, ...]
    method: str
    proven: bool
    nodes_explored: int
    elapsed: float
    time_limit_reached: bool = False

    def __repr__(self) -> str:
        return (
            f"ParetoFront(n={self.n}, points={len(self.points)}, method={self.method!r}, "
            f"proven={self.proven}, elapsed={self.elapsed:.3g}s)"
        )

    def to_dict(self) -> dict:
        return {
            "n": self.n,
            "limits": self.limits.to_dict(),
            "points": [p.to_dict() for p in self.points],
            "method": self.method,
            "proven": self.proven,
            "nodes_explored": self.nodes_explored,
            "elapsed": self.elapsed,
            "time_limit_reached": self.time_limit_reached,
        }

    @classmethod
    def from_dict(cls, data: dict) -> ParetoFront:
        return cls(
            n=int(data["n"]),
            limits=BandwidthLimits.from_dict(data["limits"]),
            points=tuple(TopologyCandidate.from_dict(p) for p in data["points"]),
            method=data["method"],
            proven=bool(data["proven"]),
            nodes_explored=int(data["nodes_explored"]),
            elapsed=float(data["elapsed"]),
            time_limit_reached=bool(data.get("time_limit_reached", False)),
        )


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
            raise TypeError(f"progress must be None, a bool or a callable, got {type(progress).__name__}")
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
            "best λmax " + (f"{p.best_lambda_max:.6f}" if math.isfinite(p.best_lambda_max) else "—")
            + f"  bound {p.lower_bound:.6f}"
        )
    )
    print(f"  [{p.phase}] {p.elapsed:6.1f} s  nodes {p.nodes:>9,d}  {tail}", file=sys.stderr, flush=True)


# ----------------------------------------------------------------------------- branch and bound
class _BranchAndBound:
    """Depth-first branch and bound over vehicles in platoon order (see module docstring)."""

    def __init__(self, space: LinkSpace, *, mode: str, top: int, deadline: float, progress, lb: float):
        s = self.s = space
        n = self.n = s.n
        self.mode = mode
        self.top = top
        self.deadline = deadline
        self.progress = progress
        self.lb = lb
        self.floor = s.floor
        self.nodes = 0
        self.timed_out = False
        self.found: dict[tuple, tuple[float, float, int]] = {}
        self.best: list[tuple] = []  # sorted keys (λmax, -λmin, nlinks, links)
        self.front: list[tuple[float, float, tuple]] = []
        self.cap = s.cap
        self.fanout = s.fanout
        self.max_links = s.max_links
        r = s.limits.comm_range
        self.r = r
        # options of vehicle v: candidate links (j, v) with j < v
        self.opts: list[list[int]] = [[] for _ in range(n + 1)]
        for e in range(s.E):
            self.opts[int(s.b[e])].append(e)
        # last admissible partner ahead of each vehicle (for the dead-component test)
        self.last_partner = np.zeros(n + 1, dtype=np.int64)
        for e in range(s.E):
            a, b = int(s.a[e]), int(s.b[e])
            self.last_partner[a] = max(self.last_partner[a], b)
        # per vehicle: subsets of options (containing every required option); the H-term of
        # each option on the leading v×v block (a child's block is block + bits @ terms)
        most = max(len(o) for o in self.opts[1:])
        if most > _MAX_OPTIONS:
            raise ValueError(
                f"the exact search enumerates the 2^q link choices of each vehicle; here q = "
                f"{most} > {_MAX_OPTIONS} (comm_range {r}): use method='heuristic'"
            )
        self.subsets: list = [None] * (n + 1)
        for v in range(1, n + 1):
            opt = self.opts[v]
            q = len(opt)
            req_mask = sum(1 << t for t, e in enumerate(opt) if s.required[e])
            masks = np.array([m for m in range(1 << q) if m & req_mask == req_mask], dtype=np.int64)
            bits = ((masks[:, None] >> np.arange(q)[None, :]) & 1).astype(bool)
            partners = np.array([int(s.a[e]) for e in opt], dtype=np.int64)
            terms = np.zeros((q, v, v))
            for t, j in enumerate(partners):
                terms[t, v - 1, v - 1] = 1.0
                if j > 0:
                    terms[t, j - 1, j - 1] = 1.0
                    terms[t, j - 1, v - 1] = terms[t, v - 1, j - 1] = -1.0
            self.subsets[v] = (bits, partners, terms, bits.sum(axis=1), np.asarray(opt, dtype=np.int64))
        # H of every link that can still be added once vehicles 1..v are decided
        self.need_future = self.floor is not None or mode == "pareto" or top > 1
        if self.need_future:
            self.Hfut = np.zeros((n + 1, n, n))
            for e in range(s.E):
                x = np.zeros(s.E, dtype=bool)
                x[e] = True
                Me = s.dense(x)
                self.Hfut[: int(s.b[e])] += Me
        self.H = np.zeros((n, n))
        self.deg = np.zeros(n + 1, dtype=np.int64)
        self.chosen: list[int] = []
        # β(ℓ) of the structural bound for every component size (index 0 unused)
        self.beta = [0.0] + [_bounds._beta(ell) for ell in range(1, n + 1)]
        # number of followers after v that can still be pinned
        pinnable = [int(s.b[e]) for e in range(s.E) if s.pin[e]]
        self.pinnable_after = [sum(1 for p in pinnable if p > v) for v in range(n + 1)]

    # -------------------------------------------------------------- bookkeeping
    def threshold(self) -> float:
        if self.mode == "top":
            return self.best[self.top - 1][0] if len(self.best) >= self.top else math.inf
        return math.inf

    def record(self, x_links: tuple, lmin: float, lmax: float) -> None:
        if self.floor is not None and lmin < self.floor - _TOL:
            return
        if x_links in self.found:
            return
        self.found[x_links] = (lmin, lmax, len(x_links))
        if self.mode == "top":
            key = (lmax, -lmin, len(x_links), x_links)
            self.best.append(key)
            self.best.sort(key=lambda k: (round(k[0], 9), round(k[1], 9), k[2], k[3]))
            del self.best[self.top :]
        else:
            for lm, ln, _ in self.front:
                if lm <= lmax + _TOL and ln >= lmin - _TOL:
                    return
            self.front = [p for p in self.front if not (lmax <= p[0] + _TOL and lmin >= p[1] - _TOL)]
            self.front.append((lmax, lmin, x_links))
            self.front.sort()

    def dominated(self, lmax_lb: float, lmin_ub: float) -> bool:
        return any(lm <= lmax_lb + _TOL and ln >= lmin_ub - _TOL for lm, ln, _ in self.front)

    def tie_dominated(self, lmax_lb: float, lmin_ub: float) -> bool:
        """A node whose completions can at best tie the ``top``-th ``λ_max`` and cannot reach
        its ``λ_min`` cannot enter the list."""
        if len(self.best) < self.top:
            return False
        lm, neg_lmin = self.best[self.top - 1][0], self.best[self.top - 1][1]
        return lmax_lb >= lm - _TOL and lmin_ub < -neg_lmin - _TOL

    def done(self) -> bool:
        return (
            self.mode == "top" and self.top == 1 and bool(self.best)
            and self.best[0][0] <= self.lb + 1e-8 * (1.0 + abs(self.lb))
        )

    # -------------------------------------------------------------- search
    def run(self) -> None:
        n = self.n
        # follower components: union-find parent, size, "contains a pinned follower";
        # the roots of unpinned ("fragment") and pinned components are carried along
        parent = list(range(n + 1))
        size = [1] * (n + 1)
        pinned = [False] * (n + 1)
        self._expand(1, parent, size, pinned, frozenset(), frozenset(), 0, 0)

    @staticmethod
    def _find(parent, a):
        while parent[a] != a:
            a = parent[a]
        return a

    def _lmax_cap(self, tau: float) -> int:
        """Largest component size ``ℓ`` with ``β(ℓ) ≤ τ`` (case B of the structural bound)."""
        ell = 0
        while ell < self.n and self.beta[ell + 1] <= tau + _TOL:
            ell += 1
        return ell

    def _structure_ok(self, v, size, frags, proots, pins, tau) -> bool:
        """Pruning valid for completions with ``λ_max ≤ τ < 4``.

        Every such completion has all follower degrees ``≤ 2`` (a follower with three
        follower neighbours gives ``λ_max ≥ 4``), so its follower components are paths or
        cycles, each containing a pinned follower, and a component ``C`` has
        ``λ_max ≥ β(|C|)`` (module :mod:`~platoon_design.mitigation.bounds`, fact 3). Hence:
        components have at most ``ℓ`` vehicles; the ``N`` vehicles fit into the pinned
        components and those of the pins still possible; an unpinned fragment reaches a pin
        through at least one undecided vehicle (and, if that vehicle cannot be pinned, joins
        a pinned component); with no pin left, fragments need distinct undecided vehicles
        between them (prefix vehicles never link to each other again).
        """
        n = self.n
        ell = self._lmax_cap(tau)
        if ell == 0:
            return False
        future_pins = max(0, min(self.pinnable_after[v], self.fanout - pins))
        cap_room = future_pins * ell
        min_pinned = math.inf
        for c in proots:
            if size[c] > ell:
                return False
            cap_room += ell - size[c]
            min_pinned = min(min_pinned, size[c])
        need = n - v
        extra = 1 if future_pins > 0 else 1 + min_pinned
        for c in frags:
            sz = size[c]
            need += sz
            if sz + extra > ell:
                return False
        if need > cap_room:
            return False
        if future_pins == 0 and len(frags) > n - v:
            return False
        return True

    def _expand(self, v, parent, size, pinned, frags, proots, pins, nlinks) -> None:
        if self.timed_out or self.done():
            return
        self.nodes += 1
        if self.nodes % 256 == 0:
            now = time.perf_counter()
            if now > self.deadline:
                self.timed_out = True
                return
            if self.mode == "pareto":
                best = self.front[0][0] if self.front else math.inf
                self.progress("pareto", self.nodes, best, self.lb, points=len(self.front))
            else:
                best = self.best[0][0] if self.best else math.inf
                self.progress("exact", self.nodes, best, self.lb)
        n = self.n
        bits, partners, terms, sizes, opt = self.subsets[v]
        deg = self.deg
        pd = deg[partners] + 1
        over = np.where(partners == 0, pd > self.fanout, pd > self.cap)
        valid = ~(bits & over[None, :]).any(axis=1)
        valid &= sizes <= self.cap
        if self.max_links != math.inf:
            valid &= nlinks + sizes + (n - v) <= self.max_links
        idx = np.flatnonzero(valid)
        if idx.size == 0:
            return
        Hc = self.H[:v, :v][None, :, :] + np.tensordot(bits[idx].astype(float), terms, axes=1)
        lmax = np.linalg.eigvalsh(Hc)[:, -1]
        # best first, but a vehicle linked to the vehicles ahead before one left alone (it
        # reaches a first complete topology quickly even without an incumbent)
        order = np.lexsort((lmax, sizes[idx] == 0))
        window = [u for u in range(max(1, v - self.r + 1), v + 1)]
        find = self._find
        for oi in order:
            lm = float(lmax[oi])
            tau = self.threshold()
            if self.timed_out or self.done():
                return
            if lm > tau + _TOL:
                continue
            si = int(idx[oi])
            mask = bits[si]
            js = partners[mask].tolist()
            par, sz, pn = list(parent), list(size), list(pinned)
            fr, pr = set(frags), set(proots)
            for j in js:
                if j == 0:
                    pn[v] = True
                    continue
                rj = find(par, j)
                if rj != v:
                    par[rj] = v
                    sz[v] += sz[rj]
                    if pn[rj]:
                        pn[v] = True
                    fr.discard(rj)
                    pr.discard(rj)
            (pr if pn[v] else fr).add(v)
            k = int(sizes[si])
            new_pins = pins + (1 if 0 in js else 0)
            new_links = nlinks + k
            for j in js:
                deg[j] += 1
            deg[v] += k
            if v == n:
                ok = not fr
            else:
                ok = True
                if fr:
                    live = {find(par, u) for u in window if self.last_partner[u] > v and deg[u] < self.cap}
                    ok = fr <= live
                if ok and self.max_links != math.inf:
                    ok = new_links + len(fr) + (n - v) <= self.max_links
                if ok and self.mode == "top" and tau + _TOL < 4.0:
                    ok = self._structure_ok(v, sz, fr, pr, new_pins, tau)
            if ok:
                delta = np.tensordot(mask.astype(float), terms, axes=1)
                self.H[:v, :v] += delta
                sel = opt[mask].tolist()
                if v == n:
                    lmin = float(np.linalg.eigvalsh(self.H)[0])
                    self.record(tuple(sorted(self.chosen + sel)), lmin, lm)
                else:
                    prune = False
                    if self.need_future:
                        lmin_ub = float(np.linalg.eigvalsh(self.H + self.Hfut[v])[0])
                        if self.floor is not None and lmin_ub < self.floor - _TOL:
                            prune = True
                        elif self.mode == "pareto" and self.dominated(lm, lmin_ub):
                            prune = True
                        elif self.mode == "top" and self.tie_dominated(lm, lmin_ub):
                            prune = True
                    if not prune:
                        self.chosen.extend(sel)
                        self._expand(v + 1, par, sz, pn, frozenset(fr), frozenset(pr), new_pins, new_links)
                        del self.chosen[len(self.chosen) - len(sel) :]
                self.H[:v, :v] -= delta
            for j in js:
                deg[j] -= 1
            deg[v] -= k


# ----------------------------------------------------------------------------- front ends
def _candidate(space: LinkSpace, x: np.ndarray) -> TopologyCandidate:
    links = [space.links[e] for e in np.flatnonzero(x)]
    topo = Topology.from_edges(space.n, links)
    ev = topo.eigenvalues if space.n <= 400 else None
    if ev is not None:
        return TopologyCandidate(topo, float(ev[0]), float(ev[-1]))
    return TopologyCandidate(topo, topo.lambda_min, topo.lambda_max)


def _heuristic_budget(n: int) -> float:
    """Seconds the local search may use when no ``time_limit`` is given: ``2 + n/100``, at
    most 15."""
    return min(15.0, 2.0 + n / 100.0)


def _key_of(space: LinkSpace, c: TopologyCandidate) -> tuple:
    return tuple(sorted(space.index[p] for p in c.links))


def _candidate_from_key(space: LinkSpace, key) -> TopologyCandidate:
    x = np.zeros(space.E, dtype=bool)
    x[list(key)] = True
    return _candidate(space, x)


def _setup(n, limits, lambda_min_floor, method, time_limit):
    n = check_int("n", n, low=1)
    check_type("limits", limits, BandwidthLimits)
    floor = check_real("lambda_min_floor", lambda_min_floor, low=0.0, allow_none=True)
    if floor == 0.0:
        floor = None
    method = check_choice("method", method, ("auto", "exact", "heuristic"))
    time_limit = check_real("time_limit", time_limit, low=0.0, low_open=True, allow_none=True)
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
    space: LinkSpace, deadline: float, keep: int, prog=None, lb=0.0, kicks: bool = True
) -> list[np.ndarray]:
    """Structured seeds repaired and improved by local search; when ``keep > 1`` also the
    admissible one-link additions and removals of the best one (incumbents for the list)."""
    pool: dict[bytes, tuple[float, float, np.ndarray]] = {}

    def tick(current: float) -> None:
        # ``current``: λmax of the admissible link set being improved (inf while repairing)
        if prog is not None:
            best = min(min((v[0] for v in pool.values()), default=math.inf), current)
            prog("heuristic", space.evals, best, lb)

    ls = LocalSearch(space, deadline, tick=tick, kicks=kicks)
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
        ranked = sorted(pool.values(), key=lambda t: (round(t[0], 9), round(t[1], 9), int(t[2].sum())))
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
        Seconds for the whole search; an exact search that hits it returns its incumbents,
        not proven.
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
        otherwise. It runs after the search and is not limited by ``time_limit`` (about 3 s
        for N = 1000 with range 3).
    solver : str, default "CLARABEL"
        Solver of the SDP relaxation.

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
    n, floor, method, time_limit, space = _setup(n, limits, lambda_min_floor, method, time_limit)
    deadline = math.inf if time_limit is None else t0 + time_limit
    prog = _Progress(progress, t0)
    bounds = {"structural": _bounds.structural_lower_bound(n, limits)}
    lb = bounds["structural"]
    # incumbents from the structured constructions and local search
    heur_deadline = min(deadline, t0 + (5.0 if method == "exact" else _heuristic_budget(n)))
    # the exact search needs incumbents, not polished ones: no iterated kicks there
    pool = _heuristic_pool(space, heur_deadline, keep=top, prog=prog, lb=lb, kicks=method != "exact")
    nodes = space.evals
    complete = False
    timed_out = False
    cands: list[TopologyCandidate] = [_candidate(space, x) for x in pool]
    if method == "exact":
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
                "no admissible topology exists: the exhaustive search found none "
                + _why_none(space),
                condition="exhaustive search",
                details={"n": n, "limits": limits.to_dict(), "lambda_min_floor": floor},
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
        if proven_phase1:
            best_exact = opt[0].lambda_max
            bounds["exhaustive"] = best_exact - _TOL * (1 + best_exact)
            lb = max(lb, bounds["exhaustive"])
    if not cands:
        raise InfeasibleLimitsError(
            "no admissible topology found (heuristic search, not a proof of infeasibility) "
            + _why_none(space),
            condition="heuristic search",
            details={"n": n, "limits": limits.to_dict(), "lambda_min_floor": floor},
        )
    uniq = {c.topology.links: c for c in cands}
    cands = sorted(uniq.values(), key=_rank_key)
    best = cands[0].lambda_max
    proven = "exhaustive" in bounds or best <= lb + 1e-8 * (1 + best)
    if (sdp is True) or (sdp == "auto" and not proven):
        rel = _bounds.sdp_relaxation(n, limits, lambda_min_floor=floor, solver=solver)
        bounds["sdp_relaxation"] = rel.value
        if math.isfinite(rel.certified):
            bounds["sdp_certified"] = rel.certified
            lb = max(lb, rel.certified)
        proven = proven or best <= lb + 1e-8 * (1 + best)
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
    )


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
    return "that reaches every follower within comm_range=" + str(lim.comm_range) + (
        " under " + ", ".join(parts) if parts else ""
    )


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
        prog("done", bb.nodes, pts[0].lambda_max if pts else math.inf, 0.0, final=True, points=len(pts))
        return ParetoFront(
            n, limits, _nondominated(pts), "exact", not bb.timed_out, bb.nodes,
            time.perf_counter() - t0, bb.timed_out,
        )
    # heuristic sweep over floors
    first = search_topologies(
        n, limits, lambda_min_floor=floor, top=1, method="heuristic", sdp=False,
        time_limit=None if time_limit is None else max(1e-3, deadline - time.perf_counter()),
    )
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
            res = search_topologies(
                n, limits, lambda_min_floor=float(f), top=1, method="heuristic", sdp=False,
                time_limit=None if time_limit is None else max(1e-3, deadline - time.perf_counter()),
            )
        except InfeasibleLimitsError:
            continue
        evals += res.nodes_explored
        pts.append(res.best)
    prog("done", evals, pts[0].lambda_max, 0.0, final=True, points=len(pts))
    return ParetoFront(
        n, limits, _nondominated(pts), "heuristic", False, evals, time.perf_counter() - t0, timed_out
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
