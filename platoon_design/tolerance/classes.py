r"""Attack classes analysed by :func:`~platoon_design.tolerance.attack_tolerance`.

* **Dwell-time class** ``D(a, g)``: every attack lasts at most ``a`` steps and two attacks are
  separated by at least ``g`` safe steps (the first attack may start at any step). Its
  largest long-run attacked fraction is ``a/(a + g)``, the *budget* of the class.
  ``D(a, g + 1) ⊂ D(a, g)``, so tolerability is monotone in ``g``: the tolerable budget at
  fixed ``a`` is ``a/(a + g*)`` for a threshold gap ``g*``.
* **Average class** (Assumptions 2–3 of the paper, in steps of length ``T``): over every
  window of ``n`` steps at most ``ζ₀/T + τ₀ n`` steps are attacked and at most
  ``F₀ + f₀ T n`` attacks start. It is given as an
  :class:`~platoon_design.attacks.AttackBudget`; its budget is ``τ₀`` (with ``ζ₀, F₀, f₀``
  fixed).
"""

from __future__ import annotations

from ..attacks import DwellTime

__all__ = ["DwellTime"]
