"""The gain certificate's re-check at the tiny decay rates of long platoons (issue 20.1).

At BD(20000) the Riccati design certifies ``α ≈ 2.3e-9``. A fixed rounding allowance of
``1e-9`` (relative to ``‖P̃‖``) accepted a claimed rate 1.5× the true one there, and the
floating-point margin alone accepts 1.001×; the exact rational re-check of the stored floats
refuses both, also when the design is read from JSON.
"""

from __future__ import annotations

import pytest

from platoon_design import GainDesign, Topology, design_gains
from platoon_design.errors import InfeasibleDesignError, SerializationError
from platoon_design.gains._exact import rational_decay
from platoon_design.gains.stability import verify_certificate


@pytest.fixture(scope="module")
def long_bd():
    topo = Topology.bidirectional(20000)
    return topo, design_gains(topo)


def test_the_design_holds_and_its_rate_is_the_exact_one(long_bd):
    topo, d = long_bd
    assert d.decay_rate < 1e-6  # the exact route applies
    exact = rational_decay(d.model, d.K, d.P, (topo.lambda_min, topo.lambda_max))
    assert d.decay_rate <= exact
    verify_certificate(topo, d.model, d.K, d.P, d.decay_rate)


@pytest.mark.parametrize("factor", [1.001, 1.5, 10.0])
def test_an_overstated_tiny_rate_is_refused(long_bd, factor):
    topo, d = long_bd
    with pytest.raises(InfeasibleDesignError, match="certificate check failed"):
        verify_certificate(topo, d.model, d.K, d.P, factor * d.decay_rate)


def test_an_overstated_tiny_rate_is_refused_from_json(long_bd):
    _, d = long_bd
    data = d.to_dict()
    GainDesign.from_dict(data)  # the genuine record loads
    data["decay_rate"] = 1.001 * d.decay_rate
    with pytest.raises((SerializationError, InfeasibleDesignError)):
        GainDesign.from_dict(data)
