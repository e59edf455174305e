"""Co-design of communication topology, gain and event trigger with certificates.

* :func:`co_design` searches the topology (through
  :func:`~platoon_design.search_topologies` under
  :class:`~platoon_design.BandwidthLimits`, or a fixed one), the gain ``K`` (grid over
  Lemma 1's window) and the static threshold ``σ`` (bisection on the mode-dependent
  certificate of :mod:`platoon_design.triggering.modal`), and returns a :class:`CoDesign`;
  on a directed topology or under a partial attack it certifies candidate gains of
  :func:`~platoon_design.design_gains` with the graph-weighted per-vehicle S-procedure and
  returns a :class:`DirectedCoDesign` (module ``directed``).

Modules: ``design`` (the front end), ``search`` (screening and certification of
(topology, gain) pairs), ``rank`` (ranking by simulation, the dynamic rule), ``result``
(:class:`CoDesign`), ``compare`` (the comparison table).
"""

from .compare import comparison, format_rows
from .design import OBJECTIVES, CoDesign, co_design
from .directed import DirectedCoDesign

__all__ = ["OBJECTIVES", "CoDesign", "DirectedCoDesign", "co_design", "comparison", "format_rows"]
