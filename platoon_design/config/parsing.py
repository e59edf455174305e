"""Parsing: a table of sections validated against the schema, command-line values, bounded reads."""

from __future__ import annotations

import json
import os
import stat
import sys
from collections.abc import Mapping

from ..errors import ConfigError
from .schema import _MAX_KEY, SCHEMA, _check_table, _key_text, _short, _suggest, _unknown

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = ["MAX_BYTES", "parse_value"]


def _validate(data: Mapping, source: str) -> dict:
    if not isinstance(data, Mapping):
        raise ConfigError(
            f"{source}: a configuration must be a table of sections, got {type(data).__name__}",
            source=source,
        )
    out = {}
    for section, table in data.items():
        if section not in SCHEMA:
            close = _suggest(str(section), SCHEMA)
            hint = f" (did you mean [{close}]?)" if close else ""
            shown = str(section) if len(str(section)) <= _MAX_KEY else _key_text(section)
            raise ConfigError(
                f"{source}: unknown section [{shown}]{hint}; sections: {', '.join(SCHEMA)}",
                key=str(section)[:_MAX_KEY],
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
            f"{source}: {_key_text(key)} is not a config key; give it as section.key, "
            "e.g. design.xi",
            key=str(key)[:_MAX_KEY],
            source=source,
        )
    section, name = key.split(".")
    if section not in SCHEMA:
        raise ConfigError(
            f"{source}: unknown section in {_key_text(key)}; sections: {', '.join(SCHEMA)}",
            key=key[:_MAX_KEY],
            source=source,
        )
    if name not in SCHEMA[section]:
        raise _unknown(key, SCHEMA[section], f"[{section}]", source)
    return section, name


#: Largest file the configuration reads (a configuration or a gain design is a few kB;
#: a Laplacian of a long platoon may take a few MB).
MAX_BYTES = 16 * 2**20


def _read_bounded(path, name: str, *, key: str = "", noun: str = "the file") -> bytes:
    """The bytes of a regular file of at most :data:`MAX_BYTES` (never reads further).

    ``name`` starts the messages (the file, or ``source: key path``). A path that is not a
    regular file (a FIFO, a device, a directory) is refused before it is opened; the open
    does not block (``O_NONBLOCK``) should the path turn into a FIFO after the check, and the
    descriptor is checked again.
    """
    source = name.split(":")[0]
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):
            raise ConfigError(f"{name}: {noun} is not a regular file", key=key, source=source)
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
        with os.fdopen(fd, "rb") as fh:
            if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):
                raise ConfigError(f"{name}: {noun} is not a regular file", key=key, source=source)
            raw = fh.read(MAX_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"{name}: cannot read {noun}: {exc}", key=key, source=source) from exc
    if len(raw) > MAX_BYTES:
        raise ConfigError(
            f"{name}: {noun} is larger than {MAX_BYTES // 2**20} MiB; a configuration holds "
            "settings, not data",
            key=key,
            source=source,
        )
    return raw
