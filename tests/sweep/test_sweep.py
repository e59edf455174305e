"""Sweeps: plans and seeds, rows equal to direct API calls, resume after SIGKILL and after a
truncated line, backends (inline, processes, Dask LocalCluster) giving identical rows."""

from __future__ import annotations

import json
import math
import os
import pathlib
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from platoon_design import AttackBudget, GainAttack, Topology, design_gains
from platoon_design.errors import ConfigError
from platoon_design.simulation import (
    Envelope,
    PeriodicTrigger,
    StaticTrigger,
    paper_initial_state,
    simulate,
    simulate_batch,
)
from platoon_design.sweep import derive_seed, evaluate, plan, read_rows, run

XI = math.sqrt(0.98)
ROOT = pathlib.Path(__file__).resolve().parents[2]

BASE = {
    "design": {"xi": XI},
    "trigger": {"scheme": "static", "sigma": 1e-3},
    "attack": {"sequence": "random"},
    "budget": {"preset": "paper_example1"},
    "simulation": {"steps": 120},
    "sweep": {
        "parameters": {"trigger.sigma": [1e-4, 1e-3], "attack.attacked_kv": [3.0, 3.25]},
        "repeats": 2,
        "seed": 11,
    },
}


def _sweep(**changes) -> dict:
    cfg = json.loads(json.dumps(BASE))
    for key, value in changes.items():
        section, name = key.split("__")
        cfg.setdefault(section, {})[name] = value
    return cfg


def _strip(rows):
    """Rows keyed by task, without the wall-time column (the only one that may differ)."""
    return {r["task_key"]: {k: v for k, v in r.items() if k != "elapsed_s"} for r in rows}


@pytest.fixture(scope="module")
def reference_rows(tmp_path_factory):
    """The uninterrupted in-process run of BASE."""
    out = tmp_path_factory.mktemp("ref") / "rows.jsonl"
    res = run(BASE, output=out, workers=1, progress=False)
    assert (res.total, res.skipped, res.computed, res.errors) == (8, 0, 8, 0)
    return read_rows(out)


# ---------------------------------------------------------------------------- plans
def test_plan_grid_order_and_seeds():
    p = plan(BASE)
    assert len(p) == 8 and p.parameters == ("trigger.sigma", "attack.attacked_kv")
    points = [t.values for t in p.tasks[::2]]
    assert points == [
        {"trigger.sigma": s, "attack.attacked_kv": k} for s in (1e-4, 1e-3) for k in (3.0, 3.25)
    ]
    assert [t.repeat for t in p.tasks[:2]] == [0, 1]
    seeds = [t.seed for t in p.tasks]
    assert len(set(seeds)) == 8 and len({t.key for t in p.tasks}) == 8
    assert all(t.seed == derive_seed(11, t.values, t.repeat) for t in p.tasks)
    # the seed belongs to the point, not to its position: reversed lists, same seeds
    rev = _sweep(
        sweep__parameters={"attack.attacked_kv": [3.25, 3.0], "trigger.sigma": [1e-3, 1e-4]}
    )
    by_point = {(json.dumps(t.values, sort_keys=True), t.repeat): t.seed for t in plan(rev).tasks}
    assert by_point == {(json.dumps(t.values, sort_keys=True), t.repeat): t.seed for t in p.tasks}
    # another sweep seed, other seeds; nested TOML-style tables flatten to dotted keys
    assert plan(_sweep(sweep__seed=12)).tasks[0].seed != p.tasks[0].seed
    nested = _sweep(sweep__parameters={"trigger": {"sigma": [1e-4, 1e-3]}})
    assert [t.values for t in plan(nested).tasks][::2] == [
        {"trigger.sigma": 1e-4},
        {"trigger.sigma": 1e-3},
    ]


def test_plan_random_sampling():
    spec = {
        "trigger.sigma": {"low": 1e-4, "high": 1e-2, "log": True},
        "attack.attacked_kv": {"low": 2.9, "high": 3.3},
        "topology.n": {"low": 4, "high": 7, "integer": True},
        "design.method": ["riccati", "lmi"],
    }
    cfg = _sweep(sweep__mode="random", sweep__samples=400, sweep__parameters=spec)
    a, b = plan(cfg), plan(cfg)
    assert [t.values for t in a.tasks] == [t.values for t in b.tasks]  # reproducible
    vals = [t.values for t in a.tasks if t.repeat == 0]
    sig = np.array([v["trigger.sigma"] for v in vals])
    kv = np.array([v["attack.attacked_kv"] for v in vals])
    n = np.array([v["topology.n"] for v in vals])
    assert sig.min() >= 1e-4 and sig.max() <= 1e-2 and 2.9 <= kv.min() and kv.max() <= 3.3
    assert set(n.tolist()) == {4, 5, 6, 7} and all(type(v["topology.n"]) is int for v in vals)
    assert {v["design.method"] for v in vals} == {"riccati", "lmi"}
    # log-uniform: half below the geometric mean (binomial, 400 draws: 4 sd = 0.1)
    assert abs(np.mean(sig < 1e-3) - 0.5) < 0.1
    assert abs(np.mean(kv < 3.1) - 0.5) < 0.1
    assert (
        plan(
            _sweep(sweep__mode="random", sweep__samples=400, sweep__parameters=spec, sweep__seed=1)
        )
        .tasks[0]
        .values
        != a.tasks[0].values
    )


@pytest.mark.parametrize(
    ("changes", "fragment"),
    [
        ({"sweep__parameters": {}}, "a sweep needs sweep.parameters"),
        (
            {"sweep__parameters": {"design.xii": [1]}},
            "names 'design.xii', which is not a config key",
        ),
        ({"sweep__parameters": {"sweep.seed": [1, 2]}}, "[sweep] keys cannot be swept"),
        ({"sweep__parameters": {"design.xi": []}}, "must be a non-empty list"),
        ({"sweep__parameters": {"design.xi": [0.99, 0.99]}}, "lists the point"),
        (
            {"sweep__parameters": {"design.xi": {"low": 0.98, "high": 0.99}}},
            "distributions need sweep.mode = 'random'",
        ),
        ({"sweep__parameters": {"design.xi": 0.99}}, "must be a list of values or a distribution"),
        ({"sweep__parameters": {"topology.n": [6, "seven"]}}, "topology.n must be an integer"),
        ({"sweep__mode": "random"}, "mode = 'random' needs sweep.samples"),
        ({"sweep__samples": 3}, "sweep.samples is used with mode = 'random' only"),
        (
            {
                "sweep__mode": "random",
                "sweep__samples": 3,
                "sweep__parameters": {"trigger.sigma": {"low": 0.0, "high": 1.0, "log": True}},
            },
            "log = true needs low > 0",
        ),
        (
            {
                "sweep__mode": "random",
                "sweep__samples": 3,
                "sweep__parameters": {"trigger.sigma": {"low": 1.0, "high": 0.5}},
            },
            "must be >= low",
        ),
    ],
)
def test_plan_errors(changes, fragment):
    with pytest.raises(ConfigError) as exc:
        plan(_sweep(**changes))
    assert fragment in str(exc.value)


# ---------------------------------------------------------------------------- rows
def test_rows_equal_direct_api_calls(reference_rows, paper_design):
    """Every row is what a direct ``simulate`` call with the row's seed gives."""
    topo = Topology.bidirectional(6)
    budget = AttackBudget.paper_example1()
    assert len(reference_rows) == 8
    for r in reference_rows:
        assert r["status"] == "ok" and r["error"] is None and r["task"] == "simulate"
        res = simulate(
            topo,
            paper_design,
            trigger=StaticTrigger(r["trigger.sigma"]),
            attack=(budget, GainAttack(attacked_kv=r["attack.attacked_kv"])),
            steps=120,
            rng=np.random.default_rng(r["seed"]),
        )
        assert r["average_count"] == res.average_count
        assert r["broadcasts_total"] == int(res.counts.sum())
        assert r["attacked_steps"] == int(res.attack_mask.sum())
        assert r["final_error"] == float(np.abs(res.tracking_errors[-1]).max())
        ct = res.consensus_time()
        assert (r["consensus_time_first"] is None) == (not math.isfinite(ct))
    # the repeats of one point draw different attack sequences
    a, b = (r for r in reference_rows if r["index"] == 3)
    assert a["seed"] != b["seed"]


def test_processes_and_chunks_equal_inline(tmp_path, reference_rows):
    res = run(BASE, output=tmp_path / "p.jsonl", workers=2, chunksize=3, progress=False)
    assert res.backend == "processes" and res.computed == 8
    assert _strip(read_rows(tmp_path / "p.jsonl")) == _strip(reference_rows)


def test_resume_after_truncated_last_line(tmp_path, reference_rows):
    """A run cut off after k rows and half a line resumes: the k rows are kept as they are,
    the half line is dropped, the rest is computed once."""
    from unittest import mock

    from platoon_design.sweep import store

    class Killed(BaseException):
        pass

    real = store._Writer._append
    written = []

    def append(self, data):  # the run stops 25 bytes into its fourth row, as a kill would
        if len(written) == 3:
            real(self, data[:25])
            raise Killed
        written.append(data)
        real(self, data)

    cut = tmp_path / "cut.jsonl"
    with mock.patch.object(store._Writer, "_append", append), pytest.raises(Killed):
        run(BASE, output=cut, workers=1, progress=False)
    lines = cut.read_bytes().splitlines(keepends=True)
    assert len(lines) == 4 and not lines[3].endswith(b"\n") and len(lines[3]) == 25
    res = run(BASE, output=cut, workers=1, progress=False)
    assert (res.skipped, res.computed, res.total) == (3, 5, 8)
    new = cut.read_bytes()
    assert new.startswith(b"".join(lines[:3]))  # untouched
    rows = read_rows(cut)
    assert len(rows) == 8 and len({r["task_key"] for r in rows}) == 8
    assert _strip(rows) == _strip(reference_rows)
    again = run(BASE, output=cut, workers=1, progress=False)
    assert (again.skipped, again.computed) == (8, 0) and cut.read_bytes() == new


def test_sigkill_part_way_then_resume(tmp_path):
    """Kill the coordinating process with SIGKILL mid-sweep; its workers exit; re-running the
    same command completes the sweep with every point once, equal to an uninterrupted run."""
    psutil = pytest.importorskip("psutil")
    cfg = _sweep(
        simulation__steps=3000,
        sweep__parameters={
            "trigger.sigma": [1e-4, 1e-3, 6e-3],
            "attack.attacked_kv": [3.0, 3.25],
        },
        sweep__repeats=2,
        sweep__chunksize=1,
    )
    conf = tmp_path / "sweep.json"
    conf.write_text(json.dumps(cfg))
    out = tmp_path / "rows.jsonl"
    cmd = [
        sys.executable,
        "-m",
        "platoon_design.cli",
        "sweep",
        "--config",
        str(conf),
        "--output",
        str(out),
        "--workers",
        "2",
        "--no-progress",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    children = []
    while time.monotonic() < deadline and proc.poll() is None:
        if len(children) < 2:
            children = psutil.Process(proc.pid).children(recursive=True)
        if out.exists() and out.read_bytes().count(b"\n") >= 2:
            break
        time.sleep(0.01)
    assert proc.poll() is None, "the sweep finished before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)  # the coordinator only: its workers must notice
    proc.wait()
    k = out.read_bytes().count(b"\n")
    assert 2 <= k < 12
    _, alive = psutil.wait_procs(children, timeout=5)
    assert not alive, f"orphaned workers still running: {alive}"
    before = out.read_bytes()

    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    # complete lines are done (a line cut by the kill, without its newline, is not)
    assert f"12 tasks, {k} already done, {12 - k} computed now" in done.stdout, done.stdout
    rows = read_rows(out)
    assert len(rows) == 12 and len({r["task_key"] for r in rows}) == 12
    assert {r["task_key"] for r in rows} == {t.key for t in plan(cfg).tasks}
    complete = before[: before.rfind(b"\n") + 1]
    assert out.read_bytes().startswith(complete)  # rows already written are untouched
    ref = tmp_path / "ref.jsonl"
    run(cfg, output=ref, workers=2, progress=False)
    assert _strip(rows) == _strip(read_rows(ref))


def test_output_of_another_sweep_is_refused(tmp_path):
    out = tmp_path / "rows.jsonl"
    run(BASE, output=out, workers=1, progress=False)
    other = _sweep(simulation__steps=100)
    with pytest.raises(ValueError, match=r"holds the rows of a different sweep"):
        run(other, output=out, workers=1, progress=False)
    # runtime keys (workers, chunksize, output) do not change the sweep
    same = run(_sweep(sweep__workers=2, sweep__chunksize=5), output=out, progress=False)
    assert same.computed == 0
    res = run(other, output=out, workers=1, progress=False, restart=True)
    assert res.computed == 8 and len(read_rows(out)) == 8
    stranger = tmp_path / "notes.jsonl"
    stranger.write_text('{"a": 1}\n')
    with pytest.raises(ValueError, match=r"was not written by this sweep"):
        run(BASE, output=stranger, workers=1, progress=False)


def test_lock_stops_a_second_writer(tmp_path):
    fcntl = pytest.importorskip("fcntl")
    out = tmp_path / "rows.jsonl"
    with open(f"{out}.lock", "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        with pytest.raises(RuntimeError, match=r"being written by another sweep"):
            run(BASE, output=out, workers=1, progress=False)


def test_error_rows_and_pandas(tmp_path):
    """An infeasible point is an error row with the reason; others are unaffected; pandas
    reads the file with one column per swept key."""
    pd = pytest.importorskip("pandas")
    cfg = {"sweep": {"task": "design", "parameters": {"design.xi": [0.5, XI], "topology.n": [6]}}}
    out = tmp_path / "d.jsonl"
    res = run(cfg, output=out, workers=1, progress=False)
    assert (res.computed, res.errors) == (2, 1)
    bad, good = read_rows(out)
    assert bad["status"] == "error" and bad["error"].startswith("InfeasibleDesignError")
    assert "(15)" in bad["error"] and "kp" not in bad
    ref = design_gains(Topology.bidirectional(6), xi=XI)
    assert good["status"] == "ok" and good["kp"] == ref.kp and good["kv"] == ref.kv
    assert good["kv_high"] == ref.stability_region.kv_high
    df = pd.read_json(out, lines=True, precise_float=True)  # default parser rounds the last digit
    assert list(df["design.xi"]) == [0.5, XI] and list(df["status"]) == ["error", "ok"]
    assert res.dataframe().shape == df.shape
    assert run(cfg, output=out, workers=1, progress=False).computed == 0  # errors are done too


def test_progress_bar(tmp_path, capsys):
    pytest.importorskip("tqdm")
    threads = threading.active_count()
    run(BASE, output=tmp_path / "rows.jsonl", workers=1, progress=True)
    err = capsys.readouterr().err
    assert "sweep simulate" in err and "8/8" in err and "task/s" in err
    # no thread outlives the bar (a lingering one would make the next pool use forkserver)
    assert threading.active_count() == threads


# ---------------------------------------------------------------------------- evaluate
def test_evaluate_tasks_against_the_api(paper_design):
    d = evaluate({"design": {"xi": XI}}, task="design")
    assert d.metrics["kp"] == paper_design.kp and d.metrics["kv"] == paper_design.kv
    assert d.metrics["kv_high"] == paper_design.attack_threshold_kv
    json.loads(json.dumps(d.to_dict()))
    # search: N = 6, range 3 -> three pinned paths of length 2: 2 + 2cos(2π/5)
    s = evaluate({"topology": {"n": 6}, "limits": {"comm_range": 3}}, task="search")
    assert abs(s.metrics["lambda_max"] - (2 + 2 * math.cos(2 * math.pi / 5))) < 1e-9
    assert s.metrics["proven_optimal"] is True
    assert s.metrics["links"] == "0-1 0-2 0-3 1-4 2-5 3-6"
    assert s.metrics["lower_bound"] <= s.metrics["lambda_max"]


def test_evaluate_mitigate_and_trigger(paper_design):
    m = evaluate(
        {"design": {"xi": XI}, "attack": {"attacked_kv": 3.25}, "limits": {"comm_range": 3}},
        task="mitigate",
    )
    T, kp = 0.2, paper_design.kp
    assert (
        m.metrics["lambda_max"]
        < 2 / (T * (3.25 - T * kp / 2))
        == pytest.approx(m.metrics["lambda_max_target"], rel=1e-12)
    )
    assert m.metrics["stable_under_attack"] is True and m.metrics["attacked_spectral_radius"] < 1
    with pytest.raises(ConfigError, match=r"attack.targets is not used by mitigate"):
        evaluate({"attack": {"targets": [5]}, "limits": {"comm_range": 3}}, task="mitigate")
    from platoon_design.triggering import design_triggering, secure_consensus

    t = evaluate(
        {
            "design": {"xi": XI},
            "trigger": {"sigma": 0.0, "multipliers": "aggregated"},
            "budget": {"preset": "paper_example1", "delta_star": 0.4},
        },
        task="trigger",
    )
    ref = design_triggering(paper_design, sigma=0.0, multipliers="aggregated")
    assert t.metrics["alpha"] == ref.alpha and t.metrics["gamma"] == ref.gamma
    v = secure_consensus(ref, AttackBudget.paper_example1(), 0.4)
    assert t.metrics["secure_holds"] is v.holds and t.metrics["secure_bound"] == v.bound
    assert t.metrics["secure_affected_fraction"] == pytest.approx(0.12 + 0.4 * 0.05, abs=1e-15)


def test_evaluate_batch_with_envelope(paper_design):
    cfg = {
        "design": {"xi": XI},
        "trigger": {"scheme": "periodic"},
        "attack": {"sequence": "random"},
        "budget": {"preset": "paper_example1"},
        "simulation": {"steps": 150, "scenarios": 40, "envelope": True, "seed": 5},
    }
    ev = evaluate(cfg)
    topo = Topology.bidirectional(6)
    # N = 6 with initial_state "auto": the paper's state in every scenario
    ref = simulate_batch(
        topo,
        paper_design,
        trigger=PeriodicTrigger(),
        attack=(AttackBudget.paper_example1(), GainAttack()),
        scenarios=40,
        steps=150,
        initial_state=paper_initial_state(),
        envelope=Envelope.from_gains(topo, paper_design, GainAttack()),
        rng=np.random.default_rng(5),
    )
    assert ev.metrics["scenarios"] == 40 and ev.metrics["envelope_violating"] == 0
    assert ev.metrics["envelope_max_ratio"] == float(np.max(ref.max_ratio)) <= 1 + 1e-9
    assert ev.metrics["affected_fraction_mean"] == float(ref.affected_fraction.mean())
    assert ev.metrics["final_error_max"] == float(ref.final_error.max())
    # Assumption 2 over the horizon: attacked time <= ζ0 + τ0·t
    assert ev.metrics["affected_fraction_max"] <= 0.12 + 3 / (150 * 0.2) + 1e-12


# ---------------------------------------------------------------------------- Dask
def test_dask_local_cluster_equals_local_backend(tmp_path, reference_rows):
    distributed = pytest.importorskip("distributed")
    with (
        distributed.LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        res = run(BASE, output=tmp_path / "dask.jsonl", client=client, progress=False)
        assert res.backend == "dask" and res.workers == 2 and res.computed == 8
        assert _strip(read_rows(tmp_path / "dask.jsonl")) == _strip(reference_rows)
        # the CLI's --scheduler ADDRESS: same rows
        conf = tmp_path / "sweep.json"
        conf.write_text(json.dumps(BASE))
        out = tmp_path / "cli.jsonl"
        done = subprocess.run(
            [
                sys.executable,
                "-m",
                "platoon_design.cli",
                "sweep",
                "--config",
                str(conf),
                "--output",
                str(out),
                "--scheduler",
                cluster.scheduler_address,
                "--no-progress",
            ],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert done.returncode == 0, done.stderr
        assert "backend dask" in done.stdout
        assert _strip(read_rows(out)) == _strip(reference_rows)


def test_evaluate_simulate_variants():
    """A designed trigger with σ = 0 broadcasts every step; a deterministic sequence is the
    same in every scenario of a batch (12 attacked steps of 100: fraction 0.12 exactly)."""
    ev = evaluate(
        {
            "design": {"xi": XI},
            "trigger": {"design": True, "sigma": 0.0, "multipliers": "aggregated"},
            "attack": {"sequence": "reference"},
            "simulation": {"steps": 200},
        }
    )
    assert ev.metrics["average_count"] == 199 and ev.extra["triggering"].sigma == 0.0
    b = evaluate(
        {
            "design": {"xi": XI},
            "attack": {"sequence": "reference"},
            "simulation": {"steps": 100, "scenarios": 5},
        }
    )
    assert b.metrics["affected_fraction_mean"] == b.metrics["affected_fraction_max"] == 0.12
    with pytest.raises(ConfigError, match=r"gains.K is a bare gain"):
        evaluate({"gains": {"K": [0.1, 2.5]}, "trigger": {"design": True}})
    with pytest.raises(ConfigError, match=r"simulation.envelope needs simulation.scenarios"):
        evaluate({"simulation": {"envelope": True}})
