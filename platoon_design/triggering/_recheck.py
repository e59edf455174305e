"""The numpy re-check of a TriggeringDesign read from JSON (issue 23): :mod:`platoon_design._recheck`
states the rule; this module sits with the result it re-checks so that imports point down."""

from __future__ import annotations

import math

from .._recheck import _fail

__all__ = ["triggering_design"]


def triggering_design(td) -> None:
    """Re-check a :class:`~platoon_design.triggering.TriggeringDesign` read from JSON.

    Its gain design was re-checked when it was read. A ``certificate="lmi"`` design must be
    ``sound`` and its S-procedure certificate (``P``, the multipliers, ``σ``, ``α``, ``γ``, the
    budget) must pass :func:`platoon_design.triggering.certificates.recheck` at every
    eigenvalue of ``H`` (for the dynamic rule with its ``ρ, ϑ, θ`` band); the paper's figures
    (``certificate="paper"``) are no certificate and must say so (``sound = False``).

    Parameters
    ----------
    td : TriggeringDesign

    Raises
    ------
    SerializationError
        A check fails (the message names the field).
    """
    from .certificates import Certificate, recheck

    name = "TriggeringDesign"
    if td.certificate == "paper":
        if td.sound:
            raise _fail(
                name, "sound", "the paper's figures are no certificate (sound must be false)"
            )
        return
    if td.certificate != "lmi":
        raise _fail(name, "certificate", f"expected 'lmi' or 'paper', got {td.certificate!r}")
    if not td.sound:
        raise _fail(name, "sound", "an 'lmi' design is a certificate (sound must be true)")
    if td.scheme not in ("static", "dynamic"):
        raise _fail(name, "scheme", f"expected 'static' or 'dynamic', got {td.scheme!r}")
    for key in ("sigma", "alpha"):
        v = getattr(td, key)
        if v is None or not math.isfinite(v):
            raise _fail(name, key, f"{v!r} is not a finite number")
    if td.multipliers_decay is None:
        raise _fail(name, "multipliers_decay", "missing: the certificate needs its multipliers")
    if td.attack is not None and td.gamma is not None and td.multipliers_growth is None:
        raise _fail(name, "multipliers_growth", "missing: the growth certificate needs them")
    if (td.attack is None) != (td.gamma is None):
        raise _fail(name, "gamma", "a growth rate belongs with an attack, and only with one")
    dyn = {}
    if td.scheme == "dynamic":
        dyn = {"rho": td.rho, "vartheta": td.vartheta, "theta": td.theta}
        if any(v is None or not math.isfinite(v) for v in dyn.values()):
            raise _fail(name, "rho", "the dynamic rule needs finite rho, vartheta and theta")
    try:
        c = Certificate(
            sigma=td.sigma,
            scheme=td.scheme,
            multipliers=td.multipliers,
            alpha=td.alpha,
            gamma=td.gamma,
            budget=td.budget,
            P=td.P,
            multipliers_decay=td.multipliers_decay,
            multipliers_growth=td.multipliers_growth,
            mu_weight=None if td.scheme == "static" else 1.0,
            graph_weighting=td.graph_weighting,
        )
        out = recheck(c, td.gain_design, td.attack, **dyn)
    except (TypeError, ValueError) as exc:
        raise _fail(name, "P", f"the certificate cannot be re-checked: {exc}", exc) from exc
    if out["holds"]:
        return
    if not out["rates_ok"]:
        field = "alpha" if not 0 < td.alpha < 1 else "gamma"
        raise _fail(name, field, "rates outside 0 < alpha < 1, gamma > -1")
    if not out["budget_ok"]:
        raise _fail(name, "budget", f"{td.budget!r} exceeds the bound of alpha and gamma")
    if not out["P_min_eig"] > 0:
        raise _fail(name, "P", "not positive definite")
    if not out["multipliers_ok"]:
        raise _fail(name, "multipliers_decay", "multipliers negative or outside their band")
    which = "alpha" if not out["decay_max_eig"] < 0 else "gamma"
    raise _fail(
        name,
        which,
        "the S-procedure LMI with the stored P and multipliers fails "
        f"(decay max eig {out['decay_max_eig']:.3e}, growth max eig "
        f"{out.get('growth_max_eig', float('nan')):.3e}; both must be < 0)",
    )
