"""platoon_design.lmi: status buckets, solve(), and the numpy re-check helpers.

References are independent of the module: cvxpy's own status constants, closed-form
eigenvalues of small matrices, and scipy's generalised symmetric eigensolver.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
import scipy.linalg as sla

from platoon_design import lmi
from platoon_design.errors import SolverError, SolverInaccurateWarning

ALL_STATUSES = (
    cp.OPTIMAL,
    cp.OPTIMAL_INACCURATE,
    cp.INFEASIBLE,
    cp.INFEASIBLE_INACCURATE,
    cp.UNBOUNDED,
    cp.UNBOUNDED_INACCURATE,
    cp.SOLVER_ERROR,
    cp.USER_LIMIT,
    "infeasible_or_unbounded",
)


def test_buckets_are_disjoint_frozensets_of_cvxpy_statuses():
    buckets = (lmi.OPTIMAL_STATUSES, lmi.INACCURATE_STATUSES, lmi.INFEASIBLE_STATUSES)
    for b in buckets:
        assert isinstance(b, frozenset)
    assert not (buckets[0] & buckets[1] or buckets[0] & buckets[2] or buckets[1] & buckets[2])
    assert lmi.OPTIMAL_STATUSES == {cp.OPTIMAL}
    assert lmi.INACCURATE_STATUSES == {cp.OPTIMAL_INACCURATE}
    assert lmi.INFEASIBLE_STATUSES == {cp.INFEASIBLE, cp.UNBOUNDED}
    # an inaccurate infeasibility proves nothing: a solver failure (issue 24.3)
    assert lmi.INACCURATE_INFEASIBLE_STATUSES == {cp.INFEASIBLE_INACCURATE, cp.UNBOUNDED_INACCURATE}
    assert not lmi.INACCURATE_INFEASIBLE_STATUSES & (buckets[0] | buckets[1] | buckets[2])
    # cvxpy's "infeasible_or_unbounded" proves neither: it is a solver failure here
    assert "infeasible_or_unbounded" in cp.settings.INF_OR_UNB
    assert lmi.classify("infeasible_or_unbounded") == "error"
    # cvxpy's "solution present" set is the first two buckets plus "user_limit" (an iteration
    # or time cap: a point that did not converge), which is a solver failure here
    assert set(cp.settings.SOLUTION_PRESENT) == buckets[0] | buckets[1] | {cp.USER_LIMIT}
    assert lmi.classify(cp.USER_LIMIT) == "error"


@pytest.mark.parametrize("status", (*ALL_STATUSES, None, ""))
def test_classify_every_status(status):
    expected = (
        "optimal"
        if status == cp.OPTIMAL
        else "inaccurate"
        if status == cp.OPTIMAL_INACCURATE
        else "infeasible"
        if status in (cp.INFEASIBLE, cp.UNBOUNDED)
        else "error"
    )
    assert lmi.classify(status) == expected


def _psd_problem(c: float):
    """``min t`` s.t. ``[[t, 1], [1, c]] ⪰ 0``: optimum ``t = 1/c`` (Schur complement)."""
    X = cp.Variable((2, 2), symmetric=True)
    t = X[0, 0]
    return cp.Problem(cp.Minimize(t), [X >> 0, X[0, 1] == 1, X[1, 1] == c]), t


def test_solve_optimal_matches_closed_form():
    prob, t = _psd_problem(4.0)
    ok, status, dt = lmi.solve(prob, "CLARABEL", what="a 2x2 test LMI")
    assert ok and status == cp.OPTIMAL and dt >= 0
    assert t.value == pytest.approx(0.25, rel=1e-6)


def test_solve_infeasible_is_reported_not_raised():
    x = cp.Variable()
    prob = cp.Problem(cp.Minimize(x), [x >= 1, x <= 0])
    ok, status, _ = lmi.solve(prob, "CLARABEL", what="an infeasible test problem")
    assert not ok and status in lmi.INFEASIBLE_STATUSES


def _fake_status(monkeypatch, status, *, raise_exc=False, value=0.0):
    """``Problem.solve`` replaced: it reports ``status`` and fills every variable with
    ``value`` (``None``: leaves them unset)."""
    calls = []

    def fake_solve(self, *args, **kwargs):
        calls.append(kwargs)
        if raise_exc:
            raise cp.error.SolverError("injected failure")
        self._status = status
        for v in self.variables():
            v.save_value(None if value is None else np.full(v.shape, value))
        return 0.0

    monkeypatch.setattr(cp.Problem, "solve", fake_solve)
    monkeypatch.setattr(cp.Problem, "status", property(lambda self: self._status))
    return calls


@pytest.mark.parametrize(
    "status",
    [
        cp.SOLVER_ERROR,
        cp.USER_LIMIT,
        "infeasible_or_unbounded",
        None,
        cp.INFEASIBLE_INACCURATE,
        cp.UNBOUNDED_INACCURATE,
    ],
)
def test_solve_error_statuses_raise_solver_error(monkeypatch, status):
    prob, _ = _psd_problem(4.0)
    _fake_status(monkeypatch, status)
    with pytest.raises(SolverError, match="a 2x2 test LMI"):
        lmi.solve(prob, "CLARABEL", what="a 2x2 test LMI")


@pytest.mark.parametrize("status", [cp.OPTIMAL, cp.OPTIMAL_INACCURATE])
@pytest.mark.parametrize("value", [np.nan, np.inf, None])
def test_solution_with_non_finite_values_is_a_solver_error(monkeypatch, status, value):
    """A solution status whose values are missing or not finite is a solver fault (24.3)."""
    prob, _ = _psd_problem(4.0)
    _fake_status(monkeypatch, status, value=value)
    with pytest.raises(SolverError, match="non-finite values"):
        lmi.solve(prob, "CLARABEL", what="a 2x2 test LMI", warn=False)


def test_solve_exception_becomes_solver_error(monkeypatch):
    prob, _ = _psd_problem(4.0)
    _fake_status(monkeypatch, None, raise_exc=True)
    with pytest.raises(SolverError, match="injected failure"):
        lmi.solve(prob, "CLARABEL", what="a 2x2 test LMI")


def test_solve_inaccurate_warns_unless_told_not_to(monkeypatch):
    prob, _ = _psd_problem(4.0)
    _fake_status(monkeypatch, cp.OPTIMAL_INACCURATE)
    with pytest.warns(SolverInaccurateWarning, match="a 2x2 test LMI"):
        ok, status, _ = lmi.solve(prob, "CLARABEL", what="a 2x2 test LMI")
    assert ok and status == cp.OPTIMAL_INACCURATE
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ok, _, _ = lmi.solve(prob, "CLARABEL", what="a 2x2 test LMI", warn=False)
    assert ok


def test_solve_passes_options_and_warm_start(monkeypatch):
    prob, _ = _psd_problem(4.0)
    calls = _fake_status(monkeypatch, cp.OPTIMAL)
    lmi.solve(prob, "CLARABEL", what="x", options={"static_regularization_constant": 1e-7})
    lmi.solve(prob, "CLARABEL", what="x", warm_start=True)
    assert calls[0] == {
        "solver": "CLARABEL",
        "warm_start": False,
        "static_regularization_constant": 1e-7,
    }
    assert calls[1] == {"solver": "CLARABEL", "warm_start": True}


def test_check_solver():
    assert lmi.check_solver("clarabel") == "CLARABEL"
    with pytest.raises(TypeError, match="solver"):
        lmi.check_solver(3)
    with pytest.raises(ValueError, match="installed cvxpy solvers"):
        lmi.check_solver("NO_SUCH_SOLVER")


def test_sym_min_eig_against_closed_form():
    M = np.array([[2.0, 3.0], [1.0, 2.0]])  # symmetric part [[2, 2], [2, 2]]: eigenvalues 0, 4
    assert np.array_equal(lmi.sym(M), [[2.0, 2.0], [2.0, 2.0]])
    assert lmi.min_eig(M) == pytest.approx(0.0, abs=1e-14)
    stack = np.stack([np.diag([3.0, 5.0]), np.diag([-1.0, 7.0])])
    assert lmi.min_eig(stack) == -1.0


def test_generalized_max_eig_against_scipy():
    rng = np.random.default_rng(0)
    A = rng.standard_normal((4, 4))
    M = A + A.T
    R = rng.standard_normal((4, 4))
    P = R @ R.T + 4 * np.eye(4)
    ref = sla.eigh(M, P, eigvals_only=True)[-1]
    assert lmi.generalized_max_eig(M, P) == pytest.approx(ref, rel=1e-12)


def test_solver_stats_round_trip():
    s = lmi.SolverStats("CLARABEL", "optimal", 3, 0.5)
    assert lmi.SolverStats.from_dict(s.to_dict()) == s


def test_installed_solvers_read_once(monkeypatch):
    """check_solver asks cvxpy for the installed solvers once per process (issue 16.10)."""
    monkeypatch.setattr(lmi, "_INSTALLED", None)
    calls = []
    real = cp.installed_solvers

    def counting():
        calls.append(1)
        return real()

    monkeypatch.setattr(cp, "installed_solvers", counting)
    for _ in range(3):
        assert lmi.check_solver("clarabel") == "CLARABEL"
    with pytest.raises(ValueError, match="installed cvxpy solvers"):
        lmi.check_solver("NO_SUCH_SOLVER")
    assert len(calls) == 1
    assert lmi.installed_solvers() == real()


def test_generalized_max_eigs_is_generalized_max_eig_bitwise():
    rng = np.random.default_rng(3)
    X = rng.standard_normal((3, 3))
    P = X @ X.T + 3 * np.eye(3)
    Ms = [lmi.sym(rng.standard_normal((3, 3))) for _ in range(4)]
    got = lmi.generalized_max_eigs(Ms, P)
    assert got == [lmi.generalized_max_eig(M, P) for M in Ms]
    # against an independent reference: scipy's generalized symmetric eigensolver
    ref = [sla.eigh(M, P, eigvals_only=True)[-1] for M in Ms]
    assert np.allclose(got, ref, rtol=1e-12, atol=1e-12)
