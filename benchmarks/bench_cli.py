"""Start-up time of the command line: ``platoon-design --help`` and a small ``design``.

Each command runs ``--repeats`` times as a fresh process (``python -m platoon_design.cli``,
what the ``platoon-design`` script runs); the baseline, ``python -c pass``, runs as often in
the same session, interleaved, so background load affects both alike. Printed: the median
wall time of each, its ratio to the baseline, and the target of issue 16.1
(``--help`` < 0.5 s, a small ``design`` < 1.5 s), with the import-time share of the heaviest
packages for ``--help`` (``python -X importtime``).

Run: ``.venv/bin/python benchmarks/bench_cli.py [--repeats 7]``.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time

COMMANDS = {
    "python -c pass (baseline)": [sys.executable, "-c", "pass"],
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
}
TARGETS = {"platoon-design --help": 0.5, "platoon-design design --n 4 --xi 0.99": 1.5}


def _time(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, check=False)
    dt = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({r.returncode}):\n{r.stderr}")
    return dt


def _heaviest_imports(cmd: list[str], k: int = 5) -> list[tuple[str, float]]:
    r = subprocess.run([cmd[0], "-X", "importtime", *cmd[1:]], capture_output=True, text=True)
    rows = []
    for line in r.stderr.splitlines():
        if not line.startswith("import time:") or "|" not in line:
            continue
        _, cum, raw = line[len("import time:") :].split("|")
        if cum.strip().isdigit() and not raw[1:].startswith(" "):  # top-level imports only
            rows.append((raw.strip(), int(cum) / 1e6))
    return sorted(rows, key=lambda r: -r[1])[:k]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    times: dict[str, list[float]] = {name: [] for name in COMMANDS}
    for _ in range(args.repeats):
        for name, cmd in COMMANDS.items():  # interleaved: same background load
            times[name].append(_time(cmd))
    base = statistics.median(times["python -c pass (baseline)"])
    print(f"{'command':<40} {'median s':>9} {'x baseline':>11} {'target s':>9}")
    for name, ts in times.items():
        med = statistics.median(ts)
        target = TARGETS.get(name)
        mark = "" if target is None else f"{target:>9.2f} {'ok' if med < target else 'MISSED'}"
        print(f"{name:<40} {med:>9.3f} {med / base:>11.1f} {mark}")
    print("\nheaviest top-level imports of 'platoon-design --help' (cumulative s):")
    for name, s in _heaviest_imports(COMMANDS["platoon-design --help"]):
        print(f"  {name:<30} {s:.3f}")


if __name__ == "__main__":
    main()
