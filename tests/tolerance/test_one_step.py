"""One-step quadratic budgets (tolerance.one_step) against the spectral limit."""

from __future__ import annotations

import math

import pytest

from platoon_design.gains.synthesis import spectral_radius as synth_rho
from platoon_design.tolerance import (
    one_step_budget,
)

from ._reference import KV_ATTACK


def test_one_step_budget_respects_spectral_limit(bd3):
    topo, gd = bd3
    r1, lim = one_step_budget(gd)
    rs = synth_rho(topo, gd.model, gd.K)
    rg = synth_rho(topo, gd.model, gd.K, gain_offset=KV_ATTACK - gd.kv)
    assert lim == pytest.approx(math.log(rs**-2) / (math.log(rs**-2) + math.log(rg**2)))
    assert 0 < r1 <= lim + 1e-12
