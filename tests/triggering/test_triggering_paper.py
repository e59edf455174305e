"""The paper's triggering design, re-derived independently from dense 2N×2N matrices.

The published values (α̃ = 0.0782, γ̃ = 0.3414, 0.1864, Γ̃ = 0.0750, 0.1801) are quoted as
references only to show that (21)–(27) and (58)–(64) do not produce them.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from platoon_design import GainAttack, Topology, design_gains
from platoon_design.triggering import PAPER_CAVEAT, PAPER_FLAWS, design_triggering, paper_figures
from platoon_design.triggering.paper import (
    alpha_tilde,
    beta_for_max_sigma,
    dynamic_conditions,
    gamma_tilde,
    s_values,
    threshold,
)

ATTACK = GainAttack()
PUBLISHED = {
    "alpha": 0.0782,
    "gamma": 0.3414,
    "ratio25": 0.1864,
    "Gamma": 0.0750,
    "ratio64": 0.1801,
}


def dense_s(gd, W1, K=None, mask=None):
    """(22)-(24) straight from the definitions with np.kron (N small)."""
    top, m = gd.topology, gd.model
    n, H, P, A, B = top.n, top.H, gd.P, m.A, m.B
    Kn = gd.K
    K = Kn if K is None else K
    mask = np.ones(n, bool) if mask is None else mask
    IBK = np.zeros((2 * n, 2 * n))
    for i in range(n):
        IBK[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = B @ (K if mask[i] else Kn)
    HBK = IBK @ np.kron(H, np.eye(2))  # = H⊗BK when every follower uses the same gain
    Pb = np.kron(np.eye(n), P)
    Hi = np.linalg.inv(H)
    s1 = W1 * np.linalg.eigvalsh(np.kron(Hi @ Hi, np.eye(2)))[0]
    X = IBK.T @ Pb @ (np.kron(np.eye(n), A) - HBK) - np.kron(Hi, W1 * np.eye(2))
    s2 = np.linalg.svd(X, compute_uv=False)[0]
    Y = HBK.T @ Pb @ (np.kron(np.eye(n), 2 * A) - HBK)
    s3 = np.linalg.eigvalsh(0.5 * (Y + Y.T))[-1] - W1
    return s1, s2, s3, X


@pytest.fixture(scope="module")
def gd(paper_design):
    return paper_design


@pytest.mark.parametrize("W1", [1e-3, 0.3, 0.5, 0.9, 0.999])
def test_s_values_match_dense_definitions(gd, W1):
    s1, s2, s3, X = dense_s(gd, W1)
    got = s_values(gd, W1)
    np.testing.assert_allclose(got, (s1, s2, s3), rtol=1e-10)
    assert np.allclose(X, X.T, atol=1e-8 * np.abs(X).max())  # B'PA ∝ K: symmetric, min/max moot
    # attacked gain K_g (all followers): the matrix of s̃2 is no longer symmetric
    Kg = ATTACK.attacked_gain(gd.K)
    s1a, s2a, s3a, Xa = dense_s(gd, W1, Kg)
    np.testing.assert_allclose(s_values(gd, W1, gain=Kg), (s1a, s2a, s3a), rtol=1e-10)
    assert not np.allclose(Xa, Xa.T, atol=1e-3 * np.abs(Xa).max())


def test_s_values_partial_attack_dense_path(gd):
    att = GainAttack(targets=(2, 5))
    Kg = att.attacked_gain(gd.K)
    mask = att.target_mask(6)
    s1, s2, s3, _ = dense_s(gd, 0.4, Kg, mask)
    np.testing.assert_allclose(s_values(gd, 0.4, gain=Kg, targets=mask), (s1, s2, s3), rtol=1e-10)


def test_notes_magnitudes(gd):
    """Notes: s1 ≈ 0.07, s2 ≈ 9.8·10³, s3 ≈ 2.0·10⁴ (W1 → W = 1)."""
    s1, s2, s3, _ = dense_s(gd, 1 - 1e-9)
    assert abs(s1 - 0.07) < 0.005 and abs(s2 - 9.8e3) < 0.05e3 and abs(s3 - 2.0e4) < 0.05e4


def test_beta_star_maximises_threshold(gd):
    s1, s2, s3 = s_values(gd, 0.7)
    b = beta_for_max_sigma(s1, s2, s3)
    grid = np.linspace(0, s1 / s2, 200_001)[1:-1]
    sig = 0.01 * (s1 - s2 * grid) * grid / (s2 + s3 * grid)  # (21) written out again
    assert abs(b - grid[np.argmax(sig)]) < 2 * (grid[1] - grid[0])
    assert threshold(s1, s2, s3, b, 0.01) >= sig.max() * (1 - 1e-12)


def test_sigma_is_1e_minus_13_under_every_admissible_choice(gd):
    """σ of (21) with ∂ = 0.01 never exceeds ~1.3·10⁻¹³, whatever W1 ∈ (0, 1) and β ∈ (0, s1/s2)."""
    best = 0.0
    for W1 in np.linspace(1e-4, 1 - 1e-9, 60):
        s1, s2, s3, _ = dense_s(gd, W1)
        beta = np.linspace(0, s1 / s2, 2001)[1:-1]
        best = max(best, float((0.01 * (s1 - s2 * beta) * beta / (s2 + s3 * beta)).max()))
    assert 1.2e-13 < best < 1.35e-13
    f = paper_figures(gd, objective="max_sigma")  # the library's own search lands on the same
    assert abs(f.sigma - best) < 0.02 * best and f.W1 > 0.99


def test_alpha_gamma_tilde_by_hand(gd):
    W1, beta, d = 0.5, 1e-6, 0.01
    s1, s2, s3, _ = dense_s(gd, W1)
    _, s2a, s3a, _ = dense_s(gd, W1, ATTACK.attacked_gain(gd.K))
    lamN = np.linalg.eigvalsh(gd.topology.H)[-1]
    lamP = np.linalg.eigvalsh(gd.P)[-1]
    sig = d * (s1 - s2 * beta) / ((s2 + s3 * beta) / beta)
    sig_a = d * (s1 - s2a * beta) / ((s2a + s3a * beta) / beta)
    a = ((1 - d) * (s1 - beta * s2) * (1 / lamN - math.sqrt(sig)) ** -2 + (1 - W1)) / lamP
    g = -((1 - d) * (s1 - beta * s2a) * (1 / lamN - math.sqrt(sig_a)) ** -2 + (1 - W1)) / lamP
    assert math.isclose(alpha_tilde(s1, s2, s3, beta, d, 1 - W1, lamN, lamP), a, rel_tol=1e-12)
    assert math.isclose(gamma_tilde(s1, s2a, s3a, beta, d, 1 - W1, lamN, lamP), g, rel_tol=1e-12)
    f = paper_figures(gd, attack=ATTACK, W1=W1, beta=beta)
    assert math.isclose(f.alpha_tilde, a, rel_tol=1e-9) and math.isclose(
        f.gamma_tilde, g, rel_tol=1e-9
    )
    assert math.isclose(f.ratio, a / (a + g), rel_tol=1e-9)


@pytest.mark.parametrize("objective", ["max_sigma", "max_decay", "max_budget"])
def test_published_figures_are_not_reproducible(gd, objective):
    f = paper_figures(gd, attack=ATTACK, objective=objective)
    assert f.alpha_tilde < 5.1e-5  # notes: α̃ ≤ 5·10⁻⁵ per step
    assert abs(f.alpha_tilde - PUBLISHED["alpha"]) > 0.07
    assert f.gamma_tilde < 0 < PUBLISHED["gamma"]  # γ̃ comes out negative
    assert not (0 < f.ratio < 1)  # α̃/(α̃ + γ̃) is not a fraction at all (published: 0.1864)
    fd = paper_figures(gd, scheme="dynamic", attack=ATTACK, objective=objective)
    assert abs(fd.Gamma_printed - PUBLISHED["Gamma"]) > 0.07
    assert not (0 < fd.ratio < 1) and abs(fd.ratio - PUBLISHED["ratio64"]) > 0.5
    assert fd.Gamma_printed == fd.alpha_tilde  # printed (63): min{α̃, α1} with α1 = α̃


def test_dynamic_conditions_by_hand(gd):
    f = paper_figures(gd, scheme="dynamic", attack=ATTACK)  # ρ, ϑ, θ = 0.1, 0.6, 90 (Example 1)
    c = f.conditions
    _s1, s2, s3, _ = dense_s(gd, f.W1)
    k = s2 / f.beta + s3
    assert c["(58) theta > (1 - vartheta)/rho"]["holds"] and 90 > 0.4 / 0.1
    assert c["(58) vartheta + rho < 1"]["holds"] and c["(58) vartheta < theta*rho"]["holds"]
    assert not c["(59)-(60) as printed: 1 - rho - theta/vartheta > 0"]["holds"]  # 1 − 0.1 − 150
    assert c["(59)-(60) corrected: 1 - rho - vartheta/theta > 0"]["holds"]
    assert c["(61) s2/beta + s3 > vartheta"]["holds"]
    # (62) as printed: −θρ + ϑ = −8.4 can never exceed a positive number
    assert (
        math.isclose(c["(62) as printed"]["lhs"], -8.4, rel_tol=1e-12)
        and not c["(62) as printed"]["holds"]
    )
    assert (
        math.isclose(c["(62) corrected"]["lhs"], 9.6, rel_tol=1e-12)
        and not c["(62) corrected"]["holds"]
    )
    assert math.isclose(c["(62) corrected"]["rhs"], k, rel_tol=1e-8)
    assert c["theta_needed"] > 1e10  # notes: θ would need to exceed ~10¹⁰
    assert math.isclose(f.alpha2, 0.1 - (k - 0.6) / 90, rel_tol=1e-8)
    assert f.Gamma_corrected == min(f.alpha1, f.alpha2) < 0


def test_dynamic_conditions_direct():
    c = dynamic_conditions(0.07, 9.8e3, 2.0e4, 3.6e-6, 0.1, 0.6, 90.0)
    assert math.isclose(c["alpha2"], 0.1 - (9.8e3 / 3.6e-6 + 2.0e4 - 0.6) / 90, rel_tol=1e-12)
    assert math.isclose(c["theta_needed"], (9.8e3 / 3.6e-6 + 2.0e4 - 0.6) / 0.1, rel_tol=1e-12)


def test_corrected_alpha_is_valid_and_smaller(gd):
    """Flaw 1 repaired: α with the lower bound of ‖q̂‖; valid because (29)'s first step holds."""
    f = paper_figures(gd, W1=0.5)
    assert 0 < f.alpha_corrected <= f.alpha_tilde
    # (29): (A − λBK)ᵀP(A − λBK) − P ⪯ −W at every eigenvalue (dense check, W = I)
    from conftest import full_closed_loop

    M = full_closed_loop(gd.topology, gd.model, gd.K)
    Pb = np.kron(np.eye(6), gd.P)
    assert np.linalg.eigvalsh(M.T @ Pb @ M - Pb + np.eye(12))[-1] <= 1e-6
    assert f.lyapunov_margin <= 1e-6


def test_flags_and_design_wrapper(gd):
    d = design_triggering(gd, certificate="paper", attack=ATTACK)
    assert d.sound is False and d.certificate == "paper"
    assert (
        d.caveat.startswith(PAPER_CAVEAT)
        and PAPER_CAVEAT == "as published; the derivation is not sound"
    )
    assert all(f[:30] in d.caveat for f in PAPER_FLAWS) and len(PAPER_FLAWS) == 4
    assert d.sigma == d.paper.sigma and d.alpha == d.paper.alpha_tilde and d.budget == d.paper.ratio
    assert (d.s1, d.s2, d.s3) == (d.paper.s1, d.paper.s2, d.paper.s3) and math.isclose(
        d.W1 + d.W2, 1.0
    )
    dd = design_triggering(gd, certificate="paper", scheme="dynamic")
    assert (dd.rho, dd.vartheta, dd.theta, dd.mu0) == (0.1, 0.6, 90.0, 20.0) and not dd.sound
    assert "(62) corrected" in dd.conditions and dd.alpha == dd.paper.Gamma_printed


def test_search_over_W1_and_beta(gd):
    """max_decay's α̃ beats any fixed split; max_sigma's σ beats any fixed split."""
    fixed = [paper_figures(gd, W1=w) for w in (0.2, 0.5, 0.8)]
    best_sigma = paper_figures(gd, objective="max_sigma")
    best_decay = paper_figures(gd, objective="max_decay")
    assert all(best_sigma.sigma >= f.sigma * (1 - 1e-9) for f in fixed)
    assert all(best_decay.alpha_tilde >= f.alpha_tilde * (1 - 1e-9) for f in fixed)
    # at fixed W1 the β search of max_decay beats the σ-optimal β
    w = paper_figures(gd, W1=0.5, objective="max_decay")
    assert w.alpha_tilde >= fixed[1].alpha_tilde


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        ({"beta": 1.0}, ValueError, "beta must satisfy 0 < beta < s1/s2"),
        ({"beta": -1e-9}, ValueError, "beta"),
        ({"W1": 0.0}, ValueError, "W1"),
        ({"W1": 1.0}, ValueError, "W1"),
        ({"partial": 0.0}, ValueError, "partial"),
        ({"partial": 1.0}, ValueError, "partial"),
        ({"scheme": "dynamic", "rho": 0.5, "vartheta": 0.5}, ValueError, "rho \\+ vartheta"),
        ({"scheme": "dynamic", "theta": 0.0}, ValueError, "theta"),
        ({"scheme": "dynamic", "mu0": -1.0}, ValueError, "mu0"),
        ({"objective": "max_speed"}, ValueError, "objective"),
        ({"sigma": 1e-3}, ValueError, "sigma"),
        ({"multipliers": "aggregated"}, ValueError, "multipliers"),
    ],
)
def test_paper_bad_input(gd, kwargs, exc, match):
    with pytest.raises(exc, match=match):
        design_triggering(gd, certificate="paper", **kwargs)


def test_beta_bound_named_in_message(gd):
    s1, s2, _ = s_values(gd, 0.5)
    with pytest.raises(ValueError, match=f"{s1 / s2:.6g}"):
        design_triggering(gd, certificate="paper", W1=0.5, beta=2 * s1 / s2)


def test_paper_needs_scalar_W_riccati_gain():
    top = Topology.bidirectional(6)
    with pytest.raises(ValueError, match="method='riccati'"):
        design_triggering(design_gains(top, method="lmi"), certificate="paper")
    gd_w = design_gains(top, xi=0.98**0.5, W=np.diag([1.0, 2.0]))
    with pytest.raises(ValueError, match="W = w·I"):
        design_triggering(gd_w, certificate="paper")
    # a scaled W = 3I is fine and changes W, not K
    gd3 = design_gains(top, xi=0.98**0.5, W=3.0)
    assert design_triggering(gd3, certificate="paper").paper.W == 3.0
