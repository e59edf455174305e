"""One validator for every public entry point.

Each helper raises a :class:`TypeError` or :class:`ValueError` whose message names the
argument, what was expected and what was found, so that nothing fails with a bare
traceback from deep inside numpy.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable

import numpy as np

__all__ = [
    "as_array",
    "check_choice",
    "check_int",
    "check_real",
    "check_same_gain",
    "check_type",
    "same_gain",
]

#: Relative tolerance of :func:`same_gain` (gains computed twice by the same code agree to
#: rounding; a gain from a different design differs in the leading digits).
GAIN_RTOL = 1e-9


def check_type(name: str, value, types, *, allow_none: bool = False):
    """Return ``value`` if it is an instance of ``types`` (or ``None`` when allowed)."""
    if value is None and allow_none:
        return value
    if not isinstance(value, types):
        if isinstance(types, tuple):
            expected = " or ".join(t.__name__ for t in types)
        else:
            expected = types.__name__
        raise TypeError(f"{name} must be {expected}, got {type(value).__name__}")
    return value


def check_real(
    name: str,
    value,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
    allow_none: bool = False,
) -> float | None:
    """Validate a finite real scalar inside an (optionally open) interval and return it as float."""
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        if isinstance(value, np.ndarray) and value.shape == () and np.isrealobj(value):
            value = value.item()
        else:
            raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    if low is not None and (value < low or (low_open and value == low)):
        op = ">" if low_open else ">="
        raise ValueError(f"{name} must be {op} {low}, got {value}")
    if high is not None and (value > high or (high_open and value == high)):
        op = "<" if high_open else "<="
        raise ValueError(f"{name} must be {op} {high}, got {value}")
    return value


def check_int(
    name: str, value, *, low: int | None = None, high: int | None = None, allow_none: bool = False
) -> int | None:
    """Validate an integer (not bool) in ``[low, high]`` and return it as ``int``."""
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an integer, got {type(value).__name__}")
    value = int(value)
    if low is not None and value < low:
        raise ValueError(f"{name} must be >= {low}, got {value}")
    if high is not None and value > high:
        raise ValueError(f"{name} must be <= {high}, got {value}")
    return value


def check_rng(name: str, rng) -> np.random.Generator:
    """A ``numpy.random.Generator`` from ``None``, a non-negative int seed or a Generator."""
    if isinstance(rng, numbers.Integral) and not isinstance(rng, bool):
        if rng < 0:
            raise ValueError(f"{name} must be a non-negative int seed, got {rng}")
        return np.random.default_rng(int(rng))
    if rng is None or isinstance(rng, np.random.Generator):
        return np.random.default_rng(rng)
    raise TypeError(
        f"{name} must be None, an int seed or a numpy Generator, got {type(rng).__name__}"
    )


def check_choice(name: str, value, choices: Iterable[str]) -> str:
    """Validate that ``value`` is one of the string ``choices``."""
    choices = tuple(choices)
    if not isinstance(value, str):
        raise TypeError(f"{name} must be a string, one of {choices}, got {type(value).__name__}")
    if value not in choices:
        raise ValueError(f"{name} must be one of {choices}, got {value!r}")
    return value


def as_array(
    name: str,
    value,
    *,
    shape: tuple[int | None, ...] | None = None,
    symmetric: bool = False,
    finite: bool = True,
    dtype=float,
) -> np.ndarray:
    """Convert ``value`` to an ndarray and check its shape, finiteness and symmetry.

    ``shape`` entries that are ``None`` match any size.
    """
    try:
        arr = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be array-like of {np.dtype(dtype).name}: {exc}") from None
    if shape is not None:
        ok = arr.ndim == len(shape) and all(
            s is None or s == a for s, a in zip(shape, arr.shape, strict=False)
        )
        if not ok:
            want = "(" + ", ".join("any" if s is None else str(s) for s in shape) + ")"
            raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    if finite and arr.size and not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must contain only finite values")
    if symmetric:
        if arr.ndim != 2 or arr.shape[0] != arr.shape[1]:
            raise ValueError(f"{name} must be a square matrix, got shape {arr.shape}")
        scale = max(1.0, float(np.max(np.abs(arr)))) if arr.size else 1.0
        if not np.allclose(arr, arr.T, rtol=0.0, atol=1e-10 * scale):
            raise ValueError(f"{name} must be symmetric")
    return arr


def same_gain(a, b) -> bool:
    """Whether two feedback gains are the same design gain (relative :data:`GAIN_RTOL`).

    Both are read as ``1×2`` rows; gains of different shapes are different.

    Examples
    --------
    >>> same_gain([[0.5, 2.0]], [0.5, 2.0 * (1 + 1e-12)]), same_gain([[0.5, 2.0]], [[0.5, 2.1]])
    (True, False)
    """
    a = np.asarray(a, dtype=float).reshape(-1)
    b = np.asarray(b, dtype=float).reshape(-1)
    return a.shape == b.shape and bool(np.allclose(a, b, rtol=GAIN_RTOL, atol=0.0))


def check_same_gain(a, b, *, name: str, message: str | None = None) -> None:
    """Raise :class:`ValueError` unless ``b`` is the design gain ``a`` (:func:`same_gain`).

    Parameters
    ----------
    a : array_like
        The gain a design or certificate was made for.
    b : array_like
        The gain it is used with.
    name : str
        Argument that carries ``a`` (named in the message).
    message : str, optional
        Message template with the fields ``{name}``, ``{a}`` and ``{b}`` (the gains as lists);
        default ``"{name} was certified for K={a}, but the gain is K={b}"``.

    Examples
    --------
    >>> check_same_gain([[0.5, 2.0]], [[0.5, 2.0]], name="triggering")
    >>> check_same_gain([[0.5, 2.0]], [[0.5, 2.1]], name="triggering")
    Traceback (most recent call last):
    ...
    ValueError: triggering was certified for K=[0.5, 2.0], but the gain is K=[0.5, 2.1]
    """
    if same_gain(a, b):
        return
    template = message or "{name} was certified for K={a}, but the gain is K={b}"
    raise ValueError(
        template.format(
            name=name,
            a=np.asarray(a, dtype=float).ravel().tolist(),
            b=np.asarray(b, dtype=float).ravel().tolist(),
        )
    )
