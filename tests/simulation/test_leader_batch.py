"""simulate_batch with a leader manoeuvre, headway and feed-forward: scenario by scenario
equal to simulate (the per-step engine), min_gap read from simulate's absolute positions."""

import json

import numpy as np
import pytest

from platoon_design import AttackBudget, AttackSequence, Topology, design_gains
from platoon_design.errors import NotSupportedError
from platoon_design.simulation import (
    BatchResult,
    Envelope,
    LeaderProfile,
    PeriodicTrigger,
    StaticTrigger,
    simulate,
    simulate_batch,
)


def _states(n, B, h, seed=3):
    rng = np.random.default_rng(seed)
    x0 = np.zeros((B, n + 1, 2))
    v0 = rng.uniform(10.0, 20.0, B)
    x0[:, :, 1] = v0[:, None]
    x0[:, :, 0] = -(20.0 + h * v0[:, None]) * np.arange(n + 1)
    x0[:, 1:] += 0.5 * rng.standard_normal((B, n, 2))
    return x0


@pytest.mark.parametrize(
    ("trigger", "h", "ff", "leader"),
    [
        (StaticTrigger(1e-3), 0.5, "predecessor", LeaderProfile.braking()),
        (PeriodicTrigger(), 0.0, "none", LeaderProfile.sinusoid(1.0, 4.0)),
        (StaticTrigger(1e-3), 0.3, "leader", None),
    ],
)
def test_batch_equals_simulate_per_scenario(trigger, h, ff, leader):
    n, B, steps = 6, 4, 150
    topo = Topology.bidirectional(n)
    K = design_gains(topo).K
    x0 = _states(n, B, h)
    kw = dict(trigger=trigger, steps=steps, leader=leader, headway=h, feedforward=ff)
    res = simulate_batch(topo, K, initial_state=x0, **kw)
    for b in range(B):
        one = simulate(topo, K, initial_state=x0[b], **kw)
        # rounding (BLAS blocks (N, B) products differently) may move a broadcast decision
        # that sits on its threshold to the last bits; the runs then part by ~1e-8 m
        assert res.min_gap[b] == pytest.approx(one.gaps.min(), rel=1e-7)
        assert np.abs(res.counts[b] - one.counts).max() <= 1
        assert res.final_error[b] == pytest.approx(np.abs(one.tracking_errors[-1]).max(), rel=1e-7)
    back = BatchResult.from_dict(json.loads(json.dumps(res.to_dict())))
    assert back == res and back.headway == h and back.feedforward == ff


def test_gaps_on_request_in_the_paper_setting_and_format_kept():
    n, B = 6, 3
    topo = Topology.bidirectional(n)
    gd = design_gains(topo, xi=0.98**0.5)
    x0 = _states(n, B, 0.0)
    kw = dict(
        trigger=StaticTrigger(1e-3),
        steps=100,
        initial_state=x0,
        attack=AttackBudget.paper_example1(),
        scenarios=B,
        rng=0,
    )
    plain = simulate_batch(topo, gd, **kw)
    tracked = simulate_batch(topo, gd, gaps=True, **kw)
    assert plain.min_gap is None
    assert "min_gap" not in plain.to_dict() and "leader" not in plain.to_dict()
    np.testing.assert_array_equal(plain.counts, tracked.counts)
    np.testing.assert_allclose(plain.final_error, tracked.final_error, rtol=0, atol=1e-12)
    for b in range(B):
        seq = AttackSequence.from_mask(tracked.attack_masks[b], sampling_time=0.2)
        one = simulate(
            topo, gd, trigger=StaticTrigger(1e-3), steps=100, initial_state=x0[b], attack=seq
        )
        assert tracked.min_gap[b] == pytest.approx(one.gaps.min(), abs=1e-10)


def test_envelope_with_a_manoeuvre_is_refused():
    topo = Topology.bidirectional(4)
    gd = design_gains(topo, xi=0.98**0.5)
    with pytest.raises(NotSupportedError, match="envelope"):
        simulate_batch(
            topo, gd, trigger=PeriodicTrigger(), scenarios=2, steps=10, rng=0,
            envelope=Envelope.from_gains(topo, gd), leader=LeaderProfile.braking(),
        )  # fmt: skip
    with pytest.raises(TypeError, match="gaps"):
        simulate_batch(topo, gd, trigger=PeriodicTrigger(), scenarios=2, steps=10, gaps="yes")
