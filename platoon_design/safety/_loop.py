r"""The closed loop of an N-vehicle string as an LTI error system driven by the leader.

Coordinates (the integrators of the leader cancelled)
-----------------------------------------------------
Follower ``i`` keeps the gap ``r + h v_i`` to the vehicle ahead (``h = 0``: constant distance).
At the equilibrium every vehicle moves at the leader's speed ``v_0`` and
``p_i = p_0 − i(r + h v_0)``, so the error states are

``δ_i = x_i − x_0 + i (r + h v_0) e_1``,

and the spacing error ``e_i = p_{i−1} − p_i − r − h v_i = δ_{i−1,p} − δ_{i,p} − h δ_{i,v}``
(``δ_0 = 0``). With ``x_0⁺ = A x_0 + B w`` (``w`` the leader's input, its acceleration command)
and ``A e_1 = e_1``,

``δ_i⁺ = A δ_i + B (u_i − w) + i h (v_0⁺ − v_0) e_1``, ``v_0⁺ − v_0 = e_2ᵀ(A − I) x_0 + e_2ᵀB w``.

The leader enters only through ``c x_0`` with ``c = e_2ᵀ(A − I)`` (and through its
acceleration in the derivative terms of the spacing policy, below); the observable part of
``(c, A)`` (``ζ = Q x_0``, ``Q`` an orthonormal basis of the row space of the observability
matrix) is kept as the leader's state — nothing for the double integrators, the acceleration
for the actuator-lag model — so the leader's position and velocity integrators never appear.

Controller (the toolbox's ``u_i = K q̂_i`` of :mod:`platoon_design.simulation`, with headway
and feed-forward)
--------------------------------------------------------------------------------------------
``q̂_i = Σ_j a_ij (x_j − x_i − desired) + d_i (x_0 − x_i − desired)``. The desired gap to
neighbour ``j`` (the spacing policy, ``spacing``):

* ``"cumulative"`` (default): the sum of the constant-time-headway gaps of the vehicles in
  between, ``Σ_{k=j+1..i} (r + h v_k)`` (negated for ``j > i``, a follower behind), i.e. the
  desired position of follower ``i`` is ``p_0 − Σ_{k≤i} (r + h v_k)`` from every neighbour.
  This is the CTH policy chained along the string (the spacing error to ``j`` is the sum of
  the link errors ``e_{j+1} + … + e_i``, so it is consistent with the predecessor links); it
  needs the speeds of the vehicles in between (or their errors), taken here as known without
  delay. A constant leader acceleration leaves
  every spacing error at zero. In error coordinates the position part is
  ``−(H y)_i`` with ``y_i = δ_{i,p} + h Σ_{k≤i} δ_{k,v}``, so
  ``q̂ = −(H ⊗ I) δ − h ((H·tril(1)) ⊗ J) δ``;
* ``"own"``: ``(i − j)(r + h v_i)``, the follower's own speed for every neighbour (what
  :func:`~platoon_design.simulate` implements); ``q̂ = −(H ⊗ I) δ − h (diag(g) ⊗ J) δ`` with
  ``g_i = Σ_j a_ij (i − j) + d_i i = (H·[1..N])_i``. A constant leader acceleration leaves
  ``e_2 ≠ 0`` on PLF (:mod:`platoon_design.safety.synthesis`).

Both agree on predecessor following (``H·tril(1) = I = diag(g)``). The derivative terms
follow the same rule (``h a_k`` for the velocity when the model has an acceleration state, as
in the derivative of the spacing error of Ploeg et al.'s CACC); ``J`` is the shift
``e_k e_{k+1}ᵀ``. With
``feedforward="predecessor"`` the follower adds ``u_{i−1}(t − d)`` (``u_0 = w``) to its input,
with ``"leader"`` it adds ``w(t − d)``; ``d = delay_steps`` delays the communicated
quantities: the feed-forward signal, and the leader's state received by a pinned follower
``i ≥ 2``, which it predicts over the delay with the model: ``prediction="model"``
(what :func:`~platoon_design.simulate` does), ``x̂_0(t) = A^d x_0(t − d)``, so
``x̂_0 − x_0 = −Σ_{k=1..d} A^{k−1} B w(t − k)``; ``prediction="held"`` (with the leader's
received input held over the delay, the safety analyses' choice with the cumulative policy),
``x̂_0(t) = A^d x_0(t − d) + Σ_{k=1..d} A^{k−1} B w(t − d)``, so
``x̂_0 − x_0 = Σ_{k=1..d−1} A^{k−1} B (w(t − d) − w(t − k))``: exact for ``d = 1`` and for a
constant ``w``, so a constant leader acceleration leaves no spacing error. Relative positions
and speeds of the other neighbours are measured on board, without delay.
Every matrix is built with Kronecker products (no loop over vehicles).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ModelError, NotSupportedError

__all__ = ["ErrorSystem", "build_error_system"]

FEEDFORWARD = ("none", "predecessor", "leader")
SPACING = ("cumulative", "own")


@dataclass(frozen=True, eq=False)
class ErrorSystem:
    """``X⁺ = A X + B w``, ``e = C X`` (spacing errors ``e_1..e_N``); ``n_vehicle`` states per
    follower come first (vehicle by vehicle), then the shared states (leader). ``u = Cu X + Du w``
    are the followers' inputs (when built by :func:`build_error_system`)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    n: int
    n_vehicle: int
    sampling_time: float
    Cu: np.ndarray | None = None
    Du: np.ndarray | None = None

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    def spectral_radius(self) -> float:
        """``ρ(A)``; block by block when ``A`` is block lower triangular (shared states first,
        then vehicle by vehicle: a predecessor-following string), whose spectrum is that of
        its diagonal blocks. A dense eigensolver on such an ``A`` sees a defective eigenvalue
        of multiplicity ``N`` and errs by ``ε^(1/N)`` (ρ = 1.12 for a loop whose every block
        has ρ = 0.85 at ``N = 100``)."""
        A = self.A
        m = A.shape[0]
        if m == 0:
            return 0.0
        n, nv = self.n, self.n_vehicle
        k = n * nv
        blk = np.arange(m) // max(nv, 1)
        blk[k:] = -1  # the shared states (leader) come first in the block order
        if k and not np.any(A[blk[:, None] < blk[None, :]]):
            V = A[:k, :k].reshape(n, nv, n, nv)[np.arange(n), :, np.arange(n), :]
            r = float(np.abs(np.linalg.eigvals(V)).max())
            if m > k:
                r = max(r, float(np.abs(np.linalg.eigvals(A[k:, k:])).max()))
            return r
        return float(np.abs(np.linalg.eigvals(A)).max())

    def truncated(self, k: int) -> ErrorSystem:
        """The first ``k`` followers (exact for a lower-triangular topology: vehicle ``i``
        listens only to vehicles ahead of it), outputs ``e_1..e_k``."""
        nv = self.n_vehicle
        keep = np.r_[np.arange(k * nv), np.arange(self.n * nv, self.A.shape[0])]
        return ErrorSystem(
            self.A[np.ix_(keep, keep)],
            self.B[keep],
            self.C[:k][:, keep],
            k,
            nv,
            self.sampling_time,
            None if self.Cu is None else self.Cu[:k][:, keep],
            None if self.Du is None else self.Du[:k],
        )


def _leader_part(A: np.ndarray, B: np.ndarray, rows: np.ndarray):
    """Observable part of ``(rows, A)``: ``(A_r, B_r, R_r)`` with ``ζ = Q x_0``, ``rows·x_0 =
    R_r ζ`` (``Q`` an orthonormal basis of the row space of the observability matrix)."""
    n = A.shape[0]
    scale = max(1.0, float(np.abs(A).max()))
    if np.abs(rows).max() <= 1e-14 * scale:
        return np.zeros((0, 0)), np.zeros((0, B.shape[1])), np.zeros((rows.shape[0], 0))
    blocks = [rows]
    for _ in range(n - 1):
        blocks.append(blocks[-1] @ A)
    O = np.vstack(blocks)
    _, s, Vt = np.linalg.svd(O)
    r = int(np.sum(s > 1e-10 * s[0]))
    Q = Vt[:r]
    return Q @ A @ Q.T, Q @ B, rows @ Q.T


def build_error_system(
    H: np.ndarray,
    A: np.ndarray,
    B: np.ndarray,
    K: np.ndarray,
    sampling_time: float,
    *,
    headway: float = 0.0,
    feedforward: str = "none",
    delay_steps: int = 0,
    filtered: bool = False,
    spacing: str = "own",
    prediction: str = "model",
) -> ErrorSystem:
    """The error system of the string (module docstring) as dense matrices.

    Parameters
    ----------
    H : ndarray, shape (N, N)
        ``L + D`` of the topology (directed or not).
    A, B : ndarray
        The vehicle model (``B`` one column).
    K : ndarray, shape (1, n)
        The gain of ``u_i = K q̂_i``.
    sampling_time : float
    headway : float
        Time headway ``h`` (s).
    feedforward : {"none", "predecessor", "leader"}
    delay_steps : int
        Delay of the communicated feed-forward signal (steps).
    filtered : bool
        Ploeg's CACC form: the input is the state of ``h u̇ = −u + K q̂ + ff`` (exact ZOH,
        ``u⁺ = a u + (1 − a)(K q̂ + ff)``, ``a = e^{−T/h}``); needs ``h > 0``.
    spacing : {"own", "cumulative"}, default "own"
        The desired gap to a non-adjacent neighbour (module docstring); the default is what
        :func:`~platoon_design.simulate` implements (the safety analyses pass "cumulative").
    prediction : {"model", "held"}, default "model"
        How a pinned follower predicts the delayed leader: ``x̂_0 = A^d x_0(t − d)`` (as
        :func:`~platoon_design.simulate`), or with the received input held (module docstring).
    """
    N = H.shape[0]
    n = A.shape[0]
    if B.shape[1] != 1:
        raise NotSupportedError(
            f"model has {B.shape[1]} inputs; string stability needs one input per vehicle "
            "(its acceleration command)"
        )
    if n < 2 or not np.allclose(A[:, 0], np.eye(n)[:, 0], rtol=0, atol=1e-12):
        raise ModelError(
            "model: state 0 must be a position that integrates (A e_1 = e_1) and state 1 a "
            "velocity for spacing errors"
        )
    K = np.asarray(K, dtype=float).reshape(1, n)
    h = float(headway)
    d = int(delay_steps)
    In = np.eye(n)
    e1, e2 = In[0], In[1]
    idx = np.arange(1, N + 1, dtype=float)
    S = np.eye(N, k=-1)
    # g_i = Σ_j a_ij (i − j) + d_i i = (H idx)_i (a_ij = −H_ij, d_i = Σ_j H_ij)
    g = H @ idx
    # u = Kq δ + ff (or the state of the filter h u̇ = −u + K q̂ + ff)
    J = np.eye(n, k=1)  # state k+1 is the derivative of state k (p, v, a)
    if spacing not in SPACING:
        raise ValueError(f"spacing must be one of {SPACING}, got {spacing!r}")
    if prediction not in ("model", "held"):
        raise ValueError(f"prediction must be 'model' or 'held', got {prediction!r}")
    # the headway terms: h Σ_k W_ik (J δ_k); "cumulative": W = H·tril(1) (the desired position
    # of j is the sum of the gaps r + h v_k, k ≤ j), "own": W = diag(g) ((i − j) h v_i)
    W = H @ np.tril(np.ones((N, N))) if spacing == "cumulative" else np.diag(g)
    Kq = -np.kron(H, K) - h * np.kron(W, K @ J)  # (N, N n)
    # the leader enters through v_0⁺ − v_0 (row c) and, in the derivative terms of the
    # spacing policy, through K J' x_0 (J' = J without its position row: a_0 for the lag model)
    Jp = J.copy()
    Jp[0] = 0.0
    Ar, Br, Rr = _leader_part(A, B, np.vstack([(A - In)[1], K @ Jp]))
    cr, kr = Rr[0], Rr[1]
    r = Ar.shape[0]
    bv = float(B[1, 0])
    f = 1 if filtered else 0
    dz = d if feedforward == "predecessor" else 0
    # pins of followers i >= 2 are communicated (the leader is not their predecessor)
    pins = H.sum(axis=1)
    comm = pins * (idx >= 2)
    comm[np.abs(comm) <= 1e-15] = 0.0
    dl = d if (feedforward == "leader" or np.any(comm != 0.0)) else 0
    # blocks: δ (N n) | u (N f) | Z (N dz) | L (dl) | ζ (r)
    o_u = N * n
    o_z = o_u + N * f
    o_l = o_z + N * dz
    o_r = o_l + dl
    nx = o_r + r
    Af = np.zeros((nx, nx))
    Bf = np.zeros((nx, 1))
    sl_d = slice(0, o_u)
    Kx = np.zeros((N, nx))  # K q̂ = Kx X
    Kx[:, sl_d] = Kq
    if r and h != 0.0:
        Kx[:, o_r:] -= h * np.outer(g, kr)
    eye_N = np.eye(N)
    first = eye_N[0]
    # ff = F_x X + F_w w, except the algebraic predecessor loop (unfiltered, d = 0)
    F_x = np.zeros((N, nx))
    F_w = np.zeros(N)
    U_x = np.zeros((N, nx))
    U_w = np.zeros(N)
    if filtered:
        U_x[:, o_u:o_z] = eye_N
    if dl:
        # the leader's line L_k = w(t − k), k = 1..d
        Af[o_l:o_r, o_l:o_r] = np.eye(d, k=-1)
        Bf[o_l, 0] = 1.0
        if np.any(comm != 0.0):
            # a communicated pin uses the leader's state predicted over the delay with its
            # received input held, x̂_0(t) = A^d x_0(t − d) + Σ_k A^{k−1} B w(t − d), so
            # x̂_0 − x_0 = Σ_{k<d} A^{k−1} B (w(t − d) − w(t − k)) (exact for a constant w)
            pw = [B[:, 0]]
            for _ in range(d - 1):
                pw.append(A @ pw[-1])
            coef = -np.array(pw)
            if prediction == "held":
                coef[-1] = np.sum(pw[:-1], axis=0) if d > 1 else 0.0
            Kx[:, o_l:o_r] += np.outer(comm, K[0] @ coef.T)
    if feedforward == "leader":
        if d == 0:
            F_w[:] = 1.0
        else:
            F_x[:, o_l + d - 1] = 1.0
    elif feedforward == "predecessor" and d > 0:
        last = np.zeros((1, d))
        last[0, -1] = 1.0
        F_x[:, o_z:o_l] = np.kron(eye_N, last)
    if not filtered:
        if feedforward == "predecessor" and d == 0:
            # u = Kx X + S u + e_1 w  →  u = (I − S)⁻¹ (Kx X + e_1 w)
            Linv = np.tril(np.ones((N, N)))
            U_x, U_w = Linv @ Kx, Linv[:, 0].copy()
        else:
            U_x, U_w = Kx + F_x, F_w.copy()
    else:
        if feedforward == "predecessor" and d == 0:
            F_x = S @ U_x
            F_w = first.copy()
        a_f = math.exp(-sampling_time / h)
        Af[o_u:o_z, :] += (1.0 - a_f) * (Kx + F_x)
        Af[o_u:o_z, o_u:o_z] += a_f * eye_N
        Bf[o_u:o_z, 0] += (1.0 - a_f) * F_w
    if feedforward == "predecessor" and d > 0:
        # vehicle i's line Z_i = [z_1 .. z_d]: z_1⁺ = u_{i−1} (u_0 = w), z_k⁺ = z_{k−1}
        col = np.zeros((d, 1))
        col[0, 0] = 1.0
        put = np.kron(eye_N, col)  # (N d, N)
        Af[o_z:o_l, o_z:o_l] += np.kron(eye_N, np.eye(d, k=-1))
        Af[o_z:o_l, :] += put @ (S @ U_x)
        Bf[o_z:o_l, 0] += put @ (S @ U_w + first)
    # δ⁺ = (I ⊗ A) δ + (I ⊗ B) u − (1 ⊗ B) w + h i (c_r ζ + b_v w) e_1
    IB = np.kron(eye_N, B)
    Af[sl_d, sl_d] += np.kron(eye_N, A)
    Af[sl_d, :] += IB @ U_x
    Bf[sl_d, 0] += IB @ U_w - np.kron(np.ones(N), B[:, 0])
    if h != 0.0:
        ie1 = np.kron(idx, e1)
        Bf[sl_d, 0] += h * bv * ie1
        if r:
            Af[sl_d, o_r:] += h * np.outer(ie1, cr)
    if r:
        Af[o_r:, o_r:] = Ar
        Bf[o_r:, :] = Br
    # e = ((S − I) ⊗ e_1ᵀ − h I ⊗ e_2ᵀ) δ
    C = np.zeros((N, nx))
    C[:, sl_d] = np.kron(S - eye_N, e1[None, :]) - h * np.kron(eye_N, e2[None, :])
    # each vehicle's states (δ_i, u_i, Z_i) contiguous, then the shared ones (L, ζ)
    rows = np.arange(N)[:, None]
    order = np.concatenate(
        [
            rows * n + np.arange(n)[None, :],
            o_u + rows * f + np.arange(f)[None, :],
            o_z + rows * dz + np.arange(dz)[None, :],
        ],
        axis=1,
    ).ravel()
    order = np.r_[order, np.arange(o_l, nx)]
    Af = Af[np.ix_(order, order)]
    Bf = Bf[order]
    C = C[:, order]
    nv = n + f + dz
    return ErrorSystem(
        Af, Bf, C, N, nv, float(sampling_time), U_x[:, order], np.asarray(U_w, dtype=float)
    )
