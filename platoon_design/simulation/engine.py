r"""The simulator: one vectorised step shared by single runs and batches.

Conventions
-----------
* Followers ``i = 1..N``, leader ``0``; states ``x_i = [p_i, v_i]``; desired offsets
  ``d_i = [−i·d, 0]`` with spacing ``d``; tracking errors ``δ_i = x_i − x_0 − d_i``. The engine
  integrates ``δ`` (not absolute positions), which is exact because ``A d_i = d_i``: absolute
  states are rebuilt as ``x_i = δ_i + x_0 + d_i`` with ``x_0(t) = Aᵗ x_0(0)``.
* Estimates. ``hold="predictor"``: receivers (and vehicle ``i`` itself) hold
  ``x̂_i(t) = A^{t−t_k} x_i(t_k)`` after the broadcast at ``t_k`` (in error coordinates
  ``δ̂_i(t+1) = A δ̂_i(t)``, since the leader obeys the same ``A``). ``hold="zoh"``: the literal
  (5), ``x̂_i(t) = x_i(t_k)`` (in error coordinates ``δ̂_i(t+1) = δ̂_i(t) − (x_0(t+1) − x_0(t))``).
  ``e_i = x̂_i − x_i = δ̂_i − δ_i`` and ``q̂ = −(H ⊗ I₂) δ̂`` (eq. (4), offset-corrected, the
  leader's true state).
* Internal arrays have shape ``(N, B)`` (vehicles × scenarios), one per component ``p``, ``v``
  of ``δ`` and of ``e``, so ``H`` acts on the vehicle axis as one matrix product per component
  (dense ``H`` for small ``N``, :attr:`Topology.H_sparse` for large ``N``); no Python loop over
  vehicles or scenarios inside a step.

The order of operations within one step is stated in :func:`simulate` (Notes).

With ``PeriodicTrigger`` every vehicle broadcasts every step, ``e ≡ 0``, and the loop is the
switched linear system ``δ(t+1) = (I ⊗ A − blkdiag(BK_i(t)) (H_t ⊗ I₂)) δ(t)``; it is simulated
as such (dense matrix powers applied in chunks for small ``N``, dense then sparse products
for larger ``N``),
which is the same arithmetic up to rounding (tested to 1e-10).
"""

from __future__ import annotations

import itertools
import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .._checks import as_array, check_choice, check_int, check_real, check_type
from ..attacks import AttackBudget, AttackSequence, GainAttack
from ..model import PlatoonModel
from ..synthesis import GainDesign
from ..topology import Topology
from .triggers import DynamicTrigger, PeriodicTrigger, TopologySwitch, as_trigger

__all__ = [
    "paper_initial_state",
    "random_initial_state",
    "simulate",
]

#: Largest N for which H is applied as a dense matrix (above: sparse CSR).
_DENSE_MAX = 256
#: Chunk length of the dense matrix-power propagation of the periodic (LTI) path.
_CHUNK = 64
#: Largest N for which the periodic path uses dense matrix powers.
_POWERS_MAX = 16
#: Largest N for which the periodic path uses dense products (above: sparse products).
_DENSE_LTI_MAX = 150


# ---------------------------------------------------------------------------- initial states
def paper_initial_state() -> np.ndarray:
    """Initial states of the paper's simulations, rows ``x_0, …, x_6`` (shape (7, 2)).

    Examples
    --------
    >>> paper_initial_state()[[0, 6]]
    array([[100.,  12.],
           [-25.,   0.]])
    """
    return np.array(
        [
            [100.0, 12.0],
            [65.0, 10.0],
            [40.0, 8.0],
            [11.0, 6.0],
            [0.0, 4.0],
            [-20.0, 2.0],
            [-25.0, 0.0],
        ]
    )


def random_initial_state(
    n: int,
    rng=None,
    *,
    scenarios: int | None = None,
    spacing: float = 20.0,
    position_spread: float = 20.0,
    velocity_spread: float = 6.0,
    leader_velocity: float = 12.0,
) -> np.ndarray:
    """Random initial states around the formation.

    The leader starts at ``[0, leader_velocity]``; follower ``i`` at position
    ``−i·spacing + U(−s_p, s_p)`` and velocity ``leader_velocity + U(−s_v, s_v)``.

    Parameters
    ----------
    n : int
        Number of followers.
    rng : int or numpy.random.Generator, optional
        Seed or generator.
    scenarios : int, optional
        Draw this many independent initial states.
    spacing, position_spread, velocity_spread, leader_velocity : float
        ``d``, ``s_p``, ``s_v`` and the leader's velocity.

    Returns
    -------
    ndarray
        Shape ``(n+1, 2)``, or ``(scenarios, n+1, 2)`` when ``scenarios`` is given.

    Examples
    --------
    >>> random_initial_state(3, 0).shape, random_initial_state(3, 0, scenarios=5).shape
    ((4, 2), (5, 4, 2))
    """
    n = check_int("n", n, low=1)
    scenarios = check_int("scenarios", scenarios, low=1, allow_none=True)
    spacing = check_real("spacing", spacing)
    sp_ = check_real("position_spread", position_spread, low=0.0)
    sv = check_real("velocity_spread", velocity_spread, low=0.0)
    v0 = check_real("leader_velocity", leader_velocity)
    rng = np.random.default_rng(rng)
    b = 1 if scenarios is None else scenarios
    x = np.empty((b, n + 1, 2))
    x[:, 0] = [0.0, v0]
    x[:, 1:, 0] = -spacing * np.arange(1, n + 1) + rng.uniform(-sp_, sp_, (b, n))
    x[:, 1:, 1] = v0 + rng.uniform(-sv, sv, (b, n))
    return x[0] if scenarios is None else x


# ---------------------------------------------------------------------------- validation
@dataclass(frozen=True)
class _Plan:
    """Validated inputs shared by :func:`simulate` and ``simulate_batch``."""

    topology: Topology
    model: PlatoonModel
    K: np.ndarray  # (1, 2)
    trigger: object
    gain_attack: GainAttack | None
    targets: np.ndarray  # (N,) bool
    steps: int
    spacing: float
    switches: tuple[TopologySwitch, ...]
    hold: str
    control: str

    @property
    def n(self) -> int:
        return self.topology.n

    @property
    def kv_attacked(self) -> float:
        return float(self.gain_attack.attacked_gain(self.K)[0, 1]) if self.gain_attack else self.kv

    @property
    def kp(self) -> float:
        return float(self.K[0, 0])

    @property
    def kv(self) -> float:
        return float(self.K[0, 1])

    def topology_schedule(self) -> tuple[list[Topology], np.ndarray]:
        """Topologies in use and, per step, the index of the one in force."""
        topos = [self.topology] + [s.topology for s in self.switches]
        idx = np.zeros(self.steps, dtype=np.int64)
        for k, s in enumerate(self.switches, start=1):
            idx[s.at_step :] = k
        return topos, idx

    def forced_steps(self) -> np.ndarray:
        """Steps at which every vehicle broadcasts: 0 and each switch step."""
        return np.unique(np.array([0] + [s.at_step for s in self.switches], dtype=np.int64))


def _gain(gains, model) -> tuple[np.ndarray, PlatoonModel]:
    if isinstance(gains, GainDesign):
        if model is not None and model != gains.model:
            raise ValueError(
                f"model {model} differs from the model the gains were designed for ({gains.model})"
            )
        return np.asarray(gains.K, dtype=float).reshape(1, 2), gains.model
    if model is None:
        model = PlatoonModel()
    check_type("model", model, PlatoonModel)
    if isinstance(gains, (str, bytes)) or gains is None:
        raise TypeError(
            f"gains must be a GainDesign or an array [kp, kv], got {type(gains).__name__}"
        )
    K = as_array("gains", gains)
    if K.size != 2:
        raise ValueError(f"gains must have two entries [kp, kv], got shape {K.shape}")
    return K.reshape(1, 2), model


def _switches(switch, topology: Topology, steps: int) -> tuple[TopologySwitch, ...]:
    if switch is None:
        return ()
    items = [switch] if isinstance(switch, TopologySwitch) else switch
    if not isinstance(items, Sequence) or isinstance(items, (str, bytes)):
        raise TypeError(
            f"switch must be a TopologySwitch or a sequence of them, got {type(switch).__name__}"
        )
    out = []
    for s in items:
        check_type("switch", s, TopologySwitch)
        if not 0 <= s.at_step < steps:
            raise ValueError(
                "switch.at_step must lie inside the horizon 0 <= at_step < "
                f"steps={steps}, got {s.at_step}"
            )
        if s.topology.n != topology.n:
            raise ValueError(
                f"switch.topology has {s.topology.n} followers but the platoon has {topology.n}"
            )
        out.append(s)
    out.sort(key=lambda s: s.at_step)
    at = [s.at_step for s in out]
    if len(set(at)) != len(at):
        raise ValueError(f"two switches at the same step: {at}")
    return tuple(out)


def _plan(topology, K, model, trigger, gain_attack, steps, spacing, switch, hold, control) -> _Plan:
    """Validate everything but the gains (``K``, ``model`` come from :func:`_gain`)."""
    check_type("topology", topology, Topology)
    steps = check_int("steps", steps, low=1)
    spacing = check_real("spacing", spacing)
    hold = check_choice("hold", hold, ("predictor", "zoh"))
    control = check_choice("control", control, ("every_step", "held"))
    trig = as_trigger(trigger, topology.n)
    design_gain = getattr(getattr(trigger, "gain_design", None), "K", None)
    if design_gain is not None and not np.allclose(
        np.asarray(design_gain).reshape(1, 2), K, rtol=1e-9, atol=0
    ):
        raise ValueError(
            "the triggering design was certified for "
            f"K={np.asarray(design_gain).ravel().tolist()}, "
            f"but gains K={K.ravel().tolist()}"
        )
    targets = (
        gain_attack.target_mask(topology.n)
        if gain_attack is not None
        else np.zeros(topology.n, bool)
    )
    return _Plan(
        topology,
        model,
        K,
        trig,
        gain_attack,
        targets,
        steps,
        spacing,
        _switches(switch, topology, steps),
        hold,
        control,
    )


def _attack_single(
    attack, steps: int, T: float, rng
) -> tuple[AttackSequence | None, GainAttack | None]:
    """``attack`` of :func:`simulate` → (sequence on the horizon, gain attack)."""
    if attack is None:
        return None, None
    gain = GainAttack()
    if isinstance(attack, tuple):
        if len(attack) != 2 or not isinstance(attack[1], GainAttack):
            raise TypeError(
                "attack given as a tuple must be (AttackSequence or AttackBudget, GainAttack)"
            )
        attack, gain = attack
    if isinstance(attack, AttackBudget):
        attack = AttackSequence.random(attack, steps, rng, sampling_time=T)
    if not isinstance(attack, AttackSequence):
        raise TypeError(
            "attack must be None, an AttackSequence, an AttackBudget or a tuple "
            "(sequence, GainAttack), "
            f"got {type(attack).__name__}"
        )
    if attack.steps < steps:
        raise ValueError(
            f"attack sequence covers {attack.steps} steps but the simulation has steps={steps}"
        )
    if not math.isclose(attack.sampling_time, T, rel_tol=1e-12):
        raise ValueError(
            f"attack sequence has sampling_time={attack.sampling_time} but the model has {T}"
        )
    return attack, gain


def _initial(initial_state, n: int, *, scenarios: int | None = None) -> np.ndarray:
    """Initial absolute states, shape ``(B, n+1, 2)``."""
    if initial_state is None:
        if n != 6:
            raise ValueError(
                f"initial_state is required for N={n} (the default is the paper's 6-follower state)"
            )
        initial_state = paper_initial_state()
    x = as_array("initial_state", initial_state)
    b = 1 if scenarios is None else scenarios
    if x.shape == (n + 1, 2):
        return np.broadcast_to(x, (b, n + 1, 2)).copy()
    if scenarios is not None and x.shape == (b, n + 1, 2):
        return x.copy()
    want = f"({n + 1}, 2)" + ("" if scenarios is None else f" or ({b}, {n + 1}, 2)")
    raise ValueError(f"initial_state must have shape {want} (leader first), got {x.shape}")


def _rng(rng):
    if rng is None or (
        isinstance(rng, (np.random.Generator, numbers.Integral)) and not isinstance(rng, bool)
    ):
        return np.random.default_rng(rng)
    raise TypeError(f"rng must be None, an int seed or a numpy Generator, got {type(rng).__name__}")


def _h_operator(topology: Topology):
    return topology.H if topology.n <= _DENSE_MAX else topology.H_sparse


def stop_steps(masks: np.ndarray) -> np.ndarray:
    """For masks ``(steps, B)``: end (exclusive) of the attack interval containing each step.

    Entries at inactive steps equal the step itself.
    """
    steps = masks.shape[0]
    t = np.arange(steps, dtype=np.int64)[:, None]
    cand = np.where(masks, steps, t)
    return np.minimum.accumulate(cand[::-1], axis=0)[::-1]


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
        np.multiply(self.HXp, self.HXp, out=self.nq)
        np.multiply(self.HXv, self.HXv, out=self._t)
        self.nq += self._t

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
        Ep, Ev, ne = self.Ep, self.Ev, self.ne
        if forced or self.periodic:
            S = self._all
            Ep.fill(0.0)
            Ev.fill(0.0)
            ne.fill(0.0)
            self._norms(H)
        else:
            np.multiply(Ep, Ep, out=ne)
            np.multiply(Ev, Ev, out=self._t)
            ne += self._t
            self._norms(H)
            S = self._violated()
            if S.any():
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
                        break
                    S |= new
        nq = self.nq
        if self.dynamic:
            self.mu *= 1.0 - self.rho
            tmp = np.multiply(self.sigma, nq, out=self._t)
            tmp -= ne
            tmp *= self.vartheta
            self.mu += tmp
        # control u_i = K_i q̂_i with q̂ = −HX; the attacked gain is selected exactly
        u = self._u if self.held else self.U
        np.multiply(self.HXp, self.kp, out=u)
        if attacked is None:
            attacked = self._no
            np.multiply(self.HXv, self.kv, out=self._t)
        else:
            np.multiply(self.HXv, np.where(attacked, self.kvg, self.kv), out=self._t)
        u += self._t
        np.negative(u, out=u)
        if self.held:
            Sf = S.astype(float)
            self.U *= 1.0 - Sf
            u *= Sf
            self.U += u
            self.aff = (S & attacked) | (~S & self.aff)
            if stop_t is not None:
                self.latched_stop = np.where(S, stop_t[None, :], self.latched_stop)
                over = np.where(self.aff, t + 1 - self.latched_stop, 0).max(axis=0)
                np.maximum(self.lag, over, out=self.lag)
        else:
            self.aff = attacked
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
        return S, self.aff


def _pv(value, n: int) -> np.ndarray:
    """Scalar or per-follower parameter → ``(n, 1)`` column (broadcasts over scenarios)."""
    return np.broadcast_to(np.asarray(value, dtype=float), (n,)).reshape(n, 1).copy()


# ---------------------------------------------------------------------------- periodic (LTI)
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


# ---------------------------------------------------------------------------- simulate
def simulate(
    topology: Topology,
    gains,
    *,
    trigger,
    attack=None,
    steps: int = 500,
    initial_state=None,
    spacing: float = 20.0,
    switch=None,
    hold: str = "predictor",
    control: str = "every_step",
    rng=None,
    model: PlatoonModel | None = None,
):
    """Simulate the platoon under a broadcast rule, an attack and topology switches.

    Conventions (error coordinates, holds) are in :mod:`platoon_design.simulation.engine`;
    the order of operations within one step is in the Notes below.

    Parameters
    ----------
    topology : Topology
        Topology at ``t = 0``.
    gains : GainDesign or array_like
        The gain ``K = [k_p, k_v]`` (a :class:`GainDesign` also fixes the model).
    trigger : StaticTrigger, DynamicTrigger, PeriodicTrigger or a triggering design
        The broadcast rule; a ``TriggeringDesign`` is accepted directly (its ``scheme``,
        ``sigma`` and dynamic parameters are used; its gain must equal ``gains``).
    attack : AttackSequence, AttackBudget or (sequence or budget, GainAttack), optional
        When the attack is active. A budget draws one random admissible sequence with
        ``rng``. The :class:`GainAttack` defaults to ``k_v = 3.25`` on every follower.
    steps : int, default 500
        Number of steps (``≥ 1``).
    initial_state : array_like, shape (N+1, 2), optional
        Absolute ``[p, v]`` of the leader (row 0) and followers. Default: the paper's (N = 6).
    spacing : float, default 20
        Desired spacing ``d`` (m).
    switch : TopologySwitch or sequence of them, optional
        Topology switches (each forces every vehicle to broadcast).
    hold : {"predictor", "zoh"}
        How receivers extrapolate a broadcast (see the module docstring).
    control : {"every_step", "held"}
        Recompute ``u_i`` every step from current estimates (the closed loop (12)), or hold it
        between vehicle ``i``'s own broadcasts ((3), (20)).
    rng : int or numpy.random.Generator, optional
        Used only to draw an attack sequence from a budget.
    model : PlatoonModel, optional
        Needed only when ``gains`` is a plain array and ``T ≠ 0.2``.

    Returns
    -------
    SimulationResult

    Raises
    ------
    TypeError, ValueError
        Bad input (wrong shapes, non-finite values, ``steps < 1``, a switch outside the
        horizon, a trigger or switch of another platoon size, ...), with the argument named.

    Notes
    -----
    Order of operations in step ``t`` (``t = 0, …, steps − 1``):

    1. The topology in force is the last switch with ``at_step <= t``. At ``t = 0`` and at every
       switch step, every vehicle broadcasts (forced, eq. (6)).
    2. Otherwise the broadcast set ``S`` is the result of a *consistent* decision: first every
       vehicle evaluates its rule with the estimates predicted to ``t``; the violators
       broadcast; the others re-evaluate with the estimates now in force (a neighbour's
       broadcast changes ``q̂_i``); repeat until no new violator (at most ``N`` rounds, usually
       two). So at every step each vehicle that did not broadcast satisfies its rule with the
       very ``e_i(t)`` and ``q̂_i(t)`` that drive the dynamics — the condition every trigger
       certificate (the paper's proofs, S-procedure LMIs) assumes; deciding on stale ``q̂``
       would not guarantee it.
    3. Broadcasters reset their estimate, ``x̂_i(t) = x_i(t)``, so ``e_i(t) = 0``.
    4. Dynamic rule: ``μ_i(t+1) = (1 − ρ)μ_i(t) + ϑ(σ‖q̂_i(t)‖² − ‖e_i(t)‖²)`` with the values of 3.
    5. Gains: vehicle ``i`` is *attacked at t* when the attack sequence is active at ``t`` and
       ``i`` is a target; its gain is then ``K_g = K + [0, g̃_v]`` (20). The leader is never
       attacked. ``control="every_step"``: ``u_i(t) = K_i(t) q̂_i(t)`` (the closed loop (12));
       vehicle ``i`` is *affected* at ``t`` exactly when attacked at ``t``.
       ``control="held"``: (3)/(20) literally, ``u_i`` is computed only at vehicle ``i``'s own
       broadcasts and held until its next one, so an attack acts only from a broadcast instant
       on and can outlast itself; vehicle ``i`` is affected at ``t`` when it was attacked at its
       last broadcast ``t_k^i ≤ t``. The affected mask is the paper's Ψ̃; Δ* is the largest
       number of steps by which an affected stretch outlasts the attack interval it latched,
       times ``T``.
    6. Propagate ``δ_i(t+1) = Aδ_i(t) + B u_i(t)``, the estimates by the hold rule, the leader by
       ``A``.

    Examples
    --------
    >>> from platoon_design import Topology, design_gains
    >>> from platoon_design.simulation import StaticTrigger
    >>> topo = Topology.bidirectional(6)
    >>> gd = design_gains(topo, xi=0.98 ** 0.5)
    >>> res = simulate(topo, gd, trigger=StaticTrigger(1e-3), steps=100)
    >>> res.states.shape, res.triggers.shape
    ((101, 7, 2), (100, 6))
    >>> bool(res.counts.sum() < 6 * 99)
    True
    """
    from .result import SimulationResult

    rng = _rng(rng)
    K, model = _gain(gains, model)
    sequence, gain_attack = _attack_single(
        attack, check_int("steps", steps, low=1), model.sampling_time, rng
    )
    plan = _plan(topology, K, model, trigger, gain_attack, steps, spacing, switch, hold, control)
    x0 = _initial(initial_state, plan.n)[0]  # (N+1, 2)
    T, n = plan.model.sampling_time, plan.n
    offsets = np.zeros((n, 2))
    offsets[:, 0] = -plan.spacing * np.arange(1, n + 1)
    delta0 = x0[1:] - x0[0] - offsets  # (N, 2)
    att_mask = None if sequence is None else np.asarray(sequence.mask[:steps])
    attacked = None if att_mask is None else att_mask[:, None] & plan.targets[None, :]  # (steps, N)
    forced = plan.forced_steps()

    if isinstance(plan.trigger, PeriodicTrigger):
        delta = _simulate_periodic(
            plan, delta0, None if att_mask is None or not plan.targets.any() else att_mask
        )
        triggers = np.ones((steps, n), dtype=bool)
        affected = np.zeros((steps, n), dtype=bool) if attacked is None else attacked.copy()
        mu = None
        lag = 0
    else:
        st = _Stepper(plan, delta0[None], np.array([x0[0, 1]]))
        topos, idx = plan.topology_schedule()
        Hs = [_h_operator(tp) for tp in topos]
        delta = np.empty((steps + 1, n, 2))
        delta[0] = delta0
        triggers = np.empty((steps, n), dtype=bool)
        affected = np.empty((steps, n), dtype=bool)
        mu = None
        if st.dynamic:
            mu = np.empty((steps + 1, n))
            mu[0] = st.mu[:, 0]
        stops = None if att_mask is None else stop_steps(att_mask[:, None])
        is_forced = np.zeros(steps, dtype=bool)
        is_forced[forced] = True
        for t in range(steps):
            att_t = None if attacked is None else attacked[t][:, None]
            S, aff = st.step(
                t, Hs[idx[t]], bool(is_forced[t]), att_t, None if stops is None else stops[t]
            )
            triggers[t] = S[:, 0]
            affected[t] = aff[:, 0]
            delta[t + 1, :, 0] = st.Dp[:, 0]
            delta[t + 1, :, 1] = st.Dv[:, 0]
            if mu is not None:
                mu[t + 1] = st.mu[:, 0]
        lag = int(st.lag[0])

    # absolute states: x_i = δ_i + x_0 + d_i, x_0(t) = A^t x_0(0)
    tt = np.arange(steps + 1)
    states = np.empty((steps + 1, n + 1, 2))
    states[:, 0, 0] = x0[0, 0] + tt * T * x0[0, 1]
    states[:, 0, 1] = x0[0, 1]
    states[:, 1:] = delta + states[:, :1] + offsets[None]
    return SimulationResult(
        states=states,
        tracking_errors=delta,
        triggers=triggers,
        mu=mu,
        attack_mask=np.zeros(steps, dtype=bool) if att_mask is None else att_mask.copy(),
        attacked=np.zeros((steps, n), dtype=bool) if attacked is None else attacked,
        affected=affected,
        delta_star=lag * T,
        forced_steps=tuple(int(s) for s in forced),
        topology=plan.topology,
        switches=plan.switches,
        K=plan.K.copy(),
        kv_attacked=plan.kv_attacked,
        trigger=plan.trigger,
        sequence=sequence,
        gain_attack=gain_attack,
        steps=steps,
        sampling_time=T,
        spacing=plan.spacing,
        hold=plan.hold,
        control=plan.control,
    )
