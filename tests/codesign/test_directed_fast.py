"""Issue 20: the directed ``co_design`` cells that timed out (TPF/TPLF × lag, digraphs with a
cycle × every model, with and without a full attack) — the barrier solver and the bracketed
``σ`` search of :mod:`platoon_design.codesign._directed_search`.

* The barrier method against the package's cvxpy/Clarabel problem of the same LMI (a second
  solver): the optimal margin ``t`` agrees; its Newton terms against the dense generic ones,
  and its assembled blocks against the family's own numeric S-procedure matrix.
* One cell per newly fast class (TPLF × lag with a full attack: acyclic, diagonal ``Π``; the
  cyclic random digraph of the acceptance matrix's seed 1002 × lag, with and without a full
  attack: dense ``Π``), each confirmed by a dense check written here: the closed loop
  ``λ_max(JᵀWJ, W) ≤ 1 − α`` (``≤ 1 + γ`` attacked), ``W = Π ⊗ P``, and the per-vehicle
  S-procedure assembled vehicle by vehicle with the returned ``P`` and multipliers; and the
  returned ``σ`` is the edge: an LMI written here with cvxpy (``Π`` of the design, ``P`` and
  the multipliers free) has no positive margin at ``1.01·σ`` (the search's stated relative
  tolerance is ``10⁻³``; 1 % leaves room for Clarabel's accuracy).
"""

from __future__ import annotations

import warnings

import cvxpy as cp
import numpy as np
import pytest
import scipy.linalg as sla
from _dense_sprocedure import sprocedure_max

from platoon_design import GainAttack, PlatoonModel, Topology, design_gains
from platoon_design._barrier import DenseBlock, maximise_margin
from platoon_design.codesign import DirectedCoDesign, co_design
from platoon_design.codesign import _directed_search as ds
from platoon_design.triggering.sprocedure import _Family

LAG = PlatoonModel.actuator_lag(0.2, tau=0.5)
#: the acceptance matrix's random digraph of seed 1002 (N = 5; cycles 1 <-> 2 and 3 <-> 4)
CYCLIC_1002 = [(0, 1), (1, 2), (1, 4), (2, 1), (3, 4), (4, 3), (4, 5)]
_CACHE: dict = {}


def _cyclic():
    return Topology.from_edges(5, CYCLIC_1002, directed=True)


def _design(name, attack):
    key = (name, attack)
    if key not in _CACHE:
        top = {"TPLF5": lambda: Topology.two_predecessor_leader_following(5), "C1002": _cyclic}
        top = top[name]()
        gd = design_gains(top, LAG)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            d = co_design(
                top,
                model=LAG,
                attack=GainAttack(attacked_kv=3.25) if attack else None,
                objective="max_sigma",
                gain=gd.K,
                candidates=1,
                steps=20,
            )
        _CACHE[key] = d
    return _CACHE[key]


# ---------------------------------------------------------------------------- dense checks
def _frame(d):
    """``(H, W-factor Pi, P, A, B, K, K_g)``; a diagonal ``Π`` is applied as the congruence
    ``δ̃_i = c_i δ_i`` (``H̃_ij = H_ij c_i / c_j``), a dense one kept as ``W = Π ⊗ P``."""
    td = d.design
    H = np.asarray(d.topology.H, dtype=float)
    logw = td.log_graph_weights
    if logw is not None:  # diagonal Π
        logc = 0.5 * np.asarray(logw, dtype=float)
        H = H * np.exp(logc[:, None] - logc[None, :]) * (H != 0)
        Pi = np.eye(H.shape[0])
    else:
        Pi = np.asarray(td.graph_weights, dtype=float)
    A, B = np.asarray(d.model.A, dtype=float), np.asarray(d.model.B, dtype=float)
    K = np.asarray(d.K, dtype=float).reshape(1, -1)
    Kg = K.copy()
    Kg[0, 1] = 3.25
    return H, Pi, np.asarray(td.P, dtype=float), A, B, K, Kg


def _closed_loop_max(H, Pi, P, A, B, K):
    """``λ_max(JᵀWJ, W)``, ``J = I⊗A − (H ⊗ BK)`` (one gain on every follower)."""
    N = H.shape[0]
    J = np.kron(np.eye(N), A) - np.kron(H, B @ K)
    W = np.kron(Pi, P)
    return float(sla.eigh(J.T @ W @ J, W, eigvals_only=True)[-1])


def _best_margin(H, Pi, A, B, K, sigma):
    """The decay LMI at ``α = 0`` written here with cvxpy: ``Π`` fixed, ``P`` and ``κ`` free,
    ``tr P = n``; its largest margin ``t`` (``> 0``: a certificate exists at ``sigma``)."""
    N, n = H.shape[0], A.shape[0]
    P = cp.Variable((n, n), symmetric=True)
    kap = cp.Variable(N, nonneg=True)
    t = cp.Variable()
    BKH = np.kron(H, B @ K)
    F = np.hstack([np.kron(np.eye(N), A) - BKH, -BKH])
    C = np.linalg.cholesky(Pi).T  # Π = CᵀC: W = (C ⊗ I)ᵀ(I ⊗ P)(C ⊗ I)
    CF = np.kron(C, np.eye(n)) @ F
    Cd = np.kron(C, np.eye(n))
    IP = cp.kron(np.eye(N), P)
    G = np.hstack([np.kron(H, np.eye(n))] * 2)
    rows = np.kron(np.eye(N), np.ones((n, 1)))
    D = cp.diag(rows @ kap)
    E = np.hstack([np.zeros((n * N, n * N)), np.eye(n * N)])
    Z = np.zeros((n * N, n * N))
    top = cp.hstack([Cd.T @ IP @ Cd, Z])
    M = CF.T @ IP @ CF - cp.vstack([top, np.zeros((n * N, 2 * n * N))])
    M = M + sigma * G.T @ D @ G - E.T @ D @ E
    cons = [0.5 * (M + M.T) << -t * np.eye(2 * n * N), P >> t * np.eye(n), cp.trace(P) == n]
    cp.Problem(cp.Maximize(t), [*cons, t <= 1]).solve(solver="CLARABEL")
    return float(t.value)


def _confirm(d, attack):
    assert isinstance(d, DirectedCoDesign) and d.recheck["holds"]
    assert d.sigma > 0 and 0 < d.alpha < 1 and (d.gamma is None) == (not attack)
    H, Pi, P, A, B, K, Kg = _frame(d)
    w = np.asarray(d.design.multiplier_weights, dtype=float)
    if d.design.log_graph_weights is not None:
        w = np.ones_like(w)  # in the congruent coordinates the multipliers are per unit weight
    kap = w * np.asarray(d.design.multipliers_decay, dtype=float).ravel()
    assert np.all(kap >= 0) and np.linalg.eigvalsh(P)[0] > 0
    assert _closed_loop_max(H, Pi, P, A, B, K) <= (1 - d.alpha) * (1 + 1e-9)
    assert sprocedure_max(H, Pi, P, A, B, K, kap, d.sigma, 1 - d.alpha) <= 1e-9
    if attack:
        kg = w * np.asarray(d.design.multipliers_growth, dtype=float).ravel()
        assert np.all(kg >= 0)
        assert _closed_loop_max(H, Pi, P, A, B, Kg) <= (1 + d.gamma) * (1 + 1e-9)
        assert sprocedure_max(H, Pi, P, A, B, Kg, kg, d.sigma, 1 + d.gamma) <= 1e-9
    # σ is the edge of the decay certificate (the search's bracket, to 1e-3): the LMI
    # written here certifies nothing 1 % above it
    assert _best_margin(H, Pi, A, B, K, 1.01 * d.sigma) < 0


@pytest.mark.parametrize(
    ("name", "attack"),
    [("TPLF5", True), ("C1002", True), ("C1002", False)],
    ids=["TPLF5-lag-full", "cyclic1002-lag-full", "cyclic1002-lag-none"],
)
def test_fast_directed_cell_confirmed_densely(name, attack):
    d = _design(name, attack)
    _confirm(d, attack)
    assert d.design.solver_stats.solver == ds.BARRIER
    assert d.design.margins["barrier_fallbacks"] == 0


def test_the_edge_check_can_fail():
    """The check of the edge refutes a σ ten times below the returned one (the mutant of a
    search that stops early), and the S-procedure check a decay claimed twice as fast."""
    d = _design("C1002", True)
    H, Pi, P, A, B, K, _ = _frame(d)
    assert _best_margin(H, Pi, A, B, K, 0.101 * d.sigma) > 0
    kap = np.asarray(d.design.multipliers_decay, dtype=float).ravel()
    assert sprocedure_max(H, Pi, P, A, B, K, kap, d.sigma, 1 - 2 * d.alpha) > 0


def test_joint_fallback_below_the_decay_edge(monkeypatch):
    """When one ``P`` cannot serve decay and growth at the decay-only edge (forced here: the
    first growth search refuses), the joint LMI's own largest ``σ`` is searched downwards from
    that edge; the certificate returned there is confirmed by the dense checks."""
    from platoon_design.triggering import certificates

    top = _cyclic()
    model = PlatoonModel(0.2)
    gd = design_gains(top, model)
    atk = GainAttack(attacked_kv=3.25)
    real, calls = certificates._growth_at_the_edge, []

    def refuse_first(search, sigma, alpha):
        calls.append(sigma)
        if len(calls) == 1:
            from platoon_design.errors import InfeasibleDesignError

            raise InfeasibleDesignError("forced", condition="growth certificate (attacked steps)")
        return real(search, sigma, alpha)

    monkeypatch.setattr(certificates, "_growth_at_the_edge", refuse_first)
    td = ds.certify_max_sigma(gd, atk, "CLARABEL")
    assert td.margins["joint_sigma_fallback"] == 1 and len(calls) == 2
    sig_decay = calls[0]
    assert td.sigma == calls[1] and 0.1 * sig_decay < td.sigma <= sig_decay * (1 + 1e-3)
    H, Pi = np.asarray(top.H, dtype=float), np.asarray(td.graph_weights, dtype=float)
    P, A, B = np.asarray(td.P, dtype=float), np.asarray(model.A), np.asarray(model.B)
    K = np.asarray(gd.K, dtype=float).reshape(1, -1)
    Kg = K.copy()
    Kg[0, 1] = 3.25
    kd = np.asarray(td.multipliers_decay, dtype=float).ravel()
    kg = np.asarray(td.multipliers_growth, dtype=float).ravel()
    assert _closed_loop_max(H, Pi, P, A, B, K) <= (1 - td.alpha) * (1 + 1e-9)
    assert sprocedure_max(H, Pi, P, A, B, K, kd, td.sigma, 1 - td.alpha) <= 1e-9
    assert sprocedure_max(H, Pi, P, A, B, Kg, kg, td.sigma, 1 + td.gamma) <= 1e-9


# ---------------------------------------------------------------------------- the barrier
def _families():
    top = _cyclic()
    gd = design_gains(top, LAG)
    atk = GainAttack(attacked_kv=3.25)
    args = (gd, atk, "per_vehicle", "static", None, None, None, "CLARABEL")
    fb = ds._BarrierFamily(*args)
    fb.early = False
    return _Family(*args), fb


@pytest.mark.parametrize(
    ("joint", "sigma", "alpha", "gamma"),
    [(False, 0.0, 0.05, None), (False, 1e-4, 0.0, None), (True, 1e-5, 1e-4, 3.0)],
)
def test_barrier_margin_equals_the_conic_solvers(joint, sigma, alpha, gamma):
    """The barrier method against Clarabel (the cvxpy problem of :class:`_Family`) on the same
    LMI, both points' margins evaluated here with numpy: the barrier's is at least Clarabel's
    (to 10⁻⁹) and within 10⁻⁴ of it, and Clarabel's feasible point never beats the barrier's
    upper bound of the optimum; the barrier point's exact rates certify the level."""
    fc, fb = _families()
    sp = fc.sigma_params(sigma)
    st = {"num_solves": 0, "failures": 0, "inaccurate": 0, "solve_time": 0.0, "status": ""}

    def margin(f, sol):
        rates = {"nom": 1 - alpha, "att": 1 + (gamma or 0.0)}
        vals = [float(np.linalg.eigvalsh(sol["P"])[0]), 1.0]
        for ph in ("nom", "att") if joint else ("nom",):
            M, _ = f.blocks_numeric(ph, sol["P"], sol["tau"][ph], sp, rates[ph])
            vals.append(-float(np.linalg.eigvalsh(f.decisive(M, sp)[0])[-1]))
        return min(vals)

    sc = fc.solve(joint, sp, alpha, gamma, dict(st))
    stats = dict(st)
    sb = fb.solve(joint, sp, alpha, gamma, stats)
    tc, tb = margin(fc, sc), margin(fb, sb)
    assert sb["barrier"] == "optimal" and tb == pytest.approx(sb["t"], abs=1e-9)
    assert tb >= tc - 1e-9 and tb == pytest.approx(tc, abs=1e-4 * max(1.0, abs(tc)))
    # the barrier's bound of the optimum (t + 2ν/s at its last centred point)
    b = fb._basis(joint, sp, {"nom": 1 - alpha, "att": 1 + (gamma or 0.0)})
    x0 = np.zeros(b["m"])
    x0[: b["p"] - 1] = (np.triu_indices(3)[0] == np.triu_indices(3)[1])[:-1]
    x0[b["p"] - 1 : -1] = 1.0
    x0[-1] = min(float(np.linalg.eigvalsh(k.value(x0))[0]) for k in b["blocks"]) - 1.0
    out = maximise_margin(b["blocks"], b["lin0"], b["lin"], x0)
    assert out["bound"] >= tc >= out["t"] - 1e-4
    if tb > 1e-8:
        a, g, _ = fb.certified_rates(sb, sp)
        assert a >= alpha - 1e-12 and (gamma is None or g <= gamma + 1e-12)


def test_barrier_blocks_are_the_s_procedure_and_their_newton_terms_the_dense_ones():
    """The assembled block is ``−M − tI`` with ``M`` the family's own numeric S-procedure
    matrix (:meth:`_Family.blocks_numeric`), and the structured gradient/Hessian equal the
    generic dense formulas of :class:`DenseBlock` built from the same block."""
    _, fb = _families()
    rng = np.random.default_rng(5)
    for joint, sigma in ((True, 1e-4), (False, 0.0)):
        sp = fb.sigma_params(sigma)
        rates = {"nom": 0.99, "att": 2.0}
        b = fb._basis(joint, sp, rates)
        m, p, nt = b["m"], b["p"], b["nt"]
        x = np.zeros(m)
        x[: p - 1] = (np.triu_indices(3)[0] == np.triu_indices(3)[1])[:-1] + 0.05 * rng.random(
            p - 1
        )
        x[p - 1 : m - 1] = 1.0 + 0.1 * rng.random(m - p)
        P = b["P0"] + np.tensordot(x[: p - 1], b["Pfree"], axes=1)
        for q, blk in enumerate(b["blocks"][:-1]):
            tau = x[p - 1 + q * nt : p - 1 + (q + 1) * nt] if nt else np.zeros(5)
            M, _ = fb.blocks_numeric(blk.phase, P, tau, sp, rates[blk.phase])
            M = fb.decisive(M, sp)[0]
            np.testing.assert_allclose(blk.value(x), -M - x[-1] * np.eye(M.shape[0]), atol=1e-10)
            x[-1] = float(np.linalg.eigvalsh(-M)[0]) - 1.0
            F0 = blk.value(np.zeros(m))
            dense = DenseBlock(np.array([F0] + [blk.value(e) - F0 for e in np.eye(m)]))
            L = np.linalg.cholesky(blk.value(x))
            Li = sla.lapack.dtrtri(L, lower=1)[0]
            g1, H1 = blk.newton_terms(x, L, Li)
            g2, H2 = dense.newton_terms(x, L, Li)
            np.testing.assert_allclose(g1, g2, rtol=1e-9, atol=1e-9 * np.abs(g2).max())
            np.testing.assert_allclose(H1, H2, rtol=1e-9, atol=1e-9 * np.abs(H2).max())


def test_barrier_closed_form_and_early_answers():
    """``max t`` s.t. ``diag(1 − t, 2 − t, 3 + x − t) ≻ 0``, ``x ≤ 0`` (optimum ``t = 1``);
    the early answers stop as soon as the sign is decided."""
    F = np.zeros((3, 3, 3))
    F[0] = np.diag([1.0, 2.0, 3.0])
    F[1, 2, 2] = 1.0
    F[2] = -np.eye(3)
    lin0, lin = np.array([0.5]), np.array([[-1.0, 0.0]])  # 0.5 − x > 0
    out = maximise_margin([DenseBlock(F)], lin0, lin, np.array([0.0, -1.0]))
    assert out["status"] == "optimal" and out["t"] == pytest.approx(1.0, abs=1e-9)
    assert out["bound"] >= 1.0 - 1e-12
    ok = maximise_margin([DenseBlock(F)], lin0, lin, np.array([0.0, -1.0]), t_ok=0.5)
    assert ok["status"] == "certified" and 0.5 < ok["t"] <= 1.0
    G = F.copy()
    G[0] -= 2.0 * np.eye(3)  # optimum t = −1
    no = maximise_margin([DenseBlock(G)], lin0, lin, np.array([0.0, -3.0]), t_no=-0.5)
    assert no["status"] == "not certified" and no["bound"] < -0.5 and no["t"] < -1.0 + 1e-12


def test_dense_block_against_brute_force():
    """:class:`DenseBlock` (one wide product for every ``L⁻¹F_jL⁻ᵀ``, unknowns with a zero
    matrix found and left out) against loops over the unknowns written here: ``F(x)``,
    ``−tr(F⁻¹F_j)`` and ``tr(F⁻¹F_iF⁻¹F_j)``."""
    rng = np.random.default_rng(11)
    k, m = 5, 4
    F = np.zeros((m + 1, k, k))
    F[0] = 4.0 * np.eye(k)
    for j in (0, 1, 3):  # unknown 2 has a zero matrix
        A = rng.standard_normal((k, k))
        F[1 + j] = 0.3 * (A + A.T)
    blk = DenseBlock(F)
    assert blk.active.tolist() == [0, 1, 3]
    x = 0.5 * rng.standard_normal(m)
    Fx = F[0] + sum(x[j] * F[1 + j] for j in range(m))
    np.testing.assert_allclose(blk.value(x), Fx, atol=1e-13)
    L = np.linalg.cholesky(Fx)
    g, H = blk.newton_terms(x, L, np.linalg.inv(L))
    Fi = np.linalg.inv(Fx)
    g_ref = np.array([-np.trace(Fi @ F[1 + j]) for j in range(m)])
    H_ref = np.array(
        [[np.trace(Fi @ F[1 + i] @ Fi @ F[1 + j]) for j in range(m)] for i in range(m)]
    )
    np.testing.assert_allclose(g, g_ref, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(H, H_ref, rtol=1e-10, atol=1e-12)


def test_barrier_relative_gap_stops_once_the_sign_is_known():
    """``rel_gap`` (the triggering family's stop): the optimum ``t* = 1`` (``−1``) is met to
    ``2·rel_gap`` relative from below, with fewer Newton steps than the absolute gap; on the
    negative side only once the bound is below ``−undecided``."""
    F = np.zeros((3, 3, 3))
    F[0] = np.diag([1.0, 2.0, 3.0])
    F[1, 2, 2] = 1.0
    F[2] = -np.eye(3)
    lin0, lin = np.array([0.5]), np.array([[-1.0, 0.0]])
    full = maximise_margin([DenseBlock(F)], lin0, lin, np.array([0.0, -1.0]))
    rel = maximise_margin(
        [DenseBlock(F)], lin0, lin, np.array([0.0, -1.0]), rel_gap=1e-3, gap=1e-12
    )
    assert rel["status"] == "optimal" and 1.0 - 2e-3 <= rel["t"] <= 1.0 < rel["bound"]
    assert rel["steps"] < full["steps"]
    G = F.copy()
    G[0] -= 2.0 * np.eye(3)  # optimum t = −1
    neg = maximise_margin(
        [DenseBlock(G)], lin0, lin, np.array([0.0, -3.0]), rel_gap=1e-3, undecided=1e-9, gap=1e-12
    )
    assert neg["status"] == "optimal" and neg["bound"] < -1e-9
    assert -1.0 - 2e-3 <= neg["t"] <= -1.0


def test_one_blas_thread_inside_and_restored():
    """The barrier's BLAS calls run on one OpenBLAS thread (``platoon_design._blas``), the
    previous count restored afterwards."""
    from platoon_design import _blas

    controls = _blas._controls()
    if not controls:
        pytest.skip("no bundled OpenBLAS (numpy.libs / scipy.libs): nothing to set")
    before = [int(get()) for _, get in controls]
    with _blas.one_thread():
        assert [int(get()) for _, get in controls] == [1] * len(controls)
    assert [int(get()) for _, get in controls] == before


def test_a_barrier_failure_falls_back_to_the_family_solver(monkeypatch):
    """A barrier failure is no answer: the probe is solved again by the family's own solver
    and counted (``barrier_fallbacks``)."""
    from platoon_design.errors import SolverError

    fc, fb = _families()

    def fail(*args, **kwargs):
        raise SolverError("forced")

    monkeypatch.setattr(ds, "maximise_margin", fail)
    sp = fb.sigma_params(0.0)
    st = {"num_solves": 0, "failures": 0, "inaccurate": 0, "solve_time": 0.0, "status": ""}
    sol = fb.solve(False, sp, 0.05, None, st)
    ref = fc.solve(False, sp, 0.05, None, dict(st, num_solves=0))
    assert st["barrier_fallbacks"] == 1 and st["num_solves"] == 1
    assert sol["t"] == pytest.approx(ref["t"], abs=1e-6)
