"""ρ(A − λBK) of the paper's model by the closed form, against numpy, where margins are tiny.

For long chains λ_min(H) = O(1/N²), so the true margin 1 − ρ is O(1/N²) while the closed form's
trace and determinant are both ≈ 1: forming the discriminant as tr² − 4·det loses every digit
of the margin (it reported 1 − ρ = −9e-9 for a certified N = 20 000 design). The reference
here evaluates the characteristic polynomial z² − bz + aT in exact rational arithmetic, with one
rounding (a square root) at the end.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from platoon_design import PlatoonModel, Topology, spectral_radius
from platoon_design.gains.stability import _rho_at


def _rho_exact(T: float, kp: float, kv: float, lam: float) -> float:
    """Spectral radius from exact rational arithmetic on the characteristic polynomial."""
    T, kp, kv, lam = map(Fraction, (T, kp, kv, lam))
    b, aT = lam * T * kv, lam * T * T * kp
    disc = b * b - 4 * aT
    if disc < 0:  # complex pair: |μ|² = 1 − b + aT exactly
        return float(1 - b + aT) ** 0.5 if float(1 - b + aT) > 0 else 0.0
    s = float(disc) ** 0.5  # the only rounding: one square root of an exact rational
    roots = [1 - (float(b) - s) / 2, 1 - (float(b) + s) / 2]
    if float(b) > 0:  # the small root from the product of the roots, without cancellation
        roots[0] = 1 - float(2 * aT) / (float(b) + s)
    return max(abs(r) for r in roots)


def test_matches_eigvals_on_random_gains():
    rng = np.random.default_rng(1)
    model = PlatoonModel(0.2)
    A, B = model.A, model.B
    for _ in range(500):
        kp, kv = rng.uniform(-1, 3, 2)
        lam = rng.uniform(0, 5)
        ref = max(abs(np.linalg.eigvals(A - lam * B @ np.array([[kp, kv]]))))
        assert _rho_at(model, np.array([[kp, kv]]), [lam])[0] == pytest.approx(ref, rel=1e-12)


@pytest.mark.parametrize("n", [6_000, 20_000, 200_000])
def test_margin_of_long_chains_keeps_its_digits(n):
    topo = Topology.bidirectional(n)
    K = np.array([[2.0e-8, 2.5]])
    lam = topo.lambda_min
    exact_margin = 1 - _rho_exact(0.2, 2.0e-8, 2.5, lam)
    ours = 1 - _rho_at(PlatoonModel(0.2), K, [lam])[0]
    assert exact_margin > 0
    assert ours == pytest.approx(exact_margin, rel=1e-6)
    # and the full spectral radius (both extreme eigenvalues) is below one
    assert spectral_radius(topo, None, K) < 1
