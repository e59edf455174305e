"""Event-triggered communication under gain-modification attacks.

* :mod:`.paper` — the paper's design (21)–(27), (58)–(64), as published and flagged unsound;
* :mod:`.certificates` — rigorous S-procedure certificates (per-vehicle and aggregated
  multipliers, static and dynamic rules): :func:`certify`, :func:`recheck`;
* :mod:`.sprocedure` — the S-procedure LMIs, compiled once per family;
* :mod:`.search` — bisections over them (warm starts: :mod:`._warm`), and :mod:`.largest` —
  :func:`largest_sigma`;
* :mod:`.limits` — the discrete-time attack budget and the spectral limits;
* :mod:`.design` — :func:`design_triggering`, :class:`TriggeringDesign`,
  :func:`secure_consensus`, :func:`paper_vs_rigorous`.
"""

from .certificates import Certificate, certify, recheck
from .design import (
    PAPER_DYNAMIC,
    SecureConsensusVerdict,
    TriggeringDesign,
    design_triggering,
    paper_vs_rigorous,
    secure_consensus,
)
from .largest import largest_sigma
from .limits import budget_bound, spectral_limits
from .paper import PAPER_CAVEAT, PAPER_FLAWS, PaperFigures, paper_figures

__all__ = [
    "PAPER_CAVEAT",
    "PAPER_DYNAMIC",
    "PAPER_FLAWS",
    "Certificate",
    "PaperFigures",
    "SecureConsensusVerdict",
    "TriggeringDesign",
    "budget_bound",
    "certify",
    "design_triggering",
    "largest_sigma",
    "paper_figures",
    "paper_vs_rigorous",
    "recheck",
    "secure_consensus",
    "spectral_limits",
]
