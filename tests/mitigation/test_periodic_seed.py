"""Issue 23.3: the periodic seed of a floor-constrained long platoon. The Bloch table is
checked against a dense ring (an infinite strip of period p closed after m periods has
exactly the Bloch eigenvalues at θ = 2πj/m), the conductance against closed forms, and the
search against the seed it starts from (re-checked with an independent Topology)."""

from __future__ import annotations

import numpy as np
import pytest

from platoon_design import Topology
from platoon_design.mitigation import BandwidthLimits, multi_path, search_topologies
from platoon_design.mitigation._heuristics import LinkSpace, bloch_table, periodic_seed


def _ring_lmax(p: int, pattern, m: int) -> float:
    """λ_max of the Laplacian of the pattern repeated on a ring of m periods (dense)."""
    size = p * m
    L = np.zeros((size, size))
    for k in range(m):
        for v, s in pattern:
            a, b = k * p + v, (k * p + v + s) % size
            L[a, a] += 1
            L[b, b] += 1
            L[a, b] -= 1
            L[b, a] -= 1
    return float(np.linalg.eigvalsh(L)[-1])


@pytest.mark.parametrize(("r", "p"), [(1, 1), (2, 3), (3, 2), (3, 4)])
def test_bloch_lmax_is_the_ring_of_32_periods(r, p):
    X, lmax, _, slots = bloch_table(r, p)
    rng = np.random.default_rng(r * 10 + p)
    for i in rng.choice(len(X), size=min(5, len(X)), replace=False):
        pattern = [slots[e] for e in np.flatnonzero(X[i])]
        # the 17 phases πj/16, j = 0..16, are the ring's 2πj/32 (the others are conjugate)
        assert lmax[i] == pytest.approx(_ring_lmax(p, pattern, 32), abs=1e-9), pattern


def test_conductance_closed_forms():
    """A path has c = 1; k interleaved paths of span k (the multi-path) c = k²; the
    complete band of range r: Σ s² over s ≤ r."""
    for r, p, pattern, c_ref in [
        (1, 1, [(0, 1)], 1.0),
        (2, 2, [(0, 2), (1, 2)], 4.0),
        (3, 3, [(0, 3), (1, 3), (2, 3)], 9.0),
        (3, 1, [(0, 1), (0, 2), (0, 3)], 14.0),
    ]:
        X, _, c, slots = bloch_table(r, p)
        want = np.zeros(len(slots), dtype=bool)
        want[[slots.index(t) for t in pattern]] = True
        (i,) = np.flatnonzero((X == want).all(axis=1))
        assert c[i] == pytest.approx(c_ref, rel=1e-5)


@pytest.fixture(scope="module")
def floor200():
    n, lim = 200, BandwidthLimits(3)
    dense = Topology.from_edges(n, lim.candidate_links(n)).lambda_min
    base = multi_path(n, 3).lambda_min
    return n, lim, base + 0.25 * (dense - base)


def test_periodic_seed_meets_the_floor_and_the_search_keeps_its_gain(floor200):
    n, lim, floor = floor200
    space = LinkSpace(n, lim.candidate_links(n), lim, floor)
    x = periodic_seed(space, lim.effective_fanout(n))
    assert x is not None
    seed = Topology.from_edges(n, [space.links[e] for e in np.flatnonzero(x)])
    assert seed.lambda_min >= floor  # independent re-check of the seed
    res = search_topologies(n, lim, lambda_min_floor=floor, top=1)
    assert res.topology.lambda_min >= floor
    assert res.lambda_max <= seed.lambda_max + 1e-9
    assert res.lower_bound <= res.lambda_max


def test_no_periodic_seed_without_a_floor_or_for_short_platoons():
    from platoon_design.mitigation import _heuristics as h

    lim = BandwidthLimits(3)
    for n, floor in ((200, None), (h._PERIODIC_MIN_N, 1e-3)):
        space = LinkSpace(n, lim.candidate_links(n), lim, floor)
        got = h.seeds(space, 3)
        assert np.array_equal(got[0], space.multi_path(3))
