r"""Parameter sweeps: one task per point, deterministic seeds, checkpointed rows, local or Dask.

A sweep is a :class:`~platoon_design.config.Config` with a ``[sweep]`` section. Its
``parameters`` table maps dotted config keys to values: a list per key (``mode = "grid"``,
the Cartesian product in the order given) or, with ``mode = "random"``, ``samples`` points
drawn from ``{low, high}`` (uniform; ``log = true`` log-uniform; ``integer = true`` integers
in ``[low, high]``), ``{choices = [...]}`` or a plain list (uniform choice). Each point is run
``repeats`` times; every run is one *task*, evaluated by :func:`evaluate` on the base
configuration with the point's values set.

Conventions
-----------
* **Seeds.** Task ``(point, repeat)`` runs with ``seed = derive_seed(sweep.seed, values,
  repeat)`` (plus the sample index in random mode): a hash, so the seed depends on the
  point, not on the order or the process that runs it, and the same point gets the same
  seed in another sweep. A swept ``simulation.seed`` is used as given.
* **Rows.** Each finished task appends one JSON object per line (JSON lines, readable by
  ``pandas.read_json(path, lines=True)``) with ``task_key``, ``index``, ``repeat``,
  ``seed``, ``task``, ``status`` (``"ok"`` or ``"error"``), one column per swept key (named
  by the dotted key), the task's metrics (see :func:`evaluate`), ``error`` and
  ``warnings`` (messages, or ``null``) and ``elapsed_s`` (wall time of the task, the only
  column that differs between two runs). Non-finite numbers are written as ``null``.
  Floats are written with ``repr`` precision; read them with
  ``pandas.read_json(path, lines=True, precise_float=True)`` (pandas' default parser may
  change the last digit).
  Expected failures of a point (infeasible design, solver failure, bad value: a
  ``ValueError``, ``TypeError``, ``ArithmeticError`` or ``RuntimeError``) become an
  ``"error"`` row; anything else stops the sweep.
* **Checkpoints and resume.** Rows are written by the coordinating process only, as tasks
  finish (a chunk of tasks at a time when ``chunksize > 1``): all rows finished at that
  moment in one ``write`` to a file opened with ``O_APPEND``, then ``fsync``. A run killed
  at any instant leaves complete rows plus at most a truncated last line. Re-running the
  same sweep (same configuration, same output) reads the file, drops a truncated last line,
  skips every task whose ``task_key`` is present and runs the rest: nothing is recomputed,
  no row is lost or duplicated. A side file ``<output>.meta.json`` records the sweep's
  hash; resuming into an output written by a different sweep is an error (``restart=True``
  starts over). An exclusive lock (``<output>.lock``) stops two runs writing one file.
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
