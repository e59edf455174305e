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

from .. import _deprecation
from .._checks import check_int
from ..model import PlatoonModel
from ._drive import StepRun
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
    split_design,
)
from .initial import _initial, paper_initial_state, random_initial_state
from .lti import _simulate_periodic
from .triggers import PeriodicTrigger

__all__ = [
    "paper_initial_state",
    "random_initial_state",
    "simulate",
]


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

    run = StepRun.double_integrator(plan, delta0, v0, att_mask)
    delta = run.run(delta0)
    return delta, run.triggers, run.affected, run.mu, run.lag


# ---------------------------------------------------------------------------- simulate
@_deprecation.accepts_legacy(_deprecation.topology_keyword_rewrite("simulate"))
def simulate(
    design,
    gains=None,
    *,
    trigger=None,
    attack=None,
    steps: int = 500,
    initial_state=None,
    spacing: float = 20.0,
    switch=None,
    hold: str = "predictor",
    control: str = "every_step",
    rng=None,
    model: PlatoonModel | None = None,
    leader=None,
    headway: float = 0.0,
    feedforward: str = "none",
    delay_steps: int = 0,
    filtered: bool = False,
    vehicles=None,
):
    """Simulate the platoon under a broadcast rule, an attack and topology switches.

    Conventions (error coordinates, holds) are in :mod:`platoon_design.simulation.engine`;
    the order of operations within one step is in the Notes below.

    Parameters
    ----------
    design : GainDesign, TriggeringDesign, CoDesign or Topology
        The design simulated (as :func:`~platoon_design.sumo.simulate_sumo`): its topology
        (at ``t = 0``), gain and model. A :class:`~platoon_design.topology.Topology` takes
        the gain as ``gains`` (the spelling ``simulate(topology, gains, ...)``, also
        supported; ``docs/api_conventions.md``).
    gains : GainDesign or array_like, optional
        With a topology first only: the gain ``K = [k_p, k_v]`` (a :class:`GainDesign`
        also fixes the model).
    trigger : StaticTrigger, DynamicTrigger, PeriodicTrigger or a triggering design, optional
        The broadcast rule (default: the design's own, when ``design`` is a triggering
        design or a co-design; required otherwise); a ``TriggeringDesign`` is accepted
        directly (its ``scheme``,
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
    leader : LeaderProfile, optional
        The leader's acceleration profile (:mod:`.leader`: braking, sinusoid, a recorded
        trace); default: constant speed. Sampled by :meth:`LeaderProfile.acceleration`.
    headway : float, default 0
        Constant time headway ``h ≥ 0`` (s): follower ``i`` keeps the gap ``d + h v_i`` to
        vehicle ``i − 1``, so its spacing error is ``p_{i−1} − p_i − d − h v_i`` and its
        measurement ``q̂_i`` uses the desired gap ``(i − j)(d + h v̂_i)`` to neighbour ``j``
        (module docstring of :mod:`.engine`). ``0``: constant distance (the paper's).
    feedforward : {"none", "predecessor", "leader", "predecessor_acceleration"}, default "none"
        The received acceleration added to the input every step, as CACC does:
        ``u_i = K q̂_i + u_{i−1}`` (``u_0`` the leader's acceleration) or
        ``u_i = K q̂_i + a_0``; ``"predecessor_acceleration"`` (models with an acceleration
        state): ``u_i = K q̂_i + a_{i−1}``, the predecessor's acceleration state. Not with
        ``control="held"``.
    delay_steps : int, default 0
        Communication delay (steps) of the feed-forward and of the leader's state received
        by pinned followers ``i ≥ 2`` (predicted over the delay with the model); see
        :func:`~platoon_design.simulation.general.simulate_general`, which runs it.
    filtered : bool, default False
        Ploeg et al.'s CACC input filter ``h u̇ = −u + K q̂ + ff`` (needs ``headway > 0``);
        run by :func:`~platoon_design.simulation.general.simulate_general`.
    vehicles : Fleet, optional
        Per-vehicle models, leader first (:class:`~platoon_design.simulation.fleet.Fleet`:
        each follower its own lag, mass, ...); run by
        :func:`~platoon_design.simulation.general.simulate_general`. ``gains`` then only
        fixes ``K`` (its model must have the fleet's states, inputs and sampling time), and
        ``model`` is not given.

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
    >>> res = simulate(gd, trigger=StaticTrigger(1e-3), steps=100)
    >>> res.states.shape, res.triggers.shape
    ((101, 7, 2), (100, 6))
    >>> same = simulate(topo, gd, trigger=StaticTrigger(1e-3), steps=100)  # topology, gains
    >>> bool((same.states == res.states).all())
    True
    >>> bool(res.counts.sum() < 6 * 99)
    True
    """
    from .result import SimulationResult

    topology, gains, model, trigger = split_design(design, gains, model, trigger)
    paper = getattr(getattr(gains, "model", model), "is_paper_model", True)
    if not paper or delay_steps != 0 or (filtered is not False) or vehicles is not None:
        from .general import _from_simulate  # any other vehicle model (issue 14)

        return _from_simulate(
            topology, gains, trigger=trigger, attack=attack, steps=steps,
            initial_state=initial_state, spacing=spacing, switch=switch, hold=hold,
            control=control, rng=rng, model=model, leader=leader, headway=headway,
            feedforward=feedforward, delay_steps=delay_steps, filtered=filtered,
            vehicles=vehicles,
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
    plan = _plan(
        topology, K, model, trigger, gain_attack, steps, spacing, switch, hold, control,
        leader=leader, headway=headway, feedforward=feedforward,
    )  # fmt: skip
    x0 = _initial(initial_state, plan.n)[0]  # (N+1, 2)
    offsets = plan.offsets()
    delta0 = x0[1:] - x0[0] - offsets  # (N, 2)
    att_mask = plan.attack_mask(sequence)
    if not plan.standard:  # leader manoeuvre, headway, feed-forward: the numpy step
        run = StepRun.double_integrator(plan, delta0, x0[0, 1], att_mask)
        delta = run.run(delta0)
        triggers, affected, mu, lag = run.triggers, run.affected, run.mu, run.lag
    elif isinstance(plan.trigger, PeriodicTrigger):
        delta, triggers, affected, mu, lag = _run_periodic(plan, delta0, att_mask)
    else:
        delta, triggers, affected, mu, lag = _run_single(plan, delta0, x0[0, 1], att_mask)
    return SimulationResult(
        states=_absolute_states(x0, delta, offsets, plan.model.sampling_time, plan.leader_acc),
        tracking_errors=delta,
        triggers=triggers,
        mu=mu,
        affected=affected,
        **plan.result_fields(sequence, lag=lag),
    )


def _absolute_states(
    x0: np.ndarray, delta: np.ndarray, offsets: np.ndarray, T: float, acc=None
) -> np.ndarray:
    """Absolute states ``x_i = δ_i + x_0 + d_i`` with ``x_0(t) = Aᵗ x_0(0)`` (the leader), or,
    with the leader's accelerations ``acc`` ``(steps,)``, ``x_0⁺ = A x_0 + B a_0``."""
    steps, n = delta.shape[0] - 1, delta.shape[1]
    tt = np.arange(steps + 1)
    states = np.empty((steps + 1, n + 1, 2))
    if acc is None:
        states[:, 0, 0] = x0[0, 0] + tt * T * x0[0, 1]
        states[:, 0, 1] = x0[0, 1]
    else:
        states[:, 0, :] = leader_states(x0[0], acc, T)
    states[:, 1:] = delta + states[:, :1] + offsets[None]
    return states


def leader_states(x0: np.ndarray, acc: np.ndarray, T: float) -> np.ndarray:
    """The leader's ``[p, v]`` ``(steps+1, 2)`` from ``x_0(0)`` under the accelerations ``acc``
    (the Euler model: ``v⁺ = v + T a``, ``p⁺ = p + T v``), by cumulative sums."""
    v = x0[1] + T * np.concatenate([[0.0], np.cumsum(acc)])
    p = x0[0] + T * np.concatenate([[0.0], np.cumsum(v[:-1])])
    return np.stack([p, v], axis=1)
