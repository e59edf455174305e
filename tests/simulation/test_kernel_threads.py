"""The batch kernel on threads (issue 23): ranges of chunks run in parallel (``nogil``) and give
the same bits as one thread, whatever the split; a range writes only its own scenarios; no
thread outlives the call."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from platoon_design import AttackBudget, GainAttack, Topology, design_gains
from platoon_design.simulation import (
    DynamicTrigger,
    PeriodicTrigger,
    StaticTrigger,
    _kernel,
    random_attack_masks,
    random_initial_state,
    simulate_batch,
)

pytestmark = pytest.mark.skipif(not _kernel.enabled(), reason="numba missing: no kernel")

STEPS = 120
B = 3 * _kernel.CHUNK + 17  # four chunks, the last one short


@pytest.fixture(scope="module")
def setup():
    topo = Topology.bidirectional(6)
    gd = design_gains(topo, xi=0.98**0.5)
    masks = random_attack_masks(AttackBudget.paper_example1(), STEPS, B, 3)
    x0 = random_initial_state(6, 4, scenarios=B)
    return topo, gd, masks, x0


def _fields(r):
    return (r.consensus_first, r.consensus_stays, r.counts, r.affected_fraction, r.delta_star,
            r.final_error)  # fmt: skip


CASES = {
    "static, gain attack": (StaticTrigger(1e-3), "gain", "predictor", "every_step"),
    "dynamic, masks, held": (
        DynamicTrigger(1e-3, rho=0.1, vartheta=0.6, theta=90.0, mu0=20.0),
        "masks",
        "zoh",
        "held",
    ),
    "periodic": (PeriodicTrigger(), None, "predictor", "every_step"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_threads_give_the_bits_of_one_thread(setup, case, monkeypatch):
    topo, gd, masks, x0 = setup
    trig, att, hold, control = CASES[case]
    attack = None if att is None else (masks if att == "masks" else (masks, GainAttack(0.6)))
    kw = {"trigger": trig, "attack": attack, "initial_state": x0, "steps": STEPS, "hold": hold,
          "control": control}  # fmt: skip
    monkeypatch.setattr(_kernel, "MIN_PARALLEL_WORK", 0)
    calls = []
    real = _kernel._run_vec
    monkeypatch.setattr(_kernel, "_run_vec", lambda *a: calls.append(a[-2:]) or real(*a))
    out = {}
    for k in ("1", "2", "3", "7"):
        monkeypatch.setenv("PLATOON_DESIGN_THREADS", k)
        before = threading.active_count()
        out[k] = _fields(simulate_batch(topo, gd, **kw))
        assert threading.active_count() == before  # every worker joined
    for k in ("2", "3", "7"):
        for a, b in zip(out["1"], out[k], strict=True):
            assert np.array_equal(a, b, equal_nan=True), k
    # 1 thread: one call over all chunks; k threads: k ranges covering chunks 0..3 once
    splits = [c for c in calls if len(c) == 2 and all(isinstance(x, int) for x in c)]
    covered = sorted(splits)
    assert covered[0][0] == 0 and covered[-1][1] == 4
    assert len(covered) == 2 + 3 + 4  # 2, 3 and min(7, 4 chunks) threads


def test_a_range_of_chunks_writes_only_its_scenarios(setup):
    """``_run_vec(..., first, last)`` fills exactly the columns of chunks ``first..last-1``,
    with the values the whole run gives there."""
    topo, gd, masks, x0 = setup
    captured = {}
    real = _kernel._run_vec

    def capture(*a):
        captured["args"] = a[:-5]  # all but the five outputs
        real(*a)

    run = {"trigger": StaticTrigger(1e-3), "attack": masks, "initial_state": x0, "steps": STEPS}
    import platoon_design.simulation._kernel as km

    old = km._run_vec
    km._run_vec = capture
    try:
        simulate_batch(topo, gd, **run)
    finally:
        km._run_vec = old
    args = captured["args"]

    def outputs():
        return [np.full((STEPS + 1, B), -1.0), np.zeros((STEPS, B), dtype=bool),
                np.full((6, B), -1, dtype=np.int64), np.full(B, -1, dtype=np.int64),
                np.full(B, -1.0)]  # fmt: skip

    whole = outputs()
    whole[2][:] = 0
    real(*args, *whole)
    part = outputs()
    part[2][:] = 0
    real(*args, *part, 1, 3)
    c = _kernel.CHUNK
    inside = np.zeros(B, dtype=bool)
    inside[c : 3 * c] = True
    for w, p in zip(whole, part, strict=True):
        assert np.array_equal(w[..., inside], p[..., inside])
    assert (part[0][:, ~inside] == -1.0).all() and (part[4][~inside] == -1.0).all()
    assert (part[2][:, ~inside] == 0).all() and (part[3][~inside] == -1).all()


def test_thread_count_from_the_environment(monkeypatch):
    monkeypatch.setenv("PLATOON_DESIGN_THREADS", "3")
    assert _kernel.threads() == 3
    for bad in ("", "0", "-2", "x"):
        monkeypatch.setenv("PLATOON_DESIGN_THREADS", bad)
        assert _kernel.threads() >= 1


def _threads_in_child(q):  # pragma: no cover - runs in the child
    q.put(_kernel.threads())


def test_a_pool_worker_stays_on_one_thread(monkeypatch):
    """A sweep's worker processes already share the CPUs: one thread each (unless told)."""
    import multiprocessing

    monkeypatch.delenv("PLATOON_DESIGN_THREADS", raising=False)
    ctx = multiprocessing.get_context("fork")
    q = ctx.Queue()
    p = ctx.Process(target=_threads_in_child, args=(q,))
    p.start()
    try:
        assert q.get(timeout=60) == 1
    finally:
        p.join(timeout=60)
