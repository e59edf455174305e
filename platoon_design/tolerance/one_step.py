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
from ._loops import Loops, balance, pnorm_sq, spectral_radius

__all__ = ["one_step_budget"]


def _mu2(M: np.ndarray, x, e):
    """``λ_max(MᵀPM, P)`` for ``P = LLᵀ``, ``L = [[1, 0], [x, e]]`` (closed form, 2×2).

    ``= ‖LᵀML⁻ᵀ‖₂²``: with ``Y = LᵀML⁻ᵀ``, ``‖Y‖₂² = (f + √(f² − 4 det²))/2``, ``f = ‖Y‖_F²``
    and ``det Y = det M``. Works on arrays ``x, e`` and on Python floats (the simplex).
    """
    a, b, c, d = (float(v) for v in M.ravel())
    det = a * d - b * c
    y11 = a + x * c
    y21 = e * c
    y12 = (b + x * d - x * y11) / e
    y22 = d - x * c
    f = y11 * y11 + y21 * y21 + y12 * y12 + y22 * y22
    disc = f * f - 4.0 * det * det
    if isinstance(f, float):
        return 0.5 * (f + math.sqrt(max(disc, 0.0)))
    return 0.5 * (f + np.sqrt(np.maximum(disc, 0.0)))


def _one_step_block(S: np.ndarray, G: np.ndarray) -> float:
    """Best one-step budget ``ln(1/μ_S)/(ln(1/μ_S) + ln μ_G)`` over 2×2 ``P`` (grid + simplex).

    ``P = LLᵀ``, ``L = [[1, 0], [x, eʸ]]`` (the budget is scale-invariant); ``μ`` in closed
    form (:func:`_mu2`), checked against :func:`~platoon_design.tolerance._loops.pnorm_sq`
    in the tests.
    """
    from scipy.optimize import minimize

    def grid_budget(x, y):
        e = np.exp(y)
        muS, muG = _mu2(S, x, e), _mu2(G, x, e)
        with np.errstate(divide="ignore", invalid="ignore"):
            a = -np.log(muS)
            r = np.where(muG <= 1.0, 1.0, a / (a + np.log(muG)))
        return np.where(muS < 1.0, r, 0.0)

    def budget(z) -> float:
        x, y = float(z[0]), float(z[1])
        if not -700.0 < y < 700.0:
            return 0.0
        e = math.exp(y)
        muS, muG = _mu2(S, x, e), _mu2(G, x, e)
        if not muS < 1.0:
            return 0.0
        if muG <= 1.0:
            return 1.0
        a = -math.log(muS)
        return a / (a + math.log(muG))

    xs = np.concatenate([-np.logspace(-2, 3, 60)[::-1], [0.0], np.logspace(-2, 3, 60)])
    ys = np.linspace(-8.0, 8.0, 81)
    X, Y = np.meshgrid(xs, ys)
    R = grid_budget(X, Y)
    k = int(np.argmax(R))
    x0 = np.array([X.flat[k], Y.flat[k]])
    res = minimize(
        lambda z: -budget(z),
        x0,
        method="Nelder-Mead",
        options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 2000},
    )
    return float(max(R.flat[k], -res.fun))


def _one_step_block_svd(S: np.ndarray, G: np.ndarray) -> float:
    """The former route of :func:`_one_step_block`: ``μ`` by Cholesky factors and an SVD
    (:func:`~platoon_design.tolerance._loops.pnorm_sq`) at every point; kept as the
    reference of the closed form (tests) and as the benchmark's baseline."""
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


#: The two-state one-step bound in closed form (``False``: the former SVD route, the
#: benchmark's baseline).
CLOSED_FORM = True


def _one_step_general(S: np.ndarray, G: np.ndarray) -> float:
    """Best one-step budget over ``n×n`` ``P`` (any ``n``): Nelder–Mead on ``P = LLᵀ``.

    ``L`` lower triangular with ``L₀₀ = 1`` (the budget is scale-invariant) and a log
    diagonal; started from the best of ``I`` and the Lyapunov matrices of ``S`` and (when it
    is Schur) ``G``. Every ``P`` tried is positive definite, so the value is a valid bound.
    """
    import scipy.linalg as sla
    from scipy.optimize import minimize

    d = S.shape[0]
    rows, cols = np.tril_indices(d)
    free = ~((rows == 0) & (cols == 0))
    diag = rows == cols

    def factor(z):
        v = np.zeros(rows.size)
        v[free] = z
        v[diag] = np.exp(v[diag])
        L = np.zeros((d, d))
        L[rows, cols] = v
        return L

    def budget(z) -> float:
        if np.max(np.abs(z[diag[free]])) > 300.0:  # exp overflows: not a usable P
            return 0.0
        L = factor(z)
        Lt, Lit = L.T, np.linalg.inv(L).T  # μ(M) = ‖LᵀML⁻ᵀ‖₂² for P = LLᵀ
        muS = float(np.linalg.norm(Lt @ S @ Lit, 2)) ** 2
        muG = float(np.linalg.norm(Lt @ G @ Lit, 2)) ** 2
        if not (muS < 1.0 and np.isfinite(muG)):
            return 0.0
        if muG <= 1.0:
            return 1.0
        a = -math.log(muS)
        return a / (a + math.log(muG))

    def pack(P):
        L = np.linalg.cholesky(balance(P) / P[0, 0])
        v = L[rows, cols].copy()
        v[diag] = np.log(v[diag])
        return v[free]

    seeds = [np.eye(d)]
    for M in (S, G):
        if float(spectral_radius(M[None])[0]) < 1.0:
            seeds.append(sla.solve_discrete_lyapunov(M.T, np.eye(d)))
    starts = []
    for P in seeds:
        try:
            starts.append(pack(P))
        except np.linalg.LinAlgError:  # pragma: no cover - a Lyapunov solution is ≻ 0
            continue
    vals = [budget(z) for z in starts]
    z0 = starts[int(np.argmax(vals))]
    res = minimize(
        lambda z: -budget(z),
        z0,
        method="Nelder-Mead",
        options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 200 * z0.size},
    )
    return float(max(max(vals), -res.fun))


def one_step_budget(
    gain_design: GainDesign, *, attack: GainAttack | None = None
) -> tuple[float, float]:
    """Best one-step quadratic budget (mode-wise ``P``) and the spectral limit of any such.

    A one-step certificate ``V(Sx) ≤ (1 − α)V(x)``, ``V(Gx) ≤ (1 + γ)V(x)`` certifies every
    schedule whose long-run attacked fraction is below ``ln(1/(1−α))/(ln(1/(1−α)) +
    ln(1+γ))``; since ``1 − α ≥ ρ(S)²`` and ``1 + γ ≥ ρ(G)²``, no quadratic ``V`` beats
    ``ln(1/ρ(S)²)/(ln(1/ρ(S)²) + ln ρ(G)²)``. Every follower is attacked (modal form); the
    best ``P`` of each mode is found on a grid refined by Nelder–Mead (two states) or by
    Nelder–Mead on a Cholesky factor from Lyapunov seeds (``n > 2`` states, e.g. the lag
    model); any ``P`` gives a valid lower bound, computed with numpy.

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
        if S.shape[0] == 2:
            block = _one_step_block if CLOSED_FORM else _one_step_block_svd
        else:
            block = _one_step_general
        best = min(best, block(S, G))
    return best, limit
