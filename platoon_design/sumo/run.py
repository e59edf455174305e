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

In both levels SUMO vehicles never reverse (speed ``≥ 0``); :attr:`SumoResult.standstill`
flags where a speed reached ``0``, after which the run is no longer a double integrator.
"""

from __future__ import annotations

import math
import os
import tempfile
import threading
from pathlib import Path

import numpy as np

from .._checks import check_int, check_real, check_type
from ..errors import NotSupportedError
from ..model import PlatoonModel
from ..simulation import engine as _engine
from ..simulation.triggers import TopologySwitch
from ..synthesis import GainDesign
from ..topology import Topology
from ._errors import SumoBusyError, SumoError, _import_libsumo
from .result import SumoResult
from .scenario import Scenario, write_scenario

__all__ = ["simulate_sumo"]

#: libsumo runs one simulation per process: this lock refuses a second one.
_LOCK = threading.Lock()
#: Limits written to SUMO when the caller gives none ("no limit").
_NO_LIMIT = 1e4
#: SUMO tracks time in milliseconds.
_TIME_RESOLUTION = 1e-3
#: libsumo variable ids of the subscription.
_VAR_LANEPOSITION = 0x56
_VAR_SPEED = 0x40


# ---------------------------------------------------------------------------- plants
class _SumoPlant:
    """SUMO as the plant: ``advance(u)`` commands one step and returns the absolute states."""

    def __init__(self, libsumo, scenario: Scenario, *, lag: bool, log: Path):
        self.ls = libsumo
        self.sc = scenario
        self.lag = lag
        self.ids = scenario.vehicle_ids
        self.log = log
        self.step = 0
        self.collisions: list[tuple[int, int, int]] = []
        self.version = ""
        self.stop = False
        self.stop_at_collision = False

    def _fail(self, what: str, exc: Exception) -> SumoError:
        tail = ""
        if self.log.exists():
            tail = self.log.read_text(errors="replace").strip()[-400:]
        msg = f"SUMO failed at {what}: {exc}" + (f" (SUMO log: {tail})" if tail else "")
        return SumoError(msg, cause="start" if what == "start" else "step")

    def start(self) -> np.ndarray:
        ls = self.ls
        cmd = [
            "sumo",
            "-c",
            str(self.sc.config),
            "--no-step-log",
            "true",
            "--no-warnings",
            "true",
            "--log",
            str(self.log),
            "--seed",
            "0",
        ]
        try:
            ls.start(cmd)
            self.version = str(ls.getVersion()[1])
            ls.simulationStep()  # inserts every vehicle at its departPos / departSpeed
            present = set(ls.vehicle.getIDList())
            missing = [v for v in self.ids if v not in present]
            if missing:
                raise SumoError(f"SUMO did not insert vehicles {missing} at t = 0", cause="start")
            for v in self.ids:
                ls.vehicle.subscribe(v, [_VAR_LANEPOSITION, _VAR_SPEED])
                if self.lag:
                    ls.vehicle.setParameter(v, "carFollowModel.ccac", "1")  # ACC, fixed accel
                else:
                    ls.vehicle.setSpeedMode(v, 0)
        except SumoError:
            raise
        except Exception as exc:  # libsumo.TraCIException, FatalTraCIError, ...
            raise self._fail("start", exc) from exc
        return self._read(direct=True)

    def _read(self, *, direct: bool = False) -> np.ndarray:
        ls = self.ls
        if direct:
            res = {
                v: {
                    _VAR_LANEPOSITION: ls.vehicle.getLanePosition(v),
                    _VAR_SPEED: ls.vehicle.getSpeed(v),
                }
                for v in self.ids
            }
        else:
            res = ls.vehicle.getAllSubscriptionResults()
        x = np.empty((len(self.ids), 2))
        for i, v in enumerate(self.ids):
            r = res.get(v)
            if r is None:
                raise SumoError(
                    f"vehicle {v} is no longer in the SUMO simulation at step {self.step} "
                    f"(it left the {self.sc.road_length:g} m road or was removed)",
                    cause="left road",
                )
            x[i, 0] = r[_VAR_LANEPOSITION] - self.sc.offset
            x[i, 1] = r[_VAR_SPEED]
        return x

    def advance(self, u: np.ndarray) -> np.ndarray:
        ls, T = self.ls, self.T
        try:
            if self.lag:
                for v, a in zip(self.ids, u, strict=True):
                    ls.vehicle.setParameter(v, "carFollowModel.ccfa", f"1:{float(a)!r}")
            else:
                for v, a in zip(self.ids, u, strict=True):
                    ls.vehicle.setAcceleration(v, float(a), T)
            ls.simulationStep()
            self.step += 1
            for c in ls.simulation.getCollisions():
                self.collisions.append((self.step, _label(c.collider), _label(c.victim)))
            if self.collisions and self.stop_at_collision:
                self.stop = True
        except SumoError:
            raise
        except Exception as exc:
            raise self._fail(f"step {self.step}", exc) from exc
        return self._read()


class _ReferencePlant:
    """The plants SUMO is checked against, in numpy (tests and docs).

    ``kind="zoh"``: the exact ZOH double integrator with SUMO's engine model (lag ``tau``,
    clamp to ``[−max_decel, max_accel]``); ``kind="model"``: the toolbox's model (1),
    ``p⁺ = p + Tv``, ``v⁺ = v + Tu``.
    """

    def __init__(self, x0, T, *, kind="zoh", tau=0.0, max_accel=math.inf, max_decel=math.inf):
        self.x = np.array(x0, dtype=float)
        self.T, self.kind = T, kind
        self.alpha = T / (tau + T)
        self.a = np.zeros(len(self.x))
        self.lo, self.hi = -max_decel, max_accel
        self.collisions: list = []
        self.version = "numpy reference"
        self.stop = False

    def start(self) -> np.ndarray:
        return self.x.copy()

    def advance(self, u: np.ndarray) -> np.ndarray:
        T, x = self.T, self.x
        if self.kind == "model":
            x[:, 0] += T * x[:, 1]
            x[:, 1] += T * u
            return x.copy()
        u = np.minimum(u, self.hi)  # SUMO caps the speed it plans by accel before the engine
        self.a = np.clip(self.alpha * u + (1.0 - self.alpha) * self.a, self.lo, self.hi)
        x[:, 0] += T * x[:, 1] + 0.5 * T * T * self.a
        x[:, 1] += T * self.a
        return x.copy()


def _label(vehicle_id: str) -> int:
    try:
        return int(vehicle_id.lstrip("v"))
    except ValueError:
        return -1


# ---------------------------------------------------------------------------- the loop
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
) -> SumoResult:
    """Run a design in SUMO (``libsumo``, headless) and return what SUMO's vehicles did.

    The controller is the toolbox's: every step, the step function of
    :func:`~platoon_design.simulation.simulate` evaluates the broadcast rule, applies the hold
    and the attack and computes ``u_i(t)`` from the positions and speeds SUMO reported;
    ``u_i(t)`` is commanded to SUMO for one step. The road (one straight lane, built by
    ``netconvert``), the vehicles (SUMO's ``CC`` model) and SUMO's log live in a temporary
    folder that is removed afterwards, unless ``output_dir`` is given.

    Fidelity, stated: ``model_lag=None`` is (a) the exact ZOH double integrator (ballistic
    update, speed mode 0, ``setAcceleration`` each step; it differs from the toolbox's model
    (1) by the ``T²u/2`` position term); ``model_lag=τ`` is (b) the ``CC`` model's
    first-order engine lag ``a = α min(u, max_accel) + (1 − α) a₋``, ``α = T/(τ+T)``, clamped
    to ``[−max_decel, max_accel]``. Details: :mod:`platoon_design.sumo.run`.

    Parameters
    ----------
    design : GainDesign, TriggeringDesign or array_like [kp, kv]
        The gain (and its model, ``T`` = SUMO's step length) and, by default, the topology;
        a plain gain needs ``topology`` (and ``model`` when ``T ≠ 0.2``).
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

    Returns
    -------
    SumoResult
        A :class:`~platoon_design.simulation.SimulationResult` (states from SUMO) with SUMO's
        gaps, collisions, emergency braking and applied accelerations.

    Raises
    ------
    TypeError, ValueError
        Bad input, with the argument named (as :func:`~platoon_design.simulation.simulate`).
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
    )
    T = plan.model.sampling_time
    if not isinstance(stop_at_collision, bool):
        raise TypeError(f"stop_at_collision must be a bool, got {type(stop_at_collision).__name__}")
    if abs(T / _TIME_RESOLUTION - round(T / _TIME_RESOLUTION)) > 1e-9 * max(1.0, T / 1e-3):
        raise ValueError(
            f"the model's sampling_time must be a multiple of 1 ms for SUMO, got {T!r}"
        )
    if np.any(x0[:, 1] < 0):
        raise ValueError(
            "initial_state speeds must be >= 0 (SUMO vehicles do not reverse), got "
            f"{x0[:, 1].tolist()}"
        )
    lag = model_lag is not None
    if lag:
        model_lag = check_real("model_lag", model_lag, low=0.0)
        max_accel = check_real("max_accel", max_accel, low=0.0, low_open=True, allow_none=True)
        max_decel = check_real("max_decel", max_decel, low=0.0, low_open=True, allow_none=True)
    elif max_accel is not None or max_decel is not None:
        raise ValueError(
            "max_accel and max_decel apply to the CC engine model only: give model_lag "
            "(fidelity (b)) or leave them None"
        )
    vehicle_length = check_real("vehicle_length", vehicle_length, low=0.0, low_open=True)
    emergency_decel = check_real("emergency_decel", emergency_decel, low=0.0, low_open=True)
    if not isinstance(fcd, bool):
        raise TypeError(f"fcd must be a bool, got {type(fcd).__name__}")
    if fcd and output_dir is None:
        raise ValueError("fcd=True writes a trace to keep: give output_dir as well")
    if output_dir is not None and not isinstance(output_dir, (str, os.PathLike)):
        raise TypeError(f"output_dir must be a path, got {type(output_dir).__name__}")
    libsumo = _import_libsumo()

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
        with tempfile.TemporaryDirectory(prefix="platoon_sumo_") as tmp:
            folder = Path(tmp) if output_dir is None else Path(output_dir)
            folder.mkdir(parents=True, exist_ok=True)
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
            plant = _SumoPlant(libsumo, scenario, lag=lag, log=folder / "sumo.log")
            plant.T = T
            plant.stop_at_collision = stop_at_collision
            try:
                arrays = _closed_loop(plan, x0, sequence, plant)
            finally:
                if libsumo.simulation.isLoaded():
                    libsumo.close()
    finally:
        _LOCK.release()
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
    vehicle_length, emergency_decel : float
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
    )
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
