"""Gain design (Section II, Lemma 1, the appendix): spectra, ξ window, K, P, the attack, the switch.

Setup: the paper's BD platoon (N = 6, T = 0.2 s), its gain (ξ² = 0.98, W = I) and the
appendix's switched topology (leader → 1, 2, 3; 1–4, 2–5, 3–6).
"""

from __future__ import annotations

import math

from .. import (
    PlatoonModel,
    Topology,
    design_gains,
    spectral_radius,
    stability_region,
    xi_window,
)
from .rows import fmt, row
from .values import agrees, printed, value

__all__ = ["ATTACKED_KV", "SWITCHED_EDGES", "design_rows", "paper_setup"]

#: The appendix's switched topology: leader -> 1, 2, 3; 1-4, 2-5, 3-6.
SWITCHED_EDGES = ((0, 1), (0, 2), (0, 3), (1, 4), (2, 5), (3, 6))
#: Attacked velocity gain of Examples 1-2 (the setup, as Example 2 states it).
ATTACKED_KV = 3.25


def paper_setup():
    """The paper's BD platoon (N = 6, T = 0.2 s), its gain (ξ² = 0.98, W = I) and the switch."""
    model = PlatoonModel(sampling_time=0.2)
    bd = Topology.bidirectional(6)
    switched = Topology.from_edges(6, SWITCHED_EDGES)
    design = design_gains(bd, model, xi=math.sqrt(0.98))
    return model, bd, switched, design


def _status(text: str, x, otherwise: str = "differs") -> str:
    return "reproduced" if agrees(text, x) else otherwise


def design_rows() -> list[dict]:
    """Section II and the appendix: spectra, ξ window, K, P, Lemma 1, the attack, the switch.

    Returns
    -------
    list of dict
        Rows ``{"quantity", "paper", "toolbox", "status", "why"}``; *reproduced* when the
        toolbox's value rounds to the printed figure.
    """
    model, bd, switched, d = paper_setup()
    P = lambda *k: printed("gains", *k)  # noqa: E731
    rows = []
    l1, lN = bd.lambda_min, bd.lambda_max
    rows.append(row("λ1(H), BD", P("lambda_min_bd"), fmt(l1), _status(P("lambda_min_bd"), l1)))
    rows.append(row("λN(H), BD", P("lambda_max_bd"), fmt(lN), _status(P("lambda_max_bd"), lN)))
    lb2, lbN = bd.laplacian_extremes()
    rows.append(row("λ̄2(L̄), BD", "–", fmt(lb2), "computed", "not printed in the paper"))
    rows.append(
        row("λ̄N+1(L̄), BD", "–", fmt(lbN), "computed", "not printed; λ̄2 + λ̄N+1 = " + fmt(lb2 + lbN))
    )
    win = xi_window(bd)
    win_h = xi_window(bd, spectrum="pinned")
    rows.append(
        row(
            "(13) right side",
            P("rhs_13"),
            f"{win['rhs_13']:.4f} (L̄, as written); {win_h['rhs_13']:.4f} (H)",
            "differs as written",
            "the paper evaluated (13) with H's λ1, λN instead of L̄'s λ̄2, λ̄N+1",
        )
    )
    xi = d.xi
    c = win["center"]
    lo, hi = P("window_15")
    rows.append(
        row(
            "(15) window on λi",
            f"{lo} < λi < {hi}",
            f"{(1 - xi) * c:.4f} < λi < {(1 + xi) * c:.4f} (ξ² = 0.98)",
            "inconsistent in the paper",
            f"(15) is (c(1−ξ), c(1+ξ)) with c = {c:.4g}; {lo} implies ξ = {1 - float(lo) / c:.2f}, "
            f"{hi} implies ξ = {float(hi) / c - 1:.2f}",
        )
    )
    rows.append(
        row(
            "admissible ξ",
            "–",
            f"({win['low']:.6f}, {win['high']:g})",
            "computed",
            "(15) binds for BD",
        )
    )
    K = d.K.ravel()
    kp_text, kv_text = P("K")
    ok = agrees(kp_text, K[0]) and agrees(kv_text, K[1])
    rows.append(
        row(
            "K from (16)",
            f"[{kp_text}, {kv_text}]",
            fmt(K),
            "reproduced" if ok else "differs",
            "ξ² = 0.98, W = I; K does not depend on the scale of W",
        )
    )
    rows.append(
        row("P from (14)", "–", fmt(d.P), "computed", "MARE solved as an SDP, cross-checked")
    )
    bound = d.attack_threshold_kv
    rows.append(
        row(
            "Lemma 1 bound, BD",
            P("lemma1_bd"),
            fmt(bound),
            _status(P("lemma1_bd"), bound, "rounding"),
            f"2/(Tλmax) + Tkp/2; the paper rounds up (and says 'more than {P('lemma1_bd_said')}')",
        )
    )
    kvg = ATTACKED_KV
    offset = value("gains", "gain_offset")
    rows.append(
        row(
            "attacked kv",
            f"{kv_text} + {P('gain_offset')} = {P('attacked_kv')}",
            f"{kvg:g} needs g̃v = {kvg - d.kv:.4f}; {kv_text} + {P('gain_offset')} = "
            f"{d.kv + offset:.4f}",
            "arithmetic slip",
            f"we use kv = {kvg:g} as Example 2 does; both values destabilise BD",
        )
    )
    Kg = d.K.copy()
    Kg[0, 1] = kvg
    rho_bd = spectral_radius(bd, model, Kg)
    rows.append(
        row(
            f"ρ at kv = {kvg:g}, BD",
            "> 1 (unstable)",
            fmt(rho_bd),
            "reproduced" if rho_bd > 1 else "differs",
            "eigenvalues λ5, λ6 leave the region",
        )
    )
    rows.append(row("λmax(H), switched", "–", fmt(switched.lambda_max), "computed", "(3 + √5)/2"))
    sb = stability_region(switched, model, d.kp).kv_high
    rows.append(
        row(
            "Lemma 1 bound, switched",
            P("lemma1_switched"),
            fmt(sb),
            _status(P("lemma1_switched"), sb),
            f"2/(Tλmax) + Tkp/2 with λmax = {switched.lambda_max:.3f}; the paper's "
            f"{P('lemma1_switched')} is a slip",
        )
    )
    rho_sw = spectral_radius(switched, model, Kg)
    rows.append(
        row(
            f"ρ at kv = {kvg:g}, switched",
            "< 1 (stable)",
            fmt(rho_sw),
            "reproduced" if rho_sw < 1 else "differs",
        )
    )
    return rows
