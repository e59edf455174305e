"""Validated inputs of a simulation (private): the plan shared by single runs and batches.

Every argument of :func:`~platoon_design.simulation.simulate` and
:func:`~platoon_design.simulation.simulate_batch` except the initial state and the attack
masks is checked here once, with the argument named in the error, and frozen into a
:class:`_Plan`; the plan also answers what every run derives from it (offsets, forced steps,
the attacked followers, the result fields that do not depend on the trajectories).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .._checks import (
    as_array,
    check_choice,
    check_int,
    check_real,
    check_rng,
    check_same_gain,
    check_type,
)
from .._choices import CONTROLS as CONTROLS
from .._choices import HOLDS as HOLDS
from ..attacks import AttackBudget, AttackSequence, GainAttack
from ..errors import NotSupportedError, ResourceLimitError, TopologyError
from ..gains.synthesis import GainDesign
from ..model import PlatoonModel
from ..topology import Topology, _memory_budget
from .triggers import TopologySwitch, as_trigger

#: The feed-forward choices: the received acceleration added to ``u_i`` (the predecessor's
#: or the leader's command, or the predecessor's acceleration *state*: models with one).
FEEDFORWARDS = ("none", "predecessor", "leader", "predecessor_acceleration")


@dataclass(frozen=True)
class _Plan:
    """Validated inputs shared by :func:`simulate` and ``simulate_batch``."""

    topology: Topology
    model: PlatoonModel
    K: np.ndarray  # (1, 2)
    trigger: object
    gain_attack: GainAttack | None
    targets: np.ndarray  # (N,) bool
    steps: int
    spacing: float
    switches: tuple[TopologySwitch, ...]
    hold: str
    control: str
    #: The leader's acceleration over each step, ``(steps,)`` (``None``: constant speed).
    leader_acc: np.ndarray | None = None
    #: Time headway ``h`` (s) of the spacing policy ``d + h v_i`` (0: constant distance).
    headway: float = 0.0
    #: Received acceleration added to ``u_i``: ``"none"``, ``"predecessor"`` or ``"leader"``.
    feedforward: str = "none"
    #: The profile ``leader_acc`` was sampled from (``None``: constant speed).
    leader: object = None
    #: Communication delay (steps) of the feed-forward and of the leader's state received by
    #: pinned followers ``i ≥ 2`` (the general stepper only).
    delay_steps: int = 0
    #: Ploeg's CACC input filter ``h u̇ = −u + K q̂ + ff`` (the general stepper only).
    filtered: bool = False

    @property
    def n(self) -> int:
        return self.topology.n

    @property
    def standard(self) -> bool:
        """True for the paper's setting (constant-speed leader, constant distance, no
        feed-forward): the code paths of the paper's figures, compiled kernels included."""
        return (
            self.leader_acc is None
            and self.headway == 0.0
            and self.feedforward == "none"
            and not self.delayed_or_filtered
        )

    @property
    def delayed_or_filtered(self) -> bool:
        """A communication delay or Ploeg's input filter: only the general stepper runs it."""
        return self.delay_steps > 0 or self.filtered

    @property
    def kv_attacked(self) -> float:
        return float(self.gain_attack.attacked_gain(self.K)[0, 1]) if self.gain_attack else self.kv

    kp = GainDesign.kp  # ``float(K[0, 0])``: the same accessors as the gain design's
    kv = GainDesign.kv

    def topology_schedule(self) -> tuple[list[Topology], np.ndarray]:
        """Topologies in use and, per step, the index of the one in force."""
        topos = [self.topology] + [s.topology for s in self.switches]
        idx = np.zeros(self.steps, dtype=np.int64)
        for k, s in enumerate(self.switches, start=1):
            idx[s.at_step :] = k
        return topos, idx

    def forced_steps(self) -> np.ndarray:
        """Steps at which every vehicle broadcasts: 0 and each switch step."""
        return np.unique(np.array([0] + [s.at_step for s in self.switches], dtype=np.int64))

    def forced_mask(self) -> np.ndarray:
        """:meth:`forced_steps` as a boolean mask over the steps."""
        is_forced = np.zeros(self.steps, dtype=bool)
        is_forced[self.forced_steps()] = True
        return is_forced

    def offsets(self, n_states: int = 2) -> np.ndarray:
        """Desired offsets ``d_i = [−i·d, 0, …]`` of followers ``1..N``, shape ``(N, n_states)``."""
        offsets = np.zeros((self.n, n_states))
        offsets[:, 0] = -self.spacing * np.arange(1, self.n + 1)
        return offsets

    def attack_mask(self, sequence: AttackSequence | None) -> np.ndarray | None:
        """The attack sequence's mask on the horizon, ``(steps,)`` (``None`` without attack)."""
        return None if sequence is None else np.asarray(sequence.mask[: self.steps])

    def attacked(self, att_mask: np.ndarray | None) -> np.ndarray | None:
        """Attacked followers per step, ``(steps, N)``: the mask and the gain attack's targets."""
        return None if att_mask is None else att_mask[:, None] & self.targets[None, :]

    def result_fields(self, sequence, *, steps=None, lag: int = 0, kv_attacked=None) -> dict:
        """The fields of a :class:`~platoon_design.simulation.SimulationResult` that come from
        the plan and the attack ``sequence``, for a run of ``steps`` steps (default: the plan's;
        the SUMO bridge stops at a collision) whose Δ* is ``lag`` steps."""
        T = self.model.sampling_time
        done = self.steps if steps is None else steps
        att_mask, forced, switches = self.attack_mask(sequence), self.forced_steps(), self.switches
        if done < self.steps:  # a run stopped early (the SUMO bridge, at a collision)
            att_mask = None if att_mask is None else att_mask[:done]
            forced = forced[forced < done]
            switches = tuple(s for s in switches if s.at_step < done)
        attacked = self.attacked(att_mask)
        return {
            "attack_mask": (np.zeros(done, dtype=bool) if att_mask is None else att_mask.copy()),
            "attacked": (np.zeros((done, self.n), dtype=bool) if attacked is None else attacked),
            "delta_star": lag * T,
            "forced_steps": tuple(int(s) for s in forced),
            "topology": self.topology,
            "switches": switches,
            "K": self.K.copy(),
            "kv_attacked": self.kv_attacked if kv_attacked is None else kv_attacked,
            "trigger": self.trigger,
            "sequence": sequence,
            "gain_attack": self.gain_attack,
            "steps": done,
            "sampling_time": T,
            "spacing": self.spacing,
            "hold": self.hold,
            "control": self.control,
            "leader": self.leader,
            "headway": self.headway,
            "feedforward": self.feedforward,
            "delay_steps": self.delay_steps,
            "filtered": self.filtered,
        }


def split_design(design, gains, model, trigger, where: str = "simulate"):
    """The two spellings of the simulators' first arguments (``docs/api_conventions.md``).

    ``where(design, *, ...)`` with a design (:class:`GainDesign`, a triggering design with
    ``.gain_design``, or a co-design with ``.topology``, ``.K`` and ``.model``): the topology,
    gain and model come from it, and a design with a broadcast rule (``scheme``) is the
    default ``trigger``. ``where(topology, gains, *, ...)``: as given. Returns
    ``(topology, gains, model, trigger)``.
    """
    if isinstance(design, Topology):
        if gains is None:
            raise TypeError(
                f"gains: {where}(topology, gains, ...) needs the gain, or pass the design "
                f"first: {where}(design, ...)"
            )
        topology = design
    else:
        is_design = hasattr(design, "gain_design") or hasattr(design, "K")
        if gains is not None and not is_design:  # simulate(topology, gains): a bad topology
            raise TypeError(
                f"design: with gains, {where}'s first argument is the topology; topology must "
                f"be Topology, got {type(design).__name__}"
            )
        if gains is not None:
            raise TypeError(
                f"gains: {where}(design, ...) takes the gain from the design; give either "
                f"{where}(design, ...) or {where}(topology, gains, ...)"
            )
        inner = getattr(design, "gain_design", design)
        if isinstance(inner, GainDesign):
            topology, gains = inner.topology, inner
        elif isinstance(getattr(design, "topology", None), Topology) and hasattr(design, "K"):
            topology, gains = design.topology, np.asarray(design.K, dtype=float)
            own = getattr(design, "model", None)
            if model is not None and own is not None and model != own:
                raise ValueError(
                    f"model {model} differs from the model the design was made for ({own})"
                )
            model = own if model is None else model
        else:
            raise TypeError(
                f"design: {where}'s first argument must be a GainDesign, a triggering design, a "
                f"co-design or a Topology (then with gains), got {type(design).__name__}"
            )
    if trigger is None:
        if getattr(design, "scheme", None) is None:
            raise TypeError(
                f"trigger: {where} needs the broadcast rule (a StaticTrigger, DynamicTrigger, "
                "PeriodicTrigger or a triggering design); it defaults to the design's own rule "
                "only when the first argument is a triggering design or a co-design"
            )
        trigger = design
    return topology, gains, model, trigger


def _gain(gains, model) -> tuple[np.ndarray, PlatoonModel]:
    if isinstance(gains, GainDesign):
        if model is not None and model != gains.model:
            raise ValueError(
                f"model {model} differs from the model the gains were designed for ({gains.model})"
            )
        return np.asarray(gains.K, dtype=float).reshape(1, 2), gains.model
    if model is None:
        model = PlatoonModel()
    check_type("model", model, PlatoonModel)
    if isinstance(gains, (str, bytes)) or gains is None:
        raise TypeError(
            f"gains must be a GainDesign or an array [kp, kv], got {type(gains).__name__}"
        )
    K = as_array("gains", gains)
    if K.size != 2:
        raise ValueError(f"gains must have two entries [kp, kv], got shape {K.shape}")
    return K.reshape(1, 2), model


def _switches(switch, topology: Topology, steps: int) -> tuple[TopologySwitch, ...]:
    if switch is None:
        return ()
    items = [switch] if isinstance(switch, TopologySwitch) else switch
    if not isinstance(items, Sequence) or isinstance(items, (str, bytes)):
        raise TypeError(
            f"switch must be a TopologySwitch or a sequence of them, got {type(switch).__name__}"
        )
    out = []
    for s in items:
        check_type("switch", s, TopologySwitch)
        if not 0 <= s.at_step < steps:
            raise ValueError(
                "switch.at_step must lie inside the horizon 0 <= at_step < "
                f"steps={steps}, got {s.at_step}"
            )
        if s.topology.n != topology.n:
            raise ValueError(
                f"switch.topology has {s.topology.n} followers but the platoon has {topology.n}"
            )
        out.append(s)
    out.sort(key=lambda s: s.at_step)
    at = [s.at_step for s in out]
    if len(set(at)) != len(at):
        raise ValueError(f"two switches at the same step: {at}")
    return tuple(out)


def _plan(
    topology,
    K,
    model,
    trigger,
    gain_attack,
    steps,
    spacing,
    switch,
    hold,
    control,
    *,
    leader=None,
    headway=0.0,
    feedforward="none",
    delay_steps=0,
    filtered=False,
) -> _Plan:
    """Validate everything but the gains (``K``, ``model`` come from :func:`_gain`)."""
    from .leader import as_leader

    check_type("topology", topology, Topology)
    steps = check_int("steps", steps, low=1)
    spacing = check_real("spacing", spacing)
    hold = check_choice("hold", hold, HOLDS)
    control = check_choice("control", control, CONTROLS)
    profile = as_leader(leader)
    headway = check_real("headway", 0.0 if headway is None else headway, low=0.0)
    feedforward = check_choice("feedforward", feedforward, FEEDFORWARDS)
    if feedforward != "none" and control == "held":
        raise NotSupportedError(
            f"feedforward={feedforward!r} with control='held': the received acceleration is "
            "added to the input every step, which a held input does not do; use "
            "control='every_step'"
        )
    if feedforward == "predecessor_acceleration" and model.n_states < 3:
        raise NotSupportedError(
            "feedforward='predecessor_acceleration' feeds the predecessor's acceleration state "
            f"forward: the model needs one (state 2), but {model!r} has {model.n_states} "
            "states; use feedforward='predecessor' (its command)"
        )
    leader_acc = None if profile is None else profile.acceleration(steps, model.sampling_time)
    delay_steps = check_int("delay_steps", delay_steps, low=0)
    if not isinstance(filtered, (bool, np.bool_)):
        raise TypeError(f"filtered must be a bool, got {type(filtered).__name__}")
    filtered = bool(filtered)
    if filtered and headway <= 0.0:
        raise ValueError("filtered=True needs headway > 0 (the filter h u' = -u + K q + ff)")
    if filtered and feedforward == "predecessor_acceleration":
        raise NotSupportedError("filtered=True with feedforward='predecessor_acceleration'")
    if (delay_steps or filtered) and control == "held":
        raise NotSupportedError("delay_steps or filtered with control='held'")
    trig = as_trigger(trigger, topology.n)
    design_gain = getattr(getattr(trigger, "gain_design", None), "K", None)
    if design_gain is not None:
        check_same_gain(
            design_gain,
            K,
            name="trigger",
            message="the triggering design was certified for K={a}, but gains K={b}",
        )
    targets = (
        gain_attack.target_mask(topology.n)
        if gain_attack is not None
        else np.zeros(topology.n, bool)
    )
    return _Plan(
        topology,
        model,
        K,
        trig,
        gain_attack,
        targets,
        steps,
        spacing,
        _switches(switch, topology, steps),
        hold,
        control,
        leader_acc,
        headway,
        feedforward,
        profile,
        delay_steps,
        filtered,
    )


def _attack_single(
    attack, steps: int, T: float, rng
) -> tuple[AttackSequence | None, GainAttack | None]:
    """``attack`` of :func:`simulate` → (sequence on the horizon, gain attack)."""
    if attack is None:
        return None, None
    gain = GainAttack()
    if isinstance(attack, tuple):
        if len(attack) != 2 or not isinstance(attack[1], GainAttack):
            raise TypeError(
                "attack given as a tuple must be (AttackSequence or AttackBudget, GainAttack)"
            )
        attack, gain = attack
    if isinstance(attack, AttackBudget):
        attack = AttackSequence.random(attack, steps, rng, sampling_time=T)
    if not isinstance(attack, AttackSequence):
        raise TypeError(
            "attack must be None, an AttackSequence, an AttackBudget or a tuple "
            "(sequence, GainAttack), "
            f"got {type(attack).__name__}"
        )
    if attack.steps < steps:
        raise ValueError(
            f"attack sequence covers {attack.steps} steps but the simulation has steps={steps}"
        )
    if not math.isclose(attack.sampling_time, T, rel_tol=1e-12):
        raise ValueError(
            f"attack sequence has sampling_time={attack.sampling_time} but the model has {T}"
        )
    return attack, gain


def _rng(rng):
    return check_rng("rng", rng)


def check_memory(arguments: str, nbytes: float, what: str) -> None:
    """Refuse a run whose arrays would not fit: ``nbytes`` (estimated before allocating) above
    half the physical memory available now.

    Raises
    ------
    ResourceLimitError
        Naming ``arguments`` (e.g. ``"steps=10**12"``) and the estimate.
    """
    budget = _memory_budget()
    if nbytes > budget:
        raise ResourceLimitError(
            f"{arguments} needs about {nbytes / 2**30:.3g} GiB for {what}, more than half the "
            f"available memory ({budget / 2**30:.3g} GiB); use fewer steps or scenarios"
        )


def simulate_bytes(n: int, steps: int) -> int:
    """Memory of one :func:`~platoon_design.simulation.simulate` run: states, errors, ``μ``
    (float64, ``(steps+1)`` rows), broadcasts, attacks, affected (bool, ``steps`` rows)."""
    return (steps + 1) * (2 * (n + 1) + 3 * n) * 8 + steps * (3 * n + 2)


def batch_bytes(n: int, steps: int, scenarios: int, chunk: int) -> int:
    """Memory of :func:`~platoon_design.simulation.simulate_batch`: the attack masks and the
    draws that make them (``steps × scenarios``: bool, float64, int32), the consensus and
    affected traces, the initial states and the state of one chunk (about 30 arrays of
    ``N × chunk``)."""
    per_step = scenarios * (1 + 8 + 4 + 1 + 8 + 1)
    return per_step * (steps + 1) + scenarios * (n + 1) * 2 * 8 * 3 + 30 * n * chunk * 8


def check_design_size(gains, topology) -> None:
    """A :class:`GainDesign` is for a platoon size: simulating it on another is an error (as a
    different sampling time is); a plain gain array is used on any topology."""
    check_type("topology", topology, Topology)
    design_topo = getattr(gains, "topology", None) if isinstance(gains, GainDesign) else None
    if isinstance(design_topo, Topology) and design_topo.n != topology.n:
        raise TopologyError(
            f"gains were designed for a platoon of {design_topo.n} followers but topology has "
            f"{topology.n}; pass gains=design.K to use the gain on another platoon size"
        )
