"""The mode-dependent certificate on long platoons, checked densely (issue 20.1).

The margin form fixed the safe steps' multiplier ``τ_d = 1`` and asked ``P̃_j ⪰ t·I``. On
BD, ``N = 200``, with the Riccati gain the certificate then needs ``P̃ ≈ 10⁸·τ_d`` and Clarabel
stopped at a margin ``t ≈ −λ_max²`` for every ``σ > 0``: ``largest_sigma_modal`` returned
``σ = 0`` (and the σ descent, whose floor moved, took 3756 solves to say so). With
``P̃_j ⪰ I`` and ``τ_d`` free the same cone is well scaled and ``σ`` reaches its closed-form
limit. The attacked joint LMI at ``α`` within ``10⁻³`` of the decay-only rate is numerically
too tight there; it backs off to 1 %, 10 %, 50 %.

References written here: the dense ``2N×2N`` closed loop with the returned ``P`` and the
stored multiplier (the S-lemma bound :func:`test_modal_soundness.ratio_bound`), and a
simulated trajectory.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_modal_soundness import ratio_bound

from platoon_design import GainAttack, PlatoonModel, Topology, design_gains
from platoon_design.simulation import StaticTrigger, simulate
from platoon_design.triggering.modal import largest_sigma_modal, mode_sigma_limit


def _limit(gd):
    lam = np.linalg.eigvalsh(np.asarray(gd.topology.H, dtype=float))
    return float(mode_sigma_limit(np.asarray(gd.K, float), lam, model=gd.model).min())


def _confirm(c, gd):
    H = np.asarray(gd.topology.H, dtype=float)
    # the dense bound at the certificate's own multiplier: an upper bound of V⁺/V
    r = ratio_bound(H, gd.model, c.K, c.P, c.sigma, c.tau_decay)
    assert r <= 1.0 - c.alpha, (r, 1 - c.alpha)
    if c.gamma is not None:
        rg = ratio_bound(H, gd.model, c.Kg, c.P, c.sigma, c.tau_growth)
        assert rg <= 1.0 + c.gamma, (rg, 1 + c.gamma)
    run = simulate(gd.topology, c.K, trigger=StaticTrigger(c.sigma), steps=100, model=gd.model)
    V = run.lyapunov(c.P)
    ok = V[:-1] > 1e-9 * V[0]
    assert np.all(V[1:][ok] <= (1 - c.alpha) * V[:-1][ok] * (1 + 1e-12))


def test_long_bd_platoon_reaches_the_closed_form_sigma():
    gd = design_gains(Topology.bidirectional(200), PlatoonModel.euler_double_integrator())
    c = largest_sigma_modal(gd.topology, gd)
    hi = _limit(gd)
    assert 0.99 * hi <= c.sigma <= hi  # the former margin form: sigma = 0
    assert c.alpha > 0
    _confirm(c, gd)


@pytest.mark.parametrize(("n", "kind"), [(20, "zoh"), (50, "euler")])
def test_attacked_certificate_backs_off_below_a_tight_decay(n, kind):
    model = getattr(PlatoonModel, f"{kind}_double_integrator")()
    gd = design_gains(Topology.bidirectional(n), model)
    c = largest_sigma_modal(gd.topology, gd, attack=GainAttack(attacked_kv=3.25))
    assert c.gamma is not None and c.sigma >= 0.99 * _limit(gd)
    dec = largest_sigma_modal(gd.topology, gd)  # the decay-only rate at the same sigma
    assert c.sigma == dec.sigma
    assert 0.5 * dec.alpha <= c.alpha < dec.alpha
    _confirm(c, gd)
