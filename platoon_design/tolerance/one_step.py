r"""One-step quadratic certificates and their spectral limit, for comparison with the bracket.

A one-step certificate is a single quadratic ``V`` that decays on safe steps and grows by
a fixed factor on attacked ones; :func:`one_step_budget` gives the best such budget found
(mode-wise ``P``) and the limit no quadratic ``V`` can beat.
"""

from __future__ import annotations

import math

import numpy as np

from .._checks import check_type
from ..attacks import GainAttack
from ..gains.synthesis import GainDesign
from ._context import loops_for
from ._loops import Loops, pnorm_sq, spectral_radius

__all__ = ["one_step_budget"]


def _one_step_block(S: np.ndarray, G: np.ndarray) -> float:
    """Best one-step budget ``ln(1/μ_S)/(ln(1/μ_S) + ln μ_G)`` over 2×2 ``P`` (grid + simplex)."""
    from scipy.optimize import minimize

    def budget(x, y):
        L = np.zeros((*np.broadcast(x, y).shape, 2, 2))
        L[..., 0, 0] = 1.0
        L[..., 1, 0] = x
        L[..., 1, 1] = np.exp(y)
        P = L @ np.swapaxes(L, -1, -2)
        muS = pnorm_sq(S, P, P)
        muG = pnorm_sq(G, P, P)
        with np.errstate(divide="ignore", invalid="ignore"):
            a = -np.log(muS)
            r = np.where(muG <= 1.0, 1.0, a / (a + np.log(muG)))
        return np.where(muS < 1.0, r, 0.0)

    xs = np.concatenate([-np.logspace(-2, 3, 60)[::-1], [0.0], np.logspace(-2, 3, 60)])
    ys = np.linspace(-8.0, 8.0, 81)
    X, Y = np.meshgrid(xs, ys)
    R = budget(X, Y)
    k = int(np.argmax(R))
    x0 = np.array([X.flat[k], Y.flat[k]])
    res = minimize(
        lambda z: -float(budget(z[0], z[1])),
        x0,
        method="Nelder-Mead",
        options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 2000},
    )
    return float(max(R.flat[k], -res.fun))


def one_step_budget(
    gain_design: GainDesign, *, attack: GainAttack | None = None
) -> tuple[float, float]:
    """Best one-step quadratic budget (mode-wise ``P``) and the spectral limit of any such.

    A one-step certificate ``V(Sx) ≤ (1 − α)V(x)``, ``V(Gx) ≤ (1 + γ)V(x)`` certifies every
    schedule whose long-run attacked fraction is below ``ln(1/(1−α))/(ln(1/(1−α)) +
    ln(1+γ))``; since ``1 − α ≥ ρ(S)²`` and ``1 + γ ≥ ρ(G)²``, no quadratic ``V`` beats
    ``ln(1/ρ(S)²)/(ln(1/ρ(S)²) + ln ρ(G)²)``. Every follower is attacked (modal form); the
    best ``P`` of each mode is found on a grid refined by Nelder–Mead (any ``P`` gives a
    valid lower bound, computed with numpy).

    Parameters
    ----------
    gain_design : GainDesign
    attack : GainAttack, optional
        The attacked gain (default ``k_v = 3.25``); its targets must be all followers.

    Returns
    -------
    budget, limit : float
        The best one-step budget found and the spectral limit of any one-step certificate.

    Examples
    --------
    >>> from platoon_design import Topology, design_gains
    >>> r, limit = one_step_budget(design_gains(Topology.bidirectional(6), xi=0.98 ** 0.5))
    >>> round(limit, 4), bool(0.026 < r <= limit)
    (0.0267, True)
    """
    check_type("gain_design", gain_design, GainDesign)
    ga = GainAttack() if attack is None else check_type("attack", attack, GainAttack)
    loops, _method, _Kg, _s = loops_for(gain_design, ga, "modal", 0.0, 0)
    r1, lim = _one_step_loops(loops)
    return float(r1), float(lim)


def _one_step_loops(loops: Loops) -> tuple[float | None, float | None]:
    if not loops.modal:
        return None, None
    best, limit = 1.0, 1.0
    for b in range(loops.blocks):
        S, G = loops.S[b], loops.G[b]
        rs, rg = float(spectral_radius(S)), float(spectral_radius(G))
        if rs >= 1.0:
            return 0.0, 0.0
        if rg > 1.0:  # G Schur: no spectral limit from this mode
            a = -2.0 * math.log(rs)
            limit = min(limit, a / (a + 2.0 * math.log(rg)))
        best = min(best, _one_step_block(S, G))
    return best, limit
