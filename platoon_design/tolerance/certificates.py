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
followers couple the modes: the full ``nN`` maps are used (``n`` states per vehicle). For conditioning, a modal
``σ = 0`` problem is solved in the eigenbasis of the block's safe map (a congruence; the
stored ``P`` are in the original coordinates).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .. import _serial
from ._loops import pnorm_sq, power
from .automata import Automaton, bucket_lattice, budget_automaton, dwell_automaton

__all__ = ["EpisodeCertificate"]

#: Per-step contraction demanded from the solver in the dwell-time class.
THETA = 1e-6
#: A re-checked dwell certificate must contract every edge by at least this margin.
MARGIN = 1e-9
#: Re-exported from :mod:`~platoon_design.tolerance.automata` (their former home).
_AUTOMATA = (Automaton, bucket_lattice, budget_automaton, dwell_automaton)


# ---------------------------------------------------------------------------- certificate
@dataclass(frozen=True, eq=False)
class EpisodeCertificate(_serial.Record):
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
    states : int
        States per vehicle ``n`` (``2`` for the double integrators, ``3`` for the lag
        model): the per-vehicle rows of the full form's trigger rule ``‖e_i‖² ≤ σ‖q̂_i‖²``.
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
    states: int = 2

    # ------------------------------------------------------------ derived
    # ``states`` is written for n ≠ 2 only (the JSON of two-state certificates is unchanged)
    _codec_write = _serial.codec(nan_to_none=("eigenvalue",), omit_default=("states",))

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


def _fmt_sigma(sigma) -> str:
    if isinstance(sigma, np.ndarray):
        return np.array2string(sigma, precision=3)
    return f"{sigma:.3g}"


def _sigma_json(sigma):
    return sigma.tolist() if isinstance(sigma, np.ndarray) else float(sigma)


def any_sigma(sigma) -> bool:
    return bool(np.any(np.asarray(sigma, dtype=float) > 0))


# ---------------------------------------------------------------------------- S-procedure
def lifted(kind: str, length: int, S, G, ES, EG, Q, sigma, method: str, *, states: int = 2):
    """Lifted S-procedure data of an edge of ``length`` steps of one kind.

    ``states``: states per vehicle (full form: the rows ``n·i … n·i + n − 1`` of vehicle
    ``i`` form its rule ``‖e_i‖² ≤ σ_i‖q̂_i‖²``).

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
        nx = int(states)
        if nx < 1 or d % nx:
            raise ValueError(f"states: {nx} does not divide the full form's dimension {d}")
        n = d // nx
        sv = np.broadcast_to(np.asarray(sigma, dtype=float), (n,))
        scale = np.repeat(np.sqrt(sv), nx)
        rows = [np.arange(nx * i, nx * i + nx) for i in range(n)]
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
                kind, length, cert.S, cert.G, cert.ES, cert.EG, cert.Q, cert.sigma, cert.method,
                states=cert.states,
            )  # fmt: skip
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
