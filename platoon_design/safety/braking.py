r"""The braking test: the leader brakes, how much do the gaps close down the string?

:func:`braking_test` starts the platoon at its equilibrium (every vehicle at ``speed``, gaps
``spacing + h·speed``), lets the leader brake at ``decel`` m/s² for ``duration`` s
(:meth:`~platoon_design.simulation.LeaderProfile.braking`) and simulates the closed loop in the
time domain with :func:`~platoon_design.simulation.simulate` (every vehicle broadcasting every
step unless a rule is given), with the design's time headway and feed-forward. It reports

* the compression of every gap, ``max_t (g_i(0) − g_i(t))`` with ``g_i = p_{i−1} − p_i`` read
  from the absolute positions, and the smallest gap;
* the largest spacing error of the policy, ``max_t |p_{i−1} − p_i − d − h v_i|``;
* the largest ``|u_i|`` (the velocity change per step over ``T``: the input itself for the
  paper's Euler model, the mean acceleration over the step for other models);
* the settling time: from the start of the braking until every spacing error stays within
  ``tol`` to the end of the horizon (NaN when it does not by then).

With a time headway the desired gap itself shrinks by ``h · decel · duration`` while the
platoon slows down, so the compression of a string-stable CTH platoon is about that much.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .. import _serial
from .._checks import check_choice, check_int, check_real
from ..errors import ResourceLimitError
from ..simulation.leader import LeaderProfile
from ..simulation.result import consensus_times

#: Longest braking test (steps of the model): a bound on time and memory.
_MAX_STEPS = 10**7

__all__ = ["BrakingTest", "braking_test"]

_FEEDFORWARD = ("none", "predecessor", "leader")


@dataclass(frozen=True, eq=False, repr=False)
class BrakingTest(_serial.Record):
    """The outcome of :func:`braking_test` (module docstring).

    Attributes
    ----------
    n : int
        Followers.
    K : ndarray
        The gain.
    headway : float
        Time headway ``h`` (s).
    feedforward : str
        The feed-forward of the followers.
    delay_steps : int
        Communication delay (steps).
    filtered : bool
        Ploeg's CACC input filter.
    engine : str
        ``"simulate"`` or ``"sumo"``.
    decel, duration, start, speed, spacing : float
        The manoeuvre (m/s², s, s), the initial speed (m/s) and the standstill spacing (m).
    sampling_time, horizon : float
        ``T`` and the simulated time (s).
    compression : ndarray, shape (n,)
        ``max_t (g_i(0) − g_i(t))`` per gap (m; ``≥ 0``).
    max_spacing_error : ndarray, shape (n,)
        ``max_t |e_i(t)|`` per follower, ``e_i`` the policy's spacing error (m).
    min_gap : float
        The smallest gap over the run (m).
    max_abs_u : float
        The largest ``|u_i|`` (m/s²).
    settling_time : float
        From the start of the braking until ``max_i |e_i| ≤ tol`` for good (s; NaN if not).
    tol : float
        The settling tolerance (m).
    """

    _codec_write = _serial.codec(finite=True)

    n: int
    K: np.ndarray = field(repr=False)
    headway: float
    feedforward: str
    decel: float
    duration: float
    start: float
    speed: float
    spacing: float
    sampling_time: float
    horizon: float
    compression: np.ndarray = field(repr=False)
    max_spacing_error: np.ndarray = field(repr=False)
    min_gap: float
    max_abs_u: float
    settling_time: float
    tol: float = 0.1
    delay_steps: int = 0
    filtered: bool = False
    engine: str = "simulate"

    def __post_init__(self) -> None:
        for name in ("K", "compression", "max_spacing_error"):
            a = np.array(getattr(self, name), dtype=float)
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def max_compression(self) -> float:
        """The largest compression over the gaps (m)."""
        return float(self.compression.max())

    @property
    def worst_vehicle(self) -> int:
        """The follower (``1..n``) behind the most compressed gap."""
        return int(np.argmax(self.compression)) + 1

    def __repr__(self) -> str:
        settle = (
            f"{self.settling_time:.4g} s"
            if math.isfinite(self.settling_time)
            else f"> {self.horizon - self.start:.4g} s"
        )
        return (
            f"BrakingTest(n={self.n}, brake {self.decel:g} m/s² for {self.duration:g} s from "
            f"{self.speed:g} m/s, headway={self.headway:g} s, feedforward={self.feedforward!r}"
            f"{f', delay {self.delay_steps} steps' if self.delay_steps else ''}"
            f"{', filtered' if self.filtered else ''}"
            f"{', in SUMO' if self.engine == 'sumo' else ''}: "
            f"max compression {self.max_compression:.3f} m (gap {self.worst_vehicle}), "
            f"min gap {self.min_gap:.3f} m, max|u| {self.max_abs_u:.3g} m/s², "
            f"settling to {self.tol:g} m {settle})"
        )

    def __eq__(self, other) -> bool:
        if not isinstance(other, BrakingTest):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]


def _design_option(design, name: str, given, default):
    """``given`` when not None, else the design's attribute ``name``, else ``default``."""
    if given is not None:
        return given
    value = getattr(design, name, None)
    return default if value is None else value


def braking_test(
    design,
    *,
    n: int = 40,
    decel: float = 1.0,
    duration: float = 2.0,
    start: float = 1.0,
    speed: float = 20.0,
    spacing: float = 20.0,
    headway: float | None = None,
    feedforward: str | None = None,
    delay_steps: int | None = None,
    filtered: bool | None = None,
    horizon: float = 300.0,
    tol: float = 0.1,
    trigger=None,
    engine: str = "simulate",
    model_lag: float | None = None,
) -> BrakingTest:
    """The leader brakes; measure the gaps of the string in the time domain.

    Parameters
    ----------
    design : GainDesign or StringStableDesign
        Anything with ``topology``, ``model`` and ``K`` (and optionally ``headway``,
        ``feedforward``).
    n : int, default 40
        Followers: the design's topology family with ``n`` followers.
    decel, duration, start : float
        The leader brakes at ``decel`` m/s² for ``duration`` s from ``start`` s.
    speed : float, default 20
        Initial speed of every vehicle (m/s); must be at least ``decel · duration``.
    spacing : float, default 20
        Standstill spacing ``d`` (m).
    headway : float, optional
        Time headway ``h`` (default: the design's, else 0).
    feedforward : {"none", "predecessor", "leader"}, optional
        Default: the design's, else ``"none"``.
    delay_steps : int, optional
        Communication delay of the feed-forward and the leader's state, in steps (default:
        the design's, else 0).
    filtered : bool, optional
        Ploeg's CACC input filter (default: the design's, else False).
    horizon : float, default 300
        Simulated time (s).
    tol : float, default 0.1
        Settling tolerance on the spacing errors (m).
    trigger : broadcast rule, optional
        Default :class:`~platoon_design.simulation.PeriodicTrigger` (every step).
    engine : {"simulate", "sumo"}, default "simulate"
        The toolbox's simulator, or SUMO (:func:`~platoon_design.sumo.simulate_sumo`: SUMO's
        vehicles, the leader commanded its braking; gaps still between reference points,
        SUMO's bumper gaps are these minus the vehicle length). SUMO runs double-integrator
        designs (a lag is ``model_lag``).
    model_lag : float, optional
        SUMO only: the engine lag of fidelity (b) (``None``: fidelity (a), no lag).

    Returns
    -------
    BrakingTest

    Raises
    ------
    TypeError, ValueError
        Bad input, with the argument named.
    NotSupportedError
        ``n`` for a topology outside the standard families, or options the simulator does
        not run for the model (several inputs with a feed-forward, ...).

    Examples
    --------
    >>> from platoon_design import PlatoonModel, Topology, design_gains
    >>> gd = design_gains(Topology.predecessor_following(10), PlatoonModel(0.2))
    >>> r = braking_test(gd, n=10, horizon=100.0)
    >>> round(r.max_compression, 2), r.worst_vehicle
    (0.37, 10)
    """
    from ..simulation import PeriodicTrigger, simulate
    from .analysis import _parts, _resize

    topology, model, K = _parts(design)
    n = check_int("n", n, low=1)
    decel = check_real("decel", decel, low=0.0)
    duration = check_real("duration", duration, low=0.0)
    start = check_real("start", start, low=0.0)
    speed = check_real("speed", speed, low=0.0)
    if decel * duration > speed:
        raise ValueError(
            f"decel * duration = {decel * duration:g} m/s must not exceed speed = {speed:g} "
            "m/s (the leader would stop and reverse): give a smaller decel or duration, or a "
            "larger speed"
        )
    spacing = check_real("spacing", spacing)
    horizon = check_real("horizon", horizon, low=0.0, low_open=True)
    if horizon / model.sampling_time > _MAX_STEPS:
        raise ResourceLimitError(
            f"horizon = {horizon:g} s is {horizon / model.sampling_time:.3g} steps of "
            f"T = {model.sampling_time:g} s, more than {_MAX_STEPS:.0e}: give a shorter horizon"
        )
    tol = check_real("tol", tol, low=0.0, low_open=True)
    h = check_real("headway", _design_option(design, "headway", headway, 0.0), low=0.0)
    ff = check_choice(
        "feedforward", _design_option(design, "feedforward", feedforward, "none"), _FEEDFORWARD
    )
    delay = check_int("delay_steps", _design_option(design, "delay_steps", delay_steps, 0), low=0)
    filtered = _design_option(design, "filtered", filtered, False)
    if not isinstance(filtered, (bool, np.bool_)):
        raise TypeError(f"filtered must be a bool, got {type(filtered).__name__}")
    topo = _resize(topology, n)
    T = model.sampling_time
    steps = max(1, round(horizon / T))
    x0 = np.zeros((n + 1, model.n_states))
    x0[:, 0] = -(spacing + h * speed) * np.arange(n + 1)
    x0[:, 1] = speed
    engine = check_choice("engine", engine, ("simulate", "sumo"))
    common = dict(
        trigger=PeriodicTrigger() if trigger is None else trigger,
        steps=steps,
        initial_state=x0 if model.n_states > 2 else x0[:, :2],
        spacing=spacing,
        model=model,
        leader=LeaderProfile.braking(decel=decel, duration=duration, start=start),
        headway=h,
        feedforward=ff,
    )
    if engine == "sumo":
        from ..sumo import simulate_sumo

        res = simulate_sumo(
            K, topology=topo, model_lag=model_lag, delay_steps=delay, filtered=filtered, **common
        )
    else:
        if model_lag is not None:
            raise ValueError("model_lag is for engine='sumo' only")
        res = simulate(topo, K, delay_steps=delay, filtered=filtered, **common)
    p = res.states[:, :, 0]
    gaps = p[:, :-1] - p[:, 1:]  # reference points, whatever the engine
    errors = np.abs(res.policy_spacing_errors)
    v = res.states[:, 1:, 1]
    k0 = min(steps, math.floor(start / T))
    _, stays = consensus_times(errors[k0:].max(axis=1), tol, T)
    return BrakingTest(
        n=n,
        K=K,
        headway=h,
        feedforward=ff,
        decel=decel,
        duration=duration,
        start=start,
        speed=speed,
        spacing=spacing,
        sampling_time=T,
        horizon=steps * T,
        compression=np.maximum((gaps[0] - gaps).max(axis=0), 0.0),
        max_spacing_error=errors.max(axis=0),
        min_gap=float(gaps.min()),
        max_abs_u=float(np.abs(np.diff(v, axis=0)).max() / T),
        settling_time=float(stays) + k0 * T - start if math.isfinite(stays) else math.nan,
        tol=tol,
        delay_steps=delay,
        filtered=bool(filtered),
        engine=engine,
    )
