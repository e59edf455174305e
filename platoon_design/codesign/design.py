r"""Co-design of topology, gain and event trigger: :func:`co_design`, :class:`CoDesign`.

Conventions
-----------
* Certificates are those of :mod:`platoon_design.triggering.modal`: one ``2×2`` quadratic
  per eigen-mode of ``H``, the static rule (21) (``‖e_i‖² ≤ σ‖q̂_i‖²``), control recomputed
  every step (12), every follower attacked with ``K_g`` on attacked steps. Rates are per
  step: decay ``α`` on safe steps, growth ``γ`` on attacked steps, one ``V`` for both; the
  certified affected fraction is ``r < ln(1/(1−α))/(ln(1/(1−α)) + ln(1+γ))``.
* A required attack class is turned into a required affected fraction ``r`` that the
  one-step certificate must exceed: ``DwellTime(a, g)`` (or an :class:`AttackSequence`, via
  its dwell class) → ``a/(a + g)`` (in every window of ``n`` steps at most ``a + n·a/(a+g)``
  steps are attacked), :class:`AttackBudget` → ``τ₀`` (``Δ* = 0``: control every step), a
  number → itself.
* **The certificate decides admissibility; the simulator ranks.** Gains are screened by the
  closed form ``σ*(K) = min_j σ*(λ_j)`` (:func:`~platoon_design.triggering.modal.modal_sigma`)
  and the spectral limits of one-step certificates; ``"min_broadcasts"`` ranks the screened
  gains by broadcasts simulated at a provisional ``σ``, then certifies them in that order
  (``σ`` by bisection on the certificate) and ranks the certified designs again by the
  broadcasts simulated at their certified ``σ``.
* Broadcasts are counted for ``t ≥ 1`` over ``steps`` steps, averaged over the followers;
  consensus time is the first time ``max_i |v_i − v_0| < 10⁻²`` (s).

Gain search: why a grid
-----------------------
For the double integrator ``K = [k_p, k_v]`` has two parameters and ``σ*(K)`` costs about a
millisecond (vectorised frequency response), so a grid over the Lemma 1 stability window plus
a local refinement is cheap and global. An LMI route exists for the decay alone
(``Q = P⁻¹``, ``Y = KQ`` makes ``[[(1−α)Q, (AQ − λBY)ᵀ], [·, Q]] ⪰ 0`` linear, see
:mod:`platoon_design.synthesis`), but the trigger term ``σλ²‖δ + e‖²`` and the common ``P``
of the nominal and attacked steps (``K_g = K + [0, g̃_v]`` shares ``Y``'s first entry, not its
second, when ``k_v`` is overwritten) are bilinear in ``(P, K)`` after that change of
variables; only alternating ``P``/``K`` steps (local) remain. The grid is global over the
window and is what :func:`co_design` uses.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .. import _serial
from .._checks import check_choice, check_int, check_real, check_type
from ..attacks import AttackBudget, AttackSequence, DwellTime, GainAttack
from ..errors import InfeasibleDesignError
from ..model import PlatoonModel
from ..topology import Topology
from ..triggering.modal import (
    ModalCertificate,
    ModalDynamicCertificate,
    certify_modal,
    dynamic_certificate,
    largest_sigma_modal,
    mode_sigma_limit,
    recheck_modal,
)

__all__ = ["OBJECTIVES", "CoDesign", "co_design"]

#: Objectives of :func:`co_design`.
OBJECTIVES = ("min_broadcasts", "max_sigma", "max_budget")


# ---------------------------------------------------------------------------- result
@dataclass(frozen=True, eq=False)
class CoDesign:
    """A co-designed topology, gain and static trigger with every certificate.

    Attributes
    ----------
    objective : str
    topology : Topology
    K : ndarray (1, 2)
        Gain of every follower.
    attacked_kv : float or None
        ``k_v`` on attacked steps (``None``: no attack considered).
    sigma : float
        Certified static threshold (21).
    gain_decay : float
        Certified decay per step at ``σ = 0`` (broadcast every step), mode-dependent ``V``.
    alpha : float
        Certified decay per safe step at ``σ`` (trigger decay).
    gamma : float or None
        Certified growth per attacked step at ``σ`` (same ``V``).
    budget : float or None
        Certified affected fraction ``r``.
    required_budget : float or None
        The fraction the design had to exceed (from ``budget``).
    required_class : dict or None
        The attack class asked for (``DwellTime`` / ``AttackBudget`` as a dict).
    covered : bool or None
        ``budget > required_budget``.
    broadcasts : dict
        Mean broadcasts per vehicle over ``steps`` steps in each ranking scenario
        (``"no_attack"``, ``"attack"``), at the certified ``σ``.
    consensus_time : dict
        First consensus time (s) in each scenario (``nan``: not reached).
    certificate : ModalCertificate
        The static certificate (for ``scheme="dynamic"`` the base of ``dynamic``).
    recheck : dict
        :func:`~platoon_design.triggering.modal.recheck_modal` of the certificate (full
        ``4N×4N`` matrix with ``np.kron``, adversarial per-vehicle samples).
    search : dict
        What was searched: topologies, gains screened/simulated/certified, timings (s).
    scheme : {"static", "dynamic"}
        The rule chosen; ``alpha``, ``gamma``, ``budget`` and ``broadcasts`` are those of it.
    dynamic : ModalDynamicCertificate or None
        ``ρ, ϑ, θ`` and the certificate of the dynamic rule (``V = ϑσ·δᵀPδ + Σμ_i``).
    mu0 : float or None
        ``μ_i(0)`` of the dynamic rule's simulations.
    """

    objective: str
    topology: Topology = field(repr=False)
    K: np.ndarray
    attacked_kv: float | None
    sigma: float
    gain_decay: float
    alpha: float
    gamma: float | None
    budget: float | None
    required_budget: float | None
    required_class: dict | None = field(repr=False)
    covered: bool | None
    broadcasts: dict
    consensus_time: dict
    certificate: ModalCertificate = field(repr=False)
    recheck: dict = field(repr=False)
    search: dict = field(repr=False)
    scheme: str = "static"
    dynamic: ModalDynamicCertificate | None = field(default=None, repr=False)
    mu0: float | None = field(default=None, repr=False)

    def __repr__(self) -> str:
        def f(v):
            return "None" if v is None else f"{v:.6g}"

        b = ", ".join(f"{k}={v:.1f}" for k, v in self.broadcasts.items())
        return (
            f"CoDesign(objective={self.objective!r}, N={self.topology.n}, "
            f"lambda_max={self.topology.lambda_max:.4g}, K=[{self.K[0, 0]:.4g}, {self.K[0, 1]:.4g}], "
            f"sigma={f(self.sigma)}, alpha={f(self.alpha)}, gamma={f(self.gamma)}, "
            f"budget={f(self.budget)}, required={f(self.required_budget)}, "
            f"broadcasts/vehicle: {b})"
        )

    def to_dict(self) -> dict:
        return _serial.to_dict(self, finite=True)

    @classmethod
    def from_dict(cls, data: dict) -> CoDesign:
        d = dict(data)
        d["consensus_time"] = {
            k: (math.nan if v is None else float(v)) for k, v in d["consensus_time"].items()
        }
        out = _serial.from_dict(cls, d)
        object.__setattr__(out, "K", np.asarray(out.K, dtype=float).reshape(1, 2))
        return out

    def __eq__(self, other) -> bool:
        return isinstance(other, CoDesign) and self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]

    @property
    def trigger(self):
        """The certified rule (:class:`~platoon_design.simulation.StaticTrigger` or dynamic)."""
        from ..simulation import StaticTrigger

        if self.dynamic is not None:
            return self.dynamic.trigger(self.mu0)
        return StaticTrigger(self.sigma)

    def envelope(self):
        """The certified one-step envelope for :func:`~platoon_design.simulate_batch`."""
        ga = None if self.attacked_kv is None else GainAttack(attacked_kv=self.attacked_kv)
        if self.dynamic is not None:
            return self.dynamic.envelope(ga, mu0=self.mu0)
        return self.certificate.envelope(ga)


# ---------------------------------------------------------------------------- helpers
def _required(budget, attack):
    """``(r, class dict)`` from the ``budget`` argument."""
    if budget is None:
        return None, None
    if attack is None:
        raise ValueError(
            "budget: a required attack budget needs an attack (attack=GainAttack(...))"
        )
    if isinstance(budget, AttackSequence):
        budget = DwellTime.from_sequence(budget)
    if isinstance(budget, DwellTime):
        return float(budget.fraction), {"max_attack": budget.max_attack, "min_gap": budget.min_gap}
    if isinstance(budget, AttackBudget):
        return float(budget.affected_fraction(0.0)), budget.to_dict()
    r = check_real("budget", budget, low=0.0, high=1.0, low_open=True, high_open=True)
    return r, {"affected_fraction": r}


def _gains(gain) -> list[np.ndarray]:
    """One gain (1, 2) or a list of candidate gains (M, 2) / (M, 1, 2)."""
    try:
        arr = np.asarray(gain, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(
            f"gain must be a gain [k_p, k_v] or a list of gains, got {gain!r}"
        ) from None
    if arr.size == 2:
        arr = arr.reshape(1, 2)
    elif arr.ndim in (2, 3) and arr.shape[-1] == 2 and arr.size % 2 == 0:
        arr = arr.reshape(-1, 2)
    else:
        raise ValueError(f"gain must have shape (1, 2) or (M, 2), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("gain must be finite")
    return [row.reshape(1, 2).copy() for row in arr]


def _topologies(topology_or_limits, n, count):
    from ..mitigation import BandwidthLimits, search_topologies

    if isinstance(topology_or_limits, Topology):
        if n is not None and n != topology_or_limits.n:
            raise ValueError(
                f"n={n} does not match the topology's {topology_or_limits.n} followers"
            )
        return [topology_or_limits], {"given": True}
    if isinstance(topology_or_limits, BandwidthLimits):
        if n is None:
            raise ValueError("n (number of followers) is required with BandwidthLimits")
        res = search_topologies(n, topology_or_limits, top=count)  # InfeasibleLimitsError if none
        tops = [c.topology for c in res.candidates[:count]]
        return tops, {
            "given": False,
            "lambda_max": [float(c.lambda_max) for c in res.candidates[:count]],
            "proven_optimal": bool(res.proven_optimal),
        }
    raise TypeError(
        "topology_or_limits must be a Topology or BandwidthLimits, "
        f"got {type(topology_or_limits).__name__}"
    )


def _gain_grid(model, lam_max, kp_range, grid):
    """Gains inside Lemma 1's window ``T·k_p < k_v < 2/(Tλ_max) + T·k_p/2``."""
    T = model.sampling_time
    kps = np.geomspace(kp_range[0], kp_range[1], grid)
    out = []
    for kp in kps:
        lo, hi = T * kp, 2.0 / (T * lam_max) + T * kp / 2.0
        if hi <= lo:
            continue
        for f in np.linspace(0.0, 1.0, grid + 2)[1:-1]:
            out.append((kp, lo + f * (hi - lo)))
    return np.array(out)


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


def _scenarios(n, steps, initial_states, seed, model):
    from ..simulation import paper_initial_state, random_initial_state

    if initial_states is None:
        x0 = paper_initial_state() if n == 6 else random_initial_state(n, seed, spacing=20.0)
        return [np.asarray(x0, dtype=float)]
    arr = np.asarray(initial_states, dtype=float)
    if arr.ndim == 2:
        arr = arr[None]
    if arr.ndim != 3 or arr.shape[1:] != (n + 1, 2) or not np.all(np.isfinite(arr)):
        raise ValueError(
            f"initial_states must be finite with shape ({n + 1}, 2) or (B, {n + 1}, 2), "
            f"got {np.shape(initial_states)}"
        )
    return list(arr)


def _run(topology, K, sigma, x0s, steps, seq, attack, model):
    """Mean broadcasts per vehicle and worst first-consensus time for each scenario.

    ``sigma`` is a static threshold or a trigger object.
    """
    from ..simulation import StaticTrigger, simulate

    trig = StaticTrigger(sigma) if isinstance(sigma, float | int) else sigma

    out_b, out_t = {}, {}
    cases = [("no_attack", None)]
    if attack is not None and seq is not None:
        cases.append(("attack", (seq, attack)))
    for name, atk in cases:
        b, t = [], []
        for x0 in x0s:
            r = simulate(
                topology,
                K,
                trigger=trig,
                attack=atk,
                steps=steps,
                initial_state=x0,
                model=model,
            )
            b.append(float(r.average_count))
            t.append(float(r.consensus_time()))
        out_b[name] = float(np.mean(b))
        out_t[name] = float(np.max(t)) if np.all(np.isfinite(t)) else math.nan
    return out_b, out_t


# ---------------------------------------------------------------------------- co_design
def co_design(
    model: PlatoonModel | None,
    topology_or_limits,
    *,
    attack: GainAttack | None,
    budget=None,
    objective: str = "min_broadcasts",
    n: int | None = None,
    gain=None,
    required_decay: float = 0.0,
    min_sigma: float = 0.0,
    max_consensus_time: float | None = None,
    kp_range: tuple[float, float] = (0.02, 10.0),
    grid: int = 14,
    topologies: int = 2,
    candidates: int = 3,
    provisional: float = 0.5,
    steps: int = 500,
    initial_states=None,
    attack_sequence: AttackSequence | None = None,
    seed: int = 0,
    scheme: str = "static",
    mu0: float = 1.0,
    solver: str = "CLARABEL",
) -> CoDesign:
    r"""Search topology, gain and static trigger together; certify and rank the designs.

    Parameters
    ----------
    model : PlatoonModel or None
        ``None``: ``T = 0.2``.
    topology_or_limits : Topology or BandwidthLimits
        A fixed topology, or limits for :func:`~platoon_design.search_topologies` (its
        ``topologies`` best candidates by ``λ_max`` are tried; needs ``n``).
    attack : GainAttack or None
        The gain attack (every follower). ``None``: decay only.
    budget : None, float, DwellTime, AttackSequence or AttackBudget
        Attack class the certificate must cover (module docstring: the required fraction).
    objective : {"min_broadcasts", "max_sigma", "max_budget"}
        ``"min_broadcasts"``: fewest simulated broadcasts among certified designs;
        ``"max_sigma"``: largest certified ``σ``; ``"max_budget"``: largest certified budget
        at ``σ = min_sigma``. Each is subject to ``budget``, ``required_decay``,
        ``min_sigma``, ``max_consensus_time`` and the topology limits.
    n : int, optional
        Followers (with ``BandwidthLimits``).
    gain : array_like (1, 2) or (M, 2), optional
        A fixed gain, or the candidate gains to choose among (no grid search).
    required_decay : float, default 0
        Required certified ``α`` per step at ``σ``.
    min_sigma : float, default 0
        Smallest admissible ``σ`` (``≥ 0``).
    max_consensus_time : float, optional
        ``"min_broadcasts"``: designs whose simulated first consensus is later are dropped.
    kp_range : (float, float)
        ``k_p`` range of the grid (log-spaced); ``k_v`` spans Lemma 1's window.
    grid : int
        Grid points per axis.
    topologies : int
        Candidate topologies taken from the search.
    candidates : int
        Certified designs simulated at their certified ``σ`` and ranked (``"min_broadcasts"``),
        or certified (``"max_sigma"``, ``"max_budget"``).
    provisional : float
        ``"min_broadcasts"``: screening simulations run at ``provisional · σ*(K)``.
    steps : int
        Simulation horizon.
    initial_states : array_like (N+1, 2) or (B, N+1, 2), optional
        Ranking scenarios' initial states (default: the paper's for ``N = 6``, else one
        random state from ``seed``).
    attack_sequence : AttackSequence, optional
        The admissible attack of the ranking scenario (default: ``AttackSequence.reference``).
    seed : int
    scheme : {"static", "dynamic"}
        ``"dynamic"``: after the static design, the dynamic rule (56)–(57) at the same ``σ``
        is tried for ``ϑ`` in (0.05, 0.1, 0.2, 0.4), ``ρ`` at the certified ``α`` and the
        smallest ``θ`` whose certificate still meets the requirements (bisection on the
        certificate, :func:`~platoon_design.triggering.modal.dynamic_certificate`); it
        replaces the static rule when it broadcasts less in the ranking scenarios.
    mu0 : float
        ``μ_i(0)`` of the dynamic rule (not part of the certificate's rates).
    solver : str

    Returns
    -------
    CoDesign

    Raises
    ------
    InfeasibleLimitsError
        The limits admit no topology.
    InfeasibleDesignError
        No screened design certifies the requirements (condition ``"required budget"`` or
        ``"required decay"``; ``details["best_budget"]`` holds the best certified budget
        found at ``σ = min_sigma``).
    ValueError, TypeError
        Bad input (``σ < 0``, a partial attack, ...).

    Examples
    --------
    >>> from platoon_design import Topology, GainAttack
    >>> top = Topology.from_edges(6, [(0, 1), (0, 2), (0, 3), (1, 4), (2, 5), (3, 6)])
    >>> d = co_design(None, top, attack=GainAttack(), budget=0.05, objective="max_sigma",
    ...               gain=[[0.267, 1.369]])
    >>> d.sigma > 1e-3, d.budget > 0.05
    (True, True)
    """
    t_start = time.perf_counter()
    model = PlatoonModel() if model is None else check_type("model", model, PlatoonModel)
    check_type("attack", attack, GainAttack, allow_none=True)
    objective = check_choice("objective", objective, OBJECTIVES)
    required_decay = check_real("required_decay", required_decay, low=0.0, high=1.0, high_open=True)
    min_sigma = check_real("min_sigma", min_sigma, low=0.0)
    max_ct = check_real(
        "max_consensus_time", max_consensus_time, low=0.0, low_open=True, allow_none=True
    )
    grid = check_int("grid", grid, low=2)
    topologies = check_int("topologies", topologies, low=1)
    candidates = check_int("candidates", candidates, low=1)
    provisional = check_real("provisional", provisional, low=0.0, high=1.0, low_open=True)
    steps = check_int("steps", steps, low=1)
    n = check_int("n", n, low=1, allow_none=True)
    seed = check_int("seed", seed, low=0)
    scheme = check_choice("scheme", scheme, ("static", "dynamic"))
    mu0 = check_real("mu0", mu0, low=0.0, low_open=True)
    if (
        not isinstance(kp_range, tuple | list)
        or len(kp_range) != 2
        or not 0 < float(kp_range[0]) < float(kp_range[1])
    ):
        raise ValueError(f"kp_range must be (low, high) with 0 < low < high, got {kp_range!r}")
    check_type("attack_sequence", attack_sequence, AttackSequence, allow_none=True)
    if objective == "max_budget" and attack is None:
        raise ValueError("objective='max_budget' needs an attack")
    gains = None if gain is None else _gains(gain)
    r_req, r_class = _required(budget, attack)
    tops, top_info = _topologies(topology_or_limits, n, topologies)
    n = tops[0].n
    if attack is not None:
        attack.target_mask(n)
        if not attack.target_mask(n).all():
            raise ValueError(
                "attack: co_design certifies attacks on every follower (targets=None); a "
                "partial attack couples the modes — use design_triggering(multipliers="
                "'per_vehicle') for it"
            )
    seq = attack_sequence
    if seq is None and attack is not None:
        seq = AttackSequence.reference(steps, sampling_time=model.sampling_time)
    x0s = _scenarios(n, steps, initial_states, seed, model)
    info = {"topologies": top_info, "objective": objective}
    timings = {"screen": 0.0, "simulate": 0.0, "certify": 0.0}

    # -- 1. screen (topology, gain) pairs by the closed form and the spectral budget limit
    t0 = time.perf_counter()
    pool = []  # (sigma_star, budget_limit, topology index, K)
    rejected = None  # best spectral budget limit among the pairs that fail it
    for ti, top in enumerate(tops):
        lam = np.sort(np.asarray(top.eigenvalues, dtype=float))
        if gain is not None:
            Ks = gains
        else:
            Ks = [np.array([[kp, kv]]) for kp, kv in _gain_grid(model, lam[-1], kp_range, grid)]
        for K in Ks:
            s_star = float(mode_sigma_limit(K, lam, model=model, alpha=required_decay).min())
            if not s_star > min_sigma:
                continue
            Kg = None if attack is None else attack.attacked_gain(K)
            bl = _budget_limit(model, K, Kg, lam)
            if r_req is not None and not bl > r_req:
                if rejected is None or bl > rejected[0]:
                    rejected = (bl, ti, K)
                continue
            pool.append((s_star, bl, ti, K))
    timings["screen"] = time.perf_counter() - t0
    info["screened"] = len(pool)
    if not pool:
        best, limit = None, None
        if rejected is not None:
            limit = rejected[0]
            try:
                best = certify_modal(
                    tops[rejected[1]],
                    rejected[2],
                    sigma=min_sigma,
                    attack=attack,
                    model=model,
                    objective="max_budget",
                    solver=solver,
                ).budget
            except InfeasibleDesignError:
                best = None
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
            condition="required budget" if r_req is not None else "required decay",
            details={
                "required_budget": r_req,
                "min_sigma": min_sigma,
                "best_budget": best,
                "spectral_limit": limit,
            },
        )

    # -- 2. order the pool by the objective's proxy
    if objective == "max_sigma":
        order = sorted(range(len(pool)), key=lambda i: -pool[i][0])
        info["proxy"] = "closed-form sigma*(K)"
    elif objective == "max_budget":
        order = sorted(range(len(pool)), key=lambda i: -pool[i][1])
        info["proxy"] = "spectral limit of the one-step budget"
    else:
        t0 = time.perf_counter()
        scores = []
        for i, (s_star, _bl, ti, K) in enumerate(pool):
            sig = max(min_sigma, provisional * s_star)
            b, ct = _run(tops[ti], K, sig, x0s, steps, seq, attack, model)
            ok = all(math.isfinite(v) and (max_ct is None or v <= max_ct) for v in ct.values())
            scores.append((0 if ok else 1, float(np.mean(list(b.values()))), i))
        scores.sort()
        order = [i for _, _, i in scores]
        timings["simulate"] += time.perf_counter() - t0
        info["proxy"] = f"broadcasts simulated at {provisional:g} * sigma*(K)"

    # -- 3. certify in that order (σ by bisection on the certificate), keep `candidates`
    certified = []
    best_budget = None
    tried = 0
    t0 = time.perf_counter()
    for i in order:
        if len(certified) >= candidates or tried >= 4 * candidates:
            break
        tried += 1
        s_star, _bl, ti, K = pool[i]
        top = tops[ti]
        try:
            if objective == "max_budget":
                cert = certify_modal(
                    top,
                    K,
                    sigma=min_sigma,
                    attack=attack,
                    model=model,
                    objective="max_budget",
                    solver=solver,
                )
                if required_decay and cert.alpha < required_decay:
                    continue
                if r_req is not None and not cert.budget > r_req:
                    best_budget = max(best_budget or 0.0, cert.budget)
                    continue
            else:
                cert = largest_sigma_modal(
                    top,
                    K,
                    attack=attack,
                    required_budget=r_req,
                    required_decay=required_decay,
                    model=model,
                    solver=solver,
                    sigma_max=s_star,
                )
                if cert.sigma < min_sigma:
                    continue
        except InfeasibleDesignError as exc:
            b0 = exc.details.get("best_budget_sigma0")
            if b0 is not None:
                best_budget = max(best_budget or 0.0, b0)
            continue
        certified.append((cert, ti, K))
    timings["certify"] = time.perf_counter() - t0
    info["certify_attempts"] = tried
    info["certified"] = len(certified)
    if not certified:
        what = "required budget" if r_req is not None else "required decay"
        raise InfeasibleDesignError(
            f"no screened design certifies the {what} "
            f"(required budget {r_req}, required decay {required_decay:.6g}, min sigma "
            f"{min_sigma:.6g}; best certified budget found: {best_budget}; "
            f"{tried} designs certified in the order of the proxy)",
            condition=what,
            details={
                "required_budget": r_req,
                "required_decay": required_decay,
                "min_sigma": min_sigma,
                "best_budget": best_budget,
                "tried": tried,
            },
        )

    # -- 4. final ranking (simulated at the certified σ; with scheme="dynamic" each certified
    #       design also tries its dynamic rule) and the winner's re-checks
    t0 = time.perf_counter()
    ranked = []
    t_dyn = 0.0
    for cert, ti, K in certified:
        b, ct = _run(tops[ti], K, cert.sigma, x0s, steps, seq, attack, model)
        dyn, dyn_info = None, []
        if scheme == "dynamic" and cert.sigma > 0:
            t1 = time.perf_counter()
            dyn, b, ct, dyn_info = _dynamic(
                cert,
                tops[ti],
                K,
                b,
                ct,
                r_req,
                required_decay,
                max_ct,
                mu0,
                x0s,
                steps,
                seq,
                attack,
                model,
            )
            t_dyn += time.perf_counter() - t1
        ok = all(math.isfinite(v) and (max_ct is None or v <= max_ct) for v in ct.values())
        if objective == "min_broadcasts":
            key = (0 if ok else 1, float(np.mean(list(b.values()))))
        elif objective == "max_sigma":
            key = (0, -cert.sigma)
        else:
            key = (0, -(cert.budget or 0.0))
        ranked.append((key, cert, ti, K, b, ct, dyn, dyn_info))
    timings["simulate"] += time.perf_counter() - t0 - t_dyn
    if scheme == "dynamic":
        timings["dynamic"] = t_dyn
    ranked.sort(key=lambda x: x[0])
    _, cert, ti, K, b, ct, dyn, dyn_info = ranked[0]
    top = tops[ti]
    info["ranking"] = [
        {
            "K": k.ravel().tolist(),
            "sigma": c.sigma,
            "budget": c.budget if dd is None else dd.budget,
            "scheme": "static" if dd is None else "dynamic",
            "broadcasts": bb,
            "consensus_time": cc,
        }
        for _, c, _, k, bb, cc, dd, _ in ranked
    ]
    if scheme == "dynamic":
        info["dynamic"] = dyn_info
    g0 = certify_modal(top, K, sigma=0.0, model=model, solver=solver)
    rc = recheck_modal(cert, top, model=model, samples=4000, rng=seed) if n <= 60 else {}
    info["timings"] = {**timings, "total": time.perf_counter() - t_start}
    return CoDesign(
        objective=objective,
        topology=top,
        K=np.asarray(K, dtype=float).reshape(1, 2),
        attacked_kv=None if attack is None else float(attack.attacked_gain(K)[0, 1]),
        sigma=cert.sigma,
        gain_decay=g0.alpha,
        alpha=cert.alpha if dyn is None else dyn.alpha,
        gamma=cert.gamma if dyn is None else dyn.gamma,
        budget=cert.budget if dyn is None else dyn.budget,
        required_budget=r_req,
        required_class=r_class,
        covered=None
        if r_req is None
        else bool(
            (cert.budget if dyn is None else dyn.budget) is not None
            and (cert.budget if dyn is None else dyn.budget) > r_req
        ),
        broadcasts=b,
        consensus_time=ct,
        certificate=cert,
        recheck=rc,
        search=info,
        scheme="static" if dyn is None else "dynamic",
        dynamic=dyn,
        mu0=None if dyn is None else mu0,
    )


def _dynamic(
    cert,
    top,
    K,
    b_static,
    ct_static,
    r_req,
    required_decay,
    max_ct,
    mu0,
    x0s,
    steps,
    seq,
    attack,
    model,
):
    """Best certified dynamic rule at the static design's σ, or the static rule if it wins."""
    tried = []
    best = (float(np.mean(list(b_static.values()))), None, b_static, ct_static)
    for vt in (0.05, 0.1, 0.2, 0.4):
        rho = min(cert.alpha * (1 + 1e-9), 1.0 - vt - 1e-9)
        if not rho > 0:
            continue

        def ok(th, vt=vt, rho=rho):
            dc = dynamic_certificate(cert, rho=rho, vartheta=vt, theta=th, model=model)
            good = dc.alpha >= required_decay and (
                r_req is None or (dc.budget is not None and dc.budget > r_req)
            )
            return dc if good else None

        lo = vt / (1.0 - rho) * (1 + 1e-9)  # μ ≥ 0 needs θ ≥ ϑ/(1 − ρ)
        dc = ok(lo)
        if dc is None:  # smallest θ meeting the budget: bisection on the certificate
            hi = 2 * lo
            while ok(hi) is None and hi < 1e9:
                lo, hi = hi, 4 * hi
            if hi >= 1e9:
                continue
            while hi / lo > 1.01:
                mid = math.sqrt(lo * hi)
                lo, hi = (lo, mid) if ok(mid) is not None else (mid, hi)
            dc = ok(hi)
        bb, cc = _run(top, K, dc.trigger(mu0), x0s, steps, seq, attack, model)
        good = all(math.isfinite(v) and (max_ct is None or v <= max_ct) for v in cc.values())
        mean = float(np.mean(list(bb.values())))
        tried.append(
            {
                "rho": dc.rho,
                "vartheta": vt,
                "theta": dc.theta,
                "budget": dc.budget,
                "broadcasts": bb,
                "consensus_time": cc,
            }
        )
        if good and mean < best[0]:
            best = (mean, dc, bb, cc)
    _, dc, bb, cc = best
    return dc, bb, cc, tried
