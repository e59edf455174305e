"""Topology search against an independent brute-force enumeration, and its contracts.

The reference enumerates every subset of the admissible links (built here from the range,
not with the package), assembles H with numpy and keeps the subsets whose H is positive
definite (every follower reached), within the caps and above the floor.
"""

from __future__ import annotations

import itertools
import json
import math
import time
from functools import cache

import numpy as np
import pytest

from platoon_design import InfeasibleLimitsError, Topology, TopologyError
from platoon_design.mitigation import (
    BandwidthLimits,
    multi_path,
    multi_path_lambda_max,
    pareto_topologies,
    search_topologies,
    structural_lower_bound,
)
from platoon_design.mitigation import search as search_mod
from platoon_design.mitigation.search import ParetoFront, TopologySearchResult


# ----------------------------------------------------------------------------- reference
@cache
def brute_force(
    n, r, max_degree=None, leader_fanout=None, max_links=None, forbidden=(), required=(), floor=None
):
    """Every admissible topology's (λmax, λmin, #links), sorted by the search's ranking."""
    forb = {tuple(sorted(p)) for p in forbidden}
    req = {tuple(sorted(p)) for p in required}
    links = [
        (i, j)
        for i in range(n + 1)
        for j in range(i + 1, n + 1)
        if j - i <= r and (i, j) not in forb
    ]
    E = len(links)
    M = np.zeros((E, n, n))
    inc = np.zeros((E, n + 1))
    for e, (i, j) in enumerate(links):
        inc[e, i] += 1
        inc[e, j] += 1
        M[e, j - 1, j - 1] += 1
        if i > 0:
            M[e, i - 1, i - 1] += 1
            M[e, i - 1, j - 1] -= 1
            M[e, j - 1, i - 1] -= 1
    reqidx = [e for e, p in enumerate(links) if p in req]
    out = []
    masks = np.arange(2**E, dtype=np.int64)
    for start in range(0, len(masks), 1 << 15):
        mm = masks[start : start + (1 << 15)]
        B = ((mm[:, None] >> np.arange(E)[None, :]) & 1).astype(float)
        keep = B.sum(axis=1) >= n
        if reqidx:
            keep &= B[:, reqidx].min(axis=1) > 0
        deg = B @ inc
        if max_degree is not None:
            keep &= deg[:, 1:].max(axis=1) <= max_degree
        if leader_fanout is not None:
            keep &= deg[:, 0] <= leader_fanout
        if max_links is not None:
            keep &= B.sum(axis=1) <= max_links
        B = B[keep]
        if not len(B):
            continue
        ev = np.linalg.eigvalsh(np.einsum("se,eij->sij", B, M))
        ok = ev[:, 0] > 1e-9  # H ≻ 0  ⟺  the leader reaches every follower
        if floor is not None:
            ok &= ev[:, 0] >= floor - 1e-9
        cnt = B.sum(axis=1)
        out.extend(
            zip(ev[ok, -1].tolist(), ev[ok, 0].tolist(), cnt[ok].astype(int).tolist(), strict=True)
        )
    out.sort(key=lambda t: (round(t[0], 9), -round(t[1], 9), t[2]))
    return tuple(out)


def bf_front(rows):
    pts = sorted(rows, key=lambda t: (t[0], -t[1]))
    front = []
    for lm, ln, _ in pts:
        if front and ln <= front[-1][1] + 1e-9:
            continue
        if front and lm <= front[-1][0] + 1e-9:
            front[-1] = (lm, ln)
            continue
        front.append((lm, ln))
    return front


# (n, comm_range, limits kwargs, λmin floor): N ≤ 7, mixed ranges, degree caps, fan-outs,
# forbidden / required links, link counts and floors
CASES = [
    (4, 1, {}, None),
    (6, 2, {}, None),
    (7, 2, {}, None),
    (5, 3, {}, None),
    (6, 3, {}, None),
    (7, 3, {}, None),
    (6, 2, {"max_degree": 2}, None),
    (6, 3, {"max_degree": 2}, None),
    (7, 3, {"leader_fanout": 1}, None),
    (6, 3, {"leader_fanout": 2}, None),
    (6, 3, {"forbidden_links": ((0, 3), (2, 5))}, None),
    (6, 3, {"required_links": ((1, 2),)}, None),
    (6, 3, {"required_links": ((3, 4),), "leader_fanout": 2}, None),
    (5, 3, {"max_links": 6}, None),
    (6, 4, {"forbidden_links": ((0, 1),)}, None),
    (3, 3, {"max_degree": 1}, None),
    (6, 2, {}, 0.1),
    (6, 3, {}, 0.3),
    (5, 3, {"max_degree": 3}, 0.5),
    (6, 3, {"leader_fanout": 2}, 0.2),
    (7, 2, {"max_degree": 3}, 0.05),
    (6, 3, {"max_degree": 3, "leader_fanout": 2, "forbidden_links": ((1, 4),)}, 0.15),
    (7, 3, {"max_links": 8}, 0.1),
    (6, 2, {"required_links": ((0, 2), (4, 6))}, 0.1),
    (5, 2, {"max_degree": 2, "max_links": 5}, 0.08),
]


def _bf(n, r, kw, floor):
    return brute_force(
        n,
        r,
        kw.get("max_degree"),
        kw.get("leader_fanout"),
        kw.get("max_links"),
        tuple(kw.get("forbidden_links", ())),
        tuple(kw.get("required_links", ())),
        floor,
    )


def _id(case):
    n, r, kw, f = case
    return f"N{n}-r{r}-" + "-".join(f"{k}={v}" for k, v in kw.items()) + (f"-floor{f}" if f else "")


@pytest.mark.parametrize("case", CASES, ids=[_id(c) for c in CASES])
def test_exact_search_matches_brute_force(case):
    n, r, kw, floor = case
    ref = _bf(n, r, kw, floor)
    assert ref, "every case here is feasible"
    lim = BandwidthLimits(r, **kw)
    top = 20
    res = search_topologies(
        n, lim, lambda_min_floor=floor, top=top, method="exact", list_time_limit=None
    )
    opt = ref[0][0]
    assert res.method == "exact" and res.proven_optimal and res.complete
    assert abs(res.lambda_max - opt) < 1e-9
    assert res.lower_bound <= opt + 1e-12
    assert res.gap < 1e-8  # the true gap is 0: the optimum is known
    # the whole ranked list agrees at every rank (values, not the non-unique argmins, so ties
    # may come in any order): a list reported complete is exactly the top-20 of brute force
    got = [(c.lambda_max, c.lambda_min, c.num_links) for c in res.candidates]
    assert len(got) == min(top, len(ref))
    for rank, ((gm, gn, gl), (bm, bn, bl)) in enumerate(zip(got, ref, strict=False), start=1):
        assert abs(gm - bm) < 1e-9 and abs(gn - bn) < 1e-9 and gl == bl, f"rank {rank}"
    # every candidate is admissible and its eigenvalues are re-computed correctly
    for c in res.candidates:
        assert lim.admits(c.topology)
        ev = np.linalg.eigvalsh(c.topology.H)
        assert abs(ev[0] - c.lambda_min) < 1e-9 and abs(ev[-1] - c.lambda_max) < 1e-9
        if floor is not None:
            assert c.lambda_min >= floor - 1e-9


@pytest.mark.parametrize("case", CASES, ids=[_id(c) for c in CASES])
def test_heuristic_is_bounded_by_the_optimum(case):
    n, r, kw, floor = case
    ref = _bf(n, r, kw, floor)
    lim = BandwidthLimits(r, **kw)
    try:
        res = search_topologies(n, lim, lambda_min_floor=floor, top=1, method="heuristic")
    except InfeasibleLimitsError as exc:
        # allowed for a heuristic, but it must say it is not a proof
        assert "not a proof" in str(exc)
        return
    opt = ref[0][0]
    assert res.lower_bound <= opt + 1e-12 <= res.lambda_max + 2e-12
    assert res.gap >= res.lambda_max - opt - 1e-9  # the reported gap is never optimistic
    if res.proven_optimal:
        assert abs(res.lambda_max - opt) < 1e-8
    assert lim.admits(res.topology)


@pytest.mark.parametrize(
    ("n", "r", "kw"),
    [(4, 2, {}), (5, 3, {}), (6, 2, {"max_degree": 3}), (6, 3, {"leader_fanout": 2}), (6, 3, {})],
)
def test_pareto_front_matches_brute_force(n, r, kw):
    front = pareto_topologies(n, BandwidthLimits(r, **kw), method="exact")
    ref = bf_front(_bf(n, r, kw, None))
    got = [(p.lambda_max, p.lambda_min) for p in front.points]
    assert front.proven and len(got) == len(ref)
    for (a, b), (c, d) in zip(got, ref, strict=True):
        assert abs(a - c) < 1e-9 and abs(b - d) < 1e-9
    # its first point is the λmax optimum
    assert abs(got[0][0] - _bf(n, r, kw, None)[0][0]) < 1e-9


def test_pareto_with_floor_and_heuristic_front():
    lim = BandwidthLimits(3)
    ref = bf_front(_bf(6, 3, {}, 0.3))
    exact = pareto_topologies(6, lim, lambda_min_floor=0.3, method="exact")
    assert [round(p.lambda_max, 9) for p in exact.points] == [round(a, 9) for a, _ in ref]
    heur = pareto_topologies(6, lim, method="heuristic", points=4)
    assert not heur.proven
    lams = [(p.lambda_max, p.lambda_min) for p in heur.points]
    assert all(a[0] < b[0] and a[1] < b[1] for a, b in itertools.pairwise(lams))
    full = bf_front(_bf(6, 3, {}, None))
    # every heuristic point is admissible, hence weakly dominated by the exact front
    for lm, ln in lams:
        assert any(fm <= lm + 1e-9 and fn >= ln - 1e-9 for fm, fn in full)


# ----------------------------------------------------------------------------- closed form
@pytest.mark.parametrize(
    ("n", "r", "fanout"),
    [(6, 3, None), (12, 3, None), (9, 2, None), (10, 4, 2), (11, 3, 1), (13, 5, 4), (8, 1, None)],
)
def test_closed_form_optimum_is_reproduced_and_proven(n, r, fanout):
    lim = BandwidthLimits(r, leader_fanout=fanout)
    k = min(r, n) if fanout is None else min(fanout, r, n)
    m = -(-n // k)
    closed = 2 + 2 * math.cos(2 * math.pi / (2 * m + 1))
    res = search_topologies(n, lim, top=1)
    assert res.proven_optimal
    assert abs(res.lambda_max - closed) < 1e-9
    assert abs(multi_path_lambda_max(n, k) - closed) < 1e-15
    assert res.lower_bound <= closed + 1e-12
    assert abs(multi_path(n, k).lambda_max - closed) < 1e-9


def test_paper_case_is_the_appendix_topology_and_proven():
    res = search_topologies(6, BandwidthLimits(3), top=3)
    assert res.topology.links == ((0, 1), (0, 2), (0, 3), (1, 4), (2, 5), (3, 6))
    assert abs(res.lambda_max - (3 + math.sqrt(5)) / 2) < 1e-12  # notes: 2.618034
    assert res.proven_optimal and res.complete
    # the runner-up is strictly worse: the optimum is unique
    assert res.candidates[1].lambda_max > res.lambda_max + 0.5


def test_exhaustive_proof_without_the_structural_shortcut():
    """The branch and bound proves N = 12, range 3 on its own (bound disabled)."""
    lim = BandwidthLimits(3)
    space = search_mod.LinkSpace(12, lim.candidate_links(12), lim, None)
    bb = search_mod._BranchAndBound(
        space, mode="top", top=1, deadline=math.inf, progress=lambda *a, **k: None, lb=0.0
    )
    bb.run()
    assert not bb.timed_out
    assert abs(bb.best[0][0] - multi_path_lambda_max(12, 3)) < 1e-9
    assert bb.nodes < 20_000


def test_large_platoon_structural_bound_closes_the_gap():
    res = search_topologies(300, BandwidthLimits(3), top=1)
    assert res.method == "heuristic" and res.proven_optimal
    assert abs(res.lambda_max - multi_path_lambda_max(300, 3)) < 1e-9
    assert res.gap < 1e-8


def test_time_limit_is_honoured_by_long_platoons():
    # issue 12.4: the structural bound was O(N²) and every eigenvalue evaluation allocated an
    # N×N work matrix (eig_banded(select="i")), so N = 2·10⁴ ran for minutes whatever the
    # time limit; now the bound is O(N) per bisection step and the search stops at the clock
    n, limit = 20_000, 2.0
    t0 = time.perf_counter()
    res = search_topologies(n, BandwidthLimits(3), time_limit=limit)
    wall = time.perf_counter() - t0
    assert wall < limit + 8.0, wall  # set-up and the final re-check are O(N), not interrupted
    assert res.proven_optimal and res.gap < 1e-8
    assert abs(res.lambda_max - multi_path_lambda_max(n, 3)) < 1e-9


def test_large_platoon_with_floor_reports_an_honest_gap():
    n = 60
    lim = BandwidthLimits(3)
    base = multi_path(n, 3).lambda_min
    res = search_topologies(n, lim, lambda_min_floor=1.05 * base, top=1)
    assert res.method == "heuristic"
    assert res.lambda_min >= 1.05 * base - 1e-12 and lim.admits(res.topology)
    assert res.lower_bound >= structural_lower_bound(n, lim)
    assert res.gap == pytest.approx(res.lambda_max - res.lower_bound)
    assert not res.proven_optimal or res.gap < 1e-8
    assert "sdp_certified" in res.bounds and res.bounds["sdp_certified"] <= res.lambda_max


# ----------------------------------------------------------------------------- infeasibility
@pytest.mark.parametrize(
    ("n", "limits", "match"),
    [
        (4, {"comm_range": 2, "forbidden_links": ((0, 1), (0, 2))}, "out of range"),
        (4, {"comm_range": 2, "leader_fanout": 0}, "leader_fanout=0"),
        (5, {"comm_range": 2, "max_degree": 1}, "max_degree=1"),
        (5, {"comm_range": 3, "max_links": 4}, "max_links=4"),
        (4, {"comm_range": 1, "forbidden_links": ((2, 3),)}, "cannot be reached"),
        (
            4,
            {"comm_range": 2, "required_links": ((0, 1), (0, 2)), "leader_fanout": 1},
            "leader_fanout",
        ),
        (
            4,
            {"comm_range": 2, "required_links": ((1, 2), (1, 3), (0, 1)), "max_degree": 2},
            "max_degree",
        ),
        (3, {"comm_range": 2, "required_links": ((2, 4),)}, "beyond N=3"),
    ],
)
def test_infeasible_limits_raise_typed_errors(n, limits, match):
    lim = BandwidthLimits(**limits)
    with pytest.raises(InfeasibleLimitsError, match=match):
        search_topologies(n, lim)


def test_required_link_outside_range_and_contradictions():
    with pytest.raises(InfeasibleLimitsError, match="longer than the communication range"):
        BandwidthLimits(2, required_links=[(1, 4)])
    with pytest.raises(InfeasibleLimitsError, match="both required and forbidden"):
        BandwidthLimits(2, required_links=[(1, 2)], forbidden_links=[(2, 1)])
    assert issubclass(InfeasibleLimitsError, ValueError)


def test_unreachable_floor_and_exhaustive_infeasibility():
    with pytest.raises(InfeasibleLimitsError, match="unreachable"):
        search_topologies(6, BandwidthLimits(2), lambda_min_floor=1.0)
    # feasible without caps, but with degree 2 no topology reaches this floor (proved)
    full = Topology.from_edges(6, BandwidthLimits(2).candidate_links(6)).lambda_min
    capped = _bf(6, 2, {"max_degree": 2}, None)
    best_capped = max(t[1] for t in capped)
    floor = 0.5 * (best_capped + full)
    assert best_capped < floor < full
    with pytest.raises(InfeasibleLimitsError, match="exhaustive search found none"):
        search_topologies(
            6, BandwidthLimits(2, max_degree=2), lambda_min_floor=floor, method="exact"
        )


# ----------------------------------------------------------------------------- contracts
def test_bad_arguments_are_typed_errors():
    lim = BandwidthLimits(3)
    with pytest.raises(TypeError, match="limits"):
        search_topologies(6, {"comm_range": 3})
    with pytest.raises(ValueError, match="method"):
        search_topologies(6, lim, method="brute")
    with pytest.raises(ValueError, match="top"):
        search_topologies(6, lim, top=0)
    with pytest.raises(ValueError, match="lambda_min_floor"):
        search_topologies(6, lim, lambda_min_floor=-0.1)
    with pytest.raises(TypeError, match="progress"):
        search_topologies(6, lim, progress="yes", method="exact", top=2)
    with pytest.raises(TypeError):
        search_topologies(6, lim, lambda_min=0.1)  # misspelt option
    with pytest.raises(TypeError, match="comm_range"):
        BandwidthLimits(2.5)
    with pytest.raises(ValueError, match="comm_range"):
        BandwidthLimits(0)
    with pytest.raises(TypeError, match="forbidden_links"):
        BandwidthLimits(2, forbidden_links=[(1, 2, 3)])
    with pytest.raises(ValueError, match="different vehicles"):
        BandwidthLimits(2, forbidden_links=[(2, 2)])


def test_limits_semantics():
    lim = BandwidthLimits(2, max_degree=2, leader_fanout=1)
    # degree counts the pin: 1 is pinned and has two follower neighbours -> 3 links
    t = Topology.from_edges(3, [(0, 1), (1, 2), (1, 3)])
    assert any("max_degree" in v for v in lim.violations(t))
    assert lim.admits(Topology.from_edges(3, [(0, 1), (1, 2), (2, 3)]))
    assert not lim.admits(Topology.from_edges(3, [(0, 1), (0, 2), (1, 3)]))  # fan-out 2 > 1
    assert lim.candidate_links(3) == ((0, 1), (0, 2), (1, 2), (1, 3), (2, 3))
    assert lim.effective_fanout(3) == 1
    assert BandwidthLimits(3).effective_fanout(2) == 2  # only two followers to pin


def test_results_round_trip_through_json():
    res = search_topologies(6, BandwidthLimits(3, max_degree=3), lambda_min_floor=0.2, top=3)
    back = TopologySearchResult.from_dict(json.loads(json.dumps(res.to_dict())))
    assert back.to_dict() == res.to_dict()
    assert back.topology == res.topology and back.limits == res.limits
    front = pareto_topologies(4, BandwidthLimits(2))
    fb = ParetoFront.from_dict(json.loads(json.dumps(front.to_dict())))
    assert fb.to_dict() == front.to_dict()
    lim = BandwidthLimits(3, 2, 2, 9, [(1, 4)], [(0, 1)])
    assert BandwidthLimits.from_dict(json.loads(json.dumps(lim.to_dict()))) == lim
    assert "lambda_max=2.61803" in repr(search_topologies(6, BandwidthLimits(3), top=1))


def test_progress_callback_and_time_limit(monkeypatch):
    monkeypatch.setattr(search_mod, "_PROGRESS_DELAY", 0.0)
    seen = []
    search_topologies(8, BandwidthLimits(3), top=4, method="exact", progress=seen.append)
    assert seen and seen[-1].phase == "done"
    assert all(s.elapsed >= 0 and s.nodes >= 0 for s in seen)
    # a tiny time limit stops the exact list phase; the optimum is still proven by the bound
    # (the full list for N = 12 takes about 5000 nodes, ~1 s)
    res = search_topologies(12, BandwidthLimits(3), top=10, method="exact", list_time_limit=0.02)
    assert res.proven_optimal and not res.complete
    assert abs(res.lambda_max - multi_path_lambda_max(12, 3)) < 1e-9


def test_multi_path_requires_valid_k():
    with pytest.raises(ValueError, match="k"):
        multi_path(5, 6)
    with pytest.raises(TopologyError):
        Topology.from_edges(3, [(0, 1), (2, 3)])  # sanity of the core: 2, 3 unreachable


def test_tidy_tables_of_search_results():
    pytest.importorskip("pandas")
    res = search_topologies(7, BandwidthLimits(3), top=6, method="exact", list_time_limit=None)
    df = res.to_frame()
    assert list(df["rank"]) == list(range(1, 7)) and df.attrs["complete"]
    assert list(df.lambda_max) == [c.lambda_max for c in res.candidates]
    assert list(df.links) == [c.links for c in res.candidates]
    assert (df.gap >= 0).all() and df.gap[0] == res.gap
    front = pareto_topologies(4, BandwidthLimits(2)).to_frame()
    assert front.lambda_min.is_monotonic_increasing and front.attrs["proven"]
