"""Issue 20: a digraph with a cycle certifies with both graph weightings ``Π`` — the gain
design's Schur one and the SDP-chosen one of :mod:`platoon_design.triggering._graph_weight` —
and keeps the better certificate; the dense cyclic route's own solver (the barrier method of
:mod:`platoon_design.triggering.sprocedure`) against Clarabel on the same margin problem.

The digraphs are three cyclic ones of ``tools/acceptance_matrix.py`` (seeds 1002, 1010,
1019, written out here). The rate of each single weighting is computed here by forcing the
choice (``weighting_choices`` patched to return one label); the design must reach the better
of the two, say which one it used, and pass a dense check written here with that ``Π``:
``λ_max(Jᵀ(Π⊗P)J, Π⊗P) ≤ 1 − α`` on the closed loop and the per-vehicle S-procedure matrix
with the returned multipliers ``⪯ 0``. A forged label is refused by ``from_dict``.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import triggering_oracles as O

from platoon_design import GainAttack, PlatoonModel, Topology, design_gains
from platoon_design._blas import one_thread
from platoon_design.errors import SerializationError
from platoon_design.triggering import TriggeringDesign, design_triggering
from platoon_design.triggering import _graph_weight as gw
from platoon_design.triggering import certificates as cert
from platoon_design.triggering import sprocedure as sproc
from platoon_design.triggering.limits import spectral_limits

ATTACK = GainAttack(attacked_kv=3.25)
DYN = {"rho": 0.1, "vartheta": 0.6, "theta": 90.0}
#: (N, links) of three cyclic random digraphs of tools/acceptance_matrix.py
DIGRAPHS = {
    1002: (5, [(0, 1), (1, 2), (1, 4), (2, 1), (3, 4), (4, 3), (4, 5)]),
    1010: (6, [(0, 1), (0, 2), (1, 4), (1, 6), (2, 3), (3, 4), (4, 6), (6, 4), (6, 5)]),
    1019: (7, [(0, 5), (0, 6), (0, 7), (1, 5), (4, 7), (6, 1), (6, 2), (7, 3), (7, 4)]),
}
MODELS = {
    "euler": lambda: PlatoonModel(0.2),
    "zoh": lambda: PlatoonModel.zoh_double_integrator(0.2),
    "lag": lambda: PlatoonModel.actuator_lag(0.2, tau=0.5),
}
#: (seed, model, scheme, sigma, attacked): 1019 x ZOH, where the SDP Pi certifies more
#: (with the attack: alpha 0.138 against 0.083 in tools/acceptance_matrix.py); 1010 x lag,
#: where the Schur Pi does (0.148 against 0.110 there); 1002 x Euler dynamic at a sigma both
#: certify (the SDP Pi certifies more). Decay only where the attack is off: half the solves.
CELLS = [
    (1019, "zoh", "static", 1e-4, True),
    (1010, "lag", "static", 1e-4, False),
    (1002, "euler", "dynamic", 5e-5, False),
]


def _gd(seed, model):
    n, links = DIGRAPHS[seed]
    top = Topology.from_edges(n, links, directed=True)
    assert top.topological_order is None  # a cycle
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return design_gains(top, MODELS[model]())


def _design(gd, scheme, sigma, attacked, only=None, monkeypatch=None):
    kw = DYN if scheme == "dynamic" else {}
    if only is not None:
        monkeypatch.setattr(cert, "weighting_choices", lambda gd: (only,))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return design_triggering(
                gd, scheme=scheme, sigma=sigma, attack=ATTACK if attacked else None, tol=1e-2, **kw
            )
    finally:
        if only is not None:
            monkeypatch.undo()


def _dense_margins(td):
    """``<= 0`` when the certificate holds; every matrix built here from H, A, B, K, Π, P."""
    return O.graph_weighted_margins(td, td.gamma is not None)


@pytest.mark.parametrize(("seed", "model", "scheme", "sigma", "attacked"), CELLS)
def test_the_better_weighting_is_kept(monkeypatch, seed, model, scheme, sigma, attacked):
    gd = _gd(seed, model)
    assert gw.weighting_choices(gd)[1:]  # both weightings are available here
    single = {c: _design(gd, scheme, sigma, attacked, c, monkeypatch) for c in gw.WEIGHTING_CHOICES}
    for c, td in single.items():
        assert td.graph_weighting == c
    td = _design(gd, scheme, sigma, attacked)
    win = max(single, key=lambda c: single[c].alpha)
    lose = min(single, key=lambda c: single[c].alpha)
    assert single[win].alpha > 1.2 * single[lose].alpha  # the choice matters here
    assert td.graph_weighting == win
    assert td.alpha >= max(s.alpha for s in single.values())
    assert td.alpha == single[win].alpha  # deterministic: the same search, the same Π
    bad = {k: v for k, v in _dense_margins(td).items() if not v <= 1e-9}
    assert not bad, bad
    # the label travels with the certificate and is re-checked
    d = td.to_dict()
    assert d["graph_weighting"] == win
    back = TriggeringDesign.from_dict(d)
    assert back.graph_weighting == win and np.array_equal(back.graph_weights, td.graph_weights)
    with pytest.raises(SerializationError):
        TriggeringDesign.from_dict(dict(d, graph_weighting=lose))


def test_other_topologies_have_one_weighting_and_no_label():
    """Undirected and acyclic topologies: one weighting, no ``graph_weighting`` key."""
    for top in (Topology.bidirectional(4), Topology.predecessor_following(4)):
        gd = design_gains(top)
        assert gw.weighting_choices(gd) == ()
        td = design_triggering(gd, sigma=0.0, attack=None)
        assert td.graph_weighting is None and "graph_weighting" not in td.to_dict()
        with pytest.raises(ValueError, match="graph_weighting"):
            gw.graph_weights(gd, choice="sdp")


def _acyclic_gd(name):
    """An acyclic digraph that is not a string (diagonal ``Π``, one dense block): TPF/TPLF(6)
    with the lag model — the family of the TPF30/TPLF30 × lag cells of the matrix."""
    top = {
        "TPF": Topology.two_predecessor_following,
        "TPLF": Topology.two_predecessor_leader_following,
    }[name](6)
    assert top.directed and top.topological_order is not None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return design_gains(top, MODELS["lag"]())


@pytest.mark.parametrize("joint", [False, True])
@pytest.mark.parametrize("graph", ["cyclic-1002", "TPF", "TPLF"])
def test_barrier_method_matches_clarabel(joint, graph):
    """The margin problem solved by the barrier method and by Clarabel (the cvxpy problem of
    the same family): the same optimal margin to the barrier method's relative gap, and the
    barrier method's point certifies the level. Seed 1002 × Euler (a cycle: dense ``Π``) and
    TPF/TPLF(6) × lag (acyclic: diagonal ``Π``; the barrier route since a dense block of
    these at N = 30 timed out in Clarabel)."""
    if graph == "cyclic-1002":
        gd, choice, kind = _gd(1002, "euler"), "sdp", "dense"
    else:
        gd, choice, kind = _acyclic_gd(graph), None, "diagonal"
    fam = sproc._Family(
        gd, ATTACK, "per_vehicle", "static", None, None, None, "CLARABEL", graph_choice=choice
    )
    assert fam.barrier and fam.graph["kind"] == kind
    sp = fam.sigma_params(1e-4)
    alpha, gamma = 0.05, (0.5 if joint else None)
    if kind == "diagonal":  # a level this family certifies: a fifth of the decay limit
        alpha = 0.2 * spectral_limits(gd, ATTACK)["alpha_max"]
    with one_thread():
        mine = fam._barrier_solve(joint, sp, alpha, gamma)
    stats = {"num_solves": 0, "failures": 0, "inaccurate": 0, "solve_time": 0.0, "status": ""}
    fam.barrier = False
    ref = fam.solve(joint, sp, alpha, gamma, stats)
    assert stats["status"] == "optimal"
    # the barrier method stops at a relative gap _BARRIER_GAP_REL below the optimum
    assert 0 < mine["t"] <= ref["t"] * (1 + 1e-6)
    assert ref["t"] - mine["t"] <= 2 * sproc._BARRIER_GAP_REL * ref["t"]
    # the point certifies the level (exact numpy rates; the maximiser is not unique, so the
    # two points' rates are not compared)
    a1, g1, _ = fam.certified_rates(mine, sp)
    assert a1 >= alpha
    if joint:
        assert g1 <= gamma
