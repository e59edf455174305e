"""platoon_design: certified secure event-triggered control design for vehicle platoons.

The pipeline reads top to bottom: :class:`PlatoonModel` and :class:`Topology` →
:func:`design_gains` (gain with a Lyapunov certificate) → :func:`design_triggering` and the
secure-consensus certificates → :func:`attack_tolerance` (the tolerable budget, bracketed) →
:func:`search_topologies` / :func:`mitigate`; :func:`simulate` checks any of these results.
Command line and sweeps: :mod:`platoon_design.cli`, :mod:`platoon_design.sweep`.
"""

from .attacks import AttackBudget, AttackSequence, GainAttack
from .errors import (
    InfeasibleDesignError,
    InfeasibleLimitsError,
    PlatoonDesignError,
    SolverError,
    SolverInaccurateWarning,
    TopologyError,
    UnmetTargetError,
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
from .simulation import (
    BatchResult,
    DynamicTrigger,
    PeriodicTrigger,
    SimulationResult,
    StaticTrigger,
    TopologySwitch,
    paper_initial_state,
    simulate,
    simulate_batch,
)
from .synthesis import (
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
from .tolerance import ToleranceResult, attack_tolerance
from .topology import Topology
from .triggering import (
    SecureConsensusVerdict,
    TriggeringDesign,
    design_triggering,
    secure_consensus,
)

__version__ = "0.1.0"

__all__ = [
    "AttackBudget",
    "AttackSequence",
    "BandwidthLimits",
    "BatchResult",
    "DynamicTrigger",
    "GainAttack",
    "GainDesign",
    "InfeasibleDesignError",
    "InfeasibleLimitsError",
    "MitigationResult",
    "PeriodicTrigger",
    "PlatoonDesignError",
    "PlatoonModel",
    "SecureConsensusVerdict",
    "SimulationResult",
    "SolverError",
    "SolverInaccurateWarning",
    "SolverStats",
    "StabilityRegion",
    "StaticTrigger",
    "ToleranceResult",
    "Topology",
    "TopologyError",
    "TopologySearchResult",
    "TopologySwitch",
    "TriggeringDesign",
    "UnmetTargetError",
    "__version__",
    "attack_tolerance",
    "certified_decay",
    "design_gains",
    "design_triggering",
    "is_stable",
    "mitigate",
    "paper_initial_state",
    "pareto_topologies",
    "search_topologies",
    "secure_consensus",
    "simulate",
    "simulate_batch",
    "solve_mare",
    "spectral_radius",
    "stability_region",
    "xi_window",
]
