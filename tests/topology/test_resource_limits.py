"""Issue 24.4 / 23: oversized topologies are a ResourceLimitError that respects the process's
own memory cap (RLIMIT_AS, RLIMIT_DATA, cgroup), and large directed constructors do not hang."""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import textwrap
import time

import pytest

from platoon_design import Topology, _memory
from platoon_design.errors import ResourceLimitError, TopologyError

CAP = 2 << 30  # the address-space cap of the subprocesses (2 GiB)


def _capped(code: str, *, limit=resource.RLIMIT_AS, cap: int = CAP, timeout: float = 30.0):
    """Run ``code`` in a fresh interpreter under a soft+hard memory limit; returns
    ``(seconds, the JSON it printed last)``."""

    def pre():
        resource.setrlimit(limit, (cap, cap))

    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        preexec_fn=pre,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    took = time.perf_counter() - t0
    assert proc.returncode == 0, proc.stderr[-2000:]
    return took, json.loads(proc.stdout.strip().splitlines()[-1])


_PROBE = """
import json
from platoon_design import Topology
from platoon_design import _memory
out = {"budget": _memory.memory_budget(), "status": {}}
for name, make in %s:
    try:
        make()
        out["status"][name] = "built"
    except Exception as exc:
        out["status"][name] = [c.__name__ for c in type(exc).__mro__] + [str(exc)]
print(json.dumps(out))
"""


@pytest.mark.parametrize("limit", [resource.RLIMIT_AS, resource.RLIMIT_DATA])
def test_budget_respects_the_process_rlimit(limit):
    """Under a 2 GiB cap, BD(10**7) (≈ 3.7 GiB of links) is refused up front with a
    ResourceLimitError naming n, not a MemoryError half-way (old code: MemoryError)."""
    cases = '[("bd7", lambda: Topology.bidirectional(10**7))]'
    took, out = _capped(_PROBE % cases, limit=limit)
    assert out["budget"] <= CAP // 2  # half of what is left under the cap, at most half of it
    st = out["status"]["bd7"]
    assert st != "built" and "ResourceLimitError" in st and "TopologyError" in st, st
    assert "n=10000000" in st[-1]
    assert took < 30


def test_large_directed_constructors_return_or_refuse_fast():
    """Issue 23: PF(10**7) and PLF(10**6, r=2) under 2 GiB and 30 s: built or a
    ResourceLimitError naming n (old code: MemoryError / past 60 s)."""
    cases = (
        '[("pf7", lambda: Topology.predecessor_following(10**7)), '
        '("plf6", lambda: Topology.predecessor_leader_following(10**6, r=2))]'
    )
    took, out = _capped(_PROBE % cases)
    for name, st in out["status"].items():
        assert st == "built" or ("ResourceLimitError" in st and "n=" in st[-1]), (name, st)
    assert took < 30


def test_oversized_topology_is_a_resource_limit_error(monkeypatch):
    """The documented type; still a TopologyError for callers who caught that before."""
    import platoon_design.topology as topo_mod

    monkeypatch.setattr(topo_mod, "_memory_budget", lambda: 1 << 30)
    for make in (
        lambda: Topology.bidirectional(10**8),
        lambda: Topology.predecessor_following(10**7),
        lambda: Topology.predecessor_leader_following(10**6, r=2),
    ):
        with pytest.raises(ResourceLimitError, match=r"n=\d+ followers need about") as info:
            make()
        assert isinstance(info.value, TopologyError)


def _fake_cgroup(tmp_path, monkeypatch, proc_line: str, files: dict[str, str]):
    proc = tmp_path / "cgroup"
    proc.write_text(proc_line + "\n")
    root = tmp_path / "fs"
    for rel, text in files.items():
        f = root / rel
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(text)
    monkeypatch.setattr(_memory, "_PROC_CGROUP", proc)
    monkeypatch.setattr(_memory, "_CGROUP_ROOT", root)


def test_cgroup_v2_memory_max_is_read(tmp_path, monkeypatch):
    limit, used = 3 << 30, 1 << 30
    _fake_cgroup(
        tmp_path,
        monkeypatch,
        "0::/job/a",
        {
            "job/a/memory.max": f"{limit}\n",
            "job/a/memory.current": f"{used}\n",
            "job/memory.max": "max\n",
        },
    )
    assert _memory._cgroups() == [limit - used]
    monkeypatch.setattr(_memory, "_physical", lambda: 64 << 30)
    monkeypatch.setattr(_memory, "_rlimits", lambda: [])
    assert _memory.memory_budget() == (limit - used) // 2


def test_cgroup_v1_limit_and_unlimited(tmp_path, monkeypatch):
    limit, used = 5 << 30, 2 << 30
    _fake_cgroup(
        tmp_path,
        monkeypatch,
        "4:memory:/box",
        {
            "memory/box/memory.limit_in_bytes": "9223372036854771712\n",  # v1's "no limit"
            "memory/memory.limit_in_bytes": f"{limit}\n",
            "memory/memory.usage_in_bytes": f"{used}\n",
        },
    )
    assert _memory._cgroups() == [limit - used]
