r"""String stability of a designed platoon: per-link peaks, growth with ``N``, a KYP certificate.

:func:`string_stability` builds the closed loop of the ``N``-vehicle string driven by the
leader's acceleration ``w`` (:mod:`platoon_design.safety._loop`: error coordinates, so the
leader's integrators never appear), checks that it is Schur stable, and reports

* the transfers ``T_i(z)`` from ``w`` to the spacing errors ``e_i`` on a refined frequency
  grid: ``‖w → e_i‖∞``, the end-to-end gains ``‖w → e_i‖∞ / ‖w → e_1‖∞`` and the per-link
  peaks ``sup_ω |Γ_i(e^{jωT})|`` with ``Γ_i = T_i / T_{i−1}`` (the transfer ``e_{i−1} → e_i``
  of a predecessor-following string; ``Γ_1 = T_1``);
* the ℓ1 norms of the impulse responses ``w → e_i`` (ℓ∞-induced gains from ``w``);
* the verdict ``string_stable`` (every link ``i ≥ 2`` has ``sup |Γ_i| ≤ 1 + tolerance``), and a
  KYP certificate (:mod:`platoon_design.safety._kyp`) of the worst link, ``|T_i| ≤ γ |T_{i−1}|``
  at every frequency, or of the end-to-end bound ``‖w → e_N‖∞ ≤ γ``, re-checked with numpy and
  cross-checked against the sweep (a certificate below the swept peak is refused). On a
  predecessor string every link is the same transfer, ``T_i/T_{i−1} = Γ = U_1/w``, so the
  worst link is certified by the bounded-real lemma of ``w → u_1`` on follower 1 alone (its
  size does not grow with ``N``, and it has slack where the ratio LMI has none: both
  ``T_i`` roll off together, and vanish together at ``z = 1`` with a feed-forward). Other
  topologies use the ratio LMI, which a solver may fail on when ``T_{i−1}`` nearly vanishes
  (:class:`~platoon_design.errors.SolverError`, never a verdict).

References: Ploeg, van de Wouw, Nijmeijer, "Lp string stability of cascaded systems",
IEEE TCST 2014; Seiler, Pant, Hedrick, "Disturbance propagation in vehicle strings",
IEEE TAC 2004.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from .. import _serial
from .._checks import check_choice, check_int, check_real
from .._frames import frame
from ..errors import InfeasibleDesignError, NotSupportedError, SolverError
from ..model import PlatoonModel
from ..topology import Topology
from . import _freq
from ._kyp import KYPCertificate, solve_kyp
from ._loop import FEEDFORWARD, SPACING, ErrorSystem, build_error_system

__all__ = ["StringStability", "error_system", "string_growth", "string_stability"]

#: Largest time headway accepted (s): beyond it a "platoon" is no longer one.
MAX_HEADWAY = 60.0
#: Largest platoon of the string analyses (dense error systems).
_MAX_N = 5000

CERTIFY = ("worst_link", "end_to_end", "none")

_FAMILIES = (
    "predecessor_following",
    "predecessor_leader_following",
    "two_predecessor_following",
    "two_predecessor_leader_following",
    "bidirectional",
    "bidirectional_leader",
)


def plf_family(topology: Topology) -> tuple[int, float] | None:
    """``(r, w)`` when ``topology`` is ``Topology.predecessor_leader_following(n, r=r,
    leader_weight=w)`` for ``r ∈ {1, 2}`` (PLF, TPLF, weighted or not) with ``n > r``, else
    ``None``. ``w`` is the weight of the leader's arc to follower ``r + 1``."""
    if not topology.directed:
        return None
    for r in (1, 2):
        if topology.n <= r:
            continue
        try:
            w = topology.weights[topology.links.index((0, r + 1))]
        except ValueError:
            continue
        if Topology.predecessor_leader_following(topology.n, r=r, leader_weight=w) == topology:
            return r, float(w)
    return None


def _resize(topology: Topology, n: int) -> Topology:
    """The same standard family as ``topology`` with ``n`` followers (a weighted PLF keeps
    its leader weight, :func:`plf_family`)."""
    if n == topology.n:
        return topology
    for name in _FAMILIES:
        build = getattr(Topology, name)
        try:
            same = build(topology.n) == topology
        except ValueError:
            same = False
        if same:
            return build(n)
    family = plf_family(topology)
    if family is not None:
        r, w = family
        return Topology.predecessor_leader_following(n, r=r, leader_weight=w)
    raise NotSupportedError(
        f"n: cannot resize {topology!r} to {n} followers (only the standard families "
        f"{_FAMILIES}, predecessor_leader_following with any leader_weight included, are "
        f"resized); pass a design on the {n}-follower topology instead"
    )


def _parts(design):
    for attr in ("topology", "model", "K"):
        if not hasattr(design, attr):
            raise TypeError(
                f"design must be a GainDesign or StringStableDesign (with topology, model, K), "
                f"got {type(design).__name__}"
            )
    return design.topology, design.model, np.asarray(design.K, dtype=float)


def error_system(
    topology: Topology,
    model: PlatoonModel,
    K,
    *,
    headway: float = 0.0,
    feedforward: str = "none",
    delay_steps: int = 0,
    filtered: bool = False,
    spacing: str = "cumulative",
) -> ErrorSystem:
    """The closed loop of the string as an error system ``X⁺ = AX + Bw``, ``e = CX``.

    Parameters
    ----------
    topology : Topology
    model : PlatoonModel
        One input; state 0 position, state 1 velocity.
    K : array_like, shape (1, n)
        Gain of ``u_i = K q̂_i``.
    headway : float, default 0.0
        Time headway ``h ≥ 0`` (s).
    feedforward : {"none", "predecessor", "leader"}, default "none"
        Acceleration feed-forward received by every follower.
    delay_steps : int, default 0
        Communication delay of the feed-forward (steps).
    filtered : bool, default False
        Ploeg et al.'s CACC form: the input is the state of the filter
        ``h u̇ = −u + K q̂ + ff`` (needs ``headway > 0``).
    spacing : {"cumulative", "own"}, default "cumulative"
        Desired gap to a neighbour ``j`` that is not adjacent (:mod:`~platoon_design.safety._loop`):
        the sum ``Σ_{k=j+1..i} (r + h v_k)`` of the gaps in between, or ``(i − j)(r + h v_i)``
        (what :func:`~platoon_design.simulate` implements). Equal for predecessor following.
        A pinned follower predicts the delayed leader with its received input held
        (``"cumulative"``) or with the model alone, as :func:`~platoon_design.simulate` does
        (``"own"``) (:mod:`~platoon_design.safety._loop`).

    Returns
    -------
    ErrorSystem
    """
    if not isinstance(topology, Topology):
        raise TypeError(f"topology must be a Topology, got {type(topology).__name__}")
    if not isinstance(model, PlatoonModel):
        raise TypeError(f"model must be a PlatoonModel, got {type(model).__name__}")
    h = check_real("headway", headway, low=0.0, high=MAX_HEADWAY)
    check_choice("feedforward", feedforward, FEEDFORWARD)
    d = check_int("delay_steps", delay_steps, low=0, high=10_000)
    if not isinstance(filtered, bool):
        raise TypeError(f"filtered must be a bool, got {type(filtered).__name__}")
    check_choice("spacing", spacing, SPACING)
    if filtered and h <= 0.0:
        raise ValueError("filtered=True needs headway > 0 (the filter's time constant is h)")
    K = np.asarray(K, dtype=float)
    if K.size != model.n_states or not np.all(np.isfinite(K)):
        raise ValueError(
            f"K must hold {model.n_states} finite gains (one per state), got shape {K.shape}"
        )
    if topology.n * (model.n_states + d) > 6000:
        raise NotSupportedError(
            f"n: the dense error system of {topology.n} followers would have "
            f"{topology.n * (model.n_states + d)} states (at most 6000)"
        )
    return build_error_system(
        np.asarray(topology.H, dtype=float),
        np.asarray(model.A, dtype=float),
        np.asarray(model.B, dtype=float),
        K.reshape(1, -1),
        model.sampling_time,
        headway=h,
        feedforward=feedforward,
        delay_steps=d,
        filtered=filtered,
        spacing=spacing,
        prediction="held" if spacing == "cumulative" else "model",
    )


@dataclass(frozen=True, eq=False)
class StringStability(_serial.Record):
    """String-stability analysis of one design (:func:`string_stability`).

    Attributes
    ----------
    n : int
        Followers.
    headway, feedforward, delay_steps, sampling_time
        The spacing policy and feed-forward analysed.
    link_peaks : ndarray, shape (n,)
        ``sup_ω |Γ_i(e^{jωT})|``, ``Γ_i = T_i/T_{i−1}`` (``i = 1``: ``‖w → e_1‖∞``).
    link_frequencies : ndarray, shape (n,)
        Where the peaks are (rad/s).
    norms : ndarray, shape (n,)
        ``‖w → e_i‖∞`` (m per m/s²).
    end_to_end : ndarray, shape (n,)
        ``‖w → e_i‖∞ / ‖w → e_1‖∞``.
    l1_norms : ndarray, shape (n,)
        ℓ1 norms of the impulse responses ``w → e_i`` (the ℓ∞ gains).
    string_stable : bool
        Every link ``i ≥ 2`` peaks at ``≤ 1 + tolerance`` (and so does the certificate of the
        worst link, when certified).
    linf_string_stable : bool
        The ℓ∞ gains do not grow along the string (``l1_norms[i] ≤ (1 + tolerance) l1_norms[i−1]``).
    spectral_radius : float
        Of the closed loop (``< 1``).
    tolerance : float
    certificate : KYPCertificate or None
        KYP certificate of the worst link or of ``‖w → e_N‖∞`` (re-checked on construction).
    swept : float
        The swept value of the certified quantity (``certificate.gamma ≥ swept`` is checked).
    filtered : bool
        Ploeg's filtered CACC form was analysed.
    """

    n: int
    headway: float
    feedforward: str
    delay_steps: int
    sampling_time: float
    link_peaks: np.ndarray = field(repr=False)
    link_frequencies: np.ndarray = field(repr=False)
    norms: np.ndarray = field(repr=False)
    end_to_end: np.ndarray = field(repr=False)
    l1_norms: np.ndarray = field(repr=False)
    string_stable: bool
    linf_string_stable: bool
    spectral_radius: float
    tolerance: float = 1e-3
    certificate: KYPCertificate | None = field(default=None, repr=False)
    swept: float = float("nan")
    filtered: bool = False

    def __post_init__(self) -> None:
        c = self.certificate
        if c is not None and not c.gamma >= self.swept * (1.0 - 1e-6):
            raise SolverError(
                f"certificate of {c.what}: gamma = {c.gamma:.8g} is below the swept value "
                f"{self.swept:.8g}; the certificate and the sweep disagree"
            )

    @property
    def worst_link(self) -> int:
        """Index ``i ≥ 2`` of the largest link peak (``1`` for a single follower)."""
        if self.n < 2:
            return 1
        return int(np.argmax(self.link_peaks[1:]) + 2)

    @property
    def max_link_peak(self) -> float:
        return float(self.link_peaks[1:].max()) if self.n > 1 else float("nan")

    def __repr__(self) -> str:
        cert = "" if self.certificate is None else f", certified_gamma={self.certificate.gamma:.6g}"
        return (
            f"StringStability(n={self.n}, headway={self.headway:g}, feedforward="
            f"{self.feedforward!r}, delay_steps={self.delay_steps}, string_stable="
            f"{self.string_stable}, max_link_peak={self.max_link_peak:.6g}, end_to_end="
            f"{float(self.end_to_end[-1]):.6g}{cert})"
        )

    def to_frame(self):
        """One row per follower: link peak, its frequency, norm, end-to-end gain, ℓ1 norm."""
        return frame(
            "StringStability.to_frame",
            {
                "vehicle": list(range(1, self.n + 1)),
                "link_peak": self.link_peaks.tolist(),
                "link_frequency": self.link_frequencies.tolist(),
                "norm": self.norms.tolist(),
                "end_to_end": self.end_to_end.tolist(),
                "l1_norm": self.l1_norms.tolist(),
            },
            attrs={"string_stable": self.string_stable, "headway": self.headway},
        )


def is_predecessor_string(H: np.ndarray) -> bool:
    """``H = I − S``: every follower hears only its predecessor (the leader for vehicle 1)."""
    N = H.shape[0]
    return bool(np.array_equal(np.asarray(H, dtype=float), np.eye(N) - np.eye(N, k=-1)))


def _certify(
    system: ErrorSystem,
    which: str,
    link: int,
    *,
    lower_triangular: bool,
    solver: str,
    predecessor: bool = False,
):
    N = system.n
    if which == "worst_link" and predecessor and system.Cu is not None:
        # a predecessor string: U_i = Γ U_{i−1} (U_0 = w) and e_i = F U_{i−1} for every
        # follower, so T_i/T_{i−1} = Γ = U_1/w for every link i ≥ 2 — certified by the
        # bounded-real lemma on the first follower alone (N-free, and well conditioned: the
        # ratio LMI of T_i/T_{i−1} has almost no slack where both roll off, nor at z = 1
        # where both vanish with an acceleration feed-forward)
        sub = system.truncated(1)
        F1 = np.r_[sub.Cu[0], sub.Du[0]]
        F2 = np.r_[np.zeros(sub.n_states), 1.0]
        what = (
            f"link {link}: |T_{link}| <= gamma |T_{link - 1}| (predecessor following: "
            "T_i/T_(i-1) = U_1/w, bounded-real lemma on follower 1)"
        )
        return solve_kyp(sub.A, sub.B, F1, F2, what=what, solver=solver)
    if which == "end_to_end":
        sub = system
        F1 = np.r_[system.C[N - 1], 0.0]
        F2 = np.r_[np.zeros(system.n_states), 1.0]
        what = f"end to end: ||w -> e_{N}||_inf"
    else:
        sub = system.truncated(link) if lower_triangular else system
        F1 = np.r_[sub.C[link - 1], 0.0]
        F2 = np.r_[sub.C[link - 2], 0.0]
        what = f"link {link}: |T_{link}| <= gamma |T_{link - 1}|"
    return solve_kyp(sub.A, sub.B, F1, F2, what=what, solver=solver)


def analyse_system(
    system: ErrorSystem,
    *,
    headway: float,
    feedforward: str,
    delay_steps: int,
    filtered: bool = False,
    certify: str = "worst_link",
    lower_triangular: bool = False,
    tolerance: float = 1e-3,
    n_freq: int = 400,
    solver: str = "CLARABEL",
    predecessor: bool = False,
) -> StringStability:
    """:func:`string_stability` on a built error system (``predecessor``: the topology is a
    predecessor string, :func:`is_predecessor_string`)."""
    rho = system.spectral_radius()
    if not rho < 1.0:
        raise InfeasibleDesignError(
            f"design: the closed loop of the string is not Schur stable (spectral radius "
            f"{rho:.6g} >= 1); string stability needs a stable loop",
            condition="closed-loop stability",
            details={"spectral_radius": rho},
        )
    norms, _, links, link_theta = _freq.sweep(system, n_freq=n_freq)
    l1, _ = _freq.impulse_l1(system)
    N = system.n
    with np.errstate(divide="ignore", invalid="ignore"):
        e2e = norms / norms[0]
    e2e = np.where(norms == 0.0, 0.0, e2e)  # a structurally zero e_i (sweep's noise floor)
    stable = bool(np.all(links[1:] <= 1.0 + tolerance))
    linf = bool(np.all(l1[1:] <= (1.0 + tolerance) * l1[:-1]))
    cert = None
    swept = math.nan
    if certify == "end_to_end" or (certify == "worst_link" and N >= 2):
        if certify == "end_to_end":
            link, swept = N, float(norms[-1])
        else:
            top = float(links[1:].max())
            link = int(np.flatnonzero(links[1:] >= top * (1 - 1e-6))[0] + 2)
            swept = float(links[link - 1])
        cert = _certify(
            system,
            certify,
            link,
            lower_triangular=lower_triangular,
            solver=solver,
            predecessor=predecessor and swept > 0.0,
        )
        if certify == "worst_link":
            stable = stable and cert.gamma <= 1.0 + tolerance
    return StringStability(
        n=N,
        headway=float(headway),
        feedforward=feedforward,
        delay_steps=int(delay_steps),
        sampling_time=system.sampling_time,
        link_peaks=links,
        link_frequencies=link_theta / system.sampling_time,
        norms=norms,
        end_to_end=e2e,
        l1_norms=l1,
        string_stable=stable,
        linf_string_stable=linf,
        spectral_radius=rho,
        tolerance=float(tolerance),
        certificate=cert,
        swept=swept,
        filtered=bool(filtered),
    )


def _options(design, headway, feedforward, delay_steps, filtered):
    """Defaults of a design that carries its own spacing policy (StringStableDesign)."""
    if filtered is None:
        filtered = getattr(design, "filtered", False)
    if headway is None:
        headway = getattr(design, "headway", 0.0)
    if feedforward is None:
        feedforward = getattr(design, "feedforward", "none")
    if delay_steps is None:
        delay_steps = getattr(design, "delay_steps", 0)
    return headway, feedforward, delay_steps, filtered


def _spacing(design, spacing):
    """The spacing policy: the argument, else the design's, else ``"cumulative"``."""
    if spacing is None:
        spacing = getattr(design, "spacing", "cumulative")
    return check_choice("spacing", spacing, SPACING)


def string_stability(
    design,
    *,
    headway: float | None = None,
    feedforward: str | None = None,
    delay_steps: int | None = None,
    filtered: bool | None = None,
    spacing: str | None = None,
    n: int | None = None,
    certify: str = "worst_link",
    tolerance: float = 1e-3,
    n_freq: int = 400,
    solver: str = "CLARABEL",
) -> StringStability:
    """String stability of a design's controller on its platoon (module docstring).

    Parameters
    ----------
    design : GainDesign or StringStableDesign
        Anything with ``topology``, ``model`` and ``K``; the controller is
        ``u_i = K q̂_i`` (plus the feed-forward).
    headway : float, optional
        Time headway ``h ≥ 0`` (s) of the spacing policy ``r + h v_i`` (default: the design's,
        else 0, constant distance).
    feedforward : {"none", "predecessor", "leader"}, optional
        Acceleration feed-forward (default: the design's, else ``"none"``).
    delay_steps : int, optional
        Communication delay of the feed-forward in steps (default: the design's, else 0).
    filtered : bool, optional
        Ploeg's CACC form, the input filtered by ``h u̇ = −u + K q̂ + ff`` (default: the
        design's, else False).
    spacing : {"cumulative", "own"}, optional
        Desired gap to a non-adjacent neighbour (:func:`error_system`; default: the design's,
        else ``"cumulative"``).
    n : int, optional
        Analyse the same topology family with ``n`` followers (default: the design's).
    certify : {"worst_link", "end_to_end", "none"}, default "worst_link"
        What the KYP certificate bounds.
    tolerance : float, default 1e-3
        Slack of the verdict ``sup |Γ_i| ≤ 1 + tolerance``.
    n_freq : int, default 400
        Points of the initial frequency grid (refined around every peak).
    solver : str, default "CLARABEL"

    Returns
    -------
    StringStability

    Raises
    ------
    InfeasibleDesignError
        The closed loop is not Schur stable, or no KYP certificate exists.
    NotSupportedError
        A model with several inputs, or ``n`` for a topology outside the standard families.

    Examples
    --------
    >>> from platoon_design import PlatoonModel, Topology, design_gains
    >>> d = design_gains(Topology.predecessor_following(5), PlatoonModel(0.2))
    >>> r = string_stability(d)
    >>> r.string_stable, round(float(r.end_to_end[-1]), 2)
    (False, 1.02)
    """
    topology, model, K = _parts(design)
    headway, feedforward, delay_steps, filtered = _options(
        design, headway, feedforward, delay_steps, filtered
    )
    spacing = _spacing(design, spacing)
    check_choice("certify", certify, CERTIFY)
    tolerance = check_real("tolerance", tolerance, low=0.0)
    n_freq = check_int("n_freq", n_freq, low=16, high=100_000)
    if n is not None:
        topology = _resize(topology, check_int("n", n, low=1))
    system = error_system(
        topology,
        model,
        K,
        headway=headway,
        feedforward=feedforward,
        delay_steps=delay_steps,
        filtered=filtered,
        spacing=spacing,
    )
    return analyse_system(
        system,
        headway=headway,
        feedforward=feedforward,
        delay_steps=delay_steps,
        filtered=filtered,
        certify=certify,
        lower_triangular=topology.is_lower_triangular,
        tolerance=tolerance,
        n_freq=n_freq,
        solver=solver,
        predecessor=is_predecessor_string(topology.H),
    )


def string_growth(
    design,
    ns: Iterable[int],
    *,
    headway: float | None = None,
    feedforward: str | None = None,
    delay_steps: int | None = None,
    filtered: bool | None = None,
    spacing: str | None = None,
    n_freq: int = 400,
) -> np.ndarray:
    """End-to-end gains ``‖w → e_N‖∞ / ‖w → e_1‖∞`` of the design's family for every ``N``.

    Parameters
    ----------
    design : GainDesign or StringStableDesign
    ns : iterable of int
        Platoon sizes.
    headway, feedforward, delay_steps, filtered, spacing : optional
        As in :func:`string_stability`.
    n_freq : int, default 400

    Returns
    -------
    ndarray, shape (len(ns),)
    """
    topology, model, K = _parts(design)
    headway, feedforward, delay_steps, filtered = _options(
        design, headway, feedforward, delay_steps, filtered
    )
    spacing = _spacing(design, spacing)
    n_freq = check_int("n_freq", n_freq, low=16, high=100_000)
    if isinstance(ns, str | bytes) or not isinstance(ns, Iterable):
        raise TypeError(f"ns must be an iterable of platoon sizes, got {ns!r}")
    ns = [check_int("ns", N, low=1, high=_MAX_N) for N in ns]
    out = []
    for N in ns:
        top = _resize(topology, N)
        system = error_system(
            top,
            model,
            K,
            headway=headway,
            feedforward=feedforward,
            delay_steps=delay_steps,
            filtered=filtered,
            spacing=spacing,
        )
        rho = system.spectral_radius()
        if not rho < 1.0:
            raise InfeasibleDesignError(
                f"design: the closed loop at N = {N} is not Schur stable (spectral radius "
                f"{rho:.6g})",
                condition="closed-loop stability",
            )
        norms = _freq.sweep(system, n_freq=n_freq)[0]
        out.append(float(norms[-1] / norms[0]))
    return np.array(out)
