"""SweepResult.to_frame: one row per task, every value the row's own (exact floats)."""

from __future__ import annotations

import math
import sys

import pytest

from platoon_design.errors import MissingDependencyError
from platoon_design.sweep import read_rows, run

pd = pytest.importorskip("pandas")


def test_frame_holds_the_rows_exactly(tmp_path):
    xi = math.sqrt(0.98)
    cfg = {"sweep": {"task": "design", "parameters": {"design.xi": [0.5, xi], "topology.n": [3]}}}
    res = run(cfg, output=tmp_path / "d.jsonl", workers=1, progress=False)
    rows = read_rows(res.output)
    df = res.to_frame()
    assert len(df) == len(rows) == res.total and res.errors == 1
    keys = list(dict.fromkeys(k for row in rows for k in row))
    assert list(df.columns) == keys
    for i, row in enumerate(rows):
        for key in keys:
            value = df[key].iloc[i]
            if row.get(key) is None:  # the error row has no outputs, ok rows no error
                assert pd.isna(value), key
            else:
                assert value == row[key], key  # exact: no float rounding on the way
    assert df.equals(res.dataframe())


def test_frame_without_pandas_raises_a_typed_error(tmp_path, monkeypatch):
    cfg = {"sweep": {"task": "design", "parameters": {"topology.n": [3]}}}
    res = run(cfg, output=tmp_path / "d.jsonl", workers=1, progress=False)
    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(MissingDependencyError, match=r"SweepResult.to_frame needs pandas"):
        res.to_frame()
