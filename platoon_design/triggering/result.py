r"""The result of :func:`~platoon_design.triggering.design_triggering`: :class:`TriggeringDesign`.

Rates are per step (``α`` decay on safe steps, ``γ`` growth on attacked steps); per second
``alpha_per_second = −ln(1 − α)/T`` and ``gamma_per_second = ln(1 + γ)/T``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .. import _serial, lmi
from ..attacks import GainAttack
from ..gains.synthesis import GainDesign
from . import paper as _paper

__all__ = ["TriggeringDesign"]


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
    P : ndarray (n, n)
        ``V = δᵀ(Π⊗P)δ`` (``+ Σ w_i μ_i`` for the dynamic rule); ``Π`` is
        :attr:`graph_weights` (``I`` for an undirected topology), ``w``
        :attr:`multiplier_weights`.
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
    #: a digraph with a cycle: ``"schur"`` or ``"sdp"``, the graph weighting ``Π`` the
    #: certificate uses (the better of both); ``None`` elsewhere
    graph_weighting: str | None = field(default=None, repr=False)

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

        def rate(v, per_second):  # "None", not "None/step (None/s)", when there is no rate
            return "None" if v is None else f"{f(v)}/step ({f(per_second)}/s)"

        extra = "" if self.sound else ", sound=False (as published)"
        mult = "" if self.multipliers is None else f", multipliers={self.multipliers!r}"
        return (
            f"TriggeringDesign(scheme={self.scheme!r}, certificate={self.certificate!r}{mult}, "
            f"sigma={f(self.sigma)}, alpha={rate(self.alpha, self.alpha_per_second)}, "
            f"gamma={rate(self.gamma, self.gamma_per_second)}, budget={f(self.budget)}{extra})"
        )

    @property
    def graph_weights(self) -> np.ndarray:
        """``Π`` (``N×N``) of ``V = δᵀ(Π ⊗ P)δ``: ``I`` for an undirected topology; for a
        directed one ``diag(ε^{2·pos_i})`` (the gain design's weighting,
        ``GainDesign.weighting``) for an acyclic follower graph (``pos_i`` the place of vehicle
        ``i`` in ``Topology.topological_order``, 0-based; may underflow for a long platoon),
        with a cycle a dense, well-conditioned ``Π`` chosen by an SDP with the gain design's
        ``P`` (the Schur weighting where it gives none; ``triggering._graph_weight``).

        Examples
        --------
        >>> from platoon_design import Topology, design_gains
        >>> from platoon_design.triggering import design_triggering
        >>> td = design_triggering(design_gains(Topology.predecessor_following(3)), sigma=0.0)
        >>> w = td.graph_weights
        >>> bool(w[0, 0] > w[1, 1] > w[2, 2] > 0), td.multipliers
        (True, 'per_vehicle')
        """
        from ._graph_weight import graph_weights

        return graph_weights(self.gain_design, choice=self.graph_weighting)

    @property
    def log_graph_weights(self) -> np.ndarray | None:
        """``log Π_ii = 2·pos_i·log ε`` (length ``N``) of a diagonal graph weighting, ``None``
        for a dense one; ``0`` for an undirected topology. The stored certificate in a form
        that never underflows: at PF(1000) with ``ε² = 0.17`` most ``Π_ii`` of
        :attr:`graph_weights` are ``0.0`` in floating point, while ``V = Σ_i Π_ii δ_iᵀPδ_i``
        is positive definite; check it in the scaled state ``y_i = ε^{pos_i}δ_i`` (the
        package's re-check) or with these logarithms.

        Examples
        --------
        >>> from platoon_design import Topology, design_gains
        >>> from platoon_design.triggering import design_triggering
        >>> td = design_triggering(design_gains(Topology.predecessor_following(3)), sigma=0.0)
        >>> bool(np.allclose(np.exp(td.log_graph_weights), np.diag(td.graph_weights)))
        True
        """
        from ._graph_weight import _graph_part

        g = _graph_part(self.gain_design, choice=self.graph_weighting)
        if g["kind"] == "identity":
            return np.zeros(self.gain_design.topology.n)
        if g["kind"] == "dense":
            return None
        return 2.0 * np.asarray(g["pos"], dtype=float) * np.log(g["epsilon"])

    @property
    def multiplier_weights(self) -> np.ndarray:
        """``w`` (length ``N``): the S-procedure multiplier of follower ``i`` is
        ``w_i·multipliers_decay[i]`` (growth likewise) and the dynamic rule's
        ``V = δᵀ(Π ⊗ P)δ + Σ_i w_i μ_i``. ``w_i = Π_ii`` for a diagonal graph weighting
        (the multipliers are stored per unit weight: no underflow), else ``1``."""
        W = self.graph_weights
        n = W.shape[0]
        if self.gain_design.topology.directed and np.count_nonzero(W - np.diag(np.diag(W))) == 0:
            return np.diag(W).copy()
        return np.ones(n)

    # ------------------------------------------------------------------ JSON
    def to_dict(self) -> dict:
        """JSON-serialisable dictionary (non-finite numbers become ``None``)."""
        return _serial.to_dict(
            self,
            finite=True,
            omit_default=("graph_weighting",),
            extra={
                "alpha_per_second": self.alpha_per_second,
                "gamma_per_second": self.gamma_per_second,
            },
        )

    @classmethod
    def from_dict(cls, data: dict) -> TriggeringDesign:
        """Inverse of :meth:`to_dict`; the certificate is re-checked, never trusted.

        Raises
        ------
        SerializationError
            Bad data, or a certificate the numpy re-check of
            :func:`platoon_design.triggering._recheck.triggering_design` refuses.
        """
        from . import _recheck

        td = _serial.from_dict(cls, data, ignore=("alpha_per_second", "gamma_per_second"))
        _recheck.triggering_design(td)
        return td

    def __eq__(self, other) -> bool:
        return isinstance(other, TriggeringDesign) and self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]
