"""String-stable synthesis: certificates against independent references (closed-form link of the
lag model, per-vehicle eigenvalues, brute-force impulse sums and simulations), the PLF
obstruction, the headway search, and Ploeg's CACC against its continuous-time closed form."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import signal

from platoon_design import PlatoonModel, Topology
from platoon_design.errors import CertificateSearchError, InfeasibleDesignError
from platoon_design.safety import error_system
from platoon_design.safety._bounds import input_bound
from platoon_design.safety.headway import ploeg_minimum_headway, smallest_string_stable_headway
from platoon_design.safety.synthesis import StringStableDesign, design_string_stable

from ._brute import simulate_absolute

T = 0.1
LAG = PlatoonModel.actuator_lag(T, tau=0.5)
DELAY = round(0.1 / T)


def lag_link(model, K, h, d, theta):
    """Closed form of the homogeneous PF link with predecessor feed-forward delayed ``d`` steps:
    ``Γ = (K G + z^{−d}) / (1 + K (I + hJ) G)``, ``G = (zI − A)⁻¹B`` (one vehicle, no string)."""
    A = np.asarray(model.A)
    B = np.asarray(model.B)
    n = A.shape[0]
    z = np.exp(1j * np.asarray(theta))
    G = np.linalg.solve(z[:, None, None] * np.eye(n) - A, np.broadcast_to(B, (z.size, n, 1)))
    G = G[..., 0]
    K = np.ravel(K)
    Kh = K @ (np.eye(n) + h * np.eye(n, k=1))
    return (G @ K + z ** (-d)) / (1 + G @ Kh)


@pytest.fixture(scope="module")
def pf():
    return design_string_stable(
        Topology.predecessor_following(5), LAG, headway=0.6, delay_steps=DELAY
    )


def test_pf_lag_delay_design_is_certified_and_confirmed_by_closed_form(pf):
    assert pf.headway <= 0.6 and pf.delay_steps == 1
    theta = np.linspace(1e-6, np.pi, 200_001)
    peak = float(np.abs(lag_link(LAG, pf.K, pf.headway, pf.delay_steps, theta)).max())
    # string stable by the independent sweep, and the design's figures agree with it to 1 %
    assert peak <= 1.0 + 1e-3
    np.testing.assert_allclose(pf.link_peak, peak, rtol=1e-2)
    np.testing.assert_allclose(pf.spacing_link_peak, peak, rtol=1e-2)
    cert = pf.link_certificate
    assert cert.max_eig <= 0.0
    assert peak * (1 - 1e-6) <= cert.gamma <= 1.0 + pf.tolerance


def test_decay_certificate_against_per_vehicle_eigenvalues(pf):
    # PF is block triangular: the string's modes are each vehicle's closed loop
    # A − B K (I + hJ), the delay line (0) and the leader's lag exp(−T/τ)
    A, B = np.asarray(LAG.A), np.asarray(LAG.B)
    Kh = pf.K @ (np.eye(3) + pf.headway * np.eye(3, k=1))
    rho = max(np.abs(np.linalg.eigvals(A - B @ Kh)).max(), np.exp(-T / 0.5))
    assert rho < pf.decay < 1.0
    s = error_system(
        pf.topology, LAG, pf.K, headway=pf.headway, feedforward="predecessor", delay_steps=1
    )
    P = pf.lyapunov
    assert np.linalg.eigvalsh(P).min() > 0
    assert np.linalg.eigvalsh(s.A.T @ P @ s.A - pf.decay**2 * P).max() < 0


def pf_inputs_absolute(model, K, w, *, h, d, r=5.0, v0=20.0):
    """Inputs ``u_i(t)`` of a PF string with predecessor feed-forward delayed ``d`` steps,
    simulated in absolute coordinates, vehicle by vehicle (no error coordinates)."""
    A = np.asarray(model.A)
    B = np.asarray(model.B)[:, 0]
    K = np.ravel(K)
    N = 3
    x = np.zeros((N + 1, 3))
    x[:, 1] = v0
    x[:, 0] = -np.arange(N + 1) * (r + h * v0)
    hist, out = [], []
    for t, wt in enumerate(w):
        u = np.zeros(N + 1)
        u[0] = wt
        for i in range(1, N + 1):
            q = x[i - 1] - x[i]
            q[0] -= r + h * x[i, 1]
            q[1] -= h * x[i, 2]
            ff = hist[t - d][i - 1] if t >= d else 0.0
            u[i] = K @ q + ff
        hist.append(u)
        out.append(u[1:].copy())
        x = x @ A.T + np.outer(u, B)
    return np.array(out)


def test_inputs_of_the_error_system_match_an_absolute_simulation():
    top = Topology.predecessor_following(3)
    K = [0.5, 1.0, -0.3]
    w = np.random.default_rng(5).normal(size=60)
    s = error_system(top, LAG, K, headway=0.6, feedforward="predecessor", delay_steps=1)
    X = np.zeros(s.n_states)
    U = []
    for wt in w:
        U.append(s.Cu @ X + s.Du * wt)
        X = s.A @ X + s.B[:, 0] * wt
    np.testing.assert_allclose(U, pf_inputs_absolute(LAG, K, w, h=0.6, d=1), atol=1e-9)


def test_input_bound_holds_on_worst_cases_and_l1_matches_impulse_sum(pf):
    s = error_system(
        pf.topology, LAG, pf.K, headway=pf.headway, feedforward="predecessor", delay_steps=1
    )
    _, (h,) = signal.dimpulse((s.A, s.B, s.Cu, s.Du[:, None], T), n=4000)
    l1 = np.abs(h).sum(axis=0)  # h[0] = Du, h[k] = Cu A^(k-1) B
    certified_l1 = input_bound(s, pf.lyapunov, pf.decay, initial_radius=0.0, leader_accel=1.0)[2]
    assert np.all(certified_l1 >= l1 * (1 - 1e-12))
    np.testing.assert_allclose(certified_l1, l1, rtol=1e-6)
    # the worst leader input for u_i is w = sign of its impulse response, reversed in time
    steps = 600
    assert np.all(pf.input_bounds >= l1 * pf.leader_accel * (1 - 1e-9))
    rng = np.random.default_rng(0)
    for i in range(pf.topology.n):
        hi = h[:steps, i]
        w = np.sign(hi[::-1]) * pf.leader_accel
        X = np.zeros(s.n_states)
        for wt in w[:-1]:
            X = s.A @ X + s.B[:, 0] * wt
        u_last = s.Cu[i] @ X + s.Du[i] * w[-1]
        assert abs(u_last) <= pf.input_bounds[i]
        np.testing.assert_allclose(abs(u_last), np.abs(hi).sum(), rtol=1e-9)
    # free responses from random initial errors on the sphere ||X(0)|| = r0
    X = rng.normal(size=(s.n_states, 200))
    X *= pf.initial_radius / np.linalg.norm(X, axis=0)
    peak = np.zeros(pf.topology.n)
    for _ in range(400):
        peak = np.maximum(peak, np.abs(s.Cu @ X).max(axis=1))
        X = s.A @ X
    assert np.all(peak <= pf.input_bounds)


def test_json_round_trip_rechecks_and_refuses_forgeries(pf):
    data = json.loads(json.dumps(pf.to_dict()))
    back = StringStableDesign.from_dict(data)
    assert repr(back) == repr(pf)
    np.testing.assert_array_equal(back.K, pf.K)
    for key, value in (
        ("input_bounds", (np.asarray(pf.input_bounds) * 0.5).tolist()),
        ("decay", pf.decay * 0.5),
        ("K", (np.asarray(pf.K) * 1.3).tolist()),
        ("headway", 0.05),
        ("tolerance", 0.5),
    ):
        with pytest.raises((InfeasibleDesignError, ValueError)):
            StringStableDesign.from_dict({**data, key: value})


def test_plf_spacing_policies_at_dc_and_the_search_outcome():
    # independent steady state of the absolute simulation under a constant leader acceleration
    # (predecessor feed-forward): under the policy (i − j)(r + h v_i) e_1 -> 0 while
    # e_2 -> −h² w / 2, so |T_2/T_1| is unbounded near DC; under the cumulative policy (with
    # a one-step delay, the leader predicted with its held input) every e_i -> 0
    top = Topology.predecessor_leader_following(3)
    h, w = 0.6, 0.5
    K = [1.0, 1.5, -0.3]
    E = simulate_absolute(top, LAG, K, np.full(4000, w), h=h, ff="predecessor", spacing="own")
    np.testing.assert_allclose(E[-1, 0], 0.0, atol=1e-6)
    np.testing.assert_allclose(E[-1, 1], -(h**2) * w / 2, rtol=1e-6)
    kw = dict(h=h, ff="predecessor", d=DELAY, spacing="cumulative")
    E = simulate_absolute(top, LAG, K, np.full(4000, w), **kw)
    np.testing.assert_allclose(E[-1], 0.0, atol=1e-6)
    # the DC obstruction is gone, yet the gain search finds no string-stable PLF or BD gain
    # at h = 0.6 s (a search outcome, not a proof: the message says so)
    for t in (top, Topology.bidirectional(3)):
        with pytest.raises(CertificateSearchError, match="not a proof"):
            design_string_stable(t, LAG, headway=h, delay_steps=DELAY, maxfev=30)


def test_smallest_headway_is_certified_and_the_probe_below_failed(pf):
    d = design_string_stable(
        Topology.predecessor_following(3),
        LAG,
        delay_steps=DELAY,
        K0=pf.K,
        max_headway=0.6,
        headway_resolution=0.15,
        maxfev=60,
    )
    assert d.headway <= 0.6
    assert d.link_certificate.gamma <= 1.0 + d.tolerance
    tried = dict(d.headway_probes)
    assert tried[d.headway] is True
    below = [h for h, ok in d.headway_probes if h < d.headway]
    assert below and not any(tried[h] for h in below)
    theta = np.linspace(1e-6, np.pi, 100_001)
    peak = np.abs(lag_link(LAG, d.K, d.headway, 1, theta)).max()
    assert peak <= 1.0 + 1e-3


def ploeg_ct_minimum_headway(theta, tau=0.1, kp=0.2, kd=0.7):
    """Continuous-time closed form of Ploeg et al.'s CACC link,
    ``Γ(s) = (K G + e^{−θs}) / ((1 + hs)(1 + K G))``, ``G = 1/(s²(τs + 1))``, ``K = kp + kd s``;
    the smallest ``h`` with ``sup_ω |Γ(jω)| ≤ 1 + 1e−3`` by bisection."""
    omega = np.logspace(-3, 2.5, 40_000)
    s = 1j * omega
    G = 1 / (s**2 * (tau * s + 1))
    C = kp + kd * s

    def ok(h):
        return np.abs((C * G + np.exp(-theta * s)) / ((1 + h * s) * (1 + C * G))).max() <= 1.001

    lo, hi = 0.0, 5.0
    while hi - lo > 1e-5:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return hi


@pytest.mark.parametrize("T,d", [(0.01, 2), (0.002, 10)])
def test_ploeg_cacc_minimum_headway_against_continuous_closed_form(T, d):
    model = PlatoonModel.actuator_lag(T, tau=0.1)
    lo, hi = smallest_string_stable_headway(
        Topology.predecessor_following(2),
        model,
        [0.2, 0.7, 0.0],
        delay_steps=d,
        filtered=True,
        resolution=1e-3,
    )
    ref = ploeg_ct_minimum_headway(d * T)  # 0.2248 s for θ = 0.02 s
    # the sampled loop needs a little more headway (zero-order hold, one-step feed-forward):
    # the gap shrinks like O(T)
    assert ref <= hi <= ref + 4 * T
    assert hi - lo <= 1e-3
    if T == 0.002:
        assert ploeg_minimum_headway(d * T, sampling_time=T) == (lo, hi)


def test_bad_inputs_are_typed():
    top = Topology.predecessor_following(2)
    with pytest.raises(ValueError, match="headway"):
        design_string_stable(top, LAG, headway=-1.0)
    with pytest.raises(ValueError, match="feedforward"):
        design_string_stable(top, LAG, feedforward="both")
    with pytest.raises(TypeError, match="delay_steps"):
        design_string_stable(top, LAG, delay_steps=0.5)
    with pytest.raises(ValueError, match="decay"):
        design_string_stable(top, LAG, decay=1.5)
    with pytest.raises(ValueError, match="K0"):
        design_string_stable(top, LAG, K0=[1.0, 2.0])
    with pytest.raises(TypeError, match="topology"):
        design_string_stable("PF", LAG)
    with pytest.raises(InfeasibleDesignError, match="max_input"):
        design_string_stable(
            top, LAG, headway=0.6, delay_steps=1, max_input=1e-3, K0=[5.6, 3.0, -0.9], maxfev=40
        )


def test_max_input_shapes_the_search_and_is_certified(pf):
    # the unconstrained h = 0.6 s design needs a larger bound than 12 m/s^2 (r0 = 1, w = 1)
    assert pf.max_input > 12.0
    d = design_string_stable(
        Topology.predecessor_following(3),
        LAG,
        headway=0.6,
        delay_steps=DELAY,
        max_input=12.0,
        K0=pf.K,
        maxfev=80,
    )
    assert d.max_input <= 12.0
    theta = np.linspace(1e-6, np.pi, 100_001)
    assert np.abs(lag_link(LAG, d.K, 0.6, 1, theta)).max() <= 1.0 + 1e-3


def _dense_link_peak(s, link, theta):
    """``sup_θ |T_link / T_{link−1}|`` by one dense solve per frequency (no structure used)."""
    nx = s.A.shape[0]
    M = np.exp(1j * theta)[:, None, None] * np.eye(nx)[None] - s.A[None]
    X = np.linalg.solve(M, np.broadcast_to(s.B.astype(complex), (theta.size, nx, 1)))[..., 0]
    T = X @ s.C.T
    return float(np.abs(T[:, link - 1] / T[:, link - 2]).max())


def test_default_worst_link_certificate_on_feedforward_designs(pf):
    """``certify="worst_link"`` (the default) on CACC designs: the designed PF controller and
    Ploeg's filtered CACC; the KYP γ equals an independent dense sweep to 1 %."""
    from platoon_design.safety import string_stability

    theta = np.linspace(1e-5, np.pi, 20_001)
    r = string_stability(pf)
    s = error_system(
        pf.topology, LAG, pf.K, headway=pf.headway, feedforward="predecessor", delay_steps=1
    )
    ref = _dense_link_peak(s, r.worst_link, theta)
    assert r.string_stable and r.certificate.max_eig <= 0.0
    assert ref * (1 - 1e-6) <= r.certificate.gamma <= ref * 1.01

    class Ploeg:  # Ploeg's CACC, T = 0.01 s, θ = 0.02 s, h = 0.5 s (above its h_min)
        topology = Topology.predecessor_following(4)
        model = PlatoonModel.actuator_lag(0.01, tau=0.1)
        K = np.array([[0.2, 0.7, 0.0]])
        headway, feedforward, delay_steps, filtered = 0.5, "predecessor", 2, True

    r = string_stability(Ploeg())
    s = error_system(
        Ploeg.topology, Ploeg.model, Ploeg.K, headway=0.5, feedforward="predecessor",
        delay_steps=2, filtered=True,
    )  # fmt: skip
    ref = _dense_link_peak(s, r.worst_link, np.geomspace(1e-5, np.pi, 20_001))
    assert r.string_stable and ref <= 1.0 + 1e-3
    assert ref * (1 - 1e-6) <= r.certificate.gamma <= ref * 1.01


def test_input_bound_of_a_long_string_matches_the_impulse_sum_and_free_peak(pf):
    """N = 25 (101 states: the sparse branch of the input bound) against dense references: the
    ℓ1 norms of the impulse responses w → u_i and the free-response peak ‖c_i A^t‖₂ summed
    and maximised with dense numpy, written here."""
    from platoon_design.safety._bounds import lyapunov_decay

    s = error_system(
        Topology.predecessor_following(25), LAG, pf.K, headway=pf.headway,
        feedforward="predecessor", delay_steps=1,
    )  # fmt: skip
    assert s.n_states > 64 and np.count_nonzero(s.A) < 0.1 * s.A.size
    rate, P = lyapunov_decay(s.A)
    _, beta, l1 = input_bound(s, P, rate, initial_radius=1.0, leader_accel=1.0)
    R, ref_l1, ref_free = s.Cu.copy(), np.abs(s.Du).astype(float), np.zeros(s.n)
    for _ in range(3000):
        ref_free = np.maximum(ref_free, np.linalg.norm(R, axis=1))
        ref_l1 += np.abs(R @ s.B[:, 0])
        R = R @ s.A
    assert np.all(l1 >= ref_l1 * (1 - 1e-12)) and np.all(beta >= ref_free * (1 - 1e-12))
    np.testing.assert_allclose(l1, ref_l1, rtol=1e-6)


def test_idealised_plf_has_the_closed_form_dc_link_gains():
    # synthesis' docstring: continuous time, exact leader, ideal derivative C(s) on the
    # spacing error; |T_i/T_{i-1}| -> (2^{i-1} - 1)/(2^{i-1} - 2) at ω -> 0 for every k_p != 0,
    # h != θ. Checked by solving the string's Laplace-domain equations as one linear system
    # (independent of the docstring's recursion), in V = E/G (e_i = G V_i) to keep the
    # digits: U_i = (U_{i-1} - V_i)/H gives U = h0 - Lh V (h0_i = H^-i, Lh_ik = H^-(i-k+1)),
    # and u = C G W V + D (S u + e_1) (U_0 = 1; W: the predecessor and the cumulative leader
    # term, follower 1 the leader once) gives [C G W + (I - D S) Lh] V = (I - D S) h0 - D e_1
    rng = np.random.default_rng(7)
    n = 5
    S = np.eye(n, k=-1)
    W = np.eye(n) + np.tril(np.ones((n, n)))
    W[0] = np.eye(n)[0]
    e1 = np.eye(n)[0]
    lag = np.subtract.outer(np.arange(n), np.arange(n))
    expected = np.array([(2.0 ** (i - 1) - 1) / (2.0 ** (i - 1) - 2) for i in range(3, n + 1)])
    for _ in range(4):
        kp, kv, ka = rng.uniform([0.1, 0.2, -0.3], [3.0, 3.0, 0.3])
        tau, theta, h = rng.uniform([0.05, 0.0, 0.2], [0.6, 0.15, 1.2])
        s = 1j * 1e-4
        G = 1 / (s**2 * (tau * s + 1))
        C = kp + kv * s + ka * s**2
        H = 1 + h * s
        D = np.exp(-theta * s)
        h0 = H ** -np.arange(1.0, n + 1)
        Lh = np.where(lag >= 0, H ** (-(lag + 1.0)), 0.0)
        ID = np.eye(n) - D * S
        V = np.linalg.solve(C * G * W + ID @ Lh, ID @ h0 - D * e1)
        ratio = np.abs(V[2:] / V[1:-1])
        np.testing.assert_allclose(ratio, expected, rtol=1e-2)
        assert np.all(ratio > 1.0)


def test_plf_links_grow_down_the_string_past_the_search_string():
    # a soft PLF gain (found by a global search on 4 followers, h = 0.6 s, lag 0.5 s, one-step
    # delay): every link of the 4-follower string is within 1 + 1e-4, yet from link 5 on the
    # links exceed 1 — the PLF links are not one transfer, so the short search string of
    # design_string_stable certifies nothing (the certificates are taken on the topology)
    K = [0.013189526965380179, 0.1496291355651299, -0.04985409915874963]
    kw = dict(headway=0.6, feedforward="predecessor", delay_steps=DELAY)
    short = error_system(Topology.predecessor_leader_following(4), LAG, K, **kw)
    long = error_system(Topology.predecessor_leader_following(8), LAG, K, **kw)
    assert short.spectral_radius() < 1 and long.spectral_radius() < 1
    theta = np.linspace(1e-3, np.pi, 4001)
    z = np.exp(1j * theta)

    def links(s):  # dense numpy, written here
        I = np.eye(s.n_states)
        T = np.array([s.C @ np.linalg.solve(zz * I - s.A, s.B[:, 0]) for zz in z])
        return np.abs(T[:, 1:] / T[:, :-1]).max(axis=0)

    assert links(short).max() <= 1 + 1e-4  # string stable within the default tolerance 1e-3
    peaks = links(long)
    np.testing.assert_allclose(peaks[:3], links(short), rtol=1e-9)  # the head is the same
    assert peaks[3:].max() > 1.05
