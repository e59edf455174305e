"""The bucket automaton of Assumption 2 (tolerance.automata)."""

from __future__ import annotations

import pytest

from platoon_design.tolerance.automata import bucket_lattice, budget_automaton


def test_budget_automaton_lattice_is_exact_for_rational_tau0():
    aut = budget_automaton(3.0, 0.12, 0.2, max_levels=400)
    assert aut.info["tau_eff"] == pytest.approx(0.12, abs=1e-12)
    assert aut.info["a"] == 3 and aut.info["u"] == 22
    lat = bucket_lattice(0.12, 15.0, 150)  # fewer levels allowed: conservative 1/8
    assert lat["tau_eff"] == pytest.approx(0.125) and lat["tau_eff"] >= 0.12
    for tau, Z in ((0.005, 23.0), (0.3, 15.0), (0.9, 15.0)):  # always a valid coarse lattice
        lat = bucket_lattice(tau, Z, 200)
        assert lat["levels"] <= 200 and lat["tau_eff"] >= tau - 1e-15
        assert lat["a"] * lat["h"] >= tau - 1e-12 and lat["u"] * lat["h"] <= 1 - tau + 1e-12
