"""Issue 20.1: ``design_triggering`` on a long undirected platoon (BD(30), Euler and ZOH,
static rule, the full attack ``k_v → 3.25``, ``objective="max_sigma"``).

The graph-weighted S-procedure (one ``P`` for every vehicle, aggregated multipliers) is
numerically undecided there: its best margin at ``α = 0`` is within the solver's accuracy of
0 (Euler) or the solver's point fails the exact re-check (ZOH). Either is a limit of the
solver, never a proof that no certificate exists: a :class:`CertificateSearchError` (a
:class:`SolverError`) whose message and ``details["limit"]`` name it — while the exact
per-mode limit computed here, ``1 − max_j ρ(A − λ_j B K)²``, is positive, so a certificate
with one quadratic per mode does exist at ``σ = 0`` (what ``co_design`` returns there).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from platoon_design import GainAttack, PlatoonModel, Topology, design_gains
from platoon_design.errors import CertificateSearchError, SolverError
from platoon_design.triggering import design_triggering

FULL = GainAttack(attacked_kv=3.25)
MODELS = {"euler": PlatoonModel(0.2), "zoh": PlatoonModel.zoh_double_integrator(0.2)}
#: the two named solver limits of the search (search.py, certificates.py); which one Clarabel
#: reaches on BD30 depends on its version and BLAS (Euler: "numerically undecided" on the
#: machine of stop 28, "solver point fails the re-check" with clarabel 0.11.1 / numpy 2.4.6)
LIMITS = ("numerically undecided", "solver point fails the re-check")


@pytest.mark.parametrize("name", sorted(MODELS))
def test_bd30_static_max_sigma_names_the_solver_limit(name):
    model = MODELS[name]
    top = Topology.bidirectional(30)
    gd = design_gains(top, model)
    # a per-mode certificate exists (exact spectral radii, dense numpy)
    A, B, K = np.asarray(model.A), np.asarray(model.B), np.asarray(gd.K, float)
    lam = np.linalg.eigvalsh(np.asarray(top.H, float))
    rho = max(np.abs(np.linalg.eigvals(A - lj * B @ K)).max() for lj in lam)
    assert rho < 1.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(CertificateSearchError, match="no proof") as ei:
            design_triggering(gd, scheme="static", attack=FULL, tol=1e-2)
    assert isinstance(ei.value, SolverError)
    limit = ei.value.details["limit"]
    assert limit in LIMITS
    assert limit.split()[0] in str(ei.value) or "re-check" in str(ei.value)
