"""Co-design of communication topology, gain and event trigger with certificates.

* :func:`co_design` searches the topology (through
  :func:`~platoon_design.search_topologies` under
  :class:`~platoon_design.BandwidthLimits`, or a fixed one), the gain ``K`` (grid over
  Lemma 1's window) and the static threshold ``σ`` (bisection on the mode-dependent
  certificate of :mod:`platoon_design.triggering.modal`), and returns a :class:`CoDesign`.

Modules: ``design`` (the front end), ``search`` (screening and certification of
(topology, gain) pairs), ``rank`` (ranking by simulation, the dynamic rule), ``result``
(:class:`CoDesign`), ``compare`` (the comparison table).
"""

from .compare import comparison, format_rows
from .design import OBJECTIVES, CoDesign, co_design

__all__ = ["OBJECTIVES", "CoDesign", "co_design", "comparison", "format_rows"]
