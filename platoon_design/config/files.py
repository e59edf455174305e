"""Reading configuration files (TOML or JSON)."""

from __future__ import annotations

import json
import pathlib
import sys
from collections.abc import Callable, Mapping

from ..errors import ConfigError
from .core import Config
from .parsing import _read_bounded

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = ["load_config"]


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
    name = path.name[:200]
    suffix = path.suffix.lower()
    if suffix not in _LOADERS:
        raise ConfigError(
            f"{name}: unknown configuration format {suffix[:20]!r}; use .toml or .json",
            source=name,
        )
    raw = _read_bounded(path, name, noun="the configuration")
    try:
        data = _LOADERS[suffix](raw)
    except RecursionError:
        raise ConfigError(
            f"{name}: the configuration nests tables or lists too deeply to be read", source=name
        ) from None
    except (ValueError, UnicodeDecodeError) as exc:  # TOMLDecodeError, JSONDecodeError
        fmt = "TOML" if suffix == ".toml" else "JSON"
        raise ConfigError(f"{name}: not valid {fmt}: {str(exc)[:300]}", source=name) from exc
    cfg = Config.from_dict(data, source=name, base_dir=str(path.resolve().parent))
    if overrides:
        cfg = cfg.with_values(overrides, source="command line")
    return cfg


_LOADERS: dict[str, Callable] = {
    ".toml": lambda b: tomllib.loads(b.decode("utf-8")),
    ".json": lambda b: json.loads(b.decode("utf-8")),
}
