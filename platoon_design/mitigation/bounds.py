r"""Closed forms and certified lower bounds on the smallest achievable ``λ_max(H)``.

Conventions
-----------
Links have unit weight; ``H = L + D`` is the grounded Laplacian of
:class:`~platoon_design.topology.Topology` (leader = vehicle 0). ``k`` is the number of
followers the leader can pin (:meth:`BandwidthLimits.effective_fanout`), ``m = ⌈N/k⌉``.

Facts used here (each proved below, each tested against brute force):

1. **Monotonicity.** Adding link ``(i, j)`` adds ``(e_i − e_j)(e_i − e_j)ᵀ ⪰ 0`` to ``H``
   (a pin adds ``e_j e_jᵀ``), so by Weyl every eigenvalue of ``H`` is non-decreasing in the
   link set. Hence with limits that only forbid, an optimum is a spanning tree.

2. **Pinned paths.** A path of ``m`` followers pinned at one end has
   ``λ_max = 2 + 2cos(2π/(2m+1))`` and ``λ_min = 2 − 2cos(π/(2m+1))``; pinned at both ends,
   ``2 ± 2cos(π/(m+1))``. ``k`` balanced paths pinned at their ends (:func:`multi_path_lambda_max`)
   give ``2 + 2cos(2π/(2m+1))``.

3. **Structural lower bound** (:func:`structural_lower_bound`). For *every* topology in
   which at most ``k`` followers are pinned, ``λ_max(H) ≥ β(m)`` with
   ``β(m) = min_p λ_max(L(P_m) + e_p e_pᵀ)`` (a path of ``m`` followers pinned at one vertex
   ``p``). *Proof.* (A) If some follower has ``f ≥ 3`` follower neighbours, then
   ``H ⪰ L(G_followers) ⪰ L(K_{1,f})`` and ``λ_max(L(K_{1,f})) = f + 1 ≥ 4``. (B) Otherwise
   every follower has at most two follower neighbours, so each connected component of the
   follower graph is a path or a cycle; each component contains a pinned follower (it is
   reached from the leader), so there are at most ``k`` components and one of them, ``C``,
   has ``ℓ ≥ m`` vertices. ``H`` is block diagonal over the components, and
   ``H_C ⪰ L(P_ℓ) + e_p e_pᵀ`` for a Hamiltonian path ``P_ℓ`` of ``C`` and a pinned ``p``.
   The principal submatrix on ``m`` consecutive path vertices containing ``p`` is
   ``⪰ L(P_m) + e_p e_pᵀ``, and a principal submatrix has a smaller ``λ_max``; so
   ``λ_max(H) ≥ β(m)``. Since ``β(m) < 4``, the bound is ``β(m)`` in both cases. ∎
   ``β(m)`` is evaluated here by a tridiagonal eigenvalue solve for every ``p`` (no
   assumption on where the minimum is); it is attained at the end, ``p = 1``, i.e.
   ``β(m) = 2 + 2cos(2π/(2m+1))``: **the k-balanced-paths construction is exactly optimal
   whenever the limits allow it** (required/forbidden links or degree caps below 2 may not).
   The simpler ``λ* ≥ 4 − 3/m`` (:func:`simple_path_bound`) is valid but weaker:
   ``4 sin²(π/(2m+1)) ≤ 3/m`` for every ``m ≥ 1``.

4. **SDP relaxation over link weights** and Lagrangian bounds from any dual matrix: see
   :mod:`~platoon_design.mitigation.relaxation`.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg.lapack import dpttrf as _dpttrf

from .._checks import check_int
from ..errors import ResourceLimitError
from ..topology import _memory_budget
from .limits import BandwidthLimits

__all__ = [
    "multi_path_lambda_max",
    "pinned_path_lambda_max",
    "pinned_path_lambda_min",
    "simple_path_bound",
    "structural_lower_bound",
]

#: Safety subtracted from every certified bound (absolute, plus relative part).
_SAFETY = 1e-9


def _safe(x: float) -> float:
    return x - _SAFETY * (1.0 + abs(x))


# ----------------------------------------------------------------------------- closed forms
def pinned_path_lambda_max(m: int, *, ends: int = 1) -> float:
    """``λ_max(H)`` of a path of ``m`` followers pinned at one end (``ends=1``) or both (``2``).

    Parameters
    ----------
    m : int
        Number of followers on the path.
    ends : {1, 2}, default 1
        Pinned at one end (the leader's neighbour) or at both ends.

    Examples
    --------
    >>> round(pinned_path_lambda_max(6), 7)       # the BD topology of the paper
    3.7709121
    >>> round(pinned_path_lambda_max(2), 6)       # each branch of the appendix topology
    2.618034
    """
    m = check_int("m", m, low=1)
    ends = check_int("ends", ends, low=1, high=2)
    if ends == 1:
        return 2.0 + 2.0 * math.cos(2.0 * math.pi / (2 * m + 1))
    return 2.0 + 2.0 * math.cos(math.pi / (m + 1))


def pinned_path_lambda_min(m: int, *, ends: int = 1) -> float:
    """``λ_min(H)`` of a path of ``m`` followers pinned at one end or both ends.

    Parameters
    ----------
    m : int
        Number of followers on the path.
    ends : {1, 2}, default 1
        Pinned at one end (the leader's neighbour) or at both ends.

    Examples
    --------
    >>> round(pinned_path_lambda_min(6), 7)
    0.0581164
    """
    m = check_int("m", m, low=1)
    ends = check_int("ends", ends, low=1, high=2)
    if ends == 1:
        return 2.0 - 2.0 * math.cos(math.pi / (2 * m + 1))
    return 2.0 - 2.0 * math.cos(math.pi / (m + 1))


def multi_path_lambda_max(n: int, k: int) -> float:
    """``2 + 2cos(2π/(2m+1))``, ``m = ⌈n/k⌉``: ``k`` balanced paths pinned at their ends.

    Parameters
    ----------
    n : int
        Number of followers.
    k : int
        Number of paths (the leader's fan-out); ``m = ⌈n/k⌉``.

    Examples
    --------
    >>> round(multi_path_lambda_max(6, 3), 6)
    2.618034
    """
    n = check_int("n", n, low=1)
    k = check_int("k", k, low=1)
    return pinned_path_lambda_max(-(-n // min(k, n)))


def simple_path_bound(n: int, k: int) -> float:
    """The simpler valid bound ``4 − 3/⌈n/k⌉`` (weaker than :func:`structural_lower_bound`).

    Parameters
    ----------
    n : int
        Number of followers.
    k : int
        Number of paths (the leader's fan-out); ``m = ⌈n/k⌉``.

    Examples
    --------
    >>> simple_path_bound(6, 3)
    2.5
    """
    n = check_int("n", n, low=1)
    k = check_int("k", k, low=1)
    return 4.0 - 3.0 / (-(-n // min(k, n)))


def _beta(m: int) -> float:
    """``β(m) = min_p λ_max(L(P_m) + e_p e_pᵀ)`` over every pinned vertex ``p`` at once, ``O(m)``
    per bisection step.

    ``σI − T_p`` (``T_p = L(P_m) + e_p e_pᵀ``) differs from ``σI − L(P_m)`` only in entry
    ``(p, p)``, so its twisted ``LDLᵀ`` factorisation at ``p`` reuses the forward pivots
    ``f_i`` (rows ``< p``) and the backward pivots ``g_i`` (rows ``> p``) of ``σI − L(P_m)``:
    by Sylvester's law of inertia ``σI − T_p ≻ 0`` iff ``f_1..f_{p−1} > 0``,
    ``g_{p+1}..g_m > 0`` and ``γ_p = σ − a_p − 1 − 1/f_{p−1} − 1/g_{p+1} > 0``. Two
    tridiagonal factorisations (LAPACK ``dpttrf``) test every ``p``; ``β(m)`` is the smallest
    ``σ`` at which some ``σI − T_p`` is definite, found by bisection (no assumption on where
    the minimum is attained).
    """
    if m == 1:
        return 1.0
    a = np.full(m, 2.0)
    a[0] = a[-1] = 1.0
    ones = np.ones(m - 1)
    idx = np.arange(m)
    lo, hi = 2.0, 5.0  # λ_max(L(P_m)) ≥ 2; Gershgorin row sums of T_p are at most 5
    while hi - lo > 4 * np.finfo(float).eps * hi:
        mid = 0.5 * (lo + hi)
        if _some_pinned_path_definite(mid - a, ones, idx):
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


def _some_pinned_path_definite(D: np.ndarray, E: np.ndarray, idx: np.ndarray) -> bool:
    """Whether ``tridiag(E, D, E) − e_p e_pᵀ`` is positive definite for some ``p`` (twisted
    factorisations, see :func:`_beta`)."""
    m = D.size
    f, _, info_f = _dpttrf(D, E)
    g, _, info_b = _dpttrf(D[::-1].copy(), E)
    g = g[::-1]
    # f_i > 0 for every i < p (0-based) and g_i > 0 for every i > p
    p_hi = m - 1 if info_f == 0 else info_f - 1
    p_lo = 0 if info_b == 0 else m - info_b
    if p_lo > p_hi:
        return False
    p = idx[p_lo : p_hi + 1]
    gamma = D[p] - 1.0
    left, right = p > 0, p < m - 1
    gamma[left] -= 1.0 / f[p[left] - 1]
    gamma[right] -= 1.0 / g[p[right] + 1]
    return bool((gamma > 0).any())


def structural_lower_bound(n: int, limits: BandwidthLimits | int) -> float:
    """Certified lower bound ``β(⌈n/k⌉)`` on ``λ_max(H)`` of every admissible topology.

    Parameters
    ----------
    n : int
        Number of followers.
    limits : BandwidthLimits or int
        The limits (``k`` = :meth:`~BandwidthLimits.effective_fanout`) or ``k`` directly.

    Returns
    -------
    float
        ``β(m)`` minus a ``1e-9`` relative safety margin (fact 3 of the module docstring).

    Examples
    --------
    >>> round(structural_lower_bound(6, BandwidthLimits(3)), 6)
    2.618034
    """
    n = check_int("n", n, low=1)
    if isinstance(limits, BandwidthLimits):
        k = limits.effective_fanout(n)
    else:
        k = check_int("limits", limits, low=1)
    if k < 1:
        return 0.0
    m = -(-n // min(k, n))
    need, budget = 10 * 8 * m, _memory_budget()  # about ten float arrays of length m
    if need > budget:
        raise ResourceLimitError(
            f"n={n} (paths of m={m} followers) needs about {need / 2**30:.3g} GiB for the "
            f"bound, more than half the available memory ({budget / 2**30:.3g} GiB)"
        )
    return _safe(_beta(m))
