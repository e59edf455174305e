"""A resume follows the content of an input file, not its name (issue 24.3).

Renaming ``gains.file`` (the same bytes under another name) used to refuse the resume: the
name was part of each task's key. Now the key leaves the names out (the content is in the
row's ``inputs``), a swept file's seed is derived from its digest, and two names of one file
in a grid are refused as the same task.
"""

from __future__ import annotations

import hashlib
import json
import pathlib

import pytest

from platoon_design import Topology, design_gains
from platoon_design.errors import ConfigError
from platoon_design.sweep import identity, plan, read_rows, run

DESIGNS = [
    json.dumps(design_gains(Topology.bidirectional(3), xi=xi).to_dict()) for xi in (0.99, 0.995)
]


def _cfg(folder: pathlib.Path, gains, **sweep) -> pathlib.Path:
    params = {"simulation.spacing": [15, 20]}
    cfg = {"topology": {"n": 3}, "simulation": {"steps": 4}}
    if isinstance(gains, list):
        params["gains.file"] = gains
    else:
        cfg["gains"] = {"file": gains}
    cfg["sweep"] = {"task": "simulate", "parameters": params, **sweep}
    conf = folder / "sweep.json"
    conf.write_text(json.dumps(cfg))
    return conf


def _strip(rows):
    drop = ("elapsed_s", "params", "gains.file", "task_key")
    return sorted(
        json.dumps({k: v for k, v in r.items() if k not in drop}, sort_keys=True) for r in rows
    )


def test_renaming_gains_file_resumes(tmp_path):
    (tmp_path / "gd.json").write_text(DESIGNS[0])
    out = tmp_path / "rows.jsonl"
    run(_cfg(tmp_path, "gd.json"), output=out, workers=1, progress=False)
    lines = out.read_bytes().splitlines(keepends=True)
    out.write_bytes(lines[0])  # one row kept
    (tmp_path / "gd.json").rename(tmp_path / "renamed.json")
    res = run(_cfg(tmp_path, "renamed.json"), output=out, workers=1, progress=False)
    assert (res.skipped, res.computed) == (1, 1)
    assert out.read_bytes().startswith(lines[0])
    again = run(_cfg(tmp_path, "renamed.json"), output=out, workers=1, progress=False)
    assert (again.skipped, again.computed) == (2, 0)
    # the rows equal an uninterrupted run under the new name (but for the name itself)
    ref = tmp_path / "ref.jsonl"
    run(_cfg(tmp_path, "renamed.json"), output=ref, workers=1, progress=False)
    assert _strip(read_rows(out)) == _strip(read_rows(ref))
    # another content under the old name is still refused, naming gains.file
    (tmp_path / "renamed.json").write_text(DESIGNS[1])
    with pytest.raises(ConfigError, match=r"the content of gains\.file changed") as exc:
        run(_cfg(tmp_path, "renamed.json"), output=out, workers=1, progress=False)
    assert exc.value.key == "gains.file"


def test_renaming_a_swept_gains_file_resumes(tmp_path):
    for k, text in enumerate(DESIGNS):
        (tmp_path / f"d{k}.json").write_text(text)
    out = tmp_path / "rows.jsonl"
    first = plan(_cfg(tmp_path, ["d0.json", "d1.json"]))
    run(_cfg(tmp_path, ["d0.json", "d1.json"]), output=out, workers=1, progress=False)
    (tmp_path / "d1.json").rename(tmp_path / "other.json")
    conf = _cfg(tmp_path, ["d0.json", "other.json"])
    assert {t.key: t.seed for t in plan(conf).tasks} == {t.key: t.seed for t in first.tasks}
    res = run(conf, output=out, workers=1, progress=False)
    assert (res.skipped, res.computed) == (4, 0)
    # the seed of a swept file is derived from its digest (computed here), not its name
    sha = hashlib.sha256(DESIGNS[1].encode()).hexdigest()
    from platoon_design.sweep import derive_seed

    task = next(t for t in plan(conf).tasks if t.values["gains.file"] == "other.json")
    point = {**task.values, "gains.file": f"sha256:{sha}"}
    assert task.seed == derive_seed(0, point, task.repeat)
    assert task.inputs == {"gains.file": sha}


def test_two_names_of_one_file_in_a_grid_are_the_same_task(tmp_path):
    (tmp_path / "a.json").write_text(DESIGNS[0])
    (tmp_path / "b.json").write_text(DESIGNS[0])
    with pytest.raises(ConfigError, match=r"are the same task: .*names of files") as exc:
        plan(_cfg(tmp_path, ["a.json", "b.json"]))
    assert exc.value.key == "sweep.parameters"


def test_rows_keyed_by_the_old_rule_still_resume(tmp_path):
    """Rows written when the key included the file's name (the previous release) resume."""
    (tmp_path / "gd.json").write_text(DESIGNS[0])
    out = tmp_path / "rows.jsonl"
    conf = _cfg(tmp_path, "gd.json")
    run(conf, output=out, workers=1, progress=False)
    rows = read_rows(out)
    for r in rows:  # the old key: a digest of the parameters with the name in them
        ident = {k: r[k] for k in ("task", "params", "inputs", "repeat", "seed")}
        r["task_key"] = identity.digest(ident)[:32]
    assert not {r["task_key"] for r in rows} & {t.key for t in plan(conf).tasks}
    out.write_text("".join(json.dumps(r) + "\n" for r in rows))
    res = run(conf, output=out, workers=1, progress=False)
    assert (res.skipped, res.computed) == (2, 0)
