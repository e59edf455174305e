r"""The result of a SUMO run: a :class:`SimulationResult` plus what SUMO saw.

Conventions are those of :mod:`platoon_design.simulation.result` (``states[t]`` at ``tT``,
column ``i`` of per-follower arrays is follower ``i+1``); in addition

* ``gaps[t, i]`` is the bumper-to-bumper gap of follower ``i+1`` to the vehicle ahead of it in
  the platoon (``p_i − p_{i+1} − length``), negative when they overlap;
* ``commanded[t, i]`` is the toolbox's control ``u_{i+1}(t)`` sent to SUMO at step ``t``,
  ``accelerations[t, i]`` the acceleration SUMO applied over ``[tT, (t+1)T)``, measured as
  ``(v(t+1) − v(t))/T`` from SUMO's speeds;
* ``collisions`` lists SUMO's collision reports ``(step, collider, victim)`` (vehicle labels,
  ``0`` = leader; ``step`` is the ``t+1`` at whose state SUMO detected the overlap);
* ``emergency_braking[t, i]``: follower ``i+1`` decelerated harder than ``emergency_decel``
  over step ``t``; ``standstill[t, i]``: its speed was ``0`` at ``tT`` (SUMO vehicles do not
  reverse, so from there on the run is no longer the double integrator);
* ``speed_clamped[t, i]``: SUMO's speed floor ``v ≥ 0`` changed follower ``i+1``'s step
  ``t`` (see :attr:`SumoResult.speed_clamped`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from functools import cached_property

import numpy as np

from ..simulation.result import SimulationResult

__all__ = ["SumoResult"]

#: Fields :class:`SumoResult` adds to :class:`SimulationResult`.
_SUMO_FIELDS = (
    "gaps",
    "commanded",
    "accelerations",
    "collisions",
    "emergency_braking",
    "standstill",
    "fidelity",
    "model_lag",
    "max_accel",
    "max_decel",
    "emergency_decel",
    "vehicle_length",
    "sumo_version",
)


@dataclass(frozen=True, eq=False)
class SumoResult(SimulationResult):
    """A :class:`~platoon_design.simulation.SimulationResult` computed in SUMO.

    Every metric and plot of :class:`SimulationResult` works unchanged (the states are SUMO's);
    the attributes below are SUMO's own (see the module docstring).

    Attributes
    ----------
    gaps : ndarray, shape (steps+1, N)
        Bumper-to-bumper gaps to the vehicle ahead (m).
    commanded, accelerations : ndarray, shape (steps, N)
        Commanded and applied accelerations (m/s²).
    collisions : tuple of (int, int, int)
        ``(step, collider, victim)`` as SUMO reported them.
    emergency_braking : ndarray of bool, shape (steps, N)
        Applied deceleration stronger than ``emergency_decel``.
    standstill : ndarray of bool, shape (steps+1, N)
        Speed ``0`` (SUMO vehicles do not reverse).
    fidelity : {"zoh", "lag"}
        ``"zoh"``: zero actuator lag, ballistic update (the exact ZOH double integrator);
        ``"lag"``: the ``CC`` model's first-order engine lag and acceleration limits.
    model_lag : float
        Engine time constant ``τ`` (s); ``0`` for ``"zoh"``; when each vehicle has its own
        (``vehicles``: its models' lags, lengths and limits as run), the largest.
    max_accel, max_decel : float or None
        Acceleration limits of the engine model (``None`` for ``"zoh"``).
    emergency_decel : float
        Threshold of :attr:`emergency_braking` (m/s²).
    vehicle_length : float
        Length of every vehicle (m).
    sumo_version : str
        ``libsumo``'s version string.
    """

    gaps: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]
    commanded: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]
    accelerations: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]
    collisions: tuple[tuple[int, int, int], ...] = ()
    emergency_braking: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]
    standstill: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]
    fidelity: str = "zoh"
    model_lag: float = 0.0
    max_accel: float | None = None
    max_decel: float | None = None
    emergency_decel: float = 9.0
    vehicle_length: float = 4.0
    sumo_version: str = ""

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("gaps", "commanded", "accelerations", "emergency_braking", "standstill"):
            a = getattr(self, name)
            if a is not None:
                a.setflags(write=False)

    # ------------------------------------------------------------------ SUMO metrics
    @property
    def min_gap(self) -> float:
        """Smallest bumper-to-bumper gap over the run (m; negative: overlap)."""
        return float(self.gaps.min())

    @property
    def collided(self) -> bool:
        """SUMO reported at least one collision."""
        return len(self.collisions) > 0

    @property
    def num_emergency_braking(self) -> int:
        """Vehicle-steps with an emergency braking."""
        return int(self.emergency_braking.sum())

    @cached_property
    def speed_clamped(self) -> np.ndarray:
        r"""Where SUMO's speed floor ``v ≥ 0`` acted: ``(steps, N)`` bool, follower ``i+1`` at step ``t``.

        SUMO vehicles do not reverse: SUMO plans the speed ``v + T u`` and, when that is
        negative, brakes to ``0`` instead (``u`` replaced by ``−v/T``); with the engine lag
        (fidelity ``"lag"``) the engine's output speed ``v + T a`` is floored at ``0`` too.
        Computed by comparing what was commanded with what SUMO applied: the step is clamped
        when the speed the command asks for is negative — the planned ``v + T u`` or the
        engine's ``v + T â``, ``â = clip(α min(u, max_accel) + (1 − α) a₋, −max_decel,
        max_accel)`` with ``α = T/(τ + T)`` and ``a₋`` the acceleration SUMO applied over the
        step before (``â = u`` for ``"zoh"``) — and the applied acceleration
        :attr:`accelerations` is above ``â`` (beyond rounding). A plant without the floor
        (:func:`~platoon_design.sumo.run_reference`) is never flagged. The leader is not
        included (its manoeuvre is not a controller command).
        """
        U = np.asarray(self.commanded, dtype=float)
        acc = np.asarray(self.accelerations, dtype=float)
        if U.shape[0] == 0:
            return np.zeros(U.shape, dtype=bool)
        T = float(self.sampling_time)
        v = np.asarray(self.states, dtype=float)[: U.shape[0], 1:, 1]
        fleet = self.vehicles
        if self.fidelity == "lag" and fleet is not None:  # per-vehicle lags and limits
            from ._vtypes import fleet_lags

            hi = math.inf if fleet.max_accel is None else fleet.max_accel[1:]
            lo = -math.inf if fleet.max_decel is None else -fleet.max_decel[1:]
            alpha = T / (fleet_lags(fleet)[1:] + T)
        if self.fidelity == "lag" and fleet is None:
            hi = math.inf if self.max_accel is None else float(self.max_accel)
            lo = -math.inf if self.max_decel is None else -float(self.max_decel)
            alpha = T / (float(self.model_lag) + T)
        if self.fidelity == "lag":
            prev = np.vstack([np.zeros((1, U.shape[1])), acc[:-1]])
            a_hat = np.clip(alpha * np.minimum(U, hi) + (1.0 - alpha) * prev, lo, hi)
        else:
            a_hat = U
        asked = np.minimum(v + T * U, v + T * a_hat)
        tol_v = 1e-12 * (1.0 + np.abs(v))
        tol_a = 1e-9 * (1.0 + np.abs(a_hat) + np.abs(v) / T)
        out = (asked < -tol_v) & (acc > a_hat + tol_a)
        out.setflags(write=False)
        return out

    @property
    def num_speed_clamped(self) -> int:
        """Vehicle-steps where SUMO's speed floor acted (:attr:`speed_clamped`)."""
        return int(self.speed_clamped.sum())

    @property
    def first_speed_clamp(self) -> tuple[int, int] | None:
        """``(step, follower)`` (follower ``1..N``) of the first clamped step, or ``None``."""
        hit = np.argwhere(self.speed_clamped)
        return None if hit.size == 0 else (int(hit[0, 0]), int(hit[0, 1]) + 1)

    @property
    def max_abs_acceleration(self) -> float:
        """Largest ``|a|`` SUMO applied (m/s²)."""
        return float(np.abs(self.accelerations).max()) if self.accelerations.size else 0.0

    def __repr__(self) -> str:
        return (
            f"SumoResult(N={self.n}, steps={self.steps}, fidelity={self.fidelity!r}, "
            f"model_lag={self.model_lag:.4g}, trigger={self.trigger!r}, "
            f"average_count={self.average_count:.1f}, "
            f"consensus_time={self.consensus_time():.4g}, min_gap={self.min_gap:.4g}, "
            f"collisions={len(self.collisions)}, "
            f"emergency_braking={self.num_emergency_braking}, "
            f"speed_clamped={self.num_speed_clamped})"
        )

    def summary(self) -> str:
        """The :class:`SimulationResult` table plus SUMO's gaps, collisions and braking."""
        lines = [
            super().summary(),
            f"SUMO ({self.sumo_version}), fidelity {self.fidelity}, engine lag "
            f"{self.model_lag:g} s, limits "
            + (
                "none"
                if self.max_accel is None
                else f"[-{self.max_decel:g}, {self.max_accel:g}] m/s^2"
            ),
            f"minimum gap {self.min_gap:.3f} m, collisions {len(self.collisions)}, "
            f"emergency braking (< -{self.emergency_decel:g} m/s^2) "
            f"{self.num_emergency_braking} vehicle-steps, max |a| "
            f"{self.max_abs_acceleration:.3f} m/s^2",
            "speed floor v >= 0 acted on "
            + (
                "no step"
                if self.first_speed_clamp is None
                else f"{self.num_speed_clamped} vehicle-steps (first: step "
                f"{self.first_speed_clamp[0]}, follower {self.first_speed_clamp[1]})"
            ),
        ]
        return "\n".join(lines)

    # ------------------------------------------------------------------ serialisation
    def to_dict(self) -> dict:
        """JSON-serialisable dictionary; :meth:`from_dict` inverts it."""
        base = super().to_dict()
        for name in _SUMO_FIELDS:
            base.pop(name, None)
        base["sumo"] = {
            "gaps": np.asarray(self.gaps).tolist(),
            "commanded": np.asarray(self.commanded).tolist(),
            "accelerations": np.asarray(self.accelerations).tolist(),
            "collisions": [list(c) for c in self.collisions],
            "emergency_braking": np.asarray(self.emergency_braking).tolist(),
            "standstill": np.asarray(self.standstill).tolist(),
            "fidelity": self.fidelity,
            "model_lag": self.model_lag,
            "max_accel": self.max_accel,
            "max_decel": self.max_decel,
            "emergency_decel": self.emergency_decel,
            "vehicle_length": self.vehicle_length,
            "sumo_version": self.sumo_version,
        }
        return base

    @classmethod
    def from_dict(cls, data: dict) -> SumoResult:
        """Inverse of :meth:`to_dict`."""
        data = dict(data)
        s = data.pop("sumo")
        base = SimulationResult.from_dict(data)
        kw = {f.name: getattr(base, f.name) for f in fields(SimulationResult)}
        n = base.n

        def arr(key, dtype=float, shape=None):
            a = np.asarray(s[key], dtype=dtype)
            return a.reshape(shape) if shape is not None and a.size == 0 else a

        return cls(
            **kw,
            gaps=arr("gaps"),
            commanded=arr("commanded", shape=(0, n)),
            accelerations=arr("accelerations", shape=(0, n)),
            collisions=tuple(tuple(int(v) for v in c) for c in s["collisions"]),
            emergency_braking=arr("emergency_braking", bool, shape=(0, n)),
            standstill=arr("standstill", bool),
            fidelity=s["fidelity"],
            model_lag=float(s["model_lag"]),
            max_accel=None if s["max_accel"] is None else float(s["max_accel"]),
            max_decel=None if s["max_decel"] is None else float(s["max_decel"]),
            emergency_decel=float(s["emergency_decel"]),
            vehicle_length=float(s["vehicle_length"]),
            sumo_version=s["sumo_version"],
        )


def _finite_or_none(x) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)
