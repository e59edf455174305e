"""Shared fixtures: the paper's platoon and a family of topologies for parametrised tests."""

from __future__ import annotations

import contextlib
import os
import pathlib
import subprocess
import sys
import threading
import time

os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np
import pytest

from platoon_design import PlatoonModel, Topology, design_gains

#: The appendix's switched topology: leader -> 1, 2, 3; 1-4, 2-5, 3-6.
SWITCHED_EDGES = [(0, 1), (0, 2), (0, 3), (1, 4), (2, 5), (3, 6)]


def topology_family() -> dict[str, Topology]:
    """Named topologies used across the tests (small, varied structure)."""
    return {
        "BD6": Topology.bidirectional(6),
        "BDL6": Topology.bidirectional_leader(6),
        "switched6": Topology.from_edges(6, SWITCHED_EDGES),
        "range3_N10": Topology.from_edges(
            10, [(i, j) for i in range(11) for j in range(i + 1, 11) if j - i <= 3]
        ),
        "star8": Topology.from_edges(8, [(0, i) for i in range(1, 9)]),
        "weighted5": Topology.from_edges(
            5, [(0, 1, 2.0), (1, 2, 0.5), (2, 3, 1.5), (3, 4, 1.0), (2, 5, 3.0)]
        ),
    }


@pytest.fixture(scope="session")
def model() -> PlatoonModel:
    return PlatoonModel(sampling_time=0.2)


@pytest.fixture(scope="session")
def bd6() -> Topology:
    return Topology.bidirectional(6)


@pytest.fixture(scope="session")
def switched6() -> Topology:
    return Topology.from_edges(6, SWITCHED_EDGES)


@pytest.fixture(scope="session")
def paper_design(bd6):
    """The paper's gain: (16) with ξ² = 0.98 and W = I."""
    return design_gains(bd6, xi=np.sqrt(0.98))


def full_closed_loop(topology: Topology, model: PlatoonModel, K) -> np.ndarray:
    """Dense 2N×2N closed loop I⊗A − H⊗BK (independent reference, small N only)."""
    K = np.asarray(K, dtype=float).reshape(1, 2)
    return np.kron(np.eye(topology.n), model.A) - np.kron(topology.H, model.B @ K)


@pytest.fixture
def loaded_after():
    """``loaded_after(code, modules)``: run ``code`` in a fresh interpreter (stdout silenced,
    ``SystemExit`` caught, as after ``--help``) and return which of ``modules`` it imported."""

    def run(code: str, modules: list[str]) -> list[bool]:
        script = (
            "import contextlib, io, sys\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            "    try:\n"
            + "".join(f"        {line}\n" for line in code.splitlines())
            + "    except SystemExit:\n"
            "        pass\n"
            f"print(*[m in sys.modules for m in {modules!r}])\n"
        )
        r = subprocess.run(
            [sys.executable, "-c", script], capture_output=True, text=True, timeout=120
        )
        assert r.returncode == 0, r.stderr
        return [w == "True" for w in r.stdout.split()]

    return run


@contextlib.contextmanager
def unblocker(fifo: pathlib.Path, after: float = 2.0):
    """Open the other end of ``fifo`` should anything block on it for ``after`` s (so a
    regression fails instead of hanging); the list yielded says whether it had to."""
    stop, fired = threading.Event(), []

    def loop():
        if stop.wait(after):
            return
        while not stop.is_set():
            for flags in (os.O_RDONLY | os.O_NONBLOCK, os.O_WRONLY | os.O_NONBLOCK):
                try:
                    fd = os.open(fifo, flags)
                except OSError:
                    continue
                fired.append(flags)
                time.sleep(0.05)
                os.close(fd)
            time.sleep(0.05)

    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    try:
        yield fired
    finally:
        stop.set()
        thread.join()


def brute_r_robustness(m: int, links, directed: bool = False) -> int:
    """r-robustness by its definition, literally: every pair of nonempty disjoint sets of the
    ``m`` nodes (``links``: ``(i, j)`` arcs, ``j`` hears ``i``; both ways when undirected)."""
    import itertools
    import math

    hears = [set() for _ in range(m)]
    for i, j in links:
        hears[j].add(i)
        if not directed:
            hears[i].add(j)

    def reach(S):
        return max(len(hears[i] - S) for i in S)

    best = math.inf
    for labels in itertools.product((0, 1, 2), repeat=m):
        S1 = {k for k, v in enumerate(labels) if v == 1}
        S2 = {k for k, v in enumerate(labels) if v == 2}
        if S1 and S2:
            best = min(best, max(reach(S1), reach(S2)))
    return int(best)
