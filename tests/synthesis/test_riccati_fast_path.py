"""The warm Riccati route's unchecked helpers give the checked functions' numbers bit for bit
(issue 16.10: argument checks and repeated validation are skipped inside the design, never the
certificate re-check)."""

from __future__ import annotations

import numpy as np
import pytest

from platoon_design import PlatoonModel, Topology, certified_decay, design_gains, lmi
from platoon_design.gains import mare as mare_mod
from platoon_design.gains import synthesis
from platoon_design.gains.mare import mare_closed_form, mare_residual

CASES = [
    (Topology.bidirectional(1), PlatoonModel()),
    (Topology.bidirectional(6), PlatoonModel()),
    (Topology.bidirectional(10), PlatoonModel(0.1)),
    (
        Topology.from_edges(6, [(i, j) for i in range(7) for j in range(i + 1, min(i + 3, 6) + 1)]),
        PlatoonModel(),
    ),
]


@pytest.mark.parametrize("W", [None, 2.5, [[2.0, 0.3], [0.3, 1.0]]])
@pytest.mark.parametrize(("topo", "model"), CASES)
def test_design_numbers_equal_the_checked_functions(topo, model, W):
    d = design_gains(topo, model, W=W)
    Wm = mare_mod._as_W(W)
    ends = (topo.lambda_min, topo.lambda_max)
    assert d.decay_rate == certified_decay(topo, model, d.K, d.P)
    assert d.decay_rate == synthesis._paper_decay(model, d.K, d.P, ends)
    assert d.margins["mare_residual"] == mare_residual(model, d.xi, W, d.P)
    P_cf = mare_closed_form(model, d.xi, W)
    assert np.array_equal(mare_mod._closed_form(model.sampling_time, d.xi, Wm), P_cf)
    assert np.array_equal(d.P, P_cf)  # P is the closed form (the SDP: verify="sdp")
    assert "sdp_vs_closed_form" not in d.margins
    # the certificate is re-checked: every margin of the decay LMI is present and >= -1e-9
    lmi_margins = [v for k, v in d.margins.items() if k.startswith("decay_lmi_")]
    assert len(lmi_margins) == 2 and min(lmi_margins) >= -1e-9
    # and independently of the package: (A - λBK)ᵀP(A - λBK) ⪯ (1 - α)P at both ends
    A, B = model.A, model.B
    for lam in ends:
        F = A - lam * B @ d.K
        gap = (1 - d.decay_rate * (1 - 1e-6)) * d.P - F.T @ d.P @ F
        assert lmi.min_eig(gap) >= -1e-9 * np.linalg.norm(d.P, 2)


def test_mare_parameters_hold_the_values_set():
    """``_set_value`` skips cvxpy's projection only where it is the identity."""
    C0 = mare_mod._mare_problem(2, 1)[3]
    X = np.arange(9.0).reshape(3, 3)
    mare_mod._set_value(C0, X)
    assert np.array_equal(C0.value, X)
    with pytest.raises(ValueError):
        mare_mod._set_value(C0, np.ones((2, 2)))  # wrong shape: cvxpy's own check runs
    with pytest.raises(ValueError):
        mare_mod._set_value(C0, np.full((3, 3), np.nan))
