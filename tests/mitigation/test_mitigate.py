"""mitigate: Lemma 1's target, the window kept, the paper's Example 2 and the simulator."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from conftest import SWITCHED_EDGES

from platoon_design import (
    AttackSequence,
    GainAttack,
    Topology,
    UnmetTargetError,
    design_gains,
)
from platoon_design.mitigation import (
    BandwidthLimits,
    MitigationResult,
    certificate_interval,
    lemma1_lambda_max_target,
    mitigate,
)

#: the paper's initial states x0..x6
X0 = np.array([[100, 12], [65, 10], [40, 8], [11, 6], [0, 4], [-20, 2], [-25, 0]], dtype=float)


def rho_closed_loop(topology, model, K):
    """Independent reference: spectral radius of the dense 2N×2N matrix I⊗A − H⊗BK."""
    K = np.asarray(K, dtype=float).reshape(1, 2)
    J = np.kron(np.eye(topology.n), model.A) - np.kron(topology.H, model.B @ K)
    return float(np.abs(np.linalg.eigvals(J)).max())


@pytest.fixture(scope="module")
def paper():
    design = design_gains(Topology.bidirectional(6), xi=np.sqrt(0.98))
    return design, mitigate(design, BandwidthLimits(3), attack=GainAttack(attacked_kv=3.25))


def test_paper_example_target_and_topology(paper):
    design, res = paper
    T, kp = design.model.sampling_time, design.kp
    target = 2.0 / (T * (3.25 - T * kp / 2.0))
    assert res.lambda_max_target == pytest.approx(target, rel=1e-12)
    assert abs(target - 3.08889) < 5e-6  # computed; BD (3.7709) is above it
    assert Topology.bidirectional(6).lambda_max > target
    assert res.topology == Topology.from_edges(6, SWITCHED_EDGES)  # the appendix topology
    assert res.lambda_max <= target and res.margin == pytest.approx(target - res.lambda_max)
    assert abs(res.lambda_max - 2.618034) < 5e-7  # notes (6 digits)
    assert abs(res.kv_high - 3.83225) < 5e-6  # notes: the paper's 3.85 is a slip
    assert res.search.proven_optimal
    # attacked and nominal closed loops re-checked against the dense reference
    assert res.attacked_spectral_radius == pytest.approx(
        rho_closed_loop(res.topology, design.model, [kp, 3.25]), abs=1e-9
    )
    # notes: 0.99222 (5 digits); that figure matches K rounded to the paper's 4 digits
    # (ρ = 0.992217); with K from (16) in full precision ρ = 0.992214
    assert abs(res.attacked_spectral_radius - 0.99222) < 1e-5
    assert res.attacked_spectral_radius < 1 and res.nominal_spectral_radius < 1
    assert abs(res.original_attacked_spectral_radius - 1.4433) < 5e-5  # BD at kv = 3.25
    # the (15) window of the design was kept: (1 − ξ)c < λ_i < (1 + ξ)c
    w = res.window
    c, xi = design.xi_window["center"], design.xi
    assert w["rule"] == "(15) consensus window" and w["satisfied"]
    assert w["lambda_min_floor"] == pytest.approx((1 - xi) * c)
    assert w["lambda_max_ceiling"] == pytest.approx((1 + xi) * c)
    ev = res.topology.eigenvalues
    assert np.all((ev > (1 - xi) * c) & (ev < (1 + xi) * c))


def test_simulator_confirms_stability_under_persistent_attack(paper):
    from platoon_design.simulation import PeriodicTrigger, TopologySwitch, simulate

    design, res = paper
    steps = 1500
    attack = (AttackSequence(((200, steps),), steps), GainAttack(attacked_kv=3.25))
    kw = dict(trigger=PeriodicTrigger(), attack=attack, steps=steps, initial_state=X0)
    bd = Topology.bidirectional(6)
    no_switch = simulate(
        bd,
        design,
        **{**kw, "steps": 500, "attack": (AttackSequence(((200, 500),), 500), attack[1])},
    )
    switched = simulate(bd, design, switch=TopologySwitch(215, res.topology), **kw)
    e0, e1 = no_switch.consensus_error, switched.consensus_error
    assert e0[500] > 1e6 * e0[215]  # BD under kv = 3.25 diverges
    assert e1[-1] < 1e-3 * e1[215]  # the switched platoon converges, attack still active
    assert switched.attack_mask[200:].all()
    # the decay over the last 500 steps matches ρ of the attacked closed loop
    rate = (e1[-1] / e1[1000]) ** (1 / 500)
    assert abs(rate - res.attacked_spectral_radius) < 5e-3


def test_target_unmet_reports_best_achievable(paper):
    design, _ = paper
    with pytest.raises(UnmetTargetError, match=r"best achievable λ_max is 3\.770912") as ei:
        mitigate(
            design, BandwidthLimits(1), attack=GainAttack(attacked_kv=3.25)
        )  # range 1: only BD reaches everyone
    assert ei.value.details["proven_optimal"] is True
    assert ei.value.details["best_lambda_max"] == pytest.approx(3.7709121, abs=5e-8)


def test_strong_attack_needs_the_star(paper):
    design, _ = paper
    target = lemma1_lambda_max_target(design.kp, 10.0, 0.2)
    assert 1.0 < target < 1.1
    res = mitigate(
        design, BandwidthLimits(6), attack=GainAttack(attacked_kv=10.0), keep_consensus_window=False
    )
    assert res.topology == Topology.from_edges(6, [(0, i) for i in range(1, 7)])
    assert res.lambda_max == pytest.approx(1.0) and res.stable_under_attack
    with pytest.raises(UnmetTargetError, match="lower bound"):
        mitigate(
            design,
            BandwidthLimits(3),
            attack=GainAttack(attacked_kv=10.0),
            keep_consensus_window=False,
        )


def test_lemma1_lower_end_cannot_be_fixed_by_a_topology(paper):
    design, _ = paper
    with pytest.raises(UnmetTargetError, match="lower end"):
        mitigate(
            design,
            BandwidthLimits(3),
            attack=GainAttack(attacked_kv=0.5 * design.model.sampling_time * design.kp),
        )


def test_unreachable_window_is_an_unmet_target():
    design = design_gains(Topology.bidirectional_leader(6))
    floor = (1 - design.xi) * design.xi_window["center"]
    dense = Topology.from_edges(6, BandwidthLimits(3).candidate_links(6))
    assert dense.lambda_min < floor  # no range-3 topology keeps this design's window
    kv = design.attack_threshold_kv + 0.2
    with pytest.raises(UnmetTargetError, match="keep_consensus_window=False"):
        mitigate(design, BandwidthLimits(3), attack=GainAttack(attacked_kv=kv))
    res = mitigate(
        design, BandwidthLimits(3), attack=GainAttack(attacked_kv=kv), keep_consensus_window=False
    )
    assert res.window["rule"] == "lemma1" and res.stable_under_attack
    # Lemma 1 only: the design's own certificate is not kept on the new topology
    assert res.window["certified_decay_nominal"] < 0


def test_lmi_design_keeps_its_certificate():
    design = design_gains(Topology.bidirectional(6), method="lmi")
    lo, hi = certificate_interval(design)
    A, B, K, P = design.model.A, design.model.B, design.K, design.P
    L = np.linalg.cholesky(P)
    Li = np.linalg.inv(L)

    def g(lam):
        M = A - lam * B @ K
        return np.linalg.eigvalsh(Li @ M.T @ P @ M @ Li.T)[-1]

    assert g(lo * (1 + 1e-6)) < 1 <= g(lo * (1 - 1e-3))
    assert g(hi * (1 - 1e-6)) < 1 <= g(hi * (1 + 1e-3))
    assert lo < design.topology.lambda_min and design.topology.lambda_max < hi
    res = mitigate(design, BandwidthLimits(3), attack=GainAttack(attacked_kv=3.25))
    assert res.window["rule"] == "design certificate" and res.window["satisfied"]
    assert res.window["certified_decay_nominal"] > 0
    assert lo < res.lambda_min and res.lambda_max < hi


def test_result_round_trip_and_repr(paper):
    _, res = paper
    back = MitigationResult.from_dict(json.loads(json.dumps(res.to_dict())))
    assert back.to_dict() == res.to_dict()
    assert back.topology == res.topology
    assert "margin=" in repr(res) and "proven_optimal=True" in repr(res)


def test_bad_arguments(paper):
    design, _ = paper
    with pytest.raises(TypeError, match="gain_design"):
        mitigate("K", BandwidthLimits(3), attack=GainAttack(attacked_kv=3.25))
    with pytest.raises(ValueError, match="attacked_kv"):
        mitigate(design, BandwidthLimits(3), attack=GainAttack(attacked_kv=math.nan))
    with pytest.raises(TypeError, match="keep_consensus_window"):
        mitigate(
            design,
            BandwidthLimits(3),
            attack=GainAttack(attacked_kv=3.25),
            keep_consensus_window="yes",
        )
    with pytest.raises(TypeError, match="limits"):
        mitigate(design, limits=3, attack=GainAttack(attacked_kv=3.25))
    with pytest.raises(TypeError):
        mitigate(
            design, BandwidthLimits(3), attack=GainAttack(attacked_kv=3.25), keep_window=True
        )  # misspelt option
