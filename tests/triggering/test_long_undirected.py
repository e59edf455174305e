"""Issue 20.1: ``design_triggering`` on a long undirected platoon (BD(30), Euler and ZOH,
static rule, the full attack ``k_v → 3.25``, ``objective="max_sigma"``).

The graph-weighted S-procedure (one ``P`` for every vehicle, aggregated multipliers) is at the
limit of the solver at the edge of the largest-``σ`` search (``σ ≈ 1.2·10⁻¹¹``; gain ``P`` of
cond ``9·10⁴``): the decay LMI at ``α = 0`` comes back numerically undecided there (Euler) or
the solver's point fails the exact re-check (ZOH). That is a limit of the solver, never a
proof that no certificate exists, and it is not the answer either: the search lowers ``σ``
below the edge (``certificates._EDGE_BACKOFF``) and returns the first certificate that passes
its re-check, with a ``SolverInaccurateWarning`` and a ``solver_stats.status`` that say so.
Before this, the call raised ``CertificateSearchError`` for all three vehicle models.

Checked here independently: the S-procedure matrix rebuilt densely in original coordinates
(:func:`triggering_oracles.dense_sprocedure`, ``4N×4N``) with the returned ``P`` and
multipliers is negative semidefinite at the reported ``1 − α`` (nominal gain) and ``1 + γ``
(attacked gain), and the exact per-mode limit ``1 − max_j ρ(A − λ_j B K)²`` bounds ``α``.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import triggering_oracles as O

from platoon_design import GainAttack, PlatoonModel, Topology, design_gains
from platoon_design.errors import SolverInaccurateWarning
from platoon_design.triggering import design_triggering

FULL = GainAttack(attacked_kv=3.25)
MODELS = {"euler": PlatoonModel(0.2), "zoh": PlatoonModel.zoh_double_integrator(0.2)}


@pytest.mark.parametrize("name", sorted(MODELS))
def test_bd30_static_max_sigma_backs_off_from_the_solver_limit(name):
    model = MODELS[name]
    top = Topology.bidirectional(30)
    gd = design_gains(top, model)
    A, B, K = np.asarray(model.A), np.asarray(model.B), np.asarray(gd.K, float)
    H = np.asarray(top.H, float)
    lam = np.linalg.eigvalsh(H)
    rho = max(np.abs(np.linalg.eigvals(A - lj * B @ K)).max() for lj in lam)
    assert rho < 1.0
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        d = design_triggering(gd, scheme="static", attack=FULL, tol=1e-2)
    said = [str(w.message) for w in rec if issubclass(w.category, SolverInaccurateWarning)]
    assert any("largest-sigma search reached" in m for m in said), said
    status = d.solver_stats.status
    assert "sigma lowered from the search's edge" in status
    edge = float(status.split("edge ")[1].split(" to ")[0])
    assert 0.0 <= d.sigma < edge and d.sigma <= 1e-10
    # independent dense checks (4N x 4N, original coordinates)
    n = top.n
    Kv = O.gains_per_vehicle(K, None, None, n)
    Kva = O.gains_per_vehicle(K, FULL.attacked_gain(K), np.ones(n, bool), n)
    Md = O.dense_sprocedure(A, B, H, Kv, d.P, d.multipliers_decay, d.sigma, 1 - d.alpha)
    Mg = O.dense_sprocedure(A, B, H, Kva, d.P, d.multipliers_growth, d.sigma, 1 + d.gamma)
    assert O.max_eig_equilibrated(Md) < 1e-9
    assert O.max_eig_equilibrated(Mg) < 1e-9
    assert 0 < d.alpha <= 1 - rho**2 + 1e-12
    # and the decay check bites: a rate 10 % beyond the reported one is refused
    Mbad = O.dense_sprocedure(A, B, H, Kv, d.P, d.multipliers_decay, d.sigma, 1 - 1.1 * d.alpha)
    assert O.max_eig_equilibrated(Mbad) > 0


def test_failed_sigma_search_falls_back_to_a_checked_sigma0_certificate(monkeypatch):
    """When the σ search's own answer is untrusted (solver failures behind "no σ ≥ 10⁻¹⁴"),
    the σ = 0 certificate is returned, re-checked, with a warning that names the failure
    (measured: BD, N = 1000, Euler and ZOH, static rule); when σ = 0 fails too, the search's
    error is raised, never a result."""
    from platoon_design.errors import SolverError
    from platoon_design.triggering import search as search_mod

    gd = design_gains(Topology.bidirectional(6), MODELS["euler"])
    ref = design_triggering(gd, scheme="static", sigma=0.0, attack=FULL)

    def failed(self):
        raise SolverError("injected: 3 solver failure(s) while establishing that no sigma")

    monkeypatch.setattr(search_mod._Search, "max_sigma_free", failed)
    with pytest.warns(SolverInaccurateWarning, match="largest-sigma search failed"):
        d = design_triggering(gd, scheme="static", attack=FULL)
    assert d.sigma == 0.0 and "sigma = 0" in d.solver_stats.status
    assert d.alpha == pytest.approx(ref.alpha, rel=1e-6)
    A, B, K = np.asarray(gd.model.A), np.asarray(gd.model.B), np.asarray(gd.K, float)
    H, n = np.asarray(gd.topology.H, float), gd.topology.n
    Kv = O.gains_per_vehicle(K, None, None, n)
    Md = O.dense_sprocedure(A, B, H, Kv, d.P, d.multipliers_decay, 0.0, 1 - d.alpha)
    assert O.max_eig_equilibrated(Md) < 1e-9

    def no_alpha(self, sigma):
        raise SolverError("injected: the decay LMI could not be solved")

    monkeypatch.setattr(search_mod._Search, "max_alpha", no_alpha)
    with pytest.raises(SolverError, match="no sigma"):
        design_triggering(gd, scheme="static", attack=FULL)


def test_edge_backoff_is_bounded_and_raises_the_edge_error(monkeypatch):
    """Every level below the edge failing: the error at the edge is raised (not a later one)."""
    from platoon_design.errors import CertificateSearchError
    from platoon_design.triggering import search as search_mod

    gd = design_gains(Topology.bidirectional(6), MODELS["euler"])
    seen = []

    def undecided(self, sigma):
        seen.append(sigma)
        raise CertificateSearchError(f"injected undecided at {sigma:.3g}", condition="x")

    monkeypatch.setattr(search_mod._Search, "max_alpha", undecided)
    with pytest.raises(CertificateSearchError, match="injected undecided") as ei:
        design_triggering(gd, scheme="static", attack=FULL, tol=1e-2)
    assert f"{seen[0]:.3g}" in str(ei.value)
    assert len(seen) == 5 and seen[-1] == 0.0 and seen[0] > seen[1] > seen[2] > seen[3] > 0
