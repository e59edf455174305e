r"""The margin problem of one S-procedure family solved by the numpy barrier method.

:meth:`platoon_design.triggering.sprocedure._Family.solve` hands a digraph's dense
``2nN×2nN`` margin problems here (:attr:`~platoon_design.triggering.sprocedure._Family.barrier`):
the constraints of :meth:`~platoon_design.triggering.sprocedure._Family.problem`, written as the
affine maps ``y ↦ M(y)`` that the family's ``blocks_numeric`` evaluates (``P̃ = I + Σ p_kB_k``
with ``B_k`` a basis of the trace-free symmetric matrices, so ``tr P̃ = n``), and solved by
:func:`platoon_design._barrier.maximise_margin`. The point is never trusted: the family's
``certified_rates`` recomputes the rates from it exactly.
"""

from __future__ import annotations

import numpy as np

from .._barrier import DenseBlock, maximise_margin
from ..errors import SolverError

__all__: list[str] = []

#: Relative accuracy of the margin ``t`` at which the barrier method stops (``ν/s ≤`` this
#: ``·|t|``, on a certified level, or on an uncertified one once ``t + 2ν/s < −10⁻⁹``;
#: ``rel_gap`` of :func:`platoon_design._barrier.maximise_margin`).
_BARRIER_GAP_REL = 1e-3
#: Absolute accuracy of the margin at which the barrier method stops in any case.
_BARRIER_GAP_ABS = 1e-11


def barrier_solve(
    fam, joint: bool, sp: dict, alpha: float, gamma: float | None, *, decide: bool = False
) -> dict:
    """The margin problem of ``fam`` (a :class:`~.sprocedure._Family`) at ``α`` (and ``γ``
    when ``joint``) by the barrier method; ``decide``: stop at the first certified point.

    Returns the solution dict of :meth:`~.sprocedure._Family.solve` (``t``, ``P``, ``tau``,
    ``c``); the last solution per problem is kept on ``fam`` as the next level's start.
    Raises :class:`~platoon_design.errors.SolverError` (a numerical limit, never an answer).
    """
    nx, nm = fam.nx, fam.nmult
    e_free = fam.e_free(sp)
    dyn = fam.scheme == "dynamic"
    phases = ["nom", "att"] if joint else ["nom"]
    rates = {"nom": 1.0 - alpha, "att": 1.0 + (gamma if gamma is not None else 0.0)}
    basis = []
    for i in range(nx):
        for j in range(i + 1, nx):
            B = np.zeros((nx, nx))
            B[i, j] = B[j, i] = 1.0
            basis.append(B)
    for i in range(nx - 1):
        B = np.zeros((nx, nx))
        B[i, i], B[nx - 1, nx - 1] = 1.0, -1.0
        basis.append(B)
    ntau = 0 if e_free else nm
    npv = len(basis)
    # y = [p (npv), τ per phase (ntau each), c (dynamic), t]
    m = npv + ntau * len(phases) + (1 if dyn else 0) + 1
    it = m - 1
    zero = np.zeros(nm)
    blocks = []
    for k, ph in enumerate(phases):

        def M(P, tau, ph=ph):
            Mb, _ = fam.blocks_numeric(ph, P, tau, sp, rates[ph])
            return fam.decisive(Mb, sp)[0]

        M0 = M(np.eye(nx), zero)
        F = np.zeros((m + 1, *M0.shape))
        F[0] = -M0
        for q, B in enumerate(basis):
            F[1 + q] = -M(B, zero) + M(np.zeros((nx, nx)), zero)
        off = npv + k * ntau
        for i in range(ntau):
            ei = np.zeros(nm)
            ei[i] = 1.0
            F[1 + off + i] = -(M(np.zeros((nx, nx)), ei))
        F[1 + it] = -np.eye(M0.shape[0])
        blocks.append(F)
    F = np.zeros((m + 1, nx, nx))
    F[0] = np.eye(nx)
    for q, B in enumerate(basis):
        F[1 + q] = B
    F[1 + it] = -np.eye(nx)
    blocks.append(F)
    rows, g0 = [], []

    def row(coef: dict, const: float = 0.0):
        r = np.zeros(m)
        for i, v in coef.items():
            r[i] = v
        rows.append(r)
        g0.append(const)

    row({it: -1.0}, 1.0)  # t <= 1
    ic = npv + ntau * len(phases)
    his = {}
    for k, ph in enumerate(phases):
        off = npv + k * ntau
        if dyn:
            rate = alpha if ph == "nom" else -(gamma or 0.0)
            his[ph] = fam.vartheta + fam.theta * (fam.rho - rate)
            if not his[ph] > fam.vartheta:
                raise SolverError(f"the dynamic band of {ph} is empty (no interior point)")
            for i in range(ntau):
                row({off + i: 1.0, ic: -fam.vartheta})
                row({off + i: -1.0, ic: his[ph]})
        else:
            for i in range(ntau):
                row({off + i: 1.0})
    G = np.array(rows).reshape(len(rows), m)
    g0 = np.array(g0)
    y0 = np.zeros(m)
    for k, ph in enumerate(phases):
        off = npv + k * ntau
        y0[off : off + ntau] = 0.5 * (fam.vartheta + his[ph]) if dyn else 1.0
    if dyn:
        y0[ic] = 1.0
    key = (joint, e_free, m)
    warm = getattr(fam, "_barrier_last", {}).get(key)
    if warm is not None and np.all(G @ warm + g0 - G[:, it] * warm[it] > 0):
        y0 = warm.copy()  # the last solution of this problem (another level): near the path
    else:
        warm = None

    def lowest(y):
        z = y.copy()
        z[it] = 0.0
        return min(
            float(np.linalg.eigvalsh(Fb[0] + np.tensordot(z, Fb[1:], axes=1))[0]) for Fb in blocks
        )

    lo = lowest(y0)
    y0[it] = min(lo, 1.0) - (0.5 * max(1.0, abs(lo)) if warm is None else 0.1 * abs(lo) + 1e-9)
    out = maximise_margin(
        [DenseBlock(Fb) for Fb in blocks],
        g0,
        G,
        y0,
        t_ok=1e-9 if decide else None,
        gap=_BARRIER_GAP_ABS,
        rel_gap=_BARRIER_GAP_REL,
        undecided=1e-9,
        s0=(len(g0) + sum(Fb.shape[1] for Fb in blocks)) / max(abs(y0[it]), 1e-6),
    )
    y = out["x"]
    if not decide:
        fam._barrier_last = {**getattr(fam, "_barrier_last", {}), key: y.copy()}
    Pt = np.eye(nx) + np.tensordot(y[:npv], np.array(basis).reshape(npv, nx, nx), axes=1)
    tau = {}
    for k, ph in enumerate(phases):
        off = npv + k * ntau
        tau[ph] = y[off : off + ntau].copy() if ntau else np.zeros(nm)
    return {
        "t": float(y[it]),
        "P": 0.5 * (Pt + Pt.T),
        "tau": tau,
        "c": float(y[ic]) if dyn else None,
        "inaccurate": False,
    }
