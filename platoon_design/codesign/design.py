r"""Co-design of topology, gain and event trigger: :func:`co_design`, :class:`CoDesign`.

Conventions
-----------
* Certificates are those of :mod:`platoon_design.triggering.modal`: one ``n×n`` quadratic
  per eigen-mode of ``H`` (``n`` the model's states: ``2×2`` for the Euler and ZOH double
  integrators, ``3×3`` for the actuator-lag model, ``n×n`` for ``from_matrices``), the static rule (21) (``‖e_i‖² ≤ σ‖q̂_i‖²``), control recomputed
  every step (12), every follower attacked with ``K_g`` on attacked steps. Rates are per
  step: decay ``α`` on safe steps, growth ``γ`` on attacked steps, one ``V`` for both; the
  certified affected fraction is ``r < ln(1/(1−α))/(ln(1/(1−α)) + ln(1+γ))``.
* A required attack class is turned into a required affected fraction ``r`` that the
  one-step certificate must exceed: ``DwellTime(a, g)`` (or an :class:`AttackSequence`, via
  its dwell class) → ``a/(a + g)`` (in every window of ``n`` steps at most ``a + n·a/(a+g)``
  steps are attacked), :class:`AttackBudget` → ``τ₀`` (``Δ* = 0``: control every step), a
  number → itself.
* ``certificate="episode"`` (issue 22.1) certifies a dwell class ``D(a, g)`` itself, not a
  fraction: the clock-automaton certificate of the triggered loop of
  :mod:`platoon_design.codesign._episode` (a quadratic per mode and attack phase/clock
  node, the jumps at the phase switches being its edges), ``σ`` maximised by
  log-bisection on it (:mod:`platoon_design.codesign._episode_search`); the pairs are
  screened by the decay limit and the stability of every worst period map ``S^g G^k``
  instead of the one-step budget limit, and the certified decay per period is reported
  (:attr:`CoDesign.period_decay`).
* **The certificate decides admissibility; the simulator ranks.** Gains are screened by the
  closed form ``σ*(K) = min_j σ*(λ_j)`` (:func:`~platoon_design.triggering.modal.modal_sigma`)
  and the spectral limits of one-step certificates; ``"min_broadcasts"`` ranks the screened
  gains by broadcasts simulated at a provisional ``σ``, then certifies them in that order
  (``σ`` by bisection on the certificate) and ranks the certified designs again by the
  broadcasts simulated at their certified ``σ``.
* Broadcasts are counted for ``t ≥ 1`` over ``steps`` steps, averaged over the followers;
  consensus time (``consensus_rule``) is the first time after which ``max_i |v_i − v_0| < 10⁻²``
  holds to the end of the run (``"stays"``) or the first time it holds (``"first"``), in s.

Gain search: why a grid
-----------------------
For the double integrator ``K = [k_p, k_v]`` has two parameters and ``σ*(K)`` costs about a
millisecond (vectorised frequency response), so a grid over the Lemma 1 stability window plus
a local refinement is cheap and global. An LMI route exists for the decay alone
(``Q = P⁻¹``, ``Y = KQ`` makes ``[[(1−α)Q, (AQ − λBY)ᵀ], [·, Q]] ⪰ 0`` linear, see
:mod:`platoon_design.gains.synthesis`), but the trigger term ``σλ²‖δ + e‖²`` and the common ``P``
of the nominal and attacked steps (``K_g = K + [0, g̃_v]`` shares ``Y``'s first entry, not its
second, when ``k_v`` is overwritten) are bilinear in ``(P, K)`` after that change of
variables; only alternating ``P``/``K`` steps (local) remain. The grid is global over the
window and is what :func:`co_design` uses.

Any other model (ZOH, actuator lag, ``from_matrices`` / ``from_continuous``): Lemma 1's
window is the Euler closed form, so the grid is built around ``K₀ = design_gains(topology,
model).K``: ``k_p`` log-spaced over ``kp_range`` times ``K₀[1:]`` scaled by ``grid`` factors
in ``[1/4, 4]``, plus ``K₀`` (:func:`~platoon_design.codesign._inputs._model_gain_grid`); the
closed form ``σ*(K)`` of the ``n×n`` blocks screens it, the ranking simulations run
:func:`~platoon_design.simulation.general.simulate_general`. A gain attack overwrites the
velocity gain ``K[0, 1]``; the other entries keep their values.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from .._checks import check_choice, check_int, check_real, check_type
from .._deprecation import accepts_legacy, co_design_rewrite
from .._support import require_supported
from ..attacks import AttackSequence, GainAttack
from ..errors import InfeasibleDesignError
from ..model import PlatoonModel
from ..topology import Topology
from ..triggering.limits import _attacked_gain
from ..triggering.modal import certify_modal, recheck_modal
from ..triggering.modal._inputs import _symmetric_modes
from ..triggering.modal.recheck import recheck_failures
from . import _episode_search as _es
from . import directed as _directed
from ._inputs import (
    _check_full_attack,
    _check_kp_range,
    _gain_list,
    _gains,
    _model_gain_grid,
    _required,
    _scenarios,
    _Setup,
    _topologies,
)
from ._limits import Bar, Clock, check_resources
from .directed import DirectedCoDesign, directed_route
from .rank import _rank
from .result import CoDesign
from .search import _certify_pool, _gain_grid, _order, _screen

__all__ = ["OBJECTIVES", "CoDesign", "DirectedCoDesign", "co_design"]

#: Objectives of :func:`co_design`.
OBJECTIVES = ("min_broadcasts", "max_sigma", "max_budget")

#: The attack of every design entry point when ``attack=`` is omitted (the paper's).
_DEFAULT_ATTACK = GainAttack()


@accepts_legacy(co_design_rewrite)
def co_design(
    topology_or_limits,
    *,
    model: PlatoonModel | None = None,
    attack: GainAttack | None = _DEFAULT_ATTACK,
    budget=None,
    objective: str = "min_broadcasts",
    n: int | None = None,
    gain=None,
    required_decay: float = 0.0,
    min_sigma: float = 0.0,
    max_consensus_time: float | None = None,
    kp_range: tuple[float, float] = (0.02, 10.0),
    grid: int = 14,
    topologies: int = 2,
    candidates: int = 3,
    provisional: float = 0.5,
    steps: int = 500,
    initial_states=None,
    attack_sequence: AttackSequence | None = None,
    seed: int = 0,
    scheme: str = "static",
    mu0: float = 1.0,
    solver: str = "CLARABEL",
    time_limit: float | None = None,
    progress: bool = False,
    hold: str = "predictor",
    certificate: str = "one_step",
    consensus_rule: str = "stays",
    consensus_runs: str = "every",
) -> CoDesign:
    r"""Search topology, gain and static trigger together; certify and rank the designs.

    Parameters
    ----------
    topology_or_limits : Topology or BandwidthLimits
        A fixed topology, or limits for :func:`~platoon_design.search_topologies` (its
        ``topologies`` best candidates by ``λ_max`` are tried; needs ``n``).
    model : PlatoonModel, optional
        Vehicle model; default ``PlatoonModel(sampling_time=0.2)``. The former spelling
        ``co_design(model, topology_or_limits, ...)`` still works with a ``FutureWarning``
        (``docs/api_conventions.md``).
    attack : GainAttack or None, default ``GainAttack()`` (attacked ``k_v = 3.25``, all followers)
        The gain attack (every follower). ``None``: decay only.
    budget : None, float, DwellTime, AttackSequence or AttackBudget
        Attack class the certificate must cover (module docstring: the required fraction).
    objective : {"min_broadcasts", "max_sigma", "max_budget"}
        ``"min_broadcasts"``: fewest simulated broadcasts among certified designs;
        ``"max_sigma"``: largest certified ``σ``; ``"max_budget"``: largest certified budget
        at ``σ = min_sigma``. Each is subject to ``budget``, ``required_decay``,
        ``min_sigma``, ``max_consensus_time`` and the topology limits.
    n : int, optional
        Followers (with ``BandwidthLimits``).
    gain : array_like (1, n) or (M, n), optional
        A fixed gain, or the candidate gains to choose among (no grid search); ``n`` the
        model's states (``[k_p, k_v, k_a]`` for the actuator-lag model).
    required_decay : float, default 0
        Required certified ``α`` per step at ``σ``.
    min_sigma : float, default 0
        Smallest admissible ``σ`` (``≥ 0``).
    max_consensus_time : float, optional
        ``"min_broadcasts"``: designs whose simulated consensus (``consensus_rule``; every run,
        or the attacked runs on the episode route: ``certificate``) is later rank after those
        in time.
    kp_range : (float, float)
        ``k_p`` range of the grid (log-spaced); ``k_v`` spans Lemma 1's window.
    grid : int
        Grid points per axis. The lattice is nested (a finer grid holds every point of a
        coarser one) and the certifications every coarser grid would make are made too, so
        without ``time_limit`` a larger ``grid`` never returns a worse design (same other
        arguments; ``codesign.search._certify_pool``).
    topologies : int
        Candidate topologies taken from the search.
    candidates : int
        Certified designs simulated at their certified ``σ`` and ranked (``"min_broadcasts"``),
        or certified (``"max_sigma"``, ``"max_budget"``).
    provisional : float
        ``"min_broadcasts"``: screening simulations run at ``provisional · σ*(K)``.
    steps : int
        Simulation horizon.
    initial_states : array_like (N+1, 2) or (B, N+1, 2), optional
        Ranking scenarios' initial states (default: the paper's for ``N = 6``, else one
        random state from ``seed``).
    attack_sequence : AttackSequence, optional
        The admissible attack of the ranking scenario (default: ``AttackSequence.reference``).
    seed : int
    scheme : {"static", "dynamic"}
        ``"dynamic"``: after the static design, the dynamic rule (56)–(57) at the same ``σ``
        is tried for ``ϑ`` in (0.05, 0.1, 0.2, 0.4), ``ρ`` at the certified ``α`` and the
        smallest ``θ`` whose certificate still meets the requirements (bisection on the
        certificate, :func:`~platoon_design.triggering.modal.dynamic_certificate`); it
        replaces the static rule when it broadcasts less in the ranking scenarios.
    mu0 : float
        ``μ_i(0)`` of the dynamic rule (not part of the certificate's rates).
    solver : str
    time_limit : float, optional
        Seconds for the whole call, counted from the call (set-up and topology search
        included). When it runs out, the best design certified so far is returned (its
        certificate re-checked as always) with :attr:`CoDesign.time_limit_reached` true and
        what was skipped in ``search["time_limit"]``; when nothing is certified by then,
        :class:`~platoon_design.errors.CertificateSearchError` (``condition="time_limit"``,
        not a proof that no design exists). The final re-check is never cut short, so the
        call can overrun by about one certificate's re-check; stage shares and the
        estimates are in :mod:`platoon_design.codesign._limits`. ``None``: no limit, but a
        call whose estimated work exceeds 600 s is refused up front.
    hold : {"predictor", "zoh"}, default "predictor"
        How receivers extrapolate a broadcast in the ranking simulations (the proxy and the
        final ranking: :func:`~platoon_design.simulation.simulate`'s ``hold``), so the search
        optimises the broadcasts of the hold the user runs. The certificate is the same for
        both: its S-procedure bounds every error ``e`` in the trigger set
        ``‖e_i‖² ≤ σ‖q̂_i‖²`` whatever produced it. Recorded in ``search["hold"]``. The
        savings depend on it: under ``"zoh"`` a held state drifts from the vehicle's and the
        rule fires almost every step (``benchmarks/bench_codesign.py --holds``).
    consensus_rule : {"stays", "first"}, default "stays"
        What counts as consensus in the ranking and in :attr:`CoDesign.consensus_time`: the
        first time after which ``max_i |v_i − v_0| < 10⁻²`` holds until the end of the run
        (``"stays"``), or the first time it holds at all (``"first"``, the paper's index, which
        a slow design can meet by one dip below the tolerance). Recorded in
        ``search["consensus_rule"]``.
    consensus_runs : {"every", "attack"}, default "every"
        Which ranking runs must reach consensus (by ``max_consensus_time``) for a
        ``"min_broadcasts"`` design to rank among those in time: ``"every"`` run (no attack
        and attack), or the ``"attack"`` runs only (the certified class's scenario; needs an
        attack). With ``"attack"`` on the episode route (``certificate``) and the gain grid,
        the search also screens a finer lattice for designs whose attacked consensus lasts
        (below). Recorded in ``search["consensus_runs"]``.
    certificate : {"one_step", "episode", "auto"}, default "one_step"
        How the attack class ``budget`` is certified. ``"episode"``: the clock-automaton
        certificate of the triggered loop over the dwell class ``D(a, g)`` (one quadratic per
        mode and attack phase/clock value, :mod:`platoon_design.codesign._episode`), ``σ``
        maximised by bisection on it; the certified decay per period is
        :attr:`CoDesign.period_decay`. It contains the one-step form, and each pair's
        one-step ``σ`` is taken when larger, so it never certifies a smaller ``σ`` for a
        pair. ``"one_step"``: the one-step ``(α, γ)`` fraction bound (module docstring).
        ``"auto"``: ``"episode"`` for a dwell class (``DwellTime`` or ``AttackSequence``)
        with ``scheme="static"`` and ``objective`` other than ``"max_budget"``, else
        ``"one_step"``. Recorded in ``search["certificate"]``. The default stays
        ``"one_step"``: the episode route costs several times as long (one joint Clarabel
        solve of ``(2a + g)·m`` LMIs per decided step, ``m`` distinct eigenvalues; single-mode
        screens bound it first; ``benchmarks/bench_codesign_episode.py`` times both routes
        in one process) and the consumers
        of a design's one-step rates (:func:`~platoon_design.codesign.comparison`, the
        envelope) read ``budget``, which on the episode route is the one-step fraction at
        the episode's ``σ`` (below the required one; ``covered`` is the episode's).
        With ``"min_broadcasts"`` on the gain grid and ``consensus_runs="attack"`` the
        episode route also screens the finer lattice of ``2·grid`` points per axis: each
        pair's attacked runs simulated at its cap ``σ*(K)``, those whose consensus lasts
        (``consensus_rule``, by ``max_consensus_time``) certified in the order of their
        broadcasts, one per level of the nested lattice (``search["lasting"]``;
        ``codesign._episode_search.lasting_screen``). Its winner may not have reached a
        lasting consensus without attack within ``steps`` (its
        ``consensus_time["no_attack"]`` is NaN), which is why it is not the default.
    progress : bool, default False
        Show a progress bar per stage (screen, simulate, certify) on stderr (tqdm when
        installed, else a line per second), and the topology search's progress lines.

    Returns
    -------
    CoDesign or DirectedCoDesign
        ``DirectedCoDesign`` on a directed topology or under a partial attack (Notes).

    Raises
    ------
    ResourceLimitError
        Checked before anything is allocated or solved: the gain pool (``grid``,
        ``topologies``, ``gain``) or one simulation (``steps``) would not fit in memory, the
        estimated work exceeds 600 s without a ``time_limit`` (the message names the
        argument that dominates: ``grid``, ``topologies``, ``gain``, ``candidates``,
        ``steps`` or ``n``), or ``time_limit`` cannot pay for a single design.
    CertificateSearchError
        ``time_limit`` ran out before any design was certified (``condition="time_limit"``);
        or nothing certified while some screened pair stopped at a numerical limit (a solver
        fault, the decay LMI not certifying a rate its closed form admits, no finite growth
        from the joint LMI) and its certificate at ``σ = min_sigma`` failed too: no proof
        that no design exists. The message names each limit and how many candidates hit it
        (``details["limits"]``); ``codesign.search._numerical_limit`` says what counts as a
        proof.
    InfeasibleLimitsError
        The limits admit no topology.
    InfeasibleDesignError
        Every screened pair failed by proof (a closed form or a required budget not met), so
        no screened design certifies the requirements (condition ``"required budget"`` or
        ``"required decay"``; ``details["best_budget"]`` holds the best certified budget
        found at ``σ = min_sigma``); or the winner's independent re-check
        (:func:`~platoon_design.triggering.modal.recheck_modal`, every ``N``) refutes its
        certificate (condition ``"certificate re-check"``).
    NotSupportedError
        On the directed / partial-attack route (below): ``scheme="dynamic"``,
        ``BandwidthLimits`` with a partial attack (the search returns undirected
        topologies; give a Topology), or a ``gain`` that is none of its ``design_gains``
        candidates. Other combinations: the cells of the support matrix
        (:mod:`platoon_design._support`).
    ValueError, TypeError
        Bad input (``σ < 0``, ...).

    Notes
    -----
    **Directed topologies and partial attacks** (PF, PLF, TPF, TPLF, any digraph with a
    spanning tree from the leader; ``GainAttack(targets=...)``): the modal certificate does
    not apply (no orthonormal eigenbasis; a partial attack couples the modes), so
    :func:`co_design` takes the route of :mod:`platoon_design.codesign.directed` and returns a
    :class:`~platoon_design.codesign.directed.DirectedCoDesign`: ``candidates`` gains of
    :func:`~platoon_design.design_gains` (Riccati, LMI, Riccati at neighbouring ``ξ``), each
    certified by :func:`~platoon_design.triggering.design_triggering` (``objective=
    "max_sigma"``: the graph-weighted per-vehicle S-procedure on the whole error system,
    ``V = δᵀ(Π ⊗ P)δ``, one dense ``2nN×2nN`` block, ``n·N ≤ 96`` else
    ``ResourceLimitError``), ranked by ``objective`` (simulated broadcasts for
    ``"min_broadcasts"``), re-checked by a dense numpy rebuild of the closed loop on
    construction and in ``from_dict``. ``grid``, ``kp_range``, ``topologies``,
    ``provisional``, ``time_limit``, ``progress`` and ``consensus_runs`` do not apply there.

    Examples
    --------
    >>> from platoon_design import Topology, GainAttack
    >>> top = Topology.from_edges(6, [(0, 1), (0, 2), (0, 3), (1, 4), (2, 5), (3, 6)])
    >>> d = co_design(top, attack=GainAttack(), budget=0.05, objective="max_sigma",
    ...               gain=[[0.267, 1.369]])
    >>> d.sigma > 1e-3, d.budget > 0.05
    (True, True)
    >>> from platoon_design import PlatoonModel, design_gains
    >>> lag, bd = PlatoonModel.actuator_lag(0.2, tau=0.5), Topology.bidirectional(3)
    >>> d = co_design(bd, model=lag, attack=None, objective="max_sigma",
    ...               gain=design_gains(bd, lag).K, steps=40)
    >>> d.K.shape, d.certificate.P_modes.shape, d.sigma > 0
    ((1, 3), (3, 3, 3), True)
    >>> d = co_design(Topology.predecessor_following(3), attack=None, objective="max_sigma",
    ...               candidates=1, steps=40)  # directed: the graph-weighted route
    >>> type(d).__name__, d.recheck["holds"], d.sigma > 0
    ('DirectedCoDesign', True, True)
    """
    t_start = time.perf_counter()
    time_limit = check_real("time_limit", time_limit, low=0.0, low_open=True, allow_none=True)
    check_type("progress", progress, bool)
    model = PlatoonModel() if model is None else check_type("model", model, PlatoonModel)
    hold = check_choice("hold", hold, ("predictor", "zoh"))
    consensus_rule = check_choice("consensus_rule", consensus_rule, ("stays", "first"))
    consensus_runs = check_choice("consensus_runs", consensus_runs, ("every", "attack"))
    if consensus_runs == "attack" and attack is None:
        raise ValueError("consensus_runs='attack' needs an attack (attack=GainAttack(...))")
    certificate = check_choice("certificate", certificate, ("auto", "episode", "one_step"))
    if hold != "predictor" and not model.is_paper_model:
        from ..errors import NotSupportedError

        raise NotSupportedError(
            f"co_design: hold={hold!r} is simulated for the Euler double integrator only (the "
            "ranking simulations of any other model run simulate_general, predictor hold)"
        )
    check_type("attack", attack, GainAttack, allow_none=True)
    objective = check_choice("objective", objective, OBJECTIVES)
    required_decay = check_real("required_decay", required_decay, low=0.0, high=1.0, high_open=True)
    min_sigma = check_real("min_sigma", min_sigma, low=0.0)
    max_ct = check_real(
        "max_consensus_time", max_consensus_time, low=0.0, low_open=True, allow_none=True
    )
    grid = check_int("grid", grid, low=2)
    topologies = check_int("topologies", topologies, low=1)
    candidates = check_int("candidates", candidates, low=1)
    provisional = check_real("provisional", provisional, low=0.0, high=1.0, low_open=True)
    steps = check_int("steps", steps, low=1)
    n = check_int("n", n, low=1, allow_none=True)
    seed = check_int("seed", seed, low=0)
    scheme = check_choice("scheme", scheme, ("static", "dynamic"))
    mu0 = check_real("mu0", mu0, low=0.0, low_open=True)
    _check_kp_range(kp_range)
    check_type("attack_sequence", attack_sequence, AttackSequence, allow_none=True)
    if objective == "max_budget" and attack is None:
        raise ValueError("objective='max_budget' needs an attack")
    # the support matrix (platoon_design._support) refuses what co_design cannot certify,
    # by name, before any gain of another model's shape reaches the screening
    given_topology = topology_or_limits if isinstance(topology_or_limits, Topology) else None
    require_supported("co_design", given_topology, model, attack=attack)
    partial_attack = attack is not None and attack.targets is not None
    if directed_route(given_topology, attack) or (given_topology is None and partial_attack):
        # a directed H or a partial attack: the graph-weighted per-vehicle S-procedure
        # (platoon_design.codesign.directed), candidate gains of design_gains ranked by simulation
        _directed.refuse_options(scheme=scheme, hold=hold, given_topology=given_topology)
        _directed.check_size(given_topology, model)
        r_req, _ = _required(budget, attack)
        x0s = _scenarios(given_topology.n, steps, initial_states, seed, model)
        seq = attack_sequence
        if seq is None and attack is not None:
            seq = AttackSequence.reference(steps, sampling_time=model.sampling_time)
        setup = _Setup(
            model=model, attack=attack, objective=objective, r_req=r_req,
            required_decay=required_decay, min_sigma=min_sigma, max_ct=max_ct,
            provisional=provisional, candidates=candidates, steps=steps, x0s=x0s, seq=seq,
            scheme=scheme, mu0=mu0, solver=solver, seed=seed, hold=hold,
            consensus_rule=consensus_rule,
        )  # fmt: skip
        timings = {}
        out = _directed.run(
            given_topology, setup, r_req=r_req, candidates=candidates, timings=timings,
            gain=None if gain is None else _gains(gain, model.n_states),
        )  # fmt: skip
        out.search["timings"]["total"] = time.perf_counter() - t_start
        return out
    gain_arr = None if gain is None else _gains(gain, model.n_states)
    r_req, r_class = _required(budget, attack)
    n = _followers(topology_or_limits, n)
    x0s = _scenarios(n, steps, initial_states, seed, model)
    given = isinstance(topology_or_limits, Topology)
    estimate = check_resources(
        n=n,
        pairs_per_topology=len(gain_arr) if gain_arr is not None else grid * grid,
        pairs_arg=(
            f"gain (M={len(gain_arr)} candidate gains)" if gain_arr is not None else f"grid={grid}"
        ),
        topologies=1 if given else topologies,
        topologies_arg="a fixed topology" if given else f"topologies={topologies}",
        candidates=candidates,
        steps=steps,
        scenarios=len(x0s),
        attacked=attack is not None,
        objective=objective,
        time_limit=time_limit,
    )
    gains = None if gain_arr is None else _gain_list(gain_arr)
    clock = Clock(t_start, time_limit, n, steps)
    tops, top_info = _topologies(
        topology_or_limits, n, topologies, clock.search_limit(), progress=progress
    )
    for top in tops:
        _symmetric_modes(top, "co_design")
    if gains is None and not model.is_paper_model:
        # Lemma 1's window is the Euler closed form: a grid around design_gains' K instead
        gains = _gain_list(_model_gain_grid(model, tops, kp_range, grid))
    _check_full_attack(attack, n)
    seq = attack_sequence
    if seq is None and attack is not None:
        seq = AttackSequence.reference(steps, sampling_time=model.sampling_time)
    setup = _Setup(
        model=model,
        attack=attack,
        objective=objective,
        r_req=r_req,
        required_decay=required_decay,
        min_sigma=min_sigma,
        max_ct=max_ct,
        provisional=provisional,
        candidates=candidates,
        steps=steps,
        x0s=x0s,
        seq=seq,
        scheme=scheme,
        mu0=mu0,
        solver=solver,
        seed=seed,
        hold=hold,
        consensus_rule=consensus_rule,
    )
    form = _certificate_form(certificate, r_class, attack, scheme, objective)
    info = {
        "topologies": top_info,
        "objective": objective,
        "hold": hold,
        "certificate": form,
        "consensus_rule": consensus_rule,
    }
    timings = {"screen": 0.0, "simulate": 0.0, "certify": 0.0}

    info["estimate"] = estimate
    npairs = sum(
        len(gains) if gains is not None else len(_gain_grid(model, _lam_max(t), kp_range, grid))
        for t in tops
    )

    # -- 1. screen (topology, gain) pairs by the closed form and the spectral budget limit
    t0 = time.perf_counter()
    bar = Bar(progress, npairs, "co_design: screen")
    episode = form == "episode"
    try:
        # the episode route needs no one-step budget: screen by the decay limit alone
        screen_setup = replace(setup, r_req=None) if episode else setup
        pool = _screen(tops, gains, kp_range, grid, screen_setup, clock=clock, bar=bar)
        if episode:
            pool = _period_screen(pool, tops, setup, r_class)
    finally:
        bar.close()
    timings["screen"] = time.perf_counter() - t0
    info["screened"] = len(pool)
    # -- 2. order the pool by the objective's proxy
    bar = Bar(progress and objective == "min_broadcasts", len(pool), "co_design: simulate")
    try:
        order = _order(pool, tops, setup, info, timings, clock=clock, bar=bar)
    finally:
        bar.close()
    # -- 2b. the episode route on the gain grid: the finer lattice's pairs whose attacked runs
    #        keep a lasting consensus at their cap σ*(K), most frugal first (issue 22)
    lasting = None
    if episode and objective == "min_broadcasts" and gains is None and consensus_runs == "attack":
        lasting = _es.lasting_screen(
            tops, kp_range, grid, setup, r_class, info, clock=clock, timings=timings
        )
    # -- 3. certify in that order (σ by bisection on the certificate), keep `candidates`
    t0 = time.perf_counter()
    bar = Bar(progress, min(len(pool), 4 * candidates), "co_design: certify")
    episodes: dict = {}
    try:
        if episode:
            certified, episodes = _es.certify_pool(
                pool, order, tops, setup, info, r_class, clock=clock, bar=bar, lasting=lasting
            )
        else:
            certified = _certify_pool(pool, order, tops, setup, info, clock=clock, bar=bar)
    finally:
        bar.close()
    timings["certify"] = time.perf_counter() - t0
    # -- 4. final ranking (simulated at the certified σ; with scheme="dynamic" each certified
    #       design also tries its dynamic rule) and the winner's re-checks
    runs = ("attack",) if consensus_runs == "attack" else None
    every = ["no_attack"] + (["attack"] if attack is not None and seq is not None else [])
    info["consensus_runs"] = list(runs) if runs else every
    ranked, info["ranking"] = _rank(certified, tops, setup, timings, clock=clock, runs=runs)
    _, cert, ti, K, b, ct, dyn, dyn_info = ranked[0]
    if scheme == "dynamic":
        info["dynamic"] = dyn_info
    info["time_limit_reached"] = bool(clock.reached)
    if time_limit is not None:
        info["time_limit"] = clock.report()
    ep = episodes.get(id(cert))
    return _assemble(tops[ti], K, cert, dyn, b, ct, r_class, setup, info, timings, t_start, ep)


def _certificate_form(certificate, r_class, attack, scheme, objective) -> str:
    """``"episode"`` or ``"one_step"`` for ``certificate`` (docstring of :func:`co_design`)."""
    dwell = attack is not None and r_class is not None and "max_attack" in r_class
    fits = dwell and scheme == "static" and objective != "max_budget"
    if certificate == "episode" and not fits:
        from ..errors import NotSupportedError

        raise NotSupportedError(
            "co_design: certificate='episode' certifies a dwell class (budget=DwellTime or an "
            "AttackSequence) under an attack with scheme='static' and objective "
            "'min_broadcasts' or 'max_sigma'; use certificate='one_step' otherwise"
        )
    if certificate == "auto":
        return "episode" if fits else "one_step"
    return certificate


def _period_screen(pool, tops, setup, r_class):
    """The pool without the pairs that no certificate of the class can certify at ``σ = 0``."""
    out = _es.period_pool(pool, tops, setup, r_class["max_attack"], r_class["min_gap"])
    if not out:
        raise InfeasibleDesignError(
            f"no screened (topology, gain) pair has a stable worst period map S^g G^k "
            f"(k <= a) of every mode for D({r_class['max_attack']}, {r_class['min_gap']}): no "
            "certificate of the class exists for them (even at sigma = 0)",
            condition="required budget",
            details={"required_budget": setup.r_req, "best_budget": None},
        )
    return out


def _followers(topology_or_limits, n) -> int:
    """``N`` before the topology search (the resource estimates need it)."""
    if isinstance(topology_or_limits, Topology):
        return topology_or_limits.n
    if n is None:
        from ..mitigation import BandwidthLimits

        if isinstance(topology_or_limits, BandwidthLimits):
            raise ValueError("n (number of followers) is required with BandwidthLimits")
        raise TypeError(
            "topology_or_limits must be a Topology or BandwidthLimits, "
            f"got {type(topology_or_limits).__name__}"
        )
    return n


def _lam_max(top) -> float:
    return float(np.max(np.asarray(top.eigenvalues, dtype=float)))


def _assemble(top, K, cert, dyn, b, ct, r_class, setup: _Setup, info, timings, t_start, ep=None):
    """The winner's σ = 0 decay and re-check, and the :class:`CoDesign`."""
    model, attack, r_req = setup.model, setup.attack, setup.r_req
    g0 = certify_modal(top, K, sigma=0.0, model=model, solver=setup.solver)
    # every N: recheck_modal checks block by block where the dense 4N×4N matrix is too big
    samples = 4000 if top.n <= 60 else 200
    rc = recheck_modal(cert, top, model=model, samples=samples, rng=setup.seed)
    bad = recheck_failures(rc)
    if bad:
        raise InfeasibleDesignError(
            f"co_design: the independent re-check refutes the winner's certificate "
            f"(sigma={cert.sigma:.6g}, alpha={cert.alpha:.6g}, gamma={cert.gamma}): {bad}",
            condition="certificate re-check",
            details={k: v for k, v in rc.items() if isinstance(v, float)},
        )
    info["timings"] = {**timings, "total": time.perf_counter() - t_start}
    budget = cert.budget if dyn is None else dyn.budget
    return CoDesign(
        objective=setup.objective,
        topology=top,
        K=np.asarray(K, dtype=float).reshape(1, -1),
        attacked_kv=None if attack is None else float(_attacked_gain(attack, K)[0, 1]),
        sigma=cert.sigma,
        gain_decay=g0.alpha,
        alpha=cert.alpha if dyn is None else dyn.alpha,
        gamma=cert.gamma if dyn is None else dyn.gamma,
        budget=budget,
        required_budget=r_req,
        required_class=r_class,
        covered=None
        if r_req is None
        else bool(ep is not None or (budget is not None and budget > r_req)),
        broadcasts=b,
        consensus_time=ct,
        certificate=cert,
        recheck=rc,
        search=info,
        scheme="static" if dyn is None else "dynamic",
        dynamic=dyn,
        mu0=None if dyn is None else setup.mu0,
        model=model,
        episode=ep,
        period_decay=None if ep is None else ep.period_decay,
    )
