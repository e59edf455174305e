"""Rigorous triggering certificates: every one is checked by independent oracles.

(a) the S-procedure matrix rebuilt in original coordinates with np.kron from the design's P
    and multipliers has no positive eigenvalue (and the aggregated one holds at every
    eigenvalue of H, not only at the two where it was imposed);
(b) 10⁵ random (δ, e) pairs satisfying every local trigger constraint obey the certified
    one-step decrease / growth (vectorised), and the worst of them comes close to the bound;
(c) α ≤ 1 − ρ(nominal)² and γ ≥ ρ(attacked)² − 1 (dense 2N×2N eigenvalues);
(d) the aggregated variant (one multiplier) is never less conservative than the per-vehicle one.

Plus the paper's example: brute force over every 2×2 P at σ = 0, and a cutting-plane proof
(finite set of admissible pairs + a linear program in P) that no quadratic Lyapunov function
decreases at σ = 10⁻⁴ or 10⁻³.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import triggering_oracles as O
from conftest import full_closed_loop, topology_family

from platoon_design import GainAttack, InfeasibleDesignError, Topology, design_gains
from platoon_design.triggering import (
    budget_bound,
    certify,
    design_triggering,
    largest_sigma,
    recheck,
    spectral_limits,
)

ATTACK = GainAttack()  # attacked k_v = 3.25, every follower


def rho_dense(gd, Kv=None):
    if Kv is None:
        M = full_closed_loop(gd.topology, gd.model, gd.K)
    else:
        n = gd.topology.n
        BK = np.zeros((2 * n, 2 * n))
        for i in range(n):
            BK[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = gd.model.B @ Kv[i].reshape(1, 2)
        M = np.kron(np.eye(n), gd.model.A) - BK @ np.kron(gd.topology.H, np.eye(2))
    return float(np.max(np.abs(np.linalg.eigvals(M))))


@pytest.fixture(scope="module")
def gd(paper_design):
    return paper_design


@pytest.fixture(scope="module")
def designs(gd):
    """The certificates shared by the oracle tests (computed once)."""
    out = {}
    for mult, sig in (("aggregated", 0.0), ("per_vehicle", 1e-6), ("aggregated", 1e-6)):
        out[(mult, sig)] = design_triggering(gd, sigma=sig, multipliers=mult)
    out["budget"] = design_triggering(
        gd, sigma=0.0, objective="max_budget", multipliers="aggregated"
    )
    return out


# ----------------------------------------------------------------------------- the example
def test_bd_spectral_limits(gd):
    lim = spectral_limits(gd, ATTACK)
    Kg = ATTACK.attacked_gain(gd.K)
    # independent: dense 12×12 closed loops
    assert math.isclose(lim["rho_nominal"], rho_dense(gd), rel_tol=1e-10)
    Kva = O.gains_per_vehicle(gd.K, Kg, np.ones(6, bool), 6)
    assert math.isclose(lim["rho_attacked"], rho_dense(gd, Kva), rel_tol=1e-10)
    # the notes' hard limits with the paper's printed K (0.1259, 2.5252): 0.019948, 1.0832;
    # with the unrounded K of (16) the same digits are 0.019955 and 1.0832
    assert abs(lim["alpha_max"] - 0.019955) < 5e-7
    assert abs(lim["gamma_min"] - 1.0832) < 5e-5
    assert abs(lim["budget_max"] - 0.0267) < 5e-5  # notes: "never certify r above 0.0267"
    Kp = np.array([[0.1259, 2.5252]])
    gd_p = design_gains(gd.topology, xi=0.98**0.5)
    rho_p = float(
        np.max(np.abs(np.linalg.eigvals(full_closed_loop(gd_p.topology, gd_p.model, Kp))))
    )
    assert abs((1 - rho_p**2) - 0.019948) < 5e-7


def test_bd_sigma0_against_brute_force_over_P(gd, designs):
    """At σ = 0 (e ≡ 0) no multiplier helps: the certificate is the best quadratic V over all P.

    (Per-vehicle and aggregated multipliers coincide at σ = 0; the aggregated one is used.)
    """
    rng = np.random.default_rng(0)
    Kg = ATTACK.attacked_gain(gd.K)
    a_bf, r_bf, (a_r, g_r) = O.best_P_rates(
        gd.model.A, gd.model.B, gd.topology.eigenvalues, gd.K, Kg, rng, starts=8
    )
    for d in (designs[("aggregated", 0.0)],):
        # max_decay reports α within 10⁻³ (relative) of the best decay rate, and never above it
        assert a_bf * (1 - 1e-3) - 1e-6 <= d.alpha <= a_bf + 1e-9
        # same P for γ: check the pair with the exact rates of the reported P
        a_P, g_P = O.rates_of_P(gd.model.A, gd.model.B, gd.topology.eigenvalues, gd.K, Kg, d.P)
        assert d.alpha <= a_P + 1e-9 and d.gamma >= g_P - 1e-9
        assert abs(d.gamma - g_P) < 1e-6 * g_P
    # max_budget: the best budget over every P (brute force 0.021450 at α 0.019376, γ 1.4414)
    b = designs["budget"]
    assert b.budget <= r_bf + 1e-9
    assert abs(b.budget - r_bf) < 2e-5
    assert abs(b.alpha - a_r) < 2e-4 and abs(b.gamma - g_r) < 2e-2
    assert abs(r_bf - 0.021450) < 5e-6


def test_notes_pair_needs_two_lyapunov_functions(gd):
    """The notes' σ = 0 figures α = 0.01975, γ = 1.093 (r < 0.0263) cannot hold with one P.

    At σ = 0 the joint LMI is exact (no S-procedure loss), and it is clearly infeasible; the
    brute force over P agrees: with γ(P) <= 1.093 no P decays faster than ~0.012 per step.
    The pair is reachable only with separate P's for the two phases (the spectral limits).
    """
    from platoon_design.triggering.certificates import _Family  # margin of one joint LMI

    fam = _Family(gd, ATTACK, "aggregated", "static", None, None, None, "CLARABEL")
    stats = {"num_solves": 0, "failures": 0, "inaccurate": 0, "solve_time": 0.0, "status": ""}
    sol = fam.solve(True, fam.sigma_params(0.0), 0.01975, 1.093, stats)
    assert sol["t"] < -1e-3
    Kg = ATTACK.attacked_gain(gd.K)
    lams = gd.topology.eigenvalues
    rng = np.random.default_rng(1)

    def pen(x):
        a, g = O.rates_of_P(gd.model.A, gd.model.B, lams, gd.K, Kg, O._P_of(x))
        return -a + 1e3 * max(0.0, g - 1.093)

    from scipy.optimize import minimize

    best = min(
        minimize(pen, [rng.uniform(0, np.pi), rng.uniform(-8, 8)], method="Nelder-Mead").fun
        for _ in range(12)
    )
    assert -best < 0.0150
    lim = spectral_limits(gd, ATTACK)
    assert budget_bound(0.01975, 1.093) < lim["budget_max"]


def test_bd_sigma_1e6(gd, designs):
    """σ = 10⁻⁶: α = 0.004741, γ = 1.2334 for both multiplier structures, from references
    computed here with the oracles' own S-procedure (numpy, original coordinates):

    * the best α over every 2×2 ``P`` and ``τ`` by brute force (0.0047464): ``max_decay``
      reports the exact α of the joint solution at ``α_best·(1 − 10⁻³)`` (solver accuracy
      aside), so it lies in ``[α_best(1 − 1.1·10⁻³), α_best]``;
    * γ of the reported ``P`` (best multiplier by an exact 1-D search) equals the reported γ,
      and no nearby ``P`` with the same decay has a smaller γ (local optimality; a 4-parameter
      brute force over ``P`` and both ``τ``, about a minute, gave 1.233353).
    """
    A, B, K = gd.model.A, gd.model.B, gd.K
    Kg = ATTACK.attacked_gain(K)
    lams = [gd.topology.lambda_min, gd.topology.lambda_max]
    a_best, _, _ = O.best_sprocedure_alpha(A, B, lams, K, 1e-6, np.random.default_rng(0))
    assert abs(a_best * (1 - 1e-3) - 0.004741) < 5e-6  # the pinned figure, from the oracle
    pv, ag = designs[("per_vehicle", 1e-6)], designs[("aggregated", 1e-6)]
    for d in (pv, ag):
        assert a_best * (1 - 1.1e-3) <= d.alpha <= a_best + 1e-9
        assert abs(d.budget - budget_bound(d.alpha, d.gamma)) < 1e-15
    d = ag
    a_P = O.best_tau_rate(A, B, lams, K, d.P, 1e-6)
    g_P = O.best_tau_rate(A, B, lams, Kg, d.P, 1e-6, growth=True)
    assert a_P >= d.alpha - 1e-9 and abs(g_P - d.gamma) < 2e-5 * d.gamma
    assert abs(g_P - 1.2334) < 5e-4  # the pinned figure, from the oracle
    assert abs(pv.gamma - g_P) < 5e-4
    rng = np.random.default_rng(3)
    for _ in range(6):  # nearby P with at least the same decay do not grow less
        Q = rng.standard_normal((2, 2))
        Pn = d.P + 1e-3 * np.linalg.norm(d.P) * (Q + Q.T)
        if O.best_tau_rate(A, B, lams, K, Pn, 1e-6) >= d.alpha:
            assert O.best_tau_rate(A, B, lams, Kg, Pn, 1e-6, growth=True) >= g_P * (1 - 1e-5)


@pytest.mark.parametrize("multipliers", ["per_vehicle", "aggregated"])
@pytest.mark.parametrize("sigma", [1e-4, 1e-3, 1e-2])
def test_bd_infeasible_threshold_is_typed(gd, multipliers, sigma):
    with pytest.raises(InfeasibleDesignError, match=f"sigma={sigma:.6g}") as ei:
        design_triggering(gd, sigma=sigma, multipliers=multipliers, attack=None)
    assert ei.value.condition.startswith("trigger threshold sigma")
    assert ei.value.details["sigma"] == sigma and ei.value.details["margin"] < 0


def test_no_quadratic_lyapunov_function_decreases(gd):
    """Independent of the S-procedure: ten admissible pairs defeat every P ⪰ 0 at σ = 10⁻⁵.

    The trigger set grows with σ, so the same pairs defeat every σ >= 10⁻⁵: this refutes
    "σ = 10⁻⁴ → α ≈ 0.0046" of the notes for V = δᵀ(I⊗P)δ (any P, any multipliers), and
    brackets the threshold of quadratic certificates between the S-procedure's 1.8·10⁻⁶
    (certified) and 10⁻⁵.
    """
    rng = np.random.default_rng(2)
    sigma = 1e-5
    proved, pairs, lp = O.no_P_witness(gd.model.A, gd.model.B, gd.topology.H, gd.K, sigma, 0.0, rng)
    assert proved and lp < 0 and len(pairs) <= 40
    H = gd.topology.H
    for d, e in pairs:  # every witness pair satisfies every local trigger constraint
        q = -H @ (d + e)
        for s in (sigma, 1e-4, 1e-3):
            assert np.all((e**2).sum(1) <= s * (q**2).sum(1))


def test_largest_sigma_is_tight(gd):
    s = largest_sigma(gd, multipliers="aggregated")
    assert 1.7e-6 < s < 2.0e-6
    assert certify(gd, sigma=s * 0.99, multipliers="aggregated").alpha > 0
    with pytest.raises(InfeasibleDesignError):
        certify(gd, sigma=s * 1.01, multipliers="aggregated")


def test_monotone_in_sigma(gd):
    sig = [0.0, 1e-9, 1e-8, 1e-7, 1e-6]
    alphas = [certify(gd, sigma=s, multipliers="aggregated").alpha for s in sig]
    assert all(a1 >= a2 - 1e-7 for a1, a2 in itertools.pairwise(alphas))
    assert alphas[0] > 4 * alphas[-1]


# ----------------------------------------------------------------------------- oracle (a)
@pytest.mark.parametrize(
    "key", [("aggregated", 0.0), ("per_vehicle", 1e-6), ("aggregated", 1e-6), "budget"]
)
def test_oracle_a_dense_recheck(gd, designs, key):
    d = designs[key]
    A, B, H = gd.model.A, gd.model.B, gd.topology.H
    Kv = O.gains_per_vehicle(gd.K, None, None, 6)
    Kva = O.gains_per_vehicle(gd.K, ATTACK.attacked_gain(gd.K), np.ones(6, bool), 6)
    assert np.linalg.eigvalsh(d.P)[0] > 0
    assert O.max_eig_equilibrated(dense_kappa(A, B, H, Kv, d, d.multipliers_decay, 1 - d.alpha)) < 0
    assert (
        O.max_eig_equilibrated(dense_kappa(A, B, H, Kva, d, d.multipliers_growth, 1 + d.gamma)) < 0
    )
    # and it fails just beyond the reported rates (the certificate is tight for its P, κ)
    bump = 1e-5 * max(d.alpha, 1e-3)
    assert (
        O.max_eig_equilibrated(dense_kappa(A, B, H, Kv, d, d.multipliers_decay, 1 - d.alpha - bump))
        > 0
    )
    assert d.margins["decay_lmi_max_eig"] < 0 and d.margins["growth_lmi_max_eig"] < 0


def dense_kappa(A, B, H, Kv, d, kappa, rate):
    return O.dense_sprocedure(A, B, H, Kv, d.P, kappa, d.sigma, rate)


def test_oracle_a_aggregated_all_eigenvalues(gd, designs):
    d = designs[("aggregated", 1e-6)]
    cert = certify(gd, sigma=1e-6, attack=ATTACK, multipliers="aggregated")
    chk = recheck(cert, gd, ATTACK, eigenvalues="all")
    assert chk["num_blocks"] == 6 and chk["decay_max_eig"] < 0 and chk["growth_max_eig"] < 0
    assert abs(cert.alpha - d.alpha) < 1e-9


def test_aggregated_scales_and_holds_at_every_eigenvalue():
    """N = 2000 (BDL, LMI gain): two 4×4 LMIs per rate; re-checked at all 2000 eigenvalues."""
    top = Topology.bidirectional_leader(2000)
    gd = design_gains(top, method="lmi")
    cert = certify(gd, sigma=1e-4, attack=ATTACK, multipliers="aggregated")
    chk = recheck(cert, gd, ATTACK, eigenvalues="all")
    assert chk["num_blocks"] == 2000
    assert chk["decay_max_eig"] < 0 and chk["growth_max_eig"] < 0
    lim = spectral_limits(gd, ATTACK)
    assert 0 < cert.alpha <= lim["alpha_max"] and cert.gamma >= lim["gamma_min"]


# ----------------------------------------------------------------------------- oracle (b)
@pytest.mark.parametrize(
    "key", [("aggregated", 0.0), ("per_vehicle", 1e-6), ("aggregated", 1e-6), "budget"]
)
def test_oracle_b_random_admissible_pairs(gd, designs, key):
    d = designs[key]
    rng = np.random.default_rng(3)
    A, B, H = gd.model.A, gd.model.B, gd.topology.H
    dd, e, _ = O.sample_admissible(H, d.sigma, 100_000, rng)
    Kv = O.gains_per_vehicle(gd.K, None, None, 6)
    Kva = O.gains_per_vehicle(gd.K, ATTACK.attacked_gain(gd.K), np.ones(6, bool), 6)
    V0 = O.V(d.P, dd)
    r = O.V(d.P, O.step(A, B, H, Kv, dd, e)) / V0
    ra = O.V(d.P, O.step(A, B, H, Kva, dd, e)) / V0
    assert r.max() <= (1 - d.alpha) * (1 + 1e-9)
    assert ra.max() <= (1 + d.gamma) * (1 + 1e-9)
    # not vacuous: the worst sampled pair comes within 0.05% of the certified decrease
    assert r.max() >= (1 - d.alpha) * (1 - 5e-4)


# ----------------------------------------------------------------------------- oracle (c), (d)
FAMILY = topology_family()
CASES = [
    ("BD6", "riccati", 1e-6),
    ("BDL6", "riccati", 1e-4),
    ("switched6", "riccati", 1e-4),
    ("star8", "riccati", 1e-2),
    ("range3_N10", "riccati", 1e-7),
]
#: per-vehicle LMIs of wide-band topologies are slow (one dense 40×40 block at N = 10)
PV_CASES = [c[:2] for c in CASES if FAMILY[c[0]].bandwidth <= 3 and FAMILY[c[0]].n <= 8]


@pytest.fixture(scope="module")
def family_designs():
    out = {}
    for name, method, sig in CASES:
        gd = design_gains(FAMILY[name], method=method)
        out[(name, method)] = (
            gd,
            sig,
            certify(gd, sigma=sig, multipliers="aggregated"),
            certify(gd, sigma=sig, multipliers="per_vehicle")
            if (name, method) in PV_CASES
            else None,
        )
    return out


@pytest.mark.parametrize("case", [c[:2] for c in CASES])
def test_oracle_c_spectral_limits(family_designs, case):
    gd, sig, agg, pv = family_designs[case]
    rho = rho_dense(gd)
    for c in (agg, pv):
        if c is not None:
            assert 0 < c.alpha <= 1 - rho**2 + 1e-12
    g = certify(gd, sigma=sig, attack=ATTACK, multipliers="aggregated")
    rho_a = rho_dense(
        gd,
        O.gains_per_vehicle(
            gd.K, ATTACK.attacked_gain(gd.K), np.ones(gd.topology.n, bool), gd.topology.n
        ),
    )
    assert g.gamma >= rho_a**2 - 1 - 1e-12


@pytest.mark.parametrize("case", PV_CASES)
def test_oracle_d_aggregated_never_less_conservative(family_designs, case):
    """One multiplier is a special case of per-vehicle multipliers: α_agg <= α_pv."""
    _gd, _sig, agg, pv = family_designs[case]
    assert agg.alpha <= pv.alpha + 1e-5 * pv.alpha + 1e-9


def test_oracle_d_growth_at_common_decay(gd):
    """At a common α, the per-vehicle growth bound is no larger than the aggregated one."""
    from platoon_design.triggering.certificates import _Family, _Search

    out = {}
    for mult in ("per_vehicle", "aggregated"):
        fam = _Family(gd, ATTACK, mult, "static", None, None, None, "CLARABEL")
        out[mult] = _Search(fam, 1e-7).min_gamma(1e-6, 0.004)[0]
    assert out["per_vehicle"] <= out["aggregated"] * (1 + 1e-6)


# ----------------------------------------------------------------------------- partial attack
def test_partial_attack_per_vehicle(gd):
    att = GainAttack(targets=(5, 6))
    d = design_triggering(gd, sigma=1e-6, attack=att)
    assert d.multipliers == "per_vehicle"
    mask = att.target_mask(6)
    Kv = O.gains_per_vehicle(gd.K, None, None, 6)
    Kva = O.gains_per_vehicle(gd.K, att.attacked_gain(gd.K), mask, 6)
    A, B, H = gd.model.A, gd.model.B, gd.topology.H
    assert d.gamma >= rho_dense(gd, Kva) ** 2 - 1 - 1e-12  # (c)
    assert (
        O.max_eig_equilibrated(
            O.dense_sprocedure(A, B, H, Kva, d.P, d.multipliers_growth, d.sigma, 1 + d.gamma)
        )
        < 0
    )  # (a)
    rng = np.random.default_rng(5)
    dd, e, _ = O.sample_admissible(H, d.sigma, 100_000, rng)
    V0 = O.V(d.P, dd)
    assert (O.V(d.P, O.step(A, B, H, Kva, dd, e)) / V0).max() <= (1 + d.gamma) * (1 + 1e-9)  # (b)
    assert (O.V(d.P, O.step(A, B, H, Kv, dd, e)) / V0).max() <= (1 - d.alpha) * (1 + 1e-9)
    with pytest.raises(ValueError, match="targets"):
        design_triggering(gd, sigma=1e-6, attack=att, multipliers="aggregated")


# ----------------------------------------------------------------------------- dynamic rule
@pytest.fixture(scope="module")
def dynamic_designs(gd):
    return {
        (mult, th): design_triggering(gd, scheme="dynamic", sigma=1e-6, multipliers=mult, theta=th)
        for mult, th in (("per_vehicle", 90.0), ("aggregated", 90.0), ("aggregated", 0.7))
    }


@pytest.mark.parametrize("key", [("per_vehicle", 90.0), ("aggregated", 90.0), ("aggregated", 0.7)])
def test_dynamic_oracles(gd, dynamic_designs, key):
    d = dynamic_designs[key]
    rho, vt, th = d.rho, d.vartheta, d.theta
    assert (rho, vt, d.mu0) == (0.1, 0.6, 20.0) and th == key[1]
    assert 0 < d.alpha <= rho
    # (a) band of the multipliers and the dense LMI in original coordinates
    assert np.all(d.multipliers_decay >= vt * (1 - 1e-9))
    assert np.all(d.multipliers_decay <= (vt + th * (rho - d.alpha)) * (1 + 1e-9))
    assert np.all(d.multipliers_growth <= (vt + th * (rho + d.gamma)) * (1 + 1e-9))
    A, B, H = gd.model.A, gd.model.B, gd.topology.H
    Kv = O.gains_per_vehicle(gd.K, None, None, 6)
    Kva = O.gains_per_vehicle(gd.K, ATTACK.attacked_gain(gd.K), np.ones(6, bool), 6)
    assert (
        O.max_eig_equilibrated(
            O.dense_sprocedure(A, B, H, Kv, d.P, d.multipliers_decay, d.sigma, 1 - d.alpha)
        )
        < 0
    )
    # (b) V = δᵀ(I⊗P)δ + Σμ over random admissible (δ, e, μ), μ updated by (57)
    rng = np.random.default_rng(6)
    dd, e, mu = O.sample_admissible(H, d.sigma, 100_000, rng, theta=th, dynamic=True)
    q = -np.einsum("ij,sjk->sik", H, dd + e)
    mu1 = (1 - rho) * mu + vt * (d.sigma * (q**2).sum(-1) - (e**2).sum(-1))
    assert np.all(mu1 >= -1e-9 * (1 + mu))  # μ stays non-negative (corrected (59)-(60))
    V0 = O.V(d.P, dd) + mu.sum(1)
    for Kk, bound in ((Kv, 1 - d.alpha), (Kva, 1 + d.gamma)):
        V1 = O.V(d.P, O.step(A, B, H, Kk, dd, e)) + mu1.sum(1)
        assert (V1 / V0).max() <= bound * (1 + 1e-9)


def test_dynamic_band_costs_decay(gd, designs, dynamic_designs):
    """A narrow multiplier band (small θ) can only lose decay against the static rule."""
    static = designs[("aggregated", 1e-6)].alpha
    wide, narrow = (
        dynamic_designs[("aggregated", 90.0)].alpha,
        dynamic_designs[("aggregated", 0.7)].alpha,
    )
    assert narrow <= wide * (1 + 1e-3) and wide <= static * (1 + 1e-3)


def test_dynamic_bad_parameters(gd):
    with pytest.raises(ValueError, match="rho \\+ vartheta"):
        design_triggering(gd, scheme="dynamic", sigma=0.0, rho=0.5, vartheta=0.5)
    with pytest.raises(ValueError, match="theta"):
        design_triggering(gd, scheme="dynamic", sigma=0.0, theta=0.5)  # 1 − ρ − ϑ/θ < 0
    with pytest.raises(ValueError, match="rho"):
        design_triggering(gd, scheme="dynamic", sigma=0.0, rho=1.2)
    with pytest.raises(ValueError, match="mu0"):
        design_triggering(gd, scheme="dynamic", sigma=0.0, mu0=0.0)


# ----------------------------------------------------------------------------- budget
def test_budget_bound_closed_form_and_edges():
    for a, g in ((0.02, 1.5), (0.3, 0.2), (1e-6, 10.0)):
        la, lg = -math.log(1 - a), math.log(1 + g)
        assert math.isclose(budget_bound(a, g), la / (la + lg), rel_tol=1e-9)
        # the defining property: at r = bound the per-step exponent vanishes
        r = budget_bound(a, g)
        assert abs((1 - r) * math.log1p(-a) + r * math.log1p(g)) < 1e-14
    assert budget_bound(0.1, -0.5) == 1.0 and budget_bound(0.1, None) == 1.0
    assert budget_bound(0.0, 1.0) == 0.0 and budget_bound(-0.1, 1.0) == 0.0
    with pytest.raises(ValueError, match="alpha"):
        budget_bound(1.0, 1.0)
    with pytest.raises(ValueError, match="gamma"):
        budget_bound(0.1, -1.0)
