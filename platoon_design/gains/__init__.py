"""Gain design: the modified Riccati inequality, the gain LMIs and their certificates.

The floor between the model and topology and the triggering design: :func:`design_gains`
and :class:`GainDesign` (:mod:`~platoon_design.gains.synthesis`), the MARE solvers
(:mod:`~platoon_design.gains.mare`), Lemma 1 and the Lyapunov certificates for any model and
graph (:mod:`~platoon_design.gains.stability`), the graph-weighted certificates of directed
topologies (:mod:`~platoon_design.gains.graph_certificates`), and their private building
blocks (the ξ window, the decay LMI, the paper's and the general LMI routes, the closed-loop
blocks). The public names are re-exported by :mod:`platoon_design`; this package's own
``__init__`` imports nothing up front, so that modules below it can use its blocks.
"""

from __future__ import annotations

import importlib

#: public name → the module of this package defining it
_LAZY = {
    "GainDesign": ".synthesis",
    "StabilityRegion": ".synthesis",
    "certified_decay": ".synthesis",
    "design_gains": ".synthesis",
    "is_stable": ".synthesis",
    "solve_mare": ".synthesis",
    "spectral_radius": ".synthesis",
    "stability_region": ".synthesis",
    "xi_window": ".synthesis",
    "rank_topologies": ".stability",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name], __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
