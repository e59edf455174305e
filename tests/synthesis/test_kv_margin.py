"""Issue 16.9: the actual k_v margin of a design, and designs that guarantee one."""

from __future__ import annotations

import numpy as np
import pytest

from platoon_design import PlatoonModel, Topology, design_gains
from platoon_design.gains.synthesis import verify_certificate


def rho(topology, model, K, g=0.0):
    K = np.array(K, dtype=float)
    K[:, 1] += g
    J = np.kron(np.eye(topology.n), model.A) - np.kron(topology.H, model.B @ K)
    return float(np.abs(np.linalg.eigvals(J)).max())


def test_reported_margin_is_lemma1_distance():
    t, m = Topology.bidirectional(6), PlatoonModel(0.2)
    d = design_gains(t)
    T = m.sampling_time
    assert d.kv_margin == pytest.approx(2 / (T * t.lambda_max) + T * d.kp / 2 - d.kv, rel=1e-12)
    # tight: stable just below the edge, unstable just above (dense eigenvalues)
    assert rho(t, m, d.K, d.kv_margin * (1 - 1e-6)) < 1 < rho(t, m, d.K, d.kv_margin * (1 + 1e-6))


@pytest.mark.parametrize("margin", [0.1, 0.3])
def test_requested_margin_is_certified(margin):
    t, m = Topology.bidirectional(6), PlatoonModel(0.2)
    d = design_gains(t, method="lmi", kv_margin=margin)
    assert d.kv_margin >= margin and d.attack_margin == margin
    # the same P certifies the decay rate at k_v + margin (numpy re-check), so it is stable
    verify_certificate(t, m, d.K, d.P, d.decay_rate * (1 - 1e-9), gain_offsets=(0.0, margin))
    assert rho(t, m, d.K, margin) < 1


def test_kv_margin_for_directed_lag_model():
    t, m = Topology.predecessor_following(6), PlatoonModel.actuator_lag(0.2, tau=0.5)
    d = design_gains(t, m, method="lmi", kv_margin=0.5, tol=1e-2)
    assert d.kv_margin >= 0.5 and rho(t, m, d.K, 0.5) < 1


def test_kv_margin_errors():
    t = Topology.bidirectional(6)
    with pytest.raises(ValueError, match="method='lmi'"):
        design_gains(t, kv_margin=0.1)
    with pytest.raises(ValueError, match="kv_margin must be >"):
        design_gains(t, method="lmi", kv_margin=-1.0)
    with pytest.raises(ValueError, match="not both"):
        design_gains(t, method="lmi", kv_margin=0.1, attack_margin=0.2)
