r"""The compiled code of :mod:`._kernel` (numba): :func:`_run` (one scenario at a time) and
:func:`_run_vec` (a batch in chunks of scenarios), each a short driver over phase helpers in
the order of :class:`._stepper._Stepper` (decision, ``μ``, inputs and tallies, propagation;
the batch ends its step in one helper).
See :mod:`._kernel` for what is compiled, when it is used and how it agrees with numpy.

Every ``njit`` function lives in this one file, on purpose: numba's on-disk cache
(``cache=True``) checks only the source file of the function it loaded (its modification time
and size), not the files of the functions it calls, so a helper imported from another file
could change without invalidating the compiled kernels that inlined it. With all compiled
code here, any edit of a helper invalidates both kernels. Compiling without the cache is no
option: every process would compile both kernels again at its first call (seconds each).

The kernels share :func:`_norms` (CSR row products: one scenario's decision rounds, and the
batch's further rounds on one column of a chunk), the rule :func:`_viol` and :func:`_maxabs`.
The batch's step (issue 23) does the same floating-point operations as :func:`_run`, in the
same order, with less memory traffic: ``x̂ − x̄ = δ + e`` is kept from the end of the previous
step (``Xp, Xv``: the sum ``δ_j + e_j`` once per vehicle, not once per nonzero); the second
round's ``x̂`` is ``δ`` where the first round broadcast (``δ + 0`` in the sums, the same bits),
so ``e`` is zeroed only when it is propagated; the second round is fused with the inputs; the
rows of ``H`` are padded to three terms per pass (:func:`._kernel.ell_stack`). State arrays are
those of :class:`._stepper._Stepper` (``(N,)`` for one scenario, ``(N, c)`` or ``(N + 1, c)``
for a chunk); tuples: ``csr = (ptr, ind, val)``, ``ell = (eptr, eind, eval_)``,
``rule = (sigma, dynamic, theta)``, ``gains = (kp, kv, kvg)``.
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
# A chunk's state: arrays (N + 1, c) for δ and x̂ (row N stays 0: the padding terms of the
# rows of H read it), (N, c) for the rest. A padded row (``ell``, :func:`._kernel.ell_stack`)
# is the CSR row in the same order, then terms 0·0 up to a multiple of three: adding +0.0 to
# a partial sum that started from +0.0 gives the same bits. Each loop over the columns stores
# into at most three arrays: the compiler checks every stored array against every other one
# the loop touches before it vectorises, and gives up beyond a few dozen checks.
def _v_sum(ell, k, i, c, Xp, Xv, zc, sp, sv):
    """``(sp, sv) = (H_k X)_i`` on the ``c`` columns (:func:`_norms`' sums, bit for bit),
    three terms per pass."""
    eptr, eind, eval_ = ell
    for q in range(eptr[k, i], eptr[k, i + 1], 3):
        j0, j1, j2 = eind[q], eind[q + 1], eind[q + 2]
        h0, h1, h2 = eval_[q], eval_[q + 1], eval_[q + 2]
        ap = zc if q == eptr[k, i] else sp
        av = zc if q == eptr[k, i] else sv
        for b in range(c):
            s = ap[b] + h0 * Xp[j0, b]
            s = s + h1 * Xp[j1, b]
            sp[b] = s + h2 * Xp[j2, b]
        for b in range(c):
            w = av[b] + h0 * Xv[j0, b]
            w = w + h1 * Xv[j1, b]
            sv[b] = w + h2 * Xv[j2, b]


def _v_round1(ell, k, n, c, rule, Dp, Dv, Xp, Xv, X2p, X2v, ne, mu, zc, sp, sv, S):
    """First decision round on every column from ``x̂ = δ + e`` (``Xp, Xv``): ``S`` = the rule
    violated, and the second round's ``x̂`` (``X2 = δ`` where ``S``, else ``δ + e``)."""
    sigma, dynamic, theta = rule
    for i in range(n):
        _v_sum(ell, k, i, c, Xp, Xv, zc, sp, sv)
        si, thi = sigma[i], theta[i]
        if dynamic:
            for b in range(c):
                a = sp[b] * sp[b]
                d = sv[b] * sv[b]
                S[i, b] = (ne[i, b] - si * (a + d)) * thi > mu[i, b]
        else:
            for b in range(c):
                a = sp[b] * sp[b]
                d = sv[b] * sv[b]
                S[i, b] = ne[i, b] >= si * (a + d)
        for b in range(c):
            v, dp, xp, dv, xv = S[i, b], Dp[i, b], Xp[i, b], Dv[i, b], Xv[i, b]
            X2p[i, b] = dp if v else xp
            X2v[i, b] = dv if v else xv


def _v_round2(ell, k, n, c, full, rule, gains, held, tgs, mt, Yp, Yv, ne, nq, mu, zc, sp, sv,
              S, new, col, U):  # fmt: skip
    """The second round on every column (the only one when ``full``: every vehicle, from
    ``Yp, Yv = δ``), fused with the inputs: ``q̂`` from ``Yp, Yv`` (``X2``), ``‖q̂‖²`` into
    ``nq``, ``U`` (held: only where ``S``), the new violators ``new`` and their columns
    ``col``; returns their number. A column without broadcaster gets the first round's sums."""
    sigma, dynamic, theta = rule
    kp, kv, kvg = gains
    col[:] = False
    nnew = 0
    for i in range(n):
        _v_sum(ell, k, i, c, Yp, Yv, zc, sp, sv)
        tg = tgs[i]
        for b in range(c):
            g = kvg if tg & mt[b] else kv
            u = -(sp[b] * kp + sv[b] * g)
            uo = U[i, b]
            U[i, b] = uo if held & ~S[i, b] else u
        si, thi = sigma[i], theta[i]
        if dynamic or full:
            for b in range(c):
                a = sp[b] * sp[b]
                d = sv[b] * sv[b]
                nq[i, b] = a + d
        if full:
            continue
        if dynamic:
            for b in range(c):
                v = (~S[i, b]) & ((ne[i, b] - si * nq[i, b]) * thi > mu[i, b])
                new[i, b] = v
                col[b] |= v
                nnew += v
        else:
            for b in range(c):
                a = sp[b] * sp[b]
                d = sv[b] * sv[b]
                v = (~S[i, b]) & (ne[i, b] >= si * (a + d))
                new[i, b] = v
                col[b] |= v
                nnew += v
    return nnew


def _v_further(csr, k, n, c, rule, gains, held, tgs, mt, Dp, Dv, Ep, Ev, ne, nq, mu, HXp, HXv,
               S, new, col, U):  # fmt: skip
    """Further rounds, column by column where some vehicle went on (the sums of :func:`_norms`
    on ``δ + e`` with ``e = 0`` where ``S``), then that column's ``U`` again."""
    ptr, ind, val = csr
    sigma, dynamic, theta = rule
    kp, kv, kvg = gains
    for b in range(c):
        if not col[b]:
            continue
        for i in range(n):
            if S[i, b]:
                Ep[i, b] = 0.0
                Ev[i, b] = 0.0
                ne[i, b] = 0.0
        while col[b]:
            for i in range(n):
                if new[i, b]:
                    S[i, b] = True
                    Ep[i, b] = 0.0
                    Ev[i, b] = 0.0
                    ne[i, b] = 0.0
            for i in range(n):
                sp = 0.0
                sv = 0.0
                for q in range(ptr[k, i], ptr[k, i + 1]):
                    j = ind[q]
                    h = val[q]
                    sp += h * (Dp[j, b] + Ep[j, b])
                    sv += h * (Dv[j, b] + Ev[j, b])
                HXp[i, b] = sp
                HXv[i, b] = sv
                a = sp * sp
                d = sv * sv
                nq[i, b] = a + d
            col[b] = False
            for i in range(n):
                on = _viol(ne[i, b], nq[i, b], sigma[i], dynamic, theta[i], mu[i, b])
                v = (not S[i, b]) and on
                new[i, b] = v
                col[b] |= v
        for i in range(n):
            g = kvg if tgs[i] and mt[b] else kv
            u = -(HXp[i, b] * kp + HXv[i, b] * g)
            if not held or S[i, b]:
                U[i, b] = u


def _v_step_end(t, lo, n, c, T, tv0, predictor, dyn, Dp, Dv, Ep, Ev, Xp, Xv, ne, nq, mu, U, S,
                Et, counts):  # fmt: skip
    """After the decision: ``μ`` (``dyn = (sigma, rho, vartheta)``, empty when static),
    ``e = 0`` where ``S`` and one step of ``δ`` and ``e`` (:func:`_s_propagate`), then ``‖e‖²``,
    ``x̂ = δ + e`` and ``Et = max |δ_v|`` of the next step, and the broadcast counts (from
    ``t = 1``, into ``counts[:, lo:lo+c]``)."""
    inc = 1 if t > 0 else 0
    for b in range(c):
        Et[b] = 0.0
    for i in range(n):
        if dyn[0].shape[0] > 0:
            si, vi, ri = dyn[0][i], dyn[2][i], 1.0 - dyn[1][i]
            for b in range(c):
                tmp = si * nq[i, b]
                tmp = tmp - (0.0 if S[i, b] else ne[i, b])
                tmp = tmp * vi
                mu[i, b] = mu[i, b] * ri + tmp
        if predictor:
            for b in range(c):
                s_, ep0, ev0, u = S[i, b], Ep[i, b], Ev[i, b], U[i, b]
                ep = 0.0 if s_ else ep0
                ev = 0.0 if s_ else ev0
                Ep[i, b] = ep + ev * T
                Ev[i, b] = ev - u * T
        else:
            for b in range(c):
                s_, ep0, ev0, u, dv = S[i, b], Ep[i, b], Ev[i, b], U[i, b], Dv[i, b]
                ep = 0.0 if s_ else ep0
                ev = 0.0 if s_ else ev0
                ep = ep - dv * T
                Ep[i, b] = ep - tv0[b]
                Ev[i, b] = ev - u * T
        for b in range(c):
            dv, u = Dv[i, b], U[i, b]
            Dp[i, b] = Dp[i, b] + dv * T
            Dv[i, b] = dv + u * T
        for b in range(c):
            a = abs(Dv[i, b])
            e = Et[b]
            Et[b] = a if (a > e) | (a != a) else e
            counts[i, lo + b] += inc if S[i, b] else 0
        for b in range(c):
            ep, ev, dp, dv = Ep[i, b], Ev[i, b], Dp[i, b], Dv[i, b]
            a = ep * ep
            d = ev * ev
            ne[i, b] = a + d
            Xp[i, b] = dp + ep
            Xv[i, b] = dv + ev


def _v_affected(t, n, c, held, has_stops, tgs, mt, stp, S, aff, latched, lg, anyc):
    """The affected mask (held: set where ``S``), the latched attack stops and ``Δ*`` so far
    (``lg``), any affected vehicle (``anyc``)."""
    if not held:
        anyt = False
        for i in range(n):
            anyt = anyt or tgs[i]
        for b in range(c):
            anyc[b] = anyt & mt[b]
        return
    anyc[:] = False
    for i in range(n):
        tg = tgs[i]
        for b in range(c):
            aff[i, b] = (tg & mt[b]) if S[i, b] else aff[i, b]
            anyc[b] |= aff[i, b]
        if has_stops:
            for b in range(c):
                L = stp[b] if S[i, b] else latched[i, b]
                latched[i, b] = L
                o = t + 1 - L
                if aff[i, b] and o > lg[b]:
                    lg[b] = o


def _v_chunk(
    lo, hi, csr, ell, idx, forced, periodic, dynamic, predictor, held, gains, T, sigma, rho,
    vartheta, theta, mu0, Dp0, Dv0, tv0, maskT, targets, stopsT, has_att, has_stops,
    E, aff_any, counts, lag, final,
):  # fmt: skip
    """Scenarios ``lo:hi`` of :func:`_run_vec`: per step the two decision rounds (the second
    fused with the inputs), further rounds where needed, then one pass that ends the step."""
    n, c, steps = Dp0.shape[0], hi - lo, idx.shape[0]
    Dp, Dv, Xp, Xv = (
        np.zeros((n + 1, c)),
        np.zeros((n + 1, c)),
        np.zeros((n + 1, c)),
        np.zeros((n + 1, c)),
    )
    X2p, X2v = np.zeros((n + 1, c)), np.zeros((n + 1, c))
    Ep, Ev, U, HXp, HXv = (
        np.zeros((n, c)),
        np.zeros((n, c)),
        np.zeros((n, c)),
        np.empty((n, c)),
        np.empty((n, c)),
    )
    nq, ne, mu = np.empty((n, c)), np.zeros((n, c)), np.empty((n, c))
    zc, sp, sv = np.zeros(c), np.empty(c), np.empty(c)
    S, new = np.empty((n, c), dtype=np.bool_), np.empty((n, c), dtype=np.bool_)
    aff, latched = np.zeros((n, c), dtype=np.bool_), np.zeros((n, c), dtype=np.int64)
    lg = np.zeros(c, dtype=np.int64)
    col, anyc = np.empty(c, dtype=np.bool_), np.empty(c, dtype=np.bool_)
    nomask = np.zeros(c, dtype=np.bool_)
    tgs, rule = targets & has_att, (sigma, dynamic, theta)
    dyn = (sigma, rho, vartheta) if dynamic else (sigma[:0], rho[:0], vartheta[:0])
    for i in range(n):
        for b in range(c):
            Dp[i, b] = Dp0[i, lo + b]
            Dv[i, b] = Dv0[i, lo + b]
            Xp[i, b] = Dp[i, b] + Ep[i, b]
            Xv[i, b] = Dv[i, b] + Ev[i, b]
            mu[i, b] = mu0[i]
    for b in range(c):
        E[0, lo + b] = _maxabs(Dv[:, b], n)
    for t in range(steps):
        k, full = idx[t], forced[t] or periodic
        mt = maskT[t, lo:hi] if has_att else nomask
        if full:
            S[:, :] = True
        else:
            _v_round1(ell, k, n, c, rule, Dp, Dv, Xp, Xv, X2p, X2v, ne, mu, zc, sp, sv, S)
        Yp, Yv = (Dp, Dv) if full else (X2p, X2v)
        nnew = _v_round2(ell, k, n, c, full, rule, gains, held, tgs, mt, Yp, Yv, ne, nq, mu, zc,
                         sp, sv, S, new, col, U)  # fmt: skip
        if nnew > 0:
            _v_further(csr, k, n, c, rule, gains, held, tgs, mt, Dp, Dv, Ep, Ev, ne, nq, mu,
                       HXp, HXv, S, new, col, U)  # fmt: skip
        stp = stopsT[t, lo:hi] if has_stops else stopsT[0, 0:0]
        _v_affected(t, n, c, held, has_stops, tgs, mt, stp, S, aff, latched, lg, anyc)
        aff_any[t, lo:hi] = anyc
        _v_step_end(t, lo, n, c, T, tv0[lo:hi], predictor, dyn, Dp, Dv, Ep, Ev, Xp, Xv, ne, nq,
                    mu, U, S, E[t + 1, lo:hi], counts)  # fmt: skip
    for b in range(c):
        m = E[steps, lo + b]
        f = _maxabs(Dp[:, b], n)
        final[lo + b] = max(f, m) if f == f and m == m else np.nan
        lag[lo + b] = lg[b]


def _run_vec(
    ptr, ind, val, eptr, eind, eval_, idx, forced, periodic, dynamic, predictor, held,
    kp, kv, kvg, T, sigma, rho, vartheta, theta, mu0,
    Dp0, Dv0, tv0, maskT, targets, stopsT, has_att, has_stops, chunk,
    E, aff_any, counts, lag, final, first=0, last=-1,
):  # fmt: skip
    """All scenarios of a batch — or only its chunks ``first ≤ k < last`` (``last = −1``: to
    the end) — vectorised over chunks of ``chunk`` scenarios (arrays ``(N, chunk)``, the
    layout of the numpy path): ``Dp0, Dv0 (N, B)``, ``maskT, stopsT (steps, B)``; outputs
    ``E (steps+1, B)``, ``aff_any (steps, B)``, ``counts (N, B)``; ``H`` in CSR form
    ``(ptr, ind, val)`` and padded (``eptr, eind, eval_``, :func:`._kernel.ell_stack`).
    Branches on the run's options are hoisted out of the loops over scenarios, so that those
    loops are branch-free (selects) and vectorise. Chunk ``k`` is scenarios ``k·chunk …``
    whatever the range, and chunks are independent and write disjoint columns, so any split
    of the chunks among threads gives the same bits; compiled ``nogil``
    (:func:`._kernel.run_batch` runs ranges of chunks on threads)."""
    nb = Dp0.shape[1]
    nchunks = (nb + chunk - 1) // chunk
    stop = nchunks if last < 0 else min(last, nchunks)
    for k in range(first, stop):
        lo = k * chunk
        _v_chunk(
            lo, min(nb, lo + chunk), (ptr, ind, val), (eptr, eind, eval_), idx, forced,
            periodic, dynamic, predictor, held, (kp, kv, kvg), T, sigma, rho, vartheta, theta,
            mu0, Dp0, Dv0, tv0, maskT, targets, stopsT, has_att, has_stops, E, aff_any,
            counts, lag, final,
        )  # fmt: skip


if njit is not None:  # compiled in place: the kernels call the compiled helpers by name
    for _f in (_norms, _viol, _maxabs, _run, _v_further, _v_chunk):
        globals()[_f.__name__] = njit(cache=True)(_f)
    # the batch driver releases the GIL: ranges of chunks run on threads, in parallel
    _run_vec = njit(cache=True, nogil=True)(_run_vec)
    # the phases of a step are short: inlined in numba's IR, so that no call boundary (and no
    # reference counting of its array arguments) is paid per step
    for _f in (_s_decide, _s_mu, _s_inputs, _s_tally, _s_propagate, _s_record, _v_sum,
               _v_round1, _v_round2, _v_step_end, _v_affected):  # fmt: skip
        globals()[_f.__name__] = njit(cache=True, inline="always")(_f)
