"""The reproduction's "chaotic" claim is measured, and the measurement can tell chaos from none."""

from __future__ import annotations

from platoon_design.paper import simulation as sim


def test_counts_move_under_nanometre_perturbations():
    spread = sim.sensitivity("static", runs=4)
    lo, hi = spread["average"]
    assert hi - lo >= 1.0  # a 1e-9 m change of the start moves the average by whole broadcasts


def test_periodic_reference_does_not_move():
    # With σ = 0 every step broadcasts: the same ensemble shows no spread at all, so the
    # spread above is the trigger's doing, not the harness's.
    saved = sim.SIGMA
    try:
        sim.SIGMA = 0.0
        spread = sim.sensitivity("static", runs=3)
    finally:
        sim.SIGMA = saved
    assert spread["average"][0] == spread["average"][1] == 499.0
