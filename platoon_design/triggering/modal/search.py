"""The largest certified threshold: :func:`largest_sigma_modal` (bisection in ``log σ``)."""

from __future__ import annotations

import math
import time
import warnings

import numpy as np

from ... import lmi
from ..._bisect import log_bisect
from ..._checks import check_real, check_type
from ...attacks import GainAttack
from ...errors import CertificateSearchError, InfeasibleDesignError, SolverInaccurateWarning
from ...model import PlatoonModel
from ...topology import Topology
from ..limits import budget_bound
from ._inputs import _attack_gain, _gain, _model, _open_unit, _symmetric_modes
from .blocks import _Blocks
from .certify import _best_budget, _certify, _Context, _finish, _rates, _warn_inaccurate
from .frequency import mode_decay_limit, mode_sigma_limit
from .result import ModalCertificate

__all__ = ["largest_sigma_modal"]

#: Lowest ``σ`` of the geometric descent, relative to the closed-form limit it starts from
#: (fixed before the descent: a floor that moved with the bracket's upper end never ended the
#: descent, which ran to the underflow of ``σ``, 470 σ levels and 3756 solves at BD, N = 200).
_DESCENT_FLOOR = 1e-8


def _gamma_allow(alpha: float, r: float) -> float:
    """Largest ``γ`` with ``budget_bound(α, γ) ≥ r``."""
    a = -math.log1p(-alpha)
    return math.expm1(a * (1.0 - r) / r)


def largest_sigma_modal(
    topology: Topology,
    K,
    *,
    attack: GainAttack | None = None,
    required_budget: float | None = None,
    required_decay: float = 0.0,
    model: PlatoonModel | None = None,
    solver: str = "CLARABEL",
    rtol: float = 1e-2,
    sigma_max: float | None = None,
    explain_failure: bool = True,
) -> ModalCertificate:
    r"""The largest ``σ`` whose mode-dependent certificate meets the requirements.

    Bisection in ``log σ`` on the certificate (valid: the trigger set grows with ``σ``, so
    certified rates and budget are non-increasing in ``σ``), started from the closed form
    ``min_j σ*(λ_j)`` at the required decay. At each ``σ`` the decay alone is decided by the
    decoupled blocks; with ``required_budget`` the joint decay-growth LMI is tried at a few
    ``α`` with ``γ`` at the largest value the budget allows.

    Parameters
    ----------
    topology : Topology
    K : array_like (1, 2) or GainDesign
    attack : GainAttack, optional
        Every follower attacked; needed with ``required_budget``.
    required_budget : float, optional
        Required certified affected fraction ``r`` (certified: ``budget > r``).
    required_decay : float, default 0
        Required ``α`` (per step).
    model : PlatoonModel, optional
    solver : str
    rtol : float
        Relative resolution of ``σ``.
    sigma_max : float, optional
        Upper end of the search (default: the closed form).
    explain_failure : bool, default True
        When the requirement fails at ``σ = 0``, compute the best certified budget there for
        the error's ``details["best_budget_sigma0"]`` (a ``max_budget`` certification, about
        as costly as the search). ``False`` (what :func:`~platoon_design.codesign.co_design`
        passes: it reports the budget only when no design certifies): ``None`` there and
        ``details["best_budget_deferred"] = True``.

    Returns
    -------
    ModalCertificate
        At the largest certified ``σ`` (``σ = 0`` included as the limit case).

    Raises
    ------
    InfeasibleDesignError
        Not certified even at ``σ = 0`` (condition names the requirement), with the best
        certified budget at ``σ = 0`` in ``details``.
    NotSupportedError
        ``H`` is not symmetric (directed topology).
    SolverError
        A solve failed; :class:`~platoon_design.errors.CertificateSearchError` when a solver
        fault (a reported point that fails the numpy re-check) stands where a certificate or
        a proof of its absence should be.

    Examples
    --------
    >>> from platoon_design import Topology, design_gains
    >>> gd = design_gains(Topology.bidirectional(6), xi=0.98 ** 0.5)
    >>> c = largest_sigma_modal(gd.topology, gd)
    >>> bool(1.5e-4 < c.sigma < 1.75e-4)
    True
    """
    _symmetric_modes(topology, "largest_sigma_modal")
    model = _model(model, K)
    Kv = _gain(K, model.n_states)
    required_decay = check_real("required_decay", required_decay, low=0.0, high=1.0, high_open=True)
    required_budget = _open_unit("required_budget", required_budget, allow_none=True)
    rtol = check_real("rtol", rtol, low=0.0, low_open=True)
    solver = lmi.check_solver(solver)
    if required_budget is not None and attack is None:
        raise ValueError("required_budget needs an attack (the budget trades alpha against gamma)")
    search = _SigmaSearch(topology, Kv, attack, model, required_budget, required_decay, solver)
    search.explain = check_type("explain_failure", explain_failure, bool)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SolverInaccurateWarning)
        best = search.run(sigma_max, rtol)
    if required_budget is None and search.blocks.Kg is not None:
        # growth at the σ found (decay within 10⁻³ of the certified one, as certify_modal)
        best = _certify(
            topology,
            search.blocks,
            best.sigma,
            "max_decay",
            None,
            solver,
            1e-4,
            time.perf_counter(),
        )
    if best.margins.get("inaccurate_solve"):
        _warn_inaccurate()
    return best


class _SigmaSearch:
    """Certificates meeting the requirements at a given ``σ``, and the search over ``σ``."""

    def __init__(self, topology, Kv, attack, model, required_budget, required_decay, solver):
        self.topology, self.Kv, self.attack, self.model = topology, Kv, attack, model
        self.required_budget, self.required_decay, self.solver = (
            required_budget,
            required_decay,
            solver,
        )
        Kg = _attack_gain(attack, Kv, topology.n)
        self.lam = _symmetric_modes(topology, "largest_sigma_modal")
        self.blocks = _Blocks(model, Kv, Kg, self.lam)
        self.blocks_dec = self.blocks if Kg is None else _Blocks(model, Kv, None, self.lam)
        self.a_min = max(required_decay, 0.0)
        self.explain = True  # False: the best budget at σ = 0 is left to the caller
        self.last = None  # the α fraction of the last success (tried first next time)
        #: solver faults absorbed as "not certified at this σ" (CertificateSearchError)
        self.failures = 0
        self.last_failure: CertificateSearchError | None = None

    def attempt(self, sig: float) -> ModalCertificate | None:
        """A certificate at σ meeting the requirements, or None."""
        a_modes = mode_decay_limit(self.Kv, self.lam, sigma=sig, model=self.model)
        a_star = float(a_modes.min())
        if not a_star > self.a_min:
            return None
        if self.required_budget is None:
            try:  # the decay alone decides σ; the growth is added at the end
                c = _certify(
                    self.topology,
                    self.blocks_dec,
                    sig,
                    "max_decay",
                    None,
                    self.solver,
                    1e-4,
                    time.perf_counter(),
                )
            except InfeasibleDesignError as exc:
                self._absorb(exc)
                return None
            return c if c.alpha >= self.required_decay else None
        binding = float(self.lam[int(np.argmin(a_modes))]) if sig > 0 else math.nan
        return self._with_budget(sig, a_star, binding)

    def _with_budget(self, sig: float, a_star: float, binding: float):
        """The joint LMI at a few ``α`` with ``γ`` at the largest value the budget allows."""
        prob = self.blocks.problem(sig, joint=True)
        s = math.sqrt(sig)
        r_req = self.required_budget
        fr = [f for f in (self.last, 0.5, 0.8, 0.25, 0.95, 0.1) if f is not None]
        for k, f in enumerate(fr):
            if k and f == self.last:
                continue
            a = self.a_min + f * (a_star - self.a_min)
            if not a > 0:
                continue
            # the τ_d = 1 form only: the free-multiplier form here doubled the solves of
            # bench_codesign's N = 6 search (327 more, 7 certified, the same design)
            sol = prob.solve(sig, a, _gamma_allow(a, r_req), self.solver, free=False)
            if sol is None:
                continue
            aa, gg = _rates(self.blocks, sol, s)
            if not (aa >= self.required_decay and aa > 0 and budget_bound(aa, gg) > r_req):
                continue
            tau_d, tau_g = (1.0, sol["tau_g"]) if s > 0 else (0.0, 0.0)
            ctx = _Context(
                tau_d,
                tau_g,
                a_star,
                binding,
                self.solver,
                prob.status,
                prob.solves,
                time.perf_counter(),
            )
            try:
                c = _finish(self.topology, self.blocks, sig, sol, aa, gg, ctx)
            except InfeasibleDesignError as exc:
                self._absorb(exc)
                continue
            if c.budget is not None and c.budget > r_req:
                self.last = f
                return c
        return None

    def _absorb(self, exc: InfeasibleDesignError) -> None:
        """Count a solver fault (a :class:`CertificateSearchError`) read as "not certified"."""
        if isinstance(exc, CertificateSearchError):
            self.failures += 1
            self.last_failure = exc

    def _raise_at_sigma0(self):
        """The requirement fails even at ``σ = 0``: say so, with the best budget there; a
        :class:`CertificateSearchError` when a solver fault may have caused the failure."""
        if self.failures:
            raise CertificateSearchError(
                f"{self.failures} solver fault(s) while certifying K={self.Kv.ravel().tolist()} "
                f"at sigma=0; the negative answer is not trusted (last: {self.last_failure})",
                condition="certificate re-check",
                details={"solver_failures": self.failures},
            ) from self.last_failure
        best = None
        deferred = self.attack is not None and not self.explain
        if self.attack is not None and self.explain:
            best = _best_budget(
                self.topology,
                self.Kv,
                sigma=0.0,
                attack=self.attack,
                model=self.model,
                solver=self.solver,
            )
        r_req, required_decay = self.required_budget, self.required_decay
        what = (
            f"budget r > {r_req:.6g}"
            if r_req is not None
            else f"decay alpha >= {required_decay:.6g}"
        )
        raise InfeasibleDesignError(
            f"the required {what} is not certified by the mode-dependent certificate for "
            f"K={self.Kv.ravel().tolist()} even at sigma=0 (best certified budget at sigma=0: "
            f"{best if best is None else f'{best:.6g}'})",
            condition="required budget" if r_req is not None else "required decay",
            details={
                "required_budget": r_req,
                "required_decay": required_decay,
                "best_budget_sigma0": best,
                **({"best_budget_deferred": True} if deferred else {}),
            },
        )

    def run(self, sigma_max, rtol) -> ModalCertificate:
        """From the closed form down to a certified ``σ``, then bisection in ``log σ``."""
        c0 = self.attempt(0.0)
        if c0 is None:
            self._raise_at_sigma0()
        hi = sigma_max
        if hi is None:
            hi = float(
                mode_sigma_limit(self.Kv, self.lam, model=self.model, alpha=self.a_min).min()
            )
        if not hi > 0:
            return c0
        best = self.attempt(hi * (1 - 1e-3))
        if best is not None:
            return best
        lo, best = 0.0, c0
        # geometric descent to a certified σ (down to _DESCENT_FLOOR × the closed form: below
        # it σ = 0 stands), then bisection
        floor = hi * _DESCENT_FLOOR
        sig = hi * 0.5
        while best is c0 and sig > floor:
            c = self.attempt(sig)
            if c is not None:
                lo, best = sig, c
                break
            hi, sig = sig, sig * 0.25
        if lo == 0.0:
            return c0
        _, _, best = log_bisect(self.attempt, lo, hi, rtol, value=best)
        return best
