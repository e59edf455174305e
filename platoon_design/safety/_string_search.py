"""The string-stable gain search on one topology, and the certificates of a found gain.

Used by :func:`~platoon_design.safety.synthesis.design_string_stable` (whose module docstring
states the conventions: the controller, the certificates, the structured route of long
predecessor strings, what the headway search certifies). Here:

* :func:`_search_gains` — Nelder–Mead on the worst swept link peak of a short string (a
  search objective, not a certificate), from a coarse grid of seeds;
* :func:`_certify` — the certificates of one gain on the whole topology (spacing-link sweep,
  the input link's KYP certificate, decay, input bound), or
  :class:`~platoon_design.errors.InfeasibleDesignError` naming what failed;
* :func:`_design_at` — the gain search and, with no headway given, the bisection on the
  headway; :func:`_seed_design` — a seed gain certified as it is (the leader-weight search's
  fallback).
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import CertificateSearchError, InfeasibleDesignError
from . import _freq
from ._bounds import block_decay, input_bound, lyapunov_decay
from ._chain_bounds import chain_input_bound, is_shift_invariant
from ._kyp import solve_kyp
from ._loop import ErrorSystem
from ._string_design import _input_link
from .analysis import _resize, analyse_system, error_system

__all__ = ["input_link_peaks"]

#: Error systems with more states than this, when shift invariant (a predecessor string of
#: identical followers), are certified by the structured route (module docstring). Where the
#: dense route stops paying: ``test_chain_bounds.py`` compares both at N = 20 (60 states,
#: the dense bound tighter) and ``benchmarks/bench_string.py`` prints the certified max |u|
#: and route at N = 10, 100, 1000 (at N = 100 the dense Stein rate makes its tail vacuous).
_DENSE_STATES = 60

#: Spectral radius the gain search stays below when no ``decay`` is asked for (without a bound
#: the search drifts to ``K → 0``, where ``|Γ| → 1`` and nothing decays).
_DEFAULT_DECAY = 0.98


# ----------------------------------------------------------------------------- the searches
def _peak(system: ErrorSystem, decay_target: float, n_freq: int) -> float:
    """Search objective: the worst link peak (``i ≥ 2``), or ``10 + ρ`` past the decay target."""
    rho = system.spectral_radius()
    if not rho < decay_target:
        return 10.0 + rho
    _, _, links, _ = _freq.sweep(system, n_freq=n_freq, rounds=2)
    top = float(links[1:].max()) if system.n > 1 else float(links[0])
    return top if math.isfinite(top) else 1e6


def _input_estimate(s: ErrorSystem, r0: float, wbar: float, steps: int = 400) -> float:
    """Search estimate of ``max_i sup_t |u_i|`` (truncated sums, no tail: not a certificate)."""
    R = s.Cu.copy()
    free = np.zeros(s.n)
    total = np.abs(s.Du).astype(float)
    B = s.B[:, 0]
    for _ in range(steps):
        free = np.maximum(free, np.linalg.norm(R, axis=1))
        total += np.abs(R @ B)
        R = R @ s.A
    return float((free * r0 + total * wbar).max())


def _search_gains(
    top,
    model,
    h,
    ff,
    d,
    filtered,
    decay_target,
    seeds,
    maxfev,
    umax=None,
    r0=1.0,
    wbar=1.0,
    spacing="cumulative",
):
    from scipy.optimize import minimize

    def f(k):
        try:
            s = error_system(
                top,
                model,
                k,
                headway=h,
                feedforward=ff,
                delay_steps=d,
                filtered=filtered,
                spacing=spacing,
            )
        except ValueError:
            return 1e6
        value = _peak(s, decay_target, 96) + 0.1 * s.spectral_radius()
        if umax is not None and value < 10.0:
            value += 10.0 * max(0.0, _input_estimate(s, r0, wbar) / umax - 1.0)
        return value

    # a coarse grid first (cheap: small strings), then Nelder–Mead from the two best points
    scored = sorted(((f(x), i) for i, x in enumerate(seeds)), key=lambda t: t[0])
    best = None
    for _, i in scored[:2]:
        r = minimize(
            f,
            np.asarray(seeds[i], dtype=float),
            method="Nelder-Mead",
            options={"maxfev": maxfev, "xatol": 1e-4, "fatol": 1e-7},
        )
        if best is None or r.fun < best[1]:
            best = (np.asarray(r.x, dtype=float), float(r.fun))
    return best


def _default_seeds(n_states: int) -> list[np.ndarray]:
    """The starting grid: ``k_p ∈ {0.1, 0.3, 1, 3}``, ``k_v ∈ {0.3, 1, 3}`` and, for a third
    state (acceleration), ``k_a ∈ {−1, −0.5, 0, 0.5}``; further gains start at 0."""
    import itertools

    axes = [[0.1, 0.3, 1.0, 3.0], [0.3, 1.0, 3.0]]
    if n_states >= 3:
        axes.append([-1.0, -0.5, 0.0, 0.5])
    extra = [0.0] * (n_states - len(axes))
    return [np.array([*p, *extra]) for p in itertools.product(*axes)]


def input_link_peaks(system: ErrorSystem, *, n_freq: int = 400) -> tuple[np.ndarray, np.ndarray]:
    """Swept ``sup_θ |U_j/U_{j−1}|`` (``U_0 = w``) for ``j = 1..N`` and where (rad/sample)."""
    theta = np.unique(
        np.r_[np.logspace(-5, math.log10(math.pi), n_freq), np.linspace(0.0, math.pi, 65)[1:]]
    )
    as_out = ErrorSystem(system.A, system.B, system.Cu, system.n, system.n_vehicle, 1.0)
    U = _freq.frequency_response(as_out, theta) + system.Du[None, :]
    U = np.c_[np.ones(theta.size), U]
    with np.errstate(divide="ignore", invalid="ignore"):
        R = np.abs(U[:, 1:]) / np.abs(U[:, :-1])
    R[~np.isfinite(R)] = np.inf
    k = R.argmax(axis=0)
    return R[k, np.arange(R.shape[1])], theta[k]


def _certify(
    topology, model, K, h, ff, d, filtered, tolerance, decay_target, r0, wbar, spacing="cumulative"
):
    """The certified design at ``K`` or :class:`InfeasibleDesignError` saying what failed."""
    system = error_system(
        topology,
        model,
        K,
        headway=h,
        feedforward=ff,
        delay_steps=d,
        filtered=filtered,
        spacing=spacing,
    )
    structured = system.n_states > _DENSE_STATES and is_shift_invariant(system)
    # a shift-invariant string has one link transfer (every T_i/T_{i-1} and U_j/U_{j-1} is Γ):
    # its sweeps are taken on the first three followers
    head = system.truncated(min(system.n, 3)) if structured else system
    res = analyse_system(
        head,
        headway=h,
        feedforward=ff,
        delay_steps=d,
        filtered=filtered,
        certify="none",
        lower_triangular=topology.is_lower_triangular,
        tolerance=tolerance,
    )
    spacing = res.max_link_peak if system.n > 1 else 0.0
    if not spacing <= 1.0 + tolerance:
        raise InfeasibleDesignError(
            f"link {res.worst_link}: spacing-link peak {spacing:.6g} > 1 + {tolerance:g}",
            condition="string stability",
            details={"link_peak": spacing},
        )
    peaks, _ = input_link_peaks(head)
    # the first link within 1e-6 of the worst (for PF every link is the same transfer)
    j = int(np.flatnonzero(peaks >= peaks.max() * (1 - 1e-6))[0] + 1)
    if not peaks[j - 1] <= 1.0 + tolerance:
        raise InfeasibleDesignError(
            f"input link {j}: peak {peaks[j - 1]:.6g} > 1 + {tolerance:g}",
            condition="string stability",
            details={"input_link_peak": float(peaks[j - 1])},
        )
    sub, F1, F2 = _input_link(system, j, topology.is_lower_triangular)
    cert = solve_kyp(sub.A, sub.B, F1, F2, what=f"input link {j}: |U_{j}| <= gamma |U_{j - 1}|")
    blocks = {}
    if structured:
        rate, weight, vehicle, shared = block_decay(system)
        P = None
        blocks = dict(decay_weight=weight, decay_blocks=vehicle, decay_shared=shared)
    else:
        rate, P = lyapunov_decay(system.A)
    if decay_target is not None and not rate <= decay_target:
        raise InfeasibleDesignError(
            f"decay: certified rate {rate:.6g} > decay = {decay_target:.6g}",
            condition="decay",
        )
    if structured:
        bound = chain_input_bound(
            system, rate, weight, vehicle, shared, initial_radius=r0, leader_accel=wbar
        )[0]
    else:
        bound, _, _ = input_bound(system, P, rate, initial_radius=r0, leader_accel=wbar)
    return dict(
        decay=rate,
        lyapunov=P,
        link_certificate=cert,
        link_peak=float(peaks[j - 1]),
        worst_link=j,
        spacing_link_peak=float(spacing),
        input_bounds=bound,
        **blocks,
    )


def _certified(topology, model, K, h, opts):
    """:func:`_certify` with the options of a search, ``None`` when a certificate fails or
    the certified input bound exceeds ``max_input``."""
    try:
        cert = _certify(
            topology,
            model,
            np.asarray(K, dtype=float),
            h,
            opts["feedforward"],
            opts["d"],
            opts["filtered"],
            opts["tolerance"],
            opts["rate_target"],
            opts["r0"],
            opts["wbar"],
            spacing=opts["spacing"],
        )
    except InfeasibleDesignError:
        return None
    if opts["umax"] is not None and not float(cert["input_bounds"].max()) <= opts["umax"]:
        return None
    return cert


def _seed_design(topology, model, K0, opts):
    """The weight search's fallback when the gain search fails at a weight: the seed itself
    (the last certified gain, or ``K0``) certified at that weight, else ``None``. (The search
    scores gains on a coarse sweep and may leave a certified seed for a gain whose fine
    sweep fails.) Only with a given headway."""
    if K0 is None or opts["h_given"] is None:
        return None
    h = opts["h_given"]
    if opts["filtered"] and h <= 0.0:
        return None
    cert = _certified(topology, model, K0, h, opts)
    if cert is None:
        return None
    return np.asarray(K0, dtype=float), cert, h, [], topology


def _design_at(topology, model, K0, opts):
    """The gain (and headway) search on one topology: ``(K, certificates, h, headway probes,
    topology)``, or :class:`CertificateSearchError`. ``opts``: the checked options of
    :func:`~platoon_design.safety.synthesis.design_string_stable`."""
    h_given, feedforward, d = opts["h_given"], opts["feedforward"], opts["d"]
    filtered, spacing, umax = opts["filtered"], opts["spacing"], opts["umax"]
    rate_target, r0, wbar = opts["rate_target"], opts["r0"], opts["wbar"]
    sn, hmax, hres, maxfev = opts["sn"], opts["hmax"], opts["hres"], opts["maxfev"]
    try:
        search_top = _resize(topology, min(sn, topology.n))
    except ValueError:
        search_top = topology
    target = _DEFAULT_DECAY if rate_target is None else rate_target
    seeds = [K0] if K0 is not None else _default_seeds(model.n_states)

    def attempt(h, seeds):
        if filtered and h <= 0.0:
            return None, seeds
        K, _ = _search_gains(
            search_top,
            model,
            h,
            feedforward,
            d,
            filtered,
            target,
            seeds,
            maxfev,
            umax,
            r0,
            wbar,
            spacing=spacing,
        )
        cert = _certified(topology, model, K, h, opts)
        if cert is None:
            return None, [K, *seeds]
        return (K, cert), [K]

    probes: list[tuple[float, bool]] = []
    if h_given is not None:
        found, _ = attempt(h_given, seeds)
        h_best = h_given
        if found is None:
            raise CertificateSearchError(
                f"headway: the gain search found no certified string-stable gain at "
                f"h = {h_given:g} s ({feedforward} feed-forward, delay {d} steps"
                f"{'' if umax is None else f', max_input = {umax:g} m/s^2'}); this is "
                "not a proof that none exists",
                condition="string stability",
                details={"headway": h_given},
            )
    else:
        found, seeds = attempt(hmax, seeds)
        probes.append((hmax, found is not None))
        if found is None:
            raise CertificateSearchError(
                f"headway: no certified string-stable gain found even at max_headway = "
                f"{hmax:g} s; this is not a proof that none exists",
                condition="string stability",
                details={"max_headway": hmax},
            )
        lo, hi, h_best = 0.0, hmax, hmax
        first = True
        while hi - lo > hres:
            mid = lo if first else 0.5 * (lo + hi)
            first = False
            got, new_seeds = attempt(mid, seeds)
            probes.append((mid, got is not None))
            if got is not None:
                found, h_best, hi, seeds = got, mid, mid, new_seeds
                if mid == lo:
                    break
            else:
                lo = mid
                seeds = [found[0]]
    K, cert = found
    return K, cert, h_best, probes, topology
