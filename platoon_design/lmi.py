"""Solving and re-checking linear matrix inequalities.

Every SDP in the toolbox goes through :func:`solve`, which pins the solver, reads the
status and sorts it into three disjoint buckets (cvxpy's convention), public so that no
module keeps its own copy:

* :data:`OPTIMAL_STATUSES` (``optimal``) → solution present;
* :data:`INACCURATE_STATUSES` (``optimal_inaccurate``) → solution present, with a
  :class:`~platoon_design.errors.SolverInaccurateWarning`;
* :data:`INFEASIBLE_STATUSES` (``infeasible`` / ``unbounded``) → reported to the caller, who
  raises :class:`~platoon_design.errors.InfeasibleDesignError` naming the failed condition
  (or, for a problem that is feasible and bounded by construction, a
  :class:`~platoon_design.errors.SolverError`);
* anything else — an *inaccurate* infeasibility (:data:`INACCURATE_INFEASIBLE_STATUSES`: the
  solver stopped short of a proof), an error status, an exception inside the solver, or a
  solution status whose variables hold missing or non-finite values →
  :class:`~platoon_design.errors.SolverError`: a solver fault is never read as a
  mathematical answer (issue 24.3).

:func:`classify` maps a status string to its bucket.

A returned point is never trusted: callers re-check the certificate with numpy eigenvalues
(:func:`min_eig`, :func:`generalized_max_eig`) and report the margin found.
"""

from __future__ import annotations

import os
import sys
import time
import warnings
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING

import numpy as np

from .errors import SolverError, SolverInaccurateWarning

if TYPE_CHECKING:
    import cvxpy as cp

__all__ = [
    "INACCURATE_INFEASIBLE_STATUSES",
    "INACCURATE_STATUSES",
    "INFEASIBLE_STATUSES",
    "OPTIMAL_STATUSES",
    "RETRY_REGULARISATION",
    "SolverStats",
    "act_on",
    "check_finite",
    "check_solver",
    "classify",
    "generalized_max_eig",
    "generalized_max_eigs",
    "installed_solvers",
    "min_eig",
    "rel_max_eig",
    "solve",
    "solve_retried",
    "sym",
    "user_stacklevel",
]

# cvxpy's status strings (``cvxpy.OPTIMAL`` etc.), written out so that this module imports
# cvxpy only when a problem is solved (tests/test_lmi.py compares them with cvxpy's).
#: Statuses with an accurate solution.
OPTIMAL_STATUSES: frozenset[str] = frozenset({"optimal"})
#: Statuses with a solution the solver flags as inaccurate (accepted with a warning; re-checked).
INACCURATE_STATUSES: frozenset[str] = frozenset({"optimal_inaccurate"})
#: Statuses that prove infeasibility or unboundedness: no solution.
INFEASIBLE_STATUSES: frozenset[str] = frozenset({"infeasible", "unbounded"})
#: Infeasibility or unboundedness claimed *inaccurately*: no proof of anything, a solver
#: failure (bucket ``"error"``, :class:`~platoon_design.errors.SolverError`).
INACCURATE_INFEASIBLE_STATUSES: frozenset[str] = frozenset(
    {"infeasible_inaccurate", "unbounded_inaccurate"}
)


@dataclass(frozen=True)
class SolverStats:
    """What the solver did: name, final status, number of solves and wall time (s)."""

    solver: str
    status: str
    num_solves: int
    solve_time: float

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> SolverStats:
        return cls(**data)


_INSTALLED: list[str] | None = None


def installed_solvers() -> list[str]:
    """``cvxpy.installed_solvers()``, asked once per process (it costs about a millisecond)."""
    global _INSTALLED
    if _INSTALLED is None:
        import cvxpy as cp

        _INSTALLED = list(cp.installed_solvers())
    return _INSTALLED


def _clarabel_installed() -> bool:
    """Whether Clarabel imports (what puts ``"CLARABEL"`` in cvxpy's installed solvers)."""
    global _CLARABEL
    if _CLARABEL is None:
        try:
            import clarabel  # noqa: F401
        except ImportError:
            _CLARABEL = False
        else:
            _CLARABEL = True
    return _CLARABEL


_CLARABEL: bool | None = None


def check_solver(solver) -> str:
    """Validate a cvxpy solver name (case-insensitive) and return it upper-cased.

    The list of installed solvers is read once per process (:func:`installed_solvers`).

    Parameters
    ----------
    solver : str
        Name of an installed cvxpy solver, e.g. ``"CLARABEL"``.
    """
    if not isinstance(solver, str):
        raise TypeError(
            f"solver must be a string naming a cvxpy solver, got {type(solver).__name__}"
        )
    name = solver.upper()
    if name == "CLARABEL" and _clarabel_installed():  # no cvxpy import for the default
        return name
    installed = installed_solvers()
    if name not in installed:
        raise ValueError(
            f"solver must be one of the installed cvxpy solvers {installed}, got {solver!r}"
        )
    return name


def classify(status: str | None) -> str:
    """Bucket of a cvxpy status: ``"optimal"``, ``"inaccurate"``, ``"infeasible"`` or ``"error"``.

    Parameters
    ----------
    status : str or None
        ``problem.status`` after a solve.

    Examples
    --------
    >>> classify("optimal"), classify("optimal_inaccurate"), classify("unbounded")
    ('optimal', 'inaccurate', 'infeasible')
    >>> classify("solver_error"), classify("infeasible_inaccurate"), classify(None)
    ('error', 'error', 'error')
    """
    if status in OPTIMAL_STATUSES:
        return "optimal"
    if status in INACCURATE_STATUSES:
        return "inaccurate"
    if status in INFEASIBLE_STATUSES:
        return "infeasible"
    return "error"


def solve(
    problem: cp.Problem,
    solver: str,
    *,
    what: str,
    warn: bool = True,
    options: dict | None = None,
    warm_start: bool = False,
) -> tuple[bool, str, float]:
    """Solve ``problem`` and bucket the status (:func:`classify`).

    Parameters
    ----------
    problem : cvxpy.Problem
        The problem.
    solver : str
        cvxpy solver name.
    what : str
        Human-readable name of the problem, used in messages.
    warn : bool, default True
        Emit :class:`~platoon_design.errors.SolverInaccurateWarning` on an inaccurate
        solution (callers that re-check and may discard the point pass ``False``).
    options : dict, optional
        Extra keyword arguments for the solver (e.g. Clarabel's
        ``static_regularization_constant``).
    warm_start : bool, default False
        cvxpy's ``warm_start`` (off by default, so repeated DPP solves are independent).

    Returns
    -------
    ok : bool
        ``True`` when a solution is present (optimal or optimal_inaccurate) and every
        variable of ``problem`` holds finite values.
    status : str
        The cvxpy status string.
    seconds : float
        Wall time of the call.

    Raises
    ------
    SolverError
        On a solver exception, a status that is neither a solution nor a proof of
        infeasibility (an inaccurate infeasibility included), or a solution status whose
        variables hold missing or non-finite values.
    """
    import cvxpy as cp

    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings():
            # cvxpy's own "may be inaccurate" warning duplicates the status we act on
            warnings.filterwarnings("ignore", message="Solution may be inaccurate")
            problem.solve(solver=solver, warm_start=warm_start, **(options or {}))
    except cp.error.SolverError as exc:
        raise SolverError(f"{solver} failed while solving {what}: {exc}") from exc
    dt = time.perf_counter() - t0
    ok = act_on(problem.status, solver, what=what, warn=warn)
    if ok:
        check_finite(problem.variables(), solver, status=problem.status, what=what)
    return ok, problem.status, dt


#: cvxpy's status for each status of a direct Clarabel solve (its Clarabel interface's
#: ``STATUS_MAP``), used where a problem is handed to Clarabel without cvxpy.
CLARABEL_STATUS: dict[str, str] = {
    "Solved": "optimal",
    "PrimalInfeasible": "infeasible",
    "DualInfeasible": "unbounded",
    "AlmostSolved": "optimal_inaccurate",
    "AlmostPrimalInfeasible": "infeasible_inaccurate",
    "AlmostDualInfeasible": "unbounded_inaccurate",
    "MaxIterations": "user_limit",
    "MaxTime": "user_limit",
    "NumericalError": "solver_error",
    "InsufficientProgress": "solver_error",
    "Unsolved": "solver_error",
}


def solve_clarabel(P, q, A, b, cones, *, what: str):
    """Solve ``min ½xᵀPx + qᵀx`` s.t. ``b − Ax ∈ cones`` with Clarabel directly (no cvxpy),
    with the settings and status handling of :func:`solve`: ``(ok, status, x)``.

    A solver exception or failure status is a :class:`SolverError` naming ``what``; the other
    statuses are acted on by :func:`act_on` (an inaccurate solve warns; an infeasibility gives
    ``ok = False`` and ``x = None``); a solution with missing or non-finite values is a
    :class:`SolverError`.
    """
    import clarabel

    settings = clarabel.DefaultSettings()
    settings.verbose = False
    try:
        sol = clarabel.DefaultSolver(P, q, A, b, cones, settings).solve()
    except Exception as exc:  # what cvxpy reports as a solver failure
        raise SolverError(f"CLARABEL failed while solving {what}: {exc}") from exc
    status = CLARABEL_STATUS.get(str(sol.status), "solver_error")
    if status == "solver_error":
        raise SolverError(
            f"CLARABEL failed while solving {what}: Solver 'CLARABEL' failed. Try another "
            "solver, or solve with verbose=True for more information."
        )
    if not act_on(status, "CLARABEL", what=what):
        return False, status, None
    x = np.asarray(sol.x, dtype=float)
    if x.shape != np.shape(q) or not np.isfinite(x).all():
        raise SolverError(
            f"CLARABEL returned status {status!r} for {what} but its solution holds missing "
            "or non-finite values"
        )
    return True, status, x


#: Clarabel static regularisation of the retries after a solver failure (:func:`solve_retried`).
RETRY_REGULARISATION: tuple[float, ...] = (1e-7, 1e-6, 1e-5)


def solve_retried(
    problem: cp.Problem,
    solver: str,
    *,
    what: str,
    warn: bool = True,
    regularisation: tuple[float, ...] = RETRY_REGULARISATION,
) -> tuple[bool, str, float]:
    """:func:`solve`, retried with more Clarabel static regularisation after a solver failure.

    Clarabel occasionally stops with ``NumericalError`` (a KKT factorisation failure) or an
    inaccurate status on a problem it solves once regularised a little more; each value of
    ``regularisation`` is tried in turn (other solvers are not retried). A proof of
    infeasibility is an answer, not retried.

    Parameters
    ----------
    problem : cvxpy.Problem
        The problem.
    solver : str
        cvxpy solver name.
    what : str
        Human-readable name of the problem, used in messages.
    warn : bool, default True
        As in :func:`solve`.
    regularisation : tuple of float, default :data:`RETRY_REGULARISATION`
        Clarabel's ``static_regularization_constant`` of the retries.

    Returns
    -------
    tuple
        ``(ok, status, seconds)`` as :func:`solve` (the seconds of every attempt).

    Raises
    ------
    SolverError
        When every attempt failed (the message holds the first and the last failure).
    """
    t0 = time.perf_counter()
    try:
        ok, status, _ = solve(problem, solver, what=what, warn=warn)
        return ok, status, time.perf_counter() - t0
    except SolverError as exc:
        if solver != "CLARABEL" or not regularisation:
            raise
        first = exc
    last = first
    for reg in regularisation:
        opts = {"static_regularization_constant": reg}
        try:
            ok, status, _ = solve(problem, solver, what=what, warn=warn, options=opts)
        except SolverError as exc:
            last = exc
            continue
        return ok, status, time.perf_counter() - t0
    raise SolverError(
        f"{first} (also with static regularisation up to {max(regularisation):g}: {last})"
    ) from last


def check_finite(variables, solver: str, *, status: str | None, what: str) -> None:
    """Raise :class:`SolverError` when a variable of a reported solution is missing or not
    finite (a solver fault, never a certificate).

    Parameters
    ----------
    variables : iterable of cvxpy.Variable
        The problem's variables after the solve.
    solver : str
        Solver name, for the message.
    status : str or None
        The status the solver reported.
    what : str
        Human-readable name of the problem.
    """
    for v in variables:
        val = v.value
        if val is None or not np.all(np.isfinite(val)):
            raise SolverError(
                f"{solver} returned status {status!r} for {what} but its solution holds "
                f"missing or non-finite values (variable {v.name()})"
            )


def act_on(status: str | None, solver: str, *, what: str, warn: bool = True) -> bool:
    """What a status means for the caller: ``True`` with a solution (an inaccurate one with a
    :class:`SolverInaccurateWarning` when ``warn``), ``False`` for a proof of infeasibility or
    unboundedness; :class:`SolverError` for anything else (an inaccurate infeasibility too).

    Parameters
    ----------
    status : str or None
        A cvxpy status string.
    solver : str
        Solver name, for the messages.
    what : str
        Human-readable name of the problem.
    warn : bool, default True
        Warn on an inaccurate solution.

    Examples
    --------
    >>> act_on("optimal", "CLARABEL", what="a test"), act_on("infeasible", "CLARABEL", what="a test")
    (True, False)
    """
    bucket = classify(status)
    if bucket == "optimal":
        return True
    if bucket == "inaccurate":
        if warn:
            warn_inaccurate(solver, what)
        return True
    if bucket == "infeasible":
        return False
    if status in INACCURATE_INFEASIBLE_STATUSES:
        raise SolverError(
            f"{solver} returned status {status!r} for {what}: an inaccurate infeasibility is "
            "no proof, so the answer is unknown"
        )
    raise SolverError(f"{solver} returned status {status!r} for {what}")


def warn_inaccurate(solver: str, what: str) -> None:
    """Emit :class:`SolverInaccurateWarning` for an accepted ``optimal_inaccurate`` solution.

    The warning points at the caller's line outside the toolbox (:func:`user_stacklevel`).
    """
    warnings.warn(
        f"{solver} returned optimal_inaccurate for {what}; the certificate is re-checked "
        "independently",
        SolverInaccurateWarning,
        stacklevel=user_stacklevel(),
    )


_PACKAGE_DIR = os.path.dirname(os.path.abspath(__file__)) + os.sep


def user_stacklevel() -> int:
    """``stacklevel`` for :func:`warnings.warn` that names the first frame outside the package.

    Counted from the function that calls :func:`warnings.warn` (the caller of this helper), so
    a warning raised deep inside the toolbox is attributed to the user's call, whatever the
    depth (Python 3.12's ``skip_file_prefixes`` does the same).

    Examples
    --------
    >>> user_stacklevel() >= 1
    True
    """
    frame = sys._getframe(1)  # the function that will call warnings.warn
    level = 1
    while frame is not None and os.path.abspath(frame.f_code.co_filename).startswith(_PACKAGE_DIR):
        frame = frame.f_back
        level += 1
    return level


def sym(M: np.ndarray) -> np.ndarray:
    """Symmetric part ``(M + Mᵀ)/2`` of ``M`` (last two axes).

    Parameters
    ----------
    M : array_like
        Square matrix or stack of square matrices.
    """
    M = np.asarray(M, dtype=float)
    return 0.5 * (M + np.swapaxes(M, -1, -2))


def min_eig(M: np.ndarray) -> float:
    """Smallest eigenvalue of the symmetric part of ``M`` (numpy, independent of the solver).

    Parameters
    ----------
    M : array_like
        Square matrix or stack of square matrices (the minimum over the stack is returned).
    """
    return float(np.linalg.eigvalsh(sym(M))[..., 0].min())


def generalized_max_eig(M: np.ndarray, P: np.ndarray) -> float:
    """Largest ``μ`` with ``xᵀMx = μ xᵀPx`` for symmetric ``M`` and ``P ≻ 0``.

    Computed through the Cholesky factor of ``P``; ``P`` must be positive definite.

    Parameters
    ----------
    M : array_like
        Symmetric matrix.
    P : array_like
        Symmetric positive definite matrix of the same size.
    """
    return generalized_max_eigs((M,), P)[0]


def generalized_max_eigs(Ms, P: np.ndarray) -> list[float]:
    """:func:`generalized_max_eig` of each ``M`` in ``Ms`` against one ``P``.

    ``P`` is factored once; each value is the same floating-point number as
    ``generalized_max_eig(M, P)``.

    Parameters
    ----------
    Ms : iterable of array_like
        Symmetric matrices.
    P : array_like
        Symmetric positive definite matrix of their size.
    """
    Lc = np.linalg.cholesky(sym(P))
    Li = np.linalg.inv(Lc)
    return [float(np.linalg.eigvalsh(sym(Li @ sym(M) @ Li.T))[-1]) for M in Ms]


def _asdict_stats(stats: SolverStats | None) -> dict | None:
    return None if stats is None else stats.to_dict()


def rel_max_eig(M: np.ndarray) -> float:
    """Sign-exact, scale-aware largest eigenvalue of a symmetric matrix or stack of blocks.

    Each block is first equilibrated by the congruence ``D M D`` with ``D = diag(|M_ii|^(-1/2))``
    (Sylvester's law of inertia: the sign of every eigenvalue is unchanged), so that blocks of
    very different magnitude (a large multiplier next to a small ``P``) do not hide the sign
    of the largest eigenvalue in rounding; the value is then relative to the spectral norm,
    maximised over the blocks of a stack ``(..., n, n)``.

    Parameters
    ----------
    M : ndarray, shape (n, n) or (..., n, n)
        A symmetric matrix or a stack of symmetric blocks.

    Returns
    -------
    float
        ``max_b λ_max(D_b M_b D_b) / ‖D_b M_b D_b‖₂``: its sign is that of the largest
        eigenvalue of the worst block.

    Examples
    --------
    >>> float(rel_max_eig(np.diag([-1e-12, -1.0])))
    -1.0
    >>> float(rel_max_eig(np.array([[[-2.0, 0.0], [0.0, 1.0]], [[-1.0, 0.0], [0.0, -3.0]]])))
    1.0
    """
    d = np.abs(np.diagonal(M, axis1=-2, axis2=-1))
    d = np.where(d > 0, 1.0 / np.sqrt(np.where(d > 0, d, 1.0)), 1.0)
    Ms = d[..., :, None] * M * d[..., None, :]
    ev = np.linalg.eigvalsh(Ms)
    return float((ev[..., -1] / np.abs(ev).max(axis=-1)).max())
