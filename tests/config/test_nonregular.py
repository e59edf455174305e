"""Paths that are not regular files are refused before they are opened (issue 24.4).

A FIFO given as ``--config`` or ``gains.file`` used to block forever: the file was opened
before the regular-file check. Now ``os.stat`` comes first and the open does not block
(``O_NONBLOCK``); the error is a :class:`ConfigError` naming the argument.
"""

from __future__ import annotations

import contextlib
import json
import os
import pathlib
import threading
import time

import pytest

from platoon_design.cli import main
from platoon_design.config import Config, load_config
from platoon_design.errors import ConfigError
from platoon_design.sweep import plan

pytestmark = pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")


@contextlib.contextmanager
def _unblocker(fifo: pathlib.Path, after: float = 2.0):
    """Open the other end of ``fifo`` should anything block on it for ``after`` s (so a
    regression fails instead of hanging); the list yielded says whether it had to."""
    stop, fired = threading.Event(), []

    def loop():
        if stop.wait(after):
            return
        while not stop.is_set():
            for flags in (os.O_RDONLY | os.O_NONBLOCK, os.O_WRONLY | os.O_NONBLOCK):
                try:
                    fd = os.open(fifo, flags)
                except OSError:
                    continue
                fired.append(flags)
                time.sleep(0.05)
                os.close(fd)
            time.sleep(0.05)

    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    try:
        yield fired
    finally:
        stop.set()
        thread.join()


def test_a_fifo_as_config_is_refused_without_blocking(tmp_path, capsys):
    fifo = tmp_path / "run.toml"
    os.mkfifo(fifo)
    with _unblocker(fifo) as fired:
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
    with _unblocker(fifo) as fired:
        with pytest.raises(ConfigError, match=r"gains\.file .*gd\.json.* not a regular file") as e:
            cfg.gain_design()
        assert e.value.key == "gains.file"
        with pytest.raises(ConfigError, match=r"gains\.file .*gd\.json.* not a regular file") as e:
            plan(conf)  # the sweep's identity reads the file's content: refused first
        assert e.value.key == "gains.file"
    assert not fired, "reading gains.file blocked opening the FIFO"
