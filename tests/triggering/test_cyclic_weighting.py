"""Issue 20: ``design_triggering`` on digraphs with cycles, with the well-conditioned graph
weighting ``Π`` of :mod:`platoon_design.triggering._graph_weight` (an SDP with the gain
design's ``P`` fixed) instead of the gain design's Schur weighting.

The digraphs are two of ``tools/acceptance_matrix.py`` (seeds 1002 and 1017, written out
here) whose cells did not certify with the Schur weighting (the lag cell of 1002 timed out,
every cell of 1017 was a solver failure). Every certificate is confirmed by a dense check
written here: ``Π ≻ 0``, the closed loop ``λ_max(Jᵀ(Π⊗P)J, Π⊗P) ≤ 1 − α`` and the
per-vehicle S-procedure matrix with the returned multipliers ``⪯ 0``. A forged ``Π`` (not
positive definite, or positive definite but not the certificate's) and a forged ``P`` are
refused by ``from_dict``.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import triggering_oracles as O

from platoon_design import GainAttack, PlatoonModel, Topology, design_gains
from platoon_design.errors import (
    CertificateSearchError,
    InfeasibleDesignError,
    SerializationError,
    SolverError,
)
from platoon_design.gains.graph_certificates import _graph_weight as schur_weight
from platoon_design.triggering import TriggeringDesign, design_triggering
from platoon_design.triggering import _graph_weight as gw

ATTACK = GainAttack(attacked_kv=3.25)
#: (links, N) of two cyclic random digraphs of tools/acceptance_matrix.py (seeds 1002, 1017)
DIGRAPHS = {
    "seed1002": (5, [(0, 1), (1, 2), (1, 4), (2, 1), (3, 4), (4, 3), (4, 5)]),
    "seed1017": (
        9,
        [
            (0, 5),
            (1, 2),
            (1, 5),
            (3, 1),
            (3, 7),
            (4, 1),
            (4, 8),
            (5, 3),
            (5, 4),
            (5, 6),
            (5, 9),
            (6, 4),
            (6, 8),
            (7, 2),
            (8, 7),
            (9, 4),
        ],
    ),
}
MODELS = {
    "euler": lambda: PlatoonModel(0.2),
    "lag": lambda: PlatoonModel.actuator_lag(0.2, tau=0.5),
}


def _top(name) -> Topology:
    n, links = DIGRAPHS[name]
    return Topology.from_edges(n, links, directed=True)


def _gd(name, model):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return design_gains(_top(name), MODELS[model]())


_closed_loop = O.block_closed_loop
_gen_max = O.gen_max


def _dense_check(td, attack):
    """Margins (``<= 0`` when the certificate holds), every matrix built here from H, A, B, K."""
    return O.graph_weighted_margins(td, attack is not None)


def _holds(td, attack):
    bad = {k: v for k, v in _dense_check(td, attack).items() if not v <= 1e-9}
    assert not bad, bad


@pytest.fixture(scope="module")
def designs():
    """The two cells: seed 1002 × lag at σ = 1e-4 with a full attack (a timeout with the Schur
    weighting), seed 1017 × Euler at σ = 1e-5 (a solver failure with it); ``tol=0.1`` keeps
    the bisections short (each solve is one dense 30×30 / 36×36 block per rate)."""
    out = {}
    gd = _gd("seed1002", "lag")
    out["seed1002"] = (design_triggering(gd, sigma=1e-4, attack=ATTACK, tol=0.1), ATTACK)
    gd = _gd("seed1017", "euler")
    out["seed1017"] = (design_triggering(gd, sigma=1e-5, attack=None, tol=0.1), None)
    return out


@pytest.mark.parametrize("name", ["seed1002", "seed1017"])
def test_cyclic_digraph_certifies_and_the_dense_check_confirms(designs, name):
    td, attack = designs[name]
    assert td.gain_design.topology.topological_order is None  # a cycle
    assert td.sound and td.multipliers == "per_vehicle" and td.alpha > 0 and td.sigma > 0
    _holds(td, attack)
    assert TriggeringDesign.from_dict(td.to_dict()).alpha == td.alpha


@pytest.mark.parametrize(("name", "model"), [("seed1002", "lag"), ("seed1017", "euler")])
def test_weighting_is_well_conditioned_where_schur_is_not(name, model):
    """The chosen Π against the gain design's Schur Π, both measured here with the gain
    design's P: the new one is at least 100 times better conditioned (measured: 93, dense,
    against 7.0e4 for seed 1002 × lag; 35, block diagonal, against 8.7e12 for seed 1017 ×
    Euler) and certifies a decay."""
    gd = _gd(name, model)
    Pi = gw.graph_weights(gd)
    S = schur_weight(gd.topology, gd.weighting)
    J, _ = _closed_loop(gd, [gd.K] * gd.topology.n)
    P = np.asarray(gd.P, float)

    def rate(X):
        W = np.kron(X, P)
        return 1.0 - _gen_max(J.T @ W @ J, W)

    assert np.array_equal(Pi, Pi.T) and np.linalg.eigvalsh(Pi)[0] > 0
    assert np.linalg.cond(Pi) <= gw._CYCLE_COND
    assert np.linalg.cond(S) > 100 * np.linalg.cond(Pi)
    assert rate(Pi) > 0
    # as asked of the SDP: at least the smallest fraction of the per-eigenvalue rate
    assert rate(Pi) >= gw._CYCLE_FRACTIONS[-1] * gd.weighting.block_decay_rate * (1 - 1e-6)


def test_schur_weighting_does_not_certify_that_cell(monkeypatch):
    """The cell of seed 1017 with the gain design's Schur weighting forced (as before): no
    certificate at σ = 1e-5 (the LMI in coordinates of cond(Π) ≈ 1e13)."""
    gd = _gd("seed1017", "euler")
    monkeypatch.setattr(gw, "_cycle_weight", lambda gd: None)
    with pytest.raises((SolverError, CertificateSearchError, InfeasibleDesignError)):
        design_triggering(gd, sigma=1e-5, attack=None, tol=1e-2)


def test_weighting_is_reproducible_and_keyed_on_the_gain(designs):
    """A recomputation (cache emptied) gives the same Π bit for bit; another gain on the
    same digraph gets its own Π."""
    td, _ = designs["seed1017"]
    gd = td.gain_design
    Pi = gw.graph_weights(gd)
    saved = dict(gw._CYCLE_CACHE)
    try:
        gw._CYCLE_CACHE.clear()
        assert np.array_equal(gw.graph_weights(gd), Pi)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            other = design_gains(gd.topology, gd.model, method="lmi")
        assert not np.array_equal(np.asarray(other.K), np.asarray(gd.K))
        Po = gw.graph_weights(other)
        gw._CYCLE_CACHE.clear()
        assert np.array_equal(gw.graph_weights(other), Po)
        assert not np.array_equal(Po, Pi)
    finally:
        gw._CYCLE_CACHE.clear()
        gw._CYCLE_CACHE.update(saved)


def test_forged_weighting_and_P_are_refused(designs):
    td, attack = designs["seed1002"]
    key = gw._cycle_key(td.gain_design)
    good = gw._CYCLE_CACHE[key]
    d = td.to_dict()
    try:
        # a Π that is not positive definite: refused before anything is evaluated
        bad = good.copy()
        w, V = np.linalg.eigh(bad)
        w[0] = -1.0
        gw._CYCLE_CACHE[key] = (V * w) @ V.T
        with pytest.raises(SerializationError, match="positive definite"):
            TriggeringDesign.from_dict(d)
        # a positive definite Π that is not the certificate's (the identity)
        gw._CYCLE_CACHE[key] = np.eye(td.gain_design.topology.n)
        with pytest.raises(SerializationError):
            TriggeringDesign.from_dict(d)
        assert max(_dense_check(td, attack).values()) > 0  # the dense check agrees
    finally:
        gw._CYCLE_CACHE[key] = good
    P = np.asarray(td.P).copy()
    P[0, 0] *= 0.2
    with pytest.raises(SerializationError):
        TriggeringDesign.from_dict(dict(d, P=P.tolist()))
    assert TriggeringDesign.from_dict(d).alpha == td.alpha


def test_weighting_keeps_the_components_apart_when_well_conditioned():
    """Seed 1017 (one strongly connected component of 6 followers, 3 single ones): Π is block
    diagonal over the components (exact zeros, so the LMI keeps the sparsity of H); seed
    1002 × lag, whose block-diagonal Π has cond > 1e3, takes the dense one."""
    import scipy.sparse as sps
    from scipy.sparse.csgraph import connected_components

    for name, model, block in (("seed1017", "euler", True), ("seed1002", "lag", False)):
        gd = _gd(name, model)
        H = np.asarray(gd.topology.H)
        _, lab = connected_components(sps.csr_matrix(H != 0), directed=True, connection="strong")
        across = lab[:, None] != lab[None, :]
        Pi = gw.graph_weights(gd)
        assert bool(np.all(Pi[across] == 0)) is block
        assert np.count_nonzero(Pi - np.diag(np.diag(Pi))) > 0  # never a diagonal Π here


def test_a_well_conditioned_schur_weighting_is_kept():
    """A 3-cycle (1 → 2 → 3 → 1, follower 1 pinned): the gain design's Schur weighting has
    cond ≤ 1e4, so the triggering certificate keeps it (the SDP is asked only above that:
    on some digraphs the Schur Π certified larger rates); seed 1017's (cond 8.7e12) is not."""
    top = Topology.from_edges(3, [(0, 1), (1, 2), (2, 3), (3, 1)], directed=True)
    assert top.topological_order is None
    for gd, kept in ((design_gains(top, PlatoonModel()), True), (_gd("seed1017", "euler"), False)):
        w = gd.weighting
        schur = schur_weight(gd.topology, w)
        assert w.kind == "schur"
        assert bool(np.linalg.cond(schur) <= gw._SCHUR_KEEP_COND) is kept
        Pi = gw.graph_weights(gd)
        assert bool(np.array_equal(Pi, 0.5 * (schur + schur.T))) is kept
