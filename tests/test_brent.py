"""``_brent.fminbound`` is SciPy's bounded Brent method, bit for bit (the reference here)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from platoon_design._brent import fminbound

FUNCS = [
    lambda x: (x - 0.3) ** 2,
    lambda x: -math.sin(3 * x) * math.exp(-x),
    lambda x: abs(x - 0.71),  # kink: golden steps
    lambda x: math.inf if x > 0.9 else -(x**0.5) * (1 - x) ** 2,  # infinite on part
    lambda x: 1.0,  # flat
    lambda x: x,  # minimum at the lower end
    lambda x: -x,  # minimum at the upper end
]


@pytest.mark.parametrize("k", range(len(FUNCS)))
@pytest.mark.parametrize("bounds", [(0.0, 1.0), (0.12, 0.99987), (1e-9, 1e-3)])
@pytest.mark.parametrize("xatol", [1e-5, 1e-10])
def test_same_x_as_scipy_bounded(k, bounds, xatol):
    f = FUNCS[k]
    ref = minimize_scalar(f, bounds=bounds, method="bounded", options={"xatol": xatol})
    assert fminbound(f, *bounds, xatol=xatol) == float(ref.x)


def test_random_quartics_and_maxiter():
    rng = np.random.default_rng(0)
    for _ in range(50):
        c = rng.normal(size=5)
        f = lambda x, c=c: float(np.polyval(c, x))  # noqa: E731
        lo, hi = sorted(rng.uniform(-2, 2, 2))
        ref = minimize_scalar(f, bounds=(lo, hi), method="bounded", options={"xatol": 1e-8})
        assert fminbound(f, lo, hi, xatol=1e-8) == float(ref.x)
    ref = minimize_scalar(FUNCS[1], bounds=(0, 1), method="bounded", options={"maxiter": 3})
    assert fminbound(FUNCS[1], 0.0, 1.0, maxiter=3) == float(ref.x)


def test_bad_bounds():
    with pytest.raises(ValueError, match="finite"):
        fminbound(FUNCS[0], 0.0, math.inf)
    with pytest.raises(ValueError, match="exceeds"):
        fminbound(FUNCS[0], 1.0, 0.0)
