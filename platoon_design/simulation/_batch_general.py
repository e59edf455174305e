r""":func:`~platoon_design.simulation.simulate_batch` for a vehicle model other than the Euler
double integrator (the ZOH double integrator, the actuator-lag model, any ``from_matrices`` /
``from_continuous`` model).

The batched engine of :mod:`.batch` integrates the two arrays ``p``, ``v`` of the Euler
double integrator; for any other model each scenario is run by
:func:`~platoon_design.simulation.general.simulate_general` (the same closed loop (12), the
same trigger semantics and attack on the velocity gain ``K[0, 1]``), and the per-scenario
metrics of :class:`~platoon_design.simulation.batch.BatchResult` are computed from its
trajectories with numpy (vectorised over vehicles and steps; the loop runs over scenarios).
The envelope ``V(t) = δᵀPδ (+ w·Σμ_i)`` is checked along each run with ``P`` ``n×n`` (meaning
``I_N ⊗ P``) or ``nN×nN``, against ``V(0)∏(1 − α or 1 + γ)`` chosen by the platoon-level
affected mask, as in :mod:`.batch`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..attacks import AttackSequence
from ..errors import NotSupportedError

__all__: list[str] = []


def _initial_states(x0: np.ndarray, nx: int) -> np.ndarray:
    """``(B, N+1, 2)`` or ``(B, N+1, nx)`` initial states as ``(B, N+1, nx)`` (further states 0)."""
    if x0.shape[2] == nx:
        return x0
    out = np.zeros((*x0.shape[:2], nx))
    out[..., :2] = x0
    return out


def run_general_batch(
    plan, design, masks, gain_attack, x0, env, rtol, *, gaps: bool, vehicles=None
):
    """Every scenario through :func:`simulate_general`: ``(metrics dict, elapsed seconds)``
    (``vehicles``: per-vehicle models, passed on)."""
    from .general import simulate_general

    if plan.hold != "predictor" or plan.control != "every_step":
        raise NotSupportedError(
            f"hold={plan.hold!r}, control={plan.control!r}: simulate_batch runs a model other "
            "than the Euler double integrator with the general engine, which supports "
            "hold='predictor' and control='every_step' only"
        )
    n, steps, T = plan.n, plan.steps, plan.model.sampling_time
    nx = plan.model.n_states
    x0 = _initial_states(np.asarray(x0, dtype=float), nx)
    B = x0.shape[0]
    counts = np.zeros((B, n), dtype=np.int64)
    E = np.empty((steps + 1, B))
    aff_any = np.empty((steps, B), dtype=bool)
    lag = np.zeros(B)
    final = np.empty(B)
    min_gap = np.full(B, np.inf) if gaps else None
    max_ratio = None if env is None else np.empty(B)
    violations = None if env is None else np.zeros(B, dtype=np.int64)
    log_safe = None if env is None else math.log1p(-env.alpha)
    log_aff = None if env is None or env.gamma is None else math.log1p(env.gamma)
    t0 = time.perf_counter()
    for b in range(B):
        attack = None
        if masks is not None:
            attack = (AttackSequence.from_mask(masks[b], sampling_time=T), gain_attack)
        r = simulate_general(
            plan.topology, design, trigger=plan.trigger, attack=attack, steps=steps,
            initial_state=x0[b], spacing=plan.spacing, switch=plan.switches or None,
            leader=plan.leader, headway=plan.headway, feedforward=plan.feedforward,
            vehicles=vehicles,
        )  # fmt: skip
        d = r.tracking_errors  # (steps+1, N, nx)
        counts[b] = r.triggers[1:].sum(axis=0)
        E[:, b] = np.abs(d[:, :, 1]).max(axis=1)
        aff_any[:, b] = r.affected.any(axis=1)
        lag[b] = r.delta_star
        final[b] = np.abs(d[-1]).max()
        if min_gap is not None:
            p = d[:, :, 0]
            g = np.concatenate([-p[:, :1], p[:, :-1] - p[:, 1:]], axis=1) + plan.spacing
            min_gap[b] = g.min()
        if env is not None:
            max_ratio[b], violations[b] = _envelope_gap(
                env, d, r.mu, aff_any[:, b], log_safe, log_aff, rtol
            )
    elapsed = time.perf_counter() - t0
    return {
        "E": E,
        "aff_any": aff_any,
        "counts": counts,
        "lag": lag,
        "final": final,
        "min_gap": min_gap,
        "max_ratio": max_ratio,
        "violations": violations,
    }, elapsed


def _envelope_gap(env, d, mu, aff, log_safe, log_aff, rtol):
    """``(max_t V(t)/bound(t), steps with V > (1 + rtol)·bound)`` along one run."""
    steps1, n, nx = d.shape
    P = np.asarray(env.P, dtype=float)
    if P.shape == (nx, nx):
        V = np.einsum("tia,ab,tib->t", d, P, d)
    else:
        X = d.reshape(steps1, n * nx)
        V = np.einsum("ta,ab,tb->t", X, P, X)
    if env.mu_weight and mu is not None:
        V = V + env.mu_weight * np.asarray(mu, dtype=float).reshape(steps1, -1).sum(axis=1)
    la = math.inf if log_aff is None else log_aff
    factors = np.where(aff, la, log_safe)
    with np.errstate(divide="ignore", invalid="ignore"):
        log_bound = np.log(V[0]) + np.concatenate([[0.0], np.cumsum(factors)])
        gap = np.log(V) - log_bound
    gap = np.nan_to_num(gap, nan=-np.inf)  # V ≡ 0 when V(0) = 0
    worst = max(0.0, float(gap[1:].max())) if steps1 > 1 else 0.0
    return math.exp(worst), int(np.count_nonzero(gap[1:] > math.log1p(rtol)))


@dataclass(frozen=True)
class _GeneralRun:
    """The per-scenario metrics of :func:`run_general_batch`."""

    E: np.ndarray
    aff_any: np.ndarray
    counts: np.ndarray  # (B, N)
    lag: np.ndarray  # Δ* in seconds
    final: np.ndarray
    min_gap: np.ndarray | None
    max_ratio: np.ndarray | None
    violations: np.ndarray | None


def _general_gain(gains, model):
    """``(K, model, design)`` for a model other than the Euler double integrator: a
    :class:`GainDesign`, or a plain ``1×n`` gain with ``model`` (the general engine's input)."""
    from ..gains.synthesis import GainDesign
    from .general import _FixedGain

    if isinstance(gains, GainDesign):
        if model is not None and model != gains.model:
            raise ValueError(
                f"model {model} differs from the model the gains were designed for ({gains.model})"
            )
        return np.asarray(gains.K, dtype=float), gains.model, gains
    if isinstance(gains, (str, bytes)) or gains is None:
        raise TypeError(f"gains must be a GainDesign or a gain array, got {type(gains).__name__}")
    K = np.asarray(gains, dtype=float)
    nx = model.n_states
    if K.size != nx * model.n_inputs or not np.all(np.isfinite(K)):
        raise ValueError(
            f"gains must be a finite {model.n_inputs}x{nx} gain for this model, got shape {K.shape}"
        )
    K = K.reshape(model.n_inputs, nx)
    return K, model, _FixedGain(K, model)
