"""``platoon_design.gains._decay_lmi``: the decay-rate LMI probed at ``α`` and the halving start."""

from __future__ import annotations

import cvxpy as cp
import pytest

from platoon_design import lmi
from platoon_design.errors import SolverError, SolverInaccurateWarning
from platoon_design.gains._decay_lmi import DecayProbe, first_feasible


def _problem():
    # feasible exactly when α ≤ 0.3 (x ≥ α and x ≤ 0.3)
    x = cp.Variable()
    a = cp.Parameter(nonneg=True)
    return cp.Problem(cp.Minimize(x), [x >= a, x <= 0.3]), a


def test_the_probe_counts_the_solves_and_records_each_outcome():
    prob, a = _problem()
    probe = DecayProbe(prob, a, "CLARABEL")
    assert probe(0.1) in lmi.OPTIMAL_STATUSES
    assert probe(0.5) is None
    assert probe.num_solves == 2
    assert probe.outcome[0.5] in lmi.INFEASIBLE_STATUSES
    assert probe.smallest() == (0.1, probe.outcome[0.1])


def test_a_solver_failure_is_raised_not_counted_as_not_certified(monkeypatch):
    """A failure proves nothing either way: SolverError, recorded (issue 24.3)."""
    prob, a = _problem()

    def fail(*args, **kw):
        raise SolverError("boom")

    monkeypatch.setattr(lmi, "solve", fail)
    probe = DecayProbe(prob, a, "CLARABEL")
    with pytest.raises(SolverError, match="boom"):
        probe(0.1)
    assert list(probe.outcome) == [0.1] and probe.outcome[0.1].startswith("solver failure: boom")
    assert probe.num_solves == 1 and probe.failures == 0


def test_undecided_absorbs_a_failure_and_the_report_warns(monkeypatch):
    """A search step may go on past a failure, but the result then says so (issue 24.3)."""
    prob, a = _problem()
    probe = DecayProbe(prob, a, "CLARABEL")
    assert probe.undecided(0.1) in lmi.OPTIMAL_STATUSES  # no failure: the plain answer
    margins = {}
    probe.report_failures(margins)
    assert margins == {}

    def fail(*args, **kw):
        raise SolverError("boom")

    monkeypatch.setattr(lmi, "solve", fail)
    assert probe.undecided(0.2) is None and probe.failures == 1
    with pytest.warns(SolverInaccurateWarning, match="1 of 2 solves"):
        probe.report_failures(margins)
    assert margins == {"solver_failures": 1}


@pytest.mark.parametrize(("limit", "expected"), [(0.1, (0.0625, 0.125)), (0.7, (0.5, 1.0))])
def test_first_feasible_halves_from_the_start(limit, expected):
    tried = []

    def feasible(x):
        tried.append(x)
        return ("ok", x) if x <= limit else None

    a, hi, res = first_feasible(feasible, 0.5, floor=1e-12)
    assert (a, hi) == expected and res == ("ok", a)
    assert tried == [0.5 / 2**k for k in range(len(tried))]


def test_first_feasible_stops_at_the_floor():
    tried = []
    a, hi, res = first_feasible(lambda x: tried.append(x), 0.5, floor=0.05)
    assert res is None and tried == [0.5, 0.25, 0.125, 0.0625] and (a, hi) == (0.03125, 0.0625)
