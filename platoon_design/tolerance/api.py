r"""``attack_tolerance``: the tolerable attack budget, bracketed.

Conventions
-----------
* **Budget.** Dwell-time family: the class ``D(a, g)`` (attacks ``≤ a`` steps, gaps
  ``≥ g``), ``a`` fixed by the query, budget ``a/(a + g)`` (its largest long-run attacked
  fraction). Average family: an :class:`~platoon_design.attacks.AttackBudget`, ``ζ₀, F₀, f₀``
  fixed by the query, budget ``τ₀``. Both classes grow with the budget, so tolerability is
  monotone and the tolerable budget lies in ``[certified, falsified)``.
* **Certified** (lower end): the largest budget whose class carries a re-checked episode
  certificate (:mod:`platoon_design.tolerance.certificates`), found by bisection on the gap
  (dwell) or on ``τ₀`` (average; resolution ``tol``).
* **Falsified** (upper end): the smallest budget whose class holds a schedule found by the
  worst-case search (:mod:`platoon_design.tolerance.search`) that breaks consensus. For
  ``σ = 0`` the proof is ``ρ(Φ) > 1`` of the one-period map; for ``σ > 0`` it is a
  simulated trajectory (static trigger) that grows by the factor ``growth``.
* **Status** of the query class: ``"certified"``, ``"falsified"`` or ``"open"``.
* The closed loop is that of :func:`~platoon_design.simulation.simulate` with
  ``control="every_step"`` (the gain in force at each step is ``K_g`` on attacked steps of
  targeted followers). ``control="held"`` (attacks latched between broadcasts) is not
  covered.
"""

from __future__ import annotations

import math
import numbers
import time
from dataclasses import dataclass, field

import numpy as np

from .._checks import check_choice, check_int, check_real, check_type
from ..attacks import AttackBudget, AttackSequence, GainAttack
from ..model import PlatoonModel
from ..synthesis import GainDesign
from ..topology import Topology
from ._loops import Loops, full_loops, modal_loops, pnorm_sq, spectral_radius
from .certificates import (
    THETA,
    AutomatonSDP,
    EpisodeCertificate,
    any_sigma,
    budget_automaton,
    dwell_automaton,
)
from .classes import DwellTime
from .search import (
    Counterexample,
    Word,
    largest_falsified_gap,
    make_counterexample,
    period_norms,
    search_average,
    search_dwell,
    strongest_average,
)

__all__ = [
    "ToleranceResult",
    "ToleranceSweep",
    "attack_tolerance",
    "one_step_budget",
    "tolerance_sweep",
]

#: Largest platoon for the full ``2N``-dimensional certificates.
FULL_MAX = 12
#: Step factors ``ρ₁`` tried by the average-class certificate (first success wins).
RHO_GRID = (0.995, 0.99, 0.998, 0.9995)


# ---------------------------------------------------------------------------- inputs
def _parse_attack(attack, family: str):
    ga = GainAttack()
    if isinstance(attack, tuple):
        if len(attack) != 2:
            raise TypeError(
                "attack must be a class or a pair (class, GainAttack), "
                f"got a tuple of length {len(attack)}"
            )
        attack, ga = attack
        check_type("attack[1]", ga, GainAttack)
    if family == "dwell":
        if isinstance(attack, AttackSequence):
            return DwellTime.from_sequence(attack), ga
        if isinstance(attack, DwellTime):
            return attack, ga
        raise TypeError(
            "attack must be a DwellTime or an AttackSequence for family='dwell', "
            f"got {type(attack).__name__}"
        )
    if isinstance(attack, AttackBudget):
        return attack, ga
    raise TypeError(
        f"attack must be an AttackBudget for family='average', got {type(attack).__name__}"
    )


def _parse_sigma(triggering, n: int):
    """``σ`` (float or per-follower array) from ``None``, a number or a trigger object."""
    if triggering is None:
        return 0.0
    if isinstance(triggering, numbers.Real) and not isinstance(triggering, bool):
        return check_real("triggering", triggering, low=0.0)
    scheme = getattr(triggering, "scheme", None)
    if scheme == "periodic":
        return 0.0
    if scheme == "dynamic":
        raise ValueError(
            "triggering: dynamic triggering (56)-(57) is not covered by the episode "
            "certificates; pass a static threshold (a number or a StaticTrigger)"
        )
    if scheme == "static" and hasattr(triggering, "sigma"):
        s = triggering.sigma
        if isinstance(s, numbers.Real):
            return check_real("triggering.sigma", s, low=0.0)
        arr = np.asarray(s, dtype=float).reshape(-1)
        if arr.size != n:
            raise ValueError(
                f"triggering.sigma has {arr.size} per-follower values but the platoon has {n}"
            )
        if np.any(arr < 0) or not np.all(np.isfinite(arr)):
            raise ValueError("triggering.sigma must hold finite values >= 0")
        return float(arr[0]) if np.all(arr == arr[0]) else arr
    raise TypeError(
        "triggering must be None, a threshold sigma >= 0, a StaticTrigger / PeriodicTrigger "
        f"or a static triggering design, got {type(triggering).__name__}"
    )


def _loops_for(gd: GainDesign, ga: GainAttack, method: str, sigma):
    n = gd.topology.n
    mask = ga.target_mask(n)
    Kg = ga.attacked_gain(gd.K)
    if method == "auto":
        method = "modal" if mask.all() else "full"
    if method == "modal" and not mask.all():
        raise ValueError(
            "method='modal' needs every follower attacked (GainAttack targets=None): an "
            "attack on a subset does not decouple in the eigenbasis of H; use method='full'"
        )
    if method == "full" and n > FULL_MAX:
        raise ValueError(
            f"method='full' builds 2N x 2N node matrices; N = {n} exceeds FULL_MAX = {FULL_MAX}"
        )
    if method == "modal" and isinstance(sigma, np.ndarray):
        sigma = float(np.max(sigma))  # the aggregated rule with the largest threshold
    loops = (
        modal_loops(gd.topology, gd.model, gd.K, Kg)
        if method == "modal"
        else full_loops(gd.topology, gd.model, gd.K, Kg, mask)
    )
    return loops, method, Kg, sigma


# ---------------------------------------------------------------------------- one-step
def _one_step_block(S: np.ndarray, G: np.ndarray) -> float:
    """Best one-step budget ``ln(1/μ_S)/(ln(1/μ_S) + ln μ_G)`` over 2×2 ``P`` (grid + simplex)."""
    from scipy.optimize import minimize

    def budget(x, y):
        L = np.zeros((*np.broadcast(x, y).shape, 2, 2))
        L[..., 0, 0] = 1.0
        L[..., 1, 0] = x
        L[..., 1, 1] = np.exp(y)
        P = L @ np.swapaxes(L, -1, -2)
        muS = pnorm_sq(S, P, P)
        muG = pnorm_sq(G, P, P)
        with np.errstate(divide="ignore", invalid="ignore"):
            a = -np.log(muS)
            r = np.where(muG <= 1.0, 1.0, a / (a + np.log(muG)))
        return np.where(muS < 1.0, r, 0.0)

    xs = np.concatenate([-np.logspace(-2, 3, 60)[::-1], [0.0], np.logspace(-2, 3, 60)])
    ys = np.linspace(-8.0, 8.0, 81)
    X, Y = np.meshgrid(xs, ys)
    R = budget(X, Y)
    k = int(np.argmax(R))
    x0 = np.array([X.flat[k], Y.flat[k]])
    res = minimize(
        lambda z: -float(budget(z[0], z[1])),
        x0,
        method="Nelder-Mead",
        options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 2000},
    )
    return float(max(R.flat[k], -res.fun))


def one_step_budget(
    gain_design: GainDesign, *, attack: GainAttack | None = None
) -> tuple[float, float]:
    """Best one-step quadratic budget (mode-wise ``P``) and the spectral limit of any such.

    A one-step certificate ``V(Sx) ≤ (1 − α)V(x)``, ``V(Gx) ≤ (1 + γ)V(x)`` certifies every
    schedule whose long-run attacked fraction is below ``ln(1/(1−α))/(ln(1/(1−α)) +
    ln(1+γ))``; since ``1 − α ≥ ρ(S)²`` and ``1 + γ ≥ ρ(G)²``, no quadratic ``V`` beats
    ``ln(1/ρ(S)²)/(ln(1/ρ(S)²) + ln ρ(G)²)``. Every follower is attacked (modal form); the
    best ``P`` of each mode is found on a grid refined by Nelder–Mead (any ``P`` gives a
    valid lower bound, computed with numpy).

    Parameters
    ----------
    gain_design : GainDesign
    attack : GainAttack, optional
        The attacked gain (default ``k_v = 3.25``); its targets must be all followers.

    Returns
    -------
    budget, limit : float
        The best one-step budget found and the spectral limit of any one-step certificate.

    Examples
    --------
    >>> from platoon_design import Topology, design_gains
    >>> r, limit = one_step_budget(design_gains(Topology.bidirectional(6), xi=0.98 ** 0.5))
    >>> round(limit, 4), bool(0.026 < r <= limit)
    (0.0267, True)
    """
    check_type("gain_design", gain_design, GainDesign)
    ga = GainAttack() if attack is None else check_type("attack", attack, GainAttack)
    loops, _method, _Kg, _s = _loops_for(gain_design, ga, "modal", 0.0)
    r1, lim = _one_step_loops(loops)
    return float(r1), float(lim)


def _one_step_loops(loops: Loops) -> tuple[float | None, float | None]:
    if not loops.modal:
        return None, None
    best, limit = 1.0, 1.0
    for b in range(loops.blocks):
        S, G = loops.S[b], loops.G[b]
        rs, rg = float(spectral_radius(S)), float(spectral_radius(G))
        if rs >= 1.0:
            return 0.0, 0.0
        if rg <= 1.0:
            # G Schur: a one-step certificate may still need growth if P is shared
            pass
        else:
            a = -2.0 * math.log(rs)
            limit = min(limit, a / (a + 2.0 * math.log(rg)))
        best = min(best, _one_step_block(S, G))
    return best, limit


# ---------------------------------------------------------------------------- stats
@dataclass
class _Stats:
    solves: int = 0
    seconds: float = 0.0

    def add(self, sdp: AutomatonSDP) -> None:
        self.solves += sdp.solves
        self.seconds += sdp.seconds


def _groups(loops: Loops, sigma) -> list[list[int]]:
    """Blocks solved together: independent for ``σ = 0``, jointly (shared τ) otherwise."""
    order = list(range(loops.blocks))[::-1]  # largest eigenvalue first: usually the hardest
    if loops.modal and any_sigma(sigma):
        return [order]
    return [[b] for b in order]


# ---------------------------------------------------------------------------- dwell bounds
def _bisect_gap(attempt, group, lo, hi, certs):
    """Bisect between a gap ``lo`` not certified and ``hi`` certified (with ``certs``).

    Returns the smallest certified gap and its certificates.
    """
    while hi - lo > 1:
        mid = (lo + hi) // 2
        cm = attempt(group, mid)
        if cm is not None:
            hi, certs = mid, cm
        else:
            lo = mid
    return hi, certs


def _certify_dwell(loops, a, g_query, *, lift, sigma, solver, max_gap, segment, stats, g_floor=0):
    """Smallest certified gap (bisection; for ``σ > 0`` galloping up from ``g_floor``).

    ``g_floor``: a gap known not to be certifiable (for ``σ > 0``, ``g_c(σ=0) − 1``: the
    class of trigger errors grows with ``σ``, so ``g_c`` is non-decreasing in ``σ``).
    """
    seg = segment if any_sigma(sigma) else None

    def attempt(group, g):
        aut = dwell_automaton(a, g, lift, segment=seg)
        const = (1.0 - THETA) ** np.array([e[3] for e in aut.edges], dtype=float)
        sdp = AutomatonSDP(loops, group, aut, const, sigma, solver)
        certs = sdp.solve(klass={"max_attack": a, "min_gap": g, "lift": lift})
        stats.add(sdp)
        return certs

    worst, certs_all = 0, []
    if seg is not None:
        for group in _groups(loops, sigma):
            lo, step = g_floor, 1
            hi = lo + step
            c = attempt(group, hi)
            while c is None:
                if hi >= max_gap:
                    return None, []
                lo, step = hi, 2 * step
                hi = min(max_gap, lo + step)
                c = attempt(group, hi)
            hi, c = _bisect_gap(attempt, group, lo, hi, c)
            worst = max(worst, hi)
            certs_all += c
        certs_all.sort(key=lambda ce: ce.block)
        return worst, certs_all
    for group in _groups(loops, sigma):
        c = attempt(group, 1)  # most modes need no gap at all
        if c is not None:
            worst = max(worst, 1)
            certs_all += c
            continue
        hi = max(2, g_query)
        c = attempt(group, hi)
        while c is None:
            if hi >= max_gap:
                return None, []
            hi = min(max_gap, 2 * hi)
            c = attempt(group, hi)
        lo = 1  # tested above, not certified
        hi, c = _bisect_gap(attempt, group, lo, hi, c)
        worst = max(worst, hi)
        certs_all += c
    certs_all.sort(key=lambda ce: ce.block)
    return worst, certs_all


def _falsify_dwell(loops, a, g_hi, *, episodes, beam, extra_gap):
    return largest_falsified_gap(loops, a, g_hi, episodes=episodes, beam=beam, extra_gap=extra_gap)


# ---------------------------------------------------------------------------- average bounds
def _certify_average(loops, budget, T, tau_query, tau_hi, *, sigma, solver, max_levels, tol, stats):
    fT = budget.f0 * T
    groups = _groups(loops, sigma)
    best: dict[int, tuple[float, list]] = {}  # group index -> (largest certified tau, certs)
    failed: dict[int, float] = {}

    def attempt_group(gi, tau):
        if gi in best and best[gi][0] >= tau:
            return True
        if gi in failed and failed[gi] <= tau:
            return False
        bud = AttackBudget(budget.zeta0, tau, budget.F0, budget.f0)
        try:
            aut = budget_automaton(bud.zeta0, tau, T, max_levels=max_levels)
        except ValueError:  # the lattice would be too fine: not certified at this tau0
            failed[gi] = min(failed.get(gi, math.inf), tau)
            return False
        klass = dict(
            bud.to_dict(), **{k: aut.info[k] for k in ("a", "u", "h", "levels", "tau_eff")}
        )
        sdp = AutomatonSDP(loops, groups[gi], aut, np.ones(len(aut.edges)), sigma, solver)
        certs = None
        for rho in RHO_GRID:
            kap2 = min(1e6, rho ** (2.0 * (1.0 - 1.0 / fT)) * (1.0 - 1e-3))
            certs = sdp.solve(c_step=rho * rho, c_launch=kap2, klass=klass, launch_rate=fT)
            if certs is not None:
                break
        stats.add(sdp)
        if certs is None:
            failed[gi] = min(failed.get(gi, math.inf), tau)
            return False
        if gi not in best or best[gi][0] < tau:
            best[gi] = (tau, certs)
        return True

    def attempt(tau):
        return all(attempt_group(gi, tau) for gi in range(len(groups)))

    if attempt(tau_query):
        lo, hi = tau_query, max(tau_hi, tau_query)
    else:
        lo, hi = 0.0, tau_query  # lo = 0: nothing certified yet
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if attempt(mid):
            lo = mid
        else:
            hi = mid
    if lo <= 0.0:
        return None, []
    certs = []
    for gi in range(len(groups)):
        certs += best[gi][1]
    certs.sort(key=lambda ce: ce.block)
    return lo, certs


# ---------------------------------------------------------------------------- σ > 0 search
def _simulated_counterexample(
    family, word: Word, *, gd, Kg, targets, sigma, within, loops, growth, max_steps, initial_state
):
    """Replay a σ = 0 worst-case word under the static trigger; keep it if it grows."""
    from ..simulation import StaticTrigger, simulate

    exact = make_counterexample(
        family,
        word,
        topology=gd.topology,
        model=gd.model,
        K=gd.K,
        Kg=Kg,
        targets=targets,
        eigenvalue=float(loops.lambdas[word.block]) if loops.modal else math.nan,
        within=within,
        initial_state=initial_state,
        growth_target=growth,
        max_steps=max_steps,
    )
    periods = max(1, max_steps // exact.period) if exact.growth < growth else exact.periods
    steps = periods * exact.period
    mask = np.tile(exact.sequence.mask[: exact.period], periods)
    seq = AttackSequence.from_mask(mask, gd.model.sampling_time)
    res = simulate(
        gd.topology,
        gd.K,
        trigger=StaticTrigger(sigma),
        attack=(seq, exact.gain_attack()),
        steps=steps,
        initial_state=exact.initial_state,
        spacing=exact.spacing,
        model=gd.model,
    )
    norms = period_norms(res, exact.period)
    if not np.all(np.isfinite(norms)) or norms[-1] < growth * norms[0]:
        return None
    k = int(np.argmax(norms >= growth * norms[0]))
    norms = norms[: k + 1]
    mask = np.tile(exact.sequence.mask[: exact.period], k)
    return Counterexample(
        family=family,
        sequence=AttackSequence.from_mask(mask, gd.model.sampling_time),
        word=exact.word,
        period=exact.period,
        periods=k,
        targets=targets,
        attacked_kv=exact.attacked_kv,
        K=exact.K,
        topology=gd.topology,
        model=gd.model,
        sigma=float(sigma),
        initial_state=exact.initial_state,
        spacing=exact.spacing,
        spectral_radius=exact.spectral_radius,
        block=exact.block,
        eigenvalue=exact.eigenvalue,
        predicted_norms=norms,
        kind="simulated",
        within=dict(within),
    )


def _falsify_dwell_triggered(
    loops,
    a,
    g_hi,
    *,
    gd,
    Kg,
    targets,
    sigma,
    episodes,
    beam,
    extra_gap,
    growth,
    max_steps,
    initial_state,
):
    """Largest ``g < g_hi`` whose worst σ = 0 word still grows under the static trigger."""

    def found(g):
        w = search_dwell(loops, a, g, episodes=episodes, beam=beam, extra_gap=extra_gap)
        if w.rho <= 1.0:
            return None
        return _simulated_counterexample(
            "dwell",
            w,
            gd=gd,
            Kg=Kg,
            targets=targets,
            sigma=sigma,
            within={"max_attack": a, "min_gap": g},
            loops=loops,
            growth=growth,
            max_steps=max_steps,
            initial_state=initial_state,
        )

    if g_hi <= 1:
        return None, None
    top = found(g_hi - 1)
    if top is not None:
        return g_hi - 1, top
    low = found(1)
    if low is None:
        return None, None
    lo, hi, best = 1, g_hi - 1, low
    while hi - lo > 1:
        mid = (lo + hi) // 2
        ce = found(mid)
        if ce is not None:
            lo, best = mid, ce
        else:
            hi = mid
    return lo, best


# ---------------------------------------------------------------------------- result
def _opt(x):
    return None if x is None else float(x)


@dataclass(frozen=True, eq=False)
class ToleranceResult:
    """The tolerable attack budget, bracketed: ``certified ≤ tolerable < falsified``.

    Attributes
    ----------
    family : {"dwell", "average"}
    query : dict
        The class asked about (``DwellTime`` or ``AttackBudget`` as a dict).
    query_budget : float
        Its budget (``a/(a+g)`` or ``τ₀``).
    status : {"certified", "falsified", "open"}
        What is known about the query class.
    certified_budget, falsified_budget : float or None
        Ends of the bracket (``None``: nothing certified / nothing falsified).
    certified_class, falsified_class : dict or None
        The classes at the two ends (``{"max_attack", "min_gap"}`` or a budget dict).
    one_step_budget : float or None
        Best one-step quadratic certificate (mode-wise ``P``, ``σ = 0``) for comparison.
    one_step_limit : float or None
        Spectral limit of any one-step quadratic certificate.
    certificates : tuple of EpisodeCertificate
        Re-checked certificates of the certified class (one per mode, or one full).
    counterexamples : tuple of Counterexample
        Reproducible schedules of the falsified class.
    sigma : float or ndarray
        Static trigger threshold (``0``: broadcast every step).
    attacked_kv : float
    targets : tuple of int or None
    method : {"modal", "full"}
    timings : dict
        Seconds spent on each bound: ``certificate``, ``search``, ``one_step``.
    solver_stats : dict
        ``{"solver", "solves", "solve_time"}``.
    notes : tuple of str
    """

    family: str
    query: dict
    query_budget: float
    status: str
    certified_budget: float | None
    falsified_budget: float | None
    certified_class: dict | None
    falsified_class: dict | None
    one_step_budget: float | None
    one_step_limit: float | None
    certificates: tuple[EpisodeCertificate, ...] = field(repr=False)
    counterexamples: tuple[Counterexample, ...] = field(repr=False)
    sigma: float | np.ndarray
    attacked_kv: float
    targets: tuple[int, ...] | None
    method: str
    K: np.ndarray = field(repr=False)
    topology: Topology = field(repr=False)
    model: PlatoonModel = field(repr=False)
    timings: dict = field(repr=False)
    solver_stats: dict = field(repr=False)
    notes: tuple[str, ...] = field(repr=False, default=())

    @property
    def gap(self) -> float | None:
        """``falsified − certified`` (``None`` when an end is missing)."""
        if self.certified_budget is None or self.falsified_budget is None:
            return None
        return self.falsified_budget - self.certified_budget

    @property
    def ratio(self) -> float | None:
        """``falsified / certified``: the bracket closes to within this factor."""
        if not self.certified_budget or self.falsified_budget is None:
            return None
        return self.falsified_budget / self.certified_budget

    def __repr__(self) -> str:
        def f(x):
            return "None" if x is None else f"{x:.4g}"

        return (
            f"ToleranceResult({self.family}, query={self.query}, status={self.status!r}, "
            f"certified={f(self.certified_budget)}, falsified={f(self.falsified_budget)}, "
            f"ratio={f(self.ratio)}, one_step={f(self.one_step_budget)}, "
            f"sigma={self.sigma if isinstance(self.sigma, float) else 'per-vehicle'}, "
            f"attacked_kv={self.attacked_kv:.6g}, method={self.method!r}, "
            f"certificates={len(self.certificates)}, counterexamples={len(self.counterexamples)})"
        )

    def summary(self) -> str:
        """A few lines of text: bracket, classes, timings."""
        lines = [repr(self)]
        lines.append(f"  certified class: {self.certified_class}")
        lines.append(f"  falsified class: {self.falsified_class}")
        for ce in self.counterexamples:
            lines.append(f"  counterexample: {ce!r}")
        lines.append("  timings (s): " + ", ".join(f"{k}={v:.3g}" for k, v in self.timings.items()))
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)

    def replay(self):
        """Replay every counterexample in the simulator (list of :class:`Replay`)."""
        return [ce.replay() for ce in self.counterexamples]

    def plot(self, ax=None):
        """Draw the bracket on the budget axis: certified, open and falsified ranges.

        Returns the matplotlib axes.
        """
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(7.0, 2.0))
        vals = [
            v
            for v in (
                self.certified_budget,
                self.falsified_budget,
                self.query_budget,
                self.one_step_budget,
            )
            if v is not None
        ]
        top = min(1.0, 1.3 * max([*vals, 0.05]))
        c = self.certified_budget or 0.0
        f = self.falsified_budget
        ax.axvspan(0.0, c, color="tab:green", alpha=0.35, label=f"certified ≤ {c:.4g}")
        ax.axvspan(c, top if f is None else f, color="0.85", label="open")
        if f is not None:
            ax.axvspan(f, top, color="tab:red", alpha=0.35, label=f"falsified ≥ {f:.4g}")
        ax.axvline(self.query_budget, color="k", ls="--", label=f"query {self.query_budget:.4g}")
        if self.one_step_budget is not None:
            ax.axvline(
                self.one_step_budget,
                color="tab:blue",
                ls=":",
                label=f"one-step {self.one_step_budget:.3g}",
            )
        ax.set_xlim(0.0, top)
        ax.set_yticks([])
        ax.set_xlabel("attacked fraction a/(a+g)" if self.family == "dwell" else "τ₀")
        ax.set_title(
            f"tolerable budget ({self.family}, σ = {_sigma_text(self.sigma)}, "
            f"attacked k_v = {self.attacked_kv:.4g}): {self.status}"
        )
        ax.legend(loc="upper right", fontsize=7, ncol=2)
        return ax

    def to_dict(self) -> dict:
        return {
            "family": self.family,
            "query": dict(self.query),
            "query_budget": self.query_budget,
            "status": self.status,
            "certified_budget": self.certified_budget,
            "falsified_budget": self.falsified_budget,
            "certified_class": None if self.certified_class is None else dict(self.certified_class),
            "falsified_class": None if self.falsified_class is None else dict(self.falsified_class),
            "one_step_budget": self.one_step_budget,
            "one_step_limit": self.one_step_limit,
            "certificates": [c.to_dict() for c in self.certificates],
            "counterexamples": [c.to_dict() for c in self.counterexamples],
            "sigma": self.sigma.tolist() if isinstance(self.sigma, np.ndarray) else self.sigma,
            "attacked_kv": self.attacked_kv,
            "targets": None if self.targets is None else list(self.targets),
            "method": self.method,
            "K": self.K.tolist(),
            "topology": self.topology.to_dict(),
            "model": self.model.to_dict(),
            "timings": dict(self.timings),
            "solver_stats": dict(self.solver_stats),
            "notes": list(self.notes),
        }

    @classmethod
    def from_dict(cls, data: dict) -> ToleranceResult:
        sig = data["sigma"]
        return cls(
            family=data["family"],
            query=dict(data["query"]),
            query_budget=float(data["query_budget"]),
            status=data["status"],
            certified_budget=_opt(data["certified_budget"]),
            falsified_budget=_opt(data["falsified_budget"]),
            certified_class=None
            if data["certified_class"] is None
            else dict(data["certified_class"]),
            falsified_class=None
            if data["falsified_class"] is None
            else dict(data["falsified_class"]),
            one_step_budget=_opt(data["one_step_budget"]),
            one_step_limit=_opt(data["one_step_limit"]),
            certificates=tuple(EpisodeCertificate.from_dict(c) for c in data["certificates"]),
            counterexamples=tuple(Counterexample.from_dict(c) for c in data["counterexamples"]),
            sigma=np.asarray(sig, dtype=float) if isinstance(sig, list) else float(sig),
            attacked_kv=float(data["attacked_kv"]),
            targets=None if data["targets"] is None else tuple(int(t) for t in data["targets"]),
            method=data["method"],
            K=np.asarray(data["K"], dtype=float).reshape(1, 2),
            topology=Topology.from_dict(data["topology"]),
            model=PlatoonModel.from_dict(data["model"]),
            timings=dict(data["timings"]),
            solver_stats=dict(data["solver_stats"]),
            notes=tuple(data["notes"]),
        )


def _sigma_text(sigma) -> str:
    return "per-vehicle" if isinstance(sigma, np.ndarray) else f"{sigma:.3g}"


# ---------------------------------------------------------------------------- the function
def attack_tolerance(
    gain_design: GainDesign,
    triggering=None,
    *,
    attack,
    family: str = "dwell",
    method: str = "auto",
    lift: int = 1,
    segment: int = 8,
    episodes: int = 3,
    beam: int = 64,
    extra_gap: int = 2,
    max_gap: int = 4096,
    max_levels: int = 400,
    tol: float = 0.005,
    initial_state=None,
    growth: float = 100.0,
    max_steps: int = 20000,
    one_step: bool = True,
    solver: str = "CLARABEL",
) -> ToleranceResult:
    """Bracket the tolerable attack budget: episode certificates below, worst cases above.

    Parameters
    ----------
    gain_design : GainDesign
        Gain, topology and model (``design_gains``).
    triggering : None, float, StaticTrigger, PeriodicTrigger or static triggering design
        Broadcast rule: ``None``/``PeriodicTrigger``/``0`` broadcasts every step; a static
        threshold ``σ > 0`` adds the event-triggering constraints ``‖e_i‖² ≤ σ‖q̂_i‖²``.
    attack : DwellTime, AttackSequence or AttackBudget, or (class, GainAttack)
        The query class. ``family="dwell"``: a :class:`DwellTime` or a sequence (its longest
        attack and shortest gap, e.g. ``AttackSequence.reference()`` → ``D(12, 88)``);
        ``family="average"``: an :class:`AttackBudget`. The :class:`GainAttack` (default
        ``k_v = 3.25`` on every follower) fixes the attacked gain and the targets.
    family : {"dwell", "average"}
    method : {"auto", "modal", "full"}
        ``"modal"``: one 2×2 block per eigenvalue of ``H`` (every follower attacked);
        ``"full"``: ``2N``-dimensional maps (any targets, ``N ≤ 12``); ``"auto"`` picks.
    lift : int
        Clock lift ``m`` of the dwell automaton's ready nodes.
    segment : int
        ``σ > 0``: safe steps per lifted S-procedure edge of the dwell automaton.
    episodes, beam, extra_gap : int
        Worst-case search: episodes per periodic word, beam width, gaps ``g … g+extra−1``.
    max_gap : int
        Largest gap tried by the dwell certificate.
    max_levels : int
        Largest number of bucket levels of the average automaton.
    tol : float
        Resolution of the bisection on ``τ₀`` (average family).
    initial_state : array_like, shape (N+1, 2), optional
        Initial state of the counterexamples (default: along the dominant eigenvector of
        the one-period map, leader at ``[0, 12]``).
    growth : float
        Counterexamples are run until ``‖δ‖`` has grown by this factor (or ``max_steps``).
    max_steps : int
    one_step : bool
        Also compute the one-step quadratic budget for comparison (modal, ``σ = 0``).
    solver : str

    Returns
    -------
    ToleranceResult

    Raises
    ------
    TypeError, ValueError
        Bad input, named; ``method="modal"`` with a subset of targets; a dynamic trigger.

    Examples
    --------
    >>> from platoon_design import Topology, design_gains
    >>> from platoon_design.attacks import AttackSequence
    >>> gd = design_gains(Topology.bidirectional(3), xi=0.98 ** 0.5)
    >>> res = attack_tolerance(gd, attack=AttackSequence.reference(), one_step=False)
    >>> res.status, res.certified_class["min_gap"] < res.query["min_gap"]
    ('certified', True)
    >>> res.falsified_class["min_gap"] < res.certified_class["min_gap"]
    True
    """
    check_type("gain_design", gain_design, GainDesign)
    family = check_choice("family", family, ("dwell", "average"))
    method = check_choice("method", method, ("auto", "modal", "full"))
    lift = check_int("lift", lift, low=1)
    segment = check_int("segment", segment, low=1)
    episodes = check_int("episodes", episodes, low=1)
    beam = check_int("beam", beam, low=1)
    extra_gap = check_int("extra_gap", extra_gap, low=1)
    max_gap = check_int("max_gap", max_gap, low=1)
    max_levels = check_int("max_levels", max_levels, low=2)
    tol = check_real("tol", tol, low=0.0, high=0.5, low_open=True)
    growth = check_real("growth", growth, low=1.0, low_open=True)
    max_steps = check_int("max_steps", max_steps, low=1)
    if not isinstance(one_step, bool):
        raise TypeError(f"one_step must be a bool, got {type(one_step).__name__}")
    from .. import lmi

    solver = lmi.check_solver(solver)
    klass, ga = _parse_attack(attack, family)
    gd = gain_design
    n = gd.topology.n
    sigma = _parse_sigma(triggering, n)
    tgd = getattr(triggering, "gain_design", None)
    if isinstance(tgd, GainDesign) and not np.allclose(tgd.K, gd.K, rtol=1e-12, atol=0.0):
        raise ValueError(
            f"triggering was designed for the gain {tgd.K.ravel().tolist()}, "
            f"not for gain_design's {gd.K.ravel().tolist()}"
        )
    ga.target_mask(n)  # validates the targets against N
    loops, method, Kg, sigma = _loops_for(gd, ga, method, sigma)
    if initial_state is not None:
        initial_state = np.asarray(initial_state, dtype=float)
        if initial_state.shape != (n + 1, 2) or not np.all(np.isfinite(initial_state)):
            raise ValueError(
                f"initial_state must be a finite array of shape ({n + 1}, 2), "
                f"got {initial_state.shape}"
            )
    targets = ga.targets
    T = gd.model.sampling_time
    triggered = any_sigma(sigma)
    stats = _Stats()
    timings: dict[str, float] = {}
    notes: list[str] = []
    counterexamples: list[Counterexample] = []

    t0 = time.perf_counter()
    r1, r_lim = (None, None)
    if one_step and not triggered:
        r1, r_lim = _one_step_loops(loops)
    timings["one_step"] = time.perf_counter() - t0

    if family == "dwell":
        a, gq = klass.max_attack, klass.min_gap
        t0 = time.perf_counter()
        g_floor = 0
        if triggered:  # g_c(σ) >= g_c(0): start the σ > 0 search where σ = 0 stops
            g0, _ = _certify_dwell(
                loops,
                a,
                gq,
                lift=lift,
                sigma=0.0,
                solver=solver,
                max_gap=max_gap,
                segment=segment,
                stats=stats,
            )
            g_floor = max_gap if g0 is None else g0 - 1
        g_c, certs = _certify_dwell(
            loops,
            a,
            gq,
            lift=lift,
            sigma=sigma,
            solver=solver,
            max_gap=max_gap,
            segment=segment,
            stats=stats,
            g_floor=g_floor,
        )
        timings["certificate"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        g_hi = (max_gap + 1) if g_c is None else g_c
        if not triggered:
            g_f, word, _ = _falsify_dwell(
                loops, a, g_hi, episodes=episodes, beam=beam, extra_gap=extra_gap
            )
            if word is not None:
                counterexamples.append(
                    make_counterexample(
                        "dwell",
                        word,
                        topology=gd.topology,
                        model=gd.model,
                        K=gd.K,
                        Kg=Kg,
                        targets=targets,
                        eigenvalue=float(loops.lambdas[word.block]) if loops.modal else math.nan,
                        within={"max_attack": a, "min_gap": g_f},
                        initial_state=initial_state,
                        growth_target=growth,
                        max_steps=max_steps,
                    )
                )
        else:
            g_f, ce = _falsify_dwell_triggered(
                loops,
                a,
                g_hi,
                gd=gd,
                Kg=Kg,
                targets=targets,
                sigma=sigma,
                episodes=episodes,
                beam=beam,
                extra_gap=extra_gap,
                growth=growth,
                max_steps=max_steps,
                initial_state=initial_state,
            )
            if ce is not None:
                counterexamples.append(ce)
            notes.append(
                "sigma > 0: the falsified end is a simulated trajectory under the "
                "static trigger (replayable), not a spectral-radius proof"
            )
        timings["search"] = time.perf_counter() - t0
        cert_b = None if g_c is None else a / (a + g_c)
        fals_b = None if g_f is None else a / (a + g_f)
        cert_cls = None if g_c is None else {"max_attack": a, "min_gap": g_c}
        fals_cls = None if g_f is None else {"max_attack": a, "min_gap": g_f}
        status = (
            "certified"
            if g_c is not None and gq >= g_c
            else "falsified"
            if g_f is not None and gq <= g_f
            else "open"
        )
        query, qb = klass.to_dict(), klass.fraction
        if g_c is None:
            notes.append(f"no certificate of D({a}, g) for g <= max_gap = {max_gap}")
    else:
        budget = klass
        t0 = time.perf_counter()
        Z = budget.zeta0 / T
        lmax = int(min(400, max(1, math.floor(Z / 0.01 + 1))))
        tau_f, word = search_average(
            loops, budget, T, max_attack=lmax, max_gap=1000, episodes=min(episodes, 3)
        )

        def realise(w, within):
            if not triggered:
                return make_counterexample(
                    "average",
                    w,
                    topology=gd.topology,
                    model=gd.model,
                    K=gd.K,
                    Kg=Kg,
                    targets=targets,
                    eigenvalue=float(loops.lambdas[w.block]) if loops.modal else math.nan,
                    within=within,
                    initial_state=initial_state,
                    growth_target=growth,
                    max_steps=max_steps,
                )
            return _simulated_counterexample(
                "average",
                w,
                gd=gd,
                Kg=Kg,
                targets=targets,
                sigma=sigma,
                within=within,
                loops=loops,
                growth=growth,
                max_steps=max_steps,
                initial_state=initial_state,
            )

        ce = None
        if word is not None and math.isfinite(tau_f):
            ce = realise(word, AttackBudget(budget.zeta0, tau_f, budget.F0, budget.f0).to_dict())
            if triggered:
                notes.append(
                    "sigma > 0: the falsified end is a simulated trajectory under "
                    "the static trigger (replayable)"
                )
        if ce is None:
            tau_f = None
        else:
            counterexamples.append(ce)
            if budget.tau0 >= tau_f:  # the query itself is falsified: its strongest schedule
                strong = strongest_average(loops, budget, T, max_attack=lmax, max_gap=1000)
                if strong is not None and strong.episodes != word.episodes:
                    ce2 = realise(strong, budget.to_dict())
                    if ce2 is not None:
                        counterexamples.append(ce2)
        timings["search"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        tau_hi = min(0.999, tau_f if tau_f is not None else 0.999)
        tau_c, certs = _certify_average(
            loops,
            budget,
            T,
            budget.tau0,
            tau_hi,
            sigma=sigma,
            solver=solver,
            max_levels=max_levels,
            tol=tol,
            stats=stats,
        )
        timings["certificate"] = time.perf_counter() - t0
        cert_b, fals_b = tau_c, tau_f
        cert_cls = (
            None
            if tau_c is None
            else AttackBudget(budget.zeta0, tau_c, budget.F0, budget.f0).to_dict()
        )
        fals_cls = (
            None
            if tau_f is None
            else AttackBudget(budget.zeta0, tau_f, budget.F0, budget.f0).to_dict()
        )
        status = (
            "certified"
            if tau_c is not None and budget.tau0 <= tau_c
            else "falsified"
            if tau_f is not None and budget.tau0 >= tau_f
            else "open"
        )
        query, qb = budget.to_dict(), budget.tau0
        notes.append(
            "average family: falsification searches single-episode periodic schedules only"
        )
    if method == "modal" and triggered:
        notes.append(
            "modal form with sigma > 0 uses the aggregated rule ||e||^2 <= "
            "sigma ||q||^2 (implied by the per-vehicle rules)"
        )
    return ToleranceResult(
        family=family,
        query=query,
        query_budget=float(qb),
        status=status,
        certified_budget=_opt(cert_b),
        falsified_budget=_opt(fals_b),
        certified_class=cert_cls,
        falsified_class=fals_cls,
        one_step_budget=_opt(r1),
        one_step_limit=_opt(r_lim),
        certificates=tuple(certs),
        counterexamples=tuple(counterexamples),
        sigma=sigma if isinstance(sigma, np.ndarray) else float(sigma),
        attacked_kv=float(Kg[0, 1]),
        targets=targets,
        method=method,
        K=gd.K.copy(),
        topology=gd.topology,
        model=gd.model,
        timings=timings,
        solver_stats={"solver": solver, "solves": stats.solves, "solve_time": stats.seconds},
        notes=tuple(notes),
    )


# ---------------------------------------------------------------------------- sweeps
@dataclass(frozen=True, eq=False)
class ToleranceSweep:
    """Brackets versus ``σ`` or versus the attacked ``k_v``.

    Attributes
    ----------
    over : {"sigma", "attacked_kv"}
    values : tuple of float
    results : tuple of ToleranceResult
    """

    over: str
    values: tuple[float, ...]
    results: tuple[ToleranceResult, ...] = field(repr=False)

    @property
    def certified(self) -> np.ndarray:
        return np.array(
            [np.nan if r.certified_budget is None else r.certified_budget for r in self.results]
        )

    @property
    def falsified(self) -> np.ndarray:
        return np.array(
            [np.nan if r.falsified_budget is None else r.falsified_budget for r in self.results]
        )

    def __repr__(self) -> str:
        rows = ", ".join(
            f"{v:.4g}: [{c:.4g}, {f:.4g})"
            for v, c, f in zip(self.values, self.certified, self.falsified, strict=True)
        )
        return f"ToleranceSweep(over={self.over!r}, {rows})"

    def plot(self, ax=None):
        """Certified and falsified budgets versus the swept parameter (open range shaded)."""
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(6.0, 3.5))
        x = np.asarray(self.values, dtype=float)
        c, f = self.certified, self.falsified
        ax.fill_between(x, 0, np.nan_to_num(c), color="tab:green", alpha=0.3, label="certified")
        top = np.where(np.isnan(f), np.nanmax(np.r_[c, f, 0.05]) * 1.3, f)
        ax.fill_between(x, np.nan_to_num(c), top, color="0.85", label="open")
        ax.plot(x, c, "o-", color="tab:green")
        ax.plot(x, f, "s-", color="tab:red", label="falsified")
        if self.results:
            ax.axhline(self.results[0].query_budget, color="k", ls="--", lw=1, label="query")
        if self.over == "sigma":
            ax.set_xlabel("σ")
        else:
            ax.set_xlabel("attacked k_v")
        fam = self.results[0].family if self.results else "dwell"
        ax.set_ylabel("attacked fraction a/(a+g)" if fam == "dwell" else "τ₀")
        ax.legend(fontsize=8)
        return ax

    def to_dict(self) -> dict:
        return {
            "over": self.over,
            "values": list(self.values),
            "results": [r.to_dict() for r in self.results],
        }

    @classmethod
    def from_dict(cls, data: dict) -> ToleranceSweep:
        return cls(
            data["over"],
            tuple(float(v) for v in data["values"]),
            tuple(ToleranceResult.from_dict(r) for r in data["results"]),
        )


def tolerance_sweep(
    gain_design: GainDesign,
    triggering=None,
    *,
    attack,
    over: str,
    values,
    family: str = "dwell",
    method: str = "auto",
    lift: int = 1,
    segment: int = 8,
    episodes: int = 3,
    beam: int = 64,
    extra_gap: int = 2,
    max_gap: int = 4096,
    max_levels: int = 400,
    tol: float = 0.005,
    growth: float = 100.0,
    max_steps: int = 20000,
    solver: str = "CLARABEL",
) -> ToleranceSweep:
    """:func:`attack_tolerance` over ``σ`` (``over="sigma"``) or the attacked ``k_v``.

    The one-step comparison is skipped. The options not listed below are those of
    :func:`attack_tolerance`.

    Parameters
    ----------
    gain_design : GainDesign
    triggering : None, float or static trigger
        Used for every point of an ``over="attacked_kv"`` sweep (ignored for ``"sigma"``).
    attack : DwellTime, AttackSequence or AttackBudget, or (class, GainAttack)
        The query class (as in :func:`attack_tolerance`).
    over : {"sigma", "attacked_kv"}
        ``"sigma"``: each value is the static threshold; ``"attacked_kv"``: each value
        replaces the :class:`GainAttack`'s ``k_v`` (targets kept).
    values : iterable of float
    family, method, lift, segment, episodes, beam, extra_gap, max_gap, max_levels, tol, growth, max_steps, solver
        As in :func:`attack_tolerance`.

    Returns
    -------
    ToleranceSweep
        Its :meth:`~ToleranceSweep.plot` draws the bracket versus the parameter.

    Examples
    --------
    >>> from platoon_design import Topology, design_gains
    >>> gd = design_gains(Topology.bidirectional(3), xi=0.98 ** 0.5)
    >>> sw = tolerance_sweep(gd, attack=DwellTime(12, 88), over="attacked_kv", values=[3.0, 3.5])
    >>> bool(sw.certified[0] >= sw.certified[1])
    True
    """
    over = check_choice("over", over, ("sigma", "attacked_kv"))
    try:
        vals = tuple(float(v) for v in values)
    except TypeError:
        raise TypeError(
            f"values must be an iterable of numbers, got {type(values).__name__}"
        ) from None
    if not vals:
        raise ValueError("values must not be empty")
    klass, ga = _parse_attack(attack, family)
    out = []
    for v in vals:
        if over == "sigma":
            trig, atk = check_real("values", v, low=0.0), (klass, ga)
        else:
            trig = triggering
            atk = (klass, GainAttack(attacked_kv=check_real("values", v), targets=ga.targets))
        out.append(
            attack_tolerance(
                gain_design,
                trig,
                attack=atk,
                family=family,
                method=method,
                lift=lift,
                segment=segment,
                episodes=episodes,
                beam=beam,
                extra_gap=extra_gap,
                max_gap=max_gap,
                max_levels=max_levels,
                tol=tol,
                growth=growth,
                max_steps=max_steps,
                one_step=False,
                solver=solver,
            )
        )
    return ToleranceSweep(over, vals, tuple(out))
