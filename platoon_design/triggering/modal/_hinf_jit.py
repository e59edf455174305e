r"""The compiled ``s_max(G_λ(z))`` of the 2×2 blocks (numba; issue 22.3): :func:`smax2`.

:func:`~platoon_design.triggering.modal.frequency._smax2` evaluates the largest singular value
of ``G_λ(z) = λ(I − (zI − A_λ)⁻¹λBK)`` on a frequency grid with some forty numpy passes over
``(rows, frequencies)`` temporaries; this kernel makes one pass, point by point, with **the
arithmetic numpy uses** on this machine, so the two agree bit for bit
(``tests/codesign/test_frequency_fast.py`` compares them on random data):

* complex products as numpy's fused (FMA) loops: ``re = fma(a_r, b_r, −a_i b_i)``,
  ``im = fma(a_r, b_i, a_i b_r)``;
* complex quotients as numpy's Smith division with the reciprocal scale
  ``scl = 1/(b_r + b_i·rat)``;
* ``|x + iy|`` as numpy's ``M·sqrt(fma(r, r, 1))`` with ``M = max(|x|, |y|)``,
  ``r = min/M``;
* a product of a complex and a real number (numpy promotes the real one) as the real scaling
  it equals.

Where numpy's loops do not fuse (a CPU without FMA) the agreement is to rounding, not bits;
the kernel is switched off with :data:`ENABLED` (``False``: numpy everywhere). Every ``njit``
function lives in this file (numba's on-disk cache checks only the loaded function's file).
"""

from __future__ import annotations

import math

import numpy as np

__all__: list[str] = []

#: Use the compiled kernel when numba is installed (``False``: the numpy route).
ENABLED = True

try:  # numba is optional (extra "fast")
    from numba import njit, types
    from numba.extending import intrinsic
except ImportError:  # pragma: no cover - exercised through ENABLED in the tests
    njit = None

AVAILABLE = njit is not None

if AVAILABLE:

    @intrinsic
    def _fma(typingctx, a, b, c):
        """``a·b + c`` with one rounding (LLVM's ``fma``)."""
        sig = types.float64(types.float64, types.float64, types.float64)

        def codegen(context, builder, signature, args):
            return builder.fma(*args)

        return sig, codegen

    @njit(cache=True, inline="always")
    def _cabs(x, y):
        """numpy's ``abs`` of ``x + iy``."""
        X, Y = abs(x), abs(y)
        M, m = (X, Y) if X >= Y else (Y, X)
        if M == 0.0:
            return 0.0
        r = m / M
        return M * math.sqrt(_fma(r, r, 1.0))

    @njit(cache=True, inline="always")
    def _cdiv(ar, ai, br, bi):
        """numpy's ``(ar + i·ai) / (br + i·bi)``."""
        if abs(br) >= abs(bi):
            if br == 0.0 and bi == 0.0:
                return ar / abs(br), ai / abs(br)
            rat = bi / br
            scl = 1.0 / (br + bi * rat)
            return (ar + ai * rat) * scl, (ai - ar * rat) * scl
        rat = br / bi
        scl = 1.0 / (bi + br * rat)
        return (ar * rat + ai) * scl, (ai * rat - ar) * scl

    @njit(cache=True)
    def _point(zr, zi, lr, B00, B01, B10, B11, t0, bb, cc, t3):
        """``s_max(G_λ(z))`` at one ``z`` (the expression of :func:`..frequency._smax2`,
        operation by operation; ``t0, bb, cc, t3`` the entries of ``zI − A_λ`` without z)."""
        ar, ai = zr - t0, zi  # a = z − (A00 − λ b00); b, c real
        dr, di = zr - t3, zi
        detr = _fma(ar, dr, -(ai * di)) - bb * cc
        deti = _fma(ar, di, ai * dr)
        i00r, i00i = _cdiv(dr, di, detr, deti)
        i01r, i01i = _cdiv(-bb, 0.0, detr, deti)
        i10r, i10i = _cdiv(-cc, 0.0, detr, deti)
        i11r, i11i = _cdiv(ar, ai, detr, deti)
        x00r, x00i = lr * (i00r * B00 + i01r * B10), lr * (i00i * B00 + i01i * B10)
        x01r, x01i = lr * (i00r * B01 + i01r * B11), lr * (i00i * B01 + i01i * B11)
        x10r, x10i = lr * (i10r * B00 + i11r * B10), lr * (i10i * B00 + i11i * B10)
        x11r, x11i = lr * (i10r * B01 + i11r * B11), lr * (i10i * B01 + i11i * B11)
        g00r, g00i = lr * (1.0 - x00r), lr * (-x00i)
        g01r, g01i = -lr * x01r, -lr * x01i
        g10r, g10i = -lr * x10r, -lr * x10i
        g11r, g11i = lr * (1.0 - x11r), lr * (-x11i)
        h = _cabs(g00r, g00i)
        fro = h * h
        h = _cabs(g01r, g01i)
        fro = fro + h * h
        h = _cabs(g10r, g10i)
        fro = fro + h * h
        h = _cabs(g11r, g11i)
        fro = fro + h * h
        pr = _fma(g00r, g11r, -(g00i * g11i))
        pi = _fma(g00r, g11i, g00i * g11r)
        qr = _fma(g01r, g10r, -(g01i * g10i))
        qi = _fma(g01r, g10i, g01i * g10r)
        h = _cabs(pr - qr, pi - qi)
        dg = h * h
        v = fro * fro - 4.0 * dg
        return math.sqrt(0.5 * (fro + math.sqrt(max(v, 0.0))))

    @njit(cache=True)
    def _smax2_rows(A00, A01, A10, A11, b00, b01, b10, b11, lam, z, out):
        """``out[r, k] = s_max(G_{λ_r}(z[r, k]))``, row ``r`` with ``BK`` entries ``b··[r]``."""
        m, w = z.shape
        for r in range(m):
            lr = lam[r]
            B00, B01, B10, B11 = b00[r], b01[r], b10[r], b11[r]
            t0, bb = A00 - lr * B00, -(A01 - lr * B01)
            cc, t3 = -(A10 - lr * B10), A11 - lr * B11
            for k in range(w):
                out[r, k] = _point(
                    z[r, k].real, z[r, k].imag, lr, B00, B01, B10, B11, t0, bb, cc, t3
                )

    @njit(cache=True, inline="always")
    def _clip(x, hi):
        return min(max(x, 0.0), hi)

    @njit(cache=True)
    def _hinf2_rows(A00, A01, A10, A11, b00, b01, b10, b11, lam, c, w, eg, t, rounds, out):
        """:func:`..frequency._hinf_of` of :func:`..frequency._smax2` per row: the grid
        ``w`` (``eg = exp(iw)``), then ``rounds`` local grids ``lo + (hi − lo)·t`` around the
        maximum, numpy's operations in numpy's order (a NaN anywhere gives NaN, as numpy's
        ``argmax``/``maximum`` do)."""
        m, G, R = lam.size, w.size, t.size
        h = math.pi / (G - 1)
        for r in range(m):
            lr, cr = lam[r], c[r]
            B00, B01, B10, B11 = b00[r], b01[r], b10[r], b11[r]
            t0, bb = A00 - lr * B00, -(A01 - lr * B01)
            cc, t3 = -(A10 - lr * B10), A11 - lr * B11
            best, k, nan = -math.inf, 0, False
            for g in range(G):
                v = _point(cr * eg[g].real, cr * eg[g].imag, lr, B00, B01, B10, B11, t0, bb, cc, t3)
                if v != v:
                    nan = True
                    break
                if g == 0 or v > best:
                    best, k = v, g
            if nan:
                out[r] = math.nan
                continue
            lo, hi = _clip(w[k] - h, math.pi), _clip(w[k] + h, math.pi)
            for _ in range(rounds):
                bq, xk = -math.inf, 0.0
                for q in range(R):
                    x = lo + (hi - lo) * t[q]
                    v = _point(
                        cr * math.cos(x), cr * math.sin(x), lr, B00, B01, B10, B11,
                        t0, bb, cc, t3,
                    )  # fmt: skip
                    if v != v:
                        nan = True
                        break
                    if q == 0 or v > bq:
                        bq, xk = v, x
                if nan:
                    break
                best = max(best, bq)
                step = (hi - lo) / (R - 1)
                lo, hi = _clip(xk - step, math.pi), _clip(xk + step, math.pi)
            out[r] = math.nan if nan else best


def enabled() -> bool:
    """True when the compiled kernel is installed and switched on."""
    return AVAILABLE and ENABLED


def smax2(A, bk, lam, z) -> np.ndarray:
    """:func:`..frequency._smax2` through the kernel: ``bk`` four scalars or ``(m, 1)``
    arrays, ``lam`` ``(m, 1)``, ``z`` ``(m, w)`` complex."""
    z = np.ascontiguousarray(z, dtype=complex)
    m = z.shape[0]

    def row(x):
        a = np.asarray(x, dtype=float)
        if a.size == m:  # one entry per row: a view
            return a.reshape(m)
        return np.full(m, a.reshape(-1)[0])  # one scalar for every row

    out = np.empty(z.shape)
    A = np.asarray(A, dtype=float)
    _smax2_rows(
        float(A[0, 0]), float(A[0, 1]), float(A[1, 0]), float(A[1, 1]),
        *(row(x) for x in bk), row(lam), z, out,
    )  # fmt: skip
    return out


def hinf2(A, bk, lam, c, grid: int, refine_points: int, refine_rounds: int) -> np.ndarray:
    """:func:`..frequency._hinf_of` of :func:`..frequency._smax2` through the kernel: ``bk``
    four scalars or ``(m, 1)`` arrays, ``lam`` ``(m, 1)`` or ``(m,)``, ``c`` a scalar or one per
    row; the grid of ``grid`` points and the local refinement (the same bits as numpy)."""
    lam = np.asarray(lam, dtype=float).reshape(-1)
    m = lam.size

    def row(x):
        a = np.asarray(x, dtype=float)
        if a.size == m:
            return np.ascontiguousarray(a.reshape(m))
        return np.full(m, a.reshape(-1)[0])

    w = np.linspace(0.0, math.pi, grid)
    eg = np.exp(1j * w)
    t = np.linspace(0.0, 1.0, refine_points)
    out = np.empty(m)
    A = np.asarray(A, dtype=float)
    _hinf2_rows(
        float(A[0, 0]), float(A[0, 1]), float(A[1, 0]), float(A[1, 1]),
        *(row(x) for x in bk), np.ascontiguousarray(lam), row(c), w, eg, t,
        int(refine_rounds), out,
    )  # fmt: skip
    return out
