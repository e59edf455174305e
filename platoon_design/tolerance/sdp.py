r"""The certificate LMIs of an automaton (one SDP per group of blocks), solved and re-checked.

See :mod:`platoon_design.tolerance.certificates` for the conditions and their conclusion.
"""

from __future__ import annotations

import time
from dataclasses import replace

import cvxpy as cp
import numpy as np

from .. import lmi
from . import _clarabel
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
                    self.method, states=lo.states,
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
        mult = None
        if self.tau is not None:
            mult = _pad([np.asarray(v.value, dtype=float) for v in self.tau])
        return _certificates(self, {b: self._values(b) for b in self.blocks}, mult, c_step,
                             c_launch, klass, launch_rate)  # fmt: skip


class DirectSDP:
    """The LMIs of :class:`AutomatonSDP`, assembled for Clarabel directly (no cvxpy compile).

    Same variables (the upper entries of every node matrix, the multipliers), constraints,
    bases (the eigenbasis of a two-state block's safe map at ``σ = 0``) and re-check as
    the cvxpy route; see :mod:`platoon_design.tolerance._clarabel`. The data of an
    automaton are built once; :meth:`solve` only rescales the factors ``c_e``.
    """

    def __init__(self, loops: Loops, blocks, aut: Automaton, const, sigma, solver: str):
        self.loops, self.blocks, self.aut = loops, list(blocks), aut
        self.sigma, self.solver = sigma, solver
        self.method = "modal" if loops.modal else "full"
        self.triggered = any_sigma(sigma)
        self.const = np.asarray(const, dtype=float)
        self.vector = loops.dim == 2 and not self.triggered
        self.T: dict[int, np.ndarray] = {}
        d = loops.dim
        t = d * (d + 1) // 2
        nn = len(aut.nodes)
        self._cols: dict[int, np.ndarray] = {}
        off = 0
        for b in self.blocks:
            self._cols[b] = off + np.arange(nn * t).reshape(nn, t)
            off += nn * t
        self._tau: list[np.ndarray] | None = None
        tau0 = off
        if self.triggered:
            per_step = 1 if self.method == "modal" else loops.n
            self._tau = []
            for e in aut.edges:
                self._tau.append(off + np.arange(e[3] * per_step))
                off += e[3] * per_step
        self.data = _clarabel.Data(off, vector=self.vector)
        for b in self.blocks:
            self._block(b)
        if self.triggered:
            self.data.add_nonneg(np.arange(tau0, off))
        self.solves = 0
        self.seconds = 0.0
        self.last_status = "none"
        self.failures: list[str] = []

    def _block(self, b: int) -> None:
        lo, data, d = self.loops, self.data, self.loops.dim
        S, G = lo.S[b], lo.G[b]
        T = _basis(S) if self.vector else np.eye(d)
        if self.vector:
            Ti = np.linalg.inv(T)
            S, G = Ti @ S @ T, Ti @ G @ T
        self.T[b] = T
        cone = _clarabel.cone_rows(d, self.vector)
        cols = self._cols[b]
        edges = self.aut.edges
        src = np.array([e[0] for e in edges])
        dst = np.array([e[1] for e in edges])
        if not self.vector:
            data.add_nodes(cols, d)
        keys = [(e[2], e[3]) for e in edges]
        if self.triggered:  # few edges of different sizes: one call per edge
            cache: dict = {}
            for k, key in enumerate(keys):
                if key not in cache:
                    R0, Rend, Cs = lifted(
                        key[0], key[1], S, G, lo.ES[b], lo.EG[b], lo.Q[b], self.sigma,
                        self.method, states=lo.states,
                    )  # fmt: skip
                    TD = _clarabel.cone_rows(R0.shape[1], False)
                    cache[key] = (
                        TD @ _clarabel.congruence(R0),
                        -(TD @ _clarabel.congruence(Rend)),
                        -(TD @ _clarabel.sym_entries(Cs).T),
                    )
                src_c, dst_c, tau_c = cache[key]
                data.add_edges(
                    [k], cols[src[[k]]], src_c[None], cols[dst[[k]]], dst_c[None],
                    self._tau[k][None], tau_c[None],
                )  # fmt: skip
        else:  # every edge the same size: all at once, one coefficient block per map
            distinct = sorted(set(keys))
            coef = {}
            for kind, length in distinct:
                M = G if kind == "G" else power(S[None], length)[0]
                coef[(kind, length)] = -(cone @ _clarabel.congruence(M))
            which = np.array([distinct.index(key) for key in keys])
            dst_c = np.stack([coef[key] for key in distinct])[which]
            src_c = np.broadcast_to(cone, (len(edges), *cone.shape))
            data.add_edges(np.arange(len(edges)), cols[src], src_c, cols[dst], dst_c)
        if self.vector:
            data.add_nodes(cols, d)

    def _values(self, x: np.ndarray, b: int) -> np.ndarray:
        d = self.loops.dim
        i, j = _clarabel.upper(d)
        p = x[self._cols[b]]  # (nodes, t)
        P = np.zeros((p.shape[0], d, d))
        P[:, i, j] = p
        P[:, j, i] = p
        return P

    def solve(
        self, *, c_step: float = 1.0, c_launch: float = 1.0, klass: dict, launch_rate=None
    ) -> list[EpisodeCertificate] | None:
        """As :meth:`AutomatonSDP.solve` (same statuses, errors and re-check)."""
        launch = np.array([e[4] for e in self.aut.edges], dtype=bool)
        factors = self.const * np.where(launch, float(c_launch), float(c_step))
        t0 = time.perf_counter()
        what = f"{self.aut.family} episode certificate"
        try:
            ok, self.last_status, x = self.data.solve(factors, what=what)
        except lmi.SolverError as exc:
            self.last_status = "solver_error"
            self.failures.append(f"{exc} ({_describe(klass)})")
            raise
        finally:
            self.solves += 1
            self.seconds += time.perf_counter() - t0
        if not ok:
            return None
        mult = None if self._tau is None else _pad([x[c] for c in self._tau])
        values = {b: self._values(x, b) for b in self.blocks}
        return _certificates(self, values, mult, c_step, c_launch, klass, launch_rate)


def automaton_sdp(loops: Loops, blocks, aut: Automaton, const, sigma, solver: str):
    """The certificate LMIs of ``aut``: Clarabel directly (:class:`DirectSDP`) for the default
    solver, else through cvxpy (:class:`AutomatonSDP`)."""
    if solver == "CLARABEL" and _clarabel.ENABLED:
        return DirectSDP(loops, blocks, aut, const, sigma, solver)
    return AutomatonSDP(loops, blocks, aut, const, sigma, solver)


def _pad(values: list[np.ndarray]) -> np.ndarray:
    """Multipliers per edge (ragged) as rows of one array, clipped at 0 and zero-padded."""
    width = max(v.size for v in values)
    mult = np.zeros((len(values), width))
    for k, v in enumerate(values):
        mult[k, : v.size] = np.maximum(v, 0.0)
    return mult


def _certificates(sdp, values: dict, mult, c_step, c_launch, klass, launch_rate):
    """Re-checked certificates of every block of ``sdp`` from the solver's node matrices
    ``values[b]`` (in the solve's basis); ``None`` if one fails its re-check."""
    launch = np.array([e[4] for e in sdp.aut.edges], dtype=bool)
    factors = sdp.const * np.where(launch, c_launch, c_step)
    certs = []
    for b in sdp.blocks:
        Pt = values[b]
        if not sdp.triggered:
            Ti = np.linalg.inv(sdp.T[b])
            Pt = Ti.T[None] @ Pt @ Ti[None]
        P = 0.5 * (Pt + np.swapaxes(Pt, -1, -2))
        lo = sdp.loops
        cert = EpisodeCertificate(
            family=sdp.aut.family,
            method=sdp.method,
            block=int(b),
            eigenvalue=float(lo.lambdas[b]),
            klass=dict(klass),
            sigma=sdp.sigma if isinstance(sdp.sigma, np.ndarray) else float(sdp.sigma),
            nodes=sdp.aut.nodes,
            edges=sdp.aut.edges,
            factors=factors,
            P=P,
            multipliers=mult,
            S=lo.S[b].copy(),
            G=lo.G[b].copy(),
            ES=lo.ES[b].copy(),
            EG=lo.EG[b].copy(),
            Q=lo.Q[b].copy(),
            launch_rate=launch_rate,
            states=lo.states,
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
