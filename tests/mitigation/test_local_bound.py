"""The cutting-plane MILP lower bound under a λ_min floor (issue 23): never above the exact
optimum (brute force over every topology, written here), strictly above the SDP relaxation's
certified bound, refused when forged, solver statuses acted on."""

from __future__ import annotations

import json

import numpy as np
import pytest

from platoon_design import Topology
from platoon_design.errors import InfeasibleLimitsError, ResourceLimitError, SolverError
from platoon_design.mitigation import BandwidthLimits, multi_path, sdp_relaxation
from platoon_design.mitigation import _local_bound as lbm
from platoon_design.mitigation._local_bound import LocalBound, local_lower_bound


def brute_force(n: int, r: int, floor: float, max_degree=None, fanout=None) -> float:
    """Smallest λ_max over every link set on n followers, range r, with λ_min ≥ floor
    (and the follower degree and leader fan-out caps)."""
    links = [(i, j) for i in range(n + 1) for j in range(i + 1, n + 1) if j - i <= r]
    E = len(links)
    M = np.zeros((E, n, n))
    for e, (i, j) in enumerate(links):
        M[e, j - 1, j - 1] += 1
        if i > 0:
            M[e, i - 1, i - 1] += 1
            M[e, i - 1, j - 1] -= 1
            M[e, j - 1, i - 1] -= 1
    masks = np.arange(2**E, dtype=np.int64)
    B = ((masks[:, None] >> np.arange(E)[None, :]) & 1).astype(float)
    if max_degree is not None:
        inc = np.zeros((E, n + 1))
        for e, (i, j) in enumerate(links):
            inc[e, i] += 1
            inc[e, j] += 1
        deg = B @ inc
        B = B[(deg[:, 1:].max(axis=1) <= max_degree) & (deg[:, 0] <= fanout)]
    ev = np.linalg.eigvalsh(np.einsum("se,eij->sij", B, M))
    ok = ev[:, 0] >= floor
    return float(ev[ok, -1].min())


def quarter_floor(n: int, r: int, q: float) -> float:
    lim = BandwidthLimits(r)
    base = multi_path(n, r).lambda_min
    dense = Topology.from_edges(n, lim.candidate_links(n)).lambda_min
    return base + q * (dense - base)


CASES = [(6, 2, 0.25), (6, 2, 0.5), (6, 3, 0.5)]


@pytest.fixture(scope="module")
def solved():
    out = {}
    for n, r, q in CASES:
        f = quarter_floor(n, r, q)
        out[n, r, q] = (f, local_lower_bound(n, BandwidthLimits(r), lambda_min_floor=f))
    return out


@pytest.mark.parametrize("case", CASES)
def test_bound_is_below_and_reaches_the_brute_force_optimum(solved, case):
    n, r, _ = case
    f, b = solved[case]
    opt = brute_force(n, r, f)
    assert b.value <= opt  # a lower bound for every topology meeting the floor
    assert b.status == "exact"  # the cutting planes closed on these sizes ...
    assert b.value >= opt - 1e-4 * (1 + opt)  # ... so the bound is the optimum
    ex = Topology.from_edges(n, b.exact)
    assert ex.lambda_min >= f * (1 - 1e-9) and abs(ex.lambda_max - opt) < 1e-6


def test_bound_is_strictly_above_the_sdp_relaxation(solved):
    gains = []
    for (n, r, _q), (f, b) in solved.items():
        sdp = sdp_relaxation(n, BandwidthLimits(r), lambda_min_floor=f).certified
        gains.append(b.value - sdp)
    assert min(gains) > 0.3  # measured 1.04-1.08 on these cases


def test_the_floor_raises_the_bound_above_the_unconstrained_optimum(solved):
    # without the knapsack (floor cuts) the MILP would return at most the optimum without a
    # floor, which the brute force gives here
    for (n, r, _q), (_f, b) in solved.items():
        assert b.value > brute_force(n, r, 0.0) + 0.5


def test_a_time_limited_bound_is_still_a_lower_bound():
    # N = 10, range 3: the cutting planes do not close in 1 s; the dual bound must stay below
    # the exact optimum (the exact search proves it), the incumbent is not used
    from platoon_design.mitigation import search_topologies

    lim = BandwidthLimits(3)
    f = quarter_floor(10, 3, 0.5)
    b = local_lower_bound(10, lim, lambda_min_floor=f, time_limit=1.0)
    assert b.status == "time_limit" and b.exact is None
    opt = search_topologies(10, lim, lambda_min_floor=f, top=1, method="exact")
    assert opt.proven_optimal
    assert b.value <= opt.lambda_max


def test_caps_are_imposed():
    lim = BandwidthLimits(2, max_degree=2, leader_fanout=1)
    b = local_lower_bound(4, lim, lambda_min_floor=0.1)
    best = brute_force(4, 2, 0.1, max_degree=2, fanout=1)
    assert best > brute_force(4, 2, 0.1) + 0.5  # the caps bind here (3.532 against 2.618)
    assert b.status == "exact" and best - 1e-4 <= b.value <= best


def test_round_trip_and_forgeries_refused(solved):
    _f, b = solved[6, 2, 0.25]
    d = json.loads(json.dumps(b.to_dict()))
    assert LocalBound.from_dict(d) == b
    forged = dict(d, value=b.value + 0.01)  # above HiGHS's dual bound
    with pytest.raises(ValueError, match="dual bound"):
        LocalBound.from_dict(forged)
    forged = dict(d, exact=d["exact"][1:])  # a link dropped: the floor no longer holds
    with pytest.raises(ValueError, match="re-check"):
        LocalBound.from_dict(forged)
    forged = dict(d, top_vectors=[d["top_vectors"][0][:-1]])
    with pytest.raises(ValueError, match="top_vectors"):
        LocalBound.from_dict(forged)


def test_bad_input_and_solver_status(monkeypatch):
    lim = BandwidthLimits(2)
    with pytest.raises(ValueError, match="lambda_min_floor"):
        local_lower_bound(5, lim, lambda_min_floor=0.0)
    with pytest.raises(ResourceLimitError, match="n="):
        local_lower_bound(lbm.MAX_FOLLOWERS + 1, lim, lambda_min_floor=0.1)
    with pytest.raises(InfeasibleLimitsError, match="lambda_min_floor"):
        local_lower_bound(5, lim, lambda_min_floor=10.0)
    import scipy.optimize

    class Res:
        def __init__(self, status):
            self.status, self.message, self.x, self.fun = status, "injected", None, None
            self.mip_dual_bound = None

    for status, err in ((4, SolverError), (2, InfeasibleLimitsError)):
        monkeypatch.setattr(scipy.optimize, "milp", lambda *a, _s=status, **k: Res(_s))
        with pytest.raises(err):
            local_lower_bound(5, lim, lambda_min_floor=0.1)


def test_search_combines_the_local_bound_and_keeps_its_results():
    from platoon_design.mitigation import search_topologies

    lim = BandwidthLimits(2)
    f = quarter_floor(8, 2, 0.5)
    kw = dict(lambda_min_floor=f, top=1, method="heuristic", time_limit=0.5)
    plain = search_topologies(8, lim, **kw)
    both = search_topologies(8, lim, local_bound=60.0, **kw)  # closes in about 2 s
    assert "local_milp" not in plain.bounds  # off by default
    loc = both.bounds["local_milp"]
    # the MILP bound is above the SDP relaxation's certified bound (5.0702 against 4.3221)
    assert loc > sdp_relaxation(8, lim, lambda_min_floor=f).certified + 0.3
    assert loc <= brute_force(8, 2, f) <= loc + 1e-4 * (1 + loc)
    # combined: the largest certified bound, never above the best found (the local search is
    # clock-driven, so the two runs' topologies are not compared)
    certified = [v for k, v in both.bounds.items() if k != "sdp_relaxation"]
    assert both.lower_bound == min(max(certified), both.lambda_max)
    with pytest.raises(ValueError, match="local_bound"):
        search_topologies(8, lim, local_bound=-1.0, **kw)


def test_the_incumbent_is_never_the_bound(monkeypatch):
    # a round stopped by HiGHS's limit (status 1) with its incumbent far above its dual bound:
    # the bound is the dual bound, which stays below the brute-force optimum
    import scipy.optimize

    real = scipy.optimize.milp

    def stopped_early(*a, **k):
        res = real(*a, **k)
        res.status, res.fun = 1, float(res.fun) + 10.0
        return res

    monkeypatch.setattr(scipy.optimize, "milp", stopped_early)
    f = quarter_floor(6, 2, 0.5)
    b = local_lower_bound(6, BandwidthLimits(2), lambda_min_floor=f)
    assert b.status == "time_limit" and b.rounds == 1 and b.exact is None
    assert b.value <= brute_force(6, 2, f)
    assert b.value == b.dual_bounds[0] - lbm._DUAL_SLACK * (1 + abs(b.dual_bounds[0]))


def test_the_lagrangian_cut_holds_on_every_topology_meeting_the_floor():
    # brute force over every link set of N = 6, range 2 (2^11): λ_max ≥ cost·y + const
    from platoon_design.mitigation.relaxation import lagrangian_cut

    n, r = 6, 2
    f = quarter_floor(n, r, 0.5)
    lim = BandwidthLimits(r)
    cost, const = lagrangian_cut(n, lim, lambda_min_floor=f)
    links = lim.candidate_links(n)
    E = len(links)
    M = np.zeros((E, n, n))
    for e, (i, j) in enumerate(links):
        M[e, j - 1, j - 1] += 1
        if i > 0:
            M[e, i - 1, i - 1] += 1
            M[e, i - 1, j - 1] -= 1
            M[e, j - 1, i - 1] -= 1
    B = ((np.arange(2**E)[:, None] >> np.arange(E)[None, :]) & 1).astype(float)
    ev = np.linalg.eigvalsh(np.einsum("se,eij->sij", B, M))
    ok = ev[:, 0] >= f
    lhs = B[ok] @ cost + const
    assert np.all(ev[ok, -1] >= lhs - 1e-9)
    # and it is not vacuous: it reaches the SDP bound's box part at its minimiser
    assert lhs.max() > sdp_relaxation(n, lim, lambda_min_floor=f).details["box"] - 1e-6


def test_the_sdp_cut_lifts_a_long_platoon_to_the_relaxation():
    # N = 30, range 3, 25 % floor: the cutting planes alone stay near 3.47 within seconds; with
    # the Lagrangian cut the MILP starts from the SDP bound's box part (4.6489), and stays
    # below λ_max of an admissible topology meeting the floor (the densest one)
    n, lim = 30, BandwidthLimits(3)
    f = quarter_floor(n, 3, 0.25)
    b = local_lower_bound(n, lim, lambda_min_floor=f, time_limit=2.0)
    box = sdp_relaxation(n, lim, lambda_min_floor=f).details["box"]
    assert b.value >= box - 1e-5 * (1 + box)
    assert b.value <= Topology.from_edges(n, lim.candidate_links(n)).lambda_max
