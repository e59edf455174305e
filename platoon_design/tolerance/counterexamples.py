r"""Reproducible counterexamples: schedules that break consensus, replayable in ``simulate``.

Counterexamples
---------------
A :class:`Counterexample` stores everything needed to replay it in
:func:`platoon_design.simulation.simulate`: the attack schedule as an
:class:`~platoon_design.attacks.AttackSequence` over whole periods, the attacked followers,
the gains, the topology, the trigger threshold and the initial state, together with the
predicted norms ``‖δ‖`` at the period boundaries (exact products of the full ``nN``
closed-loop maps for ``σ = 0``; the simulated values for ``σ > 0``). Any vehicle model of
``n`` states runs (:func:`~platoon_design.simulation.simulate` hands it to
:func:`~platoon_design.simulation.general.simulate_general`); a model whose ``A`` moves
position offsets (``A e₁ ≠ e₁``) is replayed with zero spacing, where the tracking error
``δ_i = x_i − x_0`` obeys the error dynamics exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .. import _serial
from ..attacks import AttackSequence
from ..model import PlatoonModel
from ..topology import Topology
from ._loops import full_maps, power

__all__ = ["Counterexample", "Replay"]


@dataclass(frozen=True)
class Word:
    """A periodic word of episodes and its period map's spectral radius (one block)."""

    episodes: tuple[tuple[int, int], ...]
    rho: float
    block: int

    @property
    def length(self) -> int:
        return int(sum(L + j for L, j in self.episodes))

    @property
    def growth_per_step(self) -> float:
        return math.log(self.rho) / self.length if self.rho > 0 else -math.inf


def period_norms(result, period: int) -> np.ndarray:
    """‖δ‖ of a :class:`~platoon_design.simulation.SimulationResult` every ``period`` steps."""
    d = np.asarray(result.tracking_errors)[::period]
    return np.linalg.norm(d.reshape(d.shape[0], -1), axis=1)


@dataclass(frozen=True, eq=False)
class Replay:
    """Outcome of replaying a counterexample in :func:`~platoon_design.simulation.simulate`.

    Attributes
    ----------
    simulated_norms, predicted_norms : ndarray
        ``‖δ‖`` at the period boundaries, from the simulator and as stored.
    max_rel_deviation : float
        ``max_k |sim_k − pred_k| / pred_k``.
    growth : float
        Simulated ``‖δ(end)‖ / ‖δ(0)‖``.
    rate : float
        Simulated per-period growth over the second half of the horizon (geometric mean).
    """

    simulated_norms: np.ndarray = field(repr=False)
    predicted_norms: np.ndarray = field(repr=False)
    max_rel_deviation: float
    growth: float
    rate: float

    def diverges(self, *, rtol: float = 1e-6) -> bool:
        """Same divergence as predicted: trajectories agree and the norm grew."""
        return bool(self.max_rel_deviation <= rtol and self.growth > 1.0 and self.rate > 1.0)


@dataclass(frozen=True, eq=False)
class Counterexample(_serial.Record):
    """A reproducible attack schedule that breaks consensus.

    Attributes
    ----------
    family : {"dwell", "average"}
    sequence : AttackSequence
        The schedule over ``periods`` whole periods (steps = ``periods · period``).
    word : tuple of (int, int)
        One period as episodes ``(attacked steps, safe steps)``.
    period, periods : int
    targets : tuple of int or None
        Attacked followers (``None``: all).
    attacked_kv : float
        ``k_v`` while attacked.
    K : ndarray, shape (m, n)
        The nominal gain (``1×2`` for the double integrators, ``1×3`` for the lag model).
    topology : Topology
    model : PlatoonModel
    sigma : float
        Static trigger threshold of the replay (``0``: :class:`PeriodicTrigger`).
    initial_state : ndarray, shape (N+1, n)
        Absolute states (``[p, v, …]``) of leader and followers.
    spacing : float
    spectral_radius : float
        ``ρ`` of the full ``nN`` one-period map for ``σ = 0`` (``> 1``: instability proof).
    block : int or None
        The mode in which the search found it (``None`` for the full form).
    eigenvalue : float
    predicted_norms : ndarray
        ``‖δ‖`` at period boundaries (exact products for ``σ = 0``, simulated for ``σ > 0``).
    kind : {"exact", "simulated"}
    within : dict
        The strongest class the schedule belongs to (``{"max_attack", "min_gap"}`` or an
        :class:`AttackBudget` as a dict).
    """

    family: str
    sequence: AttackSequence
    word: tuple[tuple[int, int], ...]
    period: int
    periods: int
    targets: tuple[int, ...] | None
    attacked_kv: float
    K: np.ndarray
    topology: Topology
    model: PlatoonModel
    sigma: float
    initial_state: np.ndarray = field(repr=False)
    spacing: float
    spectral_radius: float
    block: int | None
    eigenvalue: float
    predicted_norms: np.ndarray = field(repr=False)
    kind: str
    within: dict

    _codec_write = _serial.codec(nan_to_none=("eigenvalue",))

    @property
    def growth(self) -> float:
        """Predicted ``‖δ(end)‖ / ‖δ(0)‖``."""
        return float(self.predicted_norms[-1] / self.predicted_norms[0])

    @property
    def attacked_fraction(self) -> float:
        return sum(L for L, _ in self.word) / self.period

    def __repr__(self) -> str:
        tg = "all" if self.targets is None else list(self.targets)
        return (
            f"Counterexample({self.family}, word={list(self.word)}, period={self.period}, "
            f"periods={self.periods}, targets={tg}, attacked_kv={self.attacked_kv:.6g}, "
            f"sigma={self.sigma:.3g}, spectral_radius={self.spectral_radius:.6f}, "
            f"growth={self.growth:.3g}, kind={self.kind})"
        )

    def gain_attack(self):
        from ..attacks import GainAttack

        return GainAttack(attacked_kv=self.attacked_kv, targets=self.targets)

    def replay(self, *, steps: int | None = None) -> Replay:
        """Run the schedule in :func:`platoon_design.simulation.simulate` and compare.

        Parameters
        ----------
        steps : int, optional
            Shorter horizon (a multiple of the period); default the stored one.
        """
        from ..simulation import PeriodicTrigger, StaticTrigger

        total = self.sequence.steps if steps is None else int(steps)
        if total % self.period or total <= 0 or total > self.sequence.steps:
            raise ValueError(
                f"steps must be a positive multiple of the period {self.period} "
                f"up to {self.sequence.steps}, got {steps}"
            )
        trig = PeriodicTrigger() if self.sigma == 0 else StaticTrigger(self.sigma)
        sim = self.simulate_periods(total // self.period, trig)
        pred = self.predicted_norms[: sim.size]
        dev = float(np.max(np.abs(sim - pred) / pred))
        half = sim.size // 2
        k = sim.size - 1 - half
        rate = float((sim[-1] / sim[half]) ** (1.0 / k)) if k > 0 else math.nan
        return Replay(sim, pred, dev, float(sim[-1] / sim[0]), rate)

    def simulate_periods(self, periods: int, trigger) -> np.ndarray:
        """``‖δ‖`` at the period boundaries of ``periods`` repetitions of the word, simulated
        by :func:`~platoon_design.simulation.simulate` under ``trigger``."""
        from ..simulation import simulate

        mask = np.tile(self.sequence.mask[: self.period], periods)
        seq = AttackSequence.from_mask(mask, self.sequence.sampling_time)
        res = simulate(
            self.topology,
            self.K,
            trigger=trigger,
            attack=(seq, self.gain_attack()),
            steps=periods * self.period,
            initial_state=self.initial_state,
            spacing=self.spacing,
            model=self.model,
        )
        return period_norms(res, self.period)


def _word_mask(word) -> np.ndarray:
    parts = []
    for L, j in word:
        parts += [np.ones(L, dtype=bool), np.zeros(j, dtype=bool)]
    return np.concatenate(parts)


def period_map(topology, model, K, Kg, targets_mask, word) -> np.ndarray:
    """Full ``nN`` one-period map ``Π S^{j} G^{L}`` (episodes applied in order)."""
    S, _ = full_maps(topology, model, K, Kg, np.zeros(topology.n, dtype=bool))
    G, _ = full_maps(topology, model, K, Kg, targets_mask)
    d = S.shape[0]
    Phi = np.eye(d)
    for L, j in word:
        Phi = power(S[None], j)[0] @ power(G[None], L)[0] @ Phi
    return Phi


def _offsets(n: int, spacing: float, states: int = 2) -> np.ndarray:
    off = np.zeros((n, states))
    off[:, 0] = -spacing * np.arange(1, n + 1)
    return off


def dominant_initial_state(
    Phi: np.ndarray, n: int, spacing: float, *, scale: float = 10.0, states: int = 2
):
    """Leader at ``[0, 12, 0, …]``; tracking errors along the dominant eigenvector of ``Phi``
    (real part, largest entry ``scale``); ``states`` per vehicle."""
    w, V = np.linalg.eig(Phi)
    v = V[:, int(np.argmax(np.abs(w)))]
    v = np.real(v) if np.linalg.norm(np.real(v)) > 1e-8 else np.imag(v)
    v = scale * v / np.max(np.abs(v))
    x = np.zeros((n + 1, states))
    x[0, :2] = [0.0, 12.0]
    x[1:] = v.reshape(n, states) + x[0] + _offsets(n, spacing, states)
    return x


def make_counterexample(
    family: str,
    word: Word,
    *,
    topology: Topology,
    model: PlatoonModel,
    K,
    Kg,
    targets: tuple[int, ...] | None,
    eigenvalue: float,
    within: dict,
    initial_state=None,
    spacing: float = 20.0,
    growth_target: float = 1e2,
    max_steps: int = 20000,
) -> Counterexample:
    """Exact (``σ = 0``) counterexample from a diverging word: full-state prediction.

    A model with ``A e₁ ≠ e₁`` is run with zero spacing (module docstring).
    """
    n = topology.n
    nx, nu = model.n_states, model.n_inputs
    if not model.offsets_invariant:
        spacing = 0.0
    mask_t = np.ones(n, dtype=bool) if targets is None else np.isin(np.arange(1, n + 1), targets)
    K = np.asarray(K, dtype=float).reshape(nu, nx)
    Kg = np.asarray(Kg, dtype=float).reshape(nu, nx)
    Phi = period_map(topology, model, K, Kg, mask_t, word.episodes)
    rho = float(np.max(np.abs(np.linalg.eigvals(Phi))))
    x0 = (
        dominant_initial_state(Phi, n, spacing, states=nx)
        if initial_state is None
        else np.asarray(initial_state, dtype=float).reshape(n + 1, nx)
    )
    delta = (x0[1:] - x0[0] - _offsets(n, spacing, nx)).reshape(-1)
    period = word.length
    max_periods = max(1, max_steps // period)
    norms = [float(np.linalg.norm(delta))]
    v = delta
    while len(norms) - 1 < max_periods and norms[-1] < growth_target * norms[0]:
        v = Phi @ v
        norms.append(float(np.linalg.norm(v)))
    periods = len(norms) - 1
    pm = _word_mask(word.episodes)
    seq = AttackSequence.from_mask(np.tile(pm, periods), model.sampling_time)
    return Counterexample(
        family=family,
        sequence=seq,
        word=word.episodes,
        period=period,
        periods=periods,
        targets=targets,
        attacked_kv=float(Kg[0, 1]),
        K=K.copy(),
        topology=topology,
        model=model,
        sigma=0.0,
        initial_state=x0,
        spacing=float(spacing),
        spectral_radius=rho,
        block=word.block,
        eigenvalue=float(eigenvalue),
        predicted_norms=np.asarray(norms),
        kind="exact",
        within=dict(within),
    )
