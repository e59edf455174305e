r"""Certified envelopes of ``V(t)``: the per-step bound a batch is checked against.

Conventions
-----------
* A certificate ``(P, α, γ)`` states ``V(t+1) ≤ (1 − α)V(t)`` on a safe step and
  ``V(t+1) ≤ (1 + γ)V(t)`` on an affected step, with ``V = δᵀPδ (+ Σμ_i for the dynamic rule)``
  (``P`` 2×2 meaning ``I ⊗ P``, or 2N×2N). Along a run the certified envelope is
  ``V(0) ∏_{s<t} (1 − α or 1 + γ)``, the factor chosen by the *platoon-level affected mask*
  (some follower uses the attacked gain at ``s``).
* Trigger certificates (``platoon_design.triggering.design_triggering``, or
  :meth:`Envelope.from_gains` for broadcasts every step) are statements about the closed loop
  (12) with their own rule and attack; an envelope that names them (``trigger``,
  ``gain_attack``) refuses any other rule, attack, ``control="held"`` or a topology switch
  (:meth:`Envelope.check_run`). A bare ``Envelope(P, α, γ)`` is checked along the affected
  mask whatever the run.
"""

from __future__ import annotations

import math
from dataclasses import KW_ONLY, dataclass, field

import numpy as np

from .. import _serial, lmi
from .._checks import as_array, check_real, check_type
from ..attacks import GainAttack
from ..gains.synthesis import GainDesign
from ..topology import Topology
from .lti import closed_loop_matrix
from .triggers import (
    DynamicTrigger,
    PeriodicTrigger,
    StaticTrigger,
    trigger_from_dict,
    trigger_of_design,
)

__all__ = ["Envelope"]


def _read_trigger(data):
    """A trigger rule (or ``None``) from its JSON data."""
    return None if data is None else trigger_from_dict(data)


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
class Envelope(_serial.Record):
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

    _codec_read = _serial.codec(decode={"trigger": _read_trigger})

    def __post_init__(self) -> None:
        P = as_array("P", self.P, symmetric=True)
        if P.ndim != 2 or P.shape[0] != P.shape[1]:
            raise ValueError(f"P must be n×n or nN×nN (n states per vehicle), got shape {P.shape}")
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
        (the convexity lemma of :mod:`platoon_design.gains.synthesis` makes the two ends enough).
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

    def check_run(self, plan, attacked_any: bool) -> None:
        """Raise :class:`ValueError` when this envelope does not apply to the simulated run."""
        n, k = plan.n, plan.model.n_states
        if self.P.shape not in ((k, k), (k * n, k * n)):
            raise ValueError(
                f"envelope.P must be {k}×{k} or {k * n}×{k * n} for N={n}, got {self.P.shape}"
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
                kv = float(self.gain_attack.attacked_gain(plan.K[:, :2])[0, 1])
                kv_run = float(plan.gain_attack.attacked_gain(plan.K[:, :2])[0, 1])
                same = math.isclose(kv, kv_run, rel_tol=1e-12) and np.array_equal(
                    self.gain_attack.target_mask(n), plan.targets
                )
                if not same:
                    raise ValueError(
                        f"the envelope's growth is certified for {self.gain_attack}, but the batch "
                        f"simulates {plan.gain_attack}"
                    )


class _EnvelopeCheck:
    """``V(t)`` against the envelope along a chunk, tracked online in log form:
    ``log V(t) − log bound(t)``; ``max_ratio`` and ``violations`` per scenario."""

    def __init__(self, env: Envelope, n: int, B: int, rtol: float):
        self.env, self.n, self.rtol = env, n, rtol
        self.P = env.P
        self.full_P = self.P.shape != (2, 2)
        self.max_ratio, self.violations = np.empty(B), np.zeros(B, dtype=np.int64)
        self.log_safe = math.log1p(-env.alpha)
        self.log_aff = math.inf if env.gamma is None else math.log1p(env.gamma)

    def lyap(self, st) -> np.ndarray:
        P = self.P
        if self.full_P:
            X = st.D.reshape(2 * self.n, -1)
            V = np.einsum("ab,ab->b", X, P @ X)
        else:
            p, v = st.Dp, st.Dv
            V = np.einsum("ib,ib->b", p, P[0, 0] * p + 2.0 * P[0, 1] * v)
            V += P[1, 1] * np.einsum("ib,ib->b", v, v)
        if self.env.mu_weight:
            V += self.env.mu_weight * st.mu.sum(axis=0)
        return V

    def start(self, st, sl: slice) -> None:
        with np.errstate(divide="ignore"):
            self.log_bound = np.log(self.lyap(st))
        self.worst = np.zeros(sl.stop - sl.start)
        self.viol = self.violations[sl]
        self.sl = sl

    def step(self, st, a_t: np.ndarray) -> None:
        self.log_bound += np.where(a_t, self.log_aff, self.log_safe)
        with np.errstate(divide="ignore", invalid="ignore"):
            gap = np.log(self.lyap(st)) - self.log_bound
        gap = np.nan_to_num(gap, nan=-np.inf)  # V ≡ 0 when V(0) = 0
        np.maximum(self.worst, gap, out=self.worst)
        self.viol += gap > math.log1p(self.rtol)

    def finish(self) -> None:
        self.max_ratio[self.sl] = np.exp(self.worst)
