"""The road networks of SUMO runs, built by ``netconvert`` once and reused (content-addressed).

``netconvert`` runs in a subprocess and was most of a short run's start-up (N = 6, 500 steps:
about two thirds of the wall time, ``benchmarks/bench_sumo.py``). The network depends only on
its two plain input files (the road's length and speed limit) and on the SUMO version, so it
is stored under the SHA-256 of exactly those: a run whose inputs hash to a stored network
copies it instead of running ``netconvert``.

Where and how, stated
---------------------
* The cache is the folder ``$XDG_CACHE_HOME/platoon_design/sumo_nets`` (default
  ``~/.cache/platoon_design/sumo_nets``); ``PLATOON_DESIGN_SUMO_NET_CACHE`` in the
  environment names another one, ``0`` switches the cache off. It is used only when it is a
  real folder (not a symlink) of this user that no one else can write to (mode ``0o700``
  when made here); otherwise every run builds its own network, as without cache. The
  temporary folder of a run (:mod:`._folders`) is not the cache: it is removed as before.
* **Concurrency.** An entry is written to a unique temporary name in the cache folder and
  renamed into place (:func:`os.replace`, atomic on one file system): a reader sees a whole
  network or none. Two runs that miss at once both build and both rename the same bytes.
* **Integrity.** An entry is used only when it is a complete network (it ends with
  ``</net>``); a damaged one is removed and rebuilt.
* **Clean-up.** At most :data:`MAX_ENTRIES` networks are kept: after a store the oldest by
  access (a hit refreshes the entry's time) go, with leftover temporary files older than a
  minute. Each network is a few kB. A run copies its network into its own folder, so an
  entry removed by another process meanwhile harms no run.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import stat
import tempfile
import time
from pathlib import Path

__all__ = ["MAX_ENTRIES", "cache_dir", "cached_net", "key", "store"]

#: Networks kept in the cache (the oldest by access go first).
MAX_ENTRIES = 64
#: Environment variable naming the cache folder (``0``: no cache).
ENV = "PLATOON_DESIGN_SUMO_NET_CACHE"
_SUFFIX = ".net.xml"
_END = b"</net>"


def key(*parts: str) -> str:
    """The SHA-256 (hex) of the ``parts`` (the plain inputs, arguments and SUMO version)."""
    h = hashlib.sha256()
    for p in parts:
        b = p.encode()
        h.update(len(b).to_bytes(8, "little"))
        h.update(b)
    return h.hexdigest()


def cache_dir(*, create: bool = True) -> Path | None:
    """The cache folder, or ``None`` when it is switched off or not safely ours."""
    env = os.environ.get(ENV, "")
    if env == "0":
        return None
    try:
        if env:
            folder = Path(env)
        else:
            base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
            folder = Path(base) / "platoon_design" / "sumo_nets"
        if create and not os.path.lexists(folder):
            folder.parent.mkdir(parents=True, exist_ok=True)
            folder.mkdir(mode=0o700, exist_ok=True)
        st = os.lstat(folder)
    except (OSError, RuntimeError):  # no home folder, or not writable: no cache
        return None
    if not stat.S_ISDIR(st.st_mode):  # a symlink or a file: not ours to trust
        return None
    if hasattr(os, "getuid") and (st.st_uid != os.getuid() or st.st_mode & 0o022):
        return None
    return folder


def _complete(path: Path) -> bool:
    try:
        with open(path, "rb") as f:
            f.seek(0, os.SEEK_END)
            size = f.tell()
            f.seek(max(0, size - 64))
            return f.read().rstrip().endswith(_END)
    except OSError:
        return False


def cached_net(digest: str, target: Path) -> bool:
    """Copy the stored network ``digest`` to ``target``; ``False`` on a miss."""
    folder = cache_dir(create=False)
    if folder is None:
        return False
    entry = folder / (digest + _SUFFIX)
    if not entry.is_file() or entry.is_symlink():
        return False
    try:
        shutil.copyfile(entry, target)
    except OSError:  # removed by another process meanwhile: a miss
        return False
    if not _complete(target):  # a damaged entry: removed, and the run builds its own
        _unlink(entry)
        return False
    try:
        os.utime(entry)  # the eviction order is by access
    except OSError:
        pass
    return True


def store(digest: str, net: Path) -> None:
    """Store the network file ``net`` under ``digest`` (atomic rename), then evict."""
    folder = cache_dir()
    if folder is None or not _complete(net):
        return
    try:
        fd, tmp = tempfile.mkstemp(prefix=".tmp_", suffix=_SUFFIX, dir=folder)
    except OSError:
        return
    try:
        with os.fdopen(fd, "wb") as f, open(net, "rb") as src:
            shutil.copyfileobj(src, f)
        os.replace(tmp, folder / (digest + _SUFFIX))
    except OSError:
        _unlink(Path(tmp))
        return
    evict(folder)


def evict(folder: Path, keep: int | None = None) -> list[Path]:
    """Remove all but the ``keep`` (default :data:`MAX_ENTRIES`) newest networks of ``folder``
    and temporary files older than a minute; returns what was removed."""
    keep = MAX_ENTRIES if keep is None else keep
    now = time.time()
    entries, removed = [], []
    try:
        listing = list(os.scandir(folder))
    except OSError:
        return removed
    for e in listing:
        try:
            mtime = e.stat(follow_symlinks=False).st_mtime
        except OSError:
            continue
        if e.name.startswith(".tmp_"):
            if now - mtime > 60.0:
                removed += _unlink(Path(e.path))
        elif e.name.endswith(_SUFFIX):
            entries.append((mtime, e.name, Path(e.path)))
    entries.sort(reverse=True)
    for _, _, path in entries[keep:]:
        removed += _unlink(path)
    return removed


def _unlink(path: Path) -> list[Path]:
    try:
        path.unlink()
    except OSError:
        return []
    return [path]
