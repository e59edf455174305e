"""The sparse route of the impulse-response ℓ1 norms of a long string (``_freq.impulse_l1``)
against a dense impulse sum written here."""

from __future__ import annotations

import numpy as np

from platoon_design import PlatoonModel, Topology
from platoon_design.safety import _freq, error_system


def test_sparse_impulse_l1_matches_a_dense_sum():
    s = error_system(
        Topology.predecessor_following(40), PlatoonModel.actuator_lag(0.1, tau=0.5),
        [1.0, 1.5, 0.0], headway=0.5, feedforward="predecessor", delay_steps=1,
    )  # fmt: skip
    assert s.n_states > 64 and np.count_nonzero(s.A) < 0.1 * s.A.size  # the sparse route
    l1, steps = _freq.impulse_l1(s)
    ref, x = np.zeros(s.n), s.B[:, 0].copy()
    for _ in range(steps + 2000):  # beyond where the route stopped: its tail is negligible
        ref += np.abs(s.C @ x)
        x = s.A @ x
    np.testing.assert_allclose(l1, ref, rtol=1e-8)
    # the truncated sum is the first `steps` terms exactly
    part, x = np.zeros(s.n), s.B[:, 0].copy()
    for _ in range(steps):
        part += np.abs(s.C @ x)
        x = s.A @ x
    np.testing.assert_allclose(l1, part, rtol=1e-12)
