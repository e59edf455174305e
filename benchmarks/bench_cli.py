"""Start-up time of the command line: ``platoon-design --help`` and a small ``design``.

Each command runs ``--repeats`` times as a fresh process (``python -m platoon_design.cli``,
what the ``platoon-design`` script runs); the baseline, ``python -c pass``, and
``python -c "import cvxpy"`` (the floor of any command that solves an SDP through cvxpy; the
Riccati ``design`` hands its SDP to Clarabel directly and does not import cvxpy) and
``python -c "import numpy"`` (the floor of every command) run as often in the same session,
interleaved, so background load affects all alike. Printed: the load average, the minimum and
the median wall time of each, the minimum's ratio to the baseline's, and the targets of issue
16.1 (``--help`` < 0.5 s, ``design --n 4`` < 1.5 s) and issue 23 (``design --n 6`` < 0.4 s),
judged on the minimum (the figure least disturbed by the other processes of a shared machine);
then the SciPy modules ``design --n 6`` imports (issue 23: a small platoon's matrices are dense,
no :mod:`scipy.sparse`; its Sturm bisection is LAPACK's ``dstebz`` from SciPy's ``_flapack``
extension, without :mod:`scipy.linalg`). Then the import-time
breakdown of ``design --n 6`` (``python -X importtime``): each module's own time charged to the
outermost third-party package whose import pulled it in (``scipy.stats`` under ``cvxpy``), the
toolbox's own modules to ``platoon_design``.

``--compare REV`` also times ``design --n 6`` with the package of git revision ``REV``
(``git archive`` into a temporary folder, put first on ``sys.path``), interleaved with the
others, and prints the ratio of the two minima and of each to ``import numpy`` (figures
that the machine's load affects least).

Run: ``.venv/bin/python benchmarks/bench_cli.py [--repeats 7] [--compare REV]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time

COMMANDS = {
    "python -c pass (baseline)": [sys.executable, "-c", "pass"],
    'python -c "import numpy"': [sys.executable, "-c", "import numpy"],
    'python -c "import cvxpy"': [sys.executable, "-c", "import cvxpy"],
    "platoon-design --help": [sys.executable, "-m", "platoon_design.cli", "--help"],
    "platoon-design --version": [sys.executable, "-m", "platoon_design.cli", "--version"],
    "platoon-design design --help": [
        sys.executable,
        "-m",
        "platoon_design.cli",
        "design",
        "--help",
    ],
    "platoon-design design --n 4 --xi 0.99": [
        sys.executable,
        "-m",
        "platoon_design.cli",
        "design",
        "--n",
        "4",
        "--xi",
        "0.99",
    ],
    "platoon-design design --n 6": [
        sys.executable,
        "-m",
        "platoon_design.cli",
        "design",
        "--n",
        "6",
    ],
}
TARGETS = {
    "platoon-design --help": 0.5,
    "platoon-design design --help": 0.5,
    "platoon-design design --n 4 --xi 0.99": 1.5,
    "platoon-design design --n 6": 0.4,  # issue 23 (was 1.5, issue 16.1)
}

_SCIPY_MODULES = (
    "import sys, io, contextlib\n"
    "from platoon_design.cli import main\n"
    "with contextlib.redirect_stdout(io.StringIO()):\n"
    "    main(['design', '--n', '6'])\n"
    "print(' '.join(sorted(m for m in sys.modules if m == 'scipy' or m.startswith('scipy.'))))\n"
)


def _at_revision(rev: str) -> list[str]:
    """``design --n 6`` run with the package of git revision ``rev`` (extracted once)."""
    import atexit
    import pathlib
    import shutil
    import tarfile
    import tempfile

    root = pathlib.Path(__file__).resolve().parent.parent
    tmp = tempfile.mkdtemp(prefix="bench_cli_")
    atexit.register(shutil.rmtree, tmp, True)
    tar = subprocess.run(
        ["git", "-C", str(root), "archive", rev, "platoon_design"], capture_output=True, check=True
    ).stdout
    with tarfile.open(fileobj=__import__("io").BytesIO(tar)) as tf:
        tf.extractall(tmp, filter="data")
    code = (
        f"import sys; sys.path.insert(0, {tmp!r}); import platoon_design; "
        f"assert platoon_design.__file__.startswith({tmp!r}); "
        "from platoon_design.cli import main; main(['design', '--n', '6'])"
    )
    return [sys.executable, "-c", code]


def _time(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, check=False)
    dt = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({r.returncode}):\n{r.stderr}")
    return dt


def _importtime(cmd: list[str]) -> list[tuple[int, str, float, float]]:
    """``(depth, module, self s, cumulative s)`` rows of ``python -X importtime``, in order."""
    r = subprocess.run([cmd[0], "-X", "importtime", *cmd[1:]], capture_output=True, text=True)
    rows = []
    for line in r.stderr.splitlines():
        if not line.startswith("import time:") or line.count("|") != 2:
            continue
        own, cum, raw = line[len("import time:") :].split("|")
        if not own.strip().isdigit():
            continue
        depth = (len(raw) - len(raw.lstrip(" ")) - 1) // 2
        rows.append((depth, raw.strip(), int(own) / 1e6, int(cum) / 1e6))
    return rows


def _heaviest_imports(cmd: list[str], k: int = 5) -> list[tuple[str, float]]:
    rows = [(name, cum) for depth, name, _, cum in _importtime(cmd) if depth == 0]
    return sorted(rows, key=lambda r: -r[1])[:k]


def _import_breakdown(cmd: list[str]) -> tuple[dict[str, float], float]:
    """Own import time charged to the outermost third-party package that pulled each module
    in (the toolbox's own modules to ``platoon_design``); and the total."""
    rows = _importtime(cmd)
    out: dict[str, float] = {}
    # importtime prints a module after its children: walk backwards to know the parents
    stack: list[tuple[int, str]] = []
    for depth, name, own, _ in reversed(rows):
        while stack and stack[-1][0] >= depth:
            stack.pop()
        chain = [n for _, n in stack] + [name]
        third = [n for n in chain if not n.startswith("platoon_design")]
        top = third[0] if third else name
        key = top.split(".")[0]
        if key == "scipy":
            key = ".".join(top.split(".")[:2])
        out[key] = out.get(key, 0.0) + own
        stack.append((depth, name))
    return dict(sorted(out.items(), key=lambda kv: -kv[1])), sum(out.values())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--compare", metavar="REV", help="also time design --n 6 at git revision REV")
    args = ap.parse_args()
    commands = dict(COMMANDS)
    if args.compare:
        commands[f"design --n 6 at {args.compare}"] = _at_revision(args.compare)
    times: dict[str, list[float]] = {name: [] for name in commands}
    for _ in range(args.repeats):
        for name, cmd in commands.items():  # interleaved: same background load
            times[name].append(_time(cmd))
    base = min(times["python -c pass (baseline)"])
    load = os.getloadavg()
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} ({os.cpu_count()} CPUs)")
    print(f"{'command':<40} {'min s':>7} {'median s':>9} {'min/baseline':>13} {'target s':>9}")
    for name, ts in times.items():
        target = TARGETS.get(name)
        mark = "" if target is None else f"{target:>9.2f} {'met' if min(ts) < target else 'MISSED'}"
        print(
            f"{name:<40} {min(ts):>7.3f} {statistics.median(ts):>9.3f} "
            f"{min(ts) / base:>13.1f} {mark}"
        )
    numpy_min = min(times['python -c "import numpy"'])
    now = min(times["platoon-design design --n 6"])
    print(f"design --n 6 / import numpy (minima): {now / numpy_min:.2f}")
    if args.compare:
        then = min(times[f"design --n 6 at {args.compare}"])
        print(
            f"design --n 6 at {args.compare}: {then / numpy_min:.2f} x import numpy; "
            f"now / then = {now / then:.2f}"
        )
    r = subprocess.run([sys.executable, "-c", _SCIPY_MODULES], capture_output=True, text=True)
    print(f"\nSciPy modules imported by 'design --n 6': {r.stdout.strip() or 'none'}")
    print("\nheaviest top-level imports of 'platoon-design --help' (cumulative s):")
    for name, s in _heaviest_imports(COMMANDS["platoon-design --help"]):
        print(f"  {name:<30} {s:.3f}")
    by, total = _import_breakdown(COMMANDS["platoon-design design --n 6"])
    print(
        f"\nimport time of 'platoon-design design --n 6' by the package that pulled it in "
        f"(own time, one run, total {total:.3f} s):"
    )
    for name, s in list(by.items())[:10]:
        print(f"  {name:<30} {s:.3f}  {100 * s / total:5.1f} %")
    # what cvxpy does not import itself (cvxpy pulls scipy.optimize, .linalg, .stats anyway)
    floor = {name for _, name, _, _ in _importtime(COMMANDS['python -c "import cvxpy"'])}
    extra: dict[str, float] = {}
    for _, name, own, _ in _importtime(COMMANDS["platoon-design design --n 6"]):
        if name not in floor:
            key = ".".join(name.split(".")[:2]) if name.startswith("platoon_design") else name
            key = key.split(".")[0] if not key.startswith("platoon_design") else key
            extra[key] = extra.get(key, 0.0) + own
    rest = sum(extra.values())
    print(f"imported by 'design --n 6' beyond 'import cvxpy' (own time, one run): {rest:.3f} s")
    for name, s in sorted(extra.items(), key=lambda kv: -kv[1])[:8]:
        print(f"  {name:<30} {s:.3f}")


if __name__ == "__main__":
    main()
