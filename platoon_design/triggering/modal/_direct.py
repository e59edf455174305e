r"""The modal trigger LMI of :class:`~platoon_design.triggering.modal.blocks._Problem` handed to
Clarabel directly (issue 22.3), without cvxpy's compile.

The problem is the margin form of :mod:`.blocks`: ``max t`` subject to ``t ≤ 1``, ``τ_g ≥ 0``
(jointly, ``σ > 0``), per mode ``P̃_j ⪰ t·I`` (``⪰ I`` at ``σ = 0``) and, per phase,
``−M_j(P̃_j, τ) ⪰ t·I``, with ``τ = 1`` on safe steps; or, in the *free-multiplier form*
(``free=True``, ``σ > 0``), ``τ_d ≥ 0`` a variable and ``P̃_j ⪰ I``. Every ``M_j`` is affine in ``(P̃_j, τ)``, so its coefficients are
read off :meth:`_Blocks.numeric` (the same numpy expression the re-check uses) at the basis
of symmetric matrices, all modes at once; the cone data are assembled as sparse arrays in
Clarabel's form ``min qᵀx, b − Ax ∈ K`` (``PSDTriangleConeT``: upper triangle by columns,
off-diagonal entries times ``√2``, as :func:`platoon_design.gains.mare._svec_rows`). What
does not change between the solves of one problem (the sparsity pattern in CSC order, the
cones, the constant entries) is kept in a :class:`_Layout`; each solve recomputes only the
entries that depend on ``σ`` and the rates, with the arithmetic of the former per-solve
assembly (:func:`_assemble_reference`, the same arrays bit for bit).

Only ``Solved`` and ``AlmostSolved`` (cvxpy's ``optimal_inaccurate``: flagged inaccurate, as
the cvxpy route flags it) are used here; any other outcome (a failure, an exception) returns
``None`` and the caller solves the same rates through cvxpy, whose retries and typed errors
then apply unchanged. What is returned is re-checked
with numpy like any solution (:func:`.certify._recheck_margins`).
"""

from __future__ import annotations

import math
import time

import numpy as np

__all__: list[str] = []

#: Hand the modal LMI to Clarabel directly (``False``: always through cvxpy).
ENABLED = True
_R2 = math.sqrt(2.0)
#: The Clarabel statuses used here, as cvxpy names them (``AlmostSolved`` is cvxpy's
#: ``optimal_inaccurate``: accepted with the inaccurate flag, as the cvxpy route does).
_STATUS = {"Solved": "optimal", "AlmostSolved": "optimal_inaccurate"}


def _sym_basis(nx: int) -> np.ndarray:
    """``E_k`` (k, nx, nx): ``E_ii`` and ``E_ij + E_ji`` (i < j), in svec order."""
    out = []
    for j in range(nx):
        for i in range(j + 1):
            E = np.zeros((nx, nx))
            E[i, j] = E[j, i] = 1.0
            out.append(E)
    return np.array(out)


def _svec(M: np.ndarray) -> np.ndarray:
    """``svec`` of the symmetric part of ``M`` (..., k, k) → (..., k(k+1)/2)."""
    k = M.shape[-1]
    iu, ju = [], []
    for j in range(k):
        for i in range(j + 1):
            iu.append(i)
            ju.append(j)
    iu, ju = np.array(iu), np.array(ju)
    S = 0.5 * (M + np.swapaxes(M, -1, -2))
    scale = np.where(iu == ju, 1.0, _R2)
    return S[..., iu, ju] * scale


def solve(problem, sigma: float, alpha: float, gamma: float | None, *, free: bool = False):
    """``(t, P̃ (n, nx, nx), τ_g, τ_d, seconds, status)`` of the margin problem (``τ_d``
    ``None`` unless ``free``), or ``None`` (use cvxpy)."""
    try:
        import clarabel
    except ImportError:  # pragma: no cover - clarabel is cvxpy's default solver
        return None
    t0 = time.perf_counter()
    lays = problem.__dict__.setdefault("_layouts", {})
    lay = lays.get(free)
    if lay is None:
        lay = lays[free] = _Layout(problem, free=free)
    P, q, A, b, cones = lay.data(sigma, alpha, gamma)
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    try:
        sol = clarabel.DefaultSolver(P, q, A, b, cones, settings).solve()
    except Exception:  # the cvxpy route reports it, typed
        return None
    status = _STATUS.get(str(sol.status))
    if status is None:
        return None
    x = np.asarray(sol.x, dtype=float)
    if x.shape != (lay.nvar,) or not np.isfinite(x).all():
        return None
    off, n, nb = lay.off, lay.n, lay.nb
    Pt = np.einsum("jk,kab->jab", x[off:].reshape(n, nb), lay.basis)
    tau = max(0.0, float(x[lay.col_tau_g])) if lay.has_tau else None
    tau_d = max(0.0, float(x[1])) if lay.free else None
    return float(x[0]), Pt, tau, tau_d, time.perf_counter() - t0, status


class _Layout:
    """What the Clarabel data of one :class:`~.blocks._Problem` keep between solves (issue
    22.3): the sparsity pattern of ``A`` in CSC order, the cones, ``P``, ``q`` and the constant
    entries; only the entries that depend on ``σ`` and the rates (the blocks' coefficients
    :meth:`_Blocks.numeric` and the multiplier terms) are recomputed per solve, with the
    arithmetic of :func:`_assemble_reference` (the same arrays, bit for bit)."""

    def __init__(self, problem, *, free: bool = False):
        import clarabel
        import scipy.sparse as sp

        blocks, positive, joint = problem.blocks, problem.positive, problem.joint
        self.blocks, self.positive, self.joint = blocks, positive, joint
        self.free = free = bool(free and positive)
        self.n, self.nx = n, nx = blocks.lam.size, blocks.nx
        self.basis = _sym_basis(nx)
        self.nb = nb = self.basis.shape[0]
        self.has_tau = has_tau = joint and positive
        # x = [t, (τ_d: free form), (τ_g: joint, σ > 0), P̃_0 (nb), P̃_1, ...]
        self.off = off = 1 + int(free) + int(has_tau)
        self.col_tau_g = (2 if free else 1) if has_tau else None
        self.nvar = nvar = off + n * nb
        self.phases = ["nom", "att"] if joint else ["nom"]
        nph = len(self.phases)
        self.k_lmi = k_lmi = 2 * nx if positive else nx
        self.d_lmi = d_lmi = k_lmi * (k_lmi + 1) // 2
        self.d_p = d_p = nb
        self.sv_idx = {k: _svec_index(k) for k in {nx, k_lmi}}
        svI_lmi, svI_p = _svec(np.eye(k_lmi)), _svec(np.eye(nx))
        sv_basis = _svec(self.basis)
        r0 = off  # t ≤ 1, (τ_d ≥ 0), (τ_g ≥ 0)
        R = d_p + nph * d_lmi
        j = np.arange(n)
        base = r0 + j * R
        pcol = off + j[:, None] * nb + np.arange(nb)[None, :]
        # (rows, cols, values) in the order of _assemble_reference; None: filled per solve
        R_, C_, V_ = [np.arange(r0)], [np.arange(r0)], [np.array([1.0, -1.0, -1.0][:r0])]
        for e in range(nb):
            nz = np.flatnonzero(sv_basis[e])
            R_.append((base[:, None] + nz[None, :]).ravel())
            C_.append(np.repeat(pcol[:, e], nz.size))
            V_.append(np.tile(-sv_basis[e][nz], n))
        b_modes = np.zeros((n, R))
        if positive and not free:  # P̃_j − t·I ⪰ 0
            nz = np.flatnonzero(svI_p)
            R_.append((base[:, None] + nz[None, :]).ravel())
            C_.append(np.zeros(n * nz.size, dtype=int))
            V_.append(np.tile(svI_p[nz], n))
        else:
            b_modes[:, :d_p] = -svI_p  # P̃_j − I ⪰ 0 (σ = 0, free form)
        rr = np.arange(d_lmi)
        self.lin_at, self.tau_at = [], []  # value slices filled per solve
        for k, ph in enumerate(self.phases):
            rows_k = (base + d_p + k * d_lmi)[:, None] + rr[None, :]
            at = []
            for e in range(nb):
                R_.append(rows_k.ravel())
                C_.append(np.repeat(pcol[:, e], d_lmi))
                at.append(len(V_))
                V_.append(None)
            self.lin_at.append(at)
            R_.append(rows_k.ravel())
            C_.append(np.zeros(n * d_lmi, dtype=int))
            V_.append(np.tile(svI_lmi, n))
            if positive and (ph != "nom" or free):
                R_.append(rows_k.ravel())  # τ_g (column 1; 2 in the free form), τ_d (1)
                C_.append(np.full(n * d_lmi, 1 if ph == "nom" else self.col_tau_g, dtype=int))
                self.tau_at.append(len(V_))
                V_.append(None)
            else:
                self.tau_at.append(None)
        sizes = [r.size for r in R_]
        self.bounds = np.concatenate([[0], np.cumsum(sizes)])
        self.vals = np.concatenate(
            [np.zeros(z) if v is None else v for v, z in zip(V_, sizes, strict=True)]
        )
        rows, cols = np.concatenate(R_), np.concatenate(C_)
        self.nrows = nrows = r0 + n * R
        # the CSC order of the entries (no duplicates: each (row, column) is set once)
        ids = np.arange(1, rows.size + 1, dtype=float)
        pat = sp.csc_array((ids, (rows, cols)), shape=(nrows, nvar))
        pat.sum_duplicates()
        pat.sort_indices()
        if pat.nnz != rows.size:  # pragma: no cover - the pattern above has no duplicates
            raise AssertionError("modal direct route: duplicate entries in the LMI data")
        self.perm = pat.data.astype(np.intp) - 1
        self.indices, self.indptr = pat.indices.copy(), pat.indptr.copy()
        self.b0 = np.concatenate([np.array([1.0, 0.0, 0.0][:r0]), b_modes.ravel()])
        self.b_base = base
        self.cones = [clarabel.NonnegativeConeT(r0)]
        for _ in range(n):
            self.cones.append(clarabel.PSDTriangleConeT(nx))
            self.cones += [clarabel.PSDTriangleConeT(k_lmi)] * nph
        self.q = np.zeros(nvar)
        self.q[0] = -1.0
        self.P = sp.csc_array((nvar, nvar))
        self.zeros = np.zeros((n, nx, nx))
        self.R = R

    def data(self, sigma: float, alpha: float, gamma: float | None):
        """``(P, q, A, b, cones)`` at ``σ`` and the rates."""
        import scipy.sparse as sp

        blocks, positive, n, nx = self.blocks, self.positive, self.n, self.nx
        s = math.sqrt(sigma) if positive else 0.0
        rates = {"nom": 1.0 - alpha, "att": 1.0 + (0.0 if gamma is None else gamma)}
        vals = self.vals.copy()
        b = self.b0.copy()
        iu, ju, scale = self.sv_idx[self.k_lmi]
        for k, ph in enumerate(self.phases):
            rate = rates[ph]
            for e, E in enumerate(self.basis):
                M = blocks.numeric(ph, np.broadcast_to(E, (n, nx, nx)), 0.0, s, rate)
                v = _svec_at(M if positive else M[:, :nx, :nx], iu, ju, scale)
                lo = self.bounds[self.lin_at[k][e]]
                vals[lo : lo + v.size] = v.ravel()
            if positive:
                C = _svec_at(blocks.numeric(ph, self.zeros, 1.0, s, rate), iu, ju, scale)
                if ph == "nom" and not self.free:  # τ = 1 on safe steps: a constant
                    first = self.b0.size - n * self.R + self.d_p + k * self.d_lmi
                    rows = first + np.arange(n)[:, None] * self.R + np.arange(self.d_lmi)
                    b[rows] = -C
                else:
                    lo = self.bounds[self.tau_at[k]]
                    vals[lo : lo + C.size] = C.ravel()
        A = sp.csc_array(
            (vals[self.perm], self.indices.copy(), self.indptr.copy()),
            shape=(self.nrows, self.nvar),
        )
        return self.P, self.q, A, b, list(self.cones)


def _svec_index(k: int):
    """Row/column indices of the upper triangle by columns and the ``√2`` scale (svec order)."""
    iu, ju = [], []
    for j in range(k):
        for i in range(j + 1):
            iu.append(i)
            ju.append(j)
    iu, ju = np.array(iu), np.array(ju)
    return iu, ju, np.where(iu == ju, 1.0, _R2)


def _svec_at(M: np.ndarray, iu, ju, scale) -> np.ndarray:
    """:func:`_svec` with its indices precomputed (the same arithmetic)."""
    S = 0.5 * (M + np.swapaxes(M, -1, -2))
    return S[..., iu, ju] * scale


def _assemble_reference(
    problem, sigma: float, alpha: float, gamma: float | None, *, free: bool = False
):
    """The former per-solve assembly ``(P, q, A, b, cones)``, every part rebuilt at each call:
    the reference of ``tests/codesign/test_modal_direct.py`` (the cached :class:`_Layout` gives
    the same arrays bit for bit)."""
    import clarabel
    import scipy.sparse as sp

    blocks, positive, joint = problem.blocks, problem.positive, problem.joint
    n, nx = blocks.lam.size, blocks.nx
    s = math.sqrt(sigma) if positive else 0.0
    basis = _sym_basis(nx)
    nb = basis.shape[0]
    has_tau = joint and positive
    free = bool(free and positive)
    off = 1 + int(free) + int(has_tau)  # x = [t, (τ_d), (τ_g), P̃_0 (nb), P̃_1, ...]
    col_g = 2 if free else 1
    nvar = off + n * nb
    phases = [("nom", 1.0 - alpha)]
    if joint:
        phases.append(("att", 1.0 + (0.0 if gamma is None else gamma)))
    k_lmi = 2 * nx if positive else nx
    d_lmi, d_p = k_lmi * (k_lmi + 1) // 2, nb
    rows, cols, vals, b_parts, cones = [], [], [], [], []
    r0 = 0
    # t ≤ 1, (τ_d ≥ 0), (τ_g ≥ 0)
    rows += [0]
    cols += [0]
    vals += [1.0]
    b_parts.append(np.array([1.0]))
    for c in range(1, off):
        rows += [c]
        cols += [c]
        vals += [-1.0]
        b_parts.append(np.array([0.0]))
    r0 = len(b_parts)
    cones.append(clarabel.NonnegativeConeT(r0))
    svI_lmi = _svec(np.eye(k_lmi))
    svI_p = _svec(np.eye(nx))
    sv_basis = _svec(basis)  # (nb, d_p)
    zeros = np.zeros((n, nx, nx))
    # per phase: the linear part per basis element and the τ part, every mode at once
    lin, tau_part = [], []
    for ph, rate in phases:
        Ls = []
        for E in basis:
            M = blocks.numeric(ph, np.broadcast_to(E, (n, nx, nx)), 0.0, s, rate)
            Ls.append(_svec(M if positive else M[:, :nx, :nx]))  # (n, d_lmi)
        lin.append(np.stack(Ls, axis=1))  # (n, nb, d_lmi)
        C = blocks.numeric(ph, zeros, 1.0, s, rate) if positive else None
        tau_part.append(None if C is None else _svec(C))  # (n, d_lmi)
    # every mode has the same pattern: [P̃_j cone (d_p rows)] + [−M_j cone (d_lmi rows)] per
    # phase; entries built for all modes at once (numpy), offsets by mode
    nph = len(phases)
    R = d_p + nph * d_lmi
    j = np.arange(n)
    base = r0 + j * R  # first row of mode j
    pcol = off + j[:, None] * nb + np.arange(nb)[None, :]  # (n, nb) columns of P̃_j
    R_, C_, V_ = [], [], []
    # P̃_j − t·I ⪰ 0 (σ > 0) or P̃_j − I ⪰ 0 (σ = 0): b − A x
    for e in range(nb):
        nz = np.flatnonzero(sv_basis[e])
        R_.append((base[:, None] + nz[None, :]).ravel())
        C_.append(np.repeat(pcol[:, e], nz.size))
        V_.append(np.tile(-sv_basis[e][nz], n))
    b_modes = np.zeros((n, R))
    if positive and not free:
        nz = np.flatnonzero(svI_p)
        R_.append((base[:, None] + nz[None, :]).ravel())
        C_.append(np.zeros(n * nz.size, dtype=int))
        V_.append(np.tile(svI_p[nz], n))
    else:
        b_modes[:, :d_p] = -svI_p
    rr = np.arange(d_lmi)
    for k, (ph, _rate) in enumerate(phases):
        r1 = base + d_p + k * d_lmi  # (n,)
        rows_k = r1[:, None] + rr[None, :]  # (n, d_lmi)
        for e in range(nb):
            R_.append(rows_k.ravel())
            C_.append(np.repeat(pcol[:, e], d_lmi))
            V_.append(lin[k][:, e, :].ravel())
        R_.append(rows_k.ravel())
        C_.append(np.zeros(n * d_lmi, dtype=int))
        V_.append(np.tile(svI_lmi, n))
        if positive and ph == "nom" and not free:  # τ = 1 on safe steps: a constant
            b_modes[:, d_p + k * d_lmi : d_p + (k + 1) * d_lmi] = -tau_part[k]
        elif positive:
            R_.append(rows_k.ravel())
            C_.append(np.full(n * d_lmi, 1 if ph == "nom" else col_g, dtype=int))
            V_.append(tau_part[k].ravel())
    for _ in range(n):
        cones.append(clarabel.PSDTriangleConeT(nx))
        cones += [clarabel.PSDTriangleConeT(k_lmi)] * nph
    rows = np.concatenate([np.array(rows, dtype=int), *R_])
    cols = np.concatenate([np.array(cols, dtype=int), *C_])
    vals = np.concatenate([np.array(vals, dtype=float), *V_])
    r0 = r0 + n * R
    b = np.concatenate([*b_parts, b_modes.ravel()])
    A = sp.csc_array((np.array(vals), (np.array(rows), np.array(cols))), shape=(r0, nvar))
    A.sum_duplicates()
    A.sort_indices()
    q = np.zeros(nvar)
    q[0] = -1.0
    P = sp.csc_array((nvar, nvar))
    return P, q, A, b, cones
