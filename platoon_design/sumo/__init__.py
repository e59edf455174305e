"""Check designs in SUMO: the toolbox's controller driving SUMO's vehicles through ``libsumo``.

:func:`simulate_sumo` runs a design (gain, broadcast rule, hold, attack, topology switches) on
a straight single-lane SUMO road with SUMO's ``CC`` (Plexe) car-following model and returns a
:class:`SumoResult`, a :class:`~platoon_design.simulation.SimulationResult` whose states are
SUMO's, plus gaps, collisions and emergency braking. Two fidelity levels are stated in
:mod:`platoon_design.sumo.run`: (a) the exact ZOH double integrator, (b) the ``CC`` model's
first-order engine lag and acceleration limits.

Needs the optional extra: ``pip install 'platoon_design[sumo]'`` (``eclipse-sumo``,
``libsumo``).
"""

from ._errors import SumoBusyError, SumoError, SumoNotInstalledError
from ._plants import engine_model
from .result import SumoResult
from .run import run_reference, simulate_sumo
from .scenario import Scenario, write_scenario

__all__ = [
    "Scenario",
    "SumoBusyError",
    "SumoError",
    "SumoNotInstalledError",
    "SumoResult",
    "engine_model",
    "run_reference",
    "simulate_sumo",
    "write_scenario",
]
