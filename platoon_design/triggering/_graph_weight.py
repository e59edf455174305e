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
  graph with a cycle a dense, well-conditioned ``Π`` chosen by a small SDP
  (:func:`_cycle_weight`), written as ``Π = CᵀC``.

Graphs with a cycle (issue 20)
------------------------------
The gain design certifies a cyclic digraph with the Schur weighting ``Π = Re(U S² U*)``
(:mod:`platoon_design.gains.graph_certificates`), whose ``S = diag(ε^{−i})`` makes
``cond(Π) = ε^{−2(N−1)}``: 10⁵–10²⁰ on random digraphs of 5–12 followers. In the
per-vehicle S-procedure the trigger constraints ``σ|q̂_i|² − |e_i|² ≥ 0`` are written in the
coordinates ``(C ⊗ L)``, so their blocks carry ``cond(Π)``, and Clarabel fails or stalls.
The triggering certificate does not need the gain design's ``Π``: any ``Π ≻ 0`` with
``V = δᵀ(Π ⊗ P)δ`` decreasing will do, and ``P`` is re-optimised by the triggering LMI
anyway. With the gain design's ``P`` fixed the decrease is *linear* in ``Π``, so ``Π`` is
the solution of the SDP

``minimise κ  s.t.  Jᵀ(Π⊗P)J − (1 − f·α₀)·Π⊗P ⪯ −10⁻⁸·(I⊗P),  I ⪯ Π ⪯ κI,  κ ≤ 10⁴``,

``J = I⊗A − H⊗BK``, ``α₀`` the per-eigenvalue rate ``min_l 1 − λ_max(F_lᴴPF_l, P)`` (an
upper bound of the rate of any ``Π``), ``f`` the first of :data:`_CYCLE_FRACTIONS`
(0.95, 0.8, 0.5, 0.25) at which it is feasible: ``N(N+1)/2 + 1`` unknowns, one ``nN×nN``
block. ``tests/triggering/test_cyclic_weighting.py`` measures it on cyclic random
digraphs of ``tools/acceptance_matrix.py`` that the Schur weighting could not certify
(``cond(Π)`` of both, and the rate each certifies with the gain design's ``P``). The returned ``Π`` is
only a choice: it is normalised (``λ_min = 1``), rounded to :data:`_ROUND_BITS` mantissa
bits (a recomputation gets the same matrix although a solver's last digits may differ),
and kept only when numpy confirms ``Π ≻ 0`` and a decrease of ``V`` with the gain design's
``P`` (``λ_max(Jᵀ(Π⊗P)J, Π⊗P) < 1``); otherwise (solver failure, infeasible at every
``f``, a platoon beyond the dense route's ``n·N ≤ 96``) the Schur weighting is used as
before. The SDP is only asked when the Schur weighting is ill conditioned
(``cond > 10⁴``, :data:`_SCHUR_KEEP_COND`): a well-conditioned Schur ``Π`` is kept, since on
some digraphs it certified a larger rate than the SDP-chosen one. The choice is a function of ``(H, A, B, K, P)`` only and cached on them, so the
certificate's re-check (``from_dict``) rebuilds the same ``Π``; every certificate is then
re-checked with it as before.

Best of both (issue 20)
-----------------------
Neither weighting certifies more everywhere: on the cyclic digraphs of
``tools/acceptance_matrix.py`` the SDP-chosen ``Π`` certifies larger rates on some (seed 1019
× ZOH), the Schur one on others (seed 1010 × lag). :func:`weighting_choices` lists the
weightings a design certifies with — the default one above, then the other where it is
available (the Schur ``Π`` only up to ``cond ≤`` :data:`_SCHUR_TRY_COND`) — and
:func:`~platoon_design.triggering.certificates.certify` keeps the better certificate, each
re-checked with numpy; the certificate names its weighting (``graph_weighting``:
``"schur"`` or ``"sdp"``), and its re-check rebuilds that ``Π`` (``choice`` of
:func:`_graph_part`). ``tests/triggering/test_cyclic_best.py`` computes each single
weighting's rate and checks that the design reaches the better one.
"""

from __future__ import annotations

import hashlib
import math

import numpy as np

from .. import lmi
from ..errors import SolverError
from ..gains.synthesis import GainDesign

__all__: list[str] = []

#: A graph with a cycle keeps the gain design's Schur weighting when its condition number is
#: at most this (the triggering LMI handles it, and it certified larger rates than the
#: SDP-chosen ``Π`` on some digraphs, issue 20); above it the SDP-chosen ``Π`` is used.
_SCHUR_KEEP_COND = 1e4
#: Largest condition number of the SDP-chosen weighting of a graph with a cycle.
_CYCLE_COND = 1e4
#: Largest condition number of a block-diagonal ``Π`` (over the strongly connected components)
#: kept before the dense one is tried.
_BLOCK_COND = 1e3
#: Fractions ``f`` of the per-eigenvalue rate ``α₀`` the SDP asks of ``Π``, tried in order.
_CYCLE_FRACTIONS = (0.95, 0.8, 0.5, 0.25)
#: Strict margin of the SDP's decrease (relative to ``I ⊗ P``, ``λ_max(P) = 1``).
_CYCLE_MARGIN = 1e-8
#: Mantissa bits kept of the SDP-chosen ``Π`` (so that a recomputation gives the same matrix).
_ROUND_BITS = 30
#: Largest ``n·N`` for which the weighting of a graph with a cycle is chosen by the SDP
#: (the dense per-vehicle triggering route's limit, ``sprocedure._DIRECTED_DENSE_NX``).
_CYCLE_SDP_NX = 96
#: ``sha256(H, A, B, K, P)`` → the chosen ``Π`` (``None``: the Schur weighting).
_CYCLE_CACHE: dict = {}


def _round_mantissa(X: np.ndarray, bits: int) -> np.ndarray:
    """``X`` with every entry rounded to ``bits`` mantissa bits (zero stays zero)."""
    m, e = np.frexp(X)
    return np.ldexp(np.round(np.ldexp(m, bits)), e - bits)


def _cycle_key(gd: GainDesign) -> str:
    h = hashlib.sha256()
    for X in (gd.topology.H, gd.model.A, gd.model.B, gd.K, gd.P):
        X = np.ascontiguousarray(np.asarray(X, dtype=float))
        h.update(repr(X.shape).encode())
        h.update(X.tobytes())
    return h.hexdigest()


def _decrease(J: np.ndarray, Pi: np.ndarray, P: np.ndarray) -> float:
    """``λ_max(Jᵀ(Π⊗P)J, Π⊗P)`` (numpy; ``< 1``: ``V`` decreases on the closed loop ``J``)."""
    import scipy.linalg as sla

    W = np.kron(Pi, P)
    return float(sla.eigh(lmi.sym(J.T @ W @ J), lmi.sym(W), eigvals_only=True)[-1])


def _cycle_weight(gd: GainDesign) -> np.ndarray | None:
    """The well-conditioned ``Π`` of a graph with a cycle (module docstring), or ``None``
    when the SDP gives none that numpy confirms (then the Schur weighting is used)."""
    top, model = gd.topology, gd.model
    n, nx = top.n, int(model.A.shape[0])
    if n * nx > _CYCLE_SDP_NX:
        return None
    key = _cycle_key(gd)
    if key in _CYCLE_CACHE:
        got = _CYCLE_CACHE[key]
        return None if got is None else got.copy()
    out = _solve_cycle_weight(gd)
    _CYCLE_CACHE[key] = out
    return None if out is None else out.copy()


def _scc_pattern(H: np.ndarray) -> np.ndarray:
    """``same[i, j]``: followers ``i`` and ``j`` lie in one strongly connected component of
    the follower graph (the sparsity pattern of a block-diagonal ``Π``)."""
    import scipy.sparse as sps
    from scipy.sparse.csgraph import connected_components

    _, lab = connected_components(sps.csr_matrix(H != 0), directed=True, connection="strong")
    return lab[:, None] == lab[None, :]


def _solve_cycle_weight(gd: GainDesign) -> np.ndarray | None:
    """Solve the SDP of :func:`_cycle_weight` (uncached): ``Π`` block diagonal over the
    strongly connected components first (the S-procedure LMI keeps the sparsity of ``H``),
    kept when ``cond(Π) ≤`` :data:`_BLOCK_COND`; otherwise ``Π`` dense. In each, the first
    fraction ``f`` of :data:`_CYCLE_FRACTIONS` at which ``cond(Π) ≤`` :data:`_CYCLE_COND`."""
    top, model = gd.topology, gd.model
    n = top.n
    H = np.asarray(top.H, dtype=float)
    A, B, K = (np.asarray(x, dtype=float) for x in (model.A, model.B, gd.K))
    P = lmi.sym(np.asarray(gd.P, dtype=float))
    P = P / float(np.linalg.eigvalsh(P)[-1])
    from ..gains._closed_loop import _block_decay, distinct_eigenvalues

    a0 = float(_block_decay(model, K, P, distinct_eigenvalues(top)).min())
    if not 0 < a0 < 1:
        return None
    J = np.kron(np.eye(n), A) - np.kron(H, B @ K)
    same = _scc_pattern(H)
    X = _weight_sdp(J, P, a0, same)
    if X is not None and np.linalg.cond(X) <= _BLOCK_COND:
        return X
    dense = _weight_sdp(J, P, a0, None)
    return dense if dense is not None else X


def _weight_sdp(J, P, a0: float, pattern) -> np.ndarray | None:
    """``Π`` of the SDP (module docstring) with the zero pattern ``~pattern`` (``None``:
    dense), normalised, rounded and confirmed by numpy; ``None`` when none is found."""
    import cvxpy as cp

    n = J.shape[0] // P.shape[0]
    Pi = cp.Variable((n, n), symmetric=True, name="Pi")
    kappa = cp.Variable(name="kappa")
    oma = cp.Parameter(name="one_minus_alpha")
    W = cp.kron(Pi, P)
    M = J.T @ W @ J - oma * W
    cons = [
        0.5 * (M + M.T) << -_CYCLE_MARGIN * np.kron(np.eye(n), P),
        Pi >> np.eye(n),
        Pi << kappa * np.eye(n),
        kappa <= _CYCLE_COND,
    ]
    if pattern is not None:
        cons.append(cp.multiply((~pattern).astype(float), Pi) == 0)
    prob = cp.Problem(cp.Minimize(kappa), cons)
    for f in _CYCLE_FRACTIONS:
        oma.value = 1.0 - f * a0
        try:
            ok, _status, _ = lmi.solve(
                prob, "CLARABEL", what="the graph weighting of a digraph with a cycle", warn=False
            )
        except SolverError:
            continue
        if not ok or Pi.value is None:
            continue
        X = lmi.sym(np.asarray(Pi.value, dtype=float))
        if pattern is not None:
            X = np.where(pattern, X, 0.0)  # exact zeros: the LMI keeps the sparsity of H
        if not np.all(np.isfinite(X)):
            continue
        lo = float(np.linalg.eigvalsh(X)[0])
        if not lo > 0:
            continue
        X = lmi.sym(_round_mantissa(X / lo, _ROUND_BITS))
        if np.count_nonzero(X - np.diag(np.diag(X))) == 0:
            continue  # a diagonal Π would be read with per-unit-weight multipliers
        try:
            np.linalg.cholesky(X)
        except np.linalg.LinAlgError:
            continue
        if _decrease(J, X, P) < 1.0:  # numpy confirms V decreases with the gain design's P
            return X
    return None


#: Largest condition number of the gain design's Schur weighting for which a digraph with a
#: cycle also certifies with it when the SDP-chosen ``Π`` is the default (best of both,
#: :func:`weighting_choices`); above it the Schur blocks carry ``cond(Π)`` past what the
#: LMI's numerics can resolve.
_SCHUR_TRY_COND = 1e8
#: The labels of the two weightings of a digraph with a cycle (``graph_weighting`` of a
#: certificate): the gain design's Schur ``Π`` and the SDP-chosen one.
WEIGHTING_CHOICES = ("schur", "sdp")


def _schur_matrix(gd: GainDesign):
    """The gain design's Schur weighting of a digraph with a cycle (``None`` otherwise)."""
    top = gd.topology
    if not top.directed:
        return None
    w = gd.weighting
    if w is None or w.kind == "identity":
        from ..gains.graph_certificates import closed_loop_certificate

        w = closed_loop_certificate(top, gd.model, gd.K, gd.P)
    if w.kind != "schur":
        return None
    from ..gains.graph_certificates import _graph_weight

    return _graph_weight(top, w)


def weighting_choices(gd: GainDesign) -> tuple[str, ...]:
    """The weightings a digraph with a cycle certifies with (issue 20, best of both): the
    default one (:func:`_graph_part` without a choice) first, then the other where it is
    available — the SDP-chosen ``Π`` where the SDP gives one, the Schur ``Π`` where its
    ``cond ≤`` :data:`_SCHUR_TRY_COND`. ``()`` for any other topology (one weighting)."""
    schur = _schur_matrix(gd)
    if schur is None:
        return ()
    cond = float(np.linalg.cond(schur))
    sdp = _cycle_weight(gd) is not None
    default = "schur" if cond <= _SCHUR_KEEP_COND or not sdp else "sdp"
    out = [default]
    if default == "schur" and sdp:
        out.append("sdp")
    elif default == "sdp" and cond <= _SCHUR_TRY_COND:
        out.append("schur")
    return tuple(out)


def _graph_part(gd: GainDesign, epsilon=None, matrix=None, *, choice: str | None = None) -> dict:
    """The graph weighting ``Π`` of ``V = δᵀ(Π ⊗ P)δ`` for the triggering certificate.

    Undirected: ``Π = I``. Directed (issue 20.2): the weighting the gain design certified
    (:class:`~platoon_design.gains.graph_certificates.GraphWeighting`, from
    ``GainDesign.weighting`` or recomputed by ``closed_loop_certificate``): an acyclic
    follower graph takes ``Π = diag(ε^{2·pos_i})`` (``pos_i`` the place of vehicle ``i`` in
    :attr:`Topology.topological_order`, 0-based), a graph with a cycle the dense Schur
    weighting ``Π = Re(U S² U*)``. ``epsilon``/``matrix``: a stored weighting (re-check).
    ``choice`` (a digraph with a cycle): ``"schur"`` or ``"sdp"`` (:data:`WEIGHTING_CHOICES`)
    instead of the default rule (the Schur ``Π`` when its ``cond ≤`` :data:`_SCHUR_KEEP_COND`,
    else the SDP-chosen one, else the Schur one).

    Returns a dict: ``kind`` (``"identity"``, ``"diagonal"``, ``"dense"``), ``epsilon``,
    ``matrix`` (``Π`` for ``"dense"``), ``H`` (the ``H`` the blocks use: for ``"diagonal"``
    the scaled ``H̃ = SHS⁻¹``, ``S = diag(ε^{pos})``, whose entries ``ε^{pos_i − pos_j}H_ij``
    never over- or underflow) and ``C`` (``Π = CᵀC`` for ``"dense"``, else ``None``).
    """
    top = gd.topology
    if not top.directed:
        if choice is not None:
            raise ValueError(
                f"graph_weighting: {choice!r} applies to a digraph with a cycle only (an "
                "undirected topology takes the identity weighting)"
            )
        if epsilon is not None or matrix is not None:
            raise ValueError("weighting: an undirected topology takes the identity weighting")
        return {"kind": "identity", "epsilon": None, "matrix": None, "H": top.H, "C": None}
    if choice is not None:
        if choice not in WEIGHTING_CHOICES:
            raise ValueError(
                f"graph_weighting: expected one of {WEIGHTING_CHOICES} or None, got {choice!r}"
            )
        if epsilon is not None or matrix is not None:
            raise ValueError("graph_weighting: give a choice or a stored weighting, not both")
        schur = _schur_matrix(gd)
        if schur is None:
            raise ValueError(
                f"graph_weighting: {choice!r} applies to a digraph with a cycle only (this "
                "topology has one weighting)"
            )
        matrix = _cycle_weight(gd) if choice == "sdp" else schur
        if matrix is None:
            raise ValueError(
                "graph_weighting: the SDP gives no weighting for this gain design (only the "
                "Schur one)"
            )
    if epsilon is None and matrix is None:
        w = gd.weighting
        if w is None or w.kind == "identity":
            from ..gains.graph_certificates import closed_loop_certificate

            w = closed_loop_certificate(top, gd.model, gd.K, gd.P)
        if w.kind == "schur":
            from ..gains.graph_certificates import _graph_weight

            schur = _graph_weight(top, w)
            # a well-conditioned Schur Π is kept (it certified before, often a larger rate);
            # otherwise the SDP-chosen Π, and the Schur Π when that SDP gives none
            matrix = None if np.linalg.cond(schur) <= _SCHUR_KEEP_COND else _cycle_weight(gd)
            if matrix is None:
                matrix = schur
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


def graph_weights(
    gd: GainDesign, epsilon=None, matrix=None, *, choice: str | None = None
) -> np.ndarray:
    """``Π`` (dense ``N×N``) of a stored weighting; the diagonal one may underflow at large ``N``."""
    g = _graph_part(gd, epsilon, matrix, choice=choice)
    if g["kind"] == "identity":
        return np.eye(gd.topology.n)
    if g["kind"] == "dense":
        return g["matrix"]
    return np.diag(g["epsilon"] ** (2.0 * g["pos"]))
