"""The closed loop of :mod:`platoon_design.sumo.run`: validation like
:func:`~platoon_design.simulation.simulate`, the toolbox's step function driving a plant (the
engine's per-step API :class:`~platoon_design.simulation._drive.StepRun`), and the
:class:`~platoon_design.sumo.SumoResult` assembled from its arrays."""

from __future__ import annotations

import time

import numpy as np

from .._checks import check_int, check_type
from ..errors import NotSupportedError
from ..gains.synthesis import GainDesign
from ..model import PlatoonModel
from ..simulation._drive import StepRun
from ..simulation._plan import _attack_single, _gain, _plan, _rng, check_memory, simulate_bytes
from ..simulation.fleet import Fleet
from ..simulation.initial import _initial
from ..topology import Topology
from ._errors import SumoError
from .result import SumoResult

#: Memory SUMO itself needs per vehicle (measured: about 8 KiB; twice that), bytes.
_SUMO_BYTES_PER_VEHICLE = 16 * 1024


def run_bytes(n: int, steps: int) -> int:
    """Memory of one SUMO (or reference) run, estimated before allocating: the arrays of
    :func:`~platoon_design.simulation.simulate`, the absolute states, commands, gaps,
    accelerations and flags of the :class:`SumoResult` (about ten ``(steps+1) × (N+1)``
    float64 arrays in all) and SUMO's own vehicles."""
    return (
        simulate_bytes(n, steps)
        + (steps + 1) * (n + 1) * (2 * 8 + 5 * 8 + 2)
        + (n + 1) * _SUMO_BYTES_PER_VEHICLE
    )


def _prepare(
    design,
    topology,
    model,
    trigger,
    attack,
    switch,
    steps,
    initial_state,
    spacing,
    hold,
    control,
    rng,
    *,
    leader=None,
    headway=0.0,
    feedforward="none",
    delay_steps=0,
    filtered=False,
    vehicles=None,
):
    """Validate like :func:`simulate`; returns ``(plan, x0, sequence)``. With ``vehicles`` and
    a gain for the actuator-lag model (three entries), the plan's model is the leader's
    :func:`~._plants.engine_model` (the controller reads ``[p, v, a]``)."""
    gains = getattr(design, "gain_design", design)
    if isinstance(gains, GainDesign):
        topology = gains.topology if topology is None else topology
    elif topology is None:
        raise TypeError(
            "design must be a GainDesign, a triggering design (with .gain_design), or a gain "
            "array [kp, kv] together with topology="
        )
    check_type("topology", topology, Topology)
    steps = check_int("steps", steps, low=1)
    rng = _rng(rng)
    m = gains.model if isinstance(gains, GainDesign) else model
    m = PlatoonModel() if m is None else m
    check_type("model", m, PlatoonModel)
    T = m.sampling_time
    A = np.asarray(m.A, dtype=float)
    three = vehicles is not None and (
        m.n_states == 3 if isinstance(gains, GainDesign) else np.size(gains) == 3
    )
    if three:  # a controller of the lag model: it reads SUMO's [p, v, a]
        engines = engine_fleet(vehicles, vehicles.sampling_time)
        if isinstance(gains, GainDesign) and m.sampling_time != engines.sampling_time:
            raise ValueError(
                f"vehicles have sampling_time={engines.sampling_time:g} but the design "
                f"{m.sampling_time:g}"
            )
        if model is not None:
            raise ValueError("give either model or vehicles (the fleet fixes the models)")
        K, model = np.asarray(getattr(gains, "K", gains), dtype=float).reshape(1, 3), engines.leader
    elif A.shape != (2, 2) or not np.allclose(A, [[1.0, T], [0.0, 1.0]], rtol=0, atol=1e-12):
        raise NotSupportedError(
            "simulate_sumo drives SUMO vehicles, which are double integrators: the design's "
            f"model must be one (kind 'euler' or 'zoh'), got {m!r}; an engine lag is "
            "model_lag= (fidelity (b)), per-vehicle lags and a controller of the lag model "
            "are vehicles= (a Fleet)"
        )
    else:
        K, model = _gain(gains, model)
    if vehicles is not None:
        if vehicles.n != topology.n:
            raise ValueError(
                f"vehicles has {vehicles.n} followers but the topology has {topology.n}"
            )
        if vehicles.sampling_time != model.sampling_time:
            raise ValueError(
                f"vehicles have sampling_time={vehicles.sampling_time:g} but the design "
                f"{model.sampling_time:g} (SUMO's step)"
            )
    check_memory(
        f"steps={steps} (N={topology.n})",
        run_bytes(topology.n, steps),
        "the trajectories of one SUMO run",
    )
    sequence, gain_attack = _attack_single(attack, steps, model.sampling_time, rng)
    plan = _plan(
        topology, K, model, trigger, gain_attack, steps, spacing, switch, hold, control,
        leader=leader, headway=headway, feedforward=feedforward, delay_steps=delay_steps,
        filtered=filtered,
    )  # fmt: skip
    if plan.delayed_or_filtered and plan.hold != "predictor":
        raise NotSupportedError(
            f"hold={plan.hold!r} with delay_steps or filtered: the delayed loop runs with the "
            "predictor hold"
        )
    x0 = _initial(initial_state, plan.n)[0]
    return plan, x0, sequence


def engine_fleet(vehicles: Fleet, T: float) -> Fleet:
    """The fleet as SUMO drives it: each vehicle the :func:`~._plants.engine_model` of its lag
    (``tauEngine``: ``τ_i`` of a ``"lag"`` model, ``0`` for a double integrator), the SUMO
    parameters kept. Other models are a :class:`NotSupportedError` (SUMO's vehicles are
    these)."""
    from ._plants import engine_model
    from ._vtypes import fleet_lags

    return Fleet(
        tuple(engine_model(T, t) for t in fleet_lags(vehicles)),
        length=vehicles.length, max_accel=vehicles.max_accel, max_decel=vehicles.max_decel,
    )  # fmt: skip


def _closed_loop(
    plan, x0: np.ndarray, sequence, plant, *, deadline: float | None = None, vehicles=None
):
    """Drive ``plant`` with the toolbox's step function (:class:`StepRun`); returns the arrays
    and the fields of a result. Past ``deadline`` (a :func:`time.perf_counter` value) the run
    stops with a :class:`~platoon_design.sumo.SumoError` (``cause="time limit"``).
    ``vehicles``: the fleet the controller predicts with (its models of SUMO's vehicles)
    when the plan's model has three states ``[p, v, a]``."""
    n, steps = plan.n, plan.steps
    nx = plan.model.n_states
    offsets = plan.offsets(nx)
    X = np.empty((steps + 1, n + 1, nx))
    X[0] = plant.start()
    delta0 = X[0, 1:] - X[0, 0] - offsets
    # a delay, Ploeg's filter or the lag model's controller: the general model's step
    general = plan.delayed_or_filtered or nx != 2
    if general:
        from ..simulation._general_step import _GeneralStepper
        from ..simulation.general import _attacked_gain

        Kg = plan.K if plan.gain_attack is None else _attacked_gain(plan.K, plan.gain_attack)
        fleet = vehicles if nx != 2 else None
        stepper = _GeneralStepper(plan, delta0.copy(), Kg, X[0, 0], vehicles=fleet)
        run = StepRun(plan, stepper, plan.attack_mask(sequence))
    else:
        run = StepRun.double_integrator(plan, delta0, X[0, 0, 1], plan.attack_mask(sequence))
    U = np.empty((steps, n))
    u_all = np.zeros(n + 1)  # the leader (row 0) is commanded its manoeuvre (default a = 0)
    acc = plan.leader_acc
    v0 = None
    done = 0
    for t in range(steps):
        run.step(t)
        U[t] = run.u
        u_all[1:] = U[t]
        if acc is not None:
            u_all[0] = acc[t]
        X[t + 1] = plant.advance(u_all)
        done = t + 1
        # the plant's state replaces the step function's own propagation (and, when the
        # leader manoeuvres or the spacing has a headway, the leader's speed)
        if general:
            v0 = X[t + 1, 0]  # the leader's whole state
        elif not plan.standard:
            v0 = X[t + 1, 0, 1]
        run.replace_state(X[t + 1, 1:] - X[t + 1, 0] - offsets, v0)
        if plant.stop:
            break
        if deadline is not None and t % 64 == 63 and time.perf_counter() > deadline:
            raise SumoError(
                f"the run passed its time limit after {done} of {steps} steps; nothing is "
                "returned (give a larger time_limit, or None, or fewer steps)",
                cause="time limit",
            )
    mu = None if run.mu is None else run.mu[: done + 1]
    return {
        "states": X[: done + 1],
        "tracking_errors": X[: done + 1, 1:] - X[: done + 1, :1] - offsets[None],
        "triggers": run.triggers[:done],
        "mu": mu,
        "affected": run.affected[:done],
        "commanded": U[:done],
        **plan.result_fields(sequence, steps=done, lag=run.lag),
    }


def _build_result(
    plan,
    sequence,
    arrays,
    plant,
    *,
    fidelity,
    model_lag,
    max_accel,
    max_decel,
    emergency_decel,
    vehicle_length,
) -> SumoResult:
    """The :class:`SumoResult` of a run: the fields of :func:`_closed_loop` (``arrays``, which
    already hold ``sequence``) and the plant's gaps, accelerations and collisions."""
    T = plan.model.sampling_time
    X = arrays["states"]
    fleet = arrays.get("vehicles")
    lengths = vehicle_length if fleet is None or fleet.length is None else fleet.length[:-1]
    gaps = X[:, :-1, 0] - X[:, 1:, 0] - lengths  # the rear of the vehicle ahead
    acc = np.diff(X[:, 1:, 1], axis=0) / T
    return SumoResult(
        **arrays,
        gaps=gaps,
        accelerations=acc,
        collisions=tuple(plant.collisions),
        emergency_braking=acc < -emergency_decel,
        standstill=X[:, 1:, 1] <= 0.0,
        fidelity=fidelity,
        model_lag=model_lag,
        max_accel=max_accel,
        max_decel=max_decel,
        emergency_decel=emergency_decel,
        vehicle_length=vehicle_length,
        sumo_version=plant.version,
    )
