"""Gain synthesis: paper values, Lemma 1 tightness, MARE cross-checks, certificates, errors."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest
from conftest import full_closed_loop, topology_family

from platoon_design import (
    GainDesign,
    InfeasibleDesignError,
    PlatoonModel,
    SolverError,
    Topology,
    certified_decay,
    design_gains,
    is_stable,
    solve_mare,
    spectral_radius,
    stability_region,
    xi_window,
)
from platoon_design.gains.synthesis import mare_residual, verify_certificate

XI_PAPER = math.sqrt(0.98)
FAMILY = topology_family()


def rho_dense(topology, model, K):
    return float(np.max(np.abs(np.linalg.eigvals(full_closed_loop(topology, model, K)))))


# ----------------------------------------------------------------------------- the paper
def test_paper_gain(paper_design):
    # paper prints [0.1259, 2.5252]; notes give 6 decimals
    np.testing.assert_allclose(paper_design.K, [[0.125942, 2.525188]], atol=5e-7)
    np.testing.assert_allclose(paper_design.K, [[0.1259, 2.5252]], atol=5e-5)
    P = paper_design.P
    np.testing.assert_allclose([P[0, 0], P[0, 1], P[1, 0]], [100.252, 992.519, 992.519], atol=5e-4)
    assert abs(P[1, 1] - 19701.87) < 5e-3
    assert paper_design.xi == XI_PAPER


def _mare_fixed_point(T: float, xi2: float, iters: int = 400_000) -> np.ndarray:
    """The MARE (14) by plain fixed-point iteration, written here (independent of the package)."""
    A = np.array([[1.0, T], [0.0, 1.0]])
    B = np.array([[0.0], [T]])
    P = np.eye(2)
    for _ in range(iters):
        APB = A.T @ P @ B
        P_new = A.T @ P @ A - (1 - xi2) * APB @ APB.T / (B.T @ P @ B).item() + np.eye(2)
        if np.max(np.abs(P_new - P)) <= 1e-10 * np.max(np.abs(P_new)):
            return P_new
        P = P_new
    return P


def test_paper_P_equals_an_independent_fixed_point_iteration(paper_design):
    # the notes' P = [[100.252, 992.519], [992.519, 19701.87]], recomputed here
    P_ref = _mare_fixed_point(0.2, 0.98)
    np.testing.assert_allclose(paper_design.P, P_ref, rtol=1e-6)
    np.testing.assert_allclose(P_ref, [[100.252, 992.519], [992.519, 19701.87]], atol=5e-3)


def test_paper_xi_window_closed_forms(bd6):
    # BD with N followers: λ_j(H) = 2 − 2cos((2j − 1)π/(2N + 1)); L̄ (a path of N + 1 nodes):
    # λ̄_k = 2 − 2cos((k − 1)π/(N + 1)). (15) binds at the smallest λ(H): ξ > 1 − λ_1/2.
    n = 6
    lam1 = 2 - 2 * math.cos(math.pi / (2 * n + 1))
    lamN = 2 - 2 * math.cos((2 * n - 1) * math.pi / (2 * n + 1))
    lb2, lbN = 2 - 2 * math.cos(math.pi / (n + 1)), 2 - 2 * math.cos(n * math.pi / (n + 1))
    win = xi_window(bd6)
    assert win["low_15"] == pytest.approx(max(1 - lam1 / 2, lamN / 2 - 1), rel=1e-12)
    assert win["low_15"] == pytest.approx(math.cos(math.pi / 13), rel=1e-12)  # = 0.970942
    r = lb2 / lbN
    assert win["rhs_13"] == pytest.approx((1 + r) / (1 - r), rel=1e-12)  # = 1.1099
    r = lam1 / lamN
    assert xi_window(bd6, spectrum="pinned")["rhs_13"] == pytest.approx(
        (1 + r) / (1 - r), rel=1e-12
    )


def test_paper_xi_window(bd6):
    win = xi_window(bd6)
    assert abs(win["low"] - 0.970942) < 5e-7 and win["high"] == 1.0
    assert abs(win["low_15"] - 0.970942) < 5e-7  # (15) binds for BD
    assert abs(win["rhs_13"] - 1.1099) < 5e-5  # (13) with L̄ as written
    assert abs(xi_window(bd6, spectrum="pinned")["rhs_13"] - 1.0313) < 5e-5  # the paper's number
    # (15) window ends: 2(1 − ξ), 2(1 + ξ) since λ̄2 + λ̄N+1 = 4
    assert abs(win["center"] - 2.0) < 1e-12


@pytest.mark.parametrize("scale", [1e-3, 0.5, 1.0, 7.0, 1e4])
def test_gain_independent_of_W_scale(bd6, paper_design, scale):
    d = design_gains(bd6, xi=XI_PAPER, W=scale)
    np.testing.assert_allclose(d.K, paper_design.K, rtol=1e-6)
    np.testing.assert_allclose(d.P / scale, paper_design.P, rtol=1e-6)


def test_lemma1_bounds_paper(paper_design, switched6, model):
    kp = paper_design.kp
    assert abs(paper_design.attack_threshold_kv - 2.66447) < 5e-6
    assert abs(stability_region(switched6, model, kp).kv_high - 3.83225) < 5e-6
    # the paper prints 2.67 and 3.85: the first is within its rounding (2.66447 -> 2.66, and
    # 2.67 is 0.0055 away), the second is a slip (3.83225 is 0.018 away from 3.85)
    assert abs(paper_design.attack_threshold_kv - 2.67) < 0.006
    assert abs(stability_region(switched6, model, kp).kv_high - 3.85) > 0.01


def test_paper_attack_spectral_radii(paper_design, bd6, switched6, model):
    Kg = paper_design.K + np.array([[0.0, 3.25 - paper_design.kv]])
    assert spectral_radius(bd6, model, Kg) > 1.0
    # notes: ρ = 0.99222 on the switched topology, computed with the paper's printed gain
    # [0.1259, 3.25]; our unrounded kp gives 0.992214
    assert abs(spectral_radius(switched6, model, [[0.1259, 3.25]]) - 0.99222) < 5e-6
    assert abs(rho_dense(switched6, model, [[0.1259, 3.25]]) - 0.99222) < 5e-6
    assert abs(spectral_radius(switched6, model, Kg) - rho_dense(switched6, model, Kg)) < 1e-12
    # notes: ρ = 1.4433 at kv = 3.25 on BD; every λ > 3.089 is unstable (λ5, λ6)
    assert abs(spectral_radius(bd6, model, Kg) - 1.4433) < 5e-5
    rho_each = [
        np.max(np.abs(np.linalg.eigvals(model.A - lam * model.B @ Kg))) for lam in bd6.eigenvalues
    ]
    unstable = [lam for lam, r in zip(bd6.eigenvalues, rho_each, strict=True) if r > 1]
    np.testing.assert_allclose(unstable, bd6.eigenvalues[4:])
    assert all(lam > 3.089 for lam in unstable)


# ----------------------------------------------------------------------------- Lemma 1
@pytest.mark.parametrize("name", ["BD6", "BDL6", "switched6", "range3_N10", "weighted5"])
def test_lemma1_matches_spectral_radius_grid(name, model):
    topo = FAMILY[name]
    kps = np.linspace(-0.2, 1.0, 13)
    kvs = np.linspace(-0.5, 4.0, 19)
    for kp in kps:
        reg = stability_region(topo, model, kp)
        for kv in kvs:
            K = np.array([[kp, kv]])
            assert (rho_dense(topo, model, K) < 1 - 1e-12) == reg.contains(kv) or abs(
                rho_dense(topo, model, K) - 1
            ) < 1e-9


@pytest.mark.parametrize("name", ["BD6", "BDL6", "switched6", "range3_N10", "star8", "weighted5"])
@pytest.mark.parametrize("kp", [0.05, 0.125942, 0.4])
def test_lemma1_tight_at_upper_bound(name, kp, model):
    topo = FAMILY[name]
    hi = stability_region(topo, model, kp).kv_high
    assert rho_dense(topo, model, [[kp, hi - 1e-6]]) < 1
    assert rho_dense(topo, model, [[kp, hi + 1e-6]]) > 1
    lo = stability_region(topo, model, kp).kv_low
    assert rho_dense(topo, model, [[kp, lo + 1e-6]]) < 1
    assert rho_dense(topo, model, [[kp, lo - 1e-6]]) > 1


# ----------------------------------------------------------------------------- endpoint lemma
@pytest.mark.parametrize("seed", range(5))
def test_spectral_radius_endpoints_equal_all_eigenvalues(seed, model):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 15))
    links = {(i, i + 1) for i in range(n)}
    links |= {tuple(sorted(map(int, rng.choice(n + 1, 2, replace=False)))) for _ in range(n)}
    topo = Topology.from_edges(n, sorted(links))
    for _ in range(40):
        K = np.array([[rng.uniform(-0.5, 2.0), rng.uniform(-1.0, 6.0)]])
        assert abs(spectral_radius(topo, model, K) - rho_dense(topo, model, K)) < 1e-9
        assert is_stable(topo, model, K) == (rho_dense(topo, model, K) < 1)


# ----------------------------------------------------------------------------- MARE
@pytest.mark.parametrize("xi2", [0.5, 0.9, 0.95, 0.98, 0.995])
@pytest.mark.parametrize("W", [None, 3.0, [[2.0, 0.3], [0.3, 0.5]]])
def test_mare_sdp_matches_iteration(xi2, W, model):
    xi = math.sqrt(xi2)
    P_sdp = solve_mare(model, xi, W)
    P_it = solve_mare(model, xi, W, method="iteration")
    assert np.linalg.norm(P_sdp - P_it) / np.linalg.norm(P_it) < 1e-6
    assert mare_residual(model, xi, W, P_it) < 1e-10
    P_cf = solve_mare(model, xi, W, method="closed_form")
    assert np.linalg.norm(P_cf - P_it) / np.linalg.norm(P_it) < 1e-9


@pytest.mark.parametrize("T", [0.05, 0.2, 1.0])
def test_mare_other_sampling_times(T):
    m = PlatoonModel(T)
    P1 = solve_mare(m, 0.9, None)
    P2 = solve_mare(m, 0.9, None, method="iteration")
    assert np.linalg.norm(P1 - P2) / np.linalg.norm(P2) < 1e-6


# ----------------------------------------------------------------------------- designs
METHODS = ["riccati", "lmi"]


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("name", list(FAMILY))
def test_design_certificate_holds_on_all_eigenvalues(method, name, model):
    topo = FAMILY[name]
    try:
        d = design_gains(topo, method=method)
    except InfeasibleDesignError as exc:
        # the riccati route needs a non-empty ξ window: that is a property of the topology
        assert method == "riccati" and "window" in str(exc)
        win = xi_window(topo)
        assert win["low"] >= win["high"]
        return
    assert d.decay_rate > 0
    # interior eigenvalues too (convexity lemma), with an independent dense check
    for lam in topo.eigenvalues:
        M = model.A - lam * model.B @ d.K
        gap = np.linalg.eigvalsh((1 - d.decay_rate) * d.P - M.T @ d.P @ M)[0]
        assert gap > -1e-9 * np.linalg.norm(d.P, 2)
    # the certified decay is consistent with the true spectral radius: α ≤ 1 − ρ²
    rho = rho_dense(topo, model, d.K)
    assert abs(d.spectral_radius - rho) < 1e-9
    assert d.decay_rate <= 1 - rho**2 + 1e-9
    # V decreases along the true closed loop
    Acl = full_closed_loop(topo, model, d.K)
    rng = np.random.default_rng(0)
    x = rng.standard_normal((2 * topo.n, 200))
    IP = np.kron(np.eye(topo.n), d.P)
    V0 = np.einsum("ik,ij,jk->k", x, IP, x)
    x1 = Acl @ x
    V1 = np.einsum("ik,ij,jk->k", x1, IP, x1)
    assert np.all(V1 <= (1 - d.decay_rate) * V0 * (1 + 1e-9))


def test_riccati_xi_search_maximises_decay(bd6):
    d = design_gains(bd6)
    win = d.xi_window
    assert win["low"] < d.xi < win["high"]
    grid = np.linspace(win["low"] + 1e-6, 1 - 1e-6, 400)
    best_grid = max(
        certified_decay(bd6, None, design_gains(bd6, xi=x).K, design_gains(bd6, xi=x).P)
        for x in grid[::20]
    )
    assert d.decay_rate >= best_grid - 1e-9
    assert d.decay_rate >= design_gains(bd6, xi=XI_PAPER).decay_rate


def test_lmi_beats_or_matches_riccati(bd6):
    assert design_gains(bd6, method="lmi").decay_rate >= design_gains(bd6).decay_rate - 1e-4


def test_lmi_decay_is_near_optimal_over_gains(bd6, model):
    """Brute force over a (kp, kv) grid: no gain has 1 − ρ² much above the LMI's α.

    Since any quadratic certificate obeys α ≤ 1 − ρ², the best 1 − ρ² over gains bounds
    the best certified α from above; the LMI should get within a modest factor.
    """
    d = design_gains(bd6, method="lmi")
    kp, kv = np.meshgrid(np.linspace(0.01, 1.0, 120), np.linspace(0.05, 2.7, 120))
    best = 1 - spectral_radius(bd6, model, d.K) ** 2
    for a, b in zip(kp.ravel(), kv.ravel(), strict=True):
        best = max(best, 1 - spectral_radius(bd6, model, [[a, b]]) ** 2)
    assert d.decay_rate <= best + 1e-9
    assert d.decay_rate >= 0.5 * best


@pytest.mark.parametrize("g", [0.2, 0.5])
def test_attack_margin(bd6, model, g):
    d = design_gains(bd6, method="lmi", attack_margin=g)
    assert d.attack_margin == g
    Kg = d.K + np.array([[0.0, g]])
    assert rho_dense(bd6, model, Kg) < 1
    assert certified_decay(bd6, model, Kg, d.P) >= d.decay_rate - 1e-12
    assert d.attack_threshold_kv > d.kv + g


def test_attack_margin_infeasible(bd6):
    with pytest.raises(InfeasibleDesignError, match="Lemma 1"):
        design_gains(bd6, method="lmi", attack_margin=5.0)


def test_corrupted_certificate_fails_check(paper_design, bd6, model):
    verify_certificate(bd6, model, paper_design.K, paper_design.P, paper_design.decay_rate * 0.999)
    P_bad = paper_design.P.copy()
    P_bad[0, 1] = P_bad[1, 0] = P_bad[0, 1] * 1.05
    with pytest.raises(InfeasibleDesignError, match="certificate"):
        verify_certificate(bd6, model, paper_design.K, P_bad, paper_design.decay_rate)
    with pytest.raises(InfeasibleDesignError, match="certificate"):
        verify_certificate(
            bd6, model, paper_design.K, paper_design.P, paper_design.decay_rate * 1.01
        )


def test_json_round_trip(paper_design):
    for d in (paper_design, design_gains(paper_design.topology, method="lmi")):
        back = GainDesign.from_dict(json.loads(json.dumps(d.to_dict())))
        assert back == d
        np.testing.assert_array_equal(back.K, d.K)
        assert repr(back) == repr(d)
    assert "GainDesign(method='riccati', K=[0.125942, 2.52519], xi=0.9899494937" in repr(
        paper_design
    )


def test_large_platoon_design_uses_extremes_only():
    topo = Topology.bidirectional(10_000)
    d = design_gains(topo, method="lmi")
    assert "H" not in topo.__dict__
    assert d.decay_rate > 0 and d.spectral_radius < 1


# ----------------------------------------------------------------------------- errors
@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        ({"xi": 0.95}, InfeasibleDesignError, r"\(15\) consensus window.*0\.97"),
        ({"xi": 1.0}, InfeasibleDesignError, r"\(13\)"),
        ({"xi": 1.2}, InfeasibleDesignError, "outside the admissible window"),
        ({"xi": "0.99"}, TypeError, "xi must be a real number"),
        ({"method": "Riccati"}, ValueError, "method must be one of"),
        ({"method": 3}, TypeError, "method must be a string"),
        ({"spectrum": "H"}, ValueError, "spectrum must be one of"),
        ({"solver": "NOPE"}, ValueError, "solver must be one of"),
        ({"W": -1.0}, ValueError, "W must be >"),
        ({"W": [[1, 2], [0, 1]]}, ValueError, "W must be symmetric"),
        ({"W": [[1, 0], [0, -1]]}, ValueError, "positive definite"),
        ({"W": np.eye(3)}, ValueError, r"W must have shape \(2, 2\)"),
        ({"attack_margin": 0.3}, ValueError, "method='lmi' only"),
        ({"method": "lmi", "xi": 0.99}, ValueError, "method=.riccati. only"),
        ({"tol": 0.0}, ValueError, "tol must be >"),
        ({"attack_margin": math.inf, "method": "lmi"}, ValueError, "attack_margin must be finite"),
    ],
)
def test_bad_design_inputs(bd6, kwargs, exc, match):
    with pytest.raises(exc, match=match):
        design_gains(bd6, **kwargs)


def test_bad_design_arguments_types(bd6):
    with pytest.raises(TypeError, match="topology must be Topology"):
        design_gains("BD")
    with pytest.raises(TypeError, match="model must be PlatoonModel"):
        design_gains(bd6, 0.2)
    with pytest.raises(TypeError, match="unexpected keyword"):
        design_gains(bd6, xsi=0.99)  # misspelt option
    with pytest.raises(ValueError, match="K must have two entries"):
        spectral_radius(bd6, None, [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="xi must be <"):
        solve_mare(None, 1.0)
    with pytest.raises(ValueError, match="method must be one of"):
        solve_mare(None, 0.9, method="newton")


@pytest.mark.parametrize("seed", range(20))
def test_xi_window_never_empty(seed):
    """(13)/(15) always leave a window: λ_N ≤ λ̄_{N+1} (interlacing) and λ_1 > 0."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 9))
    links = sorted(
        {(i, i + 1) for i in range(n)}
        | {tuple(sorted(map(int, rng.choice(n + 1, 2, replace=False)))) for _ in range(n)}
    )
    w = np.exp(rng.uniform(-3, 3, len(links)))
    topo = Topology.from_edges(n, [(a, b, float(c)) for (a, b), c in zip(links, w, strict=True)])
    H = topo.H
    Lbar = np.zeros((n + 1, n + 1))  # the Laplacian of leader + followers, built here
    for (a, b), c in zip(links, w, strict=True):
        Lbar[a, b] -= c
        Lbar[b, a] -= c
    Lbar -= np.diag(Lbar.sum(axis=1))
    lam, lbar = np.linalg.eigvalsh(H), np.linalg.eigvalsh(Lbar)
    for spectrum in ("laplacian", "pinned"):
        win = xi_window(topo, spectrum=spectrum)
        assert win["low"] < win["high"] == 1.0
        # the λ_N term of (15) never binds (interlacing; docstring of xi_window)
        c = (lbar[1] + lbar[-1]) / 2 if spectrum == "laplacian" else (lam[0] + lam[-1]) / 2
        assert win["center"] == pytest.approx(c, rel=1e-9)
        assert lam[-1] / c - 1 <= 1 - lam[0] / c + 1e-12
        assert win["low_15"] == pytest.approx(1 - lam[0] / c, rel=1e-9, abs=1e-12)


def test_thin_window_is_a_typed_outcome():
    """A topology whose ξ window is (0.99978, 1): either a re-checked design or a typed error."""
    topo = Topology.from_edges(3, [(0, 1, 0.01), (1, 2, 10.0), (2, 3, 10.0)])
    try:
        d = design_gains(topo)
    except (SolverError, InfeasibleDesignError) as exc:
        assert "(14)" in str(exc) or "MARE" in str(exc)
    else:
        assert d.decay_rate > 0
    assert design_gains(topo, method="lmi").decay_rate > 0


def test_solver_failure_is_typed(bd6, monkeypatch):
    import cvxpy as cp

    def boom(self, *a, **k):
        raise cp.error.SolverError("synthetic failure")

    monkeypatch.setattr(cp.Problem, "solve", boom)
    with pytest.raises(SolverError, match="CLARABEL failed"):
        design_gains(bd6, method="lmi")


@pytest.mark.parametrize("route", ["cvxpy", "clarabel_direct"])
def test_solver_inaccurate_warns(bd6, monkeypatch, route):
    import cvxpy as cp

    from platoon_design import SolverInaccurateWarning, lmi
    from platoon_design.gains import mare

    if route == "cvxpy":  # the route of other solvers
        real = cp.Problem.solve

        def inaccurate(self, *a, **k):
            out = real(self, *a, **k)
            if self.status == cp.OPTIMAL:
                self._status = cp.OPTIMAL_INACCURATE
            return out

        monkeypatch.setattr(mare, "_DIRECT", False)
        monkeypatch.setattr(cp.Problem, "solve", inaccurate)
    else:  # Clarabel called directly (no cvxpy): its "Solved" read as "AlmostSolved"
        table = {**lmi.CLARABEL_STATUS, "Solved": cp.OPTIMAL_INACCURATE}
        monkeypatch.setattr(lmi, "CLARABEL_STATUS", table)
    with pytest.warns(SolverInaccurateWarning):
        d = design_gains(bd6, xi=XI_PAPER, verify="sdp")
    np.testing.assert_allclose(d.K, [[0.125942, 2.525188]], atol=5e-7)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
