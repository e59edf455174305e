"""The largest-σ search of the modal certificate ends, and its back-off never leaves ``α > 0``.

Two counting tests (no timing): the geometric descent below the closed-form σ limit stops at
``_DESCENT_FLOOR`` times the limit it started from, and the decay back-off of
``certify_modal`` tries rates in ``(α*/2, α*)`` only. Before the fix the descent's floor moved
with the bracket and the search ran to the underflow of σ (470 σ levels and 3756 solves at BD, N = 200, over
15 minutes on BD, N = 1000); the back-off's last step was ``α = −0.64·α*``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from platoon_design import Topology, design_gains
from platoon_design.errors import InfeasibleDesignError
from platoon_design.triggering.modal import certify as certify_mod
from platoon_design.triggering.modal import largest_sigma_modal
from platoon_design.triggering.modal import search as search_mod
from platoon_design.triggering.modal.frequency import mode_sigma_limit


@pytest.fixture(scope="module")
def bd6():
    return design_gains(Topology.bidirectional(6), xi=0.98**0.5)


def test_descent_stops_at_its_floor_and_returns_the_sigma0_certificate(bd6, monkeypatch):
    """Every σ > 0 refused: the search tries σ down to the floor, then returns σ = 0."""
    tried = []
    real = search_mod._SigmaSearch.attempt

    def attempt(self, sig):
        tried.append(sig)
        return real(self, sig) if sig == 0 else None

    monkeypatch.setattr(search_mod._SigmaSearch, "attempt", attempt)
    c = largest_sigma_modal(bd6.topology, bd6)
    assert c.sigma == 0 and c.alpha > 0
    lam = np.linalg.eigvalsh(np.asarray(bd6.topology.H, float))
    hi = float(mode_sigma_limit(np.asarray(bd6.K, float), lam, model=bd6.model).min())
    positive = [s for s in tried if s > 0]
    # hi(1 − 1e-3), then hi/2, hi/8, ... while above the floor
    k = math.floor(math.log(0.5 / search_mod._DESCENT_FLOOR) / math.log(4)) + 1
    assert len(positive) == 1 + k, (len(positive), k)
    assert min(positive) >= hi * search_mod._DESCENT_FLOOR
    assert min(positive) < 4 * hi * search_mod._DESCENT_FLOOR


def test_decay_backoff_tries_positive_rates_down_to_half_the_limit():
    alphas = []

    class Refuses:
        def solve(self, sigma, alpha, gamma, solver):
            alphas.append(alpha)

    a_star = 3e-5
    with pytest.raises(InfeasibleDesignError, match="not certified"):
        certify_mod._decay_solution(Refuses(), 1e-6, a_star, None, "CLARABEL")
    assert all(a_star * 0.5 <= a < a_star for a in alphas), alphas
    assert alphas[-1] == pytest.approx(0.5 * a_star, rel=1e-12)
    assert np.all(np.diff(alphas) < 0)
