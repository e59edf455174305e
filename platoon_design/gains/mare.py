r"""The modified algebraic Riccati equation (14) of the paper: closed form, SDP, iteration.

Kept apart from the designs that use it (as python-control keeps ``mateqn.py`` apart from
``statefbk.py``). With ``γ = 1 − ξ²`` the MARE reads

``P = AᵀPA − γ AᵀPB (BᵀPB)⁻¹ BᵀPA + W``,

and its maximal solution is the largest ``P`` of the LMI
``[[AᵀPA − P + W, AᵀPB], [BᵀPA, BᵀPB/γ]] ⪰ 0`` (Schur complement).

With Clarabel (the default solver) the SDP is handed to Clarabel directly, in the very data
layout cvxpy's interface produces for the DPP problem of :func:`_mare_problem` (entry by
entry, signs of zeros included), with cvxpy's settings and status table: the solution is the
cvxpy route's to the bit (``tests/synthesis/test_mare_clarabel.py``), and the Riccati design
imports no cvxpy (about 1 s of start-up, issue 16.1). Other solvers go through cvxpy.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING

import numpy as np

from .. import lmi
from .._checks import as_array, check_choice, check_int, check_real, check_type
from ..errors import InfeasibleDesignError, SolverError
from ..model import PlatoonModel

if TYPE_CHECKING:
    import cvxpy as cp

__all__ = ["mare_closed_form", "mare_residual", "solve_mare"]

#: Beyond this condition number of P the MARE SDP cannot be solved in double precision.
_MARE_COND_MAX = 1e16


def _model(model) -> PlatoonModel:
    if model is None:
        return PlatoonModel()
    return check_type("model", model, PlatoonModel)


def _as_W(W, n: int = 2) -> np.ndarray:
    if W is None:
        return np.eye(n)
    if isinstance(W, (int, float)) and not isinstance(W, bool):
        w = check_real("W", W, low=0.0, low_open=True)
        return w * np.eye(n)
    W = as_array("W", W, shape=(n, n), symmetric=True)
    if np.linalg.eigvalsh(W)[0] <= 0:
        raise ValueError("W must be positive definite (eigenvalues > 0)")
    return 0.5 * (W + W.T)


def mare_closed_form(model: PlatoonModel, xi: float, W) -> np.ndarray:
    r"""Maximal solution of the MARE (14) for the double integrator, in closed form.

    With ``γ = 1 − ξ²`` and ``P = [[p₁, p₂], [p₂, p₃]]``, (14) reduces to
    ``γ²p₂² − w₁₁T(2 − γ)p₂ − w₁₁(w₂₂ − T w₁₂) = 0`` (take the larger root),
    ``p₃ = γp₂²/w₁₁`` and ``p₁ = w₁₁ + (γp₂ − w₁₂)/T``.

    Parameters
    ----------
    model : PlatoonModel
    xi : float
        ``0 < ξ < 1``.
    W : float, (2, 2) array or None
        Right-hand side ``W ≻ 0`` (``None`` = identity).
    """
    if not model.is_paper_model:
        from ..errors import NotSupportedError

        raise NotSupportedError(
            "the closed form of the MARE holds for the paper's Euler double integrator only; "
            "use solve_mare(model, xi, W, method='sdp') for this model"
        )
    return _closed_form(model.sampling_time, xi, _as_W(W))


def _closed_form(T: float, xi: float, W: np.ndarray) -> np.ndarray:
    """:func:`mare_closed_form` without argument checks (``W`` already through ``_as_W``)."""
    g = 1.0 - xi * xi
    w11, w12, w22 = W[0, 0], W[0, 1], W[1, 1]
    b = w11 * T * (2.0 - g)
    p2 = (b + math.sqrt(b * b + 4.0 * g * g * w11 * (w22 - T * w12))) / (2.0 * g * g)
    p3 = g * p2 * p2 / w11
    p1 = w11 + (g * p2 - w12) / T
    return np.array([[p1, p2], [p2, p3]])


def mare_residual(model: PlatoonModel, xi: float, W, P) -> float:
    """Relative residual of (14): ``‖P − AᵀPA + (1−ξ²)AᵀPB BᵀPA/BᵀPB − W‖ / ‖P‖``.

    Parameters
    ----------
    model : PlatoonModel
    xi : float
        ``0 < ξ < 1``.
    W : float, array or None
        Right-hand side ``W ≻ 0`` (``None`` = identity).
    P : ndarray
        Candidate solution.
    """
    return _residual(model.A, model.B, xi, _as_W(W, model.n_states), np.asarray(P, dtype=float))


def _residual(A, B, xi: float, W: np.ndarray, P: np.ndarray) -> float:
    """:func:`mare_residual` without argument checks."""
    APB = A.T @ P @ B
    G = APB @ np.linalg.solve(B.T @ P @ B, APB.T)
    R = P - A.T @ P @ A + (1 - xi * xi) * G - W
    return float(np.linalg.norm(R) / np.linalg.norm(P))


def solve_mare(
    model: PlatoonModel | None,
    xi: float,
    W=None,
    *,
    method: str = "sdp",
    solver: str = "CLARABEL",
    tol: float = 1e-13,
    max_iter: int = 200_000,
) -> np.ndarray:
    """Solve the modified algebraic Riccati equation (14) for given ``ξ`` and ``W``.

    Parameters
    ----------
    model : PlatoonModel or None
    xi : float
        ``0 < ξ < 1``.
    W : float or (2, 2) array, optional
        Right-hand side ``W ≻ 0`` (default identity).
    method : {"sdp", "iteration", "closed_form"}
        ``"sdp"``: maximal ``P`` of the LMI
        ``[[AᵀPA − P + W, AᵀPB], [BᵀPA, BᵀPB/(1 − ξ²)]] ⪰ 0`` (maximise ``tr P``);
        ``"iteration"``: fixed-point iteration ``P ← AᵀPA − (1−ξ²)AᵀPB BᵀPA/BᵀPB + W`` from
        ``P = W``; ``"closed_form"``: :func:`mare_closed_form`.
    solver : str, default "CLARABEL"
        cvxpy solver for ``method="sdp"``.
    tol : float, default 1e-13
        Relative stopping tolerance of the iteration.
    max_iter : int, default 200000
        Iteration cap (``InfeasibleDesignError`` when reached).

    Examples
    --------
    >>> P = solve_mare(PlatoonModel(0.2), 0.98 ** 0.5, method="closed_form")
    >>> np.round(P, 3)
    array([[  100.252,   992.519],
           [  992.519, 19701.873]])
    """
    model = _model(model)
    xi = check_real("xi", xi, low=0.0, high=1.0, low_open=True, high_open=True)
    tol = check_real("tol", tol, low=0.0, low_open=True)
    max_iter = check_int("max_iter", max_iter, low=1, high=10**9)
    W = _as_W(W, model.n_states)
    method = check_choice("method", method, ("sdp", "iteration", "closed_form"))
    if method == "closed_form":
        return mare_closed_form(model, xi, W)
    if method == "iteration":
        A, B = model.A, model.B
        g = 1.0 - xi * xi
        P = W.copy()
        for _ in range(max_iter):
            APB = A.T @ P @ B
            Pn = A.T @ P @ A - g * (APB @ np.linalg.solve(B.T @ P @ B, APB.T)) + W
            if np.max(np.abs(Pn - P)) <= tol * np.max(np.abs(Pn)):
                return 0.5 * (Pn + Pn.T)
            P = Pn
        raise InfeasibleDesignError(
            f"MARE fixed-point iteration did not converge in {max_iter} steps (xi={xi})",
            condition="(14) MARE",
            details={"xi": xi},
        )
    solver = lmi.check_solver(solver)
    if model.is_paper_model:
        P, _ = _solve_mare_sdp(model, xi, W, solver)
    else:
        P, _ = solve_mare_general(model, xi, W, solver)
    return P


_MARE_CACHE: dict = {}
#: Condition number of P above which the SDP's failure is blamed on conditioning.
_ILL_CONDITIONED = 1e8


def _basis(n: int) -> list[np.ndarray]:
    """The symmetric unit basis ``E_k`` of ``n×n`` matrices (``(a, b)``, ``a ≤ b``, row-wise)."""
    basis = []
    for a in range(n):
        for b in range(a, n):
            E = np.zeros((n, n))
            E[a, b] = E[b, a] = 1.0
            basis.append(E)
    return basis


_HALF_SQRT2 = math.sqrt(0.5)
#: Solve with Clarabel directly (``False``: through cvxpy; the tests compare the two).
_DIRECT = True


def _svec_rows(Ms: list[np.ndarray]) -> np.ndarray:
    """``svec`` of each symmetric part ``(M + Mᵀ)/2`` as columns: the upper triangle column by
    column, off-diagonal entries times ``√2`` (Clarabel's ``PSDTriangleConeT``), computed as
    cvxpy computes them (``√½·M_ij + √½·M_ji``), so the data are cvxpy's to the bit."""
    k = Ms[0].shape[0]
    rows = []
    for j in range(k):
        for i in range(j + 1):
            if i == j:
                rows.append([M[i, i] for M in Ms])
            else:
                rows.append([_HALF_SQRT2 * M[i, j] + _HALF_SQRT2 * M[j, i] for M in Ms])
    return np.array(rows, dtype=float)


def _clarabel_data(M0: np.ndarray, Ms: list[np.ndarray], basis: list[np.ndarray]):
    """``(A, b, q, cones)`` of ``max tr P̃ s.t. M0 + Σ p_k M_k ⪰ 0, Σ p_k E_k ⪰ 0`` in the form
    ``min qᵀx, b − Ax ∈ K`` with the layout cvxpy's Clarabel interface produces for the DPP
    problem of :func:`_mare_problem` (checked entry by entry, signs of zeros included, in
    ``tests/synthesis/test_mare_clarabel.py``)."""
    import clarabel
    import scipy.sparse as sp

    k = len(basis)
    top = -_svec_rows(Ms)  # every LMI entry depends on every p_k: a dense block
    b_top = _svec_rows([M0])[:, 0]
    low = -_svec_rows(basis)
    low_rows, low_cols = np.nonzero(low)
    n_top = top.shape[0]
    rows = np.concatenate([np.tile(np.arange(n_top), k), n_top + low_rows])
    cols = np.concatenate([np.repeat(np.arange(k), n_top), low_cols])
    vals = np.concatenate([top.T.ravel(), low[low_rows, low_cols]])
    A = sp.csc_array((vals, (rows, cols)), shape=(n_top + low.shape[0], k))
    A.sort_indices()
    b = np.concatenate([b_top, np.zeros(low.shape[0])])
    q = np.array([-1.0 if np.trace(E) else 0.0 for E in basis])
    n = basis[0].shape[0]
    cones = [clarabel.PSDTriangleConeT(Ms[0].shape[0]), clarabel.PSDTriangleConeT(n)]
    return A, b, q, cones


def _solve_clarabel(M0, Ms, basis, *, what: str):
    """The MARE SDP through Clarabel directly (no cvxpy import): the data, settings and status
    of :func:`lmi.solve` on the DPP problem, so ``p`` is the same to the bit.

    Returns ``(ok, status, seconds, p)`` as :func:`lmi.solve` (plus the solution)."""
    import scipy.sparse as sp

    t0 = time.perf_counter()
    A, b, q, cones = _clarabel_data(M0, Ms, basis)
    k = q.size
    P = sp.triu(sp.csc_array((k, k))).tocsc()
    ok, status, x = lmi.solve_clarabel(P, q, A, b, cones, what=what)
    return ok, status, time.perf_counter() - t0, x


def _mare_problem(n: int, m: int):
    """DPP form of the MARE SDP for ``n`` states and ``m`` inputs, compiled once per shape.

    ``P = S P̃ S`` and ``P̃ = Σ_k p_k E_k`` (``E_k`` the symmetric unit basis); the LMI of
    (14) is linear in ``P``, so after the congruence by ``D`` it reads ``C₀ + Σ_k p_k C_k ⪰ 0``
    with parameter matrices ``C_k`` that carry every ξ-, ``W``- and scaling-dependent number.
    Each term is a scalar variable times a parameter: DPP, so cvxpy compiles the problem
    once and every later solve only rewrites the data.
    """
    import cvxpy as cp

    key = (n, m)
    if key in _MARE_CACHE:
        return _MARE_CACHE[key]
    basis = _basis(n)
    k = len(basis)
    p = cp.Variable(k)
    C = [cp.Parameter((n + m, n + m)) for _ in range(k)]
    C0 = cp.Parameter((n + m, n + m))
    M = C0 + sum(p[i] * C[i] for i in range(k))
    Pt = sum(p[i] * basis[i] for i in range(k))
    diag = np.array([1.0 if np.trace(E) else 0.0 for E in basis])
    prob = cp.Problem(cp.Maximize(diag @ p), [0.5 * (M + M.T) >> 0, 0.5 * (Pt + Pt.T) >> 0])
    _MARE_CACHE[key] = (prob, p, C, C0, basis)
    return _MARE_CACHE[key]


def _mare_blocks(A, B, Nm, g):
    """The LMI of (14) as a function of ``P``: linear part and the constant ``W`` block."""

    n, m = B.shape

    def lin(P):
        APB = A.T @ P @ B
        out = np.empty((n + m, n + m))  # np.block's values, without its generality
        out[:n, :n] = Nm.T @ P + P @ Nm + Nm.T @ P @ Nm
        out[:n, n:] = APB
        out[n:, :n] = APB.T
        out[n:, n:] = (B.T @ P @ B) / g
        return out

    return lin


def _set_value(param: cp.Parameter, value: np.ndarray) -> None:
    """``param.value = value`` for a finite float array of the parameter's shape, without
    cvxpy's attribute projection (the parameters of :func:`_mare_problem` have no attributes:
    the projection is the identity, about 20 µs a call)."""
    if value.shape == param.shape and value.dtype == np.float64 and np.isfinite(value).all():
        param.save_value(value)
    else:
        param.value = value


def _mare_sdp_once(model, xi, W, solver, P_ref):
    """One DPP solve, scaled by ``P_ref`` (``None``: unscaled). Returns ``(P, status, dt)``."""
    A, B = model.A, model.B
    n, m = model.n_states, model.n_inputs
    Nm = A - np.eye(n)
    g = 1.0 - xi * xi
    lin = _mare_blocks(A, B, Nm, g)
    if P_ref is None:
        S = np.eye(n)
        D = np.eye(n + m)
    else:
        S = np.diag(np.sqrt(np.abs(np.diag(P_ref))))
        R = lin(P_ref)
        R[:n, :n] += W
        D = np.diag(1.0 / np.sqrt(np.maximum(np.abs(np.diag(R)), 1e-300)))
    basis = _basis(n)
    Wb = np.zeros((n + m, n + m))
    Wb[:n, :n] = W
    M0 = D @ Wb @ D
    Ms = [D @ lin(S @ E @ S) @ D for E in basis]
    if solver == "CLARABEL" and _DIRECT:
        ok, status, dt, pv = _solve_clarabel(M0, Ms, basis, what="the MARE (14) SDP")
    else:
        prob, p, C, C0, _ = _mare_problem(n, m)
        _set_value(C0, M0)
        for Ck, Mk in zip(C, Ms, strict=True):
            _set_value(Ck, Mk)
        ok, status, dt = lmi.solve(prob, solver, what="the MARE (14) SDP")
        pv = p.value
    if not ok:
        return None, status, dt
    Pt = sum(v * E for v, E in zip(pv, basis, strict=True))
    Pv = S @ Pt @ S
    return 0.5 * (Pv + Pv.T), status, dt


def _solve_mare_sdp(model, xi, W, solver, P_cf=None):
    """Maximal P of the LMI form of (14), written so that it stays well conditioned.

    Three exact rewritings (the SDP's answer does not depend on them):

    * ``AᵀPA − P = NᵀP + PN + NᵀPN`` with ``N = A − I`` nilpotent: the ``p₃`` terms, which
      grow like ``(1 − ξ²)⁻³``, cancel in the data instead of inside the solver;
    * ``P = S P̃ S`` with ``S = diag(√p₁, √p₃)`` from the closed form;
    * the LMI is scaled ``D M D`` by the inverse square roots of its diagonal at the
      closed-form point (a congruence).

    With these, ξ² → 1 (the window of long platoons is ``(1 − O(1/N²), 1)``) solves to the
    solver's relative accuracy up to ``cond(P) ≈ 10¹¹`` (BD, N = 1000). The problem is the
    DPP problem of :func:`_mare_problem`, compiled once. ``P_cf``: the closed form at this
    ``ξ`` and ``W`` when the caller has it already (else computed here).
    """
    g = 1.0 - xi * xi
    if P_cf is None:
        P_cf = mare_closed_form(model, xi, W)
    cond = float(np.linalg.cond(P_cf))

    def advice() -> str:
        return (
            f"the MARE (14) is numerically ill-conditioned at ξ = {xi:.10g} (1 − ξ² = "
            f"{g:.3e}, cond(P) ≈ {cond:.1e}); the ξ window of long platoons shrinks to "
            "(1 − O(1/N²), 1): use method='lmi'"
        )

    if cond > _MARE_COND_MAX:
        raise SolverError(advice())
    try:
        P, status, dt = _mare_sdp_once(model, xi, W, solver, P_cf)
    except SolverError as exc:
        if cond > _ILL_CONDITIONED:
            raise SolverError(f"{exc}; {advice()}") from exc
        raise
    if P is None:
        raise InfeasibleDesignError(
            f"the MARE (14) has no positive-definite solution for xi={xi:.6g} (solver: {status})",
            condition="(14) MARE",
            details={"xi": xi, "status": status},
        )
    _recheck(model, xi, W, P, P_cf)
    return P, lmi.SolverStats(solver, status, 1, dt)


#: Largest relative MARE residual of an accepted SDP answer (measured: ≤ 3e-9 for
#: 1 − ξ² from 0.5 down to 1e-6 on the paper's model).
_RESIDUAL_MAX = 1e-6
#: Largest relative distance of an accepted SDP answer from the closed form (measured:
#: ≤ 6e-8 on the same range).
_CLOSED_FORM_MAX = 1e-5


def _recheck(model, xi: float, W: np.ndarray, P: np.ndarray, P_cf=None) -> None:
    """Re-check an SDP answer of (14) with numpy: the relative MARE residual (and, when the
    closed form ``P_cf`` is known, the distance to it); a solver answer that fails is a
    :class:`~platoon_design.errors.SolverError`, never returned."""
    with np.errstate(all="ignore"):
        try:
            res = mare_residual(model, xi, W, P)
        except np.linalg.LinAlgError:
            res = math.inf
        dist = 0.0 if P_cf is None else float(np.linalg.norm(P - P_cf) / np.linalg.norm(P_cf))
    if not (res <= _RESIDUAL_MAX and dist <= _CLOSED_FORM_MAX):
        cond = float(np.linalg.cond(P)) if np.isfinite(P).all() else math.inf
        cf = "" if P_cf is None else f", relative distance to the closed form {dist:.2e}"
        raise SolverError(
            f"the MARE (14) SDP answer does not solve the MARE: relative residual {res:.2e}"
            f"{cf} at ξ = {xi:.10g} (cond(P) ≈ {cond:.1e})"
        )


def solve_mare_general(model, xi, W, solver):
    """Maximal ``P`` of (14) for any stabilisable ``(A, B)``: two DPP solves.

    The first is unscaled; its answer sets the scalings ``S``, ``D`` of the second (as the
    closed form does for the paper's model). The relative MARE residual of the result is
    checked (``<= 1e-6``, else :class:`~platoon_design.errors.SolverError`).

    Returns ``(P, SolverStats)``.
    """
    n = model.n_states
    W = _as_W(W, n)
    P0, status, dt0 = _mare_sdp_once(model, xi, W, solver, None)
    if P0 is None:
        raise InfeasibleDesignError(
            f"the MARE (14) has no positive-definite solution for xi={xi:.6g} (solver: "
            f"{status}); for a single input it needs ξ < 1/∏|λᵘ(A)|",
            condition="(14) MARE",
            details={"xi": xi, "status": status},
        )
    P, status, dt = _mare_sdp_once(model, xi, W, solver, P0)
    if P is None:
        P, dt = P0, 0.0
    _recheck(model, xi, W, P)
    return P, lmi.SolverStats(solver, status, 2, dt0 + dt)


#: Continuation factor of :class:`MareNewtonPath`: each stage divides ``1 − ξ²`` by at most this.
_NEWTON_STAGE = 4.0
#: Newton stops once a step changes no entry of the scaled ``P̃`` by more than this.
_NEWTON_STEP = 1e-12
_NEWTON_MAXIT = 60


def _newton(A, B, g: float, W, P):
    r"""Newton's method on (14) at ``γ = 1 − ξ² = g`` from ``P`` (numpy; any number of inputs).

    Each step works in the scaled coordinates ``P = S P̃ S``, ``S = diag(√p_ii)`` (the MARE of
    ``SAS⁻¹, SB, S⁻¹WS⁻¹``: entries of ``P̃`` are O(1) whatever ``cond P``), and solves the
    linearisation exactly: with ``K₀ = (BᵀPB)⁻¹BᵀPA``, the derivative of
    ``G(P) = AᵀPB(BᵀPB)⁻¹BᵀPA`` is ``AᵀΔBK₀ + (BK₀)ᵀΔA − (BK₀)ᵀΔBK₀``, an ``n²×n²`` linear
    system. Returns ``(P, steps)`` or ``(None, steps)`` when the iteration leaves the cone.
    """
    n = A.shape[0]
    eye = np.eye(n * n)
    best = math.inf
    for it in range(1, _NEWTON_MAXIT + 1):
        d = np.sqrt(np.abs(np.diag(P)))
        if not np.all(np.isfinite(d)) or not np.all(d > 0):
            return None, it
        At = (d[:, None] * A) / d[None, :]
        Bt = d[:, None] * B
        Wt = W / np.outer(d, d)
        Pt = P / np.outer(d, d)
        APB = At.T @ Pt @ Bt
        try:
            K0 = np.linalg.solve(Bt.T @ Pt @ Bt, APB.T)
        except np.linalg.LinAlgError:
            return None, it
        F = At.T @ Pt @ At - g * (APB @ K0) + Wt - Pt
        BK = Bt @ K0
        L = (
            np.kron(At.T, At.T)
            - g * (np.kron(BK.T, At.T) + np.kron(At.T, BK.T) - np.kron(BK.T, BK.T))
            - eye
        )
        try:
            D = np.linalg.solve(L, -F.reshape(-1, order="F")).reshape(n, n, order="F")
        except np.linalg.LinAlgError:
            return None, it
        D = 0.5 * (D + D.T)
        step = float(np.abs(D).max())
        if not np.isfinite(step):
            return None, it
        P = np.outer(d, d) * (Pt + D)
        P = 0.5 * (P + P.T)
        if step <= _NEWTON_STEP or (step >= best and step <= 1e-8):
            return P, it  # converged (or at rounding: the step stopped shrinking)
        best = min(best, step)
    return P, _NEWTON_MAXIT


class MareNewtonPath:
    r"""The maximal solution of (14) by numpy continuation in ``γ = 1 − ξ²`` (no SDP).

    The MARE SDP loses its accuracy as ``ξ → 1`` (the window of a long undirected platoon is
    ``(1 − O(1/N²), 1)``, ``cond P`` grows like ``(1 − ξ²)⁻³``). This path starts at
    ``γ = 1/2``, where the fixed-point iteration ``P ← AᵀPA − γG(P) + W`` from ``P = W``
    converges fast (from below, to the maximal solution), and follows the maximal branch
    down to the ``γ`` asked for, dividing ``γ`` by at most 4 per stage with Newton's method
    (:func:`_newton`) from the nearest ``γ`` solved before (the ξ search asks many). Every
    answer is re-checked with numpy: positive definite and relative residual ``≤ 1e-6``
    (:func:`_recheck`), else a :class:`~platoon_design.errors.SolverError`.

    Examples
    --------
    >>> m = PlatoonModel(0.2)
    >>> path = MareNewtonPath(m, np.eye(2))
    >>> P = path.solve(0.9999)
    >>> bool(np.linalg.norm(P - mare_closed_form(m, 0.9999, None)) <= 1e-9 * np.linalg.norm(P))
    True
    """

    def __init__(self, model, W):
        self.model = model
        self.W = _as_W(W, model.n_states)
        self.solved: dict[float, np.ndarray] = {}
        self.steps = 0

    def _start(self) -> tuple[float, np.ndarray]:
        A, B, W = self.model.A, self.model.B, self.W
        g0 = 0.5
        P = W.copy()
        for _ in range(100_000):
            APB = A.T @ P @ B
            Pn = A.T @ P @ A - g0 * (APB @ np.linalg.solve(B.T @ P @ B, APB.T)) + W
            done = np.max(np.abs(Pn - P)) <= 1e-15 * np.max(np.abs(Pn))
            P = 0.5 * (Pn + Pn.T)
            if done:
                break
        else:
            raise SolverError(
                "the MARE (14) fixed-point iteration at 1 − ξ² = 1/2 did not converge"
            )
        P, _ = _newton(A, B, g0, W, P)
        if P is None:
            raise SolverError("Newton's method on the MARE (14) failed at 1 − ξ² = 1/2")
        self.solved[g0] = P
        return g0, P

    def solve(self, xi: float) -> np.ndarray:
        """``P`` at ``ξ`` (re-checked), or :class:`~platoon_design.errors.SolverError`."""
        g = 1.0 - xi * xi
        if g in self.solved:
            return self.solved[g]
        if not self.solved:
            self._start()
        gk = min(self.solved, key=lambda s: abs(math.log(s / g)))
        P = self.solved[gk]
        A, B = self.model.A, self.model.B
        while gk != g:
            gk = max(g, gk / _NEWTON_STAGE) if gk > g else min(g, gk * _NEWTON_STAGE)
            P, it = _newton(A, B, gk, self.W, P)
            self.steps += it
            if P is None:
                raise SolverError(
                    f"Newton's method on the MARE (14) left the positive-definite cone at "
                    f"1 − ξ² = {gk:.3e} (double precision: cond P grows like (1 − ξ²)⁻³)"
                )
        d = np.sqrt(np.abs(np.diag(P)))
        try:  # positive definite, decided on the scaled P̃ (its entries are O(1))
            np.linalg.cholesky(P / np.outer(d, d))
            pd = bool(np.all(np.diag(P) > 0))
        except np.linalg.LinAlgError:
            pd = False
        if not pd:
            raise SolverError(
                f"Newton's method on the MARE (14) returned an indefinite P at ξ = {xi:.10g} "
                f"(1 − ξ² = {g:.3e}): beyond double precision"
            )
        _recheck(self.model, xi, self.W, P)
        self.solved[g] = P
        return P
