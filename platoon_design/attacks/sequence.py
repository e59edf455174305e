r"""Attack sequences on a discrete horizon: constructors, window metrics, admissibility.

Conventions: :mod:`platoon_design.attacks`.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from .. import _serial
from .._checks import check_int, check_real, check_rng
from .budget import AttackBudget

__all__ = ["MAX_STEPS", "AttackSequence"]

#: Longest horizon an :class:`AttackSequence` may have: its mask takes one byte per step
#: (10⁹ steps = 1 GB), so larger horizons are refused before anything is allocated.
MAX_STEPS = 10**9


def _check_steps(name: str, steps) -> int:
    steps = check_int(name, steps, low=0)
    if steps > MAX_STEPS:
        raise ValueError(
            f"{name} = {steps} would need a {steps:.3g}-byte attack mask; at most "
            f"MAX_STEPS = {MAX_STEPS:.0e} steps are allowed"
        )
    return steps


def _as_mask(mask) -> np.ndarray:
    """A 1-D boolean mask from booleans or 0/1 numbers (typed errors naming ``mask``)."""
    if isinstance(mask, (str, bytes)):
        raise TypeError(f"mask must be a 1-D array of booleans or 0/1, got a string {mask!r}")
    try:
        a = np.asarray(mask)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"mask must be a 1-D array of booleans or 0/1: {exc}") from None
    if a.dtype.kind not in "biuf":
        raise TypeError(f"mask must hold booleans or 0/1 numbers, got dtype {a.dtype}")
    if a.ndim != 1:
        raise ValueError(f"mask must be one-dimensional (one entry per step), got shape {a.shape}")
    _check_steps("mask length", a.size)
    if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
        raise ValueError("mask must not contain NaN or infinite values")
    if a.dtype.kind != "b" and not np.all((a == 0) | (a == 1)):
        raise ValueError("mask must hold booleans or the numbers 0 and 1 only")
    return a.astype(bool)


def _duration_excess(intervals, tau0: float) -> float:
    """``max`` over step windows of (attacked steps − ``τ₀``·length), in steps; O(attacks).

    With ``g(k)`` = attacked steps before ``k`` − ``τ₀k``, a window ``[u, w)`` has excess
    ``g(w) − g(u)``; ``g`` falls on safe steps and (``τ₀ ≤ 1``) does not fall on attacked
    ones, so the best window starts at a launch and ends where an attack ends (``τ₀ > 1``:
    every window's excess is ``≤ 0``). 0 for the empty window.
    """
    if not intervals:
        return 0.0
    iv = np.asarray(intervals, dtype=np.int64).reshape(-1, 2)
    a, b = iv[:, 0], iv[:, 1]
    attacked = np.cumsum(b - a)  # attacked steps up to the end of each attack
    before = attacked - (b - a)
    g_start = before - tau0 * a
    run_min = np.minimum.accumulate(g_start)
    # the launch i <= j where the running minimum sits, then the excess from integer
    # differences (τ₀·a with a ~ 10⁹ would cost nine digits)
    idx = np.maximum.accumulate(np.where(g_start == run_min, np.arange(a.size), 0))
    excess = (attacked - before[idx]) - tau0 * (b - a[idx])
    return max(0.0, float(np.max(excess)))


def _count_excess(starts: np.ndarray, fT: float) -> float:
    """``max`` over windows of (launches − ``f₀T``·length): from one launch to just after another."""
    s = np.asarray(starts, dtype=float)
    if s.size == 0:
        return 0.0
    k = np.arange(s.size, dtype=float)
    # window from launch j to just after launch k: (k - j + 1) launches, length (s_k - s_j)T
    vals = (k + 1 - fT * s) - np.minimum.accumulate(k - fT * s)
    return max(0.0, float(vals.max()))


def _mask_of(intervals, steps: int) -> np.ndarray:
    mask = np.zeros(steps, dtype=bool)
    for a, b in intervals:
        mask[a:b] = True
    mask.setflags(write=False)
    return mask


@dataclass(frozen=True, eq=False)
class AttackSequence(_serial.Record):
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

    def __post_init__(self) -> None:
        steps = _check_steps("steps", self.steps)
        T = check_real("sampling_time", self.sampling_time, low=0.0, low_open=True)
        ivs = []
        if isinstance(self.intervals, (str, bytes)) or not hasattr(self.intervals, "__iter__"):
            raise TypeError(
                "intervals must be a sequence of (start, stop) pairs, got "
                f"{type(self.intervals).__name__}"
            )
        for iv in self.intervals:
            try:
                a, b = iv
            except (TypeError, ValueError):
                raise TypeError(
                    f"intervals: each interval must be a pair (start, stop), got {iv!r}"
                ) from None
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
        object.__setattr__(self, "intervals", tuple(ivs))
        object.__setattr__(self, "steps", steps)
        object.__setattr__(self, "sampling_time", T)

    @property
    def mask(self) -> np.ndarray:
        """Per-step attack mask (read-only), built on first use (one byte per step).

        The window metrics (:meth:`tightest`, :meth:`satisfies`, their periodic forms) work
        on the intervals and never build it.
        """
        m = self.__dict__.get("_mask")
        if m is None:
            m = _mask_of(self.intervals, self.steps)
            object.__setattr__(self, "_mask", m)
        return m

    @property
    def attacked_steps(self) -> int:
        """Number of attacked steps."""
        return int(sum(b - a for a, b in self.intervals))

    # ---------------------------------------------------------------- constructors
    @classmethod
    def from_mask(cls, mask, sampling_time: float = 0.2) -> AttackSequence:
        """Build from a per-step mask (1-D; booleans or the numbers 0 and 1).

        Raises
        ------
        TypeError
            ``mask`` is a string or holds non-numbers.
        ValueError
            ``mask`` is not one-dimensional, holds NaN or values other than 0/1, or is
            longer than :data:`MAX_STEPS`.
        """
        m = _as_mask(mask)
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
        steps = _check_steps("steps", steps)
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

        **Distribution.** Launch *attempts* form a renewal process: the first is uniform on
        ``[0, μ)``, the next ones follow the end of the previous attack (or the previous
        attempt) by ``1 + Exp(μ)`` steps (floored), with the mean gap

            ``μ = max(1, min(1/(f₀T), steps / max(1, ⌊F₀ + f₀T·steps⌋)) / intensity)``

        steps: the long-run launch rate ``f₀T``, but never so slow that the launches the
        count budget allows over the horizon (``⌊F₀ + f₀T·steps⌋``) fall outside it. Each
        attempt draws a length uniform on ``1 … max_length`` and is kept if the sequence so
        far still satisfies both assumptions (checked exactly, so every accepted prefix is
        admissible), otherwise shortened by a third (at least one step) and retried, or
        dropped. Hence whenever a single one-step attack is admissible (``F₀ ≥ 1`` and
        ``ζ₀/T ≥ 1 − τ₀``) and ``μ ≤ steps``, the sequence holds at least one attack, however
        small the budget.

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

        Examples
        --------
        >>> small = AttackBudget(zeta0=1.0, tau0=0.002, F0=1.0, f0=0.0005)
        >>> [AttackSequence.random(small, 500, rng=k).num_attacks >= 1 for k in range(5)]
        [True, True, True, True, True]
        """
        if not isinstance(budget, AttackBudget):
            raise TypeError(f"budget must be an AttackBudget, got {type(budget).__name__}")
        steps = _check_steps("steps", steps)
        T = check_real("sampling_time", sampling_time, low=0.0, low_open=True)
        intensity = check_real("intensity", intensity, low=0.0, low_open=True)
        rng = check_rng("rng", rng)
        sb = budget.per_step(T)
        max_len = sb.max_length if max_length is None else max_length
        max_len = check_int("max_length", max_len, low=1)
        allowed = max(1, int(np.floor(sb.F + sb.f * steps)))
        mean_gap = max(1.0, min(1.0 / sb.f, steps / allowed) / intensity)
        ivs: list[tuple[int, int]] = []
        t = int(rng.integers(0, max(1, int(mean_gap))))
        while t < steps:
            cand = cls._admissible_attack(
                ivs, t, int(rng.integers(1, max_len + 1)), steps, T, budget
            )
            if cand is not None:
                ivs.append(cand)
            last_stop = ivs[-1][1] if ivs else t
            t = max(t, last_stop) + 1 + int(rng.exponential(mean_gap))
        seq = cls(tuple(ivs), steps, T)
        if not seq.satisfies(budget):  # pragma: no cover - guaranteed by construction
            raise RuntimeError("random attack generator produced an inadmissible sequence")
        return seq

    @classmethod
    def _admissible_attack(cls, ivs, t: int, length: int, steps: int, T: float, budget):
        """The longest of ``length``, shortened by thirds, that keeps ``ivs`` admissible."""
        while length >= 1:
            cand = (t, min(t + length, steps))
            if cls((*ivs, cand), steps, T).satisfies(budget):
                return cand
            length -= max(1, length // 3)
        return None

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
            return _duration_excess(self.intervals, tau0) * T
        f0 = check_real("f0", f0, low=0.0)
        return _count_excess(self.starts, f0 * T)

    def satisfies(self, budget: AttackBudget, *, rtol: float = 1e-12) -> bool:
        """``True`` when Assumptions 2 and 3 hold over every window."""
        if not isinstance(budget, AttackBudget):
            raise TypeError(f"budget must be an AttackBudget, got {type(budget).__name__}")
        rtol = check_real("rtol", rtol, low=0.0)
        z = self.tightest(tau0=budget.tau0)
        F = self.tightest(f0=budget.f0)
        return z <= budget.zeta0 * (1 + rtol) + 1e-12 and F <= budget.F0 * (1 + rtol) + 1e-12

    def tightest_periodic(self, *, tau0: float | None = None, f0: float | None = None) -> float:
        """:meth:`tightest` for the infinite repetition of this sequence (one period = ``steps``).

        Returns ``inf`` when the long-run rate of the repetition exceeds ``tau0`` (attacked
        steps per period ``A > τ₀P``) or ``f0`` (launches per period ``> f₀TP``); otherwise
        the supremum over every window of the repetition, which two periods attain (see
        :meth:`satisfies_periodic` for the bound).
        """
        if (tau0 is None) == (f0 is None):
            raise ValueError("give exactly one of tau0= or f0=")
        P, T = self.steps, self.sampling_time
        if P == 0:
            return 0.0
        # two periods as intervals (O(attacks), no mask): a tile whose last attack runs into
        # its first joins them into one attack across the period boundary
        ivs = list(self.intervals)
        shifted = [(a + P, b + P) for a, b in ivs]
        wraps = bool(ivs) and ivs[-1][1] == P and ivs[0][0] == 0
        if wraps:
            two = [*ivs[:-1], (ivs[-1][0], shifted[0][1]), *shifted[1:]]
        else:
            two = ivs + shifted
        if tau0 is not None:
            tau0 = check_real("tau0", tau0, low=0.0)
            per_period, rate = float(self.attacked_steps), tau0 * P
            value = _duration_excess(two, tau0) * T
        else:
            f0 = check_real("f0", f0, low=0.0)
            # launches of a period in steady state (a tile whose last attack runs into its
            # first launches once per period fewer than the tile itself)
            per_period = float(len(ivs) - wraps)
            rate = f0 * (P * T)
            value = _count_excess(np.array([a for a, _ in two], dtype=np.int64), f0 * T)
        if per_period > rate * (1 + 1e-12) + 1e-12:
            return math.inf
        return value

    def satisfies_periodic(self, budget: AttackBudget, *, rtol: float = 1e-12) -> bool:
        """``True`` when the infinite repetition of this sequence satisfies Assumptions 2–3.

        The sequence is one period (``P = steps`` steps) of a schedule repeated forever from
        step 0; :meth:`satisfies` on the tile alone is not enough (a tile with 2 launches in
        199 steps passes ``f₀T = 0.01`` on its own, thanks to ``F₀``, yet its repetition
        launches ``2/199 > 0.01`` per step and breaks Assumption 3 after enough periods).

        **Bound.** Let ``A`` be the attacked steps and ``F_P`` the launches of a period in
        steady state (the launch pattern is periodic from step 1 on; when the tile's last
        attack runs into its first, step 0 carries one extra launch). The check is
        (i) ``A ≤ τ₀P`` and ``F_P ≤ f₀TP`` (otherwise the excess grows without bound), and
        (ii) :meth:`satisfies` on two periods. (ii) suffices given (i): every ``P``
        consecutive steps starting at a step ``≥ 1`` hold exactly ``A`` attacked steps and
        ``F_P`` launches, so removing the last ``P`` steps of a window longer than ``P``
        does not lower its excess (``A − τ₀P ≤ 0``, ``F_P − f₀TP ≤ 0``), and shifting a
        window by whole periods towards step 0 does not lower it either (the only launch
        that is not periodic is the extra one at step 0). So the supremum is attained by a
        window that starts in the first period and lasts at most ``P`` steps, i.e. inside
        ``[0, 2P)``; real-valued windows are reduced to step boundaries as in
        :meth:`tightest`.

        Parameters
        ----------
        budget : AttackBudget
        rtol : float, default 1e-12
            Relative tolerance on ``ζ₀`` and ``F₀`` (as :meth:`satisfies`).

        Examples
        --------
        >>> tile = AttackSequence(((0, 16), (48, 68)), 199)  # episodes (16, 32)(20, 131)
        >>> b = AttackBudget(zeta0=3.0, tau0=0.31, F0=4.0, f0=0.05)
        >>> tile.satisfies(b), tile.satisfies_periodic(b)
        (True, False)
        """
        if not isinstance(budget, AttackBudget):
            raise TypeError(f"budget must be an AttackBudget, got {type(budget).__name__}")
        rtol = check_real("rtol", rtol, low=0.0)
        z = self.tightest_periodic(tau0=budget.tau0)
        F = self.tightest_periodic(f0=budget.f0)
        return z <= budget.zeta0 * (1 + rtol) + 1e-12 and F <= budget.F0 * (1 + rtol) + 1e-12

    def attacked_fraction(self) -> float:
        """Fraction of the horizon under attack."""
        return self.attacked_steps / self.steps if self.steps else 0.0

    def __repr__(self) -> str:
        return (
            f"AttackSequence(attacks={self.num_attacks}, attacked_steps={self.attacked_steps}, "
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
