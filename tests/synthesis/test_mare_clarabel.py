"""The MARE SDP through Clarabel directly (issue 16.1: the Riccati route imports no cvxpy) is
the cvxpy route to the bit: the same data (entry by entry, signs of zeros included), hence the
same Clarabel iterates, status and solution."""

from __future__ import annotations

import math

import cvxpy as cp
import numpy as np
import pytest

from platoon_design import PlatoonModel
from platoon_design.gains import mare


def _cvxpy_data(M0, Ms, n, m):
    prob, _, C, C0, _ = mare._mare_problem(n, m)
    C0.value = M0
    for Ck, Mk in zip(C, Ms, strict=True):
        Ck.value = Mk
    data, _, _ = prob.get_problem_data(cp.CLARABEL)
    return data


def _same_bits(x, y) -> bool:
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    return x.shape == y.shape and np.array_equal(x.view(np.int64), y.view(np.int64))


@pytest.mark.parametrize(("n", "m"), [(2, 1), (3, 1)])
@pytest.mark.parametrize("seed", range(20))
def test_data_equal_cvxpy_data_to_the_bit(n, m, seed):
    rng = np.random.default_rng(seed)
    k = n + m
    vals = rng.standard_normal((1 + n * (n + 1) // 2, k, k)) * 10.0 ** rng.uniform(-8, 8)
    vals[rng.random(vals.shape) < 0.2] = 0.0  # zeros, whose signs cvxpy fixes
    M0, Ms = vals[0], list(vals[1:])
    data = _cvxpy_data(M0, Ms, n, m)
    A, b, q, cones = mare._clarabel_data(M0, Ms, mare._basis(n))
    ref = data["A"].tocsc()
    ref.sort_indices()
    assert np.array_equal(A.indptr, ref.indptr) and np.array_equal(A.indices, ref.indices)
    assert _same_bits(A.data, ref.data)
    assert _same_bits(b, data["b"]) and _same_bits(q, data["c"])
    assert data["dims"].psd == [k, n] and len(cones) == 2


@pytest.mark.parametrize(
    ("model", "xi", "W"),
    [
        (PlatoonModel(), math.sqrt(0.98), np.eye(2)),
        (PlatoonModel(0.1), 0.99, np.array([[2.0, 0.3], [0.3, 1.0]])),
        (PlatoonModel(), 0.9999, np.eye(2)),
        (PlatoonModel.actuator_lag(0.2, tau=0.5), 0.98, np.eye(3)),
    ],
)
def test_solution_equals_the_cvxpy_route_to_the_bit(model, xi, W, monkeypatch):
    P_ref = None if model.n_states != 2 else mare.mare_closed_form(model, xi, W)
    direct = mare._mare_sdp_once(model, xi, W, "CLARABEL", P_ref)
    monkeypatch.setattr(mare, "_DIRECT", False)
    via_cvxpy = mare._mare_sdp_once(model, xi, W, "CLARABEL", P_ref)
    assert direct[1] == via_cvxpy[1] == "optimal"
    assert _same_bits(direct[0], via_cvxpy[0])


def test_status_table_is_cvxpys():
    from cvxpy.reductions.solvers.conic_solvers.clarabel_conif import CLARABEL

    from platoon_design import lmi

    # the one table every direct Clarabel route reads (mare, tolerance, ...): lmi's buckets,
    # tests/test_lmi.py
    assert lmi.CLARABEL_STATUS == CLARABEL.STATUS_MAP


def test_design_imports_no_cvxpy(loaded_after):
    """The Riccati design of the paper's model loads neither cvxpy nor its solver chain."""
    code = (
        "from platoon_design import Topology, design_gains\ndesign_gains(Topology.bidirectional(6))"
    )
    assert loaded_after(code, ["cvxpy", "clarabel"]) == [False, True]
