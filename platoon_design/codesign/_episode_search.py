"""The episode route of :func:`~platoon_design.codesign.co_design` (``certificate="episode"``).

* :func:`screen_period`: the necessary condition of any certificate of ``D(a, g)`` at
  ``σ = 0``: every worst period map ``S_j^g G_j^k`` (``k = 1 … a``) of every mode has spectral
  radius below one (dense per-mode powers, vectorised over modes);
* :func:`certify_pool`: the pairs in the proxy's order, ``σ`` maximised by bisection on the
  clock-automaton certificate (:func:`~platoon_design.codesign._episode_sigma.largest_sigma_episode`),
  the one-step certificate's ``σ`` taken when larger (so this route never certifies a smaller
  ``σ`` for a pair than ``certificate="one_step"``), nested in ``grid`` as
  :func:`~platoon_design.codesign.search._certify_pool`.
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
from .search import walk_levels

__all__: list[str] = []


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


def certify_one(top, K, s_star, setup: _Setup, klass: dict, faults: list, cache=None):
    """``(ModalCertificate at σ, DwellEpisodeCertificate or None)`` of one pair, or ``None``.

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
    if s_ep < _one_step_upper(model, K, Kg, lam, a, g):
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


def certify_pool(pool, order, tops, setup: _Setup, info: dict, klass: dict, clock=None, bar=None):
    """Certify in the proxy's order, keep ``candidates``: ``[(cert, ti, K)]`` and the episode
    certificates by ``id(cert)`` (nested levels as :func:`~.search._certify_pool`)."""
    ep_cache: dict = {}
    faults: list = []

    def certify(i: int):
        s_star, _bl, ti, K = pool[i]
        return certify_one(tops[ti], K, s_star, setup, klass, faults, ep_cache)

    memo, keep = walk_levels(
        pool, order, setup, certify, lambda m: m is not None, clock=clock, bar=bar
    )
    info["certify_attempts"] = len(memo)
    info["certified"] = len(keep)
    if faults:
        info["solver_failures"] = len(faults)
    certified = [(memo[i][0], pool[i][2], pool[i][3]) for i in keep]
    episodes = {id(memo[i][0]): memo[i][1] for i in keep}
    if not certified:
        if clock is not None and clock.skipped.get("certify"):
            raise clock.nothing_certified(setup.what, len(memo))
        cls = f"D({klass['max_attack']}, {klass['min_gap']})"
        if faults:
            raise CertificateSearchError(
                f"no screened design certifies the class {cls}, but {len(faults)} solves "
                f"ended in a solver fault, so this is no proof (last: {faults[-1]})",
                condition="required budget",
                details={"solver_failures": len(faults), "tried": len(memo)},
            ) from faults[-1]
        raise InfeasibleDesignError(
            f"no screened design certifies the class {cls} with the episode certificate "
            f"({len(memo)} designs tried in the order of the proxy)",
            condition="required budget",
            details={"required_budget": setup.r_req, "tried": len(memo), "best_budget": None},
        )
    return certified, episodes
