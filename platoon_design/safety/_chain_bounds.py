r"""The input bound of a long predecessor string in ``O(N)`` memory, from the block certificate.

:func:`~platoon_design.safety._bounds.input_bound` needs a dense ``P`` and ``A^K`` (``O(n³)``:
it did not finish at ``N = 1000``). For a *shift-invariant* string (:func:`is_shift_invariant`:
predecessor following, every follower the same block, the leader's states shared) the same
certified quantities follow from the structured decay certificate of
:func:`~platoon_design.safety._bounds.block_decay` and a few impulse responses.

The bound
---------
``u_i = c_i X + D_i w`` with ``‖X(0)‖₂ ≤ r₀`` and ``|w| ≤ w̄``. Write ``X(0) = Σ_b E_b x_b +
E_s x_s`` (follower blocks ``b`` and the shared leader states ``s``). In a shift-invariant
string the response of ``u_i`` to block ``b`` is that of ``u_{i−b+1}`` to block 1, so with

``g_j = sup_t ‖c_j A^t E_1‖₂`` and ``s_i = sup_t ‖c_i A^t E_s‖₂``,

``|u_i(t)| ≤ Σ_b g_{i−b+1} ‖x_b‖ + s_i ‖x_s‖ ≤ (Σ_{j≤i} g_j² + s_i²)^½ ‖X(0)‖₂`` (Cauchy–Schwarz):
``β_i = (Σ_{j≤i} g_j² + s_i²)^½``, and ``ℓ1_i = |D_i| + Σ_t |c_i A^t B|``. One iteration
``Y_{t+1} = A Y_t`` of the ``nv + s + 1`` columns ``[E_1, E_s, B]`` (sparse ``A``) gives every
``g_j``, ``s_i`` and partial ℓ1 sum for ``t < K`` at once.

The tail ``t ≥ K``
------------------
Vehicle ``i`` depends only on the vehicles ahead of it and the leader (``A`` block lower
triangular), so the certificate ``V = Σ_b weight^{2 pos_b} x_bᵀP_b x_b`` restricted to them,
scaled by ``weight^{−2i}`` (a constant), still decreases by ``ρ̄²`` per step. With
``S_i = diag(weight^{pos − i})``, ``|c_i A^m v| ≤ γ_i ρ̄^m ‖S_i v‖_{P̃}``,

``γ_i² = Σ_{b ≤ i} weight^{2(i−b)} c_{i,b} P_b⁻¹ c_{i,b}ᵀ + weight^{2i} c_{i,s} P_s⁻¹ c_{i,s}ᵀ``,

``‖S_i v‖²_{P̃} = weight^{−2i}(Σ_{b≤i} weight^{2b} v_bᵀP_b v_b + v_sᵀP_s v_s)`` (summed in the
log domain: ``weight^{−2i}`` overflows, the product does not once ``v = Y_K`` has decayed).
For a block of columns the operator norm is bounded by the trace of the Gram matrix. So
``sup_{t≥K}`` is at most ``γ_i ‖S_i Y_K‖`` and ``Σ_{t≥K}`` at most that over ``1 − ρ̄``; ``K`` grows
in chunks until every tail is below ``rtol`` of the bound (the upstream vehicles' states are
amplified by ``weight^{−(i−b)}``, so ``K`` scales with ``N``: the wave has to have passed).
"""

from __future__ import annotations

import math

import numpy as np

from ._loop import ErrorSystem

__all__ = ["chain_input_bound", "is_shift_invariant"]


def _vehicle_blocks(M: np.ndarray, n: int, nv: int) -> np.ndarray:
    return M[: n * nv, : n * nv].reshape(n, nv, n, nv).transpose(0, 2, 1, 3)


def _toeplitz(blocks: np.ndarray) -> bool:
    """``blocks[i, j]`` (``(n, n, …)``) depends only on ``i − j`` and vanishes for ``j > i``."""
    n = blocks.shape[0]
    i = np.arange(n)
    lag = i[:, None] - i[None, :]
    first = blocks[:, 0]
    shape = (n, n) + (1,) * (blocks.ndim - 2)
    expected = np.where((lag >= 0).reshape(shape), first[np.maximum(lag, 0)], 0.0)
    return bool(np.array_equal(blocks, expected))


def is_shift_invariant(system: ErrorSystem) -> bool:
    """A string of identical followers, each listening only to vehicles ahead of it in the
    same way: the followers' part of ``A`` and of ``Cu`` is block lower-triangular Toeplitz
    (block ``(i, j)`` depends only on ``i − j``: predecessor following, where ``u_i`` reads
    blocks ``i`` and ``i − 1`` and the feed-forward line of ``i`` reads ``u_{i−1}``), and no
    follower feeds the shared (leader) states. Then the response of ``u_i`` to the initial
    state of block ``b`` is that of ``u_{i−b+1}`` to block 1."""
    n, nv = system.n, system.n_vehicle
    k = n * nv
    A, Cu = system.A, system.Cu
    if Cu is None or n < 2 or nv == 0 or np.any(A[k:, :k]):
        return False
    return _toeplitz(_vehicle_blocks(A, n, nv)) and _toeplitz(Cu[:, :k].reshape(n, n, nv))


def _log_weighted(q: np.ndarray, q_shared: np.ndarray, log_w: float) -> np.ndarray:
    """``log(weight^{−2i}(Σ_{b≤i} weight^{2b} q_b + q_s))`` for ``i = 1..N`` (log domain)."""
    n = q.shape[0]
    b = np.arange(1, n + 1, dtype=float)
    with np.errstate(divide="ignore"):
        terms = 2.0 * b * log_w + np.log(np.maximum(q, 0.0))
        acc = np.logaddexp.accumulate(terms)
        acc = np.logaddexp(acc, np.log(np.maximum(q_shared, 0.0)))
    return acc - 2.0 * b * log_w


def _tails(Y, n, nv, ns, weight, vehicle, shared, gamma):
    """``γ_i ‖S_i Y_g‖`` for the column groups ``g`` = block 1, shared, ``B``."""
    k = n * nv
    log_w = math.log(weight)
    Yv = Y[:k].reshape(n, nv, -1)
    Ys = Y[k:]
    # per block, the trace of the Gram matrix of each column group (its largest eigenvalue
    # is below it): Σ_cols y_bᵀ P_b y_b
    quad = np.einsum("bkc,bkl,blc->bc", Yv, vehicle, Yv)
    quad_s = np.einsum("kc,kl,lc->c", Ys, shared, Ys) if ns else np.zeros(Y.shape[1])
    groups = (slice(0, nv), slice(nv, nv + ns), slice(nv + ns, nv + ns + 1))
    out = []
    for g in groups:
        if g.stop == g.start:
            out.append(np.zeros(n))
            continue
        lg = _log_weighted(quad[:, g].sum(axis=1), quad_s[g].sum(), log_w)
        with np.errstate(over="ignore"):
            out.append(gamma * np.exp(0.5 * lg))
    return out


def _gammas(system: ErrorSystem, weight, vehicle, shared) -> np.ndarray:
    """``γ_i`` of the module docstring (``weight^{2(i−b)} ≤ 1``: nothing overflows)."""
    n, nv = system.n, system.n_vehicle
    k = n * nv
    Cu = system.Cu
    C = Cu[:, :k].reshape(n, n, nv)
    Pinv = np.linalg.inv(vehicle)
    quad = np.einsum("ibk,bkl,ibl->ib", C, Pinv, C)
    i = np.arange(1, n + 1)
    expo = np.subtract.outer(i, i).astype(float)  # i − b
    with np.errstate(under="ignore"):
        wts = np.where(expo >= 0, np.power(weight, 2.0 * np.maximum(expo, 0.0)), 0.0)
    g2 = np.einsum("ib,ib->i", wts, quad)
    ns = Cu.shape[1] - k
    if ns:
        Cs = Cu[:, k:]
        with np.errstate(under="ignore"):
            g2 = g2 + np.power(weight, 2.0 * i) * np.einsum(
                "ik,kl,il->i", Cs, np.linalg.inv(shared), Cs
            )
    return np.sqrt(np.maximum(g2, 0.0))


def chain_input_bound(
    system: ErrorSystem,
    rate: float,
    weight: float,
    vehicle: np.ndarray,
    shared: np.ndarray,
    *,
    initial_radius: float,
    leader_accel: float,
    chunk: int = 1000,
    max_steps: int = 400_000,
    rtol: float = 1e-6,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Certified ``sup_t |u_i(t)|`` of a shift-invariant string (module docstring).

    The certificate ``(rate, weight, vehicle, shared)`` must have passed
    :func:`~platoon_design.safety._bounds.check_block_decay` (the caller re-checks it).

    Returns
    -------
    bound, beta, l1 : ndarray, shape (N,)
        As :func:`~platoon_design.safety._bounds.input_bound`.
    steps : int
        ``K``, the steps summed before the tail bound.
    """
    from ..errors import NotSupportedError

    if not is_shift_invariant(system):
        raise NotSupportedError(
            "system: the structured input bound needs a shift-invariant predecessor string"
        )
    n, nv = system.n, system.n_vehicle
    k = n * nv
    nx = system.A.shape[0]
    ns = nx - k
    from scipy import sparse

    A = sparse.csr_matrix(system.A)
    Cu = sparse.csr_matrix(system.Cu)
    cols = nv + ns + 1
    Y = np.zeros((nx, cols))
    Y[:nv, :nv] = np.eye(nv)
    if ns:
        Y[k:, nv : nv + ns] = np.eye(ns)
    Y[:, -1] = system.B[:, 0]
    gamma = _gammas(system, weight, vehicle, shared)
    g1 = np.zeros(n)  # squared sups (the square root taken at the end)
    gs = np.zeros(n)
    l1 = np.abs(system.Du).astype(float)
    steps = 0
    while True:
        for _ in range(chunk):  # loop over time only
            U = Cu @ Y
            U2 = U * U
            g1 = np.maximum(g1, U2[:, :nv].sum(axis=1))
            if ns:
                gs = np.maximum(gs, U2[:, nv : nv + ns].sum(axis=1))
            l1 += np.abs(U[:, -1])
            Y = A @ Y
        steps += chunk
        t1, ts, tb = _tails(Y, n, nv, ns, weight, vehicle, shared, gamma)
        with np.errstate(over="ignore", invalid="ignore"):
            tb = tb / (1.0 - rate)
            beta = np.sqrt(np.cumsum(np.maximum(g1, t1**2)) + np.maximum(gs, ts**2))
            total = l1 + tb
            bound = beta * initial_radius + total * leader_accel
            partial = np.sqrt(np.cumsum(g1) + gs) * initial_radius + l1 * leader_accel
        # every follower's tail below rtol of its partial bound, or the step budget spent
        # (the bound stays sound, only looser)
        if np.all(bound <= (1.0 + rtol) * partial) or steps >= max_steps:
            return bound, beta, total, steps
