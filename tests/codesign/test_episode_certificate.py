"""Issue 22.1: the clock-automaton certificate of the triggered loop over D(a, g), re-derived.

Every reference here is written in the test: the dense ``2N``-dimensional closed loop in
vehicle coordinates (``np.kron``, no eigenbasis of the package), the class's automaton edges
enumerated by hand, the worst periodic schedules' period maps, and an event-triggered
simulation (predictor hold, every vehicle re-broadcasting until the per-vehicle rule holds).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from platoon_design import GainAttack, PlatoonModel, Topology
from platoon_design.attacks import DwellTime
from platoon_design.codesign import CoDesign, co_design
from platoon_design.codesign import _episode_sigma as sigma_mod
from platoon_design.codesign._episode import DwellEpisodeCertificate, certify_dwell_episode
from platoon_design.codesign._episode_sigma import largest_sigma_episode
from platoon_design.errors import CertificateSearchError, NotSupportedError, SerializationError

MODEL = PlatoonModel()
TOP = Topology.from_edges(3, [(0, 1), (1, 2), (2, 3), (0, 3)])
K = np.array([[0.3, 0.9]])
KG = np.array([[0.3, 3.25]])  # every follower attacked, k_v overwritten
A_, G_ = 12, 88  # the reference attack's class D(12, 88)
#: H = L + diag(pinning) of TOP by hand: followers 1-2-3 in a path, 1 and 3 see the leader
H_HAND = np.array([[2.0, -1.0, 0.0], [-1.0, 2.0, -1.0], [0.0, -1.0, 2.0]])


def dense(top, K):
    """Dense one-step maps in vehicle coordinates: (Ŝ, Ê, Q) with Q = H ⊗ I₂."""
    H = H_HAND
    A, B = MODEL.A, MODEL.B
    N = H.shape[0]
    S = np.kron(np.eye(N), A) - np.kron(H, B @ K)
    E = -np.kron(H, B @ K)
    return S, E, np.kron(H, np.eye(2)), H


def full_P(cert, top, node):
    """``P_q`` in vehicle coordinates from the per-mode blocks (eigh of H, in the test)."""
    _S, _E, _Q, H = dense(top, K)
    w, U = np.linalg.eigh(H)
    blocks = [cert.P[int(np.argmin(np.abs(cert.lambdas - x))), node] for x in w]
    D = np.zeros((2 * w.size, 2 * w.size))
    for j, b in enumerate(blocks):
        D[2 * j : 2 * j + 2, 2 * j : 2 * j + 2] = b
    UI = np.kron(U, np.eye(2))
    return UI @ D @ UI.T


def hand_edges(a, g):
    """The automaton of D(a, g) enumerated independently: R = 0, A_k = k, S_k = a + k."""
    out = [(0, 0, "S"), (0, 1, "G")]
    out += [(k, k + 1, "G") for k in range(1, a)]
    out += [(k, a + 1, "S") for k in range(1, a + 1)]  # attack -> safe switch, any length
    out += [(a + k, a + k + 1, "S") for k in range(1, g - 1)]
    out += [(a + g - 1, 0, "S")]
    return out


def tightest(sigma, steps=6, lo=0.95, a=A_, g=G_):
    """The smallest certified step factor at σ (bisection on the asked factor, in the test;
    ``lo`` not certified)."""
    hi = 1.0 - 1e-6
    best = certify_dwell_episode(TOP, K, KG, max_attack=a, min_gap=g, sigma=sigma, model=MODEL)
    assert best is not None
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        c = certify_dwell_episode(
            TOP, K, KG, max_attack=a, min_gap=g, sigma=sigma, model=MODEL, step_factor=mid
        )
        if c is None:
            lo = mid
        else:
            hi = mid
            if c.step_factor < best.step_factor:
                best = c
    return best


#: A threshold the certificate reaches for (TOP, K) (largest_sigma_episode gives ~1.1e-3).
SIGMA = 1e-3


@pytest.fixture(scope="module")
def sigma_max():
    c = certify_dwell_episode(TOP, K, KG, max_attack=A_, min_gap=G_, sigma=SIGMA, model=MODEL)
    assert c is not None and c.sigma == SIGMA
    return c


def test_largest_sigma_is_bracketed():
    """The bisection's σ is certified and twice of it is not (a small class: fast)."""
    c = largest_sigma_episode(TOP, K, KG, max_attack=3, min_gap=30, model=MODEL, sigma_max=0.05)
    assert c is not None and c.sigma > 0
    again = certify_dwell_episode(TOP, K, KG, max_attack=3, min_gap=30, sigma=2.2 * c.sigma,
                                  model=MODEL)  # fmt: skip
    assert again is None


def plain_bisection(attempt, hi, steps=6, floor=2.0**-10):
    """The issue 22.1 search, written here: the lower end, then ``steps`` log-bisection steps
    (floats by √(lo·hi)), ``σ = 0`` when the lower end fails."""
    lo = hi * floor
    found = attempt(lo)
    if found is None:
        return attempt(0.0)
    for _ in range(steps):
        mid = np.sqrt(lo * hi)
        c = attempt(mid)
        if c is None:
            hi = mid
        else:
            lo, found = mid, c
    return found


@pytest.fixture(scope="module")
def plain_ref():
    """The plain bisection's certificate for (TOP, K) over D(2, 10), σ ≤ 0.05."""
    return plain_bisection(
        lambda s: certify_dwell_episode(TOP, K, KG, max_attack=2, min_gap=10, sigma=s, model=MODEL),
        0.05,
    )


def test_screened_search_is_the_plain_bisection_on_the_solver(plain_ref):
    """The single-mode screen (issue 22) returns the plain bisection's σ and certificate,
    bit for bit, with fewer joint solves."""
    import platoon_design.codesign._episode as ep_mod

    a, g = 2, 10
    joint = []
    real = ep_mod.certify_dwell_episode

    def counted(*args, **kw):
        joint.append(kw["sigma"])
        return real(*args, **kw)

    ref = plain_ref
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(ep_mod, "certify_dwell_episode", counted)
        got = largest_sigma_episode(TOP, K, KG, max_attack=a, min_gap=g, model=MODEL,
                                    sigma_max=0.05)  # fmt: skip
    assert got.sigma == ref.sigma > 0
    assert np.array_equal(got.P, ref.P) and np.array_equal(got.tau, ref.tau)
    assert len(joint) < 7  # the plain search solves the joint problem 7 times


class _Top:
    def __init__(self, lam):
        self.eigenvalues = np.asarray(lam, dtype=float)


@pytest.mark.parametrize("seed", range(40))
def test_screened_search_matches_plain_bisection_on_any_monotone_feasibility(seed):
    """Logic of the screen against the plain bisection on synthetic monotone feasibility:
    mode j alone feasible iff σ ≤ s_j, the joint problem iff σ ≤ s ≤ min_j s_j (a mode
    alone is a relaxation); thresholds drawn on a log scale around the grid, so every path
    (bound by the largest mode, by another, by the shared multipliers, below the grid's
    lower end, above its top) is met."""
    import platoon_design.codesign._episode as ep_mod

    rng = np.random.default_rng(seed)
    m, hi = int(rng.integers(1, 6)), 1.0
    lam = np.sort(rng.uniform(0.2, 4.0, m))
    s_mode = 10.0 ** rng.uniform(-3.6, 0.3, m)  # the grid spans [2^-10, 1)
    # the joint threshold: the modes' minimum, or below it (coupling), sometimes far below
    s_joint = s_mode.min() * (1.0 if rng.random() < 0.3 else 10.0 ** -rng.uniform(0, 2.5))
    if seed % 10 == 0:  # everything certified up to the grid's last point below sigma_max
        s_mode = 1.0 + rng.uniform(0.0, 1.0, m)
        s_joint = 0.95 if seed % 20 else 2.0
    calls = {"joint": 0}

    def fake_joint(topology, K_, Kg_, *, max_attack, min_gap, sigma, model):
        calls["joint"] += 1
        return _Fake(sigma) if sigma <= s_joint else None

    def fake_alone(lam_j, model, K_, Kg_, a, g, sigma):
        return sigma <= s_mode[int(np.flatnonzero(lam == lam_j)[0])]

    ref = plain_bisection(lambda s: _Fake(s) if s <= s_joint else None, hi)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(ep_mod, "certify_dwell_episode", fake_joint)
        mp.setattr(sigma_mod, "_mode_alone", fake_alone)
        got = largest_sigma_episode(_Top(lam), K, KG, max_attack=2, min_gap=10, model=MODEL,
                                    sigma_max=hi)  # fmt: skip
    assert got.sigma == ref.sigma  # the same float
    assert calls["joint"] <= 13  # the plain search: 7 (2 when its lower end fails)


def test_grid_points_are_the_plain_bisections_floats():
    """Every grid index's σ is the float a plain bisection ending there computes (the path
    of √(lo·hi) replayed in the test by thresholds between the grid points)."""

    hi, steps = 3.7e-4, sigma_mod.SIGMA_STEPS
    ref = []
    for i in range(2**steps):
        cut = hi * 2.0 ** (-10 * (1 - (i + 0.5) / 2**steps))  # between points i and i + 1
        ref.append(plain_bisection(lambda s, c=cut: _Fake(s) if s <= c else None, hi).sigma)
    got = [sigma_mod._grid_sigma(hi, i, steps) for i in range(2**steps)]
    assert got == ref and len(set(got)) == 2**steps


class _Fake:
    def __init__(self, sigma):
        self.sigma = sigma


def test_every_edge_holds_on_the_dense_closed_loop(sigma_max):
    """Each hand-enumerated edge, dense in vehicle coordinates, with the trigger set's term."""
    c = sigma_max
    S, E, Q, _H = dense(TOP, K)
    Sg, Eg, _Q, _H = dense(TOP, KG)
    n2 = S.shape[0]
    Z = np.zeros((n2, n2))
    QQ = np.hstack([Q, Q])
    C = c.sigma * QQ.T @ QQ - np.block([[Z, Z], [Z, np.eye(n2)]])
    edges = hand_edges(A_, G_)
    assert len(edges) == c.tau.size
    # the package's edge order is its own: match each hand edge by its multiplier-free check
    Ps = [full_P(c, TOP, q) for q in range(A_ + G_)]
    worst = -np.inf
    for src, dst, kind in edges:
        M = np.hstack([Sg, Eg]) if kind == "G" else np.hstack([S, E])
        base = M.T @ Ps[dst] @ M - c.step_factor * (1 + 1e-7) * np.block([[Ps[src], Z], [Z, Z]])
        # some multiplier τ ≥ 0 of the certificate must make it negative semidefinite
        best = min(np.linalg.eigvalsh(base + t * C).max() / np.abs(Ps[src]).max() for t in c.tau)
        worst = max(worst, best)
    assert worst <= 1e-8, worst


def test_dense_period_maps_at_sigma0_bound_and_tightness():
    """σ = 0: every worst period map S^g G^k (k = 1..a) contracts P_R by c^{k+g}, and the
    certified decay per period is within 10× of the worst schedule's exact growth."""
    c = tightest(0.0, steps=8, lo=0.9)
    S, _E, _Q, _H = dense(TOP, K)
    G, _E2, _Q2, _H2 = dense(TOP, KG)
    PR = full_P(c, TOP, 0)
    Sg = np.linalg.matrix_power(S, G_)
    rates = []
    for k in range(1, A_ + 1):
        Phi = Sg @ np.linalg.matrix_power(G, k)
        gen = np.linalg.eigvals(np.linalg.solve(PR, Phi.T @ PR @ Phi)).real.max()
        assert gen <= c.step_factor ** (k + G_) * (1 + 1e-7)
        rho = np.abs(np.linalg.eigvals(Phi)).max()
        rates.append(rho ** (2.0 / (k + G_)))  # the schedule's exact per-step factor of V
    worst_period = max(rates) ** (A_ + G_)
    assert worst_period <= c.period_decay * (1 + 1e-9)  # sound
    assert c.period_decay <= 10 * worst_period  # not more than 10x conservative


def simulate_trigger(top, K, Kg, sigma, mask, x0):
    """The event-triggered loop in δ coordinates (predictor hold), written here: per step,
    every vehicle whose ``‖e_i‖² > σ‖q̂_i‖²`` broadcasts, repeated until none does."""
    H = H_HAND
    A, B = MODEL.A, MODEL.B
    N = H.shape[0]
    d = x0.copy()
    xh = x0.copy()
    out = [d.copy()]
    for t in range(mask.size):
        while True:
            q = -(H @ xh)
            e = xh - d
            bad = (e**2).sum(1) > sigma * (q**2).sum(1) + 1e-300
            if not bad.any():
                break
            xh[bad] = d[bad]
        Kt = Kg if mask[t] else K
        u = (q @ Kt.T).ravel()
        d = d @ A.T + np.outer(u, B.ravel())
        xh = xh @ A.T  # receivers extrapolate (predictor hold)
        out.append(d.copy())
        assert N == d.shape[0]
    return np.array(out)


def test_simulated_worst_schedule_obeys_and_approaches_the_certificate(sigma_max):
    """σ > 0: along the worst periodic schedule (burst a, gap g) the simulated loop decays no
    faster per period than the certificate allows... and the certificate is not 10× slack.
    (The class D(4, 30): the same conditions with a third of the LMIs of D(12, 88).)"""
    a, g = 4, 30
    sigma = sigma_max.sigma / 16
    c = tightest(sigma, steps=6, lo=0.85, a=a, g=g)
    S, _E, _Q, _H = dense(TOP, K)
    G, _E2, _Q2, _H2 = dense(TOP, KG)
    Phi = np.linalg.matrix_power(S, g) @ np.linalg.matrix_power(G, a)
    w, V = np.linalg.eig(Phi)
    x0 = np.real(V[:, np.argmax(np.abs(w))]).reshape(-1, 2)
    periods = 6
    mask = np.tile(np.r_[np.ones(a, bool), np.zeros(g, bool)], periods)
    traj = simulate_trigger(TOP, K, KG, sigma, mask, x0)
    PR = full_P(c, TOP, 0)
    Vs = np.array([traj[p * (a + g)].ravel() @ PR @ traj[p * (a + g)].ravel()
                   for p in range(periods + 1)])  # fmt: skip
    ratios = Vs[1:] / Vs[:-1]
    assert np.all(ratios <= c.period_decay * (1 + 1e-9)), (ratios, c.period_decay)  # sound
    assert ratios.max() >= c.period_decay / 10, (ratios, c.period_decay)  # within 10x


def test_refuses_to_exist_when_the_recheck_fails(sigma_max):
    d = sigma_max.to_dict()
    DwellEpisodeCertificate.from_dict(d)  # round trip holds
    bad = dict(d, tau=[-x for x in d["tau"]])
    with pytest.raises(CertificateSearchError):
        DwellEpisodeCertificate.from_dict(bad)
    bad = dict(d, sigma=10 * d["sigma"])  # a larger trigger set than certified
    with pytest.raises(CertificateSearchError):
        DwellEpisodeCertificate.from_dict(bad)
    bad = dict(d, period_decay=0.5 * d["period_decay"])
    with pytest.raises(CertificateSearchError):
        DwellEpisodeCertificate.from_dict(bad)


@pytest.fixture(scope="module")
def designs():
    kw = dict(attack=GainAttack(), budget=DwellTime(3, 30), objective="max_sigma", gain=K,
              steps=100, candidates=1)  # fmt: skip
    return co_design(TOP, certificate="episode", **kw), co_design(TOP, **kw)


def test_co_design_episode_route(designs):
    ep, one = designs
    assert ep.search["certificate"] == "episode" and one.search["certificate"] == "one_step"
    assert ep.episode is not None and ep.covered and ep.period_decay < 1
    assert ep.period_decay == ep.episode.period_decay and ep.episode.sigma == ep.sigma
    # the finer certificate never certifies a smaller σ for the same pair
    assert ep.sigma >= one.sigma
    assert "period_decay=" in repr(ep)


def test_co_design_json_round_trip_and_forgery(designs):
    ep, _ = designs
    js = json.loads(json.dumps(ep.to_dict()))
    assert CoDesign.from_dict(js) == ep
    forged = json.loads(json.dumps(js))
    forged["period_decay"] = 0.5 * js["period_decay"]
    with pytest.raises(SerializationError, match="period_decay"):
        CoDesign.from_dict(forged)
    forged = json.loads(json.dumps(js))
    forged["episode"]["P"][0][0][0][0] *= -1.0
    with pytest.raises(SerializationError):
        CoDesign.from_dict(forged)
    forged = json.loads(json.dumps(js))
    forged["episode"]["min_gap"] = 50  # another class than the one required
    with pytest.raises(SerializationError):
        CoDesign.from_dict(forged)


def test_episode_needs_a_dwell_class():
    with pytest.raises(NotSupportedError, match="certificate='episode'"):
        co_design(TOP, attack=GainAttack(), budget=0.05, gain=K, certificate="episode", steps=20)
    with pytest.raises(ValueError, match="certificate"):
        co_design(TOP, attack=GainAttack(), budget=0.05, gain=K, certificate="two_step")
    d = co_design(TOP, attack=GainAttack(), budget=0.05, gain=K, certificate="auto", steps=20,
                  objective="max_sigma")  # fmt: skip
    assert d.search["certificate"] == "one_step" and d.episode is None


def test_isospectral_topologies_share_one_episode_search():
    """Mirror images (equal spectra up to rounding) share one search (issue 22); the shared
    certificate is rebuilt on the second topology's own eigenvalues (re-checked there)."""
    from dataclasses import replace
    from types import SimpleNamespace

    import platoon_design.codesign._episode_search as es

    path = Topology.from_edges(3, [(0, 1), (1, 2), (2, 3), (0, 2)])
    mirror = Topology.from_edges(3, [(0, 3), (3, 2), (2, 1), (0, 2)])  # 1 <-> 3
    assert not np.array_equal(path.H, mirror.H)
    setup = SimpleNamespace(model=MODEL, attack=GainAttack(), r_req=None, solver="clarabel",
                            required_decay=0.0, min_sigma=0.0)  # fmt: skip
    klass = {"max_attack": 2, "min_gap": 10}
    searches = []
    real = es.largest_sigma_episode

    def counted(top, *args, **kw):
        searches.append(top)
        return real(top, *args, **kw)

    cache: dict = {}
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(es, "largest_sigma_episode", counted)
        first = es.certify_one(path, K, 0.05, setup, klass, [], cache)
        second = es.certify_one(mirror, K, 0.05, setup, klass, [], cache)
    assert searches == [path]  # the second call hit the cache
    ep1, ep2 = first[1], second[1]
    assert ep2.sigma == ep1.sigma > 0 and second[0].sigma == first[0].sigma
    own = es._distinct(mirror.eigenvalues)  # the mirror's own distinct eigenvalues
    lam_mirror = np.unique(np.round(np.linalg.eigvalsh(np.asarray(mirror.H, float)), 12))
    assert np.allclose(own, lam_mirror, rtol=1e-12)
    assert np.array_equal(ep2.lambdas, own)
    assert np.isclose(ep2.step_factor, ep1.step_factor, rtol=1e-12)
    # a cached certificate of eigenvalues off by rounding is rebuilt on this topology's own
    ((key, [(lam_c, ep_c)]),) = cache.items()
    off = lam_c * (1 + 4e-16)
    assert not np.array_equal(off, lam_c)
    cache[key] = [(off, replace(ep_c, lambdas=off, step_factor=np.nan, period_decay=np.nan))]
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(es, "largest_sigma_episode", counted)
        again = es.certify_one(mirror, K, 0.05, setup, klass, [], cache)
    assert len(searches) == 1 and np.array_equal(again[1].lambdas, own)


def test_solver_faults_are_no_proof_in_the_screened_search(plain_ref):
    """Every Clarabel solve faulting: the screen reads a mode alone as undecided (no bound),
    and the search raises CertificateSearchError, never "no certificate exists"."""
    import platoon_design.codesign._episode as ep_mod
    from platoon_design.errors import SolverError

    solves = []

    def fault(lam, *args):
        solves.append(lam.size)
        raise SolverError("injected")

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(ep_mod, "_solve", fault)
        with pytest.raises(CertificateSearchError, match="solver faults"):
            largest_sigma_episode(TOP, K, KG, max_attack=2, min_gap=10, model=MODEL,
                                  sigma_max=0.05)  # fmt: skip
    assert 1 in solves and 3 in solves  # modes alone and the joint problem were tried
    # only the single-mode solves fault: no bound from them, the joint search still finds
    # the plain bisection's σ (not the σ = 0 a fault read as "infeasible" would give)
    real = ep_mod._solve

    def fault_alone(lam, *args):
        if lam.size == 1:
            raise SolverError("injected")
        return real(lam, *args)

    ref = plain_ref
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(ep_mod, "_solve", fault_alone)
        got = largest_sigma_episode(TOP, K, KG, max_attack=2, min_gap=10, model=MODEL,
                                    sigma_max=0.05)  # fmt: skip
    assert got.sigma == ref.sigma > 0
