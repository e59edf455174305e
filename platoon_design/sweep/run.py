"""Running (or resuming) a sweep: backends chosen, chunks submitted, rows appended."""

from __future__ import annotations

import math
import os
import pathlib
import time
from dataclasses import dataclass

from .. import _frames, _serial
from .._checks import check_int, check_type
from ..errors import ConfigError
from .backends import _DaskBackend, _InlineBackend, _LocalBackend, _Progress
from .plan import plan
from .store import _locked, _prepare_output, _Writer, read_rows

__all__ = ["SweepResult", "run"]


@dataclass(frozen=True)
class SweepResult(_serial.Record):
    """Summary of a sweep run; the rows are in ``output`` (:meth:`rows`, :meth:`to_frame`).

    Attributes
    ----------
    output : str
        The JSON-lines file.
    total : int
        Tasks in the sweep.
    skipped : int
        Tasks already in ``output`` when the run started (not recomputed).
    computed : int
        Tasks run now.
    errors : int
        ``"error"`` rows among all rows of the sweep.
    elapsed : float
        Wall time of this run (s).
    backend : str
        ``"inline"``, ``"processes"`` or ``"dask"``.
    workers : int
        Worker processes (Dask: worker threads).
    sweep_hash : str
        Identifies the sweep (configuration and plan).
    """

    output: str
    total: int
    skipped: int
    computed: int
    errors: int
    elapsed: float
    backend: str
    workers: int
    sweep_hash: str

    @property
    def throughput(self) -> float:
        """Tasks computed per second in this run."""
        return self.computed / self.elapsed if self.elapsed > 0 else math.nan

    def rows(self) -> list[dict]:
        """Every row of the sweep (see :func:`read_rows`)."""
        return read_rows(self.output)

    def to_frame(self):
        """The rows as a tidy table: one row per task, one column per row key.

        Returns
        -------
        pandas.DataFrame
            Built from :meth:`rows` (Python's JSON reader: floats exact to the last digit,
            no column guessed to be a date), columns in the order the keys first appear:
            ``task_key``, ``index``, ``repeat``, ``seed``, the swept keys, ``status``, then
            the task's outputs (``error`` on error rows).

        Raises
        ------
        MissingDependencyError
            pandas is not installed (an :class:`ImportError`).

        Examples
        --------
        >>> import pathlib, tempfile
        >>> from platoon_design.sweep import run
        >>> cfg = {"sweep": {"task": "design", "parameters": {"topology.n": [3, 4]}}}
        >>> out = pathlib.Path(tempfile.mkdtemp()) / "rows.jsonl"
        >>> res = run(cfg, output=out, workers=1, progress=False)
        >>> df = res.to_frame()
        >>> list(df["topology.n"]), list(df["status"])
        ([3, 4], ['ok', 'ok'])
        >>> df["kv"].tolist() == [row["kv"] for row in res.rows()]
        True
        """
        pd = _frames.import_pandas("SweepResult.to_frame")
        return pd.DataFrame(self.rows())

    def dataframe(self):
        """The rows as a ``pandas.DataFrame``: the former name of :meth:`to_frame`."""
        return self.to_frame()

    def summary(self) -> str:
        """A small text table."""
        lines = [
            f"sweep {self.sweep_hash[:12]}: {self.total} tasks, {self.skipped} already done, "
            f"{self.computed} computed now, {self.errors} error rows",
            f"backend {self.backend} x {self.workers}, elapsed {self.elapsed:.2f} s"
            + (f", {self.throughput:.3g} tasks/s" if self.computed else ""),
            f"rows: {self.output} (pandas.read_json(path, lines=True, precise_float=True))",
        ]
        return "\n".join(lines)


def run(
    config,
    *,
    output=None,
    client=None,
    scheduler: str | None = None,
    workers: int | None = None,
    chunksize: int | None = None,
    progress: bool = True,
    restart: bool = False,
    allow_outside: bool = False,
) -> SweepResult:
    """Run (or resume) a sweep, appending one row per task to a JSON-lines file.

    Parameters
    ----------
    config : Config, dict or path
        Configuration with a ``[sweep]`` section (see :func:`plan` and the module docstring).
    output : str or path, optional
        The JSON-lines file; default ``sweep.output``. Rows already there (of this sweep)
        are kept and their tasks skipped.
    client : dask.distributed.Client, optional
        Run the tasks on this Dask cluster (left open).
    scheduler : str, optional
        Address of a Dask scheduler (``"tcp://host:8786"``); a client is opened and closed.
    workers : int, optional
        Local worker processes; default ``sweep.workers``, else the number of CPUs. ``1``
        runs in this process.
    chunksize : int, optional
        Tasks per submitted chunk; default ``sweep.chunksize``, else 1 for small sweeps and up
        to 32 for large ones (about 16 chunks per worker), which amortises the inter-process
        overhead of tasks lasting milliseconds.
    progress : bool, default True
        Show a progress bar with the estimated time left (tqdm, on stderr).
    restart : bool, default False
        Delete ``output`` (and its side file) first; only a sweep output of this toolbox
        is deleted: its side file must vouch for every byte of it (size and SHA-256).
    allow_outside : bool, default False
        Accept a ``sweep.output`` of a configuration file that points outside the file's
        folder (absolute, or with ``..``). ``output=`` is taken as given (relative to the
        working directory).

    Returns
    -------
    SweepResult

    Raises
    ------
    ConfigError
        The sweep is invalid (see :func:`plan`), no output is given, the output is not a
        JSON-lines file, ``sweep.output`` leaves the configuration's folder, ``output``
        holds rows of another sweep (the message names the key that differs), ``output``
        was not written by this sweep or ends with a line that is not a torn row of it
        (the file is left as it is), ``restart`` would delete a file the side file does not
        vouch for, or ``output``, its side file or its lock file is not a regular file.
    RuntimeError
        Another run holds the output's lock.
    """
    p = plan(config)
    cfg = p.config
    if client is not None and scheduler is not None:
        raise ValueError("give client or scheduler, not both")
    check_type("allow_outside", allow_outside, bool)
    path = _output_path(cfg, output, allow_outside)
    workers = check_int("workers", workers, low=1, allow_none=True)
    workers = workers or cfg.get("sweep.workers") or os.cpu_count() or 1
    chunksize = check_int("chunksize", chunksize, low=1, allow_none=True)
    chunksize = chunksize or cfg.get("sweep.chunksize")
    check_type("progress", progress, bool)
    check_type("restart", restart, bool)

    path.parent.mkdir(parents=True, exist_ok=True)
    with _locked(path):
        done, errors, out = _prepare_output(path, p, restart)
        todo = [t for t in p.tasks if t.key not in done]
        t_start = time.perf_counter()
        if client is not None or scheduler is not None:
            if client is None:
                from distributed import Client

                backend = _DaskBackend(Client(scheduler), owned=True)
            else:
                backend = _DaskBackend(client, owned=False)
        elif workers == 1 or len(todo) <= 1:
            backend = _InlineBackend()
        else:
            backend = _LocalBackend(min(workers, len(todo)))
        computed, errors = _execute(p, backend, todo, done, errors, out, chunksize, progress)
    return SweepResult(
        output=str(path),
        total=len(p.tasks),
        skipped=len(done),
        computed=computed,
        errors=errors,
        elapsed=time.perf_counter() - t_start,
        backend=backend.name,
        workers=backend.workers,
        sweep_hash=p.sweep_hash,
    )


#: Suffixes of a JSON-lines output (rows are appended: no other format can be resumed).
_SUFFIXES = (".jsonl", ".ndjson", ".jsonlines", ".json")


def _output_path(cfg, output, allow_outside: bool) -> pathlib.Path:
    """The output file: ``output`` as given, else ``sweep.output`` in the config's folder."""
    out = output if output is not None else cfg.get("sweep.output")
    key = "output" if output is not None else "sweep.output"
    if out is None:
        raise ConfigError(
            f"{cfg.source}: a sweep needs an output file (output= / --output or sweep.output)",
            key="sweep.output",
            source=cfg.source,
        )
    path = pathlib.Path(out).expanduser()
    if path.suffix.lower() not in _SUFFIXES:
        raise ConfigError(
            f"{cfg.source}: {key} = {str(out)[:200]!r}: a sweep writes JSON lines, so the "
            f"output must end in {', '.join(_SUFFIXES)}; convert afterwards, e.g. "
            "SweepResult.dataframe().to_parquet(...)",
            key="sweep.output",
            source=cfg.source,
        )
    if output is None and cfg.base_dir is not None:
        folder = pathlib.Path(cfg.base_dir).resolve()
        path = (folder / path).resolve()
        if not allow_outside and not path.is_relative_to(folder):
            raise ConfigError(
                f"{cfg.source}: sweep.output = {str(out)[:200]!r} leaves the configuration's "
                f"folder {folder}; give --output / output= instead, or allow it explicitly "
                "(--allow-output-outside / allow_outside=True)",
                key="sweep.output",
                source=cfg.source,
            )
    return path


def _execute(p, backend, todo, done, errors, out, chunksize, progress) -> tuple[int, int]:
    """Submit chunks (a bounded window in flight), append their rows as they finish."""
    nw = backend.workers
    if chunksize is None:
        chunksize = max(1, min(32, len(todo) // (16 * nw)))
    chunks = iter([todo[i : i + chunksize] for i in range(0, len(todo), chunksize)])
    payload_base = {
        "config": p.config.to_dict(),
        "source": p.config.source,
        "base_dir": p.config.base_dir,
        "task": p.task,
    }
    window = 4 * nw if backend.name != "inline" else 1
    writer = _Writer(out)
    bar = _Progress(len(p.tasks), len(done), progress and bool(todo), f"sweep {p.task}")
    computed = 0
    pending: set = set()
    try:
        while True:
            while len(pending) < window:
                chunk = next(chunks, None)
                if chunk is None:
                    break
                items = [t.to_dict() for t in chunk]
                pending.add(backend.submit({**payload_base, "items": items}))
            if not pending:
                break
            finished, pending = backend.wait(pending)
            rows, failure = [], None
            for f in finished:
                try:
                    rows += f.result()
                except BaseException as exc:  # keep the others' rows, then stop
                    failure = failure or exc
            writer.write(rows)
            computed += len(rows)
            errors += sum(r["status"] == "error" for r in rows)
            bar.update(len(rows))
            if failure is not None:
                raise failure
    finally:
        bar.close()
        writer.close()
        backend.close(pending)
    return computed, errors
