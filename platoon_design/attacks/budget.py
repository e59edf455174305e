r"""Attack budgets: Assumptions 2–3 (:class:`AttackBudget`, in steps :class:`StepBudget`) and
the dwell-time class :class:`DwellTime`. Conventions: :mod:`platoon_design.attacks`."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .. import _serial
from .._checks import check_int, check_real, check_type

if TYPE_CHECKING:
    from .sequence import AttackSequence

__all__ = ["AttackBudget", "DwellTime", "StepBudget"]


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


@dataclass(frozen=True)
class DwellTime(_serial.Record):
    """Dwell-time attack class ``D(a, g)``: attacks of at most ``a`` steps, gaps of at least ``g``.

    Parameters
    ----------
    max_attack : int
        ``a ≥ 1``.
    min_gap : int
        ``g ≥ 1``.

    Examples
    --------
    >>> from platoon_design.attacks import AttackSequence
    >>> c = DwellTime.from_sequence(AttackSequence.reference())
    >>> c, round(c.fraction, 4)
    (DwellTime(max_attack=12, min_gap=88), 0.12)
    >>> c.contains(AttackSequence.periodic(60, 12, 600))
    False
    """

    max_attack: int
    min_gap: int

    def __post_init__(self) -> None:
        object.__setattr__(self, "max_attack", check_int("max_attack", self.max_attack, low=1))
        object.__setattr__(self, "min_gap", check_int("min_gap", self.min_gap, low=1))

    @property
    def fraction(self) -> float:
        """Largest long-run attacked fraction ``a/(a + g)``."""
        return self.max_attack / (self.max_attack + self.min_gap)

    def with_gap(self, g: int) -> DwellTime:
        return DwellTime(self.max_attack, g)

    @classmethod
    def from_sequence(cls, sequence: AttackSequence) -> DwellTime:
        """The smallest class containing ``sequence``: longest attack, shortest gap.

        Raises
        ------
        ValueError
            When the sequence has fewer than two attacks (no gap to read).
        """
        from .sequence import AttackSequence

        check_type("sequence", sequence, AttackSequence)
        ivs = sequence.intervals
        if len(ivs) < 2:
            raise ValueError(
                "sequence must hold at least two attacks to define a dwell-time class, "
                f"got {len(ivs)}"
            )
        lengths = np.array([b - a for a, b in ivs])
        gaps = np.array([ivs[k + 1][0] - ivs[k][1] for k in range(len(ivs) - 1)])
        return cls(int(lengths.max()), int(gaps.min()))

    def contains(self, sequence: AttackSequence) -> bool:
        """``True`` when every attack of ``sequence`` lasts ``≤ a`` and every gap is ``≥ g``."""
        from .sequence import AttackSequence

        check_type("sequence", sequence, AttackSequence)
        ivs = sequence.intervals
        if any(b - a > self.max_attack for a, b in ivs):
            return False
        return all(ivs[k + 1][0] - ivs[k][1] >= self.min_gap for k in range(len(ivs) - 1))
