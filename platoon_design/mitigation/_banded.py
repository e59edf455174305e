"""Extreme eigenpairs of banded grounded Laplacians without an ``N×N`` matrix (private).

``H`` is given in LAPACK's lower band storage ``ab`` (``ab[k, j] = H[j + k, j]``). Ends of the
spectrum come from bisection on banded Cholesky factorisations (definiteness tests, ``O(N b²)``
each), eigenvectors from (block) inverse iteration with banded Cholesky solves.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
from scipy.linalg.lapack import dpbtrf as _dpbtrf

__all__ = ["banded_extremes"]


#: Absolute accuracy of :func:`banded_extremes` inside the search (eigenvalues are
#: ``O(degree)``; the search resolves ``λ`` to ``1e-9``).
SEARCH_ATOL = 1e-12


def _definite_edge(
    ab: np.ndarray, lo: float, hi: float, *, upper: bool, atol: float, rtol: float
) -> float:
    """An end of the spectrum of the banded symmetric ``H`` (lower storage ``ab``) by bisection
    on definiteness: ``σI − H ≻ 0`` iff ``σ > λ_max`` (``upper``), ``H − σI ≻ 0`` iff
    ``σ < λ_min``. Each test is one banded Cholesky factorisation (LAPACK ``dpbtrf``,
    ``O(N b²)``, backward stable); ``[lo, hi]`` must bracket the eigenvalue. Stops when
    ``hi − lo ≤ atol + rtol·hi``."""
    M = -ab if upper else ab.copy()
    d0 = M[0].copy()
    while hi - lo > atol + rtol * abs(hi):
        mid = 0.5 * (lo + hi)
        if not lo < mid < hi:
            break
        M[0] = d0 + mid if upper else d0 - mid
        definite = _dpbtrf(M, lower=1)[1] == 0
        if definite == upper:
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


def banded_extremes(
    ab: np.ndarray, *, atol: float = SEARCH_ATOL, rtol: float = 0.0
) -> tuple[float, float]:
    """``(λ_min, λ_max)`` of a grounded Laplacian ``H`` in lower band storage ``ab``.

    Bisection on banded Cholesky factorisations (:func:`_definite_edge`), ``O(N b²)`` per
    step, about 42 steps per end at the default ``atol``; ``rtol=4·eps`` gives both ends to a
    few ulps (as :attr:`Topology.lambda_max <platoon_design.topology.Topology.lambda_max>`
    does). It replaces ``scipy.linalg.eig_banded(select="i")``, which allocates an ``N×N``
    work matrix (``O(N²)`` time and memory). Brackets: ``0 ≤ λ_min ≤ min_i H_ii`` and
    ``max_i H_ii ≤ λ_max ≤ 2 max_i H_ii`` (Gershgorin: the off-diagonal row sum of ``H`` is
    the follower degree, at most the degree ``H_ii``).
    """
    d = ab[0]
    dmax = float(d.max())
    lo = _definite_edge(ab, 0.0, float(d.min()), upper=False, atol=atol, rtol=rtol)
    hi = _definite_edge(ab, dmax, 2.0 * dmax, upper=True, atol=atol, rtol=rtol)
    return lo, hi


def _inverse_iteration(ab: np.ndarray, sigma: float, q: int, *, upper_end: bool, iters: int = 4):
    """Orthonormal basis of the ``q`` eigenvectors of the banded ``H`` nearest ``sigma``
    (``sigma`` just outside the spectrum, so the shifted matrix is definite)."""
    n = ab.shape[1]
    shifted = -ab if upper_end else ab.copy()
    shifted[0] += sigma if upper_end else -sigma
    rng = np.random.default_rng(12345)
    V = rng.standard_normal((n, q))
    for _ in range(iters):
        try:
            V = sla.solveh_banded(shifted, V, lower=True)
        except np.linalg.LinAlgError:
            shifted[0] += 1e-9 * (1.0 + abs(sigma))
            V = sla.solveh_banded(shifted, V, lower=True)
        V, _ = np.linalg.qr(V)
    return V
