r"""SDP relaxation over link weights, and certified Lagrangian bounds from any dual matrix.

Conventions are those of :mod:`~platoon_design.mitigation.bounds` (unit link weights,
``H = L + D`` grounded at the leader, vehicle 0).

**SDP relaxation over link weights** (:func:`sdp_relaxation`): replace the 0/1 link
indicators by weights in ``[0, 1]`` and minimise ``t`` with ``f I ⪯ H(w) ⪯ t I``, the
cut constraints of connectivity, the degree, fan-out and link-count caps. It is a valid
but **weak** bound (a fractional mixture of many trees has a small ``λ_max``; for
``comm_range = 3`` it is ``1.5`` for every ``N`` without a floor, against an optimum
near 4). It is solved with Clarabel (chordal decomposition keeps it fast for banded
``H``); the solver's value is *not* used as a certificate. Instead the dual matrices
``Y ⪰ 0`` (``tr Y = 1``), ``Z ⪰ 0`` and the multipliers are re-checked and inserted in
the Lagrangian

``λ_max(H_E) ≥ ⟨Y, H_E⟩ − ⟨Z, H_E − f I⟩ − Σ multipliers × slacks``,

which is linear in the link indicators; its minimum over the box (or, stronger, over
connected link sets by Kruskal's algorithm with arbitrary signs) is computed exactly.
Only entries of ``Y`` and ``Z`` on the band of ``H`` enter, so positive semi-definiteness
is checked as *completability*: for a banded (chordal) pattern a partial matrix has a
PSD completion iff every ``(b+1)×(b+1)`` diagonal block is PSD (Grone et al., 1984).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from .. import _serial, lmi
from .._checks import check_int, check_real, check_type
from ..errors import SolverError
from .bounds import _safe
from .limits import BandwidthLimits

__all__ = [
    "RelaxationBound",
    "lagrangian_bound",
    "sdp_relaxation",
]


# ----------------------------------------------------------------------------- link algebra
def _link_arrays(links):
    ij = np.asarray(links, dtype=np.int64).reshape(-1, 2)
    return ij[:, 0], ij[:, 1]


def _pair_costs(M: np.ndarray, links) -> np.ndarray:
    """``⟨M, H_e⟩`` for every link: ``M_jj`` for a pin, ``M_ii + M_jj − 2M_ij`` otherwise."""
    a, b = _link_arrays(links)
    bi = b - 1
    ai = np.maximum(a - 1, 0)
    pin = a == 0
    c = M[bi, bi] + np.where(pin, 0.0, M[ai, ai] - 2.0 * M[ai, bi])
    return c


def _band_psd_shift(M: np.ndarray, b: int) -> float:
    """Smallest eigenvalue over the ``(b+1)×(b+1)`` diagonal blocks (completability test)."""
    n = M.shape[0]
    s = min(b + 1, n)
    idx = np.arange(n - s + 1)[:, None] + np.arange(s)[None, :]
    blocks = M[idx[:, :, None], idx[:, None, :]]
    blocks = 0.5 * (blocks + np.swapaxes(blocks, 1, 2))
    return float(np.linalg.eigvalsh(blocks)[:, 0].min())


def _band_psd(M: np.ndarray, b: int, n: int) -> np.ndarray:
    """``M`` shifted by ``−_band_psd_shift(M, b)·I`` when that shift is negative."""
    shift = _band_psd_shift(M, b)
    if shift < 0:
        M = M + (-shift) * np.eye(n)
    return M


def _square(name: str, M, n: int) -> np.ndarray:
    """``M`` as a float array of shape ``(n, n)`` (``ValueError`` otherwise)."""
    M = np.array(M, dtype=float)
    if M.shape != (n, n):
        raise ValueError(f"{name} must have shape ({n}, {n}), got {M.shape}")
    return M


def _kruskal_min_connected(n: int, links, cost: np.ndarray, forced: np.ndarray) -> float:
    """Exact minimum of ``Σ cost`` over link sets that connect vehicles ``0..n`` and contain
    every ``forced`` link: forced and negative links are all taken, Kruskal adds the rest."""
    parent = np.arange(n + 1)

    def find(x):
        root = x
        while parent[root] != root:
            root = parent[root]
        while parent[x] != root:
            parent[x], x = root, parent[x]
        return root

    take = forced | (cost < 0)
    total = float(cost[take].sum())
    comps = n + 1
    a, b = _link_arrays(links)
    for e in np.flatnonzero(take):
        ra, rb = find(a[e]), find(b[e])
        if ra != rb:
            parent[ra] = rb
            comps -= 1
    rest = np.flatnonzero(~take)
    for e in rest[np.argsort(cost[rest], kind="stable")]:
        if comps == 1:
            break
        ra, rb = find(a[e]), find(b[e])
        if ra != rb:
            parent[ra] = rb
            comps -= 1
            total += float(cost[e])
    if comps != 1:
        return math.inf  # the allowed links do not connect the platoon
    return total


def lagrangian_bound(
    n: int,
    limits: BandwidthLimits,
    Y,
    *,
    Z=None,
    lambda_min_floor: float | None = None,
    degree_multipliers=None,
    fanout_multiplier: float = 0.0,
    links_multiplier: float = 0.0,
) -> float:
    """Certified lower bound from any ``Y ⪰ 0`` (and ``Z ⪰ 0`` for a ``λ_min`` floor).

    For every admissible link set ``E`` (connected, ``λ_min(H_E) ≥ f``, within the caps),
    ``λ_max(H_E) ≥ ⟨Y, H_E⟩/tr Y − ⟨Z, H_E − f I⟩ − Σ_v ν_v (cap − deg_v) − μ(k − pins)
    − ρ(max_links − |E|)``; the right side is linear in ``E`` and minimised exactly over
    connected link sets containing the required links. ``Y`` and ``Z`` are shifted by the
    most negative eigenvalue of their band blocks first, so the bound holds for any input.

    Parameters
    ----------
    n : int
    limits : BandwidthLimits
    Y : (n, n) array
        Any symmetric matrix (made PSD-completable and normalised to trace 1 here).
    Z : (n, n) array, optional
        Multiplier of the floor constraint ``H ⪰ f I`` (used only with a floor).
    lambda_min_floor : float, optional
    degree_multipliers : (n,) array, optional
        ``ν ≥ 0`` of the follower degree caps.
    fanout_multiplier, links_multiplier : float
        ``μ ≥ 0`` of the fan-out cap and ``ρ ≥ 0`` of ``max_links``.

    Returns
    -------
    float
        The certified bound (``inf`` only if the allowed links cannot connect the platoon).

    Examples
    --------
    >>> from platoon_design import Topology
    >>> t = Topology.from_edges(6, [(0, 1), (0, 2), (0, 3), (1, 4), (2, 5), (3, 6)])
    >>> w, V = np.linalg.eigh(t.H)
    >>> lb = lagrangian_bound(6, BandwidthLimits(3), np.outer(V[:, -1], V[:, -1]))
    >>> 0 < lb <= t.lambda_max
    True
    """
    n = check_int("n", n, low=1)
    check_type("limits", limits, BandwidthLimits)
    links = limits.check_feasible(n)
    b = max(j - i for i, j in links if i > 0) if any(i > 0 for i, _ in links) else 0
    Y = _band_psd(_square("Y", Y, n), b, n)
    trY = float(np.trace(Y))
    if not trY > 0:
        return 0.0
    Y = Y / trY
    f = check_real("lambda_min_floor", lambda_min_floor, low=0.0, allow_none=True) or 0.0
    cost = _pair_costs(Y, links)
    const = 0.0
    if Z is not None and f > 0:
        Z = _band_psd(_square("Z", Z, n), b, n)
        cost = cost - _pair_costs(Z, links)
        const += f * float(np.trace(Z))
    a, bb = _link_arrays(links)
    if degree_multipliers is not None and limits.max_degree is not None:
        nu = np.maximum(np.asarray(degree_multipliers, dtype=float).reshape(n), 0.0)
        cost = cost + nu[bb - 1] + np.where(a > 0, nu[np.maximum(a - 1, 0)], 0.0)
        const -= float(nu.sum()) * limits.max_degree
    mu = max(float(fanout_multiplier), 0.0)
    if mu and limits.leader_fanout is not None:
        cost = cost + mu * (a == 0)
        const -= mu * limits.leader_fanout
    rho = max(float(links_multiplier), 0.0)
    if rho and limits.max_links is not None:
        cost = cost + rho
        const -= rho * limits.max_links
    req = set(limits.required_links)
    forced = np.array([p in req for p in links], dtype=bool)
    best = const + _kruskal_min_connected(n, links, cost, forced)
    # with a fan-out cap, a Lagrange multiplier on the pins tightens the tree bound
    if limits.leader_fanout is not None and not mu:
        for mu_try in (0.25, 0.5, 1.0, 2.0):
            c2 = cost + mu_try * (a == 0)
            best = max(
                best,
                const
                - mu_try * limits.leader_fanout
                + _kruskal_min_connected(n, links, c2, forced),
            )
    return _safe(best) if math.isfinite(best) else best


# ----------------------------------------------------------------------------- SDP relaxation
@dataclass(frozen=True)
class RelaxationBound(_serial.Record):
    """Result of :func:`sdp_relaxation`.

    Attributes
    ----------
    value : float
        The solver's optimal value of the relaxation (informative, *not* a certificate);
        ``inf`` when the solver reports the relaxation infeasible.
    certified : float
        Lower bound re-derived from the dual variables (always ``≤`` the true optimum);
        ``-inf`` (no bound) when the solver reports infeasibility, a claim not re-checked.
    status : str
        Solver status.
    solve_time : float
        Wall time of compilation and solve (s).
    weights : tuple of float
        Relaxed link weights, in the order of ``limits.candidate_links(n)``.
    details : dict
        The individual certified bounds (``box``, ``tree``).
    """

    value: float
    certified: float
    status: str
    solve_time: float
    weights: tuple[float, ...] = field(repr=False)
    details: dict = field(default_factory=dict, repr=False)


def _incidence(n: int, links):
    """Sparse ``H(w) = reshape(A w)`` map (``n²`` × links), row-major."""
    a, b = _link_arrays(links)
    E = len(links)
    e = np.arange(E)
    bi = b - 1
    ai = np.maximum(a - 1, 0)
    pin = a == 0
    rows = [bi * n + bi]
    cols = [e]
    vals = [np.ones(E)]
    fl = ~pin
    rows += [ai[fl] * n + ai[fl], ai[fl] * n + bi[fl], bi[fl] * n + ai[fl]]
    cols += [e[fl]] * 3
    vals += [np.ones(fl.sum()), -np.ones(fl.sum()), -np.ones(fl.sum())]
    return sp.csc_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n * n, E)
    )


def sdp_relaxation(
    n: int,
    limits: BandwidthLimits,
    *,
    lambda_min_floor: float | None = None,
    solver: str = "CLARABEL",
) -> RelaxationBound:
    """SDP relaxation over link weights ``w ∈ [0, 1]`` and its certified dual bound.

    ``minimise t`` subject to ``f I ⪯ H(w) ⪯ t I``, ``Σ_{links crossing cut c} w ≥ 1`` for
    the ``N`` cuts ``{0..c−1} | {c..N}`` (connectivity), ``Σ w ≥ N``, follower degrees
    ``≤ max_degree``, pins ``≤ leader_fanout``, ``Σ w ≤ max_links``, required links at 1.

    Parameters
    ----------
    n : int
    limits : BandwidthLimits
    lambda_min_floor : float, optional
        ``f``; ``None`` means ``f = 0`` (no ``λ_min`` constraint).
    solver : str, default "CLARABEL"
        Use Clarabel: SCS returns "optimal" points that fail the exact inequality.

    Returns
    -------
    RelaxationBound

    Raises
    ------
    SolverError
        The solver failed.

    Examples
    --------
    >>> r = sdp_relaxation(6, BandwidthLimits(3))
    >>> r.certified <= r.value + 1e-6 and r.certified <= 2.618034
    True
    """
    n = check_int("n", n, low=1)
    check_type("limits", limits, BandwidthLimits)
    f = check_real("lambda_min_floor", lambda_min_floor, low=0.0, allow_none=True) or 0.0
    solver = lmi.check_solver(solver)
    links = limits.check_feasible(n)
    t0 = time.perf_counter()
    ok, status, w, t, duals = _solve_relaxation(n, limits, links, f, solver)
    elapsed = time.perf_counter() - t0
    if not ok:
        # an infeasible relaxation proves that no topology exists; report +inf
        # the solver claims infeasibility; that claim is not certified, so no bound is used
        return RelaxationBound(math.inf, -math.inf, status, elapsed, (), {"infeasible": True})
    Y, Z, pi, sigma, nu, mu, rho, lo = duals
    details = {
        "box": _box_bound(n, limits, links, Y, Z, f, pi, sigma, nu, mu, rho, lo),
        "tree": lagrangian_bound(
            n,
            limits,
            Y,
            Z=Z,
            lambda_min_floor=f,
            degree_multipliers=nu,
            fanout_multiplier=mu,
            links_multiplier=rho,
        ),
    }
    details["tree_no_multipliers"] = lagrangian_bound(n, limits, Y, Z=Z, lambda_min_floor=f)
    return RelaxationBound(
        value=float(t.value),
        certified=max(details.values()),
        status=status,
        solve_time=elapsed,
        weights=tuple(float(x) for x in np.clip(w.value, 0.0, 1.0)),
        details=details,
    )


def _solve_relaxation(n: int, limits: BandwidthLimits, links, f: float, solver: str):
    """Solve the relaxation: ``(ok, status, w, t, duals)``, ``duals = (Y, Z, π, σ, ν, μ, ρ,
    lo)`` (``SolverError`` when the solver reports success with missing or non-finite duals)."""
    w, t, cons, lo = _relaxation_constraints(n, limits, links, f)
    prob = cp.Problem(cp.Minimize(t), list(cons.values()))
    ok, status, _ = lmi.solve(prob, solver, what="the link-weight SDP relaxation")
    if not ok:
        return False, status, w, t, None
    for name, con in cons.items():  # the bounds are built from the duals: a fault, not a bound
        dv = con.dual_value
        if dv is None or not np.all(np.isfinite(np.asarray(dv, dtype=float))):
            raise SolverError(
                f"{solver} returned status {status!r} for the link-weight SDP relaxation but "
                f"the dual of constraint {name!r} is missing or not finite"
            )
    Y = np.asarray(cons["Y"].dual_value, dtype=float)
    Z = np.asarray(cons["Z"].dual_value, dtype=float) if "Z" in cons else None
    pi = np.maximum(np.asarray(cons["cut"].dual_value, dtype=float).reshape(n), 0.0)
    sigma = max(float(cons["count"].dual_value), 0.0)
    nu = (
        None
        if "deg" not in cons
        else np.maximum(np.asarray(cons["deg"].dual_value, dtype=float), 0.0)
    )
    mu = 0.0 if "fan" not in cons else max(float(cons["fan"].dual_value), 0.0)
    rho = 0.0 if "links" not in cons else max(float(cons["links"].dual_value), 0.0)
    return True, status, w, t, (Y, Z, pi, sigma, nu, mu, rho, lo)


def lagrangian_cut(
    n: int, limits: BandwidthLimits, *, lambda_min_floor: float | None, solver: str = "CLARABEL"
):
    """The relaxation's Lagrangian as a linear cut: ``(cost, const)`` with
    ``λ_max(H_E) ≥ Σ_{e ∈ E} cost_e + const`` for every admissible connected link set ``E``
    with ``λ_min(H_E) ≥ f`` (links in the order of ``limits.candidate_links(n)``); its minimum
    over the box is ``details["box"]`` of :func:`sdp_relaxation`. ``None`` when the solver
    reports the relaxation infeasible (a claim not used)."""
    n = check_int("n", n, low=1)
    check_type("limits", limits, BandwidthLimits)
    f = check_real("lambda_min_floor", lambda_min_floor, low=0.0, allow_none=True) or 0.0
    solver = lmi.check_solver(solver)
    links = limits.check_feasible(n)
    ok, _, _, _, duals = _solve_relaxation(n, limits, links, f, solver)
    if not ok:
        return None
    Y, Z, pi, sigma, nu, mu, rho, _ = duals
    return _box_cut(n, limits, links, Y, Z, f, pi, sigma, nu, mu, rho)


def _relaxation_constraints(n: int, limits: BandwidthLimits, links, f: float):
    """Variables ``w`` (link weights), ``t`` and the named constraints of the relaxation, and
    the lower ends ``lo`` of ``w`` (1 for required links)."""
    E = len(links)
    a, b = _link_arrays(links)
    w = cp.Variable(E)
    t = cp.Variable()
    H = cp.reshape(_incidence(n, links) @ w, (n, n), order="C")
    req = set(limits.required_links)
    lo = np.array([1.0 if p in req else 0.0 for p in links])
    cons = {}
    cons["Y"] = t * np.eye(n) - H >> 0
    if f > 0:
        cons["Z"] = H - f * np.eye(n) >> 0
    cons["lo"] = w >= lo
    cons["hi"] = w <= 1
    # cut c (c = 1..n) separates {0..c-1} from {c..n}; link (i, j) crosses it iff i < c <= j
    cut_rows = np.concatenate([np.arange(i, j) for i, j in links])
    cut_cols = np.repeat(np.arange(E), b - a)
    Cut = sp.csr_matrix((np.ones(len(cut_rows)), (cut_rows, cut_cols)), shape=(n, E))
    cons["cut"] = Cut @ w >= 1
    cons["count"] = cp.sum(w) >= n
    if limits.max_degree is not None:
        fl = a > 0
        Deg = sp.csr_matrix(
            (
                np.ones(E + fl.sum()),
                (
                    np.concatenate([b - 1, a[fl] - 1]),
                    np.concatenate([np.arange(E), np.arange(E)[fl]]),
                ),
            ),
            shape=(n, E),
        )
        cons["deg"] = Deg @ w <= limits.max_degree
    if limits.leader_fanout is not None:
        cons["fan"] = cp.sum(w[np.flatnonzero(a == 0)]) <= limits.leader_fanout
    if limits.max_links is not None:
        cons["links"] = cp.sum(w) <= limits.max_links
    return w, t, cons, lo


def _box_cut(n, limits, links, Y, Z, f, pi, sigma, nu, mu, rho):
    """The relaxation's Lagrangian ``cost · w + const`` (a lower bound on ``λ_max`` at every
    admissible 0/1 ``w``); ``Y`` and ``Z`` made band-PSD-completable first."""
    a, b = _link_arrays(links)
    bw = int((b - a)[a > 0].max()) if np.any(a > 0) else 0
    Y = _band_psd(Y, bw, n)
    Y = Y / float(np.trace(Y))
    cost = _pair_costs(Y, links)
    const = 0.0
    if Z is not None:
        Z = _band_psd(Z, bw, n)
        cost = cost - _pair_costs(Z, links)
        const += f * float(np.trace(Z))
    # cut multipliers: link (i, j) crosses cuts i+1..j (indices i..j-1)
    cpi = np.concatenate([[0.0], np.cumsum(pi)])
    cost = cost - (cpi[b] - cpi[a])
    const += float(pi.sum())
    cost = cost - sigma
    const += sigma * n
    if nu is not None:
        cost = cost + nu[b - 1] + np.where(a > 0, nu[np.maximum(a - 1, 0)], 0.0)
        const -= float(nu.sum()) * limits.max_degree
    if limits.leader_fanout is not None:
        cost = cost + mu * (a == 0)
        const -= mu * limits.leader_fanout
    if limits.max_links is not None:
        cost = cost + rho
        const -= rho * limits.max_links
    return cost, const


def _box_bound(n, limits, links, Y, Z, f, pi, sigma, nu, mu, rho, lo) -> float:
    """The relaxation's own Lagrangian, minimised exactly over the box ``lo ≤ w ≤ 1``."""
    cost, const = _box_cut(n, limits, links, Y, Z, f, pi, sigma, nu, mu, rho)
    val = const + float(np.where(cost < 0, cost, lo * cost).sum())
    return _safe(val)
