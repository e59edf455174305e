"""SUMO's temporary folders: removed on SIGTERM of a real run, and a killed run's folder by
the next run; nothing that is not provably ours is touched (issue 24.4)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

from platoon_design.sumo import _folders
from platoon_design.sumo._folders import MARKER, PREFIX, RunFolder, remove_stale

RUN = textwrap.dedent(
    """
    import sys, tempfile
    tempfile.tempdir = sys.argv[1]
    from platoon_design import Topology, design_gains
    from platoon_design.simulation import StaticTrigger
    from platoon_design.sumo import simulate_sumo
    gd = design_gains(Topology.bidirectional(6), xi=0.98 ** 0.5)
    print("start", flush=True)
    simulate_sumo(gd, trigger=StaticTrigger(1e-4), steps=10**6, time_limit=None)
    """
)


def _ours(tmp: Path) -> list[Path]:
    return sorted(tmp.glob(PREFIX + "*"))


def test_sigterm_during_a_sumo_run_removes_its_folder(tmp_path):
    proc = subprocess.Popen(
        [sys.executable, "-c", RUN, str(tmp_path)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout.readline().strip() == "start"
        deadline = time.monotonic() + 30
        while not _ours(tmp_path) and time.monotonic() < deadline:  # the run has begun
            time.sleep(0.05)
        assert _ours(tmp_path), "the run made no folder"
        time.sleep(0.5)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=60) == -signal.SIGTERM  # still ends as SIGTERM does
    finally:
        if proc.poll() is None:
            proc.kill()
    assert _ours(tmp_path) == []


def _fake(tmp: Path, pid: int, namespace: str | None, *, marker: bool = True) -> Path:
    d = tmp / f"{PREFIX}{pid}_abc"
    d.mkdir()
    (d / "net.xml").write_text("x")
    if marker:
        (d / MARKER).write_text(f"{pid} {namespace}\n")
    return d


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_the_next_run_removes_only_provably_stale_folders(tmp_path, monkeypatch):
    ns = _folders._pid_namespace()
    dead = _dead_pid()
    stale = _fake(tmp_path, dead, ns)
    live = _fake(tmp_path, os.getppid(), ns)  # a live process's folder
    other_ns = _fake(tmp_path, dead + 1 if dead + 1 != os.getpid() else dead + 2, "pid:[1]")
    unmarked = tmp_path / f"{PREFIX}{dead}_nomarker"
    unmarked.mkdir()
    foreign = tmp_path / "platoon_sumo_notapid"
    foreign.mkdir()
    user_file = tmp_path / "notes.txt"
    user_file.write_text("mine")
    assert remove_stale(tmp_path) == [stale]
    assert not stale.exists()
    for kept in (live, other_ns, unmarked, foreign, user_file):
        assert kept.exists(), kept
    # RunFolder does the same before it makes its own folder, and removes its own on exit
    stale2 = _fake(tmp_path, dead, ns)
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path))
    with RunFolder() as mine:
        assert not stale2.exists() and mine.exists() and (mine / MARKER).exists()
    assert not mine.exists()
