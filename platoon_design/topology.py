"""Communication topology of a platoon: follower graph (undirected or directed) plus pinning.

Conventions
-----------
* Vehicles are labelled ``0..N``; ``0`` is the leader, ``1..N`` are the followers in
  platoon order (the label is also the position in the platoon).
* A *link* is an undirected edge ``(i, j)`` with ``0 <= i < j <= N`` and a positive weight.
  A link ``(0, i)`` is a *pin*: follower ``i`` receives the leader's state (``d_i`` of the
  paper, here the pin weight).
* ``L̄`` (:attr:`Topology.Lbar`) is the ``(N+1)×(N+1)`` weighted Laplacian of the whole
  graph, ``L`` the ``N×N`` Laplacian of the follower graph, ``D`` the diagonal pinning
  matrix, and ``H = L + D``, which equals ``L̄`` with row and column 0 deleted.
* ``H`` is symmetric positive definite exactly when the leader reaches every follower;
  its eigenvalues are ``0 < λ_1 <= ... <= λ_N``.

Directed topologies (``directed=True``; :meth:`Topology.predecessor_following` and friends,
``from_edges(..., directed=True)``, a :class:`networkx.DiGraph`):

* an *arc* ``(i, j)`` means vehicle ``j`` receives vehicle ``i``'s state (information flows
  ``i → j``); ``(0, j)`` pins follower ``j``; no arc may enter the leader. ``H = L + D`` has
  ``H_jj`` = the weighted in-degree of ``j`` (pins included) and ``H_ji = −w_{ij}``, so
  ``u_j = −K Σ_i H_ji δ_i``; ``H`` is not symmetric.
* Every follower must be reachable from the leader along arcs (the graph contains a spanning
  tree rooted at the leader); then every eigenvalue of ``H`` has a positive real part
  (``H`` is a non-singular M-matrix). The eigenvalues are complex in general
  (:attr:`Topology.eigenvalues`); :attr:`Topology.lambda_min` and
  :attr:`Topology.lambda_max` are not defined for a directed topology (the analyses built on
  the symmetric ``H`` raise :class:`~platoon_design.errors.NotSupportedError` through them).
* When every follower listens only to vehicles ahead of it (PF, PLF, TPF, TPLF, ...,
  :attr:`Topology.is_lower_triangular`), ``H`` is lower triangular and its eigenvalues are
  its diagonal, the in-degrees: no eigensolver, ``O(N)``.
* ``H`` is *not diagonalisable* in general: for PF, ``H = I − S`` (``S`` the down-shift) is
  one Jordan block of size ``N`` at ``λ = 1``. The closed loop ``I ⊗ A − H ⊗ BK`` is then
  block triangular (Schur form of ``H``) rather than block diagonal: its eigenvalues are
  still those of ``A − λ_l BK`` (stability is still ``max_l ρ(A − λ_l BK) < 1``), but a
  Lyapunov function ``δᵀ(I ⊗ P)δ`` no longer decouples, and transients can grow with ``N``
  before they decay (the certificates of :mod:`platoon_design.synthesis` weight the graph
  part accordingly, see there).

Large platoons: :attr:`Topology.lambda_min` and :attr:`Topology.lambda_max` never form a
dense matrix. A chain (every link between neighbours, ``H`` tridiagonal)
uses Sturm-sequence bisection, ``O(N)``. Other large graphs: ``λ_1`` by shift-invert
Lanczos at 0 (ARPACK, converges to machine precision even when ``λ_1`` is tiny, ``2.5·10⁻⁸``
for BD with ``N = 10⁴``); ``λ_N`` by bisection on banded Cholesky factorisations when the
band is narrow (``O(N b²)`` per step), else Lanczos.
"""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from functools import cached_property

import networkx as nx
import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph
import scipy.sparse.linalg as spla

from . import _serial
from ._checks import as_array, check_int
from .errors import NotSupportedError, TopologyError

__all__ = ["Topology"]

#: Rough memory of one stored link (tuple of two ints, a float, sparse-matrix entries), bytes.
_BYTES_PER_LINK = 400
#: Largest N for a dense eigendecomposition of a general (not triangular) directed H.
_DIRECTED_DENSE_MAX = 3000

#: Bandwidth up to which the banded eigensolver is used for large N.
_BANDED_MAX = 64
#: Size up to which a dense eigendecomposition is used when the band is wide.
_DENSE_MAX = 400


def _fmt_vehicles(vs: Iterable[int]) -> str:
    vs = sorted(set(int(v) for v in vs))
    return ", ".join(str(v) for v in vs[:20]) + (", ..." if len(vs) > 20 else "")


@dataclass(frozen=True, eq=False)
class Topology:
    """Platoon topology with leader pinning (node 0 = leader), undirected or directed.

    Build one with a constructor: :meth:`bidirectional`, :meth:`bidirectional_leader`,
    :meth:`predecessor_following`, :meth:`predecessor_leader_following`,
    :meth:`two_predecessor_following`, :meth:`two_predecessor_leader_following`,
    :meth:`from_edges`, :meth:`from_laplacian` or :meth:`from_graph`. Instances are
    immutable and hashable; every matrix and spectrum is computed lazily and cached.

    Parameters
    ----------
    n : int
        Number of followers ``N``.
    links : tuple of (int, int)
        Undirected: links ``(i, j)`` with ``0 <= i < j <= n``, sorted; ``(0, i)`` is a pin.
        Directed: arcs ``(i, j)``, ``j`` receives from ``i`` (``j >= 1``, ``i != j``).
    weights : tuple of float
        Positive weight of each link, same order.
    directed : bool, default False
        Whether ``links`` are arcs (module docstring).

    Examples
    --------
    >>> topo = Topology.bidirectional(6)
    >>> round(topo.lambda_min, 7), round(topo.lambda_max, 7)
    (0.0581164, 3.7709121)
    >>> topo.pins
    (1,)
    """

    n: int
    links: tuple[tuple[int, int], ...]
    weights: tuple[float, ...] = field(repr=False)
    directed: bool = False

    # ------------------------------------------------------------------ construction
    def __post_init__(self) -> None:
        n = check_int("n", self.n, low=1)
        _check_size("n", n, n)  # the reachability test allocates O(N) arrays
        object.__setattr__(self, "n", n)
        if not isinstance(self.directed, bool):
            raise TypeError(f"directed must be a bool, got {type(self.directed).__name__}")
        links = _parse_links(self.links, n)
        weights = _parse_weights(self.weights)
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
        if self.directed:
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
            raise TopologyError(f"duplicate {'arcs' if self.directed else 'links'} {sorted(dup)}")
        badw = [
            ij for ij, w in zip(links, weights, strict=True) if not (w > 0 and math.isfinite(w))
        ]
        if badw:
            raise TopologyError(
                "link weights must be positive and finite; offending links "
                + ", ".join(f"{i}-{j}" for i, j in badw[:20])
            )
        object.__setattr__(self, "links", links)
        object.__setattr__(self, "weights", weights)
        # reachability from the leader (vectorised, no Python loop over vehicles)
        if links:
            ij = np.asarray(links, dtype=np.int64)
            adj = sp.coo_matrix((np.ones(len(links)), (ij[:, 0], ij[:, 1])), shape=(n + 1, n + 1))
            if self.directed:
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
            how = " along arcs (a spanning tree rooted at the leader)" if self.directed else ""
            raise TopologyError(
                f"every follower must be reachable from the leader (vehicle 0){how}; "
                f"unreachable followers: {_fmt_vehicles(unreached)}"
                + ("; the leader reaches no one (no pin)" if unreached.size == n else "")
            )

    @classmethod
    def bidirectional(cls, n: int) -> Topology:
        """Bidirectional (BD) chain: ``0 – 1 – 2 – … – N``; only follower 1 is pinned.

        ``λ_j(H) = 2 − 2cos((2j − 1)π / (2N + 1))``.

        Parameters
        ----------
        n : int
            Number of followers.
        """
        n = _check_size("n", n, n)
        return cls(n, tuple((i, i + 1) for i in range(n)), (1.0,) * n)

    @classmethod
    def bidirectional_leader(cls, n: int) -> Topology:
        """BD chain plus the leader pinning every follower (BDL).

        Parameters
        ----------
        n : int
            Number of followers.
        """
        n = _check_size("n", n, 2 * n)
        links = [(i, i + 1) for i in range(1, n)] + [(0, i) for i in range(1, n + 1)]
        return cls(n, tuple(links), (1.0,) * len(links))

    @classmethod
    def predecessor_following(cls, n: int, *, r: int = 1) -> Topology:
        """Directed ``r``-predecessor following: follower ``i`` listens to ``i − 1 … i − r``.

        ``r = 1`` is PF (the leader pins follower 1 only), ``r = 2`` TPF (followers 1 and 2
        receive the leader). ``H`` is lower triangular with diagonal ``min(i, r)``, which
        are its eigenvalues; it is not diagonalisable (a Jordan block at ``λ = 1`` for PF).

        Parameters
        ----------
        n : int
            Number of followers.
        r : int, default 1
            Number of predecessors each follower listens to (``1 <= r``).

        Examples
        --------
        >>> t = Topology.predecessor_following(4)
        >>> t.directed, t.is_lower_triangular, t.eigenvalues.real.tolist()
        (True, True, [1.0, 1.0, 1.0, 1.0])
        """
        n = check_int("n", n, low=1)
        r = check_int("r", r, low=1)
        return cls._predecessors(n, r, leader=False)

    @classmethod
    def predecessor_leader_following(cls, n: int, *, r: int = 1) -> Topology:
        """Directed ``r``-predecessor-leader following: ``r`` predecessors plus the leader.

        ``r = 1`` is PLF, ``r = 2`` TPLF: every follower also receives the leader's state.

        Parameters
        ----------
        n : int
            Number of followers.
        r : int, default 1
            Number of predecessors each follower listens to (``1 <= r``).
        """
        n = check_int("n", n, low=1)
        r = check_int("r", r, low=1)
        return cls._predecessors(n, r, leader=True)

    @classmethod
    def two_predecessor_following(cls, n: int) -> Topology:
        """TPF: each follower listens to its two predecessors (``r = 2``).

        Parameters
        ----------
        n : int
            Number of followers.
        """
        return cls.predecessor_following(n, r=2)

    @classmethod
    def two_predecessor_leader_following(cls, n: int) -> Topology:
        """TPLF: two predecessors plus the leader (``r = 2``).

        Parameters
        ----------
        n : int
            Number of followers.
        """
        return cls.predecessor_leader_following(n, r=2)

    @classmethod
    def _predecessors(cls, n: int, r: int, *, leader: bool) -> Topology:
        r = min(r, n)
        _check_size("n", n, n * (r + (1 if leader else 0)))
        j = np.arange(1, n + 1)
        arcs = set()
        for k in range(1, r + 1):  # loop over the r predecessor offsets, not over vehicles
            ok = j - k >= 0
            arcs.update(zip((j[ok] - k).tolist(), j[ok].tolist(), strict=True))
        if leader:
            arcs.update((0, int(v)) for v in j)
        arcs = sorted(arcs)
        return cls(n, tuple(arcs), (1.0,) * len(arcs), directed=True)

    @classmethod
    def from_edges(cls, n: int, edges: Iterable, *, directed: bool = False) -> Topology:
        """Build from links ``(i, j)`` or weighted links ``(i, j, w)``; ``(0, i)`` pins follower i.

        Parameters
        ----------
        n : int
            Number of followers.
        edges : iterable of (i, j) or (i, j, w)
            Links (or, with ``directed=True``, arcs ``i → j``: ``j`` receives from ``i``).
        directed : bool, default False
            Read the pairs as arcs.

        Examples
        --------
        >>> t = Topology.from_edges(6, [(0, 1), (0, 2), (0, 3), (1, 4), (2, 5), (3, 6)])
        >>> round(t.lambda_max, 6)
        2.618034
        >>> Topology.from_edges(3, [(0, 1), (1, 2), (2, 3)], directed=True).is_lower_triangular
        True
        """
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
                raise TypeError(
                    f"each edge must be a tuple (i, j) or (i, j, w), got {e!r}"
                ) from None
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
        return cls(n, tuple(links), tuple(weights), directed=directed)

    @classmethod
    def from_laplacian(cls, Lbar, *, directed: bool = False) -> Topology:
        """Build from the ``(N+1)×(N+1)`` Laplacian ``L̄`` of the appendix (row 0 = leader).

        Parameters
        ----------
        Lbar : array_like, shape (N+1, N+1)
            Symmetric Laplacian; with ``directed=True`` the in-degree Laplacian
            (``L̄_ji = −w_{ij}`` for an arc ``i → j``, rows sum to zero, row 0 zero).
        directed : bool, default False
            Read ``Lbar`` as the Laplacian of a directed graph.
        """
        Lbar = as_array("Lbar", Lbar, shape=(None, None))
        m = Lbar.shape[0]
        if Lbar.shape[1] != m or m < 2:
            raise ValueError(
                f"Lbar must be a square matrix of size N+1 >= 2, got shape {Lbar.shape}"
            )
        if directed is True:
            return cls._from_directed_laplacian(Lbar)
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
        return cls(
            m - 1, tuple(zip(ii.tolist(), jj.tolist(), strict=True)), tuple(off[ii, jj].tolist())
        )

    @classmethod
    def _from_directed_laplacian(cls, Lbar: np.ndarray) -> Topology:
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
        return cls(
            Lbar.shape[0] - 1,
            tuple(zip(ii.tolist(), jj.tolist(), strict=True)),
            tuple(off[jj, ii].tolist()),
            directed=True,
        )

    @classmethod
    def from_graph(cls, G: nx.Graph, *, weight: str = "weight") -> Topology:
        """Build from a :class:`networkx.Graph` or ``DiGraph`` on nodes ``0..N`` (0 = leader).

        Edge attribute ``weight`` (default 1) gives the link weight. A ``DiGraph`` gives a
        directed topology: the edge ``u → v`` means ``v`` receives ``u``'s state.

        Parameters
        ----------
        G : networkx.Graph or networkx.DiGraph
            The communication graph, leader included.
        weight : str, default "weight"
            Edge attribute holding the weight.

        Examples
        --------
        >>> import networkx as nx
        >>> Topology.from_graph(nx.DiGraph([(0, 1), (1, 2), (2, 3)])).pins
        (1,)
        """
        if not isinstance(G, nx.Graph):
            raise TypeError(f"G must be a networkx.Graph, got {type(G).__name__}")
        if G.is_multigraph():
            raise TopologyError("multigraphs are not supported; merge parallel links first")
        nodes = list(G.nodes)
        bad = [v for v in nodes if isinstance(v, bool) or not isinstance(v, numbers.Integral)]
        if bad:
            raise TopologyError(
                f"node labels must be integers 0..N (0 = leader); found {bad[:10]!r}"
            )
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
        return cls.from_edges(n, edges, directed=G.is_directed())

    # ------------------------------------------------------------------ structure
    @property
    def num_links(self) -> int:
        """Number of links, pins included."""
        return len(self.links)

    @property
    def edges(self) -> tuple[tuple[int, int], ...]:
        """Alias of :attr:`links`: all links ``(i, j)`` (``i < j`` when undirected), pins included."""
        return self.links

    @property
    def is_lower_triangular(self) -> bool:
        """``H`` is lower triangular: every follower listens only to vehicles ahead of it.

        Then the eigenvalues of ``H`` are its diagonal (PF, PLF, TPF, TPLF, ...). An undirected
        topology qualifies only without follower links (``H`` diagonal).
        """
        if self.directed:
            return all(i < j for i, j in self.links)
        return not any(i != 0 for i, _ in self.links)

    @property
    def follower_links(self) -> tuple[tuple[int, int], ...]:
        """Links between followers only."""
        return tuple(ij for ij in self.links if ij[0] != 0)

    @property
    def pins(self) -> tuple[int, ...]:
        """Followers that receive the leader's state."""
        return tuple(j for i, j in self.links if i == 0)

    @cached_property
    def graph(self) -> nx.Graph:
        """The whole communication graph (leader included): a networkx Graph, or DiGraph."""
        G = nx.DiGraph() if self.directed else nx.Graph()
        G.add_nodes_from(range(self.n + 1))
        G.add_weighted_edges_from(
            (i, j, w) for (i, j), w in zip(self.links, self.weights, strict=True)
        )
        return G

    @cached_property
    def degrees(self) -> np.ndarray:
        """Number of links of each vehicle ``0..N`` (the leader's pins included)."""
        deg = np.zeros(self.n + 1, dtype=np.int64)
        if self.links:
            ij = np.asarray(self.links)
            np.add.at(deg, ij.ravel(), 1)
        deg.setflags(write=False)
        return deg

    @cached_property
    def bandwidth(self) -> int:
        """Largest ``|i − j|`` over follower links (0 when no follower links)."""
        fl = [abs(j - i) for i, j in self.links if i != 0]
        return max(fl) if fl else 0

    @cached_property
    def Lbar_sparse(self) -> sp.csr_matrix:
        """Sparse ``(N+1)×(N+1)`` Laplacian of the whole graph."""
        m = self.n + 1
        if not self.links:
            return sp.csr_matrix((m, m))
        ij = np.asarray(self.links, dtype=np.int64)
        w = np.asarray(self.weights)
        if self.directed:  # in-degree Laplacian: row j collects the arcs i → j
            A = sp.coo_matrix((w, (ij[:, 1], ij[:, 0])), shape=(m, m)).tocsr()
        else:
            A = sp.coo_matrix((w, (ij[:, 0], ij[:, 1])), shape=(m, m))
            A = (A + A.T).tocsr()
        deg = np.asarray(A.sum(axis=1)).ravel()
        return (sp.diags(deg) - A).tocsr()

    @cached_property
    def H_sparse(self) -> sp.csr_matrix:
        """Sparse ``H = L + D`` (``N×N``)."""
        return self.Lbar_sparse[1:, 1:].tocsr()

    @cached_property
    def Lbar(self) -> np.ndarray:
        """Dense Laplacian ``L̄`` with the leader as row/column 0."""
        return _frozen(self.Lbar_sparse.toarray())

    @cached_property
    def H(self) -> np.ndarray:
        """Dense ``H = L + D``; use :attr:`H_sparse` for large platoons."""
        return _frozen(self.H_sparse.toarray())

    @cached_property
    def D(self) -> np.ndarray:
        """Dense diagonal pinning matrix (pin weights)."""
        d = np.zeros(self.n)
        for (i, j), w in zip(self.links, self.weights, strict=True):
            if i == 0:
                d[j - 1] += w
        return _frozen(np.diag(d))

    @cached_property
    def L(self) -> np.ndarray:
        """Dense Laplacian of the follower graph."""
        return _frozen(self.H - self.D)

    # ------------------------------------------------------------------ spectra
    def _band(self) -> np.ndarray:
        """Lower band storage of H for :func:`scipy.linalg.eig_banded`."""
        b, n = self.bandwidth, self.n
        ab = np.zeros((b + 1, n))
        Hc = self.H_sparse.tocoo()
        low = Hc.row >= Hc.col
        r, c, v = Hc.row[low], Hc.col[low], Hc.data[low]
        ab[r - c, c] = v
        return ab

    def _extreme(self, which: str) -> float:
        return _extreme_eig(
            self.H_sparse if self.n > _DENSE_MAX or self.bandwidth <= 1 else self.H,
            self.bandwidth,
            which,
            shift=0.0,
        )

    def _undirected_only(self, what: str) -> None:
        if self.directed:
            raise NotSupportedError(
                f"{what} is defined for undirected topologies only: H of a directed topology "
                "is not symmetric and its eigenvalues are complex (use Topology.eigenvalues); "
                "analyses built on the extreme eigenvalues of a symmetric H (Lemma 1's closed "
                "form, the endpoint and convexity lemmas) do not apply to it yet"
            )

    @cached_property
    def lambda_min(self) -> float:
        """Smallest eigenvalue ``λ_1`` of ``H`` (no dense eigendecomposition for large N).

        Undirected topologies only (:class:`~platoon_design.errors.NotSupportedError`
        otherwise).
        """
        self._undirected_only("lambda_min")
        return self._extreme("min")

    @cached_property
    def lambda_max(self) -> float:
        """Largest eigenvalue ``λ_N`` of ``H`` (no dense eigendecomposition for large N).

        Undirected topologies only (:class:`~platoon_design.errors.NotSupportedError`
        otherwise).
        """
        self._undirected_only("lambda_max")
        return self._extreme("max")

    @cached_property
    def eigenvalues(self) -> np.ndarray:
        """All eigenvalues of ``H``.

        Undirected: real, ascending (banded solver when the band is narrow). Directed: complex,
        sorted by real then imaginary part; the diagonal of ``H`` when it is lower triangular
        (``O(N)``), else a dense eigendecomposition (``N <= 3000``).
        """
        if self.directed:
            return _frozen(self._directed_eigenvalues())
        if self.bandwidth <= _BANDED_MAX and self.n > _DENSE_MAX:
            ev = sla.eig_banded(self._band(), lower=True, eigvals_only=True)
        else:
            ev = np.linalg.eigvalsh(self.H)
        return _frozen(np.sort(ev))

    def _directed_eigenvalues(self) -> np.ndarray:
        if self.is_lower_triangular:
            ev = self.H_sparse.diagonal().astype(complex)
        elif self.n <= _DIRECTED_DENSE_MAX:
            ev = np.linalg.eigvals(self.H).astype(complex)
        else:
            raise NotSupportedError(
                f"the eigenvalues of a directed H with N = {self.n} > {_DIRECTED_DENSE_MAX} "
                "followers that is not lower triangular need a dense eigendecomposition; "
                "not supported yet"
            )
        return ev[np.lexsort((ev.imag, ev.real))]

    @cached_property
    def schur_form(self) -> tuple[np.ndarray, np.ndarray]:
        """Complex Schur form ``(T, U)`` of ``H``: ``H = U T U*``, ``T`` upper triangular.

        The eigenvalues of ``H`` are the diagonal of ``T``; used by the certificates of a
        directed topology whose ``H`` is not triangular (dense, ``O(N³)``).
        """
        T, U = sla.schur(self.H.astype(complex), output="complex")
        return _frozen(T), _frozen(U)

    @cached_property
    def laplacian_eigenvalues(self) -> np.ndarray:
        """All eigenvalues of ``L̄`` (``N+1`` values, ascending, the first is 0)."""
        self._undirected_only("laplacian_eigenvalues")
        return _frozen(np.sort(np.linalg.eigvalsh(self.Lbar)))

    @cached_property
    def laplacian_bandwidth(self) -> int:
        """Largest ``|i − j|`` over all links of ``L̄``, pins included."""
        return max((j - i for i, j in self.links), default=0)

    def laplacian_extremes(self) -> tuple[float, float]:
        """``(λ̄_2, λ̄_{N+1})``: algebraic connectivity and largest eigenvalue of ``L̄``.

        No dense eigendecomposition for large platoons:

        * ``λ̄_{N+1}`` as :attr:`lambda_max` (tridiagonal, banded Cholesky bisection or Lanczos);
        * ``λ̄_2``: when ``L̄`` itself is tridiagonal, Sturm bisection; when the follower graph
          is a chain (``H`` tridiagonal, any pins — BD, BDL, …), the secular equation
          ``f(μ) = d₀ − μ − bᵀ(H − μI)⁻¹b = 0`` (``d₀`` the leader's degree, ``b`` the pin
          weights), whose root in ``(λ_1, λ_2)`` is ``λ̄_2`` by Cauchy interlacing
          ``λ_1 ≤ λ̄_2 ≤ λ_2``; ``f`` is strictly decreasing there, so Brent's method with
          ``λ_1, λ_2`` from Sturm bisection finds it to machine precision. Otherwise
          shift-invert Lanczos at ``−λ_1/2`` (a :class:`~platoon_design.errors.SolverError`
          if it does not converge; ``spectrum="pinned"`` in the synthesis avoids ``L̄``).
        """
        self._undirected_only("laplacian_extremes")
        if "laplacian_eigenvalues" in self.__dict__ or (
            self.n + 1 <= _DENSE_MAX and self.laplacian_bandwidth > 1
        ):
            ev = self.laplacian_eigenvalues
            return float(ev[1]), float(ev[-1])
        Ls = self.Lbar_sparse
        hi = _extreme_eig(Ls, self.laplacian_bandwidth, "max")
        if self.laplacian_bandwidth <= 1:
            return _tridiag_eig(Ls, 1), hi
        if self.bandwidth <= 1 and self.n >= 2:
            return self._secular_lambda2(), hi
        if self.n + 1 <= 2000:
            ev = self.laplacian_eigenvalues
            return float(ev[1]), float(ev[-1])
        try:
            vals = spla.eigsh(
                Ls.tocsc(),
                k=2,
                sigma=-0.5 * self.lambda_min,
                which="LM",
                return_eigenvectors=False,
                tol=1e-12,
                maxiter=2000,
            )
        except spla.ArpackNoConvergence as exc:
            from .errors import SolverError

            raise SolverError(
                f"Lanczos did not converge for λ̄_2 of this {self.n}-follower topology (clustered "
                "spectrum); use spectrum='pinned' (H's eigenvalues) in the synthesis"
            ) from exc
        return float(np.sort(vals)[1]), hi

    def _secular_lambda2(self) -> float:
        """λ̄₂ from the secular equation when ``H`` is tridiagonal (see :meth:`laplacian_extremes`).

        With ``H v_k = λ_k v_k`` and ``c_k = (bᵀv_k)²``, ``f(μ) = d₀ − μ − Σ c_k/(λ_k − μ)``.
        If ``c_1 = 0``, ``λ_1`` itself is an eigenvalue of ``L̄`` (eigenvector ``(0, v_1)``) and
        ``λ̄_2 = λ_1``; if ``c_2 = 0`` and ``f`` has no root below ``λ_2``, ``λ̄_2 = λ_2``
        (e.g. BDL, where ``b`` is constant and orthogonal to every ``v_k`` but ``v_1``).
        """
        from scipy.optimize import brentq

        H = self.H_sparse
        d, e = H.diagonal(), H.diagonal(1)
        (lam1, lam2), V = sla.eigh_tridiagonal(d, e, select="i", select_range=(0, 1))
        b = np.zeros(self.n)
        pins = [(j - 1, w) for (i, j), w in zip(self.links, self.weights, strict=True) if i == 0]
        np.add.at(b, [k for k, _ in pins], [w for _, w in pins])
        d0 = float(b.sum())
        c = (b @ V) ** 2
        tiny = 1e-20 * float(b @ b)
        if c[0] <= tiny:
            return float(lam1)
        Hc = H.tocsc()
        eye = sp.identity(self.n, format="csc")

        def f(mu):
            return d0 - mu - float(b @ spla.spsolve(Hc - mu * eye, b))

        gap = lam2 - lam1
        lo = lam1 + 1e-9 * gap
        up = lam2 - (1e-9 * gap if c[1] > tiny else 0.0)
        if gap <= 0 or f(up) >= 0:
            return float(lam2)
        return float(
            brentq(f, lo, up, xtol=1e-15 * max(1.0, abs(lam2)), rtol=4 * np.finfo(float).eps)
        )

    # ------------------------------------------------------------------ protocol
    def _key(self):
        if self.directed:
            return (self.n, self.links, self.weights, True)
        return (self.n, self.links, self.weights)

    def __eq__(self, other) -> bool:
        return isinstance(other, Topology) and self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def __repr__(self) -> str:
        wt = "" if all(w == 1.0 for w in self.weights) else ", weighted"
        if self.directed:
            tri = ", lower triangular" if self.is_lower_triangular else ""
            return (
                f"Topology(n={self.n}, arcs={self.num_links}, pins={_fmt_list(self.pins)}"
                f"{wt}, directed{tri})"
            )
        return (
            f"Topology(n={self.n}, links={self.num_links}, pins={list(self.pins)}{wt}, "
            f"lambda_min={self.lambda_min:.6g}, lambda_max={self.lambda_max:.6g})"
        )

    def to_dict(self) -> dict:
        """JSON-serialisable representation (links include the pins; ``directed`` when true)."""
        return _serial.to_dict(self, omit_default=("directed",))

    @classmethod
    def from_dict(cls, data: dict) -> Topology:
        """Inverse of :meth:`to_dict` (bad data: :class:`TopologyError` naming the key)."""
        return _serial.from_dict(cls, data, error=TopologyError)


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


def _memory_budget() -> int:
    """Half the physical memory available now (bytes), or 4 GiB when unknown."""
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")) // 2
    except (ValueError, OSError, AttributeError):
        return 4 << 30


def _check_size(name: str, n, n_links: int) -> int:
    """Validate ``n`` and refuse topologies whose links would not fit in memory."""
    n = check_int(name, n, low=1)
    need = int(n_links) * _BYTES_PER_LINK
    budget = _memory_budget()
    if need > budget:
        raise TopologyError(
            f"{name}={n} followers need about {need / 2**30:.3g} GiB for {n_links} links "
            f"(≈ {_BYTES_PER_LINK} B each), more than half the available memory "
            f"({budget / 2**30:.3g} GiB)"
        )
    return n


def _tridiag_eig(M: sp.spmatrix, k: int) -> float:
    """``k``-th smallest eigenvalue (0-based) of a symmetric tridiagonal sparse matrix (LAPACK stebz)."""
    d = M.diagonal()
    e = M.diagonal(1) if M.shape[0] > 1 else np.zeros(0)
    return float(sla.eigvalsh_tridiagonal(d, e, select="i", select_range=(k, k))[0])


def _band_lower(M: sp.spmatrix, b: int) -> np.ndarray:
    """Lower band storage ``ab[i - j, j] = M[i, j]`` of a symmetric sparse matrix."""
    C = M.tocoo()
    low = C.row >= C.col
    ab = np.zeros((b + 1, M.shape[0]))
    ab[C.row[low] - C.col[low], C.col[low]] = C.data[low]
    return ab


def _max_eig_banded(M: sp.spmatrix, b: int) -> float:
    """Largest eigenvalue of a symmetric banded matrix by bisection on definiteness.

    ``σI − M ≻ 0`` exactly when ``σ > λ_max``; each test is a banded Cholesky
    factorisation, ``O(N b²)``, and is backward stable, so about 55 halvings of the
    Gershgorin bracket give ``λ_max`` to a few ulps of ``‖M‖``. No dense matrix, no
    iteration whose speed depends on eigenvalue gaps (Lanczos stalls on the clustered top
    of the spectrum of long platoons).
    """
    ab = -_band_lower(M, b)
    diag = M.diagonal()
    absrow = np.asarray(abs(M).sum(axis=1)).ravel()
    lo = float(diag.max())
    hi = float((diag + (absrow - np.abs(diag))).max())  # Gershgorin
    hi = max(hi, lo)
    for _ in range(200):
        if hi - lo <= 4 * np.finfo(float).eps * max(abs(hi), 1.0):
            break
        mid = 0.5 * (lo + hi)
        ab[0] = mid - diag
        try:
            sla.cholesky_banded(ab, lower=True, check_finite=False)
        except np.linalg.LinAlgError:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _extreme_eig(M, bandwidth: int, which: str, *, shift: float = 0.0) -> float:
    """Smallest (``which="min"``) or largest eigenvalue of a symmetric matrix.

    Tridiagonal: bisection on the Sturm sequence, ``O(N)``. Dense (small N): ``eigvalsh``.
    Banded (``b <= 64``), largest: bisection on banded Cholesky (:func:`_max_eig_banded`).
    Otherwise ARPACK: shift-invert Lanczos at ``shift`` for the smallest (the matrix minus
    ``shift`` must be non-singular, true for positive definite ``H``), Lanczos for the largest.
    """
    n = M.shape[0]
    if bandwidth <= 1 and sp.issparse(M):
        return _tridiag_eig(M, 0 if which == "min" else n - 1)
    if not sp.issparse(M) or n <= _DENSE_MAX:
        ev = np.linalg.eigvalsh(M.toarray() if sp.issparse(M) else M)
        return float(ev[0] if which == "min" else ev[-1])
    if which == "max":
        if bandwidth <= _BANDED_MAX:
            return _max_eig_banded(M, bandwidth)
        return float(spla.eigsh(M, k=1, which="LA", return_eigenvectors=False, tol=1e-14)[0])
    return float(
        spla.eigsh(M.tocsc(), k=1, sigma=shift, which="LM", return_eigenvectors=False, tol=0)[0]
    )


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a
