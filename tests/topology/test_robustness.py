"""r-robustness against a brute force over every pair of disjoint node sets (issue 23)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import brute_r_robustness

from platoon_design import Topology
from platoon_design.errors import ResourceLimitError
from platoon_design.robustness import r_robustness


def _brute(topology: Topology) -> int:
    """The definition, literally: every pair of nonempty disjoint sets of nodes."""
    return brute_r_robustness(topology.n + 1, topology.links, topology.directed)


def _complete(n):
    return Topology.from_edges(n, [(i, j) for i in range(n + 1) for j in range(i + 1, n + 1)])


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 6])
def test_complete_graphs_are_ceil_half_robust(n):
    assert r_robustness(_complete(n)) == math.ceil((n + 1) / 2) == _brute(_complete(n))


@pytest.mark.parametrize("seed", range(12))
def test_random_graphs_against_the_definition(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 7))
    directed = bool(seed % 3 == 0)
    pairs = [(i, j) for i in range(n + 1) for j in range(n + 1) if i != j]
    if not directed:
        pairs = [(i, j) for i, j in pairs if i < j]
    keep = rng.random(len(pairs)) < rng.uniform(0.3, 0.9)
    chain = {(i, i + 1) for i in range(n)}  # a spanning path from the leader
    arcs = sorted(chain | {p for p, k in zip(pairs, keep, strict=True) if k and p[1] != 0})
    topo = Topology.from_edges(n, arcs, directed=directed)
    assert r_robustness(topo) == _brute(topo)


def test_platoon_families_and_the_limit():
    assert r_robustness(Topology.bidirectional(8)) == 1  # a tree
    assert r_robustness(Topology.predecessor_following(8)) == 1
    plf = Topology.predecessor_leader_following(5)
    assert r_robustness(plf) == _brute(plf)
    with pytest.raises(ResourceLimitError, match="max_nodes"):
        r_robustness(Topology.bidirectional(30))
