r"""Exact topology search: depth-first branch and bound over vehicles in platoon order (private).

The search decides the links of one vehicle to the vehicles ahead of it (and its pin) at a
time, in platoon order. Because adding a link adds a PSD term to ``H``, every eigenvalue is
monotone in the link set, so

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
incumbent. The front ends (:mod:`~platoon_design.mitigation.search`) seed it anyway.

State of a node (the arguments of :meth:`_BranchAndBound._expand`): vehicles ``1..v−1`` are
decided; follower components as a union-find ``parent`` with component ``size`` and
``pinned`` flags; the roots of unpinned ("fragment") and pinned components; the pins and
links used so far. ``H`` (the leading block of decided links), the degrees and the chosen
link indices are kept on the object and undone on the way back.
"""

from __future__ import annotations

import math
import time

import numpy as np

from . import bounds as _bounds
from ._heuristics import LinkSpace

_TOL = 1e-9
#: Largest number of link choices per vehicle (back-links and pin) of the exact search.
MAX_OPTIONS = 14
#: Nodes between two looks at the clock (deadline, progress).
_CLOCK_EVERY = 256


class _BranchAndBound:
    """Depth-first branch and bound over vehicles in platoon order (see module docstring).

    ``mode="top"`` keeps the ``top`` best keys ``(λmax, −λmin, links, link indices)`` in
    :attr:`best`; ``mode="pareto"`` keeps the non-dominated ``(λmax, λmin, links)`` in
    :attr:`front`. :meth:`record` seeds either with known topologies.
    """

    def __init__(
        self,
        space: LinkSpace,
        *,
        mode: str,
        top: int,
        deadline: float,
        progress,
        lb: float,
        accept=None,
        min_degree: int = 0,
    ):
        s = self.s = space
        #: optional predicate on a complete link-index tuple (e.g. r-robustness): a topology
        #: it rejects is never recorded
        self.accept = accept
        #: every node (leader included) must end with at least this degree: a node whose
        #: degree plus its partners still undecided falls short is pruned
        self.min_degree = min_degree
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
        self.r = s.limits.comm_range
        self._build_options()
        self._build_subsets()
        # H of every link that can still be added once vehicles 1..v are decided
        self.need_future = self.floor is not None or mode == "pareto" or top > 1
        if self.need_future:
            self._build_future()
        self.H = np.zeros((n, n))
        self.deg = np.zeros(n + 1, dtype=np.int64)
        self.chosen: list[int] = []
        # β(ℓ) of the structural bound for every component size (index 0 unused)
        self.beta = [0.0] + [_bounds._beta(ell) for ell in range(1, n + 1)]
        # number of followers after v that can still be pinned
        pinnable = [int(s.b[e]) for e in range(s.E) if s.pin[e]]
        self.pinnable_after = [sum(1 for p in pinnable if p > v) for v in range(n + 1)]

    def _build_options(self) -> None:
        """Options of each vehicle (its candidate links to vehicles ahead) and, per vehicle,
        its last admissible partner behind it (for the dead-component test)."""
        s, n = self.s, self.n
        # options of vehicle v: candidate links (j, v) with j < v
        self.opts: list[list[int]] = [[] for _ in range(n + 1)]
        for e in range(s.E):
            self.opts[int(s.b[e])].append(e)
        self.last_partner = np.zeros(n + 1, dtype=np.int64)
        for e in range(s.E):
            a, b = int(s.a[e]), int(s.b[e])
            self.last_partner[a] = max(self.last_partner[a], b)
        most = max(len(o) for o in self.opts[1:])
        if most > MAX_OPTIONS:
            raise ValueError(
                f"the exact search enumerates the 2^q link choices of each vehicle; here q = "
                f"{most} > {MAX_OPTIONS} (comm_range {self.r}): use method='heuristic'"
            )

    def _build_subsets(self) -> None:
        """Per vehicle: subsets of options (containing every required option) and the H-term
        of each option on the leading ``v×v`` block (a child's block is block + bits @ terms)."""
        s, n = self.s, self.n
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
            self.subsets[v] = (
                bits,
                partners,
                terms,
                bits.sum(axis=1),
                np.asarray(opt, dtype=np.int64),
            )

    def _build_future(self) -> None:
        """``Hfut[v]``: ``H`` of every link still possible once vehicles ``1..v`` are decided."""
        s, n = self.s, self.n
        self.Hfut = np.zeros((n + 1, n, n))
        for e in range(s.E):
            x = np.zeros(s.E, dtype=bool)
            x[e] = True
            Me = s.dense(x)
            self.Hfut[: int(s.b[e])] += Me

    def threshold(self) -> float:
        if self.mode == "top":
            return self.best[self.top - 1][0] if len(self.best) >= self.top else math.inf
        return math.inf

    def record(self, x_links: tuple, lmin: float, lmax: float) -> None:
        if self.floor is not None and lmin < self.floor - _TOL:
            return
        if x_links in self.found:
            return
        if self.accept is not None and not self.accept(x_links):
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
            self.front = [
                p for p in self.front if not (lmax <= p[0] + _TOL and lmin >= p[1] - _TOL)
            ]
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
            self.mode == "top"
            and self.top == 1
            and bool(self.best)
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

    def _clock(self) -> bool:
        """Look at the clock (every ``_CLOCK_EVERY`` nodes): ``True`` when the deadline passed;
        report progress otherwise."""
        now = time.perf_counter()
        if now > self.deadline:
            self.timed_out = True
            return True
        if self.mode == "pareto":
            best = self.front[0][0] if self.front else math.inf
            self.progress("pareto", self.nodes, best, self.lb, points=len(self.front))
        else:
            best = self.best[0][0] if self.best else math.inf
            self.progress("exact", self.nodes, best, self.lb)
        return False

    def _children(self, v: int, nlinks: int):
        """Admissible link choices of vehicle ``v`` (within the caps) with ``λ_max`` of the
        decided block each gives, and the visiting order; ``None`` when there is none."""
        n = self.n
        bits, partners, terms, sizes, _ = self.subsets[v]
        pd = self.deg[partners] + 1
        over = np.where(partners == 0, pd > self.fanout, pd > self.cap)
        valid = ~(bits & over[None, :]).any(axis=1)
        valid &= sizes <= self.cap
        if self.max_links != math.inf:
            valid &= nlinks + sizes + (n - v) <= self.max_links
        idx = np.flatnonzero(valid)
        if idx.size == 0:
            return None
        Hc = self.H[:v, :v][None, :, :] + np.tensordot(bits[idx].astype(float), terms, axes=1)
        lmax = np.linalg.eigvalsh(Hc)[:, -1]
        # best first, but a vehicle linked to the vehicles ahead before one left alone (it
        # reaches a first complete topology quickly even without an incumbent)
        order = np.lexsort((lmax, sizes[idx] == 0))
        return idx, lmax, order

    def _expand(self, v, parent, size, pinned, frags, proots, pins, nlinks) -> None:
        """Visit the children of the node that decides vehicle ``v`` (module docstring)."""
        if self.timed_out or self.done():
            return
        self.nodes += 1
        if self.nodes % _CLOCK_EVERY == 0 and self._clock():
            return
        children = self._children(v, nlinks)
        if children is None:
            return
        idx, lmax, order = children
        node = (parent, size, pinned, frags, proots, pins, nlinks)
        for oi in order:
            lm = float(lmax[oi])
            tau = self.threshold()
            if self.timed_out or self.done():
                return
            if lm > tau + _TOL:
                continue
            self._visit(v, int(idx[oi]), lm, tau, node)

    def _merge(self, v: int, js: list, parent, size, pinned, frags, proots):
        """Copies of the component state after vehicle ``v`` links to the vehicles ``js``."""
        find = self._find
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
        return par, sz, pn, fr, pr

    def _visit(self, v: int, si: int, lm: float, tau: float, node: tuple) -> None:
        """Take link choice ``si`` of vehicle ``v`` (its block has ``λ_max = lm``): update the
        components and degrees, test the child, descend, undo."""
        parent, size, pinned, frags, proots, pins, nlinks = node
        bits, partners, terms, sizes, opt = self.subsets[v]
        mask = bits[si]
        js = partners[mask].tolist()
        par, sz, pn, fr, pr = self._merge(v, js, parent, size, pinned, frags, proots)
        k = int(sizes[si])
        new_pins = pins + (1 if 0 in js else 0)
        new_links = nlinks + k
        deg = self.deg
        for j in js:
            deg[j] += 1
        deg[v] += k
        if self._child_ok(v, par, sz, fr, pr, new_pins, new_links, tau):
            child = (par, sz, pn, frozenset(fr), frozenset(pr), new_pins, new_links)
            self._descend(v, mask, terms, opt, lm, child)
        for j in js:
            deg[j] -= 1
        deg[v] -= k

    def _child_ok(self, v, par, sz, fr, pr, new_pins, new_links, tau) -> bool:
        """Structural tests of a child: fragments that can still reach a pin, the link count,
        and (while ``τ < 4``) the component-size test of :meth:`_structure_ok`."""
        n = self.n
        if v == n:
            return not fr
        if fr:
            window = range(max(1, v - self.r + 1), v + 1)
            live = {
                self._find(par, u)
                for u in window
                if self.last_partner[u] > v and self.deg[u] < self.cap
            }
            if not fr <= live:
                return False
        if self.max_links != math.inf and not new_links + len(fr) + (n - v) <= self.max_links:
            return False
        if self.min_degree:  # partners of u still undecided: vehicles v+1..last_partner[u]
            fut = np.maximum(self.last_partner[: v + 1] - v, 0)
            if np.any(self.deg[: v + 1] + fut < self.min_degree):
                return False
        if self.mode == "top" and tau + _TOL < 4.0:
            return self._structure_ok(v, sz, fr, pr, new_pins, tau)
        return True

    def _descend(self, v: int, mask, terms, opt, lm: float, child: tuple) -> None:
        """Add the child's links to ``H``; record a complete topology or expand vehicle
        ``v + 1`` unless the ``λ_min`` upper bound prunes it; remove the links again."""
        delta = np.tensordot(mask.astype(float), terms, axes=1)
        self.H[:v, :v] += delta
        sel = opt[mask].tolist()
        if v == self.n:
            lmin = float(np.linalg.eigvalsh(self.H)[0])
            self.record(tuple(sorted(self.chosen + sel)), lmin, lm)
        elif not self._future_prune(v, lm):
            self.chosen.extend(sel)
            self._expand(v + 1, *child)
            del self.chosen[len(self.chosen) - len(sel) :]
        self.H[:v, :v] -= delta

    def _future_prune(self, v: int, lm: float) -> bool:
        """Prune by ``λ_min`` of decided links + every link still possible (an upper bound on
        ``λ_min`` of every completion): against the floor, the front, or a tie of the list."""
        if not self.need_future:
            return False
        lmin_ub = float(np.linalg.eigvalsh(self.H + self.Hfut[v])[0])
        if self.floor is not None and lmin_ub < self.floor - _TOL:
            return True
        if self.mode == "pareto":
            return self.dominated(lm, lmin_ub)
        return self.tie_dominated(lm, lmin_ub)
