r"""Gain synthesis: the paper's modified-Riccati route and direct LMI synthesis.

Conventions
-----------
* The controller is ``u_i = K q̂_i`` with ``K = [k_p, k_v]`` (a ``1×2`` row); the closed loop
  of the tracking error is ``δ(t+1) = (I_N ⊗ A − H ⊗ BK) δ(t)``, block-diagonal in the
  eigenbasis of ``H`` with blocks ``A − λ_l BK`` (eq. (9)).
* A *decay rate* ``α`` is per step: ``V(δ(t+1)) ≤ (1 − α) V(δ(t))`` with
  ``V = δᵀ(I ⊗ P)δ``. Per second it is ``−ln(1 − α)/T``.
* ``spectrum="laplacian"`` evaluates (13), (15) and (16) with the eigenvalues ``λ̄_2``,
  ``λ̄_{N+1}`` of the leader-inclusive Laplacian ``L̄``, as the paper writes them;
  ``spectrum="pinned"`` uses ``λ_1``, ``λ_N`` of ``H`` instead (what the paper's numbers for
  (13) actually used, and what the theory of You & Xie needs).

Two facts used throughout (proved here, tested in ``tests/test_synthesis.py``):

**Endpoint lemma.** For any ``K`` and ``λ > 0`` the spectral radius ``ρ(A − λBK)`` is
quasi-convex in ``λ`` (non-increasing, then non-decreasing). *Proof.* The characteristic
polynomial is ``z² − (2 − aλ)z + (1 − cλ)`` with ``a = T k_v``, ``c = T(k_v − T k_p)``; its
discriminant is ``λ(a²λ − 4T²k_p)``. Where the roots are complex, ``ρ² = 1 − cλ`` is
monotone in ``λ``. Where they are real, ``ρ = (|2 − aλ| + g(λ))/2`` with
``g = √(a²λ² − 4T²k_pλ)``; since ``g'² = a² + (4T²k_p)²/(4g²) > a²``, ``ρ' ≥ (g' − a)/2 > 0``:
``ρ`` increases. The complex region is an initial interval ``(0, 4T²k_p/a²)`` (empty when
``k_p ≤ 0``), so ``ρ`` first moves monotonically and then increases. Hence
``max_l ρ(A − λ_l BK) = max(ρ(A − λ_1BK), ρ(A − λ_NBK))``: the spectral radius of the whole
``2N×2N`` closed loop needs only the two extreme eigenvalues of ``H``.

**Convexity lemma.** For fixed ``K`` and ``P ≻ 0``, ``λ ↦ (A − λBK)ᵀP(A − λBK)`` is a convex
quadratic matrix function (its second derivative is ``2(BK)ᵀP(BK) ⪰ 0``). So if
``(A − λBK)ᵀP(A − λBK) ⪯ (1 − α)P`` holds at ``λ_1`` and ``λ_N`` it holds on ``[λ_1, λ_N]``, in
particular at every eigenvalue of ``H``. In the variables ``Q = P⁻¹``, ``Y = KQ`` the same
condition is the LMI ``[[(1 − α)Q, (AQ − λBY)ᵀ], [AQ − λBY, Q]] ⪰ 0`` (Schur complement), so
direct synthesis imposes it at the two extreme eigenvalues only.

Directed topologies and general models
--------------------------------------
The two lemmas above are for the paper's model on an undirected graph, and the routes of this
module keep that case bit for bit. A directed topology (``H`` not symmetric, complex
eigenvalues, not diagonalisable in general) or another :class:`PlatoonModel` goes through
:mod:`platoon_design.gains._general_design`: the Riccati route with the complex consensus disc
(Hengster-Movric, You, Lewis and Xie, 2013), the LMI route at the vertices of a polygon
enclosing the spectrum, and the graph-weighted certificates and exact stability test of
:mod:`platoon_design.gains.stability` (Lemma 1 generalised), each re-checked on the full closed loop.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .. import _serial, lmi
from .._checks import check_choice, check_real, check_type
from .._choices import SYNTHESIS_METHODS as METHODS
from ..errors import InfeasibleDesignError, SolverError
from ..model import PlatoonModel
from ..topology import Topology
from . import _paper_lmi
from ._exact import RATIONAL_BELOW as _RATIONAL_BELOW
from ._exact import rational_decay
from ._xi import SPECTRA, require_window, search_xi, xi_window
from .graph_certificates import GraphWeighting
from .mare import (
    _as_W,
    _closed_form,
    _residual,
    _solve_mare_sdp,
    mare_closed_form,
    mare_residual,  # noqa: F401  (re-exported)
    solve_mare,
)
from .stability import (  # noqa: F401  (re-exported: synthesis was their home)
    StabilityRegion,
    _as_gain,
    _balance,
    _model,
    _rho_at,
    certified_decay,
    is_stable,
    spectral_radius,
    stability_region,
    verify_certificate,
)

#: Checks of the paper model's Riccati design (``design_gains(verify=...)``).
VERIFY = ("numpy", "sdp")

__all__ = [
    "GainDesign",
    "StabilityRegion",
    "certified_decay",
    "design_gains",
    "is_stable",
    "mare_closed_form",
    "solve_mare",
    "spectral_radius",
    "stability_region",
    "xi_window",
]


# ---------------------------------------------------------------------------- result
def _xi_window(data):
    """``xi_window`` read back from JSON: its pairs as tuples again."""
    if data is None:
        return None
    return {k: (tuple(v) if isinstance(v, list) else v) for k, v in data.items()}


@dataclass(frozen=True, eq=False)
class GainDesign(_serial.Record):
    """A certified consensus gain ``K = [k_p, k_v]``.

    Attributes
    ----------
    K : ndarray, shape (1, 2)
        The gain.
    P : ndarray, shape (2, 2)
        Lyapunov certificate: ``(A − λBK)ᵀP(A − λBK) ⪯ (1 − decay_rate) P`` for every
        eigenvalue ``λ`` of ``H`` (re-checked with numpy; see ``margins``).
    decay_rate : float
        Certified decay per step of ``V = δᵀ(I ⊗ P)δ`` (directed topology:
        ``V = δᵀ(Π ⊗ P)δ`` with the graph weighting ``weighting``).
    spectral_radius : float
        ``ρ(J)`` of (9) over every eigenvalue of ``H``.
    stability_region : StabilityRegion
        Lemma 1 at this ``k_p``; ``attack_threshold_kv`` is its upper end.
    margins : dict
        Numbers of the independent re-check (smallest eigenvalues of the certificate LMIs,
        MARE residuals, cross-check differences).
    weighting : GraphWeighting or None
        Graph part ``Π`` of the certificate for a directed topology or a model other than the
        paper's (``None`` for the paper's model on an undirected graph, where ``Π = I``).
    """

    K: np.ndarray
    P: np.ndarray
    method: str
    topology: Topology = field(repr=False)
    model: PlatoonModel = field(repr=False)
    decay_rate: float
    spectral_radius: float
    stability_region: StabilityRegion = field(repr=False)
    W: np.ndarray | None = field(default=None, repr=False)
    xi: float | None = None
    xi_window: dict | None = field(default=None, repr=False)
    spectrum: str | None = None
    attack_margin: float = 0.0
    margins: dict = field(default_factory=dict, repr=False)
    solver_stats: lmi.SolverStats | None = field(default=None, repr=False)
    weighting: GraphWeighting | None = field(default=None, repr=False)

    _codec_write = _serial.codec(omit_default=("weighting",))
    _codec_read = _serial.codec(decode={"xi_window": _xi_window})

    @classmethod
    def from_dict(cls, data) -> GainDesign:
        """Inverse of :meth:`to_dict`; the certificate is re-checked, never trusted.

        Raises
        ------
        SerializationError
            Bad data, or a stored ``K``, ``P``, rate, spectral radius or stability region
            that the numpy re-check of :func:`platoon_design._recheck.gain_design` refuses.
        """
        from .. import _recheck

        gd = _serial.from_dict(cls, data, **cls._codec_read)
        _recheck.gain_design(gd)
        return gd

    @property
    def kp(self) -> float:
        return float(self.K[0, 0])

    @property
    def kv(self) -> float:
        return float(self.K[0, 1])

    @property
    def kv_margin(self) -> float:
        """Actual margin in ``k_v``: distance from ``k_v`` up to the stability edge
        (``attack_threshold_kv − k_v``); a gain attack raising ``k_v`` by less keeps the
        platoon stable."""
        return self.stability_region.kv_high - self.kv

    @property
    def attack_threshold_kv(self) -> float:
        """Smallest attacked ``k_v`` that destabilises the platoon (Lemma 1 upper end)."""
        return self.stability_region.kv_high

    @property
    def decay_rate_per_second(self) -> float:
        return (
            -math.log(1.0 - self.decay_rate) / self.model.sampling_time
            if self.decay_rate < 1
            else math.inf
        )

    def __repr__(self) -> str:
        xi = "" if self.xi is None else f", xi={self.xi:.10g}"
        r = self.stability_region
        return (
            f"GainDesign(method={self.method!r}, K=[{self.kp:.6g}, {self.kv:.6g}]{xi}, "
            f"decay_rate={self.decay_rate:.6g}, spectral_radius={self.spectral_radius:.6g}, "
            f"stability_region=(kv_low={r.kv_low:.6g}, kv_high={r.kv_high:.6g}))"
        )

    def __eq__(self, other) -> bool:
        return isinstance(other, GainDesign) and self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]


def design_gains(
    topology: Topology,
    model: PlatoonModel | None = None,
    *,
    method: str = "riccati",
    xi: float | None = None,
    W=None,
    spectrum: str = "laplacian",
    attack_margin: float = 0.0,
    solver: str = "CLARABEL",
    tol: float = 1e-4,
    kv_margin: float | None = None,
    verify: str = "numpy",
) -> GainDesign:
    """Design a consensus gain ``K`` with a checkable Lyapunov certificate.

    Any topology (undirected or directed) and any :class:`PlatoonModel`. The paper's Euler
    double integrator on an undirected graph takes the routes below unchanged; a directed
    graph or another model takes their generalisations (:mod:`platoon_design.gains._general_design`):
    the Riccati route with the complex consensus disc ``|λ − c| ≤ ξc`` (its ξ window comes
    from the disc enclosing the spectrum of ``H``), the LMI route at the vertices of a polygon
    enclosing the spectrum, and for a directed graph a graph-weighted certificate
    ``V = δᵀ(Π ⊗ P)δ`` (:mod:`platoon_design.gains.stability`), re-checked on the full closed loop.

    Parameters
    ----------
    topology : Topology
        Communication topology (leader pinning included).
    model : PlatoonModel, optional
        Vehicle model; default ``PlatoonModel(sampling_time=0.2)``.
    method : {"riccati", "lmi"}
        ``"riccati"``: the paper's route (13)–(16): ``P`` the maximal solution of the MARE
        (14) (for the paper's model in the closed form of :func:`mare_closed_form`, its
        residual re-checked; ``verify="sdp"`` also solves (14) as an SDP), ``K`` from (16).
        Other models and directed topologies solve (14) as an SDP; where it hits its accuracy
        limit (long undirected platoons: the ξ window is ``(1 − O(1/N²), 1)``) the route
        falls back to a numpy Newton continuation of (14)
        (:class:`~platoon_design.gains.mare.MareNewtonPath`, re-checked alike) and says so:
        ``solver_stats.solver`` names it, ``margins["mare_newton_fallback"] == 1``.
        ``"lmi"``: direct synthesis in ``Q = P⁻¹``, ``Y = KQ`` imposed at ``λ_min(H)`` and
        ``λ_max(H)`` (convexity lemma in the module docstring), bisection on the decay rate of
        a DPP-parametrised problem compiled once.
    xi : float, optional
        Riccati parameter ``ξ``. ``None`` searches the admissible window for the ``ξ`` that
        maximises the certified decay rate. Outside the window raises
        :class:`~platoon_design.errors.InfeasibleDesignError`.
    W : float or (2, 2) array, optional
        Right-hand side of (14), default identity. ``K`` does not change when ``W`` is scaled.
    spectrum : {"laplacian", "pinned"}
        Which eigenvalues enter (13), (15), (16) (see the module docstring). A directed
        topology always uses the spectrum of ``H`` (recorded as ``"pinned"``).
    attack_margin : float, default 0
        ``"lmi"`` only: the same certificate must also hold with ``k_v + attack_margin``.
    solver : str, default "CLARABEL"
        cvxpy solver.
    tol : float, default 1e-4
        Relative tolerance of the decay-rate bisection (``"lmi"``).
    kv_margin : float, optional
        Required margin in ``k_v`` (``"lmi"`` only): the certificate (same ``P``, same rate)
        must also cover ``k_v + kv_margin`` (``attack_margin = kv_margin``), and the design's
        actual margin :attr:`GainDesign.kv_margin` (distance from ``k_v`` to the stability
        edge) is checked to be at least ``kv_margin``.
    verify : {"numpy", "sdp"}, default "numpy"
        How the paper model's Riccati design (undirected graph) is checked. Always: the MARE
        residual of the closed-form ``P`` (``margins["mare_residual"]``) and the decay
        certificate ``(A − λBK)ᵀP(A − λBK) ⪯ (1 − α)P`` at ``λ_min`` and ``λ_max``, which by
        the convexity lemma covers every eigenvalue of ``H`` (numpy,
        :func:`~platoon_design.gains.stability.verify_certificate`): a full certificate.
        ``"sdp"`` also solves (14) as an SDP and refuses the design when the two differ by
        more than ``1e-5`` (relative; ``margins["sdp_vs_closed_form"]``). Other routes solve
        SDPs anyway and take ``"numpy"`` only.

    Returns
    -------
    GainDesign

    Raises
    ------
    InfeasibleDesignError
        The ξ window is empty or ``xi`` lies outside it, or no gain meets the LMI.
    SolverError
        The SDP solver failed.

    Examples
    --------
    >>> d = design_gains(Topology.bidirectional(6), xi=0.98 ** 0.5)
    >>> np.round(d.K, 3)
    array([[0.126, 2.525]])
    >>> d.spectral_radius < 1
    True
    """
    check_type("topology", topology, Topology)
    model = _model(model)
    method = check_choice("method", method, METHODS)
    spectrum = check_choice("spectrum", spectrum, SPECTRA)
    attack_margin = check_real("attack_margin", attack_margin)
    tol = check_real("tol", tol, low=0.0, low_open=True)
    solver = lmi.check_solver(solver)
    verify = check_choice("verify", verify, VERIFY)
    if verify == "sdp" and (method != "riccati" or topology.directed or not model.is_paper_model):
        raise ValueError(
            "verify='sdp' applies to method='riccati' with the paper's model on an undirected "
            "topology (the closed-form route); the other routes solve their SDPs anyway"
        )
    if kv_margin is None:
        return _dispatch(
            topology, model, method, xi, W, spectrum, attack_margin, solver, tol, verify
        )
    kv_margin = check_real("kv_margin", kv_margin, low=0.0, low_open=True)
    if method != "lmi":
        raise ValueError(
            "kv_margin needs method='lmi': the same P must certify k_v and k_v + kv_margin"
        )
    if attack_margin and attack_margin != kv_margin:
        raise ValueError("give kv_margin or attack_margin, not both")
    d = _dispatch(topology, model, method, xi, W, spectrum, kv_margin, solver, tol, verify)
    if not d.kv_margin >= kv_margin:  # implied by the certificate; checked, never assumed
        raise InfeasibleDesignError(
            f"the design's k_v margin {d.kv_margin:.6g} is below the requested {kv_margin:g}",
            condition="k_v margin",
            details={"kv_margin": d.kv_margin, "requested": kv_margin},
        )
    return d


def _dispatch(topology, model, method, xi, W, spectrum, attack_margin, solver, tol, verify):
    if topology.directed or not model.is_paper_model:
        return _design_general(topology, model, method, xi, W, spectrum, attack_margin, solver, tol)
    if method == "riccati":
        if attack_margin:
            raise ValueError("attack_margin is supported by method='lmi' only")
        return _design_riccati(topology, model, xi, W, spectrum, solver, verify)
    if xi is not None or W is not None:
        raise ValueError("xi and W apply to method='riccati' only")
    # Lemma 1 with both k_v and k_v + g stabilising needs |g| < 2/(T λ_max): no LMI needed
    g_max = 2.0 / (model.sampling_time * topology.lambda_max)
    if abs(attack_margin) >= g_max:
        raise InfeasibleDesignError(
            f"no gain tolerates attack margin {attack_margin:g}: Lemma 1 needs "
            f"|g| < 2/(T·λ_max) = {g_max:.6g} (k_v and k_v + g both in "
            "(T·k_p, 2/(T·λ_max) + T·k_p/2))",
            condition="Lemma 1 attack margin",
            details={"attack_margin": attack_margin, "bound": g_max},
        )
    return _design_lmi(topology, model, attack_margin, solver, tol)


def _riccati_K(model, P, center):
    A, B = model.A, model.B
    return (B.T @ P @ A) / float((B.T @ P @ B).item()) / center


def _paper_decay(model, K, P, ends) -> float:
    """:func:`certified_decay` for the paper's model without argument checks (same operations,
    same floating-point result): the Riccati design's reported decay."""
    A, B = model.A, model.B
    D = _balance(P)
    Di = np.linalg.inv(D)
    Pt = D @ P @ D
    Ms = [Di @ (A - lam * B @ K) @ D for lam in ends]
    worst = -math.inf
    for mu in lmi.generalized_max_eigs([M.T @ Pt @ M for M in Ms], Pt):
        worst = max(worst, mu)
    return 1.0 - worst


def _search_decay(model, xi: float, W: np.ndarray, center: float, ends) -> float:
    """The decay rate of the Riccati design at ``ξ``, for the ξ search only: the closed-form
    ``P`` (:func:`~platoon_design.gains.mare._closed_form`), ``K`` of (16) and the decay at
    both ends, in scalar arithmetic on the balanced ``2×2`` blocks (no numpy calls).

    The operations of :func:`_paper_decay` written out for ``2×2``: with
    ``D = diag(p₁, p₃)^{-1/2}``, ``P̃ = DPD = [[1, r], [r, 1]] = LLᵀ`` and ``F̃ = D⁻¹FD``
    (``F = A − λBK``), the largest eigenvalue of the symmetric ``C = L⁻¹F̃ᵀP̃F̃L⁻ᵀ`` is
    ``(c₁₁ + c₂₂)/2 + hypot((c₁₁ − c₂₂)/2, c₁₂)`` (no cancellation when the two eigenvalues
    are close, as they are for long platoons). It agrees with :func:`_paper_decay` to
    rounding (``tests/synthesis/test_riccati_warm.py``); the design's decay is
    :func:`_paper_decay`'s, and is re-checked by
    :func:`~platoon_design.gains.stability.verify_certificate`.
    """
    P = _closed_form(model.sampling_time, xi, W)
    (a11, a12), (a21, a22) = model.A.tolist()
    b1, b2 = model.B[:, 0].tolist()
    p1, p2, p3 = float(P[0, 0]), float(P[0, 1]), float(P[1, 1])
    u1, u2 = b1 * p1 + b2 * p2, b1 * p2 + b2 * p3
    den = (u1 * b1 + u2 * b2) * center
    k1, k2 = (u1 * a11 + u2 * a21) / den, (u1 * a12 + u2 * a22) / den
    d1, d2 = 1.0 / math.sqrt(abs(p1)), 1.0 / math.sqrt(abs(p3))
    r = p2 * d1 * d2
    t = math.sqrt(1.0 - r * r)  # L = [[1, 0], [r, t]]
    worst = -math.inf
    for lam in ends:
        f11, f12 = a11 - lam * b1 * k1, a12 - lam * b1 * k2
        f21, f22 = a21 - lam * b2 * k1, a22 - lam * b2 * k2
        g12, g21 = f12 * d2 / d1, f21 * d1 / d2  # F̃
        m11 = f11 * (f11 + r * g21) + g21 * (r * f11 + g21)  # F̃ᵀP̃F̃
        m12 = f11 * (g12 + r * f22) + g21 * (r * g12 + f22)
        m22 = g12 * (g12 + r * f22) + f22 * (r * g12 + f22)
        c12 = (m12 - r * m11) / t  # L⁻¹ M L⁻ᵀ, L⁻¹ = [[1, 0], [−r/t, 1/t]]
        c22 = ((m22 - r * m12) - r * (m12 - r * m11)) / (t * t)
        mu = 0.5 * (m11 + c22) + math.hypot(0.5 * (m11 - c22), c12)
        worst = max(worst, mu)
    return 1.0 - worst


def _design_general(topology, model, method, xi, W, spectrum, g, solver, tol) -> GainDesign:
    """Directed topology or a model other than the paper's (:mod:`._general_design`)."""
    from . import _general_design as gen

    if method == "riccati":
        if g:
            raise ValueError("attack_margin is supported by method='lmi' only")
        if xi is not None:
            xi = check_real("xi", xi)
        if topology.directed:
            win = gen.disc_window(topology, model)
            spectrum = "pinned"
        else:
            win = xi_window(topology, spectrum=spectrum)
            win["high"] = gen.xi_high(model)
        K, P, w, margins, stats, extra = gen.design_riccati(topology, model, xi, W, win, solver)
        extra["spectrum"] = spectrum
    else:
        if xi is not None or W is not None:
            raise ValueError("xi and W apply to method='riccati' only")
        K, P, w, margins, stats, extra = gen.design_lmi(topology, model, g, solver, tol)
    return _result(
        topology, model, K, P, w.decay_rate, method, margins, stats, weighting=w, **extra
    )


def _design_riccati(topology, model, xi, W, spectrum, solver, verify) -> GainDesign:
    t0 = time.perf_counter()
    Wm = _as_W(W)
    win = xi_window(topology, spectrum=spectrum)
    lo, hi = require_window(
        win,
        "(13) needs ξ > {low_13:.6g}, (15) needs ξ > {low_15:.6g}, and ξ < 1",
        condition="(13)/(15) ξ window",
    )
    center = win["center"]
    T = model.sampling_time
    ends = (topology.lambda_min, topology.lambda_max)
    if xi is None:

        def neg_decay(x):
            return -_search_decay(model, x, Wm, center, ends)

        xi = search_xi(neg_decay, lo, hi, xatol=1e-10)
    else:
        xi = check_real("xi", xi)
        if not lo < xi < hi:
            which = "(15) consensus window" if xi <= win["low_15"] else "(13) ξ bound"
            if xi >= hi:
                which = "(13) ξ < 1 (unstable eigenvalues of A)"
            raise InfeasibleDesignError(
                f"xi={xi:.6g} is outside the admissible window ({lo:.6g}, {hi:.6g}); "
                f"failed condition {which}: (13) needs ξ > {win['low_13']:.6g}, "
                f"(15) needs ξ > {win['low_15']:.6g}",
                condition=which,
                details={"xi": xi, "low": lo, "high": hi},
            )
    P = _closed_form(T, xi, Wm)
    margins = {"mare_residual": _residual(model.A, model.B, xi, Wm, P)}
    stats = lmi.SolverStats("closed form", "optimal", 0, 0.0)
    if verify == "sdp":  # the SDP of (14) solved too, as a cross-check of the closed form
        P_sdp, stats = _solve_mare_sdp(model, xi, Wm, solver, P)
        margins["sdp_vs_closed_form"] = float(np.linalg.norm(P_sdp - P) / np.linalg.norm(P))
        if not margins["sdp_vs_closed_form"] <= 1e-5:  # a solver fault, not an infeasibility
            raise SolverError(
                "the SDP solution of (14) disagrees with the closed form by "
                f"{margins['sdp_vs_closed_form']:.2e} (relative)"
            )
    K = _riccati_K(model, P, center)
    decay = _paper_decay(model, K, P, ends)  # certified_decay's numbers, checks skipped
    # 1 − μ keeps ε/α relative accuracy: the exact decay instead
    if decay < _RATIONAL_BELOW:
        decay = min(decay, rational_decay(model, K, P, ends))
    if not decay > 0:
        raise InfeasibleDesignError(
            f"the Riccati gain is not certified: decay rate {decay:.3e} <= 0",
            condition="decay certificate",
        )
    margins.update(verify_certificate(topology, model, K, P, decay * (1 - 1e-9)))
    stats = lmi.SolverStats(stats.solver, stats.status, stats.num_solves, time.perf_counter() - t0)
    return _result(
        topology,
        model,
        K,
        P,
        decay,
        "riccati",
        margins,
        stats,
        W=Wm,
        xi=xi,
        xi_window=win,
        spectrum=spectrum,
    )


def _result(topology, model, K, P, decay, method, margins, stats, **extra) -> GainDesign:
    """Assemble a :class:`GainDesign`: spectral radius and Lemma 1 region at the final ``K``."""
    return GainDesign(
        K=K,
        P=P,
        method=method,
        topology=topology,
        model=model,
        decay_rate=decay,
        spectral_radius=spectral_radius(topology, model, K),
        stability_region=stability_region(topology, model, float(K[0, 0]), gain=K),
        margins=margins,
        solver_stats=stats,
        **extra,
    )


def _design_lmi(topology, model, g, solver, tol) -> GainDesign:
    """The paper model's LMI route (:mod:`platoon_design.gains._paper_lmi`), assembled."""
    K, P, decay, margins, stats = _paper_lmi.design_lmi(topology, model, g, solver, tol)
    return _result(topology, model, K, P, decay, "lmi", margins, stats, attack_margin=g)
