r"""The paper's triggering formulas (22)–(27), (58)–(62), one function each, as published.

The reading of the formulas (scalar ``W``, ``λ_N = λ_max(H)``, …) and why they are not a
certificate are in :mod:`platoon_design.triggering.paper`, which uses these functions to
evaluate the paper's design and re-exports them.
"""

from __future__ import annotations

import math

import numpy as np

from .._checks import check_real, check_type
from ..gains.synthesis import GainDesign

__all__ = [
    "alpha_corrected",
    "alpha_tilde",
    "beta_for_max_sigma",
    "dynamic_conditions",
    "gamma_tilde",
    "s_values",
    "threshold",
]


def _scalar_w(gain_design: GainDesign) -> float:
    W = gain_design.W
    if W is None:
        raise ValueError(
            "gain_design: certificate='paper' needs a Riccati gain design (method='riccati'); "
            "W of (14) enters (22)-(27)"
        )
    w = float(W[0, 0])
    if not np.allclose(W, w * np.eye(2), rtol=1e-12, atol=0.0):
        raise ValueError(
            "gain_design: the paper's reading of (22)-(24) needs W = w·I in (14), got "
            f"W = {np.asarray(W).tolist()}"
        )
    return w


def _blocks(model, K, lam):
    """Stacked 2×2 matrices ``A − λBK`` for an array ``lam``."""
    BK = model.B @ K
    return model.A[None] - lam[:, None, None] * BK[None]


def s_values(
    gain_design: GainDesign, W1: float, *, gain=None, targets=None
) -> tuple[float, float, float]:
    """``(s1, s2, s3)`` of (22)–(24) under the reading of the module docstring.

    Parameters
    ----------
    gain_design : GainDesign
        Supplies ``P``, ``K``, the model and the topology.
    W1 : float
        The split ``0 < W_1 < w`` (not checked here; see :func:`paper_figures`).
    gain : array_like, shape (1, 2), optional
        Use this gain instead of ``K`` (``K_g`` for ``s̃2, s̃3``).
    targets : array_like of bool, shape (N,), optional
        Followers that use ``gain`` (the others keep ``K``); ``None`` means all.

    Returns
    -------
    tuple of float

    Examples
    --------
    >>> from platoon_design import Topology, design_gains
    >>> gd = design_gains(Topology.bidirectional(6), xi=0.98 ** 0.5)
    >>> s1, s2, s3 = s_values(gd, 0.5)
    >>> round(s1, 6), round(s2, 1), round(s3, 1)
    (0.035162, 9774.1, 19857.6)
    """
    check_type("gain_design", gain_design, GainDesign)
    W1 = check_real("W1", W1)
    model, top, P = gain_design.model, gain_design.topology, gain_design.P
    Kn = gain_design.K
    Kg = Kn if gain is None else np.asarray(gain, dtype=float).reshape(1, 2)
    lam_max = top.lambda_max
    s1 = W1 / lam_max**2
    mask = None if targets is None else np.asarray(targets, dtype=bool)
    if mask is None or mask.all() or not mask.any():
        Kuse = Kg if (mask is None or mask.all()) else Kn
        lam = np.asarray(top.eigenvalues, dtype=float)
        BK = model.B @ Kuse
        X = (BK.T @ P)[None] @ _blocks(model, Kuse, lam) - (W1 / lam)[:, None, None] * np.eye(2)
        s2 = float(np.linalg.norm(X, ord=2, axis=(1, 2)).max())
        Y = lam[:, None, None] * (
            (BK.T @ P)[None] @ (2 * model.A[None] - lam[:, None, None] * BK[None])
        )
        Ys = 0.5 * (Y + np.swapaxes(Y, 1, 2))
        s3 = float(np.linalg.eigvalsh(Ys)[:, -1].max()) - W1
        return s1, s2, s3
    n = top.n
    H = top.H
    I2 = np.eye(2)
    Kblk = np.kron(np.diag(~mask).astype(float), Kn) + np.kron(np.diag(mask).astype(float), Kg)
    IB = np.kron(np.eye(n), model.B) @ Kblk  # (I⊗B)·blockdiag(K_i): the "I⊗BK" of (23)
    HB = IB @ np.kron(H, I2)  # "H⊗BK"
    Pb = np.kron(np.eye(n), P)
    IA = np.kron(np.eye(n), model.A)
    X = IB.T @ Pb @ (IA - HB) - W1 * np.kron(np.linalg.inv(H), I2)
    s2 = float(np.linalg.norm(X, 2))
    Y = HB.T @ Pb @ (2 * IA - HB)
    s3 = float(np.linalg.eigvalsh(0.5 * (Y + Y.T))[-1]) - W1
    return s1, s2, s3


def threshold(s1: float, s2: float, s3: float, beta: float, partial: float) -> float:
    """The trigger threshold of (21): ``σ = ∂(s1 − s2β)β / (s2 + s3β)``.

    Examples
    --------
    >>> f"{threshold(0.07, 9.8e3, 2.0e4, 3.6e-6, 0.01):.3g}"
    '1.28e-13'
    """
    return partial * (s1 - s2 * beta) * beta / (s2 + s3 * beta)


def beta_for_max_sigma(s1: float, s2: float, s3: float) -> float:
    """The ``β`` in ``(0, s1/s2)`` that maximises (21): ``s1/(s2 + √(s2² + s1 s3))``.

    Setting ``d/dβ [(s1 − s2β)β/(s2 + s3β)] = 0`` gives ``s3β² + 2s2β − s1 = 0``.

    Examples
    --------
    >>> b = beta_for_max_sigma(0.07, 9.8e3, 2.0e4)
    >>> 0 < b < 0.07 / 9.8e3
    True
    """
    return s1 / (s2 + math.sqrt(s2 * s2 + s1 * s3))


def _decay_26_27(s1, s2, s3, beta, partial, W2, lambda_max_H, lambda_max_P) -> float | None:
    """``[(1 − ∂)(s1 − βs2)/(λ_N⁻¹ − √σ)² + W_2]/λ_max(P)``, the magnitude of (26) and (27).

    ``None`` where the formula is undefined: ``σ < 0`` or ``λ_N⁻¹ ≤ √σ``.
    """
    sig = threshold(s1, s2, s3, beta, partial)
    if sig < 0:
        return None
    d = 1.0 / lambda_max_H - math.sqrt(sig)
    if d <= 0:
        return None
    return ((1 - partial) * (s1 - beta * s2) / d**2 + W2) / lambda_max_P


def alpha_tilde(s1, s2, s3, beta, partial, W2, lambda_max_H, lambda_max_P) -> float:
    """(26) as published (``nan`` when ``λ_N⁻¹ ≤ √σ``, where the formula is undefined)."""
    rate = _decay_26_27(s1, s2, s3, beta, partial, W2, lambda_max_H, lambda_max_P)
    return math.nan if rate is None else rate


def gamma_tilde(s1, s2a, s3a, beta, partial, W2, lambda_max_H, lambda_max_P) -> float:
    """(27) as published, with the attacked ``s̃2, s̃3`` (``nan`` when ``σ̃ < 0``)."""
    rate = _decay_26_27(s1, s2a, s3a, beta, partial, W2, lambda_max_H, lambda_max_P)
    return math.nan if rate is None else -rate


def alpha_corrected(s1, s2, s3, beta, partial, W2, lambda_min_H, lambda_max_P) -> float:
    """Theorem 1's decay with the valid lower bound ``‖q̂‖ ≥ λ₁‖δ‖/(1 + λ₁√σ)`` (flaw 1).

    ``[(1 − ∂)(s1 − βs2)(λ₁/(1 + λ₁√σ))² + W_2] / λ_max(P)``. It is a valid decay rate of
    ``V = δᵀ(I⊗P)δ`` on safe steps provided ``(A − λBK)ᵀP(A − λBK) − P ⪯ −W`` at every
    eigenvalue of ``H`` (first inequality of (29); reported as ``lyapunov_margin``).
    """
    sig = threshold(s1, s2, s3, beta, partial)
    c = lambda_min_H / (1.0 + lambda_min_H * math.sqrt(max(sig, 0.0)))
    return ((1 - partial) * (s1 - beta * s2) * c * c + W2) / lambda_max_P


def _cond(lhs: float, rhs: float, op: str) -> dict:
    holds = bool(lhs > rhs) if op == ">" else bool(lhs < rhs)
    return {"lhs": float(lhs), "op": op, "rhs": float(rhs), "holds": holds}


def dynamic_conditions(s1, s2, s3, beta, rho, vartheta, theta) -> dict:
    """Conditions (58)–(62) of Theorem 2, as printed and corrected, plus ``α₂``.

    Returns
    -------
    dict
        Each condition as ``{"lhs", "op", "rhs", "holds"}``; also ``alpha2`` (the ``V₂`` rate
        ``ρ − (s2/β + s3 − ϑ)/θ``) and ``theta_needed`` (smallest ``θ`` for the corrected (62)).

    Examples
    --------
    >>> c = dynamic_conditions(0.07, 9.8e3, 2.0e4, 3.6e-6, 0.1, 0.6, 90.0)
    >>> c["(62) as printed"]["holds"], c["(62) corrected"]["holds"], c["theta_needed"] > 1e9
    (False, False, True)
    """
    k = s2 / beta + s3
    return {
        "(58) theta > (1 - vartheta)/rho": _cond(theta, (1 - vartheta) / rho, ">"),
        "(58) vartheta + rho < 1": _cond(vartheta + rho, 1.0, "<"),
        "(58) vartheta < theta*rho": _cond(vartheta, theta * rho, "<"),
        "(59)-(60) as printed: 1 - rho - theta/vartheta > 0": _cond(
            1 - rho - theta / vartheta, 0.0, ">"
        ),
        "(59)-(60) corrected: 1 - rho - vartheta/theta > 0": _cond(
            1 - rho - vartheta / theta, 0.0, ">"
        ),
        "(61) s2/beta + s3 > vartheta": _cond(k, vartheta, ">"),
        "(62) as printed": _cond(-theta * rho + vartheta, k, ">"),
        "(62) corrected": _cond(theta * rho + vartheta, k, ">"),
        "alpha2": rho - (k - vartheta) / theta,
        "theta_needed": (k - vartheta) / rho,
    }
