"""The :class:`Config` object: validated sections, dotted-key access, copies with values set."""

from __future__ import annotations

import copy
import json
import pathlib
from collections.abc import Mapping
from dataclasses import dataclass, field

from ..errors import ConfigError
from .builders import _Builders
from .overrides import excluded
from .parsing import _split_key, _validate
from .schema import SCHEMA, _plain

__all__ = ["Config"]


# ---------------------------------------------------------------------------- the Config
@dataclass(frozen=True, eq=False)
class Config(_Builders):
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
        try:
            return cls(_validate(_plain(data), source), source, base_dir)
        except RecursionError:
            raise ConfigError(
                f"{source}: the configuration nests tables or lists too deeply", source=source
            ) from None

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

    def overridden(self, values: Mapping[str, object], *, source: str | None = None) -> Config:
        """:meth:`with_values`, after clearing the keys the new values exclude.

        The command line's rule: a flag (or ``--set``) overrides its key and clears the keys
        and sections that give the same thing another way (see
        :func:`~platoon_design.config.overrides.excluded`), e.g. ``gains.file`` clears
        ``[design]`` and ``attack.attacked_kv`` clears ``attack.gain_offset``. Keys given
        together in ``values`` are all kept (a conflict among them is still an error).

        Examples
        --------
        >>> cfg = Config.from_dict({"design": {"xi": 0.99}, "attack": {"gain_offset": 1.0}})
        >>> cfg.overridden({"gains.file": "gd.json", "attack.attacked_kv": 6.0}).to_dict()
        {'attack': {'attacked_kv': 6.0}, 'gains': {'file': 'gd.json'}}
        """
        src = self.source if source is None else source
        for key in values:
            _split_key(key, src)
        data = self.to_dict()
        for key, value in values.items():
            for gone in excluded(key, value):
                if gone in values:
                    continue
                if "." in gone:
                    section, name = gone.split(".")
                    data.get(section, {}).pop(name, None)
                elif not any(k.split(".")[0] == gone for k in values):
                    data.pop(gone, None)
        return Config(data, self.source, self.base_dir).with_values(values, source=src)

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
