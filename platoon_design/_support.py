"""Which analyses support directed topologies and general vehicle models (issue 14).

One place for the typed "not supported yet, because …" errors raised at the entry points of
the analyses that still rely on a symmetric ``H`` or on the two-state double integrator.
"""

from __future__ import annotations

from .errors import NotSupportedError

#: Why each analysis needs an undirected topology / the paper's model, and what to use instead.
_REASONS = {
    "design_triggering": (
        "its S-procedure certificates are written for a symmetric H (extreme eigenvalues, "
        "the convexity lemma) and the two-state double integrator",
        "platoon_design.trigger_bound.static_trigger_bound (a small-gain static threshold "
        "for any topology and model)",
    ),
    "attack_tolerance": (
        "its episode certificates and worst-case searches use the symmetric H and the "
        "two-state double integrator",
        "the graph-weighted certificate of the design (GainDesign.weighting) with "
        "platoon_design.graph_certificates.closed_loop_certificate(..., gain_offset=g)",
    ),
    "mitigate": (
        "its bounds and topology search are for undirected topologies and Lemma 1's closed "
        "form of the paper's model",
        "platoon_design.stability.rank_topologies for a given list of candidates",
    ),
    "simulate_batch": (
        "the batched engine integrates the two states (p, v) of the double integrator",
        "platoon_design.simulation.general.simulate_general for one run",
    ),
}


def require_supported(what: str, topology=None, model=None) -> None:
    """Raise :class:`NotSupportedError` when ``what`` meets a directed topology or a model
    other than the paper's Euler double integrator (``None`` skips a check)."""
    reason, instead = _REASONS.get(what, ("it relies on the paper's setting", ""))
    hint = f"; use {instead}" if instead else ""
    if topology is not None and getattr(topology, "directed", False):
        raise NotSupportedError(
            f"{what} is not supported yet for a directed topology, because {reason}{hint}"
        )
    if model is not None and not getattr(model, "is_paper_model", True):
        raise NotSupportedError(
            f"{what} is not supported yet for the vehicle model {model!r}, because {reason}{hint}"
        )
