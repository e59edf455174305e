"""Heterogeneous lags: one gain for τ ∈ [0.1, 0.6] s, checked on 10⁴ sampled strings of 20
followers with an independent discretisation (Taylor series of the augmented exponential) and
independent transfers (back substitution), and the interval-wide decay certificate re-checked."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

from platoon_design import PlatoonModel
from platoon_design.errors import InfeasibleDesignError
from platoon_design.safety.heterogeneous import HeterogeneousDesign, design_heterogeneous

T = 0.1
TAU = (0.1, 0.6)
N = 20
SETS = 10_000


def zoh_taylor(tau, T):
    """``(A, B)`` of ``ṗ = v, v̇ = a, τȧ = u − a`` under a zero-order hold, batched over ``tau``:
    ``expm([[Ac, Bc], [0, 0]] T)`` by its Taylor series (16 terms; ``‖·‖ ≤ T/τ ≤ 1`` here)."""
    tau = np.asarray(tau, dtype=float)
    M = np.zeros((*tau.shape, 4, 4))
    M[..., 0, 1] = 1.0
    M[..., 1, 2] = 1.0
    M[..., 2, 2] = -1.0 / tau
    M[..., 2, 3] = 1.0 / tau
    M *= T
    E = np.broadcast_to(np.eye(4), M.shape).copy()
    term = E.copy()
    for k in range(1, 17):
        term = term @ M / k
        E += term
    return E[..., :3, :3], E[..., :3, 3]


@pytest.fixture(scope="module")
def design():
    start = time.perf_counter()
    d = design_heterogeneous(T, tau_range=TAU, headway=0.6, delay_steps=1)
    elapsed = time.perf_counter() - start
    return d, elapsed


def test_designed_within_budget_and_round_trip(design):
    d, elapsed = design
    assert elapsed < 30.0
    back = HeterogeneousDesign.from_dict(json.loads(json.dumps(d.to_dict())))
    assert repr(back) == repr(d)
    assert back.margin == d.margin > 0
    data = d.to_dict()
    for key, value in (
        ("decay", d.decay * 0.9),
        ("K", [v * 3 for v in d.K]),
        ("tau_lo", 0.02),
        ("tolerance", 1.0),
    ):
        with pytest.raises((InfeasibleDesignError, ValueError)):
            HeterogeneousDesign.from_dict({**data, key: value})


def test_taylor_discretisation_matches_the_model():
    A, B = zoh_taylor(np.array([0.1, 0.35, 0.6]), T)
    for k, tau in enumerate((0.1, 0.35, 0.6)):
        m = PlatoonModel.actuator_lag(T, tau=tau)
        np.testing.assert_allclose(A[k], m.A, atol=1e-14)
        np.testing.assert_allclose(B[k], np.ravel(m.B), atol=1e-14)


@pytest.fixture(scope="module")
def strings():
    rng = np.random.default_rng(2026)
    taus = rng.uniform(*TAU, size=(SETS, N + 1))  # column 0: the leader
    A, B = zoh_taylor(taus, T)
    # the model is upper triangular with unit position/velocity diagonal: back substitution
    np.testing.assert_allclose(A[..., [1, 2, 2], [0, 0, 1]], 0.0, atol=0)
    np.testing.assert_allclose(A[..., [0, 1], [0, 1]], 1.0, atol=1e-15)
    return A, B


def test_zero_decay_violations_over_sampled_strings(design, strings):
    d, _ = design
    A, B = strings
    Kh = d.K @ (np.eye(3) + d.headway * np.eye(3, k=1))
    # a PF string's modes are each follower's A − B K (I + hJ) (block triangular), the delay
    # line (0) and the leader's lag
    closed = A[:, 1:] - B[:, 1:, :, None] * Kh[None, None, None, :]
    rho = np.abs(np.linalg.eigvals(closed)).max(axis=-1)
    assert int(np.sum(np.any(rho > d.decay, axis=1))) == 0


def test_zero_string_stability_violations_over_sampled_strings(design, strings):
    d, _ = design
    A, B = strings
    K = d.K.astype(np.float32)
    Kh = (d.K @ (np.eye(3) + d.headway * np.eye(3, k=1))).astype(np.float32)
    # acceleration links a_{i-1} -> a_i of every consecutive pair, on a frequency grid
    # (single precision: ample against the tolerance 1e-3)
    theta = np.logspace(-3, np.log10(np.pi), 64)
    z = np.exp(1j * theta).astype(np.complex64)
    a = A.astype(np.float32)[..., None]
    b = B.astype(np.float32)[..., None]
    Ga = b[:, :, 2] / (z - a[:, :, 2, 2])
    Gv = (b[:, :, 1] + a[:, :, 1, 2] * Ga) / (z - 1)
    Gp = (b[:, :, 0] + a[:, :, 0, 1] * Gv + a[:, :, 0, 2] * Ga) / (z - 1)
    X = K[0] * Gp + K[1] * Gv + (K[2] + 1 / z) * Ga  # K G + z^-1 G^a, as the predecessor
    Y = (1 + Kh[0] * Gp + Kh[1] * Gv + Kh[2] * Ga) / Ga  # (1 + Kh G) / G^a, as the follower
    link = np.abs(X[:, :-1] / (Ga[:, :-1] * Y[:, 1:])).max(axis=-1)  # (sets, N)
    violations = int(np.sum(np.any(link > 1.0 + d.tolerance, axis=1)))
    assert violations == 0
    assert float(link.max()) <= d.link_peak * (1 + 1e-3)


def test_the_design_brakes_a_sampled_string_in_simulate(design):
    """Issue 21.5: the designed gain on 20 followers with sampled lags, in ``simulate`` with
    per-vehicle models: from the equilibrium, the leader braking 1 m/s² for 2 s, every gap
    closes by the headway's ``h Δv`` (the desired gap shrinks) and no more, and the spacing
    errors shrink down the string."""
    from platoon_design import Topology
    from platoon_design.simulation import LeaderProfile, PeriodicTrigger, simulate

    d, _ = design
    taus = np.random.default_rng(7).uniform(*TAU, N + 1)
    x0 = np.zeros((N + 1, 3))
    x0[:, 1] = 20.0
    x0[:, 0] = -(20.0 + d.headway * 20.0) * np.arange(N + 1)
    leader = LeaderProfile.braking()
    r = simulate(
        Topology.predecessor_following(N), d.K, trigger=PeriodicTrigger(), steps=400,
        vehicles=d.fleet(taus), initial_state=x0, leader=leader, **d.controller,
    )  # fmt: skip
    dv = -leader.acceleration(400, T).sum() * T  # the leader's speed change
    p = r.states[:, :, 0]
    gaps = p[:, :-1] - p[:, 1:]
    compression = (gaps[0] - gaps).max()
    assert abs(compression - d.headway * dv) < 0.01
    e = np.abs(r.policy_spacing_errors).max(axis=0)
    assert e[-1] < 0.5 * e[0]
    with pytest.raises(ValueError, match="tau must hold lags in"):
        d.fleet([0.3, 0.7])
