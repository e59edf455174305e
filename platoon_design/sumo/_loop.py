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
):
    """Validate like :func:`simulate`; returns ``(plan, x0, sequence)``."""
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
    if A.shape != (2, 2) or not np.allclose(A, [[1.0, T], [0.0, 1.0]], rtol=0, atol=1e-12):
        raise NotSupportedError(
            "simulate_sumo drives SUMO vehicles, which are double integrators: the design's "
            f"model must be one (kind 'euler' or 'zoh'), got {m!r}; an engine lag is "
            "model_lag= (fidelity (b))"
        )
    K, model = _gain(gains, model)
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


def _closed_loop(plan, x0: np.ndarray, sequence, plant, *, deadline: float | None = None):
    """Drive ``plant`` with the toolbox's step function (:class:`StepRun`); returns the arrays
    and the fields of a result. Past ``deadline`` (a :func:`time.perf_counter` value) the run
    stops with a :class:`~platoon_design.sumo.SumoError` (``cause="time limit"``)."""
    n, steps = plan.n, plan.steps
    offsets = plan.offsets()
    X = np.empty((steps + 1, n + 1, 2))
    X[0] = plant.start()
    delta0 = X[0, 1:] - X[0, 0] - offsets
    general = plan.delayed_or_filtered  # a delay or Ploeg's filter: the general model's step
    if general:
        from ..simulation.general import _attacked_gain, _GeneralStepper

        Kg = plan.K if plan.gain_attack is None else _attacked_gain(plan.K, plan.gain_attack)
        stepper = _GeneralStepper(plan, delta0.copy(), Kg, X[0, 0])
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
    gaps = X[:, :-1, 0] - X[:, 1:, 0] - vehicle_length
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
