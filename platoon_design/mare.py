r"""The modified algebraic Riccati equation (14) of the paper: closed form, SDP, iteration.

Kept apart from the designs that use it (as python-control keeps ``mateqn.py`` apart from
``statefbk.py``). With ``γ = 1 − ξ²`` the MARE reads

``P = AᵀPA − γ AᵀPB (BᵀPB)⁻¹ BᵀPA + W``,

and its maximal solution is the largest ``P`` of the LMI
``[[AᵀPA − P + W, AᵀPB], [BᵀPA, BᵀPB/γ]] ⪰ 0`` (Schur complement).
"""

from __future__ import annotations

import math

import cvxpy as cp
import numpy as np

from . import lmi
from ._checks import as_array, check_choice, check_real, check_type
from .errors import InfeasibleDesignError, SolverError
from .model import PlatoonModel

__all__ = ["mare_closed_form", "mare_residual", "solve_mare"]

#: Beyond this condition number of P the MARE SDP cannot be solved in double precision.
_MARE_COND_MAX = 1e16


def _model(model) -> PlatoonModel:
    if model is None:
        return PlatoonModel()
    return check_type("model", model, PlatoonModel)


def _as_W(W) -> np.ndarray:
    if W is None:
        return np.eye(2)
    if isinstance(W, (int, float)) and not isinstance(W, bool):
        w = check_real("W", W, low=0.0, low_open=True)
        return w * np.eye(2)
    W = as_array("W", W, shape=(2, 2), symmetric=True)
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
    T = model.sampling_time
    W = _as_W(W)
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
    A, B = model.A, model.B
    W = _as_W(W)
    APB = A.T @ P @ B
    R = P - A.T @ P @ A + (1 - xi * xi) * (APB @ APB.T) / float((B.T @ P @ B).item()) - W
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
    W = _as_W(W)
    method = check_choice("method", method, ("sdp", "iteration", "closed_form"))
    if method == "closed_form":
        return mare_closed_form(model, xi, W)
    if method == "iteration":
        A, B = model.A, model.B
        g = 1.0 - xi * xi
        P = W.copy()
        for _ in range(max_iter):
            APB = A.T @ P @ B
            Pn = A.T @ P @ A - g * (APB @ APB.T) / float((B.T @ P @ B).item()) + W
            if np.max(np.abs(Pn - P)) <= tol * np.max(np.abs(Pn)):
                return 0.5 * (Pn + Pn.T)
            P = Pn
        raise InfeasibleDesignError(
            f"MARE fixed-point iteration did not converge in {max_iter} steps (xi={xi})",
            condition="(14) MARE",
            details={"xi": xi},
        )
    P, _ = _solve_mare_sdp(model, xi, W, lmi.check_solver(solver))
    return P


def _solve_mare_sdp(model, xi, W, solver):
    """Maximal P of the LMI form of (14), written so that it stays well conditioned.

    Three exact rewritings (the SDP's answer does not depend on them):

    * ``AᵀPA − P = NᵀP + PN + NᵀPN`` with ``N = A − I`` nilpotent: the ``p₃`` terms, which
      grow like ``(1 − ξ²)⁻³``, cancel in the data instead of inside the solver;
    * ``P = S P̃ S`` with ``S = diag(√p₁, √p₃)`` from the closed form;
    * the LMI is scaled ``D M D`` by the inverse square roots of its diagonal at the
      closed-form point (a congruence).

    With these, ξ² → 1 (the window of long platoons is ``(1 − O(1/N²), 1)``) solves to the
    solver's relative accuracy up to ``cond(P) ≈ 10¹¹`` (BD, N = 1000).
    """
    A, B = model.A, model.B
    Nm = A - np.eye(2)
    g = 1.0 - xi * xi
    P_cf = mare_closed_form(model, xi, W)
    cond = float(np.linalg.cond(P_cf))
    advice = (
        f"the MARE (14) is numerically ill-conditioned at ξ = {xi:.10g} (1 − ξ² = "
        f"{g:.3e}, cond(P) ≈ {cond:.1e}); the ξ window of long platoons shrinks to "
        "(1 − O(1/N²), 1): use method='lmi'"
    )
    if cond > _MARE_COND_MAX:
        raise SolverError(advice)

    def blocks(P):
        M11 = Nm.T @ P + P @ Nm + Nm.T @ P @ Nm + W
        return M11, A.T @ P @ B, (B.T @ P @ B) / g

    S = np.diag(np.sqrt(np.abs(np.diag(P_cf))))
    r11, _, r22 = blocks(P_cf)
    d = np.concatenate([np.abs(np.diag(r11)), np.abs(np.diag(r22))])
    D = np.diag(1.0 / np.sqrt(np.maximum(d, 1e-300)))
    Pt = cp.Variable((2, 2), symmetric=True)
    m11, m12, m22 = blocks(S @ Pt @ S)
    M = D @ cp.bmat([[m11, m12], [m12.T, m22]]) @ D
    prob = cp.Problem(cp.Maximize(cp.trace(Pt)), [0.5 * (M + M.T) >> 0, Pt >> 0])
    try:
        ok, status, dt = lmi.solve(prob, solver, what="the MARE (14) SDP")
    except SolverError as exc:
        raise SolverError(f"{exc}; {advice}") from exc
    if not ok:
        raise InfeasibleDesignError(
            f"the MARE (14) has no positive-definite solution for xi={xi:.6g} (solver: {status})",
            condition="(14) MARE",
            details={"xi": xi, "status": status},
        )
    Pv = S @ Pt.value @ S
    return 0.5 * (Pv + Pv.T), lmi.SolverStats(solver, status, 1, dt)
