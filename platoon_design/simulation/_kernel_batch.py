"""The batch kernel of :mod:`._kernel` (numba): :func:`_run_vec`, all scenarios of
:func:`simulate_batch` in chunks of ``CHUNK`` scenarios with arrays ``(N, CHUNK)``, and its
helpers. The operations and their order are those of :class:`.engine._Stepper`; see
:mod:`._kernel` for what is compiled, when it is used and how it agrees with numpy. The
helpers live in this file with the kernel so that numba's cache (keyed on this file) is
invalidated together with them.
"""

from __future__ import annotations

import numpy as np

try:  # numba is optional (extra "fast"); without it these stay plain Python, never called
    from numba import njit
except ImportError:  # pragma: no cover - exercised by the fallback test via ENABLED
    njit = None


def _norms_all(ptr, ind, val, k, n, c, Dp, Dv, Ep, Ev, HXp, HXv, nq):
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


def _norms_col(ptr, ind, val, k, n, b, Dp, Dv, Ep, Ev, HXp, HXv, nq):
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


def _viol(ne, nq, sigma, dynamic, theta, mu):
    tmp = sigma * nq
    if dynamic:
        return (ne - tmp) * theta > mu
    return ne >= tmp


def _run_vec(
    ptr, ind, val, idx, forced, periodic, dynamic, predictor, held,
    kp, kv, kvg, T, sigma, rho, vartheta, theta, mu0,
    Dp0, Dv0, tv0, maskT, targets, stopsT, has_att, has_stops, chunk,
    E, aff_any, counts, lag, final,
):  # fmt: skip
    """All scenarios of a batch, vectorised over chunks of ``chunk`` scenarios (arrays
    ``(N, chunk)``, the layout of the numpy path): ``Dp0, Dv0 (N, B)``, ``maskT, stopsT
    (steps, B)``; outputs ``E (steps+1, B)``, ``aff_any (steps, B)``, ``counts (N, B)``.
    Branches on the run's options are hoisted out of the loops over scenarios, so that
    those loops are branch-free (selects) and vectorise."""
    n, nb = Dp0.shape
    steps = idx.shape[0]
    for lo in range(0, nb, chunk):
        hi = min(nb, lo + chunk)
        c = hi - lo
        Dp = np.empty((n, c))
        Dv = np.empty((n, c))
        Ep = np.zeros((n, c))
        Ev = np.zeros((n, c))
        U = np.zeros((n, c))
        HXp = np.empty((n, c))
        HXv = np.empty((n, c))
        nq = np.empty((n, c))
        ne = np.empty((n, c))
        mu = np.empty((n, c))
        S = np.empty((n, c), dtype=np.bool_)
        new = np.empty((n, c), dtype=np.bool_)
        aff = np.zeros((n, c), dtype=np.bool_)
        latched = np.zeros((n, c), dtype=np.int64)
        lg = np.zeros(c, dtype=np.int64)
        col = np.empty(c, dtype=np.bool_)
        anyc = np.empty(c, dtype=np.bool_)
        for i in range(n):
            for b in range(c):
                Dp[i, b] = Dp0[i, lo + b]
                Dv[i, b] = Dv0[i, lo + b]
                mu[i, b] = mu0[i]
        Et = E[0, lo:hi]
        for b in range(c):
            Et[b] = 0.0
        for i in range(n):
            Dvi, nei = Dv[i], ne[i]
            for b in range(c):
                a = abs(Dvi[b])
                e = Et[b]
                Et[b] = a if (a > e) | (a != a) else e
                nei[b] = 0.0
        for t in range(steps):
            k = idx[t]
            # --- the consistent decision
            if forced[t] or periodic:
                Ep[:, :] = 0.0
                Ev[:, :] = 0.0
                ne[:, :] = 0.0
                S[:, :] = True
                _norms_all(ptr, ind, val, k, n, c, Dp, Dv, Ep, Ev, HXp, HXv, nq)
            else:  # ne = ‖e‖² was computed at the end of the previous step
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
                if nv:
                    # second round on every column (a column without broadcaster is unchanged)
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
                    # further rounds, column by column, where some vehicle went on
                    if nnew:
                        for b in range(c):
                            while col[b]:
                                for i in range(n):
                                    if new[i, b]:
                                        S[i, b] = True
                                        Ep[i, b] = 0.0
                                        Ev[i, b] = 0.0
                                        ne[i, b] = 0.0
                                _norms_col(ptr, ind, val, k, n, b, Dp, Dv, Ep, Ev, HXp, HXv, nq)
                                col[b] = False
                                for i in range(n):
                                    v = (not S[i, b]) and _viol(
                                        ne[i, b], nq[i, b], sigma[i], dynamic, theta[i], mu[i, b]
                                    )
                                    new[i, b] = v
                                    col[b] |= v
            # --- dynamic variable
            if dynamic:
                for i in range(n):
                    si, vi, ri = sigma[i], vartheta[i], 1.0 - rho[i]
                    mui, nqi, nei = mu[i], nq[i], ne[i]
                    for b in range(c):
                        tmp = si * nqi[b]
                        tmp = tmp - nei[b]
                        tmp = tmp * vi
                        mui[b] = mui[b] * ri + tmp
            # --- inputs, affected mask, Δ*
            mt = maskT[t, lo:hi] if has_att else maskT[0, 0:0]
            for i in range(n):
                Ui, HXpi, HXvi, affi, Si = U[i], HXp[i], HXv[i], aff[i], S[i]
                tg = has_att and targets[i]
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
                    if has_stops:
                        st_ = stopsT[t, lo:hi]
                        Li = latched[i]
                        for b in range(c):
                            Li[b] = st_[b] if Si[b] else Li[b]
            if has_stops:
                for i in range(n):
                    affi, Li = aff[i], latched[i]
                    for b in range(c):
                        o = t + 1 - Li[b]
                        if affi[b] and o > lg[b]:
                            lg[b] = o
            anyc[:] = False
            for i in range(n):
                affi, Si, ci = aff[i], S[i], counts[i, lo:hi]
                for b in range(c):
                    anyc[b] |= affi[b]
                if t > 0:
                    for b in range(c):
                        ci[b] += Si[b]
            aff_any[t, lo:hi] = anyc
            # --- propagate; then ‖e‖² and max |δ_v| of the next step
            Et = E[t + 1, lo:hi]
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
                        Epi[b] = a - tv0[lo + b]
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
        for b in range(c):
            f = 0.0
            m = E[steps, lo + b]
            for i in range(n):
                a = abs(Dp[i, b])
                if a > f or a != a:
                    f = a
            final[lo + b] = max(f, m) if f == f and m == m else np.nan
            lag[lo + b] = lg[b]


if njit is not None:
    _norms_all = njit(cache=True)(_norms_all)
    _norms_col = njit(cache=True)(_norms_col)
    _viol = njit(cache=True)(_viol)
    _run_vec = njit(cache=True)(_run_vec)
