"""Independent oracles for the triggering tests (numpy/scipy only; no toolbox internals).

* :func:`sample_admissible` draws (δ, e[, μ]) satisfying every local trigger constraint,
  exactly, by scaling a random error direction along a ray (roots of one quadratic per vehicle);
* :func:`step` is one step of the closed loop (12) written per vehicle;
* :func:`dense_sprocedure` rebuilds the S-procedure matrix in original coordinates with
  ``np.kron`` from a design's ``P`` and multipliers;
* :func:`best_P_rates` optimises ``V = δᵀ(I⊗P)δ`` over all 2×2 ``P`` by brute force (σ = 0);
* :func:`graph_weighted_margins` rebuilds a digraph certificate's closed loop and per-vehicle
  S-procedure with ``W = Π ⊗ P`` from ``H, A, B, K`` (any ``n``-state model);
* :func:`no_P_witness` proves, by a finite set of admissible pairs and a linear program in
  ``P``, that no quadratic ``V`` decreases at a given threshold (cutting planes).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
from scipy.optimize import linprog, minimize, minimize_scalar


def gains_per_vehicle(K, Kg, mask, n):
    K = np.asarray(K, float).reshape(1, 2)
    out = np.repeat(K, n, axis=0)
    if mask is not None:
        out[np.asarray(mask, bool)] = np.asarray(Kg, float).reshape(2)
    return out  # (n, 2)


def step(A, B, H, Kv, d, e):
    """δ⁺_i = Aδ_i + B K_i q̂_i with q̂ = −(H⊗I)(δ + e); arrays (S, N, 2), Kv (N, 2)."""
    q = -np.einsum("ij,sjk->sik", H, d + e)
    u = np.einsum("sik,ik->si", q, Kv)
    return d @ A.T + u[..., None] * B.reshape(1, 1, 2)


def V(P, d):
    return np.einsum("sik,kl,sil->s", d, P, d)


def _first_root(a, b, c):
    """Smallest t > 0 where a t² + b t + c (with c <= 0) becomes positive (inf if never)."""
    disc = b * b - 4 * a * c
    sq = np.sqrt(np.maximum(disc, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        r1 = (-b - sq) / (2 * a)
        r2 = (-b + sq) / (2 * a)
        lin = np.where(b > 0, -c / b, np.inf)
    lo, hi = np.minimum(r1, r2), np.maximum(r1, r2)
    pos = np.where(a > 0, hi, np.where((disc >= 0) & (lo > 0), lo, np.inf))
    pos = np.where(np.abs(a) < 1e-300, lin, pos)
    return np.where(np.isfinite(pos) & (pos >= 0), pos, np.inf)


def sample_admissible(H, sigma, S, rng, *, theta=None, dynamic=False, boundary=0.5):
    """(δ, e, μ) with |e_i|² <= σ|q̂_i|² (static) or θ(|e_i|² − σ|q̂_i|²) <= μ_i (dynamic)."""
    n = H.shape[0]
    scale = rng.choice([0.1, 1.0, 10.0, 100.0], size=(S, 1, 1))
    d = rng.standard_normal((S, n, 2)) * np.array([1.0, 0.3]) * scale
    # slow-mode rich δ: also mix in eigenvectors of H
    _w, U = np.linalg.eigh(H)
    k = rng.integers(0, n, size=S)
    pick = rng.random(S) < 0.5
    d[pick] = U[:, k[pick]].T[:, :, None] * rng.standard_normal((pick.sum(), 1, 2)) * scale[pick]
    eh = rng.standard_normal((S, n, 2)) * rng.choice([0.01, 0.1, 1.0], size=(S, 1, 2))
    eh *= (rng.random((S, n)) < 0.8)[..., None]  # some followers just broadcast: e_i = 0
    mu = None
    hd = np.einsum("ij,sjk->sik", H, d)
    he = np.einsum("ij,sjk->sik", H, eh)
    a = (eh**2).sum(-1) - sigma * (he**2).sum(-1)
    b = -2 * sigma * (hd * he).sum(-1)
    c = -sigma * (hd**2).sum(-1)
    if dynamic:
        mu = rng.exponential(1.0, size=(S, n)) * rng.choice([1e-6, 1e-3, 1.0, 1e3], size=(S, 1))
        mu *= rng.random((S, n)) < 0.9
        a, b, c = theta * a, theta * b, theta * c - mu
    tmax = _first_root(a, b, c)
    tmax = np.where((eh**2).sum(-1) > 0, tmax, np.inf).min(-1)
    tmax = np.where(np.isfinite(tmax), tmax, 10.0)
    u = np.where(rng.random(S) < boundary, 1.0, rng.random(S))
    e = eh * (tmax * u * (1 - 1e-9))[:, None, None]
    q = -np.einsum("ij,sjk->sik", H, d + e)
    lhs = (e**2).sum(-1) - sigma * (q**2).sum(-1)
    if dynamic:
        assert np.all(theta * lhs <= mu + 1e-9 * (1 + mu)), "sampler produced an inadmissible pair"
    else:
        assert np.all(lhs <= 1e-12 * (1 + sigma * (q**2).sum(-1))), (
            "sampler produced an inadmissible pair"
        )
    return d, e, mu


def dense_sprocedure(A, B, H, Kv, P, kappa, sigma, rate):
    """FᵀP̄F − rate·diag(P̄, 0) + Σ κ_i(σG_iᵀG_i − E_iᵀE_i) in ζ = [δ; e] (4N×4N).

    At σ = 0 (static: e ≡ 0) returns the δ block with Σ κ_i G_{i,δ}ᵀG_{i,δ}.
    """
    n = H.shape[0]
    I2 = np.eye(2)
    BK = np.zeros((2 * n, 2 * n))
    for i in range(n):
        BK[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = B.reshape(2, 1) @ Kv[i].reshape(1, 2)
    HB = BK @ np.kron(H, I2)
    F = np.hstack([np.kron(np.eye(n), A) - HB, -HB])
    Pb = np.kron(np.eye(n), P)
    G = -np.kron(H, I2) @ np.hstack([np.eye(2 * n), np.eye(2 * n)])
    E = np.hstack([np.zeros((2 * n, 2 * n)), np.eye(2 * n)])
    kap = np.repeat(np.broadcast_to(np.asarray(kappa, float), (n,)), 2)
    D = np.zeros((4 * n, 4 * n))
    D[: 2 * n, : 2 * n] = Pb
    if sigma == 0:
        Fd = F[:, : 2 * n]
        Gd = G[:, : 2 * n]
        return Fd.T @ Pb @ Fd - rate * Pb + Gd.T @ (kap[:, None] * Gd)
    return F.T @ Pb @ F - rate * D + sigma * G.T @ (kap[:, None] * G) - E.T @ (kap[:, None] * E)


def max_eig_equilibrated(M):
    """Largest eigenvalue of D M D (D = diag|M_ii|^-1/2; same inertia), relative to its norm."""
    M = 0.5 * (M + M.T)
    d = np.abs(np.diag(M))
    d = np.where(d > 0, 1 / np.sqrt(np.where(d > 0, d, 1)), 1.0)
    Ms = d[:, None] * M * d[None, :]
    ev = np.linalg.eigvalsh(Ms)
    return ev[-1] / np.abs(ev).max()


def _P_of(x):
    th, s = x
    c, sn, e2 = np.cos(th), np.sin(th), np.exp(s)
    return np.array(
        [[c * c + e2 * sn * sn, c * sn * (1 - e2)], [c * sn * (1 - e2), sn * sn + e2 * c * c]]
    )


def rates_of_P(A, B, lams, K, Kg, P):
    """(α(P), γ(P)) at σ = 0 over the given eigenvalues: exact generalised eigenvalues."""
    Lc = np.linalg.cholesky(P)
    Li = np.linalg.inv(Lc)

    def worst(Kk):
        out = -np.inf
        for lam in lams:
            M = A - lam * B @ Kk
            out = max(out, np.linalg.eigvalsh(Li @ M.T @ P @ M @ Li.T)[-1])
        return out

    return 1 - worst(K), worst(Kg) - 1


def best_P_rates(A, B, lams, K, Kg, rng, starts=30):
    """Brute force over every 2×2 P (angle, log-eigenvalue ratio): max α and max budget."""

    def budget(x):
        a, g = rates_of_P(A, B, lams, K, Kg, _P_of(x))
        if a <= 0:
            return 1 - a
        la, lg = -np.log1p(-a), np.log1p(g)
        return -la / (la + lg)

    def neg_alpha(x):
        return -rates_of_P(A, B, lams, K, Kg, _P_of(x))[0]

    opts = {"xatol": 1e-12, "fatol": 1e-15, "maxiter": 4000}
    xs = [np.array([rng.uniform(0, np.pi), rng.uniform(-10, 10)]) for _ in range(starts)]
    ra = min(
        (minimize(neg_alpha, x, method="Nelder-Mead", options=opts) for x in xs),
        key=lambda r: r.fun,
    )
    rb = min(
        (minimize(budget, x, method="Nelder-Mead", options=opts) for x in xs), key=lambda r: r.fun
    )
    return -ra.fun, -rb.fun, rates_of_P(A, B, lams, K, Kg, _P_of(rb.x))


def no_P_witness(A, B, H, K, sigma, alpha, rng, iters=40, samples=20000):
    """Cutting planes: admissible pairs (δ, e) such that no P ⪰ 0 has V⁺ <= (1 − α)V on all.

    Each round takes the P that best satisfies the pairs so far (an LP in the three entries of
    P, normalised tr P = 1) and adds the admissible pair that violates it most among random
    admissible samples (:func:`sample_admissible`). How the pairs are found does not matter
    for the proof: each is checked admissible, and the LP is a relaxation of P ⪰ 0.
    Returns (proved, pairs, lp_value).
    """
    n = H.shape[0]
    Kv = gains_per_vehicle(K, None, None, n)
    pairs = []
    P = np.eye(2)
    lp_val = None
    for _ in range(iters):
        d, e, _ = sample_admissible(H, sigma, samples, rng, boundary=0.9)
        val = V(P, step(A, B, H, Kv, d, e)) - (1 - alpha) * V(P, d)
        k = int(np.argmax(val / (d**2).sum((1, 2))))
        pairs.append((d[k], e[k]))
        # LP: maximise s s.t. (1−α)δᵀ(I⊗P)δ − δ⁺ᵀ(I⊗P)δ⁺ >= s|δ|², tr P = 1, P ⪰ 0 (2×2: p1, p3 >= |p2|-ish)
        rows = []
        for d, e in pairs:
            dp = step(A, B, H, Kv, d[None], e[None])[0]
            Sd, Sp = d.T @ d, dp.T @ dp
            coef = (1 - alpha) * np.array([Sd[0, 0], 2 * Sd[0, 1], Sd[1, 1]]) - np.array(
                [Sp[0, 0], 2 * Sp[0, 1], Sp[1, 1]]
            )
            rows.append(np.concatenate([-coef / (d**2).sum(), [1.0]]))  # -coef·p + s <= 0
        # P ⪰ 0 relaxed by linear cuts p1 + p3 >= 2|p2| (necessary), tr P = 1
        A_ub = np.array([*rows, [-1, 2, -1, 0], [-1, -2, -1, 0]])
        b_ub = np.zeros(len(A_ub))
        res = linprog(
            c=[0, 0, 0, -1],
            A_ub=A_ub,
            b_ub=b_ub,
            A_eq=[[1, 0, 1, 0]],
            b_eq=[1],
            bounds=[(0, 1), (-1, 1), (0, 1), (None, 1)],
            method="highs",
        )
        lp_val = -res.fun
        if lp_val < -1e-6:
            return True, pairs, lp_val
        p1, p2, p3 = res.x[:3]
        P = np.array([[p1, p2], [p2, p3]]) + 1e-9 * np.eye(2)
    return False, pairs, lp_val


def _project(H, sigma, d, e, grid):
    """Largest t in [0, 1] with (δ, t e) admissible (dense grid, then keep strictly inside)."""
    ts = np.linspace(0, 1, grid)
    E = ts[:, None, None] * e[None]
    q = -np.einsum("ij,tjk->tik", H, d[None] + E)
    ok = ((E**2).sum(-1) <= sigma * (q**2).sum(-1)).all(-1)
    bad = np.flatnonzero(~ok)
    k = (bad[0] - 1) if bad.size else grid - 1
    return ts[max(k, 0)] * e


def _worst_pair(A, B, H, Kv, P, sigma, alpha, rng, grid, starts=4):
    n = H.shape[0]
    Pb = np.kron(np.eye(n), P)
    BKH = np.zeros((2 * n, 2 * n))
    for i in range(n):
        BKH[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = B.reshape(2, 1) @ Kv[i].reshape(1, 2)
    BKH = BKH @ np.kron(H, np.eye(2))
    Fd = np.kron(np.eye(n), A) - BKH
    H2 = np.kron(H, np.eye(2))

    def obj(z):
        d, e = z[: 2 * n], z[2 * n :]
        dp = Fd @ d - BKH @ e
        return -(dp @ Pb @ dp - (1 - alpha) * d @ Pb @ d)

    def ineq(z):
        d, e = z[: 2 * n], z[2 * n :]
        q = -(H2 @ (d + e)).reshape(n, 2)
        return sigma * (q**2).sum(1) - (e.reshape(n, 2) ** 2).sum(1)

    cons = [
        {"type": "eq", "fun": lambda z: z[: 2 * n] @ z[: 2 * n] - 1},
        {"type": "ineq", "fun": ineq},
    ]
    best, best_z = -np.inf, None
    for _ in range(starts):
        d0 = rng.standard_normal(2 * n)
        d0 /= np.linalg.norm(d0)
        r = minimize(
            obj,
            np.concatenate([d0, np.zeros(2 * n)]),
            constraints=cons,
            method="SLSQP",
            options={"maxiter": 300, "ftol": 1e-14},
        )
        d, e = r.x[: 2 * n], r.x[2 * n :]
        e = _project(H, sigma, d.reshape(n, 2), e.reshape(n, 2), grid).ravel()
        val = -obj(np.concatenate([d, e]))
        if val > best:
            best, best_z = val, (d.reshape(n, 2), e.reshape(n, 2))
    return best_z


def sprocedure_rate(A, B, lams, Kk, P, tau, sigma, *, growth=False):
    """Exact rate of the aggregated S-procedure for one ``P`` and one multiplier ``τ > 0``.

    Built here from its definition, in original coordinates ``ζ = [δ; e]`` (no scaling): the
    ``4×4`` blocks ``C(λ) = F_λᵀPF_λ − diag(P, 0) + τ(σλ²[I, I]ᵀ[I, I] − diag(0, I))`` with
    ``F_λ = [A − λBK, −λBK]``; the LMI ``C + α·diag(P, 0) ⪯ 0`` (decay) or
    ``C − γ·diag(P, 0) ⪯ 0`` (growth) holds iff the ``e`` block is negative definite and the
    Schur complement ``S ⪯ −αP`` (``⪯ γP``). Returns the best ``α`` (``-inf`` if none) or
    the least ``γ`` (``inf``).
    """
    Lc = np.linalg.cholesky(P)
    Li = np.linalg.inv(Lc)
    BK = B @ np.asarray(Kk, float).reshape(1, 2)
    I2 = np.eye(2)
    vals = []
    for lam in lams:
        F = np.hstack([A - lam * BK, -lam * BK])
        J = np.hstack([I2, I2])
        C = F.T @ P @ F + tau * sigma * lam**2 * (J.T @ J)
        C[:2, :2] -= P
        C[2:, 2:] -= tau * I2
        Cee = C[2:, 2:]
        if np.linalg.eigvalsh(Cee)[-1] >= 0:
            return np.inf if growth else -np.inf
        S = C[:2, :2] - C[:2, 2:] @ np.linalg.solve(Cee, C[2:, :2])
        vals.append(np.linalg.eigvalsh(Li @ (0.5 * (S + S.T)) @ Li.T)[-1])
    return max(vals) if growth else -max(vals)


def best_sprocedure_alpha(A, B, lams, K, sigma, rng, starts=12):
    """Brute force over ``P`` (angle, log-eigenvalue ratio) and ``log τ``: the best ``α`` of
    the aggregated S-procedure at ``σ``; returns ``(α, P, τ)``."""

    def neg(x):
        a = sprocedure_rate(A, B, lams, K, _P_of(x[:2]), np.exp(x[2]), sigma)
        return -a if np.isfinite(a) else 1e3

    best = _multistart(neg, rng, starts, [(0, np.pi), (-8, 8), (-6, 6)])
    return -best.fun, _P_of(best.x[:2]), float(np.exp(best.x[2]))


def _multistart(f, rng, starts, box):
    """Nelder-Mead from random starts in ``box``, the best one restarted until it stalls."""
    opts = {"xatol": 1e-10, "fatol": 1e-14, "maxiter": 1500, "adaptive": True}
    best = None
    for _ in range(starts):
        x0 = [rng.uniform(lo, hi) for lo, hi in box]
        r = minimize(f, x0, method="Nelder-Mead", options=opts)
        if best is None or r.fun < best.fun:
            best = r
    for _ in range(5):  # restarts shake a simplex collapsed on a kink of the max
        r = minimize(f, best.x, method="Nelder-Mead", options=opts)
        if r.fun >= best.fun - 1e-15:
            break
        best = r
    return best


def best_tau_rate(A, B, lams, Kk, P, sigma, *, growth=False):
    """Best rate of one ``P`` over the multiplier ``τ``: for fixed ``P`` the LMI is affine in
    ``(rate, τ)``, so the best rate is concave in ``τ`` (unimodal in ``log τ``): bounded Brent."""
    sign = 1.0 if growth else -1.0

    def f(u):
        r = sprocedure_rate(A, B, lams, Kk, P, np.exp(u), sigma, growth=growth)
        return sign * r if np.isfinite(r) else 1e3

    r = minimize_scalar(f, bounds=(-25.0, 15.0), method="bounded", options={"xatol": 1e-9})
    return sign * r.fun


def best_sprocedure_gamma(A, B, lams, K, Kg, sigma, alpha, rng, starts=8):
    """Brute force: least ``γ`` with one ``P`` whose decay is at least ``alpha`` (own ``τ``'s);
    outer Nelder-Mead over ``P``, inner exact search over each ``τ`` (:func:`best_tau_rate`)."""

    def pen(x):
        P = _P_of(x)
        a = best_tau_rate(A, B, lams, K, P, sigma)
        g = best_tau_rate(A, B, lams, Kg, P, sigma, growth=True)
        return g + 1e4 * max(0.0, alpha - a)

    return _multistart(pen, rng, starts, [(0, np.pi), (-8, 8)]).fun


def gen_max(M, W):
    """Largest generalised eigenvalue of the symmetric parts of ``(M, W)``."""
    return float(sla.eigh(0.5 * (M + M.T), 0.5 * (W + W.T), eigvals_only=True)[-1])


def block_closed_loop(gd, K_rows):
    """``(J, BKH)``: ``J = I⊗A − blkdiag(B K_i)(H⊗I)`` with one gain row per follower."""
    top, model = gd.topology, gd.model
    n = top.n
    Kb = sla.block_diag(*[np.asarray(k, float).reshape(1, -1) for k in K_rows])
    BKH = np.kron(np.eye(n), model.B) @ Kb @ np.kron(top.H, np.eye(model.A.shape[0]))
    return np.kron(np.eye(n), model.A) - BKH, BKH


def graph_weighted_margins(td, attacked, attacked_kv=3.25):
    """Margins (``<= 0`` when the certificate holds) of a graph-weighted triggering design
    ``td`` (``V = δᵀ(Π ⊗ P)δ``), every matrix built here from ``H, A, B, K``: ``Π, P ≻ 0``,
    the closed loop's generalised eigenvalue against the reported rate, the multipliers'
    sign and the per-vehicle S-procedure ``τ_i(σ|q_i|² − |e_i|²)``, ``q = −H(δ + e)``
    (equilibrated, relative); with ``attacked`` the growth phase under ``k_v → attacked_kv``."""
    gd = td.gain_design
    n, nx = gd.topology.n, gd.model.A.shape[0]
    Pi, P = np.asarray(td.graph_weights), np.asarray(td.P)
    out = {"Pi_posdef": -float(np.linalg.eigvalsh(Pi)[0]), "P_posdef": -np.linalg.eigvalsh(P)[0]}
    W = np.kron(Pi, P)
    K = np.asarray(gd.K, float)
    Kg = K.copy()
    Kg[0, 1] = attacked_kv
    phases = [("decay", [K] * n, 1.0 - td.alpha, td.multipliers_decay)]
    if attacked:
        phases.append(("growth", [Kg] * n, 1.0 + td.gamma, td.multipliers_growth))
    HI = np.kron(gd.topology.H, np.eye(nx))
    for name, rows, rate, kt in phases:
        J, BKH = block_closed_loop(gd, rows)
        out[name + "_closed_loop"] = (gen_max(J.T @ W @ J, W) - rate) / rate
        tau = np.asarray(td.multiplier_weights) * np.asarray(kt, float).reshape(-1)
        out[name + "_multipliers_nonneg"] = -float(tau.min())
        T = np.kron(np.diag(tau), np.eye(nx))
        F = np.hstack([J, -BKH])
        G = np.hstack([HI, HI])
        Z = np.zeros_like(W)
        M = F.T @ W @ F - rate * np.block([[W, Z], [Z, Z]])
        M = M + td.sigma * G.T @ T @ G - np.block([[Z, Z], [Z, T]])
        d = 1.0 / np.sqrt(np.abs(np.diag(M)))
        Ms = d[:, None] * M * d[None, :]
        ev = np.linalg.eigvalsh(0.5 * (Ms + Ms.T))
        out[name + "_sprocedure"] = float(ev[-1] / np.abs(ev).max())
    return out
