"""Bandwidth limits: which communication links a platoon topology may use.

Conventions
-----------
* Vehicles are labelled ``0..N`` in platoon order; ``0`` is the leader, at position 0.
  A link is an undirected pair ``(i, j)`` with ``i < j``; ``(0, j)`` is a *pin* (follower
  ``j`` receives the leader's state). All links have unit weight in the search.
* ``comm_range`` ``r``: vehicles ``i`` and ``j`` can talk only if ``|i − j| ≤ r``; in
  particular only followers ``1..r`` can be pinned.
* ``max_degree`` caps the number of links of every *follower*, counting its pin (a pinned
  follower with two follower neighbours has degree 3). The leader is capped by
  ``leader_fanout`` (its number of pins) only; ``max_degree`` does not apply to it.
* ``max_links`` caps the total number of links, pins included. A topology on ``N``
  followers that reaches every follower has at least ``N`` links.
* ``forbidden_links`` may not be used; ``required_links`` must be used. Both are given as
  pairs ``(i, j)`` in either order.

Every limit only removes topologies, except ``required_links``, which removes the
topologies that lack them. Because adding a link adds a positive semi-definite term to
``H`` (see :mod:`platoon_design.mitigation.search`), both facts are used by the search.
"""

from __future__ import annotations

import functools
import numbers
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph

from .. import _serial
from .._checks import check_int, check_type
from ..errors import InfeasibleLimitsError, ResourceLimitError
from ..topology import Topology, _memory_budget

__all__ = ["BandwidthLimits"]


def _pairs(name: str, value) -> tuple[tuple[int, int], ...]:
    if isinstance(value, (str, bytes)) or not isinstance(value, Iterable):
        raise TypeError(f"{name} must be an iterable of pairs (i, j), got {type(value).__name__}")
    out = []
    for p in value:
        try:
            p = tuple(p)
        except TypeError:
            raise TypeError(f"{name} must contain pairs (i, j), got {p!r}") from None
        if len(p) != 2:
            raise TypeError(f"{name} must contain pairs (i, j), got {p!r}")
        for v in p:
            if isinstance(v, bool) or not isinstance(v, numbers.Integral):
                raise TypeError(f"{name} must contain integer vehicle labels, got {p!r}")
            if v < 0:
                raise ValueError(f"{name}: vehicle labels must be >= 0 (0 = leader), got {p!r}")
        i, j = int(p[0]), int(p[1])
        if i == j:
            raise ValueError(f"{name}: a link joins two different vehicles, got {p!r}")
        out.append((min(i, j), max(i, j)))
    return tuple(sorted(set(out)))


@dataclass(frozen=True)
class BandwidthLimits(_serial.Record):
    """Communication limits for the topology search.

    Parameters
    ----------
    comm_range : int
        Largest position difference ``|i − j|`` of a link (leader at position 0), ``>= 1``.
    max_degree : int, optional
        Largest number of links of a follower, its pin included (``>= 1``).
    leader_fanout : int, optional
        Largest number of followers the leader pins (``>= 0``; 0 is accepted here and
        reported as infeasible by the search, which knows ``N``).
    max_links : int, optional
        Largest total number of links, pins included (``>= 1``).
    forbidden_links, required_links : iterable of (int, int)
        Links that may not / must be used.

    Raises
    ------
    InfeasibleLimitsError
        A link is both required and forbidden, or a required link is longer than
        ``comm_range``.

    Examples
    --------
    >>> lim = BandwidthLimits(3, leader_fanout=3)
    >>> lim.candidate_links(4)
    ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (1, 4), (2, 3), (2, 4), (3, 4))
    >>> lim.effective_fanout(6)
    3
    """

    comm_range: int
    max_degree: int | None = None
    leader_fanout: int | None = None
    max_links: int | None = None
    forbidden_links: tuple[tuple[int, int], ...] = ()
    required_links: tuple[tuple[int, int], ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "comm_range", check_int("comm_range", self.comm_range, low=1))
        object.__setattr__(
            self, "max_degree", check_int("max_degree", self.max_degree, low=1, allow_none=True)
        )
        object.__setattr__(
            self,
            "leader_fanout",
            check_int("leader_fanout", self.leader_fanout, low=0, allow_none=True),
        )
        object.__setattr__(
            self, "max_links", check_int("max_links", self.max_links, low=1, allow_none=True)
        )
        forb = _pairs("forbidden_links", self.forbidden_links)
        req = _pairs("required_links", self.required_links)
        object.__setattr__(self, "forbidden_links", forb)
        object.__setattr__(self, "required_links", req)
        both = sorted(set(forb) & set(req))
        if both:
            raise InfeasibleLimitsError(
                f"links {both} are both required and forbidden",
                condition="required_links vs forbidden_links",
                details={"links": [list(p) for p in both]},
            )
        far = [p for p in req if p[1] - p[0] > self.comm_range]
        if far:
            raise InfeasibleLimitsError(
                f"required links {far} are longer than the communication range "
                f"{self.comm_range} (|i − j| must be <= {self.comm_range})",
                condition="required link outside comm_range",
                details={"links": [list(p) for p in far], "comm_range": self.comm_range},
            )

    # ------------------------------------------------------------------ queries
    def candidate_links(self, n: int) -> tuple[tuple[int, int], ...]:
        """All links ``(i, j)`` on ``n`` followers allowed by the range and not forbidden."""
        return _candidate_links(self, check_int("n", n, low=1))

    def follower_cap(self) -> float:
        """Degree cap of a follower (``inf`` when unlimited)."""
        return float("inf") if self.max_degree is None else self.max_degree

    def effective_fanout(self, n: int) -> int:
        """Largest number of pins a topology on ``n`` followers can have under these limits."""
        n = check_int("n", n, low=1)
        forb = set(self.forbidden_links)
        pins = sum(1 for j in range(1, min(n, self.comm_range) + 1) if (0, j) not in forb)
        return pins if self.leader_fanout is None else min(pins, self.leader_fanout)

    def violations(self, topology: Topology) -> list[str]:
        """Human-readable list of the limits ``topology`` breaks (empty when admissible).

        Examples
        --------
        >>> BandwidthLimits(1).violations(Topology.from_edges(2, [(0, 1), (0, 2)]))
        ['link (0, 2) is longer than comm_range 1']
        """
        check_type("topology", topology, Topology)
        out = []
        forb = set(self.forbidden_links)
        for i, j in topology.links:
            if j - i > self.comm_range:
                out.append(f"link ({i}, {j}) is longer than comm_range {self.comm_range}")
            if (i, j) in forb:
                out.append(f"link ({i}, {j}) is forbidden")
        have = set(topology.links)
        out.extend(f"required link {p} is missing" for p in self.required_links if p not in have)
        deg = topology.degrees
        if self.max_degree is not None:
            over = [int(v) for v in range(1, topology.n + 1) if deg[v] > self.max_degree]
            if over:
                out.append(f"followers {over} have more than max_degree={self.max_degree} links")
        if self.leader_fanout is not None and deg[0] > self.leader_fanout:
            out.append(
                f"the leader pins {int(deg[0])} followers > leader_fanout={self.leader_fanout}"
            )
        if self.max_links is not None and topology.num_links > self.max_links:
            out.append(f"{topology.num_links} links > max_links={self.max_links}")
        return out

    def admits(self, topology: Topology) -> bool:
        """``True`` when ``topology`` satisfies every limit."""
        return not self.violations(topology)

    def check_feasible(self, n: int) -> tuple[tuple[int, int], ...]:
        """Raise :class:`~platoon_design.errors.InfeasibleLimitsError` when no topology on
        ``n`` followers can reach every follower; return the candidate links otherwise.

        The checks are necessary conditions that are cheap to decide (range, fan-out,
        degree cap 1, link count, required links against the caps, connectivity of the
        allowed links). A search that finds no topology reports the remaining cases.

        Examples
        --------
        >>> BandwidthLimits(2, leader_fanout=0).check_feasible(4)
        Traceback (most recent call last):
        ...
        platoon_design.errors.InfeasibleLimitsError: leader_fanout=0: the leader pins no follower, so no follower receives the leader's state
        """
        n = check_int("n", n, low=1)
        bad = [p for p in (*self.required_links, *self.forbidden_links) if p[1] > n]
        if bad:
            raise InfeasibleLimitsError(
                f"links {bad} name vehicles beyond N={n}",
                condition="link labels",
                details={"links": [list(p) for p in bad], "n": n},
            )
        cand = self.candidate_links(n)
        pins = [j for i, j in cand if i == 0]
        if self.leader_fanout == 0:
            raise InfeasibleLimitsError(
                "leader_fanout=0: the leader pins no follower, so no follower receives the "
                "leader's state",
                condition="leader_fanout",
            )
        if not pins:
            raise InfeasibleLimitsError(
                f"the leader is out of range of every follower: followers 1..{min(n, self.comm_range)} "
                "are within comm_range but every pin is forbidden",
                condition="leader out of range",
            )
        if self.max_links is not None and self.max_links < n:
            raise InfeasibleLimitsError(
                f"max_links={self.max_links} < N={n}: reaching {n} followers needs at least {n} links",
                condition="max_links",
                details={"max_links": self.max_links, "n": n},
            )
        k = self.effective_fanout(n)
        if self.max_degree == 1 and n > k:
            raise InfeasibleLimitsError(
                f"max_degree=1 lets a follower have only one link, so every follower must be "
                f"pinned, but at most {k} followers can be pinned (comm_range "
                f"{self.comm_range}, leader_fanout {self.leader_fanout}) and N={n}",
                condition="max_degree",
                details={"max_degree": 1, "pinnable": k, "n": n},
            )
        self._check_required(n)
        self._check_connected(n, cand)
        return cand

    def _check_required(self, n: int) -> None:
        """The required links against the caps (leader fan-out, degree, link count)."""
        req = self.required_links
        deg = [0] * (n + 1)
        for i, j in req:
            deg[i] += 1
            deg[j] += 1
        if self.leader_fanout is not None and deg[0] > self.leader_fanout:
            raise InfeasibleLimitsError(
                f"{deg[0]} required pins exceed leader_fanout={self.leader_fanout}",
                condition="required links vs leader_fanout",
            )
        if self.max_degree is not None:
            over = [v for v in range(1, n + 1) if deg[v] > self.max_degree]
            if over:
                raise InfeasibleLimitsError(
                    f"required links give followers {over} more than max_degree="
                    f"{self.max_degree} links",
                    condition="required links vs max_degree",
                )
        if self.max_links is not None and len(req) > self.max_links:
            raise InfeasibleLimitsError(
                f"{len(req)} required links exceed max_links={self.max_links}",
                condition="required links vs max_links",
            )

    def _check_connected(self, n: int, cand) -> None:
        """Every follower is reachable from the leader through the allowed links."""
        # connectivity of every allowed link (sparse connected components, O(len(cand)))
        ij = np.asarray(cand, dtype=np.int64).reshape(-1, 2)
        A = sp.coo_matrix((np.ones(len(ij)), (ij[:, 0], ij[:, 1])), shape=(n + 1, n + 1))
        labels = csgraph.connected_components(A, directed=False)[1]
        cut_off = [int(v) for v in np.flatnonzero(labels != labels[0])]
        if cut_off:
            raise InfeasibleLimitsError(
                f"followers {cut_off[:20]} cannot be reached from the leader with the allowed "
                "links (range and forbidden links)",
                condition="connectivity",
                details={"unreachable": cut_off},
            )

    # ------------------------------------------------------------------ protocol


@functools.lru_cache(maxsize=16)
def _candidate_links(limits: BandwidthLimits, n: int) -> tuple[tuple[int, int], ...]:
    """The candidate links of :meth:`BandwidthLimits.candidate_links` (cached: the searches
    ask for them several times, and long platoons have ``O(N r)`` of them)."""
    r = limits.comm_range
    forb = set(limits.forbidden_links)
    return tuple(
        (i, j)
        for i in range(n + 1)
        for j in range(i + 1, min(n, i + r) + 1)
        if not forb or (i, j) not in forb
    )


#: Memory per candidate link of a search (the link tuple, its index arrays, the band), bytes.
_BYTES_PER_LINK = 400


def check_search_size(n: int, limits: BandwidthLimits) -> None:
    """Refuse a search whose candidate links would not fit in memory (estimated first).

    Raises
    ------
    ResourceLimitError
        Naming ``n`` and the estimate.
    """
    links = n * min(limits.comm_range, n)
    need = links * _BYTES_PER_LINK
    budget = _memory_budget()
    if need > budget:
        raise ResourceLimitError(
            f"n={n} followers with comm_range={limits.comm_range} have about {links} candidate "
            f"links and need about {need / 2**30:.3g} GiB, more than half the available memory "
            f"({budget / 2**30:.3g} GiB)"
        )
