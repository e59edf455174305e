"""One JSON codec for the frozen result dataclasses.

Every result class inherits :class:`Record`, which gives it ``to_dict`` and ``from_dict`` through
this codec; a class whose format needs options names them in two class attributes (not
dataclass fields)::

    @dataclass(frozen=True)
    class Result(_serial.Record):
        _codec_write = _serial.codec(finite=True)  # keywords of :func:`to_dict`
        _codec_read = _serial.codec(decode={"x": array(np.int64)})  # of :func:`from_dict`

Conventions (they are the formats the hand-written methods used, kept byte for byte):

* one key per ``init`` field, in field order (``init=False`` fields such as a cached mask
  are rebuilt by ``__post_init__`` and not written);
* ``numpy`` arrays become nested lists (``ndarray.tolist()``), tuples become lists, numpy
  scalars become Python numbers, ``None`` stays ``None``; non-finite floats are written as they
  are (``NaN``/``Infinity`` in :func:`json.dumps`) unless the class asks otherwise with
  ``nan_to_none`` (a NaN field becomes ``null``) or ``finite`` (every non-finite float in the
  whole record becomes ``null``);
* a nested dataclass is written by its own ``to_dict`` (so a class with a custom format, such
  as a trigger rule, keeps it) and read back by its own ``from_dict``;
* reading is driven by the field types (:func:`typing.get_type_hints`): ``float`` reads a
  number (``null`` → NaN), ``int``/``bool``/``str`` check the kind, ``X | None`` accepts
  ``null``, ``tuple[X, ...]`` and ``tuple[X, Y]`` read element-wise, ``np.ndarray`` reads a
  float array (boolean lists give boolean arrays; pass ``decode={"name": array(np.int64)}``
  for integer arrays), ``float | np.ndarray`` reads either, ``dict`` is copied; a missing key
  takes the field's default; an unknown key is an error.

A field whose format is not the plain dump takes a hook: ``encode={"name": fn}`` /
``decode={"name": fn}``; computed extras written for the reader's convenience go through
``extra=`` and are dropped again with ``ignore=``.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import types
import typing
from collections.abc import Callable, Collection, Mapping
from functools import cache
from typing import Any, TypeVar

import numpy as np

from .errors import SerializationError

__all__ = ["Record", "array", "codec", "from_dict", "jsonable", "nan_to_none", "to_dict"]

T = TypeVar("T")

_NONE = type(None)


# ----------------------------------------------------------------------------------- encoding
def nan_to_none(value):
    """``None`` for a NaN float, the value otherwise (scalars only)."""
    if isinstance(value, float) and math.isnan(value):
        return None
    return value


_nan_none = nan_to_none


def jsonable(value):
    """Plain JSON data with every non-finite float replaced by ``None`` (recursive).

    Examples
    --------
    >>> jsonable({"a": (1.0, float("inf")), "b": np.array([0.5, np.nan]), "c": np.int64(3)})
    {'a': [1.0, None], 'b': [0.5, None], 'c': 3}
    """
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


def _plain(value):
    """One value as plain JSON data (non-finite floats kept)."""
    if value is None or isinstance(value, (str, bool, int, float)):
        return value.item() if isinstance(value, np.generic) else value
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        own = getattr(value, "to_dict", None)
        return own() if own is not None else to_dict(value)
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    raise SerializationError(f"cannot write a {type(value).__name__} as JSON data")


def to_dict(
    obj,
    *,
    encode: Mapping[str, Callable[[Any], Any]] | None = None,
    nan_to_none: bool | Collection[str] = False,
    finite: bool = False,
    extra: Mapping[str, Any] | None = None,
    omit_default: Collection[str] = (),
) -> dict:
    """JSON-serialisable dictionary of a dataclass instance.

    Parameters
    ----------
    obj : dataclass instance
    encode : dict of str to callable, optional
        Per-field writer replacing the default for that field.
    nan_to_none : bool or collection of str, default False
        Write a NaN (scalar) field as ``None``: every field (``True``) or the fields named.
    finite : bool, default False
        Replace every non-finite float of the whole record by ``None`` (:func:`jsonable`).
    extra : dict, optional
        Keys appended after the fields (computed values written for the reader).
    omit_default : collection of str, optional
        Fields left out while they hold their default (a key added to a format later, so the
        records written before stay as they were; :func:`from_dict` restores the default).

    Returns
    -------
    dict

    Examples
    --------
    >>> from dataclasses import dataclass
    >>> @dataclass(frozen=True)
    ... class Pair:
    ...     x: float
    ...     gain: np.ndarray
    ...     note: str | None = None
    >>> to_dict(Pair(float("nan"), np.array([[0.5, 2.0]])), nan_to_none=("x",))
    {'x': None, 'gain': [[0.5, 2.0]], 'note': None}
    >>> to_dict(Pair(1.0, np.zeros(0)), omit_default=("note",))
    {'x': 1.0, 'gain': []}
    """
    if not dataclasses.is_dataclass(obj) or isinstance(obj, type):
        raise SerializationError(f"to_dict expects a dataclass instance, got {type(obj).__name__}")
    encode = encode or {}
    nan_fields = _names(nan_to_none, type(obj))
    out = {}
    for f in dataclasses.fields(obj):
        if not f.init:
            continue
        value = getattr(obj, f.name)
        if f.name in omit_default and _is_default(f, value):
            continue
        hook = encode.get(f.name)
        value = hook(value) if hook is not None else _plain(value)
        if f.name in nan_fields:
            value = _nan_none(value)
        out[f.name] = value
    if extra:
        out.update({k: _plain(v) for k, v in extra.items()})
    return jsonable(out) if finite else out


def _is_default(f: dataclasses.Field, value) -> bool:
    if f.default is dataclasses.MISSING:
        return False
    if f.default is None or isinstance(f.default, bool):
        return value is f.default or (isinstance(value, np.bool_) and bool(value) is f.default)
    return type(value) is type(f.default) and value == f.default


def _names(spec: bool | Collection[str], cls: type) -> Collection[str]:
    if spec is True:
        return {f.name for f in dataclasses.fields(cls)}
    if spec is False:
        return ()
    return spec


# ----------------------------------------------------------------------------------- decoding
def array(dtype=float) -> Callable[[Any], np.ndarray | None]:
    """A ``decode`` hook reading a (possibly ``None``) array of the given dtype.

    Examples
    --------
    >>> array(np.int64)([[1, 2], [3, 4]]).dtype
    dtype('int64')
    """

    def read(value):
        return None if value is None else np.asarray(value, dtype=dtype)

    return read


@cache
def _hints(cls: type) -> dict:
    return typing.get_type_hints(cls)


def from_dict(
    cls: type[T],
    data: Mapping,
    *,
    decode: Mapping[str, Callable[[Any], Any]] | None = None,
    ignore: Collection[str] = (),
    error: type[Exception] = SerializationError,
) -> T:
    """Inverse of :func:`to_dict`: build ``cls`` from its JSON data.

    Parameters
    ----------
    cls : dataclass type
    data : mapping
        As written by :func:`to_dict` (and read back by :func:`json.loads`).
    decode : dict of str to callable, optional
        Per-field reader replacing the type-driven one.
    ignore : collection of str, optional
        Keys to drop (extras written by ``to_dict(..., extra=...)``).
    error : exception type, default SerializationError
        Raised for bad data (a class may name its own, e.g. ``TopologyError``).

    Returns
    -------
    cls instance

    Raises
    ------
    SerializationError
        (or ``error``) ``data`` is not a mapping, misses a field without default, has an unknown key, or a
        value of the wrong kind (the message names the class and the field).

    Examples
    --------
    >>> from platoon_design import Topology
    >>> from_dict(Topology, {"n": 1, "links": [[0, 1]], "weights": [2.0]})
    Topology(n=1, links=1, pins=[1], weighted, lambda_min=2, lambda_max=2)
    >>> from_dict(Topology, {"n": 1, "links": [[0, 1]], "wieghts": [2.0]})
    Traceback (most recent call last):
    ...
    platoon_design.errors.SerializationError: Topology.from_dict: unknown key 'wieghts'; expected n, links, weights, directed
    """
    name = getattr(cls, "__name__", repr(cls))
    if not isinstance(data, Mapping):
        raise error(
            f"{name}.from_dict expects a mapping (as written by to_dict), got {type(data).__name__}"
        )
    decode = decode or {}
    fields = [f for f in dataclasses.fields(cls) if f.init]
    known = {f.name for f in fields}
    unknown = [k for k in data if k not in known and k not in ignore]
    if unknown:
        raise error(
            f"{name}.from_dict: unknown key {unknown[0]!r}; expected {', '.join(f.name for f in fields)}"
        )
    hints = _hints(cls)
    kwargs = {}
    for f in fields:
        if f.name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise error(f"{name}.from_dict: missing key {f.name!r}")
            continue
        hook = decode.get(f.name)
        try:
            kwargs[f.name] = (
                hook(data[f.name]) if hook is not None else _read(hints[f.name], data[f.name])
            )
        except SerializationError as exc:
            raise error(f"{name}.from_dict: field {f.name!r}: {exc}") from None
        except (TypeError, ValueError, ArithmeticError) as exc:
            raise error(f"{name}.from_dict: field {f.name!r}: {exc}") from exc
    return cls(**kwargs)


def _kind(value) -> str:
    return "null" if value is None else type(value).__name__


def _read(tp, value):
    """Read ``value`` (plain JSON data) as type ``tp``."""
    origin = typing.get_origin(tp)
    if origin is typing.Union or origin is types.UnionType:
        args = typing.get_args(tp)
        if value is None and _NONE in args:
            return None
        rest = [a for a in args if a is not _NONE]
        if len(rest) == 1:
            return _read(rest[0], value)
        if np.ndarray in rest and float in rest:  # a scalar or a per-vehicle array
            return _read(np.ndarray if isinstance(value, list) else float, value)
        raise SerializationError(f"no reader for the union {tp}")
    if tp is Any or tp is object:
        raise SerializationError("a field typed 'object' needs a decode hook")
    if tp is float:
        if value is None:
            return math.nan
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise SerializationError(f"expected a number, found {_kind(value)}")
        return float(value)
    if tp is bool:
        if not isinstance(value, (bool, np.bool_)):
            raise SerializationError(f"expected true or false, found {_kind(value)}")
        return bool(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise SerializationError(f"expected an integer, found {_kind(value)}")
        return int(value)
    if tp is str:
        if not isinstance(value, str):
            raise SerializationError(f"expected a string, found {_kind(value)}")
        return value
    if tp is np.ndarray:
        if not isinstance(value, (list, int, float)):
            raise SerializationError(f"expected a (nested) list of numbers, found {_kind(value)}")
        a = np.asarray(value)
        return a if a.dtype == bool else np.asarray(a, dtype=float)
    if tp is dict or origin is dict:
        if not isinstance(value, Mapping):
            raise SerializationError(f"expected an object, found {_kind(value)}")
        return dict(value)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise SerializationError(f"expected a list, found {_kind(value)}")
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_read(args[0], v) for v in value)
        if len(args) != len(value):
            raise SerializationError(f"expected {len(args)} entries, found {len(value)}")
        return tuple(_read(a, v) for a, v in zip(args, value, strict=True))
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        own = getattr(tp, "from_dict", None)
        return own(value) if own is not None else from_dict(tp, value)
    raise SerializationError(f"no reader for the type {tp}")


# ----------------------------------------------------------------------------------- mixin
def codec(**options) -> Mapping[str, Any]:
    """The keywords a :class:`Record` passes to :func:`to_dict` or :func:`from_dict` (read-only)."""
    return types.MappingProxyType(options)


class Record:
    """Mixin giving a frozen dataclass ``to_dict`` / ``from_dict`` through this codec.

    The keywords of :func:`to_dict` and :func:`from_dict` come from the class attributes
    ``_codec_write`` and ``_codec_read`` (empty by default).

    Examples
    --------
    >>> from dataclasses import dataclass
    >>> @dataclass(frozen=True)
    ... class Pair(Record):
    ...     a: float
    ...     b: np.ndarray
    >>> Pair(1.0, np.arange(2.0)).to_dict()
    {'a': 1.0, 'b': [0.0, 1.0]}
    >>> Pair.from_dict({"a": 2, "b": [1]}).b
    array([1.])
    """

    __slots__ = ()
    _codec_write: typing.ClassVar[Mapping[str, Any]] = types.MappingProxyType({})
    _codec_read: typing.ClassVar[Mapping[str, Any]] = types.MappingProxyType({})

    def to_dict(self) -> dict:
        """JSON-serialisable representation; :meth:`from_dict` inverts it."""
        return to_dict(self, **self._codec_write)

    @classmethod
    def from_dict(cls: type[T], data: Mapping) -> T:
        """Inverse of :meth:`to_dict` (bad data: a typed error naming the key)."""
        return from_dict(cls, data, **cls._codec_read)
