"""The decay-rate LMI of both gain-LMI routes, solved at a given decay rate ``α``.

:mod:`platoon_design._paper_lmi` (the paper's model, ``λ_min`` and ``λ_max``) and
:mod:`platoon_design._general_design` (the polygon vertices) compile one DPP problem with a
parameter ``α`` and search it the same way: halve ``α`` from a start until a certificate
passes the numpy re-check (:func:`first_feasible`), then bisect
(:func:`~platoon_design._bisect.bisect_best`). :class:`DecayProbe` is the solve at one ``α``:
it counts the solves and records each outcome, a solver failure counting as "not certified".
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from . import lmi
from .errors import SolverError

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
    """

    def __init__(self, prob, alpha, solver: str):
        self.prob = prob
        self.alpha = alpha
        self.solver = solver
        self.num_solves = 0
        self.outcome: dict[float, str] = {}

    def __call__(self, a: float) -> str | None:
        """Solve at ``α = a``: the solver status when it reports a solution, else ``None``."""
        self.alpha.value = a
        self.num_solves += 1
        try:
            ok, status, _ = lmi.solve(self.prob, self.solver, what="the decay-rate LMI", warn=False)
        except SolverError as exc:
            self.outcome[a] = f"solver failure: {exc}"
            return None  # a failed step certifies nothing: treat as not certified
        self.outcome[a] = status
        return status if ok else None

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
