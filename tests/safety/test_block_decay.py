"""The structured decay certificate of an acyclic string (``_bounds.block_decay``): against a
dense numpy re-check of the same certificate in the rescaled state, the dense Stein route's
rate, forged certificates, and the accounting of the dropped far couplings."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from platoon_design import PlatoonModel, Topology
from platoon_design.errors import InfeasibleDesignError, NotSupportedError
from platoon_design.safety import error_system
from platoon_design.safety._bounds import (
    _block_positions,
    _scaled_decrease,
    block_decay,
    check_block_decay,
    lyapunov_decay,
)

LAG = PlatoonModel.actuator_lag(0.1, tau=0.5)
K_LAG = [1.0, 1.5, 0.0]


def system(family, n, model=LAG, K=K_LAG):
    return error_system(
        getattr(Topology, family)(n), model, K, headway=0.5, feedforward="predecessor",
        delay_steps=1,
    )  # fmt: skip


def dense_rescaled(s, weight, vehicle, shared, rate):
    """Written here: S = diag(weight^pos), Ã = S A S⁻¹, P̃ = blockdiag, M̃ = ÃᵀP̃Ã − rate²P̃."""
    k = s.n * s.n_vehicle
    pos = np.r_[np.repeat(np.arange(1, s.n + 1), s.n_vehicle), np.zeros(s.n_states - k)]
    S = weight**pos
    At = S[:, None] * s.A / S[None, :]
    Pt = sla.block_diag(*vehicle, shared)
    return At, Pt, At.T @ Pt @ At - rate**2 * Pt


@pytest.mark.parametrize(
    "family", ["predecessor_following", "predecessor_leader_following", "two_predecessor_following"]
)
def test_block_certificate_against_dense_recheck_and_dense_rate(family):
    s = system(family, 10)
    rate, weight, vehicle, shared = block_decay(s)
    _, Pt, M = dense_rescaled(s, weight, vehicle, shared, rate)
    assert np.linalg.eigvalsh(Pt).min() > 0
    assert np.linalg.eigvalsh(M).max() < 0
    # the same V in the original coordinates, P = S P̃ S, decreases: V(AX) ≤ rate² V(X) on
    # random states, evaluated as ‖S A X‖ and ‖S X‖ (no ill-conditioned P formed)
    X = np.random.default_rng(0).standard_normal((s.n_states, 200))
    k = s.n * s.n_vehicle
    pos = np.r_[np.repeat(np.arange(1, s.n + 1), s.n_vehicle), np.zeros(s.n_states - k)]
    S = weight**pos
    V = lambda Y: np.einsum("ij,ij->j", S[:, None] * Y, Pt @ (S[:, None] * Y))  # noqa: E731
    assert np.all(V(s.A @ X) <= rate**2 * V(X))
    # equal or better than the dense Stein route (whose rate starts from a dense eigensolver's
    # spectral radius); above the block spectral radius computed here from the diagonal blocks
    dense_rate, _ = lyapunov_decay(s.A)
    assert rate <= dense_rate * (1 + 1e-12)
    nv = s.n_vehicle
    blocks = [s.A[i * nv : (i + 1) * nv, i * nv : (i + 1) * nv] for i in range(s.n)]
    blocks.append(s.A[k:, k:])
    rho = max(np.abs(np.linalg.eigvals(b)).max() for b in blocks if b.size)
    assert rho < rate < 1


def test_forged_certificates_are_refused_by_the_structured_and_the_dense_check():
    s = system("predecessor_following", 12)
    rate, weight, vehicle, shared = block_decay(s)
    # no rescaling: the couplings to the vehicle ahead break the decrease (dense: indefinite)
    assert np.linalg.eigvalsh(dense_rescaled(s, 1.0, vehicle, shared, rate)[2]).max() > 0
    with pytest.raises(InfeasibleDesignError, match="re-check"):
        check_block_decay(s, rate, 1.0, vehicle, shared)
    # a rate below the spectral radius, a block that is not positive definite
    with pytest.raises(InfeasibleDesignError, match="re-check"):
        check_block_decay(s, 0.9 * s.spectral_radius(), weight, vehicle, shared)
    bad = vehicle.copy()
    bad[3] = -bad[3]
    with pytest.raises(InfeasibleDesignError, match="lambda_min"):
        check_block_decay(s, rate, weight, bad, shared)
    # a shared (leader) block too small for what the followers feed back into it: only the
    # Schur complement of the shared states sees it
    tiny = 1e-9 * shared
    assert np.linalg.eigvalsh(dense_rescaled(s, weight, vehicle, tiny, rate)[2]).max() > 0
    with pytest.raises(InfeasibleDesignError, match="re-check"):
        check_block_decay(s, rate, weight, vehicle, tiny)
    with pytest.raises(InfeasibleDesignError, match="blocks"):
        check_block_decay(s, rate, weight, vehicle[:-1], shared)
    with pytest.raises(NotSupportedError, match="lower-triangular"):
        block_decay(system("bidirectional", 4))


def test_dropped_far_couplings_are_bounded_by_the_accounted_perturbation():
    # PLF with the cumulative spacing: follower i hears the speeds of every vehicle ahead, so
    # A is dense lower triangular; the far couplings scaled by weight^(i-j) are dropped
    s = system("predecessor_leader_following", 30)
    rate, weight, vehicle, shared = block_decay(s)
    pos = _block_positions(s)
    M_kept, pert = _scaled_decrease(s, pos, rate, weight, vehicle, shared)
    _, Pt, M = dense_rescaled(s, weight, vehicle, shared, rate)
    gap = np.linalg.norm(M - M_kept.toarray(), 2)
    assert 0 < gap <= pert * np.linalg.eigvalsh(Pt).max()
    assert np.linalg.eigvalsh(M).max() < 0


def test_long_string_certificate_is_well_conditioned_and_linear_in_n():
    s = system("predecessor_following", 300)
    rate, weight, vehicle, shared = block_decay(s)
    assert check_block_decay(s, rate, weight, vehicle, shared) < 0
    lv = np.linalg.eigvalsh(vehicle)
    assert lv.max() / lv.min() < 1e6  # every block a small well-conditioned Stein solution
    assert rate == block_decay(system("predecessor_following", 10))[0]
