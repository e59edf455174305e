"""The warm Riccati design without its SDP (issue 23): the closed-form ``P`` is certified by
numpy alone, the ξ search's scalar objective equals the numpy decay, and ``verify="sdp"``
keeps the SDP cross-check.

References written here: the decay of :func:`synthesis._paper_decay` (numpy generalized
eigenvalues, the function the design's reported rate comes from) and an exact rational
check of ``(1 − α)P − (A − λBK)ᵀP(A − λBK) ⪰ 0`` on the stored floats (``fractions``).
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from platoon_design import PlatoonModel, SolverError, Topology, design_gains
from platoon_design.gains import _paper_lmi, mare, synthesis

RANGE3 = Topology.from_edges(8, [(i, j) for i in range(9) for j in range(i + 1, min(i + 3, 8) + 1)])
CASES = [
    (Topology.bidirectional(1), PlatoonModel(), None),
    (Topology.bidirectional(6), PlatoonModel(), None),
    (Topology.bidirectional(6), PlatoonModel(0.05), [[2.0, 0.3], [0.3, 1.0]]),
    (RANGE3, PlatoonModel(0.1), 3.0),
    (Topology.bidirectional(200), PlatoonModel(), None),
]


def _exact_psd(d, lam, factor) -> bool:
    """``(1 − factor·α)P − FᵀPF ⪰ 0`` in exact rational arithmetic (2×2: diagonal and det)."""
    A = [[Fraction(x) for x in row] for row in d.model.A.tolist()]
    b = [Fraction(x) for x in d.model.B[:, 0].tolist()]
    k = [Fraction(x) for x in d.K[0].tolist()]
    P = [[Fraction(x) for x in row] for row in d.P.tolist()]
    a = Fraction(d.decay_rate) * factor
    lam = Fraction(lam)
    F = [[A[i][j] - lam * b[i] * k[j] for j in range(2)] for i in range(2)]
    PF = [[sum(P[i][m] * F[m][j] for m in range(2)) for j in range(2)] for i in range(2)]
    M = [
        [(1 - a) * P[i][j] - sum(F[m][i] * PF[m][j] for m in range(2)) for j in range(2)]
        for i in range(2)
    ]
    return M[0][0] >= 0 and M[1][1] >= 0 and M[0][0] * M[1][1] - M[0][1] * M[1][0] >= 0


@pytest.mark.parametrize(("topo", "model", "W"), CASES)
def test_search_objective_is_the_numpy_decay(topo, model, W):
    """At 25 ξ across the window the scalar objective equals the numpy decay of the same
    closed-form design to rounding (the decay of a long platoon is 1 − μ with μ ≈ 1: a
    formula that cancels in μ is off by 1e-12 to 1e-8 here)."""
    Wm = mare._as_W(W)
    win = synthesis.xi_window(topo)
    ends = (topo.lambda_min, topo.lambda_max)
    c = win["center"]
    for xi in np.linspace(win["low"], 1.0, 27)[1:-1]:
        P = mare._closed_form(model.sampling_time, xi, Wm)
        ref = synthesis._paper_decay(model, synthesis._riccati_K(model, P, c), P, ends)
        got = synthesis._search_decay(model, xi, Wm, c, ends)
        assert abs(got - ref) <= 1e-14, (xi, got, ref)


@pytest.mark.parametrize(("topo", "model", "W"), CASES)
def test_closed_form_design_is_certified_exactly(topo, model, W):
    """The returned floats K, P satisfy the decay LMI at both ends at the checked rate
    ``α(1 − 10⁻⁹)`` in exact arithmetic (hence at every eigenvalue, convexity lemma), P solves
    the MARE (residual), and no SDP is solved by default."""
    d = design_gains(topo, model, W=W)
    assert d.decay_rate > 0 and d.solver_stats.num_solves == 0
    assert "sdp_vs_closed_form" not in d.margins
    assert d.margins["mare_residual"] <= 1e-12
    assert np.array_equal(d.P, mare.mare_closed_form(model, d.xi, W))
    factor = 1 - Fraction(1, 10**9)
    for lam in (topo.lambda_min, topo.lambda_max):
        assert _exact_psd(d, lam, factor)
    # the rate is the exact one: 10⁻³ more fails at an end
    assert not all(
        _exact_psd(d, lam, 1 + Fraction(1, 1000)) for lam in (topo.lambda_min, topo.lambda_max)
    )


def test_a_thin_window_is_certified_where_the_sdp_was_ill_conditioned():
    """BD(600), ξ = 1 − 10⁻⁷: the SDP cannot solve (14) there (SolverError under
    verify="sdp"); the closed form is certified exactly."""
    topo = Topology.bidirectional(600)
    d = design_gains(topo, xi=1 - 1e-7)
    for lam in (topo.lambda_min, topo.lambda_max):
        assert _exact_psd(d, lam, 1 - Fraction(1, 10**9))


def test_verify_sdp_cross_checks_and_the_default_solves_nothing(monkeypatch):
    bd6 = Topology.bidirectional(6)
    plain = design_gains(bd6)
    checked = design_gains(bd6, verify="sdp")
    assert np.array_equal(plain.K, checked.K) and np.array_equal(plain.P, checked.P)
    assert plain.xi == checked.xi and plain.decay_rate == checked.decay_rate
    assert 0 <= checked.margins["sdp_vs_closed_form"] <= 1e-5
    assert checked.solver_stats.num_solves == 1 and checked.solver_stats.solver == "CLARABEL"

    def boom(*a, **k):
        raise SolverError("mocked MARE SDP failure")

    monkeypatch.setattr(mare, "_solve_clarabel", boom)
    assert np.array_equal(design_gains(bd6).K, plain.K)  # no solver reached
    with pytest.raises(SolverError, match="mocked"):
        design_gains(bd6, verify="sdp")


def test_verify_sdp_refuses_a_closed_form_it_disagrees_with(monkeypatch):
    """The cross-check acts: an SDP answer 10⁻⁴ away from the closed form is a SolverError."""
    real = mare._solve_mare_sdp

    def off(model, xi, W, solver, P_cf=None):
        P, stats = real(model, xi, W, solver, P_cf)
        return P * (1 + 1e-4), stats

    monkeypatch.setattr(synthesis, "_solve_mare_sdp", off)
    with pytest.raises(SolverError, match="disagrees with the closed form"):
        design_gains(Topology.bidirectional(6), verify="sdp")


def test_verify_argument_errors():
    bd6 = Topology.bidirectional(6)
    with pytest.raises(ValueError, match="verify"):
        design_gains(bd6, verify="exact")
    with pytest.raises(ValueError, match="verify"):
        design_gains(bd6, method="lmi", verify="sdp")
    with pytest.raises(ValueError, match="verify"):
        design_gains(Topology.predecessor_following(4), verify="sdp")


@pytest.fixture(scope="module")
def bd_1e5():
    return Topology.bidirectional(10**5)


def test_a_long_platoon_reports_the_exact_decay(bd_1e5):
    """BD(10⁵), Riccati: the floating-point 1 − μ over-states the decay (α ≈ 9.3e-11) by
    3e-6 relative; the design reports the exact decay of its floats, certified exactly at
    α(1 − 10⁻⁹) and tight (α(1 + 10⁻⁷) fails)."""
    topo = bd_1e5
    d = design_gains(topo, spectrum="pinned")
    ends = (topo.lambda_min, topo.lambda_max)
    assert d.decay_rate < synthesis._paper_decay(d.model, d.K, d.P, ends) * (1 - 1e-6)
    assert all(_exact_psd(d, lam, 1 - Fraction(1, 10**9)) for lam in ends)
    assert not all(_exact_psd(d, lam, 1 + Fraction(1, 10**7)) for lam in ends)


def test_lmi_design_of_a_long_platoon_is_certified_exactly(bd_1e5):
    """BD(10⁵), LMI (it raised SolverError, user_limit, from N = 5·10⁴ on): the large-N
    scaling of the decay LMI solves, and the returned K, P hold the decay LMI at both ends at
    α(1 − 10⁻⁹) in exact arithmetic; α(1 + 10⁻³) fails (the rate is the certificate's own)."""
    import warnings

    topo = bd_1e5
    assert topo.lambda_min / topo.lambda_max < _paper_lmi.SCALED_BELOW
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a solve above the feasible rates may fail
        d = design_gains(topo, method="lmi")
    ends = (topo.lambda_min, topo.lambda_max)
    assert d.decay_rate > 0 and d.method == "lmi"
    assert all(_exact_psd(d, lam, 1 - Fraction(1, 10**9)) for lam in ends)
    assert not all(_exact_psd(d, lam, 1 + Fraction(1, 1000)) for lam in ends)
    # no quadratic certificate beats 1 − ρ² at λ_min: within the bound λ_min·T·(k_v − T k_p)
    assert d.decay_rate <= topo.lambda_min * 0.2 * (d.kv - 0.2 * d.kp) * (1 + 1e-6)
    # conservative against the Riccati design on the same graph (measured 0.46×), not
    # degenerate: without the per-end congruence the rate falls to 0.07× (and N = 5·10⁴, 10⁶
    # fail again)
    ric = design_gains(topo, spectrum="pinned")
    assert d.decay_rate >= 0.25 * ric.decay_rate
