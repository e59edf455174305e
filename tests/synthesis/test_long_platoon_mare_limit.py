"""Issue 20 (item 1): on a long undirected platoon the general-model MARE SDP fails near
ξ = 1 (the window is ``(1 − O(1/N²), 1)``). That is a solver limit — the single-input MARE
has a solution for every ξ below the critical value 1/∏|λᵘ(A)| = 1 — so the Riccati route
falls back to a numpy Newton continuation of (14) (``MareNewtonPath``), says so in
``solver_stats`` and ``margins["mare_newton_fallback"]``, and certifies. Each certificate is
confirmed here by an independent dense check of the full ``nN×nN`` closed loop; when the
fallback fails too, the error is a ``SolverError`` with the ``method='lmi'`` hint, never
``InfeasibleDesignError`` ("no design exists").
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from platoon_design import PlatoonModel, Topology, design_gains
from platoon_design.errors import InfeasibleDesignError, SolverError
from platoon_design.gains import mare as mare_mod
from platoon_design.gains._xi import disc_window, xi_high
from platoon_design.gains.mare import MareNewtonPath, mare_residual, solve_mare

MODELS = {
    "lag": lambda: PlatoonModel.actuator_lag(0.2, tau=0.5),
    "zoh": lambda: PlatoonModel.zoh_double_integrator(0.2),
}


def _dense_decay(top, model, d):
    """``1 − λ_max(JᵀWJ, W)`` of the full closed loop ``J = I⊗A − H⊗BK`` with ``W = Π⊗P``,
    written here. A diagonal ``Π = diag(ε^{2·pos})`` is applied as the similarity
    ``J̃ = (D⊗I) J (D⁻¹⊗I)``, ``D = diag(ε^{pos})`` (entries ``J_ij ε^{pos_i − pos_j}``, no
    underflow); ``W`` then is ``I⊗P``."""
    n, k = top.n, model.n_states
    A, B, K = np.asarray(model.A), np.asarray(model.B), np.asarray(d.K, float)
    H = np.asarray(top.H, float)
    J = np.kron(np.eye(n), A) - np.kron(H, B @ K)
    if top.directed:
        assert d.weighting.kind == "diagonal"
        # PF in natural labels: the topological position of vehicle i is i (H lower triangular)
        assert np.allclose(np.triu(H, 1), 0.0)
        pos = np.repeat(np.arange(n, dtype=float), k)
        J = J * d.weighting.epsilon ** (pos[:, None] - pos[None, :])
    P = np.asarray(d.P, float)
    s = 1.0 / np.sqrt(np.diag(P))
    Ps = s[:, None] * P * s[None, :]  # the same generalized eigenvalues, balanced
    Js = (np.tile(1.0 / s, n)[:, None] * J) * np.tile(s, n)[None, :]
    W = np.kron(np.eye(n), Ps)
    mu = sla.eigh(Js.T @ W @ Js, W, eigvals_only=True)[-1]
    return 1.0 - float(mu)


@pytest.mark.parametrize("kind", ["BD", "PF"])
@pytest.mark.parametrize("name", list(MODELS))
def test_riccati_route_certifies_long_platoons(kind, name):
    model = MODELS[name]()
    top = (Topology.bidirectional if kind == "BD" else Topology.predecessor_following)(100)
    d = design_gains(top, model, method="riccati")
    assert d.method == "riccati" and d.decay_rate > 0
    dense = _dense_decay(top, model, d)
    # the certified rate holds on the full closed loop (float slack relative to the rate)
    assert dense >= d.decay_rate * (1 - 1e-6), (dense, d.decay_rate)
    # and is not far below what P certifies (the design reports its rate, not a crumb of it)
    assert d.decay_rate >= 0.5 * dense
    if kind == "BD":  # the window (1 − 1.2e-4, 1): the SDP failed, the fallback said so
        assert d.margins["mare_newton_fallback"] == 1.0
        assert "Newton" in d.solver_stats.solver and "SDP failed" in d.solver_stats.solver
        # P solves the MARE (14) at the design's ξ: residual recomputed here
        A, B, P, xi = np.asarray(model.A), np.asarray(model.B), np.asarray(d.P), d.xi
        G = A.T @ P @ B @ np.linalg.solve(B.T @ P @ B, B.T @ P @ A)
        R = P - A.T @ P @ A + (1 - xi * xi) * G - np.eye(model.n_states)
        assert np.linalg.norm(R) <= 1e-8 * np.linalg.norm(P)
        assert 1 - xi < 1.3e-4
    else:  # PF: a wide disc window, the SDP route as before
        assert "mare_newton_fallback" not in d.margins


def test_fallback_failure_is_a_solver_error_with_the_lmi_hint(monkeypatch):
    """When the Newton continuation fails as well, the error names both and keeps the hint."""
    model, bd = MODELS["zoh"](), Topology.bidirectional(100)

    def broken(self, xi):
        raise SolverError("forced failure")

    monkeypatch.setattr(MareNewtonPath, "solve", broken)
    with pytest.raises(SolverError) as exc:
        design_gains(bd, model)
    assert not isinstance(exc.value, InfeasibleDesignError)
    msg = str(exc.value)
    assert "method='lmi'" in msg and "admissible ξ window" in msg and "forced failure" in msg
    # the window it names is (15)'s, recomputed here from dense eigenvalues: c from the
    # extreme nonzero eigenvalues of L̄, the bound from those of H
    lbar = np.sort(np.linalg.eigvalsh(np.asarray(bd.Lbar, dtype=float)))
    lam = np.linalg.eigvalsh(np.asarray(bd.H, dtype=float))
    c = 0.5 * (lbar[1] + lbar[-1])
    low = max(1 - lam[0] / c, lam[-1] / c - 1)
    assert f"({low:.8g}, 1)" in msg and 1 - low < 2e-4  # a window of width 1.2e-4
    assert xi_high(model) == 1.0  # one input, ∏|λᵘ(A)| = 1: the MARE exists for ξ < 1


@pytest.mark.parametrize("g", [0.3, 1e-2, 1e-4, 1e-6])
def test_newton_path_matches_the_closed_form(g):
    """On the paper's model the closed form (a second method) is the maximal solution."""
    m = PlatoonModel(0.2)
    xi = float(np.sqrt(1 - g))
    P = MareNewtonPath(m, np.eye(2)).solve(xi)
    Pc = mare_mod.mare_closed_form(m, xi, None)
    assert np.linalg.norm(P - Pc) <= 1e-8 * np.linalg.norm(Pc)


@pytest.mark.parametrize("name", list(MODELS))
def test_newton_path_matches_the_fixed_point_iteration(name):
    """A second method on the three-/two-state models: the fixed-point iteration (slow but
    independent) at a ξ where it converges, and the SDP where it is accurate."""
    model = MODELS[name]()
    P = MareNewtonPath(model, np.eye(model.n_states)).solve(0.99)
    Pi = solve_mare(model, 0.99, method="iteration", tol=1e-14)
    assert np.linalg.norm(P - Pi) <= 1e-9 * np.linalg.norm(Pi)
    assert mare_residual(model, 0.99, None, P) < 1e-12


def test_the_mare_does_have_a_solution_there():
    """A second method (numpy fixed-point iteration) solves the MARE at a ξ of that window
    where the SDP failed: the refusal was the solver's, not the problem's. ZOH on BD(3)
    stands in for the numerics' shape (the same model, 1 − ξ² = 0.02) at a test's cost."""
    model = MODELS["zoh"]()
    P = solve_mare(model, 0.99, method="iteration", tol=1e-13)
    assert mare_residual(model, 0.99, None, P) < 1e-10 and np.linalg.eigvalsh(P)[0] > 0
    assert disc_window(Topology.predecessor_following(3), model)["high"] == 1.0


def test_newton_path_refuses_beyond_double_precision():
    """Past cond P ≈ 1e16 (lag model, 1 − ξ² = 1e-6) the continuation's P is indefinite in
    float: a SolverError, never an indefinite "solution" handed to the certificate."""
    model = MODELS["lag"]()
    with pytest.raises(SolverError, match=r"indefinite|positive-definite cone"):
        MareNewtonPath(model, np.eye(3)).solve(float(np.sqrt(1 - 1e-6)))


def test_fallback_design_round_trips_through_json():
    """The fallback's design is an ordinary GainDesign: from_dict re-checks and reads it back;
    a decay claimed 2x the certified one is refused there."""
    import json

    from platoon_design.errors import SerializationError
    from platoon_design.gains.synthesis import GainDesign

    d = design_gains(Topology.bidirectional(100), MODELS["zoh"]())
    data = json.loads(json.dumps(d.to_dict()))
    back = GainDesign.from_dict(data)
    assert back == d and back.margins["mare_newton_fallback"] == 1.0
    data["decay_rate"] = 2 * d.decay_rate
    with pytest.raises((SerializationError, InfeasibleDesignError)):
        GainDesign.from_dict(data)
