"""``lifted_sigma_limit`` against an independent dense lifted LMI (issue 23).

One follower (``N = 1``, one mode ``λ = 1``, so one ``P`` and no sharing of multipliers
between modes). The reference writes the ``m``-step S-procedure directly in the unscaled
errors ``z = [δ; e_0; …; e_{m−1}]``: ``δ_k = Φ_k z`` with ``Φ_{k+1} = (A − λBK)Φ_k − λBK E_k``,
``q̂_k = λ(δ_k + e_k) = λ(Φ_k + E_k) z`` (the rule ``‖e_k‖² ≤ σ‖q̂_k‖²`` includes the current
error), and asks for ``P ⪰ 0`` (``tr P = 1``), ``τ_k ≥ 0`` with

    ``Φ_mᵀPΦ_m − E_δᵀPE_δ + Σ_k τ_k (σ λ²(Φ_k + E_k)ᵀ(Φ_k + E_k) − E_kᵀE_k) ⪯ −t I``,

``t > 0``, its own plain bisection on ``σ``. For ``m = 1`` it is also checked against the
closed form :func:`mode_sigma_limit` (frequency domain).
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest

from platoon_design import PlatoonModel, Topology
from platoon_design.triggering.modal import lifted_sigma_limit, mode_sigma_limit

TOP = Topology.bidirectional(1)  # H = [[1]]


def dense_feasible(model, K, lam, m, sigma) -> bool:
    A, BK = model.A, model.B @ K
    dim = 2 + 2 * m
    Ed = np.zeros((2, dim))
    Ed[:, :2] = np.eye(2)
    E = []
    for k in range(m):
        Ek = np.zeros((2, dim))
        Ek[:, 2 + 2 * k : 4 + 2 * k] = np.eye(2)
        E.append(Ek)
    Phi = [Ed]
    for k in range(m):
        Phi.append((A - lam * BK) @ Phi[-1] - lam * BK @ E[k])
    P = cp.Variable((2, 2), symmetric=True)
    tau = cp.Variable(m, nonneg=True)
    t = cp.Variable()
    M = Phi[m].T @ P @ Phi[m] - Ed.T @ P @ Ed
    for k in range(m):
        Q = lam * (Phi[k] + E[k])
        M = M + tau[k] * (sigma * Q.T @ Q - E[k].T @ E[k])
    cons = [P >> 0, cp.trace(P) == 1, t <= 1, 0.5 * (M + M.T) << -t * np.eye(dim)]
    prob = cp.Problem(cp.Maximize(t), cons)
    prob.solve(solver="CLARABEL")
    return prob.status == "optimal" and t.value is not None and t.value > 1e-7


def dense_limit(model, K, lam, m, hi, rel=1e-5) -> float:
    lo = hi / 64
    assert dense_feasible(model, K, lam, m, lo) and not dense_feasible(model, K, lam, m, hi)
    while hi - lo > rel * lo:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if dense_feasible(model, K, lam, m, mid) else (lo, mid)
    return lo


@pytest.mark.parametrize("K", [[1.0, 1.0], [0.5, 1.0]])
def test_lifted_limit_matches_the_dense_lifted_lmi(K):
    model = PlatoonModel()
    K = np.array([K])
    one = float(mode_sigma_limit(K, TOP.eigenvalues, model=model).min())
    l1 = lifted_sigma_limit(TOP, K, steps=1, rtol=1e-6, model=model)
    assert l1 == pytest.approx(one, rel=1e-4)  # one step: the closed form
    l2 = lifted_sigma_limit(TOP, K, steps=2, rtol=1e-6, model=model)
    ref2 = dense_limit(model, K, 1.0, 2, hi=4 * one)
    assert l2 == pytest.approx(ref2, rel=1e-3)
    assert l2 >= l1 * (1 - 1e-4)  # two steps certify at least what one step does here
