"""Results of the topology search: candidates, the ranked list, the trade-off front.

Conventions
-----------
* Candidates are ranked by ``λ_max`` (smaller first), ties (within ``1e-9``) by larger
  ``λ_min``, then by fewer links (:func:`rank_key`).
* Eigenvalues are those of ``H``, re-computed from the link set (:class:`TopologyCandidate`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

from .. import _frames, _serial
from ..robustness import Robustness
from ..robustness import robustness as _robustness
from ..topology import Topology
from .limits import BandwidthLimits

__all__ = [
    "ParetoFront",
    "SearchProgress",
    "TopologyCandidate",
    "TopologySearchResult",
]


def rank_key(c: TopologyCandidate):
    """Sort key of the ranking (see the module docstring)."""
    return (round(c.lambda_max, 9), -round(c.lambda_min, 9), c.num_links, c.topology.links)


@dataclass(frozen=True, eq=False)
class TopologyCandidate(_serial.Record):
    """One admissible topology with its extreme eigenvalues.

    Attributes
    ----------
    topology : Topology
    lambda_min, lambda_max : float
        Extreme eigenvalues of ``H``, re-computed from the link set: LAPACK ``eigh`` for
        ``N ≤ 400``, else bisection on banded Cholesky factorisations to a few ulps.
    robustness : Robustness
        r-robustness of the leader-and-followers graph (:mod:`platoon_design.robustness`),
        computed from the links on first use: exact for ``N + 1 ≤ 22`` or when the bounds
        meet (a tree: 1), else certified bounds with the reason.
    r_robustness : int or None
        ``robustness.value``.
    """

    topology: Topology
    lambda_min: float
    lambda_max: float

    @cached_property
    def robustness(self) -> Robustness:
        return _robustness(self.topology)

    @property
    def r_robustness(self) -> int | None:
        return self.robustness.value

    @property
    def links(self) -> tuple[tuple[int, int], ...]:
        return self.topology.links

    @property
    def num_links(self) -> int:
        return self.topology.num_links

    def __repr__(self) -> str:
        return (
            f"TopologyCandidate(lambda_max={self.lambda_max:.6g}, lambda_min={self.lambda_min:.6g}, "
            f"links={self.num_links}, pins={list(self.topology.pins)})"
        )


@dataclass(frozen=True)
class SearchProgress:
    """Snapshot passed to a ``progress`` callback (about once per second)."""

    phase: str
    nodes: int
    best_lambda_max: float
    lower_bound: float
    elapsed: float
    points: int | None = None


@dataclass(frozen=True, eq=False)
class TopologySearchResult(_serial.Record):
    """Result of :func:`search_topologies`.

    Attributes
    ----------
    candidates : tuple of TopologyCandidate
        Best first (see the ranking in the module docstring).
    lower_bound : float
        Certified lower bound on the optimal ``λ_max`` (the optimum itself, within ``1e-9``,
        when the exact search finished).
    bounds : dict
        Every bound computed (``structural``, ``sdp_relaxation`` (solver value, not a
        certificate), ``sdp_certified``, ``exhaustive``).
    method : str
        ``"exact"`` or ``"heuristic"``.
    nodes_explored : int
        Branch-and-bound nodes expanded (exact) or link sets evaluated (heuristic).
    proven_optimal : bool
        The first candidate is optimal (exact search finished, or gap zero).
    complete : bool
        The exact search finished: the list is exactly the ``top`` best topologies.
    num_candidate_links : int
        Size of the admissible link set; the search space has ``2**num_candidate_links``
        link sets.
    min_robustness : int or None
        The r-robustness every candidate was required to have (``search_topologies``).
    robustness_cost : float or None
        With ``min_robustness``: ``λ_max`` of the best candidate minus the optimal ``λ_max``
        without the constraint (``bounds["unconstrained"]``); ``0`` when the optimum is
        already robust enough.
    """

    n: int
    limits: BandwidthLimits
    lambda_min_floor: float | None
    candidates: tuple[TopologyCandidate, ...]
    lower_bound: float
    bounds: dict
    method: str
    nodes_explored: int
    proven_optimal: bool
    complete: bool
    num_candidate_links: int
    elapsed: float
    time_limit_reached: bool = False
    min_robustness: int | None = None
    robustness_cost: float | None = None

    # written only when set: a search without min_robustness writes the JSON it always did
    _codec_write = _serial.codec(omit_default=("min_robustness", "robustness_cost"))

    @property
    def best(self) -> TopologyCandidate:
        return self.candidates[0]

    @property
    def topology(self) -> Topology:
        return self.candidates[0].topology

    @property
    def lambda_max(self) -> float:
        return self.candidates[0].lambda_max

    @property
    def lambda_min(self) -> float:
        return self.candidates[0].lambda_min

    @property
    def gap(self) -> float:
        """``λ_max`` of the best candidate minus the certified lower bound (``≥`` the true gap)."""
        return max(0.0, self.lambda_max - self.lower_bound)

    @property
    def relative_gap(self) -> float:
        return self.gap / self.lambda_max

    def __repr__(self) -> str:
        return (
            f"TopologySearchResult(n={self.n}, method={self.method!r}, lambda_max={self.lambda_max:.6g}, "
            f"lower_bound={self.lower_bound:.6g}, gap={self.gap:.3g}, proven_optimal={self.proven_optimal}, "
            f"candidates={len(self.candidates)}, nodes={self.nodes_explored}, elapsed={self.elapsed:.3g}s)"
        )

    def to_frame(self):
        """The ranked candidates as a tidy table: one row per candidate, best first.

        Returns
        -------
        pandas.DataFrame
            Columns: ``rank`` (1 = best), ``lambda_max``, ``lambda_min``, ``num_links``,
            ``r_robustness`` (exact, or ``None`` beyond 22 nodes unless the bounds meet),
            ``r_robustness_lower`` (certified), ``gap`` (``λ_max`` minus the certified lower
            bound), ``pins`` and ``links`` (tuples). ``attrs`` holds ``n``, ``method``,
            ``lower_bound``, ``bounds``, ``proven_optimal``, ``complete``, ``nodes_explored``,
            ``elapsed``, ``time_limit_reached``, ``min_robustness`` and ``robustness_cost``.

        Raises
        ------
        MissingDependencyError
            pandas is not installed (an :class:`ImportError`).

        Examples
        --------
        >>> from platoon_design.mitigation import search_topologies
        >>> df = search_topologies(6, BandwidthLimits(3), top=3).to_frame()
        >>> list(df["rank"]), round(float(df.lambda_max[0]), 6), df.attrs["proven_optimal"]
        ([1, 2, 3], 2.618034, True)
        """
        return _frames.frame(
            "TopologySearchResult.to_frame",
            _candidate_columns(self.candidates, self.lower_bound),
            attrs={
                "n": self.n,
                "method": self.method,
                "lower_bound": self.lower_bound,
                "bounds": dict(self.bounds),
                "proven_optimal": self.proven_optimal,
                "complete": self.complete,
                "nodes_explored": self.nodes_explored,
                "elapsed": self.elapsed,
                "time_limit_reached": self.time_limit_reached,
                "min_robustness": self.min_robustness,
                "robustness_cost": self.robustness_cost,
            },
        )


@dataclass(frozen=True, eq=False)
class ParetoFront(_serial.Record):
    """Result of :func:`pareto_topologies`: non-dominated ``(λ_max, λ_min)`` topologies.

    ``points`` are sorted by increasing ``λ_max``; ``λ_min`` then increases strictly. With
    ``proven=True`` (exact search finished) no admissible topology has a larger ``λ_min``
    at the same or smaller ``λ_max`` than any point, up to ``1e-9``.
    """

    n: int
    limits: BandwidthLimits
    points: tuple[TopologyCandidate, ...]
    method: str
    proven: bool
    nodes_explored: int
    elapsed: float
    time_limit_reached: bool = False

    def __repr__(self) -> str:
        return (
            f"ParetoFront(n={self.n}, points={len(self.points)}, method={self.method!r}, "
            f"proven={self.proven}, elapsed={self.elapsed:.3g}s)"
        )

    def to_frame(self):
        """The front as a tidy table: one row per point, by increasing ``λ_max``.

        Columns as :meth:`TopologySearchResult.to_frame` without ``gap``; ``attrs`` holds
        ``n``, ``method``, ``proven``, ``nodes_explored``, ``elapsed``,
        ``time_limit_reached``.

        Raises
        ------
        MissingDependencyError
            pandas is not installed (an :class:`ImportError`).
        """
        cols = _candidate_columns(self.points, None)
        return _frames.frame(
            "ParetoFront.to_frame",
            cols,
            attrs={
                "n": self.n,
                "method": self.method,
                "proven": self.proven,
                "nodes_explored": self.nodes_explored,
                "elapsed": self.elapsed,
                "time_limit_reached": self.time_limit_reached,
            },
        )


def _candidate_columns(cands, lower_bound: float | None) -> dict:
    """Columns of the candidate tables (one entry per candidate)."""
    cols: dict = {
        "rank": list(range(1, len(cands) + 1)),
        "lambda_max": [c.lambda_max for c in cands],
        "lambda_min": [c.lambda_min for c in cands],
        "num_links": [c.num_links for c in cands],
        "r_robustness": [c.r_robustness for c in cands],
        "r_robustness_lower": [c.robustness.lower for c in cands],
    }
    if lower_bound is not None:
        cols["gap"] = [max(0.0, c.lambda_max - lower_bound) for c in cands]
    cols["pins"] = [tuple(c.topology.pins) for c in cands]
    cols["links"] = [tuple(c.links) for c in cands]
    return cols
