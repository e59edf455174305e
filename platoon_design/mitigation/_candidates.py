"""The certified candidate of a link set: its topology and both ends of its spectrum, re-computed.

Below :mod:`platoon_design.mitigation.search`, shared by the unconstrained and the
r-robust searches (:mod:`._robust`); conventions as in :mod:`.search`.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg.lapack import dpbtrf as _dpbtrf

from .._topology_parse import check_reachable
from ..topology import Topology
from ._banded import _definite_edge, banded_extremes
from ._heuristics import LinkSpace
from .results import (
    TopologyCandidate,
)


# ----------------------------------------------------------------------------- front ends
def _candidate(space: LinkSpace, x: np.ndarray, known=None) -> TopologyCandidate:
    """The topology of the link set ``x`` with both ends of its spectrum re-computed.

    ``known``: ``(λ_min, λ_max)`` the search found (to :data:`_banded.SEARCH_ATOL`); beyond
    ``N = 400`` the re-check then starts from a bracket ``±1e-10`` around them, which two
    banded Cholesky factorisations prove before the bisection narrows it to a few ulps
    (a wrong value falls back to the Gershgorin bracket), half the factorisations of a
    bisection from scratch.
    """
    idx = np.flatnonzero(x)
    links = tuple(space.links[e] for e in idx)  # candidate links are sorted (i, j)
    if space.n <= 400:
        topo = Topology(space.n, links, (1.0,) * len(links))
        ev = topo.eigenvalues
        return TopologyCandidate(topo, float(ev[0]), float(ev[-1]))
    # links the search generated: sorted, unique, in range; reachability checked here
    # (vectorised) rather than by the O(N) Python validation of the constructor
    check_reachable(space.n, links, False)
    topo = Topology._trusted(space.n, links, (1.0,) * len(links))
    # both ends to a few ulps by bisection on banded Cholesky factorisations, O(N b²) a step
    ab = space.band(x)
    if known is None:
        lmin, lmax = banded_extremes(ab, atol=0.0, rtol=4 * np.finfo(float).eps)
    else:
        lmin, lmax = _bracketed_extremes(ab, *known)
    return TopologyCandidate(topo, lmin, lmax)


def _is_definite(ab: np.ndarray, shift: float, *, upper: bool) -> bool:
    """``σI − H ≻ 0`` (``upper``) or ``H − σI ≻ 0``: one banded Cholesky factorisation."""
    M = -ab if upper else ab.copy()
    M[0] += shift if upper else -shift
    return _dpbtrf(M, lower=1)[1] == 0


def _bracketed_extremes(ab: np.ndarray, lmin0: float, lmax0: float) -> tuple[float, float]:
    """Both ends of the spectrum of ``H`` (band ``ab``) to a few ulps, starting from brackets
    around the search's values that are proven by definiteness before they are used."""
    rtol = 4 * np.finfo(float).eps
    d = ab[0]
    out = []
    for val, upper, full in (
        (lmin0, False, (0.0, float(d.min()))),
        (lmax0, True, (float(d.max()), 2.0 * float(d.max()))),
    ):
        delta = 1e-10 * (1.0 + abs(val))
        lo, hi = max(val - delta, 0.0), val + delta
        # λ_min in (lo, hi) iff H − lo·I ≻ 0 and not H − hi·I ≻ 0 (mirror for λ_max)
        if upper:
            proven = _is_definite(ab, hi, upper=True) and not _is_definite(ab, lo, upper=True)
        else:
            proven = _is_definite(ab, lo, upper=False) and not _is_definite(ab, hi, upper=False)
        if not proven:
            lo, hi = full
        out.append(_definite_edge(ab, lo, hi, upper=upper, atol=0.0, rtol=rtol))
    return out[0], out[1]


def _key_of(space: LinkSpace, c: TopologyCandidate) -> tuple:
    return tuple(sorted(int(e) for e in space.lookup(c.links)))


def _candidate_from_key(space: LinkSpace, key) -> TopologyCandidate:
    x = np.zeros(space.E, dtype=bool)
    x[list(key)] = True
    return _candidate(space, x)
