r"""Batched Monte Carlo: many scenarios at once, checked against a certified envelope of V(t).

Conventions
-----------
* Scenario ``b`` has its own attack mask ``masks[b]`` (shape ``(scenarios, steps)``) and its
  own initial state; the topology, gain, rule and modes are shared. Every step runs the same
  step function as :func:`~platoon_design.simulation.simulate` on arrays of shape
  ``(N, 2, scenarios)``: no Python loop over vehicles or scenarios inside a step.
* **Envelope.** A certificate ``(P, α, γ)`` states ``V(t+1) ≤ (1 − α)V(t)`` on a safe step and
  ``V(t+1) ≤ (1 + γ)V(t)`` on an affected step, with ``V = δᵀPδ (+ Σμ_i for the dynamic rule)``
  (``P`` 2×2 meaning ``I ⊗ P``, or 2N×2N). Along a run the certified envelope is
  ``V(0) ∏_{s<t} (1 − α or 1 + γ)``, the factor chosen by the *platoon-level affected mask*
  (some follower uses the attacked gain at ``s``). With ``control="every_step"`` the affected
  steps are exactly the attacked steps; with ``control="held"`` they are the steps whose held
  input was computed under attack (they can outlast the attack).
* Trigger certificates (``platoon_design.triggering.design_triggering``, or
  :meth:`Envelope.from_gains` for broadcasts every step) are statements about the closed loop
  (12) with their own rule and attack; an envelope that names them (``trigger``,
  ``gain_attack``) refuses any other rule, attack, ``control="held"`` or a topology switch. A
  bare ``Envelope(P, α, γ)`` is checked along the affected mask whatever the run.
* A violation is a step with ``V(t) > (1 + rtol)·envelope(t)`` (``rtol`` absorbs rounding).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import KW_ONLY, dataclass, field

import numpy as np

from .. import lmi
from .._checks import as_array, check_int, check_real, check_type
from ..attacks import AttackBudget, AttackSequence, GainAttack
from ..model import PlatoonModel
from ..synthesis import GainDesign
from ..topology import Topology
from .engine import (
    _gain,
    _h_operator,
    _initial,
    _plan,
    _rng,
    _Stepper,
    closed_loop_matrix,
    random_initial_state,
    stop_steps,
)
from .result import consensus_times
from .triggers import (
    DynamicTrigger,
    PeriodicTrigger,
    StaticTrigger,
    trigger_from_dict,
    trigger_of_design,
)

#: Scenarios per chunk for N = 6 (scaled down for larger N): arrays of a chunk stay in cache.
_BATCH_CHUNK = 2048

__all__ = [
    "BatchResult",
    "Envelope",
    "masks_satisfy",
    "masks_tightest",
    "random_attack_masks",
    "simulate_batch",
]


# ---------------------------------------------------------------------------- attack masks
def masks_tightest(
    masks, budget: AttackBudget, sampling_time: float = 0.2
) -> tuple[np.ndarray, np.ndarray]:
    """Smallest ``ζ₀`` (given ``budget.tau0``) and ``F₀`` (given ``budget.f0``) of each mask.

    The batched form of :meth:`AttackSequence.tightest`: suprema over every real window,
    attained at step boundaries (durations) and at launches (counts).

    Parameters
    ----------
    masks : array_like of bool, shape (B, steps)
    budget : AttackBudget
        Only ``tau0`` and ``f0`` are used.
    sampling_time : float, default 0.2

    Returns
    -------
    zeta, F : ndarray, shape (B,)
        Per mask, the smallest admissible ``ζ₀`` (s) and ``F₀``.
    """
    check_type("budget", budget, AttackBudget)
    T = check_real("sampling_time", sampling_time, low=0.0, low_open=True)
    m = np.asarray(masks, dtype=bool)
    if m.ndim != 2:
        raise ValueError(f"masks must have shape (scenarios, steps), got {m.shape}")
    b, steps = m.shape
    g = np.zeros((b, steps + 1))
    np.cumsum(m - budget.tau0, axis=1, out=g[:, 1:])
    zeta = np.maximum(0.0, (g - np.minimum.accumulate(g, axis=1)).max(axis=1) * T)
    launch = m.copy()
    launch[:, 1:] &= ~m[:, :-1]
    k = np.cumsum(launch, axis=1) - 1  # 0-based index of the launch at that step
    ft = budget.f0 * T * np.arange(steps)
    w = np.where(launch, k - ft, np.inf)
    v = np.where(launch, k + 1 - ft - np.minimum.accumulate(w, axis=1), -np.inf)
    F = np.maximum(0.0, v.max(axis=1)) if steps else np.zeros(b)
    return zeta, F


def masks_satisfy(
    masks, budget: AttackBudget, sampling_time: float = 0.2, *, rtol: float = 1e-12
) -> np.ndarray:
    """``True`` for each mask ``(B, steps)`` that satisfies Assumptions 2 and 3 over every window.

    Parameters
    ----------
    masks : array_like of bool, shape (B, steps)
    budget : AttackBudget
    sampling_time : float, default 0.2
    rtol : float
        Relative slack for rounding (as :meth:`AttackSequence.satisfies`).

    Returns
    -------
    ndarray of bool, shape (B,)

    Examples
    --------
    >>> b = AttackBudget.paper_example1()
    >>> ref = AttackSequence.reference().mask
    >>> masks_satisfy(np.stack([ref, np.ones(500, bool)]), b).tolist()
    [True, False]
    """
    zeta, F = masks_tightest(masks, budget, sampling_time)
    return (zeta <= budget.zeta0 * (1 + rtol) + 1e-12) & (F <= budget.F0 * (1 + rtol) + 1e-12)


def random_attack_masks(
    budget: AttackBudget,
    steps: int,
    scenarios: int,
    rng=None,
    *,
    sampling_time: float = 0.2,
    max_length: int | None = None,
    intensity: float = 1.0,
) -> np.ndarray:
    """``scenarios`` random admissible attack masks at once, shape ``(scenarios, steps)``.

    A greedy process run on all scenarios at once, one step at a time: at a free step an
    attack is launched with probability ``f₀T·intensity`` and a length drawn uniformly in
    ``[1, max_length]``; an attack continues while it has length left. A launch or a
    continuation happens only if the exact window conditions of Assumptions 2 and 3 still
    hold for every window ending at this step (running maximum-excess recursions), so every
    prefix, hence every mask, is admissible; each mask is verified again with
    :func:`masks_satisfy`. Defaults of ``max_length`` and the launch rate follow
    :meth:`AttackSequence.random`.

    Parameters
    ----------
    budget : AttackBudget
        Assumptions 2 and 3.
    steps, scenarios : int
        Horizon and number of masks.
    rng : int or numpy.random.Generator, optional
        Seed or generator.
    sampling_time : float, default 0.2
        ``T`` in seconds.
    max_length : int, optional
        Longest attack drawn, in steps (default ``⌊(ζ₀/T)/(1 − τ₀)⌋``).
    intensity : float, default 1
        Scales the launch rate ``f₀T`` up.

    Returns
    -------
    ndarray of bool, shape (scenarios, steps)

    Examples
    --------
    >>> b = AttackBudget.paper_example1()
    >>> m = random_attack_masks(b, 500, 200, 1)
    >>> m.shape, bool(masks_satisfy(m, b).all())
    ((200, 500), True)
    """
    check_type("budget", budget, AttackBudget)
    steps = check_int("steps", steps, low=0)
    B = check_int("scenarios", scenarios, low=1)
    T = check_real("sampling_time", sampling_time, low=0.0, low_open=True)
    intensity = check_real("intensity", intensity, low=0.0, low_open=True)
    rng = _rng(rng)
    if max_length is None:
        max_length = max(1, int(np.floor((budget.zeta0 / T) / (1 - budget.tau0))))
    max_length = check_int("max_length", max_length, low=1)
    p = min(1.0, budget.f0 * T * intensity)
    tau0, fT = budget.tau0, budget.f0 * T
    zcap = budget.zeta0 / T * (1 + 1e-12) + 1e-12
    Fcap = budget.F0 * (1 + 1e-12) + 1e-12
    g = np.zeros(B)
    gmin = np.zeros(B)
    k = np.zeros(B)
    cmin = np.full(B, np.inf)
    remaining = np.zeros(B, dtype=np.int64)
    prev = np.zeros(B, dtype=bool)
    masks = np.zeros((steps, B), dtype=bool)
    draws = rng.random((steps, B)) < p  # launch attempts
    lengths = rng.integers(1, max_length + 1, (steps, B), dtype=np.int32)
    for t in range(steps):
        dur_ok = g + 1.0 - tau0 - gmin <= zcap
        cont = prev & (remaining > 0) & dur_ok
        c_new = np.minimum(cmin, k - fT * t)
        launch = ~prev & draws[t] & dur_ok & (k + 1.0 - fT * t - c_new <= Fcap)
        remaining = np.where(launch, lengths[t], remaining)
        k += launch
        cmin = np.where(launch, c_new, cmin)
        m = cont | launch
        remaining -= m
        masks[t] = m
        g += m - tau0
        np.minimum(gmin, g, out=gmin)
        prev = m
    out = np.ascontiguousarray(masks.T)
    if not masks_satisfy(out, budget, T).all():  # pragma: no cover - guaranteed by construction
        raise RuntimeError("random_attack_masks produced an inadmissible mask")
    return out


# ---------------------------------------------------------------------------- envelope
def _same_trigger(a, b) -> bool:
    """Equal broadcast rules, with ``PeriodicTrigger`` ≡ ``StaticTrigger(0)``."""

    def key(t):
        if isinstance(t, PeriodicTrigger) or (
            isinstance(t, StaticTrigger) and np.all(np.asarray(t.sigma) == 0)
        ):
            return {"scheme": "every step"}
        return t.to_dict()

    return key(a) == key(b)


@dataclass(frozen=True, eq=False)
class Envelope:
    """A certified per-step bound of ``V``: ``1 − α`` on safe, ``1 + γ`` on affected steps.

    ``V = δᵀPδ + w·Σ_i μ_i`` (``w = mu_weight``; the ``μ`` term belongs to certificates of the
    dynamic rule).

    Parameters
    ----------
    P : ndarray, shape (2, 2) or (2N, 2N)
        The certificate (2×2 means ``I_N ⊗ P``).
    alpha : float
        Certified decay per safe step (``α < 1``).
    gamma : float or None
        Certified growth per affected step (``γ > −1``); ``None``: no growth bound (then the
        envelope applies to runs without affected steps only).
    mu_weight : float, default 0
        Weight ``w ≥ 0`` of ``Σμ_i`` in ``V`` (dynamic rule only).
    gain_attack : GainAttack, optional
        The attack the growth rate is certified for; :func:`simulate_batch` refuses another.
    trigger : StaticTrigger, DynamicTrigger or PeriodicTrigger, optional
        The broadcast rule the certificate is for; :func:`simulate_batch` refuses another
        (and ``control="held"``, which the certificates do not cover). ``None``: unchecked.
    certified : bool, default True
        ``False`` for figures that are not a certificate (the paper's, as published).
    source : str
        Where the certificate comes from.

    Examples
    --------
    >>> from platoon_design import Topology, design_gains
    >>> topo = Topology.bidirectional(6)
    >>> env = Envelope.from_gains(topo, design_gains(topo, xi=0.98 ** 0.5))
    >>> round(env.gamma, 3) > 1.0 > env.alpha > 0
    True
    """

    P: np.ndarray = field(repr=False)
    alpha: float
    gamma: float | None
    _: KW_ONLY
    mu_weight: float = 0.0
    gain_attack: GainAttack | None = field(default=None, repr=False)
    trigger: object = field(default=None, repr=False)
    certified: bool = True
    source: str = ""

    def __post_init__(self) -> None:
        P = as_array("P", self.P, symmetric=True)
        if P.ndim != 2 or P.shape[0] % 2:
            raise ValueError(f"P must be 2×2 or 2N×2N, got shape {P.shape}")
        if lmi.min_eig(P) <= 0:
            raise ValueError("P must be positive definite")
        P = 0.5 * (P + P.T)
        P.setflags(write=False)
        object.__setattr__(self, "P", P)
        object.__setattr__(self, "alpha", check_real("alpha", self.alpha, high=1.0, high_open=True))
        object.__setattr__(
            self, "gamma", check_real("gamma", self.gamma, low=-1.0, low_open=True, allow_none=True)
        )
        object.__setattr__(self, "mu_weight", check_real("mu_weight", self.mu_weight, low=0.0))
        check_type("gain_attack", self.gain_attack, GainAttack, allow_none=True)
        check_type(
            "trigger",
            self.trigger,
            (StaticTrigger, DynamicTrigger, PeriodicTrigger),
            allow_none=True,
        )

    @classmethod
    def from_gains(
        cls, topology: Topology, gains: GainDesign, gain_attack: GainAttack | None = None
    ) -> Envelope:
        """The certificate for broadcasts every step (``σ = 0``, periodic) with ``P`` of ``gains``.

        ``α = 1 − max_λ λmax((A − λBK)ᵀP(A − λBK), P)`` and
        ``γ = max_λ λmax((A − λBK_g)ᵀP(A − λBK_g), P) − 1`` over ``λ ∈ {λ_1, λ_N}`` of ``topology``
        (the convexity lemma of :mod:`platoon_design.synthesis` makes the two ends enough).
        When the attack targets only some followers the growth is computed on the full
        ``2N×2N`` closed loop instead (generalised eigenvalue against ``I ⊗ P``).

        Parameters
        ----------
        topology : Topology
            Topology the envelope is for (not necessarily the one ``gains`` was designed on).
        gains : GainDesign
            Supplies ``K``, ``P`` and the model.
        gain_attack : GainAttack, optional
            Default ``GainAttack()`` (``k_v = 3.25`` on every follower).

        Returns
        -------
        Envelope
        """
        check_type("topology", topology, Topology)
        check_type("gains", gains, GainDesign)
        gain_attack = (
            GainAttack()
            if gain_attack is None
            else check_type("gain_attack", gain_attack, GainAttack)
        )
        A, B, P = gains.model.A, gains.model.B, np.asarray(gains.P, dtype=float)
        K, Kg = gains.K, gain_attack.attacked_gain(gains.K)

        def worst(Kx):
            return max(
                lmi.generalized_max_eig((A - lam * B @ Kx).T @ P @ (A - lam * B @ Kx), P)
                for lam in (topology.lambda_min, topology.lambda_max)
            )

        alpha = 1.0 - worst(K)
        targets = gain_attack.target_mask(topology.n)
        if targets.all():
            gamma = worst(Kg) - 1.0
        else:
            if topology.n > 500:
                raise ValueError(
                    "a partial attack needs the dense 2N×2N closed loop; N must be <= 500"
                )
            kv = np.where(targets, Kg[0, 1], K[0, 1])
            M = closed_loop_matrix(topology, gains.model, K, kv, dense=True)
            PP = np.kron(np.eye(topology.n), P)
            gamma = lmi.generalized_max_eig(M.T @ PP @ M, PP) - 1.0
        return cls(
            P,
            alpha,
            gamma,
            gain_attack=gain_attack,
            trigger=PeriodicTrigger(),
            source="periodic broadcasts (GainDesign.P)",
        )

    @classmethod
    def from_design(cls, design) -> Envelope:
        """From a triggering design (e.g. ``platoon_design.triggering.TriggeringDesign``).

        Duck-typed: ``P`` (2×2, meaning ``I ⊗ P``), ``alpha``, ``gamma`` (``None`` without an
        attack), ``scheme`` and the rule's parameters, ``attack`` (the certified
        :class:`GainAttack`), ``sound`` (``False``: the paper's figures, not a certificate).
        For ``scheme="dynamic"`` the Lyapunov function is ``δᵀ(I⊗P)δ + Σμ_i`` (weight 1).
        """
        if isinstance(design, Envelope):
            return design
        P = getattr(design, "P", None)
        if P is None:
            raise TypeError(f"{type(design).__name__} has no certificate matrix P")
        alpha = getattr(design, "alpha", None)
        if alpha is None:
            raise TypeError(f"{type(design).__name__} has no decay rate alpha")
        scheme = getattr(design, "scheme", None)
        trigger = trigger_of_design(design) if scheme in ("static", "dynamic") else None
        sound = bool(getattr(design, "sound", True))
        return cls(
            np.asarray(P, dtype=float),
            float(alpha),
            getattr(design, "gamma", None),
            mu_weight=1.0 if scheme == "dynamic" else 0.0,
            gain_attack=getattr(design, "attack", None),
            trigger=trigger,
            certified=sound,
            source=f"{type(design).__name__}" + ("" if sound else " (as published, not sound)"),
        )

    def to_dict(self) -> dict:
        return {
            "P": self.P.tolist(),
            "alpha": self.alpha,
            "gamma": self.gamma,
            "mu_weight": self.mu_weight,
            "gain_attack": None if self.gain_attack is None else self.gain_attack.to_dict(),
            "trigger": None if self.trigger is None else self.trigger.to_dict(),
            "certified": self.certified,
            "source": self.source,
        }

    @classmethod
    def from_dict(cls, data: dict) -> Envelope:
        ga, tr = data.get("gain_attack"), data.get("trigger")
        return cls(
            np.asarray(data["P"], dtype=float),
            data["alpha"],
            data["gamma"],
            mu_weight=data.get("mu_weight", 0.0),
            gain_attack=None if ga is None else GainAttack.from_dict(ga),
            trigger=None if tr is None else trigger_from_dict(tr),
            certified=data.get("certified", True),
            source=data.get("source", ""),
        )

    def check_run(self, plan, attacked_any: bool) -> None:
        """Raise :class:`ValueError` when this envelope does not apply to the simulated run."""
        n = plan.n
        if self.P.shape not in ((2, 2), (2 * n, 2 * n)):
            raise ValueError(
                f"envelope.P must be 2×2 or {2 * n}×{2 * n} for N={n}, got {self.P.shape}"
            )
        if plan.switches:
            raise ValueError(
                "an envelope certifies one topology: give envelope or switch, not both"
            )
        if self.mu_weight and not isinstance(plan.trigger, DynamicTrigger):
            raise ValueError(
                "the envelope includes Σμ_i (dynamic rule) but the trigger is not dynamic"
            )
        if self.trigger is not None:
            if not _same_trigger(self.trigger, plan.trigger):
                raise ValueError(
                    f"the envelope certifies trigger {self.trigger!r}, but the batch simulates "
                    f"{plan.trigger!r}"
                )
            if plan.control != "every_step":
                raise ValueError(
                    "the certificates are about the closed loop (12): use control='every_step'"
                )
        if attacked_any:
            if self.gamma is None:
                raise ValueError(
                    "the envelope has no growth rate (gamma=None) but the batch is attacked"
                )
            if self.gain_attack is not None:
                kv = float(self.gain_attack.attacked_gain(plan.K)[0, 1])
                same = math.isclose(kv, plan.kv_attacked, rel_tol=1e-12) and np.array_equal(
                    self.gain_attack.target_mask(n), plan.targets
                )
                if not same:
                    raise ValueError(
                        f"the envelope's growth is certified for {self.gain_attack}, but the batch "
                        f"simulates {plan.gain_attack}"
                    )


# ---------------------------------------------------------------------------- result
def _opt(a, dtype=float):
    return None if a is None else np.asarray(a, dtype=dtype)


@dataclass(frozen=True, eq=False)
class BatchResult:
    """Per-scenario metrics of :func:`simulate_batch` (arrays have ``scenarios`` rows).

    Attributes
    ----------
    consensus_first, consensus_stays : ndarray (B,)
        Consensus times (s) by the two rules of :meth:`SimulationResult.consensus_time`
        (``nan`` when not reached).
    counts : ndarray (B, N)
        Broadcasts per follower over steps ``1..steps−1``.
    attack_masks : ndarray of bool (B, steps) or None
        The attack sequences used.
    affected_fraction : ndarray (B,)
        Fraction of steps on which some follower was affected.
    delta_star : ndarray (B,)
        Measured Δ* per scenario (s).
    final_error : ndarray (B,)
        ``max_i ‖δ_i‖_∞`` at the end of the horizon.
    max_ratio : ndarray (B,) or None
        ``max_t V(t)/envelope(t)`` (≤ 1 means inside the certified envelope).
    violations : ndarray of int (B,) or None
        Steps with ``V(t) > (1 + rtol)·envelope(t)``.
    elapsed : float
        Wall time of the simulation loop (s): validation, drawing attack masks and initial
        states, and the final metrics are not included.
    """

    consensus_first: np.ndarray = field(repr=False)
    consensus_stays: np.ndarray = field(repr=False)
    counts: np.ndarray = field(repr=False)
    attack_masks: np.ndarray | None = field(repr=False)
    affected_fraction: np.ndarray = field(repr=False)
    delta_star: np.ndarray = field(repr=False)
    final_error: np.ndarray = field(repr=False)
    max_ratio: np.ndarray | None = field(repr=False)
    violations: np.ndarray | None = field(repr=False)
    envelope: Envelope | None = field(repr=False)
    trigger: object = field(repr=False)
    steps: int = 0
    sampling_time: float = 0.2
    consensus_tol: float = 1e-2
    hold: str = "predictor"
    control: str = "every_step"
    elapsed: float = 0.0

    @property
    def scenarios(self) -> int:
        return self.counts.shape[0]

    @property
    def n(self) -> int:
        return self.counts.shape[1]

    @property
    def vehicle_steps_per_second(self) -> float:
        return self.scenarios * self.n * self.steps / self.elapsed if self.elapsed > 0 else math.inf

    @property
    def num_violating(self) -> int:
        """Scenarios with at least one envelope violation (0 when no envelope was given)."""
        return 0 if self.violations is None else int(np.count_nonzero(self.violations))

    def summary(self) -> str:
        """Plain-text summary of the batch."""
        c = self.counts.mean(axis=1)
        first = self.consensus_first[np.isfinite(self.consensus_first)]
        lines = [
            f"batch: {self.scenarios} scenarios x N={self.n} x {self.steps} steps, "
            f"trigger={self.trigger!r}, "
            f"hold={self.hold}, control={self.control}",
            f"broadcasts per vehicle: mean {c.mean():.1f}, min {c.min():.1f}, max {c.max():.1f}",
            f"consensus (first, tol {self.consensus_tol:g}): "
            f"reached in {first.size}/{self.scenarios}"
            + (f", median {np.median(first):.1f} s, max {first.max():.1f} s" if first.size else ""),
            f"affected fraction: mean {self.affected_fraction.mean():.3f}, "
            f"max {self.affected_fraction.max():.3f}; "
            f"Delta* max {self.delta_star.max():.2f} s",
        ]
        if self.max_ratio is not None:
            lines.append(
                f"envelope ({self.envelope.source}): max V/envelope {np.max(self.max_ratio):.6g}, "
                f"scenarios with violations {self.num_violating}"
            )
        lines.append(
            f"elapsed {self.elapsed:.3f} s ({self.vehicle_steps_per_second:.3g} vehicle-steps/s)"
        )
        return "\n".join(lines)

    def __repr__(self) -> str:
        env = (
            ""
            if self.max_ratio is None
            else f", max_ratio={np.max(self.max_ratio):.6g}, violating={self.num_violating}"
        )
        return (
            f"BatchResult(scenarios={self.scenarios}, N={self.n}, steps={self.steps}, "
            f"trigger={self.trigger!r}, "
            f"mean_count={self.counts.mean():.1f}{env})"
        )

    def to_dict(self) -> dict:
        def lst(a):
            return None if a is None else np.asarray(a).tolist()

        return {
            "consensus_first": lst(self.consensus_first),
            "consensus_stays": lst(self.consensus_stays),
            "counts": lst(self.counts),
            "attack_masks": lst(self.attack_masks),
            "affected_fraction": lst(self.affected_fraction),
            "delta_star": lst(self.delta_star),
            "final_error": lst(self.final_error),
            "max_ratio": lst(self.max_ratio),
            "violations": lst(self.violations),
            "envelope": None if self.envelope is None else self.envelope.to_dict(),
            "trigger": self.trigger.to_dict(),
            "steps": self.steps,
            "sampling_time": self.sampling_time,
            "consensus_tol": self.consensus_tol,
            "hold": self.hold,
            "control": self.control,
            "elapsed": self.elapsed,
        }

    @classmethod
    def from_dict(cls, data: dict) -> BatchResult:
        return cls(
            consensus_first=_opt(data["consensus_first"]),
            consensus_stays=_opt(data["consensus_stays"]),
            counts=_opt(data["counts"], np.int64),
            attack_masks=_opt(data["attack_masks"], bool),
            affected_fraction=_opt(data["affected_fraction"]),
            delta_star=_opt(data["delta_star"]),
            final_error=_opt(data["final_error"]),
            max_ratio=_opt(data["max_ratio"]),
            violations=_opt(data["violations"], np.int64),
            envelope=None if data.get("envelope") is None else Envelope.from_dict(data["envelope"]),
            trigger=trigger_from_dict(data["trigger"]),
            steps=int(data["steps"]),
            sampling_time=float(data["sampling_time"]),
            consensus_tol=float(data["consensus_tol"]),
            hold=data["hold"],
            control=data["control"],
            elapsed=float(data["elapsed"]),
        )

    def __eq__(self, other) -> bool:
        if not isinstance(other, BatchResult):
            return NotImplemented
        return _json_equal(self.to_dict(), other.to_dict())

    __hash__ = None  # type: ignore[assignment]


def _json_equal(a, b) -> bool:
    """Equality of JSON-like structures where ``nan == nan``."""
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_json_equal(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_json_equal(x, y) for x, y in zip(a, b, strict=True))
    return a == b


# ---------------------------------------------------------------------------- simulate_batch
def _batch_attack(attack, steps, T, scenarios, rng):
    """→ (masks (B, steps) or None, GainAttack or None, B or None)."""
    if attack is None:
        return None, None, None
    gain = GainAttack()
    if isinstance(attack, tuple):
        if len(attack) != 2 or not isinstance(attack[1], GainAttack):
            raise TypeError(
                "attack given as a tuple must be (budget, masks or sequences; GainAttack), "
                "i.e. two items"
            )
        attack, gain = attack
    if isinstance(attack, AttackBudget):
        if scenarios is None:
            raise ValueError("scenarios is required to draw random attack sequences from a budget")
        return random_attack_masks(attack, steps, scenarios, rng, sampling_time=T), gain, scenarios
    if (
        isinstance(attack, Sequence)
        and attack
        and all(isinstance(s, AttackSequence) for s in attack)
    ):
        bad = [
            k
            for k, s in enumerate(attack)
            if s.steps < steps or not math.isclose(s.sampling_time, T)
        ]
        if bad:
            raise ValueError(
                f"attack sequences {bad[:10]} cover fewer than steps={steps} steps "
                f"or have a sampling time != {T}"
            )
        masks = np.stack([s.mask[:steps] for s in attack])
    else:
        if isinstance(attack, (str, bytes)):
            raise TypeError(
                "attack must be an AttackBudget, a list of AttackSequence or a boolean mask array"
            )
        try:
            masks = np.asarray(attack)
        except (TypeError, ValueError):
            raise TypeError(
                "attack must be an AttackBudget, a list of AttackSequence or a boolean mask array"
            ) from None
        if masks.dtype != bool:
            raise TypeError(f"attack masks must be a boolean array, got dtype {masks.dtype}")
        if masks.ndim != 2 or masks.shape[1] != steps:
            raise ValueError(
                f"attack masks must have shape (scenarios, steps={steps}), got {masks.shape}"
            )
    if scenarios is not None and masks.shape[0] != scenarios:
        raise ValueError(f"scenarios={scenarios} but {masks.shape[0]} attack sequences were given")
    return np.ascontiguousarray(masks), gain, masks.shape[0]


def simulate_batch(
    topology: Topology,
    gains,
    *,
    trigger,
    attack=None,
    scenarios: int | None = None,
    steps: int = 500,
    initial_state=None,
    spacing: float = 20.0,
    switch=None,
    hold: str = "predictor",
    control: str = "every_step",
    envelope=None,
    consensus_tol: float = 1e-2,
    rtol: float = 1e-9,
    rng=None,
    model: PlatoonModel | None = None,
) -> BatchResult:
    """Run many scenarios at once with the step function of :func:`simulate`.

    Parameters
    ----------
    topology, gains, trigger, steps, spacing, switch, hold, control, model
        As in :func:`~platoon_design.simulation.simulate`.
    attack : AttackBudget, list of AttackSequence, bool array (B, steps), or (that, GainAttack)
        A budget draws ``scenarios`` random admissible masks with :func:`random_attack_masks`.
        ``None``: no attack.
    scenarios : int, optional
        Number of scenarios; needed when neither the attack nor the initial state fixes it.
    initial_state : array_like (N+1, 2) or (B, N+1, 2), optional
        Default: :func:`random_initial_state` per scenario (drawn with ``rng``).
    envelope : Envelope or triggering design, optional
        Certificate ``(P, α, γ)`` to compare ``V(t)`` against (see the module docstring).
    consensus_tol : float
        Tolerance of the consensus times.
    rtol : float
        Relative slack of the envelope check (rounding).
    rng : int or Generator, optional

    Returns
    -------
    BatchResult

    Raises
    ------
    TypeError, ValueError
        Bad input, as for :func:`~platoon_design.simulation.simulate`, plus: masks of the wrong
        shape or dtype, a batch size that nothing fixes or that two arguments fix differently,
        an envelope of the wrong size, an envelope together with a topology switch.

    Examples
    --------
    >>> from platoon_design import Topology, design_gains, AttackBudget
    >>> from platoon_design.simulation import PeriodicTrigger
    >>> topo = Topology.bidirectional(6)
    >>> gd = design_gains(topo, xi=0.98 ** 0.5)
    >>> res = simulate_batch(topo, gd, trigger=PeriodicTrigger(),
    ...                      attack=AttackBudget.paper_example1(), scenarios=50, steps=200,
    ...                      envelope=Envelope.from_gains(topo, gd), rng=0)
    >>> res.num_violating, bool(np.max(res.max_ratio) <= 1 + 1e-9)
    (0, True)
    """
    rng = _rng(rng)
    K, model = _gain(gains, model)
    steps = check_int("steps", steps, low=1)
    scenarios = check_int("scenarios", scenarios, low=1, allow_none=True)
    T = model.sampling_time
    tol = check_real("consensus_tol", consensus_tol, low=0.0, low_open=True)
    rtol = check_real("rtol", rtol, low=0.0)
    masks, gain_attack, b_att = _batch_attack(attack, steps, T, scenarios, rng)
    plan = _plan(topology, K, model, trigger, gain_attack, steps, spacing, switch, hold, control)
    n = plan.n
    B = scenarios if scenarios is not None else b_att
    if initial_state is None:
        if B is None:
            raise ValueError(
                "scenarios is required when neither attack nor initial_state fixes the batch size"
            )
        x0 = random_initial_state(n, rng, scenarios=B, spacing=plan.spacing)
    else:
        arr = np.asarray(initial_state)
        if B is None and arr.ndim == 3:
            B = arr.shape[0]
        if B is None:
            raise ValueError(
                "scenarios is required when neither attack nor initial_state fixes the batch size"
            )
        x0 = _initial(initial_state, n, scenarios=B)
    env = None if envelope is None else Envelope.from_design(envelope)
    if env is not None:
        env.check_run(plan, masks is not None and bool(plan.targets.any()) and bool(masks.any()))

    offsets = np.zeros((n, 2))
    offsets[:, 0] = -plan.spacing * np.arange(1, n + 1)
    delta0 = x0[:, 1:] - x0[:, :1] - offsets[None]
    topos, idx = plan.topology_schedule()
    Hs = [_h_operator(tp) for tp in topos]
    is_forced = np.zeros(steps, dtype=bool)
    is_forced[plan.forced_steps()] = True
    masks_T = None if masks is None or not plan.targets.any() else np.ascontiguousarray(masks.T)
    stops = stop_steps(masks_T) if masks_T is not None and plan.control == "held" else None
    tgt = plan.targets[:, None]

    E = np.empty((steps + 1, B))
    aff_any = np.empty((steps, B), dtype=bool)
    counts = np.zeros((n, B), dtype=np.int64)
    lag = np.zeros(B, dtype=np.int64)
    final = np.empty(B)
    max_ratio = violations = None
    if env is not None:
        P = env.P
        full_P = P.shape != (2, 2)
        max_ratio, violations = np.empty(B), np.zeros(B, dtype=np.int64)
        log_safe = math.log1p(-env.alpha)
        log_aff = math.inf if env.gamma is None else math.log1p(env.gamma)

    def lyap(st):
        if full_P:
            X = st.D.reshape(2 * n, -1)
            V = np.einsum("ab,ab->b", X, P @ X)
        else:
            p, v = st.Dp, st.Dv
            V = np.einsum("ib,ib->b", p, P[0, 0] * p + 2.0 * P[0, 1] * v)
            V += P[1, 1] * np.einsum("ib,ib->b", v, v)
        if env.mu_weight:
            V += env.mu_weight * st.mu.sum(axis=0)
        return V

    # scenarios are processed in cache-sized chunks (outer loop); every step of a chunk is
    # one vectorised call over all its vehicles and scenarios
    chunk = max(1, _BATCH_CHUNK // max(1, n // 6))
    t_start = time.perf_counter()
    for lo in range(0, B, chunk):
        sl = slice(lo, min(B, lo + chunk))
        st = _Stepper(plan, delta0[sl], x0[sl, 0, 1])
        mT = None if masks_T is None else np.ascontiguousarray(masks_T[:, sl])
        sT = None if stops is None else np.ascontiguousarray(stops[:, sl])
        cnt = counts[:, sl]
        if env is not None:
            # envelope tracked online in log form: log V(t) − log bound(t)
            with np.errstate(divide="ignore"):
                log_bound = np.log(lyap(st))
            worst = np.zeros(sl.stop - sl.start)
            viol = violations[sl]
        for t in range(steps):
            np.abs(st.Dv).max(axis=0, out=E[t, sl])
            att = None if mT is None else tgt & mT[t][None, :]
            S, aff = st.step(t, Hs[idx[t]], bool(is_forced[t]), att, None if sT is None else sT[t])
            if t:
                cnt += S
            a_t = aff.any(axis=0, out=aff_any[t, sl])
            if env is not None:
                log_bound += np.where(a_t, log_aff, log_safe)
                with np.errstate(divide="ignore", invalid="ignore"):
                    gap = np.log(lyap(st)) - log_bound
                gap = np.nan_to_num(gap, nan=-np.inf)  # V ≡ 0 when V(0) = 0
                np.maximum(worst, gap, out=worst)
                viol += gap > math.log1p(rtol)
        np.abs(st.Dv).max(axis=0, out=E[steps, sl])
        lag[sl] = st.lag
        final[sl] = np.maximum(np.abs(st.Dp).max(axis=0), np.abs(st.Dv).max(axis=0))
        if env is not None:
            max_ratio[sl] = np.exp(worst)

    elapsed = time.perf_counter() - t_start
    first, stays = consensus_times(E, tol, T)
    return BatchResult(
        consensus_first=first,
        consensus_stays=stays,
        counts=counts.T.copy(),
        attack_masks=masks,
        affected_fraction=aff_any.mean(axis=0),
        delta_star=lag * T,
        final_error=final,
        max_ratio=max_ratio,
        violations=violations,
        envelope=env,
        trigger=plan.trigger,
        steps=steps,
        sampling_time=T,
        consensus_tol=tol,
        hold=plan.hold,
        control=plan.control,
        elapsed=elapsed,
    )
