"""Brent's bounded scalar minimisation, without importing :mod:`scipy.optimize`.

:func:`fminbound` is the algorithm of ``scipy.optimize.minimize_scalar(method="bounded")``
(``scipy/optimize/_optimize.py``, ``_minimize_scalar_bounded``; BSD licence), step for step
and operation for operation, so that it returns the same ``x`` to the last bit (tested
against SciPy in ``tests/test_brent.py``). It exists because importing ``scipy.optimize``
costs a fifth of the command line's start-up for one call (issue 23).
"""

from __future__ import annotations

import math
from collections.abc import Callable

__all__ = ["fminbound"]

_SQRT_EPS = math.sqrt(2.2e-16)
_GOLDEN = 0.5 * (3.0 - math.sqrt(5.0))


def _sign(x: float) -> float:
    """``numpy.sign(x) + (x == 0)``: ``+1`` for ``x >= 0``, ``-1`` for ``x < 0``."""
    return -1.0 if x < 0 else 1.0


def fminbound(
    func: Callable[[float], float], lo: float, hi: float, *, xatol: float = 1e-5, maxiter: int = 500
) -> float:
    """The ``x`` in ``[lo, hi]`` that Brent's bounded method finds for ``min func(x)``.

    Parameters
    ----------
    func : callable
        ``func(x) -> float``.
    lo, hi : float
        Finite bounds, ``lo <= hi``.
    xatol : float, default 1e-5
        Absolute tolerance on ``x``.
    maxiter : int, default 500
        Largest number of evaluations of ``func``.

    Returns
    -------
    float

    Raises
    ------
    ValueError
        Bounds that are not finite or not ordered.

    Examples
    --------
    >>> round(fminbound(lambda x: (x - 0.3) ** 2, 0.0, 1.0), 4)
    0.3
    """
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ValueError(f"bounds must be finite, got ({lo!r}, {hi!r})")
    if lo > hi:
        raise ValueError(f"the lower bound exceeds the upper bound: ({lo!r}, {hi!r})")
    a, b = lo, hi
    fulc = a + _GOLDEN * (b - a)
    nfc, xf = fulc, fulc
    rat = e = 0.0
    x = xf
    fx = func(x)
    num = 1
    ffulc = fnfc = fx
    xm = 0.5 * (a + b)
    tol1 = _SQRT_EPS * abs(xf) + xatol / 3.0
    tol2 = 2.0 * tol1
    while abs(xf - xm) > (tol2 - 0.5 * (b - a)):
        golden = True
        if abs(e) > tol1:  # parabolic fit
            golden = False
            r = (xf - nfc) * (fx - ffulc)
            q = (xf - fulc) * (fx - fnfc)
            p = (xf - fulc) * q - (xf - nfc) * r
            q = 2.0 * (q - r)
            if q > 0.0:
                p = -p
            q = abs(q)
            r = e
            e = rat
            if abs(p) < abs(0.5 * q * r) and p > q * (a - xf) and p < q * (b - xf):
                rat = (p + 0.0) / q
                x = xf + rat
                if (x - a) < tol2 or (b - x) < tol2:
                    rat = tol1 * _sign(xm - xf)
            else:
                golden = True
        if golden:  # golden-section step
            e = a - xf if xf >= xm else b - xf
            rat = _GOLDEN * e
        x = xf + _sign(rat) * max(abs(rat), tol1)
        fu = func(x)
        num += 1
        if fu <= fx:
            if x >= xf:
                a = xf
            else:
                b = xf
            fulc, ffulc = nfc, fnfc
            nfc, fnfc = xf, fx
            xf, fx = x, fu
        else:
            if x < xf:
                a = x
            else:
                b = x
            if fu <= fnfc or nfc == xf:
                fulc, ffulc = nfc, fnfc
                nfc, fnfc = x, fu
            elif fu <= ffulc or fulc == xf or fulc == nfc:
                fulc, ffulc = x, fu
        xm = 0.5 * (a + b)
        tol1 = _SQRT_EPS * abs(xf) + xatol / 3.0
        tol2 = 2.0 * tol1
        if num >= maxiter:
            break
    return float(xf)
