r"""Attack sequences on a discrete horizon: constructors, window metrics, admissibility.

Conventions: :mod:`platoon_design.attacks`.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from .. import _serial
from .._checks import check_int, check_real
from .budget import AttackBudget

__all__ = ["AttackSequence"]


def _max_excess(increments: np.ndarray) -> float:
    """``max_{a<b} Σ_{a<=k<b} increments[k]`` (0 for an empty window), vectorised."""
    g = np.concatenate(([0.0], np.cumsum(increments)))
    run_min = np.minimum.accumulate(g)
    return float(np.max(g - run_min))


@dataclass(frozen=True, eq=False)
class AttackSequence:
    """A sequence of attack intervals on a discrete horizon.

    Parameters
    ----------
    intervals : iterable of (int, int)
        Half-open step intervals ``[start, stop)``; sorted, non-overlapping and not
        touching (touching intervals would be one attack), inside ``[0, steps]``.
    steps : int
        Horizon length in steps.
    sampling_time : float, default 0.2
        ``T`` in seconds.

    Examples
    --------
    >>> seq = AttackSequence.reference()
    >>> seq.intervals[:2], int(seq.mask.sum())
    (((0, 12), (100, 112)), 60)
    >>> seq.satisfies(AttackBudget.paper_example1())
    True
    """

    intervals: tuple[tuple[int, int], ...]
    steps: int
    sampling_time: float = 0.2
    mask: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        steps = check_int("steps", self.steps, low=0)
        T = check_real("sampling_time", self.sampling_time, low=0.0, low_open=True)
        ivs = []
        for iv in self.intervals:
            try:
                a, b = iv
            except (TypeError, ValueError):
                raise TypeError(f"each interval must be a pair (start, stop), got {iv!r}") from None
            a = check_int("interval start", a, low=0)
            b = check_int("interval stop", b, low=0)
            if not a < b <= steps:
                raise ValueError(
                    f"interval ({a}, {b}) must satisfy 0 <= start < stop <= steps={steps}"
                )
            ivs.append((a, b))
        ivs.sort()
        for (a0, b0), (a1, b1) in itertools.pairwise(ivs):
            if a1 <= b0:
                raise ValueError(f"intervals ({a0}, {b0}) and ({a1}, {b1}) overlap or touch")
        mask = np.zeros(steps, dtype=bool)
        for a, b in ivs:
            mask[a:b] = True
        mask.setflags(write=False)
        object.__setattr__(self, "intervals", tuple(ivs))
        object.__setattr__(self, "steps", steps)
        object.__setattr__(self, "sampling_time", T)
        object.__setattr__(self, "mask", mask)

    # ---------------------------------------------------------------- constructors
    @classmethod
    def from_mask(cls, mask, sampling_time: float = 0.2) -> AttackSequence:
        """Build from a boolean per-step mask."""
        m = np.asarray(mask, dtype=bool).ravel()
        d = np.diff(np.concatenate(([0], m.astype(np.int8), [0])))
        starts, stops = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
        return cls(tuple(zip(starts.tolist(), stops.tolist(), strict=True)), m.size, sampling_time)

    @classmethod
    def periodic(
        cls,
        period: int,
        length: int,
        steps: int,
        *,
        offset: int = 0,
        count: int | None = None,
        sampling_time: float = 0.2,
    ) -> AttackSequence:
        """Attacks of ``length`` steps starting every ``period`` steps from ``offset``."""
        period = check_int("period", period, low=1)
        length = check_int("length", length, low=1)
        steps = check_int("steps", steps, low=0)
        offset = check_int("offset", offset, low=0)
        count = check_int("count", count, low=0, allow_none=True)
        if length >= period:
            raise ValueError(f"length ({length}) must be shorter than period ({period})")
        starts = np.arange(offset, steps, period)
        if count is not None:
            starts = starts[:count]
        ivs = tuple((int(s), int(min(s + length, steps))) for s in starts)
        return cls(ivs, steps, sampling_time)

    @classmethod
    def reference(cls, steps: int = 500, *, sampling_time: float = 0.2) -> AttackSequence:
        """The deterministic reference pattern: attacks of 12 steps every 100 steps from step 0.

        Over the paper's 500 steps that is 5 attacks, 12% attacked time and one launch per
        20 s, the long-run rates ``τ₀ = 0.12`` and ``f₀ = 0.05`` of Example 1.
        """
        return cls.periodic(100, 12, steps, sampling_time=sampling_time)

    @classmethod
    def random(
        cls,
        budget: AttackBudget,
        steps: int,
        rng=None,
        *,
        sampling_time: float = 0.2,
        max_length: int | None = None,
        intensity: float = 1.0,
    ) -> AttackSequence:
        """A random sequence that satisfies ``budget`` by construction (and is verified).

        Launch times and lengths are drawn at random; an attack is kept only if the
        sequence so far still satisfies both assumptions (checked exactly, so every
        accepted prefix is admissible), otherwise it is shortened or dropped.

        Parameters
        ----------
        budget : AttackBudget
            The budget every window must respect.
        steps : int
            Horizon length in steps.
        rng : int, numpy.random.Generator or None
            Seed or generator (``numpy.random.default_rng``).
        sampling_time : float, default 0.2
            ``T`` in seconds.
        max_length : int, optional
            Longest attack in steps (default: the longest a single attack can be under
            Assumption 2, ``⌊(ζ₀/T)/(1 − τ₀)⌋``).
        intensity : float, default 1
            Scales the mean gap between launches down (larger = more aggressive).
        """
        if not isinstance(budget, AttackBudget):
            raise TypeError(f"budget must be an AttackBudget, got {type(budget).__name__}")
        steps = check_int("steps", steps, low=0)
        T = check_real("sampling_time", sampling_time, low=0.0, low_open=True)
        intensity = check_real("intensity", intensity, low=0.0, low_open=True)
        rng = np.random.default_rng(rng)
        sb = budget.per_step(T)
        max_len = sb.max_length if max_length is None else max_length
        max_len = check_int("max_length", max_len, low=1)
        mean_gap = max(1.0, 1.0 / sb.f / intensity)
        ivs: list[tuple[int, int]] = []
        t = int(rng.integers(0, max(1, int(mean_gap))))
        while t < steps:
            length = int(rng.integers(1, max_len + 1))
            while length >= 1:
                cand = (t, min(t + length, steps))
                trial = cls(tuple([*ivs, cand]), steps, T)
                if trial.satisfies(budget):
                    ivs.append(cand)
                    break
                length -= max(1, length // 3)
            last_stop = ivs[-1][1] if ivs else t
            t = max(t, last_stop) + 1 + int(rng.exponential(mean_gap))
        seq = cls(tuple(ivs), steps, T)
        if not seq.satisfies(budget):  # pragma: no cover - guaranteed by construction
            raise RuntimeError("random attack generator produced an inadmissible sequence")
        return seq

    # ---------------------------------------------------------------- metrics
    @property
    def starts(self) -> np.ndarray:
        """Launch steps ``h_j``."""
        return np.asarray([a for a, _ in self.intervals], dtype=np.int64)

    @property
    def num_attacks(self) -> int:
        return len(self.intervals)

    def _steps_of(self, t: float) -> int:
        k = t / self.sampling_time
        r = round(k)
        if abs(k - r) > 1e-9 * max(1.0, abs(k)):
            raise ValueError(
                f"time {t} is not a multiple of the sampling time {self.sampling_time}"
            )
        return int(min(max(r, 0), self.steps))

    def duration(self, t0: float, t: float) -> float:
        """Attacked time ``|Ξ(t₀, t)|`` in seconds over ``[t₀, t)`` (times in seconds)."""
        a, b = self._steps_of(t0), self._steps_of(t)
        if b < a:
            raise ValueError(f"t ({t}) must be >= t0 ({t0})")
        return float(self.mask[a:b].sum()) * self.sampling_time

    def count(self, t0: float, t: float) -> int:
        """Number of launches ``F(t₀, t)`` in ``[t₀, t)`` (times in seconds)."""
        a, b = self._steps_of(t0), self._steps_of(t)
        if b < a:
            raise ValueError(f"t ({t}) must be >= t0 ({t0})")
        s = self.starts
        return int(np.count_nonzero((s >= a) & (s < b)))

    def tightest(self, *, tau0: float | None = None, f0: float | None = None) -> float:
        """Smallest ``ζ₀`` (given ``tau0``) or ``F₀`` (given ``f0``) this sequence needs.

        The supremum over every real window ``[t₀, t)``; for durations it is attained at
        step boundaries, for counts with ``t₀`` at one launch and ``t`` just after another.
        """
        if (tau0 is None) == (f0 is None):
            raise ValueError("give exactly one of tau0= or f0=")
        T = self.sampling_time
        if tau0 is not None:
            tau0 = check_real("tau0", tau0, low=0.0)
            inc = self.mask.astype(float) - tau0
            return max(0.0, _max_excess(inc) * T)
        f0 = check_real("f0", f0, low=0.0)
        s = self.starts.astype(float)
        if s.size == 0:
            return 0.0
        k = np.arange(s.size, dtype=float)
        # window from launch j to just after launch k: (k - j + 1) launches, length (s_k - s_j)T
        vals = (k + 1 - f0 * T * s) - np.minimum.accumulate(k - f0 * T * s)
        return max(0.0, float(vals.max()))

    def satisfies(self, budget: AttackBudget, *, rtol: float = 1e-12) -> bool:
        """``True`` when Assumptions 2 and 3 hold over every window."""
        if not isinstance(budget, AttackBudget):
            raise TypeError(f"budget must be an AttackBudget, got {type(budget).__name__}")
        z = self.tightest(tau0=budget.tau0)
        F = self.tightest(f0=budget.f0)
        return z <= budget.zeta0 * (1 + rtol) + 1e-12 and F <= budget.F0 * (1 + rtol) + 1e-12

    def attacked_fraction(self) -> float:
        """Fraction of the horizon under attack."""
        return float(self.mask.mean()) if self.steps else 0.0

    def __repr__(self) -> str:
        return (
            f"AttackSequence(attacks={self.num_attacks}, attacked_steps={int(self.mask.sum())}, "
            f"steps={self.steps}, sampling_time={self.sampling_time})"
        )

    def __eq__(self, other) -> bool:
        return (
            isinstance(other, AttackSequence)
            and self.intervals == other.intervals
            and self.steps == other.steps
            and self.sampling_time == other.sampling_time
        )

    def __hash__(self) -> int:
        return hash((self.intervals, self.steps, self.sampling_time))

    def to_dict(self) -> dict:
        return _serial.to_dict(self)

    @classmethod
    def from_dict(cls, data: dict) -> AttackSequence:
        return _serial.from_dict(cls, data)
