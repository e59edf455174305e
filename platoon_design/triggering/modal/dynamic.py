"""The dynamic rule (56)–(57) on a static modal certificate: :func:`dynamic_certificate`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from ... import _serial
from ..._checks import check_real, check_type
from ...attacks import GainAttack
from ...errors import InfeasibleDesignError
from ...model import PlatoonModel
from ..limits import budget_bound
from .recheck import _mode_check
from .result import ModalCertificate, _g6

__all__ = ["ModalDynamicCertificate", "dynamic_certificate"]


def _growth_rate_modes(model, Kg, lam, Pm, t, sigma) -> float:
    """Exact growth ``γ`` certified by ``P_j`` (original coordinates) and multiplier ratio ``t``.

    The static growth inequality ``V_P⁺ − (1+γ)V_P + t·κ_d·c ≤ 0`` with ``κ_d = 1/σ`` (the
    decay multiplier of the certificate), written in ``e = √σ ẽ``: multiplier ``t`` on
    ``λ²‖δ + √σẽ‖² − ‖ẽ‖²``.
    """
    A, B = model.A, model.B
    s = math.sqrt(sigma)
    worst = -math.inf
    k = A.shape[0]  # states per vehicle
    I2 = np.eye(k)
    sel = np.diag(np.r_[np.zeros(k), np.ones(k)])
    for lj, Pj in zip(lam, Pm, strict=True):
        Fd = A - lj * B @ Kg
        Fe = -lj * B @ Kg
        Q = lj * np.hstack([I2, s * I2])
        F = np.hstack([Fd, s * Fe])
        C = F.T @ Pj @ F + t * (Q.T @ Q - sel)
        Cee = C[k:, k:]
        if np.linalg.eigvalsh(Cee)[-1] >= 0:
            return math.inf
        S = C[:k, :k] - C[:k, k:] @ np.linalg.solve(Cee, C[k:, :k])
        worst = max(worst, float(sla.eigh(0.5 * (S + S.T), Pj, eigvals_only=True)[-1]))
    return worst - 1.0


@dataclass(frozen=True, eq=False)
class ModalDynamicCertificate(_serial.Record):
    r"""Certificate of the dynamic rule (56)–(57) built on a static :class:`ModalCertificate`.

    ``V = (ϑσ)·δᵀPδ + Σ_i μ_i`` with ``P`` of the static certificate at the same ``σ``
    (multiplier ``κ_d = 1/σ`` on ``c = σ‖q̂‖² − ‖e‖²``). Then on a safe step
    ``V⁺ − (1−α)V ≤ −ϑc + ϑc + (α − ρ)μ ≤ 0`` for ``α ≤ ρ``: the decay is ``min(α_static, ρ)``.
    On an attacked step, with the static growth inequality at multiplier ratio ``t ≥ 1``,
    ``V⁺ − (1+γ)V ≤ ϑ(1 − t)c − (ρ + γ)μ ≤ (ϑ(t − 1)/θ − ρ − γ)μ`` (using ``c ≥ −μ/θ``), so
    ``γ = max(γ_P(t), ϑ(t − 1)/θ − ρ)`` minimised over ``t ≥ 1`` (numpy, exact for the fixed
    ``P``). Needs ``σ > 0``, ``ρ + ϑ < 1`` and ``1 − ρ − ϑ/θ ≥ 0`` (so that ``μ ≥ 0``).

    Attributes
    ----------
    sigma, rho, vartheta, theta : float
    alpha, gamma : float
    budget : float or None
    P : ndarray (2N, 2N)
        ``(ϑσ)·P_static``; ``μ`` weight 1.
    ratio : float
        The multiplier ratio ``t`` used for the growth.
    static : ModalCertificate
    """

    sigma: float
    rho: float
    vartheta: float
    theta: float
    alpha: float
    gamma: float | None
    budget: float | None
    P: np.ndarray = field(repr=False)
    ratio: float | None = field(repr=False)
    static: ModalCertificate = field(repr=False)

    scheme = "dynamic"

    def __repr__(self) -> str:
        f = _g6
        return (
            f"ModalDynamicCertificate(sigma={f(self.sigma)}, rho={f(self.rho)}, "
            f"vartheta={f(self.vartheta)}, theta={f(self.theta)}, alpha={f(self.alpha)}, "
            f"gamma={f(self.gamma)}, budget={f(self.budget)})"
        )

    def __eq__(self, other) -> bool:
        return isinstance(other, ModalDynamicCertificate) and self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]

    def trigger(self, mu0: float = 1.0):
        """The :class:`~platoon_design.simulation.DynamicTrigger` (``μ_i(0) = mu0``)."""
        from ...simulation import DynamicTrigger

        return DynamicTrigger(
            self.sigma, rho=self.rho, vartheta=self.vartheta, theta=self.theta, mu0=mu0
        )

    def envelope(self, attack: GainAttack | None = None, *, mu0: float = 1.0):
        """The envelope ``(P, α, γ)`` with ``μ`` weight 1 for :func:`simulate_batch`."""
        from ...simulation.batch import Envelope

        return Envelope(
            self.P,
            self.alpha,
            self.gamma,
            mu_weight=1.0,
            gain_attack=attack,
            trigger=self.trigger(mu0),
            source="ModalDynamicCertificate (mode-dependent P + Σμ)",
        )


def dynamic_certificate(
    certificate: ModalCertificate,
    *,
    rho: float,
    vartheta: float,
    theta: float,
    model: PlatoonModel | None = None,
) -> ModalDynamicCertificate:
    """Certify the dynamic rule with the static certificate's ``P`` (see the class docstring).

    Parameters
    ----------
    certificate : ModalCertificate
        Static certificate at ``σ > 0`` (with ``gamma`` for the growth).
    rho, vartheta, theta : float
        Dynamic rule (56)–(57): ``ρ + ϑ < 1``, ``1 − ρ − ϑ/θ ≥ 0``.
    model : PlatoonModel, optional

    Returns
    -------
    ModalDynamicCertificate

    Raises
    ------
    InfeasibleDesignError
        The static certificate does not hold for ``model`` (its per-mode inequalities at
        ``1 − α`` and ``1 + γ``, re-checked with numpy; condition ``"certificate re-check"``).

    Examples
    --------
    >>> from platoon_design import Topology, design_gains
    >>> from platoon_design.triggering.modal import certify_modal
    >>> gd = design_gains(Topology.bidirectional(6), xi=0.98 ** 0.5)
    >>> c = certify_modal(gd.topology, gd, sigma=1e-4)
    >>> d = dynamic_certificate(c, rho=0.1, vartheta=0.6, theta=90.0)
    >>> d.alpha == c.alpha
    True
    """
    check_type("certificate", certificate, ModalCertificate)
    model = PlatoonModel() if model is None else check_type("model", model, PlatoonModel)
    rho = check_real("rho", rho, low=0.0, high=1.0, low_open=True, high_open=True)
    vartheta = check_real("vartheta", vartheta, low=0.0, high=1.0, low_open=True, high_open=True)
    theta = check_real("theta", theta, low=0.0, low_open=True)
    if rho + vartheta >= 1:
        raise ValueError(f"rho + vartheta must be < 1 ((58)), got {rho + vartheta}")
    if 1 - rho - vartheta / theta < 0:
        raise ValueError(
            "theta: mu stays non-negative only if 1 - rho - vartheta/theta >= 0, got "
            f"{1 - rho - vartheta / theta:.6g}"
        )
    if not certificate.sigma > 0:
        raise ValueError(
            "certificate: the dynamic-rule certificate needs a static one at sigma > 0"
        )
    _check_static(certificate, model)
    sigma = certificate.sigma
    alpha = min(certificate.alpha, rho * (1 - 1e-12))
    gamma, t_best = None, None
    if certificate.Kg is not None:
        t_best, g_best = _best_ratio(certificate, model, rho, vartheta, theta)
        gamma = float(g_best) + 1e-9 * max(1.0, abs(g_best))
    P = vartheta * sigma * certificate.P
    return ModalDynamicCertificate(
        sigma=sigma,
        rho=rho,
        vartheta=vartheta,
        theta=theta,
        alpha=float(alpha),
        gamma=gamma,
        budget=None if gamma is None else budget_bound(alpha, gamma),
        P=P,
        ratio=t_best,
        static=certificate,
    )


def _check_static(certificate: ModalCertificate, model: PlatoonModel) -> None:
    """The static certificate's per-mode inequalities with numpy; raises if one fails."""
    c = certificate
    Pm = np.asarray(c.P_modes, dtype=float)
    lam = np.asarray(c.eigenvalues, dtype=float)
    bad = []
    k = model.n_states
    if Pm.shape != (lam.size, k, k) or not np.all(np.isfinite(Pm)):
        bad.append("P_modes shape/finiteness")
    elif np.linalg.eigvalsh(0.5 * (Pm + np.swapaxes(Pm, 1, 2)))[:, 0].min() <= 0:
        bad.append("P_modes not positive definite")
    else:
        eig = _mode_check(model, lam, Pm, c.K, 1.0 - c.alpha, c.tau_decay, c.sigma)
        if not eig < 0:
            bad.append(f"decay inequality max eig {eig:.3g} >= 0")
        if c.Kg is not None and c.gamma is not None:
            eig = _mode_check(model, lam, Pm, c.Kg, 1.0 + c.gamma, c.tau_growth, c.sigma)
            if not eig < 0:
                bad.append(f"growth inequality max eig {eig:.3g} >= 0")
    if bad:
        raise InfeasibleDesignError(
            f"certificate: the static modal certificate does not hold (numpy re-check): {bad}",
            condition="certificate re-check",
            details={"sigma": c.sigma, "alpha": c.alpha, "gamma": c.gamma},
        )


def _best_ratio(certificate, model, rho, vartheta, theta) -> tuple[float, float]:
    """The multiplier ratio ``t ≥ 1`` minimising ``max(γ_P(t), ϑ(t − 1)/θ − ρ)``: ``(t, γ)``."""
    from scipy.optimize import minimize_scalar

    sigma = certificate.sigma
    lam = certificate.eigenvalues
    Pm = certificate.P_modes

    def total(t):
        return max(
            _growth_rate_modes(model, certificate.Kg, lam, Pm, t, sigma),
            vartheta * (t - 1.0) / theta - rho,
        )

    t0 = max(1.0, certificate.tau_growth / certificate.tau_decay)
    cands = [1.0, t0, *np.geomspace(1.0, max(10.0, 10 * t0), 25)]
    vals = [total(t) for t in cands]
    k = int(np.argmin(vals))
    lo = cands[max(0, k - 1)] if k else 1.0
    hi = cands[min(len(cands) - 1, k + 1)]
    t_best, g_best = cands[k], vals[k]
    if hi > lo:
        res = minimize_scalar(
            total, bounds=(lo, hi), method="bounded", options={"xatol": 1e-6 * hi}
        )
        if res.fun < g_best:
            t_best, g_best = float(res.x), float(res.fun)
    return t_best, g_best
