"""Issue 20 (item 2): the size limits are an axis of the support matrix.

``platoon_design._support._LIMITS`` holds each limit as data (function, classes covered,
quantity, largest value, reason); ``require_within_limits`` reads it (the directed
co-design's guard), ``support_markdown`` renders it into README/docs (checked by
``tests/test_support_matrix.py``), and the limits the other modules enforce themselves are
the numbers the matrix lists.
"""

from __future__ import annotations

import pytest

from platoon_design import GainAttack, PlatoonModel, Topology, design_gains
from platoon_design import _support as S
from platoon_design.codesign import co_design
from platoon_design.codesign import directed as D
from platoon_design.errors import ResourceLimitError
from platoon_design.tolerance import ToleranceOptions
from platoon_design.triggering import design_triggering, sprocedure


def test_limits_are_the_numbers_the_code_enforces():
    assert S.size_limit("co_design", "acyclic directed", "full").limit == D.MAX_DENSE_STATES
    assert S.size_limit("co_design", "undirected", "partial").quantity == "n·N"
    assert S.size_limit("co_design", "undirected", "full") is None  # the modal route: no limit
    dt = S.size_limit("design_triggering", "directed with cycles", "none")
    assert dt.limit == sprocedure._DIRECTED_DENSE_NX and "chain" in dt.exempt
    tol = S.size_limit("attack_tolerance", "acyclic directed", "full")
    assert tol.quantity == "N" and tol.limit == ToleranceOptions().full_max
    assert S.size_limit("attack_tolerance", "undirected", "partial").limit == tol.limit
    md = S.support_markdown()
    for lim in S._LIMITS:
        assert f"`{lim.function}` for {lim.scope}" in md and f"≤ {lim.limit};" in md


@pytest.mark.parametrize(
    ("top", "model", "attack"),
    [
        (Topology.predecessor_following(33), PlatoonModel.actuator_lag(0.2, tau=0.5), None),
        (Topology.bidirectional(49), PlatoonModel(0.2), GainAttack(targets=(2,))),
    ],
    ids=["pf33-lag", "bd49-partial"],
)
def test_co_design_beyond_the_limit_names_the_matrix(top, model, attack):
    lim = S.size_limit("co_design", S.topology_class(top), S.attack_shape(attack, top.n))
    size = top.n * model.n_states
    assert size == lim.limit + 3 or size == lim.limit + 2
    with pytest.raises(ResourceLimitError) as exc:
        co_design(top, model=model, attack=attack, objective="max_sigma")
    msg = str(exc.value)
    assert f"n·N = {size} > {lim.limit}" in msg and "support matrix size limit" in msg


def test_just_inside_the_limit_is_not_refused():
    """n·N = limit exactly: the guard passes (the bound is inclusive)."""
    top = Topology.predecessor_following(48)
    S.require_within_limits("co_design", top, PlatoonModel(0.2))
    with pytest.raises(ResourceLimitError):
        S.require_within_limits("co_design", Topology.predecessor_following(49), PlatoonModel())


def test_design_triggering_limit_is_the_listed_one():
    """A directed topology that is no string (TPF) beyond n·N = 96: the listed limit."""
    gd = design_gains(Topology.two_predecessor_following(49))
    lim = S.size_limit("design_triggering", "acyclic directed", "none").limit
    assert 49 * 2 > lim
    with pytest.raises(ResourceLimitError, match=rf"n\*N <= {lim}"):
        design_triggering(gd, attack=None, sigma=1e-4)
