"""The fused numba kernel against the numpy step (the reference), on random cases.

Both paths run in the same test: identical broadcast decisions, counts, affected masks and Δ*,
states equal to 1e-12 relative (the kernel sums ``(H x)_i`` in CSR order, BLAS in its own).
The numpy fallback stays covered: every comparison runs it with the kernel switched off.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from platoon_design import GainAttack, PlatoonModel, Topology, design_gains
from platoon_design.simulation import (
    DynamicTrigger,
    PeriodicTrigger,
    StaticTrigger,
    TopologySwitch,
    _kernel,
    _stepper,
    random_initial_state,
    simulate,
    simulate_batch,
)
from platoon_design.simulation.lti import closed_loop_matrix

pytest.importorskip("numba", reason="the kernel needs numba (extra 'fast')")

TOPOS = [
    Topology.bidirectional(6),
    Topology.predecessor_following(5),
    Topology.two_predecessor_leader_following(7),
    Topology.from_edges(4, [(0, 1), (1, 2), (2, 3), (3, 4), (0, 3)]),
]
TRIGGERS = [
    StaticTrigger(1e-3),
    StaticTrigger(0.05),
    DynamicTrigger(1e-3, rho=0.1, vartheta=0.6, theta=90.0, mu0=20.0),
    DynamicTrigger(0.02, rho=0.3, vartheta=0.2, theta=5.0, mu0=0.5),
    PeriodicTrigger(),
]


def _both(monkeypatch, fn):
    """``fn()`` with the kernel on, then with the numpy path (kernel off)."""
    monkeypatch.setattr(_kernel, "ENABLED", True)
    a = fn()
    monkeypatch.setattr(_kernel, "ENABLED", False)
    b = fn()
    monkeypatch.setattr(_kernel, "ENABLED", True)
    return a, b


def _case(k: int):
    rng = np.random.default_rng(k)
    topo = TOPOS[k % len(TOPOS)]
    n = topo.n
    trig = TRIGGERS[(k // len(TOPOS)) % len(TRIGGERS)]
    hold = ("predictor", "zoh")[k % 2]
    control = ("every_step", "held")[(k // 2) % 2]
    steps = int(rng.integers(30, 120))
    targets = tuple(int(i) for i in rng.choice(np.arange(1, n + 1), rng.integers(1, n + 1), False))
    attack_gain = GainAttack(gain_offset=float(rng.uniform(0.3, 2.0)), targets=targets)
    switch = None
    if k % 3 == 0:
        other = TOPOS[(k + 1) % len(TOPOS)]
        if other.n == n:
            switch = TopologySwitch(int(rng.integers(1, steps)), other)
        else:
            switch = TopologySwitch(int(rng.integers(1, steps)), Topology.bidirectional(n))
    return rng, topo, trig, hold, control, steps, attack_gain, switch


@functools.cache
def _gains_of(k: int) -> np.ndarray:
    topo = TOPOS[k]
    if topo == Topology.bidirectional(6):
        return design_gains(topo, xi=0.98**0.5).K
    # the most contractive k_v for k_p = 0.1 on a grid (rounding is not amplified)
    cands = [np.array([[0.1, kv]]) for kv in np.linspace(0.2, 4.0, 39)]
    rad = [
        np.abs(np.linalg.eigvals(closed_loop_matrix(topo, PlatoonModel(), K).toarray())).max()
        for K in cands
    ]
    assert min(rad) < 1
    return cands[int(np.argmin(rad))]


def _gains(topo):
    return _gains_of(next(i for i, tp in enumerate(TOPOS) if tp is topo))


@pytest.mark.parametrize("k", range(40))
def test_batch_kernel_equals_numpy(monkeypatch, k):
    rng, topo, trig, hold, control, steps, attack_gain, switch = _case(k)
    B = 37
    masks = rng.random((B, steps)) < rng.uniform(0.05, 0.5)
    x0 = random_initial_state(topo.n, int(rng.integers(1000)), scenarios=B)
    K = _gains(topo)
    a, b = _both(
        monkeypatch,
        lambda: simulate_batch(
            topo, K, trigger=trig, attack=(masks, attack_gain), initial_state=x0,
            switch=switch, hold=hold, control=control, steps=steps,
        ),
    )  # fmt: skip
    np.testing.assert_array_equal(a.counts, b.counts)
    np.testing.assert_array_equal(a.affected_fraction, b.affected_fraction)
    np.testing.assert_array_equal(a.delta_star, b.delta_star)
    # 1e-12 relative to the scale of the run (the initial tracking errors)
    offsets = -20.0 * np.arange(1, topo.n + 1)
    d0 = np.abs(x0[:, 1:] - x0[:, :1] - np.stack([offsets, 0 * offsets], axis=1)[None])
    scale = np.maximum(d0.max(axis=(1, 2)), b.final_error)
    assert np.all(np.abs(a.final_error - b.final_error) <= 1e-12 * scale)
    np.testing.assert_array_equal(a.consensus_first, b.consensus_first)
    np.testing.assert_array_equal(a.consensus_stays, b.consensus_stays)
    assert b.counts.sum() > 0 and (control == "every_step" or a.delta_star.max() >= 0)


@pytest.mark.parametrize("k", range(40))
def test_single_kernel_equals_numpy(monkeypatch, k):
    rng, topo, trig, hold, control, steps, attack_gain, switch = _case(k)
    from platoon_design import AttackSequence

    mask = rng.random(steps) < rng.uniform(0.05, 0.5)
    seq = AttackSequence.from_mask(mask)
    x0 = random_initial_state(topo.n, int(rng.integers(1000)))
    K = _gains(topo)
    a, b = _both(
        monkeypatch,
        lambda: simulate(
            topo, K, trigger=trig, attack=(seq, attack_gain), initial_state=x0, switch=switch,
            hold=hold, control=control, steps=steps,
        ),
    )  # fmt: skip
    np.testing.assert_array_equal(a.triggers, b.triggers)
    np.testing.assert_array_equal(a.affected, b.affected)
    assert a.delta_star == b.delta_star
    # 1e-12 relative to the scale of the run so far (a diverging run amplifies rounding)
    scale = np.maximum.accumulate(np.abs(b.tracking_errors).max(axis=(1, 2)))[:, None, None]
    assert np.all(np.abs(a.tracking_errors - b.tracking_errors) <= 1e-12 * scale)
    np.testing.assert_array_equal(a.states[:, 0], b.states[:, 0])
    if b.mu is not None:
        assert np.all(
            np.abs(a.mu - b.mu) <= 1e-12 * np.maximum.accumulate(np.abs(b.mu).max(axis=1))[:, None]
        )


def test_kernel_is_used_and_fallback_covered(monkeypatch):
    """With the kernel on, the numpy step is not called; off, it is (and gives the result)."""
    topo = Topology.bidirectional(6)
    K = design_gains(topo, xi=0.98**0.5).K
    calls = []
    real = _stepper._Stepper.step

    def spy(self, *args):
        calls.append(1)
        return real(self, *args)

    monkeypatch.setattr(_stepper._Stepper, "step", spy)
    monkeypatch.setattr(_kernel, "ENABLED", True)
    simulate(topo, K, trigger=StaticTrigger(1e-3), steps=20)
    simulate_batch(topo, K, trigger=StaticTrigger(1e-3), steps=20, scenarios=4, rng=0)
    assert calls == []
    monkeypatch.setattr(_kernel, "ENABLED", False)
    simulate(topo, K, trigger=StaticTrigger(1e-3), steps=20)
    assert len(calls) == 20
    simulate_batch(topo, K, trigger=StaticTrigger(1e-3), steps=20, scenarios=4, rng=0)
    assert len(calls) == 40
