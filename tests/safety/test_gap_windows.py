"""The window bound of certified gaps (``safety._gap_windows``) against brute force.

References written here: every admissible window enumerated with its own dwell check, the
loop matrices multiplied out step by step and the sums of the bound taken term by term; and
the theorem itself on a small platoon (BD, N = 2) without trigger error or leader, where the
exact worst spacing error over every admissible schedule of 24 steps and every initial error
of the level set is ``√V(0)·‖Φ(t,0)ᵀc_i‖_{P⁻¹}``, enumerated.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from platoon_design.safety._gap_windows import (
    budget_masks,
    choose_window,
    enumerated_window_bounds,
    trigger_gain,
    window_bounds,
)
from platoon_design.safety.gaps import spacing_rows
from platoon_design.safety.growth import growth_bounds

T = 0.2
A = np.array([[1.0, T], [0.0, 1.0]])
B = np.array([[0.0], [T]])
B_ZOH = np.array([[T * T / 2], [T]])  # the exact ZOH double integrator (SUMO's vehicle)
H = np.array([[2.0, -1.0], [-1.0, 1.0]])  # BD, N = 2
K_SAFE = np.array([[1.0, 1.6]])
K_ATT = np.array([[1.0, 0.3]])  # the attack lowers k_v: less damping


def _loops(b=B):
    drift = np.kron(np.eye(2), A)
    return drift - np.kron(H, b @ K_SAFE), drift - np.kron(H, b @ K_ATT)


def _lyapunov(S):
    """P = Σ_k (Sᵀ)^k S^k (+ I), by summation."""
    P, M = np.eye(4), np.eye(4)
    for _ in range(3000):
        M = S @ M
        P += M.T @ M
    return 0.5 * (P + P.T)


def _dwell_ok(mask, a, g) -> bool:
    runs = [(v, len(list(r))) for v, r in itertools.groupby(mask)]
    for k, (v, n) in enumerate(runs):
        if v and n > a:
            return False
        if not v and 0 < k < len(runs) - 1 and n < g:
            return False
    return True


def _masks(n, a, g):
    return [m for m in itertools.product((0, 1), repeat=n) if _dwell_ok(m, a, g)]


def _long_masks(n, a, g):
    """Every admissible mask of n steps, built run by run (2ⁿ is too many to filter)."""
    out = []

    def rec(prefix, lead, run, gap):
        if len(prefix) == n:
            out.append(tuple(prefix))
            return
        rec([*prefix, 0], lead, 0, gap + 1)  # a safe step
        if (run and run < a) or (not run and (lead or gap >= g)):
            rec([*prefix, 1], False, run + 1, 0)

    rec([], True, 0, 0)
    return out


def _rates(P, S, Aa):
    """Exact one-step rates of V = δᵀPδ for the linear loops (generalised eigenvalues)."""
    L = np.linalg.cholesky(P)
    Li = np.linalg.inv(L)
    f = [np.linalg.eigvalsh(Li @ M.T @ P @ M @ Li.T)[-1] for M in (S, Aa)]
    return 1 - f[0], f[1] - 1


def _psi_brute(P, S, Aa, drift, b, kappa, R, V0, Vbar, a_max, a, g, K):
    """max Ψ_i over every admissible window (enumerated), each term written out."""
    n = P.shape[0] // 2
    C = spacing_rows(n)
    Pinv = np.linalg.inv(P)
    E = {0: S - np.kron(np.eye(n), drift), 1: Aa - np.kron(np.eye(n), drift)}
    M = {0: S, 1: Aa}
    bb = np.kron(np.ones(n), b)
    best = np.zeros(n)
    for length in range(K + 1):
        level = V0 if length < K else Vbar
        for w in _masks(length, a, g):
            for i in range(n):
                Phi = np.eye(2 * n)
                for s in range(length):
                    Phi = M[w[s]] @ Phi
                val = math.sqrt(level * C[i] @ Phi @ Pinv @ Phi.T @ C[i])
                for s in range(length):
                    after = np.eye(2 * n)
                    for r in range(s + 1, length):
                        after = M[w[r]] @ after
                    row = C[i] @ after
                    val += kappa * R * np.linalg.norm(row @ E[w[s]])
                    val += a_max * abs(row @ bb)
                best[i] = max(best[i], val)
    return best


@pytest.mark.parametrize("a, g, K", [(1, 3, 4), (2, 3, 4), (2, 5, 3)])
def test_window_bound_is_its_formula_over_every_enumerated_window(a, g, K):
    S, Aa = _loops()
    P = _lyapunov(S)
    args = (P, S, Aa, A, B.ravel(), 0.07, 3.0, 2.0, 5.0, 0.4)
    got = window_bounds(*args, a, K)
    ref = _psi_brute(*args, a, g, K)
    np.testing.assert_allclose(got, ref, rtol=1e-12)


def test_no_attack_windows():
    S, Aa = _loops()
    P = _lyapunov(S)
    args = (P, S, Aa, A, B.ravel(), 0.05, 2.0, 1.5, 4.0, 0.3)
    np.testing.assert_allclose(window_bounds(*args, 0, 6), _psi_brute(*args, 0, 1, 6), rtol=1e-12)


@pytest.mark.parametrize("b", [B, B_ZOH], ids=["euler", "zoh"])
def test_window_bound_is_sound_and_exact_before_K(b):
    """σ = 0, no leader: the exact worst |e_i(t)| over every admissible D(2, 10) schedule of
    30 steps and the level set {V ≤ V(0)}: never above the window bound, and equal to it when
    the first K steps hold the worst (K = g + 1 = 11); for model (1) and for the ZOH vehicle
    (the bound reads only the loop matrices, so it is the same proof for either)."""
    a, g, K, V0 = 2, 10, 11, 1.0
    S, Aa = _loops(b)
    P = _lyapunov(S)
    alpha, gamma = _rates(P, S, Aa)
    cls = {"kind": "dwell", "max_attack": a, "min_gap": g}
    sup, _ = growth_bounds(alpha, gamma, cls, T)
    Vbar = V0 * sup
    Pinv = np.linalg.inv(P)
    C = spacing_rows(2)
    masks = _long_masks(30, a, g)
    assert set(_long_masks(12, a, g)) == set(_masks(12, a, g))  # the generator is complete
    worst = np.zeros((31, 2))
    for w in masks:
        Phi = np.eye(4)
        for t in range(31):
            R = C @ Phi
            worst[t] = np.maximum(worst[t], np.sqrt(V0 * np.einsum("ij,jk,ik->i", R, Pinv, R)))
            if t < 30:
                Phi = (Aa if w[t] else S) @ Phi
    bound = window_bounds(P, S, Aa, A, b.ravel(), 0.0, 0.0, V0, Vbar, 0.0, a, K)
    assert np.all(worst.max(axis=0) <= bound * (1 + 1e-12))
    # the early windows dominate here, and then the bound is attained
    np.testing.assert_allclose(bound, worst[:K].max(axis=0), rtol=1e-9)
    # the level bound alone is √(sup G) looser than the attained worst here
    level = np.sqrt(Vbar * np.diag(C @ Pinv @ C.T))
    assert np.all(level > bound)


def test_trigger_gain_and_window_choice():
    # ‖e‖ ≤ √σ‖H‖(‖δ‖ + ‖e‖): κ = r/(1 − r), r = √σ‖H‖
    r = math.sqrt(1e-4) * np.linalg.norm(H, 2)
    assert trigger_gain(1e-4, H) == pytest.approx(r / (1 - r), rel=1e-12)
    assert trigger_gain(1.0, H) == math.inf
    # the table of (K + 1)²(a + 1) matrices of N × 2N within 2.4·10⁶ entries, at most g + 1
    assert choose_window({"kind": "dwell", "max_attack": 12, "min_gap": 88}, 6) == 49
    assert math.isqrt(2_400_000 // (13 * 72)) - 1 == 49
    assert choose_window({"kind": "dwell", "max_attack": 3, "min_gap": 88}, 6) == 89  # g + 1
    assert choose_window({"kind": "dwell", "max_attack": 2, "min_gap": 3}, 6) == 4  # g + 1
    assert choose_window(None, 2) == 32
    assert choose_window({"kind": "budget"}, 6) == 10
    assert choose_window({"kind": "budget"}, 40) == 6  # the largest K with 2^K K² N³ ≤ 3·10⁸


def test_enumerated_windows_equal_the_structured_ones_on_a_dwell_class():
    """The two implementations of the bound (single-run tables for D(a, g), every mask
    enumerated for a budget) agree on the same window set."""
    S, Aa = _loops()
    P = _lyapunov(S)
    args = (P, S, Aa, A, B.ravel(), 0.07, 3.0, 2.0, 5.0, 0.4)
    masks = np.array(_masks(4, 2, 3), dtype=bool)
    got = enumerated_window_bounds(*args, masks)
    np.testing.assert_allclose(got, window_bounds(*args, 2, 4), rtol=1e-12)
    np.testing.assert_allclose(got, _psi_brute(*args, 2, 3, 4), rtol=1e-12)


def test_budget_masks_are_the_sub_window_counts():
    """Example 1's budget at T = 0.2 (ζ = 15 steps, τ = 0.12) admits every mask of ≤ 17 steps;
    a tight one (ζ = 1 step, τ = 0.25) is checked against its counts written out."""
    from platoon_design import AttackBudget

    ex1 = {"kind": "budget", **AttackBudget.paper_example1().to_dict()}
    assert budget_masks(ex1, 0.2, 8).shape == (256, 8)
    tight = {"kind": "budget", **AttackBudget(zeta0=0.2, tau0=0.25, F0=1.0, f0=0.01).to_dict()}
    got = {tuple(m) for m in budget_masks(tight, 0.2, 8).astype(int)}
    ref = set()
    for m in itertools.product((0, 1), repeat=8):
        if all(
            sum(m[i : i + w]) <= math.floor(1 + 0.25 * w + 1e-9)
            for w in range(1, 9)
            for i in range(9 - w)
        ):
            ref.add(m)
    assert got == ref and (1, 0, 0, 0, 1, 0, 0, 0) in got and (1, 1) + (0,) * 6 not in got


def test_no_k_step_contraction_of_v_for_the_paper_codesign():
    """Why the leader case stays conservative (gaps module docstring): for the paper's
    co-design even the attack-free window of K ≤ 64 steps has ‖S^K‖_P plus its trigger-error
    term (‖e‖ ≤ κ_P‖δ‖_P, summed through the loop in P's geometry) above 1, so no K-step
    contraction of V absorbs the trigger errors."""
    import json
    import pathlib

    from platoon_design.codesign import CoDesign

    data = pathlib.Path(__file__).parent / "data" / "paper_codesign.json"
    p = CoDesign.from_dict(json.loads(data.read_text()))
    Hp = np.asarray(p.topology.H, dtype=float)
    S = np.kron(np.eye(6), p.model.A) - np.kron(Hp, p.model.B @ p.K)
    E = S - np.kron(np.eye(6), p.model.A)
    Lt = np.linalg.cholesky(p.certificate.P).T
    Lti = np.linalg.inv(Lt)
    r = math.sqrt(p.sigma) * np.linalg.norm(Hp, 2)
    k_P = math.sqrt(p.sigma) * np.linalg.norm(np.kron(Hp, np.eye(2)) @ Lti, 2) / (1 - r)
    M, G = np.eye(12), 0.0
    for _ in range(64):
        G += k_P * np.linalg.norm(Lt @ M @ E, 2)
        M = S @ M
        assert np.linalg.norm(Lt @ M @ Lti, 2) + G > 1
