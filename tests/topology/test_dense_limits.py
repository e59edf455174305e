"""Issue 24.4: a dense matrix of a large topology is a ResourceLimitError before it is
allocated (not numpy's MemoryError half-way), naming n and the size; the pin matrix D is
built without a Python loop over the links."""

from __future__ import annotations

import numpy as np
import pytest

import platoon_design.topology as topo_mod
from platoon_design import Topology
from platoon_design.errors import ResourceLimitError, TopologyError


@pytest.mark.parametrize("attr", ["H", "Lbar", "D", "L", "laplacian_eigenvalues", "schur_form"])
def test_dense_matrices_refused_by_name(attr, monkeypatch):
    t = Topology.bidirectional(3000)
    # 3000² float64 = 68.7 MiB: a 64 MiB budget refuses every dense matrix of this topology
    monkeypatch.setattr(topo_mod, "_memory_budget", lambda: 64 << 20)
    with pytest.raises(ResourceLimitError, match=r"n=3000 followers: the dense") as info:
        getattr(t, attr)
    assert isinstance(info.value, TopologyError)
    # the sparse matrices and the extreme eigenvalues need no dense matrix
    assert t.H_sparse.shape == (3000, 3000) and t.lambda_max > 0


def test_small_dense_matrices_unchanged():
    t = Topology.from_edges(4, [(0, 1), (0, 3, 2.5), (1, 2), (2, 3), (3, 4)])
    d = np.zeros(4)
    for (i, j), w in zip(t.links, t.weights, strict=True):  # the definition, link by link
        if i == 0:
            d[j - 1] += w
    assert np.array_equal(t.D, np.diag(d))
    assert np.allclose(t.H - t.D, t.L) and np.allclose(t.L.sum(axis=1), 0.0)


def test_directed_cyclic_eigenvalues_beyond_the_dense_limit_are_a_resource_error():
    """A directed H with a cycle and N > 3000 needs a dense eigendecomposition: a
    ResourceLimitError naming the topology, raised before any O(N^2) array is made."""
    import time

    from platoon_design import Topology
    from platoon_design.errors import ResourceLimitError

    n = 3001
    arcs = [(i, i + 1) for i in range(n)] + [(n, 1)]  # a ring through the followers
    topo = Topology.from_edges(n, arcs, directed=True)
    t0 = time.perf_counter()
    with pytest.raises(ResourceLimitError, match=r"topology: .*n=3001"):
        _ = topo.eigenvalues
    assert time.perf_counter() - t0 < 1.0
