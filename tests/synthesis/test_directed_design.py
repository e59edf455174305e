"""Designs for directed topologies and general models (issue 14), against dense references.

Every reference here is built independently of the library's certificate code: the full
``nN``-dimensional closed loop ``J = I ⊗ A − H ⊗ BK`` with numpy, the graph weighting ``Π``
from its definition (``diag(ε^{2j})`` or ``Re(U S² U*)`` from scipy's Schur form), dense
generalized eigenvalues and simulated trajectories.
"""

from __future__ import annotations

import json
import math

import networkx as nx
import numpy as np
import pytest
import scipy.linalg as sla

from platoon_design import (
    GainDesign,
    InfeasibleDesignError,
    PlatoonModel,
    Topology,
    design_gains,
    is_stable,
    spectral_radius,
    stability_region,
)
from platoon_design.gains.graph_certificates import closed_loop_certificate, verify_closed_loop
from platoon_design.gains.stability import _region_exact, distinct_eigenvalues

MODELS = {
    "euler": PlatoonModel(0.2),
    "zoh": PlatoonModel.zoh_double_integrator(0.2),
    "lag": PlatoonModel.actuator_lag(0.2, tau=0.5),
}


def random_digraph(rng: np.random.Generator) -> Topology:
    """A random directed topology, N <= 12, containing a spanning tree rooted at the leader."""
    n = int(rng.integers(2, 13))
    order = rng.permutation(np.arange(1, n + 1))
    arcs = {}
    placed = [0]
    for v in order:  # random spanning tree: each follower hangs below an already placed vehicle
        arcs[(int(rng.choice(placed)), int(v))] = float(rng.uniform(0.5, 2.0))
        placed.append(int(v))
    p = rng.uniform(0.0, 0.3)
    for i in range(n + 1):
        for j in range(1, n + 1):
            if i != j and (i, j) not in arcs and rng.random() < p:
                arcs[(i, j)] = float(rng.uniform(0.5, 2.0))
    return Topology.from_edges(n, [(i, j, w) for (i, j), w in arcs.items()], directed=True)


def closed_loop(topology, model, K, g=0.0):
    K = np.array(K, dtype=float).reshape(model.n_inputs, model.n_states)
    K[:, 1] += g
    return np.kron(np.eye(topology.n), model.A) - np.kron(topology.H, model.B @ K)


def weight_factor(topology, weighting, P) -> np.ndarray:
    """``F`` with ``Π ⊗ P = Re(FᴴF)``, from the definition of Π (independent of the library):
    ``F = S ⊗ R`` (diagonal, ``S = diag(ε^j)``) or ``F = S U* ⊗ R`` (Schur, ``S = diag(ε^{−i})``),
    ``P = RᵀR``."""
    n, eps = topology.n, weighting.epsilon
    R = np.linalg.cholesky(P).T
    j = np.arange(1, n + 1)
    if weighting.kind == "identity":
        return np.kron(np.eye(n), R)
    if weighting.kind == "diagonal":  # diag(ε^{2·position}) in the topological order
        pos = np.empty(n)
        pos[list(nx.lexicographical_topological_sort(follower_graph(topology)))] = np.arange(n)
        return np.kron(np.diag(eps**pos), R)
    _, U = sla.schur(topology.H.astype(complex), output="complex")
    return np.kron(np.diag(eps ** (n - j * 1.0)) @ U.conj().T, R)


def follower_graph(topology) -> nx.DiGraph:
    """The arcs between followers (0-based: row ``j − 1`` of ``H`` is follower ``j``)."""
    G = nx.DiGraph()
    G.add_nodes_from(range(topology.n))
    G.add_edges_from((a - 1, b - 1) for a, b in topology.links if a)
    return G


def _real_if_possible(F):
    return F.real if not np.iscomplexobj(F) or not np.any(F.imag) else F


def check_certificate(topology, model, K, P, weighting, rng, g=0.0, steps=8):
    """The certificate on the full closed loop J: dense generalized eigenvalue in the original
    coordinates when Π is well conditioned, else the congruent ``‖F J F⁻¹‖²`` (cond(Π) grows
    like ε^{−2(N−1)}); and 200 random trajectories with ``V(δ) = ‖Fδ‖²``."""
    alpha = weighting.decay_rate
    J = closed_loop(topology, model, K, g)
    F = _real_if_possible(weight_factor(topology, weighting, P))
    Wt = np.real(F.conj().T @ F)
    Wt = (Wt + Wt.T) / 2
    if np.linalg.cond(Wt) < 1e8:
        lam = sla.eigh(J.T @ Wt @ J, Wt, eigvals_only=True)[-1]
    else:
        lam = np.linalg.norm(F @ J @ np.linalg.inv(F), 2) ** 2
    assert lam <= 1 - alpha + 1e-7, (lam, 1 - alpha)
    X = rng.standard_normal((J.shape[0], 200))
    V = np.sum(np.abs(F @ X) ** 2, axis=0)
    for _ in range(steps):
        X = J @ X
        Vn = np.sum(np.abs(F @ X) ** 2, axis=0)
        assert np.all(Vn <= (1 - alpha) * V * (1 + 1e-7) + 1e-300)
        V = Vn
    return lam


def check_trigger_bound(topology, model, d, rng):
    """V(Jδ − (H⊗BK)e) ≤ (1 − α_σ)V(δ) for errors meeting every ‖e_i‖² ≤ σ‖(H(δ+e))_i‖²."""
    from platoon_design.trigger_bound import static_trigger_bound

    b = static_trigger_bound(d)
    n, nx = topology.n, model.n_states
    J = closed_loop(topology, model, d.K)
    G = np.kron(topology.H, model.B @ d.K)
    Hk = np.kron(topology.H, np.eye(nx))
    F = _real_if_possible(weight_factor(topology, d.weighting, d.P))
    delta = rng.standard_normal((n * nx, 200))
    e = rng.standard_normal(delta.shape) * np.sqrt(b.sigma) * 4 * np.linalg.norm(Hk, 2)
    for _ in range(200):  # shrink the violating samples until the rule holds for every vehicle
        q = (Hk @ (delta + e)).reshape(n, nx, -1)
        bad = np.any((np.abs(e.reshape(n, nx, -1)) ** 2).sum(1) > b.sigma * (q**2).sum(1), 0)
        if not bad.any():
            break
        e[:, bad] *= 0.7
    assert not bad.any()
    V0 = np.sum(np.abs(F @ delta) ** 2, axis=0)
    V1 = np.sum(np.abs(F @ (J @ delta - G @ e)) ** 2, axis=0)
    assert np.all(V1 <= (1 - b.decay_rate) * V0 * (1 + 1e-7))


def dense_rho(J) -> float:
    return float(np.abs(np.linalg.eigvals(J)).max())


def rho_tolerance(topology, model) -> float:
    """Dense eigenvalues of J are accurate to ~1e-12 for simple eigenvalues, but a Jordan block
    of size k (repeated diagonal entries of a triangular H) perturbs them by ~ (1e-16)^(1/k)."""
    ev = np.asarray(topology.eigenvalues)
    mult = max(int(np.sum(np.abs(ev - e) < 1e-12)) for e in ev)
    return 1e-7 if mult == 1 else 4.0 * (1e-16) ** (1.0 / (mult * model.n_states))


GRAPHS = [random_digraph(np.random.default_rng(seed)) for seed in range(50)]


def test_random_graphs_cover_both_structures():
    tri = sum(t.is_lower_triangular for t in GRAPHS)
    assert 0 < tri < len(GRAPHS)
    assert any(np.any(np.asarray(t.eigenvalues).imag != 0) for t in GRAPHS)


@pytest.mark.parametrize("name", list(MODELS))
def test_random_directed_graphs_against_dense_closed_loop(name):
    model = MODELS[name]
    rng = np.random.default_rng(123)
    agree = {True: 0, False: 0}
    for k, topo in enumerate(GRAPHS):
        from platoon_design.gains._general_design import disc_window

        win = disc_window(topo, model)
        xi = 0.5 * (win["low"] + win["high"])
        d = design_gains(topo, model, xi=xi)
        tol = rho_tolerance(topo, model)
        # the issued certificate, re-checked on the full closed loop and along trajectories
        check_certificate(topo, model, d.K, d.P, d.weighting, rng)
        assert d.decay_rate > 0 and d.weighting.kind in ("diagonal", "schur")
        assert (d.weighting.kind == "diagonal") == nx.is_directed_acyclic_graph(
            follower_graph(topo)
        )
        assert abs(d.spectral_radius - dense_rho(closed_loop(topo, model, d.K))) <= tol
        if k < 20:  # the static trigger bound, against adversarial admissible errors
            check_trigger_bound(topo, model, d, rng)
        # is_stable against dense eigenvalues, for gains scattered around the design
        for s in rng.uniform(0.1, 4.0, 4):
            K = d.K * s + rng.normal(0, 0.05, d.K.shape)
            r = dense_rho(closed_loop(topo, model, K))
            if abs(r - 1) > tol:
                got = is_stable(topo, model, K)
                assert got == (r < 1), (s, r)
                agree[got] += 1
        # the attacked closed loop: spectral radius and the k_v interval
        region = d.stability_region
        assert region.kv_low < d.kv < region.kv_high
        for g in rng.uniform(-0.5, 1.5, 2) * (region.kv_high - d.kv):
            r = dense_rho(closed_loop(topo, model, d.K, g))
            assert abs(spectral_radius(topo, model, d.K, gain_offset=g) - r) <= tol
        if math.isfinite(region.kv_high) and tol < 1e-6:
            up = region.kv_high - d.kv
            assert dense_rho(closed_loop(topo, model, d.K, up - 1e-6 * (1 + up))) < 1
            assert dense_rho(closed_loop(topo, model, d.K, up + 1e-6 * (1 + up))) > 1
    assert agree[True] > 10 and agree[False] > 10


@pytest.mark.parametrize("name", list(MODELS))
def test_lmi_route_on_random_graphs_with_attack_margin(name):
    model = MODELS[name]
    rng = np.random.default_rng(7)
    for topo in GRAPHS[:2]:
        d = design_gains(topo, model, method="lmi", attack_margin=0.2, tol=5e-2)
        check_certificate(topo, model, d.K, d.P, d.weighting, rng, steps=10)
        # the issued certificate (same P, same Π) holds for the attacked loop (k_v + 0.2)
        check_certificate(topo, model, d.K, d.P, d.weighting, rng, g=0.2, steps=10)
        wa = closed_loop_certificate(topo, model, d.K, d.P, gain_offset=0.2)
        assert wa.block_decay_rate >= d.weighting.block_decay_rate * (1 - 1e-9)
        assert dense_rho(closed_loop(topo, model, d.K, 0.2)) < 1


def test_vertices_suffice_inside_the_polygon():
    """LMI at the hull vertices ⇒ the block inequality at random points of the hull."""
    topo = next(t for t in GRAPHS if np.ptp(np.asarray(t.eigenvalues).imag) > 0.1)
    model = MODELS["lag"]
    d = design_gains(topo, model, method="lmi", tol=1e-3)
    from platoon_design.gains._general_design import polygon_vertices

    V = polygon_vertices(topo)
    rng = np.random.default_rng(0)
    w = rng.dirichlet(np.ones(V.size), 300)
    pts = w @ V
    alpha = d.margins["bisection_lower"]
    R = np.linalg.cholesky(d.P).T
    Ri = np.linalg.inv(R)
    for lam in pts:
        F = R @ (model.A - lam * model.B @ d.K) @ Ri
        assert np.linalg.norm(F, 2) ** 2 <= 1 - alpha + 1e-7


def test_riccati_disc_contracts_inside_the_disc():
    """(A − λBK)ᴴP(A − λBK) ⪯ P − W for every λ with |λ − c| <= ξc (module derivation)."""
    topo = GRAPHS[3]
    model = MODELS["lag"]
    d = design_gains(topo, model)
    c, xi = d.xi_window["center"], d.xi
    rng = np.random.default_rng(1)
    rad = xi * c * np.sqrt(rng.uniform(0, 1, 300))
    lams = c + rad * np.exp(2j * np.pi * rng.uniform(0, 1, 300))
    for lam in lams:
        F = model.A - lam * model.B @ d.K
        M = d.P - d.W - F.conj().T @ d.P @ F
        assert np.linalg.eigvalsh((M + M.conj().T) / 2)[0] >= -1e-9 * np.linalg.norm(d.P)
    # every eigenvalue of H lies in the disc
    ev = distinct_eigenvalues(topo)
    assert np.all(np.abs(ev - c) <= xi * c)


@pytest.mark.parametrize("method", ["riccati", "lmi"])
@pytest.mark.parametrize("name", ["euler", "lag"])
def test_pf_n10_full_check(method, name):
    model = MODELS[name]
    topo = Topology.predecessor_following(10)
    d = design_gains(topo, model, method=method)
    check_certificate(topo, model, d.K, d.P, d.weighting, np.random.default_rng(2))
    assert d.margins["closed_loop_margin"] >= 0
    back = GainDesign.from_dict(json.loads(json.dumps(d.to_dict())))
    assert back == d and back.weighting == d.weighting


@pytest.mark.parametrize("name", ["euler", "lag"])
def test_pf_n1000(name):
    model = MODELS[name]
    topo = Topology.predecessor_following(1000)
    d = design_gains(topo, model)
    assert d.decay_rate > 0 and d.spectral_radius < 1
    # re-check by an independent banded definiteness test in scaled coordinates
    assert verify_closed_loop(topo, model, d.K, d.P, d.weighting) >= 0
    # ε does not depend on N for PF (all blocks equal): same weighting as N = 10
    d10 = design_gains(Topology.predecessor_following(10), model)
    assert d.weighting.epsilon == pytest.approx(d10.weighting.epsilon, rel=1e-6)
    # the transient constant grows linearly in N on the log scale: the honest price
    assert d.weighting.log10_transient_constant > 50 * d10.weighting.log10_transient_constant


def test_fast_path_agrees_with_exact_test():
    """Paper's model, undirected: closed forms (endpoint lemma, Lemma 1) = exact test."""
    from platoon_design.gains.stability import _rho_blocks

    model = MODELS["euler"]
    rng = np.random.default_rng(5)
    for topo in (Topology.bidirectional(8), Topology.bidirectional_leader(7)):
        lams = topo.eigenvalues
        for _ in range(20):
            K = np.array([[rng.uniform(0.01, 1.0), rng.uniform(0.01, 4.0)]])
            exact = float(_rho_blocks(model, K, lams).max())
            assert abs(spectral_radius(topo, model, K) - exact) < 1e-12
        K = np.array([[0.3, 1.0]])
        fast = stability_region(topo, model, 0.3)
        slow = _region_exact(topo, model, K)
        assert abs(fast.kv_high - slow.kv_high) < 1e-9 and abs(fast.kv_low - slow.kv_low) < 1e-9


def test_general_model_on_undirected_graph_uses_identity_weighting():
    d = design_gains(Topology.bidirectional(6), MODELS["lag"])
    assert d.weighting.kind == "identity" and d.weighting.epsilon == 1.0
    check_certificate(
        Topology.bidirectional(6), MODELS["lag"], d.K, d.P, d.weighting, np.random.default_rng(3)
    )


def test_stability_region_needs_gain_for_general_models():
    with pytest.raises(ValueError, match="gain is required"):
        stability_region(Topology.predecessor_following(3), MODELS["euler"], 0.1)


def test_xi_outside_disc_window_is_typed():
    topo = GRAPHS[0]
    with pytest.raises(InfeasibleDesignError, match="outside the admissible window"):
        design_gains(topo, MODELS["zoh"], xi=1.5)


@pytest.mark.parametrize("r", [1, 2, 3])
def test_disc_window_closed_form_for_real_spectra(r):
    """Real spectrum [a, b]: the optimal disc has c = (a + b)/2 and ξ = (b − a)/(b + a)."""
    from platoon_design import xi_window

    t = Topology.predecessor_leader_following(7, r=r)
    a, b = 1.0, float(r + 1)
    w = xi_window(t)
    assert w["center"] == pytest.approx((a + b) / 2, rel=1e-14)
    assert w["low"] == pytest.approx((b - a) / (b + a), rel=1e-14, abs=1e-15)


def test_disc_window_complex_spectrum_against_brute_force():
    from platoon_design import xi_window

    topo = next(t for t in GRAPHS if np.ptp(np.asarray(t.eigenvalues).imag) > 0.1)
    lams = distinct_eigenvalues(topo)
    c = np.linspace(0.05, 3 * np.abs(lams).max(), 200_001)
    ratio = np.max(np.abs(lams[None, :] - c[:, None]), axis=1) / c
    w = xi_window(topo)
    assert w["low"] <= ratio.min() + 1e-12  # never worse than the grid's best
    assert w["low"] >= ratio.min() - 1e-6  # and the grid resolves it to ~1e-6
    assert np.max(np.abs(lams - w["center"])) <= w["low"] * w["center"] * (1 + 1e-12)
