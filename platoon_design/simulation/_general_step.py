"""The step of :func:`platoon_design.simulation.general.simulate_general` for any ``(A, B)``.

One follower state ``δ_i`` and trigger error ``e_i = δ̂_i − δ_i`` per row (``(N, n)`` arrays),
the predictor hold and ``u_i = K_i q̂_i`` every step, per-vehicle models stacked; the step
protocol of :class:`~._drive.StepRun`. Conventions as in :mod:`.general`.
"""

from __future__ import annotations

import math

import numpy as np

from .triggers import DynamicTrigger, PeriodicTrigger, _per_vehicle


class _GeneralStepper:
    """The step of :func:`simulate` for any ``(A, B)``: ``δ`` and ``e = δ̂ − δ`` as ``(N, n)``
    arrays, the predictor hold and ``u_i = K_i q̂_i`` every step (the module docstring). It has
    the step protocol of :class:`~._drive.StepRun` (one scenario, masks ``(N, 1)``).
    With ``vehicles`` (a :class:`~.fleet.Fleet`) each follower has its own ``(A_i, B_i)``
    (stacked ``(N, n, n)``, ``(N, n, m)``) and the leader the fleet's ``(A_0, B_0)``."""

    def __init__(self, plan, delta0: np.ndarray, Kg: np.ndarray, x_lead=None, *, vehicles=None):
        n, trig = plan.n, plan.trigger
        self.A, self.B, self.K, self.Kg = plan.model.A, plan.model.B, plan.K, Kg
        self.fleet = vehicles is not None
        if self.fleet:  # per-vehicle models: the leader's (A_0, B_0), the followers' stacked
            self.A, self.B = vehicles.leader.A, vehicles.leader.B
            self.Af, self.Bf = vehicles.follower_matrices()
            self.dA = self.Af - self.A[None]  # (A_i − A_0): how the leader's state enters δ_i
        self.D, self.E = delta0, np.zeros_like(delta0)
        # leader manoeuvre, time headway, feed-forward (issue 21); off: the operations of
        # the constant-speed, constant-distance loop, unchanged
        self.acc, self.h, self.ff = plan.leader_acc, plan.headway, plan.feedforward
        nx = delta0.shape[1]
        self.x_lead = np.zeros(nx) if x_lead is None else np.array(x_lead, dtype=float)
        self._g: dict[int, np.ndarray] = {}
        # communication delay and Ploeg's filter (the error system of platoon_design.safety):
        # histories u(t−1..t−d), w(t−1..t−d) (row k−1 holds t−k), zero before the start
        self.dly, self.filtered = plan.delay_steps, plan.filtered
        if self.dly:
            self._u_hist = np.zeros((self.dly, n))
            self._w_hist = np.zeros(self.dly)
            pw = [self.B[:, 0]]
            for _ in range(self.dly - 1):
                pw.append(self.A @ pw[-1])
            self._pw = np.array(pw)  # A^{k−1} B, k = 1..d
        if self.filtered:
            self._a = math.exp(-plan.model.sampling_time / self.h)
            self._uf = np.zeros(n)
        self.periodic = isinstance(trig, PeriodicTrigger)
        self.dynamic = isinstance(trig, DynamicTrigger)
        self.sigma = None if self.periodic else _per_vehicle(trig.sigma, n)[:, 0]
        if self.dynamic:
            self.rho, self.vartheta, self.theta = (
                _per_vehicle(p, n)[:, 0] for p in (trig.rho, trig.vartheta, trig.theta)
            )
            self._mu = _per_vehicle(trig.mu0, n)[:, 0]
        self._no = np.zeros((n, 1), dtype=bool)
        self.U = np.zeros((n, self.B.shape[1]))
        self.lag = np.zeros(1, dtype=np.int64)  # Δ* (every_step control only: 0)
        self.acc_ff = self.ff == "predecessor_acceleration"
        if self.acc_ff:  # a_{i−1}(t−1..t−d), row k−1 holds t−k; zero before the start
            self._a_hist = np.zeros((max(self.dly, 1), n))

    @property
    def mu(self) -> np.ndarray:
        """``μ`` as ``(N, 1)``."""
        return self._mu[:, None]

    def write_state(self, out: np.ndarray) -> None:
        """Write ``δ`` ``(N, n)`` into ``out``."""
        out[...] = self.D

    def step(self, t: int, H, forced: bool, attacked, stop_t):
        """Advance one step; returns the broadcast mask ``S`` and the affected mask ``(N, 1)``."""
        S, HX, nq, ne = self._decide(H, forced)
        if self.dynamic:
            self._mu = (1.0 - self.rho) * self._mu + self.vartheta * (self.sigma * nq - ne)
        att = self._no if attacked is None else attacked
        U = -np.where(att, HX @ self.Kg.T, HX @ self.K.T)  # u_i = K_i q̂_i, q̂ = −HX
        w = 0.0 if self.acc is None else float(self.acc[t])
        if self.acc_ff:
            U = U + self._acceleration_feedforward(w)[:, None]
        elif self.dly or self.filtered:
            U = self._delayed_input(U[:, 0], w)[:, None]
        elif self.ff != "none":  # the received acceleration: u_i += u_{i−1} (u_0 = w) or w
            if self.ff == "predecessor":
                U = np.cumsum(U, axis=0)
            U = U + w
        self.U = U  # the applied inputs (N, m), read by StepRun.u
        if self.fleet:  # δ_i⁺ = A_i δ_i + B_i u_i + (A_i − A_0) x_0 − B_0 w, e⁺ = A_i e − B_i u
            BU = np.einsum("nij,nj->ni", self.Bf, U)
            lead = np.einsum("nij,j->ni", self.dA, self.x_lead)
            self.D = np.einsum("nij,nj->ni", self.Af, self.D) + BU + lead
            self.E = np.einsum("nij,nj->ni", self.Af, self.E) - BU
            Bw = self.B[:, 0] * w
            self.D -= Bw
            self.x_lead = self.A @ self.x_lead + Bw
            return S[:, None], att
        BU = U @ self.B.T
        self.D = self.D @ self.A.T + BU
        self.E = self.E @ self.A.T - BU
        if self.acc is not None:  # δ⁺ = Aδ + B(u − w), x_0⁺ = A x_0 + B w
            Bw = self.B[:, 0] * w
            self.D -= Bw
            self.x_lead = self.A @ self.x_lead + Bw
        elif self.h:
            self.x_lead = self.A @ self.x_lead
        return S[:, None], att

    def replace_state(self, delta: np.ndarray, x_lead=None) -> None:
        """Replace the propagated ``δ`` by a plant's (the estimates ``δ̂ = δ + e`` stay those
        of the hold, so ``e`` absorbs the difference); ``x_lead``: the plant's leader state."""
        self.E = self.E + self.D - delta
        self.D = np.array(delta, dtype=float)
        if x_lead is not None:
            self.x_lead = np.array(x_lead, dtype=float)

    def _acceleration_feedforward(self, w: float) -> np.ndarray:
        """``a_{i−1}(t − d)`` ``(N,)``: the predecessors' acceleration states (state 2 of
        ``x_{i−1} = δ_{i−1} + x_0 + d_{i−1}``, the offsets 0 there; ``a_0`` the leader's),
        delayed by ``d`` steps (zero before the start); updates the histories (also the
        leader's input, for the delayed pinned term of :meth:`_hx`)."""
        a0 = self.x_lead[2]
        now = np.concatenate([[a0], self.D[:-1, 2] + a0])  # a_{i−1}(t), i = 1..N
        d = self.dly
        if d == 0:
            return now
        out = self._a_hist[d - 1].copy()
        self._a_hist = np.roll(self._a_hist, 1, axis=0)
        self._a_hist[0] = now
        self._w_hist = np.roll(self._w_hist, 1)
        self._w_hist[0] = w
        return out

    def _delayed_input(self, base: np.ndarray, w: float) -> np.ndarray:
        """The applied inputs ``(N,)`` with the delayed feed-forward and the filter, from
        ``K q̂`` (``base``) and the leader's input ``w(t)``; updates the histories."""
        d = self.dly
        w_d = w if d == 0 else self._w_hist[d - 1]  # w(t − d)
        if self.ff == "leader":
            ffv = np.full_like(base, w_d)
        elif self.ff == "predecessor" and d > 0:  # u_{i−1}(t − d), u_0 = w
            ffv = np.concatenate([[w_d], self._u_hist[d - 1][:-1]])
        elif self.ff == "predecessor" and self.filtered:  # the predecessor's filter state
            ffv = np.concatenate([[w], self._uf[:-1]])
        else:
            ffv = np.zeros_like(base)
        if self.filtered:  # u is the state of h u' = −u + K q̂ + ff (exact ZOH)
            u = self._uf.copy()
            self._uf = self._a * self._uf + (1.0 - self._a) * (base + ffv)
        elif self.ff == "predecessor" and d == 0:
            u = np.cumsum(base) + w
        else:
            u = base + ffv
        if d:
            self._u_hist = np.roll(self._u_hist, 1, axis=0)
            self._u_hist[0] = u
            self._w_hist = np.roll(self._w_hist, 1)
            self._w_hist[0] = w
        return u

    def _hx(self, H, X: np.ndarray) -> np.ndarray:
        """``HX`` (so ``q̂ = −HX``) with the time headway: ``+ h g_i (Ĵ x̂_i)`` with
        ``g = H·[1..N]`` and ``(Ĵx)_k = x_{k+1}`` (velocity into the position row, the
        acceleration into the velocity row), ``x̂_i = x_0 + d_i + δ̂_i``."""
        HX = H @ X
        if not self.h and not self.dly:
            return HX
        key = id(H)
        if key not in self._g:
            n = X.shape[0]
            idx = np.arange(1.0, n + 1.0)
            g = np.asarray(H @ idx).reshape(-1, 1)
            # pins of followers i ≥ 2 are communicated: delayed by d steps, and predicted
            comm = np.asarray(H @ np.ones(n)).reshape(-1, 1) * (idx >= 2)[:, None]
            comm[np.abs(comm) <= 1e-15] = 0.0
            self._g[key] = (g, comm)
        g, comm = self._g[key]
        if self.h:
            shifted = np.zeros_like(X)
            shifted[:, :-1] = X[:, 1:] + self.x_lead[None, 1:]
            HX = HX + self.h * g * shifted
        if self.dly:  # x̂_0 − x_0 = −Σ_k A^{k−1} B w(t − k) in the pinned term of q̂
            HX = HX + comm * (self._w_hist @ self._pw)[None, :]
        return HX

    def _violated(self, ne, nq):
        tmp = self.sigma * nq
        if self.dynamic:
            return self.theta * (ne - tmp) > self._mu
        return ne >= tmp

    def _decide(self, H, forced: bool):
        """The broadcast set ``S`` (forced, or the consistent decision of :func:`simulate`) and
        ``HX``, ``‖q̂_i‖²``, ``‖e_i‖²`` of the estimates in force."""
        D, E = self.D, self.E
        if self.periodic or forced:
            E[:] = 0.0
            HX = self._hx(H, D)
            return np.ones(D.shape[0], dtype=bool), HX, np.sum(HX * HX, axis=1), np.zeros(len(D))
        ne = np.sum(E * E, axis=1)
        HX = self._hx(H, D + E)
        nq = np.sum(HX * HX, axis=1)
        S = self._violated(ne, nq)
        new = S
        while new.any():
            E[S] = 0.0
            ne[S] = 0.0
            HX = self._hx(H, D + E)
            nq = np.sum(HX * HX, axis=1)
            new = self._violated(ne, nq) & ~S
            S = S | new
        return S, HX, nq, ne
