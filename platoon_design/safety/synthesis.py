r"""String-stable synthesis: gains, the smallest headway, and certificates of decay and input.

:func:`design_string_stable` searches the gain ``K`` of ``u_i = K q̂_i + ff`` (the controller of
:mod:`platoon_design.safety._loop`: time headway ``h``, acceleration feed-forward, a delay of
``d`` steps) that minimises the worst per-link peak ``sup_ω |Γ_i(e^{jωT})|`` of the
string-stability sweep subject to a decay rate, and returns a :class:`StringStableDesign`
carrying three certificates, each re-checked with numpy on construction (also when read back
from JSON, so a forged file is refused):

* **decay**: a Lyapunov matrix ``P ≻ 0`` with ``AᵀPA − ρ̄²P ≺ 0`` for the error system
  ``X⁺ = AX + Bw`` of the string, so every error state decays at least like ``ρ̄ᵗ``
  (``‖X(t)‖_P ≤ ρ̄ᵗ ‖X(0)‖_P`` for ``w = 0``);
* **string stability**: the sweep of the spacing links ``|T_i/T_{i−1}|`` (``i ≥ 2``) of
  :func:`~platoon_design.safety.string_stability` is ``≤ 1 + tolerance``, and a KYP certificate
  bounds the worst *input* link, ``|U_j| ≤ γ |U_{j−1}|`` at every frequency (``U_0 = w``),
  ``γ ≤ 1 + tolerance``. For PF the two are the same transfer: with ``e_i = F(z) u_{i−1}`` and
  ``u_i = Γ(z) u_{i−1}`` for every follower, ``T_i/T_{i−1} = U_{i−1}/U_{i−2} = Γ``. The
  spacing link itself is not certified by KYP here: with feed-forward, ``T_1`` and ``T_2``
  both vanish at ``z = 1`` and the strict KYP LMI of their ratio has no solution (Clarabel
  also fails on it once the common zero is factored out, ``B → (I − A)⁻¹B``); the input
  link, ``U_0 = w``, is a bounded-real certificate with no such degeneracy;
* **input bound**: for ``‖X(0)‖₂ ≤ r₀`` (initial error, in the coordinates of
  :func:`~platoon_design.safety.error_system`) and a leader acceleration ``|w(t)| ≤ w̄``, every
  follower's input obeys, for all ``t ≥ 0``,

  ``|u_i(t)| ≤ β_i r₀ + ℓ1_i w̄``,

  with ``c_i`` the row of ``u_i = c_i X + D_i w``. The free response:
  ``β_i = max(max_{t<K} ‖c_i A^t‖₂, √(c_i P⁻¹ c_iᵀ) ‖P^½ A^K‖₂)`` (for ``t ≥ K``,
  ``|c_i A^t y| ≤ √(c_i P⁻¹ c_iᵀ) ‖A^t y‖_P`` and ``‖A^t y‖_P ≤ ‖A^K y‖_P`` since
  ``‖A x‖_P ≤ ρ̄ ‖x‖_P``). The forced response: ``ℓ1_i``, an upper bound of the ℓ1 norm of
  the impulse response ``w → u_i``, ``|D_i| + Σ_{k<K} |c_i A^k B|`` plus the tail
  ``√(c_i P⁻¹ c_iᵀ) ‖A^K B‖_P / (1 − ρ̄)``.

Long predecessor strings (the structured route)
-----------------------------------------------
A dense ``P`` and ``A^K`` cost ``O(n³)`` (``N = 1000`` did not finish in 500 s). When the
error system has more than ``_DENSE_STATES`` (60) states and is *shift invariant*
(:func:`~platoon_design.safety._chain_bounds.is_shift_invariant`: predecessor following with
identical followers), the certificates are taken on the link and the head, as
:mod:`platoon_design.triggering.chain` does for the trigger: every spacing link and input
link is the same transfer ``Γ``, so the sweeps run on the first three followers and the KYP
certificate on follower 1; the decay certificate is the weighted block-diagonal one of
:func:`~platoon_design.safety._bounds.block_decay` (``O(N)``, banded re-check), stored as
``decay_weight``/``decay_blocks``/``decay_shared`` with ``lyapunov=None``; the input bound
is :func:`~platoon_design.safety._chain_bounds.chain_input_bound` (the same quantity,
``|u_i| ≤ β_i r₀ + ℓ1_i w̄``, with ``β_i`` split over the source vehicles by Cauchy–Schwarz
— looser by at most ``√(Σ_{j≤i} β_j² + β_i²)/β_i`` — and the exact ℓ1 sums up to tails below
``10⁻⁶``). Smaller strings keep the dense route unchanged; past 60 states the dense route's certified
rate degrades (a dense Stein solve of a nearly defective ``A``) and its input bound with it,
so the structured one is both faster and tighter there.

What is certified about the headway
-----------------------------------
With ``headway=None`` the smallest headway is searched by bisection on ``h`` (each probe runs
the gain search). The returned ``h`` is string stable with the certificates above. Smaller
headways are those at which *the search found no gain*; this is not a proof that none exists
(the gain search is local), except where the module states a proof (below).

PLF and BD: the spacing policy, and what the search finds
---------------------------------------------------------
The desired gap to a neighbour ``j`` that is not adjacent is, by default
(``spacing="cumulative"``, :mod:`~platoon_design.safety._loop`), the sum of the gaps in
between, ``Σ_{k=j+1..i} (r + h v_k)``: the desired position of follower ``i`` is
``p_0 − Σ_{k≤i} (r + h v_k)`` whichever neighbour it is measured from, so a constant leader
acceleration leaves every spacing error at zero. Under the policy ``(i − j)(r + h v_i)``
(``spacing="own"``) a constant leader acceleration ``w`` leaves ``e_1 → 0`` while, in steady
state (every ``a_k = w``, so ``v_{k−1} − v_k = h w``), the leader term of vehicle 2 equals
``e_1 + e_2 + h(v_1 − v_2) = e_2 + h² w``; ``K q̂_2 = 0`` with ``k_p > 0`` then gives
``e_2 = −h² w / 2``. So ``T_2(1) ≠ 0 = T_1(1)`` and the link ``|T_2 / T_1|`` is unbounded
near ``ω = 0``: for ``h > 0`` no gain makes a predecessor–leader-following string link-wise
string stable under that policy. Under the cumulative policy the DC obstruction is gone, but
the gain search (one ``K`` for every neighbour) does not find a string-stable equal-weight
PLF or BD gain for the actuator-lag model at ``h ≤ 0.6 s`` (a weighted PLF is, below); the
search reports it as
:class:`~platoon_design.errors.CertificateSearchError` (not a proof). The search evaluates a
short string (``search_n`` followers), and PLF links are not one transfer: a soft gain whose
links on 4 followers are all within ``1 + 10⁻⁴`` exceeds 1.05 from link 5 on
(``test_synthesis.py``), so a gain found on a short string is checked on the whole topology
(the certificates are) and a search for PLF has to look at more followers than PF.

Weighted PLF: string stable, and what the leader weight does
-----------------------------------------------------------
``Topology.predecessor_leader_following(n, leader_weight=ε)`` keeps the predecessor arcs and
follower 1's pin at weight 1 and gives the leader's arcs to followers ``2..N`` the weight
``ε``; ``design_string_stable(..., leader_weight=ε)`` designs on it and
``leader_weight="search"`` returns the largest certified ``ε`` (:func:`largest_certified_weight`).
With ``search_n = N`` (the PLF links are not one transfer) the lag model at ``h = 0.6 s`` and
a one-step delay is certified at ``ε = 0.01`` for ``N = 10``, not at ``ε = 1``
(``tests/safety/test_plf_string.py``, ``benchmarks/bench_string.py`` print the figures).

*At low frequency* (continuous time, leading order in ``s``; ``θ`` the delay, ``k_a`` the
acceleration gain): write ``X_i`` for the leading coefficient of ``e_i``. Follower 1 hears
the leader, follower ``i ≥ 2`` its predecessor and ``ε`` times the cumulative error to the
leader, so ``X_1 = b_1`` and ``(1 + ε) X_i = b_i − ε Σ_{k<i} X_k`` (``i ≥ 2``), i.e.
``(1 + ε) S_i = S_{i−1} + b_i`` for ``S_i = Σ_{k≤i} X_k``, and ``|T_i/T_{i−1}| → |X_i/X_{i−1}|``
as ``ω → 0``.

* With an *ideal* derivative ``C(s) = k_p + k_v s + k_a s²`` on the spacing error (the
  idealisation), ``b_i = −(h − θ)`` for every ``i``: ``X_2/X_1 = (1 − ε)/(1 + ε)`` and
  ``X_i/X_{i−1} = 1/(1 + ε)`` for ``i ≥ 3`` (0.9802 and 0.9901 at ``ε = 0.01``). At
  ``ε = 1`` the leading term of every ``X_{i≥2}`` cancels and the next order gives
  ``(2^{i−1} − 1)/(2^{i−1} − 2) > 1`` (3/2 at link 3): the idealised equal-weight PLF is
  never string stable, and that is all the idealised argument says — it is the equal
  weight, not the leader, that it rules out.
* The toolbox's controller has ``h a_i`` only in the velocity channel (Ploeg's form: the
  acceleration channel lacks ``h`` times the jerk), which adds ``k_a h`` times the summed
  jerks of the cumulative error, an ``O(s)`` term of the same order as the others:
  ``b_i = −((h − θ) + k_a h g_i)`` with ``g_i = (H·tril(1)·1)_i = 1 + ε i`` (``g_1 = 1``).
  At ``ε = 1`` this gives ``X_i = −k_a h`` for every ``i ≥ 2``: the links ``i ≥ 3`` tend to
  exactly 1, not 3/2. At the ``N = 10``, ``ε = 0.01`` design of ``test_plf_string.py``
  (``k_a < 0``) the sampled DC ratios (``(I − A)⁻¹`` moments) are 0.9482 at link 2 and
  0.9732 → 0.9695 on links 3–10, the recursion's to ``3·10⁻⁴`` (both computed in the test),
  below the idealised 0.9802 and 0.9901. Down a long string ``X_i → −k_a h``, so the DC
  ratios tend to 1.

*Why the weight must shrink with N.* At every frequency the errors of followers ``i ≥ 2``
obey a constant-coefficient recursion (of order 2 in ``(U_i, E_i)`` for the idealised
controller, ``E_i`` the cumulative error): ``T_i`` is a sum of a predecessor mode (the PF
link, ``λ_2``) and a leader mode (``λ_1``, exactly 1 at ``h = 0``, where ``e_i`` is one
geometric mode and every link ``i ≥ 3`` is the same transfer), the latter's coefficient
of order ``ε``. Where ``|λ_2| < |λ_1|`` the leader mode overtakes the predecessor mode
after ``≈ log(1/ε)/log|λ_1/λ_2|`` vehicles; where their phases oppose there, ``|T_i|``
dips and the next link spikes (that ``N = 10`` design resized to 12 followers has a link of
5.6, link 11). So
one ``ε`` does not serve every ``N``: the largest certified weight falls roughly
geometrically with ``N`` (``benchmarks/bench_string.py`` prints the weight search's answer
at ``N = 10, 20, 40``, seeded by the ``N = 10`` gain), and the weight search is on the whole
topology.

The smallest headway of a fixed gain and Ploeg et al.'s CACC are in
:mod:`platoon_design.safety.headway`.

References: Ploeg, van de Wouw, Nijmeijer, "Lp string stability of cascaded systems",
IEEE TCST 2014; Ploeg, Scheepers, van Nunen, van de Wouw, Nijmeijer, "Design and experimental
evaluation of cooperative adaptive cruise control", IEEE ITSC 2011.
"""

from __future__ import annotations

import math

import numpy as np

from .._checks import check_choice, check_int, check_real
from ..errors import CertificateSearchError, InfeasibleDesignError
from ..model import PlatoonModel
from ..topology import Topology
from ._bounds import input_bound, lyapunov_decay
from ._loop import FEEDFORWARD, SPACING
from ._string_design import _MAX_TOLERANCE, StringStableDesign
from ._string_search import _design_at, _seed_design, input_link_peaks
from .analysis import plf_family

__all__ = [
    "StringStableDesign",
    "design_string_stable",
    "input_bound",
    "input_link_peaks",
    "largest_certified_weight",
    "lyapunov_decay",
]


def largest_certified_weight(probe, *, low: float, high: float = 1.0, factor: float = 1.25):
    """The largest leader weight in ``[low, high]`` at which ``probe`` certifies a design.

    ``probe(w)`` returns a design or ``None`` (nothing certified at ``w``). The top ``high`` is
    tried first (certified: done), then ``low`` (not certified: ``None``), then a bisection
    in ``log w`` until the bracket is within ``factor``. Returns ``(w, design, probes)``
    with ``w`` the *largest certified* weight tried (not the last one tried) and its design,
    or ``(None, None, probes)``; ``probes`` are the ``(w, certified)`` in the order tried.
    A search (certification is not monotone in ``w`` in general), not a proof that no
    larger weight is certified.

    Examples
    --------
    >>> w, d, probes = largest_certified_weight(lambda w: w if w <= 0.01 else None, low=1e-4)
    >>> 0.008 <= w <= 0.01, d == w, probes[:2]
    (True, True, [(1.0, False), (0.0001, True)])
    """
    probes: list[tuple[float, bool]] = []

    def tried(w):
        d = probe(w)
        probes.append((w, d is not None))
        return d

    best = tried(high)
    if best is not None:
        return high, best, probes
    best = tried(low)
    if best is None:
        return None, None, probes
    lo, hi = low, high
    while hi / lo > factor:
        mid = math.sqrt(lo * hi)
        got = tried(mid)
        if got is not None:
            lo, best = mid, got
        else:
            hi = mid
    return lo, best, probes


def design_string_stable(
    topology: Topology,
    model: PlatoonModel,
    *,
    headway: float | None = None,
    feedforward: str = "predecessor",
    delay_steps: int = 0,
    filtered: bool = False,
    spacing: str = "cumulative",
    decay: float | None = None,
    max_input: float | None = None,
    initial_radius: float = 1.0,
    leader_accel: float = 1.0,
    tolerance: float = 1e-3,
    K0=None,
    search_n: int = 3,
    max_headway: float = 2.0,
    headway_resolution: float = 0.01,
    maxfev: int = 200,
    leader_weight: float | str | None = None,
    min_leader_weight: float = 1e-6,
    weight_factor: float = 1.25,
) -> StringStableDesign:
    """A string-stable gain (and, with ``headway=None``, the smallest headway found).

    Parameters
    ----------
    topology : Topology
    model : PlatoonModel
        One input; state 0 position, state 1 velocity (e.g. ``PlatoonModel.actuator_lag``).
    headway : float, optional
        Time headway ``h ≥ 0`` (s); ``None`` searches the smallest (module docstring).
    feedforward : {"predecessor", "leader", "none"}, default "predecessor"
    delay_steps : int, default 0
        Communication delay of the feed-forward (steps), e.g. ``round(0.1 / T)``.
    filtered : bool, default False
        Ploeg's filtered CACC form (:func:`~platoon_design.safety.error_system`).
    spacing : {"cumulative", "own"}, default "cumulative"
        Desired gap to a non-adjacent neighbour (module docstring).
    decay : float, optional
        Required certified decay rate per step ``ρ̄ < 1``. Default: the search keeps the
        spectral radius below 0.98 and the certified ``ρ̄`` is reported, not required.
    max_input : float, optional
        Required certified bound on every ``|u_i|`` (m/s²) for ``‖X(0)‖ ≤ initial_radius`` and
        ``|w| ≤ leader_accel``: the search penalises gains above it, a certified design above
        it counts as not found (a headway probe fails; with a given headway,
        :class:`CertificateSearchError`).
    initial_radius, leader_accel : float, default 1.0
        ``r₀`` and ``w̄`` of the input bound.
    tolerance : float, default 1e-3
        String stable means every link ``≤ 1 + tolerance`` (certified); at most 0.05.
    K0 : array_like, optional
        Starting gain of the search (default: three seeds).
    search_n : int, default 3
        Followers of the string the search evaluates (the same family resized; the
        certificates are on ``topology`` itself). PLF links are not one transfer: a gain
        searched on a short PLF string is seldom certified on a longer one, so give
        ``search_n = topology.n`` there.
    max_headway : float, default 2.0
        Upper end of the headway bisection.
    headway_resolution : float, default 0.01
        Width (s) at which the bisection stops.
    maxfev : int, default 200
        Nelder–Mead evaluations per seed.
    leader_weight : float or "search", optional
        For a predecessor–leader-following ``topology`` (PLF or TPLF, any weight): the
        weight ``ε`` of the leader's arcs to the followers that are not its successors
        (``Topology.predecessor_leader_following(n, r=r, leader_weight=ε)``, module
        docstring "Weighted PLF"). A number designs at that weight; ``"search"`` returns the
        design at the largest certified weight in ``[min_leader_weight, 1]``
        (:func:`largest_certified_weight`: 1 first, then a bisection in ``log ε``), every
        probe a full gain (and headway) search. Default: ``topology`` as given.
    min_leader_weight : float, default 1e-6
        Lower end of the weight search.
    weight_factor : float, default 1.25
        The weight search stops when its bracket ``[lo, hi]`` has ``hi / lo ≤ weight_factor``.

    Returns
    -------
    StringStableDesign
        With ``leader_weight`` (and, for a search, ``weight_probes``) when a weight was given.

    Raises
    ------
    CertificateSearchError
        The search found no certified gain (not a proof that none exists).
    InfeasibleDesignError
        The certified input bound exceeds ``max_input``.
    ValueError, TypeError
        Bad arguments (the message names the argument).
    """
    if not isinstance(topology, Topology):
        raise TypeError(f"topology must be a Topology, got {type(topology).__name__}")
    if not isinstance(model, PlatoonModel):
        raise TypeError(f"model must be a PlatoonModel, got {type(model).__name__}")
    check_choice("feedforward", feedforward, FEEDFORWARD)
    check_choice("spacing", spacing, SPACING)
    d = check_int("delay_steps", delay_steps, low=0, high=10_000)
    if not isinstance(filtered, bool):
        raise TypeError(f"filtered must be a bool, got {type(filtered).__name__}")
    h_given = check_real("headway", headway, low=0.0, allow_none=True)
    rate_target = check_real("decay", decay, low=0.0, high=1.0, low_open=True, allow_none=True)
    umax = check_real("max_input", max_input, low=0.0, low_open=True, allow_none=True)
    r0 = check_real("initial_radius", initial_radius, low=0.0)
    wbar = check_real("leader_accel", leader_accel, low=0.0)
    tolerance = check_real("tolerance", tolerance, low=0.0, high=_MAX_TOLERANCE)
    sn = check_int("search_n", search_n, low=2)
    hmax = check_real("max_headway", max_headway, low=0.0, low_open=True)
    hres = check_real("headway_resolution", headway_resolution, low=0.0, low_open=True)
    maxfev = check_int("maxfev", maxfev, low=10)
    wmin = check_real("min_leader_weight", min_leader_weight, low=0.0, high=1.0, low_open=True)
    wfac = check_real("weight_factor", weight_factor, low=1.0, low_open=True)
    family = None
    if leader_weight is not None:
        family = plf_family(topology)
        if family is None:
            raise ValueError(
                f"leader_weight: {topology!r} is not a predecessor-leader-following topology "
                "(Topology.predecessor_leader_following(n, r=r, leader_weight=w), r = 1 or 2 "
                "and n > r); leader_weight needs one"
            )
        if isinstance(leader_weight, str):
            check_choice("leader_weight", leader_weight, ("search",))
        else:
            leader_weight = check_real("leader_weight", leader_weight, low=0.0, low_open=True)
    if K0 is not None:
        try:
            K0 = np.asarray(K0, dtype=float).ravel()
        except (TypeError, ValueError) as exc:
            raise TypeError(f"K0 must be an array of {model.n_states} numbers: {exc}") from None
        if K0.size != model.n_states or not np.all(np.isfinite(K0)):
            raise ValueError(f"K0 must hold {model.n_states} finite gains, got {K0.shape}")
    opts = dict(
        h_given=h_given,
        feedforward=feedforward,
        d=d,
        filtered=filtered,
        spacing=spacing,
        rate_target=rate_target,
        umax=umax,
        r0=r0,
        wbar=wbar,
        tolerance=tolerance,
        sn=sn,
        hmax=hmax,
        hres=hres,
        maxfev=maxfev,
    )
    extra: dict = {}
    if family is None:
        design = _design_at(topology, model, K0, opts)
    elif not isinstance(leader_weight, str):
        top = Topology.predecessor_leader_following(
            topology.n, r=family[0], leader_weight=leader_weight
        )
        design = _design_at(top, model, K0, opts)
        extra = dict(leader_weight=float(leader_weight))
    else:
        seeds = {"K0": K0}

        def probe(w):
            top = Topology.predecessor_leader_following(topology.n, r=family[0], leader_weight=w)
            try:
                found = _design_at(top, model, seeds["K0"], opts)
            except CertificateSearchError:
                found = _seed_design(top, model, seeds["K0"], opts)
                if found is None:
                    return None
            seeds["K0"] = np.asarray(found[0]).ravel()  # the next probe starts from it
            return found

        w, design, probes = largest_certified_weight(probe, low=wmin, factor=wfac)
        if design is None:
            raise CertificateSearchError(
                f"leader_weight: no certified string-stable design at any leader weight in "
                f"[{wmin:g}, 1] ({len(probes)} probes: the weight 1 and min_leader_weight = "
                f"{wmin:g} failed); this is not a proof that none exists",
                condition="string stability",
                details={"weight_probes": probes},
            )
        extra = dict(leader_weight=float(w), weight_probes=tuple(probes))
    K, cert, h_best, hprobes, top = design
    result = StringStableDesign(
        topology=top,
        model=model,
        K=K,
        headway=float(h_best),
        feedforward=feedforward,
        delay_steps=d,
        filtered=filtered,
        tolerance=float(tolerance),
        initial_radius=float(r0),
        leader_accel=float(wbar),
        headway_probes=tuple(hprobes),
        spacing=spacing,
        **extra,
        **cert,
    )
    if umax is not None and not result.max_input <= umax:
        raise InfeasibleDesignError(
            f"max_input: the certified input bound {result.max_input:.6g} m/s^2 exceeds "
            f"max_input = {umax:g}",
            condition="input bound",
            details={"input_bound": result.max_input},
        )
    return result
