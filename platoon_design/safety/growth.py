r"""The worst growth of a one-step Lyapunov certificate's ``V`` over an attack class.

With ``V⁺ ≤ (1 − α)V`` on safe steps and ``V⁺ ≤ (1 + γ)V`` on attacked ones, only the number
of attacked steps in a window matters: ``G(n) = max (1+γ)^k (1−α)^{n−k}`` over the
admissible counts ``k`` of the class in ``n`` steps — a dwell class ``D(a, g)`` (closed form
per period) or an average budget (Assumptions 2–3 in steps). :func:`window_growth` is
``G(n)`` for given ``n``; :func:`growth_bounds` its supremum and the sum ``Σ √G(n)`` the
leader term of :mod:`platoon_design.safety.gaps` needs, or a typed error when the class is
not covered (``V`` may grow without bound).
"""

from __future__ import annotations

import math

import numpy as np

from ..attacks import AttackBudget
from ..errors import InfeasibleDesignError

__all__ = ["growth_bounds", "window_growth"]


#: Largest number of window lengths summed exactly for a budget class.
_MAX_WINDOWS = 20_000_000


# ---------------------------------------------------------------------------- the growth G(n)
def _log_rates(alpha: float, gamma: float | None) -> tuple[float, float]:
    return math.log1p(-alpha), (math.nan if gamma is None else math.log1p(gamma))


def _not_covered(what: str, rate: float, details: dict) -> InfeasibleDesignError:
    return InfeasibleDesignError(
        f"attack class not covered by the certificate: {what} = {rate:.6g} >= 0 per period, "
        "so V is not bounded over the class and no gap is certified",
        condition="attack class not covered",
        details=details,
    )


def window_growth(
    n, alpha: float, gamma: float | None, attack_class: dict | None, sampling_time: float
) -> np.ndarray:
    """``ln G(n)`` for window lengths ``n`` (array): the most attacked steps ``m(n)`` the class
    admits in ``n`` consecutive steps, at ``ln(1 + γ)`` each, the rest at ``ln(1 − α)``."""
    lr, lb = _log_rates(alpha, gamma)
    n = np.asarray(n, dtype=float)
    if attack_class is None:
        return n * lr
    if attack_class["kind"] == "dwell":
        a, g = attack_class["max_attack"], attack_class["min_gap"]
        q, r = np.divmod(n, a + g)
        m = q * a + np.minimum(r, a)
    else:
        sb = AttackBudget.from_dict(
            {k: v for k, v in attack_class.items() if k != "kind"}
        ).per_step(sampling_time)
        m = np.minimum(n, np.floor(sb.zeta + sb.tau * n + 1e-9))
    if not lb > lr:  # attacked steps contract more: the worst window has none
        m = np.zeros_like(n)
    return m * lb + (n - m) * lr


def growth_bounds(
    alpha: float, gamma: float | None, attack_class: dict | None, sampling_time: float
) -> tuple[float, float]:
    """``(sup_n G(n), Σ_{n≥0} √G(n))`` for the class (module docstring).

    Raises
    ------
    InfeasibleDesignError
        ``condition="attack class not covered"``: the long-run growth over the class is
        ``≥ 1`` (no bound on ``V``).
    """
    lr, lb = _log_rates(alpha, gamma)
    if attack_class is None:
        return 1.0, 1.0 / -math.expm1(lr / 2)
    if gamma is None:
        raise ValueError(
            "attack_class: the certificate has no growth rate gamma (it was designed without "
            "an attack), so it covers no attack class; pass attack_class=None"
        )
    if attack_class["kind"] == "dwell":
        a, g = attack_class["max_attack"], attack_class["min_gap"]
        per = a * lb + g * lr
        if not per < 0:
            raise _not_covered(
                f"a·ln(1+γ) + g·ln(1−α) with (a, g) = ({a}, {g})",
                per,
                {"log_growth_per_period": per, "max_attack": a, "min_gap": g},
            )
        logs = window_growth(np.arange(a + g), alpha, gamma, attack_class, sampling_time)
        sup = float(np.exp(logs.max()))
        s = float(np.exp(logs / 2).sum() / -math.expm1(per / 2))
        return sup, s
    b = AttackBudget.from_dict({k: v for k, v in attack_class.items() if k != "kind"})
    sb = b.per_step(sampling_time)
    zeta, tau = sb.zeta, sb.tau
    kappa = tau * lb + (1 - tau) * lr
    if not kappa < 0:
        raise _not_covered(
            "τ·ln(1+γ) + (1−τ)·ln(1−α)", kappa, {"log_growth_per_step": kappa, "tau": tau}
        )
    excess = max(lb - lr, 0.0) * zeta  # log G(n) <= excess + n κ
    n_end = math.ceil((excess + 80.0) / -kappa) + 1
    if n_end > _MAX_WINDOWS:
        raise ValueError(
            f"attack_class: the certificate decays too slowly over this budget (κ = {kappa:.3g} "
            f"per step): {n_end} window lengths would be needed for the bound"
        )
    logs = window_growth(np.arange(n_end), alpha, gamma, attack_class, sampling_time)
    sup = float(np.exp(logs.max()))  # beyond n_end, G(n) <= e^{-80}
    tail = math.exp((excess + n_end * kappa) / 2) / -math.expm1(kappa / 2)
    return sup, float(np.exp(logs / 2).sum() + tail)
