"""Mode-dependent trigger certificates (platoon_design.triggering.modal).

References used here, all independent of the module's own search:
* a per-block 4×4 LMI written out in this file with cvxpy (no frequency domain);
* the full 4N×4N inequality rebuilt with np.kron in vehicle coordinates;
* admissible (δ, e) pairs under the per-vehicle rule and simulated trajectories;
* a third party's figures for the paper's K on BD (issue 13): σ ≈ 1.7e-4,
  α ≈ 0.0152 at σ = 1e-5, α ≈ 0.0048 at σ = 1e-4 (tolerance: half a unit of the last digit).
"""

from __future__ import annotations

import json
import math

import cvxpy as cp
import numpy as np
import pytest

from platoon_design import GainAttack, Topology, design_gains
from platoon_design.attacks import AttackSequence
from platoon_design.errors import InfeasibleDesignError
from platoon_design.simulation import StaticTrigger, simulate
from platoon_design.triggering import largest_sigma
from platoon_design.triggering.modal import (
    ModalCertificate,
    ModalDynamicCertificate,
    certify_modal,
    dynamic_certificate,
    largest_sigma_modal,
    lifted_sigma_limit,
    modal_sigma,
    mode_decay_limit,
    mode_sigma_limit,
    recheck_modal,
)

SWITCHED = [(0, 1), (0, 2), (0, 3), (1, 4), (2, 5), (3, 6)]


@pytest.fixture(scope="module")
def paper():
    return design_gains(Topology.bidirectional(6), xi=0.98**0.5)


def block_feasible(model, K, lam, sigma, alpha=0.0) -> bool:
    """The 4×4 block LMI with τ = 1 at one eigenvalue, written independently."""
    A, B = model.A, model.B
    K = np.asarray(K, dtype=float).reshape(1, 2)
    s = math.sqrt(sigma)
    P = cp.Variable((2, 2), symmetric=True)
    t = cp.Variable()
    F = np.hstack([A - lam * B @ K, -s * lam * B @ K])  # e = √σ ẽ
    Q = lam * np.hstack([np.eye(2), s * np.eye(2)])
    E = np.hstack([np.zeros((2, 2)), np.eye(2)])
    Z = np.zeros((2, 2))
    M = F.T @ P @ F - (1 - alpha) * cp.bmat([[P, Z], [Z, Z]]) + Q.T @ Q - E.T @ E
    prob = cp.Problem(cp.Maximize(t), [0.5 * (M + M.T) << -t * np.eye(4), P >> 0, t <= 1])
    prob.solve(solver="CLARABEL")
    return prob.status == "optimal" and t.value > 1e-9


def test_closed_form_matches_the_block_lmi(paper):
    lam = np.sort(paper.topology.eigenvalues)
    s = mode_sigma_limit(paper, lam)
    for j in (0, 3, 5):
        assert block_feasible(paper.model, paper.K, lam[j], 0.98 * s[j])
        assert not block_feasible(paper.model, paper.K, lam[j], 1.02 * s[j])


def test_decay_closed_form_matches_the_block_lmi(paper):
    lam = np.sort(paper.topology.eigenvalues)
    a = mode_decay_limit(paper, lam, sigma=1e-4)
    j = int(np.argmin(a))
    assert block_feasible(paper.model, paper.K, lam[j], 1e-4, 0.99 * a[j])
    assert not block_feasible(paper.model, paper.K, lam[j], 1e-4, 1.01 * a[j])


def test_issue_figures_for_the_paper_gain(paper):
    sig, lam_b = modal_sigma(paper, paper.topology)
    assert 1.65e-4 <= sig < 1.75e-4
    assert lam_b == pytest.approx(paper.topology.lambda_max)
    for sigma, ref in ((1e-5, 0.0152), (1e-4, 0.0048)):
        c = certify_modal(paper.topology, paper, sigma=sigma)
        assert abs(c.alpha - ref) <= 5e-5
        # the structured form V = δᵀ(I⊗P)δ certifies no decay at all there
    assert largest_sigma(paper, multipliers="aggregated") < 1e-5


def test_modal_beats_the_structured_form_and_obeys_the_spectral_limit(paper):
    c0 = certify_modal(paper.topology, paper, sigma=0.0, attack=GainAttack())
    rho = max(
        np.abs(np.linalg.eigvals(paper.model.A - lam * paper.model.B @ paper.K)).max()
        for lam in paper.topology.eigenvalues
    )
    assert c0.alpha <= 1 - rho**2 + 1e-12
    assert c0.alpha == pytest.approx(1 - rho**2, rel=1e-3)


def test_recheck_on_the_full_closed_loop_and_able_to_fail(paper):
    c = certify_modal(
        paper.topology, paper, sigma=1e-4, attack=GainAttack(), objective="max_budget"
    )
    r = recheck_modal(c, paper.topology, samples=4000, rng=0)
    assert r["kron_decay_max_eig"] < 0 and r["kron_growth_max_eig"] < 0
    assert r["sampled_decay_ratio"] <= r["one_minus_alpha"] * (1 + 1e-9)
    assert r["sampled_growth_ratio"] <= r["one_plus_gamma"] * (1 + 1e-9)
    # the check can fail: 1 % more decay is refuted by the same matrix test
    d = c.to_dict()
    d["alpha"] = 1.01 * c.alpha
    bad = recheck_modal(ModalCertificate.from_dict(d), paper.topology, samples=10, rng=0)
    assert bad["kron_decay_max_eig"] > 0
    d = c.to_dict()
    d["gamma"] = 0.99 * c.gamma
    bad = recheck_modal(ModalCertificate.from_dict(d), paper.topology, samples=10, rng=0)
    assert bad["kron_growth_max_eig"] > 0


def test_along_simulated_trajectories():
    top = Topology.from_edges(6, SWITCHED)
    K = np.array([[0.267, 1.369]])
    c = certify_modal(top, K, sigma=2e-3, attack=GainAttack(), objective="max_budget")
    ref = AttackSequence.reference()
    run = simulate(top, K, trigger=StaticTrigger(c.sigma), attack=(ref, GainAttack()), steps=500)
    V = run.lyapunov(c.P)
    ratio = V[1:] / V[:-1]
    att = ref.mask[:500]
    assert ratio[~att].max() <= 1 - c.alpha + 1e-9
    assert ratio[att].max() <= 1 + c.gamma + 1e-9
    assert c.budget > 0.12  # the reference attack's long-run fraction is certified


def test_sigma_star_is_monotone_on_a_grid_of_lambda_for_these_gains():
    """Not assumed by the code (every eigenvalue is evaluated); recorded as a measurement."""
    lam = np.linspace(0.02, 5.0, 300)
    for K in ([[0.126, 2.525]], [[0.267, 1.369]], [[1.0, 2.0]], [[3.0, 1.0]]):
        s = mode_sigma_limit(np.array(K), lam)
        pos = s[s > 0]
        d = np.diff(pos)
        assert np.all(d <= 0) or np.all(d >= 0)


def test_lifted_two_step_certifies_no_more_than_one_step_here(paper):
    one = float(mode_sigma_limit(paper, paper.topology.eigenvalues).min())
    l1 = lifted_sigma_limit(paper.topology, paper, steps=1, rtol=1e-2)
    l2 = lifted_sigma_limit(paper.topology, paper, steps=2, rtol=1e-2)
    assert l1 == pytest.approx(one, rel=2e-2)
    assert l2 >= l1 * (1 - 2e-2)
    assert l2 <= one * 1.02


def test_largest_sigma_with_a_budget_and_monotone(paper):
    top = Topology.from_edges(6, SWITCHED)
    K = np.array([[0.267, 1.369]])
    c = largest_sigma_modal(top, K, attack=GainAttack(), required_budget=0.12)
    assert c.budget > 0.12 and c.sigma > 0
    with pytest.raises(InfeasibleDesignError):
        certify_modal(top, K, sigma=1.5 * float(mode_sigma_limit(K, top.eigenvalues).min()))
    with pytest.raises(InfeasibleDesignError, match="required budget"):
        largest_sigma_modal(paper.topology, paper, attack=GainAttack(), required_budget=0.12)


def test_bad_input(paper):
    with pytest.raises(ValueError, match="sigma"):
        certify_modal(paper.topology, paper, sigma=-1.0)
    with pytest.raises(ValueError, match="every follower"):
        certify_modal(paper.topology, paper, sigma=0.0, attack=GainAttack(targets=[1, 2]))
    with pytest.raises(ValueError, match="K must"):
        mode_sigma_limit([1.0, 2.0, 3.0], [1.0])


def test_json_round_trip(paper):
    c = certify_modal(paper.topology, paper, sigma=1e-5, attack=GainAttack())
    c2 = ModalCertificate.from_dict(json.loads(json.dumps(c.to_dict())))
    assert c2 == c
    assert "ModalCertificate(sigma=1e-05" in repr(c)


def test_dynamic_rule_certificate_along_trajectories():
    top = Topology.from_edges(6, SWITCHED)
    K = np.array([[0.267, 1.369]])
    c = certify_modal(top, K, sigma=2e-3, attack=GainAttack(), objective="max_budget")
    d = dynamic_certificate(c, rho=max(c.alpha, 0.01), vartheta=0.2, theta=50.0)
    assert d.alpha == pytest.approx(c.alpha)
    assert d.gamma >= c.gamma - 1e-12  # the μ term can only add growth
    ref = AttackSequence.reference()
    run = simulate(top, K, trigger=d.trigger(1.0), attack=(ref, GainAttack()), steps=500)
    V = run.lyapunov(d.P) + run.mu.sum(axis=1)
    ratio = V[1:] / V[:-1]
    att = ref.mask[:500]
    assert ratio[~att].max() <= 1 - d.alpha + 1e-9
    assert ratio[att].max() <= 1 + d.gamma + 1e-9
    assert ModalDynamicCertificate.from_dict(json.loads(json.dumps(d.to_dict()))) == d
    with pytest.raises(ValueError, match="theta"):
        dynamic_certificate(c, rho=0.5, vartheta=0.4, theta=0.5)
    with pytest.raises(ValueError, match="sigma > 0"):
        dynamic_certificate(certify_modal(top, K, sigma=0.0), rho=0.1, vartheta=0.2, theta=50.0)
