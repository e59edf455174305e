"""The mutation probe's machinery (``tools/mutate.py``), without running any mutant.

Every mutation's snippet occurs exactly once in the current package (so the probe still
mutates what it claims to), differs from its replacement, and names test files that exist;
applying and restoring a mutation on a copy leaves the file byte-identical; the copy is what
the probe's subprocesses import; the repository's own files are never touched.
"""

from __future__ import annotations

import hashlib
import importlib.util
import pathlib
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent


def _load():
    spec = importlib.util.spec_from_file_location("_mutate_tool", ROOT / "tools" / "mutate.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


mutate = _load()
NAMES = [m.name for m in mutate.MUTATIONS]


def _sha(path: pathlib.Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_names_are_unique_and_cover_the_issue():
    assert len(set(NAMES)) == len(NAMES)
    # the six of issue 12 plus the resume logic's, each present at least once
    for prefix in (
        "trigger-recheck",
        "bb-structure",
        "static-rule",
        "gain-recheck",
        "lemma1",
        "tolerance-",
        "sweep-",
    ):
        assert any(n.startswith(prefix) for n in NAMES), prefix


@pytest.mark.parametrize("m", mutate.MUTATIONS, ids=NAMES)
def test_snippet_occurs_exactly_once_in_the_current_package(m):
    assert m.path.startswith("platoon_design/")
    assert m.find != m.replace
    assert mutate.count(m) == 1, f"{m.name}: update the snippet in tools/mutate.py"
    for t in m.tests:
        assert (ROOT / t.split("::")[0]).is_file(), t


@pytest.mark.parametrize("m", mutate.MUTATIONS, ids=NAMES)
def test_apply_and_restore_are_byte_identical_on_a_copy(m, tmp_path):
    src = ROOT / m.path
    before = _sha(src)
    dst = tmp_path / m.path
    dst.parent.mkdir(parents=True)
    dst.write_bytes(src.read_bytes())
    text = src.read_text(encoding="utf-8")
    original = mutate.apply(m, tmp_path)
    mutated = dst.read_bytes().decode("utf-8")
    assert mutated == text.replace(m.find, m.replace) != text
    if "njit" in text:  # numba's cache of a compiled file is keyed by (mtime, size)
        assert len(mutated.encode()) != len(original)
    mutate.restore(m, tmp_path, original)
    assert dst.read_bytes() == src.read_bytes()
    assert _sha(src) == before  # the repository's file is untouched


def test_apply_refuses_a_missing_or_repeated_snippet(tmp_path):
    m = mutate.Mutation("x", "platoon_design/x.py", "a = 1", "a = 2", ("tests",))
    f = tmp_path / m.path
    f.parent.mkdir(parents=True)
    for text in ("b = 1\n", "a = 1\na = 1\n"):
        f.write_text(text)
        with pytest.raises(LookupError, match="not once"):
            mutate.apply(m, tmp_path)
        assert f.read_text() == text


def test_copy_holds_the_package_and_tests_and_is_what_gets_imported(tmp_path):
    copy = mutate.make_copy(tmp_path / "repo")
    for rel in ("platoon_design/__init__.py", "pyproject.toml", "tests/conftest.py"):
        assert (copy / rel).read_bytes() == (ROOT / rel).read_bytes()
    mutate.check_import(copy, sys.executable)
