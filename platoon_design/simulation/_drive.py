r"""The per-step driver of the simulator's step (private).

:class:`_Drive` supplies what step ``t`` of :class:`~._stepper._Stepper` takes from the plan and
the attack (the ``H`` in force, forced broadcasts, attacked followers, stop steps);
:class:`StepRun` runs one scenario step by step and records it: the per-step API used by
:func:`~platoon_design.simulation.simulate`,
:func:`~platoon_design.simulation.general.simulate_general` and the SUMO bridge. The batch
loop (:mod:`.batch`) drives :class:`~._stepper._Stepper` over many scenarios with
:class:`_Drive`.
"""

from __future__ import annotations

import numpy as np

from ._plan import _Plan
from ._stepper import _h_operator, _Stepper
from .masks import stop_steps


class _Drive:
    """What step ``t`` of the step function takes from the plan and the attack: the ``H`` in
    force, whether every vehicle broadcasts (forced), the attacked followers ``(N, B)`` and,
    for ``control="held"``, the steps at which the latched attack intervals stop.

    ``masks_T`` and ``stops_T`` are ``(steps, B)`` (one column per scenario) or ``None``.
    """

    def __init__(self, plan: _Plan, masks_T: np.ndarray | None, stops_T: np.ndarray | None):
        topos, idx = plan.topology_schedule()
        Hs = [_h_operator(tp) for tp in topos]
        self._H = [Hs[k] for k in idx.tolist()]  # per step, as the forced flags
        self._forced = plan.forced_mask().tolist()
        self._tgt = plan.targets[:, None]
        self._masks, self._stops = masks_T, stops_T
        # one scenario: the attacked followers of every step, (steps, N, 1), made once
        one = masks_T is not None and masks_T.shape[1] == 1
        self._attacked = masks_T[:, None, :] & self._tgt[None] if one else None

    def step(self, st, t: int):
        """Step ``t`` of ``st`` (a :class:`_Stepper` or an object with its ``step``); returns
        the broadcast mask ``S`` and the affected mask, ``(N, B)``."""
        if self._masks is None:
            att = None
        elif self._attacked is not None:
            att = self._attacked[t]
        else:
            att = self._tgt & self._masks[t][None, :]
        stop = None if self._stops is None else self._stops[t]
        return st.step(t, self._H[t], self._forced[t], att, stop)


class StepRun:
    """One scenario of a plan, a step at a time: the per-step API of the engine.

    :meth:`step` runs step ``t`` of :func:`~platoon_design.simulation.simulate` (its Notes)
    and records the broadcasts, the affected mask and ``μ``; :meth:`run` runs every step and
    records ``δ``. A loop that drives a plant instead of the model (the SUMO bridge) calls
    :meth:`step`, commands :attr:`u` and hands the plant's state back with
    :meth:`replace_state`.

    Parameters
    ----------
    plan : _Plan
        The validated inputs (:mod:`._plan`).
    stepper : _Stepper or object
        The step function's state for one scenario: a :class:`_Stepper` (see
        :meth:`double_integrator`) or an object with its ``step(t, H, forced, attacked,
        stop_t) -> (S, affected)`` (arrays ``(N, 1)``), ``dynamic``, ``mu`` ``(N, 1)`` and
        ``write_state(out)``.
    att_mask : ndarray of bool, shape (steps,), optional
        When the attack is active.

    Attributes
    ----------
    triggers, affected : ndarray of bool, shape (steps, N)
        Broadcasts and affected followers of the steps run so far.
    mu : ndarray, shape (steps+1, N), or None
        ``μ`` of the dynamic rule (``None`` for the other rules).
    """

    def __init__(self, plan: _Plan, stepper, att_mask: np.ndarray | None):
        n, steps = plan.n, plan.steps
        masks = None if att_mask is None else att_mask[:, None]
        held = masks is not None and plan.control == "held"
        self.plan, self.stepper = plan, stepper
        self._drive = _Drive(plan, masks, stop_steps(masks) if held else None)
        self.triggers = np.empty((steps, n), dtype=bool)
        self.affected = np.empty((steps, n), dtype=bool)
        self.mu = None
        if stepper.dynamic:
            self.mu = np.empty((steps + 1, n))
            self.mu[0] = stepper.mu[:, 0]

    @classmethod
    def double_integrator(cls, plan: _Plan, delta0: np.ndarray, v0: float, att_mask) -> StepRun:
        """The run of the engine's own step (:class:`_Stepper`) from ``δ(0)`` ``(N, 2)`` and the
        leader's velocity ``v0``."""
        return cls(plan, _Stepper(plan, delta0[None], np.array([v0])), att_mask)

    @property
    def u(self) -> np.ndarray:
        """The inputs ``u_i`` in force after the last step, ``(N,)``."""
        return self.stepper.U[:, 0]

    @property
    def lag(self) -> int:
        """Δ* in steps so far (``control="held"``; 0 otherwise)."""
        return int(self.stepper.lag[0])

    def step(self, t: int) -> None:
        """Run step ``t`` and record its broadcasts, affected mask and ``μ(t+1)``."""
        S, aff = self._drive.step(self.stepper, t)
        self.triggers[t] = S[:, 0]
        self.affected[t] = aff[:, 0]
        if self.mu is not None:
            self.mu[t + 1] = self.stepper.mu[:, 0]

    def run(self, delta0: np.ndarray) -> np.ndarray:
        """Run every step from ``δ(0)``; returns ``δ`` ``(steps+1, N, n)``."""
        delta = np.empty((self.plan.steps + 1, *delta0.shape))
        delta[0] = delta0
        step, write_state = self.step, self.stepper.write_state
        for t in range(self.plan.steps):
            step(t)
            write_state(delta[t + 1])
        return delta

    def replace_state(self, delta: np.ndarray, v0=None) -> None:
        """Replace the propagated ``δ`` ``(N, 2)`` by a plant's: the estimates ``δ̂ = δ + e``
        stay those of the hold, so ``e`` absorbs the difference. ``v0``: the plant's leader
        speed (used by the time headway and the zoh hold), when given; a stepper with its own
        ``replace_state`` (the general model's) gets the leader's whole state instead."""
        st = self.stepper
        if hasattr(st, "replace_state"):  # a stepper with its own state layout
            st.replace_state(delta, v0)
            return
        if v0 is not None:
            st.v0[:] = v0
            st.Tv0 = st.T * st.v0
        st.Ep[:, 0] += st.Dp[:, 0] - delta[:, 0]
        st.Ev[:, 0] += st.Dv[:, 0] - delta[:, 1]
        st.Dp[:, 0] = delta[:, 0]
        st.Dv[:, 0] = delta[:, 1]
