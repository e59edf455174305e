r"""The S-procedure LMIs of the triggering certificates, compiled once per family.

The notation (``δ``, ``e``, ``ζ = [δ; e]``, ``F``, ``q̂``, the static and dynamic rules) is that of
:mod:`platoon_design.triggering.certificates`.

The S-procedure LMIs
--------------------
*Static, per-vehicle multipliers.* With ``V = δᵀ(I⊗P)δ``, ``α`` is certified when there are
``P ≻ 0`` and ``τ_i ≥ 0`` with

``Fᵀ(I⊗P)F − (1 − α)·diag(I⊗P, 0) + Σ_i τ_i(σ G_iᵀG_i − E_iᵀE_i) ⪯ 0``,

where ``E_i``, ``G_i`` pick ``e_i`` and ``q̂_i``: then ``V⁺ − (1 − α)V ≤ −Σ τ_i(σ|q̂_i|² −
|e_i|²) ≤ 0`` on ``S_σ``. The growth ``γ`` is the same with ``K_g`` and ``1 + γ``, own
multipliers, same ``P``. For conditioning ``e`` is scaled by ``√σ`` (``e = √σ ẽ``; at
``σ = 0`` the ``ẽ`` part decouples and the LMI is the nominal one) and the state is expressed
in the coordinates of the gain design's ``P`` (both are congruences: exact).

*Static, one aggregated multiplier* (``multipliers="aggregated"``): all ``τ_i = τ``, i.e. the
S-procedure for the single constraint ``Σ_i(σ|q̂_i|² − |e_i|²) ≥ 0``. It is **more
conservative** than the per-vehicle LMI (its feasible set is the slice ``τ_1 = … = τ_N``), so
its certified ``α`` is never larger and its ``γ`` never smaller; in exchange it decouples: with
``H = UΛUᵀ`` and the orthogonal change ``δ = (U⊗I_n)δ̂``, ``e = (U⊗I_n)ê`` every term is a
Kronecker product with a function of ``H``, so the ``2nN×2nN`` LMI is block diagonal with the
``2n×2n`` blocks (``n`` states per vehicle: 2 for the double integrators, 3 with actuator lag,
any ``n`` for ``PlatoonModel.from_matrices``; ``K`` is ``m×n``)

``M(λ) = F_λᵀPF_λ − (1 − α)·diag(P, 0) + τ(σλ²[I, I]ᵀ[I, I] − diag(0, I))``,
``F_λ = [A − λBK, −λBK]``, one per eigenvalue ``λ`` of ``H``.

**Endpoint lemma.** ``M(λ) ⪯ 0`` at ``λ_min(H)`` and ``λ_max(H)`` implies ``M(λ) ⪯ 0`` for
every ``λ`` in between, hence at every eigenvalue. *Proof.* ``M(λ) = M₀ + λM₁ + λ²M₂`` with
``M₂ = [BK, BK]ᵀP[BK, BK] + τσ[I, I]ᵀ[I, I] ⪰ 0`` (since ``P ⪰ 0``, ``τ ≥ 0``); for every
vector ``v``, ``vᵀM(λ)v`` is a convex quadratic in ``λ``, so its maximum over
``[λ_min, λ_max]`` is attained at an end point. The same holds for ``K_g`` and for the dynamic
rule (the multiplier bounds do not depend on ``λ``). The two end points are themselves
eigenvalues, so imposing the LMI there is exact, not a relaxation: the aggregated certificate
needs only ``λ_min`` and ``λ_max`` (banded/sparse solvers) and two ``2n×2n`` LMIs per rate,
whatever ``N``; it never builds an ``nN×nN`` matrix. It requires every follower to use the same
gain (``targets=None``, or all followers).

*Directed topologies* (issue 20.2). ``H`` is not symmetric: no orthonormal eigenbasis, so
only the per-vehicle LMI applies, with the graph-weighted ``V = δᵀ(Π ⊗ P)δ`` (``Π`` the
gain design's :class:`~platoon_design.gains.graph_certificates.GraphWeighting`, see
:func:`._graph_weight._graph_part`). For an acyclic follower graph ``Π = S²``, ``S = diag(ε^{pos_i})``, and
the congruence ``δ̃ = (S⊗I)δ``, ``ẽ = (S⊗I)e`` turns the LMI into the per-vehicle LMI above
with ``H̃ = SHS⁻¹`` (entries ``ε^{pos_i − pos_j}H_ij``, lower triangular in topological
order) and ``I ⊗ P``; the constraint of follower ``i`` scales by ``Π_ii``, so the stored
multipliers are per unit weight (``κ_i = Π_ii κ̃_i``, the dynamic rule's
``V = … + Σ Π_ii μ_i``). With a cycle ``Π`` is dense (a well-conditioned ``Π`` chosen by
an SDP with the gain design's ``P``, :func:`._graph_weight._cycle_weight`; the Schur
weighting where that SDP gives none) and the LMI is written in the coordinates
``(C ⊗ L)`` with ``Π = CᵀC``. Nothing else changes, and nothing
assumes a symmetric ``H``; the block is ``2nN×2nN`` (``n·N ≤ 96``).

*Dynamic rule.* With ``V = δᵀ(I⊗P)δ + Σ_i μ_i`` and the constraints
``c_i = μ_i/θ + σ|q̂_i|² − |e_i|² ≥ 0``, ``μ_i ≥ 0``, the S-procedure with multipliers
``τ_i ≥ 0`` on ``c_i`` gives: ``α`` is certified when
``FᵀP̄F − (1 − α)diag(P̄, 0) + Σ_i κ_i(σG_iᵀG_i − E_iᵀE_i) ⪯ 0`` with
``κ_i = ϑ + τ_i ∈ [ϑ, ϑ + θ(ρ − α)]`` (the coefficient of ``μ_i``, ``α − ρ + τ_i/θ``, must be
``≤ 0``); for the growth ``κ_i ∈ [ϑ, ϑ + θ(ρ + γ)]``. So ``α ≤ ρ`` and, compared with the static
LMI, the multipliers are confined to a band. The LMI is solved in homogeneous form
(``V ∝ δᵀP̃δ + cΣμ`` with ``tr P̃`` fixed) and reported with the ``μ`` weight 1.

Numerics
--------
For a fixed rate each LMI is solved as "maximise the margin ``t``" (always feasible, so the
interior-point method never has to prove infeasibility): ``M ⪯ −tI``, ``P̃ ⪰ tI``,
``tr P̃ = n``, ``t ≤ 1``; certified iff ``t > 0``. The rates are found by bisection on DPP
problems compiled once per topology and gain (``σ`` enters as parameters ``√σ``, ``σ``). A
solver failure inside a bisection counts as "not certified at this level" (conservative) and
is recorded; every reported rate is then **recomputed from the returned** ``(P, τ)`` by an
exact numpy formula (Schur complement on the ``e`` block, generalised eigenvalues against
``I⊗P``) and the LMI is re-checked with ``numpy.linalg.eigvalsh`` at the reported rate.

*The dense digraph route* (a digraph: with a cycle, dense ``Π``; acyclic and not a string,
diagonal ``Π``, e.g. TPF, TPLF, BD at N = 30 with the lag model): one ``2nN×2nN`` block with
few unknowns (``P̃``, one multiplier per follower and phase, ``t``). Clarabel factors the
``k(k+1)/2``-dimensional scaling block of each PSD cone (``k = 2nN``; ``O(k⁶)`` per
iteration), so the margin problems of this route are solved by the numpy log-barrier method
:func:`platoon_design._barrier.maximise_margin` in the space of the unknowns (``O(m k³)``
per Newton step, OpenBLAS on one thread: :func:`platoon_design._blas.one_thread`), with
Clarabel as the fallback when it fails; ``benchmarks/bench_cyclic_barrier.py`` prints the
time of both on the same solves. Its points are re-checked exactly as the solver's.
``tests/triggering/test_cyclic_best.py`` compares its margin with Clarabel's.

:class:`_Family` holds the block data and the compiled DPP problems of one (gain design,
attack, multipliers, scheme); the bisections over it are in :mod:`.search`.
"""

from __future__ import annotations

import math
import time
import warnings

import cvxpy as cp
import numpy as np
import scipy.linalg as sla

from .. import lmi
from .._blas import one_thread
from ..errors import NotSupportedError, ResourceLimitError, SolverError, SolverInaccurateWarning
from ..gains.synthesis import GainDesign
from ._graph_weight import _graph_part
from ._margin_barrier import _BARRIER_GAP_REL as _BARRIER_GAP_REL
from ._margin_barrier import barrier_solve
from .limits import _attacked_gain

__all__: list[str] = []


#: Largest ``n·N`` of the dense per-vehicle LMI on a directed topology (``2nN×2nN`` blocks).
_DIRECTED_DENSE_NX = 96


def decrease_block(Fd, Fe, GG, Ee, V, rate, c: dict, *, e_free: bool, bmat):
    """The S-procedure matrix of one step of ``V = δᵀVδ`` (cvxpy expressions or numpy arrays).

    ``[[FdᵀVFd − rate·V + wq·GG, s·FdᵀVFe + wqs·GG], [·ᵀ, s²·FeᵀVFe + wqs2·GG − Ee]]`` with the
    coefficients ``c`` (``s``, ``s2``, ``wq``, ``wqs``, ``wqs2``: parameters or floats), or its
    top-left ``FdᵀVFd − rate·V`` alone when the trigger error is free (``e_free``: σ = 0, no
    multipliers). ``bmat``: ``cp.bmat`` or ``np.block``. Not symmetrised.
    """
    if e_free:
        return Fd.T @ V @ Fd - rate * V
    a11 = Fd.T @ V @ Fd - rate * V + c["wq"] * GG
    a12 = c["s"] * (Fd.T @ V @ Fe) + c["wqs"] * GG
    a22 = c["s2"] * (Fe.T @ V @ Fe) + c["wqs2"] * GG - Ee
    return bmat([[a11, a12], [a12.T, a22]])


def _auto_multipliers(topology, mask) -> str:
    """Aggregated multipliers whenever every follower uses the same gain, per-vehicle for a
    partial attack (the only case the aggregated LMI cannot express).

    The aggregated LMI is two ``2n×2n`` blocks whatever ``N`` (``n`` states per vehicle); the
    per-vehicle one is a ``2nN×2nN`` block (Clarabel's chordal decomposition splits it into
    cliques of ``2n(2b + 1)`` rows for bandwidth ``b``). Measured in ``benchmarks/bench_triggering.py``
    (σ = 10⁻⁶, attacked ``k_v = 3.25``): on BDL with LMI gains, N = 8–30, the two give the same
    α, γ and budget to ≤ 2·10⁻⁷ (relative) and the aggregated one is 14–70× faster; with
    Riccati gains (ill-conditioned ``P``) the per-vehicle LMI certifies α up to 7·10⁻⁴
    (relative) more at N = 12 — ask for ``multipliers="per_vehicle"`` where those digits
    matter.
    """
    if getattr(topology, "directed", False):
        return "per_vehicle"  # the aggregated LMI needs the eigenbasis of a symmetric H
    if mask is not None and mask.any() and not mask.all():
        return "per_vehicle"
    return "aggregated"


#: Decision threshold on the LMI margin ``t`` (normalisation ``tr P̃ = n``).
_T_FEAS = 1e-10

# ---------------------------------------------------------------------------- solving
_WHAT = "the triggering S-procedure LMI"
#: Clarabel static regularisation of the retries after a solver failure.
_RETRY_REGULARISATION = (1e-7, 1e-6, 1e-5)


def _solve(prob: cp.Problem, solver: str, stats: dict, valid=None):
    """:func:`platoon_design.lmi.solve` for the margin problem, retried on a Clarabel failure.

    The margin problem (maximise ``t`` with ``t ≤ 1``, ``tr P̃ = n``) is feasible and bounded
    by construction (``t → −∞`` is always feasible), so every outcome other than a solution
    is a **solver failure**, never a mathematical answer: an exception, an error status, an
    ``infeasible``/``unbounded`` status, or a "solution" that ``valid`` rejects (non-finite
    values, constraints violated). Clarabel occasionally stops at its first iteration with
    ``NumericalError`` on a dense ``2nN×2nN`` block that chordal decomposition cannot split (a
    KKT factorisation failure, not a property of the LMI); the retries raise the static
    regularisation to ``1e-7``, ``1e-6``, ``1e-5``. Every accepted point is re-checked with
    numpy anyway.

    Returns ``(status, seconds)``; raises :class:`~platoon_design.errors.SolverError` when
    every attempt failed.
    """
    t0 = time.perf_counter()
    attempts = [None] + (list(_RETRY_REGULARISATION) if solver == "CLARABEL" else [])
    err = None
    for k, reg in enumerate(attempts):
        if k:
            stats["retries"] = stats.get("retries", 0) + 1
        try:
            if reg is None:
                ok, status, _ = lmi.solve(prob, solver, what=_WHAT)
            else:
                ok, status, _ = lmi.solve(
                    prob,
                    solver,
                    what=_WHAT,
                    options={"static_regularization_constant": reg},
                    warm_start=True,  # cvxpy's default, as the retries always did
                )
        except SolverError as exc:
            err = str(exc)
            continue
        if not ok:
            err = (
                f"{solver} returned status {status!r} for {_WHAT}, whose margin form is feasible "
                "and bounded by construction"
            )
            continue
        bad = None if valid is None else valid()
        if bad:
            err = f"{solver} returned status {status!r} for {_WHAT} but {bad}"
            continue
        return status, time.perf_counter() - t0
    more = " (also with more regularisation)" if len(attempts) > 1 else ""
    raise SolverError(f"solver failure{more}: {err}")


def _invalid(entry: dict) -> str | None:
    """Why the returned point of a margin problem is not a solution (``None`` if it is one)."""
    vals = [entry["t"].value, entry["P"].value] + [v.value for v in entry["tau"].values()]
    if entry["c"] is not None:
        vals.append(entry["c"].value)
    if any(v is None for v in vals):
        return "no values were returned"
    if not all(np.all(np.isfinite(v)) for v in vals):
        return "the returned values are not finite"
    P, t = np.asarray(entry["P"].value, dtype=float), float(entry["t"].value)
    tr, nx = float(np.trace(P)), P.shape[0]
    if abs(tr - nx) > 1e-4:
        return f"the returned P violates its normalisation (trace {tr:.6g}, expected {nx})"
    lam = float(np.linalg.eigvalsh(0.5 * (P + P.T))[0])
    if not lam >= min(t, 1.0) - 1e-4:
        return f"the returned P violates P >= t*I (min eigenvalue {lam:.3e}, t = {t:.3e})"
    return None


# ---------------------------------------------------------------------------- the family
class _Family:
    """Block data and compiled DPP problems for one (gain design, attack, multipliers, scheme)."""

    def __init__(
        self,
        gd: GainDesign,
        attack,
        multipliers: str,
        scheme: str,
        rho,
        vartheta,
        theta,
        solver,
        *,
        weighting: tuple | None = None,
        graph_choice: str | None = None,
    ):
        self.gd, self.attack, self.kind, self.scheme = gd, attack, multipliers, scheme
        self.rho, self.vartheta, self.theta = rho, vartheta, theta
        self.solver = solver
        top, model = gd.topology, gd.model
        A, B, K = model.A, model.B, gd.K
        #: states per vehicle (``n × n`` blocks; ``K`` is ``m × n``)
        self.nx = int(A.shape[0])
        Pref = 0.5 * (gd.P + gd.P.T)
        Pref = Pref / float(np.linalg.eigvalsh(Pref)[-1])
        L = np.linalg.cholesky(Pref).T  # Pref = LᵀL
        self.L, self.Li = L, np.linalg.inv(L)
        n = top.n
        mask = None if attack is None else attack.target_mask(n)
        Kg = None if attack is None else _attacked_gain(attack, K)
        self.gains = {"nom": K} if attack is None else {"nom": K, "att": Kg}
        if top.directed and multipliers == "aggregated":
            raise NotSupportedError(
                "multipliers: the aggregated certificate decouples in the orthonormal "
                "eigenbasis of a symmetric H; a directed topology takes "
                "multipliers='per_vehicle' (the graph-weighted S-procedure, "
                "V = delta'(Pi ⊗ P)delta)"
            )
        if top.directed and n * self.nx > _DIRECTED_DENSE_NX:
            raise ResourceLimitError(
                f"topology: the graph-weighted per-vehicle S-procedure LMI of a directed "
                f"topology is one {2 * n * self.nx}x{2 * n * self.nx} block; this route is "
                f"limited to n*N <= {_DIRECTED_DENSE_NX} (here {n}x{self.nx}); a string "
                "(PF, PLF: lower bidiagonal H, one gain) takes the N-independent chain "
                "certificate instead; otherwise use fewer vehicles, or "
                "platoon_design.trigger_bound.static_trigger_bound"
            )
        #: ``"schur"``/``"sdp"``: which weighting of a digraph with a cycle (``None``: the
        #: default rule of :func:`._graph_weight._graph_part`)
        self.graph_choice = graph_choice
        self.graph = _graph_part(gd, *(weighting or (None, None)), choice=graph_choice)
        #: a digraph (dense ``Π`` with a cycle, diagonal ``Π`` when acyclic; one dense
        #: ``2nN×2nN`` block either way): the margin problems are solved by
        #: :func:`platoon_design._barrier.maximise_margin` (Clarabel on failure), see
        #: :meth:`solve`
        self.barrier = (
            multipliers == "per_vehicle"
            and top.directed
            and self.graph["kind"] in ("dense", "diagonal")
            and solver == "CLARABEL"
        )
        if multipliers == "aggregated":
            if mask is not None and not mask.all() and mask.any():
                raise ValueError(
                    "targets: the aggregated certificate decouples in the eigenbasis of H only "
                    "when every follower uses the same gain; use multipliers='per_vehicle' for a "
                    "partial attack"
                )
            self.lams = np.array([top.lambda_min, top.lambda_max])
            self.m, self.nmult = 1, 1
            Hb = self.lams[:, None, None]  # (2, 1, 1): λ_min, λ_max
            masks = {k: np.ones(1, bool) for k in self.gains}
            if mask is not None and not mask.any():
                self.gains["att"] = K
        else:
            self.lams = None
            self.m, self.nmult = n, n
            Hb = self.graph["H"][None]
            masks = {"nom": np.zeros(n, bool)}
            if mask is not None:
                masks["att"] = mask
        self.data = self._block_data(A, B, K, Hb, masks)

        self._problems: dict = {}
        #: the barrier method's last solution per (joint, e_free, unknowns): its next start
        self._barrier_last: dict = {}

    # -- numeric block data (batched over blocks) ---------------------------------------
    def _block_data(self, A, B, K, Hb, masks):
        m, nx = self.m, self.nx
        Im = np.eye(m)
        C = self.graph["C"] if self.kind == "per_vehicle" else None
        if C is None:  # Π = I, or diagonal (then Hb is the scaled H̃ already)
            IL, ILi = np.kron(Im, self.L), np.kron(Im, self.Li)
        else:  # dense Π = CᵀC: the state and e in the coordinates (C ⊗ L)
            IL, ILi = np.kron(C, self.L), np.kron(np.linalg.inv(C), self.Li)
        # (nb, n·m, n·m): H⊗I_n, batched over the blocks (no loop over vehicles or blocks)
        HI = np.einsum("bij,kl->bikjl", Hb, np.eye(nx)).reshape(Hb.shape[0], m * nx, m * nx)
        out = {"ILi": ILi, "G0": -HI @ ILi[None], "Fd": {}, "Fe": {}}
        for key, Kk in self.gains.items():
            mk = masks[key]
            Kblk = np.kron(np.diag(~mk).astype(float), K) + np.kron(np.diag(mk).astype(float), Kk)
            BKH = (np.kron(Im, B) @ Kblk)[None] @ HI  # (I⊗B)·blockdiag(K_i)·(H⊗I_n)
            Fd = np.kron(Im, A)[None] - BKH
            out["Fd"][key] = IL[None] @ Fd @ ILi[None]
            out["Fe"][key] = IL[None] @ (-BKH) @ ILi[None]
        out["rows"] = (
            np.kron(Im, np.ones((nx, 1))) if self.kind == "per_vehicle" else np.ones((nx, 1))
        )
        return out

    # -- σ-dependent constants ---------------------------------------------------------
    def sigma_params(self, sigma: float) -> dict:
        if sigma > 0:
            s, wq = math.sqrt(sigma), 1.0
        elif self.scheme == "dynamic":
            s, wq = 1.0, 0.0
        else:
            s, wq = 0.0, 1.0
        return {"s": s, "s2": s * s, "wq": wq, "wqs": wq * s, "wqs2": wq * s * s, "sigma": sigma}

    def p_scale(self, sigma: float, c: float | None) -> float:
        """Factor turning ``LᵀP̃L`` into the reported ``P`` (μ weight 1 for the dynamic rule)."""
        if self.scheme == "static":
            return 1.0
        return (sigma if sigma > 0 else 1.0) / c

    # -- cvxpy problems ---------------------------------------------------------------
    def problem(self, joint: bool, e_free: bool = False):
        """The compiled margin problem; ``e_free`` (static rule, ``σ = 0``): the ``δ`` block only.

        At ``σ = 0`` the ``e`` block ``−τE`` would force ``τ ≥ t``, and ``τ`` also multiplies
        ``|q̂|²`` in the ``δ`` block, whose weight in the coordinates of a badly conditioned gain
        ``P`` is ``cond(P)·λ²`` (about ``10¹¹`` for BD at N = 1000): the margin of the full LMI
        collapses below the decision threshold although the ``δ`` block alone (the whole
        condition when ``e ≡ 0``) has margin ``≈ α`` (issue 12.8). The multipliers are 0
        there: ``τ|q̂|² ≥ 0`` can only make the ``δ`` block larger.
        """
        key = (bool(joint), bool(e_free))
        if key in self._problems:
            return self._problems[key]
        d, m, nx = self.data, self.m, self.nx
        Pt = cp.Variable((nx, nx), symmetric=True, name="P")
        t = cp.Variable(name="t")
        par = {k: cp.Parameter(name=k) for k in ("s", "s2", "wq", "wqs", "wqs2")}
        par["oma"] = cp.Parameter(name="one_minus_alpha")
        par["opg"] = cp.Parameter(name="one_plus_gamma")
        dyn = self.scheme == "dynamic"
        if dyn:
            par["hi_d"] = cp.Parameter(name="band_decay")
            par["hi_g"] = cp.Parameter(name="band_growth")
            c = cp.Variable(nonneg=True, name="c")
        Pb = cp.kron(np.eye(m), Pt)
        nb = d["G0"].shape[0]
        cons = [cp.trace(Pt) == nx, t <= 1, Pt >> t * np.eye(nx)]
        taus = {}
        phases = ["nom", "att"] if joint else ["nom"]
        for ph in phases:
            tau = cp.Variable(self.nmult, nonneg=True, name=f"tau_{ph}")
            taus[ph] = tau
            if e_free:
                cons.append(tau == 0)
            if dyn:
                hi = par["hi_d"] if ph == "nom" else par["hi_g"]
                cons += [tau >= self.vartheta * c, tau <= hi * c]
            rate = par["oma"] if ph == "nom" else par["opg"]
            D = cp.diag(d["rows"] @ tau)
            Ee = d["ILi"].T @ D @ d["ILi"]
            for b in range(nb):
                Fd, Fe, G0 = d["Fd"][ph][b], d["Fe"][ph][b], d["G0"][b]
                GG = G0.T @ D @ G0
                # e_free: Fᵀ(I⊗P)F − rate·(I⊗P) ⪯ −tI, multipliers 0 (they could only hurt)
                M = decrease_block(Fd, Fe, GG, Ee, Pb, rate, par, e_free=e_free, bmat=cp.bmat)
                k = nx * m if e_free else 2 * nx * m
                cons.append(0.5 * (M + M.T) << -t * np.eye(k))
        prob = cp.Problem(cp.Maximize(t), cons)
        entry = {"prob": prob, "P": Pt, "t": t, "par": par, "tau": taus, "c": c if dyn else None}
        self._problems[key] = entry
        return entry

    def solve(
        self,
        joint: bool,
        sigma_par: dict,
        alpha: float,
        gamma: float | None,
        stats: dict,
        *,
        decide: bool = False,
    ):
        """Maximise the margin at fixed rates and return the solution (a dict).

        ``decide``: only whether the level is certified is asked (the barrier method of the
        dense cyclic route stops at the first point with margin ``t > 10⁻⁹``).

        Raises :class:`~platoon_design.errors.SolverError` on a solver failure (see
        :func:`_solve`); the searches decide whether a failure is conservative there.
        """
        if getattr(self, "barrier", False):
            t0 = time.perf_counter()
            try:
                with one_thread():
                    sol = self._barrier_solve(joint, sigma_par, alpha, gamma, decide=decide)
            except SolverError as exc:  # a numerical limit of the barrier method: Clarabel
                stats["barrier_failures"] = stats.get("barrier_failures", 0) + 1
                stats["last_barrier_failure"] = str(exc)
            else:
                stats["num_solves"] += 1
                stats["solve_time"] += time.perf_counter() - t0
                stats["status"] = "optimal (barrier)"
                return sol
        e = self.problem(joint, self.e_free(sigma_par))
        par = e["par"]
        for k in ("s", "s2", "wq", "wqs", "wqs2"):
            par[k].value = sigma_par[k]
        par["oma"].value = 1.0 - alpha
        par["opg"].value = 1.0 + (gamma if gamma is not None else 0.0)
        if self.scheme == "dynamic":
            par["hi_d"].value = self.vartheta + self.theta * (self.rho - alpha)
            par["hi_g"].value = self.vartheta + self.theta * (self.rho + (gamma or 0.0))
        stats["num_solves"] += 1
        with warnings.catch_warnings(record=True) as rec:
            warnings.simplefilter("always", SolverInaccurateWarning)
            try:
                status, dt = _solve(e["prob"], self.solver, stats, lambda: _invalid(e))
            except SolverError as exc:
                stats["failures"] += 1
                stats["last_failure"] = str(exc)
                raise
        stats["solve_time"] += dt
        stats["status"] = status
        if rec:
            stats["inaccurate"] += 1
        sol = {
            "t": float(e["t"].value),
            "P": 0.5 * (e["P"].value + e["P"].value.T),
            "tau": {
                k: np.atleast_1d(np.asarray(v.value, dtype=float)).copy()
                for k, v in e["tau"].items()
            },
            "c": None if e["c"] is None else float(e["c"].value),
            "inaccurate": bool(rec),
        }
        if self.e_free(sigma_par):  # τ = 0 exactly (the solver returns ≈ 1e-13, times cond(P))
            sol["tau"] = {k: np.zeros_like(v) for k, v in sol["tau"].items()}
        return sol

    # -- the dense digraph route's own solver ----------------------------------------
    def _barrier_solve(
        self, joint: bool, sp: dict, alpha: float, gamma: float | None, *, decide: bool = False
    ) -> dict:
        """The margin problem of :meth:`problem` by the barrier method:
        :func:`._margin_barrier.barrier_solve`."""
        return barrier_solve(self, joint, sp, alpha, gamma, decide=decide)

    # -- exact numpy evaluation -------------------------------------------------------
    def blocks_numeric(
        self, ph: str, P: np.ndarray, tau: np.ndarray, sp: dict, rate: float, lams=None
    ):
        """Numeric ``M`` blocks (batched) for phase ``ph`` at rate factor ``rate`` (``1 − α`` or ``1 + γ``)."""
        d, m = self.data, self.m
        if lams is None:
            Fd, Fe, G0 = d["Fd"][ph], d["Fe"][ph], d["G0"]
        else:  # aggregated blocks at arbitrary eigenvalues (re-check)
            Fd, Fe, G0 = self._agg_blocks(ph, lams)
        Pb = np.kron(np.eye(m), P)
        rows = d["rows"] @ np.atleast_1d(tau)
        D = np.diag(rows)
        GG = np.swapaxes(G0, 1, 2) @ D[None] @ G0
        Ee = d["ILi"].T @ D @ d["ILi"]
        FdT = np.swapaxes(Fd, 1, 2)
        a11 = FdT @ Pb[None] @ Fd - rate * Pb[None] + sp["wq"] * GG
        a12 = sp["s"] * (FdT @ Pb[None] @ Fe) + sp["wqs"] * GG
        a22 = sp["s2"] * (np.swapaxes(Fe, 1, 2) @ Pb[None] @ Fe) + sp["wqs2"] * GG - Ee[None]
        M = np.concatenate(
            [np.concatenate([a11, a12], 2), np.concatenate([np.swapaxes(a12, 1, 2), a22], 2)], 1
        )
        return 0.5 * (M + np.swapaxes(M, 1, 2)), Pb

    def _agg_blocks(self, ph: str, lams):
        model, K = self.gd.model, self.gains[ph]
        lams = np.asarray(lams, dtype=float)
        BK = model.B @ K
        L, Li = self.L, self.Li
        Fd = L[None] @ (model.A[None] - lams[:, None, None] * BK[None]) @ Li[None]
        Fe = L[None] @ (-lams[:, None, None] * BK[None]) @ Li[None]
        G0 = -lams[:, None, None] * Li[None]
        return Fd, Fe, G0

    def e_free(self, sp: dict) -> bool:
        """Static rule at ``σ = 0``: every step broadcasts, so ``e ≡ 0`` and only the ``δ``
        block of ``M`` is a condition (its ``e`` block ``−τI`` and coupling ``0`` are not).

        Deciding on the full block there would fail a valid certificate whose multiplier the
        solver returns as ``τ = 0`` within its tolerance (seen at N = 1).
        """
        return self.scheme == "static" and sp["s"] == 0.0

    def decisive(self, M: np.ndarray, sp: dict) -> np.ndarray:
        """The part of the blocks ``M`` that the certificate needs (see :meth:`e_free`)."""
        if self.e_free(sp):
            h = M.shape[1] // 2
            return M[:, :h, :h]
        return M

    def exact_rate(self, ph: str, P: np.ndarray, tau: np.ndarray, sp: dict, lams=None) -> float:
        """Best ``α`` (phase ``nom``) or ``γ`` (phase ``att``) that ``(P, τ)`` certify (before bands)."""
        C, Pb = self.blocks_numeric(ph, P, tau, sp, 1.0, lams)
        h = C.shape[1] // 2
        vals = []
        for Cb in C:
            if self.e_free(sp):  # static rule at σ = 0: e ≡ 0, the δ block decides
                S = Cb[:h, :h]
            else:
                Cee = Cb[h:, h:]
                if np.linalg.eigvalsh(Cee)[-1] >= 0:
                    return -math.inf if ph == "nom" else math.inf
                S = Cb[:h, :h] - Cb[:h, h:] @ np.linalg.solve(Cee, Cb[h:, :h])
            S = 0.5 * (S + S.T)
            ev = sla.eigh(S, Pb, eigvals_only=True)
            vals.append(-ev[-1] if ph == "nom" else ev[-1])
        return float(min(vals)) if ph == "nom" else float(max(vals))

    def certified_rates(self, sol: dict, sp: dict) -> tuple[float, float | None, dict]:
        """Exact ``(α, γ)`` of a solution, including the dynamic multiplier bands.

        A point numpy cannot evaluate (``LinAlgError``, e.g. "SVD did not converge" on
        garbage values returned with an ``optimal`` status) is a solver failure:
        :class:`~platoon_design.errors.SolverError`.
        """
        try:
            with np.errstate(all="ignore"):
                out = self._certified_rates(sol, sp)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise SolverError(
                f"the solver's point for {_WHAT} cannot be evaluated with numpy "
                f"({type(exc).__name__}: {exc})"
            ) from exc
        a, g = out[0], out[1]
        if math.isnan(a) or (g is not None and math.isnan(g)):
            raise SolverError(f"the solver's point for {_WHAT} gives non-finite rates")
        return out

    def _certified_rates(self, sol: dict, sp: dict) -> tuple[float, float | None, dict]:
        P = sol["P"]
        taus = dict(sol["tau"])
        info = {}
        if self.scheme == "dynamic":
            c = sol["c"]
            if c is None or c <= 0:
                return -math.inf, (math.inf if "att" in taus else None), info
            for k in taus:
                taus[k] = np.maximum(taus[k], self.vartheta * c)  # enforce the band's lower end
        alpha = self.exact_rate("nom", P, taus["nom"], sp)
        if self.scheme == "dynamic":
            alpha = min(
                alpha, self.rho - (taus["nom"].max() / sol["c"] - self.vartheta) / self.theta
            )
        gamma = None
        if "att" in taus:
            gamma = self.exact_rate("att", P, taus["att"], sp)
            if self.scheme == "dynamic":
                gamma = max(
                    gamma, (taus["att"].max() / sol["c"] - self.vartheta) / self.theta - self.rho
                )
        info["taus"] = taus
        return alpha, gamma, info
