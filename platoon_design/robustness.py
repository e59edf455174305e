r"""r-robustness of a platoon's communication graph (LeBlanc, Zhang, Koutsoukos, Sundaram 2013).

Conventions
-----------
The graph has ``N + 1`` nodes, the leader ``0`` and the followers ``1..N``, and the links of
the :class:`~platoon_design.Topology` (pins included), unweighted. A node ``i`` *hears* its
neighbours (undirected) or the tails of its incoming arcs ``j → i`` (directed). A set ``S`` is
*r-reachable* when some ``i ∈ S`` hears at least ``r`` nodes outside ``S``. The graph is
*r-robust* when of every two nonempty disjoint sets of nodes at least one is r-reachable;
:func:`r_robustness` is the largest such ``r`` (0 for a graph that is not even 1-robust).

Why it matters: with ``F``-local malicious neighbours, resilient consensus rules (W-MSR) need
``(2F + 1)``-robustness; a tree is only 1-robust, so one compromised vehicle can split it.

The computation is exact: ``reach(S)`` for all ``2^{N+1}`` sets, then the smallest ``reach``
over the nonempty subsets of each set by a subset-minimum recursion, ``O((N+1)·2^{N+1})``
(about a second at ``N + 1 = 22``); larger platoons are refused with
:class:`~platoon_design.errors.ResourceLimitError` unless the bounds below meet.

Bounds for any size (:func:`robustness_bounds`, ``O(links)``):

* *lower* ``1``: every :class:`~platoon_design.Topology` has a path from the leader to each
  follower. Of two disjoint nonempty sets at least one, ``S``, misses the leader; the first
  node of ``S`` on a path from the leader hears its predecessor, outside ``S``: ``S`` is
  1-reachable.
* *upper* ``min_i max(h_i, o_i)``, ``h_i`` the number of nodes ``i`` hears and ``o_i = 1`` when
  some node hears ``i``: of the pair ``({i}, V∖{i})`` the first reaches ``h_i`` nodes, the
  second at most ``o_i``. For an undirected graph this is the minimum degree, so a tree (a
  leaf has degree 1) is exactly 1-robust at any size.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._checks import check_int, check_type
from .errors import ResourceLimitError
from .topology import Topology

__all__ = ["MAX_NODES", "Robustness", "r_robustness", "robustness", "robustness_bounds"]

#: Largest graph (leader included) of the exact computation.
MAX_NODES = 22


def _heard(topology: Topology) -> np.ndarray:
    """Bit mask of the nodes each node hears (int64, shape (N+1,))."""
    m = topology.n + 1
    heard = np.zeros(m, dtype=np.int64)
    for i, j in topology.links:
        heard[j] |= np.int64(1) << i  # j hears i (the arc i → j, or one side of a link)
        if not topology.directed:
            heard[i] |= np.int64(1) << j
    return heard


def robustness_bounds(topology: Topology) -> tuple[int, int]:
    """``(lower, upper)`` on :func:`r_robustness` for a topology of any size (module
    docstring): ``1`` and ``min_i max(h_i, o_i)``; vectorised over the links.

    Parameters
    ----------
    topology : Topology

    Returns
    -------
    tuple of int

    Examples
    --------
    >>> robustness_bounds(Topology.bidirectional(10**5))  # a path: exactly 1
    (1, 1)
    """
    check_type("topology", topology, Topology)
    m = topology.n + 1
    ij = np.asarray(topology.links, dtype=np.int64).reshape(-1, 2)
    if topology.directed:
        heard = np.bincount(ij[:, 1], minlength=m)  # j hears i for the arc i → j
        heard_by = np.bincount(ij[:, 0], minlength=m) > 0
    else:
        heard = np.bincount(ij.ravel(), minlength=m)
        heard_by = heard > 0
    upper = int(np.maximum(heard, heard_by.astype(np.int64)).min())
    return 1, max(upper, 1)


@dataclass(frozen=True)
class Robustness:
    """What is known of a topology's r-robustness (:func:`robustness`).

    Attributes
    ----------
    lower, upper : int
        Certified bounds; equal when the value is known.
    reason : str
        How the bounds were obtained.
    """

    lower: int
    upper: int
    reason: str

    @property
    def exact(self) -> bool:
        return self.lower == self.upper

    @property
    def value(self) -> int | None:
        """The r-robustness when known, else ``None`` (see :attr:`reason`)."""
        return self.lower if self.exact else None

    def __repr__(self) -> str:
        r = f"r={self.lower}" if self.exact else f"{self.lower}<=r<={self.upper}"
        return f"Robustness({r}, {self.reason!r})"


def robustness(topology: Topology, *, max_nodes: int = MAX_NODES) -> Robustness:
    """The r-robustness when it can be had (the bounds meet, or ``N + 1 <= max_nodes``:
    :func:`r_robustness`), else the certified bounds of :func:`robustness_bounds`.

    Parameters
    ----------
    topology : Topology
    max_nodes : int, default 22
        Largest graph of the exact computation.

    Returns
    -------
    Robustness

    Examples
    --------
    >>> robustness(Topology.bidirectional(6)).value
    1
    >>> links = [(i, j) for i in range(41) for j in range(i + 1, min(i + 3, 40) + 1)]
    >>> rb = robustness(Topology.from_edges(40, links))  # 41 nodes: bounds only
    >>> rb.lower, rb.upper, rb.value
    (1, 3, None)
    """
    check_type("topology", topology, Topology)
    lo, hi = robustness_bounds(topology)
    m = topology.n + 1
    if lo == hi:
        return Robustness(
            lo,
            hi,
            "bounds meet (1: the leader reaches every follower; a node hears only one other)",
        )
    if m <= max_nodes:
        r = r_robustness(topology, max_nodes=max_nodes)
        return Robustness(r, r, f"exact over the 2^{m} node sets")
    return Robustness(
        lo,
        hi,
        f"N + 1 = {m} > {max_nodes} nodes: bounds only (1: the leader reaches every follower; "
        "upper: the smallest degree)",
    )


def r_robustness(topology: Topology, *, max_nodes: int = MAX_NODES) -> int:
    """The largest ``r`` for which the leader-and-followers graph is r-robust (module docstring).

    Parameters
    ----------
    topology : Topology
    max_nodes : int, default 22
        Refuse graphs with more nodes (the work and memory grow as ``2^{N+1}``).

    Returns
    -------
    int

    Raises
    ------
    ResourceLimitError
        ``N + 1 > max_nodes``.

    Examples
    --------
    >>> r_robustness(Topology.bidirectional(6))  # a path: a tree is 1-robust
    1
    >>> r_robustness(Topology.from_edges(3, [(i, j) for i in range(4) for j in range(i + 1, 4)]))
    2
    """
    check_type("topology", topology, Topology)
    max_nodes = check_int("max_nodes", max_nodes, low=2, high=30)
    m = topology.n + 1
    if m > max_nodes:
        raise ResourceLimitError(
            f"topology: r_robustness is computed exactly over 2^(N+1) node sets; N + 1 = {m} "
            f"> max_nodes = {max_nodes}"
        )
    full = (1 << m) - 1
    S = np.arange(1 << m, dtype=np.int64)
    heard = _heard(topology)
    reach = np.zeros(1 << m, dtype=np.int16)
    outside = ~S & full
    for i in range(m):  # loop over nodes (m <= 22), vectorised over the 2^m sets
        inside = (S >> i) & 1
        cnt = np.bitwise_count(heard[i] & outside).astype(np.int16)
        np.maximum(reach, np.where(inside == 1, cnt, 0), out=reach)
    # sub[C] = min reach over the nonempty subsets of C (C itself included)
    big = np.int16(m + 1)
    sub = np.where(S == 0, big, reach).astype(np.int16)
    for j in range(m):
        has = ((S >> j) & 1).astype(bool)
        np.minimum(sub, np.where(has, sub[S & ~(np.int64(1) << j)], big), out=sub)
    # pairs (S1, S2 ⊆ complement of S1), both nonempty: min over S1 of max(reach(S1), sub[~S1])
    proper = (S != 0) & (S != full)
    r = np.maximum(reach[proper], sub[outside[proper]])
    return int(r.min())
