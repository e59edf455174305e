"""The closed loop of :mod:`platoon_design.sumo.run`: validation like
:func:`~platoon_design.simulation.simulate`, the
toolbox's step function driving a plant, and the :class:`~platoon_design.sumo.SumoResult` assembled from its arrays."""

from __future__ import annotations

import numpy as np

from .._checks import check_int, check_type
from ..errors import NotSupportedError
from ..model import PlatoonModel
from ..simulation import engine as _engine
from ..synthesis import GainDesign
from ..topology import Topology
from .result import SumoResult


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
    rng = _engine._rng(rng)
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
    K, model = _engine._gain(gains, model)
    sequence, gain_attack = _engine._attack_single(attack, steps, model.sampling_time, rng)
    plan = _engine._plan(
        topology, K, model, trigger, gain_attack, steps, spacing, switch, hold, control
    )
    x0 = _engine._initial(initial_state, plan.n)[0]
    return plan, x0, sequence


def _closed_loop(plan, x0: np.ndarray, sequence, plant):
    """Drive ``plant`` with the toolbox's step function; returns the arrays of a result."""
    n, steps = plan.n, plan.steps
    offsets = np.zeros((n, 2))
    offsets[:, 0] = -plan.spacing * np.arange(1, n + 1)
    X = np.empty((steps + 1, n + 1, 2))
    X[0] = plant.start()
    delta0 = X[0, 1:] - X[0, 0] - offsets
    st = _engine._Stepper(plan, delta0[None], np.array([X[0, 0, 1]]))
    topos, idx = plan.topology_schedule()
    Hs = [_engine._h_operator(tp) for tp in topos]
    att_mask = None if sequence is None else np.asarray(sequence.mask[:steps])
    attacked = None if att_mask is None else att_mask[:, None] & plan.targets[None, :]
    stops = None if att_mask is None else _engine.stop_steps(att_mask[:, None])
    forced = plan.forced_steps()
    is_forced = np.zeros(steps, dtype=bool)
    is_forced[forced] = True
    triggers = np.empty((steps, n), dtype=bool)
    affected = np.empty((steps, n), dtype=bool)
    U = np.empty((steps, n))
    mu = None
    if st.dynamic:
        mu = np.empty((steps + 1, n))
        mu[0] = st.mu[:, 0]
    u_all = np.zeros(n + 1)  # the leader (row 0) is commanded a = 0
    done = 0
    for t in range(steps):
        att_t = None if attacked is None else attacked[t][:, None]
        S, aff = st.step(
            t, Hs[idx[t]], bool(is_forced[t]), att_t, None if stops is None else stops[t]
        )
        triggers[t] = S[:, 0]
        affected[t] = aff[:, 0]
        U[t] = st.U[:, 0]
        u_all[1:] = U[t]
        X[t + 1] = plant.advance(u_all)
        done = t + 1
        # the plant's state replaces the step function's own propagation; the estimates
        # (δ̂ = δ + e) are those of the hold, so e absorbs the difference
        d = X[t + 1, 1:] - X[t + 1, 0] - offsets
        st.Ep[:, 0] += st.Dp[:, 0] - d[:, 0]
        st.Ev[:, 0] += st.Dv[:, 0] - d[:, 1]
        st.Dp[:, 0] = d[:, 0]
        st.Dv[:, 0] = d[:, 1]
        if mu is not None:
            mu[t + 1] = st.mu[:, 0]
        if plant.stop:
            break
    if done < steps:  # stopped at a collision: keep steps 0..done
        X, triggers, affected, U = X[: done + 1], triggers[:done], affected[:done], U[:done]
        mu = None if mu is None else mu[: done + 1]
        att_mask = None if att_mask is None else att_mask[:done]
        attacked = None if attacked is None else attacked[:done]
        forced = forced[forced < done]
    delta = X[:, 1:] - X[:, :1] - offsets[None]
    return {
        "steps": done,
        "states": X,
        "tracking_errors": delta,
        "triggers": triggers,
        "mu": mu,
        "attack_mask": np.zeros(steps, dtype=bool) if att_mask is None else att_mask.copy(),
        "attacked": np.zeros((steps, n), dtype=bool) if attacked is None else attacked,
        "affected": affected,
        "delta_star": int(st.lag[0]) * plan.model.sampling_time,
        "forced_steps": tuple(int(s) for s in forced),
        "commanded": U,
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
    T = plan.model.sampling_time
    X = arrays["states"]
    gaps = X[:, :-1, 0] - X[:, 1:, 0] - vehicle_length
    acc = np.diff(X[:, 1:, 1], axis=0) / T
    return SumoResult(
        states=X,
        tracking_errors=arrays["tracking_errors"],
        triggers=arrays["triggers"],
        mu=arrays["mu"],
        attack_mask=arrays["attack_mask"],
        attacked=arrays["attacked"],
        affected=arrays["affected"],
        delta_star=arrays["delta_star"],
        forced_steps=arrays["forced_steps"],
        topology=plan.topology,
        switches=tuple(s for s in plan.switches if s.at_step < arrays["steps"]),
        K=plan.K.copy(),
        kv_attacked=plan.kv_attacked,
        trigger=plan.trigger,
        sequence=sequence,
        gain_attack=plan.gain_attack,
        steps=arrays["steps"],
        sampling_time=T,
        spacing=plan.spacing,
        hold=plan.hold,
        control=plan.control,
        gaps=gaps,
        commanded=arrays["commanded"],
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
