"""Sweep throughput and steadiness: 10⁴ small simulations, 2 local workers vs one process.

Runs the same random sweep (N = 6, 100 steps, static rule with log-uniform ``σ``, attacked
``k_v`` uniform, a random admissible attack sequence per task drawn from the paper's budget)

* in this process (``workers = 1``, the baseline),
* with 2 local worker processes (``workers = 2``),
* optionally (``--dask``) on a ``dask.distributed.LocalCluster`` of 2 single-thread worker
  processes on loopback;

and prints, for each: wall time, tasks per second, the ratio against the baseline, and the
rate in each tenth of the run (sampled from the output file by a watcher process, the same
count the progress bar shows), plus the time of a resume that finds everything done. Rows of
every backend are compared (they must be identical but for ``elapsed_s``). Because the
machine may be shared, the ratio is also measured on ``--rounds`` alternating pairs of short
runs (``--block`` tasks, 1 process then 2 workers), which see the same background load, and
the CPU time per task (this process plus its reaped worker processes, ``getrusage``) is
printed: it does not depend on the background load.

Run: ``.venv/bin/python benchmarks/bench_sweep.py [--tasks 10000] [--dask]``. The progress
bar (tqdm) is drawn on stderr.
"""

from __future__ import annotations

import argparse
import math
import os
import pathlib
import platform
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

from platoon_design.sweep import plan, read_rows, run


def config(tasks: int) -> dict:
    return {
        "design": {"xi": math.sqrt(0.98)},
        "trigger": {"scheme": "static", "sigma": 1e-3},
        "attack": {"sequence": "random"},
        "budget": {"preset": "paper_example1"},
        "simulation": {"steps": 100},
        "sweep": {
            "mode": "random",
            "samples": tasks,
            "seed": 2024,
            "parameters": {
                "trigger.sigma": {"low": 1e-4, "high": 1e-2, "log": True},
                "attack.attacked_kv": {"low": 2.9, "high": 3.3},
            },
        },
    }


_WATCH = """
import sys, time, pathlib
path, dt = pathlib.Path(sys.argv[1]), float(sys.argv[2])
t0 = time.perf_counter()
while True:
    try:
        n = path.read_bytes().count(b"\\n")
    except FileNotFoundError:
        n = 0
    print(f"{time.perf_counter() - t0:.4f} {n}", flush=True)
    time.sleep(dt)
"""


class Watcher:
    """Count the output's lines every ``dt`` seconds while a sweep runs.

    A separate process, not a thread: a thread in this process would make the sweep start
    its workers with the fork server instead of ``fork`` (see ``platoon_design.sweep``).
    """

    def __init__(self, path: pathlib.Path, dt: float = 0.25):
        self.path, self.dt = path, dt
        self.samples: list[tuple[float, int]] = []

    def __enter__(self):
        self.proc = subprocess.Popen(
            [sys.executable, "-c", _WATCH, str(self.path), str(self.dt)],
            stdout=subprocess.PIPE,
            text=True,
        )
        return self

    def __exit__(self, *exc):
        time.sleep(2 * self.dt)  # let it take a last sample
        self.proc.terminate()
        out, _ = self.proc.communicate()
        self.samples = [(float(a), int(b)) for a, b in (ln.split() for ln in out.splitlines())]

    def deciles(self, total: int) -> list[float]:
        """Tasks per second over the stretch in which each tenth of the tasks finished."""
        t = np.array([s[0] for s in self.samples])
        n = np.array([s[1] for s in self.samples])
        rates = []
        for k in range(10):
            lo, hi = total * k / 10, total * (k + 1) / 10
            if n.size == 0 or n[-1] < hi:
                break
            # first sample at or past each end (n is non-decreasing)
            t_lo = t[np.searchsorted(n, lo)] if lo > 0 else t[np.searchsorted(n, 1)]
            t_hi = t[np.searchsorted(n, hi)]
            rates.append((hi - lo) / max(t_hi - t_lo, self.dt))
        return rates


def cpu_seconds() -> float:
    """User + system CPU time of this process and of its reaped children (the workers)."""
    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


def timed_run(cfg: dict, out: pathlib.Path, label: str, **kw) -> tuple[float, list[float], float]:
    """(wall time, rate per tenth, CPU seconds of coordinator + workers)."""
    with Watcher(out) as w:
        c0, t0 = cpu_seconds(), time.perf_counter()
        res = run(cfg, output=out, progress=True, **kw)
        wall, cpu = time.perf_counter() - t0, cpu_seconds() - c0
    assert res.computed == res.total and res.errors == 0, res
    print(f"  {label}: {res.summary().splitlines()[1]}", flush=True)
    return wall, w.deciles(res.total), cpu


def strip(rows):
    return {r["task_key"]: {k: v for k, v in r.items() if k != "elapsed_s"} for r in rows}


def paired_rounds(tmp: pathlib.Path, rounds: int, block: int) -> list[float]:
    """Alternate short runs, 1 process then 2 workers, so both see the same background load."""
    ratios = []
    small = config(block)
    for k in range(rounds):
        t = {}
        for w in (1, 2):
            t0 = time.perf_counter()
            run(small, output=tmp / f"pair{k}_{w}.jsonl", workers=w, progress=False)
            t[w] = time.perf_counter() - t0
        ratios.append(t[1] / t[2])
        print(
            f"  paired round {k + 1}: 1 process {block / t[1]:.0f} tasks/s, "
            f"2 workers {block / t[2]:.0f} tasks/s, ratio {t[1] / t[2]:.2f}x",
            flush=True,
        )
    return ratios


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", type=int, default=10_000)
    ap.add_argument("--dask", action="store_true", help="also run on a Dask LocalCluster")
    ap.add_argument("--rounds", type=int, default=5, help="paired alternating rounds")
    ap.add_argument("--block", type=int, default=1000, help="tasks per paired round")
    args = ap.parse_args()
    cfg = config(args.tasks)
    threads = {k: os.environ.get(k, "unset") for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")}
    print(
        f"bench_sweep: {args.tasks} simulations (N = 6, 100 steps, static rule, random "
        f"attack), {os.cpu_count()} CPUs, Python {platform.python_version()}, "
        f"BLAS threads {threads}, load average {os.getloadavg()}"
    )
    tmp = pathlib.Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    results = {}
    results["1 process"] = timed_run(cfg, tmp / "inline.jsonl", "1 process", workers=1)
    results["2 workers"] = timed_run(cfg, tmp / "local.jsonl", "2 workers", workers=2)
    t0 = time.perf_counter()
    res = run(cfg, output=tmp / "local.jsonl", workers=2, progress=False)
    t_resume = time.perf_counter() - t0
    assert res.computed == 0 and res.skipped == args.tasks
    # before Dask: the threads a Dask client leaves behind make later local pools use the
    # fork server (see platoon_design.sweep), which would not be the default being measured
    ratios = paired_rounds(tmp, args.rounds, args.block)
    if args.dask:
        from distributed import Client, LocalCluster

        with (
            LocalCluster(
                n_workers=2,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address=None,
            ) as cluster,
            Client(cluster) as client,
        ):
            results["dask 2 workers"] = timed_run(cfg, tmp / "dask.jsonl", "dask 2", client=client)

    base = results["1 process"][0]
    print(
        "\nbackend         wall (s)   tasks/s   ratio vs 1 process   CPU ms/task"
        "   rate per tenth (tasks/s)"
    )
    for name, (wall, dec, cpu) in results.items():
        spread = f"min {min(dec):.0f}, max {max(dec):.0f}" if dec else "n/a"
        cpu_ms = "      n/a" if name.startswith("dask") else f"{1e3 * cpu / args.tasks:9.2f}"
        print(
            f"{name:<14} {wall:9.2f} {args.tasks / wall:9.0f} {base / wall:14.2f}x"
            f"   {cpu_ms}     {spread}: {' '.join(f'{r:.0f}' for r in dec)}"
        )
    c1, c2 = results["1 process"][2], results["2 workers"][2]
    print(
        f"CPU per task, 2 workers (coordinator + workers) / 1 process: {c2 / c1:.2f} "
        "(Dask workers are not children of this process: not counted)"
    )
    print(f"resume with every task done ({args.tasks} rows read, nothing run): {t_resume:.2f} s")
    t0 = time.perf_counter()
    n_plan = len(plan(cfg))
    t_plan = time.perf_counter() - t0
    print(
        f"planning (points, seeds, task identities): {t_plan:.2f} s for {n_plan} tasks, "
        f"{1e6 * t_plan / n_plan:.0f} us/task, {1e3 * t_plan / results['1 process'][0]:.1f} ms "
        "per s of the 1-process run"
    )
    size = (tmp / "inline.jsonl").stat().st_size
    print(f"output size: {size / args.tasks:.0f} bytes/row (each row carries params and inputs)")
    print(
        f"paired rounds ({args.rounds} x {args.block} tasks, alternating): 2 workers / 1 process "
        f"median {np.median(ratios):.2f}x (min {min(ratios):.2f}, max {max(ratios):.2f})"
    )
    print(f"load average (1, 5, 15 min) at the end: {os.getloadavg()}")
    ref = strip(read_rows(tmp / "inline.jsonl"))
    same = all(
        strip(read_rows(tmp / f)) == ref
        for f in ("local.jsonl", *(["dask.jsonl"] if args.dask else []))
    )
    print(f"rows identical across backends (but elapsed_s): {same}")
    print(f"outputs in {tmp}")


if __name__ == "__main__":
    main()
