r"""Configuration files (TOML or JSON) → the toolbox's objects, strict about every key.

A configuration is a table of sections; each section configures one object of the pipeline.
Every key is optional; a missing key takes the default of the API it feeds. Unknown sections,
unknown keys and values of the wrong type are errors (:class:`~platoon_design.errors.ConfigError`)
whose message names the file and the dotted key, e.g. ``run.toml: design.xi must be a real
number, got str 'abc'``. JSON ``null`` means "not given". Relative paths (``gains.file``)
are resolved against the directory of the configuration file.

Sections and keys (defaults in brackets)
----------------------------------------
``[model]``
    ``sampling_time`` [0.2] → :class:`~platoon_design.PlatoonModel`.
``[topology]``
    ``kind`` ["bidirectional"]: ``"bidirectional"``, ``"bidirectional_leader"``, ``"edges"``
    or ``"laplacian"``; ``n`` [6] followers; ``edges`` (list of ``[i, j]`` or ``[i, j, w]``,
    ``0`` = leader) for ``kind = "edges"``; ``laplacian`` (``(N+1)×(N+1)`` matrix) for
    ``kind = "laplacian"`` → :class:`~platoon_design.Topology`.
``[design]``
    ``method`` ["riccati"], ``xi``, ``W`` (number or 2×2 matrix), ``spectrum`` ["laplacian"],
    ``attack_margin`` [0], ``solver`` ["CLARABEL"], ``tol`` [1e-4] → the keyword arguments of
    :func:`~platoon_design.design_gains`.
``[gains]``
    Instead of ``[design]``: ``file`` (a :class:`~platoon_design.GainDesign` JSON, e.g. the
    output of ``platoon-design design --output``) or ``K`` (``[k_p, k_v]``, a bare gain: enough
    to simulate, not to design a trigger).
``[trigger]``
    ``scheme`` ["static"]: ``"static"``, ``"dynamic"`` or ``"periodic"``; ``sigma``, ``rho``,
    ``vartheta``, ``theta``, ``mu0`` (numbers or one per follower) → the simulator's
    broadcast rule; ``design`` [false]: when true (and always for ``platoon-design
    trigger``) the rule is designed by ``platoon_design.triggering.design_triggering`` with
    every key of the section as its keyword arguments (``objective``, ``certificate``,
    ``sigma``, ``multipliers``, ``partial``, ``W1``, ``beta``, ``rho``, ``vartheta``,
    ``theta``, ``mu0``, ``solver``, ``tol``). Without a ``[trigger]`` section the simulator
    broadcasts every step.
``[attack]``
    ``attacked_kv`` or ``gain_offset`` [``attacked_kv = 3.25``], ``targets`` [every follower]
    → :class:`~platoon_design.GainAttack`; ``sequence`` ["reference"]: ``"none"``,
    ``"reference"`` (12 steps every 100), ``"periodic"`` (``period``, ``length``, ``offset``,
    ``count``), ``"intervals"`` (``intervals = [[start, stop], ...]``), ``"persistent"``
    (from ``start_step`` to the end) or ``"random"`` (drawn from ``[budget]`` with the seed)
    → :class:`~platoon_design.AttackSequence`. Without an ``[attack]`` section: no attack.
``[budget]``
    ``preset`` (``"paper_example1"``) and/or ``zeta0``, ``tau0``, ``F0``, ``f0`` (keys given
    override the preset) → :class:`~platoon_design.AttackBudget`; ``delta_star`` [0] (s) for
    the secure-consensus verdict.
``[simulation]``
    ``steps`` [500], ``spacing`` [20], ``hold`` ["predictor"], ``control`` ["every_step"],
    ``initial_state`` ["auto": the paper's for N = 6, else random], or ``"paper"``,
    ``"random"`` or an ``(N+1)×2`` matrix; ``seed`` [0]; ``switch`` (list of tables with
    ``at_step`` and topology keys); ``scenarios`` (a batch of random scenarios, Monte Carlo);
    ``envelope`` [false] (batch: compare ``V(t)`` with the certified envelope);
    ``consensus_tol`` [1e-2].
``[limits]``
    ``comm_range``, ``max_degree``, ``leader_fanout``, ``max_links``, ``forbidden_links``,
    ``required_links`` → ``platoon_design.mitigation.BandwidthLimits``.
``[search]``
    ``lambda_min_floor``, ``top`` [10], ``method`` ["auto"], ``time_limit`` → the options of
    ``search_topologies``.
``[mitigate]``
    ``keep_consensus_window`` [true] → the option of ``mitigate`` (the attacked gain is
    ``[attack]``'s).
``[sweep]``
    ``task`` ["simulate"], ``mode`` ["grid"], ``samples``, ``seed`` [0], ``repeats`` [1],
    ``workers``, ``chunksize``, ``output`` and the table ``parameters`` (dotted key → list of
    values, or ``{low, high, log, integer}`` / ``{choices}`` for random sampling); see
    :mod:`platoon_design.sweep`.

Examples
--------
>>> cfg = Config.from_dict({"topology": {"n": 6}, "design": {"xi": 0.98 ** 0.5}})
>>> cfg.topology()
Topology(n=6, links=6, pins=[1], lambda_min=0.0581164, lambda_max=3.77091)
>>> cfg.with_values({"design.xi": 0.99}).get("design.xi")
0.99
>>> Config.from_dict({"design": {"xii": 1.0}}, source="run.toml")
Traceback (most recent call last):
...
platoon_design.errors.ConfigError: run.toml: unknown key 'design.xii' (did you mean 'xi'?); [design] takes: method, xi, W, spectrum, attack_margin, solver, tol
"""

from __future__ import annotations

import contextlib
import copy
import difflib
import functools
import json
import math
import numbers
import pathlib
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from .attacks import AttackBudget, AttackSequence, GainAttack
from .errors import ConfigError, PlatoonDesignError
from .model import PlatoonModel
from .synthesis import GainDesign, design_gains
from .topology import Topology

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = [
    "SCHEMA",
    "Config",
    "load_config",
    "parse_value",
]


# ---------------------------------------------------------------------------- value types
class _Type:
    """A value type of the schema: ``check`` returns the normalised value or raises."""

    label = "value"

    def check(self, value, key: str, source: str):
        raise NotImplementedError

    def fail(self, value, key: str, source: str, what: str | None = None):
        got = f"{type(value).__name__} {_short(value)}"
        raise ConfigError(
            f"{source}: {key} must be {what or self.label}, got {got}", key=key, source=source
        )


def _short(value) -> str:
    r = repr(value)
    return r if len(r) <= 60 else r[:57] + "..."


class _Real(_Type):
    def __init__(self, low: float | None = None, low_open: bool = False):
        self.low, self.low_open = low, low_open
        self.label = "a real number" + (
            "" if low is None else f" {'>' if low_open else '>='} {low:g}"
        )

    def check(self, value, key, source):
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            self.fail(value, key, source)
        v = float(value)
        if not math.isfinite(v):
            self.fail(value, key, source, "a finite real number")
        if self.low is not None and (v < self.low or (self.low_open and v == self.low)):
            self.fail(value, key, source)
        return v


class _Int(_Type):
    def __init__(self, low: int | None = None):
        self.low = low
        self.label = "an integer" + ("" if low is None else f" >= {low}")

    def check(self, value, key, source):
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            # JSON has one number type: accept 3.0 for 3
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            else:
                self.fail(value, key, source)
        v = int(value)
        if self.low is not None and v < self.low:
            self.fail(value, key, source)
        return v


class _Bool(_Type):
    label = "true or false"

    def check(self, value, key, source):
        if not isinstance(value, bool):
            self.fail(value, key, source)
        return value


class _Str(_Type):
    def __init__(self, choices: tuple[str, ...] | None = None):
        self.choices = choices
        self.label = "a string" if choices is None else "one of " + ", ".join(map(repr, choices))

    def check(self, value, key, source):
        if not isinstance(value, str) or (self.choices is not None and value not in self.choices):
            self.fail(value, key, source)
        return value


class _List(_Type):
    """A list of ``item`` values with an optional length (or set of lengths)."""

    def __init__(self, item: _Type, *, lengths: tuple[int, ...] | None = None, label: str = ""):
        self.item, self.lengths = item, lengths
        self.label = label or f"a list of {item.label}"

    def check(self, value, key, source):
        if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, (list, tuple)):
            self.fail(value, key, source)
        if self.lengths is not None and len(value) not in self.lengths:
            self.fail(value, key, source)
        return [self.item.check(v, f"{key}[{k}]", source) for k, v in enumerate(value)]


class _Either(_Type):
    def __init__(self, *types: _Type):
        self.types = types
        self.label = " or ".join(t.label for t in types)

    def check(self, value, key, source):
        for t in self.types:
            try:
                return t.check(value, key, source)
            except ConfigError:
                continue
        self.fail(value, key, source)


class _Table(_Type):
    """A sub-table with its own keys (used for the entries of ``simulation.switch``)."""

    def __init__(self, keys: dict[str, _Type]):
        self.keys = keys
        self.label = "a table"

    def check(self, value, key, source):
        if not isinstance(value, Mapping):
            self.fail(value, key, source)
        return _check_table(value, self.keys, key, source)


class _Free(_Type):
    """Any JSON value, checked elsewhere (``sweep.parameters``)."""

    label = "a table"

    def check(self, value, key, source):
        if not isinstance(value, Mapping):
            self.fail(value, key, source)
        return _plain(value)


_REAL = _Real()
_POS = _Real(0.0, low_open=True)
_NONNEG = _Real(0.0)
_INT = _Int()
_INT0 = _Int(0)
_INT1 = _Int(1)
_BOOL = _Bool()
_STR = _Str()
_REALS = _List(_REAL)
_REAL_OR_REALS = _Either(_REAL, _REALS)
_MATRIX = _List(_REALS, label="a matrix (list of rows of numbers)")
_PAIR = _List(_INT0, lengths=(2,), label="a pair [i, j]")
_PAIRS = _List(_PAIR, label="a list of pairs [i, j]")
_EDGE = _List(_NONNEG, lengths=(2, 3), label="an edge [i, j] or [i, j, weight]")
_EDGES = _List(_EDGE, label="a list of edges [i, j] or [i, j, weight]")

_TOPOLOGY_KEYS: dict[str, _Type] = {
    "kind": _Str(("bidirectional", "bidirectional_leader", "edges", "laplacian")),
    "n": _INT1,
    "edges": _EDGES,
    "laplacian": _MATRIX,
}

#: The schema: section → key → value type. ``SCHEMA[s].keys()`` are the allowed keys.
SCHEMA: dict[str, dict[str, _Type]] = {
    "model": {"sampling_time": _POS},
    "topology": _TOPOLOGY_KEYS,
    "design": {
        "method": _Str(("riccati", "lmi")),
        "xi": _REAL,
        "W": _Either(_REAL, _MATRIX),
        "spectrum": _Str(("laplacian", "pinned")),
        "attack_margin": _REAL,
        "solver": _STR,
        "tol": _POS,
    },
    "gains": {"file": _STR, "K": _List(_REAL, lengths=(2,), label="a pair [k_p, k_v]")},
    "trigger": {
        "scheme": _Str(("static", "dynamic", "periodic")),
        "sigma": _REAL_OR_REALS,
        "rho": _REAL_OR_REALS,
        "vartheta": _REAL_OR_REALS,
        "theta": _REAL_OR_REALS,
        "mu0": _REAL_OR_REALS,
        "design": _BOOL,
        "objective": _Str(("max_decay", "max_budget", "max_sigma")),
        "certificate": _Str(("lmi", "paper")),
        "multipliers": _Str(("auto", "per_vehicle", "aggregated")),
        "partial": _REAL,
        "W1": _REAL,
        "beta": _REAL,
        "solver": _STR,
        "tol": _POS,
    },
    "attack": {
        "attacked_kv": _REAL,
        "gain_offset": _REAL,
        "targets": _List(_INT1, label="a list of follower labels (integers >= 1)"),
        "sequence": _Str(("none", "reference", "periodic", "intervals", "persistent", "random")),
        "period": _INT1,
        "length": _INT1,
        "offset": _INT0,
        "count": _INT0,
        "intervals": _PAIRS,
        "start_step": _INT0,
    },
    "budget": {
        "preset": _Str(("paper_example1",)),
        "zeta0": _REAL,
        "tau0": _REAL,
        "F0": _REAL,
        "f0": _REAL,
        "delta_star": _NONNEG,
    },
    "simulation": {
        "steps": _INT1,
        "spacing": _REAL,
        "hold": _Str(("predictor", "zoh")),
        "control": _Str(("every_step", "held")),
        "initial_state": _Either(_Str(("auto", "paper", "random")), _MATRIX),
        "seed": _INT0,
        "switch": _List(
            _Table({"at_step": _INT0, **_TOPOLOGY_KEYS}),
            label="a list of tables {at_step, kind, n, edges, laplacian}",
        ),
        "scenarios": _INT1,
        "envelope": _BOOL,
        "consensus_tol": _POS,
    },
    "limits": {
        "comm_range": _INT,
        "max_degree": _INT,
        "leader_fanout": _INT,
        "max_links": _INT,
        "forbidden_links": _PAIRS,
        "required_links": _PAIRS,
    },
    "search": {
        "lambda_min_floor": _REAL,
        "top": _INT1,
        "method": _Str(("auto", "exact", "heuristic")),
        "time_limit": _POS,
    },
    "mitigate": {"keep_consensus_window": _BOOL},
    "sweep": {
        "task": _Str(("design", "trigger", "simulate", "search", "mitigate")),
        "mode": _Str(("grid", "random")),
        "samples": _INT1,
        "seed": _INT0,
        "repeats": _INT1,
        "workers": _INT1,
        "chunksize": _INT1,
        "output": _STR,
        "parameters": _Free(),
    },
}


def _plain(value):
    """Deep copy into plain JSON types (dict, list, str, int, float, bool, None)."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _unknown(key: str, known, where: str, source: str) -> ConfigError:
    name = key.rsplit(".", 1)[-1]
    close = difflib.get_close_matches(name, list(known), n=1, cutoff=0.5)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return ConfigError(
        f"{source}: unknown key {key!r}{hint}; {where} takes: {', '.join(known)}",
        key=key,
        source=source,
    )


def _check_table(table: Mapping, keys: dict[str, _Type], prefix: str, source: str) -> dict:
    out = {}
    for k, v in table.items():
        key = f"{prefix}.{k}"
        if k not in keys:
            raise _unknown(key, keys, f"[{prefix}]", source)
        if v is None:  # JSON null: not given
            continue
        out[k] = keys[k].check(v, key, source)
    return out


def _validate(data: Mapping, source: str) -> dict:
    if not isinstance(data, Mapping):
        raise ConfigError(
            f"{source}: a configuration must be a table of sections, got {type(data).__name__}",
            source=source,
        )
    out = {}
    for section, table in data.items():
        if section not in SCHEMA:
            close = difflib.get_close_matches(str(section), list(SCHEMA), n=1)
            hint = f" (did you mean [{close[0]}]?)" if close else ""
            raise ConfigError(
                f"{source}: unknown section [{section}]{hint}; sections: {', '.join(SCHEMA)}",
                key=str(section),
                source=source,
            )
        if table is None:
            continue
        if not isinstance(table, Mapping):
            raise ConfigError(
                f"{source}: [{section}] must be a table of keys, got {type(table).__name__} "
                f"{_short(table)}",
                key=str(section),
                source=source,
            )
        out[section] = _check_table(table, SCHEMA[section], section, source)
    return out


def parse_value(text: str):
    """Parse a command-line value: JSON or a TOML value if it parses, else the plain string.

    Parameters
    ----------
    text : str
        The value as typed (``--set key=TEXT``).

    Returns
    -------
    object
        A number, bool, list, table or string.

    Examples
    --------
    >>> parse_value("0.5"), parse_value("[[0, 1], [1, 2]]"), parse_value("edges"), parse_value("true")
    (0.5, [[0, 1], [1, 2]], 'edges', True)
    """
    try:
        return json.loads(text)
    except ValueError:
        pass
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def _split_key(key: str, source: str) -> tuple[str, str]:
    if not isinstance(key, str) or key.count(".") != 1:
        raise ConfigError(
            f"{source}: {key!r} is not a config key; give it as section.key, e.g. design.xi",
            key=str(key),
            source=source,
        )
    section, name = key.split(".")
    if section not in SCHEMA:
        raise ConfigError(
            f"{source}: unknown section in {key!r}; sections: {', '.join(SCHEMA)}",
            key=key,
            source=source,
        )
    if name not in SCHEMA[section]:
        raise _unknown(key, SCHEMA[section], f"[{section}]", source)
    return section, name


@contextlib.contextmanager
def _building(section: str, source: str, *, api: bool = False):
    """Turn a ValueError/TypeError into a ConfigError naming the section.

    For constructors of value objects (``api=False``) every such error is the config's
    fault. For design and analysis functions (``api=True``) the toolbox's own errors
    (infeasible design, solver failure, ...) pass through unchanged: they are results, not
    bad input; the remaining ValueError/TypeError are options that do not fit together.
    """
    try:
        yield
    except ConfigError:
        raise
    except PlatoonDesignError:
        if api:
            raise
        exc = sys.exc_info()[1]
        raise ConfigError(f"{source}: [{section}] {exc}", key=section, source=source) from exc
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"{source}: [{section}] {exc}", key=section, source=source) from exc


# ---------------------------------------------------------------------------- the Config
@dataclass(frozen=True, eq=False)
class Config:
    """A validated configuration: the sections and keys that were given, nothing else.

    Build it with :func:`load_config` (a file), :meth:`from_dict` or :meth:`with_values`;
    the builder methods (:meth:`topology`, :meth:`gain_design`, ...) turn it into the
    toolbox's objects. Instances are immutable; :meth:`to_dict` returns a copy.

    Parameters
    ----------
    data : dict
        Validated sections (as returned by :meth:`to_dict`).
    source : str
        Where the values came from (file name), used in error messages.
    base_dir : str, optional
        Directory against which relative paths are resolved.
    """

    data: dict = field(repr=False)
    source: str = "<config>"
    base_dir: str | None = None

    # ---------------------------------------------------------------- construction
    @classmethod
    def from_dict(
        cls, data: Mapping, *, source: str = "<config>", base_dir: str | None = None
    ) -> Config:
        """Validate a dict of sections (as read from TOML/JSON) into a :class:`Config`."""
        return cls(_validate(_plain(data), source), source, base_dir)

    def to_dict(self) -> dict:
        """The sections and keys given, as plain JSON data (a copy)."""
        return copy.deepcopy(self.data)

    def __repr__(self) -> str:
        keys = ", ".join(f"{s}({len(t)})" for s, t in self.data.items())
        return f"Config(source={self.source!r}, sections=[{keys}])"

    def __eq__(self, other) -> bool:
        return isinstance(other, Config) and self.data == other.data

    __hash__ = None  # type: ignore[assignment]

    def has(self, section: str) -> bool:
        """``True`` when ``[section]`` was given (even empty)."""
        return section in self.data

    def get(self, key: str, default=None):
        """Value of the dotted ``key`` (``"design.xi"``), or ``default`` when not given."""
        section, name = _split_key(key, self.source)
        return copy.deepcopy(self.data.get(section, {}).get(name, default))

    def section(self, section: str) -> dict:
        """The keys given in ``[section]`` (a copy; empty when absent)."""
        if section not in SCHEMA:
            raise ConfigError(f"unknown section [{section}]; sections: {', '.join(SCHEMA)}")
        return copy.deepcopy(self.data.get(section, {}))

    def with_values(self, values: Mapping[str, object], *, source: str | None = None) -> Config:
        """A copy with dotted keys set (``None`` removes a key); each value is validated.

        ``source`` names where the values came from in error messages (default: this
        configuration's source).
        """
        src = self.source if source is None else source
        data = self.to_dict()
        for key, value in values.items():
            section, name = _split_key(key, src)
            table = data.setdefault(section, {})
            if value is None:
                table.pop(name, None)
            else:
                table[name] = SCHEMA[section][name].check(_plain(value), key, src)
        combined = self.source if src == self.source else f"{self.source} + {src}"
        return Config(data, combined, self.base_dir)

    def without(self, *sections: str) -> Config:
        """A copy without the given sections."""
        data = {s: t for s, t in self.to_dict().items() if s not in sections}
        return Config(data, self.source, self.base_dir)

    def canonical(self, *sections: str) -> str:
        """Canonical JSON of the given sections (all when none given): a stable cache/hash key."""
        d = self.data if not sections else {s: self.data[s] for s in sections if s in self.data}
        return json.dumps(d, sort_keys=True, separators=(",", ":"))

    def _path(self, value: str) -> pathlib.Path:
        p = pathlib.Path(value).expanduser()
        if not p.is_absolute() and self.base_dir is not None:
            p = pathlib.Path(self.base_dir) / p
        return p

    # ---------------------------------------------------------------- builders
    def model(self) -> PlatoonModel:
        """:class:`~platoon_design.PlatoonModel` of ``[model]``."""
        with _building("model", self.source):
            return PlatoonModel(**self.section("model"))

    def topology(self) -> Topology:
        """:class:`~platoon_design.Topology` of ``[topology]`` (default: BD with N = 6)."""
        return _topology(self.section("topology"), "topology", self.source)

    def switches(self) -> tuple:
        """``simulation.switch`` as ``TopologySwitch`` objects."""
        from .simulation import TopologySwitch

        out = []
        for k, spec in enumerate(self.get("simulation.switch", [])):
            where = f"simulation.switch[{k}]"
            spec = dict(spec)
            if "at_step" not in spec:
                raise ConfigError(
                    f"{self.source}: {where} needs at_step", key=where, source=self.source
                )
            at = spec.pop("at_step")
            topo = _topology(spec, where, self.source)
            with _building(where, self.source):
                out.append(TopologySwitch(at, topo))
        return tuple(out)

    def design_options(self) -> dict:
        """Keyword arguments of :func:`~platoon_design.design_gains` from ``[design]``."""
        opts = self.section("design")
        if isinstance(opts.get("W"), list):
            opts["W"] = np.asarray(opts["W"], dtype=float)
        return opts

    def gain_design(self) -> GainDesign:
        """The certified gain: ``gains.file`` if given, else :func:`design_gains` on ``[design]``.

        Designs are cached per process on the canonical ``[model]``, ``[topology]`` and
        ``[design]`` sections (the solve is deterministic), so a sweep that varies only, say,
        ``trigger.sigma`` designs once per worker.

        Raises
        ------
        ConfigError
            ``gains.K`` is given (a bare gain has no certificate), or both ``[gains]`` and
            ``[design]`` are given, or ``gains.file`` cannot be read.
        InfeasibleDesignError, SolverError
            From :func:`design_gains`.
        """
        gains = self.section("gains")
        if gains and self.has("design"):
            raise ConfigError(
                f"{self.source}: give [gains] or [design], not both",
                key="gains",
                source=self.source,
            )
        if "K" in gains and "file" in gains:
            raise ConfigError(
                f"{self.source}: give gains.file or gains.K, not both",
                key="gains.K",
                source=self.source,
            )
        if "K" in gains:
            raise ConfigError(
                f"{self.source}: gains.K is a bare gain without a Lyapunov certificate; this "
                "needs a designed gain ([design] or gains.file)",
                key="gains.K",
                source=self.source,
            )
        if "file" in gains:
            return _read_gain_design(self._path(gains["file"]), self.source)
        self.topology()  # validate the topology section with its own messages first
        self.model()
        with _building("design", self.source, api=True):
            return _design_cached(self.canonical("model", "topology", "design"))

    def gains(self):
        """What the simulator needs: the :class:`GainDesign` or, with ``gains.K``, the bare gain."""
        K = self.get("gains.K")
        if K is not None and "file" not in self.section("gains") and not self.has("design"):
            return np.asarray([K], dtype=float)
        return self.gain_design()

    def trigger_rule(self):
        """The simulator's broadcast rule from ``[trigger]`` (``PeriodicTrigger`` when absent).

        With ``trigger.design = true`` use :meth:`triggering_options` and
        ``design_triggering`` instead; this method then raises.
        """
        from .simulation import DynamicTrigger, PeriodicTrigger, StaticTrigger

        t = self.section("trigger")
        if not self.has("trigger"):
            return PeriodicTrigger()
        if t.get("design"):
            raise ConfigError(
                f"{self.source}: trigger.design = true: the rule comes from design_triggering",
                key="trigger.design",
                source=self.source,
            )
        scheme = t.get("scheme", "static")
        names = {
            "static": ("sigma",),
            "dynamic": ("sigma", "rho", "vartheta", "theta", "mu0"),
            "periodic": (),
        }[scheme]
        self._only(
            "trigger",
            t,
            (*names, "scheme", "design"),
            f"a given {scheme} rule (trigger.design = false)",
        )
        missing = [k for k in names if k not in t]
        if missing:
            raise ConfigError(
                f"{self.source}: trigger scheme {scheme!r} needs "
                + ", ".join(f"trigger.{k}" for k in missing),
                key=f"trigger.{missing[0]}",
                source=self.source,
            )
        with _building("trigger", self.source):
            if scheme == "static":
                return StaticTrigger(t["sigma"])
            if scheme == "dynamic":
                return DynamicTrigger(*(t[k] for k in names))
            return PeriodicTrigger()

    def triggering_options(self) -> dict:
        """Keyword arguments of ``design_triggering`` from ``[trigger]``, ``[attack]``, ``[budget]``.

        Every ``[trigger]`` key but ``design`` is passed on (``design_triggering`` checks
        which ones apply to the chosen scheme and certificate); the attack is ``[attack]``'s
        gain attack; with ``objective = "max_sigma"`` the required budget is ``[budget]``
        with ``budget.delta_star``.
        """
        t = self.section("trigger")
        t.pop("design", None)
        t.setdefault("scheme", "static")
        if t["scheme"] == "periodic":
            raise ConfigError(
                f"{self.source}: trigger.scheme 'periodic' has nothing to design; "
                "use 'static' or 'dynamic'",
                key="trigger.scheme",
                source=self.source,
            )
        t["attack"] = self.gain_attack()
        if t.get("objective") == "max_sigma":
            t["budget"] = self.budget()
            t["delta_star"] = self.delta_star()
        return t

    def gain_attack(self) -> GainAttack:
        """:class:`~platoon_design.GainAttack` of ``[attack]`` (``k_v = 3.25`` by default)."""
        a = self.section("attack")
        with _building("attack", self.source):
            return GainAttack(
                attacked_kv=a.get("attacked_kv"),
                gain_offset=a.get("gain_offset"),
                targets=None if a.get("targets") is None else tuple(a["targets"]),
            )

    def budget(self) -> AttackBudget | None:
        """:class:`~platoon_design.AttackBudget` of ``[budget]`` (``None`` when absent)."""
        if not self.has("budget"):
            return None
        b = self.section("budget")
        b.pop("delta_star", None)
        values = {}
        if b.pop("preset", None) == "paper_example1":
            values = AttackBudget.paper_example1().to_dict()
        values.update(b)
        missing = [k for k in ("zeta0", "tau0", "F0", "f0") if k not in values]
        if missing:
            raise ConfigError(
                f"{self.source}: [budget] needs "
                + ", ".join(f"budget.{k}" for k in missing)
                + " (or preset = 'paper_example1')",
                key=f"budget.{missing[0]}",
                source=self.source,
            )
        with _building("budget", self.source):
            return AttackBudget(**values)

    def attack(self, steps: int | None = None):
        """The simulator's ``attack`` argument: ``None``, or ``(sequence or budget, GainAttack)``.

        ``sequence = "random"`` returns the budget: the simulator draws the sequence with its
        ``rng`` (so it follows the run's seed).
        """
        if not self.has("attack"):
            return None
        a = self.section("attack")
        steps = self.get("simulation.steps", 500) if steps is None else steps
        T = self.model().sampling_time
        kind = a.get("sequence", "reference")
        used = {
            "none": (),
            "reference": (),
            "random": (),
            "periodic": ("period", "length", "offset", "count"),
            "intervals": ("intervals",),
            "persistent": ("start_step",),
        }[kind]
        self._only(
            "attack",
            a,
            (*used, "sequence", "attacked_kv", "gain_offset", "targets"),
            f"sequence = {kind!r}",
        )
        gain = self.gain_attack()
        with _building("attack", self.source):
            if kind == "none":
                return None
            if kind == "reference":
                return AttackSequence.reference(steps, sampling_time=T), gain
            if kind == "random":
                budget = self.budget()
                if budget is None:
                    raise ConfigError(
                        f"{self.source}: attack.sequence = 'random' needs a [budget] section",
                        key="attack.sequence",
                        source=self.source,
                    )
                return budget, gain
            if kind == "periodic":
                for k in ("period", "length"):
                    if k not in a:
                        raise ConfigError(
                            f"{self.source}: attack.sequence = 'periodic' needs attack.{k}",
                            key=f"attack.{k}",
                            source=self.source,
                        )
                seq = AttackSequence.periodic(
                    a["period"],
                    a["length"],
                    steps,
                    offset=a.get("offset", 0),
                    count=a.get("count"),
                    sampling_time=T,
                )
                return seq, gain
            if kind == "intervals":
                ivs = tuple(tuple(iv) for iv in a.get("intervals", []))
                return AttackSequence(ivs, steps, T), gain
            start = a.get("start_step", 0)
            return AttackSequence(((start, steps),) if start < steps else (), steps, T), gain

    def delta_star(self) -> float:
        """``budget.delta_star`` (s), default 0."""
        return float(self.get("budget.delta_star", 0.0))

    def initial_state(self, n: int, rng) -> np.ndarray:
        """``simulation.initial_state`` for ``n`` followers (random draws use ``rng``)."""
        from .simulation import paper_initial_state, random_initial_state

        x = self.get("simulation.initial_state", "auto")
        if x == "auto":
            x = "paper" if n == 6 else "random"
        if x == "paper":
            if n != 6:
                raise ConfigError(
                    f"{self.source}: simulation.initial_state = 'paper' is for N = 6, "
                    f"the topology has N = {n}",
                    key="simulation.initial_state",
                    source=self.source,
                )
            return paper_initial_state()
        if x == "random":
            spacing = self.get("simulation.spacing", 20.0)
            return random_initial_state(n, rng, spacing=spacing)
        return np.asarray(x, dtype=float)

    def simulation_options(self) -> dict:
        """``steps``, ``spacing``, ``hold``, ``control`` and ``switch`` for the simulator."""
        s = self.section("simulation")
        opts = {k: s[k] for k in ("steps", "spacing", "hold", "control") if k in s}
        sw = self.switches()
        if sw:
            opts["switch"] = sw
        return opts

    def limits(self):
        """``BandwidthLimits`` of ``[limits]``."""
        from .mitigation import BandwidthLimits

        lim = self.section("limits")
        if "comm_range" not in lim:
            raise ConfigError(
                f"{self.source}: [limits] needs limits.comm_range",
                key="limits.comm_range",
                source=self.source,
            )
        with _building("limits", self.source):
            return BandwidthLimits(
                lim.pop("comm_range"),
                **{
                    k: (tuple(tuple(p) for p in v) if k.endswith("_links") else v)
                    for k, v in lim.items()
                },
            )

    def search_options(self) -> dict:
        """Keyword arguments of ``search_topologies`` from ``[search]``."""
        return self.section("search")

    def mitigate_options(self) -> dict:
        """Keyword arguments of ``mitigate`` from ``[mitigate]`` (and ``search.method``,
        ``search.time_limit``, which ``mitigate`` passes to its search)."""
        search = self.section("search")
        extra = [k for k in search if k not in ("method", "time_limit")]
        if extra:
            raise ConfigError(
                f"{self.source}: search.{extra[0]} is not used by mitigate (it takes "
                "search.method and search.time_limit)",
                key=f"search.{extra[0]}",
                source=self.source,
            )
        return {**self.section("mitigate"), **search}

    def attacked_kv(self, gain_design: GainDesign) -> float:
        """The attacked ``k_v`` of ``[attack]`` for ``gain_design`` (``k_v + gain_offset``)."""
        return float(self.gain_attack().attacked_gain(gain_design.K)[0, 1])

    def _only(self, section: str, table: dict, allowed, why: str) -> None:
        extra = [k for k in table if k not in allowed]
        if extra:
            raise ConfigError(
                f"{self.source}: {section}.{extra[0]} is not used with {why}",
                key=f"{section}.{extra[0]}",
                source=self.source,
            )


# ---------------------------------------------------------------------------- helpers
def _topology(spec: dict, where: str, source: str) -> Topology:
    """Build (and cache per process: topologies are immutable) the topology of ``spec``."""
    return _topology_cached(json.dumps(spec, sort_keys=True), where, source)


@functools.lru_cache(maxsize=256)
def _topology_cached(key: str, where: str, source: str) -> Topology:
    return _build_topology(json.loads(key), where, source)


def _build_topology(spec: dict, where: str, source: str) -> Topology:
    kind = spec.get("kind", "bidirectional")
    used = {
        "bidirectional": ("n",),
        "bidirectional_leader": ("n",),
        "edges": ("n", "edges"),
        "laplacian": ("n", "laplacian"),
    }[kind]
    extra = [k for k in spec if k not in (*used, "kind")]
    if extra:
        raise ConfigError(
            f"{source}: {where}.{extra[0]} is not used with kind = {kind!r}",
            key=f"{where}.{extra[0]}",
            source=source,
        )
    with _building(where, source):
        if kind == "bidirectional":
            return Topology.bidirectional(spec.get("n", 6))
        if kind == "bidirectional_leader":
            return Topology.bidirectional_leader(spec.get("n", 6))
        if kind == "edges":
            if "edges" not in spec or "n" not in spec:
                raise ConfigError(
                    f"{source}: {where} with kind = 'edges' needs {where}.n and {where}.edges",
                    key=f"{where}.edges",
                    source=source,
                )
            edges = [
                (int(e[0]), int(e[1])) if len(e) == 2 else (int(e[0]), int(e[1]), e[2])
                for e in spec["edges"]
            ]
            bad = [e for e in spec["edges"] if any(float(v) != int(v) for v in e[:2])]
            if bad:
                raise ConfigError(
                    f"{source}: {where}.edges must hold integer vehicle labels, got {bad[0]}",
                    key=f"{where}.edges",
                    source=source,
                )
            return Topology.from_edges(spec["n"], edges)
        if "laplacian" not in spec:
            raise ConfigError(
                f"{source}: {where} with kind = 'laplacian' needs {where}.laplacian",
                key=f"{where}.laplacian",
                source=source,
            )
        topo = Topology.from_laplacian(np.asarray(spec["laplacian"], dtype=float))
        if "n" in spec and spec["n"] != topo.n:
            raise ConfigError(
                f"{source}: {where}.n = {spec['n']} but the Laplacian has N = {topo.n}",
                key=f"{where}.n",
                source=source,
            )
        return topo


@functools.lru_cache(maxsize=64)
def _design_cached(key: str) -> GainDesign:
    cfg = Config.from_dict(json.loads(key))
    return design_gains(cfg.topology(), cfg.model(), **cfg.design_options())


def _read_gain_design(path: pathlib.Path, source: str) -> GainDesign:
    try:
        data = json.loads(path.read_text())
    except OSError as exc:
        raise ConfigError(
            f"{source}: gains.file cannot be read: {exc}", key="gains.file", source=source
        ) from exc
    except ValueError as exc:
        raise ConfigError(
            f"{source}: gains.file {path} is not JSON: {exc}", key="gains.file", source=source
        ) from exc
    if isinstance(data, Mapping) and "result" in data and "command" in data:
        data = data["result"]  # the JSON written by `platoon-design design --output`
    try:
        return GainDesign.from_dict(data)
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(
            f"{source}: gains.file {path} does not hold a GainDesign ({type(exc).__name__}: {exc})",
            key="gains.file",
            source=source,
        ) from exc


def load_config(path, *, overrides: Mapping[str, object] | None = None) -> Config:
    """Read a TOML (``.toml``) or JSON (``.json``) configuration file.

    Parameters
    ----------
    path : str or path-like
        The file; its suffix chooses the format.
    overrides : mapping of dotted key → value, optional
        Applied after reading (validated, errors name ``command line``).

    Returns
    -------
    Config

    Raises
    ------
    ConfigError
        The file cannot be read or parsed, or holds an unknown section or key or a value of
        the wrong type; the message names the file and the key.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "run.toml"
    >>> _ = p.write_text('[topology]\\nn = 4\\n[design]\\nxi = "high"\\n')
    >>> load_config(p)
    Traceback (most recent call last):
    ...
    platoon_design.errors.ConfigError: run.toml: design.xi must be a real number, got str 'high'
    """
    path = pathlib.Path(path)
    name = path.name
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ConfigError(f"{name}: cannot read the configuration: {exc}", source=name) from exc
    suffix = path.suffix.lower()
    loaders: dict[str, Callable] = {
        ".toml": lambda b: tomllib.loads(b.decode("utf-8")),
        ".json": lambda b: json.loads(b.decode("utf-8")),
    }
    if suffix not in loaders:
        raise ConfigError(
            f"{name}: unknown configuration format {suffix!r}; use .toml or .json", source=name
        )
    try:
        data = loaders[suffix](raw)
    except (ValueError, UnicodeDecodeError) as exc:  # TOMLDecodeError, JSONDecodeError
        fmt = "TOML" if suffix == ".toml" else "JSON"
        raise ConfigError(f"{name}: not valid {fmt}: {exc}", source=name) from exc
    cfg = Config.from_dict(data, source=name, base_dir=str(path.resolve().parent))
    if overrides:
        cfg = cfg.with_values(overrides, source="command line")
    return cfg
