"""Planning a sweep: the grid or random points, their seeds and the sweep's identity."""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from .. import _serial
from .._serial import jsonable
from ..config import SCHEMA, Config
from ..config.schema import DEFAULTS
from ..errors import ConfigError
from . import identity
from .tasks import _as_config

__all__ = ["SweepPlan", "SweepTask", "derive_seed", "plan"]

#: Version of the row format (2: rows carry ``params`` and ``inputs``; keys are identities).
_FORMAT = 2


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
        [int(sweep_seed), jsonable(dict(values)), int(repeat), index],
        sort_keys=True,
        separators=(",", ":"),
    )
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "big") >> 1


@dataclass(frozen=True)
class SweepTask(_serial.Record):
    """One run of one point: ``values`` (dotted key → value), ``repeat``, its seed and key.

    ``index`` numbers the point in an order that does not depend on the order the keys
    are given (grid: the product over the keys sorted by name; random: the sample drawn);
    ``inputs`` holds the SHA-256 of every input file the point names; ``key`` is the digest
    of the task's identity (see :mod:`platoon_design.sweep.identity`).
    """

    index: int
    repeat: int
    values: dict = field(hash=False)
    seed: int
    key: str
    inputs: dict = field(default_factory=dict, hash=False)


@dataclass(frozen=True, eq=False)
class SweepPlan:
    """The tasks of a sweep, in order, with the hash that identifies the sweep.

    ``base`` is the resolved configuration every point starts from (without ``[sweep]``),
    ``inputs`` the digests of the files it names; ``sweep_hash`` is a digest of the set of
    task keys (so it does not depend on the order of keys or values either).
    """

    config: Config = field(repr=False)
    task: str
    mode: str
    parameters: tuple[str, ...]
    tasks: tuple[SweepTask, ...] = field(repr=False)
    sweep_hash: str
    base: dict = field(default_factory=dict, repr=False)
    inputs: dict = field(default_factory=dict, repr=False)
    repeats: int = 1
    _points: dict = field(default_factory=dict, repr=False)

    def __len__(self) -> int:
        return len(self.tasks)

    def __repr__(self) -> str:
        return (
            f"SweepPlan(task={self.task!r}, mode={self.mode!r}, parameters={list(self.parameters)}, "
            f"tasks={len(self.tasks)}, hash={self.sweep_hash[:12]})"
        )

    def values_of(self, key: str) -> set[str]:
        """Canonical JSON of the (normalised) values the swept ``key`` takes in this sweep."""
        section, name = key.split(".")
        return {
            identity.canonical(params[section][name])
            for hits in self._points.values()
            for params, _ in hits
        }

    def point_inputs(self, params: dict) -> dict | None:
        """Input digests of the point whose resolved configuration is ``params`` (or ``None``).

        A file key's value may be another name of the same file (see :meth:`inputs_of`).
        """
        hits = self._points.get(identity.canonical(identity.key_params(params)), ())
        for given, inputs in hits:
            if identity.canonical(given) == identity.canonical(params):
                return inputs
        return hits[0][1] if hits else None

    def inputs_of(self, params: dict) -> list[dict]:
        """Input digests of every point whose configuration is ``params`` but for the files'
        names (:func:`~platoon_design.sweep.identity.key_params`)."""
        hits = self._points.get(identity.canonical(identity.key_params(params)), ())
        return [inputs for _, inputs in hits]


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
    mode = sw.get("mode", DEFAULTS["sweep.mode"])
    task = sw.get("task", DEFAULTS["sweep.task"])
    repeats = sw.get("repeats", DEFAULTS["sweep.repeats"])
    if mode == "grid":
        points, order = _grid_points(params, sw, repeats, src)
    else:
        points, order = _random_points(params, sw, repeats, src)
    normalised = [_normalise(point, src) for point in points]
    base = cfg.without("sweep").to_dict()
    base_inputs = identity.input_digests(base, cfg.base_dir)
    tasks, lookup = _tasks(cfg, task, mode, sw, repeats, points, order, normalised, base)
    sweep_hash = identity.digest([_FORMAT, sorted(t.key for t in tasks)])
    return SweepPlan(
        cfg, task, mode, tuple(params), tuple(tasks), sweep_hash, base, base_inputs, repeats, lookup
    )


#: Most tasks one sweep may hold: a plan keeps every task in memory (about
#: :data:`_BYTES_PER_TASK` each, checked by the tests); split larger studies into several
#: sweeps (outputs).
_MAX_TASKS = 2_000_000
_BYTES_PER_TASK = 2_000


def _check_size(count: int, key: str, what: str, src: str) -> None:
    if count > _MAX_TASKS:
        raise ConfigError(
            f"{src}: {what} gives {count:.3g} tasks, more than the {_MAX_TASKS:,} a sweep may "
            f"hold (a plan keeps each task in memory, about {_BYTES_PER_TASK} bytes: "
            f"{count * _BYTES_PER_TASK / 2**30:.3g} GiB); split it into several sweeps",
            key=key,
            source=src,
        )


def _grid_points(params: dict, sw: dict, repeats: int, src: str) -> tuple[list, list]:
    """The grid in the order given, and each point's index in the grid of the sorted keys."""
    if "samples" in sw:
        raise ConfigError(
            f"{src}: sweep.samples is used with mode = 'random' only",
            key="sweep.samples",
            source=src,
        )
    lists = {k: _grid_values(k, v, src) for k, v in params.items()}
    _check_size(
        math.prod(len(v) for v in lists.values()) * repeats,
        "sweep.parameters",
        "the grid (the product of the value lists, times sweep.repeats)",
        src,
    )
    strides, step = {}, 1
    for k in sorted(lists, reverse=True):
        strides[k] = step
        step *= len(lists[k])
    points, order, seen = [], [], set()
    for combo in itertools.product(*(enumerate(v) for v in lists.values())):
        point = {k: v for k, (_, v) in zip(lists, combo, strict=True)}
        canon = json.dumps(point, sort_keys=True)
        if canon in seen:
            raise ConfigError(
                f"{src}: the grid lists the point {point} twice",
                key="sweep.parameters",
                source=src,
            )
        seen.add(canon)
        points.append(point)
        order.append(sum(strides[k] * i for k, (i, _) in zip(lists, combo, strict=True)))
    return points, order


def _random_points(params: dict, sw: dict, repeats: int, src: str) -> tuple[list, list]:
    """``samples`` points drawn with the keys in sorted order (so their order does not matter)."""
    if "samples" not in sw:
        raise ConfigError(
            f"{src}: mode = 'random' needs sweep.samples", key="sweep.samples", source=src
        )
    _check_size(sw["samples"] * repeats, "sweep.samples", "sweep.samples x sweep.repeats", src)
    samplers = {k: _sampler(k, params[k], src) for k in sorted(params)}
    rng = np.random.default_rng(sw.get("seed", DEFAULTS["sweep.seed"]))
    drawn = [{k: s(rng) for k, s in samplers.items()} for _ in range(sw["samples"])]
    points = [{k: d[k] for k in params} for d in drawn]  # columns in the order given
    return points, list(range(len(points)))


def _normalise(point: dict, src: str) -> dict:
    """Every value checked against its key's type (feasibility is each task's business)."""
    out = {}
    for key, value in point.items():
        section, name = key.split(".")
        out[key] = SCHEMA[section][name].check(value, key, f"{src}: sweep.parameters")
    return out


def _tasks(cfg, task, mode, sw, repeats, points, order, normalised, base):
    """The tasks (point-major, repeats inner) and the lookup resolved config → inputs."""
    seed = sw.get("seed", DEFAULTS["sweep.seed"])
    tasks, lookup, digests, seen = [], {}, {}, set()
    for point, index, norm in zip(points, order, normalised, strict=True):
        params = identity.resolved(base, norm)
        canon = identity.canonical(params)
        inputs = digests.get(canon)
        if inputs is None:
            inputs = digests[canon] = identity.input_digests(params, cfg.base_dir)
            hits = lookup.setdefault(identity.canonical(identity.key_params(params)), [])
            hits.append((params, inputs))
        for r in range(repeats):
            s = (
                point["simulation.seed"]
                if "simulation.seed" in point
                else derive_seed(
                    seed,
                    identity.seed_point(point, inputs),
                    r,
                    None if mode == "grid" else index,
                )
            )
            key = identity.task_key(task, params, inputs, r, s)
            if mode == "grid" and key in seen:  # grid points differ: only a file's name did
                other = next(t.values for t in tasks if t.key == key)
                raise ConfigError(
                    f"{cfg.source}: the points {other} and {point} are the same task: they "
                    "differ only in the names of files with the same content",
                    key="sweep.parameters",
                    source=cfg.source,
                )
            seen.add(key)
            tasks.append(SweepTask(index, r, point, s, key, inputs))
    return tasks, lookup
