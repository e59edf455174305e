"""What a task of a sweep (or of the SUMO front end) produced, and the pieces both build it from.

Below :mod:`platoon_design.sweep.tasks` and :mod:`platoon_design.sumo.task`, which both read
it: the sweep runs SUMO tasks, so the shared pieces cannot live in either (imports point
down).
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ._serial import jsonable
from .config import Config
from .config.schema import DEFAULTS, _building

__all__ = ["Evaluation"]


@dataclass(frozen=True, eq=False)
class Evaluation:
    """What one task produced.

    Attributes
    ----------
    task : str
        One of :data:`platoon_design.sweep.TASKS`.
    metrics : dict
        Flat scalars (the row of a sweep; the table the CLI prints).
    result : object
        The API's result (``GainDesign``, ``SimulationResult``, ``BatchResult``,
        ``TriggeringDesign``, ``TopologySearchResult``, ``MitigationResult``).
    seed : int
        Seed of the run's random draws.
    extra : dict
        Secondary results (e.g. the gain design of a simulation, the secure-consensus verdict).
    """

    task: str
    metrics: dict
    result: object = field(repr=False)
    seed: int = 0
    extra: dict = field(default_factory=dict, repr=False)

    def __repr__(self) -> str:
        shown = ", ".join(f"{k}={_fmt(v)}" for k, v in list(self.metrics.items())[:6])
        return f"Evaluation(task={self.task!r}, seed={self.seed}, {shown})"

    def to_dict(self) -> dict:
        """JSON-serialisable: task, seed, metrics, ``result.to_dict()`` and extras."""
        return {
            "task": self.task,
            "seed": self.seed,
            "metrics": jsonable(self.metrics),
            "result": _to_dict(self.result),
            "extra": {k: _to_dict(v) for k, v in self.extra.items()},
        }


def _fmt(v) -> str:
    return f"{v:.6g}" if isinstance(v, float) else repr(v)


def _to_dict(obj):
    if hasattr(obj, "to_dict"):
        return obj.to_dict()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return obj


def _scalars(d: Mapping, prefix: str = "") -> dict:
    """Top-level scalar entries of a ``to_dict()`` (the generic metrics of a result)."""
    out = {}
    for k, v in d.items():
        if isinstance(v, (bool, str, numbers.Real)):
            out[prefix + k] = v
    return out


def _simulation_metrics(res, tol: float) -> dict:
    c = res.counts
    err = np.abs(res.tracking_errors[-1])
    return {
        "n": res.n,
        "steps": res.steps,
        "average_count": res.average_count,
        "broadcasts_total": int(c.sum()),
        "consensus_time_first": res.consensus_time(tol),
        "consensus_time_stays": res.consensus_time(tol, rule="stays"),
        "j_index": res.j_index(tol),
        "attacked_steps": int(res.attack_mask.sum()),
        "affected_steps": int(res.affected_any.sum()),
        "delta_star": res.delta_star,
        "final_error": float(err.max()),
        "finite": bool(np.all(np.isfinite(res.tracking_errors))),
    }


def _triggering(cfg: Config, gd):
    from .triggering import design_triggering

    opts = cfg.triggering_options()
    with _building("trigger", cfg.source, api=True):
        return design_triggering(gd, **opts)


def _gains_and_trigger(cfg: Config) -> tuple:
    """``(topology, gains, trigger, extra)`` of a simulation task: the gains designed or given,
    the trigger rule designed (then also in ``extra["triggering"]``) or given."""
    topo = cfg.topology()
    designed = cfg.get("trigger.design", DEFAULTS["trigger.design"])
    gains = cfg.gain_design() if designed else cfg.gains()
    extra: dict = {}
    if designed:
        trigger = _triggering(cfg, gains)
        extra["triggering"] = trigger
    else:
        trigger = cfg.trigger_rule()
    return topo, gains, trigger, extra


def _gain_metrics(gains) -> dict:
    """``kp``, ``kv`` (and ``k2``, ``k3``, ... for an n-state model's further entries) of a gain."""
    K = np.atleast_2d(np.asarray(getattr(gains, "K", gains), dtype=float))
    out = {"kp": float(K[0, 0]), "kv": float(K[0, 1])}
    out.update({f"k{j}": float(K[0, j]) for j in range(2, K.shape[1])})
    if K.shape[0] > 1:  # a multi-input model: every entry, row by row
        out.update(
            {f"K{i}{j}": float(K[i, j]) for i in range(K.shape[0]) for j in range(K.shape[1])}
        )
    return out
