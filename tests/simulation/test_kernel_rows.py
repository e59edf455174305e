"""The batch kernel's padded rows of ``H`` (issue 23): each row is the CSR row in column order,
then ``0·x_N`` terms (a row of zeros) up to a multiple of three, so the batch's sums are the
single-scenario kernel's sums bit for bit — also for rows of more than three terms, summed in
several passes (a complete graph, a range-2 string, a switch between them).

The reference is :func:`simulate` scenario by scenario: its kernel (``_run``) sums each row of
``H`` in CSR order in one loop, a different code path from the batch's padded passes.
"""

from __future__ import annotations

import functools
import itertools

import numpy as np
import pytest

from platoon_design import AttackSequence, GainAttack, PlatoonModel, Topology
from platoon_design.simulation import (
    DynamicTrigger,
    StaticTrigger,
    TopologySwitch,
    _kernel,
    random_initial_state,
    simulate,
    simulate_batch,
)
from platoon_design.simulation.lti import closed_loop_matrix

pytestmark = pytest.mark.skipif(not _kernel.enabled(), reason="numba missing: no kernel")


def _complete(n: int) -> Topology:
    return Topology.from_edges(n, list(itertools.combinations(range(n + 1), 2)))


def _range2(n: int) -> Topology:
    return Topology.from_edges(n, [(i, j) for i in range(n + 1) for j in (i + 1, i + 2) if j <= n])


TOPOS = {
    "complete(7)": _complete(7),
    "range2(9)": _range2(9),
    "pf(5)": Topology.predecessor_following(5),
    "bidirectional(6)": Topology.bidirectional(6),
}


@pytest.mark.parametrize("name", list(TOPOS))
def test_padded_rows_are_the_csr_rows_then_zero_terms(name):
    topo = TOPOS[name]
    n = topo.n
    other = _range2(n) if name == "complete(7)" else Topology.bidirectional(n)
    ptr, ind, val = _kernel.csr_stack([topo, other])
    eptr, eind, eval_ = _kernel.ell_stack(ptr, ind, val, n)
    assert eptr[0, 0] == 0 and eptr[1, 0] == eptr[0, -1]
    for k, tp in enumerate((topo, other)):
        H = tp.H_sparse.toarray()
        for i in range(n):
            cols = np.flatnonzero(H[i])  # the nonzeros of row i in column order
            row = slice(eptr[k, i], eptr[k, i + 1])
            width = eptr[k, i + 1] - eptr[k, i]
            assert width % 3 == 0 and width >= max(3, cols.size) and width < cols.size + 3
            np.testing.assert_array_equal(eind[row][: cols.size], cols)
            np.testing.assert_array_equal(eval_[row][: cols.size], H[i, cols])
            assert np.all(eind[row][cols.size :] == n) and np.all(eval_[row][cols.size :] == 0.0)


@functools.cache
def _gain(name: str) -> np.ndarray:
    """The most contractive k_v for k_p = 0.1 on a grid (rounding is not amplified)."""
    topo = TOPOS[name]
    cands = [np.array([[0.1, kv]]) for kv in np.linspace(0.2, 4.0, 39)]
    rad = [
        np.abs(np.linalg.eigvals(closed_loop_matrix(topo, PlatoonModel(), K).toarray())).max()
        for K in cands
    ]
    assert min(rad) < 1
    return cands[int(np.argmin(rad))]


CONFIGS = {
    "static, predictor": (StaticTrigger(1e-3), "predictor", "every_step"),
    "dynamic, zoh, held": (
        DynamicTrigger(1e-3, rho=0.1, vartheta=0.6, theta=90.0, mu0=20.0),
        "zoh",
        "held",
    ),
    "static 0.05, zoh": (StaticTrigger(0.05), "zoh", "every_step"),
}


@pytest.mark.parametrize("config", list(CONFIGS))
@pytest.mark.parametrize("name", ["complete(7)", "range2(9)", "pf(5)"])
def test_batch_equals_single_scenarios_bit_for_bit(name, config):
    topo, K = TOPOS[name], _gain(name)
    trig, hold, control = CONFIGS[config]
    n, B, steps = topo.n, 6, 60
    rng = np.random.default_rng(len(name) + 7 * len(config))
    masks = rng.random((B, steps)) < 0.3
    attack = GainAttack(gain_offset=0.8, targets=(1, n))
    x0 = random_initial_state(n, int(rng.integers(1000)), scenarios=B)
    switch = None
    if name == "complete(7)":  # the padded rows of two topologies, switched mid-run
        switch = TopologySwitch(25, _range2(n))
    kw = {"trigger": trig, "hold": hold, "control": control, "steps": steps, "switch": switch}
    res = simulate_batch(topo, K, attack=(masks, attack), initial_state=x0, **kw)
    singles = [
        simulate(
            topo, K, attack=(AttackSequence.from_mask(masks[b]), attack), initial_state=x0[b], **kw
        )
        for b in range(B)
    ]
    counts = np.stack([s.triggers[1:].sum(axis=0) for s in singles])
    final = np.array([np.abs(s.tracking_errors[-1]).max() for s in singles])
    affected = np.stack([s.affected.any(axis=1) for s in singles], axis=1).mean(axis=0)
    np.testing.assert_array_equal(res.counts, counts)
    np.testing.assert_array_equal(res.final_error, final)  # bits: the same sums
    np.testing.assert_array_equal(res.affected_fraction, affected)
    np.testing.assert_array_equal(res.delta_star, [s.delta_star for s in singles])
    assert counts.sum() > 0
    if isinstance(trig, StaticTrigger):  # the rule decided: not every vehicle at every step
        assert counts.min() < steps - 1
