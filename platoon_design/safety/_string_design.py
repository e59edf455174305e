"""What :func:`platoon_design.safety.design_string_stable` returns: :class:`StringStableDesign`.

The gain with its string-stability (KYP) and decay certificates and its input bound, re-checked
with numpy on construction and when read from JSON; the input link of one follower its KYP
certificate is taken on. Conventions as in :mod:`platoon_design.safety.synthesis`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import _serial
from .._checks import check_choice, check_real
from ..errors import InfeasibleDesignError
from ..model import PlatoonModel
from ..topology import Topology
from ._bounds import check_decay, input_bound
from ._kyp import KYPCertificate
from ._loop import FEEDFORWARD, SPACING, ErrorSystem
from .analysis import error_system

#: Relative slack of a stored bound against its recomputation on load.
_RTOL = 1e-9


#: Largest slack of "string stable" (``sup |Γ| ≤ 1 + tolerance``) a design may carry.
_MAX_TOLERANCE = 0.05


# ------------------------------------------------------------------------------- the result
def _system(design) -> ErrorSystem:
    return error_system(
        design.topology,
        design.model,
        design.K,
        headway=design.headway,
        feedforward=design.feedforward,
        delay_steps=design.delay_steps,
        filtered=design.filtered,
        spacing=design.spacing,
    )


@dataclass(frozen=True, eq=False)
class StringStableDesign(_serial.Record):
    """A string-stable controller with its certificates (:func:`design_string_stable`).

    Duck-types :class:`~platoon_design.GainDesign` for
    :func:`~platoon_design.safety.string_stability` (``topology``, ``model``, ``K``) and carries
    its spacing policy (``headway``, ``feedforward``, ``delay_steps``, ``filtered``). Every
    certificate is re-checked with numpy on construction; a failed re-check raises
    :class:`~platoon_design.errors.InfeasibleDesignError` and no object exists.

    Attributes
    ----------
    topology : Topology
    model : PlatoonModel
    K : ndarray, shape (1, n)
    headway : float
        Time headway ``h`` (s).
    feedforward : str
    delay_steps : int
    filtered : bool
    decay : float
        Certified rate ``ρ̄``: ``AᵀPA − ρ̄²P ≺ 0`` on the error system of the string.
    lyapunov : ndarray
        ``P``.
    link_certificate : KYPCertificate
        KYP certificate of the worst *input* link ``|U_j| ≤ γ|U_{j−1}|`` (``U_0 = w``),
        ``γ ≤ 1 + tolerance`` (module docstring: for PF it is the spacing link ``j + 1``).
    link_peak : float
        The swept worst input-link peak (``≤ link_certificate.gamma``).
    worst_link : int
        ``j`` of the certified input link.
    spacing_link_peak : float
        The swept worst spacing link ``sup |T_i/T_{i−1}|``, ``i ≥ 2`` (``≤ 1 + tolerance``).
    tolerance : float
    initial_radius, leader_accel : float
        ``r₀`` and ``w̄`` of the input bound.
    input_bounds : ndarray, shape (N,)
        Certified ``sup_t |u_i(t)|`` per follower (module docstring).
    headway_probes : tuple of (float, bool)
        The headways tried by the bisection and whether a certified gain was found
        (empty when the headway was given).
    spacing : str
        Desired gap to a non-adjacent neighbour (:func:`~platoon_design.safety.error_system`).
    """

    topology: Topology
    model: PlatoonModel
    K: np.ndarray
    headway: float
    feedforward: str
    delay_steps: int
    filtered: bool
    decay: float
    lyapunov: np.ndarray = field(repr=False)
    link_certificate: KYPCertificate = field(repr=False)
    link_peak: float
    worst_link: int
    spacing_link_peak: float
    tolerance: float
    initial_radius: float
    leader_accel: float
    input_bounds: np.ndarray = field(repr=False)
    headway_probes: tuple[tuple[float, bool], ...] = ()
    spacing: str = "cumulative"

    def __post_init__(self) -> None:
        K = np.asarray(self.K, dtype=float).reshape(1, -1)
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "lyapunov", np.asarray(self.lyapunov, dtype=float))
        object.__setattr__(self, "input_bounds", np.asarray(self.input_bounds, dtype=float))
        check_choice("feedforward", self.feedforward, FEEDFORWARD)
        check_choice("spacing", self.spacing, SPACING)
        check_real("tolerance", self.tolerance, low=0.0, high=_MAX_TOLERANCE)
        system = _system(self)
        check_decay(system.A, self.lyapunov, self.decay)
        self._check_link(system)
        bound, _, _ = input_bound(
            system,
            self.lyapunov,
            self.decay,
            initial_radius=self.initial_radius,
            leader_accel=self.leader_accel,
        )
        ok = self.input_bounds.shape == bound.shape and np.all(
            self.input_bounds >= bound * (1 - _RTOL)
        )
        if not ok:
            raise InfeasibleDesignError(
                "input bound fails its numpy re-check: the stored bounds "
                f"{np.round(self.input_bounds, 6).tolist()} are below the certified "
                f"{np.round(bound, 6).tolist()}",
                condition="input-bound re-check",
            )

    def _check_link(self, system: ErrorSystem) -> None:
        c = self.link_certificate
        j = self.worst_link
        N = system.n
        if not 1 <= j <= N:
            raise InfeasibleDesignError(
                f"worst_link must be in [1, {N}], got {j}", condition="KYP re-check"
            )
        sub, F1, F2 = _input_link(system, j, self.topology.is_lower_triangular)
        same = (
            c.A.shape == sub.A.shape
            and np.allclose(c.A, sub.A, rtol=0, atol=1e-12)
            and np.allclose(np.ravel(c.B), sub.B[:, 0], rtol=0, atol=1e-12)
            and np.allclose(c.F1, F1, rtol=0, atol=1e-12)
            and np.allclose(c.F2, F2, rtol=0, atol=1e-12)
        )
        if not same:
            raise InfeasibleDesignError(
                f"the KYP certificate is not the one of input link {j} of this design's error "
                "system",
                condition="KYP re-check",
            )
        if not c.gamma <= 1.0 + self.tolerance:
            raise InfeasibleDesignError(
                f"input link {j}: certified gamma = {c.gamma:.8g} > 1 + tolerance; not string "
                "stable",
                condition="string stability",
            )
        if not c.gamma >= self.link_peak * (1 - 1e-6):
            raise InfeasibleDesignError(
                f"input link {j}: certificate {c.gamma:.8g} below the swept peak "
                f"{self.link_peak:.8g}",
                condition="KYP re-check",
            )
        if not self.spacing_link_peak <= 1.0 + self.tolerance:
            raise InfeasibleDesignError(
                f"spacing links: swept peak {self.spacing_link_peak:.8g} > 1 + tolerance",
                condition="string stability",
            )

    @property
    def max_input(self) -> float:
        """``max_i`` of :attr:`input_bounds`."""
        return float(self.input_bounds.max())

    def __repr__(self) -> str:
        k = ", ".join(f"{v:.4g}" for v in self.K.ravel())
        return (
            f"StringStableDesign(n={self.topology.n}, K=[{k}], headway={self.headway:g}, "
            f"feedforward={self.feedforward!r}, delay_steps={self.delay_steps}, "
            f"filtered={self.filtered}, decay={self.decay:.6g}, "
            f"link_gamma={self.link_certificate.gamma:.6g}, max_input={self.max_input:.4g})"
        )


def _input_link(system: ErrorSystem, j: int, lower_triangular: bool):
    """The system and outputs of the input link ``|U_j| ≤ γ |U_{j−1}|`` (``U_0 = w``)."""
    sub = system.truncated(j) if lower_triangular else system
    F1 = np.r_[sub.Cu[j - 1], sub.Du[j - 1]]
    if j == 1:
        F2 = np.r_[np.zeros(sub.n_states), 1.0]
    else:
        F2 = np.r_[sub.Cu[j - 2], sub.Du[j - 2]]
    return sub, F1, F2
