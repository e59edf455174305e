r"""Leader manoeuvres: the acceleration profile the leader drives while the followers track it.

A :class:`LeaderProfile` is a continuous-time acceleration ``a_0(τ)`` (m/s², ``τ`` in s from
the start of the run); :meth:`LeaderProfile.acceleration` samples it for a simulation with
``steps`` steps of ``T`` seconds. The acceleration applied over step ``t`` (the interval
``[tT, (t+1)T)``) is the **mean** of ``a_0`` over that interval,

``a_0[t] = (F((t+1)T) − F(tT)) / T``,  ``F(τ) = ∫₀^τ a_0``,

so that the leader's sampled velocity ``v_0(tT) = v_0(0) + T Σ_{k<t} a_0[k]`` equals the
continuous one exactly, whatever ``T`` (a braking of ``decel`` for ``duration`` seconds
always removes exactly ``decel · duration`` m/s, also when its edges fall inside a step).

Kinds
-----
* :meth:`~LeaderProfile.constant`: ``a_0 = 0`` (the leader of the paper, constant speed);
* :meth:`~LeaderProfile.braking`: ``a_0 = −decel`` on ``[start, start + duration)``;
* :meth:`~LeaderProfile.sinusoid`: ``a_0 = amplitude · sin(2π τ / period)`` (from ``τ = 0``);
* :meth:`~LeaderProfile.trace`: a recorded trace, piecewise constant on its own sampling
  time (``accelerations[k]`` on ``[k T_s, (k+1) T_s)``, zero after its end), resampled to the
  simulation's ``T`` by the same mean (at ``T = T_s`` the samples themselves).

The sampled values are exact where they can be: a step entirely inside a braking interval has
``−decel`` exactly, a trace sampled at its own ``T_s`` returns its samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .. import _serial
from .._checks import as_array, check_choice, check_int, check_real

__all__ = ["KINDS", "LeaderProfile", "as_leader"]

#: The kinds of leader profile.
KINDS = ("constant", "braking", "sinusoid", "trace")


@dataclass(frozen=True, eq=False, repr=False)
class LeaderProfile(_serial.Record):
    """The leader's acceleration profile (module docstring); build it with a constructor.

    Attributes
    ----------
    kind : {"constant", "braking", "sinusoid", "trace"}
    decel, duration, start : float
        Braking: deceleration (m/s², ``≥ 0``), its duration (s) and start time (s).
    amplitude, period : float
        Sinusoid: amplitude (m/s²) and period (s).
    accelerations : ndarray, shape (K,)
        Trace: the recorded accelerations (m/s²), one per ``sampling_time``.
    sampling_time : float
        Trace: its sampling time (s).

    Examples
    --------
    >>> b = LeaderProfile.braking(decel=1.0, duration=2.0, start=1.0)
    >>> b
    LeaderProfile.braking(decel=1.0, duration=2.0, start=1.0)
    >>> b.acceleration(8, 0.5)
    array([ 0.,  0., -1., -1., -1., -1.,  0.,  0.])
    >>> LeaderProfile.from_dict(b.to_dict()) == b
    True
    """

    kind: str = "constant"
    decel: float = 0.0
    duration: float = 0.0
    start: float = 0.0
    amplitude: float = 0.0
    period: float = 0.0
    accelerations: np.ndarray = field(default_factory=lambda: np.zeros(0))
    sampling_time: float = 0.0

    def __post_init__(self) -> None:
        kind = check_choice("kind", self.kind, KINDS)
        values = {}
        for name in ("decel", "duration", "start", "amplitude", "period", "sampling_time"):
            values[name] = check_real(name, getattr(self, name))
        acc = np.asarray(self.accelerations, dtype=float)
        acc = as_array("accelerations", acc) if acc.size else np.zeros(0)
        if acc.ndim != 1:
            raise ValueError(f"accelerations must be one-dimensional, got shape {acc.shape}")
        if kind == "braking":
            for name in ("decel", "duration", "start"):
                check_real(name, values[name], low=0.0)
        if kind == "sinusoid":
            check_real("period", values["period"], low=0.0, low_open=True)
        if kind == "trace":
            if acc.size == 0:
                raise ValueError("accelerations must hold at least one sample for a trace")
            check_real("sampling_time", values["sampling_time"], low=0.0, low_open=True)
        acc = acc.copy()
        acc.setflags(write=False)
        object.__setattr__(self, "accelerations", acc)
        for name, value in values.items():
            object.__setattr__(self, name, value)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def constant(cls) -> LeaderProfile:
        """The leader keeps its speed (``a_0 = 0``): the paper's leader."""
        return cls()

    @classmethod
    def braking(
        cls, decel: float = 1.0, duration: float = 2.0, start: float = 1.0
    ) -> LeaderProfile:
        """The leader brakes at ``decel`` m/s² for ``duration`` s from ``start`` s.

        Raises
        ------
        ValueError
            A negative or non-finite ``decel``, ``duration`` or ``start``.
        """
        return cls(kind="braking", decel=decel, duration=duration, start=start)

    @classmethod
    def sinusoid(cls, amplitude: float, period: float) -> LeaderProfile:
        """``a_0(τ) = amplitude · sin(2π τ / period)`` (its velocity oscillates around the
        initial speed plus ``amplitude · period / 2π``).

        Raises
        ------
        ValueError
            A non-finite ``amplitude`` or a ``period <= 0``.
        """
        return cls(kind="sinusoid", amplitude=amplitude, period=period)

    @classmethod
    def trace(cls, accelerations, sampling_time: float) -> LeaderProfile:
        """A recorded acceleration trace, ``accelerations[k]`` on ``[k T_s, (k+1) T_s)``.

        Raises
        ------
        ValueError
            An empty, multi-dimensional or non-finite trace, or ``sampling_time <= 0``.
        """
        return cls(kind="trace", accelerations=accelerations, sampling_time=sampling_time)

    # ------------------------------------------------------------------ sampling
    @property
    def is_constant(self) -> bool:
        """True when the profile is identically zero (the leader keeps its speed)."""
        if self.kind == "braking":
            return self.decel == 0.0 or self.duration == 0.0
        if self.kind == "sinusoid":
            return self.amplitude == 0.0
        if self.kind == "trace":
            return not np.any(self.accelerations)
        return True

    def velocity_change(self, times) -> np.ndarray:
        """``F(τ) = ∫₀^τ a_0``: the leader's speed at ``τ`` minus its initial speed (m/s)."""
        tau = np.asarray(times, dtype=float)
        if self.kind == "braking":
            return -self.decel * np.clip(tau - self.start, 0.0, self.duration)
        if self.kind == "sinusoid":
            w = 2.0 * math.pi / self.period
            return self.amplitude / w * (1.0 - np.cos(w * tau))
        if self.kind == "trace":
            Ts = self.sampling_time
            knots = np.arange(self.accelerations.size + 1) * Ts
            cum = np.concatenate([[0.0], np.cumsum(self.accelerations) * Ts])
            return np.interp(tau, knots, cum)  # constant (the last value) after the end
        return np.zeros(tau.shape)

    def acceleration(self, steps: int, T: float) -> np.ndarray:
        """The acceleration applied over each step, ``(steps,)``: the mean of the profile over
        ``[tT, (t+1)T)`` (module docstring).

        Raises
        ------
        TypeError, ValueError
            ``steps`` not an integer ``>= 0`` or ``T`` not ``> 0``.
        """
        steps = check_int("steps", steps, low=0)
        T = check_real("T", T, low=0.0, low_open=True)
        if self.is_constant:
            return np.zeros(steps)
        if self.kind == "braking":  # the fraction of each step inside the braking interval
            lo, hi = np.arange(steps) * T, np.arange(1, steps + 1) * T
            end = self.start + self.duration
            inside = np.minimum(hi, end) - np.maximum(lo, self.start)
            return 0.0 - self.decel * np.clip(inside / (hi - lo), 0.0, 1.0)
        if self.kind == "trace" and math.isclose(T, self.sampling_time, rel_tol=1e-12):
            out = np.zeros(steps)
            k = min(steps, self.accelerations.size)
            out[:k] = self.accelerations[:k]
            return out
        return np.diff(self.velocity_change(np.arange(steps + 1) * T)) / T

    # ------------------------------------------------------------------ display, equality
    def __repr__(self) -> str:
        if self.kind == "braking":
            args = f"decel={self.decel!r}, duration={self.duration!r}, start={self.start!r}"
        elif self.kind == "sinusoid":
            args = f"amplitude={self.amplitude!r}, period={self.period!r}"
        elif self.kind == "trace":
            args = (
                f"<{self.accelerations.size} samples, min {self.accelerations.min():.3g}, "
                f"max {self.accelerations.max():.3g}>, sampling_time={self.sampling_time!r}"
            )
        else:
            args = ""
        return f"LeaderProfile.{self.kind}({args})"

    def __eq__(self, other) -> bool:
        if not isinstance(other, LeaderProfile):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]


def as_leader(leader) -> LeaderProfile | None:
    """``leader`` of the simulators: ``None`` or a constant profile → ``None`` (the leader
    keeps its speed, the code path of the paper's figures), a :class:`LeaderProfile` otherwise.

    Raises
    ------
    TypeError
        ``leader`` is neither ``None`` nor a :class:`LeaderProfile`.
    """
    if leader is None:
        return None
    if not isinstance(leader, LeaderProfile):
        raise TypeError(f"leader must be a LeaderProfile or None, got {type(leader).__name__}")
    return None if leader.is_constant else leader
