r"""Broadcast rules (static, dynamic, periodic) and topology switches for the simulator.

Conventions
-----------
* ``e_i(t) = x̂_i(t) − x_i(t)`` is the error of the estimate of vehicle ``i`` that its
  receivers hold, and ``q̂_i(t) = −(H ⊗ I₂)(δ + e)`` restricted to vehicle ``i`` (eq. (4) with
  offset-corrected broadcasts and the leader's true state).
* **Static rule** (21): vehicle ``i`` does *not* broadcast at ``t`` while
  ``‖e_i‖² < σ‖q̂_i‖²``; it broadcasts when ``‖e_i‖² ≥ σ‖q̂_i‖²``. With ``σ = 0`` it broadcasts
  every step (the periodic scheme), which is the limit case of every certificate.
* **Dynamic rule** (56)–(57): vehicle ``i`` broadcasts when
  ``θ_i(‖e_i‖² − σ‖q̂_i‖²) > μ_i(t)``, and
  ``μ_i(t+1) = (1 − ρ_i)μ_i(t) + ϑ_i(σ‖q̂_i‖² − ‖e_i‖²)`` with ``μ_i(0) = μ₀ > 0``.
  Both use the values *in force* at ``t`` (after this step's broadcasts, see
  :func:`platoon_design.simulation.simulate`). Then every step without a broadcast has
  ``σ‖q̂_i‖² − ‖e_i‖² ≥ −μ_i/θ_i`` and every broadcast step has ``e_i = 0``, so
  ``μ_i(t+1) ≥ (1 − ρ_i − ϑ_i/θ_i) μ_i(t)``: the corrected form of (59)–(60) (the paper prints
  ``θ/ϑ``). Under (58) — ``θ_i > (1 − ϑ_i)/ρ_i``, ``ϑ_i + ρ_i < 1``, ``ϑ_i < θ_iρ_i`` — the
  factor is positive (``ρ + ϑ/θ < ρ/(1 − ϑ) < 1``), so ``μ_i`` stays positive.
* Parameters may be scalars or one value per follower (``ρ_i, ϑ_i, θ_i`` carry an index in
  the paper); per-follower arrays must have length ``N``.
* A :class:`TopologySwitch` at step ``k`` makes the new topology act from step ``k`` on and
  forces every vehicle to broadcast at ``k`` (eq. (6)).
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass

import numpy as np

from .. import _serial
from .._checks import check_int, check_real, check_type
from .._choices import SCHEMES as SCHEMES
from ..topology import Topology

__all__ = [
    "DynamicTrigger",
    "PeriodicTrigger",
    "StaticTrigger",
    "TopologySwitch",
    "as_trigger",
]


def _param(name: str, value, *, low=None, high=None, low_open=False, high_open=False):
    """A scalar (float) or a 1-D per-follower array (read-only), each entry range-checked."""
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        return check_real(name, value, low=low, high=high, low_open=low_open, high_open=high_open)
    if isinstance(value, (str, bytes, bool)) or value is None:
        raise TypeError(
            f"{name} must be a real number or a 1-D array of per-follower values, "
            f"got {type(value).__name__}"
        )
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(
            f"{name} must be a real number or a 1-D array of per-follower values, "
            f"got {type(value).__name__}"
        ) from None
    if arr.ndim == 0:
        return check_real(
            name, float(arr), low=low, high=high, low_open=low_open, high_open=high_open
        )
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(
            f"{name} must be a scalar or a 1-D array with one value per follower, "
            f"got shape {arr.shape}"
        )
    for k, v in enumerate(arr):
        check_real(
            f"{name}[{k}]", float(v), low=low, high=high, low_open=low_open, high_open=high_open
        )
    arr.setflags(write=False)
    return arr


def _size(value) -> int | None:
    return None if isinstance(value, float) else int(value.size)


def _fmt(value) -> str:
    return f"{value:.6g}" if isinstance(value, float) else np.array2string(value, precision=4)


def _check_size(owner: str, params: dict, n: int) -> None:
    for name, v in params.items():
        s = _size(v)
        if s is not None and s != n:
            raise ValueError(
                f"{owner}.{name} has {s} per-follower values but the topology has {n} followers"
            )


def _per_vehicle(value, n: int) -> np.ndarray:
    """Broadcast a scalar or per-follower parameter to shape ``(n, 1)`` (vehicles × scenarios)."""
    return np.broadcast_to(np.asarray(value, dtype=float), (n,)).reshape(n, 1).copy()


@dataclass(frozen=True, eq=False)
class StaticTrigger:
    """Static rule (21): broadcast when ``‖e_i‖² ≥ σ‖q̂_i‖²``.

    Parameters
    ----------
    sigma : float or array of shape (N,)
        Threshold ``σ ≥ 0`` (the paper's ``∂(s₁ − s₂β)β/(s₂ + s₃β)``). ``0`` broadcasts every step.

    Examples
    --------
    >>> StaticTrigger(1e-3)
    StaticTrigger(sigma=0.001)
    >>> StaticTrigger(-1.0)
    Traceback (most recent call last):
    ...
    ValueError: sigma must be >= 0.0, got -1.0
    """

    sigma: float | np.ndarray = 0.0

    scheme = "static"

    def __post_init__(self) -> None:
        object.__setattr__(self, "sigma", _param("sigma", self.sigma, low=0.0))

    def check_size(self, n: int) -> None:
        """Raise :class:`ValueError` if a per-follower parameter does not have ``n`` entries."""
        _check_size("StaticTrigger", {"sigma": self.sigma}, n)

    def __repr__(self) -> str:
        return f"StaticTrigger(sigma={_fmt(self.sigma)})"

    def __eq__(self, other) -> bool:
        return isinstance(other, StaticTrigger) and self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]

    def to_dict(self) -> dict:
        """``{"scheme": "static", "sigma": …}``; :func:`trigger_from_dict` inverts it."""
        return {"scheme": self.scheme, **_serial.to_dict(self)}


@dataclass(frozen=True, eq=False)
class DynamicTrigger:
    """Dynamic rule (56)–(57) with the internal threshold variable ``μ_i``.

    Parameters
    ----------
    sigma : float or array (N,)
        Static threshold ``σ ≥ 0`` inside the rule.
    rho : float or array (N,)
        ``0 < ρ_i < 1``.
    vartheta : float or array (N,)
        ``0 < ϑ_i < 1``.
    theta : float or array (N,)
        ``θ_i > 0``.
    mu0 : float or array (N,)
        ``μ_i(0) > 0``.

    Examples
    --------
    >>> d = DynamicTrigger(1e-3, rho=0.1, vartheta=0.6, theta=90.0, mu0=20.0)
    >>> d.conditions_58()
    {'theta > (1 - vartheta)/rho': True, 'vartheta + rho < 1': True, 'vartheta < theta*rho': True}
    >>> round(d.mu_decay_bound, 6)
    0.893333
    """

    sigma: float | np.ndarray
    rho: float | np.ndarray
    vartheta: float | np.ndarray
    theta: float | np.ndarray
    mu0: float | np.ndarray

    scheme = "dynamic"

    def __post_init__(self) -> None:
        object.__setattr__(self, "sigma", _param("sigma", self.sigma, low=0.0))
        object.__setattr__(
            self, "rho", _param("rho", self.rho, low=0.0, high=1.0, low_open=True, high_open=True)
        )
        object.__setattr__(
            self,
            "vartheta",
            _param("vartheta", self.vartheta, low=0.0, high=1.0, low_open=True, high_open=True),
        )
        object.__setattr__(self, "theta", _param("theta", self.theta, low=0.0, low_open=True))
        object.__setattr__(self, "mu0", _param("mu0", self.mu0, low=0.0, low_open=True))
        sizes = {
            s for s in map(_size, (self.sigma, self.rho, self.vartheta, self.theta, self.mu0)) if s
        }
        if len(sizes) > 1:
            raise ValueError(
                f"per-follower parameters of DynamicTrigger have different lengths {sorted(sizes)}"
            )

    def _params(self) -> dict:
        return {
            "sigma": self.sigma,
            "rho": self.rho,
            "vartheta": self.vartheta,
            "theta": self.theta,
            "mu0": self.mu0,
        }

    def check_size(self, n: int) -> None:
        """Raise :class:`ValueError` if a per-follower parameter does not have ``n`` entries."""
        _check_size("DynamicTrigger", self._params(), n)

    def conditions_58(self) -> dict:
        """The three conditions (58), each ``True`` when it holds for every follower."""
        r, v, th = (np.asarray(x) for x in (self.rho, self.vartheta, self.theta))
        return {
            "theta > (1 - vartheta)/rho": bool(np.all(th > (1 - v) / r)),
            "vartheta + rho < 1": bool(np.all(v + r < 1)),
            "vartheta < theta*rho": bool(np.all(v < th * r)),
        }

    @property
    def mu_decay_bound(self) -> float:
        """``min_i (1 − ρ_i − ϑ_i/θ_i)``: ``μ_i(t+1) ≥`` this ``× μ_i(t)`` at every step."""
        return float(
            np.min(1.0 - np.asarray(self.rho) - np.asarray(self.vartheta) / np.asarray(self.theta))
        )

    def __repr__(self) -> str:
        return (
            f"DynamicTrigger(sigma={_fmt(self.sigma)}, rho={_fmt(self.rho)}, "
            f"vartheta={_fmt(self.vartheta)}, theta={_fmt(self.theta)}, mu0={_fmt(self.mu0)})"
        )

    def __eq__(self, other) -> bool:
        return isinstance(other, DynamicTrigger) and self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]

    def to_dict(self) -> dict:
        """``{"scheme": "dynamic", …}``; :func:`trigger_from_dict` inverts it."""
        return {"scheme": self.scheme, **_serial.to_dict(self)}


@dataclass(frozen=True)
class PeriodicTrigger:
    """Every vehicle broadcasts at every step (time-triggered; ``e ≡ 0``).

    The closed loop is then ``δ(t+1) = (I ⊗ A − H ⊗ BK_t)δ(t)``, simulated exactly as a
    (switched) linear system.

    Examples
    --------
    >>> PeriodicTrigger()
    PeriodicTrigger()
    """

    scheme = "periodic"

    def check_size(self, n: int) -> None:
        """Nothing to check: the periodic rule has no parameters."""

    def to_dict(self) -> dict:
        """``{"scheme": "periodic"}``; :func:`trigger_from_dict` inverts it."""
        return {"scheme": self.scheme}


def trigger_from_dict(data: dict):
    """Inverse of ``to_dict`` of the three trigger classes."""
    scheme = data.get("scheme") if isinstance(data, dict) else None
    cls = {"static": StaticTrigger, "dynamic": DynamicTrigger, "periodic": PeriodicTrigger}.get(
        scheme
    )
    if cls is not None:
        return _serial.from_dict(cls, data, ignore=("scheme",))
    raise ValueError(
        f"unknown trigger scheme {scheme!r}; expected 'static', 'dynamic' or 'periodic'"
    )


def trigger_of_design(design):
    """The broadcast rule of a (duck-typed) triggering design, without a size check."""
    if design.scheme == "static":
        return StaticTrigger(design.sigma)
    if design.scheme == "dynamic":
        return DynamicTrigger(design.sigma, design.rho, design.vartheta, design.theta, design.mu0)
    return PeriodicTrigger()


def _design_followers(obj) -> int | None:
    """Number of followers a triggering design was made for, when it says."""
    for owner in (obj, getattr(obj, "gain_design", None)):
        topo = getattr(owner, "topology", None)
        if isinstance(topo, Topology):
            return topo.n
    return None


def as_trigger(trigger, n: int):
    """Return a trigger object for a platoon of ``n`` followers.

    Accepts :class:`StaticTrigger`, :class:`DynamicTrigger`, :class:`PeriodicTrigger`, or any
    triggering design (duck-typed: attribute ``scheme`` in ``{"static", "dynamic"}``,
    ``sigma``, and for ``"dynamic"`` also ``rho``, ``vartheta``, ``theta``, ``mu0``), such as
    ``platoon_design.triggering.TriggeringDesign``.

    Parameters
    ----------
    trigger : trigger object or triggering design
        The broadcast rule.
    n : int
        Number of followers (checked against the trigger's own size, if it has one).

    Raises
    ------
    TypeError
        ``trigger`` is none of these.
    ValueError
        A per-follower parameter, or the design's topology, has a different size than ``n``.

    Examples
    --------
    >>> as_trigger(StaticTrigger(0.0), 6)
    StaticTrigger(sigma=0)
    """
    n = check_int("n", n, low=1)
    if isinstance(trigger, (StaticTrigger, DynamicTrigger, PeriodicTrigger)):
        trigger.check_size(n)
        return trigger
    scheme = getattr(trigger, "scheme", None)
    if scheme not in SCHEMES:
        raise TypeError(
            "trigger must be StaticTrigger, DynamicTrigger, PeriodicTrigger or a triggering "
            f"design with scheme 'static'/'dynamic', got {type(trigger).__name__}"
        )
    m = _design_followers(trigger)
    if m is not None and m != n:
        raise ValueError(
            f"trigger was designed for a platoon of {m} followers but the topology has {n}"
        )
    out = trigger_of_design(trigger)
    out.check_size(n)
    return out


@dataclass(frozen=True)
class TopologySwitch(_serial.Record):
    """Switch to ``topology`` at step ``at_step``; every vehicle broadcasts at that step (6).

    Parameters
    ----------
    at_step : int
        First step at which the new topology is used, ``0 <= at_step < steps``.
    topology : Topology
        The new topology (same number of followers).

    Examples
    --------
    >>> sw = TopologySwitch(215, Topology.bidirectional(6))
    >>> sw.at_step
    215
    """

    at_step: int
    topology: Topology

    def __post_init__(self) -> None:
        object.__setattr__(self, "at_step", check_int("at_step", self.at_step, low=0))
        check_type("topology", self.topology, Topology)
