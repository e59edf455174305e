r"""The largest ``σ`` the dwell-class episode certificate of :mod:`._episode` certifies:
:func:`largest_sigma_episode`, a log-bisection on ``σ`` screened by single modes.

Conventions
-----------
* The grid is ``2^steps`` points of a log-bisection over ``[SIGMA_FLOOR·σ_max, σ_max]``;
  :func:`_grid_sigma` computes each point along the plain bisection's own path, so every
  ``σ`` tried (and the certificate returned) is the plain search's, bit for bit.
* A mode solved alone, with its own multipliers, is a relaxation of the joint problem: its
  failure proves the joint one infeasible at that ``σ``; a solver fault proves nothing.
* Every returned certificate is the joint solve's (:func:`._episode.certify_dwell_episode`),
  re-checked with numpy on all modes. The solves are looked up on :mod:`._episode` at call
  time (``_ep._solve``, ``_ep.certify_dwell_episode``), so one patch there reaches both.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import CertificateSearchError, SolverError
from . import _episode as _ep

__all__ = ["largest_sigma_episode"]

#: Steps of the log-bisection on σ over ``[SIGMA_FLOOR·σ_max, σ_max]`` (resolution
#: ``SIGMA_FLOOR^(−2^−steps)``, 1.11× with these values).
SIGMA_STEPS = 6
SIGMA_FLOOR = 2.0**-10


def _grid_sigma(hi: float, i: int, steps: int) -> float:
    """``σ`` of index ``i`` of the log-bisection grid over ``[SIGMA_FLOOR·hi, hi]``
    (``i = 0`` its lower end, ``2^steps`` its upper end), computed along the bisection's own
    path (``√(lo·hi)`` at each step), so the floats are those of a plain bisection ending at
    ``i``."""
    lo_f, hi_f = hi * SIGMA_FLOOR, hi
    lo_i, hi_i = 0, 2**steps
    while lo_i != i and hi_i - lo_i > 1:
        mid_i, mid_f = (lo_i + hi_i) // 2, math.sqrt(lo_f * hi_f)
        if i >= mid_i:
            lo_i, lo_f = mid_i, mid_f
        else:
            hi_i, hi_f = mid_i, mid_f
    return lo_f


def _mode_alone(lam_j, model, K, Kg, a, g, sigma) -> bool:
    """Mode ``λ_j``'s edge conditions alone (its own multipliers) solved: ``False`` proves
    the joint problem infeasible (a relaxation of it); a solver fault proves nothing and
    reads ``True``."""
    try:
        out = _ep._solve(np.array([lam_j]), model.A, model.B, K, Kg, a, g, sigma, 1.0 - _ep.THETA)
    except SolverError:
        return True
    return out is not None


def largest_sigma_episode(topology, K, Kg, *, max_attack: int, min_gap: int, model,
                          sigma_max: float, steps: int = SIGMA_STEPS,
                          screen: bool = True):  # fmt: skip
    """The largest ``σ ≤ sigma_max`` certified for ``D(a, g)`` on the log-bisection grid over
    ``[SIGMA_FLOOR·sigma_max, sigma_max]`` (``2^steps`` points below ``sigma_max``; when
    its lower end fails, ``σ = 0``) with its certificate; ``None`` when not even ``σ = 0``
    is certified.

    The answer is that of a plain bisection on the joint certificate (``screen=False``);
    with ``screen`` it is found with fewer joint solves (issue 22): single modes alone are
    a relaxation of the joint problem (the multipliers shared by the modes become free per
    mode), so the largest grid point every *suspect* mode passes alone (a bisection of
    ~0.1 s solves, starting with the mode of the largest ``λ``) bounds the answer from
    above; the joint problem is solved there first, and only if it fails are the other
    modes tested alone at that point (new failures become suspects and tighten the bound)
    and, when none fails, the joint problem searched down from the bound in doubling steps,
    then bisected (at most thirteen joint solves, against the plain bisection's seven;
    usually two or three). The certificate returned is always the joint solve's at the answer, re-checked with numpy
    on every mode (:class:`~._episode.DwellEpisodeCertificate`).

    Parameters
    ----------
    topology : Topology
    K, Kg : array_like (1, n)
    max_attack, min_gap : int
    model : PlatoonModel
    sigma_max : float
        Upper end (e.g. the closed-form ``σ*(K)`` of the safe loop: no quadratic certificate
        of the safe steps exists above it). Never tested itself.
    steps : int
        Bisection steps (grid resolution ``SIGMA_FLOOR^(−2^−steps)``).
    screen : bool
        Bound the answer by single-mode solves first (same answer when the certificate's
        feasibility is monotone in ``σ``, as it is exactly: a smaller ``σ`` shrinks the
        trigger set).

    Returns
    -------
    DwellEpisodeCertificate or None

    Raises
    ------
    CertificateSearchError
        Nothing certified and some solves ended in a solver fault (no proof).

    Examples
    --------
    >>> from platoon_design import Topology, PlatoonModel
    >>> c = largest_sigma_episode(Topology.bidirectional(3), [[0.3, 1.0]], [[0.3, 3.25]],
    ...                           max_attack=3, min_gap=30, model=PlatoonModel(),
    ...                           sigma_max=0.05)
    >>> 0 < c.sigma < 0.05 and c.period_decay < 1
    True
    """
    faults: list[SolverError] = []
    a, g = int(max_attack), int(min_gap)
    Kf = np.asarray(K, dtype=float).reshape(1, -1)
    Kgf = np.asarray(Kg, dtype=float).reshape(1, -1)
    hi = float(sigma_max)
    top = 2**steps  # index of sigma_max (never tested); 0 is SIGMA_FLOOR·sigma_max
    joint: dict[int, _ep.DwellEpisodeCertificate | None] = {}

    def attempt(s):
        try:
            return _ep.certify_dwell_episode(
                topology, Kf, Kgf, max_attack=a, min_gap=g, sigma=s, model=model
            )
        except SolverError as exc:  # no answer at this σ: the bracket stays a lower bound
            faults.append(exc)
            return None

    def at(i):
        if i not in joint:
            joint[i] = attempt(_grid_sigma(hi, i, steps))
        return joint[i]

    def at_zero():
        found = attempt(0.0)
        if found is None and faults:
            raise CertificateSearchError(
                f"the dwell episode certificate of D({a}, {g}) could not be "
                f"decided: {len(faults)} solver faults (last: {faults[-1]}); no proof that "
                "none exists",
                condition="required budget",
            ) from faults[-1]
        return found

    def bisect(lo_i, hi_i):
        """The certificate of the largest joint-certified index in ``[lo_i, hi_i)``
        (``lo_i`` certified, or ``-1``: then ``None`` when none is)."""
        while hi_i - lo_i > 1:
            mid = (lo_i + hi_i) // 2
            if at(mid) is None:
                hi_i = mid
            else:
                lo_i = mid
        return joint.get(lo_i)

    if not screen:
        if at(0) is None:
            return at_zero()
        return bisect(0, top)
    lam = _ep._distinct(topology.eigenvalues)
    alone: dict[tuple[int, int], bool] = {}

    def passes(j, i):
        if (j, i) not in alone:
            alone[j, i] = _mode_alone(lam[j], model, Kf, Kgf, a, g, _grid_sigma(hi, i, steps))
        return alone[j, i]

    suspects = [int(np.argmax(lam))]
    ub = top  # every joint-certified index is < ub
    while True:
        lo_i, hi_i = -1, ub  # largest index < ub that every suspect passes alone
        while hi_i - lo_i > 1:
            mid = (lo_i + hi_i) // 2
            if all(passes(j, mid) for j in suspects):
                lo_i = mid
            else:
                hi_i = mid
        if lo_i < 0:  # the grid's lower end fails already (proved by a mode alone)
            return at_zero()
        if at(lo_i) is not None:
            return joint[lo_i]
        ub = lo_i
        new = [j for j in range(lam.size) if j not in suspects and not passes(j, lo_i)]
        if not new:
            break
        suspects += new
    # the coupling through the shared multipliers binds: the joint answer is below ub,
    # usually a few points below it (N = 20: 1 and 4); search down in doubling steps
    # (ub - 1, ub - 3, ub - 7, ...), then bisect (-1: the lower end fails)
    step = 1
    while ub - step >= 0:
        i = ub - step
        if at(i) is not None:
            return bisect(i, ub)
        ub, step = i, 2 * step
    found = bisect(-1, ub)
    return at_zero() if found is None else found
