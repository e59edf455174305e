"""platoon_design: certified secure event-triggered control design for vehicle platoons.

The pipeline reads top to bottom: :class:`PlatoonModel` and :class:`Topology` →
:func:`design_gains` (gain with a Lyapunov certificate) → triggering design and attack
certificates → topology mitigation; the simulator checks any of these results.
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
from .model import PlatoonModel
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
from .topology import Topology

__version__ = "0.1.0"

__all__ = [
    "AttackBudget",
    "AttackSequence",
    "GainAttack",
    "GainDesign",
    "InfeasibleDesignError",
    "InfeasibleLimitsError",
    "PlatoonDesignError",
    "PlatoonModel",
    "SolverError",
    "SolverInaccurateWarning",
    "SolverStats",
    "StabilityRegion",
    "Topology",
    "TopologyError",
    "UnmetTargetError",
    "__version__",
    "certified_decay",
    "design_gains",
    "is_stable",
    "solve_mare",
    "spectral_radius",
    "stability_region",
    "xi_window",
]
