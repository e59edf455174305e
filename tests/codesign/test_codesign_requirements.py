"""co_design's requirements checked against independent references (issue 23).

* the spectral budget limit of the screen against the closed form
  ``r < ln(1/(1−α)) / (ln(1/(1−α)) + ln(1+γ))`` with ``1 − α = ρ²``, ``1 + γ = ρ_g²`` and
  ``ρ``, ``ρ_g`` the spectral radii of the dense closed loops ``I⊗A − H⊗BK`` (``K``, ``K_g``);
  every certified one-step budget stays below it;
* ``objective="max_budget"`` with a required budget: a design below it is never returned
  (brute force: each candidate gain certified on its own);
* ``max_consensus_time``: the winner is, among the ranked designs that reach consensus in
  time (re-simulated here), the one with the fewest broadcasts.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from platoon_design import GainAttack, PlatoonModel, Topology
from platoon_design.codesign import co_design
from platoon_design.codesign.search import _budget_limit
from platoon_design.errors import InfeasibleDesignError
from platoon_design.simulation import StaticTrigger, simulate
from platoon_design.triggering.modal import certify_modal

TOP = Topology.bidirectional(3)
ATTACK = GainAttack(attacked_kv=5.0)  # destabilises every gain below (rho_g > 1)
GAINS = [[0.267, 1.369], [0.5, 2.0], [1.0, 3.0]]


def dense_rho(top, model, K) -> float:
    J = np.kron(np.eye(top.n), model.A) - np.kron(top.H, model.B @ np.asarray(K, dtype=float))
    return float(np.abs(np.linalg.eigvals(J)).max())


def closed_form_limit(top, model, K, Kg) -> float:
    one_minus_alpha = dense_rho(top, model, K) ** 2
    one_plus_gamma = dense_rho(top, model, Kg) ** 2
    a, g = math.log(1.0 / one_minus_alpha), math.log(one_plus_gamma)
    return a / (a + g)


@pytest.mark.parametrize("K", GAINS)
def test_spectral_budget_limit_is_the_closed_form_and_bounds_the_certificate(K):
    model = PlatoonModel()
    K = np.array([K])
    Kg = ATTACK.attacked_gain(K)
    assert dense_rho(TOP, model, K) < 1 < dense_rho(TOP, model, Kg)
    want = closed_form_limit(TOP, model, K, Kg)
    lam = np.sort(np.asarray(TOP.eigenvalues, dtype=float))
    assert _budget_limit(model, K, Kg, lam) == pytest.approx(want, rel=1e-10)
    # a one-step certificate (common V, decay on safe, growth on attacked steps) cannot
    # certify more than the spectral limit
    cert = certify_modal(TOP, K, sigma=0.0, attack=ATTACK, objective="max_budget")
    assert 0 < cert.budget <= want * (1 + 1e-9)


def test_max_budget_never_returns_a_design_below_the_required_budget():
    model = PlatoonModel()
    # brute force: every candidate certified on its own, and its spectral limit
    certified = {}
    for K in GAINS:
        Ka = np.array([K])
        b = certify_modal(TOP, Ka, sigma=0.0, attack=ATTACK, objective="max_budget").budget
        certified[tuple(K)] = (b, closed_form_limit(TOP, model, Ka, ATTACK.attacked_gain(Ka)))
    best_b, best_limit = max(certified.values())
    # a requirement between the best certified budget and its spectral limit: the screen
    # keeps that gain (limit > r), the certificate does not cover r, so nothing qualifies
    r = 0.5 * (best_b + best_limit)
    assert best_b < r < best_limit
    with pytest.raises(InfeasibleDesignError, match="required budget"):
        co_design(TOP, attack=ATTACK, budget=r, objective="max_budget", gain=GAINS)
    # a requirement that some candidates meet: the winner covers it and is the best of them
    r2 = 0.5 * sorted(b for b, _ in certified.values())[0]
    d = co_design(TOP, attack=ATTACK, budget=r2, objective="max_budget", gain=GAINS, steps=50)
    assert d.covered and d.budget > r2
    assert d.budget == pytest.approx(best_b, rel=1e-6)


def test_max_consensus_time_prefers_the_designs_in_time():
    """The fewest broadcasts wins among the designs that reach consensus by max_consensus_time."""
    gains = [[0.2, 1.0], [0.5, 2.0], [1.0, 3.0]]
    x0 = np.array([[0.0, 20.0], [-22.0, 18.0], [-41.0, 23.0], [-60.0, 20.0]])
    max_ct = 20.0
    d = co_design(
        TOP,
        attack=None,
        gain=gains,
        candidates=3,
        steps=300,
        initial_states=x0,
        max_consensus_time=max_ct,
    )
    rows = d.search["ranking"]
    assert len(rows) == 3
    sims = []
    for row in rows:  # re-simulate every ranked design at its certified sigma
        r = simulate(
            TOP,
            np.array([row["K"]]),
            trigger=StaticTrigger(row["sigma"]),
            steps=300,
            initial_state=x0,
        )
        b, ct = float(r.average_count), float(r.consensus_time(rule="stays"))
        assert b == pytest.approx(row["broadcasts"]["no_attack"])
        assert ct == pytest.approx(row["consensus_time"]["no_attack"])
        sims.append((b, ct, row["K"]))
    fewest = min(sims)
    in_time = [s for s in sims if s[1] <= max_ct]
    # the test means something: the design with the fewest broadcasts overall is late, and
    # another one is in time
    assert fewest[1] > max_ct and in_time
    want = min(in_time)
    assert d.K.ravel().tolist() == pytest.approx(want[2])
    assert d.consensus_time["no_attack"] <= max_ct


def test_consensus_rule_stays_is_not_a_first_dip():
    """``consensus_rule``: "stays" (default) counts consensus from the time after which the
    error stays below the tolerance; "first" is the paper's first dip. Each is re-simulated
    here, and on this slow gain the two differ (so a ranking that used the other rule fails)."""
    x0 = np.array([[0.0, 20.0], [-22.0, 18.0], [-41.0, 23.0], [-60.0, 20.0]])
    K = [[0.2, 1.0]]
    out = {}
    for rule in ("stays", "first"):
        d = co_design(TOP, attack=None, gain=K, steps=300, initial_states=x0, consensus_rule=rule)
        assert d.search["consensus_rule"] == rule
        r = simulate(TOP, d.K, trigger=StaticTrigger(d.sigma), steps=300, initial_state=x0)
        want = r.consensus_time(rule=rule)
        assert d.consensus_time["no_attack"] == pytest.approx(want)
        out[rule] = want
        # by hand: max_i |v_i - v_0| over time, the two rules written out
        err = np.abs(r.states[:, 1:, 1] - r.states[:, :1, 1]).max(axis=1)
        below = err < 1e-2
        k = int(np.argmax(below)) if rule == "first" else int(np.flatnonzero(~below)[-1] + 1)
        assert want == pytest.approx(k * r.sampling_time)
    assert out["first"] < out["stays"]
    with pytest.raises(ValueError, match="consensus_rule"):
        co_design(TOP, attack=None, gain=K, steps=300, consensus_rule="last")


def test_consensus_rule_on_the_per_scenario_route():
    """The ZOH model ranks scenario by scenario (simulate_general): the same two rules."""
    from platoon_design.simulation.general import _FixedGain, simulate_general

    model = PlatoonModel.zoh_double_integrator(0.2)
    x0 = np.array([[0.0, 20.0], [-22.0, 18.0], [-41.0, 23.0], [-60.0, 20.0]])
    K = [[0.2, 1.0]]
    out = {}
    for rule in ("stays", "first"):
        d = co_design(
            TOP, model=model, attack=None, gain=K, steps=300, initial_states=x0,
            consensus_rule=rule,
        )  # fmt: skip
        r = simulate_general(
            TOP, _FixedGain(d.K, model), trigger=StaticTrigger(d.sigma), steps=300,
            initial_state=x0,
        )  # fmt: skip
        err = np.abs(r.states[:, 1:, 1] - r.states[:, :1, 1]).max(axis=1)
        below = err < 1e-2
        k = int(np.argmax(below)) if rule == "first" else int(np.flatnonzero(~below)[-1] + 1)
        assert d.consensus_time["no_attack"] == pytest.approx(k * model.sampling_time)
        out[rule] = k
    assert out["first"] < out["stays"]
