"""Bisection in ``log x``, shared by the threshold searches (``σ``, ``θ``)."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

__all__ = ["log_bisect"]


def log_bisect(
    holds: Callable[[float], Any],
    lo: float,
    hi: float,
    rtol: float,
    *,
    keep: str = "lo",
    value: Any = None,
) -> tuple[float, float, Any]:
    """Shrink ``[lo, hi]`` at geometric midpoints until ``hi/lo ≤ 1 + rtol``.

    ``holds(x)`` returns a witness (anything but ``None`` or ``False``) where the condition
    holds. ``keep="lo"``: it holds at ``lo`` and fails at ``hi`` (the largest ``x`` that holds
    is sought); ``keep="hi"``: the reverse (the smallest). ``value`` is the witness at the
    holding end on entry.

    Returns
    -------
    lo, hi : float
        The final bracket.
    value
        The witness at the holding end (``value`` if no midpoint held).

    Examples
    --------
    >>> lo, hi, w = log_bisect(lambda x: x * x < 2.0, 1.0, 2.0, 1e-9)
    >>> round(lo, 6), w
    (1.414214, True)
    """
    while hi / lo > 1 + rtol:
        mid = math.sqrt(lo * hi)
        w = holds(mid)
        ok = w is not None and w is not False
        if ok:
            value = w
        if ok == (keep == "lo"):
            lo = mid
        else:
            hi = mid
    return lo, hi, value
