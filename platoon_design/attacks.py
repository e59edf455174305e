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

import itertools
import math
import numbers
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from . import _serial
from ._checks import check_int, check_real, check_type

__all__ = ["AttackBudget", "AttackSequence", "DwellTime", "GainAttack", "StepBudget"]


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
class AttackBudget:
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

    def to_dict(self) -> dict:
        return _serial.to_dict(self)

    @classmethod
    def from_dict(cls, data: dict) -> AttackBudget:
        return _serial.from_dict(cls, data)


@dataclass(frozen=True)
class GainAttack:
    """A gain-modification attack on ``k_v`` (eq. (20)).

    Give exactly one of ``attacked_kv`` (the modified gain) or ``gain_offset`` (``g̃_v``).
    With neither, the attack is the paper's ``k_v = 3.25``.

    Parameters
    ----------
    attacked_kv : float, optional
        The value ``k_v`` takes while attacked.
    gain_offset : float, optional
        Added to ``k_v`` while attacked.
    targets : iterable of int, optional
        Attacked followers (labels 1..N); ``None`` means every follower.

    Examples
    --------
    >>> import numpy as np
    >>> GainAttack(attacked_kv=3.25).attacked_gain(np.array([[0.2, 2.5]]))
    array([[0.2 , 3.25]])
    >>> GainAttack(gain_offset=0.5, targets=[2, 3]).target_mask(4)
    array([False,  True,  True, False])
    """

    attacked_kv: float | None = None
    gain_offset: float | None = None
    targets: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        if self.attacked_kv is not None and self.gain_offset is not None:
            raise ValueError("give attacked_kv or gain_offset, not both")
        if self.attacked_kv is None and self.gain_offset is None:
            object.__setattr__(self, "attacked_kv", 3.25)
        object.__setattr__(
            self, "attacked_kv", check_real("attacked_kv", self.attacked_kv, allow_none=True)
        )
        object.__setattr__(
            self, "gain_offset", check_real("gain_offset", self.gain_offset, allow_none=True)
        )
        if self.targets is not None:
            if isinstance(self.targets, (str, bytes)) or not isinstance(self.targets, Iterable):
                raise TypeError(
                    "targets must be an iterable of follower labels, "
                    f"got {type(self.targets).__name__}"
                )
            t = []
            for v in self.targets:
                if isinstance(v, bool) or not isinstance(v, numbers.Integral):
                    raise TypeError(f"targets must hold integer follower labels, got {v!r}")
                if v < 1:
                    raise ValueError(
                        f"targets must be followers 1..N (the leader 0 is never attacked), got {v}"
                    )
                t.append(int(v))
            object.__setattr__(self, "targets", tuple(sorted(set(t))))

    def attacked_gain(self, K) -> np.ndarray:
        """The modified gain ``K_g`` (shape (1, 2))."""
        K = np.asarray(K, dtype=float).reshape(1, 2).copy()
        if self.attacked_kv is not None:
            K[0, 1] = self.attacked_kv
        else:
            K[0, 1] += self.gain_offset
        return K

    def offset(self, K) -> float:
        """``g̃_v`` for the nominal gain ``K``."""
        return float(self.attacked_gain(K)[0, 1] - np.asarray(K, dtype=float).reshape(-1)[1])

    def target_mask(self, n: int) -> np.ndarray:
        """Boolean mask over followers ``1..n`` (index 0 = follower 1)."""
        n = check_int("n", n, low=1)
        mask = np.zeros(n, dtype=bool)
        if self.targets is None:
            mask[:] = True
            return mask
        bad = [v for v in self.targets if v > n]
        if bad:
            raise ValueError(
                f"targets name unknown vehicles {bad}: the platoon has followers 1..{n}"
            )
        mask[np.asarray(self.targets, dtype=int) - 1] = True
        return mask

    def to_dict(self) -> dict:
        return _serial.to_dict(self)

    @classmethod
    def from_dict(cls, data: dict) -> GainAttack:
        data = dict(data)
        if data.get("attacked_kv") is not None:
            data["gain_offset"] = None  # attacked_kv wins, as the constructor requires one
        return _serial.from_dict(cls, data)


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


@dataclass(frozen=True)
class DwellTime:
    """Dwell-time attack class ``D(a, g)``: attacks of at most ``a`` steps, gaps of at least ``g``.

    Parameters
    ----------
    max_attack : int
        ``a ≥ 1``.
    min_gap : int
        ``g ≥ 1``.

    Examples
    --------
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

    def to_dict(self) -> dict:
        return _serial.to_dict(self)

    @classmethod
    def from_dict(cls, data: dict) -> DwellTime:
        return _serial.from_dict(cls, data)
