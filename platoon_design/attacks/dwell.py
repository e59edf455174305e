r"""The dwell-time attack class :class:`DwellTime` ``D(a, g)``: attacks of at most ``a`` steps
separated by at least ``g`` safe steps. Conventions: :mod:`platoon_design.attacks`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import _serial
from .._checks import check_int, check_type
from .sequence import AttackSequence

__all__ = ["DwellTime"]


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
        check_type("sequence", sequence, AttackSequence)
        ivs = sequence.intervals
        if any(b - a > self.max_attack for a, b in ivs):
            return False
        return all(ivs[k + 1][0] - ivs[k][1] >= self.min_gap for k in range(len(ivs) - 1))
