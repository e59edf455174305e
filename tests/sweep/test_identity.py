"""Task identity and safe outputs (issue 12.1-12.3, 12.5, low items; 16.8 lock file).

Rows carry the full resolved parameters of their point and the SHA-256 of every input file;
a resume matches rows by that identity, whatever the order of keys or flags, and refuses
(naming the key) rows that do not fit. ``--restart`` deletes only a sweep output of this
toolbox; ``sweep.output`` stays in the configuration's folder unless allowed.
"""

from __future__ import annotations

import hashlib
import json
import pathlib

import pytest

from platoon_design import GainDesign, Topology, design_gains
from platoon_design.cli import main
from platoon_design.errors import ConfigError
from platoon_design.sweep import plan, read_rows, run

#: The cheapest task: a bare gain on N = 3 for a few steps (milliseconds per task).
K = [0.3, 1.4]


def _cfg(parameters: dict, **sections) -> dict:
    cfg = {"topology": {"n": 3}, "gains": {"K": K}, "simulation": {"steps": 8}}
    cfg.update(sections)
    cfg["sweep"] = {"task": "simulate", "parameters": parameters}
    return cfg


def _strip(rows):
    return {r["task_key"]: {k: v for k, v in r.items() if k != "elapsed_s"} for r in rows}


def _keep_lines(path: pathlib.Path, k: int) -> None:
    lines = path.read_bytes().splitlines(keepends=True)
    path.write_bytes(b"".join(lines[:k]))


def test_swapped_grid_flags_resume_the_right_points(tmp_path, capsys):
    """Issue 12.1's repro: keep 5 rows, re-run with the two --grid flags swapped."""
    out = tmp_path / "s.jsonl"
    grids = ["--grid", "simulation.spacing=15,20,25,30", "--grid", "simulation.steps=4,5,6"]
    base = ["sweep", "--set", "topology.n=3", "--set", f"gains.K={K}", "--workers", "1"]
    assert main([*base, *grids, "--output", str(out), "--no-progress"]) == 0
    full = _strip(read_rows(out))
    _keep_lines(out, 5)
    swapped = grids[2:] + grids[:2]
    assert main([*base, *swapped, "--output", str(out), "--no-progress"]) == 0
    assert "12 tasks, 5 already done, 7 computed now" in capsys.readouterr().out
    rows = read_rows(out)
    points = {(r["simulation.spacing"], r["simulation.steps"]) for r in rows}
    assert len(rows) == 12 and len(points) == 12
    assert _strip(rows) == full  # index, seed, metrics: as the uninterrupted run


def test_key_order_does_not_change_the_tasks():
    a = _cfg({"simulation.spacing": [15, 20], "simulation.steps": [4, 5]})
    b = _cfg({"simulation.steps": [4, 5], "simulation.spacing": [15, 20]})
    ta = {t.key: (t.index, t.seed) for t in plan(a).tasks}
    tb = {t.key: (t.index, t.seed) for t in plan(b).tasks}
    assert ta == tb and plan(a).sweep_hash == plan(b).sweep_hash
    rand = {"simulation.spacing": {"low": 10, "high": 30}, "simulation.steps": [4, 5, 6]}
    ra = _cfg(rand)
    ra["sweep"].update(mode="random", samples=6)
    rb = _cfg(dict(reversed(list(rand.items()))))
    rb["sweep"].update(mode="random", samples=6)
    assert [t.key for t in plan(ra).tasks] == [t.key for t in plan(rb).tasks]


def test_rows_carry_params_and_input_digests(tmp_path):
    gd = design_gains(Topology.bidirectional(3), xi=0.99)
    (tmp_path / "gd.json").write_text(json.dumps(gd.to_dict()))
    conf = tmp_path / "sweep.json"
    cfg = _cfg({"simulation.spacing": [15, 20]}, gains={"file": "gd.json"})
    cfg["sweep"]["output"] = "rows.jsonl"
    conf.write_text(json.dumps(cfg))
    res = run(conf, workers=1, progress=False)
    assert pathlib.Path(res.output) == tmp_path / "rows.jsonl"  # the config's folder
    sha = hashlib.sha256((tmp_path / "gd.json").read_bytes()).hexdigest()
    for r in read_rows(res.output):
        assert r["inputs"] == {"gains.file": sha}
        assert r["params"]["simulation"] == {"steps": 8, "spacing": r["simulation.spacing"]}
        assert r["params"]["gains"] == {"file": "gd.json"} and "sweep" not in r["params"]
    assert not pathlib.Path(f"{res.output}.lock").exists()  # 16.8: no lock file left behind


def test_edited_input_file_refuses_the_resume(tmp_path):
    """Issue 12.2: overwrite gains.file between kill and resume: refused, naming gains.file."""
    (tmp_path / "gd.json").write_text(json.dumps(design_gains(Topology.bidirectional(3)).to_dict()))
    conf = tmp_path / "sweep.json"
    cfg = _cfg({"simulation.spacing": [15, 20, 25]}, gains={"file": "gd.json"})
    cfg["sweep"]["output"] = "rows.jsonl"
    conf.write_text(json.dumps(cfg))
    out = tmp_path / "rows.jsonl"
    run(conf, workers=1, progress=False)
    _keep_lines(out, 2)
    other = design_gains(Topology.bidirectional(3), xi=0.995)
    (tmp_path / "gd.json").write_text(json.dumps(other.to_dict()))
    before = out.read_bytes()
    with pytest.raises(ConfigError, match=r"the content of gains.file changed") as exc:
        run(conf, workers=1, progress=False)
    assert exc.value.key == "gains.file" and out.read_bytes() == before
    assert GainDesign.from_dict(json.loads((tmp_path / "gd.json").read_text())).kp == other.kp


@pytest.mark.parametrize(
    ("change", "key"),
    [
        ({"simulation": {"steps": 9}}, "simulation.steps"),
        ({"topology": {"n": 4}}, "topology.n"),
        ({"sweep_seed": 3}, "sweep.seed"),
    ],
)
def test_a_mismatch_names_the_differing_key(tmp_path, change, key):
    out = tmp_path / "rows.jsonl"
    run(_cfg({"simulation.spacing": [15, 20]}), output=out, workers=1, progress=False)
    cfg = _cfg({"simulation.spacing": [15, 20]})
    if "sweep_seed" in change:
        cfg["sweep"]["seed"] = change["sweep_seed"]
    else:
        for s, t in change.items():
            cfg[s].update(t)
    with pytest.raises(ConfigError, match="holds the rows of a different sweep") as exc:
        run(cfg, output=out, workers=1, progress=False)
    assert exc.value.key == key and key in str(exc.value)


def test_a_larger_grid_resumes_a_smaller_one(tmp_path):
    out = tmp_path / "rows.jsonl"
    run(_cfg({"simulation.spacing": [15, 20]}), output=out, workers=1, progress=False)
    res = run(_cfg({"simulation.spacing": [15, 20, 25]}), output=out, workers=1, progress=False)
    assert (res.skipped, res.computed) == (2, 1)
    ref = tmp_path / "ref.jsonl"
    run(_cfg({"simulation.spacing": [15, 20, 25]}), output=ref, workers=1, progress=False)
    assert _strip(read_rows(out)) == _strip(read_rows(ref))


def test_restart_deletes_only_sweep_outputs(tmp_path):
    """Issue 12.3: --restart refuses to delete a file that is not a sweep output."""
    notes = tmp_path / "notes.jsonl"
    notes.write_text('{"my": "data"}\n')
    cfg = _cfg({"simulation.spacing": [15]})
    with pytest.raises(ValueError, match=r"refusing to delete .*notes.jsonl"):
        run(cfg, output=notes, workers=1, progress=False, restart=True)
    assert notes.read_text() == '{"my": "data"}\n'
    fake_meta = pathlib.Path(f"{notes}.meta.json")
    fake_meta.write_text('{"hello": 1}')
    with pytest.raises(ValueError, match=r"not the side file of a platoon_design sweep"):
        run(cfg, output=notes, workers=1, progress=False, restart=True)
    assert notes.exists() and fake_meta.exists()
    out = tmp_path / "rows.jsonl"  # a real sweep output is deleted and rewritten
    run(cfg, output=out, workers=1, progress=False)
    assert run(cfg, output=out, workers=1, progress=False, restart=True).computed == 1


def test_sweep_output_stays_in_the_config_folder(tmp_path):
    sub = tmp_path / "cfg"
    sub.mkdir()
    conf = sub / "sweep.json"
    cfg = _cfg({"simulation.spacing": [15]})
    cfg["sweep"]["output"] = "../escaped.jsonl"
    conf.write_text(json.dumps(cfg))
    with pytest.raises(ConfigError, match=r"leaves the configuration's folder") as exc:
        run(conf, workers=1, progress=False)
    assert exc.value.key == "sweep.output" and not (tmp_path / "escaped.jsonl").exists()
    res = run(conf, workers=1, progress=False, allow_outside=True)
    assert pathlib.Path(res.output) == tmp_path / "escaped.jsonl"


def test_parquet_output_is_refused(tmp_path, capsys):
    """Issue 12, low: --output rows.parquet used to receive JSON lines."""
    out = tmp_path / "rows.parquet"
    argv = ["sweep", "--set", f"gains.K={K}", "--grid", "simulation.steps=3", "--output", str(out)]
    assert main(argv) == 2
    assert "must end in .jsonl" in capsys.readouterr().err and not out.exists()


def test_huge_sweeps_are_refused_before_planning(tmp_path, capsys):
    """Issue 12.5: sweep.samples = 10**8 is a typed error naming the key (not minutes)."""
    cfg = _cfg({"simulation.spacing": {"low": 10, "high": 30}})
    cfg["sweep"].update(mode="random", samples=10**8)
    with pytest.raises(ConfigError, match=r"1e\+08 tasks, more than") as exc:
        plan(cfg)
    assert exc.value.key == "sweep.samples"
    grid = _cfg({f"simulation.{k}": list(range(1, 200)) for k in ("steps",)})
    grid["sweep"]["repeats"] = 20_000
    with pytest.raises(ConfigError, match=r"tasks, more than") as exc:
        plan(grid)
    assert exc.value.key == "sweep.parameters"


def test_plan_memory_per_task_is_within_the_stated_estimate():
    """The size check's estimate (bytes per task) bounds what a plan really holds."""
    import tracemalloc

    from platoon_design.sweep.plan import _BYTES_PER_TASK

    cfg = _cfg({"simulation.spacing": {"low": 10, "high": 30}, "simulation.steps": [4, 5]})
    cfg["sweep"].update(mode="random", samples=4000)
    tracemalloc.start()
    p = plan(cfg)
    size, _ = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert len(p) == 4000 and size / len(p) < _BYTES_PER_TASK
