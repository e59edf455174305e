"""A SUMO simulation closed from another thread mid-run is an error, never a trajectory
(issue 23: the run used to return all 20001 steps)."""

from __future__ import annotations

import threading
import time

import libsumo
import pytest

from platoon_design import Topology, design_gains
from platoon_design.simulation import StaticTrigger
from platoon_design.sumo import SumoError, simulate_sumo


def test_libsumo_close_from_another_thread_fails_the_run():
    gd = design_gains(Topology.bidirectional(6), xi=0.98**0.5)
    stop = threading.Event()

    def closer():
        time.sleep(1.0)  # the run is past its start-up by then
        if not stop.is_set():
            try:
                libsumo.close()
            except Exception:
                pass

    t = threading.Thread(target=closer, daemon=True)
    t.start()
    started = time.perf_counter()
    try:
        with pytest.raises(SumoError):  # "SUMO failed at step k: ..." or the clock check
            simulate_sumo(gd, trigger=StaticTrigger(1e-4), steps=200_000, time_limit=None)
    finally:
        stop.set()
        t.join(timeout=5)
    assert time.perf_counter() - started < 60
