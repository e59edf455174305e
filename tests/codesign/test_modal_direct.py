"""The modal LMI handed to Clarabel directly (issue 22.3) against the cvxpy route.

Same problem, two routes: the margin ``t`` agrees to solver precision on decay-only and
joint problems, at ``σ > 0`` and ``σ = 0`` (feasible and infeasible rates), and a solution of
the direct route passes the numpy re-check of the blocks it came from.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from platoon_design import GainAttack, PlatoonModel, Topology
from platoon_design.triggering.modal import _direct
from platoon_design.triggering.modal.blocks import _Blocks

K = np.array([[0.267, 1.369]])
LAM = np.sort(Topology.bidirectional(3).eigenvalues)
CASES = [  # sigma, alpha, gamma, joint
    (1e-4, 0.004, None, False),
    (1e-4, 0.5, None, False),  # AlmostSolved (cvxpy: optimal_inaccurate)
    (1e-4, 0.05, None, False),  # not certified: t < 0
    (0.0, 0.01, None, False),
    (0.0, 0.2, None, False),  # beyond the σ = 0 decay limit: t < 0, P̃ ⪰ I binds
    (1e-4, 0.003, 0.4, True),
    (0.0, 0.01, 0.3, True),
]


@pytest.fixture(scope="module")
def blocks():
    Kg = GainAttack().attacked_gain(K)
    return _Blocks(PlatoonModel(), K, Kg, LAM)


#: every case in the τ_d = 1 form, the σ > 0 ones also in the free-multiplier form
FORMS = [(c, False) for c in CASES] + [(c, True) for c in CASES if c[0] > 0]


@pytest.mark.parametrize(
    ("case", "free"), FORMS, ids=[f"{c}-{'free' if f else 'tau1'}" for c, f in FORMS]
)
def test_direct_route_matches_cvxpy(blocks, case, free, monkeypatch):
    sigma, alpha, gamma, joint = case
    prob = blocks.problem(sigma, joint)
    got = _direct.solve(prob, sigma, alpha, gamma, free=free)
    monkeypatch.setattr(_direct, "ENABLED", False)
    ref = prob._solve_form(sigma, alpha, gamma, "CLARABEL", free=free)
    cvx = prob._build(free)
    t_ref = float(cvx.t.value)
    assert got is not None
    t_direct, Pt, tau, tau_d, _, status = got
    assert status in ("optimal", "optimal_inaccurate")
    # the normalisation of each form holds: P̃_j ⪰ I at σ = 0 and in the free form (τ_d ≥ 0
    # a variable), P̃_j ⪰ t·I with τ_d = 1 otherwise
    floor = 1.0 if (sigma == 0 or free) else min(t_direct, 1.0)
    assert np.linalg.eigvalsh(Pt).min() >= floor - 1e-6
    assert (tau_d is not None) == free and (tau_d is None or tau_d >= 0)
    exact = status == "optimal" and cvx.prob.status == "optimal"
    assert t_direct == pytest.approx(t_ref, rel=1e-6 if exact else 1e-4, abs=1e-7)
    if ref is not None and t_direct > 1e-6:  # a certificate: its LMIs hold by numpy
        s = math.sqrt(sigma)
        td = 0.0 if sigma == 0 else (tau_d if free else 1.0)
        M = blocks.numeric("nom", Pt, td, s, 1.0 - alpha)
        k = M.shape[1] if sigma > 0 else blocks.nx
        assert np.linalg.eigvalsh(M[:, :k, :k]).max() < 0
        assert np.linalg.eigvalsh(Pt).min() > 0
        if joint:
            Mg = blocks.numeric("att", Pt, tau if sigma > 0 else 0.0, s, 1.0 + gamma)
            assert np.linalg.eigvalsh(Mg[:, :k, :k]).max() < 0
