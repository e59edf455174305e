r"""Closed form of the per-mode threshold (KYP lemma): ``σ*(λ) = 1/‖G_λ(c·)‖²_∞``.

Search values only (the frequency grid gives a lower estimate of the H∞ norm); certificates
are decided by the LMI blocks of :mod:`.blocks`. Conventions: :mod:`platoon_design.triggering.modal`.
"""

from __future__ import annotations

import math

import numpy as np

from ..._checks import check_real
from ...model import PlatoonModel
from ...topology import Topology
from ._inputs import _gain, _lams, _model, _symmetric_modes
from ._nstate import _rho_n, _smax_n

__all__ = ["modal_sigma", "mode_decay_limit", "mode_sigma_limit"]

#: Frequencies of the dense grid of the H∞ evaluation (refined around the peak).
_GRID = 1024


def _smax(model, K, lam, z) -> np.ndarray:
    """Largest singular value of ``G_λ(z)`` for arrays ``lam`` (n, 1) and ``z`` (n, w)."""
    if K.shape[1] != 2:  # the lag model, a general (A, B): n×n blocks
        return _smax_n(model, K, lam, z)
    A, B = model.A, model.B
    BK = B @ K  # 2×2, first row zero
    # (zI − A_λ)⁻¹ with A_λ = A − λBK, closed-form 2×2 inverse
    a = z - (A[0, 0] - lam * BK[0, 0])
    b = -(A[0, 1] - lam * BK[0, 1])
    c = -(A[1, 0] - lam * BK[1, 0])
    d = z - (A[1, 1] - lam * BK[1, 1])
    det = a * d - b * c
    # X = (zI − A_λ)⁻¹ λBK; G = λ(I − X)
    i00, i01, i10, i11 = d / det, -b / det, -c / det, a / det
    x00 = lam * (i00 * BK[0, 0] + i01 * BK[1, 0])
    x01 = lam * (i00 * BK[0, 1] + i01 * BK[1, 1])
    x10 = lam * (i10 * BK[0, 0] + i11 * BK[1, 0])
    x11 = lam * (i10 * BK[0, 1] + i11 * BK[1, 1])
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
    lam = lam[:, None]
    c = np.broadcast_to(np.asarray(c, dtype=float), (lam.shape[0],))[:, None]
    w = np.linspace(0.0, math.pi, _GRID)[None, :]
    s = _smax(model, K, lam, c * np.exp(1j * w))
    k = np.argmax(s, axis=1)
    best = s[np.arange(s.shape[0]), k]
    # golden-section refinement in the bracket around the grid maximum (vectorised)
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
    rho = _rho(model, K, lam)
    out = np.full(lam.shape, -math.inf)
    ok = rho < 1.0
    if sigma == 0:
        out[ok] = 1.0 - rho[ok] ** 2
        return out
    ok &= sigma * _hinf(model, K, lam, np.ones_like(lam)) ** 2 < 1.0
    if not ok.any():
        return out
    lo = rho[ok] * (1 + 1e-12)  # c just above ρ: infeasible (G blows up at the pole)
    hi = np.ones(ok.sum())  # feasible
    lk = lam[ok]
    for _ in range(34):
        mid = 0.5 * (lo + hi)
        feas = sigma * _hinf(model, K, lk, mid) ** 2 < 1.0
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
