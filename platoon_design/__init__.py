"""platoon_design: certified secure event-triggered control design for vehicle platoons.

The pipeline reads top to bottom: :class:`PlatoonModel` and :class:`Topology` →
:func:`design_gains` (gain with a Lyapunov certificate) → :func:`design_triggering` and the
secure-consensus certificates → :func:`attack_tolerance` (the tolerable budget, bracketed) →
:func:`search_topologies` / :func:`mitigate`; :func:`co_design` searches topology, gain and
trigger together; :func:`simulate` (and :mod:`platoon_design.sumo`) checks any of these results.
Command line and sweeps: :mod:`platoon_design.cli`, :mod:`platoon_design.sweep`.
"""

# The public names are imported on first use (PEP 562): ``import platoon_design`` and the
# command line's ``--help`` do not load cvxpy, scipy and networkx up front.
from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

__version__ = "0.1.0"

#: public name → the submodule defining it
_LAZY = {
    "CoDesign": ".codesign",
    "co_design": ".codesign",
    "DwellTime": ".attacks",
    "ConfigError": ".errors",
    "ModelError": ".errors",
    "NotSupportedError": ".errors",
    "ResourceLimitError": ".errors",
    "MissingDependencyError": ".errors",
    "SerializationError": ".errors",
    "rank_topologies": ".gains.stability",
    "StaticTriggerBound": ".trigger_bound",
    "static_trigger_bound": ".trigger_bound",
    "random_initial_state": ".simulation",
    "AttackBudget": ".attacks",
    "AttackSequence": ".attacks",
    "GainAttack": ".attacks",
    "InfeasibleDesignError": ".errors",
    "InfeasibleLimitsError": ".errors",
    "PlatoonDesignError": ".errors",
    "SolverError": ".errors",
    "SolverInaccurateWarning": ".errors",
    "TopologyError": ".errors",
    "UnmetTargetError": ".errors",
    "SolverStats": ".lmi",
    "BandwidthLimits": ".mitigation",
    "MitigationResult": ".mitigation",
    "TopologySearchResult": ".mitigation",
    "mitigate": ".mitigation",
    "pareto_topologies": ".mitigation",
    "search_topologies": ".mitigation",
    "PlatoonModel": ".model",
    "BatchResult": ".simulation",
    "LeaderProfile": ".simulation",
    "DynamicTrigger": ".simulation",
    "PeriodicTrigger": ".simulation",
    "SimulationResult": ".simulation",
    "StaticTrigger": ".simulation",
    "TopologySwitch": ".simulation",
    "paper_initial_state": ".simulation",
    "simulate": ".simulation",
    "simulate_batch": ".simulation",
    "GainDesign": ".gains.synthesis",
    "StabilityRegion": ".gains.synthesis",
    "certified_decay": ".gains.synthesis",
    "design_gains": ".gains.synthesis",
    "is_stable": ".gains.synthesis",
    "solve_mare": ".gains.synthesis",
    "spectral_radius": ".gains.synthesis",
    "stability_region": ".gains.synthesis",
    "xi_window": ".gains.synthesis",
    "StringStability": ".safety",
    "StringStableDesign": ".safety",
    "design_string_stable": ".safety",
    "BrakingTest": ".safety",
    "braking_test": ".safety",
    "GapCertificate": ".safety",
    "certified_gaps": ".safety",
    "string_growth": ".safety",
    "string_stability": ".safety",
    "ToleranceResult": ".tolerance",
    "attack_tolerance": ".tolerance",
    "Topology": ".topology",
    "SecureConsensusVerdict": ".triggering",
    "TriggeringDesign": ".triggering",
    "design_triggering": ".triggering",
    "secure_consensus": ".triggering",
}

if TYPE_CHECKING:  # the static view of the same names
    from .attacks import AttackBudget, AttackSequence, DwellTime, GainAttack
    from .codesign import CoDesign, co_design
    from .errors import (
        ConfigError,
        InfeasibleDesignError,
        InfeasibleLimitsError,
        MissingDependencyError,
        ModelError,
        NotSupportedError,
        PlatoonDesignError,
        ResourceLimitError,
        SerializationError,
        SolverError,
        SolverInaccurateWarning,
        TopologyError,
        UnmetTargetError,
    )
    from .gains.stability import rank_topologies
    from .gains.synthesis import (
        GainDesign,
        StabilityRegion,
        certified_decay,
        design_gains,
        is_stable,
        solve_mare,
        spectral_radius,
        stability_region,
        xi_window,
    )
    from .lmi import SolverStats
    from .mitigation import (
        BandwidthLimits,
        MitigationResult,
        TopologySearchResult,
        mitigate,
        pareto_topologies,
        search_topologies,
    )
    from .model import PlatoonModel
    from .safety import (
        BrakingTest,
        GapCertificate,
        StringStability,
        StringStableDesign,
        braking_test,
        certified_gaps,
        design_string_stable,
        string_growth,
        string_stability,
    )
    from .simulation import (
        BatchResult,
        DynamicTrigger,
        LeaderProfile,
        PeriodicTrigger,
        SimulationResult,
        StaticTrigger,
        TopologySwitch,
        paper_initial_state,
        random_initial_state,
        simulate,
        simulate_batch,
    )
    from .tolerance import ToleranceResult, attack_tolerance
    from .topology import Topology
    from .trigger_bound import StaticTriggerBound, static_trigger_bound
    from .triggering import (
        SecureConsensusVerdict,
        TriggeringDesign,
        design_triggering,
        secure_consensus,
    )

__all__ = [
    "AttackBudget",
    "AttackSequence",
    "BandwidthLimits",
    "BatchResult",
    "BrakingTest",
    "CoDesign",
    "ConfigError",
    "DwellTime",
    "DynamicTrigger",
    "GainAttack",
    "GainDesign",
    "GapCertificate",
    "InfeasibleDesignError",
    "InfeasibleLimitsError",
    "LeaderProfile",
    "MissingDependencyError",
    "MitigationResult",
    "ModelError",
    "NotSupportedError",
    "PeriodicTrigger",
    "PlatoonDesignError",
    "PlatoonModel",
    "ResourceLimitError",
    "SecureConsensusVerdict",
    "SerializationError",
    "SimulationResult",
    "SolverError",
    "SolverInaccurateWarning",
    "SolverStats",
    "StabilityRegion",
    "StaticTrigger",
    "StaticTriggerBound",
    "StringStability",
    "StringStableDesign",
    "ToleranceResult",
    "Topology",
    "TopologyError",
    "TopologySearchResult",
    "TopologySwitch",
    "TriggeringDesign",
    "UnmetTargetError",
    "__version__",
    "attack_tolerance",
    "braking_test",
    "certified_decay",
    "certified_gaps",
    "co_design",
    "design_gains",
    "design_string_stable",
    "design_triggering",
    "is_stable",
    "mitigate",
    "paper_initial_state",
    "pareto_topologies",
    "random_initial_state",
    "rank_topologies",
    "search_topologies",
    "secure_consensus",
    "simulate",
    "simulate_batch",
    "solve_mare",
    "spectral_radius",
    "stability_region",
    "static_trigger_bound",
    "string_growth",
    "string_stability",
    "xi_window",
]


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
