"""``platoon_design._bisect``: the one bisection loop and its log-scale and integer front ends."""

from __future__ import annotations

import math

import pytest

from platoon_design._bisect import bisect, int_bisect, log_bisect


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


# ---------------------------------------------------------------------------- one loop
def _reference(holds, lo, hi, more, split, keep, value=None):
    """The loop both helpers wrote out before :func:`bisect` (independent reference)."""
    calls = []
    while more(lo, hi):
        mid = split(lo, hi)
        calls.append(mid)
        w = holds(mid)
        ok = w is not None and w is not False
        if ok:
            value = w
        if ok == (keep == "lo"):
            lo = mid
        else:
            hi = mid
    return (lo, hi, value), calls


def _recorded(fn, holds, *args, **kw):
    calls = []

    def h(x):
        calls.append(x)
        return holds(x)

    return fn(h, *args, **kw), calls


@pytest.mark.parametrize("keep", ["lo", "hi"])
def test_log_bisect_evaluates_the_same_midpoints_as_the_written_out_loop(keep):
    def holds(x):
        return (x < 7.3) == (keep == "lo") or None

    got = _recorded(log_bisect, holds, 1.0, 50.0, 1e-8, keep=keep, value="entry")
    ref = _reference(holds, 1.0, 50.0, lambda a, b: b / a > 1 + 1e-8,
                     lambda a, b: math.sqrt(a * b), keep, "entry")  # fmt: skip
    assert got == ref
    assert len(got[1]) == math.ceil(math.log2(math.log(50.0) / math.log1p(1e-8)))


@pytest.mark.parametrize("keep", ["lo", "hi"])
def test_int_bisect_evaluates_the_same_midpoints_as_the_written_out_loop(keep):
    def holds(g):
        return [g] if (g <= 613) == (keep == "lo") else None

    got = _recorded(int_bisect, holds, 0, 4096, keep=keep)
    ref = _reference(holds, 0, 4096, lambda a, b: b - a > 1, lambda a, b: (a + b) // 2, keep)
    assert got == ref
    assert len(got[1]) == 12  # 4096 = 2**12: one midpoint per halving
    assert got[0][:2] == (613, 614)  # holds at 613 and fails at 614, or the reverse


def test_max_steps_caps_the_midpoints_and_leaves_the_bracket_there():
    calls = []

    def holds(x):
        calls.append(x)
        return x < 0.3

    lo, hi, w = bisect(holds, 0.0, 1.0, split=lambda a, b: 0.5 * (a + b),
                       more=lambda a, b: b - a > 0.0, max_steps=3)  # fmt: skip
    assert calls == [0.5, 0.25, 0.375]
    assert (lo, hi, w) == (0.25, 0.375, True)


def test_an_empty_bracket_evaluates_nothing():
    called = []
    out = bisect(called.append, 2.0, 1.0, split=lambda a, b: a, more=lambda a, b: b > a)
    assert out == (2.0, 1.0, None) and called == []
