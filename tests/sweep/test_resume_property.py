"""Property (issue 12's acceptance): a sweep killed and resumed ends with the rows of an
uninterrupted run, or the resume is refused naming the key that differs.

Random grids (1-3 swept keys, 1-3 values each, 1-2 repeats), the keys given in another
random order on resume, a random kill point (the run stopped as it writes any byte of its
output, mid-line included, leaving its side file as a kill would) and a random edit of the
input file (``gains.file`` replaced by another design) between the runs. The task is the
cheapest there is: N = 3 for a few steps.
"""

from __future__ import annotations

import contextlib
import json
import pathlib
import tempfile
from unittest import mock

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from platoon_design import Topology, design_gains
from platoon_design.errors import ConfigError
from platoon_design.sweep import read_rows, run, store

DESIGNS = [
    json.dumps(design_gains(Topology.bidirectional(3), xi=xi).to_dict()) for xi in (0.99, 0.995)
]
POOL = {
    "simulation.spacing": [10.0, 15.0, 20.0, 25.0],
    "simulation.steps": [3, 4, 5, 6],
    "simulation.hold": ["predictor", "zoh"],
    "trigger.sigma": [0.0, 1e-3, 1e-2],
}


@st.composite
def sweeps(draw):
    keys = draw(st.lists(st.sampled_from(sorted(POOL)), min_size=1, max_size=3, unique=True))
    grid = {
        k: draw(st.lists(st.sampled_from(POOL[k]), min_size=1, max_size=3, unique=True))
        for k in keys
    }
    return {
        "grid": grid,
        "order": draw(st.permutations(keys)),
        "repeats": draw(st.integers(1, 2)),
        "cut": draw(st.floats(0.0, 1.0)),
        "edit": draw(st.booleans()),
    }


def _config(grid: dict, order, repeats: int) -> dict:
    return {
        "topology": {"n": 3},
        "gains": {"file": "gd.json"},
        "trigger": {"scheme": "static", "sigma": 1e-3},
        "simulation": {"steps": 4},
        "sweep": {
            "task": "simulate",
            "repeats": repeats,
            "parameters": {k: grid[k] for k in order},
        },
    }


class Killed(BaseException):
    """The run stopped here, as a kill would (not an ``Exception``: nothing handles it)."""


@contextlib.contextmanager
def killed_at(budget: int):
    """Runs inside stop once they have appended ``budget`` bytes (part of a batch included)."""
    real, left = store._Writer._append, [budget]

    def append(self, data):
        if len(data) > left[0]:
            real(self, data[: left[0]])
            raise Killed
        left[0] -= len(data)
        real(self, data)

    with mock.patch.object(store._Writer, "_append", append):
        yield


def _strip(rows):
    return {r["task_key"]: {k: v for k, v in r.items() if k != "elapsed_s"} for r in rows}


def _run(folder: pathlib.Path, cfg: dict, name: str):
    conf = folder / f"{name}.json"
    conf.write_text(json.dumps(cfg))
    return run(
        conf,
        output=folder / "rows.jsonl" if name != "ref" else folder / "ref.jsonl",
        workers=1,
        progress=False,
    )


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(sweeps())
def test_resume_equals_an_uninterrupted_run_or_is_refused(case):
    with tempfile.TemporaryDirectory() as d:
        folder = pathlib.Path(d)
        (folder / "gd.json").write_text(DESIGNS[0])
        first = _config(case["grid"], list(case["grid"]), case["repeats"])
        full = run(first, output=folder / "full.jsonl", workers=1, progress=False)
        size = pathlib.Path(full.output).stat().st_size
        with contextlib.suppress(Killed), killed_at(int(case["cut"] * size)):
            _run(folder, first, "first")  # killed at this byte
        out = folder / "rows.jsonl"
        cut = out.read_bytes()
        kept = cut.count(b"\n")  # complete rows left
        if case["edit"]:
            (folder / "gd.json").write_text(DESIGNS[1])
        second = _config(case["grid"], case["order"], case["repeats"])
        try:
            res = _run(folder, second, "second")
        except ConfigError as exc:
            assert case["edit"] and kept > 0, exc  # refused only when rows no longer fit
            assert exc.key == "gains.file" and "gains.file" in str(exc)
            assert out.read_bytes() == cut  # nothing written, nothing deleted
            return
        assert not (case["edit"] and kept > 0), "rows of the old design were resumed"
        assert res.skipped == kept
        _run(folder, second, "ref")  # uninterrupted, with the file as it is now
        assert _strip(read_rows(out)) == _strip(read_rows(folder / "ref.jsonl"))
