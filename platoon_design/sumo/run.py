r"""Run a design in SUMO: the toolbox's controller, SUMO's vehicles (through ``libsumo``).

At every step the toolbox's own step function — the broadcast rule, the hold, the attack and
the topology switches of :func:`platoon_design.simulation.simulate`, not a re-implementation —
decides who broadcasts and computes every follower's control ``u_i(t)``; the input is sent to
SUMO, SUMO moves the vehicles one step, and the positions and speeds SUMO reports become the
state the controller sees at the next step.

Fidelity levels
---------------
``model_lag=None`` — **(a) the exact ZOH double integrator.** SUMO's ballistic update
(``--step-method.ballistic``), speed mode 0 (no safety checks) and
``vehicle.setAcceleration(id, u_i, T)`` at every step give
``v⁺ = v + T u`` and ``p⁺ = p + T v + T² u/2``: the exact discretisation of ``p̈ = u`` under a
zero-order hold, ``B = [T²/2, T]ᵀ``. The toolbox's published model (1) has ``B = [0, T]ᵀ``
(no ``T²u/2`` in the position), so the two differ by that term; where the toolbox offers the
ZOH model, :func:`simulate` with it and :func:`simulate_sumo` agree to rounding.

``model_lag=τ`` — **(b) the CC model's engine.** SUMO's ``CC`` car-following model (Plexe)
receives ``u_i`` as its fixed controller acceleration and passes it through its first-order
lag engine model (``tauEngine = τ``; SUMO's ``FirstOrderLagModel``):
``a(t) = clamp(α min(u(t), max_accel) + (1 − α) a(t − 1), −max_decel, max_accel)`` with
``α = T/(τ + T)`` (SUMO caps the speed it plans at ``v + T·max_accel`` before the engine, then
the engine clamps its output), then ``v⁺ = v + T a``, ``p⁺ = p + T v + T² a/2`` (measured:
SUMO matches this recurrence to rounding, ``tests/sumo``). ``α = T/(τ+T)`` is the
backward-Euler discretisation of ``τ ȧ + a = u``. The toolbox's model has neither the lag nor
the limits: this is the robustness check, and it can fail.

Per-vehicle parameters (``vehicles=``, a :class:`~platoon_design.simulation.Fleet`): each
vehicle gets its own ``vType`` — ``length``, ``accel``, ``decel`` and ``tauEngine`` (the lag
``τ_i`` of a ``"lag"`` model, ``0`` for a double integrator) — with fidelity (b)'s engine
for every vehicle (``α_i = T/(τ_i + T)``; the lengths, accels and decels SUMO reports are
read back and checked at the start). A double-integrator design keeps its controller; a
design for the actuator-lag model (``K = [k_p, k_v, k_a]``) reads each vehicle's applied
acceleration from SUMO as its third state and predicts with the model SUMO's vehicles obey
(:func:`~platoon_design.sumo.engine_model` of each ``τ_i``), so the run equals
:func:`~platoon_design.simulation.simulate` with the fleet of those models to rounding.

In both levels SUMO vehicles never reverse (speed ``≥ 0``); :attr:`SumoResult.standstill`
flags where a speed reached ``0``, and :attr:`SumoResult.speed_clamped` where SUMO's floor
changed a step (a commanded negative speed: there the run is no longer a double integrator).
"""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import numpy as np

from .._checks import check_real
from ..model import PlatoonModel
from ..simulation.triggers import TopologySwitch
from ..topology import Topology
from ._errors import SumoBusyError, _import_libsumo
from ._folders import RunFolder
from ._inputs import (
    _check_options,
    _check_output_dir,
    _check_time,
    _fleet_options,
)
from ._loop import _build_result, _closed_loop, _prepare
from ._plants import _ReferencePlant, _SumoPlant
from .result import SumoResult
from .scenario import write_scenario

__all__ = ["simulate_sumo"]

#: libsumo runs one simulation per process: this lock refuses a second one.
_LOCK = threading.Lock()
#: Limits written to SUMO when the caller gives none ("no limit").
_NO_LIMIT = 1e4


def _run_in_sumo(
    libsumo,
    plan,
    x0,
    sequence,
    *,
    model_lag,
    max_accel,
    max_decel,
    vehicle_length,
    stop_at_collision,
    output_dir,
    fcd,
    deadline=None,
    controller=None,
):
    """Hold the lock, write the scenario, run the closed loop in SUMO and close it;
    returns ``(arrays, plant)``. Per-vehicle parameters are arrays ``(N+1,)``;
    ``controller``: the fleet a three-state controller predicts with."""
    T = plan.model.sampling_time
    lag = model_lag is not None
    per_vehicle = np.ndim(vehicle_length) > 0 or np.ndim(model_lag) > 0
    if not _LOCK.acquire(blocking=False):
        raise SumoBusyError(
            "a SUMO simulation is already running in this process (libsumo allows one at a "
            "time); wait for it to finish",
            cause="busy",
        )
    try:
        if libsumo.simulation.isLoaded():
            raise SumoBusyError(
                "a libsumo simulation started elsewhere is still loaded in this process; "
                "close it (libsumo.close()) first",
                cause="busy",
            )
        with RunFolder() as tmp:
            folder = tmp if output_dir is None else Path(output_dir)
            scenario = write_scenario(
                folder,
                x0,
                steps=plan.steps,
                sampling_time=T,
                vehicle_length=vehicle_length,
                model_lag=model_lag if lag else 0.0,
                max_accel=_NO_LIMIT if max_accel is None else max_accel,
                max_decel=_NO_LIMIT if max_decel is None else max_decel,
                emergency_decel=_NO_LIMIT,
                fcd=fcd,
            )
            expect = None
            if per_vehicle:  # read back from SUMO at the start: each vehicle got its type
                n1 = plan.n + 1
                expect = {
                    "length": np.broadcast_to(vehicle_length, (n1,)),
                    "accel": np.broadcast_to(_NO_LIMIT if max_accel is None else max_accel, (n1,)),
                    "decel": np.broadcast_to(_NO_LIMIT if max_decel is None else max_decel, (n1,)),
                }
            plant = _SumoPlant(
                libsumo, scenario, lag=lag, log=folder / "sumo.log",
                accel_state=plan.model.n_states == 3, expect=expect,
            )  # fmt: skip
            plant.T = T
            plant.stop_at_collision = stop_at_collision
            try:
                arrays = _closed_loop(
                    plan, x0, sequence, plant, deadline=deadline, vehicles=controller
                )
            finally:
                if libsumo.simulation.isLoaded():
                    libsumo.close()
    finally:
        _LOCK.release()
    return arrays, plant


# ---------------------------------------------------------------------------- public
def simulate_sumo(
    design,
    *,
    trigger,
    attack=None,
    switch: TopologySwitch | list[TopologySwitch] | None = None,
    steps: int = 500,
    model_lag: float | None = None,
    max_accel: float | None = None,
    max_decel: float | None = None,
    topology: Topology | None = None,
    model: PlatoonModel | None = None,
    initial_state=None,
    spacing: float = 20.0,
    hold: str = "predictor",
    control: str = "every_step",
    rng=None,
    vehicle_length: float = 4.0,
    emergency_decel: float = 9.0,
    stop_at_collision: bool = False,
    output_dir=None,
    fcd: bool = False,
    time_limit: float | None = 120.0,
    leader=None,
    headway: float = 0.0,
    feedforward: str = "none",
    delay_steps: int = 0,
    filtered: bool = False,
    vehicles=None,
) -> SumoResult:
    """Run a design in SUMO (``libsumo``, headless) and return what SUMO's vehicles did.

    The controller is the toolbox's: every step, the step function of
    :func:`~platoon_design.simulation.simulate` evaluates the broadcast rule, applies the hold
    and the attack and computes ``u_i(t)`` from the positions and speeds SUMO reported;
    ``u_i(t)`` is commanded to SUMO for one step. The road (one straight lane, built by
    ``netconvert``), the vehicles (SUMO's ``CC`` model) and SUMO's log live in a temporary
    folder that is removed afterwards, unless ``output_dir`` is given. ``netconvert`` runs
    once per road: its network is cached, content-addressed, in the user's cache folder and
    copied by later runs (:mod:`platoon_design.sumo._netcache`;
    ``PLATOON_DESIGN_SUMO_NET_CACHE=0`` switches that off).

    Fidelity, stated: ``model_lag=None`` is (a) the exact ZOH double integrator (ballistic
    update, speed mode 0, ``setAcceleration`` each step; it differs from the toolbox's model
    (1) by the ``T²u/2`` position term); ``model_lag=τ`` is (b) the ``CC`` model's
    first-order engine lag ``a = α min(u, max_accel) + (1 − α) a₋``, ``α = T/(τ+T)``, clamped
    to ``[−max_decel, max_accel]``. Details: :mod:`platoon_design.sumo.run`.

    Parameters
    ----------
    design : GainDesign, TriggeringDesign or array_like [kp, kv]
        The gain (and its model, ``T`` = SUMO's step length) and, by default, the topology;
        a plain gain needs ``topology`` (and ``model`` when ``T ≠ 0.2``). With ``vehicles``
        also a gain ``[k_p, k_v, k_a]`` of the actuator-lag model (a design for it or a plain
        array; ``T`` is then the fleet's).
    trigger : StaticTrigger, DynamicTrigger, PeriodicTrigger or a triggering design
        The broadcast rule, as for :func:`~platoon_design.simulation.simulate`.
    attack : AttackSequence, AttackBudget or (sequence or budget, GainAttack), optional
        As for :func:`~platoon_design.simulation.simulate`.
    switch : TopologySwitch or list of them, optional
        Topology switches (each forces every vehicle to broadcast).
    steps : int, default 500
        Number of steps.
    model_lag : float, optional
        ``None``: fidelity (a). A value ``τ ≥ 0`` (s): fidelity (b) with ``tauEngine = τ``.
    max_accel, max_decel : float, optional
        Acceleration limits of the engine model (fidelity (b) only; m/s², ``> 0``); ``None``
        means no limit.
    topology : Topology, optional
        Topology at ``t = 0``; default ``design``'s.
    model : PlatoonModel, optional
        Only with a plain gain array (a design fixes its model).
    initial_state : array_like, shape (N+1, 2), optional
        Absolute ``[p, v]``, leader first; default the paper's (N = 6). Speeds must be
        ``≥ 0`` (SUMO vehicles do not reverse).
    spacing : float, default 20
        Desired spacing ``d`` (m).
    hold : {"predictor", "zoh"}
        Estimate hold (see :func:`~platoon_design.simulation.simulate`).
    control : {"every_step", "held"}
        Control update (see :func:`~platoon_design.simulation.simulate`).
    rng : int or numpy.random.Generator, optional
        Draws an attack sequence from a budget.
    vehicle_length : float, default 4
        Length of every vehicle (m); the gaps are bumper to bumper.
    emergency_decel : float, default 9
        Deceleration (m/s²) beyond which a step counts as emergency braking.
    stop_at_collision : bool, default False
        End the run at the first step SUMO reports a collision (the result then covers the
        steps up to it); otherwise vehicles drive on through each other (SUMO's
        ``collision.action warn``) and a diverging platoon eventually leaves the road.
    output_dir : path-like, optional
        Keep the scenario (``road.net.xml``, ``platoon.rou.xml``, ``platoon.sumocfg`` that
        opens in ``sumo-gui``, ``sumo.log``) in this folder instead of a temporary one.
    fcd : bool, default False
        Also write SUMO's floating-car-data trace ``platoon.fcd.xml`` (needs ``output_dir``).
    time_limit : float or None, default 120
        Seconds the run may take: refused up front
        (:class:`~platoon_design.errors.ResourceLimitError` naming ``steps`` or ``N``) when SUMO's estimated time exceeds it (SUMO inserts the
        vehicles of one lane in ``O(N²)``), stopped with a :class:`SumoError`
        (``cause="time limit"``) when the run takes longer after all; ``None``: no limit.
    leader : LeaderProfile, optional
        The leader's manoeuvre: its acceleration is commanded to SUMO each step (through
        the engine model with fidelity (b)); default: constant speed (``a = 0``).
    headway, feedforward, delay_steps, filtered
        Time headway, feed-forward, communication delay and Ploeg's input filter of the
        controller, as for :func:`~platoon_design.simulation.simulate` (the headway term and
        the zoh hold use SUMO's leader state; a delay or the filter needs the predictor hold).
    vehicles : Fleet, optional
        Per-vehicle models and SUMO parameters, leader first
        (:class:`~platoon_design.simulation.Fleet`): each vehicle its own ``vType`` with its
        lag (``tauEngine``), ``length``, ``accel`` and ``decel`` (the fleet's, or the scalar
        ``vehicle_length``, ``max_accel``, ``max_decel`` where it gives none); fidelity (b)
        for every vehicle (``model_lag`` is not given). Module docstring of
        :mod:`platoon_design.sumo.run`.

    Returns
    -------
    SumoResult
        A :class:`~platoon_design.simulation.SimulationResult` (states from SUMO) with SUMO's
        gaps, collisions, emergency braking and applied accelerations.

    Raises
    ------
    TypeError, ValueError
        Bad input, with the argument named (as :func:`~platoon_design.simulation.simulate`);
        also vehicles that start out of platoon order or overlapping, ``spacing`` not above
        ``vehicle_length``, and an ``output_dir`` that is a file or cannot be written.
    ResourceLimitError
        The run's arrays would not fit in the memory this process may use, or its estimated
        time exceeds ``time_limit`` (message names the argument and the estimate).
    SumoBusyError
        Another ``libsumo`` simulation is running in this process.
    SumoError
        ``netconvert`` or SUMO failed, or a vehicle left the road; ``cause`` names the stage.
    SumoNotInstalledError
        ``libsumo``/``eclipse-sumo`` are missing (``pip install 'platoon_design[sumo]'``).

    Examples
    --------
    >>> import math
    >>> from platoon_design import Topology, design_gains
    >>> from platoon_design.simulation import StaticTrigger, simulate
    >>> topo = Topology.bidirectional(6)
    >>> gd = design_gains(topo, xi=math.sqrt(0.98))
    >>> res = simulate_sumo(gd, trigger=StaticTrigger(1e-3), steps=50)
    >>> res.states.shape, res.fidelity, res.collided
    ((51, 7, 2), 'zoh', False)
    >>> lagged = simulate_sumo(gd, trigger=StaticTrigger(1e-3), steps=50, model_lag=0.5)
    >>> lagged.fidelity, bool(abs(lagged.states - res.states).max() > 1e-3)
    ('lag', True)
    """
    plan, x0, sequence = _prepare(
        design, topology, model, trigger, attack, switch, steps, initial_state, spacing, hold,
        control, rng, leader=leader, headway=headway, feedforward=feedforward,
        delay_steps=delay_steps, filtered=filtered, vehicles=vehicles,
    )  # fmt: skip
    T = plan.model.sampling_time
    fleet = None
    if vehicles is not None:
        taus, lengths, acc, dec, fleet = _fleet_options(
            vehicles, plan, model_lag=model_lag, max_accel=max_accel, max_decel=max_decel,
            vehicle_length=vehicle_length,
        )  # fmt: skip
    model_lag, max_accel, max_decel, vehicle_length, emergency_decel = _check_options(
        T,
        x0,
        model_lag=model_lag if fleet is None else 0.0,
        max_accel=max_accel,
        max_decel=max_decel,
        vehicle_length=vehicle_length if fleet is None else float(lengths.max()),
        emergency_decel=emergency_decel,
        stop_at_collision=stop_at_collision,
        output_dir=output_dir,
        fcd=fcd,
        spacing=plan.spacing,
    )
    time_limit = _check_time(plan.n, plan.steps, time_limit)
    _check_output_dir(output_dir)
    lag = model_lag is not None
    started = time.perf_counter()
    controller = None
    if fleet is not None:
        from ._loop import engine_fleet

        controller = engine_fleet(fleet, T) if plan.model.n_states == 3 else None
    arrays, plant = _run_in_sumo(
        _import_libsumo(),
        plan,
        x0,
        sequence,
        model_lag=model_lag if fleet is None else taus,
        max_accel=max_accel if fleet is None else acc,
        max_decel=max_decel if fleet is None else dec,
        vehicle_length=vehicle_length if fleet is None else lengths,
        stop_at_collision=stop_at_collision,
        output_dir=output_dir,
        fcd=fcd,
        deadline=None if time_limit is None else started + time_limit,
        controller=controller,
    )
    if fleet is not None:  # the lags and limits are per vehicle: the result's fleet has them
        arrays["vehicles"] = fleet
        vehicle_length, model_lag = float(np.asarray(vehicle_length).max()), float(taus.max())
    return _build_result(
        plan,
        sequence,
        arrays,
        plant,
        fidelity="lag" if lag else "zoh",
        model_lag=float(model_lag) if lag else 0.0,
        max_accel=None if not lag else max_accel,
        max_decel=None if not lag else max_decel,
        emergency_decel=emergency_decel,
        vehicle_length=vehicle_length,
    )


def run_reference(
    design,
    *,
    trigger,
    plant: str = "zoh",
    attack=None,
    switch=None,
    steps: int = 500,
    model_lag: float = 0.0,
    max_accel: float | None = None,
    max_decel: float | None = None,
    topology: Topology | None = None,
    model: PlatoonModel | None = None,
    initial_state=None,
    spacing: float = 20.0,
    hold: str = "predictor",
    control: str = "every_step",
    rng=None,
    vehicle_length: float = 4.0,
    emergency_decel: float = 9.0,
    leader=None,
    headway: float = 0.0,
    feedforward: str = "none",
    delay_steps: int = 0,
    filtered: bool = False,
) -> SumoResult:
    """The same closed loop with a numpy plant instead of SUMO (the reference SUMO is checked against).

    Parameters
    ----------
    design, trigger, attack, switch, steps, topology, model, initial_state, spacing, hold, control, rng
        As for :func:`simulate_sumo`.
    plant : {"zoh", "model"}
        ``"zoh"``: the exact ZOH double integrator with the engine model of fidelity (b)
        (``model_lag``, limits; ``model_lag=0`` and no limits is fidelity (a));
        ``"model"``: the toolbox's model (1) (then the run equals
        :func:`~platoon_design.simulation.simulate`).
    model_lag : float, default 0
        Engine lag ``τ`` (s) of the ``"zoh"`` plant.
    max_accel, max_decel : float, optional
        Engine limits of the ``"zoh"`` plant.
    vehicle_length, emergency_decel, leader, headway, feedforward, delay_steps, filtered
        As for :func:`simulate_sumo`.

    Returns
    -------
    SumoResult
        With ``sumo_version="numpy reference"`` and no collisions reported.

    Examples
    --------
    >>> import math
    >>> from platoon_design import Topology, design_gains
    >>> from platoon_design.simulation import PeriodicTrigger, simulate
    >>> topo = Topology.bidirectional(6)
    >>> gd = design_gains(topo, xi=math.sqrt(0.98))
    >>> ref = run_reference(gd, trigger=PeriodicTrigger(), plant="model", steps=100)
    >>> tb = simulate(topo, gd, trigger=PeriodicTrigger(), steps=100)
    >>> bool(abs(ref.states - tb.states).max() < 1e-9)
    True
    """
    if plant not in ("zoh", "model"):
        raise ValueError(f"plant must be 'zoh' or 'model', got {plant!r}")
    plan, x0, sequence = _prepare(
        design, topology, model, trigger, attack, switch, steps, initial_state, spacing, hold,
        control, rng, leader=leader, headway=headway, feedforward=feedforward,
        delay_steps=delay_steps, filtered=filtered,
    )  # fmt: skip
    model_lag = check_real("model_lag", model_lag, low=0.0)
    ma = math.inf if max_accel is None else check_real("max_accel", max_accel, low=0.0)
    md = math.inf if max_decel is None else check_real("max_decel", max_decel, low=0.0)
    T = plan.model.sampling_time
    p = _ReferencePlant(x0, T, kind=plant, tau=model_lag, max_accel=ma, max_decel=md)
    arrays = _closed_loop(plan, x0, sequence, p)
    lagged = model_lag > 0 or max_accel is not None or max_decel is not None
    return _build_result(
        plan,
        sequence,
        arrays,
        p,
        fidelity="lag" if lagged else "zoh",
        model_lag=model_lag,
        max_accel=max_accel if lagged else None,
        max_decel=max_decel if lagged else None,
        emergency_decel=check_real("emergency_decel", emergency_decel, low=0.0, low_open=True),
        vehicle_length=check_real("vehicle_length", vehicle_length, low=0.0, low_open=True),
    )
