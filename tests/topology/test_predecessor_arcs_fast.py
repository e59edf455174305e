"""Issue 23: the predecessor constructors are vectorised (O(N r), no re-validation of the
arcs they generate) and give exactly the arcs of the definition."""

from __future__ import annotations

import time

import pytest

from platoon_design import Topology


def _definition(n: int, r: int, leader: bool) -> list[tuple[int, int]]:
    """Follower j hears j − 1, …, j − r (vehicle 0 is the leader) and, with ``leader``, 0."""
    arcs = set()
    for j in range(1, n + 1):
        for k in range(1, r + 1):
            if j - k >= 0:
                arcs.add((j - k, j))
        if leader:
            arcs.add((0, j))
    return sorted(arcs)


@pytest.mark.parametrize("leader", [False, True])
@pytest.mark.parametrize("n", [1, 2, 3, 4, 9, 23])
@pytest.mark.parametrize("r", [1, 2, 3, 5, 30])
def test_arcs_are_those_of_the_definition(n, r, leader):
    make = Topology.predecessor_leader_following if leader else Topology.predecessor_following
    t = make(n, r=r)
    assert list(t.links) == _definition(n, min(r, n), leader)
    assert t.weights == (1.0,) * len(t.links) and t.directed
    assert all(type(i) is int and type(j) is int for i, j in t.links)
    # the same object as the validating constructor builds: equal, same hash, same H
    ref = Topology(
        n, tuple(_definition(n, min(r, n), leader)), (1.0,) * len(t.links), directed=True
    )
    assert t == ref and hash(t) == hash(ref)
    assert (t.H == ref.H).all() and t.is_lower_triangular


def test_large_plf_is_linear_time():
    """PLF(3·10⁵, r=2): about 9·10⁵ arcs in well under the old cost (the old code spent
    about 6 s here validating the arcs it had generated; 20.4 s for N = 10⁶)."""
    t0 = time.perf_counter()
    t = Topology.predecessor_leader_following(300_000, r=2)
    took = time.perf_counter() - t0
    # n arcs at offset 1, n − 1 at offset 2, n − 2 leader arcs not already offset arcs
    assert t.num_links == 300_000 + (300_000 - 1) + (300_000 - 2)
    assert took < 4.0, took
