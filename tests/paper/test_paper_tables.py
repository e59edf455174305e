"""platoon_design.paper: the reproduction tables, their published references, their statuses."""

from __future__ import annotations

import json
import math
import pathlib

import pytest

from platoon_design import Topology, design_gains, paper
from platoon_design.paper import values
from platoon_design.tolerance import paper_budget_row

PACKAGE = pathlib.Path(paper.__file__).parent


@pytest.fixture(scope="module")
def design():
    return {r["quantity"]: r for r in paper.design_rows()}


def test_design_rows_statuses(design):
    assert design["K from (16)"]["status"] == "reproduced"
    assert design["λ1(H), BD"]["status"] == "reproduced"
    assert design["Lemma 1 bound, switched"]["status"] == "differs"  # 3.83225 vs 3.85
    assert design["Lemma 1 bound, BD"]["status"] == "rounding"  # 2.66447 vs 2.67
    assert "1.0313 (H)" in design["(13) right side"]["toolbox"]
    assert "1.1099" in design["(13) right side"]["toolbox"]
    text = paper.format_table(list(design.values()), title="t")
    assert "0.125942" in text
    # the switched topology's λmax in the why text is computed: (3 + √5)/2
    assert f"λmax = {(3 + 5**0.5) / 2:.3f}" in design["Lemma 1 bound, switched"]["why"]


def test_paper_column_is_the_published_text(design):
    g = values.printed
    assert design["K from (16)"]["paper"] == "[" + ", ".join(g("gains", "K")) + "]"
    assert design["λN(H), BD"]["paper"] == g("gains", "lambda_max_bd")
    lo, hi = g("gains", "window_15")
    assert design["(15) window on λi"]["paper"] == f"{lo} < λi < {hi}"


def test_published_values_ship_as_data():
    data = json.loads((PACKAGE / "published.json").read_text(encoding="utf-8"))
    assert set(data) == {"_about", "gains", "triggering", "simulation"}
    assert paper.published() == {k: v for k, v in data.items() if k != "_about"}
    assert values.value("triggering", "Gamma") == float(data["triggering"]["Gamma"])
    assert values.decimals(data["triggering"]["Gamma"]) == 4  # the printed trailing zero counts
    # Table I is a list of six integer counts per scheme
    for scheme in ("static", "dynamic"):
        counts = data["simulation"]["table_I"][scheme]
        assert len(counts) == 6 and all(isinstance(c, int) for c in counts)
    with pytest.raises(KeyError, match="no published figure 'gains/nope'"):
        values.printed("gains", "nope")


@pytest.mark.parametrize(
    ("text", "x", "ok"),
    [
        ("2.67", 2.67 + 0.005, True),  # half a unit of the last digit (tie, inclusive)
        ("2.67", 2.67 + 0.0051, False),
        ("0.0750", 0.07505, True),
        ("0.0750", 0.07506, False),
        ("3", 3.4, True),
        ("3", 3.6, False),
        ("1.5", math.nan, False),
        ("1.5", None, False),
    ],
)
def test_agrees_uses_the_printed_digits(text, x, ok):
    assert values.agrees(text, x) is ok


def test_tolerance_rows_on_a_small_platoon():
    row = paper_budget_row(gain_design=design_gains(Topology.bidirectional(3), xi=0.98**0.5))
    rows = paper.tolerance_rows(row)
    assert [r["status"] for r in rows][:4] == [
        row["status"],
        row["average"]["status"],
        row["attack_budget"]["status"],
        row["dwell"]["status"],
    ]
    bound = values.printed("triggering", "ratio")
    assert rows[1]["paper"] == f"< {bound}" and rows[4]["paper"] == bound
    q = row["dwell"]["query"]
    assert rows[3]["quantity"].startswith(f"dwell reading D({q['max_attack']}, {q['min_gap']})")


def test_part_rows_rejects_an_unknown_part():
    with pytest.raises(ValueError, match="part must be one of 'design', 'triggering'"):
        paper.part_rows("tables")
    assert paper.PARTS == tuple(paper.TITLES)


def test_tables_fit_a_screen_and_the_summary_counts_every_row():
    """No printed line is wider than 100 characters; the summary's counts add up to the rows
    and every status is classified (issue 23: lines reached 885 characters)."""
    import re

    # the design part (fast) is wide enough to need the record layout; a synthetic second
    # part holds every status label the paper modules use
    tables = {"design": paper.part_rows("design")}
    labels = [
        "reproduced",
        "not reproducible",
        "printed swapped",
        "arithmetic only",
        "holds, on other grounds",
        "not supported",
        "computed",
        "differs as written",
    ]
    tables["triggering"] = [paper.rows.row(f"q{i}", "1", "2", s, "w " * 60) for i, s in
                            enumerate(labels)]  # fmt: skip
    for part, rows in tables.items():
        text = paper.format_table(rows, title=paper.TITLES[part])
        assert max(len(line) for line in text.splitlines()) <= 100
        for r in rows:  # nothing is cut: every word of every cell is printed
            for word in str(r["why"]).split():
                assert word in text
    text = paper.summary(tables)
    assert max(len(line) for line in text.splitlines()) <= 100
    from platoon_design.paper.rows import status_class

    assert all(status_class(r["status"]) != "other" for rows in tables.values() for r in rows)
    flat = " ".join(text.split())
    for part, rows in tables.items():
        counted = sum(
            int(k) for k in re.findall(r" (\d+)[),]", flat.split(f"{part}:")[1].split(":")[0])
        )
        assert counted == len(rows), (part, counted, len(rows))
