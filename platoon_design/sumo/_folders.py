"""The temporary folders of SUMO runs: removed on return, on an exception, on ``SIGTERM`` and at
exit; folders that killed runs left behind are removed by the next run.

A run's folder is ``<tempdir>/platoon_sumo_<pid>_<random>`` and holds a marker file
``.platoon_design_sumo`` with the pid and the pid namespace of the process that made it. A
folder is *stale* — provably ours and abandoned — when its name has that shape, the marker
names this pid namespace, the folder belongs to this user and the pid is no longer alive; only
such folders are removed (a folder of another user, of a live process, of another pid namespace
or without the marker is left alone).

``SIGTERM`` during a run: when the signal's handler is the default one (and the run is on the
main thread), a handler is installed for the length of the run that removes the folder and
then delivers ``SIGTERM`` again with the default action, so the process still ends as it would
have. ``SIGINT`` raises :class:`KeyboardInterrupt`, which the ``with`` block handles. A
``SIGKILL`` cannot be caught: the next run removes that folder.
"""

from __future__ import annotations

import atexit
import os
import shutil
import signal
import tempfile
import threading
from pathlib import Path

__all__ = ["PREFIX", "RunFolder", "remove_stale"]

PREFIX = "platoon_sumo_"
MARKER = ".platoon_design_sumo"

#: Folders of the runs in progress in this process.
_ACTIVE: set[Path] = set()
_GUARD = threading.Lock()


def _pid_namespace() -> str:
    try:
        return os.readlink("/proc/self/ns/pid")
    except OSError:
        return "unknown"


def _alive(pid: int) -> bool:
    if pid <= 0:
        return True  # not a pid we wrote: treat as alive (keep the folder)
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True
    return True


def _stale_pid(folder: Path, namespace: str) -> int | None:
    """The dead pid that left ``folder`` behind, or ``None`` when it is not provably ours and
    abandoned."""
    head = folder.name[len(PREFIX) :].split("_", 1)[0]
    if not folder.name.startswith(PREFIX) or not head.isdigit():
        return None
    pid = int(head)
    try:
        if folder.is_symlink() or not folder.is_dir():
            return None
        if hasattr(os, "getuid") and folder.stat().st_uid != os.getuid():
            return None
        text = (folder / MARKER).read_text().split()
    except OSError:
        return None
    if len(text) != 2 or text[0] != str(pid) or text[1] != namespace:
        return None
    if pid == os.getpid() or _alive(pid):
        return None
    return pid


def remove_stale(tmpdir: str | os.PathLike | None = None) -> list[Path]:
    """Remove the folders killed runs left in ``tmpdir`` (default :func:`tempfile.gettempdir`);
    returns those removed."""
    root = Path(tempfile.gettempdir() if tmpdir is None else tmpdir)
    namespace = _pid_namespace()
    removed = []
    try:
        entries = list(root.glob(PREFIX + "*"))
    except OSError:
        return removed
    for folder in entries:
        if _stale_pid(folder, namespace) is not None:
            shutil.rmtree(folder, ignore_errors=True)
            if not folder.exists():
                removed.append(folder)
    return removed


def _remove_active() -> None:
    with _GUARD:
        folders = list(_ACTIVE)
        _ACTIVE.clear()
    for folder in folders:
        shutil.rmtree(folder, ignore_errors=True)


def _on_sigterm(signum, frame) -> None:  # pragma: no cover - runs in a killed subprocess
    _remove_active()
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    os.kill(os.getpid(), signal.SIGTERM)


atexit.register(_remove_active)


class RunFolder:
    """``with RunFolder() as path:`` a fresh marked temporary folder for one SUMO run, removed
    on exit (return, exception, ``SIGTERM``, interpreter exit); stale folders go first."""

    def __enter__(self) -> Path:
        remove_stale()
        self.path = Path(tempfile.mkdtemp(prefix=f"{PREFIX}{os.getpid()}_"))
        (self.path / MARKER).write_text(f"{os.getpid()} {_pid_namespace()}\n")
        with _GUARD:
            _ACTIVE.add(self.path)
        self.previous = None
        if threading.current_thread() is threading.main_thread():
            try:
                if signal.getsignal(signal.SIGTERM) == signal.SIG_DFL:
                    signal.signal(signal.SIGTERM, _on_sigterm)
                    self.previous = signal.SIG_DFL
            except (ValueError, OSError):  # pragma: no cover - no signals here
                self.previous = None
        return self.path

    def __exit__(self, *exc) -> None:
        if self.previous is not None and signal.getsignal(signal.SIGTERM) is _on_sigterm:
            signal.signal(signal.SIGTERM, self.previous)
        with _GUARD:
            _ACTIVE.discard(self.path)
        shutil.rmtree(self.path, ignore_errors=True)
