"""Weighted predecessor–leader following (issue 21): a certified string-stable PLF design.

Independent references written here: a dense frequency sweep ``C (zI − A)⁻¹ B`` on a grid down
to θ = 1e−9, the DC limit from the ``(I − A)⁻¹`` moments, the low-frequency recursion of
``safety/synthesis.py``'s docstring and the continuous-time string solved as one linear
system (ideal and toolbox controller), a synthetic weight search, forged files, and the
braking test simulated vehicle by vehicle in absolute coordinates (cumulative policy).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from platoon_design import PlatoonModel, Topology
from platoon_design.errors import InfeasibleDesignError
from platoon_design.safety import braking_test, error_system, string_stability
from platoon_design.safety.analysis import _resize, plf_family
from platoon_design.safety.synthesis import (
    StringStableDesign,
    design_string_stable,
    largest_certified_weight,
)

from ._brute import simulate_absolute

T = 0.1
LAG = PlatoonModel.actuator_lag(T, tau=0.5)
DELAY = round(0.1 / T)
H = 0.6
EPS = 0.01
#: A starting point of the gain search (near where issue 21's search on N = 10 ended); the
#: design's figures below are computed from what the search returns, not from this seed.
SEED = [0.07, 0.41, -0.31]


@pytest.fixture(scope="module")
def plf10():
    return design_string_stable(
        Topology.predecessor_leader_following(10),
        LAG,
        headway=H,
        delay_steps=DELAY,
        search_n=10,
        leader_weight=EPS,
        K0=SEED,
        maxfev=40,
    )


def _system(design, n=None, weight=None):
    top = design.topology
    if n is not None or weight is not None:
        r, w = plf_family(top)
        top = Topology.predecessor_leader_following(
            n or top.n, r=r, leader_weight=w if weight is None else weight
        )
    return error_system(
        top,
        design.model,
        design.K,
        headway=design.headway,
        feedforward=design.feedforward,
        delay_steps=design.delay_steps,
    )


def dense_response(A, B, rows, theta, chunk=128):
    """``rows (zI − A)⁻¹ B`` at ``z = e^{jθ}``: dense batched solves, written here."""
    n = A.shape[0]
    out = []
    for k in range(0, theta.size, chunk):
        z = np.exp(1j * theta[k : k + chunk])
        M = z[:, None, None] * np.eye(n)[None] - A[None]
        X = np.linalg.solve(M, np.broadcast_to(B.astype(complex), (z.size, n, 1)))[..., 0]
        out.append(X @ rows.T)
    return np.concatenate(out)


GRID = np.unique(
    np.r_[np.logspace(-9, math.log10(math.pi), 3000), np.linspace(0, math.pi, 801)[1:]]
)


def dense_links(s, theta=GRID):
    """Swept spacing links ``max_θ |T_i/T_{i−1}|`` (i ≥ 2) and input links ``|U_j/U_{j−1}|``."""
    Tz = dense_response(s.A, s.B, s.C, theta)
    U = dense_response(s.A, s.B, s.Cu, theta) + s.Du[None, :]
    U = np.c_[np.ones(theta.size), U]
    return np.abs(Tz[:, 1:] / Tz[:, :-1]).max(axis=0), np.abs(U[:, 1:] / U[:, :-1]).max(axis=0)


def test_weighted_plf_is_certified_and_the_dense_sweep_agrees(plf10):
    assert plf10.leader_weight == EPS and plf10.headway == H and plf10.delay_steps == 1
    assert plf10.topology == Topology.predecessor_leader_following(10, leader_weight=EPS)
    s = _system(plf10)
    spacing, inputs = dense_links(s)
    # string stable by the independent sweep; the design's figures agree with it to 1 %
    assert spacing.max() <= 1 + plf10.tolerance and inputs.max() <= 1 + plf10.tolerance
    np.testing.assert_allclose(plf10.spacing_link_peak, spacing.max(), rtol=1e-2)
    np.testing.assert_allclose(plf10.link_peak, inputs.max(), rtol=1e-2)
    # ... and neither misses the low-frequency end, where both peaks are
    assert plf10.spacing_link_peak >= spacing.max() * (1 - 1e-5)
    assert plf10.link_peak >= inputs.max() * (1 - 1e-6)
    cert = plf10.link_certificate
    assert cert.max_eig <= 0.0 and inputs.max() * (1 - 1e-6) <= cert.gamma <= 1 + plf10.tolerance
    # the certified decay is the spectral radius' (numpy eigenvalues) or above it
    assert plf10.decay < 1 and plf10.decay >= np.abs(np.linalg.eigvals(s.A)).max()


def _moments(s):
    M = np.linalg.inv(np.eye(s.n_states) - s.A)
    v = M @ s.B[:, 0]
    return s.C @ v, s.C @ (M @ v)  # T(z) = m0 − (z − 1) m1 + O((z − 1)²)


def _recursion(eps, n, ka, h, theta, toolbox=True):
    """The docstring's low-frequency recursion: X_1 = b_1, (1 + ε) S_i = S_{i−1} + b_i."""
    g = 1.0 + eps * np.arange(1, n + 1)
    g[0] = 1.0
    b = -((h - theta) + (ka * h * g if toolbox else 0.0 * g))
    S = [b[0]]
    for i in range(1, n):
        S.append((S[-1] + b[i]) / (1 + eps))
    X = np.diff(np.r_[0.0, S])
    return X[1:] / X[:-1]


def test_dc_link_limits_are_below_one_and_match_the_recursion(plf10):
    s = _system(plf10)
    m0, m1 = _moments(s)
    assert np.abs(m0).max() <= 1e-10 * np.abs(m1).max()  # every T_i vanishes at z = 1
    dc = m1[1:] / m1[:-1]
    # the same limit read off a frequency response at θ = 1e−9 (dense solve)
    Tz = dense_response(s.A, s.B, s.C, np.array([1e-9]))[0]
    np.testing.assert_allclose(np.abs(Tz[1:] / Tz[:-1]), np.abs(dc), rtol=1e-6)
    assert np.all(dc > 0) and np.all(dc <= 1.0)
    ka = float(np.ravel(plf10.K)[2])
    rec = _recursion(EPS, 10, ka, H, DELAY * T)
    np.testing.assert_allclose(dc, rec, atol=3e-4)
    # the figures in synthesis.py's docstring, to their digits
    assert round(float(dc[0]), 4) == 0.9482 and round(float(dc[1]), 4) == 0.9732
    assert round(float(dc[-1]), 4) == 0.9695
    ideal = _recursion(EPS, 10, ka, H, DELAY * T, toolbox=False)
    np.testing.assert_allclose(ideal, [(1 - EPS) / (1 + EPS)] + [1 / (1 + EPS)] * 8, rtol=1e-12)
    assert np.all(dc < ideal)
    # equal weights: the toolbox's links i >= 3 tend to exactly 1 (not the idealised 3/2)
    m0, m1 = _moments(_system(plf10, weight=1.0))
    np.testing.assert_allclose(m1[2:] / m1[1:-1], 1.0, atol=1e-9)
    # X_2/X_1 = k_a h / ((h − θ) + k_a h), a continuous-time limit: O(T) from the sampled one
    np.testing.assert_allclose(m1[1] / m1[0], ka * H / ((H - DELAY * T) + ka * H), rtol=5e-3)


def continuous_string(eps, kp, kv, ka, tau, theta, h, s, n=6, toolbox=False):
    """``V = E/G`` of the continuous-time weighted PLF (test_synthesis.py's linear system with
    the pin weight ε; ``toolbox``: the acceleration channel without ``h`` times the jerk, the
    term ``k_a h s a_k`` of every cumulative error, ``a_k = U_k/(τs + 1)``)."""
    S = np.eye(n, k=-1)
    W = np.eye(n) + eps * np.tril(np.ones((n, n)))
    W[0] = np.eye(n)[0]
    e1 = np.eye(n)[0]
    lag = np.subtract.outer(np.arange(n), np.arange(n))
    G = 1 / (s**2 * (tau * s + 1))
    C = kp + kv * s + ka * s**2
    Hs = 1 + h * s
    D = np.exp(-theta * s)
    h0 = Hs ** -np.arange(1.0, n + 1)
    Lh = np.where(lag >= 0, Hs ** (-(lag + 1.0)), 0.0)
    kappa = ka * h * s / (tau * s + 1) if toolbox else 0.0
    ID = np.eye(n) - kappa * W - D * S
    return np.linalg.solve(C * G * W + ID @ Lh, ID @ h0 - D * e1)


def test_continuous_time_limits_of_both_controllers():
    rng = np.random.default_rng(21)
    for eps in (0.01, 0.1, 0.5):
        for _ in range(3):
            kp, kv, ka = rng.uniform([0.1, 0.3, -0.4], [2.0, 2.0, 0.3])
            tau, theta, h = rng.uniform([0.1, 0.0, 0.3], [0.6, 0.15, 1.2])
            V = continuous_string(eps, kp, kv, ka, tau, theta, h, 1j * 1e-5)
            expected = [(1 - eps) / (1 + eps)] + [1 / (1 + eps)] * 4
            np.testing.assert_allclose(np.abs(V[1:] / V[:-1]), expected, rtol=1e-3)
            Vt = continuous_string(eps, kp, kv, ka, tau, theta, h, 1j * 1e-5, toolbox=True)
            rec = _recursion(eps, 6, ka, h, theta)
            np.testing.assert_allclose(np.real(Vt[1:] / Vt[:-1]), rec, rtol=1e-3, atol=1e-3)


def test_a_long_string_needs_a_smaller_weight(plf10):
    # the N = 10 design resized: the weight 0.01 is not string stable on 12 followers (a link
    # of 5.6 at link 11, synthesis.py's docstring), the dense sweep agreeing with
    # string_stability(n=12)
    r = string_stability(plf10, n=12, certify="none")
    # a coarse grid over (0, π] and a fine one around the reported peak's frequency
    at = r.link_frequencies[r.worst_link - 1] * T
    grid = np.unique(
        np.r_[np.logspace(-9, math.log10(math.pi), 600), np.linspace(0.8, 1.2, 400) * at]
    )
    spacing, _ = dense_links(_system(plf10, n=12), grid)
    assert round(float(spacing.max()), 1) == 5.6 and int(spacing.argmax()) + 2 == 11
    assert not r.string_stable and r.worst_link == 11
    np.testing.assert_allclose(r.max_link_peak, spacing.max(), rtol=1e-2)
    assert _resize(plf10.topology, 20) == Topology.predecessor_leader_following(
        20, leader_weight=EPS
    )


def test_forged_designs_are_refused(plf10):
    data = plf10.to_dict()
    back = StringStableDesign.from_dict(data)
    assert back.leader_weight == EPS and back.topology == plf10.topology
    np.testing.assert_array_equal(back.K, plf10.K)

    def with_weight(w):
        top = Topology.predecessor_leader_following(10, leader_weight=w).to_dict()
        return {**data, "topology": top}

    forged = (
        {**data, "K": (np.asarray(plf10.K) * 1.02).tolist()},  # the KYP certificate's A differs
        {**data, "leader_weight": 0.02},  # not the topology's weight
        with_weight(0.02),  # not the design's leader_weight
        {**with_weight(0.3), "leader_weight": 0.3},  # consistent, but links of 28: re-swept
        {**data, "spacing_link_peak": 0.5},  # below the re-swept peak
        {**data, "weight_probes": [[1.0, False], [0.02, True], [0.01, True]]},  # 0.02 larger
    )
    for bad in forged:
        with pytest.raises(InfeasibleDesignError):
            StringStableDesign.from_dict(bad)


@pytest.mark.parametrize("thr", [2.0, 0.3, 0.0123, 3.1e-5, 1e-7])
def test_weight_search_returns_the_largest_certified_weight(thr):
    seen = []

    def probe(w):
        seen.append(w)
        return ("design", w) if w <= thr else None

    w, d, probes = largest_certified_weight(probe, low=1e-6, factor=1.25)
    assert [p for p, _ in probes] == seen and probes[0] == (1.0, thr >= 1.0)
    assert all(ok == (p <= thr) for p, ok in probes)
    if thr < 1e-6:
        assert w is None and d is None and len(probes) == 2
        return
    assert d == ("design", w) and w <= thr
    assert w == max(p for p, ok in probes if ok)
    if thr < 1.0:  # the bracket [w, the smallest failed probe] is within the factor
        assert min(p for p, ok in probes if not ok) / w <= 1.25


def test_weight_search_on_a_non_monotone_outcome_keeps_the_best_certified():
    # certified only in a window: the answer is a certified weight, the largest certified probe
    ok_at = lambda w: 1e-3 <= w <= 0.05 or w <= 1e-5  # noqa: E731
    w, d, probes = largest_certified_weight(lambda w: w if ok_at(w) else None, low=1e-6)
    assert ok_at(w) and d == w and w == max(p for p, ok in probes if ok)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        (dict(leader_weight=0.1, topology=Topology.predecessor_following(4)), "leader_weight"),
        (dict(leader_weight="largest"), "leader_weight"),
        (dict(leader_weight=-0.1), "leader_weight"),
        (dict(leader_weight="search", min_leader_weight=0.0), "min_leader_weight"),
        (dict(leader_weight="search", weight_factor=1.0), "weight_factor"),
    ],
)
def test_bad_weight_arguments_name_the_argument(kwargs, name):
    kw = dict(topology=Topology.predecessor_leader_following(4))
    kw.update(kwargs)
    with pytest.raises(ValueError, match=name):
        design_string_stable(kw.pop("topology"), LAG, headway=H, **kw)
    with pytest.raises(ValueError, match="leader_weight"):
        Topology.predecessor_leader_following(4, leader_weight=0.0)


def test_braking_at_n40_compresses_no_gap_by_more_than_2m(plf10):
    # leader brakes 1 m/s² for 2 s (from t = 1 s), the N = 10 design on 40 followers (its
    # family resized, weight kept). (a) simulate, whose spacing policy is "own" (the same
    # controller otherwise); (b) the certified loop (cumulative policy, held prediction): the
    # error system X⁺ = AX + Bw, checked against the vehicle-by-vehicle absolute simulation
    # written in tests/safety/_brute.py over the first 8 s
    r = braking_test(plf10, n=40, horizon=60.0)
    assert r.n == 40 and r.max_compression <= 2.0
    s = _system(plf10, n=40)
    steps = 600
    w = np.zeros(steps)
    w[10:30] = -1.0
    X = np.zeros(s.n_states)
    E, dv = [], []
    for t in range(steps):
        E.append(s.C @ X)
        dv.append(X[1 : 40 * s.n_vehicle : s.n_vehicle])  # δ_{i,v} = v_i − v_0
        X = s.A @ X + s.B[:, 0] * w[t]
    E, dv = np.array(E), np.array(dv)
    top = _resize(plf10.topology, 40)
    ref = simulate_absolute(
        top, LAG, plf10.K, w[:80], h=H, ff="predecessor", d=DELAY, spacing="cumulative"
    )
    np.testing.assert_allclose(E[:80], ref, atol=1e-9)
    # gap g_i = e_i + r + h v_i: compression g_i(0) − g_i(t) = −e_i(t) − h (v_i(t) − v_i(0))
    x0 = np.zeros(3)  # the leader's change of state (lag model)
    v_lead = []
    for t in range(steps):
        v_lead.append(x0[1])
        x0 = np.asarray(LAG.A) @ x0 + np.asarray(LAG.B)[:, 0] * w[t]
    v_i = np.array(v_lead)[:, None] + dv
    compression = (-E - H * v_i).max(axis=0)
    assert compression.max() <= 2.0


def test_smallest_plf_headway_is_certified_and_the_probe_below_failed(plf10):
    """``headway=None`` on the weighted PLF: the returned headway is certified (the dense
    sweep of this file confirms it on every link) and every probe below it failed."""
    d = design_string_stable(
        Topology.predecessor_leader_following(10, leader_weight=EPS),
        LAG,
        delay_steps=DELAY,
        search_n=10,
        leader_weight=EPS,
        K0=plf10.K,
        max_headway=H,
        headway_resolution=0.15,
        maxfev=30,
    )
    assert d.headway <= H
    tried = dict(d.headway_probes)
    assert tried[d.headway] is True
    below = [h for h, ok in d.headway_probes if h < d.headway]
    assert below and not any(tried[h] for h in below)
    spacing, inputs = dense_links(_system(d))
    assert spacing.max() <= 1.0 + d.tolerance and inputs.max() <= 1.0 + d.tolerance
