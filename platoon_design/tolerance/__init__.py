r"""The tolerable attack budget, bracketed: episode certificates from below, worst cases above.

One-step quadratic certificates (a common ``V`` that decays on safe steps and grows by a
fixed factor on attacked ones) cannot certify more than ``ln(1/ρ(S)²)/(ln(1/ρ(S)²) +
ln ρ(G)²)`` attacked time (about 2.7% on the paper's example), yet the platoon tolerates far
more because the attack excites the fast mode, which the safe dynamics damp quickly. This
package brackets the true tolerable budget:

* :mod:`~platoon_design.tolerance.certificates`: path-complete (multiple, clock- and
  budget-dependent) quadratic Lyapunov functions over automata of admissible attack
  patterns, for the dwell-time class ``D(a, g)`` and the paper's average class
  (Assumptions 2–3), with ``σ = 0`` or the static event-triggering constraints; every
  certificate is re-checked with numpy;
* :mod:`~platoon_design.tolerance.search`: worst-case periodic schedules whose one-period
  map has spectral radius above one, returned as reproducible :class:`Counterexample`\ s
  (:mod:`~platoon_design.tolerance.counterexamples`) that replay in
  :func:`~platoon_design.simulation.simulate`;
* :func:`attack_tolerance` puts both together in a :class:`ToleranceResult`;
  :func:`tolerance_sweep` draws the bracket versus ``σ`` or the attacked gain;
  :func:`paper_budget_row` classifies the paper's Example 1 budget.

Conventions of the closed loop are stated in :mod:`platoon_design.tolerance._loops` and in
:mod:`platoon_design.tolerance.api`. Nothing here imports the simulator at import time.

Layout: ``api`` (parse, dispatch) → ``dwell`` / ``average`` (the two families' bounds) →
``sdp`` (the certificate LMIs) → ``certificates`` / ``automata`` and ``search`` /
``counterexamples``; ``one_step``, ``options``, ``result`` beside them.
"""

from ..attacks import DwellTime
from .api import attack_tolerance, tolerance_sweep
from .certificates import EpisodeCertificate
from .counterexamples import Counterexample, Replay
from .one_step import one_step_budget
from .options import ToleranceOptions, WordSearchOptions
from .paper import paper_budget_row
from .result import ToleranceResult, ToleranceSweep

__all__ = [
    "Counterexample",
    "DwellTime",
    "EpisodeCertificate",
    "Replay",
    "ToleranceOptions",
    "ToleranceResult",
    "ToleranceSweep",
    "WordSearchOptions",
    "attack_tolerance",
    "one_step_budget",
    "paper_budget_row",
    "tolerance_sweep",
]
