"""The lifted (``m``-step) S-procedure with mode-dependent ``P``: :func:`lifted_sigma_limit`."""

from __future__ import annotations

import math

import cvxpy as cp
import numpy as np
import scipy.linalg as sla

from ... import lmi
from ..._bisect import log_bisect
from ..._checks import check_int
from ...errors import NotSupportedError, SolverError
from ...model import PlatoonModel
from ...topology import Topology
from ._inputs import _T_FEAS, _gain, _model, _symmetric_modes
from .frequency import _rho, mode_sigma_limit

__all__ = ["lifted_sigma_limit"]


def lifted_sigma_limit(
    topology: Topology,
    K,
    *,
    steps: int = 2,
    model: PlatoonModel | None = None,
    solver: str = "CLARABEL",
    rtol: float = 1e-3,
    sigma_hi: float | None = None,
) -> float:
    r"""Largest ``σ`` certified by the lifted ``m``-step S-procedure with mode-dependent ``P``.

    ``V(δ(t+m)) < V(δ(t))`` for every ``ẽ(t), …, ẽ(t+m−1)`` satisfying the aggregated rule at
    each of the ``m`` steps, one multiplier per step shared by the modes (their sum fixed
    to 1 by homogeneity), ``V = Σ_j δ̃_jᵀP_jδ̃_j``. ``steps=1`` is the one-step certificate.
    Bisection in ``log σ`` from ``sigma_hi`` (default ``10 ×`` the one-step closed form).

    Parameters
    ----------
    topology : Topology
    K : array_like (1, 2) or GainDesign
    steps : int, default 2
    model : PlatoonModel, optional
    solver : str
    rtol : float
    sigma_hi : float, optional

    Returns
    -------
    float

    Raises
    ------
    NotSupportedError
        ``H`` is not symmetric (directed topology).
    SolverError
        When a solve fails (an exception, a status other than a solution, non-finite values)
        or a point with a positive margin fails the numpy re-check of the ``m``-step
        decrease: a failure is never read as "not certified" inside the bisection.

    Warns
    -----
    SolverInaccurateWarning
        A certified ``σ`` came from an inaccurate solve (its point was re-checked).
    """
    lam = _symmetric_modes(topology, "lifted_sigma_limit")
    model = _model(model, K)
    if model.n_states != 2:
        raise NotSupportedError(
            f"lifted_sigma_limit: the lifted (m-step) S-procedure is written for 2×2 blocks "
            f"(the double integrators); this model has {model.n_states} states — use "
            "certify_modal or largest_sigma_modal (n×n blocks)"
        )
    Kv = _gain(K, model.n_states)
    m = check_int("steps", steps, low=1)
    solver = lmi.check_solver(solver)
    prob, s_par, t, Ps, taus, forms = _lifted_problem(model, Kv, lam, m)
    inaccurate = []

    def ok(sig):
        # the margin form is feasible and bounded by construction (t → −∞): any outcome
        # but a finite solution is a solver failure, raised, never "not certified"
        s_par.value = math.sqrt(sig)
        what = "the lifted modal trigger LMI"
        good, status, _dt = lmi.solve_retried(prob, solver, what=what, warn=False)
        if not good:
            raise SolverError(
                f"{solver} returned status {status!r} for {what}, whose margin form is "
                "feasible and bounded by construction"
            )
        if not t.value > _T_FEAS:
            return False
        # a certified σ is re-checked with numpy: the m-step decrease form of every mode at
        # the returned (P_j, τ) (issue 24.3: the solver's margin t alone is no proof)
        worst = _recheck(forms, [P.value for P in Ps], taus.value, math.sqrt(sig))
        if not worst < 0:
            raise SolverError(
                f"{solver} returned status {status!r} and margin t = {float(t.value):.3e} for "
                f"{what} at sigma={sig:.6g}, but its point fails the numpy re-check (largest "
                f"eigenvalue of the m-step decrease form {worst:.3e} >= 0)"
            )
        if status in lmi.INACCURATE_STATUSES:
            inaccurate.append(sig)
        return True

    one = float(mode_sigma_limit(Kv, lam, model=model).min())
    hi = 10.0 * one if sigma_hi is None else float(sigma_hi)
    lo = one * 0.5
    while not ok(lo):
        lo *= 0.5
        if lo < 1e-14:
            return 0.0
    while ok(hi):
        lo, hi = hi, hi * 4
    lo, _, _ = log_bisect(ok, lo, hi, rtol)
    if inaccurate:
        lmi.warn_inaccurate(solver, "the lifted modal trigger LMI")
    return float(lo)


def _recheck(forms: dict, P_values, tau_values, s: float) -> float:
    """Largest relative eigenvalue over the modes of ``V(δ_m) − V(δ_0) + Σ_k τ_k(‖q̂_k‖² −
    ‖ẽ_k‖²)`` (the Schur complement of the lifted LMI, in numpy, all modes at once) at
    ``√σ = s``; ``+inf`` when a value is missing or not finite, or a ``P_j`` is not positive
    definite."""
    if tau_values is None or any(P is None for P in P_values):
        return math.inf
    tau = np.asarray(tau_values, dtype=float)
    P = np.stack([np.asarray(v, dtype=float) for v in P_values])
    P = 0.5 * (P + np.swapaxes(P, 1, 2))
    if not (np.isfinite(tau).all() and tau.min() >= 0 and np.isfinite(P).all()):
        return math.inf
    if np.linalg.eigvalsh(P)[:, 0].min() <= 0:
        return math.inf
    Z = forms["Zx"] + s * forms["Zy"]  # (modes, 2, dim)
    N = np.swapaxes(Z, 1, 2) @ P @ Z
    N[:, :2, :2] -= P
    Q = forms["QX"] + s * forms["QY"]  # (modes, m, 2, dim)
    N += np.einsum("k,jkai,jkab->jib", tau, Q, Q) - np.einsum(
        "k,kai,kab->ib", tau, *[forms["E"]] * 2
    )
    return lmi.rel_max_eig(0.5 * (N + np.swapaxes(N, 1, 2)))


def _selector(k: int, dim: int) -> np.ndarray:
    """``E_k``: picks ``ẽ(t+k)`` out of ``[δ; ẽ(t); …; ẽ(t+m−1)]``."""
    Ek = np.zeros((2, dim))
    Ek[:, 2 + 2 * k : 4 + 2 * k] = np.eye(2)
    return Ek


def _lifted_problem(model, Kv, lam, m):
    """The compiled lifted LMI (``√σ`` a parameter): ``(problem, √σ parameter, margin t, the
    P_j, the multipliers τ, the stacked numbers of every mode for the numpy re-check)``."""
    s_par = cp.Parameter(nonneg=True, name="sqrt_sigma")
    Ps = [cp.Variable((2, 2), symmetric=True) for _ in range(lam.size)]
    taus = cp.Variable(m, nonneg=True)
    t = cp.Variable()
    cons = [t <= 1, cp.sum(taus) == 1]
    parts = []
    for j, lj in enumerate(lam):
        block, part = _lifted_block(model, Kv, lj, m, Ps[j], taus, t, s_par)
        cons += block
        parts.append(part)
    forms = {key: np.stack([p[key] for p in parts]) for key in ("Zx", "Zy", "QX", "QY")}
    forms["E"] = np.stack([_selector(k, 2 + 2 * m) for k in range(m)])
    return cp.Problem(cp.Maximize(t), cons), s_par, t, Ps, taus, forms


def _lifted_block(model, Kv, lj, m, Pj, taus, t, s_par) -> list:
    """The two constraints of mode ``λ_j`` (``P_j ⪰ tI`` and the ``m``-step Schur complement)
    and the numbers of the second's Schur complement (for :func:`_recheck`)."""
    A, B = model.A, model.B
    BK = B @ Kv
    dim = 2 + 2 * m
    Al = A - lj * BK
    Be = -lj * BK
    # state after k steps: X_k [δ; ẽ_0..ẽ_{m-1}] (ẽ scaled: e = √σ ẽ); keep the σ-free
    # and the √σ-linear parts separate so that the constraint is affine in s_par
    X0 = np.zeros((2, dim))
    X0[:, :2] = np.eye(2)
    Xs = [X0]
    Ys = [np.zeros((2, dim))]  # coefficient of √σ
    for k in range(m):
        Xs.append(Al @ Xs[-1])
        Ys.append(Al @ Ys[-1] + Be @ _selector(k, dim))
    P0 = (
        sla.solve_discrete_lyapunov(Al.T, np.eye(2))
        if _rho(model, Kv, np.array([lj]))[0] < 1
        else np.eye(2)
    )
    L = np.linalg.cholesky(P0 / np.linalg.eigvalsh(P0)[-1]).T
    Li = np.linalg.inv(L)
    T_ = np.eye(dim)
    T_[:2, :2] = Li  # δ = Li δ'
    cons = [Pj >> t * np.eye(2)]
    # V(δ_m) − V(δ_0) + Σ_k τ_k(‖q̂_k‖² − ‖ẽ_k‖²) ⪯ −tI as a Schur complement (affine in √σ):
    # [[diag(P,0) + Σ τ_k E_kᵀE_k − tI,  ZᵀP,  (τ_kQ_k)ᵀ],
    #  [PZ,                             P,    0        ],
    #  [τ_kQ_k,                         0,    τ_k I    ]]  ⪰ 0
    Zx, Zy = L @ Xs[m] @ T_, L @ Ys[m] @ T_
    Z = Zx + s_par * Zy
    Dm = cp.bmat(
        [[Pj, np.zeros((2, dim - 2))], [np.zeros((dim - 2, 2)), np.zeros((dim - 2, dim - 2))]]
    )
    Eterm = 0
    qrows, qtaus = [], []
    for k in range(m):
        Ek = _selector(k, dim)
        Eterm = Eterm + taus[k] * (Ek.T @ Ek)
        Qk = lj * (Xs[k] @ T_) + s_par * (lj * (Ys[k] + Ek) @ T_)
        qrows.append(taus[k] * Qk)
        qtaus.append(taus[k])
    top = Dm + Eterm - t * np.eye(dim)
    blocks_row0 = [top, Z.T @ Pj] + [r.T for r in qrows]
    rows = [blocks_row0, [Pj @ Z, Pj] + [np.zeros((2, 2)) for _ in range(m)]]
    for k in range(m):
        row = [qrows[k], np.zeros((2, 2))]
        row += [qtaus[k] * np.eye(2) if k2 == k else np.zeros((2, 2)) for k2 in range(m)]
        rows.append(row)
    Mbig = cp.bmat(rows)
    cons.append(0.5 * (Mbig + Mbig.T) >> 0)
    # the numbers of the Schur complement, for the numpy re-check (:func:`_recheck`):
    # Z = Zx + √σ Zy, q̂_k = (QX_k + √σ QY_k) [δ'; ẽ]
    part = {
        "Zx": Zx,
        "Zy": Zy,
        "QX": np.stack([lj * (Xs[k] @ T_) for k in range(m)]),
        "QY": np.stack([lj * (Ys[k] + _selector(k, dim)) @ T_ for k in range(m)]),
    }
    return cons, part
