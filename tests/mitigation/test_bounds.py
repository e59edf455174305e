"""Closed forms and lower bounds: numpy eigenvalues, random graphs and the exact search."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest

from platoon_design import Topology
from platoon_design.mitigation import (
    BandwidthLimits,
    RelaxationBound,
    lagrangian_bound,
    multi_path,
    multi_path_lambda_max,
    pinned_path_lambda_max,
    pinned_path_lambda_min,
    sdp_relaxation,
    search_topologies,
    simple_path_bound,
    structural_lower_bound,
)


def path_H(m: int, ends: int) -> np.ndarray:
    H = 2 * np.eye(m) - np.eye(m, k=1) - np.eye(m, k=-1)
    H[-1, -1] = 1.0 if ends == 1 else 2.0  # the pinned end(s) keep 2 on the diagonal
    return H


@pytest.mark.parametrize("ends", [1, 2])
@pytest.mark.parametrize("m", [1, 2, 3, 5, 8, 13])
def test_pinned_path_closed_forms(m, ends):
    ev = np.linalg.eigvalsh(path_H(m, ends))
    assert abs(pinned_path_lambda_max(m, ends=ends) - ev[-1]) < 1e-12
    assert abs(pinned_path_lambda_min(m, ends=ends) - ev[0]) < 1e-12


def test_paper_values_from_closed_forms():
    # notes, section 2 and 5 (7 and 6 digits)
    assert abs(pinned_path_lambda_max(6) - 3.7709121) < 5e-8
    assert abs(pinned_path_lambda_min(6) - 0.0581164) < 5e-8
    assert abs(multi_path_lambda_max(6, 3) - 2.618034) < 5e-7


@pytest.mark.parametrize(("n", "k"), [(6, 3), (7, 3), (10, 4), (17, 5), (40, 3), (9, 9)])
def test_multi_path_topology_matches_closed_form(n, k):
    t = multi_path(n, k)
    m = -(-n // k)
    assert abs(t.lambda_max - (2 + 2 * math.cos(2 * math.pi / (2 * m + 1)))) < 1e-9
    assert abs(t.lambda_max - multi_path_lambda_max(n, k)) < 1e-9
    assert t.pins == tuple(range(1, k + 1)) and t.num_links == n
    assert max(j - i for i, j in t.links) == k  # needs communication range k


@pytest.mark.parametrize("m", [1, 2, 3, 4, 7, 12, 50, 333])
def test_structural_bound_is_the_closed_form(m):
    """β(m) is computed as a minimum over every pin position; the end pin attains it."""
    k = 3
    n = m * k
    beta = structural_lower_bound(n, k)
    closed = pinned_path_lambda_max(m)
    assert closed - 1e-8 <= beta <= closed
    assert simple_path_bound(n, k) <= beta + 1e-8  # 4 − 3/m is valid (equal at m = 1), weaker
    if m > 1:
        assert simple_path_bound(n, k) < beta - 1e-3


def test_simple_bound_is_weaker_for_every_m():
    """``simple_path_bound`` (4 − 3/m) never exceeds the exact pinned-path value, which is
    checked against numpy eigenvalues of the path Laplacian pinned at one end."""
    from platoon_design.mitigation.bounds import multi_path_lambda_max, simple_path_bound

    for m in (*range(1, 41), 97, 250, 1000, 2000):
        exact = multi_path_lambda_max(m, 1)  # one path of m followers pinned at one end
        assert simple_path_bound(m, 1) <= exact + 1e-12
        if m <= 250:
            # vehicle 1: the leader (pin) and vehicle 2; the last vehicle: one neighbour
            H = np.diag(np.r_[np.full(m - 1, 2.0), 1.0]) if m > 1 else np.ones((1, 1))
            H -= np.diag(np.ones(m - 1), 1) + np.diag(np.ones(m - 1), -1)
            assert np.linalg.eigvalsh(H)[-1] == pytest.approx(exact, abs=1e-9)
    ms = np.arange(1, 2001)
    assert np.all(4 - 3 / ms <= 2 + 2 * np.cos(2 * np.pi / (2 * ms + 1)) + 1e-12)


def _random_topology(rng, n, k, extra):
    """A random graph (no range limit) whose leader pins at most k followers."""
    comps = rng.integers(1, min(k, n) + 1)
    labels = rng.permutation(np.arange(n) % comps)
    edges = set()
    for c in range(comps):
        members = (np.flatnonzero(labels == c) + 1).tolist()
        rng.shuffle(members)
        for t in range(1, len(members)):
            edges.add(tuple(sorted((members[t], members[int(rng.integers(t))]))))
        edges.add((0, members[int(rng.integers(len(members)))]))
        for _ in range(extra):
            a, b = rng.choice(members, 2) if len(members) > 1 else (members[0], members[0])
            if a != b:
                edges.add(tuple(sorted((int(a), int(b)))))
    pins = sum(1 for i, _ in edges if i == 0)
    spare = [j for j in range(1, n + 1) if (0, j) not in edges]
    for j in rng.permutation(spare)[: max(0, k - pins) * int(rng.integers(0, 2))]:
        edges.add((0, int(j)))
    return Topology.from_edges(n, sorted(edges))


def test_structural_bound_holds_on_random_graphs():
    """Fact 3 for arbitrary graphs with at most k pins (any range, any extra links)."""
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(400):
        n = int(rng.integers(1, 13))
        k = int(rng.integers(1, 5))
        t = _random_topology(rng, n, k, int(rng.integers(0, 3)))
        assert len(t.pins) <= k
        assert t.lambda_max >= structural_lower_bound(n, k) - 1e-12
        checked += 1
    assert checked == 400


@pytest.mark.parametrize(
    ("n", "r", "kw", "floor"),
    [
        (6, 3, {}, None),
        (6, 2, {"max_degree": 3}, 0.1),
        (7, 3, {"leader_fanout": 2}, 0.2),
        (5, 3, {"required_links": ((1, 2),), "max_links": 6}, None),
    ],
)
def test_sdp_relaxation_is_valid_and_certified(n, r, kw, floor):
    lim = BandwidthLimits(r, **kw)
    opt = search_topologies(n, lim, lambda_min_floor=floor, top=1, method="exact").lambda_max
    rel = sdp_relaxation(n, lim, lambda_min_floor=floor)
    assert rel.status == "optimal"
    assert rel.certified <= opt + 1e-12
    assert rel.certified <= rel.value + 1e-5  # dual bound vs the solver's value (tolerance)
    assert rel.value <= opt + 1e-6
    w = np.array(rel.weights)
    assert w.shape == (len(lim.candidate_links(n)),) and np.all((0 <= w) & (w <= 1))
    back = RelaxationBound.from_dict(json.loads(json.dumps(rel.to_dict())))
    assert back.to_dict() == rel.to_dict()


def test_sdp_relaxation_is_weak_for_trees():
    """Valid but weak: on the paper's case it is more than 20 % below the optimum, and the
    structural bound is the one that closes the gap."""
    lim = BandwidthLimits(3)
    rel = sdp_relaxation(6, lim)
    opt = multi_path_lambda_max(6, 3)
    assert rel.certified < 0.8 * opt
    assert structural_lower_bound(6, lim) > rel.certified
    # for range 3 the relaxation does not grow with N (weights 1/3 on every span-3 link)
    assert abs(sdp_relaxation(60, lim).value - sdp_relaxation(120, lim).value) < 0.5


def test_lagrangian_bound_is_valid_for_any_matrix():
    lim = BandwidthLimits(3)
    n = 6
    opt = multi_path_lambda_max(n, 3)
    rng = np.random.default_rng(3)
    for _ in range(30):
        G = rng.standard_normal((n, n))
        Y = G @ G.T if rng.random() < 0.5 else G + G.T  # PSD or indefinite: both are valid
        assert lagrangian_bound(n, lim, Y) <= opt + 1e-12
    # the top eigenvector of the optimum gives a non-trivial bound
    t = multi_path(n, 3)
    _, V = np.linalg.eigh(t.H)
    lb = lagrangian_bound(n, lim, np.outer(V[:, -1], V[:, -1]))
    assert 0.5 < lb <= opt + 1e-12
    # with a floor and a Z multiplier
    floor = 0.3
    opt_f = search_topologies(n, lim, lambda_min_floor=floor, top=1, method="exact").lambda_max
    Z = 0.1 * np.eye(n)
    assert lagrangian_bound(n, lim, np.eye(n), Z=Z, lambda_min_floor=floor) <= opt_f + 1e-12


def test_bound_inputs_are_checked():
    lim = BandwidthLimits(3)
    with pytest.raises(ValueError, match="Y must have shape"):
        lagrangian_bound(6, lim, np.eye(5))
    with pytest.raises(TypeError, match="limits"):
        sdp_relaxation(6, 3)
    with pytest.raises(ValueError, match="lambda_min_floor"):
        sdp_relaxation(6, lim, lambda_min_floor=-1.0)
    with pytest.raises(ValueError, match="ends"):
        pinned_path_lambda_max(3, ends=3)
    with pytest.raises(ValueError, match="solver"):
        sdp_relaxation(6, lim, solver="NOPE")


@pytest.mark.parametrize("m", [*range(1, 41), 97])
def test_beta_is_the_minimum_over_every_pin_position(m):
    # independent reference: a dense eigvalsh for each pinned vertex p (fact 3, β(m))
    from platoon_design.mitigation.bounds import _beta

    L = 2 * np.eye(m) - np.eye(m, k=1) - np.eye(m, k=-1)
    L[0, 0] = L[-1, -1] = 1.0
    if m == 1:
        L[0, 0] = 0.0
    ref = min(np.linalg.eigvalsh(L + np.diag(np.eye(m)[p]))[-1] for p in range(m))
    assert abs(_beta(m) - ref) < 1e-12


def test_structural_bound_of_a_million_followers():
    # issue 12.4: one tridiagonal solve per pin position made the bound O(N²) (hours here);
    # the twisted factorisations test every position at once, O(N) per bisection step
    n = 10**6
    t0 = time.perf_counter()
    lb = structural_lower_bound(n, BandwidthLimits(3))
    assert time.perf_counter() - t0 < 20.0
    m = -(-n // 3)
    exact = 2.0 + 2.0 * math.cos(2.0 * math.pi / (2 * m + 1))  # fact 2, attained (fact 3)
    assert exact - 1e-8 <= lb <= exact


@pytest.mark.parametrize("n", [49, 120, 300])
def test_banded_extremes_against_eigvalsh(n):
    from platoon_design.mitigation._banded import banded_extremes

    rng = np.random.default_rng(n)
    edges = [
        (i, j)
        for i in range(n + 1)
        for j in range(i + 1, min(n, i + 3) + 1)
        if j == i + 1 or rng.random() < 0.4
    ]
    H = Topology.from_edges(n, edges).H
    ab = np.zeros((4, n))
    for k in range(4):
        ab[k, : n - k] = np.diagonal(H, -k)
    w = np.linalg.eigvalsh(H)
    lo, hi = banded_extremes(ab)
    assert abs(lo - w[0]) < 1e-11 and abs(hi - w[-1]) < 1e-11
    lo, hi = banded_extremes(ab, atol=0.0, rtol=4 * np.finfo(float).eps)
    assert abs(lo - w[0]) < 1e-12 * max(1.0, w[0]) + 1e-14 and abs(hi - w[-1]) < 1e-13
