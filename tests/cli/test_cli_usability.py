"""What a new user trips over on the command line (issue 16.1, 16.8; 12.3, 12.5, 12.6 CLI).

Flags come from the config schema (one type, one choice list, one default); a misspelt flag
gets a suggestion; ``sweep --help`` shows readable placeholders; ``--help`` builds without
the toolbox's configuration layer; user input never ends in a traceback.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from platoon_design.cli import _COMMANDS, _GROUPS, main

K = "[0.3, 1.4]"


def _cli(*args, timeout=120):
    cmd = [sys.executable, "-m", "platoon_design.cli", *map(str, args)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


def test_misspelt_flag_gets_a_suggestion(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["design", "--metod", "lmi"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "usage: platoon-design design" in err  # the subcommand's usage, not the top's
    assert "unrecognized arguments: --metod lmi (did you mean --method?)" in err


def test_sweep_help_has_readable_placeholders(capsys):
    with pytest.raises(SystemExit):
        main(["sweep", "--help"])
    text = capsys.readouterr().out
    assert "CFG:" not in text and "--samples N" in text and "--sweep-seed SEED" in text
    assert "--allow-output-outside" in text


def test_flags_follow_the_schema_and_the_api():
    """Choices are the API's constants, types the schema's, defaults read from the API."""
    import inspect

    from platoon_design import design_gains, simulate
    from platoon_design.config import SCHEMA
    from platoon_design.gains.synthesis import METHODS
    from platoon_design.simulation.engine import HOLDS

    flags = {flag: (key, kw) for rows in _GROUPS.values() for flag, key, kw in rows}
    assert flags["--method"][1]["choices"] == METHODS == SCHEMA["design"]["method"].choices
    assert flags["--hold"][1]["choices"] == HOLDS
    assert flags["--n"][1]["type"] is int and flags["--sigma"][1]["type"] is float
    method = inspect.signature(design_gains).parameters["method"].default
    steps = inspect.signature(simulate).parameters["steps"].default
    assert f"[{method}] (design.method)" in flags["--method"][1]["help"]
    assert f"[{steps}] (simulation.steps)" in flags["--steps"][1]["help"]
    for group in _COMMANDS["simulate"]["groups"]:
        for flag, key, _ in _GROUPS[group]:
            section, name = key.split(".")
            assert name in SCHEMA[section], flag


def test_top_level_help_does_not_load_the_configuration_layer(loaded_after):
    """16.1: ``platoon-design --help`` builds its parser without the config schema (and
    therefore without the API modules the schema imports); timings: benchmarks/bench_cli.py."""
    code = "from platoon_design import cli\ncli.main(['--help'])"
    assert loaded_after(code, ["platoon_design.config", "platoon_design.sweep"]) == [False] * 2


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["design", "--config", "/dev/zero"], "unknown configuration format"),
        (["design", "--set", "topology.n=1e300"], "topology.n must be an integer >= 1"),
        (["design", "--set", "topology.n=10.0"], "(write 10, not 10.0)"),
        (
            [
                "sweep",
                "--set",
                f"gains.K={K}",
                "--grid",
                "simulation.steps=3",
                "--set",
                "sweep.mode=random",
                "--set",
                "sweep.samples=100000000",
                "--grid",
                "topology.n=3",
            ],
            "sweep.samples x sweep.repeats gives 1e+08 tasks",
        ),
    ],
)
def test_user_input_exits_2_with_a_message(argv, fragment, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    r = _cli(*argv, "--output", "rows.jsonl") if argv[0] == "sweep" else _cli(*argv, timeout=30)
    assert r.returncode == 2, r.stderr
    assert fragment in r.stderr and "Traceback" not in r.stderr


def test_restart_through_the_cli_keeps_foreign_files(tmp_path, capsys):
    notes = tmp_path / "notes.jsonl"
    notes.write_text(json.dumps({"mine": True}) + "\n")
    argv = [
        "sweep",
        "--set",
        f"gains.K={K}",
        "--set",
        "topology.n=3",
        "--grid",
        "simulation.steps=3,4",
        "--output",
        str(notes),
        "--restart",
        "--workers",
        "1",
    ]
    assert main(argv) == 2  # a refused output is a ConfigError (usage), exit 2
    assert "refusing to delete" in capsys.readouterr().err
    assert json.loads(notes.read_text()) == {"mine": True}


def test_command_parser_imports_only_what_the_command_runs():
    """A command's parser builds its own flag groups only (issue 16.1): ``design`` does not
    import the SUMO front end to show the ``[sumo]`` defaults, and its help is the same as
    when every group is built."""
    code = (
        "import sys\n"
        "from platoon_design import _cli_parser, cli\n"
        "p = cli.build_parser('design')\n"
        "print('platoon_design.sumo' in sys.modules)\n"
        "sub = next(a for a in p._actions if a.__class__.__name__ == '_SubParsersAction')\n"
        "h = sub.choices['design'].format_help()\n"
        "orig = _cli_parser._groups\n"
        "_cli_parser._groups = lambda names=None, **kw: orig(**kw)\n"
        "p = cli.build_parser('design')\n"
        "sub = next(a for a in p._actions if a.__class__.__name__ == '_SubParsersAction')\n"
        "print(sub.choices['design'].format_help() == h)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.split()
    assert out == ["False", "True"]


@pytest.mark.parametrize("command", ["design", "trigger", "simulate", "mitigate", "sweep"])
def test_command_help_loads_no_solver(command, loaded_after):
    """16.1: a command's ``--help`` reads the API defaults from the source (``ast``), so it
    imports neither cvxpy nor scipy.linalg (timings: benchmarks/bench_cli.py)."""
    code = f"from platoon_design import cli\ncli.main([{command!r}, '--help'])"
    assert loaded_after(code, ["cvxpy", "scipy.linalg"]) == [False, False]


def test_help_defaults_read_from_source_equal_the_signatures():
    """The ``ast`` reading of every API default shown in help equals ``inspect.signature``
    of the imported object (a second method), value and type."""
    import importlib
    import inspect

    from platoon_design import _cli_help, _cli_parser

    read = 0
    for key, (module, name, param) in _cli_help._API_DEFAULTS.items():
        fn = getattr(importlib.import_module(module), name)
        expected = inspect.signature(fn).parameters[param].default
        got = _cli_parser._literal_default(module, name, param, depth=0)
        if got is _cli_parser._MISSING:
            continue
        read += 1
        assert got == expected and type(got) is type(expected), key
    assert read == len(_cli_help._API_DEFAULTS)  # every default is a literal today
