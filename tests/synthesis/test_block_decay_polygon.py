"""Complex spectra of a directed ``H`` (issue 23): the block decay and the polygon LMI's polygon.

References are computed here from a dense ``H`` written down from the graph (a directed ring
of followers, every follower also pinned to the leader: ``H = 2I − C`` with ``C`` the cyclic
shift, so ``λ_k = 2 − e^{2πik/N}`` lie on the circle of centre 2 and radius 1):

* ``1 − λ_max(F_λᴴ P F_λ, P)`` with ``F_λ = A − λBK`` by ``scipy.linalg.eigh`` (generalised
  symmetric eigenproblem), against ``_block_decay`` and ``closed_loop_certificate``;
* the polygon of ``polygon_vertices`` must contain every eigenvalue and, beyond 24 hull
  vertices, the whole disc ``|λ − c| ≤ max_k |λ_k − c|`` (``c`` the midpoint of the real
  extent) that it replaces: the distance from ``c`` to every edge's line is at least the radius.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from platoon_design import PlatoonModel, Topology
from platoon_design.gains._closed_loop import _block_decay
from platoon_design.gains._general_design import polygon_vertices
from platoon_design.gains.graph_certificates import closed_loop_certificate


def ring(n: int) -> tuple[Topology, np.ndarray]:
    """Directed ring 1 → 2 → … → n → 1, every follower pinned: the topology and a dense ``H``."""
    arcs = [(i, i % n + 1) for i in range(1, n + 1)] + [(0, i) for i in range(1, n + 1)]
    H = 2.0 * np.eye(n)
    for i, j in arcs:
        if i:  # j receives from i: row j of the Laplacian
            H[j - 1, i - 1] -= 1.0
    return Topology.from_edges(n, arcs, directed=True), H


def dense_block_decay(model, K, P, lam) -> float:
    F = model.A - lam * model.B @ K
    G = F.conj().T @ P @ F
    return 1.0 - float(sla.eigh((G + G.conj().T) / 2, P, eigvals_only=True)[-1])


@pytest.mark.parametrize("kind", ["euler", "lag"])
def test_block_decay_of_complex_eigenvalues_matches_the_dense_generalised_eigenproblem(kind):
    topo, H = ring(5)
    lams = np.linalg.eigvals(H)
    assert np.ptp(lams.imag) > 1.0  # a genuinely complex spectrum
    model = PlatoonModel() if kind == "euler" else PlatoonModel.actuator_lag(0.2, tau=0.5)
    rng = np.random.default_rng(7)
    n = model.n_states
    K = rng.uniform(0.2, 1.5, (1, n))
    X = rng.standard_normal((n, n))
    P = X @ X.T + n * np.eye(n)
    got = _block_decay(model, K, P, lams)
    want = np.array([dense_block_decay(model, K, P, lam) for lam in lams])
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)
    # and what a directed certificate reports as alpha_0 is the smallest of them
    w = closed_loop_certificate(topo, model, K, P)
    assert w.block_decay_rate == pytest.approx(want.min(), rel=1e-9, abs=1e-9)


def _inside_convex(V: np.ndarray, z: np.ndarray, tol: float) -> np.ndarray:
    """Is each point of ``z`` inside the convex polygon ``V`` (vertices in order)?"""
    a, b = V, np.roll(V, -1)
    cross = ((b - a)[None].conj() * (z[:, None] - a[None])).imag  # >= 0: left of edge a → b
    s = np.sign(cross.sum(axis=1, keepdims=True) + 0.0)
    return np.all(cross * np.where(s == 0, 1, s) >= -tol, axis=1)


@pytest.mark.parametrize("n", [5, 30, 41])
def test_polygon_contains_the_spectrum_and_beyond_24_vertices_its_disc(n):
    topo, H = ring(n)
    lams = np.linalg.eigvals(H)
    V = polygon_vertices(topo)
    assert np.all(_inside_convex(V, lams, 1e-9)), "an eigenvalue of H outside the polygon"
    if n <= 24:
        return
    assert V.size <= 24 < n  # the hull (n vertices) was replaced by a bounded polygon
    c = 0.5 * (lams.real.min() + lams.real.max())
    r = float(np.abs(lams - c).max())
    a, b = V, np.roll(V, -1)
    # distance from c to the line through each edge
    dist = np.abs(((b - a).conj() * (c - a)).imag) / np.abs(b - a)
    assert np.all(dist >= r * (1 - 1e-12)), (dist.min(), r)
    # and points of the disc's boundary (a dense sample) are inside
    circle = c + r * np.exp(2j * np.pi * np.linspace(0.0, 1.0, 1000, endpoint=False))
    assert np.all(_inside_convex(V, circle, 1e-9))
