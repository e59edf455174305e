"""design_triggering / TriggeringDesign / secure_consensus: API, co-design, JSON, bad input."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import triggering_oracles as O

from platoon_design import AttackBudget, AttackSequence, GainAttack, InfeasibleDesignError
from platoon_design.triggering import (
    SecureConsensusVerdict,
    TriggeringDesign,
    budget_bound,
    design_triggering,
    largest_sigma,
    paper_vs_rigorous,
    secure_consensus,
    spectral_limits,
)

SMALL = AttackBudget(zeta0=1.0, tau0=0.01, F0=1.0, f0=0.01)  # r = 0.01 with Δ* = 0


@pytest.fixture(scope="module")
def gd(paper_design):
    return paper_design


@pytest.fixture(scope="module")
def lmi_design(gd):
    return design_triggering(gd, sigma=1e-6, multipliers="aggregated")


@pytest.fixture(scope="module")
def paper_static(gd):
    return design_triggering(gd, certificate="paper")


def test_defaults(gd):
    """No options: static rule, LMI certificate, attacked k_v = 3.25, aggregated multipliers
    (every follower has the same gain), and the largest certified σ (issue 13.4)."""
    d = design_triggering(gd)
    assert (d.scheme, d.certificate, d.objective, d.multipliers) == (
        "static",
        "lmi",
        "max_sigma",
        "aggregated",
    )
    assert d.sound and d.caveat is None and d.sigma > 0
    assert d.attack == GainAttack() and d.attack.attacked_kv == 3.25
    assert math.isclose(d.budget, budget_bound(d.alpha, d.gamma), rel_tol=1e-15)
    assert d.multipliers_decay.shape == (1,) and d.multipliers_growth.shape == (1,)
    assert d.solver_stats.num_solves > 0 and d.solver_stats.solver == "CLARABEL"
    # "largest": the same as objective="max_sigma" without a budget, and the decay-only
    # largest σ (the growth does not bind here); 1 % more σ has no certificate at all
    assert design_triggering(gd, objective="max_sigma").sigma == d.sigma
    assert math.isclose(d.sigma, largest_sigma(gd, multipliers="aggregated"), rel_tol=2e-3)
    with pytest.raises(InfeasibleDesignError):
        design_triggering(gd, sigma=1.01 * d.sigma)
    # and a certificate, re-checked independently with np.kron (tests/triggering_oracles.py)
    A, B, H = gd.model.A, gd.model.B, gd.topology.H
    Kv = O.gains_per_vehicle(gd.K, None, None, 6)
    Kva = O.gains_per_vehicle(gd.K, d.attack.attacked_gain(gd.K), np.ones(6, bool), 6)
    Md = O.dense_sprocedure(A, B, H, Kv, d.P, d.multipliers_decay, d.sigma, 1 - d.alpha)
    Mg = O.dense_sprocedure(A, B, H, Kva, d.P, d.multipliers_growth, d.sigma, 1 + d.gamma)
    assert O.max_eig_equilibrated(Md) < 0 and O.max_eig_equilibrated(Mg) < 0


def test_given_sigma_keeps_max_decay(gd):
    d = design_triggering(gd, sigma=0.0)
    assert d.objective == "max_decay" and d.sigma == 0.0
    assert design_triggering(gd, certificate="paper").objective == "max_decay"


def test_per_second_rates(lmi_design):
    T = lmi_design.sampling_time
    assert math.isclose(
        lmi_design.alpha_per_second, -math.log(1 - lmi_design.alpha) / T, rel_tol=1e-12
    )
    assert math.isclose(
        lmi_design.gamma_per_second, math.log(1 + lmi_design.gamma) / T, rel_tol=1e-12
    )
    # the budget is the same in either unit
    a, g = lmi_design.alpha_per_second, lmi_design.gamma_per_second
    assert math.isclose(lmi_design.budget, a / (a + g), rel_tol=1e-9)


def test_repr_is_readable(lmi_design, paper_static):
    r = repr(lmi_design)
    assert r.startswith("TriggeringDesign(scheme='static', certificate='lmi'") and "budget=" in r
    assert "/s)" in r and "P=" not in r
    assert "sound=False (as published)" in repr(paper_static)


@pytest.mark.parametrize("which", ["lmi", "paper", "paper_dynamic", "lmi_dynamic", "no_attack"])
def test_json_round_trip(gd, lmi_design, paper_static, which):
    if which == "lmi":
        d = lmi_design
    elif which == "paper":
        d = paper_static
    elif which == "paper_dynamic":
        d = design_triggering(gd, certificate="paper", scheme="dynamic")
    elif which == "lmi_dynamic":
        d = design_triggering(gd, scheme="dynamic", sigma=0.0, multipliers="aggregated")
    else:
        d = design_triggering(gd, sigma=0.0, attack=None, multipliers="aggregated")
    text = json.dumps(d.to_dict(), allow_nan=False)
    back = TriggeringDesign.from_dict(json.loads(text))
    assert back == d and back.to_dict() == d.to_dict()
    np.testing.assert_array_equal(back.P, d.P)
    assert back.gain_design == d.gain_design


def test_no_attack(gd):
    d = design_triggering(gd, sigma=1e-6, attack=None, multipliers="aggregated")
    assert d.gamma is None and d.budget is None and d.gamma_per_second is None
    with pytest.raises(ValueError, match="attack"):
        secure_consensus(d, SMALL, 0.0)
    with pytest.raises(ValueError, match="attack"):
        design_triggering(gd, objective="max_budget", attack=None)


# ----------------------------------------------------------------------------- co-design
def test_max_budget_beats_max_decay(gd):
    dec = design_triggering(gd, sigma=1e-6, multipliers="aggregated")
    bud = design_triggering(gd, sigma=1e-6, objective="max_budget", multipliers="aggregated")
    assert bud.budget >= dec.budget * (1 - 1e-6) and bud.alpha <= dec.alpha * (1 + 1e-6)
    assert bud.budget <= spectral_limits(gd, GainAttack())["budget_max"]


def test_max_sigma_meets_required_budget_and_is_tight(gd):
    d = design_triggering(
        gd, objective="max_sigma", budget=SMALL, delta_star=0.0, multipliers="aggregated"
    )
    assert d.objective == "max_sigma" and d.budget >= 0.01 * (1 - 1e-9)
    assert 1e-7 < d.sigma < 1.8e-6
    # tightness by perturbation: 5 % more σ cannot meet the budget any more
    over = design_triggering(
        gd, sigma=d.sigma * 1.05, objective="max_budget", multipliers="aggregated"
    )
    assert over.budget < 0.01
    v = secure_consensus(d, SMALL, 0.0)
    assert v.holds and v.sound


def test_max_sigma_unreachable_budget_is_typed(gd):
    """The paper's τ0 + Δ*f0 = 0.14 is above any one-step quadratic certificate (0.0267)."""
    with pytest.raises(InfeasibleDesignError, match="not certified even at sigma=0") as ei:
        design_triggering(
            gd,
            objective="max_sigma",
            budget=AttackBudget.paper_example1(),
            delta_star=0.4,
            multipliers="aggregated",
        )
    assert ei.value.condition.startswith("required budget")
    assert ei.value.details["required"] == pytest.approx(0.14)
    assert ei.value.details["best_at_sigma0"] < 0.0267 < 0.14


# ----------------------------------------------------------------------------- secure_consensus
def test_secure_consensus_both_sides(lmi_design):
    b = AttackBudget.paper_example1()
    v = secure_consensus(lmi_design, b, 0.4)
    assert v.affected_fraction == pytest.approx(0.14) and v.lhs == v.affected_fraction
    assert v.bound == v.rhs == pytest.approx(lmi_design.budget)
    assert not v.holds and v.sound and "S-procedure" in v.basis and "one P" in v.basis
    assert v.decay_per_step < 0  # the bound grows: no guarantee
    v2 = secure_consensus(lmi_design, AttackBudget(zeta0=0.4, tau0=0.002, F0=1.0, f0=0.001), 0.4)
    assert v2.holds and v2.decay_per_step > 0
    assert math.isclose(v2.decay_per_second, v2.decay_per_step / 0.2, rel_tol=1e-12)
    assert SecureConsensusVerdict.from_dict(json.loads(json.dumps(v2.to_dict()))) == v2


def test_secure_consensus_bound_dominates_every_admissible_sequence(lmi_design):
    """(1−α)^{n−m}(1+γ)^m <= C e^{−κn} for the affected-step counts of admissible sequences."""
    b = AttackBudget(zeta0=1.0, tau0=0.002, F0=1.0, f0=0.0005)
    v = secure_consensus(lmi_design, b, 0.0)
    a, g = -math.log1p(-lmi_design.alpha), math.log1p(lmi_design.gamma)
    for seed in range(40):
        seq = AttackSequence.random(b, 2000, seed, intensity=3.0)
        m = np.cumsum(seq.mask)  # attacked steps among the first n (Δ* = 0: affected = attacked)
        n = np.arange(1, seq.steps + 1)
        log_growth = -(n - m) * a + m * g
        assert np.all(log_growth <= math.log(v.constant) - v.decay_per_step * n + 1e-9)


def test_secure_consensus_paper_is_flagged(gd, paper_static):
    v = secure_consensus(paper_static, AttackBudget.paper_example1(), 0.4)
    assert not v.sound and "(25)" in v.basis and v.caveat.startswith("as published")
    assert v.bound == paper_static.budget and v.failed_conditions == ()
    assert v.holds == (0.14 < v.bound)  # Theorem 1 as printed "holds": its ratio exceeds 1
    assert v.decay_per_step is None
    dyn = design_triggering(gd, certificate="paper", scheme="dynamic", objective="max_sigma")
    vd = secure_consensus(dyn, AttackBudget.paper_example1(), 0.8)
    assert "(64)" in vd.basis and vd.affected_fraction == pytest.approx(0.16)
    assert vd.bound > 1 and not vd.holds and vd.failed_conditions == ("(62) as printed",)
    assert SecureConsensusVerdict.from_dict(json.loads(json.dumps(vd.to_dict()))) == vd


# ----------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        ({"sigma": -1e-6}, ValueError, "sigma"),
        ({"sigma": float("nan")}, ValueError, "sigma"),
        ({"sigma": float("inf")}, ValueError, "sigma"),
        ({"sigma": "0.1"}, TypeError, "sigma"),
        ({"scheme": "Static"}, ValueError, "scheme"),
        ({"objective": "max_decay_rate"}, ValueError, "objective"),
        ({"certificate": "LMI"}, ValueError, "certificate"),
        ({"multipliers": "per-vehicle"}, ValueError, "multipliers"),
        ({"rho": 0.2}, ValueError, "rho applies to scheme='dynamic'"),
        ({"beta": 1e-7}, ValueError, "beta applies to certificate='paper'"),
        ({"W1": 0.5}, ValueError, "W1 applies"),
        ({"partial": 0.01}, ValueError, "partial applies"),
        (
            {"budget": SMALL, "objective": "max_decay"},
            ValueError,
            "budget applies to objective='max_sigma'",
        ),
        ({"budget": SMALL, "sigma": 1e-6}, ValueError, "budget applies to objective='max_sigma'"),
        (
            {"objective": "max_sigma", "budget": SMALL, "sigma": 1e-6},
            ValueError,
            "sigma must be None",
        ),
        ({"attack": GainAttack(targets=(3, 8))}, ValueError, "unknown vehicles"),
        ({"attack": "kv=3.25"}, TypeError, "attack"),
        ({"budget": {"tau0": 0.1}, "objective": "max_sigma"}, TypeError, "budget"),
        ({"delta_star": -0.4}, ValueError, "delta_star"),
        ({"scheme": "dynamic", "rho": 0.3, "vartheta": 0.7}, ValueError, "rho \\+ vartheta"),
        ({"solver": "NOT_A_SOLVER"}, ValueError, "solver"),
        ({"tol": 0.0}, ValueError, "tol"),
    ],
)
def test_bad_input(gd, kwargs, exc, match):
    with pytest.raises(exc, match=match):
        design_triggering(gd, **kwargs)


def test_signature_is_keyword_only(gd):
    with pytest.raises(TypeError):
        design_triggering(gd, "static")  # type: ignore[misc]
    with pytest.raises(TypeError, match="sigmaa"):
        design_triggering(gd, sigmaa=0.0)  # type: ignore[call-arg]
    with pytest.raises(TypeError, match="gain_design"):
        design_triggering("not a design")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="budget"):
        secure_consensus(design_triggering(gd, certificate="paper"), {"tau0": 0.12}, 0.4)


def test_sigma_zero_is_valid_limit(gd):
    """σ = 0 (broadcast every step) is certified; the certificate equals the nominal one."""
    d = design_triggering(gd, sigma=0.0, attack=None, multipliers="aggregated")
    lim = spectral_limits(gd)
    assert 0 < d.alpha <= lim["alpha_max"] and d.alpha > lim["alpha_max"] * (1 - 1e-4)


# ----------------------------------------------------------------------------- comparison table
def test_paper_vs_rigorous_rows(gd):
    rows = paper_vs_rigorous(gd)
    by = {r["key"]: r for r in rows}
    assert set(by) == {
        "s_values",
        "sigma",
        "alpha",
        "alpha_corrected",
        "gamma",
        "budget",
        "Gamma",
        "condition_62",
        "budget_dynamic",
    }
    for r in rows:
        assert set(r) == {"key", "quantity", "paper_formula", "rigorous", "limit", "note"}
    assert by["sigma"]["paper_formula"] < 1.35e-13 < 1e-6 < by["sigma"]["rigorous"]
    assert by["alpha"]["paper_formula"] < 5.1e-5 < by["alpha"]["rigorous"] <= by["alpha"]["limit"]
    assert by["gamma"]["paper_formula"] < 0 < by["gamma"]["limit"] <= by["gamma"]["rigorous"]
    assert by["budget"]["rigorous"] <= by["budget"]["limit"] < 0.1864  # the published ratio
    assert by["budget"]["paper_formula"] > 1  # (25) as printed is not even a fraction
    assert by["condition_62"]["paper_formula"] == (False, False)
    assert json.dumps(rows, allow_nan=False)  # docs can serialise it


def test_repr_without_a_growth_rate_says_none_once():
    # issue 16.8: "gamma=None/step (None/s)" in the repr of a decay-only design
    from platoon_design import Topology, design_gains, design_triggering

    td = design_triggering(design_gains(Topology.bidirectional(3)), attack=None, sigma=1e-6)
    text = repr(td)
    assert td.gamma is None and "gamma=None," in text and "None/step" not in text
    assert f"alpha={td.alpha:.6g}/step" in text
