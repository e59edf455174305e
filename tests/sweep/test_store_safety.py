"""Nothing lost in the sweep store (issue 24.1 and the file handling of 24.4).

The sweep changes or deletes a byte only when its side file proves that the sweep wrote it:
a stale side file next to a user's file is refused by name (the file left as it is), a
``--restart`` deletes only an output its side file vouches for byte by byte, the side
file's temporary file and the lock file never overwrite or delete a user's file, and paths
that are not regular files are refused before they are opened (never blocking on a FIFO).
"""

from __future__ import annotations

import json
import os
import pathlib
import shutil

import pytest
from conftest import unblocker

from platoon_design.cli import main
from platoon_design.errors import ConfigError
from platoon_design.sweep import read_rows, run

K = [0.3, 1.4]  # a bare gain on N = 3 for a few steps: milliseconds per task


def _cfg(spacings=(15, 20, 25), steps: int = 4) -> dict:
    return {
        "topology": {"n": 3},
        "gains": {"K": K},
        "simulation": {"steps": steps},
        "sweep": {"task": "simulate", "parameters": {"simulation.spacing": list(spacings)}},
    }


def _stale_side_file(tmp_path: pathlib.Path, out: pathlib.Path, cfg: dict) -> None:
    """Leave the side file of an earlier, finished sweep next to ``out`` (no output)."""
    earlier = tmp_path / "earlier" / out.name
    earlier.parent.mkdir()
    run(cfg, output=earlier, workers=1, progress=False)
    shutil.copy(f"{earlier}.meta.json", f"{out}.meta.json")


def _files(folder: pathlib.Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


@pytest.mark.parametrize(
    "content",
    [
        b'{"mine": 1}',  # the case: one line of the user's own, no trailing newline
        b"my notes",
        b'{"task_key": "not a row of any sweep"',
        b"not JSON at all\n",  # a damaged last line, newline included
    ],
)
def test_a_stale_side_file_does_not_make_a_users_file_a_torn_row(tmp_path, content):
    out = tmp_path / "results.json"
    _stale_side_file(tmp_path, out, _cfg())
    out.write_bytes(content)
    meta = pathlib.Path(f"{out}.meta.json").read_bytes()
    with pytest.raises(ConfigError, match=r"results\.json: it ends with an incomplete or dam"):
        run(_cfg(), output=out, workers=1, progress=False)
    assert out.read_bytes() == content  # not truncated, no row appended
    assert pathlib.Path(f"{out}.meta.json").read_bytes() == meta
    argv = ["sweep", "--set", f"gains.K={K}", "--set", "topology.n=3", "--set"]
    argv += ["simulation.steps=4", "--grid", "simulation.spacing=15,20,25", "--workers", "1"]
    assert main([*argv, "--output", str(out), "--no-progress"]) == 2  # the CLI: exit 2
    assert out.read_bytes() == content


def test_restart_deletes_only_what_the_side_file_vouches_for(tmp_path):
    out = tmp_path / "results.jsonl"
    _stale_side_file(tmp_path, out, _cfg())
    user = b'{"task_key": "mine", "note": "a line of my own"}\n'
    out.write_bytes(user)
    with pytest.raises(ConfigError, match=r"refusing to delete .*results\.jsonl: .*does not prove"):
        run(_cfg(), output=out, workers=1, progress=False, restart=True)
    assert out.read_bytes() == user
    # rows of this very sweep, edited by hand: not the bytes the side file vouches for
    run(_cfg(), output=tmp_path / "own.jsonl", workers=1, progress=False)
    own = tmp_path / "own.jsonl"
    edited = own.read_bytes().replace(b'"status":"ok"', b'"status":"OK"', 1)
    own.write_bytes(edited)
    with pytest.raises(ConfigError, match=r"refusing to delete"):
        run(_cfg(), output=own, workers=1, progress=False, restart=True)
    assert own.read_bytes() == edited
    # the sweep's own output, killed part way or finished, is deleted and rewritten
    fresh = tmp_path / "fresh.jsonl"
    run(_cfg(), output=fresh, workers=1, progress=False)
    res = run(_cfg(), output=fresh, workers=1, progress=False, restart=True)
    assert (res.skipped, res.computed) == (0, 3) and len(read_rows(fresh)) == 3


def test_the_side_file_never_overwrites_a_users_temporary_file(tmp_path):
    out = tmp_path / "rows.jsonl"
    tmp = pathlib.Path(f"{out}.meta.json.tmp")
    tmp.write_bytes(b"my draft")
    run(_cfg(), output=out, workers=1, progress=False)
    assert tmp.read_bytes() == b"my draft"
    assert sorted(_files(tmp_path)) == ["rows.jsonl", "rows.jsonl.meta.json", tmp.name]


def test_a_users_file_named_like_the_lock_is_kept(tmp_path):
    out = tmp_path / "rows.jsonl"
    lock = pathlib.Path(f"{out}.lock")
    lock.write_bytes(b"do not delete")
    with pytest.raises(ConfigError, match=r"rows\.jsonl\.lock: not a lock file of a sweep"):
        run(_cfg(), output=out, workers=1, progress=False)
    assert lock.read_bytes() == b"do not delete" and not out.exists()
    lock.write_bytes(b"")  # an empty file (a lock left by a killed run) is a lock
    assert run(_cfg(), output=out, workers=1, progress=False).computed == 3
    assert not lock.exists()


def test_the_side_file_records_the_rows_it_vouches_for(tmp_path):
    """The side file's identity of the rows is their size and SHA-256 (computed here)."""
    import hashlib

    out = tmp_path / "rows.jsonl"
    run(_cfg(), output=out, workers=1, progress=False)
    rows = json.loads(pathlib.Path(f"{out}.meta.json").read_text())["rows"]
    data = out.read_bytes()
    assert rows == {
        "size": len(data),
        "sha256": hashlib.sha256(data).hexdigest(),
        "pending": None,
    }


# ---------------------------------------------------------------------------- FIFOs


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
@pytest.mark.parametrize(
    ("name", "role"),
    [
        ("rows.jsonl", "output"),
        ("rows.jsonl.meta.json", "side file"),
        ("rows.jsonl.lock", "lock file"),
    ],
)
def test_a_fifo_among_the_outputs_is_refused_without_opening_it(tmp_path, name, role):
    fifo = tmp_path / name
    os.mkfifo(fifo)
    with unblocker(fifo) as fired:
        with pytest.raises(ConfigError, match=f"{name}: the {role} is not a regular file") as e:
            run(_cfg(), output=tmp_path / "rows.jsonl", workers=1, progress=False)
        if name == "rows.jsonl":
            with pytest.raises(ConfigError, match="is not a regular file"):
                read_rows(fifo)
    assert not fired, "the sweep blocked opening the FIFO"
    assert e.value.key == "output" and fifo.is_fifo()  # left as it was
    assert sorted(_files(tmp_path)) == []


def test_a_directory_as_output_is_refused(tmp_path):
    out = tmp_path / "rows.jsonl"
    out.mkdir()
    with pytest.raises(ConfigError, match=r"rows\.jsonl: the output is not a regular file"):
        run(_cfg(), output=out, workers=1, progress=False, restart=True)
    assert out.is_dir()
