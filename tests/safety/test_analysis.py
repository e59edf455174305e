"""String-stability analysis: the error system against an absolute simulation, the issue's
predecessor-following figures against closed forms, certificates and typed errors."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest
from scipy import signal

from platoon_design import PlatoonModel, Topology, design_gains
from platoon_design.errors import InfeasibleDesignError, NotSupportedError, SerializationError
from platoon_design.safety import (
    StringStability,
    error_system,
    link_gains,
    plot_link_gains,
    string_growth,
    string_stability,
)
from platoon_design.safety._kyp import KYPCertificate

from ._brute import pf_euler_link, simulate_absolute

CASES = [
    (0.0, "none", 0, False),
    (0.0, "none", 2, False),
    (0.5, "none", 0, False),
    (0.5, "predecessor", 0, False),
    (0.5, "predecessor", 2, False),
    (0.5, "leader", 1, False),
    (0.3, "none", 1, True),
    (0.5, "predecessor", 0, True),
    (0.5, "predecessor", 1, True),
    (0.4, "leader", 2, True),
]


@pytest.mark.parametrize(
    "top",
    [
        Topology.predecessor_following(3),
        Topology.predecessor_leader_following(3),
        Topology.bidirectional_leader(3),
    ],
    ids=["PF", "PLF", "BDL"],
)
@pytest.mark.parametrize(
    "model,K",
    [
        (PlatoonModel(0.2), [1.0, 2.0]),
        (PlatoonModel.zoh_double_integrator(0.2), [0.8, 1.5]),
        (PlatoonModel.actuator_lag(0.1, tau=0.5), [0.5, 1.0, 0.2]),
    ],
    ids=["euler", "zoh", "lag"],
)
def test_error_system_matches_absolute_simulation(top, model, K):
    w = np.random.default_rng(3).normal(size=40)
    for (h, ff, d, filt), sp in itertools.product(CASES, ("cumulative", "own")):
        s = error_system(
            top, model, K, headway=h, feedforward=ff, delay_steps=d, filtered=filt, spacing=sp
        )
        ref = simulate_absolute(top, model, K, w, h=h, ff=ff, d=d, filtered=filt, spacing=sp)
        sys = (s.A, s.B, s.C, np.zeros((s.n, 1)), model.sampling_time)
        _, y, _ = signal.dlsim(sys, w)
        np.testing.assert_allclose(y, ref, rtol=0, atol=1e-9, err_msg=f"{h, ff, d, filt, sp}")


@pytest.fixture(scope="module")
def pf_design():
    return design_gains(Topology.predecessor_following(5), PlatoonModel(0.2))


def test_issue_pf_design_is_string_unstable(pf_design):
    res = string_stability(pf_design)
    theta = np.linspace(1e-6, np.pi, 200_001)
    gamma, W = pf_euler_link(pf_design.K, 0.2, theta)
    peak = np.abs(gamma).max()
    assert peak > 1.0
    assert not res.string_stable
    np.testing.assert_allclose(res.link_peaks[1:], peak, rtol=1e-2)
    np.testing.assert_allclose(res.link_peaks[0], np.abs(W).max(), rtol=1e-2)
    # the KYP bound certifies the worst link from above, the sweep bounds it from below
    cert = res.certificate
    assert cert is not None and cert.max_eig <= 0.0
    assert peak * (1 - 1e-6) <= cert.gamma <= peak * (1 + 1e-3)


def test_issue_pf_end_to_end_growth(pf_design):
    ns = [5, 10, 20]
    gains = string_growth(pf_design, ns)
    theta = np.linspace(1e-6, np.pi, 100_001)
    gamma, W = pf_euler_link(pf_design.K, 0.2, theta)
    ref = [np.abs(gamma ** (N - 1) * W).max() / np.abs(W).max() for N in ns]
    np.testing.assert_allclose(gains, ref, rtol=1e-3)
    # the issue's published figures, to the digits they are given with
    np.testing.assert_allclose(gains, [1.02, 1.47, 4.47], atol=0.005 + 1e-12)


def test_l1_norms_are_impulse_sums(pf_design):
    res = string_stability(pf_design, certify="none")
    s = error_system(pf_design.topology, pf_design.model, pf_design.K)
    _, (h,) = signal.dimpulse((s.A, s.B, s.C, np.zeros((5, 1)), 0.2), n=3000)
    np.testing.assert_allclose(res.l1_norms, np.abs(h).sum(axis=0), rtol=1e-8)
    assert res.certificate is None


def test_end_to_end_certificate(pf_design):
    res = string_stability(pf_design, certify="end_to_end")
    assert res.certificate.gamma >= res.norms[-1] * (1 - 1e-6)
    assert res.certificate.gamma <= res.norms[-1] * (1 + 1e-3)


def test_json_round_trip_and_frame(pf_design):
    res = string_stability(pf_design)
    back = StringStability.from_dict(json.loads(json.dumps(res.to_dict())))
    assert repr(back) == repr(res)
    np.testing.assert_array_equal(back.link_peaks, res.link_peaks)
    assert back.certificate.gamma == res.certificate.gamma
    assert "string_stable=False" in repr(res)
    df = res.to_frame()
    assert list(df["vehicle"]) == [1, 2, 3, 4, 5]


def test_forged_certificate_is_refused(pf_design):
    cert = string_stability(pf_design).certificate
    data = cert.to_dict()
    data["gamma"] = 1.0  # below the true peak 1.158: no P can certify it
    with pytest.raises(InfeasibleDesignError, match="re-check"):
        KYPCertificate.from_dict(data)
    data = string_stability(pf_design).to_dict()
    data["swept"] = 2.0  # the sweep above the certificate: inconsistent
    with pytest.raises(Exception, match="disagree"):
        StringStability.from_dict(data)
    with pytest.raises(SerializationError):
        StringStability.from_dict({**data, "bogus": 1})


def test_bad_inputs_are_typed(pf_design):
    with pytest.raises(ValueError, match="headway"):
        string_stability(pf_design, headway=-1.0)
    with pytest.raises(ValueError, match="feedforward"):
        string_stability(pf_design, feedforward="both")
    with pytest.raises(TypeError, match="delay_steps"):
        string_stability(pf_design, delay_steps=0.5)
    with pytest.raises(ValueError, match="filtered"):
        string_stability(pf_design, filtered=True)
    with pytest.raises(ValueError, match="certify"):
        string_stability(pf_design, certify="all")
    with pytest.raises(TypeError, match="design"):
        string_stability(object())
    with pytest.raises(NotSupportedError, match="n"):
        top = Topology.from_edges(3, [(0, 1), (0, 2), (1, 3)])
        string_stability(design_gains(top), n=5)


def test_unstable_loop_is_refused():
    d = design_gains(Topology.predecessor_following(3), PlatoonModel(0.2))
    # a headway term that flips the velocity feedback destabilises vehicle 1
    with pytest.raises(InfeasibleDesignError, match="not Schur stable") as exc:
        string_stability(d, headway=-0.0 + 40.0)
    assert exc.value.condition == "closed-loop stability"


def test_resize(pf_design):
    res = string_stability(pf_design, n=8, certify="none")
    assert res.n == 8


def test_link_gains_and_plot(pf_design):
    omega, gains = link_gains(pf_design, n_freq=300)
    gamma, W = pf_euler_link(pf_design.K, 0.2, omega * 0.2)
    np.testing.assert_allclose(gains[:, 1:], np.abs(gamma)[:, None] * np.ones((1, 4)), rtol=1e-9)
    np.testing.assert_allclose(gains[:, 0], np.abs(W), rtol=1e-9)
    fig = plot_link_gains(pf_design, links=[2, 3])
    assert len(fig.axes[0].lines) == 3  # two links and the line |Γ| = 1
    with pytest.raises(ValueError, match="links"):
        plot_link_gains(pf_design, links=[9])


def test_a_structurally_zero_error_is_string_stable_not_infinite():
    """PF with h = 0.5 s and k_v = 1/h: ė_i = v_{i−1} − v_i − h u_i cancels the relative speed,
    so no spacing error is ever excited by the leader (0/0 link ratios are rounding, not an
    infinite gain). Reference: a time-domain braking run, whose policy errors stay at zero."""
    from platoon_design import LeaderProfile, PlatoonModel, Topology, simulate
    from platoon_design.simulation import PeriodicTrigger

    class Design:  # a bare gain on PF(5), Euler model
        topology = Topology.predecessor_following(5)
        model = PlatoonModel(0.2)
        K = np.array([[0.5, 2.0]])

    s = string_stability(Design(), headway=0.5, certify="none")
    assert s.string_stable and np.all(s.link_peaks == 0.0) and np.all(s.norms == 0.0)
    n = 5
    x0 = np.zeros((n + 1, 2))
    x0[:, 0] = -(20.0 + 0.5 * 20.0) * np.arange(n + 1)
    x0[:, 1] = 20.0
    res = simulate(
        Design.topology,
        Design.K,
        trigger=PeriodicTrigger(),
        steps=200,
        initial_state=x0,
        model=Design.model,
        leader=LeaderProfile.braking(decel=1.0, duration=2.0, start=1.0),
        headway=0.5,
    )
    assert np.abs(res.policy_spacing_errors).max() < 1e-9
    # a gain off the cancellation is excited, and the sweep sees finite link gains
    Design.K = np.array([[0.5, 2.1]])
    s2 = string_stability(Design(), headway=0.5, certify="none")
    assert np.all(np.isfinite(s2.link_peaks)) and s2.norms[0] > 1e-6


@pytest.mark.parametrize("family", ["predecessor_following", "predecessor_leader_following"])
@pytest.mark.parametrize(
    "policy",
    [{}, {"headway": 0.5, "feedforward": "predecessor", "delay_steps": 1, "spacing": "own"}],
)
def test_block_triangular_response_and_radius_equal_the_dense_ones(family, policy):
    """A predecessor string's A is block lower triangular: its frequency response by forward
    substitution equals the dense solve (written here), and its spectral radius is its
    diagonal blocks' — where a dense eigensolver errs by ε^(1/N) at N = 100."""
    from platoon_design import PlatoonModel, Topology, design_gains
    from platoon_design.safety import _freq, error_system

    m = PlatoonModel(0.2)
    top = getattr(Topology, family)(12)
    gd = design_gains(top, m)
    s = error_system(top, m, gd.K, **policy)
    theta = np.linspace(1e-3, np.pi, 40)
    nx = s.A.shape[0]
    M = np.exp(1j * theta)[:, None, None] * np.eye(nx)[None] - s.A[None]
    X = np.linalg.solve(M, np.broadcast_to(s.B.astype(complex), (theta.size, nx, 1)))
    dense = (s.C @ X)[..., 0]
    fast = _freq.frequency_response(s, theta)
    assert _freq._lower_blocks(s) is not None
    np.testing.assert_allclose(fast, dense, rtol=1e-9, atol=1e-12 * np.abs(dense).max())
    # ρ at N = 100: each vehicle's block (A − BK with the loop's own feedback) against the
    # whole-string figure; the Euler PF closed loop is the design's own spectral radius
    if not policy and family == "predecessor_following":
        big = error_system(getattr(Topology, family)(100), m, gd.K)
        assert big.spectral_radius() == pytest.approx(gd.spectral_radius, rel=1e-9)
        assert np.abs(np.linalg.eigvals(big.A)).max() > big.spectral_radius() + 1e-3  # dense errs
