r"""The window bound of :mod:`platoon_design.safety.gaps`: every spacing error through the
exact loop over the last ``K`` steps, for a dwell class (or no attack).

The argument
------------
The certificate's loop (:mod:`platoon_design.triggering.modal` conventions): on step ``s``
with mode ``m = w(s)`` (safe or attacked), ``δ(s+1) = A_m δ(s) + E_m e(s) − b̄ a_0(s)``, with
``A_m`` the closed loop, ``E_m = A_m − I⊗A`` (the trigger error enters where the state does),
``b̄ = 1_N ⊗ B`` and ``|a_0| ≤ a_max``. The static rule keeps ``‖e_i‖² ≤ σ‖q̂_i‖²`` at every
step for the measurement ``q̂ = −(H⊗I)(δ + e)`` the control uses, so
``‖e‖ ≤ √σ‖H‖(‖δ‖ + ‖e‖)``, i.e. ``‖e(s)‖ ≤ κ‖δ(s)‖`` with ``κ = √σ‖H‖/(1 − √σ‖H‖)``
(``√σ‖H‖ < 1``; ``σ`` the largest threshold). The level certificate gives ``V(δ(s)) ≤ V̄``
at every step, so ``‖δ(s)‖ ≤ R = √(V̄/λ_min(P))``.

Unroll ``n`` steps over a window ``w`` (``Φ_w(n, s+1)`` the product of the loop matrices after
step ``s``): ``e_i = c_iᵀΦ_w(n, 0)δ_start + Σ_{s<n} c_iᵀΦ_w(n, s+1)(E_{w(s)} e(s) − b̄ a_0(s))``,
so by Cauchy–Schwarz

``|e_i| ≤ Ψ_i(w, L) = √L·‖Φ_w(n,0)ᵀc_i‖_{P⁻¹} + Σ_{s<n} (κR‖E_{w(s)}ᵀΦ_w(n,s+1)ᵀc_i‖
+ a_max|c_iᵀΦ_w(n,s+1)b̄|)`` whenever ``V(δ_start) ≤ L``.

At ``t < K`` take the window ``[0, t)`` (``L = V(0)``), at ``t ≥ K`` the window ``[t−K, t)``
(``L = V̄``): every window of an admissible schedule is an admissible mask of its length, so

``|e_i(t)| ≤ max(max_{n<K, w∈W_n} Ψ_i(w, V(0)), max_{w∈W_K} Ψ_i(w, V̄))`` for every ``t``.

For ``D(a, g)`` and ``K ≤ g + 1`` a window holds at most one attack (two need ``g`` safe
steps between them), so ``W_n`` is: no attack, or one run of ``ℓ ≤ a`` attacked steps after
``p`` safe and before ``q`` safe ones (``p + ℓ + q = n``); the rows ``c_iᵀΦ`` of such a window
read backwards are ``CS^k``, ``CS^qA^j`` and ``CS^qA^ℓS^k`` (``S``, ``A``: safe and attacked
loop), computed once for every ``(q, ℓ, k)``; the sums over ``s`` are prefix sums. At
``t < K`` the bound is attained by the linear loop (``σ = 0``, no leader), so the window
bound is exact there; beyond, it is the contraction of the last ``K`` steps applied to the
level set. :func:`~platoon_design.safety.gaps.certified_gaps` keeps the smaller of it and
the level bound for each follower.

For an average budget (Assumption 2 in steps) the windows are enumerated instead
(:func:`budget_masks`: all ``2^K`` masks filtered by the count of every sub-window, a
superset of the windows of admissible schedules; ``K ≤ 10``); every admissible shorter
prefix is a prefix of one of them (zeros appended keep every count), so the early windows are
their prefixes.
"""

from __future__ import annotations

import math

import numpy as np

__all__: list[str] = []

#: Largest number of matrix entries of the window tables (memory and time of one bound):
#: ``D(3, 88)`` at ``N = 6`` gets its full ``g + 1 = 89`` steps, ``D(12, 88)`` 49.
_MAX_ENTRIES = 2_400_000
#: Longest window tried for a dwell class (a window of ``g + 1`` steps holds at most one attack).
_MAX_WINDOW = 128
#: Longest window tried without attack.
_MAX_FREE_WINDOW = 32


def spacing_rows(n: int) -> np.ndarray:
    """``C`` (``N × 2N``) with ``e = Cδ``: row ``i`` is ``c_i``, ``e_i = δ_{i−1,p} − δ_{i,p}``."""
    C = np.zeros((n, 2 * n))
    idx = np.arange(n)
    C[idx, 2 * idx] = -1.0
    C[idx[1:], 2 * idx[:-1]] = 1.0
    return C


def choose_window(attack_class: dict | None, n: int) -> int:
    """The window length ``K`` used for a class and ``N`` followers (``0``: no window bound)."""
    if attack_class is None:
        a, k = 0, _MAX_FREE_WINDOW
    elif attack_class["kind"] == "dwell":
        a, k = attack_class["max_attack"], min(_MAX_WINDOW, attack_class["min_gap"] + 1)
    else:
        return budget_window(attack_class, n)
    fit = math.isqrt(_MAX_ENTRIES // ((a + 1) * 2 * n * n)) - 1
    return max(0, min(k, fit))


def trigger_gain(sigma: float, H: np.ndarray) -> float:
    """``κ`` with ``‖e‖ ≤ κ‖δ‖`` under the static rule (``inf`` if ``√σ‖H‖ ≥ 1``)."""
    r = math.sqrt(sigma) * float(np.linalg.norm(H, 2))
    return math.inf if r >= 1 else r / (1 - r)


def window_bounds(
    P, safe, att, drift, b_vec, kappa, R, V0, Vbar, a_max, max_attack, K
) -> np.ndarray:
    """``max`` of ``Ψ_i`` over the windows of the module docstring, for every follower."""

    n = P.shape[0] // 2
    C = spacing_rows(n)
    L = np.linalg.cholesky(P)
    I_A = np.kron(np.eye(n), drift)
    E_s, E_a = safe - I_A, att - I_A
    bb = np.kron(np.ones(n), b_vec)
    a = max_attack
    # Y[q] = C S^q, q = 0..K
    Y = np.empty((K + 1, n, 2 * n))
    Y[0] = C
    for q in range(K):
        Y[q + 1] = Y[q] @ safe
    # Z[q, j] = C S^q A^j, j = 0..a
    Z = np.empty((K + 1, a + 1, n, 2 * n))
    Z[:, 0] = Y
    for j in range(a):
        Z[:, j + 1] = Z[:, j] @ att

    Linv_T = np.linalg.inv(L).T

    def support(R_):  # ‖row‖_{P⁻¹} = ‖L⁻¹ rowᵀ‖ = ‖row L⁻ᵀ‖ for every row
        W = R_ @ Linv_T
        return np.sqrt(np.einsum("...j,...j->...", W, W))

    def terms(R_, E):  # per row: κR‖Eᵀrow‖ + a_max|row·b̄|
        out = np.zeros(R_.shape[:-1])
        if kappa > 0:
            W = R_ @ E
            out += kappa * R * np.sqrt(np.einsum("...j,...j->...", W, W))
        if a_max > 0:
            out += a_max * np.abs(R_ @ bb)
        return out

    # safe-only tail rows CS^k (distance k from the end), their terms and prefix sums
    ts = terms(Y, E_s)  # (K+1, N)
    cs = np.concatenate([np.zeros((1, n)), np.cumsum(ts, axis=0)])  # cs[q] = Σ_{k<q} ts[k]
    best_early = np.zeros(n)
    best_tail = np.zeros(n)
    sY = support(Y)  # (K+1, N)
    # no attack: window of length m, rows CS^k for k < m, start row CS^m
    for m in range(K + 1):
        val_e = math.sqrt(V0) * sY[m] + cs[m]
        val_t = math.sqrt(Vbar) * sY[m] + cs[m]
        if m < K:
            best_early = np.maximum(best_early, val_e)
        else:
            best_tail = np.maximum(best_tail, val_t)
    if a == 0:
        return np.maximum(best_early, best_tail)
    # X[q, l, k] = C S^q A^l S^k, k = 0..K
    X = np.empty((K + 1, a + 1, K + 1, n, 2 * n))
    X[:, :, 0] = Z
    for k in range(K):
        X[:, :, k + 1] = X[:, :, k] @ safe
    ta = terms(Z[:, :a], E_a)  # (K+1, a, N): rows CS^qA^j, j < a
    ca = np.concatenate([np.zeros((K + 1, 1, n)), np.cumsum(ta, axis=1)], axis=1)
    tp = terms(X, E_s)  # (K+1, a+1, K+1, N): rows CS^qA^lS^k
    cp = np.concatenate([np.zeros((K + 1, a + 1, 1, n)), np.cumsum(tp, axis=2)], axis=2)
    sX = support(X)  # (K+1, a+1, K+1, N)
    for q in range(K + 1):
        for ell in range(1, min(a, K - q) + 1):
            pmax = K - q - ell
            p = np.arange(pmax + 1)
            base = cs[q] + ca[q, ell]  # (N,)
            val = base[None] + cp[q, ell, p]  # (p, N)
            start = sX[q, ell, p]
            early = p < pmax  # windows shorter than K start at time 0
            if early.any():
                best_early = np.maximum(
                    best_early, (math.sqrt(V0) * start[early] + val[early]).max(axis=0)
                )
            best_tail = np.maximum(best_tail, math.sqrt(Vbar) * start[pmax] + val[pmax])
    return np.maximum(best_early, best_tail)


#: Largest ``2^K · K² · N³`` of the enumerated (budget-class) window bound.
_MAX_ENUMERATED = 300_000_000
#: Longest enumerated window.
_MAX_ENUMERATED_WINDOW = 10


def budget_window(attack_class: dict, n: int) -> int:
    """``K`` of the enumerated window bound for a budget class (``0``: not used)."""
    k = _MAX_ENUMERATED_WINDOW
    while k >= 1 and (2**k) * k * k * n**3 > _MAX_ENUMERATED:
        k -= 1
    return max(k, 0)


def budget_masks(attack_class: dict, sampling_time: float, K: int) -> np.ndarray:
    """Every mask of ``K`` steps whose every sub-window of ``m`` steps holds at most
    ``⌊ζ + τm⌋`` attacked steps (Assumption 2 in steps, as :func:`.growth.window_growth`
    counts them). Every window of an admissible schedule is one (its sub-windows are the
    schedule's); Assumption 3 is not imposed (a window may cut an attack, which creates a
    launch), so this is a superset of the windows, as the bound needs."""
    from ..attacks import AttackBudget

    sb = AttackBudget.from_dict({k: v for k, v in attack_class.items() if k != "kind"}).per_step(
        sampling_time
    )
    bits = (np.arange(2**K)[:, None] >> np.arange(K)[None]) & 1
    cs = np.concatenate([np.zeros((2**K, 1), dtype=int), np.cumsum(bits, axis=1)], axis=1)
    ok = np.ones(2**K, dtype=bool)
    for m in range(1, K + 1):
        cap = math.floor(sb.zeta + sb.tau * m + 1e-9)
        ok &= (cs[:, m:] - cs[:, :-m]).max(axis=1) <= cap
    return bits[ok].astype(bool)


def enumerated_window_bounds(P, safe, att, drift, b_vec, kappa, R, V0, Vbar, a_max, masks):
    """The bound of the module docstring over the given masks of ``K`` steps and their
    prefixes (every mask enumerated: the rows ``c_iᵀΦ_w(n, s+1)`` are built backwards from
    each prefix end, vectorised over the masks)."""

    n = P.shape[0] // 2
    C = spacing_rows(n)
    Linv_T = np.linalg.inv(np.linalg.cholesky(P)).T
    I_A = np.kron(np.eye(n), drift)
    E_s, E_a = safe - I_A, att - I_A
    bb = np.kron(np.ones(n), b_vec)
    M, K = masks.shape
    best = np.zeros(n)
    for length in range(K + 1):
        rows = np.broadcast_to(C, (M, n, 2 * n)).copy()
        acc = np.zeros((M, n))
        for s in range(length - 1, -1, -1):
            on = masks[:, s, None, None]
            if kappa > 0:
                W = np.where(on, rows @ E_a, rows @ E_s)
                acc += kappa * R * np.sqrt(np.einsum("mij,mij->mi", W, W))
            if a_max > 0:
                acc += a_max * np.abs(rows @ bb)
            rows = np.where(on, rows @ att, rows @ safe)
        W = rows @ Linv_T
        start = np.sqrt(np.einsum("mij,mij->mi", W, W))
        level = V0 if length < K else Vbar
        best = np.maximum(best, (math.sqrt(level) * start + acc).max(axis=0))
    return best
