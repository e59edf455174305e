"""The result of :func:`~platoon_design.codesign.co_design`: :class:`CoDesign`."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from .. import _serial
from ..attacks import GainAttack
from ..errors import SerializationError
from ..model import PlatoonModel
from ..topology import Topology
from ..triggering.modal import ModalCertificate, ModalDynamicCertificate
from ..triggering.modal.result import _g6
from ._episode import DwellEpisodeCertificate

__all__ = ["CoDesign"]


@dataclass(frozen=True, eq=False)
class CoDesign:
    """A co-designed topology, gain and static trigger with every certificate.

    Attributes
    ----------
    objective : str
    topology : Topology
    K : ndarray (1, n)
        Gain of every follower (``n`` states of the model: ``[k_p, k_v]``, ``[k_p, k_v, k_a]``
        for the actuator-lag model).
    attacked_kv : float or None
        ``k_v`` (the velocity entry ``K[0, 1]``, the others unchanged) on attacked steps
        (``None``: no attack considered).
    sigma : float
        Certified static threshold (21).
    gain_decay : float
        Certified decay per step at ``σ = 0`` (broadcast every step), mode-dependent ``V``.
    alpha : float
        Certified decay per safe step at ``σ`` (trigger decay).
    gamma : float or None
        Certified growth per attacked step at ``σ`` (same ``V``).
    budget : float or None
        Certified affected fraction ``r`` of the one-step certificate at ``sigma`` (on the
        episode route it may be below ``required_budget``: the class is then certified by
        ``episode``, see ``covered``).
    required_budget : float or None
        The fraction the design had to exceed (from ``budget``).
    required_class : dict or None
        The attack class asked for (``DwellTime`` / ``AttackBudget`` as a dict).
    covered : bool or None
        The required class is certified: by ``episode`` when present, else
        ``budget > required_budget``.
    broadcasts : dict
        Mean broadcasts per vehicle over ``steps`` steps in each ranking scenario
        (``"no_attack"``, ``"attack"``), at the certified ``σ``.
    consensus_time : dict
        Consensus time (s) in each scenario by ``search["consensus_rule"]`` (``"stays"``: from
        then on below the tolerance; ``"first"``: the first dip; results written before the
        option existed have no entry and used ``"first"``); ``nan``: not reached.
    certificate : ModalCertificate
        The static certificate (for ``scheme="dynamic"`` the base of ``dynamic``).
    recheck : dict
        :func:`~platoon_design.triggering.modal.recheck_modal` of the certificate (full
        ``4N×4N`` matrix with ``np.kron``, or block by block beyond ``N = 60``; the worst
        admissible ``e`` searched for each sampled ``δ``). :func:`co_design` refuses a
        design whose re-check fails.
    search : dict
        What was searched: topologies, gains screened/simulated/certified, timings (s).
    scheme : {"static", "dynamic"}
        The rule chosen; ``alpha``, ``gamma``, ``budget`` and ``broadcasts`` are those of it.
    dynamic : ModalDynamicCertificate or None
        ``ρ, ϑ, θ`` and the certificate of the dynamic rule (``V = ϑσ·δᵀPδ + Σμ_i``).
    mu0 : float or None
        ``μ_i(0)`` of the dynamic rule's simulations.
    model : PlatoonModel or None
        The vehicle model the certificates are for (``None``: the paper's, ``T = 0.2``).
    episode : DwellEpisodeCertificate or None
        ``certificate="episode"``: the clock-automaton certificate of the required dwell
        class at ``sigma`` (:mod:`platoon_design.codesign._episode`); ``None`` when the class
        is certified by the one-step form (``budget > required_budget``).
    period_decay : float or None
        Certified factor of ``V`` over a period of the worst length (``a`` attacked and ``g``
        safe steps): ``episode.period_decay``. Re-checked with numpy on construction (also
        from :meth:`from_dict`); a design whose re-check fails refuses to exist.
    """

    objective: str
    topology: Topology = field(repr=False)
    K: np.ndarray
    attacked_kv: float | None
    sigma: float
    gain_decay: float
    alpha: float
    gamma: float | None
    budget: float | None
    required_budget: float | None
    required_class: dict | None = field(repr=False)
    covered: bool | None
    broadcasts: dict
    consensus_time: dict
    certificate: ModalCertificate = field(repr=False)
    recheck: dict = field(repr=False)
    search: dict = field(repr=False)
    scheme: str = "static"
    dynamic: ModalDynamicCertificate | None = field(default=None, repr=False)
    mu0: float | None = field(default=None, repr=False)
    model: PlatoonModel | None = field(default=None, repr=False)
    episode: DwellEpisodeCertificate | None = field(default=None, repr=False)
    period_decay: float | None = None

    def __post_init__(self) -> None:
        from . import _recheck

        _recheck.episode(self)

    def __repr__(self) -> str:
        f = _g6
        b = ", ".join(f"{k}={v:.1f}" for k, v in self.broadcasts.items())
        top = self.topology
        # a directed H has no lambda_max (NotSupportedError): show the largest |eigenvalue|
        lam = (
            f"lambda_max={top.lambda_max:.4g}"
            if not top.directed
            else f"max|lambda|={float(np.abs(top.eigenvalues).max()):.4g} (directed)"
        )
        return (
            f"CoDesign(objective={self.objective!r}, N={top.n}, "
            f"{lam}, K=[{', '.join(f'{k:.4g}' for k in np.ravel(self.K))}], "
            f"sigma={f(self.sigma)}, alpha={f(self.alpha)}, gamma={f(self.gamma)}, "
            f"budget={f(self.budget)}, required={f(self.required_budget)}, "
            + ("" if self.period_decay is None else f"period_decay={f(self.period_decay)}, ")
            + f"broadcasts/vehicle: {b}"
            + (", time limit reached" if self.time_limit_reached else "")
            + ")"
        )

    @property
    def time_limit_reached(self) -> bool:
        """``co_design``'s ``time_limit`` ran out: this is the best design certified by then
        (certified and re-checked like any other), not necessarily the best of the search
        (``search["time_limit"]`` says what was skipped)."""
        return bool(self.search.get("time_limit_reached", False))

    def to_dict(self) -> dict:
        return _serial.to_dict(self, finite=True, omit_default=("model", "episode", "period_decay"))

    @classmethod
    def from_dict(cls, data: dict) -> CoDesign:
        """Inverse of :meth:`to_dict`; the certificates are re-checked, never trusted.

        The JSON of a directed / partial-attack co-design (``"kind": "directed"``) is read
        as a :class:`~platoon_design.codesign.directed.DirectedCoDesign`.

        Raises
        ------
        SerializationError
            ``data`` is not a mapping, misses a key or holds a value of the wrong kind (the
            message names it), or a certificate the numpy re-check of
            :func:`platoon_design.codesign._recheck.co_design` refuses.
        """
        from . import _recheck

        if not isinstance(data, Mapping):
            raise SerializationError(
                "CoDesign.from_dict expects a mapping (as written by to_dict), got "
                f"{type(data).__name__}"
            )
        if data.get("kind") == "directed":  # written by DirectedCoDesign.to_dict
            from .directed import DirectedCoDesign

            return DirectedCoDesign.from_dict(dict(data))
        d = dict(data)
        ct = d.get("consensus_time")
        if isinstance(ct, Mapping):
            try:
                d["consensus_time"] = {
                    k: (math.nan if v is None else float(v)) for k, v in ct.items()
                }
            except (TypeError, ValueError) as exc:
                raise SerializationError(
                    f"CoDesign.from_dict: field 'consensus_time': {exc}"
                ) from None
        out = _serial.from_dict(cls, d)
        nx = 2 if out.model is None else out.model.n_states
        try:
            K = np.asarray(out.K, dtype=float).reshape(1, nx)
        except ValueError:
            raise SerializationError(
                f"CoDesign.from_dict: field 'K': expected a 1x{nx} gain (the model's "
                f"{nx} states), got shape {np.shape(out.K)}"
            ) from None
        object.__setattr__(out, "K", K)
        _recheck.co_design(out)
        return out

    def __eq__(self, other) -> bool:
        return isinstance(other, CoDesign) and self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]

    @property
    def trigger(self):
        """The certified rule (:class:`~platoon_design.simulation.StaticTrigger` or dynamic)."""
        from ..simulation import StaticTrigger

        if self.dynamic is not None:
            return self.dynamic.trigger(self.mu0)
        return StaticTrigger(self.sigma)

    def envelope(self):
        """The certified one-step envelope for :func:`~platoon_design.simulate_batch`."""
        ga = None if self.attacked_kv is None else GainAttack(attacked_kv=self.attacked_kv)
        if self.dynamic is not None:
            return self.dynamic.envelope(ga, mu0=self.mu0)
        return self.certificate.envelope(ga)
