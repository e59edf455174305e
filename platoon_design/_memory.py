"""How much memory this process may still allocate: the budget of every ``ResourceLimitError``.

The memory a process can use is the smallest of

* the physical memory available now (``MemAvailable`` of ``/proc/meminfo``, else
  ``sysconf(SC_AVPHYS_PAGES)``);
* the head-room under its own soft limits ``RLIMIT_AS`` (address space, minus ``VmSize``) and
  ``RLIMIT_DATA`` (data segment, minus ``VmData``), as ``ulimit -v`` or a
  ``resource.setrlimit`` in a parent set them;
* the head-room under its control group's memory limit (cgroup v2 ``memory.max`` minus
  ``memory.current``, cgroup v1 ``memory.limit_in_bytes`` minus ``memory.usage_in_bytes``).

:func:`memory_budget` is half of that smallest head-room (the estimates before allocating are
rough, and the arrays are not the only memory a run needs).
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["available_memory", "memory_budget"]

#: Used when no source can be read.
_UNKNOWN = 8 << 30
#: A limit at or above this is "no limit" (cgroup v1 writes ``2**63 − 4096``).
_HUGE = 1 << 60
#: Where the control groups are read (module attributes so that tests can point them elsewhere).
_PROC_CGROUP = Path("/proc/self/cgroup")
_CGROUP_ROOT = Path("/sys/fs/cgroup")


def _read_int(path: Path) -> int | None:
    try:
        text = path.read_text().strip()
    except OSError:
        return None
    if not text or text == "max":
        return None
    try:
        return int(text)
    except ValueError:
        return None


def _status_kib(field: str) -> int | None:
    """A ``VmXxx:`` line of ``/proc/self/status`` in bytes."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith(field + ":"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def _physical() -> int | None:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def _rlimits() -> list[int]:
    """Head-room under the soft ``RLIMIT_AS`` and ``RLIMIT_DATA`` (bytes)."""
    try:
        import resource
    except ImportError:  # pragma: no cover - not POSIX
        return []
    out = []
    for name, field in (("RLIMIT_AS", "VmSize"), ("RLIMIT_DATA", "VmData")):
        which = getattr(resource, name, None)
        if which is None:
            continue
        try:
            soft, _ = resource.getrlimit(which)
        except (OSError, ValueError):
            continue
        if soft == resource.RLIM_INFINITY or soft < 0 or soft >= _HUGE:
            continue
        used = _status_kib(field) or 0
        out.append(max(soft - used, 0))
    return out


def _cgroups() -> list[int]:
    """Head-room under the memory limits of this process's control groups (v2 and v1),
    the group itself and its ancestors."""
    try:
        lines = _PROC_CGROUP.read_text().splitlines()
    except OSError:
        return []
    root = _CGROUP_ROOT
    out = []
    for line in lines:
        parts = line.split(":", 2)
        if len(parts) != 3:
            continue
        _, controllers, rel = parts
        if controllers == "":  # v2
            base, limit_f, usage_f = root, "memory.max", "memory.current"
        elif "memory" in controllers.split(","):  # v1
            base, limit_f, usage_f = (
                root / "memory",
                "memory.limit_in_bytes",
                "memory.usage_in_bytes",
            )
        else:
            continue
        rel_parts = [p for p in rel.strip("/").split("/") if p]
        # the group, its ancestors, and the mount root (inside a container the group's own
        # path is often not visible: the mount root is the group)
        for k in range(len(rel_parts), -1, -1):
            d = base.joinpath(*rel_parts[:k])
            limit = _read_int(d / limit_f)
            if limit is None or limit >= _HUGE:
                continue
            usage = _read_int(d / usage_f) or 0
            out.append(max(limit - usage, 0))
    return out


def available_memory() -> int:
    """Bytes this process can still allocate: the smallest head-room of the module docstring
    (``8 GiB`` when nothing can be read)."""
    candidates = [c for c in (_physical(), *_rlimits(), *_cgroups()) if c is not None]
    return min(candidates) if candidates else _UNKNOWN


def memory_budget() -> int:
    """Half of :func:`available_memory` (bytes): what one estimate may ask for."""
    return available_memory() // 2
