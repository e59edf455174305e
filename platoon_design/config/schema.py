"""The configuration schema: value types, section → key → type, and parsing of values.

Every value type's ``check`` returns the normalised value or raises a
:class:`~platoon_design.errors.ConfigError` naming the file and the dotted key.
"""

from __future__ import annotations

import contextlib
import difflib
import math
import numbers
import sys
from collections.abc import Mapping

import numpy as np

from .._choices import (
    CERTIFICATES,
    CONTROLS,
    HOLDS,
    MULTIPLIERS,
    SCHEMES,
    SEARCH_METHODS,
    SPECTRA,
)
from .._choices import SYNTHESIS_METHODS as METHODS
from .._choices import TRIGGER_OBJECTIVES as OBJECTIVES
from ..errors import ConfigError, PlatoonDesignError

if sys.version_info >= (3, 11):
    pass
else:  # pragma: no cover - exercised on Python 3.10 only
    pass

__all__ = ["DEFAULTS", "SCHEMA"]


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
    try:
        r = repr(value)
    except (ValueError, RecursionError):  # an int of > 4300 digits, a structure too deep
        return f"<{type(value).__name__} too large to show>"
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
        try:
            v = float(value)
        except OverflowError:  # an integer beyond the float range
            v = math.inf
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
        # one rule with the Python API (check_int): an integer is an int, never a float
        # such as 10.0 (TOML writes integers without a decimal point; so does JSON)
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            if isinstance(value, float) and value.is_integer() and abs(value) < 1e15:
                self.fail(value, key, source, f"{self.label} (write {int(value)}, not {value!r})")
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

#: Topology kinds of ``[topology]`` (the :class:`~platoon_design.Topology` constructors):
#: ``pf``/``plf`` are ``r``-predecessor(-leader) following, ``tpf``/``tplf`` their ``r = 2``.
TOPOLOGY_KINDS = (
    "bidirectional",
    "bidirectional_leader",
    "pf",
    "plf",
    "tpf",
    "tplf",
    "edges",
    "laplacian",
)
#: Vehicle model kinds of ``[model]`` (the :class:`~platoon_design.PlatoonModel` constructors).
MODEL_KINDS = ("euler", "zoh", "lag", "matrices", "continuous")
#: When an ``[attack]`` is active (``attack.sequence``).
ATTACK_SEQUENCES = ("none", "reference", "periodic", "intervals", "persistent", "random")
#: Named attack budgets (``budget.preset``).
BUDGET_PRESETS = ("paper_example1",)
#: Named initial states (``simulation.initial_state``; a matrix is accepted too).
INITIAL_STATES = ("auto", "paper", "random")
#: Objectives of ``platoon_design.codesign.co_design`` (``codesign.objective``).
CODESIGN_OBJECTIVES = ("min_broadcasts", "max_sigma", "max_budget")
#: The tasks a configuration can run (``sweep.task`` / the CLI subcommands).
TASKS = ("design", "trigger", "simulate", "search", "mitigate", "sumo")
#: How a sweep chooses its points (``sweep.mode``).
SWEEP_MODES = ("grid", "random")

_TOPOLOGY_KEYS: dict[str, _Type] = {
    "kind": _Str(TOPOLOGY_KINDS),
    "n": _INT1,
    "r": _INT1,
    "edges": _EDGES,
    "laplacian": _MATRIX,
    "directed": _BOOL,
}

#: The schema: section → key → value type. ``SCHEMA[s].keys()`` are the allowed keys.
SCHEMA: dict[str, dict[str, _Type]] = {
    "model": {
        "kind": _Str(MODEL_KINDS),
        "sampling_time": _POS,
        "tau": _POS,
        "A": _MATRIX,
        "B": _MATRIX,
    },
    "topology": _TOPOLOGY_KEYS,
    "design": {
        "method": _Str(METHODS),
        "xi": _REAL,
        "W": _Either(_REAL, _MATRIX),
        "spectrum": _Str(SPECTRA),
        "attack_margin": _REAL,
        "solver": _STR,
        "tol": _POS,
    },
    "gains": {"file": _STR, "K": _List(_REAL, lengths=(2,), label="a pair [k_p, k_v]")},
    "trigger": {
        "scheme": _Str(SCHEMES),
        "sigma": _REAL_OR_REALS,
        "rho": _REAL_OR_REALS,
        "vartheta": _REAL_OR_REALS,
        "theta": _REAL_OR_REALS,
        "mu0": _REAL_OR_REALS,
        "design": _BOOL,
        "objective": _Str(OBJECTIVES),
        "certificate": _Str(CERTIFICATES),
        "multipliers": _Str(MULTIPLIERS),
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
        "sequence": _Str(ATTACK_SEQUENCES),
        "period": _INT1,
        "length": _INT1,
        "offset": _INT0,
        "count": _INT0,
        "intervals": _PAIRS,
        "start_step": _INT0,
    },
    "budget": {
        "preset": _Str(BUDGET_PRESETS),
        "zeta0": _REAL,
        "tau0": _REAL,
        "F0": _REAL,
        "f0": _REAL,
        "delta_star": _NONNEG,
    },
    "simulation": {
        "steps": _INT1,
        "spacing": _REAL,
        "hold": _Str(HOLDS),
        "control": _Str(CONTROLS),
        "initial_state": _Either(_Str(INITIAL_STATES), _MATRIX),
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
        "method": _Str(SEARCH_METHODS),
        "time_limit": _POS,
    },
    "mitigate": {"keep_consensus_window": _BOOL},
    "codesign": {  # platoon_design.codesign.co_design (the codesign command)
        "objective": _Str(CODESIGN_OBJECTIVES),
        "gain": _MATRIX,
        "budget": _NONNEG,
        "required_decay": _NONNEG,
        "min_sigma": _NONNEG,
        "max_consensus_time": _POS,
        "kp_range": _List(_POS, lengths=(2,), label="a pair [low, high]"),
        "grid": _Int(2),
        "topologies": _INT1,
        "candidates": _INT1,
        "provisional": _POS,
        "steps": _INT1,
        "seed": _INT0,
        "scheme": _Str(("static", "dynamic")),
        "mu0": _POS,
        "solver": _STR,
        "time_limit": _POS,
        "progress": _BOOL,
        "hold": _Str(("predictor", "zoh")),
    },
    "sumo": {  # platoon_design.sumo.simulate_sumo (the sumo task)
        "model_lag": _NONNEG,
        "max_accel": _POS,
        "max_decel": _POS,
        "vehicle_length": _POS,
        "emergency_decel": _POS,
        "stop_at_collision": _BOOL,
        "output_dir": _STR,
        "fcd": _BOOL,
    },
    "sweep": {
        "task": _Str(TASKS),
        "mode": _Str(SWEEP_MODES),
        "samples": _INT1,
        "seed": _INT0,
        "repeats": _INT1,
        "workers": _INT1,
        "chunksize": _INT1,
        "output": _STR,
        "parameters": _Free(),
    },
}


#: Keys each topology kind reads (besides ``kind``).
KIND_KEYS = {
    "bidirectional": ("n",),
    "bidirectional_leader": ("n",),
    "pf": ("n", "r"),
    "plf": ("n", "r"),
    "tpf": ("n",),
    "tplf": ("n",),
    "edges": ("n", "edges", "directed"),
    "laplacian": ("n", "laplacian", "directed"),
}
#: Keys each model kind reads (besides ``kind``).
MODEL_KIND_KEYS = {
    "euler": ("sampling_time",),
    "zoh": ("sampling_time",),
    "lag": ("sampling_time", "tau"),
    "matrices": ("sampling_time", "A", "B"),
    "continuous": ("sampling_time", "A", "B"),
}
#: Keys each attack sequence reads (besides ``sequence`` and the gain attack's keys).
SEQUENCE_KEYS = {
    "none": (),
    "reference": (),
    "random": (),
    "periodic": ("period", "length", "offset", "count"),
    "intervals": ("intervals",),
    "persistent": ("start_step",),
}
#: Keys each given (not designed) broadcast rule reads.
RULE_KEYS = {
    "static": ("sigma",),
    "dynamic": ("sigma", "rho", "vartheta", "theta", "mu0"),
    "periodic": (),
}
#: Defaults the configuration itself gives (keys whose default is not an API argument's):
#: the one place they are written; the builders, the sweep and the CLI's help read them.
DEFAULTS: dict[str, object] = {
    "model.kind": "euler",
    "topology.kind": "bidirectional",
    "topology.n": 6,
    "trigger.scheme": "static",
    "trigger.design": False,
    "attack.sequence": "reference",
    "budget.delta_star": 0.0,
    "simulation.initial_state": "auto",
    "simulation.seed": 0,
    "simulation.consensus_tol": 1e-2,
    "simulation.envelope": False,
    "sweep.task": "simulate",
    "sweep.mode": "grid",
    "sweep.seed": 0,
    "sweep.repeats": 1,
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


#: Longest key echoed in a message or handed to difflib for a suggestion.
_MAX_KEY = 80


def _suggest(name: str, known) -> str | None:
    """The closest known name (difflib), skipped for names too long to be a typo."""
    if len(name) > _MAX_KEY:
        return None
    close = difflib.get_close_matches(name, list(known), n=1, cutoff=0.5)
    return close[0] if close else None


def _key_text(key) -> str:
    text = repr(str(key))
    return text if len(text) <= _MAX_KEY else text[: _MAX_KEY - 3] + "..."


def _unknown(key: str, known, where: str, source: str) -> ConfigError:
    name = key.rsplit(".", 1)[-1]
    close = _suggest(name, known)
    hint = f" (did you mean {close!r}?)" if close else ""
    return ConfigError(
        f"{source}: unknown key {_key_text(key)}{hint}; {where} takes: {', '.join(known)}",
        key=key[:_MAX_KEY],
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
