"""The output of a sweep: JSON lines appended whole, an exclusive lock, the side file and resume."""

from __future__ import annotations

import contextlib
import json
import os
import pathlib
from collections.abc import Iterable

from ..errors import ConfigError
from . import identity
from .plan import _FORMAT, SweepPlan

__all__ = ["read_rows"]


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
    """Hold an exclusive lock on ``<path>.lock`` (released by the kernel if we are killed).

    The lock file is removed when the run ends. A run that opened it just before is told
    apart by its inode: it finds the file it locked gone and tries again.
    """
    try:
        import fcntl
    except ImportError:  # pragma: no cover - no fcntl (Windows): no lock
        yield
        return
    lock = f"{path}.lock"
    while True:
        fd = os.open(lock, os.O_WRONLY | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise RuntimeError(f"{path} is being written by another sweep (locked)") from None
        try:
            same = os.stat(lock).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)  # removed by the run that held it: lock the new file
    try:
        yield
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(lock)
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


def _meta_path(path: pathlib.Path) -> pathlib.Path:
    return path.with_name(path.name + ".meta.json")


#: Marks the side file of a sweep output written by this toolbox.
_TOOLBOX = "platoon_design"


def _read_meta(meta: pathlib.Path) -> dict:
    """The side file, checked to be one this toolbox wrote."""
    try:
        info = json.loads(meta.read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        raise ValueError(f"{meta} is not valid JSON; restart the sweep") from None
    ours = isinstance(info, dict) and (
        info.get("toolbox") == _TOOLBOX or (info.get("format") == 1 and "sweep_hash" in info)
    )
    if not ours:
        raise ValueError(f"{meta} is not the side file of a platoon_design sweep")
    return info


def _check_deletable(path: pathlib.Path, meta: pathlib.Path) -> None:
    """``restart`` deletes only a sweep output of this toolbox (side file and rows checked)."""
    has_rows = path.exists() and path.stat().st_size > 0
    if not meta.exists():
        if has_rows:
            raise ValueError(
                f"refusing to delete {path}: it has no {meta.name}, so it is not a sweep output "
                "of platoon_design; delete it yourself or choose another output"
            )
        return
    try:
        _read_meta(meta)
    except ValueError as exc:
        raise ValueError(f"refusing to delete {path}: {exc}") from None
    if has_rows:
        try:
            rows, _ = _read_output(path)
        except ValueError as exc:
            raise ValueError(f"refusing to delete {path}: {exc}") from None
        bad = next((k for k, r in enumerate(rows, 1) if not _is_row(r)), None)
        if bad is not None:
            raise ValueError(
                f"refusing to delete {path}: line {bad} is not a row of a sweep (no task_key)"
            )


def _is_row(r) -> bool:
    return isinstance(r, dict) and isinstance(r.get("task_key"), str)


def _write_meta(meta: pathlib.Path, p: SweepPlan) -> None:
    tmp = meta.with_name(meta.name + ".tmp")
    info = {
        "toolbox": _TOOLBOX,
        "kind": "sweep output",
        "format": _FORMAT,
        "sweep_hash": p.sweep_hash,
        "task": p.task,
        "tasks": len(p.tasks),
        "parameters": list(p.parameters),
        "inputs": p.inputs,
        "config": p.config.to_dict(),
    }
    tmp.write_text(json.dumps(info, indent=1))
    os.replace(tmp, meta)


def _prepare_output(path: pathlib.Path, p: SweepPlan, restart: bool) -> tuple[set, int, int]:
    """Check the output and its side file; return (keys done, error rows, valid byte length).

    Every row already there must be a task of ``p`` (matched by its identity, see
    :mod:`platoon_design.sweep.identity`); otherwise the resume is refused with a
    :class:`~platoon_design.errors.ConfigError` naming the key that differs.
    """
    meta = _meta_path(path)
    if restart:
        _check_deletable(path, meta)
        for f in (path, meta):
            with contextlib.suppress(FileNotFoundError):
                f.unlink()
    info = _read_meta(meta) if meta.exists() else None
    if info is None and path.exists() and path.stat().st_size > 0:
        raise ValueError(
            f"{path} exists and was not written by this sweep (no {meta.name}); choose another "
            "output or restart (--restart / restart=True) to overwrite it"
        )
    rows, valid = _read_output(path)
    if rows and info is not None and info.get("format") != _FORMAT:
        raise ConfigError(
            f"{path} holds the rows of a different sweep: written by an older version of the "
            f"toolbox (row format {info.get('format')}, now {_FORMAT}); choose another output "
            "or restart (--restart / restart=True) to overwrite it",
            key="",
            source=str(path),
        )
    keys = {t.key for t in p.tasks}
    done: set = set()
    errors = 0
    for r in rows:
        k = r.get("task_key") if isinstance(r, dict) else None
        if k not in keys:
            raise identity.mismatch(r if isinstance(r, dict) else {}, p, path)
        if k in done:
            raise ValueError(f"{path} holds task {k} twice; the file was edited or merged")
        done.add(k)
        errors += r.get("status") == "error"
    path.parent.mkdir(parents=True, exist_ok=True)
    _write_meta(meta, p)
    return done, errors, valid
