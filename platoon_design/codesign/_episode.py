r"""Episode certificates of the event-triggered loop over a dwell class (issue 22.1).

Conventions
-----------
As in :mod:`platoon_design.triggering.modal`: ``H = UΛUᵀ`` (undirected topology), modal
coordinates ``δ̃_j, ẽ_j ∈ Rⁿ`` per distinct eigenvalue ``λ_j``, the static rule (21)
aggregated to ``‖e‖² ≤ σ‖q̂‖²`` (implied by the per-vehicle rules; ``q̂_j = −λ_j(δ̃_j + ẽ_j)``),
every follower attacked with ``K_g`` on attacked steps, control recomputed every step. One
step of mode ``j`` is ``δ̃⁺ = S_jδ̃ + E_jẽ`` on safe steps (``S_j = A − λ_jBK``,
``E_j = −λ_jBK``) and ``δ̃⁺ = G_jδ̃ + F_jẽ`` on attacked ones (``K_g``). The class is
``D(a, g)`` (:class:`~platoon_design.attacks.DwellTime`): attacks of at most ``a`` steps,
gaps of at least ``g``.

The certificate
---------------
A clock (phase) automaton holds every schedule of ``D(a, g)``: nodes ``A_1 … A_a`` (``k``
steps into the current attack), ``S_1 … S_{g−1}`` (``k`` safe steps since it ended) and ``R``
(``≥ g`` safe steps: an attack may start); edges ``R→R``, ``S_k→S_{k+1}``, ``S_{g−1}→R``,
``A_k→S_1`` (safe steps) and ``R→A_1``, ``A_k→A_{k+1}`` (attacked steps). Every schedule is
a path from ``R``. The certificate is one quadratic per **mode and node**,
``V_q = Σ_j δ̃_jᵀP_{q,j}δ̃_j`` (an attacked-phase and a safe-phase quadratic per mode at every
clock value, so the jumps at the phase switches ``R→A_1`` and ``A_k→S_1`` are the edges'
own conditions), with, on every edge ``e = (q → q')`` of map ``[M E]`` and every mode,

``[M_j E_j]ᵀP_{q',j}[M_j E_j] − c·diag(P_{q,j}, 0) + τ_e C_j ⪯ 0``,
``C_j = σλ_j²[I I]ᵀ[I I] − diag(0, I)``,

one multiplier ``τ_e ≥ 0`` per edge **shared by the modes** (the aggregated rule is one
constraint per step). Summed over the modes, ``V_{q'}(δ⁺) ≤ c·V_q(δ)`` on every step of every
admissible schedule, for every admissible trigger error: **every schedule of D(a, g)
converges**, ``V`` by at least ``c^{a+g}`` over a period of the worst length (``a`` attacked,
``g`` safe steps), the **certified decay per period**. The one-step certificate of
:func:`~platoon_design.triggering.modal.certify_modal` is a special case (after a rescaling
of the nodes along the clock), so this one certifies every class it does.

Numerics and re-check
---------------------
The LMIs are assembled with numpy and handed to Clarabel directly (margin form: ``max t``,
``t ≤ 1``, ``P ⪰ tI``, each LMI ``⪯ −tI``; ``e = √σ ê`` for conditioning). Certified iff the
numpy re-check passes: :func:`contractions` recomputes, for the stored ``P`` and ``τ``, the
smallest ``μ_e`` with the edge condition at ``c = μ_e`` for every mode (Schur complement on
the error block, generalised eigenvalue against ``P_{q,j}``), and
:class:`DwellEpisodeCertificate` refuses to exist unless ``max_e μ_e < 1``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .. import _serial
from ..errors import CertificateSearchError, SolverError

__all__ = [
    "DwellEpisodeCertificate",
    "certify_dwell_episode",
    "contractions",
    "dwell_edges",
    "mode_maps",
]

#: Per-step contraction asked of the solver in the σ-bisection (the re-check decides).
THETA = 1e-6


def dwell_edges(a: int, g: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(src, dst, attacked)`` of the clock automaton of ``D(a, g)`` (module docstring).

    Nodes: ``0`` is ``R``, ``1 … a`` are ``A_1 … A_a``, ``a + k`` is ``S_k`` (``k < g``).
    """
    R, A = 0, lambda k: k
    S = lambda k: a + k  # noqa: E731
    edges = [(R, R, False), (R, A(1), True)]
    edges += [(A(k), A(k + 1), True) for k in range(1, a)]
    first = S(1) if g > 1 else R
    edges += [(A(k), first, False) for k in range(1, a + 1)]
    edges += [(S(k), S(k + 1), False) for k in range(1, g - 1)]
    if g > 1:
        edges.append((S(g - 1), R, False))
    src, dst, att = (np.array(x) for x in zip(*edges, strict=True))
    return src.astype(int), dst.astype(int), att.astype(bool)


def mode_maps(lambdas, A, B, K, Kg) -> tuple[np.ndarray, ...]:
    """``(S, E, G, F)`` per mode, each ``(m, n, n)``: the safe and attacked steps' maps."""
    lam = np.asarray(lambdas, dtype=float)[:, None, None]
    BK, BKg = B @ np.asarray(K, dtype=float), B @ np.asarray(Kg, dtype=float)
    return A[None] - lam * BK[None], -lam * BK[None], A[None] - lam * BKg[None], -lam * BKg[None]


def _gen_max(X, P) -> np.ndarray:
    """``λ_max(P⁻¹X)`` per leading index for symmetric ``X`` and ``P ≻ 0`` (``inf`` otherwise)."""
    P = 0.5 * (P + np.swapaxes(P, -1, -2))
    X = 0.5 * (X + np.swapaxes(X, -1, -2))
    out = np.full(P.shape[:-2], math.inf)
    w = np.linalg.eigvalsh(P)
    ok = np.all(w > 0, axis=-1) & np.all(np.isfinite(X), axis=(-1, -2))
    if ok.any():
        L = np.linalg.cholesky(P[ok])
        Li = np.linalg.inv(L)
        Y = Li @ X[ok] @ np.swapaxes(Li, -1, -2)
        out[ok] = np.linalg.eigvalsh(0.5 * (Y + np.swapaxes(Y, -1, -2)))[..., -1]
    return out


def contractions(P, tau, *, lambdas, A, B, K, Kg, sigma, max_attack, min_gap) -> np.ndarray:
    """Re-checked ``μ_e`` per edge (numpy): the smallest ``c`` with the edge condition for
    every mode at the stored ``P`` (m, nodes, n, n) and ``τ`` (edges,) (``inf`` where the
    error block is not negative definite)."""
    src, dst, att = dwell_edges(max_attack, min_gap)
    S, E, G, F = mode_maps(lambdas, A, B, K, Kg)
    lam = np.asarray(lambdas, dtype=float)
    n = A.shape[0]
    I = np.eye(n)
    M = np.where(att[:, None, None, None], G[None], S[None])  # (edges, m, n, n)
    Ee = np.where(att[:, None, None, None], F[None], E[None])
    Pd = np.swapaxes(P[:, dst], 0, 1)  # (edges, m, n, n)
    Ps = np.swapaxes(P[:, src], 0, 1)
    t = np.asarray(tau, dtype=float)[:, None, None, None]
    l2 = (sigma * lam**2)[None, :, None, None]
    MT, ET = np.swapaxes(M, -1, -2), np.swapaxes(Ee, -1, -2)
    X11 = MT @ Pd @ M + t * l2 * I
    X12 = MT @ Pd @ Ee + t * l2 * I
    X22 = ET @ Pd @ Ee + t * (l2 - 1.0) * I
    X22 = 0.5 * (X22 + np.swapaxes(X22, -1, -2))
    out = np.full(src.size, math.inf)
    neg = np.all(np.linalg.eigvalsh(X22) < 0, axis=(-1, -2))
    if sigma == 0:  # no error enters (τ irrelevant): the plain generalised eigenvalue
        mu = _gen_max(MT @ Pd @ M, Ps).max(axis=1)
        return mu
    if neg.any():
        X12n, X22n = X12[neg], X22[neg]
        Sc = X11[neg] - X12n @ np.linalg.solve(X22n, np.swapaxes(X12n, -1, -2))
        out[neg] = _gen_max(Sc, Ps[neg]).max(axis=1)
    return out


@dataclass(frozen=True, eq=False)
class DwellEpisodeCertificate(_serial.Record):
    """A re-checked clock-automaton certificate of ``D(a, g)`` at ``σ`` (module docstring).

    Attributes
    ----------
    max_attack, min_gap : int
        The class ``D(a, g)``.
    sigma : float
        Static threshold covered.
    lambdas : ndarray (m,)
        Distinct eigenvalues of ``H`` (ascending).
    A, B : ndarray
        The vehicle model's ``x⁺ = Ax + Bu``.
    K, Kg : ndarray (1, n)
        Gain on safe and on attacked steps.
    P : ndarray (m, a + g, n, n)
        One quadratic per mode and automaton node.
    tau : ndarray (2a + g,)
        Multiplier of the aggregated rule per edge (shared by the modes).
    step_factor : float
        Re-checked ``c = max_e μ_e``: ``V_{q'}(δ⁺) ≤ c·V_q(δ)`` on every step.
    period_decay : float
        ``c^{a+g}``: the certified factor of ``V`` over a period of the worst length.

    Raises
    ------
    CertificateSearchError
        On construction (also from :meth:`from_dict`) when the numpy re-check gives
        ``c ≥ 1`` or disagrees with a stored ``step_factor``.
    """

    max_attack: int
    min_gap: int
    sigma: float
    lambdas: np.ndarray = field(repr=False)
    A: np.ndarray = field(repr=False)
    B: np.ndarray = field(repr=False)
    K: np.ndarray = field(repr=False)
    Kg: np.ndarray = field(repr=False)
    P: np.ndarray = field(repr=False)
    tau: np.ndarray = field(repr=False)
    step_factor: float = math.nan
    period_decay: float = math.nan

    def __post_init__(self) -> None:
        for name in ("lambdas", "A", "B", "K", "Kg", "P", "tau"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=float))
        a, g = int(self.max_attack), int(self.min_gap)
        m, n = self.lambdas.size, self.A.shape[0]
        n_edges = dwell_edges(a, g)[0].size
        if self.P.shape != (m, a + g, n, n) or self.tau.shape != (n_edges,):
            raise CertificateSearchError(
                f"DwellEpisodeCertificate: P has shape {self.P.shape} and tau {self.tau.shape}; "
                f"expected {(m, a + g, n, n)} and {(n_edges,)} for D({a}, {g})",
                condition="episode certificate re-check",
            )
        c = float(np.max(self.verify())) if np.all(self.tau >= 0) else math.inf
        if not (math.isfinite(c) and c < 1.0):
            raise CertificateSearchError(
                f"DwellEpisodeCertificate: the numpy re-check gives a step factor {c:.9g} "
                f">= 1 for D({a}, {g}) at sigma={self.sigma:.6g}",
                condition="episode certificate re-check",
            )
        for name, value in (("step_factor", c), ("period_decay", c ** (a + g))):
            stored = getattr(self, name)
            if math.isnan(stored):
                object.__setattr__(self, name, value)
            elif not math.isclose(stored, value, rel_tol=1e-9, abs_tol=0.0):
                raise CertificateSearchError(
                    f"DwellEpisodeCertificate: stored {name}={stored!r} is not the "
                    f"recomputed {value!r}",
                    condition="episode certificate re-check",
                )

    def verify(self) -> np.ndarray:
        """``μ_e`` per edge recomputed from the stored maps and matrices (numpy only)."""
        return contractions(
            self.P, self.tau, lambdas=self.lambdas, A=self.A, B=self.B, K=self.K, Kg=self.Kg,
            sigma=self.sigma, max_attack=self.max_attack, min_gap=self.min_gap,
        )  # fmt: skip

    def __repr__(self) -> str:
        return (
            f"DwellEpisodeCertificate(D({self.max_attack}, {self.min_gap}), "
            f"sigma={self.sigma:.6g}, modes={self.lambdas.size}, "
            f"step_factor={self.step_factor:.9g}, period_decay={self.period_decay:.6g})"
        )


# ---------------------------------------------------------------------------- the solve
def _sym_basis(n: int) -> np.ndarray:
    out = []
    for j in range(n):
        for i in range(j + 1):
            E = np.zeros((n, n))
            E[i, j] = E[j, i] = 1.0
            out.append(E)
    return np.array(out)


def _svec(M: np.ndarray) -> np.ndarray:
    k = M.shape[-1]
    iu, ju = np.triu_indices(k)
    order = np.lexsort((iu, ju))  # upper triangle by columns
    iu, ju = iu[order], ju[order]
    S = 0.5 * (M + np.swapaxes(M, -1, -2))
    return S[..., iu, ju] * np.where(iu == ju, 1.0, math.sqrt(2.0))


def _solve(lam, A, B, K, Kg, a, g, sigma, c):
    """``(P, τ)`` of the margin problem (module docstring), or ``None`` (no positive margin).

    Raises
    ------
    SolverError
        Clarabel raised or returned a status other than ``Solved`` / ``AlmostSolved`` (the
        problem is feasible and bounded by construction).
    """
    import clarabel
    import scipy.sparse as sp

    src, dst, att = dwell_edges(a, g)
    nE, nQ, m, n = src.size, a + g, lam.size, A.shape[0]
    S, E, G, F = mode_maps(lam, A, B, K, Kg)
    pos = sigma > 0
    s = math.sqrt(sigma)
    k = 2 * n if pos else n
    d, basis = k * (k + 1) // 2, _sym_basis(n)
    nb, dp = basis.shape[0], n * (n + 1) // 2
    # W_j = [M_j, √σ E_j] per type; the coefficient of p_dst: svec(W_jᵀ E_b W_j) (m, nb, d)
    coef_dst, coef_tau = {}, None
    for typ, (M, Ee) in (("S", (S, E)), ("G", (G, F))):
        W = np.concatenate([M, s * Ee], axis=2) if pos else M
        WT = np.swapaxes(W, -1, -2)
        coef_dst[typ] = _svec(WT[:, None] @ basis[None] @ W[:, None])
    if pos:  # C'_j = λ²[I √σI; √σI σI] − diag(0, I)  (e = √σ ê, τ' = στ)
        I = np.eye(n)
        Cj = []
        for lj in lam:
            Cj.append(
                np.block([[lj**2 * I, lj**2 * s * I], [lj**2 * s * I, lj**2 * sigma * I - I]])
            )
        coef_tau = _svec(np.array(Cj))  # (m, d)
    Z = np.zeros((nb, k, k))
    Z[:, :n, :n] = basis
    coef_src = -c * _svec(Z)  # (nb, d) mode independent
    svI, svIp = _svec(np.eye(k)), _svec(np.eye(n))
    # variables x = [t, τ_0..τ_{E-1}, p(j, q, b)]
    ntau = nE if pos else 0
    off = 1 + ntau
    nvar = off + m * nQ * nb

    def pcol(j, q):
        return off + (j * nQ + q) * nb

    R_, C_, V_ = [np.array([0])], [np.array([0])], [np.array([1.0])]  # 1 − t ≥ 0
    b_parts = [np.array([1.0])]
    r = 1
    if pos:  # τ ≥ 0
        R_.append(np.arange(1, 1 + nE))
        C_.append(np.arange(1, 1 + nE))
        V_.append(-np.ones(nE))
        b_parts.append(np.zeros(nE))
        r += nE
    n_nonneg = r
    # P_{j,q} − tI ⪰ 0
    jj, qq = np.meshgrid(np.arange(m), np.arange(nQ), indexing="ij")
    jj, qq = jj.ravel(), qq.ravel()
    base = r + np.arange(jj.size) * dp
    sv_basis = _svec(basis)
    for bidx in range(nb):
        nz = np.flatnonzero(sv_basis[bidx])
        R_.append((base[:, None] + nz[None]).ravel())
        C_.append(np.repeat(pcol(jj, qq) + bidx, nz.size))
        V_.append(np.tile(-sv_basis[bidx][nz], jj.size))
    nz = np.flatnonzero(svIp)
    R_.append((base[:, None] + nz[None]).ravel())
    C_.append(np.zeros(base.size * nz.size, dtype=int))
    V_.append(np.tile(svIp[nz], base.size))
    r += jj.size * dp
    b_parts.append(np.zeros(jj.size * dp))
    # edge LMIs: −L ⪰ 0 with L = Wᵀ P_dst W − c·diag(P_src, 0) + τ C + tI; b − Ax = svec(−L)
    ee, mm = np.meshgrid(np.arange(nE), np.arange(m), indexing="ij")
    ee, mm = ee.ravel(), mm.ravel()
    rows = r + np.arange(ee.size)[:, None] * d + np.arange(d)[None]  # (E·m, d)
    for bidx in range(nb):
        cd = np.where(att[ee][:, None], coef_dst["G"][mm, bidx], coef_dst["S"][mm, bidx])
        R_.append(rows.ravel())
        C_.append(np.repeat(pcol(mm, dst[ee]) + bidx, d))
        V_.append(cd.ravel())
        R_.append(rows.ravel())
        C_.append(np.repeat(pcol(mm, src[ee]) + bidx, d))
        V_.append(np.tile(coef_src[bidx], ee.size))
    if pos:
        R_.append(rows.ravel())
        C_.append(np.repeat(1 + ee, d))
        V_.append(coef_tau[mm].ravel())
    R_.append(rows.ravel())
    C_.append(np.zeros(rows.size, dtype=int))
    V_.append(np.tile(svI, ee.size))
    r += ee.size * d
    b_parts.append(np.zeros(ee.size * d))
    Amat = sp.csc_array(
        (np.concatenate(V_), (np.concatenate(R_), np.concatenate(C_))), shape=(r, nvar)
    )
    Amat.sum_duplicates()
    cones = [clarabel.NonnegativeConeT(n_nonneg)]
    cones += [clarabel.PSDTriangleConeT(n)] * jj.size
    cones += [clarabel.PSDTriangleConeT(k)] * ee.size
    q = np.zeros(nvar)
    q[0] = -1.0
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    try:
        sol = clarabel.DefaultSolver(
            sp.csc_array((nvar, nvar)), q, Amat, np.concatenate(b_parts), cones, settings
        ).solve()
    except Exception as exc:  # a solver fault is no answer: typed, never "not certified"
        raise SolverError(f"Clarabel failed on the dwell episode certificate: {exc}") from exc
    status = str(sol.status)
    if status not in ("Solved", "AlmostSolved"):
        # the margin problem is feasible and bounded by construction: anything else is a fault
        raise SolverError(
            f"Clarabel returned status {status!r} on the dwell episode certificate "
            f"(sigma={sigma:.6g}, step factor {c:.9g})"
        )
    x = np.asarray(sol.x, dtype=float)
    if not (np.all(np.isfinite(x)) and x[0] > 0):
        return None
    P = np.einsum("jqb,bxy->jqxy", x[off:].reshape(m, nQ, nb), basis)
    tau = np.maximum(x[1 : 1 + nE], 0.0) * (1.0 / sigma if pos else 0.0)
    if not pos:
        tau = np.zeros(nE)
    return P, tau


def _distinct(lam) -> np.ndarray:
    lam = np.sort(np.real(np.asarray(lam, dtype=complex)).astype(float))
    keep = np.concatenate([[True], np.diff(lam) > 1e-10 * max(1.0, float(lam[-1]))])
    return lam[keep]


def certify_dwell_episode(topology, K, Kg, *, max_attack: int, min_gap: int, sigma: float,
                          model, step_factor: float = 1.0 - THETA):  # fmt: skip
    """The certificate of ``D(a, g)`` at ``σ`` with per-step factor ``c`` asked of the solver,
    or ``None`` (not found, or refuted by the numpy re-check).

    Parameters
    ----------
    topology : Topology
        Undirected (symmetric ``H``).
    K, Kg : array_like (1, n)
        Gain on safe and on attacked steps.
    max_attack, min_gap : int
    sigma : float
    model : PlatoonModel
    step_factor : float
        ``c`` of the edge conditions (``< 1``).

    Returns
    -------
    DwellEpisodeCertificate or None

    Raises
    ------
    SolverError
        The solver failed (never read as "not certified").

    Examples
    --------
    >>> from platoon_design import Topology, PlatoonModel
    >>> c = certify_dwell_episode(Topology.bidirectional(3), [[0.3, 1.0]], [[0.3, 3.25]],
    ...                           max_attack=12, min_gap=88, sigma=1e-3, model=PlatoonModel())
    >>> c.period_decay < 1
    True
    """
    lam = _distinct(topology.eigenvalues)
    K = np.asarray(K, dtype=float).reshape(1, -1)
    Kg = np.asarray(Kg, dtype=float).reshape(1, -1)
    a, g = int(max_attack), int(min_gap)
    out = _solve(lam, model.A, model.B, K, Kg, a, g, float(sigma), float(step_factor))
    if out is None:
        return None
    P, tau = out
    try:
        return DwellEpisodeCertificate(
            max_attack=a, min_gap=g, sigma=float(sigma), lambdas=lam, A=model.A, B=model.B,
            K=K, Kg=Kg, P=P, tau=tau,
        )  # fmt: skip
    except CertificateSearchError:
        return None
