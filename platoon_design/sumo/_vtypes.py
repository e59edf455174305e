"""The SUMO vehicle types of a scenario (private): one ``vType`` for a platoon of identical
vehicles, or one per vehicle (``platoon0 … platoonN``, leader first) when any parameter —
``length``, ``accel`` (``max_accel``), ``decel`` (``max_decel``), ``emergencyDecel`` or the
``CC`` model's ``tauEngine`` (the actuator lag) — is given per vehicle."""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

import numpy as np

from .._checks import check_type
from ..errors import NotSupportedError
from ..simulation.fleet import Fleet

__all__ = ["fleet_lags", "per_vehicle", "vtypes_xml"]


def per_vehicle(value, n1: int) -> np.ndarray:
    """A scalar or ``(N+1,)`` parameter as an ``(N+1,)`` float array."""
    return np.broadcast_to(np.asarray(value, dtype=float), (n1,)).astype(float)


def _attr(value: float) -> str:
    return quoteattr(repr(float(value)))


def vtypes_xml(
    n1: int,
    *,
    vehicle_length,
    model_lag,
    max_accel,
    max_decel,
    emergency_decel,
    vmax: float,
) -> tuple[str, tuple[str, ...]]:
    """``(xml, type of each vehicle)``: the ``vType`` lines of ``platoon.rou.xml``.

    Every parameter is a scalar (one type ``platoon``, the format of a homogeneous platoon)
    or an array of ``N+1`` values, leader first (one type per vehicle)."""
    params = (vehicle_length, model_lag, max_accel, max_decel, emergency_decel)
    shared = all(np.ndim(p) == 0 for p in params)
    cols = [per_vehicle(p, n1) for p in params]
    names = ("platoon",) if shared else tuple(f"platoon{i}" for i in range(n1))
    lines = []
    for k, name in enumerate(names):
        length, lag, acc, dec, emg = (c[k] for c in cols)
        lines.append(
            f'  <vType id="{name}" carFollowModel="CC" lanesCount="1" length={_attr(length)} '
            f'minGap="0" maxSpeed="{vmax!r}" accel={_attr(acc)} '
            f"decel={_attr(dec)} "
            f"emergencyDecel={_attr(emg)} "
            f'tauEngine={_attr(lag)} speedFactor="1" speedDev="0"/>\n'
        )
    types = names * n1 if shared else names
    return "".join(lines), types


def fleet_lags(vehicles: Fleet) -> np.ndarray:
    """``tauEngine`` of each vehicle ``(N+1,)``: ``τ_i`` of a ``"lag"`` model, ``0`` of a
    double integrator; any other model is a :class:`NotSupportedError`."""
    check_type("vehicles", vehicles, Fleet)
    out = np.empty(len(vehicles.models))
    for i, m in enumerate(vehicles.models):
        if m.kind == "lag":
            out[i] = m.tau
        elif m.kind in ("euler", "zoh"):
            out[i] = 0.0
        else:
            raise NotSupportedError(
                f"vehicles.models[{i}] is {m!r}: a SUMO vehicle is a CC engine with a "
                "first-order lag (a 'lag' model: tauEngine = tau) or without (a double "
                "integrator); other models have no SUMO vehicle type"
            )
    return out
