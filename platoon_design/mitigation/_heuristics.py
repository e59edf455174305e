"""Structured constructions and local search for the topology problem (private).

A topology is a boolean vector ``x`` over the candidate links (the order of
:meth:`BandwidthLimits.candidate_links`). ``H(x)`` is assembled directly in LAPACK's lower
band storage, and extreme eigenpairs come from :mod:`~platoon_design.mitigation._banded`
(bisection on banded Cholesky factorisations, inverse iteration): ``O(N b²)`` per step, no
dense ``N×N`` matrix for large ``N``.

Moves are ranked by first-order eigenvalue sensitivities — adding link ``(i, j)`` changes a
simple eigenvalue with unit eigenvector ``u`` by about ``(u_i − u_j)²`` (``u_j²`` for a pin) —
and every accepted move is evaluated exactly. Sensitivities of ``λ_max`` use the largest over
the top few eigenvectors, because ``λ_max`` is often multiple (balanced paths).
"""

from __future__ import annotations

import math
import time

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph

from ._banded import _inverse_iteration, banded_extremes

_TOL = 1e-9
#: Up to this N, ``eig_banded(select="i")`` (LAPACK ``dsbevx``) is faster than the bisection of
#: :func:`~platoon_design.mitigation._banded.banded_extremes`; above, its ``N×N`` work matrix
#: makes it ``O(N²)`` (measured: 0.25 vs 0.47 ms at N = 50, 1.1 vs 0.56 ms at N = 200,
#: 48 vs 3.4 ms at N = 1600).
_SELECT_MAX = 150


class LinkSpace:
    """Candidate links of one problem and exact evaluation of link sets."""

    def __init__(self, n: int, links, limits, floor: float | None):
        self.n = n
        self.links = tuple(links)
        ij = np.asarray(self.links, dtype=np.int64).reshape(-1, 2)
        self.a, self.b = ij[:, 0], ij[:, 1]
        self.E = len(self.links)
        self.pin = self.a == 0
        self.span = self.b - self.a
        self.bw = int(self.span[~self.pin].max()) if np.any(~self.pin) else 0
        self.limits = limits
        self.floor = floor
        self.cap = limits.follower_cap()
        self.fanout = math.inf if limits.leader_fanout is None else limits.leader_fanout
        self.max_links = math.inf if limits.max_links is None else limits.max_links
        # candidate links are sorted (i, j): their codes i·(n+1) + j are increasing
        self._codes = self.a * (n + 1) + self.b
        self.required = np.zeros(self.E, dtype=bool)
        if limits.required_links:
            self.required[self.lookup(limits.required_links)] = True
        self.evals = 0

    def lookup(self, pairs) -> np.ndarray:
        """Indices of the links ``pairs`` (``(i, j)``, ``i < j``) in the candidate set, ``-1``
        where a pair is not a candidate; vectorised (no per-link Python)."""
        ij = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
        codes = ij[:, 0] * (self.n + 1) + ij[:, 1]
        pos = np.searchsorted(self._codes, codes)
        pos = np.minimum(pos, max(self.E - 1, 0))
        hit = self.E > 0 and (self._codes[pos] == codes)
        return np.where(hit, pos, -1)

    # ------------------------------------------------------------------ assembly
    def band(self, x: np.ndarray) -> np.ndarray:
        ab = np.zeros((self.bw + 1, self.n))
        np.add.at(ab[0], self.b[x] - 1, 1.0)
        fl = x & ~self.pin
        np.add.at(ab[0], self.a[fl] - 1, 1.0)
        np.add.at(ab, (self.span[fl], self.a[fl] - 1), -1.0)
        return ab

    def dense(self, x: np.ndarray) -> np.ndarray:
        H = np.zeros((self.n, self.n))
        np.add.at(H, (self.b[x] - 1, self.b[x] - 1), 1.0)
        fl = x & ~self.pin
        ai, bi = self.a[fl] - 1, self.b[fl] - 1
        np.add.at(H, (ai, ai), 1.0)
        np.add.at(H, (ai, bi), -1.0)
        np.add.at(H, (bi, ai), -1.0)
        return H

    def extremes(self, x: np.ndarray, *, vectors: bool = False, q: int = 3):
        """``(λ_min, λ_max)`` and optionally ``(z, U)``: λ_min eigenvector, top-q eigenvectors."""
        self.evals += 1
        n = self.n
        if n <= 48:
            w, V = np.linalg.eigh(self.dense(x))
            if not vectors:
                return float(w[0]), float(w[-1])
            return float(w[0]), float(w[-1]), V[:, 0], V[:, max(0, n - q) :]
        ab = self.band(x)
        if n <= _SELECT_MAX:
            lo = float(
                sla.eig_banded(ab, lower=True, eigvals_only=True, select="i", select_range=(0, 0))[
                    0
                ]
            )
            hi = float(
                sla.eig_banded(
                    ab, lower=True, eigvals_only=True, select="i", select_range=(n - 1, n - 1)
                )[0]
            )
        else:
            lo, hi = banded_extremes(ab)
        if not vectors:
            return lo, hi
        # eigenvectors by (block) inverse iteration with banded Cholesky solves, O(N b²) each:
        # LAPACK's selected eigenvectors of eig_banded are ~100x slower for clustered λ_max
        z = _inverse_iteration(ab, lo - 1e-9 * (1.0 + abs(lo)), 1, upper_end=False)[:, 0]
        U = _inverse_iteration(ab, hi + 1e-9 * (1.0 + abs(hi)), min(q, n), upper_end=True)
        return lo, hi, z, U

    def sens(self, v: np.ndarray) -> np.ndarray:
        """``(v_i − v_j)²`` for every candidate link (``v_j²`` for pins); ``v`` may be n×q (max)."""
        v = v.reshape(self.n, -1)
        vb = v[self.b - 1]
        va = np.where(self.pin[:, None], 0.0, v[np.maximum(self.a - 1, 0)])
        return ((va - vb) ** 2).max(axis=1)

    def lmax_increase(
        self, x: np.ndarray, deg: np.ndarray, lmax: float, g: np.ndarray
    ) -> np.ndarray:
        """Estimated increase of ``λ_max`` when each link is added: the first-order term
        ``g`` or, if larger, the local lower bounds that the link creates — the star at
        each end (``λ ≥ ((d+1) + √((d−1)² + 4f))/2`` for ``d`` links, ``f`` of them to
        followers) and the link itself (``(d_a + d_b + 2)/2``)."""
        fdeg = deg.copy()
        np.add.at(fdeg, self.b[x & self.pin], -1)  # follower-degree = degree minus the pin
        d_b = deg[self.b] + 1
        f_b = fdeg[self.b] + np.where(self.pin, 0, 1)
        star_b = 0.5 * ((d_b + 1) + np.sqrt((d_b - 1.0) ** 2 + 4.0 * f_b))
        d_a = np.where(self.pin, 0, deg[self.a] + 1)
        f_a = np.where(self.pin, 0, fdeg[self.a] + 1)
        star_a = np.where(self.pin, 0.0, 0.5 * ((d_a + 1) + np.sqrt((d_a - 1.0) ** 2 + 4.0 * f_a)))
        edge = np.where(self.pin, 0.0, 0.5 * (d_a + d_b + 2.0))
        local = np.maximum(np.maximum(star_a, star_b), edge)
        return np.maximum(g, local - lmax)

    # ------------------------------------------------------------------ structure
    def degrees(self, x: np.ndarray) -> np.ndarray:
        deg = np.zeros(self.n + 1, dtype=np.int64)
        np.add.at(deg, self.a[x], 1)
        np.add.at(deg, self.b[x], 1)
        return deg

    def components(self, x: np.ndarray) -> np.ndarray:
        m = self.n + 1
        A = sp.coo_matrix((np.ones(int(x.sum())), (self.a[x], self.b[x])), shape=(m, m))
        return csgraph.connected_components(A, directed=False)[1]

    def connected(self, x: np.ndarray) -> bool:
        lab = self.components(x)
        return bool(np.all(lab == lab[0]))

    def caps_ok(self, x: np.ndarray) -> bool:
        deg = self.degrees(x)
        return bool(
            deg[0] <= self.fanout and np.all(deg[1:] <= self.cap) and x.sum() <= self.max_links
        )

    def can_add(self, x: np.ndarray, deg: np.ndarray) -> np.ndarray:
        """Mask of links not in ``x`` whose addition keeps every cap."""
        ok = ~x
        ok &= np.where(self.pin, deg[0] + 1 <= self.fanout, deg[self.a] + 1 <= self.cap)
        ok &= deg[self.b] + 1 <= self.cap
        if x.sum() + 1 > self.max_links:
            ok[:] = False
        return ok

    def feasible(self, x: np.ndarray, lam_min: float | None = None) -> bool:
        if not (self.caps_ok(x) and np.all(x[self.required]) and self.connected(x)):
            return False
        if self.floor is not None:
            lmin = self.extremes(x)[0] if lam_min is None else lam_min
            return lmin >= self.floor - _TOL
        return True

    def multi_path(self, k: int) -> np.ndarray:
        """``k`` interleaved balanced paths ``j, j+k, j+2k, …`` pinned at ``j = 1..k``
        (links not in the candidate set are dropped, required links added)."""
        x = np.zeros(self.E, dtype=bool)
        pins = np.arange(1, k + 1)
        v = np.arange(1, self.n + 1 - k)
        pairs = np.concatenate(
            [np.stack([np.zeros(k, np.int64), pins], 1), np.stack([v, v + k], 1)]
        )
        e = self.lookup(pairs)
        x[e[e >= 0]] = True
        return x | self.required


def _find(parent: dict, c: int) -> int:
    while parent[c] != c:
        parent[c] = parent[parent[c]]
        c = parent[c]
    return c


# ---------------------------------------------------------------------------- local search
class LocalSearch:
    """Repair + improvement moves on a :class:`LinkSpace`."""

    def __init__(
        self,
        space: LinkSpace,
        deadline: float,
        shortlist: int = 8,
        tick=None,
        kicks: bool = True,
        target: float = -math.inf,
    ):
        self.kicks = kicks
        #: certified lower bound on the optimal λ_max: once met, swaps cannot help
        self.target = target
        self.s = space
        self.deadline = deadline
        self.S = shortlist
        self.tick = tick if tick is not None else (lambda lmax: None)  # admissible λmax or inf

    def timed_out(self) -> bool:
        return time.perf_counter() > self.deadline

    def connect(self, x: np.ndarray) -> np.ndarray | None:
        """Join the components with the cheapest links (first-order ``λ_max`` cost plus the
        local bounds), Kruskal style within the caps; repeat until connected."""
        s = self.s
        x = x.copy()
        while True:
            lab = s.components(x)
            if np.all(lab == lab[0]):
                return x
            deg = s.degrees(x)
            ok = s.can_add(x, deg) & (lab[s.a] != lab[s.b])
            if not ok.any():
                return None
            _, lmax, _, U = s.extremes(x, vectors=True)
            score = np.where(ok, s.lmax_increase(x, deg, lmax, s.sens(U)), np.inf)
            parent = {int(c): int(c) for c in np.unique(lab)}

            added = 0
            deg = deg.copy()
            pins = int(deg[0])
            for e in np.argsort(score, kind="stable"):
                if not np.isfinite(score[e]):
                    break
                a, b = int(s.a[e]), int(s.b[e])
                ca, cb = _find(parent, int(lab[a])), _find(parent, int(lab[b]))
                if ca == cb or deg[b] + 1 > s.cap or x.sum() + 1 > s.max_links:
                    continue
                if a == 0:
                    if pins + 1 > s.fanout:
                        continue
                    pins += 1
                elif deg[a] + 1 > s.cap:
                    continue
                x[e] = True
                deg[a] += 1
                deg[b] += 1
                parent[ca] = cb
                added += 1
            if added == 0:
                return None

    def fix_caps(self, x: np.ndarray) -> np.ndarray | None:
        s = self.s
        x = x.copy()
        for _ in range(4 * s.E):
            deg = s.degrees(x)
            over = np.zeros(s.n + 1, dtype=bool)
            over[1:] = deg[1:] > s.cap
            over[0] = deg[0] > s.fanout
            too_many = x.sum() > s.max_links
            if not over.any() and not too_many:
                return x
            cand = x & ~s.required
            if not too_many:
                cand &= over[s.a] | over[s.b]
            if not cand.any():
                return None
            _, _, _, U = s.extremes(x, vectors=True)
            g = s.sens(U)
            # remove first a link whose removal keeps connectivity, largest λmax sensitivity
            order = np.flatnonzero(cand)[np.argsort(-g[cand])]
            for e in order[: self.S]:
                y = x.copy()
                y[e] = False
                if s.connected(y):
                    x = y
                    break
            else:
                x[order[0]] = False
        return None

    def raise_floor(self, x: np.ndarray) -> np.ndarray | None:
        s = self.s
        if s.floor is None:
            return x
        x = x.copy()
        while not self.timed_out():
            lmin, lmax, z, U = s.extremes(x, vectors=True)
            self.tick(math.inf)  # not yet admissible
            if lmin >= s.floor - _TOL:
                return x
            deg = s.degrees(x)
            ok = s.can_add(x, deg)
            if not ok.any():
                return None
            h = s.sens(z)
            g = s.sens(U)
            score = np.where(ok, h / (s.lmax_increase(x, deg, lmax, g) + 1e-3), -np.inf)
            order = np.argsort(-score)
            # far from the floor: add at once the best-scored links (disjoint ends) whose
            # first-order λ_min gains add up to half the deficit; exact single steps near it
            pick, used, acc = [], set(), 0.0
            need = 0.5 * (s.floor - lmin)
            for e in order:
                if not np.isfinite(score[e]) or acc >= need:
                    break
                ends = {int(s.a[e]), int(s.b[e])}
                if ends & used:
                    continue
                used |= ends
                pick.append(e)
                acc += h[e]
            if len(pick) >= 3:
                y = x.copy()
                y[pick] = True
                if s.caps_ok(y):
                    x = y
                    continue
            best, best_val = None, -np.inf
            for e in order[: self.S]:
                if not np.isfinite(score[e]):
                    break
                y = x.copy()
                y[e] = True
                l1, l2 = s.extremes(y)
                gain = l1 - lmin
                cost = max(l2 - lmax, 1e-9)
                val = (gain / cost) if l1 < s.floor - _TOL else 1e6 - l2
                if val > best_val:
                    best, best_val = e, val
            if best is None:
                return None
            x[best] = True
        return None

    def _move(self, x: np.ndarray, e: int, on: bool):
        """``x`` with link ``e`` set to ``on`` and its extremes ``(y, λ_min, λ_max)``;
        ``None`` when the move disconnects the platoon or drops ``λ_min`` below the floor."""
        s = self.s
        y = x.copy()
        y[e] = on
        if not s.connected(y):
            return None
        l1, l2 = s.extremes(y)
        if s.floor is not None and l1 < s.floor - _TOL:
            return None
        return y, l1, l2

    def improve(self, x: np.ndarray, *, rounds: int = 50) -> np.ndarray:
        """Removal and swap moves that lower ``λ_max`` while staying admissible."""
        s = self.s
        lmin, lmax = s.extremes(x)
        for _ in range(rounds):
            if self.timed_out():
                break
            _, _, z, U = s.extremes(x, vectors=True)
            self.tick(lmax)
            g = s.sens(U)
            improved = False
            # 1) removal of high-sensitivity links
            cand = np.flatnonzero(x & ~s.required)
            cand = cand[np.argsort(-g[cand])][: self.S]
            for e in cand:
                move = self._move(x, e, False)
                if move is None:
                    continue
                y, l1, l2 = move
                if l2 < lmax - _TOL or (l2 <= lmax + _TOL and l1 >= lmin - _TOL):
                    x, lmin, lmax, improved = y, l1, l2, True
                    break
            if improved:
                continue
            if lmax <= self.target + 1e-8 * (1.0 + abs(self.target)):
                break  # λ_max meets the certified bound (the search's own test of optimality)
            # 2) swap: drop a high-sensitivity link, add the best repairing link
            h = s.sens(z)
            for e in cand:
                if self.timed_out():
                    break
                y = x.copy()
                y[e] = False
                deg = s.degrees(y)
                ok = s.can_add(y, deg)
                ok[e] = False
                lab = s.components(y)
                if not np.all(lab == lab[0]):
                    ok &= lab[s.a] != lab[s.b]
                    score = np.where(ok, -g, -np.inf)
                else:
                    score = np.where(ok, h / (s.lmax_increase(y, deg, lmax, g) + 1e-3), -np.inf)
                order = np.argsort(-score)[: self.S]
                for f in order:
                    if not np.isfinite(score[f]):
                        break
                    move = self._move(y, f, True)
                    if move is None:
                        continue
                    yy, l1, l2 = move
                    if l2 < lmax - _TOL:
                        x, lmin, lmax, improved = yy, l1, l2, True
                        break
                if improved:
                    break
            if not improved:
                break
        return x

    def run(self, x: np.ndarray, *, improve: bool = True) -> np.ndarray | None:
        """Repair ``x`` (caps, connectivity, floor) and improve it; ``None`` if repair fails."""
        s = self.s
        x = x | s.required
        x = self.fix_caps(x)
        if x is None:
            return None
        x = self.connect(x)
        if x is None:
            return None
        x = self.raise_floor(x)
        if x is None or not s.feasible(x):
            return None
        if not improve:
            return x
        x = self.improve(x)
        return self.kick(x) if s.floor is not None and self.kicks else x

    def kick(self, x: np.ndarray, *, tries: int = 30, width: int = 3) -> np.ndarray:
        """Iterated local search for floor-constrained problems: remove the ``width`` links
        that feed ``λ_max`` most (keeping connectivity), restore the floor greedily, improve,
        and keep the result when ``λ_max`` went down."""
        s = self.s
        lmax = s.extremes(x)[1]
        fails = 0
        for _ in range(tries):
            if self.timed_out() or fails >= 4:
                break
            _, _, _, U = s.extremes(x, vectors=True)
            g = s.sens(U)
            y = x.copy()
            removed = 0
            for e in np.flatnonzero(x & ~s.required)[np.argsort(-g[x & ~s.required])]:
                y[e] = False
                if s.connected(y):
                    removed += 1
                    if removed >= width:
                        break
                else:
                    y[e] = True
            if removed == 0:
                break
            y = self.raise_floor(y)
            if y is None or not s.feasible(y):
                fails += 1
                continue
            y = self.improve(y, rounds=5)
            _, l2 = s.extremes(y)
            self.tick(min(lmax, l2))
            if l2 < lmax - _TOL:
                x, lmax, fails = y, l2, 0
            else:
                fails += 1
        return x


#: Periodic seeds (issue 23): at most this many link slots ``period × range`` per pattern.
_PERIODIC_SLOTS = 12
#: ... and only for platoons longer than this (a floor; shorter ones are searched well).
_PERIODIC_MIN_N = 64


def bloch_table(r: int, p: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, list]:
    """Every link pattern of period ``p`` and range ``r`` (links ``v → v + s``, ``s ≤ r``,
    repeated every ``p`` vehicles of an infinite strip): ``(patterns, λ_max, c)``, slots.

    ``λ_max``: the largest Laplacian eigenvalue of the infinite strip, the maximum over the
    Bloch phases ``θ`` (17 in ``[0, π]``) of the ``p×p`` Hermitian ``L(θ)``; ``c``: its
    homogenised conductance, ``λ_1(θ) p²/θ²`` at ``θ = 10⁻³`` (``λ_min`` of a long platoon
    built from it is about ``c π²/(4N²)``: a multi-path of ``k`` paths has ``c = k²``).
    """
    slots = [(v, s) for v in range(p) for s in range(1, r + 1)]
    masks = np.arange(1, 2 ** len(slots), dtype=np.int64)
    X = ((masks[:, None] >> np.arange(len(slots))) & 1).astype(float)

    def eig(theta: float) -> np.ndarray:
        M = np.zeros((len(X), p, p), complex)
        for e, (v, s) in enumerate(slots):  # p·r slots, not vehicles
            w, ph = (v + s) % p, np.exp(1j * theta * ((v + s) // p))
            x = X[:, e]
            M[:, v, v] += x
            M[:, w, w] += x
            M[:, v, w] -= x * ph
            M[:, w, v] -= x * np.conj(ph)
        return np.linalg.eigvalsh(M)

    th = 1e-3
    c = eig(th)[:, 0] * p * p / th**2
    lmax = np.max([eig(t)[:, -1] for t in np.linspace(0.0, np.pi, 17)], axis=0)
    return X.astype(bool), lmax, c, slots


def periodic_seed(space: LinkSpace, k_eff: int) -> np.ndarray | None:
    """The periodic pattern of smallest infinite-strip ``λ_max`` whose platoon meets the
    floor (issue 23), pinned as the ``k_eff`` multi-path is; ``None`` when none of the
    first 40 candidates does. Candidates: patterns whose conductance ``c`` reaches
    ``0.98 c*``, ``c*`` the multi-path's ``k²`` scaled by ``floor / λ_min(multi-path)``."""
    r = max(1, space.bw)
    mp = space.multi_path(k_eff)
    lmin_mp = space.extremes(mp)[0]
    if lmin_mp <= 0.0:
        return None
    need = 0.98 * float(k_eff) ** 2 * space.floor / lmin_mp
    rows = []
    for p in range(1, max(1, _PERIODIC_SLOTS // r) + 1):
        X, lmax, c, slots = bloch_table(r, p)
        for i in np.flatnonzero(c >= need):
            rows.append((float(lmax[i]), p, [slots[e] for e in np.flatnonzero(X[i])]))
    rows.sort(key=lambda t: (round(t[0], 9), t[1]))
    v = np.arange(1, space.n + 1)
    pins = np.stack([np.zeros(k_eff, np.int64), np.arange(1, k_eff + 1)], 1)
    for _, p, pattern in rows[:40]:
        pairs = [pins] + [
            np.stack([v[(v - 1) % p == u], v[(v - 1) % p == u] + s], 1) for u, s in pattern
        ]
        e = space.lookup(np.concatenate(pairs))
        x = np.zeros(space.E, dtype=bool)
        x[e[e >= 0]] = True
        x |= space.required
        if space.connected(x) and space.extremes(x)[0] >= space.floor - _TOL:
            return x
    return None


def seeds(space: LinkSpace, k_eff: int) -> list[np.ndarray]:
    """Structured starting points: ``k`` balanced pinned paths for every ``k ≤ k_eff`` (best
    first), the required links alone, and for small platoons every admissible link; under a
    ``λ_min`` floor in a long platoon, first the best periodic pattern that meets it
    (:func:`periodic_seed`)."""
    out = [space.multi_path(k) for k in range(k_eff, 0, -1)]
    if space.floor is not None and space.n > _PERIODIC_MIN_N:
        x = periodic_seed(space, k_eff)
        if x is not None:
            out.insert(0, x)
    if space.required.any():
        out.append(space.required.copy())
    if space.n <= 64:
        out.append(np.ones(space.E, dtype=bool))
    return out
