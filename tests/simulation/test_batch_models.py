"""simulate_batch on the ZOH, actuator-lag and general models (issue 20.2), against
simulate_general run scenario by scenario, and its envelope check against a modal certificate."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from platoon_design import GainAttack, PlatoonModel, Topology, design_gains
from platoon_design.attacks import AttackSequence
from platoon_design.simulation import StaticTrigger, simulate_batch
from platoon_design.simulation.batch import Envelope
from platoon_design.simulation.general import simulate_general
from platoon_design.triggering.modal import certify_modal

N, STEPS, B = 3, 60, 4
MODELS = {
    "zoh": lambda: PlatoonModel.zoh_double_integrator(0.2),
    "lag": lambda: PlatoonModel.actuator_lag(0.2, tau=0.5),
    "general": lambda: PlatoonModel.from_continuous(
        [[0, 1, 0], [0, 0, 1], [0, 0, -4.0]], [[0], [0], [4.0]], 0.2
    ),
}


def _states(nx, rng):
    x = np.zeros((B, N + 1, nx))
    x[:, 0, 1] = 12.0
    x[:, 1:, 0] = -20.0 * np.arange(1, N + 1)
    x[:, 1:, 1] = 12.0
    x[:, 1:] += rng.normal(0.0, 1.5, (B, N, nx))
    return x


@pytest.mark.parametrize("name", sorted(MODELS))
def test_batch_is_simulate_general_per_scenario(name):
    model = MODELS[name]()
    top = Topology.bidirectional(N)
    gd = design_gains(top, model)
    rng = np.random.default_rng(1)
    x0 = _states(model.n_states, rng)
    masks = rng.random((B, STEPS)) < 0.2
    atk = GainAttack(gain_offset=0.4)
    trig = StaticTrigger(1e-3)
    res = simulate_batch(
        top, gd, trigger=trig, attack=(masks, atk), initial_state=x0, steps=STEPS, gaps=True
    )
    assert res.scenarios == B and res.n == N and res.counts.shape == (B, N)
    for b in range(B):
        seq = AttackSequence.from_mask(masks[b], sampling_time=0.2)
        r = simulate_general(
            top, gd, trigger=trig, attack=(seq, atk), steps=STEPS, initial_state=x0[b]
        )
        d = r.tracking_errors
        assert np.array_equal(res.counts[b], r.triggers[1:].sum(axis=0))
        assert res.affected_fraction[b] == pytest.approx(r.affected.any(axis=1).mean())
        assert res.final_error[b] == pytest.approx(np.abs(d[-1]).max())
        below = np.flatnonzero(np.abs(d[:, :, 1]).max(axis=1) < 1e-2)
        first = below[0] * 0.2 if below.size else np.nan
        assert np.array_equal(res.consensus_first[b], first, equal_nan=True)
        p = np.concatenate([np.zeros((STEPS + 1, 1)), d[:, :, 0]], axis=1)
        assert res.min_gap[b] == pytest.approx((p[:, :-1] - p[:, 1:]).min() + 20.0)
    assert np.array_equal(res.attack_masks, masks)


def test_envelope_of_a_lag_certificate_holds_and_a_forged_one_is_caught():
    model = MODELS["lag"]()
    top = Topology.bidirectional(N)
    gd = design_gains(top, model)
    atk = GainAttack(gain_offset=0.3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cert = certify_modal(top, gd.K, sigma=1e-4, attack=atk, model=model)
    assert cert.P.shape == (3 * N, 3 * N)
    rng = np.random.default_rng(2)
    masks = rng.random((B, STEPS)) < 0.15
    x0 = _states(3, rng)
    kw = dict(trigger=StaticTrigger(cert.sigma), attack=(masks, atk), steps=STEPS, initial_state=x0)
    res = simulate_batch(top, gd, envelope=cert.envelope(atk), **kw)
    assert res.num_violating == 0 and np.all(res.max_ratio <= 1 + 1e-9)
    # an envelope claiming a decay 50 times too fast is refuted by the same runs
    a_bad = min(0.5, 50 * cert.alpha)
    bad = simulate_batch(top, gd, envelope=Envelope(cert.P, a_bad, cert.gamma), **kw)
    assert bad.num_violating > 0 and np.max(bad.max_ratio) > 1
    # both ratios V(t)/envelope(t) recomputed from simulate_general's trajectories
    for b in range(B):
        seq = AttackSequence.from_mask(masks[b], sampling_time=0.2)
        r = simulate_general(
            top, gd, trigger=StaticTrigger(cert.sigma), attack=(seq, atk), steps=STEPS,
            initial_state=x0[b],
        )  # fmt: skip
        x = r.tracking_errors.reshape(STEPS + 1, -1)
        V = np.einsum("ta,ab,tb->t", x, cert.P, x)
        hit = r.affected.any(axis=1)
        for out, alpha in ((res, cert.alpha), (bad, a_bad)):
            f = np.where(hit, 1.0 + cert.gamma, 1.0 - alpha)
            env = V[0] * np.concatenate([[1.0], np.cumprod(f)])
            ratio = V[1:] / env[1:]
            assert out.max_ratio[b] == pytest.approx(max(1.0, ratio.max()), rel=1e-9)
            assert out.violations[b] == np.count_nonzero(ratio > 1 + 1e-9)
    with pytest.raises(ValueError, match=r"envelope\.P"):
        simulate_batch(top, gd, envelope=Envelope(np.eye(2 * N), 0.1, 1.0), **kw)
