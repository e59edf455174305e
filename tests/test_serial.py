"""The JSON codec (:mod:`platoon_design._serial`) and the round trip of every result type.

Each public result type is built through the public API on a small case, then checked:

* its JSON is byte-identical to what the hand-written ``to_dict`` it replaced wrote (a frozen
  copy of those methods lives in ``tests/serial_legacy.py``);
* ``from_dict(json.loads(json.dumps(to_dict())))`` gives equal fields (arrays equal, NaN equal
  to NaN) and writes the same JSON again.
"""

from __future__ import annotations

import dataclasses
import json
import math
import pathlib
import sys

import numpy as np
import pytest

from platoon_design import (
    AttackBudget,
    AttackSequence,
    DynamicTrigger,
    GainAttack,
    PeriodicTrigger,
    StaticTrigger,
    Topology,
    TopologySwitch,
    _serial,
    attack_tolerance,
    design_gains,
    design_triggering,
    mitigate,
    pareto_topologies,
    search_topologies,
    secure_consensus,
    simulate,
    simulate_batch,
)
from platoon_design.errors import SerializationError
from platoon_design.mitigation import BandwidthLimits, sdp_relaxation
from platoon_design.simulation import Envelope
from platoon_design.tolerance import DwellTime, tolerance_sweep
from platoon_design.triggering import certify

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from serial_legacy import legacy

XI = math.sqrt(0.98)


@pytest.fixture(scope="module")
def instances(tmp_path_factory):
    """One small real instance of every public result type, by name."""
    from platoon_design import config as config_mod
    from platoon_design import sweep

    topo = Topology.bidirectional(3)
    gd = design_gains(topo, xi=XI)
    gd_lmi = design_gains(topo, method="lmi")
    gd_dir = design_gains(Topology.predecessor_following(3))  # directed: a GraphWeighting
    td = design_triggering(gd)
    td_paper = design_triggering(gd, certificate="paper")
    td_dyn = design_triggering(gd, scheme="dynamic")
    budget = AttackBudget.paper_example1()
    seq = AttackSequence.reference()
    topo6 = Topology.bidirectional(6)
    gd6 = design_gains(topo6, xi=XI)
    sw = TopologySwitch(
        60, Topology.from_edges(6, [(0, 1), (1, 2), (2, 3), (3, 4), (4, 5), (5, 6), (0, 2)])
    )
    sim = simulate(
        topo6,
        gd6,
        trigger=DynamicTrigger(1e-3, 0.5, 0.5, 1.0, 0.1),
        attack=seq,
        steps=150,
        switch=sw,
    )
    batch = simulate_batch(
        topo6,
        gd6,
        trigger=PeriodicTrigger(),
        attack=budget,
        scenarios=4,
        steps=100,
        envelope=Envelope.from_gains(topo6, gd6),
        rng=2,
    )
    tol = attack_tolerance(gd, attack=seq)
    tol_avg = attack_tolerance(gd, attack=budget, family="average")
    tsw = tolerance_sweep(gd, attack=DwellTime(12, 88), over="attacked_kv", values=[3.0, 3.5])
    lim = BandwidthLimits(2, max_degree=3, forbidden_links=[(0, 3)], required_links=[(0, 1)])
    search = search_topologies(4, BandwidthLimits(2), lambda_min_floor=0.1, top=2)
    front = pareto_topologies(4, BandwidthLimits(2))
    mit = mitigate(
        design_gains(Topology.bidirectional(4), xi=XI),
        BandwidthLimits(2),
        attack=GainAttack(attacked_kv=3.5),
    )
    cfg = {
        "design": {"xi": XI},
        "trigger": {"scheme": "static", "sigma": 1e-3},
        "simulation": {"steps": 60},
        "sweep": {"parameters": {"trigger.sigma": [1e-4, 1e-3]}, "seed": 3},
    }
    swp = sweep.plan(cfg)
    swr = sweep.run(cfg, output=tmp_path_factory.mktemp("sweep") / "rows.jsonl", progress=False)
    ev = sweep.evaluate({"design": {"xi": XI}}, task="design")
    out = {
        "Topology": topo,
        "PlatoonModel": gd.model,
        "StabilityRegion": gd.stability_region,
        "GainDesign": gd,
        "GainDesign(lmi)": gd_lmi,
        "SolverStats": gd_lmi.solver_stats,
        "GainDesign(directed)": gd_dir,
        "GraphWeighting": gd_dir.weighting,
        "AttackBudget": budget,
        "GainAttack": GainAttack(attacked_kv=3.0, targets=(1, 2)),
        "GainAttack(offset)": GainAttack(gain_offset=0.5),
        "AttackSequence": seq,
        "TriggeringDesign": td,
        "TriggeringDesign(paper)": td_paper,
        "TriggeringDesign(dynamic)": td_dyn,
        "PaperFigures": td_paper.paper,
        "Certificate": certify(gd6, sigma=1e-6),
        "SecureConsensusVerdict": secure_consensus(td, budget, 0.01),
        "SecureConsensusVerdict(paper)": secure_consensus(td_paper, budget, 0.01),
        "StaticTrigger": StaticTrigger(1e-3),
        "StaticTrigger(array)": StaticTrigger(np.array([1e-3, 2e-3, 0.0])),
        "DynamicTrigger": DynamicTrigger(1e-3, 0.5, 0.5, 1.0, 0.1),
        "PeriodicTrigger": PeriodicTrigger(),
        "TopologySwitch": sw,
        "SimulationResult": sim,
        "Envelope": batch.envelope,
        "BatchResult": batch,
        "DwellTime": DwellTime(12, 88),
        "ToleranceResult": tol,
        "ToleranceResult(average)": tol_avg,
        "EpisodeCertificate": (tol.certificates + tol_avg.certificates)[0],
        "ToleranceSweep": tsw,
        "BandwidthLimits": lim,
        "TopologyCandidate": search.candidates[0],
        "TopologySearchResult": search,
        "ParetoFront": front,
        "RelaxationBound": sdp_relaxation(4, BandwidthLimits(2), lambda_min_floor=0.1),
        "MitigationResult": mit,
        "Config": config_mod.Config.from_dict(cfg),
        "SweepTask": swp.tasks[0],
        "SweepResult": swr,
        "Evaluation": ev,
    }
    ces = tol.counterexamples + tol_avg.counterexamples
    if ces:
        out["Counterexample"] = ces[0]
    return out


# the types whose JSON has no ``from_dict`` of its own (written only, or read by a dispatcher)
WRITE_ONLY = {"Evaluation"}
# result types added after fee8404 (no hand-written to_dict to compare with: round trip only)
NEW_TYPES = {"GraphWeighting"}
TRIGGERS = {"StaticTrigger", "DynamicTrigger", "PeriodicTrigger"}

ALL_TYPES = {
    "AttackBudget", "AttackSequence", "BandwidthLimits", "BatchResult", "Certificate", "Config",
    "Counterexample", "DwellTime", "DynamicTrigger", "Envelope", "EpisodeCertificate",
    "Evaluation", "GainAttack", "GainDesign", "MitigationResult", "ParetoFront",
    "PaperFigures", "PeriodicTrigger", "PlatoonModel", "RelaxationBound",
    "SecureConsensusVerdict", "SimulationResult", "SolverStats", "StabilityRegion",
    "StaticTrigger", "SweepResult", "SweepTask", "TopologyCandidate", "TopologySearchResult",
    "TopologySwitch", "Topology", "ToleranceResult", "ToleranceSweep", "TriggeringDesign",
    "GraphWeighting",
}  # fmt: skip


def test_every_result_type_is_covered(instances):
    covered = {type(v).__name__ for v in instances.values()}
    assert covered == ALL_TYPES, ALL_TYPES ^ covered


def _same(a, b, where="") -> None:
    """Field-by-field equality (arrays compared exactly, NaN equal to NaN)."""
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        assert type(a) is type(b), where
        for f in dataclasses.fields(a):
            _same(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
    elif isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray), where
        assert a.shape == b.shape and a.dtype == b.dtype, (where, a.dtype, b.dtype)
        np.testing.assert_array_equal(a, b, err_msg=where)
    elif isinstance(a, float) and math.isnan(a):
        assert isinstance(b, float) and math.isnan(b), where
    elif isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), where
        for k in a:
            _same(a[k], b[k], f"{where}[{k!r}]")
    elif isinstance(a, (list, tuple)):
        assert type(a) is type(b) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _same(x, y, f"{where}[{i}]")
    else:
        assert a == b, (where, a, b)


#: Keys that later issues added to a record on purpose (the hand-written methods of fee8404
#: did not write them); every other key, its position and its text are as they were.
ADDED_SINCE = {
    "inputs",  # SweepTask.inputs: SHA-256 of the input files a sweep point names (sweep rows v2)
    "directed",  # Topology.directed, written when true (directed topologies)
    "weighting",  # GainDesign.weighting, written when set (directed topologies)
}


def _extends(old, new, where: str, added: list[str]) -> None:
    """``new`` is ``old`` plus keys listed in ``added`` (same order, same leaves as JSON text)."""
    if isinstance(old, dict):
        assert isinstance(new, dict), where
        missing = [k for k in old if k not in new]
        assert not missing, f"{where}: keys {missing} are no longer written"
        assert [k for k in new if k in old] == list(old), f"{where}: keys in another order"
        added.extend(k for k in new if k not in old)
        for k in old:
            _extends(old[k], new[k], f"{where}.{k}", added)
    elif isinstance(old, list):
        assert isinstance(new, list) and len(new) == len(old), where
        for i, (a, b) in enumerate(zip(old, new, strict=True)):
            _extends(a, b, f"{where}[{i}]", added)
    else:
        assert json.dumps(old) == json.dumps(new), (where, old, new)


@pytest.mark.parametrize(
    "name",
    sorted(
        ALL_TYPES
        | {"GainDesign(lmi)", "GainAttack(offset)", "TriggeringDesign(paper)"}
        | {"TriggeringDesign(dynamic)", "SecureConsensusVerdict(paper)", "StaticTrigger(array)"}
        | {"ToleranceResult(average)", "GainDesign(directed)"}
    ),
)
def test_json_unchanged_and_round_trip(instances, name):
    if name not in instances:
        pytest.fail(f"no instance of {name} was built")
    obj = instances[name]
    text = json.dumps(obj.to_dict())
    added: list[str] = []
    if type(obj).__name__ in NEW_TYPES:
        _round_trip(obj, name, text)
        return
    _extends(json.loads(json.dumps(legacy(obj))), json.loads(text), name, added)
    assert set(added) <= ADDED_SINCE, f"new keys {added}: add them to ADDED_SINCE if deliberate"
    if not added:  # byte for byte
        assert text == json.dumps(legacy(obj)), "the JSON differs from the hand-written to_dict's"
    if name in WRITE_ONLY:
        return
    _round_trip(obj, name, text)


def _round_trip(obj, name: str, text: str) -> None:
    data = json.loads(text)
    if type(obj).__name__ in TRIGGERS:
        from platoon_design.simulation.triggers import trigger_from_dict

        back = trigger_from_dict(data)
    elif name == "Config":
        back = type(obj).from_dict(data, source=obj.source, base_dir=obj.base_dir)
    else:
        back = type(obj).from_dict(data)
    assert json.dumps(back.to_dict()) == text
    _same(obj, back, name)


# ------------------------------------------------------------------------- the codec itself
@dataclasses.dataclass(frozen=True)
class _Leaf:
    x: float
    flags: np.ndarray
    counts: np.ndarray
    label: str | None = None


@dataclasses.dataclass(frozen=True)
class _Node:
    leaf: _Leaf
    pairs: tuple[tuple[int, str], ...]
    sigma: float | np.ndarray
    maybe: int | None = None
    table: dict = dataclasses.field(default_factory=dict)
    cached: int = dataclasses.field(init=False, default=0)


def test_codec_types_nan_and_hooks():
    leaf = _Leaf(math.nan, np.array([True, False]), np.array([[1, 2]]))
    node = _Node(leaf, ((1, "a"), (2, "b")), np.array([0.5, np.inf]), table={"k": (1, 2)})
    d = _serial.to_dict(node)
    assert "cached" not in d
    assert d["pairs"] == [[1, "a"], [2, "b"]] and d["table"] == {"k": [1, 2]}
    assert json.dumps(d) == (
        '{"leaf": {"x": NaN, "flags": [true, false], "counts": [[1, 2]], "label": null}, '
        '"pairs": [[1, "a"], [2, "b"]], "sigma": [0.5, Infinity], "maybe": null, '
        '"table": {"k": [1, 2]}}'
    )
    assert _serial.to_dict(leaf, nan_to_none=True)["x"] is None
    assert _serial.to_dict(node, finite=True)["sigma"] == [0.5, None]
    assert _serial.to_dict(leaf, extra={"y": np.float64(2.0)})["y"] == 2.0
    back = _serial.from_dict(
        _Node,
        json.loads(json.dumps(d)),
        decode={
            "leaf": lambda v: _serial.from_dict(
                _Leaf, v, decode={"counts": _serial.array(np.int64)}
            )
        },
    )
    assert back.leaf.flags.dtype == bool and back.leaf.counts.dtype == np.int64
    assert math.isnan(back.leaf.x) and back.pairs == node.pairs and back.table == {"k": [1, 2]}
    np.testing.assert_array_equal(back.sigma, node.sigma)
    # without the hook an integer list reads as floats; a scalar sigma reads as a float
    plain = _serial.from_dict(_Node, {**d, "sigma": 2})
    assert plain.leaf.counts.dtype == float and plain.sigma == 2.0 and type(plain.sigma) is float
    assert _serial.from_dict(_Leaf, {"x": None, "flags": [], "counts": []}).label is None


@pytest.mark.parametrize(
    ("data", "match"),
    [
        ({"flags": [], "counts": []}, "missing key 'x'"),
        ({"x": 1.0, "flags": [], "counts": [], "lable": "a"}, "unknown key 'lable'"),
        ({"x": "1", "flags": [], "counts": []}, "field 'x': expected a number, found str"),
        ({"x": 1.0, "flags": "no", "counts": []}, "field 'flags': expected a .*list"),
        ({"x": 1.0, "flags": [], "counts": [], "label": 3}, "field 'label': expected a string"),
        ([1, 2], "expects a mapping"),
    ],
)
def test_codec_errors_name_the_field(data, match):
    with pytest.raises(SerializationError, match=match):
        _serial.from_dict(_Leaf, data)
    assert issubclass(SerializationError, ValueError)


@dataclasses.dataclass(frozen=True)
class _Later:
    x: int
    flag: bool = False
    note: str | None = None


def test_omit_default_and_own_error_type():
    assert _serial.to_dict(_Later(1), omit_default=("flag", "note")) == {"x": 1}
    assert _serial.to_dict(_Later(1, True, "a"), omit_default=("flag", "note")) == {
        "x": 1,
        "flag": True,
        "note": "a",
    }
    assert _serial.to_dict(_Later(1, np.bool_(False)), omit_default=("flag",)) == {
        "x": 1,
        "note": None,
    }
    assert _serial.from_dict(_Later, {"x": 1}) == _Later(1)

    class OwnError(ValueError):
        pass

    with pytest.raises(OwnError, match=r"_Later.from_dict: field 'x': expected an integer"):
        _serial.from_dict(_Later, {"x": 1.5}, error=OwnError)
    with pytest.raises(OwnError, match="missing key 'x'"):
        _serial.from_dict(_Later, {}, error=OwnError)


def test_codec_rejects_non_dataclasses():
    with pytest.raises(SerializationError, match="dataclass instance"):
        _serial.to_dict({"a": 1})
    with pytest.raises(SerializationError, match=r"pairs.*expected 2 entries, found 3"):
        _serial.from_dict(
            _Node, {"leaf": {"x": 1, "flags": [], "counts": []}, "pairs": [[1, "a", 3]], "sigma": 0}
        )
    with pytest.raises(SerializationError, match="needs a decode hook"):
        _serial._read(object, 1)
