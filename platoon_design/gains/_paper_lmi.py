r"""Direct LMI synthesis for the paper's model on an undirected graph (``design_gains``,
``method="lmi"``): the decay LMI at ``λ_min`` and ``λ_max`` (convexity lemma of
:mod:`platoon_design.gains.synthesis`), bisection on the decay rate of a DPP problem compiled once.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .. import lmi
from .._bisect import bisect_best
from ..errors import InfeasibleDesignError, SolverError
from ._decay_lmi import DecayProbe, first_feasible
from ._exact import RATIONAL_BELOW, rational_decay
from .stability import certified_decay, verify_certificate

_LMI_CACHE: dict = {}
#: Below this ``λ_min/λ_max`` the LMI is solved in the large-N scaling of
#: :func:`_lmi_problem_scaled` (N ≳ 3·10⁴ for BD) and certified by :func:`rational_decay`.
SCALED_BELOW = 1e-9


def _lmi_problem(with_attack: bool):
    r"""DPP problem: decay ``α`` at ``λ_min`` and ``λ_max``, compiled once and re-solved.

    Numerically the synthesis is multi-scale: for long platoons ``λ_min`` is tiny (``2.5e-8``
    for BD with N = 10⁴) and the certified decay is ``O(λ_min)``. Two exact reformulations keep
    the SDP well conditioned:

    * state scaling ``x̃ = S x`` with ``S = diag(s, 1)``, ``s = √(λ_min/λ_max)``; the
      closed loop ``S(A − λBK)S⁻¹`` has the same spectrum and ``P = S P̃ S``, ``K = K̃ S``;
    * the congruence ``[[I, −I], [0, I]]`` applied to ``[[(1−α)Q, (MQ)ᵀ], [MQ, Q]]`` with
      ``MQ = Q + G``, ``G = (Ã − I)Q − λB̃Y``, giving ``[[−αQ − G − Gᵀ, Gᵀ], [G, Q]] ⪰ 0``:
      the ``O(1)`` identity part cancels in the data instead of inside the solver.

    Parameters: ``α``, ``Ã − I`` and ``λB̃`` (and ``λgB̃`` for the attack margin).
    """
    import cvxpy as cp

    if with_attack in _LMI_CACHE:
        return _LMI_CACHE[with_attack]
    Q = cp.Variable((2, 2), symmetric=True)
    Y = cp.Variable((1, 2))
    alpha = cp.Parameter(nonneg=True)
    AmI = cp.Parameter((2, 2))
    lamB = [cp.Parameter((2, 1)) for _ in range(2)]
    lamBg = [cp.Parameter((2, 1)) for _ in range(2)] if with_attack else []
    cons = [Q >> np.eye(2)]
    for k in range(2):
        Gs = [AmI @ Q - lamB[k] @ Y]
        if with_attack:
            Gs.append(AmI @ Q - lamB[k] @ Y - lamBg[k] @ Q[1:2, :])
        for G in Gs:
            L = cp.bmat([[-alpha * Q - G - G.T, G.T], [G, Q]])
            cons.append(0.5 * (L + L.T) >> 0)
    prob = cp.Problem(cp.Minimize(cp.trace(Q)), cons)
    _LMI_CACHE[with_attack] = (prob, Q, Y, alpha, AmI, lamB, lamBg)
    return _LMI_CACHE[with_attack]


def _lmi_problem_scaled(with_attack: bool):
    r"""The decay LMI for long platoons: each end ``k`` gets its own congruence factor ``c_k``.

    With ``λ_min/λ_max → 0`` the block at ``λ_min`` is ``I + Ẽ`` with ``Ẽ = O(λ_min)`` once the
    state is scaled by ``S = diag(2λ_min, 1)`` (it balances ``Ẽ₁₂ = σT`` against
    ``Ẽ₂₁ = −λ_min T k_p/σ`` for ``k_p = O(λ_min)``), so ``−αQ − G − Gᵀ`` and ``G`` are
    ``O(λ_min)`` while ``Q = O(1)``. The congruence ``diag(c I, I)`` with ``c = λ_min^{-1/2}``
    gives ``[[c²(−αQ − G − Gᵀ), c Gᵀ], [c G, Q]] ⪰ 0`` (same feasible set), every block
    ``O(1)``; at ``λ_max`` ``c = 1``. Parameters per end: ``c²α``, ``c²(Ã − I)``, ``c²λB̃``,
    ``c(Ã − I)``, ``cλB̃`` (and ``c²λgB̃``, ``cλgB̃``).
    """
    import cvxpy as cp

    key = ("scaled", with_attack)
    if key in _LMI_CACHE:
        return _LMI_CACHE[key]
    Q = cp.Variable((2, 2), symmetric=True)
    Y = cp.Variable((1, 2))
    ends = []
    cons = [Q >> np.eye(2)]
    for _ in range(2):
        p = {
            "c2alpha": cp.Parameter(nonneg=True),
            "c2AmI": cp.Parameter((2, 2)),
            "c2lamB": cp.Parameter((2, 1)),
            "cAmI": cp.Parameter((2, 2)),
            "clamB": cp.Parameter((2, 1)),
        }
        pairs = [(p["c2AmI"] @ Q - p["c2lamB"] @ Y, p["cAmI"] @ Q - p["clamB"] @ Y)]
        if with_attack:
            p["c2lamBg"], p["clamBg"] = cp.Parameter((2, 1)), cp.Parameter((2, 1))
            pairs.append(
                (pairs[0][0] - p["c2lamBg"] @ Q[1:2, :], pairs[0][1] - p["clamBg"] @ Q[1:2, :])
            )
        for G2, G1 in pairs:
            L = cp.bmat([[-p["c2alpha"] * Q - G2 - G2.T, G1.T], [G1, Q]])
            cons.append(0.5 * (L + L.T) >> 0)
        ends.append(p)
    prob = cp.Problem(cp.Minimize(cp.trace(Q)), cons)
    _LMI_CACHE[key] = (prob, Q, Y, ends)
    return _LMI_CACHE[key]


class _EndAlphas:
    """The decay parameter of :class:`~._decay_lmi.DecayProbe` for the scaled problem:
    setting ``value = α`` sets ``c_k²α`` at both ends."""

    def __init__(self, params, cs):
        self.params, self.cs = params, cs

    @property
    def value(self):
        return self.params[0].value / self.cs[0] ** 2

    @value.setter
    def value(self, a):
        for p, c in zip(self.params, self.cs, strict=True):
            p.value = c * c * a


def _scaled_setup(topology, model, g):
    """The scaled problem with its data set: ``(prob, Q, Y, α parameter, S)``."""
    prob, Q, Y, ends = _lmi_problem_scaled(bool(g))
    lams = (topology.lambda_min, topology.lambda_max)
    S = np.diag([2.0 * lams[0], 1.0])
    At = S @ model.A @ np.linalg.inv(S)
    Bt = S @ model.B
    cs = (1.0 / math.sqrt(lams[0]), 1.0)
    for p, lam, c in zip(ends, lams, cs, strict=True):
        p["c2AmI"].value = c * c * (At - np.eye(2))
        p["c2lamB"].value = c * c * lam * Bt
        p["cAmI"].value = c * (At - np.eye(2))
        p["clamB"].value = c * lam * Bt
        if g:
            p["c2lamBg"].value = c * c * lam * g * Bt
            p["clamBg"].value = c * lam * g * Bt
    return prob, Q, Y, _EndAlphas([p["c2alpha"] for p in ends], cs), S


def design_lmi(topology, model, g, solver, tol):
    """Bisection on the decay rate; returns ``(K, P, decay, margins, stats)``."""
    import cvxpy as cp

    t0 = time.perf_counter()
    T = model.sampling_time
    lams = (topology.lambda_min, topology.lambda_max)
    scaled = lams[0] / lams[1] < SCALED_BELOW
    if scaled:
        prob, Q, Y, alpha_p, S = _scaled_setup(topology, model, g)
    else:
        prob, Q, Y, alpha_p, AmI, lamB, lamBg = _lmi_problem(bool(g))
        s = math.sqrt(lams[0] / lams[1])
        S = np.diag([s, 1.0])
        At = S @ model.A @ np.linalg.inv(S)
        Bt = S @ model.B
        AmI.value = At - np.eye(2)
        for k in range(2):
            lamB[k].value = lams[k] * Bt
            if g:
                lamBg[k].value = lams[k] * g * Bt
    probe = DecayProbe(prob, alpha_p, solver)

    # the float 1 − μ of certified_decay keeps ε/α relative accuracy: exact for long platoons
    def decay_of(K, P):
        # below RATIONAL_BELOW the float rate over-states α (3.5e-8 relative measured at
        # BD N = 10⁴), and verify_certificate checks it exactly: compute it so here too
        if not scaled:
            alpha = certified_decay(topology, model, K, P)
            if alpha >= RATIONAL_BELOW:
                return alpha
        return rational_decay(model, K, P, lams)

    def feasible(alpha):
        status = probe.undecided(alpha)  # a failed solve: undecided, warned about below
        if status is None:
            return None
        Qv = 0.5 * (Q.value + Q.value.T)
        Pt = np.linalg.inv(Qv)
        P = S @ (0.5 * (Pt + Pt.T)) @ S
        K = (Y.value @ Pt) @ S
        decay = decay_of(K, P)
        if g:
            decay = min(decay, decay_of(K + np.array([[0.0, g]]), P))
        return (decay, K, P, status) if decay > 0 else None

    # No quadratic certificate beats 1 − ρ(A − λ_min BK)² = λ_min T (k_v − T k_p) for complex
    # roots, and Lemma 1 keeps k_v below 2/(T λ_max) + T k_p/2: start the bracket there and
    # halve until a certificate passes the numpy re-check.
    start = min(0.5, 2.0 * lams[0] * (2.0 / lams[1] + T))
    lo_alpha, hi, best = first_feasible(feasible, start, floor=1e-15)
    if best is None:
        alpha_min, smallest = probe.smallest()
        if smallest in lmi.INFEASIBLE_STATUSES:
            raise InfeasibleDesignError(
                "no gain K makes (A − λBK)ᵀP(A − λBK) ≺ P at both λ_min and λ_max"
                + (f" with attack margin {g}" if g else "")
                + f" (decay LMI infeasible down to α = {alpha_min:.1e})",
                condition="decay LMI",
                details={"lambda_min": lams[0], "lambda_max": lams[1], "attack_margin": g},
            )
        raise SolverError(
            f"{solver} could not resolve a certified decay rate: no certificate for α down to "
            f"{alpha_min:.1e} passed the numpy re-check (last outcome: {smallest}; λ_min = "
            f"{lams[0]:.3e}, λ_max = {lams[1]:.3e})"
        )
    lo, hi, best = bisect_best(feasible, lo_alpha, hi, best, tol=tol)
    decay, K, P, last_status = best
    if last_status == cp.OPTIMAL_INACCURATE:
        lmi.warn_inaccurate(solver, "the decay-rate LMI")
    margins = verify_certificate(
        topology, model, K, P, decay * (1 - 1e-9), gain_offsets=(0.0, g) if g else (0.0,)
    )
    margins["bisection_lower"] = lo
    margins["bisection_upper"] = hi
    probe.report_failures(margins)
    stats = lmi.SolverStats(solver, last_status, probe.num_solves, time.perf_counter() - t0)
    return K, P, decay, margins, stats
