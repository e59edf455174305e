"""Per-mode LMI blocks: numeric data in block coordinates and the compiled DPP problem.

One ``2n×2n`` block per eigenvalue (``n`` states per vehicle: 4×4 for the double integrators) of ``H`` (decay, and growth on attacked steps), each written
in the coordinates of the Lyapunov solution of its own nominal map; the exact rate certified
by a solution is recomputed with numpy (:meth:`_Blocks.exact_rate`). Conventions:
:mod:`platoon_design.triggering.modal`.
"""

from __future__ import annotations

import math
import warnings

import cvxpy as cp
import numpy as np
import scipy.linalg as sla

from ... import lmi
from ...errors import SolverError, SolverInaccurateWarning
from . import _direct
from ._inputs import _T_FEAS
from .frequency import _rho


class _Blocks:
    """Per-mode numeric data in block coordinates (one block per eigenvalue)."""

    def __init__(self, model, K, Kg, lam):
        self.model, self.K, self.Kg, self.lam = model, K, Kg, lam
        A, B = model.A, model.B
        n = lam.size
        self.nx = nx = A.shape[0]  # states per vehicle: n×n blocks
        self.L = np.empty((n, nx, nx))
        self.Li = np.empty((n, nx, nx))
        for j, lj in enumerate(lam):
            Al = A - lj * B @ K
            if _rho(model, K, np.array([lj]))[0] < 1:
                P0 = sla.solve_discrete_lyapunov(Al.T, np.eye(nx))
            else:
                P0 = np.eye(nx)
            P0 = 0.5 * (P0 + P0.T)
            P0 /= np.linalg.eigvalsh(P0)[-1]
            L = np.linalg.cholesky(P0).T  # P0 = LᵀL
            self.L[j], self.Li[j] = L, np.linalg.inv(L)
        self._problems: dict = {}
        self.maps = {"nom": self._maps(K)}
        if Kg is not None:
            self.maps["att"] = self._maps(Kg)

    def problem(self, sigma: float, joint: bool) -> _Problem:
        """The compiled problem for ``σ > 0`` or ``σ = 0`` (cached: compiled once)."""
        key = (sigma > 0, bool(joint))
        if key not in self._problems:
            self._problems[key] = _Problem(self, *key)
        return self._problems[key]

    def _maps(self, Kx):
        A, B = self.model.A, self.model.B
        lam = self.lam[:, None, None]
        BK = (B @ Kx)[None]
        Fd = self.L @ (A[None] - lam * BK) @ self.Li
        Fe = self.L @ (-lam * BK)
        Q = -lam * self.Li  # q̂ part of δ' (δ = Li δ')
        return Fd, Fe, Q

    def numeric(self, ph, Pt, tau, s, rate):
        """``M_j`` (n, 2nx, 2nx) for block-coordinate ``P̃_j`` (n, nx, nx), scaled multiplier ``τ``."""
        Fd, Fe, Q = self.maps[ph]
        lam = self.lam[:, None, None]
        I2 = np.eye(self.nx)[None]
        FdT = np.swapaxes(Fd, 1, 2)
        QT = np.swapaxes(Q, 1, 2)
        a11 = FdT @ Pt @ Fd - rate * Pt + tau * (QT @ Q)
        a12 = s * (FdT @ Pt @ Fe) + tau * s * (QT @ (-lam * I2))
        a22 = s * s * (np.swapaxes(Fe, 1, 2) @ Pt @ Fe) + tau * (s * s * lam**2 * I2 - I2)
        if s == 0:
            a22 = -np.broadcast_to(I2, a11.shape).copy()
            a12 = np.zeros_like(a11)
        top = np.concatenate([a11, a12], 2)
        bot = np.concatenate([np.swapaxes(a12, 1, 2), a22], 2)
        M = np.concatenate([top, bot], 1)
        return 0.5 * (M + np.swapaxes(M, 1, 2))

    def exact_rate(self, ph, Pt, tau, s) -> float:
        """Best ``1 − α`` (``nom``) or ``1 + γ`` (``att``) certified by ``(P̃, τ)`` (max over modes)."""
        C = self.numeric(ph, Pt, tau, s, 0.0)
        worst = -math.inf
        for j in range(C.shape[0]):
            Cb = C[j]
            k = self.nx
            if s == 0:
                S = Cb[:k, :k]
            else:
                Cee = Cb[k:, k:]
                if np.linalg.eigvalsh(Cee)[-1] >= 0:
                    return math.inf
                S = Cb[:k, :k] - Cb[:k, k:] @ np.linalg.solve(Cee, Cb[k:, :k])
            S = 0.5 * (S + S.T)
            worst = max(worst, float(sla.eigh(S, Pt[j], eigvals_only=True)[-1]))
        return worst


_WHAT = "the modal trigger LMI"


class _Problem:
    """Compiled DPP problem: decay (and growth) blocks of every mode, rates as parameters."""

    def __init__(self, blocks: _Blocks, positive: bool, joint: bool):
        self.blocks, self.positive, self.joint = blocks, positive, joint
        self._cvx: dict = {}  # the cvxpy problems by form, built when first needed (issue 22.3)
        self.solves = 0
        self.seconds = 0.0
        self.inaccurate = 0
        self.failures = 0
        self.status = ""

    def _build(self, free: bool = False) -> _CvxProblem:
        """The cvxpy problem (the route of a non-Clarabel solver, and the fallback of the
        direct route), built on first use: on the direct route it is never needed, and its
        construction costs about as much as the solves (``O(N)`` expressions). ``free``: the
        free-multiplier form (see :meth:`solve`)."""
        if free not in self._cvx:
            self._cvx[free] = _CvxProblem(self.blocks, self.positive, self.joint, free=free)
        return self._cvx[free]

    @property
    def prob(self):
        """The cvxpy ``Problem`` (built on first access)."""
        return self._build().prob

    @property
    def t(self):
        """The margin variable of the cvxpy problem (built on first access)."""
        return self._build().t

    @property
    def P(self):
        """The per-mode variables ``P̃_j`` of the cvxpy problem (built on first access)."""
        return self._build().P

    @property
    def tau_g(self):
        """The growth multiplier of the cvxpy problem (``None`` unless joint with ``σ > 0``)."""
        return self._build().tau_g

    def solve(self, sigma: float, alpha: float, gamma: float | None, solver: str, *, free=None):
        """Maximise the margin ``t`` at fixed rates: the solution (a dict), or ``None`` when
        the rates are not certified (``t`` at most ``_T_FEAS``, or ``P̃`` not positive
        definite by numpy).

        The margin problem is feasible and bounded by construction (``t → −∞``), so every
        outcome other than a finite solution — an exception, an error status, an
        ``infeasible``/``unbounded`` status, missing or non-finite values — is a solver
        failure: retried (:func:`~platoon_design.lmi.solve_retried`), then counted in
        ``failures`` and raised as
        :class:`~platoon_design.errors.SolverError`, never read as "not certified".

        At ``σ > 0`` the safe steps' multiplier is fixed, ``τ_d = 1`` (with ``P̃_j ⪰ t·I``);
        when that form does not certify the rates, the *free-multiplier form* is solved:
        ``τ_d ≥ 0`` a variable and ``P̃_j ⪰ I``, the same cone in another scale. Long
        platoons need ``P̃ ≈ 10⁸·τ_d`` (BD, ``N = 200``, Riccati gain), where Clarabel stops
        the first form at ``t ≈ −λ_max²`` for every ``σ > 0``; the first form stays first
        because it is the better scaled one for the joint growth LMI of short platoons.
        ``free``: ``None`` both forms in that order, ``False``/``True`` one form only (a
        bisection keeps the form that certified its first level).
        """
        if not (free and self.positive):
            sol = self._solve_form(sigma, alpha, gamma, solver, free=False)
            if sol is not None or free is False or not self.positive:
                return sol
        try:
            sol = self._solve_form(sigma, alpha, gamma, solver, free=True)
        except SolverError:  # the first form's "not certified" stands (conservative)
            return None
        return sol

    def _solve_form(self, sigma, alpha, gamma, solver, *, free: bool):
        """One form of :meth:`solve`."""
        self.solves += 1
        if solver == "CLARABEL" and _direct.ENABLED:  # no cvxpy compile (issue 22.3)
            got = _direct.solve(self, sigma, alpha, gamma, free=free)
            if got is not None:
                return self._result(*got)
            if free:  # the first form said "not certified" already: no cvxpy compile for a
                return None  # second opinion (it cost 11 s of bench_codesign's N = 100)
        cvx = self._build(free)
        cvx.sp.value = math.sqrt(sigma)
        cvx.s2p.value = sigma
        cvx.oma.value = 1.0 - alpha
        cvx.opg.value = 1.0 + (0.0 if gamma is None else gamma)
        with warnings.catch_warnings(record=True) as rec:
            warnings.simplefilter("always", SolverInaccurateWarning)
            try:
                ok, status, dt = lmi.solve_retried(cvx.prob, solver, what=_WHAT)
                if not ok:
                    raise SolverError(
                        f"{solver} returned status {status!r} for {_WHAT}, whose margin form "
                        "is feasible and bounded by construction"
                    )
            except SolverError:
                self.failures += 1
                raise
        self.seconds += dt
        self.status = status
        if rec:
            self.inaccurate += 1
        if cvx.t.value <= _T_FEAS:
            return None
        Pt = np.stack([0.5 * (P.value + P.value.T) for P in cvx.P])
        if np.linalg.eigvalsh(Pt)[:, 0].min() <= 0:
            return None
        tg = 0.0 if self.joint else None
        if cvx.tau_g is not None:
            tg = 0.0 if cvx.tau_g.value is None else max(0.0, float(cvx.tau_g.value))
        td = None
        if cvx.tau_d is not None:
            td = 0.0 if cvx.tau_d.value is None else max(0.0, float(cvx.tau_d.value))
        return _scaled(Pt, td, tg, float(cvx.t.value), bool(rec))

    def _result(self, t: float, Pt: np.ndarray, tau, tau_d, dt: float, status: str):
        """The solution of :func:`._direct.solve` as :meth:`solve`'s."""
        self.seconds += dt
        self.status = status
        inaccurate = status != "optimal"
        self.inaccurate += int(inaccurate)
        if t <= _T_FEAS:
            return None
        Pt = 0.5 * (Pt + np.swapaxes(Pt, 1, 2))
        if np.linalg.eigvalsh(Pt)[:, 0].min() <= 0:
            return None
        tg = 0.0 if self.joint else None
        if self.joint and self.positive:
            tg = 0.0 if tau is None else tau
        return _scaled(Pt, tau_d, tg, float(t), inaccurate)


def _scaled(Pt, tau_d, tau_g, t: float, inaccurate: bool):
    """A certifying solution in the callers' scale: the safe steps' multiplier ``τ_d = 1``.

    ``tau_d`` is ``None`` for the ``τ_d = 1`` form. The free-multiplier form fixes ``P̃_j ⪰ I``
    and leaves ``τ_d`` free; the certificate is homogeneous in ``(P̃, τ_d, τ_g)``, so dividing by ``τ_d``
    certifies the same rates with ``τ_d = 1`` (what :mod:`.certify`, the stored multipliers
    ``κ = τ/σ`` and :mod:`.dynamic` read). ``None`` when ``τ_d`` is not positive (no
    certificate at ``σ > 0``: the ``ẽ`` block ``σF_eᵀP̃F_e − τ_d(1 − σλ²)I`` needs ``τ_d > 0``).
    """
    if tau_d is not None:
        if not tau_d > 0 or not np.isfinite(tau_d):
            return None
        Pt = Pt / tau_d
        tau_g = None if tau_g is None else tau_g / tau_d
    return {"Pt": Pt, "tau_g": tau_g, "t": t, "inaccurate": inaccurate}


class _CvxProblem:
    """The cvxpy DPP problem of a :class:`_Problem`: decay (and growth) blocks of every mode,
    ``σ`` and the rates as parameters."""

    def __init__(self, blocks: _Blocks, positive: bool, joint: bool, *, free: bool = False):
        n = blocks.lam.size
        free = bool(free and positive)
        self.sp = cp.Parameter(nonneg=True, name="sqrt_sigma")
        self.s2p = cp.Parameter(nonneg=True, name="sigma")
        sp, s2p = self.sp, self.s2p
        nx = blocks.nx
        self.P = [cp.Variable((nx, nx), symmetric=True, name=f"P{j}") for j in range(n)]
        self.t = cp.Variable(name="t")
        self.oma = cp.Parameter(name="one_minus_alpha")
        self.opg = cp.Parameter(name="one_plus_gamma")
        self.tau_g = cp.Variable(nonneg=True, name="tau_g") if (joint and positive) else None
        # the free-multiplier form: the safe steps' multiplier is a variable and P̃_j ⪰ I fixes
        # the scale (see _Problem.solve); otherwise τ_d = 1 and P̃_j ⪰ t·I
        self.tau_d = cp.Variable(nonneg=True, name="tau_d") if free else None
        cons = [self.t <= 1]
        phases = [("nom", self.tau_d if free else 1.0, self.oma)]
        if joint:
            phases.append(("att", self.tau_g, self.opg))
        lam = blocks.lam
        I2 = np.eye(nx)
        for j in range(n):
            Pj = self.P[j]
            cons.append(Pj >> (self.t if positive and not free else 1.0) * I2)
            for ph, tau, rate in phases:
                Fd, Fe, Q = (m[j] for m in blocks.maps[ph])
                a11 = Fd.T @ Pj @ Fd - rate * Pj
                if positive:
                    # e = √σ ẽ; multiplier of λ²‖δ + √σẽ‖² − ‖ẽ‖² (τ_d on safe steps)
                    a11 = a11 + tau * (Q.T @ Q)
                    a12 = sp * (Fd.T @ Pj @ Fe) + tau * (sp * (Q.T @ (-lam[j] * I2)))
                    a22 = s2p * (Fe.T @ Pj @ Fe) + tau * (s2p * (lam[j] ** 2 * I2)) - tau * I2
                    M = cp.bmat([[a11, a12], [a12.T, a22]])
                    cons.append(0.5 * (M + M.T) << -self.t * np.eye(2 * nx))
                else:
                    cons.append(0.5 * (a11 + a11.T) << -self.t * I2)
        self.prob = cp.Problem(cp.Maximize(self.t), cons)
