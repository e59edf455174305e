"""Mitigation by topology switching (Section V of the paper, made exact).

When an attack is not bounded in duration or frequency, the defence is to switch to a
topology whose ``λ_max(H)`` is small enough for the attacked gain to satisfy Lemma 1. This
subpackage finds the best such topology under bandwidth limits and proves it is best:

* :mod:`.limits` — :class:`BandwidthLimits` (range, degree caps, fan-out, link count,
  forbidden and required links);
* :mod:`.bounds` — closed forms and the structural eigenvalue lower bound (tight for ``k``
  balanced pinned paths);
* :mod:`.relaxation` — the SDP relaxation over link weights with a dual certificate, and
  Lagrangian bounds from any dual matrix;
* :mod:`.search` — :func:`search_topologies` (branch and bound of :mod:`._branch_bound` /
  structured constructions plus local search of :mod:`._heuristics`) with
  its results in :mod:`.results`; :mod:`.pareto` — :func:`pareto_topologies` (the
  ``λ_min``–``λ_max`` front);
* :mod:`.mitigate` — :func:`mitigate`: Lemma 1's target → the topology to switch to.
"""

from .bounds import (
    multi_path_lambda_max,
    pinned_path_lambda_max,
    pinned_path_lambda_min,
    simple_path_bound,
    structural_lower_bound,
)
from .limits import BandwidthLimits
from .mitigate import MitigationResult, certificate_interval, lemma1_lambda_max_target, mitigate
from .pareto import pareto_topologies
from .relaxation import RelaxationBound, lagrangian_bound, sdp_relaxation
from .search import (
    ParetoFront,
    SearchProgress,
    TopologyCandidate,
    TopologySearchResult,
    multi_path,
    search_topologies,
)

__all__ = [
    "BandwidthLimits",
    "MitigationResult",
    "ParetoFront",
    "RelaxationBound",
    "SearchProgress",
    "TopologyCandidate",
    "TopologySearchResult",
    "certificate_interval",
    "lagrangian_bound",
    "lemma1_lambda_max_target",
    "mitigate",
    "multi_path",
    "multi_path_lambda_max",
    "pareto_topologies",
    "pinned_path_lambda_max",
    "pinned_path_lambda_min",
    "sdp_relaxation",
    "search_topologies",
    "simple_path_bound",
    "structural_lower_bound",
]
