"""Soundness of the co-design and mode-dependent certificates (issue 20.1, issue 23).

A certificate is accepted here only if an independent dense check written in this file
confirms it:

* the full closed loop ``δ⁺ = (I⊗A − H⊗BK)δ − (H⊗BK)e`` in vehicle coordinates with the
  returned ``P`` (``np.kron``, no eigenbasis of ``H``);
* the worst one-step ratio ``V⁺/V`` over every ``e`` with ``‖e‖² ≤ σ‖(H⊗I)(δ + e)‖²`` (the
  aggregated rule of the certificate's S-procedure), by the S-lemma: for any multiplier
  ``τ ≥ 0`` the largest generalised eigenvalue of the Schur complement of
  ``FᵀPF + τ(σQᵀQ − EᵀE)`` against ``P`` bounds the ratio from above (minimised over ``τ``
  with scipy, so the value is an upper bound whatever the optimiser does);
* a simulated trajectory (``V(t+1) ≤ (1 − α)V(t)`` on every step without attack).

A directed ``H`` is not symmetric: its eigenvalues (all 1 for predecessor following) do not
describe the closed loop, and every modal entry point must refuse it. The numbers of the
issue (measured on the old code with the same dense check): PF, N = 6, ``certify_modal(σ=0)``
claimed ``α = 0.271`` where ``λmax(JᵀPJ, P) = 2.39``; here the dense check of this file
refutes a certificate assembled that way (``test_the_dense_check_refutes_a_modal_pf_claim``).
"""

from __future__ import annotations

import dataclasses
import math
import sys

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.optimize import minimize_scalar

from platoon_design import GainAttack, PlatoonModel, Topology, design_gains
from platoon_design.codesign import co_design
from platoon_design.errors import InfeasibleDesignError, NotSupportedError
from platoon_design.simulation import StaticTrigger, simulate
from platoon_design.triggering.modal import (
    certify_modal,
    dynamic_certificate,
    largest_sigma_modal,
    lifted_sigma_limit,
    modal_sigma,
    mode_sigma_limit,
    recheck_modal,
    worst_initial_state,
)
from platoon_design.triggering.modal.recheck import recheck_failures

CERTIFY = sys.modules[certify_modal.__module__]
K0 = np.array([[0.267, 1.369]])
SWITCHED = Topology.from_edges(6, [(0, 1), (0, 2), (0, 3), (1, 4), (2, 5), (3, 6)])
#: a digraph with a cycle 1 → 2 → 3 → 1 (H not triangular, not symmetric)
CYCLIC = Topology.from_edges(4, [(0, 1), (1, 2), (2, 3), (3, 1), (3, 4)], directed=True)
DIRECTED = [Topology.predecessor_following(6), CYCLIC]


@pytest.fixture(scope="module")
def paper():
    return design_gains(Topology.bidirectional(6), xi=0.98**0.5)


@pytest.fixture(scope="module")
def attacked(paper):
    return certify_modal(
        paper.topology, paper, sigma=1e-4, attack=GainAttack(), objective="max_budget"
    )


# -- independent dense references ------------------------------------------------------------


def dense_maps(H, model, K):
    n = H.shape[0]
    BK = np.kron(H, model.B @ np.asarray(K, dtype=float).reshape(1, 2))
    return np.kron(np.eye(n), model.A) - BK, -BK


def ratio_bound(H, model, K, P, sigma, tau) -> float:
    """Upper bound of ``V⁺/V`` over the aggregated rule at multiplier ``τ`` (``inf``: none)."""
    Fd, Fe = dense_maps(H, model, K)
    m = Fd.shape[0]
    if sigma == 0:
        S = Fd.T @ P @ Fd
    else:
        H2 = np.kron(H, np.eye(2))
        F = np.hstack([Fd, Fe])
        Q = H2 @ np.hstack([np.eye(m), np.eye(m)])
        E = np.hstack([np.zeros((m, m)), np.eye(m)])
        C = F.T @ P @ F + tau * (sigma * Q.T @ Q - E.T @ E)
        C22 = C[m:, m:]
        if np.linalg.eigvalsh(0.5 * (C22 + C22.T))[-1] >= 0:
            return math.inf
        S = C[:m, :m] - C[:m, m:] @ np.linalg.solve(C22, C[m:, :m])
    return float(sla.eigh(0.5 * (S + S.T), P, eigvals_only=True)[-1])


def dense_worst_ratio(topology, model, K, P, sigma) -> float:
    """``min_τ`` of :func:`ratio_bound` (an upper bound of the worst admissible ``V⁺/V``)."""
    H = np.asarray(topology.H, dtype=float)
    if sigma == 0:
        return ratio_bound(H, model, K, P, 0.0, 0.0)
    res = minimize_scalar(
        lambda u: min(ratio_bound(H, model, K, P, sigma, math.exp(u)), 1e300),
        bounds=(-10.0, 40.0),
        method="bounded",
        options={"xatol": 1e-10},
    )
    return min(float(res.fun), ratio_bound(H, model, K, P, sigma, math.exp(res.x)))


def confirm(cert, topology, model, *, attack=None):
    """The dense check and a trajectory confirm the certificate's decay (and growth)."""
    P = cert.P
    assert P.shape == (2 * topology.n, 2 * topology.n)
    assert np.linalg.eigvalsh(P)[0] > 0
    worst = dense_worst_ratio(topology, model, cert.K, P, cert.sigma)
    assert worst <= (1 - cert.alpha) * (1 + 1e-7)
    if cert.gamma is not None:
        worst_g = dense_worst_ratio(topology, model, cert.Kg, P, cert.sigma)
        assert worst_g <= (1 + cert.gamma) * (1 + 1e-7)
    run = simulate(topology, cert.K, trigger=StaticTrigger(cert.sigma), steps=200, model=model)
    V = run.lyapunov(P)
    ok = V[:-1] > 1e-9 * V[0]
    assert np.all(V[1:][ok] <= (1 - cert.alpha) * V[:-1][ok] * (1 + 1e-9))


# -- directed H: refused everywhere a symmetric eigenbasis is assumed ----------------------


def test_issue_false_co_design_certificate_on_pf8_is_refused():
    # issue 20.3: a directed topology takes the graph-weighted route, whose candidates are
    # design_gains designs; the issue's gain is none of them and is refused by name (never
    # certified with the modal blocks of a symmetric H)
    with pytest.raises(NotSupportedError, match=r"directed topology.*gain= only as a selection"):
        co_design(
            Topology.predecessor_following(8),
            attack=None,
            objective="max_sigma",
            gain=[[0.267, 1.369]],
        )


@pytest.mark.parametrize("top", DIRECTED, ids=["PF6", "cyclic"])
@pytest.mark.parametrize(
    ("name", "call"),
    [
        ("certify_modal", lambda t: certify_modal(t, K0, sigma=0.0)),
        ("certify_modal", lambda t: certify_modal(t, K0, sigma=1e-4, attack=GainAttack())),
        ("largest_sigma_modal", lambda t: largest_sigma_modal(t, K0)),
        ("modal_sigma", lambda t: modal_sigma(K0, t)),
        ("lifted_sigma_limit", lambda t: lifted_sigma_limit(t, K0)),
    ],
)
def test_directed_H_is_refused_by_every_modal_entry_point(top, name, call):
    with pytest.raises(NotSupportedError, match=f"{name}: topology is directed"):
        call(top)


@pytest.mark.parametrize("top", DIRECTED, ids=["PF6", "cyclic"])
def test_recheck_and_worst_state_refuse_a_directed_H(top):
    bd = Topology.bidirectional(top.n)
    c = certify_modal(bd, K0, sigma=0.0)
    with pytest.raises(NotSupportedError, match="recheck_modal"):
        recheck_modal(c, top, samples=10)
    with pytest.raises(NotSupportedError, match="worst_initial_state"):
        worst_initial_state(c, top)


def test_complex_eigenvalues_are_refused():
    lam = Topology.predecessor_following(3).eigenvalues + 0.5j
    with pytest.raises(NotSupportedError, match="lambdas"):
        mode_sigma_limit(K0, lam)


def test_the_dense_check_refutes_a_modal_pf_claim():
    """Why PF must be refused: the per-mode certificate (every eigenvalue 1) fails on J."""
    pf = Topology.predecessor_following(6)
    bd_like = Topology.from_edges(6, [(0, i) for i in range(1, 7)])  # H = I, same modes
    c = certify_modal(bd_like, K0, sigma=0.0)
    model = PlatoonModel()
    assert dense_worst_ratio(bd_like, model, K0, c.P, 0.0) <= 1 - c.alpha  # true for H = I
    assert dense_worst_ratio(pf, model, K0, c.P, 0.0) > 1.0  # false for PF: V grows


def test_a_symmetric_directed_H_is_certified_like_the_undirected_one(paper):
    bd = paper.topology
    arcs = [(i, j) for i, j in bd.links] + [(j, i) for i, j in bd.links if i > 0]
    both = Topology.from_edges(6, arcs, directed=True)
    assert both.directed and np.array_equal(both.H, bd.H)
    c = certify_modal(both, paper, sigma=1e-4)
    ref = certify_modal(bd, paper, sigma=1e-4)
    assert c.alpha == pytest.approx(ref.alpha, rel=1e-6)
    confirm(c, both, paper.model)


# -- returned certificates are confirmed by the dense check -----------------------------------


def test_certify_modal_is_confirmed_by_the_dense_check(paper, attacked):
    confirm(attacked, paper.topology, paper.model)
    c0 = certify_modal(paper.topology, paper, sigma=0.0)
    confirm(c0, paper.topology, paper.model)


def test_largest_sigma_modal_is_confirmed_by_the_dense_check():
    c = largest_sigma_modal(SWITCHED, K0)
    assert c.sigma > 0
    confirm(c, SWITCHED, PlatoonModel())


def test_co_design_is_confirmed_by_the_dense_check():
    d = co_design(SWITCHED, attack=None, objective="max_sigma", gain=K0, steps=100)
    confirm(d.certificate, SWITCHED, PlatoonModel())
    assert recheck_failures(d.recheck) == []
    assert "CoDesign(" in repr(d) and "lambda_max" in str(d)


# -- the sampled re-check searches e for real (issue 23) --------------------------------------


def test_sampled_recheck_finds_the_worst_admissible_e(paper, attacked):
    r = recheck_modal(attacked, paper.topology, samples=50, rng=0)
    assert recheck_failures(r) == []
    for name, K in (("decay", attacked.K), ("growth", attacked.Kg)):
        upper = dense_worst_ratio(paper.topology, paper.model, K, attacked.P, attacked.sigma)
        # a lower bound (admissible pairs) within 1e-6 of the dense upper bound
        assert r[f"sampled_{name}_ratio"] <= upper * (1 + 1e-9)
        assert r[f"sampled_{name}_ratio"] >= upper * (1 - 1e-6)
        # e = 0 is far from the worst: the search moved e
        e0 = ratio_bound(
            np.asarray(paper.topology.H, dtype=float), paper.model, K, attacked.P, 0.0, 0.0
        )
        assert r[f"sampled_{name}_ratio"] > e0 + 1e-4


@pytest.mark.parametrize("which", ["gamma", "alpha"])
def test_sampled_recheck_flags_a_rate_1_percent_too_good(paper, attacked, which):
    c = attacked
    if which == "gamma":
        forged = dataclasses.replace(c, gamma=0.99 * c.gamma)
        key, rate = "sampled_growth_ratio", "one_plus_gamma"
    else:
        forged = dataclasses.replace(c, alpha=1.01 * c.alpha)
        key, rate = "sampled_decay_ratio", "one_minus_alpha"
    r = recheck_modal(forged, paper.topology, samples=20, rng=1)
    assert r[key] > r[rate]  # the sampled check alone refutes it
    assert any(b.startswith(key) for b in recheck_failures(r))


def test_recheck_runs_block_by_block_beyond_the_dense_size(monkeypatch, paper, attacked):
    rmod = sys.modules[recheck_modal.__module__]
    dense = recheck_modal(attacked, paper.topology, samples=20, rng=0)
    monkeypatch.setattr(rmod, "_DENSE", 3)
    blocks = recheck_modal(attacked, paper.topology, samples=20, rng=0)
    assert dense["dense_check"] == 1.0 and blocks["dense_check"] == 0.0
    for key in ("sampled_decay_ratio", "sampled_growth_ratio"):
        assert blocks[key] == pytest.approx(dense[key], rel=1e-9)
    forged = dataclasses.replace(attacked, gamma=0.99 * attacked.gamma)
    assert recheck_failures(recheck_modal(forged, paper.topology, samples=20, rng=0))


# -- forged certificates must raise -----------------------------------------------------------


def test_certify_modal_refuses_a_forged_full_P(paper, monkeypatch):
    """``P`` assembled without ``H``'s eigenbasis: the mode blocks hold, the full P does not."""

    def forged(topology, Pm):
        return sla.block_diag(*Pm)

    monkeypatch.setattr(CERTIFY, "_full_P", forged)
    with pytest.raises(InfeasibleDesignError, match="re-check"):
        certify_modal(paper.topology, paper, sigma=1e-4)


@pytest.mark.parametrize("forge", ["alpha", "P"])
def test_co_design_refuses_a_forged_certificate(monkeypatch, forge):
    search = sys.modules["platoon_design.codesign.search"]
    real = search.largest_sigma_modal

    def forged(*args, **kwargs):
        c = real(*args, **kwargs)
        if forge == "alpha":
            return dataclasses.replace(c, alpha=1.05 * c.alpha)
        D = np.diag(np.linspace(1.0, 3.0, c.P.shape[0]))
        # ModalCertificate refuses such a P at construction (no orthogonal congruence of
        # its P_modes); bypass that guard so that co_design's own re-check is what fails
        forged_c = dataclasses.replace(c)
        object.__setattr__(forged_c, "P", D @ c.P @ D)
        return forged_c

    monkeypatch.setattr(search, "largest_sigma_modal", forged)
    with pytest.raises(InfeasibleDesignError, match="re-check"):
        co_design(SWITCHED, attack=None, objective="max_sigma", gain=K0, steps=50)


def test_largest_sigma_modal_refuses_forged_rates(paper, monkeypatch):
    real = CERTIFY._finish

    def forged(topology, blocks, sigma, sol, alpha_c, gamma_c, *rest):
        return real(topology, blocks, sigma, sol, 1.5 * alpha_c, gamma_c, *rest)

    monkeypatch.setattr(CERTIFY, "_finish", forged)
    with pytest.raises(InfeasibleDesignError):
        largest_sigma_modal(paper.topology, paper)


def test_dynamic_certificate_refuses_a_forged_static_one(attacked):
    d = dynamic_certificate(attacked, rho=0.1, vartheta=0.6, theta=90.0)
    assert d.alpha <= attacked.alpha
    for forged in (
        dataclasses.replace(attacked, alpha=1.5 * attacked.alpha),
        dataclasses.replace(attacked, gamma=0.9 * attacked.gamma),
    ):
        with pytest.raises(InfeasibleDesignError, match="re-check"):
            dynamic_certificate(forged, rho=0.1, vartheta=0.6, theta=90.0)


def test_codesign_repr_never_raises_for_a_directed_topology():
    d = co_design(SWITCHED, attack=None, objective="max_sigma", gain=K0, steps=50)
    pf = Topology.predecessor_following(6)
    forged = dataclasses.replace(d, topology=pf)
    text = repr(forged)
    assert "directed" in text and str(forged) == text
