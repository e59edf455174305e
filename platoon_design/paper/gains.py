"""Gain design (Section II, Lemma 1, the appendix): spectra, ξ window, K, P, the attack, the switch.

Setup: the paper's BD platoon (N = 6, T = 0.2 s), its gain (ξ² = 0.98, W = I) and the
appendix's switched topology (leader → 1, 2, 3; 1–4, 2–5, 3–6).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .. import (
    PlatoonModel,
    Topology,
    design_gains,
    spectral_radius,
    stability_region,
    xi_window,
)
from .rows import fill, row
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


@dataclass(frozen=True)
class _Row:
    """One row of :func:`design_rows`: templates filled from :func:`_figures` (:func:`.rows.fill`).

    Without ``check`` the status is ``status``; with it (a boolean of :func:`_figures`) the
    status is *reproduced* when the check holds, else ``fails``.
    """

    quantity: str
    toolbox: str
    paper: str = "–"
    check: str = ""
    fails: str = "differs"
    status: str = "computed"
    why: str = ""


_RHS_13 = "{rhs_13:.4f} (L̄, as written); {rhs_13_H:.4f} (H)"
_RHS_13_WHY = "the paper evaluated (13) with H's λ1, λN instead of L̄'s λ̄2, λ̄N+1"
_WINDOW = "{window_low:.4f} < λi < {window_high:.4f} (ξ² = 0.98)"
_WINDOW_PAPER = "{P[window_15][0]} < λi < {P[window_15][1]}"
_WINDOW_WHY = (
    "(15) is (c(1−ξ), c(1+ξ)) with c = {c:.4g}; {P[window_15][0]} implies ξ = {xi_low:.2f}, "
    "{P[window_15][1]} implies ξ = {xi_high:.2f}"
)
_K_WHY = "ξ² = 0.98, W = I; K does not depend on the scale of W"
_LEMMA1_WHY = "2/(Tλmax) + Tkp/2; the paper rounds up (and says 'more than {P[lemma1_bd_said]}')"
_KV = "{kvg:g} needs g̃v = {offset_needed:.4f}; {P[K][1]} + {P[gain_offset]} = {kv_printed:.4f}"
_KV_PAPER = "{P[K][1]} + {P[gain_offset]} = {P[attacked_kv]}"
_KV_WHY = "we use kv = {kvg:g} as Example 2 does; both values destabilise BD"
_LEMMA1_SW_WHY = (
    "2/(Tλmax) + Tkp/2 with λmax = {lmax_sw:.3f}; the paper's {P[lemma1_switched]} is a slip"
)

#: The rows of :func:`design_rows`, in order.
_ROWS = (
    _Row("λ1(H), BD", "{l1}", "{P[lambda_min_bd]}", "l1_ok"),
    _Row("λN(H), BD", "{lN}", "{P[lambda_max_bd]}", "lN_ok"),
    _Row("λ̄2(L̄), BD", "{lb2}", why="not printed in the paper"),
    _Row("λ̄N+1(L̄), BD", "{lbN}", why="not printed; λ̄2 + λ̄N+1 = {lb_sum}"),
    _Row("(13) right side", _RHS_13, "{P[rhs_13]}", status="differs as written", why=_RHS_13_WHY),
    _Row(
        "(15) window on λi",
        _WINDOW,
        _WINDOW_PAPER,
        status="inconsistent in the paper",
        why=_WINDOW_WHY,
    ),
    _Row("admissible ξ", "({xi_min:.6f}, {xi_max:g})", why="(15) binds for BD"),
    _Row("K from (16)", "{K}", "[{P[K][0]}, {P[K][1]}]", "K_ok", why=_K_WHY),
    _Row("P from (14)", "{Pmat}", why="MARE solved as an SDP, cross-checked"),
    _Row("Lemma 1 bound, BD", "{bound}", "{P[lemma1_bd]}", "bound_ok", "rounding", why=_LEMMA1_WHY),
    _Row("attacked kv", _KV, _KV_PAPER, status="arithmetic slip", why=_KV_WHY),
    _Row(
        "ρ at kv = {kvg:g}, BD",
        "{rho_bd}",
        "> 1 (unstable)",
        "rho_bd_ok",
        why="eigenvalues λ5, λ6 leave the region",
    ),
    _Row("λmax(H), switched", "{lmax_sw}", why="(3 + √5)/2"),
    _Row(
        "Lemma 1 bound, switched",
        "{bound_sw}",
        "{P[lemma1_switched]}",
        "bound_sw_ok",
        why=_LEMMA1_SW_WHY,
    ),
    _Row("ρ at kv = {kvg:g}, switched", "{rho_sw}", "< 1 (stable)", "rho_sw_ok"),
)


def _figures(model, bd, switched, d) -> dict:
    """Every number of :func:`design_rows`, the published figures ``P`` and the checks ``*_ok``."""
    P = printed("gains")
    win, win_h = xi_window(bd), xi_window(bd, spectrum="pinned")
    xi, c, (lo, hi) = d.xi, win["center"], P["window_15"]
    lb2, lbN = bd.laplacian_extremes()
    K = d.K.ravel()
    Kg = d.K.copy()
    Kg[0, 1] = ATTACKED_KV
    f = {
        "P": P,
        "l1": bd.lambda_min,
        "lN": bd.lambda_max,
        "lb2": lb2,
        "lbN": lbN,
        "lb_sum": lb2 + lbN,
        "rhs_13": win["rhs_13"],
        "rhs_13_H": win_h["rhs_13"],
        "c": c,
        "window_low": (1 - xi) * c,
        "window_high": (1 + xi) * c,
        "xi_low": 1 - float(lo) / c,
        "xi_high": float(hi) / c - 1,
        "xi_min": win["low"],
        "xi_max": win["high"],
        "K": K,
        "Pmat": d.P,
        "bound": d.attack_threshold_kv,
        "kvg": ATTACKED_KV,
        "offset_needed": ATTACKED_KV - d.kv,
        "kv_printed": d.kv + value("gains", "gain_offset"),
        "rho_bd": spectral_radius(bd, model, Kg),
        "lmax_sw": switched.lambda_max,
        "bound_sw": stability_region(switched, model, d.kp).kv_high,
        "rho_sw": spectral_radius(switched, model, Kg),
    }
    f["l1_ok"] = agrees(P["lambda_min_bd"], f["l1"])
    f["lN_ok"] = agrees(P["lambda_max_bd"], f["lN"])
    f["K_ok"] = agrees(P["K"][0], K[0]) and agrees(P["K"][1], K[1])
    f["bound_ok"] = agrees(P["lemma1_bd"], f["bound"])
    f["bound_sw_ok"] = agrees(P["lemma1_switched"], f["bound_sw"])
    f["rho_bd_ok"] = f["rho_bd"] > 1
    f["rho_sw_ok"] = f["rho_sw"] < 1
    return f


def _row(spec: _Row, f: dict) -> dict:
    if spec.check:
        status = "reproduced" if f[spec.check] else spec.fails
    else:
        status = spec.status
    cells = (spec.quantity, spec.paper, spec.toolbox)
    return row(*(fill(t, f) for t in cells), status, fill(spec.why, f))


def design_rows() -> list[dict]:
    """Section II and the appendix: spectra, ξ window, K, P, Lemma 1, the attack, the switch.

    Returns
    -------
    list of dict
        Rows ``{"quantity", "paper", "toolbox", "status", "why"}``; *reproduced* when the
        toolbox's value rounds to the printed figure.
    """
    f = _figures(*paper_setup())
    return [_row(spec, f) for spec in _ROWS]
