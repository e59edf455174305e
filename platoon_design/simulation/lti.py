r"""The periodic rule as a switched linear system (every vehicle broadcasts every step).

With ``PeriodicTrigger`` every vehicle broadcasts every step, ``e ≡ 0``, and the loop is
``δ(t+1) = (I ⊗ A − blkdiag(BK_i(t)) (H_t ⊗ I₂)) δ(t)``; it is simulated as such (dense
matrix powers applied in chunks for small ``N``, dense then sparse products for larger
``N``), which is the same arithmetic as the step of :mod:`.engine` up to rounding (tested
to 1e-10). ``δ`` is stacked vehicle by vehicle, ``[p_1, v_1, p_2, v_2, …]``.
"""

from __future__ import annotations

import itertools

import numpy as np
import scipy.sparse as sp

from ..model import PlatoonModel
from ..topology import Topology
from ._plan import _Plan

__all__ = ["closed_loop_matrix"]

#: Chunk length of the dense matrix-power propagation of the periodic (LTI) path.
_CHUNK = 64
#: Largest N for which the periodic path uses dense matrix powers.
_POWERS_MAX = 16
#: Largest N for which the periodic path uses dense products (above: sparse products).
_DENSE_LTI_MAX = 150


def closed_loop_matrix(
    topology: Topology, model: PlatoonModel, K, kv_per_vehicle=None, *, dense=False
):
    """``I ⊗ A − blkdiag(B K_i)(H ⊗ I₂)`` with ``K_i = [k_p, k_v,i]`` (default ``K_i = K``).

    For a common gain this is ``I ⊗ A − H ⊗ BK``, the closed loop (12) with ``e = 0``.
    Sparse CSR by default; ``dense=True`` builds an ndarray directly (small ``N``).
    """
    n, T = topology.n, model.sampling_time
    K = np.asarray(K, dtype=float).reshape(-1)
    kv = np.full(n, K[1]) if kv_per_vehicle is None else np.asarray(kv_per_vehicle, dtype=float)
    if dense:
        H = topology.H
        M = np.kron(np.eye(n), model.A)
        # velocity rows: v_i⁺ = v_i + T u_i, u_i = −(k_p (Hδ)_p,i + k_v,i (Hδ)_v,i)
        M[1::2, 0::2] -= T * K[0] * H
        M[1::2, 1::2] -= T * kv[:, None] * H
        return M
    rows = np.repeat(2 * np.arange(n) + 1, 2)
    cols = np.stack([2 * np.arange(n), 2 * np.arange(n) + 1], axis=1).ravel()
    vals = np.stack([np.full(n, T * K[0]), T * kv], axis=1).ravel()
    G = sp.csr_matrix((vals, (rows, cols)), shape=(2 * n, 2 * n))
    M = sp.kron(sp.eye(n), model.A) - G @ sp.kron(topology.H_sparse, sp.eye(2))
    return sp.csr_matrix(M)


def _lti_run(
    M, x: np.ndarray, out: np.ndarray, start: int, stop: int, powers: dict, key
) -> np.ndarray:
    """Propagate ``x`` from step ``start`` to ``stop`` with ``x ← M x``, writing ``out[t+1]``.

    Small dense ``M``: the stack ``M, M², …, M^L`` (``L ≤ _CHUNK``, cached per mode) is
    applied to the state at the start of each chunk, one matrix product per chunk. Larger
    dense ``M``: one product per step; sparse ``M``: one sparse product per step.
    """
    if sp.issparse(M):
        for t in range(start, stop):
            x = M @ x
            out[t + 1] = x
        return x
    if M.shape[0] > 2 * _POWERS_MAX:  # dense matrix-vector products, written in place
        for t in range(start, stop):
            np.dot(M, out[t], out=out[t + 1])
        return out[stop]
    need = min(_CHUNK, stop - start)
    pw = powers.get(key)
    if pw is None or len(pw) < need:
        pw = np.empty((need, *M.shape))
        pw[0] = M
        for k in range(1, need):
            pw[k] = M @ pw[k - 1]
        powers[key] = pw
    t = start
    while t < stop:
        L = min(len(pw), stop - t)
        out[t + 1 : t + 1 + L] = pw[:L] @ x
        x = out[t + L]
        t += L
    return x


def _simulate_periodic(plan: _Plan, delta0: np.ndarray, att_mask: np.ndarray | None) -> np.ndarray:
    """Exact switched-linear propagation of ``δ`` (periodic rule); returns ``(steps+1, N, 2)``."""
    n, steps = plan.n, plan.steps
    topos, idx = plan.topology_schedule()
    att = np.zeros(steps, dtype=bool) if att_mask is None else att_mask
    mode = idx * 2 + att.astype(np.int64)
    change = np.flatnonzero(np.diff(mode)) + 1
    bounds = np.concatenate(([0], change, [steps]))
    out = np.empty((steps + 1, 2 * n))
    out[0] = delta0.reshape(-1)
    x = out[0].copy()
    mats: dict = {}
    powers: dict = {}
    kv_att = np.where(plan.targets, plan.kv_attacked, plan.kv)
    dense = n <= _DENSE_LTI_MAX
    for a, b in itertools.pairwise(bounds):
        m = int(mode[a])
        if m not in mats:
            k, attacked = divmod(m, 2)
            mats[m] = closed_loop_matrix(
                topos[k], plan.model, plan.K, kv_att if attacked else None, dense=dense
            )
        x = _lti_run(mats[m], x, out, int(a), int(b), powers, m)
    return out.reshape(steps + 1, n, 2)
