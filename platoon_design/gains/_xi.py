"""The admissible ``ξ`` window of conditions (13) and (15) (:func:`platoon_design.xi_window`).

For an undirected topology, from the extreme eigenvalues of ``L̄`` (``spectrum="laplacian"``,
as written in the paper) or of ``H`` (``"pinned"``); for a directed one, the complex
consensus disc of :mod:`platoon_design.gains._general_design`. Both Riccati routes check the window
(:func:`require_window`) and search it for the best ``ξ`` (:func:`search_xi`) alike.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from .._brent import fminbound
from .._checks import check_choice, check_type
from .._choices import SPECTRA as SPECTRA
from ..errors import InfeasibleDesignError
from ..model import PlatoonModel
from ..topology import Topology
from ._closed_loop import distinct_eigenvalues


# ---------------------------------------------------------------------------- ξ window
def _spectrum_pair(topology: Topology, spectrum: str) -> tuple[float, float]:
    if spectrum == "laplacian":
        return topology.laplacian_extremes()
    return topology.lambda_min, topology.lambda_max


def xi_window(topology: Topology, *, spectrum: str = "laplacian") -> dict:
    """Admissible ``ξ`` from (13) and (15), with each condition's own bound.

    (13): ``∏|λ_j^u(A)| < ξ⁻¹ < (1 + r)/(1 − r)`` with ``r = λ_a/λ_b``; for the double
    integrator ``∏|λ^u(A)| = 1`` so ``ξ < 1``.
    (15): ``(1 − ξ)c < λ_i < (1 + ξ)c`` for every ``i``, with ``c = (λ_a + λ_b)/2``, i.e.
    ``ξ > max(1 − λ_1/c, λ_N/c − 1)``.
    Here ``(λ_a, λ_b) = (λ̄_2, λ̄_{N+1})`` for ``spectrum="laplacian"`` (as written) and
    ``(λ_1, λ_N)`` for ``spectrum="pinned"``.

    The window is never empty: ``λ_1 > 0`` and ``λ_N ≤ λ̄_{N+1} < λ̄_2 + λ̄_{N+1}`` (Cauchy
    interlacing, ``H`` being a principal submatrix of ``L̄``), so both lower ends are below 1;
    it does become very thin for long platoons, ``(1 − O(1/N²), 1)``.

    The ``λ_N`` term of (15) never binds: interlacing gives ``λ_1 + λ_N ≤ λ̄_2 + λ̄_{N+1} = 2c``
    (``spectrum="laplacian"``), i.e. ``λ_N/c − 1 ≤ 1 − λ_1/c``, with equality by definition of
    ``c`` for ``spectrum="pinned"``. The code keeps the term, so ``low_15`` is (15) as printed;
    ``tests/test_synthesis.py`` checks on random graphs that it equals ``1 − λ_1/c``.

    A directed topology gets the window of the complex consensus disc instead
    (:mod:`platoon_design.gains._general_design`): ``low`` is the smallest ``ξ`` of a disc
    ``|λ − c| ≤ ξc`` containing every eigenvalue of ``H``, ``center`` its ``c`` (keys
    ``low``, ``high``, ``low_disc``, ``center``, ``radius``, ``spectrum``, ``eigenvalues``).

    Parameters
    ----------
    topology : Topology
    spectrum : {"laplacian", "pinned"}
        Which eigenvalues enter (13) and (15) (:mod:`platoon_design.gains.synthesis`).

    Returns
    -------
    dict
        ``low``, ``high`` (the open window), ``low_13``, ``low_15``, ``rhs_13`` (the right
        side of (13)), ``center`` ``c`` and the eigenvalues used.
    """
    check_type("topology", topology, Topology)
    spectrum = check_choice("spectrum", spectrum, SPECTRA)
    if topology.directed:
        return disc_window(topology, PlatoonModel())
    la, lb = _spectrum_pair(topology, spectrum)
    r = la / lb
    rhs13 = (1 + r) / (1 - r) if r < 1 else math.inf
    low13 = 1.0 / rhs13
    c = (la + lb) / 2.0
    low15 = max(1 - topology.lambda_min / c, topology.lambda_max / c - 1)
    return {
        "low": max(low13, low15, 0.0),
        "high": 1.0,
        "low_13": low13,
        "low_15": low15,
        "rhs_13": rhs13,
        "center": c,
        "eigenvalues": (la, lb),
        "spectrum": spectrum,
    }


def require_window(win: dict, message: str, *, condition: str) -> tuple[float, float]:
    """``(low, high)`` of the ξ window ``win``, or an error when it is empty.

    Parameters
    ----------
    win : dict
        A window of :func:`xi_window` (or of the consensus disc).
    message : str
        What each end needs, formatted with the keys of ``win`` (``"ξ > {low:.6g}"``) after
        ``"the ξ window is empty: "``.
    condition : str
        The failed condition named by the error.

    Raises
    ------
    InfeasibleDesignError
        ``not low < high``; ``details`` holds the window without its eigenvalues.
    """
    lo, hi = win["low"], win["high"]
    if not lo < hi:
        raise InfeasibleDesignError(
            "the ξ window is empty: " + message.format(**win),
            condition=condition,
            details={k: v for k, v in win.items() if k != "eigenvalues"},
        )
    return lo, hi


def search_xi(neg_decay: Callable[[float], float], lo: float, hi: float, *, xatol: float) -> float:
    """The ``ξ`` of the open window ``(lo, hi)`` that minimises ``neg_decay`` (bounded search).

    The certified decay vanishes as ``ξ → 1`` while ``P`` blows up like ``(1 − ξ²)⁻²``: the
    search runs over ``[lo + 10⁻⁹·span, hi − 10⁻⁴]`` (or up to 99% of the window when it is
    narrower), ``xatol`` its tolerance.
    """
    span = hi - lo
    top = max(hi - 1e-4, lo + 0.99 * span) if span > 1e-4 else lo + 0.99 * span
    # SciPy's bounded Brent method, ported (_brent): no scipy.optimize import at start-up
    return fminbound(neg_decay, lo + 1e-9 * span, top, xatol=xatol)


def xi_high(model) -> float:
    """``1/∏|λᵘ(A)|`` for one input (the MARE's critical ξ), 1 for several inputs (capped)."""
    mu = np.abs(np.linalg.eigvals(model.A))
    prod = float(np.prod(mu[mu >= 1.0])) if np.any(mu >= 1.0) else 1.0
    if model.n_inputs == 1:
        return min(1.0, 1.0 / prod)
    return 1.0


def disc_window(topology, model) -> dict:
    """The ξ window and centre of the consensus disc for a directed topology (module docstring)."""
    lams = distinct_eigenvalues(topology)
    if np.any(lams.real <= 0):
        raise InfeasibleDesignError(
            "an eigenvalue of H has a non-positive real part; no consensus disc excludes 0",
            condition="consensus disc",
            details={"min_real": float(lams.real.min())},
        )
    mod2 = np.abs(lams) ** 2
    us = lams.real / mod2

    def f(u):
        return float(np.max(1.0 - 2.0 * u * lams.real + u * u * mod2))

    lo, hi = float(us.min()), float(us.max())
    # f is the maximum of convex quadratics and its minimiser lies in [min u_l, max u_l]:
    # bisection on the sign of the active quadratic's derivative, to machine precision
    for _ in range(200):
        u = 0.5 * (lo + hi)
        if not lo < u < hi:
            break
        j = int(np.argmax(1.0 - 2.0 * u * lams.real + u * u * mod2))
        if lams.real[j] < u * mod2[j]:
            hi = u
        else:
            lo = u
    u = 0.5 * (lo + hi)
    xi_min = math.sqrt(max(f(u), 0.0))
    return {
        "low": xi_min,
        "high": xi_high(model),
        "low_disc": xi_min,
        "center": 1.0 / u,
        "radius": xi_min / u,
        "spectrum": "pinned",
        "eigenvalues": (float(lams.real.min()), float(np.abs(lams).max())),
    }
