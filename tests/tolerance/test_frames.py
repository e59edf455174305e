"""ToleranceResult.to_frame / ToleranceSweep.to_frame: the tables hold the results' own values.

Each column is compared with the field it comes from, and the bracket is re-derived from the
rows: the certified end is the weakest certified class (the largest gap over the modes, the
smallest τ₀ over the modes), the falsified end the strongest counterexample's class.
"""

from __future__ import annotations

import sys

import numpy as np
import pytest

from platoon_design.attacks import AttackBudget
from platoon_design.errors import MissingDependencyError
from platoon_design.tolerance import DwellTime, attack_tolerance, tolerance_sweep

pd = pytest.importorskip("pandas")


@pytest.fixture(scope="module")
def dwell3(bd3):
    _, gd = bd3
    return attack_tolerance(gd, attack=DwellTime(12, 88), one_step=False)


@pytest.fixture(scope="module")
def average3(bd3):
    _, gd = bd3
    return attack_tolerance(
        gd, attack=AttackBudget.paper_example1(), family="average", one_step=False
    )


def _check_evidence_rows(res, df):
    certs, ces = res.certificates, res.counterexamples
    assert len(df) == len(certs) + len(ces) > 0
    assert list(df.evidence) == ["certificate"] * len(certs) + ["counterexample"] * len(ces)
    assert list(df.status) == ["certified"] * len(certs) + ["falsified"] * len(ces)
    top, bottom = df.iloc[: len(certs)], df.iloc[len(certs) :]
    for (_, row), c in zip(top.iterrows(), certs, strict=True):
        assert row.block == c.block and row.margin == c.margin and row.rate == c.rate
        assert bool(row.valid) is c.valid is True
        assert np.isnan(row.spectral_radius) and pd.isna(row.kind)
        np.testing.assert_equal(row.eigenvalue, c.eigenvalue)
    for (_, row), ce in zip(bottom.iterrows(), ces, strict=True):
        assert row.kind == ce.kind and row.spectral_radius == ce.spectral_radius
        assert row.growth == ce.growth and row.attacked_fraction == ce.attacked_fraction
        assert np.isnan(row.margin) and pd.isna(row.valid)
    return top, bottom


def test_dwell_frame_rows_are_the_evidence(dwell3):
    res = dwell3
    df = res.to_frame()
    top, bottom = _check_evidence_rows(res, df)
    for (_, row), c in zip(top.iterrows(), res.certificates, strict=True):
        a, g = c.klass["max_attack"], c.klass["min_gap"]
        assert (row.max_attack, row.min_gap) == (a, g)
        assert row.budget == a / (a + g)
    for (_, row), ce in zip(bottom.iterrows(), res.counterexamples, strict=True):
        a, g = ce.within["max_attack"], ce.within["min_gap"]
        assert (row.max_attack, row.min_gap) == (a, g) and row.budget == a / (a + g)
    # the bracket from the rows: weakest certified class, strongest counterexample
    assert top.budget.min() == res.certified_budget
    assert top.min_gap.max() == res.certified_class["min_gap"]
    assert bottom.budget.min() == res.falsified_budget
    assert df.attrs["certified_budget"] == res.certified_budget
    assert df.attrs["falsified_budget"] == res.falsified_budget
    assert df.attrs["ratio"] == res.ratio and df.attrs["status"] == res.status
    assert df.attrs["query"] == res.query


def test_average_frame_rows_are_the_evidence(average3):
    res = average3
    df = res.to_frame()
    top, bottom = _check_evidence_rows(res, df)
    assert {"zeta0", "tau0", "F0", "f0"} <= set(df.columns) and "min_gap" not in df.columns
    for (_, row), c in zip(top.iterrows(), res.certificates, strict=True):
        assert row.budget == row.tau0 == c.klass["tau0"] and row.f0 == c.klass["f0"]
    for (_, row), ce in zip(bottom.iterrows(), res.counterexamples, strict=True):
        assert row.budget == ce.within["tau0"] and row.zeta0 == ce.within["zeta0"]
    if res.certified_budget is not None:
        assert top.budget.min() == res.certified_budget
    if len(bottom):
        assert bottom.budget.min() >= res.falsified_budget


def test_sweep_frame_one_row_per_value(bd3):
    _, gd = bd3
    values = [3.0, 3.5]
    sw = tolerance_sweep(gd, attack=DwellTime(12, 88), over="attacked_kv", values=values)
    df = sw.to_frame()
    assert list(df.columns) == [
        "attacked_kv",
        "certified",
        "falsified",
        "ratio",
        "status",
        "query_budget",
    ]
    assert list(df.attacked_kv) == values == [r.attacked_kv for r in sw.results]
    for (_, row), r in zip(df.iterrows(), sw.results, strict=True):
        np.testing.assert_equal(
            row.certified, np.nan if r.certified_budget is None else r.certified_budget
        )
        np.testing.assert_equal(
            row.falsified, np.nan if r.falsified_budget is None else r.falsified_budget
        )
        if r.ratio is not None:
            assert row.ratio == r.falsified_budget / r.certified_budget
        assert row.status == r.status and row.query_budget == r.query_budget
    assert df.attrs == {"over": "attacked_kv", "family": "dwell"}


def test_frames_without_pandas_raise_a_typed_error(dwell3, monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas -> ImportError
    with pytest.raises(MissingDependencyError, match=r"ToleranceResult.to_frame needs pandas"):
        dwell3.to_frame()
    with pytest.raises(ImportError, match=r"pip install pandas"):
        dwell3.to_frame()
