r"""The certificate LMIs of an automaton (one SDP per group of blocks), solved and re-checked.

See :mod:`platoon_design.tolerance.certificates` for the conditions and their conclusion.
"""

from __future__ import annotations

import time
from dataclasses import replace

import cvxpy as cp
import numpy as np

from .. import lmi
from ._loops import Loops, power
from .automata import Automaton
from .certificates import EpisodeCertificate, any_sigma, lifted, recheck

__all__: list[str] = []


def _basis(S: np.ndarray) -> np.ndarray:
    """Eigenvectors of a 2×2 ``S`` with real distinct eigenvalues (unit columns), else ``I``."""
    if S.shape[0] != 2:
        return np.eye(S.shape[0])
    w, V = np.linalg.eig(S)
    if np.iscomplexobj(w) and np.max(np.abs(np.imag(w))) > 0:
        return np.eye(2)
    V = np.real(V)
    V = V / np.linalg.norm(V, axis=0)
    if abs(np.linalg.det(V)) < 1e-6:
        return np.eye(2)
    return V


class AutomatonSDP:
    """The certificate LMIs of an automaton for some blocks, compiled once (DPP).

    Edge factors are ``const_e · c_step`` (non-launch) or ``const_e · c_launch`` (launch),
    with ``c_step``, ``c_launch`` parameters, so bisections re-solve without recompiling.
    """

    def __init__(self, loops: Loops, blocks, aut: Automaton, const, sigma, solver: str):
        self.loops, self.blocks, self.aut = loops, list(blocks), aut
        self.sigma, self.solver = sigma, solver
        self.method = "modal" if loops.modal else "full"
        self.triggered = any_sigma(sigma)
        self.const = np.asarray(const, dtype=float)
        self.c_step = cp.Parameter(nonneg=True, value=1.0)
        self.c_launch = cp.Parameter(nonneg=True, value=1.0)
        self.P: dict[int, list] = {}
        self.T: dict[int, np.ndarray] = {}
        self.tau: list | None = None
        if self.triggered:
            per_step = 1 if self.method == "modal" else loops.n
            self.tau = [cp.Variable(e[3] * per_step, nonneg=True) for e in aut.edges]
        self.vector = loops.dim == 2 and not self.triggered
        cons = []
        for b in self.blocks:
            if self.vector:
                cons += self._vector_block(b, loops.S[b], loops.G[b])
            elif self.triggered:
                cons += self._lifted_block(b)
            else:
                cons += self._matrix_block(b)
        self.problem = cp.Problem(cp.Minimize(0), cons)
        self.solves = 0
        self.seconds = 0.0
        self.last_status = "none"
        self.failures: list[str] = []

    def _node_variables(self, b: int) -> tuple[list, list]:
        d = self.loops.dim
        Ps = [cp.Variable((d, d), symmetric=True) for _ in range(len(self.aut.nodes))]
        self.P[b] = Ps
        return Ps, [P >> np.eye(d) for P in Ps]

    def _matrix_block(self, b: int) -> list:
        """``σ = 0``, ``d > 2``: one LMI ``c_e P_src − MᵀP_dst M ⪰ 0`` per edge."""
        S, G = self.loops.S[b], self.loops.G[b]
        Ps, cons = self._node_variables(b)
        self.T[b] = np.eye(self.loops.dim)
        cache: dict[int, np.ndarray] = {}
        for k, (src, dst, kind, length, launch) in enumerate(self.aut.edges):
            if kind == "G":
                M = G
            else:
                if length not in cache:
                    cache[length] = power(S[None], length)[0]
                M = cache[length]
            par = self.c_launch if launch else self.c_step
            X = par * (self.const[k] * Ps[src]) - M.T @ Ps[dst] @ M
            cons.append(0.5 * (X + X.T) >> 0)
        return cons

    def _lifted_block(self, b: int) -> list:
        """``σ > 0``: one lifted S-procedure LMI per edge (multipliers shared by blocks)."""
        lo = self.loops
        Ps, cons = self._node_variables(b)
        cache: dict = {}
        for k, (src, dst, kind, length, launch) in enumerate(self.aut.edges):
            key = (kind, length)
            if key not in cache:
                cache[key] = lifted(
                    kind, length, lo.S[b], lo.G[b], lo.ES[b], lo.EG[b], lo.Q[b], self.sigma,
                    self.method,
                )  # fmt: skip
            R0, Rend, Cs = cache[key]
            par = self.c_launch if launch else self.c_step
            Y = par * (self.const[k] * (R0.T @ Ps[src] @ R0)) - Rend.T @ Ps[dst] @ Rend
            Y = Y - sum(self.tau[k][i] * Cs[i] for i in range(Cs.shape[0]))
            cons.append(0.5 * (Y + Y.T) >> 0)
        return cons

    def _vector_block(self, b: int, S: np.ndarray, G: np.ndarray) -> list:
        """2×2 blocks, ``σ = 0``: every LMI as a second-order cone, vectorised over edges.

        A symmetric ``[[x, y], [y, z]] ⪰ 0`` iff ``x + z ≥ ‖(x − z, 2y)‖₂``; with ``P`` stored
        as rows ``(p₁₁, p₁₂, p₂₂)`` every edge condition is linear in two rows, so the whole
        block is three cone constraints (fast to compile).
        """
        aut = self.aut
        T = _basis(S)
        Ti = np.linalg.inv(T)
        self.T[b] = T
        St, Gt = Ti @ S @ T, Ti @ G @ T
        E = len(aut.edges)
        src = np.array([e[0] for e in aut.edges])
        dst = np.array([e[1] for e in aut.edges])
        launch = np.array([e[4] for e in aut.edges], dtype=bool)
        Ms = np.empty((E, 2, 2))
        cache: dict[int, np.ndarray] = {}
        for k, (_s, _d, kind, length, _l) in enumerate(aut.edges):
            if kind == "G":
                Ms[k] = Gt
            else:
                if length not in cache:
                    cache[length] = power(St[None], length)[0]
                Ms[k] = cache[length]
        m11, m12, m21, m22 = Ms[:, 0, 0], Ms[:, 0, 1], Ms[:, 1, 0], Ms[:, 1, 1]
        Pv = cp.Variable((len(aut.nodes), 3))
        self.P[b] = Pv
        a_d, b_d, d_d = Pv[dst, 0], Pv[dst, 1], Pv[dst, 2]

        def scaled(col):
            x = Pv[src, col]
            return self.c_step * cp.multiply(self.const * ~launch, x) + self.c_launch * cp.multiply(
                self.const * launch, x
            )

        X11 = scaled(0) - (
            cp.multiply(m11**2, a_d) + cp.multiply(2 * m11 * m21, b_d) + cp.multiply(m21**2, d_d)
        )
        X12 = scaled(1) - (
            cp.multiply(m11 * m12, a_d)
            + cp.multiply(m11 * m22 + m12 * m21, b_d)
            + cp.multiply(m21 * m22, d_d)
        )
        X22 = scaled(2) - (
            cp.multiply(m12**2, a_d) + cp.multiply(2 * m12 * m22, b_d) + cp.multiply(m22**2, d_d)
        )
        cons = [cp.SOC(X11 + X22, cp.vstack([X11 - X22, 2 * X12]), axis=0)]
        A1, B1, D1 = Pv[:, 0] - 1.0, Pv[:, 1], Pv[:, 2] - 1.0
        cons.append(cp.SOC(A1 + D1, cp.vstack([A1 - D1, 2 * B1]), axis=0))
        return cons

    def _check_values(self, what: str) -> None:
        """A solution status with missing or non-finite values is a solver failure."""
        variables = [v for b in self.blocks for v in self._variables(b)] + list(self.tau or [])
        for v in variables:
            if v.value is None or not np.all(np.isfinite(v.value)):
                raise lmi.SolverError(
                    f"{self.solver} returned status {self.last_status!r} for {what} "
                    "but its solution holds missing or non-finite values"
                )

    def _variables(self, b: int) -> list:
        return [self.P[b]] if self.vector else list(self.P[b])

    def _values(self, b: int) -> np.ndarray:
        if self.vector:
            v = np.asarray(self.P[b].value, dtype=float)
            P = np.empty((v.shape[0], 2, 2))
            P[:, 0, 0], P[:, 0, 1], P[:, 1, 0], P[:, 1, 1] = v[:, 0], v[:, 1], v[:, 1], v[:, 2]
            return P
        return np.stack([np.asarray(x.value, dtype=float) for x in self.P[b]])

    def solve(
        self, *, c_step: float = 1.0, c_launch: float = 1.0, klass: dict, launch_rate=None
    ) -> list[EpisodeCertificate] | None:
        """Solve, re-check; ``None`` if infeasible or rejected by the re-check.

        Raises
        ------
        SolverError
            When the solver fails (an exception, a status that is neither a solution nor a
            proof of infeasibility, or a "solution" with missing or non-finite values): a
            failure is never read as "not certified".
        """
        self.c_step.value = float(c_step)
        self.c_launch.value = float(c_launch)
        t0 = time.perf_counter()
        what = f"{self.aut.family} episode certificate"
        try:
            ok, self.last_status, _dt = lmi.solve(self.problem, self.solver, what=what)
            if ok:
                self._check_values(what)
        except lmi.SolverError as exc:
            self.last_status = "solver_error"
            self.failures.append(f"{exc} ({_describe(klass)})")
            raise
        finally:
            self.solves += 1
            self.seconds += time.perf_counter() - t0
        if not ok:
            return None
        launch = np.array([e[4] for e in self.aut.edges], dtype=bool)
        factors = self.const * np.where(launch, c_launch, c_step)
        mult = None
        if self.tau is not None:
            width = max(v.size for v in self.tau)
            mult = np.zeros((len(self.tau), width))
            for k, v in enumerate(self.tau):
                mult[k, : v.size] = np.maximum(np.asarray(v.value, dtype=float), 0.0)
        certs = []
        for b in self.blocks:
            Pt = self._values(b)
            if not self.triggered:
                Ti = np.linalg.inv(self.T[b])
                Pt = Ti.T[None] @ Pt @ Ti[None]
            P = 0.5 * (Pt + np.swapaxes(Pt, -1, -2))
            cert = EpisodeCertificate(
                family=self.aut.family,
                method=self.method,
                block=int(b),
                eigenvalue=float(self.loops.lambdas[b]),
                klass=dict(klass),
                sigma=self.sigma if isinstance(self.sigma, np.ndarray) else float(self.sigma),
                nodes=self.aut.nodes,
                edges=self.aut.edges,
                factors=factors,
                P=P,
                multipliers=mult,
                S=self.loops.S[b].copy(),
                G=self.loops.G[b].copy(),
                ES=self.loops.ES[b].copy(),
                EG=self.loops.EG[b].copy(),
                Q=self.loops.Q[b].copy(),
                launch_rate=launch_rate,
            )
            cert = replace(cert, contraction=recheck(cert))
            if not cert.valid:
                return None
            certs.append(cert)
        return certs


def _describe(klass: dict) -> str:
    """The class of a failed solve, for messages: ``D(a, g)`` or ``tau0 = …``."""
    if "min_gap" in klass:
        return f"D({klass['max_attack']}, {klass['min_gap']})"
    return f"tau0 = {klass.get('tau0', float('nan')):.6g}"
