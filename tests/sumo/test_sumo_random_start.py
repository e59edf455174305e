"""A random start is one SUMO can run: no collision before an attack for N != 6 (issue 23).

``random_initial_state`` keeps the vehicles in order at least a vehicle length apart, and
``simulate_sumo`` refuses a start that is not; a designed platoon from such a start reaches
consensus without a collision when nothing attacks it. The reference: SUMO's own collision
report (``SumoResult.collisions``) and the minimum bumper gap it measured.
"""

from __future__ import annotations

import pytest

from platoon_design import Topology, design_gains
from platoon_design.simulation import StaticTrigger, random_initial_state
from platoon_design.sumo import simulate_sumo


@pytest.mark.parametrize("n", [8, 20])
def test_random_starts_do_not_collide_without_an_attack(n):
    gd = design_gains(Topology.bidirectional(n))
    for seed in range(2):
        x0 = random_initial_state(n, seed)
        res = simulate_sumo(gd, trigger=StaticTrigger(1e-4), steps=150, initial_state=x0)
        assert not res.collided, (n, seed, res.collisions[:3])
        assert res.min_gap > 0.0


def test_an_overlapping_start_is_refused():
    x0 = random_initial_state(8, 0)
    x0[3, 0] = x0[2, 0] + 1.0  # follower 3 ahead of follower 2
    gd = design_gains(Topology.bidirectional(8))
    with pytest.raises(ValueError, match="platoon order"):
        simulate_sumo(gd, trigger=StaticTrigger(1e-4), steps=5, initial_state=x0)
