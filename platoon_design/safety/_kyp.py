r"""Discrete-time KYP (bounded-real) certificates of frequency-wise bounds.

For ``x⁺ = A x + B w`` with two outputs ``y₁ = F₁ [x; w]`` and ``y₂ = F₂ [x; w]`` and ``A``
Schur stable, the KYP lemma says

``|y₁(e^{jθ})|² ≤ t |y₂(e^{jθ})|²`` for every ``θ``  ⟺  ``∃ P = Pᵀ``:
``M(P, t) = [AᵀPA − P, AᵀPB; BᵀPA, BᵀPB] + F₁ᵀF₁ − t F₂ᵀF₂ ⪯ 0``.

With ``F₂ = [0, 1]`` this is the bounded-real lemma ``‖w → y₁‖∞ ≤ √t``; with ``y₂ = e_{i−1}``,
``y₁ = e_i`` it bounds the link ``|T_i / T_{i−1}| ≤ √t``. The certificate is solved strictly
(``M ⪯ −ε I`` in scaled coordinates) and re-checked with numpy: the largest eigenvalue of
``M(P, t)`` must be ``≤ 0``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import _serial, lmi
from ..errors import CertificateSearchError, InfeasibleDesignError

__all__ = ["KYPCertificate", "kyp_matrix", "solve_kyp"]


def kyp_matrix(A, B, F1, F2, P, t) -> np.ndarray:
    """``M(P, t)`` of the module docstring (numpy, symmetrised)."""
    AB = np.hstack([A, B])
    n = A.shape[0]
    M = AB.T @ P @ AB
    M[:n, :n] -= P
    M += np.outer(F1, F1) - t * np.outer(F2, F2)
    return 0.5 * (M + M.T)


@dataclass(frozen=True, eq=False)
class KYPCertificate(_serial.Record):
    """A KYP certificate ``|y₁| ≤ γ |y₂|`` at every frequency, re-checked on construction.

    Attributes
    ----------
    what : str
        Which bound (e.g. ``"link 2: e_1 -> e_2"`` or ``"end to end: w -> e_N"``).
    gamma : float
        The certified bound ``γ = √t``.
    P : ndarray
        The KYP matrix.
    A, B, F1, F2 : ndarray
        The system it certifies (module docstring).
    max_eig : float
        Largest eigenvalue of ``M(P, γ²)`` (numpy re-check; ``≤ 0``).
    status : str
        The solver's status.

    Raises
    ------
    InfeasibleDesignError
        The re-check fails (``M(P, γ²)`` has a positive eigenvalue).
    """

    what: str
    gamma: float
    P: np.ndarray = field(repr=False)
    A: np.ndarray = field(repr=False)
    B: np.ndarray = field(repr=False)
    F1: np.ndarray = field(repr=False)
    F2: np.ndarray = field(repr=False)
    max_eig: float = float("nan")
    status: str = ""

    def __post_init__(self) -> None:
        M = kyp_matrix(self.A, self.B, self.F1, self.F2, self.P, self.gamma**2)
        lam = float(np.linalg.eigvalsh(M).max())
        object.__setattr__(self, "max_eig", lam)
        if not lam <= 0.0:
            raise InfeasibleDesignError(
                f"KYP certificate of {self.what} fails its numpy re-check: the largest "
                f"eigenvalue of M(P, gamma^2) is {lam:.3e} > 0 (gamma = {self.gamma:.6g})",
                condition="KYP re-check",
                details={"max_eig": lam, "gamma": self.gamma},
            )


def _balance(A, B):
    """A diagonal similarity that balances ``A`` (better conditioned SDP); ``T⁻¹AT``, ``T⁻¹B``."""
    import scipy.linalg as sla

    if A.shape[0] == 0:
        return A, B, np.ones(0)
    _, (s, _) = sla.matrix_balance(A, permute=False, separate=True)
    return (A * s[None, :]) / s[:, None], B / s[:, None], s


def solve_kyp(
    A, B, F1, F2, *, what: str, solver: str = "CLARABEL", margin: float = 1e-7
) -> KYPCertificate:
    """Smallest ``γ`` with ``|y₁| ≤ γ |y₂|`` at every frequency, with its KYP certificate.

    Parameters
    ----------
    A, B : ndarray
        Schur-stable system, one input.
    F1, F2 : ndarray, shape (n + 1,)
        The two outputs ``y = F [x; w]``.
    what : str
        Name of the bound (messages).
    solver : str, default "CLARABEL"
    margin : float, default 1e-7
        Strictness ``M ⪯ −margin·s·I`` with ``s`` the scale of the data.

    Raises
    ------
    InfeasibleDesignError
        No finite bound (``y₂`` vanishes where ``y₁`` does not).
    SolverError
        The solver failed, or its point fails the numpy re-check
        (:class:`~platoon_design.errors.CertificateSearchError`).
    """
    import cvxpy as cp

    A = np.asarray(A, float)
    B = np.asarray(B, float).reshape(-1, 1)
    n = A.shape[0]
    Ab, Bb, s = _balance(A, B)
    # y = F [x; w] = F [T xb; w]
    Ts = np.r_[s, 1.0]
    F1b = np.asarray(F1, float) * Ts
    F2b = np.asarray(F2, float) * Ts
    scale = max(float(np.abs(F1b).max()), float(np.abs(F2b).max()), 1e-300)
    F1b, F2b = F1b / scale, F2b / scale
    P = cp.Variable((n, n), symmetric=True)
    t = cp.Variable()
    AB = np.hstack([Ab, Bb])
    E = np.zeros((n, n + 1))
    E[:, :n] = np.eye(n)
    M = AB.T @ P @ AB - E.T @ P @ E + np.outer(F1b, F1b) - t * np.outer(F2b, F2b)
    M = 0.5 * (M + M.T)
    prob = cp.Problem(cp.Minimize(t), [M << -margin * np.eye(n + 1)])
    ok, status, _ = lmi.solve(prob, solver, what=f"the KYP LMI of {what}", warn=True)
    if not ok:
        raise InfeasibleDesignError(
            f"no KYP certificate of {what}: the LMI is infeasible (status {status!r})",
            condition="KYP LMI",
        )
    Pb = np.asarray(P.value, float)
    # back to the original coordinates: xb = T⁻¹ x, so P = T⁻ᵀ Pb T⁻¹ and F unscaled
    Pn = (Pb / s[:, None] / s[None, :]) * scale**2
    tv = float(t.value)
    # the strict margin leaves room: certify the solver's t, nudged up by its accuracy
    for bump in (0.0, 1e-9, 1e-7, 1e-5):
        g = float(np.sqrt(max(tv, 0.0) * (1 + bump) + bump))
        try:
            return KYPCertificate(
                what, g, Pn, A, B, np.asarray(F1, float), np.asarray(F2, float), status=status
            )
        except InfeasibleDesignError:
            continue
    try:
        return KYPCertificate(
            what, g, Pn, A, B, np.asarray(F1, float), np.asarray(F2, float), status=status
        )
    except InfeasibleDesignError as exc:
        # the solver reported a solution that is none: a solver fault, not a proof that no
        # bound exists (issue 24.3)
        raise CertificateSearchError(
            f"{solver} returned status {status!r} for the KYP LMI of {what}, but its point "
            f"fails the numpy re-check: {exc}",
            condition="KYP re-check",
            details=exc.details,
        ) from exc
