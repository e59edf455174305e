"""Initial states: the paper's 6-follower state and random states around the formation.

Conventions
-----------
Rows are vehicles, leader first (``x_0, …, x_N``); columns ``[p, v]`` (m, m/s). The desired
formation has follower ``i`` at ``−i·d`` behind the leader (spacing ``d``).
"""

from __future__ import annotations

import numpy as np

from .._checks import as_array, check_int, check_real

__all__ = [
    "paper_initial_state",
    "random_initial_state",
]


def paper_initial_state() -> np.ndarray:
    """Initial states of the paper's simulations, rows ``x_0, …, x_6`` (shape (7, 2)).

    Examples
    --------
    >>> paper_initial_state()[[0, 6]]
    array([[100.,  12.],
           [-25.,   0.]])
    """
    return np.array(
        [
            [100.0, 12.0],
            [65.0, 10.0],
            [40.0, 8.0],
            [11.0, 6.0],
            [0.0, 4.0],
            [-20.0, 2.0],
            [-25.0, 0.0],
        ]
    )


def random_initial_state(
    n: int,
    rng=None,
    *,
    scenarios: int | None = None,
    spacing: float = 20.0,
    position_spread: float = 20.0,
    velocity_spread: float = 6.0,
    leader_velocity: float = 12.0,
) -> np.ndarray:
    """Random initial states around the formation.

    The leader starts at ``[0, leader_velocity]``; follower ``i`` at position
    ``−i·spacing + U(−s_p, s_p)`` and velocity ``leader_velocity + U(−s_v, s_v)``.

    Parameters
    ----------
    n : int
        Number of followers.
    rng : int or numpy.random.Generator, optional
        Seed or generator.
    scenarios : int, optional
        Draw this many independent initial states.
    spacing, position_spread, velocity_spread, leader_velocity : float
        ``d``, ``s_p``, ``s_v`` and the leader's velocity.

    Returns
    -------
    ndarray
        Shape ``(n+1, 2)``, or ``(scenarios, n+1, 2)`` when ``scenarios`` is given.

    Examples
    --------
    >>> random_initial_state(3, 0).shape, random_initial_state(3, 0, scenarios=5).shape
    ((4, 2), (5, 4, 2))
    """
    n = check_int("n", n, low=1)
    scenarios = check_int("scenarios", scenarios, low=1, allow_none=True)
    spacing = check_real("spacing", spacing)
    sp_ = check_real("position_spread", position_spread, low=0.0)
    sv = check_real("velocity_spread", velocity_spread, low=0.0)
    v0 = check_real("leader_velocity", leader_velocity)
    rng = np.random.default_rng(rng)
    b = 1 if scenarios is None else scenarios
    x = np.empty((b, n + 1, 2))
    x[:, 0] = [0.0, v0]
    x[:, 1:, 0] = -spacing * np.arange(1, n + 1) + rng.uniform(-sp_, sp_, (b, n))
    x[:, 1:, 1] = v0 + rng.uniform(-sv, sv, (b, n))
    return x[0] if scenarios is None else x


def _initial(initial_state, n: int, *, scenarios: int | None = None) -> np.ndarray:
    """Initial absolute states, shape ``(B, n+1, 2)``."""
    if initial_state is None:
        if n != 6:
            raise ValueError(
                f"initial_state is required for N={n} (the default is the paper's 6-follower state)"
            )
        initial_state = paper_initial_state()
    x = as_array("initial_state", initial_state)
    b = 1 if scenarios is None else scenarios
    if x.shape == (n + 1, 2):
        return np.broadcast_to(x, (b, n + 1, 2)).copy()
    if scenarios is not None and x.shape == (b, n + 1, 2):
        return x.copy()
    want = f"({n + 1}, 2)" + ("" if scenarios is None else f" or ({b}, {n + 1}, 2)")
    raise ValueError(f"initial_state must have shape {want} (leader first), got {x.shape}")
