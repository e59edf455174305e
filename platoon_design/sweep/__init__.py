r"""Parameter sweeps: one task per point, deterministic seeds, checkpointed rows, local or Dask.

A sweep is a :class:`~platoon_design.config.Config` with a ``[sweep]`` section. Its
``parameters`` table maps dotted config keys to values: a list per key (``mode = "grid"``,
the Cartesian product in the order given) or, with ``mode = "random"``, ``samples`` points
drawn from ``{low, high}`` (uniform; ``log = true`` log-uniform; ``integer = true`` integers
in ``[low, high]``), ``{choices = [...]}`` or a plain list (uniform choice; the keys are
drawn in alphabetical order, so the sample does not depend on the order they are given).
Each point is run ``repeats`` times; every run is one *task*, evaluated by :func:`evaluate`
on the base configuration with the point's values set. A sweep holds at most two million
tasks (the plan keeps each in memory; a larger one is refused before it is built).

Conventions
-----------
* **Seeds.** Task ``(point, repeat)`` runs with ``seed = derive_seed(sweep.seed, values,
  repeat)`` (plus the sample index in random mode): a hash, so the seed depends on the
  point, not on the order or the process that runs it, and the same point gets the same
  seed in another sweep. A swept ``simulation.seed`` is used as given.
* **Identity.** A task is what its result depends on: the full resolved configuration of
  its point (``[sweep]`` left out), the SHA-256 of the content of every input file it names
  (``gains.file``), the task type, the repeat and the seed; its ``task_key`` is a digest of
  those (:mod:`platoon_design.sweep.identity`). It depends neither on the order in which
  keys, TOML tables or ``--grid`` flags are given, nor on a file's name. ``index`` numbers
  the point the same way whatever that order (grid: its position in the grid of the keys
  sorted by name; random: the sample number).
* **Rows.** Each finished task appends one JSON object per line (JSON lines, readable by
  ``pandas.read_json(path, lines=True)``) with ``task_key``, ``index``, ``repeat``,
  ``seed``, ``task``, ``status`` (``"ok"`` or ``"error"``), one column per swept key (named
  by the dotted key), the task's metrics (see :func:`evaluate`), ``error`` and
  ``warnings`` (messages, or ``null``), ``elapsed_s`` (wall time of the task, the only
  column that differs between two runs), ``params`` (the resolved configuration) and
  ``inputs`` (``{file key: sha256}``). Non-finite numbers are written as ``null``.
  Floats are written with ``repr`` precision; read them with
  ``pandas.read_json(path, lines=True, precise_float=True)`` (pandas' default parser may
  change the last digit).
  Expected failures of a point (infeasible design, solver failure, bad value: a
  ``ValueError``, ``TypeError``, ``ArithmeticError`` or ``RuntimeError``) become an
  ``"error"`` row; anything else stops the sweep. An input file whose content changes
  while the sweep runs stops it (the rows written so far are kept).
* **Checkpoints and resume.** Rows are written by the coordinating process only, as tasks
  finish (a chunk of tasks at a time when ``chunksize > 1``): all rows finished at that
  moment in one ``write`` to a file opened with ``O_APPEND``, then ``fsync``. A run killed
  at any instant leaves complete rows plus at most a truncated last line. Re-running the
  sweep reads the file, drops a truncated last line, skips every task whose identity is
  present and runs the rest: nothing is recomputed, no row is lost or duplicated, and the
  rows equal those of an uninterrupted run. A row that is not a task of the sweep (a key
  of the configuration changed, an input file was edited, a point left the grid) refuses
  the resume with a :class:`~platoon_design.errors.ConfigError` naming the key that
  differs; ``restart=True`` starts over. A side file ``<output>.meta.json`` marks the
  output as a sweep output of this toolbox: ``restart`` deletes nothing else. An exclusive
  lock (``<output>.lock``, removed at the end) stops two runs writing one file.
* **Outputs.** JSON lines only (``.jsonl``, ``.ndjson``, ``.jsonlines`` or ``.json``).
  ``output=`` (``--output``) is taken as given; ``sweep.output`` of a configuration file
  is relative to the file's folder and may not leave it unless ``allow_outside=True``
  (``--allow-output-outside``).
* **Backends.** ``workers = 1``: in this process. ``workers > 1`` (default: the number of
  CPUs): a ``concurrent.futures.ProcessPoolExecutor``. ``client=`` (a
  ``dask.distributed.Client``) or ``scheduler=`` (its address): Dask, so the same sweep runs
  on a cluster; workers need ``platoon_design`` installed. Results do not depend on the
  backend. At most a few chunks per worker are in flight, so memory stays flat for any
  number of tasks. Local workers start by ``fork`` (instant; they inherit this process's
  imports and cached designs) when this process runs no other thread and Python < 3.12;
  otherwise (e.g. after a Dask client left a thread behind) by the fork server, which costs
  about a second per run plus one design solve per worker. A worker exits when its parent
  dies, so a coordinator killed by SIGKILL leaves no orphans.
"""

from . import identity  # noqa: F401  (the submodule, documented above)
from .plan import SweepPlan, SweepTask, derive_seed, plan
from .run import SweepResult, run
from .store import read_rows
from .tasks import TASKS, Evaluation, evaluate

__all__ = [
    "TASKS",
    "Evaluation",
    "SweepPlan",
    "SweepResult",
    "SweepTask",
    "derive_seed",
    "evaluate",
    "plan",
    "read_rows",
    "run",
]
