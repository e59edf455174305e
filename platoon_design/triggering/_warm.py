r"""The warm route of the per-vehicle certificate searches (issue 16.12).

The per-vehicle LMI is one ``2nN×2nN`` block per rate (Clarabel's chordal decomposition), so
its cost is the number of solves. With ``warm=True`` (what :func:`.certify` uses) a
per-vehicle search

* takes its starting brackets from the **aggregated** certificate of the same design (two
  ``2n×2n`` blocks; milliseconds): with every follower on the same gain, an aggregated solution
  is a per-vehicle one with all ``τ_i`` equal (the aggregated LMI is the per-vehicle LMI on the
  slice ``τ_1 = … = τ_N``, in the eigenbasis of ``H``), so the level at which the aggregated
  LMI was certified (``α``, ``γ``, ``σ``) is certified by the per-vehicle LMI too. Each such
  level is **solved again** with the per-vehicle LMI (a hint is never trusted). A partial
  attack takes the plain route: only its decay (nominal gain on every follower) would have a
  hint, and that measured slower than the bisection (:func:`.certify`);
* shrinks each bracket by safeguarded secant steps on the solver's margin ``t`` (the step
  lands half a tolerance past the estimated root, so that one more solve usually closes the
  bracket; a bisection step whenever the bracket did not halve in two steps). The stopping
  rules are those of the bisections (``hi − lo ≤ tol·…``), so the figures agree with the
  plain bisection to its tolerance;
* in the largest-``σ`` search solves the decay LMI before the joint one (the joint LMI
  contains it, so an infeasible decay LMI settles "not certified" in one solve) and skips the
  growth levels that failed at a smaller ``σ`` (the feasible set shrinks as ``σ`` grows).

``warm=False`` (:mod:`.search`) is the plain bisection route (kept for comparison:
``benchmarks/bench_triggering.py``); aggregated searches always take it.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InfeasibleDesignError, SolverError
from .sprocedure import _Family

#: Gallop factor exponent of the warm largest-``σ`` bracket (``(1 + rtol)^(4^k)``).
_GALLOP = 4


def _parabola_root(pts, lo: float, hi: float) -> float | None:
    """Root in ``[lo, hi]`` of the parabola through three margins ``(x, t)`` (or ``None``)."""
    x = np.array([p[0] for p in pts], dtype=float)
    t = np.array([p[1] for p in pts], dtype=float)
    if len(set(x.tolist())) < 3:
        return None
    c = x.mean()
    with np.errstate(all="ignore"):
        coef = np.polyfit(x - c, t, 2)
        roots = np.roots(coef) + c
    roots = [float(r.real) for r in roots if abs(r.imag) < 1e-12 and lo <= r.real <= hi]
    if not roots:
        return None
    return min(roots, key=lambda r: abs(r - x[-1]))


def _secant_guess(ok_pts: list, no_pts: list, lo: float, hi: float) -> float | None:
    """The root estimate of :func:`_shrink`: the parabola through the last three uncertified
    margins, else the chord through the last two uncertified margins, the last margin on each
    side or the last two certified margins (``None`` when none applies)."""
    if len(no_pts) >= 3:  # the uncertified margin is curved: a parabola
        x = _parabola_root(no_pts[-3:], lo, hi)
        if x is not None:
            return x
    if len(no_pts) >= 2:
        pair = no_pts[-2], no_pts[-1]
    elif no_pts and ok_pts:
        pair = ok_pts[-1], no_pts[-1]
    elif len(ok_pts) >= 2:
        pair = ok_pts[-2], ok_pts[-1]
    else:
        return None
    (x1, t1), (x2, t2) = pair
    if x1 == x2 or t1 == t2:
        return None
    slope = (t2 - t1) / (x2 - x1)
    return x2 - t2 / slope if slope < 0 and math.isfinite(slope) else None


def _shrink(probe, lo: float, hi: float, width, pts: list, last: str | None = None, *, secant=True):
    """Shrink ``[lo, hi]`` (certified at ``lo``, not at ``hi``) until ``hi − lo ≤ width(lo, hi)``.

    ``probe(x)`` returns ``None`` (solver failure: "not certified at ``x``") or
    ``(ok, t, x_cert)``: whether ``x`` is certified, the solver's margin ``t`` there (decreasing
    in ``x``) and, when certified, the end ``x_cert ≥ x`` the returned point certifies
    exactly. ``pts`` are margins ``(x, t, ok)`` measured before, ``last`` the side that moved
    last (``"ok"``/``"no"``).

    Steps: with ``secant`` (a margin that is smooth across the root, as the decay LMI's), the
    root of the parabola through the last three uncertified margins, else of the chord through
    the last two uncertified margins, the last margin on each side or the last two certified
    margins, moved half a tolerance toward the end that did not move last (so that the next
    solve usually closes the bracket). A joint LMI's margin saturates on the certified side at
    that of its other block, so its searches gallop instead: while no solve has failed
    since a certified start (``last="ok"``), a gallop from the certified end (``lo + w/2·4^k``,
    at most the midpoint), then bisection; bisection also whenever the bracket did not halve
    in the last two steps. Every guess is clipped into the bracket; the stopping rule is that
    of a bisection.
    """
    ok_pts = [(x, t) for x, t, ok in pts if ok]
    no_pts = [(x, t) for x, t, ok in pts if not ok]
    gaps = [hi - lo]
    galloping, k = last == "ok", 0
    while hi - lo > width(lo, hi):
        w = width(lo, hi)
        stalled = not galloping and len(gaps) >= 3 and gaps[-1] > 0.5 * gaps[-3]
        x = _secant_guess(ok_pts, no_pts, lo, hi) if secant and not stalled else None
        if x is not None:
            x += 0.5 * w if last == "ok" else -0.5 * w
        if x is None:
            mid = 0.5 * (lo + hi)
            x = min(lo + 0.5 * w * _GALLOP**k, mid) if galloping else mid
            k += 1
        x = min(max(x, lo + 0.25 * w), hi - 0.25 * w)
        out = probe(x)
        if out is None or not out[0]:
            galloping = False
        if out is None:
            hi, last = x, "no"
        else:
            ok, t, x_cert = out
            (ok_pts if ok else no_pts).append((x, t))
            lo, hi, last = (min(max(x, x_cert), hi), hi, "ok") if ok else (lo, x, "no")
        gaps.append(hi - lo)
    return lo, hi


class _WarmStarts:
    """Mixin of :class:`~.search._Search`: the aggregated hints and the warm starting points
    (``self.fam``, ``self.tol``, ``self.hint``, ``self._solve`` and ``self._ok`` come from
    the search)."""

    def _hint_search(self):
        """The plain aggregated search of the same design (no attack, or a full one)."""
        fam = self.fam
        agg = _Family(
            fam.gd,
            fam.attack,
            "aggregated",
            fam.scheme,
            fam.rho,
            fam.vartheta,
            fam.theta,
            fam.solver,
        )
        return type(self)(agg, self.tol)

    def _hint(self, what: str, *args):
        """``getattr(aggregated search, what)(*args)``, or ``None`` (no hint, or it failed)."""
        if self.hint is None:
            return None
        try:
            return getattr(self.hint, what)(*args)
        except (InfeasibleDesignError, SolverError):
            return None

    def _warm_alpha_start(self, sigma: float, sp: dict, width: float):
        """The per-vehicle decay LMI solved at the aggregated certificate's ``α``, or below it
        in steps ``width·4^k`` (``k < 7``) where the solver does not confirm it (accuracy of
        the ``4N×4N`` LMI). Returns the certified solution (or ``None``) and the uncertified
        margins ``(α, t, False)``."""
        h = self._hint("max_alpha", sigma)
        if h is None:
            return None, []
        a, pts = h[1]["at"][0], []
        for k in range(7):
            if not a > 0:
                break
            s = self._solve(False, sp, a, None)
            if s is None:
                break
            if self._ok(s) and s["rates"][0] > 0:
                return s, pts
            pts.append((a, s["t"], False))
            a -= width * _GALLOP**k
        return None, pts

    def _warm_gamma_start(self, sp: dict, sigma: float, alpha: float, rtol: float):
        """The per-vehicle joint LMI solved at the aggregated certificate's ``γ``, or above it
        in steps ``rtol·max(1, γ)·4^k`` (``k < 7``) where the solver does not confirm it.
        Returns the certified solution (or ``None``) and the uncertified margins
        ``(−γ, t, False)``."""
        h = self._hint("min_gamma", sigma, alpha, rtol)
        if h is None:
            return None, []
        g, pts = h[1]["at"][1], []
        for k in range(7):
            s = self._solve(True, sp, alpha, g)
            if s is None:
                break
            if self._ok(s):
                return s, pts
            pts.append((-g, s["t"], False))
            g += rtol * max(1.0, abs(g)) * _GALLOP**k
        return None, pts

    @staticmethod
    def _warm_sigma_bracket(feas, sigma_hint):
        """``(lo, witness, hi)`` with ``feas(lo)`` and not ``feas(hi)`` from the aggregated
        ``σ`` (a per-vehicle ``σ`` too): ``lo·(1 + 10⁻³)^(4^k)``, ``k = 0, 1, …``; ``None``
        when there is no hint or the per-vehicle LMI does not confirm it."""
        if not sigma_hint:
            return None
        w = feas(sigma_hint)
        if w is None:
            return None
        lo, f = sigma_hint, 1.0 + 0.999e-3
        while lo * f <= 1e4:
            s = feas(lo * f)
            if s is None:
                return lo, w, lo * f
            lo, w, f = lo * f, s, f**_GALLOP
        return None
