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
  before they decay (the certificates of :mod:`platoon_design.gains.synthesis` weight the graph
  part accordingly, see there).

Large platoons: :attr:`Topology.lambda_min` and :attr:`Topology.lambda_max` never form a
dense matrix (Sturm bisection, banded Cholesky bisection or Lanczos: ``platoon_design._eigen``).
Input validation and parsing live in ``platoon_design._topology_parse``.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from . import _eigen, _memory, _serial
from . import _topology_parse as _parse
from ._checks import check_int, check_real
from ._eigen import _frozen
from ._eigen import _max_eig_banded as _max_eig_banded  # re-exported (graph_certificates)
from ._lazy import lazy_module
from ._topology_parse import _fmt_list
from .errors import NotSupportedError, ResourceLimitError, TopologyError

if TYPE_CHECKING:
    import networkx as nx

__all__ = ["Topology"]

#: scipy.sparse is imported on first use: small platoons build their matrices dense and never
#: need it (``platoon-design design --n 6`` start-up, issue 23)
sp = lazy_module("scipy.sparse")

#: Largest ``N`` whose dense ``L̄``/``H`` are built from the links directly (no sparse matrix).
_DENSE_BUILD_MAX = 400

#: Rough memory of one stored link (tuple of two ints, a float, sparse-matrix entries), bytes.
_BYTES_PER_LINK = 400


@dataclass(frozen=True, eq=False)
class Topology(_serial.Record):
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

    _codec_write = _serial.codec(omit_default=("directed",))  # links include the pins
    _codec_read = _serial.codec(error=TopologyError)

    # ------------------------------------------------------------------ construction
    def __post_init__(self) -> None:
        n = check_int("n", self.n, low=1)
        _check_size("n", n, n)  # the reachability test allocates O(N) arrays
        object.__setattr__(self, "n", n)
        links, weights = _parse.validate_links(n, self.links, self.weights, self.directed)
        object.__setattr__(self, "links", links)
        object.__setattr__(self, "weights", weights)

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
    def predecessor_leader_following(
        cls, n: int, *, r: int = 1, leader_weight: float = 1.0
    ) -> Topology:
        """Directed ``r``-predecessor-leader following: ``r`` predecessors plus the leader.

        ``r = 1`` is PLF, ``r = 2`` TPLF: every follower also receives the leader's state.

        Parameters
        ----------
        n : int
            Number of followers.
        r : int, default 1
            Number of predecessors each follower listens to (``1 <= r``).
        leader_weight : float, default 1.0
            Weight ``ε > 0`` of the leader's arc to the followers ``i > r`` (for ``i ≤ r`` the
            leader is a predecessor, weight 1): a weighted PLF, the string-stable family of
            :func:`~platoon_design.safety.design_string_stable`.

        Examples
        --------
        >>> t = Topology.predecessor_leader_following(3, leader_weight=0.01)
        >>> t.H.tolist()
        [[1.0, 0.0, 0.0], [-1.0, 1.01, 0.0], [0.0, -1.0, 1.01]]
        """
        n = check_int("n", n, low=1)
        r = check_int("r", r, low=1)
        w = check_real("leader_weight", leader_weight, low=0.0, low_open=True)
        return cls._predecessors(n, r, leader=True, leader_weight=w)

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
    def _predecessors(cls, n: int, r: int, *, leader: bool, leader_weight: float = 1.0) -> Topology:
        r = min(r, n)
        _check_size("n", n, n * (r + (1 if leader else 0)))
        # vectorised, O(N r) (no set of tuples, no re-validation): arc (j − k, j) for the r
        # offsets k, plus (0, j) for every j when the leader is heard; j − k = 0 is the pin
        j = np.arange(1, n + 1, dtype=np.int64)
        src = [j[k - 1 :] - k for k in range(1, r + 1)]  # j − k ≥ 0 needs j ≥ k
        dst = [j[k - 1 :] for k in range(1, r + 1)]
        if leader:
            src.append(np.zeros(n, dtype=np.int64))
            dst.append(j)
        i_all, j_all = np.concatenate(src), np.concatenate(dst)
        keep = np.ones(i_all.size, dtype=bool)
        if leader:  # (0, j) for j ≤ r is already an offset arc: drop the duplicate
            keep[-n:] = j > r
        i_all, j_all = i_all[keep], j_all[keep]
        order = np.lexsort((j_all, i_all))
        arcs = tuple(zip(i_all[order].tolist(), j_all[order].tolist(), strict=True))
        if leader_weight == 1.0:
            return cls._trusted(n, arcs, (1.0,) * len(arcs), directed=True)
        # the leader's arcs (0, j), j > r (a predecessor arc for j <= r), carry leader_weight
        wts = np.where((i_all[order] == 0) & (j_all[order] > r), float(leader_weight), 1.0)
        return cls._trusted(n, arcs, tuple(wts.tolist()), directed=True)

    @classmethod
    def _trusted(cls, n: int, links: tuple, weights: tuple, *, directed: bool = False) -> Topology:
        """A topology from links the package generated itself: sorted ``(i, j)`` tuples of
        Python ints, unique, in range, positive float weights, every follower reachable.

        No re-validation (``O(N)`` Python work that dominates large constructors, e.g. 20 s
        for ``predecessor_leader_following(10**6, r=2)``); the size is still checked. The
        callers guarantee the invariants: the vectorised predecessor arcs, the link sets of
        the topology search (feasible by construction).
        """
        n = _check_size("n", n, len(links))
        top = object.__new__(cls)
        object.__setattr__(top, "n", n)
        object.__setattr__(top, "links", links)
        object.__setattr__(top, "weights", weights)
        object.__setattr__(top, "directed", directed)
        return top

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
        n, links, weights, directed = _parse.from_edges(n, edges, directed)
        return cls(n, links, weights, directed=directed)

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
        return cls(*_parse.from_laplacian(Lbar, directed))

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
        n, edges, directed = _parse.graph_edges(G, weight)
        return cls.from_edges(n, edges, directed=directed)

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

    @cached_property
    def topological_order(self) -> tuple[int, ...] | None:
        """Rows of ``H`` in an order that makes it lower triangular, or ``None`` (a cycle).

        Directed topologies: a topological order of the follower graph (Kahn's algorithm,
        the smallest label first), as 0-based indices into ``H`` (follower ``j`` is index
        ``j − 1``): with ``o`` this tuple, ``H[o][:, o]`` is lower triangular. It is the
        identity exactly when :attr:`is_lower_triangular`, and PF, PLF, TPF and TPLF with
        any labelling get back their natural labelling (their order is unique). ``None``
        when the follower graph has a cycle. An undirected topology: the identity when ``H``
        is diagonal, else ``None``.

        Examples
        --------
        >>> Topology.from_edges(3, [(0, 2), (2, 3), (3, 1)], directed=True).topological_order
        (1, 2, 0)
        """
        import heapq

        n = self.n
        if not self.directed:
            return tuple(range(n)) if self.is_lower_triangular else None
        succ: list[list[int]] = [[] for _ in range(n)]
        indeg = [0] * n
        for i, j in self.links:
            if i:
                succ[i - 1].append(j - 1)
                indeg[j - 1] += 1
        ready = [k for k in range(n) if not indeg[k]]
        heapq.heapify(ready)
        order = []
        while ready:
            k = heapq.heappop(ready)
            order.append(k)
            for s in succ[k]:
                indeg[s] -= 1
                if not indeg[s]:
                    heapq.heappush(ready, s)
        return tuple(order) if len(order) == n else None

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
        import networkx as nx  # only here: importing the package does not load networkx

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
        """Dense Laplacian ``L̄`` with the leader as row/column 0 (a
        :class:`~platoon_design.errors.ResourceLimitError` when it would not fit)."""
        _check_dense("Lbar", self.n + 1, 8)
        if self.n <= _DENSE_BUILD_MAX:
            return _frozen(_dense_laplacian(self))
        return _frozen(self.Lbar_sparse.toarray())

    @cached_property
    def H(self) -> np.ndarray:
        """Dense ``H = L + D``; use :attr:`H_sparse` for large platoons (a
        :class:`~platoon_design.errors.ResourceLimitError` when it would not fit)."""
        _check_dense("H", self.n, 8)
        if self.n <= _DENSE_BUILD_MAX:
            return _frozen(self.Lbar[1:, 1:].copy())
        return _frozen(self.H_sparse.toarray())

    @cached_property
    def D(self) -> np.ndarray:
        """Dense diagonal pinning matrix (pin weights)."""
        _check_dense("D", self.n, 8)
        d = np.zeros(self.n)
        if self.links:  # vectorised over the links
            ij = np.asarray(self.links, dtype=np.int64)
            pin = ij[:, 0] == 0
            np.add.at(d, ij[pin, 1] - 1, np.asarray(self.weights, dtype=float)[pin])
        return _frozen(np.diag(d))

    @cached_property
    def L(self) -> np.ndarray:
        """Dense Laplacian of the follower graph."""
        return _frozen(self.H - self.D)

    # ------------------------------------------------------------------ spectra
    def _extreme(self, which: str) -> float:
        return _eigen.h_extreme(self, which)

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
        return _frozen(_eigen.h_eigenvalues(self))

    @cached_property
    def schur_form(self) -> tuple[np.ndarray, np.ndarray]:
        """Complex Schur form ``(T, U)`` of ``H``: ``H = U T U*``, ``T`` upper triangular.

        The eigenvalues of ``H`` are the diagonal of ``T``; used by the certificates of a
        directed topology whose ``H`` is not triangular (dense, ``O(N³)``).
        """
        _check_dense("schur_form", self.n, 16 * 4)  # T, U, the complex copy, LAPACK work
        import scipy.linalg as sla  # only here: importing it costs start-up (issue 23)

        T, U = sla.schur(self.H.astype(complex), output="complex")
        return _frozen(T), _frozen(U)

    @cached_property
    def laplacian_eigenvalues(self) -> np.ndarray:
        """All eigenvalues of ``L̄`` (``N+1`` values, ascending, the first is 0)."""
        self._undirected_only("laplacian_eigenvalues")
        _check_dense("laplacian_eigenvalues", self.n + 1, 8 * 2)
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
        return _eigen.laplacian_extremes(self)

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


class _TopologySizeError(ResourceLimitError, TopologyError):
    """A topology too large for the memory this process may use: a
    :class:`~platoon_design.errors.ResourceLimitError` (the documented type), and still a
    :class:`~platoon_design.errors.TopologyError` for callers who caught that before."""


def _dense_laplacian(topo: Topology) -> np.ndarray:
    """Dense ``L̄`` built from the links, entry for entry the same floats as
    ``Lbar_sparse.toarray()`` (so every eigenvalue computed from it keeps its bits).

    The degrees are the sparse route's row sums: SciPy reduces each CSR row's stored values
    (the nonzero weights in increasing column order) with :func:`numpy.add.reduceat`, whose
    pairwise grouping depends on the number of terms; the same call on the same compacted
    values repeats it (a dense row sum would group the zeros in too).
    """
    m = topo.n + 1
    W = np.zeros((m, m))
    if topo.links:
        ij = np.asarray(topo.links, dtype=np.int64)
        w = np.asarray(topo.weights, dtype=float)
        if topo.directed:  # in-degree Laplacian: row j collects the arcs i → j
            np.add.at(W, (ij[:, 1], ij[:, 0]), w)
        else:
            np.add.at(W, (ij[:, 0], ij[:, 1]), w)
            W = W + W.T
    nz = W != 0.0
    counts = nz.sum(axis=1)
    deg = np.zeros(m)
    rows = np.flatnonzero(counts)
    if rows.size:
        starts = np.cumsum(counts) - counts
        deg[rows] = np.add.reduceat(W[nz], starts[rows])
    return np.diag(deg) - W


def _memory_budget() -> int:
    """Half the memory this process may still allocate (bytes): physical memory, its own
    ``RLIMIT_AS``/``RLIMIT_DATA`` and its cgroup's limit (:mod:`platoon_design._memory`)."""
    return _memory.memory_budget()


def _check_dense(what: str, m: int, bytes_per_entry: int) -> None:
    """Refuse an ``m×m`` dense matrix (``bytes_per_entry`` per entry, work arrays included)
    that would not fit, before allocating it."""
    need = m * m * bytes_per_entry
    budget = _memory_budget()
    if need > budget:
        raise _TopologySizeError(
            f"n={m if what in ('H', 'D', 'schur_form') else m - 1} followers: the dense "
            f"{what} ({m}×{m}) needs about {need / 2**30:.3g} GiB, more than half the available "
            f"memory ({budget / 2**30:.3g} GiB); use the sparse H_sparse / Lbar_sparse or "
            "lambda_min / lambda_max (no dense matrix)"
        )


def _check_size(name: str, n, n_links: int) -> int:
    """Validate ``n`` and refuse topologies whose links would not fit in memory."""
    n = check_int(name, n, low=1)
    need = int(n_links) * _BYTES_PER_LINK
    budget = _memory_budget()
    if need > budget:
        raise _TopologySizeError(
            f"{name}={n} followers need about {need / 2**30:.3g} GiB for {n_links} links "
            f"(≈ {_BYTES_PER_LINK} B each), more than half the available memory "
            f"({budget / 2**30:.3g} GiB)"
        )
    return n
