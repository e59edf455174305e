"""A plain per-vehicle Python loop of the same semantics, for cross-checks and as a speed baseline.

Written directly from the paper's equations in absolute coordinates — broadcast states
``x̂_i``, offsets ``d_i``, the leader's true state, eqs. (1)–(6), (20), (21), (56)–(57) — with
explicit loops over vehicles and neighbours and Python floats, independently of the
vectorised engine (which works in error coordinates). It follows the order of operations
of :mod:`platoon_design.simulation.engine` and is slow on purpose: never use it in a hot path.
"""

from __future__ import annotations

import numpy as np

from ..topology import Topology
from .triggers import DynamicTrigger, PeriodicTrigger

__all__ = ["simulate_reference"]


def _neighbours(topology: Topology) -> list[list[tuple[int, float]]]:
    nb: list[list[tuple[int, float]]] = [[] for _ in range(topology.n + 1)]
    for (i, j), w in zip(topology.links, topology.weights, strict=True):
        nb[j].append((i, w))  # j receives from i (an arc i → j, or one side of a link)
        if not topology.directed:
            nb[i].append((j, w))
    return nb


class _Platoon:
    """The platoon of :func:`simulate_reference` in absolute coordinates, as Python floats.

    ``x[i]`` the true state ``[p_i, v_i]`` (``x[0]`` the leader), ``xh[i]`` the broadcast
    estimate ``x̂_i`` (index 0 unused: receivers use the leader's true state), ``mu[i]`` the
    dynamic variable, ``nb[i]`` the neighbours ``(j, a_ij)`` of the topology in force, ``d[i]``
    the position offset ``−i·d``. Each method is one equation of the order of operations.
    """

    def __init__(self, topology, K, x0, trigger, T, spacing, targets, kv_attacked, hold, control):
        n = self.n = topology.n
        self.h, self.ff = 0.0, "none"  # time headway, feed-forward (set by the caller)
        self.kp, self.kv = float(np.ravel(K)[0]), float(np.ravel(K)[1])
        self.kv_attacked, self.T, self.hold, self.control = kv_attacked, T, hold, control
        self.x = [[float(a), float(b)] for a, b in np.asarray(x0, dtype=float)]
        self.d = [-spacing * i for i in range(n + 1)]  # position offsets, d_0 = 0
        self.tg = set(range(1, n + 1)) if targets is None else set(targets)
        self.trigger = trigger
        self.periodic = isinstance(trigger, PeriodicTrigger)
        self.dynamic = isinstance(trigger, DynamicTrigger)
        self.mu = [0.0] + (
            [self.par("mu0", i) for i in range(1, n + 1)] if self.dynamic else [0.0] * n
        )
        self.xh = [list(r) for r in self.x]
        self.u_held = [0.0] * (n + 1)
        self.aff = [False] * (n + 1)
        self.nb = _neighbours(topology)

    def par(self, name: str, i: int) -> float:
        """Parameter ``name`` of the rule for follower ``i`` (scalar or one per follower)."""
        v = np.asarray(getattr(self.trigger, name), dtype=float)
        return float(v) if v.ndim == 0 else float(v[i - 1])

    def qhat(self, i: int) -> tuple[float, float]:
        """(4): ``q̂_i = Σ_j a_ij((x̂_j − d_j) − (x̂_i − d_i))``, the leader's true state for j = 0."""
        x, xh, d = self.x, self.xh, self.d
        qp = qv = 0.0
        for j, w in self.nb[i]:
            # the time headway: the desired gap to j grows by (i − j) h v̂_i
            extra = (i - j) * self.h * xh[i][1]
            if j == 0:
                qp += w * (x[0][0] - (xh[i][0] - d[i]) - extra)
                qv += w * (x[0][1] - xh[i][1])
            else:
                qp += w * ((xh[j][0] - d[j]) - (xh[i][0] - d[i]) - extra)
                qv += w * (xh[j][1] - xh[i][1])
        return qp, qv

    def violated(self, i: int) -> bool:
        """The rule of follower ``i``: static (6) ``‖e_i‖² ≥ σ‖q̂_i‖²``, dynamic (56)
        ``θ(‖e_i‖² − σ‖q̂_i‖²) > μ_i``."""
        xh, x = self.xh[i], self.x[i]
        ep, ev = xh[0] - x[0], xh[1] - x[1]
        ne = ep * ep + ev * ev
        qp, qv = self.qhat(i)
        nq = qp * qp + qv * qv
        s = self.par("sigma", i)
        if self.dynamic:
            return self.par("theta", i) * (ne - s * nq) > self.mu[i]
        return ne >= s * nq

    def decide(self, forced: bool) -> list[bool]:
        """The broadcast set (index 0 unused): everyone when forced or periodic, else the
        consistent decision (violators broadcast, the others re-evaluate); ``x̂_i = x_i`` for
        the broadcasters."""
        n = self.n
        S = [False] * (n + 1)
        if forced or self.periodic:
            S = [False] + [True] * n
        else:
            first = [i for i in range(1, n + 1) if self.violated(i)]
            for i in first:
                S[i] = True
            while first:
                for i in first:
                    self.xh[i] = list(self.x[i])
                first = [i for i in range(1, n + 1) if not S[i] and self.violated(i)]
                for i in first:
                    S[i] = True
        for i in range(1, n + 1):
            if S[i]:
                self.xh[i] = list(self.x[i])
        return S

    def inputs(self, S: list[bool], active: bool, a0: float = 0.0) -> list[float]:
        """(3)/(20): ``u_i = k_p q̂_p,i + k_v,i q̂_v,i`` with the attacked ``k_v`` on the targets
        while the attack is active, held between own broadcasts for ``control="held"`` (the
        affected flags with it); the dynamic variable by (57) with the same values."""
        u, u_held, aff = [a0] + [0.0] * self.n, self.u_held, self.aff
        kp, kv, kv_attacked, held = self.kp, self.kv, self.kv_attacked, self.control == "held"
        new_mu = list(self.mu)
        for i in range(1, self.n + 1):
            qp, qv = self.qhat(i)
            attacked = active and i in self.tg
            gain_v = kv_attacked if attacked else kv
            ui = kp * qp + gain_v * qv
            if held:
                if S[i]:
                    u_held[i] = ui
                    aff[i] = attacked
                u[i] = u_held[i]
            else:
                u[i] = ui
                aff[i] = attacked
            if self.dynamic:
                new_mu[i] = self.mu_next(i, qp, qv)
        self.mu = new_mu
        for i in range(1, self.n + 1):  # the received acceleration, front to back
            if self.ff == "leader":
                u[i] += u[0]
            elif self.ff == "predecessor":
                u[i] += u[i - 1]
        return u

    def mu_next(self, i: int, qp: float, qv: float) -> float:
        """(57): ``μ_i⁺ = (1 − ρ)μ_i + ϑ(σ‖q̂_i‖² − ‖e_i‖²)``."""
        ep, ev = self.xh[i][0] - self.x[i][0], self.xh[i][1] - self.x[i][1]
        return (1 - self.par("rho", i)) * self.mu[i] + self.par("vartheta", i) * (
            self.par("sigma", i) * (qp * qp + qv * qv) - (ep * ep + ev * ev)
        )

    def propagate(self, u: list[float]) -> None:
        """(1): ``x⁺ = A x + B u`` (the leader with ``u_0 = a_0``); the estimates by the hold."""
        T, x, xh, predictor = self.T, self.x, self.xh, self.hold == "predictor"
        for i in range(self.n + 1):
            p, v = x[i]
            x[i] = [p + T * v, v + T * u[i]]
            if predictor and i > 0:
                xh[i] = [xh[i][0] + T * xh[i][1], xh[i][1]]


def simulate_reference(
    topology: Topology,
    K,
    x0,
    *,
    trigger,
    steps: int,
    T: float = 0.2,
    spacing: float = 20.0,
    attack_mask=None,
    targets=None,
    kv_attacked: float = 3.25,
    switches=(),
    hold: str = "predictor",
    control: str = "every_step",
    leader_acc=None,
    headway: float = 0.0,
    feedforward: str = "none",
) -> dict:
    """Simulate with Python loops.

    The independent oracle: the loop below reads top to bottom as the order of operations it
    checks, each step of it one method of :class:`_Platoon` (one equation each); nothing is
    shared with the engine.

    Returns a dict with ``states`` (steps+1, N+1, 2), ``triggers``, ``mu`` and ``affected``.

    ``switches`` is a sequence of ``(at_step, Topology)``; ``targets`` a sequence of follower
    labels (default all); ``attack_mask`` a boolean sequence of length ``steps``;
    ``leader_acc`` the leader's acceleration per step (default 0); ``headway`` the time
    headway ``h`` (desired gap ``d + h v̂_i`` per vehicle ahead); ``feedforward`` adds the
    leader's (``"leader"``) or the predecessor's (``"predecessor"``) input to ``u_i``.
    """
    p = _Platoon(topology, K, x0, trigger, T, spacing, targets, kv_attacked, hold, control)
    p.h, p.ff = float(headway), feedforward
    switch_at = {int(s): topo for s, topo in switches}
    out_states = [[list(r) for r in p.x]]
    out_trig, out_mu, out_aff = [], [p.mu[1:]], []
    for t in range(steps):
        if t in switch_at:
            p.nb = _neighbours(switch_at[t])
        S = p.decide(forced=t == 0 or t in switch_at)
        a0 = 0.0 if leader_acc is None else float(leader_acc[t])
        u = p.inputs(S, attack_mask is not None and bool(attack_mask[t]), a0)
        out_trig.append(S[1:])
        out_aff.append(p.aff[1:])
        p.propagate(u)
        out_states.append([list(r) for r in p.x])
        out_mu.append(p.mu[1:])
    return {
        "states": np.array(out_states),
        "triggers": np.array(out_trig, dtype=bool),
        "mu": np.array(out_mu) if p.dynamic else None,
        "affected": np.array(out_aff, dtype=bool),
    }
