"""Arguments of :func:`~platoon_design.codesign.co_design` read into what the search uses."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._checks import check_real
from ..attacks import AttackBudget, AttackSequence, DwellTime, GainAttack
from ..model import PlatoonModel
from ..topology import Topology


@dataclass(frozen=True)
class _Setup:
    """The checked options of one :func:`co_design` call, shared by its stages."""

    model: PlatoonModel
    attack: GainAttack | None
    objective: str
    r_req: float | None  # required affected fraction (certified: budget > r_req)
    required_decay: float
    min_sigma: float
    max_ct: float | None  # max_consensus_time
    provisional: float
    candidates: int
    steps: int
    x0s: list  # initial states of the ranking scenarios
    seq: AttackSequence | None  # attack sequence of the ranking scenario
    scheme: str
    mu0: float
    solver: str
    seed: int

    @property
    def what(self) -> str:
        """The requirement an infeasible search names."""
        return "required budget" if self.r_req is not None else "required decay"


def _check_kp_range(kp_range) -> None:
    if not isinstance(kp_range, tuple | list) or len(kp_range) != 2:
        raise TypeError(f"kp_range must be a pair (low, high), got {kp_range!r}")
    lo = check_real("kp_range[0]", kp_range[0], low=0.0, low_open=True)
    hi = check_real("kp_range[1]", kp_range[1], low=0.0, low_open=True)  # finite: a grid
    if not lo < hi:
        raise ValueError(f"kp_range must be (low, high) with 0 < low < high, got {kp_range!r}")


def _check_full_attack(attack, n) -> None:
    if attack is not None:
        attack.target_mask(n)
        if not attack.target_mask(n).all():
            raise ValueError(
                "attack: co_design certifies attacks on every follower (targets=None); a "
                "partial attack couples the modes — use design_triggering(multipliers="
                "'per_vehicle') for it"
            )


def _required(budget, attack):
    """``(r, class dict)`` from the ``budget`` argument."""
    if budget is None:
        return None, None
    if attack is None:
        raise ValueError(
            "budget: a required attack budget needs an attack (attack=GainAttack(...))"
        )
    if isinstance(budget, AttackSequence):
        if budget.num_attacks < 2:  # no gap to read a dwell-time class from
            full = budget.steps > 0 and budget.attacked_steps == budget.steps
            raise ValueError(
                "budget: an AttackSequence is read as its dwell-time class (longest attack, "
                "shortest gap), which needs at least two attacks; this one holds "
                f"{budget.num_attacks}{' (every step attacked)' if full else ''}: give "
                "budget=DwellTime(...), a number or None instead"
            )
        budget = DwellTime.from_sequence(budget)
    if isinstance(budget, DwellTime):
        return float(budget.fraction), {"max_attack": budget.max_attack, "min_gap": budget.min_gap}
    if isinstance(budget, AttackBudget):
        return float(budget.affected_fraction(0.0)), budget.to_dict()
    r = check_real("budget", budget, low=0.0, high=1.0, low_open=True, high_open=True)
    return r, {"affected_fraction": r}


def _gains(gain) -> np.ndarray:
    """One gain (1, 2) or candidate gains (M, 2) / (M, 1, 2), as an ``(M, 2)`` array (the
    list of ``(1, 2)`` gains is made after the resource check: :func:`_gain_list`)."""
    try:
        arr = np.asarray(gain, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(
            f"gain must be a gain [k_p, k_v] or a list of gains, got {gain!r}"
        ) from None
    if arr.size == 2:
        arr = arr.reshape(1, 2)
    elif arr.ndim in (2, 3) and arr.shape[-1] == 2 and arr.size % 2 == 0:
        arr = arr.reshape(-1, 2)
    else:
        raise ValueError(f"gain must have shape (1, 2) or (M, 2), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("gain must be finite")
    return arr


def _gain_list(arr: np.ndarray) -> list[np.ndarray]:
    """The candidate gains as ``(1, 2)`` arrays."""
    return [row.reshape(1, 2).copy() for row in arr]


def _topologies(topology_or_limits, n, count, time_limit=None, progress=False):
    from ..mitigation import BandwidthLimits, search_topologies

    if isinstance(topology_or_limits, Topology):
        if n is not None and n != topology_or_limits.n:
            raise ValueError(
                f"n={n} does not match the topology's {topology_or_limits.n} followers"
            )
        return [topology_or_limits], {"given": True}
    if isinstance(topology_or_limits, BandwidthLimits):
        if n is None:
            raise ValueError("n (number of followers) is required with BandwidthLimits")
        # InfeasibleLimitsError if none
        res = search_topologies(
            n, topology_or_limits, top=count, time_limit=time_limit, progress=progress or None
        )
        tops = [c.topology for c in res.candidates[:count]]
        return tops, {
            "given": False,
            "lambda_max": [float(c.lambda_max) for c in res.candidates[:count]],
            "proven_optimal": bool(res.proven_optimal),
            "time_limit_reached": bool(res.time_limit_reached),
        }
    raise TypeError(
        "topology_or_limits must be a Topology or BandwidthLimits, "
        f"got {type(topology_or_limits).__name__}"
    )


def _scenarios(n, steps, initial_states, seed, model):
    from ..simulation import paper_initial_state, random_initial_state

    if initial_states is None:
        x0 = paper_initial_state() if n == 6 else random_initial_state(n, seed, spacing=20.0)
        return [np.asarray(x0, dtype=float)]
    if isinstance(initial_states, str | bytes):
        raise TypeError(f"initial_states must be an array of numbers, got {initial_states!r}")
    try:
        arr = np.asarray(initial_states, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"initial_states must be an array of numbers: {exc}") from None
    if arr.ndim == 2:
        arr = arr[None]
    if arr.ndim != 3 or arr.shape[1:] != (n + 1, 2) or not np.all(np.isfinite(arr)):
        raise ValueError(
            f"initial_states must be finite with shape ({n + 1}, 2) or (B, {n + 1}, 2), "
            f"got {np.shape(initial_states)}"
        )
    return list(arr)
