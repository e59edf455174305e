"""Bisection: one loop (:func:`bisect`) for the bracket searches in ``log x`` (the threshold
searches, ``σ``, ``θ``), on integers (the gap searches of :mod:`platoon_design.tolerance`) and
on the reals (the certificate interval of :mod:`platoon_design.mitigation`); and the
decay-rate bisection of the gain LMIs (:func:`bisect_best`)."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

__all__ = ["bisect", "bisect_best", "int_bisect", "log_bisect"]


def bisect(
    holds: Callable[[Any], Any],
    lo,
    hi,
    *,
    split: Callable[[Any, Any], Any],
    more: Callable[[Any, Any], bool],
    keep: str = "lo",
    value: Any = None,
    max_steps: int | None = None,
) -> tuple[Any, Any, Any]:
    """Shrink ``[lo, hi]`` at ``split(lo, hi)`` while ``more(lo, hi)``: the loop of every bisection.

    ``holds(x)`` returns a witness (anything but ``None`` or ``False``) where the condition
    holds. ``keep="lo"``: it holds at ``lo`` and fails at ``hi`` (the largest ``x`` that holds
    is sought); ``keep="hi"``: the reverse (the smallest). ``value`` is the witness at the
    holding end on entry. ``max_steps`` caps the number of midpoints tried (none by default).

    Returns
    -------
    lo, hi
        The final bracket.
    value
        The witness at the holding end (``value`` if no midpoint held).

    Examples
    --------
    >>> bisect(lambda x: x < 0.3, 0.0, 1.0, split=lambda a, b: 0.5 * (a + b),
    ...        more=lambda a, b: b - a > 0.1)
    (0.25, 0.3125, True)
    """
    steps = 0
    while more(lo, hi) and (max_steps is None or steps < max_steps):
        steps += 1
        mid = split(lo, hi)
        w = holds(mid)
        ok = w is not None and w is not False
        if ok:
            value = w
        if ok == (keep == "lo"):
            lo = mid
        else:
            hi = mid
    return lo, hi, value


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

    The conventions of :func:`bisect`: ``holds(x)`` returns a witness (anything but ``None``
    or ``False``) where the condition holds; ``keep="lo"``: it holds at ``lo`` and fails at
    ``hi`` (the largest ``x`` that holds is sought); ``keep="hi"``: the reverse (the
    smallest). ``value`` is the witness at the holding end on entry.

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
    return bisect(
        holds,
        lo,
        hi,
        split=lambda a, b: math.sqrt(a * b),
        more=lambda a, b: b / a > 1 + rtol,
        keep=keep,
        value=value,
    )


def int_bisect(
    holds: Callable[[int], Any],
    lo: int,
    hi: int,
    *,
    keep: str = "lo",
    value: Any = None,
) -> tuple[int, int, Any]:
    """Shrink the integer bracket ``[lo, hi]`` at ``(lo + hi) // 2`` until ``hi − lo ≤ 1``.

    The conventions of :func:`bisect`: ``holds(x)`` returns a witness (anything but
    ``None`` or ``False``) where the condition holds; ``keep="lo"``: it holds at ``lo`` and
    fails at ``hi``; ``keep="hi"``: the reverse. ``value`` is the witness at the holding end.

    Examples
    --------
    >>> int_bisect(lambda g: g * g <= 50 or None, 1, 100)
    (7, 8, True)
    >>> int_bisect(lambda g: [g] if g >= 13 else None, 1, 100, keep="hi", value=[100])
    (12, 13, [13])
    """
    return bisect(
        holds,
        lo,
        hi,
        split=lambda a, b: (a + b) // 2,
        more=lambda a, b: b - a > 1,
        keep=keep,
        value=value,
    )


def bisect_best(
    feasible: Callable[[float], Any], lo: float, hi: float, best: tuple, *, tol: float
) -> tuple[float, float, tuple]:
    """The largest feasible ``x`` in ``[lo, hi]`` by halving, keeping the best result.

    ``feasible(x)`` returns ``None`` (infeasible) or a tuple whose first item is the value
    certified at ``x`` (it may differ from ``x``, e.g. after a re-check); ``best`` is the
    result known at ``lo``. Halving stops when ``hi − lo ≤ tol·lo``. Returns the final bracket
    ``lo, hi`` and the result with the largest first item (the decay-rate searches of the
    gain LMIs).

    Examples
    --------
    >>> lo, hi, best = bisect_best(lambda x: (x, "ok") if x * x < 2 else None, 1.0, 2.0, (1.0, "ok"), tol=1e-9)
    >>> round(lo, 6), round(best[0], 6)
    (1.414214, 1.414214)
    """
    while hi - lo > tol * max(lo, 1e-300):
        mid = 0.5 * (lo + hi)
        res = feasible(mid)
        if res is not None:
            lo = mid
            if res[0] > best[0]:
                best = res
        else:
            hi = mid
    return lo, hi, best
