r"""Co-design on directed topologies and under partial attacks: :class:`DirectedCoDesign`.

:func:`~platoon_design.codesign.co_design` takes this route when the topology is directed
(PF, PLF, TPF, TPLF, any digraph with a spanning tree from the leader) or the gain attack
overwrites a few followers only (any topology). The modal certificate of the undirected
route does not apply there: a directed ``H`` has no orthonormal eigenbasis, and a partial
attack couples the modes.

Which certificate
-----------------
The per-vehicle S-procedure of :func:`~platoon_design.triggering.design_triggering`
(``certificate="lmi"``, ``objective="max_sigma"``, static rule (21)) on the **whole** error
system ``ζ = [δ; e] ∈ R^{2nN}`` with the gain design's graph weighting
``V = δᵀ(Π ⊗ P)δ`` (``Π = I`` on an undirected topology, ``diag(ε^{2·pos_i})`` on an
acyclic digraph, a dense well-conditioned ``Π`` with a cycle (chosen by an SDP,
:mod:`platoon_design.triggering._graph_weight`); :attr:`TriggeringDesign.graph_weights`)
and one multiplier per follower and rate:

``Fᵀ(Π⊗P)F − ρ·diag(Π⊗P, 0) + Σ_i τ_i(σ G_iᵀG_i − E_iᵀE_i) ⪯ 0``, ``τ_i ≥ 0``,

``ρ = 1 − α`` with the nominal gain, ``ρ = 1 + γ`` with the attacked gain ``K_g`` on the
targeted followers (``F = [I⊗A − (I⊗B)blkdiag(K_i)(H⊗I), −(I⊗B)blkdiag(K_i)(H⊗I)]``), one
``P`` for both. It is one dense ``2nN×2nN`` block per rate and bisection step, so each
solve grows polynomially in ``n·N`` (``n·N ≤ 96``; beyond it ``ResourceLimitError`` before
anything is solved); the ``N`` multipliers are its only per-vehicle unknowns. On a directed
topology the searches run on the numpy barrier method of
:mod:`platoon_design.codesign._directed_search` (per Newton step ``O(k³)`` for the
``k = 2nN`` block, where a conic solver's KKT system on the block's ``k(k+1)/2`` entries
costs ``O(k⁶)``), ``σ`` bisected to a relative ``10⁻³``, the rates to ``10⁻³``; a partial
attack on an undirected topology keeps :func:`design_triggering` (Clarabel).
``tests/codesign/test_codesign_directed.py`` times it at ``N = 3`` and the 8-follower PLF
lag config (``examples/configs/codesign_plf_lag.toml``) is the
larger measured case.

The search
----------
Candidate gains are :func:`~platoon_design.design_gains` on the topology itself (the
Riccati route at its optimal ``ξ``), then its ``method="lmi"`` design, then the Riccati
route at ``ξ`` moved towards and away from the edge of its window
(``1 − ξ = (1 − ξ₀)·c``, ``c`` in ``0.5, 2, 0.25, 4``), ``candidates`` of them (a design
the gain route refuses is skipped and recorded). Each is certified with the largest static
``σ`` of :func:`design_triggering`; the certified designs meeting ``min_sigma``,
``required_decay`` and the required budget are simulated at their ``σ`` (the ranking
scenarios of :func:`co_design`) and ranked: ``"max_sigma"`` by ``σ``, ``"max_budget"`` by
the certified budget, ``"min_broadcasts"`` by the simulated broadcasts. **The certificate
decides admissibility; the simulator ranks.**

The result re-checks itself on construction (so also in :meth:`DirectedCoDesign.from_dict`):
:func:`dense_recheck` rebuilds the full closed loop from the topology, the model, ``K`` and
the attack in numpy and evaluates the LMI above with the returned ``P``, ``Π`` and
multipliers at the stated rates (a congruence by ``diag(√Π_ii)`` keeps it well scaled on an
acyclic digraph); a failure raises :class:`~platoon_design.errors.InfeasibleDesignError`
(``condition="certificate re-check"``) when built and
:class:`~platoon_design.errors.SerializationError` when read.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from .. import _serial, _support
from ..attacks import GainAttack
from ..errors import (
    InfeasibleDesignError,
    NotSupportedError,
    PlatoonDesignError,
    SerializationError,
)
from ..model import PlatoonModel
from ..topology import Topology
from . import _directed_search

__all__ = ["MAX_DENSE_STATES", "DirectedCoDesign", "dense_recheck", "directed_route"]

#: Largest ``n·N`` of the dense graph-weighted S-procedure: the support matrix's size limit
#: of this route (:data:`platoon_design._support._LIMITS`).
MAX_DENSE_STATES = _support.size_limit("co_design", "acyclic directed", "none").limit

#: ``1 − ξ`` factors of the Riccati candidates after the first two (module docstring).
_XI_FACTORS = (0.5, 2.0, 0.25, 4.0)

#: Largest relative eigenvalue of the re-checked LMI that counts as ``⪯ 0``.
_RECHECK_TOL = 0.0


def directed_route(topology, attack) -> bool:
    """Whether :func:`co_design` takes this module's route (directed ``H`` or partial attack)."""
    if not isinstance(topology, Topology):
        return False
    if topology.directed:
        return True
    return attack is not None and not bool(attack.target_mask(topology.n).all())


def check_size(topology: Topology, model: PlatoonModel, attack=None) -> None:
    """``ResourceLimitError`` beyond the support matrix's size limit of this route
    (``n·N`` > :data:`MAX_DENSE_STATES`; :func:`platoon_design._support.require_within_limits`)."""
    _support.require_within_limits("co_design", topology, model, attack=attack)


# ---------------------------------------------------------------------------- re-check
def _scaled_H(H: np.ndarray, Pi: np.ndarray):
    """``(Ĥ, c, diagonal)``: for a diagonal ``Π = diag(c²)`` the congruent ``Ĥ_ij = H_ij c_i/c_j``;
    for a dense ``Π`` the plain ``H`` (the LMI is then evaluated in the original coordinates)."""
    off = Pi - np.diag(np.diag(Pi))
    if np.count_nonzero(off) == 0:
        d = np.diag(Pi)
        if not np.all(d > 0):
            return None, None, True
        logc = 0.5 * np.log(d)
        ratio = np.where(H != 0, np.exp(np.clip(logc[:, None] - logc[None, :], -700, 700)), 0.0)
        return H * ratio, np.ones_like(d), True
    return H, None, False


def _lmi_max_eig(A, B, Kstack, Hh, P, Pi_w, kap, sigma, rate) -> float:
    """Largest eigenvalue of the S-procedure LMI (relative to its norm), dense numpy."""
    N, nx = Hh.shape[0], A.shape[0]
    # (I⊗B)·blkdiag(K_i)·(Ĥ⊗I): row block i is B K_i Σ_j Ĥ_ij (·)_j
    BK = np.einsum("ab,ibc->iac", B, Kstack)  # (N, n, n)
    HK = np.einsum("ij,iac->iajc", Hh, BK).reshape(N * nx, N * nx)
    F = np.hstack([np.kron(np.eye(N), A) - HK, -HK])
    W = np.kron(Pi_w, P)
    M = F.T @ W @ F
    M[: N * nx, : N * nx] -= rate * W
    G = np.hstack([np.kron(Hh, np.eye(nx))] * 2)  # q̂ = −G ζ (sign irrelevant)
    M += sigma * (G.T @ (np.kron(np.diag(kap), np.eye(nx)) @ G))
    M[N * nx :, N * nx :] -= np.kron(np.diag(kap), np.eye(nx))
    M = 0.5 * (M + M.T)
    if sigma == 0:  # the trigger set is e = 0 (broadcast every step): the δ block alone
        M = M[: N * nx, : N * nx]
    ev = np.linalg.eigvalsh(M)
    scale = max(float(np.max(np.abs(ev))), 1e-300)
    return float(ev[-1] / scale)


def dense_recheck(topology, model, K, attack, design) -> dict:
    """The independent dense check of a directed / partial-attack co-design certificate.

    Rebuilds ``F`` of the full closed loop from ``topology.H``, the model's ``A``, ``B``,
    ``K`` and (with an attack) ``K_g`` on the targeted followers, and evaluates the
    S-procedure LMI of the module docstring with ``design``'s ``P``, graph weighting
    ``Π``, multipliers (``τ_i = w_i κ_i``) and rates, by ``numpy.linalg.eigvalsh``.

    Parameters
    ----------
    topology : Topology
    model : PlatoonModel
    K : ndarray (1, n)
    attack : GainAttack or None
    design : TriggeringDesign
        The certificate (``certificate="lmi"``, static).

    Returns
    -------
    dict
        ``decay_max_eig``, ``growth_max_eig`` (``None`` without attack), relative
        (negative: holds), ``P_min_eig``, ``multipliers_ok``, ``rates_ok``, ``budget_ok``,
        ``size`` (``2nN``) and ``holds``.

    Examples
    --------
    >>> from platoon_design import Topology, design_gains
    >>> from platoon_design.triggering import design_triggering
    >>> top = Topology.predecessor_following(3)
    >>> td = design_triggering(design_gains(top), attack=None, sigma=1e-3)
    >>> dense_recheck(top, td.gain_design.model, td.K, None, td)["holds"]
    True
    """
    from ..triggering.limits import _attacked_gain, budget_bound

    A = np.asarray(model.A, dtype=float)
    B = np.asarray(model.B, dtype=float)
    nx, N = A.shape[0], topology.n
    K = np.asarray(K, dtype=float).reshape(B.shape[1], nx)
    P = np.asarray(design.P, dtype=float)
    Pi = np.asarray(design.graph_weights, dtype=float)
    w = np.asarray(design.multiplier_weights, dtype=float)
    H = np.asarray(topology.H, dtype=float)
    Hh, _, diagonal = _scaled_H(H, Pi)
    out = {"size": 2 * nx * N}
    if Hh is None:
        out.update(decay_max_eig=math.inf, growth_max_eig=None, holds=False)
        return out
    # diagonal Π: the congruence by diag(c) turns Π ⊗ P into I ⊗ P and τ_i = Π_ii κ_i into κ_i
    Pi_w = np.eye(N) if diagonal else Pi
    tau_of = (lambda kap: np.asarray(kap, dtype=float)) if diagonal else (lambda kap: w * kap)
    sigma, alpha, gamma = float(design.sigma), float(design.alpha), design.gamma
    kap_d = np.asarray(design.multipliers_decay, dtype=float).ravel()
    Kn = np.broadcast_to(K, (N, *K.shape))
    out["decay_max_eig"] = _lmi_max_eig(A, B, Kn, Hh, P, Pi_w, tau_of(kap_d), sigma, 1 - alpha)
    out["growth_max_eig"] = None
    kaps = [kap_d]
    if attack is not None:
        if gamma is None or design.multipliers_growth is None:
            out.update(growth_max_eig=math.inf, holds=False)
            return out
        kap_g = np.asarray(design.multipliers_growth, dtype=float).ravel()
        mask = attack.target_mask(N)
        Ka = np.where(mask[:, None, None], _attacked_gain(attack, K)[None], Kn)
        out["growth_max_eig"] = _lmi_max_eig(
            A, B, Ka, Hh, P, Pi_w, tau_of(kap_g), sigma, 1 + float(gamma)
        )
        kaps.append(kap_g)
    out["P_min_eig"] = float(np.linalg.eigvalsh(0.5 * (P + P.T))[0])
    out["multipliers_ok"] = bool(all(k.size == N and np.all(k >= 0) for k in kaps))
    out["rates_ok"] = bool(0 < alpha < 1 and (gamma is None or gamma > -1))
    b = design.budget
    out["budget_ok"] = bool(
        b is None or gamma is None or (out["rates_ok"] and b <= budget_bound(alpha, gamma) * 1.0)
    )
    out["holds"] = bool(
        out["decay_max_eig"] < _RECHECK_TOL
        and (attack is None or out["growth_max_eig"] < _RECHECK_TOL)
        and out["P_min_eig"] > 0
        and out["multipliers_ok"]
        and out["rates_ok"]
        and out["budget_ok"]
    )
    return out


def _failures(rc: dict) -> list[str]:
    names = ("decay_max_eig", "growth_max_eig")
    bad = [f"{k}={rc[k]:.3e}" for k in names if rc.get(k) is not None and not rc[k] < 0]
    bad += [k for k in ("multipliers_ok", "rates_ok", "budget_ok") if rc.get(k) is False]
    if rc.get("P_min_eig", 1.0) <= 0:
        bad.append(f"P_min_eig={rc['P_min_eig']:.3e}")
    return bad or ["re-check failed"]


# ---------------------------------------------------------------------------- result
@dataclass(frozen=True, eq=False)
class DirectedCoDesign:
    """A co-designed gain and static trigger on a directed topology or under a partial attack.

    Attributes
    ----------
    objective : str
    topology : Topology
    K : ndarray (1, n)
        Gain of every follower.
    attack : GainAttack or None
        The attack the growth ``γ`` is certified for (its ``targets``: the compromised followers).
    sigma, alpha, gamma, budget : float
        Certified static threshold (21), decay per safe step, growth per attacked step and
        affected fraction (those of ``design``).
    gain_decay : float
        The gain design's certified decay per step (broadcast every step).
    required_budget : float or None
    covered : bool or None
        ``budget > required_budget``.
    broadcasts, consensus_time : dict
        Ranking simulations at the certified ``σ`` (as :class:`CoDesign`).
    design : TriggeringDesign
        The certificate: graph-weighted per-vehicle S-procedure (module docstring).
    recheck : dict
        :func:`dense_recheck` (recomputed on construction; a stored one is ignored).
    search : dict
        Candidates tried, their certified figures and broadcasts, timings (s).
    scheme : str
        ``"static"``.
    model : PlatoonModel
    """

    objective: str
    topology: Topology = field(repr=False)
    K: np.ndarray
    attack: GainAttack | None
    sigma: float
    alpha: float
    gamma: float | None
    budget: float | None
    gain_decay: float
    required_budget: float | None
    covered: bool | None
    broadcasts: dict
    consensus_time: dict
    design: object = field(repr=False)
    search: dict = field(repr=False)
    recheck: dict = field(default_factory=dict, repr=False)
    scheme: str = "static"
    model: PlatoonModel | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        from ..triggering import TriggeringDesign

        d = self.design
        if not isinstance(d, TriggeringDesign) or d.certificate != "lmi" or not d.sound:
            raise InfeasibleDesignError(
                "DirectedCoDesign: design must be a sound TriggeringDesign (certificate='lmi')",
                condition="certificate re-check",
            )
        model = d.gain_design.model if self.model is None else self.model
        object.__setattr__(self, "model", model)
        K = np.asarray(self.K, dtype=float).reshape(1, -1)
        object.__setattr__(self, "K", K)
        why = None
        if d.scheme != "static" or self.scheme != "static":
            why = "the route certifies the static rule (21) only"
        elif d.gain_design.topology.to_dict() != self.topology.to_dict():
            why = "the certificate is for another topology"
        elif not np.array_equal(np.asarray(d.K, dtype=float).reshape(K.shape), K):
            why = "K is not the gain of the certificate"
        elif (d.attack is None) != (self.attack is None) or (
            d.attack is not None and d.attack.to_dict() != self.attack.to_dict()
        ):
            why = "the certificate is for another attack"
        elif d.gain_design.model.to_dict() != model.to_dict():
            why = "the certificate is for another vehicle model"
        else:
            for name in ("sigma", "alpha", "gamma", "budget"):
                a, b = getattr(self, name), getattr(d, name)
                if (a is None) != (b is None) or (a is not None and a != b):
                    why = f"{name}={a!r} is not the certificate's {b!r}"
                    break
            if why is None and self.required_budget is not None:
                cov = self.budget is not None and self.budget > self.required_budget
                if self.covered is not cov:
                    why = f"covered={self.covered!r}, but budget > required is {cov}"
        if why is None:
            rc = dense_recheck(self.topology, model, K, self.attack, d)
            object.__setattr__(self, "recheck", rc)
            if not rc["holds"]:
                why = "the dense numpy re-check refutes it: " + ", ".join(_failures(rc))
        if why is not None:
            raise InfeasibleDesignError(
                f"DirectedCoDesign: {why}", condition="certificate re-check"
            )

    @property
    def certificate(self):
        """The certificate (``design``)."""
        return self.design

    @property
    def time_limit_reached(self) -> bool:
        return False

    def __repr__(self) -> str:
        def f(v):
            return "None" if v is None else f"{v:.6g}"

        top = self.topology
        b = ", ".join(f"{k}={v:.1f}" for k, v in self.broadcasts.items())
        kind = "directed" if top.directed else "undirected"
        att = "none" if self.attack is None else f"targets={self.attack.targets or 'all'}"
        return (
            f"DirectedCoDesign(objective={self.objective!r}, N={top.n} ({kind}), "
            f"K=[{', '.join(f'{k:.4g}' for k in np.ravel(self.K))}], attack={att}, "
            f"sigma={f(self.sigma)}, alpha={f(self.alpha)}, gamma={f(self.gamma)}, "
            f"budget={f(self.budget)}, broadcasts/vehicle: {b}, certificate: graph-weighted "
            f"per-vehicle S-procedure, dense {self.recheck.get('size')}x{self.recheck.get('size')})"
        )

    def to_dict(self) -> dict:
        """JSON-serialisable dictionary (``"kind": "directed"`` tells :meth:`CoDesign.from_dict`)."""
        out = _serial.to_dict(self, finite=True, omit_default=("model",))
        out.pop("recheck", None)
        return {"kind": "directed", **out}

    @classmethod
    def from_dict(cls, data) -> DirectedCoDesign:
        """Inverse of :meth:`to_dict`; the certificate is re-checked (its own
        :meth:`TriggeringDesign.from_dict` and :func:`dense_recheck`), never trusted.

        Raises
        ------
        SerializationError
            Bad data or a certificate the re-check refutes.
        """
        from ..triggering import TriggeringDesign

        if not isinstance(data, Mapping):
            raise SerializationError(
                f"DirectedCoDesign.from_dict expects a mapping, got {type(data).__name__}"
            )
        d = {k: v for k, v in data.items() if k not in ("kind", "recheck")}
        ct = d.get("consensus_time")
        if isinstance(ct, Mapping):
            d["consensus_time"] = {k: (math.nan if v is None else v) for k, v in ct.items()}
        try:
            design = TriggeringDesign.from_dict(d.pop("design"))
            top = Topology.from_dict(d.pop("topology"))
            model = d.pop("model", None)
            model = None if model is None else PlatoonModel.from_dict(model)
            att = d.pop("attack", None)
            att = None if att is None else GainAttack.from_dict(att)
            return cls(
                topology=top, design=design, model=model, attack=att,
                K=np.asarray(d.pop("K"), dtype=float), **d,
            )  # fmt: skip
        except SerializationError:
            raise
        except KeyError as exc:
            raise SerializationError(f"DirectedCoDesign.from_dict: missing key {exc}") from None
        except (PlatoonDesignError, TypeError, ValueError) as exc:
            raise SerializationError(
                f"DirectedCoDesign.from_dict: the stored design is refused: {exc}"
            ) from exc

    def __eq__(self, other) -> bool:
        return isinstance(other, DirectedCoDesign) and self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]

    @property
    def trigger(self):
        """The certified rule (:class:`~platoon_design.simulation.StaticTrigger`)."""
        from ..simulation import StaticTrigger

        return StaticTrigger(self.sigma)


# ---------------------------------------------------------------------------- the route
def _candidate_designs(top, model, count, solver, wanted=None):
    """Up to ``count`` gain designs (module docstring), with the refusals recorded.

    ``wanted`` (rows of given gains): only the designs whose ``K`` is one of them, the
    generation stopping once each is found."""
    from ..gains.synthesis import design_gains

    out, skipped, found, errors = [], [], set(), []

    def add(label, **kw):
        try:
            gd = design_gains(top, model, solver=solver, **kw)
        except (PlatoonDesignError, ValueError) as exc:
            skipped.append({"gain": label, "reason": f"{type(exc).__name__}: {exc}"[:300]})
            errors.append(exc)
            return None
        if wanted is None:
            out.append((label, gd))
        else:
            hit = [
                k
                for k, r in enumerate(wanted)
                if np.allclose(np.ravel(gd.K), r, rtol=1e-9, atol=1e-12)
            ]
            if hit:
                found.update(hit)
                out.append((label, gd))
        return gd

    def done():
        if wanted is None:
            return len(out) >= count
        return len(found) == len(wanted) or len(out) >= count

    first = add("riccati")
    if not done():
        add("lmi", method="lmi")
    xi0 = None if first is None else first.xi
    for c in _XI_FACTORS:
        if done() or xi0 is None:
            break
        xi = 1.0 - (1.0 - xi0) * c
        if 0 < xi < 1:
            add(f"riccati xi={xi:.8g}", xi=xi)
    if not out and wanted is None and errors:
        raise errors[0]  # every candidate refused: the gain design's own (typed) error
    return out[:count], skipped


def _certify(gd, attack, solver):
    """The certificate of one candidate: the largest static ``σ`` of :func:`design_triggering`.

    A directed topology takes :func:`._directed_search.certify_max_sigma` (the same LMI and
    searches on the barrier solver, the same order: decay-only ``σ*``, then the joint
    certificate at it, the joint LMI's own largest ``σ`` below it when that fails). A partial
    attack on an undirected topology: the decay-only largest ``σ*`` first, then the joint
    decay/growth certificate at ``σ*`` (``objective="max_decay"``): the joint LMI contains the decay LMI,
    so no larger ``σ`` is certified with the attack, and at ``σ*`` a finite ``γ`` exists
    whenever the joint search would have found one there. This is the joint search's
    answer (same ``σ`` grid) at about a third of its solves (measured on PF/PLF(5), Euler,
    ZOH and lag: 80 solves instead of 255, same ``σ``, ``α`` within 0.2%); when the joint
    LMI fails at ``σ*``, the joint ``max_sigma`` search decides.
    """
    from ..triggering import design_triggering

    if gd.topology.directed:  # the barrier solver and the bracketed σ search
        return _directed_search.certify_max_sigma(gd, attack, solver)
    if attack is None:
        return design_triggering(gd, attack=None, objective="max_sigma", solver=solver)
    # the joint search's multipliers (per-vehicle: a directed H or a partial attack)
    td0 = design_triggering(
        gd, attack=None, objective="max_sigma", solver=solver, multipliers="per_vehicle"
    )
    try:
        return design_triggering(gd, attack=attack, sigma=td0.sigma, solver=solver)
    except InfeasibleDesignError:
        return design_triggering(gd, attack=attack, objective="max_sigma", solver=solver)


def run(top, setup, *, r_req, candidates, timings, gain=None) -> DirectedCoDesign:
    """The directed / partial-attack route of :func:`co_design` (module docstring)."""
    import time

    from .rank import _mean, _run

    check_size(top, setup.model, setup.attack)
    t0 = time.perf_counter()
    wanted = None
    if gain is not None:
        wanted = np.asarray(gain, dtype=float).reshape(-1, setup.model.n_states)
    gds, skipped = _candidate_designs(top, setup.model, candidates, setup.solver, wanted)
    if not gds:
        raise NotSupportedError(
            "co_design on a directed topology or under a partial attack (the graph-weighted "
            "S-procedure route) takes gain= only as a selection among its design_gains "
            "candidates (each carries the weighting Π its certificate needs); none matches "
            f"{wanted.tolist()}: give gain=None, or design_gains(topology, model).K"
        )
    timings["gains"] = time.perf_counter() - t0
    tried, ok = [], []
    t0 = time.perf_counter()
    for label, gd in gds:
        row = {"gain": label, "K": np.ravel(gd.K).tolist()}
        try:
            td = _certify(gd, setup.attack, setup.solver)
        except InfeasibleDesignError as exc:
            row["refused"] = f"{exc}"[:300]
            tried.append(row)
            continue
        row.update(sigma=td.sigma, alpha=td.alpha, gamma=td.gamma, budget=td.budget)
        admissible = (
            td.sigma >= setup.min_sigma
            and td.alpha >= setup.required_decay
            and (r_req is None or (td.budget is not None and td.budget > r_req))
        )
        row["admissible"] = bool(admissible)
        tried.append(row)
        if admissible:
            ok.append((row, gd, td))
    timings["certify"] = time.perf_counter() - t0
    if not ok:
        best = max((r.get("budget") or 0.0 for r in tried if "sigma" in r), default=None)
        raise InfeasibleDesignError(
            f"co_design: none of the {len(gds)} candidate gains certifies the requirements "
            f"(min_sigma={setup.min_sigma}, required_decay={setup.required_decay}, "
            f"required budget={r_req}) with the graph-weighted per-vehicle S-procedure; "
            f"tried: {tried}",
            condition=setup.what,
            details={"best_budget": best},
        )
    t0 = time.perf_counter()
    scored = []
    for row, gd, td in ok:
        b, ct = _run(top, gd.K, float(td.sigma), setup)
        row.update(broadcasts=b, consensus_time=ct)
        scored.append((row, gd, td, b, ct))
    timings["simulate"] = time.perf_counter() - t0
    key = {
        "max_sigma": lambda s: -s[2].sigma,
        "max_budget": lambda s: -(s[2].budget if s[2].budget is not None else 0.0),
        "min_broadcasts": lambda s: _mean(s[3]),
    }[setup.objective]
    scored.sort(key=key)
    row, gd, td, b, ct = scored[0]
    return DirectedCoDesign(
        objective=setup.objective,
        topology=top,
        K=np.asarray(gd.K, dtype=float).reshape(1, -1),
        attack=setup.attack,
        sigma=td.sigma,
        alpha=td.alpha,
        gamma=td.gamma,
        budget=td.budget,
        gain_decay=float(gd.decay_rate),
        required_budget=r_req,
        covered=None if r_req is None else bool(td.budget is not None and td.budget > r_req),
        broadcasts=b,
        consensus_time=ct,
        design=td,
        search={"route": "directed", "candidates": tried, "skipped": skipped,
                "winner": row["gain"], "timings": dict(timings)},
        model=setup.model,
    )  # fmt: skip


def refuse_options(*, scheme, hold, given_topology) -> None:
    """Options of the modal route that this route does not take (typed, by name)."""
    why = None
    if given_topology is None:
        why = "topology_or_limits: give a Topology (the limits search returns undirected ones)"
    elif scheme != "static":
        why = "scheme='dynamic': it certifies the static rule (21)"
    if why is not None:
        raise NotSupportedError(
            "co_design on a directed topology or under a partial attack (the graph-weighted "
            f"S-procedure route) does not take {why}"
        )
    del hold
