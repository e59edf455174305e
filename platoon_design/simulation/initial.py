"""Initial states: the paper's state (extended to any platoon size) and random states.

Conventions
-----------
Rows are vehicles, leader first (``x_0, …, x_N``); columns ``[p, v]`` (m, m/s). The desired
formation has follower ``i`` at ``−i·d`` behind the leader (spacing ``d``).
"""

from __future__ import annotations

import numpy as np

from .._checks import as_array, check_int, check_real, check_rng
from ._plan import check_memory

__all__ = [
    "paper_initial_state",
    "random_initial_state",
]


#: The paper's initial states, rows ``x_0, …, x_6`` (its simulations, N = 6, spacing 20 m).
_PAPER_STATE = (
    (100.0, 12.0),
    (65.0, 10.0),
    (40.0, 8.0),
    (11.0, 6.0),
    (0.0, 4.0),
    (-20.0, 2.0),
    (-25.0, 0.0),
)


def paper_initial_state(n: int = 6) -> np.ndarray:
    """Initial states of the paper's simulations, extended to any platoon size (shape (n+1, 2)).

    For ``n = 6`` the paper's rows ``x_0, …, x_6``. For other ``n`` the paper's pattern is
    repeated: follower ``i`` has the state of follower ``k = ((i − 1) mod 6) + 1`` moved back
    by ``120·⌊(i − 1)/6⌋`` m (six followers at the paper's 20 m spacing), so every block of
    six followers starts with the same errors as the paper's platoon; ``n < 6`` keeps the
    first ``n`` followers. This is the default ``initial_state`` of
    :func:`~platoon_design.simulation.simulate`.

    Parameters
    ----------
    n : int, default 6
        Number of followers.

    Returns
    -------
    ndarray, shape (n+1, 2)
        Absolute ``[p, v]``, leader first.

    Examples
    --------
    >>> paper_initial_state()[[0, 6]]
    array([[100.,  12.],
           [-25.,   0.]])
    >>> paper_initial_state(8)[7:]
    array([[-55.,  10.],
           [-80.,   8.]])
    """
    n = check_int("n", n, low=1)
    check_memory(f"n={n}", 4 * 8 * (n + 1) * 2, "the initial state")
    base = np.array(_PAPER_STATE)
    i = np.arange(1, n + 1)
    x = np.empty((n + 1, 2))
    x[0] = base[0]
    x[1:] = base[(i - 1) % 6 + 1]
    x[1:, 0] -= 120.0 * ((i - 1) // 6)
    return x


def random_initial_state(
    n: int,
    rng=None,
    *,
    scenarios: int | None = None,
    spacing: float = 20.0,
    position_spread: float = 20.0,
    velocity_spread: float = 6.0,
    leader_velocity: float = 12.0,
    min_gap: float = 4.0,
) -> np.ndarray:
    """Random initial states around the formation, vehicles in order and not overlapping.

    The leader starts at ``[0, leader_velocity]``; follower ``i`` at position
    ``−i·spacing + U(−s, s)`` with ``s = min(s_p, (spacing − min_gap)/2)``, and velocity
    ``leader_velocity + U(−s_v, s_v)``. The cap on ``s`` keeps every vehicle behind its
    predecessor by at least ``min_gap`` front to front (SUMO's default vehicle length,
    4 m), so a drawn state is one a real platoon (and :func:`~platoon_design.sumo.simulate_sumo`)
    can start from.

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
    min_gap : float, default 4
        Smallest front-to-front distance between consecutive vehicles (m); needs
        ``spacing >= min_gap``.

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
    gap = check_real("min_gap", min_gap, low=0.0)
    if not spacing >= gap:
        raise ValueError(
            f"spacing must be >= min_gap = {gap:g} m (vehicles in order, not overlapping), "
            f"got spacing = {spacing:g}"
        )
    rng = check_rng("rng", rng)
    b = 1 if scenarios is None else scenarios
    check_memory(f"n={n}, scenarios={scenarios}", 3 * 8 * b * (n + 1) * 2, "the initial states")
    s = min(sp_, 0.5 * (spacing - gap))
    x = np.empty((b, n + 1, 2))
    x[:, 0] = [0.0, v0]
    x[:, 1:, 0] = -spacing * np.arange(1, n + 1) + rng.uniform(-s, s, (b, n))
    x[:, 1:, 1] = v0 + rng.uniform(-sv, sv, (b, n))
    return x[0] if scenarios is None else x


def _initial(initial_state, n: int, *, scenarios: int | None = None) -> np.ndarray:
    """Initial absolute states, shape ``(B, n+1, 2)``."""
    if initial_state is None:
        initial_state = paper_initial_state(n)
    x = as_array("initial_state", initial_state)
    b = 1 if scenarios is None else scenarios
    if x.shape == (n + 1, 2):
        return np.broadcast_to(x, (b, n + 1, 2)).copy()
    if scenarios is not None and x.shape == (b, n + 1, 2):
        return x.copy()
    want = f"({n + 1}, 2)" + ("" if scenarios is None else f" or ({b}, {n + 1}, 2)")
    raise ValueError(f"initial_state must have shape {want} (leader first), got {x.shape}")
