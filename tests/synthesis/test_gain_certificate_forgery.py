"""The gain certificate's numpy re-check rejects forgeries past its stated margin (issue 12).

:func:`~platoon_design.gains.stability.verify_certificate` states: it raises when the smallest
eigenvalue of ``(1 − α)P̃ − M̃ᵀP̃M̃`` (balanced coordinates ``P̃ = DPD``, ``D = diag(P)^(-1/2)``,
relative to ``‖P̃‖``) is below ``−10⁻⁹`` at ``λ_min`` or ``λ_max``. The reference here is
built independently: the exact decay ``α* = 1 − max_λ λ_max(MᵀPM, P)`` by scipy's
generalized symmetric eigensolver, and the margin as ``λ_min(D X D)/‖DPD‖`` with
``X = (1 − α)P − MᵀPM`` formed in the original coordinates (a congruence, no ``M̃``).
Forged rates and matrices whose reference margin is past ``−10⁻⁹`` must be refused; genuine
ones accepted; on a grid of rates across ``α*`` the re-check refuses exactly where the
reference says so.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from platoon_design import InfeasibleDesignError, PlatoonModel, Topology, design_gains
from platoon_design.gains.stability import verify_certificate

MARGIN = 1e-9  # the margin verify_certificate states


@pytest.fixture(scope="module")
def case():
    topo = Topology.bidirectional(6)
    model = PlatoonModel(0.2)
    return topo, model, design_gains(topo, xi=0.98**0.5)


def _maps(topo, model, K):
    return [model.A - lam * model.B @ K for lam in (topo.lambda_min, topo.lambda_max)]


def exact_decay(topo, model, K, P) -> float:
    worst = max(sla.eigh(M.T @ P @ M, P, eigvals_only=True)[-1] for M in _maps(topo, model, K))
    return 1.0 - float(worst)


def ref_margin(topo, model, K, P, alpha) -> float:
    D = np.diag(1.0 / np.sqrt(np.diag(P)))
    nP = np.linalg.norm(D @ P @ D, 2)
    out = []
    for M in _maps(topo, model, K):
        X = (1.0 - alpha) * P - M.T @ P @ M
        out.append(np.linalg.eigvalsh(D @ (0.5 * (X + X.T)) @ D)[0] / nP)
    return float(min(out))


def test_the_design_claims_no_more_than_the_exact_decay(case):
    topo, model, gd = case
    a_star = exact_decay(topo, model, gd.K, gd.P)
    assert 0 < gd.decay_rate <= a_star + 1e-12
    assert ref_margin(topo, model, gd.K, gd.P, gd.decay_rate) >= -MARGIN


def test_genuine_certificate_passes_with_the_reference_margins(case):
    topo, model, gd = case
    a = exact_decay(topo, model, gd.K, gd.P) * (1 - 1e-6)
    out = verify_certificate(topo, model, gd.K, gd.P, a)
    ref = ref_margin(topo, model, gd.K, gd.P, a)
    assert ref > 0
    assert min(out.values()) == pytest.approx(ref, abs=1e-12)


@pytest.mark.parametrize("factor", [1 + 1e-4, 1 + 1e-3, 1.5])
def test_forged_alpha_is_refused(case, factor):
    topo, model, gd = case
    a = exact_decay(topo, model, gd.K, gd.P) * factor
    assert ref_margin(topo, model, gd.K, gd.P, a) < -10 * MARGIN  # past the stated margin
    with pytest.raises(InfeasibleDesignError, match="certificate check failed"):
        verify_certificate(topo, model, gd.K, gd.P, a)


def test_forged_alpha_half_is_refused(case):
    topo, model, gd = case
    with pytest.raises(InfeasibleDesignError, match="certificate check failed"):
        verify_certificate(topo, model, gd.K, gd.P, 0.5)


def _rotate(P, angle):
    R = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    return R @ P @ R.T


@pytest.mark.parametrize(
    "forge",
    [
        lambda P: _rotate(P, 0.01),
        lambda P: P + np.diag([0.05 * P[0, 0], 0.0]),
        lambda P: P * np.array([[1.0, 1.01], [1.01, 1.0]]),
    ],
    ids=["rotated", "p11 +5%", "off-diagonal +1%"],
)
def test_forged_P_is_refused(case, forge):
    topo, model, gd = case
    P = forge(gd.P)
    assert np.linalg.eigvalsh(P)[0] > 0
    assert ref_margin(topo, model, gd.K, P, gd.decay_rate) < -10 * MARGIN
    with pytest.raises(InfeasibleDesignError, match="certificate check failed"):
        verify_certificate(topo, model, gd.K, P, gd.decay_rate)


def test_indefinite_P_is_refused(case):
    topo, model, gd = case
    P = gd.P - (np.linalg.eigvalsh(gd.P)[0] + 1.0) * np.eye(2)
    with pytest.raises(InfeasibleDesignError, match="positive definite"):
        verify_certificate(topo, model, gd.K, P, gd.decay_rate)


def test_refuses_exactly_where_the_reference_margin_is_past_the_stated_one(case):
    topo, model, gd = case
    a_star = exact_decay(topo, model, gd.K, gd.P)
    checked = 0
    for rel in np.concatenate([-np.logspace(-3, -9, 7), [0.0], np.logspace(-9, -2, 8)]):
        a = a_star * (1 + rel)
        ref = ref_margin(topo, model, gd.K, gd.P, a)
        if abs(ref + MARGIN) < 1e-11:  # at the margin itself: rounding decides
            continue
        checked += 1
        if ref < -MARGIN:
            with pytest.raises(InfeasibleDesignError):
                verify_certificate(topo, model, gd.K, gd.P, a)
        else:
            verify_certificate(topo, model, gd.K, gd.P, a)
    assert checked >= 14
