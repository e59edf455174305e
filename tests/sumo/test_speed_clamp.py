"""SUMO's speed floor ``v ≥ 0``: :attr:`SumoResult.speed_clamped` says when and where it acted
(issue 23), checked against an open-loop numpy replay of SUMO's rule on the run's own commands."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("libsumo")

from platoon_design import Topology, design_gains
from platoon_design.simulation import StaticTrigger
from platoon_design.sumo import SumoResult, run_reference, simulate_sumo

#: Follower 1 starts 8 m too close and slow: it is commanded to brake below 0 m/s.
X0 = np.array([[0.0, 1.0], [-12.0, 0.5], [-40.0, 0.0]])
RUN = {"trigger": StaticTrigger(1e-3), "steps": 40, "initial_state": X0}


@pytest.fixture(scope="module")
def gains():
    return design_gains(Topology.bidirectional(2), xi=math.sqrt(0.98))


def replay(x0_speeds, U, T, *, lag=None, max_accel=math.inf, max_decel=math.inf):
    """SUMO's rule, step by step: the planned speed ``v + T u`` floored at 0 (``u → −v/T``),
    then (lag) the engine ``a = clip(α min(u, hi) + (1 − α) a₋, −lo, hi)`` and its output
    speed floored at 0; returns the speeds and where a floor changed the step."""
    steps, n = U.shape
    v = np.empty((steps + 1, n))
    v[0] = x0_speeds
    hit = np.zeros((steps, n), dtype=bool)
    a_prev = np.zeros(n)
    alpha = 1.0 if lag is None else T / (lag + T)
    for t in range(steps):
        for i in range(n):
            u, vi = U[t, i], v[t, i]
            if vi + T * u < 0:
                u, hit[t, i] = -vi / T, True
            a = u if lag is None else alpha * min(u, max_accel) + (1 - alpha) * a_prev[i]
            a = min(max(a, -max_decel), max_accel)
            if vi + T * a < 0:
                a, hit[t, i] = -vi / T, True
            v[t + 1, i] = vi + T * a
            a_prev[i] = a
    return v, hit


@pytest.mark.parametrize("lag", [None, 0.5])
def test_speed_clamped_is_where_sumos_floor_acted(gains, lag):
    kw = {} if lag is None else {"model_lag": lag}
    r = simulate_sumo(gains, **RUN, **kw)
    v, hit = replay(r.states[0, 1:, 1], r.commanded, r.sampling_time, lag=lag)
    # the replay of SUMO's rule on the commands SUMO received gives SUMO's speeds ...
    np.testing.assert_allclose(r.states[:, 1:, 1], v, rtol=0, atol=1e-9)
    # ... and the floor acted exactly where the result says
    assert hit.any()
    assert np.array_equal(r.speed_clamped, hit)
    assert r.num_speed_clamped == int(hit.sum())
    t, i = np.argwhere(hit)[0]
    assert r.first_speed_clamp == (int(t), int(i) + 1)
    assert f"speed_clamped={int(hit.sum())}" in repr(r)
    assert f"first: step {t}, follower {i + 1}" in r.summary()
    back = SumoResult.from_dict(r.to_dict())
    assert np.array_equal(back.speed_clamped, hit)
    # without the floor (numpy plant, same commands' rule) nothing is flagged, though the
    # planned speed goes negative there too
    ref = run_reference(gains, plant="zoh", model_lag=lag or 0.0, **RUN)
    assert (ref.states[:, 1:, 1] < 0).any()
    assert ref.num_speed_clamped == 0 and ref.first_speed_clamp is None
    assert "acted on no step" in ref.summary()


def test_standing_start_is_not_a_clamp(gains):
    """The paper's initial state has a vehicle at 0 m/s (``standstill`` true at t = 0); it is
    accelerated, never clamped."""
    gd = design_gains(Topology.bidirectional(6), xi=math.sqrt(0.98))
    r = simulate_sumo(gd, trigger=StaticTrigger(1e-3), steps=30)
    assert r.standstill[0].any()
    assert r.num_speed_clamped == 0
    _, hit = replay(r.states[0, 1:, 1], r.commanded, r.sampling_time)
    assert not hit.any()
