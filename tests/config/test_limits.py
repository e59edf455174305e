"""Hostile configuration input (issue 12.5, 12.6, low items; 16.2, 16.3, 16.8).

Reading is bounded (suffix and size checked before reading, never past the cap), echoes and
suggestions are capped, deep nesting is a typed error naming the file, integers are never
floats (the Python API's rule), a flag overrides its key and clears the keys it excludes,
and a gain read from a file must fit the platoon size.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from platoon_design import Topology, design_gains
from platoon_design.cli import main
from platoon_design.config import Config, load_config
from platoon_design.errors import ConfigError

SECRET = "TOPSECRET-CONTENT"


def _cli(*args, timeout=60):
    cmd = [sys.executable, "-m", "platoon_design.cli", *map(str, args)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


# ---------------------------------------------------------------------------- reading
def test_dev_zero_is_refused_without_reading(tmp_path):
    r = _cli("design", "--config", "/dev/zero", timeout=30)
    assert r.returncode == 2 and "unknown configuration format" in r.stderr
    link = tmp_path / "zero.toml"
    link.symlink_to("/dev/zero")
    with pytest.raises(ConfigError, match=r"zero.toml: the configuration is not a regular file"):
        load_config(link)


def test_files_over_the_cap_are_refused(tmp_path):
    from platoon_design.config.parsing import MAX_BYTES

    big = tmp_path / "big.toml"
    big.write_bytes(b"#" * (MAX_BYTES + 1))
    with pytest.raises(ConfigError, match=r"big.toml: the configuration is larger than 16 MiB"):
        load_config(big)


def test_a_huge_unknown_key_is_neither_echoed_nor_fed_to_difflib():
    name = "x" * 25_000_000
    with pytest.raises(ConfigError) as exc:
        Config.from_dict({"design": {name: 1}}, source="run.toml")
    msg = str(exc.value)
    assert len(msg) < 400 and msg.startswith("run.toml: unknown key 'design.xxx")
    assert len(exc.value.key) <= 80
    with pytest.raises(ConfigError) as exc:
        Config.from_dict({name: {}}, source="run.toml")
    assert len(str(exc.value)) < 400
    # short typos still get their suggestion
    with pytest.raises(ConfigError, match=r"\(did you mean 'xi'\?\)"):
        Config.from_dict({"design": {"xii": 1}})


def test_deep_nesting_is_a_config_error_naming_the_file(tmp_path, capsys):
    deep = tmp_path / "deep.json"
    deep.write_text('{"design": {"W": ' + "[" * 100_000 + "]" * 100_000 + "}}")
    assert main(["design", "--config", str(deep)]) == 2
    err = capsys.readouterr().err
    assert "deep.json: the configuration nests tables or lists too deeply" in err
    nested: list = []
    for _ in range(100_000):
        nested = [nested]
    with pytest.raises(ConfigError, match=r"x.toml: the configuration nests .* too deeply"):
        Config.from_dict({"design": {"W": nested}}, source="x.toml")


# ---------------------------------------------------------------------------- sizes and numbers
def test_huge_and_integral_float_sizes_are_typed_errors(tmp_path, capsys):
    """Issue 12.5 ({"topology": {"n": 1e300}}) and 16.8 (TOML n = 10.0): an integer is an
    int, as in the Python API (Topology.bidirectional(6.0) is a TypeError too)."""
    conf = tmp_path / "big.json"
    conf.write_text(json.dumps({"topology": {"n": 1e300}}))
    assert main(["design", "--config", str(conf)]) == 2
    err = capsys.readouterr().err
    assert "big.json: topology.n must be an integer >= 1, got float 1e+300" in err
    assert len(err) < 300 and "Traceback" not in err
    toml = tmp_path / "n.toml"
    toml.write_text("[topology]\nn = 10.0\n")
    with pytest.raises(ConfigError, match=r"topology.n must be an integer >= 1 \(write 10"):
        load_config(toml)
    with pytest.raises(TypeError):
        Topology.bidirectional(6.0)
    with pytest.raises(ConfigError, match=r"design.xi must be a finite real number"):
        Config.from_dict({"design": {"xi": 10**400}})


def test_a_hundred_million_followers_exit_2_without_traceback():
    r = _cli("design", "--n", 100_000_000)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "topology" in r.stderr and "GiB" in r.stderr


# ---------------------------------------------------------------------------- gains.file
@pytest.mark.parametrize(
    "content",
    [
        f"{SECRET} not json at all",
        json.dumps({"kp": SECRET, "kv": SECRET}),
        json.dumps({"command": "design", "result": {"K": [[SECRET, 1]]}}),
        json.dumps([SECRET] * 1000),
    ],
)
def test_gains_file_errors_do_not_echo_the_content(tmp_path, content):
    (tmp_path / "gd.json").write_text(content)
    cfg = Config.from_dict({"gains": {"file": "gd.json"}}, base_dir=str(tmp_path))
    with pytest.raises(ConfigError) as exc:
        cfg.gain_design()
    assert exc.value.key == "gains.file" and SECRET not in str(exc.value)
    assert "gd.json" in str(exc.value) and len(str(exc.value)) < 400


def test_gains_file_for_another_platoon_size_is_an_error(tmp_path):
    """Issue 16.3: 4-follower gains are not simulated on 6 followers; issue 20.4: without a
    [topology] the design's own topology is used."""
    gd = design_gains(Topology.bidirectional(4))
    (tmp_path / "gd4.json").write_text(json.dumps(gd.to_dict()))
    cfg = Config.from_dict({"gains": {"file": "gd4.json"}}, base_dir=str(tmp_path))
    assert cfg.topology() == Topology.bidirectional(4) and cfg.gains().kp == gd.kp
    bad = cfg.with_values({"topology.n": 6})
    with pytest.raises(
        ConfigError, match=r"design for N = 4 followers.*N = 6 \(topology.n\)"
    ) as exc:
        bad.gains()
    assert exc.value.key == "gains.file"
    ok = cfg.with_values({"topology.n": 4})
    assert ok.gains().kp == gd.kp


# ---------------------------------------------------------------------------- overrides
def test_excluded_keys():
    from platoon_design.config.overrides import excluded

    assert excluded("gains.file", "gd.json") == ("design", "gains.K")
    assert excluded("design.xi", 0.99) == ("gains",)
    assert excluded("attack.attacked_kv", 6.0) == ("attack.gain_offset",)
    assert excluded("topology.edges", [[0, 1]]) == ("topology.laplacian", "topology.r")
    assert excluded("attack.start_step", 0) == (
        "attack.count",
        "attack.intervals",
        "attack.length",
        "attack.offset",
        "attack.period",
    )
    assert excluded("trigger.scheme", "static") == (
        "trigger.mu0",
        "trigger.rho",
        "trigger.theta",
        "trigger.vartheta",
    )
    assert excluded("topology.n", 4) == () and excluded("simulation.steps", 9) == ()


def test_a_flag_overrides_its_key_and_clears_the_keys_it_excludes(tmp_path, paper_design):
    """Issue 16.2: trigger --config my.toml --gains design.json; mitigate --attacked-kv 6."""
    from platoon_design.cli import _config_from_args, build_parser

    (tmp_path / "design.json").write_text(json.dumps(paper_design.to_dict()))
    my = tmp_path / "my.toml"
    my.write_text("[design]\nxi = 0.99\n[attack]\ngain_offset = 1.0\n[limits]\ncomm_range = 3\n")
    argv = ["trigger", "--config", str(my), "--gains", str(tmp_path / "design.json")]
    cfg = _config_from_args(build_parser("trigger").parse_args(argv))
    assert not cfg.has("design") and cfg.gain_design().kp == paper_design.kp
    argv = ["mitigate", "--config", str(my), "--attacked-kv", "6"]
    cfg = _config_from_args(build_parser("mitigate").parse_args(argv))
    assert cfg.section("attack") == {"attacked_kv": 6.0} and cfg.get("design.xi") == 0.99
    both = ["mitigate", "--config", str(my), "--attacked-kv", "6", "--gain-offset", "1"]
    cfg = _config_from_args(build_parser("mitigate").parse_args(both))
    with pytest.raises(ConfigError, match=r"\[attack\]"):  # given together: still an error
        cfg.gain_attack()


def test_os_error_messages_name_the_file(tmp_path):
    missing = tmp_path / "missing.toml"
    with pytest.raises(ConfigError, match=r"missing.toml: cannot read the configuration"):
        load_config(missing)
    assert not os.path.exists(missing)
