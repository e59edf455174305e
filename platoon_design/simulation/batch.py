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
* **Other vehicle models** (ZOH, actuator lag, ``from_matrices`` / ``from_continuous``): the
  batched engine is written for the two arrays ``p``, ``v``; each scenario runs through
  :func:`~platoon_design.simulation.general.simulate_general` (same closed loop, rule and
  attack on ``K[0, 1]``; ``hold="predictor"``, ``control="every_step"``) and the metrics and
  the envelope (``P`` ``n×n`` or ``nN×nN``) are computed from its trajectories
  (:mod:`._batch_general`): a Python loop over scenarios, none over vehicles.
"""

from __future__ import annotations

import math
import numbers
import time
from collections.abc import Sequence

import numpy as np

from .. import _deprecation
from .._checks import check_int, check_real
from ..attacks import AttackBudget, AttackSequence, GainAttack
from ..errors import NotSupportedError
from ..model import PlatoonModel
from ._batch_general import _general_gain, _GeneralRun, run_general_batch
from ._batch_result import BatchResult
from ._drive import _Drive
from ._plan import (
    _gain,
    _plan,
    _rng,
    batch_bytes,
    check_design_size,
    check_memory,
    split_design,
)
from ._stepper import _Stepper
from .envelope import Envelope, _EnvelopeCheck
from .initial import _initial, random_initial_state
from .masks import masks_satisfy, masks_tightest, random_attack_masks, stop_steps
from .result import consensus_times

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


@_deprecation.accepts_legacy(_deprecation.topology_keyword_rewrite("simulate_batch"))
def simulate_batch(
    design,
    gains=None,
    *,
    trigger=None,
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
    leader=None,
    headway: float = 0.0,
    feedforward: str = "none",
    gaps: bool = False,
    vehicles=None,
) -> BatchResult:
    """Run many scenarios at once with the step function of :func:`simulate`.

    Parameters
    ----------
    design, gains, trigger, steps, spacing, switch, hold, control, model
        As in :func:`~platoon_design.simulation.simulate`.
    attack : AttackBudget, list of AttackSequence, bool array (B, steps), or (that, GainAttack)
        A budget draws ``scenarios`` random admissible masks with :func:`random_attack_masks`.
        ``None``: no attack.
    scenarios : int, optional
        Number of scenarios; needed when neither the attack nor the initial state fixes it.
    initial_state : array_like (N+1, 2) or (B, N+1, 2), optional
        Default: :func:`random_initial_state` per scenario (drawn with ``rng``). For an
        ``n``-state model also ``(N+1, n)`` or ``(B, N+1, n)``; two columns leave the further
        states at 0.
    envelope : Envelope or triggering design, optional
        Certificate ``(P, α, γ)`` to compare ``V(t)`` against (see the module docstring).
    consensus_tol : float
        Tolerance of the consensus times.
    rtol : float
        Relative slack of the envelope check (rounding).
    rng : int or Generator, optional
    leader, headway, feedforward
        The leader's manoeuvre (shared by the scenarios, each from its own initial speed),
        the time headway and the feed-forward, as in
        :func:`~platoon_design.simulation.simulate`; no envelope with them (the certificates
        are for a constant-speed leader and constant distance).
    gaps : bool, default False
        Record the smallest gap per scenario (:attr:`BatchResult.min_gap`); always recorded
        with a leader manoeuvre, a headway or a feed-forward.
    vehicles : Fleet, optional
        Per-vehicle models, leader first, as in :func:`~platoon_design.simulation.simulate`
        (each scenario through the general engine); ``model`` is then not given.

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
    >>> res = simulate_batch(gd, trigger=PeriodicTrigger(),
    ...                      attack=AttackBudget.paper_example1(), scenarios=50, steps=200,
    ...                      envelope=Envelope.from_gains(topo, gd), rng=0)
    >>> res.num_violating, bool(np.max(res.max_ratio) <= 1 + 1e-9)
    (0, True)
    """
    from .._support import require_supported  # issue 14: typed error for other models

    topology, gains, model, trigger = split_design(design, gains, model, trigger, "simulate_batch")
    require_supported("simulate_batch", model=getattr(gains, "model", model))
    rng = _rng(rng)
    design = None  # another model than the Euler one: the general engine per scenario
    if vehicles is not None:  # per-vehicle models (issue 21.5): the general engine too
        from .general import check_fleet

        if model is not None:
            raise ValueError("give either model or vehicles (the fleet fixes every model)")
        K, model, design = _general_gain(gains, getattr(gains, "model", vehicles.leader))
        check_fleet(vehicles, model, topology.n)
    elif not getattr(getattr(gains, "model", model), "is_paper_model", True):
        K, model, design = _general_gain(gains, model)
    else:
        K, model = _gain(gains, model)
    check_design_size(gains, topology)
    steps = check_int("steps", steps, low=1)
    scenarios = check_int("scenarios", scenarios, low=1, allow_none=True)
    T = model.sampling_time
    tol = check_real("consensus_tol", consensus_tol, low=0.0, low_open=True)
    rtol = check_real("rtol", rtol, low=0.0)
    if scenarios is not None:
        _check_batch_memory(topology.n, steps, scenarios)
    masks, gain_attack, b_att = _batch_attack(attack, steps, T, scenarios, rng)
    plan = _plan(
        topology, K, model, trigger, gain_attack, steps, spacing, switch, hold, control,
        leader=leader, headway=headway, feedforward=feedforward,
    )  # fmt: skip
    if not isinstance(gaps, (bool, np.bool_)):
        raise TypeError(f"gaps must be a bool, got {type(gaps).__name__}")
    if envelope is not None and not plan.standard:
        raise NotSupportedError(
            "envelope: the certificates bound V for a constant-speed leader, constant distance "
            "and no feed-forward; drop the envelope, or leader/headway/feedforward"
        )
    B = scenarios if scenarios is not None else b_att
    if B is not None and scenarios is None:
        _check_batch_memory(plan.n, steps, B)
    nx = 2 if design is None else model.n_states
    x0 = _batch_initial(initial_state, B, plan.n, rng, plan.spacing, nx)
    env = _envelope_of(envelope)
    if env is not None:
        env.check_run(plan, masks is not None and bool(plan.targets.any()) and bool(masks.any()))
    if design is not None:
        m, elapsed = run_general_batch(
            plan, design, masks, gain_attack, x0, env, rtol,
            gaps=bool(gaps) or not plan.standard, vehicles=vehicles,
        )  # fmt: skip
        run = _GeneralRun(**m)
    else:
        run = _BatchLoop(plan, masks, x0, env, rtol, gaps=bool(gaps) or not plan.standard)
        t_start = time.perf_counter()
        run.run()
        elapsed = time.perf_counter() - t_start
    first, stays = consensus_times(run.E, tol, T)
    return BatchResult(
        consensus_first=first,
        consensus_stays=stays,
        counts=run.counts if design is not None else run.counts.T.copy(),
        attack_masks=masks,
        affected_fraction=run.aff_any.mean(axis=0),
        delta_star=run.lag * T if design is None else run.lag,
        final_error=run.final,
        max_ratio=run.max_ratio
        if design is not None
        else (None if run.check is None else run.check.max_ratio),
        violations=run.violations
        if design is not None
        else (None if run.check is None else run.check.violations),
        envelope=env,
        trigger=plan.trigger,
        steps=steps,
        sampling_time=T,
        consensus_tol=tol,
        hold=plan.hold,
        control=plan.control,
        elapsed=elapsed,
        min_gap=run.min_gap,
        leader=plan.leader,
        headway=plan.headway,
        feedforward=plan.feedforward,
    )


def _check_batch_memory(n: int, steps: int, B: int) -> None:
    chunk = max(1, _BATCH_CHUNK // max(1, n // 6))
    check_memory(
        f"scenarios={B} × steps={steps} (N={n})",
        batch_bytes(n, steps, B, min(B, chunk)),
        "the attack masks, traces and states of the batch",
    )


def _envelope_of(envelope) -> Envelope | None:
    """``envelope`` of :func:`simulate_batch` as an :class:`Envelope` (argument named)."""
    if envelope is None or isinstance(envelope, Envelope):
        return envelope
    if isinstance(envelope, (str, bytes, numbers.Number)) or getattr(envelope, "P", None) is None:
        raise TypeError(
            "envelope must be an Envelope or a triggering design (with a certificate P and a "
            f"decay rate alpha); {type(envelope).__name__} has no certificate matrix P"
        )
    return Envelope.from_design(envelope)


def _batch_initial(
    initial_state, B: int | None, n: int, rng, spacing: float, nx: int = 2
) -> np.ndarray:
    """Initial states ``(B, N+1, 2)`` (or ``(B, N+1, nx)`` given for an ``nx``-state model):
    given, or random (the batch size must be fixed)."""
    need = "scenarios is required when neither attack nor initial_state fixes the batch size"
    if initial_state is None:
        if B is None:
            raise ValueError(need)
        return random_initial_state(n, rng, scenarios=B, spacing=spacing)
    arr = np.asarray(initial_state)
    if B is None and arr.ndim == 3:
        B = arr.shape[0]
    if B is None:
        raise ValueError(need)
    if nx != 2 and arr.ndim in (2, 3) and arr.shape[-1] == nx:
        x = np.asarray(arr, dtype=float)
        x = np.broadcast_to(x, (B, *x.shape)) if x.ndim == 2 else x
        if x.shape != (B, n + 1, nx) or not np.all(np.isfinite(x)):
            raise ValueError(
                f"initial_state must be finite with shape ({n + 1}, {nx}) or ({B}, {n + 1}, "
                f"{nx}), got {arr.shape}"
            )
        return np.array(x)
    return _initial(initial_state, n, scenarios=B)


class _BatchLoop:
    """The batch run: scenarios in cache-sized chunks (outer loop); every step of a chunk is
    one vectorised call over all its vehicles and scenarios. Fills the per-scenario traces
    ``E`` (consensus index), ``aff_any``, ``counts``, ``lag``, ``final`` and the envelope
    check."""

    def __init__(
        self, plan, masks, x0: np.ndarray, env: Envelope | None, rtol: float, *, gaps=False
    ):
        n, steps, B = plan.n, plan.steps, x0.shape[0]
        self.min_gap = np.full(B, np.inf) if gaps else None
        self.plan, self.x0 = plan, x0
        self.delta0 = x0[:, 1:] - x0[:, :1] - plan.offsets()[None]
        targeted = masks is not None and plan.targets.any()
        self.masks_T = np.ascontiguousarray(masks.T) if targeted else None
        held = self.masks_T is not None and plan.control == "held"
        self.stops = stop_steps(self.masks_T) if held else None
        self.E = np.empty((steps + 1, B))
        self.aff_any = np.empty((steps, B), dtype=bool)
        self.counts = np.zeros((n, B), dtype=np.int64)
        self.lag = np.zeros(B, dtype=np.int64)
        self.final = np.empty(B)
        self.check = None if env is None else _EnvelopeCheck(env, n, B, rtol)

    def run(self) -> None:
        B, n = self.x0.shape[0], self.plan.n
        from . import _kernel

        if self.check is None and self.min_gap is None and _kernel.enabled(n):  # fused kernel
            _kernel.run_batch(
                self.plan, self.masks_T, self.stops, self.delta0, self.x0[:, 0, 1], self
            )
            return
        chunk = max(1, _BATCH_CHUNK // max(1, n // 6))
        for lo in range(0, B, chunk):
            self._chunk(slice(lo, min(B, lo + chunk)))

    def _chunk(self, sl: slice) -> None:
        steps, E, check = self.plan.steps, self.E, self.check
        st = _Stepper(self.plan, self.delta0[sl], self.x0[sl, 0, 1])
        mT = None if self.masks_T is None else np.ascontiguousarray(self.masks_T[:, sl])
        sT = None if self.stops is None else np.ascontiguousarray(self.stops[:, sl])
        drive = _Drive(self.plan, mT, sT)
        cnt = self.counts[:, sl]
        if check is not None:
            check.start(st, sl)
        gap = None if self.min_gap is None else _GapTracker(self.plan.spacing, st, self.min_gap, sl)
        for t in range(steps):
            np.abs(st.Dv).max(axis=0, out=E[t, sl])
            if gap is not None:
                gap.update()
            S, aff = drive.step(st, t)
            if t:
                cnt += S
            a_t = aff.any(axis=0, out=self.aff_any[t, sl])
            if check is not None:
                check.step(st, a_t)
        np.abs(st.Dv).max(axis=0, out=E[steps, sl])
        if gap is not None:
            gap.update()
        self.lag[sl] = st.lag
        self.final[sl] = np.maximum(np.abs(st.Dp).max(axis=0), np.abs(st.Dv).max(axis=0))
        if check is not None:
            check.finish()


class _GapTracker:
    """The running minimum of the gaps ``p_{i−1} − p_i = δ_{i−1,p} − δ_{i,p} + d`` (``δ_0 = 0``)
    of a chunk, into ``out[sl]``: one vectorised pass over ``(N, B)`` per step."""

    def __init__(self, spacing: float, st, out: np.ndarray, sl: slice):
        self.d, self.st, self.out, self.sl = spacing, st, out, sl
        self._g = np.empty_like(st.Dp)

    def update(self) -> None:
        Dp, g = self.st.Dp, self._g
        np.negative(Dp[0], out=g[0])
        np.subtract(Dp[:-1], Dp[1:], out=g[1:])
        low = g.min(axis=0) + self.d
        np.minimum(self.out[self.sl], low, out=self.out[self.sl])
