"""The trigger re-check rejects forged certificates (issue 12, acceptance).

A genuine certificate passes :func:`recheck` and the independent dense ``np.kron`` oracle;
each claim perturbed past its stated margin (the rates are reported 10⁻⁸ inside the exact
rates of ``(P, κ)``, so 10⁻³ relative is far past it) must fail both: ``α`` larger (and the
forged ``α = 0.5`` of the mutation probe), ``γ`` smaller, ``P`` moved or indefinite, the
multipliers (the S-procedure's contraction terms) changed or negative, the budget inflated.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import triggering_oracles as O

from platoon_design import GainAttack
from platoon_design.triggering import PAPER_DYNAMIC, budget_bound, certify, recheck

ATTACK = GainAttack()
DYN = {k: PAPER_DYNAMIC[k] for k in ("rho", "vartheta", "theta")}


@pytest.fixture(scope="module")
def certs(paper_design):
    gd = paper_design
    return {
        "aggregated": certify(gd, sigma=1e-6, attack=ATTACK, multipliers="aggregated"),
        "per_vehicle": certify(gd, sigma=1e-6, attack=ATTACK, multipliers="per_vehicle"),
        "sigma0": certify(gd, sigma=0.0, attack=ATTACK, multipliers="aggregated"),
        "dynamic": certify(
            gd, sigma=1e-6, attack=ATTACK, multipliers="aggregated", scheme="dynamic", **DYN
        ),
    }


def dense_ok(gd, c) -> bool:
    """Independent check: both S-procedure matrices built with np.kron, P ≻ 0, κ ≥ 0."""
    A, B, H, n = gd.model.A, gd.model.B, gd.topology.H, gd.topology.n
    Kv = O.gains_per_vehicle(gd.K, None, None, n)
    Kva = O.gains_per_vehicle(gd.K, ATTACK.attacked_gain(gd.K), np.ones(n, bool), n)
    if np.linalg.eigvalsh(c.P)[0] <= 0 or np.min(c.multipliers_decay) < 0:
        return False
    if np.min(c.multipliers_growth) < 0 or not 0 < c.alpha < 1:
        return False
    Md = O.dense_sprocedure(A, B, H, Kv, c.P, c.multipliers_decay, c.sigma, 1 - c.alpha)
    Mg = O.dense_sprocedure(A, B, H, Kva, c.P, c.multipliers_growth, c.sigma, 1 + c.gamma)
    return O.max_eig_equilibrated(Md) < 0 and O.max_eig_equilibrated(Mg) < 0


def _kw(key):
    return DYN if key == "dynamic" else {}


@pytest.mark.parametrize("key", ["aggregated", "per_vehicle", "sigma0", "dynamic"])
def test_genuine_certificates_pass(paper_design, certs, key):
    c = certs[key]
    chk = recheck(c, paper_design, ATTACK, **_kw(key))
    assert chk["holds"], chk
    if key != "dynamic":  # the dense oracle is the static S-procedure
        assert dense_ok(paper_design, c)


def _forgeries(c):
    n_d, n_g = c.multipliers_decay, c.multipliers_growth
    rng = np.random.default_rng(7)
    Q = rng.standard_normal((2, 2))
    Q = Q + Q.T
    out = {
        "alpha +1e-3 rel": {"alpha": c.alpha * (1 + 1e-3)},
        "alpha = 0.5": {"alpha": 0.5},
        "gamma -1e-3 rel": {"gamma": c.gamma * (1 - 1e-3)},
        "gamma = 0": {"gamma": 0.0},
        "P indefinite": {"P": c.P - (np.linalg.eigvalsh(c.P)[0] + 1e-3) * np.eye(2)},
        "P rotated": {"P": _rotate(c.P, 0.05)},
        "P moved 2%": {"P": c.P + 0.02 * np.linalg.norm(c.P) * Q / np.linalg.norm(Q)},
        "decay multipliers x10": {"multipliers_decay": 10 * n_d},
        "growth multipliers x0.1": {"multipliers_growth": 0.1 * n_g},
        "growth multipliers negative": {"multipliers_growth": -(n_g + 1e-3)},
        "budget inflated": {"budget": budget_bound(c.alpha, c.gamma) * (1 + 1e-6)},
    }
    if c.sigma == 0:  # κ = 0 there: the e block is not a condition, κ scaling is no claim
        for k in ("decay multipliers x10", "growth multipliers x0.1"):
            out.pop(k)
    return out


def _rotate(P, angle):
    R = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    return R @ P @ R.T


@pytest.mark.parametrize("key", ["aggregated", "per_vehicle", "sigma0", "dynamic"])
def test_every_forgery_is_rejected(paper_design, certs, key):
    c = certs[key]
    for name, change in _forgeries(c).items():
        forged = dataclasses.replace(c, **change)
        chk = recheck(forged, paper_design, ATTACK, **_kw(key))
        assert not chk["holds"], (key, name, chk)
        if key != "dynamic" and name != "budget inflated":
            assert not dense_ok(paper_design, forged), (key, name)


def test_forged_alpha_fails_the_lmi_itself(paper_design, certs):
    """Not only the bookkeeping: the decay LMI at the forged rate has a positive eigenvalue
    (kills the mutation 1 − α → 1 + α, which made α = 0.5 pass)."""
    c = certs["aggregated"]
    for a in (c.alpha * (1 + 1e-3), 0.5):
        chk = recheck(dataclasses.replace(c, alpha=a), paper_design, ATTACK)
        assert chk["decay_max_eig"] > 0
    chk = recheck(dataclasses.replace(c, gamma=c.gamma * (1 - 1e-3)), paper_design, ATTACK)
    assert chk["growth_max_eig"] > 0


def test_dynamic_band_is_checked(paper_design, certs):
    c = certs["dynamic"]
    lo = DYN["vartheta"]
    below = dataclasses.replace(c, multipliers_decay=np.full_like(c.multipliers_decay, 0.5 * lo))
    assert not recheck(below, paper_design, ATTACK, **DYN)["multipliers_ok"]
    hi = DYN["vartheta"] + DYN["theta"] * (DYN["rho"] + c.gamma)
    above = dataclasses.replace(c, multipliers_growth=np.full_like(c.multipliers_growth, 2 * hi))
    assert not recheck(above, paper_design, ATTACK, **DYN)["multipliers_ok"]


def test_recheck_rejects_malformed_certificates(paper_design, certs):
    c = certs["aggregated"]
    with pytest.raises(ValueError, match=r"certificate\.P"):
        recheck(dataclasses.replace(c, P=np.full((2, 2), np.nan)), paper_design, ATTACK)
    with pytest.raises(ValueError, match=r"certificate\.P"):
        recheck(dataclasses.replace(c, P=np.eye(3)), paper_design, ATTACK)
