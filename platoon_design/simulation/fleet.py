r"""Heterogeneous platoons: one vehicle model (and SUMO vehicle type) per vehicle.

Conventions
-----------
* A :class:`Fleet` lists the vehicles **leader first**: ``models[0]`` is the leader's,
  ``models[i]`` follower ``i``'s (``i = 1..N``). Vehicle ``i`` obeys
  ``x_i(t+1) = A_i x_i(t) + B_i u_i(t)``; every model has the same sampling time, number of
  states and inputs, and ``A_i e_1 = e_1`` (the position integrates, so the spacing offsets
  pass through every vehicle's dynamics).
* In error coordinates ``δ_i = x_i − x_0 − d_i`` the string is no longer a copy of one
  vehicle: ``δ_i⁺ = A_i δ_i + B_i u_i + (A_i − A_0) x_0 − B_0 w`` (``w`` the leader's input).
  Since ``(A_i − A_0) e_1 = 0`` the leader's absolute position never enters; with the
  actuator-lag family only its acceleration does. The simulator
  (:func:`~platoon_design.simulation.general.simulate_general`) integrates exactly this,
  with the per-vehicle matrices stacked as ``(N, n, n)`` and ``(N, n, m)`` arrays (one
  batched product per step, no loop over vehicles).
* ``length``, ``max_accel`` and ``max_decel`` are per-vehicle parameters of SUMO's vehicle
  types (:func:`~platoon_design.sumo.simulate_sumo`: each vehicle its own ``vType``; the
  actuator lag ``τ_i`` of a ``"lag"`` model is its ``tauEngine``); the toolbox's simulator
  has no limits and ignores them. ``None`` means: the scalar option of ``simulate_sumo``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import _serial
from .._checks import as_array, check_real
from ..errors import ModelError
from ..model import PlatoonModel

__all__ = ["Fleet"]


def _per_vehicle(name: str, value, n1: int, *, positive: bool) -> np.ndarray | None:
    """``None``, or a finite ``(N+1,)`` float array (a scalar is broadcast); read-only."""
    if value is None:
        return None
    a = as_array(name, value)
    if a.ndim == 0:
        a = np.full(n1, float(a))
    if a.shape != (n1,):
        raise ValueError(
            f"{name} must be a scalar or hold one value per vehicle, leader first "
            f"(shape ({n1},)), got shape {a.shape}"
        )
    if positive and not np.all(a > 0):
        raise ValueError(f"{name} must be > 0 for every vehicle, got {a.tolist()}")
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Fleet(_serial.Record):
    """The vehicles of a heterogeneous platoon, leader first (module docstring).

    Parameters
    ----------
    models : sequence of PlatoonModel, length N+1
        ``models[0]`` the leader's, ``models[i]`` follower ``i``'s; same sampling time,
        states and inputs, each with ``A e_1 = e_1``.
    length, max_accel, max_decel : float or array_like, shape (N+1,), optional
        SUMO vehicle-type parameters per vehicle (m, m/s², m/s²; ``> 0``); ``None``: the
        scalar options of :func:`~platoon_design.sumo.simulate_sumo`.

    Raises
    ------
    TypeError
        ``models`` holds something other than :class:`PlatoonModel`.
    ModelError
        Fewer than two vehicles, models that differ in sampling time, states or inputs, or a
        model with ``A e_1 ≠ e_1``.
    ValueError
        A per-vehicle parameter of the wrong length or not ``> 0``.

    Examples
    --------
    >>> fleet = Fleet.actuator_lag(0.1, tau=[0.5, 0.1, 0.6, 0.3])
    >>> fleet
    Fleet(N=3, sampling_time=0.1, kind='lag', tau=[0.5, 0.1, 0.6, 0.3])
    >>> fleet.n, fleet.n_states, fleet.follower_matrices()[0].shape
    (3, 3, (3, 3, 3))
    >>> Fleet.from_dict(fleet.to_dict()) == fleet
    True
    """

    models: tuple[PlatoonModel, ...]
    length: np.ndarray | None = None
    max_accel: np.ndarray | None = None
    max_decel: np.ndarray | None = None

    def __post_init__(self) -> None:
        models = self.models
        if isinstance(models, (str, bytes, PlatoonModel)) or not hasattr(models, "__len__"):
            raise TypeError(
                "models must be a sequence of PlatoonModel (one per vehicle, leader first), "
                f"got {type(models).__name__}"
            )
        models = tuple(models)
        for i, m in enumerate(models):
            if not isinstance(m, PlatoonModel):
                raise TypeError(f"models[{i}] must be a PlatoonModel, got {type(m).__name__}")
        if len(models) < 2:
            raise ModelError(
                f"models must hold the leader and at least one follower, got {len(models)}"
            )
        m0 = models[0]
        for i, m in enumerate(models):
            if m.sampling_time != m0.sampling_time or m.B.shape != m0.B.shape:
                raise ModelError(
                    f"models[{i}] has sampling_time={m.sampling_time:g}, {m.n_states} states "
                    f"and {m.n_inputs} inputs, but the leader's model has "
                    f"sampling_time={m0.sampling_time:g}, {m0.n_states} states and "
                    f"{m0.n_inputs} inputs: every vehicle must share them"
                )
            if not m.offsets_invariant:
                raise ModelError(
                    f"models[{i}]: A e_1 != e_1 (the position must integrate, nothing feeding "
                    "back on it), so the spacing offsets would not pass through its dynamics"
                )
        object.__setattr__(self, "models", models)
        n1 = len(models)
        for name in ("length", "max_accel", "max_decel"):
            object.__setattr__(
                self, name, _per_vehicle(name, getattr(self, name), n1, positive=True)
            )

    # ------------------------------------------------------------------ constructors
    @classmethod
    def actuator_lag(
        cls,
        sampling_time: float,
        tau,
        *,
        input_gain=None,
        length=None,
        max_accel=None,
        max_decel=None,
    ) -> Fleet:
        """Vehicles of the actuator-lag family, each with its own lag ``τ_i`` (s).

        Parameters
        ----------
        sampling_time : float
            ``T`` (s).
        tau : array_like, shape (N+1,)
            The lags, leader first (each ``> 0``; :meth:`PlatoonModel.actuator_lag`).
        input_gain : float or array_like, shape (N+1,), optional
            ``b_i > 0``: ``τ_i ȧ = b_i u − a``, so ``B_i = b_i B(τ_i)`` (a ``"custom"`` model
            when ``b_i ≠ 1``). A vehicle of mass ``m_i`` driven by a force command scaled to
            a reference mass ``m_ref`` has ``b_i = m_ref / m_i``. Default: 1 (``u`` is the
            commanded acceleration).
        length, max_accel, max_decel : float or array_like, optional
            SUMO vehicle-type parameters (class docstring).

        Returns
        -------
        Fleet

        Examples
        --------
        >>> Fleet.actuator_lag(0.1, tau=[0.2, 0.4]).models[1].tau
        0.4
        >>> heavy = Fleet.actuator_lag(0.1, tau=[0.2, 0.4], input_gain=[1.0, 0.5])
        >>> bool(np.allclose(heavy.models[1].B, 0.5 * Fleet.actuator_lag(0.1, [0.2, 0.4]).models[1].B))
        True
        """
        T = check_real("sampling_time", sampling_time, low=0.0, low_open=True)
        taus = as_array("tau", tau)
        if taus.ndim != 1 or taus.size < 2:
            raise ValueError(
                "tau must hold one lag per vehicle, leader first (at least 2), got shape "
                f"{taus.shape}"
            )
        if not np.all(taus > 0):
            raise ValueError(f"tau must be > 0 for every vehicle, got {taus.tolist()}")
        models = [PlatoonModel.actuator_lag(T, tau=float(t)) for t in taus]
        gains = _per_vehicle("input_gain", input_gain, taus.size, positive=True)
        if gains is not None:
            models = [
                m if b == 1.0 else PlatoonModel.from_matrices(m.A, b * m.B, T)
                for m, b in zip(models, gains.tolist(), strict=True)
            ]
        return cls(tuple(models), length=length, max_accel=max_accel, max_decel=max_decel)

    # ------------------------------------------------------------------ views
    @property
    def n(self) -> int:
        """Number of followers ``N``."""
        return len(self.models) - 1

    @property
    def sampling_time(self) -> float:
        return self.models[0].sampling_time

    @property
    def n_states(self) -> int:
        return self.models[0].n_states

    @property
    def n_inputs(self) -> int:
        return self.models[0].n_inputs

    @property
    def leader(self) -> PlatoonModel:
        """The leader's model."""
        return self.models[0]

    @property
    def tau(self) -> np.ndarray | None:
        """The lags ``τ_i`` ``(N+1,)`` when every model is of the ``"lag"`` family, else
        ``None``."""
        if not all(m.kind == "lag" for m in self.models):
            return None
        return np.array([m.tau for m in self.models])

    def follower_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """The followers' ``A_i`` and ``B_i`` stacked: ``(N, n, n)`` and ``(N, n, m)``."""
        A = np.stack([m.A for m in self.models[1:]])
        B = np.stack([m.B for m in self.models[1:]])
        return A, B

    def __repr__(self) -> str:
        kinds = {m.kind for m in self.models}
        kind = kinds.pop() if len(kinds) == 1 else "mixed"
        tau = self.tau
        extra = "" if tau is None else ", tau=[" + ", ".join(f"{t:g}" for t in tau) + "]"
        if tau is not None and len(tau) > 8:
            extra = f", tau in [{tau.min():g}, {tau.max():g}]"
        return f"Fleet(N={self.n}, sampling_time={self.sampling_time:g}, kind={kind!r}{extra})"

    def __eq__(self, other) -> bool:
        if not isinstance(other, Fleet):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]
