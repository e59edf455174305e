"""``tools/acceptance_matrix.py`` (issue 20, first acceptance point): a few cells of the
matrix run through the script's own dense checker, and its checker can fail — a doctored
``P`` or rate comes out as ``FALSE CERTIFICATE``.

The cells are drawn at random (seeded, printed in the test id) from cheap ones (N = 3; the
co_design cells cost ~5 s each and run with the whole matrix by hand:
``tools/acceptance_matrix.py --help``).
"""

from __future__ import annotations

import copy
import importlib.util
import pathlib
import sys

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def am():
    spec = importlib.util.spec_from_file_location(
        "_acceptance_matrix", ROOT / "tools" / "acceptance_matrix.py"
    )
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


#: cheap cells (function, topology, N, model, seed of a random digraph)
POOL = [
    ("dt_static", "PF", 3, "euler", None),
    ("dt_static", "random", 3, "zoh", 1003),
    ("dt_dynamic", "TPLF", 3, "euler", None),
    ("dt_static", "BD", 3, "lag", None),
    ("tol_dwell", "PLF", 3, "euler", None),
    ("tol_dwell", "BD", 3, "zoh", None),
    ("dt_static", "random", 3, "euler", 1001),
]
_PICK = [POOL[i] for i in sorted(np.random.default_rng(20).choice(len(POOL), 3, replace=False))]


@pytest.mark.parametrize("cell", _PICK, ids=[f"{c[0]}-{c[1]}{c[2]}-{c[3]}" for c in _PICK])
def test_random_cells_are_confirmed_by_the_dense_checker(am, cell):
    fn, tname, n, mname, seed = cell
    cls = "random" if tname == "random" else "structured"
    rec = am.run_cell(fn, cls, tname, n, mname, seed, 60)
    assert rec["outcome"] == "confirmed", rec
    # the margins are measured, not defaulted: the closed-loop decrease is strictly inside
    m = rec["margins"]
    key = "edge_contraction" if fn == "tol_dwell" else "decay_closed_loop"
    assert m[key] < 0, m


def test_a_refusal_is_recorded_with_the_support_matrix_reason(am, monkeypatch):
    """The matrix's functions refuse no cell the tool runs today: a rule is added for the
    test (attack_tolerance × lag), read by the entry point's guard and by the tool."""
    from platoon_design import _support

    rule = _support._Rule(
        "attack_tolerance",
        "not supported",
        "a refusal added by this test",
        models=("lag",),
        subject="the vehicle model",
    )
    monkeypatch.setattr(_support, "_RULES", (rule, *_support._RULES))
    rec = am.run_cell("tol_dwell", "structured", "PF", 3, "lag", None, 60)
    reason = _support.cell("attack_tolerance", "acyclic directed", "lag", "full").reason
    assert rec["outcome"] == "refused" and rec["listed"] is True
    assert rec["reason"] == reason == rule.reason and reason in rec["detail"]


def test_a_resource_limit_is_recorded_with_the_size_axis(am):
    """A directed co-design beyond n·N = 96 (PF(33) × lag): listed with its size limit."""
    rec = am.run_cell("cd_none", "structured", "PF", 33, "lag", None, 60)
    assert rec["outcome"] == "resource limit" and rec["listed"] is True
    assert rec["reason"].startswith("n·N = 99 > 96")


def test_a_doctored_P_is_a_false_certificate(am):
    """The mutant the checker must kill: the returned certificate with P doctored (and,
    separately, a rate 3x the certified one) must fail the dense check."""
    from platoon_design import GainAttack
    from platoon_design.triggering import design_triggering

    gd = am._gain_design(am.make_topology("PF", 3), am.make_model("euler"))
    atk = GainAttack(attacked_kv=3.25)
    td = design_triggering(gd, sigma=1e-4, attack=atk, tol=1e-2)
    H, A, B, K = gd.topology.H, gd.model.A, gd.model.B, np.asarray(gd.K)
    kw = {"H": H, "A": A, "B": B, "K": K}
    chk = am.triggering_check(td, atk, "static", **kw)
    assert am.verdict(chk, None) == {}
    forged = copy.copy(td)  # bypasses the result's own re-check on purpose
    P = np.array(td.P, dtype=float)
    P[0, 0] *= 0.2
    object.__setattr__(forged, "P", P)
    bad = am.verdict(am.triggering_check(forged, atk, "static", **kw), None)
    assert bad and any(k.startswith(("decay", "growth", "P_")) for k in bad), bad
    # a graph weight that underflowed to 0 (V singular as stored) is refused as well, in both
    # of the checker's forms: the stored Π, and its logarithms (the scaled state)
    Pi = np.array(td.graph_weights, dtype=float)
    Pi[-1, -1] = 0.0
    logw = np.array(td.log_graph_weights, dtype=float)
    logw[-1] = -np.inf

    class _Flat:  # graph_weights is a property of the design: a stand-in with a zero weight
        graph_weights = Pi
        log_graph_weights = None

        def __getattr__(self, name):
            return getattr(td, name)

    class _Log(_Flat):
        log_graph_weights = logw

    for flat in (_Flat(), _Log()):
        chk0 = am.triggering_check(flat, atk, "static", **kw)
        assert chk0["graph_weights_positive"] > 0 and am.verdict(chk0, None)
    fast = copy.copy(td)
    object.__setattr__(fast, "alpha", min(0.99, 3 * td.alpha))
    chk3 = am.triggering_check(fast, atk, "static", **kw)
    assert chk3["decay_closed_loop"] > 0 or chk3["decay_sprocedure"] > 0
    traj = am.triggering_trajectory(fast, atk, "static", rng=np.random.default_rng(0), **kw)
    assert am.verdict(chk3, traj)


def test_causes_group_cells_by_message_without_numbers(am):
    recs = [
        {"outcome": "solver failure", "detail": "SolverError: LMI at sigma=0.001 failed",
         "function": "dt_static", "class": "random", "topology": "random", "N": 7,
         "model": "zoh"},
        {"outcome": "solver failure", "detail": "SolverError: LMI at sigma=2.5e-07 failed",
         "function": "cd_none", "class": "random", "topology": "random", "N": 9,
         "model": "euler"},
        {"outcome": "confirmed", "function": "dt_static", "class": "structured",
         "topology": "PF", "N": 5, "model": "lag"},
    ]  # fmt: skip
    out = am.causes(recs).splitlines()
    assert len(out) == 2 and out[0].split()[0] == "2" and "sigma=#" in out[0]
    assert "cd_none,dt_static" in out[1] and "euler,zoh" in out[1]


def test_the_scaled_check_equals_the_stored_weighting_check(am):
    """The checker's scaled-state form (the logarithms of a diagonal Π, needed where Π
    underflows: PF(1000)) gives the margins of the stored-Π form where both are computable
    (PF(8), lag): it is the same check in other coordinates, not a weaker one."""
    from platoon_design import GainAttack
    from platoon_design.triggering import design_triggering

    gd = am._gain_design(am.make_topology("PF", 8), am.make_model("lag"))
    atk = GainAttack(attacked_kv=3.25)
    td = design_triggering(gd, sigma=1e-4, attack=atk, tol=1e-2)
    kw = {"H": gd.topology.H, "A": gd.model.A, "B": gd.model.B, "K": np.asarray(gd.K)}

    class _Stored:
        log_graph_weights = None

        def __getattr__(self, name):
            return getattr(td, name)

    assert np.any(np.asarray(td.log_graph_weights) != 0)
    scaled = am.triggering_check(td, atk, "static", **kw)
    stored = am.triggering_check(_Stored(), atk, "static", **kw)
    for key in ("decay_closed_loop", "growth_closed_loop"):
        assert scaled[key] == pytest.approx(stored[key], rel=1e-6, abs=1e-9), key
    assert am.verdict(scaled, None) == {} and am.verdict(stored, None) == {}


def test_a_falsified_tolerance_is_checked_on_both_sides(am):
    """BD(10), Euler: the reference class D(12, 88) is falsified. The checker confirms the
    largest certified class's certificate and the counterexample (inside D(12, 88), period map
    unstable, rebuilt from A, B, K, H); a counterexample moved outside the class, or the
    attacked gain's mode swapped for the safe one, is flagged."""
    from platoon_design import GainAttack
    from platoon_design.attacks import AttackSequence
    from platoon_design.tolerance import attack_tolerance

    gd = am._gain_design(am.make_topology("BD", 10), am.make_model("euler"))
    atk = GainAttack(attacked_kv=3.25)
    seq = AttackSequence.reference(sampling_time=gd.model.sampling_time)
    res = attack_tolerance(gd, attack=(seq, atk), one_step=False)
    assert res.status == "falsified"
    kw = {"H": gd.topology.H, "A": gd.model.A, "B": gd.model.B, "K": np.asarray(gd.K)}
    chk = am.counterexample_check(res, atk=atk, **kw)
    assert am.verdict(chk, None) == {}, chk
    tol = am.tolerance_check(res, atk=atk, rng=np.random.default_rng(0), **kw)
    assert am.verdict(tol, None) == {}, tol
    c = res.counterexamples[0]

    class _Res:  # the result with a doctored counterexample
        def __init__(self, cex):
            self.counterexamples = [cex]

        def __getattr__(self, name):
            return getattr(res, name)

    short = type("C", (), {"word": [(12, 50)], "eigenvalue": c.eigenvalue})()
    assert am.verdict(am.counterexample_check(_Res(short), atk=atk, **kw), None)
    nominal = GainAttack(attacked_kv=float(np.asarray(gd.K)[0, 1]))  # no change of gain
    safe = am.counterexample_check(_Res(c), atk=nominal, **kw)
    assert safe["counterexample_unstable"] > 0, safe  # the safe gain's loop is stable
    # nothing certified at all (certified_class None, no certificates: BD1000 ZOH) claims no
    # certificate and passes the count; an empty certificate list behind a certified class,
    # or certificates behind none, is flagged
    assert res.certified_class is not None and res.certificates

    class _Claim:
        def __init__(self, certified_class, certificates):
            self.certified_class, self.certificates = certified_class, certificates

        def __getattr__(self, name):
            return getattr(res, name)

    none = am.tolerance_check(_Claim(None, ()), atk=atk, rng=np.random.default_rng(0), **kw)
    assert none["modes_count"] == 0.0
    for doctored in (_Claim(res.certified_class, ()), _Claim(None, res.certificates)):
        chk = am.tolerance_check(doctored, atk=atk, rng=np.random.default_rng(0), **kw)
        assert chk["modes_count"] == 1.0


def test_modal_P_assembles_the_stored_P_and_refuses_other_eigenvalues(am):
    """Beyond N = 400 a ModalCertificate keeps only its blocks: the checker assembles ``P``
    in its own eigenbasis of ``H``; where the full ``P`` is stored the two agree."""
    from types import SimpleNamespace

    from platoon_design import Topology, design_gains
    from platoon_design.triggering.modal import certify_modal

    gd = design_gains(Topology.bidirectional(6), xi=0.98**0.5)
    c = certify_modal(gd.topology, gd, sigma=1e-4)
    H = np.asarray(gd.topology.H, dtype=float)
    blocks_only = SimpleNamespace(P=np.zeros((0, 0)), eigenvalues=c.eigenvalues, P_modes=c.P_modes)
    P = am.modal_P(blocks_only, H)
    assert np.abs(P - c.P).max() <= 1e-12 * np.abs(c.P).max()
    assert np.array_equal(am.modal_P(c, H), c.P)
    shifted = SimpleNamespace(
        P=np.zeros((0, 0)), eigenvalues=c.eigenvalues + 1e-6, P_modes=c.P_modes
    )
    with pytest.raises(AssertionError, match="eigenvalues"):
        am.modal_P(shifted, H)
