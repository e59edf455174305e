"""Numpy certificates of an error system ``X⁺ = AX + Bw``: a Lyapunov decay rate and a bound
on the followers' inputs ``u = Cu X + Du w`` (used and re-checked by
:mod:`platoon_design.safety.synthesis`)."""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg as sla

from ..errors import InfeasibleDesignError
from ._loop import ErrorSystem

__all__ = ["block_decay", "check_block_decay", "check_decay", "input_bound", "lyapunov_decay"]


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


# ------------------------------------------------------- the structured (O(N)) decay route
def _block_positions(system: ErrorSystem) -> np.ndarray | None:
    """Block position of every state (shared states 0, follower ``i`` → ``i``) when ``A`` is
    block lower triangular in that order (a state depends only on its own block and blocks
    ahead of it), else ``None``."""
    A = system.A
    m = A.shape[0]
    n, nv = system.n, system.n_vehicle
    k = n * nv
    if m == 0 or k == 0 or nv == 0:
        return None
    pos = np.zeros(m, dtype=np.int64)
    pos[:k] = np.arange(k) // nv + 1
    r, c = np.nonzero(A)
    if np.any(pos[r] < pos[c]):
        return None
    return pos


def _stein_blocks(D: np.ndarray, rate: float) -> np.ndarray:
    """``P_b`` with ``(D_b/rate)ᵀ P_b (D_b/rate) − P_b + I = 0`` for a stack ``D`` of square
    blocks (batched Kronecker solve; identical blocks solved once)."""
    nb, q, _ = D.shape
    uniq, inv = np.unique(D.reshape(nb, -1), axis=0, return_inverse=True)
    U = uniq.reshape(-1, q, q) / rate
    Ut = np.swapaxes(U, 1, 2)
    kron = np.einsum("bij,bkl->bikjl", Ut, Ut).reshape(-1, q * q, q * q)
    lhs = np.eye(q * q)[None] - kron
    rhs = np.broadcast_to(np.eye(q).ravel(), (U.shape[0], q * q))
    P = np.linalg.solve(lhs, rhs[..., None])[..., 0].reshape(-1, q, q)
    P = 0.5 * (P + np.swapaxes(P, 1, 2))
    return P[np.ravel(inv)]


def _scaled_decrease(system: ErrorSystem, pos, rate: float, weight: float, vehicle, shared):
    """``M̃ = ÃᵀP̃Ã − rate² P̃`` (scipy.sparse) of the rescaled state ``y = S X``,
    ``S = diag(weight^pos)``: ``Ã = S A S⁻¹`` (entries ``A_rc · weight^(pos_r − pos_c)``,
    ``pos_r ≥ pos_c``, so none overflows) and ``P̃ = blockdiag(vehicle blocks, shared)``."""
    from scipy import sparse

    A = system.A
    m = A.shape[0]
    r, c = np.nonzero(A)
    vals = A[r, c] * np.power(float(weight), (pos[r] - pos[c]).astype(float))
    # couplings far ahead are scaled to (nearly) nothing: drop those below 1e-13 of the
    # largest entry and account for them, ‖ΔÃ‖₂ ≤ ‖ΔÃ‖_F = dropped (the caller's margin)
    small = np.abs(vals) < 1e-13 * float(np.abs(vals).max(initial=0.0))
    dropped = float(np.sqrt(np.sum(vals[small] ** 2)))
    r, c, vals = r[~small], c[~small], vals[~small]
    At = sparse.csr_matrix((vals, (r, c)), shape=(m, m))
    blocks = [sparse.block_diag(list(vehicle), format="csr")] if len(vehicle) else []
    if shared.size:
        blocks.append(sparse.csr_matrix(shared))
    Pt = sparse.block_diag(blocks, format="csr")
    M = (At.T @ Pt @ At - rate**2 * Pt).tocsr()
    # ‖Ã‖₂ ≤ √(‖Ã‖₁‖Ã‖∞); the exact decrease matrix is within
    # 2‖Ã‖‖P̃‖‖ΔÃ‖ + ‖P̃‖‖ΔÃ‖² of the kept one (‖P̃‖ added by the caller)
    absA = abs(At)
    col = np.asarray(absA.sum(axis=0)).ravel()
    row = np.asarray(absA.sum(axis=1)).ravel()
    norm = float(np.sqrt(col.max(initial=0.0) * row.max(initial=0.0)))
    return 0.5 * (M + M.T), 2.0 * (norm + dropped) * dropped


def _negative_definite(M, k: int, margin: float) -> bool:
    """``M ⪯ −margin·I`` (``M`` sparse symmetric, its first ``k`` states block banded, the
    rest a few shared states): a banded Cholesky of ``−M_vv − margin·I``, then the Schur
    complement of the shared states — ``O(k·u²)`` for a bandwidth ``u``."""
    from scipy.linalg import LinAlgError, cho_solve_banded, cholesky_banded

    m = M.shape[0]
    G = (-M).tocsr()
    Gvv = G[:k, :k].tocoo()
    low = Gvv.row >= Gvv.col
    rr, cc, vv = Gvv.row[low], Gvv.col[low], Gvv.data[low]
    u = int((rr - cc).max(initial=0))
    ab = np.zeros((u + 1, k))
    np.add.at(ab, (rr - cc, cc), vv)
    ab[0] -= margin
    try:
        cb = cholesky_banded(ab, lower=True)
    except LinAlgError:
        return False
    if m == k:
        return True
    Gvs = G[:k, k:].toarray()
    Gss = G[k:, k:].toarray() - margin * np.eye(m - k)
    schur = Gss - Gvs.T @ cho_solve_banded((cb, True), Gvs)
    return bool(np.linalg.eigvalsh(0.5 * (schur + schur.T)).min() > 0.0)


#: Relative margin of the structured decay check: ``M̃ ⪯ −10⁻⁹ λmax(P̃) I``.
_BLOCK_MARGIN = 1e-9


def check_block_decay(
    system: ErrorSystem, rate: float, weight: float, vehicle: np.ndarray, shared: np.ndarray
) -> float:
    r"""Numpy/scipy re-check of a weighted block-diagonal decay certificate (:func:`block_decay`).

    Checks ``P̃ ≻ 0`` (every block) and ``ÃᵀP̃Ã − rate² P̃ ⪯ −10⁻⁹ λmax(P̃) I`` for the
    rescaled state ``y = S X``, ``S = diag(weight^pos)`` (:func:`block_decay`); returns the
    certified bound ``−10⁻⁹`` on ``λmax(ÃᵀP̃Ã − rate²P̃)/λmax(P̃)``, or raises
    :class:`InfeasibleDesignError`. Entries of ``Ã`` below ``10⁻¹³`` of its largest (the
    couplings to vehicles far ahead, scaled by ``weight^(pos_r − pos_c)``: a follower that
    hears every vehicle ahead, as PLF with the cumulative spacing does, has a dense ``A``
    but a banded ``Ã``) are dropped and accounted for: with ``E`` their Frobenius norm,
    the exact decrease matrix is within ``(2(‖Ã‖₂ + E)E)·λmax(P̃)`` of the kept one, which is
    added to the margin.
    """
    pos = _block_positions(system)
    n, nv = system.n, system.n_vehicle
    k = n * nv
    vehicle = np.asarray(vehicle, dtype=float)
    shared = np.asarray(shared, dtype=float)
    s = system.A.shape[0] - k
    ok_shape = (
        pos is not None
        and vehicle.shape == (n, nv, nv)
        and shared.shape == (s, s)
        and np.all(np.isfinite(vehicle))
        and np.all(np.isfinite(shared))
        and np.array_equal(vehicle, np.swapaxes(vehicle, 1, 2))
        and np.array_equal(shared, shared.T)
    )
    if not ok_shape:
        raise InfeasibleDesignError(
            f"decay certificate: needs a block lower-triangular error system, {n} symmetric "
            f"finite ({nv}, {nv}) vehicle blocks and a symmetric ({s}, {s}) shared block",
            condition="decay re-check",
        )
    if not (0.0 < rate < 1.0 and 0.0 < weight <= 1.0):
        raise InfeasibleDesignError(
            f"decay certificate: rate must be in (0, 1) and weight in (0, 1], got {rate!r}, "
            f"{weight!r}",
            condition="decay re-check",
        )
    lv = np.linalg.eigvalsh(vehicle)
    ls = np.linalg.eigvalsh(shared) if s else np.ones(1)
    lmin = min(float(lv.min()), float(ls.min()))
    lmax = max(float(lv.max()), float(ls.max()))
    if not lmin > 0.0:
        raise InfeasibleDesignError(
            f"decay certificate fails its re-check: lambda_min(P) = {lmin:.3e}",
            condition="decay re-check",
            details={"lambda_min_P": lmin},
        )
    M, perturbation = _scaled_decrease(system, pos, rate, weight, vehicle, shared)
    if not _negative_definite(M, k, (_BLOCK_MARGIN + perturbation) * lmax):
        raise InfeasibleDesignError(
            "decay certificate fails its re-check: A~'P~A~ - rate^2 P~ is not below "
            f"-{_BLOCK_MARGIN:g} lambda_max(P~) I (rate {rate:.6g}, weight {weight:.3g})",
            condition="decay re-check",
        )
    return -_BLOCK_MARGIN


def block_decay(
    system: ErrorSystem, *, slack: float = 0.5
) -> tuple[float, float, np.ndarray, np.ndarray]:
    r"""A decay certificate of a block lower-triangular string in ``O(N)``, well conditioned.

    For a string whose follower ``i`` listens only to vehicles ahead of it (PF, PLF, TPF,
    TPLF: the error system's ``A`` is block lower triangular, shared leader states first),
    the certificate is the graph-weighted Lyapunov function

    ``V(X) = Σ_b weight^(2 pos_b) X_bᵀ P_b X_b = yᵀ P̃ y``, ``y = S X``,
    ``S = diag(weight^pos)`` (shared states ``pos = 0``, follower ``i`` ``pos = i``),

    with ``P_b`` solving the Stein equation of the diagonal block ``A_bb`` at the rate
    (``(A_bb/ρ̄)ᵀ P_b (A_bb/ρ̄) − P_b + I = 0``, one small solve per distinct block). Why it
    holds: in ``y`` the loop is ``Ã = S A S⁻¹``, whose block ``(b, c)`` is
    ``weight^(pos_b − pos_c) A_bc`` — the diagonal blocks unchanged, every coupling to a
    vehicle ahead multiplied by ``weight^(pos_b − pos_c) ≤ weight``. The spectral radius of a
    block-triangular loop is the largest of its diagonal blocks', ``ρ = max_b ρ(A_bb)``, and
    ``ÃᵀP̃Ã − ρ̄²P̃`` is block diagonal ``−I`` plus couplings of size ``O(weight)``: for a
    small enough weight it is negative definite, so ``V(X⁺) ≤ ρ̄² V(X)`` for ``w = 0``. The
    decrease matrix has the band of the topology (and the few shared states), so it is
    re-checked by a banded Cholesky and a Schur complement (:func:`check_block_decay`),
    ``O(N)``. In the original coordinates ``P = S P̃ S`` has entries from ``weight^(2N)`` to 1
    (the ill-conditioning of the dense Stein solution of a long string is that scaling); the certificate is stored and checked in ``y``, where every
    block is a small well-conditioned Stein solution, so nothing over- or underflows.

    ``ρ̄ = ρ + s(1 − ρ)`` with the block spectral radius ``ρ`` and ``s = slack`` (then 0.7,
    0.85); for each, the weight is halved from 0.5 down to ``10⁻⁶`` until the re-check
    passes.

    Parameters
    ----------
    system : ErrorSystem
        Block lower triangular (:func:`check_block_decay`).
    slack : float, default 0.5

    Returns
    -------
    rate, weight : float
    vehicle : ndarray, shape (N, nv, nv)
        ``P_b`` of the followers.
    shared : ndarray, shape (s, s)
        ``P_b`` of the shared (leader) states.

    Raises
    ------
    NotSupportedError
        ``A`` is not block lower triangular (use :func:`lyapunov_decay`).
    InfeasibleDesignError
        Not Schur stable, or no tried (rate, weight) passes the re-check.

    Examples
    --------
    >>> from platoon_design import PlatoonModel, Topology
    >>> from platoon_design.safety import error_system
    >>> s = error_system(Topology.predecessor_following(200), PlatoonModel(0.2), [1.9, -0.29],
    ...                  headway=0.5, feedforward="predecessor", delay_steps=1)
    >>> rate, weight, vehicle, shared = block_decay(s)
    >>> check_block_decay(s, rate, weight, vehicle, shared) < 0, vehicle.shape
    (True, (200, 3, 3))
    """
    from ..errors import NotSupportedError

    pos = _block_positions(system)
    if pos is None:
        raise NotSupportedError(
            "system: the structured decay certificate needs a block lower-triangular error "
            "system (every follower listens only to vehicles ahead of it)"
        )
    n, nv = system.n, system.n_vehicle
    k = n * nv
    A = system.A
    V = A[:k, :k].reshape(n, nv, n, nv)[np.arange(n), :, np.arange(n), :]
    As = A[k:, k:]
    rho = max(
        float(np.abs(np.linalg.eigvals(V)).max()),
        float(np.abs(np.linalg.eigvals(As)).max()) if As.size else 0.0,
    )
    if not rho < 1.0:
        raise InfeasibleDesignError(
            f"A: not Schur stable (spectral radius {rho:.6g})", condition="closed-loop stability"
        )
    error = None
    for s in (slack, 0.7, 0.85):
        if s < slack:
            continue
        rate = rho + s * (1.0 - rho)
        vehicle = _stein_blocks(V, rate)
        shared = np.zeros((0, 0))
        if As.size:
            shared = sla.solve_discrete_lyapunov((As / rate).T, np.eye(As.shape[0]))
            shared = 0.5 * (shared + shared.T)
        weight = 0.5
        while weight >= 1e-6:
            try:
                check_block_decay(system, rate, weight, vehicle, shared)
            except InfeasibleDesignError as exc:
                error = exc
                weight *= 0.5
                continue
            return rate, weight, vehicle, shared
    raise error
