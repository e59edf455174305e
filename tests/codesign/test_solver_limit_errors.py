"""Issue 20.1: a solver limit never reads as "no design exists" in :func:`co_design`.

Each failing candidate of the modal certification is classified: a proof (the closed form
``σ·‖G_λ‖² < 1`` fails, the closed-form decay limit is at most the required decay, or a
required budget is not met) or a numerical limit (the decay LMI does not certify a rate its
closed form admits, the joint LMI gives no finite growth, a re-check fails). Only when every
candidate failed by proof is the answer a plain :class:`InfeasibleDesignError`; otherwise the
pairs that stopped at a numerical limit are certified at ``σ = min_sigma`` itself, and when
that fails too the answer is a :class:`CertificateSearchError` (a :class:`SolverError`) that
names the limits and counts the candidates.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import scipy.linalg as sla

from platoon_design import GainAttack, PlatoonModel, Topology, co_design, design_gains
from platoon_design.codesign import search as cs
from platoon_design.errors import CertificateSearchError, InfeasibleDesignError, SolverError

FULL = GainAttack(attacked_kv=3.25)
K_SMALL = np.array([[0.267, 1.369]])
GROWTH = "growth certificate (attacked steps)"
CLOSED_FORM = "trigger threshold sigma (modal decay certificate)"


def _raiser(condition):
    def fail(*args, **kwargs):
        raise InfeasibleDesignError(f"forced failure ({condition})", condition=condition)

    return fail


def _gen_max(M, W):
    """``λ_max(M, W)`` (dense scipy, symmetric parts)."""
    return float(sla.eigh(0.5 * (M + M.T), 0.5 * (W + W.T), eigvals_only=True)[-1])


def _independent_check(d, top, model, attacked_kv):
    """The returned σ = 0 certificate, per mode and on the dense closed loop (numpy/scipy)."""
    A, B = np.asarray(model.A), np.asarray(model.B)
    K = np.asarray(d.K, float)
    Kg = K.copy()
    Kg[0, 1] = attacked_kv
    H = np.asarray(top.H, float)
    lam, U = np.linalg.eigh(H)
    Pm = np.asarray(d.certificate.P_modes, float)
    n, nx = lam.size, A.shape[0]
    phases = ((K, 1.0 - d.alpha), (Kg, 1.0 + d.gamma))
    worst = []
    for j, lj in enumerate(lam):
        assert np.linalg.eigvalsh(Pm[j])[0] > 0
        for Kx, rate in phases:
            J = A - lj * B @ Kx
            worst.append(_gen_max(J.T @ Pm[j] @ J, Pm[j]) / rate)
    UI = np.kron(U, np.eye(nx))
    P = UI @ sla.block_diag(*Pm) @ UI.T
    for Kx, rate in phases:
        J = np.kron(np.eye(n), A) - np.kron(H, B @ Kx)
        worst.append(_gen_max(J.T @ P @ J, P) / rate)
    return max(worst)


def test_bd30_zoh_full_attack_certifies_sigma_above_zero_with_an_independent_check():
    """The acceptance matrix's cell (BD(30) × ZOH, full attack, max_sigma with the design
    gain): it raised "no screened design certifies", then (the σ = 0 fall-back) certified
    σ = 0 only, because the joint growth LMI in the ``τ_d = 1`` margin form gave up at every
    σ > 0; the free-multiplier form certifies σ > 0. Confirmed densely (the S-lemma bound of
    ``test_modal_soundness`` at the certificate's own multipliers) and per mode at σ = 0."""
    from test_modal_soundness import ratio_bound

    model = PlatoonModel.zoh_double_integrator(0.2)
    top = Topology.bidirectional(30)
    gd = design_gains(top, model)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        d = co_design(
            top, model=model, attack=FULL, objective="max_sigma", gain=gd.K, candidates=1,
            steps=40,
        )  # fmt: skip
    assert d.sigma > 0 and "sigma_fallback" not in d.search
    assert d.alpha > 0 and d.gamma is not None
    c = d.certificate
    assert c.Kg[0, 1] == 3.25 and c.Kg[0, 0] == d.K[0, 0]
    H = np.asarray(top.H, dtype=float)
    assert ratio_bound(H, model, c.K, c.P, c.sigma, c.tau_decay) <= 1.0 - d.alpha
    assert ratio_bound(H, model, c.Kg, c.P, c.sigma, c.tau_growth) <= 1.0 + d.gamma
    # below the exact per-mode limit 1 - max_j rho(A - lambda_j B K)^2 of any sigma
    A, B = np.asarray(model.A), np.asarray(model.B)
    rho = max(
        np.abs(np.linalg.eigvals(A - lj * B @ np.asarray(d.K))).max()
        for lj in np.linalg.eigvalsh(H)
    )
    assert d.alpha <= 1.0 - rho**2


def test_every_candidate_failing_by_proof_is_infeasible(monkeypatch):
    """The closed form's own failure is a proof: a plain InfeasibleDesignError, no SolverError."""
    monkeypatch.setattr(cs, "largest_sigma_modal", _raiser(CLOSED_FORM))
    with pytest.raises(InfeasibleDesignError, match="no screened design certifies") as ei:
        co_design(
            Topology.bidirectional(3), attack=None, objective="max_sigma", gain=K_SMALL, steps=20
        )
    assert not isinstance(ei.value, SolverError)


@pytest.mark.parametrize(
    ("condition", "limit"),
    [
        (GROWTH, "growth LMI"),
        ("required decay", "decay LMI"),
        ("certificate re-check", "decay LMI"),
    ],
)
def test_a_numerical_limit_is_a_certificate_search_error(monkeypatch, condition, limit):
    """Two candidates stop where their closed form admits a design (decay limit > 0) and the
    σ = 0 certificate fails too (forced): CertificateSearchError naming the limit, 2 of 2."""
    monkeypatch.setattr(cs, "largest_sigma_modal", _raiser(condition))
    monkeypatch.setattr(cs, "certify_modal", _raiser(condition))
    gains = np.array([[0.267, 1.369], [0.2, 1.2]])
    with pytest.raises(CertificateSearchError) as ei:
        co_design(
            Topology.bidirectional(3), attack=FULL, objective="max_sigma", gain=gains, steps=20
        )
    msg = str(ei.value)
    assert "2 of the 2 candidates failed at a numerical limit" in msg
    assert limit in msg and "no proof" in msg
    assert sum(ei.value.details["limits"].values()) == 2
    assert isinstance(ei.value, SolverError)


def test_a_mixed_pool_is_not_a_proof(monkeypatch):
    """One candidate fails by proof, one at a numerical limit: not a proof either."""
    calls = []

    def fail(*args, **kwargs):
        calls.append(1)
        cond = CLOSED_FORM if len(calls) == 1 else GROWTH
        raise InfeasibleDesignError("forced", condition=cond)

    monkeypatch.setattr(cs, "largest_sigma_modal", fail)
    monkeypatch.setattr(cs, "certify_modal", _raiser(GROWTH))
    gains = np.array([[0.267, 1.369], [0.2, 1.2]])
    with pytest.raises(CertificateSearchError, match="1 of the 2 candidates"):
        co_design(
            Topology.bidirectional(3), attack=FULL, objective="max_sigma", gain=gains, steps=20
        )


def test_a_numerical_limit_falls_back_to_the_certificate_at_min_sigma(monkeypatch):
    """The σ search forced to stop at a numerical limit: the pair is certified at
    ``σ = min_sigma`` instead (re-checked by co_design), with the same rates certify_modal
    gives there."""
    from platoon_design.triggering.modal import certify_modal

    monkeypatch.setattr(cs, "largest_sigma_modal", _raiser(GROWTH))
    top = Topology.bidirectional(3)
    d = co_design(top, attack=FULL, objective="max_sigma", gain=K_SMALL, steps=20)
    ref = certify_modal(top, K_SMALL, sigma=0.0, attack=FULL)
    assert d.sigma == 0.0
    assert d.alpha == pytest.approx(ref.alpha, rel=1e-9)
    assert "1 pair(s) stopped at a numerical limit" in d.search["sigma_fallback"]
    assert _independent_check(d, top, PlatoonModel(), 3.25) <= 1.0 + 1e-9


def test_a_screened_out_requirement_stays_a_proof():
    """A required decay above every mode's closed-form limit: InfeasibleDesignError, not a
    solver limit (the limit computed here: 1 − max_j ρ(A − λ_j B K)²)."""
    top, model = Topology.bidirectional(3), PlatoonModel()
    A, B = np.asarray(model.A), np.asarray(model.B)
    lam = np.linalg.eigvalsh(np.asarray(top.H, float))
    rho = max(np.abs(np.linalg.eigvals(A - lj * B @ K_SMALL)).max() for lj in lam)
    with pytest.raises(InfeasibleDesignError) as ei:
        co_design(
            top, attack=None, objective="max_sigma", gain=K_SMALL,
            required_decay=min(0.999, 1.0 - rho**2 + 0.05), steps=20,
        )  # fmt: skip
    assert not isinstance(ei.value, SolverError)


def test_the_classifier_reads_the_closed_form_decay_limit():
    """:func:`codesign.search._numerical_limit` on its own: a required decay above the
    closed-form limit 1 − max_j ρ(A − λ_j B K)² (computed here) is a proof; below it the same
    failure is a numerical limit (the co_design screen keeps only the second kind)."""
    from types import SimpleNamespace

    top, model = Topology.bidirectional(3), PlatoonModel()
    A, B = np.asarray(model.A), np.asarray(model.B)
    lam = np.linalg.eigvalsh(np.asarray(top.H, float))
    limit = 1.0 - max(np.abs(np.linalg.eigvals(A - lj * B @ K_SMALL)).max() ** 2 for lj in lam)
    exc = InfeasibleDesignError("forced", condition="required decay")
    setup = SimpleNamespace(min_sigma=0.0, model=model, what="required decay")
    setup.required_decay = limit * 1.01
    assert cs._numerical_limit(exc, top, K_SMALL, setup) is None
    setup.required_decay = limit * 0.99
    got = cs._numerical_limit(exc, top, K_SMALL, setup)
    assert isinstance(got, CertificateSearchError)
    assert got.details["alpha_limit"] == pytest.approx(limit, rel=1e-6)
