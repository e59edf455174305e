"""The vectorised frequency-domain limits (issue 22.3) against independent references.

* ``_hinf`` (dense grid + vectorised local grids) against a dense brute-force sweep refined by
  scipy's bounded scalar minimiser, and against the former golden-section route;
* ``mode_decay_limit`` (bracketing root search, cached per (K, λ)) is the smallest feasible
  point of the former bisection's grid — checked directly with the predicate — equals the
  former 34-step bisection to one grid step, and does not depend on what is cached;
* the screening's batched ``σ*`` equals ``mode_sigma_limit`` gain by gain, bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from platoon_design import PlatoonModel
from platoon_design.triggering.modal import frequency as F
from platoon_design.triggering.modal import mode_decay_limit, mode_sigma_limit

MODEL = PlatoonModel()
RNG = np.random.default_rng(2207)
#: random gains in (around) Lemma 1's window and eigenvalues spread over (0, 4)
CASES = [
    (
        np.array([[10 ** RNG.uniform(-1.3, 0.5), RNG.uniform(0.3, 2.0)]]),
        np.sort(RNG.uniform(0.1, 3.5, 5)),
    )
    for _ in range(6)
]


def _brute_hinf(K, lam, c):
    """sup over 2¹⁶ frequencies, then scipy's bounded minimiser around the best one."""
    w = np.linspace(0.0, math.pi, 2**16)
    s = F._smax(MODEL, K, np.array([[lam]]), c * np.exp(1j * w[None, :]))[0]
    k = int(np.argmax(s))
    h = math.pi / (w.size - 1)

    def f(x):
        return -float(F._smax(MODEL, K, np.array([[lam]]), np.array([[c * np.exp(1j * x)]]))[0, 0])

    r = minimize_scalar(
        f,
        bounds=(max(0.0, w[k] - h), min(math.pi, w[k] + h)),
        method="bounded",
        options={"xatol": 1e-13},
    )
    return max(float(s[k]), -r.fun)


@pytest.mark.parametrize("case", range(3))
def test_hinf_matches_a_brute_force_sweep_and_the_former_route(case):
    K, lam = CASES[case]
    rho = F._rho(MODEL, K, lam)
    c = np.minimum(1.0, rho + 0.5 * (1 - rho) + 1e-3)
    st = rho < c
    new = F._hinf(MODEL, K, lam[st], c[st])
    old = F._hinf_golden(MODEL, K, lam[st], c[st])
    ref = np.array([_brute_hinf(K, lj, cj) for lj, cj in zip(lam[st], c[st], strict=True)])
    np.testing.assert_allclose(new, ref, rtol=1e-9)
    assert np.all(new >= old * (1 - 1e-12))  # never a lower (more optimistic) estimate


@pytest.mark.parametrize("sigma", [2e-6, 4e-4])
def test_decay_limit_is_the_smallest_feasible_grid_point(sigma):
    """The predicate decides, at the answer and one grid step below it."""
    for K, lam in CASES[:4]:
        F._cache.clear()
        a = mode_decay_limit(K, lam, sigma=sigma, model=MODEL)
        ref = F._decay_limit_bisect(MODEL, K, lam, sigma, hinf=F._hinf)
        assert np.array_equal(np.isfinite(a), np.isfinite(ref))
        ok = np.isfinite(a)
        if not ok.any():
            continue
        rho = F._rho(MODEL, K, lam[ok])
        lo0 = rho * (1 + 1e-12)
        width = (1 - lo0) * 2.0**-34
        c = np.sqrt(1 - a[ok])
        # one grid step of the former bisection, and the predicate at the answer / below it
        np.testing.assert_allclose(c, np.sqrt(1 - ref[ok]), rtol=0, atol=1.01 * width.max())
        assert np.all(sigma * F._hinf(MODEL, K, lam[ok], c) ** 2 < 1)
        below = c - width
        inside = below > lo0
        assert np.all(sigma * F._hinf(MODEL, K, lam[ok][inside], below[inside]) ** 2 >= 1)


def test_decay_limit_does_not_depend_on_the_cache():
    """A σ computed cold equals the same σ computed after a bisection's worth of others."""
    K, lam = CASES[0]
    sigmas = list(np.geomspace(1e-6, 1e-3, 5))
    F._cache.clear()
    cold = {s: mode_decay_limit(K, lam, sigma=s, model=MODEL) for s in sigmas[::-1]}
    for s in sigmas:
        F._cache.clear()
        np.testing.assert_array_equal(mode_decay_limit(K, lam, sigma=s, model=MODEL), cold[s])
    # the returned array is a copy: writing to it does not poison the cache
    out = mode_decay_limit(K, lam, sigma=sigmas[2], model=MODEL)
    out[:] = 7.0
    np.testing.assert_array_equal(
        mode_decay_limit(K, lam, sigma=sigmas[2], model=MODEL), cold[sigmas[2]]
    )


def test_batched_sigma_limits_equal_the_gain_by_gain_closed_form():
    lam = CASES[0][1]
    Ks = np.array([K.ravel() for K, _ in CASES] + [[0.05, 100.0]])  # the last: unstable
    for alpha in (0.0, 0.004):
        batch = F._sigma_limits(MODEL, Ks, lam, alpha)
        each = np.stack(
            [mode_sigma_limit(K.reshape(1, 2), lam, model=MODEL, alpha=alpha) for K in Ks]
        )
        np.testing.assert_array_equal(batch, each)
    assert np.all(batch[-1] == 0.0) and (batch[:-1] > 0).sum() >= 10  # not vacuous


def test_decay_limit_returns_for_a_mode_at_the_pole():
    """A mode with ``1 − ρ`` below ``2³⁴`` ulps of 1 (BD, N = 1000, Riccati gain: λ_min =
    2.5·10⁻⁶) has a grid step finer than the floats; the root search looped for ever there
    (``mode_decay_limit`` on BD1000 did not return in 10 min; ``co_design`` timed out in the
    acceptance matrix). Run in a subprocess with a bound; the answer is a feasible point that
    the former 34-step bisection does not beat by more than one grid step of one ulp."""
    import subprocess
    import sys

    code = (
        "import numpy as np, json\n"
        "from platoon_design import PlatoonModel, Topology, design_gains\n"
        "from platoon_design.triggering.modal import frequency as F, mode_decay_limit\n"
        "top = Topology.bidirectional(1000); gd = design_gains(top, PlatoonModel(0.2))\n"
        "lam = np.sort(np.asarray(top.eigenvalues))[:3]\n"
        "a = mode_decay_limit(gd, lam, sigma=1e-6)\n"
        "K = np.asarray(gd.K, float)\n"
        "print(json.dumps({'a': a.tolist(), 'lam': lam.tolist(), 'K': K.tolist()}))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    )
    import json

    got = json.loads(out.stdout.strip().splitlines()[-1])
    a, lam, K = np.array(got["a"]), np.array(got["lam"]), np.array(got["K"])
    rho = F._rho(MODEL, K, lam)
    assert np.all(1 - rho < 2.0**34 * np.spacing(1.0))  # the case: a grid finer than floats
    ok = np.isfinite(a)
    assert ok.any()
    c = np.sqrt(1 - a[ok])
    assert np.all(1e-6 * F._hinf(MODEL, K, lam[ok], c) ** 2 < 1)
    ref = F._decay_limit_bisect(MODEL, K, lam[ok], 1e-6, hinf=F._hinf)
    assert np.all(a[ok] <= ref + 4 * np.spacing(1.0))
