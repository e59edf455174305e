r"""The graph weighting ``Π`` of the triggering certificate ``V = δᵀ(Π ⊗ P)δ``:
:func:`_graph_part` (what the S-procedure blocks use) and :func:`graph_weights` (``Π``).

Conventions
-----------
* Undirected: ``Π = I``.
* Directed (issue 20.2): the weighting the gain design certified
  (:class:`~platoon_design.gains.graph_certificates.GraphWeighting`): an acyclic follower
  graph takes ``Π = diag(ε^{2·pos_i})`` (``pos_i`` the place of vehicle ``i`` in
  :attr:`~platoon_design.Topology.topological_order`), written as the scaled
  ``H̃ = SHS⁻¹``, ``S = diag(ε^{pos})``, so nothing over- or underflows at large ``N``; a
  graph with a cycle the dense Schur weighting ``Π = CᵀC``.
"""

from __future__ import annotations

import math

import numpy as np

from ..gains.synthesis import GainDesign

__all__: list[str] = []


def _graph_part(gd: GainDesign, epsilon=None, matrix=None) -> dict:
    """The graph weighting ``Π`` of ``V = δᵀ(Π ⊗ P)δ`` for the triggering certificate.

    Undirected: ``Π = I``. Directed (issue 20.2): the weighting the gain design certified
    (:class:`~platoon_design.gains.graph_certificates.GraphWeighting`, from
    ``GainDesign.weighting`` or recomputed by ``closed_loop_certificate``): an acyclic
    follower graph takes ``Π = diag(ε^{2·pos_i})`` (``pos_i`` the place of vehicle ``i`` in
    :attr:`Topology.topological_order`, 0-based), a graph with a cycle the dense Schur
    weighting ``Π = Re(U S² U*)``. ``epsilon``/``matrix``: a stored weighting (re-check).

    Returns a dict: ``kind`` (``"identity"``, ``"diagonal"``, ``"dense"``), ``epsilon``,
    ``matrix`` (``Π`` for ``"dense"``), ``H`` (the ``H`` the blocks use: for ``"diagonal"``
    the scaled ``H̃ = SHS⁻¹``, ``S = diag(ε^{pos})``, whose entries ``ε^{pos_i − pos_j}H_ij``
    never over- or underflow) and ``C`` (``Π = CᵀC`` for ``"dense"``, else ``None``).
    """
    top = gd.topology
    if not top.directed:
        if epsilon is not None or matrix is not None:
            raise ValueError("weighting: an undirected topology takes the identity weighting")
        return {"kind": "identity", "epsilon": None, "matrix": None, "H": top.H, "C": None}
    if epsilon is None and matrix is None:
        w = gd.weighting
        if w is None or w.kind == "identity":
            from ..gains.graph_certificates import closed_loop_certificate

            w = closed_loop_certificate(top, gd.model, gd.K, gd.P)
        if w.kind == "schur":
            from ..gains.graph_certificates import _graph_weight

            matrix = _graph_weight(top, w)
        else:
            epsilon = float(w.epsilon)
    if matrix is not None:
        Pi = np.asarray(matrix, dtype=float)
        if Pi.shape != (top.n, top.n) or not np.all(np.isfinite(Pi)):
            raise ValueError(f"weighting_matrix: expected a finite {top.n}x{top.n} matrix")
        Pi = 0.5 * (Pi + Pi.T)
        try:
            C = np.linalg.cholesky(Pi).T
        except np.linalg.LinAlgError as exc:
            raise ValueError("weighting_matrix: not positive definite") from exc
        return {"kind": "dense", "epsilon": None, "matrix": Pi, "H": top.H, "C": C}
    eps = float(epsilon)
    if not (math.isfinite(eps) and 0 < eps <= 1):
        raise ValueError(f"weighting_epsilon: expected 0 < epsilon <= 1, got {epsilon!r}")
    order = top.topological_order
    if order is None:
        raise ValueError(
            "weighting_epsilon: a diagonal graph weighting needs an acyclic follower graph"
        )
    pos = np.empty(top.n, dtype=float)
    pos[np.asarray(order, dtype=np.int64)] = np.arange(top.n)
    H = top.H
    lag = np.where(H != 0, pos[:, None] - pos[None, :], 0.0)  # >= 0 on the nonzeros of H
    Hs = H * eps**lag  # ε^{pos_i − pos_j} H_ij: no overflow (zero entries keep exponent 0)
    return {"kind": "diagonal", "epsilon": eps, "matrix": None, "H": Hs, "C": None, "pos": pos}


def graph_weights(gd: GainDesign, epsilon=None, matrix=None) -> np.ndarray:
    """``Π`` (dense ``N×N``) of a stored weighting; the diagonal one may underflow at large ``N``."""
    g = _graph_part(gd, epsilon, matrix)
    if g["kind"] == "identity":
        return np.eye(gd.topology.n)
    if g["kind"] == "dense":
        return g["matrix"]
    return np.diag(g["epsilon"] ** (2.0 * g["pos"]))
