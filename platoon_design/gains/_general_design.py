r"""Gain design for directed topologies and general vehicle models (used by ``design_gains``).

Riccati route: the complex consensus disc
-----------------------------------------
Let ``P`` solve the MARE (14), ``P = AᵀPA − (1 − ξ²) G + W`` with
``G = AᵀPB (BᵀPB)⁻¹ BᵀPA``, and ``K = K₀/c`` with ``K₀ = (BᵀPB)⁻¹BᵀPA`` and a real
``c > 0``. For any complex ``λ`` put ``s = λ/c``; since ``K₀ᵀ(BᵀPB)K₀ = G`` and
``AᵀPBK₀ = G``,

``(A − λBK)ᴴ P (A − λBK) = AᵀPA − 2Re(s) G + |s|² G = P − W − (ξ² − |1 − s|²) G``.

``G ⪰ 0``, so at every ``λ`` of the disc ``|λ − c| ≤ ξc`` the block is contracting,
``(A − λBK)ᴴP(A − λBK) ⪯ P − W ≺ P`` (Hengster-Movric, You, Lewis and Xie, Automatica 2013;
the discrete-time consensus region of Li, Duan and Chen). For a real spectrum this is (15).
The disc must contain every eigenvalue of ``H``: with ``u = 1/c``,
``|λ_l − c|²/c² = 1 − 2u Re λ_l + u²|λ_l|²`` is convex in ``u``, so the smallest
admissible ``ξ`` is ``ξ_min = min_u max_l |1 − uλ_l|`` (a one-dimensional convex problem,
``< 1`` exactly when every ``Re λ_l > 0``) and the optimal ``u`` gives the centre. The MARE
needs ``ξ < 1/∏|λᵘ(A)|`` for one input (Sinopoli et al.'s critical value; ``= 1`` for the
double integrators and the lag model); for several inputs this is only necessary and the
SDP decides. Window: ``(ξ_min, 1/∏|λᵘ(A)|)``.

LMI route: vertices of a polygon
--------------------------------
In ``Q = P⁻¹``, ``Y = KQ``, the decay condition at ``λ`` is, by the Schur complement,
``L(λ) = [[(1 − α)Q, (AQ − λBY)ᴴ], [AQ − λBY, Q]] ⪰ 0`` (``Q ≻ 0``), equivalent to
``(A − λBK)ᴴP(A − λBK) ⪯ (1 − α)P``. ``L`` is affine in ``(Re λ, Im λ)`` for fixed
``(Q, Y, α)``, so ``{λ : L(λ) ⪰ 0}`` is convex: imposing ``L ⪰ 0`` at the vertices of a
convex polygon imposes it on the whole polygon, in particular at every eigenvalue inside.
The polygon is the convex hull of the spectrum (its vertices are eigenvalues); with more than
``_MAX_VERTICES`` hull vertices, a regular polygon circumscribing the spectrum's enclosing
disc. A complex Hermitian LMI ``X_r + iX_i ⪰ 0`` is solved as the real
``[[X_r, −X_i], [X_i, X_r]] ⪰ 0``.

Both routes give a per-eigenvalue certificate; for a directed graph the graph weighting of
:mod:`platoon_design.gains.stability` turns it into a certificate of the whole platoon, which is
then re-checked on the full closed loop (:func:`~platoon_design.gains.stability.verify_closed_loop`).
"""

from __future__ import annotations

import math
import time

import numpy as np

from .. import lmi
from .._bisect import bisect_best
from ..errors import CertificateSearchError, InfeasibleDesignError, SolverError
from ._closed_loop import _block_decay, _offset, distinct_eigenvalues
from ._decay_lmi import DecayProbe, first_feasible
from ._xi import disc_window as disc_window  # re-exported: the window lives in _xi
from ._xi import require_window, search_xi
from ._xi import xi_high as xi_high
from .graph_certificates import _certificate, verify_closed_loop
from .mare import MareNewtonPath, _as_W, _mare_sdp_once, solve_mare_general

#: Most polygon vertices imposed in the LMI route.
_MAX_VERTICES = 24


# ---------------------------------------------------------------------------- disc
def _riccati_K(model, P, center):
    A, B = model.A, model.B
    return np.linalg.solve(B.T @ P @ B, B.T @ P @ A) / center


def _certify(topology, model, K, P, *, gain_offsets=(0.0,)):
    """Graph-weighted certificate at every gain offset; the weakest rate, re-checked."""
    w = _certificate(topology, model, [_offset(K, g) for g in gain_offsets], P)
    margins = {}
    if not w.decay_rate > 0:
        return w, margins
    for g in gain_offsets:
        key = "closed_loop_margin" + (f"_g{g:g}" if g else "")
        margins[key] = verify_closed_loop(
            topology, model, K, P, w, decay_rate=w.decay_rate * (1 - 1e-9), gain_offset=g
        )
    margins["graph_weight_epsilon"] = w.epsilon
    margins["block_decay_rate"] = w.block_decay_rate
    margins["log10_transient_constant"] = w.log10_transient_constant
    return w, margins


def _gave_up(route, topology, K, P, w) -> CertificateSearchError:
    """The error for a gain whose graph-weighted certificate of the whole platoon failed.

    Each block ``A − λ_l BK`` is certified (the Riccati disc guarantees it, the LMI route
    checks it): the closed loop is Schur stable and has a quadratic Lyapunov function, so a
    design exists; what gave up is the search for a structured one, ``Π ⊗ P`` (and with
    ``α₀ <= 0`` the solver's ``P`` lost the disc's guarantee numerically).
    """
    details = {
        "K": np.asarray(K).tolist(),
        "P": np.asarray(P).tolist(),
        "decay_rate": w.decay_rate,
        "block_decay_rate": w.block_decay_rate,
        "kind": w.kind,
        "epsilon": w.epsilon,
    }
    if w.block_decay_rate > 0:
        why = (
            f"every eigenvalue block is certified (rate {w.block_decay_rate:.3e}), so the "
            "closed loop is stable, but the search for a graph weighting of the whole "
            f"platoon ({w.kind!r}, ε down to {w.epsilon:.3g}) gave up at decay "
            f"{w.decay_rate:.3e}"
        )
    else:
        why = (
            "the solver's P does not certify the eigenvalue blocks "
            f"(rate {w.block_decay_rate:.3e}) at the limit of its accuracy"
        )
    return CertificateSearchError(
        f"certificate search gave up for the {route} gain: {why}; this is a limit of the "
        "certificate search, not a proof that no design exists",
        condition="decay certificate",
        details=details,
    )


def design_riccati(topology, model, xi, W, win, solver):
    """Riccati route for a general model / directed graph. Returns the GainDesign pieces."""
    t0 = time.perf_counter()
    Wm = _as_W(W, model.n_states)
    lo, hi = require_window(
        win,
        "the consensus disc needs ξ > {low:.6g} and the MARE needs ξ < {high:.6g}",
        condition="consensus disc ξ window",
    )
    center = win["center"]
    lams = (
        distinct_eigenvalues(topology)
        if topology.directed
        else np.array([topology.lambda_min, topology.lambda_max])
    )
    args = (topology, model, xi, Wm, win, solver, lo, hi, center, lams, t0)
    try:
        return _riccati_solve(*args)
    except CertificateSearchError:
        raise  # the graph weighting gave up (the MARE was solved): its own message and type
    except SolverError as exc:
        first = exc
        err = SolverError(f"{exc}; {_mare_limit_hint(win)}")
    except InfeasibleDesignError as exc:
        # Inside the window a single-input MARE has its maximal solution (ξ below the critical
        # value 1/∏|λᵘ(A)|): an SDP that finds none hit its accuracy limit; no design is refuted
        if exc.condition != "(14) MARE" or model.n_inputs != 1:
            raise
        first = exc
        err = SolverError(
            f"{exc}; but for one input the MARE (14) has a solution for every ξ < "
            f"{hi:.10g}, so this is a solver limit, not the absence of a design; "
            f"{_mare_limit_hint(win)}"
        )
    # the SDP hit its accuracy limit: the same design with the MARE solved by numpy Newton
    # continuation (MareNewtonPath), re-checked as the SDP's answer is; says so in margins
    try:
        K, P, w, margins, stats, extra = _riccati_solve(*args, mare=MareNewtonPath(model, Wm))
    except CertificateSearchError:
        raise
    except SolverError as exc2:
        raise SolverError(f"{err}; the numpy Newton continuation failed too: {exc2}") from first
    margins["mare_newton_fallback"] = 1.0  # 1: the SDP failed, numpy Newton solved (14)
    stats = lmi.SolverStats(
        f"numpy Newton continuation of the MARE ({solver} SDP failed: {type(first).__name__})",
        stats.status,
        stats.num_solves,
        stats.solve_time,
    )
    return K, P, w, margins, stats, extra


def _mare_limit_hint(win) -> str:
    lo, hi = win["low"], win["high"]
    return (
        f"the admissible ξ window is ({lo:.8g}, {hi:.8g}) (width {hi - lo:.3e}): the MARE SDP "
        "is ill-conditioned this close to ξ = 1 (long platoons: 1 − O(1/N²)); "
        "use design_gains(..., method='lmi')"
    )


def _riccati_solve(topology, model, xi, Wm, win, solver, lo, hi, center, lams, t0, mare=None):
    """:func:`design_riccati` after the window check (its MARE failures are typed there).

    ``mare``: ``None`` (the SDP) or a :class:`~platoon_design.gains.mare.MareNewtonPath`."""
    if xi is None:

        def neg(x):
            # a solver failure proves nothing about ξ: raised (SolverError), not scored
            if mare is None:
                P, _, _ = _mare_sdp_once(model, x, Wm, solver, None)
            else:
                try:
                    P = mare.solve(x)
                except SolverError:  # beyond double precision at this ξ: not a candidate
                    P = None
            if P is None or lmi.min_eig(P) <= 0:
                return math.inf
            return -float(_block_decay(model, _riccati_K(model, P, center), P, lams).min())

        xi = search_xi(neg, lo, hi, xatol=1e-6)
    elif not lo < xi < hi:
        which = "consensus disc" if xi <= lo else "(13) MARE ξ bound"
        raise InfeasibleDesignError(
            f"xi={xi:.6g} is outside the admissible window ({lo:.6g}, {hi:.6g}); failed "
            f"condition {which}",
            condition=which,
            details={"xi": xi, "low": lo, "high": hi},
        )
    if mare is None:
        P, stats = solve_mare_general(model, xi, Wm, solver)
    else:
        P = mare.solve(xi)
        stats = lmi.SolverStats("numpy Newton (MARE continuation)", "optimal", mare.steps, 0.0)
    K = _riccati_K(model, P, center)
    w, margins = _certify(topology, model, K, P)
    if not w.decay_rate > 0:
        raise _gave_up("Riccati", topology, K, P, w)
    from .mare import mare_residual

    margins["mare_residual"] = mare_residual(model, xi, Wm, P)
    stats = lmi.SolverStats(stats.solver, stats.status, stats.num_solves, time.perf_counter() - t0)
    return K, P, w, margins, stats, {"W": Wm, "xi": xi, "xi_window": win}


# ---------------------------------------------------------------------------- polygon LMI
def polygon_vertices(topology) -> np.ndarray:
    """Vertices (complex) of a convex polygon containing the spectrum of ``H``."""
    if not topology.directed:
        return np.array([topology.lambda_min, topology.lambda_max], dtype=complex)
    lams = distinct_eigenvalues(topology)
    if np.all(lams.imag == 0):  # a real spectrum: the segment [min λ, max λ] (or a point)
        r = lams.real
        return np.unique(np.array([r.min(), r.max()])).astype(complex)
    pts = np.column_stack([lams.real, lams.imag])
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(pts)
        verts = lams[hull.vertices]
    except QhullError:  # collinear: the two ends of the segment
        t = np.argsort(lams.real + 1e-9 * lams.imag)
        verts = lams[[t[0], t[-1]]]
    if verts.size <= _MAX_VERTICES:
        return verts
    c = 0.5 * (lams.real.min() + lams.real.max())
    r = float(np.abs(lams - c).max())
    m = _MAX_VERTICES
    return c + (r / math.cos(math.pi / m)) * np.exp(2j * math.pi * np.arange(m) / m)


_GLMI_CACHE: dict = {}


def _glmi_problem(n: int, m: int, nv: int, cplx: bool, attack: bool):
    """DPP decay LMI at ``nv`` vertices for an ``n``-state, ``m``-input model (cached)."""
    import cvxpy as cp

    key = (n, m, nv, cplx, attack)
    if key in _GLMI_CACHE:
        return _GLMI_CACHE[key]
    Q = cp.Variable((n, n), symmetric=True)
    Y = cp.Variable((m, n))
    alpha = cp.Parameter(nonneg=True)
    AmI = cp.Parameter((n, n))
    Br = [cp.Parameter((n, m)) for _ in range(nv)]
    Bi = [cp.Parameter((n, m)) for _ in range(nv)] if cplx else []
    Gr_ = [cp.Parameter((n, n)) for _ in range(nv)] if attack else []
    Gi_ = [cp.Parameter((n, n)) for _ in range(nv)] if attack and cplx else []
    cons = [Q >> np.eye(n)]
    Z = np.zeros((n, n))
    for v in range(nv):
        variants = [(0, False)] + ([(0, True)] if attack else [])
        for _, att in variants:
            Gr = AmI @ Q - Br[v] @ Y - (Gr_[v] @ Q if att else 0)
            Lr = cp.bmat([[-alpha * Q - Gr - Gr.T, Gr.T], [Gr, Q]])
            if cplx:
                Gi = -Bi[v] @ Y - (Gi_[v] @ Q if att else 0)
                Li = cp.bmat([[-(Gi - Gi.T), -Gi.T], [Gi, Z]])
                L = cp.bmat([[Lr, -Li], [Li, Lr]])
            else:
                L = Lr
            cons.append(0.5 * (L + L.T) >> 0)
    prob = cp.Problem(cp.Minimize(cp.trace(Q)), cons)
    _GLMI_CACHE[key] = (prob, Q, Y, alpha, AmI, Br, Bi, Gr_, Gi_)
    return _GLMI_CACHE[key]


def design_lmi(topology, model, g, solver, tol):
    """Polygon-vertex LMI route for a general model / directed graph."""
    t0 = time.perf_counter()
    n, m = model.n_states, model.n_inputs
    verts = polygon_vertices(topology)
    cplx = bool(np.any(verts.imag != 0))
    prob, Q, Y, alpha_p, AmI, Br, Bi, Gr_, Gi_ = _glmi_problem(n, m, verts.size, cplx, bool(g))
    A, B = model.A, model.B
    E = np.zeros((m, n))
    E[:, 1] = 1.0
    AmI.value = A - np.eye(n)
    for v, lam in enumerate(verts):
        Br[v].value = lam.real * B
        if cplx:
            Bi[v].value = lam.imag * B
        if g:
            Gr_[v].value = lam.real * g * (B @ E)
            if cplx:
                Gi_[v].value = lam.imag * g * (B @ E)
    offsets = (0.0, g) if g else (0.0,)
    probe = DecayProbe(prob, alpha_p, solver)

    best = None

    def feasible(a):
        status = probe.undecided(a)  # a failed solve: undecided, warned about below
        if status is None or (best is not None and status in lmi.INACCURATE_STATUSES):
            return None  # once a point is found, an inaccurate one does not move the bracket
        Qv = 0.5 * (Q.value + Q.value.T)
        P = np.linalg.inv(Qv)
        P = 0.5 * (P + P.T)
        K = Y.value @ P
        w = _certificate(topology, model, [_offset(K, o) for o in offsets], P)
        return (w.block_decay_rate, K, P, status) if w.block_decay_rate > 0 else None

    a, hi, best = first_feasible(feasible, 0.5, floor=1e-12)
    if best is None:
        alpha_min, smallest = probe.smallest()
        if smallest in lmi.INFEASIBLE_STATUSES:
            raise InfeasibleDesignError(
                "no gain K makes (A − λBK)ᴴP(A − λBK) ≺ P at every vertex of the polygon "
                "enclosing the spectrum of H"
                + (f" with attack margin {g}" if g else "")
                + f" (decay LMI infeasible down to α = {alpha_min:.1e})",
                condition="decay LMI",
                details={"vertices": [complex(v) for v in verts], "attack_margin": g},
            )
        raise SolverError(
            f"{solver} could not resolve a certified decay rate down to α = {alpha_min:.1e} "
            f"(last outcome: {smallest})"
        )
    lo, hi, best = bisect_best(feasible, a, hi, best, tol=tol)
    _, K, P, status = best
    if status in lmi.INACCURATE_STATUSES:
        lmi.warn_inaccurate(solver, "the decay-rate LMI")
    w, margins = _certify(topology, model, K, P, gain_offsets=offsets)
    if not w.decay_rate > 0:
        raise _gave_up("LMI", topology, K, P, w)
    margins["bisection_lower"] = lo
    margins["bisection_upper"] = hi
    probe.report_failures(margins)
    margins["polygon_vertices"] = int(verts.size)
    stats = lmi.SolverStats(solver, status, probe.num_solves, time.perf_counter() - t0)
    return K, P, w, margins, stats, {"attack_margin": g}
