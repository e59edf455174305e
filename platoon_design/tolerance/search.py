r"""Worst-case attack search (upper bounds on the tolerable budget) and reproducible counterexamples.

Search
------
A periodic schedule whose one-period map ``Φ = Π_e S^{j_e} G^{L_e}`` has spectral radius
``ρ(Φ) > 1`` destabilises the (linear, ``σ = 0``) loop: a generic initial state grows like
``ρ(Φ)^k`` over ``k`` periods. The search looks for such words of *episodes* ``(L, j)``
("``L`` attacked steps, then ``j`` safe steps") inside the class:

* dwell-time class ``D(a, g)``: ``1 ≤ L ≤ a``, ``g ≤ j < g + extra_gap``; a beam search over
  words of up to ``episodes`` episodes ranks products by the growth per step
  ``log ρ(Φ) / len`` (a lower bound on the constrained joint spectral radius), exhaustive
  for one episode and for two when the beam is at least the number of episodes;
* average class (Assumptions 2–3): single-episode periodic schedules ``(L, j)``, exhaustive
  on a grid, each admissible iff ``L/(L + j) ≤ τ₀``, ``(1 − τ₀)L ≤ ζ₀/T`` (the attack itself
  is the worst window), ``L + j ≥ 1/(f₀T)`` and ``1 − f₀T ≤ F₀``; the smallest ``τ₀``
  admitting a diverging schedule is the falsified budget.

Only core code and numpy run here; the simulator is imported lazily, by
:meth:`Counterexample.replay` and by the simulation-based falsification for ``σ > 0``.

Counterexamples (:class:`Counterexample`, :class:`Replay`) live in
:mod:`platoon_design.tolerance.counterexamples` and are re-exported here.
"""

from __future__ import annotations

import math

import numpy as np

from .._bisect import int_bisect
from ..attacks import AttackBudget, AttackSequence
from ._loops import power, powers, spectral_radius
from .counterexamples import (
    Counterexample,
    Replay,
    Word,
    _word_mask,
    dominant_initial_state,
    make_counterexample,
    period_map,
    period_norms,
)

__all__ = ["Counterexample", "Replay"]

#: Re-exported from :mod:`~platoon_design.tolerance.counterexamples` (their former home).
_COUNTEREXAMPLES = (dominant_initial_state, make_counterexample, period_map, period_norms)


# ---------------------------------------------------------------------------- dwell search


def _episode_maps(S: np.ndarray, G: np.ndarray, a: int, g: int, extra_gap: int):
    """Maps ``S^j G^L`` (stack), with their ``(L, j)`` labels, for one block."""
    Gp = powers(G[None], a)[1:, 0]  # (a, d, d): G^1..G^a
    Sg = power(S[None], g)[0]
    Sj = [Sg]
    for _ in range(1, extra_gap):
        Sj.append(S @ Sj[-1])
    Sj = np.stack(Sj)  # (extra, d, d)
    maps = (Sj[:, None] @ Gp[None]).reshape(-1, S.shape[0], S.shape[0])
    labels = [(L, g + k) for k in range(extra_gap) for L in range(1, a + 1)]
    return maps, labels


def search_dwell_block(
    S: np.ndarray,
    G: np.ndarray,
    a: int,
    g: int,
    *,
    episodes: int,
    beam: int,
    extra_gap: int,
    block: int,
) -> Word:
    """Beam search of the most growing periodic word of ``D(a, g)`` for one block."""
    maps, labels = _episode_maps(S, G, a, g, extra_gap)
    lens = np.array([L + j for L, j in labels], dtype=float)
    rho = spectral_radius(maps)
    score = np.log(np.maximum(rho, 1e-300)) / lens
    k0 = int(np.argmax(score))
    best = Word((labels[k0],), float(rho[k0]), block)
    order = np.argsort(-score)[:beam]
    words = [[k] for k in order]
    prods = maps[order]
    plen = lens[order]
    plog = np.zeros(len(order))  # true product = prods · exp(plog)
    for _level in range(2, episodes + 1):
        cand = maps[None, :] @ prods[:, None]  # (B, E, d, d): episode applied after the word
        clen = plen[:, None] + lens[None, :]
        logr = np.log(np.maximum(spectral_radius(cand), 1e-300)) + plog[:, None]
        sc = logr / clen
        flat = np.argsort(-sc, axis=None)[:beam]
        bi, ei = np.unravel_index(flat, sc.shape)
        if sc[bi[0], ei[0]] > best.growth_per_step + 1e-12:
            w = [*words[bi[0]], int(ei[0])]
            best = Word(tuple(labels[k] for k in w), float(np.exp(logr[bi[0], ei[0]])), block)
        words = [[*words[b], int(e)] for b, e in zip(bi, ei, strict=True)]
        prods = cand[bi, ei]
        plen = clen[bi, ei]
        nrm = np.maximum(np.linalg.norm(prods, axis=(-2, -1)), 1e-300)
        plog = plog[bi] + np.log(nrm)
        prods = prods / nrm[:, None, None]
    return best


def search_dwell(loops, a: int, g: int, *, episodes: int, beam: int, extra_gap: int) -> Word:
    """Most growing word over every block (ties: the first)."""
    best: Word | None = None
    for b in range(loops.blocks):
        w = search_dwell_block(
            loops.S[b],
            loops.G[b],
            a,
            g,
            episodes=episodes,
            beam=beam,
            extra_gap=extra_gap,
            block=b,
        )
        if best is None or w.growth_per_step > best.growth_per_step:
            best = w
    return best  # type: ignore[return-value]


def largest_falsified_gap(
    loops, a: int, g_hi: int, *, episodes: int, beam: int, extra_gap: int, tol: float = 1e-9
) -> tuple[int | None, Word | None, int]:
    """Largest ``g < g_hi`` whose class holds a diverging word found by the search.

    Tests ``g_hi − 1`` first (the tight case), then bisects on ``[1, g_hi − 1]``.
    Returns ``(g_f, word, searches)``; ``(None, None, n)`` when even ``D(a, 1)`` shows none.
    """
    n = 0

    def found(g: int) -> Word | None:
        nonlocal n
        n += 1
        w = search_dwell(loops, a, g, episodes=episodes, beam=beam, extra_gap=extra_gap)
        return w if w.rho > 1.0 + tol else None

    g_f, word = largest_found(found, g_hi)
    return g_f, word, n


def largest_found(found, g_hi: int):
    """Largest gap ``g < g_hi`` with ``found(g)`` not ``None`` (``found`` monotone: a class
    with a diverging word at ``g`` holds one at every smaller gap).

    Tests ``g_hi − 1`` first (the tight case), then ``1``, then bisects on ``[1, g_hi − 1]``.
    Returns ``(g, found(g))``, or ``(None, None)`` when ``g_hi ≤ 1`` or ``found(1)`` is ``None``.
    """
    if g_hi <= 1:
        return None, None
    top = found(g_hi - 1)
    if top is not None:
        return g_hi - 1, top
    best = found(1)
    if best is None:
        return None, None
    lo, _, best = int_bisect(found, 1, g_hi - 1, keep="lo", value=best)  # found(1), not g_hi-1
    return lo, best


# ---------------------------------------------------------------------------- average search
def average_episode_ok(L, j, budget: AttackBudget, T: float, tau0):
    """Admissibility of the single-episode periodic schedule ``(L, j)`` under ``budget``
    with ``τ₀`` replaced by ``tau0`` (vectorised)."""
    sb = budget.per_step(T)
    Z, fT = sb.zeta, sb.f
    L = np.asarray(L, dtype=float)
    j = np.asarray(j, dtype=float)
    ok = (L / (L + j) <= tau0 + 1e-12) & ((1.0 - tau0) * L <= Z + 1e-9)
    ok &= (L + j) * fT >= 1.0 - 1e-12
    return ok & (1.0 - fT <= budget.F0 + 1e-12)


def min_tau0_single(L, j, budget: AttackBudget, T: float) -> np.ndarray:
    """Smallest ``τ₀`` admitting the single-episode periodic schedule (``inf`` if none)."""
    sb = budget.per_step(T)
    Z, fT = sb.zeta, sb.f
    L = np.asarray(L, dtype=float)
    j = np.asarray(j, dtype=float)
    tau = np.maximum(L / (L + j), 1.0 - Z / L)
    bad = ((L + j) * fT < 1.0 - 1e-12) | (1.0 - fT > budget.F0 + 1e-12) | (tau >= 1.0)
    return np.where(bad, np.inf, np.maximum(tau, 0.0))


def exact_min_tau0(word, budget: AttackBudget, T: float, *, periods: int = 4) -> float:
    """Smallest ``τ₀`` (``ζ₀, F₀, f₀`` of ``budget``) admitting the periodic ``word``.

    Exact on ``periods`` periods (windows longer than a period cannot have a larger excess
    when the long-run rates are within the budget); ``inf`` when Assumption 3 fails for the
    infinite repetition (:meth:`~platoon_design.attacks.AttackSequence.tightest_periodic`:
    launch rate and windows) or no ``τ₀ < 1`` works.
    """
    tile = AttackSequence.from_mask(_word_mask(word), T)
    if tile.tightest_periodic(f0=budget.f0) > budget.F0 * (1 + 1e-12) + 1e-12:
        return math.inf  # Assumption 3 fails for the repetition (whatever τ₀)
    seq = AttackSequence.from_mask(np.tile(_word_mask(word), periods), T)
    lo = 0.0
    hi = 1.0 - 1e-9
    if seq.tightest(tau0=hi) > budget.zeta0 * (1 + 1e-12) + 1e-12:
        return math.inf
    lo = max(lo, sum(L for L, _ in word) / sum(L + j for L, j in word)) - 1e-12
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if seq.tightest(tau0=mid) <= budget.zeta0 * (1 + 1e-12) + 1e-12:
            hi = mid
        else:
            lo = mid
    # a hair inside, so that rounding over long horizons cannot push a window over the slack
    return min(hi * (1.0 + 1e-9) + 1e-12, 1.0 - 1e-12)


def _burst_candidates(S, G, budget, T, k, Ls, gaps, max_gap, tol):
    """Bursts of ``k`` attacks (lengths ``Ls``, inner gaps ``gaps``) then the longest rest that
    still diverges; returns ``(τ_min estimate, words, rho)`` sorted by the estimate."""
    sb = budget.per_step(T)
    Z, fT = sb.zeta, sb.f
    grids = [Ls] * k + [gaps] * (k - 1)
    mesh = np.array(np.meshgrid(*grids, indexing="ij")).reshape(2 * k - 1, -1).T
    Lm, Jm = mesh[:, :k], mesh[:, k:]
    top = int(max(Ls.max(), gaps.max() if gaps.size else 1, max_gap))
    Pw = powers(np.stack([S, G]), top)  # (top+1, 2, d, d)
    Sp, Gp = Pw[:, 0], Pw[:, 1]
    Mb = Gp[Lm[:, 0]]
    for i in range(1, k):
        Mb = Gp[Lm[:, i]] @ Sp[Jm[:, i - 1]] @ Mb
    rho_hi = spectral_radius(Sp[max_gap] @ Mb)
    ok1 = spectral_radius(Sp[1] @ Mb) > 1.0 + tol
    lo = np.ones(len(Mb), dtype=np.int64)
    hi = np.full(len(Mb), max_gap + 1, dtype=np.int64)
    hi[rho_hi > 1.0 + tol] = max_gap  # diverges even with the longest rest
    lo[rho_hi > 1.0 + tol] = max_gap
    while np.any(hi - lo > 1):
        mid = (lo + hi) // 2
        act = hi - lo > 1
        r = spectral_radius(Sp[np.minimum(mid, max_gap)] @ Mb)
        up = act & (r > 1.0 + tol)
        lo = np.where(up, mid, lo)
        hi = np.where(act & ~up, mid, hi)
    R = lo
    span = Lm.sum(1) + Jm.sum(1)
    tau = Lm.sum(1) / (span + R)
    for i in range(k):  # sub-bursts i..i2 (the window from attack i to the end of attack i2)
        for i2 in range(i, k):
            A = Lm[:, i : i2 + 1].sum(1)
            length = A + Jm[:, i:i2].sum(1)
            tau = np.maximum(tau, (A - Z) / length)
    launches_ok = k / (span + R) <= fT + 1e-12
    for m in range(2, k + 1):  # m consecutive launches inside the burst
        for i in range(k - m + 1):
            dist = (Lm[:, i : i + m - 1] + Jm[:, i : i + m - 1]).sum(1)
            launches_ok &= m <= budget.F0 + fT * (dist + 1) + 1e-12
    tau = np.where(ok1 & launches_ok & (tau < 1.0), tau, np.inf)
    order = np.argsort(tau)
    out = []
    for q in order[:20]:
        if not np.isfinite(tau[q]):
            break
        word = tuple((int(Lm[q, i]), int(Jm[q, i]) if i < k - 1 else int(R[q])) for i in range(k))
        out.append((float(tau[q]), word))
    return out


def search_average(
    loops,
    budget: AttackBudget,
    T: float,
    *,
    max_attack: int,
    max_gap: int,
    episodes: int = 2,
    tol: float = 1e-9,
) -> tuple[float, Word | None]:
    """Smallest ``τ₀`` (``ζ₀, F₀, f₀`` fixed) for which a diverging periodic schedule is
    admissible.

    Single episodes ``(L, j)``: exhaustive over ``L ≤ max_attack``, ``j ≤ max_gap``.
    Bursts of ``2 … episodes`` attacks with short inner gaps followed by the longest rest
    that still diverges (bisection on the rest): lengths and gaps on a grid. Every
    candidate returned is re-checked: ``ρ`` of the exact period map and its ``τ₀`` by
    :func:`exact_min_tau0`.
    """
    Ls = np.arange(1, max_attack + 1)
    js = np.arange(1, max_gap + 1)
    tau = min_tau0_single(Ls[None, :], js[:, None], budget, T)  # (J, L)
    cands: list[tuple[float, tuple, int]] = []
    for b in range(loops.blocks):
        Gp = powers(loops.G[b][None], max_attack)[1:, 0]  # (L, d, d)
        Sp = powers(loops.S[b][None], max_gap)[1:, 0]  # (J, d, d)
        rho = spectral_radius(Sp[:, None] @ Gp[None])  # (J, L)
        cand = np.where(rho > 1.0 + tol, tau, np.inf)
        k = int(np.argmin(cand))
        if np.isfinite(cand.flat[k]):
            ji, li = np.unravel_index(k, cand.shape)
            cands.append((float(cand.flat[k]), ((int(Ls[li]), int(js[ji])),), b))
    Z = budget.per_step(T).zeta
    lcap = int(min(max_attack, max(2, math.ceil(1.5 * Z) + 2)))
    for k in range(2, episodes + 1):
        step = 1 if k == 2 else max(1, lcap // 10)
        Lg = np.arange(1, lcap + 1, step)
        gaps = np.array([1, 2, 3, 4, 6, 8, 12, 16, 24, 32]) if k == 2 else np.array([1, 2, 4, 8])
        for b in range(loops.blocks):
            for t_est, word in _burst_candidates(
                loops.S[b], loops.G[b], budget, T, k, Lg, gaps, max_gap, tol
            ):
                cands.append((t_est, word, b))
    cands.sort(key=lambda c: c[0])
    best_tau, best = math.inf, None
    for t_est, word, b in cands[:40]:
        if t_est >= best_tau:
            break
        Phi = np.eye(loops.dim)
        for L, j in word:
            Phi = power(loops.S[b][None], j)[0] @ power(loops.G[b][None], L)[0] @ Phi
        r = float(spectral_radius(Phi))
        if r <= 1.0 + tol:
            continue
        t_ex = exact_min_tau0(word, budget, T)
        if t_ex < best_tau:
            best_tau, best = t_ex, Word(word, r, b)
    return best_tau, best


def strongest_average(
    loops, budget: AttackBudget, T: float, *, max_attack: int, max_gap: int, tol: float = 1e-9
) -> Word | None:
    """The most growing admissible periodic schedule of the class ``budget`` itself.

    Single episodes and two-attack bursts on a grid, each with the shortest rest that the
    budget admits (so the largest growth); re-checked exactly. ``None`` if none diverges.
    """
    sb = budget.per_step(T)
    Z, fT = sb.zeta, sb.f
    tau = budget.tau0
    lcap = int(min(max_attack, sb.max_length))  # every candidate is re-checked exactly below
    best: Word | None = None
    cands = []
    for L in range(1, lcap + 1):
        R = max(1, math.ceil(L / tau - L - 1e-9), math.ceil(1.0 / fT - L - 1e-9))
        cands.append(((L, R),))
    gaps = [1, 2, 3, 4, 6, 8, 12, 16]
    for L1 in range(1, lcap + 1):
        for L2 in range(1, lcap + 1):
            for j1 in gaps:
                A, span = L1 + L2, L1 + j1 + L2
                if A - tau * span > Z + 1e-9 or 2 > budget.F0 + fT * (L1 + j1 + 1) + 1e-12:
                    continue
                R = max(1, math.ceil(A / tau - span - 1e-9), math.ceil(2.0 / fT - span - 1e-9))
                if R <= max_gap:
                    cands.append(((L1, j1), (L2, R)))
    scored = []
    for b in range(loops.blocks):
        top = max_gap + lcap + 40
        Pw = powers(np.stack([loops.S[b], loops.G[b]]), top)
        Sp, Gp = Pw[:, 0], Pw[:, 1]
        mats = []
        for w in cands:
            M = np.eye(loops.dim)
            for L, j in w:
                M = Sp[j] @ Gp[L] @ M
            mats.append(M)
        rho = spectral_radius(np.stack(mats))
        for q in np.argsort(-rho)[:10]:
            if rho[q] > 1.0 + tol:
                scored.append((float(rho[q]), cands[q], b))
    scored.sort(key=lambda c: -c[0])
    for r, w, b in scored:
        if exact_min_tau0(w, budget, T) <= tau * (1 + 1e-9) + 1e-12:
            if best is None or r > best.rho:
                best = Word(w, r, b)
            break
    return best
