"""Directed topologies (issue 14): structure from the definitions, spectra, typed errors."""

from __future__ import annotations

import json

import networkx as nx
import numpy as np
import pytest

from platoon_design import Topology, TopologyError
from platoon_design.errors import NotSupportedError


def in_degree_H(n: int, arcs) -> np.ndarray:
    """H = L + D from the definition: row j collects −w for every arc i → j (i ≥ 1)."""
    H = np.zeros((n, n))
    for i, j, w in arcs:
        H[j - 1, j - 1] += w
        if i:
            H[j - 1, i - 1] -= w
    return H


def predecessor_arcs(n, r, leader):
    arcs = {(j - k, j) for j in range(1, n + 1) for k in range(1, r + 1) if j - k >= 0}
    if leader:
        arcs |= {(0, j) for j in range(1, n + 1)}
    return [(i, j, 1.0) for i, j in sorted(arcs)]


@pytest.mark.parametrize("n", [1, 2, 7])
@pytest.mark.parametrize("r", [1, 2, 3])
@pytest.mark.parametrize("leader", [False, True])
def test_predecessor_families_match_definition(n, r, leader):
    build = Topology.predecessor_leader_following if leader else Topology.predecessor_following
    t = build(n, r=r)
    assert t.directed and t.is_lower_triangular
    np.testing.assert_array_equal(t.H, in_degree_H(n, predecessor_arcs(n, r, leader)))
    # lower triangular: the eigenvalues are the diagonal, no eigensolver
    np.testing.assert_array_equal(np.sort(t.eigenvalues.real), np.sort(np.diag(t.H)))
    assert np.all(t.eigenvalues.imag == 0)


def test_named_constructors():
    assert Topology.two_predecessor_following(5) == Topology.predecessor_following(5, r=2)
    assert Topology.two_predecessor_leader_following(5) == Topology.predecessor_leader_following(
        5, r=2
    )
    assert Topology.predecessor_following(4).pins == (1,)
    assert Topology.predecessor_leader_following(4).pins == (1, 2, 3, 4)


def test_pf_is_not_diagonalisable():
    """PF: H − I is the down-shift (nilpotent of index N): one Jordan block at λ = 1."""
    n = 6
    H = Topology.predecessor_following(n).H
    Nil = H - np.eye(n)
    assert np.linalg.matrix_rank(Nil) == n - 1
    assert np.any(np.linalg.matrix_power(Nil, n - 1)) and not np.any(np.linalg.matrix_power(Nil, n))


def test_general_directed_spectrum_is_dense_eigvals():
    arcs = [(0, 1, 1.0), (1, 2, 2.0), (2, 3, 1.0), (3, 1, 0.5), (3, 4, 1.0), (4, 2, 1.5)]
    t = Topology.from_edges(4, arcs, directed=True)
    assert not t.is_lower_triangular
    ref = np.linalg.eigvals(in_degree_H(4, arcs))
    got = t.eigenvalues
    assert np.iscomplexobj(got) and np.any(got.imag != 0)
    np.testing.assert_allclose(np.sort_complex(got), np.sort_complex(ref), atol=1e-12)
    assert np.all(got.real > 0)  # spanning tree rooted at the leader: an M-matrix


def test_digraph_and_laplacian_constructors_agree():
    G = nx.DiGraph()
    G.add_weighted_edges_from([(0, 1, 1.0), (1, 2, 2.0), (0, 2, 0.5), (2, 3, 1.0), (3, 1, 0.25)])
    t = Topology.from_graph(G)
    e = Topology.from_edges(3, [(u, v, w) for u, v, w in G.edges(data="weight")], directed=True)
    assert t == e and t.directed
    back = Topology.from_laplacian(t.Lbar, directed=True)
    assert back == t
    assert Topology.from_dict(json.loads(json.dumps(t.to_dict()))) == t
    assert nx.utils.graphs_equal(t.graph, G) or set(t.graph.edges) == set(G.edges)
    # in-degree Laplacian: row sums zero, the leader's row zero
    np.testing.assert_allclose(t.Lbar.sum(axis=1), 0.0, atol=1e-15)
    assert not np.any(t.Lbar[0])


def test_undirected_json_unchanged():
    assert Topology.bidirectional(2).to_dict() == {
        "n": 2,
        "links": [[0, 1], [1, 2]],
        "weights": [1.0, 1.0],
    }
    assert "directed" in Topology.predecessor_following(2).to_dict()


def test_reverse_arcs_are_distinct_directed():
    t = Topology.from_edges(2, [(0, 1), (1, 2), (2, 1)], directed=True)
    assert t.num_links == 3
    np.testing.assert_array_equal(t.H, [[2.0, -1.0], [-1.0, 1.0]])


@pytest.mark.parametrize(
    "build, exc, match",
    [
        (
            lambda: Topology.from_edges(3, [(1, 2), (2, 3)], directed=True),
            TopologyError,
            "leader reaches no one",
        ),
        (
            lambda: Topology.from_edges(3, [(0, 1), (2, 1), (2, 3)], directed=True),
            TopologyError,
            "unreachable followers: 2, 3",
        ),
        (
            lambda: Topology.from_edges(2, [(0, 1), (1, 0), (1, 2)], directed=True),
            TopologyError,
            "arcs into it",
        ),
        (
            lambda: Topology.from_edges(2, [(0, 1), (1, 2), (1, 2)], directed=True),
            TopologyError,
            "duplicate arcs",
        ),
        (lambda: Topology.from_edges(2, [(0, 1)], directed="yes"), TypeError, "directed"),
        (lambda: Topology(2, [(0, 1.7), (1, 2)], [1.0, 1.0]), TopologyError, "1.7"),
        (lambda: Topology(2, [(0, 1, 2)], [1.0]), TypeError, "pair"),
        (lambda: Topology(2, [(0, 1)], [1.0, 2.0]), ValueError, "same length"),
        (lambda: Topology(2, 5, [1.0]), TypeError, "links"),
        (lambda: Topology.from_dict({"n": 2}), TopologyError, "'links'"),
        (
            lambda: Topology.from_dict({"n": 1, "links": [[0, 1]], "weights": [1], "x": 1}),
            TopologyError,
            "unknown key",
        ),
        (lambda: Topology.predecessor_following(3, r=0), ValueError, "r must be >= 1"),
        (
            lambda: Topology.from_laplacian([[0, 0], [-1, 1.5]], directed=True),
            TopologyError,
            "sum to zero",
        ),
    ],
)
def test_bad_directed(build, exc, match):
    with pytest.raises(exc, match=match):
        build()


def test_symmetric_only_quantities_refuse_directed():
    t = Topology.predecessor_following(3)
    for attr in ("lambda_min", "lambda_max", "laplacian_eigenvalues"):
        with pytest.raises(NotSupportedError, match="undirected"):
            getattr(t, attr)
    with pytest.raises(NotSupportedError):
        t.laplacian_extremes()
    assert "directed" in repr(t)


def test_large_pf_is_cheap():
    t = Topology.predecessor_following(100_000)
    ev = t.eigenvalues
    assert ev.shape == (100_000,) and np.all(ev == 1.0)
    assert "H" not in t.__dict__  # no dense matrix formed


def test_huge_platoon_refused_before_allocating(monkeypatch):
    import platoon_design.topology as topo_mod

    monkeypatch.setattr(topo_mod, "_memory_budget", lambda: 1 << 30)
    with pytest.raises(TopologyError, match=r"n=100000000 followers need about 37.3 GiB"):
        Topology.bidirectional(10**8)
    with pytest.raises(TopologyError, match="GiB"):
        Topology.predecessor_leader_following(10**7, r=3)
