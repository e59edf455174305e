"""``platoon_design._bisect.log_bisect``: the log-scale bisection shared by the σ and θ searches."""

from __future__ import annotations

import math

import pytest

from platoon_design._bisect import log_bisect


@pytest.mark.parametrize("rtol", [1e-2, 1e-6, 1e-12])
def test_largest_point_that_holds_brackets_the_closed_form(rtol):
    lo, hi, w = log_bisect(lambda x: x * x < 2.0, 1.0, 2.0, rtol)
    assert lo * lo < 2.0 <= hi * hi  # the invariant: holds at lo, fails at hi
    assert hi / lo <= 1 + rtol
    assert lo <= math.sqrt(2.0) <= hi
    assert w is True


def test_smallest_point_that_holds_returns_the_witness_there():
    calls = []

    def holds(x):
        calls.append(x)
        return ("witness", x) if x**3 >= 10.0 else None

    lo, hi, w = log_bisect(holds, 1.0, 10.0, 1e-9, keep="hi", value=("entry", 10.0))
    assert lo**3 < 10.0 <= hi**3
    assert lo <= 10.0 ** (1 / 3) <= hi
    # the witness belongs to the last midpoint that held, i.e. to hi
    assert w == ("witness", hi)
    # geometric midpoints: each call is the geometric mean of the bracket it split
    assert calls[0] == math.sqrt(10.0)


def test_no_midpoint_holds_keeps_the_entry_witness():
    lo, hi, w = log_bisect(lambda x: False, 1.0, 16.0, 0.5, value="entry")
    assert lo == 1.0 and hi <= 1.5 and w == "entry"


def test_a_falsy_witness_other_than_none_or_false_counts_as_holding():
    # 0 and an empty list are witnesses: only None and False mean "fails"
    lo, _hi, w = log_bisect(lambda x: 0 if x < 3.0 else None, 1.0, 9.0, 1e-6)
    assert lo == pytest.approx(3.0, rel=1e-5) and w == 0
