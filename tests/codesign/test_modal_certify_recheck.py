"""``certify_modal``'s own numpy re-check refuses a solution that claims too much (issue 12).

After the SDP returns, :func:`~platoon_design.triggering.modal.certify_modal` re-checks the
mode blocks at ``1 − α`` and ``1 + γ`` with numpy before it builds a certificate. Here the
solver's answer is forged on its way to that re-check (the rates handed to it are changed;
``P`` and the multipliers are the solver's own), and the re-check must raise. The rates are
past the truth by independent references:

* ``σ = 0``: the exact decay of the returned mode matrices, ``α* = 1 − max_j
  λ_max(A_jᵀP_jA_j, P_j)`` with ``A_j = A − λ_jBK`` (scipy generalized eigenvalues);
* any ``σ``: ``1 + γ ≥ ρ(A − λ_jBK_g)²`` for every quadratic certificate (the growth of
  ``V`` bounds the spectral radius of each attacked mode, numpy ``eigvals``), so a forged
  ``γ`` below ``max_j ρ_j² − 1`` is impossible for any ``P``.
"""

from __future__ import annotations

import sys

import numpy as np
import pytest
import scipy.linalg as sla

from platoon_design import GainAttack, InfeasibleDesignError, Topology, design_gains
from platoon_design.triggering.modal import certify_modal

#: The module that defines certify_modal, its solution pipeline and the re-check ``_finish``.
CERTIFY = sys.modules[certify_modal.__module__]


@pytest.fixture(scope="module")
def paper():
    return design_gains(Topology.bidirectional(6), xi=0.98**0.5)


def _mode_maps(gd, K):
    A, B = gd.model.A, gd.model.B
    K = np.asarray(K, dtype=float).reshape(1, 2)
    lam = np.sort(np.linalg.eigvalsh(np.asarray(gd.topology.H, dtype=float)))
    return [A - x * B @ K for x in lam]


def exact_decay(gd, P_modes) -> float:
    maps = _mode_maps(gd, gd.K)
    return 1.0 - max(
        float(sla.eigh(M.T @ P @ M, P, eigvals_only=True)[-1])
        for M, P in zip(maps, P_modes, strict=True)
    )


def least_growth(gd, attack) -> float:
    maps = _mode_maps(gd, attack.attacked_gain(gd.K))
    return max(float(np.max(np.abs(np.linalg.eigvals(M)))) ** 2 for M in maps) - 1.0


def _forge(monkeypatch, alpha=None, gamma=None):
    """Hand the re-check other rates than the solver's (``P``, multipliers unchanged)."""
    real = CERTIFY._finish

    def forged(topology, blocks, sigma, sol, alpha_c, gamma_c, *rest):
        a = alpha_c if alpha is None else alpha(alpha_c)
        g = gamma_c if gamma is None else gamma(gamma_c)
        return real(topology, blocks, sigma, sol, a, g, *rest)

    monkeypatch.setattr(CERTIFY, "_finish", forged)


def test_genuine_sigma0_certificate_claims_no_more_than_its_matrices(paper):
    c = certify_modal(paper.topology, paper, sigma=0.0)
    assert 0 < c.alpha <= exact_decay(paper, c.P_modes) + 1e-12
    assert c.margins["decay_lmi_max_eig"] < 0


@pytest.mark.parametrize("factor", [1 + 1e-3, 1.5])
def test_forged_decay_is_refused_by_the_internal_recheck(paper, monkeypatch, factor):
    c = certify_modal(paper.topology, paper, sigma=0.0)
    a_star = exact_decay(paper, c.P_modes)
    # the solve is deterministic: the forged run returns the same matrices
    _forge(monkeypatch, alpha=lambda a: a_star * factor)
    with pytest.raises(InfeasibleDesignError, match="re-check"):
        certify_modal(paper.topology, paper, sigma=0.0)


def test_forged_decay_half_is_refused_with_a_trigger(paper, monkeypatch):
    _forge(monkeypatch, alpha=lambda a: 0.5)
    with pytest.raises(InfeasibleDesignError, match="re-check"):
        certify_modal(paper.topology, paper, sigma=1e-4)


@pytest.mark.parametrize("sigma", [0.0, 1e-4])
def test_forged_growth_below_the_spectral_limit_is_refused(paper, monkeypatch, sigma):
    att = GainAttack()
    c = certify_modal(paper.topology, paper, sigma=sigma, attack=att)
    g_min = least_growth(paper, att)
    assert g_min > 0 and c.gamma >= g_min - 1e-12  # the genuine one respects the limit
    _forge(monkeypatch, gamma=lambda g: 0.9 * g_min)
    with pytest.raises(InfeasibleDesignError, match="re-check"):
        certify_modal(paper.topology, paper, sigma=sigma, attack=att)


@pytest.mark.parametrize("forge", ["decay", "growth"])
def test_the_block_recheck_alone_refuses_a_forged_rate(paper, monkeypatch, forge):
    """The numpy re-check of the transformed blocks must hold on its own: with the second
    re-check (original coordinates) switched off, a forged rate is still refused (a mutant
    that weakens the block re-check passed the suite while the second one caught it)."""
    att = GainAttack()
    c = certify_modal(paper.topology, paper, sigma=1e-4, attack=att)
    monkeypatch.setattr(CERTIFY, "_recheck_original", lambda *a, **k: None)
    if forge == "decay":
        a_star = exact_decay(paper, c.P_modes)
        _forge(monkeypatch, alpha=lambda a: a_star * 1.5)
    else:
        _forge(monkeypatch, gamma=lambda g: 0.6 * g)  # a weakened check (1 + 2γ) passes it
    with pytest.raises(InfeasibleDesignError, match="re-check"):
        certify_modal(paper.topology, paper, sigma=1e-4, attack=att)
