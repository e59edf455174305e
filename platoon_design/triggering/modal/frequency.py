r"""Closed form of the per-mode threshold (KYP lemma): ``σ*(λ) = 1/‖G_λ(c·)‖²_∞``.

Search values only (the frequency grid gives a lower estimate of the H∞ norm); certificates
are decided by the LMI blocks of :mod:`.blocks`. Conventions: :mod:`platoon_design.triggering.modal`.
For the ``2×2`` blocks ``s_max(G_λ(z))`` is evaluated by the compiled kernel of
:mod:`._hinf_jit` when numba is installed (numpy's arithmetic, the same bits as
:func:`_smax2_numpy`).
"""

from __future__ import annotations

import math
from collections import OrderedDict

import numpy as np

from ..._checks import check_real
from ...model import PlatoonModel
from ...topology import Topology
from . import _hinf_jit
from ._inputs import _gain, _lams, _model, _symmetric_modes
from ._nstate import _rho_n, _smax_n

__all__ = ["modal_sigma", "mode_decay_limit", "mode_sigma_limit"]

#: Frequencies of the dense grid of the H∞ evaluation (refined around the peak).
_GRID = 1024


def _smax(model, K, lam, z) -> np.ndarray:
    """Largest singular value of ``G_λ(z)`` for arrays ``lam`` (n, 1) and ``z`` (n, w)."""
    if K.shape[1] != 2:  # the lag model, a general (A, B): n×n blocks
        return _smax_n(model, K, lam, z)
    BK = model.B @ K
    return _smax2(model.A, (BK[0, 0], BK[0, 1], BK[1, 0], BK[1, 1]), lam, z)


def _smax2(A, bk, lam, z) -> np.ndarray:
    """:func:`_smax` for a ``2×2`` ``A``; ``bk`` the four entries of ``BK`` (scalars, or
    arrays broadcasting with ``lam``: one gain per row). Through the compiled kernel of
    :mod:`._hinf_jit` when numba is installed (numpy's arithmetic, the same bits as
    :func:`_smax2_numpy`), else :func:`_smax2_numpy`."""
    z = np.asarray(z)
    if z.ndim == 2 and _hinf_jit.enabled():
        return _hinf_jit.smax2(A, bk, lam, z)
    return _smax2_numpy(A, bk, lam, z)


def _smax2_numpy(A, bk, lam, z) -> np.ndarray:
    """:func:`_smax2` in numpy (the reference of the kernel)."""
    b00, b01, b10, b11 = bk
    # (zI − A_λ)⁻¹ with A_λ = A − λBK, closed-form 2×2 inverse
    a = z - (A[0, 0] - lam * b00)
    b = -(A[0, 1] - lam * b01)
    c = -(A[1, 0] - lam * b10)
    d = z - (A[1, 1] - lam * b11)
    det = a * d - b * c
    # X = (zI − A_λ)⁻¹ λBK; G = λ(I − X)
    i00, i01, i10, i11 = d / det, -b / det, -c / det, a / det
    x00 = lam * (i00 * b00 + i01 * b10)
    x01 = lam * (i00 * b01 + i01 * b11)
    x10 = lam * (i10 * b00 + i11 * b10)
    x11 = lam * (i10 * b01 + i11 * b11)
    g00, g01, g10, g11 = lam * (1 - x00), -lam * x01, -lam * x10, lam * (1 - x11)
    fro = np.abs(g00) ** 2 + np.abs(g01) ** 2 + np.abs(g10) ** 2 + np.abs(g11) ** 2
    dg = np.abs(g00 * g11 - g01 * g10) ** 2
    return np.sqrt(0.5 * (fro + np.sqrt(np.maximum(fro * fro - 4.0 * dg, 0.0))))


def _rho(model, K, lam) -> np.ndarray:
    """Spectral radius of ``A − λBK`` (vectorised, closed form for 2×2)."""
    if K.shape[1] != 2:
        return _rho_n(model, K, lam)
    A, B = model.A, model.B
    M = A[None] - lam[:, None, None] * (B @ K)[None]
    tr = M[:, 0, 0] + M[:, 1, 1]
    det = M[:, 0, 0] * M[:, 1, 1] - M[:, 0, 1] * M[:, 1, 0]
    disc = tr * tr - 4 * det
    sq = np.sqrt(np.abs(disc))
    return np.where(disc >= 0, (np.abs(tr) + sq) / 2, np.sqrt(np.abs(det)))


def _hinf(model, K, lam, c) -> np.ndarray:
    """``sup_ω s_max(G_λ(c e^{iω}))`` per ``λ`` (grid of :data:`_GRID` points + refinement)."""
    if K.shape[1] == 2 and _hinf_jit.enabled():  # the compiled grid and refinement
        BK = model.B @ K
        return _hinf2_jit(model.A, (BK[0, 0], BK[0, 1], BK[1, 0], BK[1, 1]), lam, c)
    lam = lam[:, None]
    return _hinf_of(lambda z: _smax(model, K, lam, z), lam.shape[0], c)


def _hinf2_jit(A, bk, lam, c) -> np.ndarray:
    """:func:`_hinf_of` of :func:`_smax2` in the compiled kernel (:func:`._hinf_jit.hinf2`:
    the same bits)."""
    return _hinf_jit.hinf2(A, bk, lam, c, _GRID, _REFINE_POINTS, _REFINE_ROUNDS)


#: Local refinement of the grid maximum: rounds of this many points each (the bracket
#: shrinks by ``2/(points − 1)`` a round: ``(2/15)⁶ ≈ 6·10⁻⁶`` of the grid's spacing,
#: finer than the 24 golden-section steps it replaces, ``0.618²⁴ ≈ 10⁻⁵``).
_REFINE_POINTS, _REFINE_ROUNDS = 16, 6


def _hinf_of(f, m: int, c) -> np.ndarray:
    """``sup_ω f(c e^{iω})`` per row for ``f`` mapping ``z`` (m, w) to ``s_max`` (m, w): the
    dense grid, then :data:`_REFINE_ROUNDS` vectorised local grids around its maximum."""
    c = np.broadcast_to(np.asarray(c, dtype=float), (m,))[:, None]
    w = np.linspace(0.0, math.pi, _GRID)[None, :]
    s = f(c * np.exp(1j * w))
    k = np.argmax(s, axis=1)
    rows = np.arange(m)
    best = s[rows, k]
    h = math.pi / (_GRID - 1)
    lo = np.clip(w[0, k] - h, 0.0, math.pi)
    hi = np.clip(w[0, k] + h, 0.0, math.pi)
    t = np.linspace(0.0, 1.0, _REFINE_POINTS)[None, :]
    for _ in range(_REFINE_ROUNDS):
        x = lo[:, None] + (hi - lo)[:, None] * t
        s = f(c * np.exp(1j * x))
        k = np.argmax(s, axis=1)
        best = np.maximum(best, s[rows, k])
        step = (hi - lo) / (_REFINE_POINTS - 1)
        xk = x[rows, k]
        lo, hi = np.clip(xk - step, 0.0, math.pi), np.clip(xk + step, 0.0, math.pi)
    return best


def _hinf_golden(model, K, lam, c) -> np.ndarray:
    """The former route of :func:`_hinf` (24 golden-section steps of one frequency per mode):
    kept as the reference of ``tests/codesign/test_frequency_fast.py`` and
    ``benchmarks/bench_codesign.py``."""
    lam = lam[:, None]
    c = np.broadcast_to(np.asarray(c, dtype=float), (lam.shape[0],))[:, None]
    w = np.linspace(0.0, math.pi, _GRID)[None, :]
    s = _smax(model, K, lam, c * np.exp(1j * w))
    k = np.argmax(s, axis=1)
    best = s[np.arange(s.shape[0]), k]
    h = math.pi / (_GRID - 1)
    lo = np.clip(w[0, k] - h, 0.0, math.pi)
    hi = np.clip(w[0, k] + h, 0.0, math.pi)
    g = (math.sqrt(5) - 1) / 2
    for _ in range(24):
        x1 = hi - g * (hi - lo)
        x2 = lo + g * (hi - lo)
        f1 = _smax(model, K, lam, c * np.exp(1j * x1[:, None]))[:, 0]
        f2 = _smax(model, K, lam, c * np.exp(1j * x2[:, None]))[:, 0]
        left = f1 > f2
        hi = np.where(left, x2, hi)
        lo = np.where(left, lo, x1)
        best = np.maximum(best, np.maximum(f1, f2))
    return best


def _sigma_limits(model, Ks, lam, alpha: float = 0.0) -> np.ndarray:
    """``σ*(λ_j)`` for many gains at once: ``Ks`` (M, 2), ``lam`` (n,) → (M, n), the same
    numbers as :func:`mode_sigma_limit` gain by gain (row-wise the same arithmetic), in
    chunks of :data:`_CHUNK_ROWS` (gain, mode) rows. Two-state models only."""
    Ks = np.asarray(Ks, dtype=float).reshape(-1, 2)
    lam = np.asarray(lam, dtype=float)
    A, B = model.A, model.B
    c = math.sqrt(1.0 - alpha)
    M, n = Ks.shape[0], lam.size
    out = np.zeros(M * n)
    lam_r = np.tile(lam, M)
    g = np.repeat(np.arange(M), n)
    bk = [B[i, 0] * Ks[g, j] for i in (0, 1) for j in (0, 1)]  # B @ K, entry by entry
    for lo in range(0, M * n, _CHUNK_ROWS):
        sl = slice(lo, min(M * n, lo + _CHUNK_ROWS))
        bks = [x[sl] for x in bk]
        rho = _rho2(A, bks, lam_r[sl])
        st = np.flatnonzero(rho < c)
        if st.size:
            lr = lam_r[sl][st][:, None]
            bs = tuple(x[st][:, None] for x in bks)
            if _hinf_jit.enabled():
                h = _hinf2_jit(A, bs, lr, c)
            else:
                h = _hinf_of(lambda z, lr=lr, bs=bs: _smax2(A, bs, lr, z), st.size, c)
            out[lo + st] = 1.0 / h**2
    return out.reshape(M, n)


#: (gain, mode) rows per chunk of :func:`_sigma_limits` (× :data:`_GRID` complex numbers).
_CHUNK_ROWS = 1024


def _rho2(A, bk, lam) -> np.ndarray:
    """:func:`_rho` for a ``2×2`` ``A`` with ``BK`` entries per row (as :func:`_smax2`)."""
    b00, b01, b10, b11 = bk
    m00, m01 = A[0, 0] - lam * b00, A[0, 1] - lam * b01
    m10, m11 = A[1, 0] - lam * b10, A[1, 1] - lam * b11
    tr = m00 + m11
    det = m00 * m11 - m01 * m10
    disc = tr * tr - 4 * det
    sq = np.sqrt(np.abs(disc))
    return np.where(disc >= 0, (np.abs(tr) + sq) / 2, np.sqrt(np.abs(det)))


def mode_sigma_limit(K, lambdas, *, model: PlatoonModel | None = None, alpha: float = 0.0):
    r"""``σ*(λ)``: the largest ``σ`` for which the mode-``λ`` block certifies decay ``α``.

    ``σ*(λ) = 1/‖G_λ(c·)‖²_∞`` with ``c = √(1 − α)`` (KYP lemma; module docstring), ``0``
    where ``ρ(A − λBK) ≥ c``. A search value: the frequency grid gives a lower estimate of
    the H∞ norm, so ``σ*`` may be optimistic by rounding; certificates are always decided by
    the LMI (:func:`certify_modal`).

    Parameters
    ----------
    K : array_like (1, 2) or GainDesign
        The gain ``[k_p, k_v]``.
    lambdas : array_like
        Eigenvalues ``λ > 0`` of ``H``.
    model : PlatoonModel, optional
        Default: the model of a ``GainDesign``, else ``T = 0.2``.
    alpha : float, default 0
        Required decay per step, ``0 ≤ α < 1``.

    Returns
    -------
    ndarray
        ``σ*(λ)`` per eigenvalue.

    Examples
    --------
    >>> from platoon_design import Topology, design_gains
    >>> gd = design_gains(Topology.bidirectional(6), xi=0.98 ** 0.5)
    >>> s = mode_sigma_limit(gd, gd.topology.eigenvalues)
    >>> bool(1.6e-4 < s.min() < 1.8e-4), int(s.argmin())   # the largest eigenvalue binds
    (True, 5)
    """
    model = _model(model, K)
    K = _gain(K, model.n_states)
    lam = _lams(lambdas)
    alpha = check_real("alpha", alpha, low=0.0, high=1.0, high_open=True)
    c = math.sqrt(1.0 - alpha)
    stable = _rho(model, K, lam) < c
    out = np.zeros(lam.shape)
    if stable.any():
        out[stable] = 1.0 / _hinf(model, K, lam[stable], c) ** 2
    return out


def mode_decay_limit(K, lambdas, *, sigma: float, model: PlatoonModel | None = None):
    """Largest decay ``α`` per mode at threshold ``σ`` (frequency-domain bisection).

    ``α*(λ) = 1 − c²`` for the smallest ``c`` with ``ρ(A_λ) < c`` and ``σ‖G_λ(c·)‖²_∞ < 1``;
    ``−inf`` where no ``α ≥ 0`` is possible. A search value (see :func:`mode_sigma_limit`).

    Parameters
    ----------
    K : array_like (1, 2) or GainDesign
    lambdas : array_like
    sigma : float
        ``σ ≥ 0``.
    model : PlatoonModel, optional

    Returns
    -------
    ndarray

    Examples
    --------
    >>> from platoon_design import Topology, design_gains
    >>> gd = design_gains(Topology.bidirectional(6), xi=0.98 ** 0.5)
    >>> round(float(mode_decay_limit(gd, gd.topology.eigenvalues, sigma=1e-5).min()), 4)
    0.0152
    """
    model = _model(model, K)
    K = _gain(K, model.n_states)
    lam = _lams(lambdas)
    sigma = check_real("sigma", sigma, low=0.0)
    return _decay_limits(model, K, lam, sigma).copy()


#: Bisection steps of the former route: the root is the smallest feasible point of the grid
#: ``ρ(1 + 10⁻¹²) + k·(1 − ρ(1 + 10⁻¹²))·2⁻³⁴``, which :func:`_decay_limits` keeps.
_DECAY_STEPS = 34
#: Smallest grid step of the decay-limit root search (one ulp of 1.0; see
#: :func:`_smallest_feasible`).
_MIN_WIDTH = float(np.spacing(1.0))
#: Most (K, λ) keys and stored evaluations per key of the decay-limit cache.
_CACHE_KEYS, _CACHE_EVALS = 32, 200_000
_cache: OrderedDict = OrderedDict()


class _DecayState:
    """What one ``(model, K, λ)`` key knows: ``ρ(A_λ)``, ``‖G_λ‖_∞`` on the unit circle, the
    results per ``σ`` and every evaluation ``(mode, c, ‖G_λ(c·)‖_∞)`` made so far (the
    brackets of a later ``σ`` start from them: ``‖G_λ(c·)‖_∞`` is non-increasing in
    ``c > ρ``, maximum modulus on ``|z| ≥ c``)."""

    def __init__(self, hinf, rho):
        self.hinf, self.rho = hinf, rho
        self.h1 = None
        self.results: dict = {}
        self.j = np.zeros(0, dtype=np.intp)
        self.c = np.zeros(0)
        self.h = np.zeros(0)

    def evaluate(self, j, c) -> np.ndarray:
        h = self.hinf(j, c)
        if self.j.size < _CACHE_EVALS:
            self.j = np.concatenate([self.j, j])
            self.c = np.concatenate([self.c, c])
            self.h = np.concatenate([self.h, h])
        return h


def _state(model, K, lam) -> _DecayState:
    key = (model.A.tobytes(), model.B.tobytes(), K.tobytes(), lam.tobytes())
    st = _cache.get(key)
    if st is None:
        lam2 = lam[:, None]

        def hinf(j, c, lam2=lam2):
            return _hinf(model, K, lam2[j, 0], c)

        st = _DecayState(hinf, _rho(model, K, lam))
        _cache[key] = st
        while len(_cache) > _CACHE_KEYS:
            _cache.popitem(last=False)
    else:
        _cache.move_to_end(key)
    return st


def _decay_limits(model, K, lam, sigma: float, state: _DecayState | None = None) -> np.ndarray:
    """:func:`mode_decay_limit` on checked input (cached per ``(model, K, λ)`` and ``σ``).

    Per mode, the smallest feasible point (``σ‖G_λ(c·)‖²_∞ < 1``) of the grid of the former
    34-step bisection on ``[ρ(1 + 10⁻¹²), 1]``: a bracketing root search on
    ``1/‖G_λ(c·)‖_∞ − √σ`` (Illinois steps, every third a bisection step, vectorised over
    the modes), started from the tightest bracket the key's earlier evaluations give, until
    the bracket is one grid step wide; then one evaluation decides between its two grid
    points. The answer does not depend on what was cached (the predicate is monotone in
    ``c``).
    """
    st = _state(model, K, lam) if state is None else state
    if sigma in st.results:
        return st.results[sigma]
    rho = st.rho
    out = np.full(lam.shape, -math.inf)
    ok = rho < 1.0
    if sigma == 0:
        out[ok] = 1.0 - rho[ok] ** 2
    else:
        if st.h1 is None:
            st.h1 = _hinf(model, K, lam, np.ones_like(lam))
        ok &= sigma * st.h1**2 < 1.0
        if ok.any():
            c = _smallest_feasible(st, np.flatnonzero(ok), sigma)
            out[ok] = 1.0 - c * c
    st.results[sigma] = out
    return out


def _smallest_feasible(st: _DecayState, idx: np.ndarray, sigma: float) -> np.ndarray:
    """Smallest feasible grid point per mode ``idx`` (see :func:`_decay_limits`)."""
    lo0 = st.rho[idx] * (1 + 1e-12)  # c just above ρ: infeasible (G blows up at the pole)
    # at least one ulp of 1.0 (two of the bracket's values, which lie in [0.5, 1)): a mode
    # with 1 − ρ below 2³⁴ ulps (BD, N = 1000: λ_min = 2.5·10⁻⁶) has a grid finer than the
    # floats, where a bracket of adjacent floats stays wider than the grid step for ever
    width = np.maximum((1.0 - lo0) * 2.0**-_DECAY_STEPS, _MIN_WIDTH)
    ss = math.sqrt(sigma)
    lo, hi = lo0.copy(), np.ones(idx.size)
    glo, ghi = np.full(idx.size, -ss), 1.0 / st.h1[idx] - ss
    if st.j.size:  # the tightest brackets known from earlier evaluations of this key
        pos = np.full(st.rho.size, -1, dtype=np.intp)
        pos[idx] = np.arange(idx.size)
        p = pos[st.j]
        m = p >= 0
        p, cc, hh = p[m], st.c[m], st.h[m]
        feas = sigma * hh**2 < 1.0
        for sel, end in ((~feas, "lo"), (feas, "hi")):
            ps, cs, gs = p[sel], cc[sel], 1.0 / hh[sel] - ss
            o = np.lexsort((cs, ps))  # by mode, then c ascending
            ps, cs, gs = ps[o], cs[o], gs[o]
            new_mode = np.r_[True, ps[1:] != ps[:-1]] if ps.size else np.zeros(0, bool)
            if end == "lo":  # the largest infeasible c per mode
                k = np.flatnonzero(np.r_[new_mode[1:], True]) if ps.size else new_mode
                k = k[cs[k] > lo[ps[k]]]
                lo[ps[k]], glo[ps[k]] = cs[k], gs[k]
            else:  # the smallest feasible c per mode
                k = np.flatnonzero(new_mode)
                k = k[cs[k] < hi[ps[k]]]
                hi[ps[k]], ghi[ps[k]] = cs[k], gs[k]
    side = np.zeros(idx.size)
    act = np.flatnonzero(hi - lo > width)
    it = 0
    while act.size:
        lo_a, hi_a, gl, gh = lo[act], hi[act], glo[act], ghi[act]
        mid = 0.5 * (lo_a + hi_a)
        if it % 3 == 2:
            x = mid
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                x = lo_a + (hi_a - lo_a) * (-gl) / (gh - gl)
            x = np.where(np.isfinite(x), x, mid)
        # at least half a grid step inside the bracket (an end already at the root would
        # otherwise hold the steps there, each gaining nothing)
        wa = 0.5 * width[act]
        x = np.clip(x, lo_a + wa, hi_a - wa)
        h = st.evaluate(idx[act], x)
        feas = sigma * h**2 < 1.0
        gx = 1.0 / h - ss
        sa = side[act]
        # Illinois: the end kept twice in a row has its value halved
        glo[act] = np.where(feas, np.where(sa > 0, 0.5 * gl, gl), gx)
        ghi[act] = np.where(feas, gx, np.where(sa < 0, 0.5 * gh, gh))
        hi[act] = np.where(feas, x, hi_a)
        lo[act] = np.where(feas, lo_a, x)
        side[act] = np.where(feas, 1.0, -1.0)
        act = act[hi[act] - lo[act] > width[act]]
        it += 1
    # the grid point just above lo: feasible → the answer; else the next one (above hi)
    k1 = np.floor((lo - lo0) / width) + 1.0
    g1 = lo0 + k1 * width
    inside = np.flatnonzero(g1 < hi)
    res = np.minimum(g1, 1.0)
    if inside.size:
        h = st.evaluate(idx[inside], g1[inside])
        res[inside] = np.where(sigma * h**2 < 1.0, g1[inside], g1[inside] + width[inside])
    return np.minimum(res, 1.0)


def _decay_limit_bisect(model, K, lam, sigma: float, hinf=None) -> np.ndarray:
    """The former route of :func:`mode_decay_limit` (34 bisection steps of ``hinf``, by
    default :func:`_hinf_golden`): the reference of ``tests/codesign/test_frequency_fast.py``
    and ``benchmarks/bench_codesign.py``."""
    hinf = _hinf_golden if hinf is None else hinf
    rho = _rho(model, K, lam)
    out = np.full(lam.shape, -math.inf)
    ok = rho < 1.0
    if sigma == 0:
        out[ok] = 1.0 - rho[ok] ** 2
        return out
    ok &= sigma * hinf(model, K, lam, np.ones_like(lam)) ** 2 < 1.0
    if not ok.any():
        return out
    lo = rho[ok] * (1 + 1e-12)
    hi = np.ones(ok.sum())
    lk = lam[ok]
    for _ in range(_DECAY_STEPS):
        mid = 0.5 * (lo + hi)
        feas = sigma * hinf(model, K, lk, mid) ** 2 < 1.0
        hi = np.where(feas, mid, hi)
        lo = np.where(feas, lo, mid)
    out[ok] = 1.0 - hi * hi
    return out


def modal_sigma(K, topology: Topology, *, model: PlatoonModel | None = None, alpha: float = 0.0):
    """``min_j σ*(λ_j)`` over every eigenvalue of ``H`` and the binding eigenvalue.

    Parameters
    ----------
    K : array_like (1, 2) or GainDesign
    topology : Topology
    model : PlatoonModel, optional
    alpha : float, default 0

    Returns
    -------
    sigma, lam : float

    Raises
    ------
    NotSupportedError
        ``H`` is not symmetric (directed topology).
    """
    lam = _symmetric_modes(topology, "modal_sigma")
    s = mode_sigma_limit(K, lam, model=model, alpha=alpha)
    j = int(np.argmin(s))
    return float(s[j]), float(lam[j])
