"""The structured input bound of a long predecessor string (``safety._chain_bounds``) and the
structured route of ``design_string_stable``: against a brute-force numpy iteration of the
dense error system written here, the dense route, and forged certificates."""

from __future__ import annotations

import json

import numpy as np
import pytest

from platoon_design import PlatoonModel, Topology
from platoon_design.errors import InfeasibleDesignError
from platoon_design.safety import _string_search, design_string_stable, error_system
from platoon_design.safety._bounds import block_decay
from platoon_design.safety._chain_bounds import chain_input_bound, is_shift_invariant
from platoon_design.safety._string_design import StringStableDesign

EULER = PlatoonModel(0.2)
K_EULER = [1.9018537611764152, -0.2852778521293969]  # design_string_stable, h 0.5, d 1
LAG = PlatoonModel.actuator_lag(0.1, tau=0.5)
K_LAG = [5.638844738157037, 3.0390740005250585, -0.917227304705833]  # h 0.6, d 1


def pf(model, K, n, h):
    return error_system(
        Topology.predecessor_following(n), model, K, headway=h, feedforward="predecessor",
        delay_steps=1,
    )  # fmt: skip


def brute(s, steps):
    """Written here: max_t ‖c_i A^t‖₂ and Σ_t |c_i A^t B| + |D_i| by dense iteration."""
    R = s.Cu.copy()
    beta = np.zeros(s.n)
    l1 = np.abs(s.Du).astype(float)
    for _ in range(steps):
        beta = np.maximum(beta, np.linalg.norm(R, axis=1))
        l1 += np.abs(R @ s.B[:, 0])
        R = R @ s.A
    return beta, l1, np.abs(R).max()


@pytest.mark.parametrize("model, K, n, h", [(EULER, K_EULER, 25, 0.5), (LAG, K_LAG, 12, 0.6)])
def test_chain_bound_is_never_below_the_brute_force_sup_and_l1_is_tight(model, K, n, h):
    s = pf(model, K, n, h)
    assert is_shift_invariant(s)
    rate, weight, vehicle, shared = block_decay(s)
    r0, wbar = 0.7, 1.3
    bound, beta, l1, steps = chain_input_bound(
        s, rate, weight, vehicle, shared, initial_radius=r0, leader_accel=wbar
    )
    ref_beta, ref_l1, rest = brute(s, 6000)
    assert rest < 1e-12  # the brute-force sums are complete
    assert steps % 1000 == 0 and steps >= 1000  # whole chunks, stopped by the tail test
    assert np.all(beta >= ref_beta * (1 - 1e-12))
    assert np.all(l1 >= ref_l1 * (1 - 1e-12))
    np.testing.assert_allclose(l1, ref_l1, rtol=1e-5)
    np.testing.assert_allclose(bound, beta * r0 + l1 * wbar, rtol=1e-14)
    # the price of splitting the sup over the source vehicles (Cauchy–Schwarz): each term
    # g_j = sup_t ‖c_j A^t E_1‖ is at most the true sup of follower j, so
    # β_i² ≤ Σ_{j≤i} β_true_j² + β_true_i² (up to the tails, below 1e-6 of the bound)
    assert np.all(beta**2 <= (np.cumsum(ref_beta**2) + ref_beta**2) * (1 + 1e-5))
    assert beta[0] <= ref_beta[0] * np.sqrt(2) * (1 + 1e-5)


def test_shift_invariance_is_detected_only_for_predecessor_strings():
    assert is_shift_invariant(pf(EULER, K_EULER, 6, 0.5))
    assert is_shift_invariant(pf(LAG, K_LAG, 6, 0.6))
    for family in ("predecessor_leader_following", "two_predecessor_following"):
        s = error_system(
            getattr(Topology, family)(6), LAG, K_LAG, headway=0.6, feedforward="predecessor",
            delay_steps=1,
        )  # fmt: skip
        assert not is_shift_invariant(s)


@pytest.fixture(scope="module")
def structured():
    old = _string_search._DENSE_STATES
    _string_search._DENSE_STATES = 0
    try:
        d = design_string_stable(
            Topology.predecessor_following(20), EULER, headway=0.5, delay_steps=1, K0=K_EULER,
            maxfev=20,
        )  # fmt: skip
    finally:
        _string_search._DENSE_STATES = old
    return d


def test_structured_route_is_certified_and_not_below_the_dense_truth(structured):
    d = structured
    assert d.lyapunov is None and d.decay_weight is not None
    assert d.decay_blocks.shape == (20, 3, 3)
    s = pf(EULER, d.K, 20, 0.5)
    # the decay certificate in dense numpy (rescaled state y = S X, as written here)
    k = s.n * s.n_vehicle
    pos = np.r_[np.repeat(np.arange(1, s.n + 1), s.n_vehicle), np.zeros(s.n_states - k)]
    S = d.decay_weight**pos
    At = S[:, None] * s.A / S[None, :]
    import scipy.linalg as sla

    Pt = sla.block_diag(*d.decay_blocks, d.decay_shared)
    assert np.linalg.eigvalsh(Pt).min() > 0
    assert np.linalg.eigvalsh(At.T @ Pt @ At - d.decay**2 * Pt).max() < 0
    # the certified |u| bound is above the true sup of the worst initial error and leader
    beta, l1, rest = brute(s, 6000)
    assert rest < 1e-12
    assert np.all(d.input_bounds >= (beta + l1) * (1 - 1e-9))
    # the dense route at the same K: the structured bound is looser further down the string
    # (Cauchy–Schwarz over the source vehicles; measured 1.26x at follower 20) and tighter
    # only by the tails (the dense rate is the worse one)
    dense = design_string_stable(
        Topology.predecessor_following(20), EULER, headway=0.5, delay_steps=1, K0=d.K, maxfev=10
    )
    assert dense.lyapunov is not None
    np.testing.assert_allclose(dense.K, d.K)
    ratio = d.input_bounds / dense.input_bounds
    assert ratio.min() >= 1 - 1e-4 and ratio.max() <= 1.3


def test_structured_design_round_trip_and_forgeries(structured):
    d = structured
    data = json.loads(json.dumps(d.to_dict()))
    back = StringStableDesign.from_dict(data)
    assert repr(back) == repr(d)
    np.testing.assert_array_equal(back.decay_blocks, d.decay_blocks)
    for key, value in (
        ("input_bounds", (np.asarray(d.input_bounds) * 0.5).tolist()),
        ("decay", d.decay * 0.9),
        ("decay_blocks", (-np.asarray(d.decay_blocks)).tolist()),
        ("decay_weight", None),
        ("lyapunov", np.eye(d.decay_blocks.shape[0] * 3).tolist()),
    ):
        with pytest.raises(InfeasibleDesignError):
            StringStableDesign.from_dict({**data, key: value})
