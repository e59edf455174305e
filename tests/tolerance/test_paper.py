"""The paper's Example 1 budget row (tolerance.paper)."""

from __future__ import annotations

import json

import pytest


def test_paper_budget_row_classifies_example1():
    """The reproduction-page row: the paper's budget 0.14, with the evidence (about 7 s)."""
    from platoon_design.tolerance import paper_budget_row

    row = paper_budget_row()
    json.dumps(row)
    assert row["status"] == "falsified"
    avg = row["average"]
    assert avg["query"]["tau0"] == pytest.approx(0.14)
    assert avg["query"]["zeta0"] == pytest.approx(3.0 + 0.4 * 4.0)
    assert avg["falsified_budget"] <= 0.14
    assert 0 < avg["certified_budget"] < avg["falsified_budget"]
    strong = [c for c in avg["counterexamples"] if c["within"] == avg["query"]]
    assert strong and strong[0]["spectral_radius"] > 1.0
    # the attack budget itself (no latching) and the dwell reading are certified
    assert row["attack_budget"]["status"] == "certified"
    assert row["attack_budget"]["certified_budget"] >= 0.12
    assert row["dwell"]["status"] == "certified"
    assert row["dwell"]["query"] == {"max_attack": 14, "min_gap": 86}
    assert row["one_step_limit"] < 0.14
