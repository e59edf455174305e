r"""Results of the bracket: :class:`ToleranceResult` and :class:`ToleranceSweep`."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from .. import _frames, _serial
from ..attacks import DwellTime
from ..lmi import SolverStats
from ..model import PlatoonModel
from ..topology import Topology
from .certificates import EpisodeCertificate
from .search import Counterexample

__all__ = ["ToleranceResult", "ToleranceSweep"]


def _recheck_certificates(res) -> None:
    """Refuse a :class:`ToleranceResult` whose certificates fail the numpy re-check or were
    computed for another closed loop (moved to another ``H``, gain or attack)."""
    from .._recheck import _fail
    from ._loops import attacked_gain, full_loops, gain_matrix, modal_loops
    from .certificates import recheck

    name = "ToleranceResult"
    if not res.certificates:
        return
    try:
        from ..attacks import GainAttack

        ga = GainAttack(attacked_kv=res.attacked_kv, targets=res.targets)
        K = gain_matrix(res.K, res.model)
        Kg = attacked_gain(K, ga)
        mask = ga.target_mask(res.topology.n)
        if res.method == "full":
            loops = full_loops(res.topology, res.model, K, Kg, mask)
        else:
            loops = modal_loops(res.topology, res.model, K, Kg)
    except (TypeError, ValueError) as exc:
        raise _fail(name, "certificates", f"the closed loop cannot be rebuilt: {exc}", exc) from exc
    for k, c in enumerate(res.certificates):
        b = 0 if res.method == "full" else int(c.block)
        if not 0 <= b < loops.blocks:
            raise _fail(name, "certificates", f"certificate {k}: no block {b} in this loop")
        if c.method != res.method:
            raise _fail(
                name,
                "certificates",
                f"certificate {k}: method {c.method!r} is not the result's {res.method!r}",
            )
        if c.states != loops.states:
            raise _fail(
                name,
                "certificates",
                f"certificate {k}: written for {c.states}-state vehicles, the stored model "
                f"has {loops.states}",
            )
        for key in ("S", "G", "ES", "EG", "Q"):
            want = getattr(loops, key)[b]
            got = np.asarray(getattr(c, key), dtype=float)
            if got.shape != want.shape or not np.allclose(
                got, want, rtol=1e-9, atol=1e-12 * max(1.0, float(np.abs(want).max()))
            ):
                raise _fail(
                    name,
                    "certificates",
                    f"certificate {k}: its map {key} is not the stored closed loop's "
                    "(topology, model, gain or attack differ)",
                )
        mu = recheck(c)
        if not dataclasses.replace(c, contraction=mu).valid:
            raise _fail(name, "certificates", f"certificate {k}: the numpy re-check fails")


def _opt(x):
    return None if x is None else float(x)


#: The keys of a class in each family (the columns of :meth:`ToleranceResult.to_frame`).
CLASS_KEYS = {"dwell": ("max_attack", "min_gap"), "average": ("zeta0", "tau0", "F0", "f0")}


def _class_budget(family: str, klass: dict) -> float:
    """The budget of a class: ``a/(a + g)`` (dwell) or ``τ₀`` (average)."""
    if family == "dwell":
        return DwellTime(klass["max_attack"], klass["min_gap"]).fraction
    return float(klass["tau0"])


def _stats_from_dict(data: dict) -> SolverStats:
    """:class:`SolverStats` from its dict, or from the ``{"solver", "solves", "solve_time"}``
    dict written by versions before the split (status then unknown)."""
    if "num_solves" in data:
        return SolverStats.from_dict(data)
    return SolverStats(
        solver=data["solver"],
        status="unknown",
        num_solves=int(data["solves"]),
        solve_time=float(data["solve_time"]),
    )


@dataclass(frozen=True, eq=False)
class ToleranceResult(_serial.Record):
    """The tolerable attack budget, bracketed: ``certified ≤ tolerable < falsified``.

    Attributes
    ----------
    family : {"dwell", "average"}
    query : dict
        The class asked about (``DwellTime`` or ``AttackBudget`` as a dict).
    query_budget : float
        Its budget (``a/(a+g)`` or ``τ₀``).
    status : {"certified", "falsified", "open"}
        What is known about the query class.
    certified_budget, falsified_budget : float or None
        Ends of the bracket (``None``: nothing certified / nothing falsified).
    certified_class, falsified_class : dict or None
        The classes at the two ends (``{"max_attack", "min_gap"}`` or a budget dict).
    one_step_budget : float or None
        Best one-step quadratic certificate (mode-wise ``P``, ``σ = 0``) for comparison.
    one_step_limit : float or None
        Spectral limit of any one-step quadratic certificate.
    certificates : tuple of EpisodeCertificate
        Re-checked certificates of the certified class (one per mode, or one full).
    counterexamples : tuple of Counterexample
        Reproducible schedules of the falsified class.
    sigma : float or ndarray
        Static trigger threshold (``0``: broadcast every step).
    attacked_kv : float
    targets : tuple of int or None
    method : {"modal", "full"}
    timings : dict
        Seconds spent on each bound: ``certificate``, ``search``, ``one_step``.
    solver_stats : SolverStats
        Solver name, status of the last solve, number of solves and their wall time.
    notes : tuple of str
    """

    family: str
    query: dict
    query_budget: float
    status: str
    certified_budget: float | None
    falsified_budget: float | None
    certified_class: dict | None
    falsified_class: dict | None
    one_step_budget: float | None
    one_step_limit: float | None
    certificates: tuple[EpisodeCertificate, ...] = field(repr=False)
    counterexamples: tuple[Counterexample, ...] = field(repr=False)
    sigma: float | np.ndarray
    attacked_kv: float
    targets: tuple[int, ...] | None
    method: str
    K: np.ndarray = field(repr=False)
    topology: Topology = field(repr=False)
    model: PlatoonModel = field(repr=False)
    timings: dict = field(repr=False)
    solver_stats: SolverStats = field(repr=False)
    notes: tuple[str, ...] = field(repr=False, default=())

    _codec_read = _serial.codec(decode={"solver_stats": _stats_from_dict})

    @classmethod
    def from_dict(cls, data) -> ToleranceResult:
        """Inverse of :meth:`to_dict`; every episode certificate is re-checked, never trusted.

        Each certificate's maps must be those of the stored topology, model, gain and attack
        (rebuilt here: the full ``nN`` maps of any ``H``, or ``A − λ_l B K`` of the modes of a
        symmetric ``H``) and its contractions are recomputed with numpy
        (:func:`~platoon_design.tolerance.certificates.recheck`); a certificate that fails
        either is refused.

        Raises
        ------
        SerializationError
            Bad data, or a certificate that does not hold for the stored closed loop.
        """
        res = _serial.from_dict(cls, data, **cls._codec_read)
        _recheck_certificates(res)
        return res

    @property
    def gap(self) -> float | None:
        """``falsified − certified`` (``None`` when an end is missing)."""
        if self.certified_budget is None or self.falsified_budget is None:
            return None
        return self.falsified_budget - self.certified_budget

    @property
    def ratio(self) -> float | None:
        """``falsified / certified``: the bracket closes to within this factor."""
        if not self.certified_budget or self.falsified_budget is None:
            return None
        return self.falsified_budget / self.certified_budget

    def __repr__(self) -> str:
        def f(x):
            return "None" if x is None else f"{x:.4g}"

        return (
            f"ToleranceResult({self.family}, query={self.query}, status={self.status!r}, "
            f"certified={f(self.certified_budget)}, falsified={f(self.falsified_budget)}, "
            f"ratio={f(self.ratio)}, one_step={f(self.one_step_budget)}, "
            f"sigma={self.sigma if isinstance(self.sigma, float) else 'per-vehicle'}, "
            f"attacked_kv={self.attacked_kv:.6g}, method={self.method!r}, "
            f"certificates={len(self.certificates)}, counterexamples={len(self.counterexamples)})"
        )

    def summary(self) -> str:
        """A few lines of text: bracket, classes, timings."""
        lines = [repr(self)]
        lines.append(f"  certified class: {self.certified_class}")
        lines.append(f"  falsified class: {self.falsified_class}")
        for ce in self.counterexamples:
            lines.append(f"  counterexample: {ce!r}")
        lines.append("  timings (s): " + ", ".join(f"{k}={v:.3g}" for k, v in self.timings.items()))
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)

    def replay(self):
        """Replay every counterexample in the simulator (list of :class:`Replay`)."""
        return [ce.replay() for ce in self.counterexamples]

    def plot(self, ax=None):
        """Draw the bracket on the budget axis: certified, open and falsified ranges.

        Returns the matplotlib axes.
        """
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(7.0, 2.0))
        vals = [
            v
            for v in (
                self.certified_budget,
                self.falsified_budget,
                self.query_budget,
                self.one_step_budget,
            )
            if v is not None
        ]
        top = min(1.0, 1.3 * max([*vals, 0.05]))
        c = self.certified_budget or 0.0
        f = self.falsified_budget
        ax.axvspan(0.0, c, color="tab:green", alpha=0.35, label=f"certified ≤ {c:.4g}")
        ax.axvspan(c, top if f is None else f, color="0.85", label="open")
        if f is not None:
            ax.axvspan(f, top, color="tab:red", alpha=0.35, label=f"falsified ≥ {f:.4g}")
        ax.axvline(self.query_budget, color="k", ls="--", label=f"query {self.query_budget:.4g}")
        if self.one_step_budget is not None:
            ax.axvline(
                self.one_step_budget,
                color="tab:blue",
                ls=":",
                label=f"one-step {self.one_step_budget:.3g}",
            )
        ax.set_xlim(0.0, top)
        ax.set_yticks([])
        ax.set_xlabel("attacked fraction a/(a+g)" if self.family == "dwell" else "τ₀")
        ax.set_title(
            f"tolerable budget ({self.family}, σ = {_sigma_text(self.sigma)}, "
            f"attacked k_v = {self.attacked_kv:.4g}): {self.status}"
        )
        ax.legend(loc="upper right", fontsize=7, ncol=2)
        return ax

    def to_frame(self):
        """The evidence as a tidy table: one row per certificate, then per counterexample.

        Returns
        -------
        pandas.DataFrame
            Columns: ``evidence`` (``"certificate"`` or ``"counterexample"``), ``status``
            (``"certified"`` or ``"falsified"``: what the row proves about its class),
            ``budget`` (the budget of the row's class: ``a/(a+g)`` or ``τ₀``), the class
            keys (``max_attack, min_gap`` or ``zeta0, tau0, F0, f0``: the certificate's
            ``klass``, the counterexample's ``within``), ``block`` and ``eigenvalue`` (the
            mode), then the certificate's ``margin``, ``rate`` and ``valid`` and the
            counterexample's ``kind``, ``spectral_radius``, ``growth`` and
            ``attacked_fraction`` (``NaN``/``None`` where a column does not apply).
            ``attrs`` holds the bracket: ``family``, ``query``, ``query_budget``,
            ``status``, ``certified_budget``, ``falsified_budget``, ``ratio``,
            ``attacked_kv``, ``method``.

        Raises
        ------
        MissingDependencyError
            pandas is not installed (an :class:`ImportError`).

        Examples
        --------
        >>> from platoon_design import Topology, design_gains
        >>> from platoon_design.tolerance import DwellTime, attack_tolerance
        >>> gd = design_gains(Topology.bidirectional(3), xi=0.98 ** 0.5)
        >>> res = attack_tolerance(gd, attack=DwellTime(12, 88), one_step=False)
        >>> df = res.to_frame()
        >>> len(df) == len(res.certificates) + len(res.counterexamples)
        True
        >>> bool(df.loc[df.evidence == "certificate", "valid"].all())
        True
        >>> df.attrs["certified_budget"] == res.certified_budget
        True
        """
        rows = [_evidence_row(self.family, "certificate", c) for c in self.certificates]
        rows += [_evidence_row(self.family, "counterexample", ce) for ce in self.counterexamples]
        names = ["evidence", "status", "budget", *CLASS_KEYS[self.family], *_EVIDENCE_COLUMNS]
        cols = {name: [row[name] for row in rows] for name in names}
        attrs = {
            "family": self.family,
            "query": dict(self.query),
            "query_budget": self.query_budget,
            "status": self.status,
            "certified_budget": self.certified_budget,
            "falsified_budget": self.falsified_budget,
            "ratio": self.ratio,
            "attacked_kv": self.attacked_kv,
            "method": self.method,
        }
        return _frames.frame("ToleranceResult.to_frame", cols, attrs=attrs)


#: The columns of :meth:`ToleranceResult.to_frame` after the class keys.
_EVIDENCE_COLUMNS = ("block", "eigenvalue", "margin", "rate", "valid", "kind")
_EVIDENCE_COLUMNS += ("spectral_radius", "growth", "attacked_fraction")


def _evidence_row(family: str, evidence: str, item) -> dict:
    """One row of :meth:`ToleranceResult.to_frame` for a certificate or a counterexample."""
    cert = evidence == "certificate"
    klass = item.klass if cert else item.within
    return {
        "evidence": evidence,
        "status": "certified" if cert else "falsified",
        "budget": _class_budget(family, klass),
        **{key: klass[key] for key in CLASS_KEYS[family]},
        "block": item.block,
        "eigenvalue": item.eigenvalue,
        "margin": item.margin if cert else np.nan,
        "rate": item.rate if cert else np.nan,
        "valid": item.valid if cert else None,
        "kind": None if cert else item.kind,
        "spectral_radius": np.nan if cert else item.spectral_radius,
        "growth": np.nan if cert else item.growth,
        "attacked_fraction": np.nan if cert else item.attacked_fraction,
    }


def _sigma_text(sigma) -> str:
    return "per-vehicle" if isinstance(sigma, np.ndarray) else f"{sigma:.3g}"


# ---------------------------------------------------------------------------- sweeps
@dataclass(frozen=True, eq=False)
class ToleranceSweep(_serial.Record):
    """Brackets versus ``σ`` or versus the attacked ``k_v``.

    Attributes
    ----------
    over : {"sigma", "attacked_kv"}
    values : tuple of float
    results : tuple of ToleranceResult
    """

    over: str
    values: tuple[float, ...]
    results: tuple[ToleranceResult, ...] = field(repr=False)

    @property
    def certified(self) -> np.ndarray:
        return np.array(
            [np.nan if r.certified_budget is None else r.certified_budget for r in self.results]
        )

    @property
    def falsified(self) -> np.ndarray:
        return np.array(
            [np.nan if r.falsified_budget is None else r.falsified_budget for r in self.results]
        )

    def __repr__(self) -> str:
        rows = ", ".join(
            f"{v:.4g}: [{c:.4g}, {f:.4g})"
            for v, c, f in zip(self.values, self.certified, self.falsified, strict=True)
        )
        return f"ToleranceSweep(over={self.over!r}, {rows})"

    def plot(self, ax=None):
        """Certified and falsified budgets versus the swept parameter (open range shaded)."""
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(6.0, 3.5))
        x = np.asarray(self.values, dtype=float)
        c, f = self.certified, self.falsified
        ax.fill_between(x, 0, np.nan_to_num(c), color="tab:green", alpha=0.3, label="certified")
        top = np.where(np.isnan(f), np.nanmax(np.r_[c, f, 0.05]) * 1.3, f)
        ax.fill_between(x, np.nan_to_num(c), top, color="0.85", label="open")
        ax.plot(x, c, "o-", color="tab:green")
        ax.plot(x, f, "s-", color="tab:red", label="falsified")
        if self.results:
            ax.axhline(self.results[0].query_budget, color="k", ls="--", lw=1, label="query")
        if self.over == "sigma":
            ax.set_xlabel("σ")
        else:
            ax.set_xlabel("attacked k_v")
        fam = self.results[0].family if self.results else "dwell"
        ax.set_ylabel("attacked fraction a/(a+g)" if fam == "dwell" else "τ₀")
        ax.legend(fontsize=8)
        return ax

    @property
    def ratios(self) -> np.ndarray:
        """``falsified / certified`` per value (``NaN`` where an end is missing)."""
        return np.array([np.nan if r.ratio is None else r.ratio for r in self.results])

    def to_frame(self):
        """One row per swept value: the value, both ends of the bracket and the status.

        Returns
        -------
        pandas.DataFrame
            Columns: the swept parameter (named by ``over``: ``sigma`` or ``attacked_kv``),
            ``certified``, ``falsified`` (``NaN``: no end), ``ratio`` (``falsified /
            certified``), ``status`` and ``query_budget`` of each result. ``attrs`` holds
            ``over`` and ``family``.

        Raises
        ------
        MissingDependencyError
            pandas is not installed (an :class:`ImportError`).

        Examples
        --------
        >>> from platoon_design import Topology, design_gains
        >>> from platoon_design.tolerance import DwellTime, tolerance_sweep
        >>> gd = design_gains(Topology.bidirectional(3), xi=0.98 ** 0.5)
        >>> sw = tolerance_sweep(gd, attack=DwellTime(12, 88), over="attacked_kv",
        ...                      values=[3.0, 3.5])
        >>> df = sw.to_frame()
        >>> list(df.columns[:4])
        ['attacked_kv', 'certified', 'falsified', 'ratio']
        >>> bool((df.certified.to_numpy() == sw.certified).all())
        True
        """
        cols = {
            self.over: list(self.values),
            "certified": list(self.certified),
            "falsified": list(self.falsified),
            "ratio": list(self.ratios),
            "status": [r.status for r in self.results],
            "query_budget": [r.query_budget for r in self.results],
        }
        fam = self.results[0].family if self.results else None
        attrs = {"over": self.over, "family": fam}
        return _frames.frame("ToleranceSweep.to_frame", cols, attrs=attrs)
