"""Random initial states put the vehicles in order, at least a vehicle length apart (issue 23)."""

from __future__ import annotations

import numpy as np
import pytest

from platoon_design.simulation import random_initial_state


@pytest.mark.parametrize("n", [2, 8, 20, 100])
def test_thousand_draws_in_order_with_a_vehicle_length(n):
    x = random_initial_state(n, n, scenarios=1000)
    gaps = x[:, :-1, 0] - x[:, 1:, 0]  # predecessor minus follower, front to front
    assert gaps.min() >= 4.0
    # the draws still spread: not a fixed formation
    assert np.ptp(gaps) > 10.0
    assert np.all(np.abs(x[:, 1:, 0] + 20.0 * np.arange(1, n + 1)) <= 8.0 + 1e-12)


def test_min_gap_and_spacing_are_checked():
    x = random_initial_state(5, 0, scenarios=200, spacing=6.0, min_gap=5.0)
    assert (x[:, :-1, 0] - x[:, 1:, 0]).min() >= 5.0
    with pytest.raises(ValueError, match="spacing must be >= min_gap"):
        random_initial_state(5, 0, spacing=3.0)
    with pytest.raises(ValueError, match="min_gap"):
        random_initial_state(5, 0, min_gap=-1.0)
