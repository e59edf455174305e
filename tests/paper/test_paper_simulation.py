"""platoon_design.paper.simulation: rows computed by the toolbox, honest statuses, figures."""

from __future__ import annotations

import math

import pytest

from platoon_design.paper import simulation, values


@pytest.fixture(scope="module")
def repro():
    return simulation


@pytest.fixture(scope="module")
def rows(repro):
    return repro.simulation_rows()


def test_rows_are_well_formed(rows):
    assert len(rows) == 12
    for r in rows:
        assert set(r) == {"quantity", "paper", "toolbox", "status", "why"}
        assert r["status"] in ("reproduced", "differs")
        if r["status"] == "differs":
            assert r["why"], r["quantity"]


def test_rows_hold_computed_values(repro, rows):
    static = repro.run_example1("static")
    dynamic = repro.run_example1("dynamic")
    by = {r["quantity"]: r for r in rows}
    assert by["case 1 (static): average broadcasts per vehicle in 500 steps"]["toolbox"] == round(
        static.average_count, 1
    )
    assert by["case 2 (dynamic): J = sum Q_i / (N t_c)"]["toolbox"] == round(dynamic.j_index(), 3)
    held = repro.run_example1("dynamic", control="held")
    assert by["case 2 (dynamic): Δ* (s)"]["toolbox"] == round(held.delta_star, 2)
    # the J rows explain the paper's mismatch with numbers computed from its Table I
    assert "2.736" in by["case 1 (static): J = sum Q_i / (N t_c)"]["why"]  # 1415 / (6 · 86.2)
    assert "2.242" in by["case 2 (dynamic): J = sum Q_i / (N t_c)"]["why"]  # 1173 / (6 · 87.2)
    for case, label in (("static", "case 1 (static)"), ("dynamic", "case 2 (dynamic)")):
        table = values.printed("simulation", "table_I", case)
        j_paper = sum(table) / (6 * values.value("simulation", case, "consensus"))
        assert (
            f"the paper's own Table I gives {j_paper:.3f}"
            in by[f"{label}: J = sum Q_i / (N t_c)"]["why"]
        )


def test_example2_rows_are_reproduced(rows):
    ex2 = [r for r in rows if r["quantity"].startswith("Example 2")]
    assert len(ex2) == 2 and all(r["status"] == "reproduced" for r in ex2)


def test_sigma_is_inside_the_notes_range(repro):
    # notes §4: the reference range of the static threshold, [1.6e-4, 6.3e-3]
    assert 1.6e-4 <= repro.SIGMA <= 6.3e-3
    assert math.log10(repro.SIGMA) == round(math.log10(repro.SIGMA))  # a round decade


def test_figures_are_saved(repro, tmp_path):
    static, dynamic = repro.run_example1("static"), repro.run_example1("dynamic")
    paths = repro.save_figures(
        tmp_path,
        {"static": static, "dynamic": dynamic},
        repro.run_example2(switch=False),
        repro.run_example2(switch=True),
    )
    assert len(paths) == 11
    for p in paths:
        assert p.suffix == ".png" and p.stat().st_size > 1000
