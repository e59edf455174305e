"""Episode certificates: the re-check against an independent reference, and forgeries refused.

The existing tests compare ``verify()`` with ``contraction``, both from the module's own
``recheck``. Here the contraction of every edge is computed independently (issue 12):

* ``σ = 0``: ``μ_e = λ_max(M_eᵀP_{q'}M_e, P_q)`` by scipy's generalized symmetric
  eigensolver, ``M_e = S^ℓ`` (``numpy.linalg.matrix_power``) or ``G``;
* ``σ > 0``: the lifted S-procedure matrix ``X(μ) = Φ_ℓᵀP_{q'}Φ_ℓ − μΦ_0ᵀP_qΦ_0 + Σ τ C``
  assembled here step by step from the certificate's maps (``δ_{k+1} = Mδ_k + E e_k``,
  ``e_k = √σ ê_k``, the rule ``σ‖q̂‖² ≥ ‖e‖²`` aggregated (modal) or per vehicle (full)):
  the reported ``μ_e`` must make it negative semidefinite — the certificate's claim itself.

Then forgeries: contractions at and past the stated margin (dwell ``1 − max μ > 10⁻⁹``,
average ``log ρ₁ + f₀T·max(0, log κ/ρ₁) < −10⁻⁹``, both formulas evaluated here) and a node
matrix moved so that the reference contraction exceeds 1 must make the certificate invalid.
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest
import scipy.linalg as sla

from platoon_design.attacks import AttackBudget
from platoon_design.errors import SolverInaccurateWarning
from platoon_design.tolerance import DwellTime, attack_tolerance
from platoon_design.tolerance.certificates import recheck

MARGIN = 1e-9  # stated by the module (EpisodeCertificate.valid)


@pytest.fixture(scope="module")
def certs(bd3):
    _, gd = bd3
    dwell = DwellTime(12, 88)
    out = {
        "dwell-sigma0": attack_tolerance(gd, attack=dwell, one_step=False).certificates,
        "dwell-sigma": attack_tolerance(gd, 1e-6, attack=dwell, one_step=False).certificates,
        "dwell-full-sigma": attack_tolerance(  # a small class: the full form is slower
            gd, 1e-6, attack=DwellTime(4, 20), method="full", one_step=False
        ).certificates,
    }
    with warnings.catch_warnings():  # a failed solve of a class not certified: noted, not ours
        warnings.simplefilter("ignore", SolverInaccurateWarning)
        out["average"] = attack_tolerance(  # a coarse bracket is enough here
            gd,
            attack=AttackBudget.paper_example1(),
            family="average",
            tol=0.05,
            max_levels=60,
            one_step=False,
        ).certificates
    for name, cs in out.items():
        assert cs and all(c.valid for c in cs), name
    return out


# ---------------------------------------------------------------------------- references
def ref_mu_sigma0(c) -> np.ndarray:
    mus = []
    for s, t, kind, length, _ in c.edges:
        M = c.G if kind == "G" else np.linalg.matrix_power(c.S, length)
        mus.append(sla.eigh(M.T @ c.P[t] @ M, c.P[s], eigvals_only=True)[-1])
    return np.array(mus)


def ref_sprocedure(c, k: int, mu: float) -> np.ndarray:
    """``X(μ)`` of edge ``k`` on ``z = (δ, ê_1, …, ê_ℓ)``, built step by step."""
    s, t, kind, length, _ = c.edges[k]
    M, E = (c.G, c.EG) if kind == "G" else (c.S, c.ES)
    d = c.S.shape[0]
    dim = d * (1 + length)
    sig = np.asarray(c.sigma, dtype=float)
    if c.method == "modal":
        groups = [np.arange(d)]
        root = np.full(d, math.sqrt(float(sig.max())))
    else:
        groups = [np.array([2 * i, 2 * i + 1]) for i in range(d // 2)]
        root = np.repeat(np.sqrt(np.broadcast_to(sig, (d // 2,))), 2)
    delta = np.eye(d, dim)  # δ_0 = Φ_0 z
    X = -mu * delta.T @ c.P[s] @ delta
    j = 0
    for step in range(length):
        ehat = np.zeros((d, dim))
        ehat[:, d * (step + 1) : d * (step + 2)] = np.eye(d)
        e = root[:, None] * ehat
        q = c.Q @ (delta + e)
        for g in groups:
            C = q[g].T @ q[g] - ehat[g].T @ ehat[g]
            X += max(float(c.multipliers[k, j]), 0.0) * C
            j += 1
        delta = M @ delta + E @ e
    X += delta.T @ c.P[t] @ delta
    return 0.5 * (X + X.T)


def ref_average_rate(c, mu) -> float:
    launch = np.array([e[4] for e in c.edges])
    rho1 = math.sqrt(float(np.max(mu[~launch])))
    kappa = math.sqrt(float(np.max(mu[launch])))
    return math.log(rho1) + c.launch_rate * max(0.0, math.log(kappa / rho1))


# ---------------------------------------------------------------------------- re-check
@pytest.mark.parametrize("key", ["dwell-sigma0", "average"])
def test_sigma0_contractions_equal_the_generalized_eigenvalues(certs, key):
    for c in certs[key]:
        ref = ref_mu_sigma0(c)
        np.testing.assert_allclose(c.contraction, ref, rtol=1e-8)
        np.testing.assert_allclose(recheck(c), ref, rtol=1e-8)
        if c.family == "dwell":
            assert 1 - ref.max() > MARGIN
        else:
            assert ref_average_rate(c, ref) < -MARGIN


@pytest.mark.parametrize("key", ["dwell-sigma", "dwell-full-sigma"])
def test_sigma_contractions_satisfy_the_reference_sprocedure(certs, key):
    for c in certs[key]:
        mus = recheck(c)
        np.testing.assert_allclose(mus, c.contraction, rtol=1e-10)
        assert 1 - mus.max() > MARGIN
        for k, mu in enumerate(mus):
            X = ref_sprocedure(c, k, mu)
            scale = max(1.0, float(np.abs(X).max()))
            assert np.linalg.eigvalsh(X)[-1] <= 1e-10 * scale, (key, k)
            # and μ_e is (near) the smallest such value: 1% less violates the reference
            assert np.linalg.eigvalsh(ref_sprocedure(c, k, 0.99 * mu))[-1] > 0, (key, k)


# ---------------------------------------------------------------------------- forgeries
def _with_max(mu: np.ndarray, top: float) -> np.ndarray:
    return mu * (top / mu.max())


@pytest.mark.parametrize("key", ["dwell-sigma0", "dwell-sigma"])
def test_dwell_validity_follows_the_stated_margin(certs, key):
    c = certs[key][0]
    ok = {1 - 1e-6: True, 1 - 1e-10: False, 1.0: False, 1 + 1e-6: False, 1.2: False, 1.45: False}
    for top, valid in ok.items():
        forged = dataclasses.replace(c, contraction=_with_max(c.contraction, top))
        assert forged.valid is valid, top


def test_average_validity_follows_the_stated_rate(certs):
    c = certs["average"][0]
    for target in (-1e-6, -2e-9, 1e-7, 0.01, 0.1, 0.3):
        # every μ times the same factor: ρ₁ and κ scale alike, the rate moves by its log/2
        mu = c.contraction * math.exp(2 * (target - ref_average_rate(c, c.contraction)))
        rate = ref_average_rate(c, mu)
        assert rate == pytest.approx(target, abs=1e-12)
        forged = dataclasses.replace(c, contraction=mu)
        assert forged.valid is (rate < -MARGIN), target


def _holds(c, mu) -> bool:
    """The module's stated conclusion, evaluated here from contractions ``mu``."""
    if c.family == "dwell":
        return 1 - float(np.max(mu)) > MARGIN
    return ref_average_rate(c, mu) < -MARGIN


@pytest.mark.parametrize(("key", "node"), [("dwell-sigma0", 1), ("dwell-sigma", 1), ("average", 0)])
def test_moved_node_matrix_is_refused(certs, key, node):
    c = certs[key][0]
    P = c.P.copy()
    P[node] = 1.5 * P[node]  # edges into the node grow by 1.5, out of it shrink
    forged = dataclasses.replace(c, P=P)
    mu = recheck(forged)
    forged = dataclasses.replace(forged, contraction=mu)
    if c.sigma == 0:
        mu = ref_mu_sigma0(forged)
        np.testing.assert_allclose(forged.contraction, mu, rtol=1e-8)
    assert not _holds(c, mu)  # the forgery is past the margin by the reference ...
    assert not forged.valid  # ... and refused


def test_indefinite_node_matrix_is_refused(certs):
    c = certs["dwell-sigma0"][0]
    P = c.P.copy()
    P[0] = -P[0]
    mu = recheck(dataclasses.replace(c, P=P))
    assert np.all(np.isinf(mu))
    assert not dataclasses.replace(c, P=P, contraction=mu).valid
