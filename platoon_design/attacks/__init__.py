r"""Sequential gain-modification attacks: budgets (Assumptions 2–3), the attack, sequences.

Conventions
-----------
* Time is discrete: step ``k`` covers ``[kT, (k+1)T)``. An :class:`AttackSequence` is a set
  of half-open step intervals ``[start, stop)``; the attack is *active at step k* when ``k``
  lies in one of them (``mask[k]``). What an active attack does to the control law is the
  simulator's business (``control="every_step"`` or ``"held"``, see
  :func:`platoon_design.simulation.simulate`).
* Budgets are in seconds, as in the paper: Assumption 2,
  ``|Ξ(t₀, t)| ≤ ζ₀ + τ₀(t − t₀)``; Assumption 3, ``F(t₀, t) ≤ F₀ + f₀(t − t₀)`` for every
  ``t ≥ t₀ ≥ 0``, where ``Ξ`` is the attacked time and ``F`` the number of attack launches in
  ``[t₀, t)``. :meth:`AttackSequence.satisfies` checks the supremum over *all* real windows;
  it is attained at interval end points, which are step boundaries, so the check is exact.
* The paper's Example 1 prints ``ζ₀ = 0.12, τ₀ = 3``, which violates ``τ₀ < 1``; the reading
  consistent with its own ``τ₀ + Δ*f₀ = 0.14`` (Δ* = 0.4 s, f₀ = 0.05) is ``τ₀ = 0.12``,
  ``ζ₀ = 3``: :meth:`AttackBudget.paper_example1` uses that reading.
* :class:`DwellTime` ``D(a, g)`` is the dwell-time class: attacks of at most ``a`` steps
  separated by at least ``g`` safe steps (budget ``a/(a + g)``), analysed by
  :func:`platoon_design.tolerance.attack_tolerance`.
* A :class:`GainAttack` modifies ``k_v`` of the targeted followers, eq. (20):
  ``K_g = K + [0, g̃_v]``. The leader is never attacked.
"""

from __future__ import annotations

from .budget import AttackBudget, StepBudget
from .dwell import DwellTime
from .gain import GainAttack
from .sequence import AttackSequence

__all__ = ["AttackBudget", "AttackSequence", "DwellTime", "GainAttack", "StepBudget"]
