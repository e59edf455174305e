r"""Simulation results and the metrics the paper reports.

Conventions
-----------
* Step ``t`` covers ``[tT, (t+1)T)``; ``states[t]`` is the state at time ``tT``
  (``t = 0..steps``); ``triggers[t, i]`` is ``True`` when follower ``i+1`` broadcast at step
  ``t`` (``t = 0..steps−1``). Column ``i`` of every per-follower array is follower ``i+1``.
* Trigger *counts* exclude ``t = 0``, where every vehicle makes its first broadcast; forced
  broadcasts at topology switches (6) are counted (they are broadcasts).
* Consensus index (the paper's ``E(t)``): ``E(t) = max_i |v_i(t) − v_0(t)|``.
  ``rule="first"``: the first time ``E(t) < tol`` (the paper's reading);
  ``rule="stays"``: the first time after which ``E`` stays below ``tol`` until the end of
  the horizon. ``nan`` when not reached.
* ``J`` index, by the paper's definition: ``J = (Σ_i Q_i)/(N t_c)`` with ``Q_i`` the broadcasts
  of vehicle ``i`` at steps ``1 ≤ t < t_c/T`` (those made "to achieve consensus") and ``t_c``
  the consensus time. The paper's printed values (3.23, 2.53) equal instead the average count
  over the whole horizon divided by ``t_c`` (``counts="horizon"``).
* ``V(t) = δ(t)ᵀ P δ(t)`` with ``P`` either ``2×2`` (meaning ``I_N ⊗ P``) or ``2N×2N`` (``δ``
  stacked vehicle by vehicle, ``[p_1, v_1, p_2, v_2, …]``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from .. import _frames, _serial
from .._checks import as_array, check_choice, check_real
from ..attacks import AttackSequence, GainAttack
from ..topology import Topology
from .fleet import Fleet
from .leader import LeaderProfile
from .triggers import TopologySwitch, trigger_from_dict

__all__ = [
    "SimulationResult",
    "consensus_times",
    "lyapunov_values",
]


def consensus_times(
    errors: np.ndarray, tol: float, sampling_time: float
) -> tuple[np.ndarray, np.ndarray]:
    """First and "stays below" consensus times for traces ``errors`` of shape ``(steps+1, ...)``.

    Parameters
    ----------
    errors : ndarray, shape (steps+1, ...)
        Non-negative error traces (e.g. ``max_i |v_i − v_0|``), time along axis 0.
    tol : float
        Consensus threshold.
    sampling_time : float
        ``T`` in seconds.

    Returns
    -------
    first, stays : ndarray
        Arrays of the trailing shape, in seconds (``nan`` where never reached): the first
        time below ``tol``, and the time from which the trace stays below ``tol``.

    Examples
    --------
    >>> e = np.array([[1.0, 1.0], [0.001, 0.5], [0.5, 0.001], [0.001, 0.0], [0.0, 0.0]])
    >>> consensus_times(e, 1e-2, 0.5)
    (array([0.5, 1. ]), array([1.5, 1. ]))
    """
    below = errors < tol
    n = errors.shape[0]
    any_below = below.any(axis=0)
    first = np.where(any_below, np.argmax(below, axis=0), -1).astype(float)
    # last index that is not below, +1
    last_bad = n - 1 - np.argmax(~below[::-1], axis=0)
    all_below = below.all(axis=0)
    stays = np.where(all_below, 0, last_bad + 1).astype(float)
    stays = np.where(below[-1], stays, np.nan)
    first[~any_below] = np.nan
    return first * sampling_time, stays * sampling_time


def lyapunov_values(delta: np.ndarray, P) -> np.ndarray:
    """``V = δᵀPδ`` along a trajectory.

    Parameters
    ----------
    delta : ndarray, shape (..., N, 2)
        Tracking errors.
    P : array_like or object with attribute ``P``
        ``2×2`` (meaning ``I ⊗ P``) or ``2N×2N`` Lyapunov matrix.

    Returns
    -------
    ndarray
        ``V`` with the leading shape of ``delta``.
    """
    P = getattr(P, "P", P)
    n = delta.shape[-2]
    P = as_array("P", P, symmetric=True)
    if P.shape == (2, 2):
        return np.einsum("...ia,ab,...ib->...", delta, P, delta)
    if P.shape == (2 * n, 2 * n):
        x = delta.reshape(*delta.shape[:-2], 2 * n)
        return np.einsum("...a,ab,...b->...", x, P, x)
    raise ValueError(f"P must have shape (2, 2) or ({2 * n}, {2 * n}), got {P.shape}")


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Everything one simulation produced (see the module docstring for conventions).

    Attributes
    ----------
    states : ndarray, shape (steps+1, N+1, 2)
        Absolute ``[p, v]``; row 0 is the leader.
    tracking_errors : ndarray, shape (steps+1, N, 2)
        ``δ_i = x_i − x_0 − d_i``.
    triggers : ndarray of bool, shape (steps, N)
        Broadcast instants (forced ones included).
    mu : ndarray, shape (steps+1, N) or None
        Dynamic thresholds ``μ_i(t)`` (dynamic rule only).
    attack_mask : ndarray of bool, shape (steps,)
        Attack sequence active at step ``t``.
    attacked : ndarray of bool, shape (steps, N)
        Follower attacked at ``t`` (active and targeted).
    affected : ndarray of bool, shape (steps, N)
        Follower's control uses the attacked gain at ``t`` (Ψ̃; equals ``attacked`` when
        ``control="every_step"``).
    delta_star : float
        Measured Δ* (s): the longest stretch by which an affected interval outlasts the
        attack interval it came from (0 with ``control="every_step"``).
    forced_steps : tuple of int
        Steps at which every vehicle was forced to broadcast (0 and switch steps).
    leader : LeaderProfile or None
        The leader's manoeuvre (``None``: constant speed).
    headway : float
        Time headway ``h`` of the spacing policy (s; 0: constant distance).
    feedforward : str
        The received acceleration added to the inputs (``"none"``, ``"predecessor"``,
        ``"leader"``).
    delay_steps : int
        Communication delay (steps) of the feed-forward and the leader's state.
    filtered : bool
        Ploeg's CACC input filter.
    vehicles : Fleet or None
        The per-vehicle models of a heterogeneous run (``None``: every vehicle the same).
    """

    states: np.ndarray = field(repr=False)
    tracking_errors: np.ndarray = field(repr=False)
    triggers: np.ndarray = field(repr=False)
    mu: np.ndarray | None = field(repr=False)
    attack_mask: np.ndarray = field(repr=False)
    attacked: np.ndarray = field(repr=False)
    affected: np.ndarray = field(repr=False)
    delta_star: float
    forced_steps: tuple[int, ...]
    topology: Topology = field(repr=False)
    switches: tuple[TopologySwitch, ...] = field(repr=False)
    K: np.ndarray = field(repr=False)
    kv_attacked: float = field(repr=False)
    trigger: object = field(repr=False)
    sequence: AttackSequence | None = field(repr=False)
    gain_attack: GainAttack | None = field(repr=False)
    steps: int = 0
    sampling_time: float = 0.2
    spacing: float = 20.0
    hold: str = "predictor"
    control: str = "every_step"
    leader: LeaderProfile | None = field(default=None, repr=False)
    headway: float = 0.0
    feedforward: str = "none"
    delay_steps: int = 0
    filtered: bool = False
    vehicles: Fleet | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        for name in (
            "states",
            "tracking_errors",
            "triggers",
            "mu",
            "attack_mask",
            "attacked",
            "affected",
            "K",
        ):
            a = getattr(self, name)
            if a is not None:
                a.setflags(write=False)
        fleet = self.vehicles
        if fleet is not None and (
            not isinstance(fleet, Fleet) or fleet.n != self.tracking_errors.shape[1]
        ):
            raise ValueError(
                f"vehicles must be a Fleet of the run's {self.tracking_errors.shape[1]} "
                f"followers, got {fleet!r}"
            )

    # ------------------------------------------------------------------ basic views
    @property
    def n(self) -> int:
        """Number of followers ``N``."""
        return self.tracking_errors.shape[1]

    @property
    def times(self) -> np.ndarray:
        """``tT`` for ``t = 0..steps`` (s)."""
        return np.arange(self.steps + 1) * self.sampling_time

    @property
    def velocity_errors(self) -> np.ndarray:
        """``v_i − v_0``, shape (steps+1, N)."""
        return self.tracking_errors[:, :, 1]

    @property
    def spacing_errors(self) -> np.ndarray:
        """``p_i − p_0 + i·d``, shape (steps+1, N)."""
        return self.tracking_errors[:, :, 0]

    @property
    def gaps(self) -> np.ndarray:
        """Gaps ``p_{i−1} − p_i`` between the vehicles' reference points, from the absolute
        positions, shape (steps+1, N) (column ``i`` the gap in front of follower ``i+1``;
        a :class:`~platoon_design.sumo.SumoResult` has SUMO's bumper-to-bumper gaps here)."""
        p = self.states[:, :, 0]
        return p[:, :-1] - p[:, 1:]

    @property
    def min_gap(self) -> float:
        """The smallest gap over the run and the platoon (m)."""
        return float(self.gaps.min())

    @property
    def policy_spacing_errors(self) -> np.ndarray:
        """Spacing errors of the policy, ``p_{i−1} − p_i − d − h v_i``, shape (steps+1, N)
        (with ``h = 0`` the errors of the constant-distance policy)."""
        p = self.states[:, :, 0]  # reference points (a subclass's gaps may be bumper gaps)
        gaps = p[:, :-1] - p[:, 1:]
        if self.headway == 0.0:
            return gaps - self.spacing
        return gaps - self.spacing - self.headway * self.states[:, 1:, 1]

    @property
    def consensus_error(self) -> np.ndarray:
        """``E(t) = max_i |v_i − v_0|``, shape (steps+1,)."""
        return np.abs(self.velocity_errors).max(axis=1)

    @property
    def counts(self) -> np.ndarray:
        """Broadcasts per follower over steps ``1..steps−1`` (``t = 0`` excluded)."""
        return self.triggers[1:].sum(axis=0)

    @property
    def average_count(self) -> float:
        """Mean of :attr:`counts` over the followers."""
        return float(self.counts.mean())

    @property
    def affected_any(self) -> np.ndarray:
        """Platoon-level affected mask: some follower uses the attacked gain at ``t``."""
        return self.affected.any(axis=1)

    # ------------------------------------------------------------------ metrics
    def consensus_time(self, tol: float = 1e-2, rule: str = "first") -> float:
        """Consensus time in seconds (``nan`` if not reached); see the module docstring.

        Examples
        --------
        >>> from platoon_design import Topology, design_gains
        >>> from platoon_design.simulation import simulate, PeriodicTrigger
        >>> topo = Topology.bidirectional(6)
        >>> gd = design_gains(topo, xi=0.98 ** 0.5)
        >>> res = simulate(topo, gd, trigger=PeriodicTrigger(), steps=800)
        >>> round(res.consensus_time(), 6), round(res.consensus_time(rule="stays"), 6)
        (109.6, 109.6)
        """
        tol = check_real("tol", tol, low=0.0, low_open=True)
        rule = check_choice("rule", rule, ("first", "stays"))
        first, stays = consensus_times(self.consensus_error, tol, self.sampling_time)
        return float(first if rule == "first" else stays)

    def counts_until(self, time: float) -> np.ndarray:
        """Broadcasts per follower at steps ``1 ≤ t < time/T``."""
        k = round(check_real("time", time, low=0.0) / self.sampling_time)
        return self.triggers[1 : max(k, 1)].sum(axis=0)

    def j_index(
        self, tol: float = 1e-2, rule: str = "first", *, counts: str = "until_consensus"
    ) -> float:
        """The paper's ``J = (Σ_i Q_i)/(N t_c)`` (``nan`` when consensus is not reached).

        ``counts="until_consensus"`` is the definition (``Q_i`` up to ``t_c``);
        ``counts="horizon"`` uses the counts over the whole run, which is the arithmetic that
        reproduces the paper's printed ``J`` values.
        """
        counts = check_choice("counts", counts, ("until_consensus", "horizon"))
        tc = self.consensus_time(tol, rule)
        if not math.isfinite(tc) or tc == 0.0:
            return math.nan
        Q = self.counts_until(tc) if counts == "until_consensus" else self.counts
        return float(Q.sum() / (self.n * tc))

    def lyapunov(self, P) -> np.ndarray:
        """``V(t) = δ(t)ᵀPδ(t)``, ``t = 0..steps``; ``P`` 2×2, 2N×2N or an object with ``.P``."""
        return lyapunov_values(self.tracking_errors, P)

    def summary(self) -> str:
        """A plain-text table of the metrics the paper reports."""
        c = self.counts
        head = "vehicle    " + " ".join(f"{i:>6d}" for i in range(1, self.n + 1)) + "   total"
        row = "broadcasts " + " ".join(f"{v:>6d}" for v in c) + f" {int(c.sum()):>7d}"
        if self.n > 12:
            head = f"vehicles 1..{self.n}"
            row = f"broadcasts total {int(c.sum())}, min {int(c.min())}, max {int(c.max())}"
        lines = [
            f"simulation: N={self.n}, steps={self.steps}, T={self.sampling_time} s, "
            f"trigger={self.trigger!r}, "
            f"hold={self.hold}, control={self.control}",
            head,
            row,
            f"average broadcasts per vehicle (t >= 1): {self.average_count:.1f} "
            f"of {self.steps - 1}",
            f"consensus time (max|v_i - v_0| < 1e-2): first {self.consensus_time():.1f} s, "
            f"stays {self.consensus_time(rule='stays'):.1f} s",
            f"J = sum Q_i/(N t_c): {self.j_index():.3f} (horizon counts / t_c: "
            f"{self.j_index(counts='horizon'):.3f})",
            f"attacked steps: {int(self.attack_mask.sum())}, "
            f"affected steps: {int(self.affected_any.sum())}, "
            f"Delta* = {self.delta_star:.2f} s",
            f"final max|delta|: {float(np.abs(self.tracking_errors[-1]).max()):.3e}",
        ]
        return "\n".join(lines)

    def __repr__(self) -> str:
        return (
            f"SimulationResult(N={self.n}, steps={self.steps}, trigger={self.trigger!r}, "
            f"hold={self.hold!r}, "
            f"control={self.control!r}, average_count={self.average_count:.1f}, "
            f"consensus_time={self.consensus_time():.4g}, delta_star={self.delta_star:.4g})"
        )

    # ------------------------------------------------------------------ plots
    def plot_attack(self, ax=None):
        """Attack sequence and affected intervals over time; returns the figure."""
        from .plots import plot_attack

        return plot_attack(self, ax=ax)

    def plot_velocity_errors(self, ax=None):
        """``v_i − v_0`` for every follower; returns the figure."""
        from .plots import plot_velocity_errors

        return plot_velocity_errors(self, ax=ax)

    def plot_spacing_errors(self, ax=None):
        """``p_i − p_0 + i·d`` for every follower; returns the figure."""
        from .plots import plot_spacing_errors

        return plot_spacing_errors(self, ax=ax)

    def plot_triggers(self, ax=None):
        """Raster of broadcast instants per follower; returns the figure."""
        from .plots import plot_triggers

        return plot_triggers(self, ax=ax)

    def plot_thresholds(self, ax=None):
        """Dynamic thresholds ``μ_i(t)`` (dynamic rule only); returns the figure."""
        from .plots import plot_thresholds

        return plot_thresholds(self, ax=ax)

    # ------------------------------------------------------------------ tables
    def to_frame(self):
        """The run as a tidy table: one row per time step and vehicle (leader included).

        Returns
        -------
        pandas.DataFrame
            ``(steps + 1)·(N + 1)`` rows ordered by ``step``, then ``vehicle`` (0 = leader).
            Columns: ``step``, ``time`` (s), ``vehicle``, ``position``, ``velocity``
            (absolute), ``spacing_error`` and ``velocity_error`` (``δ_i``; NaN for the
            leader), ``broadcast``, ``attacked``, ``affected`` (nullable booleans of step
            ``t``: ``<NA>`` for the leader and at ``t = steps``, which starts no step) and
            ``mu`` (dynamic rule, NaN otherwise). ``attrs`` holds ``sampling_time``,
            ``spacing``, ``steps``, ``hold``, ``control``, ``trigger``, ``K``,
            ``kv_attacked`` and ``delta_star``.

        Raises
        ------
        MissingDependencyError
            pandas is not installed (an :class:`ImportError`).

        Examples
        --------
        >>> from platoon_design import Topology, design_gains
        >>> from platoon_design.simulation import simulate, StaticTrigger
        >>> topo = Topology.bidirectional(6)
        >>> res = simulate(topo, design_gains(topo, xi=0.98 ** 0.5),
        ...                trigger=StaticTrigger(1e-3), steps=50)
        >>> df = res.to_frame()
        >>> df.shape, int(df.broadcast.sum()) == int(res.triggers.sum())
        ((357, 11), True)
        >>> bool((df[df.vehicle == 3].velocity_error.to_numpy() == res.velocity_errors[:, 2]).all())
        True
        """
        pd = _frames.import_pandas("SimulationResult.to_frame")
        steps, n = self.steps, self.n
        rows, V = steps + 1, n + 1
        follower = np.zeros((rows, V), dtype=bool)
        follower[:steps, 1:] = True  # where the per-step booleans are defined

        def per_vehicle(a, fill=np.nan):
            out = np.full((rows, V), fill, dtype=float)
            out[: a.shape[0], 1:] = a
            return out.ravel()

        def flags(a):
            values = np.zeros((rows, V), dtype=bool)
            values[:steps, 1:] = a
            return pd.arrays.BooleanArray(values.ravel(), ~follower.ravel())

        cols = {
            "step": np.repeat(np.arange(rows), V),
            "time": np.repeat(self.times, V),
            "vehicle": np.tile(np.arange(V), rows),
            "position": self.states[:, :, 0].ravel(),
            "velocity": self.states[:, :, 1].ravel(),
            "spacing_error": per_vehicle(self.spacing_errors),
            "velocity_error": per_vehicle(self.velocity_errors),
            "broadcast": flags(self.triggers),
            "attacked": flags(self.attacked),
            "affected": flags(self.affected),
            "mu": per_vehicle(self.mu) if self.mu is not None else np.full(rows * V, np.nan),
        }
        attrs = {
            "sampling_time": self.sampling_time,
            "spacing": self.spacing,
            "steps": steps,
            "hold": self.hold,
            "control": self.control,
            "trigger": repr(self.trigger),
            "K": self.K.ravel().tolist(),
            "kv_attacked": self.kv_attacked,
            "delta_star": self.delta_star,
        }
        return _frames.frame("SimulationResult.to_frame", cols, attrs=attrs)

    # ------------------------------------------------------------------ serialisation
    def to_dict(self) -> dict:
        """JSON-serialisable dictionary (:mod:`platoon_design._serial`); :meth:`from_dict`
        inverts it. A subclass writes the fields of this class here and adds its own."""
        d = _serial.to_dict(self)
        if type(self) is not SimulationResult:
            d = {k: d[k] for k in _FIELDS}
        for name, default in _NEW_DEFAULTS.items():  # the paper's runs keep their format
            if d.get(name, default) == default:
                d.pop(name, None)
        return d

    @classmethod
    def from_dict(cls, data: dict) -> SimulationResult:
        """Inverse of :meth:`to_dict`."""
        decode = {
            "triggers": _serial.array(bool),
            "attack_mask": _serial.array(bool),
            "attacked": _serial.array(bool),
            "affected": _serial.array(bool),
            "trigger": trigger_from_dict,
        }
        return _serial.from_dict(cls, data, decode=decode)

    def __eq__(self, other) -> bool:
        if not isinstance(other, SimulationResult):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]


#: Fields added by issue 21, written only when they differ from the default (so a run of the
#: paper's setting has the format it always had).
_NEW_DEFAULTS = {
    "leader": None,
    "headway": 0.0,
    "feedforward": "none",
    "delay_steps": 0,
    "filtered": False,
    "vehicles": None,
}

#: The fields :meth:`SimulationResult.to_dict` writes (also for subclasses).
_FIELDS = tuple(f.name for f in fields(SimulationResult) if f.init)
