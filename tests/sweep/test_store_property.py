"""Property (issue 24.1's acceptance): a sweep never changes a byte of a file it did not write,
and still recovers a torn row of its own output.

Random files are left where a sweep writes: the output (absent, empty, a user's bytes with or
without a trailing newline, rows of another sweep cut at any byte, or the sweep's own output
killed at any byte), its side file (absent, the genuine one of a killed run, a stale one of a
finished run of this or another sweep, one of an older format, a user's file), a user's file
named like the lock file or the side file's former temporary file, and ``restart`` or not.
Every file the sweep did not write is compared byte for byte before and after; a refusal is
a :class:`ConfigError` naming the file; a run that is not refused ends with the rows of an
uninterrupted run; a killed output with its genuine side file always resumes.
"""

from __future__ import annotations

import contextlib
import functools
import json
import pathlib
import tempfile

from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from test_resume_property import Killed, killed_at  # the one kill simulation

from platoon_design.errors import ConfigError
from platoon_design.sweep import read_rows, run

K = [0.3, 1.4]  # a bare gain on N = 3 for a few steps: milliseconds per task


def _cfg(steps: int) -> dict:
    return {
        "topology": {"n": 3},
        "gains": {"K": K},
        "simulation": {"steps": steps},
        "sweep": {"task": "simulate", "parameters": {"simulation.spacing": [15, 20, 25]}},
    }


CFG, OTHER = _cfg(4), _cfg(5)


def _strip(rows):
    return sorted(
        json.dumps({k: v for k, v in r.items() if k != "elapsed_s"}, sort_keys=True) for r in rows
    )


@functools.lru_cache(maxsize=1)
def _pool() -> dict:
    """Outputs and side files of finished runs (computed once)."""
    out = {}
    with tempfile.TemporaryDirectory() as d:
        for name, cfg in (("ref", CFG), ("other", OTHER)):
            path = pathlib.Path(d) / f"{name}.jsonl"
            run(cfg, output=path, workers=1, progress=False)
            out[name] = path.read_bytes()
            out[f"{name}_meta"] = pathlib.Path(f"{path}.meta.json").read_bytes()
            if name == "ref":
                out["ref_rows"] = _strip(read_rows(path))
    legacy = json.loads(out["ref_meta"])
    legacy.pop("rows", None)  # a side file of the previous release: no identity of the rows
    out["legacy_meta"] = json.dumps(legacy).encode()
    return out


_PIECES = [b'{"mine": 1}', b"not json", b'{"task_key": "x"}', b"[1, 2]", b'{"task_key":"', b""]


@st.composite
def scenarios(draw):
    kinds = ["absent", "empty", "user", "user", "foreign", "foreign", "own_killed", "own_killed"]
    kind = draw(st.sampled_from(kinds))
    metas = ["absent", "stale", "stale_other", "legacy", "user"]
    if kind == "own_killed":
        metas = ["genuine", "genuine", "stale", "legacy", "absent"]
    case = {
        "kind": kind,
        "meta": draw(st.sampled_from(metas)),
        "cut": draw(st.floats(0.0, 1.0)),
        "lock": draw(st.sampled_from([False, False, False, True])),
        "tmp": draw(st.sampled_from([False, True])),
        "restart": draw(st.booleans()),
    }
    if kind == "user":
        lines = draw(st.lists(st.sampled_from(_PIECES), min_size=1, max_size=3))
        text = b"\n".join(lines) + draw(st.sampled_from([b"", b"\n"]))
        text = draw(st.one_of(st.just(text), st.binary(min_size=1, max_size=60)))
        if not text.strip():
            text += b"x"  # a user's file holds something
        case["user"] = text
    return case


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios())
def test_no_byte_of_a_file_the_sweep_did_not_write_changes(case):
    pool = _pool()
    with tempfile.TemporaryDirectory() as d:
        folder = pathlib.Path(d)
        out = folder / "rows.jsonl"
        meta = pathlib.Path(f"{out}.meta.json")
        theirs: dict[pathlib.Path, bytes] = {}  # files the sweep did not write
        own_prefix = None
        if case["kind"] == "empty":
            out.write_bytes(b"")
        elif case["kind"] == "user":
            theirs[out] = case["user"]
        elif case["kind"] == "foreign":
            data = pool["other"][: int(case["cut"] * len(pool["other"]))]
            out.write_bytes(data)
            if data and not (case["meta"] == "stale_other" and data == pool["other"]):
                theirs[out] = data  # (the other sweep's whole output is the toolbox's)
        elif case["kind"] == "own_killed":
            with contextlib.suppress(Killed), killed_at(int(case["cut"] * len(pool["ref"]))):
                run(CFG, output=out, workers=1, progress=False)
            data = out.read_bytes()
            own_prefix = data[: data.rfind(b"\n") + 1]  # the complete rows
        if case["meta"] == "absent":
            meta.unlink(missing_ok=True)
        elif case["meta"] == "user":
            theirs[meta] = b'{"my": "settings"}'
        elif case["meta"] != "genuine":
            key = {"stale": "ref_meta", "stale_other": "other_meta", "legacy": "legacy_meta"}
            meta.write_bytes(pool[key[case["meta"]]])
        if case["lock"]:
            theirs[pathlib.Path(f"{out}.lock")] = b"my lock notes"
        if case["tmp"]:
            theirs[pathlib.Path(f"{meta}.tmp")] = b"my draft"
        for path, data in theirs.items():
            path.write_bytes(data)
        before = out.read_bytes() if out.exists() else None

        try:
            run(CFG, output=out, workers=1, progress=False, restart=case["restart"])
        except ConfigError as exc:
            refused = exc
            assert "rows.jsonl" in str(exc)  # names the file (output, side file or lock)
        else:
            refused = None

        event(f"{case['kind']} / {case['meta']}: {'refused' if refused else 'ran'}")
        for path, data in theirs.items():
            assert path.exists() and path.read_bytes() == data, path.name
        assert not list(folder.glob(".*.tmp")), "a temporary file was left behind"
        if refused is not None:
            assert (out.read_bytes() if out.exists() else None) == before
        else:
            assert out not in theirs, "a user's output was written into"
            assert _strip(read_rows(out)) == pool["ref_rows"]
            if own_prefix is not None and not case["restart"]:
                assert out.read_bytes().startswith(own_prefix)  # complete rows kept as they were
        if case["kind"] == "own_killed" and case["meta"] == "genuine" and not case["lock"]:
            assert refused is None, f"a killed run's own output was not resumed: {refused}"
        if case["kind"] in ("absent", "empty") and case["meta"] != "user" and not case["lock"]:
            assert refused is None, refused
