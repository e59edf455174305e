"""Labelling never changes a certificate; a certificate search that gives up says so (issue 20.5).

References, independent of the certificate code: the same design with the natural labels
(a second run of the library on the naturally ordered graph), networkx's topological sort and
acyclicity test, dense closed loops ``J = I ⊗ A − H ⊗ BK`` and scipy's discrete Lyapunov
solver.
"""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest
import scipy.linalg as sla

from platoon_design import PlatoonModel, Topology, design_gains, static_trigger_bound
from platoon_design.errors import CertificateSearchError, InfeasibleDesignError, SolverError

MODELS = {"euler": PlatoonModel(0.2), "lag": PlatoonModel.actuator_lag(0.2, tau=0.5)}
FAMILIES = {
    "PF": Topology.predecessor_following,
    "PLF": Topology.predecessor_leader_following,
    "TPF": Topology.two_predecessor_following,
    "TPLF": Topology.two_predecessor_leader_following,
}


def relabel(topology: Topology, rng: np.random.Generator) -> Topology:
    """The same graph with the followers renamed by a random permutation (leader stays 0)."""
    p = np.concatenate([[0], 1 + rng.permutation(topology.n)])
    arcs = [
        (int(p[i]), int(p[j]), w)
        for (i, j), w in zip(topology.links, topology.weights, strict=True)
    ]
    return Topology.from_edges(topology.n, arcs, directed=True)


def follower_digraph(topology: Topology) -> nx.DiGraph:
    G = nx.DiGraph()
    G.add_nodes_from(range(topology.n))
    G.add_edges_from((i - 1, j - 1) for i, j in topology.links if i)
    return G


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_topological_order_recovers_the_natural_labelling(family):
    rng = np.random.default_rng(7)
    natural = FAMILIES[family](9)
    assert natural.topological_order == tuple(range(9))
    for _ in range(5):
        t = relabel(natural, rng)
        o = t.topological_order
        G = follower_digraph(t)
        # networkx: the order is a topological order, unique for these families
        assert list(o) == list(nx.topological_sort(G))
        assert nx.is_directed_acyclic_graph(G)
        Ho = t.H[np.ix_(o, o)]
        np.testing.assert_array_equal(Ho, natural.H)  # exactly the natural H
        np.testing.assert_array_equal(np.triu(Ho, 1), 0.0)


def test_topological_order_of_a_cycle_is_none():
    t = Topology.from_edges(3, [(0, 1), (1, 2), (2, 3), (3, 1)], directed=True)
    assert not nx.is_directed_acyclic_graph(follower_digraph(t))
    assert t.topological_order is None
    assert Topology.bidirectional(4).topological_order is None
    assert Topology.from_edges(3, [(0, 1), (0, 2), (0, 3)]).topological_order == (0, 1, 2)


# (N, model, method): the LMI route at N = 10, 16; the cheap Riccati route up to N = 40
CASES = [
    (n, m, meth)
    for meth, sizes in (("lmi", (10, 16)), ("riccati", (10, 16, 40)))
    for n in sizes
    for m in sorted(MODELS)
]


@pytest.mark.parametrize(("n", "model", "method"), CASES)
def test_relabelled_pf_gets_the_natural_route_and_rate(n, model, method):
    rng = np.random.default_rng(1000 * n + len(model) + len(method))
    natural = design_gains(Topology.predecessor_following(n), MODELS[model], method=method)
    assert natural.weighting.kind == "diagonal"
    for _ in range(20):
        t = relabel(natural.topology, rng)
        d = design_gains(t, MODELS[model], method=method)
        assert d.weighting.kind == "diagonal"
        assert math.isclose(d.decay_rate, natural.decay_rate, rel_tol=1e-12)
        assert math.isclose(d.weighting.epsilon, natural.weighting.epsilon, rel_tol=1e-12)
        np.testing.assert_allclose(d.K, natural.K, rtol=1e-12)


def test_relabelled_certificate_holds_on_the_dense_closed_loop():
    """The relabelled weighting, re-checked from its definition: ``Π`` diagonal in networkx's
    topological order, ``‖(S ⊗ R) J (S⁻¹ ⊗ R⁻¹)‖₂² <= 1 − α`` with ``S = diag(ε^{pos})``."""
    rng = np.random.default_rng(3)
    for family, name, method in [
        (f, m, meth) for f in sorted(FAMILIES) for m, meth in (("euler", "lmi"), ("lag", "riccati"))
    ]:
        model = MODELS[name]
        t = relabel(FAMILIES[family](8), rng)
        d = design_gains(t, model, method=method)
        assert d.weighting.kind == "diagonal"
        pos = np.empty(t.n)
        pos[list(nx.topological_sort(follower_digraph(t)))] = np.arange(t.n)
        J = np.kron(np.eye(t.n), model.A) - np.kron(t.H, model.B @ d.K)
        R = np.linalg.cholesky(d.P).T
        S = np.diag(d.weighting.epsilon**pos)
        F = np.kron(S, R)
        M = F @ J @ np.linalg.inv(F)
        assert np.linalg.norm(M, 2) ** 2 <= (1 - d.decay_rate) * (1 + 1e-9)
        # and it is a real decrease of the simulated V = δᵀ(Π ⊗ P)δ
        x = rng.standard_normal(t.n * model.n_states)
        for _ in range(5):
            y = J @ x
            assert np.sum((F @ y) ** 2) <= (1 - d.decay_rate) * np.sum((F @ x) ** 2) * (1 + 1e-9)
            x = y


def test_relabelled_static_trigger_bound_is_the_natural_one():
    rng = np.random.default_rng(11)
    natural = design_gains(Topology.two_predecessor_following(12), MODELS["euler"])
    ref = static_trigger_bound(natural)
    for _ in range(3):
        b = static_trigger_bound(design_gains(relabel(natural.topology, rng), MODELS["euler"]))
        assert b.weighting == ref.weighting == "diagonal"
        assert math.isclose(b.sigma, ref.sigma, rel_tol=1e-12)


def random_cyclic(n: int, seed: int, p: float = 0.05) -> Topology:
    """A spanning tree from the leader with random labels plus random follower arcs (cycles)."""
    rng = np.random.default_rng(seed)
    arcs, placed = {}, [0]
    for v in rng.permutation(np.arange(1, n + 1)):
        arcs[(int(rng.choice(placed)), int(v))] = 1.0
        placed.append(int(v))
    for i in range(1, n + 1):
        for j in range(1, n + 1):
            if i != j and (i, j) not in arcs and rng.random() < p:
                arcs[(i, j)] = 1.0
    return Topology.from_edges(n, [(i, j, w) for (i, j), w in arcs.items()], directed=True)


def test_cyclic_digraph_certificate_search_gives_up_not_no_design():
    """A labelled cyclic digraph (N = 40) where the graph weighting certifies no decrease:
    reported as a SolverError that says the search gave up, and a design does exist (the
    closed loop of the very gain is Schur stable with a quadratic Lyapunov function)."""
    t = random_cyclic(40, seed=1)
    assert not nx.is_directed_acyclic_graph(follower_digraph(t))
    with pytest.raises(SolverError, match=r"gave up.*not a proof that no design exists") as ei:
        design_gains(t, method="riccati")
    err = ei.value
    assert isinstance(err, CertificateSearchError) and isinstance(err, InfeasibleDesignError)
    assert err.condition == "decay certificate" and err.details["decay_rate"] <= 0
    model = PlatoonModel(0.2)
    K = np.array(err.details["K"])
    J = np.kron(np.eye(t.n), model.A) - np.kron(t.H, model.B @ K)
    assert np.abs(np.linalg.eigvals(J)).max() < 1
    X = sla.solve_discrete_lyapunov(J.T, np.eye(J.shape[0]))  # JᵀXJ − X = −I
    assert np.linalg.eigvalsh(0.5 * (X + X.T)).min() > 0
    np.testing.assert_allclose(J.T @ X @ J - X, -np.eye(J.shape[0]), atol=1e-6 * np.abs(X).max())
