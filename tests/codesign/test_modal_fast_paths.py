"""The fast paths of the co-design's certificate search (issue 22.3) against their references.

* the compiled ``s_max(G_λ(z))`` kernel (:mod:`platoon_design.triggering.modal._hinf_jit`)
  against the numpy expression it replaces, bit for bit, on random gains, eigenvalues and
  radii of two models (and the batched ``σ*`` and the decay limits built on it);
* the direct Clarabel data kept between solves (:class:`_direct._Layout`) against the
  former per-solve assembly, bit for bit, over a sequence of ``σ`` and rates on one problem;
* the cvxpy problem is not built on the direct route (and is, on the fallback);
* the best budget at ``σ = 0`` that ``co_design`` defers to its error message is the one
  computed eagerly.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from platoon_design import PlatoonModel, Topology
from platoon_design.errors import InfeasibleDesignError
from platoon_design.triggering.modal import _direct, _hinf_jit
from platoon_design.triggering.modal import frequency as F
from platoon_design.triggering.modal.blocks import _Blocks

MODELS = [PlatoonModel(), PlatoonModel(sampling_time=0.1)]


def _numpy_fuses() -> bool:
    """numpy's complex product rounds ``a_r b_r − a_i b_i`` once (FMA loops) on this CPU."""
    rng = np.random.default_rng(3)
    a = rng.normal(size=64) + 1j * rng.normal(size=64)
    b = rng.normal(size=64) + 1j * rng.normal(size=64)
    plain = a.real * b.real - a.imag * b.imag
    return not np.array_equal((a * b).real, plain)


def _rows(rng, m, model):
    Ks = np.column_stack([10 ** rng.uniform(-2, 1, m), rng.uniform(0.01, 3, m)])
    lam = rng.uniform(0.01, 4, m)
    B = model.B
    bk = tuple((B[i, 0] * Ks[:, j])[:, None] for i in (0, 1) for j in (0, 1))
    return Ks, lam, bk


@pytest.mark.parametrize("model", MODELS, ids=["T0.2", "T0.1"])
def test_kernel_is_the_numpy_expression_bit_for_bit(model):
    pytest.importorskip("numba")
    rng = np.random.default_rng(2203)
    exact = _numpy_fuses()
    for _ in range(4):
        _Ks, lam, bk = _rows(rng, 64, model)
        c = rng.uniform(0.3, 1.0, 64)[:, None]
        w = np.concatenate([np.linspace(0.0, math.pi, 257), rng.uniform(0, math.pi, 40)])
        z = c * np.exp(1j * w[None, :])
        got = _hinf_jit.smax2(model.A, bk, lam[:, None], z)
        ref = F._smax2_numpy(model.A, bk, lam[:, None], z)
        if exact:
            assert got.tobytes() == ref.tobytes()
        else:  # pragma: no cover - a CPU where numpy does not fuse: rounding only
            np.testing.assert_allclose(got, ref, rtol=1e-13)
    # scalar BK entries (one gain for every row), as mode_sigma_limit passes them
    K = np.array([[0.3, 1.1]])
    BK = model.B @ K
    z = 0.9 * np.exp(1j * np.linspace(0, math.pi, 33))[None, :].repeat(3, 0)
    lam = np.array([[0.5], [1.5], [3.0]])
    bk = (BK[0, 0], BK[0, 1], BK[1, 0], BK[1, 1])
    got = _hinf_jit.smax2(model.A, bk, lam, z)
    ref = F._smax2_numpy(model.A, bk, lam, z)
    assert got.tobytes() == ref.tobytes() if exact else np.allclose(got, ref, rtol=1e-13)


def test_limits_do_not_depend_on_the_kernel(monkeypatch):
    """``σ*`` (batched) and the decay limits: the same bits with and without the kernel."""
    pytest.importorskip("numba")
    if not _numpy_fuses():  # pragma: no cover
        pytest.skip("numpy's complex loops do not fuse on this CPU: equal to rounding only")
    rng = np.random.default_rng(7)
    model = MODELS[0]
    Ks, lam, _ = _rows(rng, 40, model)
    lam = np.sort(lam[:6])
    on = F._sigma_limits(model, Ks, lam)
    F._cache.clear()
    dec_on = F.mode_decay_limit(Ks[:1], lam, sigma=1e-4, model=model)
    monkeypatch.setattr(_hinf_jit, "ENABLED", False)
    off = F._sigma_limits(model, Ks, lam)
    F._cache.clear()
    dec_off = F.mode_decay_limit(Ks[:1], lam, sigma=1e-4, model=model)
    F._cache.clear()
    assert on.tobytes() == off.tobytes()
    assert dec_on.tobytes() == dec_off.tobytes()
    assert np.all(on >= 0) and np.any(on > 0)


def _blocks(model, N):
    K = np.array([[0.267, 1.369]]) if model.n_states == 2 else np.array([[0.267, 1.369, 0.1]])
    Kg = K.copy()
    Kg[0, 1] = 3.25
    return _Blocks(model, K, Kg, np.sort(Topology.bidirectional(N).eigenvalues))


@pytest.mark.parametrize(
    "model",
    [PlatoonModel(), PlatoonModel.actuator_lag(0.2, tau=0.5)],
    ids=["euler", "lag"],
)
def test_layout_gives_the_former_assembly_bit_for_bit(model):
    """One problem, one layout, many ``σ`` and rates: nothing of one solve leaks into the
    next (each compared with the data assembled from scratch)."""
    pytest.importorskip("clarabel")
    blocks = _blocks(model, 4)
    seq = {
        (True, False): [(1e-4, 0.004, None), (3e-3, 0.0001, None), (1e-5, 0.02, None)],
        (True, True): [(1e-4, 0.003, 0.4), (2e-3, 0.0001, 1.5), (1e-4, 0.003, 0.4)],
        (False, False): [(0.0, 0.01, None), (0.0, 0.2, None)],
        (False, True): [(0.0, 0.01, 0.3), (0.0, 0.05, 2.0)],
    }
    forms = [(k, free) for k in seq for free in (False, True) if k[0] or not free]
    for (positive, joint), free in forms:
        prob = blocks.problem(1e-3 if positive else 0.0, joint)
        lay = _direct._Layout(prob, free=free)
        for sigma, alpha, gamma in seq[(positive, joint)]:
            P0, q0, A0, b0, c0 = _direct._assemble_reference(prob, sigma, alpha, gamma, free=free)
            P1, q1, A1, b1, c1 = lay.data(sigma, alpha, gamma)
            assert A1.shape == A0.shape
            assert np.array_equal(A1.indptr, A0.indptr)
            assert np.array_equal(A1.indices, A0.indices)
            assert A1.data.tobytes() == A0.data.tobytes()
            assert b1.tobytes() == b0.tobytes() and q1.tobytes() == q0.tobytes()
            assert P1.nnz == P0.nnz == 0
            assert [type(c).__name__ for c in c1] == [type(c).__name__ for c in c0]


def test_direct_route_builds_no_cvxpy_problem(monkeypatch):
    pytest.importorskip("clarabel")
    blocks = _blocks(PlatoonModel(), 3)
    prob = blocks.problem(1e-4, True)
    sol = prob.solve(1e-4, 0.003, 0.4, "CLARABEL")
    assert sol is not None and prob._cvx == {}  # no cvxpy problem was ever built
    monkeypatch.setattr(_direct, "ENABLED", False)
    ref = prob.solve(1e-4, 0.003, 0.4, "CLARABEL")
    assert prob._cvx is not None  # the fallback builds it
    assert ref["t"] == pytest.approx(sol["t"], rel=1e-5)


def test_deferred_best_budget_is_the_eager_one():
    """A required budget between the certified best at σ = 0 and the spectral limit: the
    search fails at σ = 0, and the error reports the best budget computed there."""
    from platoon_design import GainAttack, co_design
    from platoon_design.codesign.search import _budget_limit
    from platoon_design.triggering.limits import _attacked_gain
    from platoon_design.triggering.modal.certify import _best_budget

    top = Topology.bidirectional(3)
    model = PlatoonModel()
    K = np.array([[0.267, 1.369]])
    lam = np.sort(np.asarray(top.eigenvalues, dtype=float))
    limit = _budget_limit(model, K, _attacked_gain(GainAttack(), K), lam)
    best = _best_budget(top, K, sigma=0.0, attack=GainAttack(), model=model, solver="CLARABEL")
    assert best is not None and best < limit
    r = 0.5 * (best + limit)
    with pytest.raises(InfeasibleDesignError) as ei:
        co_design(
            top, attack=GainAttack(), budget=r, objective="max_sigma", gain=K, steps=20,
            **({"certificate": "one_step"} if _has_certificate_option() else {}),
        )  # fmt: skip
    assert ei.value.details["best_budget"] == best


def _has_certificate_option() -> bool:
    import inspect

    from platoon_design import co_design

    return "certificate" in inspect.signature(co_design).parameters


@pytest.mark.parametrize("hold", ["predictor", "zoh"])
def test_batched_ranking_runs_are_the_single_runs(hold, monkeypatch):
    """The ranking's one ``simulate_batch`` call gives the broadcasts and consensus times of
    the former one-``simulate``-per-scenario loop, exactly (two initial states, two cases)."""
    from platoon_design import GainAttack
    from platoon_design.attacks import AttackSequence
    from platoon_design.codesign import rank
    from platoon_design.codesign._inputs import _Setup
    from platoon_design.simulation import paper_initial_state, random_initial_state

    top = Topology.bidirectional(6)
    x0s = [paper_initial_state(6), random_initial_state(6, rng=4)]
    setup = _Setup(
        model=PlatoonModel(), attack=GainAttack(), objective="min_broadcasts", r_req=None,
        required_decay=0.0, min_sigma=0.0, max_ct=None, provisional=0.5, candidates=1,
        steps=300, x0s=x0s, seq=AttackSequence.reference(300), scheme="static", mu0=1.0,
        solver="CLARABEL", seed=0, hold=hold,
    )  # fmt: skip
    rng = np.random.default_rng(11)
    cases = [(np.array([[10 ** rng.uniform(-1.5, 0), rng.uniform(0.3, 1.5)]]),
              10 ** rng.uniform(-5, -3)) for _ in range(6)]  # fmt: skip
    got = [rank._run(top, K, s, setup) for K, s in cases]
    monkeypatch.setattr(rank, "_run_batched", lambda *a: None)  # the former loop
    ref = [rank._run(top, K, s, setup) for K, s in cases]
    assert got == ref
    assert any(b["attack"] != b["no_attack"] for b, _ in got)  # the cases differ


def test_cached_eigenbasis_follows_the_topology():
    """Two topologies of the same size in turn: each certificate's ``P`` is assembled in its
    own eigenbasis (the cache is keyed by ``H``), as the uncached ``np.linalg.eigh`` gives."""
    from platoon_design.triggering.modal import certify_modal

    tops = [
        Topology.bidirectional(6),
        Topology.from_edges(6, [(0, 1), (0, 2), (0, 3), (1, 4), (2, 5), (3, 6)]),
    ]
    K = np.array([[0.267, 1.369]])
    for top in tops + tops[::-1]:
        c = certify_modal(top, K, sigma=1e-5)
        _lam, U = np.linalg.eigh(np.asarray(top.H, dtype=float))
        UI = np.kron(U, np.eye(2))
        D = np.zeros((12, 12))
        for j in range(6):
            D[2 * j : 2 * j + 2, 2 * j : 2 * j + 2] = c.P_modes[j]
        P = UI @ D @ UI.T
        np.testing.assert_array_equal(c.P, 0.5 * (P + P.T))


@pytest.mark.parametrize("model", MODELS, ids=["T0.2", "T0.1"])
def test_compiled_hinf_is_the_numpy_grid_and_refinement(model, monkeypatch):
    """``_hinf`` (grid and local refinement compiled) against :func:`F._hinf_of` of the numpy
    ``s_max``, bit for bit: random gains, eigenvalues and radii, scalar and per-row ``c``."""
    pytest.importorskip("numba")
    if not _numpy_fuses():  # pragma: no cover
        pytest.skip("numpy's complex loops do not fuse on this CPU: equal to rounding only")
    rng = np.random.default_rng(29)
    for _ in range(5):
        K = np.array([[10 ** rng.uniform(-1.5, 0.5), rng.uniform(0.2, 2.0)]])
        lam = np.sort(rng.uniform(0.05, 3.5, 7))
        rho = F._rho(model, K, lam)
        for c in (np.minimum(1.0, rho + 0.3 * (1 - rho) + 1e-3), 1.0):
            st = rho < np.minimum(c, 1.0)
            cs = c[st] if np.ndim(c) else c
            got = F._hinf(model, K, lam[st], cs)
            BK = model.B @ K
            bk = (BK[0, 0], BK[0, 1], BK[1, 0], BK[1, 1])
            lam2 = lam[st][:, None]
            ref = F._hinf_of(
                lambda z, l2=lam2, bk=bk: F._smax2_numpy(model.A, bk, l2, z), lam2.size, cs
            )
            assert got.tobytes() == ref.tobytes()
