r"""Worst-case periodic words of several episodes for the average family (beam + local moves).

A *word* is one period of a schedule, ``k`` episodes ``(L_i, j_i)`` (``L_i`` attacked then
``j_i ≥ 1`` safe steps), repeated forever; it destabilises the ``σ = 0`` loop when its
one-period map ``Φ = Π_i S^{j_i} G^{L_i}`` has ``ρ(Φ) > 1``. The falsified budget is the
smallest ``τ₀`` (``ζ₀, F₀, f₀`` fixed) whose class holds such a word.

Admissibility of the repetition
-------------------------------
With ``Z = ζ₀/T`` and ``f = f₀T`` (:meth:`~platoon_design.attacks.AttackBudget.per_step`),
the smallest ``τ₀`` admitting the infinite repetition of a word is, in closed form,

    ``τ_min = max(A/P, max_{i, m} (A_{i,m} − Z)/ℓ_{i,m})``

over the cyclic windows from the start of attack ``i`` to the end of attack ``i+m−1``
(``m = 1 … k``; ``A_{i,m}`` attacked steps, ``ℓ_{i,m}`` length; ``A/P`` the long-run
fraction): a window that starts or ends inside a safe stretch or inside an attack has no
larger excess since ``τ₀ < 1``, and longer windows are dominated by the mediant inequality
once ``τ₀ ≥ A/P``. Assumption 3 does not involve ``τ₀``: the word needs ``k ≤ fP`` and
``m − f·d ≤ F₀`` for ``m`` consecutive launches ``d`` steps apart (``m = 1 … k+1``).
:func:`word_tau_min` evaluates both for many words at once; the word finally returned is
re-checked with :meth:`~platoon_design.attacks.AttackSequence.satisfies_periodic`, which
is independent of this formula (tested against brute force).

Search
------
1. **Beam** (for a trial ``τ``): words are built episode by episode from a grid of attack
   lengths ``≤ ⌊Z/(1 − τ)⌋``; every gap is the *shortest* admissible at ``τ`` given the
   earlier episodes (greedy on the window and launch constraints), the closing rest the
   shortest that keeps the repetition admissible; the ``beam`` prefixes whose closed words
   grow fastest per step are kept. An outer bisection on ``τ`` looks for the smallest
   trial ``τ`` at which some closed word of ``min_episodes … max_episodes`` episodes
   diverges.
2. **Local moves** from the best diverging words: lengthen or shorten one attack, change
   one gap, shift one attack (its two neighbouring gaps change by ``±δ``), move safe steps
   from one gap to another, ``δ ∈ moves``; a move is taken when it lowers ``τ_min`` (ties:
   a larger ``ρ``) and keeps ``ρ(Φ) > 1``.

Both stop at :attr:`WordSearchOptions.time_limit`. Only numpy runs here.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..attacks import AttackBudget, AttackSequence, StepBudget
from ._loops import powers, spectral_radius
from .counterexamples import _word_mask
from .options import WordSearchOptions
from .search import Word

__all__: list[str] = []

_TOL = 1e-9  # ρ must exceed 1 + _TOL
_clock = time.perf_counter  # the deadline's clock (one name, so a test can move it)
_EPS = 1e-9  # slack of the integer roundings of the greedy gaps


# ---------------------------------------------------------------------------- admissibility
def word_tau_min(L: np.ndarray, J: np.ndarray, sb: StepBudget) -> np.ndarray:
    """Smallest ``τ₀`` admitting the repetition of each word (rows of ``L``, ``J``); ``inf``
    when Assumption 3 fails or no ``τ₀ < 1`` works (see the module docstring)."""
    L = np.asarray(L, dtype=float)
    J = np.asarray(J, dtype=float)
    k = L.shape[1]
    P = L.sum(1) + J.sum(1)
    tau = L.sum(1) / P
    L2, E2 = np.concatenate([L, L], 1), np.concatenate([L + J, L + J], 1)
    for i in range(k):  # windows from the start of attack i to the end of attack i+m-1
        att = np.zeros(L.shape[0])
        span = np.zeros(L.shape[0])
        for m in range(k):
            att = att + L2[:, i + m]
            tau = np.maximum(tau, (att - sb.zeta) / (span + L2[:, i + m]))
            span = span + E2[:, i + m]
    return np.where(_launches_ok(L + J, P, sb) & (tau < 1.0), np.maximum(tau, 0.0), np.inf)


def _launches_ok(E: np.ndarray, P: np.ndarray, sb: StepBudget) -> np.ndarray:
    """Assumption 3 for the repetition: ``k ≤ fP`` and ``m − f d ≤ F₀`` (``m ≤ k + 1``)."""
    k = E.shape[1]
    ok = k <= sb.f * P * (1 + 1e-12) + 1e-12
    ok &= 1.0 <= sb.F * (1 + 1e-12) + 1e-12
    E3 = np.concatenate([E, E], 1)
    for i in range(k):
        d = np.zeros(E.shape[0])
        for m in range(2, k + 2):
            d = d + E3[:, i + m - 2]
            ok &= m - sb.f * d <= sb.F * (1 + 1e-12) + 1e-12
    return ok


def greedy_gaps(L: np.ndarray, tau: float, sb: StepBudget) -> np.ndarray:
    """Shortest gaps (last one: the closing rest) keeping the repetition admissible at ``tau``.

    ``L`` has shape (W, k); returns ``J`` of the same shape (int). Each attack start is the
    smallest step that satisfies every window and launch constraint with the earlier
    attacks of the period; the period then is the smallest satisfying the constraints that
    cross into the next period, ``A ≤ τP`` and ``k ≤ fP``.
    """
    L = np.asarray(L, dtype=np.int64)
    W, k = L.shape
    s = np.zeros((W, k))
    cum = np.concatenate([np.zeros((W, 1)), np.cumsum(L, 1)], 1)  # attacked steps before i
    for i in range(1, k):
        low = s[:, i - 1] + L[:, i - 1] + 1.0
        for h in range(i):
            att = cum[:, i + 1] - cum[:, h]
            low = np.maximum(low, s[:, h] + (att - sb.zeta) / tau - L[:, i])
            low = np.maximum(low, s[:, h] + (i - h + 1 - sb.F) / sb.f)
        s[:, i] = np.ceil(low - _EPS)
    A = cum[:, k]
    P = np.maximum(s[:, k - 1] + L[:, k - 1] + 1.0, np.maximum(A / tau, k / sb.f))
    for h in range(k):
        for h2 in range(k):  # window from attack h to attack h2 of the next period
            att = (A - cum[:, h]) + cum[:, h2 + 1]
            P = np.maximum(P, s[:, h] - s[:, h2] - L[:, h2] + (att - sb.zeta) / tau)
            m = (k - h) + (h2 + 1)
            P = np.maximum(P, s[:, h] - s[:, h2] + (m - sb.F) / sb.f)
    P = np.ceil(P - _EPS)
    ends = np.concatenate([s[:, 1:], P[:, None]], 1)
    return (ends - s - L).astype(np.int64)


# ---------------------------------------------------------------------------- growth
class _Maps:
    """Powers of one block's safe and attacked maps (lookup tables)."""

    def __init__(self, S: np.ndarray, G: np.ndarray, max_attack: int, max_gap: int):
        self.Sp = powers(S[None], max_gap)[:, 0]
        self.Gp = powers(G[None], max_attack)[:, 0]
        self.max_attack, self.max_gap = max_attack, max_gap

    def log_rho(self, L: np.ndarray, J: np.ndarray) -> np.ndarray:
        """``log ρ(Φ)`` of each word (``-inf`` for a word outside the tables)."""
        inside = (L.max(1) <= self.max_attack) & (J.max(1) <= self.max_gap) & (L.min(1) >= 1)
        Lc = np.clip(L, 0, self.max_attack)
        Jc = np.clip(J, 0, self.max_gap)
        d = self.Sp.shape[-1]
        M = np.broadcast_to(np.eye(d), (L.shape[0], d, d))
        logs = np.zeros(L.shape[0])
        for q in range(L.shape[1]):
            M = self.Sp[Jc[:, q]] @ self.Gp[Lc[:, q]] @ M
            nrm = np.maximum(np.linalg.norm(M, axis=(-2, -1)), 1e-300)
            M = M / nrm[:, None, None]
            logs += np.log(nrm)
        r = np.log(np.maximum(spectral_radius(M), 1e-300)) + logs
        return np.where(inside, r, -np.inf)


# ---------------------------------------------------------------------------- beam
def _length_grid(lmax: int, n: int) -> np.ndarray:
    grid = np.unique(np.round(np.linspace(1, lmax, n)).astype(np.int64))
    return np.unique(np.concatenate([grid, np.arange(max(1, lmax - 2), lmax + 1)]))


def _beam(maps: _Maps, tau: float, sb: StepBudget, opts: WordSearchOptions):
    """Closed words of ``min_episodes … max_episodes`` episodes built by the beam at ``tau``.

    Returns ``(L, J, log ρ)`` of every closed word of those lengths (ragged by ``k``: a list).
    """
    lmax = min(maps.max_attack, math.floor(sb.zeta / (1.0 - tau) + _EPS))
    if lmax < 1:
        return []
    grid = _length_grid(lmax, opts.lengths)
    prefixes = grid[:, None]
    out = []
    for k in range(2, opts.max_episodes + 1):
        L = np.concatenate(
            [np.repeat(prefixes, grid.size, 0), np.tile(grid, prefixes.shape[0])[:, None]], 1
        )
        J = greedy_gaps(L, tau, sb)
        lr = maps.log_rho(L, J)
        if k >= opts.min_episodes:
            out.append((L, J, lr))
        rate = lr / (L.sum(1) + J.sum(1))
        keep = np.argsort(-rate, kind="stable")[: opts.beam]
        prefixes = L[keep]
    return out


def _diverging_at(tables: list[_Maps], tau: float, sb: StepBudget, opts: WordSearchOptions):
    """The diverging closed words of the beam at ``tau``: ``(τ_min, L, J, log ρ, block)``."""
    found = []
    for b, maps in enumerate(tables):
        for L, J, lr in _beam(maps, tau, sb, opts):
            sel = lr > math.log1p(_TOL)
            if not sel.any():
                continue
            t = word_tau_min(L[sel], J[sel], sb)
            for q in np.argsort(t)[: opts.seeds]:
                if np.isfinite(t[q]):
                    found.append((float(t[q]), L[sel][q], J[sel][q], float(lr[sel][q]), b))
    return found


# ---------------------------------------------------------------------------- local moves
def _gap_moves(k: int, dlt: int) -> list[np.ndarray]:
    """Changes of the gaps by one move of size ``dlt``: one gap ``±dlt``, or ``dlt`` safe
    steps moved from one gap to another (between neighbours: an attack shifted)."""
    eye = np.eye(k, dtype=np.int64)
    moves = [sgn * dlt * eye[i] for i in range(k) for sgn in (1, -1)]
    moves += [dlt * (eye[i] - eye[i2]) for i in range(k) for i2 in range(k) if i != i2]
    return moves


def _neighbours(L: np.ndarray, J: np.ndarray, moves) -> tuple[np.ndarray, np.ndarray]:
    """Every word one local move away from ``(L, J)`` (1-D arrays of one word)."""
    k = L.size
    eye = np.eye(k, dtype=np.int64)
    rows_L, rows_J = [], []
    for dlt in moves:
        for e in [sgn * dlt * eye[i] for i in range(k) for sgn in (1, -1)]:
            rows_L.append(L + e)  # lengthen / shorten one attack
            rows_J.append(J)
        for e in _gap_moves(k, dlt):
            rows_L.append(L)
            rows_J.append(J + e)
    NL, NJ = np.array(rows_L), np.array(rows_J)
    ok = (NL.min(1) >= 1) & (NJ.min(1) >= 1)
    return NL[ok], NJ[ok]


def _descend(maps: _Maps, start, sb: StepBudget, opts: WordSearchOptions, deadline: float):
    """Local descent on ``(τ_min, −log ρ)`` keeping ``ρ > 1``; returns the best word found."""
    t, L, J, lr, b = start
    for _ in range(opts.local_rounds):
        if _clock() > deadline:
            break
        NL, NJ = _neighbours(L, J, opts.moves)
        nlr = maps.log_rho(NL, NJ)
        nt = np.where(nlr > math.log1p(_TOL), word_tau_min(NL, NJ, sb), np.inf)
        q = int(np.lexsort((-nlr, nt))[0])
        better = nt[q] < t - 1e-12 or (abs(nt[q] - t) <= 1e-12 and nlr[q] > lr + 1e-12)
        if not (np.isfinite(nt[q]) and better):
            break
        t, L, J, lr = float(nt[q]), NL[q], NJ[q], float(nlr[q])
    return t, L, J, lr, b


# ---------------------------------------------------------------------------- front end
def search_words(
    loops,
    budget: AttackBudget,
    T: float,
    opts: WordSearchOptions,
    *,
    max_attack: int,
    below: float = math.inf,
) -> tuple[float, Word] | None:
    """Smallest ``τ₀`` below ``below`` admitting a diverging periodic word (or ``None``).

    Parameters
    ----------
    loops : Loops
        The closed-loop blocks (modal or full).
    budget : AttackBudget
        ``ζ₀, F₀, f₀`` are kept; ``τ₀`` is what is searched.
    T : float
        Sampling time.
    opts : WordSearchOptions
    max_attack : int
        Longest attack considered (steps).
    below : float
        Only words admissible for some ``τ₀ < below`` are of interest (the grid search's
        result).

    Returns
    -------
    (tau_f, Word) or None
        ``tau_f`` a hair above the word's exact ``τ_min`` (as
        :func:`~platoon_design.tolerance.search.exact_min_tau0`), re-checked with
        :meth:`~platoon_design.attacks.AttackSequence.satisfies_periodic`.
    """
    deadline = _clock() + opts.time_limit
    sb = budget.per_step(T)
    tables = [_Maps(loops.S[b], loops.G[b], max_attack, opts.max_gap) for b in range(loops.blocks)]
    hi = min(below, 1.0 - 1e-6)
    found = _diverging_at(tables, hi, sb, opts)
    if not found:
        return None
    pool = list(found)
    lo = 0.0
    hi = min(hi, min(f[0] for f in found))
    while hi - lo > opts.resolution * hi and _clock() < deadline:
        mid = 0.5 * (lo + hi)
        found = _diverging_at(tables, mid, sb, opts)
        if found:
            pool += found
            hi = min(mid, min(f[0] for f in found))
        else:
            lo = mid
    pool.sort(key=lambda f: (f[0], -f[3]))
    best = pool[0]
    for start in _distinct(pool, opts.seeds):
        if _clock() > deadline:
            break
        cand = _descend(tables[start[4]], start, sb, opts, deadline)
        if cand[0] < best[0]:
            best = cand
    return _finish(best, budget, T, below)


def _distinct(pool, n: int):
    seen, out = set(), []
    for f in pool:
        key = (f[4], tuple(f[1]), tuple(f[2]))
        if key not in seen:
            seen.add(key)
            out.append(f)
        if len(out) == n:
            break
    return out


def _finish(best, budget: AttackBudget, T: float, below: float):
    """``(τ_f, Word)`` re-checked on the repetition, or ``None`` if it does not improve."""
    t, L, J, lr, b = best
    tau_f = min(t * (1.0 + 1e-9) + 1e-12, 1.0 - 1e-12)
    if not tau_f < below:
        return None
    episodes = tuple((int(a), int(g)) for a, g in zip(L, J, strict=True))
    tile = AttackSequence.from_mask(_word_mask(episodes), T)
    if not tile.satisfies_periodic(AttackBudget(budget.zeta0, tau_f, budget.F0, budget.f0)):
        raise RuntimeError(  # pragma: no cover - the closed form and the check agree (tested)
            f"word {episodes} is not admissible at its computed tau0 = {tau_f}"
        )
    return tau_f, Word(episodes, float(math.exp(lr)), int(b))
