"""r-robustness in the topology search (issue 23): reported for every candidate, and a
minimum r as a constraint, against a brute force over every link set written here."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from conftest import brute_r_robustness

from platoon_design import Topology
from platoon_design.errors import InfeasibleLimitsError, NotSupportedError, ResourceLimitError
from platoon_design.mitigation import BandwidthLimits, search_topologies
from platoon_design.robustness import robustness, robustness_bounds


def _brute_r(m: int, links) -> int:
    return brute_r_robustness(m, links)


def _connected(m: int, links) -> bool:
    seen, stack = {0}, [0]
    adj = {i: set() for i in range(m)}
    for i, j in links:
        adj[i].add(j)
        adj[j].add(i)
    while stack:
        for j in adj[stack.pop()] - seen:
            seen.add(j)
            stack.append(j)
    return len(seen) == m


def _brute_table(n: int, comm_range: int):
    """Every connected link set within the range: ``(λ_max(H), r)``, H from the links."""
    pairs = [(i, j) for i in range(n + 1) for j in range(i + 1, n + 1) if j - i <= comm_range]
    out = []
    for k in range(n, len(pairs) + 1):
        for sel in itertools.combinations(pairs, k):
            if not _connected(n + 1, sel):
                continue
            L = np.zeros((n + 1, n + 1))
            for i, j in sel:
                L[i, i] += 1
                L[j, j] += 1
                L[i, j] -= 1
                L[j, i] -= 1
            out.append((float(np.linalg.eigvalsh(L[1:, 1:])[-1]), _brute_r(n + 1, sel)))
    return out


TABLE = {(4, 2): None, (4, 3): None}


def _table(n, k):
    if TABLE[(n, k)] is None:
        TABLE[(n, k)] = _brute_table(n, k)
    return TABLE[(n, k)]


@pytest.mark.parametrize(("n", "k"), [(4, 2), (4, 3)])
def test_every_candidate_reports_its_exact_robustness(n, k):
    res = search_topologies(n, BandwidthLimits(k), top=5)
    for c in res.candidates:
        assert c.r_robustness == _brute_r(n + 1, c.links)
        assert c.robustness.exact and c.robustness.lower == c.r_robustness
    df = res.to_frame()
    assert list(df["r_robustness"]) == [c.r_robustness for c in res.candidates]


@pytest.mark.parametrize(("n", "k", "r"), [(4, 2, 2), (4, 3, 2)])
def test_min_robustness_gives_the_brute_force_optimum_and_its_cost(n, k, r):
    table = _table(n, k)
    unconstrained = min(lm for lm, _ in table)
    constrained = min(lm for lm, rr in table if rr >= r)
    res = search_topologies(n, BandwidthLimits(k), top=3, min_robustness=r)
    assert res.proven_optimal and res.min_robustness == r
    assert res.lambda_max == pytest.approx(constrained, abs=1e-9)
    assert all(c.r_robustness >= r for c in res.candidates)
    assert res.bounds["unconstrained"] == pytest.approx(unconstrained, abs=1e-9)
    assert res.robustness_cost == pytest.approx(constrained - unconstrained, abs=1e-9)
    assert res.robustness_cost > 0.5  # robustness is not free here (a tree is 1-robust)
    # the ranked list: the 3 best robust λ_max values of the table
    best3 = sorted(lm for lm, rr in table if rr >= r)[:3]
    np.testing.assert_allclose([c.lambda_max for c in res.candidates], best3, atol=1e-9)
    back = type(res).from_dict(res.to_dict())  # JSON round trip keeps the constraint
    assert back.min_robustness == r and back.robustness_cost == res.robustness_cost
    assert "min_robustness" not in search_topologies(n, BandwidthLimits(k), top=1).to_dict()


def test_an_unreachable_robustness_is_infeasible():
    table = _table(4, 2)
    r_max = max(rr for _, rr in table)
    with pytest.raises(InfeasibleLimitsError, match="robust") as exc:
        search_topologies(4, BandwidthLimits(2), min_robustness=r_max + 1)
    assert exc.value.condition == "min_robustness"


def test_min_robustness_one_is_no_constraint():
    a = search_topologies(5, BandwidthLimits(3), top=3)
    b = search_topologies(5, BandwidthLimits(3), top=3, min_robustness=1)
    assert [c.links for c in a.candidates] == [c.links for c in b.candidates]
    assert b.robustness_cost is None and b.min_robustness == 1


def test_min_robustness_argument_errors():
    with pytest.raises(ValueError, match="min_robustness"):
        search_topologies(4, BandwidthLimits(2), min_robustness=0)
    with pytest.raises(ResourceLimitError, match="min_robustness"):
        search_topologies(30, BandwidthLimits(3), min_robustness=2)
    with pytest.raises(NotSupportedError, match="min_robustness"):
        search_topologies(6, BandwidthLimits(3), min_robustness=2, method="heuristic")


@pytest.mark.parametrize("seed", range(8))
def test_bounds_bracket_the_definition(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 6))
    pairs = [(i, j) for i in range(n + 1) for j in range(i + 1, n + 1)]
    keep = rng.random(len(pairs)) < 0.6
    links = sorted(
        {(i, i + 1) for i in range(n)} | {p for p, k in zip(pairs, keep, strict=True) if k}
    )
    topo = Topology.from_edges(n, links)
    lo, hi = robustness_bounds(topo)
    r = _brute_r(n + 1, links)
    assert lo <= r <= hi
    assert hi == min(sum(1 for p in links if u in p) for u in range(n + 1))  # min degree
    assert robustness(topo).value == r


def test_a_long_tree_is_exactly_one_robust():
    rb = robustness(Topology.bidirectional(10**5))
    assert rb.exact and rb.value == 1
    links = [(i, j) for i in range(31) for j in range(i + 1, min(i + 2, 30) + 1)]
    rb = robustness(Topology.from_edges(30, links))  # 31 nodes, min degree 2: bounds only
    assert (rb.lower, rb.upper, rb.value) == (1, 2, None) and "bounds only" in rb.reason
