"""What :func:`platoon_design.simulation.simulate_batch` returns: :class:`BatchResult`.

Per-scenario arrays (broadcast counts, final errors, consensus times, minimum gaps, the
envelope check) and the summaries and JSON codec over them; conventions as in
:mod:`platoon_design.simulation.batch`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .. import _frames, _serial
from .envelope import Envelope
from .leader import LeaderProfile
from .triggers import trigger_from_dict

# ---------------------------------------------------------------------------- result
#: Fields added by issue 21, written only when set (the format of other runs is unchanged).
_NEW_DEFAULTS = {"min_gap": None, "leader": None, "headway": 0.0, "feedforward": "none"}


@dataclass(frozen=True, eq=False)
class BatchResult:
    """Per-scenario metrics of :func:`simulate_batch` (arrays have ``scenarios`` rows).

    Attributes
    ----------
    consensus_first, consensus_stays : ndarray (B,)
        Consensus times (s) by the two rules of :meth:`SimulationResult.consensus_time`
        (``nan`` when not reached).
    counts : ndarray (B, N)
        Broadcasts per follower over steps ``1..steps−1``.
    attack_masks : ndarray of bool (B, steps) or None
        The attack sequences used.
    affected_fraction : ndarray (B,)
        Fraction of steps on which some follower was affected.
    delta_star : ndarray (B,)
        Measured Δ* per scenario (s).
    final_error : ndarray (B,)
        ``max_i ‖δ_i‖_∞`` at the end of the horizon.
    max_ratio : ndarray (B,) or None
        ``max_t V(t)/envelope(t)`` (≤ 1 means inside the certified envelope).
    violations : ndarray of int (B,) or None
        Steps with ``V(t) > (1 + rtol)·envelope(t)``.
    min_gap : ndarray (B,) or None
        The smallest gap ``p_{i−1} − p_i`` over the run and the platoon, per scenario (m);
        recorded with a leader manoeuvre, a headway, a feed-forward or ``gaps=True``.
    leader, headway, feedforward
        As in :func:`~platoon_design.simulation.simulate`.
    elapsed : float
        Wall time of the simulation loop (s): validation, drawing attack masks and initial
        states, and the final metrics are not included.
    """

    consensus_first: np.ndarray = field(repr=False)
    consensus_stays: np.ndarray = field(repr=False)
    counts: np.ndarray = field(repr=False)
    attack_masks: np.ndarray | None = field(repr=False)
    affected_fraction: np.ndarray = field(repr=False)
    delta_star: np.ndarray = field(repr=False)
    final_error: np.ndarray = field(repr=False)
    max_ratio: np.ndarray | None = field(repr=False)
    violations: np.ndarray | None = field(repr=False)
    envelope: Envelope | None = field(repr=False)
    trigger: object = field(repr=False)
    steps: int = 0
    sampling_time: float = 0.2
    consensus_tol: float = 1e-2
    hold: str = "predictor"
    control: str = "every_step"
    elapsed: float = 0.0
    min_gap: np.ndarray | None = field(default=None, repr=False)
    leader: LeaderProfile | None = field(default=None, repr=False)
    headway: float = 0.0
    feedforward: str = "none"

    @property
    def scenarios(self) -> int:
        return self.counts.shape[0]

    @property
    def n(self) -> int:
        return self.counts.shape[1]

    @property
    def vehicle_steps_per_second(self) -> float:
        return self.scenarios * self.n * self.steps / self.elapsed if self.elapsed > 0 else math.inf

    @property
    def num_violating(self) -> int:
        """Scenarios with at least one envelope violation (0 when no envelope was given)."""
        return 0 if self.violations is None else int(np.count_nonzero(self.violations))

    def summary(self) -> str:
        """Plain-text summary of the batch."""
        c = self.counts.mean(axis=1)
        first = self.consensus_first[np.isfinite(self.consensus_first)]
        lines = [
            f"batch: {self.scenarios} scenarios x N={self.n} x {self.steps} steps, "
            f"trigger={self.trigger!r}, "
            f"hold={self.hold}, control={self.control}",
            f"broadcasts per vehicle: mean {c.mean():.1f}, min {c.min():.1f}, max {c.max():.1f}",
            f"consensus (first, tol {self.consensus_tol:g}): "
            f"reached in {first.size}/{self.scenarios}"
            + (f", median {np.median(first):.1f} s, max {first.max():.1f} s" if first.size else ""),
            f"affected fraction: mean {self.affected_fraction.mean():.3f}, "
            f"max {self.affected_fraction.max():.3f}; "
            f"Delta* max {self.delta_star.max():.2f} s",
        ]
        if self.max_ratio is not None:
            lines.append(
                f"envelope ({self.envelope.source}): max V/envelope {np.max(self.max_ratio):.6g}, "
                f"scenarios with violations {self.num_violating}"
            )
        lines.append(
            f"elapsed {self.elapsed:.3f} s ({self.vehicle_steps_per_second:.3g} vehicle-steps/s)"
        )
        return "\n".join(lines)

    def __repr__(self) -> str:
        env = (
            ""
            if self.max_ratio is None
            else f", max_ratio={np.max(self.max_ratio):.6g}, violating={self.num_violating}"
        )
        return (
            f"BatchResult(scenarios={self.scenarios}, N={self.n}, steps={self.steps}, "
            f"trigger={self.trigger!r}, "
            f"mean_count={self.counts.mean():.1f}{env})"
        )

    def to_frame(self):
        """Per-scenario metrics as a tidy table: one row per scenario.

        Returns
        -------
        pandas.DataFrame
            Columns: ``scenario``, ``consensus_first``, ``consensus_stays`` (s, NaN when not
            reached), ``affected_fraction``, ``delta_star`` (s), ``final_error``,
            ``mean_count`` (broadcasts per follower) and ``count_1`` … ``count_N``, then
            ``max_ratio`` and ``violations`` when an envelope was checked. ``attrs`` holds
            ``steps``, ``sampling_time``, ``consensus_tol``, ``hold``, ``control``,
            ``trigger``, ``envelope`` (its source) and ``elapsed``.

        Raises
        ------
        MissingDependencyError
            pandas is not installed (an :class:`ImportError`).

        Examples
        --------
        >>> from platoon_design import Topology, design_gains
        >>> from platoon_design.simulation import StaticTrigger, simulate_batch
        >>> topo = Topology.bidirectional(6)
        >>> res = simulate_batch(topo, design_gains(topo, xi=0.98 ** 0.5),
        ...                      trigger=StaticTrigger(1e-3), scenarios=5, steps=80, rng=0)
        >>> df = res.to_frame()
        >>> len(df), list(df.columns[:3]), bool((df.count_2 == res.counts[:, 1]).all())
        (5, ['scenario', 'consensus_first', 'consensus_stays'], True)
        """
        cols = {
            "scenario": np.arange(self.scenarios),
            "consensus_first": self.consensus_first,
            "consensus_stays": self.consensus_stays,
            "affected_fraction": self.affected_fraction,
            "delta_star": self.delta_star,
            "final_error": self.final_error,
            "mean_count": self.counts.mean(axis=1),
        }
        for i in range(self.n):
            cols[f"count_{i + 1}"] = self.counts[:, i]
        if self.max_ratio is not None:
            cols["max_ratio"] = self.max_ratio
            cols["violations"] = self.violations
        attrs = {
            "steps": self.steps,
            "sampling_time": self.sampling_time,
            "consensus_tol": self.consensus_tol,
            "hold": self.hold,
            "control": self.control,
            "trigger": repr(self.trigger),
            "envelope": None if self.envelope is None else self.envelope.source,
            "elapsed": self.elapsed,
        }
        return _frames.frame("BatchResult.to_frame", cols, attrs=attrs)

    def to_dict(self) -> dict:
        """JSON-serialisable representation (:mod:`platoon_design._serial`); the fields of
        issue 21 are written only when they differ from their defaults."""
        d = _serial.to_dict(self)
        for name, default in _NEW_DEFAULTS.items():
            if d.get(name, default) == default:
                d.pop(name, None)
        return d

    @classmethod
    def from_dict(cls, data: dict) -> BatchResult:
        """Inverse of :meth:`to_dict`."""
        decode = {
            "counts": _serial.array(np.int64),
            "violations": _serial.array(np.int64),
            "attack_masks": _serial.array(bool),
            "trigger": trigger_from_dict,
        }
        return _serial.from_dict(cls, data, decode=decode)

    def __eq__(self, other) -> bool:
        if not isinstance(other, BatchResult):
            return NotImplemented
        return _json_equal(self.to_dict(), other.to_dict())

    __hash__ = None  # type: ignore[assignment]


def _json_equal(a, b) -> bool:
    """Equality of JSON-like structures where ``nan == nan``."""
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_json_equal(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_json_equal(x, y) for x, y in zip(a, b, strict=True))
    return a == b
