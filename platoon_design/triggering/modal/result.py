"""The re-checked mode-dependent one-step certificate, :class:`ModalCertificate`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ... import _serial, lmi
from ...attacks import GainAttack
from ...errors import InfeasibleDesignError

__all__ = ["ModalCertificate"]


def _g6(value) -> str:
    """``"None"`` or the value to 6 significant digits (the reprs of the modal results)."""
    return "None" if value is None else f"{value:.6g}"


def _margins(data: dict) -> dict:
    """The re-check margins as written (``null``: a non-finite value, read back as NaN)."""
    return {k: (math.nan if v is None else v) for k, v in data.items()}


def _check_structure(c) -> None:
    """What a certificate can be checked for without the model: refuse to exist otherwise.

    Rates in range, ``P_j`` symmetric positive definite, and the full ``P`` (when stored) an
    orthogonal congruence of ``blkdiag(P_j)``: same trace and Frobenius norm (and, for small
    ``N``, the same eigenvalues). The inequalities themselves need the model and ``H``: they
    are re-checked before a certificate is built (``certify._finish``) and by
    :func:`~platoon_design.triggering.modal.recheck_modal`.
    """

    def fail(field_name: str, why: str):
        raise InfeasibleDesignError(
            f"ModalCertificate: {field_name} {why}; the certificate does not hold",
            condition="certificate re-check",
            details={"field": field_name},
        )

    if not (isinstance(c.sigma, float | int) and math.isfinite(c.sigma) and c.sigma >= 0):
        fail("sigma", f"must be a finite number >= 0, got {c.sigma!r}")
    if not (isinstance(c.alpha, float | int) and 0.0 < c.alpha < 1.0):
        fail("alpha", f"must lie in (0, 1), got {c.alpha!r}")
    if c.gamma is not None and not (
        isinstance(c.gamma, float | int) and math.isfinite(c.gamma) and c.gamma > -1.0
    ):
        fail("gamma", f"must be a finite number > -1, got {c.gamma!r}")
    Pm = np.asarray(c.P_modes, dtype=float)
    lam = np.asarray(c.eigenvalues, dtype=float)
    n = lam.size
    k = np.asarray(c.K).size  # states per vehicle (the single-input gain is 1×k)
    if lam.ndim != 1 or Pm.shape != (n, k, k) or not np.all(np.isfinite(Pm)):
        fail("P_modes", f"must be finite with shape ({n}, {k}, {k}), got {Pm.shape}")
    if not np.allclose(Pm, np.swapaxes(Pm, 1, 2), rtol=0.0, atol=1e-12 * np.abs(Pm).max()):
        fail("P_modes", "are not symmetric")
    w = np.linalg.eigvalsh(Pm)
    if not w[:, 0].min() > 0:
        fail("P_modes", f"are not positive definite (smallest eigenvalue {w[:, 0].min():.3g})")
    P = np.asarray(c.P, dtype=float)
    if P.shape == (0, 0):
        return
    if P.shape != (k * n, k * n) or not np.all(np.isfinite(P)):
        fail("P", f"must be finite with shape ({k * n}, {k * n}) or (0, 0), got {P.shape}")
    scale = float(w.max())
    tol = 1e-8 * scale * max(1, n)
    if not np.allclose(P, P.T, rtol=0.0, atol=tol):
        fail("P", "is not symmetric")
    if abs(np.trace(P) - w.sum()) > tol or abs(np.sum(P * P) - np.sum(w * w)) > tol * scale:
        fail("P", "is not an orthogonal congruence of blkdiag(P_modes) (trace or norm differs)")
    if n <= 60 and not np.allclose(np.linalg.eigvalsh(P), np.sort(w.ravel()), rtol=0, atol=tol):
        fail("P", "is not an orthogonal congruence of blkdiag(P_modes) (eigenvalues differ)")


@dataclass(frozen=True, eq=False)
class ModalCertificate(_serial.Record):
    """A re-checked mode-dependent one-step certificate (module docstring).

    Attributes
    ----------
    sigma : float
        Static trigger threshold.
    alpha : float
        Certified decay per safe step of ``V = δᵀPδ``.
    gamma : float or None
        Certified growth per attacked step (every follower attacked), same ``V``.
    budget : float or None
        ``budget_bound(alpha, gamma)``: certified affected fraction.
    K, Kg : ndarray (1, n)
        Nominal and attacked gains (``Kg`` is ``None`` without an attack); ``n`` states per
        vehicle.
    eigenvalues : ndarray (N,)
        ``λ_j`` of ``H``, one block per eigenvalue.
    P_modes : ndarray (N, n, n)
        ``P_j`` (original scale of ``δ̃_j``).
    P : ndarray (nN, nN)
        ``(U⊗I_n) blkdiag(P_j) (U⊗I_n)ᵀ`` in vehicle coordinates.
    tau_decay, tau_growth : float
        Multipliers of ``σ‖q̂‖² − ‖e‖²`` for ``P`` (``tau_growth`` ``None`` without attack).
    binding_eigenvalue : float
        The eigenvalue whose block limits ``σ`` (closed form; ``nan`` at ``σ = 0``).
    margins : dict
        Numpy re-check: largest relative eigenvalue of the block LMIs at the reported rates,
        ``λ_min(P_j)``, the solver's margin.
    """

    sigma: float
    alpha: float
    gamma: float | None
    budget: float | None
    K: np.ndarray = field(repr=False)
    Kg: np.ndarray | None = field(repr=False)
    eigenvalues: np.ndarray = field(repr=False)
    P_modes: np.ndarray = field(repr=False)
    P: np.ndarray = field(repr=False)
    tau_decay: float = field(repr=False)
    tau_growth: float | None = field(repr=False)
    binding_eigenvalue: float = field(repr=False, default=math.nan)
    margins: dict = field(default_factory=dict, repr=False)
    solver_stats: lmi.SolverStats | None = field(default=None, repr=False)

    _codec_write = _serial.codec(finite=True)
    _codec_read = _serial.codec(decode={"margins": _margins})

    def __post_init__(self) -> None:
        _check_structure(self)

    @property
    def scheme(self) -> str:
        return "static"

    def __repr__(self) -> str:
        f = _g6
        return (
            f"ModalCertificate(sigma={f(self.sigma)}, alpha={f(self.alpha)}, "
            f"gamma={f(self.gamma)}, budget={f(self.budget)}, modes={self.eigenvalues.size})"
        )

    def __eq__(self, other) -> bool:
        return isinstance(other, ModalCertificate) and self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]

    def envelope(self, attack: GainAttack | None = None):
        """The :class:`~platoon_design.simulation.batch.Envelope` ``(P, α, γ)`` of this certificate."""
        from ...simulation import StaticTrigger
        from ...simulation.batch import Envelope

        return Envelope(
            self.P,
            self.alpha,
            self.gamma,
            gain_attack=attack,
            trigger=StaticTrigger(self.sigma),
            source="ModalCertificate (mode-dependent P)",
        )
