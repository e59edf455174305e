"""The re-checked mode-dependent one-step certificate, :class:`ModalCertificate`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ... import _serial, lmi
from ...attacks import GainAttack

__all__ = ["ModalCertificate"]


def _g6(value) -> str:
    """``"None"`` or the value to 6 significant digits (the reprs of the modal results)."""
    return "None" if value is None else f"{value:.6g}"


def _margins(data: dict) -> dict:
    """The re-check margins as written (``null``: a non-finite value, read back as NaN)."""
    return {k: (math.nan if v is None else v) for k, v in data.items()}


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
    K, Kg : ndarray (1, 2)
        Nominal and attacked gains (``Kg`` is ``None`` without an attack).
    eigenvalues : ndarray (N,)
        ``λ_j`` of ``H``, one block per eigenvalue.
    P_modes : ndarray (N, 2, 2)
        ``P_j`` (original scale of ``δ̃_j``).
    P : ndarray (2N, 2N)
        ``(U⊗I₂) blkdiag(P_j) (U⊗I₂)ᵀ`` in vehicle coordinates.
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
