"""One helper for the toolbox's deprecated spellings (``docs/api_conventions.md``).

A call in a former spelling keeps working and emits exactly one :class:`FutureWarning`
(shown to users by default, unlike :class:`DeprecationWarning`) whose message names the
former spelling and the spelling that replaces it. Entry points that accept a former
spelling wrap themselves with :func:`accepts_legacy` and a *rewrite* that maps the former
call onto the current one; :func:`functools.wraps` keeps ``inspect.signature`` (and the
generated documentation) on the current signature.

Examples
--------
>>> import warnings
>>> def _rewrite(args, kwargs):
...     if len(args) == 2:  # former f(x, scale)
...         return (args[0],), {**kwargs, "scale": args[1]}, "f(x, scale)", "f(x, scale=...)"
...     return args, kwargs, None, None
>>> @accepts_legacy(_rewrite)
... def f(x, *, scale=1.0):
...     return x * scale
>>> with warnings.catch_warnings(record=True) as w:
...     warnings.simplefilter("always")
...     f(2.0, 3.0), f(2.0, scale=3.0), len(w)
(6.0, 6.0, 1)
>>> str(w[0].message)
'f(x, scale) is deprecated and will be removed in a future version; use f(x, scale=...)'
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Callable
from typing import Any

__all__ = ["accepts_legacy", "warn_deprecated"]

#: ``rewrite(args, kwargs) -> (args, kwargs, old, new)``; ``old is None``: not a former spelling
Rewrite = Callable[[tuple, dict], tuple[tuple, dict, "str | None", "str | None"]]


def warn_deprecated(old: str, new: str, *, stacklevel: int = 3) -> None:
    """Emit the :class:`FutureWarning` for a former spelling ``old`` replaced by ``new``.

    Parameters
    ----------
    old, new : str
        The former and the current spelling, as a user would write them.
    stacklevel : int, default 3
        Passed to :func:`warnings.warn` (3: the caller of the function that warns).

    Examples
    --------
    >>> import warnings
    >>> with warnings.catch_warnings(record=True) as w:
    ...     warnings.simplefilter("always")
    ...     warn_deprecated("g(a, b)", "g(b, a=a)")
    >>> w[0].category.__name__, str(w[0].message)
    ('FutureWarning', 'g(a, b) is deprecated and will be removed in a future version; use g(b, a=a)')
    """
    warnings.warn(
        f"{old} is deprecated and will be removed in a future version; use {new}",
        FutureWarning,
        stacklevel=stacklevel,
    )


def accepts_legacy(rewrite: Rewrite) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Decorate an entry point so that a former spelling is rewritten, with one warning.

    Parameters
    ----------
    rewrite : callable
        ``rewrite(args, kwargs) -> (args, kwargs, old, new)``: the positional and keyword
        arguments of the current spelling and, for a former spelling, the two spellings the
        warning names (``old = None``: the call is already in the current spelling and is
        passed on unchanged, without a warning).

    Returns
    -------
    callable
        The decorator; the wrapped function keeps the current signature (``__wrapped__``).
    """

    def decorate(func: Callable[..., Any]) -> Callable[..., Any]:
        @functools.wraps(func)
        def wrapper(*args, **kwargs):
            args, kwargs, old, new = rewrite(args, kwargs)
            if old is not None:
                warn_deprecated(old, new, stacklevel=3)
            return func(*args, **kwargs)

        return wrapper

    return decorate


# --- the rewrites of the public entry points (imported by each, names resolved lazily) ---


def _is_model(x) -> bool:
    from .model import PlatoonModel

    return x is None or isinstance(x, PlatoonModel)


def co_design_rewrite(args: tuple, kwargs: dict):
    """Former ``co_design(model, topology_or_limits, ...)`` (first positional a
    :class:`~platoon_design.PlatoonModel` or ``None``) → ``co_design(topology_or_limits,
    model=model, ...)``."""
    legacy_kw = len(args) == 1 and "topology_or_limits" in kwargs  # co_design(model, t=...)
    if (len(args) == 2 or legacy_kw) and _is_model(args[0]):
        if "model" in kwargs:
            raise TypeError("co_design() got model twice (positionally and as model=)")
        kwargs = dict(kwargs)
        target = kwargs.pop("topology_or_limits") if legacy_kw else args[1]
        return (
            (target,),
            {**kwargs, "model": args[0]},
            "co_design(model, topology_or_limits, ...)",
            "co_design(topology_or_limits, model=model, ...)",
        )
    return args, kwargs, None, None


def mitigate_rewrite(args: tuple, kwargs: dict):
    """Former ``mitigate(gain_design, attacked_kv, limits, ...)`` (a real second positional)
    → ``mitigate(gain_design, limits, attack=GainAttack(attacked_kv=attacked_kv), ...)``."""
    import numbers

    if "attacked_kv" in kwargs:  # former mitigate(gain_design, attacked_kv=..., limits=...)
        if "attack" in kwargs:
            raise TypeError("mitigate() got the attack twice (attacked_kv= and attack=)")
        kwargs = dict(kwargs)
        kv_kw = kwargs.pop("attacked_kv")
        from .attacks import GainAttack

        try:
            attack = GainAttack(attacked_kv=kv_kw)
        except (TypeError, ValueError) as exc:
            raise type(exc)(f"attacked_kv (mitigate's former keyword): {exc}") from None
        return (
            args,
            {**kwargs, "attack": attack},
            "mitigate(gain_design, attacked_kv=..., ...)",
            "mitigate(gain_design, limits, attack=GainAttack(attacked_kv=attacked_kv), ...)",
        )
    if len(args) >= 2 and isinstance(args[1], numbers.Real) and not isinstance(args[1], bool):
        if "attack" in kwargs:
            raise TypeError("mitigate() got the attack twice (a positional k_v and attack=)")
        from .attacks import GainAttack

        kv = args[1]
        try:
            attack = GainAttack(attacked_kv=kv)
        except (TypeError, ValueError) as exc:
            raise type(exc)(f"attacked_kv (mitigate's second positional): {exc}") from None
        return (
            (args[0], *args[2:]),
            {**kwargs, "attack": attack},
            "mitigate(gain_design, attacked_kv, limits, ...)",
            "mitigate(gain_design, limits, attack=GainAttack(attacked_kv=attacked_kv), ...)",
        )
    return args, kwargs, None, None


def topology_keyword_rewrite(name: str) -> Rewrite:
    """Former ``name(topology=..., gains=...)`` (the first argument by its former keyword)
    → ``name(design, gains, ...)``: ``simulate``/``simulate_batch`` call their first
    argument ``design`` (a design, or a topology with ``gains``)."""

    def rewrite(args: tuple, kwargs: dict):
        if "topology" in kwargs and not args and "design" not in kwargs:
            kwargs = dict(kwargs)
            return (
                (kwargs.pop("topology"),),
                kwargs,
                f"{name}(topology=..., gains=...)",
                f"{name}(topology, gains, ...) or {name}(design, ...)",
            )
        return args, kwargs, None, None

    return rewrite
