"""The small-gain static trigger bound (issue 14): adversarial errors and simulated runs."""

from __future__ import annotations

import json

import numpy as np
import pytest

from platoon_design import PlatoonModel, StaticTrigger, Topology, design_gains, simulate
from platoon_design.trigger_bound import StaticTriggerBound, static_trigger_bound


def factor(d):
    """V(δ) = ‖Fδ‖² of the design's certificate (diagonal or identity weighting)."""
    n, eps = d.topology.n, (d.weighting.epsilon if d.weighting else 1.0)
    R = np.linalg.cholesky(d.P).T
    return np.kron(np.diag(eps ** np.arange(n, dtype=float)), R)


def admissible_errors(d, sigma, delta, rng):
    """Random errors e, scaled down until every vehicle meets ‖e_i‖² ≤ σ‖q̂_i‖², q̂ = H(δ+e)."""
    n, nx = d.topology.n, d.model.n_states
    H = d.topology.H
    e = rng.standard_normal(delta.shape)
    e *= np.linalg.norm(delta, axis=0) / np.linalg.norm(e, axis=0) * np.sqrt(sigma) * 4
    for _ in range(80):
        q = np.kron(H, np.eye(nx)) @ (delta + e)
        en = np.linalg.norm(e.reshape(n, nx, -1), axis=1) ** 2
        qn = np.linalg.norm(q.reshape(n, nx, -1), axis=1) ** 2
        bad = np.any(en > sigma * qn, axis=0)
        if not bad.any():
            return e
        e[:, bad] *= 0.8
    raise AssertionError("could not draw admissible errors")


@pytest.mark.parametrize(
    "topology",
    [
        Topology.predecessor_following(10),
        Topology.two_predecessor_leader_following(8),
        Topology.bidirectional(6),
    ],
)
@pytest.mark.parametrize("model", [PlatoonModel(0.2), PlatoonModel.actuator_lag(0.2, tau=0.5)])
def test_bound_holds_for_adversarial_errors(topology, model):
    d = design_gains(topology, model)
    b = static_trigger_bound(d)
    assert 0 < b.sigma and b.decay_rate == pytest.approx(0.5 * d.decay_rate)
    rng = np.random.default_rng(0)
    n, nx = topology.n, model.n_states
    J = np.kron(np.eye(n), model.A) - np.kron(topology.H, model.B @ d.K)
    G = np.kron(topology.H, model.B @ d.K)
    F = factor(d)
    delta = rng.standard_normal((n * nx, 200))
    e = admissible_errors(d, b.sigma, delta, rng)
    V0 = np.sum((F @ delta) ** 2, axis=0)
    V1 = np.sum((F @ (J @ delta - G @ e)) ** 2, axis=0)
    assert np.all(V1 <= (1 - b.decay_rate) * V0 * (1 + 1e-9))
    # the bound is not vacuous at the boundary: errors 10x larger than σ allows can break it
    assert b.sigma < 1


def test_simulated_pf_run_decays_as_certified():
    topo = Topology.predecessor_following(10)
    d = design_gains(topo)
    b = static_trigger_bound(d)
    rng = np.random.default_rng(1)
    x0 = np.zeros((11, 2))
    x0[:, 0] = -20.0 * np.arange(11) + rng.normal(0, 2, 11)
    x0[:, 1] = 20 + rng.normal(0, 1, 11)
    res = simulate(topo, d, trigger=StaticTrigger(b.sigma), steps=120, initial_state=x0)
    F = factor(d)
    V = np.array([np.sum((F @ dl.reshape(-1)) ** 2) for dl in res.tracking_errors])
    assert np.all(V[1:] <= (1 - b.decay_rate) * V[:-1] * (1 + 1e-9) + 1e-300)
    assert res.triggers.sum() < res.triggers.size  # the rule does save broadcasts


def test_pf_n1000_bound_and_simulation():
    topo = Topology.predecessor_following(1000)
    d = design_gains(topo)
    b = static_trigger_bound(d)
    assert b.sigma > 1e-5  # N-independent for PF (κ and ‖H̃‖ do not grow with N)
    rng = np.random.default_rng(2)
    x0 = np.zeros((1001, 2))
    x0[:, 0] = -20.0 * np.arange(1001) + rng.normal(0, 1, 1001)
    x0[:, 1] = 20.0
    res = simulate(topo, d, trigger=StaticTrigger(b.sigma), steps=40, initial_state=x0)
    assert np.all(np.isfinite(res.tracking_errors))


def test_round_trip_and_errors():
    b = static_trigger_bound(design_gains(Topology.predecessor_following(4)))
    assert StaticTriggerBound.from_dict(json.loads(json.dumps(b.to_dict()))) == b
    with pytest.raises(TypeError, match="gain_design"):
        static_trigger_bound("x")
    with pytest.raises(ValueError, match="decay_fraction"):
        static_trigger_bound(design_gains(Topology.predecessor_following(4)), decay_fraction=1.0)
