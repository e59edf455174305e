"""Configuration files: TOML/JSON → objects equal to the ones built with the API directly;
every unknown key, unknown section and wrong type is an error naming the key and the file."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest
from conftest import SWITCHED_EDGES

from platoon_design import (
    AttackBudget,
    AttackSequence,
    GainAttack,
    GainDesign,
    PlatoonModel,
    Topology,
    design_gains,
)
from platoon_design.config import SCHEMA, Config, load_config, parse_value
from platoon_design.errors import ConfigError
from platoon_design.simulation import (
    DynamicTrigger,
    PeriodicTrigger,
    StaticTrigger,
    TopologySwitch,
    paper_initial_state,
    random_initial_state,
)

XI = math.sqrt(0.98)

TOML = f"""
[model]
sampling_time = 0.2

[topology]
kind = "edges"
n = 6
edges = {[list(e) for e in SWITCHED_EDGES]}

[design]
xi = {XI!r}

[trigger]
scheme = "dynamic"
sigma = 1e-3
rho = 0.1
vartheta = 0.6
theta = 90.0
mu0 = 20.0

[attack]
attacked_kv = 3.25
targets = [5, 6]
sequence = "periodic"
period = 50
length = 5

[budget]
preset = "paper_example1"
tau0 = 0.1

[simulation]
steps = 300
seed = 7

[limits]
comm_range = 3
max_degree = 3
forbidden_links = [[1, 2]]
"""


def _toml_to_dict(text: str) -> dict:
    import tomllib

    return tomllib.loads(text)


@pytest.fixture()
def toml_file(tmp_path):
    p = tmp_path / "run.toml"
    p.write_text(TOML)
    return p


def test_toml_and_json_give_the_same_config(toml_file, tmp_path):
    j = tmp_path / "run.json"
    j.write_text(json.dumps(_toml_to_dict(TOML)))
    a, b = load_config(toml_file), load_config(j)
    assert a == b
    assert a.source == "run.toml" and b.source == "run.json"
    # round trip through JSON
    c = Config.from_dict(json.loads(json.dumps(a.to_dict())))
    assert c == a


def test_builders_equal_direct_api_objects(toml_file):
    cfg = load_config(toml_file)
    topo = Topology.from_edges(6, SWITCHED_EDGES)
    assert cfg.model() == PlatoonModel(0.2)
    assert cfg.topology() == topo
    assert cfg.trigger_rule() == DynamicTrigger(1e-3, 0.1, 0.6, 90.0, 20.0)
    assert cfg.gain_attack() == GainAttack(attacked_kv=3.25, targets=(5, 6))
    b = AttackBudget.paper_example1()
    assert cfg.budget() == AttackBudget(zeta0=b.zeta0, tau0=0.1, F0=b.F0, f0=b.f0)
    seq, gain = cfg.attack()
    assert seq == AttackSequence.periodic(50, 5, 300, sampling_time=0.2)
    assert gain == GainAttack(attacked_kv=3.25, targets=(5, 6))
    lim = cfg.limits()
    assert lim.comm_range == 3 and lim.max_degree == 3 and lim.forbidden_links == ((1, 2),)
    gd = cfg.gain_design()
    ref = design_gains(topo, xi=XI)
    a, b = gd.to_dict(), ref.to_dict()
    a.pop("solver_stats"), b.pop("solver_stats")  # solve times differ
    assert a == b  # same K, P, certificate numbers (a deterministic solve)
    assert gd is cfg.gain_design()  # cached per process (deterministic solve)


@pytest.mark.parametrize(
    ("spec", "expected"),
    [
        ({}, Topology.bidirectional(6)),
        ({"n": 9}, Topology.bidirectional(9)),
        ({"kind": "bidirectional_leader", "n": 4}, Topology.bidirectional_leader(4)),
        (
            {"kind": "edges", "n": 3, "edges": [[0, 1], [1, 2, 0.5], [0, 3]]},
            Topology.from_edges(3, [(0, 1), (1, 2, 0.5), (0, 3)]),
        ),
        (
            {"kind": "laplacian", "laplacian": Topology.bidirectional(3).Lbar.tolist()},
            Topology.bidirectional(3),
        ),
    ],
    ids=["default", "bd9", "bdl4", "edges-weighted", "laplacian"],
)
def test_topology_kinds(spec, expected):
    assert Config.from_dict({"topology": spec}).topology() == expected


@pytest.mark.parametrize(
    ("section", "expected"),
    [
        ({"scheme": "static", "sigma": 0.002}, StaticTrigger(0.002)),
        ({"sigma": [0.001] * 6}, StaticTrigger(np.full(6, 0.001))),
        ({"scheme": "periodic"}, PeriodicTrigger()),
        (None, PeriodicTrigger()),
    ],
    ids=["static", "static-per-vehicle", "periodic", "absent"],
)
def test_trigger_rules(section, expected):
    data = {} if section is None else {"trigger": section}
    assert Config.from_dict(data).trigger_rule() == expected


@pytest.mark.parametrize(
    ("attack", "steps", "expected"),
    [
        ({}, 500, AttackSequence.reference(500)),
        (
            {"sequence": "intervals", "intervals": [[10, 20], [40, 41]]},
            100,
            AttackSequence(((10, 20), (40, 41)), 100),
        ),
        ({"sequence": "persistent", "start_step": 200}, 500, AttackSequence(((200, 500),), 500)),
        (
            {"sequence": "periodic", "period": 30, "length": 4, "offset": 3, "count": 2},
            100,
            AttackSequence(((3, 7), (33, 37)), 100),
        ),
    ],
    ids=["reference", "intervals", "persistent", "periodic"],
)
def test_attack_sequences(attack, steps, expected):
    cfg = Config.from_dict({"attack": attack, "simulation": {"steps": steps}})
    seq, gain = cfg.attack()
    assert seq == expected
    assert gain == GainAttack()  # k_v = 3.25 on every follower by default


def test_attack_none_random_and_absent():
    assert Config.from_dict({}).attack() is None
    assert Config.from_dict({"attack": {"sequence": "none"}}).attack() is None
    cfg = Config.from_dict(
        {"attack": {"sequence": "random"}, "budget": {"preset": "paper_example1"}}
    )
    budget, gain = cfg.attack()
    assert budget == AttackBudget.paper_example1() and gain == GainAttack()
    with pytest.raises(ConfigError, match=r"needs a \[budget\]"):
        Config.from_dict({"attack": {"sequence": "random"}}).attack()


def test_switches_and_initial_state():
    cfg = Config.from_dict(
        {
            "simulation": {
                "switch": [
                    {
                        "at_step": 215,
                        "kind": "edges",
                        "n": 6,
                        "edges": [list(e) for e in SWITCHED_EDGES],
                    }
                ]
            }
        }
    )
    (sw,) = cfg.switches()
    assert sw == TopologySwitch(215, Topology.from_edges(6, SWITCHED_EDGES))
    np.testing.assert_array_equal(cfg.initial_state(6, 0), paper_initial_state())
    # auto: random for N != 6, drawn with the generator given
    x = cfg.initial_state(4, np.random.default_rng(3))
    np.testing.assert_array_equal(x, random_initial_state(4, np.random.default_rng(3)))
    # 'paper' for N != 6: the paper's pattern repeated, as paper_initial_state(n) does
    # (issue 23); a 6-block of followers starts exactly as the paper's six
    for n in (5, 8, 13):
        x = Config.from_dict({"simulation": {"initial_state": "paper"}}).initial_state(n, 0)
        np.testing.assert_array_equal(x, paper_initial_state(n))
        six = paper_initial_state()
        np.testing.assert_array_equal(x[1 : min(n, 6) + 1], six[1 : min(n, 6) + 1])
        if n > 6:  # follower 7 is follower 1 moved back by 120 m, same speed
            np.testing.assert_array_equal(x[7], six[1] - [120.0, 0.0])


def test_gains_file_round_trip(tmp_path, paper_design):
    p = tmp_path / "d.json"
    p.write_text(json.dumps(paper_design.to_dict()))
    cfg = Config.from_dict({"gains": {"file": "d.json"}}, base_dir=str(tmp_path))
    assert cfg.gain_design() == paper_design
    # the CLI's output format ({"command", ..., "result"}) is accepted too
    p.write_text(json.dumps({"command": "design", "result": paper_design.to_dict()}))
    assert cfg.gain_design() == paper_design
    bare = Config.from_dict({"gains": {"K": [0.1, 2.0]}})
    np.testing.assert_array_equal(bare.gains(), [[0.1, 2.0]])
    with pytest.raises(ConfigError, match=r"gains.K is a bare gain"):
        bare.gain_design()
    with pytest.raises(ConfigError, match=r"give \[gains\] or \[design\], not both"):
        Config.from_dict({"gains": {"file": "d.json"}, "design": {"xi": XI}}).gain_design()
    p.write_text("{not json")
    with pytest.raises(ConfigError, match=r"gains.file .* is not JSON"):
        cfg.gain_design()


# ---------------------------------------------------------------------------- strictness
@pytest.mark.parametrize(
    ("text", "key", "fragment"),
    [
        ("[design]\nxii = 0.99\n", "design.xii", "did you mean 'xi'"),
        ("[topology]\nnn = 6\n", "topology.nn", "did you mean 'n'"),
        ("[trigger]\nsgima = 0.1\n", "trigger.sgima", "did you mean 'sigma'"),
        ("[budget]\ntau = 0.1\n", "budget.tau", "did you mean 'tau0'"),
        ("[limits]\nrange = 3\n", "limits.range", "[limits] takes: comm_range"),
        (
            "[simulation]\n[[simulation.switch]]\nat_step = 3\nedgs = []\n",
            "simulation.switch[0].edgs",
            "did you mean 'edges'",
        ),
    ],
)
def test_unknown_key_names_key_and_file(tmp_path, text, key, fragment):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ConfigError) as exc:
        load_config(p)
    msg = str(exc.value)
    assert msg.startswith("bad.toml: unknown key") and repr(key) in msg and fragment in msg
    assert exc.value.key == key and exc.value.source == "bad.toml"


@pytest.mark.parametrize(
    ("data", "key", "fragment"),
    [
        ({"design": {"xi": "high"}}, "design.xi", "must be a real number, got str 'high'"),
        ({"topology": {"n": 2.5}}, "topology.n", "must be an integer >= 1, got float 2.5"),
        ({"topology": {"n": True}}, "topology.n", "must be an integer >= 1, got bool True"),
        ({"topology": {"n": 0}}, "topology.n", "must be an integer >= 1"),
        ({"topology": {"kind": "ring"}}, "topology.kind", "must be one of 'bidirectional'"),
        ({"model": {"sampling_time": -0.1}}, "model.sampling_time", "must be a real number > 0"),
        ({"attack": {"targets": "5"}}, "attack.targets", "must be a list of follower labels"),
        ({"attack": {"targets": [0]}}, "attack.targets[0]", "must be an integer >= 1"),
        ({"simulation": {"steps": "500"}}, "simulation.steps", "must be an integer >= 1"),
        ({"trigger": {"sigma": [1e-3, "a"]}}, "trigger.sigma", "a real number or a list"),
        ({"limits": {"forbidden_links": [[1]]}}, "limits.forbidden_links[0]", "a pair [i, j]"),
        (
            {"mitigate": {"keep_consensus_window": 1}},
            "mitigate.keep_consensus_window",
            "must be true or false",
        ),
        ({"design": 3}, "design", "must be a table of keys"),
        ({"sweep": {"parameters": [1, 2]}}, "sweep.parameters", "must be a table"),
    ],
)
def test_wrong_type_names_key_and_file(data, key, fragment):
    with pytest.raises(ConfigError) as exc:
        Config.from_dict(data, source="run.json")
    msg = str(exc.value)
    assert msg.startswith("run.json: ") and key in msg and fragment in msg, msg
    assert exc.value.key == key


def test_unknown_section_and_parse_errors(tmp_path):
    with pytest.raises(
        ConfigError, match=r"run.toml: unknown section \[desing\] \(did you mean \[design\]\?\)"
    ):
        Config.from_dict({"desing": {}}, source="run.toml")
    p = tmp_path / "broken.toml"
    p.write_text("[design\nxi = 1\n")
    with pytest.raises(ConfigError, match=r"broken.toml: not valid TOML"):
        load_config(p)
    p = tmp_path / "broken.json"
    p.write_text('{"design": {"xi": 1,}}')
    with pytest.raises(ConfigError, match=r"broken.json: not valid JSON"):
        load_config(p)
    p = tmp_path / "run.yaml"
    p.write_text("design: {}")
    with pytest.raises(ConfigError, match=r"unknown configuration format '.yaml'"):
        load_config(p)
    with pytest.raises(ConfigError, match=r"missing.toml: cannot read"):
        load_config(tmp_path / "missing.toml")


def test_constructor_errors_are_config_errors_naming_the_section():
    with pytest.raises(ConfigError, match=r"x.toml: \[budget\] tau0 must be < 1.0"):
        Config.from_dict(
            {"budget": {"preset": "paper_example1", "tau0": 1.5}}, source="x.toml"
        ).budget()
    with pytest.raises(ConfigError, match=r"\[topology\] every follower must be reachable"):
        Config.from_dict(
            {"topology": {"kind": "edges", "n": 3, "edges": [[0, 1], [1, 2]]}}
        ).topology()
    with pytest.raises(ConfigError, match=r"\[budget\] needs budget.zeta0, budget.F0, budget.f0"):
        Config.from_dict({"budget": {"tau0": 0.1}}).budget()
    with pytest.raises(ConfigError, match=r"trigger scheme 'dynamic' needs trigger.rho"):
        Config.from_dict({"trigger": {"scheme": "dynamic", "sigma": 0.1}}).trigger_rule()
    with pytest.raises(
        ConfigError, match=r"trigger.objective is not used with a given static rule"
    ):
        Config.from_dict({"trigger": {"sigma": 0.1, "objective": "max_decay"}}).trigger_rule()
    with pytest.raises(ConfigError, match=r"attack.period is not used with sequence = 'reference'"):
        Config.from_dict({"attack": {"period": 10}}).attack()
    with pytest.raises(
        ConfigError, match=r"topology.edges is not used with kind = 'bidirectional'"
    ):
        Config.from_dict({"topology": {"edges": [[0, 1]]}}).topology()
    with pytest.raises(ConfigError, match=r"\[limits\] needs limits.comm_range"):
        Config.from_dict({"limits": {"max_degree": 2}}).limits()


def test_null_means_absent_and_with_values():
    cfg = Config.from_dict({"design": {"xi": None, "method": "riccati"}})
    assert cfg.section("design") == {"method": "riccati"}
    c2 = cfg.with_values({"design.xi": 0.99, "topology.n": 5}, source="command line")
    assert c2.get("design.xi") == 0.99 and c2.get("topology.n") == 5
    assert cfg.get("design.xi") is None  # immutable: the original is unchanged
    assert c2.with_values({"design.xi": None}).get("design.xi") is None
    with pytest.raises(ConfigError, match=r"command line: design.xi must be a real number"):
        cfg.with_values({"design.xi": "x"}, source="command line")
    with pytest.raises(ConfigError, match=r"'xi' is not a config key; give it as section.key"):
        cfg.with_values({"xi": 0.9})
    with pytest.raises(ConfigError, match=r"unknown key 'design.xj' \(did you mean 'xi'\?\)"):
        cfg.with_values({"design.xj": 0.9})


def test_every_schema_key_is_documented():
    from platoon_design import config as mod

    for section, keys in SCHEMA.items():
        assert f"[{section}]" in mod.__doc__, section
        for k in keys:
            assert re.search(rf"``{k}\b", mod.__doc__), f"{section}.{k}"


@pytest.mark.parametrize(
    ("text", "value"),
    [
        ("0.5", 0.5),
        ("3", 3),
        ("true", True),
        ("[1, 2]", [1, 2]),
        ("edges", "edges"),
        ('"x"', "x"),
        ("{a = 1}", {"a": 1}),
        ("1e-3", 1e-3),
    ],
)
def test_parse_value(text, value):
    assert parse_value(text) == value
    assert type(parse_value(text)) is type(value)


def test_triggering_options():
    cfg = Config.from_dict(
        {
            "trigger": {
                "scheme": "static",
                "sigma": 0.0,
                "design": True,
                "multipliers": "aggregated",
            },
            "attack": {"attacked_kv": 3.0},
        }
    )
    opts = cfg.triggering_options()
    assert opts == {
        "scheme": "static",
        "sigma": 0.0,
        "multipliers": "aggregated",
        "attack": GainAttack(attacked_kv=3.0),
    }
    cfg = Config.from_dict(
        {
            "trigger": {"objective": "max_sigma"},
            "budget": {"preset": "paper_example1", "delta_star": 0.4},
        }
    )
    opts = cfg.triggering_options()
    assert opts["budget"] == AttackBudget.paper_example1() and opts["delta_star"] == 0.4
    with pytest.raises(ConfigError, match=r"'periodic' has nothing to design"):
        Config.from_dict({"trigger": {"scheme": "periodic"}}).triggering_options()


def test_gain_design_type(paper_design):
    cfg = Config.from_dict({"design": {"xi": XI}})
    assert isinstance(cfg.gain_design(), GainDesign)
    np.testing.assert_allclose(cfg.gain_design().K, paper_design.K, rtol=0, atol=0)
