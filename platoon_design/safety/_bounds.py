"""Numpy certificates of an error system ``X⁺ = AX + Bw``: a Lyapunov decay rate and a bound
on the followers' inputs ``u = Cu X + Du w`` (used and re-checked by
:mod:`platoon_design.safety.synthesis`)."""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg as sla

from ..errors import InfeasibleDesignError
from ._loop import ErrorSystem


def lyapunov_decay(A: np.ndarray, *, slack: float = 0.5) -> tuple[float, np.ndarray]:
    """A decay certificate ``(ρ̄, P)`` of ``X⁺ = AX``: ``P ≻ 0``, ``AᵀPA − ρ̄²P ≺ 0``.

    ``ρ̄ = ρ + s (1 − ρ)`` with ``ρ`` the spectral radius and ``s = slack`` (then 0.7, 0.85 if
    the re-check fails: a string's error system is far from normal, and ``P`` of a rate close
    to ``ρ`` is too ill-conditioned to pass a numpy re-check); ``P`` solves the Stein equation
    ``(A/ρ̄)ᵀ P (A/ρ̄) − P + I = 0``.

    Parameters
    ----------
    A : ndarray, shape (n, n)
        Schur stable.
    slack : float, default 0.5
        First fraction of ``1 − ρ`` added to ``ρ``.

    Returns
    -------
    rate : float
    P : ndarray, shape (n, n)

    Raises
    ------
    InfeasibleDesignError
        ``A`` is not Schur stable, or no tried rate passes the numpy re-check.
    """
    A = np.asarray(A, dtype=float)
    rho = float(np.abs(np.linalg.eigvals(A)).max()) if A.size else 0.0
    if not rho < 1.0:
        raise InfeasibleDesignError(
            f"A: not Schur stable (spectral radius {rho:.6g})", condition="closed-loop stability"
        )
    error = None
    for s in (slack, 0.7, 0.85):
        if s < slack:
            continue
        rate = rho + s * (1.0 - rho)
        P = sla.solve_discrete_lyapunov((A / rate).T, np.eye(A.shape[0]))
        P = 0.5 * (P + P.T)
        try:
            check_decay(A, P, rate)
        except InfeasibleDesignError as exc:
            error = exc
            continue
        return rate, P
    raise error


def check_decay(A: np.ndarray, P: np.ndarray, rate: float) -> float:
    """Numpy re-check of ``P ≻ 0`` and ``AᵀPA − rate²P ≺ 0``; the largest eigenvalue of the
    latter scaled by ``λmax(P)`` (``< 0``), or :class:`InfeasibleDesignError`."""
    A = np.asarray(A, dtype=float)
    P = np.asarray(P, dtype=float)
    if P.shape != A.shape or not np.all(np.isfinite(P)) or not np.allclose(P, P.T, atol=0):
        raise InfeasibleDesignError(
            f"decay certificate: P must be a finite symmetric {A.shape} matrix",
            condition="decay re-check",
        )
    if not 0.0 < rate < 1.0:
        raise InfeasibleDesignError(
            f"decay certificate: rate must be in (0, 1), got {rate!r}", condition="decay re-check"
        )
    lp = np.linalg.eigvalsh(P)
    M = A.T @ P @ A - rate**2 * P
    top = float(np.linalg.eigvalsh(0.5 * (M + M.T)).max()) / float(lp.max())
    if not (lp.min() > 0.0 and top < 0.0):
        raise InfeasibleDesignError(
            f"decay certificate fails its numpy re-check: lambda_min(P) = {lp.min():.3e}, "
            f"lambda_max(A'PA - rate^2 P)/lambda_max(P) = {top:.3e} (rate {rate:.6g})",
            condition="decay re-check",
            details={"lambda_min_P": float(lp.min()), "max_eig": top},
        )
    return top


def input_bound(
    system: ErrorSystem,
    P: np.ndarray,
    rate: float,
    *,
    initial_radius: float,
    leader_accel: float,
    steps: int = 2000,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Certified ``sup_t |u_i(t)|`` (module docstring) for every follower.

    Parameters
    ----------
    system : ErrorSystem
        With ``Cu``, ``Du`` (the inputs).
    P, rate
        A decay certificate (:func:`check_decay` is called).
    initial_radius : float
        ``r₀ ≥ 0``: ``‖X(0)‖₂ ≤ r₀``.
    leader_accel : float
        ``w̄ ≥ 0``: ``|w(t)| ≤ w̄``.
    steps : int, default 2000
        Terms of the impulse response summed before the tail bound.

    Returns
    -------
    bound : ndarray, shape (N,)
        ``β_i r₀ + ℓ1_i w̄``.
    beta : ndarray, shape (N,)
        ``sup_t ‖c_i A^t‖₂`` bounded as in the module docstring.
    l1 : ndarray, shape (N,)
        Upper bounds of the ℓ1 norms ``w → u_i`` (partial sum plus tail).
    """
    check_decay(system.A, P, rate)
    A, B = system.A, system.B[:, 0]
    Cu, Du = system.Cu, system.Du
    Pinv_c = np.linalg.solve(P, Cu.T)
    gain = np.sqrt(np.maximum(np.einsum("ij,ji->i", Cu, Pinv_c), 0.0))  # √(c P⁻¹ cᵀ)
    total = np.abs(Du).astype(float)
    free = np.zeros(Cu.shape[0])
    x = B.copy()
    # columns of Rt are (c_i A^t)ᵀ; a string's A is sparse (each vehicle hears a few others),
    # so Aᵀ is applied as a sparse matrix: O(nnz(A)·N) per step instead of O(n²·N)
    At = A.T
    if A.shape[0] > 64 and np.count_nonzero(A) < 0.1 * A.size:
        from scipy import sparse

        At = sparse.csr_matrix(At)
    Rt = np.ascontiguousarray(Cu.T)
    for _ in range(steps):  # loop over time only
        free = np.maximum(free, np.linalg.norm(Rt, axis=0))
        total += np.abs(B @ Rt)
        Rt = At @ Rt
        x = A @ x
    # t >= steps: |c A^t y| <= √(c P⁻¹ cᵀ) ‖A^steps y‖_P and ‖A^steps y‖_P <= ‖P^½ A^steps‖ ‖y‖
    Ak = np.linalg.matrix_power(A, steps)
    w, V = np.linalg.eigh(P)
    half = (V * np.sqrt(np.maximum(w, 0.0))) @ V.T
    beta = np.maximum(free, gain * float(np.linalg.norm(half @ Ak, 2)))
    tail = gain * math.sqrt(max(float(x @ P @ x), 0.0)) / (1.0 - rate)
    l1 = total + tail
    return beta * initial_radius + l1 * leader_accel, beta, l1
