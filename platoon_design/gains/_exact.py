"""Exact rational re-check of a two-state decay certificate (long platoons, issue 23).

Used by the gain LMI of long platoons, the warm Riccati design and
:func:`~platoon_design.gains.stability.verify_certificate`, where the floating-point
``1 − μ`` keeps only ``ε/α`` relative accuracy.
"""

from __future__ import annotations

import math

__all__ = ["RATIONAL_BELOW", "rational_decay"]

#: Below this decay the floating-point ``1 − μ`` of :func:`~platoon_design.gains.synthesis._paper_decay` is replaced by the
#: exact rational decay of the stored floats (the rational decay).
RATIONAL_BELOW = 1e-6


def rational_decay(model, K, P, ends) -> float:
    """``min_λ λ_min(P − FᵀPF, P)`` for the stored floats ``K``, ``P``, ``λ`` in exact rational
    arithmetic (``fractions``), the root to 40 digits (``decimal``), rounded down.

    For a long platoon ``μ = λ_max(FᵀPF, P) = 1 − O(λ_min)`` at both ends (the best ξ
    balances them), so ``1 − μ`` in floating point keeps only ``ε/α`` relative accuracy: at
    N = 10⁵ (``α ≈ 9.3e-11``) it over-states the decay by ``2.4e-6`` relative, and no
    reformulation in ``E = F − I`` helps at ``λ_max``, where ``F`` is near a reflection.
    With ``G = P − FᵀPF`` exact, ``α`` is the smaller root of
    ``det P·α² − (g₁₁p₂₂ + g₂₂p₁₁ − 2g₁₂p₁₂)α + det G = 0``, taken as ``2c/(b + √(b² − 4ac))``.
    """
    from decimal import Decimal, localcontext
    from fractions import Fraction

    A = [[Fraction(v) for v in row] for row in model.A.tolist()]
    b = [Fraction(v) for v in model.B[:, 0].tolist()]
    k = [Fraction(v) for v in K[0].tolist()]
    p11, p12, p22 = Fraction(P[0, 0]), Fraction(P[0, 1]), Fraction(P[1, 1])
    Pm = ((p11, p12), (p12, p22))
    worst = None
    with localcontext() as ctx:
        ctx.prec = 40
        for lam in ends:
            lam = Fraction(lam)
            F = [[A[i][j] - lam * b[i] * k[j] for j in range(2)] for i in range(2)]
            PF = [[Pm[i][0] * F[0][j] + Pm[i][1] * F[1][j] for j in range(2)] for i in range(2)]
            g = [
                [Pm[i][j] - (F[0][i] * PF[0][j] + F[1][i] * PF[1][j]) for j in range(2)]
                for i in range(2)
            ]
            qa = p11 * p22 - p12 * p12
            qb = g[0][0] * p22 + g[1][1] * p11 - 2 * g[0][1] * p12
            qc = g[0][0] * g[1][1] - g[0][1] * g[1][0]

            def dec(x):
                return Decimal(x.numerator) / Decimal(x.denominator)

            disc = dec(qb * qb - 4 * qa * qc).max(Decimal(0)).sqrt()
            den = dec(qb) + disc
            alpha = 2 * dec(qc) / den if den > 0 else (dec(qb) - disc) / (2 * dec(qa))
            worst = alpha if worst is None else min(worst, alpha)
    return math.nextafter(float(worst), -math.inf)
