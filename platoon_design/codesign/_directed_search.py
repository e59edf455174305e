r"""The largest certified ``σ`` of one gain on a directed topology (``co_design``'s directed route).

The certificate is :func:`~platoon_design.triggering.design_triggering`'s graph-weighted
per-vehicle S-procedure (static rule (21); :mod:`platoon_design.triggering.sprocedure`), the
same LMI with the same compiled data (:class:`~platoon_design.triggering.sprocedure._Family`)
and the same searches (:class:`~platoon_design.triggering.search._Search`); two things
differ, and make the directed ``co_design`` cells of the acceptance matrix fast enough:

**The solver.** :class:`_BarrierFamily` solves each margin problem with the numpy barrier
method of :mod:`platoon_design._barrier` (unknowns: ``P̃``, the multipliers, ``t``; per Newton step about
``6k³`` flops for the ``k×k`` block, :class:`SProcedureBlock`) instead of a conic solver on
the ``k(k+1)/2`` entries of the block (``k = 2nN``). Measured on the ``132×132`` block of
the acceptance matrix's 11-vehicle lag digraph with a cycle (seed 1000, load 9): 0.7 s per
solve to full accuracy against Clarabel's 21 s (``tests/codesign/test_directed_fast.py``
compares the two margins). Each probe stops as soon as it is decided: a point with margin
``t > 10⁻⁹`` is a certificate (its rates are recomputed exactly from ``(P̃, τ)`` by the
family's numpy formula), and a centred point whose central-path bound ``t + 2ν/s`` is below
``−2·10⁻⁹`` settles "not certified"; and it starts from the last solution of the same shape
(multipliers lifted to at least ``10⁻³`` of the largest, the margin below the point's own by
half its size); OpenBLAS runs on one thread inside (:mod:`platoon_design._blas`). On a
barrier failure the probe is solved again with the cvxpy solver
(``solver``; counted in ``stats["barrier_fallbacks"]``).

**The probes.** The largest ``σ`` with a decay certificate (``α > 0``) by decades from
``10⁻⁶`` and then bisection in ``log σ`` to a relative ``10⁻³`` (:data:`SIGMA_RTOL`, as
:func:`~platoon_design.triggering.design_triggering`); at
that ``σ`` the largest ``α`` and, with an attack, the smallest ``γ`` with the same ``P``
(:func:`~platoon_design.triggering.certificates._growth_at_the_edge`), ``α`` bisected in
``log α`` to :data:`ALPHA_RTOL` between the ``σ`` witness's exact rate and the spectral limit
``1 − ρ²``, ``γ`` to :data:`RATE_TOL`. When the joint decay/growth LMI has no finite ``γ`` at
that ``σ`` (one ``P`` cannot serve both), the ``σ`` search is repeated on the joint LMI
(decay ``α = 0`` and growth at the level :data:`GAMMA_LEVEL`) downwards from the decay-only
bracket's upper end (the joint feasible set is inside the decay one, so no larger ``σ`` is
joint-feasible), instead of the joint ``max_sigma`` search's doubling growth levels at every
probe (the route that timed out on the cyclic seed 1002). ``margins`` of the
result record the tolerances, the Newton steps, the barrier fallbacks and whether the joint
fallback ran.

Every certificate goes through :func:`~platoon_design.triggering.certificates._finish` (exact
rates, ``eigvalsh`` re-check at the reported rates, spectral limits) and
:class:`~platoon_design.codesign.directed.DirectedCoDesign` re-checks it once more on the
dense closed loop.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .. import lmi
from .._barrier import DenseBlock, maximise_margin
from .._bisect import log_bisect
from .._blas import one_thread
from ..errors import InfeasibleDesignError, SolverError
from ..triggering.sprocedure import _Family

__all__ = ["ALPHA_RTOL", "GAMMA_LEVEL", "RATE_TOL", "SIGMA_RTOL", "certify_max_sigma"]

#: Relative tolerance of the ``σ`` bisection (``hi/lo ≤ 1 + SIGMA_RTOL``).
SIGMA_RTOL = 1e-3
#: Tolerance of the growth bisection (``γ`` relative to ``max(1, γ)``).
RATE_TOL = 1e-3
#: Relative tolerance of the decay bisection in ``log α`` (``hi/lo ≤ 1 + ALPHA_RTOL``): at the
#: largest ``σ`` the decay is small (``10⁻⁷``–``10⁻⁴``), far below a width relative to its
#: spectral limit.
ALPHA_RTOL = 1e-3
#: Growth level of the joint feasibility test of the fallback (``1 + γ`` on attacked steps).
GAMMA_LEVEL = 1e3
#: Margin above which a barrier probe stops as certified (the searches' decision threshold
#: is ``t > 10⁻¹⁰``; a joint probe at the largest ``α`` saturates near ``2·10⁻⁹``).
_T_OK = 1e-9
#: Central-path bound below which a barrier probe stops as not certified.
_T_NO = -2e-9
#: Name of the solver in the statistics.
BARRIER = "numpy barrier (platoon_design._barrier)"


class SProcedureBlock:
    """One S-procedure block of the margin problem, ``F(x) = −M(P̃, τ; r) − tI`` with
    ``M = Zᵀ(I⊗P̃)Z − r·Eᵀ(I⊗P̃)E + Σ_i τ_i U_i S U_iᵀ`` (``E = [I, 0]`` picks ``δ``; the
    multiplier terms of the static rule are of rank ``2n``: ``U_i = [[G_iᵀ, 0], [√σG_iᵀ,
    E_iᵀ]]``, ``S = diag(I_n, −I_n)``), for :func:`platoon_design._barrier.maximise_margin`. The rate
    factor ``r`` (``1 − α`` or ``1 + γ``) is an attribute, set before each solve.

    :meth:`newton_terms` uses that structure: per Newton step about ``6k³`` flops for a
    ``k×k`` block instead of ``2mk³`` for ``m`` dense matrices.
    """

    def __init__(self, Z, k1, Pfree, P0, U, sign, idx_p, idx_tau, m):
        nx = P0.shape[0]
        self.Z, self.k1, self.nx = Z, k1, nx
        self.N = k1 // nx
        self.Pfree, self.P0 = Pfree, P0
        self.U, self.sign = U, sign
        self.idx_p, self.idx_tau, self.m = idx_p, idx_tau, m
        k = Z.shape[1]
        self.size = k
        # dense matrices for value(): Zᵀ(I⊗P)Z of the constant and of the P̃ unknowns, the
        # multipliers' −U_iSU_iᵀ; the rate's part diag(I⊗P, 0) is added in value()
        Pm = np.concatenate([P0[None], Pfree])
        Zr = Z.reshape(self.N, nx, k)
        ZP = np.einsum("jab,ibl->jial", Pm, Zr).reshape(len(Pm), k1, k)
        self.DZ = -np.swapaxes(Z.T[None] @ ZP, 1, 2)  # (1 + p − 1, k, k)
        self.Pm = Pm
        self.r = 1.0
        if U is None:
            self.DT = None
        else:
            Ur = U.reshape(k, self.N, -1)  # (k, N, 2n): columns of vehicle i
            Us = Ur * sign[: Ur.shape[2]][None, None, :]
            self.DT = -np.einsum("kia,lia->ikl", Us, Ur).reshape(self.N, k * k)

    @property
    def r(self) -> float:
        return self._r

    @r.setter
    def r(self, value: float) -> None:  # the matrices of value() at this rate factor
        self._r = float(value)
        k, k1, N = self.size, self.k1, self.N
        D = self.DZ.copy()
        D[:, :k1, :k1] += self._r * np.einsum("ij,sab->siajb", np.eye(N), self.Pm).reshape(
            -1, k1, k1
        )
        self._D = D.reshape(D.shape[0], k * k)

    def value(self, x):
        k = self.size
        w = np.r_[1.0, x[self.idx_p]]
        F = w @ self._D
        if self.DT is not None:
            F += x[self.idx_tau] @ self.DT
        F = F.reshape(k, k)
        F[np.diag_indices(k)] -= x[-1]
        return F

    def newton_terms(self, x, L, Li):
        N, nx, k, k1, m = self.N, self.nx, self.size, self.k1, self.m
        ip, it = self.idx_p, self.idx_tau
        nP = len(ip)
        Pf2 = self.Pfree.reshape(nP, nx * nx)
        g = np.zeros(m)
        H = np.zeros((m, m))
        # Y_Pj = L⁻¹F_PjL⁻ᵀ = −(Xᵀ(I⊗Pf_j)X − r·X2ᵀ(I⊗Pf_j)X2), X = ZL⁻ᵀ, X2 = EL⁻ᵀ
        X = self.Z @ Li.T
        X2 = Li[:, :k1].T

        def gram(Y):  # Q[a, k, b, l] = Σ_i Y_i[a, k] Y_i[b, l]
            Yt = Y.reshape(N, nx, k).transpose(1, 2, 0).reshape(nx * k, N)
            return (Yt @ Yt.T).reshape(nx, k, nx, k)

        Q = gram(X) - self.r * gram(X2)
        YP = -(Pf2 @ Q.transpose(0, 2, 1, 3).reshape(nx * nx, k * k)).reshape(nP, k, k)
        Yt = -(Li @ Li.T)  # F_t = −I
        YPf = YP.reshape(nP, -1)
        g[ip] = -np.trace(YP, axis1=1, axis2=2)
        g[-1] = -np.trace(Yt)
        H[np.ix_(ip, ip)] = YPf @ YPf.T
        cross = YPf @ Yt.ravel()
        H[ip, -1] = cross
        H[-1, ip] = cross
        H[-1, -1] = float(np.sum(Yt * Yt))
        if self.U is None:
            return g, H
        # multipliers: Y_τi = −V_i S V_iᵀ, V = L⁻¹U (rank 2n per follower)
        V = Li @ self.U
        r2 = V.shape[1] // N
        sg = self.sign
        g[it] = (np.einsum("kc,kc->c", V, V) * sg).reshape(N, r2).sum(1)
        W = V.T @ V
        H[np.ix_(it, it)] = (sg[:, None] * W * W * sg[None, :]).reshape(N, r2, N, r2).sum((1, 3))

        # ⟨Y_Pj, Y_τi⟩ = −Σ_a S_a v_iaᵀY_Pj v_ia
        def quad(Y):  # T[a, b, c] = Σ_i (YV)_i[a, c] (YV)_i[b, c]
            YV = (Y @ V).reshape(N, nx, -1)
            return np.einsum("iac,ibc->abc", YV, YV).reshape(nx * nx, -1)

        q = Pf2 @ (quad(X) - self.r * quad(X2))
        cpt = (q * sg[None, :]).reshape(nP, N, r2).sum(2)
        H[np.ix_(ip, it)] = cpt
        H[np.ix_(it, ip)] = cpt.T
        # ⟨Y_t, Y_τi⟩ = Σ_a S_a |L⁻ᵀv_ia|²
        LtV = Li.T @ V
        ctt = (np.einsum("kc,kc->c", LtV, LtV) * sg).reshape(N, r2).sum(1)
        H[it, -1] = ctt
        H[-1, it] = ctt
        return g, H


class _BarrierFamily(_Family):
    """:class:`_Family` whose margin problems are solved by
    :func:`platoon_design._barrier.maximise_margin`."""

    #: stop each probe as soon as it is decided (module docstring); ``False``: to optimality
    early = True
    #: start each probe from the last solution of the same shape (module docstring)
    warm = True

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._bases: dict = {}
        self._warm_x: dict = {}

    # -- the LMI as (constant, one matrix per unknown) --------------------------------
    def _basis(self, joint: bool, sp: dict, rates: dict) -> dict:
        key = (bool(joint), sp["s"])
        if key in self._bases:
            out = self._bases[key]
            for blk in out["blocks"][:-1]:
                blk.r = rates[blk.phase]
            return out
        if len(self._bases) > 8:
            self._bases.clear()
        d, N, nx = self.data, self.m, self.nx
        e_free = self.e_free(sp)
        k1 = N * nx
        iu = np.triu_indices(nx)
        p = iu[0].size
        # symmetric elementary basis S_ab (a ≤ b); P̃ = nx·S_last + Σ_j x_j (S_j − [a=b] S_last)
        S = np.zeros((p, nx, nx))
        S[np.arange(p), iu[0], iu[1]] = 1.0
        S[np.arange(p), iu[1], iu[0]] = 1.0
        diag = iu[0] == iu[1]
        Pfree = S[:-1] - diag[:-1, None, None] * S[-1][None]
        P0 = nx * S[-1]
        phases = ["nom", "att"] if joint else ["nom"]
        nt = 0 if e_free else N
        m = (p - 1) + nt * len(phases) + 1
        idx_p = np.arange(p - 1)
        U, sign = None, None
        if nt:  # U_i = [[G_iᵀ, 0], [s·G_iᵀ, E_iᵀ]], S = diag(I, −I); columns (i, a)
            G0r = d["G0"][0].reshape(N, nx, k1)
            Er = d["ILi"].reshape(N, nx, k1)
            Ur = np.zeros((2 * k1, N, 2 * nx))
            Ur[:k1, :, :nx] = G0r.transpose(2, 0, 1)
            Ur[k1:, :, :nx] = sp["s"] * G0r.transpose(2, 0, 1)
            Ur[k1:, :, nx:] = Er.transpose(2, 0, 1)
            U = Ur.reshape(2 * k1, N * 2 * nx)
            sign = np.tile(np.r_[np.ones(nx), -np.ones(nx)], N)
        blocks = []
        for q, ph in enumerate(phases):
            Fd, Fe = d["Fd"][ph][0], d["Fe"][ph][0]
            Z = Fd if e_free else np.hstack([Fd, sp["s"] * Fe])  # M_P(P) = Zᵀ(I⊗P)Z
            idx_tau = p - 1 + q * nt + np.arange(nt)
            blk = SProcedureBlock(Z, k1, Pfree, P0, U, sign, idx_p, idx_tau, m)
            blk.r, blk.phase = rates[ph], ph
            blocks.append(blk)
        FP = np.zeros((m + 1, nx, nx))  # P̃ − tI ≻ 0
        FP[0], FP[1:p], FP[m] = P0, Pfree, -np.eye(nx)
        blocks.append(DenseBlock(FP, np.r_[idx_p, m - 1]))
        ntau = nt * len(phases)  # τ ≥ 0 and 1 − t ≥ 0
        lin0 = np.concatenate([np.zeros(ntau), [1.0]])
        lin = np.zeros((ntau + 1, m))
        lin[np.arange(ntau), p - 1 + np.arange(ntau)] = 1.0
        lin[ntau, m - 1] = -1.0
        out = {
            "blocks": blocks, "lin0": lin0, "lin": lin, "p": p, "m": m, "nt": nt,
            "phases": phases, "Pfree": Pfree, "P0": P0,
        }  # fmt: skip
        self._bases[key] = out
        return out

    def solve(
        self,
        joint: bool,
        sigma_par: dict,
        alpha: float,
        gamma: float | None,
        stats: dict,
        *,
        decide: bool = False,
    ):
        """The margin problem of :meth:`_Family.solve`, by the barrier method (module
        docstring). Every probe stops once its level is decided, so ``decide`` (only whether
        the level is certified is asked) changes nothing here."""
        del decide
        t0 = time.perf_counter()
        try:
            with one_thread():  # small BLAS calls: threads only wait under load (_blas)
                sol = self._margin_by_barrier(joint, sigma_par, alpha, gamma)
        except SolverError as exc:
            stats["barrier_fallbacks"] = stats.get("barrier_fallbacks", 0) + 1
            stats["last_barrier_failure"] = str(exc)
            return super().solve(joint, sigma_par, alpha, gamma, stats)
        stats["num_solves"] += 1
        stats["solve_time"] += time.perf_counter() - t0
        stats["status"] = "optimal"
        stats["newton_steps"] = stats.get("newton_steps", 0) + sol.pop("steps")
        return sol

    def _margin_by_barrier(self, joint, sp, alpha, gamma) -> dict:
        rates = {"nom": 1.0 - alpha, "att": 1.0 + (gamma if gamma is not None else 0.0)}
        b = self._basis(joint, sp, rates)
        m, p, nt = b["m"], b["p"], b["nt"]
        stops = {"t_ok": _T_OK, "t_no": _T_NO} if self.early else {}
        key = (bool(joint), nt)
        last = self._warm_x.get(key)
        out = None
        if last is not None and self.warm:  # from the last solution of this shape
            x0 = last.copy()
            if nt:
                tau = x0[p - 1 : m - 1]
                x0[p - 1 : m - 1] = np.maximum(tau, 1e-3 * max(float(tau.max()), 1e-12))
            x0[-1] = 0.0
            lo = min(float(np.linalg.eigvalsh(blk.value(x0))[0]) for blk in b["blocks"])
            lo = min(lo, float(np.min(b["lin0"] + b["lin"] @ x0)))
            delta = max(0.5 * abs(lo), 1e-6)
            x0[-1] = lo - delta
            nu = sum(blk.size for blk in b["blocks"]) + b["lin0"].size
            try:
                out = maximise_margin(b["blocks"], b["lin0"], b["lin"], x0, s0=nu / delta, **stops)
            except SolverError:
                out = None
        if out is None:
            iu = np.triu_indices(self.nx)
            x0 = np.zeros(m)
            x0[: p - 1] = (iu[0] == iu[1])[:-1].astype(float)  # P̃ = I
            x0[p - 1 : m - 1] = 1.0  # τ = 1
            lo = min(float(np.linalg.eigvalsh(blk.value(x0))[0]) for blk in b["blocks"])
            x0[m - 1] = min(0.0, lo) - 1.0
            out = maximise_margin(b["blocks"], b["lin0"], b["lin"], x0, **stops)
        self._warm_x[key] = out["x"].copy()
        x = out["x"]
        P = b["P0"] + np.tensordot(x[: p - 1], b["Pfree"], axes=1)
        taus = {}
        for q, ph in enumerate(b["phases"]):
            if nt:
                taus[ph] = np.maximum(x[p - 1 + q * nt : p - 1 + (q + 1) * nt], 0.0).copy()
            else:
                taus[ph] = np.zeros(self.m)
        return {
            "t": float(out["t"]), "P": 0.5 * (P + P.T), "tau": taus, "c": None,
            "inaccurate": False, "steps": out["steps"], "barrier": out["status"],
        }  # fmt: skip


def _decay_feasible(search, sig):
    s = search._solve(False, search.fam.sigma_params(sig), 0.0, None)
    return s if (search._ok(s) and s["rates"][0] > 0) else None


def _joint_feasible(search, sig):
    s = search._solve(True, search.fam.sigma_params(sig), 0.0, GAMMA_LEVEL)
    return s if (search._ok(s) and s["rates"][0] > 0) else None


def _largest(feas, lo_known=None, hi_known=None):
    """``(σ, witness)``: decades from ``10⁻⁶`` (or from a known bracket), then bisection in
    ``log σ`` to :data:`SIGMA_RTOL`; ``(0.0, None)`` when no ``σ ≥ 10⁻¹⁴`` is certified."""
    from ..triggering.search import _Search

    if hi_known is not None:  # the bracket's upper end is known not to certify
        sig, hi = hi_known, hi_known
        lo, w = 0.0, None
        while sig > 1e-14:
            sig /= 10.0
            w = feas(sig)
            if w is not None:
                lo = sig
                break
            hi = sig
        if w is None:
            return 0.0, None
    else:
        lo, w, hi = _Search._bracket_sigma(feas, None)
        if lo == 0.0:
            return 0.0, None
    lo, _, w = log_bisect(feas, lo, hi, SIGMA_RTOL, value=w)
    return lo, w


def _max_alpha(search, sigma: float, w):
    """Largest certified ``α`` at ``sigma`` by bisection in ``log α`` (:data:`ALPHA_RTOL`),
    from the witness ``w`` of the ``σ`` search (its exact ``α > 0``) to the spectral limit
    ``1 − ρ²`` (no one-step quadratic certificate decays faster: never certified); each
    certified probe moves the lower end to its exact rate. ``(α, solution)``; without a
    witness (``σ = 0``) the search's own :meth:`max_alpha` (its typed errors)."""
    if w is None:
        return search.max_alpha(sigma)
    sp = search.fam.sigma_params(sigma)
    best = w
    lo, hi = float(w["rates"][0]), float(search.alpha_up)
    while hi > lo * (1.0 + ALPHA_RTOL) and lo > 0:
        mid = math.sqrt(lo * hi)
        s = search._solve(False, sp, mid, None)
        if search._ok(s) and s["rates"][0] >= mid:
            best = s
            lo = min(float(s["rates"][0]), hi)
        else:
            hi = mid
    return float(best["rates"][0]), best


def certify_max_sigma(gd, attack, solver: str):
    """The largest static ``σ`` of ``gd`` (module docstring) as a :class:`TriggeringDesign`
    (``objective="max_sigma"``, per-vehicle multipliers, the graph weighting of ``gd``).

    When no ``σ ≥ 10⁻¹⁴`` is certified, ``σ = 0`` (broadcast every step) is certified or
    refused by the rate searches, as in :func:`~platoon_design.triggering.design_triggering`.

    Raises
    ------
    InfeasibleDesignError
        No decay certificate even at ``σ = 0``, or (with an attack) no finite growth rate
        (the conditions of :class:`~platoon_design.triggering.search._Search`).
    SolverError
        Solver failures where the answer is negative.
    """
    from ..triggering import TriggeringDesign
    from ..triggering.certificates import _finish, _growth_at_the_edge
    from ..triggering.search import _Search

    t0 = time.perf_counter()
    fam = _BarrierFamily(gd, attack, "per_vehicle", "static", None, None, None, solver)
    search = _Search(fam, RATE_TOL)
    sigma, w = _largest(lambda s: _decay_feasible(search, s))
    if w is None:  # as design_triggering: σ = 0 (broadcast every step) decides
        search._raise_if_failed(0, "no sigma >= 1e-14 is certified")
        sigma = 0.0
    alpha, sol = _max_alpha(search, sigma, w)
    fallback = False
    if attack is not None:
        try:
            sol = _growth_at_the_edge(search, sigma, alpha)
        except InfeasibleDesignError:
            if sigma == 0.0:
                raise
            # one P cannot serve decay and growth at the decay-only edge: the joint LMI's
            # own largest σ, below it (the joint feasible set is inside the decay one)
            fallback = True
            failures = search.stats["failures"]
            sigma, w = _largest(
                lambda s: _joint_feasible(search, s), hi_known=sigma * (1.0 + SIGMA_RTOL)
            )
            if w is None:
                search._raise_if_failed(failures, "no sigma >= 1e-14 is joint-certified")
                sigma = 0.0
            alpha, _ = _max_alpha(search, sigma, w)
            sol = _growth_at_the_edge(search, sigma, alpha)
    cert = _finish(fam, search, sigma, sol, BARRIER, t0)
    margins = dict(cert.margins)
    margins.update(
        sigma_rtol=SIGMA_RTOL,
        rate_tol=RATE_TOL,
        alpha_rtol=ALPHA_RTOL,
        newton_steps=float(search.stats.get("newton_steps", 0)),
        barrier_fallbacks=float(search.stats.get("barrier_fallbacks", 0)),
        joint_sigma_fallback=float(fallback),
    )
    return TriggeringDesign(
        scheme="static",
        certificate="lmi",
        objective="max_sigma",
        sigma=cert.sigma,
        alpha=cert.alpha,
        gamma=cert.gamma,
        budget=cert.budget,
        P=cert.P,
        gain_design=gd,
        attack=attack,
        multipliers=cert.multipliers,
        sound=True,
        multipliers_decay=cert.multipliers_decay,
        multipliers_growth=cert.multipliers_growth,
        margins=margins,
        solver_stats=lmi.SolverStats(
            BARRIER, cert.solver_stats.status, search.num_solves, time.perf_counter() - t0
        ),
    )
