"""The output of a sweep: JSON lines appended whole, an exclusive lock, the side file and resume.

The sweep never changes or deletes a byte it cannot prove it wrote. Its side file
``<output>.meta.json`` records the identity of the rows it vouches for (their size and
SHA-256) and, while a batch of rows is being appended, where that batch ends and how it
begins (``pending``). Before each batch the side file is rewritten with the rows so far and
the batch announced; after the run it records every row. So a run killed at any instant
leaves a side file that vouches for the rows before the batch it was writing, and for that
batch's bytes as far as they got.

On resume, complete lines that are rows of the sweep are kept (they identify themselves:
see :mod:`platoon_design.sweep.identity`), whatever the side file says; an incomplete or
damaged last line is dropped only when it lies inside the batch the side file announced
after the rows it vouches for (a torn row of the sweep's own output). Anything else (a
user's file, a stale side file of an earlier output, bytes appended or edited by hand) is
refused by a :class:`~platoon_design.errors.ConfigError` naming the file and the reason,
and the file is left as it is. ``restart`` deletes an output only when the side file
vouches for every byte of it. Paths that are not regular files (FIFOs, devices,
directories) are refused before they are opened.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import pathlib
import stat
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass

from ..errors import ConfigError
from . import identity
from .plan import _FORMAT, SweepPlan

__all__ = ["read_rows"]

#: Bytes of a batch's beginning recorded in the side file while it is appended (its first
#: row's ``task_key`` included), compared with a torn tail before it is dropped.
_HEAD = 256

_NONBLOCK = getattr(os, "O_NONBLOCK", 0)
_CLOEXEC = getattr(os, "O_CLOEXEC", 0)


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
    ConfigError
        ``path`` is not a regular file (a FIFO, a device, a directory); it is not opened.
    """
    path = pathlib.Path(path)
    rows, _ = _parse(_read_regular(path, "output") or b"", path)
    return rows


def _refused(path, why: str, *, lead: bool = True) -> ConfigError:
    """The typed error of a refused output: the message starts with the file (``lead``)."""
    return ConfigError(f"{path}: {why}" if lead else why, key="output", source=str(path))


def _kind(mode: int) -> str:
    for test, name in (
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return name
    return "not a regular file"


def _stat_regular(path, role: str) -> os.stat_result | None:
    """``os.stat`` of ``path`` (``None`` when absent); refused unless it is a regular file."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise _refused(path, f"cannot read the {role}: {exc}") from exc
    if not stat.S_ISREG(st.st_mode):
        raise _refused(path, f"the {role} is not a regular file ({_kind(st.st_mode)})")
    return st


def _open_regular(path, role: str, flags: int, mode: int = 0o644) -> int:
    """A descriptor of the regular file ``path``: checked before and after it is opened.

    ``O_NONBLOCK`` keeps the open from waiting when the path turned into a FIFO between the
    check and the open; the descriptor is then checked again and closed when it is not a
    regular file.
    """
    _stat_regular(path, role)
    try:
        fd = os.open(path, flags | _NONBLOCK | _CLOEXEC, mode)
    except OSError as exc:
        raise _refused(path, f"cannot open the {role}: {exc}") from exc
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        raise _refused(path, f"the {role} is not a regular file ({_kind(st.st_mode)})")
    return fd


def _read_regular(path, role: str) -> bytes | None:
    """The bytes of the regular file ``path``, or ``None`` when it does not exist."""
    if _stat_regular(path, role) is None:
        return None
    try:
        fd = _open_regular(path, role, os.O_RDONLY)
    except ConfigError as exc:
        if not os.path.lexists(path):  # removed since the check
            return None
        raise exc from None
    with os.fdopen(fd, "rb") as fh:
        return fh.read()


def _parse(data: bytes, path) -> tuple[list[dict], int]:
    """(rows of the complete valid lines, byte length of that prefix).

    The prefix stops before an incomplete last line (no newline) or a damaged last line
    (not JSON); a damaged line before the last is an error.
    """
    rows, pos = [], 0
    while pos < len(data):
        end = data.find(b"\n", pos)
        if end < 0:  # no newline: a line cut short by a kill (or not a row at all)
            break
        line = data[pos:end]
        if line.strip():
            try:
                rows.append(json.loads(line))
            except ValueError:
                if end + 1 >= len(data):  # a damaged last line
                    break
                raise _refused(
                    path, f"line {len(rows) + 1} is not valid JSON; the file is corrupt"
                ) from None
        pos = end + 1
    return rows, pos


@contextlib.contextmanager
def _locked(path: pathlib.Path):
    """Hold an exclusive lock on ``<path>.lock`` (released by the kernel if we are killed).

    The lock file is removed when the run ends. A run that opened it just before is told
    apart by its inode: it finds the file it locked gone and tries again. A lock file is
    empty: a non-empty file of that name (or one that is not a regular file) is refused
    and left as it is.
    """
    try:
        import fcntl
    except ImportError:  # pragma: no cover - no fcntl (Windows): no lock
        yield
        return
    lock = f"{path}.lock"
    while True:
        fd = _open_regular(lock, "lock file", os.O_WRONLY | os.O_CREAT)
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
    if os.fstat(fd).st_size > 0:
        os.close(fd)
        raise _refused(
            lock,
            "not a lock file of a sweep (a lock file is empty); it is left as it is: "
            "remove it yourself or choose another output",
        )
    try:
        yield
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(lock)
        os.close(fd)


def _meta_path(path: pathlib.Path) -> pathlib.Path:
    return path.with_name(path.name + ".meta.json")


#: Marks the side file of a sweep output written by this toolbox.
_TOOLBOX = "platoon_design"


def _read_meta(meta: pathlib.Path) -> dict | None:
    """The side file (``None`` when absent), checked to be one this toolbox wrote."""
    raw = _read_regular(meta, "side file")
    if raw is None:
        return None
    try:
        info = json.loads(raw)
    except (ValueError, UnicodeDecodeError):
        raise _refused(
            meta,
            "not valid JSON, so not a side file the sweep can trust; it is left as it is: "
            "remove it yourself or choose another output",
        ) from None
    ours = isinstance(info, dict) and (
        info.get("toolbox") == _TOOLBOX or (info.get("format") == 1 and "sweep_hash" in info)
    )
    if not ours:
        raise _refused(meta, f"{meta} is not the side file of a platoon_design sweep", lead=False)
    return info


def _proven(info: dict | None, data: bytes, meta: pathlib.Path) -> tuple[int, str]:
    """(bytes of ``data`` the side file proves the sweep wrote, why not more).

    The rows it vouches for must be the file's first bytes (size and SHA-256); bytes after
    them are proven only as far as the batch it announced (``pending``: its end and its
    first bytes).
    """
    rows = info.get("rows") if isinstance(info, dict) else None
    if not isinstance(rows, dict):
        why = "no side file" if info is None else f"{meta.name} records no rows (older format)"
        return 0, why
    size, sha, pending = rows.get("size"), rows.get("sha256"), rows.get("pending")
    if not isinstance(size, int) or not isinstance(sha, str):
        return 0, f"{meta.name} records no rows"
    if size > len(data) or hashlib.sha256(data[:size]).hexdigest() != sha:
        return 0, (
            f"its first bytes are not the {size} bytes of rows {meta.name} vouches for "
            "(the file was replaced or edited, or the side file is stale)"
        )
    if len(data) == size:
        return size, ""
    if not isinstance(pending, dict):
        return size, f"bytes after the {size} bytes of rows {meta.name} vouches for"
    end, head = pending.get("end"), pending.get("head")
    if not isinstance(end, int) or not isinstance(head, str):
        return size, f"{meta.name} has a damaged pending batch"
    k = min(len(data) - size, len(head))
    if len(data) > end or data[size : size + k] != head[:k].encode("ascii", "replace"):
        return size, (
            f"bytes after the {size} bytes of rows {meta.name} vouches for that are not the "
            "batch the sweep was writing"
        )
    return len(data), ""


def _check_deletable(path: pathlib.Path, meta: pathlib.Path) -> bool:
    """``restart`` deletes ``path`` only when its side file vouches for every byte of it.

    Returns whether there is anything to delete (an empty or absent output is kept and
    written into).
    """
    data = _read_regular(path, "output") or b""
    try:
        info = _read_meta(meta)
    except ValueError as exc:
        raise _refused(path, f"refusing to delete {path}: {exc}", lead=False) from None
    if not data:
        return False
    if info is None:
        raise _refused(
            path,
            f"refusing to delete {path}: it has no {meta.name}, so it is not a sweep output "
            "of platoon_design; delete it yourself or choose another output",
            lead=False,
        )
    proven, why = _proven(info, data, meta)
    if proven < len(data):
        raise _refused(
            path,
            f"refusing to delete {path}: {meta.name} does not prove that the sweep wrote it "
            f"({why}); delete it yourself or choose another output",
            lead=False,
        )
    return True


def _is_row(r) -> bool:
    return isinstance(r, dict) and isinstance(r.get("task_key"), str)


def _meta_text(p: SweepPlan) -> str:
    """The side file without its ``rows`` (written once per batch: serialised once)."""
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
    return json.dumps(info, indent=1)


def _write_meta(meta: pathlib.Path, text: str, size: int, sha: str, pending=None) -> None:
    """Replace the side file (through a fresh temporary file: no other file is touched)."""
    rows = {"size": size, "sha256": sha, "pending": pending}
    body = text[: text.rindex("}")].rstrip() + ',\n "rows": ' + json.dumps(rows) + "\n}"
    fd, tmp = tempfile.mkstemp(dir=meta.parent, prefix=f".{meta.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(body)
        os.replace(tmp, meta)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


@dataclass
class _Output:
    """What a resume found: the output, its side file, and the rows kept."""

    path: pathlib.Path
    meta: pathlib.Path
    meta_text: str
    size: int
    sha: object  # hashlib sha256 of the rows kept


def _prepare_output(path: pathlib.Path, p: SweepPlan, restart: bool) -> tuple[set, int, _Output]:
    """Check the output and its side file; return (keys done, error rows, the output).

    Every row already there must be a task of ``p`` (matched by its identity, see
    :mod:`platoon_design.sweep.identity`); otherwise the resume is refused with a
    :class:`~platoon_design.errors.ConfigError` naming the key that differs. An incomplete
    or damaged last line is dropped only when the side file proves it is a torn row of this
    output; otherwise the resume is refused and the file left as it is.
    """
    meta = _meta_path(path)
    if restart:
        if _check_deletable(path, meta):
            path.unlink()
        with contextlib.suppress(FileNotFoundError):
            meta.unlink()
    data = _read_regular(path, "output") or b""
    info = _read_meta(meta)
    if info is None and data:
        raise _refused(
            path,
            f"it exists and was not written by this sweep (no {meta.name}); choose another "
            "output or restart (--restart / restart=True) to overwrite it",
        )
    rows, valid = _parse(data, path)
    if valid < len(data):
        proven, why = _proven(info, data, meta)
        if proven < len(data) or proven < valid:
            raise _refused(
                path,
                f"it ends with an incomplete or damaged line that is not a torn row of this "
                f"sweep ({why}); the file is left as it is: complete or remove that line "
                "yourself, or choose another output",
            )
    if rows and info is not None and info.get("format") != _FORMAT:
        raise ConfigError(
            f"{path} holds the rows of a different sweep: written by an older version of the "
            f"toolbox (row format {info.get('format')}, now {_FORMAT}); choose another output "
            "or restart (--restart / restart=True) to overwrite it",
            key="",
            source=str(path),
        )
    done, errors = _match_rows(rows, p, path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if valid < len(data):  # a torn row of this output (proven above): drop it
        fd = _open_regular(path, "output", os.O_WRONLY)
        try:
            if os.fstat(fd).st_size != len(data):
                raise _refused(path, "it changed while the sweep read it")
            os.ftruncate(fd, valid)
            os.fsync(fd)
        finally:
            os.close(fd)
    text = _meta_text(p)
    sha = hashlib.sha256(data[:valid])
    _write_meta(meta, text, valid, sha.hexdigest())
    return done, errors, _Output(path, meta, text, valid, sha)


def _match_rows(rows: list, p: SweepPlan, path) -> tuple[set, int]:
    """(keys of the tasks done, error rows); a row that is not a task of ``p`` is refused."""
    keys = {t.key for t in p.tasks}
    done: set = set()
    errors = 0
    for r in rows:
        k = identity.row_key(r, keys)
        if k is None:
            raise identity.mismatch(r if isinstance(r, dict) else {}, p, path)
        if k in done:
            raise _refused(
                path, f"{path} holds task {k} twice; the file was edited or merged", lead=False
            )
        done.add(k)
        errors += r.get("status") == "error"
    return done, errors


class _Writer:
    """Append-only JSON-lines writer: whole lines, one ``write`` + ``fsync`` per batch.

    Before each batch the side file vouches for the rows so far and announces the batch;
    :meth:`close` records every row once the last batch is written whole.
    """

    def __init__(self, out: _Output):
        self.out = out
        self.fd = _open_regular(out.path, "output", os.O_WRONLY | os.O_CREAT | os.O_APPEND)
        if os.fstat(self.fd).st_size != out.size:
            os.close(self.fd)
            raise _refused(out.path, "it changed while the sweep prepared it")
        self.whole = True  # every batch announced was written whole
        self.wrote = False

    def write(self, rows: Iterable[dict]) -> None:
        data = b"".join(
            (json.dumps(r, allow_nan=False, separators=(",", ":")) + "\n").encode() for r in rows
        )
        if not data:
            return
        out = self.out
        pending = {"end": out.size + len(data), "head": data[:_HEAD].decode("ascii", "replace")}
        _write_meta(out.meta, out.meta_text, out.size, out.sha.hexdigest(), pending)
        self.whole, self.wrote = False, True
        self._append(data)
        os.fsync(self.fd)
        out.sha.update(data)
        out.size += len(data)
        self.whole = True

    def _append(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            n = os.write(self.fd, view)
            view = view[n:]

    def close(self) -> None:
        try:
            if self.wrote and self.whole:
                out = self.out
                _write_meta(out.meta, out.meta_text, out.size, out.sha.hexdigest())
        finally:
            os.close(self.fd)
