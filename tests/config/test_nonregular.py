"""Paths that are not regular files are refused before they are opened (issue 24.4).

A FIFO given as ``--config`` or ``gains.file`` used to block forever: the file was opened
before the regular-file check. Now ``os.stat`` comes first and the open does not block
(``O_NONBLOCK``); the error is a :class:`ConfigError` naming the argument.
"""

from __future__ import annotations

import json
import os

import pytest
from conftest import unblocker

from platoon_design.cli import main
from platoon_design.config import Config, load_config
from platoon_design.errors import ConfigError
from platoon_design.sweep import plan

pytestmark = pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")


def test_a_fifo_as_config_is_refused_without_blocking(tmp_path, capsys):
    fifo = tmp_path / "run.toml"
    os.mkfifo(fifo)
    with unblocker(fifo) as fired:
        with pytest.raises(ConfigError, match=r"run\.toml: the configuration is not a regular"):
            load_config(fifo)
        assert main(["design", "--config", str(fifo)]) == 2
    assert not fired, "load_config blocked opening the FIFO"
    assert "run.toml: the configuration is not a regular file" in capsys.readouterr().err


def test_a_fifo_as_gains_file_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "gd.json"
    os.mkfifo(fifo)
    cfg = Config.from_dict({"gains": {"file": "gd.json"}}, source="s.toml", base_dir=str(tmp_path))
    sweep = {"topology": {"n": 3}, "gains": {"file": "gd.json"}}
    sweep["sweep"] = {"task": "simulate", "parameters": {"simulation.steps": [3]}}
    conf = tmp_path / "sweep.json"
    conf.write_text(json.dumps(sweep))
    with unblocker(fifo) as fired:
        with pytest.raises(ConfigError, match=r"gains\.file .*gd\.json.* not a regular file") as e:
            cfg.gain_design()
        assert e.value.key == "gains.file"
        with pytest.raises(ConfigError, match=r"gains\.file .*gd\.json.* not a regular file") as e:
            plan(conf)  # the sweep's identity reads the file's content: refused first
        assert e.value.key == "gains.file"
    assert not fired, "reading gains.file blocked opening the FIFO"
