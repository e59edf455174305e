"""Issue 20.4 acceptance: ``platoon-design codesign --config examples/configs/codesign_plf_lag.toml``
runs the whole co-design of a PLF platoon with 0.5 s actuator lag under attack and writes
JSON that ``CoDesign.from_dict`` reads back (re-checking the certificate with numpy).

The config's own size (8 followers, 2 candidates, attacked) is a run of minutes under load;
the test runs the same file with ``--n 3``, one candidate and ``attack.sequence = "none"``
(decay only: the growth bisection of the lag model is the slow part; what changes is stated
in the argv) and checks the rest of the config reached the design: the lag model, the PLF
topology, the objective. The gain is compared with ``design_gains`` called here directly;
the attacked route is tested in ``tests/codesign/test_codesign_directed.py``.
"""

from __future__ import annotations

import json
import pathlib
import warnings

import numpy as np
import pytest

from platoon_design import PlatoonModel, Topology, design_gains
from platoon_design.cli import main
from platoon_design.codesign import CoDesign, DirectedCoDesign
from platoon_design.errors import SerializationError

CONFIG = pathlib.Path(__file__).resolve().parents[2] / "examples/configs/codesign_plf_lag.toml"


def _table(text: str) -> dict:
    out = {}
    for line in text.splitlines():
        key, sep, value = line.partition(" | ")
        if sep:
            out[key.strip()] = value.strip()
    return out


def test_plf_lag_config_runs_the_codesign_and_reads_back(tmp_path, capsys):
    out = tmp_path / "plf_lag.json"
    argv = ["codesign", "--config", str(CONFIG), "--n", "3", "--codesign-steps", "60"]
    argv += ["--set", "codesign.candidates=1", "--set", 'attack.sequence="none"']
    argv += ["--output", str(out)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert main(argv) == 0, capsys.readouterr().err
    table = _table(capsys.readouterr().out)
    data = json.loads(out.read_text())
    assert data["config"]["model"]["kind"] == "lag" and data["config"]["topology"]["kind"] == "plf"
    back = CoDesign.from_dict(data["result"])  # dispatches to DirectedCoDesign, re-checks
    assert isinstance(back, DirectedCoDesign) and back.recheck["holds"]
    lag = PlatoonModel.actuator_lag(0.2, tau=0.5)
    plf = Topology.predecessor_leader_following(3)
    assert back.model == lag and back.topology == plf and back.objective == "max_sigma"
    assert back.attack is None and back.gamma is None  # attack.sequence = "none"
    np.testing.assert_array_equal(back.K, design_gains(plf, lag).K)
    assert back.sigma > 0 and 0 < back.alpha < 1
    assert table["sigma"] == f"{back.sigma:.6g}" and table["directed"] == "True"
    forged = json.loads(out.read_text())["result"]
    forged["sigma"] = forged["design"]["sigma"] = 4.0 * forged["sigma"]
    with pytest.raises(SerializationError):
        CoDesign.from_dict(forged)
