"""The one step of the event-triggered platoon: :class:`_Stepper` (numpy, any number of scenarios).

Used by :mod:`.engine` (one scenario, through :class:`~._drive.StepRun`) and :mod:`.batch`
(many scenarios at once); the compiled kernels (:mod:`._kernel_jit`) run the same operations in
the same order. Conventions as in :mod:`.engine`: followers in rows, scenarios in columns,
``δ`` and the estimate error ``e = δ̂ − δ`` split into position and velocity arrays.
"""

from __future__ import annotations

import numpy as np

from ..topology import Topology
from ._plan import _Plan
from .triggers import DynamicTrigger, PeriodicTrigger

#: Largest N for which H is applied as a dense matrix (above: sparse CSR).
_DENSE_MAX = 256


def _h_operator(topology: Topology):
    return topology.H if topology.n <= _DENSE_MAX else topology.H_sparse


# ---------------------------------------------------------------------------- the step
class _Stepper:
    """State arrays of shape ``(N, B)`` (vehicles × scenarios) and the one step function.

    The state is ``δ`` (``Dp``, ``Dv``: position and velocity components, separate contiguous
    arrays) and the estimate error ``e = δ̂ − δ`` (``Ep``, ``Ev``); the estimate in force is
    ``δ̂ = δ + e``. A broadcast sets ``e_i = 0`` by multiplying with a 0/1 mask, which is exact
    and branch-free. Between broadcasts ``e⁺ = Ae − Bu`` (predictor) or
    ``e⁺ = e + δ − Δx_0 − δ⁺`` (zoh), the recursions of ``x̂ − x`` under the two holds.
    The order of operations is stated in :func:`simulate`.
    """

    def __init__(self, plan: _Plan, delta0: np.ndarray, v0: np.ndarray):
        # delta0: (B, N, 2) tracking errors; v0: (B,) leader velocities
        n, b = plan.n, delta0.shape[0]
        self.plan, self.n, self.b = plan, n, b
        self.T = plan.model.sampling_time
        self.kp, self.kv, self.kvg = plan.kp, plan.kv, plan.kv_attacked
        self.Dp = np.ascontiguousarray(delta0[:, :, 0].T)
        self.Dv = np.ascontiguousarray(delta0[:, :, 1].T)
        self.Ep = np.zeros((n, b))
        self.Ev = np.zeros((n, b))
        self.U = np.zeros((n, b))
        self.aff = np.zeros((n, b), dtype=bool)
        self.latched_stop = np.zeros((n, b), dtype=np.int64)
        self.lag = np.zeros(b, dtype=np.int64)  # Δ* in steps, per scenario
        self.Tv0 = self.T * np.asarray(v0, dtype=float)[None, :]
        trig = plan.trigger
        self.periodic = isinstance(trig, PeriodicTrigger)
        self.dynamic = isinstance(trig, DynamicTrigger)
        if not self.periodic:
            self.sigma = _pv(trig.sigma, n)
        if self.dynamic:
            self.rho, self.vartheta = _pv(trig.rho, n), _pv(trig.vartheta, n)
            self.theta = _pv(trig.theta, n)
            self.mu = np.broadcast_to(_pv(trig.mu0, n), (n, b)).copy()
        self.held = plan.control == "held"
        self.predictor = plan.hold == "predictor"
        # work buffers, all (n, b) and contiguous
        self.Xp, self.Xv, self.HXp, self.HXv = (np.empty((n, b)) for _ in range(4))
        self.ne, self.nq, self._t, self._keep, self._u = (np.zeros((n, b)) for _ in range(5))
        self._all = np.ones((n, b), dtype=bool)
        self._no = np.zeros((n, b), dtype=bool)
        # leader manoeuvre, time headway, feed-forward (issue 21); None/0/"none" leave the
        # operations of the paper's setting untouched (bit-identical runs)
        self.acc = plan.leader_acc
        self.h = plan.headway
        self.ff = plan.feedforward
        self.v0 = np.array(np.asarray(v0, dtype=float)[None, :])  # (1, B), the leader's speed
        self._g: dict[int, np.ndarray] = {}
        self._now = 0

    @property
    def D(self) -> np.ndarray:
        """``δ`` as ``(N, 2, B)``."""
        return np.stack([self.Dp, self.Dv], axis=1)

    def _norms(self, H) -> None:
        """``HX = H(δ + e)`` (so ``q̂ = −HX``) and ``nq = ‖q̂_i‖²``, in place."""
        np.add(self.Dp, self.Ep, out=self.Xp)
        np.add(self.Dv, self.Ev, out=self.Xv)
        if isinstance(H, np.ndarray):
            np.matmul(H, self.Xp, out=self.HXp)
            np.matmul(H, self.Xv, out=self.HXv)
        else:
            self.HXp[...] = H @ self.Xp
            self.HXv[...] = H @ self.Xv
        if self.h:
            self.HXp += self._headway_term(H, self.Xv)
        np.multiply(self.HXp, self.HXp, out=self.nq)
        np.multiply(self.HXv, self.HXv, out=self._t)
        self.nq += self._t

    def _headway_term(self, H, Xv: np.ndarray, v0: np.ndarray | None = None) -> np.ndarray:
        """``h g_i (v_0 + δ̂_{i,v})`` with ``g = H·[1..N]``: what the time headway adds to
        ``(HX)_p`` (so ``q̂_p,i = Σ_j a_ij(p̂_j − p̂_i − (i − j)(d + h v̂_i)) + …``, the
        leader a neighbour at index 0; the module docstring of :mod:`.engine`)."""
        g = self._g.get(id(H))
        if g is None:
            g = self._g[id(H)] = np.asarray(H @ np.arange(1.0, self.n + 1.0)).reshape(-1, 1)
        return self.h * g * (Xv + (self.v0 if v0 is None else v0))

    def _violated(self) -> np.ndarray:
        """Where the rule is violated (a broadcast is needed), from ``ne``, ``nq`` and ``μ``."""
        tmp = np.multiply(self.sigma, self.nq, out=self._t)
        if self.dynamic:
            np.subtract(self.ne, tmp, out=tmp)
            tmp *= self.theta
            return tmp > self.mu
        return self.ne >= tmp

    def step(self, t: int, H, forced: bool, attacked: np.ndarray | None, stop_t: np.ndarray | None):
        """Advance one step; returns the broadcast mask ``S`` and the affected mask, ``(N, B)``."""
        self._now = t
        S = self._decide(H, forced)
        if self.dynamic:
            self.mu *= 1.0 - self.rho
            tmp = np.multiply(self.sigma, self.nq, out=self._t)
            tmp -= self.ne
            tmp *= self.vartheta
            self.mu += tmp
        self._control(t, S, attacked, stop_t)
        self._propagate()
        return S, self.aff

    def _decide(self, H, forced: bool) -> np.ndarray:
        """Broadcast set ``S`` of this step (steps 1–3 of the Notes of :func:`simulate`): reset
        the broadcasters' errors and leave ``HX``, ``nq``, ``ne`` of the estimates in force."""
        Ep, Ev, ne = self.Ep, self.Ev, self.ne
        if forced or self.periodic:
            Ep.fill(0.0)
            Ev.fill(0.0)
            ne.fill(0.0)
            self._norms(H)
            return self._all
        np.multiply(Ep, Ep, out=ne)
        np.multiply(Ev, Ev, out=self._t)
        ne += self._t
        self._norms(H)
        S = self._violated()
        if not S.any():
            return S
        # consistent decision: the quiet vehicles re-evaluate with the broadcasts in force
        keep = self._keep
        while True:
            quiet = ~S
            np.copyto(keep, quiet)
            Ep *= keep
            Ev *= keep
            ne *= keep
            self._norms(H)
            new = self._violated()
            new &= quiet
            if not new.any():
                return S
            S |= new
            cols = np.flatnonzero(new.any(axis=0))
            if 4 * cols.size <= self.b:  # few scenarios go on: only their columns
                self._rounds_on(H, S, cols)
                return S

    def _rounds_on(self, H, S: np.ndarray, cols: np.ndarray) -> None:
        """The remaining rounds of the consistent decision in the scenarios ``cols`` only (the
        others have no new violator: another round would leave them unchanged)."""
        Ep, Ev, ne = self.Ep[:, cols], self.Ev[:, cols], self.ne[:, cols]
        Dp, Dv, Sc = self.Dp[:, cols], self.Dv[:, cols], S[:, cols]
        mu = self.mu[:, cols] if self.dynamic else None
        while True:
            quiet = ~Sc
            Ep *= quiet
            Ev *= quiet
            ne *= quiet
            HXp, HXv = H @ (Dp + Ep), H @ (Dv + Ev)
            if self.h:
                HXp += self._headway_term(H, Dv + Ev, self.v0[:, cols])
            nq = np.multiply(HXp, HXp)
            nq += np.multiply(HXv, HXv)
            tmp = np.multiply(self.sigma, nq)
            if self.dynamic:
                np.subtract(ne, tmp, out=tmp)
                tmp *= self.theta
                new = tmp > mu
            else:
                new = ne >= tmp
            new &= quiet
            if not new.any():
                break
            Sc |= new
        self.Ep[:, cols], self.Ev[:, cols], self.ne[:, cols] = Ep, Ev, ne
        self.HXp[:, cols], self.HXv[:, cols], self.nq[:, cols] = HXp, HXv, nq
        S[:, cols] = Sc

    def _control(self, t: int, S, attacked, stop_t) -> None:
        """Inputs ``u_i = K_i q̂_i`` with ``q̂ = −HX`` (the attacked gain selected exactly), held
        between own broadcasts for ``control="held"``; the affected mask and Δ*."""
        u = self._u if self.held else self.U
        np.multiply(self.HXp, self.kp, out=u)
        if attacked is None:
            attacked = self._no
            np.multiply(self.HXv, self.kv, out=self._t)
        else:
            np.multiply(self.HXv, np.where(attacked, self.kvg, self.kv), out=self._t)
        u += self._t
        np.negative(u, out=u)
        if self.ff != "none":  # the received acceleration (issue 21), every step
            a0 = 0.0 if self.acc is None else float(self.acc[t])
            if self.ff == "predecessor":  # u_i += u_{i−1}, u_0 = a_0: a running sum
                np.cumsum(u, axis=0, out=u)
            u += a0
        if not self.held:
            self.aff = attacked
            return
        Sf = S.astype(float)
        self.U *= 1.0 - Sf
        u *= Sf
        self.U += u
        self.aff = (S & attacked) | (~S & self.aff)
        if stop_t is not None:
            self.latched_stop = np.where(S, stop_t[None, :], self.latched_stop)
            over = np.where(self.aff, t + 1 - self.latched_stop, 0).max(axis=0)
            np.maximum(self.lag, over, out=self.lag)

    def write_state(self, out: np.ndarray) -> None:
        """Write ``δ`` of the first scenario into ``out`` ``(N, 2)``."""
        out[:, 0] = self.Dp[:, 0]
        out[:, 1] = self.Dv[:, 0]

    def _propagate(self) -> None:
        """``δ⁺ = Aδ + Bu`` and the estimate errors by the hold rule."""
        Ep, Ev = self.Ep, self.Ev
        T, tmp = self.T, self._t
        if self.predictor:  # e⁺ = A e − B u
            np.multiply(Ev, T, out=tmp)
            Ep += tmp
        else:  # e⁺_p = e_p − T(v_0 + δ_v)
            np.multiply(self.Dv, T, out=tmp)
            Ep -= tmp
            Ep -= self.Tv0
        np.multiply(self.Dv, T, out=tmp)
        self.Dp += tmp
        np.multiply(self.U, T, out=tmp)
        Ev -= tmp
        self.Dv += tmp
        if self.acc is not None:  # the leader accelerates: δ_v⁺ = δ_v + T(u − a_0), v_0⁺
            a0T = T * float(self.acc[self._now])
            self.Dv -= a0T
            self.v0 += a0T
            if not self.predictor:
                self.Tv0 = T * self.v0


def _pv(value, n: int) -> np.ndarray:
    """Scalar or per-follower parameter → ``(n, 1)`` column (broadcasts over scenarios)."""
    return np.broadcast_to(np.asarray(value, dtype=float), (n,)).reshape(n, 1).copy()
