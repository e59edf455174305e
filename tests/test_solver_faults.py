"""Solver fault injection on every solver call site (issue 24.3, acceptance point 3).

Every SDP of the toolbox reaches the solver through one of two doors, and the injector of this
module sits at both: ``cvxpy.Problem.solve`` (every cvxpy problem, through
``platoon_design.lmi.solve`` / ``solve_retried``) and ``clarabel.DefaultSolver`` (the MARE's
direct Clarabel route, ``mare._solve_clarabel``; the solver cvxpy itself creates is passed
through untouched).

Call sites and the public entry points that reach them
-------------------------------------------------------

=============================================  =============================================
call site                                      public entry point (case below)
=============================================  =============================================
``lmi.solve`` (the wrapper of every cvxpy      all of the below
solve, ``problem.solve``)
``lmi.solve_retried`` (retry on a failure)     the callers below marked *retried*
``mare._solve_clarabel`` (Clarabel direct)     ``design_gains(verify="sdp")`` paper model,
                                               ``solve_mare(method="sdp")`` (``riccati``,
                                               ``riccati_search``, ``mare_sdp``)
``mare._mare_sdp_once`` → ``lmi.solve``        ``design_gains(model=zoh, "riccati")``,
(general model, cvxpy)                         ``solve_mare(zoh)``, a directed topology
                                               (``riccati_general``, ``mare_sdp_general``,
                                               ``riccati_directed``)
``_decay_lmi.DecayProbe`` (*retried*), from    ``design_gains(method="lmi")`` paper model
``_paper_lmi`` and ``_general_design``         (``lmi``), general model (``lmi_general``),
                                               directed topology (``lmi_directed``)
``triggering/sprocedure.py`` margin problem    ``design_triggering`` static (aggregated and
(own Clarabel retry)                           per-vehicle multipliers) and dynamic
                                               (``trig_static``, ``trig_per_vehicle``,
                                               ``trig_dynamic``)
``triggering/modal/blocks._Problem.solve``     ``certify_modal`` (``certify_modal``),
(*retried*)                                    ``largest_sigma_modal`` (``largest_sigma``),
                                               ``co_design`` (``co_design``)
``triggering/modal/lifted.py`` (*retried*)     ``lifted_sigma_limit`` (``lifted``)
``tolerance/sdp.py`` episode certificates      ``attack_tolerance`` (``tolerance``)
``mitigation/relaxation.sdp_relaxation``       ``sdp_relaxation`` (``relaxation``),
                                               ``search_topologies(sdp=True)`` (``search``)
``safety/_kyp.solve_kyp``                      ``string_stability`` worst link and end to end
                                               (``string_link``, ``string_e2e``)
=============================================  =============================================

Fault modes (:data:`MODES`): ``raise`` (``cvxpy.error.SolverError`` / a Clarabel exception),
``solver_error`` (status, values cleared), ``infeasible_inaccurate`` (status, values
cleared), ``nan`` (status kept, every variable and dual NaN) and ``perturbed`` (status kept,
every variable and dual ``v·(1 + 10⁻³) + 10⁻³``: a plausible but wrong point); and, apart,
``inaccurate`` (an ``optimal`` status reported as ``optimal_inaccurate``, values kept): a
``SolverInaccurateWarning`` and a checked result.

The rule checked for every (entry point, mode): the call raises
:class:`~platoon_design.errors.SolverError` — an ``InfeasibleDesignError`` only as its
:class:`~platoon_design.errors.CertificateSearchError` subclass — or returns a result that an
independent numpy check *written in this module* accepts (a Lyapunov or S-procedure
inequality at every eigenvalue of ``H`` or on the whole platoon, a Riccati residual and a
fixed-point iteration, the dwell graph's edge inequalities with the maps rebuilt here, a dense
lifted LMI solved outside the injector, a KYP matrix and a frequency sweep, or a brute-force
optimum). Each check is shown to reject a doctored result
(``test_the_checks_reject_a_doctored_result``), so none of them can pass vacuously.

Measured on 2026-12-24 before the fixes of this commit: ``string_stability`` with a perturbed
KYP point raised a plain ``InfeasibleDesignError`` ("fails its numpy re-check"), and
``co_design`` with perturbed modal points raised ``InfeasibleDesignError`` ("no screened
design certifies …", via ``certify._certify``'s ``alpha <= 0`` re-check); and
``lifted_sigma_limit`` certified a σ on the solver's margin ``t`` alone, with no numpy
re-check (``test_lifted_certifies_the_point_not_the_solver_margin`` fails there).

The brute-force optimum of the topology cases is ``search_topologies(method="exact",
sdp=False)``: an enumeration that solves no SDP, so a fault cannot reach it.
"""

from __future__ import annotations

import contextlib
import copy
import math
import warnings

import clarabel
import cvxpy as cp
import numpy as np
import pytest
import scipy.linalg

from platoon_design import (
    BandwidthLimits,
    GainAttack,
    PlatoonModel,
    Topology,
    attack_tolerance,
    design_gains,
    design_triggering,
    search_topologies,
    solve_mare,
    string_stability,
)
from platoon_design.attacks import DwellTime
from platoon_design.codesign import co_design
from platoon_design.errors import (
    CertificateSearchError,
    InfeasibleDesignError,
    SolverError,
    SolverInaccurateWarning,
)
from platoon_design.mitigation.relaxation import sdp_relaxation
from platoon_design.triggering.modal import (
    certify_modal,
    largest_sigma_modal,
    lifted_sigma_limit,
)

MODES = ("raise", "solver_error", "infeasible_inaccurate", "nan", "perturbed")
_SOLUTION = ("optimal", "optimal_inaccurate")


# --------------------------------------------------------------------------- the injector
class _Injector:
    """Counts solves; faults the solves numbered ``first`` … ``first + count − 1``."""

    def __init__(self, mode: str, first: int, count: int | None):
        self.mode, self.first, self.count = mode, first, count
        self.calls = 0
        self.faults = 0
        self.inside_cvxpy = False

    def fire(self) -> bool:
        self.calls += 1
        last = math.inf if self.count is None else self.first + self.count - 1
        if self.first <= self.calls <= last:
            self.faults += 1
            return True
        return False


def _doctor(x: np.ndarray, mode: str) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    return np.full_like(x, np.nan) if mode == "nan" else x * (1 + 1e-3) + 1e-3


@contextlib.contextmanager
def inject(mode: str, *, first: int = 1, count: int | None = None):
    """Fault solves ``first`` … (all later ones when ``count`` is None) in ``mode``."""
    assert mode in (*MODES, "inaccurate")
    inj = _Injector(mode, first, count)
    real_solve = cp.Problem.solve
    real_clarabel = clarabel.DefaultSolver

    def run_cvxpy(problem, *args, **kwargs):
        inj.inside_cvxpy = True
        try:
            return real_solve(problem, *args, **kwargs)
        finally:
            inj.inside_cvxpy = False

    def solve(problem, *args, **kwargs):
        if not inj.fire():
            return run_cvxpy(problem, *args, **kwargs)
        if mode == "raise":
            raise cp.error.SolverError("injected fault")
        out = run_cvxpy(problem, *args, **kwargs)
        duals = [d for c in problem.constraints for d in c.dual_variables]
        if mode == "inaccurate":
            if problem.status == "optimal":
                problem._status = "optimal_inaccurate"
            return out
        if mode in ("solver_error", "infeasible_inaccurate"):
            problem._status = mode
            for v in problem.variables() + duals:
                v.save_value(None)
        elif problem.status in _SOLUTION:
            for v in problem.variables() + duals:  # the duals too (bounds built from them)
                if v.value is not None:
                    v.save_value(_doctor(v.value, mode))
        return out

    class _Solution:
        def __init__(self, sol, status, x):
            self.status, self.x = status, x
            self.z, self.s, self.obj_val = sol.z, sol.s, sol.obj_val

    class _Clarabel:
        """``clarabel.DefaultSolver`` with the fault of this mode (cvxpy's own passes)."""

        def __init__(self, *args, **kwargs):
            self._solver = real_clarabel(*args, **kwargs)
            self._fault = not inj.inside_cvxpy and inj.fire()

        def solve(self):
            if not self._fault:
                return self._solver.solve()
            if mode == "raise":
                raise RuntimeError("injected fault")
            sol = self._solver.solve()
            if mode == "inaccurate":
                status = "AlmostSolved" if str(sol.status) == "Solved" else sol.status
                return _Solution(sol, status, np.asarray(sol.x, dtype=float))
            x = np.asarray(sol.x, dtype=float)
            if mode == "solver_error":
                return _Solution(sol, "NumericalError", x)
            if mode == "infeasible_inaccurate":
                return _Solution(sol, "AlmostPrimalInfeasible", x)
            return _Solution(sol, sol.status, _doctor(x, mode))

        def __getattr__(self, name):
            return getattr(self._solver, name)

    cp.Problem.solve = solve
    clarabel.DefaultSolver = _Clarabel
    try:
        yield inj
    finally:
        cp.Problem.solve = real_solve
        clarabel.DefaultSolver = real_clarabel


# --------------------------------------------------------------- independent numpy checks
T3 = Topology.bidirectional(3)
PF3 = Topology.predecessor_following(3)
PAPER = PlatoonModel(0.2)
ZOH = PlatoonModel.zoh_double_integrator(0.2)
XI = 0.98**0.5
CD_GAIN = [[0.267, 1.369]]


def _eig_H(top: Topology) -> np.ndarray:
    return np.linalg.eigvalsh(np.asarray(top.H, dtype=float))


def _max_eig(M: np.ndarray) -> float:
    M = 0.5 * (M + M.T)
    return float(np.linalg.eigvalsh(M).max() / max(1.0, np.abs(M).max()))


def check_gain(d) -> None:
    """``(A − λBK)ᵀP(A − λBK) ⪯ (1 − decay)P`` at every eigenvalue of ``H`` (directed:
    ``Jᵀ(Π⊗P)J ⪯ (1 − decay)(Π⊗P)`` on the whole platoon ``J = I⊗A − H⊗BK``), ``P ≻ 0``, and
    the spectral radius of ``J`` below 1."""
    A, B, K, P = d.model.A, d.model.B, np.asarray(d.K), np.asarray(d.P)
    assert d.decay_rate > 0 and np.linalg.eigvalsh(0.5 * (P + P.T))[0] > 0
    if not d.topology.directed:
        for lam in _eig_H(d.topology):
            Acl = A - lam * B @ K
            assert _max_eig(Acl.T @ P @ Acl - (1 - d.decay_rate) * P) <= 1e-9
    H = np.asarray(d.topology.H, dtype=float)
    J = np.kron(np.eye(H.shape[0]), A) - np.kron(H, B @ K)
    w = d.weighting
    if d.topology.directed:
        # acyclic follower graph: Π = diag(ε^{2j}), j the position in the topological order;
        # V = δᵀ(Π ⊗ P)δ must decay by (1 − α) on the whole platoon
        assert w is not None and w.kind == "diagonal"
        pos = np.empty(H.shape[0])
        pos[np.asarray(d.topology.topological_order)] = np.arange(H.shape[0])
        Wt = np.kron(np.diag(w.epsilon ** (2 * pos)), P)
        mu = scipy.linalg.eigh(J.T @ Wt @ J, Wt, eigvals_only=True)[-1]
        assert mu <= (1 - d.decay_rate) * (1 + 1e-9)
    rho = np.abs(np.linalg.eigvals(J)).max()
    # any quadratic V that decays by (1 − α) per step (directed: V = δᵀ(Π ⊗ P)δ) needs ρ² ≤ 1 − α
    assert rho < 1 and rho**2 <= (1 - d.decay_rate) * (1 + 1e-9)


def check_mare(model: PlatoonModel, xi: float, P: np.ndarray) -> None:
    """Residual of (14) written out here, and the maximal solution from the fixed-point
    iteration ``P ← AᵀPA − (1−ξ²)AᵀPB BᵀPA/BᵀPB + I`` (a second method)."""
    A, B, g = model.A, model.B, 1 - xi * xi
    P = np.asarray(P, dtype=float)
    assert np.isfinite(P).all() and np.linalg.eigvalsh(0.5 * (P + P.T))[0] > 0
    R = P - A.T @ P @ A + g * (A.T @ P @ B) @ (B.T @ P @ A) / (B.T @ P @ B).item() - np.eye(2)
    assert np.linalg.norm(R) <= 1e-6 * np.linalg.norm(P)
    X = np.eye(A.shape[0])
    for _ in range(100_000):
        Xn = A.T @ X @ A - g * (A.T @ X @ B) @ (B.T @ X @ A) / (B.T @ X @ B).item()
        Xn = Xn + np.eye(A.shape[0])
        if np.abs(Xn - X).max() <= 1e-13 * np.abs(Xn).max():
            break
        X = Xn
    assert np.linalg.norm(P - Xn) <= 1e-5 * np.linalg.norm(Xn)


def _trigger_block(A, B, K, lam, P, kappa, sigma, rate) -> np.ndarray:
    """``FᵀPF − rate·diag(P, 0) + κ(σ GᵀG − EᵀE)`` with ``F = [A − λBK, −λBK]``,
    ``G = λ[I, I]`` (``q̂``), ``E = [0, I]`` (``e``): one eigenvalue of ``H``."""
    n = A.shape[0]
    I, Z = np.eye(n), np.zeros((n, n))
    F = np.hstack([A - lam * B @ K, -lam * B @ K])
    G = lam * np.hstack([I, I])
    E = np.hstack([Z, I])
    return F.T @ P @ F - rate * np.block([[P, Z], [Z, Z]]) + kappa * (sigma * G.T @ G - E.T @ E)


def _trigger_full(A, B, K, H, P, taus, sigma, rate) -> np.ndarray:
    """The per-vehicle S-procedure matrix on the whole platoon (``np.kron``):
    ``Fᵀ(I⊗P)F − rate·diag(I⊗P, 0) + Σ_i τ_i(σ G_iᵀG_i − E_iᵀE_i)`` with
    ``F = [I⊗A − H⊗BK, −H⊗BK]``, ``q̂_i = G_i[δ; e]`` (row ``i`` of ``(H⊗I)(δ + e)``)."""
    N, n = H.shape[0], A.shape[0]
    In = np.eye(n)
    F = np.hstack([np.kron(np.eye(N), A) - np.kron(H, B @ K), -np.kron(H, B @ K)])
    Pb = np.kron(np.eye(N), P)
    Z = np.zeros_like(Pb)
    M = F.T @ Pb @ F - rate * np.block([[Pb, Z], [Z, Z]])
    both = np.hstack([np.eye(N * n), np.eye(N * n)])
    for i in range(N):
        ei = np.eye(N)[i : i + 1]
        G = np.kron(ei @ H, In) @ both
        E = np.hstack([np.zeros((n, N * n)), np.kron(ei, In)])
        M = M + taus[i] * (sigma * G.T @ G - E.T @ E)
    return M


def check_triggering(t) -> None:
    """The aggregated S-procedure LMI at every eigenvalue of ``H`` (decay and growth), or the
    per-vehicle one on the whole platoon, and for the dynamic rule the multiplier band
    ``κ ∈ [ϑ, ϑ + θ(ρ − α)]``."""
    gd = t.gain_design
    A, B, K, P = gd.model.A, gd.model.B, np.asarray(gd.K), np.asarray(t.P)
    assert t.alpha > 0 and np.linalg.eigvalsh(P)[0] > 0
    if t.multipliers == "per_vehicle":
        H = np.asarray(gd.topology.H, dtype=float)
        taus = np.ravel(t.multipliers_decay)
        assert taus.min() >= 0
        assert _max_eig(_trigger_full(A, B, K, H, P, taus, t.sigma, 1 - t.alpha)) <= 1e-12
        if t.gamma is not None:
            Kg, tg = t.attack.attacked_gain(K), np.ravel(t.multipliers_growth)
            assert tg.min() >= 0
            assert _max_eig(_trigger_full(A, B, Kg, H, P, tg, t.sigma, 1 + t.gamma)) <= 1e-12
        return
    assert t.multipliers == "aggregated"
    kd = float(np.ravel(t.multipliers_decay)[0])
    for lam in _eig_H(gd.topology):
        assert _max_eig(_trigger_block(A, B, K, lam, P, kd, t.sigma, 1 - t.alpha)) <= 1e-12
    if t.scheme == "dynamic":
        assert t.vartheta - 1e-12 <= kd <= t.vartheta + t.theta * (t.rho - t.alpha) + 1e-12
    elif t.gamma is not None:
        Kg = t.attack.attacked_gain(K)
        kg = float(np.ravel(t.multipliers_growth)[0])
        for lam in _eig_H(gd.topology):
            assert _max_eig(_trigger_block(A, B, Kg, lam, P, kg, t.sigma, 1 + t.gamma)) <= 1e-12


def check_modal(c, top: Topology = T3, model: PlatoonModel = PAPER) -> None:
    """Per mode ``j`` (the eigenvalues of ``H``, recomputed here) the block inequality with the
    stored ``P_j`` and multiplier ``τ/σ``, for the decay and (with an attack) the growth."""
    lam = _eig_H(top)
    np.testing.assert_allclose(np.sort(c.eigenvalues), lam, rtol=1e-12, atol=1e-12)
    Pm = np.asarray(c.P_modes)
    assert c.alpha > 0 and np.linalg.eigvalsh(Pm)[:, 0].min() > 0
    order = np.argsort(c.eigenvalues)
    A, B = model.A, model.B
    n = A.shape[0]
    for j, lj in zip(order, np.sort(c.eigenvalues), strict=True):
        M = _trigger_block(A, B, c.K, lj, Pm[j], c.tau_decay, c.sigma, 1 - c.alpha)
        # σ = 0: the rule admits e = 0 only, so only the δ block is the inequality (a σ = 0
        # answer is co_design's retry at min_sigma after a numerical limit, issue 20.1)
        assert _max_eig(M if c.sigma > 0 else M[:n, :n]) <= 1e-12
        if c.Kg is not None and c.gamma is not None:
            M = _trigger_block(A, B, c.Kg, lj, Pm[j], c.tau_growth, c.sigma, 1 + c.gamma)
            assert _max_eig(M if c.sigma > 0 else M[:n, :n]) <= 1e-12


def check_kyp(res) -> None:
    """``M(P, γ²) ⪯ 0`` rebuilt here, and ``|y₁| ≤ γ|y₂|`` on a 4001-point frequency grid."""
    c = res.certificate
    A, B = np.asarray(c.A), np.asarray(c.B).reshape(-1, 1)
    n = A.shape[0]
    F1, F2 = np.asarray(c.F1), np.asarray(c.F2)
    AB = np.hstack([A, B])
    E = np.hstack([np.eye(n), np.zeros((n, 1))])
    M = AB.T @ c.P @ AB - E.T @ c.P @ E + np.outer(F1, F1) - c.gamma**2 * np.outer(F2, F2)
    assert np.linalg.eigvalsh(0.5 * (M + M.T)).max() <= 0
    for z in np.exp(1j * np.linspace(0.0, np.pi, 4001)):
        x = np.linalg.solve(z * np.eye(n) - A, B)[:, 0]
        y1 = F1[:n] @ x + F1[n]
        y2 = F2[:n] @ x + F2[n]
        assert abs(y1) <= c.gamma * abs(y2) * (1 + 1e-9) + 1e-12


@pytest.fixture(scope="module")
def ref():
    """Fault-free references: designs and a brute-force topology optimum."""
    gd = design_gains(T3, xi=XI)
    pf = design_gains(PF3, PAPER)
    exact = search_topologies(
        4, BandwidthLimits(2), lambda_min_floor=0.1, top=1, method="exact", sdp=False
    )
    return {
        "gd": gd,
        "pf": pf,
        "lambda_max_opt": float(exact.candidates[0].lambda_max),
    }


def _check_relaxation(r, ref) -> None:
    assert r.certified <= ref["lambda_max_opt"] * (1 + 1e-9)


def _check_search(s, ref) -> None:
    assert s.lower_bound <= ref["lambda_max_opt"] * (1 + 1e-9)
    for cand in s.candidates:
        lam = np.linalg.eigvalsh(np.asarray(cand.topology.H, dtype=float))
        assert lam[0] >= 0.1 - 1e-12 and cand.lambda_max == pytest.approx(lam[-1], rel=1e-9)
    assert s.candidates[0].lambda_max >= ref["lambda_max_opt"] * (1 - 1e-9)


def _check_tolerance(r, ref) -> None:
    """The dwell certificate of the certified class, edge by edge, with the block maps rebuilt
    here (``S = A − λBK``, ``G = A − λBK_g`` at every distinct eigenvalue of ``H``):
    ``λ_max(MᵀP_dst M, P_src) ≤ c_e < 1`` for each edge map ``M`` of a class containing the
    certified one; the budget ``a/(a + g)``."""
    if r.certified_budget is None:
        assert r.status != "certified"
        return
    gd = ref["gd"]
    A, B, K = gd.model.A, gd.model.B, np.asarray(gd.K)
    Kg = K.copy()
    Kg[0, 1] = r.attacked_kv
    a, g = r.certified_class["max_attack"], r.certified_class["min_gap"]
    assert r.certified_budget == pytest.approx(a / (a + g), rel=1e-12)
    # a block's certificate of D(a', g') with a' >= a, g' <= g covers D(a, g) (more words)
    certs = [
        c
        for c in r.certificates
        if c.klass.get("max_attack", -1) >= a and c.klass.get("min_gap", math.inf) <= g
    ]
    lam = np.unique(np.round(_eig_H(gd.topology), 9))
    assert set(lam) <= {round(c.eigenvalue, 9) for c in certs}  # every mode covered
    for c in certs:
        assert c.method == "modal" and float(np.max(c.sigma)) == 0.0
        S, G = A - c.eigenvalue * B @ K, A - c.eigenvalue * B @ Kg
        np.testing.assert_allclose(c.S, S, atol=1e-12)
        np.testing.assert_allclose(c.G, G, atol=1e-12)
        P = np.asarray(c.P)
        assert np.linalg.eigvalsh(P)[:, 0].min() > 0
        for (src, dst, kind, length, _launch), factor in zip(c.edges, c.factors, strict=True):
            M = np.linalg.matrix_power(S if kind == "S" else G, length)
            mu = scipy.linalg.eigh(M.T @ P[dst] @ M, P[src], eigvals_only=True)[-1]
            assert factor < 1 and mu <= factor * (1 + 1e-9)


def lifted_feasible(model, K, lams, m: int, sigma: float) -> bool:
    """The ``m``-step S-procedure written directly in the unscaled errors
    ``z = [δ; e_0; …; e_{m−1}]`` (as ``tests/codesign/test_lifted_dense.py``), one ``P_j`` per
    mode and multipliers ``τ_k`` shared by the modes: ``Φ_mᵀP_jΦ_m − E_δᵀP_jE_δ +
    Σ_k τ_k(σλ_j²(Φ_k + E_k)ᵀ(Φ_k + E_k) − E_kᵀE_k) ⪯ −tI`` with ``t > 0``."""
    A, BK = model.A, model.B @ np.asarray(K, dtype=float).reshape(1, -1)
    dim = 2 + 2 * m
    Ed = np.eye(2, dim)
    E = [np.roll(Ed, 2 + 2 * k, axis=1) for k in range(m)]
    tau = cp.Variable(m, nonneg=True)
    t = cp.Variable()
    cons = [cp.sum(tau) == 1, t <= 1]
    for lam in lams:
        Phi = [Ed]
        for k in range(m):
            Phi.append((A - lam * BK) @ Phi[-1] - lam * BK @ E[k])
        P = cp.Variable((2, 2), symmetric=True)
        M = Phi[m].T @ P @ Phi[m] - Ed.T @ P @ Ed
        for k in range(m):
            Q = lam * (Phi[k] + E[k])
            M = M + tau[k] * (sigma * Q.T @ Q - E[k].T @ E[k])
        cons += [P >> t * np.eye(2), 0.5 * (M + M.T) << -t * np.eye(dim)]
    prob = cp.Problem(cp.Maximize(t), cons)
    prob.solve(solver="CLARABEL")
    return prob.status == "optimal" and t.value is not None and t.value > 0


def _check_lifted(sigma, ref) -> None:
    """The σ returned is certified by the independent dense lifted LMI (checked just inside,
    at ``0.999 σ``: the bisection's lower end may sit on the boundary)."""
    assert sigma >= 0
    if sigma > 0:
        gd = ref["gd"]
        assert lifted_feasible(gd.model, gd.K, _eig_H(T3), 2, 0.999 * sigma)


def _check_codesign(d, ref) -> None:
    check_modal(d.certificate)
    assert d.sigma == d.certificate.sigma


# name → (call, check)
CASES = {
    "riccati": (lambda ref: design_gains(T3, xi=XI, verify="sdp"), lambda r, ref: check_gain(r)),
    "riccati_search": (lambda ref: design_gains(T3, verify="sdp"), lambda r, ref: check_gain(r)),
    "riccati_general": (lambda ref: design_gains(T3, ZOH), lambda r, ref: check_gain(r)),
    "lmi": (lambda ref: design_gains(T3, method="lmi"), lambda r, ref: check_gain(r)),
    "lmi_general": (
        lambda ref: design_gains(T3, ZOH, method="lmi"),
        lambda r, ref: check_gain(r),
    ),
    "riccati_directed": (lambda ref: design_gains(PF3), lambda r, ref: check_gain(r)),
    "lmi_directed": (
        lambda ref: design_gains(PF3, method="lmi"),
        lambda r, ref: check_gain(r),
    ),
    "mare_sdp": (
        lambda ref: solve_mare(None, XI, method="sdp"),
        lambda r, ref: check_mare(PAPER, XI, r),
    ),
    "mare_sdp_general": (
        lambda ref: solve_mare(ZOH, 0.9, method="sdp"),
        lambda r, ref: check_mare(ZOH, 0.9, r),
    ),
    "trig_static": (
        lambda ref: design_triggering(ref["gd"], sigma=1e-6, multipliers="aggregated"),
        lambda r, ref: check_triggering(r),
    ),
    "trig_per_vehicle": (
        lambda ref: design_triggering(ref["gd"], sigma=1e-6, multipliers="per_vehicle"),
        lambda r, ref: check_triggering(r),
    ),
    "trig_dynamic": (
        lambda ref: design_triggering(ref["gd"], scheme="dynamic", sigma=1e-6),
        lambda r, ref: check_triggering(r),
    ),
    "certify_modal": (
        lambda ref: certify_modal(T3, ref["gd"], sigma=1e-5, attack=GainAttack()),
        lambda r, ref: check_modal(r),
    ),
    "largest_sigma": (
        lambda ref: largest_sigma_modal(T3, ref["gd"], rtol=0.2),
        lambda r, ref: check_modal(r),
    ),
    "lifted": (lambda ref: lifted_sigma_limit(T3, ref["gd"], rtol=0.2), _check_lifted),
    "co_design": (
        lambda ref: co_design(T3, attack=GainAttack(), gain=CD_GAIN),
        _check_codesign,
    ),
    "tolerance": (
        lambda ref: attack_tolerance(ref["gd"], attack=DwellTime(2, 10)),
        _check_tolerance,
    ),
    "relaxation": (
        lambda ref: sdp_relaxation(4, BandwidthLimits(2), lambda_min_floor=0.1),
        _check_relaxation,
    ),
    "search": (
        lambda ref: search_topologies(
            4, BandwidthLimits(2), lambda_min_floor=0.1, top=2, method="exact", sdp=True
        ),
        _check_search,
    ),
    "string_link": (lambda ref: string_stability(ref["pf"]), lambda r, ref: check_kyp(r)),
    "string_e2e": (
        lambda ref: string_stability(ref["pf"], certify="end_to_end"),
        lambda r, ref: check_kyp(r),
    ),
}


def _run(name: str, ref, mode: str, *, first: int = 1, count: int | None = None):
    """Call ``name`` under the fault; ``(result or None, injector)``; asserts the rule."""
    call, check = CASES[name]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with inject(mode, first=first, count=count) as inj:
            try:
                result = call(ref)
            except SolverError as exc:  # CertificateSearchError included
                result = exc
            except InfeasibleDesignError as exc:
                pytest.fail(f"{name}/{mode}: a solver fault read as infeasible: {exc}")
    if isinstance(result, SolverError):
        assert not isinstance(result, InfeasibleDesignError) or isinstance(
            result, CertificateSearchError
        )
        return None, inj
    check(result, ref)
    return result, inj


@pytest.fixture(scope="module")
def clean(ref):
    """Every entry point without a fault: ``name → (result, solves seen by the injector)``."""
    out = {}
    for name, (call, _check) in CASES.items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with inject("perturbed", first=10**9) as inj:
                result = call(ref)
        assert inj.faults == 0
        out[name] = (result, inj.calls)
    return out


@pytest.mark.parametrize("name", list(CASES))
def test_the_fault_free_result_passes_the_independent_check(ref, clean, name):
    """The references themselves: every check accepts the unfaulted result."""
    result, calls = clean[name]
    assert calls >= 1  # the injector sees this entry point's solves
    CASES[name][1](result, ref)


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("name", list(CASES))
def test_a_fault_on_every_solve_is_never_an_answer(ref, name, mode):
    """Every solve faulted: a ``SolverError`` or an independently checked result."""
    result, inj = _run(name, ref, mode)
    assert inj.faults >= 1  # the fault reached the solver
    if mode != "perturbed" and name not in ("lifted", "tolerance"):
        # nothing but the (tolerated) perturbed point can be certified; lifted returns its
        # σ = 0 floor and tolerance its one-step certificate (no SDP needed); the general
        # Riccati route may answer by its numpy Newton fallback (no SDP), and must say so
        if name in ("riccati_general", "riccati_directed") and result is not None:
            assert result.margins.get("mare_newton_fallback") == 1.0, result.margins
            return
        assert result is None, f"{name}/{mode} returned {result!r}"


@pytest.mark.parametrize("mode", ["raise", "infeasible_inaccurate", "perturbed"])
@pytest.mark.parametrize(
    ("name", "first"),
    [
        ("lmi", 3),
        ("lmi_general", 2),
        ("riccati_general", 2),
        ("trig_static", 5),
        ("certify_modal", 3),
        ("largest_sigma", 2),
        ("lifted", 2),
        ("tolerance", 2),
        ("string_e2e", 1),
    ],
)
def test_a_single_fault_on_an_inner_solve(ref, name, first, mode):
    """One fault at the ``first``-th solve (retry, bisection and screening paths): the same
    rule; the retried and undecided paths usually still return a checked result."""
    _run(name, ref, mode, first=first, count=1)


def _doctored(obj, **changes):
    """A copy of a frozen result with some fields changed (no re-check on the way)."""
    out = copy.copy(obj)
    for key, value in changes.items():
        object.__setattr__(out, key, value)
    return out


def _worse_gain(d):
    return [_doctored(d, decay_rate=d.decay_rate * 1.5)]


def _worse_tolerance(r):
    c0 = r.certificates[0]
    bad = _doctored(c0, P=np.asarray(c0.P) * np.array([1.0, 1.0, 1.2])[:, None, None])
    return [
        _doctored(r, certified_budget=0.7),
        _doctored(r, certificates=(bad, *r.certificates[1:])),
    ]


def _worse_kyp(res):
    bad = _doctored(res.certificate, gamma=res.certificate.gamma * 0.99)
    return [_doctored(res, certificate=bad)]


def _worse_rates(c):
    return [_doctored(c, alpha=c.alpha * 1.5), _doctored(c, gamma=c.gamma * 0.5)]


#: name → the doctored versions of its clean result that its check must reject
DOCTORS = {
    **{k: _worse_gain for k in CASES if k.startswith(("riccati", "lmi"))},
    "mare_sdp": lambda P: [P * (1 + 1e-3)],
    "mare_sdp_general": lambda P: [P * (1 + 1e-3)],
    "trig_static": _worse_rates,
    "trig_per_vehicle": _worse_rates,
    "trig_dynamic": lambda t: [_doctored(t, alpha=t.alpha * 1.5)],
    "certify_modal": _worse_rates,
    "largest_sigma": lambda c: [_doctored(c, alpha=c.alpha * 1.5)],
    "lifted": lambda sigma: [sigma * 1.5],
    "co_design": lambda d: [
        _doctored(d, certificate=_doctored(d.certificate, alpha=d.certificate.alpha * 1.5))
    ],
    "tolerance": _worse_tolerance,
    "relaxation": lambda r: [_doctored(r, certified=r.certified * 1.5 + 1.0)],
    "search": lambda r: [_doctored(r, lower_bound=r.candidates[0].lambda_max * 1.01)],
    "string_link": _worse_kyp,
    "string_e2e": _worse_kyp,
}


def test_every_case_has_a_doctor():
    assert set(DOCTORS) == set(CASES)


@pytest.mark.parametrize("name", list(DOCTORS))
def test_the_checks_reject_a_doctored_result(ref, clean, name):
    """None of the checks can pass vacuously: each rejects its clean result with a wrong
    number (a larger decay or budget, a smaller growth or gain bound, a perturbed matrix)."""
    check = CASES[name][1]
    for bad in DOCTORS[name](clean[name][0]):
        with pytest.raises(AssertionError):
            check(bad, ref)


def test_lifted_certifies_the_point_not_the_solver_margin(ref, monkeypatch):
    """A solver that reports a positive margin ``t`` at a point that does not meet the lifted
    LMI (every scalar variable set to 0.5 after a real solve) is caught by the numpy
    re-check: ``SolverError``, not a larger σ."""
    real = cp.Problem.solve

    def lying(problem, *args, **kwargs):
        out = real(problem, *args, **kwargs)
        for v in problem.variables():
            if v.shape == ():
                v.save_value(np.array(0.5))
        return out

    monkeypatch.setattr(cp.Problem, "solve", lying)
    with pytest.raises(SolverError, match="fails the numpy re-check"):
        lifted_sigma_limit(T3, ref["gd"], rtol=0.2)


@pytest.mark.parametrize("name", list(CASES))
def test_an_inaccurate_solution_is_warned_about_and_checked(ref, name):
    """Every solve ``optimal_inaccurate`` (values kept): a ``SolverInaccurateWarning`` and a
    result the independent check accepts (or a ``SolverError``)."""
    call, check = CASES[name]
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        with inject("inaccurate") as inj:
            try:
                result = call(ref)
            except SolverError:
                return
    assert inj.faults >= 1
    assert any(issubclass(w.category, SolverInaccurateWarning) for w in rec)
    check(result, ref)
