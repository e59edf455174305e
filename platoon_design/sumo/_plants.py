"""The plants of :mod:`platoon_design.sumo.run`: SUMO through ``libsumo`` and the numpy references.

A plant has ``start() -> x0`` and ``advance(u) -> x`` (absolute ``[p, v]`` of every vehicle,
leader first; ``[p, v, a]`` with ``accel_state``, ``a`` the acceleration applied over the last
step, for a controller of the actuator-lag model), ``collisions``, ``version`` and ``stop`` (end
the run after this step).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..model import PlatoonModel
from ._errors import SumoError
from .scenario import Scenario

__all__ = ["engine_model"]


def engine_model(sampling_time: float, tau: float) -> PlatoonModel:
    r"""The vehicle a SUMO ``CC`` vehicle is (ballistic update, ``tauEngine = τ``, its limits
    not reached), as a sampled model with states ``[p, v, a]``, ``a`` the acceleration
    applied over the last step:

    ``a⁺ = α u + (1 − α) a``, ``v⁺ = v + T a⁺``, ``p⁺ = p + T v + T² a⁺/2``,
    ``α = T/(τ + T)`` (the recurrence of :mod:`platoon_design.sumo.run`, fidelity (b); SUMO
    matches it to rounding). ``τ = 0`` is the ZOH double integrator with ``a = u``.

    Parameters
    ----------
    sampling_time : float
        ``T`` (s), SUMO's step length.
    tau : float
        ``tauEngine`` (s, ``≥ 0``).

    Returns
    -------
    PlatoonModel
        ``kind="custom"`` (``A e_1 = e_1``).

    Examples
    --------
    >>> m = engine_model(0.1, 0.1)
    >>> m.A.round(4).tolist(), m.B.ravel().round(4).tolist()
    ([[1.0, 0.1, 0.0025], [0.0, 1.0, 0.05], [0.0, 0.0, 0.5]], [0.0025, 0.05, 0.5])
    """
    from .._checks import check_real

    T = check_real("sampling_time", sampling_time, low=0.0, low_open=True)
    tau = check_real("tau", tau, low=0.0)
    a = T / (tau + T)
    A = np.array([[1.0, T, T * T * (1 - a) / 2], [0.0, 1.0, T * (1 - a)], [0.0, 0.0, 1 - a]])
    B = np.array([[T * T * a / 2], [T * a], [a]])
    return PlatoonModel.from_matrices(A, B, T)


#: libsumo variable ids of the subscription.
_VAR_LANEPOSITION = 0x56
_VAR_SPEED = 0x40
_VAR_ACCELERATION = 0x72


class _SumoPlant:
    """SUMO as the plant: ``advance(u)`` commands one step and returns the absolute states."""

    def __init__(
        self, libsumo, scenario: Scenario, *, lag: bool, log: Path, accel_state=False, expect=None
    ):
        self.ls = libsumo
        self.accel_state = accel_state
        #: ``{"length": (N+1,), "accel": ..., "decel": ...}``: what each vehicle's type must
        #: hold; read back from SUMO at the start (``received``), a mismatch is a SumoError
        self.expect = expect
        self.received: dict[str, np.ndarray] = {}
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
            self.t0 = float(ls.simulation.getTime())  # SUMO's clock after the insertion step
            present = set(ls.vehicle.getIDList())
            missing = [v for v in self.ids if v not in present]
            if missing:
                raise SumoError(f"SUMO did not insert vehicles {missing} at t = 0", cause="start")
            if self.expect is not None:
                self._check_types()
            variables = [_VAR_LANEPOSITION, _VAR_SPEED]
            if self.accel_state:
                variables.append(_VAR_ACCELERATION)
            for v in self.ids:
                ls.vehicle.subscribe(v, variables)
                if self.lag:
                    ls.vehicle.setParameter(v, "carFollowModel.ccac", "1")  # ACC, fixed accel
                else:
                    ls.vehicle.setSpeedMode(v, 0)
        except SumoError:
            raise
        except Exception as exc:  # libsumo.TraCIException, FatalTraCIError, ...
            raise self._fail("start", exc) from exc
        return self._read(direct=True)

    def _check_types(self) -> None:
        """Read each vehicle's length, accel and decel back from SUMO (``received``); they
        must be the per-vehicle values written (SUMO took its vTypes)."""
        ls = self.ls
        read = {"length": ls.vehicle.getLength, "accel": ls.vehicle.getAccel,
                "decel": ls.vehicle.getDecel}  # fmt: skip
        for key, want in self.expect.items():
            got = np.array([float(read[key](v)) for v in self.ids])
            self.received[key] = got
            if not np.allclose(got, want, rtol=1e-9, atol=0.0):
                bad = int(np.flatnonzero(~np.isclose(got, want, rtol=1e-9, atol=0.0))[0])
                raise SumoError(
                    f"SUMO gave vehicle v{bad} {key} = {got[bad]:g}, not the {want[bad]:g} of "
                    "its vehicle type",
                    cause="start",
                )

    def _read(self, *, direct: bool = False) -> np.ndarray:
        ls = self.ls
        if direct:
            res = {
                v: {
                    _VAR_LANEPOSITION: ls.vehicle.getLanePosition(v),
                    _VAR_SPEED: ls.vehicle.getSpeed(v),
                    _VAR_ACCELERATION: ls.vehicle.getAcceleration(v),
                }
                for v in self.ids
            }
        else:
            res = ls.vehicle.getAllSubscriptionResults()
        x = np.empty((len(self.ids), 3 if self.accel_state else 2))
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
            if self.accel_state:
                x[i, 2] = r[_VAR_ACCELERATION]
        return x

    def _check_clock(self, now: float) -> None:
        """SUMO's clock must have moved by exactly one step: a simulation closed (or closed
        and restarted) from elsewhere mid-run is an error, not a trajectory."""
        want = self.t0 + self.step * self.T
        if not abs(now - want) <= 5e-4:
            raise SumoError(
                f"SUMO's clock reads {now:g} s after step {self.step}, expected {want:g} s: the "
                "simulation was closed or restarted outside this run (another thread called "
                "libsumo.close() or libsumo.start()); nothing is returned",
                cause="step",
            )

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
            self._check_clock(ls.simulation.getTime())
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
    clamp to ``[−max_decel, max_accel]``; each a scalar or one value per vehicle);
    ``kind="model"``: the toolbox's model (1), ``p⁺ = p + Tv``, ``v⁺ = v + Tu``.
    ``accel_state``: the states are ``[p, v, a]`` (``"zoh"`` only).
    """

    def __init__(
        self, x0, T, *, kind="zoh", tau=0.0, max_accel=math.inf, max_decel=math.inf,
        accel_state=False,
    ):  # fmt: skip
        self.x = np.array(x0, dtype=float)[:, :2].copy()
        self.T, self.kind = T, kind
        self.alpha = T / (np.asarray(tau, dtype=float) + T)
        self.a = np.zeros(len(self.x))
        self.lo, self.hi = -np.asarray(max_decel, float), np.asarray(max_accel, float)
        self.accel_state = accel_state
        self.collisions: list = []
        self.version = "numpy reference"
        self.stop = False

    def start(self) -> np.ndarray:
        return self._out()

    def _out(self) -> np.ndarray:
        return np.column_stack([self.x, self.a]) if self.accel_state else self.x.copy()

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
        return self._out()


def _label(vehicle_id: str) -> int:
    try:
        return int(vehicle_id.lstrip("v"))
    except ValueError:
        return -1
