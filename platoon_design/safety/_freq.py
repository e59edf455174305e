"""Batched frequency responses and impulse responses of an :class:`ErrorSystem`."""

from __future__ import annotations

import math

import numpy as np

from ._loop import ErrorSystem

__all__ = ["frequency_response", "impulse_l1", "sweep"]

#: Largest number of complex entries of one batch of resolvents ``(zI − A)``.
_BATCH_ENTRIES = 4_000_000


def frequency_response(system: ErrorSystem, theta: np.ndarray, *, return_scale: bool = False):
    """``T(e^{jθ}) = C (e^{jθ} I − A)⁻¹ B`` for every ``θ`` (rad/sample), shape ``(F, N)``.

    One batched :func:`numpy.linalg.solve` per chunk of frequencies (no loop over vehicles).
    With ``return_scale``, also ``‖C‖₂ · max_θ ‖(e^{jθ}I − A)⁻¹B‖``: the size of the terms
    each ``T_i`` is summed from, against which a computed ``|T_i|`` far below it is rounding
    (:func:`noise_floor`); per output ``i`` (an array) for a block lower-triangular string.
    """
    theta = np.asarray(theta, dtype=float)
    A, B, C = system.A, system.B, system.C
    nx = A.shape[0]
    out = np.empty((theta.size, C.shape[0]), dtype=complex)
    if nx == 0:
        out[:] = 0.0
        return (out, 0.0) if return_scale else out
    coupling = _lower_blocks(system)
    if coupling is not None and system.n > 8:
        return _triangular_response(system, theta, coupling, return_scale)
    chunk = max(1, _BATCH_ENTRIES // (nx * nx))
    eye = np.eye(nx)
    rhs = B.astype(complex)
    state = 0.0
    for start in range(0, theta.size, chunk):
        z = np.exp(1j * theta[start : start + chunk])
        M = z[:, None, None] * eye[None] - A[None]
        X = np.linalg.solve(M, np.broadcast_to(rhs, (z.size, nx, 1)))
        out[start : start + chunk] = (C @ X)[..., 0]
        if return_scale:
            state = max(state, float(np.linalg.norm(X[..., 0], axis=1).max(initial=0.0)))
    if return_scale:
        return out, state * float(np.linalg.norm(C, 2)) if C.size else 0.0
    return out


def _lower_blocks(system: ErrorSystem):
    """The nonzero vehicle-to-vehicle blocks ``(N, N)`` of a block lower-triangular ``A``
    (shared states first, then vehicle by vehicle), or ``None`` when ``A`` is not."""
    A, n, nv = system.A, system.n, system.n_vehicle
    k = n * nv
    if k == 0 or nv == 0:
        return None
    blk = np.arange(A.shape[0]) // nv
    blk[k:] = -1
    if np.any(A[blk[:, None] < blk[None, :]]):
        return None
    return np.any(A[:k, :k].reshape(n, nv, n, nv) != 0, axis=(1, 3))


def _triangular_response(system: ErrorSystem, theta, coupling, return_scale: bool):
    """:func:`frequency_response` of a block lower-triangular string by block forward
    substitution, ``X_i = (zI − A_ii)⁻¹ (B_i + A_is X_s + Σ_{j<i} A_ij X_j)``: every
    frequency at once, a recursion over the vehicles (each one depends on those ahead of
    it), ``O(N·nv³)`` per frequency instead of ``O((N·nv)³)``."""
    A, B, C = system.A, system.B, system.C
    n, nv = system.n, system.n_vehicle
    k = n * nv
    s = A.shape[0] - k
    z = np.exp(1j * theta)
    F = z.size
    Av = A[:k, :k].reshape(n, nv, n, nv)
    Bv = B[:k, 0].reshape(n, nv).astype(complex)
    eye = np.eye(nv)
    if s:
        Ms = z[:, None, None] * np.eye(s)[None] - A[None, k:, k:]
        Xs = np.linalg.solve(Ms, np.broadcast_to(B[k:].astype(complex), (F, s, 1)))[..., 0]
        lead = np.einsum("ias,fs->fia", A[:k, k:].reshape(n, nv, s), Xs)
    else:
        Xs = np.zeros((F, 0), dtype=complex)
        lead = np.zeros((F, n, nv), dtype=complex)
    X = np.zeros((F, n, nv), dtype=complex)
    for i in range(n):  # the recursion runs down the string (vectorised over frequencies)
        rhs = Bv[i][None] + lead[:, i]
        js = np.flatnonzero(coupling[i, :i])
        if js.size:
            rhs = rhs + np.einsum("ajb,fjb->fa", Av[i][:, js, :], X[:, js])
        M = z[:, None, None] * eye[None] - Av[i, :, i, :][None]
        X[:, i] = np.linalg.solve(M, rhs[..., None])[..., 0]
    out = X.reshape(F, k) @ C[:, :k].T + (Xs @ C[:, k:].T if s else 0.0)
    if return_scale:
        # per output: e_i is summed from the states of the vehicles up to i and the shared
        # ones, so its rounding floor scales with those (a string whose far errors grow by
        # 10⁶⁰ must not drown e_1 in the floor of e_N)
        upto = np.cumsum((np.abs(X) ** 2).sum(2), axis=1) + (np.abs(Xs) ** 2).sum(1)[:, None]
        return out, np.sqrt(upto).max(0) * np.linalg.norm(C, axis=1)
    return out


#: A transfer whose computed magnitude is below this fraction of the scale of its terms
#: (:func:`frequency_response` ``return_scale``) is zero up to rounding.
NOISE = 1e-10


def noise_floor(scale):
    """Magnitudes at or below this are rounding of a structurally zero transfer (a number,
    or one per output)."""
    return NOISE * np.asarray(scale, dtype=float)


def _ratios(T: np.ndarray, floor: float | None = None) -> np.ndarray:
    """``|T_1|`` and ``|T_i / T_{i−1}|`` (``i ≥ 2``), shape like ``T``.

    Magnitudes at or below ``floor`` are zero (default: ``10⁻¹²·max|T|``): a vanishing
    ``e_i`` propagates nothing (ratio 0, also when ``e_{i−1}`` vanishes too, 0/0); a
    non-vanishing ``e_i`` behind a vanishing ``e_{i−1}`` is an infinite link gain.
    """
    mag = np.abs(T)
    tiny = 1e-12 * max(float(mag.max()), 1e-300) if floor is None else np.asarray(floor)
    zero = mag <= tiny
    R = np.empty_like(mag)
    R[:, 0] = np.where(zero[:, 0], 0.0, mag[:, 0])
    with np.errstate(divide="ignore", invalid="ignore"):
        R[:, 1:] = mag[:, 1:] / mag[:, :-1]
    R[~np.isfinite(R)] = np.inf
    R[:, 1:][zero[:, :-1]] = np.inf
    R[:, 1:][zero[:, 1:]] = 0.0  # e_i vanishes: nothing propagates
    return R


def sweep(system: ErrorSystem, *, n_freq: int = 400, rounds: int = 3):
    """Peaks of ``|T_i|`` (norms) and of the link ratios over ``θ ∈ (0, π]``, refined locally.

    Returns
    -------
    norms, norm_theta, links, link_theta : ndarray, shape (N,)
        ``sup_θ |T_i|`` and ``sup_θ |T_i/T_{i−1}|`` (``i = 1``: ``|T_1|``) with their ``θ``.
    """
    theta = np.unique(
        np.r_[np.logspace(-5, math.log10(math.pi), n_freq), np.linspace(0.0, math.pi, 65)[1:]]
    )
    T, scale = frequency_response(system, theta, return_scale=True)
    floor = noise_floor(scale)
    mag, R = np.abs(T), _ratios(T, floor)
    best = [mag.max(0), theta[mag.argmax(0)], R.max(0), theta[R.argmax(0)]]
    grid = theta
    for _ in range(rounds):
        idx = np.unique(np.r_[np.searchsorted(grid, best[1]), np.searchsorted(grid, best[3])])
        lo = grid[np.clip(idx - 1, 0, grid.size - 1)]
        hi = grid[np.clip(idx + 1, 0, grid.size - 1)]
        fine = np.unique(np.clip(np.linspace(lo, hi, 25).ravel(), 1e-7, math.pi))
        Tf = frequency_response(system, fine)
        mf, Rf = np.abs(Tf), _ratios(Tf, floor)
        for val, at, new in ((0, 1, mf), (2, 3, Rf)):
            k = new.argmax(0)
            better = new[k, np.arange(new.shape[1])] > best[val]
            best[val] = np.where(better, new[k, np.arange(new.shape[1])], best[val])
            best[at] = np.where(better, fine[k], best[at])
        grid = np.unique(np.r_[grid, fine])
    best[0] = np.where(best[0] <= floor, 0.0, best[0])  # rounding of a zero transfer
    return tuple(best)


def impulse_l1(system: ErrorSystem, *, rtol: float = 1e-10, max_steps: int = 200_000):
    """ℓ1 norms ``Σ_k |h_i[k]|`` of the impulse responses ``w → e_i`` (loop over time only),
    and the number of steps summed."""
    A, B, C = system.A, system.B, system.C
    N = C.shape[0]
    if A.shape[0] == 0:
        return np.zeros(N), 0
    nx = A.shape[0]
    total = np.zeros(N)
    x = B[:, 0].copy()
    if nx > 64 and np.count_nonzero(A) < 0.1 * A.size:
        # a long string's A and C are sparse (each vehicle hears a few others): one sparse
        # step h[k] = C A^k B costs O(nnz) instead of the dense block's O(N·nx) per step
        from scipy import sparse

        As, Cs = sparse.csr_matrix(A), sparse.csr_matrix(C)
        k = 0
        while k < max_steps:
            part = np.zeros(N)
            for _ in range(64):  # the same stopping rule as the dense blocks of 64 steps
                part += np.abs(Cs @ x)
                x = As @ x
            total += part
            k += 64
            if part.max() <= rtol * max(total.max(), 1e-300) and k >= 256:
                break
        return total, k
    block = int(max(1, min(64, 4_000_000 // max(1, N * nx))))
    Apow = [np.eye(nx)]
    for _ in range(block - 1):
        Apow.append(A @ Apow[-1])
    CA = np.stack([C @ P for P in Apow])  # (block, N, nx): h[k + j + 1] = C A^j A^k B
    Ab = A @ Apow[-1]
    k = 0
    while k < max_steps:
        part = np.abs(CA @ x).sum(axis=0)
        total += part
        x = Ab @ x
        k += block
        if part.max() <= rtol * max(total.max(), 1e-300) and k >= 4 * block:
            break
    return total, k
