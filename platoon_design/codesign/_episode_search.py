"""The episode route of :func:`~platoon_design.codesign.co_design` (``certificate="episode"``).

* :func:`screen_period`: the necessary condition of any certificate of ``D(a, g)`` at
  ``σ = 0``: every worst period map ``S_j^g G_j^k`` (``k = 1 … a``) of every mode has spectral
  radius below one (dense per-mode powers, vectorised over modes);
* :func:`certify_pool`: the pairs in the proxy's order, ``σ`` maximised by bisection on the
  clock-automaton certificate (:func:`~platoon_design.codesign._episode_sigma.largest_sigma_episode`),
  the one-step certificate's ``σ`` taken when larger (so this route never certifies a smaller
  ``σ`` for a pair than ``certificate="one_step"``), nested in ``grid`` as
  :func:`~platoon_design.codesign.search._certify_pool`;
* :func:`lasting_screen` (issue 22, ``"min_broadcasts"`` on the gain grid): the lattice of
  :data:`LASTING_REFINE` ``· grid`` points per axis, screened as the pool, each pair's
  attacked runs simulated at its closed-form cap ``σ*(K)`` (no certificate of the class
  certifies a larger ``σ``: its safe-to-safe edge is the one-step decay LMI), the pairs whose
  consensus lasts (``consensus_rule``; by ``max_consensus_time``) ordered by those
  broadcasts; :func:`certify_pool` walks that order too, level by level as the proxy's, so
  the most frugal lasting designs of the finer lattice reach the certificate stage and a
  finer ``grid`` still never returns a worse design.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..errors import CertificateSearchError, InfeasibleDesignError, SolverError
from ..triggering.limits import _attacked_gain
from ..triggering.modal import certify_modal, largest_sigma_modal
from ..triggering.modal.frequency import _sigma_limits
from ._episode import _distinct, mode_maps
from ._episode_sigma import largest_sigma_episode
from ._inputs import _Setup
from .search import _Pool, _screen, _tie, walk_levels

__all__: list[str] = []

#: The lasting screen's lattice has ``LASTING_REFINE · grid`` points per axis (it holds the
#: ``grid`` lattice: the lattice is nested).
LASTING_REFINE = 2


def period_pool(pool, tops, setup: _Setup, a: int, g: int) -> _Pool:
    """``pool`` without the pairs :func:`screen_period` rejects (levels kept)."""
    out = _Pool()
    for i in screen_period(pool, tops, setup, a, g):
        out.append(pool[i])
        out.levels.append(pool.levels[i])
    return out


def lasting_screen(tops, kp_range, grid: int, setup: _Setup, klass: dict, info: dict, *,
                   clock=None, timings=None):  # fmt: skip
    """The finer lattice's pairs whose attacked runs at ``σ*(K)`` keep a lasting consensus:
    ``(fine pool, order)``.

    The pool is :func:`~.search._screen`'s at ``LASTING_REFINE · grid`` (decay limit only)
    and :func:`screen_period`'s; its ``levels`` are the *coarse* grids whose lasting screen
    holds the pair (``⌈level / LASTING_REFINE⌉``, at least 2), so the walk of
    :func:`certify_pool` over them makes the certifications every coarser ``grid`` would make.
    ``order``: the pairs in consensus (``setup.consensus_rule``, every initial state, by
    ``setup.max_ct``) under the attack at ``σ*(K)``, fewest broadcasts first (ties by the pair,
    not its index). With a ``clock`` the stage stops at the proxy's share of the limit (what
    is left is counted in ``clock.skipped["lasting"]``). ``info["lasting"]`` records the
    lattice, the pairs screened and those in consensus."""
    import time

    from ._limits import _PROXY_SHARE
    from .rank import _attacked_run, _in_time

    t0 = time.perf_counter()
    try:
        fine = _screen(tops, None, kp_range, LASTING_REFINE * grid, replace(setup, r_req=None),
                       clock=clock)  # fmt: skip
    except InfeasibleDesignError:  # nothing screened in time: the stage adds nothing
        fine = _Pool()
    fine = period_pool(fine, tops, setup, int(klass["max_attack"]), int(klass["min_gap"]))
    fine.levels[:] = [max(2, -(-lev // LASTING_REFINE)) for lev in fine.levels]
    t1 = time.perf_counter()
    t_stop = math.inf if clock is None else clock.until(_PROXY_SHARE)
    rows = []
    for i, (s_star, _bl, ti, K) in enumerate(fine):
        if clock is not None and clock.past(t_stop):
            clock.skip("lasting", len(fine) - i)
            break
        b, ct = _attacked_run(tops[ti], K, max(setup.min_sigma, s_star), setup)
        if _in_time({"attack": ct}, setup.max_ct):
            rows.append((b, i))
    rows.sort(key=lambda x: (x[0], *_tie(fine, x[1])))
    if timings is not None:
        timings["screen"] += t1 - t0
        timings["simulate"] += time.perf_counter() - t1
    info["lasting"] = {
        "grid": LASTING_REFINE * grid,
        "screened": len(fine),
        "in_consensus": len(rows),
    }
    return fine, [i for _b, i in rows]


def screen_period(pool, tops, setup: _Setup, a: int, g: int) -> list:
    """The pool's pairs whose every worst period map is stable at ``σ = 0`` (indices kept)."""
    keep = []
    model = setup.model
    for i, (_s, _bl, ti, K) in enumerate(pool):
        lam = np.sort(np.real(np.asarray(tops[ti].eigenvalues)))
        Kg = _attacked_gain(setup.attack, K)
        S, _E, G, _F = mode_maps(lam, model.A, model.B, K, Kg)
        Sg = np.linalg.matrix_power(S, g)
        Gk = np.broadcast_to(np.eye(model.n_states), S.shape).copy()
        ok = True
        for _k in range(a):
            Gk = G @ Gk
            if np.max(np.abs(np.linalg.eigvals(Sg @ Gk))) >= 1.0:
                ok = False
                break
        if ok:
            keep.append(i)
    return keep


def _one_step_upper(model, K, Kg, lam, a: int, g: int) -> float:
    """An upper bound on the one-step route's ``σ`` for ``D(a, g)``: it needs ``α`` with
    ``(1 − α)^g (1 + γ)^a < 1`` and ``1 + γ ≥ ρ(G)²``, so ``α ≥ α_min = 1 − ρ(G)^{−2a/g}``,
    and ``σ ≤ min_j σ*(λ_j; α_min)``."""
    M = model.A[None] - lam[:, None, None] * (model.B @ Kg)[None]
    rg = float(np.max(np.abs(np.linalg.eigvals(M))))
    a_min = max(0.0, 1.0 - rg ** (-2.0 * a / g)) if rg > 0 else 0.0
    if a_min >= 1.0:
        return 0.0
    if model.n_states == 2:
        return float(_sigma_limits(model, np.asarray(K).reshape(1, 2), lam, a_min).min())
    from ..triggering.modal import mode_sigma_limit

    return float(mode_sigma_limit(K, lam, model=model, alpha=a_min).min())


def certify_one(top, K, s_star, setup: _Setup, klass: dict, faults: list, cache=None,
                budget_limit=None):  # fmt: skip
    """``(ModalCertificate at σ, DwellEpisodeCertificate or None)`` of one pair, or ``None``.

    ``budget_limit``: the pair's spectral limit of any one-step budget
    (:func:`~.search._budget_limit`); at most the class's fraction, the one-step route cannot
    certify it (the route ``certificate="one_step"`` does not even screen it in), so its
    ``σ`` search is skipped.

    ``cache`` (a dict) holds the episode searches by ``(K, σ*)`` with their distinct
    eigenvalues: the episode certificate depends on the topology through its spectrum only,
    so isospectral topologies (mirror images, eigenvalues equal to rounding) share one
    search (issue 22); a shared certificate is rebuilt on this topology's own eigenvalues
    and re-checked with numpy there (searched afresh if that fails)."""
    a, g = int(klass["max_attack"]), int(klass["min_gap"])
    model, attack = setup.model, setup.attack
    Kg = _attacked_gain(attack, K)
    lam = np.sort(np.real(np.asarray(top.eigenvalues)))
    lam_d = _distinct(lam)
    key = (np.asarray(K, dtype=float).tobytes(), float(s_star))
    hit = False
    for lam_c, ep_c in cache.get(key, []) if cache is not None else []:
        if lam_c.shape == lam_d.shape and np.allclose(lam_c, lam_d, rtol=1e-12, atol=0.0):
            if ep_c is None:
                ep, hit = None, True
                break
            try:
                ep = replace(ep_c, lambdas=lam_d, step_factor=math.nan, period_decay=math.nan)
                hit = True
                break
            except CertificateSearchError:
                pass
    if not hit:
        try:
            ep = largest_sigma_episode(
                top, K, Kg, max_attack=a, min_gap=g, model=model, sigma_max=s_star
            )
        except SolverError as exc:  # undecided (solver faults): no certificate, no proof
            faults.append(exc)
            ep = None
        if cache is not None:
            cache.setdefault(key, []).append((lam_d, ep))
    s_ep = -1.0 if ep is None else ep.sigma
    one = None
    one_step_possible = budget_limit is None or setup.r_req is None or budget_limit > setup.r_req
    if one_step_possible and s_ep < _one_step_upper(model, K, Kg, lam, a, g):
        try:  # the one-step route's σ (a special case of the episode certificate)
            one = largest_sigma_modal(
                top, K, attack=attack, required_budget=setup.r_req, model=model,
                solver=setup.solver, sigma_max=s_star, required_decay=setup.required_decay,
            )  # fmt: skip
        except InfeasibleDesignError as exc:
            if isinstance(exc, SolverError):
                faults.append(exc)
            one = None
    if one is not None and one.sigma > s_ep:
        return one, None  # certified by the one-step form (covers the class)
    if ep is None:
        return None
    # the one-step figures at the episode's σ (α, γ for the record); a certificate at σ
    # holds at every smaller σ (the trigger set shrinks), so step down if the LMI's margin
    # is lost at the edge of the decay limit
    sig = ep.sigma
    for _ in range(8):
        try:
            cert = certify_modal(top, K, sigma=sig, attack=attack, model=model, solver=setup.solver)
            break
        except InfeasibleDesignError as exc:
            if isinstance(exc, SolverError):
                faults.append(exc)
            sig *= 0.97
    else:
        return None
    if setup.required_decay and cert.alpha < setup.required_decay:
        return None
    if cert.sigma < setup.min_sigma:
        return None
    if sig != ep.sigma:
        ep = replace(ep, sigma=sig, step_factor=math.nan, period_decay=math.nan)
    return cert, ep


def certify_pool(pool, order, tops, setup: _Setup, info: dict, klass: dict, clock=None, bar=None,
                 lasting=None):  # fmt: skip
    """Certify in the proxy's order, keep ``candidates``: ``[(cert, ti, K)]`` and the episode
    certificates by ``id(cert)`` (nested levels as :func:`~.search._certify_pool`).

    ``lasting``: ``(fine pool, order)`` of :func:`lasting_screen`, walked the same way after
    the proxy's order, level by level, until one pair of the level certifies (at most four
    tried; a pair of both pools is certified once); its certified designs join the ranking
    (``info["lasting"]`` counts them)."""
    ep_cache: dict = {}
    faults: list = []
    done: dict = {}  # (topology index, K bytes) -> certify_one's answer

    def certify_pair(s_star, bl, ti, K):
        key = (ti, np.asarray(K, dtype=float).tobytes())
        if key not in done:
            done[key] = certify_one(tops[ti], K, s_star, setup, klass, faults, ep_cache, bl)
        return done[key]

    def certify(i: int):
        return certify_pair(*pool[i])

    memo, keep = walk_levels(
        pool, order, setup, certify, lambda m: m is not None, clock=clock, bar=bar
    )
    certified = [(memo[i][0], pool[i][2], pool[i][3]) for i in keep]
    episodes = {id(memo[i][0]): memo[i][1] for i in keep}
    if lasting is not None and lasting[1]:
        fine, f_order = lasting
        n_done = len(done)

        def certify_fine(j: int):
            return certify_pair(*fine[j])

        # one lasting design per level (at most four tried): the screen at σ* is a proxy
        # of the certified σ's run, and the final ranking re-simulates every design
        f_memo, f_keep = walk_levels(
            fine, f_order, replace(setup, candidates=1), certify_fine, lambda m: m is not None,
            clock=clock, bar=bar,
        )  # fmt: skip
        seen = {id(c) for c, _ti, _K in certified}
        new = [j for j in f_keep if id(f_memo[j][0]) not in seen]
        certified += [(f_memo[j][0], fine[j][2], fine[j][3]) for j in new]
        episodes.update({id(f_memo[j][0]): f_memo[j][1] for j in new})
        info.setdefault("lasting", {}).update(
            certify_attempts=len(done) - n_done, certified=len(new)
        )
    info["certify_attempts"] = len(done)
    info["certified"] = len(certified)
    if faults:
        info["solver_failures"] = len(faults)
    if not certified:
        if clock is not None and clock.skipped.get("certify"):
            raise clock.nothing_certified(setup.what, len(done))
        cls = f"D({klass['max_attack']}, {klass['min_gap']})"
        if faults:
            raise CertificateSearchError(
                f"no screened design certifies the class {cls}, but {len(faults)} solves "
                f"ended in a solver fault, so this is no proof (last: {faults[-1]})",
                condition="required budget",
                details={"solver_failures": len(faults), "tried": len(done)},
            ) from faults[-1]
        raise InfeasibleDesignError(
            f"no screened design certifies the class {cls} with the episode certificate "
            f"({len(done)} designs tried in the order of the proxy)",
            condition="required budget",
            details={"required_budget": setup.r_req, "tried": len(done), "best_budget": None},
        )
    return certified, episodes
