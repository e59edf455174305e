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
    hold: str = "predictor"  # how receivers extrapolate a broadcast (ranking simulations)
    consensus_rule: str = "stays"  # "stays" or "first" (SimulationResult.consensus_time)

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


def _gains(gain, nx: int = 2) -> np.ndarray:
    """One gain (1, n) or candidate gains (M, n) / (M, 1, n), as an ``(M, n)`` array (``n``
    the model's states; the list of ``(1, n)`` gains is made after the resource check:
    :func:`_gain_list`)."""
    what = "[k_p, k_v]" if nx == 2 else f"of the {nx}-state model (1x{nx})"
    try:
        arr = np.asarray(gain, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(f"gain must be a gain {what} or a list of gains, got {gain!r}") from None
    if arr.size == nx:
        arr = arr.reshape(1, nx)
    elif arr.ndim in (2, 3) and arr.shape[-1] == nx and (arr.ndim == 2 or arr.shape[1] == 1):
        arr = arr.reshape(-1, nx)
    else:
        raise ValueError(
            f"gain must have shape (1, {nx}) or (M, {nx}) (a gain {what}), got {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError("gain must be finite")
    return arr


def _gain_list(arr: np.ndarray) -> list[np.ndarray]:
    """The candidate gains as ``(1, n)`` arrays."""
    return [row.reshape(1, -1).copy() for row in arr]


#: Range of the factors applied to ``K₀[1:]`` by :func:`_model_gain_grid`.
_SCALE_RANGE = (0.25, 4.0)


def _model_gain_grid(model, tops, kp_range, grid) -> np.ndarray:
    """Candidate gains ``(M, n)`` of a model other than the Euler double integrator.

    Lemma 1's window is the Euler closed form; for any other model the grid is built around
    ``K₀ = design_gains(topology, model).K`` (one per topology): ``k_p`` log-spaced over
    ``kp_range`` (``grid`` points) times ``K₀[1:]`` (the velocity, acceleration, ... gains)
    scaled by ``grid`` factors log-spaced over :data:`_SCALE_RANGE`, plus ``K₀`` itself. The
    screening keeps the stabilising ones (``σ*(K) = 0`` otherwise). Vectorised; duplicates
    removed.
    """
    from ..gains.synthesis import design_gains

    kps = np.geomspace(kp_range[0], kp_range[1], grid)
    f = np.geomspace(_SCALE_RANGE[0], _SCALE_RANGE[1], grid)
    rows = []
    for top in tops:
        K0 = np.asarray(design_gains(top, model).K, dtype=float).reshape(1, -1)
        rest = f[:, None] * K0[:, 1:]  # (grid, n−1)
        g = np.concatenate(
            [np.repeat(kps, grid)[:, None], np.tile(rest, (grid, 1))], axis=1
        )  # k_p-major, (grid², n)
        rows.append(K0)
        rows.append(g)
    return np.unique(np.concatenate(rows), axis=0)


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
    nx = model.n_states
    cols = (2,) if nx == 2 else (2, nx)  # two columns: the further states start at 0
    if (
        arr.ndim != 3
        or arr.shape[1] != n + 1
        or arr.shape[2] not in cols
        or not np.all(np.isfinite(arr))
    ):
        raise ValueError(
            f"initial_states must be finite with shape ({n + 1}, {nx}) or (B, {n + 1}, {nx})"
            + ("" if nx == 2 else " (or 2 columns: p, v)")
            + f", got {np.shape(initial_states)}"
        )
    return list(arr)
