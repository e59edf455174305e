"""Discrete-time double-integrator platoon model, eq. (1)–(2) of the paper.

Conventions
-----------
* Followers are ``i = 1..N``, the leader is ``0``. The state of a vehicle is
  ``x_i = [p_i, v_i]`` (position in m, velocity in m/s).
* ``x_i(t+1) = A x_i(t) + B u_i(t)`` with ``A = [[1, T], [0, 1]]`` and ``B = [0, T]ᵀ``;
  the leader has no input: ``x_0(t+1) = A x_0(t)``.
* Desired offset of follower ``i`` is ``d_i = [-i·d, 0]`` with spacing ``d`` (the paper's ∇);
  ``A d_i = d_i``, so offsets pass through the dynamics unchanged. The tracking error is
  ``δ_i = x_i − x_0 − d_i``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ._checks import check_real

__all__ = ["PlatoonModel"]


@dataclass(frozen=True)
class PlatoonModel:
    """Sampled double integrator shared by every vehicle.

    Parameters
    ----------
    sampling_time : float, default 0.2
        Sampling period ``T`` in seconds; must be finite and positive.

    Examples
    --------
    >>> m = PlatoonModel(sampling_time=0.2)
    >>> m.A
    array([[1. , 0.2],
           [0. , 1. ]])
    >>> m.B.ravel()
    array([0. , 0.2])
    """

    sampling_time: float = 0.2
    A: np.ndarray = field(init=False, repr=False, compare=False)
    B: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        T = check_real("sampling_time", self.sampling_time, low=0.0, low_open=True)
        object.__setattr__(self, "sampling_time", T)
        A = np.array([[1.0, T], [0.0, 1.0]])
        B = np.array([[0.0], [T]])
        A.setflags(write=False)
        B.setflags(write=False)
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", B)

    @property
    def T(self) -> float:
        """Alias of :attr:`sampling_time`."""
        return self.sampling_time

    def leader_step(self, x0: np.ndarray) -> np.ndarray:
        """Propagate the leader state(s) one step, ``x_0(t+1) = A x_0(t)`` (last axis = 2)."""
        x0 = np.asarray(x0, dtype=float)
        return x0 @ self.A.T

    def to_dict(self) -> dict:
        """JSON-serialisable representation."""
        return {"sampling_time": self.sampling_time}

    @classmethod
    def from_dict(cls, data: dict) -> PlatoonModel:
        """Inverse of :meth:`to_dict`."""
        return cls(sampling_time=data["sampling_time"])
