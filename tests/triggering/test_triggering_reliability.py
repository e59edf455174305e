"""Solver failures in the triggering certificates are never read as infeasibility (issue 12.7).

cvxpy's ``Problem.solve`` is monkeypatched to fail in each way a solver can: an exception,
an error status, an ``infeasible``/``unbounded`` status on the margin problem (feasible and
bounded by construction), NaN values with status ``optimal``, garbage values with status
``optimal``. Each must give :class:`SolverError`, never the mathematical answer "the trigger
threshold admits no certified decrease".
"""

from __future__ import annotations

import math

import cvxpy as cp
import numpy as np
import pytest

from platoon_design import InfeasibleDesignError, SolverError, Topology, design_gains
from platoon_design.triggering import design_triggering, largest_sigma

REAL_SOLVE = cp.Problem.solve


@pytest.fixture(scope="module")
def gd():
    return design_gains(Topology.bidirectional(6), xi=math.sqrt(0.98))


def _set(var, value):
    var.save_value(np.broadcast_to(np.asarray(value, dtype=float), var.shape).copy())


def _corrupt(prob, mode):
    if mode in ("solver_error", "unbounded", "infeasible", "infeasible_inaccurate"):
        prob._status = mode
        return
    for v in prob.variables():
        name = v.name()
        if mode == "nan":
            _set(v, np.nan)
        elif mode == "huge":
            _set(v, 1e308)
        elif mode == "P_not_psd":  # trace 2, margin 0.5 claimed, P indefinite
            _set(v, [[1.0, 1e3], [1e3, 1.0]] if name == "P" else 0.5)
        elif mode == "tau_overflow":  # a valid-looking P and t, multipliers that overflow numpy
            _set(v, np.eye(2) if name == "P" else 0.5 if name == "t" else 1e306)


def _patch(monkeypatch, mode, *, fails=lambda n: True):
    calls = {"n": 0}

    def fake(self, *args, **kwargs):
        calls["n"] += 1
        if not fails(calls["n"]):
            return REAL_SOLVE(self, *args, **kwargs)
        if mode == "raise":
            raise cp.error.SolverError("injected failure")
        out = REAL_SOLVE(self, *args, **kwargs)
        _corrupt(self, mode)
        return out

    monkeypatch.setattr(cp.Problem, "solve", fake)
    return calls


MODES = [
    "raise",
    "solver_error",
    "unbounded",
    "infeasible",
    "infeasible_inaccurate",
    "nan",
    "huge",
    "P_not_psd",
    "tau_overflow",
]


@pytest.mark.parametrize("multipliers", ["aggregated", "per_vehicle"])
@pytest.mark.parametrize("mode", MODES)
def test_every_solver_failure_is_a_solver_error(gd, monkeypatch, mode, multipliers):
    _patch(monkeypatch, mode)
    with pytest.raises(SolverError) as ei:
        design_triggering(gd, sigma=1e-6, multipliers=multipliers)
    assert "admits no certified decrease" not in str(ei.value)
    assert not isinstance(ei.value, InfeasibleDesignError)


@pytest.mark.parametrize("mode", ["raise", "unbounded", "nan"])
def test_other_entry_points_raise_solver_error(gd, monkeypatch, mode):
    _patch(monkeypatch, mode)
    with pytest.raises(SolverError):
        largest_sigma(gd, multipliers="aggregated")
    with pytest.raises(SolverError):
        design_triggering(gd, sigma=0.0, objective="max_budget", multipliers="aggregated")


def test_the_genuine_answer_is_still_infeasibility(gd):
    """Without injected failures a too large σ is infeasible, with the condition named."""
    with pytest.raises(InfeasibleDesignError, match="admits no certified decrease") as ei:
        design_triggering(gd, sigma=1e-2, multipliers="aggregated")
    assert ei.value.condition == "trigger threshold sigma (decay certificate)"


def test_a_failure_is_retried(gd, monkeypatch):
    """One failed call: the retry with more regularisation recovers, no failure is recorded."""
    clean = design_triggering(gd, sigma=1e-6, multipliers="aggregated")
    _patch(monkeypatch, "solver_error", fails=lambda n: n == 5)
    d = design_triggering(gd, sigma=1e-6, multipliers="aggregated")
    assert "failures" not in d.solver_stats.status
    assert d.alpha == pytest.approx(clean.alpha, rel=1e-4)


def test_failures_inside_a_bisection_are_conservative(gd, monkeypatch):
    """Solves 5-12 fail with their retries: the certificate is still valid, never better."""
    clean = design_triggering(gd, sigma=1e-6, multipliers="aggregated")
    calls = _patch(monkeypatch, "solver_error", fails=lambda n: 5 <= n <= 12)
    flaky = design_triggering(gd, sigma=1e-6, multipliers="aggregated")
    assert calls["n"] > 12
    assert "2 solver failures treated as not certified" in flaky.solver_stats.status
    assert 0 < flaky.alpha <= clean.alpha * (1 + 1e-6)
    assert flaky.gamma >= flaky.margins["gamma_spectral_bound"]  # rho(attacked)^2 - 1
    assert flaky.margins["decay_lmi_max_eig"] < 0 and flaky.margins["growth_lmi_max_eig"] < 0


# ---------------------------------------------------------------------------- issue 16.8
def test_one_follower_aggregated_equals_per_vehicle_and_the_spectral_oracle():
    """N = 1: both multiplier forms are the same LMI. At σ = 0 the best one-step quadratic α
    is 1 − ρ(A − BK)² (a dense eigenvalue computation here, not the package's)."""
    from platoon_design import GainAttack

    gd1 = design_gains(Topology.bidirectional(1))
    ag = design_triggering(gd1, sigma=0.0, multipliers="aggregated")
    pv = design_triggering(gd1, sigma=0.0, multipliers="per_vehicle")
    A, B, K = gd1.model.A, gd1.model.B, gd1.K
    h = float(gd1.topology.H[0, 0])
    rho = max(abs(np.linalg.eigvals(A - h * B @ K)))
    Kg = GainAttack().attacked_gain(K)
    rho_g = max(abs(np.linalg.eigvals(A - h * B @ Kg)))
    for d in (ag, pv):
        assert 1 - rho**2 >= d.alpha >= (1 - rho**2) * (1 - 2e-3)
        assert d.gamma >= rho_g**2 - 1 - 1e-12
        assert d.margins["decay_lmi_max_eig"] < 0 and d.margins["growth_lmi_max_eig"] < 0
    assert ag.alpha == pytest.approx(pv.alpha, rel=1e-5)
    assert ag.gamma == pytest.approx(pv.gamma, rel=1e-5)


def test_inaccurate_warning_points_at_the_callers_line(gd, monkeypatch):
    def inaccurate(self, *args, **kwargs):
        out = REAL_SOLVE(self, *args, **kwargs)
        if self.status == cp.OPTIMAL:
            self._status = cp.OPTIMAL_INACCURATE
        return out

    monkeypatch.setattr(cp.Problem, "solve", inaccurate)
    from platoon_design import SolverInaccurateWarning

    with pytest.warns(SolverInaccurateWarning) as rec:
        design_triggering(gd, sigma=1e-6, multipliers="aggregated")
    assert {w.filename for w in rec} == {__file__}


# ---------------------------------------------------------------------------- issue 12.8
@pytest.mark.parametrize("n", [1000, 3000])
def test_long_bd_platoon_certifies_the_gains_decay_at_sigma_zero(n):
    """BD, N ≥ 1000, Riccati gain (cond P ≈ 1e11 at N = 1000): the aggregated certificate at
    σ = 0 exists and reaches the spectral limit 1 − ρ² (computed here from H's tridiagonal
    eigenvalues with scipy and 2×2 eigenvalues with numpy, not with the package's solvers)."""
    import scipy.linalg as sla

    from platoon_design import GainAttack

    gdn = design_gains(Topology.bidirectional(n))
    H = gdn.topology.H
    H = H.toarray() if hasattr(H, "toarray") else np.asarray(H)
    lam = sla.eigh_tridiagonal(np.diag(H), np.diag(H, 1), eigvals_only=True)
    A, B, K = gdn.model.A, gdn.model.B, gdn.K
    Kg = GainAttack().attacked_gain(K)
    rho = max(max(abs(np.linalg.eigvals(A - x * B @ K))) for x in (lam[0], lam[-1]))
    rho_g = max(max(abs(np.linalg.eigvals(A - x * B @ Kg))) for x in (lam[0], lam[-1]))
    d = design_triggering(gdn, sigma=0.0, multipliers="aggregated")
    assert d.sigma == 0.0
    assert (1 - rho**2) * 0.99 <= d.alpha <= 1 - rho**2
    assert d.gamma >= rho_g**2 - 1 - 1e-12
    from platoon_design.triggering import recheck

    chk = recheck(_certificate_of(d), gdn, GainAttack())
    assert chk["num_blocks"] == n and chk["decay_max_eig"] < 0 and chk["growth_max_eig"] < 0


def _certificate_of(d):
    from platoon_design.triggering import Certificate

    return Certificate(
        sigma=d.sigma,
        scheme=d.scheme,
        multipliers=d.multipliers,
        alpha=d.alpha,
        gamma=d.gamma,
        budget=d.budget,
        P=d.P,
        multipliers_decay=d.multipliers_decay,
        multipliers_growth=d.multipliers_growth,
    )


def test_undecided_margin_is_not_infeasibility():
    """BD, N = 100, Riccati gain (cond P ≈ 1e7): at σ = 1e-15 the best margin is ≈ −1e-13,
    numerical noise next to the solver's accuracy; the answer is "undecided", a SolverError.

    Since the warm Riccati route takes the MARE's closed-form P (not the SDP's), Clarabel fails
    outright on this LMI instead of returning the −1e-13 margin: either way a SolverError that
    says the LMI could not be decided, never an InfeasibleDesignError."""
    gd100 = design_gains(Topology.bidirectional(100))
    with pytest.raises(SolverError, match=r"numerically undecided|could not be solved"):
        design_triggering(gd100, sigma=1e-15, attack=None, multipliers="aggregated")


def test_huge_sigma_is_infeasible_by_the_e_block(gd):
    """σλ_min(H)² ≥ 1: no P, κ make the e block negative definite (λ_min from numpy here);
    just below, the same argument does not apply and the LMI decides."""
    lam1 = float(np.linalg.eigvalsh(np.asarray(gd.topology.H, dtype=float))[0])
    for s in (1.0 / lam1**2, 1e12):
        with pytest.raises(InfeasibleDesignError, match=r"lambda_min\(H\)\^2") as ei:
            design_triggering(gd, sigma=s, multipliers="aggregated")
        assert ei.value.details["sigma_lambda_min_sq"] >= 1.0


def test_secure_consensus_with_a_huge_slack(gd):
    from platoon_design import AttackBudget
    from platoon_design.triggering import secure_consensus

    d = design_triggering(gd, sigma=0.0, multipliers="aggregated")
    v = secure_consensus(d, AttackBudget.paper_example1(), 1e12)
    assert v.constant == math.inf and not v.holds
