r"""Parameter sweeps: one task per point, deterministic seeds, checkpointed rows, local or Dask.

A sweep is a :class:`~platoon_design.config.Config` with a ``[sweep]`` section. Its
``parameters`` table maps dotted config keys to values: a list per key (``mode = "grid"``,
the Cartesian product in the order given) or, with ``mode = "random"``, ``samples`` points
drawn from ``{low, high}`` (uniform; ``log = true`` log-uniform; ``integer = true`` integers
in ``[low, high]``), ``{choices = [...]}`` or a plain list (uniform choice). Each point is run
``repeats`` times; every run is one *task*, evaluated by :func:`evaluate` on the base
configuration with the point's values set.

Conventions
-----------
* **Seeds.** Task ``(point, repeat)`` runs with ``seed = derive_seed(sweep.seed, values,
  repeat)`` (plus the sample index in random mode): a hash, so the seed depends on the
  point, not on the order or the process that runs it, and the same point gets the same
  seed in another sweep. A swept ``simulation.seed`` is used as given.
* **Rows.** Each finished task appends one JSON object per line (JSON lines, readable by
  ``pandas.read_json(path, lines=True)``) with ``task_key``, ``index``, ``repeat``,
  ``seed``, ``task``, ``status`` (``"ok"`` or ``"error"``), one column per swept key (named
  by the dotted key), the task's metrics (see :func:`evaluate`), ``error`` and
  ``warnings`` (messages, or ``null``) and ``elapsed_s`` (wall time of the task, the only
  column that differs between two runs). Non-finite numbers are written as ``null``.
  Floats are written with ``repr`` precision; read them with
  ``pandas.read_json(path, lines=True, precise_float=True)`` (pandas' default parser may
  change the last digit).
  Expected failures of a point (infeasible design, solver failure, bad value: a
  ``ValueError``, ``TypeError``, ``ArithmeticError`` or ``RuntimeError``) become an
  ``"error"`` row; anything else stops the sweep.
* **Checkpoints and resume.** Rows are written by the coordinating process only, as tasks
  finish (a chunk of tasks at a time when ``chunksize > 1``): all rows finished at that
  moment in one ``write`` to a file opened with ``O_APPEND``, then ``fsync``. A run killed
  at any instant leaves complete rows plus at most a truncated last line. Re-running the
  same sweep (same configuration, same output) reads the file, drops a truncated last line,
  skips every task whose ``task_key`` is present and runs the rest: nothing is recomputed,
  no row is lost or duplicated. A side file ``<output>.meta.json`` records the sweep's
  hash; resuming into an output written by a different sweep is an error (``restart=True``
  starts over). An exclusive lock (``<output>.lock``) stops two runs writing one file.
* **Backends.** ``workers = 1``: in this process. ``workers > 1`` (default: the number of
  CPUs): a ``concurrent.futures.ProcessPoolExecutor``. ``client=`` (a
  ``dask.distributed.Client``) or ``scheduler=`` (its address): Dask, so the same sweep runs
  on a cluster; workers need ``platoon_design`` installed. Results do not depend on the
  backend. At most a few chunks per worker are in flight, so memory stays flat for any
  number of tasks. Local workers start by ``fork`` (instant; they inherit this process's
  imports and cached designs) when this process runs no other thread and Python < 3.12;
  otherwise (e.g. after a Dask client left a thread behind) by the fork server, which costs
  about a second per run plus one design solve per worker. A worker exits when its parent
  dies, so a coordinator killed by SIGKILL leaves no orphans.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import hashlib
import itertools
import json
import math
import multiprocessing
import numbers
import os
import pathlib
import sys
import threading
import time
import warnings
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np

from ._checks import check_int, check_type
from .attacks import AttackSequence
from .config import SCHEMA, Config, _building, load_config
from .errors import ConfigError

__all__ = [
    "TASKS",
    "Evaluation",
    "SweepPlan",
    "SweepResult",
    "SweepTask",
    "derive_seed",
    "evaluate",
    "plan",
    "read_rows",
    "run",
]

#: The tasks a configuration can run (``sweep.task`` / the CLI subcommands).
TASKS = ("design", "trigger", "simulate", "search", "mitigate")
#: Version of the row format (part of the sweep hash).
_FORMAT = 1
#: Keys of ``[sweep]`` that change how a sweep runs but not what it computes.
_RUNTIME_KEYS = ("workers", "chunksize", "output")
#: Columns every row has besides the swept keys and the metrics (a metric of the same
#: name is written as ``result_<name>``).
_ROW_KEYS = (
    "task_key",
    "index",
    "repeat",
    "seed",
    "task",
    "status",
    "error",
    "warnings",
    "elapsed_s",
)
#: Exceptions that turn a point into an ``"error"`` row instead of stopping the sweep.
_POINT_ERRORS = (ValueError, TypeError, ArithmeticError, RuntimeError, np.linalg.LinAlgError)


# ---------------------------------------------------------------------------- evaluate
@dataclass(frozen=True, eq=False)
class Evaluation:
    """What one task produced.

    Attributes
    ----------
    task : str
        One of :data:`TASKS`.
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
            "metrics": _clean(self.metrics),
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


def _clean(value):
    """Plain JSON: numpy scalars → Python, non-finite floats → ``None``."""
    if isinstance(value, Mapping):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_clean(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        v = float(value)
        return v if math.isfinite(v) else None
    return value


def _optional(module: str, *names: str):
    """Import names from a sub-package that may not be installed yet, with a clear error."""
    import importlib

    try:
        mod = importlib.import_module(f"platoon_design.{module}")
        return tuple(getattr(mod, n) for n in names)
    except (ImportError, AttributeError) as exc:
        raise ImportError(
            f"this task needs platoon_design.{module} ({', '.join(names)}), which is not "
            f"available in this installation: {exc}"
        ) from exc


def _scalars(d: Mapping, prefix: str = "") -> dict:
    """Top-level scalar entries of a ``to_dict()`` (the generic metrics of a result)."""
    out = {}
    for k, v in d.items():
        if isinstance(v, (bool, str, numbers.Real)):
            out[prefix + k] = v
    return out


def _design_metrics(gd) -> dict:
    return {
        "kp": gd.kp,
        "kv": gd.kv,
        "xi": gd.xi,
        "decay_rate": gd.decay_rate,
        "spectral_radius": gd.spectral_radius,
        "kv_low": gd.stability_region.kv_low,
        "kv_high": gd.stability_region.kv_high,
        "lambda_min": gd.topology.lambda_min,
        "lambda_max": gd.topology.lambda_max,
    }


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


def _batch_metrics(br) -> dict:
    first = br.consensus_first[np.isfinite(br.consensus_first)]
    stays = br.consensus_stays[np.isfinite(br.consensus_stays)]
    c = br.counts.mean(axis=1)
    out = {
        "scenarios": br.scenarios,
        "n": br.n,
        "steps": br.steps,
        "average_count": float(c.mean()),
        "consensus_reached": int(first.size),
        "consensus_first_median": float(np.median(first)) if first.size else math.nan,
        "consensus_first_max": float(first.max()) if first.size else math.nan,
        "consensus_stays_max": float(stays.max()) if stays.size else math.nan,
        "affected_fraction_mean": float(br.affected_fraction.mean()),
        "affected_fraction_max": float(br.affected_fraction.max()),
        "delta_star_max": float(br.delta_star.max()),
        "final_error_max": float(br.final_error.max()),
    }
    if br.max_ratio is not None:
        out["envelope_max_ratio"] = float(np.max(br.max_ratio))
        out["envelope_violating"] = br.num_violating
    return out


def _task_design(cfg: Config, seed: int) -> Evaluation:
    gd = cfg.gain_design()
    return Evaluation("design", _design_metrics(gd), gd, seed)


def _triggering(cfg: Config, gd):
    (design_triggering,) = _optional("triggering", "design_triggering")
    opts = cfg.triggering_options()
    with _building("trigger", cfg.source, api=True):
        return design_triggering(gd, **opts)


def _task_trigger(cfg: Config, seed: int) -> Evaluation:
    gd = cfg.gain_design()
    td = _triggering(cfg, gd)
    metrics = {"kp": gd.kp, "kv": gd.kv, **_scalars(_to_dict(td))}
    extra = {"gain_design": gd}
    budget = cfg.budget()
    if budget is not None:
        (secure_consensus,) = _optional("triggering", "secure_consensus")
        with _building("budget", cfg.source, api=True):
            verdict = secure_consensus(td, budget, cfg.delta_star())
        metrics.update(_scalars(_to_dict(verdict), "secure_"))
        extra["verdict"] = verdict
    return Evaluation("trigger", metrics, td, seed, extra)


def _task_simulate(cfg: Config, seed: int) -> Evaluation:
    from .simulation import Envelope, simulate, simulate_batch

    topo = cfg.topology()
    designed = cfg.get("trigger.design", False)
    gains = cfg.gain_design() if designed else cfg.gains()
    extra: dict = {}
    if designed:
        trigger = _triggering(cfg, gains)
        extra["triggering"] = trigger
    else:
        trigger = cfg.trigger_rule()
    rng = np.random.default_rng(seed)
    opts = cfg.simulation_options()
    attack = cfg.attack(opts.get("steps", 500))
    K = np.asarray(getattr(gains, "K", gains), dtype=float).reshape(1, 2)
    model = cfg.model()
    tol = cfg.get("simulation.consensus_tol", 1e-2)
    scenarios = cfg.get("simulation.scenarios")
    head = {"kp": float(K[0, 0]), "kv": float(K[0, 1])}
    if scenarios is None:
        if cfg.get("simulation.envelope", False):
            raise ConfigError(
                f"{cfg.source}: simulation.envelope needs simulation.scenarios (a batch)",
                key="simulation.envelope",
                source=cfg.source,
            )
        x0 = cfg.initial_state(topo.n, rng)
        with _building("simulation", cfg.source, api=True):
            res = simulate(
                topo,
                gains,
                trigger=trigger,
                attack=attack,
                initial_state=x0,
                rng=rng,
                model=model,
                **opts,
            )
        return Evaluation("simulate", {**head, **_simulation_metrics(res, tol)}, res, seed, extra)
    init = cfg.get("simulation.initial_state", "auto")
    if init == "random" or (init == "auto" and topo.n != 6):
        x0 = None  # simulate_batch draws one initial state per scenario with rng
    else:
        x0 = cfg.initial_state(topo.n, rng)
    envelope = None
    if cfg.get("simulation.envelope", False):
        if "triggering" in extra:
            envelope = Envelope.from_design(extra["triggering"])
        elif hasattr(gains, "P"):
            envelope = Envelope.from_gains(topo, gains, None if attack is None else attack[1])
        else:
            raise ConfigError(
                f"{cfg.source}: simulation.envelope needs a certified gain, not gains.K",
                key="simulation.envelope",
                source=cfg.source,
            )
    if attack is not None and isinstance(attack[0], AttackSequence):
        attack = ([attack[0]] * scenarios, attack[1])  # the same sequence in every scenario
    with _building("simulation", cfg.source, api=True):
        res = simulate_batch(
            topo,
            gains,
            trigger=trigger,
            attack=attack,
            scenarios=scenarios,
            initial_state=x0,
            envelope=envelope,
            consensus_tol=tol,
            rng=rng,
            model=model,
            **opts,
        )
    return Evaluation("simulate", {**head, **_batch_metrics(res)}, res, seed, extra)


def _search_metrics(res) -> dict:
    best = res.best
    return {
        "n": res.n,
        "lambda_max": res.lambda_max,
        "lambda_min": res.lambda_min,
        "lower_bound": res.lower_bound,
        "gap": res.gap,
        "proven_optimal": res.proven_optimal,
        "method": res.method,
        "nodes_explored": res.nodes_explored,
        "candidates": len(res.candidates),
        "num_links": best.num_links,
        "links": " ".join(f"{i}-{j}" for i, j in best.links),
    }


def _task_search(cfg: Config, seed: int) -> Evaluation:
    (search_topologies,) = _optional("mitigation", "search_topologies")
    n = cfg.get("topology.n", 6)
    limits, opts = cfg.limits(), cfg.search_options()
    with _building("search", cfg.source, api=True):
        res = search_topologies(n, limits, **opts)
    return Evaluation("search", _search_metrics(res), res, seed)


def _task_mitigate(cfg: Config, seed: int) -> Evaluation:
    (mitigate,) = _optional("mitigation", "mitigate")
    if cfg.get("attack.targets") is not None:
        raise ConfigError(
            f"{cfg.source}: attack.targets is not used by mitigate (Lemma 1's target assumes "
            "every follower is attacked)",
            key="attack.targets",
            source=cfg.source,
        )
    gd = cfg.gain_design()
    kv_att = cfg.attacked_kv(gd)
    limits, opts = cfg.limits(), cfg.mitigate_options()
    with _building("mitigate", cfg.source, api=True):
        res = mitigate(gd, kv_att, limits, **opts)
    metrics = {
        "kp": gd.kp,
        "kv": gd.kv,
        **_scalars(_to_dict(res)),
        "stable_under_attack": res.stable_under_attack,
        "proven_optimal": res.search.proven_optimal,
        "window_rule": res.window.get("rule"),
        "links": " ".join(f"{i}-{j}" for i, j in res.topology.links),
    }
    return Evaluation("mitigate", metrics, res, seed, {"gain_design": gd})


_RUNNERS = {
    "design": _task_design,
    "trigger": _task_trigger,
    "simulate": _task_simulate,
    "search": _task_search,
    "mitigate": _task_mitigate,
}


def evaluate(config, *, task: str | None = None, seed: int | None = None) -> Evaluation:
    """Run one task on a configuration: the Python side of every CLI subcommand.

    Parameters
    ----------
    config : Config, dict or path
        The configuration (a path is read with :func:`~platoon_design.config.load_config`).
    task : {"design", "trigger", "simulate", "search", "mitigate"}, optional
        Default: ``sweep.task``, else ``"simulate"``.

        * ``design``: :func:`~platoon_design.design_gains` (metrics: ``kp``, ``kv``, ``xi``,
          ``decay_rate``, ``spectral_radius``, Lemma 1's ``kv_low``/``kv_high``, ``λ`` extremes);
        * ``trigger``: ``design_triggering`` on the gain design, and ``secure_consensus``
          with ``[budget]`` when given (metrics: the design's scalar fields, the verdict's
          prefixed ``secure_``);
        * ``simulate``: :func:`~platoon_design.simulation.simulate`, or
          :func:`~platoon_design.simulation.simulate_batch` when ``simulation.scenarios`` is
          set (metrics: broadcasts, consensus times, J, attacked/affected steps, Δ*, final
          error; batch: their distribution and the envelope check);
        * ``search``: ``search_topologies`` for ``topology.n`` under ``[limits]``;
        * ``mitigate``: ``mitigate`` of the gain design against ``[attack]``'s ``k_v``.
    seed : int, optional
        Seed of the random draws (random initial states, attack sequences drawn from a
        budget). Default: ``simulation.seed``, else 0.

    Returns
    -------
    Evaluation

    Examples
    --------
    >>> ev = evaluate({"topology": {"n": 4}, "design": {"xi": 0.99}}, task="design")
    >>> ev.metrics["kv_low"] < ev.metrics["kv"] < ev.metrics["kv_high"]  # Lemma 1 window
    True
    >>> ev.metrics["spectral_radius"] < 1
    True
    """
    cfg = _as_config(config)
    task = task or cfg.get("sweep.task", "simulate")
    if task not in _RUNNERS:
        raise ValueError(f"task must be one of {TASKS}, got {task!r}")
    seed = cfg.get("simulation.seed", 0) if seed is None else check_int("seed", seed, low=0)
    return _RUNNERS[task](cfg, seed)


def _as_config(config) -> Config:
    if isinstance(config, Config):
        return config
    if isinstance(config, Mapping):
        return Config.from_dict(config)
    if isinstance(config, (str, os.PathLike)):
        return load_config(config)
    raise TypeError(f"config must be a Config, dict or path, got {type(config).__name__}")


# ---------------------------------------------------------------------------- planning
def derive_seed(sweep_seed: int, values: Mapping, repeat: int = 0, index: int | None = None) -> int:
    """The seed of one task: a hash of the sweep seed, the point and the repeat (63 bits).

    Parameters
    ----------
    sweep_seed : int
        ``sweep.seed``.
    values : mapping
        The point (dotted key → value).
    repeat : int, default 0
        Which run of the point.
    index : int, optional
        The sample index (random mode, where two samples may coincide).

    Returns
    -------
    int
        A seed in ``[0, 2**63)`` for ``numpy.random.default_rng``.

    Examples
    --------
    >>> derive_seed(0, {"trigger.sigma": 0.001}) == derive_seed(0, {"trigger.sigma": 0.001})
    True
    >>> derive_seed(0, {"trigger.sigma": 0.001}) != derive_seed(1, {"trigger.sigma": 0.001})
    True
    """
    text = json.dumps(
        [int(sweep_seed), _clean(dict(values)), int(repeat), index],
        sort_keys=True,
        separators=(",", ":"),
    )
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "big") >> 1


@dataclass(frozen=True)
class SweepTask:
    """One run of one point: ``values`` (dotted key → value), ``repeat``, its seed and key."""

    index: int
    repeat: int
    values: dict = field(hash=False)
    seed: int
    key: str

    def to_dict(self) -> dict:
        return {
            "index": self.index,
            "repeat": self.repeat,
            "values": dict(self.values),
            "seed": self.seed,
            "key": self.key,
        }

    @classmethod
    def from_dict(cls, data: dict) -> SweepTask:
        return cls(data["index"], data["repeat"], dict(data["values"]), data["seed"], data["key"])


@dataclass(frozen=True, eq=False)
class SweepPlan:
    """The tasks of a sweep, in order, with the hash that identifies the sweep."""

    config: Config = field(repr=False)
    task: str
    mode: str
    parameters: tuple[str, ...]
    tasks: tuple[SweepTask, ...] = field(repr=False)
    sweep_hash: str

    def __len__(self) -> int:
        return len(self.tasks)

    def __repr__(self) -> str:
        return (
            f"SweepPlan(task={self.task!r}, mode={self.mode!r}, parameters={list(self.parameters)}, "
            f"tasks={len(self.tasks)}, hash={self.sweep_hash[:12]})"
        )


_DIST_KEYS = {"values", "low", "high", "log", "integer", "choices"}


def _flatten_parameters(table: Mapping, prefix: str, source: str) -> dict:
    """``{"design": {"xi": [...]}}`` or ``{"design.xi": [...]}`` → ``{"design.xi": [...]}``."""
    out = {}
    for k, v in table.items():
        key = f"{prefix}{k}"
        leaf = isinstance(v, list) or (isinstance(v, Mapping) and v and set(v) <= _DIST_KEYS)
        if leaf:
            out[key] = v
        elif isinstance(v, Mapping):
            out.update(_flatten_parameters(v, key + ".", source))
        else:
            raise ConfigError(
                f"{source}: sweep.parameters.{key} must be a list of values or a distribution "
                f"table {{low, high, log, integer}} / {{choices}}, got {type(v).__name__} {v!r}",
                key=f"sweep.parameters.{key}",
                source=source,
            )
    return out


def _check_param_key(key: str, source: str) -> None:
    parts = key.split(".")
    ok = (
        len(parts) == 2
        and parts[0] in SCHEMA
        and parts[0] != "sweep"
        and parts[1] in SCHEMA[parts[0]]
    )
    if not ok:
        raise ConfigError(
            f"{source}: sweep.parameters names {key!r}, which is not a config key "
            "(give section.key, e.g. design.xi or trigger.sigma; [sweep] keys cannot be swept)",
            key=f"sweep.parameters.{key}",
            source=source,
        )


def _grid_values(key: str, spec, source: str) -> list:
    values = spec.get("values") if isinstance(spec, Mapping) else spec
    if isinstance(spec, Mapping) and set(spec) != {"values"}:
        raise ConfigError(
            f"{source}: sweep.parameters.{key}: a grid takes a list of values (or "
            "{values = [...]}); distributions need sweep.mode = 'random'",
            key=f"sweep.parameters.{key}",
            source=source,
        )
    if not isinstance(values, list) or not values:
        raise ConfigError(
            f"{source}: sweep.parameters.{key} must be a non-empty list of values",
            key=f"sweep.parameters.{key}",
            source=source,
        )
    return values


def _sampler(key: str, spec, source: str):
    where = f"sweep.parameters.{key}"

    def bad(msg):
        return ConfigError(f"{source}: {where}: {msg}", key=where, source=source)

    if isinstance(spec, list) or (isinstance(spec, Mapping) and set(spec) <= {"choices", "values"}):
        choices = spec if isinstance(spec, list) else spec.get("choices", spec.get("values"))
        if not isinstance(choices, list) or not choices:
            raise bad("choices must be a non-empty list")
        return lambda rng: choices[int(rng.integers(len(choices)))]
    extra = set(spec) - {"low", "high", "log", "integer"}
    if extra or "low" not in spec or "high" not in spec:
        raise bad(
            "a random parameter is a list of choices, {choices = [...]} or "
            "{low, high, log, integer}"
        )
    lo, hi = spec["low"], spec["high"]
    log, integer = spec.get("log", False), spec.get("integer", False)
    for name, v in (("low", lo), ("high", hi)):
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
            raise bad(f"{name} must be a finite number, got {v!r}")
    if not isinstance(log, bool) or not isinstance(integer, bool):
        raise bad("log and integer must be true or false")
    if hi < lo:
        raise bad(f"high ({hi}) must be >= low ({lo})")
    if log and lo <= 0:
        raise bad(f"log = true needs low > 0, got {lo}")
    if integer:
        if int(lo) != lo or int(hi) != hi or log:
            raise bad("integer = true needs integer low and high (and no log)")
        return lambda rng: int(rng.integers(int(lo), int(hi) + 1))
    if log:  # clipped: exp(log(x)) may round one ulp past the ends
        return lambda rng: min(max(math.exp(rng.uniform(math.log(lo), math.log(hi))), lo), hi)
    return lambda rng: float(rng.uniform(lo, hi))


def plan(config) -> SweepPlan:
    """The tasks of the sweep in ``config`` (validated: every point is a valid configuration).

    Parameters
    ----------
    config : Config, dict or path
        A configuration with a ``[sweep]`` section.

    Returns
    -------
    SweepPlan

    Raises
    ------
    ConfigError
        No ``[sweep]`` section or parameters, a parameter that is not a config key, a bad
        distribution, a grid point listed twice, or a point whose values are of the wrong type.

    Examples
    --------
    >>> p = plan({"sweep": {"parameters": {"design.xi": [0.985, 0.99], "topology.n": [5, 6]}}})
    >>> len(p), p.tasks[1].values
    (4, {'design.xi': 0.985, 'topology.n': 6})
    """
    cfg = _as_config(config)
    src = cfg.source
    sw = cfg.section("sweep")
    if "parameters" not in sw or not sw["parameters"]:
        raise ConfigError(
            f"{src}: a sweep needs sweep.parameters (dotted key → values)",
            key="sweep.parameters",
            source=src,
        )
    params = _flatten_parameters(sw["parameters"], "", src)
    for key in params:
        _check_param_key(key, src)
    mode = sw.get("mode", "grid")
    task = sw.get("task", "simulate")
    seed = sw.get("seed", 0)
    repeats = sw.get("repeats", 1)
    points: list[dict] = []
    if mode == "grid":
        if "samples" in sw:
            raise ConfigError(
                f"{src}: sweep.samples is used with mode = 'random' only",
                key="sweep.samples",
                source=src,
            )
        lists = [_grid_values(k, v, src) for k, v in params.items()]
        seen = set()
        for combo in itertools.product(*lists):
            point = dict(zip(params, combo, strict=True))
            canon = json.dumps(point, sort_keys=True)
            if canon in seen:
                raise ConfigError(
                    f"{src}: the grid lists the point {point} twice",
                    key="sweep.parameters",
                    source=src,
                )
            seen.add(canon)
            points.append(point)
    else:
        if "samples" not in sw:
            raise ConfigError(
                f"{src}: mode = 'random' needs sweep.samples", key="sweep.samples", source=src
            )
        samplers = {k: _sampler(k, v, src) for k, v in params.items()}
        rng = np.random.default_rng(seed)
        for _ in range(sw["samples"]):
            points.append({k: s(rng) for k, s in samplers.items()})
    # every value must have its key's type (feasibility is each task's business)
    for point in points:
        for key, value in point.items():
            section, name = key.split(".")
            SCHEMA[section][name].check(value, key, f"{src}: sweep.parameters")
    # identity: everything but the runtime keys, parameters in their flattened spelling
    identity = {k: v for k, v in sw.items() if k not in _RUNTIME_KEYS}
    identity["parameters"] = params
    ident = {"format": _FORMAT, "config": {**cfg.without("sweep").to_dict(), "sweep": identity}}
    sweep_hash = hashlib.sha256(
        json.dumps(ident, sort_keys=True, separators=(",", ":")).encode()
    ).hexdigest()
    tasks = []
    for index, point in enumerate(points):
        for r in range(repeats):
            s = (
                point["simulation.seed"]
                if "simulation.seed" in point
                else derive_seed(seed, point, r, None if mode == "grid" else index)
            )
            key = hashlib.sha256(f"{sweep_hash}:{index}:{r}".encode()).hexdigest()[:20]
            tasks.append(SweepTask(index, r, point, s, key))
    return SweepPlan(cfg, task, mode, tuple(params), tuple(tasks), sweep_hash)


# ---------------------------------------------------------------------------- execution
def _run_chunk(payload: dict) -> list[dict]:
    """Worker side: evaluate a chunk of tasks and return their rows (picklable, top level)."""
    base = Config(payload["config"], payload["source"], payload["base_dir"])
    task = payload["task"]
    rows = []
    for item in payload["items"]:
        t = SweepTask.from_dict(item)
        row = {
            "task_key": t.key,
            "index": t.index,
            "repeat": t.repeat,
            "seed": t.seed,
            "task": task,
            "status": "ok",
            **t.values,
        }
        t0 = time.perf_counter()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                cfg = base.with_values(t.values, source="sweep point")
                for k, v in evaluate(cfg, task=task, seed=t.seed).metrics.items():
                    row[f"result_{k}" if k in row or k in _ROW_KEYS else k] = v
                row["error"] = None
            except _POINT_ERRORS as exc:
                row["status"] = "error"
                row["error"] = f"{type(exc).__name__}: {exc}"
        msgs = sorted({f"{w.category.__name__}: {w.message}" for w in caught})
        row["warnings"] = "; ".join(msgs) if msgs else None
        row["elapsed_s"] = time.perf_counter() - t0
        rows.append(_clean(row))
    return rows


def read_rows(path) -> list[dict]:
    """Rows of a sweep output (JSON lines); a truncated last line is ignored.

    Parameters
    ----------
    path : str or path-like
        The JSON-lines file written by :func:`run`.

    Returns
    -------
    list of dict
        One dict per complete line, in file order (the order tasks finished).

    Raises
    ------
    ValueError
        A line other than the last is not valid JSON (the file is corrupt).
    """
    rows, _ = _read_output(pathlib.Path(path))
    return rows


def _read_output(path: pathlib.Path) -> tuple[list[dict], int]:
    """(rows, byte length of the valid prefix)."""
    if not path.exists():
        return [], 0
    data = path.read_bytes()
    rows, pos = [], 0
    while pos < len(data):
        end = data.find(b"\n", pos)
        if end < 0:  # no newline: a line cut short by a kill
            break
        line = data[pos:end]
        if line.strip():
            try:
                rows.append(json.loads(line))
            except ValueError:
                if end + 1 >= len(data):  # a damaged last line: drop it too
                    break
                raise ValueError(
                    f"{path}: line {len(rows) + 1} is not valid JSON; the file is corrupt"
                ) from None
        pos = end + 1
    return rows, pos


@contextlib.contextmanager
def _locked(path: pathlib.Path):
    """Hold an exclusive lock on ``<path>.lock`` (released by the kernel if we are killed)."""
    fd = os.open(f"{path}.lock", os.O_WRONLY | os.O_CREAT, 0o644)
    try:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - no fcntl (Windows): no lock
            fcntl = None
        if fcntl is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                raise RuntimeError(f"{path} is being written by another sweep (locked)") from None
        yield
    finally:
        os.close(fd)


class _Writer:
    """Append-only JSON-lines writer: whole lines, one ``write`` + ``fsync`` per batch."""

    def __init__(self, path: pathlib.Path, valid_length: int):
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        if os.fstat(self.fd).st_size > valid_length:  # drop a truncated last line
            os.ftruncate(self.fd, valid_length)
            os.fsync(self.fd)

    def write(self, rows: Iterable[dict]) -> None:
        data = b"".join(
            (json.dumps(r, allow_nan=False, separators=(",", ":")) + "\n").encode() for r in rows
        )
        view = memoryview(data)
        while view:
            n = os.write(self.fd, view)
            view = view[n:]
        os.fsync(self.fd)

    def close(self) -> None:
        os.close(self.fd)


class _Progress:
    """tqdm when installed, else a line on stderr about once per second."""

    def __init__(self, total: int, initial: int, enabled: bool, desc: str):
        self.bar = None
        self.enabled = enabled
        self.total, self.n, self.initial = total, initial, initial
        self.t0 = self.last = time.perf_counter()
        if not enabled:
            return
        try:
            from tqdm.auto import tqdm
        except ImportError:
            self.bar = None
        else:

            class _Bar(tqdm):
                # no monitor thread: it would outlive the bar, and a process with threads
                # makes the next sweep start its workers by fork server instead of fork
                monitor_interval = 0

            self.bar = _Bar(
                total=total,
                initial=initial,
                desc=desc,
                unit="task",
                file=sys.stderr,
                dynamic_ncols=True,
                smoothing=0.1,
            )

    def update(self, k: int) -> None:
        self.n += k
        if self.bar is not None:
            self.bar.update(k)
        elif self.enabled:
            now = time.perf_counter()
            if now - self.last >= 1.0 or self.n == self.total:
                self.last = now
                rate = (self.n - self.initial) / max(now - self.t0, 1e-9)
                eta = (self.total - self.n) / rate if rate > 0 else math.inf
                print(
                    f"sweep: {self.n}/{self.total} tasks, {rate:.3g} tasks/s, ETA {eta:.0f} s",
                    file=sys.stderr,
                    flush=True,
                )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _exit_with_parent() -> None:
    """Worker initializer: exit when the process that started this worker dies.

    That is the coordinator (``fork``, ``spawn``) or the fork server, which exits with the
    coordinator (``forkserver``); either way a coordinator killed by SIGKILL leaves no
    orphaned workers behind.
    """
    parent = os.getppid()

    def watch():
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(0)

    threading.Thread(target=watch, daemon=True, name="platoon-sweep-watchdog").start()


def _mp_context():
    """``fork`` (instant: the imports are inherited) while it is safe, else ``forkserver``.

    Forking is safe here before Python 3.12 when this process runs no other Python thread
    (the pool is created before the progress bar); Python 3.12+ deprecates forking a
    process with threads, so there the fork server (preloaded with this module) is used.
    """
    methods = multiprocessing.get_all_start_methods()
    if "fork" in methods and sys.version_info < (3, 12) and threading.active_count() == 1:
        return multiprocessing.get_context("fork")
    if "forkserver" in methods:
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload([__name__])
        return ctx
    return multiprocessing.get_context("spawn")


class _LocalBackend:
    name = "processes"

    def __init__(self, workers: int):
        self.workers = workers
        self.pool = cf.ProcessPoolExecutor(
            workers,
            mp_context=_mp_context(),
            initializer=_exit_with_parent,
        )

    def submit(self, payload):
        return self.pool.submit(_run_chunk, payload)

    @staticmethod
    def wait(futures):
        return cf.wait(futures, return_when=cf.FIRST_COMPLETED)

    def close(self, pending) -> None:
        self.pool.shutdown(wait=True, cancel_futures=bool(pending))


class _InlineBackend:
    """``workers = 1``: run each chunk here, in order (the single-process baseline)."""

    name = "inline"
    workers = 1

    def submit(self, payload):
        fut: cf.Future = cf.Future()
        fut.set_result(_run_chunk(payload))
        return fut

    @staticmethod
    def wait(futures):
        return set(futures), set()

    def close(self, pending) -> None:
        pass


class _DaskBackend:
    name = "dask"

    def __init__(self, client, owned: bool):
        self.client, self.owned = client, owned
        try:
            threads = sum(client.nthreads().values())
        except Exception:  # pragma: no cover - scheduler without the call
            threads = 0
        self.workers = max(1, threads)

    def submit(self, payload):
        return self.client.submit(_run_chunk, payload, pure=False)

    @staticmethod
    def wait(futures):
        from distributed import wait

        res = wait(list(futures), return_when="FIRST_COMPLETED")
        return set(res.done), set(res.not_done)

    def close(self, pending) -> None:
        if pending:
            self.client.cancel(list(pending))
        if self.owned:
            self.client.close()


@dataclass(frozen=True)
class SweepResult:
    """Summary of a sweep run; the rows are in ``output`` (:meth:`rows`, :meth:`dataframe`).

    Attributes
    ----------
    output : str
        The JSON-lines file.
    total : int
        Tasks in the sweep.
    skipped : int
        Tasks already in ``output`` when the run started (not recomputed).
    computed : int
        Tasks run now.
    errors : int
        ``"error"`` rows among all rows of the sweep.
    elapsed : float
        Wall time of this run (s).
    backend : str
        ``"inline"``, ``"processes"`` or ``"dask"``.
    workers : int
        Worker processes (Dask: worker threads).
    sweep_hash : str
        Identifies the sweep (configuration and plan).
    """

    output: str
    total: int
    skipped: int
    computed: int
    errors: int
    elapsed: float
    backend: str
    workers: int
    sweep_hash: str

    @property
    def throughput(self) -> float:
        """Tasks computed per second in this run."""
        return self.computed / self.elapsed if self.elapsed > 0 else math.nan

    def rows(self) -> list[dict]:
        """Every row of the sweep (see :func:`read_rows`)."""
        return read_rows(self.output)

    def dataframe(self):
        """The rows as a ``pandas.DataFrame`` (needs pandas).

        Reads with ``precise_float=True``: pandas' default JSON float parser may change the
        last digit.
        """
        import pandas as pd

        return pd.read_json(self.output, lines=True, precise_float=True)

    def summary(self) -> str:
        """A small text table."""
        lines = [
            f"sweep {self.sweep_hash[:12]}: {self.total} tasks, {self.skipped} already done, "
            f"{self.computed} computed now, {self.errors} error rows",
            f"backend {self.backend} x {self.workers}, elapsed {self.elapsed:.2f} s"
            + (f", {self.throughput:.3g} tasks/s" if self.computed else ""),
            f"rows: {self.output} (pandas.read_json(path, lines=True, precise_float=True))",
        ]
        return "\n".join(lines)

    def to_dict(self) -> dict:
        return {
            "output": self.output,
            "total": self.total,
            "skipped": self.skipped,
            "computed": self.computed,
            "errors": self.errors,
            "elapsed": self.elapsed,
            "backend": self.backend,
            "workers": self.workers,
            "sweep_hash": self.sweep_hash,
        }

    @classmethod
    def from_dict(cls, data: dict) -> SweepResult:
        return cls(**data)


def _meta_path(path: pathlib.Path) -> pathlib.Path:
    return path.with_name(path.name + ".meta.json")


def _prepare_output(path: pathlib.Path, p: SweepPlan, restart: bool) -> tuple[set, int, int]:
    """Check/write the side file; return (keys done, error rows, valid byte length)."""
    meta = _meta_path(path)
    if restart:
        for f in (path, meta):
            with contextlib.suppress(FileNotFoundError):
                f.unlink()
    if meta.exists():
        try:
            info = json.loads(meta.read_text())
        except ValueError:
            raise ValueError(f"{meta} is not valid JSON; restart the sweep") from None
        if info.get("sweep_hash") != p.sweep_hash:
            raise ValueError(
                f"{path} holds the rows of a different sweep (its configuration or plan "
                "changed); choose another output or restart (--restart / restart=True) to "
                "overwrite it"
            )
    elif path.exists() and path.stat().st_size > 0:
        raise ValueError(
            f"{path} exists and was not written by this sweep (no {meta.name}); choose another "
            "output or restart (--restart / restart=True) to overwrite it"
        )
    else:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = meta.with_name(meta.name + ".tmp")
        tmp.write_text(
            json.dumps(
                {
                    "sweep_hash": p.sweep_hash,
                    "format": _FORMAT,
                    "task": p.task,
                    "tasks": len(p.tasks),
                    "parameters": list(p.parameters),
                    "config": p.config.to_dict(),
                },
                indent=1,
            )
        )
        os.replace(tmp, meta)
    rows, valid = _read_output(path)
    keys = {t.key for t in p.tasks}
    done: set = set()
    errors = 0
    for r in rows:
        k = r.get("task_key")
        if k not in keys:
            raise ValueError(f"{path} holds a row of another sweep (task_key {k!r})")
        if k in done:
            raise ValueError(f"{path} holds task {k} twice; the file was edited or merged")
        done.add(k)
        errors += r.get("status") == "error"
    return done, errors, valid


def run(
    config,
    *,
    output=None,
    client=None,
    scheduler: str | None = None,
    workers: int | None = None,
    chunksize: int | None = None,
    progress: bool = True,
    restart: bool = False,
) -> SweepResult:
    """Run (or resume) a sweep, appending one row per task to a JSON-lines file.

    Parameters
    ----------
    config : Config, dict or path
        Configuration with a ``[sweep]`` section (see :func:`plan` and the module docstring).
    output : str or path, optional
        The JSON-lines file; default ``sweep.output``. Rows already there (of this sweep)
        are kept and their tasks skipped.
    client : dask.distributed.Client, optional
        Run the tasks on this Dask cluster (left open).
    scheduler : str, optional
        Address of a Dask scheduler (``"tcp://host:8786"``); a client is opened and closed.
    workers : int, optional
        Local worker processes; default ``sweep.workers``, else the number of CPUs. ``1``
        runs in this process.
    chunksize : int, optional
        Tasks per submitted chunk; default ``sweep.chunksize``, else 1 for small sweeps and up
        to 32 for large ones (about 16 chunks per worker), which amortises the inter-process
        overhead of tasks lasting milliseconds.
    progress : bool, default True
        Show a progress bar with the estimated time left (tqdm, on stderr).
    restart : bool, default False
        Delete ``output`` (and its side file) first.

    Returns
    -------
    SweepResult

    Raises
    ------
    ConfigError
        The sweep is invalid (see :func:`plan`), or no output is given.
    ValueError
        ``output`` holds rows of another sweep.
    RuntimeError
        Another run holds the output's lock.
    """
    p = plan(config)
    cfg = p.config
    if client is not None and scheduler is not None:
        raise ValueError("give client or scheduler, not both")
    out = output if output is not None else cfg.get("sweep.output")
    if out is None:
        raise ConfigError(
            f"{cfg.source}: a sweep needs an output file (output= / --output or sweep.output)",
            key="sweep.output",
            source=cfg.source,
        )
    path = pathlib.Path(out)
    if not path.is_absolute() and output is None and cfg.base_dir is not None:
        path = pathlib.Path(cfg.base_dir) / path
    workers = check_int("workers", workers, low=1, allow_none=True)
    workers = workers or cfg.get("sweep.workers") or os.cpu_count() or 1
    chunksize = check_int("chunksize", chunksize, low=1, allow_none=True)
    chunksize = chunksize or cfg.get("sweep.chunksize")
    check_type("progress", progress, bool)
    check_type("restart", restart, bool)

    path.parent.mkdir(parents=True, exist_ok=True)
    with _locked(path):
        done, errors, valid = _prepare_output(path, p, restart)
        todo = [t for t in p.tasks if t.key not in done]
        t_start = time.perf_counter()
        if client is not None or scheduler is not None:
            if client is None:
                from distributed import Client

                backend = _DaskBackend(Client(scheduler), owned=True)
            else:
                backend = _DaskBackend(client, owned=False)
        elif workers == 1 or len(todo) <= 1:
            backend = _InlineBackend()
        else:
            backend = _LocalBackend(min(workers, len(todo)))
        computed, errors = _execute(
            p, backend, todo, done, errors, valid, path, chunksize, progress
        )
    return SweepResult(
        output=str(path),
        total=len(p.tasks),
        skipped=len(done),
        computed=computed,
        errors=errors,
        elapsed=time.perf_counter() - t_start,
        backend=backend.name,
        workers=backend.workers,
        sweep_hash=p.sweep_hash,
    )


def _execute(p, backend, todo, done, errors, valid, path, chunksize, progress) -> tuple[int, int]:
    """Submit chunks (a bounded window in flight), append their rows as they finish."""
    nw = backend.workers
    if chunksize is None:
        chunksize = max(1, min(32, len(todo) // (16 * nw)))
    chunks = iter([todo[i : i + chunksize] for i in range(0, len(todo), chunksize)])
    payload_base = {
        "config": p.config.to_dict(),
        "source": p.config.source,
        "base_dir": p.config.base_dir,
        "task": p.task,
    }
    window = 4 * nw if backend.name != "inline" else 1
    writer = _Writer(path, valid)
    bar = _Progress(len(p.tasks), len(done), progress and bool(todo), f"sweep {p.task}")
    computed = 0
    pending: set = set()
    try:
        while True:
            while len(pending) < window:
                chunk = next(chunks, None)
                if chunk is None:
                    break
                items = [t.to_dict() for t in chunk]
                pending.add(backend.submit({**payload_base, "items": items}))
            if not pending:
                break
            finished, pending = backend.wait(pending)
            rows, failure = [], None
            for f in finished:
                try:
                    rows += f.result()
                except BaseException as exc:  # keep the others' rows, then stop
                    failure = failure or exc
            writer.write(rows)
            computed += len(rows)
            errors += sum(r["status"] == "error" for r in rows)
            bar.update(len(rows))
            if failure is not None:
                raise failure
    finally:
        bar.close()
        writer.close()
        backend.close(pending)
    return computed, errors
