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

**Spacing errors: the level bound.** On ``{δᵀPδ ≤ V̄}``, ``|e_i| ≤ √(V̄·c_iᵀP⁻¹c_i)``
(support function of the ellipsoid, attained by ``δ = ±√V̄·P⁻¹c_i/√(c_iᵀP⁻¹c_i)``), for every
``i`` at once. It is loose by up to ``√(sup G)``: ``V`` may grow by ``sup G`` over the class,
but the spacing errors of a well-damped loop need not.

**The window bound** (:mod:`platoon_design.safety._gap_windows`, for a dwell class, an
average budget (windows enumerated) or no attack, when the design carries its loop): every spacing error at ``t < K`` is unrolled
exactly from ``δ(0)`` over every admissible prefix, and at ``t ≥ K`` from ``δ(t − K)`` in the
level set over every admissible window of ``K`` steps; the trigger errors (``‖e‖ ≤ κ‖δ‖`` by
the static rule) and the leader's input enter as Cauchy–Schwarz terms. Each certified
``|e_i|`` is the smaller of the two bounds (times ``1 + 10⁻⁹``, a rounding allowance: the
window bound can be attained, at ``t = 0``). ``tests/safety/test_gaps.py`` and
``test_gaps_sumo.py`` measure both against 1000 searched attacks on the paper's scenario
co-designs. The bound reads only the design's own loop matrices (``A``, ``B`` of the model it
carries), so it is the same proof for model (1) and for the ZOH double integrator SUMO's
vehicles follow (``test_gap_windows.py`` checks it by brute force on both;
``test_gaps_zoh.py`` confirms a ZOH co-design's certified gap in SUMO). With a leader manoeuvre the windows of the last ``K`` steps still start from the
level set, whose leader term sums the one-step rates over every window length, so that case
stays conservative: a ``K``-step contraction of ``V`` would need the loop's contraction over
``K`` steps plus the trigger-error term (in ``P``'s geometry) below 1, which the paper's
co-design does not reach for ``K ≤ 64``.

The certified minimum gap is ``d − max_i |e_i|``; the verdict ``collision_free`` is
``min_gap > vehicle_length``.

:func:`~platoon_design.safety.gap_search.worst_case_gaps` (its own module: a search in
simulation, not a certificate) looks for the smallest gap actually reached, from above.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

import numpy as np

from .. import _serial
from .._checks import check_real
from ..errors import InfeasibleDesignError, NotSupportedError, SerializationError
from ..model import PlatoonModel
from ._gap_source import _class_record, _Source, _source, _source_from_record
from ._gap_windows import (
    budget_masks,
    choose_window,
    enumerated_window_bounds,
    spacing_rows,
    trigger_gain,
    window_bounds,
)
from .growth import growth_bounds

__all__ = [
    "GapCertificate",
    "certified_gaps",
    "spacing_rows",
]

#: Relative allowance for floating-point rounding added to every certified ``|e_i|``: the
#: window bound is attained (at ``t = 0`` for the paper's co-design), so without it a bound
#: evaluated in floating point may sit an ulp below the gap a simulation computes.
_ROUNDING = 1e-9


# ---------------------------------------------------------------------------- geometry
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
def _evaluate(P, alpha, gamma, attack_class, T, V0, a_max, b_vec, spacing, length, loop):
    """Every derived figure of a :class:`GapCertificate` (the construction and its re-check).

    ``loop`` is ``(window, safe, attacked, state_matrix, trigger_gain)`` (``window = 0``: the
    level bound only)."""
    n = P.shape[0] // 2
    sup, s = growth_bounds(alpha, gamma, attack_class, T)
    bb = np.kron(np.ones(n), b_vec)
    w = a_max * math.sqrt(max(float(bb @ P @ bb), 0.0))
    root = math.sqrt(V0 * sup) + w * s
    level = root * root
    level_bounds = np.sqrt(level * _support(P, n))
    K, safe, att, drift, kappa = loop
    if K > 0:
        R = math.sqrt(level / float(np.linalg.eigvalsh(P)[0]))
        if attack_class is not None and attack_class["kind"] == "budget":
            masks = budget_masks(attack_class, T, K)
            wb = enumerated_window_bounds(
                P, safe, att, drift, b_vec, kappa, R, V0, level, a_max, masks
            )
        else:
            a = 0 if attack_class is None else int(attack_class["max_attack"])
            wb = window_bounds(P, safe, att, drift, b_vec, kappa, R, V0, level, a_max, a, K)
        bounds = np.minimum(level_bounds, wb) * (1 + _ROUNDING)
    else:
        wb = np.zeros(0)
        bounds = level_bounds * (1 + _ROUNDING)
    min_gap = spacing - float(bounds.max())
    return sup, s, w, level, level_bounds, wb, bounds, min_gap, bool(min_gap > length)


def _loop_of(src: _Source, attack_class: dict | None, n: int):
    """``(window, safe, attacked, state_matrix, κ)`` of a source design (``window = 0`` when the
    window bound does not apply: no topology, a budget class, ``√σ‖H‖ ≥ 1``)."""
    empty = (0, np.zeros((0, 0)), np.zeros((0, 0)), np.zeros((0, 0)), 0.0)
    if src.topology is None or src.trigger is None:
        return empty
    H = np.asarray(src.topology.H, dtype=float)
    kappa = trigger_gain(float(np.max(src.trigger.sigma)), H)
    K = choose_window(attack_class, n)
    if K == 0 or not math.isfinite(kappa):
        return empty
    A = np.asarray(src.model.A, dtype=float)
    B = np.asarray(src.model.B, dtype=float)
    K_ = src.K
    Kg = K_ if src.attack is None else src.attack.attacked_gain(K_)
    tmask = np.ones(n, bool) if src.attack is None else src.attack.target_mask(n)
    D = np.diag(tmask.astype(float))
    safe = np.kron(np.eye(n), A) - np.kron(H, B @ K_)
    att = np.kron(np.eye(n), A) - np.kron(D @ H, B @ Kg) - np.kron((np.eye(n) - D) @ H, B @ K_)
    return K, safe, att, A, kappa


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
    level_bounds : ndarray (N,)
        ``√(V̄ c_iᵀP⁻¹c_i)``: the level bound on ``|e_i|`` (m).
    window_bounds : ndarray (N,) or (0,)
        The window bound on ``|e_i|`` (m) (:mod:`platoon_design.safety._gap_windows`);
        empty when it does not apply (``window = 0``).
    error_bounds : ndarray (N,)
        ``min(level_bounds, window_bounds)·(1 + 10⁻⁹)`` (a rounding allowance): certified
        ``|e_i|`` (m), every step, every admissible attack.
    window : int
        ``K``, the length of the windows of the window bound (``0``: not used).
    loop_safe, loop_attacked : ndarray (2N, 2N)
        The closed loop on safe and attacked steps (broadcast every step) the window bound
        unrolls; ``(0, 0)`` without a window bound.
    state_matrix : ndarray (2, 2)
        ``A`` of the vehicle model (``(0, 0)`` without a window bound).
    trigger_gain : float
        ``κ``: the static rule keeps ``‖e‖ ≤ κ‖δ‖``.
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
    level_bounds: np.ndarray = field(repr=False)
    window_bounds: np.ndarray = field(repr=False)
    error_bounds: np.ndarray = field(repr=False)
    window: int = field(repr=False)
    loop_safe: np.ndarray = field(repr=False)
    loop_attacked: np.ndarray = field(repr=False)
    state_matrix: np.ndarray = field(repr=False)
    trigger_gain: float = field(repr=False)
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
        loop = self._loop()
        try:
            got = _evaluate(
                P, self.alpha, self.gamma, self.attack_class, self.sampling_time,
                self.initial_level, self.leader_bound, np.asarray(self.input_vector, float),
                self.spacing, self.vehicle_length, loop,
            )  # fmt: skip
        except InfeasibleDesignError as exc:
            self._fail(str(exc))
        except (KeyError, TypeError, ValueError, np.linalg.LinAlgError) as exc:
            self._fail(f"cannot recompute the bound ({exc})")
        sup, s, w, level, level_bounds, wb, bounds, min_gap, free = got
        for name, mine, ref in (
            ("level_bounds", self.level_bounds, level_bounds),
            ("window_bounds", self.window_bounds, wb),
        ):
            mine = np.asarray(mine, dtype=float)
            if mine.shape != ref.shape or not np.allclose(mine, ref, rtol=1e-9, atol=1e-12):
                self._fail(f"{name} differ from their re-computation")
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
            self._fail("error_bounds differ from min(level bound, window bound)")
        if bool(self.collision_free) != free:
            self._fail(f"collision_free is {self.collision_free}, the re-check gives {free}")

    def _loop(self):
        """The stored loop of the window bound, checked for shape and range."""
        K = self.window
        if not isinstance(K, numbers.Integral) or isinstance(K, bool) or K < 0:
            self._fail(f"window must be an integer >= 0, got {K!r}")
        n = self.n
        if K == 0:
            return 0, None, None, None, 0.0
        if K != choose_window(self.attack_class, n):
            self._fail(
                f"window is {K}, the class and N admit {choose_window(self.attack_class, n)} "
                "(a longer window may hold two attacks the bound does not enumerate)"
            )
        safe, att, drift = (
            np.asarray(x, dtype=float)
            for x in (self.loop_safe, self.loop_attacked, self.state_matrix)
        )
        if safe.shape != (2 * n, 2 * n) or att.shape != (2 * n, 2 * n) or drift.shape != (2, 2):
            self._fail("loop_safe, loop_attacked or state_matrix have the wrong shape")
        kappa = self.trigger_gain
        if not (isinstance(kappa, numbers.Real) and math.isfinite(kappa) and kappa >= 0):
            self._fail(f"trigger_gain must be a finite number >= 0, got {kappa!r}")
        if not (np.all(np.isfinite(safe)) and np.all(np.isfinite(att))):
            self._fail("the stored loop is not finite")
        return K, safe, att, drift, float(kappa)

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
        if out.window:
            K, safe, att, drift, kappa = _loop_of(src, out.attack_class, out.n)
            loop_same = (
                K == out.window
                and np.allclose(safe, out.loop_safe, rtol=1e-12, atol=1e-15)
                and np.allclose(att, out.loop_attacked, rtol=1e-12, atol=1e-15)
                and np.allclose(drift, out.state_matrix, rtol=1e-12, atol=0)
                and math.isclose(kappa, out.trigger_gain, rel_tol=1e-12)
            )
            if not loop_same:
                raise SerializationError(
                    "GapCertificate.from_dict: the stored loop (window bound) differs from the "
                    "source design's"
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
    topology=None,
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
    topology : Topology, optional
        For a :class:`ModalCertificate` (which carries no topology): its loop, for the
        window bound; without it only the level bound is given.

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
    if topology is not None:
        from ..topology import Topology

        if not isinstance(topology, Topology):
            raise TypeError(f"topology must be a Topology, got {type(topology).__name__}")
        if topology.n != src.P.shape[0] // 2:
            raise ValueError(
                f"topology has {topology.n} followers, the design {src.P.shape[0] // 2}"
            )
        src = _Source(**{**src.__dict__, "topology": topology})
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
    loop = _loop_of(src, record, n)
    sup, s, w, level, level_bounds, wb, bounds, min_gap, free = _evaluate(
        src.P, src.alpha, src.gamma, record, T, V0, a_max, b_vec, spacing, vehicle_length, loop
    )
    return GapCertificate(
        source=src.kind, attack_class=record, sampling_time=T, P=src.P, alpha=src.alpha,
        gamma=src.gamma, initial_level=V0, initial_set=how, leader_bound=a_max,
        input_vector=b_vec, growth=sup, growth_sum=s, leader_term=w, level=level,
        level_bounds=level_bounds, window_bounds=wb, error_bounds=bounds, window=loop[0],
        loop_safe=loop[1], loop_attacked=loop[2], state_matrix=loop[3],
        trigger_gain=loop[4], spacing=spacing, vehicle_length=vehicle_length,
        min_gap=min_gap, collision_free=free, design=src.data,
    )  # fmt: skip
