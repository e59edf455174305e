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
from . import _freq
from ._bounds import check_block_decay, check_decay, input_bound
from ._chain_bounds import chain_input_bound, is_shift_invariant
from ._kyp import KYPCertificate
from ._loop import FEEDFORWARD, SPACING, ErrorSystem
from .analysis import error_system, plf_family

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
    lyapunov : ndarray or None
        ``P`` (dense route), or ``None`` for the structured route of a long predecessor
        string (:mod:`~platoon_design.safety.synthesis`): then ``P = S P̃ S`` with
        ``S = diag(decay_weight^pos)`` and ``P̃ = blockdiag(decay_blocks, decay_shared)``
        (:func:`~platoon_design.safety._bounds.block_decay`), and the input bound is that of
        :mod:`~platoon_design.safety._chain_bounds`.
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
    decay_weight : float or None
        Structured route only: the weight of the block certificate.
    decay_blocks : ndarray or None, shape (N, nv, nv)
        Structured route only: the followers' blocks ``P_b``.
    decay_shared : ndarray or None
        Structured route only: the block of the shared (leader) states.
    leader_weight : float or None
        The leader weight ``ε`` of a weighted predecessor–leader-following design
        (``leader_weight=`` of :func:`~platoon_design.safety.design_string_stable`); checked
        to be the topology's (``Topology.predecessor_leader_following(n, r=r,
        leader_weight=ε)``). ``None``: the topology as given.
    weight_probes : tuple of (float, bool)
        The weights tried by ``leader_weight="search"`` and whether a certified design was
        found; ``leader_weight`` is the largest certified one (checked).
    """

    topology: Topology
    model: PlatoonModel
    K: np.ndarray
    headway: float
    feedforward: str
    delay_steps: int
    filtered: bool
    decay: float
    lyapunov: np.ndarray | None = field(repr=False)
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
    decay_weight: float | None = None
    decay_blocks: np.ndarray | None = field(default=None, repr=False)
    decay_shared: np.ndarray | None = field(default=None, repr=False)
    leader_weight: float | None = None
    weight_probes: tuple[tuple[float, bool], ...] = ()

    def __post_init__(self) -> None:
        K = np.asarray(self.K, dtype=float).reshape(1, -1)
        object.__setattr__(self, "K", K)
        for name in ("lyapunov", "decay_blocks", "decay_shared"):
            value = getattr(self, name)
            if value is not None:
                value = np.asarray(value, dtype=float)
                if name == "decay_shared" and value.size == 0:
                    value = np.zeros((0, 0))  # JSON writes a (0, 0) block as []
                object.__setattr__(self, name, value)
        object.__setattr__(self, "input_bounds", np.asarray(self.input_bounds, dtype=float))
        check_choice("feedforward", self.feedforward, FEEDFORWARD)
        check_choice("spacing", self.spacing, SPACING)
        check_real("tolerance", self.tolerance, low=0.0, high=_MAX_TOLERANCE)
        self._check_weight()
        system = _system(self)
        bound = self._recheck_decay_and_bound(system)
        self._check_link(system)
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

    def _check_weight(self) -> None:
        """``leader_weight`` is the topology's, and the largest certified of the probes."""
        probes = tuple((float(w), bool(ok)) for w, ok in self.weight_probes)
        object.__setattr__(self, "weight_probes", probes)
        w = self.leader_weight
        if w is None:
            if probes:
                raise InfeasibleDesignError(
                    "weight_probes without a leader_weight", condition="leader weight"
                )
            return
        w = check_real("leader_weight", w, low=0.0, low_open=True)
        object.__setattr__(self, "leader_weight", w)
        family = plf_family(self.topology)
        if family is None or family[1] != w:
            raise InfeasibleDesignError(
                f"leader_weight = {w:.8g} is not the leader weight of the topology "
                f"{self.topology!r} (predecessor_leader_following(n, leader_weight=...): "
                f"{None if family is None else family[1]})",
                condition="leader weight",
            )
        ok = [p for p, good in probes if good]
        if probes and (not ok or max(ok) != w):
            raise InfeasibleDesignError(
                f"leader_weight = {w:.8g} is not the largest certified weight of its search "
                f"(certified probes: {ok})",
                condition="leader weight",
            )

    def _recheck_decay_and_bound(self, system: ErrorSystem) -> np.ndarray:
        """Re-check the decay certificate (dense or structured) and recompute the input bound."""
        blocks = (self.decay_weight, self.decay_blocks, self.decay_shared)
        if self.lyapunov is not None:
            if any(b is not None for b in blocks):
                raise InfeasibleDesignError(
                    "decay certificate: give either lyapunov or the block certificate "
                    "(decay_weight, decay_blocks, decay_shared), not both",
                    condition="decay re-check",
                )
            check_decay(system.A, self.lyapunov, self.decay)
            bound, _, _ = input_bound(
                system,
                self.lyapunov,
                self.decay,
                initial_radius=self.initial_radius,
                leader_accel=self.leader_accel,
            )
            return bound
        if any(b is None for b in blocks) or not is_shift_invariant(system):
            raise InfeasibleDesignError(
                "decay certificate: without lyapunov the design needs the block certificate "
                "(decay_weight, decay_blocks, decay_shared) of a shift-invariant predecessor "
                "string",
                condition="decay re-check",
            )
        weight = float(self.decay_weight)
        check_block_decay(system, self.decay, weight, self.decay_blocks, self.decay_shared)
        bound, _, _, _ = chain_input_bound(
            system,
            self.decay,
            weight,
            self.decay_blocks,
            self.decay_shared,
            initial_radius=self.initial_radius,
            leader_accel=self.leader_accel,
        )
        return bound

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
        # the spacing links are swept, not certified by KYP: the sweep is re-run here (on the
        # head of a shift-invariant string, whose links are one transfer), so a stored peak
        # below the true one is refused
        if N > 1:
            structured = self.lyapunov is None
            head = system.truncated(min(N, 3)) if structured else system
            _, _, links, _ = _freq.sweep(head)
            swept = float(links[1:].max())
            if not self.spacing_link_peak >= swept * (1 - 1e-6):
                raise InfeasibleDesignError(
                    f"spacing links: stored peak {self.spacing_link_peak:.8g} below the "
                    f"re-swept {swept:.8g}",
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
            f"link_gamma={self.link_certificate.gamma:.6g}, max_input={self.max_input:.4g}"
            f"{'' if self.leader_weight is None else f', leader_weight={self.leader_weight:.4g}'})"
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
