"""Ranking given (directed) candidates; issue 12 low items in model/topology/synthesis."""

from __future__ import annotations

import numpy as np
import pytest

from platoon_design import PlatoonModel, SolverError, Topology, design_gains
from platoon_design.gains.stability import rank_topologies


def dense_rho(t, m, K):
    J = np.kron(np.eye(t.n), m.A) - np.kron(t.H, m.B @ np.asarray(K))
    return float(np.abs(np.linalg.eigvals(J)).max())


def test_rank_matches_dense_attacked_spectral_radius():
    rng = np.random.default_rng(4)
    cands = []
    for _ in range(8):  # random non-triangular digraphs on 6 followers (simple eigenvalues)
        arcs = {(0, 1): 1.0}
        for j in range(2, 7):
            arcs[(int(rng.integers(0, j)), j)] = 1.0
        for _ in range(4):
            i, j = (int(v) for v in rng.integers(1, 7, 2))
            if i != j:
                arcs[(i, j)] = float(rng.uniform(0.5, 2))
        cands.append(
            Topology.from_edges(6, [(i, j, w) for (i, j), w in arcs.items()], directed=True)
        )
    m = PlatoonModel.zoh_double_integrator(0.2)
    K = np.array([[0.4, 1.2]])
    ranked = rank_topologies(cands, m, K, attacked_kv=2.0)
    ref = [dense_rho(c, m, [[0.4, 2.0]]) for c in cands]
    assert [r.index for r in ranked] == list(np.argsort(ref, kind="stable"))
    for r in ranked:
        assert r.attacked_spectral_radius == pytest.approx(ref[r.index], abs=1e-9)
        assert r.spectral_radius == pytest.approx(dense_rho(r.topology, m, K), abs=1e-9)


def test_rank_errors():
    with pytest.raises(TypeError, match=r"candidates\[1\]"):
        rank_topologies([Topology.predecessor_following(3), "x"], None, [[0.5, 1.0]])
    with pytest.raises(ValueError, match="same number"):
        rank_topologies(
            [Topology.predecessor_following(3), Topology.predecessor_following(4)], None, [[0.5, 1]]
        )


def test_riccati_solver_error_mentions_long_platoons_only_when_ill_conditioned(monkeypatch):
    from platoon_design import lmi
    from platoon_design.gains import mare

    def boom(*a, **k):
        raise SolverError("CLARABEL failed while solving the MARE (14) SDP: mocked")

    monkeypatch.setattr(lmi, "solve", boom)  # the cvxpy route (other solvers)
    monkeypatch.setattr(mare, "_solve_clarabel", boom)  # Clarabel's direct route
    with pytest.raises(SolverError) as exc:
        design_gains(Topology.bidirectional(6), xi=0.98**0.5, verify="sdp")
    assert "long platoons" not in str(exc.value) and "mocked" in str(exc.value)
    with pytest.raises(SolverError) as exc:
        design_gains(Topology.bidirectional(600), xi=1 - 1e-7, verify="sdp")
    assert "long platoons" in str(exc.value)
