r"""An ``N``-independent triggering certificate for a predecessor string (issue 20.2).

A *string* is a directed topology whose ``H``, in topological order, is lower bidiagonal:
follower ``i`` hears only vehicle ``i − 1`` (the first follower the leader) — predecessor
following (PF, ``H_ii = 1``) and predecessor–leader following (PLF, ``H_11 = 1``,
``H_ii = 2``: the leader enters the diagonal only). Any other directed graph keeps the dense
``2nN×2nN`` route of :mod:`.sprocedure` and its ``ResourceLimitError`` beyond ``n·N > 96``.

The argument
------------
With the gain design's diagonal weighting ``V = Σ_i ε^{2i} δ_iᵀPδ_i`` and the scaled
variables ``x_i = ε^i(δ_i, e_i)`` (``H̃ = SHS⁻¹``: row ``i`` is ``(ε·H_{i,i−1}, H_ii)``, see
:func:`._graph_weight._graph_part`), the per-vehicle S-procedure quantity

``V⁺ − (1 − α)V + Σ_i ε^{2i}κ_i(σ|q̂_i|² − |e_i|²) = Σ_i φ_i(x_{i−1}, x_i)``  (``x_0 = 0``)

is a sum of terms that each couple only two neighbours: ``δ_i⁺ = Aδ_i − BK q_i`` with
``q_i = H̃_ii(δ̃_i + ẽ_i) + H̃_{i,i−1}(δ̃_{i−1} + ẽ_{i−1})``. For ``i ≥ 2`` every ``φ_i`` is the
same quadratic form ``φ`` on ``R^{4n}`` (uniform ``κ``, one gain), and ``φ_1 = φ_head`` on
``R^{2n}``. If a storage ``R ⪰ 0`` (``2n×2n``) and ``t > 0`` satisfy

``φ(a, b) + bᵀRb − aᵀRa ≤ −t(|a|² + |b|²)``  (the chain LMI, ``4n×4n``) and
``φ_head(b) + bᵀRb ≤ −t|b|²``  (the head LMI, ``2n×2n``),

the sum telescopes: ``Σ_i φ_i ≤ −x_1ᵀRx_1 + Σ_{i≥2}(x_{i−1}ᵀRx_{i−1} − x_iᵀRx_i) − t|x|²
= −x_NᵀRx_N − t|x|² < 0`` for every ``x ≠ 0`` **and every N**. This is the per-vehicle
S-procedure certificate of :mod:`.sprocedure` with uniform multipliers (per unit weight), so it
is stored as one (``multipliers="per_vehicle"``, ``κ_i = κ``) and its ``α`` is never larger
than the dense route's (which also optimises ``κ_i`` per vehicle and needs no storage). At
``σ = 0`` with the static rule the ``e`` part drops out and ``x_i = ε^iδ_i``; the dynamic rule
only confines ``κ`` to its band (the ``μ_i`` decouple), as in the dense route.

The re-check
------------
The solver's point is re-checked with numpy twice: the chain and head LMIs with the returned
``R`` (``rel_max_eig``, a ``6n×6n`` block diagonal), and, independently of ``R`` and of the
solver's coordinates, the **whole string**: the ``2nN×2nN`` matrix ``Σ_i E_iᵀΦ_iE_i`` of the
stored ``(P, κ_i)`` in the scaled original coordinates is block tridiagonal, assembled banded
(lower bandwidth ``4n − 1``) and its largest eigenvalue (after the equilibration of
:func:`platoon_design.lmi.rel_max_eig`) is decided by a banded Cholesky factorisation of its
negative (LAPACK ``pbtrf``, ``O(N)``) and sized, relative to its Gershgorin bound, by
bisection on shifted factorisations. :func:`string_max_eig`
is the re-check of :func:`~platoon_design.triggering.certificates.recheck` (and so of
``TriggeringDesign.from_dict``) for a string with ``n·N > 96``.
"""

from __future__ import annotations

import math

import cvxpy as cp
import numpy as np
import scipy.linalg as sla

from ..errors import InfeasibleDesignError, ResourceLimitError, SolverError
from ..gains.synthesis import GainDesign
from ._graph_weight import _graph_part
from .limits import _attacked_gain
from .sprocedure import _DIRECTED_DENSE_NX, _Family, decrease_block

__all__: list[str] = []


# ---------------------------------------------------------------------------- structure
def string_rows(gd: GainDesign):
    """``(order, diag, sub)`` of the scaled ``H̃`` in topological order when the topology is
    a string (lower bidiagonal there), else ``None``. ``sub[0] = 0`` (the leader).

    Examples
    --------
    >>> from platoon_design import Topology, design_gains
    >>> order, diag, sub = string_rows(design_gains(Topology.predecessor_leader_following(3)))
    >>> order.tolist(), diag.tolist(), bool(sub[0] == 0 and (sub[1:] < 0).all())
    ([0, 1, 2], [1.0, 2.0, 2.0], True)
    >>> string_rows(design_gains(Topology.two_predecessor_following(4))) is None
    True
    """
    top = gd.topology
    if not top.directed or top.topological_order is None:
        return None
    g = _graph_part(gd)
    if g["kind"] != "diagonal":
        return None
    order = np.asarray(top.topological_order, dtype=np.int64)
    Hp = g["H"][np.ix_(order, order)]
    n = top.n
    diag = np.diag(Hp).copy()
    sub = np.zeros(n)
    if n > 1:
        sub[1:] = np.diag(Hp, -1)
    rest = Hp - np.diag(diag) - np.diag(sub[1:], -1)
    if np.count_nonzero(rest) or not np.all(diag > 0):
        return None
    return order, diag, sub


def _uniform(gd: GainDesign, attack) -> bool:
    """One chain LMI serves every follower ``i ≥ 2``: same row of ``H̃``, same gain."""
    rows = string_rows(gd)
    if rows is None:
        return False
    _, diag, sub = rows
    if gd.topology.n > 2 and not (np.ptp(diag[1:]) == 0 and np.ptp(sub[1:]) == 0):
        return False
    if attack is not None:
        mask = attack.target_mask(gd.topology.n)
        if mask.any() and not mask.all():
            return False
    return True


def use_chain(gd: GainDesign, attack, multipliers: str) -> bool:
    """The chain route: a string beyond the dense limit, one gain, per-vehicle multipliers."""
    nx = int(gd.model.A.shape[0])
    top = gd.topology
    return (
        top.directed
        and multipliers == "per_vehicle"
        and top.n * nx > _DIRECTED_DENSE_NX
        and _uniform(gd, attack)
    )


def banded_recheck_applies(gd: GainDesign, multipliers: str) -> bool:
    """The banded whole-string re-check applies (any per-vehicle ``κ_i``, any gains)."""
    nx = int(gd.model.A.shape[0])
    return (
        gd.topology.directed
        and multipliers == "per_vehicle"
        and gd.topology.n * nx > _DIRECTED_DENSE_NX
        and string_rows(gd) is not None
    )


# ---------------------------------------------------------------------------- whole string
def string_max_eig(
    gd: GainDesign,
    P: np.ndarray,
    kappa: np.ndarray,
    sigma: float,
    rate: float,
    *,
    gains: np.ndarray | None = None,
    e_free: bool = False,
) -> float:
    """Relative ``λ_max`` of the whole string's S-procedure matrix (negative = holds).

    ``Σ_i [ |Aδ̃_i − BK_i q_i|²_P − rate·|δ̃_i|²_P + κ_i(σ|q_i|² − |ẽ_i|²) ]`` with
    ``q_i = H̃_ii(δ̃_i + ẽ_i) + H̃_{i,i−1}(δ̃_{i−1} + ẽ_{i−1})`` as a quadratic form in
    ``(x_1, …, x_N)``, ``x_i = (δ̃_i, ẽ_i)`` (``δ̃_i`` only when ``e_free``), built banded
    (never ``2nN×2nN`` dense). ``P`` is the reported ``n×n`` matrix, ``kappa`` the stored
    per-unit-weight multipliers (natural labels), ``gains`` ``(N, m, n)`` the follower gains
    (default: every follower ``gd.K``).
    """
    rows = string_rows(gd)
    if rows is None:
        raise ValueError("topology: the banded re-check needs a string (lower bidiagonal H)")
    order, h, s = rows
    model = gd.model
    A, B = np.asarray(model.A, float), np.asarray(model.B, float)
    n, N = A.shape[0], gd.topology.n
    if gains is None:
        gains = np.broadcast_to(gd.K, (N, *gd.K.shape))
    BK = np.einsum("ij,vjk->vik", B, np.asarray(gains, float)[order])  # (N, n, n)
    kap = np.broadcast_to(np.asarray(kappa, float), (N,))[order]
    eye = np.eye(n)
    # v = [δ_{i−1}, e_{i−1}, δ_i, e_i]
    sb, hb = s[:, None, None], h[:, None, None]
    Z = np.concatenate([-sb * BK, -sb * BK, A[None] - hb * BK, -hb * BK], axis=2)
    U = np.concatenate([sb * eye, sb * eye, hb * eye, hb * eye], axis=2)
    Ed = np.zeros((n, 4 * n))
    Ed[:, 2 * n : 3 * n] = eye
    Ee = np.zeros((n, 4 * n))
    Ee[:, 3 * n :] = eye
    Phi = np.swapaxes(Z, 1, 2) @ P[None] @ Z - rate * (Ed.T @ P @ Ed)[None]
    Phi = Phi + kap[:, None, None] * (sigma * np.swapaxes(U, 1, 2) @ U - (Ee.T @ Ee)[None])
    if e_free:
        keep = np.r_[0:n, 2 * n : 3 * n]
        Phi = Phi[:, keep][:, :, keep]
    q = Phi.shape[1] // 2
    aa, ba, bb = Phi[:, :q, :q], Phi[:, q:, :q], Phi[:, q:, q:]
    diagb = bb.copy()
    diagb[:-1] += aa[1:]  # x_i also appears as the "previous" vehicle of follower i + 1
    dim = q * N
    # lower band storage: band[k, j] = M[j + k, j], k = 0 … 2q − 1
    band = np.zeros((2 * q, dim))
    r, c = np.meshgrid(np.arange(q), np.arange(q), indexing="ij")
    base = (np.arange(N) * q)[:, None, None]
    R_, C_ = base + r, base + c
    low = r >= c
    band[(R_ - C_)[:, low], C_[:, low]] = diagb[:, low]
    if N > 1:  # block (i, i−1) = Phi_i[x_i, x_{i−1}]
        Ro, Co = base[1:] + r, base[:-1] + c
        band[(Ro - Co).ravel(), Co.ravel()] = ba[1:].ravel()
    d = np.abs(band[0])
    d = np.where(d > 0, 1.0 / np.sqrt(np.where(d > 0, d, 1.0)), 1.0)
    for k in range(2 * q):  # the equilibration D M D of rel_max_eig (2q bands, not vehicles)
        band[k, : dim - k] *= d[k:] * d[: dim - k]
    if not np.all(np.isfinite(band)):
        return math.inf
    return _rel_max_eig_banded(band)


def _definite_below(band: np.ndarray, s: float) -> bool:
    """``sI − M ≻ 0`` (banded Cholesky, backward stable): exactly when ``λ_max(M) < s``."""
    ab = -band
    ab[0] = ab[0] + s
    try:
        sla.cholesky_banded(ab, lower=True, check_finite=False)
    except np.linalg.LinAlgError:
        return False
    return True


def _rel_max_eig_banded(band: np.ndarray, rel: float = 1e-3) -> float:
    """``λ_max(M)/g`` of a symmetric banded ``M`` (lower storage), ``g`` its Gershgorin bound
    (``≥ ‖M‖₂``). The sign is decided exactly, by one Cholesky factorisation of ``−M``; the
    magnitude by geometric bisection on definiteness to relative ``rel`` (``O(N b²)`` per
    step, about 15 steps; a value below ``10⁻¹⁶`` in magnitude is reported as ``∓10⁻¹⁶``)."""
    dim = band.shape[1]
    absrow = np.abs(band).sum(axis=0)
    for k in range(1, band.shape[0]):  # the upper triangle's entries of each row
        absrow[k:] += np.abs(band[k, : dim - k])
    g = float(absrow.max())
    if not g > 0:
        return 0.0
    neg = _definite_below(band, 0.0)
    lo, hi = 1e-16, 1.0  # |λ_max|/g ∈ [lo, hi]
    while hi > lo * (1 + rel):
        mid = math.sqrt(lo * hi)
        # negative λ_max: is λ_max < −mid·g?  positive: is λ_max < mid·g?
        below = _definite_below(band, (-mid if neg else mid) * g)
        if neg:
            lo, hi = (mid, hi) if below else (lo, mid)
        else:
            lo, hi = (lo, mid) if below else (mid, hi)
    return -lo if neg else hi


def recheck_string(gd: GainDesign, attack, c, sp_sigma: float, rho, vartheta, theta) -> dict:
    """``decay_max_eig`` (and ``growth_max_eig``) of a stored certificate, banded."""
    P = 0.5 * (np.asarray(c.P, float) + np.asarray(c.P, float).T)
    N = gd.topology.n
    e_free = c.scheme == "static" and c.sigma == 0
    out = {
        "decay_max_eig": string_max_eig(
            gd, P, c.multipliers_decay, c.sigma, 1.0 - c.alpha, e_free=e_free
        ),
        "num_blocks": 1,
    }
    if attack is not None and c.gamma is not None:
        mask = attack.target_mask(N)
        Kg = _attacked_gain(attack, gd.K)
        gains = np.where(mask[:, None, None], Kg[None], gd.K[None])
        out["growth_max_eig"] = string_max_eig(
            gd, P, c.multipliers_growth, c.sigma, 1.0 + c.gamma, gains=gains, e_free=e_free
        )
    return out


# ---------------------------------------------------------------------------- the family
class _ChainFamily(_Family):
    """The chain and head LMIs (``4n×4n`` and ``2n×2n``, any ``N``) with the interface of
    :class:`.sprocedure._Family`, so that every search of :mod:`.search` runs on it."""

    chain = True

    def __init__(
        self, gd, attack, multipliers, scheme, rho, vartheta, theta, solver, *, weighting=None
    ):
        if weighting is not None:
            raise ValueError("weighting: the chain route uses the gain design's weighting")
        if not _uniform(gd, attack):
            raise ResourceLimitError(
                "topology: the chain certificate needs a string (lower bidiagonal H in "
                "topological order) whose followers 2..N share one row of H and one gain"
            )
        self.gd, self.attack, self.kind, self.scheme = gd, attack, "per_vehicle", scheme
        self.rho, self.vartheta, self.theta = rho, vartheta, theta
        self.solver = solver
        model, K = gd.model, gd.K
        A, B = model.A, model.B
        self.nx = int(A.shape[0])
        Pref = 0.5 * (gd.P + gd.P.T)
        Pref = Pref / float(np.linalg.eigvalsh(Pref)[-1])
        L = np.linalg.cholesky(Pref).T
        self.L, self.Li = L, np.linalg.inv(L)
        N = gd.topology.n
        full = attack is not None and bool(attack.target_mask(N).any())
        self.gains = {"nom": K}
        if attack is not None:
            self.gains["att"] = _attacked_gain(attack, K) if full else K
        self.graph = {"kind": "diagonal", "C": None}
        _, diag, sub = string_rows(gd)
        d, s = (diag[1], sub[1]) if N > 1 else (diag[0], 0.0)
        # window of two vehicles (a = i − 1, b = i); row a is unused (weight 0); the second
        # window is the head (the first follower, hearing the leader only)
        Hb = np.array([[[1.0, 0.0], [s, d]], [[1.0, 0.0], [0.0, diag[0]]]])
        self.lams, self.m, self.nmult = None, 2, 1
        masks = {k: np.full(2, k == "att") for k in self.gains}  # "att": the attacked gain
        self.data = self._block_data(A, B, K, Hb, masks)
        self.data["rows"] = np.kron(np.array([[0.0], [1.0]]), np.ones((self.nx, 1)))
        self._problems = {}
        self._R = None

    # index sets in the window layout [δ_a, δ_b, e_a, e_b]
    def _idx(self, e_free: bool):
        n = self.nx
        if e_free:
            return np.r_[0:n], np.r_[n : 2 * n], n  # a, b, keep (δ_b) inside the window
        return np.r_[0:n, 2 * n : 3 * n], np.r_[n : 2 * n, 3 * n : 4 * n], n

    def problem(self, joint: bool, e_free: bool = False):
        key = (bool(joint), bool(e_free))
        if key in self._problems:
            return self._problems[key]
        d, nx = self.data, self.nx
        Pt = cp.Variable((nx, nx), symmetric=True, name="P")
        t = cp.Variable(name="t")
        par = {k: cp.Parameter(name=k) for k in ("s", "s2", "wq", "wqs", "wqs2")}
        par["oma"] = cp.Parameter(name="one_minus_alpha")
        par["opg"] = cp.Parameter(name="one_plus_gamma")
        dyn = self.scheme == "dynamic"
        c = None
        if dyn:
            par["hi_d"] = cp.Parameter(name="band_decay")
            par["hi_g"] = cp.Parameter(name="band_growth")
            c = cp.Variable(nonneg=True, name="c")
        W = cp.kron(np.diag([0.0, 1.0]), Pt)  # V of vehicle b only
        cons = [cp.trace(Pt) == nx, t <= 1, Pt >> t * np.eye(nx)]
        taus, Rs = {}, {}
        ia, ib, _ = self._idx(e_free)
        q = ia.size
        Sa = np.eye(4 * nx if not e_free else 2 * nx)[ia]
        Sb = np.eye(4 * nx if not e_free else 2 * nx)[ib]
        for ph in ["nom", "att"] if joint else ["nom"]:
            tau = cp.Variable(1, nonneg=True, name=f"tau_{ph}")
            R = cp.Variable((q, q), symmetric=True, name=f"R_{ph}")
            taus[ph], Rs[ph] = tau, R
            cons.append(R >> 0)
            if e_free:
                cons.append(tau == 0)
            if dyn:
                hi = par["hi_d"] if ph == "nom" else par["hi_g"]
                cons += [tau >= self.vartheta * c, tau <= hi * c]
            rate = par["oma"] if ph == "nom" else par["opg"]
            D = cp.diag(d["rows"] @ tau)
            Ee = d["ILi"].T @ D @ d["ILi"]
            for b in range(2):
                Fd, Fe, G0 = d["Fd"][ph][b], d["Fe"][ph][b], d["G0"][b]
                GG = G0.T @ D @ G0
                M = decrease_block(Fd, Fe, GG, Ee, W, rate, par, e_free=e_free, bmat=cp.bmat)
                if b == 0:
                    M = M + Sb.T @ R @ Sb - Sa.T @ R @ Sa
                    k = M.shape[0]
                else:
                    M = Sb @ M @ Sb.T + R
                    k = q
                cons.append(0.5 * (M + M.T) << -t * np.eye(k))
        prob = cp.Problem(cp.Maximize(t), cons)
        entry = {"prob": prob, "P": Pt, "t": t, "par": par, "tau": taus, "c": c, "R": Rs}
        self._problems[key] = entry
        return entry

    def solve(self, joint, sigma_par, alpha, gamma, stats):
        sol = super().solve(joint, sigma_par, alpha, gamma, stats)
        e = self._problems[(bool(joint), bool(self.e_free(sigma_par)))]
        R = {k: v.value for k, v in e["R"].items()}
        if any(v is None or not np.all(np.isfinite(v)) for v in R.values()):
            stats["failures"] += 1
            raise SolverError("the solver returned no finite storage R for the chain LMI")
        sol["R"] = {k: 0.5 * (v + v.T) for k, v in R.items()}
        return sol

    def _certified_rates(self, sol, sp):
        self._R = sol["R"]
        if any(float(np.linalg.eigvalsh(R)[0]) < 0 for R in self._R.values()):
            # R ⪰ 0 within the solver's tolerance: shift it up by its deficit (the storage
            # only has to be PSD; the LMIs are re-evaluated with the shifted R)
            self._R = {
                k: R - min(0.0, float(np.linalg.eigvalsh(R)[0])) * np.eye(R.shape[0])
                for k, R in self._R.items()
            }
        return super()._certified_rates(sol, sp)

    def _windows(self, ph, P, tau, sp, rate):
        """The chain (``4n``/``2n``) and head (``2n``/``n``) blocks at ``rate``, storage included."""
        d = self.data
        ef = self.e_free(sp)
        tau = np.atleast_1d(np.asarray(tau, float))[:1]
        W = np.kron(np.diag([0.0, 1.0]), P)
        Dm = np.diag(d["rows"] @ tau)
        Ee = d["ILi"].T @ Dm @ d["ILi"]
        R = self._R[ph]
        ia, ib, _ = self._idx(ef)
        out = []
        for b in range(2):
            Fd, Fe, G0 = d["Fd"][ph][b], d["Fe"][ph][b], d["G0"][b]
            GG = G0.T @ Dm @ G0
            M = decrease_block(Fd, Fe, GG, Ee, W, rate, sp, e_free=ef, bmat=np.block)
            if b == 0:
                M = M.copy()
                M[np.ix_(ib, ib)] += R
                M[np.ix_(ia, ia)] -= R
            else:
                M = M[np.ix_(ib, ib)] + R
            out.append(0.5 * (M + M.T))
        return out

    def blocks_numeric(self, ph, P, tau, sp, rate, lams=None):
        """The chain and head blocks as one block-diagonal matrix (already decisive)."""
        win, head = self._windows(ph, P, tau, sp, rate)
        return sla.block_diag(win, head)[None], np.kron(np.eye(2), P)

    def decisive(self, M, sp):
        return M

    def exact_rate(self, ph, P, tau, sp, lams=None):
        """Largest ``α`` (``nom``) / smallest ``γ`` (``att``) with both blocks ``⪯ 0``: the
        rate multiplies ``P`` on ``δ_b`` only, so the other rows are eliminated by a Schur
        complement (they must be negative definite) and the rate is a generalised eigenvalue."""
        n = self.nx
        vals = []
        for M, keep in zip(self._windows(ph, P, tau, sp, 1.0), (n, 0), strict=True):
            idx = np.r_[keep : keep + n]
            rest = np.setdiff1d(np.arange(M.shape[0]), idx)
            S = M[np.ix_(idx, idx)]
            if rest.size:
                Crr = M[np.ix_(rest, rest)]
                if np.linalg.eigvalsh(Crr)[-1] >= 0:
                    return -math.inf if ph == "nom" else math.inf
                S = S - M[np.ix_(idx, rest)] @ np.linalg.solve(Crr, M[np.ix_(rest, idx)])
            ev = sla.eigh(0.5 * (S + S.T), P, eigvals_only=True)
            vals.append(-ev[-1] if ph == "nom" else ev[-1])
        return float(min(vals)) if ph == "nom" else float(max(vals))

    # -- the Certificate's multipliers and the whole-string re-check ---------------------
    def finish(self, P, kap_d, kap_g, sigma, alpha, gamma) -> tuple:
        """Per-vehicle multipliers (uniform) and the banded re-check of the whole string."""
        N = self.gd.topology.n
        kap_d = np.full(N, float(np.atleast_1d(kap_d)[0]))
        kap_g = None if kap_g is None else np.full(N, float(np.atleast_1d(kap_g)[0]))
        ef = self.scheme == "static" and sigma == 0
        margins = {
            "string_decay_max_eig": string_max_eig(self.gd, P, kap_d, sigma, 1 - alpha, e_free=ef)
        }
        if kap_g is not None:
            Kg = self.gains["att"]
            margins["string_growth_max_eig"] = string_max_eig(
                self.gd,
                P,
                kap_g,
                sigma,
                1 + gamma,
                gains=np.broadcast_to(Kg, (N, *Kg.shape)),
                e_free=ef,
            )
        bad = {k: v for k, v in margins.items() if not v < 0}
        if bad:
            raise InfeasibleDesignError(
                f"banded re-check of the whole string failed: {bad}",
                condition="certificate re-check",
                details=margins,
            )
        return kap_d, kap_g, margins
