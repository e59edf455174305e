"""Where the tasks run: in this process, a local process pool or Dask; the progress display."""

from __future__ import annotations

import concurrent.futures as cf
import math
import multiprocessing
import os
import sys
import threading
import time
import warnings

import numpy as np

from .._serial import jsonable
from ..config import Config
from ..errors import ConfigError
from . import identity
from .plan import SweepTask
from .tasks import evaluate

#: Columns every row has besides the swept keys and the metrics (a metric of the same
#: name is written as ``result_<name>``).
_ROW_KEYS = (
    "task_key",
    "index",
    "repeat",
    "seed",
    "task",
    "status",
    "error",
    "warnings",
    "elapsed_s",
    "params",
    "inputs",
)
#: Exceptions that turn a point into an ``"error"`` row instead of stopping the sweep.
_POINT_ERRORS = (ValueError, TypeError, ArithmeticError, RuntimeError, np.linalg.LinAlgError)


def _run_chunk(payload: dict) -> list[dict]:
    """Worker side: evaluate a chunk of tasks and return their rows (picklable, top level)."""
    base = Config(payload["config"], payload["source"], payload["base_dir"])
    rows = []
    for item in payload["items"]:
        t = SweepTask.from_dict(item)
        cfg = base.with_values(t.values, source="sweep point")
        params = cfg.without("sweep").to_dict()
        _check_inputs(t, params, base.base_dir)
        row = _evaluate_row(t, cfg, payload["task"])
        _check_inputs(t, params, base.base_dir)  # unchanged while the task read them
        row["params"], row["inputs"] = params, dict(t.inputs)
        rows.append(jsonable(row))
    return rows


def _evaluate_row(t: SweepTask, cfg: Config, task: str) -> dict:
    row = {
        "task_key": t.key,
        "index": t.index,
        "repeat": t.repeat,
        "seed": t.seed,
        "task": task,
        "status": "ok",
        **t.values,
    }
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            for k, v in evaluate(cfg, task=task, seed=t.seed).metrics.items():
                row[f"result_{k}" if k in row or k in _ROW_KEYS else k] = v
            row["error"] = None
        except _POINT_ERRORS as exc:
            row["status"] = "error"
            row["error"] = f"{type(exc).__name__}: {exc}"
    msgs = sorted({f"{w.category.__name__}: {w.message}" for w in caught})
    row["warnings"] = "; ".join(msgs) if msgs else None
    row["elapsed_s"] = time.perf_counter() - t0
    return row


def _check_inputs(t: SweepTask, params: dict, base_dir: str | None) -> None:
    """Stop the sweep when an input file no longer has the content the task was planned with."""
    now = identity.input_digests(params, base_dir)
    for key in sorted(set(now) | set(t.inputs)):
        if now.get(key) != t.inputs.get(key):
            raise ConfigError(
                f"{key} changed while the sweep ran (sha256 {str(t.inputs.get(key))[:12]}... "
                f"when planned, {str(now.get(key))[:12]}... now); rows computed so far are "
                "kept; re-run to resume (rows of the old content are then refused)",
                key=key,
            )


class _Progress:
    """tqdm when installed, else a line on stderr about once per second."""

    def __init__(self, total: int, initial: int, enabled: bool, desc: str):
        self.bar = None
        self.enabled = enabled
        self.total, self.n, self.initial = total, initial, initial
        self.t0 = self.last = time.perf_counter()
        if not enabled:
            return
        try:
            from tqdm.auto import tqdm
        except ImportError:
            self.bar = None
        else:

            class _Bar(tqdm):
                # no monitor thread: it would outlive the bar, and a process with threads
                # makes the next sweep start its workers by fork server instead of fork
                monitor_interval = 0

            self.bar = _Bar(
                total=total,
                initial=initial,
                desc=desc,
                unit="task",
                file=sys.stderr,
                dynamic_ncols=True,
                smoothing=0.1,
            )

    def update(self, k: int) -> None:
        self.n += k
        if self.bar is not None:
            self.bar.update(k)
        elif self.enabled:
            now = time.perf_counter()
            if now - self.last >= 1.0 or self.n == self.total:
                self.last = now
                rate = (self.n - self.initial) / max(now - self.t0, 1e-9)
                eta = (self.total - self.n) / rate if rate > 0 else math.inf
                print(
                    f"sweep: {self.n}/{self.total} tasks, {rate:.3g} tasks/s, ETA {eta:.0f} s",
                    file=sys.stderr,
                    flush=True,
                )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _exit_with_parent() -> None:
    """Worker initializer: exit when the process that started this worker dies.

    That is the coordinator (``fork``, ``spawn``) or the fork server, which exits with the
    coordinator (``forkserver``); either way a coordinator killed by SIGKILL leaves no
    orphaned workers behind.
    """
    parent = os.getppid()

    def watch():
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(0)

    threading.Thread(target=watch, daemon=True, name="platoon-sweep-watchdog").start()


def _mp_context():
    """``fork`` (instant: the imports are inherited) while it is safe, else ``forkserver``.

    Forking is safe here before Python 3.12 when this process runs no other Python thread
    (the pool is created before the progress bar); Python 3.12+ deprecates forking a
    process with threads, so there the fork server (preloaded with this module) is used.
    """
    methods = multiprocessing.get_all_start_methods()
    if "fork" in methods and sys.version_info < (3, 12) and threading.active_count() == 1:
        return multiprocessing.get_context("fork")
    if "forkserver" in methods:
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(["platoon_design.sweep"])
        return ctx
    return multiprocessing.get_context("spawn")


class _LocalBackend:
    name = "processes"

    def __init__(self, workers: int):
        self.workers = workers
        self.pool = cf.ProcessPoolExecutor(
            workers,
            mp_context=_mp_context(),
            initializer=_exit_with_parent,
        )

    def submit(self, payload):
        return self.pool.submit(_run_chunk, payload)

    @staticmethod
    def wait(futures):
        return cf.wait(futures, return_when=cf.FIRST_COMPLETED)

    def close(self, pending) -> None:
        self.pool.shutdown(wait=True, cancel_futures=bool(pending))


class _InlineBackend:
    """``workers = 1``: run each chunk here, in order (the single-process baseline)."""

    name = "inline"
    workers = 1

    def submit(self, payload):
        fut: cf.Future = cf.Future()
        fut.set_result(_run_chunk(payload))
        return fut

    @staticmethod
    def wait(futures):
        return set(futures), set()

    def close(self, pending) -> None:
        pass


class _DaskBackend:
    name = "dask"

    def __init__(self, client, owned: bool):
        self.client, self.owned = client, owned
        try:
            threads = sum(client.nthreads().values())
        except Exception:  # pragma: no cover - scheduler without the call
            threads = 0
        self.workers = max(1, threads)

    def submit(self, payload):
        return self.client.submit(_run_chunk, payload, pure=False)

    @staticmethod
    def wait(futures):
        from distributed import wait

        res = wait(list(futures), return_when="FIRST_COMPLETED")
        return set(res.done), set(res.not_done)

    def close(self, pending) -> None:
        if pending:
            self.client.cancel(list(pending))
        if self.owned:
            self.client.close()
