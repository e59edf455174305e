r"""An integer-aware lower bound on ``λ_max`` under a ``λ_min`` floor (issue 23).

Conventions are those of :mod:`~platoon_design.mitigation.bounds`: unit link weights,
``H(y) = Σ_e y_e h_e`` grounded at the leader (vehicle 0), ``y ∈ {0, 1}`` over the candidate
links of the limits, where ``h_e = (u_i − u_j)(u_i − u_j)ᵀ`` for a link ``(i, j)`` between
followers and ``h_e = u_j u_jᵀ`` for a pin ``(0, j)`` (``u_0 := 0``).

**The inequalities.** For every admissible ``y`` with ``λ_min(H(y)) ≥ f``:

1. *Floor cuts (knapsack).* For any fixed ``x ≠ 0``, ``xᵀH(y)x ≥ λ_min ‖x‖² ≥ f‖x‖²``, i.e.
   ``Σ_e y_e (x_i − x_j)² ≥ f ‖x‖²`` (``x_0 := 0``): linear in ``y``.
2. *Top cuts.* For any fixed ``v ≠ 0``, ``λ_max(H(y)) ≥ vᵀH(y)v / ‖v‖² =
   Σ_e y_e (v_i − v_j)² / ‖v‖²``: linear in ``y``.
3. The limits: follower degrees ``≤ max_degree``, pins ``≤ leader_fanout``,
   ``Σ y ≤ max_links``, required links at 1 (all linear).
4. *The SDP relaxation's Lagrangian* (``sdp_cut=True``,
   :func:`~platoon_design.mitigation.relaxation.lagrangian_cut`): with the relaxation's dual
   matrices made band-PSD-completable, ``λ_max(H(y)) ≥ Σ_e cost_e y_e + const`` for every
   connected admissible ``y`` with ``λ_min ≥ f`` (a floor ``f > 0`` makes ``H`` nonsingular,
   so every such ``y`` is connected). Its minimum over the box is the SDP bound's ``box``
   part, so the MILP's own relaxation starts from it.

Hence ``min t`` subject to ``t ≥`` every top cut, every floor cut and the limits, ``y``
binary, is a mixed-integer linear program (``scipy.optimize.milp``, HiGHS) whose feasible set
contains every admissible topology meeting the floor: its optimum — and any **dual bound**
HiGHS proves for it, even when stopped early — is a lower bound on ``λ_max`` of every such
topology. The incumbent (a point of the relaxation) is *never* used as the bound.

**Cutting planes.** Starting from the unit vectors (``t ≥ H_kk``), the link vectors
``(u_i − u_j)/√2`` and the lowest eigenvector of the densest admissible topology, each round
solves the MILP, takes its binary solution ``y*``, computes ``H(y*)``'s extreme eigenpairs
with numpy and adds the eigenvectors of the (at most four) eigenvalues below ``f`` as floor
cuts and those of the (at most four) largest eigenvalues above ``t*`` as top cuts (each cuts
``y*`` off). When neither is added, ``y*`` is an
admissible topology meeting the floor (re-checked with numpy) and, the MILP being solved to
optimality, the bound equals its ``λ_max``: the search is then exact. The certified value is
the largest dual bound over the rounds (each round's MILP is a relaxation), minus a slack of
``10⁻⁶ (1 + |bound|)`` for HiGHS's feasibility tolerances; floor cuts are scaled by ``1/f``
and their right side relaxed to ``1 − 10⁻⁷`` (relaxing only enlarges the feasible set).

**Ingredients re-checked with numpy** (:meth:`LocalBound.__post_init__`, also on
``from_dict``): every stored cut's coefficients are recomputed from its vector, and the stored
exact solution (when the search converged) must be admissible, meet the floor and have
``λ_max`` at least the certified value. The dual bound itself is HiGHS's claim.

It is written for small and moderate platoons: each round needs a dense eigendecomposition
of ``H`` and a MILP over all candidate links, so ``n`` is capped at
:data:`MAX_FOLLOWERS` (``ResourceLimitError`` beyond). On small platoons the cutting planes
close and the bound is the optimum (``tests/mitigation/test_local_bound.py``, against a brute
force); on long ones HiGHS stays at its root relaxation within minutes, so the bound is the
SDP Lagrangian's value: ``benchmarks/bench_topology.py`` prints both at ``N = 1000`` with a
floor, and why a decomposition into short windows does not lift it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from .. import _serial
from .._checks import check_int, check_real, check_type
from ..errors import InfeasibleLimitsError, ResourceLimitError, SolverError
from .limits import BandwidthLimits
from .relaxation import lagrangian_cut

__all__ = ["MAX_FOLLOWERS", "LocalBound", "local_lower_bound"]

#: Largest number of followers :func:`local_lower_bound` accepts (dense eigendecompositions).
MAX_FOLLOWERS = 1200
#: Relative slack subtracted from HiGHS's dual bound (its feasibility tolerances are 1e-7).
_DUAL_SLACK = 1e-6
#: Floor cuts are ``Σ y a/f ≥ 1 − _FLOOR_RELAX``.
_FLOOR_RELAX = 1e-7
#: At most this many eigenvectors below the floor (and above ``t*``) become cuts per round.
_CUTS_PER_ROUND = 4


def _coefficients(links: np.ndarray, vec: np.ndarray) -> np.ndarray:
    """``(v_i − v_j)²`` for every link (``v_0 := 0``), divided by ``‖v‖²``."""
    vz = np.concatenate([[0.0], np.asarray(vec, dtype=float)])
    c = (vz[links[:, 0]] - vz[links[:, 1]]) ** 2
    return c / float(vz @ vz)


def _matrix(n: int, links: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Dense grounded ``H(y)`` (vehicle 0 removed)."""
    H = np.zeros((n + 1, n + 1))
    a, b = links[y, 0], links[y, 1]
    np.add.at(H, (a, a), 1.0)
    np.add.at(H, (b, b), 1.0)
    np.add.at(H, (a, b), -1.0)
    np.add.at(H, (b, a), -1.0)
    return H[1:, 1:]


@dataclass(frozen=True)
class LocalBound(_serial.Record):
    """Result of :func:`local_lower_bound`.

    Attributes
    ----------
    value : float
        Certified lower bound on ``λ_max(H)`` of every admissible topology with
        ``λ_min(H) ≥ floor`` (the largest dual bound over the rounds, minus the slack).
    n : int
    floor : float
    links : tuple of (int, int)
        The candidate links, the order of the cuts' coefficients.
    top_vectors, floor_vectors : tuple of tuple of float
        The cut vectors (followers' coordinates); their coefficients are recomputed here.
    dual_bounds : tuple of float
        HiGHS's dual bound of each round (before the slack).
    exact : tuple of (int, int) or None
        The admissible topology meeting the floor at which the cutting planes closed (the
        optimum), or ``None`` when they did not close within the time or round limit.
    rounds : int
    status : str
        ``"exact"``, ``"time_limit"`` or ``"round_limit"``.
    solve_time : float
        Seconds.
    """

    value: float
    n: int
    floor: float
    links: tuple[tuple[int, int], ...] = field(repr=False)
    top_vectors: tuple[tuple[float, ...], ...] = field(repr=False)
    floor_vectors: tuple[tuple[float, ...], ...] = field(repr=False)
    dual_bounds: tuple[float, ...] = field(repr=False)
    exact: tuple[tuple[int, int], ...] | None = field(repr=False)
    rounds: int = 0
    status: str = ""
    solve_time: float = 0.0

    def __post_init__(self) -> None:
        links = np.asarray(self.links, dtype=np.int64).reshape(-1, 2)
        for name in ("top_vectors", "floor_vectors"):
            for v in getattr(self, name):
                v = np.asarray(v, dtype=float)
                if v.shape != (self.n,) or not np.all(np.isfinite(v)) or not np.any(v):
                    raise ValueError(f"{name}: every vector must be finite, nonzero, length n")
                _coefficients(links, v)
        duals = [d for d in self.dual_bounds if math.isfinite(d)]
        if not (math.isfinite(self.value) or self.value == -math.inf):
            raise ValueError(f"value must be finite or -inf, got {self.value}")
        best = max(duals, default=-math.inf)
        if self.value > best - _DUAL_SLACK * (1 + abs(best)) + 1e-12 * (1 + abs(best)):
            raise ValueError(
                f"value {self.value} exceeds the largest dual bound {best} less its slack"
            )
        if self.exact is not None:
            pos = {tuple(p): k for k, p in enumerate(map(tuple, links.tolist()))}
            y = np.zeros(len(links), dtype=bool)
            for p in self.exact:
                if tuple(p) not in pos:
                    raise ValueError(f"exact: link {tuple(p)} is not a candidate link")
                y[pos[tuple(p)]] = True
            ev = np.linalg.eigvalsh(_matrix(self.n, links, y))
            tol = 1e-9 * (1 + abs(ev[-1]))
            if ev[0] < self.floor * (1 - 1e-9) - 1e-12 or ev[-1] < self.value - tol:
                raise ValueError(
                    f"exact topology re-check failed: λ_min = {ev[0]:.9g} (floor "
                    f"{self.floor:.9g}), λ_max = {ev[-1]:.9g} (bound {self.value:.9g})"
                )


def _initial_vectors(n: int, links: np.ndarray, floor: float):
    """Unit vectors, link vectors, and the densest topology's lowest eigenvector."""
    top = [np.eye(n)[k] for k in range(n)]
    for i, j in links[links[:, 0] > 0]:
        v = np.zeros(n)
        v[i - 1], v[j - 1] = 1.0, -1.0
        top.append(v)
    w, V = np.linalg.eigh(_matrix(n, links, np.ones(len(links), dtype=bool)))
    if w[0] < floor * (1 - 1e-9) - 1e-12:
        raise InfeasibleLimitsError(
            f"lambda_min_floor={floor:.6g} is unreachable: with every admissible link "
            f"λ_min(H) = {w[0]:.6g}",
            condition="lambda_min_floor",
            details={"floor": floor, "lambda_min_all_links": float(w[0])},
        )
    return top, [V[:, 0]]


def _limit_rows(n: int, links: np.ndarray, limits: BandwidthLimits):
    """Rows ``A y ≤ ub`` of the degree, fan-out and link-count caps."""
    E = len(links)
    rows, ubs = [], []
    if limits.max_degree is not None:
        D = np.zeros((n, E))
        for e, (i, j) in enumerate(links):
            D[j - 1, e] = 1.0
            if i > 0:
                D[i - 1, e] = 1.0
        rows.append(D)
        ubs.append(np.full(n, float(limits.max_degree)))
    if limits.leader_fanout is not None:
        rows.append((links[:, 0] == 0).astype(float)[None, :])
        ubs.append([float(limits.leader_fanout)])
    if limits.max_links is not None:
        rows.append(np.ones((1, E)))
        ubs.append([float(limits.max_links)])
    if not rows:
        return np.zeros((0, E)), np.zeros(0)
    return np.vstack(rows), np.concatenate([np.asarray(u, dtype=float) for u in ubs])


def local_lower_bound(
    n: int,
    limits: BandwidthLimits,
    *,
    lambda_min_floor: float,
    time_limit: float = 60.0,
    max_rounds: int = 200,
    sdp_cut: bool = True,
) -> LocalBound:
    """Certified lower bound on ``λ_max`` under a ``λ_min`` floor: cutting-plane MILP.

    See the module docstring for the inequalities; every admissible topology with
    ``λ_min(H) ≥ lambda_min_floor`` has ``λ_max(H) ≥ value``. On small platoons the cutting
    planes close (``status == "exact"``) and ``value`` is the optimum up to the slack.

    Parameters
    ----------
    n : int
        Number of followers, ``1 ≤ n ≤ MAX_FOLLOWERS``.
    limits : BandwidthLimits
    lambda_min_floor : float
        ``f > 0``.
    time_limit : float, default 60
        Seconds for all rounds (each MILP gets what is left); the bound so far is returned.
    max_rounds : int, default 200
    sdp_cut : bool, default True
        Add the SDP relaxation's Lagrangian cut (inequality 4; one Clarabel solve).

    Returns
    -------
    LocalBound

    Raises
    ------
    InfeasibleLimitsError
        The floor is unreachable even with every admissible link.
        Also when HiGHS reports the relaxation infeasible under the caps (its claim).
    SolverError
        HiGHS failed.
    ResourceLimitError
        ``n > MAX_FOLLOWERS``.

    Examples
    --------
    >>> from platoon_design.mitigation import BandwidthLimits, search_topologies
    >>> lim = BandwidthLimits(2)
    >>> b = local_lower_bound(6, lim, lambda_min_floor=0.12)
    >>> exact = search_topologies(6, lim, lambda_min_floor=0.12, top=1, method="exact")
    >>> b.status, b.value <= exact.lambda_max, abs(b.value - exact.lambda_max) < 1e-4
    ('exact', True, True)
    """
    from scipy.optimize import Bounds, LinearConstraint, milp

    n = check_int("n", n, low=1)
    if n > MAX_FOLLOWERS:
        raise ResourceLimitError(
            f"n={n}: local_lower_bound runs dense eigendecompositions and one MILP over all "
            f"links; at most {MAX_FOLLOWERS} followers"
        )
    check_type("limits", limits, BandwidthLimits)
    f = check_real("lambda_min_floor", lambda_min_floor, low=0.0, low_open=True)
    time_limit = check_real("time_limit", time_limit, low=0.0, low_open=True)
    max_rounds = check_int("max_rounds", max_rounds, low=1)
    check_type("sdp_cut", sdp_cut, bool)
    t0 = time.perf_counter()
    links = np.asarray(limits.check_feasible(n), dtype=np.int64).reshape(-1, 2)
    E = len(links)
    top, flo = _initial_vectors(n, links, f)
    A_lim, ub_lim = _limit_rows(n, links, limits)
    t_col = np.zeros(len(A_lim))  # the t coefficient of each cap row (-1 on the SDP cut)
    cut = lagrangian_cut(n, limits, lambda_min_floor=f) if sdp_cut else None
    if cut is not None:  # cost · y − t ≤ −const
        A_lim = np.vstack([A_lim, cut[0][None, :]])
        ub_lim = np.r_[ub_lim, -cut[1]]
        t_col = np.r_[t_col, -1.0]
    req = set(limits.required_links)
    lo = np.array([1.0 if tuple(p) in req else 0.0 for p in links.tolist()] + [-np.inf])
    hi = np.array([1.0] * E + [np.inf])
    cost = np.zeros(E + 1)
    cost[-1] = 1.0
    integrality = np.r_[np.ones(E), 0.0]
    duals: list[float] = []
    exact = None
    status = "round_limit"
    rounds = 0
    for rounds in range(1, max_rounds + 1):
        left = time_limit - (time.perf_counter() - t0)
        if left <= 0:
            status = "time_limit"
            rounds -= 1
            break
        T = np.array([_coefficients(links, v) for v in top])
        F = np.array([_coefficients(links, x) for x in flo]) * (1.0 / f)
        A = sp.vstack(
            [
                sp.hstack([sp.csr_matrix(T), -np.ones((len(T), 1))]),
                sp.hstack([sp.csr_matrix(F), np.zeros((len(F), 1))]),
                sp.hstack([sp.csr_matrix(A_lim), t_col[:, None]]),
            ]
        ).tocsr()
        lb_rows = np.r_[
            np.full(len(T), -np.inf),
            np.full(len(F), 1.0 - _FLOOR_RELAX),
            np.full(len(A_lim), -np.inf),
        ]
        ub_rows = np.r_[np.zeros(len(T)), np.full(len(F), np.inf), ub_lim]
        res = milp(
            cost,
            constraints=LinearConstraint(A, lb_rows, ub_rows),
            integrality=integrality,
            bounds=Bounds(lo, hi),
            options={"time_limit": max(left, 1e-3), "disp": False},
        )
        dual = getattr(res, "mip_dual_bound", None)
        if res.status == 2:
            raise InfeasibleLimitsError(
                f"HiGHS reports that no admissible topology meets lambda_min_floor={f:.6g} "
                "under the degree, fan-out and link caps (the local-bound MILP, a relaxation, "
                "is infeasible; the solver's claim)",
                condition="lambda_min_floor",
                details={"floor": f, "limits": limits.to_dict(), "round": rounds},
            )
        if res.status not in (0, 1) or dual is None or not math.isfinite(float(dual)):
            if res.status == 1 and (dual is None or not math.isfinite(float(dual))):
                status = "time_limit"
                break
            raise SolverError(
                f"HiGHS failed on the local-bound MILP (status {res.status}: {res.message})"
            )
        duals.append(float(dual))
        if res.status == 1 or res.x is None:
            status = "time_limit"
            break
        y = np.asarray(res.x[:E]) > 0.5
        t_star = float(res.x[-1])
        w, V = np.linalg.eigh(_matrix(n, links, y))
        low = np.flatnonzero(w < f * (1 - 1e-9))[:_CUTS_PER_ROUND]
        high = np.flatnonzero(w > t_star + 1e-9 * (1 + abs(t_star)))[::-1][:_CUTS_PER_ROUND]
        flo.extend(V[:, k].copy() for k in low)
        top.extend(V[:, k].copy() for k in high)
        if not (low.size or high.size):
            exact = tuple(map(tuple, links[y].tolist()))
            status = "exact"
            break
    best = max(duals, default=-math.inf)
    value = best - _DUAL_SLACK * (1 + abs(best)) if math.isfinite(best) else -math.inf
    return LocalBound(
        value=value,
        n=n,
        floor=f,
        links=tuple(map(tuple, links.tolist())),
        top_vectors=tuple(tuple(map(float, v)) for v in top),
        floor_vectors=tuple(tuple(map(float, x)) for x in flo),
        dual_bounds=tuple(duals),
        exact=exact,
        rounds=rounds,
        status=status,
        solve_time=time.perf_counter() - t0,
    )
