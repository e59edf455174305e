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
from .stability import certified_decay, verify_certificate

_LMI_CACHE: dict = {}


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


def design_lmi(topology, model, g, solver, tol):
    """Bisection on the decay rate; returns ``(K, P, decay, margins, stats)``."""
    import cvxpy as cp

    t0 = time.perf_counter()
    prob, Q, Y, alpha_p, AmI, lamB, lamBg = _lmi_problem(bool(g))
    T = model.sampling_time
    lams = (topology.lambda_min, topology.lambda_max)
    s = math.sqrt(lams[0] / lams[1])
    S = np.diag([s, 1.0])
    At = S @ model.A @ np.linalg.inv(S)
    Bt = S @ model.B

    def set_data():
        AmI.value = At - np.eye(2)
        for k in range(2):
            lamB[k].value = lams[k] * Bt
            if g:
                lamBg[k].value = lams[k] * g * Bt

    set_data()
    probe = DecayProbe(prob, alpha_p, solver)

    def feasible(alpha):
        status = probe.undecided(alpha)  # a failed solve: undecided, warned about below
        if status is None:
            return None
        Qv = 0.5 * (Q.value + Q.value.T)
        Pt = np.linalg.inv(Qv)
        P = S @ (0.5 * (Pt + Pt.T)) @ S
        K = (Y.value @ Pt) @ S
        decay = certified_decay(topology, model, K, P)
        if g:
            decay = min(decay, certified_decay(topology, model, K + np.array([[0.0, g]]), P))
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
