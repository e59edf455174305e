"""The choice lists of the public API, declared once (no imports, so the config schema and the
CLI read them without loading the modules that use them).

Each list is re-exported by its API module under the public name there
(``synthesis.METHODS``, ``simulation.engine.HOLDS``, ``triggering.design.OBJECTIVES``, …);
import it from there.
"""

__all__: list[str] = []

#: Gain synthesis routes of :func:`~platoon_design.design_gains` (``method=``).
SYNTHESIS_METHODS = ("riccati", "lmi")
#: Eigenvalues used by the design conditions (``spectrum=``).
SPECTRA = ("laplacian", "pinned")
#: Search methods of :func:`~platoon_design.search_topologies` (``method=``).
SEARCH_METHODS = ("auto", "exact", "heuristic")
#: The broadcast rules a triggering design or configuration names (``scheme``).
SCHEMES = ("static", "dynamic", "periodic")
#: Estimates held between broadcasts (``hold=`` of :func:`~platoon_design.simulation.simulate`).
HOLDS = ("predictor", "zoh")
#: When the control input is recomputed (``control=`` of
#: :func:`~platoon_design.simulation.simulate`).
CONTROLS = ("every_step", "held")
#: Co-design objectives of :func:`~platoon_design.triggering.design_triggering` (``objective=``).
TRIGGER_OBJECTIVES = ("max_decay", "max_budget", "max_sigma")
#: Certificates of :func:`~platoon_design.triggering.design_triggering` (``certificate=``).
CERTIFICATES = ("lmi", "paper")
#: S-procedure multipliers of the LMI certificate (``multipliers=``).
MULTIPLIERS = ("auto", "per_vehicle", "aggregated")
