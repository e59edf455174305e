r"""The compiled code of :mod:`._kernel` (numba): :func:`_run` (one scenario at a time) and
:func:`_run_vec` (a batch in chunks of scenarios), each a short driver over phase helpers in
the order of :class:`._stepper._Stepper` (decision, ``μ``, inputs and tallies, propagation).
See :mod:`._kernel` for what is compiled, when it is used and how it agrees with numpy.

Every ``njit`` function lives in this one file, on purpose: numba's on-disk cache
(``cache=True``) checks only the source file of the function it loaded (its modification time
and size), not the files of the functions it calls, so a helper imported from another file
could change without invalidating the compiled kernels that inlined it. With all compiled
code here, any edit of a helper invalidates both kernels. Compiling without the cache is no
option: every process would compile both kernels again at its first call (seconds each).

The kernels share the CSR row products :func:`_norms` (the batch's further decision rounds
call it on one column of a chunk), the rule :func:`_viol` and :func:`_maxabs`;
:func:`_norms_all` is the batch's vectorised pass over a whole chunk. State arrays are those
of :class:`._stepper._Stepper` (``(N,)`` for one scenario, ``(N, c)`` for a chunk); tuples:
``csr = (ptr, ind, val)``, ``rule = (sigma, dynamic, theta)``, ``gains = (kp, kv, kvg)``.
"""

from __future__ import annotations

import numpy as np

try:  # numba is optional (extra "fast"); without it these stay plain Python, never called
    from numba import njit
except ImportError:  # pragma: no cover - exercised by the fallback test via ENABLED
    njit = None


# ------------------------------------------------------------------------ shared helpers
def _norms(ptr, ind, val, k, n, Dp, Dv, Ep, Ev, HXp, HXv, nq):
    """``HX = H_k (δ + e)`` row by row (CSR order) and ``nq = ‖(HX)_i‖²``, on vectors."""
    for i in range(n):
        sp = 0.0
        sv = 0.0
        for q in range(ptr[k, i], ptr[k, i + 1]):
            j = ind[q]
            h = val[q]
            sp += h * (Dp[j] + Ep[j])
            sv += h * (Dv[j] + Ev[j])
        HXp[i] = sp
        HXv[i] = sv
        a = sp * sp
        b = sv * sv
        nq[i] = a + b


def _viol(ne, nq, sigma, dynamic, theta, mu):
    """The rule of one vehicle: static ``‖e‖² ≥ σ‖q̂‖²``, dynamic ``θ(‖e‖² − σ‖q̂‖²) > μ``."""
    tmp = sigma * nq
    if dynamic:
        return (ne - tmp) * theta > mu
    return ne >= tmp


def _maxabs(x, n):
    """``max_i |x_i|`` over ``i < n``, from 0; a NaN wins."""
    m = 0.0
    for i in range(n):
        a = abs(x[i])
        if a > m or a != a:
            m = a
    return m


# ------------------------------------------------------------------ one scenario: _run
def _s_decide(
    ptr, ind, val, k, n, full, sigma, dynamic, theta, Dp, Dv, Ep, Ev, HXp, HXv, nq, ne, mu, S, new
):
    """Broadcast set ``S`` of this step (every vehicle when ``full``), in rounds. One exit on
    purpose: an early return kept numba from pruning the reference counts, per step."""
    if full:
        for i in range(n):
            Ep[i] = 0.0
            Ev[i] = 0.0
            ne[i] = 0.0
            S[i] = True
        _norms(ptr, ind, val, k, n, Dp, Dv, Ep, Ev, HXp, HXv, nq)
        anyv = False
    else:
        for i in range(n):
            a = Ep[i] * Ep[i]
            c = Ev[i] * Ev[i]
            ne[i] = a + c
        _norms(ptr, ind, val, k, n, Dp, Dv, Ep, Ev, HXp, HXv, nq)
        anyv = False
        for i in range(n):
            S[i] = _viol(ne[i], nq[i], sigma[i], dynamic, theta[i], mu[i])
            anyv = anyv or S[i]
    while anyv:
        for i in range(n):
            if S[i]:
                Ep[i] = 0.0
                Ev[i] = 0.0
                ne[i] = 0.0
        _norms(ptr, ind, val, k, n, Dp, Dv, Ep, Ev, HXp, HXv, nq)
        anyv = False
        for i in range(n):
            new[i] = (not S[i]) and _viol(ne[i], nq[i], sigma[i], dynamic, theta[i], mu[i])
            anyv = anyv or new[i]
        for i in range(n):
            S[i] = S[i] or new[i]


def _s_mu(n, sigma, rho, vartheta, nq, ne, mu):
    """The dynamic variable: ``μ ← (1 − ρ) μ + ϑ (σ‖q̂‖² − ‖e‖²)``."""
    for i in range(n):
        tmp = sigma[i] * nq[i]
        tmp = tmp - ne[i]
        tmp = tmp * vartheta[i]
        mu[i] = mu[i] * (1.0 - rho[i]) + tmp


def _s_inputs(
    b, t, n, gains, held, has_att, mask, targets, has_stops, stops, HXp, HXv, U, S, aff, latched
):
    """Inputs ``U`` and affected mask, with the hold rule; returns the longest run of an
    affected vehicle since its latched attack stop (``Δ*``)."""
    kp, kv, kvg = gains
    over = 0
    for i in range(n):
        attacked = has_att and mask[b, t] and targets[i]
        u = HXp[i] * kp
        g = kvg if attacked else kv
        u = -(u + HXv[i] * g)
        if not held or S[i]:
            U[i] = u
            aff[i] = attacked
        if held and has_stops:
            if S[i]:
                latched[i] = stops[b, t]
            if aff[i]:
                over = max(over, t + 1 - latched[i])
    return over


def _s_tally(b, t, n, S, aff, counts, aff_any, record, rec_s, rec_a):
    """Broadcast counts (from ``t = 1``), whether any vehicle is affected, and with
    ``record`` row ``t`` of the traces of ``S`` and of the affected mask."""
    anya = False
    for i in range(n):
        anya = anya or aff[i]
        if t > 0 and S[i]:
            counts[b, i] += 1
    aff_any[b, t] = anya
    if record:
        for i in range(n):
            rec_s[t, i] = S[i]
            rec_a[t, i] = aff[i]


def _s_propagate(n, T, tv0, predictor, Dp, Dv, Ep, Ev, U):
    """One step of ``δ`` and of the estimate errors ``e`` (predictor or zero-order hold)."""
    for i in range(n):
        if predictor:
            Ep[i] = Ep[i] + Ev[i] * T
        else:
            Ep[i] = Ep[i] - Dv[i] * T
            Ep[i] = Ep[i] - tv0
        Dp[i] = Dp[i] + Dv[i] * T
        tmp = U[i] * T
        Ev[i] = Ev[i] - tmp
        Dv[i] = Dv[i] + tmp


def _s_record(t, n, dynamic, Dp, Dv, mu, rec_d, rec_mu):
    """Row ``t`` of the recorded ``δ`` (and ``μ``)."""
    for i in range(n):
        rec_d[t, i, 0] = Dp[i]
        rec_d[t, i, 1] = Dv[i]
        if dynamic:
            rec_mu[t, i] = mu[i]


def _run(
    ptr, ind, val, idx, forced, periodic, dynamic, predictor, held,
    kp, kv, kvg, T, sigma, rho, vartheta, theta, mu0,
    delta0, v0, mask, targets, stops, has_att, has_stops, record,
    E, aff_any, counts, lag, final, rec_d, rec_s, rec_a, rec_mu,
):  # fmt: skip
    """All scenarios: ``delta0 (B, N, 2)``, ``mask (B, steps)`` and ``targets (N,)`` (vehicle ``i`` is
    attacked at ``t`` when both hold), ``stops (B, steps)``; outputs ``E (B, steps+1)``, ``aff_any (B, steps)``,
    ``counts (B, N)``, ``lag``, ``final (B,)``; with ``record`` the traces of scenario 0."""
    nb, n, _ = delta0.shape
    steps = idx.shape[0]
    Dp, Dv, Ep, Ev, U = np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    HXp, HXv, nq, ne, mu = np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    S, new, aff = np.empty(n, dtype=np.bool_), np.empty(n, dtype=np.bool_), np.empty(n, np.bool_)
    latched = np.empty(n, dtype=np.int64)
    for b in range(nb):
        Dp[:] = delta0[b, :, 0]
        Dv[:] = delta0[b, :, 1]
        Ep[:], Ev[:], U[:], aff[:], latched[:] = 0.0, 0.0, 0.0, False, 0
        mu[:] = mu0
        tv0 = T * v0[b]
        lg = 0
        if record:
            _s_record(0, n, dynamic, Dp, Dv, mu, rec_d, rec_mu)
        for t in range(steps):
            E[b, t] = _maxabs(Dv, n)
            _s_decide(
                ptr, ind, val, idx[t], n, forced[t] or periodic, sigma, dynamic, theta,
                Dp, Dv, Ep, Ev, HXp, HXv, nq, ne, mu, S, new,
            )  # fmt: skip
            if dynamic:
                _s_mu(n, sigma, rho, vartheta, nq, ne, mu)
            over = _s_inputs(
                b, t, n, (kp, kv, kvg), held, has_att, mask, targets, has_stops, stops,
                HXp, HXv, U, S, aff, latched,
            )  # fmt: skip
            lg = max(lg, over)
            _s_tally(b, t, n, S, aff, counts, aff_any, record, rec_s, rec_a)
            _s_propagate(n, T, tv0, predictor, Dp, Dv, Ep, Ev, U)
            if record:
                _s_record(t + 1, n, dynamic, Dp, Dv, mu, rec_d, rec_mu)
        m, f = _maxabs(Dv, n), _maxabs(Dp, n)
        E[b, steps] = m
        final[b] = max(f, m) if f == f and m == m else np.nan
        lag[b] = lg


# -------------------------------------------------------- a batch, chunk by chunk: _run_vec
def _norms_all(ptr, ind, val, k, n, c, Dp, Dv, Ep, Ev, HXp, HXv, nq):
    """:func:`_norms` on the ``c`` columns of a chunk at once (the loops over columns
    vectorise)."""
    for i in range(n):
        hp, hv, nqi = HXp[i], HXv[i], nq[i]
        for b in range(c):
            hp[b] = 0.0
            hv[b] = 0.0
        for q in range(ptr[k, i], ptr[k, i + 1]):
            j = ind[q]
            h = val[q]
            dp, dv, ep, ev = Dp[j], Dv[j], Ep[j], Ev[j]
            for b in range(c):
                hp[b] += h * (dp[b] + ep[b])
                hv[b] += h * (dv[b] + ev[b])
        for b in range(c):
            a = hp[b] * hp[b]
            d = hv[b] * hv[b]
            nqi[b] = a + d


def _v_first(csr, k, n, c, rule, dec, S):
    """First decision round on every column; returns the number of violators."""
    ptr, ind, val = csr
    sigma, dynamic, theta = rule
    Dp, Dv, Ep, Ev, HXp, HXv, nq, ne, mu = dec
    _norms_all(ptr, ind, val, k, n, c, Dp, Dv, Ep, Ev, HXp, HXv, nq)
    nv = 0
    for i in range(n):
        si, thi = sigma[i], theta[i]
        Si, nei, nqi, mui = S[i], ne[i], nq[i], mu[i]
        if dynamic:
            for b in range(c):
                v = (nei[b] - si * nqi[b]) * thi > mui[b]
                Si[b] = v
                nv += v
        else:
            for b in range(c):
                v = nei[b] >= si * nqi[b]
                Si[b] = v
                nv += v
    return nv


def _v_second(csr, k, n, c, rule, dec, S, new, col):
    """Second round on every column (a column without broadcaster is unchanged): the new
    violators ``new`` and the columns ``col`` that have one; returns their number."""
    ptr, ind, val = csr
    sigma, dynamic, theta = rule
    Dp, Dv, Ep, Ev, HXp, HXv, nq, ne, mu = dec
    for i in range(n):
        Si, Epi, Evi, nei = S[i], Ep[i], Ev[i], ne[i]
        for b in range(c):
            s_ = Si[b]
            Epi[b] = 0.0 if s_ else Epi[b]
            Evi[b] = 0.0 if s_ else Evi[b]
            nei[b] = 0.0 if s_ else nei[b]
    _norms_all(ptr, ind, val, k, n, c, Dp, Dv, Ep, Ev, HXp, HXv, nq)
    col[:] = False
    nnew = 0
    for i in range(n):
        si, thi = sigma[i], theta[i]
        Si, nei, nqi, mui, newi = S[i], ne[i], nq[i], mu[i], new[i]
        if dynamic:
            for b in range(c):
                v = (~Si[b]) & ((nei[b] - si * nqi[b]) * thi > mui[b])
                newi[b] = v
                col[b] |= v
                nnew += v
        else:
            for b in range(c):
                v = (~Si[b]) & (nei[b] >= si * nqi[b])
                newi[b] = v
                col[b] |= v
                nnew += v
    return nnew


def _v_further(csr, k, n, c, rule, dec, S, new, col):
    """Further rounds, column by column, where some vehicle went on."""
    ptr, ind, val = csr
    sigma, dynamic, theta = rule
    Dp, Dv, Ep, Ev, HXp, HXv, nq, ne, mu = dec
    for b in range(c):
        if not col[b]:
            continue
        Dpb, Dvb, Epb, Evb = Dp[:, b], Dv[:, b], Ep[:, b], Ev[:, b]  # column views, once
        HXpb, HXvb, nqb = HXp[:, b], HXv[:, b], nq[:, b]
        while col[b]:
            for i in range(n):
                if new[i, b]:
                    S[i, b] = True
                    Ep[i, b] = 0.0
                    Ev[i, b] = 0.0
                    ne[i, b] = 0.0
            _norms(ptr, ind, val, k, n, Dpb, Dvb, Epb, Evb, HXpb, HXvb, nqb)
            col[b] = False
            for i in range(n):
                on = _viol(ne[i, b], nq[i, b], sigma[i], dynamic, theta[i], mu[i, b])
                v = (not S[i, b]) and on
                new[i, b] = v
                col[b] |= v


def _v_decide(csr, k, n, c, full, rule, dec, S, new, col):
    """Broadcast set ``S`` of this step on a chunk (every vehicle when ``full``; ``ne = ‖e‖²``
    is from the end of the previous step), ``dec = (Dp, Dv, Ep, Ev, HXp, HXv, nq, ne, mu)``."""
    if full:
        Dp, Dv, Ep, Ev, HXp, HXv, nq, ne, _mu = dec
        Ep[:, :] = 0.0
        Ev[:, :] = 0.0
        ne[:, :] = 0.0
        S[:, :] = True
        _norms_all(csr[0], csr[1], csr[2], k, n, c, Dp, Dv, Ep, Ev, HXp, HXv, nq)
    elif _v_first(csr, k, n, c, rule, dec, S) > 0:
        if _v_second(csr, k, n, c, rule, dec, S, new, col) > 0:
            _v_further(csr, k, n, c, rule, dec, S, new, col)


def _v_mu(n, c, sigma, rho, vartheta, nq, ne, mu):
    """:func:`_s_mu` on a chunk."""
    for i in range(n):
        si, vi, ri = sigma[i], vartheta[i], 1.0 - rho[i]
        mui, nqi, nei = mu[i], nq[i], ne[i]
        for b in range(c):
            tmp = si * nqi[b]
            tmp = tmp - nei[b]
            tmp = tmp * vi
            mui[b] = mui[b] * ri + tmp


def _v_inputs(n, c, gains, held, tgs, mt, stp, HXp, HXv, U, S, aff, latched):
    """:func:`_s_inputs` on a chunk (``tgs``: targets, or none without attack; ``mt``, ``stp``:
    this step's attack mask and stops of the chunk, ``stp`` empty without stops), branch-free
    over the columns."""
    kp, kv, kvg = gains
    for i in range(n):
        Ui, HXpi, HXvi, affi, Si = U[i], HXp[i], HXv[i], aff[i], S[i]
        tg = tgs[i]
        if not tg and not held:
            for b in range(c):
                Ui[b] = -(HXpi[b] * kp + HXvi[b] * kv)
                affi[b] = False
        elif not held:
            for b in range(c):
                g = kvg if mt[b] else kv
                Ui[b] = -(HXpi[b] * kp + HXvi[b] * g)
                affi[b] = mt[b]
        else:
            for b in range(c):
                att = tg and mt[b]
                g = kvg if att else kv
                u = -(HXpi[b] * kp + HXvi[b] * g)
                s_ = Si[b]
                Ui[b] = u if s_ else Ui[b]
                affi[b] = att if s_ else affi[b]
            Li = latched[i]
            for b in range(stp.shape[0]):
                Li[b] = stp[b] if Si[b] else Li[b]


def _v_tally(t, lo, n, c, has_stops, S, aff, latched, lg, anyc, counts):
    """``Δ*`` so far (``lg``), broadcast counts (from ``t = 1``, into ``counts[:, lo:lo+c]``),
    any affected vehicle (``anyc``)."""
    if has_stops:
        for i in range(n):
            affi, Li = aff[i], latched[i]
            for b in range(c):
                o = t + 1 - Li[b]
                if affi[b] and o > lg[b]:
                    lg[b] = o
    anyc[:] = False
    for i in range(n):
        affi, Si, ci = aff[i], S[i], counts[i, lo : lo + c]  # a contiguous row: vectorises
        for b in range(c):
            anyc[b] |= affi[b]
        if t > 0:
            for b in range(c):
                ci[b] += Si[b]


def _v_propagate(n, c, T, tv0, predictor, Dp, Dv, Ep, Ev, U, ne, Et):
    """:func:`_s_propagate` on a chunk, then ``ne = ‖e‖²`` and ``Et = max |δ_v|`` of the next step."""
    for b in range(c):
        Et[b] = 0.0
    for i in range(n):
        Epi, Evi, Dpi, Dvi, Ui, nei = Ep[i], Ev[i], Dp[i], Dv[i], U[i], ne[i]
        if predictor:
            for b in range(c):
                Epi[b] = Epi[b] + Evi[b] * T
        else:
            for b in range(c):
                a = Epi[b] - Dvi[b] * T
                Epi[b] = a - tv0[b]
        for b in range(c):
            Dpi[b] = Dpi[b] + Dvi[b] * T
            tmp = Ui[b] * T
            ev = Evi[b] - tmp
            dv = Dvi[b] + tmp
            Evi[b] = ev
            Dvi[b] = dv
            ep = Epi[b]
            a = ep * ep
            d = ev * ev
            nei[b] = a + d
            a = abs(dv)
            e = Et[b]
            Et[b] = a if (a > e) | (a != a) else e


def _v_chunk(
    lo, hi, csr, idx, forced, periodic, dynamic, predictor, held, gains, T, sigma, rho,
    vartheta, theta, mu0, Dp0, Dv0, tv0, maskT, targets, stopsT, has_att, has_stops,
    E, aff_any, counts, lag, final,
):  # fmt: skip
    """Scenarios ``lo:hi`` of :func:`_run_vec`."""
    n, c, steps = Dp0.shape[0], hi - lo, idx.shape[0]
    Dp, Dv, Ep, Ev = np.empty((n, c)), np.empty((n, c)), np.zeros((n, c)), np.zeros((n, c))
    U, HXp, HXv = np.zeros((n, c)), np.empty((n, c)), np.empty((n, c))
    nq, ne, mu = np.empty((n, c)), np.zeros((n, c)), np.empty((n, c))
    dec = (Dp, Dv, Ep, Ev, HXp, HXv, nq, ne, mu)
    S, new = np.empty((n, c), dtype=np.bool_), np.empty((n, c), dtype=np.bool_)
    aff, latched = np.zeros((n, c), dtype=np.bool_), np.zeros((n, c), dtype=np.int64)
    lg = np.zeros(c, dtype=np.int64)
    col, anyc = np.empty(c, dtype=np.bool_), np.empty(c, dtype=np.bool_)
    tgs, rule = targets & has_att, (sigma, dynamic, theta)
    for i in range(n):
        for b in range(c):
            Dp[i, b] = Dp0[i, lo + b]
            Dv[i, b] = Dv0[i, lo + b]
            mu[i, b] = mu0[i]
    for b in range(c):
        E[0, lo + b] = _maxabs(Dv[:, b], n)
    for t in range(steps):
        _v_decide(csr, idx[t], n, c, forced[t] or periodic, rule, dec, S, new, col)
        if dynamic:
            _v_mu(n, c, sigma, rho, vartheta, nq, ne, mu)
        mt = maskT[t, lo:hi] if has_att else maskT[0, 0:0]
        stp = stopsT[t, lo:hi] if has_stops else stopsT[0, 0:0]
        _v_inputs(n, c, gains, held, tgs, mt, stp, HXp, HXv, U, S, aff, latched)
        _v_tally(t, lo, n, c, has_stops, S, aff, latched, lg, anyc, counts)
        aff_any[t, lo:hi] = anyc
        _v_propagate(n, c, T, tv0[lo:hi], predictor, Dp, Dv, Ep, Ev, U, ne, E[t + 1, lo:hi])
    for b in range(c):
        m = E[steps, lo + b]
        f = _maxabs(Dp[:, b], n)
        final[lo + b] = max(f, m) if f == f and m == m else np.nan
        lag[lo + b] = lg[b]


def _run_vec(
    ptr, ind, val, idx, forced, periodic, dynamic, predictor, held,
    kp, kv, kvg, T, sigma, rho, vartheta, theta, mu0,
    Dp0, Dv0, tv0, maskT, targets, stopsT, has_att, has_stops, chunk,
    E, aff_any, counts, lag, final, first=0, last=-1,
):  # fmt: skip
    """All scenarios of a batch — or only its chunks ``first ≤ k < last`` (``last = −1``: to
    the end) — vectorised over chunks of ``chunk`` scenarios (arrays ``(N, chunk)``, the
    layout of the numpy path): ``Dp0, Dv0 (N, B)``, ``maskT, stopsT (steps, B)``; outputs
    ``E (steps+1, B)``, ``aff_any (steps, B)``, ``counts (N, B)``. Branches on the run's
    options are hoisted out of the loops over scenarios, so that those loops are branch-free
    (selects) and vectorise. Chunk ``k`` is scenarios ``k·chunk …`` whatever the range, and
    chunks are independent and write disjoint columns, so any split of the chunks among
    threads gives the same bits; compiled ``nogil`` (:func:`._kernel.run_batch` runs ranges
    of chunks on threads)."""
    nb = Dp0.shape[1]
    nchunks = (nb + chunk - 1) // chunk
    stop = nchunks if last < 0 else min(last, nchunks)
    for k in range(first, stop):
        lo = k * chunk
        _v_chunk(
            lo, min(nb, lo + chunk), (ptr, ind, val), idx, forced, periodic, dynamic, predictor,
            held, (kp, kv, kvg), T, sigma, rho, vartheta, theta, mu0, Dp0, Dv0, tv0, maskT,
            targets, stopsT, has_att, has_stops, E, aff_any, counts, lag, final,
        )  # fmt: skip


if njit is not None:  # compiled in place: the kernels call the compiled helpers by name
    for _f in (_norms, _viol, _maxabs, _run, _norms_all, _v_first, _v_second, _v_further,
               _v_decide, _v_mu, _v_inputs, _v_tally, _v_propagate, _v_chunk):  # fmt: skip
        globals()[_f.__name__] = njit(cache=True)(_f)
    # the batch driver releases the GIL: ranges of chunks run on threads, in parallel
    _run_vec = njit(cache=True, nogil=True)(_run_vec)
    # the phases of one scenario's step are short (N vehicles): inlined in numba's IR, so that
    # no call boundary (and no reference counting of its array arguments) is paid per step
    for _f in (_s_decide, _s_mu, _s_inputs, _s_tally, _s_propagate, _s_record):
        globals()[_f.__name__] = njit(cache=True, inline="always")(_f)
