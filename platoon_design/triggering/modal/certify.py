"""Certify one gain and threshold: :func:`certify_modal` and its numpy re-check."""

from __future__ import annotations

import math
import time
import warnings
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from ... import lmi
from ..._checks import check_choice, check_real
from ...attacks import GainAttack
from ...errors import CertificateSearchError, InfeasibleDesignError, SolverInaccurateWarning
from ...model import PlatoonModel
from ...topology import Topology
from ..limits import budget_bound
from ._inputs import _attack_gain, _gain, _model, _symmetric_modes
from .blocks import _Blocks
from .frequency import mode_decay_limit, mode_sigma_limit
from .recheck import _kron_check, _mode_check
from .result import ModalCertificate

__all__ = ["certify_modal"]

#: Relative back-off of a rate below its frequency-domain limit before it is certified.
_BACKOFF = 1e-4
#: The top of :func:`_min_gamma`'s doubling ladder ``1, 3, 7, …`` in the free-multiplier form
#: (``2² − 1``; the ``τ_d = 1`` form's ladder goes on to ``2¹⁹ − 1``). The free form is solved
#: only where the first form found no finite ``γ`` at all; numerically it is not monotone in
#: ``γ`` (``(1 + γ)P̃`` with ``P̃ ⪰ I``: BD50 Euler under attack is certified at ``γ = 1.58``
#: and not at ``γ = 1023``), so it is not probed at the top, and two rungs bound its cost (a free
#: solve at N = 100 costs 0.7 s where the first form's costs 0.2 s).
_FREE_LADDER_TOP = 2.0**2 - 1
#: Largest relative back-off tried (the last rate tried is half the limit, never ``α ≤ 0``).
_BACKOFF_MAX = 0.5
#: Largest ``N`` for which the assembled ``2N×2N`` ``P`` is also checked densely (``np.kron``).
_DENSE_FINISH = 30


def _full_P(topology: Topology, Pm: np.ndarray) -> np.ndarray:
    k = Pm.shape[1]  # states per vehicle
    lam, UI = _eigenbasis(topology, k)
    n = lam.size
    D = np.zeros((k * n, k * n))
    for j in range(n):
        D[k * j : k * j + k, k * j : k * j + k] = Pm[j]
    P = UI @ D @ UI.T
    return 0.5 * (P + P.T)


#: ``(H bytes, k) → (λ, U ⊗ I_k)`` of the last few topologies (the σ search finishes many
#: certificates of one topology; ``np.linalg.eigh`` of the same ``H`` gives the same bits).
_EIGENBASES: OrderedDict = OrderedDict()


def _eigenbasis(topology: Topology, k: int):
    """``(λ, U ⊗ I_k)`` of the symmetric ``H`` (``np.linalg.eigh``), cached."""
    H = np.asarray(topology.H, dtype=float)
    key = (H.shape, H.tobytes(), k)
    hit = _EIGENBASES.get(key)
    if hit is None:
        lam, U = np.linalg.eigh(H)
        hit = (lam, np.kron(U, np.eye(k)))
        for a in hit:
            a.setflags(write=False)
        _EIGENBASES[key] = hit
        while len(_EIGENBASES) > 4:
            _EIGENBASES.popitem(last=False)
    else:
        _EIGENBASES.move_to_end(key)
    return hit


def certify_modal(
    topology: Topology,
    K,
    *,
    sigma: float,
    attack: GainAttack | None = None,
    model: PlatoonModel | None = None,
    objective: str = "max_decay",
    alpha: float | None = None,
    solver: str = "CLARABEL",
    tol: float = 1e-4,
) -> ModalCertificate:
    r"""Certify decay (and growth under attack) with one ``n×n`` quadratic per mode of ``H``.

    ``n`` is the model's number of states (``2×2`` blocks for the double integrators,
    ``3×3`` for the actuator-lag model, ``n×n`` for ``from_matrices``).

    Parameters
    ----------
    topology : Topology
        Topology with a symmetric ``H`` (undirected; a directed one raises
        :class:`~platoon_design.errors.NotSupportedError`).
    K : array_like (1, n) or GainDesign
        Single-input gain used by every follower (``[k_p, k_v]``, ``[k_p, k_v, k_a]``, ...).
    sigma : float
        Static threshold ``σ ≥ 0``.
    attack : GainAttack, optional
        Attack on **every** follower (it overwrites the velocity gain ``K[0, 1]``, the other
        entries keep their values); ``None``: decay only.
    model : PlatoonModel, optional
    objective : {"max_decay", "max_budget"}
        ``"max_decay"``: the largest ``α`` (to ``tol``), then the smallest ``γ`` at it.
        ``"max_budget"``: maximise ``budget_bound(α, γ_min(α))`` over a grid of ``α``.
    alpha : float, optional
        Certify exactly this decay (then the smallest ``γ``); overrides ``objective``.
    solver : str
    tol : float
        Relative resolution of the bisections.

    Returns
    -------
    ModalCertificate

    Raises
    ------
    InfeasibleDesignError
        No decay certificate at ``σ`` (condition ``"trigger threshold sigma (modal decay
        certificate)"``), or no finite growth.
    NotSupportedError
        ``H`` is not symmetric (directed topology).
    SolverError
        A solve failed (exception, error or inaccurate status, non-finite values): never
        read as "not certified"; a reported solution that fails the numpy re-check is a
        :class:`~platoon_design.errors.CertificateSearchError`.
    ValueError, TypeError
        Bad input; a partial attack; ``σ < 0``.

    Examples
    --------
    >>> from platoon_design import Topology, design_gains
    >>> gd = design_gains(Topology.bidirectional(6), xi=0.98 ** 0.5)
    >>> c = certify_modal(gd.topology, gd, sigma=1e-4)
    >>> round(c.alpha, 4)
    0.0048
    """
    t0 = time.perf_counter()
    lam = _symmetric_modes(topology, "certify_modal")
    model = _model(model, K)
    Kv = _gain(K, model.n_states)
    sigma = check_real("sigma", sigma, low=0.0)
    objective = check_choice("objective", objective, ("max_decay", "max_budget"))
    alpha_req = check_real(
        "alpha", alpha, low=0.0, high=1.0, low_open=True, high_open=True, allow_none=True
    )
    tol = check_real("tol", tol, low=0.0, low_open=True)
    solver = lmi.check_solver(solver)
    n = topology.n
    Kg = _attack_gain(attack, Kv, n)
    blocks = _Blocks(model, Kv, Kg, lam)
    return _certify(topology, blocks, sigma, objective, alpha_req, solver, tol, t0)


@dataclass(frozen=True)
class _Context:
    """What :func:`_finish` needs besides the solution and its rates."""

    tau_d: float  # decay multiplier (scaled: 1 for σ > 0, 0 at σ = 0)
    tau_g: float | None  # growth multiplier (scaled), None without attack
    a_star: float  # frequency-domain decay limit
    binding: float  # eigenvalue of the binding block (nan at σ = 0)
    solver: str
    status: str
    nsolves: int
    t0: float  # perf_counter at the start of the call


def _rates(blocks: _Blocks, sol: dict, s: float) -> tuple[float, float]:
    """Exact ``(α, γ)`` certified by a joint solution (numpy, :meth:`_Blocks.exact_rate`)."""
    a = 1.0 - blocks.exact_rate("nom", sol["Pt"], 1.0 if s > 0 else 0.0, s)
    g = blocks.exact_rate("att", sol["Pt"], sol["tau_g"], s) - 1.0
    return a, g


def _decay_limit(blocks: _Blocks, sigma: float) -> tuple[float, float]:
    """Frequency-domain decay limit ``min_j α*(λ_j)`` and its eigenvalue; raises if none."""
    model, Kv, lam = blocks.model, blocks.K, blocks.lam
    a_modes = mode_decay_limit(Kv, lam, sigma=sigma, model=model)
    a_star = float(a_modes.min())
    binding = float(lam[int(np.argmin(a_modes))]) if sigma > 0 else math.nan
    if not a_star > 0:
        sig_lim, lam_b = float(mode_sigma_limit(Kv, lam, model=model).min()), None
        raise InfeasibleDesignError(
            f"the trigger threshold sigma={sigma:.6g} admits no mode-dependent decay "
            f"certificate for K={Kv.ravel().tolist()} (largest certifiable sigma "
            f"{sig_lim:.6g}; frequency-domain condition sigma*||G_lambda||^2 < 1 fails)",
            condition="trigger threshold sigma (modal decay certificate)",
            details={"sigma": sigma, "sigma_limit": sig_lim, "binding": lam_b},
        )
    return a_star, binding


def _decay_solution(dec, sigma: float, a_star: float, alpha_req, solver: str) -> dict:
    """Back off from the closed-form limit until the decay LMI certifies (or ``alpha_req``)."""
    a_try = a_star * (1 - _BACKOFF) if alpha_req is None else alpha_req
    sol = dec.solve(sigma, a_try, None, solver)
    back = _BACKOFF
    while sol is None and alpha_req is None and back < _BACKOFF_MAX:
        back = min(4 * back, _BACKOFF_MAX)  # never past half the limit (never α ≤ 0)
        a_try = a_star * (1 - back)
        sol = dec.solve(sigma, a_try, None, solver)
    if sol is None:
        raise InfeasibleDesignError(
            f"the modal decay LMI is not certified at alpha={a_try:.6g} (sigma={sigma:.6g}; "
            f"frequency-domain limit {a_star:.6g})",
            condition="trigger threshold sigma (modal decay certificate)",
            details={"sigma": sigma, "alpha": a_try, "alpha_limit": a_star},
        )
    return sol


def _min_gamma(joint, blocks: _Blocks, sigma: float, a: float, solver: str, tol: float):
    """Smallest certified growth at decay ``a`` (bisection on the joint LMI): ``(γ, sol)``."""
    s = math.sqrt(sigma)
    # a finite γ by doubling, in the τ_d = 1 form and only if that form finds none in the
    # free-multiplier form (blocks._Problem.solve) up to _FREE_LADDER_TOP; the bisection
    # keeps the form that found γ
    for form in (False, True) if joint.positive else (False,):
        top = _FREE_LADDER_TOP if form else 1e6
        lo, hi = -1.0 + 1e-9, 1.0
        best = joint.solve(sigma, a, hi, solver, free=form)
        while best is None and 2 * hi + 1 <= top:
            lo, hi = hi, 2 * hi + 1
            best = joint.solve(sigma, a, hi, solver, free=form)
        if best is not None:
            break
    if best is None:
        return None, None
    g_b = blocks.exact_rate("att", best["Pt"], best["tau_g"], s) - 1.0
    hi = min(hi, g_b)
    while hi - lo > tol * max(1.0, abs(hi)):
        mid = 0.5 * (lo + hi)
        sm = joint.solve(sigma, a, mid, solver, free=form)
        if sm is None:
            lo = mid
        else:
            g_m = blocks.exact_rate("att", sm["Pt"], sm["tau_g"], s) - 1.0
            best, hi = sm, max(lo, min(mid, g_m))
    return hi, best


def _growth_solution(joint, blocks, sigma, alpha_c, objective, alpha_req, solver, tol) -> dict:
    """The joint decay-growth solution: smallest ``γ`` near ``α`` or the best budget."""
    if alpha_req is not None or objective == "max_decay":
        # α within 10⁻³ of the decay-only rate; a joint LMI that is numerically too tight
        # there (long platoons: the decay-only point sits at the frequency-domain limit)
        # backs off to 1 %, 10 %, 50 % below it
        a_use, jsol = alpha_req, None
        for back in (1e-3, 1e-2, 0.1, 0.5) if alpha_req is None else (None,):
            if back is not None:
                a_use = alpha_c * (1 - back)
            _, jsol = _min_gamma(joint, blocks, sigma, a_use, solver, tol)
            if jsol is not None:
                break
        if jsol is None:
            raise InfeasibleDesignError(
                f"no finite growth is certified with alpha={a_use:.6g} at sigma={sigma:.6g}",
                condition="growth certificate (attacked steps)",
                details={"sigma": sigma, "alpha": a_use},
            )
        return jsol
    s = math.sqrt(sigma)
    best_r, jsol = -1.0, None
    for f in (0.05, 0.15, 0.3, 0.5, 0.7, 0.85, 0.95, 0.99):
        _, sj = _min_gamma(joint, blocks, sigma, f * alpha_c, solver, tol)
        if sj is None:
            continue
        a, g = _rates(blocks, sj, s)
        r = budget_bound(a, g) if a > 0 else 0.0
        if r > best_r:
            best_r, jsol = r, sj
    if jsol is None:
        raise InfeasibleDesignError(
            f"no decay/growth pair is certified at sigma={sigma:.6g}",
            condition="growth certificate (attacked steps)",
            details={"sigma": sigma},
        )
    return jsol


def _certify(topology, blocks, sigma, objective, alpha_req, solver, tol, t0):
    """:func:`certify_modal` on prepared (cached) blocks."""
    s = math.sqrt(sigma)
    probs = [blocks.problem(sigma, joint=False)]
    solves0 = [probs[0].solves]
    a_star, binding = _decay_limit(blocks, sigma)
    sol = _decay_solution(probs[0], sigma, a_star, alpha_req, solver)
    tau_d = 1.0 if s > 0 else 0.0
    alpha_c = 1.0 - blocks.exact_rate("nom", sol["Pt"], tau_d, s)
    gamma_c, tau_g = None, None
    if blocks.Kg is not None:
        probs.append(blocks.problem(sigma, joint=True))
        solves0.append(probs[1].solves)
        sol = _growth_solution(probs[1], blocks, sigma, alpha_c, objective, alpha_req, solver, tol)
        alpha_c, gamma_c = _rates(blocks, sol, s)
        tau_g = sol["tau_g"] if s > 0 else 0.0
    if not alpha_c > 0:
        # the LMI demanded alpha > 0: a solution that gives none is a solver fault (issue 24.3)
        raise CertificateSearchError(
            f"{solver} returned status {probs[-1].status!r} for the modal trigger LMI but its "
            f"point fails the numpy re-check: the certificate gives alpha={alpha_c:.3e} <= 0",
            condition="modal decay certificate re-check",
            details={"alpha": alpha_c, "sigma": sigma},
        )
    status = probs[-1].status  # a solver failure raised SolverError (blocks._Problem.solve)
    nsolves = sum(p.solves - n0 for p, n0 in zip(probs, solves0, strict=True))
    ctx = _Context(tau_d, tau_g, a_star, binding, solver, status, nsolves, t0)
    return _finish(topology, blocks, sigma, sol, alpha_c, gamma_c, ctx)


def _recheck_margins(blocks, sigma, sol, a_rep, g_rep, ctx) -> dict:
    """Numpy re-check of a solution at the reported rates; raises if it does not hold."""
    s = math.sqrt(sigma)
    Pt, tau_d, tau_g = sol["Pt"], ctx.tau_d, ctx.tau_g
    margins = {
        "decay_lmi_max_eig": lmi.rel_max_eig(blocks.numeric("nom", Pt, tau_d, s, 1.0 - a_rep)),
        "P_modes_min_eig": float(np.linalg.eigvalsh(Pt)[:, 0].min()),
        "solver_margin_t": sol["t"],
        "alpha_frequency_limit": ctx.a_star,
        "inaccurate_solve": float(bool(sol.get("inaccurate"))),
    }
    if g_rep is not None:
        margins["growth_lmi_max_eig"] = lmi.rel_max_eig(
            blocks.numeric("att", Pt, tau_g, s, 1.0 + g_rep)
        )
    bad = [k for k in ("decay_lmi_max_eig", "growth_lmi_max_eig") if margins.get(k, -1) >= 0]
    if bad or margins["P_modes_min_eig"] <= 0:
        # the solver reported a point meeting the LMI at these rates: a solver fault
        raise CertificateSearchError(
            f"numpy re-check of the modal certificate failed: {bad or 'P_j not positive definite'}",
            condition="certificate re-check",
            details=margins,
        )
    return margins


def _recheck_original(blocks, topology, sigma, Pm, P, kap, a_rep, g_rep, ctx, margins) -> None:
    """The certificate as stored (``P_j``, multipliers ``κ``) re-checked in original coordinates.

    Block by block in ``H``'s eigenbasis (exact for a symmetric ``H``, every ``N``) and, for
    ``N ≤`` :data:`_DENSE_FINISH`, the assembled ``P`` on the dense ``np.kron`` closed loop.
    Raises :class:`~platoon_design.errors.CertificateSearchError` (condition
    ``"certificate re-check"``) if one fails: the solver's point is no certificate.
    """
    model, lam = blocks.model, blocks.lam
    kg = None if ctx.tau_g is None else ctx.tau_g * kap
    phases = [("decay", blocks.K, 1.0 - a_rep, ctx.tau_d * kap)]
    if g_rep is not None:
        phases.append(("growth", blocks.Kg, 1.0 + g_rep, kg))
    dense = P.size and topology.n <= _DENSE_FINISH
    H = np.asarray(topology.H, dtype=float) if dense else None
    bad = []
    for name, Kx, rate, k in phases:
        eig = _mode_check(model, lam, Pm, Kx, rate, k, sigma)
        margins[f"{name}_modes_max_eig"] = eig
        if not eig < 0:
            bad.append(f"{name}_modes_max_eig")
        if dense:
            eig = _kron_check(model, H, P, Kx, rate, k, sigma)[1]
            margins[f"{name}_kron_max_eig"] = eig
            if not eig < 0:
                bad.append(f"{name}_kron_max_eig")
    if bad:
        raise CertificateSearchError(
            f"numpy re-check of the modal certificate in vehicle coordinates failed: {bad}",
            condition="certificate re-check",
            details=dict(margins),
        )


def _warn_inaccurate(stacklevel: int = 3) -> None:
    warnings.warn(
        "the accepted modal certificate came from an inaccurate solve; it was re-checked "
        "with numpy eigenvalues",
        SolverInaccurateWarning,
        stacklevel=stacklevel,
    )


def _finish(topology, blocks, sigma, sol, alpha_c, gamma_c, ctx: _Context) -> ModalCertificate:
    """Re-check a solution with numpy and assemble the :class:`ModalCertificate`."""
    Kv, Kg, lam = blocks.K, blocks.Kg, blocks.lam
    n = topology.n
    a_rep = alpha_c - 1e-9 * max(1.0, abs(alpha_c))
    g_rep = None if gamma_c is None else gamma_c + 1e-9 * max(1.0, abs(gamma_c))
    margins = _recheck_margins(blocks, sigma, sol, a_rep, g_rep, ctx)
    # original coordinates: P_j = L_jᵀ P̃_j L_j; multipliers of σ‖q̂‖² − ‖e‖² are τ/σ
    Pm = np.swapaxes(blocks.L, 1, 2) @ sol["Pt"] @ blocks.L
    Pm = 0.5 * (Pm + np.swapaxes(Pm, 1, 2))
    P = _full_P(topology, Pm) if n <= 400 else np.zeros((0, 0))
    kap = 1.0 / sigma if sigma > 0 else 0.0
    _recheck_original(blocks, topology, sigma, Pm, P, kap, a_rep, g_rep, ctx, margins)
    if sol.get("inaccurate"):
        _warn_inaccurate()
    stats = lmi.SolverStats(ctx.solver, ctx.status, ctx.nsolves, time.perf_counter() - ctx.t0)
    return ModalCertificate(
        sigma=float(sigma),
        alpha=float(a_rep),
        gamma=None if g_rep is None else float(g_rep),
        budget=None if g_rep is None else budget_bound(a_rep, g_rep),
        K=Kv.copy(),
        Kg=None if Kg is None else Kg.copy(),
        eigenvalues=lam,
        P_modes=Pm,
        P=P,
        tau_decay=ctx.tau_d * kap,
        tau_growth=None if ctx.tau_g is None else ctx.tau_g * kap,
        binding_eigenvalue=ctx.binding,
        margins=margins,
        solver_stats=stats,
    )


def _best_budget(topology, K, *, sigma, attack, model, solver) -> float | None:
    """The best one-step budget :func:`certify_modal` certifies at ``σ`` (``None``: none)."""
    try:
        return certify_modal(
            topology,
            K,
            sigma=sigma,
            attack=attack,
            model=model,
            objective="max_budget",
            solver=solver,
        ).budget
    except InfeasibleDesignError:
        return None
