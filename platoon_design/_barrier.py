r"""The numpy log-barrier method for margin LMIs of few unknowns: :func:`maximise_margin`.

Both dense ``2nN×2nN`` margin problems of a digraph with a cycle are solved here: the
triggering certificates' (:func:`platoon_design.triggering._margin_barrier.barrier_solve`,
:class:`DenseBlock` blocks) and the directed ``co_design``'s
(:class:`platoon_design.codesign._directed_search._BarrierFamily`, whose blocks exploit the
structure of the S-procedure matrices). They have few unknowns — ``P̃`` (``n(n+1)/2``), one
multiplier per follower and phase, the margin ``t`` — but one dense ``k×k`` block
(``k = 2nN``). An interior-point solver that factors the conic KKT system works with the
``k(k+1)/2`` entries of that block, ``O(k⁶)`` per iteration; this method works in the space
of the ``m`` unknowns: per Newton step one Cholesky factor per block and the ``m×m`` Hessian
``H_ij = tr(F⁻¹F_iF⁻¹F_j)`` (``O(m k³)`` for a dense block). The times of both callers
against Clarabel on the same problems, in one process, are printed by
``benchmarks/bench_cyclic_barrier.py`` and ``benchmarks/bench_directed_codesign.py``
(``tests/triggering/test_cyclic_best.py`` and ``tests/codesign/test_directed_fast.py``
compare the margins with Clarabel's).

Problem
-------
Maximise ``x[-1]`` (the margin ``t``) over ``x ∈ R^m`` subject to
``F_b(x) = F_b0 + Σ_j x_j F_bj ≻ 0`` for every block ``b`` and ``l(x) = l0 + Lx > 0``
(scalar constraints). A strictly feasible start is given by the caller (a margin problem is
feasible at ``t → −∞``). A block is a :class:`DenseBlock` (the matrices ``F_bj``) or any
object with ``size`` and two methods, ``value(x)`` and ``newton_terms(x, L, Li)`` (the
gradient and Hessian of ``−log det F_b`` from the Cholesky factor ``L`` of ``F_b(x)`` and
``L⁻¹``), which lets a caller use the structure of its matrices.

Method
------
The central path of ``ψ_s(x) = −s·t − Σ_b log det F_b(x) − Σ_i log l_i(x)``, ``s`` growing by
``_GROWTH`` after each centring (Newton decrement below ``_CENTRED``); damped Newton steps
with a backtracking (Armijo) line search on ``ψ_s`` that keeps every block positive definite
(a Cholesky factor at each trial point), so every iterate is strictly feasible. At a centred
point the optimum satisfies ``t* ≤ t + ν/s`` (``ν`` the total barrier degree; the bound used
is ``t + 2ν/s``, which also covers the inexact centring).

Stopping rules
--------------
* **certified** (``t_ok``): at the first iterate with ``t > t_ok`` — any strictly feasible
  point with a positive margin is a certificate;
* **not certified** (``t_no``): at a centred point whose bound ``t + 2ν/s`` is below
  ``t_no`` — the optimum is below it;
* **optimal**: at a centred point once ``ν/s ≤ gap``, or (with ``rel_gap``) once
  ``ν/s ≤ rel_gap·|t|`` and the sign of the optimum is known (``t > 0``, or the bound below
  ``−undecided``).

"Not certified" is an answer about one level of a search, never about the design: inside
a bisection it only lowers the search (a smaller ``σ`` or rate is tried next). The searches
(:class:`platoon_design.triggering.search._Search`) declare that no certificate exists only
at their last level (``α = 0`` at the ``σ`` a user fixed, or at ``σ = 0``), and with these
stopping rules only from a margin ``t`` below ``−_T_UNDECIDED`` (of that module) whose bound
``t + 2ν/s`` at a centred point is negative (an upper bound on the optimum: the barrier's
counterpart of a conic solver's infeasibility answer); a margin closer to 0 is reported as
numerically undecided. A barrier failure is no answer at all: the level is solved again by
the cvxpy solver, and failures behind a negative answer are raised as
:class:`~platoon_design.errors.SolverError`. So a solver limit is never reported as "no
design exists".

A point is never trusted: the callers recompute the rates from the returned unknowns with an
exact numpy formula and re-check the LMI with ``numpy.linalg.eigvalsh``. A start that is not
strictly feasible, a non-finite step, a line search that cannot keep the constraints or no
convergence in ``_MAX_STEPS`` steps is a :class:`~platoon_design.errors.SolverError` (a
numerical limit, never an answer).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg as sla

from .errors import SolverError

__all__ = ["DenseBlock", "maximise_margin"]

#: Factor by which the barrier weight ``s`` grows after each centring.
_GROWTH = 20.0
#: Newton decrement below which a point counts as centred.
_CENTRED = 0.25
#: Largest number of Newton steps of one solve.
_MAX_STEPS = 400
#: Halvings of the step in one line search before it fails.
_MAX_HALVINGS = 40


class DenseBlock:
    """``F(x) = F[0] + Σ_j x_j F[j + 1]`` with the matrices given.

    Parameters
    ----------
    F : ndarray (m + 1, k, k)
        The constant and one symmetric matrix per unknown.
    active : ndarray of int, optional
        The unknowns with a nonzero matrix (default: found from ``F``).

    Examples
    --------
    >>> import numpy as np
    >>> b = DenseBlock(np.array([np.eye(2), np.eye(2), np.zeros((2, 2))]))
    >>> b.active.tolist(), b.value(np.array([1.0, 5.0])).tolist()
    ([0], [[2.0, 0.0], [0.0, 2.0]])
    """

    def __init__(self, F: np.ndarray, active: np.ndarray | None = None):
        F = np.asarray(F, dtype=float)
        m, k = F.shape[0] - 1, F.shape[1]
        if active is None:
            active = np.flatnonzero(np.abs(F[1:]).reshape(m, -1).max(axis=1, initial=0.0) > 0)
        self.F = F
        self.active = np.asarray(active, dtype=int)
        self.size = k
        Fa = F[1:][self.active]
        self._flat = Fa.reshape(self.active.size, k * k)
        # [F_a1, F_a2, …] as one k × (|a|·k) matrix: L⁻¹F_jL⁻ᵀ for every j in two products
        # (few, large BLAS calls)
        self._wide = Fa.transpose(1, 0, 2).reshape(k, -1)

    def value(self, x: np.ndarray) -> np.ndarray:
        k = self.size
        return self.F[0] + (x[self.active] @ self._flat).reshape(k, k)

    def newton_terms(self, x, L, Li):
        """Gradient and Hessian of ``−log det F`` at ``x``: ``−tr(Y_j)``, ``⟨Y_i, Y_j⟩``
        with ``Y_j = L⁻¹F_jL⁻ᵀ``."""
        m, a, k = x.size, self.active, self.size
        na = a.size
        X = (Li @ self._wide).reshape(k, na, k).transpose(1, 0, 2).reshape(na * k, k)
        Y = (X @ Li.T).reshape(na, k, k)
        g = np.zeros(m)
        H = np.zeros((m, m))
        g[a] = -np.trace(Y, axis1=1, axis2=2)
        Yf = Y.reshape(na, -1)
        H[np.ix_(a, a)] = Yf @ Yf.T
        return g, H


def _chol(F: np.ndarray):
    try:
        return np.linalg.cholesky(0.5 * (F + F.T))
    except np.linalg.LinAlgError:
        return None


def maximise_margin(
    blocks: list,
    lin0: np.ndarray,
    lin: np.ndarray,
    x0: np.ndarray,
    *,
    t_ok: float | None = None,
    t_no: float | None = None,
    gap: float = 1e-10,
    rel_gap: float | None = None,
    undecided: float = 0.0,
    s0: float | None = None,
) -> dict:
    """Maximise ``x[-1]`` subject to ``F_b(x) ≻ 0`` for every block and ``lin0 + lin @ x > 0``
    (module docstring), from a strictly feasible ``x0``.

    Parameters
    ----------
    blocks : list of DenseBlock (or objects with ``value``, ``newton_terms`` and ``size``)
    lin0, lin : ndarray (p,), (p, m)
        Scalar constraints.
    x0 : ndarray (m,)
        Strictly feasible start.
    t_ok, t_no : float, optional
        Early answers: stop once ``t > t_ok`` ("certified"), or once the central-path bound
        ``t + 2ν/s`` at a centred point is below ``t_no`` ("not certified").
    gap : float
        Absolute bound ``ν/s`` on the distance of ``t`` to the optimum at which the method
        stops in any case.
    rel_gap : float, optional
        Stop as well once ``ν/s ≤ rel_gap·|t|`` and the sign of the optimum is known:
        ``t > 0`` or ``t + 2ν/s < −undecided``.
    undecided : float
        See ``rel_gap``.
    s0 : float, optional
        First barrier weight (default ``ν/max(1, |t₀|)``); a warm start from a point close
        to the optimum takes ``ν`` over its expected distance to it.

    Returns
    -------
    dict
        ``x``, ``t`` (``x[-1]``), ``bound`` (upper bound of the optimum, ``t + 2ν/s`` at the
        last centred point, else ``inf``), ``status`` (``"optimal"``, ``"certified"`` or
        ``"not certified"``), ``steps`` (Newton steps).

    Raises
    ------
    SolverError
        A start that is not strictly feasible, a non-finite Newton step, a step that cannot
        keep the constraints, or no convergence in ``_MAX_STEPS`` steps.

    Examples
    --------
    Maximise ``t`` subject to ``[[1 - t, 0], [0, 2 - t]] ≻ 0`` (optimum ``t = 1``):

    >>> import numpy as np
    >>> F = np.array([[[1.0, 0], [0, 2]], [[-1.0, 0], [0, -1]]])
    >>> out = maximise_margin([DenseBlock(F)], np.zeros(0), np.zeros((0, 1)), np.array([0.0]))
    >>> out["status"], round(out["t"], 8)
    ('optimal', 1.0)
    """
    x = np.array(x0, dtype=float)
    m = x.size
    nu = float(sum(b.size for b in blocks) + lin0.size)
    Ls = _factors(blocks, lin0, lin, x)
    if Ls is None:
        raise SolverError("barrier method: the start is not strictly feasible")
    s = nu / max(1.0, abs(x[-1])) if s0 is None else float(s0)
    psi = _psi(x, s, Ls, lin0, lin)
    steps, bound = 0, math.inf
    while True:
        g = np.zeros(m)
        g[-1] = -s
        Hs = np.zeros((m, m))
        for b, L in zip(blocks, Ls, strict=True):
            Li, info = sla.lapack.dtrtri(L, lower=1)
            if info != 0:
                raise SolverError("barrier method: a block lost positive definiteness")
            gb, Hb = b.newton_terms(x, L, Li)
            g += gb
            Hs += Hb
        if lin0.size:
            R = lin / (lin0 + lin @ x)[:, None]
            g -= R.sum(axis=0)
            Hs += R.T @ R
        try:
            dx = -sla.cho_solve(sla.cho_factor(Hs), g)
        except (np.linalg.LinAlgError, ValueError):
            dx = -np.linalg.lstsq(Hs, g, rcond=None)[0]
        lam2 = float(-g @ dx)
        if not (np.all(np.isfinite(dx)) and math.isfinite(lam2)):
            raise SolverError("barrier method: non-finite Newton step")
        if math.sqrt(max(lam2, 0.0)) < _CENTRED:
            t, width = float(x[-1]), nu / s
            bound = t + 2.0 * width
            if t_no is not None and bound < t_no:
                return _out(x, bound, "not certified", steps)
            if width <= gap:
                return _out(x, bound, "optimal", steps)
            if rel_gap is not None and width <= rel_gap * abs(t) and (t > 0 or bound < -undecided):
                return _out(x, bound, "optimal", steps)
            s *= _GROWTH
            psi = _psi(x, s, Ls, lin0, lin)
            continue
        # backtracking (Armijo) line search that keeps every block positive definite
        step = 1.0
        for _ in range(_MAX_HALVINGS):
            xn = x + step * dx
            Ln = _factors(blocks, lin0, lin, xn)
            if Ln is not None:
                psin = _psi(xn, s, Ln, lin0, lin)
                if psin <= psi - 0.25 * step * lam2:
                    break
            step *= 0.5
        else:
            raise SolverError("barrier method: no decrease along the Newton direction")
        x, Ls, psi = xn, Ln, psin
        steps += 1
        if t_ok is not None and x[-1] > t_ok:
            return _out(x, math.inf, "certified", steps)
        if steps >= _MAX_STEPS:
            raise SolverError(
                f"barrier method: no convergence in {_MAX_STEPS} Newton steps "
                f"(t = {x[-1]:.3e}, nu/s = {nu / s:.3e})"
            )


def _psi(x, s, Ls, lin0, lin) -> float:
    """``ψ_s(x)`` from the Cholesky factors of the blocks at ``x``."""
    v = -s * x[-1] - 2.0 * sum(float(np.log(np.diag(L)).sum()) for L in Ls)
    if lin0.size:
        v -= float(np.log(lin0 + lin @ x).sum())
    return v


def _factors(blocks, lin0, lin, x):
    """The Cholesky factors of the blocks at ``x``, or ``None`` when ``x`` is not strictly
    feasible."""
    if lin0.size and not np.all(lin0 + lin @ x > 0):
        return None
    Ls = []
    for b in blocks:
        L = _chol(b.value(x))
        if L is None:
            return None
        Ls.append(L)
    return Ls


def _out(x, bound, status, steps) -> dict:
    return {"x": x, "t": float(x[-1]), "bound": float(bound), "status": status, "steps": steps}
