"""Validation and parsing of :class:`~platoon_design.topology.Topology` inputs.

Links and weights of the direct constructor, edge lists, Laplacians and networkx graphs
(:meth:`Topology.from_edges`, :meth:`Topology.from_laplacian`, :meth:`Topology.from_graph`),
the arcs of predecessor following, and the reachability of every follower from the leader.
Each function returns the fields of a :class:`Topology`; bad input raises a typed error naming
the argument (:class:`~platoon_design.errors.TopologyError`, ``TypeError``, ``ValueError``).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable

import numpy as np

from ._checks import as_array, check_int
from ._lazy import lazy_module
from .errors import TopologyError

#: imported on first use: small platoons test reachability dense (start-up time, issue 23)
sp = lazy_module("scipy.sparse")
csgraph = lazy_module("scipy.sparse.csgraph")

#: Largest ``N`` whose reachability is tested on a dense adjacency (repeated squaring).
_DENSE_REACH_MAX = 64


def _fmt_vehicles(vs: Iterable[int]) -> str:
    vs = sorted(set(int(v) for v in vs))
    return ", ".join(str(v) for v in vs[:20]) + (", ..." if len(vs) > 20 else "")


def validate_links(n: int, links, weights, directed) -> tuple[tuple, tuple]:
    """Validated, sorted ``(links, weights)`` of :class:`Topology` (its ``__post_init__``)."""
    if not isinstance(directed, bool):
        raise TypeError(f"directed must be a bool, got {type(directed).__name__}")
    links = _parse_links(links, n)
    weights = _parse_weights(weights)
    if len(links) != len(weights):
        raise ValueError(
            f"links and weights must have the same length, got {len(links)} links and "
            f"{len(weights)} weights"
        )
    order = sorted(range(len(links)), key=lambda k: links[k])
    links = tuple(links[k] for k in order)
    weights = tuple(weights[k] for k in order)
    bad = [v for ij in links for v in ij if not 0 <= v <= n]
    if bad:
        raise TopologyError(
            f"vehicle labels must be integers 0..{n} (0 = leader); found {_fmt_vehicles(bad)}"
        )
    loops = [i for i, j in links if i == j]
    if loops:
        raise TopologyError(f"self-loops are not allowed; at vehicles {_fmt_vehicles(loops)}")
    if directed:
        into = [i for i, j in links if j == 0]
        if into:
            raise TopologyError(
                "the leader (vehicle 0) receives no information: arcs into it are not "
                f"allowed; found arcs from vehicles {_fmt_vehicles(into)} to 0"
            )
    elif any(i > j for i, j in links):
        raise ValueError("links must be given as (i, j) with i < j")
    if len(set(links)) != len(links):
        seen, dup = set(), set()
        for ij in links:
            (dup if ij in seen else seen).add(ij)
        raise TopologyError(f"duplicate {'arcs' if directed else 'links'} {sorted(dup)}")
    badw = [ij for ij, w in zip(links, weights, strict=True) if not (w > 0 and math.isfinite(w))]
    if badw:
        raise TopologyError(
            "link weights must be positive and finite; offending links "
            + ", ".join(f"{i}-{j}" for i, j in badw[:20])
        )
    check_reachable(n, links, directed)
    return links, weights


def check_reachable(n: int, links, directed: bool) -> None:
    """Every follower reachable from the leader (arcs when directed), else TopologyError."""
    # reachability from the leader (vectorised, no Python loop over vehicles)
    if links and n <= _DENSE_REACH_MAX:  # closure by ⌈log₂(N+1)⌉ squarings, no scipy
        ij = np.asarray(links, dtype=np.int64)
        R = np.eye(n + 1)
        R[ij[:, 0], ij[:, 1]] = 1.0
        if not directed:
            R = np.maximum(R, R.T)
        for _ in range(max(1, (n + 1).bit_length())):
            R = np.minimum(R @ R, 1.0)
        unreached = np.flatnonzero(R[0] == 0.0)
    elif links:
        ij = np.asarray(links, dtype=np.int64)
        adj = sp.coo_matrix((np.ones(len(links)), (ij[:, 0], ij[:, 1])), shape=(n + 1, n + 1))
        if directed:
            order = csgraph.breadth_first_order(
                adj.tocsr(), 0, directed=True, return_predecessors=False
            )
            seen = np.zeros(n + 1, dtype=bool)
            seen[order] = True
            unreached = np.flatnonzero(~seen)
        else:
            _, labels = csgraph.connected_components(adj, directed=False)
            unreached = np.flatnonzero(labels != labels[0])
    else:
        unreached = np.arange(1, n + 1)
    if unreached.size:
        how = " along arcs (a spanning tree rooted at the leader)" if directed else ""
        raise TopologyError(
            f"every follower must be reachable from the leader (vehicle 0){how}; "
            f"unreachable followers: {_fmt_vehicles(unreached)}"
            + ("; the leader reaches no one (no pin)" if unreached.size == n else "")
        )


def predecessor_arcs(n: int, r: int, *, leader: bool) -> list[tuple[int, int]]:
    """Arcs of ``r``-predecessor(-leader) following (``r <= n``), sorted."""
    j = np.arange(1, n + 1)
    arcs = set()
    for k in range(1, r + 1):  # loop over the r predecessor offsets, not over vehicles
        ok = j - k >= 0
        arcs.update(zip((j[ok] - k).tolist(), j[ok].tolist(), strict=True))
    if leader:
        arcs.update((0, int(v)) for v in j)
    arcs = sorted(arcs)
    return arcs


def from_edges(n, edges, directed) -> tuple:
    """``(n, links, weights, directed)`` of :meth:`Topology.from_edges`."""
    n = check_int("n", n, low=1)
    if not isinstance(directed, bool):
        raise TypeError(f"directed must be a bool, got {type(directed).__name__}")
    if isinstance(edges, (str, bytes)) or not isinstance(edges, Iterable):
        raise TypeError(
            f"edges must be an iterable of (i, j) or (i, j, w), got {type(edges).__name__}"
        )
    links, weights = [], []
    for e in edges:
        try:
            e = tuple(e)
        except TypeError:
            raise TypeError(f"each edge must be a tuple (i, j) or (i, j, w), got {e!r}") from None
        if len(e) not in (2, 3):
            raise TypeError(f"each edge must be (i, j) or (i, j, w), got {e!r}")
        i, j = e[0], e[1]
        for v in (i, j):
            if isinstance(v, bool) or not isinstance(v, numbers.Integral):
                raise TopologyError(
                    f"vehicle labels must be integers 0..{n} (0 = leader); found {v!r}"
                )
        w = e[2] if len(e) == 3 else 1.0
        if isinstance(w, bool) or not isinstance(w, numbers.Real):
            raise TypeError(f"edge weight must be a real number, got {w!r} in {e!r}")
        i, j = int(i), int(j)
        links.append((i, j) if directed else (min(i, j), max(i, j)))
        weights.append(float(w))
    return n, tuple(links), tuple(weights), directed


def from_laplacian(Lbar, directed) -> tuple:
    """``(n, links, weights, directed)`` of :meth:`Topology.from_laplacian`."""
    Lbar = as_array("Lbar", Lbar, shape=(None, None))
    m = Lbar.shape[0]
    if Lbar.shape[1] != m or m < 2:
        raise ValueError(f"Lbar must be a square matrix of size N+1 >= 2, got shape {Lbar.shape}")
    if directed is True:
        return from_directed_laplacian(Lbar)
    if directed is not False:
        raise TypeError(f"directed must be a bool, got {type(directed).__name__}")
    asym = np.argwhere(np.abs(Lbar - Lbar.T) > 1e-12 * max(1.0, np.abs(Lbar).max()))
    if asym.size:
        raise TopologyError(
            "Lbar must be symmetric (undirected graph); asymmetric between vehicles "
            + _fmt_vehicles(asym.ravel())
        )
    off = -np.triu(Lbar, 1)
    neg = np.argwhere(off < 0)
    if neg.size:
        raise TopologyError(
            "off-diagonal entries of Lbar must be <= 0 (non-negative link weights); "
            "offending links " + ", ".join(f"{i}-{j}" for i, j in neg[:20])
        )
    rows = np.abs(Lbar.sum(axis=1)) > 1e-9 * max(1.0, np.abs(Lbar).max())
    if np.any(rows):
        raise TopologyError(
            "rows of Lbar must sum to zero (diagonal = weighted degree); offending vehicles "
            + _fmt_vehicles(np.flatnonzero(rows))
        )
    ii, jj = np.nonzero(off > 0)
    return (
        m - 1,
        tuple(zip(ii.tolist(), jj.tolist(), strict=True)),
        tuple(off[ii, jj].tolist()),
        False,
    )


def from_directed_laplacian(Lbar: np.ndarray) -> tuple:
    """``(n, arcs, weights, True)`` from the in-degree Laplacian (row 0 = leader)."""
    scale = max(1.0, float(np.abs(Lbar).max()))
    off = -(Lbar - np.diag(np.diag(Lbar)))
    neg = np.argwhere(off < 0)
    if neg.size:
        raise TopologyError(
            "off-diagonal entries of Lbar must be <= 0 (non-negative arc weights); "
            "offending entries " + ", ".join(f"({j}, {i})" for j, i in neg[:20])
        )
    rows = np.abs(Lbar.sum(axis=1)) > 1e-9 * scale
    if np.any(rows):
        raise TopologyError(
            "rows of Lbar must sum to zero (diagonal = weighted in-degree); offending "
            "vehicles " + _fmt_vehicles(np.flatnonzero(rows))
        )
    jj, ii = np.nonzero(off > 0)  # L̄_ji = −w for the arc i → j
    return (
        Lbar.shape[0] - 1,
        tuple(zip(ii.tolist(), jj.tolist(), strict=True)),
        tuple(off[jj, ii].tolist()),
        True,
    )


def graph_edges(G, weight) -> tuple:
    """``(n, edges, directed)`` of a networkx graph for :meth:`Topology.from_graph`."""
    import networkx as nx  # only here: importing the package does not load networkx

    if not isinstance(G, nx.Graph):
        raise TypeError(f"G must be a networkx.Graph, got {type(G).__name__}")
    if G.is_multigraph():
        raise TopologyError("multigraphs are not supported; merge parallel links first")
    nodes = list(G.nodes)
    bad = [v for v in nodes if isinstance(v, bool) or not isinstance(v, numbers.Integral)]
    if bad:
        raise TopologyError(f"node labels must be integers 0..N (0 = leader); found {bad[:10]!r}")
    n = max(nodes) if nodes else 0
    expected = set(range(n + 1))
    if set(nodes) != expected or n < 1:
        missing = sorted(expected - set(nodes))
        raise TopologyError(
            "node labels must be exactly 0..N with 0 the leader"
            + (f"; missing {_fmt_vehicles(missing)}" if missing else "")
        )
    loops = [u for u, v in G.edges if u == v]
    if loops:
        raise TopologyError(f"self-loops are not allowed; at vehicles {_fmt_vehicles(loops)}")
    edges = []
    for u, v, data in G.edges(data=True):
        w = data.get(weight, 1.0)
        if isinstance(w, bool) or not isinstance(w, numbers.Real):
            raise TopologyError(f"weight of link {u}-{v} must be a real number, got {w!r}")
        edges.append((u, v, w))
    return n, edges, G.is_directed()


def _fmt_list(vs) -> str:
    vs = list(vs)
    return "[" + ", ".join(map(str, vs[:20])) + (", ...]" if len(vs) > 20 else "]")


def _parse_links(links, n: int) -> tuple[tuple[int, int], ...]:
    """Validate the direct constructor's ``links``: pairs of integer vehicle labels."""
    if isinstance(links, (str, bytes)) or not isinstance(links, Iterable):
        raise TypeError(f"links must be a sequence of pairs (i, j), got {type(links).__name__}")
    if isinstance(links, (tuple, list)) and links:
        try:  # fast path: a rectangular sequence of integer pairs (one C loop, no Python loop)
            arr = np.asarray(links)
        except (ValueError, TypeError):
            arr = None
        if arr is not None and arr.ndim == 2 and arr.shape[1] == 2 and arr.dtype.kind in "iu":
            return tuple(map(tuple, arr.tolist()))
    out = []
    for ij in links:
        if isinstance(ij, (str, bytes)) or not isinstance(ij, Iterable):
            raise TypeError(f"each link must be a pair (i, j), got {ij!r}")
        ij = tuple(ij)
        if len(ij) != 2:
            raise TypeError(f"each link must be a pair (i, j), got {ij!r}; weights go in `weights`")
        for v in ij:
            if isinstance(v, bool) or not isinstance(v, numbers.Integral):
                raise TopologyError(
                    f"vehicle labels must be integers 0..{n} (0 = leader); found {v!r} in link "
                    f"{ij!r}"
                )
        out.append((int(ij[0]), int(ij[1])))
    return tuple(out)


def _parse_weights(weights) -> tuple[float, ...]:
    if isinstance(weights, (str, bytes)) or not isinstance(weights, Iterable):
        raise TypeError(f"weights must be a sequence of real numbers, got {type(weights).__name__}")
    if isinstance(weights, (tuple, list)) and weights:
        try:  # fast path: numbers only (no bool), one C loop
            arr = np.asarray(weights)
        except (ValueError, TypeError):
            arr = None
        if arr is not None and arr.ndim == 1 and arr.dtype.kind in "iuf":
            return tuple(arr.astype(float).tolist())
    out = []
    for w in weights:
        if isinstance(w, bool) or not isinstance(w, numbers.Real):
            raise TypeError(f"each weight must be a real number, got {w!r}")
        out.append(float(w))
    return tuple(out)
