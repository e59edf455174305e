r"""Attack budgets: Assumptions 2–3 (:class:`AttackBudget`, in steps :class:`StepBudget`).
Conventions: :mod:`platoon_design.attacks`. The dwell-time class is in
:mod:`platoon_design.attacks.dwell` (it reads sequences, which read budgets: imports point
down, budget ← sequence ← dwell)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from .. import _serial
from .._checks import check_real

__all__ = ["AttackBudget", "StepBudget"]


@dataclass(frozen=True)
class StepBudget:
    """An :class:`AttackBudget` expressed in steps of a sampling time ``T``.

    Built by :meth:`AttackBudget.per_step`; every per-step formula of the toolbox reads it
    from here so that the floating-point operations are written once.

    Attributes
    ----------
    zeta : float
        Duration slack in steps, ``ζ₀ / T``.
    tau : float
        Long-run attacked fraction ``τ₀`` (unitless, unchanged).
    F : float
        Count slack ``F₀`` (number of attacks, unchanged).
    f : float
        Long-run launches per step, ``f₀ · T``.
    max_length : int
        Longest single admissible attack in steps, ``max(1, ⌊(ζ₀/T)/(1 − τ₀)⌋)``
        (Assumption 2 over the attack's own window: ``L ≤ ζ + τ L``).

    Examples
    --------
    >>> sb = AttackBudget.paper_example1().per_step(0.2)
    >>> round(sb.zeta, 12), sb.tau, sb.F, round(sb.f, 12), sb.max_length
    (15.0, 0.12, 4.0, 0.01, 17)
    """

    zeta: float
    tau: float
    F: float
    f: float
    max_length: int


@dataclass(frozen=True)
class AttackBudget(_serial.Record):
    """Attack duration and frequency budget of Assumptions 2 and 3.

    Parameters
    ----------
    zeta0 : float
        Duration slack ``ζ₀ ≥ 0`` in seconds.
    tau0 : float
        Long-run attacked fraction ``0 < τ₀ < 1``.
    F0 : float
        Frequency slack ``F₀ ≥ 0`` (number of attacks).
    f0 : float
        Long-run attack frequency ``f₀ > 0`` in attacks per second.

    Examples
    --------
    >>> b = AttackBudget.paper_example1()
    >>> b.tau0, b.zeta0, b.F0, b.f0
    (0.12, 3.0, 4.0, 0.05)
    >>> round(b.affected_fraction(0.4), 10)
    0.14
    """

    zeta0: float
    tau0: float
    F0: float
    f0: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "zeta0", check_real("zeta0", self.zeta0, low=0.0))
        object.__setattr__(
            self,
            "tau0",
            check_real("tau0", self.tau0, low=0.0, high=1.0, low_open=True, high_open=True),
        )
        object.__setattr__(self, "F0", check_real("F0", self.F0, low=0.0))
        object.__setattr__(self, "f0", check_real("f0", self.f0, low=0.0, low_open=True))

    @classmethod
    def paper_example1(cls) -> AttackBudget:
        """Example 1 of the paper with ``τ₀``/``ζ₀`` un-swapped.

        ``(ζ₀, τ₀, F₀, f₀) = (3, 0.12, 4, 0.05)``.
        """
        return cls(zeta0=3.0, tau0=0.12, F0=4.0, f0=0.05)

    def per_step(self, T: float) -> StepBudget:
        """This budget in steps of the sampling time ``T`` (see :class:`StepBudget`)."""
        T = check_real("T", T, low=0.0, low_open=True)
        zeta = self.zeta0 / T
        return StepBudget(
            zeta=zeta,
            tau=self.tau0,
            F=self.F0,
            f=self.f0 * T,
            max_length=max(1, math.floor(zeta / (1 - self.tau0))),
        )

    def affected_fraction(self, delta_star: float) -> float:
        """``τ₀ + Δ*·f₀``: long-run fraction of time whose control is affected (Theorem 1)."""
        d = check_real("delta_star", delta_star, low=0.0)
        return self.tau0 + d * self.f0
