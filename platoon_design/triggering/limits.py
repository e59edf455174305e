r"""Hard limits of one-step quadratic certificates: the discrete-time budget and spectral bounds.

* :func:`budget_bound`: the largest affected fraction ``r = τ₀ + Δ*f₀`` that per-step rates
  ``α`` (decay on safe steps) and ``γ`` (growth on attacked steps) of one Lyapunov function
  certify: if the affected steps are at most ``c + r·n`` of any ``n`` consecutive steps, then
  ``V(n) ≤ ((1+γ)/(1−α))^c · exp(−n[a − r(a + g)]) V(0)`` with ``a = ln(1/(1 − α))``,
  ``g = ln(1 + γ)``, so consensus holds when ``r < a/(a + g)``.
* :func:`spectral_limits`: what no one-step quadratic certificate can beat (``e = 0`` is always
  admissible): ``α ≤ 1 − ρ(nominal)²``, ``γ ≥ ρ(attacked)² − 1``. An oracle independent of
  the LMIs of :mod:`.sprocedure`.
"""

from __future__ import annotations

import math

import numpy as np

from .._checks import check_real, check_type
from ..attacks import GainAttack
from ..errors import NotSupportedError
from ..gains._closed_loop import _rho_blocks
from ..gains.synthesis import GainDesign, _rho_at

__all__ = ["budget_bound", "spectral_limits"]


def budget_bound(alpha: float, gamma: float | None) -> float:
    r"""Largest affected fraction ``r`` certified by per-step rates ``α``, ``γ``.

    ``r < a/(a + g)`` with ``a = ln(1/(1 − α))`` and ``g = ln(1 + γ)`` (module docstring);
    ``1`` when attacked steps do not increase ``V`` more than safe steps decrease it
    (``a + g ≤ 0``, or ``γ is None``), ``0`` when ``α ≤ 0``.

    Parameters
    ----------
    alpha : float
        Per-step decay on safe steps, ``α < 1``.
    gamma : float or None
        Per-step growth on attacked steps, ``γ > −1``.

    Returns
    -------
    float

    Examples
    --------
    >>> round(budget_bound(0.019955, 1.083167), 5)
    0.02673
    """
    alpha = check_real("alpha", alpha, high=1.0, high_open=True)
    if alpha <= 0:
        return 0.0
    a = -math.log1p(-alpha)
    if gamma is None:
        return 1.0
    gamma = check_real("gamma", gamma, low=-1.0, low_open=True)
    g = math.log1p(gamma)
    if a + g <= 0:
        return 1.0
    return min(1.0, a / (a + g))


def _attacked_gain(attack, K: np.ndarray) -> np.ndarray:
    """The attacked gain ``K_g`` of an ``m×n`` gain ``K`` for any vehicle model.

    The attack overwrites (``attacked_kv``) or offsets (``gain_offset``) the **velocity gain**
    ``K[0, 1]`` (state 1 is the velocity in every :class:`~platoon_design.PlatoonModel`), the
    paper's ``k_v`` of (20); every other entry (position gain ``K[0, 0]``, acceleration gain
    ``K[0, 2]`` of the lag model) keeps its nominal value. For the ``1×2`` gain of the double
    integrators this is :meth:`GainAttack.attacked_gain`. A model with several inputs is
    refused (:class:`~platoon_design.errors.NotSupportedError`): which row holds "the" ``k_v``
    is not defined there (as in :func:`~platoon_design.simulation.general.simulate_general`).
    """
    K = np.asarray(K, dtype=float)
    if K.ndim != 2 or K.shape[1] < 2:
        raise ValueError(
            f"K: a gain attack overwrites the velocity gain K[0, 1]; got a gain of shape {K.shape}"
        )
    if K.shape[0] != 1:
        raise NotSupportedError(
            f"attack: a GainAttack overwrites the velocity gain k_v of a single-input gain; this "
            f"model has {K.shape[0]} inputs (K is {K.shape[0]}x{K.shape[1]}), so which row holds "
            "k_v is not defined (attack=None certifies the decay)"
        )
    Kg = K.copy()
    Kg[0, 1] = attack.attacked_gain(K[:1, :2])[0, 1]
    return Kg


def spectral_limits(gain_design: GainDesign, attack: GainAttack | None = None) -> dict:
    """Hard limits every one-step quadratic certificate obeys (independent oracle).

    With ``e = 0`` (always admissible) ``V⁺ ≤ (1 − α)V`` forces ``ρ(F_δ)² ≤ 1 − α`` and
    ``V⁺ ≤ (1 + γ)V`` forces ``1 + γ ≥ ρ(F_δ,g)²``. Hence ``α ≤ 1 − ρ(nominal)²`` and
    ``γ ≥ ρ(attacked)² − 1``, and (monotonicity of ``a/(a + g)``) no certificate, even with
    separate Lyapunov functions for the two phases, certifies more than
    ``budget_bound(alpha_max, gamma_min)``.

    Parameters
    ----------
    gain_design : GainDesign
    attack : GainAttack, optional

    Returns
    -------
    dict
        ``rho_nominal``, ``alpha_max``, and with an attack ``rho_attacked``, ``gamma_min``,
        ``budget_max``.

    Examples
    --------
    >>> from platoon_design import Topology, design_gains
    >>> gd = design_gains(Topology.bidirectional(6), xi=0.98 ** 0.5)
    >>> lim = spectral_limits(gd, GainAttack())
    >>> round(lim["alpha_max"], 6), round(lim["gamma_min"], 4)
    (0.019955, 1.0832)
    """
    check_type("gain_design", gain_design, GainDesign)
    check_type("attack", attack, GainAttack, allow_none=True)
    top, model, K = gain_design.topology, gain_design.model, gain_design.K
    if top.directed:
        return _directed_limits(gain_design, attack)
    ends = [top.lambda_min, top.lambda_max]
    rho = float(_rho_ends(model, K, ends).max())
    out = {"rho_nominal": rho, "alpha_max": 1.0 - rho * rho}
    if attack is not None:
        mask = attack.target_mask(top.n)
        Kg = _attacked_gain(attack, K)
        if mask.all():
            rho_a = float(_rho_ends(model, Kg, ends).max())
        elif not mask.any():
            rho_a = rho
        else:
            Fd = _dense_closed_loop(gain_design, Kg, mask)
            rho_a = float(np.max(np.abs(np.linalg.eigvals(Fd))))
        out.update(
            rho_attacked=rho_a,
            gamma_min=rho_a * rho_a - 1.0,
            budget_max=budget_bound(out["alpha_max"], rho_a * rho_a - 1.0)
            if out["alpha_max"] > 0
            else 0.0,
        )
    return out


def _rho_ends(model, K: np.ndarray, lams) -> np.ndarray:
    """``ρ(A − λBK)`` at real ``λ``: the Euler closed form (every digit of ``1 − ρ = O(λ)``
    for long platoons), batched eigenvalues for any other model."""
    if model.is_paper_model:
        return _rho_at(model, K, lams)
    return _rho_blocks(model, K, np.asarray(lams, dtype=float))


def _dense_closed_loop(gain_design, Kg, mask) -> np.ndarray:
    top, model, K = gain_design.topology, gain_design.model, gain_design.K
    n, nx = top.n, model.A.shape[0]
    Kblk = np.kron(np.diag(~mask).astype(float), K) + np.kron(np.diag(mask).astype(float), Kg)
    return np.kron(np.eye(n), model.A) - np.kron(np.eye(n), model.B) @ Kblk @ np.kron(
        top.H, np.eye(nx)
    )


def _directed_limits(gain_design, attack) -> dict:
    """:func:`spectral_limits` of a directed topology: the eigenvalues of ``H`` are complex.

    Acyclic follower graph: the closed loop is block triangular in a topological order, so
    its spectrum is that of the diagonal blocks ``A − H_ii B K_i`` (``O(N)``, any ``N``,
    partial attacks included); with a cycle: the dense closed loop (complex eigenvalues,
    never cast to float).
    """
    top, model, K = gain_design.topology, gain_design.model, gain_design.K

    def rho_of(Kg, mask):
        if top.topological_order is None:
            return float(
                np.max(np.abs(np.linalg.eigvals(_dense_closed_loop(gain_design, Kg, mask))))
            )
        d = np.asarray(top.H_sparse.diagonal(), dtype=float)
        pairs = np.unique(np.stack([d, mask.astype(float)], 1), axis=0)
        BK = {False: model.B @ K, True: model.B @ Kg}
        blocks = np.stack([model.A - h * BK[bool(a)] for h, a in pairs])
        return float(np.max(np.abs(np.linalg.eigvals(blocks))))

    n = top.n
    rho = rho_of(K, np.zeros(n, bool))
    out = {"rho_nominal": rho, "alpha_max": 1.0 - rho * rho}
    if attack is not None:
        mask = attack.target_mask(n)
        rho_a = rho_of(_attacked_gain(attack, K), mask) if mask.any() else rho
        out.update(
            rho_attacked=rho_a,
            gamma_min=rho_a * rho_a - 1.0,
            budget_max=budget_bound(out["alpha_max"], rho_a * rho_a - 1.0)
            if out["alpha_max"] > 0
            else 0.0,
        )
    return out
