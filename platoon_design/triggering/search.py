r"""Searches over one compiled S-procedure family: rates, budget and the largest ``σ``.

Every search is a bisection (or a bounded scalar search) on DPP problems of
:class:`~platoon_design.triggering.sprocedure._Family`. Certified rates and budget are
monotone in ``σ`` (the trigger set grows with ``σ``, and the S-procedure matrix is
non-decreasing in ``σ`` for fixed multipliers), which makes the bisections in ``σ`` valid.
A solver failure inside a bisection counts as "not certified at this level" (conservative)
and is recorded in the statistics. Per-vehicle searches start from the aggregated
certificate and shrink their brackets by secant steps (:mod:`._warm`); the largest ``σ`` with
a decay certificate alone is :func:`~.largest.largest_sigma`.
"""

from __future__ import annotations

import inspect
import math
import time

import numpy as np
from scipy.optimize import minimize_scalar

from .. import lmi
from .._bisect import log_bisect
from ..errors import CertificateSearchError, InfeasibleDesignError, SolverError
from ._warm import _shrink, _WarmStarts
from .limits import budget_bound, spectral_limits
from .sprocedure import _T_FEAS, _Family

__all__: list[str] = []

#: A margin ``t`` in ``(−_T_UNDECIDED, _T_FEAS]`` is within the solver's accuracy of 0: an
#: answer of infeasibility there would read numerical noise as mathematics (measured: the
#: margins of BD, N = 6 just past its largest σ are −4·10⁻⁹ at +0.1 %, −6·10⁻⁸ at +1 %).
_T_UNDECIDED = 1e-9
#: ``"max_decay"`` minimises γ among certificates within this relative slack of the best α.
_DECAY_SLACK = 1e-3
#: Largest growth rate searched before declaring "no finite growth bound".
_GAMMA_CAP = 1e6


# ---------------------------------------------------------------------------- searches
class _Search(_WarmStarts):
    """Bisections and scalar searches over one compiled family."""

    def __init__(self, fam: _Family, tol: float, *, warm: bool = False):
        self.fam, self.tol = fam, tol
        #: warm route (:mod:`._warm`): per-vehicle families under no attack or a full one (a
        #: partial attack has only a decay hint, which measured slower: 2.7 -> 3.5 s, BDL N = 6)
        n = fam.gd.topology.n
        full = fam.attack is None or bool(fam.attack.target_mask(n).all())
        #: a directed topology has no aggregated hint (it needs the eigenbasis of a symmetric H)
        directed = fam.gd.topology.directed
        self.warm = bool(warm) and fam.kind == "per_vehicle" and full and not directed
        #: a digraph with a cycle (dense ``Π``): the largest-``σ`` search takes the warm
        #: route's decay-first rule and skips growth levels that failed at a smaller ``σ``
        self.cyclic = getattr(fam, "graph", {}).get("kind") == "dense"
        #: the family's solve takes ``decide`` (a subclass may not)
        self._decide = "decide" in inspect.signature(fam.solve).parameters
        self._levels: dict = {}  # σ -> index of the growth level certified there
        self.stats = {
            "num_solves": 0,
            "failures": 0,
            "inaccurate": 0,
            "solve_time": 0.0,
            "status": "",
        }
        lim = spectral_limits(fam.gd, fam.attack)
        self.alpha_up = lim["alpha_max"]
        if fam.scheme == "dynamic":
            self.alpha_up = min(self.alpha_up, fam.rho)
        self.gamma_lo = lim.get("gamma_min")
        self.limits = lim
        self.hint = self._hint_search() if self.warm else None

    @property
    def num_solves(self) -> int:
        """Solves of this search and of its aggregated hints."""
        return self.stats["num_solves"] + (0 if self.hint is None else self.hint.num_solves)

    def _ok(self, sol) -> bool:
        return sol is not None and sol["t"] > _T_FEAS

    def _solve(
        self, joint: bool, sp: dict, alpha: float, gamma: float | None, *, decide: bool = False
    ):
        """One margin solve plus, for a certifying point, its exact rates (``sol["rates"]``).

        Returns ``None`` on a solver failure (counted in ``stats["failures"]``): inside a
        bisection that is "not certified at this level", which is conservative; a negative
        answer that a failure may have caused is raised as :class:`SolverError`
        (:meth:`_raise_if_failed`).
        """
        try:
            if decide and self._decide:  # only whether the level is certified (t > 0)
                sol = self.fam.solve(joint, sp, alpha, gamma, self.stats, decide=True)
            else:
                sol = self.fam.solve(joint, sp, alpha, gamma, self.stats)
        except SolverError:
            return None
        sol["at"] = (alpha, gamma)  # the level solved at (the warm route's hints)
        if sol["t"] > _T_FEAS:
            try:
                sol["rates"] = self.fam.certified_rates(sol, sp)
            except SolverError as exc:
                self.stats["failures"] += 1
                self.stats["last_failure"] = str(exc)
                return None
        return sol

    def _raise_if_failed(self, failures_before: int, answer: str) -> None:
        """Raise :class:`SolverError` when solver failures occurred since ``failures_before``."""
        n = self.stats["failures"] - failures_before
        if n > 0:
            raise SolverError(
                f"{n} solver failure(s) while establishing that {answer}; the negative answer "
                f"is not trusted (last failure: {self.stats.get('last_failure')})"
            )

    def max_alpha(self, sigma: float):
        """Largest certified ``α`` (decay LMI only). Raises when not even ``α = 0`` is certified."""
        fam, sp = self.fam, self.fam.sigma_params(sigma)
        top = fam.gd.topology
        lam1 = math.inf if top.directed else top.lambda_min  # directed: the LMI decides
        if not top.directed and sigma * lam1 * lam1 >= 1.0:
            raise InfeasibleDesignError(
                f"the trigger threshold sigma={sigma:.6g} admits no certified decrease of V: "
                f"sigma*lambda_min(H)^2 = {sigma * lam1 * lam1:.6g} >= 1, so the e block of the "
                "S-procedure LMI, lambda^2 (BK)'P(BK) + kappa (sigma lambda^2 - 1) I, cannot be "
                "negative definite at lambda_min for any P > 0, kappa >= 0 (for per-vehicle "
                "multipliers take e = H^-1 u at the vehicle of the largest kappa)",
                condition="trigger threshold sigma (decay certificate)",
                details={"sigma": sigma, "sigma_lambda_min_sq": sigma * lam1 * lam1},
            )
        width = self.tol * max(self.alpha_up, 1e-3)
        hi = self.alpha_up + 1e-9
        sol, pts = self._warm_alpha_start(sigma, sp, width) if self.warm else (None, [])
        if sol is None:
            sol = self._alpha_zero(sigma, sp)
        hi = min([hi] + [x for x, _, _ in pts])
        best_a, best = sol["rates"][0], sol
        lo = max(sol["at"][0], best_a)
        if self.warm:

            def probe(x):
                nonlocal best_a, best
                s = self._solve(False, sp, x, None)
                if s is None:
                    return None
                if not self._ok(s):
                    return False, s["t"], x
                if s["rates"][0] > best_a:
                    best_a, best = s["rates"][0], s
                return True, s["t"], s["rates"][0]

            pts.append((sol["at"][0], sol["t"], True))
            _shrink(probe, min(lo, hi), hi, lambda a, b: width, pts, "ok")
        while not self.warm and hi - lo > width:
            mid = 0.5 * (lo + hi)
            s = self._solve(False, sp, mid, None)
            if self._ok(s):
                a = s["rates"][0]
                if a > best_a:
                    best_a, best = a, s
                lo = min(max(mid, a), hi)
            else:
                hi = mid
        if not best_a > -1e-6:  # the alpha = 0 point had margin t > 0: its exact rate is >= 0
            raise SolverError(
                f"the solver's point for the decay LMI at sigma={sigma:.6g}, alpha=0 reports the "
                f"margin t={sol['t']:.3e} > 0, but its exact rate is alpha={best_a:.3e}: the "
                "returned values are inconsistent"
            )
        if not best_a > 0:
            raise InfeasibleDesignError(
                f"the trigger threshold sigma={sigma:.6g} admits no certified decay rate alpha > 0 "
                f"(best {best_a:.3e})",
                condition="trigger threshold sigma (decay certificate)",
                details={"sigma": sigma, "alpha": best_a},
            )
        return best_a, best

    def _alpha_zero(self, sigma: float, sp: dict):
        """The decay LMI at ``α = 0``; raises when it is not certified (or undecided)."""
        fam = self.fam
        sol = self._solve(False, sp, 0.0, None)
        if sol is None:
            raise SolverError(
                f"the decay LMI at sigma={sigma:.6g}, alpha=0 could not be solved "
                f"({self.stats.get('last_failure')})"
            )
        if not self._ok(sol) and sol["t"] > -_T_UNDECIDED:
            cond_p = float(np.linalg.cond(fam.gd.P))
            raise CertificateSearchError(
                f"the decay LMI at sigma={sigma:.6g}, alpha=0 is numerically undecided: its best "
                f"margin t={sol['t']:.3e} is within the solver's accuracy ({_T_UNDECIDED:g}) of "
                f"0 ({fam.kind} multipliers; a badly conditioned gain P, cond "
                f"{cond_p:.2g}, scales the trigger terms of the LMI): a solver limit, no proof "
                "that no certificate exists",
                condition="decay LMI at alpha=0 (numerically undecided)",
                details={
                    "sigma": sigma,
                    "margin": float(sol["t"]),
                    "tolerance": _T_UNDECIDED,
                    "cond_P": cond_p,
                    "limit": "numerically undecided",
                },
            )
        if not self._ok(sol):
            margin = sol["t"]
            raise InfeasibleDesignError(
                f"the trigger threshold sigma={sigma:.6g} admits no certified decrease of "
                f"V ({fam.scheme} rule, {fam.kind} multipliers): the S-procedure LMI is infeasible "
                f"at alpha=0 (best margin {margin if margin is None else f'{margin:.3e}'}); "
                "reduce sigma (objective='max_sigma' finds the largest certifiable one)",
                condition="trigger threshold sigma (decay certificate)",
                details={
                    "sigma": sigma,
                    "margin": margin,
                    "scheme": fam.scheme,
                    "multipliers": fam.kind,
                },
            )
        return sol

    def min_gamma(self, sigma: float, alpha: float, rel_tol: float | None = None):
        """Smallest certified ``γ`` with decay ``α`` and one ``P``; returns ``(γ, solution)``."""
        sp = self.fam.sigma_params(sigma)
        rtol = self.tol if rel_tol is None else rel_tol
        lo = self.gamma_lo - 1e-9
        hi = max(self.gamma_lo, 0.0) + 1.0
        best, pts = (None, [])  # margins (−γ, t, ok) of the warm route
        if self.warm:
            best, pts = self._warm_gamma_start(sp, sigma, alpha, rtol)
            lo = max([lo] + [-y for y, _, _ in pts])
        hinted = best is not None  # without a hint the warm route bisects as the plain one
        if best is not None:
            hi = best["at"][1]
        failures = self.stats["failures"]
        while best is None and hi <= lo:  # warm: levels below an uncertified γ fail too
            hi = 2.0 * hi + 1.0
        while best is None:
            s = self._solve(True, sp, alpha, hi)
            if self._ok(s):
                best = s
                break
            if s is not None:
                pts.append((-hi, s["t"], False))
            lo = hi
            hi = 2.0 * hi + 1.0
            if hi > _GAMMA_CAP:
                self._raise_if_failed(failures, "no finite growth rate is certified")
                raise InfeasibleDesignError(
                    f"no finite growth rate on attacked steps is certified together with decay "
                    f"alpha={alpha:.6g} at sigma={sigma:.6g} (searched gamma up to {_GAMMA_CAP:g})",
                    condition="growth certificate (attacked steps)",
                    details={"sigma": sigma, "alpha": alpha, "gamma_searched": _GAMMA_CAP},
                )
        g_best = best["rates"][1]
        hi = max(lo, min(hi, g_best))
        if hinted:  # gallop from the hint on y = −γ (certified at y ≤ −γ*), then bisect

            def probe(y):
                nonlocal best
                s = self._solve(True, sp, alpha, -y)
                if s is None:
                    return None
                if not self._ok(s):
                    return False, s["t"], y
                if s["rates"][1] < best["rates"][1]:
                    best = s
                return True, s["t"], -s["rates"][1]

            pts.append((-best["at"][1], best["t"], True))
            wid = lambda a, b: rtol * max(1.0, abs(a))  # noqa: E731
            y_lo, _ = _shrink(probe, -hi, -lo, wid, pts, "ok", secant=False)
            return -y_lo, best
        while hi - lo > rtol * max(1.0, abs(hi)):
            mid = 0.5 * (lo + hi)
            s = self._solve(True, sp, alpha, mid)
            if self._ok(s):
                best = s
                g = s["rates"][1]
                hi = max(lo, min(mid, g))
            else:
                lo = mid
        return hi, best

    def budget_at(self, sigma: float, alpha_star: float, rel_tol: float = 1e-4):
        """Maximise ``budget_bound(α, γ_min(α))`` over ``α ∈ (0, α*]``."""
        cache: dict = {}
        failures = self.stats["failures"]

        def evaluate(a):
            if a not in cache:
                try:
                    _, s = self.min_gamma(sigma, a, rel_tol)
                except (InfeasibleDesignError, SolverError):
                    cache[a] = (0.0, None)
                    return cache[a]
                aa, gg, _ = s["rates"]
                cache[a] = (budget_bound(aa, gg) if aa > 0 else 0.0, s)
            return cache[a]

        grid = alpha_star * np.array(
            [0.1, 0.3, 0.5, 0.65, 0.8, 0.9, 0.96, 0.99, 1.0 - _DECAY_SLACK]
        )
        vals = [evaluate(float(a))[0] for a in grid]
        k = int(np.argmax(vals))
        lo_b = grid[max(k - 1, 0)]
        hi_b = grid[min(k + 1, len(grid) - 1)]
        if hi_b > lo_b:
            minimize_scalar(
                lambda a: -evaluate(float(a))[0],
                bounds=(lo_b, hi_b),
                method="bounded",
                options={"xatol": 1e-3 * alpha_star, "maxiter": 12},
            )
        a_best = max(cache, key=lambda a: cache[a][0])
        r, s = cache[a_best]
        if s is not None:  # polish the winner with the full tolerance
            try:
                _, s2 = self.min_gamma(sigma, a_best)
                aa, gg, _ = s2["rates"]
                r2 = budget_bound(aa, gg) if aa > 0 else 0.0
                if r2 >= r:
                    r, s = r2, s2
            except (InfeasibleDesignError, SolverError):
                pass
        if s is None:
            self._raise_if_failed(
                failures, f"no decay/growth pair is certified at sigma={sigma:.6g}"
            )
            raise InfeasibleDesignError(
                f"no decay/growth pair is certified at sigma={sigma:.6g}",
                condition="growth certificate (attacked steps)",
                details={"sigma": sigma},
            )
        return r, s

    def feasible_budget(self, sigma: float, r_req: float):
        """A solution with ``budget ≥ r_req`` at ``σ`` (joint LMI at ``γ_allow(α)``), or ``None``."""
        sp = self.fam.sigma_params(sigma)

        def g_allow(a):
            la = -math.log1p(-a)
            return math.expm1(la * (1.0 - r_req) / r_req)

        found: list = []

        def margin(a):
            if found:
                return 0.0
            s = self._solve(True, sp, a, g_allow(a))
            if self._ok(s):
                aa, gg, _ = s["rates"]
                if aa > 0 and budget_bound(aa, gg) >= r_req * (1 - 1e-9):
                    found.append(s)
            return -(s["t"] if s is not None else -1.0)

        if self.warm:  # the α at which the aggregated LMI meets the budget first
            h = self._hint("feasible_budget", sigma, r_req)
            if h is not None:
                margin(h["at"][0])
                if found:
                    return found[0]
        up = self.alpha_up
        for f in (0.5, 0.8, 0.3, 0.95, 0.65, 0.1, 0.99):
            margin(f * up)
            if found:
                return found[0]
        minimize_scalar(
            margin,
            bounds=(1e-3 * up, up * (1 - 1e-6)),
            method="bounded",
            options={"xatol": 1e-4 * up, "maxiter": 14},
        )
        return found[0] if found else None

    def max_sigma(self, required_budget: float):
        """Largest ``σ`` (bisection in ``log σ``, relative ``10⁻³``) whose certificate meets ``r``.

        Returns ``(σ, solution)``; raises when the budget is not certified even at ``σ = 0``.
        """
        failures = self.stats["failures"]

        def feas(sig):
            return self.feasible_budget(sig, required_budget)

        if self.warm:
            h = self._hint("max_sigma", required_budget)
            got = None if h is None else self._warm_sigma_bracket(feas, h[0])
            if got is not None:
                lo_sig, _, lo_sol = log_bisect(feas, got[0], got[2], 1e-3, value=got[1])
                return lo_sig, lo_sol
        sol0 = self.feasible_budget(0.0, required_budget)
        if sol0 is None:
            self._raise_if_failed(failures, "the required budget is not certified at sigma=0")
            self._raise_budget_not_certified(required_budget)

        lo_sig, lo_sol, hi_sig = self._bracket_sigma(feas, sol0)
        if lo_sig > 0:
            lo_sig, _, lo_sol = log_bisect(feas, lo_sig, hi_sig, 1e-3, value=lo_sol)
        return lo_sig, lo_sol

    def max_sigma_free(self) -> float:
        """Largest ``σ`` with a certificate and no budget constraint: decay ``α > 0`` and, with
        an attack, a finite growth rate (the joint LMI at ``α = 0`` and the growth levels
        ``γ₀, 2γ₀ + 1, …`` up to ``10⁶`` of :meth:`min_gamma`).

        Bisection in ``log σ`` (relative ``10⁻³``); ``0.0`` when no ``σ ≥ 10⁻¹⁴`` is certified.
        """
        joint = self.fam.attack is not None
        failures = self.stats["failures"]
        levels = []  # the growth levels of min_gamma's first loop
        g = max(self.gamma_lo, 0.0) + 1.0 if joint else _GAMMA_CAP + 1.0
        while g <= _GAMMA_CAP:  # (one huge γ is numerically poor: 1 + γ scales P)
            levels.append(g)
            g = 2.0 * g + 1.0

        first = self.warm or self.cyclic  # the joint LMI contains the decay LMI
        margins: dict = {}  # σ -> the decay LMI's margin there (cyclic: the secant steps)

        def feas(sig):
            sp = self.fam.sigma_params(sig)
            if not joint or first:
                s = self._solve(False, sp, 0.0, None)  # its margin steers the secant
                if s is not None:
                    margins[sig] = s["t"]
                if not (self._ok(s) and s["rates"][0] > 0):
                    return None
                if not joint:
                    return s
            # warm, cyclic: the levels that failed at a smaller σ fail here too
            k0 = max((k for sg, k in self._levels.items() if sg <= sig), default=0)
            for k in range(k0, len(levels)):
                s = self._solve(True, sp, 0.0, levels[k], decide=self.cyclic)
                if self._ok(s):
                    if first:
                        self._levels[sig] = k
                    return s if s["rates"][0] > 0 else None
            return None

        if self.warm:
            got = self._warm_sigma_bracket(feas, self._hint("max_sigma_free"))
            if got is not None:
                return log_bisect(feas, got[0], got[2], 1e-3)[0]
        lo_sig, _, hi_sig = self._bracket_sigma(feas, None)
        if lo_sig == 0.0:
            self._raise_if_failed(failures, "no sigma >= 1e-14 is certified")
            return 0.0
        if self.cyclic:  # secant steps on the decay margin, smooth in σ (:func:`._warm._shrink`)
            return self._secant_sigma(feas, lo_sig, hi_sig, margins)
        return log_bisect(feas, lo_sig, hi_sig, 1e-3)[0]

    @staticmethod
    def _secant_sigma(feas, lo: float, hi: float, margins: dict, rtol: float = 1e-3) -> float:
        """The largest-``σ`` bracket ``[lo, hi]`` (``feas(lo)``, not ``feas(hi)``) shrunk to
        ``hi − lo ≤ rtol·lo`` — the stopping rule of ``log_bisect`` — by the safeguarded
        secant steps of :func:`._warm._shrink` on the decay LMI's margins ``margins``
        (``σ → t``, filled by ``feas``); a bisection step wherever they stall."""

        def probe(x):
            ok = feas(x) is not None
            if x not in margins:
                return None  # a solver failure: "not certified here"
            return ok, margins[x], x

        pts = [(x, margins[x], x == lo) for x in (lo, hi) if x in margins]
        got, _ = _shrink(probe, lo, hi, lambda a, b: rtol * a, pts, "no")
        return got

    @staticmethod
    def _bracket_sigma(feas, sol0):
        """Decades ``lo < hi`` with ``feas(lo)`` and not ``feas(hi)``, starting at ``10⁻⁶``."""
        lo_sig, lo_sol = 0.0, sol0
        hi_sig = None
        sig = 1e-6
        s = feas(sig)
        if s is not None:
            lo_sig, lo_sol = sig, s
            while hi_sig is None:
                sig *= 10.0
                if sig > 1e4:
                    raise InfeasibleDesignError(  # pragma: no cover - decay fails long before
                        "sigma search did not terminate", condition="max_sigma search"
                    )
                s = feas(sig)
                if s is None:
                    hi_sig = sig
                else:
                    lo_sig, lo_sol = sig, s
            return lo_sig, lo_sol, hi_sig
        hi_sig = sig
        while lo_sig == 0.0 and sig > 1e-14:
            sig /= 10.0
            s = feas(sig)
            if s is not None:
                lo_sig, lo_sol = sig, s
            else:
                hi_sig = sig
        return lo_sig, lo_sol, hi_sig

    def _raise_budget_not_certified(self, required_budget: float):
        best = None
        try:
            a0, _ = self.max_alpha(0.0)
            best, _ = self.budget_at(0.0, a0)
        except (InfeasibleDesignError, SolverError):
            pass
        raise InfeasibleDesignError(
            f"the required budget r={required_budget:.6g} is not certified even at sigma=0 "
            f"(best certified budget {best if best is None else f'{best:.6g}'}; the one-step "
            f"quadratic limit is {self.limits.get('budget_max', float('nan')):.6g})",
            condition="required budget (affected fraction r = tau0 + delta_star*f0)",
            details={
                "required": required_budget,
                "best_at_sigma0": best,
                "limit": self.limits.get("budget_max"),
            },
        )


def _stats(search: _Search, solver: str, t0: float) -> lmi.SolverStats:
    st = search.stats
    status = st["status"] or "n/a"
    if st["failures"]:
        status += f" ({st['failures']} solver failures treated as not certified)"
    if st.get("edge_backoff"):
        edge, got = st["edge_backoff"]
        status += f" (sigma lowered from the search's edge {edge:.6g} to {got:.6g})"
    if st.get("sigma_search_failed"):
        status += " (the largest-sigma search failed; the certificate is at sigma = 0)"
    return lmi.SolverStats(solver, status, search.num_solves, time.perf_counter() - t0)
