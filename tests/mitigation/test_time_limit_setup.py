"""Issue 24.4: ``search_topologies``'s ``time_limit`` counts the set-up and is honoured within
10 % (old code: ``N = 10⁵`` with ``time_limit=5`` took 19.5 s, ``time_limit=1`` 11.3 s: the
set-up and the first candidate's re-check were not counted); the faster re-check is exact."""

from __future__ import annotations

import time

import numpy as np
import pytest

from platoon_design.mitigation import BandwidthLimits, search_topologies
from platoon_design.mitigation import search as search_mod
from platoon_design.mitigation._banded import banded_extremes
from platoon_design.mitigation._heuristics import LinkSpace


@pytest.fixture(scope="module", autouse=True)
def _warm():
    search_topologies(500, BandwidthLimits(3), time_limit=1)  # imports, caches: not timed


@pytest.mark.parametrize(("n", "limit"), [(60_000, 2.0), (100_000, 5.0)])
def test_time_limit_counts_the_set_up(n, limit):
    t0 = time.perf_counter()
    res = search_topologies(n, BandwidthLimits(3), time_limit=limit)
    took = time.perf_counter() - t0
    assert took <= 1.1 * limit, took
    assert res.elapsed <= 1.1 * limit
    # still a valid answer: the candidate's re-checked λmax is at or above the bound
    assert res.candidates and res.lambda_max >= res.lower_bound


def _space(n, seed):
    lim = BandwidthLimits(3)
    space = LinkSpace(n, lim.check_feasible(n), lim, None)
    rng = np.random.default_rng(seed)
    x = rng.random(space.E) < 0.6
    x[space.pin & (space.b == 1)] = True  # pin follower 1
    # a chain 0-1-2-...-n keeps every follower reachable
    chain = (space.b - space.a == 1) & ~space.pin
    x |= chain
    return space, x


@pytest.mark.parametrize("seed", range(4))
def test_bracketed_recheck_equals_the_dense_spectrum(seed):
    """N = 450 (> 400, the banded path): both ends from the bracket around the search's value
    equal numpy's dense eigvalsh to a few ulps, and a wrong starting value (off by 1e-3, far
    outside its ±1e-10 bracket) is caught by the definiteness proof and still gives the true
    ends."""
    space, x = _space(450, seed)
    H = space.dense(x)
    w = np.linalg.eigvalsh(H)
    lmin, lmax = space.extremes(x)
    for known in ((lmin, lmax), (lmin + 1e-3, lmax - 1e-3), (lmin * 0.5, lmax * 1.5)):
        c = search_mod._candidate(space, x, known)
        assert c.lambda_min == pytest.approx(w[0], rel=1e-12, abs=1e-14)
        assert c.lambda_max == pytest.approx(w[-1], rel=1e-12)
        # and to the last few ulps the same as the bisection from scratch
        full = banded_extremes(space.band(x), atol=0.0, rtol=4 * np.finfo(float).eps)
        assert abs(c.lambda_min - full[0]) <= 16 * np.finfo(float).eps * max(full[0], 1e-300)
        assert abs(c.lambda_max - full[1]) <= 16 * np.finfo(float).eps * full[1]
    # the topology built without re-validation is the validated one
    from platoon_design import Topology

    t = search_mod._candidate(space, x).topology
    ref = Topology(t.n, tuple(space.links[e] for e in np.flatnonzero(x)), (1.0,) * int(x.sum()))
    assert t == ref and hash(t) == hash(ref)
