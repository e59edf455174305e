"""The static rule's boundary ``σ = 0`` (issue 12, "the σ = 0 boundary has a test").

The rule (21) broadcasts when ``‖e_i‖² ≥ σ‖q̂_i‖²``; with ``σ = 0`` the right side is ``0`` and
the left side is ``≥ 0``, so by the definition alone every follower broadcasts at every step,
whatever the state — in particular from an exact equilibrium, where ``e = q̂ = 0`` and only
the ``≥`` (not ``>``) makes the rule fire. The trajectory is then the periodic one.

Both implementations of the step are checked: the compiled kernel (numba, when importable)
and the numpy step it falls back to (``_kernel.ENABLED = False``), for :func:`simulate` and
:func:`simulate_batch`.
"""

from __future__ import annotations

import numpy as np
import pytest

from platoon_design import (
    PeriodicTrigger,
    PlatoonModel,
    StaticTrigger,
    Topology,
    design_gains,
    simulate,
)
from platoon_design.simulation import _kernel, paper_initial_state, simulate_batch
from platoon_design.simulation.general import simulate_general

STEPS = 40


def equilibrium(n: int, nx: int = 2, *, speed: float = 0.0, spacing: float = 20.0) -> np.ndarray:
    """Leader and followers at the desired spacing, all at ``speed`` (integers: exact)."""
    x = np.zeros((n + 1, nx))
    x[:, 0] = 100.0 - spacing * np.arange(n + 1)
    x[:, 1] = speed
    return x


@pytest.fixture(params=["numpy", "kernel"])
def path(request, monkeypatch):
    """Which step implementation runs."""
    if request.param == "kernel":
        if not _kernel.AVAILABLE:
            pytest.skip("numba is not installed: the kernel path does not exist here")
        monkeypatch.setattr(_kernel, "ENABLED", True)
    else:
        monkeypatch.setattr(_kernel, "ENABLED", False)
    return request.param


@pytest.fixture(scope="module")
def bd6():
    topo = Topology.bidirectional(6)
    return topo, design_gains(topo, xi=0.98**0.5)


@pytest.mark.parametrize("hold", ["predictor", "zoh"])
@pytest.mark.parametrize("control", ["every_step", "held"])
def test_sigma_zero_broadcasts_every_step_from_an_exact_equilibrium(bd6, path, hold, control):
    topo, gd = bd6
    res = simulate(
        topo,
        gd,
        trigger=StaticTrigger(0.0),
        steps=STEPS,
        initial_state=equilibrium(topo.n),
        hold=hold,
        control=control,
    )
    assert res.triggers.shape == (STEPS, topo.n)
    assert res.triggers.all(), f"{int((~res.triggers).sum())} silent vehicle-steps"
    np.testing.assert_array_equal(res.counts, np.full(topo.n, STEPS - 1))
    assert np.all(res.tracking_errors == 0.0)  # the equilibrium is kept exactly


def test_sigma_zero_broadcasts_every_step_from_a_moving_equilibrium(bd6, path):
    topo, gd = bd6
    res = simulate(
        topo, gd, trigger=StaticTrigger(0.0), steps=STEPS, initial_state=equilibrium(6, speed=10.0)
    )
    assert res.triggers.all()


@pytest.mark.parametrize("hold", ["predictor", "zoh"])
def test_sigma_zero_is_the_periodic_rule_from_the_papers_state(bd6, path, hold):
    topo, gd = bd6
    kw = {"steps": STEPS, "initial_state": paper_initial_state(), "hold": hold}
    a = simulate(topo, gd, trigger=StaticTrigger(0.0), **kw)
    b = simulate(topo, gd, trigger=PeriodicTrigger(), **kw)
    assert a.triggers.all() and b.triggers.all()
    np.testing.assert_allclose(a.states, b.states, rtol=0, atol=1e-9)


@pytest.mark.parametrize("hold", ["predictor", "zoh"])
def test_sigma_zero_batch_broadcasts_every_step(bd6, path, hold):
    topo, gd = bd6
    # equilibria only: a scenario away from it would start a second round of the decision in
    # the whole chunk, and that round alone would already make the others broadcast
    x0 = np.stack([equilibrium(6, speed=v) for v in (0.0, 10.0, 12.0)])
    for start in (x0, np.stack([paper_initial_state(), *x0])):
        res = simulate_batch(
            topo, gd, trigger=StaticTrigger(0.0), steps=STEPS, initial_state=start, hold=hold
        )
        np.testing.assert_array_equal(res.counts, np.full((len(start), topo.n), STEPS - 1))


def test_sigma_zero_broadcasts_every_step_for_a_general_model():
    model = PlatoonModel.actuator_lag(0.2, tau=0.5)
    topo = Topology.predecessor_following(5)
    gd = design_gains(topo, model)
    res = simulate_general(
        topo, gd, trigger=StaticTrigger(0.0), steps=STEPS, initial_state=equilibrium(5, 3)
    )
    assert res.triggers.all(), f"{int((~res.triggers).sum())} silent vehicle-steps"
    x0 = equilibrium(5, 3) + np.random.default_rng(0).normal(0.0, 2.0, (6, 3))
    res = simulate_general(topo, gd, trigger=StaticTrigger(0.0), steps=STEPS, initial_state=x0)
    assert res.triggers.all()
