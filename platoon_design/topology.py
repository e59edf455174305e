"""Communication topology of a platoon: undirected follower graph plus leader pinning.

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
from collections.abc import Iterable
from dataclasses import dataclass, field
from functools import cached_property

import networkx as nx
import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph
import scipy.sparse.linalg as spla

from ._checks import as_array, check_int
from .errors import TopologyError

__all__ = ["Topology"]

#: Bandwidth up to which the banded eigensolver is used for large N.
_BANDED_MAX = 64
#: Size up to which a dense eigendecomposition is used when the band is wide.
_DENSE_MAX = 400


def _fmt_vehicles(vs: Iterable[int]) -> str:
    vs = sorted(set(int(v) for v in vs))
    return ", ".join(str(v) for v in vs[:20]) + (", ..." if len(vs) > 20 else "")


@dataclass(frozen=True, eq=False)
class Topology:
    """Undirected platoon topology with leader pinning (node 0 = leader).

    Build one with a constructor: :meth:`bidirectional`, :meth:`bidirectional_leader`,
    :meth:`from_edges`, :meth:`from_laplacian` or :meth:`from_graph`. Instances are
    immutable and hashable; every matrix and spectrum is computed lazily and cached.

    Parameters
    ----------
    n : int
        Number of followers ``N``.
    links : tuple of (int, int)
        Links ``(i, j)`` with ``0 <= i < j <= n``, sorted; ``(0, i)`` is a pin.
    weights : tuple of float
        Positive weight of each link, same order.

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

    # ------------------------------------------------------------------ construction
    def __post_init__(self) -> None:
        n = check_int("n", self.n, low=1)
        object.__setattr__(self, "n", n)
        links = tuple((int(i), int(j)) for i, j in self.links)
        weights = tuple(float(w) for w in self.weights)
        if len(links) != len(weights):
            raise ValueError("links and weights must have the same length")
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
        if any(i > j for i, j in links):
            raise ValueError("links must be given as (i, j) with i < j")
        if len(set(links)) != len(links):
            dup = [ij for ij in links if links.count(ij) > 1]
            raise TopologyError(f"duplicate links {sorted(set(dup))}")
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
            _, labels = csgraph.connected_components(adj, directed=False)
            unreached = np.flatnonzero(labels != labels[0])
        else:
            unreached = np.arange(1, n + 1)
        if unreached.size:
            raise TopologyError(
                "every follower must be reachable from the leader (vehicle 0); "
                f"unreachable followers: {_fmt_vehicles(unreached)}"
            )

    @classmethod
    def bidirectional(cls, n: int) -> Topology:
        """Bidirectional (BD) chain: ``0 – 1 – 2 – … – N``; only follower 1 is pinned.

        ``λ_j(H) = 2 − 2cos((2j − 1)π / (2N + 1))``.
        """
        n = check_int("n", n, low=1)
        return cls(n, tuple((i, i + 1) for i in range(n)), (1.0,) * n)

    @classmethod
    def bidirectional_leader(cls, n: int) -> Topology:
        """BD chain plus the leader pinning every follower (BDL)."""
        n = check_int("n", n, low=1)
        links = [(i, i + 1) for i in range(1, n)] + [(0, i) for i in range(1, n + 1)]
        return cls(n, tuple(links), (1.0,) * len(links))

    @classmethod
    def from_edges(cls, n: int, edges: Iterable) -> Topology:
        """Build from links ``(i, j)`` or weighted links ``(i, j, w)``; ``(0, i)`` pins follower i.

        Examples
        --------
        >>> t = Topology.from_edges(6, [(0, 1), (0, 2), (0, 3), (1, 4), (2, 5), (3, 6)])
        >>> round(t.lambda_max, 6)
        2.618034
        """
        n = check_int("n", n, low=1)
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
            links.append((min(i, j), max(i, j)))
            weights.append(float(w))
        return cls(n, tuple(links), tuple(weights))

    @classmethod
    def from_laplacian(cls, Lbar) -> Topology:
        """Build from the ``(N+1)×(N+1)`` Laplacian ``L̄`` of the appendix (row 0 = leader)."""
        Lbar = as_array("Lbar", Lbar, shape=(None, None))
        m = Lbar.shape[0]
        if Lbar.shape[1] != m or m < 2:
            raise ValueError(
                f"Lbar must be a square matrix of size N+1 >= 2, got shape {Lbar.shape}"
            )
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
    def from_graph(cls, G: nx.Graph, *, weight: str = "weight") -> Topology:
        """Build from an undirected :class:`networkx.Graph` on nodes ``0..N`` (0 = leader).

        Edge attribute ``weight`` (default 1) gives the link weight.
        """
        if not isinstance(G, nx.Graph):
            raise TypeError(f"G must be a networkx.Graph, got {type(G).__name__}")
        if G.is_directed():
            raise TopologyError("the communication graph must be undirected; got a directed graph")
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
        return cls.from_edges(n, edges)

    # ------------------------------------------------------------------ structure
    @property
    def num_links(self) -> int:
        """Number of links, pins included."""
        return len(self.links)

    @property
    def edges(self) -> tuple[tuple[int, int], ...]:
        """Alias of :attr:`links`: all undirected links ``(i, j)``, ``i < j``, pins included."""
        return self.links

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
        """The whole communication graph (leader included) as a networkx Graph (a copy)."""
        G = nx.Graph()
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
        fl = [j - i for i, j in self.links if i != 0]
        return max(fl) if fl else 0

    @cached_property
    def Lbar_sparse(self) -> sp.csr_matrix:
        """Sparse ``(N+1)×(N+1)`` Laplacian of the whole graph."""
        m = self.n + 1
        if not self.links:
            return sp.csr_matrix((m, m))
        ij = np.asarray(self.links, dtype=np.int64)
        w = np.asarray(self.weights)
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

    @cached_property
    def lambda_min(self) -> float:
        """Smallest eigenvalue ``λ_1`` of ``H`` (no dense eigendecomposition for large N)."""
        return self._extreme("min")

    @cached_property
    def lambda_max(self) -> float:
        """Largest eigenvalue ``λ_N`` of ``H`` (no dense eigendecomposition for large N)."""
        return self._extreme("max")

    @cached_property
    def eigenvalues(self) -> np.ndarray:
        """All eigenvalues of ``H``, ascending (banded solver when the band is narrow)."""
        if self.bandwidth <= _BANDED_MAX and self.n > _DENSE_MAX:
            ev = sla.eig_banded(self._band(), lower=True, eigvals_only=True)
        else:
            ev = np.linalg.eigvalsh(self.H)
        return _frozen(np.sort(ev))

    @cached_property
    def laplacian_eigenvalues(self) -> np.ndarray:
        """All eigenvalues of ``L̄`` (``N+1`` values, ascending, the first is 0)."""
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
        return (self.n, self.links, self.weights)

    def __eq__(self, other) -> bool:
        return isinstance(other, Topology) and self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def __repr__(self) -> str:
        wt = "" if all(w == 1.0 for w in self.weights) else ", weighted"
        return (
            f"Topology(n={self.n}, links={self.num_links}, pins={list(self.pins)}{wt}, "
            f"lambda_min={self.lambda_min:.6g}, lambda_max={self.lambda_max:.6g})"
        )

    def to_dict(self) -> dict:
        """JSON-serialisable representation (links include the pins)."""
        return {
            "n": self.n,
            "links": [list(ij) for ij in self.links],
            "weights": list(self.weights),
        }

    @classmethod
    def from_dict(cls, data: dict) -> Topology:
        """Inverse of :meth:`to_dict`."""
        return cls(
            int(data["n"]),
            tuple(tuple(ij) for ij in data["links"]),
            tuple(float(w) for w in data["weights"]),
        )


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
