"""Simulation of the platoon under broadcast rules, attacks and topology switches.

The simulator checks designs: :func:`simulate` runs one scenario and returns a
:class:`SimulationResult` with the paper's metrics and figures; :func:`simulate_batch` runs
many scenarios (random admissible attack sequences, random initial states) at once,
vectorised over scenarios and vehicles, and compares ``V(t)`` with a certified envelope.
The order of operations within a step is stated in :mod:`platoon_design.simulation.engine`.
"""

from .batch import (
    BatchResult,
    Envelope,
    masks_satisfy,
    masks_tightest,
    random_attack_masks,
    simulate_batch,
)
from .engine import paper_initial_state, random_initial_state, simulate
from .fleet import Fleet
from .leader import LeaderProfile
from .result import SimulationResult, consensus_times, lyapunov_values
from .triggers import DynamicTrigger, PeriodicTrigger, StaticTrigger, TopologySwitch, as_trigger

__all__ = [
    "BatchResult",
    "DynamicTrigger",
    "Envelope",
    "Fleet",
    "LeaderProfile",
    "PeriodicTrigger",
    "SimulationResult",
    "StaticTrigger",
    "TopologySwitch",
    "as_trigger",
    "consensus_times",
    "lyapunov_values",
    "masks_satisfy",
    "masks_tightest",
    "paper_initial_state",
    "random_attack_masks",
    "random_initial_state",
    "simulate",
    "simulate_batch",
]
