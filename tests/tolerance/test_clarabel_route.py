"""Issue 22.3: the episode SDPs handed to Clarabel directly give the bracket of the former
cvxpy route, and the closed-form one-step bound the value of the former SVD route.

Both former routes stay callable (``_clarabel.ENABLED = False``, ``one_step.CLOSED_FORM =
False``); each case runs ``attack_tolerance`` on both and compares the two ends of the
bracket (integer gaps, or ``τ₀`` on the bisection's grid: a different feasibility verdict
anywhere would move them) and the certificates' re-checked margins to the solver's digits.
The cases cover the three forms of the LMIs: the 2×2 second-order-cone form (modal, two
states, ``σ = 0``), the PSD form (full form of a directed ``H``; 3×3 lag modes) and the
lifted S-procedure (``σ > 0``).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from platoon_design import GainAttack, PlatoonModel, Topology, design_gains
from platoon_design.attacks import AttackBudget, AttackSequence
from platoon_design.tolerance import DwellTime, ToleranceOptions, _clarabel, attack_tolerance
from platoon_design.tolerance import one_step as one_step_mod
from platoon_design.tolerance._loops import attacked_gain, modal_loops, pnorm_sq


def _both(gd, *args, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        new = attack_tolerance(gd, *args, **kw)
        _clarabel.ENABLED = False
        try:
            old = attack_tolerance(gd, *args, **kw)
        finally:
            _clarabel.ENABLED = True
    return new, old


def _gd(top, model=None):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if model is None:
            return design_gains(top, xi=0.98**0.5)
        return design_gains(top, model)


CASES = {
    "BD6-paper-soc": lambda: (
        _gd(Topology.bidirectional(6)),
        (),
        {"attack": AttackSequence.reference(), "one_step": False},
    ),
    "PF4-full-psd": lambda: (
        _gd(Topology.predecessor_following(4), PlatoonModel(0.2)),
        (),
        {"attack": DwellTime(6, 30), "one_step": False},
    ),
    "BD3-lag-psd": lambda: (
        _gd(Topology.bidirectional(3), PlatoonModel.actuator_lag(0.2, tau=0.5)),
        (),
        {"attack": (DwellTime(3, 6), GainAttack(attacked_kv=-6.0)), "one_step": False},
    ),
    "BD3-lifted": lambda: (
        _gd(Topology.bidirectional(3)),
        (1e-6,),
        {"attack": DwellTime(4, 20), "one_step": False, "segment": 4},
    ),
    "BD3-average": lambda: (
        _gd(Topology.bidirectional(3)),
        (),
        {
            "attack": AttackBudget.paper_example1(),
            "family": "average",
            "tol": 0.05,
            "max_levels": 60,
            "one_step": False,
            "options": ToleranceOptions(word_search=None),
        },
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_direct_route_gives_the_cvxpy_bracket(case):
    gd, args, kw = CASES[case]()
    new, old = _both(gd, *args, **kw)
    assert new.certificates and old.certificates
    assert new.certified_class == old.certified_class
    assert new.falsified_class == old.falsified_class
    assert new.certified_budget == old.certified_budget
    assert new.status == old.status
    assert [c.block for c in new.certificates] == [c.block for c in old.certificates]
    for a, b in zip(new.certificates, old.certificates, strict=True):
        assert a.valid and b.valid
        assert a.klass == b.klass and a.edges == b.edges
        # the node matrices are the solver's (any feasible point); the re-checked
        # contractions agree to the interior-point method's tolerance
        assert a.margin == pytest.approx(b.margin, rel=0.5, abs=1e-6)


def test_direct_data_are_the_lmis_entry_by_entry():
    """The assembled ``A x`` equals the edge inequalities written with numpy for a random
    point (each PSD cone unpacked from its scaled upper triangle)."""
    from platoon_design.tolerance.automata import dwell_automaton
    from platoon_design.tolerance.sdp import DirectSDP

    gd = _gd(Topology.bidirectional(4), PlatoonModel.actuator_lag(0.2, tau=0.5))
    Kg = attacked_gain(gd.K, GainAttack(attacked_kv=-6.0))
    loops = modal_loops(gd.topology, gd.model, gd.K, Kg)
    aut = dwell_automaton(3, 5, 2, segment=None)
    factors = np.linspace(0.9, 1.1, len(aut.edges))
    sdp = DirectSDP(loops, [1, 2], aut, np.ones(len(aut.edges)), 0.0, "CLARABEL")
    A, b = sdp.data.matrix(factors)
    rng = np.random.default_rng(0)
    x = rng.standard_normal(sdp.data.n_vars)
    s = b - A @ x
    iu, ju = np.triu_indices(3)
    order = np.lexsort((iu, ju))  # upper triangle column by column
    iu, ju = iu[order], ju[order]
    scale = np.where(iu == ju, 1.0, np.sqrt(2.0))
    row = 0
    nodes = {}
    for blk in (1, 2):
        P = sdp._values(x, blk)
        nodes[blk] = P
        for q in range(len(aut.nodes)):  # P_q − I ⪰ 0
            want = (P[q] - np.eye(3))[iu, ju] * scale
            np.testing.assert_allclose(s[row : row + 6], want, atol=1e-12)
            row += 6
        for k, (src, dst, kind, length, _l) in enumerate(aut.edges):
            M = loops.G[blk] if kind == "G" else np.linalg.matrix_power(loops.S[blk], length)
            Y = factors[k] * P[src] - M.T @ P[dst] @ M
            np.testing.assert_allclose(s[row : row + 6], Y[iu, ju] * scale, atol=1e-10)
            row += 6
    assert row == s.size


@pytest.mark.parametrize("n", [3, 6])
def test_closed_form_one_step_bound_is_the_svd_route(n):
    gd = _gd(Topology.bidirectional(n))
    Kg = attacked_gain(gd.K, GainAttack())
    loops = modal_loops(gd.topology, gd.model, gd.K, Kg)
    rng = np.random.default_rng(n)
    for b in range(loops.blocks):
        S = loops.S[b]
        for x, y in rng.normal(0.0, 2.0, size=(5, 2)):  # μ at random factors, both ways
            L = np.array([[1.0, 0.0], [x, np.exp(y)]])
            P = (L @ L.T)[None]
            want = float(pnorm_sq(S[None], P, P)[0])
            # both lose digits with the condition number of P (up to e^{2|y|} here)
            assert one_step_mod._mu2(S, x, np.exp(y)) == pytest.approx(want, rel=1e-9)
        new = one_step_mod._one_step_block(S, loops.G[b])
        old = one_step_mod._one_step_block_svd(S, loops.G[b])
        assert new == pytest.approx(old, rel=1e-9, abs=1e-13)
