"""attack_tolerance front end (tolerance.api): input parsing and named errors."""

from __future__ import annotations

import numpy as np
import pytest

from platoon_design import Topology, design_gains
from platoon_design.attacks import AttackBudget, AttackSequence, GainAttack
from platoon_design.tolerance import (
    DwellTime,
    attack_tolerance,
    tolerance_sweep,
)


def test_bad_input_is_named(bd3):
    _, gd = bd3
    ref = AttackSequence.reference()
    with pytest.raises(TypeError, match="gain_design"):
        attack_tolerance(gd.K, attack=ref)
    with pytest.raises(ValueError, match="family"):
        attack_tolerance(gd, attack=ref, family="dwel")
    with pytest.raises(TypeError, match="AttackBudget"):
        attack_tolerance(gd, attack=ref, family="average")
    with pytest.raises(TypeError, match="DwellTime or an AttackSequence"):
        attack_tolerance(gd, attack=AttackBudget.paper_example1())
    with pytest.raises(ValueError, match="triggering"):
        attack_tolerance(gd, -1e-3, attack=ref)
    with pytest.raises(ValueError, match="method"):
        attack_tolerance(gd, attack=ref, method="dense")
    with pytest.raises(ValueError, match="initial_state"):
        attack_tolerance(gd, attack=ref, initial_state=np.zeros((3, 2)))
    with pytest.raises(ValueError, match="targets name unknown"):
        attack_tolerance(gd, attack=(ref, GainAttack(targets=(7,))))
    with pytest.raises(TypeError):
        attack_tolerance(gd, attack=ref, beem=3)  # misspelt option

    class Dynamic:
        scheme = "dynamic"
        sigma = 1e-3

    with pytest.raises(ValueError, match="dynamic triggering"):
        attack_tolerance(gd, Dynamic(), attack=ref)
    with pytest.raises(ValueError, match="over"):
        tolerance_sweep(gd, attack=ref, over="kv", values=[3.0])


def test_trigger_objects_are_read_by_their_scheme(bd3):
    _, gd = bd3

    class Static:  # what StaticTrigger / TriggeringDesign expose
        scheme = "static"
        sigma = 1e-6
        gain_design = gd

    a = attack_tolerance(gd, Static(), attack=DwellTime(12, 88), one_step=False)
    assert a.sigma == 1e-6

    class Periodic:
        scheme = "periodic"

    b = attack_tolerance(gd, Periodic(), attack=DwellTime(12, 88), one_step=False)
    assert b.sigma == 0.0

    other = design_gains(Topology.bidirectional(3), xi=0.99)
    Static.gain_design = other
    with pytest.raises(ValueError, match="designed for the gain"):
        attack_tolerance(gd, Static(), attack=DwellTime(12, 88))


def test_module_does_not_import_the_simulator_at_import_time():
    import ast
    import pathlib

    import platoon_design.tolerance as tol

    for path in pathlib.Path(tol.__file__).parent.glob("*.py"):
        tree = ast.parse(path.read_text())
        for node in tree.body:  # module level only; lazy imports inside functions are fine
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                names = [getattr(node, "module", "") or ""] + [a.name for a in node.names]
                assert not any("simulation" in x for x in names), (path.name, names)


def test_bad_initial_state_and_options_are_named(bd3):
    _, gd = bd3
    ref = AttackSequence.reference()
    with pytest.raises(TypeError, match="initial_state"):
        attack_tolerance(gd, attack=ref, initial_state="abc")
    with pytest.raises(TypeError, match="initial_state"):
        attack_tolerance(gd, attack=ref, initial_state=[["a", "b"]] * 4)
    with pytest.raises(TypeError, match="options"):
        attack_tolerance(gd, attack=ref, options={"full_max": 3})


def _fake_solve(status, *, values):
    """A stand-in for cvxpy.Problem.solve that reports ``status`` (and leaves values unset)."""

    def solve(self, *args, **kwargs):
        self._status = status
        if values is not None:
            for v in self.variables():
                v._value = np.full(v.shape, values)  # bypass the setter: garbage on purpose
        return 0.0

    return solve


#: The Clarabel status standing for each cvxpy status of the fakes (direct route).
_CLARABEL_NAME = {
    "solver_error": "NumericalError",
    "unbounded_inaccurate_or_unknown": "MaxIterations",
    "optimal": "Solved",
    "infeasible": "PrimalInfeasible",
}


def _fake_clarabel(status, *, values, real=None, every=None):
    """A stand-in for ``clarabel.DefaultSolver`` reporting ``status`` (cvxpy's name) with the
    solution ``values`` (``real``/``every``: only every ``every``-th solve is faked)."""
    calls = {"n": 0}

    class Fake:
        def __init__(self, P, q, A, b, cones, settings):
            calls["n"] += 1
            self.args = (P, q, A, b, cones, settings)
            self.n = q.size
            self.fake = every is None or calls["n"] % every == 0

        def solve(self):
            if not self.fake:
                return real(*self.args).solve()

            class Sol:
                pass

            sol = Sol()
            sol.status = _CLARABEL_NAME[status]
            sol.x = np.full(self.n, np.nan if values is None else values)
            return sol

    return Fake


def _inject(monkeypatch, route, status, values):
    """Fault every solve of the route: cvxpy's ``Problem.solve`` or Clarabel directly."""
    import clarabel
    import cvxpy as cp

    from platoon_design.tolerance import _clarabel

    if route == "cvxpy":
        monkeypatch.setattr(_clarabel, "ENABLED", False)
        monkeypatch.setattr(cp.Problem, "solve", _fake_solve(status, values=values))
    else:
        monkeypatch.setattr(clarabel, "DefaultSolver", _fake_clarabel(status, values=values))


@pytest.mark.parametrize(
    ("status", "values"),
    [("solver_error", None), ("unbounded_inaccurate_or_unknown", None), ("optimal", np.nan)],
    ids=["solver_error", "unknown status", "optimal with NaN"],
)
@pytest.mark.parametrize(
    ("family", "route"),
    [("dwell", "cvxpy"), ("dwell", "clarabel"), ("average", "clarabel")],
    ids=["dwell-cvxpy", "dwell-clarabel", "average-clarabel"],
)  # the cvxpy route (other solvers) shares its solve and checks with the dwell family
def test_solver_failure_raises_instead_of_reading_as_open(
    bd3, monkeypatch, status, values, family, route
):
    from platoon_design.errors import SolverError

    _, gd = bd3
    attack = DwellTime(12, 88) if family == "dwell" else AttackBudget.paper_example1()
    _inject(monkeypatch, route, status, values)
    with pytest.raises(SolverError, match="episode certificate"):
        attack_tolerance(gd, attack=attack, family=family, one_step=False)


@pytest.mark.parametrize("route", ["cvxpy", "clarabel"])
def test_infeasible_status_is_still_not_certified(bd3, monkeypatch, route):
    """The check is not a blanket error: 'infeasible' keeps meaning 'not certified'."""
    _, gd = bd3
    _inject(monkeypatch, route, "infeasible", None)
    res = attack_tolerance(gd, attack=DwellTime(12, 88), one_step=False, max_gap=64)
    assert res.certified_budget is None and res.status in ("open", "falsified")
    assert res.solver_stats.status == "infeasible" and res.solver_stats.num_solves > 0


@pytest.mark.parametrize("route", ["cvxpy", "clarabel"])
def test_some_failed_solves_warn_and_are_noted(bd3, monkeypatch, route):
    """Every other solve fails: the bracket goes on, warns, and says so in its notes."""
    import clarabel
    import cvxpy as cp

    from platoon_design.errors import SolverInaccurateWarning
    from platoon_design.tolerance import _clarabel

    _, gd = bd3
    real = cp.Problem.solve
    real_clarabel = clarabel.DefaultSolver
    calls = {"n": 0}

    def flaky(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] % 2 == 0:
            self._status = "solver_error"
            return 0.0
        return real(self, *args, **kwargs)

    if route == "cvxpy":
        monkeypatch.setattr(_clarabel, "ENABLED", False)
        monkeypatch.setattr(cp.Problem, "solve", flaky)
    else:
        fake = _fake_clarabel("solver_error", values=None, real=real_clarabel, every=2)
        monkeypatch.setattr(clarabel, "DefaultSolver", fake)
    with pytest.warns(SolverInaccurateWarning, match="not certified"):
        res = attack_tolerance(gd, attack=DwellTime(12, 88), one_step=False)
    assert any("failed on" in n for n in res.notes)
    monkeypatch.setattr(cp.Problem, "solve", real)
    monkeypatch.setattr(clarabel, "DefaultSolver", real_clarabel)
    clean = attack_tolerance(gd, attack=DwellTime(12, 88), one_step=False)
    assert not any("failed on" in n for n in clean.notes)
    if res.certified_budget is not None:  # what was certified is certified (re-checked)
        assert all(c.valid for c in res.certificates)


def test_sweep_forwards_every_option_of_attack_tolerance():
    """tolerance_sweep hands its options to attack_tolerance by name: same names, same
    defaults, and nothing but the swept inputs of its own."""
    import inspect

    from platoon_design.tolerance import attack_tolerance, tolerance_sweep
    from platoon_design.tolerance.api import _FORWARDED

    one = inspect.signature(attack_tolerance).parameters
    sweep = inspect.signature(tolerance_sweep).parameters
    own = {"gain_design", "triggering", "attack", "over", "values"}
    assert set(sweep) == _FORWARDED | own
    for name in _FORWARDED:
        assert sweep[name].default == one[name].default, name
        assert sweep[name].kind is inspect.Parameter.KEYWORD_ONLY, name
