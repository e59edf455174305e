"""The checks of :func:`platoon_design.sumo.simulate_sumo`'s inputs, before SUMO starts.

The run-time estimate (refused up front past the time limit), the output folder, the
sampling time on SUMO's millisecond clock, the start state in platoon order, and the
per-vehicle parameters of a fleet. Each error names the argument.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .._checks import check_real
from ..errors import ResourceLimitError

#: SUMO tracks time in milliseconds.
_TIME_RESOLUTION = 1e-3


#: Rough cost of a run (measured with libsumo 1.28 on a 2-core VM, rounded up): start-up,
#: SUMO's insertion of N vehicles on one lane (quadratic in N: 2·10⁴ vehicles ≈ 5 s,
#: 4·10⁴ ≈ 30 s) and one vehicle-step (≈ 10–16 µs with the controller).
_SECONDS_START = 0.5


_SECONDS_PER_VEHICLE_SQUARED = 2e-8


_SECONDS_PER_VEHICLE_STEP = 2e-5


def estimated_seconds(n: int, steps: int) -> float:
    """Rough wall time of :func:`simulate_sumo` for ``n`` followers and ``steps`` steps (s)."""
    v = n + 1
    return (
        _SECONDS_START
        + _SECONDS_PER_VEHICLE_SQUARED * v * v
        + _SECONDS_PER_VEHICLE_STEP * v * steps
    )


def _check_start(x0: np.ndarray, vehicle_length: float, spacing: float) -> None:
    """Vehicles must start in platoon order without overlapping, and the desired formation
    must leave room for them (SUMO's road holds them in order)."""
    if not spacing > vehicle_length:
        raise ValueError(
            f"spacing must be > vehicle_length={vehicle_length:g} m (the desired formation "
            f"puts follower i at i*spacing behind the leader), got {spacing!r}"
        )
    ahead = x0[:-1, 0] - x0[1:, 0]  # front-to-front distance to the vehicle ahead
    bad = np.flatnonzero(~(ahead >= vehicle_length)) + 1
    if bad.size:
        shown = ", ".join(
            f"{i} (p={x0[i, 0]:g} m, {x0[i - 1, 0] - x0[i, 0]:g} m behind vehicle {i - 1})"
            for i in bad[:5].tolist()
        )
        raise ValueError(
            "initial_state must have the vehicles in platoon order (leader first, positions "
            f"decreasing) without overlapping (at least vehicle_length={vehicle_length:g} m "
            f"front to front); {bad.size} follower(s) are not: {shown}"
            + (", ..." if bad.size > 5 else "")
        )


def _check_output_dir(output_dir) -> Path | None:
    """``output_dir`` as a writable folder (created if missing), or a ValueError naming it."""
    if output_dir is None:
        return None
    if not isinstance(output_dir, (str, os.PathLike)):
        raise TypeError(f"output_dir must be a path, got {type(output_dir).__name__}")
    folder = Path(output_dir)
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"output_dir={str(output_dir)!r} exists and is not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / ".platoon_design_write_test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise ValueError(
            f"output_dir={str(output_dir)!r} is not a folder this process can write to: "
            f"{exc.strerror or exc}"
        ) from None
    return folder


def _check_time(n: int, steps: int, time_limit) -> float | None:
    """``time_limit`` checked; refuses up front a run whose estimated time exceeds it."""
    time_limit = check_real("time_limit", time_limit, low=0.0, low_open=True, allow_none=True)
    if time_limit is None:
        return None
    est = estimated_seconds(n, steps)
    if est > time_limit:
        insert = _SECONDS_PER_VEHICLE_SQUARED * (n + 1) ** 2
        which = f"N={n} followers (steps={steps})" if insert > est / 2 else f"steps={steps} (N={n})"
        raise ResourceLimitError(
            f"{which}: SUMO would need about {est:.3g} s, more than "
            f"time_limit={time_limit:g} s (SUMO inserts vehicles on one lane in O(N²) and "
            "advances them one call per vehicle and step); use fewer steps or vehicles, or "
            "time_limit=None to run anyway"
        )
    return time_limit


def _check_options(
    T,
    x0,
    *,
    model_lag,
    max_accel,
    max_decel,
    vehicle_length,
    emergency_decel,
    stop_at_collision,
    output_dir,
    fcd,
    spacing,
):
    """Validate :func:`simulate_sumo`'s own options; returns
    ``(model_lag, max_accel, max_decel, vehicle_length, emergency_decel)`` checked."""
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
    if model_lag is not None:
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
    _check_start(x0, vehicle_length, spacing)
    return model_lag, max_accel, max_decel, vehicle_length, emergency_decel


def _fleet_options(vehicles, plan, *, model_lag, max_accel, max_decel, vehicle_length):
    """The per-vehicle SUMO parameters of ``vehicles`` (the scalars fill what the fleet leaves
    ``None``): ``(taus, lengths, accels, decels, fleet as run)``, arrays ``(N+1,)`` (``None``
    accel/decel: no limit)."""
    from ..simulation.fleet import Fleet
    from ._vtypes import fleet_lags

    if model_lag is not None:
        raise ValueError(
            "model_lag with vehicles: each vehicle's lag is its model's (vehicles.models[i].tau)"
        )
    n1 = plan.n + 1
    taus = fleet_lags(vehicles)

    def fill(own, scalar, name, *, low_open=True):
        if own is not None:
            return np.asarray(own, dtype=float)
        scalar = check_real(name, scalar, low=0.0, low_open=low_open, allow_none=True)
        return None if scalar is None else np.full(n1, scalar)

    lengths = fill(vehicles.length, vehicle_length, "vehicle_length")
    acc = fill(vehicles.max_accel, max_accel, "max_accel")
    dec = fill(vehicles.max_decel, max_decel, "max_decel")
    run = Fleet(vehicles.models, length=lengths, max_accel=acc, max_decel=dec)
    return taus, lengths, acc, dec, run
