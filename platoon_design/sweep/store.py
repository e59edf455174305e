"""The output of a sweep: JSON lines appended whole, an exclusive lock, the side file and resume."""

from __future__ import annotations

import contextlib
import json
import os
import pathlib
from collections.abc import Iterable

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
