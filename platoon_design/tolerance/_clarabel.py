r"""The episode-certificate LMIs handed to Clarabel directly, without cvxpy's compile (issue 22.3).

The problem is the one :class:`~platoon_design.tolerance.sdp.AutomatonSDP` states through
cvxpy: find node matrices ``P_q ⪰ I`` (per block) and, for ``σ > 0``, multipliers
``τ ≥ 0`` with, on every edge ``e = (q → q')``,

    ``c_e · R₀ᵀP_q R₀ − R_endᵀP_{q'}R_end − Σ_i τ_{e,i} C_{e,i} ⪰ 0``

(``R₀ = I``, ``R_end = M_e`` and no multipliers at ``σ = 0``). Every entry is linear in the
upper-triangle entries ``p_ij`` of the ``P``'s (the variables, as cvxpy's symmetric
variables are) and in ``τ``; the coefficients of a congruence ``P ↦ RᵀPR`` are computed
once per distinct ``R`` (:func:`congruence`), so an automaton's data are a few dense blocks
stacked into Clarabel's form ``min 0, b − Ax ∈ K`` — the cone of an ``n×n`` inequality is
``PSDTriangleConeT`` (upper triangle by columns, off-diagonal entries times ``√2``), and a
``2×2`` one of the vector form (``σ = 0``, two states) the second-order cone
``(x + z, x − z, 2y)`` of cvxpy's route. Only the factors ``c_e`` change between the
solves of a bisection, so the data are assembled once per automaton and the factors
scale a stored block.

Statuses are read as :func:`platoon_design.lmi.act_on` reads cvxpy's (Clarabel's names
mapped as cvxpy's Clarabel interface maps them): a solution is used (an inaccurate one
too; the numpy re-check decides), a proof of infeasibility means "not certified", and
anything else is a :class:`~platoon_design.errors.SolverError`. Every solution is
re-checked with numpy by the caller (:func:`~platoon_design.tolerance.certificates.recheck`).
"""

from __future__ import annotations

import math

import numpy as np

from .. import lmi

__all__: list[str] = []

#: Solve with Clarabel directly (``False``: through cvxpy; the benchmark and the tests
#: compare the two routes).
ENABLED = True
_R2 = math.sqrt(2.0)


def upper(d: int) -> tuple[np.ndarray, np.ndarray]:
    """Row and column indices of the upper triangle of a ``d×d`` matrix, column by column."""
    r, c = np.tril_indices(d)  # (r ≥ c) row by row  ↔  (c ≤ r) column by column
    return c, r


def congruence(R: np.ndarray) -> np.ndarray:
    """Coefficients of ``p ↦`` upper entries of ``RᵀPR`` (``R`` of shape (d, D)).

    ``p`` holds the upper entries ``p_ij`` (``i ≤ j``, column by column) of a symmetric
    ``P``; returns the (D(D+1)/2, d(d+1)/2) matrix ``Φ`` with ``upper(RᵀPR) = Φ p``.

    Examples
    --------
    >>> R = np.array([[1.0, 2.0], [0.0, 3.0]])
    >>> P = np.array([[2.0, 0.5], [0.5, 1.0]])
    >>> i, j = upper(2)
    >>> bool(np.allclose(congruence(R) @ P[i, j], (R.T @ P @ R)[i, j]))
    True
    """
    d, D = R.shape
    ia, ja = upper(D)
    ip, jp = upper(d)
    Ra, Rb = R[:, ia], R[:, ja]  # (d, u): columns a and b of R for each output entry
    out = Ra[ip] * Rb[jp]  # R_ia R_jb
    off = ip != jp
    out[off] += Ra[jp[off]] * Rb[ip[off]]  # + R_ja R_ib for i ≠ j
    return out.T


def sym_entries(C: np.ndarray) -> np.ndarray:
    """Upper entries of the symmetric matrices ``C`` (..., D, D) → (..., D(D+1)/2)."""
    i, j = upper(C.shape[-1])
    return (0.5 * (C + np.swapaxes(C, -1, -2)))[..., i, j]


def cone_rows(D: int, vector: bool) -> np.ndarray:
    """Map from the upper entries of a ``D×D`` inequality to its cone vector.

    ``PSDTriangleConeT``: off-diagonal entries times ``√2``; ``vector`` (``D = 2``): the
    second-order cone vector ``(x + z, x − z, 2y)`` of ``[[x, y], [y, z]]``.
    """
    if vector:
        return np.array([[1.0, 0.0, 1.0], [1.0, 0.0, -1.0], [0.0, 2.0, 0.0]])
    i, j = upper(D)
    return np.diag(np.where(i == j, 1.0, _R2))


class Data:
    """The cone data of one group of blocks, with the factor-scaled entries kept apart.

    :meth:`add_edges` and :meth:`add_nodes` append inequalities in bulk (numpy, no loop over
    edges); :meth:`solve` assembles ``A = A_fixed + Σ_e c_e A_e`` (the factor ``c_e``
    multiplies the source node's entries of edge ``e``) and calls Clarabel.
    """

    def __init__(self, n_vars: int, *, vector: bool):
        self.n_vars = n_vars
        self.vector = vector
        self.fixed: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # (rows, cols, vals)
        self.scaled: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []  # + edge
        self.b: list[np.ndarray] = []
        self.cones: list[tuple[str, int]] = []
        self.rows = 0

    def _entries(self, coef: np.ndarray, cols: np.ndarray):
        """Sparse entries of ``E`` stacked inequalities: ``coef`` (E, m, t) on the variables
        ``cols`` (E, t), rows from ``self.rows`` on; ``b − A x = s`` so ``A = −coef``."""
        m = coef.shape[1]
        e, r, c = np.nonzero(coef)
        return self.rows + m * e + r, cols[e, c], -coef[e, r, c], e

    def add_edges(self, k, src_cols, src_coef, dst_cols, dst_coef, tau_cols=None, tau_coef=None):
        """Edges ``k`` (E,): ``c_k · src_coef p_src + dst_coef p_dst (+ tau_coef τ)`` in the
        cone, each coefficient (E, m, ·) already mapped by :func:`cone_rows`."""
        k = np.asarray(k)
        E, m, _t = src_coef.shape
        r, c, v, e = self._entries(src_coef, src_cols)
        self.scaled.append((r, c, v, k[e]))
        self.fixed.append(self._entries(dst_coef, dst_cols)[:3])
        if tau_cols is not None:
            self.fixed.append(self._entries(tau_coef, tau_cols)[:3])
        self.b.append(np.zeros(E * m))
        self.cones += [("soc" if self.vector else "psd", m)] * E
        self.rows += E * m

    def add_nodes(self, cols: np.ndarray, d: int):
        """``P − I`` in the cone for every row of ``cols`` (nodes, d(d+1)/2)."""
        T = cone_rows(d, self.vector)
        i, j = upper(d)
        nn, m = cols.shape[0], T.shape[0]
        self.fixed.append(self._entries(np.broadcast_to(T, (nn, *T.shape)), cols)[:3])
        self.b.append(np.tile(-(T @ (i == j).astype(float)), nn))
        self.cones += [("soc" if self.vector else "psd", m)] * nn
        self.rows += nn * m

    def add_nonneg(self, cols: np.ndarray):
        """``τ ≥ 0``."""
        m = cols.size
        self.fixed.append((self.rows + np.arange(m), cols, -np.ones(m)))
        self.b.append(np.zeros(m))
        self.cones.append(("nonneg", m))
        self.rows += m

    def matrix(self, factors: np.ndarray):
        """``(A, b)`` for the edge factors ``factors``."""
        import scipy.sparse as sp

        parts = [*self.fixed, *((r, c, factors[e] * v) for r, c, v, e in self.scaled)]
        A = sp.csc_matrix(
            (
                np.concatenate([p[2] for p in parts]),
                (np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])),
            ),
            shape=(self.rows, self.n_vars),
        )
        return A, np.concatenate(self.b)

    def solve(self, factors: np.ndarray, *, what: str):
        """``(ok, status, x)`` as :func:`platoon_design.lmi.solve` (plus the solution)."""
        import clarabel
        import scipy.sparse as sp

        A, b = self.matrix(factors)
        cones = []
        for kind, m in self.cones:
            if kind == "nonneg":
                cones.append(clarabel.NonnegativeConeT(m))
            elif kind == "soc":
                cones.append(clarabel.SecondOrderConeT(m))
            else:
                cones.append(clarabel.PSDTriangleConeT(math.isqrt(8 * m + 1) // 2))
        P = sp.csc_matrix((self.n_vars, self.n_vars))
        return lmi.solve_clarabel(P, np.zeros(self.n_vars), A, b, cones, what=what)
