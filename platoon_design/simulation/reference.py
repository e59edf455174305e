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
        nb[i].append((j, w))
        nb[j].append((i, w))
    return nb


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
) -> dict:
    """Simulate with Python loops.

    Kept as one long function on purpose (over the house limit of ~80 lines): it is the
    independent oracle, and it reads top to bottom as the paper's equations in the order of
    operations it checks; helpers shared with the engine would make it less independent.

    Returns a dict with ``states`` (steps+1, N+1, 2), ``triggers``, ``mu`` and ``affected``.

    ``switches`` is a sequence of ``(at_step, Topology)``; ``targets`` a sequence of follower
    labels (default all); ``attack_mask`` a boolean sequence of length ``steps``.
    """
    n = topology.n
    kp, kv = float(np.ravel(K)[0]), float(np.ravel(K)[1])
    x = [[float(a), float(b)] for a, b in np.asarray(x0, dtype=float)]
    d = [-spacing * i for i in range(n + 1)]  # position offsets, d_0 = 0
    tg = set(range(1, n + 1)) if targets is None else set(targets)
    periodic = isinstance(trigger, PeriodicTrigger)
    dynamic = isinstance(trigger, DynamicTrigger)

    def par(name, i):
        v = np.asarray(getattr(trigger, name), dtype=float)
        return float(v) if v.ndim == 0 else float(v[i - 1])

    mu = [0.0] + ([par("mu0", i) for i in range(1, n + 1)] if dynamic else [0.0] * n)
    xh = [
        list(r) for r in x
    ]  # broadcast estimates (index 0 unused: the leader's true state is used)
    u_held = [0.0] * (n + 1)
    aff = [False] * (n + 1)
    nb = _neighbours(topology)
    switch_at = {int(s): topo for s, topo in switches}
    out_states = [[list(r) for r in x]]
    out_trig, out_mu, out_aff = [], [[mu[i] for i in range(1, n + 1)]], []

    def qhat(i):
        qp = qv = 0.0
        for j, w in nb[i]:
            if j == 0:
                qp += w * (x[0][0] - (xh[i][0] - d[i]))
                qv += w * (x[0][1] - xh[i][1])
            else:
                qp += w * ((xh[j][0] - d[j]) - (xh[i][0] - d[i]))
                qv += w * (xh[j][1] - xh[i][1])
        return qp, qv

    def violated(i):
        ep, ev = xh[i][0] - x[i][0], xh[i][1] - x[i][1]
        ne = ep * ep + ev * ev
        qp, qv = qhat(i)
        nq = qp * qp + qv * qv
        s = par("sigma", i)
        if dynamic:
            return par("theta", i) * (ne - s * nq) > mu[i]
        return ne >= s * nq

    for t in range(steps):
        forced = t == 0 or t in switch_at
        if t in switch_at:
            nb = _neighbours(switch_at[t])
        S = [False] * (n + 1)
        if forced or periodic:
            S = [False] + [True] * n
        else:
            first = [i for i in range(1, n + 1) if violated(i)]
            for i in first:
                S[i] = True
            while first:
                for i in first:
                    xh[i] = list(x[i])
                first = [i for i in range(1, n + 1) if not S[i] and violated(i)]
                for i in first:
                    S[i] = True
        for i in range(1, n + 1):
            if S[i]:
                xh[i] = list(x[i])
        active = attack_mask is not None and bool(attack_mask[t])
        u = [0.0] * (n + 1)
        new_mu = list(mu)
        for i in range(1, n + 1):
            qp, qv = qhat(i)
            attacked = active and i in tg
            gain_v = kv_attacked if attacked else kv
            ui = kp * qp + gain_v * qv
            if control == "held":
                if S[i]:
                    u_held[i] = ui
                    aff[i] = attacked
                u[i] = u_held[i]
            else:
                u[i] = ui
                aff[i] = attacked
            if dynamic:
                ep, ev = xh[i][0] - x[i][0], xh[i][1] - x[i][1]
                new_mu[i] = (1 - par("rho", i)) * mu[i] + par("vartheta", i) * (
                    par("sigma", i) * (qp * qp + qv * qv) - (ep * ep + ev * ev)
                )
        mu = new_mu
        out_trig.append(S[1:])
        out_aff.append(aff[1:])
        # propagate: x⁺ = A x + B u; estimates by the hold rule; leader by A
        for i in range(n + 1):
            p, v = x[i]
            x[i] = [p + T * v, v + T * u[i]]
            if hold == "predictor" and i > 0:
                xh[i] = [xh[i][0] + T * xh[i][1], xh[i][1]]
        out_states.append([list(r) for r in x])
        out_mu.append(mu[1:])
    return {
        "states": np.array(out_states),
        "triggers": np.array(out_trig, dtype=bool),
        "mu": np.array(out_mu) if dynamic else None,
        "affected": np.array(out_aff, dtype=bool),
    }
