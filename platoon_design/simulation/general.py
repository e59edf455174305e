r"""Simulation of a general vehicle model (any sampled ``(A, B)``): every broadcast rule,
attacks and topology switches.

The engine of :mod:`.engine` is written for the two-state double integrator (one array per
component ``p``, ``v``). This module runs the same closed loop for any :class:`PlatoonModel`
(the ZOH double integrator, the actuator-lag model, ...) with the engine's conventions and its
validation (:mod:`._plan`: the plan, the attack, the switches, the memory check):

* error coordinates ``δ_i = x_i − x_0 − d_i``, ``d_i = [−i·d, 0, …]`` (exact when
  ``A e_1 = e_1``, :attr:`PlatoonModel.offsets_invariant`), predictor hold
  ``x̂_i(t) = A^{t−t_k} x_i(t_k)``, so the estimate error ``e = δ̂ − δ`` obeys
  ``e⁺ = A e − B u`` between broadcasts; ``q̂ = −(H ⊗ I) δ̂``, ``u_i = K_i q̂_i`` recomputed
  every step (the closed loop (12));
* the order of operations of :func:`~platoon_design.simulation.simulate` (its Notes): forced
  broadcasts at ``t = 0`` and at every switch step; otherwise the static rule
  ``‖e_i‖² ≥ σ‖q̂_i‖²`` or the dynamic rule ``θ_i(‖e_i‖² − σ‖q̂_i‖²) > μ_i`` decided
  consistently (violators broadcast, the others re-evaluate with the estimates now in force,
  until no new violator); ``μ_i(t+1) = (1 − ρ)μ_i + ϑ(σ‖q̂_i‖² − ‖e_i‖²)`` with the values in
  force;
* the attack (20) acts on the **velocity component** of ``K`` (column 1, the state ``v``):
  ``K_g = K`` with ``K_g[0, 1]`` replaced by :attr:`GainAttack.attacked_kv` or shifted by
  :attr:`GainAttack.gain_offset`; every other entry is unchanged. For the actuator-lag model
  ``K = [k_p, k_v, k_a]`` and ``K_g = [k_p, k_v', k_a]``. Models with more than one input are
  refused with an attack (which row is "the" ``k_v`` is then not defined);
* default initial state: :func:`~platoon_design.simulation.paper_initial_state` ``(N)`` with the
  further states (acceleration, ...) at 0; a two-column state is extended the same way;
* per-vehicle models (``vehicles=``, a :class:`~.fleet.Fleet`): vehicle ``i`` obeys its own
  ``(A_i, B_i)``, the leader its ``(A_0, B_0)``, so
  ``δ_i⁺ = A_i δ_i + B_i u_i + (A_i − A_0) x_0 − B_0 w`` and, under the predictor hold (each
  receiver predicts a broadcast with the sender's model), ``e_i⁺ = A_i e_i − B_i u_i``; the
  matrices are stacked ``(N, n, n)``, ``(N, n, m)`` and applied by one batched product per
  step;
* ``feedforward="predecessor_acceleration"``: ``u_i = K q̂_i + a_{i−1}(t − d)`` with
  ``a_{i−1}`` the predecessor's acceleration *state* (state 2; ``a_0`` the leader's), zero
  before the start — the CACC of :mod:`platoon_design.safety.heterogeneous`, whose
  feed-forward is the acceleration, not the command.

Not supported here (typed :class:`~platoon_design.errors.NotSupportedError`): ``hold="zoh"``
and ``control="held"``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._checks import as_array, check_int, check_type
from ..errors import NotSupportedError
from ..topology import Topology
from ._drive import StepRun
from ._general_step import _GeneralStepper
from ._plan import _attack_single, _plan, _rng, check_design_size, check_memory
from .fleet import Fleet
from .initial import paper_initial_state
from .triggers import DynamicTrigger, PeriodicTrigger, StaticTrigger

__all__ = ["general_bytes", "general_initial_state", "simulate_general"]


def _not_supported(what: str) -> NotSupportedError:
    return NotSupportedError(
        f"{what} is not supported yet for a vehicle model other than the paper's Euler double "
        "integrator: the engine's code for it is written for the two states (p, v)"
    )


def general_bytes(n: int, steps: int, n_states: int) -> int:
    """Memory of one :func:`simulate_general` run: states ``(steps+1, N+1, n)``, errors
    ``(steps+1, N, n)`` and ``μ`` ``(steps+1, N)`` (float64); broadcasts, attacked, affected
    ``(steps, N)`` and the attack mask (bool). For ``n = 2`` this is
    :func:`~platoon_design.simulation._plan.simulate_bytes`.

    Examples
    --------
    >>> from platoon_design.simulation._plan import simulate_bytes
    >>> general_bytes(6, 500, 2) == simulate_bytes(6, 500)
    True
    """
    return (steps + 1) * (n_states * (2 * n + 1) + n) * 8 + steps * (3 * n + 2)


def general_initial_state(initial_state, n: int, n_states: int) -> np.ndarray:
    """Absolute initial states ``(N+1, n_states)``, leader first.

    ``None`` gives :func:`paper_initial_state` ``(N)``; a state with the two columns
    ``[p, v]`` is extended with zeros (acceleration, ...); otherwise the shape must be
    ``(N+1, n_states)``.

    Examples
    --------
    >>> general_initial_state(None, 2, 3)
    array([[100.,  12.,   0.],
           [ 65.,  10.,   0.],
           [ 40.,   8.,   0.]])
    """
    x0 = (
        paper_initial_state(n)
        if initial_state is None
        else as_array("initial_state", initial_state)
    )
    if x0.shape == (n + 1, 2) and n_states > 2:
        x0 = np.hstack([x0, np.zeros((n + 1, n_states - 2))])
    if x0.shape != (n + 1, n_states):
        raise ValueError(
            f"initial_state must have shape ({n + 1}, {n_states}) or ({n + 1}, 2) (leader "
            f"first), got {x0.shape}"
        )
    return x0


def _attacked_gain(K: np.ndarray, gain_attack) -> np.ndarray:
    """``K_g``: the attack (20) on the velocity entry ``K[0, 1]``, the others unchanged."""
    Kg = K.copy()
    Kg[0, 1] = gain_attack.attacked_gain(K[:, :2])[0, 1]
    return Kg


def simulate_general(
    topology: Topology,
    gains,
    *,
    trigger,
    attack=None,
    steps: int = 500,
    initial_state=None,
    spacing: float = 20.0,
    switch=None,
    rng=None,
    leader=None,
    headway: float = 0.0,
    feedforward: str = "none",
    delay_steps: int = 0,
    filtered: bool = False,
    vehicles: Fleet | None = None,
):
    """Simulate a platoon of general LTI vehicles under a broadcast rule, an attack and
    topology switches.

    Parameters
    ----------
    topology : Topology
        Topology at ``t = 0`` (undirected or directed).
    gains : GainDesign
        A design for the model (its ``model`` fixes ``A``, ``B``; ``K`` is ``m×n``).
    trigger : StaticTrigger, DynamicTrigger, PeriodicTrigger or a triggering design
        The broadcast rule (scalar parameters or one per follower).
    attack : AttackSequence, AttackBudget or (sequence or budget, GainAttack), optional
        As in :func:`~platoon_design.simulation.simulate`; the gain attack acts on the
        velocity entry ``K[0, 1]`` (module docstring).
    steps : int, default 500
        Number of steps.
    initial_state : array_like, shape (N+1, n) or (N+1, 2), optional
        Absolute states, leader first; with two columns the further states start at 0.
        Default: :func:`paper_initial_state` ``(N)`` extended by zeros.
    spacing : float, default 20
        Desired spacing ``d`` (m).
    switch : TopologySwitch or sequence of them, optional
        Topology switches (each forces every vehicle to broadcast).
    rng : int or numpy.random.Generator, optional
        Used only to draw an attack sequence from a budget.
    leader : LeaderProfile, optional
        The leader's input ``w`` (its acceleration command: ``x_0⁺ = A x_0 + B w``; with an
        actuator lag the leader's acceleration follows it with the lag). Default: ``w = 0``.
    headway : float, default 0
        Time headway ``h`` (s): the desired gap to neighbour ``j`` is ``(i − j)(d + h v̂_i)``
        and its derivatives (``(i − j) h â_i`` for the velocity, when the model has an
        acceleration state), as :mod:`platoon_design.safety` analyses it.
    feedforward : {"none", "predecessor", "leader", "predecessor_acceleration"}, default "none"
        ``u_i = K q̂_i + u_{i−1}`` (``u_0 = w``), ``u_i = K q̂_i + w`` or
        ``u_i = K q̂_i + a_{i−1}`` (the predecessor's acceleration state; models with one)
        (one input only); delayed by ``delay_steps``.
    delay_steps : int, default 0
        Communication delay ``d`` (steps) of the feed-forward (``u_{i−1}(t − d)``,
        ``w(t − d)``) and of the leader's state received by pinned followers ``i ≥ 2``, which
        predict it over the delay with the model (``x̂_0(t) = A^d x_0(t − d)``); the other
        neighbours' states are not delayed. As :mod:`platoon_design.safety._loop` states it.
    filtered : bool, default False
        Ploeg et al.'s CACC form: the applied input is the state of ``h u̇ = −u + K q̂ + ff``
        (exact ZOH, ``u⁺ = a u + (1 − a)(K q̂ + ff)``, ``a = e^{−T/h}``, ``u(0) = 0``); needs
        ``headway > 0``.
    vehicles : Fleet, optional
        One model per vehicle, leader first (module docstring): a heterogeneous string. The
        models must have the states, inputs and sampling time of ``gains``'s model (which
        then only shapes ``K``). Default: every vehicle is ``gains.model``.

    Returns
    -------
    SimulationResult
        ``tracking_errors`` and ``states`` have ``n`` state columns; ``kv_attacked`` is the
        attacked velocity gain; ``vehicles`` the fleet.

    Raises
    ------
    TypeError, ValueError
        Bad input, with the argument named (validation shared with ``simulate``).
    NotSupportedError
        ``A e_1 ≠ e_1``, an attack on a model with several inputs, or an unknown trigger.
    ResourceLimitError
        The trajectories would not fit in memory (estimated before allocating).

    Examples
    --------
    >>> from platoon_design import PlatoonModel, Topology, design_gains
    >>> m = PlatoonModel.actuator_lag(0.2, tau=0.5)
    >>> t = Topology.predecessor_following(3)
    >>> x0 = [[0, 20], [-21, 20], [-39, 21], [-60, 19]]
    >>> r = simulate_general(t, design_gains(t, m), trigger=StaticTrigger(1e-4), steps=300,
    ...                      initial_state=x0)
    >>> r.tracking_errors.shape, bool(abs(r.tracking_errors[-1]).max() < 1e-3)
    ((301, 3, 3), True)

    Every follower its own lag (a :class:`~.fleet.Fleet`), the leader braking:

    >>> from platoon_design.simulation import LeaderProfile
    >>> from platoon_design.simulation.fleet import Fleet
    >>> fleet = Fleet.actuator_lag(0.2, tau=[0.5, 0.3, 0.7, 0.5])
    >>> x0 = [[0, 20], [-20, 20], [-40, 20], [-60, 20]]
    >>> r = simulate_general(t, design_gains(t, m), trigger=PeriodicTrigger(), steps=300,
    ...                      initial_state=x0, vehicles=fleet, leader=LeaderProfile.braking())
    >>> r.vehicles.n, round(r.min_gap, 2), bool(abs(r.tracking_errors[-1]).max() < 1e-9)
    (3, 19.71, True)
    """
    steps = _check_general(topology, gains, trigger, steps, vehicles)
    plan, sequence, Kg = _general_plan(
        topology, gains, trigger, attack, steps, spacing, switch, rng,
        leader=leader, headway=headway, feedforward=feedforward, delay_steps=delay_steps,
        filtered=filtered,
    )  # fmt: skip
    x0 = general_initial_state(initial_state, plan.n, plan.model.n_states)
    offsets = plan.offsets(plan.model.n_states)
    delta0 = x0[1:] - x0[0] - offsets  # δ, (N, n)
    stepper = _GeneralStepper(plan, delta0, Kg, x0[0], vehicles=vehicles)
    run = StepRun(plan, stepper, plan.attack_mask(sequence))
    delta = run.run(delta0)
    return _general_result(plan, sequence, x0, offsets, delta, run, Kg, vehicles)


@dataclass(frozen=True)
class _FixedGain:
    """A plain gain array with its model: :func:`simulate` on the paper's model with a delay
    or Ploeg's filter, which only this module runs."""

    K: np.ndarray
    model: object


def check_fleet(vehicles, model, n: int) -> Fleet | None:
    """``vehicles`` checked against the gains' ``model`` and the platoon size ``n``."""
    if vehicles is None:
        return None
    check_type("vehicles", vehicles, Fleet)
    if vehicles.n != n:
        raise ValueError(
            f"vehicles has {vehicles.n} followers (models for {vehicles.n + 1} vehicles, "
            f"leader first) but the topology has {n}"
        )
    m0 = vehicles.leader
    if m0.sampling_time != model.sampling_time or m0.B.shape != model.B.shape:
        raise ValueError(
            f"vehicles: the models have sampling_time={m0.sampling_time:g}, {m0.n_states} "
            f"states and {m0.n_inputs} inputs, but the gains are for sampling_time="
            f"{model.sampling_time:g}, {model.n_states} states and {model.n_inputs} inputs"
        )
    return vehicles


def _check_general(topology, gains, trigger, steps, vehicles=None) -> int:
    """The checks of :func:`simulate_general` before the plan; returns ``steps``."""
    from ..gains.synthesis import GainDesign

    if not isinstance(gains, (GainDesign, _FixedGain)):
        raise TypeError(
            "gains must be a GainDesign for a general vehicle model (it fixes A and B), got "
            f"{type(gains).__name__}"
        )
    if not isinstance(topology, Topology):
        raise TypeError(f"topology must be a Topology, got {type(topology).__name__}")
    check_design_size(gains, topology)
    model = gains.model
    check_fleet(vehicles, model, topology.n)
    if not model.offsets_invariant:
        raise NotSupportedError(
            "simulation in error coordinates needs A e_1 = e_1 (the position integrates, "
            "nothing feeds back on it), so that the spacing offsets pass through the dynamics"
        )
    if not isinstance(trigger, (StaticTrigger, DynamicTrigger, PeriodicTrigger)) and not hasattr(
        trigger, "scheme"
    ):
        raise _not_supported(f"trigger {type(trigger).__name__}")
    steps = check_int("steps", steps, low=1)
    n, nx = topology.n, model.n_states
    check_memory(
        f"steps={steps} (N={n}, n_states={nx})",
        general_bytes(n, steps, nx),
        "the trajectories of one run",
    )
    return steps


def _general_plan(topology, gains, trigger, attack, steps, spacing, switch, rng, **options):
    """``(plan, attack sequence, K_g)`` of :func:`simulate_general` (the attack validated);
    ``options``: ``leader``, ``headway``, ``feedforward`` of :func:`_plan`."""
    model = gains.model
    K = np.asarray(gains.K, dtype=float)
    sequence, gain_attack = _attack_single(attack, steps, model.sampling_time, _rng(rng))
    if gain_attack is not None and K.shape[0] != 1:
        raise NotSupportedError(
            f"attack on a model with {K.shape[0]} inputs: the gain attack (20) modifies the "
            "single velocity gain k_v, which is not defined for several inputs"
        )
    plan = _plan(
        topology, K, model, trigger, gain_attack, steps, spacing, switch, "predictor",
        "every_step", **options,
    )  # fmt: skip
    if (plan.feedforward != "none" or plan.delayed_or_filtered) and K.shape[0] != 1:
        raise NotSupportedError(
            f"feedforward={plan.feedforward!r}, delay_steps={plan.delay_steps}, "
            f"filtered={plan.filtered} on a model with {K.shape[0]} inputs: the received "
            "acceleration and the input filter are for one input"
        )
    Kg = K if gain_attack is None else _attacked_gain(K, gain_attack)
    return plan, sequence, Kg


def _general_result(plan, sequence, x0, offsets, delta, run, Kg, vehicles=None):
    """The :class:`SimulationResult` of :func:`simulate_general`: the leader by ``A`` (the
    fleet's ``A_0``), the followers ``x_i = δ_i + x_0 + d_i``."""
    from .result import SimulationResult

    steps, nx, A, B = plan.steps, plan.model.n_states, plan.model.A, plan.model.B
    if vehicles is not None:
        A, B = vehicles.leader.A, vehicles.leader.B
    x_lead = np.empty((steps + 1, nx))
    x_lead[0] = x0[0]
    if plan.leader_acc is None:
        for t in range(steps):
            x_lead[t + 1] = A @ x_lead[t]
    else:  # the leader's input w: x_0⁺ = A x_0 + B w
        Bw = plan.leader_acc[:, None] * B[:, 0]
        for t in range(steps):
            x_lead[t + 1] = A @ x_lead[t] + Bw[t]
    states = np.empty((steps + 1, plan.n + 1, nx))
    states[:, 0] = x_lead
    states[:, 1:] = delta + x_lead[:, None, :] + offsets[None]
    fields = plan.result_fields(sequence, kv_attacked=float(Kg[0, 1]))
    return SimulationResult(
        states=states,
        tracking_errors=delta,
        triggers=run.triggers,
        mu=run.mu,
        affected=run.affected,
        vehicles=vehicles,
        **fields,
    )


def _from_simulate(
    topology,
    gains,
    *,
    trigger,
    attack,
    steps,
    initial_state,
    spacing,
    switch,
    hold,
    control,
    rng,
    model,
    leader=None,
    headway=0.0,
    feedforward="none",
    delay_steps=0,
    filtered=False,
    vehicles=None,
):
    """:func:`~platoon_design.simulation.simulate` for a model other than the paper's (or for
    a delay, Ploeg's filter or per-vehicle models, which only this module runs): the
    options this module supports go to :func:`simulate_general`, the others raise."""
    from ..gains.synthesis import GainDesign
    from ..model import PlatoonModel
    from ._plan import _gain

    if vehicles is not None:
        check_type("vehicles", vehicles, Fleet)
        if model is not None:
            raise ValueError(
                "give either model or vehicles: with vehicles, every vehicle's model is the fleet's"
            )
        if not isinstance(gains, GainDesign):
            model = vehicles.leader  # a plain gain: shaped by the fleet's models
    if not isinstance(gains, GainDesign):
        if model is None or model.is_paper_model:
            gains = _FixedGain(*_gain(gains, model))
        else:  # a plain gain for the model given: K is (inputs, states)
            check_type("model", model, PlatoonModel)
            K = as_array("gains", gains)
            shape = (model.B.shape[1], model.n_states)
            if K.size != shape[0] * shape[1]:
                raise ValueError(
                    f"gains must have shape {shape} for the model {model!r}, got {K.shape}"
                )
            gains = _FixedGain(K.reshape(shape), model)
    if vehicles is None and model is not None and model != gains.model:
        raise ValueError(
            f"model {model} differs from the model the gains were designed for ({gains.model})"
        )
    for name, value, default in (("hold", hold, "predictor"), ("control", control, "every_step")):
        if value != default:
            raise _not_supported(f"simulate(..., {name}={value!r})")
    return simulate_general(
        topology,
        gains,
        trigger=trigger,
        attack=attack,
        steps=steps,
        initial_state=initial_state,
        spacing=spacing,
        switch=switch,
        rng=rng,
        leader=leader,
        headway=headway,
        feedforward=feedforward,
        delay_steps=delay_steps,
        filtered=filtered,
        vehicles=vehicles,
    )
