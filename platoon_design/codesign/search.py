"""The search of :func:`~platoon_design.codesign.co_design`: screen (topology, gain) pairs, certify.

* :func:`_screen`: the closed form ``σ*(K) = min_j σ*(λ_j)`` and the spectral limit of any
  one-step budget keep the pairs that can meet the requirements (cheap, vectorised);
* :func:`_certify_pool`: the mode-dependent certificate (``σ`` by bisection on it) in the
  order of a proxy, until ``candidates`` designs are certified.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..errors import CertificateSearchError, InfeasibleDesignError, SolverError
from ..triggering.limits import _attacked_gain
from ..triggering.modal import (
    certify_modal,
    largest_sigma_modal,
    mode_decay_limit,
    mode_sigma_limit,
)
from ..triggering.modal.certify import _best_budget
from ..triggering.modal.frequency import _sigma_limits
from ._inputs import _Setup
from ._limits import _SCREEN_SHARE


def _positions(g: int, *, closed: bool) -> np.ndarray:
    """The first ``g`` points of the nested sequence ``0, 1, 1/2, 1/4, 3/4, 1/8, 3/8, …``
    (``closed=False``: without ``0, 1``): every prefix is contained in the longer ones, and at
    ``g = 2^L + 1`` (closed) or ``2^L − 1`` (open) they are the uniform grid."""
    seq = [0.0, 1.0] if closed else []
    d = 2
    while len(seq) < g:
        seq += [k / d for k in range(1, d, 2)]
        d *= 2
    return np.array(seq[:g])


def _gain_grid(model, lam_max, kp_range, grid, *, levels: bool = False):
    """Gains inside Lemma 1's window ``T·k_p < k_v < 2/(Tλ_max) + T·k_p/2``: ``(M, 2)``,
    ``k_p``-major (``grid`` interior ``k_v`` points per ``k_p``), vectorised.

    Nested in ``grid`` (issue 22.2): ``k_p`` at the first ``grid`` points of
    :func:`_positions` on the log scale of ``kp_range``, ``k_v`` at the first ``grid`` interior
    points of the window, so a finer grid contains every point of a coarser one, bit for bit.
    With ``levels``: also each row's level, the smallest ``grid`` that contains it."""
    T = model.sampling_time
    pk = _positions(grid, closed=True)
    kps = kp_range[0] * (kp_range[1] / kp_range[0]) ** pk
    lo, hi = T * kps, 2.0 / (T * lam_max) + T * kps / 2.0
    ok = hi > lo
    f = _positions(grid, closed=False)
    kv = lo[ok, None] + f[None, :] * (hi - lo)[ok, None]
    kp = np.broadcast_to(kps[ok, None], kv.shape)
    out = np.column_stack([kp.ravel(), kv.ravel()]).reshape(-1, 2)
    if not levels:
        return out
    ia = np.broadcast_to(np.arange(grid)[ok, None], kv.shape)
    ib = np.broadcast_to(np.arange(grid)[None, :], kv.shape)
    return out, np.maximum(np.maximum(ia, ib) + 1, 2).ravel().astype(int)


def _budget_limit(model, K, Kg, lam):
    """Spectral limit of any one-step budget (α ≤ 1 − ρ², γ ≥ ρ_g² − 1), vectorised over modes."""
    A, B = model.A, model.B

    def rho(Kx):
        M = A[None] - lam[:, None, None] * (B @ Kx)[None]
        return float(np.max(np.abs(np.linalg.eigvals(M))))

    rn = rho(K)
    if rn >= 1:
        return 0.0
    if Kg is None:
        return 1.0
    rg = rho(Kg)
    a, g = -2 * math.log(rn), 2 * math.log(rg)
    return 1.0 if g <= 0 else a / (a + g)


def _screen(tops, gains, kp_range, grid, setup: _Setup, clock=None, bar=None) -> list:
    """``[(σ*, budget limit, topology index, K)]`` passing the necessary conditions.

    With a ``clock`` the screening stops at its share of ``time_limit`` (what is left is
    counted in ``clock.skipped["screen"]``); ``bar`` is advanced once per pair.
    """
    model, attack, r_req = setup.model, setup.attack, setup.r_req
    pool = _Pool()
    rejected = None  # best spectral budget limit among the pairs that fail it
    t_stop = math.inf if clock is None else clock.until(_SCREEN_SHARE)
    done = 0
    for ti, top in enumerate(tops):
        lam = np.sort(np.asarray(top.eigenvalues, dtype=float))
        if gains is not None:
            Ks, lv = gains, None
        else:
            # (1, 2) gains made one at a time (a list of them is ~10× the grid's memory)
            arr, lv = _gain_grid(model, lam[-1], kp_range, grid, levels=True)
            Ks = _GridGains(arr)
        stars = _Stars(model, Ks, lam, setup.required_decay)
        for k, K in enumerate(Ks):
            # at least one pair is screened, then the clock decides
            if done and clock is not None and clock.past(t_stop):
                clock.skip("screen", len(Ks) - k)
                break
            done += 1
            if bar is not None:
                bar.update()
            s_star = stars[k]
            if not s_star > setup.min_sigma:
                continue
            Kg = None if attack is None else _attacked_gain(attack, K)  # K[0, 1] of a 1×n K
            bl = _budget_limit(model, K, Kg, lam)
            if r_req is not None and not bl > r_req:
                if rejected is None or bl > rejected[0]:
                    rejected = (bl, ti, K)
                continue
            pool.append((s_star, bl, ti, K))
            pool.levels.append(grid if lv is None else int(lv[k]))
    if not pool:
        if clock is not None and clock.skipped.get("screen"):
            raise clock.nothing_certified(setup.what, 0)
        _raise_empty_pool(tops, rejected, setup)
    return pool


class _Pool(list):
    """The screened ``[(σ*, budget limit, topology index, K)]`` and, in ``levels``, each
    entry's grid level (the smallest ``grid`` whose lattice holds it; ``grid`` for given
    gains)."""

    def __init__(self):
        super().__init__()
        self.levels: list[int] = []


class _Stars:
    """``σ*(K) = min_j σ*(λ_j)`` of the ``k``-th gain, computed for :data:`_STAR_CHUNK` gains
    at a time (:func:`~platoon_design.triggering.modal.frequency._sigma_limits`, the same
    numbers as :func:`mode_sigma_limit` gain by gain) when first asked for: a clock that stops
    the screening wastes at most one chunk."""

    def __init__(self, model, Ks, lam, alpha):
        self.model, self.Ks, self.lam, self.alpha = model, Ks, lam, alpha
        self.grid = Ks.grid if isinstance(Ks, _GridGains) else None
        self.batched = model.n_states == 2
        self.lo, self.values = 0, np.zeros(0)

    def __getitem__(self, k: int) -> float:
        if not self.batched:
            K = self.Ks[k] if self.grid is None else self.grid[k].reshape(1, -1)
            return float(mode_sigma_limit(K, self.lam, model=self.model, alpha=self.alpha).min())
        if not self.lo <= k < self.lo + self.values.size:
            hi = min(len(self.Ks), k + _STAR_CHUNK)
            if self.grid is not None:
                rows = self.grid[k:hi]
            else:
                rows = np.stack([np.asarray(K, dtype=float).reshape(2) for K in self.Ks[k:hi]])
            self.lo = k
            self.values = _sigma_limits(self.model, rows, self.lam, self.alpha).min(axis=1)
        return float(self.values[k - self.lo])


#: Gains per batch of the screening's closed form.
_STAR_CHUNK = 64


class _GridGains:
    """The rows of an ``(M, 2)`` grid as ``(1, 2)`` gains (each a fresh array)."""

    def __init__(self, grid: np.ndarray):
        self.grid = grid

    def __len__(self) -> int:
        return len(self.grid)

    def __iter__(self):
        for row in self.grid:
            yield row.reshape(1, 2).copy()


def _raise_empty_pool(tops, rejected, setup: _Setup):
    best, limit = None, None
    r_req, min_sigma = setup.r_req, setup.min_sigma
    if rejected is not None:
        limit = rejected[0]
        best = _best_budget(
            tops[rejected[1]],
            rejected[2],
            sigma=min_sigma,
            attack=setup.attack,
            model=setup.model,
            solver=setup.solver,
        )
    raise InfeasibleDesignError(
        f"best certified budget found: {best if best is None else f'{best:.6g}'} "
        f"(spectral limit of any one-step certificate {limit if limit is None else f'{limit:.6g}'}); "
        "no (topology, gain) pair passes the necessary conditions: "
        + (
            "a certified decay at sigma=min_sigma"
            if r_req is None
            else f"a one-step budget above {r_req:.6g} (spectral limit) with a certified decay "
            f"at sigma={min_sigma:.6g}"
        ),
        condition=setup.what,
        details={
            "required_budget": r_req,
            "min_sigma": min_sigma,
            "best_budget": best,
            "spectral_limit": limit,
        },
    )


def _certify_one(top, K, s_star, setup: _Setup, faults: list | None = None):
    """The certificate of one screened pair, ``(certificate, budget seen)``; ``None`` if it fails.

    A failure that is a solver fault (a :class:`~platoon_design.errors.SolverError`, e.g. a
    :class:`~platoon_design.errors.CertificateSearchError`) proves nothing: it is appended to
    ``faults`` (issue 24.3)."""
    model, attack, solver, r_req = setup.model, setup.attack, setup.solver, setup.r_req
    try:
        if setup.objective == "max_budget":
            cert = certify_modal(
                top,
                K,
                sigma=setup.min_sigma,
                attack=attack,
                model=model,
                objective="max_budget",
                solver=solver,
            )
            if setup.required_decay and cert.alpha < setup.required_decay:
                return None, None
            if r_req is not None and not cert.budget > r_req:
                return None, cert.budget
        else:
            cert = largest_sigma_modal(
                top,
                K,
                attack=attack,
                required_budget=r_req,
                required_decay=setup.required_decay,
                model=model,
                solver=solver,
                sigma_max=s_star,
                explain_failure=False,  # the best budget at σ = 0 only if nothing certifies
            )
            if cert.sigma < setup.min_sigma:
                return None, None
    except InfeasibleDesignError as exc:
        if faults is not None:
            if isinstance(exc, SolverError):
                faults.append(exc)
            else:
                limit = _numerical_limit(exc, top, K, setup)
                if limit is not None:
                    faults.append(limit)
        if exc.details.get("best_budget_deferred"):
            return None, _Deferred(top, K, setup)
        return None, exc.details.get("best_budget_sigma0")
    return cert, None


#: Conditions of the modal certificate's errors that a closed form decides (a proof).
_PROVED = ("trigger threshold sigma (modal decay certificate)",)


def _numerical_limit(exc: InfeasibleDesignError, top, K, setup: _Setup):
    """``None`` when ``exc`` (a candidate's failure) is a proof that the pair cannot meet the
    requirements, else the :class:`~platoon_design.errors.CertificateSearchError` naming the
    numerical limit that was hit (issue 20.1).

    A proof: the closed-form decay limit ``min_j α*(λ_j)`` at ``σ = min_sigma`` is at most the
    required decay (no quadratic per mode certifies it, at any ``σ ≥ min_sigma``), or the
    error is the closed form's own (``σ·‖G_λ‖² < 1`` fails), or a one-step budget requirement
    the certificate's budget search did not meet (the budget shortfall of accurate solves,
    reported as before). Anything else — the decay LMI not certifying a rate its closed form
    admits, no finite growth on the attacked steps, a failed re-check — is a limit of the
    solver at these rates, not of the design."""
    cond = getattr(exc, "condition", "")
    if cond in _PROVED or cond == "required budget":
        return None
    lam = np.sort(np.asarray(top.eigenvalues, dtype=float))
    a_star = float(mode_decay_limit(K, lam, sigma=setup.min_sigma, model=setup.model).min())
    if not a_star > setup.required_decay:
        return None
    if cond == "growth certificate (attacked steps)":
        kind = "growth LMI: no finite gamma certified on the attacked steps"
    else:
        kind = "decay LMI: not certified although its closed form admits the decay"
    err = CertificateSearchError(
        f"{kind} (closed-form decay limit {a_star:.3g} > required {setup.required_decay:.3g} "
        f"for K={np.asarray(K, dtype=float).ravel().tolist()}; {exc})",
        condition=cond or setup.what,
        details={"limit": kind, "alpha_limit": a_star, **dict(getattr(exc, "details", {}))},
    )
    err.__cause__ = exc
    return err


def _fallback(pool, limited, tops, setup: _Setup, info: dict) -> list:
    """When nothing certified and some pairs stopped at a numerical limit of the ``σ`` search:
    their certificate at ``σ = min_sigma`` itself (:func:`certify_modal`, re-checked as
    always), up to ``candidates`` of them, in the proxy's order: ``[(cert, ti, K)]``.

    Only reached where the search would otherwise raise, so no design that certified before
    changes (issue 20.1: BD(30) × ZOH under the full attack certifies at ``σ = 0`` although
    the joint growth LMI gives no finite ``γ`` at any ``σ > 0`` tried)."""
    out = []
    for i in limited:
        if len(out) >= setup.candidates:
            break
        _s, _bl, ti, K = pool[i]
        try:
            cert = certify_modal(
                tops[ti],
                K,
                sigma=setup.min_sigma,
                attack=setup.attack,
                model=setup.model,
                objective="max_decay" if setup.r_req is None else "max_budget",
                solver=setup.solver,
            )
        except InfeasibleDesignError:
            continue
        if cert.alpha < setup.required_decay:
            continue
        if setup.r_req is not None and not (cert.budget is not None and cert.budget > setup.r_req):
            continue
        out.append((cert, ti, K))
    if out:
        info["sigma_fallback"] = (
            f"{len(limited)} pair(s) stopped at a numerical limit of the sigma search; "
            f"{len(out)} certified at sigma=min_sigma={setup.min_sigma:g} instead"
        )
        info["certified"] = len(out)
    return out


class _Deferred:
    """The best certified budget at ``σ = 0`` of a pair that failed there, computed only when
    the error that reports it is raised (:func:`_certify_pool`; issue 22.3)."""

    def __init__(self, top, K, setup: _Setup):
        self.top, self.K, self.setup = top, K, setup

    def __call__(self) -> float | None:
        s = self.setup
        return _best_budget(
            self.top, self.K, sigma=0.0, attack=s.attack, model=s.model, solver=s.solver
        )


def walk_levels(pool, order, setup: _Setup, certify, ok, *, clock=None, bar=None):
    """The nested-level walk of :func:`_certify_pool` (issue 22.2), shared by the episode
    route: for every level ``ℓ`` of the pool, in increasing order, the proxy's ``order``
    restricted to the points of level ``≤ ℓ`` is walked until ``setup.candidates`` pass
    ``ok`` or ``4·candidates`` were tried; ``certify(i)`` runs once per pair (memo).

    With a ``clock`` a certification starts only while it and the final re-check fit; when
    it does not, the walk stops there. Returns ``(memo, keep)``: ``{i: certify(i)}`` and
    the indices that passed, in the order they first passed.
    """
    memo: dict[int, object] = {}
    keep: list[int] = []
    levels = getattr(pool, "levels", None) or [0] * len(pool)
    cap = 4 * setup.candidates
    for lev in sorted(set(levels)):
        sub = [i for i in order if levels[i] <= lev]
        n_ok = n_try = 0
        for i in sub:
            if n_ok >= setup.candidates or n_try >= cap:
                break
            n_try += 1
            if i not in memo:
                if clock is not None and not clock.can_certify():
                    clock.skip("certify", min(len(sub), cap) - n_try + 1)
                    return memo, keep
                if bar is not None:
                    bar.update()
                t0 = time.perf_counter()
                memo[i] = certify(i)
                if clock is not None:
                    clock.record_certification(time.perf_counter() - t0)
            if ok(memo[i]):
                n_ok += 1
                if i not in keep:
                    keep.append(i)
    return memo, keep


def _certify_pool(pool, order, tops, setup: _Setup, info: dict, clock=None, bar=None) -> list:
    """Certify in the proxy's order (``σ`` by bisection), keep ``candidates``: ``[(cert, ti, K)]``.

    Monotone in ``grid`` (issue 22.2): the lattice is nested (:func:`_gain_grid`) and the
    proxy's scores do not depend on the rest of the pool, so the certifications a coarser
    ``grid = ℓ`` would make are known here: for every level ``ℓ`` of the pool, in increasing
    order, the proxy's order restricted to the points of level ``≤ ℓ`` is certified until
    ``candidates`` pass or ``4·candidates`` were tried, each pair certified once (memo). The
    certified designs of every level are ranked together, so the winner is never worse than
    the winner of any coarser grid (same other arguments, no ``time_limit``).

    With a ``clock`` a certification starts only while it and the final re-check fit.
    """
    best_budget = None
    faults: list = []
    limited: list[int] = []  # pairs whose certification stopped at a numerical limit

    def certify(i: int) -> tuple:
        s_star, _bl, ti, K = pool[i]
        n_faults = len(faults)
        out = _certify_one(tops[ti], K, s_star, setup, faults)
        if len(faults) > n_faults:
            limited.append(i)
        return out

    memo, keep = walk_levels(
        pool, order, setup, certify, lambda m: m[0] is not None, clock=clock, bar=bar
    )
    tried = len(memo)
    certified = [(memo[i][0], pool[i][2], pool[i][3]) for i in keep]
    if not certified and limited and setup.objective != "max_budget":
        certified = _fallback(pool, limited, tops, setup, info)
    info["certify_attempts"] = tried
    info["certified"] = len(certified)
    if faults:
        info["solver_failures"] = len(faults)
    if not certified and clock is not None and clock.skipped.get("certify"):
        raise clock.nothing_certified(setup.what, tried)
    if not certified:
        what, r_req = setup.what, setup.r_req
        if faults:  # a numerical limit may have hidden a design: no proof of infeasibility
            kinds = _fault_kinds(faults)
            said = "; ".join(f"{c} x {k}" for k, c in kinds.items())
            raise CertificateSearchError(
                f"no screened design certifies the {what}, but {len(faults)} of the {tried} "
                f"candidates failed at a numerical limit, not by a proof ({said}), so this is "
                f"no proof that no design exists (last: {faults[-1]})",
                condition=what,
                details={"solver_failures": len(faults), "tried": tried, "limits": kinds},
            ) from faults[-1]
        # the best budget seen, folded in the order of the certifications (deferred ones
        # computed now: only this message reports them)
        for _cert, seen in memo.values():
            seen = seen() if isinstance(seen, _Deferred) else seen
            if seen is not None:
                best_budget = max(best_budget or 0.0, seen)
        raise InfeasibleDesignError(
            f"no screened design certifies the {what} "
            f"(required budget {r_req}, required decay {setup.required_decay:.6g}, min sigma "
            f"{setup.min_sigma:.6g}; best certified budget found: {best_budget}; "
            f"{tried} designs certified in the order of the proxy)",
            condition=what,
            details={
                "required_budget": r_req,
                "required_decay": setup.required_decay,
                "min_sigma": setup.min_sigma,
                "best_budget": best_budget,
                "tried": tried,
            },
        )
    return certified


def _fault_kinds(faults) -> dict:
    """``{numerical limit: candidates}`` of the faults of :func:`_certify_pool`."""
    out: dict = {}
    for f in faults:
        k = getattr(f, "details", {}).get("limit") or f"solver fault ({type(f).__name__})"
        out[k] = out.get(k, 0) + 1
    return out


def _order(pool, tops, setup: _Setup, info: dict, timings: dict, clock=None, bar=None) -> list[int]:
    """Indices of the pool in the order of the objective's proxy."""
    from .rank import _proxy_scores

    if setup.objective == "max_sigma":
        info["proxy"] = "closed-form sigma*(K)"
        return sorted(range(len(pool)), key=lambda i: (-pool[i][0], *_tie(pool, i)))
    if setup.objective == "max_budget":
        info["proxy"] = "spectral limit of the one-step budget"
        return sorted(range(len(pool)), key=lambda i: (-pool[i][1], *_tie(pool, i)))
    t0 = time.perf_counter()
    scores = _proxy_scores(pool, tops, setup, clock=clock, bar=bar)
    timings["simulate"] += time.perf_counter() - t0
    info["proxy"] = f"broadcasts simulated at {setup.provisional:g} * sigma*(K)"
    # ties broken by the pair itself, not by its index (which depends on the grid)
    scores = sorted(scores, key=lambda x: (x[0], x[1], *_tie(pool, x[2])))
    return [i for _, _, i in scores]


def _tie(pool, i) -> tuple:
    """Tie-break of the proxy orders: the gain, then the topology index."""
    return (*np.asarray(pool[i][3], dtype=float).ravel().tolist(), pool[i][2])
