"""PlatoonModel and Topology: matrices, spectra against closed forms, typed errors."""

from __future__ import annotations

import json
import math

import networkx as nx
import numpy as np
import pytest
from conftest import SWITCHED_EDGES, topology_family

from platoon_design import PlatoonModel, Topology, TopologyError


# ----------------------------------------------------------------------------- model
def test_model_matrices():
    m = PlatoonModel(0.25)
    np.testing.assert_array_equal(m.A, [[1.0, 0.25], [0.0, 1.0]])
    np.testing.assert_array_equal(m.B, [[0.0], [0.25]])
    x0 = np.array([100.0, 12.0])
    np.testing.assert_allclose(m.leader_step(x0), [103.0, 12.0])
    assert PlatoonModel.from_dict(json.loads(json.dumps(m.to_dict()))) == m


@pytest.mark.parametrize("T", [0.0, -0.1, math.inf, math.nan])
def test_model_rejects_bad_sampling_time(T):
    with pytest.raises(ValueError, match="sampling_time"):
        PlatoonModel(T)


def test_model_rejects_non_number():
    with pytest.raises(TypeError, match="sampling_time"):
        PlatoonModel("0.2")


# ----------------------------------------------------------------------------- paper values
def test_bd6_spectrum_matches_paper_notes(bd6):
    # notes, section 2: 0.0581164 and 3.7709121 (7 digits -> tol 5e-8)
    assert abs(bd6.lambda_min - 0.0581164) < 5e-8
    assert abs(bd6.lambda_max - 3.7709121) < 5e-8
    l2, lmax = bd6.laplacian_extremes()
    assert abs(l2 - 0.1980623) < 5e-8 and abs(lmax - 3.8019377) < 5e-8
    # the two add to exactly 4 for this path graph
    assert abs(l2 + lmax - 4.0) < 1e-12


def test_appendix_matrices():
    Lbar_bd = np.array(
        [
            [1, -1, 0, 0, 0, 0, 0],
            [-1, 2, -1, 0, 0, 0, 0],
            [0, -1, 2, -1, 0, 0, 0],
            [0, 0, -1, 2, -1, 0, 0],
            [0, 0, 0, -1, 2, -1, 0],
            [0, 0, 0, 0, -1, 2, -1],
            [0, 0, 0, 0, 0, -1, 1],
        ],
        dtype=float,
    )
    Lbar_sw = np.array(
        [
            [3, -1, -1, -1, 0, 0, 0],
            [-1, 2, 0, 0, -1, 0, 0],
            [-1, 0, 2, 0, 0, -1, 0],
            [-1, 0, 0, 2, 0, 0, -1],
            [0, -1, 0, 0, 1, 0, 0],
            [0, 0, -1, 0, 0, 1, 0],
            [0, 0, 0, -1, 0, 0, 1],
        ],
        dtype=float,
    )
    assert Topology.from_laplacian(Lbar_bd) == Topology.bidirectional(6)
    sw = Topology.from_laplacian(Lbar_sw)
    assert sw == Topology.from_edges(6, SWITCHED_EDGES)
    np.testing.assert_array_equal(sw.Lbar, Lbar_sw)
    # H is L̄ without row/column 0; H = L + D
    np.testing.assert_array_equal(sw.H, Lbar_sw[1:, 1:])
    np.testing.assert_array_equal(sw.L + sw.D, sw.H)
    np.testing.assert_array_equal(np.diag(sw.D), [1, 1, 1, 0, 0, 0])
    assert abs(sw.lambda_max - (3 + math.sqrt(5)) / 2) < 1e-12


@pytest.mark.parametrize("n", [1, 2, 3, 6, 17, 100, 1000])
def test_bd_eigenvalues_closed_form(n):
    topo = Topology.bidirectional(n)
    j = np.arange(1, n + 1)
    closed = 2 - 2 * np.cos((2 * j - 1) * np.pi / (2 * n + 1))
    np.testing.assert_allclose(topo.eigenvalues, np.sort(closed), rtol=0, atol=1e-11)
    assert abs(topo.lambda_min - closed.min()) < 1e-12
    assert abs(topo.lambda_max - closed.max()) < 1e-12


@pytest.mark.parametrize("name, topo", topology_family().items())
def test_extreme_eigenvalues_agree_with_dense(name, topo):
    ev = np.linalg.eigvalsh(topo.H)
    assert abs(topo.lambda_min - ev[0]) < 1e-10
    assert abs(topo.lambda_max - ev[-1]) < 1e-10
    np.testing.assert_allclose(topo.eigenvalues, ev, atol=1e-10)
    lev = np.linalg.eigvalsh(topo.Lbar)
    assert abs(lev[0]) < 1e-10
    np.testing.assert_allclose(topo.laplacian_extremes(), (lev[1], lev[-1]), atol=1e-10)


@pytest.mark.parametrize("n, rng_seed", [(500, 0), (900, 1)])
def test_large_sparse_paths_match_dense(n, rng_seed):
    """Wide-band random graph (sparse Lanczos path) and narrow band (banded path) vs dense."""
    rng = np.random.default_rng(rng_seed)
    extra = {(int(a), int(b)) for a, b in rng.integers(1, n + 1, size=(n // 4, 2)) if a != b}
    links = {(i, i + 1) for i in range(n)} | {(min(a, b), max(a, b)) for a, b in extra}
    topo = Topology.from_edges(n, sorted(links))
    assert topo.bandwidth > 64  # forces the sparse route
    ev = np.linalg.eigvalsh(topo.H)
    assert abs(topo.lambda_min - ev[0]) < 1e-8 * ev[-1]
    assert abs(topo.lambda_max - ev[-1]) < 1e-8 * ev[-1]
    l2, lmax = topo.laplacian_extremes()
    lev = np.linalg.eigvalsh(topo.Lbar)
    assert abs(l2 - lev[1]) < 1e-8 * lev[-1] and abs(lmax - lev[-1]) < 1e-8 * lev[-1]


def test_large_bd_never_builds_dense():
    topo = Topology.bidirectional(200_000)
    assert "H" not in topo.__dict__
    j = np.array([1, topo.n])
    closed = 2 - 2 * np.cos((2 * j - 1) * np.pi / (2 * topo.n + 1))
    assert abs(topo.lambda_min - closed[0]) < 1e-12
    assert abs(topo.lambda_max - closed[1]) < 1e-12
    l2, lmax = topo.laplacian_extremes()
    # L̄ of a path on N+1 nodes: 2 − 2cos(kπ/(N+1)), k = 0..N
    m = topo.n + 1
    assert abs(l2 - (2 - 2 * np.cos(np.pi / m))) < 1e-14
    assert abs(lmax - (2 - 2 * np.cos((m - 1) * np.pi / m))) < 1e-12
    assert "H" not in topo.__dict__ and "Lbar" not in topo.__dict__


def test_constructors_agree():
    n = 5
    bdl = Topology.bidirectional_leader(n)
    assert bdl.pins == (1, 2, 3, 4, 5)
    G = nx.Graph()
    G.add_edges_from(bdl.links)
    assert Topology.from_graph(G) == bdl
    assert Topology.from_edges(n, [(j, i) for i, j in bdl.links]) == bdl
    assert Topology.from_laplacian(bdl.Lbar) == bdl
    assert Topology.from_dict(json.loads(json.dumps(bdl.to_dict()))) == bdl
    np.testing.assert_array_equal(bdl.degrees, [5, 2, 3, 3, 3, 2])
    assert set(bdl.graph.edges) == set(bdl.links)
    assert "Topology(n=5" in repr(bdl)


def test_weighted_from_graph():
    G = nx.Graph()
    G.add_edge(0, 1, weight=2.0)
    G.add_edge(1, 2, weight=0.5)
    t = Topology.from_graph(G)
    np.testing.assert_allclose(t.H, [[2.5, -0.5], [-0.5, 0.5]])


# ----------------------------------------------------------------------------- typed errors
def _directed():
    # a DiGraph is a directed topology now (issue 14); this one has an arc into the leader
    G = nx.DiGraph()
    G.add_edges_from([(0, 1), (1, 2), (2, 0)])
    return G


def _labels():
    G = nx.Graph()
    G.add_edges_from([(0, 1), (1, 3)])  # node 2 missing
    return G


def _strlabels():
    G = nx.Graph()
    G.add_edges_from([("leader", "a")])
    return G


def _selfloop_graph():
    G = nx.Graph()
    G.add_edges_from([(0, 1), (1, 1)])
    return G


def _negweight_graph():
    G = nx.Graph()
    G.add_edge(0, 1, weight=-1.0)
    return G


@pytest.mark.parametrize(
    "build, exc, match",
    [
        (lambda: Topology.from_graph(_directed()), TopologyError, "arcs into it"),
        (lambda: Topology.from_graph(_labels()), TopologyError, "missing 2"),
        (lambda: Topology.from_graph(_strlabels()), TopologyError, "integers"),
        (lambda: Topology.from_graph(_selfloop_graph()), TopologyError, "self-loops.*1"),
        (lambda: Topology.from_graph(_negweight_graph()), TopologyError, "positive.*0-1"),
        (lambda: Topology.from_graph("not a graph"), TypeError, "networkx"),
        (
            lambda: Topology.from_edges(3, [(0, 1), (1, 2)]),
            TopologyError,
            "unreachable followers: 3",
        ),
        (
            lambda: Topology.from_edges(4, [(1, 2), (3, 4), (0, 3)]),
            TopologyError,
            "unreachable followers: 1, 2",
        ),
        (lambda: Topology.from_edges(3, [(0, 1), (1, 2), (2, 7)]), TopologyError, "0..3.*7"),
        (
            lambda: Topology.from_edges(3, [(0, 1), (1, 2), (2, 3), (2, 2)]),
            TopologyError,
            "self-loops.*2",
        ),
        (lambda: Topology.from_edges(2, [(0, 1), (1, 2, 0.0)]), TopologyError, "1-2"),
        (lambda: Topology.from_edges(2, [(0, 1), (1, 2, math.nan)]), TopologyError, "1-2"),
        (lambda: Topology.from_edges(2, [(0, 1), (1, 2), (2, 1)]), TopologyError, "duplicate"),
        (lambda: Topology.from_edges(2, [(0, 1.5)]), TopologyError, "integers"),
        (lambda: Topology.from_edges(2, "01"), TypeError, "edges"),
        (lambda: Topology.from_edges(0, []), ValueError, "n must be >= 1"),
        (lambda: Topology.bidirectional(2.5), TypeError, "n must be an integer"),
        (lambda: Topology.from_laplacian(np.array([[1, -1], [-2, 1]])), TopologyError, "symmetric"),
        (lambda: Topology.from_laplacian(np.array([[-1, 1], [1, -1]])), TopologyError, "<= 0"),
        (
            lambda: Topology.from_laplacian(np.array([[2, -1], [-1, 1]])),
            TopologyError,
            "sum to zero.*0",
        ),
        (lambda: Topology.from_laplacian(np.ones((2, 3))), ValueError, "square"),
        (
            lambda: Topology.from_laplacian([[0, 0], [0, 0]]),
            TopologyError,
            "unreachable followers: 1",
        ),
    ],
)
def test_bad_topologies(build, exc, match):
    with pytest.raises(exc, match=match):
        build()


def test_topology_error_is_value_error():
    assert issubclass(TopologyError, ValueError)


@pytest.mark.parametrize("n", [500, 10_000])
def test_bdl_laplacian_extremes_closed_form(n):
    """BDL: H = L_path + I; b = 1 is orthogonal to every eigenvector of H but the constant one,
    so λ̄_2 = λ_2(H) = 3 − 2cos(π/N) and λ̄_{N+1} = N + 1 (secular-equation route)."""
    topo = Topology.bidirectional_leader(n)
    l2, lmax = topo.laplacian_extremes()
    assert abs(l2 - (3 - 2 * np.cos(np.pi / n))) < 1e-12
    assert abs(lmax - (n + 1)) < 1e-9 * n
    assert "Lbar" not in topo.__dict__


@pytest.mark.parametrize("n, seed", [(450, 0), (800, 1)])
def test_pinned_chain_laplacian_matches_dense(n, seed):
    rng = np.random.default_rng(seed)
    pins = sorted(set(rng.integers(1, n + 1, 20).tolist()) | {1})
    edges = [(i, i + 1, float(rng.uniform(0.5, 2))) for i in range(1, n)]
    edges += [(0, k, float(rng.uniform(0.5, 2))) for k in pins]
    topo = Topology.from_edges(n, edges)
    l2, lmax = topo.laplacian_extremes()
    ev = np.linalg.eigvalsh(topo.Lbar)
    assert abs(l2 - ev[1]) < 1e-12 and abs(lmax - ev[-1]) < 1e-10
