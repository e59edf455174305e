r"""Simulation of a general vehicle model (any sampled ``(A, B)``), static or periodic rule.

The engine of :mod:`.engine` is written for the two-state double integrator (one array per
component ``p``, ``v``). This module runs the same closed loop for any :class:`PlatoonModel`
(the ZOH double integrator, the actuator-lag model, ...) with the same conventions:

* error coordinates ``δ_i = x_i − x_0 − d_i`` (exact when ``A e_1 = e_1``,
  :attr:`PlatoonModel.offsets_invariant`), predictor hold ``δ̂_i(t+1) = A δ̂_i(t)`` between
  broadcasts, ``e = δ̂ − δ``, ``q̂ = −(H ⊗ I) δ̂``, ``u_i = K q̂_i`` recomputed every step;
* the static rule ``‖e_i‖² ≥ σ‖q̂_i‖²`` decided consistently: violators broadcast, the others
  re-evaluate with the estimates now in force, until no new violator (at most ``N`` rounds);
  every vehicle broadcasts at ``t = 0``.

Not supported here yet (typed :class:`~platoon_design.errors.NotSupportedError` from
:func:`simulate_general`): attacks, topology switches, the dynamic rule, ``hold="zoh"`` and
``control="held"`` — their engine code is specific to the two-state model.
"""

from __future__ import annotations

import numpy as np

from .._checks import as_array, check_int
from ..errors import NotSupportedError
from ..topology import Topology
from .triggers import PeriodicTrigger, StaticTrigger

__all__ = ["simulate_general"]


def _not_supported(what: str) -> NotSupportedError:
    return NotSupportedError(
        f"{what} is not supported yet for a vehicle model other than the paper's Euler double "
        "integrator: the engine's code for it is written for the two states (p, v)"
    )


def simulate_general(
    topology: Topology,
    gains,
    *,
    trigger,
    steps: int = 500,
    initial_state=None,
    spacing: float = 20.0,
):
    """Simulate a platoon of general LTI vehicles under a static or periodic rule.

    Parameters
    ----------
    topology : Topology
        Undirected or directed.
    gains : GainDesign
        A design for the model (its ``model`` fixes ``A``, ``B``; ``K`` is ``m×n``).
    trigger : StaticTrigger or PeriodicTrigger
        The broadcast rule (a scalar ``σ`` or one per follower).
    steps : int, default 500
        Number of steps.
    initial_state : array_like, shape (N+1, n) or (N+1, 2)
        Absolute states, leader first; with two columns the further states start at 0.
    spacing : float, default 20
        Desired spacing ``d`` (m).

    Returns
    -------
    SimulationResult
        ``tracking_errors`` and ``states`` have ``n`` state columns.

    Examples
    --------
    >>> from platoon_design import PlatoonModel, Topology, design_gains
    >>> m = PlatoonModel.actuator_lag(0.2, tau=0.5)
    >>> t = Topology.predecessor_following(3)
    >>> x0 = [[0, 20], [-21, 20], [-39, 21], [-60, 19]]
    >>> r = simulate_general(t, design_gains(t, m), trigger=StaticTrigger(1e-4), steps=300,
    ...                      initial_state=x0)
    >>> r.tracking_errors.shape, bool(abs(r.tracking_errors[-1]).max() < 1e-3)
    ((301, 3, 3), True)
    """
    from ..synthesis import GainDesign
    from .result import SimulationResult

    if not isinstance(gains, GainDesign):
        raise TypeError(
            "gains must be a GainDesign for a general vehicle model (it fixes A and B), got "
            f"{type(gains).__name__}"
        )
    if not isinstance(topology, Topology):
        raise TypeError(f"topology must be a Topology, got {type(topology).__name__}")
    model = gains.model
    n, nx = topology.n, model.n_states
    if topology.n != gains.topology.n:
        raise ValueError(
            f"topology has {topology.n} followers but the gains were designed for "
            f"{gains.topology.n}"
        )
    if not model.offsets_invariant:
        raise NotSupportedError(
            "simulation in error coordinates needs A e_1 = e_1 (the position integrates, "
            "nothing feeds back on it), so that the spacing offsets pass through the dynamics"
        )
    steps = check_int("steps", steps, low=1)
    if isinstance(trigger, PeriodicTrigger):
        sigma = np.zeros(n)
        periodic = True
    elif isinstance(trigger, StaticTrigger):
        sigma = np.broadcast_to(np.asarray(trigger.sigma, dtype=float), (n,)).copy()
        periodic = False
    else:
        raise _not_supported(f"trigger {type(trigger).__name__}")
    if initial_state is None:
        raise ValueError(f"initial_state is required: shape ({n + 1}, {nx}) or ({n + 1}, 2)")
    x0 = as_array("initial_state", initial_state)
    if x0.shape == (n + 1, 2) and nx > 2:
        x0 = np.hstack([x0, np.zeros((n + 1, nx - 2))])
    if x0.shape != (n + 1, nx):
        raise ValueError(
            f"initial_state must have shape ({n + 1}, {nx}) or ({n + 1}, 2), got {x0.shape}"
        )
    A, B, K = model.A, model.B, np.asarray(gains.K, dtype=float)
    H = topology.H if n <= 400 else topology.H_sparse
    offsets = np.zeros((n, nx))
    offsets[:, 0] = -float(spacing) * np.arange(1, n + 1)
    d = x0[1:] - x0[0] - offsets  # (N, n)
    dh = d.copy()
    delta = np.empty((steps + 1, n, nx))
    delta[0] = d
    triggers = np.zeros((steps, n), dtype=bool)
    for t in range(steps):
        if t == 0 or periodic:
            S = np.ones(n, dtype=bool)
            dh = d.copy()
        else:
            S = np.zeros(n, dtype=bool)
            for _ in range(n):  # consistent decision: at most N rounds
                q = -(H @ dh)
                e = dh - d
                viol = ~S & (np.sum(e * e, axis=1) >= sigma * np.sum(q * q, axis=1))
                if not viol.any():
                    break
                S |= viol
                dh[viol] = d[viol]
        triggers[t] = S
        u = (-(H @ dh)) @ K.T  # u_i = K q̂_i, shape (N, m)
        d = d @ A.T + u @ B.T
        dh = dh @ A.T
        delta[t + 1] = d
    x_lead = np.empty((steps + 1, nx))
    x_lead[0] = x0[0]
    for t in range(steps):
        x_lead[t + 1] = A @ x_lead[t]
    states = np.empty((steps + 1, n + 1, nx))
    states[:, 0] = x_lead
    states[:, 1:] = delta + x_lead[:, None, :] + offsets[None]
    return SimulationResult(
        states=states,
        tracking_errors=delta,
        triggers=triggers,
        mu=None,
        attack_mask=np.zeros(steps, dtype=bool),
        attacked=np.zeros((steps, n), dtype=bool),
        affected=np.zeros((steps, n), dtype=bool),
        delta_star=0.0,
        forced_steps=(0,),
        topology=topology,
        switches=(),
        K=K.copy(),
        kv_attacked=float(K[0, 1]),
        trigger=trigger,
        sequence=None,
        gain_attack=None,
        steps=steps,
        sampling_time=model.sampling_time,
        spacing=float(spacing),
        hold="predictor",
        control="every_step",
    )


def _from_simulate(
    topology,
    gains,
    *,
    trigger,
    attack,
    steps,
    initial_state,
    spacing,
    switch,
    hold,
    control,
    rng,
    model,
):
    """:func:`~platoon_design.simulation.simulate` for a model other than the paper's: the
    options this module supports go to :func:`simulate_general`, the others raise."""
    from ..synthesis import GainDesign

    if not isinstance(gains, GainDesign):
        raise NotSupportedError(
            "simulate with a plain gain array supports the paper's model only; for the model "
            f"{model!r} pass the GainDesign (it fixes A and B)"
        )
    if model is not None and model != gains.model:
        raise ValueError(
            f"model {model} differs from the model the gains were designed for ({gains.model})"
        )
    for name, value, default in (
        ("attack", attack, None),
        ("switch", switch, None),
        ("hold", hold, "predictor"),
        ("control", control, "every_step"),
    ):
        if value is not default and value != default:
            raise _not_supported(f"simulate(..., {name}={value!r})")
    if hasattr(trigger, "scheme") and hasattr(trigger, "gain_design"):
        raise _not_supported("a TriggeringDesign as trigger")
    _ = rng  # used by the engine only to draw attacks, which are not supported here
    return simulate_general(
        topology, gains, trigger=trigger, steps=steps, initial_state=initial_state, spacing=spacing
    )
