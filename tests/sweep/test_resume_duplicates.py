"""A sweep output holding one task twice is refused on resume, and left as it was.

Each task's row is written once (the resume skips the tasks whose keys are in the file); a
file with a key twice was edited or merged by hand, and resuming it would leave a sweep
with more rows than tasks (found by ``tools/mutate.py``: without the check, the duplicated
row is silently counted once and the file keeps both).
"""

from __future__ import annotations

import pytest

from platoon_design.sweep import read_rows, run

K = [0.3, 1.4]  # a bare gain on N = 3 for a few steps: milliseconds per task


def _cfg() -> dict:
    return {
        "topology": {"n": 3},
        "gains": {"K": K},
        "simulation": {"steps": 6},
        "sweep": {"task": "simulate", "parameters": {"simulation.spacing": [15, 20, 25]}},
    }


@pytest.mark.parametrize("where", ["appended", "kept-prefix"])
def test_a_task_twice_in_the_file_is_refused(tmp_path, where):
    out = tmp_path / "rows.jsonl"
    run(_cfg(), output=out, workers=1, progress=False)
    lines = out.read_bytes().splitlines(keepends=True)
    assert len(lines) == len(read_rows(out)) == 3
    # a full file with its first row again, or a killed run's prefix with a row twice
    out.write_bytes(b"".join(lines + lines[:1] if where == "appended" else lines[:2] + lines[1:2]))
    before = out.read_bytes()
    key = read_rows(out)[-1]["task_key"]
    with pytest.raises(ValueError, match=f"holds task {key} twice"):
        run(_cfg(), output=out, workers=1, progress=False)
    assert out.read_bytes() == before  # nothing appended, nothing dropped


def test_an_uninterrupted_resume_of_a_clean_prefix_adds_each_task_once(tmp_path):
    out = tmp_path / "rows.jsonl"
    run(_cfg(), output=out, workers=1, progress=False)
    lines = out.read_bytes().splitlines(keepends=True)
    out.write_bytes(b"".join(lines[:1]))
    run(_cfg(), output=out, workers=1, progress=False)
    keys = [r["task_key"] for r in read_rows(out)]
    assert len(keys) == 3 and len(set(keys)) == 3
