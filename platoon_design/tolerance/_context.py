r"""What both families of the bracket share: the closed loop of a query, solver bookkeeping,
and turning a worst-case word into a reproducible counterexample.

A :class:`Query` is built once by :func:`~platoon_design.tolerance.attack_tolerance` from the
parsed inputs; :mod:`~platoon_design.tolerance.dwell` and
:mod:`~platoon_design.tolerance.average` read it and append their notes, timings and
counterexamples to it.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..attacks import AttackSequence, GainAttack
from ..errors import NotSupportedError, ResourceLimitError, SolverError, SolverInaccurateWarning
from ..gains.synthesis import GainDesign
from ..lmi import SolverStats
from ._loops import Loops, attacked_gain, full_loops, gain_matrix, modal_loops
from .certificates import any_sigma
from .options import ToleranceOptions
from .search import Counterexample, Word, make_counterexample

__all__: list[str] = []


def loops_for(gd: GainDesign, ga: GainAttack, method: str, sigma, full_max: int):
    """Closed-loop maps of the query: ``(loops, method, K_g, σ)`` (σ aggregated if modal)."""
    n = gd.topology.n
    mask = ga.target_mask(n)
    Kg = attacked_gain(gain_matrix(gd.K, gd.model), ga)
    directed = bool(gd.topology.directed)
    if method == "auto":  # a directed H has no orthonormal eigenbasis: the full form
        method = "modal" if mask.all() and not directed else "full"
    if method == "modal" and directed:
        raise NotSupportedError(
            "method: the modal form decouples in the orthonormal eigenbasis of a symmetric H; "
            "a directed topology takes method='full' (node matrices on the whole nN-state "
            "error system, valid for any H)"
        )
    if method == "modal" and not mask.all():
        raise ValueError(
            "method='modal' needs every follower attacked (GainAttack targets=None): an "
            "attack on a subset does not decouple in the eigenbasis of H; use method='full'"
        )
    if method == "full" and n > full_max:
        raise ResourceLimitError(
            f"method='full' builds nN x nN node matrices (n = {gd.model.n_states} states per "
            f"vehicle); N = {n} exceeds FULL_MAX = {full_max}"
        )
    if method == "modal" and isinstance(sigma, np.ndarray):
        sigma = float(np.max(sigma))  # the aggregated rule with the largest threshold
    loops = (
        modal_loops(gd.topology, gd.model, gd.K, Kg)
        if method == "modal"
        else full_loops(gd.topology, gd.model, gd.K, Kg, mask)
    )
    return loops, method, Kg, sigma


@dataclass
class Stats:
    """Solves and seconds summed over the SDPs of one query; the last solver status."""

    solves: int = 0
    seconds: float = 0.0
    status: str = "none"
    failures: list = field(default_factory=list)

    def add(self, sdp) -> None:
        self.solves += sdp.solves
        self.seconds += sdp.seconds
        self.status = getattr(sdp, "last_status", self.status)
        self.failures += getattr(sdp, "failures", [])

    def check_failures(self, solver: str, notes: list) -> None:
        """Act on the solves that failed (the bounds went on without them).

        Every solve failed: raise :class:`SolverError` (nothing was learnt from the solver).
        Some failed: :class:`SolverInaccurateWarning` and a note; those classes count as
        *not certified* (no certificate was found), which only lowers the certified end
        (a lower bound; no failure is read as infeasibility or as a counterexample).
        """
        if not self.failures:
            return
        first = self.failures[0]
        if len(self.failures) >= self.solves:
            raise SolverError(f"every solve failed ({len(self.failures)}); first: {first}")
        msg = (
            f"{solver} failed on {len(self.failures)} of {self.solves} certificate solves "
            f"(first: {first}); those classes count as not certified, so the certified end "
            "is what the successful solves show"
        )
        warnings.warn(msg, SolverInaccurateWarning, stacklevel=3)
        notes.append(msg)

    def solver_stats(self, solver: str) -> SolverStats:
        return SolverStats(
            solver=solver, status=self.status, num_solves=self.solves, solve_time=self.seconds
        )


#: Kept under its former name for the benchmark.
_Stats = Stats


def groups(loops: Loops, sigma) -> list[list[int]]:
    """Blocks solved together: independent for ``σ = 0``, jointly (shared τ) otherwise."""
    order = list(range(loops.blocks))[::-1]  # largest eigenvalue first: usually the hardest
    if loops.modal and any_sigma(sigma):
        return [order]
    return [[b] for b in order]


@dataclass
class Query:
    """Parsed inputs of one :func:`attack_tolerance` call and what the bounds collect."""

    gd: GainDesign
    loops: Loops
    method: str
    Kg: np.ndarray
    targets: tuple[int, ...] | None
    sigma: float | np.ndarray
    solver: str
    options: ToleranceOptions
    lift: int
    segment: int
    episodes: int
    beam: int
    extra_gap: int
    max_gap: int
    max_levels: int
    tol: float
    initial_state: np.ndarray | None
    growth: float
    max_steps: int
    stats: Stats = field(default_factory=Stats)
    timings: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)
    counterexamples: list = field(default_factory=list)

    @property
    def triggered(self) -> bool:
        return any_sigma(self.sigma)

    @property
    def T(self) -> float:
        return self.gd.model.sampling_time

    def eigenvalue(self, word: Word) -> float:
        return float(self.loops.lambdas[word.block]) if self.loops.modal else math.nan

    def exact(self, family: str, word: Word, within: dict) -> Counterexample:
        """The ``σ = 0`` counterexample of ``word`` (exact period-map prediction)."""
        gd = self.gd
        return make_counterexample(
            family,
            word,
            topology=gd.topology,
            model=gd.model,
            K=gd.K,
            Kg=self.Kg,
            targets=self.targets,
            eigenvalue=self.eigenvalue(word),
            within=within,
            initial_state=self.initial_state,
            growth_target=self.growth,
            max_steps=self.max_steps,
        )

    def realise(self, family: str, word: Word, within: dict) -> Counterexample | None:
        """Exact counterexample for ``σ = 0``; for ``σ > 0`` the simulated one (or ``None``)."""
        if not self.triggered:
            return self.exact(family, word, within)
        return simulated_counterexample(self, family, word, within)


def simulated_counterexample(q: Query, family: str, word: Word, within: dict):
    """Replay a σ = 0 worst-case word under the static trigger; keep it if it grows."""
    from ..simulation import StaticTrigger

    if q.gd.model.n_inputs > 1:  # simulate refuses a gain attack on several inputs
        note = (
            "sigma > 0 with a multi-input model: no simulated counterexample (the simulator "
            "defines the gain attack for one input only); the falsified end is left open"
        )
        if note not in q.notes:
            q.notes.append(note)
        return None
    growth = q.growth
    exact = q.exact(family, word, within)
    periods = max(1, q.max_steps // exact.period) if exact.growth < growth else exact.periods
    norms = exact.simulate_periods(periods, StaticTrigger(q.sigma))
    if not np.all(np.isfinite(norms)) or norms[-1] < growth * norms[0]:
        return None
    k = int(np.argmax(norms >= growth * norms[0]))
    mask = np.tile(exact.sequence.mask[: exact.period], k)
    return dataclasses.replace(
        exact,
        sequence=AttackSequence.from_mask(mask, q.T),
        periods=k,
        sigma=float(q.sigma),
        predicted_norms=norms[: k + 1],
        kind="simulated",
    )
