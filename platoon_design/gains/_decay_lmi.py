"""The decay-rate LMI of both gain-LMI routes, solved at a given decay rate ``α``.

:mod:`platoon_design.gains._paper_lmi` (the paper's model, ``λ_min`` and ``λ_max``) and
:mod:`platoon_design.gains._general_design` (the polygon vertices) compile one DPP problem with a
parameter ``α`` and search it the same way: halve ``α`` from a start until a certificate
passes the numpy re-check (:func:`first_feasible`), then bisect
(:func:`~platoon_design._bisect.bisect_best`). :class:`DecayProbe` is the solve at one ``α``:
it counts the solves and records each outcome; a solver failure (an exception, an error or
inaccurate-infeasible status, non-finite values), after the retries of
:func:`~platoon_design.lmi.solve_retried`, is raised as
:class:`~platoon_design.errors.SolverError` (issue 24.3). The two searches call
:meth:`DecayProbe.undecided`, which lets them go on past a failed ``α`` and then warns
(:meth:`DecayProbe.report_failures`); a search with no certified ``α`` ends in
:class:`~platoon_design.errors.InfeasibleDesignError` only when the smallest ``α`` was
*proved* infeasible, else in :class:`~platoon_design.errors.SolverError`.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

from .. import lmi
from ..errors import SolverError, SolverInaccurateWarning

__all__ = ["DecayProbe", "first_feasible"]


class DecayProbe:
    """The decay-rate LMI ``prob`` solved at ``α`` (its parameter ``alpha``).

    Parameters
    ----------
    prob : cvxpy.Problem
        The compiled DPP problem.
    alpha : cvxpy.Parameter
        Its decay-rate parameter.
    solver : str
        The cvxpy solver name.

    Attributes
    ----------
    num_solves : int
        Solves so far.
    outcome : dict
        ``α`` → the solver status, or ``"solver failure: …"``.
    failures : int
        Failures absorbed by :meth:`undecided`.
    """

    def __init__(self, prob, alpha, solver: str):
        self.prob = prob
        self.alpha = alpha
        self.solver = solver
        self.num_solves = 0
        self.outcome: dict[float, str] = {}
        self.failures = 0

    def __call__(self, a: float) -> str | None:
        """Solve at ``α = a``: the solver status when it reports a solution, ``None`` when it
        proves the LMI infeasible; :class:`~platoon_design.errors.SolverError` (recorded in
        :attr:`outcome`) on a solver failure, which proves nothing either way."""
        self.alpha.value = a
        self.num_solves += 1
        try:
            ok, status, _ = lmi.solve_retried(
                self.prob, self.solver, what="the decay-rate LMI", warn=False
            )
        except SolverError as exc:
            self.outcome[a] = f"solver failure: {exc}"
            raise
        self.outcome[a] = status
        return status if ok else None

    def undecided(self, a: float) -> str | None:
        """:meth:`__call__` for a search step that can go on without an answer at ``a``.

        A solver failure (after the retries) proves nothing at ``a``: it is counted in
        :attr:`failures` and ``None`` is returned, so the search moves on as if ``a`` were not
        certified; every point it returns is still re-checked with numpy, and
        :meth:`report_failures` says that the bracket's upper end is then no proof.
        """
        try:
            return self(a)
        except SolverError:
            self.failures += 1
            return None

    def report_failures(self, margins: dict) -> None:
        """After a search through :meth:`undecided`: when solves failed, record their number
        in ``margins["solver_failures"]`` and emit
        :class:`~platoon_design.errors.SolverInaccurateWarning` (the certified decay is
        re-checked; only ``bisection_upper`` may be below the true limit)."""
        if not self.failures:
            return
        margins["solver_failures"] = self.failures
        first = next(v for v in self.outcome.values() if v.startswith("solver failure"))
        warnings.warn(
            f"{self.solver} failed on {self.failures} of {self.num_solves} solves of the "
            f"decay-rate LMI ({first}); those decay rates count as undecided, so the certified "
            "decay (re-checked with numpy) holds but the bisection's upper end is no proof",
            SolverInaccurateWarning,
            stacklevel=lmi.user_stacklevel(),
        )

    def smallest(self) -> tuple[float, str]:
        """The smallest ``α`` tried and its outcome."""
        a = min(self.outcome)
        return a, self.outcome[a]


def first_feasible(
    feasible: Callable[[float], Any], start: float, *, floor: float
) -> tuple[float, float, Any]:
    """Try ``α = start, start/2, …`` while ``α > floor`` until ``feasible(α)`` is not ``None``.

    Returns
    -------
    alpha : float
        The first ``α`` that held (the first at or below ``floor`` when none did).
    hi : float
        The ``α`` tried before it (``1.0`` when the first held).
    result
        ``feasible(alpha)``, or ``None`` when none held.
    """
    hi, a = 1.0, start
    while a > floor:
        res = feasible(a)
        if res is not None:
            return a, hi, res
        hi, a = a, a * 0.5
    return a, hi, None
