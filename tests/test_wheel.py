"""``platoon-design reproduce`` runs from an installed wheel, outside the source checkout.

The wheel is built offline from a copy of the sources (``pip wheel --no-deps
--no-build-isolation``: the build backend of this environment, no download), installed into a
fresh virtual environment whose only other path is this environment's ``site-packages`` (for
numpy, cvxpy, … — but not its editable ``platoon_design``), and the command runs from an
empty temporary folder. About 20 s.
"""

from __future__ import annotations

import json
import os
import pathlib
import shutil
import subprocess
import sys
import sysconfig
import venv

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _run(cmd, cwd, env=None, timeout=300):
    r = subprocess.run(
        [str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout
    )
    assert r.returncode == 0, f"{cmd[:3]} failed:\n{r.stdout[-2000:]}\n{r.stderr[-4000:]}"
    return r


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        if (ROOT / name).exists():
            shutil.copy2(ROOT / name, src / name)
    shutil.copytree(
        ROOT / "platoon_design",
        src / "platoon_design",
        ignore=shutil.ignore_patterns("__pycache__", "*.pyc"),
    )
    dist = tmp / "dist"
    pip = [sys.executable, "-m", "pip"]
    quiet = ["--disable-pip-version-check", "--no-input", "-q"]
    _run([*pip, "wheel", *quiet, "--no-deps", "--no-build-isolation", "-w", dist, src], src)
    (wheel,) = dist.glob("platoon_design-*.whl")
    env_dir = tmp / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    py = env_dir / "bin" / "python"
    purelib = _run([py, "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"], tmp)
    # this environment's packages as a plain path entry: its .pth files (the editable
    # install's finder among them) are not processed, so platoon_design comes from the wheel
    site = pathlib.Path(purelib.stdout.strip())
    (site / "project_deps.pth").write_text(sysconfig.get_path("purelib") + "\n")
    _run([*pip, "--python", py, "install", *quiet, "--no-deps", "--no-index", wheel], tmp)
    return env_dir, site


def _env():
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    env["MPLBACKEND"] = "Agg"
    return env


def test_the_package_comes_from_the_wheel(installed, tmp_path):
    env_dir, site = installed
    r = _run(
        [
            env_dir / "bin" / "python",
            "-c",
            "import platoon_design.paper as p, pathlib; print(pathlib.Path(p.__file__).parent)",
        ],
        tmp_path,
        env=_env(),
    )
    where = pathlib.Path(r.stdout.strip())
    assert where == site / "platoon_design" / "paper"
    assert (where / "published.json").is_file()
    assert ROOT not in where.parents


def test_reproduce_tolerance_from_the_wheel(installed, tmp_path):
    env_dir, _ = installed
    exe = env_dir / "bin" / "platoon-design"
    out = tmp_path / "rows.json"
    r = _run([exe, "reproduce", "--part", "tolerance", "--output", out], tmp_path, env=_env())
    assert "The Example 1 budget, bracketed" in r.stdout
    rows = json.loads(out.read_text())["tables"]["tolerance"]
    published = json.loads(
        (ROOT / "platoon_design" / "paper" / "published.json").read_text(encoding="utf-8")
    )
    bound = published["triggering"]["ratio"]
    assert len(rows) == 5
    assert rows[1]["paper"] == f"< {bound}" and rows[4]["paper"] == bound
    assert {r["status"] for r in rows} <= {"certified", "falsified", "open", "computed"}
    for row in rows:
        assert row["quantity"] in r.stdout
