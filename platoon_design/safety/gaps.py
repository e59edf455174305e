r"""Certified minimum gaps under attack: a collision-free certificate from a trigger certificate.

Conventions
-----------
* Followers ``i = 1..N``, leader ``0``; tracking errors ``δ_i = x_i − x_0 − d_i`` with
  ``d_i = [−i·d, 0]`` (spacing ``d``), stacked ``δ = [δ_1; …; δ_N]`` (``2N``), as in
  :mod:`platoon_design.simulation.engine`. The **spacing error** of follower ``i`` is
  ``e_i = (p_{i−1} − p_i) − d = δ_{i−1,p} − δ_{i,p} = c_iᵀδ`` (``δ_0 = 0``), so the gap
  ``p_{i−1} − p_i = d + e_i`` (centre to centre, what :attr:`BatchResult.min_gap
  <platoon_design.simulation.BatchResult.min_gap>` records) and the **compression** is
  ``−e_i``.
* A certificate ``(P, α, γ)`` (one ``V = δᵀPδ`` for safe and attacked steps, ``P`` ``2N×2N``;
  a ``2×2`` ``P`` means ``I_N ⊗ P``) states ``V(t+1) ≤ (1 − α)V(t)`` on a safe step and
  ``V(t+1) ≤ (1 + γ)V(t)`` on an attacked step, for every trigger error the static rule
  admits, with the control recomputed every step (affected steps = attacked steps).

What is certified
-----------------
**Growth over the class.** Along any run ``V(t) ≤ V(0)·∏_{s<t} f_s`` with ``f_s = 1 + γ`` on
attacked and ``1 − α`` on safe steps; only the number ``m`` of attacked steps among the
``n = t`` steps matters. ``G(n)`` is the largest product over *any window of* ``n``
*consecutive steps* of an admissible schedule (the "worst window"):

* :class:`~platoon_design.attacks.DwellTime` ``D(a, g)`` (attacks of at most ``a`` steps,
  gaps of at least ``g``; the first attack may start at step 0): the most attacked steps in
  ``n = q(a + g) + r`` consecutive steps is ``m(n) = q·a + min(r, a)`` (attained), so
  ``G(n + a + g) = G(n)·(1 + γ)^a(1 − α)^g``; bounded iff ``(1 + γ)^a(1 − α)^g < 1``, and then
  ``sup_n G(n) = max(1, (1 + γ)^a)`` exactly.
* :class:`~platoon_design.attacks.AttackBudget` (Assumption 2 in steps, ``Δ* = 0``: at most
  ``ζ + τn`` attacked steps in any ``n`` consecutive steps, ``ζ = ζ₀/T``): ``m(n) =
  min(n, ⌊ζ + τn⌋)``; bounded iff ``τ ln(1 + γ) + (1 − τ) ln(1 − α) < 0``. Assumption 3
  (frequency) is ignored, which can only enlarge the bound.
* No attack (``attack_class=None``): ``G(n) = (1 − α)^n``.

Without a leader manoeuvre every reachable error lies in the ellipsoid
``{δ : δᵀPδ ≤ V̄}``, ``V̄ = V(0)·sup_n G(n)``, for every admissible schedule, every admissible
trigger error and every initial error with ``δ(0)ᵀPδ(0) ≤ V(0)``.

**Bounded leader acceleration** ``|a_0(t)| ≤ a_max`` (optional). The leader's input enters
the error system as ``δ(t+1) = F(δ(t), e(t)) − (1_N ⊗ B)a_0(t)``; since ``√V`` is a norm,
``√V(t+1) ≤ √f_t·√V(t) + w̄`` with ``w̄ = a_max·√((1⊗B)ᵀP(1⊗B))``. Unrolled, and with every
partial product a window, ``√V(t) ≤ √(sup G)·√V(0) + w̄·S`` with ``S = Σ_{n≥0} √G(n)``
(closed form for ``D(a, g)``; for a budget the exact sum to where the geometric tail bound
``exp((ζ(ln(1+γ) − ln(1−α)) + nκ)/2)`` is negligible, plus that tail). This assumes the
static rule is evaluated at every step before the control is computed, as
:func:`~platoon_design.simulate` does, so the certificate's inequality holds for the error
the rule admits at that step; the manoeuvre adds to ``δ`` only through ``B``. It is
conservative: the triangle inequality aligns every disturbance with the worst direction, and
``S`` takes the worst window for every lag, so it grows like ``1/(1 − √(per-period growth))``
when the class is barely covered (for the paper's co-design over D(12, 88) the bound is
thousands of times the compression a braking leader causes in simulation).

**Spacing errors.** On ``{δᵀPδ ≤ V̄}``, ``|e_i| ≤ √(V̄·c_iᵀP⁻¹c_i)`` (support function of
the ellipsoid, attained by ``δ = ±√V̄·P⁻¹c_i/√(c_iᵀP⁻¹c_i)``), for every ``i`` at once. The
certified minimum gap is ``d − max_i √(V̄ c_iᵀP⁻¹c_i)``; the verdict ``collision_free`` is
``min_gap > vehicle_length``.

:func:`worst_case_gaps` searches admissible attacks and initial states with
:func:`~platoon_design.simulate_batch` for the smallest gap actually reached, from above.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

import numpy as np

from .. import _serial
from .._checks import check_int, check_real, check_type
from ..attacks import AttackBudget, AttackSequence, DwellTime, GainAttack
from ..errors import InfeasibleDesignError, NotSupportedError, SerializationError
from ..model import PlatoonModel

__all__ = [
    "GapCertificate",
    "GapSearch",
    "certified_gaps",
    "growth_bounds",
    "spacing_rows",
    "window_growth",
    "worst_case_gaps",
]

#: Largest number of window lengths summed exactly for a budget class.
_MAX_WINDOWS = 20_000_000


# ---------------------------------------------------------------------------- the growth G(n)
def _log_rates(alpha: float, gamma: float | None) -> tuple[float, float]:
    return math.log1p(-alpha), (math.nan if gamma is None else math.log1p(gamma))


def _class_record(attack_class) -> dict | None:
    """The attack class as a plain record ``{"kind": ..., parameters}`` (JSON)."""
    if attack_class is None:
        return None
    if isinstance(attack_class, AttackSequence):
        attack_class = DwellTime.from_sequence(attack_class)
    if isinstance(attack_class, DwellTime):
        return {
            "kind": "dwell",
            "max_attack": attack_class.max_attack,
            "min_gap": attack_class.min_gap,
        }
    if isinstance(attack_class, AttackBudget):
        return {"kind": "budget", **attack_class.to_dict()}
    raise TypeError(
        "attack_class must be a DwellTime, an AttackSequence (its dwell class), an "
        f"AttackBudget or None, got {type(attack_class).__name__}"
    )


def _class_object(record: dict | None):
    if record is None:
        return None
    r = dict(record)
    kind = r.pop("kind", None)
    if kind == "dwell":
        return DwellTime(r["max_attack"], r["min_gap"])
    if kind == "budget":
        return AttackBudget.from_dict(r)
    raise SerializationError(f"GapCertificate: attack_class has an unknown kind {kind!r}")


def _not_covered(what: str, rate: float, details: dict) -> InfeasibleDesignError:
    return InfeasibleDesignError(
        f"attack class not covered by the certificate: {what} = {rate:.6g} >= 0 per period, "
        "so V is not bounded over the class and no gap is certified",
        condition="attack class not covered",
        details=details,
    )


def window_growth(
    n, alpha: float, gamma: float | None, attack_class: dict | None, sampling_time: float
) -> np.ndarray:
    """``ln G(n)`` for window lengths ``n`` (array): the most attacked steps ``m(n)`` the class
    admits in ``n`` consecutive steps, at ``ln(1 + γ)`` each, the rest at ``ln(1 − α)``."""
    lr, lb = _log_rates(alpha, gamma)
    n = np.asarray(n, dtype=float)
    if attack_class is None:
        return n * lr
    if attack_class["kind"] == "dwell":
        a, g = attack_class["max_attack"], attack_class["min_gap"]
        q, r = np.divmod(n, a + g)
        m = q * a + np.minimum(r, a)
    else:
        sb = AttackBudget.from_dict(
            {k: v for k, v in attack_class.items() if k != "kind"}
        ).per_step(sampling_time)
        m = np.minimum(n, np.floor(sb.zeta + sb.tau * n + 1e-9))
    if not lb > lr:  # attacked steps contract more: the worst window has none
        m = np.zeros_like(n)
    return m * lb + (n - m) * lr


def growth_bounds(
    alpha: float, gamma: float | None, attack_class: dict | None, sampling_time: float
) -> tuple[float, float]:
    """``(sup_n G(n), Σ_{n≥0} √G(n))`` for the class (module docstring).

    Raises
    ------
    InfeasibleDesignError
        ``condition="attack class not covered"``: the long-run growth over the class is
        ``≥ 1`` (no bound on ``V``).
    """
    lr, lb = _log_rates(alpha, gamma)
    if attack_class is None:
        return 1.0, 1.0 / -math.expm1(lr / 2)
    if gamma is None:
        raise ValueError(
            "attack_class: the certificate has no growth rate gamma (it was designed without "
            "an attack), so it covers no attack class; pass attack_class=None"
        )
    if attack_class["kind"] == "dwell":
        a, g = attack_class["max_attack"], attack_class["min_gap"]
        per = a * lb + g * lr
        if not per < 0:
            raise _not_covered(
                f"a·ln(1+γ) + g·ln(1−α) with (a, g) = ({a}, {g})",
                per,
                {"log_growth_per_period": per, "max_attack": a, "min_gap": g},
            )
        logs = window_growth(np.arange(a + g), alpha, gamma, attack_class, sampling_time)
        sup = float(np.exp(logs.max()))
        s = float(np.exp(logs / 2).sum() / -math.expm1(per / 2))
        return sup, s
    b = AttackBudget.from_dict({k: v for k, v in attack_class.items() if k != "kind"})
    sb = b.per_step(sampling_time)
    zeta, tau = sb.zeta, sb.tau
    kappa = tau * lb + (1 - tau) * lr
    if not kappa < 0:
        raise _not_covered(
            "τ·ln(1+γ) + (1−τ)·ln(1−α)", kappa, {"log_growth_per_step": kappa, "tau": tau}
        )
    excess = max(lb - lr, 0.0) * zeta  # log G(n) <= excess + n κ
    n_end = math.ceil((excess + 80.0) / -kappa) + 1
    if n_end > _MAX_WINDOWS:
        raise ValueError(
            f"attack_class: the certificate decays too slowly over this budget (κ = {kappa:.3g} "
            f"per step): {n_end} window lengths would be needed for the bound"
        )
    logs = window_growth(np.arange(n_end), alpha, gamma, attack_class, sampling_time)
    sup = float(np.exp(logs.max()))  # beyond n_end, G(n) <= e^{-80}
    tail = math.exp((excess + n_end * kappa) / 2) / -math.expm1(kappa / 2)
    return sup, float(np.exp(logs / 2).sum() + tail)


# ---------------------------------------------------------------------------- design → (P, α, γ)
@dataclass(frozen=True)
class _Source:
    kind: str
    P: np.ndarray
    alpha: float
    gamma: float | None
    model: PlatoonModel
    data: dict
    topology: object = None
    K: np.ndarray | None = None
    trigger: object = None
    attack: GainAttack | None = None


def _source(design, model: PlatoonModel | None) -> _Source:
    from ..codesign import CoDesign
    from ..simulation import StaticTrigger
    from ..triggering import TriggeringDesign
    from ..triggering.modal import ModalCertificate

    if isinstance(design, CoDesign):
        if design.scheme != "static" or design.dynamic is not None:
            raise NotSupportedError(
                "design: a CoDesign with the dynamic rule (V = ϑσ·δᵀPδ + Σμ_i); certified gaps "
                "are implemented for the static rule"
            )
        c = design.certificate
        ga = None if design.attacked_kv is None else GainAttack(attacked_kv=design.attacked_kv)
        return _Source(
            "CoDesign", np.asarray(c.P, float), float(c.alpha), c.gamma,
            design.model or PlatoonModel(), design.to_dict(), design.topology,
            np.asarray(design.K, float).reshape(1, 2), StaticTrigger(design.sigma), ga,
        )  # fmt: skip
    if isinstance(design, TriggeringDesign):
        if not design.sound or design.certificate != "lmi":
            raise NotSupportedError(
                "design: the paper-faithful figures (certificate='paper') are not a "
                "certificate; design with certificate='lmi'"
            )
        if design.scheme != "static":
            raise NotSupportedError(
                "design: the dynamic rule (V = δᵀPδ + Σμ_i); certified gaps are implemented for "
                "the static rule"
            )
        gd = design.gain_design
        n = gd.topology.n
        P = np.kron(np.eye(n), np.asarray(design.P, float))
        return _Source(
            "TriggeringDesign", P, float(design.alpha), design.gamma, gd.model,
            design.to_dict(), gd.topology, np.asarray(gd.K, float).reshape(1, 2),
            StaticTrigger(design.sigma), design.attack,
        )  # fmt: skip
    if isinstance(design, ModalCertificate):
        if design.P.shape == (0, 0):
            raise NotSupportedError(
                "design: a ModalCertificate without its full P (vehicle coordinates)"
            )
        ga = None if design.Kg is None else GainAttack(attacked_kv=float(design.Kg[0, 1]))
        return _Source(
            "ModalCertificate", np.asarray(design.P, float), float(design.alpha),
            design.gamma, model or PlatoonModel(), design.to_dict(), None,
            np.asarray(design.K, float).reshape(1, 2), StaticTrigger(design.sigma), ga,
        )  # fmt: skip
    raise TypeError(
        "design must be a CoDesign, a TriggeringDesign or a ModalCertificate, got "
        f"{type(design).__name__}"
    )


def _source_from_record(kind: str, data: dict):
    """Rebuild the source design (its own ``from_dict`` re-checks it)."""
    from ..codesign import CoDesign
    from ..triggering import TriggeringDesign
    from ..triggering.modal import ModalCertificate

    classes = {
        "CoDesign": CoDesign,
        "TriggeringDesign": TriggeringDesign,
        "ModalCertificate": ModalCertificate,
    }
    if kind not in classes:
        raise SerializationError(f"GapCertificate: unknown source {kind!r}")
    return classes[kind].from_dict(data)


# ---------------------------------------------------------------------------- geometry
def spacing_rows(n: int) -> np.ndarray:
    """``C`` (``N × 2N``) with ``e = Cδ``: row ``i`` is ``c_i``, ``e_i = δ_{i−1,p} − δ_{i,p}``."""
    C = np.zeros((n, 2 * n))
    idx = np.arange(n)
    C[idx, 2 * idx] = -1.0
    C[idx[1:], 2 * idx[:-1]] = 1.0
    return C


def _support(P: np.ndarray, n: int) -> np.ndarray:
    """``c_iᵀP⁻¹c_i`` for every follower (one Cholesky solve, no loop)."""
    C = spacing_rows(n)
    L = np.linalg.cholesky(P)
    Y = np.linalg.solve(L, C.T)  # L⁻¹Cᵀ: columns are L⁻¹c_i
    return np.einsum("ij,ij->j", Y, Y)


def _errors_of_states(states: np.ndarray, n: int, spacing: float) -> np.ndarray:
    """Absolute states ``(B, N+1, 2)`` → stacked errors ``δ`` ``(B, 2N)``."""
    off = np.zeros((n, 2))
    off[:, 0] = -spacing * np.arange(1, n + 1)
    return (states[:, 1:] - states[:, :1] - off[None]).reshape(states.shape[0], 2 * n)


def _initial_level(P, n, initial_states, initial_error_bound, spacing) -> tuple[float, str]:
    if (initial_states is None) == (initial_error_bound is None):
        raise ValueError("give exactly one of initial_states or initial_error_bound")
    if initial_states is not None:
        x = np.asarray(initial_states, dtype=float)
        if x.ndim == 2:
            x = x[None]
        if x.ndim != 3 or x.shape[1:] != (n + 1, 2) or x.shape[0] < 1:
            raise ValueError(
                f"initial_states must have shape ({n + 1}, 2) or (B, {n + 1}, 2), got "
                f"{np.shape(initial_states)}"
            )
        if not np.all(np.isfinite(x)):
            raise ValueError("initial_states must be finite")
        d = _errors_of_states(x, n, spacing)
        return float(np.einsum("bi,ij,bj->b", d, P, d).max()), f"{x.shape[0]} initial state(s)"
    if isinstance(initial_error_bound, numbers.Real) and not isinstance(initial_error_bound, bool):
        r = check_real("initial_error_bound", initial_error_bound, low=0.0)
        return r * r * float(np.linalg.eigvalsh(P)[-1]), f"||δ(0)||_2 <= {r:g}"
    try:
        b = np.asarray(initial_error_bound, dtype=float)
    except (TypeError, ValueError):
        b = np.full(3, np.nan)  # refused below, with the argument named
    if b.shape != (2,) or not np.all(np.isfinite(b)) or np.any(b < 0):
        raise ValueError(
            "initial_error_bound must be a number r >= 0 (||δ(0)||_2 <= r) or a pair "
            f"(p_max, v_max) >= 0 (|δ_ip| <= p_max, |δ_iv| <= v_max), got {initial_error_bound!r}"
        )
    box = np.tile(b, n)
    return float(box @ np.abs(P) @ box), f"|δ_ip(0)| <= {b[0]:g}, |δ_iv(0)| <= {b[1]:g}"


def _leader_bound(leader) -> float:
    from ..simulation import LeaderProfile

    if leader is None:
        return 0.0
    if isinstance(leader, LeaderProfile):
        kind = leader.kind
        if kind == "constant":
            return 0.0
        if kind == "braking":
            return float(leader.decel)
        if kind == "sinusoid":
            return abs(float(leader.amplitude))
        return float(np.abs(np.asarray(leader.accelerations, float)).max(initial=0.0))
    return check_real("leader", leader, low=0.0)


# ---------------------------------------------------------------------------- the certificate
def _evaluate(P, alpha, gamma, attack_class, T, V0, a_max, b_vec, spacing, length):
    """Every derived figure of a :class:`GapCertificate` (the construction and its re-check)."""
    n = P.shape[0] // 2
    sup, s = growth_bounds(alpha, gamma, attack_class, T)
    bb = np.kron(np.ones(n), b_vec)
    w = a_max * math.sqrt(max(float(bb @ P @ bb), 0.0))
    root = math.sqrt(V0 * sup) + w * s
    level = root * root
    bounds = np.sqrt(level * _support(P, n))
    min_gap = spacing - float(bounds.max())
    return sup, s, w, level, bounds, min_gap, bool(min_gap > length)


@dataclass(frozen=True, eq=False)
class GapCertificate(_serial.Record):
    """A certified bound on every spacing error and the certified minimum gap (module docstring).

    Re-checked with numpy on construction (``P`` symmetric positive definite, every derived
    figure recomputed from ``P, α, γ``, the class, ``V(0)`` and ``a_max``) and, on
    :meth:`from_dict`, also the source design through its own ``from_dict`` (the full
    certificate re-check of a ``CoDesign`` or ``TriggeringDesign``; the structure only of a
    bare ``ModalCertificate``, which carries no topology), whose ``P, α, γ`` must be the
    stored ones: a certificate
    whose re-check fails does not exist (:class:`~platoon_design.errors.InfeasibleDesignError`,
    ``condition="gap re-check"``; :class:`~platoon_design.errors.SerializationError` on load).

    Attributes
    ----------
    source : {"CoDesign", "TriggeringDesign", "ModalCertificate"}
        What ``(P, α, γ)`` were read from.
    attack_class : dict or None
        ``{"kind": "dwell", "max_attack", "min_gap"}`` or ``{"kind": "budget", ...}``.
    sampling_time : float
    P : ndarray (2N, 2N)
        ``V = δᵀPδ`` in vehicle coordinates.
    alpha, gamma : float
        Per-step decay (safe) and growth (attacked) of the one-step certificate.
    initial_level : float
        ``V(0)``: the certificate covers every initial error with ``δ(0)ᵀPδ(0) ≤ V(0)``.
    initial_set : str
        How ``V(0)`` was obtained.
    leader_bound : float
        ``a_max`` (m/s²), ``0``: constant-speed leader.
    input_vector : ndarray (2,)
        ``B`` of the vehicle model (the leader's input direction).
    growth : float
        ``sup_n G(n)``, the worst-window growth of ``V`` over the class.
    growth_sum : float
        ``Σ_n √G(n)`` (the leader term's gain).
    leader_term : float
        ``w̄ = a_max·√((1⊗B)ᵀP(1⊗B))``.
    level : float
        ``V̄``: every reachable ``δ`` has ``δᵀPδ ≤ V̄``.
    error_bounds : ndarray (N,)
        ``√(V̄ c_iᵀP⁻¹c_i)``: certified ``|e_i|`` (m), every step, every admissible attack.
    spacing, vehicle_length : float
        Desired gap ``d`` and the length the gap must exceed (m).
    min_gap : float
        ``d − max_i error_bounds_i`` (m).
    collision_free : bool
        ``min_gap > vehicle_length``.
    design : dict
        The source design as its ``to_dict`` wrote it.
    """

    source: str
    attack_class: dict | None
    sampling_time: float
    P: np.ndarray = field(repr=False)
    alpha: float
    gamma: float | None
    initial_level: float
    initial_set: str = field(repr=False)
    leader_bound: float
    input_vector: np.ndarray = field(repr=False)
    growth: float
    growth_sum: float = field(repr=False)
    leader_term: float = field(repr=False)
    level: float = field(repr=False)
    error_bounds: np.ndarray = field(repr=False)
    spacing: float
    vehicle_length: float
    min_gap: float
    collision_free: bool
    design: dict = field(repr=False, default_factory=dict)

    def __post_init__(self) -> None:
        self._recheck()

    @property
    def n(self) -> int:
        return self.P.shape[0] // 2

    @property
    def compression(self) -> float:
        """Certified largest compression ``max_i error_bounds_i`` (m)."""
        return float(np.max(self.error_bounds))

    def gaps(self) -> np.ndarray:
        """Certified smallest gap of every follower, ``d − error_bounds`` (m)."""
        return self.spacing - np.asarray(self.error_bounds)

    def __repr__(self) -> str:
        cls = self.attack_class
        what = "none" if cls is None else ", ".join(f"{k}={v}" for k, v in cls.items())
        return (
            f"GapCertificate(N={self.n}, source={self.source!r}, attack_class=({what}), "
            f"alpha={self.alpha:.6g}, gamma={self.gamma if self.gamma is None else f'{self.gamma:.6g}'}, "
            f"growth={self.growth:.6g}, leader_bound={self.leader_bound:g}, "
            f"compression={self.compression:.6g}, spacing={self.spacing:g}, "
            f"min_gap={self.min_gap:.6g}, collision_free={self.collision_free})"
        )

    def _fail(self, why: str):
        raise InfeasibleDesignError(
            f"GapCertificate: {why}; the certificate does not hold",
            condition="gap re-check",
            details={"why": why},
        )

    def _recheck(self) -> None:
        P = np.asarray(self.P, dtype=float)
        if P.ndim != 2 or P.shape[0] != P.shape[1] or P.shape[0] % 2 or not P.size:
            self._fail(f"P must be square of even size, got shape {P.shape}")
        if not np.all(np.isfinite(P)) or not np.allclose(
            P, P.T, rtol=0, atol=1e-12 * np.abs(P).max()
        ):
            self._fail("P is not finite and symmetric")
        if not np.linalg.eigvalsh(P)[0] > 0:
            self._fail("P is not positive definite")
        if not (0 < self.alpha < 1) or (self.gamma is not None and not self.gamma > -1):
            self._fail(f"rates out of range (alpha={self.alpha}, gamma={self.gamma})")
        for name in ("initial_level", "leader_bound", "spacing", "vehicle_length"):
            v = getattr(self, name)
            if not (isinstance(v, numbers.Real) and math.isfinite(v) and v >= 0):
                self._fail(f"{name} must be a finite number >= 0, got {v!r}")
        try:
            got = _evaluate(
                P, self.alpha, self.gamma, self.attack_class, self.sampling_time,
                self.initial_level, self.leader_bound, np.asarray(self.input_vector, float),
                self.spacing, self.vehicle_length,
            )  # fmt: skip
        except InfeasibleDesignError as exc:
            self._fail(str(exc))
        except (KeyError, TypeError, ValueError) as exc:
            self._fail(f"cannot recompute the bound ({exc})")
        sup, s, w, level, bounds, min_gap, free = got
        stored = (self.growth, self.growth_sum, self.leader_term, self.level, self.min_gap)
        for name, a, b in zip(
            ("growth", "growth_sum", "leader_term", "level", "min_gap"),
            stored,
            (sup, s, w, level, min_gap),
            strict=True,
        ):
            if not math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12):
                self._fail(f"{name} is {a!r}, the re-check gives {b!r}")
        eb = np.asarray(self.error_bounds, dtype=float)
        if eb.shape != bounds.shape or not np.allclose(eb, bounds, rtol=1e-9, atol=1e-12):
            self._fail("error_bounds differ from sqrt(level * c_i' P^-1 c_i)")
        if bool(self.collision_free) != free:
            self._fail(f"collision_free is {self.collision_free}, the re-check gives {free}")

    @classmethod
    def from_dict(cls, data: dict) -> GapCertificate:
        """Inverse of :meth:`to_dict`; everything is re-checked, never trusted.

        Raises
        ------
        SerializationError
            Bad data, a bound the re-check refutes, or a source design whose own re-check
            fails or whose ``P, α, γ`` differ from the stored ones.
        """
        try:
            out = _serial.from_dict(cls, data)
        except InfeasibleDesignError as exc:
            raise SerializationError(f"GapCertificate.from_dict: {exc}") from None
        try:
            src = _source(_source_from_record(out.source, out.design), None)
        except SerializationError:
            raise
        except (InfeasibleDesignError, TypeError, ValueError) as exc:
            raise SerializationError(
                f"GapCertificate.from_dict: the source design does not re-check ({exc})"
            ) from None
        same = (
            src.P.shape == out.P.shape
            and np.allclose(src.P, out.P, rtol=1e-12, atol=0)
            and math.isclose(src.alpha, out.alpha, rel_tol=1e-12)
            and (src.gamma is None) == (out.gamma is None)
            and (src.gamma is None or math.isclose(src.gamma, out.gamma, rel_tol=1e-12))
        )
        if not same:
            raise SerializationError(
                "GapCertificate.from_dict: P, alpha or gamma differ from the source design's"
            )
        return out

    def __eq__(self, other) -> bool:
        return isinstance(other, GapCertificate) and self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]


def certified_gaps(
    design,
    attack_class,
    *,
    initial_states=None,
    initial_error_bound=None,
    leader=None,
    spacing: float = 20.0,
    vehicle_length: float = 0.0,
    model: PlatoonModel | None = None,
) -> GapCertificate:
    r"""A certified bound on every spacing error over an attack class: the minimum gap.

    Parameters
    ----------
    design : CoDesign, TriggeringDesign or ModalCertificate
        A static-rule certificate ``(P, α, γ)`` (:func:`~platoon_design.codesign.co_design`,
        :func:`~platoon_design.triggering.design_triggering` with ``certificate="lmi"``, or a
        mode-dependent certificate).
    attack_class : DwellTime, AttackSequence, AttackBudget or None
        The admissible attacks (an :class:`AttackSequence` stands for its dwell class
        :meth:`DwellTime.from_sequence`); ``None``: no attack.
    initial_states : array_like (N+1, 2) or (B, N+1, 2), optional
        Absolute initial states (leader first), as for :func:`~platoon_design.simulate`;
        ``V(0)`` is the largest ``V`` among them, and the certificate covers every initial
        error of that level.
    initial_error_bound : float or (float, float), optional
        Instead of states: ``r`` (``‖δ(0)‖₂ ≤ r``, ``V(0) = r²λ_max(P)``) or
        ``(p_max, v_max)`` (``|δ_ip(0)| ≤ p_max``, ``|δ_iv(0)| ≤ v_max``,
        ``V(0) = bᵀ|P|b``, an upper bound).
    leader : float or LeaderProfile, optional
        Bound ``a_max`` on the leader's acceleration ``|a_0| ≤ a_max`` (a profile gives its
        largest ``|a_0|``); ``None``: constant-speed leader.
    spacing : float, default 20
        Desired gap ``d`` (m), constant distance.
    vehicle_length : float, default 0
        The gap (centre to centre) must stay above it for ``collision_free``.
    model : PlatoonModel, optional
        For a :class:`ModalCertificate` (the others carry theirs); default ``T = 0.2``.

    Returns
    -------
    GapCertificate

    Raises
    ------
    InfeasibleDesignError
        ``condition="attack class not covered"``: the long-run growth of ``V`` over the class
        is not below 1 (the details hold the per-period exponent).
    NotSupportedError
        The dynamic rule, or the paper-faithful figures (not a certificate).
    TypeError, ValueError
        Bad input (the message names the argument).

    Examples
    --------
    >>> from platoon_design import Topology, design_gains
    >>> from platoon_design.triggering import design_triggering
    >>> top = Topology.bidirectional(4)
    >>> td = design_triggering(design_gains(top, xi=0.98 ** 0.5), sigma=1e-6)
    >>> gc = certified_gaps(td, None, initial_error_bound=1.0)
    >>> gc.growth, bool(gc.compression > 1.0), gc.collision_free
    (1.0, True, True)
    """
    src = _source(design, model)
    spacing = check_real("spacing", spacing, low=0.0, low_open=True)
    vehicle_length = check_real("vehicle_length", vehicle_length, low=0.0)
    record = _class_record(attack_class)
    n = src.P.shape[0] // 2
    V0, how = _initial_level(src.P, n, initial_states, initial_error_bound, spacing)
    a_max = _leader_bound(leader)
    b_vec = np.asarray(src.model.B, dtype=float).reshape(-1)
    if b_vec.size != 2:
        raise NotSupportedError(
            f"design: certified gaps need a 2-state vehicle model, got {b_vec.size} states"
        )
    T = src.model.sampling_time
    sup, s, w, level, bounds, min_gap, free = _evaluate(
        src.P, src.alpha, src.gamma, record, T, V0, a_max, b_vec, spacing, vehicle_length
    )
    return GapCertificate(
        source=src.kind, attack_class=record, sampling_time=T, P=src.P, alpha=src.alpha,
        gamma=src.gamma, initial_level=V0, initial_set=how, leader_bound=a_max,
        input_vector=b_vec, growth=sup, growth_sum=s, leader_term=w, level=level,
        error_bounds=bounds, spacing=spacing, vehicle_length=vehicle_length,
        min_gap=min_gap, collision_free=free, design=src.data,
    )  # fmt: skip


# ---------------------------------------------------------------------------- the search
@dataclass(frozen=True, eq=False)
class GapSearch(_serial.Record):
    """The smallest gaps a worst-case search of admissible attacks reached in simulation.

    Attributes
    ----------
    scenarios : int
        Runs of :func:`~platoon_design.simulate_batch` (one schedule and one initial state
        each, every initial state at the certificate's level ``V(0)``).
    steps : int
    min_gap : float
        Smallest gap over every run, step and follower (m).
    compression : float
        ``spacing − min_gap`` (m).
    certified_compression : float
        The certificate's ``max_i error_bounds_i`` (m).
    ratio : float
        ``certified_compression / compression`` (``≥ 1`` unless the certificate is refuted).
    undercut : int
        Runs whose smallest gap is below the certified one (``1e-9`` relative slack).
    min_gaps : ndarray (scenarios,)
        Smallest gap of every run.
    worst_mask : ndarray of bool (steps,)
        The attack schedule of the worst run.
    worst_initial_state : ndarray (N+1, 2)
    kinds : dict
        Runs per kind of schedule (``"random"``, ``"front"``, ``"greedy"``, ``"periodic"``).
    """

    scenarios: int
    steps: int
    min_gap: float
    compression: float
    certified_compression: float
    ratio: float
    undercut: int
    min_gaps: np.ndarray = field(repr=False)
    worst_mask: np.ndarray = field(repr=False)
    worst_initial_state: np.ndarray = field(repr=False)
    kinds: dict = field(repr=False, default_factory=dict)


def _dwell_random(a: int, g: int, steps: int, count: int, rng) -> np.ndarray:
    """``count`` random admissible ``D(a, g)`` masks: lengths in 1..a, gaps g..2g+a, random
    first start in 0..g (vectorised over the masks, a loop over attacks only)."""
    masks = np.zeros((count, steps), dtype=bool)
    start = rng.integers(0, g + 1, size=count)
    t = np.arange(steps)
    while np.any(start < steps):
        length = rng.integers(1, a + 1, size=count)
        # full-length attacks are the dangerous ones: take them half of the time
        length = np.where(rng.random(count) < 0.5, a, length)
        masks |= (t[None] >= start[:, None]) & (t[None] < (start + length)[:, None])
        start = (
            start + length + g + rng.integers(0, g + a + 1, size=count) * (rng.random(count) < 0.5)
        )
    return masks


def _dwell_periodic(a: int, g: int, steps: int, shift: int) -> np.ndarray:
    t = np.arange(steps) - shift
    return (t >= 0) & (t % (a + g) < a)


def _loop_matrices(src: _Source, n: int):
    top = src.topology
    H = np.asarray(top.H, dtype=float)
    A, B = np.asarray(src.model.A, float), np.asarray(src.model.B, float)
    K = src.K
    Kg = K if src.attack is None else src.attack.attacked_gain(K)
    tmask = np.ones(n, bool) if src.attack is None else src.attack.target_mask(n)
    safe = np.kron(np.eye(n), A) - np.kron(H, B @ K)
    D = np.diag(tmask.astype(float))
    att = np.kron(np.eye(n), A) - np.kron(D @ H, B @ Kg) - np.kron((np.eye(n) - D) @ H, B @ K)
    return safe, att


def _greedy_dwell(safe, att, P, a, g, steps, d0) -> np.ndarray:
    """The schedule that, from ``d0``, attacks whenever allowed and it raises ``V`` more than a
    safe step would (the linear loop with broadcasts every step decides)."""
    mask = np.zeros(steps, dtype=bool)
    d, run, since = d0.copy(), 0, g  # run: current attack length; since: safe steps since
    for t in range(steps):
        can = (run > 0 and run < a) or (run == 0 and since >= g)
        ds, da = safe @ d, att @ d
        if can and da @ P @ da >= ds @ P @ ds:
            mask[t], d, run, since = True, da, run + 1, 0
        else:
            d, since = ds, since + 1
            run = 0
    return mask


def worst_case_gaps(
    certificate: GapCertificate,
    design,
    *,
    scenarios: int = 1000,
    steps: int | None = None,
    rng=0,
    topology=None,
    leader=None,
) -> GapSearch:
    r"""Search admissible attacks and initial states for the smallest gap, in simulation.

    Every run is one :func:`~platoon_design.simulate_batch` scenario with the design's own
    static rule and gain attack and ``control="every_step"``. Schedules of a dwell class
    ``D(a, g)``: random admissible ones, the periodic worst (``a`` on, ``g`` off) at every
    phase, attacks from step 0, and greedy ones (attack whenever allowed and it raises ``V``
    more than a safe step); of a budget: :func:`~platoon_design.simulation.random_attack_masks`
    (the first scenario of each draw attacks from step 0 as long as allowed). For each schedule
    the initial state is chosen on the certificate's initial ellipsoid ``{δᵀPδ = V(0)}`` to
    maximise the compression of the linear loop (broadcasts every step) at the step and follower
    where that schedule compresses most: ``δ(0) = −√V(0)·P⁻¹Φ_kᵀc_i/√(c_iᵀΦ_kP⁻¹Φ_kᵀc_i)``.
    The gaps themselves are measured by the simulator with the real trigger.

    Parameters
    ----------
    certificate : GapCertificate
    design : CoDesign, TriggeringDesign or ModalCertificate
        The design the certificate was built from (its loop is simulated).
    scenarios : int, default 1000
    steps : int, optional
        Horizon; default ``3(a + g)`` for a dwell class, 400 otherwise.
    rng : int or Generator
    topology : Topology, optional
        Needed for a :class:`ModalCertificate`.
    leader : LeaderProfile, optional
        A leader manoeuvre shared by every run (its ``|a_0|`` must not exceed the
        certificate's ``leader_bound``).

    Returns
    -------
    GapSearch
    """
    from ..simulation import LeaderProfile, random_attack_masks, simulate_batch

    check_type("certificate", certificate, GapCertificate)
    src = _source(design, None)
    if topology is not None:
        src = _Source(**{**src.__dict__, "topology": topology})
    if src.topology is None:
        raise ValueError("topology is required to simulate a ModalCertificate")
    if not np.allclose(src.P, certificate.P, rtol=1e-12, atol=0):
        raise ValueError("design: not the design the certificate was built from (P differs)")
    check_type("leader", leader, LeaderProfile, allow_none=True)
    if leader is not None and _leader_bound(leader) > certificate.leader_bound * (1 + 1e-12):
        raise ValueError(
            f"leader: |a_0| up to {_leader_bound(leader):g} exceeds the certificate's "
            f"leader_bound {certificate.leader_bound:g}"
        )
    scenarios = check_int("scenarios", scenarios, low=1)
    gen = np.random.default_rng(rng)
    n, cls = certificate.n, certificate.attack_class
    dwell = cls is not None and cls["kind"] == "dwell"
    if steps is None:
        steps = 3 * (cls["max_attack"] + cls["min_gap"]) if dwell else 400
    steps = check_int("steps", steps, low=1)
    safe, att = _loop_matrices(src, n)
    P, V0 = certificate.P, certificate.initial_level
    kinds: dict = {}
    if cls is None:
        masks = np.zeros((scenarios, steps), dtype=bool)
        kinds["none"] = scenarios
    elif dwell:
        a, g = cls["max_attack"], cls["min_gap"]
        periodic = [_dwell_periodic(a, g, steps, s) for s in range(min(a + g, scenarios // 4))]
        front = [_dwell_periodic(a, g + k, steps, 0) for k in range(min(20, scenarios // 20))]
        # greedy from the directions that maximise each follower's compression at t = 0
        Pinv_c = np.linalg.solve(P, spacing_rows(n).T)
        greedy = [_greedy_dwell(safe, att, P, a, g, steps, -Pinv_c[:, i]) for i in range(n)] + [
            _greedy_dwell(safe, att, P, a, g, steps, Pinv_c[:, i]) for i in range(n)
        ]
        rest = max(0, scenarios - len(periodic) - len(front) - len(greedy))
        parts = [np.array(x, dtype=bool).reshape(-1, steps) for x in (periodic, front, greedy)]
        parts.append(_dwell_random(a, g, steps, rest, gen))
        masks = np.concatenate(parts)[:scenarios]
        kinds = {"periodic": len(periodic), "front": len(front), "greedy": len(greedy),
                 "random": rest}  # fmt: skip
    else:
        budget = _class_object(cls)
        masks = random_attack_masks(budget, steps, scenarios, gen, sampling_time=src.model.T)
        L = budget.per_step(src.model.T).max_length
        masks[0] = False
        masks[0, :L] = True
        kinds = {"random": scenarios - 1, "front": 1}
    _check_admissible(masks, cls, src.model.T)
    x0 = _worst_initial_states(masks, safe, att, P, V0, n, certificate.spacing)
    res = simulate_batch(
        src.topology, src.K, trigger=src.trigger,
        attack=(masks, src.attack if src.attack is not None else GainAttack()),
        initial_state=x0, steps=steps, spacing=certificate.spacing, model=src.model,
        leader=leader, gaps=True,
    )  # fmt: skip
    gaps = np.asarray(res.min_gap, dtype=float)
    k = int(np.argmin(gaps))
    comp = certificate.spacing - float(gaps[k])
    tol = 1e-9 * max(1.0, abs(certificate.min_gap))
    return GapSearch(
        scenarios=int(masks.shape[0]), steps=steps, min_gap=float(gaps[k]), compression=comp,
        certified_compression=certificate.compression,
        ratio=certificate.compression / comp if comp > 0 else math.inf,
        undercut=int(np.count_nonzero(gaps < certificate.min_gap - tol)), min_gaps=gaps,
        worst_mask=masks[k].copy(), worst_initial_state=x0[k].copy(), kinds=kinds,
    )  # fmt: skip


def _check_admissible(masks, cls, T) -> None:
    """Every searched schedule belongs to the class (a search outside it proves nothing)."""
    from ..simulation import masks_satisfy

    if cls is None:
        ok = not masks.any()
    elif cls["kind"] == "dwell":
        c = DwellTime(cls["max_attack"], cls["min_gap"])
        ok = all(c.contains(AttackSequence.from_mask(m, sampling_time=T)) for m in masks)
    else:
        ok = bool(masks_satisfy(masks, _class_object(cls), T).all())
    if not ok:
        raise RuntimeError("worst_case_gaps built a schedule outside the attack class (a bug)")


def _worst_initial_states(masks, safe, att, P, V0, n, spacing) -> np.ndarray:
    """Per schedule, the initial state on ``{δᵀPδ = V0}`` that maximises the linear loop's
    largest compression ``−c_iᵀΦ_kδ(0)`` over steps ``k`` and followers ``i`` (vectorised over
    schedules in chunks of at most 2·10⁶ matrix entries; a loop over steps)."""
    S = masks.shape[0]
    chunk = max(1, 2_000_000 // (2 * n) ** 2)
    d0 = np.concatenate(
        [_worst_errors(masks[lo : lo + chunk], safe, att, P, V0, n) for lo in range(0, S, chunk)]
    )
    x0 = np.zeros((S, n + 1, 2))
    x0[:, 0] = [0.0, 12.0]
    x0[:, 1:] = d0.reshape(S, n, 2) + x0[:, :1]
    x0[:, 1:, 0] -= spacing * np.arange(1, n + 1)
    return x0


def _worst_errors(masks, safe, att, P, V0, n) -> np.ndarray:
    """The stacked ``δ(0)`` ``(S, 2N)`` of :func:`_worst_initial_states` for one chunk."""
    S, steps = masks.shape
    C = spacing_rows(n)
    Linv = np.linalg.inv(np.linalg.cholesky(P))
    Phi = np.broadcast_to(np.eye(2 * n), (S, 2 * n, 2 * n)).copy()
    best = np.zeros((S,))
    best_row = np.broadcast_to(C[0], (S, 2 * n)).copy()
    for t in range(steps + 1):
        R = C[None] @ Phi  # (S, N, 2N): rows c_iᵀΦ_k
        Y = Linv[None] @ np.swapaxes(R, 1, 2)  # (S, 2N, N): L⁻¹Φ_kᵀc_i
        val = np.einsum("sji,sji->si", Y, Y)
        i = val.argmax(axis=1)
        v = val[np.arange(S), i]
        up = v > best
        best[up] = v[up]
        best_row[up] = R[up, i[up], :]
        if t == steps:
            break
        Phi = np.where(masks[:, t, None, None], att[None], safe[None]) @ Phi
    return -np.sqrt(V0) * np.linalg.solve(P, best_row.T).T / np.sqrt(best)[:, None]
