r"""``attack_tolerance``: the tolerable attack budget, bracketed.

Conventions
-----------
* **Budget.** Dwell-time family: the class ``D(a, g)`` (attacks ``≤ a`` steps, gaps
  ``≥ g``), ``a`` fixed by the query, budget ``a/(a + g)`` (its largest long-run attacked
  fraction). Average family: an :class:`~platoon_design.attacks.AttackBudget`, ``ζ₀, F₀, f₀``
  fixed by the query, budget ``τ₀``. Both classes grow with the budget, so tolerability is
  monotone and the tolerable budget lies in ``[certified, falsified)``.
* **Certified** (lower end): the largest budget whose class carries a re-checked episode
  certificate (:mod:`platoon_design.tolerance.certificates`), found by bisection on the gap
  (dwell) or on ``τ₀`` (average; resolution ``tol``).
* **Falsified** (upper end): the smallest budget whose class holds a schedule found by the
  worst-case search (:mod:`platoon_design.tolerance.search`) that breaks consensus. For
  ``σ = 0`` the proof is ``ρ(Φ) > 1`` of the one-period map; for ``σ > 0`` it is a
  simulated trajectory (static trigger) that grows by the factor ``growth``.
* **Status** of the query class: ``"certified"``, ``"falsified"`` or ``"open"``.
* The closed loop is that of :func:`~platoon_design.simulation.simulate` with
  ``control="every_step"`` (the gain in force at each step is ``K_g`` on attacked steps of
  targeted followers). ``control="held"`` (attacks latched between broadcasts) is not
  covered.
"""

from __future__ import annotations

import inspect
import numbers
import time

import numpy as np

from .._checks import check_choice, check_int, check_real, check_same_gain, check_type
from ..attacks import AttackBudget, AttackSequence, DwellTime, GainAttack
from ..gains.synthesis import GainDesign
from ._context import Query, loops_for
from .average import average_bracket
from .dwell import dwell_bracket
from .one_step import _one_step_loops, one_step_budget
from .options import ToleranceOptions
from .result import ToleranceResult, ToleranceSweep, _opt

__all__ = [
    "FAMILIES",
    "METHODS",
    "ToleranceResult",
    "ToleranceSweep",
    "attack_tolerance",
    "one_step_budget",
    "tolerance_sweep",
]

#: Attack families of :func:`attack_tolerance`.
FAMILIES = ("dwell", "average")
#: Forms of the closed loop (``"auto"`` picks modal when every follower is attacked).
METHODS = ("auto", "modal", "full")
#: Largest platoon for the full ``nN``-dimensional certificates (``ToleranceOptions.full_max``).
FULL_MAX = ToleranceOptions().full_max


# ---------------------------------------------------------------------------- inputs
def _parse_attack(attack, family: str):
    ga = GainAttack()
    if isinstance(attack, tuple):
        if len(attack) != 2:
            raise TypeError(
                "attack must be a class or a pair (class, GainAttack), "
                f"got a tuple of length {len(attack)}"
            )
        attack, ga = attack
        check_type("attack[1]", ga, GainAttack)
    if family == "dwell":
        if isinstance(attack, AttackSequence):
            return DwellTime.from_sequence(attack), ga
        if isinstance(attack, DwellTime):
            return attack, ga
        raise TypeError(
            "attack must be a DwellTime or an AttackSequence for family='dwell', "
            f"got {type(attack).__name__}"
        )
    if isinstance(attack, AttackBudget):
        return attack, ga
    raise TypeError(
        f"attack must be an AttackBudget for family='average', got {type(attack).__name__}"
    )


def _parse_sigma(triggering, n: int):
    """``σ`` (float or per-follower array) from ``None``, a number or a trigger object."""
    if triggering is None:
        return 0.0
    if isinstance(triggering, numbers.Real) and not isinstance(triggering, bool):
        return check_real("triggering", triggering, low=0.0)
    scheme = getattr(triggering, "scheme", None)
    if scheme == "periodic":
        return 0.0
    if scheme == "dynamic":
        raise ValueError(
            "triggering: dynamic triggering (56)-(57) is not covered by the episode "
            "certificates; pass a static threshold (a number or a StaticTrigger)"
        )
    if scheme == "static" and hasattr(triggering, "sigma"):
        s = triggering.sigma
        if isinstance(s, numbers.Real):
            return check_real("triggering.sigma", s, low=0.0)
        arr = np.asarray(s, dtype=float).reshape(-1)
        if arr.size != n:
            raise ValueError(
                f"triggering.sigma has {arr.size} per-follower values but the platoon has {n}"
            )
        if np.any(arr < 0) or not np.all(np.isfinite(arr)):
            raise ValueError("triggering.sigma must hold finite values >= 0")
        return float(arr[0]) if np.all(arr == arr[0]) else arr
    raise TypeError(
        "triggering must be None, a threshold sigma >= 0, a StaticTrigger / PeriodicTrigger "
        f"or a static triggering design, got {type(triggering).__name__}"
    )


def attack_tolerance(
    gain_design: GainDesign,
    triggering=None,
    *,
    attack,
    family: str = "dwell",
    method: str = "auto",
    lift: int = 1,
    segment: int = 8,
    episodes: int = 3,
    beam: int = 64,
    extra_gap: int = 2,
    max_gap: int = 4096,
    max_levels: int = 400,
    tol: float = 0.005,
    initial_state=None,
    growth: float = 100.0,
    max_steps: int = 20000,
    one_step: bool = True,
    solver: str = "CLARABEL",
    options: ToleranceOptions | None = None,
) -> ToleranceResult:
    """Bracket the tolerable attack budget: episode certificates below, worst cases above.

    Parameters
    ----------
    gain_design : GainDesign
        Gain, topology and model (``design_gains``): any vehicle model of ``n`` states and
        ``m`` inputs (Euler, ZOH, actuator lag, ``from_matrices``/``from_continuous``),
        ``K`` of shape ``m×n``; the attack overwrites the velocity gain ``K[0, 1]``. With
        ``m > 1`` the simulator defines no gain attack, so counterexamples do not replay
        and ``σ > 0`` leaves the falsified end open.
    triggering : None, float, StaticTrigger, PeriodicTrigger or static triggering design
        Broadcast rule: ``None``/``PeriodicTrigger``/``0`` broadcasts every step; a static
        threshold ``σ > 0`` adds the event-triggering constraints ``‖e_i‖² ≤ σ‖q̂_i‖²``.
    attack : DwellTime, AttackSequence or AttackBudget, or (class, GainAttack)
        The query class. ``family="dwell"``: a :class:`DwellTime` or a sequence (its longest
        attack and shortest gap, e.g. ``AttackSequence.reference()`` → ``D(12, 88)``);
        ``family="average"``: an :class:`AttackBudget`. The :class:`GainAttack` (default
        ``k_v = 3.25`` on every follower) fixes the attacked gain and the targets.
    family : {"dwell", "average"}
    method : {"auto", "modal", "full"}
        ``"modal"``: one ``n×n`` block per eigenvalue of ``H`` (every follower attacked);
        ``"full"``: ``nN``-dimensional maps (any targets, ``N ≤ 12``); ``"auto"`` picks
        (modal when every follower is attacked and ``H`` is symmetric; a directed topology
        always takes the full form, whose node matrices hold for any ``H``; ``"modal"`` there
        is a ``NotSupportedError``).
    lift : int
        Clock lift ``m`` of the dwell automaton's ready nodes.
    segment : int
        ``σ > 0``: safe steps per lifted S-procedure edge of the dwell automaton.
    episodes, beam, extra_gap : int
        Worst-case search: episodes per periodic word (at most ``MAX_EPISODES`` = 32), beam
        width, gaps ``g … g+extra−1``.
    max_gap : int
        Largest gap tried by the dwell certificate.
    max_levels : int
        Largest number of bucket levels of the average automaton.
    tol : float
        Resolution of the bisection on ``τ₀`` (average family).
    initial_state : array_like, shape (N+1, n), optional
        Initial state of the counterexamples, ``n`` states per vehicle (default: along the
        dominant eigenvector of the one-period map, leader at ``[0, 12, 0, …]``).
    growth : float
        Counterexamples are run until ``‖δ‖`` has grown by this factor (or ``max_steps``).
    max_steps : int
    one_step : bool
        Also compute the one-step quadratic budget for comparison (modal, ``σ = 0``).
    solver : str
    options : ToleranceOptions, optional
        Internal constants of the bounds (defaults: :class:`ToleranceOptions()`); with
        ``ToleranceOptions(word_search=WordSearchOptions())`` the average family also
        searches 3–5-episode periodic words.

    Returns
    -------
    ToleranceResult

    Raises
    ------
    TypeError, ValueError
        Bad input, named; ``method="modal"`` with a subset of targets; a dynamic trigger.
    SolverError
        When every certificate solve fails (an error, a status that is neither a solution
        nor a proof of infeasibility, or a "solution" with non-finite values).

    Warns
    -----
    SolverInaccurateWarning
        When some solves fail: those classes count as not certified (no certificate was
        found for them; the certified end is a lower bound either way), the bisection goes
        on, and ``notes`` says how many failed and where. A failure is never read as
        infeasibility or as a counterexample.

    Examples
    --------
    >>> from platoon_design import Topology, design_gains
    >>> from platoon_design.attacks import AttackSequence
    >>> gd = design_gains(Topology.bidirectional(3), xi=0.98 ** 0.5)
    >>> res = attack_tolerance(gd, attack=AttackSequence.reference(), one_step=False)
    >>> res.status, res.certified_class["min_gap"] < res.query["min_gap"]
    ('certified', True)
    >>> res.falsified_class["min_gap"] < res.certified_class["min_gap"]
    True
    """
    args = dict(locals())  # the arguments as given (the numeric settings are read from it)
    check_type("gain_design", gain_design, GainDesign)
    from .._support import require_supported  # issue 14: directed / general models

    require_supported("attack_tolerance", gain_design.topology, gain_design.model)
    family = check_choice("family", family, FAMILIES)
    method = check_choice("method", method, METHODS)
    settings = _parse_settings(args)
    if not isinstance(one_step, bool):
        raise TypeError(f"one_step must be a bool, got {type(one_step).__name__}")
    from .. import lmi

    solver = lmi.check_solver(solver)
    opts = (
        ToleranceOptions() if options is None else check_type("options", options, ToleranceOptions)
    )
    klass, ga = _parse_attack(attack, family)
    gd = gain_design
    n = gd.topology.n
    sigma = _parse_sigma(triggering, n)
    _check_trigger_gain(triggering, gd)
    ga.target_mask(n)  # validates the targets against N
    loops, method, Kg, sigma = loops_for(gd, ga, method, sigma, opts.full_max)
    q = Query(
        gd=gd,
        loops=loops,
        method=method,
        Kg=Kg,
        targets=ga.targets,
        sigma=sigma,
        solver=solver,
        options=opts,
        initial_state=_parse_initial_state(initial_state, n, gd.model.n_states),
        **settings,
    )
    t0 = time.perf_counter()
    one = _one_step_loops(loops) if one_step and not q.triggered else (None, None)
    q.timings["one_step"] = time.perf_counter() - t0
    br = dwell_bracket(q, klass) if family == "dwell" else average_bracket(q, klass)
    q.stats.check_failures(solver, q.notes)
    if method == "modal" and q.triggered:
        q.notes.append(
            "modal form with sigma > 0 uses the aggregated rule ||e||^2 <= "
            "sigma ||q||^2 (implied by the per-vehicle rules)"
        )
    return _result(family, q, br, one)


#: Largest ``episodes`` per periodic word of the worst-case search (its cost grows with it).
MAX_EPISODES = 32


def _parse_settings(kw: dict) -> dict:
    """The numeric options of :func:`attack_tolerance` (from its arguments ``kw``), validated."""
    ints = {"lift": 1, "segment": 1, "episodes": 1, "beam": 1, "extra_gap": 1, "max_gap": 1}
    out = {name: check_int(name, kw[name], low=low) for name, low in ints.items()}
    # the worst-case word search grows with the number of episodes per word: a bounded range
    out["episodes"] = check_int("episodes", kw["episodes"], low=1, high=MAX_EPISODES)
    out["max_levels"] = check_int("max_levels", kw["max_levels"], low=2)
    out["tol"] = check_real("tol", kw["tol"], low=0.0, high=0.5, low_open=True)
    out["growth"] = check_real("growth", kw["growth"], low=1.0, low_open=True)
    out["max_steps"] = check_int("max_steps", kw["max_steps"], low=1)
    return out


def _result(family: str, q: Query, br, one_step: tuple) -> ToleranceResult:
    sigma, gd = q.sigma, q.gd
    return ToleranceResult(
        family=family,
        query=br.query,
        query_budget=float(br.query_budget),
        status=br.status,
        certified_budget=_opt(br.certified),
        falsified_budget=_opt(br.falsified),
        certified_class=br.certified_class,
        falsified_class=br.falsified_class,
        one_step_budget=_opt(one_step[0]),
        one_step_limit=_opt(one_step[1]),
        certificates=tuple(br.certificates),
        counterexamples=tuple(q.counterexamples),
        sigma=sigma if isinstance(sigma, np.ndarray) else float(sigma),
        attacked_kv=float(q.Kg[0, 1]),
        targets=q.targets,
        method=q.method,
        K=gd.K.copy(),
        topology=gd.topology,
        model=gd.model,
        timings=q.timings,
        solver_stats=q.stats.solver_stats(q.solver),
        notes=tuple(q.notes),
    )


def _check_trigger_gain(triggering, gd: GainDesign) -> None:
    tgd = getattr(triggering, "gain_design", None)
    if isinstance(tgd, GainDesign):
        check_same_gain(
            tgd.K,
            gd.K,
            name="triggering",
            message="{name} was designed for the gain {a}, not for gain_design's {b}",
        )


def _parse_initial_state(initial_state, n: int, nx: int = 2):
    if initial_state is None:
        return None
    if isinstance(initial_state, (str, bytes)):
        raise TypeError(
            f"initial_state must be an array of shape ({n + 1}, {nx}), got a string "
            f"{initial_state!r}"
        )
    try:
        initial_state = np.asarray(initial_state, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TypeError(
            f"initial_state must be a numeric array of shape ({n + 1}, {nx}): {exc}"
        ) from None
    if initial_state.shape != (n + 1, nx) or not np.all(np.isfinite(initial_state)):
        raise ValueError(
            f"initial_state must be a finite array of shape ({n + 1}, {nx}), got "
            f"{initial_state.shape}"
        )
    return initial_state


def tolerance_sweep(
    gain_design: GainDesign,
    triggering=None,
    *,
    attack,
    over: str,
    values,
    family: str = "dwell",
    method: str = "auto",
    lift: int = 1,
    segment: int = 8,
    episodes: int = 3,
    beam: int = 64,
    extra_gap: int = 2,
    max_gap: int = 4096,
    max_levels: int = 400,
    tol: float = 0.005,
    growth: float = 100.0,
    max_steps: int = 20000,
    solver: str = "CLARABEL",
    options: ToleranceOptions | None = None,
) -> ToleranceSweep:
    """:func:`attack_tolerance` over ``σ`` (``over="sigma"``) or the attacked ``k_v``.

    The one-step comparison is skipped. The options not listed below are those of
    :func:`attack_tolerance`.

    Parameters
    ----------
    gain_design : GainDesign
    triggering : None, float or static trigger
        Used for every point of an ``over="attacked_kv"`` sweep (ignored for ``"sigma"``).
    attack : DwellTime, AttackSequence or AttackBudget, or (class, GainAttack)
        The query class (as in :func:`attack_tolerance`).
    over : {"sigma", "attacked_kv"}
        ``"sigma"``: each value is the static threshold; ``"attacked_kv"``: each value
        replaces the :class:`GainAttack`'s ``k_v`` (targets kept).
    values : iterable of float
    family, method, lift, segment, episodes, beam, extra_gap, max_gap, max_levels, tol, growth, max_steps, solver, options
        As in :func:`attack_tolerance`.

    Returns
    -------
    ToleranceSweep
        Its :meth:`~ToleranceSweep.plot` draws the bracket versus the parameter.

    Examples
    --------
    >>> from platoon_design import Topology, design_gains
    >>> gd = design_gains(Topology.bidirectional(3), xi=0.98 ** 0.5)
    >>> sw = tolerance_sweep(gd, attack=DwellTime(12, 88), over="attacked_kv", values=[3.0, 3.5])
    >>> bool(sw.certified[0] >= sw.certified[1])
    True
    """
    forwarded = {name: value for name, value in locals().items() if name in _FORWARDED}
    over = check_choice("over", over, ("sigma", "attacked_kv"))
    try:
        vals = tuple(float(v) for v in values)
    except TypeError:
        raise TypeError(
            f"values must be an iterable of numbers, got {type(values).__name__}"
        ) from None
    if not vals:
        raise ValueError("values must not be empty")
    klass, ga = _parse_attack(attack, family)
    out = []
    for v in vals:
        if over == "sigma":
            trig, atk = check_real("values", v, low=0.0), (klass, ga)
        else:
            trig = triggering
            atk = (klass, GainAttack(attacked_kv=check_real("values", v), targets=ga.targets))
        out.append(attack_tolerance(gain_design, trig, attack=atk, one_step=False, **forwarded))
    return ToleranceSweep(over, vals, tuple(out))


#: The options :func:`tolerance_sweep` hands to every :func:`attack_tolerance` call unchanged.
_FORWARDED = frozenset(inspect.signature(attack_tolerance).parameters) - {
    "gain_design",
    "triggering",
    "attack",
    "initial_state",
    "one_step",
}
