r"""Attack mitigation by topology switching: Lemma 1's ``λ_max`` target → a topology.

Conventions
-----------
A gain-modification attack replaces ``k_v`` by ``k_v^att`` on every follower (the worst case
of Section V of the paper). Lemma 1: with ``k_p > 0`` the closed loop is Schur stable iff
``T k_p < k_v < 2/(T λ_max) + T k_p/2``. Hence an attacked gain is stabilised by any topology
with

``λ_max(H) < 2 / (T (k_v^att − T k_p/2))``      (the *target*),

provided ``k_v^att > T k_p`` (the lower end does not depend on the topology: no switch
helps below it). The nominal gain must stay stable too, so the target is the smaller of the
two values for ``k_v`` and ``k_v^att``.

``keep_consensus_window=True`` additionally keeps the gain design's own guarantee on the new
topology:

* a design from the paper's Riccati route (``method="riccati"``, with ``ξ``): condition (15)
  with the *design's* centre ``c`` (``GainDesign.xi_window["center"]``, the one ``K`` was
  scaled with) and ``ξ``: every eigenvalue of the new ``H`` in ``((1 − ξ)c, (1 + ξ)c)``,
  i.e. a ``λ_min`` floor ``(1 − ξ)c`` and a ``λ_max`` ceiling ``(1 + ξ)c``;
* a design from direct LMI synthesis (no ``ξ``): its Lyapunov certificate ``P`` must remain
  valid, i.e. ``(A − λBK)ᵀP(A − λBK) ≺ P`` at ``λ_min`` and ``λ_max`` of the new ``H``. The
  set of such ``λ`` is an interval (the largest generalised eigenvalue is convex in ``λ``),
  computed here by bisection: its ends are the floor and the ceiling.

``keep_consensus_window=False`` imposes Lemma 1 only. In every case the result re-checks the
attacked and nominal closed loops with the closed-form spectral radius of
:func:`~platoon_design.gains.synthesis.spectral_radius`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .. import _serial, lmi
from .._bisect import bisect
from .._checks import check_real, check_type
from .._deprecation import accepts_legacy, mitigate_rewrite
from ..attacks import GainAttack
from ..errors import InfeasibleLimitsError, NotSupportedError, UnmetTargetError
from ..gains.synthesis import GainDesign, certified_decay, spectral_radius, stability_region
from ..topology import Topology
from .limits import BandwidthLimits
from .search import SearchProgress, TopologySearchResult, search_topologies

__all__ = ["MitigationResult", "certificate_interval", "lemma1_lambda_max_target", "mitigate"]


def lemma1_lambda_max_target(kp: float, kv: float, sampling_time: float) -> float:
    """``2/(T(k_v − T k_p/2))``: ``k_v`` is Lemma 1-stable on every topology with a smaller
    ``λ_max`` (``inf`` when ``k_v ≤ T k_p/2``).

    Parameters
    ----------
    kp, kv : float
        The gain (``k_v`` attacked or nominal).
    sampling_time : float
        ``T`` (s).

    Returns
    -------
    float

    Examples
    --------
    >>> from platoon_design import Topology, design_gains
    >>> d = design_gains(Topology.bidirectional(6), xi=0.98 ** 0.5)
    >>> round(lemma1_lambda_max_target(d.kp, 3.25, 0.2), 5)
    3.08889
    """
    kp = check_real("kp", kp)
    kv = check_real("kv", kv)
    T = check_real("sampling_time", sampling_time, low=0.0, low_open=True)
    d = kv - T * kp / 2.0
    return math.inf if d <= 0 else 2.0 / (T * d)


def certificate_interval(design: GainDesign) -> tuple[float, float]:
    """Open interval of ``λ`` on which ``(A − λBK)ᵀP(A − λBK) ≺ P`` (the design's certificate).

    ``g(λ) = λ_max(P^{-1/2}(A − λBK)ᵀP(A − λBK)P^{-1/2})`` is convex in ``λ``, so ``{g < 1}``
    is an interval; it contains the design topology's spectrum. Its ends are found by
    bisection to ``1e-12`` relative accuracy and shrunk inwards by that much.

    Parameters
    ----------
    design : GainDesign

    Returns
    -------
    (float, float)
        ``(λ_lo, λ_hi)``.

    Examples
    --------
    >>> from platoon_design import Topology, design_gains
    >>> lo, hi = certificate_interval(design_gains(Topology.bidirectional(6), xi=0.98 ** 0.5))
    >>> lo < 0.0581164 and hi > 3.7709121
    True
    """
    check_type("design", design, GainDesign)
    A, B, K, P = design.model.A, design.model.B, design.K, design.P

    def g(lam: float) -> float:
        M = A - lam * B @ K
        return lmi.generalized_max_eig(M.T @ P @ M, P)

    def edge(lo: float, hi: float, keep: str) -> float:
        # halve [lo, hi] (certified at the ``keep`` end) until it is shorter than
        # 1e-12·max(1, that end); returns that end
        lo, hi, _ = bisect(
            lambda lam: bool(g(lam) < 1.0),
            lo,
            hi,
            split=lambda a, b: 0.5 * (a + b),
            more=lambda a, b: not b - a <= 1e-12 * max(1.0, b if keep == "hi" else a),
            keep=keep,
            max_steps=200,
        )
        return hi if keep == "hi" else lo

    inside = 0.5 * (design.topology.lambda_min + design.topology.lambda_max)
    if not g(inside) < 1.0:
        inside = design.topology.lambda_min
    lo_out, lo_in = 0.0, inside
    if g(0.0) < 1.0:  # cannot happen for the double integrator (A has eigenvalue 1)
        lo_in = 0.0
    lam_lo = edge(lo_out, lo_in, "hi")
    hi_in, hi_out = inside, 2.0 * inside
    while g(hi_out) < 1.0:
        hi_in, hi_out = hi_out, 2.0 * hi_out
    return lam_lo * (1 + 1e-12), edge(hi_in, hi_out, "lo") * (1 - 1e-12)


@dataclass(frozen=True, eq=False)
class MitigationResult(_serial.Record):
    """Result of :func:`mitigate`.

    Attributes
    ----------
    topology : Topology
        The topology to switch to.
    lambda_max, lambda_min : float
        Its extreme eigenvalues of ``H``.
    lambda_max_target : float
        Lemma 1's target (the smaller over the nominal and the attacked ``k_v``); the switch
        needs ``λ_max < lambda_max_target``.
    margin : float
        ``lambda_max_target − lambda_max`` (> 0).
    kv_attacked, kv_high : float
        The attacked gain and Lemma 1's upper end on the new topology (``kv_attacked <
        kv_high``).
    attacked_spectral_radius, nominal_spectral_radius : float
        ``ρ(I ⊗ A − H ⊗ BK)`` on the new topology with the attacked and the nominal gain.
    original_attacked_spectral_radius : float
        The same for the attacked gain on the design's own topology (``≥ 1`` when the attack
        is destabilising there).
    window : dict
        What was imposed: ``rule`` (``"lemma1"``, ``"(15) consensus window"`` or ``"design
        certificate"``), ``lambda_min_floor`` and ``lambda_max_ceiling`` (``None`` if none),
        and the check on the new topology.
    search : TopologySearchResult
        The search that produced the topology (its ``proven_optimal`` says whether no
        admissible topology has a smaller ``λ_max``).
    """

    topology: Topology
    lambda_max: float
    lambda_min: float
    lambda_max_target: float
    margin: float
    kv_attacked: float
    kv_high: float
    attacked_spectral_radius: float
    nominal_spectral_radius: float
    original_attacked_spectral_radius: float
    window: dict = field(repr=False)
    search: TopologySearchResult = field(repr=False)

    @property
    def stable_under_attack(self) -> bool:
        return self.attacked_spectral_radius < 1.0

    def __repr__(self) -> str:
        return (
            f"MitigationResult(lambda_max={self.lambda_max:.6g} < target {self.lambda_max_target:.6g}, "
            f"margin={self.margin:.4g}, kv_attacked={self.kv_attacked:.6g} < kv_high={self.kv_high:.6g}, "
            f"rho_attacked={self.attacked_spectral_radius:.6g}, links={list(self.topology.links)}, "
            f"proven_optimal={self.search.proven_optimal})"
        )


def _window(design: GainDesign, keep: bool) -> dict:
    if not keep:
        return {"rule": "lemma1", "lambda_min_floor": None, "lambda_max_ceiling": None}
    if design.xi is not None and design.xi_window is not None:
        c = float(design.xi_window["center"])
        xi = float(design.xi)
        return {
            "rule": "(15) consensus window",
            "lambda_min_floor": (1.0 - xi) * c,
            "lambda_max_ceiling": (1.0 + xi) * c,
            "xi": xi,
            "center": c,
        }
    lo, hi = certificate_interval(design)
    return {"rule": "design certificate", "lambda_min_floor": lo, "lambda_max_ceiling": hi}


#: The attack of every design entry point when ``attack=`` is omitted (the paper's).
_DEFAULT_ATTACK = GainAttack()


@accepts_legacy(mitigate_rewrite)
def mitigate(
    gain_design: GainDesign,
    limits: BandwidthLimits,
    *,
    attack: GainAttack = _DEFAULT_ATTACK,
    keep_consensus_window: bool = True,
    method: str = "auto",
    time_limit: float | None = None,
    progress: bool | Callable[[SearchProgress], None] | None = None,
) -> MitigationResult:
    """Find the admissible topology with the smallest ``λ_max`` that stabilises the attacked gain.

    Parameters
    ----------
    gain_design : GainDesign
        The nominal design (its ``K``, model and topology; ``N`` is its topology's).
    limits : BandwidthLimits
        What the new topology may use.
    attack : GainAttack, default ``GainAttack()`` (attacked ``k_v = 3.25``, all followers)
        The attack to mitigate: ``k_v`` under attack is ``attack.attacked_gain(K)[0, 1]``
        (``attacked_kv`` or ``k_v + gain_offset``). It must target every follower
        (``targets=None``); ``None`` is refused (nothing to mitigate). The former spelling
        ``mitigate(gain_design, attacked_kv, limits)`` still works with a ``FutureWarning``
        (``docs/api_conventions.md``).
    keep_consensus_window : bool, default True
        Also keep the design's own guarantee (see the module docstring for exactly what is
        imposed for Riccati and for LMI designs).
    method, time_limit, progress
        Passed to :func:`~platoon_design.mitigation.search.search_topologies` (``top=1``).

    Returns
    -------
    MitigationResult

    Raises
    ------
    UnmetTargetError
        No admissible topology meets the target (the message gives the best achievable
        ``λ_max`` and whether that is proven), or the attacked ``k_v`` is below Lemma 1's
        topology-independent lower end ``T k_p``.
    InfeasibleLimitsError
        The limits admit no topology at all (or none above the floor).

    Examples
    --------
    >>> from platoon_design import GainAttack, Topology, design_gains
    >>> d = design_gains(Topology.bidirectional(6), xi=0.98 ** 0.5)
    >>> res = mitigate(d, BandwidthLimits(3), attack=GainAttack(attacked_kv=3.25))
    >>> res.topology.links
    ((0, 1), (0, 2), (0, 3), (1, 4), (2, 5), (3, 6))
    >>> round(res.lambda_max_target, 5), round(res.kv_high, 5), res.attacked_spectral_radius < 1
    (3.08889, 3.83225, True)
    """
    check_type("gain_design", gain_design, GainDesign)
    from .._support import require_supported  # issue 14: directed / general models

    require_supported("mitigate", gain_design.topology, gain_design.model)
    kv_att = _attacked_kv(attack, gain_design)
    check_type("limits", limits, BandwidthLimits)
    if not isinstance(keep_consensus_window, bool):
        raise TypeError(
            f"keep_consensus_window must be a bool, got {type(keep_consensus_window).__name__}"
        )
    model = gain_design.model
    T = model.sampling_time
    kp, kv = gain_design.kp, gain_design.kv
    _check_lemma1_lower_end(kp, kv, kv_att, T)
    target = min(lemma1_lambda_max_target(kp, kv_att, T), lemma1_lambda_max_target(kp, kv, T))
    win = _window(gain_design, keep_consensus_window)
    ceiling = win["lambda_max_ceiling"]
    limit = target if ceiling is None else min(target, ceiling)
    res = _search_in_window(gain_design.topology.n, limits, win, method, time_limit, progress)
    best = res.best
    floor = win["lambda_min_floor"]
    if not best.lambda_max < limit or (floor is not None and not best.lambda_min > floor):
        _raise_unmet(res, target, limit, kv_att, win)
    topo = best.topology
    K_att = np.array([[kp, kv_att]])
    region = stability_region(topo, model, kp)
    rho_att = spectral_radius(topo, model, K_att)
    rho_nom = spectral_radius(topo, model, gain_design.K)
    rho_orig = spectral_radius(gain_design.topology, model, K_att)
    win = dict(win)
    win["certified_decay_nominal"] = certified_decay(topo, model, gain_design.K, gain_design.P)
    win["satisfied"] = _window_satisfied(win, best)
    if not (rho_att < 1.0 and rho_nom < 1.0 and region.contains(kv_att) and win["satisfied"]):
        # cannot happen when Lemma 1 and the window hold; kept as an independent re-check
        raise UnmetTargetError(
            f"re-check failed on the selected topology: ρ_attacked = {rho_att:.6g}, "
            f"ρ_nominal = {rho_nom:.6g}, Lemma 1 interval ({region.kv_low:.6g}, {region.kv_high:.6g}), "
            f"window satisfied = {win['satisfied']}",
            condition="re-check",
        )
    return MitigationResult(
        topology=topo,
        lambda_max=best.lambda_max,
        lambda_min=best.lambda_min,
        lambda_max_target=target,
        margin=target - best.lambda_max,
        kv_attacked=kv_att,
        kv_high=region.kv_high,
        attacked_spectral_radius=rho_att,
        nominal_spectral_radius=rho_nom,
        original_attacked_spectral_radius=rho_orig,
        window=win,
        search=res,
    )


def _attacked_kv(attack, gain_design: GainDesign) -> float:
    """``k_v`` under ``attack`` (a :class:`GainAttack` on every follower)."""
    if attack is None:
        raise TypeError(
            "attack=None: mitigate needs the attack to mitigate, a GainAttack "
            "(e.g. attack=GainAttack(attacked_kv=3.25))"
        )
    check_type("attack", attack, GainAttack)
    if attack.targets is not None:
        raise NotSupportedError(
            f"attack.targets={attack.targets}: mitigate stabilises an attack on every follower "
            "(Lemma 1 on the whole spectrum); give targets=None"
        )
    return check_real("attacked_kv", float(attack.attacked_gain(gain_design.K[:, :2])[0, 1]))


def _check_lemma1_lower_end(kp: float, kv: float, kv_att: float, T: float) -> None:
    """Lemma 1's topology-independent conditions: ``k_p > 0`` and ``k_v > T k_p``."""
    if not kp > 0:
        raise UnmetTargetError(
            f"Lemma 1 needs k_p > 0 (got {kp:.6g}); no topology can stabilise this gain",
            condition="Lemma 1 k_p > 0",
            details={"kp": kp},
        )
    for name, value in (("attacked", kv_att), ("nominal", kv)):
        if not value > T * kp:
            raise UnmetTargetError(
                f"the {name} k_v = {value:.6g} is not above Lemma 1's lower end T·k_p = {T * kp:.6g}; "
                "that end does not depend on the topology, so no switch can help",
                condition="Lemma 1 lower end",
                details={"kv": value, "T_kp": T * kp},
            )


def _search_in_window(n, limits, win, method, time_limit, progress) -> TopologySearchResult:
    """The best topology above the window's floor; an unreachable floor is an unmet target."""
    try:
        return search_topologies(
            n,
            limits,
            lambda_min_floor=win["lambda_min_floor"],
            top=1,
            method=method,
            time_limit=time_limit,
            progress=progress,
        )
    except InfeasibleLimitsError as exc:
        if win["lambda_min_floor"] is None or exc.condition not in (
            "lambda_min_floor",
            "exhaustive search",
            "heuristic search",
        ):
            raise
        raise UnmetTargetError(
            f"no admissible topology keeps the design's guarantee ({win['rule']}: λ_min > "
            f"{win['lambda_min_floor']:.6g}): {exc}; use keep_consensus_window=False to impose "
            "Lemma 1 only",
            condition=win["rule"],
            details={"window": win, **exc.details},
        ) from exc


def _raise_unmet(res: TopologySearchResult, target, limit, kv_att, win) -> None:
    """The best topology misses the target: say by how much and whether that is proven."""
    best = res.best
    what = "Lemma 1 target" if limit == target else "consensus-window ceiling"
    if res.proven_optimal:
        why = f"this is proven optimal under the limits (lower bound {res.lower_bound:.6f})"
    elif res.lower_bound >= limit:
        why = f"the certified lower bound {res.lower_bound:.6f} already exceeds it"
    else:
        why = (
            f"not proven impossible: certified lower bound {res.lower_bound:.6f}, "
            f"search method {res.method!r}"
        )
    raise UnmetTargetError(
        f"no admissible topology has λ_max < {limit:.6f} ({what} for k_v = {kv_att:.6g}): "
        f"the best achievable λ_max is {best.lambda_max:.6f}; {why}",
        condition=what,
        details={
            "lambda_max_target": target,
            "lambda_max_limit": limit,
            "best_lambda_max": best.lambda_max,
            "best_lambda_min": best.lambda_min,
            "lower_bound": res.lower_bound,
            "proven_optimal": res.proven_optimal,
            "window": win,
        },
    )


def _window_satisfied(win: dict, best) -> bool:
    """Whether the selected topology keeps the design's guarantee (module docstring)."""
    if win["rule"] == "(15) consensus window":
        return bool(
            win["lambda_min_floor"] < best.lambda_min
            and best.lambda_max < win["lambda_max_ceiling"]
        )
    if win["rule"] == "design certificate":
        return bool(win["certified_decay_nominal"] > 0)
    return True
