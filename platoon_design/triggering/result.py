r"""The result of :func:`~platoon_design.triggering.design_triggering`: :class:`TriggeringDesign`.

Rates are per step (``α`` decay on safe steps, ``γ`` growth on attacked steps); per second
``alpha_per_second = −ln(1 − α)/T`` and ``gamma_per_second = ln(1 + γ)/T``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .. import lmi
from ..attacks import GainAttack
from ..synthesis import GainDesign
from . import paper as _paper

__all__ = ["TriggeringDesign"]


def _jsonable(v):
    """Replace non-finite floats by ``None`` and numpy scalars/arrays by Python objects (recursive)."""
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    if isinstance(v, (np.floating, float)):
        v = float(v)
        return v if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    return v


def _arr(a):
    return None if a is None else np.asarray(a, dtype=float).tolist()


@dataclass(frozen=True, eq=False)
class TriggeringDesign:
    """A triggering design with its certificate (or, for ``certificate="paper"``, its flags).

    Attributes
    ----------
    scheme : {"static", "dynamic"}
    certificate : {"lmi", "paper"}
    objective : str
    sigma : float
        Trigger threshold of (21)/(56).
    alpha, gamma : float
        Per-step decay (safe steps) and growth (attacked steps); ``gamma`` is ``None`` without
        an attack. For ``"paper"`` these are ``α̃`` (26) and ``γ̃`` (27) as published.
    budget : float or None
        Certified affected fraction (``"lmi"``), or the printed ratio of (25)/(64).
    P : ndarray (2, 2)
        ``V = δᵀ(I⊗P)δ`` (``+ Σμ_i`` for the dynamic rule).
    sound : bool
        ``False`` for the paper-faithful figures.
    caveat : str or None
        Why a result is not a certificate.
    conditions : dict
        The paper's conditions (43), (58)–(62) as printed and corrected (``"paper"``).
    margins : dict
        Independent re-check numbers (largest eigenvalue of each LMI at the reported rates,
        relative; the spectral limits ``alpha_spectral_bound`` and ``gamma_spectral_bound``).
    """

    scheme: str
    certificate: str
    objective: str
    sigma: float
    alpha: float | None
    gamma: float | None
    budget: float | None
    P: np.ndarray
    gain_design: GainDesign = field(repr=False)
    attack: GainAttack | None = field(default=None, repr=False)
    multipliers: str | None = None
    s1: float | None = field(default=None, repr=False)
    s2: float | None = field(default=None, repr=False)
    s3: float | None = field(default=None, repr=False)
    beta: float | None = field(default=None, repr=False)
    W1: float | None = field(default=None, repr=False)
    W2: float | None = field(default=None, repr=False)
    partial: float | None = field(default=None, repr=False)
    rho: float | None = field(default=None, repr=False)
    vartheta: float | None = field(default=None, repr=False)
    theta: float | None = field(default=None, repr=False)
    mu0: float | None = field(default=None, repr=False)
    sound: bool = True
    caveat: str | None = field(default=None, repr=False)
    conditions: dict = field(default_factory=dict, repr=False)
    paper: _paper.PaperFigures | None = field(default=None, repr=False)
    multipliers_decay: np.ndarray | None = field(default=None, repr=False)
    multipliers_growth: np.ndarray | None = field(default=None, repr=False)
    margins: dict = field(default_factory=dict, repr=False)
    solver_stats: lmi.SolverStats | None = field(default=None, repr=False)

    # ------------------------------------------------------------------ derived
    @property
    def sampling_time(self) -> float:
        return self.gain_design.model.sampling_time

    @property
    def K(self) -> np.ndarray:
        return self.gain_design.K

    @property
    def alpha_per_second(self) -> float | None:
        """``−ln(1 − α)/T``."""
        if self.alpha is None or not math.isfinite(self.alpha):
            return None
        return -math.log1p(-self.alpha) / self.sampling_time if self.alpha < 1 else math.inf

    @property
    def gamma_per_second(self) -> float | None:
        """``ln(1 + γ)/T``."""
        if self.gamma is None or not math.isfinite(self.gamma) or self.gamma <= -1:
            return None
        return math.log1p(self.gamma) / self.sampling_time

    def __repr__(self) -> str:
        def f(v):
            return "None" if v is None else f"{v:.6g}"

        extra = "" if self.sound else ", sound=False (as published)"
        mult = "" if self.multipliers is None else f", multipliers={self.multipliers!r}"
        return (
            f"TriggeringDesign(scheme={self.scheme!r}, certificate={self.certificate!r}{mult}, "
            f"sigma={f(self.sigma)}, alpha={f(self.alpha)}/step ({f(self.alpha_per_second)}/s), "
            f"gamma={f(self.gamma)}/step ({f(self.gamma_per_second)}/s), budget={f(self.budget)}{extra})"
        )

    # ------------------------------------------------------------------ JSON
    def to_dict(self) -> dict:
        """JSON-serialisable dictionary (non-finite numbers become ``None``)."""
        d = {
            "scheme": self.scheme,
            "certificate": self.certificate,
            "objective": self.objective,
            "sigma": self.sigma,
            "alpha": self.alpha,
            "gamma": self.gamma,
            "budget": self.budget,
            "P": _arr(self.P),
            "gain_design": self.gain_design.to_dict(),
            "attack": None if self.attack is None else self.attack.to_dict(),
            "multipliers": self.multipliers,
            "s1": self.s1,
            "s2": self.s2,
            "s3": self.s3,
            "beta": self.beta,
            "W1": self.W1,
            "W2": self.W2,
            "partial": self.partial,
            "rho": self.rho,
            "vartheta": self.vartheta,
            "theta": self.theta,
            "mu0": self.mu0,
            "sound": self.sound,
            "caveat": self.caveat,
            "conditions": self.conditions,
            "paper": None if self.paper is None else self.paper.to_dict(),
            "multipliers_decay": _arr(self.multipliers_decay),
            "multipliers_growth": _arr(self.multipliers_growth),
            "margins": self.margins,
            "solver_stats": None if self.solver_stats is None else self.solver_stats.to_dict(),
            "alpha_per_second": self.alpha_per_second,
            "gamma_per_second": self.gamma_per_second,
        }
        return _jsonable(d)

    @classmethod
    def from_dict(cls, data: dict) -> TriggeringDesign:
        d = dict(data)
        d.pop("alpha_per_second", None)
        d.pop("gamma_per_second", None)
        d["P"] = np.asarray(d["P"], dtype=float)
        d["gain_design"] = GainDesign.from_dict(d["gain_design"])
        d["attack"] = None if d.get("attack") is None else GainAttack.from_dict(d["attack"])
        d["paper"] = None if d.get("paper") is None else _paper.PaperFigures.from_dict(d["paper"])
        for k in ("multipliers_decay", "multipliers_growth"):
            if d.get(k) is not None:
                d[k] = np.asarray(d[k], dtype=float)
        if d.get("solver_stats") is not None:
            d["solver_stats"] = lmi.SolverStats.from_dict(d["solver_stats"])
        return cls(**d)

    def __eq__(self, other) -> bool:
        return isinstance(other, TriggeringDesign) and self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]
