"""Per-vehicle certificate, warm route (issue 16.12): the figures of the plain bisection route
to its tolerance, and every certificate re-checked independently of the solver.

The warm route (``certify``'s default for per-vehicle multipliers) starts its brackets from
the aggregated certificate and shrinks them by secant / gallop steps; the plain route
(``certificates._certify(..., warm=False)``) is the bisection it replaces. Speed is measured
in ``benchmarks/bench_triggering.py --per-vehicle``, not here.
"""

from __future__ import annotations

import numpy as np
import pytest
import triggering_oracles as O

from platoon_design import GainAttack, Topology, design_gains
from platoon_design.triggering import certificates as C
from platoon_design.triggering import recheck, spectral_limits
from platoon_design.triggering import search as S
from platoon_design.triggering._warm import _shrink

ATTACK = GainAttack()  # attacked k_v = 3.25, every follower


def _kw(**kw):
    base = {
        "sigma": 0.0,
        "attack": None,
        "scheme": "static",
        "multipliers": "per_vehicle",
        "objective": "max_decay",
        "required_budget": None,
        "rho": None,
        "vartheta": None,
        "theta": None,
        "solver": "CLARABEL",
        "tol": 1e-6,
    }
    base.update(kw)
    return base


def _gd(name, n, method):
    top = {"BD": Topology.bidirectional, "BDL": Topology.bidirectional_leader}[name](n)
    return design_gains(top, method=method)


CASES = {
    "BD4-lmi": (("BD", 4, "lmi"), _kw(sigma=1e-6, attack=ATTACK)),
    "BDL5-riccati": (("BDL", 5, "riccati"), _kw(sigma=1e-4, attack=ATTACK)),
    "BD4-partial": (("BD", 4, "lmi"), _kw(sigma=1e-6, attack=GainAttack(targets=(3, 4)))),
    "BDL4-decay-only": (("BDL", 4, "lmi"), _kw(sigma=1e-4)),
}


@pytest.fixture(scope="module")
def routes():
    out = {}
    for key, (spec, kw) in CASES.items():
        gd = _gd(*spec)
        out[key] = (gd, kw, C._certify(gd, warm=False, **kw), C._certify(gd, warm=True, **kw))
    return out


def _dense_max_eigs(gd, attack, c):
    """Largest (equilibrated) eigenvalues of both S-procedure LMIs rebuilt with np.kron."""
    n = gd.topology.n
    A, B, H = gd.model.A, gd.model.B, gd.topology.H
    Kv = O.gains_per_vehicle(gd.K, None, None, n)
    out = [
        O.max_eig_equilibrated(
            O.dense_sprocedure(A, B, H, Kv, c.P, c.multipliers_decay, c.sigma, 1 - c.alpha)
        )
    ]
    if attack is not None:
        mask = attack.target_mask(n)
        Kva = O.gains_per_vehicle(gd.K, attack.attacked_gain(gd.K), mask, n)
        out.append(
            O.max_eig_equilibrated(
                O.dense_sprocedure(A, B, H, Kva, c.P, c.multipliers_growth, c.sigma, 1 + c.gamma)
            )
        )
    return out


@pytest.mark.parametrize("key", list(CASES))
def test_warm_route_equals_plain_route(routes, key):
    """α to the decay bisection's tolerance (tol·α_max, twice: both routes stop within it);
    γ and the budget to 10⁻⁵ relative (γ is taken at α(1 − 10⁻³), so the α tolerance moves it)."""
    gd, kw, old, new = routes[key]
    assert new.multipliers == old.multipliers == "per_vehicle"
    a_tol = 2 * kw["tol"] * max(spectral_limits(gd, kw["attack"])["alpha_max"], 1e-3) + 1e-9
    assert abs(new.alpha - old.alpha) <= a_tol
    if kw["attack"] is None:
        assert new.gamma is None and old.gamma is None
        return
    assert abs(new.gamma - old.gamma) <= 1e-5 * old.gamma
    assert abs(new.budget - old.budget) <= 1e-5 * old.budget


@pytest.mark.parametrize("key", list(CASES))
def test_warm_route_certificate_rechecks(routes, key):
    """The new route's certificate holds: numpy re-check, and the 4N×4N LMIs rebuilt with np.kron."""
    gd, kw, _old, new = routes[key]
    chk = recheck(new, gd, kw["attack"])
    assert chk["holds"], chk
    assert new.margins["decay_lmi_max_eig"] < 0
    assert all(m < 0 for m in _dense_max_eigs(gd, kw["attack"], new))


def test_warm_route_uses_fewer_large_solves(routes):
    """The point of the route: fewer 4N×4N solves (counted without the aggregated hints)."""
    gd = routes["BD4-lmi"][0]
    counts = {}
    for warm in (False, True):
        fam = C._Family(gd, ATTACK, "per_vehicle", "static", None, None, None, "CLARABEL")
        search = S._Search(fam, 1e-6, warm=warm)
        alpha, _ = search.max_alpha(1e-6)
        search.min_gamma(1e-6, alpha * (1 - S._DECAY_SLACK))
        counts[warm] = search.stats["num_solves"]
    assert counts[True] < 0.5 * counts[False]


def test_wrong_hint_costs_solves_not_correctness(monkeypatch):
    """A hint is solved again, never trusted: a hint that is far too optimistic (α at the
    spectral limit, γ at its lower limit) still gives the plain route's certificate."""
    gd = _gd("BD", 4, "lmi")
    kw = _kw(sigma=1e-6, attack=ATTACK)
    old = C._certify(gd, warm=False, **kw)
    lim = spectral_limits(gd, ATTACK)

    def bogus(self, what, *args, growth=True):
        if what == "max_alpha":
            return lim["alpha_max"], {"at": (lim["alpha_max"] * (1 - 1e-9), None)}
        if what == "min_gamma":
            return lim["gamma_min"], {"at": (args[1], lim["gamma_min"])}
        return None

    monkeypatch.setattr(S._Search, "_hint", bogus)
    new = C._certify(gd, warm=True, **kw)
    assert recheck(new, gd, ATTACK)["holds"]
    a_tol = 2e-6 * max(lim["alpha_max"], 1e-3) + 1e-9
    assert abs(new.alpha - old.alpha) <= a_tol
    assert abs(new.gamma - old.gamma) <= 1e-5 * old.gamma


def test_warm_largest_sigma_equals_plain_route():
    """objective="max_sigma" (no budget): the largest σ agrees to the 10⁻³ of the log bisection."""
    gd = _gd("BD", 3, "lmi")
    kw = _kw(sigma=None, attack=ATTACK, objective="max_sigma")
    old = C._certify(gd, warm=False, **kw)
    new = C._certify(gd, warm=True, **kw)
    assert abs(new.sigma - old.sigma) <= 1.0011e-3 * old.sigma
    assert recheck(new, gd, ATTACK)["holds"]


# ----------------------------------------------------------------------------- the shrink step
def _probe_linear(root, calls, saturate=None):
    def probe(x):
        calls.append(x)
        t = root - x
        if saturate is not None and t > 0:
            t = min(t, saturate)  # a joint LMI: the other block caps the margin
        return (x < root, t, x)

    return probe


@pytest.mark.parametrize("secant", [True, False])
@pytest.mark.parametrize("root", [0.123456789, 0.5, 0.999])
def test_shrink_brackets_the_root(secant, root):
    """Invariants of the bisection: certified at lo, not at hi, hi − lo within the width."""
    calls: list = []
    w = 1e-7
    lo, hi = _shrink(
        _probe_linear(root, calls, 1e-9),
        0.0,
        1.0,
        lambda a, b: w,
        [(0.0, 1e-9, True)],
        "ok",
        secant=secant,
    )
    assert lo < root <= hi and hi - lo <= w
    assert len(calls) <= 2 * np.ceil(np.log2(1.0 / w))  # never much worse than bisection


def test_shrink_secant_is_fast_on_a_smooth_margin():
    """A smooth margin (decay LMI): a few solves where bisection needs log2(1/w) = 24."""
    calls: list = []
    root = 0.3141592
    lo, hi = _shrink(
        _probe_linear(root, calls), 0.3, 1.0, lambda a, b: 1e-7, [(0.3, root - 0.3, True)], "ok"
    )
    assert lo < root <= hi and hi - lo <= 1e-7
    assert len(calls) <= 6


def test_shrink_gallop_finds_a_close_root_in_few_solves():
    """Start a few tolerances from the root (the hint): gallop, then bisect a short bracket."""
    calls: list = []
    w = 1e-7
    root = 0.2 + 5 * w
    lo, hi = _shrink(
        _probe_linear(root, calls, 1e-12),
        0.2,
        1.0,
        lambda a, b: w,
        [(0.2, 1e-12, True)],
        "ok",
        secant=False,
    )
    assert lo < root <= hi and hi - lo <= w
    assert len(calls) <= 7
