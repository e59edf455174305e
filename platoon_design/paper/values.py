"""The paper's published figures, as printed (reference data, loaded from ``published.json``).

The figures are kept as the strings the paper prints: the number of digits after the point
sets the tolerance of every comparison (:func:`agrees`: within half a unit of the last
printed digit). They are the references the reproduction tables compare with; no toolbox
result is ever read from here.

Examples
--------
>>> decimals("0.0750"), value("triggering", "Gamma") == float(printed("triggering", "Gamma"))
(4, True)
>>> agrees("2.67", 2.6749), agrees("2.67", 2.6751)
(True, False)
"""

from __future__ import annotations

import json
import math
from functools import cache
from importlib import resources

__all__ = ["agrees", "decimals", "printed", "published", "value"]


@cache
def _load() -> dict:
    text = resources.files(__package__).joinpath("published.json").read_text(encoding="utf-8")
    return json.loads(text)


def published() -> dict:
    """All the published figures, by part (a fresh copy: ``gains``, ``triggering``, ``simulation``)."""
    return json.loads(json.dumps({k: v for k, v in _load().items() if not k.startswith("_")}))


def printed(part: str, *keys: str):
    """The figure at ``part``/``keys`` as printed (a string, or a list of them).

    Raises
    ------
    KeyError
        No such published figure (the message names the path).
    """
    node = _load()[part]
    for k in keys:
        try:
            node = node[k]
        except (KeyError, TypeError):
            raise KeyError(f"no published figure {'/'.join((part, *keys))!r}") from None
    return node


def value(part: str, *keys: str) -> float:
    """The printed figure at ``part``/``keys`` as a float."""
    return float(printed(part, *keys))


def decimals(text: str) -> int:
    """Digits printed after the decimal point."""
    return len(text.partition(".")[2])


def agrees(text: str, x) -> bool:
    """Does ``x`` round to the printed figure ``text``?

    Within half a unit of the last printed digit (``1e-12`` more for the binary rounding of the
    printed decimal); ``None`` or a non-finite ``x`` never agrees.
    """
    if x is None or not math.isfinite(x):
        return False
    return abs(x - float(text)) <= 0.5 * 10.0 ** -decimals(text) + 1e-12
