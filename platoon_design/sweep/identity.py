"""The identity of a sweep task: what a row was computed from, and why an old row does not fit.

A task is identified by the full resolved configuration of its point (the base
configuration with the point's values set, ``[sweep]`` left out), the SHA-256 digest of the
content of every input file it names (``gains.file``), the task type, the repeat and the
seed. Its ``task_key`` is a digest of those, so it depends neither on the order in which the
swept keys (or TOML keys, or ``--grid`` flags) are given nor on a file's name, only on its
content. Every row carries the same data (columns ``params`` and ``inputs``), so a resume
can say which key differs when a row does not belong to the sweep.
"""

from __future__ import annotations

import hashlib
import json
import os
import pathlib
import stat

from ..errors import ConfigError

#: Keys whose value names a file the task reads (identified by content, not by name).
FILE_KEYS = ("gains.file",)


def canonical(data) -> str:
    """Canonical JSON text (sorted keys, no spaces): equal data, equal text."""
    return json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=True)


def digest(data) -> str:
    """SHA-256 hex digest of :func:`canonical` ``data``."""
    return hashlib.sha256(canonical(data).encode()).hexdigest()


def resolved(base: dict, point: dict) -> dict:
    """The configuration of one point: ``base`` sections with the (normalised) point values set."""
    out = {s: dict(t) for s, t in base.items()}
    for key, value in point.items():
        section, name = key.split(".")
        out.setdefault(section, {})[name] = value
    return out


#: What :func:`file_digest` returns for a path that is not a regular file (never opened).
NOT_REGULAR = "not a regular file"


def file_digest(path: pathlib.Path) -> str:
    """SHA-256 of a file's content, ``"missing"`` when it cannot be read, or
    :data:`NOT_REGULAR` when it is not a regular file (a FIFO, a device: not opened, or
    opened without blocking when it turned into one after the check)."""
    h = hashlib.sha256()
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):
            return NOT_REGULAR
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
        with os.fdopen(fd, "rb") as fh:
            if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):
                return NOT_REGULAR
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    except OSError:
        return "missing"
    return h.hexdigest()


def input_digests(params: dict, base_dir: str | None) -> dict:
    """``{file key: sha256 of its content}`` for every file the configuration names.

    Raises
    ------
    ConfigError
        A file key names a path that is not a regular file (it is not opened).
    """
    out = {}
    for key in FILE_KEYS:
        section, name = key.split(".")
        value = params.get(section, {}).get(name)
        if value is None:
            continue
        p = pathlib.Path(value).expanduser()
        if not p.is_absolute() and base_dir is not None:
            p = pathlib.Path(base_dir) / p
        out[key] = file_digest(p)
        if out[key] == NOT_REGULAR:
            raise ConfigError(
                f"{key} {str(value)[:200]!r}: {p} is not a regular file (a FIFO, a device or "
                "a directory); it is not read",
                key=key,
            )
    return out


def key_params(params: dict) -> dict:
    """``params`` without the values of :data:`FILE_KEYS` (a file counts by its content)."""
    out = dict(params)
    for key in FILE_KEYS:
        section, name = key.split(".")
        if isinstance(out.get(section), dict) and name in out[section]:
            out[section] = {k: v for k, v in out[section].items() if k != name}
    return out


def seed_point(point: dict, inputs: dict) -> dict:
    """The point a seed is derived from: a swept file key stands for its file's digest."""
    return {k: (f"sha256:{inputs.get(k)}" if k in FILE_KEYS else v) for k, v in point.items()}


def task_key(task: str, params: dict, inputs: dict, repeat: int, seed: int) -> str:
    """The ``task_key`` of a row: a digest of everything the task's result depends on.

    The names given to file keys are left out (:func:`key_params`); their content is in
    ``inputs``.
    """
    ident = {
        "task": task,
        "params": key_params(params),
        "inputs": inputs,
        "repeat": repeat,
        "seed": seed,
    }
    return digest(ident)[:32]


def row_key(row, keys) -> str | None:
    """The key in ``keys`` of the task that ``row`` is a row of, or ``None``.

    A row's ``task_key`` when it is one of ``keys``, else the key recomputed from the row's
    own ``task``, ``params``, ``inputs``, ``repeat`` and ``seed`` (a row written when the
    key still depended on a file's name, or under another name of the same file).
    """
    if not isinstance(row, dict):
        return None
    if row.get("task_key") in keys:
        return row["task_key"]
    parts = [row.get(k) for k in ("task", "params", "inputs", "repeat", "seed")]
    task, params, inputs, repeat, seed = parts
    if not (
        isinstance(task, str)
        and isinstance(params, dict)
        and all(isinstance(t, dict) for t in params.values())
        and isinstance(inputs, dict)
        and all(isinstance(x, int) and not isinstance(x, bool) for x in (repeat, seed))
    ):
        return None
    key = task_key(task, params, inputs, repeat, seed)
    return key if key in keys else None


def _flat(params: dict) -> dict:
    return {f"{s}.{k}": v for s, t in params.items() for k, v in t.items()}


def _show(value) -> str:
    text = "not given" if value is None else canonical(value)
    return text if len(text) <= 60 else text[:57] + "..."


def mismatch(row: dict, p, path) -> ConfigError:
    """Why ``row`` (read from ``path``) is not a task of the plan ``p``: the differing key."""
    key, reason = _why(row, p)
    return ConfigError(
        f"{path} holds the rows of a different sweep: {reason}; choose another output or "
        "restart (--restart / restart=True) to overwrite it",
        key=key,
        source=str(path),
    )


def _why(row: dict, p) -> tuple[str, str]:
    if not isinstance(row.get("params"), dict) or not isinstance(row.get("inputs"), dict):
        return "", "a row without params/inputs (written by an older version of the toolbox)"
    if row.get("task") != p.task:
        return "sweep.task", f"sweep.task is {p.task!r} now, {row.get('task')!r} in the file"
    swept = set(p.parameters)
    now, was = _flat(p.base), _flat(row["params"])
    for k in sorted((set(now) | set(was)) - swept - set(FILE_KEYS)):  # files: by content
        if canonical(now.get(k)) != canonical(was.get(k)):
            return k, f"{k} is {_show(now.get(k))} now, {_show(was.get(k))} in the file"
    for k in sorted(set(p.inputs) | set(row["inputs"])):
        a, b = p.inputs.get(k), row["inputs"].get(k)
        if k not in swept and a != b:
            return k, (
                f"the content of {k} changed (sha256 {str(b)[:12]}... in the file, "
                f"{str(a)[:12]}... now)"
            )
    for k in sorted(swept - set(FILE_KEYS)):
        values = p.values_of(k)
        if canonical(was.get(k)) not in values:
            return k, f"{k} = {_show(was.get(k))} in the file is not a value of this sweep"
    candidates = p.inputs_of(row["params"])
    if not candidates:
        return "sweep.parameters", "the row's point is not a point of this sweep"
    found = row["inputs"] if row["inputs"] in candidates else candidates[0]
    for k in sorted(set(found) | set(row["inputs"])):
        if found.get(k) != row["inputs"].get(k):
            return k, f"the content of {k} changed since the row was computed"
    if row.get("repeat", 0) >= p.repeats:
        return "sweep.repeats", (
            f"sweep.repeats is {p.repeats} now, the file has repeat {row.get('repeat')}"
        )
    return "sweep.seed", "the task's seed differs (sweep.seed changed)"
