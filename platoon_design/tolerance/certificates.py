r"""Episode certificates: path-complete quadratic Lyapunov functions over attack automata.

Both attack families are turned into a finite automaton whose paths contain every
admissible schedule; the certificate is one quadratic function ``xᵀP_q x`` per node ``q``
with, on every edge ``e = (q → q')`` with map ``M_e``,

    ``M_eᵀ P_{q'} M_e ⪯ c_e P_q``   (linear in the ``P``'s for fixed ``c_e``), ``P_q ⪰ I``.

The re-check recomputes ``μ_e = λ_max(P_q⁻¹ M_eᵀ P_{q'} M_e)`` with numpy for every edge (for
``σ > 0`` the smallest ``μ_e`` making the S-procedure block negative semidefinite for the
returned multipliers) and the conclusion below is drawn from the re-checked ``μ_e`` only.

Dwell-time class ``D(a, g)``
----------------------------
Nodes ``a1…aa`` (the current attack has lasted ``k`` steps), ``s1…s(g−1)`` (``k`` safe steps
since the last attack) and ``r0…r(m−1)`` (``≥ g`` safe steps; clock ``k`` mod the lift
``m``; a new attack may start). Edges ``ak→a(k+1)`` (G), ``ak→s1`` (S), ``sk→s(k+1)`` (S),
``s(g−1)→r0`` (S), ``rk→r(k+1 mod m)`` (S), ``rk→a1`` (G); ``c_e = (1 − θ)^{len e}``,
``θ = 10⁻⁶``. For ``σ = 0`` the chain ``ak → s1 → … → r0`` is one edge with map ``S^g``: a
node with one in- and one out-edge can be eliminated exactly (``P_s = c⁻¹SᵀP_{s+1}S``), so
both forms certify the same gaps. **Conclusion:** with ``max_e μ_e < 1`` the node function
contracts along every edge and consecutive nodes are at most ``g`` steps apart: every
schedule of ``D(a, g)`` is uniformly exponentially stable, with per-step rate
``max_e μ_e^{1/(2 len e)}`` on the node norms.

Average class (Assumptions 2–3)
-------------------------------
Assumption 2 over every window is equivalent to the Lindley recursion
``b(t+1) = max(0, b(t) + m(t) − τ₀) ≤ Z = ζ₀/T`` (``m(t) = 1`` on attacked steps). Nodes are
``(b, A|S)``: a bucket level on a lattice of spacing ``h`` and whether the last step was
attacked. A safe step lowers the level by ``a`` units with ``a h ≥ τ₀``, an attacked step
raises it by ``u`` units with ``u h ≤ 1 − τ₀`` and is allowed only up to ``⌊Z/h⌋``: the
abstract level never exceeds the true ``b``, so every admissible schedule is a path (the
abstract class has long-run fraction ``a/(a+u) ≥ τ₀``; ``τ₀`` is reproduced exactly when
it is rational with a small denominator). The node functions are *budget-dependent*
Lyapunov functions: along an attack the level rises and the function may discount the
growing fast mode, paid back while the level drains. Edges into an attacked node from a
safe node are *launches* (``c_e = κ²``), all others *steps* (``c_e = ρ₁²``). Along any
schedule with ``n`` steps and ``ℓ`` launches ``V(x_n) ≤ ρ₁^{2n}(κ/ρ₁)^{2ℓ} V(x₀)``, and
Assumption 3 on ``[0, n)`` gives ``ℓ ≤ F₀ + f₀Tn``, so **every admissible schedule
converges** when ``log ρ₁ + f₀T·max(0, log(κ/ρ₁)) < 0`` (with the re-checked ``ρ₁``, ``κ``):
Assumption 2 is handled by the automaton, Assumption 3 by the launch count. ``F₀`` enters
only the transient constant ``(κ/ρ₁)^{F₀}``.

Event triggering (σ > 0)
------------------------
Every step satisfies ``‖e_i‖² ≤ σ‖q̂_i‖²``. Edges are single steps and become S-procedure
LMIs on ``[δ; ê]`` (``e = √σ ê``):
``[M E]ᵀP_{q'}[M E] − c_e blkdiag(P_q, 0) + Σ_i τ_{e,i} C_i ⪯ 0``, ``τ ≥ 0``, with
``C_i = [Q_i, √σQ_i]ᵀ[Q_i, √σQ_i] − blkdiag(0, J_iᵀJ_i)``. Full form: one multiplier per
vehicle and edge. Modal form: the per-vehicle rules are aggregated to ``‖e‖² ≤ σ‖q̂‖²``
(implied by them and invariant under the eigenbasis change); the LMIs are block diagonal in
the modes with one multiplier per edge *shared by all modes*, so the modes are certified
jointly.

Modal versus full
-----------------
With every follower attacked each eigen-mode of ``H`` sees the same schedule, and
``Σ_l δ̃_lᵀP_{q,l}δ̃_l`` is a quadratic Lyapunov function of ``δ`` (block diagonal in the
eigenbasis): a certificate per mode certifies the platoon. A single ``P`` shared by all
modes would be the special case ``I ⊗ P`` (more conservative). Attacks on a subset of the
followers couple the modes: the full ``2N`` maps are used. For conditioning, a modal
``σ = 0`` problem is solved in the eigenbasis of the block's safe map (a congruence; the
stored ``P`` are in the original coordinates).
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field, replace

import cvxpy as cp
import numpy as np

from .. import lmi
from ._loops import Loops, pnorm_sq, power

__all__ = ["EpisodeCertificate"]

#: Per-step contraction demanded from the solver in the dwell-time class.
THETA = 1e-6
#: A re-checked dwell certificate must contract every edge by at least this margin.
MARGIN = 1e-9


# ---------------------------------------------------------------------------- automata
@dataclass(frozen=True)
class Automaton:
    """Nodes, edges ``(src, dst, kind, length, launch)`` and the start node."""

    family: str
    nodes: tuple[str, ...]
    edges: tuple[tuple[int, int, str, int, bool], ...]
    start: int
    info: dict


def dwell_automaton(a: int, g: int, lift: int, *, segment: int | None) -> Automaton:
    """Automaton of ``D(a, g)``.

    ``segment=None`` (``σ = 0``): the chain from the end of an attack to ``r0`` is one edge
    ``S^g``. ``segment=ℓ`` (``σ > 0``): the chain is cut into edges of at most ``ℓ`` safe
    steps (nodes ``c1, c2, …`` every ``ℓ`` steps), each a lifted S-procedure LMI.
    """
    nodes = [f"a{k}" for k in range(1, a + 1)]
    cuts: list[int] = []
    if segment is not None:
        cuts = list(range(segment, g, segment))  # chain nodes at these safe-step counts
    nodes += [f"c{k}" for k in cuts]
    nodes += [f"r{k}" for k in range(lift)]
    idx = {name: i for i, name in enumerate(nodes)}
    edges: list[tuple[int, int, str, int, bool]] = []
    stops = [*cuts, g]
    first = f"c{stops[0]}" if cuts else "r0"
    for k in range(1, a + 1):
        if k < a:
            edges.append((idx[f"a{k}"], idx[f"a{k + 1}"], "G", 1, False))
        edges.append((idx[f"a{k}"], idx[first], "S", stops[0], False))
    for x, y in itertools.pairwise(stops):
        dst = f"c{y}" if y != g else "r0"
        edges.append((idx[f"c{x}"], idx[dst], "S", y - x, False))
    for k in range(lift):
        edges.append((idx[f"r{k}"], idx[f"r{(k + 1) % lift}"], "S", 1, False))
        edges.append((idx[f"r{k}"], idx["a1"], "G", 1, True))
    return Automaton(
        "dwell",
        tuple(nodes),
        tuple(edges),
        idx["r0"],
        {"max_attack": a, "min_gap": g, "lift": lift, "segment": segment},
    )


def bucket_lattice(tau0: float, Z: float, max_levels: int) -> dict:
    """Lattice ``(a, u, h)`` of the attacked-time bucket (see the module docstring).

    Any integers ``a, u ≥ 1`` with ``a/(a + u) ≥ τ₀`` give a valid abstraction with spacing
    ``h = (1 − τ₀)/u`` (then ``a h ≥ τ₀``) and ``⌊Z/h⌋ + 1`` levels. Among those with at
    most ``max_levels`` levels take the smallest effective fraction ``a/(a + u)`` (ties:
    fewest levels); ``τ₀`` itself when it is rational with a small enough denominator.
    """
    u_cap = math.floor((max_levels - 1) * (1.0 - tau0) / Z + 1e-9) if Z > 0 else 10**9
    best = None
    for a in range(1, 1000):
        u = min(math.floor(a * (1.0 - tau0) / tau0 + 1e-9), u_cap)
        if u < 1:
            continue
        h = (1.0 - tau0) / u
        levels = math.floor(Z / h + 1e-9) + 1
        eff = a / (a + u)
        if best is None or eff < best["tau_eff"] - 1e-12:
            best = {"a": a, "u": u, "h": h, "levels": levels, "tau_eff": eff}
        if abs(eff - tau0) < 1e-12 or u == u_cap:
            break  # exact, or capped (a larger a only raises a/(a + u_cap))
    if best is None:
        raise ValueError(f"tau0 = {tau0} admits no bucket lattice with {max_levels} levels")
    return best


def budget_automaton(zeta0: float, tau0: float, T: float, *, max_levels: int) -> Automaton:
    """Automaton ``(level, A|S)`` of Assumption 2, reachable part from ``(0, S)``."""
    Z = zeta0 / T
    lat = bucket_lattice(tau0, Z, max_levels)
    a, u = lat["a"], lat["u"]
    top = lat["levels"] - 1
    start = (0, "S")
    idx = {start: 0}
    order = [start]
    edges: list[tuple[int, int, str, int, bool]] = []
    i = 0
    while i < len(order):
        b, mode = order[i]
        i += 1
        succ = [((max(0, b - a), "S"), "S", False)]
        if b + u <= top:
            succ.append(((b + u, "A"), "G", mode == "S"))
        for q, kind, launch in succ:
            if q not in idx:
                idx[q] = len(order)
                order.append(q)
            edges.append((idx[(b, mode)], idx[q], kind, 1, launch))
    nodes = tuple(f"b{b}{mode}" for b, mode in order)
    info = dict(lat, zeta0=zeta0, tau0=tau0, sampling_time=T, top=top)
    return Automaton("average", nodes, tuple(edges), 0, info)


# ---------------------------------------------------------------------------- certificate
@dataclass(frozen=True, eq=False)
class EpisodeCertificate:
    """A re-checked path-complete certificate for one block (mode of ``H`` or full loop).

    Attributes
    ----------
    family : {"dwell", "average"}
    method : {"modal", "full"}
    block : int
        Mode index (ascending distinct eigenvalues of ``H``); 0 for ``"full"``.
    eigenvalue : float
        ``λ_l`` of the mode (``nan`` for ``"full"``).
    klass : dict
        The class certified: ``{"max_attack", "min_gap", "lift"}`` (dwell) or the budget
        ``{"zeta0", "tau0", "F0", "f0"}`` with the bucket lattice (average).
    sigma : float or ndarray
        Trigger threshold covered (``0``: broadcast every step).
    nodes : tuple of str
    edges : tuple of (int, int, str, int, bool)
        ``(src, dst, kind, length, launch)``; map ``G`` (kind "G") or ``S^length``.
    factors : ndarray, shape (edges,)
        The contraction ``c_e`` demanded from the solver.
    P : ndarray, shape (nodes, d, d)
    multipliers : ndarray or None
        S-procedure multipliers per edge (``σ > 0``).
    S, G, ES, EG, Q : ndarray, shape (d, d)
        The block's maps, so that :meth:`verify` is self-contained.
    launch_rate : float or None
        ``f₀T`` (average class).
    contraction : ndarray, shape (edges,)
        Re-checked ``μ_e``.
    """

    family: str
    method: str
    block: int
    eigenvalue: float
    klass: dict
    sigma: float | np.ndarray
    nodes: tuple[str, ...]
    edges: tuple[tuple[int, int, str, int, bool], ...]
    factors: np.ndarray = field(repr=False)
    P: np.ndarray = field(repr=False)
    multipliers: np.ndarray | None = field(repr=False)
    S: np.ndarray = field(repr=False)
    G: np.ndarray = field(repr=False)
    ES: np.ndarray = field(repr=False)
    EG: np.ndarray = field(repr=False)
    Q: np.ndarray = field(repr=False)
    launch_rate: float | None = None
    contraction: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)

    # ------------------------------------------------------------ derived
    def _split(self) -> tuple[float, float]:
        launch = np.array([e[4] for e in self.edges], dtype=bool)
        mu = self.contraction
        rho1 = math.sqrt(float(np.max(mu[~launch]))) if (~launch).any() else 0.0
        kappa = math.sqrt(float(np.max(mu[launch]))) if launch.any() else 0.0
        return rho1, kappa

    @property
    def step_factor(self) -> float:
        """Re-checked ``ρ₁``: largest per-step factor of the node norms off launch edges."""
        return self._split()[0]

    @property
    def launch_factor(self) -> float:
        """Re-checked ``κ``: largest factor on launch edges (average class)."""
        return self._split()[1]

    @property
    def rate(self) -> float:
        """Certified log-decay of the node norms per step (negative for a valid certificate).

        Dwell: ``max_e log(μ_e)/(2 len e)``; average: ``log ρ₁ + f₀T·max(0, log(κ/ρ₁))``.
        """
        mu = self.contraction
        if mu.size == 0 or not np.all(np.isfinite(mu)):
            return math.inf
        if self.family == "dwell":
            lens = np.array([e[3] for e in self.edges], dtype=float)
            with np.errstate(divide="ignore"):
                return float(np.max(np.log(mu) / (2.0 * lens)))
        rho1, kappa = self._split()
        if rho1 <= 0:
            return -math.inf
        jump = max(0.0, math.log(kappa / rho1)) if kappa > 0 else 0.0
        return math.log(rho1) + float(self.launch_rate) * jump

    @property
    def margin(self) -> float:
        """Dwell: ``1 − max_e μ_e``; average: ``−rate``."""
        if self.family == "dwell":
            return float(1.0 - np.max(self.contraction)) if self.contraction.size else -math.inf
        return -self.rate

    @property
    def valid(self) -> bool:
        mu = self.contraction
        if mu.size != len(self.edges) or not np.all(np.isfinite(mu)):
            return False
        if self.family == "dwell":
            return self.margin > MARGIN
        return self.rate < -MARGIN

    def verify(self) -> np.ndarray:
        """Recompute every ``μ_e`` from the stored maps and matrices (numpy only)."""
        return recheck(self)

    def __repr__(self) -> str:
        lam = "" if self.method == "full" else f", eigenvalue={self.eigenvalue:.6g}"
        if self.family == "dwell":
            k = f"D({self.klass['max_attack']}, {self.klass['min_gap']}), lift={self.klass['lift']}"
            extra = f"margin={self.margin:.3g}"
        else:
            k = (
                f"zeta0={self.klass['zeta0']:.6g}, tau0={self.klass['tau0']:.6g}, "
                f"levels={self.klass['levels']}"
            )
            extra = f"rho1={self.step_factor:.6f}, kappa={self.launch_factor:.6g}"
        return (
            f"EpisodeCertificate({self.family}, {self.method}, block={self.block}{lam}, {k}, "
            f"sigma={_fmt_sigma(self.sigma)}, nodes={len(self.nodes)}, {extra}, "
            f"rate={self.rate:.4g})"
        )

    def to_dict(self) -> dict:
        return {
            "family": self.family,
            "method": self.method,
            "block": self.block,
            "eigenvalue": None if math.isnan(self.eigenvalue) else self.eigenvalue,
            "klass": dict(self.klass),
            "sigma": _sigma_json(self.sigma),
            "nodes": list(self.nodes),
            "edges": [list(e) for e in self.edges],
            "factors": self.factors.tolist(),
            "P": self.P.tolist(),
            "multipliers": None if self.multipliers is None else self.multipliers.tolist(),
            "S": self.S.tolist(),
            "G": self.G.tolist(),
            "ES": self.ES.tolist(),
            "EG": self.EG.tolist(),
            "Q": self.Q.tolist(),
            "launch_rate": self.launch_rate,
            "contraction": self.contraction.tolist(),
        }

    @classmethod
    def from_dict(cls, data: dict) -> EpisodeCertificate:
        sig = data["sigma"]
        arr = lambda k: np.asarray(data[k], dtype=float)  # noqa: E731
        return cls(
            family=data["family"],
            method=data["method"],
            block=int(data["block"]),
            eigenvalue=math.nan if data["eigenvalue"] is None else float(data["eigenvalue"]),
            klass=dict(data["klass"]),
            sigma=np.asarray(sig, dtype=float) if isinstance(sig, list) else float(sig),
            nodes=tuple(data["nodes"]),
            edges=tuple(
                (int(s), int(d), str(k), int(n), bool(lch)) for s, d, k, n, lch in data["edges"]
            ),
            factors=arr("factors"),
            P=arr("P"),
            multipliers=None if data["multipliers"] is None else arr("multipliers"),
            S=arr("S"),
            G=arr("G"),
            ES=arr("ES"),
            EG=arr("EG"),
            Q=arr("Q"),
            launch_rate=None if data["launch_rate"] is None else float(data["launch_rate"]),
            contraction=arr("contraction"),
        )


def _fmt_sigma(sigma) -> str:
    if isinstance(sigma, np.ndarray):
        return np.array2string(sigma, precision=3)
    return f"{sigma:.3g}"


def _sigma_json(sigma):
    return sigma.tolist() if isinstance(sigma, np.ndarray) else float(sigma)


def any_sigma(sigma) -> bool:
    return bool(np.any(np.asarray(sigma, dtype=float) > 0))


# ---------------------------------------------------------------------------- S-procedure
def lifted(kind: str, length: int, S, G, ES, EG, Q, sigma, method: str):
    """Lifted S-procedure data of an edge of ``length`` steps of one kind.

    With ``z = (δ, ê₁, …, ê_ℓ)`` (``e_k = √σ ê_k``; per vehicle in full form), returns
    ``R0`` (``δ = R0 z``), ``Rend`` (``δ_ℓ = Rend z``) and the constraint matrices ``C`` of
    ``zᵀ C z ≥ 0`` — one per step (modal, aggregated rule) or per step and vehicle (full):
    ``C = [Q_i(R_k + J_k)]ᵀ[Q_i(R_k + J_k)] − J_{k,i}ᵀ J_{k,i}`` with ``J_k`` the scaled
    broadcast error of step ``k``.
    """
    M, E = (G, EG) if kind == "G" else (S, ES)
    d = S.shape[0]
    D = d * (1 + length)
    if method == "modal":
        scale = np.full(d, math.sqrt(float(np.max(np.asarray(sigma, dtype=float)))))
        rows = [np.arange(d)]
    else:
        n = d // 2
        sv = np.broadcast_to(np.asarray(sigma, dtype=float), (n,))
        scale = np.repeat(np.sqrt(sv), 2)
        rows = [np.arange(2 * i, 2 * i + 2) for i in range(n)]
    R0 = np.zeros((d, D))
    R0[:, :d] = np.eye(d)
    R = R0.copy()
    Cs = []
    for k in range(length):
        J = np.zeros((d, D))
        J[:, d * (k + 1) : d * (k + 2)] = np.diag(scale)  # e_k = J z
        Jhat = np.zeros((d, D))
        Jhat[:, d * (k + 1) : d * (k + 2)] = np.eye(d)  # ê_k
        qk = Q @ (R + J)
        for r in rows:
            Ci = qk[r].T @ qk[r] - Jhat[r].T @ Jhat[r]
            Cs.append(0.5 * (Ci + Ci.T))
        R = M @ R + E @ J
    return R0, R, np.stack(Cs)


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


# ---------------------------------------------------------------------------- the SDP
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
        d = loops.dim
        nn = len(aut.nodes)
        self.c_step = cp.Parameter(nonneg=True, value=1.0)
        self.c_launch = cp.Parameter(nonneg=True, value=1.0)
        cons = []
        self.P: dict[int, list] = {}
        self.T: dict[int, np.ndarray] = {}
        self.tau: list | None = None
        lifted_cache: dict = {}
        if self.triggered:
            self.tau = []
            for _src, _dst, _kind, length, _launch in aut.edges:
                k = length * (1 if self.method == "modal" else loops.n)
                self.tau.append(cp.Variable(k, nonneg=True))
        self.vector = d == 2 and not self.triggered
        for b in self.blocks:
            S, G = loops.S[b], loops.G[b]
            if self.vector:
                cons += self._vector_block(b, S, G)
                continue
            Ps = [cp.Variable((d, d), symmetric=True) for _ in range(nn)]
            self.P[b] = Ps
            cons += [P >> np.eye(d) for P in Ps]
            if not self.triggered:
                self.T[b] = np.eye(d)
                cache: dict[int, np.ndarray] = {}
                for k, (src, dst, kind, length, launch) in enumerate(aut.edges):
                    if kind == "G":
                        M = G
                    else:
                        if length not in cache:
                            cache[length] = power(S[None], length)[0]
                        M = cache[length]
                    par = self.c_launch if launch else self.c_step
                    X = par * (self.const[k] * Ps[src]) - M.T @ Ps[dst] @ M
                    cons.append(0.5 * (X + X.T) >> 0)
            else:
                for k, (src, dst, kind, length, launch) in enumerate(aut.edges):
                    key = (b, kind, length)
                    if key not in lifted_cache:
                        lifted_cache[key] = lifted(
                            kind,
                            length,
                            S,
                            G,
                            loops.ES[b],
                            loops.EG[b],
                            loops.Q[b],
                            sigma,
                            self.method,
                        )
                    R0, Rend, Cs = lifted_cache[key]
                    par = self.c_launch if launch else self.c_step
                    Y = par * (self.const[k] * (R0.T @ Ps[src] @ R0)) - Rend.T @ Ps[dst] @ Rend
                    Y = Y - sum(self.tau[k][i] * Cs[i] for i in range(Cs.shape[0]))
                    cons.append(0.5 * (Y + Y.T) >> 0)
        self.problem = cp.Problem(cp.Minimize(0), cons)
        self.solves = 0
        self.seconds = 0.0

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
        """Solve, re-check; ``None`` if infeasible, failed, or rejected by the re-check."""
        self.c_step.value = float(c_step)
        self.c_launch.value = float(c_launch)
        t0 = time.perf_counter()
        try:
            ok, _status, _dt = lmi.solve(
                self.problem, self.solver, what=f"{self.aut.family} episode certificate"
            )
        except lmi.SolverError:
            ok = False  # numerical failure near the feasibility boundary: not certified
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


# ---------------------------------------------------------------------------- re-check
def recheck(cert: EpisodeCertificate) -> np.ndarray:
    """Independent numpy re-check: ``μ_e`` per edge (``inf`` if some ``P`` is not ≻ 0)."""
    P = 0.5 * (cert.P + np.swapaxes(cert.P, -1, -2))
    if np.min(np.linalg.eigvalsh(P)) <= 0:
        return np.full(len(cert.edges), np.inf)
    src = np.array([e[0] for e in cert.edges])
    dst = np.array([e[1] for e in cert.edges])
    if not any_sigma(cert.sigma):
        mus = np.empty(len(cert.edges))
        kinds = np.array([e[2] for e in cert.edges])
        lens = np.array([e[3] for e in cert.edges])
        g_sel = kinds == "G"
        if g_sel.any():
            mus[g_sel] = pnorm_sq(cert.G[None], P[dst[g_sel]], P[src[g_sel]])
        for length in np.unique(lens[~g_sel]):
            sel = (~g_sel) & (lens == length)
            M = power(cert.S[None], int(length))[0]
            mus[sel] = pnorm_sq(M[None], P[dst[sel]], P[src[sel]])
        return mus
    tau = np.maximum(np.asarray(cert.multipliers, dtype=float), 0.0)
    mus = np.empty(len(cert.edges))
    cache: dict = {}
    for k, (s, t, kind, length, _launch) in enumerate(cert.edges):
        if (kind, length) not in cache:
            cache[(kind, length)] = lifted(
                kind, length, cert.S, cert.G, cert.ES, cert.EG, cert.Q, cert.sigma, cert.method
            )
        R0, Rend, Cs = cache[(kind, length)]
        base = Rend.T @ P[t] @ Rend + np.tensordot(tau[k, : Cs.shape[0]], Cs, axes=1)
        mus[k] = min_mu(base, R0.T @ P[s] @ R0)
    return mus


def min_mu(base: np.ndarray, Psrc: np.ndarray, *, hi: float = 1e6) -> float:
    """Smallest ``μ ≥ 0`` with ``base − μ Psrc ⪯ 0`` (bisection on numpy eigenvalues)."""
    scale = max(1.0, float(np.max(np.abs(base))))

    def ok(mu: float) -> bool:
        X = base - mu * Psrc
        return float(np.linalg.eigvalsh(0.5 * (X + X.T))[-1]) <= 1e-13 * scale

    if not ok(hi):
        return math.inf
    if ok(0.0):
        return 0.0
    lo = 0.0
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if ok(mid):
            hi = mid
        else:
            lo = mid
        if hi - lo <= 1e-13 * max(1.0, hi):
            break
    return hi
