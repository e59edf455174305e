"""platoon_design._checks: the shared validators, each shown to accept and to reject."""

from __future__ import annotations

import math

import numpy as np
import pytest

from platoon_design import _checks as C


def test_same_gain_tolerance_is_relative_1e_9():
    K = np.array([[0.1259, 2.5]])
    assert C.GAIN_RTOL == 1e-9
    assert C.same_gain(K, K.copy())
    assert C.same_gain(K, K * (1 + 0.5e-9))
    assert not C.same_gain(K, K * (1 + 2e-9))
    assert C.same_gain(K, K.ravel())  # (1, 2) and (2,) are the same gain
    assert not C.same_gain(K, np.array([[0.1259, 2.5, 0.0]]))
    assert not C.same_gain([[0.0, 1.0]], [[1e-300, 1.0]])  # atol = 0: relative only


def test_check_same_gain_message_and_template():
    C.check_same_gain([[1.0, 2.0]], [[1.0, 2.0]], name="triggering")
    with pytest.raises(
        ValueError,
        match=r"triggering was certified for K=\[1.0, 2.0\], but the gain is K=\[1.0, 2.5\]",
    ):
        C.check_same_gain([[1.0, 2.0]], [[1.0, 2.5]], name="triggering")
    with pytest.raises(ValueError, match=r"^x: \[1.0, 2.0\] vs \[1.0, 3.0\]$"):
        C.check_same_gain([1.0, 2.0], [1.0, 3.0], name="x", message="{name}: {a} vs {b}")


@pytest.mark.parametrize(
    ("value", "kwargs", "exc", "match"),
    [
        ("a", {}, TypeError, "x must be a real number, got str"),
        (True, {}, TypeError, "got bool"),
        (math.nan, {}, ValueError, "x must be finite"),
        (math.inf, {}, ValueError, "x must be finite"),
        (-1.0, {"low": 0.0}, ValueError, "x must be >= 0.0"),
        (0.0, {"low": 0.0, "low_open": True}, ValueError, "x must be > 0.0"),
        (2.0, {"high": 1.0}, ValueError, "x must be <= 1.0"),
        (1.0, {"high": 1.0, "high_open": True}, ValueError, "x must be < 1.0"),
    ],
)
def test_check_real_rejects(value, kwargs, exc, match):
    with pytest.raises(exc, match=match):
        C.check_real("x", value, **kwargs)


def test_check_real_accepts():
    assert C.check_real("x", 1) == 1.0 and isinstance(C.check_real("x", 1), float)
    assert C.check_real("x", np.float64(0.5), low=0.0, high=1.0) == 0.5
    assert C.check_real("x", np.array(0.25)) == 0.25
    assert C.check_real("x", None, allow_none=True) is None
    assert C.check_real("x", 0.0, low=0.0) == 0.0  # closed end accepted


def test_check_int():
    assert C.check_int("n", np.int64(3), low=1) == 3
    with pytest.raises(TypeError, match="n must be an integer, got float"):
        C.check_int("n", 3.0)
    with pytest.raises(TypeError, match="got bool"):
        C.check_int("n", True)
    with pytest.raises(ValueError, match="n must be >= 1, got 0"):
        C.check_int("n", 0, low=1)
    with pytest.raises(ValueError, match="n must be <= 5, got 6"):
        C.check_int("n", 6, high=5)


def test_check_choice_and_type():
    assert C.check_choice("m", "a", ("a", "b")) == "a"
    with pytest.raises(ValueError, match=r"m must be one of \('a', 'b'\), got 'c'"):
        C.check_choice("m", "c", ("a", "b"))
    with pytest.raises(TypeError, match="m must be a string"):
        C.check_choice("m", 1, ("a", "b"))
    assert C.check_type("t", 1, int) == 1
    assert C.check_type("t", None, int, allow_none=True) is None
    with pytest.raises(TypeError, match="t must be int or str, got float"):
        C.check_type("t", 1.0, (int, str))


def test_as_array():
    a = C.as_array("P", [[1.0, 2.0], [2.0, 1.0]], shape=(2, None), symmetric=True)
    assert a.shape == (2, 2)
    with pytest.raises(ValueError, match=r"P must have shape \(3, any\), got \(2, 2\)"):
        C.as_array("P", a, shape=(3, None))
    with pytest.raises(ValueError, match="P must be symmetric"):
        C.as_array("P", [[1.0, 2.0], [2.1, 1.0]], symmetric=True)
    with pytest.raises(ValueError, match="P must contain only finite values"):
        C.as_array("P", [1.0, math.nan])
    with pytest.raises(TypeError, match="P must be array-like of float64"):
        C.as_array("P", ["a", "b"])
    assert C.as_array("P", [1.0, math.nan], finite=False).shape == (2,)
