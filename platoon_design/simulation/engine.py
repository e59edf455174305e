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

The order of operations within one step is stated in :func:`simulate` (Notes). One scenario
is advanced a step at a time by :class:`~._drive.StepRun` (the per-step API: :func:`simulate`,
the general vehicle model of :mod:`.general` and the SUMO bridge drive their loops with it); a
batch drives the same step over many scenarios (:mod:`.batch`).

With ``PeriodicTrigger`` every vehicle broadcasts every step and the loop is simulated as the
switched linear system it then is (:mod:`.lti`). Validation of the inputs is in
:mod:`._plan`, initial states in :mod:`.initial`.
"""

from __future__ import annotations

import numpy as np

from .._checks import check_int
from ..model import PlatoonModel
from ..topology import Topology
from ._plan import CONTROLS as CONTROLS  # the choice lists, re-exported for the API
from ._plan import HOLDS as HOLDS
from ._plan import (
    _attack_single,
    _gain,
    _Plan,
    _plan,
    _rng,
    check_design_size,
    check_memory,
    simulate_bytes,
)
from .initial import _initial, paper_initial_state, random_initial_state
from .lti import _simulate_periodic
from .triggers import DynamicTrigger, PeriodicTrigger

__all__ = [
    "paper_initial_state",
    "random_initial_state",
    "simulate",
]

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


def _pv(value, n: int) -> np.ndarray:
    """Scalar or per-follower parameter → ``(n, 1)`` column (broadcasts over scenarios)."""
    return np.broadcast_to(np.asarray(value, dtype=float), (n,)).reshape(n, 1).copy()


def _run_periodic(plan: _Plan, delta0, att_mask):
    """The periodic rule as the switched linear system it is (:mod:`.lti`): ``(δ, triggers,
    affected, None, 0)`` as :func:`_run_single`."""
    targeted = att_mask is not None and plan.targets.any()
    delta = _simulate_periodic(plan, delta0, att_mask if targeted else None)
    attacked = plan.attacked(att_mask)
    triggers = np.ones((plan.steps, plan.n), dtype=bool)
    affected = np.zeros((plan.steps, plan.n), dtype=bool) if attacked is None else attacked.copy()
    return delta, triggers, affected, None, 0


def _run_single(plan: _Plan, delta0, v0: float, att_mask):
    """One scenario through the shared step: ``(δ, triggers, affected, μ or None, lag)``."""
    from . import _kernel

    if _kernel.enabled(plan.n):  # the fused kernel: same operations, compiled (numba)
        return _kernel.run_single(plan, delta0, v0, att_mask)
    from ._drive import StepRun  # the driver of this module's step (it imports the step)

    run = StepRun.double_integrator(plan, delta0, v0, att_mask)
    delta = run.run(delta0)
    return delta, run.triggers, run.affected, run.mu, run.lag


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
        Absolute ``[p, v]`` of the leader (row 0) and followers. Default:
        :func:`paper_initial_state` ``(N)``, the paper's state (N = 6), its pattern repeated
        for other sizes; :func:`random_initial_state` draws random ones.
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
    TopologyError
        ``gains`` is a :class:`GainDesign` for another number of followers.
    ResourceLimitError
        The trajectories of ``steps`` steps would not fit in memory (estimated first).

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

    if not getattr(getattr(gains, "model", model), "is_paper_model", True):
        from .general import _from_simulate  # any other vehicle model (issue 14)

        return _from_simulate(
            topology, gains, trigger=trigger, attack=attack, steps=steps,
            initial_state=initial_state, spacing=spacing, switch=switch, hold=hold,
            control=control, rng=rng, model=model,
        )  # fmt: skip
    rng = _rng(rng)
    K, model = _gain(gains, model)
    check_design_size(gains, topology)
    steps = check_int("steps", steps, low=1)
    check_memory(
        f"steps={steps} (N={topology.n})",
        simulate_bytes(topology.n, steps),
        "the trajectories of one run",
    )
    sequence, gain_attack = _attack_single(attack, steps, model.sampling_time, rng)
    plan = _plan(topology, K, model, trigger, gain_attack, steps, spacing, switch, hold, control)
    x0 = _initial(initial_state, plan.n)[0]  # (N+1, 2)
    offsets = plan.offsets()
    delta0 = x0[1:] - x0[0] - offsets  # (N, 2)
    att_mask = plan.attack_mask(sequence)
    if isinstance(plan.trigger, PeriodicTrigger):
        delta, triggers, affected, mu, lag = _run_periodic(plan, delta0, att_mask)
    else:
        delta, triggers, affected, mu, lag = _run_single(plan, delta0, x0[0, 1], att_mask)
    return SimulationResult(
        states=_absolute_states(x0, delta, offsets, plan.model.sampling_time),
        tracking_errors=delta,
        triggers=triggers,
        mu=mu,
        affected=affected,
        **plan.result_fields(sequence, lag=lag),
    )


def _absolute_states(x0: np.ndarray, delta: np.ndarray, offsets: np.ndarray, T: float):
    """Absolute states ``x_i = δ_i + x_0 + d_i`` with ``x_0(t) = Aᵗ x_0(0)`` (the leader)."""
    steps, n = delta.shape[0] - 1, delta.shape[1]
    tt = np.arange(steps + 1)
    states = np.empty((steps + 1, n + 1, 2))
    states[:, 0, 0] = x0[0, 0] + tt * T * x0[0, 1]
    states[:, 0, 1] = x0[0, 1]
    states[:, 1:] = delta + states[:, :1] + offsets[None]
    return states
