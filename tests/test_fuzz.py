"""Every public entry point, fed hostile values, answers with a typed error or a valid result.

The fuzz itself runs in a subprocess (``tests/fuzz_api.py``) whose address space is capped,
so that an allocation of terabytes is a ``MemoryError`` there instead of a swapped machine.
"""

from __future__ import annotations

import json
import pathlib
import subprocess
import sys

import fuzz_api
import numpy as np
import pytest

HERE = pathlib.Path(__file__).parent


def test_every_public_entry_point_is_covered():
    import platoon_design as pd

    covered = {name.split(".")[0] for name, _, _ in fuzz_api.cases(fuzz_api.fixtures())}
    callables = {
        n
        for n in pd.__all__
        if callable(getattr(pd, n))
        and not isinstance(getattr(pd, n), type(Exception))
        and not (isinstance(getattr(pd, n), type) and issubclass(getattr(pd, n), BaseException))
    }
    # Result containers are built by the toolbox, not by users; they are fuzzed via from_dict.
    results = {
        n
        for n in callables
        if n.endswith(
            (
                "Result",
                "Design",
                "Verdict",
                "Region",
                "Stats",
                "Bound",
                "Stability",
                "Test",
                "Certificate",
            )
        )
    }
    assert callables - results - covered == set()


def test_public_api_fuzz(tmp_path):
    report = tmp_path / "fuzz.json"
    proc = subprocess.run(
        [sys.executable, str(HERE / "fuzz_api.py"), "--report", str(report)],
        capture_output=True,
        text=True,
        timeout=1800,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    data = json.loads(report.read_text())
    lines = [
        f"{r['entry']}({r['arg']}={r['value']}): {r['problem']} — {r['error']}"
        for r in data["failures"]
    ]
    assert not lines, "\n".join(lines)
    assert data["peak_rss_gib"] < 2.5
    assert max(r["seconds"] for r in data["rows"]) < 30


# The harness itself must be able to fail.
def _sloppy(count):
    return np.zeros(count)


def _careful(count):
    if (
        isinstance(count, bool)
        or not isinstance(count, (int, np.integer))
        or not 0 < count <= 10**6
    ):
        raise ValueError(f"count must be an integer in [1, 10**6], got {count!r}")
    return np.zeros(count)


@pytest.mark.parametrize(("fn", "expect_failures"), [(_sloppy, True), (_careful, False)])
def test_harness_tells_sloppy_from_careful(fn, expect_failures):
    rows = fuzz_api.probe("f", fn, {"count": 3}, seconds=5)
    problems = [r for r in rows if r["problem"]]
    assert bool(problems) is expect_failures
    if expect_failures:
        kinds = {r["problem"] for r in problems}
        assert any("does not name" in k for k in kinds)  # "x" → numpy's TypeError
        assert any("memory" in k or "untyped" in k for k in kinds)  # 10**12 zeros


def test_judge_rules():
    assert fuzz_api.judge("f", "n", float("nan"), None) == "accepted NaN"
    assert fuzz_api.judge("f", "n", float("inf"), None) == "accepted an infinite value"
    assert fuzz_api.judge("search_topologies", "time_limit", float("inf"), None) is None
    assert "untyped" in fuzz_api.judge("f", "n", 1, ZeroDivisionError("boom"))
    assert fuzz_api.judge("f", "n", 1, ValueError("n must be positive")) is None
    assert "does not name" in fuzz_api.judge("f", "n", 1, ValueError("bad value"))


def test_a_one_letter_argument_is_named_as_a_word():
    err = ValueError("'str' object cannot be interpreted as an integer")
    assert "does not name" in fuzz_api.judge("f", "n", "x", err)
    assert fuzz_api.judge("f", "n", -1, ValueError("n must be >= 1, got -1")) is None
